"""The one Newton of nemablend: energy descent with inertia correction (2D and 3D share it).

Why this Newton (see ``docs/solvers.md``): residual
line-search Newton (SNES newtonls/newtontr) converges to the flat *saddle* of an actuated sheet,
stalls, or follows a wrong branch. Minimising the energy instead, every step solves

    (H + α M) δu = −R,

where H = D²E is factorised by MUMPS LDLᵀ, whose count of negative pivots (INFOG(12)) is the
inertia of H + αM. The shift α ≥ 0 is raised until the matrix has the expected number of negative
pivots (0 for a pure minimisation), so δu is a descent direction; an Armijo backtracking line
search on E then accepts a step, and α is reduced after each accepted step so that Newton's
quadratic convergence returns near the minimiser. At convergence the factorisation with α = 0
certifies the state: 0 negative pivots means a strict local minimum (on the discrete space with
its boundary conditions) — the *stability certificate* reported in every summary.

One MUMPS matrix is reused for every shift (the shift is added in place), so the symbolic
analysis is done once per solve and each re-shift costs one numeric factorisation.

Eliminated linear fields (:class:`LinearAux`). Some discretisations write the energy as
E(u, z) with an auxiliary field z = P u + z₀ that is a *fixed linear* function of u — the lifted
discrete Hessian of the 2D sheet (``solver/sheet2d.py``), where P is the global lifting of the
jumps of ∇u and is not expressible as a cell integral. The Newton then minimises the reduced
energy e(u) = E(u, Pu + z₀) exactly, by the chain rule on assembled matrices:

    ∇e = E_u + Pᵀ E_z,     ∇²e = E_uu + E_uz P + Pᵀ E_zu + Pᵀ E_zz P,

all four blocks from ``ufl.derivative`` of the one energy form. Dirichlet rows and columns of u
are removed from P (assembled with the bcs) and from E_uz, so ∇²e keeps dolfinx's bc structure.
Inertia control, line search, certificate and saddle escape are unchanged: they act on e(u).

Terms that are not cell integrals (:class:`ExtraTerm`). A term such as a square of cell means,
``(c/2) Σ_T |T| (P_T g)²`` with ``P_T g`` the mean of g(u) over the cell T, has no UFL integrand.
It is written with a coefficient ``p`` the term refreshes from u before every assembly (a frozen
Function, so ``ufl.derivative`` does not see it): the forms carry ``∫ c p g`` (the true gradient
with p = P g frozen), the term adds the energy correction ``-(c/2) Σ |T| p²`` and the part of the
Hessian the frozen p misses (here the low-rank ``c Bᵀ diag(1/|T|) B``, B the cell means of Dg).
The Newton calls ``update`` before assembling, adds ``energy()`` to the energy and lets ``hessian``
add into the assembled Hessian; if that addition is positive semi-definite the inertia certificate
keeps its meaning (used by the 2D sheet's cell-mean AL penalty, ``solver/sheet2d.py``).

A linear subspace (``subspace``: a matrix B with l²-orthonormal columns). The Newton then minimises
e(u₀ + B c) over c: every step solves (BᵀHB + α BᵀMB) δc = −BᵀR and moves by δu = B δc, the
residual it converges is BᵀR and its inertia is that of BᵀHB. With B the basis of a symmetry class
(``solver/symmetry.py``) this finds the states that are minima within the class but saddles on the
full space; :meth:`InertiaNewton.inertia_ladder` then counts their unstable directions on the full space.

An iterative step (``NewtonOptions.linear = "cg-gamg"``, :class:`_KrylovStep`). The step's system is
solved by CG preconditioned with GAMG (rigid-body near-nullspace) to an inexact-Newton tolerance, and
CG's detection of negative curvature replaces the inertia test of the shift loop. The certificate at
convergence is still the direct factorisation of the unshifted Hessian. Measured on the 3D slab
(``benchmarks/bench_linear.py``, docs/performance.md "An iterative path"): at h = 0.01 CG + GAMG does
not reach even a 1e-2 relative residual in 1500 steps at the minimiser, so the direct path stays the default.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from petsc4py import PETSc

from nemablend import compat
from nemablend.solver.mpiutils import assemble_scalar, deferred_interrupts, poll_interrupts, print0

#: PETSc options for the factorisation (a named dict; every problem gets its own prefix)
MUMPS_LDLT: dict[str, object] = {
    "ksp_type": "preonly",
    "pc_type": "cholesky",
    "pc_factor_mat_solver_type": "mumps",
    "mat_mumps_icntl_14": 80,  # workspace increase (%): thin slabs fill in more than MUMPS guesses
    "mat_mumps_icntl_24": 1,  # detect null pivots instead of dividing by ~0
    "mat_mumps_cntl_3": 1e-12,  # (relative) null-pivot threshold used with ICNTL(24)
}

#: PETSc options of the iterative step (``NewtonOptions.linear = "cg-gamg"``, prefix ``<prefix>cg_``):
#: CG in the unpreconditioned residual norm (the inexact-Newton forcing term bounds ‖R + Kδu‖/‖R‖),
#: smoothed-aggregation AMG with Chebyshev/Jacobi smoothing (PETSc's defaults for GAMG levels)
CG_GAMG: dict[str, object] = {
    "ksp_type": "cg",
    "ksp_norm_type": "unpreconditioned",
    "pc_type": "gamg",
    "pc_gamg_type": "agg",
    "mg_levels_ksp_type": "chebyshev",
    "mg_levels_pc_type": "jacobi",
}

#: the linear paths of the Newton step (``NewtonOptions.linear``)
LINEAR_PATHS = ("direct", "cg-gamg")


#: live users of each options prefix (:func:`_set_options`): a prefix's entries leave PETSc's options
#: database when its last user is destroyed (PETSc 3.18 holds at most 512 entries, and every session
#: draws a prefix of its own)
_OPTION_USERS: dict[str, int] = {}


def _set_options(prefix: str, options: dict) -> None:
    """Put ``options`` under ``prefix`` in PETSc's options database, one more user of the prefix."""
    popts = PETSc.Options()
    for key, val in options.items():
        popts[f"{prefix}{key}"] = val
    _OPTION_USERS[prefix] = _OPTION_USERS.get(prefix, 0) + 1


def _release_options(prefix: str, options: dict) -> None:
    """One user of ``prefix`` less; the last one removes the entries (MUMPS reads its options at the
    first factorisation, so they stay while any solver of that prefix may still factorise)."""
    left = _OPTION_USERS.get(prefix, 0) - 1
    if left > 0:
        _OPTION_USERS[prefix] = left
        return
    _OPTION_USERS.pop(prefix, None)
    popts = PETSc.Options()
    for key in options:
        popts.delValue(f"{prefix}{key}")


class NewtonError(RuntimeError):
    """The minimisation failed; the message names the reason. ``u`` holds the last accepted iterate."""


