"""The CI-sized stress sweep (benchmarks/bench_stress.py --quick): cooling and heating, near −1, a single
continuation jump, both 2D models on the ribbon segment, one 3D slab run (heating, P2, flat start) and
one disk run (the cone). Every run ends converged and certified or failed with a classified diagnosis;
zero converged runs fail the independent checks (the residual re-assembled and the Hessian
re-factorised agree with the reported certificate; the energy's parts add up; the energy is at least a
lower bound valid for every state: h f₁,min × area in 2D, 3ρ^{-1/3}V(1 − rms(J − 1)) for the slab,
with det F > 0). 70 s serial here (10 runs; the heated near −1 ribbon of the area-preserving model,
a diagnosed failure after its continuation halves the step, takes about half of it). Besides, without
solves (1 s): ``--skip-done`` against the stored results and ``--merge`` counting a run once."""
from __future__ import annotations

import sys

from helpers import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))


def test_quick_stress_sweep_has_no_wrong_answer():
    import bench_stress

    rows = bench_stress.sweep(bench_stress.QUICK, log=lambda s: None)
    assert len(rows) == 10
    for r in rows:
        assert r["outcome"] not in ("wrong", "crashed", "refused", "skipped"), r
        if r["outcome"].startswith("failed"):
            assert r["outcome"] != "failed: other" and r["reason"], r
        else:
            assert r["recheck"]["consistent"] and r["outcome"] in ("stable", "unstable"), r
            assert r["energy"] >= r["lower_bound"] * (1 - 1e-6), r
    # the cooling runs all converge (the closed-form zone exists there and both starts reach it)
    assert all(not r["outcome"].startswith("failed") for r in rows if r["region"] == "cooling"), rows
    # the slab and the cone converge (heating: no closed form, only the lower bounds); the slab stays
    # uninverted and its bound is the free body's 3ρ^{-1/3}V less the constraint's rms slack
    slab = next(r for r in rows if r["family"] == "ribbon-3d")
    assert slab["outcome"] in ("stable", "unstable") and slab["det_F_min"] > 0, slab
    cone = next(r for r in rows if r["family"] == "disk")
    assert cone["outcome"] in ("stable", "unstable") and not cone["flat"], cone


RAW = ROOT / "benchmarks" / "results" / "stress" / "raw"
STORED = ["full-a.json", "full-b-last1.json", "full-c-last3.json", "full-d-last2.json"]


def test_skip_done_runs_exactly_what_the_stored_sweep_did_not():
    """FULL is 226 runs (by hand: 3D 4 x 3; disks 3 + 1 + 2; ranks 2 x 2 x 3 + 3 + 3; meshes 2 x 6 x 3;
    2D 2 x 11 + 2 x 11 x 3 x 2) and the four stored files ran 177 of them (docs/stress.md): 49 are left,
    and the cone on 3 ranks brings its rank-1 run back (its reference must be the same code). No solve."""
    import bench_stress as bs

    assert sum(1 for _ in bs.runs(bs.FULL)) == 12 + 6 + 18 + 36 + 22 + 132
    done = bs.done_rows([str(RAW / f) for f in STORED])
    assert len(done) == 177
    todo = bs.pending(bs.FULL, done)
    have = {bs.run_key(r) for r in done}
    new = [r for r in todo if bs.run_key(r) not in have]
    assert len(new) == 49 and len(todo) == 50
    by_family = {f: sum(r["family"] == f for r in new) for f in ("ribbon-2d", "ribbon-mesh", "ranks")}
    assert by_family == {"ribbon-2d": 29, "ribbon-mesh": 19, "ranks": 1}
    again = [r for r in todo if bs.run_key(r) in have]
    assert [(r["scene"], r["ranks"]) for r in again] == [("cone", 1)]
    # an identity resolves the scene's defaults: the stored cone rows name the model the grid left open
    assert all(r["model"] == "2d-blended" for r in todo if r["scene"] == "cone")


def test_sweep_skips_done_runs_and_merge_counts_a_run_once(tmp_path):
    import json

    import bench_stress as bs

    grid = [bs.block("t", "ribbon-segment", models=["3d"], actuations=[(0.5, 1.0)], hs=[0.1, 0.2], starts=["flat"],
                     meshes=bs.SLAB)]
    rows = [{**bs.resolved(b, row, sets), "outcome": "stable", "energy": 1.0, "wall_s": 1.0, "region": "cooling"}
            for b, row, sets in bs.runs(grid)]
    assert bs.sweep(grid, log=lambda s: None, done=rows) == []  # both done: nothing runs
    (tmp_path / "a.json").write_text(json.dumps({"rows": rows}))
    (tmp_path / "b.json").write_text(json.dumps({"rows": [{**rows[0], "energy": 2.0}]}))
    assert bs.main(["--merge", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--out", str(tmp_path)]) == 0
    merged = json.loads((tmp_path / "full.json").read_text())["rows"]
    assert sorted(r["energy"] for r in merged) == [1.0, 2.0]  # 2 runs, the later file's row kept
