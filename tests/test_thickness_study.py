"""The h-study (solver/thickness.py): a CI-sized run asserting the trends the full study establishes.

CI size (``--quick``): segment L = 1 of the sphere ribbon, h = 0.01 and 0.007, 3D **P3** tetrahedra
(q = 4, cell-mean AL + pointwise penalty, κ = 1e3, lift2d start) on in-plane size 0.14 with 1
layer, 2D P2 on 16×15 cells (3D, paper's and free-thickness blended models); no stretching-only
model, no bisection, no refinement. Tolerances come from the full P3 study
(``benchmarks/results/thickness_p3/``, docs/validation.md) and from this quick run's own mesh
error (measured against the full study's finer points); the references are independent closed
forms (``forms.energies``: f1 minima and f3 of both models, ρ^(1/6)), not solver output.

The full study runs as the ``slow`` test at the end (``make test-slow``; ≥ 2 h serial on the
shared machine, not run end to end: its passes are in benchmarks/results/thickness_p3/COMMAND.txt). The quick run takes ≈ 2 min serial (measured 2:05 for the whole file).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from nemablend.forms import SphereRibbon  # noqa: E402
from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS, min_stretching_density, rho  # noqa: E402

S0, S = 0.5, 1.0
F1_PAPER = float(min_stretching_density(S0, S, AREA_PRESERVING))  # 5.464102
F1_FREE = float(min_stretching_density(S0, S, FREE_THICKNESS))  # 5.451362
F3_FREE = float(SphereRibbon(S0, S, model=FREE_THICKNESS).densities()["f3"])  # 1.817121
J_FREE = float(rho(S0, S)) ** (1 / 6)  # 1.049115: area stretch of the free-thickness optimum


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    from nemablend.solver.thickness import QUICK, StudyConfig, run_study

    out = tmp_path_factory.mktemp("hstudy")
    cfg = StudyConfig(**QUICK)
    res = run_study(out, cfg)
    return out, cfg, res


def _by_h(rows):
    return {r["h"]: r for r in rows}


def test_quick_study_is_p3_with_explicit_options(quick):
    """The CI run is the P3 discretisation of the full study, and each 3D point's resolved scene records it."""
    from nemablend.solver.study import PointStore
    from nemablend.solver.thickness import point_key

    out, cfg, _ = quick
    assert (cfg.degree3d, cfg.quadrature3d, cfg.start3d) == (3, 4, "lift2d")
    for h in cfg.hs:
        sc = PointStore(out).load(point_key("3d", h))["scene"]["resolved"]
        q = sc["discretisation"]
        assert (q["degree"], q["quadrature"], sc["start"]["kind"], q["kappa"]) == (3, 4, "lift2d", 1000.0), sc


def test_energy_follows_the_free_thickness_model(quick):
    """(a) 3D energy/area is the free-thickness model's, not the paper's.

    Full P3 study: E3d − E_paper = −h Δf1 (Δf1 = f1 paper − f1 free = 0.01274, the cost of the
    constraint det C = 1) to 0.2 % (ratio 1.0003 … 1.0021 at every h), and |E3d − E_free|/A ≤ 3.7e-9
    at h ≤ 0.014, i.e. ≤ 7.6e-3 h³f₃ (the P2 study: 0.042 and 0.23 h³f₃ at h = 0.01, 0.007).
    This quick run (3D size 0.14, 2D 16×15) measured ratios 1.0017 / 1.0010 and |E3d − E_free|/A =
    7.6e-4 / 5.3e-3 h³f₃ at h = 0.01 / 0.007. Tolerances: the paper gap within 2 % of h Δf1;
    |E3d − E_free|/A < 0.02 h³f₃ (4× the quick run's worst; the P2 discretisation fails it).
    """
    _, cfg, res = quick
    rows = _by_h(res["energy"])
    for h in cfg.hs:
        r = rows[h]
        d_free, d_paper = abs(r["3d - 2d-blended-free"]), r["3d - 2d-blended"]
        assert d_paper / (-h * (F1_PAPER - F1_FREE)) == pytest.approx(1.0, abs=0.02), (h, d_paper)
        assert d_free < 0.02 * h ** 3 * F3_FREE, (h, d_free, h ** 3 * F3_FREE)


