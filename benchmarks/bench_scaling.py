"""Time and peak memory per Newton iteration against dofs, 2D sheet and 3D slab, 1 and 2 ranks.

Scene: the built-in ``ribbon-segment`` (the 3 × 1 segment of the sphere ribbon, h = 0.01,
s₀ = ½ → s = 1) with its defaults, except the mesh and, to keep I/O out of the measurement,
``output.fields = false``, ``output.png = false``, ``solver.verbose = false``:

* ``3d``: ``--set model=3d`` (P3, q = 4, 1 layer, the lift2d start), ``domain.size`` varied;
* ``2d``: the default model (the paper's area-preserving sheet, P2, lifted Hessian),
  ``domain.cells`` = [3n, n] varied.

Each solve runs in its own process (``--child``): the child imports dolfinx, notes its resident
memory, calls :func:`nemablend.solver.run.solve` and reports, per rank, the peak resident set
(``getrusage(RUSAGE_SELF).ru_maxrss``, the kernel's high-water mark of the process) and the resident
set before the solve (imports only); in 3D also the high-water mark when the lift2d start returns
(``after_start_mb``: what the 2D start alone reached). It also keeps every Newton solver it creates
(by wrapping ``InertiaNewton.__init__``, in the child only) to report their ``timings`` (assembly,
factorisation + solve, line search; ``newton_phases``). Rank 0 prints one JSON line. The parent (``--suite``) starts the
child under ``nice -n 10`` and, for 2 ranks, ``mpirun -n 2 --allow-run-as-root --oversubscribe``;
it records ``os.getloadavg()`` before and after, reads the child's ``summary.json`` (dofs, Newton
iterations, the wall-time phases, kernels compiled) and appends a line to
``benchmarks/results/scaling/points.jsonl``. Each model first solves its smallest mesh once, serially
(``warmup: true``, not reported): every later point finds the JIT cache warm, and each record keeps its
``kernels_compiled`` so "warm" is checked, not assumed.

Derived numbers (``--report``, which writes ``table.md`` and ``docs/figures/scaling.png``):

* the solve time is the summary's ``wall_time_s.solve``; in 3D it includes the lift2d start (a 2D
  solve at size 0.07, its own Newton iterations, the same for every 3D mesh), so the 3D Newton's own
  time is ``solve − start_sheet2d.wall_time_solve − lift`` and its iterations are the summary's
  ``newton_iterations.total`` (the 3D ones; the start's are in ``start_sheet2d``);
* time per Newton iteration = that time / those iterations; assembly per iteration likewise from
  ``wall_time_s.assemble`` (the Newton's residual and Hessian assembly), factorisation + solve per
  iteration from ``newton_phases`` (the MUMPS LDLᵀ with its inertia, every shift included);
* repeated points: the median, and the spread (max − min)/median as the measured noise;
* slopes: least-squares fits of log(time per iteration) and log(peak memory − imports) against
  log(dofs) over the three largest points of each curve (:func:`fit_slope`), and a line through the
  peak memory (:func:`fit_affine`: a fixed part and a cost per dof); the same fits without the
  largest point predict it, which checks the extrapolation over one step;
* the 1 → 2 rank ratio: median time per iteration on 1 rank / on 2 ranks, same mesh, same run;
* the 3D full-ribbon estimate at h = 0.001 (:func:`full_ribbon_estimate`): the mesh rule of
  ``docs/scenes.md`` (size 0.14·√(h/0.01)), the P3 dof count of a structured slab
  (:func:`p3_slab_dofs`, checked against every measured point) and the fitted laws, extrapolated
  from the largest measured point.

Commands (the exact ones of the recorded run are in ``benchmarks/results/scaling/COMMAND.txt``):

    .venv/bookworm/bin/python benchmarks/bench_scaling.py --suite 3d --ranks 1 2 --repeat 2
    .venv/bookworm/bin/python benchmarks/bench_scaling.py --suite 2d --ranks 1 2 --repeat 2
    .venv/bookworm/bin/python benchmarks/bench_scaling.py --report
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(os.environ.get("NEMABLEND_SCALING_RESULTS", ROOT / "benchmarks" / "results" / "scaling"))
FIGURE = ROOT / "docs" / "figures" / "scaling.png"

#: the meshes of each suite: 3D in-plane sizes, 2D n of cells [3n, n]
MESHES = {"3d": [0.4, 0.28, 0.2, 0.14], "2d": [4, 6, 8, 12, 16]}
#: the scene overrides common to every point (no field files, no PNG, no Newton log)
COMMON = ["output.fields=false", "output.png=false", "solver.verbose=false"]
#: the full ribbon's length ℓ (``SphereRibbon(0.5, 1.0).ell``) and width
ELL, WIDTH = 10.882796185405308, 1.0


def overrides(model: str, mesh: float) -> list[str]:
    """The ``--set`` overrides of one point: 3D ``domain.size``, 2D ``domain.cells = [3n, n]``."""
    if model == "3d":
        return ["model=3d", f"domain.size={mesh}", *COMMON]
    n = int(mesh)
    return [f"domain.cells=[{3 * n},{n}]", *COMMON]


# ------------------------------------------------------------------------------------ the child
def child(model: str, mesh: float, outdir: str) -> None:
    """One solve in this process; rank 0 prints ``SCALING {json}`` with the per-rank memory."""
    import resource

    from mpi4py import MPI

    import dolfinx  # noqa: F401 - imported before the baseline so the baseline holds the libraries

    from nemablend.solver import run, scene

    comm = MPI.COMM_WORLD
    base_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start_kb: list[float] = []
    lift2d = getattr(run, "_lift2d", None)
    if lift2d is not None:  # the 3D lift2d start: note the high-water mark when it returns
        def noted(*args, **kwargs):
            out = lift2d(*args, **kwargs)
            start_kb.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
            return out

        run._lift2d = noted
    from nemablend.solver import newton

    newtons: list = []  # every Newton solver of the solve, for its per-phase timings
    init = newton.InertiaNewton.__init__

    def registered(self, *args, **kwargs):
        init(self, *args, **kwargs)
        newtons.append(self)

    newton.InertiaNewton.__init__ = registered
    sc = scene.load("ribbon-segment", overrides(model, mesh))
    t0 = time.perf_counter()
    run.solve(sc, outdir, comm=comm)
    wall = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux
    hwm = _vm_hwm_kb()
    rows = comm.gather({"peak_mb": peak_kb / 1024, "imports_mb": base_kb / 1024,
                        "vm_hwm_mb": hwm / 1024 if hwm else None,
                        "after_start_mb": start_kb[0] / 1024 if start_kb else None}, root=0)
    phases = [{"prefix": getattr(getattr(n, "opts", None), "prefix", ""), **n.timings} for n in newtons]
    if comm.rank == 0:
        print("SCALING " + json.dumps({"wall_call_s": wall, "memory": rows, "newton_phases": phases}), flush=True)


def _vm_hwm_kb() -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1])
    except OSError:
        pass
    return None


# ------------------------------------------------------------------------------------ the parent
def command(model: str, mesh: float, ranks: int, outdir: str) -> list[str]:
    """The child's command line: niced, under mpirun for more than one rank."""
    cmd = ["nice", "-n", "10"]
    if ranks > 1:
        cmd += ["mpirun", "-n", str(ranks), "--allow-run-as-root", "--oversubscribe"]
    return cmd + [sys.executable, str(Path(__file__).resolve()), "--child", model, str(mesh), outdir]


