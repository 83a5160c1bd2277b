r"""The 2D reduced solver: the blended energy ``h f1 + h^3 f3`` of a sheet on its flat reference S.

Unknown: the deformation ``y: S -> R^3`` in a vector Lagrange space P_k (k = 2, 3) on a 2D mesh.
Energy (the paper's scaling, docs/outputs.md): ``E(y) = \int_S h f1(C) + h^3 f3(C, H, K, a1hat) dA``
with the densities of :mod:`forms.energies` (written once) and the kinematics of :mod:`forms.sheet`.

Curvature discretisation — lifted discrete Hessian (default, ``curvature="lifted"``)
------------------------------------------------------------------------------------
``y`` is only C^0, so the elementwise second gradient misses the jumps of ``grad y`` across
edges. The *lifted* Hessian ``H_h(y) ∈ Z = DG0^{3x2x2}`` is the L2 projection of the
distributional Hessian (:func:`forms.sheet.lifted_hessian_forms`):

.. math:: \int_S H_h : \tau = \sum_T \int_T \nabla^2 y : \tau - \sum_e \int_e \{\tau\} : ([\![\partial_n y]\!] n n)

and the discrete energy is simply

.. math:: E_h(y) = \int_S W(\nabla y, H_h(y)) + \sum_e \int_e \frac{\sigma \bar D}{2 h_e} |[\![\partial_n y]\!]|^2 .

H_h is a *fixed linear* map of y, ``H_h = P y`` (plus clamp data), with P = D^{-1} A and D the
diagonal DG0 mass: the Newton eliminates it by the chain rule (:class:`solver.newton.LinearAux`),
so E_h is minimised exactly — one energy, its gradient and Hessian, inertia control and the
stability certificate all apply, and no outer loop is needed beyond the AL multiplier. For P2,
``∫ M : δH_h`` (M = ∂W/∂L) reproduces the symmetric C0-IP consistency term with the cell-mean
moment, so the method is consistent for every σ > 0, and the penalty only adds coercivity.
Lifting into DG0 suits P2 (``grad grad y`` is P0 per cell); other degrees use the C0-IP below.
Why not symmetric C0-IP: see below (its kernels do not compile in practice).

Curvature discretisation — C^0 interior penalty (C0-IP) with a lagged consistency term
---------------------------------------------------------------------------------------
``y`` is only C^0, so the elementwise second gradient ``L_h = grad grad y`` misses the jumps of
``grad y`` across edges. With ``W(G, L)`` the energy density, ``M = dW/dL`` (3x2x2) and
``[[d_n y]]`` the jump of the normal derivative (tangential derivatives are continuous):

.. math:: E_h(y; \bar y) = \sum_T \int_T W(\nabla y, \nabla^2 y)
          - \sum_{e} \int_e \{M(\bar y)\}_{aij}\, [\![\partial_n y]\!]_a\, n_i n_j
          + \sum_e \int_e \frac{\sigma \bar D}{2 h_e} |[\![\partial_n y]\!]|^2,

over interior edges (and clamped boundary edges, with ``[[d_n y]] = d_n y - d_n g``), where
``\bar D = (16/3) h^3`` is the bending stiffness scale of f3 (``(2/3) 2 (8H^2)`` ≈ ``(8/3) b^2``)
and ``\bar y`` is the *lagged* state of the outer loop (``\bar y <- y`` until it stops changing).
At the fixed point ``\bar y = y`` the discrete equations are

    ``Σ_T ∫ DW[v] - Σ_e ∫ {M(y)}:([[d_n v]] n n) + Σ_e ∫ σ D/h_e [[d_n y]].[[d_n v]] = 0``:

elementwise integration by parts of the first term produces exactly ``+Σ_e ∫ {M}:([[d_n v]] n n)``
for a smooth y, so the exact solution satisfies them (consistency, Galerkin orthogonality) for
every σ. This is the *incomplete* interior-penalty form (IIPG-type: the symmetrising term
``-∫{δM[v]}:([[d_n y]] n n)``, which vanishes on smooth y, is left out). Why not the symmetric form
(the full ``ufl.derivative`` of ``-∫{M(y)}:...``)? Its Hessian needs third derivatives of W on
facets: FFCx produced a 5.4 MB C kernel for the *residual* alone, which took 8 min to compile
even at -O0 (measured). With the lag, every inner problem is still a pure minimisation whose
residual and Hessian are ``ufl.derivative`` of one energy (the lagged term is linear in y).
``W`` is a quadratic polynomial in ``L`` (``H``, ``a1hat``, ``grad J`` linear, ``K`` quadratic),
so ``M_aij n_i n_j = (W(L + e_a n n) − W(L − e_a n n))/2`` exactly: no symbolic ``ufl.diff``.
Expected rates for P_k: broken-H^2 error O(mesh^{k-1}); the penalty-only variant
(``curvature="penalty"``: no consistency term) is inconsistent and kept only as a baseline.

The constraint det C = 1 (the paper's model) — augmented Lagrangian
---------------------------------------------------------------------
Outer loop k: minimise ``E_h + \int λ_k g + (γ/2)||g - P_Q g||^2 + (κ/2)||P_Q g||^2`` (all times the
membrane stiffness 2h), ``g = det C - 1``, with the shared inertia-controlled Newton (every inner
problem is a pure minimisation: 0 negative pivots expected, the stability certificate keeps its
meaning), then ``λ_{k+1} = λ_k + κ P_Q g`` with P_Q the L2 projection onto the multiplier space Q
(DG0: P2–P0 is an inf-sup stable pair for 2D incompressibility). At the fixed point ``P_Q g = 0``:
the discrete constraint ``\int_T (det C - 1) = 0`` on every cell holds to the AL tolerance, while
``(γ/2)||g - P_Q g||^2`` remains as a consistent stabilisation (it vanishes on the exact solution).
The adaptive κ acts on the cell means only (``al_penalty = "cell-mean"``, default; the square of cell
means is assembled by :class:`CellMeanPenalty`), the weight γ of the intra-cell part is fixed, so the
fixed point does not depend on κ. ``al_penalty = "pointwise"`` is the earlier ``(κ/2)\int g^2``
(γ = κ): its fixed point moves with κ, and its prestress ``κ g D²g`` buckled the spiral's flat state
at κ = 1000 (docs/gallery.md). A pure penalty would leave ``g = O(1/κ)``; a saddle-point u–p Newton
could not reach the curved branch (feasibility-facts.md).

Rigid motions: a 3-2-1 point support (point A: 3 components; B: the 2 components normal to the
start chord AB; C: the component normal to the start plane ABC); the constrained values are those
of A, so every rigid placement of every shape is admissible and the support exerts no force on a
self-equilibrated sheet (statically determinate).

Symmetry breaking: :func:`solver.problem.perturbation` (shared with the slab) — a smooth out-of-plane field ``ε Σ a_ij P_i(ξ) P_j(η)``
(Legendre polynomials up to total degree 3 on the bounding box, coefficients from a seeded
``numpy.random.default_rng``): mesh- and rank-independent, reproducible.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from nemablend.forms import energies
from nemablend.forms import sheet as kin
from nemablend import compat
from nemablend.solver.mpiutils import allmax, assemble_scalar, assemble_scalars, print0
from nemablend.solver.newton import ExtraTerm, InertiaNewton, NewtonOptions, NewtonResult
from nemablend.solver.problem import outer_loop, perturbation, support_components

#: model names of the CLI/demo → (energies model, constrained?, bending?)
MODELS = {
    "blended": (energies.AREA_PRESERVING, True, True),
    "blended-free": (energies.FREE_THICKNESS, False, True),
    "stretch": (energies.AREA_PRESERVING, True, False),
    "stretch-free": (energies.FREE_THICKNESS, False, False),
    #: the free-thickness model with the fibre tilt relaxed (docs/theory.md): f3 without the ∇J artefact
    "blended-free-relaxed": (energies.FREE_THICKNESS_RELAXED, False, True),
}


#: curvature discretisations (see the module doc)
CURVATURES = ("auto", "lifted", "c0ip", "penalty")

#: the AL penalty of det C = 1: "pointwise" (κ/2)(2h)∫g² with the cells' full rule, or "cell-mean"
#: (κ/2)(2h) Σ_T |T| (P_Q g)_T² + (γ/2)(2h)‖g − P_Q g‖² (the adaptive κ acts on the cell means only,
#: a fixed γ = ``al_intra_kappa`` on the intra-cell part: the AL fixed point is independent of κ)
AL_PENALTIES = ("pointwise", "cell-mean")


class Sheet2DError(ValueError):
    """Bad input to the 2D solver (the message names the problem)."""


@dataclasses.dataclass
class Sheet2DOptions:
    """Parameters of a 2D sheet problem (defaults: see benchmarks/bench_sheet2d.py)."""

    model: str = "blended"  #: a key of :data:`MODELS`
    h: float = 0.01  #: half-thickness (spec scaling: the sheet is 2h thick)
    s0: float = 0.5
    s: float = 1.0
    degree: int = 2  #: Lagrange degree of y (2 or 3)
    curvature: str = "auto"  #: "lifted" (lifted Hessian), "c0ip" (lagged moment), "penalty" (baseline); auto: lifted for P2, c0ip otherwise
    penalty: float | None = None  #: σ (dimensionless); None: 8 (P2), 8·(k/2)^2 (Pk) — see benchmark
    quadrature_degree: int | None = None  #: cells and facets; None: 2k (explicit, see benchmark)
    director: str = "ribbon"  #: "ribbon" or "uniform"
    director_angle: float = 0.0
    al_kappa: float = 10.0  #: first AL penalty, relative to the membrane stiffness 2h (docs/solver2d.md)
    al_kappa_max: float = 1000.0  #: the penalty grows x10 (up to this) when a loop cuts the violation < 4x
    al_tol: float = 1e-9  #: on max_T |P_Q g| (the discrete constraint), absolute
    al_max: int = 40  #: outer loops (AL updates and moment lagging)
    lag_tol: float = 1e-9  #: outer-loop tolerance on the lagged state's change (relative)
    inexact_rtol: float = 0.0  #: >0: inner Newton rtol = min(inexact_rtol, constraint violation) (inexact AL)
    multiplier: tuple = ("DG", 0)  #: multiplier space Q of the AL
    al_penalty: str = "cell-mean"  #: a key of :data:`AL_PENALTIES` ("cell-mean" needs the DG0 multiplier; docs/solver2d.md)
    #: "cell-mean": the fixed weight γ of the intra-cell part (g − P_Q g)², relative to 2h; None: al_kappa.
    #: 0 leaves the intra-cell part free, which the area-preserving f1 (minimal at C = 0 off the
    #: constraint) does not control: the inner Newton then creeps (measured, docs/solver2d.md)
    al_intra_kappa: float | None = None
    prefix: str = "sheet2d_"  #: PETSc options prefix (unique per problem)
    newton: NewtonOptions | None = None

    def validate(self) -> None:
        """Raise :class:`Sheet2DError` naming the first bad parameter."""
        if self.model not in MODELS:
            raise Sheet2DError(f"model must be one of {sorted(MODELS)}, got {self.model!r}")
        if not (self.h > 0 and np.isfinite(self.h)):
            raise Sheet2DError(f"the half-thickness h must be positive, got h = {self.h}")
        if not self.s0 > -1:
            raise Sheet2DError(f"s0 must be > -1 (chain step-length ratio r0 = s0 + 1 > 0), got s0 = {self.s0}")
        if not self.s > -1:
            raise Sheet2DError(f"s must be > -1, got s = {self.s}")
        if self.degree not in (2, 3, 4):
            raise Sheet2DError(f"degree must be 2, 3 or 4 (C0-IP needs k >= 2), got {self.degree}")
        if self.curvature not in CURVATURES:
            raise Sheet2DError(f"curvature must be one of {CURVATURES}, got {self.curvature!r}")
        if self.curvature == "lifted" and self.degree != 2:
            raise Sheet2DError(f"curvature 'lifted' is implemented for degree 2 (DG0 lifting), got degree {self.degree}")
        if self.director not in ("ribbon", "uniform"):
            raise Sheet2DError(f"director must be 'ribbon' or 'uniform', got {self.director!r}")
        if self.al_kappa <= 0:
            raise Sheet2DError(f"al_kappa must be positive, got {self.al_kappa}")
        if self.al_kappa_max < self.al_kappa:
            raise Sheet2DError(f"al_kappa_max ({self.al_kappa_max}) must be >= al_kappa ({self.al_kappa})")
        if self.al_penalty not in AL_PENALTIES:
            raise Sheet2DError(f"al_penalty must be one of {AL_PENALTIES}, got {self.al_penalty!r}")
        if self.al_intra_kappa is not None and not 0 <= self.al_intra_kappa <= self.al_kappa:
            raise Sheet2DError(f"al_intra_kappa must be in [0, al_kappa = {self.al_kappa}], got {self.al_intra_kappa}")
        if self.al_penalty == "cell-mean" and tuple(self.multiplier) != ("DG", 0):
            raise Sheet2DError(f"al_penalty 'cell-mean' needs the DG0 multiplier (diagonal mass), got {self.multiplier}")


def check_mesh(msh) -> None:
    """Raise :class:`Sheet2DError` unless ``msh`` is a usable 2D triangle mesh of a flat domain."""
    if msh.topology.dim != 2:
        raise Sheet2DError(f"the 2D solver needs a 2D mesh of the flat reference domain, got tdim = {msh.topology.dim}")
    name = compat._cell_name(msh)
    if "triangle" not in str(name):
        raise Sheet2DError(f"the 2D solver needs a triangle mesh, got {name}")
    if compat.mesh_cell_count(msh) == 0:
        raise Sheet2DError("the mesh has no cells")
    x = msh.geometry.x
    if x.shape[1] > 2 and msh.comm.allreduce(float(np.abs(x[:, 2]).max(initial=0.0)), op=MPI.MAX) > 1e-12:
        raise Sheet2DError("the reference mesh must lie in the plane z = 0 (pose the problem on the flat S)")
    # degenerate (zero-area) cells make C^{-1} and the penalty's 1/h_e blow up
    V0 = compat.function_space(msh, "DG", 0)
    one = dolfinx.fem.Function(V0)
    area = compat.form(ufl.TestFunction(V0) * ufl.dx(domain=msh))
    a = dolfinx.fem.petsc.assemble_vector(area)
    amin = msh.comm.allreduce(float(a.array.min(initial=np.inf)), op=MPI.MIN)
    atot = msh.comm.allreduce(float(a.array.sum()), op=MPI.SUM)
    a.destroy()
    del one
    ncell = compat.mesh_cell_count(msh)
    if not amin > 1e-10 * atot / ncell:
        raise Sheet2DError(f"the mesh has degenerate cells (smallest area {amin:.3e}, mean {atot / ncell:.3e})")


class Sheet2D:
    """A 2D blended-sheet problem on a flat triangle mesh of S (the interface :class:`solver.problem.Problem`).

    Args:
        msh: 2D triangle mesh of the reference domain S (in the plane z = 0).
        opts: :class:`Sheet2DOptions`.
        clamp: optional clamped boundary ``(facet_tags, tag, g)``: position and slope of y are
            prescribed by the UFL 3-vector ``g(x)`` there (positions strongly, slopes by the
            C0-IP/Nitsche boundary terms). Used by the cylinder convergence test.
        support: three reference points (A, B, C) of the 3-2-1 support, or None (no support:
            a clamp, or the caller's own bcs, must remove rigid motions).
        director: the imprinted director as a callable ``x -> UFL 2-vector`` of the reference
            coordinates (overrides ``opts.director``; evaluated at the quadrature points).
        activation: a target field ``x -> UFL scalar`` s(x); the activation is then
            ``s0 + t (s(x) - s0)`` with the ramp ``t`` (a Constant, 0 → 1, continued like s), and
            ``opts.s`` is unused. None: the uniform activation ``opts.s`` (the Constant ``s``).
        held_ends: the edges x = min and x = max of S keep the start's y₁ (rollers: the sheet's
            length is held, the edges slide in y₂ and y₃). The three points then remove only the
            rigid motions the rollers leave: A holds y₂ and y₃, B and C hold y₃. The start is not moved.
    """

    def __init__(self, msh, opts: Sheet2DOptions, clamp: tuple | None = None,
                 support: Sequence[Sequence[float]] | None = None, director=None, activation=None,
                 held_ends: bool = False) -> None:
        opts.validate()
        check_mesh(msh)
        self.msh, self.opts, self.comm = msh, opts, msh.comm
        #: one record per outer loop of every solve (:class:`solver.problem.Problem`)
        self.history: list[dict] = []
        self._n_solves = 0
        t0 = time.perf_counter()
        k = opts.degree
        self.qdeg = opts.quadrature_degree or 2 * k
        sigma = opts.penalty if opts.penalty is not None else 8.0 * (k / 2.0) ** 2
        self.V = compat.function_space(msh, "Lagrange", k, (3,))
        self.y = dolfinx.fem.Function(self.V, name="y")
        self.x = ufl.SpatialCoordinate(msh)
        em, self.constrained, self.bending = MODELS[opts.model]
        self.energy_model = em
        # every parameter that may change is a Constant (no recompilation, continuation in s or h)
        c = lambda v: dolfinx.fem.Constant(msh, PETSc.ScalarType(v))  # noqa: E731
        self.h, self.s0, self.s = c(opts.h), c(opts.s0), c(opts.s)
        self.sigma, self.kappa = c(sigma), c(opts.al_kappa)
        self.m = director(self.x) if director is not None else kin.director_ufl(opts.director, self.x, opts.director_angle)
        #: the activation ramp of a patterned s(x) (1: the target field)
        self.t = c(1.0)
        self.s_field = activation(self.x) if activation is not None else None
        self.s_ufl = self.s if self.s_field is None else self.s0 + self.t * (self.s_field - self.s0)
        dx = ufl.dx(domain=msh, metadata={"quadrature_degree": self.qdeg})
        dS = ufl.dS(domain=msh, metadata={"quadrature_degree": self.qdeg})
        self.dx = dx

        G = ufl.grad(self.y)
        #: the curvature discretisation in use ("auto" resolved: lifted for P2, c0ip otherwise)
        self.curvature = opts.curvature if opts.curvature != "auto" else ("lifted" if k == 2 else "c0ip")
        self.lifted = self.bending and self.curvature == "lifted"
        if self.lifted:  # the lifted discrete Hessian z = P y + z0, eliminated in the Newton
            self.Z = compat.function_space(msh, "DG", k - 2, (kin.HESSIAN_COMPONENTS,))
            self.z = dolfinx.fem.Function(self.Z, name="lifted_hessian")
            L = kin.hessian_from_components(self.z)
        else:
            L = ufl.grad(G)
        self.L = L  #: the discrete second gradient used by the energy (and the diagnostics)
        self._clamp = clamp
        W = self.density(G, L)
        E = W["total"] * dx
        self.y_lag = dolfinx.fem.Function(self.V, name="y_lagged")
        if self.bending:
            n = ufl.FacetNormal(msh)
            he = ufl.avg(ufl.CellDiameter(msh))
            Dbar = (16.0 / 3.0) * self.h ** 3
            jn = ufl.dot(ufl.jump(G), n("+"))  # [[d_n y]] (3-vector); tangential parts are continuous
            if self.curvature == "c0ip":
                # consistency term -{M(y_lag)}:([[d_n y]] n n): moment lagged (see the module doc)
                tp = self.moment_nn(ufl.grad(self.y_lag)("+"), ufl.grad(ufl.grad(self.y_lag))("+"), n("+"))
                tm = self.moment_nn(ufl.grad(self.y_lag)("-"), ufl.grad(ufl.grad(self.y_lag))("-"), n("+"))
                E += -0.5 * ufl.dot(tp + tm, jn) * dS
            E += 0.5 * self.sigma * Dbar / he * ufl.dot(jn, jn) * dS
            if clamp is not None:
                ftags, tag, g = clamp
                ds = ufl.ds(domain=msh, subdomain_data=ftags, subdomain_id=tag,
                            metadata={"quadrature_degree": self.qdeg})
                hb = ufl.CellDiameter(msh)
                jb = ufl.dot(G - ufl.grad(g), n)
                if self.curvature == "c0ip":
                    tb = self.moment_nn(ufl.grad(self.y_lag), ufl.grad(ufl.grad(self.y_lag)), n)
                    E += -ufl.dot(tb, jb) * ds
                E += 0.5 * self.sigma * Dbar / hb * ufl.dot(jb, jb) * ds
        self.E_physical = E
        self.g = ufl.det(kin.stretch_tensor(G)) - 1.0
        if self.constrained:
            Q = compat.function_space(msh, opts.multiplier[0], opts.multiplier[1])
            self.Q = Q
            self.lam = dolfinx.fem.Function(Q, name="lambda")
            if opts.al_penalty == "cell-mean":
                # (κ/2)(2h) Σ_T |T| (P_Q g)²: the forms carry ∫ κ 2h Pg g with Pg = P_Q g a frozen DG0
                # Function (their derivative is the true gradient); CellMeanPenalty refreshes Pg and adds
                # the energy correction and the low-rank Hessian (see its doc)
                # = (γ/2)(2h)∫g² + ((κ−γ)/2)(2h)‖P_Q g‖² (∫g² = ‖P_Q g‖² + ‖g − P_Q g‖², same rule)
                self.pg = dolfinx.fem.Function(Q, name="cell_mean_g")
                gam = opts.al_kappa if opts.al_intra_kappa is None else opts.al_intra_kappa
                self.gamma = c(gam)
                E_al = E + ((self.lam + (self.kappa - self.gamma) * 2 * self.h * self.pg) * self.g
                            + 0.5 * self.gamma * 2 * self.h * self.g ** 2) * dx
            else:
                E_al = E + (self.lam * self.g + 0.5 * self.kappa * 2 * self.h * self.g ** 2) * dx
            q, p = ufl.TestFunction(Q), ufl.TrialFunction(Q)
            self._gproj_rhs = compat.form(self.g * q * dx)
            self._mass_Q = compat.form(p * q * ufl.dx(domain=msh))
            Mq = dolfinx.fem.petsc.assemble_matrix(self._mass_Q)
            Mq.assemble()
            self._gproj = dolfinx.fem.Function(Q)
            self._ksp_Q = PETSc.KSP().create(self.comm)
            self._ksp_Q.setOperators(Mq)
            self._ksp_Q.setType("cg")
            self._ksp_Q.getPC().setType("jacobi")
            self._ksp_Q.setTolerances(rtol=1e-14, atol=1e-300)
            self._Mq = Mq
        else:
            E_al = E
        self.E_total = E_al
        # bcs: clamp positions strongly; 3-2-1 support
        self.bcs: list = []
        if clamp is not None:
            ftags, tag, g = clamp
            gfun = dolfinx.fem.Function(self.V)
            compat.interpolate(gfun, g)
            msh.topology.create_connectivity(1, 2)
            dofs = dolfinx.fem.locate_dofs_topological(self.V, 1, ftags.find(tag))
            self.bcs.append(dolfinx.fem.dirichletbc(gfun, dofs))
            self._gfun = gfun
        self.support_points = support
        self.held_ends = held_ends
        if held_ends and support is None:
            raise Sheet2DError("held ends need the three support points that remove the remaining rigid motions")
        self.timings = {"setup": time.perf_counter() - t0}
        # the h the multiplier belongs to (see set_h): None is the h Constant's current value
        self._lam_h: float | None = None
        self.symmetry = None  #: the symmetry class solved in (:meth:`restrict_to_symmetry`), or None
        self._solved_h: float | None = None  # the h of the last converged solve
        self._forms()

    # ------------------------------------------------------------------ model
    def density(self, G, L) -> dict:
        """Energy density terms at (G, L) = (grad y, grad grad y): stretching, bending, total."""
        C, H, K, a1hat = kin.curvatures(G, L, self.m)
        em = self.energy_model
        # the bounded extension off det C = 1 (the same on it; the paper's own for s >= 0): see the density's docs
        f1 = energies.stretching_density_f1(C, self.m, self.s0, self.s_ufl, model=em, bounded=True)
        out = {"stretching": self.h * f1, "C": C, "H": H, "K": K, "a1hat": a1hat}
        if self.bending:
            gradJ = None
            if em in (energies.FREE_THICKNESS, energies.FREE_THICKNESS_RELAXED):
                gradJ = self.grad_area_stretch(G, L)
            f3 = energies.bending_density_f3(C, self.m, H, K, a1hat, self.s0, self.s_ufl, model=em, gradJ=gradJ)
            out["bending"] = self.h ** 3 * f3
            out["total"] = out["stretching"] + out["bending"]
        else:
            out["bending"] = 0 * self.h
            out["total"] = out["stretching"]
        return out

    def bending_density(self, G, L):
        """``h^3 f3`` at (G, L) (the only part of the density that depends on L)."""
        C, H, K, a1hat = kin.curvatures(G, L, self.m)
        em = self.energy_model
        gradJ = (self.grad_area_stretch(G, L)
                 if em in (energies.FREE_THICKNESS, energies.FREE_THICKNESS_RELAXED) else None)
        return self.h ** 3 * energies.bending_density_f3(C, self.m, H, K, a1hat, self.s0, self.s_ufl,
                                                         model=em, gradJ=gradJ)

    def moment_nn(self, G, L, n):
        """``t_a = M_aij n_i n_j`` with ``M = dW/dL``: since W is quadratic in L,
        ``t_a = (W(L + e_a n n) - W(L - e_a n n))/2`` exactly (no symbolic differentiation)."""
        comps = []
        for a in range(3):
            ea = ufl.as_vector([1.0 if c == a else 0.0 for c in range(3)])
            i, j, k = ufl.indices(3)
            D = ufl.as_tensor(ea[i] * n[j] * n[k], (i, j, k))
            comps.append((self.bending_density(G, L + D) - self.bending_density(G, L - D)) / 2)
        return ufl.as_vector(comps)

    @staticmethod
    def grad_area_stretch(G, L):
        """``grad J`` with ``J = |y_,1 x y_,2|``: ``d_k J = nu . (y_,1k x y_,2 + y_,1 x y_,2k)``."""
        g1 = ufl.as_vector([G[a, 0] for a in range(3)])
        g2 = ufl.as_vector([G[a, 1] for a in range(3)])
        nu = kin.unit_normal(G)
        comps = []
        for kk in range(2):
            l1 = ufl.as_vector([L[a, 0, kk] for a in range(3)])
            l2 = ufl.as_vector([L[a, 1, kk] for a in range(3)])
            comps.append(ufl.dot(nu, ufl.cross(l1, g2) + ufl.cross(g1, l2)))
        return ufl.as_vector(comps)

    def _forms(self) -> None:
        t0 = time.perf_counter()
        o = self.newton_options()
        G = ufl.grad(self.y)
        W = self.density(G, self.L)
        self._E_parts = {name: compat.form(W[name] * self.dx) for name in ("stretching", "bending")}
        self._E_phys = compat.form(self.E_physical)
        self._g_l2 = compat.form(self.g ** 2 * self.dx)
        self._newton: InertiaNewton | None = None
        self._newton_opts = o
        self.timings["compile_aux"] = time.perf_counter() - t0

    def newton_options(self) -> NewtonOptions:
        o = dataclasses.replace(self.opts.newton) if self.opts.newton else NewtonOptions()
        o.prefix = self.opts.prefix
        return o

    @property
    def newton(self) -> InertiaNewton:
        """The shared Newton on the (augmented) energy, compiled on first use."""
        if self._newton is None:
            t0 = time.perf_counter()
            aux = self._lifting() if self.lifted else None
            extra = None
            if self.constrained and self.opts.al_penalty == "cell-mean":
                self._cell_mean = CellMeanPenalty(self)
                extra = self._cell_mean.term()
            self._newton = InertiaNewton(self.E_total, self.y, self.bcs, options=self._newton_opts, aux=aux,
                                         extra=extra, subspace=self.symmetry.B if self.symmetry is not None else None)
            self.timings["compile"] = time.perf_counter() - t0
        return self._newton

    def _lifting(self):
        """The lifting ``z = D^{-1}(A y + r)`` (:func:`forms.sheet.lifted_hessian_forms`) as PETSc
        matrices; D (the DG0 mass) is diagonal, so P = D^{-1} A is as sparse as A."""
        from nemablend.solver.newton import LinearAux

        msh, q = self.msh, 2 * self.opts.degree - 2
        tau, dy = kin.hessian_from_components(ufl.TestFunction(self.Z)), ufl.TrialFunction(self.V)
        n = ufl.FacetNormal(msh)
        dxq = ufl.dx(domain=msh, metadata={"quadrature_degree": q})
        dSq = ufl.dS(domain=msh, metadata={"quadrature_degree": q})
        dsc, g = None, None
        if self._clamp is not None:
            ftags, tag, g = self._clamp
            dsc = ufl.ds(domain=msh, subdomain_data=ftags, subdomain_id=tag, metadata={"quadrature_degree": q})
        a, r = kin.lifted_hessian_forms(dy, tau, n, dxq, dSq, dsc, g)
        af = compat.form(a)
        mats = []
        for bcs in ([], self.bcs):  # P (to evaluate z) and P_bc (columns of bc dofs removed)
            A = dolfinx.fem.petsc.assemble_matrix(af, bcs=bcs)
            A.assemble()
            mats.append(A)
        ones = ufl.as_tensor([[[1.0, 1.0], [1.0, 1.0]]] * 3)  # same pairing as a: D is the mass of Z
        d = dolfinx.fem.petsc.assemble_vector(compat.form(ufl.inner(ones, tau) * ufl.dx(domain=msh)))
        d.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        d.reciprocal()
        for A in mats:
            A.diagonalScale(L=d)
        z0 = None
        if r is not None:
            z0 = dolfinx.fem.petsc.assemble_vector(compat.form(r))
            z0.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            z0.pointwiseMult(z0, d)
        d.destroy()
        self._lift_objs = mats + ([z0] if z0 is not None else [])
        return LinearAux(self.z, mats[0], mats[1], z0)

    def update_lifting(self) -> None:
        """Bring the lifted Hessian z up to date with y (after changing y by hand)."""
        if self.lifted:
            self.y.x.scatter_forward()
            self.newton._update_aux()


    # ------------------------------------------------------------------ start and support
    def set_start(self, f: Callable[[np.ndarray], np.ndarray], perturb: float = 0.0, seed: int = 2026) -> None:
        """Interpolate the start ``f(x) -> (3, N)`` plus the seeded out-of-plane perturbation.

        With a 3-2-1 support, the start is first moved rigidly so that the chord AB is along an
        axis and the plane ABC normal to another (so the support's components are axis-aligned),
        and then the support's bcs are built from it.
        """
        xg = self.msh.geometry.x
        bbox = (self.comm.allreduce(float(xg[:, 0].min()), op=MPI.MIN), self.comm.allreduce(float(xg[:, 0].max()), op=MPI.MAX),
                self.comm.allreduce(float(xg[:, 1].min()), op=MPI.MIN), self.comm.allreduce(float(xg[:, 1].max()), op=MPI.MAX))
        Rot, t = np.eye(3), np.zeros(3)
        if self.support_points is not None and not self.held_ends:
            P = np.array([[p[0], p[1], 0.0] for p in self.support_points]).T
            Y = np.asarray(f(P), dtype=float)  # (3, 3): columns A, B, C
            e1 = Y[:, 1] - Y[:, 0]
            e1 /= np.linalg.norm(e1)
            e3 = np.cross(e1, Y[:, 2] - Y[:, 0])
            if np.linalg.norm(e3) < 1e-8:
                raise Sheet2DError("the 3-2-1 support points are collinear in the start configuration")
            e3 /= np.linalg.norm(e3)
            e2 = np.cross(e3, e1)
            # rows: where e1 → e_Y, e2 → -e_X, e3 → e_Z (keeps a flat start (x, y, 0) with AB ∥ y unrotated)
            Rot = np.array([-e2, e1, e3])
            t = -Rot @ Y[:, 0] + np.array([P[0, 0], P[1, 0], 0.0])

        def start(x):
            val = Rot @ np.asarray(f(x), dtype=float) + t[:, None]
            if perturb:
                val[2] += perturbation(x, perturb, seed, bbox)
            return val

        self.y.interpolate(start)
        self.y.x.scatter_forward()
        self._start = start
        if self.support_points is not None:
            A0 = start(np.array([[p] for p in self.support_points[0]] + [[0.0]]))[:, 0]
            self._support_bcs(A0, bbox)

    def _support_bcs(self, A0: np.ndarray, bbox: tuple[float, float, float, float]) -> None:
        """3-2-1 support: A all of (X, Y, Z); B: X and Z (the chord AB is along Y); C: Z.

        With held ends: the start's y₁ on the edges x = bbox[0] and x = bbox[1]; A: Y and Z; B, C: Z
        (B above A in y, C beside it in x: no rotation about the x or the y axis).
        """
        if self._newton is not None:
            raise RuntimeError("set the start (and the support) before the first solve")
        fixed = list(enumerate(support_components(1, self.held_ends)))  # the chord AB is along y
        self.bcs = [bc for bc in self.bcs if not getattr(bc, "_nb_support", False)]
        if self.held_ends:
            Vx, _ = compat.collapse(self.V.sub(0))
            x0, x1 = bbox[0], bbox[1]
            tol = 1e-10 * max(1.0, abs(x1 - x0))
            dofs = dolfinx.fem.locate_dofs_geometrical(
                (self.V.sub(0), Vx), lambda x: np.isclose(x[0], x0, atol=tol) | np.isclose(x[0], x1, atol=tol))
            val = dolfinx.fem.Function(Vx)
            val.interpolate(lambda x: self._start(x)[0])
            self.bcs.append(dolfinx.fem.dirichletbc(val, dofs, self.V.sub(0)))
        for ip, comps in fixed:
            px, py = self.support_points[ip]
            for ci in comps:
                Vi, _ = compat.collapse(self.V.sub(ci))
                dofs = dolfinx.fem.locate_dofs_geometrical(
                    (self.V.sub(ci), Vi), lambda x, px=px, py=py: np.isclose(x[0], px) & np.isclose(x[1], py))
                n = self.comm.allreduce(len(dofs[1]), op=MPI.SUM)
                if n == 0:
                    raise Sheet2DError(f"3-2-1 support point ({px}, {py}) is not a mesh vertex")
                val = dolfinx.fem.Function(Vi)
                val.x.array[:] = A0[ci]
                bc = dolfinx.fem.dirichletbc(val, dofs, self.V.sub(ci))
                self.bcs.append(bc)

    def restrict_to_symmetry(self, n: int, reflections: bool = True) -> None:
        """Solve within the D_n- (or C_n-) invariant states from now on (``solver/symmetry.py``): the
        start is symmetrised (the group average of y), and the Newton, built at the first solve, steps
        in the class's basis. A free sheet only (no support: the class holds its own rigid motions, the z
        of one orbit and, for C_n, the azimuthal component of another); the mesh must be invariant. Saddle escapes are off (they act on the full space)."""
        from nemablend.solver.symmetry import dihedral_basis, symmetrise

        if self._newton is not None:
            raise RuntimeError("restrict to a symmetry class before the first solve")
        if self.bcs:
            raise Sheet2DError("a symmetry class is solved on a free sheet (no support or clamp)")
        self.symmetry = dihedral_basis(self.V, n, reflections)
        symmetrise(self.y, self.symmetry)
        self._newton_opts.escape_saddles = False

    # ------------------------------------------------------------------ solving
    def constraint_residual(self) -> dict:
        """``det C - 1``: L2 norm, max over cells of |P_Q g| (the discrete constraint) and pointwise max."""
        l2 = np.sqrt(max(assemble_scalar(self._g_l2, self.comm), 0.0))
        out = {"l2": l2}
        if self.constrained:
            self._project_g()
            out["projected_max"] = allmax(float(np.abs(self._gproj.x.array).max(initial=0.0)), self.comm)
        gmax = dolfinx.fem.Function(compat.function_space(self.msh, "DG", 2 * self.opts.degree - 2))
        compat.interpolate(gmax, self.g)
        out["max"] = allmax(float(np.abs(gmax.x.array).max(initial=0.0)), self.comm)
        return out

    def _project_g(self) -> None:
        b = dolfinx.fem.petsc.assemble_vector(self._gproj_rhs)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._ksp_Q.solve(b, compat.petsc_vec(self._gproj))
        self._gproj.x.scatter_forward()
        b.destroy()

    def solve(self, label: str = "sheet2d", relax: float = 1.0, max_outer: int | None = None) -> NewtonResult:
        """Minimise: outer loop (AL multiplier update and/or lagged C0-IP moment) around the Newton.

        Each outer iteration k: ``y_lag <- y_lag + relax (y - y_lag)`` (``y_lag <- y`` at the first, and
        at every one when ``relax = 1``); the Newton minimises the inner energy; then
        ``λ <- λ + κ P_Q g``. Stops when ``max|P_Q g| <= al_tol`` and the lag change
        ``max|y - y_lag| <= lag_tol (1 + max|y|)``. Returns the last Newton result with
        ``iterations`` summed over the outer loop; ``self.history`` records every loop.

        Args:
            relax: θ of the moment lag. Near the flat-to-curved transition the plain lag (θ = 1) can
                cycle between two states (measured: the lag change stayed at 2.87e-2 for 40 loops at
                h = 0.02); θ < 1 makes the fixed point attractive. The fixed point (y_lag = y) and so
                the solution are the same.
            max_outer: outer loops allowed (None: ``opts.al_max``).
        Raises:
            NewtonError: the Newton failed, or the outer loop did not converge in the loops allowed.
        """
        if not 0 < relax <= 1:
            raise Sheet2DError(f"relax must be in (0, 1], got {relax}")
        n_outer = self.opts.al_max if max_outer is None else max_outer
        newton = self.newton
        lagged = self.bending and self.curvature == "c0ip"
        solve_index, self._n_solves = self._n_solves, self._n_solves + 1
        self.kappa.value = self.opts.al_kappa  # every solve starts from the smallest penalty
        kap = float(self.kappa.value) * 2 * float(self.h.value)
        viol = 0.0
        rtol0 = newton.opts.rtol
        if self.constrained:
            self._project_g()
            viol = allmax(float(np.abs(self._gproj.x.array).max(initial=0.0)), self.comm)
        st = {"viol": viol, "viol_prev": np.inf, "change": 0.0, "kap": kap, "used_rtol": rtol0}

        def inner(k: int) -> NewtonResult:
            if lagged:
                if k == 0 or relax == 1.0:
                    self.y_lag.x.array[:] = self.y.x.array
                else:
                    self.y_lag.x.array[:] += relax * (self.y.x.array - self.y_lag.x.array)
                self.y_lag.x.scatter_forward()
            # inexact outer loop: while the constraint is far off, the inner solve need not be
            # tight (rtol follows the violation); the last loops run at the full tolerance
            st["used_rtol"] = max(rtol0, min(self.opts.inexact_rtol, st["viol"])) if self.opts.inexact_rtol else rtol0
            newton.opts.rtol = st["used_rtol"]
            try:
                return newton.solve(f"{label} outer {k}")
            finally:
                newton.opts.rtol = rtol0

        def check(k: int, res: NewtonResult) -> tuple[bool, dict]:
            if lagged:
                ymax = allmax(float(np.abs(self.y.x.array).max(initial=0.0)), self.comm)
                st["change"] = allmax(float(np.abs(self.y.x.array - self.y_lag.x.array).max(initial=0.0)),
                                      self.comm) / (1 + ymax)
            if self.constrained:
                self._project_g()
                st["viol"] = allmax(float(np.abs(self._gproj.x.array).max(initial=0.0)), self.comm)
            viol, change = st["viol"], st["change"]
            print0(f"[{label}] outer {k}: {res.iterations} Newton its, max|P_Q(det C - 1)| = {viol:.3e}, "
                   f"lag change {change:.3e}", comm=self.comm)
            # converged loosely (an inexact inner solve that still moved): one more loop at the full tolerance
            done = (viol <= self.opts.al_tol and change <= self.opts.lag_tol
                    and not (st["used_rtol"] > rtol0 and res.iterations > 0))
            return done, {"newton_iterations": res.iterations, "projected_max": viol, "kappa": float(self.kappa.value),
                          "lag_change": change, "energy": res.energy, "stable": res.stable}

        def update(k: int) -> None:
            viol = st["viol"]
            if self.constrained and viol > self.opts.al_tol:  # al_tol = inf: a pure penalty
                self.lam.x.array[:] += st["kap"] * self._gproj.x.array
                self.lam.x.scatter_forward()
                # adaptive penalty (the classical AL rule): a small κ keeps the inner problems'
                # valley of near-isometries wide (Newton steps ~ h, not ~ h/√κ); grow it only when
                # the multiplier update alone no longer reduces the violation fast enough
                if viol > 0.25 * st["viol_prev"] and float(self.kappa.value) < self.opts.al_kappa_max:
                    self.kappa.value = min(10.0 * float(self.kappa.value), self.opts.al_kappa_max)
                    st["kap"] = float(self.kappa.value) * 2 * float(self.h.value)
                st["viol_prev"] = viol

        try:
            res, total_its, _ = outer_loop(
                inner, check, update, n_outer,
                lambda: (f"{label}: outer loop did not converge in {n_outer} loops "
                         f"(max|P_Q(det C - 1)| = {st['viol']:.3e}, lag change {st['change']:.3e})"),
                self.history, solve_index, label)
        except BaseException:  # the multiplier is taken to be restored to the last converged state's (set_h)
            self._lam_h = self._solved_h
            raise
        self._lam_h = self._solved_h = float(self.h.value)
        if lagged:  # evaluate the energy of the consistent functional at y_lag = y
            self.y_lag.x.array[:] = self.y.x.array
            self.y_lag.x.scatter_forward()
        return dataclasses.replace(res, iterations=total_its)

    def set_h(self, h: float) -> None:
        """Set the half-thickness to ``h``; the paper's model also scales its multiplier λ by h / h_λ.

        λ is a membrane stress (∝ h, like the stretching energy), so λ·h/h_λ is the multiplier's
        first guess at the new h. h_λ, the h the multiplier belongs to, is:

        - after a converged :meth:`solve`: the h of that solve;
        - after :meth:`set_h` (without a solve since): the h set, so that set_h(h₂) then set_h(h₃)
          scales by h₃/h₁ in all;
        - after a failed solve: again the h of the last converged solve, as the caller is expected to
          restore that solve's state (a :func:`~nemablend.solver.continuation.continuation` does);
          a caller that goes on from the failed iterate scales an iterate that belongs to no h;
        - before any solve: the h Constant's value at the call (a multiplier set by hand before the
          first solve, e.g. the sphere zone's at the scene's h, is taken to be at the h then set).

        Without the multiplier (the free-thickness and the stretching-only models) only h is set.
        The h of the forms changes with no recompilation (h is a Constant).
        """
        h = float(h)
        if self.constrained:
            h_lam = self._lam_h if self._lam_h is not None else float(self.h.value)
            self.lam.x.array[:] *= h / h_lam
            self.lam.x.scatter_forward()
        self.h.value = h
        self._lam_h = h

    # ------------------------------------------------------------------ results
    def energies(self) -> dict:
        """Physical energy (AL terms excluded) and its stretching/bending parts (cells only)."""
        self.update_lifting()
        st = assemble_scalar(self._E_parts["stretching"], self.comm)
        be = assemble_scalar(self._E_parts["bending"], self.comm)
        tot = assemble_scalar(self._E_phys, self.comm)
        return {"total": tot, "stretching": st, "bending": be, "interior_penalty_terms": tot - st - be}

    def dofs(self) -> dict[str, int]:
        """Global unknowns by field: ``y`` (its scalar components) and, with det C = 1, the multiplier ``lambda``."""
        out = {"y": self.V.dofmap.index_map.size_global * self.V.dofmap.index_map_bs}
        if self.constrained:
            out["lambda"] = self.Q.dofmap.index_map.size_global
        return out

    def destroy(self) -> None:
        if self._newton is not None:
            self._newton.destroy()
        if self.symmetry is not None:
            self.symmetry.destroy()
        for obj in getattr(self, "_lift_objs", []):
            obj.destroy()
        if self.constrained:
            self._ksp_Q.destroy()
            self._Mq.destroy()
        if getattr(self, "_cell_mean", None) is not None:
            self._cell_mean.destroy()


class CellMeanPenalty:
    r"""The cell-mean part ``(c/2) Σ_T |T| (P_T g)²`` of the AL penalty of :class:`Sheet2D`, c = (κ − γ)·2h
    (the fixed intra-cell weight γ, with ∫g² = ‖P_Q g‖² + ‖g − P_Q g‖², is the plain ``(γ/2)(2h)∫g²`` form).

    ``P_T g = b_T/|T|`` with ``b_T = ∫_T g`` (the DG0 projection). With ``Pg`` frozen, the Sheet2D
    forms carry ``∫ c Pg g``, whose value is ``c Σ_T b_T Pg_T`` (twice the penalty) and whose first
    derivative ``c Σ_T Pg_T ∫_T Dg[v]`` is the penalty's gradient exactly; so the energy needs the
    correction ``-(c/2) Σ_T b_T Pg_T`` and the Hessian, besides the frozen-Pg part ``c Σ_T Pg_T ∫_T D²g``
    the forms give, the Gauss–Newton part ``c Σ_T (1/|T|) (∫_T Dg[v]) (∫_T Dg[w]) = c Bᵀ diag(1/|T|) B``,
    ``B`` the DG0-test × V-trial matrix of ``∫ q Dg[v]`` (assembled with the bcs: their columns are
    zero). That part is positive semi-definite, so the inertia certificate keeps its meaning; its
    sparsity (dofs sharing a cell) is within the Hessian's.

    At ``P_Q g = 0`` the penalty's gradient and its prestress ``c Pg D²g`` vanish: the AL fixed point
    is the KKT point of E + (γ/2)(2h)‖g − P_Q g‖² subject to ``P_Q g = 0`` for every κ (with the
    pointwise ``(κ/2)(2h)∫ g²`` its intra-cell part grows with κ).
    """

    def __init__(self, P: Sheet2D) -> None:
        self.P = P
        Q, V = P.Q, P.V
        q = ufl.TestFunction(Q)
        self._b_form = P._gproj_rhs  # ∫ g q
        self._B_form = compat.form(ufl.derivative(P.g * q * P.dx, P.y, ufl.TrialFunction(V)))
        self.b = dolfinx.fem.petsc.create_vector(self._b_form)
        self.inv_area = dolfinx.fem.petsc.assemble_vector(compat.form(q * ufl.dx(domain=P.msh)))
        self.inv_area.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.inv_area.reciprocal()
        self.pg = compat.petsc_vec(P.pg)
        self.scale = self.inv_area.duplicate()
        self.B = dolfinx.fem.petsc.create_matrix(self._B_form)
        self.Bs = None
        self.BtB = None

    def c(self) -> float:
        return (float(self.P.kappa.value) - float(self.P.gamma.value)) * 2 * float(self.P.h.value)

    def update(self) -> None:
        """b ← ∫_T g, Pg ← b/|T| at the current y."""
        with self.b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self.b, self._b_form)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.pg.pointwiseMult(self.b, self.inv_area)
        self.pg.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def energy(self) -> float:
        """``-(c/2) Σ_T b_T Pg_T`` (the forms carry c Σ b Pg; the penalty is half of it)."""
        return -0.5 * self.c() * self.b.dot(self.pg)

    def penalty(self) -> float:
        """The penalty ``(c/2) Σ_T |T| (P_T g)²`` at the state of the last :meth:`update`."""
        return 0.5 * self.c() * self.b.dot(self.pg)

    def hessian(self, A: PETSc.Mat) -> None:
        """A += c Bᵀ diag(1/|T|) B at the current y (the products reuse their sparsity); nothing if c = 0
        (κ = γ: the penalty is the pointwise one)."""
        if self.c() == 0.0:
            return
        self.B.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.B, self._B_form, bcs=self.P.bcs)
        self.B.assemble()
        self.inv_area.copy(self.scale)
        self.scale.scale(self.c())
        if self.Bs is None:
            self.Bs = self.B.duplicate(copy=True)
        else:
            self.B.copy(self.Bs, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        self.Bs.diagonalScale(L=self.scale)
        if self.BtB is None:
            self.BtB = self.B.transposeMatMult(self.Bs)
        else:
            self.B.transposeMatMult(self.Bs, result=self.BtB)
        A.axpy(1.0, self.BtB, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)

    def term(self) -> ExtraTerm:
        return ExtraTerm(update=self.update, energy=self.energy, hessian=self.hessian)

    def destroy(self) -> None:
        for obj in (self.b, self.inv_area, self.scale, self.B, self.Bs, self.BtB):
            if obj is not None:
                obj.destroy()


# ====================================================================== diagnostics and the ribbon
def field_expressions(P: Sheet2D, lambda1: float | None = None, metric_scale: float = 1.0) -> dict:
    """UFL expressions of the output fields: H, K, a1hat, principal curvatures, the director
    angle φ to the first principal direction (eq. n_representation, |φ| ∈ [0, π/2]), the
    densities, det C − 1 and (if ``lambda1`` is given) the theorema-egregium K of the director."""
    G = ufl.grad(P.y)
    L = P.L
    P.update_lifting()
    W = P.density(G, L)
    C, H, K, a1hat = W["C"], W["H"], W["K"], W["a1hat"]
    k1, k2 = kin.principal_curvatures(H, K)
    # principal direction (reference) of the shape operator X = -C^{-1} b for k1, then pushed forward
    X = -ufl.dot(ufl.inv(C), kin.second_fundamental_form(G, L))
    v = ufl.as_vector([X[0, 1], k1 - X[0, 0]])
    v_alt = ufl.as_vector([k1 - X[1, 1], X[1, 0]])
    v = ufl.conditional(ufl.gt(ufl.dot(v, v), ufl.dot(v_alt, v_alt)), v, v_alt)
    tau1 = ufl.dot(G, v)
    nvec = ufl.dot(G, P.m)
    cosphi = abs(ufl.dot(tau1, nvec)) / ufl.sqrt(ufl.dot(tau1, tau1) * ufl.dot(nvec, nvec) + 1e-300)
    phi = ufl.acos(ufl.min_value(cosphi, 1.0))
    out = {"H": H, "K": K, "a1hat": a1hat, "kappa1": k1, "kappa2": k2, "phi": phi,
           "tau1": tau1 / ufl.sqrt(ufl.dot(tau1, tau1) + 1e-300),
           "f_stretching": W["stretching"], "f_bending": W["bending"], "detC_minus_1": ufl.det(C) - 1.0}
    if lambda1 is not None:  # metric_scale: the free-thickness optimum is rho^(1/6) C0, K scales by its inverse
        out["K_egregium"] = kin.theorema_egregium_K(P.m, lambda1) / metric_scale
        out["K_minus_K_egregium"] = K - out["K_egregium"]  # the theorema egregium residual, pointwise
    return out


def egregium_norms(P: Sheet2D, lambda1: float, exclude_top: float | Sequence[float] = 0.0,
                   metric_scale: float = 1.0) -> dict:
    """``||K_h - K_eg||_L2 / ||K_eg||_L2``, the max of |K_h − K_eg| at DG0 points (cell midpoints) and the
    means of both K, over ``y < 1 - exclude_top`` (the director is singular at the top edge).

    ``exclude_top`` a sequence: one dict per value, keyed by it, all integrals from one compiled form
    (:func:`mpiutils.assemble_scalars`; separate forms compiled ten kernels for the ribbon's two masks)."""
    tops = [exclude_top] if np.isscalar(exclude_top) else list(exclude_top)
    f = field_expressions(P, lambda1, metric_scale)
    d = f["K"] - f["K_egregium"]
    chis = [ufl.conditional(ufl.lt(P.x[1], 1.0 - t), 1.0, 0.0) if t > 0 else 1.0 + 0 * P.x[0] for t in tops]
    gs = [g for chi in chis for g in (chi * d * d, chi * f["K_egregium"] ** 2, chi * f["K_egregium"], chi * f["K"], chi)]
    vals = np.array(assemble_scalars(P.msh, gs, P.dx, P.comm)).reshape(len(tops), 5)
    V0 = compat.function_space(P.msh, "DG", 0)
    w = dolfinx.fem.Function(V0)
    out = {}
    for t, chi, (num, den, keg, kh, area) in zip(tops, chis, vals, strict=True):
        compat.interpolate(w, chi * d)
        out[t] = {"l2_relative": float(np.sqrt(num / den)),
                  "max_cell_midpoint": allmax(float(np.abs(w.x.array).max(initial=0.0)), P.comm),
                  "K_egregium_mean": float(keg / area), "K_h_mean": float(kh / area)}
    return out[exclude_top] if np.isscalar(exclude_top) else out


def bending_margin(P: Sheet2D) -> dict:
    """Where the computed sheet's f3 is positive definite in the curvature, at its own metric C.

    :func:`forms.energies.bending_margin` (min over curvature tensors B of f3/|B|², a closed form in
    C, m, s₀, s) at the current state: its minimum at the cell midpoints and the area fraction where it
    is negative (by the energy's quadrature rule). A negative margin means the reduced energy h f1 +
    h³ f3 is not bounded below near that metric (for s < 0 away from the optimal metric, and for the
    paper's model at strong heating even on it: docs/stress.md). One Expression and one form.
    """
    G = ufl.grad(P.y)
    C = ufl.dot(G.T, G)
    mg = energies.bending_margin(C, P.m, P.s0, P.s_ufl, model=P.energy_model)
    neg = ufl.conditional(ufl.lt(mg, 0.0), 1.0, 0.0)
    area, frac = assemble_scalars(P.msh, [1.0 + 0 * P.x[0], neg], P.dx, P.comm)
    V0 = compat.function_space(P.msh, "DG", 0)
    w = dolfinx.fem.Function(V0)
    compat.interpolate(w, mg)
    n = V0.dofmap.index_map.size_local
    lo = P.comm.allreduce(float(w.x.array[:n].min(initial=np.inf)), op=MPI.MIN)
    return {"min_cell_midpoint": lo, "negative_area_fraction": float(frac / area)}


def interior_geometry(P: Sheet2D, lambda1: float | None, box: tuple[float, float, float, float],
                      metric_scale: float = 1.0) -> dict:
    """Curvature and director angle of the solution in the box ``(x0, x1, y0, y1)`` of the reference,
    against what the reduced theory asks of a sheet whose target metric is reached: Gauss's K of that
    metric (the theorema egregium of the director, :func:`forms.sheet.theorema_egregium_K`, divided by
    ``metric_scale``; ``lambda1`` None: no target K), and, where K < 0, the bending optimum's angle (docs/theory.md: ``f3 = A H² + B K
    − c s (H² − K) sin²2φ``, so sin²2φ = 1 for s > 0, 0 for s < 0) and H = 0.

    Returns the box's area; the means of K_h and of the target K; ``K_l2_relative`` =
    ‖K_h − K‖/‖K‖; ``H_rms``; ``sin2_2phi_mean`` (the area mean of sin²2φ, φ the angle of n to the
    first principal direction); ``phi_within_10deg_of_45`` (the area fraction with |φ − 45°| < 10°).
    One compiled form (:func:`mpiutils.assemble_scalars`).
    """
    x0, x1, y0, y1 = box
    f = field_expressions(P, lambda1, metric_scale)
    X = P.x
    chi = ufl.conditional(ufl.And(ufl.And(ufl.gt(X[0], x0), ufl.lt(X[0], x1)),
                                  ufl.And(ufl.gt(X[1], y0), ufl.lt(X[1], y1))), 1.0, 0.0)
    Kh, H, phi = f["K"], f["H"], f["phi"]
    near = ufl.conditional(ufl.lt(abs(phi - np.pi / 4), np.pi / 18), 1.0, 0.0)
    gs = [chi, chi * Kh, chi * H ** 2, chi * ufl.sin(2 * phi) ** 2, chi * near]
    if lambda1 is not None:
        Kt = f["K_egregium"]
        gs += [chi * Kt, chi * (Kh - Kt) ** 2, chi * Kt ** 2]
    vals = assemble_scalars(P.msh, gs, P.dx, P.comm)
    area, kh, h2, s2, nr = vals[:5]
    if area <= 0:
        raise Sheet2DError(f"the box {box} holds no quadrature point of the mesh")
    out = {"box": [float(v) for v in box], "area": float(area), "K_h_mean": float(kh / area),
           "K_target_mean": None, "K_l2_relative": None, "H_rms": float(np.sqrt(h2 / area)),
           "sin2_2phi_mean": float(s2 / area), "phi_within_10deg_of_45": float(nr / area)}
    if lambda1 is not None:
        kt, dk2, kt2 = vals[5:]
        out["K_target_mean"] = float(kt / area)
        out["K_l2_relative"] = float(np.sqrt(dk2 / kt2)) if kt2 > 0 else None
    return out


def flat_subspace_bc(P: "Sheet2D"):
    """Dirichlet data y₃ = 0 on every y₃ dof of ``P``: the flat subspace (append to ``P.bcs`` before the first solve).

    A flat state is y₃ ≡ 0; restricted to it the Hessian has no buckling modes, which on the long
    ribbon make an unconstrained flat solve crawl (the shift sticks at ~1.2, measured).
    """
    Vi, _ = compat.collapse(P.V.sub(2))
    dofs = dolfinx.fem.locate_dofs_geometrical((P.V.sub(2), Vi), lambda x: np.full(x.shape[1], True))
    return dolfinx.fem.dirichletbc(dolfinx.fem.Function(Vi), dofs, P.V.sub(2))


class FlatBranch2D:
    """The flat branch of a 2D model on the flat subspace, certified on the full space.

    Two problems on one mesh and one support: ``flat`` (y₃ = 0 on every dof, :func:`flat_subspace_bc`)
    solves; ``full`` (the 3-2-1 support only) evaluates the full residual and the inertia of its
    Hessian at the same state (y, and for the paper's model the multiplier and the adaptive penalty
    the solve ended with). y₃ ≡ 0 is an equilibrium of the full problem by the z → −z symmetry; the
    full residual is checked, not assumed.

    Args:
        msh: the 2D mesh of S; opts: the model (``h``, ``s0``, ``s``, ...), ``prefix`` is suffixed per
        problem; support: the 3-2-1 support points.
    """

    def __init__(self, msh, opts: Sheet2DOptions, support) -> None:
        nopts = dataclasses.replace(opts.newton) if opts.newton else NewtonOptions()
        nopts.escape_saddles = False
        self.P = {k: Sheet2D(msh, dataclasses.replace(opts, prefix=f"{opts.prefix}{k}_", newton=nopts), support=support)
                  for k in ("flat", "full")}
        for q in self.P.values():
            q.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]), perturb=0.0)
        self.flat, self.full = self.P["flat"], self.P["full"]
        self.flat.bcs.append(flat_subspace_bc(self.flat))
        self.comm = msh.comm

    def continuation_s(self, target: float, step: float = 0.25) -> list:
        """From the reference at s₀ (an exact equilibrium) to ``target`` on the flat subspace."""
        from nemablend.solver import continuation as cont

        fl = self.flat
        fl.s.value = fl.opts.s0
        state = [fl.y] + ([fl.lam] if fl.constrained else [])
        return cont.continuation(lambda: fl.solve(f"flat s={float(fl.s.value):.3g}"), fl.s, target, state=state,
                                 step=step, label="flat-s", comm=self.comm)

    def state(self, h: float) -> dict:
        """Solve the flat state at half-thickness h (from the current one) and certify it on the full space.

        The paper's model starts from the multiplier scaled by :meth:`Sheet2D.set_h` from the h of the
        last state (the first call: :meth:`continuation_s`'s, at ``opts.h``).

        Raises:
            Sheet2DError: the full residual at the flat state exceeds 10·max(atol, 1e-10).
        """
        fl, full = self.flat, self.full
        t0 = time.perf_counter()
        fl.set_h(h)  # the multiplier from the last state's h (continuation_s's or the last state's)
        r = fl.solve(f"flat h={h:.4g}")
        full.h.value, full.s.value = h, float(fl.s.value)
        full.y.x.array[:] = fl.y.x.array
        if getattr(full, "y_lag", None) is not None:  # the lagged C0-IP moment: at the converged state, y_lag = y
            full.y_lag.x.array[:] = fl.y.x.array
            full.y_lag.x.scatter_forward()
        if fl.constrained:  # the multiplier and the (adaptive) penalty of the solve: the AL Hessian at that κ
            full.lam.x.array[:] = fl.lam.x.array
            full.kappa.value = float(fl.kappa.value)
        full.update_lifting()
        rfull = full.newton.residual_norm()
        lagged = full.bending and full.curvature == "c0ip"  # converged only to the outer loop's lag_tol
        tol = 10 * max(full.newton.opts.atol, 1e-10) * (100 if lagged else 1)
        if not rfull <= tol:
            raise Sheet2DError(f"h = {h:g}: the flat-subspace state is not an equilibrium of the full problem "
                               f"(|R| = {rfull:.3e} > {tol:.1e})")
        neg, null = full.newton.inertia()
        return {"h": float(h), "negative_eigenvalues": neg, "null_pivots": null, "stable": bool(neg == 0 and null == 0),
                "negative_eigenvalues_flat_subspace": r.negative_eigenvalues, "full_residual": float(rfull),
                "newton_iterations": r.iterations, "energy": fl.energies()["total"],
                "wall_time": time.perf_counter() - t0}

    def dofs(self) -> dict[str, int]:
        """The unknowns of the flat-subspace problem (:meth:`Sheet2D.dofs`; the full problem has the same)."""
        return self.flat.dofs()

    def destroy(self) -> None:
        for q in self.P.values():
            q.destroy()


