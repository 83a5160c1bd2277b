"""Stress sweep of the 2D and 3D solvers on the ribbon and on disk scenes: every run must end converged
and certified (stable or not) or failed with a diagnosis, and no converged run may report a wrong answer.

The sweep is a list of blocks, each a grid (a product of its entries) over one scene family:

- ``ribbon-2d``: the ``ribbon-segment`` scene, both 2D models, actuation (s₀, s) over a grid in (−1, 2]²
  including heating (s < s₀) and values near −1, h from 0.2 (thick) down, continuation from small steps
  to a single jump, two perturbation seeds, on a coarse structured mesh (its purpose is robustness);
- ``ribbon-mesh``: the same scene on an unstructured (gmsh) mesh and on 1:4 high-aspect cells;
- ``ribbon-3d``: the 3D slab (P2, coarse, flat start), h ∈ {0.2, 0.1, 0.05}, cooling and heating;
- ``disk``: the ``cone``, ``anticone`` and ``spiral`` scenes on a small mesh (size 0.3, hole 0.15);
- ``ranks``: a subset re-run on 2 and 3 MPI ranks (``mpirun`` subprocesses of the CLI, ``--json``),
  which must give the rank-1 run's outcome and energy to 1e-8;
- ``ribbon-3d-thin``, ``ribbon-2d-thin`` (the grid ``THIN``, ``--thin``): the slab at h from 0.02 to
  0.001 (flat and default starts), the 2D models at h = 0.005 (coarse and default meshes), 0.002, 0.001.

Each run is one solve with ``solver.recheck``: the final residual is re-assembled and the Hessian
re-factorised, independently of the solve's bookkeeping. Checks on every converged run:

- the recheck agrees (residual at tolerance, the same negative pivots) and the energy's parts add up
  to its total;
- the energy is at least a lower bound valid for every state: 2D, the model's stretching minimum
  h f₁,min × the meshed area (1e-6 relative slack for the discrete constraint; on disks the meshed
  polygon's area, ``reference.energy_bound``); 3D, 3ρ^{-1/3} ∫ J^{2/3} ≥ 3ρ^{-1/3} V (1 − rms(J − 1))
  (the free body's pointwise minimum at J = det F, with J^{2/3} ≥ 1 − |J − 1| and Cauchy-Schwarz: the
  discrete constraint holds at the cell centroids only, so the rms of J − 1 over the slab is the slack);
- 3D: det F > 0 at every sampled point (``det_F.pointwise_min``) and at the centroids;
- where the closed-form sphere ribbon exists (−1 < s₀ < s), the energy is compared with the analytic
  zone's stretching + bending on the segment (an admissible competitor for the 2D model; for the 3D
  slab the free-thickness zone at the same h): a run above it is flagged ``above_zone`` (a local
  minimum or a discretisation too coarse for the scene, reported in its own column).

Outcome classes: ``stable``, ``unstable`` (converged saddle), ``failed: <diagnosis>`` (line search,
shift limit, iteration limit, non-finite energy, det F ≤ 0, constraint, continuation, linear solve),
``refused`` (the scene check), ``crashed`` and ``wrong`` (a converged run that fails a check, or a
multi-rank run that differs from its rank-1 run: must be zero). Printed as tables by class and by
region; written to ``benchmarks/results/stress/``. ``--quick`` is the CI-sized subset
(tests/test_stress.py).

    nice -n 10 .venv/bookworm/bin/python benchmarks/bench_stress.py [--quick | --wide | --thin] [--budget S]
        [--last N] [--skip-done RAW.json ...] [--pending] [--out DIR]
    .venv/bookworm/bin/python benchmarks/bench_stress.py --merge RAW.json ...

``--skip-done`` runs only what the given result files did not run (a run's identity: its family,
scene, resolved model, s₀, s, h, step, start, seed, mesh and ranks), so a sweep cut by ``--budget``
is completed without re-running it; ``--pending`` lists those runs. ``--reproduce RAW ... --every K``
re-runs a sample of stored runs (``--model``, ``--region`` select) and compares outcome and energy: a
stored file stays valid while the code since gives the same; its rows supersede the stored ones in a
``--merge`` listing it later (a run in several files counts once, the last file's). ``--thin`` is
the grid of h below ``FULL``'s (the 3D slab and the 2D models down to h = 0.001).
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]

ACTUATIONS = [(0.5, 1.0), (0.5, 0.7), (-0.5, 0.5), (0.0, 1.5), (-0.9, 0.0), (1.0, 2.0),  # cooling (s > s0)
              (0.5, 0.2), (1.0, 0.5), (0.5, -0.5), (0.0, -0.9), (2.0, 1.0)]  # heating (s < s0)
MODELS_2D = ["2d-blended-free", "2d-blended"]
COARSE_2D = {"coarse 12x4": ["domain.cells=[12, 4]"]}
#: unstructured and 1:4 high-aspect meshes of the segment (the second on length 1, 6 x 16 cells)
MESHES_2D = {"gmsh 0.25": ["domain.mesh=gmsh", "domain.size=0.25"],
             "aspect 1:4 (48x3)": ["domain.cells=[48, 3]"],
             "aspect 4:1 (6x16, L=1)": ["domain.length=1", "domain.cells=[6, 16]"]}
SLAB = {"P2 size 0.34": ["discretisation.degree=2", "domain.size=0.34"]}
DISK = {"size 0.3": ["domain.size=0.3", "director.core_radius=0.15"]}


def block(family: str, scene: str, **grid) -> dict:
    """One block of the sweep: a product over its entries (defaults: one value each)."""
    base = {"models": [None], "actuations": [(None, None)], "hs": [None], "steps": [1.0], "starts": ["auto"],
            "seeds": [2026], "meshes": {"default": []}, "ranks": [1]}
    return {"family": family, "scene": scene, **base, **grid}


QUICK = [block("ribbon-2d", "ribbon-segment", models=MODELS_2D, actuations=[(0.5, 1.0), (-0.5, 0.5), (0.5, 0.2), (0.0, -0.9)],
               hs=[0.02], meshes=COARSE_2D),
         block("ribbon-3d", "ribbon-segment", models=["3d"], actuations=[(0.5, 0.2)], hs=[0.1], starts=["flat"], meshes=SLAB),
         block("disk", "cone", hs=[0.05], meshes=DISK)]
#: the families first, the big 2D ribbon grid last (a --budget cuts the end of the list)
FULL = [block("ribbon-3d", "ribbon-segment", models=["3d"], actuations=[(0.5, 1.0), (-0.5, 0.5), (0.5, 0.2), (1.0, 0.5)],
              hs=[0.2, 0.1, 0.05], starts=["flat"], meshes=SLAB),
        block("disk", "cone", actuations=[(0.5, 0.0), (0.5, 1.0), (0.0, -0.9)], meshes=DISK),
        block("disk", "anticone", actuations=[(0.5, 0.0)], meshes=DISK),
        block("disk", "spiral", actuations=[(0.5, 0.0), (0.5, 1.0)], meshes=DISK),
        block("ranks", "ribbon-segment", models=MODELS_2D, actuations=[(0.5, 1.0), (0.5, -0.5)], hs=[0.01],
              meshes={"gmsh 0.25": MESHES_2D["gmsh 0.25"]}, ranks=[1, 2, 3]),
        block("ranks", "ribbon-segment", models=["3d"], actuations=[(0.5, 1.0)], hs=[0.1], starts=["flat"],
              meshes=SLAB, ranks=[1, 2, 3]),
        block("ranks", "cone", hs=[0.05], meshes=DISK, ranks=[1, 2, 3]),
        block("ribbon-mesh", "ribbon-segment", models=MODELS_2D, actuations=ACTUATIONS[::2], hs=[0.01], meshes=MESHES_2D),
        block("ribbon-2d", "ribbon-segment", models=MODELS_2D, actuations=ACTUATIONS, hs=[0.01], seeds=[7],
              meshes=COARSE_2D),  # the second perturbation seed (the first is in the next block)
        block("ribbon-2d", "ribbon-segment", models=MODELS_2D, actuations=ACTUATIONS, hs=[0.2, 0.05, 0.01],
              steps=[0.125, 1.0], meshes=COARSE_2D)]
#: the larger grid (h down to 0.005, both starts: hours here): ``--wide``
WIDE = [*FULL[:-1], {**FULL[-1], "hs": [0.2, 0.05, 0.02, 0.01, 0.005], "starts": ["auto", "flat"]}]
#: h below the FULL grid's (``--thin``): the 3D slab (the coarse P2 segment, flat and default starts) down to
#: h = 0.001, and both 2D models at h = 0.005 on the coarse mesh (four actuations: cooling, a tight zone,
#: heating, heating near -1) and on the default mesh (the zone-following one) for the default actuation,
#: and at h = 0.002, 0.001 on the coarse mesh (cooling and heating): how thin each solver goes
THIN = [block("ribbon-3d-thin", "ribbon-segment", models=["3d"], actuations=[(0.5, 1.0), (-0.5, 0.5), (0.5, 0.2), (1.0, 0.5)],
              hs=[0.02, 0.01, 0.005, 0.001], starts=["flat", "auto"], meshes=SLAB),
        block("ribbon-2d-thin", "ribbon-segment", models=MODELS_2D, actuations=[(0.5, 1.0), (-0.5, 0.5), (0.5, 0.2), (0.0, -0.9)],
              hs=[0.005], meshes=COARSE_2D),
        block("ribbon-2d-thin", "ribbon-segment", models=MODELS_2D, actuations=[(0.5, 1.0)], hs=[0.005]),
        block("ribbon-2d-thin", "ribbon-segment", models=MODELS_2D, actuations=[(0.5, 1.0), (0.5, 0.2)], hs=[0.002, 0.001],
              meshes=COARSE_2D)]
#: what names a run (a row's identity: the scene's resolved model, s0, s, h, and the sweep's entries)
RUN_KEYS = ("family", "scene", "model", "s0", "s", "h", "step", "start", "seed", "mesh", "ranks")
FAILURE_CLASSES = (("line search", "line search"), ("shift", "shift limit"), ("no convergence", "iteration limit"),
                   ("initial energy", "non-finite energy"), ("nan", "non-finite energy"), ("inf", "non-finite energy"),
                   ("det f", "det F <= 0"), ("inverted", "det F <= 0"), ("outer loop", "constraint"),
                   ("augmented lagrangian", "constraint"), ("linear solve", "linear solve"), ("step", "continuation"))


def classify_failure(reason: str) -> str:
    low = reason.lower()
    for key, cls in FAILURE_CLASSES:
        if key in low:
            return cls
    return "other"


def lower_bound(s: dict, sc) -> float | None:
    """A lower bound of the energy of every state of the scene's discrete problem (see the module doc)."""
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS, min_stretching_density, rho

    d = sc.domain
    if sc.is3d:
        vol = 2 * sc.h * float(d.length) * float(d.width)
        rms = float((s.get("constraint_residual") or {}).get("L2", math.inf))
        return 3 * float(rho(sc.s0, sc.s)) ** (-1 / 3) * vol * max(0.0, 1 - rms)
    if d.kind == "ribbon":
        em = AREA_PRESERVING if sc.model == "2d-blended" else FREE_THICKNESS
        return sc.h * float(min_stretching_density(sc.s0, sc.s, em)) * float(d.length) * float(d.width)
    eb = (s.get("reference") or {}).get("energy_bound")
    return eb["stretching_min"] if eb else None


