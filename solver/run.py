"""The one path from a scene to a result: mesh → problem → start → continuation → certificate →
diagnostics → outputs (``solve(scene) -> Result``).

The CLI, every demo, and the studies call :func:`solve`; the problem classes
(:class:`~nemablend.solver.sheet2d.Sheet2D`, :class:`~nemablend.solver.slab3d.SlabProblem`) do not
import each other: the 2D-lift start of a 3D slab (a 2D free-thickness solve of the same scene,
lifted through the thickness) lives here, where the two meet.

Only what a scene needs is built: a 2D scene compiles no 3D kernel, a stretching-only model no
bending kernel (the problem classes skip them), the ribbon's closed-form comparison (energy, radius,
shape error, theorema egregium) runs only on ribbon scenes with ``output.reference``, and fields and
figures are written only when ``output.fields`` / ``output.png`` ask for them.

Everything here is collective: call it on every rank with the same scene.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from mpi4py import MPI

from nemablend.solver.mpiutils import Timer, allmax, print0
from nemablend.solver.resume import RunRecord, active_run, check_resume, continuation_setup, interrupted, recording, resumed_from
from nemablend.solver.scene import Scene, SceneError

#: 2D model names of a scene → Sheet2D model names
SHEET_MODELS = {"2d-blended": "blended", "2d-blended-free": "blended-free", "2d-stretch": "stretch",
                "2d-stretch-free": "stretch-free", "2d-blended-free-relaxed": "blended-free-relaxed"}
#: relative z-span of the deformed mid-surface below which a state is reported flat (Newton
#: tolerances leave ~1e-10; any buckled state found in the studies has ≥ 1e-3)
FLAT_TOL = 1e-6


@dataclasses.dataclass
class Result:
    """What :func:`solve` returns: the summary (also written as ``summary.json``) and the folder."""

    summary: dict
    outdir: Path | None

    @property
    def converged(self) -> bool:
        return bool(self.summary["converged"])

    @property
    def stable(self) -> bool | None:
        return self.summary["stable"]


# ============================================================================ geometry
def _ribbon(sc: Scene):
    """The closed-form sphere ribbon of the scene's model (uniform s > s0 only), or None."""
    from nemablend.forms import SphereRibbon
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS

    if sc.domain.kind != "ribbon" or not sc.uniform_activation or not sc.s > sc.s0:
        return None
    return SphereRibbon(sc.s0, sc.s, model=FREE_THICKNESS if sc.free_thickness else AREA_PRESERVING)


def domain_length(sc: Scene) -> float:
    """The x-extent of a ribbon or rectangle (``"full"``: the closing length ℓ of the paper's ribbon)."""
    d = sc.domain
    if d.length == "full":
        rib = _ribbon(sc)
        if rib is None:
            raise SceneError(f"scene key 'domain.length' = 'full': the closing length ℓ exists for the sphere "
                             f"ribbon (uniform s > s0); this scene has s0 = {sc.s0}, s = {sc.s!r}: give a number")
        # the ribbon's ℓ does not depend on the model (the free-thickness zone is a uniform dilation)
        from nemablend.forms import SphereRibbon

        return SphereRibbon(sc.s0, sc.s).ell
    return float(d.length)


def _ribbon_refinement(sc: Scene) -> float:
    """How much finer than the tuned default a ribbon's mesh must be: max(R_ref/R, √(R_ref/R)), R the
    radius of the scene's closed-form zone (1 without one), R_ref the one the ribbon defaults were tuned
    on (the same model at s0 = 1/2 -> s = 1: R_free ≈ 1.906, R_area ≈ 1.861), so exactly 1 there.

    Two length scales: the free edges' layer √(hR) (size ∝ √(hR): the factor √(R_ref/R)) and the
    curvature (an element subtends the angle it does on the default ribbon at the same h: size ∝ R,
    the factor R_ref/R); the finer one wins (the curvature for tighter zones). Measured at
    s0 = -1/2 -> s = 1/2 (R_free ≈ 1.02), h = 0.01: the edge-layer factor alone (10 cells across) leaves
    the energy 1.1e-5 above the analytic zone's, an admissible competitor; with the curvature's
    (14 across) it lies 5e-6 below it (docs/stress.md)."""
    rib = _ribbon(sc)
    if rib is None:
        return 1.0
    from nemablend.forms import SphereRibbon

    k = float(SphereRibbon(0.5, 1.0, model=rib.model).R / rib.R)
    return max(k, math.sqrt(k))


def default_size(sc: Scene) -> float:
    """The in-plane element size of the scene's length-scale rule (docs/scenes.md).

    The free edges relax over √(hR) and the in-plane size must resolve about half of it
    (membrane locking otherwise); R is the sheet's curvature radius, taken as 1 (the width or
    radius) when no closed form gives it. 2D: √(hR)/2 (0.05 at h = 0.01 on the unit disk; the
    ribbon's 2D structured default is the cell rule of :func:`ribbon_cells`); 3D P3 sheets resolve
    the layer with 0.14 at h = 0.01 on the ribbon (docs/solver3d.md), scaled like √h. A ribbon with
    a closed-form zone divides this by :func:`_ribbon_refinement` (1 on the default ribbon).
    """
    d = sc.domain
    L = d.radius if d.kind in ("disk", "annulus") else 1.0
    k = 1.0 / _ribbon_refinement(sc) if d.kind == "ribbon" else 1.0
    if sc.is3d:
        return min(0.14 * math.sqrt(sc.h / 0.01) * k * L, 0.25 * L)
    return min(0.5 * math.sqrt(sc.h * L) * k, 0.1 * L)


def ribbon_cells(sc: Scene, length: float, size: float | None = None) -> tuple[int, int]:
    """Structured cells of a 2D ribbon/rectangle: ``domain.cells``, else from ``size``, else the demo rule
    (ny = 2·round(4√(0.01/h)·f) ≥ 4 across the width, f from :func:`_ribbon_refinement`: 8 at
    h = 0.01 on the default ribbon, the mesh whose energy is within ~1e-6 of its mesh limit,
    docs/solver2d.md; nx for square-ish cells, even)."""
    d = sc.domain
    if d.cells is not None:
        return int(d.cells[0]), int(d.cells[1])
    size = size if size is not None else d.size
    if size is not None:
        nx = max(2, int(math.ceil(length / size - 1e-9)))
        nx += nx % 2
        return nx, max(2, int(math.ceil(d.width / size - 1e-9)))
    # 1 on the default ribbon (8 cells at h = 0.01), finer for a tighter zone (14 at s0 = -1/2 -> s = 1/2)
    f = _ribbon_refinement(sc) if d.kind == "ribbon" else 1.0
    ny = max(4, 2 * round(4 * math.sqrt(0.01 / sc.h) * f))
    return 2 * max(1, round(length * ny / (2 * d.width))), ny


def hole_radius(sc: Scene) -> float:
    """The radius of the hole the mesh of a disk or annulus leaves at the centre: the annulus's inner
    radius, or a defect's core when it is a hole (``director.core = "hole"``); 0 for none."""
    d, m = sc.domain, sc.director
    inner = d.inner_radius if d.kind == "annulus" else 0.0
    if m.kind == "defect" and m.core == "hole":
        inner = max(inner, m.core_radius)
    return inner


def grading(sc: Scene, size: float) -> dict:
    """The mesh builders' grading keywords for ``domain.edge_size``: the size grows linearly from the
    edge size at the free edges (and a defect's hole) to ``size`` over ``domain.grading_length`` (None:
    10 edge sizes). Structured rectangles get graded grid lines (``meshes.graded_levels``), every gmsh
    mesh a size field of the distance to the boundary. {} for a uniform mesh."""
    from nemablend import meshes

    d = sc.domain
    if d.edge_size is None or d.edge_size >= size:
        return {}
    e, g = d.edge_size, d.grading_length or 10 * d.edge_size
    if d.kind in ("ribbon", "rectangle"):
        L, W = domain_length(sc), d.width
        if d.mesh == "structured":
            return {"x_levels": meshes.graded_levels(L, size, e, g), "y_levels": meshes.graded_levels(W, size, e, g)}
        return {"size_field": lambda x, y: min(size, e + (size - e) * max(min(x, L - x, y, W - y), 0.0) / g)}
    inner = hole_radius(sc)

    def field(x, y):  # disks and annuli are centred at the origin
        r = math.hypot(x, y)
        dist = d.radius - r if inner <= 0 else min(d.radius - r, r - inner)
        return min(size, e + (size - e) * max(dist, 0.0) / g)

    return {"size_field": field}


def triangulation(sc: Scene, comm, size: float):
    """The triangulation of S (rank 0) for every domain but the structured 2D ribbon/rectangle without
    grading (:func:`mesh_2d`); graded by ``domain.edge_size`` (:func:`grading`)."""
    from nemablend import meshes

    d = sc.domain
    kw = grading(sc, size)
    if d.kind in ("ribbon", "rectangle"):
        L = domain_length(sc)
        if d.cells is not None:  # structured [nx, ny] (a 3D slab's; the 2D mesh is rectangle_cells_2d)
            kw = {"x_levels": np.linspace(0.0, L, d.cells[0] + 1), "y_levels": np.linspace(0.0, d.width, d.cells[1] + 1)}
        return meshes.rectangle_triangulation(L, d.width, size, d.mesh, comm=comm, **kw)
    if d.kind == "file":
        return meshes.read_triangulation(d.path, comm=comm)
    inner = hole_radius(sc)
    if inner > 0:
        return meshes.annulus_triangulation(d.radius, inner, size, comm=comm, symmetry=d.symmetry or 0, **kw)
    return meshes.disk_triangulation(d.radius, size, comm=comm, symmetry=d.symmetry or 0, **kw)


