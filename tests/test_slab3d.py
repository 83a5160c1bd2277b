"""3D slab solver: patch test, exact incompressibility (AL vs penalty), input errors.

References are independent of the code under test:
- patch test: the free body with a uniform director relaxes to the affine spontaneous deformation
  whose stretches minimise the trace formula (forms.energies.trace_formula, the definition-level
  numpy path, not the UFL density) over isochoric diagonal stretches — minimised here with scipy;
  the theory (docs/solver3d.md) gives λ_m² = ρ^{2/3}, λ_⊥² = λ₃² = ρ^{−1/3}, ρ = (1+s)/(1+s₀), energy
  density 3ρ^{−1/3} and pressure (multiplier) 2ρ^{−1/3}. P2 represents affine maps exactly, so
  the only error is the solver tolerance (1e-9);
- exact incompressibility: the AL solution does not depend on κ (a property of an exactly
  enforced constraint), while the quasi-incompressible penalty converges to it like 1/κ.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from nemablend import meshes
from nemablend.forms.energies import trace_formula
from nemablend.solver.slab3d import SlabError, SlabOptions, SlabProblem


def _slab(size=0.5, layers=2, L=1.0):
    return meshes.slab_3d(meshes.rectangle_triangulation(L, 1.0, size), layers=layers, h=1.0)


def free_body_stretches(s0: float, s: float, theta: float):
    """Minimise the trace formula over F = diag(a, b, 1/(ab)) in the frame (m, m⊥, e3) (scipy)."""
    m = np.array([1.0, 0.0, 0.0])

    def energy(p):
        a, b = np.exp(p)
        return float(trace_formula(np.diag([a, b, 1 / (a * b)]), m, s0, s))

    res = minimize(energy, [0.1, -0.05], method="Nelder-Mead", options={"xatol": 1e-13, "fatol": 1e-15, "maxiter": 4000})
    a, b = np.exp(res.x)
    return a, b, 1 / (a * b), res.fun


@pytest.mark.mpi
@pytest.mark.parametrize("degree,layers,q", [(2, 2, 2), (3, 1, 4)])
def test_patch_uniform_director_free_slab(degree, layers, q):
    """(3, 1, 4): P3 with 1 layer has no node on ζ = 0 — before the support fix its start missed the
    3-2-1 supports by O(1) and the Newton failed on the bc spike (see test_supports_..._p3_one_layer)."""
    s0, s, theta, h = 0.5, 1.0, 0.3, 0.1
    prob = SlabProblem(_slab(layers=layers), theta, SlabOptions(s0=s0, s=s, h=h, degree=degree, quadrature=q,
                                                                verbose=False, prefix=f"patch{degree}{layers}_"))
    prob.start_flat()  # reference + the seeded dome perturbation: the solver must remove it
    steps = prob.continuation_s(s, step=0.25)
    assert steps[-1].stable and steps[-1].negative_eigenvalues == 0
    a, b, c, f_min = free_body_stretches(s0, s, theta)
    rho = (1 + s) / (1 + s0)
    assert abs(a ** 2 - rho ** (2 / 3)) < 1e-6 and abs(b ** 2 - rho ** (-1 / 3)) < 1e-6  # the theory's stretches
    assert abs(c - b) < 1e-6  # transversely isotropic: thickness stretch = in-plane cross stretch
    # energy: density f_min uniformly over the slab (volume 2h·1)
    E = prob.energies()["total"]
    assert abs(E - f_min * 2 * h) < 1e-9 * E, (E, f_min * 2 * h)
    # the solution is affine: fit u = A X + b at interior points, check C = FᵀF = U² and det F = 1
    rng = np.random.default_rng(3)
    P = np.column_stack([rng.uniform(0.05, 0.95, 30), rng.uniform(0.05, 0.95, 30), rng.uniform(-0.95, 0.95, 30)])
    U = prob.eval(prob.u, P)
    X = P * np.array([1, 1, h])
    coef, res, *_ = np.linalg.lstsq(np.column_stack([X, np.ones(len(X))]), U, rcond=None)
    fit_err = np.abs(np.column_stack([X, np.ones(len(X))]) @ coef - U).max()
    assert fit_err < 1e-9  # affine to solver tolerance
    F = np.eye(3) + coef[:3].T
    m = np.array([np.cos(theta), np.sin(theta), 0.0])
    mp = np.array([-np.sin(theta), np.cos(theta), 0.0])
    Q = np.column_stack([m, mp, [0, 0, 1]])
    C_expected = Q @ np.diag([a ** 2, b ** 2, c ** 2]) @ Q.T
    assert np.abs(F.T @ F - C_expected).max() < 1e-8
    assert abs(np.linalg.det(F) - 1) < 1e-10
    # the multiplier is the pressure of the stress-free state, 2ρ^{-1/3} (docs/solver3d.md)
    assert np.abs(prob.lam.x.array - 2 * rho ** (-1 / 3)).max() < 1e-7
    # the 3-2-1 support carries no load: the reactions are the residual at the supported dofs, bounded by the
    # Newton tolerance (P3 on 2 ranks: 2.1e-12; P2: < 1e-12)
    assert prob.reactions() < (1e-12 if degree == 2 else prob.newton.opts.atol)
    prob.destroy()


def test_exact_constraint_is_kappa_independent_and_penalty_converges_like_one_over_kappa():
    md = _slab(size=0.25, layers=2)
    out = {}
    for inc, kappa in (("al", 100.0), ("al", 1000.0), ("penalty", 1e3), ("penalty", 1e4)):
        # P2 (centroid constraint): the exactly enforced pair. P3's cell-mean AL adds a pointwise penalty and is
        # κ-dependent by design (docs/solver3d.md "P3"); its κ-effect is measured in the benchmarks.
        prob = SlabProblem(md, "ribbon", SlabOptions(h=0.05, degree=2, kappa=kappa, incompressibility=inc,
                                                     verbose=False, perturbation=0.0, prefix=f"alpen_{inc}{int(kappa)}_"))
        prob.start_flat()
        prob.continuation_s(1.0, step=0.5, perturb_unstable=False)
        out[(inc, kappa)] = (prob.energies()["total"], prob.constraint_residual()["centroid_max"])
        prob.destroy()
    E_al = out[("al", 100.0)][0]
    assert abs(out[("al", 1000.0)][0] - E_al) < 1e-10 * E_al  # κ only changes the path, not the answer
    assert out[("al", 100.0)][1] < 1e-10 and out[("al", 1000.0)][1] < 1e-10
    e3, e4 = (abs(out[("penalty", k)][0] - E_al) for k in (1e3, 1e4))
    assert 7 < e3 / e4 < 13  # first order in 1/κ (the penalty relaxes the constraint by O(1/κ))
    c3, c4 = out[("penalty", 1e3)][1], out[("penalty", 1e4)][1]
    assert 7 < c3 / c4 < 13 and c4 > 1e-6  # the penalty's constraint error: O(1/κ), never "exact"


def test_bad_input_is_named():
    for kw, match in (({"s0": -1.0}, "s0"), ({"s": -1.2}, "s must"), ({"h": 0.0}, "half-thickness"),
                      ({"kappa": -1.0}, "kappa"), ({"incompressibility": "mixed"}, "incompressibility"),
                      ({"degree": 1}, "degree"), ({"degree": 4}, "degree")):
        with pytest.raises(SlabError, match=match):
            SlabOptions(**kw).validate()
    from nemablend.solver.slab3d import tet_rule_min_weight
    if tet_rule_min_weight(3) < 0:  # basix 0.5: the 5-point degree-3 rule (P3's penalty unbounded below, measured)
        with pytest.raises(SlabError, match="negative weight"):
            SlabOptions(degree=3, quadrature=3).validate()
    assert tet_rule_min_weight(4) > 0 and tet_rule_min_weight(5) > 0  # the default and its check
    md = _slab(size=1.0, layers=1)
    with pytest.raises(SlabError, match="unit"):
        SlabProblem(md, [1.0, 1.0], SlabOptions(verbose=False, prefix="bad1_"))
    with pytest.raises(SlabError, match="planar"):
        SlabProblem(md, [0.0, 0.0, 1.0], SlabOptions(verbose=False, prefix="bad2_"))
    with pytest.raises(SlabError, match="unknown director"):
        SlabProblem(md, "spiral", SlabOptions(verbose=False, prefix="bad3_"))
    physical = meshes.slab_3d(meshes.rectangle_triangulation(1.0, 1.0, 1.0), layers=1, h=0.05)
    with pytest.raises(SlabError, match="scaled"):
        SlabProblem(physical, 0.0, SlabOptions(verbose=False, prefix="bad4_"))


def test_volume_energy_scale_and_newton_tolerance_follow_the_current_h():
    """After h changes (continuation in h, flat_state), vol = 2h|S|, E/(2h|S|) and the Newton atol
    (newton_atol·h·|S|) are those of the current h. Independent references: |S| = 1 (the mesh), and the
    stress-free reference u = 0 at s = s₀ has F = C = I, density tr I + (s₀ − s)/(s + 1) = 3 exactly."""
    md = _slab(size=1.0, layers=1)
    h0, h1 = 0.05, 0.02
    prob = SlabProblem(md, "ribbon", SlabOptions(h=h0, s=0.5, verbose=False, perturbation=0.0, prefix="hsync_"))
    prob.u.x.array[:] = 0.0
    prob.set_h(h1)
    fresh = SlabProblem(md, "ribbon", SlabOptions(h=h1, s=0.5, verbose=False, perturbation=0.0, prefix="hsync1_"))
    assert abs(prob.vol - 2 * h1 * 1.0) < 1e-12 and abs(prob.vol - fresh.vol) < 1e-14
    d, _, _ = prob.diagnostics()
    assert abs(d["energy"]["per_2h_area"] - 3.0) < 1e-12, d["energy"]["per_2h_area"]
    assert abs(prob.newton.opts.atol - fresh.newton.opts.atol) < 1e-12 * fresh.newton.opts.atol
    # h set directly (as solver.continuation does with the Constant): the next solve re-syncs
    prob.h.value = h0
    res = prob.solve("h sync")  # u = 0 at s = s0 is the exact equilibrium: 0 Newton iterations
    assert res.iterations == 0
    # the one AL loop, recorded once, after the earlier solves of this problem (none)
    assert [(r["solve"], r["label"], r["outer"]) for r in prob.history] == [(0, "h sync", 1)]
    assert abs(prob.newton.opts.atol - 1e-10 * h0 * 1.0) < 1e-22
    assert abs(prob.diagnostics()[0]["energy"]["per_2h_area"] - 3.0) < 1e-12
    prob.destroy()
    fresh.destroy()


def test_graded_levels_refine_toward_both_ends_symmetrically():
    lv = meshes.graded_levels(3.0, 0.1, 0.025, 0.3)
    d = np.diff(lv)
    assert abs(lv[0]) < 1e-15 and abs(lv[-1] - 3.0) < 1e-12 and len(d) % 2 == 0
    assert np.allclose(lv + lv[::-1], 3.0, atol=1e-12)  # symmetric; L/2 is a line (even count)
    assert abs(lv[len(lv) // 2] - 1.5) < 1e-12
    assert 0.02 < d[0] < 0.03 and d[0] < d[1] < d[2] and abs(d.max() - 0.1) < 0.01
    assert len(meshes.graded_levels(3.0, 0.1, 0.2, 0.3)) - 1 == 30  # edge >= size: uniform


@pytest.mark.mpi
def test_supports_on_one_node_level_and_start_satisfies_them_p3_one_layer():
    """P3 with 1 layer: the nodes nearest the mid-surface are at ζ = ±1/3. The three support points
    must share one level (ζ = 1/3, the smallest ζ ≥ 0) and every start must satisfy the 3-2-1 support
    exactly (the rigid normalisation works in physical coordinates X = (x, y, hζ)). Before the fix the
    points sat at ζ = ∓1/3 of mixed sign and the constrained components of the sphere start were
    ≈ 0.3 (Newton then imposed u = 0 there: an O(1) spike in a slab of thickness 0.02)."""
    from nemablend.solver.slab3d import ribbon_problem

    for degree, layers, zs in ((3, 1, 1.0 / 3.0), (2, 1, 0.0), (3, 2, 0.0)):
        prob = ribbon_problem(2.0, 0.25, layers, SlabOptions(h=0.01, degree=degree, quadrature=4, verbose=False,
                                                             prefix=f"sup{degree}{layers}_"))
        P = prob.support_points
        assert np.allclose(P[:, 2], zs, atol=1e-12), P
        for start in ("sphere", "flat"):
            prob.start_sphere() if start == "sphere" else prob.start_flat()
            U = prob.eval(prob.u, P)
            fixed = np.array([U[0, 0], U[0, 1], U[0, 2], U[1, 1], U[1, 2], U[2, 2]])
            assert np.abs(fixed).max() < 1e-12, (degree, layers, start, fixed)
        prob.destroy()
