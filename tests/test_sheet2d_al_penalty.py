"""The cell-mean AL penalty of the 2D paper's model (``Sheet2DOptions.al_penalty = "cell-mean"``).

The penalty ``(κ/2)(2h) Σ_T |T| (P_Q g)²`` is not a UFL integrand; the Newton assembles it from a
frozen DG0 coefficient, an energy correction and a low-rank Hessian term
(:class:`solver.sheet2d.CellMeanPenalty`). Independent references: the energy against cell means
computed with another quadrature rule and the cells' areas from their vertices; the gradient and
Hessian against central differences of the assembled energy and gradient; the AL fixed point
against the same solve with another penalty κ (it must not move).
"""
from __future__ import annotations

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
    with pytest.raises(Sheet2DError, match="al_intra_kappa must be in"):
        Sheet2DOptions(al_penalty="cell-mean", al_kappa=10.0, al_intra_kappa=20.0).validate()
    with pytest.raises(Sheet2DError, match="DG0 multiplier"):
        Sheet2DOptions(al_penalty="cell-mean", multiplier=("DG", 1)).validate()


@pytest.mark.parametrize("intra", [0.0, 100.0])
def test_cell_mean_penalty_energy_gradient_hessian(intra):
    """On a curved, perturbed state far from the constraint (|P_Q g| ~ 1e-2, so the low-rank term is
    large) with a non-zero multiplier, without and with the intra-cell weight γ: (1) the cell-mean part
    equals ((κ − γ)/2)(2h) Σ (∫_T g)²/|T| with ∫_T g from a
    degree-10 rule (g is a degree-4 polynomial on a P2 cell: both rules are exact, so 1e-12) and |T|
    from the vertices; (2) gradient and Hessian-vector product against central differences of the
    assembled energy and gradient (truncation O(ε²) ~ 1e-10 relative at ε = 1e-5; tolerance 1e-6);
    (3) the low-rank term is what the frozen-coefficient Hessian misses (without it, the difference
    is > 1e4× the tolerance: measured 97 % of the product here)."""
    import dolfinx.fem
    import dolfinx.fem.petsc
    from helpers import check_newton_derivatives

    ref, P = _problem("cell-mean", prefix=f"alp_fd{int(intra)}_", al_intra_kappa=intra)
    P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=5e-2, seed=5)
    # a stretched state (g = det C - 1 = O(1e-2)) and a non-uniform multiplier
    P.y.x.array[:] *= 1.01
    P.y.x.scatter_forward()
    xm = P.msh.geometry.x
    P.lam.interpolate(lambda x: 0.1 + 0.05 * np.sin(3 * x[0]) * np.cos(2 * x[1]))
    N = P.newton
    N.energy()
    # (1) the penalty against an independent evaluation of the cell means
    Q = P.Q
    q = ufl.TestFunction(Q)
    dx10 = ufl.dx(domain=P.msh, metadata={"quadrature_degree": 10})
    bg = dolfinx.fem.petsc.assemble_vector(compat.form(P.g * q * dx10))
    cells = compat.mesh_cell_count(P.msh)
    conn = P.msh.geometry.dofmap
    conn = conn.array.reshape(-1, 3) if hasattr(conn, "array") else np.asarray(conn)
    tri = xm[conn[:cells], :2]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    # DG0 dof of cell c is c (one dof per cell, no reordering of the cell-wise layout in serial)
    dofs = np.array([Q.dofmap.cell_dofs(c)[0] for c in range(cells)])
    b = bg.array[dofs]
    pen_ref = 0.5 * (float(P.kappa.value) - intra) * 2 * P.opts.h * float(np.sum(b ** 2 / area))
    P._cell_mean.update()
    pen = P._cell_mean.penalty()
    assert pen_ref > 1e-6, pen_ref  # the penalty is not negligible here
    assert abs(pen - pen_ref) <= 1e-12 * pen_ref + 1e-15, (pen, pen_ref)
    # (2) gradient and Hessian against central differences
    d = N._seed_vector()
    fd_Kd, Kd = check_newton_derivatives(N, d)
    # (3) without the low-rank term the Hessian is wrong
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
    for v in (d, Kd, fd_Kd, diff2, bg):
        v.destroy()
    P.destroy()