def checks(s: dict, sc) -> list[str]:
    """What is wrong with a converged run (empty: nothing)."""
    bad = []
    rc = s.get("recheck") or {}
    if not rc.get("consistent"):
        bad.append(f"recheck {rc}")
    e = s["energy"]
    if not math.isfinite(e["total"]):
        bad.append(f"energy {e['total']}")
    parts = [k for k in ("stretching", "bending", "interior_penalty_terms") if k in e]
    if parts and not abs(sum(e[k] for k in parts) - e["total"]) <= 1e-10 * abs(e["total"]):
        bad.append(f"energy parts {[e[k] for k in parts]} do not add up to {e['total']}")
    lower = lower_bound(s, sc)
    if lower is None:
        bad.append("no lower bound for this scene")
    elif not e["total"] >= lower * (1 - 1e-6):
        bad.append(f"energy {e['total']:.10g} below the lower bound {lower:.10g}")
    if sc.is3d:
        dF = s.get("det_F") or {}
        if not (dF.get("pointwise_min", -1) > 0 and dF.get("centroid_min", -1) > 0):
            bad.append(f"det F not positive: {dF}")
    return bad


def above_zone(s: dict, sc) -> bool | None:
    """Energy above the closed-form zone's on the segment (None: no closed form for this actuation)."""
    if sc.domain.kind != "ribbon" or not sc.s > sc.s0:
        return None
    from nemablend.forms import SphereRibbon
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS

    rib = SphereRibbon(sc.s0, sc.s, model=AREA_PRESERVING if sc.model == "2d-blended" else FREE_THICKNESS)
    zone = rib.energy(sc.h)["total"] * float(sc.domain.length) * float(sc.domain.width) / rib.ell
    return bool(s["energy"]["total"] > zone * (1 + 1e-6))


