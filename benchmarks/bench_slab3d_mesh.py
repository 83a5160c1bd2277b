"""Locking or edge layer? In-plane mesh study of the 3D slab (uniform vs graded) beside the 2D free-thickness model.

Scene: the ribbon segment [0, L]×[0, 1] (L = 3), s₀ = 1/2 → s = 1, h = 0.01 (the built-in scene
``ribbon-segment``); every configuration is a scene solved by the one path (``solver.run.Session``):
3D (model ``3d``): P2, 1 layer, q = 2, AL κ = 10³, sphere start unless given; 2D (model
``2d-blended-free``, P2, the curvature discretisation ``curv``) on the same segment and h. Meshes
(scene keys ``domain.mesh``, ``domain.size``, ``domain.edge_size``, ``domain.grading_length``):
structured grids, uniform (``size``) or graded toward the four free edges (spacing ``edge`` at the
edges growing linearly to ``size`` at distance ``glen``; in x and in y: anisotropic cells along the
edges), and unstructured gmsh meshes, uniform (``gmsh``) or isotropically graded by the same size law
of the distance to ∂S (``gmsh-graded``). The lift2d start's 2D sheet is the scene path's
(``discretisation.size2d``, default the slab's size; on a graded scene it is graded too, which the
problem-level driver used before the scene path did not do).

Radii, all from least-squares sphere fits (``solver.diagnostics.fit_sphere``):

* ``R_vert``: through the mesh vertices of the mid-surface (what the demos report; on a graded mesh
  it over-weights the edges);
* ``R_grid``: through a *fixed* 61×21 grid of reference points (the same points for every mesh and
  model: comparable across meshes);
* ``R_core``: the same grid restricted to the core x ∈ [0.5, L−0.5], y ∈ [0.2, 0.8] (away from the
  edge layers, width ~√(hR) ≈ 0.14).

One process per configuration (``--run``), appending a JSON line to
``benchmarks/results/slab3d/mesh.jsonl``; ``--report`` prints the table with the ratio to the
finest run of each model.

    .venv/bookworm/bin/python benchmarks/bench_slab3d_mesh.py --run model=3d mesh=graded size=0.1 edge=0.025
    .venv/bookworm/bin/python benchmarks/bench_slab3d_mesh.py --suite study
    .venv/bookworm/bin/python benchmarks/bench_slab3d_mesh.py --report
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(os.environ.get("NEMABLEND_MESH_BENCH", ROOT / "benchmarks" / "results" / "slab3d" / "mesh.jsonl"))
DEFAULTS = {"model": "3d", "mesh": "uniform", "size": 0.1, "edge": 0.025, "glen": 0.3, "h": 0.01, "L": 3.0,
            "start": "sphere", "degree": 2, "q": 2, "size2d": 0.0, "curv": "default", "layers": 1,
            "kappa": 1000.0}

SUITES = {
    "uniform3d": [{"size": s} for s in (0.14, 0.1, 0.07, 0.05)],
    "graded3d": [{"mesh": "graded", "size": 0.14, "edge": 0.035}, {"mesh": "graded", "size": 0.1, "edge": 0.035},
                 {"mesh": "graded", "size": 0.1, "edge": 0.025}, {"mesh": "graded", "size": 0.07, "edge": 0.025}],
    "uniform2d": [{"model": "2d", "size": s} for s in (0.1, 0.07, 0.05, 0.035, 0.025)],
    "graded2d": [{"model": "2d", "mesh": "graded", "size": 0.1, "edge": 0.025}],
    "lifted2d": [{"model": "2d", "size": s, "curv": "lifted"} for s in (0.1, 0.07, 0.05, 0.035)],
}
SUITES["gmsh3d"] = [{"mesh": "gmsh", "size": 0.1}, {"mesh": "gmsh-graded", "size": 0.1, "edge": 0.035},
                    {"mesh": "gmsh", "size": 0.07}]
SUITES["p3"] = [{"degree": 3, "q": 4, "size": sz, "start": "lift2d", "size2d": 0.07} for sz in (0.2, 0.14, 0.1, 0.07)]
SUITES["starts"] = [{"start": st} for st in ("sphere", "lift2d", "flat")]
#: the full ribbon (L = ℓ), P3, lift2d start: h = 0.01 and 0.005, in-plane refinement and a second layer
#: (run with NEMABLEND_MESH_BENCH=benchmarks/results/slab3d/full_ribbon.jsonl)
_ELL = 10.882796185405308
_FULL = {"degree": 3, "q": 4, "start": "lift2d", "size2d": 0.07, "L": _ELL}
SUITES["full"] = ([{**_FULL, "size": s} for s in (0.2, 0.14, 0.1)] + [{**_FULL, "size": 0.14, "layers": 2}]
                  + [{**_FULL, "h": 0.005, "size": s} for s in (0.14, 0.1)])
SUITES["study"] = SUITES["graded3d"] + SUITES["uniform2d"] + SUITES["graded2d"] + SUITES["uniform3d"]


def grid_points(L: float, nx: int = 61, ny: int = 21) -> np.ndarray:
    X, Y = np.meshgrid(np.linspace(0, L, nx), np.linspace(0, 1, ny), indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


def radii(P: np.ndarray, Y: np.ndarray, L: float) -> dict:
    from nemablend.solver.diagnostics import fit_sphere

    core = (P[:, 0] >= 0.5 - 1e-12) & (P[:, 0] <= L - 0.5 + 1e-12) & (P[:, 1] >= 0.2 - 1e-12) & (P[:, 1] <= 0.8 + 1e-12)
    g, c = fit_sphere(Y), fit_sphere(Y[core])
    return {"R_grid": g["radius"], "rms_grid": g["rms"], "R_core": c["radius"], "rms_core": c["rms"]}


def scene_of(c: dict):
    """The scene of one configuration: the ribbon segment [0, L]×[0, 1], 3D slab or 2D free-thickness sheet."""
    from nemablend.solver import scene as scn

    if c["mesh"] not in ("uniform", "graded", "gmsh", "gmsh-graded"):
        raise SystemExit(f"mesh={c['mesh']!r}: uniform | graded | gmsh | gmsh-graded")
    sets = [f"h={c['h']}", f"domain.length={float(c['L'])}", f"domain.size={float(c['size'])}",
            f"domain.mesh={'gmsh' if c['mesh'].startswith('gmsh') else 'structured'}",
            "solver.verbose=true", "output.fields=false", "output.png=false"]
    if "graded" in c["mesh"]:
        sets += [f"domain.edge_size={float(c['edge'])}", f"domain.grading_length={float(c['glen'])}"]
    if c["model"] == "3d":
        sets += ["model=3d", f"discretisation.degree={int(c['degree'])}", f"discretisation.quadrature={int(c['q'])}",
                 f"discretisation.layers={int(c['layers'])}", f"discretisation.kappa={float(c['kappa'])}",
                 f"start.kind={c['start']}"]
        if c["start"] == "lift2d":  # size2d = 0: the slab's own in-plane size
            sets.append(f"discretisation.size2d={float(c.get('size2d') or c['size'])}")
    elif c["model"] == "2d":
        if c["start"] != "sphere":
            raise SystemExit("the 2D runs start from the ribbon's closed-form zone (start=sphere)")
        sets += ["model=2d-blended-free", "solver.max_it=400", "start.kind=sphere",
                 f"discretisation.curvature={'auto' if c['curv'] == 'default' else c['curv']}"]
    else:
        raise SystemExit(f"model={c['model']!r}: 3d | 2d")
    return scn.load("ribbon-segment", sets)


def run_3d(c: dict) -> dict:
    from nemablend.solver import run

    t0 = time.perf_counter()
    with run.Session(scene_of(c)) as S:
        t_setup = time.perf_counter() - t0
        s = S.solve().summary
        if not s["converged"]:
            raise SystemExit(f"the 3D solve failed: {s['failure']}")
        P = grid_points(c["L"])
        Y = P * np.array([1, 1, 0]) + S.problem.eval(S.problem.u, P)  # the FE field at fixed points
    mid, its, w = s["midsurface"], s["newton_iterations"], s["wall_time_s"]
    rec = {"dofs": s["dofs"]["u"], "setup_s": t_setup, "solve_s": w["solve"],
           "newton_iterations": its["total"], "al_outer": s["al_outer_iterations"],
           "stable": s["stable"], "energy": s["energy"]["total"], "R_vert": mid["sphere_radius"],
           "rms_vert": mid["sphere_rms"], "end_gap": mid["end_gap"],
           "negative_eigenvalues": s["negative_eigenvalues"],
           "constraint_centroid_max": s["constraint_residual"]["max"], **radii(P, Y, c["L"]),
           "newton_iterations_per_step": [st["newton_iterations"] for st in its["per_step"]],
           "scene_key": s["scene"]["key"]}
    if "start_sheet2d" in s:  # the lift2d start's 2D solve (its wall time includes its set-up)
        s2 = s["start_sheet2d"]
        rec["sheet2d"] = {k: s2[k] for k in ("model", "cells", "dofs", "newton_iterations", "stable", "energy")}
        curv = s["scene"]["resolved"]["discretisation"]["curvature"]
        curv = "lifted" if curv == "auto" else curv  # the lift's 2D sheet is P2, whose auto is the lifted Hessian
        rec["sheet2d"].update({"curvature": curv, "wall_time_setup": 0.0, "wall_time_solve": s2["wall_time_solve"]})
        rec["lift"] = s2["lift"]
        rec["wall_time_3d_solve"] = w["solve"] - s2["wall_time_solve"] - s2["lift"]["wall_time"]
    return rec


def run_2d(c: dict) -> dict:
    from mpi4py import MPI

    from nemablend.solver import run
    from nemablend.solver.problem import last_solve
    from nemablend.solver.slab3d import eval_on_other_mesh

    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    with run.Session(scene_of(c), comm) as S:
        t_setup = time.perf_counter() - t0
        s = S.solve().summary
        if not s["converged"]:
            raise SystemExit(f"the 2D solve failed: {s['failure']}")
        pts = grid_points(c["L"])
        Y = eval_on_other_mesh(S.problem.y, pts, comm)  # the FE field at fixed points
        outer, curv = len(last_solve(S.problem.history)), S.problem.curvature
    w = s["wall_time_s"]
    return {"dofs": s["dofs"]["y"], "setup_s": t_setup, "solve_s": w["solve"],
            "newton_iterations": s["newton_iterations"]["total"], "al_outer": outer, "stable": s["stable"],
            "energy": s["energy"]["total"], "R_vert": s["midsurface"]["sphere_radius"],
            "cells": s["mesh"].get("cells"), "curvature2d": curv, **radii(pts, Y, c["L"]),
            "scene_key": s["scene"]["key"]}


def report() -> None:
    rows = [json.loads(x) for x in RESULTS.read_text().splitlines() if x.strip()] if RESULTS.exists() else []
    if not rows:
        print("no results yet")
        return
    print("segment [0, L]x[0, 1], s0 = 1/2 -> s = 1; R_vert: fit through the mesh vertices, R_grid: fixed "
          "61x21 grid, R_core: grid points with x in [0.5, L-0.5], y in [0.2, 0.8]; ratios to the finest run of the model "
          "and discretisation (most dofs, any start)")
    for r in rows:
        r["config"] = {**DEFAULTS, **r["config"]}
    key = lambda r: (r["config"]["model"], r["config"]["L"], r["config"]["h"], r["config"]["start"],  # noqa: E731
                     r["config"]["degree"], r["config"]["q"], r.get("curvature2d", "-"), r["config"]["layers"],
                     r["config"]["kappa"])
    for k in sorted({key(r) for r in rows}):
        rs = [r for r in rows if key(r) == k]
        # the finest run of the same discretisation, whatever its start (the start changes the path only)
        same = [r for r in rows if key(r)[:3] == k[:3] and key(r)[4:] == k[4:]]
        fine = max(same, key=lambda r: r["dofs"])
        print(f"\n{k[0]}, L = {k[1]}, h = {k[2]}, start {k[3]}, P{k[4]}" + (f", q = {k[5]}, {k[7]} layer(s), kappa {k[8]:g}" if k[0] == "3d" else
                                                                           f", curvature {k[6]}") +
              f" (finest: {fine['config']['mesh']} size {fine['config']['size']}, {fine['dofs']} dofs, "
              f"start {fine['config']['start']})")
        print(f"{'mesh':>8} {'size':>6} {'edge':>6} {'dofs':>7} {'wall s':>7} {'its':>5} {'energy':>17} {'R_vert':>8} "
              f"{'R_grid':>8} {'R_core':>8} {'R_grid/fine':>11} {'R_core/fine':>11} {'stable':>6}")
        for r in sorted(rs, key=lambda r: (r["config"]["mesh"], r["dofs"])):
            c = r["config"]
            edge = f"{c['edge']:.3g}" if "graded" in c["mesh"] else "-"
            print(f"{c['mesh']:>8} {c['size']:>6.3g} {edge:>6} {r['dofs']:>7} {r['setup_s'] + r['solve_s']:>7.1f} "
                  f"{r['newton_iterations']:>5} {r['energy']:>17.12e} {r['R_vert']:>8.4f} {r['R_grid']:>8.4f} "
                  f"{r['R_core']:>8.4f} {r['R_grid'] / fine['R_grid']:>11.4f} {r['R_core'] / fine['R_core']:>11.4f} "
                  f"{str(r['stable']):>6}")
            if "sheet2d" in r:
                s2 = r["sheet2d"]
                print(f"{'':>8} lift2d: 2D ({s2.get('curvature', 'c0ip')}) {s2['dofs']} dofs, {s2['newton_iterations']} Newton its "
                      f"({s2.get('outer_loops', '-')} outer loops), {s2.get('wall_time_setup', 0.0) + s2['wall_time_solve']:.1f} s; "
                      f"lift {r['lift']['wall_time']:.2f} s; 3D Newton {r['newton_iterations']} its, "
                      f"{r['wall_time_3d_solve']:.1f} s")
            if len(r.get("newton_iterations_per_step", [])) > 1:
                print(f"{'':>8} per continuation step: {r['newton_iterations_per_step']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", nargs="*", help="one configuration KEY=VALUE (keys: %s)" % ", ".join(DEFAULTS))
    ap.add_argument("--suite", choices=sorted(SUITES))
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args()
    if a.run is not None:
        cfg = dict(DEFAULTS)
        for kv in a.run:
            k, v = kv.split("=")
            if k not in DEFAULTS:
                raise SystemExit(f"unknown key {k!r}; use {sorted(DEFAULTS)}")
            cfg[k] = type(DEFAULTS[k])(v)
        rec = {"config": cfg, **(run_3d(cfg) if cfg["model"] == "3d" else run_2d(cfg))}
        from mpi4py import MPI

        rec["ranks"] = MPI.COMM_WORLD.size
        if MPI.COMM_WORLD.rank == 0:
            RESULTS.parent.mkdir(parents=True, exist_ok=True)
            with RESULTS.open("a") as f:
                f.write(json.dumps(rec, default=float) + "\n")
            print(json.dumps(rec, default=float), flush=True)
    elif a.suite:
        for cfg in SUITES[a.suite]:
            args = [f"{k}={v}" for k, v in cfg.items()]
            print(f"--- {a.suite}: {' '.join(args)}", flush=True)
            subprocess.run([sys.executable, __file__, "--run", *args], cwd=ROOT, check=False)
    if a.report:
        report()


if __name__ == "__main__":
    main()
