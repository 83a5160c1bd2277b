"""Helpers for tests: run a demo or a CLI command serially and under ``mpirun -n 2``."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def mpirun_prefix(nprocs: int) -> list[str]:
    """``mpirun -n N`` with the flags this machine needs (root, 2 cores)."""
    cmd = ["mpirun", "-n", str(nprocs), "--oversubscribe"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.insert(1, "--allow-run-as-root")
    return cmd


def clean_env() -> dict[str, str]:
    """The environment minus the MPI singleton variables of this (pytest) process."""
    return {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_COMM", "PMIX_", "OMPI_MCA_orte", "OMPI_FILE"))}


def run_script(script: str | Path, args: list[str], nprocs: int = 1, timeout: float = 1200) -> subprocess.CompletedProcess:
    """Run a Python script of the project with this interpreter, under mpirun if nprocs > 1."""
    cmd = [sys.executable, str(ROOT / script), *args]
    if nprocs > 1:
        cmd = mpirun_prefix(nprocs) + cmd
    proc = subprocess.run(cmd, cwd=ROOT, env=clean_env(), capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n{proc.stderr[-4000:]}")
    return proc


def run_demo(script: str | Path, outdir: Path, args: list[str] | None = None, nprocs: int = 1,
             timeout: float = 1200) -> dict:
    """Run a demo with ``--out outdir`` and return its summary.json (asserting it was written)."""
    proc = run_script(script, ["--out", str(outdir), *(args or [])], nprocs=nprocs, timeout=timeout)
    summary = Path(outdir) / "summary.json"
    assert summary.is_file(), f"{script} wrote no summary.json in {outdir}\n{proc.stdout[-2000:]}"
    data = json.loads(summary.read_text())
    assert data.get("ranks") == nprocs, f"summary says ranks={data.get('ranks')}, ran with {nprocs}"
    for name in data.get("files", {}).values() if isinstance(data.get("files"), dict) else data.get("files", []):
        assert (Path(outdir) / name).exists(), f"summary lists {name} but it is not in {outdir}"
    return data


def ufl_coordinate_2d():
    """A SpatialCoordinate on an abstract triangle domain (no mesh, no dolfinx; ufl 2022 and 2024)."""
    import ufl

    try:
        import basix.ufl

        dom = ufl.Mesh(basix.ufl.element("Lagrange", "triangle", 1, shape=(2,)))
    except (ImportError, AttributeError):
        dom = ufl.Mesh(ufl.VectorElement("Lagrange", ufl.triangle, 1))
    return ufl.SpatialCoordinate(dom)


def check_newton_derivatives(N, d, eps: float = 1e-5, rtol: float = 1e-6):
    """Central differences of an ``InertiaNewton``'s assembled energy and residual at its current x
    along ``d``: the residual's slope gᵀd and the Hessian's product H d must match them to ``rtol``
    (truncation O(eps²) ≈ 1e-10 relative at eps = 1e-5). x is restored; returns (fd H d, H d) for
    further checks (the caller destroys them)."""
    from petsc4py import PETSc

    x = N.x
    x0 = x.copy()
    N._residual()
    g0 = N.b.copy()
    N._hessian()
    Kd = d.duplicate()
    N.A.mult(d, Kd)
    vals, grads = [], []
    for sgn in (1.0, -1.0):
        x.waxpy(sgn * eps, d, x0)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        vals.append(N.energy())
        N._residual()
        grads.append(N.b.copy())
    fd_slope, slope = (vals[0] - vals[1]) / (2 * eps), g0.dot(d)
    assert abs(fd_slope - slope) <= rtol * abs(slope), (fd_slope, slope)
    fd_Kd = grads[0].copy()
    fd_Kd.axpy(-1.0, grads[1])
    fd_Kd.scale(1 / (2 * eps))
    diff = fd_Kd.copy()
    diff.axpy(-1.0, Kd)
    assert diff.norm() <= rtol * Kd.norm(), (diff.norm(), Kd.norm())
    x0.copy(x)
    x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    for v in (x0, g0, diff, *grads):
        v.destroy()
    return fd_Kd, Kd
