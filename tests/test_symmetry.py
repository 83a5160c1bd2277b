"""Solving within a symmetry class (``solver/symmetry.py``, scene key ``solver.symmetry``).

The claims tested:

- the basis spans exactly the D_n-invariant fields: an analytic invariant field (a radial field plus
  cos(nθ) and r² out of plane) is reproduced by B Bᵀ to round-off, and fields of other symmetry
  (sin(nθ), cos((n−1)θ) out of plane, a rigid translation in the plane) have Bᵀu = 0 to round-off —
  on the nodes, because each orbit's values of those fields sum to zero; B's columns are orthonormal;
  the group average (:func:`symmetrise`, built from the node permutations alone) equals B Bᵀ;
- the n-fold e-cones of the anticone: the class Newton reaches them (a few iterations from the
  isometric e-cone), the full-space residual is at the class's tolerance (symmetric criticality), the
  fitted fold count is n (``forms.defects.econe_measure``, independent of the solve) and the index on
  the full space is the literature's 2(n − 2) unstable modes of an n-fold e-cone (docs/theory.md).
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from nemablend.solver import scene as scn

ANTI = ["model=2d-blended-free", "domain.size=0.2", "start.kind=econe", "start.perturbation=0", "solver.verbose=false",
        "output.fields=false", "output.png=false"]


def _space(n: int, symmetric: bool = True):
    from nemablend import compat
    from nemablend.solver import run

    sc = run.resolve(scn.load("anticone", ["domain.size=0.25"] + ([f"domain.symmetry={n}"] if symmetric else [])))
    msh, _ = run.mesh_2d(sc, MPI.COMM_WORLD)
    return compat.function_space(msh, "Lagrange", 2, (3,))


def _field(V, f):
    import dolfinx

    u = dolfinx.fem.Function(V)
    u.interpolate(lambda x: f(np.hypot(x[0], x[1]), np.arctan2(x[1], x[0]), x))
    return u


@pytest.mark.mpi
@pytest.mark.parametrize("n", [3, 4])
def test_basis_spans_exactly_the_invariant_fields(n):
    from nemablend import compat
    from nemablend.solver.symmetry import dihedral_basis, symmetrise

    V = _space(n)
    basis = dihedral_basis(V, n, drop_translation=False)
    B = basis.B
    BtB = B.transposeMatMult(B)
    eye = BtB.duplicate()
    eye.zeroEntries()
    eye.shift(1.0)
    BtB.axpy(-1.0, eye)
    assert BtB.norm() < 1e-12
    invariant = _field(V, lambda r, t, x: np.vstack([r * (1 + r) * np.cos(t), r * (1 + r) * np.sin(t),
                                                     0.3 * np.cos(n * t) * r + r ** 2]))
    others = [lambda r, t, x: np.vstack([0 * r, 0 * r, np.sin(n * t) * r]),
              lambda r, t, x: np.vstack([0 * r, 0 * r, np.cos((n - 1) * t) * r]),
              lambda r, t, x: np.vstack([1 + 0 * r, 0 * r, 0 * r])]
    u, c = compat.petsc_vec(invariant), B.createVecRight()
    B.multTranspose(u, c)
    Pu = u.duplicate()
    B.mult(c, Pu)
    Pu.axpy(-1.0, u)
    assert Pu.norm() < 1e-12 * u.norm()
    for f in others:
        w = compat.petsc_vec(_field(V, f))
        B.multTranspose(w, c)
        assert c.norm() < 1e-12 * w.norm()
    # the group average of a generic field is the basis projection (two independent constructions)
    g = _field(V, lambda r, t, x: np.vstack([x[0] + np.sin(3 * x[0] + 1) * x[1], x[1] + x[0] * np.cos(2 * x[1]),
                                             1 + x[0] ** 2 + x[0] ** 3 + x[1]]))
    B.multTranspose(compat.petsc_vec(g), c)
    B.mult(c, Pu)
    symmetrise(g, basis)
    assert Pu.norm() > 0.1 * compat.petsc_vec(g).norm() > 0  # a field with an invariant part
    Pu.axpy(-1.0, compat.petsc_vec(g))
    assert Pu.norm() < 1e-12 * compat.petsc_vec(g).norm()
    # dropping the class's one rigid motion (the z of the innermost orbit) removes one column
    # the fields odd under the mirrors (D_n's A2: the rotations about the axis) are a class of their own:
    # an azimuthal field with sin(nθ) out of plane is in it, the invariant field above is orthogonal to it
    a2 = dihedral_basis(V, n, mirror_sign=-1)
    odd = compat.petsc_vec(_field(V, lambda r, t, x: np.vstack([-r * (1 + r) * np.sin(t), r * (1 + r) * np.cos(t),
                                                                 r * np.sin(n * t)])))
    c2 = a2.B.createVecRight()
    a2.B.multTranspose(odd, c2)
    Po = odd.duplicate()
    a2.B.mult(c2, Po)
    Po.axpy(-1.0, odd)
    assert Po.norm() < 1e-12 * odd.norm()
    a2.B.multTranspose(u, c2)
    assert c2.norm() < 1e-12 * u.norm()
    a2.destroy()
    held = dihedral_basis(V, n)
    assert held.columns == basis.columns - 1 and len(held.held) >= 1
    for obj in (basis, held):
        obj.destroy()


def test_a_mesh_without_the_symmetry_is_refused():
    from nemablend.solver.symmetry import SymmetryError, dihedral_basis

    with pytest.raises(SymmetryError, match="not invariant under D_3"):
        dihedral_basis(_space(3, symmetric=False), 3)


@pytest.mark.mpi
@pytest.mark.parametrize("n", [2, 3, 4])
def test_nfold_econe_index_is_the_literature_count(n):
    from nemablend.solver.run import solve

    s = solve(scn.load("anticone", ANTI + [f"domain.symmetry={n}", f"start.folds={n}", f"solver.symmetry={n}"])).summary
    assert s["converged"], s["failure"]
    sym = s["symmetry_class"]
    assert sym["group"] == f"D_{n}" and sym["class_stable"] is True
    # symmetric criticality: the state is a critical point of the full energy, not only of the class
    assert sym["full_residual"] < 1e-9 and sym["symmetry_defect"] < 1e-12 and sym["ladder_consistent"] is True
    assert s["reference"]["econe"]["n_folds"] == n
    assert sym["index"] == 2 * (n - 2), sym["inertia_ladder"]
    # the summary's certificate is the discrete Hessian's: every negative eigenvalue, the reference
    # rotation's included when this mesh makes it negative (measured: n = 2 has one, -1e-5 < λ < -1e-6)
    assert sym["negative_eigenvalues"] in (sym["index"], sym["index"] + 1)
    # the extra one is a rotation: the class of the fields odd under the mirrors holds it
    assert sym["negative_eigenvalues"] - sym["rotation_class_negative_eigenvalues"] == sym["index"]
    assert s["stable"] is (sym["negative_eigenvalues"] == 0)
    assert s["newton_iterations"]["total"] <= 20


def test_symmetry_key_needs_its_mesh():
    with pytest.raises(scn.SceneError, match="solver.symmetry") as err:
        scn.load("anticone", ["domain.symmetry=4", "solver.symmetry=3"])
    assert "domain.symmetry = 3" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(scn.SceneError, match="solver.symmetry"):
        scn.load("ribbon", ["solver.symmetry=2"])
    with pytest.raises(scn.SceneError, match="trust_region"):
        scn.load("anticone", ["domain.symmetry=3", "solver.symmetry=3", "solver.newton.trust_region=true"])


@pytest.mark.mpi
def test_spiral_branch_in_its_rotation_class():
    """A spiral past its flat angle (α = 75°: an excess angle) is chiral, so its class is C_3 (rotations
    only). Its 3-fold e-cone has the anticone's count, 2(n − 2) = 2: the folds follow from the metric's
    angles, the same for every α with the same excess (docs/theory.md)."""
    from nemablend.solver.run import solve

    s = solve(scn.load("spiral", ANTI + ["director.alpha_deg=75", "domain.symmetry=3", "start.folds=3",
                                         "solver.symmetry=3"])).summary
    assert s["converged"], s["failure"]
    sym = s["symmetry_class"]
    assert sym["group"] == "C_3" and sym["class_stable"] is True and sym["ladder_consistent"] is True
    assert sym["full_residual"] < 1e-9 and sym["symmetry_defect"] < 1e-12
    assert s["reference"]["econe"]["n_folds"] == 3 and sym["index"] == 2
    assert sym["rotation_class_negative_eigenvalues"] is None  # no mirrors: no class odd under them


@pytest.mark.mpi
@pytest.mark.parametrize("reflections", [True, False])
def test_the_class_rigid_motions_are_held(reflections):
    """The class's rigid motions — the z translation, and for C_n the rotation about z (invariant under
    rotations, odd under mirrors) — lie in the full class and not in the held basis, whose Hessian is
    then regular (a 2-rank C_3 solve flagged the rotation as a null pivot before it was held)."""
    from nemablend import compat
    from nemablend.solver.symmetry import dihedral_basis

    V = _space(3)
    motions = {"translation": lambda r, t, x: np.vstack([0 * r, 0 * r, 1 + 0 * r]),
               "rotation": lambda r, t, x: np.vstack([-x[1], x[0], 0 * r])}
    full, held = dihedral_basis(V, 3, reflections, drop_translation=False), dihedral_basis(V, 3, reflections)
    for name, f in motions.items():
        w = compat.petsc_vec(_field(V, f))
        inside = {}
        for key, b in (("full", full), ("held", held)):
            c, Pw = b.B.createVecRight(), w.duplicate()
            b.B.multTranspose(w, c)
            b.B.mult(c, Pw)
            Pw.axpy(-1.0, w)
            inside[key] = Pw.norm() < 1e-12 * w.norm()
        in_class = name == "translation" or not reflections
        assert inside == {"full": in_class, "held": False}, (name, inside)
    assert full.columns - held.columns == (1 if reflections else 2)
    full.destroy()
    held.destroy()
