"""The 3D slab with an area-preserving mid-surface against the paper's 2D model, as h shrinks.

Scene: the ribbon segment [0, 1]×[0, 1] of the h-study (s₀ = 1/2 → s = 1, director m(y)); for each
point (one process per configuration, ``--run``):

1. the paper's 2D model (``Sheet2D`` "blended", P2, lifted Hessian, adaptive AL) on nx2d × nx2d
   cells from its analytic sphere zone (``solver.slab3d_area.sheet2d_paper_ribbon``);
2. the 3D slab with det F = 1 and det C_mid = 1 (``solver.slab3d_area.AreaSlabProblem``, 2 layers,
   P3, q = 4 unless given), started from the lifted 2D solution, solved by AL; certified (inertia at
   κ and 10κ);
3. comparisons: energy per area (total and in the core window [0.2, 0.8]² — at ≥ 10h from the free
   edges, i.e. outside the 3D edge layer of width ~h), the 2D bending part h³∫f₃, the radius of the
   best sphere through the mid-surface vertices, the rms distance 3D–2D mid-surface after rigid
   alignment (3D vertices, 2D evaluated there), constraint residuals; the committed 2D free-thickness
   and paper points of the h-study (``benchmarks/results/thickness/points``) for reference.

A JSON line per run is appended to ``benchmarks/results/slab3d_area/points.jsonl``; ``--report``
writes ``report.md`` (tables).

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


def run(cfg: dict) -> dict:
    from mpi4py import MPI

    from nemablend.solver import diagnostics
    from nemablend.solver.slab3d import eval_on_other_mesh
    from nemablend.solver.slab3d_area import AreaSlabOptions, area_ribbon_problem, sheet_window_energy, slab_window_energy
    from nemablend.solver.lift import sheet2d_paper_ribbon
    from nemablend.solver.sheet2d import shape_diagnostics

    comm = MPI.COMM_WORLD
    h, L = cfg["h"], cfg["L"]
    t0 = time.perf_counter()
    free = cfg["model"] == "free"  # control: the plain slab (det F = 1 only) vs the 2D free-thickness model
    P2, rec2 = sheet2d_paper_ribbon(L, h, 0.5, 1.0, int(cfg["nx2d"]), int(cfg["nx2d"]), comm=comm,
                                    model="blended-free" if free else "blended")
    try:
        rec2["R"] = shape_diagnostics(P2)["midsurface"]["sphere_radius"]
    except ValueError:  # flat (h above the segment's critical thickness): no finite sphere
        rec2["R"] = float("inf")
    rec2["window"] = sheet_window_energy(P2, WINDOW)
    t2d = time.perf_counter() - t0
    opts = AreaSlabOptions(h=h, degree=int(cfg["degree"]), quadrature=int(cfg["q"]), kappa=cfg["kappa"],
                           kappa_mid=cfg["kappa_mid"], mid_quadrature=int(cfg["qm"]) or None, verbose=True,
                           prefix="area3d_")
    t1 = time.perf_counter()
    if free:
        from nemablend.solver.slab3d import SlabOptions, ribbon_problem

        fo = {k: getattr(opts, k) for k in ("h", "degree", "quadrature", "kappa", "verbose")}
        prob = ribbon_problem(L, cfg["size"], int(cfg["layers"]), SlabOptions(**fo, prefix="free3d_"), comm=comm)
        prob.kappa_mid = dolfinx_constant(prob, 1.0)  # a dummy: the plain slab has no mid-surface term
        prob.mid_residual = lambda: {"facet_mean_max": float("nan"), "area_ratio": float("nan")}
    else:
        prob = area_ribbon_problem(L, cfg["size"], int(cfg["layers"]), opts, comm=comm)
    t_setup = time.perf_counter() - t1
    t1 = time.perf_counter()
    lift = prob.start_from_sheet(P2.y)
    res = prob.solve_step("area3d")
    t_solve = time.perf_counter() - t1
    neg10, null10 = prob.inertia(10.0)
    # which penalty's 10x makes pivots negative (both are pointwise penalties whose g·g'' term is indefinite)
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
    out = {**cfg, "dofs": d["dofs"], "newton_iterations": res.iterations, "al_outer": prob.al_iterations,
           "stable": bool(res.stable), "negative_eigenvalues": res.negative_eigenvalues,
           "negative_eigenvalues_10kappa": neg10, "null_10kappa": null10,
           "negative_eigenvalues_10kappa_mid_only": neg10_mid, "negative_eigenvalues_10kappa_bulk_only": neg10_bulk,
           "wall_2d": t2d, "wall_setup_3d": t_setup, "wall_solve_3d": t_solve, "lift": lift,
           "E3d": E3, "E3d_per_area": E3 / A, "area": A,
           "E2d_paper_per_area": e2["total"] / A, "E2d_paper_bending_per_area": e2["bending"] / A,
           "E2d_paper_stretching_per_area": e2["stretching"] / A, "rec2d": rec2,
           "window_3d": [ew, aw], "window_2d": rec2["window"],
           "R3d": d["midsurface"]["sphere_radius"], "R2d_paper": rec2["R"],
           "sphere_rms_3d": d["midsurface"]["sphere_rms"],
           "dist_3d_2d_rms": al["rms"], "dist_3d_2d_max": al["max"],
           "det_F": d["det_F"], "constraint_residual": d["constraint_residual"],
           "mid_constraint": d.get("mid_constraint", prob.mid_residual()), "support_reaction_max": d["support_reaction_max"],
           "thickness_profiles": [{k: p[k] for k in ("x", "y", "thickness_stretch", "phi_prime0")}
                                  for p in d["thickness_profiles"]],
           "committed_paper": committed("2d-blended", h), "committed_free": committed("2d-blended-free", h),
           "al_history": prob.history}
    P2.destroy()
    prob.destroy()
    return out


def edge_coefficients(size: float = 0.25, h: float = 0.1, degree: int = 2) -> dict:
    """The edge-layer energy of the flat constrained patch (uniform director; the 2D model is exact there).

    (E₃D − h f₁_paper|S|)/h² on the unit square (θ = 0.3) and on the 2×1 rectangle with m along x and
    along y; the two rectangle values give the coefficients per unit edge length with m along (c_t) and
    across (c_n) the edge: 4c_t + 2c_n and 2c_t + 4c_n.
    """
    from nemablend import meshes
    from nemablend.forms.energies import AREA_PRESERVING, min_stretching_density
    from nemablend.solver.slab3d_area import AreaSlabOptions, AreaSlabProblem

    f1p = float(min_stretching_density(0.5, 1.0, AREA_PRESERVING))
    out = {"size": size, "h": h, "degree": degree, "runs": []}
    for L, th in ((1.0, 0.3), (2.0, 0.0), (2.0, np.pi / 2)):
        md = meshes.slab_3d(meshes.rectangle_triangulation(L, 1.0, size), layers=2, h=1.0)
        p = AreaSlabProblem(md, th, AreaSlabOptions(s0=0.5, s=1.0, h=h, degree=degree, quadrature=None, verbose=False,
                                                    prefix=f"edge{int(L)}{int(100 * th)}_"))
        p.start_flat()
        st = p.continuation_s(1.0, step=0.25)
        E = p.energies()["total"]
        out["runs"].append({"L": L, "theta": th, "energy": E, "coef_per_area_h2": (E - h * f1p * L) / h ** 2,
                            "stable": bool(st[-1].stable), "mid": p.mid_residual()})
        p.destroy()
    a0, a90 = out["runs"][1]["coef_per_area_h2"], out["runs"][2]["coef_per_area_h2"]
    ct, cn = np.linalg.solve([[4.0, 2.0], [2.0, 4.0]], [a0, a90])
    out["c_tangent"], out["c_normal"] = float(ct), float(cn)
    out["ribbon_segment_prediction"] = float(2 * (ct + cn))  # y = 0: tangent, y = 1: normal, ends: a mix
    return out


def dolfinx_constant(prob, v: float):
    import dolfinx.fem

    return dolfinx.fem.Constant(prob.msh, np.float64(v))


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
