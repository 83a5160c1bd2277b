"""A demo's default against an earlier commit of the project, on this machine, in one run.

``demos/sphere_ribbon_2d.py`` (``--demo 2d``, the default) with its defaults (the full sphere ribbon, 88 × 8 cells, h = 0.01, the
paper's model, ``mpirun -n 2``) is run from this checkout and from a baseline commit (default
``6559439``, the state the performance work started from), each **cold** (a fresh home folder, so an
empty JIT cache) and then **warm** (the same folder again). The baseline is checked out into a
temporary folder and set up by its own ``scripts/setup`` (its own venv, editable install of that
tree). The machine's BLAS is shared: the baseline is run with Debian's reference BLAS, as its set-up
left the machine, and — to separate the levers — also with the OpenBLAS this checkout's set-up
installs. Each run reports the process wall time (measured here, the same way for both codes), and
from its ``summary.json`` the Newton iterations and the energy. ``--demo 3d`` runs the 3D segment demo
``demos/sphere_ribbon_3d.py`` with its defaults instead (P3 slab on [0, 3]×[0, 1], h = 0.01, lift2d start).

    .venv/bookworm/bin/python benchmarks/bench_baseline.py --out benchmarks/results/baseline
    .venv/bookworm/bin/python benchmarks/bench_baseline.py --demo 3d --out benchmarks/results/baseline3d
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_blas import environment  # the same BLAS switch as the BLAS benchmark (this folder is on sys.path)

ROOT = Path(__file__).resolve().parents[1]
MPIRUN = ["mpirun", "-n", "2", "--allow-run-as-root", "--oversubscribe"]
DEMOS = {"2d": "demos/sphere_ribbon_2d.py", "3d": "demos/sphere_ribbon_3d.py"}


def venv_python(tree: Path) -> Path:
    codename = [ln.split("=", 1)[1].strip().strip('"') for ln in Path("/etc/os-release").read_text().splitlines()
                if ln.startswith("VERSION_CODENAME=")][0]
    return tree / ".venv" / codename / "bin" / "python"


def checkout(commit: str, where: Path) -> Path:
    """The baseline tree (git worktree, detached) with its own venv."""
    tree = where / f"nemablend-{commit}"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit], check=True,
                   capture_output=True)
    subprocess.run(["bash", "scripts/setup"], cwd=tree, check=True, capture_output=True)
    return tree


def run_demo(tree: Path, home: Path, out: Path, reference_blas: bool, demo: str = "2d") -> dict:
    env = {k: v for k, v in environment("reference" if reference_blas else "openblas").items()
           if not k.startswith(("NEMABLEND_CACHE", "XDG_CACHE"))}
    env["HOME"] = str(home)  # a fresh home: an empty JIT cache (cold), then the same one again (warm)
    cmd = MPIRUN + [str(venv_python(tree)), DEMOS[demo], "--out", str(out)]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {tree} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    its = s.get("newton_iterations")
    its = its.get("total") if isinstance(its, dict) else its
    energy = s.get("energy")
    energy = energy.get("total") if isinstance(energy, dict) else energy
    return {"wall_s": wall, "newton": its, "energy": energy, "load": load}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="6559439")
    ap.add_argument("--demo", default="2d", choices=sorted(DEMOS), help="which demo's default run")
    ap.add_argument("--out", default=None, help="folder for results.json and table.md")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = checkout(a.baseline, tmp)
        try:
            configs = [(f"{a.baseline}, reference BLAS", base, True), (f"{a.baseline}, OpenBLAS", base, False),
                       ("this checkout (OpenBLAS)", ROOT, False)]
            for k, (label, tree, ref) in enumerate(configs):
                home = tmp / f"home{k}"
                home.mkdir()
                for phase in ("cold", "warm"):
                    r = run_demo(tree, home, tmp / f"out{k}-{phase}", ref, a.demo)
                    r.update({"code": label, "cache": phase, "demo": DEMOS[a.demo]})
                    rows.append(r)
                    print(f"[bench_baseline] {label}, {phase}: {r['wall_s']:.1f} s, {r['newton']} Newton its, "
                          f"E = {r['energy']:.13g}, load {r['load']:.1f}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    ref = {c: next(r for r in rows if r["code"] == configs[0][0] and r["cache"] == c) for c in ("cold", "warm")}
    lines = ["| code | cache | wall s | Newton its | energy | speed-up against the baseline as set up |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['code']} | {r['cache']} | {r['wall_s']:.1f} | {r['newton']} | {r['energy']:.13g} | "
                     f"{ref[r['cache']]['wall_s'] / r['wall_s']:.2f} |")
    table = "\n".join(lines)
    print(table)
    if a.out:
        sys.path.insert(0, str(ROOT))
        from nemablend.solver.output import atomic_write_json, atomic_write_text

        atomic_write_json(Path(a.out) / "results.json", rows)
        atomic_write_text(Path(a.out) / "table.md", table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
