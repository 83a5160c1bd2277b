"""The diagnostics and output of the 3D slab (a part of :class:`solver.slab3d.SlabProblem`): point
evaluation, the mid-surface, through-thickness profiles, det F ranges, support reactions, the summary's
diagnostics and the ParaView fields.
"""
from __future__ import annotations

from pathlib import Path

import dolfinx
import dolfinx.fem
import numpy as np
import ufl

from nemablend import compat
from nemablend.forms import slab as slabforms
from nemablend.solver.mpiutils import allmax, allmin


class SlabDiagnostics:
    """What :class:`solver.slab3d.SlabProblem` reports about its state (a mixin)."""

    def eval(self, f: dolfinx.fem.Function, points_scaled: np.ndarray) -> np.ndarray:
        """Values of f at points of the *scaled* mesh (M×3), identical on every rank."""
        loc = compat.eval_points(f, points_scaled)
        parts = self.comm.gather(loc, root=0)
        if self.comm.rank == 0:
            out = np.full_like(loc, np.nan)
            for prt in parts:
                ok = ~np.isnan(prt[:, 0]) & np.isnan(out[:, 0])
                out[ok] = prt[ok]
            if np.isnan(out).any():
                from nemablend.solver.slab3d import SlabError

                raise SlabError(f"{int(np.isnan(out[:, 0]).sum())} evaluation points lie outside the slab")
        else:
            out = None
        return self.comm.bcast(out, root=0)

    def midsurface(self) -> tuple[np.ndarray, np.ndarray]:
        """(reference x, y of the vertices of S; deformed mid-surface points) on every rank."""
        pts = self.comm.bcast(self.md.tri.points if self.comm.rank == 0 else None, root=0)
        P = np.column_stack([pts, np.zeros(len(pts))])
        U = self.eval(self.u, P)
        return pts, np.column_stack([pts, np.zeros(len(pts))]) + U

    def thickness_profiles(self, samples: np.ndarray, nz: int = 9) -> list[dict]:
        """φ(x₃) = (f(x, x₃) − f(x, 0))·ν at sample points of S, ν the mid-surface normal there, and the
        mid-surface's area stretch J = |∂₁f × ∂₂f| there (central differences of f on ζ = 0)."""
        h = float(self.h.value)
        zs = np.linspace(-1, 1, nz)
        out = []
        ext = 1e-4
        for (x, y) in np.atleast_2d(samples):
            P = np.array([[x, y, z] for z in zs])
            f = P * np.array([1, 1, h]) + self.eval(self.u, P)
            dx = np.array([[x + ext, y, 0], [x - ext, y, 0], [x, y + ext, 0], [x, y - ext, 0]])
            fd = dx * np.array([1, 1, 0]) + self.eval(self.u, dx)
            nu = np.cross(fd[0] - fd[1], fd[2] - fd[3])
            J = float(np.linalg.norm(nu)) / (2 * ext) ** 2
            nu /= np.linalg.norm(nu)
            f0 = f[nz // 2]
            phi = (f - f0) @ nu
            tang = np.linalg.norm((f - f0) - np.outer(phi, nu), axis=1)
            coef = np.polyfit(zs * h, phi, 3)  # φ ≈ c1 x3 + c2 x3² + c3 x3³
            out.append({"x": float(x), "y": float(y), "x3": (zs * h).tolist(), "phi": phi.tolist(),
                        "thickness_stretch": float((phi[-1] - phi[0]) / (2 * h)),
                        "phi_prime0": float(coef[2]), "phi_quadratic": float(coef[1]),
                        "max_tangential_offset": float(tang.max()), "J": J})
        return out

    def field_J_range(self) -> dict:
        """min/max of det F at the centroids and at the DG2 nodes (pointwise, not constrained)."""
        Jc = self.centroid_J()
        n = self.Q.dofmap.index_map.size_local
        Q2 = compat.function_space(self.msh, "DG", 2)
        J2 = dolfinx.fem.Function(Q2)
        compat.interpolate(J2, self.J)
        n2 = Q2.dofmap.index_map.size_local
        return {"centroid_min": allmin(float(Jc[:n].min()), self.comm), "centroid_max": allmax(float(Jc[:n].max()), self.comm),
                "pointwise_min": allmin(float(J2.x.array[:n2].min()), self.comm),
                "pointwise_max": allmax(float(J2.x.array[:n2].max()), self.comm)}

    def reactions(self) -> float:
        """max |R| at the point-supported dofs (zero for a self-equilibrated body: the points are stress-free;
        the rollers of held ends carry the sheet's tension and are not counted)."""
        import dolfinx.fem.petsc
        from petsc4py import PETSc

        b = self.newton.b
        with b.localForm() as loc:
            loc.set(0.0)
        for r in self.newton.R_parts:
            dolfinx.fem.petsc.assemble_vector(b, r)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        vals = []
        for bc in self.bcs[: self._n_point_bcs]:
            idx = bc.dof_indices()[0] if hasattr(bc, "dof_indices") else bc.dof_indices
            n = self.V.dofmap.index_map.size_local * 3
            idx = idx[idx < n]
            vals.append(np.abs(b.array[idx]).max() if len(idx) else 0.0)
        return allmax(max(vals) if vals else 0.0, self.comm)

    def diagnostics(self, samples: np.ndarray | None = None, ribbon_ends: tuple[float, float] | None = None) -> dict:
        """The spec's diagnostics of the current state (collective)."""
        from nemablend.solver.diagnostics import end_gap, fit_sphere

        ref, deff = self.midsurface()
        E = self.energies()["total"]
        d = {"energy": {"total": E, "per_2h_area": E / self.vol},
             "det_F": self.field_J_range(), "constraint_residual": self.constraint_residual(),
             "dofs": self.dofs()}
        try:
            fs = fit_sphere(deff)
            d["midsurface"] = {"sphere_radius": fs["radius"], "sphere_center": fs["center"],
                               "sphere_rms": fs["rms"], "sphere_max_dev": fs["max_dev"]}
        except ValueError:
            d["midsurface"] = {"sphere_radius": float("inf"), "sphere_center": None, "sphere_rms": None,
                               "sphere_max_dev": None, "flat": True}
        if ribbon_ends is not None:
            d["midsurface"]["end_gap"] = end_gap(ref, deff, *ribbon_ends)
        if samples is not None:
            d["thickness_profiles"] = self.thickness_profiles(samples)
        d["support_reaction_max"] = self.reactions()
        return d, ref, deff

    def director_field(self) -> dolfinx.fem.Function:
        """n = Fm/|Fm| interpolated into P1 (for ParaView)."""
        P1 = compat.function_space(self.msh, "Lagrange", 1, (3,))
        n = dolfinx.fem.Function(P1, name="director_n")
        compat.interpolate(n, slabforms.conveyed_director(self.F, self.m))
        return n

    def write_fields(self, path: str | Path) -> Path:
        """XDMF of u, n, J and the thickness stretch |F e3| on the *physical* slab (x₃ = hζ)."""
        from nemablend.solver.output import write_xdmf

        P1 = compat.function_space(self.msh, "Lagrange", 1)
        J1 = dolfinx.fem.Function(P1, name="det_F")
        compat.interpolate(J1, self.J)
        l3 = dolfinx.fem.Function(P1, name="thickness_stretch")
        Fe3 = self.F * ufl.as_vector([0.0, 0.0, 1.0])
        compat.interpolate(l3, ufl.sqrt(ufl.inner(Fe3, Fe3)))
        h = float(self.h.value)
        x = self.msh.geometry.x
        x[:, 2] *= h  # ParaView sees the physical slab; restored below
        try:
            return write_xdmf(path, self.msh, [self.u, self.director_field(), J1, l3],
                              ["displacement", "director_n", "det_F", "thickness_stretch"])
        finally:
            x[:, 2] /= h

    def thickness_stretch_at(self, ref_xy: np.ndarray) -> np.ndarray:
        P1 = compat.function_space(self.msh, "Lagrange", 1)
        l3 = dolfinx.fem.Function(P1)
        Fe3 = self.F * ufl.as_vector([0.0, 0.0, 1.0])
        compat.interpolate(l3, ufl.sqrt(ufl.inner(Fe3, Fe3)))
        return self.eval(l3, np.column_stack([ref_xy, np.zeros(len(ref_xy))]))[:, 0]