def _solve_mpi(scene: str, sets: list[str], ranks: int) -> dict:
    """The summary of the CLI's solve on ``ranks`` MPI ranks (a subprocess; raises on no summary)."""
    cli = Path(sys.executable).parent / "nemablend"
    with tempfile.TemporaryDirectory(prefix="stress_") as tmp:
        cmd = ["mpirun", "-n", str(ranks), "--oversubscribe", *(["--allow-run-as-root"] if os.geteuid() == 0 else []),
               str(cli), "solve", scene, "--json", "--allow-unstable", "--overwrite", "--out", tmp]
        for kv in sets:
            cmd += ["--set", kv]
        # a fresh mpirun: without this process's own MPI environment (a singleton's variables make it refuse)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_", "HYDRA_"))}
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
        out = p.stdout.strip()
        try:
            return json.loads(out[out.index("{"):])
        except ValueError:
            summary = Path(tmp) / "summary.json"
            if summary.exists():
                return json.loads(summary.read_text())
            raise RuntimeError(f"rc {p.returncode}, no summary: {(p.stderr + p.stdout).strip()[-300:]}") from None


def run_key(row: dict) -> tuple:
    """A run's identity (:data:`RUN_KEYS`; floats to 12 digits, so a value read back from JSON matches)."""
    return tuple(round(v, 12) if isinstance(v, float) else v for v in (row.get(k) for k in RUN_KEYS))


