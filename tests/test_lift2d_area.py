"""The lift2d start of model 3d-area: the paper's area-preserving 2D model, lifted into the constrained slab.

Scene: the ribbon segment [0, 1]×[0, 1], s₀ = 1/2 → s = 1, h = 0.05 (above the segment's critical
thickness ≈ 0.019, so both models end flat: the cheapest state whose 2D and 3D energies the edge-layer
theory of docs/slab3d_area.md predicts); slab P2, q = 2, size 0.25, 2 layers; the lift's 2D sheet on
10 × 10 cells (``discretisation.size2d = 0.1``), and the paper's 2D model solved on its own on the
same cells as the reference.
"""
from __future__ import annotations

import pytest

from nemablend.solver import run
from nemablend.solver import scene as scn

H = 0.05
QUIET = ["solver.verbose=false", "output.fields=false", "output.png=false", f"h={H}", "domain.length=1.0"]


@pytest.fixture(scope="module")
def solved():
    sc2 = scn.load("ribbon-segment", QUIET + ["model=2d-blended", "domain.cells=[10, 10]", "start.kind=sphere",
                                              "solver.max_it=400"])
    with run.Session(sc2) as S2:
        s2 = S2.solve().summary
    sc3 = scn.load("ribbon-segment", QUIET + ["model=3d-area", "domain.size=0.25", "discretisation.degree=2",
                                              "discretisation.layers=2", "start.kind=lift2d",
                                              "discretisation.size2d=0.1"])
    with run.Session(sc3) as S3:
        s3 = S3.solve().summary
        area = S3.problem.area
    return s2, s3, area


def test_the_3d_area_lift_is_the_paper_2d_model(solved):
    s2, s3, _ = solved
    assert s2["converged"] and s3["converged"] and s3["start"] == "lift2d"
    lift = s3["start_sheet2d"]
    assert lift["model"] == "2d-blended" and lift["cells"] == [10, 10]
    # the same scene and start as the separate 2D solve: the same state (round-off); the free-thickness
    # model's energy lies h (f1_paper - f1_free) A = 6.4e-4 below, 2e-3 relative
    assert abs(lift["energy"] - s2["energy"]["total"]) <= 1e-12 * s2["energy"]["total"]
    # det C = 1 (cell means, to the AL tolerance): the lifted area stretch |a| is 1 up to the pointwise
    # constraint error (measured 0.9994 .. 1.0008); the free-thickness sheet's is 1.048 .. 1.053
    assert 0.998 < lift["lift"]["J_min"] <= lift["lift"]["J_max"] < 1.002


def test_the_lifted_area_slab_sits_an_edge_layer_below_the_paper_2d_model(solved):
    s2, s3, A = solved
    assert s3["stable"] and s3["negative_eigenvalues"] == 0 and s3["flat"] and s2["flat"]
    assert s3["mid_constraint"]["facet_mean_max"] <= 1e-10
    # (E3D - E2D)/(A h^2): the constrained slab's edge layer, O(h^2) per unit edge length, that no 2D
    # model has. Predicted from the flat patch's coefficients, 2 (c_t + c_n) = -0.0522
    # (benchmarks/results/slab3d_area/edge.json); the bench's P3 ribbon records give -0.0506 (h = 0.01)
    # and -0.058 (h = 0.02); -0.0576 here. The band holds that spread, not the sign alone: a lift of the
    # wrong model ends in the same minimum, this checks the 3d-area slab the lift starts
    dE = (s3["energy"]["total"] - s2["energy"]["total"]) / A / H ** 2
    assert -0.07 < dE < -0.045, dE


@pytest.mark.parametrize("sets, fragment", [
    (["model=3d-area", "discretisation.layers=2", "start.kind=lift2d", "domain.kind=rectangle",
      "director.kind=uniform"],
     "the lift2d start of model 3d-area lifts the paper's 2D model"),
    (["model=3d-area", "discretisation.layers=2", "start.kind=lift2d", "s=0.2"],
     "the lift2d start of model 3d-area lifts the paper's 2D model"),
    (["model=2d-blended", "start.kind=lift2d"], "is a start of model 3d"),
])
def test_the_3d_area_lift_needs_the_ribbon_zone(sets, fragment):
    with pytest.raises(scn.SceneError, match="start.kind") as info:
        scn.load("ribbon-segment", sets)
    assert fragment in str(info.value)