def mesh_2d(sc: Scene, comm, size: float | None = None) -> tuple[Any, dict]:
    """The distributed 2D mesh of S and a record of how it was made."""
    from nemablend import meshes

    d = sc.domain
    if d.kind in ("ribbon", "rectangle") and d.mesh == "structured" and d.edge_size is None:
        L = domain_length(sc)
        nx, ny = ribbon_cells(sc, L, size)
        from nemablend.meshes.structured import rectangle_cells_2d

        return rectangle_cells_2d(comm, L, d.width, nx, ny), {"cells": [nx, ny], "length": L}
    size = size or d.size or default_size(sc)
    md = meshes.mesh_2d(triangulation(sc, comm, size), comm)
    return md.mesh, {"size": size, "tri": md.tri}


# ============================================================================ director and activation
def director_factory(sc: Scene, comm, vertex_source=None) -> Callable:
    """The director as ``x -> UFL 2-vector`` (x: the 2D or scaled 3D SpatialCoordinate)."""
    import ufl

    from nemablend.forms import directors

    m = sc.director
    if m.kind == "ribbon":
        return lambda x: directors.ribbon_director(x[1])
    if m.kind == "uniform":
        a = math.radians(m.angle_deg)
        return lambda x: ufl.as_vector([math.cos(a), math.sin(a)])
    if m.kind == "defect":
        core = m.core_radius if m.core == "regularised" else 0.0
        return lambda x: directors.defect_director(x[0], x[1], m.charge, math.radians(m.alpha_deg),
                                                   center=tuple(m.center), core=core)
    if m.kind == "angle":
        from nemablend.forms.expressions import parse_field

        f = parse_field(m.expression, name="director.expression")

        def angle(x):
            th = f.ufl(x)
            return ufl.as_vector([ufl.cos(th), ufl.sin(th)])

        return angle
    if m.kind == "data":
        return vertex_source
    raise SceneError(f"scene key 'director.kind' = {m.kind!r}: not handled")  # validated before: unreachable


def activation_factory(sc: Scene) -> Callable | None:
    """The target activation s(x) as ``x -> UFL scalar``, or None for a uniform s."""
    if sc.uniform_activation:
        return None
    from nemablend.forms.expressions import parse_field

    f = parse_field(sc.s, name="s")
    return f.ufl


def activation_range(sc: Scene, points: np.ndarray) -> tuple[float, float]:
    """min and max of the target s(x) at reference points (checks s > −1 before any form is built)."""
    if sc.uniform_activation:
        return float(sc.s), float(sc.s)
    from nemablend.forms.expressions import parse_field

    v = np.asarray(parse_field(sc.s, name="s").numpy(points[:, 0], points[:, 1]), dtype=float)
    v = np.broadcast_to(v, points[:, 0].shape)
    return float(v.min()), float(v.max())


# ============================================================================ problems
def sheet_options(sc: Scene, prefix: str = "sheet2d_"):
    """The :class:`~nemablend.solver.sheet2d.Sheet2DOptions` of a 2D scene (model, h, s, discretisation, solver)."""
    from nemablend.solver.newton import NewtonOptions
    from nemablend.solver.sheet2d import Sheet2DOptions

    q, v = sc.discretisation, sc.solver
    kw = {}
    if v.al_tol is not None:
        kw["al_tol"] = v.al_tol
    if v.al_kappa_max is not None:
        kw["al_kappa_max"] = v.al_kappa_max
    return Sheet2DOptions(model=SHEET_MODELS[sc.model], h=sc.h, s0=sc.s0,
                          s=sc.s if sc.uniform_activation else sc.s0, degree=q.degree or 2,
                          curvature=q.curvature, quadrature_degree=q.quadrature, al_kappa=v.al_kappa, prefix=prefix,
                          inexact_rtol=v.inexact_rtol, al_penalty=v.al_penalty, al_intra_kappa=v.al_intra_kappa,
                          newton=NewtonOptions(max_it=v.max_it, verbose=v.verbose, **v.newton,
                                               **({"atol": v.atol} if v.atol is not None else {})), **kw)


def sheet_support(sc: Scene, msh) -> list[tuple[float, float]]:
    """The three points of a 2D scene's 3-2-1 support (the ribbon's own on a structured free ribbon)."""
    from nemablend.solver.sheet2d import ribbon_support

    if sc.domain.kind == "ribbon" and sc.domain.mesh == "structured" and sc.support.kind == "free":
        return ribbon_support(domain_length(sc))
    return support_points_2d(msh)


def sheet_problem(sc: Scene, msh, comm, prefix: str = "sheet2d_", vertex_source=None):
    """The 2D problem of a scene on its mesh, with the scene's support."""
    from nemablend.solver.sheet2d import Sheet2D

    director = None if sc.director.kind == "ribbon" else director_factory(sc, comm, vertex_source)
    support = None if sc.solver.symmetry else sheet_support(sc, msh)  # a symmetry class holds its own
    return Sheet2D(msh, sheet_options(sc, prefix), support=support, director=director,
                   activation=activation_factory(sc), held_ends=sc.support.kind == "ends")


def flat_branch_2d(sc: Scene, comm, prefix: str = "flat2d_"):
    """The flat branch of a 2D scene (:class:`~nemablend.solver.sheet2d.FlatBranch2D`: solved with
    y₃ ≡ 0, certified on the full space) on the scene's mesh, options and support — the flat-state
    certificates of a critical thickness. The ribbon's director and a uniform s only (the flat state
    of a patterned sheet is not an equilibrium in general)."""
    from nemablend.solver.sheet2d import FlatBranch2D

    if sc.is3d or sc.director.kind != "ribbon" or not sc.uniform_activation or sc.support.kind != "free":
        raise SceneError(f"the 2D flat branch is set up for the free ribbon director with a uniform s (scene {sc.name!r})")
    sc = resolve(sc)
    msh, _ = mesh_2d(sc, comm)
    return FlatBranch2D(msh, sheet_options(sc, prefix), sheet_support(sc, msh))


def support_points_2d(msh) -> list[tuple[float, float]]:
    """Three mesh vertices for the 3-2-1 support of any domain: nearest the centre of the bounding box,
    and nearest the centre moved by a quarter of the extent along y and along x (identical on all ranks)."""
    from nemablend.solver.problem import nearest_point

    comm = msh.comm
    x = msh.geometry.x[:, :2]
    lo = np.array([comm.allreduce(float(x[:, i].min(initial=np.inf)), op=MPI.MIN) for i in range(2)])
    hi = np.array([comm.allreduce(float(x[:, i].max(initial=-np.inf)), op=MPI.MAX) for i in range(2)])
    c, ext = 0.5 * (lo + hi), hi - lo
    out = []
    for off in ((0.0, 0.0), (0.0, 0.25 * ext[1]), (0.25 * ext[0], 0.0)):
        p = tuple(float(v) for v in nearest_point(x, c + np.array(off), comm))
        if p in out:
            raise SceneError("the 3-2-1 support found the same vertex twice: refine the mesh (domain.size)")
        out.append(p)
    return out


def slab_problem(sc: Scene, comm, prefix: str = "slab3d_"):
    """The 3D slab of a scene (mesh in the scaled thickness coordinate) with its support."""
    from nemablend import meshes
    from nemablend.solver.slab3d import SlabOptions, SlabProblem
    from nemablend.solver.slab3d_area import AreaSlabOptions, AreaSlabProblem

    q, st = sc.discretisation, sc.start
    kw = {}
    if sc.solver.al_tol is not None:
        kw["al_tol"] = sc.solver.al_tol
    if st.perturbation is not None:
        kw["perturbation"] = st.perturbation
    if st.seed is not None:
        kw["seed"] = st.seed
    area = sc.model == "3d-area"  # the paper's hypothesis det C_mid = 1 on the mid-surface as well
    opts = (AreaSlabOptions if area else SlabOptions)(s0=sc.s0, s=sc.s if sc.uniform_activation else sc.s0, h=sc.h, degree=q.degree or 3,
                       kappa=q.kappa, quadrature=q.quadrature, verbose=sc.solver.verbose,
                       **({"incompressibility": q.incompressibility} if not area else {}),
                       newton_max_it=min(sc.solver.max_it, 300) if sc.solver.max_it else 300, prefix=prefix,
                       held_ends=sc.support.kind == "ends", newton=dict(sc.solver.newton), **kw)
    t0 = time.perf_counter()
    d = sc.domain
    if d.cells is not None:  # the largest grid spacing (reported as the slab's size)
        size = max(domain_length(sc) / d.cells[0], d.width / d.cells[1])
    else:
        size = d.size or default_size(sc)
    md = meshes.slab_3d(triangulation(sc, comm, size), layers=q.layers, h=1.0, comm=comm)
    tm = time.perf_counter() - t0
    director = "ribbon" if sc.director.kind == "ribbon" else director_factory(sc, comm)
    prob = (AreaSlabProblem if area else SlabProblem)(md, director, opts, activation=activation_factory(sc))
    prob.timer.phases["mesh"] = tm
    prob.size = size
    return prob


# ============================================================================ the solve
def _start_kind(sc: Scene) -> str:
    if sc.start.kind != "auto":
        return sc.start.kind
    if sc.support.kind == "ends":  # a held sheet has no closed-form start
        return "flat"
    if sc.model == "3d":
        return "lift2d" if sc.domain.kind == "ribbon" and sc.uniform_activation and sc.s > sc.s0 else "flat"
    if sc.model == "3d-area":
        return "flat"
    return "sphere" if _ribbon(sc) is not None else "flat"


