"""The full ribbon in 3D at small h by continuation: starts other than a direct lift2d.

Scene: the paper's ribbon [0, ℓ]×[0, 1] (the built-in scene ``ribbon``, ℓ = 10.8828), s₀ = 1/2 → s = 1,
model ``3d``, P3 (the scene defaults: degree 3, q = 4, κ = 10³), 1 layer, structured uniform mesh of
in-plane size ``--size``. Every problem is built from that scene (``solver.run``). Why: from the
lifted 2D solution at h = 0.005 the first AL loop of the size-0.2 slab was still crawling after 146
Newton its (``docs/solver3d.md``). Other starts are measured here:

* ``--hcont H0 STEP``: a ``run.Session`` of the scene at h = H0, solved from its lift2d start (2D on
  ``--size2d``), then solved again at H0 − STEP, H0 − 2·STEP, … and ``--h`` (``Session.solve(h=...)``:
  continuation in h from the state held, each step halved if it fails); one record per solved h.
  (The problem-level ``continuation_h`` used before grew its steps after fast ones; the session
  solves every listed h. ``--base-state`` is not available here: a session starts as its scene says.)
* ``--from-state FILE``: a converged slab state of another in-plane size (saved by this script with
  ``--save``) interpolated onto this mesh (point evaluation, ``eval_on_other_mesh``: u at the P3 nodes,
  the DG0 multiplier at the cell midpoints), moved rigidly onto the 3-2-1 support, then one AL solve;
  the two slabs are the scene's at the two sizes (``run.slab_problem``).
* ``--hlist H1,H2,...`` with ``--base-state``: own h-steps from a saved state with a predictor (the
  fibres rescaled, or the secant of two saved states), on the scene's slab (``run.slab_problem``).
* ``--sheet2d NY``: the 2D free-thickness model (scene ``ribbon``, model ``2d-blended-free``, lifted
  Hessian, NY cells across) solved from the closed-form zone.

Each record (one JSON line, appended to ``benchmarks/results/slab3d/full_ribbon.jsonl`` or
``$NEMABLEND_MESH_BENCH``) has the fields of ``bench_slab3d_mesh.py`` (so its ``--report`` reads them)
plus ``energy_excess`` = E − h f₁ ℓ (f₁ the free-thickness stretching minimum), ``al_newton_its`` (Newton
its per AL loop), ``wall_step_s`` and the start.

    .venv/bookworm/bin/python benchmarks/bench_slab3d_full_h.py --size 0.2 --h 0.005 --hcont 0.01 0.00125 --save /tmp/h4b/s020
    .venv/bookworm/bin/python benchmarks/bench_slab3d_full_h.py --size 0.14 --h 0.005 --from-state /tmp/h4b/s020_h0.005.npz
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
RESULTS = Path(os.environ.get("NEMABLEND_MESH_BENCH", ROOT / "benchmarks" / "results" / "slab3d" / "full_ribbon.jsonl"))
ELL = 10.882796185405308


def scene_of(size: float, h: float, layers: int = 1, size2d: float = 0.07, sets: tuple = ()):
    """The full ribbon as a 3D scene (lift2d start, the 2D sheet on ``size2d``; ``sets``: more scene keys)."""
    from nemablend.solver import scene as scn

    return scn.load("ribbon", [f"h={h}", "model=3d", f"domain.size={size}", f"discretisation.layers={layers}",
                               "start.kind=lift2d", f"discretisation.size2d={size2d}", "solver.verbose=true",
                               "output.fields=false", "output.png=false", *sets])


def make_problem(size: float, h: float, layers: int = 1, prefix: str = "fullh_"):
    """The scene's slab alone (``run.slab_problem``), for the modes that set its state themselves."""
    from mpi4py import MPI

    from nemablend.solver import run

    return run.slab_problem(run.resolve(scene_of(size, h, layers)), MPI.COMM_WORLD, prefix=prefix)


def save_state(prob, path: str) -> None:
    np.savez(path, u=prob.u.x.array, lam=prob.lam.x.array, h=float(prob.h.value), s=float(prob.s.value),
             size=prob.size)
    print(f"saved state to {path}", flush=True)