def ribbon_mesh(comm, ell: float, nx: int, ny: int):
    """The ribbon rectangle [0, ell] x [0, 1] (nx even, so that x = ell/2 is a vertex column)."""
    from nemablend.meshes.structured import rectangle_cells_2d

    if nx % 2:
        raise Sheet2DError(f"nx must be even (the 3-2-1 support uses the vertex column x = ell/2), got {nx}")
    return rectangle_cells_2d(comm, ell, 1.0, nx, ny)


def ribbon_support(ell: float) -> list[tuple[float, float]]:
    """3-2-1 support of the ribbon: A = (ell/2, 0), B = (ell/2, 1) (chord across the width, in the
    mirror plane of the solution), C = (0, 0)."""
    return [(ell / 2, 0.0), (ell / 2, 1.0), (0.0, 0.0)]


def shape_diagnostics(P: Sheet2D, reference=None) -> dict:
    """Midsurface vertices (gathered on rank 0), sphere fit, end gap, and (given an analytic
    :class:`forms.ribbon.SphereRibbon`) the shape error after rigid alignment."""
    from nemablend.solver import diagnostics, output

    ref_xy, def_xyz = output.vertex_values(P.y)
    ref_xy = output.gather_rows(ref_xy, P.comm)
    def_xyz = output.gather_rows(def_xyz, P.comm)
    out: dict = {}
    if P.comm.rank == 0:
        # vertices shared by ranks appear once per owner: P1 dofs are owned once, so no duplicates
        try:
            fit = diagnostics.fit_sphere(def_xyz)
            out["midsurface"] = {"sphere_radius": fit["radius"], "sphere_center": fit["center"],
                                 "sphere_rms": fit["rms"], "sphere_max_dev": fit["max_dev"]}
        except ValueError as err:  # a flat sheet is a result, not a failure: no sphere fits it
            out["midsurface"] = {"sphere_radius": None, "flat": True, "note": str(err)}
        xs = ref_xy[:, 0]
        try:
            out["midsurface"]["end_gap"] = diagnostics.end_gap(ref_xy, def_xyz, float(xs.min()), float(xs.max()))
        except Exception as err:  # pragma: no cover - diagnostics only
            out["midsurface"]["end_gap"] = None
            out["midsurface"]["end_gap_error"] = str(err)
        if reference is not None:
            exact = reference.shape(ref_xy[:, 0], ref_xy[:, 1])
            al = diagnostics.rigid_align(def_xyz, exact)
            out["shape_error"] = {"rms": al["rms"], "max": al["max"]}
    out = P.comm.bcast(out, root=0)
    return {"ref_xy": ref_xy, "def_xyz": def_xyz, **out}