def _failure(step: int, parameter: str, value: float, err: Exception, last_good: str | None) -> dict:
    """Where and why a solve failed; a continuation's reason ends with the last step's own (the Newton's)."""
    reason = str(err) + (f" (last step: {err.__cause__})" if err.__cause__ is not None else "")
    return {"step": step, "parameter": parameter, "value": value, "reason": reason, "last_good_state": last_good}


def set_sheet_start(sc: Scene, P, comm) -> str:
    """Set a 2D problem's start as the scene says (without solving) and return its kind: ``sphere``
    (the ribbon's closed-form zone, with the zone's own AL multiplier), ``econe``, ``surface`` — states
    at the target activation — or ``flat`` (the reference, the start of a continuation in s), each
    plus the seeded perturbation."""
    start = _start_kind(sc)
    pert = 1e-3 if sc.start.perturbation is None else sc.start.perturbation
    seed = 2026 if sc.start.seed is None else sc.start.seed
    if start == "surface":
        P.set_start(surface_start(sc.start.path, comm), perturb=pert, seed=seed)
    elif start == "sphere":
        ref = _ribbon(sc)
        P.set_start(lambda x: ref.shape(x[0], x[1]).T, perturb=pert, seed=seed)
        if P.constrained:  # the zone's own multiplier (λ = 0 made the second AL loop repeat the first: docs/performance.md)
            P.lam.x.array[:] = ref.zone_multiplier(sc.h)
            P.lam.x.scatter_forward()
    elif start == "econe":
        cone, n = _defect_cone(sc), sc.start.folds or 2
        P.set_start(lambda x: cone.econe_shape(x[0], x[1], n).T, perturb=pert, seed=seed)
    else:
        P.set_start(lambda x: np.vstack([x[0], x[1], 0 * x[0]]), perturb=pert, seed=seed)
    return start


def symmetry_reflections(sc: Scene) -> bool:
    """Whether a defect scene is invariant under the reflections of D_n (an azimuthal or radial director)
    or only under its rotations C_n (a spiral: a reflection turns α into −α)."""
    return float(sc.director.alpha_deg) % 90.0 == 0.0


#: null directions of a free sheet's Hessian at an equilibrium: the rigid motions
RIGID_MOTIONS = 6
#: the shifts ε of the full-space inertia ladder (:meth:`InertiaNewton.inertia_ladder`)
INDEX_SHIFTS = tuple(10.0 ** -k for k in range(2, 15))
#: the rigid motions must lie alone in (−ε, ε) down to this ε at least (measured: to 1e-9 … 1e-13)
LADDER_FLOOR = 1e-8


def _window(ladder: list[dict], nulls: int) -> list[dict]:
    """The rows of an inertia ladder where exactly ``nulls`` eigenvalues lie in (−ε, ε)."""
    return [r for r in ladder if None not in (r["below_minus_shift"], r["below_plus_shift"])
            and r["below_plus_shift"] - r["below_minus_shift"] == nulls]


def _reaches_floor(rows: list[dict]) -> bool:
    """Whether a window reaches down to ε ≤ ``LADDER_FLOOR`` (as one of exact null directions must)."""
    return any(r["shift"] <= LADDER_FLOOR for r in rows)


def _symmetry_certificate(P) -> dict:
    """The full-space record of a state solved in a symmetry class: its full residual, how symmetric it
    is, the inertia ladder of H ± εM (:meth:`InertiaNewton.inertia_ladder`) and two counts read from it.

    At a shift ε the counts of H − εM and H + εM differ by the eigenvalues in (−ε, ε). Besides the
    ``RIGID_MOTIONS``, a defect centred on a disk has one more null direction in the continuum, the
    rotation of the reference about the defect, which the mesh splits into a small eigenvalue of either
    sign. So:

    - ``negative_eigenvalues``: the count below −ε where exactly the rigid motions lie in (−ε, ε), at
      the smallest such ε: every negative eigenvalue of the discrete Hessian (the reference rotation
      included when the mesh makes it negative; the summary's certificate);
    - ``index``: the count below −ε where exactly one more eigenvalue lies in (−ε, ε) (taken to be the
      reference rotation: the smallest non-rigid one), else as above: the unstable directions of the
      state. None where the windows disagree.

    With the reflections (D_n), the same ladder on the fields that change sign under them (the class
    of the rotations about the axis: the rigid one, exactly null, and the reference rotation) gives
    ``rotation_class_negative_eigenvalues``, read where only the rigid rotation lies in (−ε, ε): a
    second, independent reading of how many of the negative eigenvalues are rotations, so
    ``negative_eigenvalues − rotation_class_negative_eigenvalues`` should be the ``index``.
    """
    from nemablend.solver.symmetry import dihedral_basis, symmetry_defect

    nw, basis = P.newton, P.symmetry
    class_res = nw.residual_norm()
    full_res = nw.b.norm()
    ladder = nw.inertia_ladder(INDEX_SHIFTS)
    rot = None
    if basis.reflections:
        a2 = dihedral_basis(P.V, basis.n, mirror_sign=-1)
        rl = _window(nw.inertia_ladder(INDEX_SHIFTS, a2.B), 1)  # the rigid rotation alone
        a2.destroy()
        rot = min(rl, key=lambda r: r["shift"])["below_minus_shift"] if _reaches_floor(rl) else None
    rigid, rotation = _window(ladder, RIGID_MOTIONS), _window(ladder, RIGID_MOTIONS + 1)
    # the rigid motions are null to round-off, so a sound ladder has them alone in (−ε, ε) down to
    # ε ≤ LADDER_FLOOR; a ladder without that (measured once, under heavy load: no null direction at
    # all) is reported and read as nothing
    consistent = _reaches_floor(rigid)
    if not consistent:
        rigid, rotation = [], []
    negative = min(rigid, key=lambda r: r["shift"])["below_minus_shift"] if rigid else None
    counts = {r["below_minus_shift"] for r in (rotation or rigid)}
    return {**basis.summary(), "class_residual": class_res, "full_residual": full_res,
            "symmetry_defect": symmetry_defect(P.y, basis), "rigid_motions": RIGID_MOTIONS, "ladder_consistent": consistent,
            "inertia_ladder": ladder, "rigid_window": [r["shift"] for r in rigid],
            "rotation_window": [r["shift"] for r in rotation],
            "negative_eigenvalues": negative, "index": counts.pop() if len(counts) == 1 else None,
            "rotation_class_negative_eigenvalues": rot}


def _solve_sheet(sc: Scene, P, outdir: Path | None, comm) -> dict:
    """Start, continuation and certificate of a 2D problem; returns the run record."""
    from nemablend.solver import continuation as cont
    from nemablend.solver.newton import NewtonError
    from nemablend.solver.problem import last_solve

    start = set_sheet_start(sc, P, comm)
    if sc.solver.symmetry:
        P.restrict_to_symmetry(sc.solver.symmetry, reflections=symmetry_reflections(sc))
    rec: dict = {"start": start, "steps": [], "failure": None}
    run = active_run(outdir)
    if run is not None:
        run.phase, run.start = "solve", start
    if start in ("sphere", "econe", "surface"):  # a given state at the target activation, no continuation
        try:
            res = P.solve(sc.name)
        except NewtonError as err:
            rec["failure"] = _failure(1, "s", float(sc.s), err, None)
            return rec
        rec["outer_loops"] = last_solve(P.history)
        rec["steps"] = [_step_record("s", float(sc.s), res.iterations, res.stable, res.negative_eigenvalues,
                                     res.energy, converged=bool(res.converged))]
        rec["result"] = res
        if run is not None:
            run.phase = "output"
        return rec
    # flat start at s = s0 (the stress-free reference: an exact equilibrium), continuation to the target
    if sc.uniform_activation:
        param, name, target = P.s, "s", float(sc.s)
        P.s.value = sc.s0
    else:
        param, name, target = P.t, "t", 1.0
        P.t.value = 0.0
    state = [P.y] + ([P.lam] if P.constrained else [])
    named = {"y": P.y, **({"lambda": P.lam} if P.constrained else {})}
    results: list = []

    def step():
        r = P.solve(f"{sc.name} {name}={float(param.value):.4g}")
        results.append(r)
        rec["outer_loops"] = last_solve(P.history)  # of the last successful solve
        return r

    done, kw = continuation_setup(sc, run, param, name, target, named, comm)

    def on_step(x):
        _append_step(done, _step_record(name, x.value, x.iterations, x.stable, x.negative_eigenvalues, x.energy))
        if run is not None:
            run.save(P.msh, [P.y], ["y"], named, name, x, done, {}, comm)

    try:
        cont.continuation(step, param, target, state=state, on_step=on_step, label=f"{sc.name}-{name}",
                          comm=comm, **kw)
    except cont.ContinuationError as err:
        rec["failure"] = _failure(len(done), name, err.last_value, err, run.last_good if run is not None else None)
        return rec
    rec["steps"] = done
    rec["result"] = results[-1]
    if run is not None:
        run.phase = "output"
    return rec


def surface_start(path: str, comm) -> Callable:
    """The start of ``start.kind = "surface"``: the deformed mid-surface of a CSV (x,y,X,Y,Z: any solve's
    ``midsurface.csv``, or another code's vertices) interpolated linearly over its reference points,
    nearest-point outside their convex hull. Read on rank 0 and broadcast; a function of position only,
    so the start does not depend on the partition."""
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    from nemablend.solver.mpiutils import collective

    data = None
    with collective(comm, "surface start"):
        if comm.rank == 0:
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            if data.shape[1] < 5 or len(data) < 3 or not np.isfinite(data[:, :5]).all():
                raise SceneError(f"scene key 'start.path' = {path!r}: needs at least 3 finite rows of x,y,X,Y,Z")
    data = comm.bcast(data, root=0)
    lin = LinearNDInterpolator(data[:, :2], data[:, 2:5])
    near = NearestNDInterpolator(data[:, :2], data[:, 2:5])

    def f(x):
        q = np.column_stack([x[0], x[1]])
        v = lin(q)
        bad = np.isnan(v).any(axis=1)
        if bad.any():
            v[bad] = near(q[bad])
        return v.T

    return f