def runs(grid: list[dict]):
    """Every run of ``grid`` in order: (its block, its row with the grid's entries, its ``--set`` list)."""
    for b in grid:
        for model, (s0, s), h, step, start, seed, (mesh, msets), ranks in itertools.product(
                b["models"], b["actuations"], b["hs"], b["steps"], b["starts"], b["seeds"], b["meshes"].items(), b["ranks"]):
            sets = [f"{k}={v}" for k, v in (("model", model), ("s0", s0), ("s", s), ("h", h)) if v is not None]
            sets += [f"continuation.step={step}", f"start.kind={start}", f"start.seed={seed}", *msets,
                     "solver.verbose=false", "solver.recheck=true", "solver.max_it=400", "output.fields=false",
                     "output.png=false"]
            row = {"family": b["family"], "scene": b["scene"], "model": model, "s0": s0, "s": s, "h": h, "step": step,
                   "start": start, "seed": seed, "mesh": mesh, "ranks": ranks}
            yield b, row, sets


def resolved(b: dict, row: dict, sets: list[str]) -> dict:
    """The row with the scene's own model, s0, s and h where the grid left them to the scene (unchanged
    when the scene does not load: that run is then never 'done')."""
    from nemablend.solver import scene as scn

    try:
        sc = scn.load(b["scene"], sets)
    except Exception:  # noqa: BLE001 - the sweep itself reports the refusal
        return row
    return {**row, "model": sc.model, "s0": sc.s0, "s": sc.s, "h": sc.h}


def done_rows(paths: list[str]) -> list[dict]:
    """The rows of stored result files that ran (every outcome but ``skipped``)."""
    return [r for f in paths for r in json.loads(Path(f).read_text())["rows"] if r["outcome"] != "skipped"]


def pending_keys(grid: list[dict], done: list[dict]) -> set[tuple]:
    """The identities of the runs of ``grid`` to run given the ``done`` rows: those not done, and the
    rank-1 run of every multi-rank run not done (its reference must come from the same code: a stored
    rank-1 row may predate a solver change)."""
    have = {run_key(r) for r in done}
    keys = [run_key(resolved(b, row, sets)) for b, row, sets in runs(grid)]
    todo = {k for k in keys if k not in have}
    multi = {k[:-1] for k in todo if k[-1] > 1}
    return todo | {k for k in keys if k[-1] == 1 and k[:-1] in multi}


