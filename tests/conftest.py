"""Test harness shared by the serial run and the ``mpirun -n 2`` run of the same files.

- Tests marked ``mpi`` run in both; under mpirun every other test is skipped.
- After each test: a collective ``gc.collect()`` (PETSc objects must be destroyed on all ranks
  together, or a later collective call deadlocks) and a barrier.
- ``shared_tmp_path``: one temporary folder for all ranks (pytest's ``tmp_path`` differs per rank).
"""
from __future__ import annotations

import gc
import tempfile
from pathlib import Path

import pytest

try:
    from mpi4py import MPI

    COMM = MPI.COMM_WORLD
except ImportError:  # pragma: no cover - theory tests run without MPI
    COMM = None

NRANKS = COMM.size if COMM is not None else 1


def pytest_collection_modifyitems(config, items):
    if NRANKS > 1:
        skip = pytest.mark.skip(reason="serial-only test (not marked mpi)")
        for item in items:
            if "mpi" not in item.keywords:
                item.add_marker(skip)


@pytest.fixture(autouse=True)
def _collective_cleanup():
    yield
    gc.collect()
    if COMM is not None and NRANKS > 1:
        COMM.Barrier()


@pytest.fixture
def comm():
    """The world communicator."""
    return COMM


@pytest.fixture
def shared_tmp_path():
    """A temporary folder created by rank 0 and shared by all ranks."""
    path = tempfile.mkdtemp(prefix="nemablend-test-") if (COMM is None or COMM.rank == 0) else None
    if COMM is not None:
        path = COMM.bcast(path, root=0)
    yield Path(path)