def _lift2d(sc: Scene, prob, comm) -> dict:
    """The lift2d start of a 3D ribbon: the scene's 2D sheet on the same S and h (P2, lifted Hessian,
    sphere start), solved by this same path and lifted through the thickness with the local
    free-thickness stretch (:meth:`SlabProblem.start_from_sheet`). The sheet is the 2D model the slab
    approaches: the free-thickness model for ``3d``, the paper's area-preserving model (``2d-blended``,
    its own AL tolerance, the 2D default) for ``3d-area``, whose lift then has stretch 1/|a| ≈ 1 and the
    constrained slab's homogeneous multipliers (:meth:`AreaSlabProblem.start_from_sheet`)."""
    size2d = sc.discretisation.size2d or 0.07
    area = sc.model == "3d-area"
    model2d = "2d-blended" if area else "2d-blended-free"
    # the 3D scene's al_tol is the slab's (det F = 1): the paper's 2D model keeps the 2D default
    # (the 2D sheet's lifted Hessian has the direct linear path only: the slab's ``linear`` stays with the slab)
    newton2d = {k: v for k, v in sc.solver.newton.items() if k not in ("linear", "krylov_rtol", "krylov_rtol_max", "krylov_max_it")}
    solver = dataclasses.replace(sc.solver, max_it=400, verbose=False, newton=newton2d, **({"al_tol": None} if area else {}))
    sub = dataclasses.replace(sc, model=model2d, name=f"{sc.name}-lift2d",
                              domain=dataclasses.replace(sc.domain, size=size2d, cells=None, mesh="structured"),
                              discretisation=dataclasses.replace(sc.discretisation, degree=2, quadrature=None),
                              solver=solver,
                              start=dataclasses.replace(sc.start, kind="sphere", perturbation=None, seed=None))
    t0 = time.perf_counter()
    msh, info = mesh_2d(sub, comm)
    P = sheet_problem(sub, msh, comm, prefix=f"{prob.opts.prefix}lift2d_")  # unique: the session's own
    rec = _solve_sheet(sub, P, None, comm)
    if rec["failure"] is not None:
        P.destroy()
        raise RuntimeError(f"the lift2d start's 2D solve failed: {rec['failure']['reason']}")
    res = rec["result"]
    t1 = time.perf_counter()
    lift = prob.start_from_sheet(P.y)
    out = {"model": model2d, "cells": info.get("cells"), "dofs": P.dofs()["y"],
           "newton_iterations": res.iterations, "stable": res.stable, "energy": P.energies()["total"],
           "wall_time_solve": t1 - t0, "lift": {**lift, "wall_time": time.perf_counter() - t1}}
    P.destroy()
    return out


def _solve_slab(sc: Scene, prob, outdir: Path | None, comm) -> dict:
    from nemablend.solver.continuation import ContinuationError, continuation
    from nemablend.solver.newton import NewtonError

    start = _start_kind(sc)
    rec: dict = {"start": start, "steps": [], "failure": None}
    run = active_run(outdir)
    if run is not None:
        run.phase, run.start = "solve", start
    name = "s" if sc.uniform_activation else "t"
    done: list = []
    try:
        if start == "lift2d":
            rec["start_sheet2d"] = _lift2d(sc, prob, comm)
            res = prob.solve_step("lift2d start")
            rec["steps"] = [_step_record("s", float(sc.s), res.iterations, res.stable, res.negative_eigenvalues,
                                         res.energy)]
        elif start == "sphere":
            prob.start_sphere()
            res = prob.solve_step("sphere start")
            rec["steps"] = [_step_record("s", float(sc.s), res.iterations, res.stable, res.negative_eigenvalues,
                                         res.energy)]
        else:
            prob.start_flat()
            if sc.uniform_activation:
                param, target = prob.s, float(sc.s)
            else:
                param, target = prob.t, 1.0
                prob.t.value = 0.0
            named = {"u": prob.u, "lambda": prob.lam}
            done, kw = continuation_setup(sc, run, param, name, target, named, comm)
            if run is not None and run.resume is not None:  # the AL's outer-iteration count goes on
                prob.al_iterations = int(run.resume.get("al_iterations", 0))

            def on_step(x):
                _append_step(done, _step_record(name, x.value, x.iterations, x.stable, x.negative_eigenvalues, x.energy))
                if run is not None:
                    run.save(prob.msh, [prob.u], ["u"], named, name, x, done,
                             {"al_iterations": prob.al_iterations}, comm)

            continuation(lambda: prob.solve_step(f"{name}={float(param.value):.4g}"), param, target,
                         state=[prob.u, prob.lam], on_step=on_step, label=f"{sc.name}-{name}", comm=comm, **kw)
            rec["steps"] = done
    except ContinuationError as err:
        rec["failure"] = _failure(len(done), name, err.last_value, err, run.last_good if run is not None else None)
    except NewtonError as err:
        rec["failure"] = _failure(1, "s", float(sc.s) if sc.uniform_activation else 1.0, err, None)
    if run is not None and rec["failure"] is None:
        run.phase = "output"
    return rec


def _step_record(name: str, value: float, iterations: int, stable, negative, energy: float,
                 converged: bool = True) -> dict:
    """One step of the summary's ``per_step`` (``solver_energy``: the functional the Newton minimised,
    augmented-Lagrangian terms included)."""
    return {name: float(value), "newton_iterations": int(iterations), "stable": stable,
            "negative_eigenvalues": negative, "converged": bool(converged), "solver_energy": float(energy)}


def _append_step(done: list, record: dict) -> None:
    """Add a converged step; a resume of a run saved at its target re-solves there (0 Newton iterations,
    the certificate again): that replaces the last record instead of counting a step twice."""
    name = next(iter(record))
    if done and done[-1].get(name) == record[name]:
        record["newton_iterations"] += done[-1]["newton_iterations"]
        done[-1] = record
    else:
        done.append(record)


# ============================================================================ diagnostics and summary
def _shape(sc: Scene, ref_xy: np.ndarray | None, def_xyz: np.ndarray | None, comm, ribbon=None) -> dict:
    """Mid-surface diagnostics on rank 0 (:func:`_shape_rank0`), broadcast; a failure there ends every rank."""
    from nemablend.solver.mpiutils import collective

    out: dict = {}
    with collective(comm, "mid-surface diagnostics"):
        if comm.rank == 0:
            out = _shape_rank0(sc, ref_xy, def_xyz, ribbon)
    return comm.bcast(out, root=0)


def _shape_rank0(sc: Scene, ref_xy: np.ndarray, def_xyz: np.ndarray, ribbon) -> dict:
    """Flatness; when curved the sphere fit, the ribbon's end gap and its shape error (rank 0 only)."""
    from nemablend.solver import diagnostics

    out: dict = {}
    ext = float(np.ptp(ref_xy[:, :2], axis=0).max())
    zspan = float(np.ptp(def_xyz[:, 2]))
    # flat: the deformed points lie in a plane (the support keeps the plane z = const)
    flat = zspan <= FLAT_TOL * ext
    mid: dict = {"z_span": zspan, "flat": bool(flat)}
    if flat:
        mid["note"] = "flat final state: no sphere or cone is fitted"
    else:
        try:
            fit = diagnostics.fit_sphere(def_xyz)
            mid.update({"sphere_radius": fit["radius"], "sphere_center": fit["center"],
                        "sphere_rms": fit["rms"], "sphere_max_dev": fit["max_dev"]})
        except ValueError as err:  # nearly planar but above FLAT_TOL
            mid["sphere_fit_error"] = str(err)
        if sc.domain.kind == "ribbon":
            x0, x1 = float(ref_xy[:, 0].min()), float(ref_xy[:, 0].max())
            mid["end_gap"] = diagnostics.end_gap(ref_xy, def_xyz, x0, x1)
            pts = diagnostics.ribbon_sample_points(x0, x1)
            try:  # the mesh-independent radius: the same material points on every mesh
                mid["sphere_radius_sampled"] = diagnostics.sampled_sphere_radius(ref_xy, def_xyz, pts)
                mid["sphere_samples"] = len(pts)
            except ValueError as err:
                mid["sphere_radius_sampled_error"] = str(err)
    out["midsurface"] = mid
    cone = _defect_reference(sc)
    if cone is not None:
        out["cone"] = _cone_diagnostics(sc, cone, ref_xy, def_xyz, flat)
    if ribbon is not None and not flat:
        al = diagnostics.rigid_align(def_xyz, ribbon.shape(ref_xy[:, 0], ref_xy[:, 1]))
        out["shape_error"] = {"rms": al["rms"], "max": al["max"]}
    return out


def _defect_reference(sc: Scene):
    """The closed-form cone of a +1 defect on a disk or annulus with uniform activation, or None."""
    m, d = sc.director, sc.domain
    if not (sc.output.reference and m.kind == "defect" and m.charge == 1 and d.kind in ("disk", "annulus")
            and sc.uniform_activation and math.hypot(*m.center) < 1e-12):
        return None
    return _defect_cone(sc)


def _defect_cone(sc: Scene):
    """The closed-form cone (or e-cone) of the scene's +1 defect, in the metric of the scene's model family
    (free thickness, or det C = 1 for the paper's model, its stretching part and ``3d-area``)."""
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS

    return _cone(float(sc.s0), float(sc.s), float(sc.director.alpha_deg), FREE_THICKNESS if sc.free_thickness else AREA_PRESERVING)