def load_state(prob, path: str) -> None:
    """The arrays of a state saved on the *same* mesh (same size, serial: same dof numbering)."""
    z = np.load(path)
    prob.u.x.array[:] = z["u"]
    prob.lam.x.array[:] = z["lam"]
    prob.u.x.scatter_forward()
    prob.lam.x.scatter_forward()
    prob.s.value = float(z["s"])
    prob.set_h(float(z["h"]))


def interpolate_state(src, dst) -> dict:
    """dst.u, dst.lam ← src's at dst's nodes / cell midpoints (scaled coordinates on both)."""
    from nemablend.solver.slab3d import eval_on_other_mesh

    t0 = time.perf_counter()
    n = len(dst.u.x.array) // 3
    g = src.msh.geometry.x
    lo, hi = g.min(axis=0), g.max(axis=0)  # clip round-off (1e-15) outside the source mesh's box
    X = np.clip(dst.V.tabulate_dof_coordinates()[:n], lo, hi)
    dst.u.x.array[:] = eval_on_other_mesh(src.u, X, dst.comm).ravel()
    dst.u.x.scatter_forward()
    nq = len(dst.lam.x.array)
    Xq = np.clip(dst.Q.tabulate_dof_coordinates()[:nq], lo, hi)
    dst.lam.x.array[:] = eval_on_other_mesh(src.lam, Xq, dst.comm)[:, 0]
    dst.lam.x.scatter_forward()
    dst.s.value = float(src.s.value)
    dst.set_h(float(src.h.value))
    dst._rigid_normalise()  # the support points of the two meshes differ: move onto dst's support
    return {"wall_time": time.perf_counter() - t0, "energy_after": dst.energies()["total"]}


def column_index(prob):
    """(unique in-plane points of the u nodes, node → column map) on the scaled mesh."""
    n = len(prob.u.x.array) // 3
    Xd = prob.V.tabulate_dof_coordinates()[:n]
    xy, inv = np.unique(np.round(Xd[:, :2], 12), axis=0, return_inverse=True)
    return Xd, xy, np.asarray(inv).ravel()


def predict_thickness(prob, h_new: float) -> None:
    """u for h_new from the state at the current h: every fibre scaled about its mid-point,
    f_new(x, ζ) = f(x, 0) + (h_new/h)(f(x, ζ) − f(x, 0)), f = X + u, X = (x, y, hζ) (the mid-surface kept)."""
    h = float(prob.h.value)
    Xd, xy, inv = column_index(prob)
    U = prob.u.x.array.reshape(-1, 3)
    mid = np.column_stack([xy, np.zeros(len(xy))]) + prob.eval(prob.u, np.column_stack([xy, np.zeros(len(xy))]))
    f = np.column_stack([Xd[:, 0], Xd[:, 1], h * Xd[:, 2]]) + U
    fn = mid[inv] + (h_new / h) * (f - mid[inv])
    prob.u.x.array[:] = (fn - np.column_stack([Xd[:, 0], Xd[:, 1], h_new * Xd[:, 2]])).ravel()
    prob.u.x.scatter_forward()


