"""Meshes of S and of the slab S×[−h, h]: measures against exact values, conformity, symmetry, errors.

References are exact geometry: |S×[−h, h]| = 2h|S|, top/bottom/mid areas |S|, lateral area 2h|∂S|
(for a polygonal S these hold to round-off, so the tolerances are 1e-12 relative).
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl

from nemablend import meshes
from nemablend.meshes import MeshError, Triangulation
from nemablend import compat
from nemablend.solver.mpiutils import assemble_scalar


def _measure(md, form_of_one):
    import dolfinx.fem

    one = dolfinx.fem.Constant(md.mesh, np.float64(1.0))
    return assemble_scalar(compat.form(one * form_of_one), md.mesh.comm)


@pytest.mark.mpi
@pytest.mark.parametrize("layers", [1, 2, 3])
def test_ribbon_slab_measures(layers):
    L, W, h = 2.5, 1.0, 0.05
    md = meshes.ribbon_slab(L, W, size=0.3, layers=layers, h=h)
    ds = ufl.Measure("ds", domain=md.mesh, subdomain_data=md.facet_tags)
    dS = ufl.Measure("dS", domain=md.mesh, subdomain_data=md.facet_tags)
    assert abs(_measure(md, ufl.dx(domain=md.mesh)) - 2 * h * L * W) < 1e-12
    for name in ("top", "bottom"):
        assert abs(_measure(md, ds(md.names[name])) - L * W) < 1e-12
    lat = sum(_measure(md, ds(v)) for k, v in md.names.items() if k.startswith("lateral_"))
    assert abs(lat - 2 * h * 2 * (L + W)) < 1e-12
    assert abs(_measure(md, ds(md.names["lateral_x0"])) - 2 * h * W) < 1e-12
    assert abs(_measure(md, ds(md.names["lateral_y1"])) - 2 * h * L) < 1e-12
    if layers % 2 == 0:
        assert abs(_measure(md, dS(md.names["mid"])) - L * W) < 1e-12
    else:
        assert "mid" not in md.names  # no facets on x3 = 0 for an odd number of layers
    ncells = md.mesh.topology.index_map(3).size_global
    assert ncells == 3 * layers * 2 * 9 * 4  # ceil(2.5/0.3)=9 by ceil(1/0.3)=4 rectangles, 2 triangles, 3 tets per prism


@pytest.mark.mpi
def test_disk_slab_and_2d_meshes():
    md = meshes.disk_slab(1.0, size=0.25, layers=2, h=0.1)
    tri = md.tri
    area = None
    if md.mesh.comm.rank == 0:  # exact area of the polygonal disk mesh
        p, t = tri.points, tri.triangles
        d1, d2 = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
        area = 0.5 * np.sum(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    area = md.mesh.comm.bcast(area, root=0)
    assert 0.97 * np.pi < area < np.pi  # inscribed polygon
    assert abs(_measure(md, ufl.dx(domain=md.mesh)) - 0.2 * area) < 1e-12
    m2 = meshes.rectangle_2d(3.0, 1.0, size=0.5)
    assert m2.mesh.geometry.dim == 2 and m2.mesh.topology.dim == 2
    assert abs(_measure(m2, ufl.dx(domain=m2.mesh)) - 3.0) < 1e-12
    ds = ufl.Measure("ds", domain=m2.mesh, subdomain_data=m2.facet_tags)
    assert abs(_measure(m2, ds(meshes.RECTANGLE_EDGES["y1"])) - 3.0) < 1e-12
    assert abs(_measure(m2, ds(meshes.RECTANGLE_EDGES["x0"])) - 1.0) < 1e-12
    mg = meshes.rectangle_2d(3.0, 1.0, size=0.3, kind="gmsh", size_field=lambda x, y: 0.05 + 0.3 * y)
    assert abs(_measure(mg, ufl.dx(domain=mg.mesh)) - 3.0) < 1e-12
    assert mg.mesh.topology.index_map(2).size_global > 2 * 3.0 / 0.3 ** 2  # grading refined it


def test_extrusion_is_conforming_and_mirror_symmetric():
    tri = meshes.rectangle_triangulation(1.3, 1.0, size=0.2, kind="gmsh")
    a = meshes.slab_arrays(tri, layers=4, h=1.0)
    pts, tets = a["points"], a["tets"]
    faces = np.sort(np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]], tets[:, [1, 2, 3]]]), axis=1)
    uniq, counts = np.unique(faces, axis=0, return_counts=True)
    assert counts.max() == 2  # conforming: no face is split differently by its two neighbours
    boundary = {tuple(f) for f in uniq[counts == 1]}
    tagged = {tuple(f) for f, v in zip(np.sort(a["facets"], axis=1), a["facet_tags"]) if v != meshes.TAGS["mid"]}
    assert boundary == tagged  # every boundary face is tagged top/bottom/lateral, nothing else is
    vol = np.abs(np.einsum("ij,ij->i", np.cross(pts[tets[:, 1]] - pts[tets[:, 0]], pts[tets[:, 2]] - pts[tets[:, 0]]),
                           pts[tets[:, 3]] - pts[tets[:, 0]])) / 6
    assert vol.min() > 0 and abs(vol.sum() - 2 * 1.3) < 1e-12
    # mirror x3 -> -x3 maps the mesh onto itself (vertex k on level j <-> level L-j)
    n, L = tri.num_vertices, 4
    mirror = (L - np.arange(len(pts)) // n) * n + np.arange(len(pts)) % n
    assert np.allclose(pts[mirror, 2], -pts[:, 2]) and np.allclose(pts[mirror, :2], pts[:, :2])
    assert {tuple(t) for t in np.sort(mirror[tets], axis=1)} == {tuple(t) for t in np.sort(tets, axis=1)}


def test_read_user_mesh(tmp_path):
    import meshio

    tri = meshes.rectangle_triangulation(2.0, 1.0, size=0.25)
    pts3 = np.column_stack([tri.points, np.zeros(tri.num_vertices)])
    extra = np.vstack([pts3, [[5.0, 5.0, 0.0]]])  # an unused vertex (as gmsh writes geometry points)
    f = tmp_path / "s.vtu"
    meshio.write(f, meshio.Mesh(extra, [("triangle", tri.triangles)]))
    rt = meshes.read_triangulation(f)
    assert rt.num_triangles == tri.num_triangles and rt.num_vertices == tri.num_vertices
    a = meshes.slab_arrays(rt, layers=2, h=0.5)
    assert a["tets"].shape[0] == 3 * 2 * tri.num_triangles
    bent = pts3.copy()
    bent[0, 2] = 0.1
    meshio.write(tmp_path / "bent.vtu", meshio.Mesh(bent, [("triangle", tri.triangles)]))
    with pytest.raises(MeshError, match="not flat"):
        meshes.read_triangulation(tmp_path / "bent.vtu")
    meshio.write(tmp_path / "lines.vtu", meshio.Mesh(pts3, [("line", np.array([[0, 1]]))]))
    with pytest.raises(MeshError, match="no triangle"):
        meshes.read_triangulation(tmp_path / "lines.vtu")
    with pytest.raises(MeshError, match="no such"):
        meshes.read_triangulation(tmp_path / "missing.msh")


@pytest.mark.parametrize("points,triangles,match", [
    ([[0, 0], [1, 0], [2, 0]], [[0, 1, 2]], "degenerate"),
    ([[0, 0], [1, 0], [0, 1], [np.nan, 1]], [[0, 1, 2]], "non-finite"),
    ([[0, 0], [1, 0], [0, 1], [3, 3]], [[0, 1, 2]], "belong to no triangle"),
    ([[0, 0], [1, 0], [0, 1], [1, 1], [-1, -1]], [[0, 1, 2], [1, 3, 2], [0, 1, 3], [0, 4, 1]], "non-manifold"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 1]], "repeats a vertex"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 5]], "out of range"),
    ([[0, 0], [1, 0], [0, 1], [5, 5], [6, 5], [5, 6]], [[0, 1, 2], [3, 4, 5]], "disconnected"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2], [0, 2, 1]], "duplicate"),
])
def test_broken_meshes_are_named(points, triangles, match):
    with pytest.raises(MeshError, match=match):
        meshes.check_triangulation(Triangulation(np.array(points, float), np.array(triangles)))


def test_bad_parameters():
    tri = meshes.rectangle_triangulation(1.0, 1.0, 0.5)
    with pytest.raises(MeshError, match="half-thickness"):
        meshes.slab_arrays(tri, layers=2, h=0.0)
    with pytest.raises(MeshError, match="positive integer"):
        meshes.slab_arrays(tri, layers=0)
    with pytest.raises(MeshError, match="levels"):
        meshes.slab_arrays(tri, levels=[-1, 0.5, 0.2, 1])
    with pytest.raises(MeshError, match="positive"):
        meshes.rectangle_triangulation(1.0, -1.0, 0.1)
    graded = meshes.rectangle_triangulation(1.0, 1.0, y_levels=[0, 0.1, 0.3, 1.0], x_levels=[0, 0.5, 1])
    assert graded.num_triangles == 2 * 2 * 3
    with pytest.raises(MeshError, match="y_levels"):
        meshes.rectangle_triangulation(1.0, 1.0, y_levels=[0, 0.5, 0.9])


@pytest.mark.parametrize("n, inner", [(2, 0.05), (3, 0.05), (5, 0.0)])
def test_dihedral_meshes_are_invariant(n, inner):
    """``symmetry = n``: the vertex set maps onto itself under the rotation by 2π/n and the reflection
    in the x axis (to round-off), every triangle is counter-clockwise and the area is that of a
    domain whose circles are inscribed polygons (within π size²/6 per circle, the annulus
    docstring's bound) — so the copies neither overlap nor leave gaps; both circles are tagged."""
    from scipy.spatial import cKDTree

    size = 0.25
    tri = (meshes.annulus_triangulation(1.0, inner, size, symmetry=n) if inner
           else meshes.disk_triangulation(1.0, size, symmetry=n))
    p, t = tri.points, tri.triangles
    c, s = np.cos(2 * np.pi / n), np.sin(2 * np.pi / n)
    tree = cKDTree(p)
    assert tree.query(p @ np.array([[c, -s], [s, c]]).T)[0].max() < 1e-12
    assert tree.query(p * np.array([1.0, -1.0]))[0].max() < 1e-12
    d1, d2 = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
    signed = 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    assert signed.min() > 0
    exact = np.pi * (1.0 - inner ** 2)
    assert abs(signed.sum() - exact) < np.pi * size ** 2 / 6 * (2 if inner else 1)
    radii = np.linalg.norm(p[tri.edges].mean(axis=1), axis=1)
    names = {v: k for k, v in tri.edge_names.items()}
    assert {names[int(g)] for g in tri.edge_tags} == ({"rim", "hole"} if inner else {"rim"})
    assert np.all(radii[tri.edge_tags == tri.edge_names["rim"]] > 0.9)
