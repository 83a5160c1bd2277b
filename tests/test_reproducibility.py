"""The same scene on 1, 2 and 3 ranks gives the same result, and a rerun gives the same result again.

Each solve runs the CLI (``--json``) in a subprocess. The reference of each comparison is the serial
run. Tolerances: 1e-10 relative in the energy between rank counts (the partition changes only the
order of floating-point sums and MUMPS's pivot order: after a converged Newton the energies differ
by ~1e-15 relative, measured 6.7e-16 on 2 and on 3 ranks in 2D, 4.4e-16 and 2.2e-16 in 3D); the
certificate (stable, number of negative eigenvalues) must be identical; the continuation's parameter
values too (a different step sequence would be another path). A rerun on the same rank count:
1e-13 relative (measured: bitwise equal, serially and on 2 ranks; threaded BLAS may reorder sums).

The start's seeded perturbation is a function of position only (docs/scenes.md): the start state on
2 ranks equals the serial one node for node, and (2D) the documented Legendre field itself.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import clean_env, mpirun_prefix

SCENE_2D = ["ribbon-segment", "--set", "start.kind=flat", "--set", "domain.length=1.0", "--set", "domain.cells=[6,4]"]
SCENE_3D = ["ribbon-segment", "--set", "model=3d", "--set", "start.kind=flat", "--set", "domain.length=1.0",
            "--set", "h=0.05", "--set", "domain.size=0.25", "--set", "discretisation.degree=2"]
RTOL_RANKS = 1e-10
RTOL_RERUN = 1e-13


def _run(cmd: list[str], nprocs: int) -> subprocess.CompletedProcess:
    if nprocs > 1:
        cmd = mpirun_prefix(nprocs) + cmd
    return subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), timeout=900)


def _solve(args: list[str], out: Path, nprocs: int) -> dict:
    proc = _run([sys.executable, "-m", "nemablend.solver.cli", "solve", *args, "--json", "--out", str(out)], nprocs)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout[proc.stdout.index("{"):proc.stdout.rindex("}") + 1])
    assert s["ranks"] == nprocs and s["converged"]
    return s


def _values(s: dict) -> list[float]:
    return [x.get("s", x.get("t")) for x in s["newton_iterations"]["per_step"]]


@pytest.mark.parametrize("scene", [SCENE_2D, SCENE_3D], ids=["2d", "3d"])
def test_energy_and_certificate_do_not_depend_on_the_rank_count(tmp_path: Path, scene: list[str]):
    runs = {n: _solve(scene, tmp_path / f"n{n}", n) for n in (1, 2, 3)}
    ref = runs[1]
    assert len(ref["newton_iterations"]["per_step"]) >= 3  # a continuation, not a single solve
    for n in (2, 3):
        s = runs[n]
        rel = abs(s["energy"]["total"] / ref["energy"]["total"] - 1)
        assert rel <= RTOL_RANKS, (n, s["energy"]["total"], ref["energy"]["total"])
        assert (s["stable"], s["negative_eigenvalues"]) == (ref["stable"], ref["negative_eigenvalues"])
        assert _values(s) == _values(ref)
    if scene is SCENE_2D:  # the parallel rerun (MUMPS's distributed factorisation, the reductions)
        again = _solve(scene, tmp_path / "n2-again", 2)
        assert abs(again["energy"]["total"] / runs[2]["energy"]["total"] - 1) <= RTOL_RERUN
        assert again["negative_eigenvalues"] == runs[2]["negative_eigenvalues"]
    else:
        again = _solve(scene, tmp_path / "n1-again", 1)
        assert abs(again["energy"]["total"] / ref["energy"]["total"] - 1) <= RTOL_RERUN


START = """
import sys
import numpy as np
from mpi4py import MPI
from nemablend.solver import run, scene as scn
from nemablend.solver.output import write_state_npz

comm = MPI.COMM_WORLD
sc = run.resolve(scn.load(sys.argv[2], sys.argv[3:]))
if sc.is3d:
    prob = run.slab_problem(sc, comm)
    prob.start_flat()
    state = {"u": prob.u}
else:
    msh, _ = run.mesh_2d(sc, comm)
    P = run.sheet_problem(sc, msh, comm)
    P.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]), perturb=sc.start.perturbation, seed=sc.start.seed)
    state = {"y": P.y}
write_state_npz(sys.argv[1], state, {"perturbation": sc.start.perturbation, "seed": sc.start.seed}, comm)
"""


def _start_rows(tmp_path: Path, scene: list[str], nprocs: int) -> tuple[np.ndarray, np.ndarray, dict]:
    prog = tmp_path / "start.py"
    prog.write_text(START)
    out = tmp_path / f"start{nprocs}.npz"
    overrides = [scene[i] for i in range(2, len(scene), 2)]
    proc = _run([sys.executable, str(prog), str(out), scene[0], *overrides], nprocs)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out) as z:
        name = "u" if "u.x" in z.files else "y"
        x, v, meta = z[f"{name}.x"], z[f"{name}.v"], json.loads(str(z["meta"]))
    order = np.lexsort(np.round(x, 12).T[::-1])
    return x[order], v[order], meta


@pytest.mark.parametrize("scene", [SCENE_2D, SCENE_3D], ids=["2d", "3d"])
def test_the_seeded_start_does_not_depend_on_the_partition(tmp_path: Path, scene: list[str]):
    x1, v1, meta = _start_rows(tmp_path, scene, 1)
    x2, v2, _ = _start_rows(tmp_path, scene, 2)
    assert x1.shape == x2.shape and np.allclose(x1, x2, rtol=0, atol=1e-14)
    eps = meta["perturbation"]
    z = v1[:, 2]
    assert np.ptp(z) > 0.1 * eps  # the perturbation is there (the test can fail)
    # node for node: round-off of the node coordinates (~1e-16) times the field's slope (~eps)
    assert np.allclose(v1, v2, rtol=0, atol=1e-13 * max(1.0, eps)), float(np.abs(v1 - v2).max())
    if scene is SCENE_2D:  # the documented field: ε Σ a_ij P_i(ξ) P_j(η) on the bounding box [0, 1]²
        from nemablend.solver.problem import perturbation

        expected = perturbation(x1.T, eps, meta["seed"], (0.0, 1.0, 0.0, 1.0))
        assert np.allclose(z, expected, rtol=0, atol=1e-14), float(np.abs(z - expected).max())
        assert np.allclose(v1[:, :2], x1[:, :2], rtol=0, atol=1e-14)  # the flat start: y = (x, y, 0) + ε w e_z
