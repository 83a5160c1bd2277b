"""Penalty independence of the C0-IP discretisation and the AL constraint treatment (2D solver).

Scene: the clamped cylinder of ``solver.sheet2d.clamped_cylinder`` (isotropic strip, s = s0 = 0,
h = 0.05, exact solution y = cylinder of radius 1, exact energy 0.22525).

Tables printed (and written to benchmarks/results/sheet2d_penalty.json):

1. σ (interior-penalty parameter) → energy error, broken-H2 error, outer loops, for the
   lifted Hessian (default for P2), the lagged C0-IP and the penalty-only baseline (no
   consistency term); ``--curvatures`` selects them.
2. AL penalty κ̂ (relative to 2h) → outer loops, Newton iterations, max|P_Q(det C − 1)|,
   ||det C − 1||_L2, energy error; and the pure penalty (one outer loop, λ = 0) for comparison.

Run: ``nice .venv/bookworm/bin/python benchmarks/bench_sheet2d_penalty.py [--n 8] [--degree 2]``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nemablend.solver.sheet2d import clamped_cylinder  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=8)
    p.add_argument("--degree", type=int, default=2)
    p.add_argument("--skip-al", action="store_true")
    p.add_argument("--skip-penalty", action="store_true")
    p.add_argument("--curvatures", nargs="+", default=["lifted", "c0ip", "penalty"])
    a = p.parse_args()
    out: dict = {"n": a.n, "degree": a.degree, "penalty": [], "al": []}
    print(f"# penalty table: clamped cylinder, P{a.degree}, n = {a.n}")
    print(f"{'variant':>8} {'sigma':>7} {'energy err (rel)':>17} {'H2 err':>10} {'outer':>5} {'Newton':>6} {'stable':>6}")
    for curv in (() if a.skip_penalty else a.curvatures):
        for sig in (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 256.0, 1024.0):
            try:
                r = clamped_cylinder(a.n, a.degree, penalty=sig, curvature=curv, prefix=f"bpen_{curv}_")
            except Exception as err:  # a too small σ may lose coercivity: record it
                print(f"{curv:>8} {sig:7.1f}  failed: {str(err)[:60]}")
                out["penalty"].append({"curvature": curv, "sigma": sig, "failed": str(err)})
                continue
            print(f"{curv:>8} {sig:7.1f} {r['energy_error_rel']:17.3e} {r['H2']:10.3e} {r['outer_loops']:5d} "
                  f"{r['newton_iterations']:6d} {str(r['stable']):>6}", flush=True)
            out["penalty"].append({"curvature": curv, "sigma": sig, **{k: r[k] for k in (
                "energy_error_rel", "H2", "H1", "L2", "outer_loops", "newton_iterations", "stable", "energy")}})
    if not a.skip_al:
        print("\n# AL table: kappa relative to 2h; 'penalty' = one loop with lambda = 0")
        print(f"{'method':>8} {'kappa':>8} {'outer':>5} {'Newton':>6} {'max|PQ g|':>10} {'|g|_L2':>10} {'energy err':>11}")
        # "AL": multiplier updates until the constraint holds; "penalty": λ = 0 and no update (one
        # outer loop, constraint not driven to zero); the lag tolerance is kept, so loops continue
        # only for the lagged moment
        runs = [("AL", {"prefix": "bal_"}), ("penalty", {"prefix": "bpen_only_", "al_tol": float("inf")})]
        for method, kwargs in runs:
            for kap in (10.0, 100.0, 1000.0, 1e4, 1e5):
                try:
                    r = clamped_cylinder(a.n, a.degree, al_kappa=kap, **kwargs)
                except Exception as err:
                    print(f"{method:>8} {kap:8.0e}  failed: {str(err)[:90]}", flush=True)
                    out["al"].append({"method": method, "kappa": kap, "failed": str(err)})
                    continue
                c = r["constraint"]
                print(f"{method:>8} {kap:8.0e} {r['outer_loops']:5d} {r['newton_iterations']:6d} "
                      f"{c['projected_max']:10.2e} {c['l2']:10.2e} {r['energy_error_rel']:11.3e}", flush=True)
                out["al"].append({"method": method, "kappa": kap, "constraint": c,
                                  **{k: r[k] for k in ("outer_loops", "newton_iterations", "energy_error_rel",
                                                       "H2", "time_solve")}})
    tag = ("" if not a.skip_penalty else "_al") + ("" if not a.skip_al else "_sigma") \
        + ("" if a.curvatures == ["lifted", "c0ip", "penalty"] else "_" + "_".join(a.curvatures))
    path = Path(__file__).resolve().parent / "results" / f"sheet2d_penalty_P{a.degree}_n{a.n}{tag}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))
    print(f"\nwritten {path}")


if __name__ == "__main__":
    main()
