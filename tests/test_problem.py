"""The problem interface (solver/problem.py): every problem class offers it, and ``last_solve`` selects
the outer loops of the last solve from a history of several."""
from __future__ import annotations

import inspect

import pytest

from nemablend.solver.problem import Problem, last_solve


def test_last_solve_takes_the_trailing_records_of_one_call():
    hist = [{"solve": 0, "outer": 0}, {"solve": 0, "outer": 1}, {"solve": 1, "outer": 0},
            {"solve": 2, "outer": 0}, {"solve": 2, "outer": 1}, {"solve": 2, "outer": 2}]
    assert last_solve(hist) == hist[3:]
    assert last_solve(hist[:3]) == hist[2:3]
    assert last_solve([]) == []


@pytest.mark.parametrize("module,name", [("sheet2d", "Sheet2D"), ("slab3d", "SlabProblem"),
                                         ("slab3d_area", "AreaSlabProblem")])
def test_problem_classes_have_the_interface_and_no_old_names(module, name):
    """The methods of :class:`Problem` by name, ``solve`` taking a label first; the old names are gone
    (one API). Instances are checked with ``isinstance`` where a test builds them (test_slab3d_area)."""
    import importlib

    cls = getattr(importlib.import_module(f"nemablend.solver.{module}"), name)
    methods = sorted(n for n, v in vars(Problem).items() if callable(v) and not n.startswith("_"))
    assert methods == ["dofs", "energies", "solve"]
    for meth in methods:
        assert callable(getattr(cls, meth, None)), meth
    # every keyword of the interface's solve is the class's, in the same place (label first)
    want = list(inspect.signature(Problem.solve).parameters)
    assert list(inspect.signature(cls.solve).parameters)[: len(want)] == want == ["self", "label"]
    for old in ("solve_al", "num_dofs", "energy", "outer_history", "al_history"):
        assert not hasattr(cls, old), old
