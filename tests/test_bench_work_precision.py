"""The error and slope helpers of benchmarks/bench_work_precision.py (pure Python, no solve)."""
from __future__ import annotations

import json
import math
import sys

import pytest
from helpers import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))


def test_loglog_slope_recovers_a_power_law_and_ignores_the_sign():
    import bench_work_precision as wp

    x = [675, 2499, 9603]
    # err = 3 dofs^-2 (P2 energy: O(size^4)), signs alternating as an energy error may
    y = [(-1) ** i * 3.0 * v ** -2.0 for i, v in enumerate(x)]
    assert wp.loglog_slope(x, y) == pytest.approx(-2.0, abs=1e-12)
    # noisy points: the least-squares slope of (1, 1), (10, 10**-1.5 * 1.1), (100, 10**-3 * 0.9) by hand
    ly = [0.0, math.log10(1.1) - 1.5, math.log10(0.9) - 3.0]
    by_hand = ((0 - 1) * (ly[0] - sum(ly) / 3) + (2 - 1) * (ly[2] - sum(ly) / 3)) / 2
    assert wp.loglog_slope([1, 10, 100], [10 ** v for v in ly]) == pytest.approx(by_hand, rel=1e-12)
    with pytest.raises(ValueError):
        wp.loglog_slope([1.0], [1.0])


def test_errors_are_relative_to_the_one_reference_and_failed_points_have_none(tmp_path):
    import bench_work_precision as wp

    ref = {"energy": 2.0, "R": 4.0}
    pts = [{"energy": 2.002, "R": 3.9}, ref, {"energy": None, "R": None}]
    out = wp.with_errors(pts, ref)
    assert out[0]["energy_err"] == pytest.approx(1e-3) and out[0]["R_err"] == pytest.approx(-0.025)
    assert out[1]["energy_err"] == 0.0 and out[1]["R_err"] == 0.0
    assert out[2]["energy_err"] is None and out[2]["R_err"] is None
    # a point run twice keeps its last record
    rec = {"suite": "2d", "config": "c", "mesh": 4, "warmup": False}
    p = tmp_path / "points.jsonl"
    p.write_text("\n".join(json.dumps({**rec, "energy": e}) for e in (1.0, 2.0)) + "\n")
    assert [r["energy"] for r in wp.load(p)] == [2.0]


def test_fixed_points_are_the_summary_sample_of_the_segment():
    """The benchmark's 21 fixed points are the summary's sample of the 3 × 1 segment (one sample, one
    radius function: ``diagnostics.sampled_sphere_radius``, tested in test_diagnostics.py)."""
    import numpy as np

    import bench_work_precision as wp
    from nemablend.solver.diagnostics import ribbon_sample_points

    a = sorted(map(tuple, np.round(ribbon_sample_points(0.0, 3.0), 12)))
    assert a == sorted(wp.FIXED_POINTS)


def test_richardson_recovers_rate_and_error_of_a_power_law_on_unequal_ratios():
    import bench_work_precision as wp

    h = [0.14, 0.1, 0.07]  # the 3D sizes: ratios 1.4 and 1.43
    v = [2.0 + 0.3 * x ** 3.5 for x in h]
    p, err = wp.richardson(h, v)
    assert p == pytest.approx(3.5, abs=1e-9)
    assert err == pytest.approx(0.3 * 0.07 ** 3.5, rel=1e-8)
    assert wp.richardson([0.25, 1 / 6, 0.125], [1.0, 0.9, 0.95]) is None  # not monotone