@functools.lru_cache(maxsize=8)
def _cone(s0: float, s: float, alpha_deg: float, model: str):
    """One DefectCone per cone, so that its e-cones (SLSQP solves, cached by the cone) are computed once per
    run: the e-cone start and the diagnostics ask for the same one."""
    from nemablend.forms.defects import DefectCone

    return DefectCone(s0, s, alpha_deg, model=model)


def measurement_annulus(sc: Scene) -> tuple[float, float]:
    """Radii a < r < b where a defect sheet is measured: 3√(hR) away from the tip (hole or core) and from
    the free rim (both edge layers relax over ~√(hR), R the disk's radius), or the middle third of the
    sheet when it is too small for that."""
    d, m = sc.domain, sc.director
    inner = max(d.inner_radius if d.kind == "annulus" else 0.0, m.core_radius)
    a, b = inner + 3 * math.sqrt(sc.h * d.radius), d.radius - 3 * math.sqrt(sc.h * d.radius)
    if b - a < 0.1 * (d.radius - inner):
        a, b = inner + (d.radius - inner) / 3, d.radius - (d.radius - inner) / 3
    return a, b


def _cone_diagnostics(sc: Scene, cone, ref_xy: np.ndarray, def_xyz: np.ndarray, flat: bool) -> dict:
    """The computed sheet against the closed-form cone (rank 0): half-angle fitted in the measurement
    annulus (a cone), or the fold spectrum on its middle circle (an excess-angle cone), and for every
    state the curvature bookkeeping of the annulus (``gauss_bonnet``: ``∫K dA`` ≈ 0 and the deficit
    ``2π − ∮k_g`` from the geodesic curvature and from the circles' lengths, against the predicted
    ``2π(1 − c_θθ)``; :func:`nemablend.forms.defects.gauss_bonnet_measure`)."""
    from nemablend.forms.defects import econe_measure, fit_cone, gauss_bonnet_measure

    pred = cone.summary()
    a, b = measurement_annulus(sc)
    r = np.hypot(ref_xy[:, 0], ref_xy[:, 1])
    sel = (r > a) & (r < b)
    out: dict = {"prediction": pred, "annulus": [a, b], "points": int(sel.sum())}
    # the lower bound h f1min × area of the energy (f1 >= f1min pointwise), on the meshed (polygonal)
    # reference domain: its boundary vertices lie on the circles, the area is that of the polygons
    d = sc.domain
    inner = hole_radius(sc)
    area = 0.0
    for c, sign in ((d.radius, 1.0), (inner, -1.0)):
        ring = ref_xy[np.abs(r - c) < 1e-6 * d.radius] if c > 0 else ref_xy[:0]
        if len(ring) >= 3:
            ring = ring[np.argsort(np.arctan2(ring[:, 1], ring[:, 0]))]
            area += sign * 0.5 * abs(float(np.dot(ring[:, 0], np.roll(ring[:, 1], -1)) - np.dot(ring[:, 1], np.roll(ring[:, 0], -1))))
    if d.kind in ("disk", "annulus") and area > 0:
        from nemablend.forms.energies import min_stretching_density

        f1min = float(min_stretching_density(sc.s0, float(sc.s), cone.model))
        out["energy_bound"] = {"area": area, "f1min": f1min, "stretching_min": sc.h * f1min * area,
                               "area_exact_circles": math.pi * (d.radius ** 2 - inner ** 2)}
    if sel.sum() < 12:
        return out
    try:
        gb = gauss_bonnet_measure(ref_xy, def_xyz, a, b)
        gb["deficit_predicted"] = pred["deficit"]
        gb["deficit_length_error"] = gb["deficit_length"] - pred["deficit"]
        out["gauss_bonnet"] = gb
    except ValueError as err:  # a circle outside the vertices' hull (a domain that is not a disk)
        out["gauss_bonnet"] = {"error": str(err)}
    if flat:
        return out
    if pred["kind"] != "cone":  # excess angle: the generalised cone's curve, its folds and their amplitude
        try:
            ec = econe_measure(ref_xy, def_xyz, a, b)
        except ValueError as err:
            out["econe"] = {"error": str(err)}
            return out
        n = ec["n_folds"]
        ideal = cone.econe(n)
        out["econe"] = {"n_folds": n, "latitude_max_deg": float(np.degrees(ec["latitude_max"])),
                        "latitude_max_predicted_deg": float(np.degrees(ideal["amplitude"])),
                        "latitude_amplitudes": [float(v) for v in ec["amplitudes"]], "fit_rms": ec["fit_rms"],
                        "kappa_g2_predicted": ideal["kappa_g2"]}
        if inner > 0:  # the isometric n-fold e-cone of the sheet with a hole is admissible: E_min <= h f1min A + this
            out["econe"]["bending_ideal"] = (sc.h ** 3 * pred["bending_coefficient_k3"] / (4 * cone.J)
                                             * math.log(d.radius / inner) * ideal["kappa_g2"])
        return out
    fit = fit_cone(def_xyz[sel])
    out["half_angle_deg"] = float(np.degrees(fit["half_angle"]))
    out["fit_rms"] = float(fit["rms"])
    out["half_angle_error_deg"] = out["half_angle_deg"] - pred["half_angle_deg"]
    if "deficit_length" in out["gauss_bonnet"]:  # the same cone measured by its angle
        out["gauss_bonnet"]["deficit_of_fitted_angle"] = float(2 * np.pi * (1 - np.sin(fit["half_angle"])))
    return out


def recheck(newton, reported_negative: int | None, inertia=None, reported_energy: float | None = None) -> dict:
    """The final state checked again, independently of the solve's own bookkeeping: the energy
    re-assembled (the functional the Newton minimised: the last step's reported value to 1e-10
    relative, round-off being 1e-15), the residual re-assembled (at the Newton's tolerance, or its
    round-off floor 1e3·atol) and the Hessian re-factorised (its negative pivots must be the reported ones)."""
    E = newton.energy()
    r = newton.residual_norm()
    neg, null = inertia() if inertia is not None else newton.inertia()
    atol = newton.opts.atol
    e_ok = reported_energy is None or abs(E - reported_energy) <= 1e-10 * max(abs(E), abs(reported_energy), 1e-300)
    return {"energy": E, "energy_reported": reported_energy, "residual": r, "atol": atol,
            "negative_eigenvalues": neg, "null_pivots": null,
            "consistent": bool(e_ok and r <= 1e3 * atol and neg == reported_negative)}


def _summary(sc: Scene, comm, *, dofs, timer: Timer, rec: dict, energy: dict | None, constraint: dict | None,
             shape: dict, reference: dict | None, files: dict, extra: dict | None = None, jit=None) -> dict:
    """The one summary schema of every solve (docs/outputs.md); every status field is computed."""
    from nemablend.solver.output import versions

    steps = rec["steps"]
    failed = rec["failure"] is not None
    last = steps[-1] if steps else None
    converged = (not failed) and bool(steps) and all(s["converged"] for s in steps)
    stable = last["stable"] if (last and converged) else None
    neg = last["negative_eigenvalues"] if (last and converged) else None
    phases = timer.summary()
    kernels = jit.summary(comm) if jit is not None else None
    if kernels is not None:  # the JIT's own clock (rank 0 compiles; the misses' code generation + C compiler)
        phases["compile"] = kernels["compile_s"]
    return {
        "scene": {"name": sc.name, "key": sc.key(), "resolved": sc.to_dict()},
        "model": sc.model, "h": sc.h, "s0": sc.s0, "s": sc.s,
        "versions": versions(), "ranks": comm.size, "dofs": dofs,
        "wall_time_s": {k: allmax(v, comm) for k, v in phases.items()},
        "kernels": kernels,
        "recheck": rec.get("recheck"),
        "start": rec["start"],
        "continuation_steps": len(steps),
        "newton_iterations": {"total": int(sum(s["newton_iterations"] for s in steps)), "per_step": steps},
        "converged": converged, "failure": rec["failure"],
        "stable": stable, "negative_eigenvalues": neg,
        "flat": shape.get("midsurface", {}).get("flat") if converged else None,
        "energy": energy, "constraint_residual": constraint,
        "midsurface": shape.get("midsurface", {}),
        "reference": reference if reference is not None else shape.get("cone"),
        **(extra or {}),
        "files": files,
    }


def resolve(sc: Scene) -> Scene:
    """A copy of the scene with every default that depends on it made explicit (degree, quadrature,
    mesh size or cells, start, perturbation, seed, tolerance): the summary echoes what was solved."""
    from nemablend.solver.slab3d import DEFAULT_QUADRATURE

    r = dataclasses.replace(sc, domain=dataclasses.replace(sc.domain),
                            discretisation=dataclasses.replace(sc.discretisation),
                            solver=dataclasses.replace(sc.solver), start=dataclasses.replace(sc.start))
    q, d, st = r.discretisation, r.domain, r.start
    q.degree = q.degree or (3 if r.is3d else 2)
    if q.quadrature is None:
        q.quadrature = DEFAULT_QUADRATURE.get(q.degree, 2 * q.degree - 2) if r.is3d else 2 * q.degree
    if r.is3d:
        if d.cells is None:
            d.size = d.size or default_size(r)
        if _start_kind(r) == "lift2d":
            q.size2d = q.size2d or 0.07
    elif d.kind in ("ribbon", "rectangle") and d.mesh == "structured" and d.edge_size is None:
        d.cells = list(ribbon_cells(r, domain_length(r)))
    else:
        d.size = d.size or default_size(r)
    st.kind = _start_kind(r)
    if st.perturbation is None:
        st.perturbation = 1e-2 if r.is3d else 1e-3
    if st.seed is None:
        st.seed = 1 if r.is3d else 2026
    if r.solver.al_tol is None:
        r.solver.al_tol = 1e-10 if r.is3d else 1e-9
    return r


