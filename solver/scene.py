"""A *scene*: everything one solve needs — domain, director, activation, thickness, model,
discretisation, solver, start, support, continuation and outputs — as one typed, validated value.

Scenes are plain TOML (``nemablend solve my_sheet.toml``) or built in (``nemablend scenes``); any key
can be overridden with a dotted path (``--set h=0.005 --set director.alpha_deg=30``). Validation runs
on the plain dictionary, **before** any mesh, form or solve, and every message is one line naming the
key, the value and what is allowed (:class:`SceneError`). The keys and their meaning are documented in
``docs/scenes.md``; :func:`describe_keys` prints the same table from the code.

This module imports neither dolfinx nor the problem modules: a scene can be loaded, checked, echoed
and hashed on a machine without the numerical stack.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

#: the models a scene can ask for (docs/scenes.md): the 3D slab, the paper's area-preserving 2D model,
#: the free-thickness 2D model (with the fibre-normal ∇J term, or ``-relaxed`` with the fibre tilt
#: minimised out, docs/theory.md), their stretching-only parts, and the 3D slab with the paper's
#: area-preserving mid-surface (``3d-area``, docs/slab3d_area.md)
MODELS = ("3d", "2d-blended", "2d-blended-free", "2d-stretch", "2d-stretch-free", "2d-blended-free-relaxed", "3d-area")
#: the models whose stretching-optimal metric is the free-thickness one, C_free = ρ^(1/6) C0 (the 3D
#: slab approaches it, docs/validation.md); the others (2d-blended, 2d-stretch, 3d-area) keep det C = 1
FREE_THICKNESS_MODELS = ("3d", "2d-blended-free", "2d-blended-free-relaxed", "2d-stretch-free")
DOMAINS = ("ribbon", "rectangle", "disk", "annulus", "file")
DIRECTORS = ("ribbon", "uniform", "defect", "angle", "data")
CORES = ("hole", "regularised")
STARTS = ("auto", "flat", "sphere", "lift2d", "econe", "surface")
SUPPORTS = ("free", "ends")
SCENE_DIR = Path(__file__).resolve().parent / "scenes"


from nemablend.solver.errors import UserError  # noqa: E402  (no MPI, no dolfinx)


class SceneError(UserError):
    """A scene key has a value that is not allowed; the message names the key, the value and what is."""


# ---------------------------------------------------------------------------- the typed scene
@dataclasses.dataclass
class Domain:
    """The flat reference S (lengths in units of the ribbon width or the disk radius)."""

    kind: str = "ribbon"  #: ribbon | rectangle | disk | annulus | file
    length: float | str = "full"  #: ribbon: "full" (the paper's ℓ = 2π/|d₁₁|) or a segment length; rectangle: side along x
    width: float = 1.0  #: rectangle / ribbon width (the ribbon's director is defined for width 1)
    radius: float = 1.0  #: disk / annulus outer radius
    inner_radius: float = 0.0  #: annulus inner radius (a disk with a defect hole gets it from director.core_radius)
    path: str = ""  #: file: a 2D triangle mesh (gmsh .msh or anything meshio reads)
    size: float | None = None  #: in-plane element size; None: the scene's length-scale rule (docs/scenes.md)
    cells: list | None = None  #: ribbon/rectangle: structured [nx, ny] cells (overrides size; 3D: prisms split into tetrahedra)
    mesh: str = "structured"  #: ribbon/rectangle: "structured" or "gmsh"
    symmetry: int | None = None  #: disk/annulus: n >= 2 for a D_n-invariant mesh (a sector reflected and rotated); None: none
    edge_size: float | None = None  #: grading: the element size at the free edges (and a hole), growing linearly to size; None: uniform
    grading_length: float | None = None  #: grading: the distance from the edges over which the size grows (None: 10·edge_size)


@dataclasses.dataclass
class Director:
    """The director m(x) imprinted in the reference plane."""

    kind: str = "ribbon"  #: ribbon | uniform | defect | angle | data
    angle_deg: float = 0.0  #: uniform: angle from the x axis
    charge: int = 1  #: defect: +1 or -1
    alpha_deg: float = 0.0  #: defect: angle from the azimuthal direction (0 azimuthal, 90 radial)
    center: list = dataclasses.field(default_factory=lambda: [0.0, 0.0])  #: defect centre
    core: str = "hole"  #: defect: "hole" (default, the mesh excludes r < core_radius) or "regularised"
    core_radius: float = 0.05  #: defect: radius of the hole / of the regularised core
    expression: str = ""  #: angle: the angle field θ(x, y) in radians, e.g. "0.5*atan2(y, x)"
    data: str = ""  #: data: name of the per-vertex angle (radians) in the mesh file


@dataclasses.dataclass
class Discretisation:
    degree: int | None = None  #: Lagrange degree (None: 2 for 2D, 3 for 3D)
    curvature: str = "auto"  #: 2D: auto | lifted | c0ip | penalty
    quadrature: int | None = None  #: quadrature degree (None: the measured defaults)
    layers: int = 1  #: 3D: layers through the thickness
    kappa: float = 1000.0  #: 3D: augmented-Lagrangian penalty of det F = 1
    incompressibility: str = "al"  #: 3D: "al" (det F = 1 exactly, the default) or "penalty" (½κ(J − 1)² alone: the quasi-incompressible baseline, an O(1/κ) error)
    size2d: float | None = None  #: 3D lift2d start: in-plane size of the 2D solve (None: 0.07 on the ribbon)


@dataclasses.dataclass
class Solver:
    max_it: int = 2000  #: Newton iterations per solve
    atol: float | None = None  #: 2D: the Newton's absolute residual tolerance (None: its default, 1e-10)
    al_kappa: float = 10.0  #: 2D: first AL penalty (relative to the membrane stiffness)
    al_tol: float | None = None  #: constraint tolerance (None: 1e-9 in 2D, 1e-10 in 3D)
    al_kappa_max: float | None = None  #: 2D: the largest adaptive AL penalty (None: 1000)
    al_intra_kappa: float | None = None  #: 2D cell-mean: fixed weight of the intra-cell part of g (None: al_kappa)
    al_penalty: str = "cell-mean"  #: 2D: cell-mean (adaptive κ on the cell means of det C − 1, fixed weight on the rest: κ-independent fixed point) | pointwise ((κ/2)(2h)∫g²)
    inexact_rtol: float = 0.0  #: 2D AL: > 0 loosens the inner Newton while the constraint is far off
    verbose: bool = True  #: one progress line per Newton iteration on rank 0
    recheck: bool = False  #: re-assemble the final energy and residual and re-factorise the Hessian (an independent recount of the certificate)
    #: 2D, a defect on a D_n-invariant disk or annulus (domain.symmetry = n): solve within the states with
    #: that symmetry (D_n; C_n for a chiral spiral), where the unstable n-fold states are minima, then count
    #: the state's unstable directions on the full space (docs/scenes.md). None: the full space
    symmetry: int | None = None
    newton: dict = dataclasses.field(default_factory=dict)  #: advanced: the Newton's other options (NEWTON_KEYS: shift, line search, saddle escape, ...; docs/solvers.md), e.g. {geodesic = true}


@dataclasses.dataclass
class Start:
    kind: str = "auto"  #: auto | flat | sphere | lift2d | econe (auto: the scene's best known start)
    folds: int | None = None  #: econe: the number of folds n of the isometric e-cone start (None: 2)
    path: str = ""  #: surface: a mid-surface CSV (header x,y,X,Y,Z, as every solve writes), interpolated as the start
    perturbation: float | None = None  #: amplitude of the seeded out-of-plane perturbation (None: 1e-3 2D, 1e-2 3D)
    seed: int | None = None  #: seed of the perturbation (None: 2026 in 2D, 1 in 3D)


@dataclasses.dataclass
class Support:
    """How the sheet is held (docs/scenes.md)."""

    kind: str = "free"  #: free (a free body: three points remove the rigid motions, no force) | ends (rectangle/ribbon: the end edges x = min and x = max stay in their planes, so the length is held; the rest is free)


@dataclasses.dataclass
class Continuation:
    step: float = 0.125  #: first step of the activation continuation (in s, or in the field's ramp t ∈ [0, 1])


@dataclasses.dataclass
class Output:
    fields: bool = True  #: write the ParaView fields (XDMF)
    png: bool = True  #: write the PNG figure
    color: str = "K"  #: the field colouring the PNG (2D: K, H, phi, f_bending, ...; 3D: thickness stretch)
    reference: bool = True  #: compare with the scene's closed-form reference when it has one
    profiles_y: list = dataclasses.field(default_factory=lambda: [0.1, 0.5, 0.9])  #: 3D ribbon: y of the through-thickness profiles at x = L/2


@dataclasses.dataclass
class Scene:
    """One solve. ``s`` is a number (uniform activation) or an expression of x, y (a field s(x))."""

    name: str = "scene"  #: the scene's name (the file's stem by default; names the figure)
    description: str = ""  #: one line for nemablend scenes
    model: str = "2d-blended"  #: 3d | 2d-blended | 2d-blended-free | 2d-blended-free-relaxed | 2d-stretch | 2d-stretch-free
    h: float = 0.01  #: half-thickness (the sheet is 2h thick), 0 < h <= 1
    s0: float = 0.5  #: order parameter at cross-linking, > -1
    s: float | str = 1.0  #: the actuated order parameter, > -1: a number or an expression s(x, y)
    domain: Domain = dataclasses.field(default_factory=Domain)
    director: Director = dataclasses.field(default_factory=Director)
    discretisation: Discretisation = dataclasses.field(default_factory=Discretisation)
    solver: Solver = dataclasses.field(default_factory=Solver)
    start: Start = dataclasses.field(default_factory=Start)
    support: Support = dataclasses.field(default_factory=Support)
    continuation: Continuation = dataclasses.field(default_factory=Continuation)
    output: Output = dataclasses.field(default_factory=Output)

    # ------------------------------------------------------------------ derived
    @property
    def is3d(self) -> bool:
        return self.model in ("3d", "3d-area")

    @property
    def free_thickness(self) -> bool:
        """Whether the model's stretching-optimal metric is the free-thickness one (:data:`FREE_THICKNESS_MODELS`)."""
        return self.model in FREE_THICKNESS_MODELS

    @property
    def uniform_activation(self) -> bool:
        return not isinstance(self.s, str)

    def to_dict(self) -> dict:
        """The resolved scene as plain data (the summary's echo; :func:`from_dict` reads it back)."""
        return dataclasses.asdict(self)

    def key(self) -> str:
        """A hash of every setting that defines the result (name, description and output excluded)."""
        d = self.to_dict()
        for k in ("name", "description", "output"):
            d.pop(k)
        d["solver"].pop("verbose")
        # the AL penalty's keys (added later) define only the paper's constrained model: dropped for the
        # others, which keep their earlier hash. The paper's model always carries al_penalty, so that a
        # state computed before the cell-mean default (the pointwise penalty) is never taken for one
        for k, default in (("al_kappa_max", None), ("al_intra_kappa", None), ("al_penalty", None)):
            if self.model != "2d-blended" or d["solver"].get(k) == default:
                d["solver"].pop(k)
        # keys added later whose default is the earlier behaviour: absent from the hash at that default,
        # so the points of earlier studies keep their keys (and stay reusable)
        for section, k, default in LATER_KEYS:
            if d[section].get(k) == default:
                d[section].pop(k)
        for section, default in LATER_SECTIONS:
            if d[section] == default:
                d.pop(section)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


