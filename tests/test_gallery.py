"""Gallery scenes against their closed-form predictions (forms.defects; docs/theory.md, "Defect cones,
spirals and anticones").

The ``cone`` scene (disk with a hole of radius 0.05, azimuthal +1 defect, s₀ = ½ → s = 0, paper's
model, h = 0.01) must lift into a cone whose half-angle, fitted on the mid-surface in the annulus
3√(hR) away from the hole and the rim (0.35 < r < 0.7), is the stretching-optimal metric's,
sin β = λ₁² (54.736°). Tolerance: 0.25° — the measured error on this mesh (size 0.2, P2, 166 Newton
iterations) is −0.078° (it comes from the finite h: the edge layers' bending tilts the flanks), and
the two 2D models must agree since a uniform dilation changes no angle (a disagreement is a bug).
"""
from __future__ import annotations

import json
import math

import pytest

from nemablend.solver import scene as scn

CONE = ["domain.size=0.2", "continuation.step=0.5", "solver.verbose=false", "output.fields=false", "output.png=false"]


@pytest.mark.parametrize("model", ["2d-blended", "2d-blended-free"])
def test_cone_half_angle_is_the_metric_prediction(model):
    from nemablend.solver.run import solve

    s = solve(scn.load("cone", CONE + [f"model={model}"])).summary
    assert s["converged"] and s["stable"] is True and s["flat"] is False, (s["failure"], s["stable"])
    ref = s["reference"]
    assert ref["prediction"]["kind"] == "cone"
    assert ref["prediction"]["half_angle_deg"] == pytest.approx(54.7356103172, abs=1e-9)
    assert ref["annulus"] == pytest.approx([0.35, 0.7])
    assert abs(ref["half_angle_error_deg"]) < 0.25, ref["half_angle_deg"]
    # Gauss-Bonnet on the same run: the ideal cone's curvature is all at the tip, so the annulus carries
    # none, and every circle's 2π − ∮k_g (and the circles' lengths) give the deficit 2π(1 − sin β).
    gb, delta = ref["gauss_bonnet"], ref["prediction"]["deficit"]
    assert delta == pytest.approx(2 * math.pi * (1 - math.sqrt(2 / 3)), rel=1e-12)
    # measured at size 0.2: polyhedral -0.0016 / +0.0024, Gauss-Bonnet of the two circles +0.0028 /
    # +0.0094 (paper's / free-thickness model: at most 0.8 % of Δ); 2 % of Δ bounds the interpolation error of the vertex surface (the piecewise
    # linear instead of the C¹ interpolant gives -0.016): a spread-out curvature (not a cone) fails it
    assert abs(gb["K_integral_polyhedral"]) < 0.02 * delta and abs(gb["K_integral_gauss_bonnet"]) < 0.02 * delta, gb
    # the half-angle tolerance 0.25° is 2π cos β · 0.25° = 1.4 % of Δ; plus the interpolation: 2 %
    # (measured: +0.4 % / +0.6 % from the lengths, at most +1.1 % from ∮k_g)
    for deficit in [gb["deficit_length"], *gb["deficit_kg"]]:
        assert deficit == pytest.approx(delta, rel=0.02), gb
    # the circles' lengths and the fitted angle measure the same computed cone (measured: 2e-4, 3e-5 apart)
    assert abs(gb["deficit_length"] - gb["deficit_of_fitted_angle"]) < 2e-3, gb
    # the stretching is bounded below by h f1min × (meshed area), f1 >= f1min pointwise
    assert s["energy"]["stretching"] >= ref["energy_bound"]["stretching_min"] * (1 - 1e-9)


def test_cone_demo_serial_and_two_ranks(tmp_path):
    """The literate cone demo (a thin layer over the scene) at a small size: the spec's outputs, the
    prediction in the summary, and the same energy on 1 and 2 ranks (solver tolerance)."""
    from helpers import run_demo

    small = ["--size", "0.3", "--h", "0.02", "--set", "director.core_radius=0.15", "--set", "continuation.step=1.0"]
    runs = [run_demo("demos/cone.py", tmp_path / f"np{n}", small, nprocs=n, timeout=900) for n in (1, 2)]
    for s in runs:
        assert s["converged"] and isinstance(s["stable"], bool)
        assert s["reference"]["prediction"]["half_angle_deg"] == pytest.approx(54.7356103172, abs=1e-9)
        assert {"midsurface", "fields", "png"} <= set(s["files"])
    assert abs(runs[0]["energy"]["total"] / runs[1]["energy"]["total"] - 1) < 1e-8


