"""The cone (or the anticone) in 3D at two thicknesses on two meshes, beside the 2D models.

Scene: the built-in ``cone`` (disk of radius 1, azimuthal +1 defect with a hole of radius 0.05,
s0 = 1/2 → s = 0), the 3D slab (P3, 1 layer) solved by ``solver.run.Session``: at the thicker h from
the scene's default start (flat, continuation in s), then at the thinner h from that state
(continuation in h: the same kernels, a short Newton path). Each mesh is a ``--set`` list of domain
keys (uniform ``domain.size``, or graded towards the rim and the hole with ``domain.edge_size``).
The 2D free-thickness and paper's models are solved at the same h on the 2D default mesh of the
scene for comparison. Every solve's half-angle is fitted on the scene's measurement annulus
(``reference.half_angle_deg``), against the prediction 54.7356° (h → 0). ``--scene anticone``: the
radial defect's excess-angle cone instead, recorded by its fold count and largest latitude
(``reference.econe``) against the thin-limit 2-fold e-cone's.

One JSON line per solve is appended to ``benchmarks/results/cone3d/points.jsonl``; ``--report``
prints the table (Markdown). Run::

    nice .venv/bookworm/bin/python benchmarks/bench_cone3d.py --hs 0.1 0.05 0.025 --meshes "domain.size=0.25" \\
        "domain.size=0.25 domain.edge_size=0.1"
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
OUT = Path(os.environ.get("NB_CONE3D_OUT", ROOT / "benchmarks" / "results" / "cone3d" / "points.jsonl"))
QUIET = ["solver.verbose=false", "output.fields=false", "output.png=false"]


def _row(summary: dict, mesh: str, wall: float) -> dict:
    ref = summary.get("reference") or {}
    ec = ref.get("econe") or {}
    return {"scene": summary["scene"]["name"], "model": summary["model"], "h": summary["h"], "mesh": mesh,
            "dofs": summary["dofs"], "n_folds": ec.get("n_folds"), "latitude_max_deg": ec.get("latitude_max_deg"),
            "latitude_max_predicted_deg": ec.get("latitude_max_predicted_deg"),
            "start": summary["start"], "converged": summary["converged"], "stable": summary["stable"],
            "negative_eigenvalues": summary["negative_eigenvalues"],
            "newton_iterations": summary["newton_iterations"]["total"],
            "half_angle_deg": ref.get("half_angle_deg"), "half_angle_error_deg": ref.get("half_angle_error_deg"),
            "predicted_deg": (ref.get("prediction") or {}).get("half_angle_deg"), "annulus": ref.get("annulus"),
            "energy": summary["energy"]["total"], "wall_s": wall,
            "wall_solve_s": summary["wall_time_s"].get("solve"), "ranks": summary["ranks"]}


def _append(row: dict, comm) -> None:
    if comm.rank == 0:
        OUT.parent.mkdir(parents=True, exist_ok=True)
        with OUT.open("a") as f:
            f.write(json.dumps(row, default=float) + "\n")
    from nemablend.solver.mpiutils import print0

    print0(json.dumps(row, default=float), comm=comm)


def run_3d(scene: str, mesh: str, hs: list[float], comm) -> None:
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    hs = sorted(hs, reverse=True)
    sc = scn.load(scene, QUIET + ["model=3d", f"h={hs[0]!r}"] + mesh.split())
    t0 = time.perf_counter()
    with run.Session(sc, comm) as S:
        for h in hs:
            res = S.solve(h=h)
            _append(_row(res.summary, mesh, time.perf_counter() - t0), comm)
            t0 = time.perf_counter()
            if not res.converged:
                break


def run_2d(scene: str, model: str, hs: list[float], comm) -> None:
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    for h in hs:
        t0 = time.perf_counter()
        res = run.solve(scn.load(scene, QUIET + [f"model={model}", f"h={h!r}"]), comm=comm)
        _append(_row(res.summary, "2D default", time.perf_counter() - t0), comm)


def report() -> str:
    rows = [json.loads(line) for line in OUT.read_text().splitlines() if line.strip()] if OUT.exists() else []
    # a solve repeated (same model, h, mesh and start) counts once: the last one
    rows = list({(r.get("scene", "cone"), r["model"], r["h"], r["mesh"], r["start"]): r for r in rows}.values())
    lines = ["| scene | model | h | mesh | dofs | start | Newton its | half-angle | error | folds, latitude (thin limit) | stable | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r.get("scene", "cone"), r["model"] != "3d", -r["h"], r["mesh"])):
        d = r["dofs"]
        dofs = sum(d.values()) if isinstance(d, dict) else d
        ang = f"{r['half_angle_deg']:.3f}°" if r["half_angle_deg"] is not None else "–"
        err = f"{r['half_angle_error_deg']:+.3f}°" if r["half_angle_error_deg"] is not None else "–"
        fold = (f"{r['n_folds']}, {r['latitude_max_deg']:.2f}° ({r['latitude_max_predicted_deg']:.2f}°)"
                if r.get("n_folds") else "–")
        lines.append(f"| {r.get('scene', 'cone')} | {r['model']} | {r['h']} | {r['mesh']} | {dofs} | {r['start']} | "
                     f"{r['newton_iterations']} | {ang} | {err} | {fold} | {r['stable']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from mpi4py import MPI

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hs", type=float, nargs="+", default=[0.1, 0.05, 0.025])
    ap.add_argument("--hs2d", type=float, nargs="*", default=None, help="the 2D models' h (default: --hs)")
    ap.add_argument("--meshes", nargs="+", default=["domain.size=0.25", "domain.size=0.25 domain.edge_size=0.1"],
                    help="each a space-separated list of domain KEY=VALUE settings of one 3D mesh")
    ap.add_argument("--models2d", nargs="*", default=["2d-blended-free", "2d-blended"])
    ap.add_argument("--scene", default="cone", choices=["cone", "anticone"])
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args(argv)
    if a.report:
        print(report())
        return 0
    comm = MPI.COMM_WORLD
    for m in a.models2d:
        run_2d(a.scene, m, a.hs if a.hs2d is None else a.hs2d, comm)
    for mesh in a.meshes:
        run_3d(a.scene, mesh, a.hs, comm)
    if comm.rank == 0:
        print(report())
    return 0


if __name__ == "__main__":
    sys.exit(main())