#: (section, key, default) of the keys added after the first studies were computed: the default is
#: what every solve did before the key existed
LATER_KEYS = (("domain", "symmetry", None), ("start", "folds", None), ("solver", "atol", None),
              ("domain", "edge_size", None), ("domain", "grading_length", None),
              ("discretisation", "incompressibility", "al"), ("start", "path", ""), ("solver", "newton", {}),
              ("solver", "symmetry", None))
#: (section, default) of the sections added later, dropped from the hash at their defaults
LATER_SECTIONS = (("support", {"kind": "free"}),)

_SECTIONS = {"domain": Domain, "director": Director, "discretisation": Discretisation, "solver": Solver,
             "start": Start, "support": Support, "continuation": Continuation, "output": Output}


# ---------------------------------------------------------------------------- validation helpers
def _fail(key: str, value: Any, allowed: str) -> None:
    raise SceneError(f"scene key '{key}' = {value!r}: {allowed}")


def _number(key: str, v: Any, *, positive: bool = False, minimum: float | None = None,
            above: float | None = None, maximum: float | None = None, optional: bool = False) -> float | None:
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(key, v, "must be a number")
    v = float(v)
    if not math.isfinite(v):
        _fail(key, v, "must be a finite number")
    if positive and not v > 0:
        _fail(key, v, "must be positive")
    if minimum is not None and v < minimum:
        _fail(key, v, f"must be >= {minimum:g}")
    if above is not None and not v > above:
        _fail(key, v, f"must be > {above:g}")
    if maximum is not None and v > maximum:
        _fail(key, v, f"must be <= {maximum:g}")
    return v


