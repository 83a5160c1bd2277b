"""The starts of the 3D slab (a part of :class:`solver.slab3d.SlabProblem`): the seeded perturbation,
the flat start, lifts of a mid-surface (the analytic sphere zone, a 2D sheet's solution) through the
thickness, and the rigid placement of a start onto the 3-2-1 support. ``eval_on_other_mesh`` evaluates
a field of another mesh (a 2D sheet) at the slab's nodes.
"""
from __future__ import annotations

from typing import Callable

import dolfinx
import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from nemablend import compat
from nemablend.forms.energies import free_thickness_stretches, rho
from nemablend.solver.mpiutils import allmax, allmin
from nemablend.solver.problem import perturbation


def eval_on_other_mesh(f: dolfinx.fem.Function, points: np.ndarray, comm) -> np.ndarray:
    """Values of ``f`` at ``points`` (this rank's own M×3 list; each rank may ask different points).

    ``f`` may live on another mesh with another partition (e.g. a 2D sheet solution queried at the
    nodes of a slab): the points of all ranks are gathered, every rank evaluates those in its owned
    cells (``compat.eval_points``), and a sum-reduction over ranks (averaging points found by
    several ranks, on partition boundaries) returns each rank its own rows. Collective; the same
    on dolfinx 0.5 and 0.9 (dolfinx ≥ 0.8's ``interpolate_nonmatching`` needs meshes of the same
    dimension, which a 2D sheet and its 3D slab are not). A point found nowhere but within 1e-10 of the
    bounding box of f's mesh (round-off at a boundary, measured: ζ = −1.0000000000000002 on P3 nodes) is
    clipped to the box and evaluated there. Raises if a point lies outside f's mesh.
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    counts = comm.allgather(len(pts))
    allpts = np.concatenate(comm.allgather(pts)) if sum(counts) else np.zeros((0, 3))
    loc = compat.eval_points(f, allpts)
    found = ~np.isnan(loc[:, 0])
    val = np.where(found[:, None], loc, 0.0)
    tot = np.zeros_like(val)
    cnt = np.zeros(len(found))
    comm.Allreduce(val, tot)
    comm.Allreduce(found.astype(np.float64), cnt)
    miss = cnt == 0
    if np.any(miss):  # round-off outside the source mesh (a P3 node at ζ = −1 − 2e-16): clip to its box, retry
        xg = f.function_space.mesh.geometry.x
        lo = np.array([comm.allreduce(float(xg[:, i].min()) if len(xg) else np.inf, op=MPI.MIN) for i in range(3)])
        hi = np.array([comm.allreduce(float(xg[:, i].max()) if len(xg) else -np.inf, op=MPI.MAX) for i in range(3)])
        tol = 1e-10 * max(float(np.max(hi - lo)), 1.0)
        q = allpts[miss]
        near = np.all((q >= lo - tol) & (q <= hi + tol), axis=1)
        loc2 = compat.eval_points(f, np.clip(q, lo, hi))
        ok2 = ~np.isnan(loc2[:, 0]) & near
        val2, cnt2 = np.where(ok2[:, None], loc2, 0.0), ok2.astype(np.float64)
        tot2, c2 = np.zeros_like(val2), np.zeros(len(q))
        comm.Allreduce(val2, tot2)
        comm.Allreduce(cnt2, c2)
        tot[miss], cnt[miss] = tot2, c2
    if np.any(cnt == 0):
        bad = allpts[np.argmax(cnt == 0)]
        from nemablend.solver.slab3d import SlabError

        raise SlabError(f"{int((cnt == 0).sum())} points lie outside the mesh of {f.name!r} (first: {bad.tolist()})")
    out = tot / cnt[:, None]
    off = int(sum(counts[:comm.rank]))
    return out[off:off + len(pts)]


class SlabStarts:
    """The starts of :class:`solver.slab3d.SlabProblem` (a mixin: it uses the slab's spaces, options and supports)."""

    def perturbation_field(self) -> Callable[[np.ndarray], np.ndarray]:
        """The seeded perturbation u₃ = ε·min(ext)·(D + S/10) (:func:`solver.problem.perturbation`: the
        dome through the centre of S with a tenth of the seeded series) for ``Function.interpolate``."""
        o = self.opts
        if self.comm.rank == 0:
            p = self.md.tri.points
            lo, hi = p.min(axis=0), p.max(axis=0)
        else:
            lo = hi = None
        lo, hi = self.comm.bcast((lo, hi), root=0)
        bbox, amp = (lo[0], hi[0], lo[1], hi[1]), o.perturbation * float(min(hi - lo))

        def w(x):
            return np.vstack([0 * x[0], 0 * x[0], perturbation(x, amp, o.seed, bbox, dome=1.0, series=0.1)])

        return w

    def perturb(self) -> None:
        """Add ε·w to u (then rigidly re-satisfy the supports; w vanishes nowhere in particular)."""
        if self.opts.perturbation == 0:
            return
        V = self.V
        du = dolfinx.fem.Function(V)
        du.interpolate(self.perturbation_field())
        self.u.x.array[:] += du.x.array
        self.u.x.scatter_forward()
        self._rigid_normalise()

    def start_flat(self) -> None:
        """u = ε·w at s = s₀ (the reference is the exact equilibrium there, with λ = 2)."""
        self.u.x.array[:] = 0.0
        self.s.value = self.opts.s0
        self.lam.x.array[:] = 2.0
        self.perturb()

    def start_lift(self, midsurface: Callable[[np.ndarray, np.ndarray], np.ndarray],
                   normal: Callable[[np.ndarray, np.ndarray], np.ndarray], thickness_stretch: float | None = None,
                   s: float | None = None) -> None:
        """u from a mid-surface map: f(x, y, x₃) = y(x, y) + x₃·t·ν(x, y) (Kirchhoff–Love-like lift).

        Args:
            midsurface: (x, y) arrays → (N, 3) deformed mid-surface points.
            normal: (x, y) → (N, 3) unit normals.
            thickness_stretch: t (default: the free-body value ρ^(−1/6) at s).
            s: the actuation at which the lift is meant (default opts.s); sets ``self.s``.
        """
        s = self.opts.s if s is None else s
        self.s.value = s
        t = free_thickness_stretches(self.opts.s0, s)[2] if thickness_stretch is None else thickness_stretch
        h = float(self.h.value)

        def f(x):
            Y = np.asarray(midsurface(x[0], x[1]))
            nu = np.asarray(normal(x[0], x[1]))
            pos = Y + (h * x[2] * t)[:, None] * nu
            return (pos - np.column_stack([x[0], x[1], h * x[2]])).T

        self.u.interpolate(f)
        self.u.x.scatter_forward()
        self.lam.x.array[:] = 2.0 * float(rho(self.opts.s0, s)) ** (-1.0 / 3.0)  # free-body pressure
        self._rigid_normalise()

    def start_sphere(self, s: float | None = None) -> None:
        """The analytic free-thickness sphere zone of ``forms.SphereRibbon`` as the start (ribbon only)."""
        from nemablend.forms import SphereRibbon

        s = self.opts.s if s is None else s
        rib = SphereRibbon(self.opts.s0, s, model="free-thickness")
        self.start_lift(rib.shape, rib.normal, s=s)

    def start_from_sheet(self, y2d: dolfinx.fem.Function, s: float | None = None) -> dict:
        """Lift a 2D free-thickness solution y(x₁, x₂) (a P_k 3-vector on a 2D mesh of the same S).

        f(x, x₃) = y + x₃·t·ν with ν = a/|a|, a = ∂₁y × ∂₂y, and t = 1/|a| the free-thickness
        thickness stretch (the sheet keeps its volume: thickness 2h/J, J = |a| the area stretch;
        ≈ ρ^(−1/6), the constant of :meth:`start_lift`, but local). The 2D mesh and its partition
        need not match the slab's: the 2D fields are evaluated at the slab's P2 nodes by
        :func:`eval_on_other_mesh` (point evaluation; works on 0.5 and 0.9). Sets s and λ = 2ρ^(−1/3)
        and moves the result rigidly onto the 3-2-1 support.

        Returns: {"J_min", "J_max"} of the 2D area stretch at the nodes (diagnostics).
        """
        s = self.opts.s if s is None else s
        self.s.value = s
        msh2 = y2d.function_space.mesh
        G = ufl.grad(y2d)
        a_expr = ufl.cross(ufl.as_vector([G[i, 0] for i in range(3)]), ufl.as_vector([G[i, 1] for i in range(3)]))
        el = y2d.function_space.ufl_element()
        deg = max(int(el.degree() if callable(el.degree) else el.degree) - 1, 0)  # a method in 0.5, a property in 0.9
        A = dolfinx.fem.Function(compat.function_space(msh2, "DG", 2 * deg, (3,)))  # a is exact in DG(2k−2)
        compat.interpolate(A, a_expr)
        h = float(self.h.value)
        Xd = self.V.tabulate_dof_coordinates()
        n = len(self.u.x.array) // 3
        Xd = Xd[:n]
        xy, inv = np.unique(np.round(Xd[:, :2], 12), axis=0, return_inverse=True)
        inv = np.asarray(inv).ravel()
        Q = np.column_stack([xy, np.zeros(len(xy))])
        Y = eval_on_other_mesh(y2d, Q, self.comm)
        a = eval_on_other_mesh(A, Q, self.comm)
        J = np.linalg.norm(a, axis=1)
        nu, t = a / J[:, None], 1.0 / J
        x3 = h * Xd[:, 2]
        pos = Y[inv] + (x3 * t[inv])[:, None] * nu[inv]
        self.u.x.array[:] = (pos - np.column_stack([Xd[:, 0], Xd[:, 1], x3])).ravel()
        self.u.x.scatter_forward()
        self.lam.x.array[:] = 2.0 * float(rho(self.opts.s0, s)) ** (-1.0 / 3.0)  # free-body pressure
        self._rigid_normalise()
        return {"J_min": allmin(float(J.min()) if len(J) else np.inf, self.comm),
                "J_max": allmax(float(J.max()) if len(J) else -np.inf, self.comm)}

    def _rigid_normalise(self) -> None:
        """Move the current deformation rigidly so that it satisfies the 3-2-1 support exactly.

        With held ends (rollers) only u₃ is corrected, by the plane a + b x + c y through its values at
        the three points (an infinitesimal rigid motion: the rollers fix the frame, and the starts of a
        held sheet are flat plus a small perturbation).
        """
        P = self.support_points
        vals = self.eval(self.u, P)
        h = float(self.h.value)
        if self.opts.held_ends:
            M = np.column_stack([np.ones(3), P[:, 0], P[:, 1]])
            coef = np.linalg.solve(M, vals[:, 2])
            Xd = self.V.tabulate_dof_coordinates()
            U = self.u.x.array.reshape(-1, 3)
            U[:, 2] -= coef[0] + coef[1] * Xd[: len(U), 0] + coef[2] * Xd[: len(U), 1]
            self.u.x.scatter_forward()
            return
        f = P * np.array([1, 1, h]) + vals  # deformed positions (physical; P is on the scaled mesh)
        p1 = f[0]
        v2, v3 = f[1] - p1, f[2] - p1
        g1 = v2 / np.linalg.norm(v2)
        g2 = v3 - (v3 @ g1) * g1
        g2 /= np.linalg.norm(g2)
        g3 = np.cross(g1, g2)
        b = P[1][1] - P[0][1]
        L2 = np.linalg.norm(v2)
        alpha = np.sqrt(max(L2 ** 2 - b ** 2, 0.0)) * np.sign(P[1][0] - P[0][0])
        a1 = np.array([alpha, b, 0.0]) / L2
        a2 = np.cross([0.0, 0.0, 1.0], a1)
        a2 /= np.linalg.norm(a2)
        if (v3 @ g2) * a2[1] * (P[2][1] - P[0][1]) < 0:
            a2 = -a2
        a3 = np.cross(a1, a2)
        Rm = np.column_stack([a1, a2, a3]) @ np.column_stack([g1, g2, g3]).T
        P0 = P[0]
        # u_new(X) = Rm (X + u(X) − p1) + P0 − X, applied dof-wise (u's dof coordinates are its nodes)
        Xd = self.V.tabulate_dof_coordinates().copy()
        Xd[:, 2] *= h
        U = self.u.x.array.reshape(-1, 3)
        pos = Xd[: len(U)] + U
        self.u.x.array[:] = ((pos - p1) @ Rm.T + P0 * np.array([1, 1, h]) - Xd[: len(U)]).ravel()
        self.u.x.scatter_forward()
