r"""Newton iterations on the 2D sphere ribbon: variants of the Newton's options, in one run.

The demo default (the built-in ``ribbon`` scene, as ``demos/sphere_ribbon_2d.py``: the paper's
model and the free-thickness one, h = 0.01, P2 lifted Hessian on 88 × 8 cells, sphere start, for the
paper's model with the analytic zone's multiplier as the AL's first λ, adaptive AL) is solved once
per *variant* — a ``solver.newton`` table of the scene (:data:`nemablend.solver.scene.NEWTON_KEYS`,
the same as ``--set solver.newton.geodesic=true``), solved by :func:`nemablend.solver.run.solve` —
and for each solve the script prints the Newton iterations (total, per AL loop, shifted /
unshifted, accelerated), the wall time of the solve (the summary's ``solve`` phase: without
compilation), the final energy, the sphere-fit radius, the stability certificate (negative pivots
of the unshifted Hessian at the end) and the ratios to the ``default`` variant.

Run (2 ranks, as the demo)::

    mpirun -n 2 python benchmarks/bench_newton.py --out benchmarks/results/newton

``--nx 40 --ny 4`` for a quick look; ``--variants default,geodesic`` to choose; ``--models blended``.
Writes ``results.json`` and ``table.md`` in ``--out``.

Globalisation levers (``benchmarks/results/newton/levers.md``): ``trust`` (a trust region on the
energy instead of the line search, ``trust_region``), ``diag`` (the shift matrix diag(|H_ii|) instead of
the mass matrix, ``shift_metric = "diagonal"``), ``trust_diag`` (both) and ``trust_soft`` (the trust
region with a gentler radius rule, shrink ½, grow ×4). The summary line and the table also count the
rejected steps (line search: no step; trust region: ρ ≤ tr_eta) and the numeric factorisations.

Earlier variants: ``new`` (the zone's multiplier as the first λ) is the scene's start now, so it is
``default`` (the name is still accepted). Two start levers the scene path does not offer were
dropped: ``old`` (λ = 0 as the first multiplier) and ``scaled`` / ``scaled_zone`` (the opened
sphere family with its scale optimised on the first objective, without / with the zone's
multiplier). Their results (``benchmarks/results/newton/report.md``, docs/solvers.md,
docs/performance.md) were measured with the script of commit 5258922 (``git show
5258922:benchmarks/bench_newton.py``), which built the Sheet2D directly; so were the earlier
``geodesic`` / ``extrap`` rows, started at λ = 0.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mpi4py import MPI  # noqa: E402

from nemablend.forms.ribbon import SphereRibbon  # noqa: E402
from nemablend.solver import run as srun  # noqa: E402
from nemablend.solver import scene  # noqa: E402
from nemablend.solver.mpiutils import print0  # noqa: E402
from nemablend.solver.newton import InertiaNewton  # noqa: E402

#: the variants: ``solver.newton`` tables of the scene (``default``: none, the scene's defaults)
VARIANTS: dict[str, dict] = {
    "default": {},
    "geodesic": {"geodesic": True},
    "extrap": {"extrapolate": 6},
    "geo_free": {"geodesic": True, "geodesic_ratio": 1e30},
    "geo_ext": {"geodesic": True, "geodesic_ratio": 1e30, "extrapolate": 6},
    "trust": {"trust_region": True},
    "diag": {"shift_metric": "diagonal"},
    "trust_diag": {"trust_region": True, "shift_metric": "diagonal"},
    "trust_soft": {"trust_region": True, "tr_shrink": 0.5, "tr_grow": 4.0},
}
#: earlier names of variants kept
ALIASES = {"new": "default"}
#: earlier variants the scene path does not offer (measured with the script of commit 5258922)
DROPPED = {"old": "lambda = 0 as the first multiplier", "scaled": "the opened sphere family, scale optimised",
           "scaled_zone": "the opened sphere family with the zone's multiplier"}


def _record(store: list):
    """Wrap InertiaNewton.solve so that every inner solve's history is kept (per AL loop), and
    InertiaNewton._factor to count the numeric factorisations (inertia loop, trust region, certificates)."""
    orig, orig_factor = InertiaNewton.solve, InertiaNewton._factor
    count = [0]

    def solve(self, label: str = ""):
        count[0] = 0
        res = orig(self, label)
        store.append({"label": label, "iterations": res.iterations, "history": res.history,
                      "negative": res.negative_eigenvalues, "stable": res.stable, "factorisations": count[0]})
        return res

    def factor(self):
        count[0] += 1
        return orig_factor(self)

    InertiaNewton.solve, InertiaNewton._factor = solve, factor
    return orig, orig_factor


def _toml(v) -> str:
    """A value as ``--set`` reads it (a TOML value)."""
    return ("true" if v else "false") if isinstance(v, bool) else repr(v)


def variant_scene(model: str, variant: str, nx: int, ny: int, h: float, verbose: bool = False) -> scene.Scene:
    """The built-in ``ribbon`` scene at the demo's settings with the variant's ``solver.newton`` table."""
    sets = [f"model=2d-{model}", f"h={h}", f"domain.cells=[{nx}, {ny}]", 'start.kind="sphere"', "solver.max_it=2000",
            f"solver.verbose={_toml(verbose)}", "output.fields=false", "output.png=false",
            f'name="ribbon-{variant}"']
    sets += [f"solver.newton.{k}={_toml(v)}" for k, v in VARIANTS[variant].items()]
    return scene.load("ribbon", sets)


def run(model: str, variant: str, nx: int, ny: int, h: float, verbose: bool = False) -> dict:
    """One solve of the demo default with the variant's Newton options, by the scene path."""
    store: list = []
    orig = _record(store)
    sc = variant_scene(model, variant, nx, ny, h, verbose)
    comm = MPI.COMM_WORLD
    try:
        with srun.Session(sc, comm) as S:
            s = S.solve().summary
            P = S.problem
            constraint = P.constraint_residual() if P.constrained else None
    finally:
        InertiaNewton.solve, InertiaNewton._factor = orig
    # the scene's start for the paper's model (run._solve_sheet): the zone's multiplier
    lam_start = SphereRibbon(sc.s0, sc.s).zone_multiplier(h) if sc.model == "2d-blended" else None
    loops = []
    for rec in store:
        hist = rec["history"]
        acc = [x for x in hist if x.get("step", 0) > 0]
        loops.append({"iterations": rec["iterations"],
                      "shifted": sum(1 for x in hist if x["shift"] > 0),
                      "unshifted": sum(1 for x in hist if x["shift"] == 0),
                      "rejected": sum(1 for x in hist if x["step"] == 0) + sum(x.get("tr_rejections", 0) for x in hist),
                      "factorisations": rec["factorisations"],
                      "accelerated": sum(1 for x in acc if x.get("accelerated")),
                      "negative_pivots_end": rec["negative"]})
    mid = s["midsurface"]
    out = {"model": model, "variant": variant, "nx": nx, "ny": ny, "h": h, "options": VARIANTS[variant],
           "scene_key": s["scene"]["key"], "converged": s["converged"],
           "start_scale": 1.0, "start_multiplier": lam_start, "start_energy_evaluations": 0, "start_scale_time": 0.0,
           "iterations": s["newton_iterations"]["total"], "loops": loops,
           "shifted": sum(x["shifted"] for x in loops), "unshifted": sum(x["unshifted"] for x in loops),
           "accelerated": sum(x["accelerated"] for x in loops),
           "factorisations": sum(x["factorisations"] for x in loops),
           "rejected": sum(x["rejected"] for x in loops),
           "wall_solve": s["wall_time_s"]["solve"], "timings": s["newton_timings"],
           "energy": s["energy"]["total"], "radius": mid.get("sphere_radius"),
           "end_gap": mid.get("end_gap"), "constraint": constraint,
           "stable": s["stable"], "negative_eigenvalues": s["negative_eigenvalues"],
           "histories": [rec["history"] for rec in store]}
    if not s["converged"]:
        print0(f"[bench_newton] {model} {variant}: FAILED: {s['failure']['reason']}", comm=comm)
    print0(f"[bench_newton] {model:13s} {variant:10s}: {out['iterations']:4d} its "
           f"(loops {[x['iterations'] for x in loops]}, shifted {out['shifted']}, accelerated {out['accelerated']}, "
           f"rejected {out['rejected']}, factorisations {out['factorisations']}), "
           f"solve {out['wall_solve']:.1f} s, E = {out['energy']:.12e}, R = {_fmt(out['radius'], '.5f')}, "
           f"gap {out['end_gap']}, negative pivots {out['negative_eigenvalues']}, stable {out['stable']}", comm=comm)
    return out