def _integer(key: str, v: Any, *, minimum: int | None = None, choices: tuple | None = None,
             optional: bool = False) -> int | None:
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            _fail(key, v, "must be a whole number")
    if minimum is not None and v < minimum:
        _fail(key, v, f"must be >= {minimum}")
    if choices is not None and v not in choices:
        _fail(key, v, f"must be one of {', '.join(map(str, choices))}")
    return int(v)


def _choice(key: str, v: Any, choices: tuple) -> str:
    if not isinstance(v, str) or v not in choices:
        _fail(key, v, f"must be one of {', '.join(choices)}")
    return v


def _bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        _fail(key, v, "must be true or false")
    return v


def _string(key: str, v: Any) -> str:
    if not isinstance(v, str):
        _fail(key, v, "must be a string")
    return v


#: the Newton's options a scene may set in ``solver.newton`` (name: (kind, range)); its tolerance and
#: iteration limit are ``solver.atol`` and ``solver.max_it``, its printing ``solver.verbose``
NEWTON_KEYS = {
    "rtol": ("number", "positive"), "stol": ("number", "positive"),
    "shift0": ("number", "positive"), "shift_increase": ("number", "above1"), "shift_refine": ("number", "above1"),
    "shift_decrease": ("number", "unit"), "shift_max": ("number", "positive"), "armijo": ("number", "unit"),
    "backtrack": ("number", "unit"), "min_step": ("number", "unit"), "max_step_norm": ("number", "positive-or-none"),
    "geodesic": ("bool", None), "geodesic_eps": ("number", "positive"), "geodesic_ratio": ("number", "positive"),
    "extrapolate": ("integer", None), "stall_its": ("integer", None), "escape_saddles": ("bool", None),
    "max_escapes": ("integer", None), "escape_size": ("number", "positive"), "escape_seed": ("integer", None),
    "trust_region": ("bool", None), "tr_radius0": ("number", "positive-or-none"), "tr_eta": ("number", "unit"),
    "tr_shrink": ("number", "unit"), "tr_grow": ("number", "above1"),
    "shift_metric": ("choice", ("mass", "diagonal")),
    "linear": ("choice", ("direct", "cg-gamg")), "krylov_rtol": ("number", "positive-or-none"),
    "krylov_rtol_max": ("number", "positive"), "krylov_max_it": ("integer", None),
}


