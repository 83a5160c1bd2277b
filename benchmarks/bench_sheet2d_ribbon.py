"""The sphere ribbon with the 2D models: mesh × h table against the analytic h → 0 zone.

For each model (the paper's ``blended``, det C = 1; ``blended-free``) and each mesh (nx × ny
cells, P2, lifted Hessian), the full ribbon [0, ℓ] × [0, 1] is solved for a decreasing sequence
of half-thicknesses h by continuation in h (each solve starts from the previous h's minimiser;
the first from the model's analytic zone plus the seeded perturbation). Every point records:

- energy per area and per unit h against the analytic stretching energy f1 (its h → 0 limit),
  and the next term ``(E − h f1 A)/h^3`` against the analytic bending energy ``f3 A``;
- the fitted sphere radius against the analytic R, the shape error (rms / max after rigid
  alignment) against the analytic zone;
- the theorema egregium: ``||K_h − K_eg|| / ||K_eg||`` (all of S and y < 0.9);
- Newton iterations, wall time, the stability certificate.

Points are appended to ``benchmarks/results/sheet2d_ribbon/points.jsonl`` as they finish and are
skipped when the script is rerun (resumable). ``--report`` prints the tables and fitted rates.

Run: ``nice .venv/bookworm/bin/python benchmarks/bench_sheet2d_ribbon.py --model blended --ny 6 12``
"""
from __future__ import annotations

import argparse
import json
import sys
import time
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


def series(model: str, ny: int, hs: list[float], max_it: int) -> None:
    from mpi4py import MPI

    from nemablend.forms.ribbon import SphereRibbon
    from nemablend.solver.mpiutils import print0
    from nemablend.solver.newton import NewtonError, NewtonOptions
    from nemablend.solver.sheet2d import (MODELS, Sheet2D, Sheet2DOptions, egregium_norms, ribbon_mesh, ribbon_support,
                                shape_diagnostics)

    comm = MPI.COMM_WORLD
    em = MODELS[model][0]
    ref = SphereRibbon(0.5, 1.0, model=em)
    nx = 2 * int(round(ref.ell * ny / 2))
    done = {key(r) for r in load()}
    todo = [h for h in hs if (model, nx, ny, h) not in done]
    if not todo:
        return
    msh = ribbon_mesh(comm, ref.ell, nx, ny)
    opts = Sheet2DOptions(model=model, h=hs[0], curvature="lifted", prefix=f"br2_{model}_{ny}_",
                          newton=NewtonOptions(max_it=max_it, verbose=False))
    P = Sheet2D(msh, opts, support=ribbon_support(ref.ell))
    P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=1e-3, seed=2026)
    A = ref.ell
    h_prev = hs[0]
    for h in hs:
        if P.constrained:  # the multiplier is a membrane stress ∝ h: rescale it for the next start
            P.lam.x.array[:] *= h / h_prev
        P.h.value = h
        h_prev = h
        t0 = time.perf_counter()
        try:
            res = P.solve(f"ribbon {model} {nx}x{ny} h={h}")
        except NewtonError as err:
            print0(f"FAILED {model} {nx}x{ny} h={h}: {err}", comm=comm)
            break
        wall = time.perf_counter() - t0
        if (model, nx, ny, h) in done:
            continue
        en = P.energies()
        shp = shape_diagnostics(P, ref)
        msc = ref.dilation ** 2
        eg = egregium_norms(P, ref.lambda1, metric_scale=msc)
        egi = egregium_norms(P, ref.lambda1, exclude_top=0.1, metric_scale=msc)
        Eref = ref.energy(h)
        f1A, f3A = Eref["stretching"] / h, Eref["bending"] / h ** 3
        row = {"model": model, "nx": nx, "ny": ny, "h": h, "dofs": P.dofs()["y"], "newton_iterations": res.iterations,
               "wall_s": wall, "stable": res.stable, "negative_pivots": res.negative_eigenvalues,
               "energy": en["total"], "energy_per_area": en["total"] / A,
               "f1_h": en["total"] / (h * A), "f1_exact": f1A / A,
               "next_term_over_h3": (en["total"] - h * f1A) / h ** 3, "f3A_exact": f3A,
               "R": shp["midsurface"]["sphere_radius"], "R_exact": ref.R,
               "sphere_rms": shp["midsurface"]["sphere_rms"],
               "shape_rms": shp["shape_error"]["rms"], "shape_max": shp["shape_error"]["max"],
               "egregium_l2": eg["l2_relative"], "egregium_l2_y<0.9": egi["l2_relative"],
               "K_h_mean": eg["K_h_mean"], "K_eg_mean": eg["K_egregium_mean"],
               "constraint": P.constraint_residual()}
        if comm.rank == 0:
            OUT.parent.mkdir(parents=True, exist_ok=True)
            with OUT.open("a") as f:
                f.write(json.dumps(row, default=float) + "\n")
        print0(json.dumps(row, default=float), comm=comm)
    P.destroy()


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