ALPHA_FLAT = 42.10103037316514  # arctan(λ1), s0 = 1/2, s = 0 (forms.defects.alpha_flat_deg; checked below)
SPIRAL = ["domain.size=0.2", "continuation.step=0.5", "solver.verbose=false", "output.fields=false",
          "output.png=false", "model=2d-blended-free"]


def test_spiral_flat_at_alpha_flat_is_the_stretching_minimum():
    """At tan α = λ1 the optimal metric is flat: the planar log-spiral map has f1 = f1min everywhere
    and no bending, the global minimum for every h (f3 >= 0). The run must end flat (its own
    detection), certified stable (no negative eigenvalue), with the energy h f1min × (meshed area)
    up to the discretisation: the map is not in the P2 space (measured at size 0.2:
    E/(h f1min A) − 1 = 3.9e-6, of which 1.5e-6 is the C0 interior penalty); 2e-5 is 5× that and half
    the excess of the shallow buckled state the paper's model reached on this mesh (3.8e-5)."""
    from nemablend.forms.defects import alpha_flat_deg
    from nemablend.solver.run import solve

    assert alpha_flat_deg(0.5, 0.0) == pytest.approx(ALPHA_FLAT, abs=1e-12)
    s = solve(scn.load("spiral", SPIRAL + [f"director.alpha_deg={ALPHA_FLAT!r}"])).summary
    assert s["converged"] and s["flat"] is True, (s["failure"], s["midsurface"])
    assert s["stable"] is True and s["negative_eigenvalues"] == 0
    ref = s["reference"]
    assert ref["prediction"]["kind"] == "flat"
    bound = ref["energy_bound"]["stretching_min"]
    assert 0 <= s["energy"]["total"] / bound - 1 < 2e-5, s["energy"]
    assert abs(ref["gauss_bonnet"]["deficit_length"]) < 2e-3  # flat: every circle has length 2π × radius


def test_spiral_paper_model_is_flat_at_alpha_flat():
    """The paper's model at α_flat (size 0.4, h = 0.03): flat as the metric predicts (z_span ~1e-18
    measured), certified stable, with the energy above h f1min × (meshed area) and within 1e-4 of it.
    With the earlier pointwise AL penalty this run left the flat state for a shallow 2-fold one
    (z_span 0.016, docs/gallery.md); the cell-mean penalty's fixed point does not depend on κ."""
    from nemablend.solver.run import solve

    sets = ["domain.size=0.4", "h=0.03", "continuation.step=0.5", "solver.verbose=false", "output.fields=false",
            "output.png=false", "model=2d-blended"]
    s = solve(scn.load("spiral", sets + [f"director.alpha_deg={ALPHA_FLAT!r}"])).summary
    assert s["converged"] and s["flat"] is True and s["stable"] is True, (s["failure"], s["midsurface"])
    bound = s["reference"]["energy_bound"]["stretching_min"]
    assert 0 <= s["energy"]["total"] / bound - 1 < 1e-4, (s["energy"], bound)


def test_spiral_30_half_angle_is_the_metric_prediction():
    """α = 30° (well below α_flat): a cone with sin β = c_θθ = λ1² cos²α + λ1⁻² sin²α (66.716°), fitted
    on 0.35 < r < 0.7 as for the cone scene, same tolerance 0.25°; the deficit from the circles'
    lengths within 3 % of 2π(1 − c_θθ) (0.25° of β is 2.1 % of Δ here)."""
    from nemablend.solver.run import solve

    s = solve(scn.load("spiral", SPIRAL + ["director.alpha_deg=30"])).summary
    assert s["converged"] and s["stable"] is True and s["flat"] is False, (s["failure"], s["stable"])
    ref = s["reference"]
    assert ref["prediction"]["half_angle_deg"] == pytest.approx(66.71627, abs=1e-4)
    assert abs(ref["half_angle_error_deg"]) < 0.25, ref["half_angle_deg"]
    assert ref["gauss_bonnet"]["deficit_length"] == pytest.approx(ref["prediction"]["deficit"], rel=0.03)