def _newton_options(data: Any) -> dict:
    """``solver.newton``: a table of :data:`NEWTON_KEYS`, each checked (kind and range)."""
    if not isinstance(data, dict):
        _fail("solver.newton", data, f"must be a table of Newton options ({', '.join(NEWTON_KEYS)})")
    out = {}
    for k, v in data.items():
        key = f"solver.newton.{k}"
        if k not in NEWTON_KEYS:
            raise SceneError(f"scene key '{key}' is unknown; 'solver.newton' allows: {', '.join(NEWTON_KEYS)}")
        kind, rng = NEWTON_KEYS[k]
        if kind == "bool":
            out[k] = _bool(key, v)
        elif kind == "choice":
            out[k] = _choice(key, v, rng)
        elif kind == "integer":
            out[k] = _integer(key, v, minimum=0)
        elif rng == "unit":
            out[k] = _number(key, v, above=0.0)
            if not out[k] < 1:
                _fail(key, v, "must be in (0, 1)")
        elif rng == "above1":
            out[k] = _number(key, v, above=1.0)
        else:
            out[k] = _number(key, v, positive=True, optional=rng == "positive-or-none")
    return out


def _section(name: str, cls, data: Any):
    if not isinstance(data, dict):
        _fail(name, data, f"must be a table of keys ({', '.join(f.name for f in dataclasses.fields(cls))})")
    allowed = [f.name for f in dataclasses.fields(cls)]
    for k in data:
        if k not in allowed:
            raise SceneError(f"scene key '{name}.{k}' is unknown; '{name}' allows: {', '.join(allowed)}")
    return cls(**data)


# ---------------------------------------------------------------------------- from data
def from_dict(data: dict, *, base: Path | None = None) -> Scene:
    """Build and validate a :class:`Scene` from plain data (a parsed TOML file, or :meth:`Scene.to_dict`).

    Args:
        data: the scene's keys; missing keys take the defaults of the dataclasses.
        base: folder against which a relative ``domain.path`` or ``start.path`` is resolved (the TOML
            file's folder).

    Raises:
        SceneError: naming the first key whose value is not allowed.
    """
    if not isinstance(data, dict):
        raise SceneError(f"a scene must be a table of keys, got {type(data).__name__}")
    data = copy.deepcopy(data)
    top = [f.name for f in dataclasses.fields(Scene)]
    for k in data:
        if k not in top:
            raise SceneError(f"scene key '{k}' is unknown; allowed at the top level: {', '.join(top)}")
    kw = {k: v for k, v in data.items() if k not in _SECTIONS}
    for name, cls in _SECTIONS.items():
        kw[name] = _section(name, cls, data.get(name, {}))
    sc = Scene(**kw)
    # the surface start's file is checked by validate: resolve it against the scene's folder first
    if isinstance(sc.start.path, str) and sc.start.path and base is not None and not Path(sc.start.path).is_absolute():
        sc.start.path = str((base / sc.start.path).resolve())
    validate(sc)
    if sc.domain.kind == "file" and base is not None and not Path(sc.domain.path).is_absolute():
        sc.domain.path = str((base / sc.domain.path).resolve())
    return sc