@dataclasses.dataclass
class NewtonOptions:
    """Tolerances and knobs of :class:`InertiaNewton` (defaults are measured, see benchmarks)."""

    atol: float = 1e-10  #: absolute tolerance on the residual l2 norm
    rtol: float = 1e-9  #: relative tolerance on the residual l2 norm (vs the first iterate)
    stol: float = 1e-12  #: converged when the step is below stol·(1+‖u‖) and the residual is small-ish
    max_it: int = 200
    shift0: float = 1e-4  #: first non-zero shift tried (relative to the scale of the shift matrix)
    shift_increase: float = 10.0  #: growth of α until a first shift has worked in this solve
    shift_refine: float = 2.0  #: growth of α once a shift is known to work (stay near the inertia bound)
    shift_decrease: float = 0.25
    shift_max: float = 1e12
    armijo: float = 1e-4
    backtrack: float = 0.5
    min_step: float = 1e-8
    expected_negative: int = 0  #: negative pivots a minimiser's Hessian has (0; >0 for KKT systems)
    max_step_norm: float | None = None  #: cap on ‖δu‖∞ (trust-region-like safeguard), None: off
    #: curved step u + tδu + ½t²a with the geodesic acceleration a = −(H + αM)⁻¹ D³E[δu, δu] (one extra
    #: residual and one back-substitution with the same factorisation), meant to follow a curved valley to
    #: second order. Off: on the 2D ribbon (40 × 4, paper's model) the guard below let it act on 11 of
    #: 127 steps with no fewer iterations, and unguarded it cut the steps to ~1/30 (benchmarks/bench_newton.py)
    geodesic: bool = False
    geodesic_eps: float = 0.1  #: finite-difference step (in units of δu) of the directional second derivative
    geodesic_ratio: float = 0.75  #: the acceleration is used only if 2‖a‖ ≤ geodesic_ratio·‖δu‖ (else plain Newton)
    #: after a full step is accepted, try 2, 4, … times it (up to 2**extrapolate) while the energy keeps
    #: falling (energy evaluations only). Off: 156 vs 167 iterations on the 40 × 4 ribbon, same state
    extrapolate: int = 0
    #: trust region on the energy instead of the line search (:meth:`InertiaNewton._trust_step`): the shift is
    #: raised above the inertia bound until the step's shift-matrix norm ‖δu‖_M is within a radius Δ, and Δ
    #: follows ρ = actual / predicted reduction (ρ < 0.25: Δ ← ‖δu‖_M/4; ρ > 0.75 at the boundary: Δ ← 2Δ;
    #: rejected below ``tr_eta``, then re-solved with the same Hessian and a larger shift). Off: on the 2D ribbon
    #: (40 × 4, paper's model) 161 against 135 iterations, 88 × 8 146 against 126, the same certified states; the
    #: radius settles at about the Newton step's length (benchmarks/results/newton/levers.md)
    trust_region: bool = False
    tr_radius0: float | None = None  #: first radius Δ (in the M-norm); None: the first step's own norm
    tr_eta: float = 1e-4  #: a trust-region step is accepted when ρ > tr_eta
    tr_shrink: float = 0.25  #: ρ < 0.25: Δ ← tr_shrink·‖δu‖_M
    tr_grow: float = 2.0  #: ρ > 0.75 with the step on the boundary: Δ ← tr_grow·Δ
    #: the shift matrix: "mass" (the L2 mass matrix or ``shift_form``) or "diagonal", the diagonal of the
    #: current Hessian, |H_ii| floored at 1e-8·max |H_jj| (Marquardt's scaling, :meth:`InertiaNewton._diagonal_metric`).
    #: "mass": on the 2D ribbon "diagonal" gives the same iteration counts (the shift is 0 on 130 of 135 steps)
    shift_metric: str = "mass"
    #: converged at the round-off floor: residual ≤ 1e3·atol, and over this many steps it fell < 2× with the
    #: energy unchanged to 1e-13 relative (see InertiaNewton._stagnated)
    stall_its: int = 3
    escape_saddles: bool = True  #: leave a converged unstable state along a negative-curvature direction
    max_escapes: int = 5
    escape_size: float = 1e-2  #: first trial size of the escape step (‖δu‖∞, in the units of u)
    escape_seed: int = 20250101  #: seed of the random start of the inverse iteration (reproducible)
    #: the step's linear path: "direct" (MUMPS LDLᵀ, its inertia decides the shift) or "cg-gamg" (CG with
    #: GAMG and the rigid-body near-nullspace; negative curvature met by CG raises the shift). Either way the
    #: final certificate is the direct factorisation of the unshifted Hessian (:meth:`InertiaNewton.inertia`)
    linear: str = "direct"
    #: cg-gamg: the relative tolerance of CG, fixed; None: the Eisenstat–Walker forcing term (choice 2,
    #: γ = 0.9, at most ``krylov_rtol_max``, never below 0.1·atol/‖R‖)
    krylov_rtol: float | None = None
    krylov_rtol_max: float = 1e-2  #: cg-gamg: the first and largest Eisenstat–Walker tolerance
    krylov_max_it: int = 2000  #: cg-gamg: CG iterations per solve (a step not converged by then is kept if it descends)
    verbose: bool = True
    prefix: str = "nb_"  #: PETSc options prefix (unique per problem)
    petsc_options: dict = dataclasses.field(default_factory=lambda: dict(MUMPS_LDLT))

    def __post_init__(self) -> None:
        if self.shift_metric not in ("mass", "diagonal"):
            raise ValueError(f"NewtonOptions.shift_metric = {self.shift_metric!r}: must be 'mass' or 'diagonal'")


@dataclasses.dataclass
class NewtonResult:
    """What a solve did (all counts global)."""

    converged: bool
    iterations: int
    residual_norm: float
    energy: float
    negative_eigenvalues: int | None  #: negative pivots of the unshifted Hessian at the final state
    zero_pivots: int | None
    stable: bool | None  #: strict local minimum certificate (None if not computed)
    shifts: list[float]
    history: list[dict]
    wall_time: float
    reason: str


@dataclasses.dataclass
class LinearAux:
    """An auxiliary field ``z = P u + z0`` eliminated from the energy (see the module doc).

    Attributes:
        z: the dolfinx Function the energy form uses as a coefficient; the Newton overwrites it.
        P: ``P`` (rows: z's dofs, columns: u's dofs), assembled *without* bcs (to evaluate z).
        P_bc: the same operator with the columns of u's Dirichlet dofs zeroed (assemble it with
            the bcs): the derivative of z with respect to the free dofs.
        z0: the constant part (a PETSc Vec of z's space), or None.
    """

    z: dolfinx.fem.Function
    P: PETSc.Mat
    P_bc: PETSc.Mat
    z0: PETSc.Vec | None = None


@dataclasses.dataclass
class ExtraTerm:
    """A term of the energy that is not a cell integral (see the module doc).

    Attributes:
        update: brings the term's coefficients up to date with the current u (and z); called before
            every energy, residual and Hessian assembly.
        energy: the value added to the assembled energy (summed over ranks).
        hessian: adds the term's missing Hessian part into the assembled Hessian (its sparsity must be
            within the Hessian's: couplings of dofs sharing a cell; Dirichlet rows and columns zero).
    """

    update: Callable[[], None]
    energy: Callable[[], float]
    hessian: Callable[[PETSc.Mat], None] | None = None


