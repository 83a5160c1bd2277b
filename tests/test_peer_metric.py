"""The peer benchmark's pure parts (benchmarks/bench_peer_morphoshell.py, no MorphoShell needed): the
conversion of the paper's stretching-optimal metric to MorphoShell's programmed metric, and the common
measurement (cone fit, cone/folded class) on closed-form surfaces."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_peer_morphoshell.py"
_spec = importlib.util.spec_from_file_location("bench_peer_morphoshell", _PATH)
bp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bp)


def _points(n: int = 200, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    r, th = rng.uniform(0.05, 1.0, n), rng.uniform(0, 2 * np.pi, n)
    return r * np.cos(th), r * np.sin(th)


def test_lce_parameters_of_the_cone_scene():
    # s0 = 1/2 -> s = 0: lambda1 = ((0 + 1)/(1/2 + 1))^(1/4) = (2/3)^(1/4); nu = 1 makes det abar = 1
    lam, nu = bp.morphoshell_lce_parameters(0.5, 0.0)
    assert lam == pytest.approx((2.0 / 3.0) ** 0.25, rel=1e-14)
    assert nu == 1.0


def test_cone_metric_gives_the_magic_angle():
    # sin(beta) = lambda1^2 = sqrt(2/3): tan(beta) = sqrt(2), beta = 54.7356 deg, at every point
    x, y = _points()
    sb = bp.cone_sin_half_angle(bp.morphoshell_target_metric(x, y, 0.5, 0.0), x, y)
    assert np.allclose(sb, math.sqrt(2.0 / 3.0), rtol=1e-13, atol=0)
    assert math.degrees(math.asin(sb[0])) == pytest.approx(math.degrees(math.atan(math.sqrt(2.0))), abs=1e-10)


@pytest.mark.parametrize("s0,s", [(0.5, 0.0), (0.5, 0.25), (1.0, 0.2), (0.3, -0.5)])
def test_sin_half_angle_is_lambda1_squared(s0, s):
    # analytic: lambda1^2 = sqrt((s + 1)/(s0 + 1)); det abar = 1 (area-preserving); e_theta an eigenvector
    x, y = _points(50, seed=3)
    abar = bp.morphoshell_target_metric(x, y, s0, s)
    assert np.allclose(bp.cone_sin_half_angle(abar, x, y), math.sqrt((s + 1) / (s0 + 1)), rtol=1e-13, atol=0)
    assert np.allclose(abar[:, 0] * abar[:, 2] - abar[:, 1] ** 2, 1.0, rtol=0, atol=1e-13)
    r = np.hypot(x, y)
    et = np.stack([-y / r, x / r], -1)
    A = np.stack([np.stack([abar[:, 0], abar[:, 1]], -1), np.stack([abar[:, 1], abar[:, 2]], -1)], -2)
    assert np.allclose(np.einsum("nij,nj->ni", A, et), math.sqrt((s + 1) / (s0 + 1)) * et, atol=1e-13)


def test_metric_equals_the_models_optimum():
    # the programmed metric is the project's own C_optimal of the azimuthal director (paper's model)
    from nemablend.forms.defects import DefectCone

    x, y = _points(40, seed=5)
    C = DefectCone(0.5, 0.0, 0.0).C_target(x, y)
    abar = bp.morphoshell_target_metric(x, y, 0.5, 0.0)
    assert np.allclose(abar, np.stack([C[:, 0, 0], C[:, 0, 1], C[:, 1, 1]], -1), atol=1e-13)


def test_spiral_metric_is_refused_by_the_cone_formula():
    x, y = _points(10)
    with pytest.raises(ValueError):
        bp.cone_sin_half_angle(bp.morphoshell_target_metric(x, y, 0.5, 0.0, alpha_deg=30.0), x, y)


def _ideal_cone(n: int = 1500, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    from nemablend.forms.defects import DefectCone

    x, y = _points(n, seed)
    return np.column_stack([x, y]), DefectCone(0.5, 0.0, 0.0).shape(x, y)


def test_measure_on_the_ideal_cone():
    # the isometric cone of the target metric: the fit returns arcsin(sqrt(2/3)), rms ~ 0, class "cone"
    xy, xyz = _ideal_cone()
    m = bp.measure(xy, xyz, bp.ANNULUS)
    assert m["error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["predicted_deg"] == pytest.approx(math.degrees(math.atan(math.sqrt(2.0))), abs=1e-10)
    assert m["shape"] == "cone" and m["fit_rms"] < 1e-8


def test_measure_classes_a_folded_sheet():
    # inner cone up, the part beyond r = 0.8 inverted (mirrored about the plane of its fold circle):
    # the height along the axis turns, so the class is "folded"; the annulus fit is unchanged
    xy, xyz = _ideal_cone()
    r = np.hypot(xy[:, 0], xy[:, 1])
    z_fold = xyz[np.argmin(np.abs(r - 0.8)), 2]
    out = r > 0.8
    xyz = xyz.copy()
    xyz[out, 2] = 2 * z_fold - xyz[out, 2]
    m = bp.measure(xy, xyz, bp.ANNULUS)
    assert m["shape"] == "folded"
    assert m["error_deg"] == pytest.approx(0.0, abs=1e-6)


def test_without_a_build_it_prints_the_recipe_and_fails(capsys, tmp_path):
    assert bp.main(["--morphoshell", str(tmp_path)]) == 2
    assert "make morphoshell.exe" in capsys.readouterr().err
