"""The 3D slab with an area-preserving mid-surface: det C_mid = 1 on ζ = 0, beside det F = 1.

Why: the plain slab (``solver.slab3d``) converges to the free-thickness blended model, not to the
paper's area-preserving one (``docs/validation.md``: E₃D − E_paper = −hΔf₁(1 + O(h))). This variant
adds the paper's hypothesis eq. det_C=1 as a constraint on the 3D body, for a like-for-like
comparison with the paper's 2D model (``docs/slab3d_area.md``: model, checks, results).

Formulation (everything of :class:`solver.slab3d.SlabProblem` is kept: P2/P3 displacement on the
scaled mesh, the det F = 1 augmented Lagrangian with its DG0 multiplier λ, the 3-2-1 support,
starts, diagnostics):

* mesh: an even number of layers, so that ζ = 0 is a plane of interior facets (tag ``mid``);
* constraint quantity g = det C_mid − 1, C_mid = (∂_α f·∂_β f) from the first two columns of F,
  evaluated on the ``mid`` facets (``forms.slab_area``; tangential derivatives, single-valued);
* augmented Lagrangian on the mid-surface, scaled like the bulk terms (energy per area ~ 2h·density):
  ∫_mid 2h [−μ g + ½κ_mid g²] dS, with μ a DG0 function on *cells* used through avg(μ): every
  mid facet has one cell above and one below; both carry the facet's multiplier (a tet has at
  most one face on the plane; cells touching it only by an edge or a vertex carry a dead 0);
* the discrete constraint is the **facet mean** of g by the rule ``mid_quadrature`` (default: the
  energy's), ḡ_f = 0 on every mid facet, driven below ``al_tol`` by μ ← μ − κ_mid ḡ, updated in the
  same outer loop as λ; with ``mid_quadrature = 1`` the mean is the centroid value (κ-independent, but
  measured to leak: one point per P3 facet lets the mid-surface grow between the centroids). The pointwise penalty acts on g − ḡ as well (like the P3 bulk
  constraint and the 2D model's (κ/2)‖g − P_Q g‖²): a κ-dependent part of the discrete model,
  measured in ``docs/slab3d_area.md``. The inner problems are pure minimisations (inertia 0); the
  constraint only raises the energy, so it is bounded below by the free slab's;
* starts: the scene path's ``lift2d`` (``solver.run``) solves the paper's 2D model on the same S and h,
  lifted with :meth:`SlabProblem.start_from_sheet` (thickness stretch 1/|a| ≈ 1 on det C = 1); the
  multipliers start at the homogeneous values λ = 2, μ = ρ^(−1/2) − 1 (patch state, below).

Homogeneous state (uniform director m, flat, away from the lateral faces): det C_mid = 1 and
det F = 1 force the thickness stretch 1; the in-plane stretches λ₁ (along m) and 1/λ₁ minimise
F = λ₁²/ρ + λ₁⁻² + 1, so λ₁ = ρ^(1/4) and 2F = 2 + 4ρ^(−1/2) = f₁ of the paper's model
(``forms.energies.min_stretching_density(..., AREA_PRESERVING)``); top/bottom traction-free gives
λ = 2, and the in-plane bulk stress is balanced by the mid-surface tension: μ = ρ^(−1/2) − 1.
Because that stress sits in the bulk but the constraint only on ζ = 0, the lateral faces (free)
are *not* traction-free in the homogeneous state: the slab relaxes in an edge layer of width ~h
(energy O(h²) per unit edge length) that no 2D model has.
"""
from __future__ import annotations

import dataclasses

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from petsc4py import PETSc

from nemablend.forms import slab_area as areaforms
from nemablend.forms.energies import rho
from nemablend import compat
from nemablend.solver.mpiutils import allmax, assemble_scalar
from nemablend.solver.newton import InertiaNewton
from nemablend.solver.slab3d import SlabError, SlabOptions, SlabProblem


@dataclasses.dataclass
class AreaSlabOptions(SlabOptions):
    """:class:`SlabOptions` plus the mid-surface constraint's parameters."""

    kappa_mid: float | None = None  #: AL penalty of det C_mid = 1 (density units); None: = kappa
    mid_quadrature: int | None = None  #: rule on the mid facets (mean constraint); None: = quadrature; 1: centroid
    prefix: str = "slab3d_area_"

    def validate(self) -> None:
        super().validate()
        if self.kappa_mid is not None and not self.kappa_mid > 0:
            raise SlabError(f"kappa_mid must be positive (got {self.kappa_mid})")
        if self.mid_quadrature is not None and self.mid_quadrature < 1:
            raise SlabError(f"mid_quadrature must be >= 1 (got {self.mid_quadrature})")