def run_point(model: str, mesh: float, ranks: int, repeat: int, warmup: bool = False) -> dict | None:
    """Run one child, return (and append) its record; None if the child failed."""
    outdir = tempfile.mkdtemp(prefix=f"scaling_{model}_")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.run(command(model, mesh, ranks, outdir), cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    load_after = os.getloadavg()
    line = next((x for x in proc.stdout.splitlines() if x.startswith("SCALING ")), None)
    summ = Path(outdir) / "summary.json"
    if proc.returncode != 0 or line is None or not summ.exists():
        print(f"FAILED {model} {mesh} np{ranks}: rc {proc.returncode}\n{proc.stderr[-2000:]}", flush=True)
        shutil.rmtree(outdir, ignore_errors=True)
        return None
    s = json.loads(summ.read_text())
    shutil.rmtree(outdir, ignore_errors=True)
    rec = {"model": model, "mesh": mesh, "ranks": ranks, "repeat": repeat, "warmup": warmup,
           "loadavg_before": list(load_before), "loadavg_after": list(load_after), "process_wall_s": wall,
           **json.loads(line[len("SCALING "):]),
           "dofs": s["dofs"], "newton_iterations": s["newton_iterations"]["total"],
           "converged": s["converged"], "stable": s["stable"], "wall_time_s": s["wall_time_s"],
           "kernels_compiled": s.get("kernels", {}).get("kernels_compiled"),
           "al_outer_iterations": s.get("al_outer_iterations"), "start_sheet2d": s.get("start_sheet2d"),
           "energy": s["energy"]["total"], "cells": s["scene"]["resolved"]["domain"]["cells"],
           "size": s["scene"]["resolved"]["domain"]["size"]}
    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / "points.jsonl").open("a") as f:
        f.write(json.dumps(rec) + "\n")
    print(f"{model} {mesh} np{ranks} rep{repeat}{' (warm-up)' if warmup else ''}: dofs {total_dofs(rec)}, "
          f"{rec['newton_iterations']} its, {newton_time(rec):.2f} s, peak {max(m['peak_mb'] for m in rec['memory']):.0f} MB, "
          f"load {load_before[0]:.2f}", flush=True)
    return rec