def test_bending_energy_is_measurable_in_3d(quick):
    """h³f₃ is resolved in 3D: the 3D energy above the stretching minimum h f₁min equals the 2D free
    model's excess (its bending + edge energy) and is a finite fraction of h³f₃.

    Full P3 study: 3D excess / h³f₃ = 0.470 / 0.563 at h = 0.01 / 0.007 against the free model's
    0.472 / 0.562; this quick run 0.478 / 0.583 against 0.479 / 0.578 (0.15 % / 0.9 % apart).
    Tolerance 3 % (the P2 study: 0.51 / 0.79 against 0.47 / 0.56, 9 % / 41 % apart)."""
    _, cfg, res = quick
    rows = _by_h(res["energy"])
    for h in cfg.hs:
        r = rows[h]
        ex3 = r["E/A 3d"] - h * F1_FREE
        ex2 = r["E/A 2d-blended-free"] - h * F1_FREE
        assert ex3 == pytest.approx(ex2, rel=0.03), (h, ex3, ex2)
        assert 0.3 < ex3 / (h ** 3 * F3_FREE) < 1.2, (h, ex3 / (h ** 3 * F3_FREE))


def test_through_thickness_profile_is_modified_kirchhoff_love(quick):
    """(c) φ′(0) = 1/J with J the measured area stretch ≈ ρ^(1/6); the classical φ = x₃ is off by ~5 %.

    Full P3 study: |φ′(0)J − 1| ≤ 1.5e-5 at the curved sample points (≤ 6e-5 flat); this quick run
    ≤ 4.6e-5; the P2 study 2.5e-3. Tolerance 5e-4. J within 1 % of ρ^(1/6) (measured 0.1 %).
    """
    _, _, res = quick
    assert res["profiles"]
    for p in res["profiles"]:
        assert p["phi_prime0"] * p["J"] == pytest.approx(1.0, abs=5e-4), p
        assert p["J"] == pytest.approx(J_FREE, rel=0.01), p
        assert abs(p["phi_prime0"] - 1.0) > 0.03  # the classical profile is not what the slab does
        assert p["dev_kl_free"] < 0.2 * p["dev_classical"]


def test_deformed_thickness_is_the_free_thickness_prediction(quick):
    """(d) 2h′ = 2h/J + ⅔h³(6H² − K)/J³ to 2e-4 relative (this quick run: 1.6e-5 / 8.8e-6; the P2
    study up to 3.7e-4), not the paper's 2h (off by 1 − 1/J ≈ 4.7 %)."""
    _, _, res = quick
    for t in res["thickness"]:
        assert t["thickness_2h_prime"] / t["thickness_pred_free"] == pytest.approx(1.0, abs=2e-4), t
        assert abs(t["thickness_2h_prime"] / t["thickness_pred_paper"] - 1) > 0.03, t


def test_radius_trends(quick):
    """(e) Radii decrease towards their h → 0 limits (R_free = 1.9064, R_paper = 1.8612) as h drops,
    and the 3D radius (common-grid fit Rg) is the free-thickness model's to 3 %.

    Full P3 study: Rg 3D / Rg free 2D − 1 = +0.9 % (h = 0.01) … +0.24 % (0.0035), halving under
    in-plane refinement; this quick run +1.6 % / +1.5 % (its 3D mesh is 0.85 % above the study's).
    The P2 study fails this (Rg 3.369 vs 2.805 at h = 0.01: +20 %)."""
    _, cfg, res = quick
    rows = _by_h(res["radius"])
    h1, h2 = sorted(cfg.hs, reverse=True)[:2]
    for m in ("3d", "2d-blended-free", "2d-blended"):
        R1, R2 = rows[h1][f"Rg {m}"], rows[h2][f"Rg {m}"]
        assert R2 < R1, (m, R1, R2)
        assert R2 > res["reference"]["R_paper"], (m, R2)
    for h in cfg.hs:
        assert rows[h]["Rg 3d"] == pytest.approx(rows[h]["Rg 2d-blended-free"], rel=0.03), rows[h]