def reproduce(grid: list[dict], stored: list[dict], every: int, comm=MPI.COMM_WORLD, log=print,
              model: str | None = None, region_prefix: str | None = None, done: list[dict] | None = None,
              budget_s: float | None = None, s_max: float | None = None) -> tuple[list[dict], list[dict]]:
    """Re-run every ``every``-th stored run of ``grid`` (of ``model``, in a region starting with
    ``region_prefix``, with a uniform target s ≤ ``s_max``; not those in ``done``; a multi-rank run with
    its rank-1 run) and compare: the new
    rows, and one row per run with the stored and the new outcome and energy (a stored file stays valid
    if the code since gives the same)."""
    by_key = {run_key(r): r for r in stored}
    keys = [k for k in (run_key(resolved(b, row, sets)) for b, row, sets in runs(grid)) if k in by_key
            and model in (None, k[2]) and (by_key[k].get("region") or region(by_key[k])).startswith(region_prefix or "")
            and (s_max is None or (isinstance(by_key[k]["s"], (int, float)) and by_key[k]["s"] <= s_max))][::every]
    keys += [(*k[:-1], 1) for k in keys if k[-1] > 1]
    rows = sweep(grid, comm, log=log, select=set(keys), done=done, budget_s=budget_s)
    out = []
    for r in rows:
        old = by_key.get(run_key(r))
        if old is None or r["outcome"] == "skipped":
            continue
        e0, e1 = old.get("energy"), r.get("energy")
        rel = abs(e1 - e0) / abs(e0) if e0 is not None and e1 is not None else None
        out.append({**{k: r[k] for k in RUN_KEYS}, "outcome_stored": old["outcome"], "outcome": r["outcome"],
                    "energy_stored": e0, "energy": e1, "rel_diff": rel, "wall_s": r["wall_s"]})
    return rows, out


def pending(grid: list[dict], done: list[dict]) -> list[dict]:
    """The rows of the runs of ``grid`` that a sweep with these ``done`` rows runs (:func:`pending_keys`)."""
    todo = pending_keys(grid, done)
    return [{**row, **resolved(b, row, sets)} for b, row, sets in runs(grid) if run_key(resolved(b, row, sets)) in todo]


def sweep(grid: list[dict], comm=MPI.COMM_WORLD, log=print, budget_s: float | None = None,
          done: list[dict] | None = None, select: set[tuple] | None = None) -> list[dict]:
    """Run every block of ``grid`` (:func:`block`) and return one row per run (``budget_s``: after that
    much wall time the remaining runs are listed as ``skipped``, not started; ``done``: rows of earlier
    runs, whose identities are not run again except the rank-1 runs of multi-rank runs not done:
    :func:`pending_keys`; ``select``: only the runs with these identities)."""
    from nemablend.solver import scene as scn
    from nemablend.solver.run import solve

    todo = pending_keys(grid, done) if done else None
    if select is not None:
        todo = select if todo is None else todo & select
    rows: list[dict] = []
    t_start = time.perf_counter()
    for b, row, sets in runs(grid):
        ranks = row["ranks"]
        if todo is not None and run_key(resolved(b, row, sets)) not in todo:
            continue
        t0 = time.perf_counter()
        if budget_s is not None and t0 - t_start > budget_s:
            row.update(outcome="skipped", region=region(row), wall_s=0.0)
            rows.append(row)
            continue
        try:
            sc = scn.load(b["scene"], sets)
            row.update(model=sc.model, s0=sc.s0, s=sc.s, h=sc.h)
            out = solve(sc, comm=comm).summary if ranks == 1 else _solve_mpi(b["scene"], sets, ranks)
        except scn.SceneError as err:
            row.update(outcome="refused", reason=str(err))
        except Exception as err:  # noqa: BLE001 - a crash is an outcome of the sweep (and a bug to fix)
            row.update(outcome="crashed", reason=f"{type(err).__name__}: {err}"[:300])
        else:
            row.update(newton_iterations=out["newton_iterations"]["total"], energy=(out["energy"] or {}).get("total"),
                       flat=out["flat"], dofs=out["dofs"])
            if not out["converged"]:
                row.update(outcome=f"failed: {classify_failure(out['failure']['reason'])}",
                           reason=out["failure"]["reason"][:200], step_failed=out["failure"]["step"])
            else:
                bad = checks(out, sc)
                row.update(outcome="wrong" if bad else ("stable" if out["stable"] else "unstable"),
                           problems=bad, above_zone=above_zone(out, sc), recheck=out["recheck"],
                           lower_bound=lower_bound(out, sc))
                if sc.is3d:
                    row["det_F_min"] = (out.get("det_F") or {}).get("pointwise_min")
        row["region"] = region(row)
        if ranks > 1:  # the same run on one rank (the product puts it first): same outcome, same energy
            ref = next((r for r in rows if r["ranks"] == 1
                        and run_key(r)[:-1] == run_key(row)[:-1]), None)
            same = ref is not None and ref["outcome"] == row["outcome"] and (
                ref.get("energy") is None and row.get("energy") is None
                or abs(ref["energy"] - row["energy"]) <= 1e-8 * abs(ref["energy"]))
            row["rank1_energy"] = ref.get("energy") if ref else None
            if not same and row["outcome"] in ("stable", "unstable"):
                row.setdefault("problems", []).append(f"differs from the rank-1 run: {ref and ref['outcome']}, "
                                                      f"{ref and ref.get('energy')}")
                row["outcome"] = "wrong"
            row["same_as_rank1"] = same
        row["wall_s"] = round(time.perf_counter() - t0, 2)
        rows.append(row)
        log(json.dumps(row, default=str))
    return rows


