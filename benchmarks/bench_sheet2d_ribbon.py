"""The sphere ribbon with the 2D models: mesh × h table against the analytic h → 0 zone.

For each model (the paper's ``blended``, det C = 1; ``blended-free``) and each mesh (nx × ny
cells, P2, lifted Hessian), the full ribbon [0, ℓ] × [0, 1] is solved for a decreasing sequence
of half-thicknesses h by continuation in h. Every problem comes from the built-in ``ribbon`` scene
(:func:`ribbon_scene`) through one :class:`nemablend.solver.run.Session` per (model, ny): its first
solve is the scene's start (the model's analytic zone plus the seeded perturbation; for the paper's
model the AL's first multiplier is the zone's), each later one starts from the previous h's
minimiser (``Session.solve(h=...)``: the multiplier scaled with h, nothing recompiled). Every point
records, from the solve's summary (docs/outputs.md):

- energy per area and per unit h against the analytic stretching energy f1 (its h → 0 limit),
  and the next term ``(E − h f1 A)/h^3`` against the analytic bending energy ``f3 A``;
- the fitted sphere radius against the analytic R, the shape error (rms / max after rigid
  alignment) against the analytic zone;
- the theorema egregium: ``||K_h − K_eg|| / ||K_eg||`` (all of S and y < 0.9);
- Newton iterations, wall time (``wall_s``: the summary's ``solve`` phase, without compilation), the
  stability certificate; ``start`` and ``continuation_steps`` (steps in h: 1 unless a step was halved).

Rows written before the scene path (no ``start`` field) started the paper's model at λ = 0 and timed
the first solve with the Newton's compilation: their minimisers are the same, their iteration
counts and first wall times are not comparable with later rows.

Points are appended to ``benchmarks/results/sheet2d_ribbon/points.jsonl`` as they finish and are
skipped when the script is rerun (resumable). ``--report`` prints the tables and fitted rates.

Run: ``nice .venv/bookworm/bin/python benchmarks/bench_sheet2d_ribbon.py --model blended --ny 6 12``
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

OUT = Path(__import__("os").environ.get("NB_RIBBON_OUT", Path(__file__).resolve().parent / "results" / "sheet2d_ribbon" / "points.jsonl"))
H_DEFAULT = (0.02, 0.014, 0.01, 0.007, 0.005, 0.0035, 0.0025)


def load() -> list[dict]:
    if not OUT.exists():
        return []
    return [json.loads(line) for line in OUT.read_text().splitlines() if line.strip()]


def key(r: dict) -> tuple:
    return (r["model"], r["nx"], r["ny"], r["h"])


def ribbon_scene(model: str, ny: int, h: float, max_it: int):
    """The built-in ``ribbon`` scene with the table's settings: the model, h, nx × ny cells (nx =
    2·round(ℓ ny / 2), square-ish cells), P2 lifted Hessian, quiet Newton, no figure or fields."""
    from nemablend.solver import run, scene

    sets = [f"model=2d-{model}", f"h={h}", 'discretisation.curvature="lifted"', f"solver.max_it={max_it}",
            "solver.verbose=false", "output.fields=false", "output.png=false"]
    sc = scene.load("ribbon", sets)
    nx = 2 * int(round(run.domain_length(sc) * ny / 2))
    return scene.load("ribbon", sets + [f"domain.cells=[{nx}, {ny}]"])


def row(summary: dict, P) -> dict:
    """One table row from a solve's summary (docs/outputs.md); the full constraint residual (the summary
    holds only its L2 norm for an unconstrained model) from the live problem ``P``."""
    s = summary
    h, ref, mid = s["h"], s["reference"], s["midsurface"]
    eref, err, eg = ref["energy"], ref["errors"], s["theorema_egregium"]
    A = eref["area"]
    nx, ny = s["scene"]["resolved"]["domain"]["cells"]
    E = s["energy"]["total"]
    f1A, f3A = eref["stretching"] / h, eref["bending"] / h ** 3
    return {"model": s["model"].removeprefix("2d-"), "nx": nx, "ny": ny, "h": h, "dofs": s["dofs"]["y"],
            "newton_iterations": s["newton_iterations"]["total"], "wall_s": s["wall_time_s"]["solve"],
            "stable": s["stable"], "negative_pivots": s["negative_eigenvalues"],
            "energy": E, "energy_per_area": E / A, "f1_h": E / (h * A), "f1_exact": f1A / A,
            "next_term_over_h3": (E - h * f1A) / h ** 3, "f3A_exact": f3A,
            "R": mid["sphere_radius"], "R_exact": ref["ribbon"]["R"], "sphere_rms": mid["sphere_rms"],
            "shape_rms": err["shape_rms"], "shape_max": err["shape_max"],
            "egregium_l2": eg["all"]["l2_relative"], "egregium_l2_y<0.9": eg["y<0.9"]["l2_relative"],
            "K_h_mean": eg["all"]["K_h_mean"], "K_eg_mean": eg["all"]["K_egregium_mean"],
            "constraint": P.constraint_residual(),
            "start": s["start"], "continuation_steps": s["continuation_steps"]}


def series(model: str, ny: int, hs: list[float], max_it: int) -> None:
    """One session per (model, ny): the first h from the scene's start, each later one from the state held."""
    from mpi4py import MPI

    from nemablend.solver import run
    from nemablend.solver.mpiutils import print0

    comm = MPI.COMM_WORLD
    sc = ribbon_scene(model, ny, hs[0], max_it)
    nx = sc.domain.cells[0]
    done = {key(r) for r in load()}
    if all((model, nx, ny, h) in done for h in hs):
        return
    with run.Session(sc, comm) as S:
        for h in hs:
            res = S.solve(h=h)  # the first: the scene's start (the analytic zone); then continuation in h
            if not res.converged:
                print0(f"FAILED {model} {nx}x{ny} h={h}: {res.summary['failure']['reason']}", comm=comm)
                break
            if (model, nx, ny, h) in done:
                continue
            r = row(res.summary, S.problem)
            if comm.rank == 0:
                OUT.parent.mkdir(parents=True, exist_ok=True)
                with OUT.open("a") as f:
                    f.write(json.dumps(r, default=float) + "\n")
            print0(json.dumps(r, default=float), comm=comm)


