"""Work-precision figures: wall time of a solve against its energy and radius error, 2D and 3D.

Scene: the built-in ``ribbon-segment`` (the 3 × 1 segment of the sphere ribbon, h = 0.01, s0 = 1/2 → 1)
with its defaults except the mesh and the discretisation under study:

* ``--suite 2d``: the paper's area-preserving 2D sheet (``2d-blended``), P2 with the lifted Hessian
  (the default), P3 with C⁰-IP (the P3 default) and two P2 alternatives on the same axes: the lagged
  C⁰-IP and the penalty-only curvature (inconsistent baseline); structured cells [3n, n].
* ``--suite 3d``: the 3D slab (``3d``), P3 (default, q = 4) and P2 (q = 2), in-plane size S, 1 layer,
  the scene's lift2d start (a 2D free-thickness solve at size 0.07, included in the wall time).

Every configuration first solves its smallest mesh once (a warm-up, so the JIT cache is warm; kept
in the records with ``warmup: true`` and its kernel counts, not plotted). Each point records dofs,
wall time (the whole ``solve(scene)`` call, and its solve phase), Newton iterations, the stable flag
of the summary, energy and fitted sphere radius; appended to ``benchmarks/results/work_precision/
points.jsonl`` (one line per point, so an interrupted run keeps what it did).

Errors (``--report``) are against one reference per suite, independent of the point: the finest run of
the suite's most accurate configuration (2D: P3 on [48, 16]; 3D: P3 at size 0.07). They are
discretisation errors of the model at this h; the distance to the h → 0 closed form (the summary's
``reference``) is a modelling error and is reported separately. The radius (the summary's vertex fit
beside it in the table): 2D, the sphere through 21 fixed material points that are vertices of every
mesh (:func:`fixed_radius`); 3D, R_grid of the mesh study's record of the same discrete state
(:func:`grid_radius`; the 21-point fit, whose points are not 3D vertices, where there is none). The
reference's own error is estimated from its configuration's three finest runs (:func:`richardson`). ``--report`` writes the figures into
``docs/figures/`` and the table into ``benchmarks/results/work_precision/table.md``.

Run: ``nice -n 10 .venv/bookworm/bin/python benchmarks/bench_work_precision.py --suite 2d`` (then
``--suite 3d``, then ``--report``); the exact commands are in ``results/work_precision/COMMAND.txt``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "work_precision"
FIGURES = ROOT / "docs" / "figures"

#: configurations: label → (model, degree, curvature, meshes); 2D meshes are n (cells [3n, n]), 3D sizes
CONFIGS = {
    "2d": {
        "P2 lifted (default)": ("2d-blended", 2, "lifted", [4, 8, 16]),
        "P3 C0-IP (default)": ("2d-blended", 3, "c0ip", [4, 6, 8, 12, 16]),
        "P2 C0-IP (lagged)": ("2d-blended", 2, "c0ip", [4, 8, 16]),
        "P2 penalty only": ("2d-blended", 2, "penalty", [4, 8, 16]),
    },
    "3d": {
        "P3 q=4 (default)": ("3d", 3, None, [0.2, 0.14, 0.1, 0.07]),
        "P2 q=2": ("3d", 2, None, [0.2, 0.14, 0.1, 0.07]),
    },
}
#: the reference point of each suite: (configuration label, mesh)
REFERENCE = {"2d": ("P3 C0-IP (default)", 16), "3d": ("P3 q=4 (default)", 0.07)}


def overrides(model: str, degree: int, curvature: str | None, mesh: float) -> list[str]:
    """The ``--set`` overrides of the ribbon-segment scene for one point."""
    sets = [f"model={model}", f"discretisation.degree={degree}", "solver.verbose=false",
            "output.fields=false", "output.png=false"]
    if model.startswith("2d"):
        n = int(mesh)
        sets += [f"discretisation.curvature={curvature}", f"domain.cells=[{3 * n}, {n}]"]
    else:
        sets += [f"domain.size={mesh}"]
    return sets


#: the material points of the fixed-sample radius R_fixed: {0, 0.5, …, 3} × {0, 0.5, 1} on the 3 × 1
#: segment, vertices of every 2D mesh of the study (n even), so there the fit uses nodal values only
FIXED_POINTS = [(0.5 * i, 0.5 * j) for i in range(7) for j in range(3)]


def fixed_radius(ref_xy, def_xyz, points=FIXED_POINTS) -> float:
    """The sphere radius through the fixed material points (``diagnostics.sampled_sphere_radius``)."""
    from nemablend.solver.diagnostics import sampled_sphere_radius

    return sampled_sphere_radius(ref_xy, def_xyz, points)


def run_point(suite: str, label: str, mesh: float, warmup: bool) -> dict:
    """Solve one point and return its record (no errors: those need the reference)."""
    import tempfile

    import numpy as np

    from nemablend.solver import scene
    from nemablend.solver.run import solve

    model, degree, curvature, _ = CONFIGS[suite][label]
    sc = scene.load("ribbon-segment", overrides(model, degree, curvature, mesh))
    with tempfile.TemporaryDirectory(prefix="wp_") as tmp:  # the summary and midsurface.csv only
        t0 = time.perf_counter()
        s = solve(sc, outdir=tmp).summary
        wall = time.perf_counter() - t0
        mid = np.loadtxt(Path(tmp) / "midsurface.csv", delimiter=",", skiprows=1) if s["converged"] else None
    R_fixed = fixed_radius(mid[:, :2], mid[:, 2:5]) if mid is not None else None
    start2d = s.get("start_sheet2d") or {}
    k = s.get("kernels") or {}
    return {
        "suite": suite, "config": label, "mesh": mesh, "warmup": warmup, "model": model, "degree": degree,
        "curvature": curvature, "quadrature": s["scene"]["resolved"]["discretisation"]["quadrature"],
        "dofs": s["dofs"].get("y", s["dofs"].get("u")) if isinstance(s["dofs"], dict) else s["dofs"],
        "wall_s": wall, "solve_s": s["wall_time_s"].get("solve"),
        "start2d_s": start2d.get("wall_time_solve"), "start2d_its": start2d.get("newton_iterations"),
        "kernels_compiled": k.get("kernels_compiled"), "compile_s": k.get("compile_s"),
        "newton_iterations": s["newton_iterations"]["total"], "al_outer": s.get("al_outer_iterations"),
        "converged": s["converged"], "stable": s["stable"],
        "failure": (s["failure"] or {}).get("reason"),
        "energy": (s["energy"] or {}).get("total"), "R_vertices": s["midsurface"].get("sphere_radius"),
        "R": R_fixed, "closed_form": s.get("reference"),
    }


def run_suite(suite: str, only: list[str] | None, meshes_only: list[float] | None = None) -> None:
    """Run the configurations of a suite (``only``: their labels), each after a warm-up solve of its
    smallest mesh; ``meshes_only`` restricts the measured meshes (the warm-up stays the smallest)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / "points.jsonl"
    for label, (_, _, _, meshes) in CONFIGS[suite].items():
        if only and label not in only:
            continue
        todo = [m for m in meshes if meshes_only is None or m in meshes_only]
        for i, mesh in enumerate([meshes[0]] + todo):
            rec = run_point(suite, label, mesh, warmup=(i == 0))
            with open(out, "a") as f:
                f.write(json.dumps(rec, default=float) + "\n")
            print(f"{label:22s} {mesh!s:>5} {'warm-up' if rec['warmup'] else '':7s} dofs {rec['dofs']:6d} "
                  f"its {rec['newton_iterations']:4d} wall {rec['wall_s']:7.1f} s stable {rec['stable']} "
                  f"E {rec['energy']} R {rec['R']} kernels {rec['kernels_compiled']}", flush=True)