def validate(sc: Scene) -> Scene:
    """Check every key (types, ranges, combinations); raise :class:`SceneError` on the first bad one."""
    _string("name", sc.name)
    _string("description", sc.description)
    _choice("model", sc.model, MODELS)
    sc.h = _number("h", sc.h, positive=True, maximum=1.0)
    sc.s0 = _number("s0", sc.s0, above=-1.0)
    if isinstance(sc.s, str):  # a field s(x): the reduced models take it pointwise (docs/scenes.md)
        _check_expression("s", sc.s)
    else:
        sc.s = _number("s", sc.s, above=-1.0)
    d = sc.domain
    _choice("domain.kind", d.kind, DOMAINS)
    if isinstance(d.length, str):
        if d.length != "full":
            _fail("domain.length", d.length, "must be a positive number or \"full\" (the ribbon's closing length)")
        if d.kind == "rectangle":
            _fail("domain.length", d.length, "a rectangle needs a positive number")
    else:
        d.length = _number("domain.length", d.length, positive=True, maximum=1e3)
    if d.kind == "ribbon" and d.length == "full" and not (not isinstance(sc.s, str) and sc.s > sc.s0):
        _fail("domain.length", d.length, f"the closing length exists for the sphere ribbon (uniform s > s0; "
              f"here s0 = {sc.s0:g}, s = {sc.s!r}): give a number")
    d.width = _number("domain.width", d.width, positive=True, maximum=1e3)
    d.radius = _number("domain.radius", d.radius, positive=True, maximum=1e3)
    d.inner_radius = _number("domain.inner_radius", d.inner_radius, minimum=0.0)
    if d.kind == "annulus" and not 0 < d.inner_radius < d.radius:
        _fail("domain.inner_radius", d.inner_radius, f"an annulus needs 0 < inner_radius < radius = {d.radius:g}")
    d.size = _number("domain.size", d.size, positive=True, optional=True)
    if d.size is not None:
        ext = _extent(sc)
        if d.size > ext:
            _fail("domain.size", d.size, f"must be smaller than the domain ({ext:g})")
        if ext / d.size > 2000:
            _fail("domain.size", d.size, f"gives more than 2000 cells across the domain ({ext:g}); refine less")
    if d.cells is not None:
        if d.kind not in ("ribbon", "rectangle"):
            _fail("domain.cells", d.cells, f"only for ribbon and rectangle domains (this is '{d.kind}'); use domain.size")
        if (not isinstance(d.cells, list) or len(d.cells) != 2
                or not all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 5000 for c in d.cells)):
            _fail("domain.cells", d.cells, "must be [nx, ny], two whole numbers from 1 to 5000")
        if d.kind == "ribbon" and d.cells[0] % 2:
            _fail("domain.cells", d.cells, "nx must be even on the ribbon (the support uses the vertex column x = ℓ/2)")
    _choice("domain.mesh", d.mesh, ("structured", "gmsh"))
    d.edge_size = _number("domain.edge_size", d.edge_size, positive=True, optional=True)
    d.grading_length = _number("domain.grading_length", d.grading_length, positive=True, optional=True)
    if d.grading_length is not None and d.edge_size is None:
        _fail("domain.grading_length", d.grading_length, "grades the mesh from domain.edge_size: give that too")
    if d.edge_size is not None:
        if d.kind == "file":
            _fail("domain.edge_size", d.edge_size, "a mesh file is used as it is (grade it when you make it)")
        if d.cells is not None:
            _fail("domain.edge_size", d.edge_size, "grades a mesh sized by domain.size, not structured domain.cells")
        if d.size is not None and d.edge_size > d.size:
            _fail("domain.edge_size", d.edge_size, f"must not exceed domain.size ({d.size:g})")
        if _extent(sc) / d.edge_size > 4000:
            _fail("domain.edge_size", d.edge_size, "gives more than 4000 edge cells across the domain; refine less")
    d.symmetry = _integer("domain.symmetry", d.symmetry, minimum=2, optional=True)
    if d.symmetry is not None and (d.symmetry > 12 or d.kind not in ("disk", "annulus")):
        _fail("domain.symmetry", d.symmetry, "a D_n-invariant mesh is made for disk and annulus domains, 2 <= n <= 12")
    _string("domain.path", d.path)  # typed for every kind: an unused value is still echoed and hashed
    if d.kind == "file":
        if not d.path:
            _fail("domain.path", d.path, "a file domain needs the path of a 2D triangle mesh")
    if d.kind == "ribbon" and abs(d.width - 1.0) > 1e-14:
        _fail("domain.width", d.width, "the ribbon's director is defined on width 1; use a rectangle for other widths")
    m = sc.director
    _choice("director.kind", m.kind, DIRECTORS)
    m.angle_deg = _number("director.angle_deg", m.angle_deg)
    m.charge = _integer("director.charge", m.charge, choices=(1, -1))
    m.alpha_deg = _number("director.alpha_deg", m.alpha_deg, minimum=-180.0, maximum=180.0)
    if (not isinstance(m.center, list) or len(m.center) != 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in m.center)):
        _fail("director.center", m.center, "must be [x, y], two finite numbers")
    _choice("director.core", m.core, CORES)
    m.core_radius = _number("director.core_radius", m.core_radius, positive=True)
    if m.kind == "ribbon" and d.kind != "ribbon":
        _fail("director.kind", m.kind, f"the ribbon director lives on the ribbon domain (this is '{d.kind}')")
    _string("director.expression", m.expression)
    _string("director.data", m.data)
    if m.kind == "angle":
        _check_expression("director.expression", m.expression)
    if m.kind == "data":
        if d.kind != "file":
            _fail("director.data", m.data, "per-vertex director data come with a mesh file (domain.kind = \"file\")")
        if not _string("director.data", m.data):
            _fail("director.data", m.data, "name the per-vertex angle field of the mesh file")
    if m.kind == "defect" and d.kind in ("disk", "annulus"):
        r = math.hypot(*m.center)
        if m.core == "hole" and d.kind == "disk" and r > 1e-12:
            _fail("director.center", m.center, "a defect with a hole must sit at the disk's centre [0, 0]")
        if m.core_radius >= d.radius:
            _fail("director.core_radius", m.core_radius, f"must be smaller than domain.radius = {d.radius:g}")
    if m.kind == "defect" and m.core == "hole" and d.kind not in ("disk", "annulus"):
        _fail("director.core", m.core, f"a hole core needs a disk or annulus domain (this is '{d.kind}'); "
              "use core = \"regularised\"")
    q = sc.discretisation
    q.degree = _integer("discretisation.degree", q.degree, minimum=2, optional=True)
    if q.degree is not None:
        allowed = (2, 3) if sc.is3d else (2, 3, 4)
        if q.degree not in allowed:
            _fail("discretisation.degree", q.degree, f"must be one of {', '.join(map(str, allowed))} for model {sc.model}")
    _choice("discretisation.curvature", q.curvature, ("auto", "lifted", "c0ip", "penalty"))
    if q.curvature == "lifted" and q.degree not in (None, 2):
        _fail("discretisation.curvature", q.curvature, "the lifted Hessian is implemented for degree 2")
    q.quadrature = _integer("discretisation.quadrature", q.quadrature, minimum=1, optional=True)
    q.layers = _integer("discretisation.layers", q.layers, minimum=1)
    if q.layers > 16:
        _fail("discretisation.layers", q.layers, "must be at most 16")
    q.kappa = _number("discretisation.kappa", q.kappa, positive=True)
    _choice("discretisation.incompressibility", q.incompressibility, ("al", "penalty"))
    if q.incompressibility != "al" and sc.model != "3d":
        _fail("discretisation.incompressibility", q.incompressibility, "the penalty baseline is an option of model 3d")
    q.size2d = _number("discretisation.size2d", q.size2d, positive=True, optional=True)
    v = sc.solver
    v.max_it = _integer("solver.max_it", v.max_it, minimum=1)
    v.atol = _number("solver.atol", v.atol, positive=True, optional=True)
    if v.atol is not None and sc.is3d:
        _fail("solver.atol", v.atol, "is a key of the 2D models (the 3D Newton's tolerance is scaled by h|S|)")
    v.al_kappa = _number("solver.al_kappa", v.al_kappa, positive=True)
    v.al_tol = _number("solver.al_tol", v.al_tol, positive=True, optional=True)
    v.al_kappa_max = _number("solver.al_kappa_max", v.al_kappa_max, positive=True, optional=True)
    if v.al_kappa_max is not None and v.al_kappa_max < v.al_kappa:
        _fail("solver.al_kappa_max", v.al_kappa_max, f"must be >= solver.al_kappa ({v.al_kappa})")
    _choice("solver.al_penalty", v.al_penalty, ("pointwise", "cell-mean"))
    v.al_intra_kappa = _number("solver.al_intra_kappa", v.al_intra_kappa, minimum=0.0, optional=True)
    if v.al_intra_kappa is not None and v.al_intra_kappa > v.al_kappa:
        _fail("solver.al_intra_kappa", v.al_intra_kappa, f"must be <= solver.al_kappa ({v.al_kappa})")
    v.inexact_rtol = _number("solver.inexact_rtol", v.inexact_rtol, minimum=0.0, maximum=1.0)
    _bool("solver.verbose", v.verbose)
    _bool("solver.recheck", v.recheck)
    v.newton = _newton_options(v.newton)
    v.symmetry = _integer("solver.symmetry", v.symmetry, minimum=2, optional=True)
    if v.symmetry is not None:
        if sc.is3d or d.symmetry != v.symmetry or m.kind != "defect" or m.charge != 1 or list(m.center) != [0.0, 0.0] \
                or not sc.uniform_activation or sc.support.kind != "free":
            _fail("solver.symmetry", v.symmetry, "solves a 2D model within the D_n-symmetric states: it needs "
                  f"domain.symmetry = {v.symmetry}, a +1 defect director centred at (0, 0), a uniform s and a free sheet")
        if v.newton.get("trust_region") or v.newton.get("geodesic") or v.newton.get("shift_metric", "mass") != "mass" \
                or v.newton.get("linear", "direct") != "direct":
            _fail("solver.symmetry", v.symmetry, "steps in the symmetric states with the line search and the direct "
                  "factorisation: it takes neither solver.newton.trust_region, geodesic, another shift_metric nor linear")
    if v.newton.get("linear", "direct") != "direct" and not sc.is3d and (sc.discretisation.degree or 2) == 2:
        _fail("solver.newton.linear", v.newton["linear"], "the iterative path does not take the 2D sheet's lifted "
              "Hessian (P2: an eliminated field): use 'direct', or the C0-IP degree 3 or 4")
    st = sc.start
    _choice("start.kind", st.kind, STARTS)
    st.perturbation = _number("start.perturbation", st.perturbation, minimum=0.0, maximum=0.5, optional=True)
    st.seed = _integer("start.seed", st.seed, minimum=0, optional=True)
    if st.kind == "sphere" and not (d.kind == "ribbon" and m.kind == "ribbon" and sc.uniform_activation):
        _fail("start.kind", st.kind, "the sphere start is the ribbon's closed-form zone (ribbon domain and director, uniform s)")
    st.folds = _integer("start.folds", st.folds, minimum=2, optional=True)
    if st.folds is not None and st.folds > 12:
        _fail("start.folds", st.folds, "must be at most 12")
    if st.folds is not None and st.kind != "econe":
        _fail("start.folds", st.folds, "is the number of folds of the econe start (start.kind = \"econe\")")
    if st.kind == "econe":
        _check_econe(sc)
    _string("start.path", st.path)
    if st.kind == "surface":
        _check_surface(sc)
    elif st.path:
        _fail("start.path", st.path, "is the mid-surface of the surface start (start.kind = \"surface\")")
    if st.kind == "lift2d" and sc.model not in ("3d", "3d-area"):
        _fail("start.kind", st.kind, "lift2d (a 2D solve lifted into the slab) is a start of model 3d "
              "(and of 3d-area on the ribbon)")
    _choice("support.kind", sc.support.kind, SUPPORTS)
    if sc.support.kind == "ends":
        if d.kind not in ("ribbon", "rectangle"):
            _fail("support.kind", sc.support.kind, f"held ends are the edges x = min and x = max of a ribbon or a "
                  f"rectangle (this is '{d.kind}')")
        if st.kind not in ("auto", "flat"):
            _fail("start.kind", st.kind, "a sheet with held ends starts flat (auto or flat)")
        if sc.model == "3d-area":
            _fail("support.kind", sc.support.kind, "held ends are implemented for every model but 3d-area")
    sc.continuation.step = _number("continuation.step", sc.continuation.step, positive=True)
    o = sc.output
    _bool("output.fields", o.fields)
    _bool("output.png", o.png)
    _string("output.color", o.color)
    _bool("output.reference", o.reference)
    if not (isinstance(o.profiles_y, list) and len(o.profiles_y) <= 16):
        _fail("output.profiles_y", o.profiles_y, "must be a list of at most 16 numbers in [0, width]")
    # read by 3D ribbons only (width 1); other domains ignore it, so its default fits every width
    top = d.width if d.kind == "ribbon" else None
    o.profiles_y = [_number("output.profiles_y", y, minimum=0.0, maximum=top) for y in o.profiles_y]
    if sc.model == "3d-area":
        if q.layers % 2:
            _fail("discretisation.layers", q.layers, "model 3d-area constrains the mid-surface, a plane of element "
                  "faces: give an even number of layers (2)")
        if st.kind not in ("auto", "flat", "lift2d"):
            _fail("start.kind", st.kind, "model 3d-area starts flat (auto or flat) or from the paper's 2D model "
                  "lifted (lift2d)")
        if st.kind == "lift2d" and not (d.kind == "ribbon" and m.kind == "ribbon" and sc.uniform_activation
                                        and sc.s > sc.s0):
            _fail("start.kind", st.kind, "the lift2d start of model 3d-area lifts the paper's 2D model from the "
                  "ribbon's closed-form zone (ribbon domain and director, uniform s > s0)")
    if d.cells is not None and d.mesh != "structured":
        _fail("domain.cells", d.cells, "sets the cells of a structured mesh: not with domain.mesh = 'gmsh' (use domain.size)")
    return sc


