"""nemablend.meshes: reference domains S (2D triangulations) and thin slabs S×[−h, h] extruded from them.

Pipeline (every builder goes through it, so that every mesh is checked the same way):

1. a **triangulation** of S on rank 0 — numpy arrays (points (N, 2), triangles (M, 3), tagged
   boundary edges) — from a structured generator (:func:`rectangle_triangulation` with
   ``kind="structured"``: bit-identical on every gmsh version, used by the tests), from gmsh
   (:func:`rectangle_triangulation` ``kind="gmsh"``, :func:`disk_triangulation`,
   :func:`annulus_triangulation`, each with a size field for grading), or from any file meshio reads
   (:func:`read_triangulation`, which also keeps per-vertex and per-triangle data);
2. :func:`check_triangulation` — clear errors for broken input (NaN coordinates, degenerate or
   duplicate triangles, unused vertices, edges shared by more than two triangles, a disconnected S);
3. either a 2D dolfinx mesh of S (:func:`mesh_2d`, e.g. ``rectangle_2d``/``disk_2d``, for the 2D
   sheet solver) or the **extruded slab** (:func:`slab_3d`): N layers of prisms, each split into
   three tetrahedra conformingly, mirror-symmetric about the mid-surface when N is even;
4. the arrays are put into a gmsh *discrete* model on rank 0 and distributed by
   ``solver.compat.gmsh_model_to_mesh`` (one code path for generated and user meshes).

Tags (:data:`TAGS`): facets ``bottom`` (x₃ = −h), ``top`` (x₃ = +h), ``lateral`` (∂S×[−h, h], also
split by the 2D edge tags of S as ``lateral_<name>``), ``mid`` (the interior facets on x₃ = 0, only
for an even number of layers); cells carry their layer index 1..N.

In-plane resolution (``size``, grading via ``size_field``/``y_levels``) and the through-thickness
resolution (``layers``, ``levels``) are separate parameters. By default the slab is built in the
*scaled* thickness coordinate ζ = x₃/h ∈ [−1, 1] (``h=1``): the 3D solver keeps h a ``fem.Constant``
and scales ∂/∂x₃ = h⁻¹∂/∂ζ, so one mesh and one compiled form serve every thickness.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

#: integer values of the named facet tags of a slab (lateral sub-tags start at 10)
TAGS: dict[str, int] = {"bottom": 1, "top": 2, "lateral": 3, "mid": 4}
#: 2D boundary-edge tags of the generated domains (also the offsets of ``lateral_<name>`` in 3D)
RECTANGLE_EDGES: dict[str, int] = {"y0": 1, "x1": 2, "y1": 3, "x0": 4}  # y=0, x=L, y=W, x=0
DISK_EDGES: dict[str, int] = {"rim": 1}
ANNULUS_EDGES: dict[str, int] = {"rim": 1, "hole": 2}  # outer / inner circle


class MeshError(ValueError):
    """A mesh (generated or read) is unusable; the message says what is wrong and where."""


@dataclasses.dataclass
class Triangulation:
    """A triangulation of the reference domain S (lives on rank 0; other ranks hold empty arrays).

    Attributes:
        points: (N, 2) vertex coordinates.
        triangles: (M, 3) vertex indices.
        edges: (K, 2) boundary edges (vertex indices); may be empty (then found automatically).
        edge_tags: (K,) integer tag of each boundary edge.
        edge_names: name → tag of the boundary parts (e.g. ``{"y0": 1, ...}``).
        point_data: name → per-vertex array (first axis N, in the order of ``points``), e.g. a
            director angle read with the mesh; empty for generated meshes.
        cell_data: name → per-triangle array (first axis M, in the order of ``triangles``), e.g. an
            activation or gmsh's ``gmsh:physical`` surface tags; empty for generated meshes.
    """

    points: np.ndarray
    triangles: np.ndarray
    edges: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    edge_tags: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    edge_names: dict = dataclasses.field(default_factory=dict)
    point_data: dict = dataclasses.field(default_factory=dict)
    cell_data: dict = dataclasses.field(default_factory=dict)

    @property
    def num_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])


def _comm(comm):
    if comm is None:
        from mpi4py import MPI

        return MPI.COMM_WORLD
    return comm


def _empty() -> Triangulation:
    return Triangulation(np.zeros((0, 2)), np.zeros((0, 3), dtype=np.int64))


# ============================================================================ checks
def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """Edges (sorted vertex pairs) that belong to exactly one triangle."""
    e = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts == 1]


def check_triangulation(tri: Triangulation, name: str = "mesh") -> Triangulation:
    """Validate a triangulation and orient its triangles counter-clockwise.

    Raises:
        MeshError: naming the first problem found (with an index or a coordinate).
    """
    p, t = np.asarray(tri.points, dtype=np.float64), np.asarray(tri.triangles, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise MeshError(f"{name}: points must be an (N, 2) array, got shape {p.shape}")
    if t.ndim != 2 or t.shape[1] != 3:
        raise MeshError(f"{name}: triangles must be an (M, 3) array, got shape {t.shape}")
    if p.shape[0] < 3 or t.shape[0] < 1:
        raise MeshError(f"{name}: empty mesh ({p.shape[0]} vertices, {t.shape[0]} triangles)")
    if not np.all(np.isfinite(p)):
        raise MeshError(f"{name}: vertex {int(np.argwhere(~np.isfinite(p))[0, 0])} has a non-finite coordinate")
    if t.min() < 0 or t.max() >= p.shape[0]:
        raise MeshError(f"{name}: triangle vertex index out of range [0, {p.shape[0]})")
    if np.any((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])):
        bad = int(np.argwhere((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2]))[0, 0])
        raise MeshError(f"{name}: triangle {bad} repeats a vertex {t[bad].tolist()}")
    d1, d2 = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
    area2 = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    scale = np.max(np.ptp(p, axis=0)) ** 2
    tiny = np.abs(area2) <= 1e-12 * scale
    if np.any(tiny):
        bad = int(np.argwhere(tiny)[0, 0])
        raise MeshError(f"{name}: triangle {bad} is degenerate (zero area) at {p[t[bad]].mean(axis=0).tolist()}")
    t = t.copy()
    neg = area2 < 0
    t[neg] = t[neg][:, [0, 2, 1]]  # counter-clockwise
    st = np.sort(t, axis=1)
    if np.unique(st, axis=0).shape[0] != st.shape[0]:
        raise MeshError(f"{name}: duplicate triangles")
    used = np.zeros(p.shape[0], dtype=bool)
    used[t.ravel()] = True
    if not used.all():
        raise MeshError(f"{name}: {int((~used).sum())} vertices belong to no triangle (e.g. vertex "
                        f"{int(np.argwhere(~used)[0, 0])}); remove them")
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    if counts.max() > 2:
        bad = uniq[counts > 2][0]
        raise MeshError(f"{name}: edge {bad.tolist()} is shared by {counts.max()} triangles (non-manifold)")
    # connectivity (S must be one piece: a free floating second piece has its own rigid motions)
    import scipy.sparse as sp
    import scipy.sparse.csgraph as csg

    inner = uniq[counts == 2]
    g = sp.coo_matrix((np.ones(len(inner)), (inner[:, 0], inner[:, 1])), shape=(p.shape[0],) * 2)
    g = g + sp.coo_matrix((np.ones(len(uniq)), (uniq[:, 0], uniq[:, 1])), shape=(p.shape[0],) * 2)
    ncomp, _ = csg.connected_components(g, directed=False)
    if ncomp != 1:
        raise MeshError(f"{name}: the domain has {ncomp} disconnected pieces")
    out = dataclasses.replace(tri, points=p, triangles=t,
                              point_data=_check_data(tri.point_data, p.shape[0], "point", "vertex", name),
                              cell_data=_check_data(tri.cell_data, t.shape[0], "cell", "triangle", name))
    if out.edges.shape[0] == 0:
        b = uniq[counts == 1]
        out.edges, out.edge_tags = b, np.ones(len(b), dtype=np.int32)
        out.edge_names = out.edge_names or {"boundary": 1}
    return out


def _check_data(data: dict, n: int, kind: str, item: str, name: str) -> dict:
    """Validate per-vertex/per-triangle arrays: numeric, first axis of length n, finite."""
    out = {}
    for key, arr in (data or {}).items():
        a = np.asarray(arr)
        if a.dtype.kind not in "biuf":
            raise MeshError(f"{name}: {kind} data {key!r} is not numeric (dtype {a.dtype})")
        if a.ndim == 0 or a.shape[0] != n:
            raise MeshError(f"{name}: {kind} data {key!r} has shape {a.shape}, expected {n} rows (one per {item})")
        if a.dtype.kind == "f":
            bad = ~np.isfinite(a.reshape(n, -1)).all(axis=1)
            if bad.any():
                raise MeshError(f"{name}: {kind} data {key!r} is not finite at {item} {int(np.flatnonzero(bad)[0])}")
        out[str(key)] = a
    return out


def triangulation_info(tri: Triangulation) -> dict:
    """A JSON-ready summary of a triangulation (for run summaries and error reports).

    Returns:
        dict with ``vertices``, ``triangles``, ``boundary_edges``, ``edge_tags`` (name → number of
        edges), ``bounding_box`` ([[x_min, y_min], [x_max, y_max]]), ``area`` (sum of the triangle
        areas), ``min_edge``/``max_edge`` (edge lengths), ``min_angle_deg`` (smallest interior angle
        of any triangle, degrees), ``point_data``/``cell_data`` (names → shapes).
    """
    p, t = np.asarray(tri.points, dtype=float), np.asarray(tri.triangles, dtype=np.int64)
    info = {"vertices": int(p.shape[0]), "triangles": int(t.shape[0]),
            "boundary_edges": int(len(tri.edges) or (len(boundary_edges(t)) if len(t) else 0)),
            "edge_tags": {str(n): int(np.sum(np.asarray(tri.edge_tags) == v)) for n, v in tri.edge_names.items()},
            "point_data": {str(k): list(np.shape(v)) for k, v in tri.point_data.items()},
            "cell_data": {str(k): list(np.shape(v)) for k, v in tri.cell_data.items()}}
    if len(t) == 0:
        return info
    d1, d2 = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
    e = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)
    lengths = np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1)
    # interior angles from the three edge vectors of every triangle
    a = p[t[:, [1, 2, 0]]] - p[t]          # edge k: vertex k -> k+1
    b = p[t[:, [2, 0, 1]]] - p[t]          # edge k: vertex k -> k+2
    cosang = np.einsum("ijk,ijk->ij", a, b) / (np.linalg.norm(a, axis=2) * np.linalg.norm(b, axis=2))
    info.update({
        "bounding_box": [p.min(axis=0).tolist(), p.max(axis=0).tolist()],
        "area": float(0.5 * np.sum(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]))),
        "min_edge": float(lengths.min()), "max_edge": float(lengths.max()),
        "min_angle_deg": float(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))).min()),
    })
    return info


# ============================================================================ 2D generators
def _tag_rectangle_edges(p: np.ndarray, edges: np.ndarray, length: float, width: float) -> np.ndarray:
    mid = 0.5 * (p[edges[:, 0]] + p[edges[:, 1]])
    tol = 1e-9 * max(length, width)
    tags = np.zeros(len(edges), dtype=np.int32)
    tags[np.abs(mid[:, 1]) < tol] = RECTANGLE_EDGES["y0"]
    tags[np.abs(mid[:, 0] - length) < tol] = RECTANGLE_EDGES["x1"]
    tags[np.abs(mid[:, 1] - width) < tol] = RECTANGLE_EDGES["y1"]
    tags[np.abs(mid[:, 0]) < tol] = RECTANGLE_EDGES["x0"]
    if np.any(tags == 0):
        raise MeshError("rectangle: a boundary edge lies on no side of the rectangle")
    return tags


def rectangle_triangulation(length: float, width: float = 1.0, size: float = 0.1, kind: str = "structured",
                            y_levels: Sequence[float] | None = None, x_levels: Sequence[float] | None = None,
                            size_field: Callable[[float, float], float] | None = None,
                            comm=None) -> Triangulation:
    """Triangulation of the ribbon rectangle [0, length]×[0, width] (on rank 0).

    Args:
        length, width: the sides (the paper's ribbon: length ℓ, width 1).
        size: target edge length.
        kind: ``"structured"`` — a grid of ⌈length/size⌉×⌈width/size⌉ rectangles, each cut along
            alternating diagonals (no preferred direction; identical on every platform), or
            ``"gmsh"`` — an unstructured Delaunay mesh (frontal algorithm).
        y_levels, x_levels: structured only — explicit grid lines (grading), overriding ``size``.
        size_field: gmsh only — local target size as a function of (x, y) (grading).
    """
    comm = _comm(comm)
    if length <= 0 or width <= 0 or size <= 0:
        raise MeshError(f"rectangle: length, width and size must be positive (got {length}, {width}, {size})")
    if comm.rank != 0:
        return _empty()
    if kind == "structured":
        xs = np.asarray(x_levels if x_levels is not None else np.linspace(0, length, max(1, int(np.ceil(length / size - 1e-9))) + 1), dtype=float)
        ys = np.asarray(y_levels if y_levels is not None else np.linspace(0, width, max(1, int(np.ceil(width / size - 1e-9))) + 1), dtype=float)
        for name, lv, end in (("x_levels", xs, length), ("y_levels", ys, width)):
            if lv.ndim != 1 or len(lv) < 2 or np.any(np.diff(lv) <= 0) or abs(lv[0]) > 1e-12 or abs(lv[-1] - end) > 1e-12 * end:
                raise MeshError(f"rectangle: {name} must increase strictly from 0 to {end}")
        nx, ny = len(xs) - 1, len(ys) - 1
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        p = np.column_stack([X.ravel(), Y.ravel()])
        idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        alt = ((I + J) % 2 == 0).ravel()
        t1 = np.where(alt[:, None], np.column_stack([a, b, c]), np.column_stack([a, b, d]))
        t2 = np.where(alt[:, None], np.column_stack([a, c, d]), np.column_stack([b, c, d]))
        t = np.concatenate([t1, t2])
    elif kind == "gmsh":
        p, t = _gmsh_surface("rectangle", lambda occ: occ.addRectangle(0, 0, 0, length, width), size, size_field)
    else:
        raise MeshError(f"rectangle: unknown kind {kind!r} (structured | gmsh)")
    tri = check_triangulation(Triangulation(p, t), "rectangle")
    tri.edge_tags = _tag_rectangle_edges(tri.points, tri.edges, length, width)
    tri.edge_names = dict(RECTANGLE_EDGES)
    return tri


def graded_levels(length: float, size: float, edge_size: float, grading_length: float) -> np.ndarray:
    """Grid lines on [0, length] refined toward both ends (for the free-edge layers of thin sheets).

    The local spacing grows linearly with the distance d to the nearer end, from ``edge_size`` at
    d = 0 to ``size`` at d ≥ ``grading_length``; the lines are symmetric about length/2, which is
    always a line (an even number of intervals). ``edge_size >= size`` gives the uniform levels
    with ⌈length/size⌉ (rounded up to even) intervals.
    """
    if not (length > 0 and size > 0 and edge_size > 0 and grading_length >= 0):
        raise MeshError(f"graded_levels: positive length/sizes and grading_length >= 0 needed "
                        f"(got {length}, {size}, {edge_size}, {grading_length})")
    half = 0.5 * length
    if edge_size >= size:
        n = max(1, int(np.ceil(half / size - 1e-9)))
        lv = np.linspace(0.0, half, n + 1)
    else:
        lv = [0.0]
        while lv[-1] < half - 1e-12:
            d = lv[-1]
            lv.append(d + min(size, edge_size + (size - edge_size) * min(d / grading_length, 1.0) if grading_length > 0 else size))
        lv = np.asarray(lv)
        # scale to end exactly at half (drop a last sliver shorter than half a spacing first)
        if len(lv) > 2 and (lv[-1] - half) > 0.5 * (lv[-1] - lv[-2]):
            lv = lv[:-1]
        lv = lv * (half / lv[-1])
    return np.concatenate([lv, length - lv[-2::-1]])


def disk_triangulation(radius: float = 1.0, size: float = 0.1,
                       size_field: Callable[[float, float], float] | None = None, comm=None,
                       symmetry: int = 0) -> Triangulation:
    """Unstructured gmsh triangulation of the disk of the given radius centred at the origin (rank 0).

    ``symmetry = n >= 2``: the triangulation is invariant under the dihedral group D_n (the rotations
    by 2π/n and the reflections in the lines at angles kπ/n): the sector 0 ≤ θ ≤ π/n is meshed and
    reflected and rotated into the disk (:func:`dihedral_copies`).
    """
    comm = _comm(comm)
    if radius <= 0 or size <= 0:
        raise MeshError(f"disk: radius and size must be positive (got {radius}, {size})")
    if comm.rank != 0:
        return _empty()
    if symmetry:
        p, t = _gmsh_surface("disk", lambda occ: _sector(occ, radius, 0.0, symmetry), size, size_field)
        p, t = dihedral_copies(p, t, symmetry)
    else:
        p, t = _gmsh_surface("disk", lambda occ: occ.addDisk(0, 0, 0, radius, radius), size, size_field)
    tri = check_triangulation(Triangulation(p, t), "disk")
    tri.edge_tags = np.full(len(tri.edges), DISK_EDGES["rim"], dtype=np.int32)
    tri.edge_names = dict(DISK_EDGES)
    return tri


def annulus_triangulation(outer: float = 1.0, inner: float = 0.5, size: float = 0.1,
                          size_field: Callable[[float, float], float] | None = None, comm=None,
                          symmetry: int = 0) -> Triangulation:
    """Unstructured gmsh triangulation of the annulus inner ≤ |x| ≤ outer centred at the origin (rank 0).

    Boundary edges are tagged :data:`ANNULUS_EDGES`: ``rim`` (outer circle) and ``hole`` (inner circle).
    Both circles are inscribed polygons (vertices on the circles), so the area is below
    π(outer² − inner²) by about π s_o²/6 at the rim and above it by π s_i²/6 at the hole (s: edge length).

    Args:
        outer, inner: the radii (0 < inner < outer).
        size: target edge length (the largest size where ``size_field`` is given).
        size_field: local target size as a function of (x, y) (grading, e.g. toward the hole).
        symmetry: n >= 2 for a D_n-invariant triangulation (as in :func:`disk_triangulation`), 0: none.
    """
    comm = _comm(comm)
    if not (inner > 0 and outer > inner and size > 0):
        raise MeshError(f"annulus: need 0 < inner < outer and size > 0 (got outer={outer}, inner={inner}, size={size})")
    if comm.rank != 0:
        return _empty()

    def add(occ):
        occ.cut([(2, occ.addDisk(0, 0, 0, outer, outer))], [(2, occ.addDisk(0, 0, 0, inner, inner))])

    if symmetry:
        p, t = _gmsh_surface("annulus", lambda occ: _sector(occ, outer, inner, symmetry), size, size_field)
        p, t = dihedral_copies(p, t, symmetry)
    else:
        p, t = _gmsh_surface("annulus", add, size, size_field)
    tri = check_triangulation(Triangulation(p, t), "annulus")
    radii = np.linalg.norm(tri.points, axis=1)
    rho = 0.5 * (radii[tri.edges[:, 0]] + radii[tri.edges[:, 1]])
    on_rim, on_hole = np.abs(rho - outer) <= 1e-6 * outer, np.abs(rho - inner) <= 1e-6 * outer
    if not np.all(on_rim | on_hole):
        raise MeshError("annulus: a boundary edge lies on neither circle")
    tri.edge_tags = np.where(on_rim, ANNULUS_EDGES["rim"], ANNULUS_EDGES["hole"]).astype(np.int32)
    tri.edge_names = dict(ANNULUS_EDGES)
    return tri


def _sector(occ, outer: float, inner: float, n: int) -> None:
    """The sector 0 ≤ θ ≤ π/n of the disk (inner = 0) or annulus, as one OCC surface."""
    if n < 2:
        raise MeshError(f"symmetry: n must be at least 2 (got {n})")
    phi, R = math.pi / n, 2.0 * outer  # the wedge's far edge lies at 2R cos(φ/2) > R for φ ≤ π/2
    pts = [occ.addPoint(0, 0, 0), occ.addPoint(R, 0, 0), occ.addPoint(R * math.cos(phi), R * math.sin(phi), 0)]
    wedge = occ.addPlaneSurface([occ.addCurveLoop([occ.addLine(pts[0], pts[1]), occ.addLine(pts[1], pts[2]),
                                                   occ.addLine(pts[2], pts[0])])])
    disk = [(2, occ.addDisk(0, 0, 0, outer, outer))]
    if inner > 0:
        disk, _ = occ.cut(disk, [(2, occ.addDisk(0, 0, 0, inner, inner))])
    occ.intersect(disk, [(2, wedge)])


def dihedral_copies(points: np.ndarray, triangles: np.ndarray, n: int, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """The D_n-invariant triangulation made from one of the sector 0 ≤ θ ≤ π/n: the sector and its
    mirror image in the x axis, rotated by 2πk/n (k < n); vertices that coincide on the seams (to
    ``tol`` times the extent) are merged. Orientation is kept counter-clockwise."""
    p, t = np.asarray(points, float), np.asarray(triangles, np.int64)
    halves = [(p, t), (p * np.array([1.0, -1.0]), t[:, ::-1])]
    P, T, off = [], [], 0
    for k in range(n):
        c, s_ = math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)
        Rk = np.array([[c, -s_], [s_, c]])
        for q, u in halves:
            P.append(q @ Rk.T)
            T.append(u + off)
            off += len(q)
    P, T = np.vstack(P), np.vstack(T)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(P).query_pairs(tol * max(float(np.abs(P).max()), 1e-300), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(P), len(P)))
    _, label = connected_components(graph, directed=False)
    _, first = np.unique(label, return_index=True)
    return P[first], label[T]


#: cell types of a file that read_triangulation accepts besides triangles (boundary lines, points)
_LOWER_CELLS = ("line", "vertex")


def read_triangulation(path: str | Path, comm=None) -> Triangulation:
    """Read a 2D triangle mesh of S from any file meshio understands (.msh v2/v4, .vtu, .xdmf, ...).

    - Cells: linear triangles; line and vertex cells are allowed (gmsh writes them for physical
      curves and points); anything else (quads, second-order or 3D cells) is refused, so that a
      mixed mesh is never silently cut down to its triangles.
    - Coordinates: z must vanish (S lies in the (x₁, x₂) plane). Vertices used by no triangle (gmsh
      geometry points) are dropped and the rest renumbered.
    - Edge tags: line cells with an integer cell data (``gmsh:physical`` preferred, else the first
      integer array) tag the boundary edges they cover; names come from gmsh's physical names
      (``field_data``) or are ``edge_<tag>``. Boundary edges no line covers get a new tag named
      ``untagged``. Without tagged lines all boundary edges are ``boundary`` (tag 1).
    - Data: ``point_data`` keeps every per-vertex array of the file (renumbered with the vertices);
      ``cell_data`` keeps, for every cell-data name, the values on the triangles (the triangle
      blocks concatenated in file order, the order of ``triangles``); values on lines/points are
      dropped. Float data must be finite.

    Raises:
        MeshError: naming the path and the problem (missing/empty/unreadable file, no or unsupported
            cells, a non-flat mesh, bad data, or any :func:`check_triangulation` failure).
    """
    comm = _comm(comm)
    if comm.rank != 0:
        return _empty()
    import meshio

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such mesh file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty")
    try:
        m = meshio.read(path)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - meshio raises many types (and sys.exit on some)
        raise MeshError(f"{path}: meshio cannot read it ({type(exc).__name__}: {exc})") from None
    types = [c.type for c in m.cells]
    tri_blocks = [k for k, c in enumerate(m.cells) if c.type == "triangle"]
    if not tri_blocks:
        raise MeshError(f"{path}: no triangle cells (found {types}); S must be a triangle mesh")
    other = sorted({ty for ty in types if ty != "triangle" and ty not in _LOWER_CELLS})
    if other:
        raise MeshError(f"{path}: unsupported cells {other} besides triangles; S must be a mesh of linear "
                        "triangles (line and vertex cells are allowed)")
    pts = np.asarray(m.points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise MeshError(f"{path}: points of shape {pts.shape}; expected 2D or 3D coordinates")
    if not np.all(np.isfinite(pts)):
        raise MeshError(f"{path}: vertex {int(np.argwhere(~np.isfinite(pts))[0, 0])} has a non-finite coordinate")
    if pts.shape[1] == 3:
        if np.max(np.abs(pts[:, 2])) > 1e-12 * max(1.0, np.max(np.abs(pts[:, :2]))):
            raise MeshError(f"{path}: the mesh is not flat (z ≠ 0); S must lie in the (x1, x2) plane")
        pts = pts[:, :2]
    t = np.concatenate([m.cells[k].data for k in tri_blocks]).astype(np.int64)
    pdata = {str(k): np.asarray(v) for k, v in m.point_data.items()}
    for k, v in pdata.items():
        if v.ndim == 0 or v.shape[0] != len(pts):
            raise MeshError(f"{path}: point data {k!r} has shape {v.shape} for {len(pts)} points")
    cdata = {str(k): np.concatenate([np.asarray(v[b]) for b in tri_blocks]) for k, v in m.cell_data.items()}
    lines, line_tags, names = _tagged_lines(m, path)
    # drop vertices used by no triangle (e.g. gmsh geometry points) with a renumbering
    used = np.unique(t)
    if len(used) != len(pts):
        new = -np.ones(len(pts), dtype=np.int64)
        new[used] = np.arange(len(used))
        pts, t = pts[used], new[t]
        pdata = {k: v[used] for k, v in pdata.items()}
        if len(lines):
            lines = new[lines]
            keep = np.all(lines >= 0, axis=1)  # lines through dropped vertices bound no triangle
            lines, line_tags = lines[keep], line_tags[keep]
    tri = check_triangulation(Triangulation(pts, t, point_data=pdata, cell_data=cdata), str(path))
    if len(lines):
        _tag_edges_from_lines(tri, lines, line_tags, names)
    return tri


def _tagged_lines(m, path: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Line cells of a meshio mesh with their integer tags (``gmsh:physical`` preferred), and names."""
    blocks = [k for k, c in enumerate(m.cells) if c.type == "line"]
    if not blocks:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int32), {}
    keys = [k for k in m.cell_data if all(np.asarray(m.cell_data[k][b]).dtype.kind in "iu" for b in blocks)]
    key = "gmsh:physical" if "gmsh:physical" in keys else (keys[0] if keys else None)
    if key is None:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int32), {}
    lines = np.concatenate([m.cells[b].data for b in blocks]).astype(np.int64)
    tags = np.concatenate([np.asarray(m.cell_data[key][b]).ravel() for b in blocks]).astype(np.int64)
    if np.any(tags <= 0):
        raise MeshError(f"{path}: line tags ({key}) must be positive integers (found {int(tags.min())})")
    names = {str(n): int(v[0]) for n, v in (m.field_data or {}).items() if len(v) > 1 and int(v[1]) == 1}
    return lines, tags.astype(np.int32), names