def suite(model: str, ranks: list[int], repeat: int, meshes: list[float], max_repeat_s: float) -> None:
    """Warm-up at the model's cheapest mesh (``MESHES``), then every mesh on every rank count; points
    whose first run took less than ``max_repeat_s`` are repeated."""
    run_point(model, MESHES[model][0], 1, 0, warmup=True)
    for mesh in meshes:
        for r in ranks:
            rec = run_point(model, mesh, r, 1)
            for k in range(2, repeat + 1):  # repeat only points cheaper than max_repeat_s
                if rec is None or rec["process_wall_s"] > max_repeat_s:
                    break
                run_point(model, mesh, r, k)


# ------------------------------------------------------------------------------------ derived numbers
def total_dofs(rec: dict) -> int:
    """All unknowns of the solve (3D: u and the multiplier; 2D: y and λ)."""
    return int(sum(rec["dofs"].values()))


def newton_time(rec: dict) -> float:
    """The Newton's own wall time: the solve phase, minus the 3D lift2d start (its 2D solve and lift)."""
    t = rec["wall_time_s"]["solve"]
    st = rec.get("start_sheet2d")
    if st:
        t -= st["wall_time_solve"] + st.get("lift", {}).get("wall_time", 0.0)
    return t


def median(xs: list[float]) -> float:
    ys = sorted(xs)
    n = len(ys)
    return ys[n // 2] if n % 2 else 0.5 * (ys[n // 2 - 1] + ys[n // 2])


def fit_slope(x: list[float], y: list[float]) -> tuple[float, float]:
    """Least-squares power law y = c·x^p through (x, y), fitted in log-log; returns (p, c)."""
    if len(x) < 2 or len(x) != len(y):
        raise ValueError("fit_slope needs at least two (x, y) pairs of equal length")
    lx, ly = [math.log(v) for v in x], [math.log(v) for v in y]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    sxx = sum((a - mx) ** 2 for a in lx)
    if sxx == 0.0:
        raise ValueError("fit_slope needs at least two distinct x")
    p = sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sxx
    return p, math.exp(my - p * mx)


def fit_affine(x: list[float], y: list[float]) -> tuple[float, float]:
    """Least-squares line y = a + b·x; returns (a, b) (memory: a fixed part and a cost per dof)."""
    if len(x) < 2 or len(x) != len(y):
        raise ValueError("fit_affine needs at least two (x, y) pairs of equal length")
    mx, my = sum(x) / len(x), sum(y) / len(y)
    sxx = sum((a - mx) ** 2 for a in x)
    if sxx == 0.0:
        raise ValueError("fit_affine needs at least two distinct x")
    b = sum((a - mx) * (c - my) for a, c in zip(x, y)) / sxx
    return my - b * mx, b


def p3_slab_dofs(length: float, width: float, size: float, layers: int = 1) -> tuple[int, int]:
    """(displacement, multiplier) dofs of the P3 slab on its structured mesh: ⌈L/size⌉ × ⌈W/size⌉ ×
    layers boxes (``meshes``' structured ribbon) of 6 tetrahedra; (3n + 1) Lagrange nodes per
    direction, 3 components; one multiplier per tetrahedron (the cell-mean constraint)."""
    nx = max(1, math.ceil(length / size - 1e-9))
    ny = max(1, math.ceil(width / size - 1e-9))
    return 3 * (3 * nx + 1) * (3 * ny + 1) * (3 * layers + 1), 6 * nx * ny * layers


def mesh_size_3d(h: float, width: float = 1.0) -> float:
    """The default in-plane size of a 3D P3 slab (``docs/scenes.md``): 0.14·√(h/0.01)·L, L the width."""
    return 0.14 * math.sqrt(h / 0.01) * width


def full_ribbon_estimate(h: float, dofs_ref: float, per_it_ref: float, mem_ref_mb: float, p_time: float,
                         p_mem: float, imports_mb: float, affine: tuple[float, float] | None = None) -> dict:
    """Extrapolate time per iteration and peak memory to the full ribbon [0, ℓ]×[0, 1] at thickness h.

    dofs: :func:`p3_slab_dofs` at the default size (displacement and multiplier); time: per_it_ref·(N/dofs_ref)^p_time; memory: imports + (mem_ref − imports)·
    (N/dofs_ref)^p_mem (the imports do not grow with the mesh); with ``affine`` = (a, b) from
    :func:`fit_affine`, also a + b·N (a constant memory per dof).
    """
    size = mesh_size_3d(h)
    u, lam = p3_slab_dofs(ELL, WIDTH, size)
    n = u + lam
    ratio = n / dofs_ref
    return {"h": h, "size": size, "dofs_u": u, "dofs": n, "ratio": ratio,
            "per_it_s": per_it_ref * ratio ** p_time,
            "peak_mb": imports_mb + (mem_ref_mb - imports_mb) * ratio ** p_mem,
            "peak_mb_affine": affine[0] + affine[1] * n if affine else None}


def group(rows: list[dict]) -> dict:
    """(model, mesh, ranks) → the non-warm-up records of that point."""
    out: dict = {}
    for r in rows:
        if r["warmup"] or not r["converged"]:
            continue
        out.setdefault((r["model"], r["mesh"], r["ranks"]), []).append(r)
    return out


def point_stats(rs: list[dict]) -> dict:
    per_it = [newton_time(r) / r["newton_iterations"] for r in rs]
    asm = [r["wall_time_s"]["assemble"] / r["newton_iterations"] for r in rs]
    peak = [max(m["peak_mb"] for m in r["memory"]) for r in rs]
    imp = [max(m["imports_mb"] for m in r["memory"]) for r in rs]
    med = median(per_it)
    fac = [sum(ph["factor_solve"] for ph in r["newton_phases"] if not ph["prefix"].startswith("lift2d"))
           / r["newton_iterations"] for r in rs if r.get("newton_phases")]
    return {"dofs": total_dofs(rs[0]), "its": sorted({r["newton_iterations"] for r in rs}), "n": len(rs),
            "solve": median([newton_time(r) for r in rs]), "per_it": med,
            "spread": (max(per_it) - min(per_it)) / med if len(rs) > 1 else None,
            "asm_per_it": median(asm), "factor_per_it": median(fac) if fac else None, "peak_mb": median(peak),
            "sum_peak_mb": median([sum(m["peak_mb"] for m in r["memory"]) for r in rs]), "imports_mb": median(imp),
            "peak_ranks": [round(m["peak_mb"]) for m in rs[0]["memory"]],
            "load": [round(r["loadavg_before"][0], 2) for r in rs],
            "cold": any((r["kernels_compiled"] or 0) > 0 for r in rs),
            "start": rs[0].get("start_sheet2d")}


def report() -> None:
    path = RESULTS / "points.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []
    if not rows:
        print("no results yet")
        return
    g = group(rows)
    stats = {k: point_stats(v) for k, v in g.items()}
    out = ["# Time and peak memory per Newton iteration (`benchmarks/bench_scaling.py --report`)", "",
           "ribbon-segment (3 × 1, h = 0.01, s0 = 1/2 -> 1); times are the Newton's own (3D: without the lift2d "
           "start); per it = that time / Newton iterations; memory: peak resident set per rank (max over ranks), "
           "'imports' = before the solve; medians over the repeats, spread = (max − min)/median of the per-iteration "
           "time; load = 1-min load average before each run; warm = 0 kernels compiled.", ""]
    fits: dict = {}
    for model in ("3d", "2d"):
        for ranks in (1, 2):
            ks = sorted((k for k in stats if k[0] == model and k[2] == ranks), key=lambda k: stats[k]["dofs"])
            if not ks:
                continue
            out += [f"## {model.upper()}, {ranks} rank(s)", "",
                    "| mesh | dofs | Newton its | Newton s | s / it | assembly s / it | factor + solve s / it "
                    "| peak MB (per rank) | imports MB | runs | spread | load before | JIT |",
                    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
            for k in ks:
                st = stats[k]
                mesh = f"size {k[1]}" if model == "3d" else f"[{3 * int(k[1])}, {int(k[1])}]"
                sp = f"{100 * st['spread']:.0f} %" if st["spread"] is not None else "-"
                out.append(f"| {mesh} | {st['dofs']} | {'/'.join(map(str, st['its']))} | {st['solve']:.2f} | "
                           f"{st['per_it']:.3f} | {st['asm_per_it']:.3f} | "
                           f"{'-' if st['factor_per_it'] is None else format(st['factor_per_it'], '.3f')} | {st['peak_mb']:.0f} "
                           f"({', '.join(map(str, st['peak_ranks']))}) | {st['imports_mb']:.0f} | {st['n']} | {sp} | "
                           f"{', '.join(map(str, st['load']))} | {'cold' if st['cold'] else 'warm'} |")
            big = ks[-3:]
            if len(big) >= 2:
                x = [stats[k]["dofs"] for k in big]
                pt, _ = fit_slope(x, [stats[k]["per_it"] for k in big])
                pm, _ = fit_slope(x, [stats[k]["peak_mb"] - stats[k]["imports_mb"] for k in big])
                aff = fit_affine(x, [stats[k]["peak_mb"] for k in big])
                fits[(model, ranks)] = (pt, pm, big[-1], aff)
                out += ["", f"Fitted over the {len(big)} largest points ({', '.join(str(v) for v in x)} dofs): "
                        f"time per iteration ∝ dofs^{pt:.2f}, peak memory above the imports ∝ dofs^{pm:.2f}; "
                        f"as a line, peak memory per rank = {aff[0]:.0f} MB + {1024 * aff[1]:.2f} kB × dofs."]
            if len(ks) >= 4:  # the method checked: fit without the largest point, predict it
                prev, last = ks[-4:-1], stats[ks[-1]]
                x = [stats[k]["dofs"] for k in prev]
                pt0, c0 = fit_slope(x, [stats[k]["per_it"] for k in prev])
                pm0, cm0 = fit_slope(x, [stats[k]["peak_mb"] - stats[k]["imports_mb"] for k in prev])
                a0, b0 = fit_affine(x, [stats[k]["peak_mb"] for k in prev])
                n = last["dofs"]
                out += ["", f"Check of the extrapolation: fitted over {', '.join(str(v) for v in x)} dofs only, the "
                        f"{n}-dof point is predicted at {c0 * n ** pt0:.3g} s / it (measured {last['per_it']:.3g}), "
                        f"peak {last['imports_mb'] + cm0 * n ** pm0:.0f} MB by the power law and {a0 + b0 * n:.0f} MB by "
                        f"the line (measured {last['peak_mb']:.0f})."]
            if model == "3d" and stats[ks[0]]["start"]:
                s0 = [stats[k]["start"] for k in ks]
                out += ["", f"lift2d start (not in the times above): {s0[0]['model']} on {s0[0]['cells']} cells, "
                        f"{s0[0]['dofs']} dofs, {s0[0]['newton_iterations']} Newton its, "
                        f"{min(s['wall_time_solve'] for s in s0):.1f}–{max(s['wall_time_solve'] for s in s0):.1f} s."]
            out.append("")
    out += ["## 1 → 2 ranks (same mesh, same run)", "", "| model | mesh | dofs | s / it, 1 rank | s / it, 2 ranks | "
            "ratio | Newton its 1 / 2 | peak MB 1 rank / per rank of 2 / sum of 2 | load before (1 / 2 ranks) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for (model, mesh, ranks), st in sorted(stats.items(), key=lambda kv: (kv[0][0], kv[1]["dofs"])):
        if ranks != 1 or (model, mesh, 2) not in stats:
            continue
        s2 = stats[(model, mesh, 2)]
        out.append(f"| {model} | {mesh} | {st['dofs']} | {st['per_it']:.3f} | {s2['per_it']:.3f} | "
                   f"{st['per_it'] / s2['per_it']:.2f} | {'/'.join(map(str, st['its']))} / {'/'.join(map(str, s2['its']))} | "
                   f"{st['peak_mb']:.0f} / {s2['peak_mb']:.0f} / {s2['sum_peak_mb']:.0f} | "
                   f"{', '.join(map(str, st['load']))} / {', '.join(map(str, s2['load']))} |")
    est = estimates(stats, fits)
    if est:
        out += ["", "## Extrapolation: the 3D full ribbon [0, ℓ]×[0, 1], ℓ = 10.88", "",
                "| h | size | dofs (u + multiplier) | from | × dofs | s / it | peak MB per rank: power law | "
                "peak MB per rank: line | ranks |", "|---|---|---|---|---|---|---|---|---|"]
        for e in est:
            out.append(f"| {e['h']} | {e['size']:.4f} | {e['dofs']:.0f} | {e['from']} dofs | {e['ratio']:.1f} | "
                       f"{e['per_it_s']:.1f} | {e['peak_mb']:.0f} | {e['peak_mb_affine']:.0f} | {e['ranks']} |")
        two = sorted((k for k in stats if k[0] == "3d" and k[2] == 1), key=lambda k: k[1])[:2]  # two finest sizes
        if len(two) == 2:
            pa, ca = fit_slope([k[1] for k in two], [stats[k]["dofs"] / 3.0 for k in two])
            size = mesh_size_3d(0.001)
            out += ["", f"Cross-check of the dof count: dofs per unit area of the segment at sizes {two[1][1]} and "
                    f"{two[0][1]} ∝ size^{pa:.2f}, extrapolated to size {size:.4f} and the area ℓ: "
                    f"{ca * size ** pa * ELL:.0f} dofs (the ceilings weigh more on the 3 × 1 segment than on the full ribbon)."]
        out += ["", "These are extrapolations beyond the measured range (the fitted exponents above), not measurements."]
    check = [(k, stats[k]["dofs"]) for k in stats if k[0] == "3d"]
    dof_ok = all((g[k][0]["dofs"]["u"], g[k][0]["dofs"]["multiplier"]) == p3_slab_dofs(3.0, 1.0, k[1]) for k, _ in check)
    out += ["", f"P3 dof rule u = 3·(3⌈L/size⌉+1)(3⌈1/size⌉+1)·4, multiplier = 6⌈L/size⌉⌈1/size⌉ (1 layer) against every measured 3D point: "
            f"{'exact' if dof_ok else 'MISMATCH'}."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "table.md").write_text("\n".join(out) + "\n")
    print("\n".join(out))
    loads = [r["loadavg_before"][0] for v in g.values() for r in v]
    figure(stats, fits, (min(loads), max(loads)))


def estimates(stats: dict, fits: dict) -> list[dict]:
    """The full-ribbon estimate at h = 0.01 (a check against the measured trend) and 0.001, per rank count."""
    out = []
    for ranks in (1, 2):
        if ("3d", ranks) not in fits:
            continue
        pt, pm, kref, aff = fits[("3d", ranks)]
        st = stats[kref]
        for e_h in (0.01, 0.001):
            rec = full_ribbon_estimate(e_h, st["dofs"], st["per_it"], st["peak_mb"], pt, pm, st["imports_mb"], aff)
            out.append({**rec, "from": st["dofs"], "ranks": ranks})
    return out


def figure(stats: dict, fits: dict, load: tuple[float, float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for model, mk in (("3d", "o"), ("2d", "s")):
        for ranks, ls in ((1, "-"), (2, "--")):
            ks = sorted((k for k in stats if k[0] == model and k[2] == ranks), key=lambda k: stats[k]["dofs"])
            if not ks:
                continue
            x = [stats[k]["dofs"] for k in ks]
            lab = f"{model.upper()}, {ranks} rank{'s' if ranks > 1 else ''}"
            if (model, ranks) in fits:
                lab += f" (slope: time {fits[(model, ranks)][0]:.2f}, memory {fits[(model, ranks)][1]:.2f})"
            ax[0].loglog(x, [stats[k]["per_it"] for k in ks], mk + ls, label=lab)
            ax[1].loglog(x, [stats[k]["peak_mb"] - stats[k]["imports_mb"] for k in ks], mk + ls, label=lab)
    ax[0].set(xlabel="dofs", ylabel="s per Newton iteration", title="time per Newton iteration")
    ax[1].set(xlabel="dofs", ylabel="MB per rank", title="peak resident memory above the imports")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("ribbon-segment, h = 0.01: 3D P3 slab (1 layer) and 2D P2 sheet; warm JIT cache; 2 shared cores "
                 f"(load {load[0]:.1f}-{load[1]:.1f}): noisy, slopes over the 3 largest points", fontsize=9)
    fig.tight_layout()
    from nemablend.solver.output import atomic_path, save_figure

    with atomic_path(FIGURE) as tmp:  # the same figure twice: the results folder's copy and the docs'
        fig.savefig(tmp, dpi=120)
    save_figure(fig, RESULTS / "scaling.png", dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", nargs=3, metavar=("MODEL", "MESH", "OUTDIR"), help=argparse.SUPPRESS)
    ap.add_argument("--suite", choices=sorted(MESHES))
    ap.add_argument("--meshes", type=float, nargs="*", help="override the suite's meshes")
    ap.add_argument("--ranks", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--max-repeat-s", type=float, default=60.0, help="repeat only points whose first run took less")
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args()
    if a.child:
        model, mesh, outdir = a.child
        child(model, float(mesh), outdir)
        return
    if a.suite:
        meshes = a.meshes or MESHES[a.suite]
        if a.suite == "2d":
            meshes = [int(m) for m in meshes]
        suite(a.suite, a.ranks, a.repeat, meshes, a.max_repeat_s)
    if a.report:
        report()


if __name__ == "__main__":
    main()
