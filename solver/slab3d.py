"""The 3D thin-slab problem: a nematic-network slab S×[−h, h] with det F = 1, minimised and certified.

Formulation (``docs/solver3d.md``; forms in ``forms/slab.py``):

* unknown: the displacement u ∈ P3³ (default; P2³ available) on the scaled slab mesh (ζ = x₃/h ∈ [−1, 1], ``meshes.slab_3d``);
  h, s₀, s, κ are ``fem.Constant``s and the multiplier λ a DG0 Function, so nothing recompiles in a
  continuation;
* energy E[u] = ∫ F(C) dV with the neo-classical density, quadrature degree ``quadrature`` (explicit);
* incompressibility, default **augmented Lagrangian** (``incompressibility="al"``): the inner problem
  min_u E[u] + ∫ −λ(J−1) + ½κ(J−1)² dV (constraint terms at the cell centroids, the DG0 points) is a
  pure minimisation solved by ``solver.newton.InertiaNewton`` (0 negative pivots expected); the
  outer update λ ← λ − κ(J−1) at the centroids drives max|J−1| at the centroids below ``al_tol``
  (linear convergence with factor ≈ μ/κ). P3 (``degree=3``): the constraint is the *cell mean* of J
  (energy rule) and the penalty ½κ(J−1)² acts at the energy's quadrature points — the centroid alone
  leaves P3 compression modes and the energy unbounded below; this variant is κ-dependent. ``"penalty"``: the quasi-incompressible baseline (no
  λ updates, error O(1/κ));
* rigid motions: a **3-2-1 point support** on the mid-surface — P₁ (the vertex of S nearest its
  centroid) fixes u, P₂ (nearest P₁ + d e₁) fixes u₂, u₃, P₃ (nearest P₁ + d e₂) fixes u₃. Six
  scalar conditions, statically determinate: a free body in equilibrium has zero reactions, so the
  support does not stress the sheet (checked: the reactions are at residual level);
* symmetry breaking: the flat state is an exact equilibrium (x₃ → −x₃ symmetry of the mirrored
  mesh); the start adds u₃ = ε·min(ext)·(D + S/10), the shared seeded field of every problem
  (:func:`solver.problem.perturbation`: D a dome through the centre of S, −1 at its corners, S the
  seeded (``seed``) Legendre series of the 2D sheet) — a function of the coordinates only, so serial
  and parallel runs start identically. If a converged continuation step is not certified
  stable, the same perturbation is added again and the step re-solved (Newton's own random-vector
  saddle escape is switched off: it is not rank-count independent);
* starts: ``flat`` (perturbed reference, continuation in s from s₀), ``sphere`` (the analytic
  free-thickness sphere zone lifted through the thickness, at the target s), ``lift`` (any
  mid-surface map y(x₁, x₂) and normal ν, e.g. a 2D solution: f = y + hζ t ν with t the
  free-body thickness stretch), ``lift2d`` (the 2D free-thickness model solved on the same S and h
  by ``solver.sheet2d``, lifted with the local thickness stretch 1/J: :meth:`SlabProblem.start_from_sheet`;
  the scene path's ``lift2d``, ``solver.run``); each start is moved rigidly to satisfy the point supports;
* h-dependent quantities (volume, E/(2h|S|), the Newton's absolute tolerance) follow the current h
  (:meth:`SlabProblem.set_h`; re-synced at every AL solve).

:class:`SlabProblem` is split by job: its set-up, supports, the AL solve, continuation and
certificates here; its starts in ``solver.slab3d_starts`` and its diagnostics and output in
``solver.slab3d_output`` (mixins of the one class).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from nemablend.forms import slab as slabforms
from nemablend import compat
from nemablend.solver.mpiutils import Timer, allmax, assemble_scalar, print0
from nemablend.solver.newton import InertiaNewton, NewtonOptions, NewtonResult
from nemablend.solver.problem import nearest_point, outer_loop, support_components
from nemablend.solver.slab3d_output import SlabDiagnostics
from nemablend.solver.slab3d_starts import SlabStarts, eval_on_other_mesh

__all__ = ["SlabError", "SlabOptions", "SlabProblem", "ribbon_problem", "eval_on_other_mesh", "tet_rule_min_weight",
           "DEFAULT_QUADRATURE", "director_expression"]


class SlabError(ValueError):
    """Bad input for the slab problem (the message names the parameter)."""


def tet_rule_min_weight(degree: int) -> float:
    """Smallest weight of the tetrahedron rule FFCx uses for ``degree`` (basix's default scheme; on basix 0.5
    and 0.9 the degree-3 rule is the 5-point one with a negative centroid weight, −2/15)."""
    import basix

    return float(np.min(basix.make_quadrature(basix.CellType.tetrahedron, int(degree))[1]))


#: how the AL's constraint measures are printed (keys of :meth:`SlabProblem.constraint_violations`)
CONSTRAINT_LABELS = {"constraint": "max|J-1|", "mid_constraint": "max|mean(det C_mid - 1)|"}

#: energy quadrature degree per displacement degree (benchmarks/bench_slab3d.py; docs/solver3d.md)
DEFAULT_QUADRATURE: dict[int, int] = {2: 2, 3: 4}


@dataclasses.dataclass
class SlabOptions:
    """Parameters of a slab solve (defaults: the measured trade-offs of benchmarks/bench_slab3d.py)."""

    s0: float = 0.5
    s: float = 1.0
    h: float = 0.01
    #: Lagrange degree of u: 3 (default: P2 locks in bending on every affordable mesh, docs/solver3d.md "P3")
    #: or 2 (centroid constraint; kept for comparison and cheap coarse checks)
    degree: int = 3
    #: quadrature degree of the energy density; None: 2 for P2, 4 for P3 (measured trade-offs,
    #: docs/solver3d.md "Quadrature"; UFL's own estimate is 22/42/62 and far costlier)
    quadrature: int | None = None
    incompressibility: str = "al"  #: "al" (exact, default) or "penalty" (quasi-incompressible)
    kappa: float = 1000.0  #: AL/penalty parameter (units of the energy density; see docs/solver3d.md)
    al_tol: float = 1e-10  #: max |J − 1| at the centroids
    al_max_outer: int = 40
    perturbation: float = 1e-2  #: ε of the symmetry-breaking start (0: none)
    seed: int = 1
    support_offset: float = 0.25  #: d of the 3-2-1 support, as a fraction of the extent of S
    held_ends: bool = False  #: the faces x = min and x = max keep u₁ = 0 (rollers: the length is held); the points then hold only what they leave free
    newton_max_it: int = 300
    newton_atol: float = 1e-10  #: absolute residual tolerance, scaled by h·|S| (energy scale)
    newton: dict = dataclasses.field(default_factory=dict)  #: other NewtonOptions (the saddle escape is off unless set here)
    verbose: bool = True
    prefix: str = "slab3d_"

    def __post_init__(self) -> None:
        if self.quadrature is None:
            self.quadrature = DEFAULT_QUADRATURE.get(self.degree, 2 * self.degree - 2)

    def validate(self) -> None:
        if not self.s0 > -1:
            raise SlabError(f"s0 must exceed -1 (got {self.s0}): L_m = a0(I + s0 m⊗m) must be positive definite")
        if not self.s > -1:
            raise SlabError(f"s must exceed -1 (got {self.s}): L_n = a(I + s n⊗n) must be positive definite")
        if not self.h > 0:
            raise SlabError(f"the half-thickness h must be positive (got {self.h})")
        if self.degree < 2:
            raise SlabError("u needs degree >= 2 (P1 tetrahedra lock under det F = 1)")
        if self.degree > 3:
            raise SlabError(f"degree {self.degree}: only P2 (centroid constraint) and P3 (cell-mean constraint) are set up")
        if self.incompressibility not in ("al", "penalty"):
            raise SlabError(f"incompressibility must be 'al' or 'penalty' (got {self.incompressibility!r})")
        if not self.kappa > 0:
            raise SlabError(f"kappa must be positive (got {self.kappa})")
        if self.degree == 3 and tet_rule_min_weight(self.quadrature) < 0:
            raise SlabError(f"quadrature degree {self.quadrature} on tetrahedra has a negative weight (this basix's rule): "
                            "P3's in-cell penalty ½κ(J−1)² is then negative at that point and the energy unbounded below "
                            "(measured for q = 3: negative pivots at every shift); use q = 4 (default) or 5")


def director_expression(director: Any, x: Any) -> Any:
    """The imprinted director as a UFL 3-vector.

    ``director``: ``"ribbon"`` (the sphere ribbon's m(y)), a float angle θ (uniform m = (cos θ, sin θ, 0)),
    a 2- or 3-sequence (uniform), or a UFL expression / callable of the SpatialCoordinate.
    """
    if isinstance(director, str):
        if director == "ribbon":
            return slabforms.ribbon_director_ufl(x)
        raise SlabError(f"unknown director {director!r} (use 'ribbon', an angle, a vector or a UFL expression)")
    if isinstance(director, (int, float)):
        return np.array([np.cos(director), np.sin(director), 0.0])
    if isinstance(director, (list, tuple, np.ndarray)):
        v = np.asarray(director, dtype=float).ravel()
        if v.size not in (2, 3) or abs(np.linalg.norm(v) - 1) > 1e-10:
            raise SlabError(f"a uniform director must be a unit 2- or 3-vector (got {v.tolist()}, |m| = {np.linalg.norm(v):.6g})")
        if v.size == 3 and abs(v[2]) > 1e-12:
            raise SlabError("the director must be planar: it lies in the plane of S (m·e3 = 0)")
        return np.array([v[0], v[1], 0.0])
    if callable(director) and not hasattr(director, "ufl_shape"):
        director = director(x)
    return slabforms.pad_director(director)


class SlabProblem(SlabStarts, SlabDiagnostics):
    """The slab over a mesh from ``meshes.slab_3d`` (scaled thickness coordinate, h = 1); the interface
    :class:`solver.problem.Problem`.

    Args:
        md: ``meshes.MeshData`` of the slab (``md.h`` must be 1: the physical h is ``opts.h``).
        director: see :func:`director_expression`.
        opts: :class:`SlabOptions`.
        activation: a target field ``x -> UFL scalar`` s(x) of the in-plane coordinates; the
            activation is then ``s0 + t (s(x) - s0)`` with the ramp ``t`` (a Constant, 0 → 1), and
            ``opts.s`` is unused. None: the uniform activation (the Constant ``s``).
    """

    def __init__(self, md, director: Any = "ribbon", opts: SlabOptions | None = None, activation=None) -> None:
        self.opts = o = opts or SlabOptions()
        o.validate()
        self.timer = Timer()
        self.md = md
        msh = self.msh = md.mesh
        self.comm = msh.comm
        if md.h is None or abs(md.h - 1.0) > 1e-14:
            raise SlabError("the slab mesh must be built in the scaled coordinate (meshes.slab_3d(..., h=1)); "
                            "the physical half-thickness is SlabOptions.h")
        self._activation = activation
        with self.timer("compile"):
            self._setup(director)

    # ------------------------------------------------------------------ set-up
    def _setup(self, director: Any) -> None:
        o, msh = self.opts, self.msh
        self.V = compat.function_space(msh, "Lagrange", o.degree, (3,))
        # multiplier DG0. P2: the constraint at the centroid (1-point rule; linearised = the cell mean of the P1
        # divergence, the P2–P0 pair). P3: J − 1 is (linearised) P2 per cell; J = 1 at the centroid (or at the
        # vertices) leaves modes negative at every other point and the energy (decreasing under compression) is
        # unbounded below — measured, docs/solver3d.md. P3 therefore constrains the cell *mean* of J (energy
        # rule) with the penalty ½κ(J − 1)² at the energy's quadrature points (bounded below; κ-dependent).
        self.Q = compat.function_space(msh, "DG", 0)
        self.u = dolfinx.fem.Function(self.V, name="displacement")
        self.lam = dolfinx.fem.Function(self.Q, name="multiplier")
        self.Jc = dolfinx.fem.Function(self.Q, name="J_centroid")
        c = lambda v: dolfinx.fem.Constant(msh, np.float64(v))  # noqa: E731
        self.s0, self.s, self.h, self.kappa = c(o.s0), c(o.s), c(o.h), c(o.kappa)
        x = ufl.SpatialCoordinate(msh)
        m = director_expression(director, x)
        if isinstance(m, np.ndarray):  # uniform: a Constant (it carries the mesh, Expressions need one)
            m = dolfinx.fem.Constant(msh, m)
        self.m = m
        self._check_director()
        F = slabforms.deformation_gradient(self.u, self.h)
        self.F = F
        J = slabforms.jacobian(F)
        self.J = J
        self.t = c(1.0)  #: the activation ramp of a patterned s(x)
        self.s_ufl = self.s if self._activation is None else self.s0 + self.t * (self._activation(x) - self.s0)
        W = slabforms.slab_energy_density(F, self.m, self.s0, self.s_ufl)
        self.W = W
        dxq = ufl.dx(domain=msh, metadata={"quadrature_degree": o.quadrature})
        dx1 = ufl.dx(domain=msh, metadata={"quadrature_degree": 1})  # centroid = DG0 point
        dxc = dx1 if o.degree == 2 else dxq  # the constraint rule (P3: the energy's, see above)
        self.dxq, self.dx1 = dxq, dx1
        self.energy_form = W * self.h * dxq
        if o.incompressibility == "al":
            cons = slabforms.al_terms(J, self.lam, self.kappa) * self.h * dxc
        else:
            cons = slabforms.penalty_term(J, self.kappa) * self.h * dxc
        self.total_form = self.energy_form + cons
        # separate kernels: FFCx miscompiles a cell integral mixing the 1-point rule with another
        self.energy_parts = [self.energy_form, cons]
        self.E = compat.form(self.energy_form)
        # |S| from the scaled mesh (ζ ∈ [−1, 1]: ∫ dx = 2|S|), independent of h; the volume 2h|S| and
        # the Newton tolerance follow the *current* h (``vol``, ``_sync_h``): h changes in continuations
        self.area = assemble_scalar(compat.form(dolfinx.fem.Constant(msh, np.float64(0.5)) * dx1), self.comm)
        self._J_expr = compat.expression(J, self.Q)
        if o.degree > 2:  # cell means of J by the energy rule (the P3 constraint quantity)
            qv = ufl.TestFunction(self.Q)
            self._Jmean = compat.form(J * qv * dxq)
            self._cellvol = dolfinx.fem.petsc.assemble_vector(compat.form(qv * dxq))
            self._cellvol.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._Jsq = compat.form((J - 1) ** 2 * self.h * dxq)
        self.bcs, self.support_points = self._point_supports()
        opts = NewtonOptions(prefix=o.prefix, verbose=o.verbose, max_it=o.newton_max_it,
                             atol=o.newton_atol * float(self.h.value) * self.area,
                             **{"escape_saddles": False, **o.newton})
        # (the iterative path's rigid modes live in physical coordinates: the mesh's x₃ is ζ = x₃/h)
        scaled = lambda X: X * np.array([1.0, 1.0, float(self.h.value)])  # noqa: E731
        self.newton = InertiaNewton(self.energy_parts, self.u, self.bcs, options=opts, rigid_positions=scaled)
        self.lam.x.array[:] = 2.0  # the pressure of the stress-free reference at s = s0 (∂W/∂F = 2I)
        #: one record per AL outer loop of every solve (:class:`solver.problem.Problem`)
        self.history: list[dict] = []
        self._n_solves = 0
        self.al_iterations = 0
        self._mirror = None  # the Newton on the mirror-symmetric subspace (built on first use)

    @property
    def vol(self) -> float:
        """Volume 2h|S| of the slab at the *current* half-thickness h."""
        return 2.0 * float(self.h.value) * self.area

    def set_h(self, h: float) -> None:
        """Set the half-thickness (a Constant: no recompilation) and the h-dependent tolerances."""
        if not h > 0:
            raise SlabError(f"the half-thickness h must be positive (got {h})")
        self.h.value = h
        self._sync_h()

    def _sync_h(self) -> None:
        """The Newton's absolute tolerance newton_atol·h·|S| (energy scale) at the current h."""
        self.newton.opts.atol = self.opts.newton_atol * float(self.h.value) * self.area

    def _check_director(self) -> None:
        """|m| = 1 and m·e3 = 0 at the P1 nodes (clear error otherwise)."""
        P1 = compat.function_space(self.msh, "Lagrange", 1, (3,))
        mm = dolfinx.fem.Function(P1)
        compat.interpolate(mm, self.m)
        a = mm.x.array.reshape(-1, 3)
        dev = allmax(float(np.max(np.abs(np.linalg.norm(a, axis=1) - 1))) if len(a) else 0.0, self.comm)
        out = allmax(float(np.max(np.abs(a[:, 2]))) if len(a) else 0.0, self.comm)
        if not np.isfinite(dev) or dev > 1e-8:
            raise SlabError(f"the director is not a unit vector: max ||m| - 1| = {dev:.3e} at the nodes")
        if out > 1e-12:
            raise SlabError(f"the director must be planar (m·e3 = 0); max |m3| = {out:.3e}")

    # ------------------------------------------------------------------ supports
    def _support_level(self) -> float:
        """ζ of the node level nearest the mid-surface (smallest ζ ≥ 0 among the nodes; global).

        0 whenever nodes lie on ζ = 0 (P2, or any even number of layers); 1/3 for P3 with 1 layer.
        All three support points are taken on this one level, so their reference differences are
        in-plane, as :meth:`_rigid_normalise` requires.
        """
        z = self.V.tabulate_dof_coordinates()[: self.V.dofmap.index_map.size_local, 2]
        z = z[z >= -1e-12]
        zs = self.comm.allreduce(float(np.abs(z).min()) if len(z) else np.inf, op=MPI.MIN)
        return 0.0 if zs < 1e-12 else zs

    def _nearest_dof_point(self, target: np.ndarray) -> np.ndarray:
        """Coordinates of the node nearest to ``target`` among the nodes on its ζ level (global, identical on all ranks)."""
        X = self.V.tabulate_dof_coordinates()[: self.V.dofmap.index_map.size_local]
        return nearest_point(X[np.abs(X[:, 2] - target[2]) < 1e-10], target, self.comm)

    def _point_supports(self):
        o = self.opts
        if self.comm.rank == 0:
            p = self.md.tri.points
            lo, hi = p.min(axis=0), p.max(axis=0)
            cen = p.mean(axis=0)
        else:
            lo = hi = cen = None
        lo, hi, cen = self.comm.bcast((lo, hi, cen), root=0)
        ext = hi - lo
        # one node level for all three points: ζ = 0 if nodes lie there, else the level nearest it (P3, 1 layer:
        # ζ = 1/3). Before, P3 with 1 layer took nodes at ζ = ±1/3 of mixed sign and the rigid normalisation
        # of the start then missed the supports by O(1) (the Newton's bc spike broke the solve).
        zs = self._support_level()
        P1 = self._nearest_dof_point(np.array([cen[0], cen[1], zs]))
        P2 = self._nearest_dof_point(np.array([P1[0] + o.support_offset * ext[0], P1[1], zs]))
        P3 = self._nearest_dof_point(np.array([P1[0], P1[1] + o.support_offset * ext[1], zs]))
        a, b = P2[:2] - P1[:2], P3[:2] - P1[:2]
        if abs(a[0] * b[1] - a[1] * b[0]) < 1e-6 * np.dot(ext, ext) or abs(a[0]) < 1e-9:
            raise SlabError("the 3-2-1 support points are collinear; use another support_offset")
        bcs = []
        # rollers on the end faces leave the translations in y and z and the rotations about x and y:
        # P1 holds y and z, P2 (beside it in x) and P3 (above it in y) hold z
        comps_of = zip((P1, P2, P3), support_components(0, o.held_ends))  # the chord P1P2 is along x
        for P, comps in comps_of:
            for i in comps:
                Vi, _ = compat.collapse(self.V.sub(i))
                dofs = dolfinx.fem.locate_dofs_geometrical(
                    (self.V.sub(i), Vi), lambda x, P=P: np.linalg.norm(x.T - P, axis=1) < 1e-10)
                n = self.comm.allreduce(len(dofs[0]) if isinstance(dofs, (list, tuple)) else len(dofs))
                if n < 1:
                    raise SlabError(f"support point {P.tolist()} has no dof")
                zero = dolfinx.fem.Function(Vi)
                bcs.append(dolfinx.fem.dirichletbc(zero, dofs, self.V.sub(i)))
        self._n_point_bcs = len(bcs)
        if o.held_ends:
            Vx, _ = compat.collapse(self.V.sub(0))
            tol = 1e-10 * max(1.0, ext[0])
            dofs = dolfinx.fem.locate_dofs_geometrical(
                (self.V.sub(0), Vx), lambda x: np.isclose(x[0], lo[0], atol=tol) | np.isclose(x[0], hi[0], atol=tol))
            bcs.append(dolfinx.fem.dirichletbc(dolfinx.fem.Function(Vx), dofs, self.V.sub(0)))
        return bcs, np.array([P1, P2, P3])

    # ------------------------------------------------------------------ solves
    def energies(self) -> dict[str, float]:
        """``total``: ∫ F(C) dV at the current u (the physical energy; constraint terms excluded). One
        assembly: the density has no stretching/bending split (that is the 2D models')."""
        return {"total": assemble_scalar(self.E, self.comm)}

    def centroid_J(self) -> np.ndarray:
        """The constraint quantity per cell (local DG0 array) that the AL drives to 1: J at the centroid (P2),
        the cell mean of J by the energy rule (P3)."""
        if self.opts.degree == 2:
            self.Jc.interpolate(self._J_expr)
        else:
            b = dolfinx.fem.petsc.assemble_vector(self._Jmean)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            n = self.Q.dofmap.index_map.size_local
            self.Jc.x.array[:n] = b.array[:n] / self._cellvol.array[:n]
            b.destroy()
        self.Jc.x.scatter_forward()
        return self.Jc.x.array

    def constraint_residual(self) -> dict:
        """max |J − 1| at the centroids (the discrete constraint), pointwise range, and L2 of J − 1."""
        Jc = self.centroid_J()
        n = self.Q.dofmap.index_map.size_local
        cmax = allmax(float(np.max(np.abs(Jc[:n] - 1))) if n else 0.0, self.comm)
        l2 = np.sqrt(max(assemble_scalar(self._Jsq, self.comm), 0.0) / self.vol)
        return {"centroid_max": cmax, "L2": float(l2)}

    def mirror_newton(self) -> InertiaNewton:
        """The Newton restricted to the mirror-symmetric subspace (u₃ = 0 on the mid-plane ζ = 0).

        The flat branch is symmetric under x₃ → −x₃ (u_α even, u₃ odd in ζ). Its out-of-plane
        buckling modes move the mid-plane (u₃ ≠ 0 at ζ = 0), so compression ⊥ m makes them negative
        and the full-space Newton crawls with a shift near the inertia bound (measured on the full
        ribbon: 88 shifted steps per s-step). With u₃ = 0 on the mid-plane those modes are excluded
        and the constrained minimisation converges quadratically. The constraint is the symmetric
        state's own value, and the mesh is mirror-symmetric, so the constrained problem is itself
        symmetric; its (unique) minimiser is then symmetric, and there the reactions of the
        constraint vanish by symmetry: it is an equilibrium of the full problem.
        :meth:`flat_state` checks that (full residual) and certifies on the full space.

        Needs nodes on ζ = 0 and a mirror-symmetric mesh: an even number of layers built with
        ``mirror=True`` (the default of ``meshes.slab_3d``).
        """
        if self._mirror is None:
            lv = self.md.levels
            n_layers = len(lv) - 1 if lv is not None else 0
            if lv is None or n_layers % 2 or not np.allclose(np.asarray(lv), -np.asarray(lv)[::-1], atol=1e-12):
                raise SlabError("the mirror-symmetric flat solve needs an even number of layers with levels "
                                f"symmetric about ζ = 0 (got levels {None if lv is None else list(lv)})")
            Vi, _ = compat.collapse(self.V.sub(2))
            dofs = dolfinx.fem.locate_dofs_geometrical((self.V.sub(2), Vi), lambda x: np.abs(x[2]) < 1e-12)
            n = self.comm.allreduce(len(dofs[0]) if isinstance(dofs, (list, tuple)) else len(dofs))
            if n < 3:
                raise SlabError("no nodes on the mid-plane ζ = 0 for the mirror-symmetric flat solve")
            bc = dolfinx.fem.dirichletbc(dolfinx.fem.Function(Vi), dofs, self.V.sub(2))
            opts = dataclasses.replace(self.newton.opts, prefix=self.opts.prefix + "mirror_")
            self._mirror = InertiaNewton(self.energy_parts, self.u, self.bcs + [bc], options=opts)
        self._mirror.opts.atol = self.newton.opts.atol
        return self._mirror

    def constraint_violations(self) -> dict[str, float]:
        """The discrete constraints the AL drives to zero, by name (max over cells): here max|J − 1|
        of the constraint quantity (:meth:`centroid_J`). Subclasses add theirs (and multiply them in
        :meth:`update_multipliers`)."""
        self._Jc = Jc = self.centroid_J()
        n = self.Q.dofmap.index_map.size_local
        return {"constraint": allmax(float(np.max(np.abs(Jc[:n] - 1))) if n else 0.0, self.comm)}

    def update_multipliers(self) -> None:
        """The first-order multiplier update λ ← λ − κ(J̄ − 1) at the state of the last :meth:`constraint_violations`."""
        self.lam.x.array[:] -= float(self.kappa.value) * (self._Jc - 1.0)
        self.lam.x.scatter_forward()

    def solve(self, label: str = "", mirror: bool = False) -> NewtonResult:
        """Inner Newton solves and outer multiplier updates until every discrete constraint
        (:meth:`constraint_violations`) is ≤ al_tol — the one AL loop of every slab problem.

        ``mirror``: the inner solves on the mirror-symmetric subspace (:meth:`mirror_newton`); the
        returned inertia is then that of the subspace.
        """
        o = self.opts
        t0 = time.perf_counter()
        solve_index, self._n_solves = self._n_solves, self._n_solves + 1
        self._sync_h()  # h may have been changed directly (continuation_h sets self.h.value)
        newton = self.mirror_newton() if mirror else self.newton
        viol: dict = {}

        def inner(k: int) -> NewtonResult:
            with self.timer("solve"):
                return newton.solve(label=f"{label} AL{k}" if label else f"AL{k}")

        def check(k: int, res: NewtonResult) -> tuple[bool, dict]:
            viol.clear()
            viol.update(self.constraint_violations())
            if o.verbose:
                print0(f"  [{label or 'AL'}] outer {k}: Newton its {res.iterations}, "
                       + ", ".join(f"{CONSTRAINT_LABELS.get(n, n)} = {v:.3e}" for n, v in viol.items()), comm=self.comm)
            done = o.incompressibility == "penalty" or max(viol.values()) <= o.al_tol
            return done, {"newton_its": res.iterations, **viol, "energy": self.energies()["total"]}

        last, its, outer = outer_loop(
            inner, check, lambda k: self.update_multipliers(), o.al_max_outer,
            lambda: (f"{label}: augmented Lagrangian did not reach "
                     f"{' and '.join(CONSTRAINT_LABELS.get(n, n) for n in viol)} <= {o.al_tol:g} in "
                     f"{o.al_max_outer} outer iterations (last {', '.join(f'{v:.3e}' for v in viol.values())}); "
                     "raise kappa"),
            self.history, solve_index, label, first=1)
        self.al_iterations += outer
        return dataclasses.replace(last, iterations=its, energy=self.energies()["total"],
                                   wall_time=time.perf_counter() - t0)

    def solve_step(self, label: str = "") -> NewtonResult:
        """:meth:`solve`, and if the result is not certified stable: perturb (seeded) and solve again (≤ 3×)."""
        res = self.solve(label)
        tries = 0
        while res.stable is False and self.opts.perturbation > 0 and tries < 3:
            tries += 1
            print0(f"  [{label}] converged to an unstable state ({res.negative_eigenvalues} negative pivots): "
                   f"adding the seeded perturbation and re-solving", comm=self.comm)
            self.perturb()
            r2 = self.solve(label + " re")
            res = dataclasses.replace(r2, iterations=res.iterations + r2.iterations)
        return res

    def continuation_s(self, target: float | None = None, step: float = 0.125, label: str = "s",
                       on_success: Callable | None = None, perturb_unstable: bool = True,
                       mirror: bool = False) -> list:
        """Continuation in s from its current value to ``target`` (adaptive; last good state kept).

        ``perturb_unstable=False`` follows the (symmetric) branch of the start even where it is
        unstable — used to certify the flat state on both sides of its stability threshold.
        ``mirror``: solve on the mirror-symmetric subspace (:meth:`mirror_newton`; implies no perturbation).
        """
        from nemablend.solver.continuation import continuation

        target = self.opts.s if target is None else target
        if mirror:
            step_fn = lambda lab: self.solve(lab, mirror=True)  # noqa: E731
        else:
            step_fn = self.solve_step if perturb_unstable else self.solve
        return continuation(lambda: step_fn(f"{label}={float(self.s.value):.4g}"), self.s, target,
                            state=[self.u, self.lam], step=step, min_step=step / 64,
                            on_success=on_success, label=label, comm=self.comm)

    def continuation_h(self, target: float, step: float, label: str = "h", on_success: Callable | None = None) -> list:
        """Continuation in the half-thickness h (a Constant of the scaled forms: no remeshing, no JIT).

        ``step`` is in units of h; e.g. from a converged state at h = 0.02 to 0.01 with step 0.005.
        """
        from nemablend.solver.continuation import continuation

        if not target > 0:
            raise SlabError(f"the half-thickness h must be positive (got {target})")
        return continuation(lambda: self.solve_step(f"{label}={float(self.h.value):.4g}"), self.h, target,
                            state=[self.u, self.lam], step=step, min_step=step / 64, on_success=on_success,
                            label=label, comm=self.comm)

    def inertia(self, kappa_factor: float = 1.0) -> tuple[int, int]:
        """Negative and null pivots of the AL Hessian at the current state (κ scaled by ``kappa_factor``).

        For κ large enough, the count equals that of the Hessian of the Lagrangian restricted to the
        linearised constraint (the certificate "strict local minimum on the constraint"); computing it
        at two κ tells whether κ is large enough.
        """
        k0 = float(self.kappa.value)
        self.kappa.value = k0 * kappa_factor
        try:
            return self.newton.inertia()
        finally:
            self.kappa.value = k0

    def flat_state(self, h: float, label: str = "", mirror: bool = False) -> dict:
        """Solve the flat (x₃-symmetric) branch at half-thickness h from the current flat state.

        No perturbation is added and Newton's saddle escape is off, so the iterates keep the mirror
        symmetry of mesh and start (up to round-off, which a shifted Newton on a saddle can amplify: the
        returned mid-surface z-span tells; the P3 flat runs start each h from the lifted flat 2D sheet to keep
        the path short). The certificate says whether the flat state is a strict local minimum. P2: the
        inertia is also computed at 10κ; equal counts show κ is large enough for the AL Hessian's inertia to
        be that of the Hessian on the constraint. P3: not computed (None) — its penalty also acts pointwise
        in the cells, where J − 1 ≠ 0, so 10κ changes the discrete model and adds 10κ(J − 1)J″, an
        indefinite term of a point that is not its equilibrium (measured: 3 negative pivots at 10κ on a
        flat state with 0 at κ); the P3 certificate is that of its own discrete energy, at κ.

        ``mirror``: solve on the mirror-symmetric subspace (:meth:`mirror_newton`: no buckling modes, a
        short quadratic path on either side of the threshold), then certify on the full space: the full
        residual (the constraint's reactions; must be at the Newton tolerance, else :class:`SlabError`)
        and the inertia of the full Hessian. The subspace inertia is reported beside it
        (``negative_eigenvalues_mirror``: must be 0 — a symmetric instability would be another story).
        """
        self.set_h(h)
        res = self.solve(label or f"flat h={h:.4g}", mirror=mirror)
        out: dict = {}
        if mirror:
            full = self.newton.residual_norm()
            if not full <= 10.0 * self.newton.opts.atol:
                raise SlabError(f"the mirror-symmetric flat state at h = {h:g} is not an equilibrium of the full "
                                f"problem: |R| = {full:.3e} > 10·atol = {10 * self.newton.opts.atol:.3e} "
                                "(the mid-plane reactions do not vanish: is the mesh mirror-symmetric?)")
            neg_sub, null_sub = res.negative_eigenvalues, res.zero_pivots
            neg, null = self.newton.inertia()
            out = {"mirror_subspace": True, "full_residual": float(full), "negative_eigenvalues_mirror": neg_sub,
                   "null_pivots_mirror": null_sub}
            res = dataclasses.replace(res, negative_eigenvalues=neg, zero_pivots=null,
                                      stable=bool(neg == 0 and null == 0))
        neg10 = self.inertia(10.0)[0] if self.opts.degree == 2 else None
        d, _, deff = self.diagnostics()
        zspan = float(np.ptp(deff[:, 2]))
        return {"h": float(h), "s": float(self.s.value), "negative_eigenvalues": res.negative_eigenvalues,
                "null_pivots": res.zero_pivots, "negative_eigenvalues_10kappa": neg10, "stable": res.stable,
                "newton_iterations": res.iterations, "energy": res.energy, "midsurface_z_span": zspan, **out}

    def dofs(self) -> dict[str, int]:
        """Global unknowns by field: the displacement ``u`` (scalar components) and the DG0 ``multiplier`` λ."""
        im = self.V.dofmap.index_map
        return {"u": int(im.size_global * self.V.dofmap.index_map_bs),
                "multiplier": int(self.Q.dofmap.index_map.size_global)}

    def destroy(self) -> None:
        self.newton.destroy()
        if self._mirror is not None:
            self._mirror.destroy()


# ====================================================================== driver
def ribbon_problem(length: float, size: float, layers: int, opts: SlabOptions, width: float = 1.0,
                   kind: str = "structured", comm=MPI.COMM_WORLD, y_levels=None, mirror: bool = True,
                   x_levels=None, size_field=None) -> SlabProblem:
    """The sphere-ribbon slab (or a segment of length ``length`` < ℓ) on a structured mesh.

    ``x_levels``/``y_levels``: explicit grid lines (grading, e.g. ``meshes.graded_levels``), overriding ``size``;
    ``size_field``: with ``kind="gmsh"``, the local target size as a function of (x, y) (isotropic grading).
    """
    from nemablend import meshes

    t0 = time.perf_counter()
    lv = {k: v for k, v in (("x_levels", x_levels), ("y_levels", y_levels), ("size_field", size_field)) if v is not None}
    md = meshes.ribbon_slab(length, width, size=size, layers=layers, h=1.0, kind=kind, comm=comm, mirror=mirror, **lv)
    tm = time.perf_counter() - t0
    prob = SlabProblem(md, "ribbon", opts)
    prob.timer.phases["mesh"] = tm
    prob.length, prob.width, prob.size = length, width, size
    return prob