def solve(sc: Scene, outdir: str | Path | None = None, comm=MPI.COMM_WORLD, existing: str = "clean",
          resume: bool = False) -> Result:
    """Solve a scene and write its outputs (summary.json, midsurface.csv, fields, PNG) into ``outdir``.

    ``existing``: what to do when ``outdir`` holds a previous run (``output.prepare_outdir``): "clean"
    (remove that run's files first, the default of the library and the demos), "refuse" (the CLI's
    default, unless ``--overwrite``). The folder is checked before anything is built.

    ``resume``: continue the continuation whose last good state is in ``outdir`` (keeps the folder's
    files; ``existing`` is ignored). The scene must resolve to the saved ``scene_key``; the saved state
    (y or u, the multiplier λ), parameter value and step size are loaded, so the parameter values and
    the result are those of the uninterrupted run.

    SIGINT and SIGTERM during the solve (``KeyboardInterrupt``) end it with ``summary.json`` saying
    ``converged: false`` and a ``failure`` whose reason is ``interrupted (SIGINT)`` or ``(SIGTERM)``,
    with the last good state (``last_good.*``, written after every converged continuation step);
    the :class:`~nemablend.solver.errors.Interrupted` raised says how to resume.
    """
    from nemablend.solver import output
    from nemablend.solver.errors import UserError
    from nemablend.solver.mpiutils import deferred_interrupts, interrupt_signals

    outdir = Path(outdir) if outdir is not None else None
    if resume and outdir is None:
        raise UserError("a resume needs the folder of the interrupted run")
    meta = None
    if resume:  # the saved state is checked first: a folder without one is not created
        sc = resolve(sc)
        meta = check_resume(sc, outdir, comm)
    if outdir is not None:
        output.prepare_outdir(outdir, "resume" if resume else existing, comm=comm)
    sc = resolve(sc)
    run = RunRecord(sc, outdir, resume=meta) if outdir is not None else None
    with recording(run):
        try:
            with interrupt_signals(), Session(sc, comm, resolved=True) as session:
                res = session.solve(outdir)
        except KeyboardInterrupt as err:
            if run is None:
                raise
            with deferred_interrupts():  # a second signal does not cut the summary in half
                exc = interrupted(run, err, comm)
            raise exc from err
    if meta is not None:
        res.summary["resumed_from"] = resumed_from(run.resume)
        output.write_summary(outdir, res.summary, comm=comm)
    return res


_SESSIONS = [0]  # the number the next session_prefix draws (this process)


def session_prefix(kind: str, comm=MPI.COMM_WORLD) -> str:
    """A PETSc options prefix ``<kind><n>_`` unique in the process, the same on every rank of ``comm``.

    Collective: n is the largest next number over the ranks, so it is new on each of them even if
    some ranks drew prefixes for sessions of their own (on a sub-communicator) in between.
    """
    n = comm.allreduce(_SESSIONS[0], op=MPI.MAX)
    _SESSIONS[0] = n + 1
    return f"{kind}{n}_"


class Session:
    """A scene's mesh and problem, built once and solved one or more times with the same kernels.

    :func:`solve` is ``Session(scene).solve(outdir)``. A sweep or a study keeps the session and solves
    again at other half-thicknesses, ``solve(outdir, h=...)``: h is a ``fem.Constant`` of every form,
    so nothing is rebuilt or recompiled, and each solve after the first starts from the state held —
    a continuation in h from the last solved h to the new one (one step if it converges, shorter
    steps if not). Every solve returns its own :class:`Result`, with the summary and outputs of
    :func:`solve`; ``start`` is ``"previous"`` for a solve from the state held.

    ``problem`` is the live problem (:class:`~nemablend.solver.sheet2d.Sheet2D` or
    :class:`~nemablend.solver.slab3d.SlabProblem`) for a study's own measurements between solves
    (``msh`` and ``minfo``: the 2D mesh and its record). ``close()``, or the end of a ``with`` block,
    frees it. Collective: create and solve it on every rank with the same scene.

    ``prefix`` is the PETSc options prefix of the problem's solvers; by default each session draws its
    own (:func:`session_prefix`: ``sheet2d<n>_``, ``ribbon3d<n>_`` or ``slab3d<n>_``), so two live
    sessions never share PETSc options. A prefix given is used as it is (the caller keeps it unique).
    """

    def __init__(self, sc: Scene, comm=MPI.COMM_WORLD, *, resolved: bool = False, prefix: str | None = None):
        from nemablend.solver.jitstats import JitStats

        self.comm = comm
        self.scene = sc if resolved else resolve(sc)
        kind = "sheet2d" if not self.scene.is3d else "ribbon3d" if self.scene.domain.kind == "ribbon" else "slab3d"
        self.prefix: str = prefix if prefix is not None else session_prefix(kind, comm)
        self.solves = 0
        self.h: float | None = None  #: the half-thickness of the state held (None: nothing solved yet)
        self.problem: Any = None
        self._failed: str | None = None  # the reason of a failed first solve (the session is then spent)
        self.msh, self.minfo = None, {}
        self._timer = Timer()
        with JitStats() as jit:  # the build's kernels, counted in the first solve's summary
            (self._build_3d if self.scene.is3d else self._build_2d)()
        self._build_jit = jit

    def _build_2d(self) -> None:
        sc, comm, timer = self.scene, self.comm, self._timer
        with timer("mesh"):
            self.msh, self.minfo = mesh_2d(sc, comm)
        _check_activation(sc, self.msh)
        with timer("setup"):  # spaces, forms (their JIT is counted by the summary's "compile")
            self.problem = P = sheet_problem(sc, self.msh, comm, prefix=self.prefix,
                                             vertex_source=_vertex_director(sc, self.msh, self.minfo))
        mi = self.minfo
        print0(f"[{sc.name}] model {sc.model}, h = {sc.h}, s0 = {sc.s0} -> s = {sc.s}, P{P.opts.degree}, "
               f"{mi.get('cells') or ''}{' cells' if 'cells' in mi else 'size ' + format(mi.get('size'), '.3g')}, "
               f"{P.dofs()['y']} dofs", comm=comm)

    def _build_3d(self) -> None:
        sc, comm = self.scene, self.comm
        self.problem = prob = slab_problem(sc, comm, prefix=self.prefix)
        self._timer.phases.update({("setup" if k == "compile" else k): v for k, v in prob.timer.phases.items()})
        print0(f"[{sc.name}] 3D slab, h = {sc.h}, P{prob.opts.degree} (q = {prob.opts.quadrature}), size {prob.size:.3g}, "
               f"{sc.discretisation.layers} layer(s), dofs {prob.dofs()}, {comm.size} rank(s)", comm=comm)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # only on a normal exit: destroying PETSc objects is collective, and an error or an interrupt
        # raised on one rank must reach the collective error handling (mpiutils) without entering a
        # collective that the other ranks, still solving, never join (the process ends soon after)
        if exc_type is None:
            self.close()

    def close(self) -> None:
        if self.problem is not None:
            self.problem.destroy()
            self.problem = None

    def solve(self, outdir: str | Path | None = None, *, h: float | None = None, existing: str = "clean") -> Result:
        """Solve at the scene's h (or at ``h``) and write the outputs into ``outdir`` (as :func:`solve`).

        The first solve starts as the scene says (``start``, continuation in s); a later one from the
        state held, by continuation in h. ``existing``: what to do with a previous run in ``outdir``
        (``output.prepare_outdir``; the folder of the :func:`solve` in progress is left as it prepared it).
        """
        from nemablend.solver import output
        from nemablend.solver.jitstats import JitStats

        if self.problem is None:
            raise RuntimeError("the session is closed")
        if self._failed is not None:
            raise RuntimeError(f"the session's first solve failed ({self._failed}); its state is not the scene's: "
                               "start a new session")
        outdir = Path(outdir) if outdir is not None else None
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, float)) or not 0 < h <= 1):
            raise SceneError(f"scene key 'h' = {h!r}: must be a number in (0, 1]")
        if outdir is not None and active_run(outdir) is None:
            output.prepare_outdir(outdir, existing, comm=self.comm)
        sc = self.scene if h is None or float(h) == self.scene.h else dataclasses.replace(self.scene, h=float(h))
        P, is3d = self.problem, sc.is3d
        timer = self._timer if self.solves == 0 else Timer()
        newton0 = dict(P.newton.timings) if self.solves else {}  # (a 2D Newton is built by its first solve)
        compile0 = 0.0 if is3d else P.timings.get("compile", 0.0)
        t0 = time.perf_counter()
        with JitStats() as jit:
            if self.h is None:
                if is3d:
                    P.set_h(sc.h)
                    rec = _solve_slab(sc, P, outdir, self.comm)
                else:
                    P.h.value = sc.h
                    rec = _solve_sheet(sc, P, outdir, self.comm)
            else:
                rec = _continue_h(sc, P, self.h, self.comm)
        wall = time.perf_counter() - t0
        if self.solves == 0:  # the build's kernels are this solve's too
            jit.records[:0] = self._build_jit.records
            jit.wall_s += self._build_jit.wall_s
        # the Newton's forms are built (and compiled) on first use: setup, not solve
        t_newton = 0.0 if is3d else P.timings.get("compile", 0.0) - compile0
        timer.phases["setup"] = timer.phases.get("setup", 0.0) + t_newton
        timer.phases["solve"] = wall - t_newton
        for k in ("assemble", "factor_solve", "line_search"):  # parts of "solve": the Newton's own clocks
            timer.phases[k] = P.newton.timings.get(k, 0.0) - newton0.get(k, 0.0)
        if rec["failure"] is None:
            self.h = sc.h
        elif rec.get("state_h") is not None:  # a failed continuation in h leaves its last good state
            self.h = rec["state_h"]
        elif self.h is None:  # a failed first solve holds no state at the scene's activation
            self._failed = rec["failure"]["reason"]
        self.solves += 1
        return (_report_3d if is3d else _report_2d)(self, sc, rec, timer, outdir, jit)


