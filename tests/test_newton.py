"""The minimising Newton on a buckling problem whose trivial state is a saddle.

E(u) = ∫ ½|∇u|² − ½λu² + ¼u⁴ dx on the unit square, u = 0 on the boundary, λ = 30: between the first
two Dirichlet eigenvalues 2π² ≈ 19.74 and 5π² ≈ 49.3, so u = 0 is a saddle with exactly one
unstable direction, and the minimiser is a buckled ±u*. A residual Newton started at (or near)
u = 0 stays there; the inertia-controlled Newton must leave it and certify the minimum.
Reference: an independent spectral Galerkin minimisation (odd sine modes, scipy).
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from scipy.optimize import minimize

from nemablend import compat
from nemablend.solver.newton import InertiaNewton, NewtonOptions

LAM = 30.0


def spectral_minimum(nmodes: int = 6, nq: int = 48, coefficients: bool = False):
    """min E over u = Σ a_ij sin(iπx)sin(jπy), i, j odd ≤ 2·nmodes−1 (Gauss–Legendre quadrature).

    Returns the minimum energy, or (energy, a) with the coefficient matrix if ``coefficients``.
    """
    k = np.arange(1, 2 * nmodes, 2)
    xq, wq = np.polynomial.legendre.leggauss(nq)
    xq, wq = 0.5 * (xq + 1), 0.5 * wq
    S = np.sin(np.pi * np.outer(k, xq))  # (modes, nq)
    w2 = np.outer(wq, wq)
    grad_diag = 0.25 * (np.pi ** 2) * (k[:, None] ** 2 + k[None, :] ** 2)  # ∫|∇φ_ij|² = π²(i²+j²)/4

    def energy(a_flat):
        a = a_flat.reshape(len(k), len(k))
        u = S.T @ a @ S  # u(xq_p, yq_q)
        quad = np.sum(w2 * (0.25 * u ** 4))
        e = 0.5 * np.sum(grad_diag * a ** 2) - 0.5 * LAM * 0.25 * np.sum(a ** 2) + quad
        g = (grad_diag - 0.25 * LAM) * a + S @ (w2 * u ** 3) @ S.T
        return e, g.ravel()

    a0 = np.zeros((len(k), len(k)))
    a0[0, 0] = 1.0
    res = minimize(energy, a0.ravel(), jac=True, method="BFGS", options={"gtol": 1e-12, "maxiter": 2000})
    return (float(res.fun), res.x.reshape(len(k), len(k))) if coefficients else float(res.fun)


def make_problem(n: int, perturb: float, quartic: float = 1.0):
    import dolfinx.fem
    import dolfinx.mesh

    msh = dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, n, n)
    V = compat.function_space(msh, "Lagrange", 2)
    u = dolfinx.fem.Function(V)
    u.interpolate(lambda x: perturb * np.sin(np.pi * x[0]) * np.sin(np.pi * x[1]) * (1 + 0.3 * x[0]))
    msh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.locate_entities_boundary(msh, 1, lambda x: np.full(x.shape[1], True))
    dofs = dolfinx.fem.locate_dofs_topological(V, 1, facets)
    bc = dolfinx.fem.dirichletbc(np.float64(0.0), dofs, V)
    lam = dolfinx.fem.Constant(msh, np.float64(LAM))
    dx = ufl.dx(metadata={"quadrature_degree": 8})
    E = (0.5 * ufl.inner(ufl.grad(u), ufl.grad(u)) - 0.5 * lam * u ** 2 + 0.25 * quartic * u ** 4) * dx
    return u, E, [bc]


@pytest.mark.mpi
def test_newton_leaves_saddle_and_certifies_minimum():
    u, E, bcs = make_problem(24, perturb=1e-3)
    newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="test_buckle_", verbose=False))
    res = newton.solve("buckle")
    ref = spectral_minimum()
    assert res.converged and res.stable and res.negative_eigenvalues == 0
    assert ref < -5.0  # the buckled state has a clearly negative energy (-d²/9 ≈ -11.3 one-mode estimate)
    # P2 on a 24×24 mesh: the energy error is O(h⁴) — measured 1.45e-5 relative at n = 24 and
    # 9.1e-7 at n = 48 (ratio 16); the spectral reference agrees with itself to 1e-13 (6 vs 9 modes).
    assert abs(res.energy - ref) < 3e-5 * abs(ref), (res.energy, ref)
    assert res.energy > ref  # conforming P2 ⊂ H¹₀: the discrete minimum lies above the exact one
    assert res.iterations <= 25  # measured 12 from a 1e-3 perturbation of the saddle
    newton.destroy()


@pytest.mark.mpi
def test_certificate_flags_the_saddle():
    u, E, bcs = make_problem(16, perturb=0.0)  # exactly the trivial state: residual 0 at the start
    opts = NewtonOptions(prefix="test_saddle_", verbose=False, escape_saddles=False)
    newton = InertiaNewton(E, u, bcs, options=opts)
    res = newton.solve("saddle")
    assert res.iterations == 0 and res.converged
    assert res.negative_eigenvalues == 1 and res.stable is False  # one unstable mode: λ₁ < 30 < λ₂
    newton.destroy()


@pytest.mark.mpi
def test_escape_from_exact_saddle():
    """Started exactly on the saddle (zero residual), the Newton leaves it along the lowest mode."""
    u, E, bcs = make_problem(24, perturb=0.0)
    newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="test_escape_", verbose=False))
    res = newton.solve("escape")
    assert res.converged and res.stable and res.negative_eigenvalues == 0
    assert abs(res.energy - spectral_minimum()) < 3e-5 * 12.35  # the buckled minimum, as above
    newton.destroy()


@pytest.mark.mpi
def test_escape_from_a_saddle_whose_descent_is_below_the_first_trial_size():
    """With the quartic term 10⁶ times stiffer, E falls along the unstable mode φ (‖φ‖∞ = 1) only for
    amplitudes below ≈ 6e-3: at the first trial size 0.01, −½(λ − λ₁)·0.01²∫φ² + ¼·10⁶·0.01⁴∫φ⁴ > 0, and
    more so at larger sizes. The escape must then try smaller steps (it did not: the state stayed a
    certified saddle). Reference: u ↦ u/√β maps the β = 1 problem onto this one exactly, so the
    minimum is the spectral minimum / 10⁶ (P2 error as in the test above)."""
    beta = 1e6
    u, E, bcs = make_problem(24, perturb=0.0, quartic=beta)
    newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="test_escape_weak_", verbose=False))
    res = newton.solve("escape")
    assert res.converged and res.stable and res.negative_eigenvalues == 0
    ref = spectral_minimum() / beta
    assert abs(res.energy - ref) < 3e-5 * abs(ref), (res.energy, ref)
    newton.destroy()


@pytest.mark.mpi
def test_escape_branch_is_partition_independent():
    """The escape direction is seeded by a function of position and its sign fixed against it, so
    serial and parallel runs leave the saddle towards the same one of the two mirror minima ±u*."""
    import dolfinx.fem

    from nemablend.solver.mpiutils import assemble_scalar

    u, E, bcs = make_problem(16, perturb=0.0)
    newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="test_branch_", verbose=False))
    newton.solve("branch")
    x = ufl.SpatialCoordinate(u.function_space.mesh)
    mode = ufl.sin(np.pi * x[0]) * ufl.sin(np.pi * x[1])
    proj = assemble_scalar(compat.form(u * mode * ufl.dx(metadata={"quadrature_degree": 6})))
    # |proj| = a₁₁/4 of the spectral minimiser (orthogonality of the sine modes); P2 on 16×16 is
    # within 1e-3 relative of it. The sign is the seed's choice (NewtonOptions.escape_seed):
    # measured −1 on 1, 2 and 3 ranks; the test runs serially and under mpirun -n 2.
    _, a = spectral_minimum(coefficients=True)
    assert abs(abs(proj) - abs(a[0, 0]) / 4) < 1e-3 * abs(a[0, 0]) / 4, (proj, a[0, 0] / 4)
    assert np.sign(proj) == -1.0, "the escape branch changed with the partition or the seed"
    newton.destroy()


def test_converges_at_the_round_off_floor_instead_of_iterating_on_it():
    """atol below the residual's round-off floor (≈ 3e-14 here; P3 slabs at h = 0.005: atol 1.5e-12 against a
    floor of 5e-12, docs/solver3d.md): the Newton must stop once the residual stalls there with the energy
    unchanged, not take round-off steps until max_it. With the step test off (stol = 0) the code before
    this criterion ran to max_it and raised. Reference: the same problem solved to the default atol."""
    u, E, bcs = make_problem(24, perturb=1e-3)
    ref = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="test_floor_ref_", verbose=False)).solve("ref")
    u.interpolate(lambda x: 1e-3 * np.sin(np.pi * x[0]) * np.sin(np.pi * x[1]) * (1 + 0.3 * x[0]))
    opts = NewtonOptions(prefix="test_floor_", verbose=False, atol=1e-16, rtol=0.0, stol=0.0, max_it=60)
    newton = InertiaNewton(E, u, bcs, options=opts)
    res = newton.solve("floor")
    assert res.converged and res.reason == "round-off floor" and res.stable
    # the quadratic phase reaches the floor at the iteration the default atol stops (measured 13 of 16)
    assert res.iterations <= ref.iterations + opts.stall_its + 1, (res.iterations, ref.iterations)
    assert res.residual_norm < 1e-12
    assert abs(res.energy - ref.energy) < 1e-13 * abs(ref.energy)
    newton.destroy()


def test_parts_with_interior_facet_terms_get_the_full_sparsity():
    """An energy passed as parts [cell term, interior-facet term] must be minimised like the single form:
    the Hessian's sparsity has to include the facet couplings (before the fix it was the first part's,
    and facet entries outside it were lost: every step then needed large shifts — found by
    solver/slab3d_area.py). Reference: the same energy as one form (same kernels, one pattern)."""
    u, E, bcs = make_problem(12, perturb=1e-3)
    n = ufl.FacetNormal(u.function_space.mesh)
    dS = ufl.dS(metadata={"quadrature_degree": 4})
    P = 0.5 * 0.1 * ufl.inner(ufl.jump(ufl.grad(u), n), ufl.jump(ufl.grad(u), n)) * dS
    u0 = u.x.array.copy()
    out = {}
    for name, energy in (("one form", E + P), ("parts", [E, P])):
        u.x.array[:] = u0
        newton = InertiaNewton(energy, u, bcs, options=NewtonOptions(prefix=f"test_parts_{len(out)}_", verbose=False))
        out[name] = newton.solve(name)
        newton.destroy()
    one, parts = out["one form"], out["parts"]
    assert one.converged and parts.converged and one.stable and parts.stable
    assert abs(parts.energy - one.energy) < 1e-12 * abs(one.energy), (parts.energy, one.energy)
    assert abs(parts.iterations - one.iterations) <= 1, (parts.iterations, one.iterations)


def _solve_buckle(prefix: str, **kw):
    """The buckling problem (n = 24, from a 1e-3 perturbation of the saddle) solved by the default Newton and,
    from the same start on the same mesh (same dof layout on any ranks), with the options ``kw``.

    Returns (lever's Newton, its result, reference result, ‖u − s·u_ref‖ / ‖u_ref‖ with the sign s of the
    mirror symmetry u ↦ −u of the problem, the energy form)."""
    u, E, bcs = make_problem(24, perturb=1e-3)
    u0 = u.x.array.copy()
    ref_newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix=prefix + "ref_", verbose=False))
    ref = ref_newton.solve(prefix + "ref")
    u_ref = compat.petsc_vec(u).copy()
    u.x.array[:] = u0
    newton = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix=prefix, verbose=False, **kw))
    res = newton.solve(prefix)
    diff = compat.petsc_vec(u).copy()
    diff.axpy(-1.0 if diff.dot(u_ref) >= 0 else 1.0, u_ref)
    rel = diff.norm() / u_ref.norm()
    for obj in (diff, u_ref):
        obj.destroy()
    ref_newton.destroy()
    return newton, res, ref, rel, E


def _same_minimiser(res, ref, rel: float) -> None:
    """Same certified minimiser. Tolerances: both stop at ‖R‖ ≤ max(1e-10, 1e-9·‖R₀‖) ≈ 1e-10; at a minimiser
    whose smallest Hessian eigenvalue (relative to the mass) is O(1) that leaves ‖u − u*‖ ~ 1e-9 and an energy
    error ~ ‖R‖² ≈ 1e-20, so 1e-12 relative in E and 1e-6 relative in u are wide bounds that another
    stationary state (E different by O(1)) cannot meet."""
    assert res.converged and res.stable and res.negative_eigenvalues == 0
    assert abs(res.energy - ref.energy) < 1e-12 * abs(ref.energy), (res.energy, ref.energy)
    assert rel < 1e-6, rel


@pytest.mark.mpi
def test_trust_region_reaches_the_default_minimiser_and_follows_its_radius_rule():
    """NewtonOptions.trust_region: the same certified minimiser as the line search, every step within its
    radius (‖δu‖_M ≤ 1.1Δ, the secular iteration's tolerance) and the radius updated per its definition
    (ρ < 0.25: Δ' = tr_shrink·‖δu‖_M; ρ > 0.75 on the boundary ‖δu‖_M ≥ 0.9Δ: Δ' = tr_grow·Δ; else Δ' = Δ),
    checked between consecutive steps whose second had no rejection (a rejection shrinks Δ again)."""
    newton, res, ref, rel, _ = _solve_buckle("test_tr_", trust_region=True, tr_radius0=1e-3)
    _same_minimiser(res, ref, rel)
    hist = [h for h in res.history if h["step"] > 0]
    o = newton.opts
    assert hist[0]["radius"] <= 1e-3  # the first radius is tr_radius0 (or smaller after a rejection)
    for h in hist:
        assert h["step_norm_M"] <= 1.1 * h["radius"] * (1 + 1e-12), h
        assert h["shift"] >= h["inertia_shift"]
    # the radius bound was active: the shift was raised above the inertia bound to meet it
    assert sum(1 for h in hist if h["shift"] > h["inertia_shift"]) >= 3
    checked = 0
    for h, nxt in zip(hist, hist[1:]):
        if nxt["tr_rejections"]:
            continue
        if h["rho"] < 0.25:
            expect = o.tr_shrink * h["step_norm_M"]
        elif h["rho"] > 0.75 and h["step_norm_M"] >= 0.9 * h["radius"]:
            expect = o.tr_grow * h["radius"]
        else:
            expect = h["radius"]
        assert abs(nxt["radius"] - expect) <= 1e-12 * expect, (h, nxt)
        checked += 1
    assert checked >= 5
    newton.destroy()


@pytest.mark.mpi
def test_diagonal_shift_metric_reaches_the_default_minimiser_and_is_the_hessian_diagonal():
    """NewtonOptions.shift_metric = "diagonal": the same certified minimiser, and the shift matrix is
    diag(|H_ii|) of the Hessian at the final state (the certificate assembles it there), checked against
    the Hessian assembled here from the energy form, with no off-diagonal entries left."""
    import dolfinx.fem.petsc

    newton, res, ref, rel, E = _solve_buckle("test_diag_", shift_metric="diagonal")
    _same_minimiser(res, ref, rel)
    # the Hessian of the energy at the final u, assembled independently of the Newton's matrices
    w = newton.u
    V = w.function_space
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    J = compat.form(ufl.derivative(ufl.derivative(E, w, v), w, du))
    H = dolfinx.fem.petsc.assemble_matrix(J, bcs=newton.bcs, diagonal=1.0)
    H.assemble()
    d = np.abs(H.getDiagonal().array)
    d = np.maximum(d, 1e-8 * newton.comm.allreduce(d.max(), op=MPI.MAX))
    m = newton.M.getDiagonal().array
    assert np.allclose(m, d, rtol=1e-12, atol=0.0)
    fro2 = newton.M.norm(PETSc.NormType.NORM_FROBENIUS) ** 2
    assert abs(fro2 - newton.comm.allreduce(float(np.sum(m ** 2)), op=MPI.SUM)) <= 1e-12 * fro2
    H.destroy()
    newton.destroy()


def test_scene_accepts_the_new_newton_keys():
    """The levers are scene options (``--set solver.newton.X``), checked like the others."""
    from nemablend.solver import scene

    opts = scene._newton_options({"trust_region": True, "tr_radius0": 0.1, "shift_metric": "diagonal"})
    assert opts == {"trust_region": True, "tr_radius0": 0.1, "shift_metric": "diagonal"}
    NewtonOptions(**opts)  # every key is a NewtonOptions field
    with pytest.raises(scene.SceneError):
        scene._newton_options({"shift_metric": "identity"})
    with pytest.raises(scene.SceneError):
        scene._newton_options({"tr_shrink": 1.5})
    with pytest.raises(ValueError, match="shift_metric"):
        NewtonOptions(shift_metric="identity")
