"""The full h-study as a benchmark: run (or resume) it, then publish its tables and figures.

    nice mpirun -n 2 --allow-run-as-root --oversubscribe .venv/bookworm/bin/python \\
        benchmarks/bench_thickness.py --work results/thickness_full [study options]

The study itself is ``solver.thickness`` (``nemablend study thickness``); its points live in
``--work`` (git-ignored, resumable: finished points are skipped). This script then copies the
deliverables — ``tables.md``, ``results.json``, ``config.json``, the PNG figures, every point's
``summary.json`` and the segment check — to ``benchmarks/results/thickness/`` and records the exact
command in ``COMMAND.txt``. Mid-surface CSVs stay in ``--work`` (large).
"""
from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpi4py import MPI  # noqa: E402

from solver import thickness  # noqa: E402

DEST = ROOT / "benchmarks" / "results" / "thickness"


def publish(work: Path, dest: Path, command: str) -> None:
    """Copy the study's deliverables from ``work`` to ``dest`` (rank 0)."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("tables.md", "results.json", "config.json", "segment_check.md", "segment_check.json"):
        if (work / name).is_file():
            shutil.copy2(work / name, dest / name)
    for png in work.glob("*.png"):
        shutil.copy2(png, dest / png.name)
    for summ in (work / "points").glob("*/summary.json"):
        target = dest / "points" / summ.parent.name
        target.mkdir(parents=True, exist_ok=True)
        shutil.copy2(summ, target / "summary.json")
    (dest / "COMMAND.txt").write_text(f"# {time.strftime('%Y-%m-%d %H:%M %Z')}, {MPI.COMM_WORLD.size} rank(s)\n{command}\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default=str(ROOT / "results" / "thickness_full"), help="study folder (resumable)")
    ap.add_argument("--dest", default=str(DEST))
    ap.add_argument("--publish-only", action="store_true", help="only copy an existing study's outputs")
    a, rest = ap.parse_known_args()
    command = " ".join(shlex.quote(x) for x in sys.argv)
    if not a.publish_only:
        thickness.main(["--out", a.work] + rest)
    if MPI.COMM_WORLD.rank == 0:
        publish(Path(a.work), Path(a.dest), command)
        print(f"published to {a.dest}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
