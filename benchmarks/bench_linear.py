"""The Newton's two linear paths on the 3D slab: direct (MUMPS LDLᵀ) against CG + GAMG, same start, same run.

Scene: the built-in ``ribbon-segment`` in 3D (3 × 1, h = 0.01, s₀ = ½ → s = 1; P3, q = 4, 1 layer, the
lift2d start), ``domain.size`` varied, with ``solver.newton.linear = cg-gamg`` (so the scene path builds
the iterative Newton) and no output files. Each mesh is one process (``--child``, under ``nice -n 10``):

1. the lift2d start (the 2D sheet solved and lifted) once; its state (u, λ) is kept;
2. the AL solve with the iterative path (``linear = cg-gamg``: CG + GAMG, Eisenstat–Walker tolerance),
   certified at the end of every inner Newton by the direct factorisation (``InertiaNewton.inertia``);
3. the start restored and the same AL solve with the direct path (the Newton's Krylov step switched
   off: exactly the default code path);
4. at the direct path's certified minimiser: one linear solve by each path (:func:`probe`).

The iterative Newton runs on a budget (``CG_NEWTON_IT`` Newton iterations of at most ``CG_MAX_IT`` CG
steps each): at h = 0.01 its CG does not converge at the minimiser (the probe), and a run with up to
2000 CG steps per solve on the smallest mesh was stopped after 500 s, 50 Newton iterations in, with the
residual at 4e-5 (docs/performance.md, "An iterative path"). Its time per iteration is therefore
that of capped CG solves: a lower bound on what a converging iterative step would cost.

Recorded per path: Newton iterations, AL outer loops, CG iterations per Newton step (every CG solve,
retries at a larger shift included), the Newton's own time (``solve`` wall time) and its split
(assembly / linear step / line search), the time of the certificates, peak resident memory
(``getrusage`` ``ru_maxrss``: the process's high-water mark, so the second path's peak is the max of both;
for the iterative path also the mark when its first certificate starts, i.e. what CG + GAMG needed
before any factorisation), the final energy, residual and certificate. The parent appends one JSON line
per mesh to ``benchmarks/results/linear/points.jsonl``; ``--report`` prints the table with ratios
iterative / direct, fits time per Newton iteration ∝ dofs^p per path and states the crossover
(measured, or from the fits), and writes ``table.md``.

    .venv/bookworm/bin/python benchmarks/bench_linear.py --sizes 0.4 0.28 0.2 0.14
    .venv/bookworm/bin/python benchmarks/bench_linear.py --report
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "linear"
COMMON = ["model=3d", "output.fields=false", "output.png=false", "solver.verbose=false",
          "solver.newton.linear=cg-gamg"]


#: the iterative path's budget in the full comparison: Newton iterations per inner (AL) Newton solve, CG steps per CG solve
CG_NEWTON_IT, CG_MAX_IT = 8, 500
#: CG steps of the probe at the minimiser
PROBE_MAX_IT = 1500


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child(size: float, extra: list[str]) -> dict:
    """One mesh: the lift2d start, then the AL solve by each path from it (see the module doc)."""
    from mpi4py import MPI

    from nemablend.solver import run
    from nemablend.solver import scene as scn

    comm = MPI.COMM_WORLD
    rss0 = _rss_mb()
    sc = run.resolve(scn.validate(scn.load("ribbon-segment", [*COMMON, f"domain.size={size}", *extra])))
    prob = run.slab_problem(sc, comm)
    nw = prob.newton
    t0 = time.perf_counter()
    start = run._lift2d(sc, prob, comm)
    t_start = time.perf_counter() - t0
    u0, lam0 = prob.u.x.array.copy(), prob.lam.x.array.copy()
    rec = {"size": size, "extra": extra, "dofs": prob.dofs(), "ranks": comm.size, "imports_mb": rss0,
           "start": {"newton_iterations": start["newton_iterations"], "wall_time": t_start, "rss_mb": _rss_mb()}}

    cert = {"time": 0.0, "calls": 0, "rss_first": None}
    inertia = nw.inertia

    def timed_inertia():
        if cert["rss_first"] is None:
            cert["rss_first"] = _rss_mb()
        t = time.perf_counter()
        out = inertia()
        cert["time"] += time.perf_counter() - t
        cert["calls"] += 1
        return out

    nw.inertia = timed_inertia
    krylov = nw.krylov
    max_it = nw.opts.max_it
    for path in ("cg-gamg", "direct"):
        # the iterative Newton gets a budget of CG_NEWTON_IT iterations of at most CG_MAX_IT CG steps (see
        # the module doc: at h = 0.01 it does not converge in any affordable time); the direct one its own
        nw.opts.max_it = CG_NEWTON_IT if path == "cg-gamg" else max_it
        nw.opts.krylov_max_it = CG_MAX_IT
        prob.u.x.array[:] = u0
        prob.lam.x.array[:] = lam0
        nw.krylov = krylov if path == "cg-gamg" else None
        if krylov is not None:
            krylov.records.clear()
            krylov.eta = krylov.r_prev = None
        cert.update(time=0.0, calls=0, rss_first=None)
        tim0 = dict(nw.timings)
        t = time.perf_counter()
        err = None
        try:
            res = prob.solve_step(f"{path}")
        except Exception as e:  # noqa: BLE001 - a failed path is a result too
            res, err = None, f"{type(e).__name__}: {e}"
        wall = time.perf_counter() - t
        out = {"wall_time": wall, "error": err, "rss_mb": _rss_mb(), "certificate_time": cert["time"],
               "certificates": cert["calls"], "rss_before_first_certificate_mb": cert["rss_first"],
               "timings": {k: nw.timings[k] - tim0.get(k, 0.0) for k in ("assemble", "factor_solve", "line_search")}}
        if res is not None:
            out.update(newton_iterations=res.iterations, energy=prob.energies()["total"], stable=res.stable,
                       negative=res.negative_eigenvalues, null=res.zero_pivots, residual=nw.residual_norm(),
                       al_outer=len([h for h in prob.history if h.get("label", "").startswith(path)]) or None)
        if path == "cg-gamg" and krylov is not None:
            out["krylov"] = list(krylov.records)
            out["krylov_per_newton_step"] = [sum(r["iterations"] for r in st) for st in krylov_steps(krylov)]
        if res is None:  # the budget ran out: where the iterative Newton got to
            out.update(newton_iterations=len(krylov_steps(krylov)) if path == "cg-gamg" else None,
                       residual=nw.residual_norm(), energy=prob.energies()["total"])
        rec[path] = out
    rec["probe"] = probe(nw, krylov)
    nw.inertia = inertia
    nw.krylov = krylov
    prob.destroy()
    return rec


def krylov_steps(krylov) -> list[list[dict]]:
    """The CG records grouped by Newton step (a retry at a larger shift has the same residual)."""
    steps: list[list[dict]] = []
    for r in krylov.records:
        if steps and steps[-1][-1]["residual"] == r["residual"]:
            steps[-1].append(r)
        else:
            steps.append([r])
    return steps


def probe(nw, krylov) -> dict:
    """At the direct path's certified minimiser (the state a converging Newton ends at, shift 0): one
    solve H x = r (r a seeded random vector, 0 on the bc rows) by CG + GAMG to rtol 1e-2 and 1e-6 (at most
    PROBE_MAX_IT steps) against one direct factorisation + solve."""
    import numpy as np
    from petsc4py import PETSc

    from nemablend import compat

    nw._hessian()
    out: dict = {}
    t = time.perf_counter()
    nw._factor(nw.A)
    x = nw.dx.duplicate()
    rng = np.random.default_rng(7)
    nw.b.array[:] = rng.standard_normal(nw.b.getLocalSize())
    compat.set_bc(nw.b, nw.bcs, scale=0.0)
    nw.ksp.solve(nw.b, x)
    out["direct_s"] = time.perf_counter() - t
    nw.opts.krylov_max_it = PROBE_MAX_IT
    for rtol in (1e-2, 1e-6):
        nw.opts.krylov_rtol = rtol
        t = time.perf_counter()
        krylov.solve(nw.A, 1.0)
        r = krylov.records[-1]
        out[f"{rtol:g}"] = {"iterations": r["iterations"], "reason": r["reason"], "time": time.perf_counter() - t,
                            "reason_name": next((k for k in dir(PETSc.KSP.ConvergedReason) if k.isupper()
                                                 and getattr(PETSc.KSP.ConvergedReason, k) == r["reason"]), "?")}
    nw.opts.krylov_rtol = None
    x.destroy()
    return out


def fit_slope(x: list[float], y: list[float]) -> tuple[float, float]:
    """Least-squares power law y = c·x^p (log-log); returns (p, c)."""
    lx, ly = [math.log(v) for v in x], [math.log(v) for v in y]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    p = sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
    return p, math.exp(my - p * mx)


def per_it(r: dict) -> float:
    """The Newton's own time per iteration, certificates left out (they are the same direct factorisation
    for both paths and are reported apart)."""
    return (r["wall_time"] - r["certificate_time"]) / max(r["newton_iterations"], 1)


def report() -> str:
    rows = [json.loads(line) for line in (RESULTS / "points.jsonl").read_text().splitlines() if line.strip()]
    rows.sort(key=lambda r: (len(r["extra"]), r["extra"], r["dofs"]["u"]))
    lines = ["# Direct (MUMPS LDLᵀ) against CG + GAMG in the 3D slab's Newton (`benchmarks/bench_linear.py --report`)", "",
             "ribbon-segment 3 × 1, h = 0.01 unless stated, P3, q = 4, 1 layer, lift2d start; both paths from the same "
             "start in the same process. s / it = the Newton's own time (AL solve) per iteration without the "
             "certificates (one direct factorisation per inner Newton, 'cert s'); ratio = cg-gamg / direct. "
             f"The iterative Newton had a budget of {CG_NEWTON_IT} Newton iterations per inner (AL) solve, of at most {CG_MAX_IT} CG steps each; "
             "a run that spent it stopped in its first AL loop, so its energy (constraint not yet met) is not comparable.", "",
             "| mesh | dofs | path | Newton its | CG its / Newton step | s / it | ratio | linear s / it | cert s | solve s | "
             "peak MB | energy | dE rel | end |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    fits: dict = {"direct": [], "cg-gamg": []}
    probes = []
    for r in rows:
        d, c = r["direct"], r["cg-gamg"]
        n = r["dofs"]["u"] + r["dofs"]["multiplier"]
        mesh = " ".join([f"size {r['size']}", *r["extra"]])
        for path, p in (("direct", d), ("cg-gamg", c)):
            its = p.get("newton_iterations") or 0
            steps = p.get("krylov_per_newton_step") or []
            cgs = f"{sum(steps) / len(steps):.0f} (max {max(steps)})" if steps else "-"
            ratio_it = per_it(p) / per_it(d)
            dE = (p["energy"] - d["energy"]) / abs(d["energy"])
            if p.get("error"):
                end = f"budget spent, |R| = {p['residual']:.1e} (direct: {d['residual']:.1e})"
            else:
                end = f"{p['negative']} neg / {p['null']} null pivots ({'stable' if p['stable'] else 'NOT stable'}), |R| = {p['residual']:.1e}"
            lines.append(f"| {mesh} | {n} | {path} | {its} | {cgs} | {per_it(p):.3f} | {ratio_it:.2f} | "
                         f"{p['timings']['factor_solve'] / max(its, 1):.3f} | {p['certificate_time']:.2f} | "
                         f"{p['wall_time']:.1f} | {p['rss_mb']:.0f} | {p['energy']:.12e} | {dE:.1e} | {end} |")
            if not r["extra"]:
                fits[path].append((n, per_it(p)))
        pr = r["probe"]
        probes.append(f"| {mesh} | {n} | {pr['direct_s']:.3f} | {pr['0.01']['iterations']} ({pr['0.01']['reason_name']}), "
                      f"{pr['0.01']['time']:.1f} s | {pr['1e-06']['iterations']} ({pr['1e-06']['reason_name']}), {pr['1e-06']['time']:.1f} s |")
    lines += ["", f"At the direct path's certified minimiser (shift 0): one solve H x = r (r seeded random), CG + GAMG "
              f"to rtol 1e-2 and 1e-6 (at most {PROBE_MAX_IT} steps) against one MUMPS factorisation + solve:", "",
              "| mesh | dofs | direct s | CG its to 1e-2, time | CG its to 1e-6, time |", "|---|---|---|---|---|", *probes, ""]
    law = {}
    for path, pts in fits.items():
        if len(pts) >= 2:
            use = pts[-3:]
            p, cst = fit_slope([a for a, _ in use], [b for _, b in use])
            law[path] = (p, cst)
            lines.append(f"{path}: time per Newton iteration ∝ dofs^{p:.2f} (fitted over {', '.join(str(a) for a, _ in use)} dofs; "
                         f"c = {cst:.3g})")
    if len(law) == 2:
        (pd, cd), (pc, cc) = law["direct"], law["cg-gamg"]
        wins = [n for (n, td), (_, tc) in zip(fits["direct"], fits["cg-gamg"]) if tc < td]
        if wins:
            lines.append(f"measured: the iterative path is faster per iteration from {min(wins)} dofs")
        elif pd > pc:
            cross = (cc / cd) ** (1.0 / (pd - pc))
            lines.append(f"no measured crossover; the fits cross at ≈ {cross:.3g} dofs (extrapolated, exponents {pd:.2f} "
                         f"direct, {pc:.2f} cg-gamg; the iterative time per iteration is at its CG cap, see the text)")
        else:
            lines.append(f"no crossover: the iterative path is slower at every measured size and its exponent ({pc:.2f}) "
                         f"is not below the direct one ({pd:.2f})")
    text = "\n".join(lines) + "\n"
    (RESULTS / "table.md").write_text(text)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="*", type=float, help="domain.size of each mesh (one process each)")
    ap.add_argument("--set", nargs="*", default=[], help="extra scene overrides for every mesh")
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args()
    if a.child is not None:
        rec = child(a.child, a.set)
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            print("RECORD " + json.dumps(rec, default=float), flush=True)
        return
    RESULTS.mkdir(parents=True, exist_ok=True)
    for size in a.sizes or []:
        load = os.getloadavg()[0]
        cmd = ["nice", "-n", "10", sys.executable, __file__, "--child", str(size), "--set", *a.set]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        recs = [line[7:] for line in p.stdout.splitlines() if line.startswith("RECORD ")]
        if not recs:
            print(f"size {size}: child failed\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}", flush=True)
            continue
        rec = json.loads(recs[-1])
        rec["load_before"] = load
        with (RESULTS / "points.jsonl").open("a") as f:
            f.write(json.dumps(rec) + "\n")
        d, c = rec["direct"], rec["cg-gamg"]
        print(f"size {size}: dofs {rec['dofs']}, direct {d.get('newton_iterations')} its {d['wall_time']:.1f} s, "
              f"cg-gamg {c.get('newton_iterations')} its {c['wall_time']:.1f} s {c.get('error') or ''}", flush=True)
    if a.report:
        print(report())


if __name__ == "__main__":
    main()
