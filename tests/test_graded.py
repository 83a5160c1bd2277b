"""Graded strips: patterned activation with a flat free-thickness optimum and grad J != 0.

The closed forms of forms/graded.py (planar map, F1, F3 of both free-thickness models) are checked
against independent derivations (finite differences of the map, quadrature of the hand-simplified
f3); the solvers are then checked against them: the 2D free-thickness model's O(h^3) coefficient is
its F3, the relaxed model's is 0, and the 3D slab's is the relaxed model's (the h-study of
docs/validation.md, "Patterned activation", at CI size). And the scene h-study tool (solver/hstudy.py):
its stretching bound, point reuse and refusal.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from nemablend.forms.energies import C_free
from nemablend.forms.graded import SCENES

STRIPS = {"across": SCENES["graded-strip"], "along": SCENES["graded-strip-along"]}


@pytest.mark.parametrize("kind", sorted(STRIPS))
def test_planar_map_realises_the_free_thickness_optimum(kind):
    """grad y^T grad y of the planar map equals C_free(m, s0, s(x)) (central differences, step 1e-5:
    error ~ 1e-10 |y'''|, tolerance 1e-8)."""
    g = STRIPS[kind]
    rng = np.random.default_rng(7)
    x, y = rng.uniform(0, g.length, 20), rng.uniform(0, g.width, 20)
    e = 1e-5
    dx = (g.planar_map(x + e, y) - g.planar_map(x - e, y)) / (2 * e)
    dy = (g.planar_map(x, y + e) - g.planar_map(x, y - e)) / (2 * e)
    G = np.stack([dx, dy], axis=-1)  # (n, 3, 2)
    C = np.einsum("nia,nib->nab", G, G)
    m = np.broadcast_to(g.director(), (len(x), 2))
    np.testing.assert_allclose(C, C_free(m, g.s0, g.s(x)), atol=1e-8)
    assert np.all(g.planar_map(x, y)[:, 2] == 0)


@pytest.mark.parametrize("kind", sorted(STRIPS))
def test_F1_F3_against_the_hand_simplified_forms(kind):
    """At C = C_free (H = K = 0): f3_free = (2/3) J^-4 [|g|^2 + (g.m)^2 (s0 - s(1 + 1/rho))/(s + 1)] and
    f3_relaxed = 0 (its grad J part vanishes identically on C_free); F1 = ∫ 6 rho^(-1/3).
    Closed-form integrals (across: g.m = 0) or scipy's adaptive quadrature (along), to 1e-10."""
    from scipy.integrate import quad

    g = STRIPS[kind]
    W, L, b = g.width, g.length, g.b
    m = g.director()

    def f3(x):
        J, dJ, s = g.J(x), g.dJ(x), g.s(x)
        gm = dJ * m[0]
        return 2 / 3 / J ** 4 * (dJ ** 2 + gm ** 2 * (g.s0 - s * (1 + 1 / g.rho(x))) / (s + 1))

    ref = W * quad(f3, 0, L, epsabs=1e-14, epsrel=1e-13)[0]
    if kind == "across":  # (2/3) ∫ (b/3)^2 (1 + bx)^(-8/3) dx
        ref_closed = W * 2 / 3 * b / 15 * (1 - (1 + b * L) ** (-5 / 3))
        assert ref == pytest.approx(ref_closed, rel=1e-12)
        assert g.F1() == pytest.approx(W * 18 / b * ((1 + b * L) ** (1 / 3) - 1), rel=1e-12)
    p = g.predictions()
    assert p["F3"]["2d-blended-free"] == pytest.approx(ref, rel=1e-10) and ref > 0
    assert abs(p["F3"]["2d-blended-free-relaxed"]) < 1e-14
    assert p["F1"] == pytest.approx(W * quad(lambda x: 6 * g.rho(x) ** (-1 / 3), 0, L, epsrel=1e-13)[0], rel=1e-10)


def test_scene_files_are_the_closed_forms():
    """The built-in scenes graded-strip(-along) are GradedStrip's s(x) and director (same values at 50 points)."""
    from nemablend.forms.expressions import parse_field
    from nemablend.solver import scene as scn

    x = np.linspace(0, 1, 50)
    for name, g in SCENES.items():
        sc = scn.load(name)
        assert sc.s0 == g.s0 and sc.director.kind == "uniform" and sc.director.angle_deg == g.angle_deg
        np.testing.assert_allclose(parse_field(sc.s, name="s").numpy(x, 0 * x), g.s(x), rtol=1e-14)
        assert sc.start.perturbation == 0.0 and sc.discretisation.layers == 2


# ------------------------------------------------------------------ the solvers against the closed forms
def _c3(name: str, **kw) -> tuple[float, dict]:
    from nemablend.solver import hstudy, run
    from nemablend.solver import scene as scn

    base = scn.load(name)
    sc = hstudy.point_scene(base, kw.pop("model"), kw.pop("h"), 1.0, step=0.5)
    sc = dataclasses.replace(sc, domain=dataclasses.replace(sc.domain, size=kw.pop("size")))
    s = run.solve(sc).summary
    assert s["converged"] and s["stable"] and s["flat"], s["failure"]
    F1, A = hstudy.stretching_bound(sc)
    return (s["energy"]["total"] - sc.h * F1) / (sc.h ** 3 * A), s


def test_2d_models_on_the_graded_strip():
    """h = 0.05, 10 x 10 P2 cells: the two free-thickness models differ by F3/A (0.03045) at O(h^3) and the
    relaxed model's own c3 is 0. On one mesh the in-plane states coincide to O(h^2), so the difference
    c3_free - c3_relaxed cancels most of the discretisation error; what remains is the higher-order part
    of c3(h), about linear in h (measured by the h-study on the finer meshes: 7 % at h = 0.1, 2.8 % at
    h = 0.05, 1.6 % at h = 0.035, docs/validation.md): tolerance 5 %.
    The relaxed model's c3 is a discretisation error (C0-IP, O(size^2): 2.3e-3 at size 0.1 and
    6.0e-4 at 0.05 at h = 0.1; 2.6e-3 at size 0.1, h = 0.05): below 15 % of the free model's F3."""
    pred = STRIPS["across"].predictions()["c3_per_area"]
    c_free, _ = _c3("graded-strip", model="2d-blended-free", h=0.05, size=0.1)
    c_rel, _ = _c3("graded-strip", model="2d-blended-free-relaxed", h=0.05, size=0.1)
    scale = pred["2d-blended-free"]
    assert abs((c_free - c_rel) - scale) < 0.05 * scale, (c_free, c_rel)
    assert abs(c_rel - pred["2d-blended-free-relaxed"]) < 0.15 * scale, c_rel


def test_3d_slab_follows_the_relaxed_model():
    """The 3D slab (P3, size 0.25, 2 layers, h = 0.1, exact det F = 1 up to the cell-mean constraint):
    its c3 is the relaxed model's 0, not the free model's 0.0304 (measured -2.8e-4; the h-study shows it
    tends to 0 with the mesh). Tolerance 10 % of the free model's F3: the verdict, not the digits."""
    pred = STRIPS["across"].predictions()["c3_per_area"]
    c3, s = _c3("graded-strip", model="3d", h=0.1, size=0.25)
    assert abs(c3 - pred["2d-blended-free-relaxed"]) < 0.1 * pred["2d-blended-free"], c3
    assert abs(c3 - pred["2d-blended-free"]) > 0.9 * pred["2d-blended-free"]


# ------------------------------------------------------------------ the scene h-study tool
def test_stretching_bound_against_closed_forms():
    """Uniform s on a disk with a hole: 6 rho^(-1/3) pi (1 - r0^2) (free) and (2 + 4/lambda1^2) x area (paper's)."""
    from nemablend.solver import hstudy
    from nemablend.solver import scene as scn

    sc = scn.load("cone")
    r0 = sc.director.core_radius
    F1, A = hstudy.stretching_bound(dataclasses.replace(sc, model="2d-blended-free"))
    rho = (1 + sc.s) / (1 + sc.s0)
    assert A == pytest.approx(math.pi * (1 - r0 ** 2), rel=1e-12)
    assert F1 == pytest.approx(6 * rho ** (-1 / 3) * A, rel=1e-12)
    F1p, _ = hstudy.stretching_bound(sc)
    assert F1p == pytest.approx((2 + 4 / math.sqrt(rho)) * A, rel=1e-12)
    g = STRIPS["across"]
    F1g, Ag = hstudy.stretching_bound(scn.load("graded-strip"))
    assert F1g == pytest.approx(g.F1(), rel=1e-12) and Ag == pytest.approx(1.0, rel=1e-14)


def test_scene_study_reuses_and_refuses(tmp_path):
    """Two 2D points through `nemablend study thickness`: tables, figure and results written; a rerun solves
    nothing; the same folder with another s0 is refused with one line and nothing solved."""
    import subprocess
    import sys

    from helpers import ROOT, clean_env

    cmd = [sys.executable, "-m", "nemablend.solver.cli", "study", "thickness", "graded-strip", "--hs", "0.1", "0.07", "--levels", "1",
                       "--models", "2d-blended-free-relaxed", "--set", "domain.size=0.2", "--out", str(tmp_path / "st")]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=clean_env(), timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    res = json.loads((tmp_path / "st" / "results.json").read_text())
    assert [r["h"] for r in res["points"]] == [0.1, 0.07] and all(r["converged"] for r in res["points"])
    assert (tmp_path / "st" / "tables.md").is_file() and (tmp_path / "st" / "c3.png").is_file()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=clean_env(), timeout=600)
    assert p.returncode == 0 and p.stdout.count("done before, skipped") == 2
    p = subprocess.run(cmd + ["--set", "s0=-0.4"], capture_output=True, text=True, cwd=ROOT, env=clean_env(),
                       timeout=600)
    assert p.returncode == 2 and "computed with other settings" in p.stderr and "Traceback" not in p.stderr


def test_graded_strip_demo(tmp_path):
    """The demo's smoke run (h = 0.1, one coarse level, the three models) serially and on 2 ranks: every
    point converged, the outputs written, the same energies on 1 and 2 ranks (1e-8 relative, the Newton
    tolerance), and the 3D c3 on the relaxed side (|c3| < c3_free / 2 even on this coarse 3D mesh)."""
    from helpers import run_script

    E = {}
    for nprocs in (1, 2):
        out = tmp_path / f"np{nprocs}"
        run_script("demos/graded_strip_study.py", ["--quick", "--scenes", "graded-strip", "--out", str(out)],
                   nprocs=nprocs, timeout=900)
        res = json.loads((out / "graded-strip" / "results.json").read_text())
        assert all(p["converged"] for p in res["points"]) and len(res["points"]) == 3
        assert (out / "graded-strip" / "c3.png").is_file() and (out / "graded-strip" / "tables.md").is_file()
        c3 = {p["model"]: p["c3"] for p in res["points"]}
        assert abs(c3["3d"]) < 0.5 * res["predictions"]["2d-blended-free"], c3
        E[nprocs] = {p["model"]: p["E"] for p in res["points"]}
    for m, e in E[1].items():
        assert E[2][m] == pytest.approx(e, rel=1e-8), m


def test_held_strip_3d_has_the_relaxed_grad_J_energy(tmp_path):
    """The frustrated scene (``graded-strip-held``: the along-gradient strip with its ends held, flat and in
    tension, C ≠ C_free) at h = 0.1 on the study's coarse meshes: the 3D slab's O(h³) coefficient c₃ (F₁
    from the 2D relaxed point's stretching part, h F₁ + O(h⁵)) must be the relaxed model's stress term —
    nearer to it than to 0 (no ∇J term) or to the fibre-normal model's, by a margin. The full study
    (docs/validation.md, "A frustrated scene") gives 3D 0.1406, relaxed 0.1407, fibre-normal 0.2969 on
    these meshes; the independent references are the three models' own c₃, each computed here."""
    from nemablend.solver import hstudy, scene

    cfg = hstudy.SceneStudy(hs=(0.1,), levels=(1.0,), continuation_step=0.5,
                            models=("3d", "2d-blended-free", "2d-blended-free-relaxed"))
    res = hstudy.run_study(tmp_path, scene.load("graded-strip-held"), cfg)
    c3 = {p["model"]: p["c3"] for p in res["points"]}
    assert all(p["converged"] and p["stable"] and p["flat"] for p in res["points"]), res["points"]
    assert 0.1 < c3["2d-blended-free-relaxed"] < 0.6 * c3["2d-blended-free"], c3  # the two 2D models differ
    assert abs(c3["3d"] - c3["2d-blended-free-relaxed"]) < 0.1 * c3["2d-blended-free-relaxed"], c3
    assert abs(c3["3d"]) > 0.5 * c3["2d-blended-free-relaxed"]  # not the model without a ∇J term (c₃ = 0)
    gap = {g["model"]: g["gap_over_h3"] for g in res["gaps"]}
    assert abs(gap[hstudy.NO_GRADJ] - c3["3d"]) < 1e-12
