"""The cell-mean AL penalty of the 2D paper's model (``Sheet2DOptions.al_penalty = "cell-mean"``).

The penalty ``(κ/2)(2h) Σ_T |T| (P_Q g)²`` is not a UFL integrand; the Newton assembles it from a
frozen DG0 coefficient, an energy correction and a low-rank Hessian term
(:class:`solver.sheet2d.CellMeanPenalty`). Independent references: the energy against cell means
computed with another quadrature rule and the cells' areas from their vertices; the gradient and
Hessian against central differences of the assembled energy and gradient; the AL fixed point
against the same solve with another penalty κ (it must not move).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from nemablend import compat
from nemablend.forms.ribbon import SphereRibbon


def _problem(penalty: str, kappa: float = 300.0, prefix: str = "alp_", nx: int = 8, ny: int = 2, **kw):
    import dolfinx.mesh

    from nemablend.solver.newton import NewtonOptions
    from nemablend.solver.sheet2d import Sheet2D, Sheet2DOptions, ribbon_support

    ref = SphereRibbon(0.5, 1.0)
    msh = dolfinx.mesh.create_rectangle(MPI.COMM_WORLD, [np.array([0.0, 0.0]), np.array([ref.ell, 1.0])],
                                        [nx, ny], dolfinx.mesh.CellType.triangle)
    opts = Sheet2DOptions(model="blended", h=0.05, al_penalty=penalty, al_kappa=kappa, al_kappa_max=max(kappa, 1000.0),
                          prefix=prefix, newton=NewtonOptions(verbose=False), **kw)
    P = Sheet2D(msh, opts, support=ribbon_support(ref.ell))
    return ref, P


def test_bad_penalty_names_the_option():
    from nemablend.solver.sheet2d import Sheet2DError, Sheet2DOptions

    with pytest.raises(Sheet2DError, match="al_penalty must be one of"):
        Sheet2DOptions(al_penalty="centroid").validate()
    with pytest.raises(Sheet2DError, match="DG0 multiplier"):
        Sheet2DOptions(al_penalty="cell-mean", multiplier=("DG", 1)).validate()


def test_cell_mean_penalty_energy_gradient_hessian():
    """On a curved, perturbed state far from the constraint (|P_Q g| ~ 1e-2, so the low-rank term is
    large) with a non-zero multiplier: (1) the penalty equals (κ/2)(2h) Σ (∫_T g)²/|T| with ∫_T g from a
    degree-10 rule (g is a degree-4 polynomial on a P2 cell: both rules are exact, so 1e-12) and |T|
    from the vertices; (2) gradient and Hessian-vector product against central differences of the
    assembled energy and gradient (truncation O(ε²) ~ 1e-10 relative at ε = 1e-5; tolerance 1e-6);
    (3) the low-rank term is what the frozen-coefficient Hessian misses (without it, the difference
    is > 1e4× the tolerance: measured 97 % of the product here)."""
    import dolfinx.fem
    import dolfinx.fem.petsc
    from petsc4py import PETSc

    ref, P = _problem("cell-mean", prefix="alp_fd_")
    P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=5e-2, seed=5)
    # a stretched state (g = det C - 1 = O(1e-2)) and a non-uniform multiplier
    P.y.x.array[:] *= 1.01
    P.y.x.scatter_forward()
    xm = P.msh.geometry.x
    P.lam.interpolate(lambda x: 0.1 + 0.05 * np.sin(3 * x[0]) * np.cos(2 * x[1]))
    N = P.newton
    x = N.x
    x0 = x.copy()
    e0 = N.energy()
    # (1) the penalty against an independent evaluation of the cell means
    Q = P.Q
    q = ufl.TestFunction(Q)
    dx10 = ufl.dx(domain=P.msh, metadata={"quadrature_degree": 10})
    bg = dolfinx.fem.petsc.assemble_vector(compat.form(P.g * q * dx10))
    cells = compat.mesh_cell_count(P.msh)
    conn = P.msh.geometry.dofmap
    conn = conn.array.reshape(-1, 3) if hasattr(conn, "array") else np.asarray(conn)
    tri = xm[conn[:cells], :2]
    area = 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    # DG0 dof of cell c is c (one dof per cell, no reordering of the cell-wise layout in serial)
    dofs = np.array([Q.dofmap.cell_dofs(c)[0] for c in range(cells)])
    b = bg.array[dofs]
    pen_ref = 0.5 * float(P.kappa.value) * 2 * P.opts.h * float(np.sum(b ** 2 / area))
    P._cell_mean.update()
    pen = P._cell_mean.penalty()
    assert pen_ref > 1e-6, pen_ref  # the penalty is not negligible here
    assert abs(pen - pen_ref) <= 1e-12 * pen_ref + 1e-15, (pen, pen_ref)
    # (2) gradient and Hessian against central differences
    d = N._seed_vector()
    N._residual()
    g0 = N.b.copy()
    N._hessian()
    Kd = d.duplicate()
    N.A.mult(d, Kd)
    eps = 1e-5
    vals, grads = [], []
    for sgn in (1.0, -1.0):
        x.waxpy(sgn * eps, d, x0)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        vals.append(N.energy())
        N._residual()
        grads.append(N.b.copy())
    fd_slope = (vals[0] - vals[1]) / (2 * eps)
    slope = g0.dot(d)
    assert abs(fd_slope - slope) <= 1e-6 * abs(slope), (fd_slope, slope, e0)
    fd_Kd = grads[0].copy()
    fd_Kd.axpy(-1.0, grads[1])
    fd_Kd.scale(1 / (2 * eps))
    diff = fd_Kd.copy()
    diff.axpy(-1.0, Kd)
    assert diff.norm() <= 1e-6 * Kd.norm(), (diff.norm(), Kd.norm())
    # (3) without the low-rank term the Hessian is wrong
    x0.copy(x)
    x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    hess = N.extra.hessian
    N.extra.hessian = None
    try:
        N._hessian()
    finally:
        N.extra.hessian = hess
    N.A.mult(d, Kd)
    diff2 = fd_Kd.copy()
    diff2.axpy(-1.0, Kd)
    assert diff2.norm() > 1e-2 * fd_Kd.norm(), (diff2.norm(), fd_Kd.norm())
    for v in (x0, d, g0, Kd, fd_Kd, diff, diff2, bg, *grads):
        v.destroy()
    P.destroy()
