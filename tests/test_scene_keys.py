"""Scene keys of the mesh and the discretisation: graded meshes (``domain.edge_size``, ``domain.grading_length``)
and the penalty incompressibility baseline of the slab (``discretisation.incompressibility``). The mesh
follows the grading rule, the keys are validated first, and grading buys accuracy where a thin sheet
needs it (its free edges).

The rule: the element size grows linearly from ``edge_size`` at the free edges (and a defect's hole) to
``size`` at the distance ``grading_length``. Structured ribbons and rectangles get graded grid lines,
gmsh meshes a size field. The solve test checks the purpose of grading against another discretisation:
the free edges of a sheet at h = 0.01 relax over a layer ~√(hR) ≈ 0.14 wide, so refining only there must
bring the energy most of the way from a coarse uniform mesh to a fine one.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from nemablend.solver import scene as scn  # noqa: E402


def _scene(**domain):
    return scn.load("ribbon-segment", [f"domain.{k}={v}" for k, v in domain.items()] + ["domain.length=1.0"])


def test_structured_grading_follows_the_rule():
    """Grid lines of a graded ribbon segment: spacing edge_size at both edges (to the rescaling of
    ``graded_levels``, which stretches the lines to end exactly at L/2: < 15 % here), growing by at most
    (size − edge)/grading_length per unit length, never above size; the mid-line x = L/2 (the support's)
    is a line, and the graded mesh has fewer lines than a uniform one at the edge size."""
    from nemablend.solver import run

    sc = scn.validate(_scene(size=0.125, edge_size=0.025, grading_length=0.2))
    kw = run.grading(sc, 0.125)
    for lv, length in ((kw["x_levels"], 1.0), (kw["y_levels"], 1.0)):
        dx = np.diff(lv)
        assert dx[0] == pytest.approx(0.025, rel=0.15) and dx[-1] == pytest.approx(0.025, rel=0.15)
        assert dx.max() <= 0.125 * 1.15
        assert np.any(np.isclose(lv, length / 2))
        assert len(dx) < length / 0.025
    assert run.grading(scn.validate(_scene(size=0.125)), 0.125) == {}


def test_disk_size_field_grades_rim_and_hole():
    """The cone's disk (hole 0.05) with edge_size 0.02: boundary edges on the rim and on the hole are
    ~0.02 (gmsh follows the size field to within its own ±40 %), interior edges at mid-radius ~size."""
    from mpi4py import MPI

    from nemablend.solver import run

    sc = scn.validate(scn.load("cone", ["domain.size=0.15", "domain.edge_size=0.02", "domain.grading_length=0.2"]))
    tri = run.triangulation(sc, MPI.COMM_SELF, 0.15)
    e = tri.edges
    lengths = np.linalg.norm(tri.points[e[:, 0]] - tri.points[e[:, 1]], axis=1)
    r = np.linalg.norm(0.5 * (tri.points[e[:, 0]] + tri.points[e[:, 1]]), axis=1)
    rim, hole = lengths[r > 0.9], lengths[r < 0.2]
    assert np.median(rim) == pytest.approx(0.02, rel=0.4) and np.median(hole) == pytest.approx(0.02, rel=0.4)
    t = tri.triangles
    mid = np.linalg.norm(tri.points[t].mean(axis=1), axis=1)
    inner = t[(mid > 0.45) & (mid < 0.55)]
    side = np.linalg.norm(tri.points[inner[:, 0]] - tri.points[inner[:, 1]], axis=1)
    assert np.median(side) == pytest.approx(0.15, rel=0.4)


@pytest.mark.parametrize("sets,key", [
    (["domain.grading_length=0.2"], "domain.grading_length"),
    (["domain.size=0.1", "domain.edge_size=0.2"], "domain.edge_size"),
    (["domain.edge_size=-1"], "domain.edge_size"),
    (["domain.cells=[12, 4]", "domain.edge_size=0.01"], "domain.edge_size"),
])
def test_grading_keys_are_validated(sets, key):
    with pytest.raises(scn.SceneError, match=key.replace(".", r"\.")):
        scn.validate(scn.load("ribbon-segment", sets))


def test_grading_buys_the_edge_layer(tmp_path):
    """A 1 × 1 segment of the ribbon, free-thickness model, h = 0.01, P2: coarse uniform (size 0.25),
    graded (0.25 inside, 0.0625 at the edges over 0.25) and fine uniform (0.0625). The graded mesh's
    energy lies at least 70 % of the way from the coarse to the fine one, with fewer unknowns than the fine
    mesh (measured: 92.5 % of the way with 867 unknowns, against 243 coarse and 3 267 fine)."""
    from nemablend.solver import run

    E, dofs = {}, {}
    for name, sets in (("coarse", ["domain.size=0.25"]),
                       ("graded", ["domain.size=0.25", "domain.edge_size=0.0625", "domain.grading_length=0.25"]),
                       ("fine", ["domain.size=0.0625"])):
        sc = scn.load("ribbon-segment", ["domain.length=1.0", "model=2d-blended-free", "output.fields=false",
                                         "output.png=false", "solver.verbose=false", *sets])
        s = run.solve(sc, tmp_path / name).summary
        assert s["converged"] and s["stable"], (name, s["failure"])
        E[name], dofs[name] = s["energy"]["total"], s["dofs"]["y"]
    gain = (E["coarse"] - E["graded"]) / (E["coarse"] - E["fine"])
    assert E["coarse"] > E["fine"]
    assert 0.7 < gain <= 1.05, (gain, E, dofs)
    assert dofs["graded"] < dofs["fine"], dofs


def test_penalty_incompressibility_converges_like_one_over_kappa():
    """``discretisation.incompressibility = "penalty"`` (3D): ½κ(J − 1)² alone, no multiplier. Its energy
    lies below the exact (AL) one and the gap is O(1/κ): with the pressure p ≈ 2ρ^(−1/3) the penalty
    state has J − 1 ≈ p/κ and an energy lower by ≈ p²V/(2κ), so raising κ tenfold cuts the gap tenfold
    (the repository's records at size 0.1: gaps 1.98e-4 and 1.98e-5, ratio 10.0). Here: a coarse P2 slab
    on a 1 × 1 segment; the ratio within 10 % of 10. Refused for the 2D models."""
    from nemablend.solver import run

    base = ["domain.length=1.0", "model=3d", "domain.size=0.34", "discretisation.degree=2", "start.kind=sphere",
            "solver.verbose=false", "output.fields=false", "output.png=false"]
    E = {}
    for name, sets in (("al", []), ("p3", ["discretisation.incompressibility=penalty", "discretisation.kappa=1000"]),
                       ("p4", ["discretisation.incompressibility=penalty", "discretisation.kappa=10000"])):
        s = run.solve(scn.load("ribbon-segment", base + sets)).summary
        assert s["converged"], (name, s["failure"])
        E[name] = s["energy"]["total"]
    g3, g4 = E["al"] - E["p3"], E["al"] - E["p4"]
    assert g3 > 0 and g4 > 0, E
    assert g3 / g4 == pytest.approx(10.0, rel=0.1), (g3, g4, E)
    with pytest.raises(scn.SceneError, match=r"discretisation\.incompressibility"):
        scn.validate(scn.load("ribbon-segment", ["discretisation.incompressibility=penalty"]))


def test_surface_start_restarts_from_a_written_midsurface(tmp_path):
    """``start.kind = "surface"``: a solve on a 12 × 12 mesh started from an 8 × 8 run's ``midsurface.csv``
    (its vertex values, interpolated linearly) reaches the state of the 12 × 12 mesh's own closed-form
    start, its energy to 1e-9 relative, in at most a third of the Newton iterations the flat start with
    continuation takes there (measured: 10 against 55; the closed-form start: 10; energies to 1e-15). Bad
    paths, headers, 3D and a path without the surface start are refused before any mesh."""
    from nemablend.solver import run

    base = ["domain.length=1.0", "model=2d-blended-free", "output.fields=false", "output.png=false",
            "solver.verbose=false"]
    run.solve(scn.load("ribbon-segment", base + ["domain.cells=[8, 8]"]), tmp_path / "coarse")
    csv = tmp_path / "coarse" / "midsurface.csv"
    fine = base + ["domain.cells=[12, 12]"]
    out = {name: run.solve(scn.load("ribbon-segment", fine + sets), tmp_path / name).summary
           for name, sets in (("sphere", []), ("flat", ["start.kind=flat"]),
                              ("surface", ["start.kind=surface", f"start.path={csv}"]))}
    for name, s in out.items():
        assert s["converged"] and s["stable"], (name, s["failure"])
    assert out["surface"]["start"] == "surface"
    assert out["surface"]["energy"]["total"] == pytest.approx(out["sphere"]["energy"]["total"], rel=1e-9)
    its = {k: s["newton_iterations"]["total"] for k, s in out.items()}
    assert its["surface"] * 3 <= its["flat"], its
    # in a scene file, a relative path is the scene folder's (resolved before the file is checked)
    toml = tmp_path / "restart.toml"
    toml.write_text('model = "2d-blended-free"\n[domain]\nkind = "ribbon"\nlength = 1.0\n'
                    '[start]\nkind = "surface"\npath = "coarse/midsurface.csv"\n')
    assert scn.load(str(toml)).start.path == str(csv.resolve())
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    for sets, key in ((["start.kind=surface", "start.path=/nonexistent.csv"], "start.path"),
                      (["start.kind=surface", f"start.path={bad}"], "start.path"),
                      (["start.kind=surface", f"start.path={csv}", "model=3d"], "start.kind"),
                      ([f"start.path={csv}"], "start.path")):
        with pytest.raises(scn.SceneError, match=key.replace(".", r"\.")):
            scn.validate(scn.load("ribbon-segment", sets))
