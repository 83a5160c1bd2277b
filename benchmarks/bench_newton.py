r"""Newton iterations on the 2D sphere ribbon: the old settings against the new ones, in one run.

The demo default (``demos/sphere_ribbon_2d.py``: the paper's model and the free-thickness one,
h = 0.01, P2 lifted Hessian on 88 × 8 cells, sphere start, adaptive AL) is solved once per
*variant* — a set of :class:`solver.newton.NewtonOptions` overrides — and for each solve the
script prints the Newton iterations (total, per AL loop, shifted / unshifted, accelerated),
the wall time of the solve, the final energy, the sphere-fit radius, the stability certificate
(negative pivots of the unshifted Hessian at the end) and the ratios to the old settings.

Run (2 ranks, as the demo)::

    mpirun -n 2 python benchmarks/bench_newton.py --out benchmarks/results/newton

``--nx 40 --ny 4`` for a quick look; ``--variants old,new`` to choose; ``--models blended``.
Writes ``results.json`` and ``table.md`` in ``--out``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402

from nemablend.forms.ribbon import SphereRibbon  # noqa: E402
from nemablend.solver import sheet2d  # noqa: E402
from nemablend.solver.mpiutils import print0  # noqa: E402
from nemablend.solver.problem import perturbation  # noqa: E402
from nemablend.solver.newton import InertiaNewton, NewtonOptions  # noqa: E402

#: the variants: NewtonOptions overrides (the "old" one: the defaults), plus two start levers:
#: "start": "scaled" (the opened sphere family, :func:`opened_zone`, scale optimised first) and
#: "multiplier": "zone" (the AL's first λ from the analytic zone, :func:`zone_multiplier`)
VARIANTS: dict[str, dict] = {
    "old": {},
    "new": {"multiplier": "zone"},  # the zone's multiplier as the AL's first λ (paper's model only)
    "geodesic": {"geodesic": True},
    "extrap": {"extrapolate": 6},
    "scaled": {"start": "scaled"},  # the sphere family with its scale optimised (golden section)
    "scaled_zone": {"start": "scaled", "multiplier": "zone"},  # the same with the zone's multiplier (the default start's)
    "geo_free": {"geodesic": True, "geodesic_ratio": 1e30},
    "geo_ext": {"geodesic": True, "geodesic_ratio": 1e30, "extrapolate": 6},
}


def _record(store: list):
    """Wrap InertiaNewton.solve so that every inner solve's history is kept (per AL loop)."""
    orig = InertiaNewton.solve

    def solve(self, label: str = ""):
        res = orig(self, label)
        store.append({"label": label, "iterations": res.iterations, "history": res.history,
                      "negative": res.negative_eigenvalues, "stable": res.stable})
        return res

    InertiaNewton.solve = solve
    return orig


def opened_zone(ref: SphereRibbon, c: float):
    """The sphere family of the analytic zone: radius c·R, angles scaled by 1/c.

    ``y_c = c_R + cR (cos ψ sin α, sin ψ, cos ψ cos α)`` with ``sin ψ = σy/c``, ``α = (kx + β(y))/c``:
    c = 1 is the closed zone; for c > 1 the ring opens (the ends no longer meet) while the bottom row
    keeps its length and the metric differs from C₀ only through cos ψ (near the top edge).
    """
    def f(x):
        sp = ref.sigma * x[1] / c
        cp = np.sqrt(1 - sp ** 2)
        al = (ref.k * x[0] + ref.beta(x[1])) / c
        Rc = c * ref.R
        return np.vstack([Rc * cp * np.sin(al), Rc * sp, Rc * cp * np.cos(al) - Rc])
    return f


