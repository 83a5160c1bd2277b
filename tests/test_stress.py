"""The CI-sized stress sweep (benchmarks/bench_stress.py --quick): cooling and heating, near −1, a single
continuation jump, both 2D models on the ribbon segment, one 3D slab run (heating, P2, flat start) and
one disk run (the cone). Every run ends converged and certified or failed with a classified diagnosis;
zero converged runs fail the independent checks (the residual re-assembled and the Hessian
re-factorised agree with the reported certificate; the energy's parts add up; the energy is at least a
lower bound valid for every state: h f₁,min × area in 2D, 3ρ^{-1/3}V(1 − rms(J − 1)) for the slab,
with det F > 0). 70 s serial here (10 runs; the heated near −1 ribbon of the area-preserving model,
a diagnosed failure after its continuation halves the step, takes about half of it)."""
from __future__ import annotations

import sys

from helpers import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))


def test_quick_stress_sweep_has_no_wrong_answer():
    import bench_stress

    rows = bench_stress.sweep(bench_stress.QUICK, log=lambda s: None)
    assert len(rows) == 10
    for r in rows:
        assert r["outcome"] not in ("wrong", "crashed", "refused", "skipped"), r
        if r["outcome"].startswith("failed"):
            assert r["outcome"] != "failed: other" and r["reason"], r
        else:
            assert r["recheck"]["consistent"] and r["outcome"] in ("stable", "unstable"), r
            assert r["energy"] >= r["lower_bound"] * (1 - 1e-6), r
    # the cooling runs all converge (the closed-form zone exists there and both starts reach it)
    assert all(not r["outcome"].startswith("failed") for r in rows if r["region"] == "cooling"), rows
    # the slab and the cone converge (heating: no closed form, only the lower bounds); the slab stays
    # uninverted and its bound is the free body's 3ρ^{-1/3}V less the constraint's rms slack
    slab = next(r for r in rows if r["family"] == "ribbon-3d")
    assert slab["outcome"] in ("stable", "unstable") and slab["det_F_min"] > 0, slab
    cone = next(r for r in rows if r["family"] == "disk")
    assert cone["outcome"] in ("stable", "unstable") and not cone["flat"], cone
