"""Held ends (``support.kind = "ends"``): the end edges of a strip keep their x, the rest is free.

Reference (closed form, independent of the finite elements): a unit square with the director across
the strip, m = e_y, and a uniform activation s₀ → s > s₀ (which would lengthen it along m and shorten it
along x), held at its length, so in tension along x. The homogeneous state
y = (x, μ y, 0) satisfies the rollers, the free lateral edges and the free faces exactly, and the
free-thickness stretching density on C = diag(1, μ²) is

    f₁(μ) = 2 [1/μ² + 1 + μ² (1 + s₀)/(1 + s)],

minimal at μ⁴ = ρ = (1 + s)/(1 + s₀), where f₁ = 2 (1 + 2 ρ^(-1/2)). It is flat with a uniform
thickness ratio (∇J = 0), so the 2D model's bending and interior-penalty terms vanish, and the 3D slab's
homogeneous F = diag(1, μ, 1/μ) (det F = 1) has the energy 2h·A·W(F) = h A f₁ (the free-thickness f₁ is
2W at the optimal thickness stretch). Both discretisations represent the state exactly, so the
energies agree with h A f₁ to the solvers' tolerances (1e-9 relative here) and the width stretch is μ.
The held sheet is frustrated: h A f₁ lies above the free sheet's pointwise minimum 6 ρ^(-1/3) h A
(AM–GM), which the test also checks. Run serially and under ``mpirun -n 2``.
"""
from __future__ import annotations

import numpy as np
import pytest

from nemablend.solver import scene as scn

S0, S, H = 0.2, 0.5, 0.05  # s > s0 with m = e_y: the strip would shorten along x, so holding it is tension
RHO = (1 + S) / (1 + S0)
F1_HELD = 2 * (1 + 2 * RHO ** -0.5)


def _held(model: str, size: float):
    return scn.load("graded-strip-held", [f"model={model}", f"h={H}", f"s0={S0}", f"s={S}", "director.angle_deg=90",
                                          f"domain.size={size}", "continuation.step=1.0", "solver.verbose=false",
                                          "output.fields=false", "output.png=false"])


@pytest.mark.mpi
@pytest.mark.parametrize("model, size", [("2d-blended-free", 0.25), ("3d", 0.5)])
def test_held_strip_reaches_the_homogeneous_frustrated_state(model, size, tmp_path):
    from mpi4py import MPI

    from nemablend.forms.energies import FREE_THICKNESS, min_stretching_density
    from nemablend.solver.run import solve

    comm = MPI.COMM_WORLD
    out = comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0)
    res = solve(_held(model, size), f"{out}/{model}", comm=comm)
    s = res.summary
    assert s["converged"] and s["stable"] and s["flat"], s["failure"]
    E = s["energy"]["total"]
    assert abs(E / (H * F1_HELD) - 1) < 1e-9, (E, H * F1_HELD)
    assert H * F1_HELD > H * float(min_stretching_density(S0, S, FREE_THICKNESS)) * (1 + 1e-3)  # frustrated
    if comm.rank == 0:
        d = np.genfromtxt(f"{out}/{model}/midsurface.csv", delimiter=",", names=True)
        for x0 in (0.0, 1.0):  # the rollers: the ends keep their x
            end = np.isclose(d["x"], x0)
            assert end.sum() >= 2 and np.abs(d["X"][end] - x0).max() < 1e-10
        # the width stretch μ = ρ^(1/4), everywhere (the state is homogeneous)
        top, bottom = np.isclose(d["y"], 1.0), np.isclose(d["y"], 0.0)
        xs = np.intersect1d(np.round(d["x"][top], 9), np.round(d["x"][bottom], 9))
        width = [d["Y"][top & np.isclose(d["x"], x)][0] - d["Y"][bottom & np.isclose(d["x"], x)][0] for x in xs]
        assert len(width) >= 3 and np.abs(np.array(width) - RHO ** 0.25).max() < 1e-7, (width, RHO ** 0.25)


@pytest.mark.parametrize("sets, fragment", [
    (["support.kind=glue"], "scene key 'support.kind' = 'glue': must be one of free, ends"),
    (["support.kind=ends", "domain.kind=disk", "director.kind=uniform"], "held ends are the edges x = min and x = max"),
    (["support.kind=ends", "start.kind=sphere"], "a sheet with held ends starts flat"),
    (["support.kind=ends", "model=3d-area", "discretisation.layers=2"], "implemented for every model but 3d-area"),
    (["support.foo=1"], "scene key 'support.foo' is unknown; 'support' allows: kind"),
])
def test_support_keys_are_refused_with_one_line(sets, fragment):
    with pytest.raises(scn.SceneError) as info:
        scn.load("ribbon-segment", sets)
    assert fragment in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_free_support_keeps_the_earlier_scene_keys():
    """The section's default (a free body) is dropped from the hash: every scene computed before the key
    existed keeps its key; held ends change it."""
    a = scn.load("graded-strip-along")
    assert a.support.kind == "free"
    d = a.to_dict()
    d.pop("support")
    assert scn.from_dict(d).key() == a.key()
    assert scn.load("graded-strip-along", ["support.kind=ends"]).key() != a.key()
