"""The BLAS under MUMPS: the reference BLAS against OpenBLAS, in one run, on the same scenes.

Debian's MUMPS calls ``libblas.so.3``, which the alternatives system resolves to the reference BLAS
(package ``libblas3``) unless an optimised one is installed; ``make setup`` installs
``libopenblas0-serial`` (serial: each MPI rank one thread, so the ranks do not oversubscribe the
cores). The factorisation's dense frontal kernels are where the two differ. This benchmark solves
each scene twice per BLAS, each in its own process: the reference BLAS by putting its folder first on
``LD_LIBRARY_PATH`` (``/usr/lib/x86_64-linux-gnu/blas`` and ``lapack``), OpenBLAS as installed. A
first run of each scene warms the JIT cache (the kernels do not depend on the BLAS), so every timed
run is warm. Each run reports the Newton iterations, the solve time, the factorisation-and-solve time
(``wall_time_s.factor_solve``), the energy and the BLAS the process loaded; the table gives the
median of the repeats, the ratio reference / OpenBLAS, and the relative energy difference (round-off:
the same Newton path, another summation order).

    .venv/bookworm/bin/python benchmarks/bench_blas.py --out benchmarks/results/blas
    .venv/bookworm/bin/python benchmarks/bench_blas.py --scenes 2d-segment --repeat 1   # a quick look
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_DIRS = ("/usr/lib/x86_64-linux-gnu/blas", "/usr/lib/x86_64-linux-gnu/lapack")

#: name -> (ranks, nemablend solve arguments)
SCENES: dict[str, tuple[int, list[str]]] = {
    "2d-segment": (1, ["ribbon-segment", "--set", "domain.cells=[48, 16]"]),
    "2d-ribbon-demo": (2, ["ribbon"]),  # the 2D demo default: the full ribbon, 88 x 8, paper's model
    "3d-segment": (1, ["ribbon-segment", "--set", "model=3d", "--set", "domain.size=0.14"]),
}


def environment(blas: str) -> dict:
    env = dict(os.environ)
    if blas == "reference":
        env["LD_LIBRARY_PATH"] = ":".join([*REFERENCE_DIRS, env.get("LD_LIBRARY_PATH", "")]).rstrip(":")
    env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def blas_of(env: dict) -> str:
    """The BLAS a child process with this environment loads (``nemablend.solver.environment.loaded_blas``)."""
    code = ("import petsc4py.PETSc; from nemablend.solver.environment import loaded_blas; print(loaded_blas())")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.strip()


def solve(name: str, blas: str, out: Path) -> dict:
    ranks, args = SCENES[name]
    cmd = [sys.executable, "-m", "nemablend.solver.cli", "solve", *args, "--quiet", "--out", str(out),
           "--set", "output.fields=false", "--set", "output.png=false"]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--allow-run-as-root", "--oversubscribe", *cmd]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=environment(blas), cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 3):
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    w = s["wall_time_s"]
    return {"scene": name, "blas": blas, "ranks": ranks, "dofs": sum(v for v in s["dofs"].values()),
            "newton": s["newton_iterations"]["total"], "solve_s": w["solve"], "factor_s": w.get("factor_solve"),
            "process_s": wall, "energy": s["energy"]["total"], "stable": s["stable"], "load": load}


def report(rows: list[dict]) -> str:
    lines = ["| scene | ranks | dofs | Newton its (ref / OpenBLAS) | solve s, reference | solve s, OpenBLAS | ratio | "
             "factor s, reference | factor s, OpenBLAS | ratio | rel. energy difference |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["scene"] for r in rows):
        by = {b: [r for r in rows if r["scene"] == name and r["blas"] == b] for b in ("reference", "openblas")}
        if not by["reference"] or not by["openblas"]:
            continue
        med = {b: {k: statistics.median(r[k] for r in v) for k in ("solve_s", "factor_s")} for b, v in by.items()}
        e_ref, e_opt = by["reference"][0]["energy"], by["openblas"][0]["energy"]
        its = f"{by['reference'][0]['newton']} / {by['openblas'][0]['newton']}"
        r0 = by["reference"][0]
        lines.append(f"| {name} | {r0['ranks']} | {r0['dofs']} | {its} | {med['reference']['solve_s']:.1f} | "
                     f"{med['openblas']['solve_s']:.1f} | {med['reference']['solve_s'] / med['openblas']['solve_s']:.2f} | "
                     f"{med['reference']['factor_s']:.1f} | {med['openblas']['factor_s']:.1f} | "
                     f"{med['reference']['factor_s'] / med['openblas']['factor_s']:.2f} | {abs(e_opt / e_ref - 1):.1e} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", default=None, help="folder for results.jsonl and table.md")
    a = ap.parse_args(argv)
    libs = {b: blas_of(environment(b)) for b in ("reference", "openblas")}
    print(f"[bench_blas] reference: {libs['reference']}\n[bench_blas] openblas: {libs['openblas']}", flush=True)
    if "openblas" not in libs["openblas"] or "openblas" in libs["reference"]:
        print("[bench_blas] OpenBLAS is not installed (make setup installs it) or the reference BLAS is missing",
              file=sys.stderr)
        return 1
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.scenes:
            solve(name, "openblas", Path(tmp) / f"{name}-warm")  # the JIT cache, once
            for k in range(a.repeat):
                for blas in ("reference", "openblas"):  # interleaved: the load drifts alike for both
                    r = solve(name, blas, Path(tmp) / f"{name}-{blas}-{k}")
                    r["library"] = libs[blas]
                    rows.append(r)
                    print(f"[bench_blas] {name} {blas}: {r['newton']} its, solve {r['solve_s']:.1f} s, "
                          f"factor {r['factor_s']:.1f} s, E = {r['energy']:.13g}, load {r['load']:.1f}", flush=True)
    table = report(rows)
    print(table)
    if a.out:
        from nemablend.solver.output import atomic_write_text

        out = Path(a.out)
        atomic_write_text(out / "results.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
        atomic_write_text(out / "table.md", table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