def test_spiral_demo_serial_and_two_ranks(tmp_path):
    """The spiral sweep demo at a tiny size (two α, one per model): its outputs (spiral.json,
    spiral.png, one summary per run), every run converged, the predictions of the table against
    the closed form, and the same energies and angles on 1 and 2 ranks (solver tolerance, 1e-8)."""
    from helpers import run_script

    lam1 = (1.0 / 1.5) ** 0.25  # ρ^(1/4), ρ = (1 + s)/(1 + s0), s0 = 1/2, s = 0 (docs/theory.md)
    tiny = ["--size", "0.4", "--h", "0.03", "--alphas", "30", "--free-alphas", "flat"]
    tables = []
    for n in (1, 2):
        out = tmp_path / f"np{n}"
        run_script("demos/spiral.py", ["--out", str(out), *tiny], nprocs=n, timeout=900)
        assert (out / "spiral.png").stat().st_size > 0
        table = json.loads((out / "spiral.json").read_text())
        assert [(r["model"], r["alpha_deg"]) for r in table["runs"]] == [("2d-blended", 30.0),
                                                                         ("2d-blended-free", ALPHA_FLAT)]
        for r in table["runs"]:
            assert r["converged"] and r["failure"] is None, r["failure"]
            run_dir = out / f"{r['model']}-alpha{r['alpha_deg']:.3f}"
            assert json.loads((run_dir / "summary.json").read_text())["ranks"] == n
        tables.append(table)
    cone, flat = tables[0]["runs"]
    a = math.radians(30.0)
    assert cone["predicted"]["half_angle_deg"] == pytest.approx(
        math.degrees(math.asin(lam1 ** 2 * math.cos(a) ** 2 + math.sin(a) ** 2 / lam1 ** 2)), abs=1e-9)
    # measured at this h and mesh: 67.022° against 66.716° (the thick sheet's edge layers); 0.5° bounds it
    assert abs(cone["half_angle_deg"] - cone["predicted"]["half_angle_deg"]) < 0.5
    assert flat["flat"] is True and flat["predicted"]["kind"] == "flat"
    for r1, r2 in zip(*(t["runs"] for t in tables)):
        for key in ("total", "stretching", "bending"):
            assert r1["energy"][key] == pytest.approx(r2["energy"][key], rel=1e-8, abs=1e-14), key
        for key, tol in (("half_angle_deg", 1e-8), ("K_integral_annulus", 1e-8), ("deficit_length", 1e-8)):
            if r1[key] is None:
                assert r2[key] is None
            else:
                # the circle-based deficit interpolates the gathered vertices in a fixed (lexicographic)
                # order, so the partition does not enter (it did: 1e-5 apart on 1 and 2 ranks before)
                assert abs(r1[key] - r2[key]) <= tol * max(abs(r1[key]), 1.0), (key, r1[key], r2[key])


def test_heated_ribbon_demo_curves_towards_its_negative_K_metric(tmp_path):
    """``demos/heated_ribbon_study.py --quick`` (``ribbon-heated``: s₀ = ½ → s = 0.2, a uniform target
    metric of K < 0, K = ρ^(−1/6)(λ₁² − λ₁⁻²) = −0.2321 for the free-thickness model, docs/theory.md;
    h = 0.02, size 0.1), serially and on 2 ranks: the sheet leaves the plane into a state whose
    interior K_h has the metric's sign and approaches it, with small mean curvature (the bending
    optimum prefers H = 0), and c₃ stays below the pointwise bending optimum f₃* there (the metric is
    not yet reached: 0.65 of K). Measured: K_h/K = 0.652, H_rms/√(−K) = 0.074, c₃ = 0.461 against
    f₃* = 0.598; the h-study (docs/validation.md) shows K_h/K rising to 0.92 at h = 0.01. Bounds:
    K_h/K in (0.5, 1] (a flat or spherical state fails), H_rms/√(−K) < 0.2; the same energy on 1 and
    2 ranks (1e-8 relative, the Newton tolerance)."""
    from helpers import run_script

    E = {}
    for nprocs in (1, 2):
        out = tmp_path / f"np{nprocs}"
        run_script("demos/heated_ribbon_study.py", ["--quick", "--out", str(out)], nprocs=nprocs, timeout=900)
        res = json.loads((out / "results.json").read_text())
        assert (out / "c3.png").is_file() and (out / "tables.md").is_file()
        (p,) = res["points"]
        assert p["converged"] and p["stable"] is True and p["flat"] is False, p
        assert 0.5 < p["K_ratio"] <= 1.0 and p["H_rms_over_sqrt_minus_K"] < 0.2, p
        assert res["predictions"]["2d-blended-free"] == pytest.approx(0.5984540805644, rel=1e-10)
        assert p["c3"] < res["predictions"]["2d-blended-free"]
        E[nprocs] = p["E"]
    assert E[2] == pytest.approx(E[1], rel=1e-8)


