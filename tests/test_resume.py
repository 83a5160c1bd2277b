"""Interrupting a solve (SIGINT; SIGTERM of ``mpirun``) and resuming it with ``--resume``.

The claim tested: an interrupted continuation leaves ``summary.json`` (not converged, the failure says
"interrupted (SIGNAL)" and names the last good state) and a resume from that state ends in the
uninterrupted run's result. The reference is the uninterrupted run of the same scene; the
tolerance 1e-10 relative: the resumed run takes the same Newton iterations from the same state at
the same parameter values (the step size is saved), so serially the energies agree to the last bit
(measured: 0 difference); resuming on another number of ranks than the interrupted run changes only
the order of floating-point sums (~1e-14 relative after a converged Newton).

The scene: the flat-start continuation of a 1 × 1 ribbon segment, 12 × 6 cells, s 0.5 → 1 in 8
steps (11 s on 2 ranks, 9 s of it after the first saved step: Open MPI sends its SIGTERM only
``odls_base_sigkill_timeout`` seconds, 1 by default, after ``mpirun`` got one, and a shorter run
ended before that on a quiet machine); the 3D one a P2 slab of the same segment at h = 0.05 (729
dofs, 4 steps, 7 s).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import clean_env, mpirun_prefix

NEMABLEND = [sys.executable, "-m", "nemablend.solver.cli"]
SCENE_2D = ["ribbon-segment", "--set", "start.kind=flat", "--set", "domain.length=1.0", "--set", "domain.cells=[12,6]",
            "--set", "continuation.step=0.0625"]
SCENE_3D = ["ribbon-segment", "--set", "model=3d", "--set", "start.kind=flat", "--set", "domain.length=1.0",
            "--set", "h=0.05", "--set", "domain.size=0.25", "--set", "discretisation.degree=2"]
RTOL = 1e-10


def _solve(args: list[str], out: Path, nprocs: int = 1, extra: list[str] | None = None) -> subprocess.CompletedProcess:
    cmd = [*NEMABLEND, "solve", *args, "--quiet", *(extra or ["--out", str(out)])]
    if nprocs > 1:
        cmd = mpirun_prefix(nprocs) + cmd
    return subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), timeout=600)


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _interrupt(args: list[str], out: Path, sig: int, nprocs: int = 1) -> tuple[int, str]:
    """Start a solve, send ``sig`` as soon as its first last good state is on disk; (exit code, stderr).

    Under mpirun with Open MPI's default timing (docs/scenes.md): the SIGTERM reaches the ranks 1 s after
    mpirun got it and the SIGKILL 1 s later; the ranks stop together at their next Newton iteration.
    """
    cmd = [*NEMABLEND, "solve", *args, "--quiet", "--out", str(out)]
    env = clean_env()
    if nprocs > 1:
        cmd = mpirun_prefix(nprocs) + cmd
    err = out.parent / f"{out.name}.stderr"
    with open(err, "w") as fh:
        # SIGINT at its default in the child: a test run in the background of a shell inherits it ignored
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh, env=env,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.monotonic() + 300
        while not (out / "last_good.json").exists():
            assert proc.poll() is None, f"the solve ended ({proc.returncode}) before its first step:\n{err.read_text()}"
            assert time.monotonic() < deadline, "no last good state after 300 s"
            time.sleep(0.02)
        proc.send_signal(sig)
        code = proc.wait(timeout=120)
    return code, err.read_text()


def _steps(s: dict) -> list[tuple[float, int]]:
    return [(x.get("s", x.get("t")), x["newton_iterations"]) for x in s["newton_iterations"]["per_step"]]


@pytest.fixture(scope="module")
def reference_2d(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("ref2d")
    proc = _solve(SCENE_2D, out)
    assert proc.returncode == 0, proc.stderr
    s = _summary(out)
    assert s["converged"] and s["continuation_steps"] >= 3  # an interrupt after step 1 leaves steps to resume
    return s


def _check_interrupted(out: Path, signame: str) -> dict:
    s = _summary(out)
    f = s["failure"]
    assert s["converged"] is False and s["stable"] is None
    assert f["reason"].startswith(f"interrupted ({signame})") and f["signal"] == signame
    assert f["last_good_state"] == "last_good.xdmf" and (out / "last_good.xdmf").is_file()
    saved = json.loads((out / "last_good.json").read_text())
    # the summary names the last converged step, the one on disk
    assert f["value"] == saved["value"] and s["continuation_steps"] == saved["step"]
    assert f["step"] in (saved["step"] + 1, saved["step"])  # the step being solved (or: outputs being written)
    return saved


def test_sigint_then_resume_is_the_uninterrupted_run(tmp_path: Path, reference_2d: dict):
    out = tmp_path / "run"
    code, err = _interrupt(SCENE_2D, out, signal.SIGINT)
    assert code == 130, err
    assert "interrupted (SIGINT)" in err and f"--resume {out}" in err  # the one line says how to go on
    saved = _check_interrupted(out, "SIGINT")
    proc = _solve(SCENE_2D, out, extra=["--resume", str(out)])
    assert proc.returncode == 0, proc.stderr
    s = _summary(out)
    assert s["converged"] and s["resumed_from"]["step"] == saved["step"]
    assert _steps(s) == _steps(reference_2d)  # the same parameter values, the same Newton iterations
    E, E_ref = s["energy"]["total"], reference_2d["energy"]["total"]
    assert abs(E / E_ref - 1) <= RTOL, (E, E_ref)
    assert s["stable"] == reference_2d["stable"] and s["negative_eigenvalues"] == reference_2d["negative_eigenvalues"]


def test_sigterm_of_mpirun_then_resume_on_one_rank(tmp_path: Path, reference_2d: dict):
    """Open MPI forwards mpirun's SIGTERM to the ranks (and kills them a second later): the summary is
    written in that second; the state saved on 2 ranks is resumed on 1 (mapped back by node position)."""
    out = tmp_path / "run"
    code, err = _interrupt(SCENE_2D, out, signal.SIGTERM, nprocs=2)
    assert code != 0, err  # mpirun's own status after a SIGTERM (Open MPI 4: 1)
    saved = _check_interrupted(out, "SIGTERM")
    assert _summary(out)["ranks"] == 2
    proc = _solve(SCENE_2D, out, extra=["--resume", str(out)])
    assert proc.returncode == 0, proc.stderr
    s = _summary(out)
    assert s["ranks"] == 1 and s["resumed_from"]["step"] == saved["step"]
    # the same parameter values; the Newton iteration counts may differ by one where a step is hard
    # (step 3, ~60 iterations: 59 serially, 58 from the 2-rank state; the state differs by round-off)
    assert [v for v, _ in _steps(s)] == [v for v, _ in _steps(reference_2d)]
    assert abs(s["energy"]["total"] / reference_2d["energy"]["total"] - 1) <= RTOL


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            kids = []
        out += [int(k) for k in kids]
        todo += [int(k) for k in kids]
    return out


def _world_rank(pid: int) -> int | None:
    try:
        env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:
        return None
    ranks = [int(e.split(b"=", 1)[1]) for e in env if e.startswith(b"OMPI_COMM_WORLD_RANK=")]
    return ranks[0] if ranks else None


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="finds the ranks through /proc")
def test_sigterm_of_rank_0_alone_does_not_hang(tmp_path: Path):
    """Only rank 0 gets the signal: it is held until the next Newton iteration, where both ranks learn of
    it and stop; rank 0 writes the summary and the job ends with 143 (were rank 1 blocked elsewhere,
    rank 0 would abort it after NEMABLEND_SYNC_TIMEOUT = 3 s)."""
    out = tmp_path / "run"
    env = {**clean_env(), "NEMABLEND_SYNC_TIMEOUT": "3"}
    cmd = mpirun_prefix(2) + [*NEMABLEND, "solve", *SCENE_2D, "--quiet", "--out", str(out)]
    err = tmp_path / "stderr"
    with open(err, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh, env=env)
        deadline = time.monotonic() + 300
        while not (out / "last_good.json").exists():
            assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
            time.sleep(0.02)
        rank0 = [p for p in _descendants(proc.pid) if _world_rank(p) == 0 and "python" in
                 Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")]
        assert len(rank0) == 1, rank0
        t0 = time.monotonic()
        os.kill(rank0[0], signal.SIGTERM)
        code = proc.wait(timeout=120)
        waited = time.monotonic() - t0
    assert code == 143, err.read_text()  # MPI_Abort(143) of the interrupted rank
    assert waited < 60, waited  # 3 s of waiting for rank 1, then the abort: no hang
    _check_interrupted(out, "SIGTERM")


def test_sigterm_serial_3d_then_resume(tmp_path: Path):
    ref = tmp_path / "ref"
    proc = _solve(SCENE_3D, ref)
    assert proc.returncode == 0, proc.stderr
    E_ref = _summary(ref)
    out = tmp_path / "run"
    code, err = _interrupt(SCENE_3D, out, signal.SIGTERM)
    assert code == 143, err
    _check_interrupted(out, "SIGTERM")
    proc = _solve(SCENE_3D, out, extra=["--resume", str(out)])
    assert proc.returncode == 0, proc.stderr
    s = _summary(out)
    assert _steps(s) == _steps(E_ref)
    assert abs(s["energy"]["total"] / E_ref["energy"]["total"] - 1) <= RTOL
    assert s["al_outer_iterations"] == E_ref["al_outer_iterations"]


def test_resume_refuses_another_scene(tmp_path: Path):
    """The check happens before any mesh: a saved state of h = 0.01 is not resumed as h = 0.02."""
    from nemablend.solver import scene as scn
    from nemablend.solver.run import resolve

    sc = resolve(scn.load(SCENE_2D[0], [SCENE_2D[i + 1] for i in range(1, len(SCENE_2D), 2)]))
    (tmp_path / "last_good.json").write_text(json.dumps({"scene_key": sc.key(), "scene": sc.to_dict(), "value": 0.6,
                                                         "next_step": 0.125, "step": 1}))
    proc = _solve(SCENE_2D + ["--set", "h=0.02"], tmp_path, extra=["--resume", str(tmp_path)])
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "h: 0.01 vs 0.02" in lines[0] and sc.key() in lines[0], proc.stderr
    proc = _solve(SCENE_2D, tmp_path / "nothing", extra=["--resume", str(tmp_path / "nothing")])
    assert proc.returncode == 2 and "no last_good.json" in proc.stderr
    assert not (tmp_path / "nothing").exists()  # a resume does not create the folder it did not find


# ---------------------------------------------------------------------------- the continuation's own resume
class _Param:
    def __init__(self, value: float) -> None:
        self.value = value


class _State:
    """A stand-in for a Function: ``x.array`` and ``x.scatter_forward``."""

    def __init__(self) -> None:
        self.x = SimpleNamespace(array=np.zeros(1), scatter_forward=lambda: None)


def _fake_solve(param: _Param, state: _State):
    """Converges in a number of iterations that depends on the step taken (fast small steps grow,
    big ones are slow) and fails above a jump of 0.3: the step sizes grow, shrink and are halved."""
    from nemablend.solver.newton import NewtonError

    def solve():
        jump = abs(param.value - state.x.array[0])
        if jump > 0.3:
            raise NewtonError("too far")
        state.x.array[0] = param.value
        return SimpleNamespace(iterations=4 if jump < 0.12 else 12, stable=True, negative_eigenvalues=0,
                               energy=param.value ** 2)
    return solve


def test_continuation_resumed_with_the_saved_step_tries_the_same_values():
    """The reference is the uninterrupted continuation's sequence of values; a continuation restarted
    at step k's value with its ``next_step`` (and the first run's min/max steps) must try the same
    values, including growth and halving after a failure."""
    from nemablend.solver.continuation import continuation
    from mpi4py import MPI

    kw = {"step": 0.05, "min_step": 0.05 / 64, "max_step": 2.0}
    p, st = _Param(0.0), _State()
    full = continuation(_fake_solve(p, st), p, 2.0, state=[st], comm=MPI.COMM_SELF, **kw)
    values = [x.value for x in full]
    assert len(values) >= 6 and len({round(b - a, 12) for a, b in zip([0.0] + values, values)}) >= 3
    for k in range(1, len(full) - 1):
        p, st = _Param(full[k - 1].value), _State()
        st.x.array[0] = full[k - 1].value
        rest = continuation(_fake_solve(p, st), p, 2.0, state=[st], comm=MPI.COMM_SELF, first_index=k,
                            **{**kw, "step": full[k - 1].next_step})
        assert [x.value for x in rest] == values[k:]
        assert [x.index for x in rest] == list(range(k + 1, len(full) + 1))
    # without the saved step the resumed values differ (the test can fail)
    p, st = _Param(full[2].value), _State()
    st.x.array[0] = full[2].value
    rest = continuation(_fake_solve(p, st), p, 2.0, state=[st], comm=MPI.COMM_SELF, **kw)
    assert [x.value for x in rest] != values[3:]


# ---------------------------------------------------------------------------- the raw state, across partitions
@pytest.mark.mpi
def test_state_npz_round_trip_and_refusal(shared_tmp_path: Path, comm):
    """Values keyed by node position come back exactly on a mesh partitioned any way (written here on
    the ranks of this run, read back into a fresh Function), and a state of another mesh is refused."""
    import dolfinx

    from nemablend import compat
    from nemablend.solver.errors import UserError
    from nemablend.solver.output import read_state_npz, write_state_npz

    msh = dolfinx.mesh.create_unit_square(comm, 5, 3)
    V = compat.function_space(msh, "Lagrange", 2, (3,))
    Q = compat.function_space(msh, "DG", 0)
    u, lam = dolfinx.fem.Function(V), dolfinx.fem.Function(Q)
    u.interpolate(lambda x: np.vstack([np.sin(3 * x[0]), x[1] ** 2, x[0] * x[1]]))
    lam.interpolate(lambda x: 1 + x[0] - 2 * x[1])
    for f in (u, lam):  # ghosts: the owner's value (what the state's reader sets)
        f.x.scatter_forward()
    path = shared_tmp_path / "state.npz"
    write_state_npz(path, {"u": u, "lambda": lam}, {"value": 0.75}, comm)
    u2, lam2 = dolfinx.fem.Function(V), dolfinx.fem.Function(Q)
    meta = read_state_npz(path, {"u": u2, "lambda": lam2}, comm)
    assert meta == {"value": 0.75}
    assert np.array_equal(u2.x.array, u.x.array) and np.array_equal(lam2.x.array, lam.x.array)
    other = dolfinx.mesh.create_unit_square(comm, 4, 3)
    w = dolfinx.fem.Function(compat.function_space(other, "Lagrange", 2, (3,)))
    with pytest.raises(UserError, match="another mesh"):
        read_state_npz(path, {"u": w}, comm)


def test_serial_and_two_rank_state_files_agree(tmp_path: Path):
    """The state written on 2 ranks is the state written on 1, row for row once sorted by position
    (each node once, same values)."""
    prog = tmp_path / "write.py"
    prog.write_text(
        "import sys, numpy as np, dolfinx\n"
        "from mpi4py import MPI\n"
        "from nemablend import compat\n"
        "from nemablend.solver.output import write_state_npz\n"
        "msh = dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, 6, 4)\n"
        "u = dolfinx.fem.Function(compat.function_space(msh, 'Lagrange', 2, (3,)))\n"
        "u.interpolate(lambda x: np.vstack([x[0], np.cos(x[1]), x[0] * x[1]]))\n"
        "write_state_npz(sys.argv[1], {'u': u}, {}, MPI.COMM_WORLD)\n")
    rows = []
    for n in (1, 2):
        cmd = [sys.executable, str(prog), str(tmp_path / f"s{n}.npz")]
        proc = subprocess.run(mpirun_prefix(n) + cmd if n > 1 else cmd, capture_output=True, text=True,
                              env=clean_env(), timeout=300)
        assert proc.returncode == 0, proc.stderr
        with np.load(tmp_path / f"s{n}.npz") as z:
            x, v = z["u.x"], z["u.v"]
        order = np.lexsort(np.round(x, 12).T[::-1])
        rows.append((x[order], v[order]))
    assert rows[0][0].shape == rows[1][0].shape == (13 * 9, 3)  # P2 on 6 × 4 cells: (2·6+1)(2·4+1) nodes
    assert np.allclose(rows[0][0], rows[1][0], rtol=0, atol=1e-14) and np.allclose(rows[0][1], rows[1][1], rtol=0,
                                                                                   atol=1e-14)


# ---------------------------------------------------------------------------- a closed pipe
def test_piping_into_head_is_quiet():
    """``nemablend scenes --keys | head -3``: the reader leaves early; no traceback, no error line."""
    proc = subprocess.Popen([*NEMABLEND, "scenes", "--keys"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=clean_env())
    proc.stdout.close()  # the reader is gone before the first line is written
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=120)
    assert err == "" and code == 141, (code, err)