def test_rerun_skips_finished_points(quick, capsys):
    """Resumable: a second run loads every point from disk and reproduces the tables."""
    from nemablend.solver.thickness import run_study

    out, cfg, res = quick
    capsys.readouterr()
    res2 = run_study(out, cfg)
    log = capsys.readouterr().out
    assert log.count("done before, skipped") == len(res["energy"]) * len(cfg.models)
    assert "solving" not in log
    assert json.dumps(res2["energy"]) == json.dumps(res["energy"])


@pytest.mark.parametrize("nprocs", [1, 2])
def test_demo_script_reuses_the_quick_points(quick, nprocs):
    """``demos/thickness_study.py --quick`` itself (argument parsing, the collective main, the tables),
    serially and under ``mpirun -n 2``, on the fixture's folder: the script's ``--quick`` must be the
    library's QUICK (every point is found with its settings and skipped, none solved again) and its
    tables the fixture's."""
    from helpers import run_script

    out, cfg, res = quick
    proc = run_script("demos/thickness_study.py", ["--quick", "--out", str(out)], nprocs=nprocs, timeout=600)
    assert proc.stdout.count("done before, skipped") == len(res["energy"]) * len(cfg.models), proc.stdout[-2000:]
    assert "solving" not in proc.stdout
    again = json.loads((out / "results.json").read_text())
    assert json.dumps(again["energy"]) == json.dumps(res["energy"])


def test_rerun_with_other_settings_is_refused(quick):
    """A finished point is never relabelled: rerunning the folder with another 2D size is refused,
    naming the point and the settings that differ, before config.json is rewritten."""
    import dataclasses

    from nemablend.solver.errors import UserError
    from nemablend.solver.thickness import run_study

    out, cfg, res = quick
    before = (out / "config.json").read_text()
    with pytest.raises(UserError, match=r"point 3d_h0\.01 was computed with other settings \(size2d\)"):
        run_study(out, dataclasses.replace(cfg, size2d_fixed=0.05))
    assert (out / "config.json").read_text() == before


@pytest.mark.slow
def test_full_study(tmp_path):
    """The full P3 study (benchmark-sized, ≥ 2 h serial): the committed results' conclusions hold.

    3D → free-thickness at O(h³) (|E3d − E_free|/A < 0.02 h³f₃ once curved; measured ≤ 1.3e-2, at h = 0.0025);
    each 3D refinement changes E/A by < 1 % of the 3D − paper gap (measured ≤ 5.6e-5); the 3D critical
    thickness equals the free-thickness model's within the bisection's tolerance (the published
    brackets overlap: 3D [0.01617, 0.01674], free [0.01609, 0.01670] and [0.01625, 0.01651] on the finer
    mesh; crit_rtol = 5 %), and the paper's model's lies below both (0.0156)."""
    from nemablend.solver.thickness import StudyConfig, run_study

    res = run_study(tmp_path, StudyConfig())
    for r in res["energy"]:
        assert abs(r["3d - 2d-blended-free"]) < 0.05 * abs(r["3d - 2d-blended"])
        if r["h"] <= 0.014:
            assert abs(r["3d - 2d-blended-free"]) < 0.02 * r["h"] ** 3 * F3_FREE, r
    assert res["refinement"]
    for r in res["refinement"]:
        if r["model"] == "3d":
            assert r["dE/abs(E3d-Epaper)"] < 0.01, r
    crit = res["critical"]
    assert crit["3d"]["h_critical"] == pytest.approx(crit["2d-blended-free"]["h_critical"], rel=0.05), crit
    assert crit["2d-blended"]["h_critical"] < min(crit["3d"]["h_critical"], crit["2d-blended-free"]["h_critical"]), crit
    assert np.isfinite(res["slopes"]["energy"]["|E3d - E 2d-blended|/A"])
