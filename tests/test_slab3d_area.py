"""The 3D slab with an area-preserving mid-surface (solver/slab3d_area.py, forms/slab_area.py).

Independent references:
- the mid-surface defect form against numpy: for an affine u = (A − I)X the assembled ∫_mid g dS is
  (det(A₂ᵀA₂) − 1)|S| with A₂ the first two columns of A (any h: they carry no 1/h);
- the constrained free body with a uniform director (closed form, docs/slab3d_area.md): det C_mid = 1
  and det F = 1 give thickness stretch 1 and in-plane stretches ρ^{1/4}, ρ^{−1/4} (ρ = (1+s)/(1+s₀)),
  energy density f₁/2 with f₁ = ``min_stretching_density(AREA_PRESERVING)`` (the paper's), pressure λ = 2,
  mid-surface tension μ = ρ^{−1/2} − 1. The lateral faces of that state are not traction-free (the bulk
  carries an in-plane stress that only the mid-surface balances), so the slab relaxes in an edge layer
  of width ~h: its energy lies strictly between the free body's h f₁_free|S| (the constraint can only
  raise the energy) and the homogeneous h f₁_paper|S|; the interior is the closed-form state.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from nemablend import meshes
from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS, min_stretching_density
from nemablend import compat
from nemablend.solver.mpiutils import assemble_scalar
from nemablend.solver.slab3d import SlabError
from nemablend.solver.slab3d_area import AreaSlabOptions, AreaSlabProblem

S0, S, THETA = 0.5, 1.0, 0.3


def _slab(size=0.25, layers=2, comm=MPI.COMM_WORLD):
    return meshes.slab_3d(meshes.rectangle_triangulation(1.0, 1.0, size, comm=comm), layers=layers, h=1.0, comm=comm)


def _grad_at(prob, X, h, e=1e-4):
    """F at the scaled point X by central differences of u (X inside one cell for every offset)."""
    pts = [X + d for d in (np.array([e, 0, 0]), np.array([-e, 0, 0]), np.array([0, e, 0]), np.array([0, -e, 0]),
                           np.array([0, 0, e]), np.array([0, 0, -e]))]
    U = prob.eval(prob.u, np.array(pts))
    return np.eye(3) + np.column_stack([(U[0] - U[1]) / (2 * e), (U[2] - U[3]) / (2 * e), (U[4] - U[5]) / (2 * e * h)])


def test_midsurface_defect_of_an_affine_map_matches_numpy():
    md = _slab(size=0.5)
    prob = AreaSlabProblem(md, THETA, AreaSlabOptions(h=0.03, degree=2, verbose=False, perturbation=0.0,
                                                          prefix="aff_"))
    A = np.array([[1.1, 0.2, 0.05], [-0.1, 0.9, 0.3], [0.25, -0.15, 1.2]])
    h = 0.03
    prob.u.interpolate(lambda x: ((A - np.eye(3)) @ np.vstack([x[0], x[1], h * x[2]])))
    got = assemble_scalar(compat.form(prob.g_mid * prob.dS_mid), prob.comm)
    A2 = A[:, :2]
    assert abs(got - (np.linalg.det(A2.T @ A2) - 1.0) * 1.0) < 1e-12
    r = prob.mid_residual()
    assert abs(r["area_ratio"] - np.sqrt(np.linalg.det(A2.T @ A2))) < 1e-12
    prob.destroy()


def test_odd_layers_and_bad_options_are_named():
    with pytest.raises(SlabError, match="even number of layers"):
        AreaSlabProblem(_slab(size=1.0, layers=1), THETA, AreaSlabOptions(degree=2, verbose=False, prefix="odd_"))
    with pytest.raises(SlabError, match="kappa_mid"):
        AreaSlabOptions(kappa_mid=0.0).validate()
    with pytest.raises(SlabError, match="mid_quadrature"):
        AreaSlabOptions(mid_quadrature=0).validate()


def _patch(comm, prefix):
    """P2 (cheap; every number below was measured with P2 on size 0.25 and checked against P3)."""
    h = 0.1
    prob = AreaSlabProblem(_slab(comm=comm), THETA, AreaSlabOptions(s0=S0, s=S, h=h, degree=2, quadrature=2, verbose=False,
                                                                      prefix=prefix))
    prob.start_flat()
    steps = prob.continuation_s(S, step=0.25)
    return prob, steps


@pytest.mark.mpi
def test_patch_uniform_director_constrained_free_body():
    h = 0.1
    prob, steps = _patch(MPI.COMM_WORLD, "apatch_")
    assert steps[-1].stable and steps[-1].negative_eigenvalues == 0
    rho = (1 + S) / (1 + S0)
    f1p = float(min_stretching_density(S0, S, AREA_PRESERVING))
    f1f = float(min_stretching_density(S0, S, FREE_THICKNESS))
    assert abs(f1p - (2 + 4 * rho ** -0.5)) < 1e-12  # the closed form of the module doc is the paper's f1
    # both discrete constraints to the AL tolerance; the mid-surface keeps its area
    r = prob.mid_residual()
    assert r["facet_mean_max"] <= 1e-10 and prob.constraint_residual()["centroid_max"] <= 1e-10
    assert abs(r["area_ratio"] - 1.0) < 1e-8
    # energy strictly between the free body and the homogeneous constrained state (|S| = 1); the
    # measured gaps are 7.7e-4 and 5.0e-4, so these are not round-off statements
    E = prob.energies()["total"]
    assert h * f1f + 3e-4 < E < h * f1p - 2e-4, (h * f1f, E, h * f1p)
    # the edge layer is O(h^2) per edge length: (E - h f1p)/h^2 = -0.0500 here (P2, size 0.25, h = 0.1); -0.0530
    # (P2, 0.125), -0.0468 (P3, 0.25) and -0.0505 (P3, 0.125, h = 0.05): other meshes and h, the same coefficient
    assert -0.06 < (E - h * f1p) / h ** 2 < -0.04
    # interior (centre, off the mid-plane): the closed-form stretches, thickness stretch 1 (the free body's is
    # rho^{-1/6} = 0.953), largest stretch along m. Tolerance 1e-2: the edge layer acts on the mid-surface as an
    # edge line tension O(h^2), which strains the whole membrane by O(h/L); measured 2-5e-3 at h = 0.1 on
    # sizes 0.25 and 0.125 alike (not a mesh error), and the same for the multiplier (7 %)
    m = np.array([np.cos(THETA), np.sin(THETA), 0.0])
    for z in (0.5, -0.5):
        F = _grad_at(prob, np.array([0.5 + 1e-3, 0.5 + 2e-3, z]), h)
        sv = np.linalg.svd(F, compute_uv=False)
        assert np.abs(sv / np.array([rho ** 0.25, 1.0, rho ** -0.25]) - 1).max() < 1e-2, (z, sv)
        assert abs(np.linalg.norm(F[:, 2]) - 1.0) < 1e-2
        w, V = np.linalg.eigh(F.T @ F)
        assert abs(abs(V[:, -1] @ m) - 1) < 1e-3
    # multipliers: the mid-surface tension is rho^{-1/2} - 1 = -0.134 in the interior (edge cells relax to ~0)
    n = prob.Q.dofmap.index_map.size_local
    mu = prob.mu.x.array[:n][prob._on_mid]
    mu_min = prob.comm.allreduce(float(mu.min()) if len(mu) else np.inf, op=MPI.MIN)
    assert abs(mu_min / (rho ** -0.5 - 1) - 1) < 0.1
    assert prob.reactions() < prob.newton.opts.atol  # the 3-2-1 support carries no load
    if prob.comm.size > 1:  # the same problem on one rank (COMM_SELF on every rank): same energy
        ref, _ = _patch(MPI.COMM_SELF, f"apatch_self{prob.comm.rank}_")
        assert abs(ref.energies()["total"] - E) < 1e-8 * E
        ref.destroy()
    prob.destroy()



@pytest.mark.mpi
def test_mirror_flat_state_of_the_area_slab_is_the_constrained_patch():
    """:meth:`SlabProblem.flat_state` (inherited) with ``mirror=True`` calls the subclass's ``solve`` with the
    base class's keywords: on the uniform-director patch (flat at every s) the mirror-subspace solve from the
    reference, jumped to s directly, must be the constrained free body of the patch test, within the same
    closed-form bounds, and certified on the full space (the full residual is checked inside flat_state)."""
    from nemablend.solver.problem import Problem, last_solve

    h = 0.1
    prob = AreaSlabProblem(_slab(), THETA, AreaSlabOptions(s0=S0, s=S, h=h, degree=2, quadrature=2, verbose=False,
                                                             perturbation=0.0, prefix="amirror_"))
    assert isinstance(prob, Problem)
    prob.start_flat()
    prob.s.value = S
    st = prob.flat_state(h, label="mirror", mirror=True)
    assert st["mirror_subspace"] and st["negative_eigenvalues_mirror"] == 0
    assert st["stable"] and st["negative_eigenvalues"] == 0
    E = prob.energies()["total"]
    assert E == st["energy"]
    f1p = float(min_stretching_density(S0, S, AREA_PRESERVING))
    f1f = float(min_stretching_density(S0, S, FREE_THICKNESS))
    assert h * f1f + 3e-4 < E < h * f1p - 2e-4, (h * f1f, E, h * f1p)
    assert -0.06 < (E - h * f1p) / h ** 2 < -0.04
    loops = last_solve(prob.history)
    assert loops and all(r["label"] == "mirror" for r in loops) and loops[-1]["energy"] == E
    assert loops[-1]["mid_constraint"] <= prob.opts.al_tol and loops[-1]["constraint"] <= prob.opts.al_tol
    prob.destroy()

def test_scene_model_3d_area_is_the_constrained_patch(tmp_path):
    """``model = "3d-area"`` through the one solve path: the same patch (rectangle 1 × 1, uniform
    director θ = 0.3, P2, q = 2, size 0.25, 2 layers, h = 0.1, flat start, steps of 0.25) must land
    between the same closed-form bounds with the edge coefficient of docs/slab3d_area.md, and its
    summary must report both constraints; odd layers and a non-flat start are refused before any mesh."""
    import json

    from nemablend.solver import scene as scn
    from nemablend.solver.run import solve

    h = 0.1
    sets = ["model=3d-area", f"h={h}", f"s0={S0}", f"s={S}", "domain.kind=rectangle", "domain.length=1.0",
            "domain.width=1.0", "domain.size=0.25", "director.kind=uniform", f"director.angle_deg={np.degrees(THETA)}",
            "discretisation.degree=2", "discretisation.quadrature=2", "discretisation.layers=2",
            "continuation.step=0.25", "output.fields=false", "output.png=false"]
    res = solve(scn.load("graded-strip", sets), tmp_path / "run")
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["model"] == "3d-area" and s["converged"] and s["stable"] and s["negative_eigenvalues"] == 0
    E = res.summary["energy"]["total"]
    f1p = float(min_stretching_density(S0, S, AREA_PRESERVING))
    f1f = float(min_stretching_density(S0, S, FREE_THICKNESS))
    assert h * f1f + 3e-4 < E < h * f1p - 2e-4, (h * f1f, E, h * f1p)
    assert -0.06 < (E - h * f1p) / h ** 2 < -0.04  # -0.0500 directly (docs/slab3d_area.md), -0.05004 here
    mid = s["mid_constraint"]
    assert mid["facet_mean_max"] <= 1e-10 and abs(mid["area_ratio"] - 1.0) < 1e-8
    assert s["constraint_residual"]["max"] <= 1e-10
    for bad, key in ((["discretisation.layers=1"], "discretisation.layers"), (["start.kind=sphere"], "start.kind")):
        with pytest.raises(scn.SceneError, match=key):
            scn.load("graded-strip", sets + bad)
