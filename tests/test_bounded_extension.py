"""The paper's stretching density off its constraint: the discrete model's bounded extension.

The paper's f₁ = 2{1 + [tr C + s₀ m·Cm + s/(m·Cm)]/(s + 1)} holds on det C = 1. For s < 0 it is unbounded
below off the constraint (s/(m·Cm) → −∞ as m·Cm → 0), and the 2D sheet's augmented Lagrangian, whose
constraint holds in cell means only, then had no inner minimum: the stress sweep's nine failures (the
area-preserving model heated from s₀ = 0 to s = −0.9, stuck at s ≈ −0.6 with a negative pivot no shift
removes). The sheet minimises the bounded extension (``stretching_density_f1(..., bounded=True)``),
which equals f₁ on det C = 1 and is the paper's formula itself for s ≥ 0.
"""
from __future__ import annotations

import numpy as np
import pytest

from nemablend.forms.energies import AREA_PRESERVING, min_stretching_density, stretching_density_f1


def _random_spd(rng, det_one: bool):
    a = rng.normal(size=(2, 2))
    C = a @ a.T + 0.05 * np.eye(2)
    return C / np.sqrt(np.linalg.det(C)) if det_one else C


def test_bounded_extension_equals_the_paper_where_it_holds_and_is_bounded_below():
    """On det C = 1 (any s) and for s ≥ 0 (any C) the bounded density is the paper's to round-off; for
    s < 0 it is ≥ 2 for every C (the proof in its docstring), while the paper's goes to −∞ along
    C = diag(a, 1), a → 0."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        s0, s = rng.uniform(-0.95, 2.0), rng.uniform(-0.95, 2.0)
        th = rng.uniform(0, np.pi)
        m = np.array([np.cos(th), np.sin(th)])
        C1 = _random_spd(rng, det_one=True)
        assert stretching_density_f1(C1, m, s0, s, bounded=True) == pytest.approx(
            stretching_density_f1(C1, m, s0, s), rel=1e-12)
        C = _random_spd(rng, det_one=False)
        if s >= 0:
            assert stretching_density_f1(C, m, s0, s, bounded=True) == pytest.approx(
                stretching_density_f1(C, m, s0, s), rel=1e-12)
        else:
            assert stretching_density_f1(C, m, s0, s, bounded=True) >= 2 - 1e-12
    m = np.array([1.0, 0.0])
    paper = [stretching_density_f1(np.diag([a, 1.0]), m, 0.0, -0.6) for a in (1.0, 0.1, 0.01)]
    assert paper[0] == pytest.approx(9.0) and paper[2] < paper[1] < 0  # 9, -22.5, -293


def test_heating_the_paper_model_below_minus_six_tenths_converges(tmp_path):
    """The sweep's reproducer (ribbon segment 3 × 1 on 12 × 4 cells, h = 0.05, s₀ = 0 → s = −0.9 in one
    continuation step): it stopped at s = −0.59 with the shift limit; now it reaches s = −0.9, certified
    stable, with its energy above the lower bound h f₁,min |S| (f₁ ≥ f₁,min pointwise on the constraint,
    an independent closed form; the discrete constraint holds in cell means, so 1e-4 relative slack)."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sc = scn.load("ribbon-segment", ["model=2d-blended", "s0=0", "s=-0.9", "h=0.05", "domain.cells=[12, 4]",
                                     "continuation.step=1.0", "solver.verbose=false", "output.fields=false",
                                     "output.png=false"])
    s = run.solve(sc, tmp_path / "flat").summary
    assert s["converged"] and s["stable"], s["failure"]
    bound = 0.05 * float(min_stretching_density(0.0, -0.9, AREA_PRESERVING)) * 3.0
    assert s["energy"]["total"] > bound * (1 - 1e-4), (s["energy"], bound)
    assert s["constraint_residual"]["projected_max"] <= 1e-9
    # near its optimal metric (margin 2.56 there) the converged sheet's f3 stays positive definite
    assert s["bending_margin"]["negative_area_fraction"] == 0.0 and s["bending_margin"]["min_cell_midpoint"] > 0
    # the same state read back as an interpolated surface leaves the metric and runs off (docs/stress.md):
    # the failure says where f3 lost its definiteness (measured: 99 % of the sheet, min f3/|B|² = −12.8)
    import dataclasses

    restart = dataclasses.replace(sc, start=dataclasses.replace(sc.start, kind="surface",
                                                                path=str(tmp_path / "flat" / "midsurface.csv")))
    r = run.solve(restart).summary
    assert not r["converged"], "the restart converged: the diagnosis needs another failing case"
    assert r["bending_margin"]["negative_area_fraction"] > 0.5 and "not positive definite" in r["failure"]["diagnosis"]