def region(row: dict) -> str:
    """The actuation's region: cooling (s > s₀) or heating (s < s₀), ``near -1`` when min(s₀, s) ≤ −0.9."""
    s0, s = row["s0"], row["s"]
    if s0 is None or s is None:
        return "?"
    return ("heating" if s < s0 else "cooling") + (", near -1" if min(s0, s) <= -0.9 else "")


def _counts(rows: list[dict], by: tuple[str, ...], classes: list[str]) -> list[str]:
    lines = [f"| {' | '.join(by)} | runs | " + " | ".join(classes) + " | above zone | wall s |",
             "|" + "---|" * (len(by) + len(classes) + 3)]
    keys = sorted({tuple(str(r[k]) for k in by) for r in rows})
    for key in keys:
        sel = [r for r in rows if tuple(str(r[k]) for k in by) == key]
        lines.append(f"| {' | '.join(key)} | {len(sel)} | " + " | ".join(str(sum(r["outcome"] == c for r in sel)) for c in classes)
                     + f" | {sum(bool(r.get('above_zone')) for r in sel)} | {sum(r['wall_s'] for r in sel):.0f} |")
    return lines


def table(rows: list[dict]) -> str:
    """Counts of the outcomes by family and model, by region, by h, by mesh, by continuation step and by ranks."""
    classes = sorted({r["outcome"] for r in rows})
    out = []
    for by in (("family", "model"), ("family", "region"), ("family", "h"), ("family", "mesh"), ("family", "step"),
               ("family", "scene", "ranks")):
        out += _counts(rows, by, classes) + [""]
    same = [r for r in rows if r["ranks"] > 1]
    if same:
        out.append(f"multi-rank runs with the rank-1 outcome and energy (1e-8): {sum(bool(r.get('same_as_rank1')) for r in same)}"
                   f" of {len(same)}")
    out.append(f"total: {len(rows)} runs; " + ", ".join(f"{c}: {sum(r['outcome'] == c for r in rows)}" for c in classes)
               + f"; wrong answers: {sum(r['outcome'] == 'wrong' for r in rows)}; wall {sum(r['wall_s'] for r in rows):.0f} s")
    return "\n".join(out) + "\n"


