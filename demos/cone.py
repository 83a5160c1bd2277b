r"""# A cone from a +1 director defect

**What it shows.** A disk of nematic polymer network with the director blueprinted along circles
(a +1 defect, m = e_θ) is actuated from s₀ = 1/2 to s = 0: the material contracts along m by
λ₁ = ((1 + s)/(1 + s₀))^{1/3} and stretches across it, so the circles shorten relative to the
radii and the sheet lifts into a cone. With a spiral director m = cos α e_θ + sin α e_r
(``--alpha``) the cone opens up and is flat at tan α = λ₁; beyond it the circles are too long
(an excess-angle cone, the ``anticone`` scene).

**Equations.** The stretching-optimal metric of the blended energy, C = λ₁² m⊗m + λ₁⁻² m⊥⊗m⊥
(times a uniform dilation for the free-thickness model), is in polar coordinates, after the change
of angle θ' = θ + (c_rθ/c_θθ) ln r, exactly the metric of a cone, dR² + c_θθ² R² dθ'², with

    sin β = c_θθ = λ₁² cos²α + λ₁⁻² sin²α        (half-angle β; both 2D models alike)

(docs/theory.md, "Defect cones, spirals and anticones"; ``forms/defects.py``). The sheet minimises
E(y) = ∫ h f₁ + h³ f₃ dA at finite h (the paper's model by default); its free rim and the hole
around the defect (the default core, radius 0.05) relax over ~√(hR), so the half-angle is fitted in
the annulus 3√(hR) away from both.

**Run.** ``mpirun -n 2 .venv/bookworm/bin/python demos/cone.py --out results/cone`` (the built-in
scene ``cone``: ``nemablend solve cone`` is the same solve; ``--alpha 30`` the ``spiral``).
Writes summary.json (its ``reference`` holds the prediction and the fitted half-angle),
midsurface.csv, fields.xdmf and cone.png (the mid-surface coloured by the Gaussian curvature K).
"""
from __future__ import annotations

import argparse
import sys

from nemablend.solver import scene
from nemablend.solver.mpiutils import print0
from nemablend.solver.run import solve


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="A cone from a +1 director defect (see the module docstring).")
    ap.add_argument("--alpha", type=float, default=0.0, help="director angle from the azimuthal direction (deg)")
    ap.add_argument("--model", default="2d-blended", choices=["2d-blended", "2d-blended-free", "3d"])
    ap.add_argument("--h", type=float, default=None, help="half-thickness (default 0.01)")
    ap.add_argument("--size", type=float, default=None, help="in-plane element size (default √(hR)/2)")
    ap.add_argument("--out", default="results/cone")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="any other key of the scene (nemablend scenes --keys)")
    a = ap.parse_args(argv)
    sets = [f"director.alpha_deg={a.alpha}", f"model={a.model}"] + a.overrides
    sets += [f"{k}={v}" for k, v in (("h", a.h), ("domain.size", a.size)) if v is not None]
    s = solve(scene.load("cone", sets), a.out).summary
    ref = s["reference"] or {}
    pred = ref.get("prediction", {})
    if "half_angle_deg" in ref and pred.get("kind") == "cone":
        print0(f"cone (alpha = {a.alpha}°, h = {s['h']}): half-angle {ref['half_angle_deg']:.3f}° fitted on "
               f"{ref['annulus'][0]:.2f} < r < {ref['annulus'][1]:.2f}, predicted {pred['half_angle_deg']:.3f}° "
               f"(error {ref['half_angle_error_deg']:+.3f}°); stable = {s['stable']}")
    else:
        print0(f"defect sheet (alpha = {a.alpha}°): {pred.get('kind')}, flat = {s['flat']}, stable = {s['stable']}")
    print0(f"results in {a.out}/: " + ", ".join(s["files"].values()))
    return 0 if s["converged"] else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
