"""The 2D reduced solver: kinematics against the analytic ribbon, C0-IP convergence on a clamped
cylinder (exact solution), the AL constraint, 1 vs 2 ranks, and clear errors for bad input.

Forms are compiled once per module (the JIT cache makes reruns cheap): every solve below uses the
same two compiled problems (P2 cylinder, c0ip), only the mesh changes.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from nemablend.forms import directors, energies
from nemablend.forms import sheet as kin
from nemablend.forms.ribbon import SphereRibbon
from nemablend import compat


def _ribbon_mesh(nx=24, ny=6):
    import dolfinx.mesh

    ref = SphereRibbon(0.5, 1.0)
    return ref, dolfinx.mesh.create_rectangle(MPI.COMM_WORLD, [np.array([0.0, 0.0]), np.array([ref.ell, 1.0])],
                                              [nx, ny], dolfinx.mesh.CellType.triangle)


def test_kinematics_on_the_analytic_ribbon():
    """H, K, a1hat, J of the P4 interpolant of the closed-form zone (forms.ribbon, an independent
    reference: the sphere R = lambda1/|d11|) at cell midpoints; and B = -b against
    forms.energies.curvature_invariants (which uses grad nu)."""
    import dolfinx.fem

    ref, msh = _ribbon_mesh()
    V = compat.function_space(msh, "Lagrange", 4, (3,))
    y = dolfinx.fem.Function(V)
    y.interpolate(lambda x: ref.shape(x[0], x[1]).T)
    x = ufl.SpatialCoordinate(msh)
    m = kin.director_ufl("ribbon", x)
    G = ufl.grad(y)
    C, H, K, a1 = kin.curvatures(G, ufl.grad(G), m)
    H2, K2, a12 = energies.curvature_invariants(G, ufl.grad(kin.unit_normal(G)), m)
    expr = ufl.as_vector([H, K, a1, ufl.det(C), H - H2, K - K2, a1 - a12])
    W = compat.function_space(msh, "DG", 0, (7,))
    w = dolfinx.fem.Function(W)
    compat.interpolate(w, expr)
    allv = w.x.array.reshape(-1, 7)
    ymid = W.tabulate_dof_coordinates()[:, 1]
    # The closed-form zone is itself singular at the top edge: its azimuthal shift beta(y) has
    # beta'' ~ 1/sqrt(1 - y), so the interpolant's curvature is worst in the top row (measured
    # 0.5 %); elsewhere P4 on 1/6-cells gives ~1e-4 (measured 8e-5).
    for sel, tol in ((ymid < 5.0 / 6.0, 1e-3), (ymid >= 5.0 / 6.0, 2e-2)):
        vals = allv[sel]
        assert np.allclose(vals[:, 0], 1 / ref.R, rtol=0, atol=tol / ref.R)
        assert np.allclose(vals[:, 1], 1 / ref.R ** 2, rtol=0, atol=2 * tol / ref.R ** 2)
        assert np.allclose(vals[:, 2], 1 / ref.R, rtol=0, atol=tol / ref.R)
        assert np.allclose(vals[:, 3], 1.0, atol=tol)  # C = C0, det C0 = 1
    assert np.abs(allv[:, 4:]).max() < 1e-9  # two independent routes to the same invariants
    # the theorema-egregium K of the director alone equals the sphere's 1/R^2 (kappa = 1)
    Keg = kin.theorema_egregium_K(m, ref.lambda1)
    wk = dolfinx.fem.Function(compat.function_space(msh, "DG", 0))
    compat.interpolate(wk, Keg)
    assert np.allclose(wk.x.array, 1 / ref.R ** 2, rtol=1e-9)


def test_director_ufl_matches_numpy_reference():
    import dolfinx.fem

    _, msh = _ribbon_mesh(8, 8)
    V = compat.function_space(msh, "Lagrange", 2, (2,))
    w = dolfinx.fem.Function(V)
    compat.interpolate(w, kin.director_ufl("ribbon", ufl.SpatialCoordinate(msh)))
    X = V.tabulate_dof_coordinates()
    assert np.allclose(w.x.array.reshape(-1, 2), directors.ribbon_director(X[:, 1]), rtol=0, atol=1e-7)
    # (1e-7, not 1e-15: at y = 1 - 1e-16 from the mesh generator, sqrt(1 - y^2) = 1.5e-8 in one
    # evaluation order and 0 in the other -- the square root amplifies round-off near the top edge)


# ---------------------------------------------------------------------------------------- cylinder
@pytest.fixture(scope="module")
def cylinder_runs():
    from nemablend.solver.sheet2d import clamped_cylinder

    return {n: clamped_cylinder(n, degree=2, curvature="c0ip") for n in (4, 8, 16)}


@pytest.fixture(scope="module")
def cylinder_runs_lifted():
    from nemablend.solver.sheet2d import clamped_cylinder

    return {n: clamped_cylinder(n, degree=2, curvature="lifted", prefix="cyl2d_lift_") for n in (4, 8, 16)}


def _assert_rates(runs: dict, ns=(8, 16)) -> None:
    """Fitted slopes of the broken-H2 and H1 errors over ``ns`` within [rate − 0.15, rate + 0.5]
    of the P2 theory (k − 1 = 1 and k = 2; the theory is a lower bound on the observed rate)."""
    for key, rate in (("H2", 1.0), ("H1", 2.0)):
        errs = np.array([runs[n][key] for n in ns])
        slope = np.polyfit(np.log(1.0 / np.array(ns)), np.log(errs), 1)[0]
        assert rate - 0.15 < slope < rate + 0.5, (key, slope, errs)


@pytest.mark.convergence
def test_lifted_hessian_converges_at_theoretical_rate(cylinder_runs_lifted, cylinder_runs):
    """P2 with the lifted (DG0) Hessian, the default: a true minimisation, so one Newton solve per
    AL loop and no lag. Same theoretical rates as C0-IP (broken H2 O(mesh), H1 O(mesh^2)); the
    fitted slopes over n = 8, 16 are asserted in [rate - 0.15, rate + 0.5] (measured: H2 6.505e-2,
    1.618e-2, 7.818e-3 → 1.05; H1 1.983e-3, 1.448e-4, 3.167e-5 → 2.19). Independent cross-check:
    the errors agree with the (differently discretised) lagged C0-IP to within 5 %, because both
    are consistent discretisations of the same exact solution."""
    r = cylinder_runs_lifted
    _assert_rates(r)
    for key in ("H2", "H1"):
        for n in (8, 16):
            assert abs(r[n][key] / cylinder_runs[n][key] - 1) < 0.05, (key, n, r[n][key], cylinder_runs[n][key])
    e = [abs(r[n]["energy_error_rel"]) for n in (4, 8, 16)]
    assert e[2] < 1e-8 and e[1] / e[2] > 4 and e[0] / e[1] > 4, e
    for n in (4, 8, 16):
        assert r[n]["stable"] is True
        assert r[n]["constraint"]["projected_max"] <= 1e-9
        # no lagged outer loop: few Newton iterations from the interpolant (measured 32-37 in all,
        # over the 11-13 loops of the adaptive AL)
        assert r[n]["newton_iterations"] < 60, r[n]["newton_iterations"]


@pytest.mark.convergence
def test_c0ip_converges_at_theoretical_rate(cylinder_runs):
    """P2 C0-IP on the clamped cylinder: broken-H2 error O(mesh^{k-1}) = O(mesh), H1 O(mesh^2).

    Measured (σ = 8): H2 6.58e-2, 1.62e-2, 7.82e-3, (3.91e-3 at n = 32): slopes → 1.0;
    H1 2.04e-3, 1.47e-4, 3.16e-5, (7.9e-6): slopes → 2.0. Fitted over the last two meshes
    (the first is pre-asymptotic); slope within [rate − 0.15, rate + 0.5].
    """
    r = cylinder_runs
    _assert_rates(r)  # measured slopes 1.05 and 2.22 at this pair
    # energy: exact 0.22525 (h f1 + h^3 f3 over 1.5 x 0.5); error at least O(mesh^2)
    e = [abs(r[n]["energy_error_rel"]) for n in (4, 8, 16)]
    assert e[2] < 1e-8 and e[1] / e[2] > 4 and e[0] / e[1] > 4, e
    for n in (4, 8, 16):
        assert r[n]["stable"] is True
        # the AL reaches the discrete constraint (cell means of det C - 1) to its tolerance
        assert r[n]["constraint"]["projected_max"] <= 1e-9
    # bending energy (cells) → the exact (8/3) h^3/ρ² per area, error O(mesh^2) or better
    b = [abs(r[n]["energy_bending_cells"] / r[n]["bending_exact"] - 1) for n in (4, 8, 16)]
    assert b[2] < 2e-3 and b[1] / b[2] > 4, b


def test_damped_moment_lag_reaches_the_same_fixed_point(cylinder_runs):
    """The relaxed lag (θ = 0.5, the h-study's fallback where the plain lag cycles) has the plain lag's
    fixed point y_lag = y: on the C0-IP cylinder (n = 8) the energy and the state's error agree with the
    θ = 1 run within 1e-8 (both stop at a lag change of lag_tol = 1e-9 relative, where the energy is
    stationary), in more loops."""
    from nemablend.solver.sheet2d import clamped_cylinder

    ref = cylinder_runs[8]
    r = clamped_cylinder(8, degree=2, curvature="c0ip", relax=0.5)
    assert abs(r["energy"] / ref["energy"] - 1) < 1e-8, (r["energy"], ref["energy"])
    assert abs(r["L2"] - ref["L2"]) < 1e-8 * (1 + ref["L2"]) + 1e-8
    assert r["outer_loops"] > ref["outer_loops"]


@pytest.mark.mpi
def test_cylinder_same_on_two_ranks(comm):
    """Run the n = 8 cylinder; under mpirun -n 2 compare with the serial value measured here
    (2.2525000255082e-01 and H2 = 1.5635e-2: the serial run's values with the default cell-mean AL
    penalty, reproduced to 1e-10 by any partition; the pointwise penalty gave 2.2525002359986e-01 and
    1.622e-2, 9× farther from the exact 0.22525)."""
    from nemablend.solver.sheet2d import clamped_cylinder

    r = clamped_cylinder(8, degree=2, curvature="c0ip", prefix="cyl2d_mpi_")
    assert abs(r["energy"] - 2.2525000255082e-01) < 2e-10 * 2.25e-01, r["energy"]
    assert abs(r["H2"] - 1.5635e-2) < 1e-5, r["H2"]
    assert r["stable"] is True


# ---------------------------------------------------------------------------------------- bad input
def test_bad_input_errors():
    from nemablend.solver.sheet2d import Sheet2D, Sheet2DError, Sheet2DOptions

    with pytest.raises(Sheet2DError, match="s0 must be > -1"):
        Sheet2DOptions(s0=-1.0).validate()
    with pytest.raises(Sheet2DError, match="half-thickness h must be positive"):
        Sheet2DOptions(h=0.0).validate()
    with pytest.raises(Sheet2DError, match="model must be one of"):
        Sheet2DOptions(model="plate").validate()
    with pytest.raises(Sheet2DError, match="degree"):
        Sheet2DOptions(degree=1).validate()
    with pytest.raises(ValueError, match="unknown director"):
        kin.director_ufl("spiral", None)
    import dolfinx.mesh

    box = dolfinx.mesh.create_unit_cube(MPI.COMM_WORLD, 1, 1, 1)
    with pytest.raises(Sheet2DError, match="2D mesh"):
        Sheet2D(box, Sheet2DOptions())
    quads = dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, 2, 2, dolfinx.mesh.CellType.quadrilateral)
    with pytest.raises(Sheet2DError, match="triangle"):
        Sheet2D(quads, Sheet2DOptions())
    with pytest.raises(Sheet2DError, match="nx must be even"):
        from nemablend.solver.sheet2d import ribbon_mesh

        ribbon_mesh(MPI.COMM_WORLD, 10.0, 7, 2)


def test_free_thickness_reference_is_the_dilated_ribbon():
    """The free-thickness ribbon (forms.ribbon) is the paper's zone dilated by rho^(1/12): the
    2D free-thickness solver is compared against it (and its K_egregium scaled by rho^(-1/6))."""
    ap, fr = SphereRibbon(0.5, 1.0), SphereRibbon(0.5, 1.0, model="free-thickness")
    rho = 2.0 / 1.5
    assert abs(fr.R / ap.R - rho ** (1 / 12)) < 1e-12 and abs(fr.ell - ap.ell) < 1e-12
    x, y = np.meshgrid(np.linspace(0, ap.ell, 7), np.linspace(0, 0.95, 5))
    assert np.allclose(fr.shape(x, y) - fr.sphere_center, rho ** (1 / 12) * (ap.shape(x, y) - ap.sphere_center), atol=1e-12)
    assert abs(fr.K * fr.dilation ** 2 - (ap.lambda1 ** 2 - ap.lambda1 ** -2)) < 1e-12


# ---------------------------------------------------------------------------------------- lifted Hessian
def test_lifted_hessian_chain_rule_against_finite_differences():
    """The lifted discretisation minimises e(y) = E(y, P y) through the chain rule on assembled
    matrices (solver.newton.LinearAux). Independent reference: central differences of the
    assembled energy e itself. Free-thickness model (its grad J term makes the density depend on
    z and grad y jointly), a curved non-symmetric state, a direction zero on the 3-2-1 support.
    Truncation error O(eps^2) ~ 1e-10 relative at eps = 1e-5; tolerance 1e-6."""
    from helpers import check_newton_derivatives

    from nemablend.solver.newton import NewtonOptions
    from nemablend.solver.sheet2d import Sheet2D, Sheet2DOptions, ribbon_support

    ref, msh = _ribbon_mesh(8, 2)
    opts = Sheet2DOptions(model="blended-free", h=0.05, curvature="lifted", prefix="lift_fd_",
                          newton=NewtonOptions(verbose=False))
    P = Sheet2D(msh, opts, support=ribbon_support(ref.ell))
    # P2 on 8 x 2 rectangles cut in two: (2·8 + 1)(2·2 + 1) nodes, 3 components; no multiplier (free thickness)
    assert P.dofs() == {"y": 3 * 17 * 5}
    P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=2e-2, seed=3)
    d = P.newton._seed_vector()
    fd_Kd, Kd = check_newton_derivatives(P.newton, d)
    for v in (d, Kd, fd_Kd):
        v.destroy()
    P.destroy()


@pytest.mark.mpi
def test_ribbon_same_on_one_and_two_ranks(comm):
    """The sphere ribbon (paper's model, lifted Hessian, AL) on 44 x 4 cells at h = 0.01, solved on
    the 2-rank communicator and, independently, serially on every rank (COMM_SELF): the same
    energy to 1e-8 relative (solver tolerances are 1e-9 on the residual) and the same fitted
    radius and shape, both certified stable. Serially the test has nothing to compare: skipped."""
    if comm.size == 1:
        pytest.skip("needs mpirun -n 2")
    from nemablend.solver import scene
    from nemablend.solver.run import solve

    out = {}
    sc = scene.load("ribbon", ["h=0.01", "domain.cells=[44, 4]", "solver.max_it=600", "solver.verbose=false"])
    for name, c in (("parallel", comm), ("serial", MPI.COMM_SELF)):
        out[name] = solve(sc, None, comm=c).summary
    p, s = out["parallel"], out["serial"]
    assert abs(p["energy"]["total"] / s["energy"]["total"] - 1) < 1e-8, (p["energy"], s["energy"])
    assert abs(p["midsurface"]["sphere_radius"] / s["midsurface"]["sphere_radius"] - 1) < 1e-6
    assert abs(p["reference"]["errors"]["shape_rms"] - s["reference"]["errors"]["shape_rms"]) < 1e-6
    assert p["stable"] is True and s["stable"] is True


#: FlatBranch2D energies at h = 0.0175, 0.0145 (segment 1x1, 16x15), serial run: the parallel check's reference
FLAT2D_SERIAL = {"blended-free": (0.09540122445133475, 0.07904672686928253),
                 "blended": (0.09562457574572675, 0.07923178935133382)}


@pytest.mark.mpi
@pytest.mark.parametrize("model", ["blended-free", "blended"])
def test_flat_branch_on_the_flat_subspace_matches_the_full_space_path(model):
    """``FlatBranch2D`` (flat state solved with y₃ ≡ 0, certified on the full space) against the
    full-space Newton's own flat branch (continuation in s from the planar reference, no perturbation,
    no saddle escape: on this short segment it stays planar, z_max = 0 measured): the same energy to
    solver tolerance and the same inertia on both sides of the threshold. Segment 1×1, 16×15 cells,
    P2 (lifted Hessian); its bisection (``benchmarks/bench_sheet2d_critical.py``) brackets h_c in
    [0.01625, 0.01651] (free) and [0.01544, 0.01580] (paper's model): h = 0.0175 is stable and
    h = 0.0145 unstable for both, with margins ≥ 6 %. Under mpirun -n 2 the energies also equal the
    serial run's (FLAT2D_SERIAL, 1 rank, dolfinx 0.5.2) to 1e-9 relative."""
    import dataclasses

    from nemablend.solver import continuation as cont
    from nemablend.solver.newton import NewtonOptions
    from nemablend.solver.sheet2d import FlatBranch2D, Sheet2D, Sheet2DOptions, ribbon_mesh, ribbon_support

    msh = ribbon_mesh(MPI.COMM_WORLD, 1.0, 16, 15)
    opts = Sheet2DOptions(model=model, h=0.0175, s0=0.5, s=1.0, degree=2, prefix=f"fb2d{model[-4:]}",
                          newton=NewtonOptions(verbose=False, max_it=400))
    fb = FlatBranch2D(msh, opts, ribbon_support(1.0))
    # P2 nodes of 16 x 15 rectangles cut in two, 3 components; the paper's model: one DG0 multiplier per triangle
    assert fb.dofs() == {"y": 3 * 33 * 31, **({"lambda": 2 * 16 * 15} if model == "blended" else {})}
    fb.continuation_s(1.0, step=0.5)
    ref = Sheet2D(msh, dataclasses.replace(opts, prefix=f"fb2dref{model[-4:]}",
                                           newton=NewtonOptions(verbose=False, max_it=400, escape_saddles=False)),
                  support=ribbon_support(1.0))
    ref.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]), perturb=0.0)
    ref.s.value = 0.5
    state = [ref.y] + ([ref.lam] if ref.constrained else [])
    cont.continuation(lambda: ref.solve("ref s"), ref.s, 1.0, state=state, step=0.5, label="ref-s")
    for (h, stable), E_serial in zip(((0.0175, True), (0.0145, False)), FLAT2D_SERIAL[model]):
        st = fb.state(h)
        if ref.constrained:
            ref.lam.x.array[:] *= h / float(ref.h.value)
        ref.h.value = h
        r = ref.solve("ref h")
        zmax = MPI.COMM_WORLD.allreduce(float(np.abs(ref.y.x.array.reshape(-1, 3)[:, 2]).max(initial=0.0)), op=MPI.MAX)
        assert zmax < 1e-10  # the reference path stayed on the flat branch
        assert st["stable"] is stable and st["negative_eigenvalues"] == r.negative_eigenvalues, (h, st, r)
        assert st["negative_eigenvalues_flat_subspace"] == 0 and st["full_residual"] < 1e-9
        E = ref.energies()["total"]
        assert abs(st["energy"] - E) < 1e-9 * E, (h, st["energy"], E)
        assert abs(st["energy"] - E_serial) < 1e-9 * E_serial, (h, st["energy"], E_serial)
    fb.destroy()
    ref.destroy()


