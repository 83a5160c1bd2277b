"""JIT compilation cost: per-kernel compile times, cold/warm demo runs, compiler flags, batching.

Three measurements (each writes JSON to ``benchmarks/results/compile/``):

* ``demo``: the 2D ribbon demo (or any demo command) run twice under mpirun with one fresh
  cache directory: cold (everything compiled) then warm (everything loaded). Prints the per-kernel
  table of the cold run, both wall times, the kernels compiled in each (the warm run must compile
  none) and the ratios compile / cold wall and warm / cold wall.
* ``flags``: the 2D ribbon's Newton forms (serial; the built-in ``ribbon`` scene's problem at its
  start, :func:`_ribbon`) compiled with -O0/-O1/-O2/-O3, each in a fresh cache: compile time of
  each, and the assembly time of one Newton iteration's matrices and vectors (best of ``--repeat``)
  with those kernels; the assembled values are compared with -O2's.
* ``exprs``: the output fields of the ribbon (``sheet2d.field_expressions``, 13 fields) compiled
  as 13 Expressions (what the output does today) vs one Expression of all their components
  stacked into a vector; both cold; the interpolated P1 values must agree to round-off.

Run (each from the repository root)::

    python benchmarks/bench_compile.py demo --nx 40 --ny 4
    python benchmarks/bench_compile.py flags --nx 88 --ny 8
    python benchmarks/bench_compile.py exprs --nx 40 --ny 4
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "compile"
PY = sys.executable


def _save(name: str, data: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / name
    path.write_text(json.dumps(data, indent=1))
    return path


def _table(records: list[dict], top: int | None = None) -> str:
    recs = sorted((r for r in records if r["compiled"]), key=lambda r: -r["seconds"])[:top]
    lines = [f"{'s':>7} {'gen':>6} {'cc':>6}  {'kind':<10} {'module':<12} caller — what"]
    for r in recs:
        lines.append(f"{r['seconds']:7.2f} {r['codegen_s']:6.2f} {r['cc_s']:6.2f}  {r['kind']:<10} "
                     f"{r['module'].split('_')[-1][:10]:<12} {r['caller']} — {r['label']}")
    return "\n".join(lines)


def _by_caller(records: list[dict]) -> dict:
    out: dict = {}
    for r in records:
        if r["compiled"]:
            k = r["caller"].split(":")[0]
            n, s = out.get(k, (0, 0.0))
            out[k] = (n + 1, round(s + r["seconds"], 2))
    return out


# ----------------------------------------------------------------------------- demo
def bench_demo(a) -> None:
    cache = Path(tempfile.mkdtemp(prefix="nemablend-jitbench-"))
    env = dict(os.environ, NEMABLEND_CACHE=str(cache))
    runs = {}
    for phase in ("cold", "warm"):
        js = cache / f"{phase}.json"
        out = Path(tempfile.mkdtemp(prefix=f"nemablend-demo-{phase}-"))
        cmd = ["mpirun", "-n", str(a.np), "--allow-run-as-root", "--oversubscribe", PY, "-m",
               "nemablend.solver.jitstats", "--json", str(js), str(ROOT / a.demo)] + a.demo_args + ["--out", str(out)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode:
            sys.stderr.write(p.stdout[-3000:] + p.stderr[-3000:])
            raise SystemExit(f"{phase} run failed ({p.returncode})")
        d = json.loads(js.read_text())
        d["wall_s"] = round(wall, 2)
        runs[phase] = d
        shutil.rmtree(out, ignore_errors=True)
    cold, warm = runs["cold"], runs["warm"]
    sc, sw = cold["summary"], warm["summary"]
    print(_table(cold["records"], a.top))
    print("\nby caller (kernels, s):", _by_caller(cold["records"]))
    res = {
        "command": cold["script"], "ranks": a.np,
        "cold": {"wall_s": cold["wall_s"], **sc, "compiled_off_root": cold["compiled_off_root"]},
        "warm": {"wall_s": warm["wall_s"], **sw, "compiled_off_root": warm["compiled_off_root"]},
        "ratios": {"compile_over_cold_wall": round(sc["compile_s"] / cold["wall_s"], 3),
                   "warm_over_cold_wall": round(warm["wall_s"] / cold["wall_s"], 3)},
        "by_caller": _by_caller(cold["records"]),
        "cold_records": cold["records"],
        "load_average": os.getloadavg(),
    }
    print(f"\ncold: {cold['wall_s']:.1f} s wall, {sc['kernels_compiled']} kernels compiled in {sc['compile_s']:.1f} s "
          f"(code generation {sc['codegen_s']:.1f} s, C compiler {sc['cc_s']:.1f} s)")
    print(f"warm: {warm['wall_s']:.1f} s wall, {sw['kernels_compiled']} kernels compiled, "
          f"{sw['kernels_loaded']} loaded in {sw['load_s']:.2f} s")
    print(f"compile / cold wall = {res['ratios']['compile_over_cold_wall']:.2f}, "
          f"warm / cold wall = {res['ratios']['warm_over_cold_wall']:.2f}; "
          f"modules compiled off rank 0: cold {len(cold['compiled_off_root'])}, warm {len(warm['compiled_off_root'])}; "
          f"load average {os.getloadavg()[0]:.1f}")
    tag = a.tag or Path(a.demo).stem
    print("written", _save(f"demo_{tag}.json", res))
    shutil.rmtree(cache, ignore_errors=True)


# ----------------------------------------------------------------------------- ribbon problem
def _ribbon(nx: int, ny: int):
    """The ribbon's Sheet2D (paper's model, h = 0.01, P2) from the built-in ``ribbon`` scene on nx × ny
    cells (serial), by the scene path's mesh and problem (``run.mesh_2d``, ``run.sheet_problem``), at
    the scene's start (the analytic zone plus its seeded perturbation) without solving: the Newton's
    forms are compiled on first use of ``P.newton``, which needs the start (it builds the support)."""
    from mpi4py import MPI

    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS
    from nemablend.forms.ribbon import SphereRibbon
    from nemablend.solver import run, scene

    sc = run.resolve(scene.load("ribbon", ["model=2d-blended", "h=0.01", "s0=0.5", "s=1.0", "discretisation.degree=2",
                                           f"domain.cells=[{nx}, {ny}]", "solver.verbose=false"]))
    comm = MPI.COMM_SELF
    msh, _ = run.mesh_2d(sc, comm)
    P = run.sheet_problem(sc, msh, comm)
    run.set_sheet_start(sc, P, comm)
    return P, SphereRibbon(sc.s0, sc.s, model=FREE_THICKNESS if sc.free_thickness else AREA_PRESERVING)


def _fresh_cache(tag: str) -> Path:
    d = Path(tempfile.mkdtemp(prefix=f"nemablend-jit-{tag}-"))
    os.environ["NEMABLEND_CACHE"] = str(d)
    return d


def bench_flags(a) -> None:
    import dolfinx.fem.petsc
    import numpy as np

    from nemablend.solver.jitstats import JitStats

    levels = a.levels.split(",")
    out = {"nx": a.nx, "ny": a.ny, "repeat": a.repeat, "levels": {}}
    ref_vals = None
    for lev in levels:
        os.environ["NEMABLEND_JIT_CFLAGS"] = lev
        cache = _fresh_cache(lev.strip("-"))
        with JitStats() as js:
            P, _ = _ribbon(a.nx, a.ny)
            N = P.newton
        s = js.summary()
        newton_recs = [r for r in js.compiled if "newton.py" in r.caller]
        mats = [(f, dolfinx.fem.petsc.create_matrix(f)) for f in N.J_parts + getattr(N, "Juz_parts", []) + getattr(N, "Jzz_parts", [])]
        vecs = [(f, dolfinx.fem.petsc.create_vector(f)) for f in N.R_parts + getattr(N, "Rz_parts", [])]

        def one_iteration():
            for f, A in mats:
                A.zeroEntries()
                dolfinx.fem.petsc.assemble_matrix(A, f)
                A.assemble()
            for f, b in vecs:
                with b.localForm() as bl:
                    bl.set(0.0)
                dolfinx.fem.petsc.assemble_vector(b, f)

        one_iteration()  # warm-up
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            one_iteration()
            times.append(time.perf_counter() - t0)
        vals = [A.norm() for _, A in mats] + [b.norm() for _, b in vecs]
        if ref_vals is None:
            ref_vals = vals
        dev = float(max(abs(v - r) / max(abs(r), 1e-300) for v, r in zip(vals, ref_vals)))
        out["levels"][lev] = {
            "compile_all_s": s["compile_s"], "kernels": s["kernels_compiled"],
            "compile_newton_s": round(sum(r.seconds for r in newton_recs), 2),
            "cc_newton_s": round(sum(r.cc_s for r in newton_recs), 2),
            "jacobian_s": round(max((r.seconds for r in newton_recs), default=0.0), 2),
            "assembly_iteration_ms_best": round(1e3 * min(times), 2),
            "assembly_iteration_ms_median": round(1e3 * float(np.median(times)), 2),
            "norms_rel_dev_vs_first": dev,
        }
        print(lev, out["levels"][lev], flush=True)
        for f, A in mats:
            A.destroy()
        P.destroy()
        shutil.rmtree(cache, ignore_errors=True)
    out["load_average"] = os.getloadavg()
    print("written", _save(f"flags_{a.nx}x{a.ny}.json", out))


def bench_exprs(a) -> None:
    import dolfinx.fem
    import numpy as np
    import ufl

    from nemablend import compat
    from nemablend.solver.jitstats import JitStats
    from nemablend.solver.sheet2d import field_expressions

    names = ["H", "K", "K_egregium", "K_minus_K_egregium", "a1hat", "kappa1", "kappa2", "phi", "tau1",
             "f_stretching", "f_bending", "detC_minus_1"]
    res = {}
    cache = _fresh_cache("exprs")
    P, ref = _ribbon(a.nx, a.ny)
    P.update_lifting()
    f = field_expressions(P, ref.lambda1, ref.dilation ** 2)
    disp = P.y - ufl.as_vector([P.x[0], P.x[1], 0.0])
    fields = [disp] + [f[n] for n in names]
    msh = P.msh
    # (a) one Expression per field (solver/output.write_xdmf)
    with JitStats() as js_a:
        sep = []
        for e in fields:
            w = dolfinx.fem.Function(compat.function_space(msh, "Lagrange", 1, e.ufl_shape))
            compat.interpolate(w, e)
            sep.append(w)
    # (b) every component stacked into one vector Expression, interpolated once
    comps = []
    for e in fields:
        comps += [e[i] for i in range(e.ufl_shape[0])] if e.ufl_shape else [e]
    with JitStats() as js_b:
        W = dolfinx.fem.Function(compat.function_space(msh, "Lagrange", 1, (len(comps),)))
        compat.interpolate(W, ufl.as_vector(comps))
    stacked = W.x.array.reshape(-1, len(comps))
    j, dev = 0, 0.0
    for w, e in zip(sep, fields):
        n = e.ufl_shape[0] if e.ufl_shape else 1
        a_ = w.x.array.reshape(-1, n)
        b_ = stacked[:, j:j + n]
        dev = max(dev, float(np.max(np.abs(a_ - b_)) / max(np.max(np.abs(a_)), 1e-300)))
        j += n
    for tag, js in (("separate", js_a), ("stacked", js_b)):
        s = js.summary()
        res[tag] = {"kernels": s["kernels_compiled"], "compile_s": s["compile_s"], "codegen_s": s["codegen_s"],
                    "cc_s": s["cc_s"], "expressions": s["by_kind"].get("expression", [0, 0, 0.0])}
        print(tag, res[tag])
    res["max_rel_difference"] = dev
    res["components"] = len(comps)
    res["scalars"] = _bench_scalars(P, f)
    res["load_average"] = os.getloadavg()
    print("max relative difference of the P1 values:", dev)
    P.destroy()
    shutil.rmtree(cache, ignore_errors=True)
    print("written", _save(f"exprs_{a.nx}x{a.ny}.json", res))


def _bench_scalars(P, f) -> dict:
    """egregium_norms' integrals (two masks: all, y < 0.9): one form each vs one stacked rank-1 form.

    The stacked form is ``mpiutils.assemble_scalars`` (the one egregium_norms uses)."""
    import numpy as np
    import ufl

    from nemablend import compat
    from nemablend.solver.jitstats import JitStats
    from nemablend.solver.mpiutils import assemble_scalar, assemble_scalars

    d = f["K"] - f["K_egregium"]
    gs = []
    for chi in (1.0, ufl.conditional(ufl.lt(P.x[1], 0.9), 1.0, 0.0)):
        gs += [chi * d * d, chi * f["K_egregium"] ** 2, chi * f["K_egregium"], chi * f["K"], chi + 0 * P.x[0]]
    with JitStats() as js_a:
        sep = [assemble_scalar(compat.form(g * P.dx), P.comm) for g in gs]
    with JitStats() as js_b:
        stacked = np.array(assemble_scalars(P.msh, gs, P.dx, P.comm))
    dev = float(np.max(np.abs(np.array(sep) - stacked) / np.maximum(np.abs(sep), 1e-300)))
    out = {}
    for tag, js in (("separate", js_a), ("stacked", js_b)):
        s = js.summary()
        out[tag] = {"kernels": s["kernels_compiled"], "compile_s": s["compile_s"]}
    out["max_rel_difference"] = dev
    print("scalars", out)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    d = sub.add_parser("demo", help="cold and warm run of a demo under mpirun")
    d.add_argument("--demo", default="demos/sphere_ribbon_2d.py")
    d.add_argument("--np", type=int, default=2)
    d.add_argument("--top", type=int, default=15)
    d.add_argument("--tag", default=None, help="name of the results file (demo_<tag>.json)")
    d.add_argument("demo_args", nargs=argparse.REMAINDER, help="arguments of the demo (after --)")
    f = sub.add_parser("flags", help="C optimisation levels: compile time vs assembly time")
    f.add_argument("--nx", type=int, default=88)
    f.add_argument("--ny", type=int, default=8)
    f.add_argument("--levels", default="-O2,-O1,-O0,-O3")
    f.add_argument("--repeat", type=int, default=7)
    e = sub.add_parser("exprs", help="output fields: 13 Expressions vs one stacked Expression")
    e.add_argument("--nx", type=int, default=40)
    e.add_argument("--ny", type=int, default=4)
    a = p.parse_args(argv)
    if a.what == "demo":
        a.demo_args = [x for x in a.demo_args if x != "--"]
        bench_demo(a)
    elif a.what == "flags":
        bench_flags(a)
    else:
        bench_exprs(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
