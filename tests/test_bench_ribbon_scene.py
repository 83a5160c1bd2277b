"""The 2D ribbon benchmarks build their problems from scenes: the scenes they build (no solve here).

bench_sheet2d_ribbon.py is resumable: a stored row is skipped by its (model, nx, ny, h), so the scene
it builds for (model, ny) must have the cells the stored rows were computed on (the rows of
benchmarks/results/sheet2d_ribbon/points.jsonl were written by the earlier script, which built the
mesh itself). bench_newton.py's variants are ``--set solver.newton.KEY=VALUE`` overrides: each value
must reach the scene (and the Newton's options) unchanged, and a dropped variant must be refused
before anything is built.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ribbon_scenes_have_the_stored_rows_cells():
    br = _load("bench_sheet2d_ribbon")
    rows = [json.loads(line) for line in (ROOT / "benchmarks/results/sheet2d_ribbon/points.jsonl").read_text().splitlines()
            if line.strip()]
    seen = {(r["model"], r["ny"]): r["nx"] for r in rows}
    assert len(seen) >= 4  # both models, several meshes
    for (model, ny), nx in seen.items():
        sc = br.ribbon_scene(model, ny, 0.01, 1500)
        assert sc.domain.cells == [nx, ny], (model, ny)
        assert sc.model == f"2d-{model}" and sc.domain.length == "full"
        assert sc.discretisation.curvature == "lifted" and sc.solver.max_it == 1500


def test_newton_variants_reach_the_scene_and_the_newton_options():
    from nemablend.solver.newton import NewtonOptions

    bn = _load("bench_newton")
    names = {f.name for f in dataclasses.fields(NewtonOptions)}
    for variant, opts in bn.VARIANTS.items():
        sc = bn.variant_scene("blended", variant, 40, 4, 0.01)
        assert sc.solver.newton == opts, variant  # 1e30, True, 6: unchanged through --set's TOML
        assert sc.domain.cells == [40, 4] and sc.start.kind == "sphere" and sc.solver.max_it == 2000
        no = NewtonOptions(**sc.solver.newton)
        for k, v in opts.items():
            assert k in names and getattr(no, k) == v
    assert bn.VARIANTS["default"] == {}
    assert bn.variant_scene("blended-free", "geo_free", 40, 4, 0.01).solver.newton["geodesic_ratio"] == 1e30


@pytest.mark.parametrize("variant", ["old", "scaled", "scaled_zone", "nonsense"])
def test_dropped_or_unknown_variants_are_refused_before_any_solve(variant, capsys):
    bn = _load("bench_newton")
    with pytest.raises(SystemExit) as err:
        bn.main(["--nx", "40", "--ny", "4", "--variants", f"default,{variant}"])
    assert err.value.code == 2
    msg = capsys.readouterr().err
    assert variant in msg and ("5258922" in msg if variant in bn.DROPPED else "choose from" in msg)


@pytest.mark.slow
def test_ribbon_series_reproduces_a_stored_row(tmp_path, monkeypatch):
    """The cheapest stored row (free-thickness model, 44 × 4, h = 0.01; written by the earlier script,
    which built the mesh, the support and the problem itself) from the scene path (~15 s serial).

    Tolerances: the Newton stops at |R| <= 1e-10, so the energy (stationary) agrees to round-off and
    the state, hence R and the shape error, to ~1e-9 (measured: 3e-16, 2e-9, 2e-9)."""
    br = _load("bench_sheet2d_ribbon")
    stored = next(r for r in (json.loads(line) for line in
                              (ROOT / "benchmarks/results/sheet2d_ribbon/points.jsonl").read_text().splitlines()
                              if line.strip())
                  if (r["model"], r["ny"], r["h"]) == ("blended-free", 4, 0.01))
    monkeypatch.setattr(br, "OUT", tmp_path / "points.jsonl")
    br.series("blended-free", 4, [0.01], 1500)
    (row,) = br.load()
    assert (row["nx"], row["dofs"], row["start"], row["stable"]) == (stored["nx"], stored["dofs"], "sphere", True)
    assert row["energy"] == pytest.approx(stored["energy"], rel=1e-11)
    assert row["f1_exact"] == pytest.approx(stored["f1_exact"], rel=1e-14)  # the closed form, from the summary
    assert row["f3A_exact"] == pytest.approx(stored["f3A_exact"], rel=1e-14)
    for k in ("R", "shape_rms", "egregium_l2_y<0.9"):
        assert row[k] == pytest.approx(stored[k], rel=1e-7), k
    assert row["constraint"]["l2"] == pytest.approx(stored["constraint"]["l2"], rel=1e-7)
