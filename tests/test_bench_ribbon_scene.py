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
