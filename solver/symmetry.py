r"""Symmetry classes of a vector field on a D_n-invariant mesh: the basis of the invariant fields.

A state of the sheet y: S → R³ is D_n-symmetric when ``y(g x) = Q_g y(x)`` for every g of the dihedral
group D_n (rotations by 2πk/n about the z axis and the reflections y → −y composed with them), with
Q_g the same rotation or reflection acting on R³ (z fixed). On a D_n-invariant mesh (``domain.symmetry``)
a Lagrange space maps onto itself under the group, the discrete energy is invariant, and the invariant
fields form a linear subspace V_G. Its basis B (columns orthonormal in l²) is built here:

- orbits: the group permutes the nodes (matched by coordinates);
- at the orbit's representative p, the values allowed are the fixed space of its stabiliser
  G_p = {g : g p = p} (on a mirror line the component normal to the mirror vanishes; at the centre
  only z survives), spanned by an orthonormal basis {e_k};
- the column of (orbit, k) holds ``Q_g e_k / sqrt(|orbit|)`` at the node g p (independent of which g
  maps p there, since e_k is fixed by G_p).

A critical point of the energy restricted to V_G is a critical point of the full energy (the gradient
of an invariant energy at an invariant state is invariant, so its part orthogonal to V_G vanishes:
the principle of symmetric criticality). That is how states that are unstable on the full space — the
n-fold e-cones — are reached: a Newton in V_G minimises within the class, where they are minima, and
the index (negative eigenvalues) on the full space is counted afterwards.

The rigid motions inside V_G are the translation along z, and for C_n (no mirrors) the rotation about
z as well; ``drop_translation`` removes the z column of the orbit nearest the centre and, for C_n, the
azimuthal column of the innermost orbit off the axis (those values are then held at their start: a
statically determinate support, no reaction on a self-equilibrated sheet).

All ranks gather the owned node coordinates (a few MB at 10⁵ nodes); the basis is a distributed
PETSc AIJ matrix, rows as the field's vector, each column owned by the rank owning its representative.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from petsc4py import PETSc


class SymmetryError(ValueError):
    """The mesh or space is not invariant under the group asked for."""


def dihedral_matrices(n: int, reflections: bool = True) -> list[np.ndarray]:
    """The 3 × 3 matrices of D_n (``reflections``; else the rotations C_n) acting on R³, z fixed:
    rotations by 2πk/n, then the same composed with the mirror y → −y."""
    mats = []
    for mirror in ((False, True) if reflections else (False,)):
        for k in range(n):
            c, s = math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)
            Q = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            if mirror:
                Q = Q @ np.diag([1.0, -1.0, 1.0])
            mats.append(Q)
    return mats


@dataclasses.dataclass
class SymmetricBasis:
    """The basis of the D_n-invariant fields of a blocked (vector) Lagrange space.

    Attributes:
        B: PETSc matrix (rows: the field's dofs, columns: the class's), orthonormal columns.
        n, reflections: the group.
        perms: per group element, the permutation of the global nodes (``perms[g][i]`` = the node at g·x_i).
        mats: the 3 × 3 matrices Q_g.
        columns: number of columns (the dimension of the class, after ``drop_translation``).
        nodes: number of global nodes; orbits: number of orbits.
        held: the global node ids with a held value (the dropped columns' orbits), or empty.
    """

    B: PETSc.Mat
    n: int
    reflections: bool
    perms: list[np.ndarray]
    mats: list[np.ndarray]
    columns: int
    nodes: int
    orbits: int
    held: np.ndarray

    def destroy(self) -> None:
        self.B.destroy()

    def summary(self) -> dict:
        return {"group": f"{'D' if self.reflections else 'C'}_{self.n}", "order": len(self.mats),
                "class_dofs": self.columns, "orbits": self.orbits, "held_nodes": int(len(self.held))}


def _gathered_nodes(V, comm) -> tuple[np.ndarray, int, int, int]:
    """(coordinates of every global node in global order (N, 2), N, the first owned node, owned count)."""
    imap = V.dofmap.index_map
    nloc = imap.size_local
    start = imap.local_range[0]
    x = np.ascontiguousarray(V.tabulate_dof_coordinates()[:nloc, :2], dtype=float)
    gids = np.arange(start, start + nloc, dtype=np.int64)
    all_x = comm.allgather(x)
    all_g = comm.allgather(gids)
    N = imap.size_global
    X = np.empty((N, 2))
    X[np.concatenate(all_g)] = np.concatenate(all_x)
    return X, N, start, nloc


def dihedral_basis(V, n: int, reflections: bool = True, drop_translation: bool = True,
                   tol: float = 1e-8, mirror_sign: int = 1) -> SymmetricBasis:
    """The basis of the D_n- (or C_n-) invariant fields of the vector space ``V`` (3 components).

    ``mirror_sign = -1`` gives instead the fields that change sign under the reflections,
    ``u(g x) = χ(g) Q_g u(x)`` with χ = +1 on the rotations, −1 on the reflections (D_n's
    one-dimensional representation A₂): the class of the rotations about the axis — the rigid one
    (exact null) and that of the reference about the defect (null in the continuum) — in which no
    translation lies (``drop_translation`` is ignored).

    Args:
        V: a blocked Lagrange space with 3 components on a 2D mesh of the (x, y) plane.
        n: the order of the rotations (n ≥ 2).
        reflections: D_n (True) or C_n (False; a chiral director, e.g. a spiral, keeps only rotations).
        drop_translation: remove the z column of the orbit nearest the centre (the class's one rigid
            motion; see the module doc).
        tol: coordinate match tolerance, relative to the mesh's extent.

    Raises:
        SymmetryError: a node has no image under the group (the mesh is not invariant).
    """
    from scipy.spatial import cKDTree

    comm = V.mesh.comm
    bs = V.dofmap.index_map_bs
    if bs != 3:
        raise SymmetryError(f"the symmetric basis is built for a 3-component field (block size {bs})")
    X, N, start, nloc = _gathered_nodes(V, comm)
    scale = max(float(np.abs(X).max(initial=0.0)), 1e-300)
    tree = cKDTree(X)
    mats = dihedral_matrices(n, reflections)
    perms = []
    for Q in mats:
        dist, idx = tree.query(X @ Q[:2, :2].T)
        if dist.max(initial=0.0) > tol * scale:
            bad = int(np.argmax(dist))
            raise SymmetryError(f"the mesh is not invariant under {'D' if reflections else 'C'}_{n}: the node at "
                                f"({X[bad, 0]:.6g}, {X[bad, 1]:.6g}) has no image (nearest {dist[bad]:.3g} away)")
        perms.append(idx.astype(np.int64))
    chi = [1.0] * n + [float(mirror_sign)] * (len(mats) - n)  # the character (rotations first)
    if mirror_sign not in (1, -1) or (mirror_sign == -1 and not reflections):
        raise SymmetryError(f"mirror_sign {mirror_sign}: +1, or -1 with the reflections")
    drop_translation = drop_translation and mirror_sign == 1
    P = np.stack(perms)  # (|G|, N)
    rep = P.min(axis=0)  # the orbit's representative: its smallest node id
    reps = np.unique(rep)
    # fixed space of each representative's stabiliser under χ(g) Q_g: in the plane (the mean of the
    # stabiliser's χ-weighted 2 × 2 blocks is the orthogonal projector onto it) and z (kept if every
    # stabiliser element has χ = 1)
    basis_of: dict[int, list[np.ndarray]] = {}
    for p in reps:
        stab = [(c, Q) for c, Q, perm in zip(chi, mats, perms) if perm[p] == p]
        Pi = sum(c * Q[:2, :2] for c, Q in stab) / len(stab)
        w, v = np.linalg.eigh(0.5 * (Pi + Pi.T))
        vecs = [np.array([v[0, k], v[1, k], 0.0]) for k in range(2) if w[k] > 0.5]
        basis_of[int(p)] = vecs + ([np.array([0.0, 0.0, 1.0])] if all(c > 0 for c, _ in stab) else [])
    held = np.zeros(0, dtype=np.int64)
    drop = None
    radius = np.hypot(X[reps, 0], X[reps, 1])
    if drop_translation:
        drop = int(reps[np.argmin(radius)])
        held = np.flatnonzero(rep == drop)
        if not reflections:  # C_n holds the rigid rotation about z too: the innermost off-axis orbit keeps
            # its radial component only (its azimuthal one held: no moment on a self-equilibrated sheet)
            off = radius > 1e-12 * scale
            q = int(reps[off][np.argmin(radius[off])])
            e_r = np.array([X[q, 0], X[q, 1], 0.0]) / math.hypot(X[q, 0], X[q, 1])
            basis_of[q] = [e_r] + [e for e in basis_of[q] if e[2] == 1.0]
            held = np.union1d(held, np.flatnonzero(rep == q))
    # columns: in order of the representatives (global ids, so owners' ranges are contiguous)
    col_start, ncols = {}, 0
    for p in reps:
        col_start[int(p)] = ncols
        ncols += len(basis_of[int(p)]) - (1 if int(p) == drop else 0)
    owners = np.searchsorted(np.array(comm.allgather(start + nloc)), reps, side="right")
    local_cols = sum(len(basis_of[int(p)]) - (1 if int(p) == drop else 0) for p, o in zip(reps, owners) if o == comm.rank)
    B = PETSc.Mat().createAIJ(((nloc * bs, N * bs), (local_cols, ncols)), nnz=(3, 3), comm=comm)
    B.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
    orbit_size = np.bincount(rep, minlength=N)
    for i in range(start, start + nloc):
        p = int(rep[i])
        g = int(np.flatnonzero(P[:, p] == i)[0])
        vecs = basis_of[p][:-1] if p == drop else basis_of[p]
        w = chi[g] / math.sqrt(orbit_size[p])
        for k, e in enumerate(vecs):
            val = mats[g] @ e * w
            for c in range(3):
                if abs(val[c]) > 1e-15:
                    B.setValue(i * bs + c, col_start[p] + k, val[c])
    B.assemble()
    return SymmetricBasis(B=B, n=n, reflections=reflections, perms=perms, mats=mats, columns=ncols, nodes=N,
                          orbits=len(reps), held=held)


def _gathered_values(u, basis: SymmetricBasis) -> tuple[np.ndarray, np.ndarray]:
    """(every node's value (N, 3) in global order, the owned nodes' global ids) of a 3-component Function."""
    comm = u.function_space.mesh.comm
    imap = u.function_space.dofmap.index_map
    nloc = imap.size_local
    gids = np.arange(imap.local_range[0], imap.local_range[0] + nloc)
    U = np.empty((basis.nodes, 3))
    U[np.concatenate(comm.allgather(gids))] = np.concatenate(comm.allgather(u.x.array[: 3 * nloc].reshape(-1, 3)))
    return U, gids


def symmetry_defect(u, basis: SymmetricBasis) -> float:
    """``max_g max_i |u(g x_i) − Q_g u(x_i)|`` of a 3-component Function (0 for an invariant field)."""
    U, _ = _gathered_values(u, basis)
    return float(max(np.abs(U[perm] - U @ Q.T).max(initial=0.0) for Q, perm in zip(basis.mats, basis.perms)))


def symmetrise(u, basis: SymmetricBasis) -> None:
    """``u ← (1/|G|) Σ_g Q_g⁻¹ u(g ·)`` in place (the group average: the orthogonal projection onto the
    invariant fields, computed from the node permutations, independently of ``basis.B``)."""
    U, gids = _gathered_values(u, basis)
    avg = sum(U[perm] @ Q for Q, perm in zip(basis.mats, basis.perms)) / len(basis.mats)  # rows: Q⁻¹ u = Qᵀ u
    u.x.array[: 3 * len(gids)] = avg[gids].ravel()
    u.x.scatter_forward()


__all__ = ["SymmetryError", "SymmetricBasis", "dihedral_basis", "dihedral_matrices", "symmetry_defect", "symmetrise"]