def report() -> None:
    rows = load()
    from nemablend.solver.study import fit_slope

    for model in sorted({r["model"] for r in rows}):
        sel = sorted((r for r in rows if r["model"] == model), key=lambda r: (r["ny"], -r["h"]))
        print(f"\n### {model}\n")
        print("| ny | nx | dofs | h | its | wall s | E/(hA) − f1 | (E − h f1 A)/h³ / f3A | R (exact {:.4f}) | shape rms | "
              "‖K_h − K_eg‖ (y<0.9) | stable |".format(sel[0]["R_exact"]))
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sel:
            print(f"| {r['ny']} | {r['nx']} | {r['dofs']} | {r['h']} | {r['newton_iterations']} | {r['wall_s']:.0f} | "
                  f"{r['f1_h'] - r['f1_exact']:.3e} | {r['next_term_over_h3'] / r['f3A_exact']:.4f} | {r['R']:.4f} | "
                  f"{r['shape_rms']:.3e} | {r['egregium_l2_y<0.9']:.3f} | {r['stable']} |")
        # mesh convergence at fixed h: successive differences between the ny levels (each ny doubles)
        print("\nmesh convergence at fixed h (ny → 2ny differences; order = log2 of their ratio):")
        for h in sorted({r["h"] for r in sel}, reverse=True):
            lv = sorted((r for r in sel if r["h"] == h), key=lambda r: r["ny"])
            if len(lv) < 2:
                continue
            for name, f in (("E/(hA)", lambda r: r["f1_h"]), ("R", lambda r: r["R"]),
                            ("shape rms", lambda r: r["shape_rms"])):
                d = [f(b) - f(a) for a, b in zip(lv[:-1], lv[1:])]
                order = (f"{np.log2(abs(d[-2] / d[-1])):.2f}" if len(d) >= 2 and d[-1] != 0 else "–")
                print(f"  h = {h}: {name}: " + ", ".join(f"ny {a['ny']}→{b['ny']}: {x:+.3e}" for a, b, x in
                                                     zip(lv[:-1], lv[1:], d)) + f"; order {order}")
        for ny in sorted({r["ny"] for r in sel}):
            s = [r for r in sel if r["ny"] == ny]
            if len(s) >= 3:
                hs = np.array([r["h"] for r in s])
                for name, vals in (("shape rms", [r["shape_rms"] for r in s]),
                                   ("R - R_exact", [r["R"] - r["R_exact"] for r in s])):
                    fit = fit_slope(hs, np.abs(vals))
                    print(f"ny = {ny}: slope of {name} in h over the three smallest h: {fit['slope']:.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="blended", choices=["blended", "blended-free"])
    p.add_argument("--ny", type=int, nargs="+", default=[6, 12])
    p.add_argument("--h", type=float, nargs="+", default=list(H_DEFAULT))
    p.add_argument("--max-it", type=int, default=1500)
    p.add_argument("--report", action="store_true")
    a = p.parse_args()
    if a.report:
        report()
        return
    for ny in a.ny:
        series(a.model, ny, sorted(a.h, reverse=True), a.max_it)
    report()


if __name__ == "__main__":
    main()
