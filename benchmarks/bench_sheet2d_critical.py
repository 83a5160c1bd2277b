"""Critical thickness of the flat ribbon in a 2D model, solved on the flat subspace, certified on the full space.

The 2D counterpart of ``bench_slab3d_critical.py --flat-solve mirror``. The flat state of a 2D
model is y₃ ≡ 0. On the long ribbon an unconstrained flat solve crawls (the buckling modes of the
compressed iterates are negative: the shift sticks at ~1.2, measured), so each flat state is solved
with y₃ = 0 as Dirichlet data on every y₃ dof (``sheet2d`` problem "flat"), and its stability is the
inertia of the Hessian of a second problem on the same mesh with the 3-2-1 support only ("full"),
evaluated at that state (``solver.sheet2d.FlatBranch2D``). The full residual there must vanish
(checked): y₃ ≡ 0 is an equilibrium of the full problem by the z → −z symmetry. Bisection in log h
(the h-study's ``solver.thickness._bisect``). The branch is built from the ribbon's scene
(``solver.run.flat_branch_2d``: the scene's mesh, options and support).

    .venv/bookworm/bin/python benchmarks/bench_sheet2d_critical.py --nx 110 --ny 44 --model blended-free

Writes ``benchmarks/results/sheet2d_critical_<model>_L<L>_<nx>x<ny>.json``.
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
from nemablend.solver.thickness import _bisect  # the study's bisection in log h (widens the bracket if needed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="blended-free", choices=["blended-free", "blended"])
    ap.add_argument("--length", type=float, default=None, help="ribbon length (default: the paper's ℓ)")
    ap.add_argument("--nx", type=int, required=True)
    ap.add_argument("--ny", type=int, required=True)
    ap.add_argument("--h-stable", type=float, default=0.05)
    ap.add_argument("--h-unstable", type=float, default=0.02)
    ap.add_argument("--rtol", type=float, default=0.03, help="relative width of the final bracket")
    ap.add_argument("--tag", default="")
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    L = a.length or SphereRibbon(0.5, 1.0).ell
    t0 = time.perf_counter()
    sc = scn.load("ribbon-segment", [f"model=2d-{a.model}", f"h={a.h_stable}", f"domain.length={L!r}",
                                     f"domain.cells=[{a.nx}, {a.ny}]", "discretisation.degree=2",
                                     "solver.max_it=400", "solver.verbose=false"])
    fb = run.flat_branch_2d(sc, comm, prefix="c2d")
    print0(f"2D {a.model}, ribbon {L:.4g} x 1, {a.nx} x {a.ny} cells, {fb.dofs()['y']} dofs")
    fb.continuation_s(1.0)
    states = []

    def evaluate(h: float) -> bool:
        st = fb.state(h)
        states.append(st)
        print0(f"h = {h:.5g}: negative pivots {st['negative_eigenvalues']} (flat subspace "
               f"{st['negative_eigenvalues_flat_subspace']}), full |R| {st['full_residual']:.1e}, "
               f"its {st['newton_iterations']}, {st['wall_time']:.0f} s", comm=comm)
        return st["stable"]

    res = _bisect(evaluate, a.h_unstable, a.h_stable, a.rtol, lambda m: print0(m, comm=comm))  # widens if needed
    if res["bracket"] is None:
        raise SystemExit("no bracket: flat is stable (or unstable) over the whole range searched")
    lo, hi = res["bracket"]
    out = {"model": a.model, "length": L, "cells": [a.nx, a.ny], "degree": 2, "dofs": fb.dofs()["y"],
           "ranks": comm.size, "h_critical_bracket": [lo, hi], "h_critical": float(np.sqrt(lo * hi)),
           "states": sorted(states, key=lambda d: d["h"]), "wall_time_s": time.perf_counter() - t0}
    print0(f"critical thickness ({a.model}): h_c in [{lo:.5g}, {hi:.5g}]  ({out['wall_time_s']:.0f} s)", comm=comm)
    if comm.rank == 0:
        tag = a.tag or f"{a.model}_L{L:.3g}_{a.nx}x{a.ny}"
        (Path(__file__).parent / "results" / f"sheet2d_critical_{tag}.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    fb.destroy()


if __name__ == "__main__":
    main()
