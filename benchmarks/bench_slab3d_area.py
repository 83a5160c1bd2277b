"""The 3D slab with an area-preserving mid-surface against the paper's 2D model, as h shrinks.

Scene: the ribbon segment [0, 1]×[0, 1] of the h-study (s₀ = 1/2 → s = 1, director m(y)); for each
point (one process per configuration, ``--run``) two scenes solved by the one path (``solver.run.Session``):

1. the paper's 2D model (``2d-blended``, P2, lifted Hessian, adaptive AL) on nx2d × nx2d cells from
   its analytic sphere zone;
2. the 3D slab with det F = 1 and det C_mid = 1 (``3d-area``, 2 layers, P3, q = 4 unless given),
   started from the lifted solution of the paper's 2D model on the same cells (``start.kind =
   "lift2d"``, ``discretisation.size2d`` = L/nx2d: the scene path solves that 2D sheet again for the
   lift, the same state as scene 1, checked in the record), solved by AL; certified (inertia at κ and
   10κ, measured on the session's live problem);
3. comparisons: energy per area (total and in the core window [0.2, 0.8]² — at ≥ 10h from the free
   edges, i.e. outside the 3D edge layer of width ~h), the 2D bending part h³∫f₃, the radius of the
   best sphere through the mid-surface vertices, the rms distance 3D–2D mid-surface after rigid
   alignment (3D vertices, 2D evaluated there), constraint residuals; the committed 2D free-thickness
   and paper points of the h-study (``benchmarks/results/thickness/points``) for reference.

The mid-surface penalty is the bulk's (κ_mid = κ) and its rule the energy's: a scene has no keys for
``kappa_mid`` and ``mid_quadrature``, so the rows of ``points.jsonl`` with ``kappa_mid`` ≠ κ or ``qm`` ≠ 0
(measured with the problem API before the scene path) are read by ``--report`` but not rerun.
``model=free`` is the control: the plain slab (``3d``) lifted from the 2D free-thickness model.

A JSON line per run is appended to ``benchmarks/results/slab3d_area/points.jsonl``; ``--report``
writes ``report.md`` (tables). ``--edge``: the flat patch's edge-layer coefficients, three
rectangle scenes (``3d-area``, uniform director, flat start and continuation in s).

    .venv/bookworm/bin/python benchmarks/bench_slab3d_area.py --run h=0.01 size=0.1
    .venv/bookworm/bin/python benchmarks/bench_slab3d_area.py --edge     # edge-layer coefficients (patch)
    .venv/bookworm/bin/python benchmarks/bench_slab3d_area.py --report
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
OUT = Path(os.environ.get("NEMABLEND_AREA_BENCH", ROOT / "benchmarks" / "results" / "slab3d_area"))
DEFAULTS = {"h": 0.01, "size": 0.1, "layers": 2, "degree": 3, "q": 4, "qm": 0, "kappa": 1000.0,
            "kappa_mid": 1000.0, "nx2d": 20, "L": 1.0, "model": "area", "tag": ""}
WINDOW = (0.2, 0.8, 0.2, 0.8)
F1_PAPER, F1_FREE = 5.464101615137754, 5.451361778496420


def committed(model: str, h: float) -> dict | None:
    """The h-study's committed 2D point (model "2d-blended" or "2d-blended-free") at h, if any."""
    p = ROOT / "benchmarks" / "results" / "thickness" / "points" / f"{model}_h{h:g}" / "summary.json"
    if not p.exists():
        return None
    d = json.loads(p.read_text())
    return {"per_area": d["energy"]["per_area"], "bending": d["energy"]["bending"],
            "R": d["midsurface"].get("sphere_radius"), "cells": [d["scene"]["nx"], d["scene"]["ny"]]}


QUIET = ["solver.verbose=false", "output.fields=false", "output.png=false"]


def scene_2d(cfg: dict):
    """The 2D model of a configuration: the paper's (``area``) or the free-thickness one (``free``)."""
    from nemablend.solver import scene as scn

    n = int(cfg["nx2d"])
    return scn.load("ribbon-segment", QUIET + [
        f"h={cfg['h']}", f"domain.length={float(cfg['L'])}", f"domain.cells=[{n + n % 2}, {n}]",
        f"model={'2d-blended-free' if cfg['model'] == 'free' else '2d-blended'}", "discretisation.degree=2",
        "solver.max_it=400", "start.kind=sphere"])