def optimise_scale(P, ref: SphereRibbon, perturb: float, seed: int, lo: float = 1.0, hi: float = 1.6,
                   tol: float = 2e-3) -> tuple[float, int]:
    """Golden-section search of the start energy over the family's scale c (energy evaluations only).

    The energy is the Newton's first objective (for the paper's model: λ = 0 and the first AL penalty),
    invariant under the rigid placement, so y is interpolated without it. Returns (c, evaluations).
    """
    xg = P.msh.geometry.x
    comm = P.comm
    bbox = (comm.allreduce(float(xg[:, 0].min()), op=MPI.MIN), comm.allreduce(float(xg[:, 0].max()), op=MPI.MAX),
            comm.allreduce(float(xg[:, 1].min()), op=MPI.MIN), comm.allreduce(float(xg[:, 1].max()), op=MPI.MAX))
    n_eval = 0

    def energy(c):
        nonlocal n_eval
        f = opened_zone(ref, c)

        def g(x):
            v = f(x)
            v[2] += perturbation(x, perturb, seed, bbox)
            return v
        P.y.interpolate(g)
        P.y.x.scatter_forward()
        n_eval += 1
        return P.newton.energy()

    gr = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    x1, x2 = b - gr * (b - a), a + gr * (b - a)
    f1, f2 = energy(x1), energy(x2)
    while b - a > tol:
        if f1 < f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - gr * (b - a)
            f1 = energy(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + gr * (b - a)
            f2 = energy(x2)
    return 0.5 * (a + b), n_eval


def zone_multiplier(ref: SphereRibbon, h: float) -> float:
    """The AL multiplier of the analytic zone to O(h): stationarity of ``h f1(tC₀) + λ(det(tC₀) − 1)``
    in the dilation t at t = 1 (C₀ minimises f1 on det C = 1, so the dilation is the one direction the
    multiplier balances): ``λ₀ = −(h/2) d/dt f1(tC₀)|₁`` (central difference; uniform over S)."""
    from nemablend.forms import energies

    y = 0.3
    C0 = ref.C_target(y)[0]
    m = ref.director(y)[0] if ref.director(y).ndim > 1 else ref.director(y)
    eps = 1e-6
    f = lambda t: float(energies.stretching_density_f1(t * C0, m, ref.s0, ref.s, model=energies.AREA_PRESERVING))  # noqa: E731
    return -0.5 * h * (f(1 + eps) - f(1 - eps)) / (2 * eps)


def run(model: str, variant: str, nx: int, ny: int, h: float, verbose: bool = False) -> dict:
    """One solve of the demo default with the variant's Newton options (and start), as run_ribbon's sphere start."""
    store: list = []
    orig = _record(store)
    spec = dict(VARIANTS[variant])
    start = spec.pop("start", "sphere")
    lam0 = spec.pop("multiplier", None)
    nopts = NewtonOptions(max_it=2000, verbose=verbose, **spec)
    tag = f"bn_{model.replace('-', '_')}_{variant}_"
    opts = sheet2d.Sheet2DOptions(model=model, h=h, newton=nopts, prefix=tag)
    em = sheet2d.MODELS[model][0]
    ref = SphereRibbon(opts.s0, opts.s, model=em)
    perturb, seed = 1e-3, 2026  # run_ribbon's defaults
    comm = MPI.COMM_WORLD
    msh = sheet2d.ribbon_mesh(comm, ref.ell, nx, ny)
    scale, n_eval, t_scale = 1.0, 0, 0.0
    if start == "scaled":
        t0 = time.perf_counter()
        probe = sheet2d.Sheet2D(msh, dataclasses.replace(opts, prefix=tag + "probe_"), support=None)
        scale, n_eval = optimise_scale(probe, ref, perturb, seed)
        probe.destroy()
        t_scale = time.perf_counter() - t0
    P = sheet2d.Sheet2D(msh, opts, support=sheet2d.ribbon_support(ref.ell))
    shape = opened_zone(ref, scale) if start == "scaled" else (lambda x: ref.shape(x[0], x[1]).T)
    P.set_start(shape, perturb=perturb, seed=seed)
    _ = P.newton  # compile before the clock
    lam_start = None
    if lam0 == "zone" and P.constrained:
        lam_start = zone_multiplier(ref, h)
        P.lam.x.array[:] = lam_start
        P.lam.x.scatter_forward()
    t0 = time.perf_counter()
    try:
        res = P.solve("ribbon2d")
    finally:
        InertiaNewton.solve = orig
    wall = time.perf_counter() - t0
    en = P.energies()
    shp = sheet2d.shape_diagnostics(P, ref)
    loops = []
    for rec in store:
        hist = rec["history"]
        acc = [x for x in hist if x.get("step", 0) > 0]
        loops.append({"iterations": rec["iterations"],
                      "shifted": sum(1 for x in hist if x["shift"] > 0),
                      "unshifted": sum(1 for x in hist if x["shift"] == 0),
                      "rejected": sum(1 for x in hist if x["step"] == 0),
                      "accelerated": sum(1 for x in acc if x.get("accelerated")),
                      "negative_pivots_end": rec["negative"]})
    out = {"model": model, "variant": variant, "nx": nx, "ny": ny, "h": h, "options": VARIANTS[variant],
           "start_scale": scale, "start_multiplier": lam_start, "start_energy_evaluations": n_eval, "start_scale_time": t_scale,
           "iterations": res.iterations, "loops": loops,
           "shifted": sum(x["shifted"] for x in loops), "unshifted": sum(x["unshifted"] for x in loops),
           "accelerated": sum(x["accelerated"] for x in loops),
           "wall_solve": wall + t_scale, "timings": dict(P.newton.timings),
           "energy": en["total"], "radius": shp["midsurface"]["sphere_radius"],
           "end_gap": shp["midsurface"].get("end_gap"), "constraint": P.constraint_residual() if P.constrained else None,
           "stable": res.stable, "negative_eigenvalues": res.negative_eigenvalues,
           "histories": [rec["history"] for rec in store]}
    P.destroy()
    print0(f"[bench_newton] {model:13s} {variant:10s}: {out['iterations']:4d} its "
           f"(loops {[x['iterations'] for x in loops]}, shifted {out['shifted']}, accelerated {out['accelerated']}), "
           f"solve {out['wall_solve']:.1f} s, E = {out['energy']:.12e}, R = {_fmt(out['radius'], '.5f')}, "
           f"gap {out['end_gap']}, start scale {scale:.4f}, "
           f"negative pivots {out['negative_eigenvalues']}, stable {out['stable']}", comm=comm)
    return out


def _fmt(x, spec: str) -> str:
    """``x`` formatted, or "flat" for a state no sphere fits (radius None)."""
    return "flat" if x is None else format(x, spec)


def table(rows: list[dict]) -> str:
    lines = ["| model | variant | Newton its | per AL loop | shifted / unshifted | accelerated | solve s | "
             "energy | ΔE vs old | R | neg. pivots | its ratio | time ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ref = next((x for x in rows if x["model"] == r["model"] and x["variant"] == "old"), r)
        lines.append(f"| {r['model']} | {r['variant']} | {r['iterations']} | {[x['iterations'] for x in r['loops']]} | "
                     f"{r['shifted']} / {r['unshifted']} | {r['accelerated']} | {r['wall_solve']:.1f} | "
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
    ny = a.ny or max(4, 2 * round(4 * math.sqrt(0.01 / a.h)))  # the demo's default mesh
    nx = a.nx or 2 * round(SphereRibbon(0.5, 1.0).ell * ny / 2)
    rows = [run(m, v, nx, ny, a.h, a.verbose) for m in a.models.split(",") for v in a.variants.split(",")]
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
