r"""# The paper's K < 0 conjecture, put to the test: the heated ribbon

**What it shows.** The paper's ribbon director m = (√(1 − y²), y) activated with s < s₀ (heating)
has a stretching-optimal metric of *negative*, uniform Gaussian curvature,
K = (λ₁² − λ₁⁻²)/J (J = 1 for the paper's model, ρ^{1/6} for the free-thickness one; −0.2236 and
−0.2321 at s₀ = ½, s = 0.2). The paper conjectures that the vanishing-thickness limit (a two-step
minimisation: f₃ over the minimisers of f₁) cannot produce such a surface: no shape realises both
the metric and the bending optimum everywhere. On that metric the bending optimum is pointwise

    f₃ = A H² + B K − c s (H² − K) sin²2φ  →  f₃* = f₃(H = 0, φ = 45°)   (s > 0)

(φ the angle of the conveyed director n to the principal directions; docs/theory.md): n should be
an asymptotic direction of a surface with H = 0. The study measures, as h shrinks, whether the
sheet reaches the metric (K_h → K in the interior), how its energy approaches the stretching bound
(c₃ = (E − h F₁)/(h³ A) against f₃*: equal if the two-step optimum were realised), and where the
director points (sin²2φ against 1).

**Run.** ``mpirun -n 2 .venv/bookworm/bin/python demos/heated_ribbon_study.py --out results/heated``
(the scene study of ``nemablend study thickness ribbon-heated`` with f₃* drawn as each model's
prediction). Writes ``OUT/tables.md``, ``results.json``, ``c3.png`` and the points' folders; a rerun
reuses the finished points. The verdict, with the numbers, is in docs/validation.md ("The K < 0
conjecture").
"""
from __future__ import annotations

import argparse
import sys

from nemablend.forms import energies
from nemablend.solver import hstudy, scene
from nemablend.solver.mpiutils import print0

MODELS = ("2d-blended-free", "2d-blended", "3d")


def family(model: str) -> str:
    """The metric family of a model's stretching optimum (the 3D slab approaches the free one)."""
    return energies.FREE_THICKNESS if model in scene.FREE_THICKNESS_MODELS else energies.AREA_PRESERVING


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="The heated ribbon (K < 0): the h-study against the pointwise bending "
                                             "optimum (see the module docstring).")
    ap.add_argument("--hs", type=float, nargs="+", default=[0.04, 0.02, 0.014, 0.01, 0.007, 0.005])
    ap.add_argument("--models", nargs="+", default=["2d-blended-free", "2d-blended"], choices=MODELS)
    ap.add_argument("--levels", type=float, nargs="+", default=[1.0], help="in-plane size factors")
    ap.add_argument("--size2d", type=float, default=None, help="2D base size (default: the scene rule 0.5√h)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: h = 0.02, the free-thickness model, size 0.1")
    ap.add_argument("--analyse-only", action="store_true", help="tables and figure from the stored points only")
    ap.add_argument("--out", default="results/heated")
    a = ap.parse_args(argv)
    if a.quick:
        a.hs, a.models, a.levels, a.size2d = [0.02], ["2d-blended-free"], [1.0], a.size2d or 0.1
    base = scene.load("ribbon-heated")
    cfg = hstudy.SceneStudy(hs=tuple(a.hs), models=tuple(a.models), levels=tuple(a.levels), size2d=a.size2d)
    optimum = {m: energies.bending_optimum_on_negative_K(base.s0, float(base.s), family(m)) for m in a.models}
    res = hstudy.run_study(a.out, base, cfg, predictions={m: o["f3"] for m, o in optimum.items()},
                           analyse_only=a.analyse_only)
    for p in sorted(res["points"], key=lambda p: (p["model"], -p["h"])):
        if "c3" in p:
            geo = (f", K_h/K = {p['K_ratio']:.3f}, sin^2 2phi = {p['sin2_2phi']:.3f}"
                   if p.get("K_ratio") is not None else "")  # the 2D models' interior geometry
            print0(f"{p['model']}, h = {p['h']:g}: c3 = {p['c3']:.4f} (f3* = {optimum[p['model']]['f3']:.4f}){geo}, "
                   f"{'flat' if p['flat'] else 'curved'}, stable {p['stable']}")
    print0(f"tables and figure in {a.out}/")
    return 0 if a.analyse_only or all(p["converged"] for p in res["points"]) else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