def _check_surface(sc: Scene) -> None:
    """The surface start: a 2D model, uniform s (the start is at the target, no continuation), and a
    readable mid-surface CSV with the columns x, y, X, Y, Z (checked here, before any mesh)."""
    if sc.is3d:
        _fail("start.kind", "surface", "the surface start is a start of the 2D models")
    if not sc.uniform_activation:
        _fail("start.kind", "surface", "starts at the target activation: give a uniform s")
    path = Path(sc.start.path)
    if not sc.start.path or not path.is_file():
        _fail("start.path", sc.start.path, "must name an existing mid-surface CSV file (x,y,X,Y,Z)")
    try:
        with path.open() as f:
            head = f.readline().strip().replace(" ", "")
    except (OSError, UnicodeDecodeError) as err:
        _fail("start.path", sc.start.path, f"cannot be read ({err})")
    if head.split(",")[:5] != ["x", "y", "X", "Y", "Z"]:
        _fail("start.path", sc.start.path, f"must start with the header x,y,X,Y,Z (it has {head[:40]!r})")


def _check_econe(sc: Scene) -> None:
    """The e-cone start is the isometric n-fold state of an excess-angle +1 defect (2D, uniform s)."""
    d, m = sc.domain, sc.director
    if sc.is3d:
        _fail("start.kind", "econe", "the e-cone start is a start of the 2D models")
    if not (d.kind in ("disk", "annulus") and m.kind == "defect" and m.charge == 1
            and abs(m.center[0]) + abs(m.center[1]) == 0 and sc.uniform_activation):
        _fail("start.kind", "econe", "needs a disk or annulus with a +1 defect director at the origin and uniform s")
    from nemablend.forms.defects import DefectCone

    cone = DefectCone(sc.s0, float(sc.s), m.alpha_deg)  # c_tt does not depend on the model (a dilation)
    if cone.c_tt <= 1 + 1e-9:
        _fail("start.kind", "econe", f"needs an excess angle (the circles' length ratio c_tt = {cone.c_tt:.6g} must exceed "
              "1: a radial director with s < s0, or a spiral past its flat angle)")


