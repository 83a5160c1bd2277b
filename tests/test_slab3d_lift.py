"""Lifting a 2D sheet solution into the 3D slab (``SlabProblem.start_from_sheet``, start ``lift2d``).

References (independent of the code under test):
- cross-mesh evaluation: a quadratic field is represented exactly by P2, so its values at the slab's
  nodes (another mesh, another partition under mpirun) equal the closed form to round-off;
- the lift of an affine in-plane stretch y = diag(a, b)·x uses the free-thickness thickness stretch
  1/J (J = ab the area stretch), so the lifted F = diag(a, b, 1/(ab)) is isochoric: det F = 1 at every
  centroid to round-off (the slab's own constraint, evaluated by its own kernel);
- the lift2d start and the analytic sphere start reach the same certified local minimum (the 2D solve
  only changes the path): energies agree to the AL/Newton tolerance, 1e-8 relative (measured 1e-15).
"""
from __future__ import annotations

import dolfinx
import numpy as np
import pytest
from mpi4py import MPI

from nemablend import meshes
from nemablend import compat
from nemablend.solver.slab3d import SlabError, SlabOptions, SlabProblem, eval_on_other_mesh


def _quadratic(x):
    return np.vstack([x[0] ** 2, x[0] * x[1], x[1] ** 2 + 1.0])


@pytest.mark.mpi
def test_cross_mesh_evaluation_and_isochoric_lift_of_an_affine_sheet():
    comm = MPI.COMM_WORLD
    md2 = meshes.rectangle_2d(1.0, 1.0, size=0.25, comm=comm)
    V2 = compat.function_space(md2.mesh, "Lagrange", 2, (3,))
    q = dolfinx.fem.Function(V2, name="quadratic")
    q.interpolate(_quadratic)
    md3 = meshes.slab_3d(meshes.rectangle_triangulation(1.0, 1.0, 0.2, comm=comm), layers=1, h=1.0, comm=comm)
    prob = SlabProblem(md3, 0.3, SlabOptions(h=0.05, verbose=False, prefix="lifttest_"))
    X = prob.V.tabulate_dof_coordinates()
    X = np.column_stack([X[:, 0], X[:, 1], 0 * X[:, 0]])
    vals = eval_on_other_mesh(q, X, comm)
    assert np.abs(vals - _quadratic(X.T).T).max() < 1e-12
    # round-off outside the source mesh (1e-13 beyond its edge; dolfinx finds ≤ 1e-15 itself, P3 nodes of a
    # long slab were measured 2e-15 outside): clipped and evaluated;
    # a point really outside (1e-3) is an error that names it
    edge = np.array([[1.0 + 1e-13, 0.5, 0.0], [0.5, -1e-13, 0.0]]) if comm.rank == 0 else np.zeros((0, 3))
    vals = eval_on_other_mesh(q, edge, comm)
    if comm.rank == 0:
        assert np.abs(vals - _quadratic(np.clip(edge, 0, 1).T).T).max() < 1e-12
    with pytest.raises(SlabError, match="outside the mesh"):
        eval_on_other_mesh(q, np.array([[1.001, 0.5, 0.0]]) if comm.rank == 0 else np.zeros((0, 3)), comm)
    a, b = 1.2, 0.9
    q.interpolate(lambda x: np.vstack([a * x[0], b * x[1], 0 * x[0]]))
    info = prob.start_from_sheet(q)
    assert abs(info["J_min"] - a * b) < 1e-12 and abs(info["J_max"] - a * b) < 1e-12
    Jc = prob.centroid_J()
    n = prob.Q.dofmap.index_map.size_local
    # round-off only: the P3 default's cell mean of J sums 14 quadrature points of F with ∂ζ/h = 20·∂ζ
    # (measured 4.5e-12; P2's centroid value 1e-13)
    assert comm.allreduce(float(np.abs(Jc[:n] - 1).max()), op=MPI.MAX) < 2e-11
    prob.destroy()


def test_lift2d_start_reaches_the_sphere_start_state():
    """The scene path's two 3D ribbon starts on a 2 × 1 segment (P2, size 0.2, h = 0.01)."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    out = {}
    for start in ("sphere", "lift2d"):
        # P2: the cheap discretisation is enough to show the two starts reach one state (the P3 default's
        # lift2d path is exercised by tests/test_slab3d_ribbon.py)
        sc = scn.load("ribbon-segment", ["model=3d", "h=0.01", "domain.length=2.0", "domain.size=0.2",
                                         "discretisation.degree=2", f"start.kind={start}", "solver.verbose=false",
                                         "output.fields=false", "output.png=false"])
        s = run.solve(sc).summary
        assert s["converged"] and s["stable"] and s["negative_eigenvalues"] == 0, start
        out[start] = s
    Es, El = out["sphere"]["energy"]["total"], out["lift2d"]["energy"]["total"]
    Rs, Rl = out["sphere"]["midsurface"]["sphere_radius"], out["lift2d"]["midsurface"]["sphere_radius"]
    assert abs(El - Es) < 1e-8 * Es, (El, Es)
    assert abs(Rl - Rs) < 1e-5 * Rs, (Rl, Rs)
    sheet = out["lift2d"]["start_sheet2d"]
    assert sheet["stable"] and sheet["model"] == "2d-blended-free"
