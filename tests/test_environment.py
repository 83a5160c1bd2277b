"""A copied or moved checkout is detected (``doctor`` reports it) and ``scripts/setup`` repairs it."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import ROOT, clean_env
from nemablend.solver.environment import check_checkout, code_checkouts, find_checkout, is_checkout


def make_checkout(root: Path) -> Path:
    """The two files that make a folder a nemablend checkout, plus the usual folders."""
    (root / "nemablend").mkdir(parents=True)
    (root / "nemablend" / "__init__.py").write_text("")
    (root / "solver").mkdir()
    (root / "solver" / "__init__.py").write_text("")
    (root / "pyproject.toml").write_text('[project]\nname = "nemablend"\n')
    (root / ".venv" / "bookworm" / "bin").mkdir(parents=True)
    return root


def code_of(root: Path) -> dict[str, Path]:
    return {"nemablend": root, "nemablend.solver": root}


def test_find_checkout(tmp_path: Path):
    a = make_checkout(tmp_path / "a")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "pyproject.toml").write_text('[project]\nname = "something-else"\n')
    assert is_checkout(a) and not is_checkout(tmp_path / "other")
    assert find_checkout(a / "solver") == a.resolve() and find_checkout(a / ".venv" / "bookworm") == a.resolve()
    assert find_checkout(tmp_path / "other") is None


def test_consistent_checkout_is_fine(tmp_path: Path):
    a = make_checkout(tmp_path / "a")
    venv = a / ".venv" / "bookworm"
    assert check_checkout(code_of(a), cwd=a / "solver", prefix=venv, script=venv / "bin" / "nemablend") is None
    assert check_checkout(a, cwd=tmp_path, prefix="", script="") is None  # places outside any checkout
    link = tmp_path / "link"
    link.symlink_to(a)  # the same checkout under another name
    assert check_checkout(code_of(a), cwd=link, prefix=link / ".venv" / "bookworm", script="") is None


def test_moved_checkout_is_reported(tmp_path: Path):
    """The venv moved with the checkout B, its editable install still loads A's code."""
    a = make_checkout(tmp_path / "a")
    b = make_checkout(tmp_path / "b")
    problem = check_checkout(code_of(a), cwd=b, prefix=b / ".venv" / "bookworm", script="")
    assert problem is not None and "\n" not in problem
    assert "virtual environment" in problem and str(b.resolve()) in problem and str(a.resolve()) in problem
    assert "`make setup` in " + str(b.resolve()) in problem
    # the console script of B whose first line still starts A's Python (sys.prefix is A's venv)
    problem = check_checkout(code_of(a), cwd=tmp_path, prefix=a / ".venv" / "bookworm",
                             script=b / ".venv" / "bookworm" / "bin" / "nemablend")
    assert problem is not None and problem.startswith("the script") and str(b.resolve()) in problem


def test_other_checkouts_code_from_the_current_folder(tmp_path: Path):
    a = make_checkout(tmp_path / "a")
    b = make_checkout(tmp_path / "b")
    problem = check_checkout(code_of(a), cwd=b / "solver", prefix=a / ".venv" / "bookworm", script="")
    assert problem is not None and problem.startswith("the current folder") and str(b.resolve()) in problem


def test_mixed_code_is_reported(tmp_path: Path):
    """``nemablend`` from the current folder (a copy), ``nemablend.solver`` from the editable original."""
    a = make_checkout(tmp_path / "a")
    b = make_checkout(tmp_path / "b")
    problem = check_checkout({"nemablend": b, "nemablend.solver": a}, cwd=tmp_path, prefix="", script="")
    assert problem is not None and "several checkouts" in problem


def test_this_checkout_is_consistent():
    """The code under test comes from this checkout, as the running venv (if any) says."""
    assert set(code_checkouts().values()) == {ROOT.resolve()}
    assert check_checkout(cwd=ROOT, script="") is None


def test_copied_checkout_doctor_then_setup(tmp_path: Path):
    """A real copy with its venv: doctor says PROBLEM (exit 1); scripts/setup re-creates it; then OK."""
    prefix = Path(sys.prefix).resolve()
    try:
        venv_rel = prefix.relative_to(ROOT.resolve())
    except ValueError:
        pytest.skip("the tests do not run from this checkout's own virtual environment")
    copy = tmp_path / "copy"
    shutil.copytree(ROOT, copy, symlinks=True,
                    ignore=shutil.ignore_patterns(".git", "results", ".cache", "__pycache__", "*.h5", "*.xdmf"))
    env = clean_env()
    env.pop("VENV", None)
    env.pop("PYTHONPATH", None)
    doctor = [str(copy / venv_rel / "bin" / "nemablend"), "doctor"]
    proc = subprocess.run(doctor, cwd=copy, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    problems = [line for line in proc.stderr.splitlines() if line.startswith("doctor: PROBLEM")]
    assert len(problems) == 1 and str(copy) in problems[0] and "make setup" in problems[0], proc.stderr
    assert "doctor: OK" not in proc.stdout

    setup = subprocess.run(["bash", "scripts/setup"], cwd=copy, env={**env, "VENV": str(venv_rel)},
                           capture_output=True, text=True, timeout=600)
    assert setup.returncode == 0, setup.stdout + setup.stderr
    assert "copied or moved" in setup.stdout
    assert (copy / venv_rel / ".nemablend-stamp").read_text().splitlines()[1] == str(copy.resolve())
    proc = subprocess.run(doctor, cwd=copy, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "doctor: OK" in proc.stdout, proc.stdout + proc.stderr
    assert f"checkout    {copy.resolve()}" in proc.stdout
    again = subprocess.run(["bash", "scripts/setup"], cwd=copy, env={**env, "VENV": str(venv_rel)},
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stdout == ""  # idempotent: nothing re-made


def test_loaded_blas_names_the_library_the_process_maps():
    """``loaded_blas`` reads /proc/self/maps: after PETSc is imported a BLAS is mapped, and putting Debian's
    reference-BLAS folder first on LD_LIBRARY_PATH maps that one instead (the switch bench_blas.py uses)."""
    import os

    code = "import petsc4py.PETSc; from nemablend.solver.environment import loaded_blas; print(loaded_blas())"
    default = subprocess.run([sys.executable, "-c", code], env=clean_env(), capture_output=True, text=True, check=True)
    assert "blas" in default.stdout, default.stdout
    ref_dir = "/usr/lib/x86_64-linux-gnu/blas"
    if not os.path.isdir(ref_dir):
        pytest.skip("no reference BLAS folder on this machine")
    env = {**clean_env(), "LD_LIBRARY_PATH": ref_dir + ":/usr/lib/x86_64-linux-gnu/lapack"}
    ref = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert ref.stdout.strip().startswith(ref_dir) and "openblas" not in ref.stdout, ref.stdout
