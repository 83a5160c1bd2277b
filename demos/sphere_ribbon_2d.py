r"""# The sphere ribbon with the 2D blended theory

**What it shows.** A flat ribbon S = [0, ℓ] × [0, 1] of nematic polymer network, with the director
m(y) = (√(1 − y²), y) imprinted (Ozenda, Sonnet & Virga, Sec. VI), is actuated from s₀ = 1/2 to
s = 1. The paper predicts, in the limit h → 0, a spherical zone of radius R = λ₁/|d₁₁| ≈ 1.861
between a great circle (the bottom edge) and a parallel (the top edge), with ℓ = 2π/|d₁₁| so that
the ribbon closes into a ring. Here the *blended* energy is minimised at finite half-thickness h:

    E(y) = ∫_S h f₁(C) + h³ f₃(C, H, K, â₁) dA,    C = ∇yᵀ∇y,

f₁, f₃ of eqs. f_s, f_b (``forms/energies.py``), posed on the flat reference S (a 2D triangle mesh
with a 3-component unknown y). Models (``--model``):

* ``blended`` — the paper's model with the mid-surface constraint det C = 1, enforced by an
  augmented Lagrangian (multiplier in DG0);
* ``blended-free`` — the free-thickness generalisation (J = √det C ≠ 1; no constraint); its h → 0
  ribbon is the paper's dilated by ρ^{1/12}, ρ = (1 + s)/(1 + s₀);
* ``stretch`` — h f₁ only (with det C = 1): no bending, no shape selection (a degenerate
  minimisation, shown for comparison only).

Curvature: P2 with the *lifted discrete Hessian* H_h(y), the L² projection onto DG0 of the
distributional Hessian of the C⁰ field y (the elementwise ∇²y minus the jumps of ∂_n y on the
edges), so that E_h(y) = ∫ W(∇y, H_h(y)) + a jump penalty is one energy, minimised exactly by the
shared inertia-controlled Newton (``solver/newton.py``; H_h = P y is eliminated by the chain rule).
Rigid motions are removed by a 3-2-1 point support, and the final state carries the stability
certificate (MUMPS inertia).

Defaults: the paper's model, h = 0.01, P2 on 88 × 8 cells (ny ∝ 1/√h for other h, square-ish cells). The energy
there is within ~1e-6 of the mesh limit (the issue's target is 1e-4): E/(hA) changes by 8e-6
relative from 44 × 4 to 88 × 8 and by 1.3e-6 from 88 × 8 to 174 × 16, observed order 2.7; the
radius is within ≈ 1.2 % of its mesh limit at this h (R = 2.229, 2.203 on 174 × 16) — and 20 %
above the h → 0 zone's R₀ = 1.861: the finite-h sheet with free edges is flatter than the limit
(docs/solver2d.md, benchmarks/results/sheet2d_ribbon/). ``--nx 40 --ny 4`` runs in < 1 min.

The demo is the built-in scene ``ribbon`` (``nemablend scenes --show ribbon``); its flags are
``--set`` overrides of that scene, and ``nemablend solve ribbon`` runs the same solve.

Run: ``mpirun -n 2 .venv/bookworm/bin/python demos/sphere_ribbon_2d.py --out results/ribbon2d``.
Writes summary.json, midsurface.csv, fields.xdmf (ParaView: displacement, H, K, K_egregium, K − K_egregium, â₁,
principal curvatures and direction, the angle φ, densities, det C − 1) and ribbon.png.
"""
from __future__ import annotations

import argparse
import sys

from mpi4py import MPI

from nemablend.solver import scene
from nemablend.solver.mpiutils import print0
from nemablend.solver.run import solve

MODELS = ("blended", "blended-free", "stretch", "stretch-free", "blended-free-relaxed")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[2], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="blended", choices=MODELS)
    p.add_argument("--h", type=float, default=None, help="half-thickness (default 0.01)")
    p.add_argument("--s0", type=float, default=None)
    p.add_argument("--s", type=float, default=None)
    p.add_argument("--degree", type=int, default=None)
    p.add_argument("--nx", type=int, default=None, help="cells along ℓ (default: from h)")
    p.add_argument("--ny", type=int, default=None, help="cells across the width (default: from h)")
    p.add_argument("--start", default="sphere", choices=["sphere", "flat"])
    p.add_argument("--color", default="K", help="field colouring the PNG (K, H, phi, detC_minus_1, ...)")
    p.add_argument("--out", default="results/sphere_ribbon_2d")
    a = p.parse_args(argv)
    sets = [f"model=2d-{a.model}", f"start.kind={a.start}", f"output.color={a.color!r}"]
    sets += [f"{k}={v}" for k, v in (("h", a.h), ("s0", a.s0), ("s", a.s), ("discretisation.degree", a.degree)) if v is not None]
    if (a.nx is None) != (a.ny is None):
        p.error("give both --nx and --ny (or neither: the default mesh follows h)")
    if a.nx is not None:
        sets.append(f"domain.cells=[{a.nx}, {a.ny}]")
    s = solve(scene.load("ribbon", sets), a.out).summary
    ref = s["reference"]
    if s["converged"] and ref is not None and "sphere_radius" in s["midsurface"]:
        print0(f"\nsphere ribbon 2D ({a.model}, h = {s['h']}): R = {s['midsurface']['sphere_radius']:.5f} "
               f"(h→0: {ref['ribbon']['R']:.5f}), shape rms error {ref['errors']['shape_rms']:.3e}, "
               f"E = {s['energy']['total']:.8e} (analytic zone: {ref['energy']['total']:.8e}), "
               f"stable = {s['stable']}", comm=MPI.COMM_WORLD)
    else:
        print0(f"sphere ribbon 2D: converged = {s['converged']}, flat = {s['flat']}, stable = {s['stable']}",
               comm=MPI.COMM_WORLD)
    print0(f"results in {a.out}/: " + ", ".join(s["files"].values()), comm=MPI.COMM_WORLD)
    return 0 if s["converged"] else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