def _tag_edges_from_lines(tri: Triangulation, lines: np.ndarray, line_tags: np.ndarray, names: dict) -> None:
    """Tag ``tri``'s boundary edges from tagged line cells (in place); uncovered edges get ``untagged``."""
    b = np.sort(tri.edges, axis=1)
    lk = {tuple(e): int(v) for e, v in zip(np.sort(lines, axis=1), line_tags)}
    tags = np.array([lk.get(tuple(e), 0) for e in b], dtype=np.int32)
    found = sorted({int(v) for v in tags if v > 0})
    if not found:  # the lines are all interior: keep the automatic single boundary tag
        return
    by_tag = {v: n for n, v in names.items()}
    edge_names = {by_tag.get(v, f"edge_{v}"): v for v in found}
    if np.any(tags == 0):
        extra = max(found) + 1
        tags[tags == 0] = extra
        edge_names["untagged"] = extra
    tri.edges, tri.edge_tags, tri.edge_names = b, tags, edge_names


def _gmsh_begin() -> bool:
    """Initialise gmsh unless it already runs (a user's session); return True if we own it."""
    import gmsh

    if hasattr(gmsh, "isInitialized"):  # gmsh >= 4.9
        owner = not gmsh.isInitialized()
    else:  # gmsh 4.8: no query; ``initialize`` on a running gmsh is harmless, finalize it afterwards
        owner = True
    if owner:
        gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    return owner