def test_anticone_demo_folds_into_a_two_fold_econe(tmp_path):
    """``demos/anticone.py --quick`` (``anticone``: radial +1 defect, s₀ = ½ → s = 0, excess angle
    ε = 2π(λ₁⁻² − 1) = 1.4121; free-thickness model, h = 0.04, size 0.2), serially and on 2 ranks.
    Independent references: the excess angle from λ₁ = ρ^(1/4); the sheet's energy between the two
    bounds of docs/theory.md — above the stretching minimum h f₁min|S| and below it plus the bending
    of the isometric 2-fold e-cone (an admissible state; ∫κ_g² = 5.460 from econe_elastica); two folds
    (the e-cone ground state); the generators' largest latitude below the thin limit's 32.98°, and
    above 20°: the sweep measured 25.6° at h = 0.04 (size 0.1) and 30.4° at h = 0.01
    (docs/gallery.md), so a flat or barely folded sheet fails. The same energy on 1 and 2 ranks (1e-8 relative, the Newton tolerance).
    The 3-fold branch, solved in its D_3 class: 3 folds, a minimum within the class, critical on the
    full space, with the literature's 2(n − 2) = 2 unstable directions, above the 2-fold state's energy
    and below the ideal 3-fold e-cone's bound (∫κ_g² = 15.339)."""
    from helpers import run_script

    lam1 = (1.0 / 1.5) ** 0.25
    E = {}
    for nprocs in (1, 2):
        out = tmp_path / f"np{nprocs}"
        run_script("demos/anticone.py", ["--quick", "--out", str(out)], nprocs=nprocs, timeout=900)
        table = json.loads((out / "anticone.json").read_text())
        assert (out / "anticone.png").stat().st_size > 0
        assert (out / "anticone_branches.png").stat().st_size > 0
        r, b3 = table["runs"]
        assert r["converged"] and r["stable"] is True and r["flat"] is False, r["failure"]
        assert b3["start"] == "class-3" and b3["converged"] and b3["n_folds"] == 3, b3["failure"]
        assert b3["symmetry"]["class_stable"] is True and b3["symmetry"]["index"] == 2
        assert b3["symmetry"]["full_residual"] < 1e-9 and b3["stable"] is False
        assert table["predicted"]["s=0"]["n=3"]["kappa_g2"] == pytest.approx(15.339, abs=1e-3)
        assert r["excess_energy"] < b3["excess_energy"] < b3["bending_ideal"]
        assert r["excess"] == pytest.approx(2 * math.pi * (lam1 ** -2 - 1), rel=1e-12)
        assert table["predicted"]["s=0"]["n=2"]["kappa_g2"] == pytest.approx(5.460, abs=1e-3)
        assert r["n_folds"] == 2
        assert 20.0 < r["latitude_max_deg"] < r["latitude_max_predicted_deg"] == pytest.approx(32.977, abs=1e-3)
        assert 0 < r["excess_energy"] < r["bending_ideal_2fold"], (r["excess_energy"], r["bending_ideal_2fold"])
        assert r["stretching_excess"] > 0
        E[nprocs] = (r["energy"]["total"], b3["energy"]["total"])
    assert E[2] == pytest.approx(E[1], rel=1e-8)


def test_spiral_demo_takes_s_from_the_scene():
    """``demos/spiral.py --set s=0.25`` (or ``--s 0.25``): α_flat ('flat' in the α list), the table's
    s and the flat-window estimate are those of s = 1/4, not the default s = 0. Reference: the closed
    form tan α_flat = λ1 = ρ^(1/4), ρ = (1 + s)/(1 + s0) (docs/theory.md); no solve."""
    import importlib.util
    from pathlib import Path

    from nemablend.forms.defects import alpha_flat_deg

    path = Path(__file__).resolve().parents[1] / "demos" / "spiral.py"
    spec = importlib.util.spec_from_file_location("spiral_demo", path)
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    lam1 = (1.25 / 1.5) ** 0.25
    flat_ref = math.degrees(math.atan(lam1))  # 43.6947°
    for overrides, kw in ((["s=0.25"], {}), ([], {"s": 0.25}), (["s=0.25"], {"s": 0.0})):
        s0, s = demo.scene_orders(overrides, **kw)
        assert (s0, s) == (0.5, 0.25)
        flat = alpha_flat_deg(s0, s)
        assert flat == pytest.approx(flat_ref, abs=1e-12)
        assert demo.parse_alphas("flat,flat+5,60", flat) == pytest.approx([flat_ref, flat_ref + 5, 60.0], abs=1e-12)
    assert demo.scene_orders([]) == (0.5, 0.0)
    # the window in degrees is Δmax / |dΔ/dα| with |dΔ/dα| = 2π(λ1⁻² − λ1²) sin 2α_flat (per radian)
    win = demo.flat_window(0.01, flat_ref, s0=0.5, s=0.25)
    slope = 2 * math.pi * (lam1 ** -2 - lam1 ** 2) * math.sin(2 * math.radians(flat_ref)) * math.pi / 180
    assert win["alpha_deg"] == pytest.approx(win["deficit"] / slope, rel=1e-12)
    assert win["alpha_deg"] != pytest.approx(demo.flat_window(0.01, flat_ref)["alpha_deg"], rel=1e-3)
