"""Cost and accuracy of the 3D slab solver on the sphere ribbon (a benchmark, not a timed test).

For the ribbon (s₀ = 1/2, s = 1) at h = 0.01 it runs configurations

    incompressibility (AL / penalty, κ) × layers × in-plane size × quadrature degree × start

each in its own process (``--run KEY=VALUE ...`` does one and appends a JSON line to
``benchmarks/results/slab3d_bench.jsonl``), and ``--report`` prints the table: dofs, wall time,
Newton iterations, AL updates, energy, fitted radius, constraint residual, and the error of energy
and radius against the finest run of the same length/h. It also prints UFL's automatic quadrature
degree estimate for the energy, residual and Hessian and its cost (points per cell) beside the
chosen degree.

    .venv/bookworm/bin/python benchmarks/bench_slab3d.py --run size=0.1 layers=1 q=2
    .venv/bookworm/bin/python benchmarks/bench_slab3d.py --suite refine      # the refinement study
    .venv/bookworm/bin/python benchmarks/bench_slab3d.py --report
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "slab3d_bench.jsonl"
#: ``degree`` 2 is the value of every record written before the P3 rows (records without the key are P2);
#: ``size2d`` is the 2D mesh size of the lift2d start
DEFAULTS = {"h": 0.01, "L": 3.0, "size": 0.1, "layers": 1, "q": 2, "inc": "al", "kappa": 1000.0, "start": "sphere",
            "mirror": 1, "degree": 2, "size2d": 0.07}

#: named suites (each entry one process; keep each run < 5 min on a shared 2-core machine)
SUITES = {
    "refine": [{"size": s} for s in (0.14, 0.1, 0.07, 0.05)] + [{"size": 0.1, "layers": 2}, {"size": 0.07, "layers": 2}],
    "quadrature": [{"q": q} for q in (2, 3, 4)],
    "incompressibility": [{"kappa": 100.0}, {"kappa": 1e4}, {"inc": "penalty", "kappa": 1e3},
                          {"inc": "penalty", "kappa": 1e4}, {"inc": "penalty", "kappa": 1e5}],
    "starts": [{"start": "flat"}],
    "h005": [{"h": 0.005, "size": s} for s in (0.07, 0.05)],
}
#: P3 (the default discretisation): in-plane size, quadrature, layers, κ (the cell-mean AL's pointwise
#: penalty is κ-dependent) and start, all from the lift2d start unless stated
_P3 = {"degree": 3, "q": 4, "start": "lift2d"}
SUITES["p3"] = ([{**_P3, "size": s} for s in (0.2, 0.14, 0.1)]
                + [{**_P3, "size": 0.14, "q": q} for q in (3, 5)]
                + [{**_P3, "size": 0.14, "layers": 2}, {**_P3, "size": 0.14, "kappa": 1e4},
                   {**_P3, "size": 0.14, "kappa": 300.0}, {**_P3, "size": 0.14, "start": "sphere"}])


def scene_of(c: dict):
    """The scene of one configuration: the ribbon segment [0, L]×[0, 1] in 3D, solved by the one path."""
    from nemablend.solver import scene as scn

    if not int(c["mirror"]):
        raise SystemExit("mirror=0 (prism splits not mirrored below the mid-plane) was measured with the problem API "
                         "before the scene path (records in slab3d_bench.jsonl); scenes always mirror the splits")
    sets = [f"h={c['h']}", f"domain.length={float(c['L'])}", f"domain.size={float(c['size'])}",
            f"discretisation.layers={int(c['layers'])}", f"discretisation.degree={int(c['degree'])}",
            f"discretisation.quadrature={int(c['q'])}", f"discretisation.incompressibility={c['inc']}",
            f"discretisation.kappa={float(c['kappa'])}", f"discretisation.size2d={float(c['size2d'])}",
            f"start.kind={c['start']}", "model=3d", "solver.verbose=false", "output.fields=false", "output.png=false"]
    return scn.load("ribbon-segment", sets)


def run_one(cfg: dict) -> dict:
    """Solve one configuration (in this process, ``solver.run.solve``) and return its record."""
    from mpi4py import MPI

    from nemablend.forms import SphereRibbon
    from nemablend.solver import run

    c = {**DEFAULTS, **cfg}
    s = run.solve(scene_of(c)).summary  # no output folder: the record is the benchmark's
    rib = SphereRibbon(0.5, 1.0, model="free-thickness")
    w, mid = s["wall_time_s"], s["midsurface"]
    its = s["newton_iterations"]
    rec = {"config": c, "dofs": s["dofs"], "ranks": MPI.COMM_WORLD.size, "setup_s": w.get("setup", 0.0) + w.get("mesh", 0.0),
           "solve_s": w.get("solve"), "newton_iterations": its["total"],
           "newton_iterations_per_step": [st["newton_iterations"] for st in its["per_step"]],
           "al_outer": s.get("al_outer_iterations"), "stable": s["stable"], "converged": s["converged"],
           "energy": s["energy"]["total"], "radius": mid.get("sphere_radius"),
           "sphere_rms": mid.get("sphere_rms"), "end_gap": mid.get("end_gap"),
           "constraint_centroid_max": s["constraint_residual"]["max"],
           "detF_L2": s["constraint_residual"]["L2"], "detF_range": [s["det_F"]["pointwise_min"], s["det_F"]["pointwise_max"]],
           "R_h0_free_thickness": rib.R, "timings": {k: w.get(k) for k in ("assemble", "factor_solve", "line_search")}}
    return rec


def ufl_degree_report() -> str:
    """UFL's degree estimates for the slab forms and the points per tetrahedron they imply."""
    import basix
    import ufl
    from ufl.algorithms import estimate_total_polynomial_degree as est
    from ufl.algorithms.apply_algebra_lowering import apply_algebra_lowering
    from ufl.algorithms.apply_derivatives import apply_derivatives

    from mpi4py import MPI

    from nemablend.solver import run
    from nemablend.solver import scene as scn

    # a 1 x 1 segment, size 0.5, 1 layer, P2 (P2 and P3: the same estimates); only its forms are used
    sc = scn.load("ribbon-segment", ["model=3d", "domain.length=1.0", "domain.size=0.5", "discretisation.layers=1",
                                     "discretisation.degree=2", "solver.verbose=false"])
    prob = run.slab_problem(run.resolve(sc), MPI.COMM_WORLD, prefix="est_")
    low = lambda e: apply_derivatives(apply_algebra_lowering(e))  # noqa: E731
    v, du = ufl.TestFunction(prob.V), ufl.TrialFunction(prob.V)
    R = ufl.derivative(prob.W * ufl.dx, prob.u, v)
    H = ufl.derivative(R, prob.u, du)
    degs = {"energy": est(low(prob.W)), "residual": est(low(R.integrals()[0].integrand())),
            "hessian": est(low(H.integrals()[0].integrand()))}
    lines = ["UFL automatic quadrature degree (what FFCx would use without explicit degrees):"]
    for k, dg in degs.items():
        npts = len(basix.make_quadrature(basix.CellType.tetrahedron, min(dg, 30))[1])
        lines.append(f"  {k:9s} degree {dg:3d} -> {npts} points per tetrahedron{' (capped at degree 30)' if dg > 30 else ''}")
    for q in (2, 3, 4, 5):
        lines.append(f"  chosen    degree {q:3d} -> {len(basix.make_quadrature(basix.CellType.tetrahedron, q)[1])} points per tetrahedron")
    prob.destroy()
    return "\n".join(lines)


