"""The Newton's iterative linear path (``NewtonOptions.linear = "cg-gamg"``) against the direct one.

Two problems, each solved by both paths from the same start:

* the buckling model of ``test_newton.py`` (its trivial state a saddle, λ = 30 between the first two
  Dirichlet eigenvalues): CG must meet the negative curvature (``DIVERGED_INDEFINITE_MAT``/``_PC``), the
  shift logic must recover from it, and both paths must end at the same certified minimum, the one the
  independent spectral reference gives;
* a free 3D slab with a uniform director (the patch problem of ``test_slab3d.py``, P2, h = 0.1), from
  the perturbed flat start through the AL loops: the same certified minimiser, whose energy is known in
  closed form (the free-body stretches, density f_min uniformly over the volume 2h).

Tolerances: both Newtons stop at |R| ≤ atol (1e-10 for the buckling model; the slab's newton_atol·h·|S|),
so their energies differ from the discrete minimum by O(|R|²/λ_min), far below the assembly's round-off
(≈ 1e-15 relative per term); 1e-9 relative is the round-off bound used by the patch test, and the states
then agree to the residual over the smallest curvature (measured 2.8e-12 serial, 2.2e-12 on 2 ranks; asserted 1e-7).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from test_newton import make_problem, spectral_minimum  # noqa: E402

from nemablend.solver.newton import InertiaNewton, NewtonOptions  # noqa: E402


@pytest.mark.mpi
def test_cg_meets_negative_curvature_shifts_and_reaches_the_direct_minimum():
    results, states = {}, {}
    u, E, bcs = make_problem(24, perturb=1e-3)  # one space for both paths: their states compare dof by dof
    start = u.x.array.copy()
    for lin in ("direct", "cg-gamg"):
        u.x.array[:] = start
        nw = InertiaNewton(E, u, bcs, options=NewtonOptions(prefix=f"lin_buckle_{lin[:2]}_", verbose=False, linear=lin))
        results[lin] = res = nw.solve(lin)
        states[lin] = u.x.array.copy()
        if lin == "cg-gamg":
            reasons = [r["reason"] for r in nw.krylov.records]
            # near the saddle u ≈ 0 the Hessian has one negative eigenvalue: CG stops on it, and the step is
            # made at a raised shift (the first accepted steps are shifted, as on the direct path)
            assert any(r in (-10, -8) for r in reasons), reasons
            assert res.shifts[0] > 0
            assert reasons[-1] > 0  # the last steps, at the minimum, converge
        nw.destroy()
    d, c = results["direct"], results["cg-gamg"]
    assert d.stable and c.stable and c.negative_eigenvalues == 0 and c.zero_pivots == 0
    assert abs(c.energy - d.energy) < 1e-9 * abs(d.energy), (c.energy, d.energy)
    ref = spectral_minimum()
    assert abs(c.energy - ref) < 3e-5 * abs(ref)  # the P2 discretisation error at n = 24 (test_newton.py)
    # the same state (the same one of ±u*, the branch the start's sign selects)
    assert np.abs(states["direct"] - states["cg-gamg"]).max() < 1e-7
    assert c.iterations <= 2 * d.iterations  # measured 12 and 12


@pytest.mark.mpi
def test_cg_path_on_a_free_slab_reaches_the_certified_minimiser():
    from test_slab3d import _slab, free_body_stretches

    from nemablend.solver.slab3d import SlabOptions, SlabProblem

    s0, s, theta, h = 0.5, 1.0, 0.3, 0.1
    energies = {}
    for lin in ("direct", "cg-gamg"):
        prob = SlabProblem(_slab(layers=2), theta, SlabOptions(s0=s0, s=s, h=h, degree=2, quadrature=2, verbose=False,
                                                                prefix=f"lin_slab_{lin[:2]}_", newton={"linear": lin}))
        prob.start_flat()
        steps = prob.continuation_s(s, step=0.25)
        assert steps[-1].stable and steps[-1].negative_eigenvalues == 0
        energies[lin] = prob.energies()["total"]
        if lin == "cg-gamg":
            assert prob.newton.krylov is not None and prob.newton.krylov.records
            assert prob.newton.ksp.getPC().getType() == "cholesky"  # the certificate stays the direct LDLᵀ
        prob.destroy()
    *_, f_min = free_body_stretches(s0, s, theta)
    assert abs(energies["cg-gamg"] - energies["direct"]) < 1e-9 * energies["direct"]
    assert abs(energies["cg-gamg"] - f_min * 2 * h) < 1e-9 * energies["direct"]


def test_iterative_path_refuses_what_it_cannot_do():
    u, E, bcs = make_problem(4, perturb=1e-3)
    with pytest.raises(ValueError, match="linear must be one of"):
        InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="lin_bad_", verbose=False, linear="gmres"))
    with pytest.raises(ValueError, match="unreduced minimisation"):
        InertiaNewton(E, u, bcs, options=NewtonOptions(prefix="lin_geo_", verbose=False, linear="cg-gamg", geodesic=True))


def test_scene_key_selects_the_path():
    from nemablend.solver import scene as scn

    sc = scn.validate(scn.load("ribbon-segment", ["model=3d", "solver.newton.linear=cg-gamg"]))
    assert sc.solver.newton == {"linear": "cg-gamg"}
    with pytest.raises(scn.SceneError, match="must be one of direct, cg-gamg"):
        scn.validate(scn.load("ribbon-segment", ["model=3d", "solver.newton.linear=cg"]))


def test_scene_refuses_the_path_where_the_newton_cannot_take_it():
    from nemablend.solver import scene as scn

    with pytest.raises(scn.SceneError, match="lifted"):
        scn.load("ribbon-segment", ["solver.newton.linear=cg-gamg"])  # 2D P2: the lifted Hessian
    with pytest.raises(scn.SceneError, match="solver.symmetry"):
        scn.load("anticone", ["domain.symmetry=3", "solver.symmetry=3", "solver.newton.linear=cg-gamg"])
