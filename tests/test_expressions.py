"""The field expression language: numpy values against hand-written math, numpy against UFL, and
refusal of everything outside the whitelist.

References: each accepted expression is paired with the same formula written in Python's ``math``
(an independent evaluation); numpy and UFL must agree with it to round-off (1e-12 relative: every
operation is a correctly rounded libm call or an IEEE operation, a few of them in a row).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from nemablend.forms.expressions import ALLOWED, FieldError, parse_field
from helpers import ufl_coordinate_2d

RNG = np.random.default_rng(20240611)


def _smooth(a, b, t):
    s = min(max((t - a) / (b - a), 0.0), 1.0)
    return s * s * (3 - 2 * s)


# text, the same field in python math
CASES = [
    ("1 + 2*x - y/3", lambda x, y: 1 + 2 * x - y / 3),
    ("-x**2 + 0.5*y**3", lambda x, y: -x ** 2 + 0.5 * y ** 3),
    ("sin(pi*x)*cos(2*y) + tan(0.3*x)", lambda x, y: math.sin(math.pi * x) * math.cos(2 * y) + math.tan(0.3 * x)),
    ("exp(-r**2) + log(1 + r)", lambda x, y: math.exp(-(x * x + y * y)) + math.log(1 + math.hypot(x, y))),
    ("sqrt(x**2 + 1) + abs(y - 0.2)", lambda x, y: math.sqrt(x * x + 1) + abs(y - 0.2)),
    ("atan2(y, x) - theta + arctan(x)", lambda x, y: math.atan(x)),
    ("theta", lambda x, y: math.atan2(y, x)),
    ("tanh(x) + cosh(y) - sinh(x*y)", lambda x, y: math.tanh(x) + math.cosh(y) - math.sinh(x * y)),
    ("min(x, y) + 2*max(x, y)", lambda x, y: min(x, y) + 2 * max(x, y)),
    ("0.5 + 0.5*tanh((x - 0.5)/0.05)", lambda x, y: 0.5 + 0.5 * math.tanh((x - 0.5) / 0.05)),
    ("where(x < 0.5, 1.0, 0.5)", lambda x, y: 1.0 if x < 0.5 else 0.5),
    ("where(x >= y, x, -y) + where(0.2 < x <= 0.7, 1, 0)",
     lambda x, y: (x if x >= y else -y) + (1 if 0.2 < x <= 0.7 else 0)),
    ("where(r > 0.5, r, e)", lambda x, y: math.hypot(x, y) if math.hypot(x, y) > 0.5 else math.e),
    ("smoothstep(0.2, 0.8, x) + smoothstep(1, -1, y)", lambda x, y: _smooth(0.2, 0.8, x) + _smooth(1, -1, y)),
    ("2**x * (1 + x)**-1.5", lambda x, y: 2 ** x * (1 + x) ** -1.5),
    ("+x - -y", lambda x, y: x + y),
]


def _points(n=40):
    # positive x keeps (1 + x)**-1.5 real; y of both signs exercises theta and where
    return RNG.uniform(0.01, 1.2, n), RNG.uniform(-1.0, 1.0, n)


@pytest.mark.parametrize("text,ref", CASES, ids=[c[0] for c in CASES])
def test_numpy_matches_math(text, ref):
    x, y = _points()
    f = parse_field(text, name="test")
    got = f.numpy(x, y)
    want = np.array([ref(a, b) for a, b in zip(x, y)])
    assert got.shape == x.shape
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
    # broadcasting: a column of x against a row of y gives the full table
    table = f.numpy(x[:5, None], y[None, :4])
    assert table.shape == (5, 4)
    assert np.allclose(table, [[ref(a, b) for b in y[:4]] for a in x[:5]], rtol=1e-12, atol=1e-12)
    assert f.constant is None and not f.is_constant




@pytest.mark.parametrize("text,ref", CASES, ids=[c[0] for c in CASES])
def test_ufl_matches_math(text, ref):
    X = ufl_coordinate_2d()
    f = parse_field(text, name="test")
    e = f.ufl(X)
    assert e.ufl_shape == ()
    e2 = f(X[0], X[1])  # the dispatching call with two UFL scalars
    for a, b in zip(*_points(12)):
        assert math.isclose(e((a, b)), ref(a, b), rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(e2((a, b)), ref(a, b), rel_tol=1e-12, abs_tol=1e-12)


def test_ufl_interpolation_on_a_mesh():
    """The UFL form compiles and, interpolated into P1 on a dolfinx mesh, equals numpy at the dofs."""
    from mpi4py import MPI
    import dolfinx
    import ufl

    from nemablend import compat

    msh = dolfinx.mesh.create_unit_square(MPI.COMM_SELF, 4, 3)
    V = compat.function_space(msh, "Lagrange", 1)
    u = dolfinx.fem.Function(V)
    f = parse_field("where(x < 0.5, 1.0, 0.5) + smoothstep(0, 1, y)*exp(-r) + 0.1*theta", name="act")
    compat.interpolate(u, f.ufl(ufl.SpatialCoordinate(msh)))
    # the dof coordinates come through the geometry map, whose round-off (±1e-17 with an optimised BLAS)
    # moves the origin off it, where theta = atan2(y, x) jumps: snap to the grid points the mesh is made of
    xy = np.where(np.abs(V.tabulate_dof_coordinates()) < 1e-14, 0.0, V.tabulate_dof_coordinates())
    # exact at every dof: an x = 0.5 dof is on the false side of x < 0.5 in both evaluations
    assert np.allclose(u.x.array, f.numpy(xy[:, 0], xy[:, 1]), rtol=1e-12, atol=1e-13)


def test_constants():
    for text, value in [("0.7", 0.7), ("2*pi - e", 2 * math.pi - math.e), ("sqrt(2)/2", math.sqrt(0.5)),
                        ("where(1 < 2, 3, 4)", 3.0), ("min(1, -2) + smoothstep(0, 1, 0.5)", -1.5)]:
        f = parse_field(text, name="c")
        assert f.is_constant and math.isclose(f.constant, value, rel_tol=1e-15)
        assert np.array_equal(f.numpy(np.zeros((2, 3)), 0.0), np.full((2, 3), f.constant))
        assert math.isclose(float(f.ufl(ufl_coordinate_2d())), value, rel_tol=1e-15)
    assert parse_field("0*x", name="c").constant is None  # refers to x: patterned by definition


@pytest.mark.parametrize("text,fragment", [
    ("__import__('os')", "the function '__import__' at column 1"),
    ("x.__class__", "attribute access 'x.__class__' at column 1"),
    ("open('f')", "the function 'open'"),
    ("1e400", "the number '1e400' (not a finite double)"),
    ("x**1e9", "the exponent '1e9'"),
    ("9**9**9", "the exponent '9**9'"),
    ("", "empty expression"),
    ("   ", "empty expression"),
    ("y +", "syntax error at column 4"),
    ("sin(x", "syntax error"),
    ("x[0]", "subscript 'x[0]'"),
    ("lambda: 1", "lambda"),
    ("'abc'", "string"),
    ("z + 1", "the name 'z'"),
    ("x == 0.5", "comparison"),
    ("where(x == 0.5, 1, 0)", "only < <= > >="),
    ("where(x, 1, 0)", "must be a comparison"),
    ("x < 1", "outside the condition of where()"),
    ("sin(x, y)", "sin() with 2 argument(s) (it takes 1)"),
    ("max(x)", "max() with 1 argument(s) (it takes 2)"),
    ("sin(x=1)", "keyword argument"),
    ("True + x", "bool"),
    ("2j", "complex"),
    ("x if y else 0", "use where"),
    ("x and y", "and/or"),
    ("1/0", "does not evaluate to a finite number"),
    ("log(-1) + x", "'log(-1)' at column 1 does not evaluate to a finite number"),
    ("1e300*1e300", "does not evaluate to a finite number"),
    ("smoothstep(1, 1, x)", "equal edges"),
    ("x\n+1", "one line"),
    ("(" * 300 + "x" + ")" * 300, "field 'act'"),
    ("+".join(["x"] * 2000), "longer than"),
])
def test_rejections(text, fragment):
    with pytest.raises(FieldError) as info:
        parse_field(text, name="act")
    msg = str(info.value)
    assert fragment in msg, msg
    assert msg.startswith("field 'act': ") and "\n" not in msg
    assert isinstance(info.value, ValueError)


def test_error_lists_what_is_allowed():
    with pytest.raises(FieldError) as info:
        parse_field("foo(x)", name="activation")
    assert ALLOWED in str(info.value) and "smoothstep" in ALLOWED and "theta" in ALLOWED


def test_non_finite_values_are_named():
    f = parse_field("log(x)", name="act")
    with pytest.raises(FieldError, match=r"not finite at \(x, y\) = \(0, 0.5\)"):
        f.numpy(np.array([1.0, 0.0]), np.array([0.5, 0.5]))
    assert np.isneginf(f.numpy(np.array([0.0]), 0.0, check=False)[0])
    # where() evaluates both branches on arrays: the unused one may be NaN without harm
    g = parse_field("where(x > 0, sqrt(x), 0)", name="act")
    assert np.array_equal(g.numpy(np.array([-1.0, 4.0]), 0.0), [0.0, 2.0])


def test_no_dolfinx_or_ufl_import():
    """Parsing and numpy evaluation import neither ufl nor dolfinx (checked in a fresh interpreter)."""
    import subprocess
    import sys

    code = ("import sys; from nemablend.forms.expressions import parse_field; "
            "f = parse_field('sin(x)+r', name='a'); f.numpy(1.0, 2.0); "
            "print(any(m.split('.')[0] in ('ufl', 'dolfinx') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