def report() -> None:
    rows = [json.loads(line) for line in RESULTS.read_text().splitlines() if line.strip()] if RESULTS.exists() else []
    if not rows:
        print("no results yet")
        return
    print(ufl_degree_report())
    groups: dict = {}
    for r in rows:
        r["config"] = c = {**DEFAULTS, **r["config"]}
        groups.setdefault((c["L"], c["h"]), []).append(r)
    for (L, h), rs in groups.items():
        # the reference: the finest AL run of the highest degree (P3 when present: P2 locks, docs/solver3d.md)
        al = [r for r in rs if r["config"]["inc"] == "al"]
        top = max(r["config"]["degree"] for r in al or rs)
        al = [r for r in al or rs if r["config"]["degree"] == top and r["config"]["kappa"] == 1000.0] or al or rs
        fine = min(al, key=lambda r: (r["config"]["size"], r["config"]["layers"], -r["config"]["q"]))
        print(f"\nribbon segment L = {L}, h = {h}: errors against the finest run (P{top}, size {fine['config']['size']}, "
              f"{fine['config']['layers']} layer(s), q {fine['config']['q']})")
        hdr = (f"{'P':>2} {'inc':>7} {'kappa':>7} {'mir':>3} {'layers':>6} {'size':>6} {'q':>2} {'start':>6} {'dofs':>7} {'time s':>7} "
               f"{'its':>5} {'AL':>3} {'energy':>16} {'dE rel':>9} {'R':>8} {'dR rel':>9} {'max|J-1|c':>9}")
        print(hdr)
        for r in sorted(rs, key=lambda r: (r["config"]["degree"], r["config"]["inc"], r["config"]["kappa"], r["config"]["layers"],
                                           -r["config"]["size"], r["config"]["q"])):
            c = r["config"]
            dE = (r["energy"] - fine["energy"]) / fine["energy"]
            dR = (r["radius"] - fine["radius"]) / fine["radius"]
            print(f"{c['degree']:>2} {c['inc']:>7} {c['kappa']:>7.0e} {c['mirror']:>3} {c['layers']:>6} {c['size']:>6} {c['q']:>2} {c['start']:>6} "
                  f"{r['dofs']['u']:>7} {r['setup_s'] + r['solve_s']:>7.1f} {r['newton_iterations']:>5} {r['al_outer']:>3} "
                  f"{r['energy']:>16.10e} {dE:>9.1e} {r['radius']:>8.4f} {dR:>9.1e} {r['constraint_centroid_max']:>9.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", nargs="*", help="one configuration as KEY=VALUE (keys: %s)" % ", ".join(DEFAULTS))
    ap.add_argument("--suite", choices=sorted(SUITES), help="run a named suite, one process per configuration")
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args()
    if a.run is not None:
        cfg = {}
        for kv in a.run:
            k, v = kv.split("=")
            if k not in DEFAULTS:
                raise SystemExit(f"unknown key {k!r}; use {sorted(DEFAULTS)}")
            cfg[k] = type(DEFAULTS[k])(v) if not isinstance(DEFAULTS[k], str) else v
        rec = run_one(cfg)
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            RESULTS.parent.mkdir(parents=True, exist_ok=True)
            with RESULTS.open("a") as f:
                f.write(json.dumps(rec, default=float) + "\n")
            print(json.dumps(rec, default=float))
    elif a.suite:
        for cfg in SUITES[a.suite]:
            args = [f"{k}={v}" for k, v in cfg.items()]
            print(f"--- {a.suite}: {' '.join(args)}", flush=True)
            subprocess.run(["nice", sys.executable, __file__, "--run", *args], cwd=ROOT, check=False)
    if a.report:
        report()


if __name__ == "__main__":
    main()