class _gmsh_session:
    """Initialise gmsh for one build and finalise it afterwards (unless it was already running)."""

    def __enter__(self):
        self.owner = _gmsh_begin()
        return self

    def __exit__(self, *exc):
        import gmsh

        gmsh.model.remove()
        if self.owner:
            gmsh.finalize()
        return False


def _gmsh_surface(name: str, add: Callable, size: float, size_field) -> tuple[np.ndarray, np.ndarray]:
    """Mesh one planar OCC surface made by ``add(gmsh.model.occ)``: (points, triangles) on this rank."""
    import gmsh

    with _gmsh_session():
        gmsh.model.add(name)
        add(gmsh.model.occ)
        gmsh.model.occ.synchronize()
        _gmsh_sizes(size, size_field)
        gmsh.model.mesh.generate(2)
        return _gmsh_triangles()


def _gmsh_sizes(size: float, size_field) -> None:
    import gmsh

    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", 0.0 if size_field else size)
    gmsh.option.setNumber("Mesh.Algorithm", 6)  # frontal-Delaunay: well-shaped triangles
    if size_field is not None:
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        # gmsh 4.8 calls cb(dim, tag, x, y, z), later versions cb(dim, tag, x, y, z, lc)
        gmsh.model.mesh.setSizeCallback(lambda dim, tag, x, y, z, *lc: float(min(size, size_field(x, y))))