def _continue_h(sc: Scene, P, h_from: float, comm) -> dict:
    """A solve from the state held at ``h_from``: continuation in h to ``sc.h`` (first step the whole
    way; halved on failure). The 2D paper's model scales its multiplier (a membrane stress ∝ h) with h
    (:meth:`~nemablend.solver.sheet2d.Sheet2D.set_h`, from the h of the last converged solve: the state
    a failed step is restored to)."""
    from nemablend.solver.continuation import ContinuationError, continuation

    rec: dict = {"start": "previous", "steps": [], "failure": None, "h_from": h_from}
    is3d = sc.is3d
    constrained = not is3d and P.constrained

    def step():
        hv = float(P.h.value)
        if is3d:
            return P.solve_step(f"h={hv:.4g}")
        P.set_h(hv)  # (the continuation has set the Constant already)
        return P.solve(f"{sc.name} h={hv:.4g}")

    def on_step(x):
        _append_step(rec["steps"], _step_record("h", x.value, x.iterations, x.stable, x.negative_eigenvalues, x.energy))

    state = [P.u, P.lam] if is3d else [P.y] + ([P.lam] if constrained else [])
    span = abs(sc.h - h_from)
    if span == 0.0:  # the same h: one Newton from the state held (its certificate again)
        span = 1.0
    try:
        continuation(step, P.h, sc.h, state=state, step=span, min_step=span / 64, on_step=on_step,
                     label=f"{sc.name}-h", comm=comm)
        if is3d:
            P.set_h(sc.h)
    except ContinuationError as err:
        rec["failure"] = _failure(len(rec["steps"]), "h", err.last_value, err, None)
        rec["state_h"] = float(err.last_value)
        if is3d:
            P.set_h(float(err.last_value))
        else:
            P.h.value = float(err.last_value)
    if not is3d and rec["failure"] is None:
        from nemablend.solver.problem import last_solve

        rec["outer_loops"] = last_solve(P.history)
    return rec


def _report_2d(sess: "Session", sc: Scene, rec: dict, timer: Timer, outdir: Path | None, jit) -> Result:
    """Diagnostics, outputs and the summary of a 2D solve (``rec``: :func:`_solve_sheet`'s record)."""
    import dolfinx
    import ufl

    from nemablend import compat
    from nemablend.solver import output
    from nemablend.solver.sheet2d import egregium_norms, field_expressions

    P, msh, minfo, comm = sess.problem, sess.msh, sess.minfo, sess.comm
    ribbon = _ribbon(sc) if sc.output.reference else None
    files: dict = {}
    with timer("output"):
        sym = None
        if P.symmetry is not None and rec["failure"] is None:
            # a state of the class: its class certificate from the solve, its index on the full space here
            last = rec["steps"][-1]
            sym = {"class_negative_eigenvalues": last["negative_eigenvalues"], "class_stable": last["stable"],
                   **_symmetry_certificate(P)}
            last["negative_eigenvalues"] = sym["negative_eigenvalues"]
            last["stable"] = None if sym["negative_eigenvalues"] is None else bool(
                sym["class_stable"] and sym["negative_eigenvalues"] == 0)
        if sc.solver.recheck and rec["failure"] is None:
            rec["recheck"] = recheck(P.newton, sym["class_negative_eigenvalues"] if sym else rec["steps"][-1]["negative_eigenvalues"],
                                     reported_energy=rec["steps"][-1].get("solver_energy"))
        en = P.energies()
        cons = P.constraint_residual() if P.constrained else {"l2": P.constraint_residual()["l2"]}
        ref_xy, def_xyz = output.vertex_values(P.y)
        ref_xy, def_xyz = output.gather_rows(ref_xy, comm), output.gather_rows(def_xyz, comm)
        converged = rec["failure"] is None
        shape = _shape(sc, ref_xy, def_xyz, comm, ribbon if converged else None)
        if converged and "gauss_bonnet" in shape.get("cone", {}):
            shape["cone"]["gauss_bonnet"]["K_dA_assembled"] = _annulus_K_integral(sc, P)
        reference = None
        extra: dict = {}
        if P.constrained:
            extra["augmented_lagrangian"] = rec.get("outer_loops", [])
        if sym is not None:
            extra["symmetry_class"] = sym
        if ribbon is not None:
            E_ref = ribbon.energy(sc.h)
            # a segment [0, L] of the zone: the densities are uniform in x, the energies scale with the area
            scale = domain_length(sc) / ribbon.ell
            E_ref = {k: (v * scale if k in ("stretching", "bending", "total", "area") else v) for k, v in E_ref.items()}
            mid = shape.get("midsurface", {})
            reference = {"ribbon": ribbon.summary(), "energy": E_ref,
                         "errors": {"shape_rms": shape.get("shape_error", {}).get("rms"),
                                    "shape_max": shape.get("shape_error", {}).get("max"),
                                    "radius_rel": mid["sphere_radius"] / ribbon.R - 1 if "sphere_radius" in mid else None,
                                    "stretching_rel": en["stretching"] / E_ref["stretching"] - 1,
                                    "bending_rel": en["bending"] / E_ref["bending"] - 1 if E_ref["bending"] else None,
                                    "total_rel": en["total"] / E_ref["total"] - 1}}
            if P.bending:
                msc = ribbon.dilation ** 2  # free-thickness: C_free = rho^(1/6) C0
                eg = egregium_norms(P, ribbon.lambda1, exclude_top=(0.0, 0.1), metric_scale=msc)
                extra["theorema_egregium"] = {"all": eg[0.0], "y<0.9": eg[0.1]}
        if converged and P.bending and _heated_ribbon(sc):
            extra["interior_geometry"] = _heated_ribbon_geometry(sc, P)
        if P.bending and _negative_activation(sc, msh):
            from nemablend.solver.sheet2d import bending_margin

            extra["bending_margin"] = bm = bending_margin(P)
            if rec["failure"] is not None and bm["negative_area_fraction"] > 0:
                rec["failure"]["diagnosis"] = (
                    f"at the last state f3 is not positive definite in the curvature on "
                    f"{100 * bm['negative_area_fraction']:.3g} % of the sheet (min f3/|B|^2 = {bm['min_cell_midpoint']:.3g}): "
                    "for s < 0 the reduced energy is not bounded below away from its optimal metric "
                    "(docs/stress.md); start nearer it (the flat start with continuation in s) or use the 3D model")
        if outdir is not None:
            output.write_midsurface_csv(outdir, ref_xy, def_xyz, comm=comm, gathered=True)
            files["midsurface"] = "midsurface.csv"
            if sc.output.fields or sc.output.png:
                lam1, msc = (ribbon.lambda1, ribbon.dilation ** 2) if ribbon is not None else (None, 1.0)
                f = field_expressions(P, lam1, msc)
            if sc.output.fields:
                names = [n for n in ("H", "K", "K_egregium", "K_minus_K_egregium", "a1hat", "kappa1", "kappa2", "phi",
                                     "tau1", "f_stretching", "f_bending", "detC_minus_1") if n in f]
                output.write_xdmf(outdir / "fields.xdmf", msh, [P.y - ufl.as_vector([P.x[0], P.x[1], 0.0])]
                                  + [f[n] for n in names], ["displacement"] + names)
                files.update({"fields": "fields.xdmf", "fields_h5": "fields.h5"})
            if sc.output.png:
                color = sc.output.color if sc.output.color in f else "K"
                V1 = compat.function_space(msh, "Lagrange", 1)
                w = dolfinx.fem.Function(V1)
                compat.interpolate(w, f[color])
                vals = output.gather_rows(w.x.array[: V1.dofmap.index_map.size_local].copy(), comm)
                # vertex_values orders by P1 dofs, the same order as w's owned dofs
                output.plot_midsurface_png(outdir / f"{sc.name}.png", ref_xy, def_xyz, vals, label=color,
                                           title=f"{sc.name}: {sc.model}, h = {sc.h}: {color}", comm=comm,
                                           triangles=_plot_triangles(minfo.get("tri"), ref_xy, comm))
                files["png"] = f"{sc.name}.png"
    dofs = P.dofs()
    extra["newton_timings"] = P.newton.timings
    extra["mesh"] = {k: v for k, v in minfo.items() if k != "tri"}
    summary = _summary(sc, comm, dofs=dofs, timer=timer, rec=rec, energy=en, constraint=cons, shape=shape,
                       reference=reference, files=files, extra=extra, jit=jit)
    if outdir is not None:
        output.write_summary(outdir, summary, comm=comm)
    return Result(summary, outdir)


#: margin of the heated ribbon's interior box from every edge (the free edges relax over √(hR) ≈ 0.15
#: at h = 0.01, R = |K|^(-1/2) ≈ 2.3; the director is singular at the top edge)
HEATED_MARGIN = 0.2


def _negative_activation(sc: Scene, msh) -> bool:
    """Whether s < 0 somewhere on the sheet (uniform s, or the field at the vertices): where the reduced
    bending energy can lose its definiteness (:func:`~nemablend.solver.sheet2d.bending_margin`)."""
    if sc.uniform_activation:
        return float(sc.s) < 0
    x = msh.geometry.x
    lo = activation_range(sc, x)[0] if len(x) else np.inf
    return msh.comm.allreduce(lo, op=MPI.MIN) < 0


