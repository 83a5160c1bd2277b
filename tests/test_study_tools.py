"""Study tools: fitted rates, surface distances after rigid alignment, resumable points."""
from __future__ import annotations

import json

import numpy as np
import pytest

from nemablend.forms.ribbon import SphereRibbon
from nemablend.solver.study import PointStore, fit_slope, markdown_table, run_points, surface_distance


def test_fit_slope_power_law():
    h = np.array([0.04, 0.02, 0.01, 0.005])
    e = 3.0 * h ** 2 * (1 + 5 * h)  # a higher-order term: only the finest levels show the rate
    fit = fit_slope(h, e, finest=2)
    exact = np.log(e[2] / e[3]) / np.log(2)  # two levels: the fit is the two-point rate
    assert abs(fit["slope"] - exact) < 1e-12 and abs(fit["slope"] - 2) < 0.05
    assert np.isnan(fit_slope([0.1], [1.0])["slope"])


def _ribbon_cloud(rib, nx, ny, jitter=0.0, seed=0):
    x, y = np.meshgrid(np.linspace(0, rib.ell, nx), np.linspace(0, 1, ny))
    ref = np.c_[x.ravel(), y.ravel()]
    if jitter:
        rng = np.random.default_rng(seed)
        inner = (ref[:, 0] > 0) & (ref[:, 0] < rib.ell) & (ref[:, 1] > 0) & (ref[:, 1] < 1)
        ref[inner] += jitter * (rng.random((inner.sum(), 2)) - 0.5)
    return ref, rib.shape(ref[:, 0], ref[:, 1])


def test_surface_distance_rigid_invariance_and_dilation():
    rib = SphereRibbon(0.5, 1.0)
    ref_a, def_a = _ribbon_cloud(rib, 120, 13)
    ref_b, def_b = _ribbon_cloud(rib, 200, 21, jitter=0.02)  # another sampling of the same surface
    th = 0.4
    Q = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    d = surface_distance(ref_a, def_a @ Q.T + 5.0, ref_b, def_b)
    # piecewise-linear interpolation error ≤ diam²/8·|D²y| with diam² ≤ (0.055+0.02)² + (0.05+0.02)²
    # (spacing + jitter) and |D²y| ≤ λ₁²/R = 0.62: 8.2e-4 (measured 7.3e-4)
    assert d["max"] < 1e-3 and d["points"] == len(ref_a)
    eps = 1e-3  # a dilation about the centroid cannot be removed by a rigid motion
    cen = def_b.mean(axis=0)
    d2 = surface_distance(ref_b, cen + (1 + eps) * (def_b - cen), ref_b, def_b)
    expected = eps * np.sqrt(np.mean(np.sum((def_b - cen) ** 2, axis=1)))
    assert abs(d2["rms"] - expected) < 1e-6 * expected


def test_points_are_resumable(tmp_path):
    store = PointStore(tmp_path)
    calls = []

    def solve(key, folder):
        calls.append(key)
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps({"converged": key != "bad", "h": 0.1}))

    out = run_points(["a", "bad"], solve, store, log=lambda s: None)
    assert calls == ["a", "bad"] and out["a"]["h"] == 0.1 and out["bad"] is None
    with pytest.raises(FileExistsError):  # "bad" is solved again (its folder exists: the solver must cope)
        run_points(["a", "bad"], solve, store, log=lambda s: None)
    assert calls == ["a", "bad", "bad"]  # "a" was skipped
    assert "| a |" in markdown_table([{"k": "a", "v": 1.0}], ["k", "v"])