# ---------------------------------------------------------------------------- report
def with_errors(points: list[dict], ref: dict) -> list[dict]:
    """Copies of ``points`` with relative energy and radius errors against ``ref`` (signed)."""
    out = []
    for p in points:
        q = dict(p)
        q["energy_err"] = (p["energy"] - ref["energy"]) / ref["energy"] if p.get("energy") is not None else None
        q["R_err"] = (p["R"] - ref["R"]) / ref["R"] if p.get("R") is not None and ref.get("R") else None
        okv = p.get("R_vertices") is not None and ref.get("R_vertices") is not None
        q["R_vertices_err"] = (p["R_vertices"] - ref["R_vertices"]) / ref["R_vertices"] if okv else None
        out.append(q)
    return out


def loglog_slope(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log|y| against log x (the rate in x; needs ≥ 2 points, y ≠ 0)."""
    if len(x) < 2:
        raise ValueError("a slope needs at least two points")
    lx = [math.log(v) for v in x]
    ly = [math.log(abs(v)) for v in y]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    sxx = sum((a - mx) ** 2 for a in lx)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sxx


def richardson(h: list[float], v: list[float]) -> tuple[float, float] | None:
    """Observed rate p and the error of the finest value, from three values v_i ≈ v∞ + c h_i^p.

    ``h``: the mesh parameters (decreasing), ``v``: the values. p solves
    (v1 − v2)/(v2 − v3) = (h1^p − h2^p)/(h2^p − h3^p) (bisection on p ∈ [0.1, 12]; the ratios need not be
    equal); the finest value's error is v3 − v∞ = (v2 − v3) h3^p/(h2^p − h3^p). None if the values are not
    monotone (no single power law) or p is outside the bracket.
    """
    (h1, h2, h3), (v1, v2, v3) = h, v
    d12, d23 = v1 - v2, v2 - v3
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0):
        return None
    target = d12 / d23

    def g(p: float) -> float:
        return (h1 ** p - h2 ** p) / (h2 ** p - h3 ** p) - target

    lo, hi = 0.1, 12.0
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(lo) * g(mid) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    return p, d23 * h3 ** p / (h2 ** p - h3 ** p)


def grid_radius(rec: dict, study: list[dict]) -> float | None:
    """R_grid of the same discrete state in the 3D mesh study (``results/slab3d/mesh.jsonl``), or None.

    That study evaluates the solution itself at a fixed 61 × 21 grid of reference points (no
    interpolation), the cleanest radius of a 3D state; a record is the same state when it has the
    same dofs and the same energy to 1e-11 relative (the starts reach one certified state to 1.6e-14).
    """
    for r in study:
        if (r.get("dofs") == rec["dofs"] and r.get("R_grid") is not None and rec.get("energy")
                and abs(r["energy"] - rec["energy"]) <= 1e-11 * abs(rec["energy"])):
            return float(r["R_grid"])
    return None


def load(path: Path) -> list[dict]:
    """The records of ``points.jsonl``; a point run twice keeps its last record."""
    recs: dict = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            recs[(r["suite"], r["config"], r["mesh"], r["warmup"])] = r
    return list(recs.values())


def report() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nemablend.solver.output import save_figure

    recs = load(RESULTS / "points.jsonl")
    study_path = ROOT / "benchmarks" / "results" / "slab3d" / "mesh.jsonl"
    study = [json.loads(x) for x in study_path.read_text().splitlines() if x.strip()] if study_path.exists() else []
    for r in recs:  # 3D: the radius of the mesh study's fixed-grid evaluation where it has the state
        if r["suite"] == "3d":
            g = grid_radius(r, study)
            r["R_fixed_points"], r["R_source"] = r["R"], "grid" if g is not None else "21 points"
            r["R"] = g if g is not None else r["R"]
    FIGURES.mkdir(parents=True, exist_ok=True)
    lines = ["# Work-precision points (`benchmarks/bench_work_precision.py`)", ""]
    for suite in ("2d", "3d"):
        pts = [r for r in recs if r["suite"] == suite and not r["warmup"]]
        if not pts:
            continue
        rl, rm = REFERENCE[suite]
        ref = next((r for r in pts if r["config"] == rl and r["mesh"] == rm and r["stable"]), None)
        if ref is None:
            print(f"{suite}: no reference point yet")
            continue
        pts = with_errors(pts, ref)
        cf = ref.get("closed_form") or {}
        # the reference's own error, from its configuration's three finest runs (a power-law fit)
        own = {}
        for k in ("energy", "R"):
            seq = sorted((p for p in pts if p["config"] == rl and p.get(k) is not None), key=lambda p: -p["dofs"])[:3][::-1]
            hs = [1 / p["mesh"] if suite == "2d" else p["mesh"] for p in seq]
            own[k] = richardson(hs, [p[k] for p in seq]) if len(seq) == 3 else None
        lines += [f"## {suite.upper()}: reference {rl}, mesh {rm}: dofs {ref['dofs']}, E = {ref['energy']:.13g}, "
                  f"R = {ref['R']:.6g}" + (" (R_grid of the mesh study's record of the same state)" if suite == "3d" else ""), ""]
        if suite == "2d":
            lines += [f"Closed form (h → 0, area-preserving): E = {cf['energy']['total']:.13g}, R = {cf['ribbon']['R']:.6g}; "
                      f"the reference's distance: E {ref['energy'] / cf['energy']['total'] - 1:+.2e}, "
                      f"R {ref['R'] / cf['ribbon']['R'] - 1:+.3f} (modelling error, finite h).", ""]
        else:
            lines += [f"Closed form (h → 0, free thickness): R = {cf['R_free_thickness']:.6g}; the reference's distance: "
                      f"R {ref['R'] / cf['R_free_thickness'] - 1:+.3f} (modelling error, finite h).", ""]
        for k, what in (("energy", "energy"), ("R", "radius")):
            o = own[k]
            lines.append(f"The reference's own {what} error, from the power law through its three finest runs: "
                         + (f"observed rate {o[0]:.2f} in the mesh size, error {o[1] / ref[k]:+.1e} relative." if o
                            else "no single power law (not monotone)."))
        lines += ["", "| configuration | mesh | dofs | Newton its | wall s | energy err | R err | R err (vertex fit) | certified |",
                  "|---|---|---|---|---|---|---|---|---|"]
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
        slopes = []
        for label in CONFIGS[suite]:
            c = sorted((p for p in pts if p["config"] == label), key=lambda p: p["dofs"])
            for p in c:
                isref = p is not None and p["config"] == rl and p["mesh"] == rm
                mesh = f"[{3 * int(p['mesh'])}, {int(p['mesh'])}]" if suite == "2d" else f"{p['mesh']}"
                e = "ref." if isref else (f"{p['energy_err']:+.2e}" if p["energy_err"] is not None else "–")
                r_ = "ref." if isref else (f"{p['R_err']:+.2e}" if p["R_err"] is not None else "–")
                if p.get("R_source") == "21 points":  # no mesh-study record of this 3D state
                    r_ += " (21 points)"
                rv = "ref." if isref else (f"{p['R_vertices_err']:+.2e}" if p["R_vertices_err"] is not None else "–")
                cert = "yes" if p["stable"] else ("failed: " + str(p["failure"]) if p["failure"] else "no")
                lines.append(f"| {label} | {mesh} | {p['dofs']} | {p['newton_iterations']} | {p['wall_s']:.1f} | "
                             f"{e} | {r_} | {rv} | {cert} |")
            c = [p for p in c if not (p["config"] == rl and p["mesh"] == rm)]
            color = None
            cells = []
            for ax, key in zip(axes, ("energy_err", "R_err")):
                ck = [p for p in c if p[key] is not None]
                w = [p["wall_s"] for p in ck]
                v = [abs(p[key]) for p in ck]
                if ck:
                    line, = ax.loglog(w, v, "o-", label=label, color=color)
                    color = line.get_color()
                for p, x, y in zip(ck, w, v):  # a cross: not certified (unstable or failed)
                    if not p["stable"]:
                        ax.plot([x], [y], "x", color="k", ms=9)
                tail = ck[-3:]
                d = [p["dofs"] for p in tail]
                cells.append(f"{', '.join(map(str, d))}: {loglog_slope(d, [p[key] for p in tail]):.2f} "
                             f"({loglog_slope(d[-2:], [p[key] for p in tail[-2:]]):.2f})" if len(tail) >= 2 else "–")
            slopes.append((label, *cells))
        lines += ["", "Slopes of |error| against dofs (least squares on the finest ≤ 3 non-reference points; "
                  "in brackets the last pair alone; ×(−2) gives the rate in the mesh size):", "",
                  "| configuration | energy: dofs used: slope | radius: dofs used: slope |", "|---|---|---|"]
        lines += [f"| {lab} | {se} | {sr} |" for lab, se, sr in slopes]
        lines.append("")
        what = ("2D area-preserving sheet" if suite == "2d" else "3D slab, 1 layer, lift2d start")
        rname = ("|relative radius error| (21 fixed points)" if suite == "2d" else
                 "|relative radius error| (R_grid, 61×21 points)")
        for ax, name, k in zip(axes, ("|relative energy error|", rname), ("energy", "R")):
            if own[k]:  # below this line the reference's own error is as large as the plotted one
                ax.axhline(abs(own[k][1] / ref[k]), color="grey", ls=":", lw=1.2)
                ax.text(ax.get_xlim()[0] * 1.1, abs(own[k][1] / ref[k]) * 1.15, "reference's own error (estimate)",
                        fontsize=7, color="grey")
            ax.set_xlabel("wall time of solve(scene), s (warm JIT cache)")
            ax.set_ylabel(name)
            ax.grid(True, which="both", alpha=0.3)
        fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=4, fontsize=8)
        fig.suptitle(f"ribbon segment 3×1, h = 0.01, {what}: errors against the finest run\n"
                     f"({rl}, {'n' if suite == '2d' else 'size'} = {rm}): discretisation error only, not the distance "
                     f"to the h → 0 closed form; x: not certified", fontsize=9)
        fig.tight_layout(rect=(0, 0.06, 1, 0.93))
        save_figure(fig, FIGURES / f"work_precision_{suite}.png", dpi=110)
        print(f"written {FIGURES / f'work_precision_{suite}.png'}")
    (RESULTS / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", choices=("2d", "3d"))
    p.add_argument("--only", nargs="*", help="configuration labels to run (default: all of the suite)")
    p.add_argument("--meshes", nargs="*", type=float, help="only these meshes (n in 2D, size in 3D)")
    p.add_argument("--report", action="store_true", help="errors, slopes, table and figures from points.jsonl")
    a = p.parse_args()
    if a.suite:
        run_suite(a.suite, a.only, a.meshes)
    if a.report:
        report()


if __name__ == "__main__":
    main()