@pytest.mark.mpi
def test_shape_diagnostics_of_a_flat_sheet_report_flat_and_of_the_zone_its_radius():
    """``shape_diagnostics`` (used by the ribbon benchmarks) on the flat reference: no sphere fits, so the
    radius is None and the state is reported flat instead of raising (the paper's model ends flat on the
    40 × 4 ribbon at h = 0.04). On the interpolated closed-form zone the fit is the zone's radius R."""
    from nemablend.solver.newton import NewtonOptions
    from nemablend.solver.sheet2d import Sheet2D, Sheet2DOptions, ribbon_support, shape_diagnostics

    ref, msh = _ribbon_mesh(8, 2)
    opts = Sheet2DOptions(model="blended-free", h=0.05, curvature="lifted", prefix="shape_flat_",
                          newton=NewtonOptions(verbose=False))
    P = Sheet2D(msh, opts, support=ribbon_support(ref.ell))
    P.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]))
    mid = shape_diagnostics(P)["midsurface"]
    assert mid["sphere_radius"] is None and mid["flat"] is True
    zone = SphereRibbon(0.5, 1.0)
    P.y.interpolate(lambda x: zone.shape(x[0], x[1]).T)
    R = shape_diagnostics(P)["midsurface"]["sphere_radius"]
    assert abs(R / zone.R - 1) < 1e-10, (R, zone.R)  # the P2 nodes lie on the sphere; the vertices are nodes
    P.destroy()