def _heated_ribbon(sc: Scene) -> bool:
    """The ribbon's director with a uniform s < s0: a target metric with K < 0 (no closed-form shape)."""
    return (sc.domain.kind == "ribbon" and sc.director.kind == "ribbon" and sc.uniform_activation
            and float(sc.s) < sc.s0)


def _heated_ribbon_geometry(sc: Scene, P) -> dict:
    """:func:`~nemablend.solver.sheet2d.interior_geometry` in the box ``HEATED_MARGIN`` inside the
    edges, with the reduced theory's predictions beside it (docs/theory.md, the heated ribbon)."""
    from nemablend.forms.energies import lambda1, rho
    from nemablend.solver.sheet2d import interior_geometry

    msc = float(rho(sc.s0, sc.s)) ** (1 / 6) if sc.free_thickness else 1.0  # C_free = rho^(1/6) C0
    lam1 = float(lambda1(sc.s0, sc.s))
    m, L = HEATED_MARGIN, domain_length(sc)
    out = interior_geometry(P, lam1, (m, L - m, m, sc.domain.width - m), metric_scale=msc)
    s = float(sc.s)
    out["prediction"] = {"K": (lam1 ** 2 - lam1 ** -2) / msc, "H": 0.0,
                         "sin2_2phi": 1.0 if s > 0 else (0.0 if s < 0 else None)}
    return out


def _annulus_K_integral(sc: Scene, P) -> float:
    """``∫ K dA`` of the computed surface over the measurement annulus, assembled from the sheet's own
    curvature (K √det C over a < r < b of the reference; the vertex-based estimates of
    ``forms.defects.gauss_bonnet_measure`` are independent of it). The indicator is integrated by the
    quadrature rule (an O(size) error at the two circles, where K ≈ 0 on a cone)."""
    import ufl

    from nemablend import compat
    from nemablend.solver.sheet2d import field_expressions

    a, b = measurement_annulus(sc)
    cx, cy = sc.director.center
    r = ufl.sqrt((P.x[0] - cx) ** 2 + (P.x[1] - cy) ** 2)
    inside = ufl.conditional(ufl.And(ufl.gt(r, a), ufl.lt(r, b)), 1.0, 0.0)
    G = ufl.grad(P.y)
    K = field_expressions(P)["K"]
    from nemablend.solver.mpiutils import assemble_scalar

    return float(assemble_scalar(compat.form(inside * K * ufl.sqrt(ufl.det(G.T * G)) * P.dx), P.comm))


def _plot_triangles(tri, ref_xy: np.ndarray | None, comm) -> np.ndarray | None:
    """The reference triangles of ``tri`` (rank 0) renumbered to the rows of ``ref_xy`` (the gathered
    vertices), for the PNG of a non-convex domain (Delaunay would fill its holes); None: Delaunay."""
    if tri is None or comm.rank != 0 or tri.num_triangles == 0:
        return None
    from scipy.spatial import cKDTree

    _, idx = cKDTree(ref_xy[:, :2]).query(tri.points)
    return idx[tri.triangles]


def _vertex_director(sc: Scene, msh, minfo: dict):
    """Per-vertex director angles of a mesh file as a P1 angle field (the director is then unit everywhere)."""
    if sc.director.kind != "data":
        return None
    import dolfinx
    import ufl

    from nemablend import compat

    tri = minfo["tri"]
    comm = msh.comm
    data = None
    if comm.rank == 0:
        pdata = getattr(tri, "point_data", {}) or {}
        if sc.director.data not in pdata:
            data = SceneError(f"scene key 'director.data' = {sc.director.data!r}: the mesh file has no such vertex "
                              f"data (it has: {', '.join(sorted(pdata)) or 'none'})")
        else:
            data = (tri.points, np.asarray(pdata[sc.director.data], dtype=float).reshape(len(tri.points), -1)[:, 0])
    data = comm.bcast(data, root=0)
    if isinstance(data, Exception):
        raise data
    pts, ang = data
    from scipy.spatial import cKDTree

    V1 = compat.function_space(msh, "Lagrange", 1)
    th = dolfinx.fem.Function(V1, name="director_angle")
    X = V1.tabulate_dof_coordinates()[:, :2]
    dist, idx = cKDTree(pts).query(X)
    if allmax(float(dist.max(initial=0.0)), comm) > 1e-9 * max(1.0, float(np.ptp(pts, axis=0).max())):
        raise SceneError("director.data: the mesh's vertices do not match the file's (internal error)")
    th.x.array[:] = ang[idx]
    th.x.scatter_forward()
    return lambda x: ufl.as_vector([ufl.cos(th), ufl.sin(th)])


def _check_activation(sc: Scene, msh) -> None:
    """A patterned s(x) must stay above −1 on the sheet (checked at the vertices, before any form)."""
    if sc.uniform_activation:
        return
    x = msh.geometry.x
    lo, hi = activation_range(sc, x) if len(x) else (np.inf, -np.inf)
    lo = msh.comm.allreduce(lo, op=MPI.MIN)
    if not lo > -1:
        raise SceneError(f"scene key 's' = {sc.s!r}: the activation field reaches {lo:.4g} on the sheet; s must stay > -1")


def _report_3d(sess: "Session", sc: Scene, rec: dict, timer: Timer, outdir: Path | None, jit) -> Result:
    """Diagnostics, outputs and the summary of a 3D solve (``rec``: :func:`_solve_slab`'s record)."""
    from nemablend.forms import SphereRibbon
    from nemablend.forms.energies import FREE_THICKNESS
    from nemablend.solver import output

    prob, comm = sess.problem, sess.comm
    files: dict = {}
    extra: dict = {"al_outer_iterations": prob.al_iterations}
    if "start_sheet2d" in rec:
        extra["start_sheet2d"] = rec["start_sheet2d"]
    with timer("output"):
        if sc.solver.recheck and rec["failure"] is None:
            rec["recheck"] = recheck(prob.newton, rec["steps"][-1]["negative_eigenvalues"], prob.inertia,
                                     reported_energy=rec["steps"][-1].get("solver_energy"))
        ribbon = _ribbon(sc) if sc.output.reference else None
        samples, ends = None, None
        if sc.domain.kind == "ribbon":
            L = domain_length(sc)
            samples = np.array([[L / 2, y] for y in sc.output.profiles_y]) if sc.output.profiles_y else None
            ends = (0.0, L)
        d, ref_xy, def_xyz = prob.diagnostics(samples=samples)
        shape = _shape(sc, ref_xy, def_xyz, comm)
        energy = {"total": d["energy"]["total"], "per_2h_area": d["energy"]["per_2h_area"]}
        cons = {"max": d["constraint_residual"]["centroid_max"], "L2": d["constraint_residual"]["L2"],
                "where": "max at the cell centroids (the discrete constraint); L2 of det F - 1 over the slab "
                         "(pointwise, a discretisation error)"}
        extra.update({"det_F": d["det_F"], "support_reaction_max": d["support_reaction_max"]})
        if "mid_constraint" in d:  # 3d-area: det C_mid = 1 (facet means, the discrete constraint) and the area
            extra["mid_constraint"] = d["mid_constraint"]
        if samples is not None:
            extra["thickness_profiles"] = d["thickness_profiles"]
        reference = None
        if sc.uniform_activation and sc.s > sc.s0 and sc.output.reference:
            from nemablend.forms.energies import rho

            energy["free_body_minimum"] = 3 * float(rho(sc.s0, sc.s)) ** (-1 / 3) * prob.vol
        if ribbon is not None:
            R = shape["midsurface"].get("sphere_radius")
            free = SphereRibbon(sc.s0, sc.s, model=FREE_THICKNESS)
            reference = {"R_area_preserving": SphereRibbon(sc.s0, sc.s).R, "R_free_thickness": free.R,
                         "ell": ribbon.ell,
                         f"radius_error_vs_{'area_preserving' if sc.model == '3d-area' else 'free_thickness'}":
                             (R / ribbon.R - 1) if R else None,
                         "note": "h -> 0 limits; at finite h the radius is larger (docs/solver3d.md)"}
        if outdir is not None:
            output.write_midsurface_csv(outdir, ref_xy, def_xyz, comm=comm, gathered=True)
            files["midsurface"] = "midsurface.csv"
            if sc.output.fields:
                prob.write_fields(outdir / "slab.xdmf")
                files.update({"fields": "slab.xdmf", "fields_h5": "slab.h5"})
            if sc.output.png:
                lam3 = prob.thickness_stretch_at(ref_xy)
                R = shape["midsurface"].get("sphere_radius")
                output.plot_midsurface_png(outdir / f"{sc.name}.png", ref_xy, def_xyz, values=lam3,
                                           label="thickness stretch |F e3|",
                                           title=f"{sc.name}: 3D slab, h = {sc.h}" + (f", fitted R = {R:.4f}" if R else ""),
                                           comm=comm, gathered=True,
                                           triangles=prob.md.tri.triangles if comm.rank == 0 else None)
                files["png"] = f"{sc.name}.png"
        if ends is not None and "end_gap" not in shape["midsurface"] and not shape["midsurface"].get("flat"):
            from nemablend.solver.diagnostics import end_gap

            shape["midsurface"]["end_gap"] = end_gap(ref_xy, def_xyz, *ends)
    summary = _summary(sc, comm, dofs=prob.dofs(), timer=timer, rec=rec, energy=energy, constraint=cons,
                       shape=shape, reference=reference, files=files, extra=extra, jit=jit)
    if outdir is not None:
        output.write_summary(outdir, summary, comm=comm)
    return Result(summary, outdir)