def test_scene_study_analysis_of_synthetic_points(tmp_path):
    """The scene study's analysis (solver.hstudy.analyse) on stored points whose energies are made
    from the stretching bound: E = h F₁ + C h^p A, with p = 3 for one model and p = 2 for the other
    (an unrealised metric) and a flat point that the excess fit must leave out. The fitted exponents
    must be p, the c₃ column C h^(p−3), and the interior-geometry rows the stored ratios."""
    from nemablend.solver import hstudy
    from nemablend.solver import scene as scn

    base = scn.load("ribbon-heated")
    cfg = hstudy.SceneStudy(hs=(0.04, 0.02, 0.01, 0.005), models=("2d-blended-free", "2d-blended"), levels=(1.0,))
    pts = hstudy.plan(base, cfg)
    store = PointStore(tmp_path)
    C, p_of = 0.7, {"2d-blended-free": 3, "2d-blended": 2}
    for key, sc in pts.items():
        F1, A = hstudy.stretching_bound(sc)
        flat = sc.h == 0.04
        E = sc.h * F1 + C * sc.h ** p_of[sc.model] * A * (50 if flat else 1)
        geo = {"K_h_mean": -0.1 * (1 - sc.h), "K_target_mean": -0.2, "K_l2_relative": sc.h, "H_rms": 0.02,
               "sin2_2phi_mean": 0.8, "phi_within_10deg_of_45": 0.4}
        store.folder(key).mkdir(parents=True)
        (store.folder(key) / "summary.json").write_text(json.dumps(
            {"converged": True, "stable": True, "flat": flat, "energy": {"total": E}, "dofs": {"y": 10},
             "newton_iterations": {"total": 1}, "wall_time_s": {"total": 1.0}, "interior_geometry": geo}))
    res = hstudy.analyse(tmp_path, base, cfg, pts)
    for m, p in p_of.items():
        assert abs(res["excess_rates"][m]["slope"] - p) < 1e-9, (m, res["excess_rates"][m])
        assert res["excess_rates"][m]["levels"] == [0.005, 0.01, 0.02]  # the flat h = 0.04 left out
    for r in res["points"]:
        assert abs(r["c3"] - C * r["h"] ** (p_of[r["model"]] - 3) * (50 if r["h"] == 0.04 else 1)) < 1e-9 * abs(r["c3"])
        assert abs(r["K_ratio"] - 0.5 * (1 - r["h"])) < 1e-12
        assert abs(r["H_rms_over_sqrt_minus_K"] - 0.02 / np.sqrt(0.2)) < 1e-12
    text = (tmp_path / "tables.md").read_text()
    assert "Interior geometry" in text and "p = 3.00" in text and "p = 2.00" in text


def test_held_scene_study_takes_F1_from_the_2d_stretching_part(tmp_path):
    """A held (frustrated) scene does not reach the pointwise minimum of f₁, so its F₁ is the stretching
    part of the finest 2D relaxed point at each h (h F₁ + O(h⁵)). Synthetic points: every model has the
    same O(h) term h F₁* (F₁* above the pointwise bound), the relaxed 2D point stores it as its stretching
    part, and the models differ by their O(h³) coefficients. The analysis must return c₃ = each model's
    coefficient, and the gap to "no ∇J term" must be the 3D slab's h³ c₃ (rate 3)."""
    from nemablend.solver import hstudy
    from nemablend.solver import scene as scn

    base = scn.load("graded-strip-held")
    cfg = hstudy.SceneStudy(hs=(0.1, 0.05, 0.025), models=("3d", "2d-blended-free", "2d-blended-free-relaxed"),
                            levels=(1.0,))
    pts = hstudy.plan(base, cfg)
    store = PointStore(tmp_path)
    c3 = {"3d": 0.13, "2d-blended-free": 0.28, "2d-blended-free-relaxed": 0.125}
    for key, sc in pts.items():
        F1, A = hstudy.stretching_bound(sc)
        F1_held = 1.07 * F1 / A  # per area: the held sheet's O(h) term lies above the pointwise bound
        E = (sc.h * F1_held + c3[sc.model] * sc.h ** 3) * A
        store.folder(key).mkdir(parents=True)
        (store.folder(key) / "summary.json").write_text(json.dumps(
            {"converged": True, "stable": True, "flat": True, "dofs": {"y": 10}, "newton_iterations": {"total": 1},
             "wall_time_s": {"total": 1.0}, "energy": {"total": E, "stretching": sc.h * F1_held * A}}))
    res = hstudy.analyse(tmp_path, base, cfg, pts)
    for r in res["points"]:
        assert abs(r["c3"] - c3[r["model"]]) < 1e-9, r
        assert r["F1_from"] == "2d-blended-free-relaxed r1"
    gap = [g for g in res["gaps"] if g["model"] == hstudy.NO_GRADJ]
    assert len(gap) == 3 and all(abs(g["gap_over_h3"] - c3["3d"]) < 1e-9 for g in gap)
    assert abs(res["gap_rates"][hstudy.NO_GRADJ]["slope"] - 3) < 1e-6
    assert abs(res["gap_rates"]["2d-blended-free"]["slope"] - 3) < 1e-6
    assert "min ∫ f₁ over the held states" in (tmp_path / "tables.md").read_text()
    # the thinnest 3D point a saddle, the thinnest 2D points buckled: no gap compares them, and the
    # buckled relaxed point gives no F₁ (so no c₃ at that h)
    for key, sc in pts.items():
        if sc.h == 0.025:
            f = store.folder(key) / "summary.json"
            d = json.loads(f.read_text())
            d.update({"stable": False} if sc.model == "3d" else {"flat": False})
            f.write_text(json.dumps(d))
    res = hstudy.analyse(tmp_path, base, cfg, pts)
    assert {(g["model"], g["h"]) for g in res["gaps_excluded"]} == {("2d-blended-free", 0.025),
                                                                  ("2d-blended-free-relaxed", 0.025)}
    assert all(g["h"] != 0.025 for g in res["gaps"])
    assert all(("c3" in r) == (r["h"] != 0.025) for r in res["points"])