class AreaSlabProblem(SlabProblem):
    """:class:`SlabProblem` with the mid-surface constrained to det C_mid = 1 (see the module doc).

    Args:
        md: ``meshes.MeshData`` of the scaled slab, with an even number of layers (a ``mid`` tag).
        director: as for :class:`SlabProblem`.
        opts: :class:`AreaSlabOptions`.
    """

    def __init__(self, md, director="ribbon", opts: AreaSlabOptions | None = None, activation=None) -> None:
        if "mid" not in md.names:
            raise SlabError("the area-preserving slab needs a mid-surface facet plane: use an even number of layers")
        super().__init__(md, director, opts or AreaSlabOptions(), activation=activation)

    def _setup(self, director) -> None:
        super()._setup(director)  # builds the bulk forms and a Newton on them (replaced below)
        o, msh = self.opts, self.msh
        self.kappa_mid = dolfinx.fem.Constant(msh, np.float64(o.kappa if o.kappa_mid is None else o.kappa_mid))
        self.mu = dolfinx.fem.Function(self.Q, name="mid_multiplier")
        self.mu_mean = dolfinx.fem.Function(self.Q, name="mid_defect_mean")
        qm = o.quadrature if o.mid_quadrature is None else o.mid_quadrature
        msh.topology.create_connectivity(2, 3)
        dS = ufl.Measure("dS", domain=msh, subdomain_data=self.md.facet_tags,
                         metadata={"quadrature_degree": qm})(self.md.names["mid"])
        self.dS_mid = dS
        g = areaforms.midsurface_area_defect(self.u)
        self.g_mid = g
        mid = (-ufl.avg(self.mu) * g + 0.5 * self.kappa_mid * g ** 2) * 2.0 * self.h * dS
        self.mid_form = mid
        # joined to the first part (the bulk energy): the Newton takes the Hessian's sparsity from the first
        # part, which must therefore contain the interior-facet couplings across ζ = 0 (as a separate part, those
        # entries were missing and every step needed the maximal shift). dx and dS are different integrals, so
        # no kernel mixes quadrature rules (the FFCx miscompilation of solver/slab3d.py does not arise).
        parts = list(self.energy_parts)
        self.energy_parts = [parts[0] + mid] + parts[1:]
        self.newton.destroy()
        nopts = dataclasses.replace(self.newton.opts)
        self.newton = InertiaNewton(self.energy_parts, self.u, self.bcs, options=nopts)
        qv = ufl.TestFunction(self.Q)
        self._gmean = compat.form(ufl.avg(qv) * g * dS)
        self._facetarea = dolfinx.fem.petsc.assemble_vector(compat.form(ufl.avg(qv) * dS))
        self._facetarea.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._on_mid = self._facetarea.array > 0  # owned cells with a face on ζ = 0
        one = dolfinx.fem.Constant(msh, np.float64(1.0))
        self._mid_area = assemble_scalar(compat.form(one * dS), self.comm)  # = |S|
        # diagnostics with a fixed rich rule (degree 8: det C_mid of P3 is of degree 8), independent of the
        # constraint's rule: with the 1-point rule the constrained quantity says nothing about the true area
        dS8 = ufl.Measure("dS", domain=msh, subdomain_data=self.md.facet_tags,
                          metadata={"quadrature_degree": 8})(self.md.names["mid"])
        self._gsq = compat.form(g ** 2 * dS8)
        self._Jmid = compat.form(areaforms.midsurface_area_stretch(self.u) * dS8)
        self._mid_term = compat.form(mid)
        s_rho = float(rho(o.s0, o.s))
        self.mu.x.array[:] = s_rho ** -0.5 - 1.0  # the homogeneous surface tension (module doc)

    # ------------------------------------------------------------------ constraint
    def mid_defect_means(self) -> np.ndarray:
        """ḡ per cell (local array incl. ghosts): the facet mean of det C_mid − 1 on the cell's mid face, 0 elsewhere."""
        b = dolfinx.fem.petsc.assemble_vector(self._gmean)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        out = np.zeros_like(b.array)  # owned cells (PETSc's array), then scattered to the ghosts
        out[self._on_mid] = b.array[self._on_mid] / self._facetarea.array[self._on_mid]
        b.destroy()
        self.mu_mean.x.array[: len(out)] = out
        self.mu_mean.x.scatter_forward()
        return self.mu_mean.x.array

    def mid_residual(self) -> dict:
        """max_f |ḡ_f| (the discrete constraint), L2 of g over S, mean area ratio ∫J_mid/|S|, multiplier range."""
        gm = self.mid_defect_means()
        n = self.Q.dofmap.index_map.size_local
        cmax = allmax(float(np.max(np.abs(gm[:n]))) if n else 0.0, self.comm)
        l2 = np.sqrt(max(assemble_scalar(self._gsq, self.comm), 0.0) / self._mid_area)
        mu = self.mu.x.array[:n][self._on_mid]
        return {"facet_mean_max": cmax, "L2": float(l2),
                "area_ratio": assemble_scalar(self._Jmid, self.comm) / self._mid_area,
                "mu_min": -allmax(float(-mu.min()) if len(mu) else -np.inf, self.comm),
                "mu_max": allmax(float(mu.max()) if len(mu) else -np.inf, self.comm),
                "al_term": assemble_scalar(self._mid_term, self.comm)}

    def constraint_violations(self) -> dict[str, float]:
        """Both discrete constraints: max |J − 1| per cell and max |ḡ| per mid-plane facet."""
        out = super().constraint_violations()
        self._gm = gm = self.mid_defect_means()
        n = self.Q.dofmap.index_map.size_local
        out["mid_constraint"] = allmax(float(np.max(np.abs(gm[:n]))) if n else 0.0, self.comm)
        return out

    def update_multipliers(self) -> None:
        """λ ← λ − κ(J̄ − 1) and μ ← μ − κ_mid ḡ."""
        super().update_multipliers()
        self.mu.x.array[:] -= float(self.kappa_mid.value) * self._gm
        self.mu.x.scatter_forward()

    def inertia(self, kappa_factor: float = 1.0) -> tuple[int, int]:
        """Negative and null pivots of the AL Hessian, both penalties (κ, κ_mid) scaled by ``kappa_factor``."""
        k0 = float(self.kappa_mid.value)
        self.kappa_mid.value = k0 * kappa_factor
        try:
            return super().inertia(kappa_factor)
        finally:
            self.kappa_mid.value = k0

    def start_flat(self) -> None:
        """The slab's flat start at s = s₀, where the stress-free reference has no surface tension: μ = 0."""
        super().start_flat()
        self.mu.x.array[:] = 0.0

    def start_from_sheet(self, y2d, s=None) -> dict:
        """The base lift (thickness stretch 1/|a|), then the constrained homogeneous multipliers."""
        out = super().start_from_sheet(y2d, s)
        self.lam.x.array[:] = 2.0
        self.mu.x.array[:] = float(rho(self.opts.s0, float(self.s.value))) ** -0.5 - 1.0
        return out

    def start_lift(self, midsurface, normal, thickness_stretch=None, s=None) -> None:
        """The base lift with thickness stretch 1 (default; the constrained value), constrained multipliers."""
        super().start_lift(midsurface, normal, 1.0 if thickness_stretch is None else thickness_stretch, s)
        self.lam.x.array[:] = 2.0
        self.mu.x.array[:] = float(rho(self.opts.s0, float(self.s.value))) ** -0.5 - 1.0

    def diagnostics(self, samples=None, ribbon_ends=None):
        d, ref, deff = super().diagnostics(samples, ribbon_ends)
        d["mid_constraint"] = self.mid_residual()
        return d, ref, deff

    def dofs(self) -> dict[str, int]:
        """The slab's counts and ``mid_multiplier``: the mid-plane facets (one μ each, carried by both cells)."""
        d = super().dofs()
        d["mid_multiplier"] = int(self.comm.allreduce(int(self._on_mid.sum())) // 2)
        return d


# ====================================================================== drivers
def window_indicator(V0, window: tuple[float, float, float, float]) -> dolfinx.fem.Function:
    """DG0 indicator of the cells whose centroid (x, y) lies in ``window`` = (x0, x1, y0, y1)."""
    chi = dolfinx.fem.Function(V0)
    x0, x1, y0, y1 = window
    chi.interpolate(lambda x: ((x[0] > x0) & (x[0] < x1) & (x[1] > y0) & (x[1] < y1)).astype(np.float64))
    chi.x.scatter_forward()
    return chi


def slab_window_energy(prob: SlabProblem, window) -> tuple[float, float]:
    """(∫ F(C) dV over the cells above ``window``, the window's reference area from those cells)."""
    chi = window_indicator(prob.Q, window)
    e = assemble_scalar(compat.form(chi * prob.W * prob.h * prob.dxq), prob.comm)
    a = assemble_scalar(compat.form(0.5 * chi * prob.dx1), prob.comm)
    return e, a


def sheet_window_energy(P, window) -> tuple[float, float]:
    """(∫ (h f1 + h³ f3) dA over the cells of a Sheet2D in ``window``, their area)."""
    P.update_lifting()
    chi = window_indicator(compat.function_space(P.msh, "DG", 0), window)
    W = P.density(ufl.grad(P.y), P.L)["total"]
    e = assemble_scalar(compat.form(chi * W * P.dx), P.comm)
    a = assemble_scalar(compat.form(chi * ufl.dx(domain=P.msh, metadata={"quadrature_degree": 0})), P.comm)
    return e, a