def _check_expression(key: str, text: Any) -> None:
    _string(key, text)
    if not text.strip():
        _fail(key, text, "must be a number or an expression in x, y")
    from nemablend.forms.expressions import FieldError, parse_field

    try:
        parse_field(text, name=key)
    except FieldError as err:
        raise SceneError(f"scene key '{key}' = {text!r}: {err}") from None


def _extent(sc: Scene) -> float:
    d = sc.domain
    if d.kind in ("disk", "annulus"):
        return 2 * d.radius
    if d.kind == "ribbon" or d.kind == "rectangle":
        return max(d.width, d.length if isinstance(d.length, float) else 11.0)
    return math.inf


# ---------------------------------------------------------------------------- files, names, overrides
def builtin_names() -> list[str]:
    """The built-in scenes (the TOML files shipped in ``solver/scenes``)."""
    return sorted(p.stem for p in SCENE_DIR.glob("*.toml"))


def read_toml(path: str | Path) -> dict:
    """Parse a scene file; a missing or malformed file is a :class:`SceneError` naming the path."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"scene file {str(path)!r}: no such file (built-in scenes: {', '.join(builtin_names())})")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SceneError(f"scene file {str(path)!r}: not valid TOML ({err})") from None


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"director.alpha_deg=30"`` → (["director", "alpha_deg"], 30); the value is read as a TOML value
    (numbers, true/false, [lists], "strings"), anything else as a plain string."""
    if "=" not in item:
        raise SceneError(f"--set {item!r}: expected key=value (e.g. --set h=0.005)")
    key, _, text = item.partition("=")
    key = key.strip()
    path = key.split(".")
    if not key or any(not p.isidentifier() for p in path):
        raise SceneError(f"--set {item!r}: the key must be a dotted name such as director.alpha_deg")
    text = text.strip()
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    return path, value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Set each dotted key of ``overrides`` in a copy of ``data`` (sections are created as needed)."""
    data = copy.deepcopy(data)
    for item in overrides or []:
        path, value = parse_override(item)
        node = data
        for p in path[:-1]:
            if p not in _SECTIONS and node is data:
                raise SceneError(f"--set {item!r}: '{p}' is not a section; sections: {', '.join(_SECTIONS)}")
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise SceneError(f"--set {item!r}: '{p}' is not a section")
        node[path[-1]] = value
    return data


def load(name_or_file: str, overrides: list[str] | None = None) -> Scene:
    """A built-in scene by name, or a TOML file by path, with ``--set`` overrides applied; validated."""
    if not isinstance(name_or_file, str) or not name_or_file:
        raise SceneError("name a built-in scene or a TOML file")
    p = Path(name_or_file)
    if name_or_file in builtin_names():
        path = SCENE_DIR / f"{name_or_file}.toml"
    elif p.suffix == ".toml" or p.exists():
        path = p
    else:
        raise SceneError(f"scene {name_or_file!r}: neither a built-in scene ({', '.join(builtin_names())}) "
                         "nor a .toml file")
    data = read_toml(path)
    data.setdefault("name", path.stem)
    data = apply_overrides(data, overrides or [])
    return from_dict(data, base=path.resolve().parent)


def describe_keys() -> str:
    """Every key with its default and its comment, one line each (``nemablend scenes --keys``)."""
    import inspect

    def comments(cls) -> dict[str, str]:
        out = {}
        for line in inspect.getsource(cls).splitlines():
            code, sep, note = line.partition("#:")
            if sep and ":" in code:
                out[code.split(":")[0].strip()] = note.strip()
        return out

    lines = []
    top = comments(Scene)
    for f in dataclasses.fields(Scene):
        if f.name in _SECTIONS:
            cls = _SECTIONS[f.name]
            notes = comments(cls)
            for g in dataclasses.fields(cls):
                dflt = g.default if g.default is not dataclasses.MISSING else g.default_factory()
                lines.append(f"{f.name + '.' + g.name:<28} {json.dumps(dflt):<14} {notes.get(g.name, '')}")
        else:
            lines.append(f"{f.name:<28} {json.dumps(f.default):<14} {top.get(f.name, '')}")
    return "\n".join(lines)