def _refix(penalty: str, intra: float | None, tag: str) -> dict:
    """Solve with κ from 10 (adaptive); then, at that state and multiplier, the problem with κ = 1000:
    its residual there, and its solve from the state perturbed by 1e-4 (out of plane, seeded)."""
    from nemablend.solver.problem import perturbation

    extra = {"al_intra_kappa": intra} if intra is not None else {}
    ref, A = _problem(penalty, kappa=10.0, prefix=f"alp_a{tag}_", nx=12, ny=2, **extra)
    A.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=1e-3, seed=2026)
    ra = A.solve(f"alp {tag} kappa 10")
    _, B = _problem(penalty, kappa=1000.0, prefix=f"alp_b{tag}_", nx=12, ny=2, **extra)
    B.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=1e-3, seed=2026)  # the same support
    B.y.x.array[:] = A.y.x.array
    B.y.x.scatter_forward()
    B.lam.x.array[:] = A.lam.x.array
    B.lam.x.scatter_forward()
    B.kappa.value = 1000.0
    B.update_lifting()
    res_b = B.newton.residual_norm()
    ya = A.y.x.array.copy()
    xyz = B.V.tabulate_dof_coordinates().T
    B.y.x.array[2::3] += perturbation(xyz, 1e-4, 7, (0.0, ref.ell, 0.0, 1.0))
    B.y.x.scatter_forward()
    rb = B.solve(f"alp {tag} kappa 1000")
    out = {"residual_a": ra.residual_norm, "residual_b_at_a": res_b, "dy": float(np.abs(B.y.x.array - ya).max()),
           "dE": abs(B.energies()["total"] - A.energies()["total"]) / abs(A.energies()["total"]),
           "stable": bool(ra.stable and rb.stable), "kappa_a": float(A.kappa.value),
           "violation": max(A.constraint_residual()["projected_max"], B.constraint_residual()["projected_max"])}
    A.destroy()
    B.destroy()
    return out


def test_cell_mean_fixed_point_does_not_depend_on_kappa():
    """The AL fixed point of the cell-mean penalty is the KKT point of E + (γ/2)(2h)‖g − P_Q g‖² subject
    to P_Q g = 0, whatever κ. Ribbon segment (12 × 2, h = 0.05, curved, γ = 10): the state and
    multiplier of the solve with κ from 10 (adaptive) are an equilibrium of the κ = 1000 functional:
    the residual there is (990·2h) Bᵀ P_Q g with max|P_Q g| ≤ al_tol = 1e-9 and ‖B‖ = O(1), so
    ≤ 1e-7·O(1), asserted ≤ 1e-6 (measured 5e-8); its solve from that state perturbed by 1e-4 comes
    back to it (y to 1e-7, E to 1e-9 relative: the AL tolerance moves the state by ~1e-9/stiffness;
    measured 4e-11 and 1e-12). The pointwise penalty fails both (its intra-cell term κ(g − P_Q g)Dg
    grows with κ; measured residual 1.25 and a state 0.38 away): asserted residual > 1e-4 and
    dy > 1e-5, so the check can tell the two apart."""
    cm = _refix("cell-mean", 10.0, "cm")
    assert cm["stable"] and cm["violation"] <= 1e-9, cm
    assert cm["residual_b_at_a"] <= 1e-6, cm
    assert cm["dy"] <= 1e-7 and cm["dE"] <= 1e-9, cm
    pw = _refix("pointwise", None, "pw")
    assert pw["residual_b_at_a"] > 1e-4 and pw["dy"] > 1e-5, pw