def _fmt(x, spec: str) -> str:
    """``x`` formatted, or "flat" for a state no sphere fits (radius None)."""
    return "flat" if x is None else format(x, spec)


def table(rows: list[dict]) -> str:
    lines = ["| model | variant | Newton its | per AL loop | shifted / unshifted | accelerated | rejected | "
             "factorisations | solve s | energy | ΔE vs default | R | neg. pivots | its ratio | time ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ref = next((x for x in rows if x["model"] == r["model"] and x["variant"] == "default"), r)
        lines.append(f"| {r['model']} | {r['variant']} | {r['iterations']} | {[x['iterations'] for x in r['loops']]} | "
                     f"{r['shifted']} / {r['unshifted']} | {r['accelerated']} | {r.get('rejected', '')} | "
                     f"{r.get('factorisations', '')} | {r['wall_solve']:.1f} | "
                     f"{r['energy']:.12e} | {r['energy'] - ref['energy']:+.1e} | {_fmt(r['radius'], '.5f')} | "
                     f"{r['negative_eigenvalues']} | {r['iterations'] / ref['iterations']:.3f} | "
                     f"{r['wall_solve'] / ref['wall_solve']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--models", default="blended,blended-free")
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--h", type=float, default=0.01)
    p.add_argument("--nx", type=int, default=None)
    p.add_argument("--ny", type=int, default=None)
    p.add_argument("--out", default=None)
    p.add_argument("--verbose", action="store_true", help="print every Newton iteration")
    a = p.parse_args(argv)
    variants = []
    for v in a.variants.split(","):
        v = ALIASES.get(v, v)
        if v in DROPPED:
            p.error(f"variant {v!r} ({DROPPED[v]}) is not a scene option; it was measured with the script of "
                    f"commit 5258922 (benchmarks/results/newton/report.md)")
        if v not in VARIANTS:
            p.error(f"unknown variant {v!r}; choose from {', '.join(VARIANTS)}")
        variants.append(v)
    ny = a.ny or max(4, 2 * round(4 * math.sqrt(0.01 / a.h)))  # the demo's default mesh
    nx = a.nx or 2 * round(SphereRibbon(0.5, 1.0).ell * ny / 2)
    rows = [run(m, v, nx, ny, a.h, a.verbose) for m in a.models.split(",") for v in variants]
    tab = table(rows)
    print0("\n" + tab, comm=MPI.COMM_WORLD)
    if a.out and MPI.COMM_WORLD.rank == 0:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "results.json").write_text(json.dumps(rows, indent=1, default=float))
        (out / "table.md").write_text(tab + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