class InertiaNewton:
    """Minimise E(u) over a dolfinx Function ``u`` with Dirichlet conditions ``bcs``.

    Args:
        energy: the energy E(u) as a UFL form (one source of truth: residual and Hessian are its
            Gateaux derivatives, taken here with ``ufl.derivative``), or a sequence of forms whose
            sum is E, each compiled as its own kernel. Use parts when terms need different
            quadrature rules: FFCx (measured on 0.5.2 and 0.9.0) miscompiles the derivative of a cell
            integral that combines a 1-point (degree-1) rule with another rule — residual off by
            percents while the energy is right (see docs/solver3d.md).
        u: the unknown; its values are the initial guess and, on return, the solution.
        bcs: Dirichlet conditions; ``u`` is set to their values before iterating, and increments
            vanish on them.
        shift_form: bilinear form of the SPD matrix M used for the shift (default: the L2 mass
            matrix of u's space, which makes α a physical, mesh-independent number).
        options: :class:`NewtonOptions`.
        form_compiler_options: passed to FFCx (set quadrature degrees in the measures instead).
        aux: a :class:`LinearAux` field ``z = P u + z0`` on which ``energy`` also depends: the
            Newton minimises ``E(u, P u + z0)`` (chain rule on assembled matrices).
        extra: an :class:`ExtraTerm` (a term that is not a cell integral), or None.
        rigid_positions: for ``linear="cg-gamg"``, the reference positions of u's dof points from their mesh
            coordinates (an (n, gdim) array to another; default: the coordinates themselves), e.g. the slab's
            scaled mesh x₃ = ζ to the physical hζ. The rigid-body near-nullspace is ω × (X + u) at the current u.
    """

    def __init__(self, energy: ufl.Form | Sequence[ufl.Form], u: dolfinx.fem.Function, bcs: list | None = None,
                 shift_form: ufl.Form | None = None, options: NewtonOptions | None = None,
                 form_compiler_options: dict | None = None, aux: LinearAux | None = None,
                 extra: ExtraTerm | None = None, subspace: PETSc.Mat | None = None,
                 rigid_positions: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.u = u
        self.extra = extra
        self.bcs = bcs or []
        self.opts = options or NewtonOptions()
        if subspace is not None and (self.opts.geodesic or self.opts.escape_saddles or self.opts.trust_region
                                     or self.opts.shift_metric != "mass"):
            raise ValueError("a Newton in a subspace takes neither the geodesic step, saddle escapes, the trust "
                             "region nor another shift metric (they act on the full space)")
        V = u.function_space
        self.comm = V.mesh.comm
        v = ufl.TestFunction(V)
        du = ufl.TrialFunction(V)
        parts = list(energy) if isinstance(energy, (list, tuple)) else [energy]
        residuals = [ufl.derivative(e, u, v) for e in parts]
        jacobians = [ufl.derivative(r, u, du) for r in residuals]
        if shift_form is None:
            shift_form = ufl.inner(du, v) * ufl.dx(domain=V.mesh, metadata={"quadrature_degree": 2 * _degree(V)})
        t0 = time.perf_counter()
        self.E_parts = [compat.form(e, form_compiler_options) for e in parts]
        self.R_parts = [compat.form(r, form_compiler_options) for r in residuals]
        self.J_parts = [compat.form(j, form_compiler_options) for j in jacobians]
        self.E, self.R, self.J = self.E_parts[0], self.R_parts[0], self.J_parts[0]
        self.Mform = compat.form(shift_form, form_compiler_options)
        self.aux = aux
        if aux is not None:
            z = aux.z
            Z = z.function_space
            w, dz = ufl.TestFunction(Z), ufl.TrialFunction(Z)
            rz = [ufl.derivative(e, z, w) for e in parts]
            self.Rz_parts = [compat.form(r, form_compiler_options) for r in rz]
            self.Juz_parts = [compat.form(ufl.derivative(r, z, dz), form_compiler_options) for r in residuals]
            self.Jzz_parts = [compat.form(ufl.derivative(r, z, dz), form_compiler_options) for r in rz]
        self.compile_time = time.perf_counter() - t0

        # the sparsity of the sum of the parts: a part with other integral types (e.g. interior-facet terms,
        # solver/slab3d_area.py) couples dofs the first part's pattern lacks. That form is compiled for its
        # pattern only (its kernels are never assembled, so FFCx's mixed-rule issue does not matter).
        types = {itg.integral_type() for j in jacobians for itg in j.integrals()}
        pattern = self.J if len(parts) == 1 or types == {"cell"} else compat.form(sum(jacobians), form_compiler_options)
        self.A = dolfinx.fem.petsc.create_matrix(pattern)
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.M = dolfinx.fem.petsc.assemble_matrix(self.Mform, bcs=self.bcs, diagonal=0.0)
        self.M.assemble()
        self.b = dolfinx.fem.petsc.create_vector(self.R)
        self.dx = self.b.duplicate()
        self.x = compat.petsc_vec(u)
        self.x_old = self.x.duplicate()
        self.acc = self.b.duplicate()  # the geodesic acceleration (and scratch for it)
        self.r_save = self.b.duplicate()

        self.B = subspace
        if subspace is not None:  # the reduced system: B^T A B (made at the first Hessian), B^T M B
            self.Ar: PETSc.Mat | None = None
            self.Mr = self.M.PtAP(subspace)
            self.br, self.dxr = subspace.createVecRight(), subspace.createVecRight()

        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOptionsPrefix(self.opts.prefix)
        _set_options(self.opts.prefix, self.opts.petsc_options)
        if aux is not None:
            self._aux_setup()
        if subspace is None:  # (in a subspace the operator, BᵀHB, is set at the first factorisation)
            self.ksp.setOperators(self.A)
        self.ksp.setFromOptions()
        self.timings = {"assemble": 0.0, "factor_solve": 0.0, "line_search": 0.0}
        #: the iterative step (None: the direct path); ``self.ksp`` stays the direct one (certificate, escapes)
        self.krylov = _KrylovStep(self, rigid_positions) if self.opts.linear != "direct" else None

    # ------------------------------------------------------------------ eliminated auxiliary field
    def _aux_setup(self) -> None:
        """Matrices of the chain rule; the reduced Hessian's sparsity is fixed here, once."""
        aux = self.aux
        self.zvec = compat.petsc_vec(aux.z)
        self.bz = dolfinx.fem.petsc.create_vector(self.Rz_parts[0])
        self.Auu = self.A  # E_uu (the base Hessian, with dolfinx's bc rows/columns)
        self.Auz = dolfinx.fem.petsc.create_matrix(self.Juz_parts[0])
        self.Azz = dolfinx.fem.petsc.create_matrix(self.Jzz_parts[0])
        self._update_aux()
        self._assemble_blocks()
        self.C = self.Auz.matMult(aux.P_bc)  # E_uz P
        self.Ct = self.C.transpose(PETSc.Mat())  # P^T E_zu (a new Mat: out=None would be in place)
        self.PtAP = self.Azz.PtAP(aux.P_bc)  # P^T E_zz P
        K = self.Auu.duplicate(copy=True)
        for X in (self.C, self.Ct, self.PtAP):
            K.axpy(1.0, X, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        K.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A = K

    def _update_aux(self) -> None:
        """z ← P u + z0 at the current u."""
        aux = self.aux
        aux.P.mult(self.x, self.zvec)
        if aux.z0 is not None:
            self.zvec.axpy(1.0, aux.z0)
        self.zvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _assemble_blocks(self) -> None:
        """E_uu (into self.Auu, with bcs), E_uz (bc rows zeroed) and E_zz at the current (u, z)."""
        _assemble_parts(self.Auu, self.J_parts, self.bcs, diagonal=1.0)
        _assemble_parts(self.Auz, self.Juz_parts, self.bcs)
        _assemble_parts(self.Azz, self.Jzz_parts, [])

    # ------------------------------------------------------------------ assembly
    def energy(self) -> float:
        """E(u) at the current u (with z = P u + z0 if eliminated), summed over ranks."""
        if self.aux is not None:
            self._update_aux()
        if self.extra is not None:
            self.extra.update()
            return sum(assemble_scalar(e, self.comm) for e in self.E_parts) + self.extra.energy()
        return sum(assemble_scalar(e, self.comm) for e in self.E_parts)

    def _residual(self) -> float:
        if self.aux is not None:
            self._update_aux()
        if self.extra is not None:
            self.extra.update()
        with self.b.localForm() as loc:
            loc.set(0.0)
        for r in self.R_parts:  # assemble_vector adds into b
            dolfinx.fem.petsc.assemble_vector(self.b, r)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        if self.aux is not None:  # chain rule: + P^T E_z (P_bc: nothing lands on bc rows)
            with self.bz.localForm() as loc:
                loc.set(0.0)
            for r in self.Rz_parts:
                dolfinx.fem.petsc.assemble_vector(self.bz, r)
            self.bz.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            self.aux.P_bc.multTransposeAdd(self.bz, self.b, self.b)
        compat.set_bc(self.b, self.bcs, x0=self.x, scale=-1.0)  # zero on bc rows (u satisfies the bcs)
        if self.B is not None:  # the subspace's residual B^T R (into br: the step's right-hand side)
            self.B.multTranspose(self.b, self.br)
            return self.br.norm()
        return self.b.norm()

    def _hessian(self) -> None:
        if self.aux is not None:
            self._aux_hessian()
        else:
            if self.extra is not None:
                self.extra.update()
            _assemble_parts(self.A, self.J_parts, self.bcs, diagonal=1.0)
        if self.extra is not None and self.extra.hessian is not None:
            self.extra.hessian(self.A)
        if self.opts.shift_metric == "diagonal":
            self._diagonal_metric()

    def _diagonal_metric(self) -> None:
        """The shift matrix M ← diag(|H_ii|) of the Hessian just assembled (Marquardt's scaling).

        Why: the mass matrix shifts every dof by the same α·(cell area), while the sheet's Hessian spans
        orders of magnitude between its stiff in-plane (stretching) and soft out-of-plane (bending, ∝ h²)
        directions. With M = diag(H) the shifted matrix H + αD is, for a diagonally dominant H, close to
        (1 + α)H in every direction: the shift scales each dof relative to its own stiffness, and the
        step is invariant under a rescaling of the unknowns (Marquardt 1963; Moré 1978 for the trust-region
        norm ‖D^½δu‖). |H_ii| keeps D positive where H is indefinite; the floor 1e-8·max keeps D SPD where a
        diagonal entry vanishes. Dirichlet rows keep their unit diagonal (δu = 0 there anyway).
        """
        d = self.A.getDiagonal()
        d.abs()
        floor = 1e-8 * d.max()[1]
        with d.localForm() as loc:
            np.maximum(loc.array, floor, out=loc.array)
        self.M.zeroEntries()
        self.M.setDiagonal(d, addv=PETSc.InsertMode.INSERT_VALUES)
        self.M.assemble()
        d.destroy()

    def _aux_hessian(self) -> None:
        """∇²e = E_uu + E_uz P + (E_uz P)ᵀ + Pᵀ E_zz P (products reuse their sparsity)."""
        self._update_aux()
        if self.extra is not None:
            self.extra.update()
        self._assemble_blocks()
        P = self.aux.P_bc
        self.Auz.matMult(P, result=self.C)
        self.C.transpose(self.Ct)  # into Ct (petsc4py: transpose() without out= is in place)
        self.Azz.PtAP(P, result=self.PtAP)
        K = self.A
        K.zeroEntries()
        for X in (self.Auu, self.C, self.Ct, self.PtAP):
            K.axpy(1.0, X, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)

    def _system(self) -> tuple[PETSc.Mat, PETSc.Mat]:
        """The matrix the step factorises and its shift matrix: (H, M), or (BᵀHB, BᵀMB) in a subspace
        (the product's sparsity is made once and reused)."""
        if self.B is None:
            return self.A, self.M
        if self.Ar is None:
            self.Ar = self.A.PtAP(self.B)
            self.Ar.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        else:
            self.A.PtAP(self.B, result=self.Ar)
        return self.Ar, self.Mr

    def _factor(self, K: PETSc.Mat | None = None, ksp: PETSc.KSP | None = None) -> tuple[bool, int, int]:
        """Factorise K (default: the step's matrix; numeric only after the first time); return (ok,
        negative pivots, null pivots)."""
        ksp = ksp or self.ksp
        pc = ksp.getPC()
        try:
            ksp.setOperators(self.A if K is None else K)
            ksp.setUp()
            fmat = pc.getFactorMatrix()
            neg = int(fmat.getMumpsInfog(12))
            null = int(fmat.getMumpsInfog(28)) if ksp is self.ksp and self.opts.petsc_options.get("mat_mumps_icntl_24") else 0
            ok = pc.getFailedReason() == 0 if hasattr(pc, "getFailedReason") else True
            return ok, neg, null
        except PETSc.Error:
            return False, -1, -1

    def residual_norm(self) -> float:
        """‖∇E‖ at the current u (rows of the Dirichlet dofs excluded), e.g. to check a state found by another solve."""
        return self._residual()

    def inertia(self) -> tuple[int, int]:
        """(negative, null) pivots of the unshifted Hessian at the current u (in a subspace: of BᵀHB)."""
        self._hessian()
        ok, neg, null = self._factor(self._system()[0])
        if not ok:
            return -1, -1
        return neg, null

    def inertia_ladder(self, shifts: Sequence[float], basis: PETSc.Mat | None = None) -> list[dict]:
        """Negative pivots of H ± εM at the current u, for each ε in ``shifts``: on the full space, or
        on the span of ``basis``'s columns (BᵀHB ± εBᵀMB: the eigenvalues of H restricted to it).

        For a state found in a subspace whose Newton has no Dirichlet conditions (a free sheet), H has
        the rigid motions as (near-)null vectors, so the unshifted inertia is ill-posed; the counts of
        H + εM (eigenvalues below −ε) and H − εM (below +ε) bracket them instead. Where the two differ
        by exactly the number of null directions the window is clean, and the count of H + εM there is
        the number of negative eigenvalues. A KSP of its own (prefix ``<prefix>ladder_``) factorises
        without null-pivot detection (the shifted matrices are regular).
        """
        self._hessian()
        ksp = PETSc.KSP().create(self.comm)
        prefix = f"{self.opts.prefix}ladder_"
        ksp.setOptionsPrefix(prefix)
        ladder_options = {k: v for k, v in self.opts.petsc_options.items()
                          if k not in ("mat_mumps_icntl_24", "mat_mumps_cntl_3")}
        _set_options(prefix, ladder_options)
        ksp.setFromOptions()
        if basis is None:
            W, Mb = self.A.duplicate(copy=True), self.M
        else:
            W, Mb = self.A.PtAP(basis), self.M.PtAP(basis)
        out, applied = [], 0.0
        for eps in shifts:
            row = {"shift": float(eps)}
            for sign, key in ((1.0, "below_minus_shift"), (-1.0, "below_plus_shift")):
                W.axpy(sign * eps - applied, Mb, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
                applied = sign * eps
                ok, neg, _ = self._factor(W, ksp)
                row[key] = neg if ok else None
                if ok:  # pivots MUMPS set aside as null would leave the counts: none may be (ICNTL(24) = 0)
                    null = int(ksp.getPC().getFactorMatrix().getMumpsInfog(28))
                    if null:
                        row[f"null_pivots{'_plus' if sign < 0 else ''}"] = null
            out.append(row)
        for obj in (ksp, W) + ((Mb,) if basis is not None else ()):
            obj.destroy()
        _release_options(prefix, ladder_options)
        return out

    def negative_curvature_direction(self, iterations: int = 40) -> tuple[PETSc.Vec, float]:
        """A direction d of negative curvature of E at u and its Rayleigh quotient dᵀHd / dᵀMd.

        Shift-invert inverse iteration with H + σM positive definite (σ from the inertia loop)
        converges to the eigenvector of the *smallest* eigenvalue of H relative to M. The start is
        a seeded random vector (documented, reproducible symmetry breaking); bc rows stay zero.
        """
        self._hessian()
        sigma, applied = max(self.opts.shift0, 1e-8), 0.0
        while True:
            self.A.axpy(sigma - applied, self.M, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            applied = sigma
            ok, neg, null = self._factor()
            if ok and neg == 0 and null == 0:
                break
            sigma *= self.opts.shift_increase
            if sigma > self.opts.shift_max:
                raise NewtonError("negative-curvature search: no positive-definite shift found")
        d = self.dx.duplicate()
        w = self.dx.duplicate()
        d0 = self._seed_vector()
        d0.copy(d)
        for _ in range(iterations):
            self.M.mult(d, w)
            self.ksp.solve(w, d)
            compat.set_bc(d, self.bcs, scale=0.0)
            d.scale(1.0 / d.norm())
        self.M.mult(d, w)
        dMd = d.dot(w)
        if w.dot(d0) < 0:  # fix the sign by the (partition-independent) start: same branch on any ranks
            d.scale(-1.0)
        self.A.mult(d, w)
        rayleigh = d.dot(w) / dMd - sigma
        w.destroy()
        d0.destroy()
        return d, rayleigh

    def _seed_vector(self) -> PETSc.Vec:
        """Start of the inverse iteration: a smooth pseudo-random field of the *coordinates*.

        A function of position (a few seeded Fourier modes per component) is the same on 1 or N
        ranks, unlike random numbers per dof, so a saddle escape picks the same branch in serial
        and parallel. Spaces that cannot interpolate it (mixed spaces) fall back to per-rank random
        numbers (reproducible for a given number of ranks).
        """
        rng = np.random.default_rng(self.opts.escape_seed)
        V = self.u.function_space
        bs = int(np.prod(self.u.ufl_shape)) if self.u.ufl_shape else 1
        k = rng.normal(size=(6, 3)) * 3.0
        phase = rng.uniform(0, 2 * np.pi, size=(bs, 6))
        amp = rng.normal(size=(bs, 6))

        def field(x):
            arg = (k @ x)  # (6, npts)
            return np.stack([(amp[c][:, None] * np.cos(arg + phase[c][:, None])).sum(axis=0) for c in range(bs)]) \
                if bs > 1 else (amp[0][:, None] * np.cos(arg + phase[0][:, None])).sum(axis=0)

        d = self.dx.duplicate()
        try:
            w = dolfinx.fem.Function(V)
            w.interpolate(field)
            compat.petsc_vec(w).copy(d)
        except Exception:  # noqa: BLE001 - e.g. mixed spaces without a single interpolation
            rng_local = np.random.default_rng(self.opts.escape_seed + self.comm.rank)
            d.array[:] = rng_local.standard_normal(d.getLocalSize())
        compat.set_bc(d, self.bcs, scale=0.0)
        return d

    def _escape(self, E: float, label: str) -> tuple[bool, float]:
        """Move off a converged saddle along ±d (d: the lowest mode, ‖d‖∞ = 1); (moved?, new E).

        Trial sizes grow from ``escape_size`` (a strong instability: the first size that lowers E by
        1e-10·max(|E|, 1)), then, if none did, shrink below it: along a weak instability E falls only
        within a small amplitude ~ √(|curvature|/quartic stiffness), below the first trial size, and
        by little, so there a decrease need only exceed the assembly's round-off, 1e-12·max(|E|, 1)
        (the paper's model on the heated ribbon at h = 0.04: curvature −2.6e-5, a step of 0.005
        lowers E by 1e-11). A failure says why (``verbose``).
        """
        d, rq = self.negative_curvature_direction()
        if rq >= 0:
            d.destroy()
            if self.opts.verbose:
                print0(f"  [{label or 'newton'}] saddle escape: the inverse iteration found no negative "
                       f"curvature (Rayleigh quotient {rq:.3e})", comm=self.comm)
            return False, E
        d.scale(1.0 / max(d.norm(PETSc.NormType.NORM_INFINITY), 1e-300))
        self.x.copy(self.x_old)
        # growing sizes need a decrease of 1e-10·max(|E|, 1), shrinking ones only the round-off's 1e-12
        tol = 1e-12 * max(abs(E), 1.0)
        sizes = [(self.opts.escape_size * 2.0 ** k, 100 * tol) for k in range(30)]
        sizes += [(self.opts.escape_size * 2.0 ** -k, tol) for k in range(1, 21)]
        best, lowest = None, np.inf
        for size, need in sizes:
            for sign in (1.0, -1.0):
                self.x.waxpy(sign * size, d, self.x_old)
                self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                E_try = self.energy()
                if np.isfinite(E_try):
                    lowest = min(lowest, E_try - E)
                if np.isfinite(E_try) and E_try < E - need:
                    best = (sign * size, E_try)
                    break
            if best is not None:
                break
        d.destroy()
        if best is None:
            self.x_old.copy(self.x)
            self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            if self.opts.verbose:
                print0(f"  [{label or 'newton'}] saddle escape failed: along the lowest mode (curvature "
                       f"{rq:.3e}) no step of size {sizes[-1][0]:.1e} … {sizes[29][0]:.1e} lowers E by more "
                       f"than {tol:.1e} (best change {lowest:+.3e})", comm=self.comm)
            return False, E
        if self.opts.verbose:
            print0(f"  [{label or 'newton'}] unstable state (curvature {rq:.3e}): escaping along the "
                   f"lowest mode, step {best[0]:.3g}, E {E:.10e} -> {best[1]:.10e}", comm=self.comm)
        return True, best[1]

    # ------------------------------------------------------------------ the iteration
    def solve(self, label: str = "") -> NewtonResult:
        """Minimise; raise :class:`NewtonError` (u = last accepted iterate) if it fails.

        A SIGINT or SIGTERM is acted on at the start of the next iteration, on every rank together.
        """
        with deferred_interrupts():
            return self._solve(label)

    def _solve(self, label: str) -> NewtonResult:
        o = self.opts
        t_start = time.perf_counter()
        compat.set_bc(self.x, self.bcs)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.u.x.scatter_forward()
        history: list[dict] = []
        shifts: list[float] = []
        alpha = 0.0
        E = self.energy()
        if not np.isfinite(E):
            raise NewtonError(f"{label}: the initial energy is {E} (inverted or degenerate elements in the start?)")
        t = time.perf_counter()
        rnorm = self._residual()
        r0 = max(rnorm, 1e-300)
        self.timings["assemble"] += time.perf_counter() - t
        converged, reason = False, "max_it"
        it, escapes, done = 0, 0, 0
        while it < o.max_it:
            if rnorm <= max(o.atol, o.rtol * r0) or done:
                neg, null = self.inertia()
                if (o.escape_saddles and self.B is None and escapes < o.max_escapes and neg > o.expected_negative):
                    moved, E = self._escape(E, label)
                    escapes += 1
                    if moved:
                        rnorm, done, alpha = self._residual(), 0, 0.0
                        r0 = max(rnorm, 1e-300)
                        continue
                converged, reason = True, reason if done else "residual"
                break
            poll_interrupts(self.comm)
            it += 1
            t = time.perf_counter()
            self._hessian()
            self.timings["assemble"] += time.perf_counter() - t
            # --- inertia correction: shift until the factorisation has the expected inertia
            t = time.perf_counter()
            K, Mk = self._system()
            applied = 0.0
            while True:
                if alpha != applied:
                    K.axpy(alpha - applied, Mk, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
                    applied = alpha
                ok, neg, null = self._factor(K) if self.krylov is None else self.krylov.solve(K, rnorm)
                if ok and neg == o.expected_negative and null == 0:
                    break
                alpha = o.shift0 if alpha == 0.0 else alpha * (o.shift_refine if shifts else o.shift_increase)
                if alpha > o.shift_max:
                    self.timings["factor_solve"] += time.perf_counter() - t
                    raise NewtonError(f"{label}: shift α exceeded {o.shift_max:g} without reaching the expected "
                                      f"inertia ({neg} negative, {null} null pivots) — the problem is unbounded "
                                      "below or rigid motions are not removed")
            shifts.append(alpha)
            if o.trust_region:  # the step from a trust region instead of the line search
                E, rnorm, done, reason = self._trust_step(it, E, rnorm, r0, alpha, history, label)
                alpha = alpha * o.shift_decrease if alpha > o.shift0 else 0.0
                continue
            if self.krylov is not None:
                pass  # the Krylov solve was the inertia test above: δu is in self.dx
            elif self.B is None:
                self.ksp.solve(self.b, self.dx)
            else:
                self.ksp.solve(self.br, self.dxr)
                self.B.mult(self.dxr, self.dx)
            if self.krylov is None and self.ksp.getConvergedReason() <= 0:
                raise NewtonError(f"{label}: linear solve failed, KSP reason {self.ksp.getConvergedReason()}")
            self.dx.scale(-1.0)
            self.timings["factor_solve"] += time.perf_counter() - t
            use_acc = o.geodesic and self._acceleration(alpha)
            # --- Armijo backtracking on the energy
            t = time.perf_counter()
            slope = self.b.dot(self.dx)  # R·δu < 0 for a descent direction
            if o.max_step_norm is not None:
                dmax = self.dx.norm(PETSc.NormType.NORM_INFINITY)
                if dmax > o.max_step_norm:
                    self.dx.scale(o.max_step_norm / dmax)
                    slope = self.b.dot(self.dx)
            self.x.copy(self.x_old)
            # the quadratic model's reduction along the step, for the record: with (H + αM)δu = −R,
            # δuᵀHδu = −R·δu − α δuᵀMδu
            self.M.mult(self.dx, self.r_save)
            dMd = self.dx.dot(self.r_save)
            curv = -slope - alpha * dMd
            step, accepted = 1.0, False
            while step >= o.min_step:
                self.x.waxpy(step, self.dx, self.x_old)
                if use_acc:
                    self.x.axpy(0.5 * step * step, self.acc)
                self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                E_new = self.energy()
                if np.isfinite(E_new) and E_new <= E + o.armijo * step * slope:
                    accepted = True
                    break
                # within round-off of E, a step that reduces the residual is accepted (quadratic phase)
                if np.isfinite(E_new) and abs(E_new - E) <= 1e-13 * max(abs(E), 1.0):
                    r_try = self._residual()
                    if r_try < rnorm:
                        accepted = True
                        break
                step *= o.backtrack
            if accepted and step == 1.0 and o.extrapolate:
                step, E_new = self._extrapolate(E_new, use_acc)
            self.timings["line_search"] += time.perf_counter() - t
            if not accepted:
                self.x_old.copy(self.x)
                self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                self._residual()
                alpha = max(alpha * o.shift_increase, o.shift0)  # a shorter, more gradient-like step next
                history.append({"it": it, "energy": E, "residual": rnorm, "shift": shifts[-1], "step": 0.0})
                if alpha > o.shift_max:
                    raise NewtonError(f"{label}: line search failed at every shift (energy {E:.12g}, residual {rnorm:.3e})")
                continue
            if use_acc:
                self.r_save.waxpy(-1.0, self.x_old, self.x)
                dnorm = self.r_save.norm()
            else:
                dnorm = step * self.dx.norm()
            pred = -(step * slope + 0.5 * step * step * curv)
            ared = E - E_new
            E = E_new
            t = time.perf_counter()
            rnorm = self._residual()
            self.timings["assemble"] += time.perf_counter() - t
            history.append({"it": it, "energy": E, "residual": rnorm, "shift": shifts[-1], "step": step,
                            "negative_pivots": neg, "step_norm": dnorm, "predicted": pred, "actual": ared,
                            "accelerated": bool(use_acc)})
            if o.verbose:
                print0(f"  [{label or 'newton'}] it {it:3d}  E = {E:.12e}  |R| = {rnorm:.3e}  "
                       f"shift = {shifts[-1]:.1e}  step = {step:.3g}  |du| = {dnorm:.2e}  "
                       f"ared/pred = {ared / pred if pred > 0 else float('nan'):.3f}{'  acc' if use_acc else ''}",
                       comm=self.comm)
            alpha = alpha * o.shift_decrease if alpha > o.shift0 else 0.0
            small = rnorm <= 1e3 * max(o.atol, o.rtol * r0)
            if dnorm <= o.stol * (1.0 + self.x.norm()) and small:
                done, reason = 1, "step"
            elif small and self._stagnated(history):
                done, reason = 1, "round-off floor"
        # --- stability certificate at the final state (unshifted Hessian, computed above)
        if not converged:
            neg, null = None, None
        stable = None if neg is None or neg < 0 else (neg == o.expected_negative and null == 0)
        res = NewtonResult(converged=converged, iterations=it, residual_norm=rnorm, energy=E,
                           negative_eigenvalues=neg, zero_pivots=null, stable=stable, shifts=shifts,
                           history=history, wall_time=time.perf_counter() - t_start, reason=reason)
        if not converged:
            raise NewtonError(f"{label}: no convergence in {o.max_it} iterations (residual {rnorm:.3e}, "
                              f"energy {E:.12g})")
        if o.verbose:
            print0(f"  [{label or 'newton'}] converged ({reason}) in {it} its, |R| = {rnorm:.2e}, "
                   f"E = {E:.12e}, inertia: {neg} negative / {null} null pivots "
                   f"({'stable' if stable else 'NOT a strict minimum'})", comm=self.comm)
        return res

    def _tr_solve(self) -> float:
        """δu = −(H + αM)⁻¹R with the current factorisation, into ``self.dx``; returns ‖δu‖_M (Mδu in r_save)."""
        self.ksp.solve(self.b, self.dx)
        if self.ksp.getConvergedReason() <= 0:
            raise NewtonError(f"linear solve failed, KSP reason {self.ksp.getConvergedReason()}")
        self.dx.scale(-1.0)
        self.M.mult(self.dx, self.r_save)
        return float(np.sqrt(max(self.dx.dot(self.r_save), 0.0)))

    def _trust_step(self, it: int, E: float, rnorm: float, r0: float, alpha: float, history: list[dict],
                    label: str) -> tuple[float, float, int, str]:
        """One trust-region iteration with the factorised H + αM (α: the inertia-admissible shift).

        The step is δu(σ) = −(H + σM)⁻¹R with σ ≥ α, the smallest σ with ‖δu(σ)‖_M ≤ Δ (up to 10 %):
        σ comes from Newton's method on 1/‖δu(σ)‖_M − 1/Δ (Moré & Sorensen 1983), whose derivative
        needs q = (H + σM)⁻¹Mδu, one back-substitution with the same factorisation; 1/‖δu(σ)‖ is concave
        for σ above the inertia bound, so the iterates approach σ* from below and keep the step outside
        or on the boundary. Each new σ costs one numeric factorisation (at most 6; then the step is
        scaled onto the boundary, still a descent direction). ρ = (E − E(u + δu)) / pred with the model's
        pred = −(R·δu + ½δuᵀHδu), δuᵀHδu = −R·δu − σδuᵀMδu. Radius update (Nocedal & Wright, Alg. 4.1):
        ρ < 0.25 → Δ = ``tr_shrink``·‖δu‖_M; ρ > 0.75 and ‖δu‖_M ≥ 0.9Δ → Δ = ``tr_grow``·Δ. Accepted if ρ > ``tr_eta`` (or,
        within round-off of E, if the residual falls, as in the line search); else u is restored and the
        step re-solved with the same Hessian. Δ lives for one solve; its first value is ``tr_radius0``, or
        the first step's norm. Returns (E, ‖R‖, done, reason) at the accepted state.
        """
        o = self.opts
        t = time.perf_counter()
        sigma, factorisations, rejections, secular, t_factor = alpha, 0, 0, 0, 0.0
        n = self._tr_solve()
        if it == 1 or getattr(self, "_tr_radius", None) is None:
            self._tr_radius = o.tr_radius0 if o.tr_radius0 is not None else n
        self.x.copy(self.x_old)
        while True:
            radius = self._tr_radius
            k = 0
            while n > 1.1 * radius and k < 6:
                self.ksp.solve(self.r_save, self.acc)  # q = (H + σM)⁻¹ M δu
                dMq = self.r_save.dot(self.acc)
                if not dMq > 0:
                    break
                new = sigma + (n / radius - 1.0) * n * n / dMq
                self.A.axpy(new - sigma, self.M, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
                sigma = new
                t_f = time.perf_counter()
                ok, neg, null = self._factor()
                t_factor += time.perf_counter() - t_f
                factorisations += 1
                if not (ok and neg == o.expected_negative and null == 0):
                    raise NewtonError(f"{label}: trust region: H + σM lost its inertia at σ = {sigma:.3e} "
                                      f"({neg} negative, {null} null pivots)")
                n = self._tr_solve()
                k += 1
                secular += 1
            scale = min(1.0, radius / n) if n > 1.1 * radius else 1.0
            if scale < 1.0:
                self.dx.scale(scale)
            slope = self.b.dot(self.dx)
            dMd = self.dx.dot(self.r_save) * scale  # r_save = M δu before the scaling
            curv = -scale * slope - sigma * dMd  # (cδu)ᵀH(cδu) = c²(−R·δu − σδuᵀMδu), slope = cR·δu
            pred = -(slope + 0.5 * curv)
            step_norm = n * scale
            self.x.waxpy(1.0, self.dx, self.x_old)
            self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            E_new = self.energy()
            ared = E - E_new if np.isfinite(E_new) else -np.inf
            rho = ared / pred if pred > 0 else -np.inf
            accepted, r_trial = rho > o.tr_eta, False
            if not accepted and np.isfinite(E_new) and abs(E_new - E) <= 1e-13 * max(abs(E), 1.0):
                r_trial = True
                accepted = self._residual() < rnorm  # round-off: ρ is noise, the residual decides
                rho = 1.0 if accepted else rho
            if rho < 0.25:
                self._tr_radius = o.tr_shrink * step_norm
            elif rho > 0.75 and step_norm >= 0.9 * radius:
                self._tr_radius = o.tr_grow * radius
            if accepted:
                break
            rejections += 1
            self.x_old.copy(self.x)
            self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            if rejections > 40 or sigma > o.shift_max:
                self._residual()
                raise NewtonError(f"{label}: trust region: {rejections} rejected steps (energy {E:.12g}, "
                                  f"residual {rnorm:.3e}, radius {self._tr_radius:.3e})")
            if r_trial:
                self._residual()  # b back to R at u
            elif self.aux is not None:
                self._update_aux()
            n = self._tr_solve()  # the unscaled step at σ again (same factorisation)
        self.timings["factor_solve"] += t_factor
        self.timings["line_search"] += time.perf_counter() - t - t_factor
        t = time.perf_counter()
        rnorm = self._residual()
        self.timings["assemble"] += time.perf_counter() - t
        dnorm = self.dx.norm()
        history.append({"it": it, "energy": E_new, "residual": rnorm, "shift": sigma, "step": 1.0,
                        "inertia_shift": alpha, "negative_pivots": o.expected_negative, "step_norm": dnorm,
                        "predicted": pred, "actual": ared, "accelerated": False, "radius": radius, "rho": rho,
                        "step_norm_M": step_norm,
                        "tr_rejections": rejections, "tr_factorisations": factorisations, "tr_secular": secular})
        if o.verbose:
            print0(f"  [{label or 'newton'}] it {it:3d}  E = {E_new:.12e}  |R| = {rnorm:.3e}  shift = {sigma:.1e} "
                   f"(inertia {alpha:.1e})  |du|_M = {step_norm:.2e}  radius = {radius:.2e}  rho = {rho:.3f}  "
                   f"rejected {rejections}  factorisations +{factorisations}", comm=self.comm)
        done, reason = 0, "max_it"
        small = rnorm <= 1e3 * max(o.atol, o.rtol * r0)
        if dnorm <= o.stol * (1.0 + self.x.norm()) and small:
            done, reason = 1, "step"
        elif small and self._stagnated(history):
            done, reason = 1, "round-off floor"
        return E_new, rnorm, done, reason

    def _extrapolate(self, E1: float, curved: bool = False) -> tuple[float, float]:
        """From the accepted full step, double it while the energy falls; u ends at the best step
        (on the curved path u + tδu + ½t²a if ``curved``)."""
        step, E_best = 1.0, E1
        tiny = 1e-14 * max(abs(E1), 1.0)
        for _ in range(self.opts.extrapolate):
            self.x.waxpy(2.0 * step, self.dx, self.x_old)
            if curved:
                self.x.axpy(2.0 * step * step, self.acc)
            self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            E_try = self.energy()
            if not (np.isfinite(E_try) and E_try < E_best - tiny):
                break
            step, E_best = 2.0 * step, E_try
        self.x.waxpy(step, self.dx, self.x_old)
        if curved:
            self.x.axpy(0.5 * step * step, self.acc)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return step, E_best

    def _acceleration(self, alpha: float) -> bool:
        """The geodesic acceleration a = −(H + αM)⁻¹ T, T = D³E[δu, δu], into ``self.acc``.

        T from one residual at u + εδu: R(u + εδu) = R + εHδu + ½ε²T + O(ε³) with
        Hδu = −R − αMδu (the shifted solve), so T ≈ 2(R(u + εδu) − (1 − ε)R + εαMδu)/ε². Returns
        False (plain Newton step) if the acceleration is not small against the step
        (2‖a‖ > geodesic_ratio·‖δu‖: the second-order path would not be trustworthy) or not finite.
        ``self.b`` (= R at u) and u are restored.
        """
        o, eps = self.opts, self.opts.geodesic_eps
        t = time.perf_counter()
        self.b.copy(self.r_save)
        self.x.copy(self.x_old)
        self.x.axpy(eps, self.dx)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self._residual()  # into self.b
        T = self.b
        T.axpy(-(1.0 - eps), self.r_save)
        if alpha:
            self.M.mult(self.dx, self.acc)
            T.axpy(eps * alpha, self.acc)
        T.scale(2.0 / eps ** 2)
        self.ksp.solve(T, self.acc)
        self.acc.scale(-1.0)
        self.r_save.copy(self.b)
        self.x_old.copy(self.x)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        if self.aux is not None:
            self._update_aux()
        an, dn = self.acc.norm(), self.dx.norm()
        self.timings["acceleration"] = self.timings.get("acceleration", 0.0) + time.perf_counter() - t
        return bool(np.isfinite(an) and 2.0 * an <= o.geodesic_ratio * dn)

    def _stagnated(self, history: list[dict]) -> bool:
        """The residual sits at its round-off floor: over the last ``stall_its`` accepted steps it fell
        by less than 2× and the energy did not change beyond round-off.

        Measured on P3 slabs at h ≤ 0.01 (docs/solvers.md, "Convergence"): the residual
        stalls at ≈ 5e-12 while atol = newton_atol·h·|S| is 1.5e-12 at h = 0.005, and the Newton took
        tens of steps of round-off size per AL loop. Only used once the residual is small
        (≤ 1e3·atol), so it never stops a Newton that is still far from a critical point.
        """
        k = self.opts.stall_its
        steps = [h for h in history if h["step"] > 0]
        if len(steps) <= k:
            return False
        last, ref = steps[-k:], steps[-k - 1]
        e_scale = 1e-13 * max(abs(ref["energy"]), 1.0)
        return (min(h["residual"] for h in last) > 0.5 * ref["residual"]
                and max(abs(h["energy"] - ref["energy"]) for h in last) <= e_scale)

    def destroy(self) -> None:
        """Free the PETSc objects (collective)."""
        extra = (self.Auu, self.Auz, self.Azz, self.C, self.Ct, self.PtAP, self.bz) if self.aux is not None else ()
        if self.B is not None:
            extra += tuple(m for m in (self.Ar, self.Mr, self.br, self.dxr) if m is not None)
        for obj in (self.ksp, self.A, self.M, self.b, self.dx, self.x_old, self.acc, self.r_save) + extra:
            obj.destroy()
        _release_options(self.opts.prefix, self.opts.petsc_options)
        if self.krylov is not None:
            self.krylov.destroy()


class _KrylovStep:
    """The iterative linear path of the Newton step: CG + GAMG on K = H + αM (``NewtonOptions.linear``).

    The inertia test of the direct path becomes CG's curvature test: CG stops with
    ``DIVERGED_INDEFINITE_MAT`` when a search direction p has pᵀKp ≤ 0 (``_PC`` when the preconditioner
    is found indefinite), and the Newton then raises the shift exactly as after a factorisation with
    negative pivots. When CG meets no negative curvature, all its iterates are descent directions
    (every pᵢᵀKpᵢ > 0, so −R·δu = Σ aᵢ (rᵢᵀzᵢ) > 0); a step along an undetected negative direction is
    caught by the energy line search, and the final direct certificate flags a saddle.

    GAMG gets the rigid-body modes ω × y (y = X + u the current positions; translations and rotations)
    as near-nullspace, recomputed at every Hessian: the energy is invariant under rotations of y, so
    they are (near-)null directions of the unconstrained Hessian at any state. Scalar spaces keep
    GAMG's default (the constant).

    The tolerance: fixed (``krylov_rtol``), or the Eisenstat–Walker forcing term (choice 2)
    η_k = γ(‖R_k‖/‖R_{k−1}‖)², safeguarded by γη²_{k−1} when that exceeds 0.1, capped at
    ``krylov_rtol_max`` and floored at 0.1·atol/‖R_k‖ (the linear residual need not go below the
    Newton's own target). Retries at a larger shift keep η.
    """

    def __init__(self, newton: InertiaNewton, rigid_positions: Callable[[np.ndarray], np.ndarray] | None) -> None:
        o = newton.opts
        if o.linear not in LINEAR_PATHS:
            raise ValueError(f"linear must be one of {', '.join(LINEAR_PATHS)} (got {o.linear!r})")
        if newton.B is not None or newton.aux is not None or o.geodesic or o.trust_region or o.expected_negative:
            raise ValueError(f"linear={o.linear!r} solves the full, unreduced minimisation only: no subspace, "
                             "eliminated field, geodesic step, trust region (they reuse the factorisation) or "
                             "expected negative pivots (use 'direct')")
        self.nw = newton
        self.rigid_positions = rigid_positions
        self.ksp = PETSc.KSP().create(newton.comm)
        self.prefix = prefix = f"{o.prefix}cg_"
        self.ksp.setOptionsPrefix(prefix)
        _set_options(prefix, CG_GAMG)
        self.ksp.setFromOptions()
        self.eta: float | None = None
        self.r_prev: float | None = None
        #: one record per CG solve: residual, shift, tolerance, iterations, PETSc reason
        self.records: list[dict] = []
        self._modes: list[PETSc.Vec] = []

    def _forcing(self, rnorm: float) -> float:
        o = self.nw.opts
        if o.krylov_rtol is not None:
            return float(o.krylov_rtol)
        if self.eta is None or self.r_prev is None:
            eta = o.krylov_rtol_max
        elif rnorm == self.r_prev:  # a retry at a larger shift
            return self.eta
        else:
            gamma = 0.9
            eta = gamma * (rnorm / self.r_prev) ** 2
            if gamma * self.eta ** 2 > 0.1:
                eta = max(eta, gamma * self.eta ** 2)
            eta = min(eta, o.krylov_rtol_max)
        eta = max(eta, min(o.krylov_rtol_max, 0.1 * o.atol / max(rnorm, 1e-300)))
        self.eta, self.r_prev = eta, rnorm
        return eta

    def _near_nullspace(self, K: PETSc.Mat) -> None:
        """The rigid-body modes at the current state on K (orthonormalised), for GAMG's aggregation."""
        V = self.nw.u.function_space
        bs = V.dofmap.index_map_bs
        gdim = V.mesh.geometry.dim
        if bs != gdim or bs not in (2, 3):
            return
        n = V.dofmap.index_map.size_local
        X = V.tabulate_dof_coordinates()[:n, :gdim]
        if self.rigid_positions is not None:
            X = self.rigid_positions(X)
        y = X + self.nw.u.x.array[: n * bs].reshape(n, bs)
        # new vectors at every call: PETSc (3.22, Debian 13) locks a near-nullspace's vectors read-only
        modes = [self.nw.dx.duplicate() for _ in range(3 if bs == 2 else 6)]
        fields = [np.eye(bs)[i][None, :].repeat(n, axis=0) for i in range(bs)]
        if bs == 2:
            fields.append(np.stack([-y[:, 1], y[:, 0]], axis=1))
        else:
            zero = np.zeros(n)
            fields += [np.stack([zero, -y[:, 2], y[:, 1]], axis=1), np.stack([y[:, 2], zero, -y[:, 0]], axis=1),
                       np.stack([-y[:, 1], y[:, 0], zero], axis=1)]
        for vec, f in zip(modes, fields):  # modified Gram–Schmidt (collective dots)
            vec.array[:] = f.ravel()
        for i, vec in enumerate(modes):
            for w in modes[:i]:
                vec.axpy(-vec.dot(w), w)
            vec.scale(1.0 / vec.norm())
        ns = PETSc.NullSpace().create(vectors=modes, comm=self.nw.comm)
        K.setNearNullSpace(ns)
        ns.destroy()
        for vec in self._modes:  # the previous state's (the null space holds its own references)
            vec.destroy()
        self._modes = modes

    def solve(self, K: PETSc.Mat, rnorm: float) -> tuple[bool, int, int]:
        """Solve K δu = R into ``dx`` (the Newton negates it); (ok, negative, null) as the factorisation's
        inertia test reads: (True, 1, 0) when CG met negative curvature, (False, -1, -1) on a failure."""
        nw, o = self.nw, self.nw.opts
        eta = self._forcing(rnorm)
        R = PETSc.KSP.ConvergedReason
        self._near_nullspace(K)
        self.ksp.setOperators(K)
        self.ksp.setTolerances(rtol=eta, atol=0.0, max_it=o.krylov_max_it)
        nw.dx.set(0.0)
        try:
            self.ksp.solve(nw.b, nw.dx)
            reason = self.ksp.getConvergedReason()
        except PETSc.Error:
            reason = R.DIVERGED_PCSETUP_FAILED
        # the bc rows of K are the identity: dx there is R's bc entry exactly, as the direct solve gives it
        # (CG leaves it within its tolerance, and a bc value off by that lowers E below the minimum)
        compat.set_bc(nw.dx, nw.bcs, x0=nw.x, scale=-1.0)
        its = self.ksp.getIterationNumber()
        self.records.append({"residual": float(rnorm), "eta": float(eta), "iterations": int(its), "reason": int(reason)})
        if reason in (R.DIVERGED_INDEFINITE_MAT, R.DIVERGED_INDEFINITE_PC):
            return True, 1, 0
        if reason > 0:
            return True, 0, 0
        descent = nw.b.dot(nw.dx)  # R·K⁻¹R > 0: −δu descends
        if reason == R.DIVERGED_MAX_IT and np.isfinite(descent) and descent > 0:
            return True, 0, 0
        return False, -1, -1

    def destroy(self) -> None:
        self.ksp.destroy()
        _release_options(self.prefix, CG_GAMG)
        for v in self._modes:
            v.destroy()


def _assemble_parts(mat: PETSc.Mat, parts: Sequence, bcs: list, diagonal: float | None = None) -> None:
    """Zero ``mat`` and assemble the sum of the bilinear forms ``parts`` (same spaces: same sparsity).

    ``diagonal``: the value put on the bc rows of a square operator, from the last part only
    (right whether dolfinx inserts or adds it); None for a rectangular block (bc rows just zeroed).
    """
    mat.zeroEntries()
    last = len(parts) - 1
    for k, j in enumerate(parts):
        if diagonal is None:
            dolfinx.fem.petsc.assemble_matrix(mat, j, bcs=bcs)
        else:
            dolfinx.fem.petsc.assemble_matrix(mat, j, bcs=bcs, diagonal=diagonal if k == last else 0.0)
        if k < last:
            mat.assemble(PETSc.Mat.AssemblyType.FLUSH)
    mat.assemble()


def _degree(V) -> int:
    el = V.ufl_element()
    return el.degree() if callable(getattr(el, "degree", None)) else int(getattr(el, "embedded_superdegree", 2))