def scene_3d(cfg: dict):
    """The slab of a configuration (``3d-area``; ``free``: ``3d``) lifted from the 2D model on nx2d cells."""
    from nemablend.solver import scene as scn

    if int(cfg["qm"]) != 0 or float(cfg["kappa_mid"]) != float(cfg["kappa"]):
        raise SystemExit(f"qm={cfg['qm']}, kappa_mid={cfg['kappa_mid']}: a scene's mid-surface constraint has the "
                         f"bulk's penalty (kappa_mid = kappa = {cfg['kappa']}) and the energy's rule (qm=0); those rows "
                         "were measured with the problem API before the scene path")
    return scn.load("ribbon-segment", QUIET + [
        f"h={cfg['h']}", f"domain.length={float(cfg['L'])}", f"domain.size={float(cfg['size'])}",
        f"model={'3d' if cfg['model'] == 'free' else '3d-area'}", f"discretisation.layers={int(cfg['layers'])}",
        f"discretisation.degree={int(cfg['degree'])}", f"discretisation.quadrature={int(cfg['q'])}",
        f"discretisation.kappa={float(cfg['kappa'])}", "start.kind=lift2d",
        f"discretisation.size2d={float(cfg['L']) / int(cfg['nx2d'])}"])


def run(cfg: dict) -> dict:
    from mpi4py import MPI

    from nemablend.solver import diagnostics
    from nemablend.solver import run as runner
    from nemablend.solver.sheet2d import shape_diagnostics
    from nemablend.solver.slab3d import eval_on_other_mesh
    from nemablend.solver.slab3d_area import sheet_window_energy, slab_window_energy

    comm = MPI.COMM_WORLD
    if cfg["model"] not in ("area", "free"):
        raise SystemExit(f"model={cfg['model']!r}: area | free")
    free = cfg["model"] == "free"  # control: the plain slab (det F = 1 only) vs the 2D free-thickness model
    sc3 = scene_3d(cfg)  # refused before anything is solved
    t0 = time.perf_counter()
    with runner.Session(scene_2d(cfg), comm) as S2:
        t_setup2 = time.perf_counter() - t0
        s2 = S2.solve().summary
        if not s2["converged"]:
            raise SystemExit(f"the 2D solve failed: {s2['failure']}")
        P2 = S2.problem
        rec2 = {"model": s2["model"], "cells": s2["mesh"]["cells"], "dofs": s2["dofs"]["y"],
                "newton_iterations": s2["newton_iterations"]["total"], "stable": s2["stable"],
                "negative_eigenvalues": s2["negative_eigenvalues"], "energies": P2.energies(),
                "constraint_residual": P2.constraint_residual(), "wall_time_setup": t_setup2,
                "wall_time_solve": s2["wall_time_s"]["solve"]}
        try:
            rec2["R"] = shape_diagnostics(P2)["midsurface"]["sphere_radius"]
        except ValueError:  # flat (h above the segment's critical thickness): no finite sphere
            rec2["R"] = float("inf")
        rec2["window"] = sheet_window_energy(P2, WINDOW)
        t2d = time.perf_counter() - t0
        t1 = time.perf_counter()
        with runner.Session(sc3, comm) as S3:
            t_setup = time.perf_counter() - t1
            s3 = S3.solve().summary
            if not s3["converged"]:
                raise SystemExit(f"the 3D solve failed: {s3['failure']}")
            prob = S3.problem
            lift2d = s3["start_sheet2d"]
            # the lift's own 2D solve (same scene, same start): the state compared with below
            lift2d["energy_minus_2d"] = lift2d["energy"] - rec2["energies"]["total"]
            t_solve = s3["wall_time_s"]["solve"] - lift2d["wall_time_solve"]  # the lift and the 3D solve
            neg10, null10 = prob.inertia(10.0)
            # which penalty's 10x makes pivots negative (both are pointwise penalties whose g·g'' term is indefinite)
            if free:  # the plain slab has no mid-surface term: its "mid only" count is the count at κ
                neg10_mid = prob.newton.inertia()[0]
            else:
                k0 = float(prob.kappa_mid.value)
                prob.kappa_mid.value = 10 * k0
                neg10_mid = prob.newton.inertia()[0]
                prob.kappa_mid.value = k0
            k0 = float(prob.kappa.value)
            prob.kappa.value = 10 * k0
            neg10_bulk = prob.newton.inertia()[0]
            prob.kappa.value = k0
            d, ref, deff = prob.diagnostics(samples=np.array([[0.5, 0.5], [0.5, 0.25], [0.5, 0.75]]))
            ew, aw = slab_window_energy(prob, WINDOW)
            # distance 3D – 2D after rigid alignment (3D mid-surface vertices; the 2D surface evaluated there)
            Y2 = eval_on_other_mesh(P2.y, np.column_stack([ref, np.zeros(len(ref))]), comm)
            al = diagnostics.rigid_align(deff, Y2)
            A = prob.area
            E3 = d["energy"]["total"]
            e2 = rec2["energies"]
            mid = d["mid_constraint"] if not free else {"facet_mean_max": float("nan"), "area_ratio": float("nan")}
            out = {**cfg, "dofs": d["dofs"], "newton_iterations": s3["newton_iterations"]["total"],
                   "al_outer": prob.al_iterations, "stable": bool(s3["stable"]),
                   "negative_eigenvalues": s3["negative_eigenvalues"],
                   "negative_eigenvalues_10kappa": neg10, "null_10kappa": null10,
                   "negative_eigenvalues_10kappa_mid_only": neg10_mid, "negative_eigenvalues_10kappa_bulk_only": neg10_bulk,
                   "wall_2d": t2d, "wall_setup_3d": t_setup, "wall_solve_3d": t_solve, "lift": lift2d["lift"],
                   "lift2d_sheet": lift2d, "E3d": E3, "E3d_per_area": E3 / A, "area": A,
                   "E2d_paper_per_area": e2["total"] / A, "E2d_paper_bending_per_area": e2["bending"] / A,
                   "E2d_paper_stretching_per_area": e2["stretching"] / A, "rec2d": rec2,
                   "window_3d": [ew, aw], "window_2d": rec2["window"],
                   "R3d": d["midsurface"]["sphere_radius"], "R2d_paper": rec2["R"],
                   "sphere_rms_3d": d["midsurface"]["sphere_rms"],
                   "dist_3d_2d_rms": al["rms"], "dist_3d_2d_max": al["max"],
                   "det_F": d["det_F"], "constraint_residual": d["constraint_residual"],
                   "mid_constraint": mid, "support_reaction_max": d["support_reaction_max"],
                   "thickness_profiles": [{k: p[k] for k in ("x", "y", "thickness_stretch", "phi_prime0")}
                                          for p in d["thickness_profiles"]],
                   "committed_paper": committed("2d-blended", cfg["h"]), "committed_free": committed("2d-blended-free", cfg["h"]),
                   "al_history": prob.history, "scene_keys": {"2d": s2["scene"]["key"], "3d": s3["scene"]["key"]}}
    return out


