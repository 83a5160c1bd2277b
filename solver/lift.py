"""The ribbon drivers of the 3D benchmarks that join the 2D and the 3D problems: the 2D sheet solved on a
ribbon segment to start (``lift2d``) or to certify a 3D slab (the studies, the demos and the CLI solve
scenes through ``solver.run``). The problem modules
(``solver.sheet2d``, ``solver.slab3d``, ``solver.slab3d_area``) do not import each other; what uses
both lives here and in the scene path (``solver.run``, whose ``lift2d`` start solves the scene's own 2D
sheet through the same path).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from mpi4py import MPI

from nemablend.solver.newton import NewtonOptions
from nemablend.solver.problem import last_solve
from nemablend.solver.slab3d import SlabError, SlabProblem


def sheet2d_ribbon(length: float, h: float, s0: float, s: float, size: float, comm=MPI.COMM_WORLD,
                   prefix: str = "lift2d_", x_levels=None, y_levels=None, max_it: int = 400,
                   curvature: str | None = None, flat: bool = False):
    """Solve the 2D free-thickness model (``Sheet2D``, model "blended-free", P2; ``curvature``: Sheet2D's
    default unless given) on [0, L]×[0, 1].

    Uniform ``ribbon_mesh`` with ⌈L/size⌉ (even) × ⌈1/size⌉ cells, or the structured mesh of the
    given grid lines (``meshes.rectangle_2d``; x = L/2 must be a grid line for the 3-2-1 support).
    Start: the model's analytic sphere zone plus the seeded perturbation 1e-3 (as the h-study); with
    ``flat`` the flat reference (x, y, 0), solved on the flat subspace y₃ ≡ 0 (Dirichlet data on every
    y₃ dof: the buckling modes, which make an unconstrained flat solve crawl on the full ribbon, are
    excluded; the result is the flat equilibrium, and its inertia is that of the subspace) — the start of
    the flat-state certificates, ``bench_slab3d_critical.py``.
    Returns (the solved Sheet2D — destroy it —, record with Newton iterations, wall times, dofs).
    """
    from nemablend import meshes
    from nemablend.forms import SphereRibbon
    from nemablend.solver.sheet2d import Sheet2D, Sheet2DOptions, flat_subspace_bc, ribbon_mesh, ribbon_support

    t0 = time.perf_counter()
    if x_levels is None and y_levels is None:
        nx = max(2, int(np.ceil(length / size - 1e-9)))
        nx += nx % 2
        ny = max(2, int(np.ceil(1.0 / size - 1e-9)))
        msh = ribbon_mesh(comm, length, nx, ny)
        cells = (nx, ny)
    else:
        md = meshes.rectangle_2d(length, 1.0, size=size, comm=comm, x_levels=x_levels, y_levels=y_levels)
        msh = md.mesh
        cells = (len(x_levels) - 1 if x_levels is not None else None, len(y_levels) - 1 if y_levels is not None else None)
    opts = Sheet2DOptions(model="blended-free", h=h, s0=s0, s=s, degree=2, prefix=prefix,
                          newton=NewtonOptions(verbose=False, max_it=max_it, escape_saddles=not flat),
                          **({"curvature": curvature} if curvature else {}))
    P = Sheet2D(msh, opts, support=ribbon_support(length))
    if flat:  # the mirror-symmetric subspace of a sheet, y₃ ≡ 0: no buckling modes, a quadratic Newton path
        P.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]), perturb=0.0)
        P.bcs.append(flat_subspace_bc(P))
    else:
        ref = SphereRibbon(s0, s, model="free-thickness")
        P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=1e-3, seed=2026)
    t_setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    if flat:  # continuation in s from the reference (an exact equilibrium at s0): the direct jump to s from
        # the reference failed on the full ribbon at h = 0.0259 (3 negative pivots at every shift)
        from nemablend.solver import continuation as cont

        P.s.value = s0
        steps = cont.continuation(lambda: P.solve(f"lift2d sheet (flat) s={float(P.s.value):.3g}"), P.s, s,
                                  state=[P.y], step=0.25, label="lift2d flat-s", comm=comm)
        res = dataclasses.replace(steps[-1], iterations=sum(st.iterations for st in steps))
    else:
        res = P.solve("lift2d sheet")
    wall = time.perf_counter() - t1
    rec = {"model": "2d-blended-free", "curvature": getattr(P, "curvature", opts.curvature), "cells": cells,
           "dofs": P.dofs()["y"], "newton_iterations": res.iterations,
           "outer_loops": len(last_solve(P.history)), "stable": res.stable,
           "negative_eigenvalues": res.negative_eigenvalues, "energy": P.energies()["total"],
           "wall_time_setup": t_setup, "wall_time_solve": wall}
    return P, rec


def solve_ribbon(prob: SlabProblem, start: str = "flat", step: float = 0.125, lift2d_size: float | None = None) -> dict:
    """Solve the ribbon at opts.s from the given start; return the run record (iterations, timings).

    Starts: ``flat`` (continuation in s), ``sphere`` (analytic zone), ``lift2d`` (the 2D free-thickness
    model solved on the same S and h by :func:`sheet2d_ribbon`, in-plane size ``lift2d_size``
    (default: the slab's mesh size), lifted by :meth:`SlabProblem.start_from_sheet`). For lift2d
    the record's ``wall_time_solve`` includes the 2D set-up (incl. its JIT, cached after the first
    run) and solve; ``sheet2d`` holds the 2D record.
    """
    o = prob.opts
    t0 = time.perf_counter()
    extra: dict = {}
    if start == "lift2d":
        size2d = lift2d_size or getattr(prob, "size", None)
        if size2d is None or abs(getattr(prob, "width", 1.0) - 1.0) > 1e-14:
            raise SlabError("start 'lift2d' needs a ribbon_problem of width 1 (and a 2D size)")
        sheet, rec2 = sheet2d_ribbon(prob.length, float(prob.h.value), o.s0, o.s, size2d, comm=prob.comm)
        t_lift = time.perf_counter()
        extra["lift"] = prob.start_from_sheet(sheet.y)
        extra["lift"]["wall_time"] = time.perf_counter() - t_lift
        sheet.destroy()
        extra["sheet2d"] = rec2
        t3 = time.perf_counter()
        r = prob.solve_step("lift2d start")
        extra["wall_time_3d_solve"] = time.perf_counter() - t3
        its, res_stable, neg, steps = [r.iterations], r.stable, r.negative_eigenvalues, []
    elif start == "flat":
        prob.start_flat()
        steps = prob.continuation_s(o.s, step=step)
        its = [st.iterations for st in steps]
        res_stable = steps[-1].stable
        neg = steps[-1].negative_eigenvalues
    elif start == "sphere":
        prob.start_sphere()
        r = prob.solve_step("sphere start")
        its, res_stable, neg, steps = [r.iterations], r.stable, r.negative_eigenvalues, []
    else:
        raise SlabError(f"unknown start {start!r} (flat | sphere | lift2d; any lift via SlabProblem.start_lift)")
    return {**extra, "start": start, "newton_iterations": int(sum(its)), "newton_iterations_per_step": its,
            "continuation_steps": len(its), "stable": res_stable, "negative_eigenvalues": neg,
            "al_outer_iterations": prob.al_iterations, "wall_time_solve": time.perf_counter() - t0,
            "s_values": [st.value for st in steps]}


def sheet2d_paper_ribbon(length: float, h: float, s0: float, s: float, nx: int, ny: int, comm=MPI.COMM_WORLD,
                         model: str = "blended", prefix: str = "area2d_", max_it: int = 400):
    """Solve a 2D model (default the paper's area-preserving "blended", P2, Sheet2D's defaults) on
    [0, length]×[0, 1] with nx × ny cells (nx even), from the model's analytic sphere zone + the seeded
    perturbation 1e-3 (as the h-study). Returns (the solved Sheet2D — destroy it —, record)."""
    from nemablend.forms import SphereRibbon
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS
    from nemablend.solver.sheet2d import MODELS, Sheet2D, Sheet2DOptions, ribbon_mesh, ribbon_support

    t0 = time.perf_counter()
    msh = ribbon_mesh(comm, length, nx + nx % 2, ny)
    opts = Sheet2DOptions(model=model, h=h, s0=s0, s=s, degree=2, prefix=prefix,
                          newton=NewtonOptions(verbose=False, max_it=max_it))
    P = Sheet2D(msh, opts, support=ribbon_support(length))
    em = MODELS[model][0]
    ref = SphereRibbon(s0, s, model=AREA_PRESERVING if em == AREA_PRESERVING else FREE_THICKNESS)
    P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=1e-3, seed=2026)
    t1 = time.perf_counter()
    res = P.solve(f"2d {model}")
    rec = {"model": f"2d-{model}", "cells": [nx + nx % 2, ny], "dofs": P.dofs()["y"],
           "newton_iterations": res.iterations, "stable": res.stable,
           "negative_eigenvalues": res.negative_eigenvalues, "energies": P.energies(),
           "constraint_residual": P.constraint_residual(),
           "wall_time_setup": t1 - t0, "wall_time_solve": time.perf_counter() - t1}
    return P, rec
