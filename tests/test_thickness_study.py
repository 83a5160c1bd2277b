"""The h-study (solver/thickness.py): a CI-sized run asserting the trends the full study establishes.

CI size (``--quick``): segment L = 1 of the sphere ribbon, h = 0.01 and 0.007, 3D in-plane size
0.07 with 1 layer of P2, 2D P2 on 16×15 cells (3D, paper's and free-thickness blended models);
no stretching-only model, no bisection, no refinement. Tolerances come from the
full study (``benchmarks/results/thickness/``, docs/validation.md); the references are
independent closed forms (``forms.energies``: f1 minima of both models, ρ^(1/6)), not solver output.

The full study runs as the ``slow`` test at the end (``make test-slow``; ≈ 1 h on 2 cores).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from forms.energies import AREA_PRESERVING, FREE_THICKNESS, min_stretching_density, rho  # noqa: E402

S0, S = 0.5, 1.0
F1_PAPER = float(min_stretching_density(S0, S, AREA_PRESERVING))  # 5.464102
F1_FREE = float(min_stretching_density(S0, S, FREE_THICKNESS))  # 5.451362
J_FREE = float(rho(S0, S)) ** (1 / 6)  # 1.049115: area stretch of the free-thickness optimum


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    from solver.thickness import QUICK, StudyConfig, run_study

    out = tmp_path_factory.mktemp("hstudy")
    cfg = StudyConfig(**QUICK)
    res = run_study(out, cfg)
    return out, cfg, res


def _by_h(rows):
    return {r["h"]: r for r in rows}


def test_energy_follows_the_free_thickness_model(quick):
    """(a) 3D energy/area is the free-thickness model's, not the paper's.

    Full study: |E3d − E_free|/A ≤ 4e-6·h-scale while E3d − E_paper = −h Δf1 (Δf1 = f1 paper − f1 free
    = 0.01274, the cost of the constraint det C = 1) to within a few %. Independent reference: Δf1
    from the closed-form minima. Tolerances: the difference to the free model must be < 5 % of the
    difference to the paper's; the paper gap within 10 % of h Δf1 (bending and boundary layers of the
    two models differ at O(h³) ≈ 1e-6, i.e. < 2 % of h Δf1 at h = 0.01).
    """
    _, cfg, res = quick
    rows = _by_h(res["energy"])
    for h in cfg.hs:
        r = rows[h]
        d_free, d_paper = abs(r["3d - 2d-blended-free"]), r["3d - 2d-blended"]
        assert d_free < 0.05 * abs(d_paper), (h, d_free, d_paper)
        assert d_paper / (-h * (F1_PAPER - F1_FREE)) == pytest.approx(1.0, abs=0.10), (h, d_paper)


def test_through_thickness_profile_is_modified_kirchhoff_love(quick):
    """(c) φ′(0) = 1/J with J the measured area stretch ≈ ρ^(1/6); the classical φ = x₃ is off by ~5 %.

    Full study: |φ′(0)J − 1| ≤ 3e-3 at every sample point and h; J within 1 % of ρ^(1/6).
    """
    _, _, res = quick
    assert res["profiles"]
    for p in res["profiles"]:
        assert p["phi_prime0"] * p["J"] == pytest.approx(1.0, abs=5e-3), p
        assert p["J"] == pytest.approx(J_FREE, rel=0.01), p
        assert abs(p["phi_prime0"] - 1.0) > 0.03  # the classical profile is not what the slab does
        assert p["dev_kl_free"] < 0.2 * p["dev_classical"]


def test_deformed_thickness_is_the_free_thickness_prediction(quick):
    """(d) 2h′ = 2h/J (+ O(h³)) to 0.3 %, not the paper's 2h (off by 1 − 1/J ≈ 4.7 %)."""
    _, _, res = quick
    for t in res["thickness"]:
        assert t["thickness_2h_prime"] / t["thickness_pred_free"] == pytest.approx(1.0, abs=3e-3), t
        assert abs(t["thickness_2h_prime"] / t["thickness_pred_paper"] - 1) > 0.03, t


def test_radius_trends(quick):
    """(e) Radii decrease towards their h → 0 limits (R_free = 1.9064, R_paper = 1.8612) as h drops."""
    _, cfg, res = quick
    rows = _by_h(res["radius"])
    h1, h2 = sorted(cfg.hs, reverse=True)[:2]
    for m in ("3d", "2d-blended-free", "2d-blended"):
        R1, R2 = rows[h1][f"R {m}"], rows[h2][f"R {m}"]
        assert R2 < R1, (m, R1, R2)
        assert R2 > res["reference"]["R_paper"], (m, R2)


def test_rerun_skips_finished_points(quick, capsys):
    """Resumable: a second run loads every point from disk and reproduces the tables."""
    from solver.thickness import run_study

    out, cfg, res = quick
    capsys.readouterr()
    res2 = run_study(out, cfg)
    log = capsys.readouterr().out
    assert log.count("done before, skipped") == len(res["energy"]) * len(cfg.models)
    assert "solving" not in log
    assert json.dumps(res2["energy"]) == json.dumps(res["energy"])


@pytest.mark.slow
def test_full_study(tmp_path):
    """The full study (benchmark-sized, ≈ 1 h): the committed results' conclusions hold."""
    from solver.thickness import StudyConfig, run_study

    res = run_study(tmp_path, StudyConfig())
    rows = res["energy"]
    for r in rows:
        assert abs(r["3d - 2d-blended-free"]) < 0.05 * abs(r["3d - 2d-blended"])
    assert np.isfinite(res["slopes"]["energy"]["|E3d - E 2d-blended|/A"])
