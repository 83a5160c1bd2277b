"""Critical thickness of the flat ribbon in 3D: the h below which the flat state stops being a minimum.

For s₀ = 1/2, s = 1 the flat, in-plane stretched slab is an exact equilibrium (mirror symmetry
x₃ → −x₃ of the mesh and of the start). We follow that branch (no perturbation, no saddle escape)
by continuation in s at the largest h, then in h, and read the inertia of the AL Hessian at every
state (P2: at κ and 10κ). Bisection in log h between a stable and an unstable state brackets h_c.

``--flat-solve mirror`` (the default with an even number of layers) solves every flat state on the
mirror-symmetric subspace (u₃ = 0 on the mid-plane, ``SlabProblem.mirror_newton``), where the
buckling modes that make the full-space Newton crawl on the long ribbon do not exist, and then
certifies it on the full space (full residual and inertia of the full Hessian). ``--nx/--ny``: a
structured grid of nx × ny cells (anisotropic: the flat state is x-invariant away from the ends,
while h_c needs the width resolved). The slab and the 2D sheet of the ``lift2d`` start are built from
the ribbon's scenes (``solver.run.Session``, ``solver.run.flat_branch_2d``).

    mpirun -n 2 .venv/bookworm/bin/python benchmarks/bench_slab3d_critical.py --size 0.2 --degree 3
    .venv/bookworm/bin/python benchmarks/bench_slab3d_critical.py --nx 44 --ny 10 --start continuation

Writes ``benchmarks/results/slab3d_critical_<tag>.json`` (every state: h, negative pivots, energy).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from nemablend.forms import SphereRibbon
from nemablend.solver import run
from nemablend.solver import scene as scn
from nemablend.solver.mpiutils import print0
from nemablend.solver.thickness import _bisect


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--length", type=float, default=None, help="ribbon length (default: the paper's ℓ)")
    ap.add_argument("--size", type=float, default=0.15)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--h-stable", type=float, default=0.05, help="an h where flat is stable")
    ap.add_argument("--h-unstable", type=float, default=0.01, help="an h where flat is unstable")
    ap.add_argument("--rtol", type=float, default=0.02, help="relative width of the final bracket")
    ap.add_argument("--kappa", type=float, default=1000.0)
    ap.add_argument("--degree", type=int, default=3, choices=[2, 3], help="displacement degree (P3: the default)")
    ap.add_argument("--start", default="lift2d", choices=["lift2d", "continuation"],
                    help="first flat state: the flat 2D free-thickness sheet at --h-stable lifted into the slab "
                         "(default), or the reference at s0 followed by continuation in s")
    ap.add_argument("--size2d", type=float, default=0.07, help="2D mesh size of the lift2d start")
    ap.add_argument("--flat-solve", default=None, choices=["mirror", "full"],
                    help="flat states on the mirror-symmetric subspace, certified on the full space (default with "
                         "an even number of layers), or on the full space")
    ap.add_argument("--nx", type=int, default=None, help="structured grid: cells along x (with --ny; overrides --size)")
    ap.add_argument("--ny", type=int, default=None, help="structured grid: cells across the width")
    ap.add_argument("--check", type=float, nargs="+", default=None,
                    help="instead of a bisection: certify the flat state at these h (after the one at --h-stable), "
                         "e.g. the ends of a bracket on a finer mesh")
    ap.add_argument("--tag", default="")
    a = ap.parse_args()
    rib = SphereRibbon(0.5, 1.0)
    L = a.length or rib.ell
    mirror = (a.flat_solve or ("mirror" if a.layers % 2 == 0 else "full")) == "mirror"
    t0 = time.perf_counter()
    if bool(a.nx) != bool(a.ny):
        raise SystemExit("--nx and --ny go together")
    cells = [a.nx, a.ny] if a.nx else None
    common = [f"domain.length={L!r}", "s0=0.5", "s=1.0", "solver.verbose=false"]
    sc = scn.load("ribbon", common + ["model=3d", f"h={a.h_stable}", f"discretisation.degree={a.degree}",
                                      f"discretisation.layers={a.layers}", f"discretisation.kappa={a.kappa!r}",
                                      "start.kind=flat", "start.perturbation=0", "solver.verbose=true",
                                      f"domain.cells=[{a.nx}, {a.ny}]" if cells else f"domain.size={a.size!r}"])
    session = run.Session(sc)
    prob = session.problem
    opts = prob.opts
    grid = f"{a.nx} x {a.ny} cells" if cells else f"size {a.size}"
    print0(f"ribbon {L:.4g} x 1, P{a.degree}, {grid}, {a.layers} layers, flat solve "
           f"{'mirror subspace' if mirror else 'full space'}: {prob.dofs()} dofs")

    def lift_flat(h: float) -> None:
        """Start from the flat 2D free-thickness sheet at h (solved on its flat subspace y₃ ≡ 0, certified
        on the full space), lifted (mirror-symmetric; a short Newton path)."""
        sc2 = scn.load("ribbon", common + ["model=2d-blended-free", f"h={h!r}", f"domain.size={a.size2d!r}",
                                           "discretisation.degree=2", "solver.max_it=400"])
        t2 = time.perf_counter()
        fb = run.flat_branch_2d(sc2, MPI.COMM_WORLD, prefix="critlift_")
        its = sum(st.iterations for st in fb.continuation_s(1.0))  # from the reference (the direct jump fails)
        st2 = fb.state(h)
        st2["newton_iterations"] += its
        prob.set_h(h)
        prob.start_from_sheet(fb.flat.y)
        fb.destroy()
        print0(f"flat 2D start at h = {h:.5g}: {st2['newton_iterations']} Newton its, "
               f"{time.perf_counter() - t2:.1f} s, stable = {st2['stable']}")

    if a.start == "lift2d":
        lift_flat(a.h_stable)
    else:  # the P3 flat branch from the reference needs shifted steps (compression ⊥ m buckles): slow
        prob.start_flat()
        prob.continuation_s(1.0, step=0.25, perturb_unstable=False, label="s (flat)", mirror=mirror)
    states = []

    def evaluate(h: float) -> dict:
        if a.start == "lift2d" and h != a.h_stable and not mirror:  # full space: a fresh flat start at every h
            lift_flat(h)
        t_h = time.perf_counter()
        st = prob.flat_state(h, mirror=mirror)
        st["wall_time_state"] = time.perf_counter() - t_h
        # a minimiser leaves the symmetric branch only where flat is not a local minimum (round-off grows
        # along the unstable mode): then the final state is curved and flat counts as unstable
        st["left_flat_branch"] = bool(st["midsurface_z_span"] > 1e-6)
        if st["left_flat_branch"]:
            st["stable"] = False
        st["wall_time"] = time.perf_counter() - t0
        states.append(st)
        print0(f"h = {h:.5g}: negative pivots {st['negative_eigenvalues']} (10κ: {st['negative_eigenvalues_10kappa']}), "
               f"z-span {st['midsurface_z_span']:.2e}, E = {st['energy']:.10e}, its {st['newton_iterations']}, "
               + (f"full |R| {st['full_residual']:.1e}, subspace negative pivots {st['negative_eigenvalues_mirror']}, "
                  if mirror else "")
               + f"{st['wall_time_state']:.0f} s (total {st['wall_time']:.0f} s)")
        return st

    if a.check:  # certify the listed states only; the bracket is what they show
        if not evaluate(a.h_stable)["stable"]:
            raise SystemExit(f"flat is not stable at h = {a.h_stable}: raise --h-stable")
        for h in a.check:
            evaluate(h)
        h_lo = max((st["h"] for st in states if not st["stable"]), default=float("nan"))
        h_hi = min(st["h"] for st in states if st["stable"])
    else:  # the h-study's bisection in log h (evaluates --h-stable first; widens the bracket if needed)
        res = _bisect(lambda h: evaluate(h)["stable"], a.h_unstable, a.h_stable, a.rtol, print0)
        if res["bracket"] is None:
            raise SystemExit("no bracket: flat is stable (or unstable) over the whole range searched")
        h_lo, h_hi = res["bracket"]
    out = {"length": L, "size": None if cells else a.size, "cells": cells, "layers": a.layers,
           "flat_solve": "mirror" if mirror else "full", "kappa": a.kappa, "degree": opts.degree, "start": a.start,
           "quadrature": opts.quadrature, "dofs": prob.dofs(),
           "ranks": MPI.COMM_WORLD.size, "h_critical_bracket": [h_lo, h_hi],
           "h_critical": float(np.sqrt(h_lo * h_hi)), "states": sorted(states, key=lambda d: d["h"]),
           "wall_time_s": time.perf_counter() - t0}
    print0(f"critical thickness: h_c in [{h_lo:.5g}, {h_hi:.5g}]  ({out['wall_time_s']:.0f} s)")
    if MPI.COMM_WORLD.rank == 0:
        res = Path(__file__).parent / "results"
        res.mkdir(exist_ok=True)
        tag = a.tag or (f"L{L:.3g}_" + (f"{a.nx}x{a.ny}" if cells else f"size{a.size}") + f"_layers{a.layers}"
                        + (f"_P{a.degree}" if a.degree != 2 else "") + ("" if mirror else "_fullspace"))
        (res / f"slab3d_critical_{tag}.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    session.close()


if __name__ == "__main__":
    main()
