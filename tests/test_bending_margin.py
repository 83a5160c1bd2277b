"""Where the reduced bending energy f3 is positive definite in the curvature (``forms.energies.bending_margin``).

References: a symbolic identity (f3 written as the quadratic form whose eigenvalues give the margin),
a brute-force minimum of the real f3 over sampled curvature tensors, and the closed-form criterion on
the paper's optimal metric, derived here: with a² = λ1² = √((1+s)/(1+s0)) and tr C = a² + 1/a² the
margin's parameters are c = −2(1 − s)/(a²(1+s)), d = 4s/(a²(1+s)), e = 6 − 2/a², so the margin is
positive iff |e| < 8, i.e. a² > 1/7: (1 + s)/(1 + s0) > 1/49.
"""
from __future__ import annotations

import numpy as np
import pytest

from nemablend.forms import energies as E

MODELS = (E.AREA_PRESERVING, E.FREE_THICKNESS)


def test_f3_is_the_quadratic_form_of_the_margin_symbolically():
    """f3 (no grad J) = (2/(3J²))[4α p² + 4α r² + e pr + (2α − c) q²] for B = [[p, q], [q, r]] in the
    frame of n, H = (p + r)/2, K = pr − q², â1 = p: sympy simplifies the difference to 0."""
    import sympy as sp

    p, q, r, s0, s, c11, c12, c22 = sp.symbols("p q r s0 s c11 c12 c22", real=True)
    th = sp.symbols("theta", real=True)
    C = sp.Matrix([[c11, c12], [c12, c22]])
    m = sp.Matrix([sp.cos(th), sp.sin(th)])
    for model in MODELS:
        f3 = E.bending_density_f3(C, m, (p + r) / 2, p * r - q ** 2, p, s0, s, model=model)
        a2 = (m.T * C * m)[0, 0]
        J2 = 1 if model == E.AREA_PRESERVING else C.det()
        alpha = 1 / J2
        c = (3 * s * J2 / a2 - s0 * a2 - C.trace()) / (s + 1)
        d = 4 * s * J2 / (a2 * (s + 1))
        e = 6 * alpha + c - d
        form = 2 * (4 * alpha * p ** 2 + 4 * alpha * r ** 2 + e * p * r + (2 * alpha - c) * q ** 2) / (3 * J2)
        assert sp.simplify(f3 - form) == 0, model


@pytest.mark.parametrize("model", MODELS)
def test_margin_is_the_minimum_of_f3_over_curvatures(model):
    """At random metrics, directors and (s0, s) in (−1, 2]²: the minimum of the real f3/|B|² over B —
    the best of 3000 random B, polished by Nelder–Mead on the real f3 — never lies below the margin (by
    more than round-off) and reaches it to 1e-6 relative, negative margins included."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(7)
    seen_negative = 0
    for _ in range(60):
        s0, s = rng.uniform(-0.95, 2.0, size=2)
        A = rng.normal(size=(2, 2))
        C = A @ A.T + 0.05 * np.eye(2)
        if model == E.AREA_PRESERVING:
            C /= np.sqrt(np.linalg.det(C))
        th = rng.uniform(0, np.pi)
        m = np.array([np.cos(th), np.sin(th)])
        margin = float(E.bending_margin(C, m, s0, s, model))
        p, q, r = rng.normal(size=(3, 3000))
        f3 = E.bending_density_f3(C, m, (p + r) / 2, p * r - q ** 2, p, s0, s, model)
        quotient = f3 / (p ** 2 + r ** 2 + 2 * q ** 2)
        sampled = float(quotient.min())
        assert sampled >= margin - 1e-12 * max(1.0, abs(margin)), (s0, s, margin, sampled)

        def rq(v):
            return float(E.bending_density_f3(C, m, (v[0] + v[2]) / 2, v[0] * v[2] - v[1] ** 2, v[0], s0, s, model)
                         / (v[0] ** 2 + v[2] ** 2 + 2 * v[1] ** 2))

        k = int(quotient.argmin())
        best = minimize(rq, [p[k], q[k], r[k]], method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-14,
                                                                              "maxiter": 4000}).fun
        assert best >= margin - 1e-10 * max(1.0, abs(margin)), (s0, s, margin, best)
        assert best - margin <= 1e-6 * max(1.0, abs(margin)), (s0, s, margin, best)
        seen_negative += margin < 0
    assert seen_negative > 0  # the random metrics include indefinite cases


def test_margin_on_the_optimal_metric():
    """The paper's model: positive definite on its optimal metric iff (1 + s)/(1 + s0) > 1/49 (module
    doc), checked on a 120 × 120 grid of (−0.99, 2]² away from the boundary (±2 % in the ratio); it
    fails only at strong heating (s ≤ −0.94 on this range). The free-thickness model: positive on its
    optimal metric on the whole grid."""
    m = np.array([1.0, 0.0])
    grid = np.linspace(-0.99, 2.0, 120)
    negative = 0
    for s0 in grid:
        for s in grid:
            ratio = (1 + s) / (1 + s0)
            paper = float(E.bending_margin(np.asarray(E.C_optimal(m, s0, s, E.AREA_PRESERVING), float), m, s0, s))
            if abs(ratio * 49 - 1) > 0.02:
                assert (paper > 0) == (ratio > 1 / 49), (s0, s, paper)
            negative += paper < 0
            free = float(E.bending_margin(np.asarray(E.C_optimal(m, s0, s, E.FREE_THICKNESS), float), m, s0, s,
                                          E.FREE_THICKNESS))
            assert free > 0, (s0, s, free)
    assert negative > 0


def test_a_heated_scene_reports_its_margin_and_a_cooled_one_does_not():
    """Only what a scene needs: the 2D summary carries ``bending_margin`` where s < 0 (mild heating of
    the ribbon, s0 = 1/2 → s = −1/2, whose optimal metric has margin 1.82: the converged sheet stays
    positive definite everywhere), and not for s ≥ 0."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = ["domain.length=1.0", "domain.cells=[8, 4]", "h=0.05", "model=2d-blended-free", "solver.verbose=false",
            "output.fields=false", "output.png=false"]
    hot = run.solve(scn.load("ribbon-segment", sets + ["s0=0.5", "s=-0.5"])).summary
    assert hot["converged"], hot["failure"]
    bm = hot["bending_margin"]
    assert bm["negative_area_fraction"] == 0.0 and bm["min_cell_midpoint"] > 0
    m = np.array([1.0, 0.0])
    at_opt = float(E.bending_margin(np.asarray(E.C_optimal(m, 0.5, -0.5, E.FREE_THICKNESS), float), m, 0.5, -0.5,
                                    E.FREE_THICKNESS))
    assert at_opt > 0
    cold = run.solve(scn.load("ribbon-segment", sets)).summary
    assert "bending_margin" not in cold