def run_sheet2d(ny: int, h: float) -> dict:
    """The 2D free-thickness model on the ribbon mesh of bench_sheet2d_ribbon.py (nx = 2·round(ℓ ny/2) × ny,
    lifted Hessian, analytic-sphere start), solved directly at h: R, sphere rms and end gap through the P1
    vertices, the fixed-grid radii of bench_slab3d_mesh.py, E − h f₁ ℓ."""
    from mpi4py import MPI

    from bench_slab3d_mesh import grid_points, radii
    from nemablend.forms import SphereRibbon, min_stretching_density
    from nemablend.solver import run
    from nemablend.solver import scene as scn
    from nemablend.solver.slab3d import eval_on_other_mesh

    comm = MPI.COMM_WORLD
    ref = SphereRibbon(0.5, 1.0, model="free-thickness")
    nx = 2 * int(round(ref.ell * ny / 2))
    sc = scn.load("ribbon", [f"h={h}", "model=2d-blended-free", f"domain.cells=[{nx}, {ny}]",
                             "discretisation.curvature=lifted", "start.kind=sphere", "solver.max_it=400",
                             "solver.verbose=true", "output.fields=false", "output.png=false"])
    with run.Session(sc, comm) as S:
        s = S.solve().summary
        if not s["converged"]:
            raise SystemExit(f"the 2D solve failed: {s['failure']}")
        pts = grid_points(ref.ell)
        Yg = eval_on_other_mesh(S.problem.y, pts, comm)  # the FE field at fixed points
    mid = s["midsurface"]
    E = s["energy"]["total"]
    f1 = float(min_stretching_density(0.5, 1.0, "free-thickness"))
    return {"config": {"model": "2d", "mesh": "uniform", "size": 1.0 / ny, "L": ref.ell, "h": h, "curv": "lifted",
                       "cells": [nx, ny], "start": "sphere"},
            "dofs": s["dofs"]["y"], "setup_s": 0.0, "solve_s": s["wall_time_s"]["solve"],
            "newton_iterations": s["newton_iterations"]["total"], "al_outer": 1,
            "stable": s["stable"], "negative_eigenvalues": s["negative_eigenvalues"], "energy": E,
            "energy_excess": E - h * f1 * ref.ell, "R_vert": mid["sphere_radius"], "rms_vert": mid["sphere_rms"],
            "end_gap": mid["end_gap"], "curvature2d": "lifted", **radii(pts, Yg, ref.ell), "scene_key": s["scene"]["key"]}


def record(prob, cfg: dict, extra: dict) -> dict:
    from bench_slab3d_mesh import grid_points, radii
    from nemablend.forms import min_stretching_density

    d, _, _ = prob.diagnostics(ribbon_ends=(0.0, ELL))
    P = grid_points(ELL)
    Y = P * np.array([1, 1, 0]) + prob.eval(prob.u, P)
    h = float(prob.h.value)
    f1 = float(min_stretching_density(prob.opts.s0, prob.opts.s, "free-thickness"))
    E = d["energy"]["total"]
    return {"config": {**cfg, "h": h}, "dofs": d["dofs"]["u"], "energy": E, "energy_excess": E - h * f1 * ELL,
            "R_vert": d["midsurface"]["sphere_radius"], "rms_vert": d["midsurface"]["sphere_rms"],
            "end_gap": d["midsurface"]["end_gap"], "constraint_centroid_max": d["constraint_residual"]["centroid_max"],
            **radii(P, Y, ELL), **extra}


def safe_record(prob, cfg: dict, extra: dict) -> None:
    """record + append; a failure there is printed and does not stop the run (the state is saved before)."""
    import traceback

    try:
        append(record(prob, cfg, extra))
    except Exception:  # noqa: BLE001
        traceback.print_exc()
        print("RECORD FAILED " + json.dumps({"config": cfg, **extra}, default=str), flush=True)


def append(rec: dict) -> None:
    from mpi4py import MPI

    rec["ranks"] = MPI.COMM_WORLD.size
    if MPI.COMM_WORLD.rank == 0:
        with RESULTS.open("a") as f:
            f.write(json.dumps(rec, default=float) + "\n")
        print("RECORD " + json.dumps(rec, default=float), flush=True)