def _gmsh_triangles() -> tuple[np.ndarray, np.ndarray]:
    import gmsh

    tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = coords.reshape(-1, 3)
    order = np.argsort(tags)
    tags, coords = tags[order], coords[order]
    etypes, _, enodes = gmsh.model.mesh.getElements(2)
    t = np.concatenate([en for et, en in zip(etypes, enodes) if et == 2]).reshape(-1, 3)
    t = np.searchsorted(tags, t)
    used = np.unique(t)
    new = -np.ones(len(tags), dtype=np.int64)
    new[used] = np.arange(len(used))
    return coords[used, :2].copy(), new[t]


# ============================================================================ extrusion
def _below_mid(z: np.ndarray, k: int, mirror: bool = True) -> bool:
    """Whether layer k (between levels k and k+1) is split mirrored: it lies below x3 = 0 (a layer
    straddling 0 does not) and mirroring is on."""
    return mirror and bool(0.5 * (z[k] + z[k + 1]) < -1e-9 * (abs(z[0]) + abs(z[-1])))


def extrude(tri: Triangulation, levels: Sequence[float], mirror: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extrude a triangulation through the given x₃ levels into tetrahedra.

    Each prism (triangle × layer) is split into three tetrahedra. For conformity the split of each
    lateral quadrilateral must depend only on that quadrilateral: with the triangle's vertices
    sorted by global index a < b < c, the diagonal always runs from the lower-index vertex on one
    level to the higher-index vertex on the other. In layers below x₃ = 0 the roles of the two
    levels are swapped, so that the mesh is the mirror image of the upper half (exact x₃ → −x₃
    symmetry when the levels are symmetric and their number of layers even). ``mirror=False``
    splits every layer the same way (no symmetry; for comparisons).

    Returns:
        (points (N·(L+1), 3), tets (3·M·L, 4), cell layer index 1..L (3·M·L,)).
    """
    z = np.asarray(levels, dtype=float)
    n = tri.num_vertices
    pts = np.concatenate([np.column_stack([tri.points, np.full(n, zk)]) for zk in z])
    srt = np.sort(tri.triangles, axis=1)
    a, b, c = srt[:, 0], srt[:, 1], srt[:, 2]
    tets, layer = [], []
    for k in range(len(z) - 1):
        lo, hi = k * n, (k + 1) * n
        if _below_mid(z, k, mirror):
            lo, hi = hi, lo  # mirrored split below the mid-plane
        A, B, C, A2, B2, C2 = a + lo, b + lo, c + lo, a + hi, b + hi, c + hi
        tets += [np.column_stack([A, B, C, C2]), np.column_stack([A, B, B2, C2]), np.column_stack([A, A2, B2, C2])]
        layer += [np.full(3 * len(a), k + 1, dtype=np.int32)]
    t = np.concatenate([np.concatenate(tets[3 * k:3 * k + 3]) for k in range(len(z) - 1)])
    return pts, t, np.concatenate(layer)


def thickness_levels(layers: int, h: float = 1.0, levels: Sequence[float] | None = None) -> np.ndarray:
    """x₃ levels of a slab: ``layers`` uniform layers on [−h, h], or the given levels (scaled by h)."""
    if levels is not None:
        z = np.asarray(levels, dtype=float)
        if z.ndim != 1 or len(z) < 2 or np.any(np.diff(z) <= 0) or abs(z[0] + 1) > 1e-12 or abs(z[-1] - 1) > 1e-12:
            raise MeshError("slab: levels must increase strictly from -1 to 1 (they are scaled by h)")
        return h * z
    if int(layers) != layers or layers < 1:
        raise MeshError(f"slab: layers must be a positive integer (got {layers})")
    return np.linspace(-h, h, int(layers) + 1)


def slab_arrays(tri: Triangulation, layers: int = 2, h: float = 1.0, levels: Sequence[float] | None = None,
                mirror: bool = True):
    """Tetrahedra and tagged boundary/mid-surface triangles of the extruded slab (numpy, rank 0).

    Returns:
        dict with ``points``, ``tets``, ``cell_tags`` (layer), ``facets`` (K, 3), ``facet_tags`` (K,),
        ``names`` (tag name → value).
    """
    if h <= 0:
        raise MeshError(f"slab: the half-thickness h must be positive (got {h})")
    z = thickness_levels(layers, h, levels)
    L = len(z) - 1
    n = tri.num_vertices
    pts, tets, layer = extrude(tri, z, mirror)
    facets, ftags = [], []
    t = tri.triangles
    facets += [t + 0 * n, t + L * n]
    ftags += [np.full(len(t), TAGS["bottom"]), np.full(len(t), TAGS["top"])]
    names = dict(TAGS)
    mid = np.argwhere(np.abs(z) <= 1e-12 * h).ravel()
    if len(mid) == 1:
        facets.append(t + int(mid[0]) * n)
        ftags.append(np.full(len(t), TAGS["mid"]))
    else:
        names.pop("mid")
    # lateral faces: each boundary edge × layer = a quad cut by the same diagonal rule as extrude()
    e = np.sort(tri.edges, axis=1)
    for k in range(L):
        lo, hi = k * n, (k + 1) * n
        if _below_mid(z, k, mirror):
            lo, hi = hi, lo
        i, j = e[:, 0], e[:, 1]
        facets += [np.column_stack([i + lo, j + lo, j + hi]), np.column_stack([i + lo, i + hi, j + hi])]
        sub = 10 + np.asarray(tri.edge_tags, dtype=np.int32)
        ftags += [sub, sub]
    for nm, v in tri.edge_names.items():
        names[f"lateral_{nm}"] = 10 + int(v)
    return {"points": pts, "tets": tets, "cell_tags": layer, "facets": np.concatenate(facets),
            "facet_tags": np.concatenate(ftags).astype(np.int32), "names": names, "levels": z}


# ============================================================================ to dolfinx
@dataclasses.dataclass
class MeshData:
    """A distributed dolfinx mesh with its tags.

    Attributes:
        mesh: the dolfinx mesh.
        cell_tags, facet_tags: dolfinx MeshTags.
        names: tag name → integer value (``facet_tags.find(names["top"])``).
        h: the half-thickness the x₃ coordinates were built with (1 for a scaled slab; None in 2D).
        levels: the x₃ levels (3D).
        tri: the 2D triangulation of S (rank 0 only; empty elsewhere).
    """

    mesh: object
    cell_tags: object
    facet_tags: object
    names: dict
    h: float | None = None
    levels: np.ndarray | None = None
    tri: Triangulation | None = None

    def facets(self, name: str) -> np.ndarray:
        """Local indices of the facets tagged ``name``; ``lateral`` = every ``lateral_*`` part."""
        if name == "lateral":
            vals = [v for k, v in self.names.items() if k.startswith("lateral_")]
            return np.unique(np.concatenate([self.facet_tags.find(v) for v in vals])) if vals else np.zeros(0, np.int32)
        if name not in self.names:
            raise KeyError(f"no facet tag {name!r}; available: {sorted(self.names)}")
        return self.facet_tags.find(self.names[name])


def _to_dolfinx(comm, pts, cells, cell_tags, facets, facet_tags, gdim: int):
    """Put arrays into a gmsh discrete model on rank 0 and distribute with compat.gmsh_model_to_mesh."""
    import gmsh

    from nemablend import compat

    tdim = cells.shape[1] - 1
    owner = False
    if comm.rank == 0:
        owner = _gmsh_begin()
        gmsh.model.add("nemablend-discrete")
        P = np.zeros((len(pts), 3))
        P[:, : pts.shape[1]] = pts
        node_tags = np.arange(1, len(P) + 1)
        cell_type, facet_type = (4, 2) if tdim == 3 else (2, 1)  # gmsh: tet / triangle / line
        vol = gmsh.model.addDiscreteEntity(tdim)
        gmsh.model.mesh.addNodes(tdim, vol, node_tags, P.ravel())
        etag = 1
        for val in np.unique(cell_tags):
            ent = vol if val == np.unique(cell_tags)[0] else gmsh.model.addDiscreteEntity(tdim)
            sel = cells[cell_tags == val]
            gmsh.model.mesh.addElementsByType(ent, cell_type, np.arange(etag, etag + len(sel)), (sel + 1).ravel())
            etag += len(sel)
            gmsh.model.addPhysicalGroup(tdim, [ent], int(val))
        for val in np.unique(facet_tags):
            ent = gmsh.model.addDiscreteEntity(tdim - 1)
            sel = facets[facet_tags == val]
            gmsh.model.mesh.addElementsByType(ent, facet_type, np.arange(etag, etag + len(sel)), (sel + 1).ravel())
            etag += len(sel)
            gmsh.model.addPhysicalGroup(tdim - 1, [ent], int(val))
    try:
        msh, ct, ft = compat.gmsh_model_to_mesh(gmsh.model if comm.rank == 0 else None, comm, rank=0, gdim=gdim)
    finally:
        if comm.rank == 0:
            gmsh.model.remove()
            if owner:
                gmsh.finalize()
    return msh, ct, ft


def mesh_2d(tri: Triangulation, comm=None, gdim: int = 2) -> MeshData:
    """The 2D dolfinx triangle mesh of S (built on rank 0, distributed), edges tagged as in ``tri``."""
    comm = _comm(comm)
    if comm.rank == 0:
        tri = check_triangulation(tri)
        e, et = np.asarray(tri.edges, dtype=np.int64), np.asarray(tri.edge_tags, dtype=np.int32)
        args = (tri.points, tri.triangles, np.ones(tri.num_triangles, dtype=np.int32), e, et)
        names = dict(tri.edge_names)
    else:
        args = (np.zeros((0, 2)), np.zeros((0, 3), np.int64), np.zeros(0, np.int32), np.zeros((0, 2), np.int64), np.zeros(0, np.int32))
        names = None
    names = comm.bcast(names, root=0)
    msh, ct, ft = _to_dolfinx(comm, *args, gdim=gdim)
    return MeshData(msh, ct, ft, names, None, None, tri if comm.rank == 0 else _empty())


def slab_3d(tri: Triangulation, layers: int = 2, h: float = 1.0, levels: Sequence[float] | None = None,
            comm=None, mirror: bool = True) -> MeshData:
    """The slab S×[−h, h] as a distributed tetrahedral mesh (built on rank 0).

    Args:
        tri: the triangulation of S (rank 0; see :func:`rectangle_triangulation` & co).
        layers: number of layers through the thickness (even: exactly mirror-symmetric, has ``mid``).
        h: half-thickness of the mesh coordinates; the default 1 is the scaled slab ζ = x₃/h used by
            ``solver.slab3d`` (which keeps the physical h a ``fem.Constant``).
        levels: optional x₃/h levels in [−1, 1] (grading through the thickness), overriding ``layers``.
        mirror: split the layers below x₃ = 0 as the mirror image of those above (default).
    """
    comm = _comm(comm)
    if h <= 0:
        raise MeshError(f"slab: the half-thickness h must be positive (got {h})")
    thickness_levels(layers, h, levels)  # validate on every rank (same error everywhere)
    if comm.rank == 0:
        tri = check_triangulation(tri)
        a = slab_arrays(tri, layers, h, levels, mirror)
        args = (a["points"], a["tets"], a["cell_tags"], a["facets"], a["facet_tags"])
        meta = (a["names"], a["levels"])
    else:
        args = (np.zeros((0, 3)), np.zeros((0, 4), np.int64), np.zeros(0, np.int32), np.zeros((0, 3), np.int64), np.zeros(0, np.int32))
        meta = None
    names, z = comm.bcast(meta, root=0)
    msh, ct, ft = _to_dolfinx(comm, *args, gdim=3)
    return MeshData(msh, ct, ft, names, h, z, tri if comm.rank == 0 else _empty())


# ============================================================================ conveniences
def rectangle_2d(length: float, width: float = 1.0, size: float = 0.1, kind: str = "structured", comm=None,
                 **kw) -> MeshData:
    """2D triangle mesh of [0, length]×[0, width]; edge tags :data:`RECTANGLE_EDGES`."""
    return mesh_2d(rectangle_triangulation(length, width, size, kind, comm=comm, **kw), comm)


def disk_2d(radius: float = 1.0, size: float = 0.1, comm=None, **kw) -> MeshData:
    """2D triangle mesh of the disk of the given radius; edge tag ``rim``."""
    return mesh_2d(disk_triangulation(radius, size, comm=comm, **kw), comm)


def annulus_2d(outer: float = 1.0, inner: float = 0.5, size: float = 0.1, comm=None, **kw) -> MeshData:
    """2D triangle mesh of the annulus inner ≤ |x| ≤ outer; edge tags :data:`ANNULUS_EDGES`."""
    return mesh_2d(annulus_triangulation(outer, inner, size, comm=comm, **kw), comm)


def ribbon_slab(length: float, width: float = 1.0, size: float = 0.1, layers: int = 2, h: float = 1.0,
                kind: str = "structured", comm=None, mirror: bool = True, **kw) -> MeshData:
    """The extruded ribbon [0, length]×[0, width]×[−h, h] (h = 1: scaled thickness coordinate)."""
    return slab_3d(rectangle_triangulation(length, width, size, kind, comm=comm, **kw), layers, h, comm=comm,
                   mirror=mirror)


def disk_slab(radius: float = 1.0, size: float = 0.1, layers: int = 2, h: float = 1.0, comm=None, **kw) -> MeshData:
    """The extruded disk of the given radius (h = 1: scaled thickness coordinate)."""
    return slab_3d(disk_triangulation(radius, size, comm=comm, **kw), layers, h, comm=comm)
