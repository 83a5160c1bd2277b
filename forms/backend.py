"""A tiny namespace dispatch so that every energy is written once and evaluated on
UFL expressions, numpy arrays (batched) or sympy matrices.

``ops_for(*args)`` looks at its arguments and returns one of three namespaces with the same
small set of operations:

=========== ============================================ ==========================================
operation   numpy (shapes ``(..., d, d)`` / ``(..., d)``) UFL / sympy
=========== ============================================ ==========================================
tr(A)       trace over the last two axes                  ``ufl.tr`` / ``A.trace()``
det(A)      batched determinant (2x2, 3x3 in closed form) ``ufl.det`` / ``A.det()``
inv(A)      batched inverse                               ``ufl.inv`` / ``A.inv()``
dot(A, v)   matrix-vector product                         ``ufl.dot`` / ``A * v``
matmul(A,B) matrix-matrix product                         ``ufl.dot`` / ``A * B``
inner(u, v) vector-vector product                         ``ufl.inner`` / ``(u.T*v)[0]``
outer(u, v) ``u (x) v``                                   ``ufl.outer`` / ``u * v.T``
transpose   swap the last two axes                        ``ufl.transpose`` / ``A.T``
sqrt        square root                                   ``ufl.sqrt`` / ``sympy.sqrt``
cross(u, v) 3-vector cross product                        ``ufl.cross`` / ``u.cross(v)``
perp(m)     ``e3 x m`` for a 2-vector                     idem
pad3(m)     2-vector -> 3-vector with zero third entry    idem
dim(v)      length of the last axis                       idem
mdim(A)     size of a square matrix                       idem
identity(d) identity (broadcastable)                      ``ufl.Identity`` / ``sympy.eye``
=========== ============================================ ==========================================

UFL is imported only when one of the arguments is a UFL object (anything with ``ufl_shape``),
sympy only when one of them is a sympy object: importing this module pulls in numpy only.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ["ops_for", "numpy_ops", "is_ufl", "is_sympy"]


def is_ufl(x: Any) -> bool:
    """True for UFL expressions (and dolfinx Functions/Constants, which are UFL objects)."""
    return hasattr(x, "ufl_shape")


def is_sympy(x: Any) -> bool:
    """True for sympy expressions and matrices (checked without importing sympy)."""
    return type(x).__module__.split(".")[0] == "sympy"


# ----------------------------------------------------------------------------------------------
# numpy
# ----------------------------------------------------------------------------------------------
def _np_det(A):
    A = np.asarray(A)
    d = A.shape[-1]
    if d == 2:
        return A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    if d == 3:  # closed form: also works for complex arrays (complex-step differentiation)
        return (A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
                - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
                + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0]))
    return np.linalg.det(A)


def _np_inv(A):
    A = np.asarray(A)
    if A.shape[-1] == 2:
        det = _np_det(A)
        out = np.empty_like(A, dtype=np.result_type(A, 1.0))
        out[..., 0, 0] = A[..., 1, 1]
        out[..., 1, 1] = A[..., 0, 0]
        out[..., 0, 1] = -A[..., 0, 1]
        out[..., 1, 0] = -A[..., 1, 0]
        return out / det[..., None, None]
    return np.linalg.inv(A)


def _np_perp(m):
    m = np.asarray(m)
    return np.stack([-m[..., 1], m[..., 0]], axis=-1)


def _np_pad3(m):
    m = np.asarray(m)
    if m.shape[-1] == 3:
        return m
    return np.concatenate([m, np.zeros(m.shape[:-1] + (1,), dtype=m.dtype)], axis=-1)


numpy_ops = SimpleNamespace(
    name="numpy",
    tr=lambda A: np.trace(np.asarray(A), axis1=-2, axis2=-1),
    det=_np_det,
    inv=_np_inv,
    dot=lambda A, v: np.einsum("...ij,...j->...i", np.asarray(A), np.asarray(v)),
    matmul=lambda A, B: np.asarray(A) @ np.asarray(B),
    inner=lambda u, v: np.sum(np.asarray(u) * np.asarray(v), axis=-1),
    outer=lambda u, v: np.asarray(u)[..., :, None] * np.asarray(v)[..., None, :],
    transpose=lambda A: np.swapaxes(np.asarray(A), -1, -2),
    sqrt=np.sqrt,
    cross=lambda u, v: np.cross(np.asarray(u), np.asarray(v)),
    perp=_np_perp,
    pad3=_np_pad3,
    dim=lambda v: np.shape(v)[-1],
    mdim=lambda A: np.shape(A)[-1],
    identity=lambda d: np.eye(d),
    minimum=np.minimum,
    abs=np.abs,
)


# ----------------------------------------------------------------------------------------------
# UFL (lazy)
# ----------------------------------------------------------------------------------------------
def _ufl_ops():
    import ufl

    def pad3(m):
        if ufl.shape(m)[0] == 3:
            return m
        return ufl.as_vector([m[0], m[1], 0])

    return SimpleNamespace(
        name="ufl",
        tr=ufl.tr,
        det=ufl.det,
        inv=ufl.inv,
        dot=ufl.dot,
        matmul=ufl.dot,
        inner=ufl.inner,
        outer=ufl.outer,
        transpose=ufl.transpose,
        sqrt=ufl.sqrt,
        cross=ufl.cross,
        perp=lambda m: ufl.as_vector([-m[1], m[0]]),
        pad3=pad3,
        dim=lambda v: ufl.shape(v)[-1],
        mdim=lambda A: ufl.shape(A)[-1],
        identity=ufl.Identity,
        minimum=ufl.min_value,
        abs=abs,
    )


# ----------------------------------------------------------------------------------------------
# sympy (lazy) -- used by the symbolic verification of the formulas
# ----------------------------------------------------------------------------------------------
def _sympy_ops():
    import sympy as sp

    def as_col(v):
        v = sp.Matrix(v)
        return v if v.shape[1] == 1 else v.T

    def pad3(m):
        m = as_col(m)
        return m if m.shape[0] == 3 else sp.Matrix([m[0], m[1], 0])

    return SimpleNamespace(
        name="sympy",
        tr=lambda A: sp.Matrix(A).trace(),
        det=lambda A: sp.Matrix(A).det(method="berkowitz"),
        inv=lambda A: sp.Matrix(A).inv(method="ADJ"),
        dot=lambda A, v: sp.Matrix(A) * as_col(v),
        matmul=lambda A, B: sp.Matrix(A) * sp.Matrix(B),
        inner=lambda u, v: (as_col(u).T * as_col(v))[0, 0],
        outer=lambda u, v: as_col(u) * as_col(v).T,
        transpose=lambda A: sp.Matrix(A).T,
        sqrt=sp.sqrt,
        cross=lambda u, v: as_col(u).cross(as_col(v)),
        perp=lambda m: sp.Matrix([-as_col(m)[1], as_col(m)[0]]),
        pad3=pad3,
        dim=lambda v: as_col(v).shape[0],
        mdim=lambda A: sp.Matrix(A).shape[1],
        identity=sp.eye,
        minimum=sp.Min,
        abs=sp.Abs,
    )


_CACHE: dict[str, SimpleNamespace] = {}


def ops_for(*args: Any) -> SimpleNamespace:
    """Return the operation namespace suited to the arguments.

    UFL wins if any argument is a UFL object, then sympy, otherwise numpy.

    Args:
        *args: the tensors/vectors/scalars that the caller is about to combine.

    Returns:
        A namespace with ``tr, det, inv, dot, matmul, inner, outer, transpose, sqrt, cross,
        perp, pad3, dim, mdim, identity, minimum, abs`` (and ``name``).
    """
    if any(is_ufl(a) for a in args):
        if "ufl" not in _CACHE:
            _CACHE["ufl"] = _ufl_ops()
        return _CACHE["ufl"]
    if any(is_sympy(a) for a in args):
        if "sympy" not in _CACHE:
            _CACHE["sympy"] = _sympy_ops()
        return _CACHE["sympy"]
    return numpy_ops
