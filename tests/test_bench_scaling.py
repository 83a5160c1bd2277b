"""The pure functions of benchmarks/bench_scaling.py: the power-law fit, the P3 dof rule, the estimate."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_scaling.py"
_spec = importlib.util.spec_from_file_location("bench_scaling", _PATH)
bs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bs)


def test_fit_slope_recovers_an_exact_power_law():
    x = [1e3, 4e3, 2e4]
    p, c = bs.fit_slope(x, [3.0 * v**1.5 for v in x])
    assert p == pytest.approx(1.5, rel=1e-12)
    assert c == pytest.approx(3.0, rel=1e-10)


def test_fit_slope_least_squares_by_hand():
    # log2-spaced x = 1, 2, 4 (log x = 0, a, 2a with a = ln 2) and y = 1, 4, 8: log y = 0, 2a, 3a.
    # Least squares: slope = Σ(lx − mean)(ly − mean)/Σ(lx − mean)² = (−a·(−5a/3) + a·(4a/3))/(2a²) = 1.5,
    # intercept = mean(ly) − 1.5·mean(lx) = 5a/3 − 1.5a = a/6, so c = 2^(1/6).
    p, c = bs.fit_slope([1.0, 2.0, 4.0], [1.0, 4.0, 8.0])
    assert p == pytest.approx(1.5, rel=1e-12)
    assert c == pytest.approx(2 ** (1 / 6), rel=1e-12)


def test_fit_slope_refuses_degenerate_input():
    with pytest.raises(ValueError):
        bs.fit_slope([1.0], [1.0])
    with pytest.raises(ValueError):
        bs.fit_slope([2.0, 2.0], [1.0, 3.0])


@pytest.mark.parametrize("size, u, lam", [
    # the solver's own counts (summary.json "dofs") of ribbon-segment, model 3d, P3, 1 layer:
    # size 0.4 from this benchmark's records; 0.2, 0.14, 0.1, 0.07 from
    # benchmarks/results/work_precision/points.jsonl ("P3 q=4 (default)", u only there)
    (0.4, 3000, 144), (0.2, 8832, None), (0.14, 20100, None), (0.1, 33852, None), (0.07, 71760, None)])
def test_p3_slab_dofs_matches_the_solver(size, u, lam):
    got_u, got_lam = bs.p3_slab_dofs(3.0, 1.0, size)
    assert got_u == u
    if lam is not None:
        assert got_lam == lam


def test_mesh_rule_and_full_ribbon_estimate_by_hand():
    assert bs.mesh_size_3d(0.01) == pytest.approx(0.14)
    size = 0.14 * math.sqrt(0.1)  # h = 0.001: 0.044272
    assert bs.mesh_size_3d(0.001) == pytest.approx(size, rel=1e-14)
    # ℓ/size = 245.8 → 246 boxes along, 1/size = 22.6 → 23 across
    u, lam = 3 * (3 * 246 + 1) * (3 * 23 + 1) * 4, 6 * 246 * 23
    assert bs.p3_slab_dofs(bs.ELL, 1.0, size) == (u, lam)
    e = bs.full_ribbon_estimate(0.001, dofs_ref=10_000.0, per_it_ref=2.0, mem_ref_mb=600.0, p_time=1.2,
                                p_mem=1.1, imports_mb=100.0, affine=(150.0, 0.005))
    r = (u + lam) / 10_000.0
    assert e["peak_mb_affine"] == pytest.approx(150.0 + 0.005 * (u + lam), rel=1e-12)
    assert e["dofs"] == u + lam
    assert e["per_it_s"] == pytest.approx(2.0 * r**1.2, rel=1e-12)
    assert e["peak_mb"] == pytest.approx(100.0 + 500.0 * r**1.1, rel=1e-12)


def test_median():
    assert bs.median([3.0, 1.0, 2.0]) == 2.0
    assert bs.median([4.0, 1.0, 3.0, 2.0]) == 2.5


def test_fit_affine_by_hand():
    # points (1, 2), (2, 3), (3, 5): mean x 2, mean y 10/3; slope = ((−1)(−4/3) + 0 + 1·(5/3))/2 = 1.5,
    # intercept = 10/3 − 3 = 1/3
    a, b = bs.fit_affine([1.0, 2.0, 3.0], [2.0, 3.0, 5.0])
    assert b == pytest.approx(1.5, rel=1e-12)
    assert a == pytest.approx(1 / 3, rel=1e-12)
    with pytest.raises(ValueError):
        bs.fit_affine([1.0, 1.0], [2.0, 3.0])