def al_its(prob, label_prefix: str) -> list[int]:
    return [e["newton_its"] for e in prob.history if e["label"].startswith(label_prefix)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=float, default=0.2)
    ap.add_argument("--sheet2d", type=int, metavar="NY", help="only the 2D free-thickness model, NY cells across")
    ap.add_argument("--h", type=float, required=True, help="target half-thickness")
    ap.add_argument("--layers", type=int, default=1)
    ap.add_argument("--size2d", type=float, default=0.07)
    ap.add_argument("--hcont", nargs=2, type=float, metavar=("H0", "STEP"))
    ap.add_argument("--base-state", help="skip the H0 solve: load this state (same size) saved by --save")
    ap.add_argument("--from-state", help="interpolate this state (another size) onto this mesh")
    ap.add_argument("--save", help="path prefix: the state after each converged h is saved to PREFIX_h<h>.npz")
    ap.add_argument("--hlist", help="own continuation: comma-separated h values after the base state (with --base-state)")
    ap.add_argument("--predictor", choices=("none", "thick", "secant"), default="thick",
                    help="--hlist predictor: none (u kept), thick (fibres rescaled), secant (of the last two states; "
                         "thick for the first step)")
    ap.add_argument("--prev-state", help="--hlist secant: the state before --base-state (same size)")
    ap.add_argument("--armijo", type=float, default=None, help="Newton Armijo constant (default NewtonOptions')")
    ap.add_argument("--max-it", type=int, default=None, help="Newton max_it (default SlabOptions')")
    a = ap.parse_args()

    base = {"model": "3d", "mesh": "uniform", "size": a.size, "L": ELL, "degree": 3, "q": 4, "layers": a.layers,
            "kappa": 1000.0, "size2d": a.size2d}
    t0 = time.perf_counter()
    if a.sheet2d:
        append(run_sheet2d(a.sheet2d, a.h))
    elif a.hlist:
        z = np.load(a.base_state)
        prob = make_problem(a.size, float(z["h"]), a.layers)
        if a.max_it:
            prob.newton.opts.max_it = a.max_it
        if a.armijo is not None:
            prob.newton.opts.armijo = a.armijo
        setup = time.perf_counter() - t0
        prev = None
        if a.prev_state:
            load_state(prob, a.prev_state)
            prev = (float(prob.h.value), prob.u.x.array.copy(), prob.lam.x.array.copy())
        load_state(prob, a.base_state)
        print(f"loaded {a.base_state}: h = {float(prob.h.value):g}, E = {prob.energies()['total']:.12e}", flush=True)
        for h in [float(v) for v in a.hlist.split(",")]:
            hc = float(prob.h.value)
            cur = (hc, prob.u.x.array.copy(), prob.lam.x.array.copy())
            t1 = time.perf_counter()
            if a.predictor == "secant" and prev is not None:
                r = (h - hc) / (hc - prev[0])
                prob.u.x.array[:] = cur[1] + r * (cur[1] - prev[1])
                prob.lam.x.array[:] = cur[2] + r * (cur[2] - prev[2])
                prob.u.x.scatter_forward()
                prob.lam.x.scatter_forward()
                used = "secant"
            elif a.predictor in ("thick", "secant"):
                predict_thickness(prob, h)
                used = "thick"
            else:
                used = "none"
            prob.set_h(h)
            prob._rigid_normalise()
            print(f"h {hc:g} -> {h:g}, predictor {used}: E = {prob.energies()['total']:.12e}", flush=True)
            al0 = prob.al_iterations
            res = prob.solve_step(f"h={h:.4g}")
            now = time.perf_counter()
            if a.save:
                save_state(prob, f"{a.save}_h{h:g}.npz")
            safe_record(prob, {**base, "start": f"hstep from {hc:g} ({used} predictor)", "predictor": used,
                               "armijo": prob.newton.opts.armijo},
                        {"setup_s": setup, "solve_s": now - t1, "newton_iterations": res.iterations,
                         "al_outer": prob.al_iterations - al0, "stable": res.stable,
                         "negative_eigenvalues": res.negative_eigenvalues, "al_newton_its": al_its(prob, f"h={h:.4g}"),
                         "wall_step_s": now - t1})
            prev = cur
        prob.destroy()
    elif a.hcont:
        from nemablend.solver import run

        if a.base_state:
            raise SystemExit("--hcont with --base-state: a session starts as its scene says (lift2d); "
                             "continue a saved state with --hlist")
        h0, step = a.hcont
        if not (step > 0 and a.h <= h0):
            raise SystemExit("--hcont H0 STEP: continues down from H0 to --h with STEP > 0")
        # the h values of the session's solves: H0, H0 - STEP, ... above --h, then --h
        mid = [h0 - k * step for k in range(1, int(np.floor((h0 - a.h) / step + 1e-9)) + 1)]
        hs = [h0] + [h for h in mid if h > a.h + 1e-12] + ([a.h] if a.h < h0 - 1e-12 else [])
        sets = ([f"solver.newton.armijo={a.armijo}"] if a.armijo is not None else []) + \
               ([f"solver.max_it={a.max_it}"] if a.max_it else [])  # (3D: at most 300 per solve)
        with run.Session(scene_of(a.size, h0, a.layers, a.size2d, tuple(sets))) as S:
            prob = S.problem
            setup = time.perf_counter() - t0
            hprev, steps = None, []
            for h in hs:
                al0, t1 = prob.al_iterations, time.perf_counter()
                s = S.solve(h=h).summary
                now = time.perf_counter()
                its = s["newton_iterations"]
                steps.append((h, its["total"], round(now - t1, 1)))
                if not s["converged"]:
                    print(f"h = {h:g} failed: {s['failure']}", flush=True)
                    break
                if a.save:
                    save_state(prob, f"{a.save}_h{h:g}.npz")
                extra = {"setup_s": setup if hprev is None else 0.0, "solve_s": s["wall_time_s"]["solve"],
                         "newton_iterations": its["total"], "al_outer": prob.al_iterations - al0,
                         "stable": s["stable"], "negative_eigenvalues": s["negative_eigenvalues"],
                         "al_newton_its": al_its(prob, "lift2d" if hprev is None else f"h={h:.4g}"),
                         "wall_step_s": now - t1, "scene_key": s["scene"]["key"]}
                if hprev is None:
                    s2 = s["start_sheet2d"]
                    extra["sheet2d"] = {**{k: s2[k] for k in ("model", "cells", "dofs", "newton_iterations", "stable", "energy")},
                                        "curvature": "lifted", "wall_time_setup": 0.0, "wall_time_solve": s2["wall_time_solve"]}
                    extra["lift"] = s2["lift"]
                    extra["wall_time_3d_solve"] = s["wall_time_s"]["solve"] - s2["wall_time_solve"] - s2["lift"]["wall_time"]
                    cfg = {**base, "start": "lift2d"}
                else:  # the session's steps in h of this solve (more than one if a step was halved)
                    extra["h_steps"] = [st["h"] for st in its["per_step"]]
                    cfg = {**base, "start": f"hcont from {hprev:g}", "hcont_from": h0, "hcont_step0": step}
                safe_record(prob, cfg, extra)
                hprev = h
        print(f"h-continuation (h, Newton its, wall s): {steps}; total {time.perf_counter() - t0:.1f} s", flush=True)
    elif a.from_state:
        z = np.load(a.from_state)
        src = make_problem(float(z["size"]), float(z["h"]), a.layers, prefix="fullh_src_")
        load_state(src, a.from_state)
        prob = make_problem(a.size, float(z["h"]), a.layers)
        if a.max_it:
            prob.newton.opts.max_it = a.max_it
        setup = time.perf_counter() - t0
        info = interpolate_state(src, prob)
        src_E = src.energies()["total"]
        src.destroy()
        print(f"interpolated from size {float(z['size']):g} (E = {src_E:.12e}): E = {info['energy_after']:.12e} "
              f"({info['wall_time']:.1f} s)", flush=True)
        t1 = time.perf_counter()
        res = prob.solve_step("interp start")
        if a.save:
            save_state(prob, f"{a.save}_h{float(prob.h.value):g}.npz")
        safe_record(prob, {**base, "start": f"interp from size {float(z['size']):g}"},
                     {"setup_s": setup, "solve_s": time.perf_counter() - t1, "newton_iterations": res.iterations,
                      "al_outer": prob.al_iterations, "stable": res.stable, "negative_eigenvalues": res.negative_eigenvalues,
                      "al_newton_its": al_its(prob, "interp"), "wall_step_s": time.perf_counter() - t1,
                      "interp": {**info, "source_energy": src_E}})
        prob.destroy()
    else:
        raise SystemExit("give --hcont H0 STEP or --from-state FILE")


if __name__ == "__main__":
    main()