def _commit() -> str | None:
    """The checkout's commit (``+dirty`` with uncommitted changes): which code a result file ran."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (head + ("+dirty" if dirty else "")) or None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the CI-sized subset")
    ap.add_argument("--wide", action="store_true", help="the larger grid (hours)")
    ap.add_argument("--thin", action="store_true", help="the grid of h below FULL's (3D to 0.001, 2D at 0.005)")
    ap.add_argument("--skip-done", nargs="+", default=None, metavar="RAW",
                    help="do not run what these result .json files ran (their rows are the rank-1 references)")
    ap.add_argument("--family", default=None, help="only the grid's blocks of this family")
    ap.add_argument("--scene", default=None, help="only the grid's blocks of this scene")
    ap.add_argument("--reproduce", nargs="+", default=None, metavar="RAW",
                    help="re-run every --every-th run these result files ran and compare outcome and energy")
    ap.add_argument("--every", type=int, default=10, help="with --reproduce: the sampling step")
    ap.add_argument("--model", default=None, help="with --reproduce: only this model's runs")
    ap.add_argument("--region", default=None, help="with --reproduce: only runs whose region starts so (heating)")
    ap.add_argument("--s-max", type=float, default=None, help="with --reproduce: only runs whose target s is at most this")
    ap.add_argument("--pending", action="store_true", help="no runs: list the runs of the grid not yet done")
    ap.add_argument("--budget", type=float, default=None, help="wall seconds after which no run is started")
    ap.add_argument("--last", type=int, default=None, help="only the last N blocks of the grid (a second process)")
    ap.add_argument("--merge", nargs="+", default=None, help="no runs: the table of these result .json files together")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "stress"))
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    grid = QUICK if a.quick else (WIDE if a.wide else (THIN if a.thin else FULL))
    tag = "quick" if a.quick else ("wide" if a.wide else ("thin" if a.thin else "full"))
    if a.merge:  # the rows that ran (skipped ones are left to the other files; a run in two files counts once)
        every = done_rows(a.merge)
        rows = list({run_key(r): r for r in every}.values())
        text = table(rows) + (f"{len(every) - len(rows)} rows superseded by the same run in a later file\n"
                              if len(every) > len(rows) else "")
        print(text)
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / f"{tag}.json").write_text(json.dumps({"merged": a.merge, "rows": rows}, indent=1, default=str) + "\n")
        (Path(a.out) / f"{tag}.md").write_text(f"# stress sweep ({tag}, merged from {len(a.merge)} processes)\n\n" + text)
        return 0
    if a.last:
        grid, tag = grid[-a.last:], f"{tag}-last{a.last}"
    if a.family or a.scene:
        grid = [b for b in grid if a.family in (None, b["family"]) and a.scene in (None, b["scene"])]
        tag += "".join(f"-{v}" for v in (a.family, a.scene) if v)
    done = done_rows(a.skip_done) if a.skip_done else []
    if a.skip_done:
        tag += "-rest"
    if a.reproduce:
        new, rep = reproduce(grid, done_rows(a.reproduce), a.every, comm,
                             log=(lambda s: print(s, flush=True)) if comm.rank == 0 else (lambda s: None),
                             model=a.model, region_prefix=a.region, done=done or None, budget_s=a.budget,
                             s_max=a.s_max)
        if comm.rank == 0:
            diffs = [r["rel_diff"] for r in rep if r["rel_diff"] is not None]
            same = sum(r["outcome"] == r["outcome_stored"] for r in rep)
            print(f"reproduced {len(rep)} stored runs: {same} with the stored outcome; largest relative energy "
                  f"difference {max(diffs, default=float('nan')):.2e}")
            Path(a.out).mkdir(parents=True, exist_ok=True)
            (Path(a.out) / f"{tag}-reproduce.json").write_text(json.dumps(
                {"commit": _commit(), "argv": sys.argv[1:], "rows": new, "comparison": rep}, indent=1, default=str) + "\n")
        return 0
    if a.pending:
        todo = pending(grid, done)
        for row in todo:
            print(json.dumps(row))
        have = {run_key(r) for r in done}
        print(f"{len(todo)} of {sum(1 for _ in runs(grid))} runs to run: {sum(run_key(r) not in have for r in todo)} not done, "
              f"{sum(run_key(r) in have for r in todo)} done rank-1 references re-run")
        return 0
    rows = sweep(grid, comm, log=(lambda s: print(s, flush=True)) if comm.rank == 0 else (lambda s: None),
                 budget_s=a.budget, done=done)
    if comm.rank == 0:
        text = table(rows)
        print(text)
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{tag}.json").write_text(json.dumps({"ranks": comm.size, "commit": _commit(), "argv": sys.argv[1:], "rows": rows},
                                                    indent=1, default=str) + "\n")
        (out / f"{tag}.md").write_text(f"# stress sweep ({tag}, {comm.size} rank(s))\n\n" + text)
    return 0 if not any(r["outcome"] in ("wrong", "crashed") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