def edge_coefficients(size: float = 0.25, h: float = 0.1, degree: int = 2) -> dict:
    """The edge-layer energy of the flat constrained patch (uniform director; the 2D model is exact there).

    (E₃D − h f₁_paper|S|)/h² on the unit square (θ = 0.3) and on the 2×1 rectangle with m along x and
    along y; the two rectangle values give the coefficients per unit edge length with m along (c_t) and
    across (c_n) the edge: 4c_t + 2c_n and 2c_t + 4c_n. Each patch is a rectangle scene (``3d-area``,
    2 layers, flat start, continuation in s from step 0.25).
    """
    from nemablend.forms.energies import AREA_PRESERVING, min_stretching_density
    from nemablend.solver import run as runner
    from nemablend.solver import scene as scn

    f1p = float(min_stretching_density(0.5, 1.0, AREA_PRESERVING))
    out = {"size": size, "h": h, "degree": degree, "runs": []}
    for L, th in ((1.0, 0.3), (2.0, 0.0), (2.0, np.pi / 2)):
        sc = scn.load("ribbon-segment", QUIET + [
            "model=3d-area", f"h={h}", "s0=0.5", "s=1.0", "domain.kind=rectangle", f"domain.length={L}",
            "domain.width=1.0", f"domain.size={size}", "director.kind=uniform", f"director.angle_deg={float(np.degrees(th))!r}",
            f"discretisation.degree={degree}", "discretisation.layers=2", "start.kind=flat", "continuation.step=0.25"])
        with runner.Session(sc) as S:
            s = S.solve().summary
            if not s["converged"]:
                raise SystemExit(f"the patch L = {L}, theta = {th} failed: {s['failure']}")
            E = S.problem.energies()["total"]
            out["runs"].append({"L": L, "theta": th, "energy": E, "coef_per_area_h2": (E - h * f1p * L) / h ** 2,
                                "stable": bool(s["stable"]), "mid": S.problem.mid_residual(),
                                "newton_iterations": s["newton_iterations"]["total"]})
    a0, a90 = out["runs"][1]["coef_per_area_h2"], out["runs"][2]["coef_per_area_h2"]
    ct, cn = np.linalg.solve([[4.0, 2.0], [2.0, 4.0]], [a0, a90])
    out["c_tangent"], out["c_normal"] = float(ct), float(cn)
    out["ribbon_segment_prediction"] = float(2 * (ct + cn))  # y = 0: tangent, y = 1: normal, ends: a mix
    return out


def parse(items: list[str]) -> dict:
    cfg = dict(DEFAULTS)
    for it in items:
        k, v = it.split("=", 1)
        if k not in cfg:
            raise SystemExit(f"unknown key {k!r} (keys: {sorted(cfg)})")
        cfg[k] = type(DEFAULTS[k])(v) if not isinstance(DEFAULTS[k], str) else v
    return cfg