# ====================================================================== verification: clamped cylinder
def clamped_cylinder(n: int, degree: int = 2, penalty: float | None = None, curvature: str = "auto",
                     h: float = 0.05, radius: float = 1.0, length: float = 1.5, width: float = 0.5,
                     al_kappa: float = 10.0, quadrature_degree: int | None = None,
                     prefix: str = "cyl2d_", comm=MPI.COMM_WORLD, relax: float = 1.0, **extra) -> dict:
    """An isotropic strip (s = s0 = 0, uniform m = e_x) clamped on its whole boundary to the
    cylinder ``g(x, y) = (ρ sin(x/ρ), y, ρ(1 - cos(x/ρ)))`` (positions and slopes).

    Exact solution: ``y = g`` with a constant multiplier. Why: g is an isometry (C = I, so
    det C = 1 and, s = 0, the stretching density 2(1 + tr C) is minimal on the constraint), and the
    state is homogeneous under the cylinder's screw symmetry and reflections, so the
    Euler–Lagrange residual of the bulk is a constant normal load, balanced by the isotropic
    tension of a constant multiplier; the boundary data are g's own. Energy per unit area:
    ``h f1 + h^3 f3`` with C = I, H = 1/(2ρ), K = 0, a1hat = 1/ρ (from forms.energies).

    Returns errors of y − g in L2, H1 (seminorm), broken H2 (seminorm), the energy and its exact
    value, dofs, iterations and times. ``relax``: the moment lag's θ of :meth:`Sheet2D.solve`.
    ``extra``: further :class:`Sheet2DOptions` fields.
    """
    import dolfinx.mesh

    t0 = time.perf_counter()
    msh = dolfinx.mesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([length, width])],
                                        [int(round(n * length / width)), n], dolfinx.mesh.CellType.triangle)
    msh.topology.create_entities(1)
    msh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.locate_entities_boundary(msh, 1, lambda x: np.full(x.shape[1], True))
    ft = dolfinx.mesh.meshtags(msh, 1, np.sort(facets).astype(np.int32), np.full(len(facets), 1, dtype=np.int32))
    x = ufl.SpatialCoordinate(msh)
    g = ufl.as_vector([radius * ufl.sin(x[0] / radius), x[1], radius * (1 - ufl.cos(x[0] / radius))])
    opts = Sheet2DOptions(model="blended", h=h, s0=0.0, s=0.0, degree=degree, director="uniform",
                          penalty=penalty, curvature=curvature, al_kappa=al_kappa, prefix=prefix,
                          quadrature_degree=quadrature_degree, newton=extra.pop("newton", NewtonOptions(verbose=False)), **extra)
    P = Sheet2D(msh, opts, clamp=(ft, 1, g))
    compat.interpolate(P.y, g)  # start: the interpolant of the exact map
    t1 = time.perf_counter()
    res = P.solve("cylinder", relax=relax)
    t_solve = time.perf_counter() - t1 - P.timings.get("compile", 0.0)  # JIT (first use) excluded
    en = P.energies()
    C = np.eye(2)
    m = np.array([1.0, 0.0])
    f1 = float(energies.stretching_density_f1(C, m, 0.0, 0.0))
    f3 = float(energies.bending_density_f3(C, m, 1 / (2 * radius), 0.0, 1 / radius, 0.0, 0.0))
    area = length * width
    dxq = ufl.dx(domain=msh, metadata={"quadrature_degree": 2 * degree + 2})
    e = P.y - g

    def norm(expr):
        return float(np.sqrt(assemble_scalar(compat.form(ufl.inner(expr, expr) * dxq), comm)))

    out = {"n": n, "degree": degree, "penalty": float(P.sigma.value), "curvature": curvature,
           "dofs": P.dofs()["y"], "newton_iterations": res.iterations, "outer_loops": len(P.history),
           "stable": res.stable, "energy": en["total"], "energy_bending_cells": en["bending"],
           "energy_exact": area * (h * f1 + h ** 3 * f3), "bending_exact": area * h ** 3 * f3,
           "L2": norm(e), "H1": norm(ufl.grad(e)), "H2": norm(ufl.grad(ufl.grad(e))),
           "constraint": P.constraint_residual(), "time_solve": t_solve, "time_total": time.perf_counter() - t0}
    out["energy_error_rel"] = (out["energy"] - out["energy_exact"]) / out["energy_exact"]
    P.destroy()
    return out