def test_set_h_scales_the_multiplier_from_the_h_it_belongs_to():
    """``Sheet2D.set_h``: the paper's model's multiplier is a membrane stress (∝ h), so set_h(h₂) after a
    converged solve at h₁ multiplies λ by h₂/h₁ exactly (the same floating-point product); a second
    set_h(h₃) scales from h₂, the h just set (h₃/h₁ in all, to round-off). After a failed solve λ is
    taken to be restored to the last converged state (as a continuation restores it), so the next set_h
    scales from h₁ again, not from the h the failed solve ran at. Before any solve: from the h
    Constant's value (a multiplier set by hand)."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn
    from nemablend.solver.newton import NewtonError

    sets = ["solver.verbose=false", "output.fields=false", "output.png=false", "domain.cells=[8, 4]",
            "model=2d-blended", "h=0.01"]
    with run.Session(scn.load("ribbon-segment", sets)) as S:
        P = S.problem
        P.lam.x.array[:] = 3.0  # by hand, before any solve: at the Constant's h = 0.01
        P.set_h(0.005)
        assert float(P.h.value) == 0.005 and np.all(P.lam.x.array == 3.0 * (0.005 / 0.01))
        P.set_h(0.01)
        assert S.solve().summary["converged"]
        y1, lam1 = P.y.x.array.copy(), P.lam.x.array.copy()
        assert np.abs(lam1).max() > 1e-3  # a multiplier that scaling can change
        P.set_h(0.007)
        assert float(P.h.value) == 0.007 and np.array_equal(P.lam.x.array, lam1 * (0.007 / 0.01))
        P.set_h(0.005)
        assert np.allclose(P.lam.x.array, lam1 * (0.005 / 0.01), rtol=4e-16, atol=0)
        max_it = P.newton.opts.max_it
        P.newton.opts.max_it = 1  # from the h = 0.01 state at h = 0.005: one Newton iteration is not enough
        try:
            with pytest.raises(NewtonError):
                P.solve("set_h test (fails)")
        finally:
            P.newton.opts.max_it = max_it
        P.y.x.array[:], P.lam.x.array[:], P.h.value = y1, lam1, 0.01  # what a continuation restores
        P.set_h(0.007)
        assert np.array_equal(P.lam.x.array, lam1 * (0.007 / 0.01))