def fmt(x, p=4):
    return "–" if x is None else (f"{x:.{p}g}" if isinstance(x, float) else str(x))


def report() -> str:
    rows = [json.loads(l) for l in (OUT / "points.jsonl").read_text().splitlines() if l.strip()]
    lines = ["# 3D area-preserving slab vs the paper's 2D model (segment L = 1, s0 = 1/2, s = 1)", "",
             "Rows `area`: the 3D slab with det C_mid = 1 against the paper's 2D model (\"blended\"); rows `free` "
             "(control): the plain 3D slab (det F = 1 only, same mesh, 2 layers) against the 2D free-thickness "
             "model. ΔE = E/A(3D) − E/A(2D, same run); B = h³∫f₃/A (the 2D bending part); core = the window "
             "[0.2, 0.8]² (energy per area of the cells inside it, same window in 2D and 3D); "
             "E3D − free − hΔf₁: against the committed 2D free-thickness point of the h-study; "
             "neg. pivots at 10κ: both penalties ×10 (mid only / bulk only).", "",
             "| model | h | size | mid rule | κ_mid | dofs u | its (AL) | wall 3D s | E/A 3D | E/A 2D | ΔE | ΔE/h² | ΔE/B | "
             "core ΔE | core ΔE/B | E3D − free − hΔf₁ | R 3D | R 2D | dist rms | max mean g | max J−1 | "
             "area ratio | neg. pivots (κ; 10κ: both, mid, bulk) |",
             "|" + "---|" * 23]
    for r in sorted(rows, key=lambda r: (r.get("model", "area"), -r["h"], -r["size"], r["qm"], r["kappa_mid"])):
        h = r["h"]
        model = r.get("model", "area")
        dE = r["E3d_per_area"] - r["E2d_paper_per_area"]
        B = r["E2d_paper_bending_per_area"]
        ew, aw = r["window_3d"]
        e2w, a2w = r["window_2d"]
        cdE = ew / aw - e2w / a2w
        fr = r.get("committed_free")
        dfree = (r["E3d_per_area"] - fr["per_area"] - h * (F1_PAPER - F1_FREE)) if fr and model == "area" else None
        rel = (lambda x: fmt(x / B, 3)) if B > 1e-12 else (lambda x: "– (flat)")
        mc = r["mid_constraint"]
        piv = (f"{r['negative_eigenvalues']}; {r['negative_eigenvalues_10kappa']}, "
               f"{r.get('negative_eigenvalues_10kappa_mid_only', '–')}, {r.get('negative_eigenvalues_10kappa_bulk_only', '–')}")
        lines.append(" | ".join(["", model, fmt(h), fmt(r["size"], 3), ("–" if model != "area" else "centroid" if r["qm"] == 1 else f"mean (q={r['qm'] or r['q']})"),
                                 fmt(r["kappa_mid"]) if model == "area" else "–",
                                 str(r["dofs"]["u"]), f"{r['newton_iterations']} ({r['al_outer']})",
                                 fmt(r["wall_solve_3d"], 3), f"{r['E3d_per_area']:.10f}",
                                 f"{r['E2d_paper_per_area']:.10f}", f"{dE:.3e}", fmt(dE / h ** 2, 3), rel(dE),
                                 f"{cdE:.3e}", rel(cdE), fmt(dfree, 3), fmt(r["R3d"]), fmt(r["R2d_paper"]),
                                 fmt(r["dist_3d_2d_rms"], 3),
                                 "–" if model != "area" else f"{mc['facet_mean_max']:.1e}",
                                 f"{r['constraint_residual']['centroid_max']:.1e}",
                                 "–" if model != "area" else f"{mc['area_ratio']:.10f}", piv, ""]).strip())
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", nargs="*", help="key=value overrides of " + json.dumps(DEFAULTS))
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--edge", action="store_true", help="edge-layer coefficients of the flat patch (edge.json)")
    a = ap.parse_args()
    if a.run is not None:
        from mpi4py import MPI

        cfg = parse(a.run)
        out = run(cfg)
        if MPI.COMM_WORLD.rank == 0:
            OUT.mkdir(parents=True, exist_ok=True)
            with open(OUT / "points.jsonl", "a") as f:
                f.write(json.dumps(out, default=float) + "\n")
            print(json.dumps({k: out[k] for k in ("h", "size", "E3d_per_area", "E2d_paper_per_area", "R3d",
                                                   "R2d_paper", "dist_3d_2d_rms", "newton_iterations")}))
    if a.edge:
        out = edge_coefficients()
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "edge.json").write_text(json.dumps(out, indent=1, default=float))
        print(json.dumps({k: out[k] for k in ("c_tangent", "c_normal", "ribbon_segment_prediction")}))
    if a.report:
        txt = report()
        (OUT / "report.md").write_text(txt)
        print(txt)


if __name__ == "__main__":
    main()
