"""Side by side: the ``cone`` scene against the peer code MorphoShell on this machine.

MorphoShell (a metric-driven Koiter shell, discrete on a DistMesh triangulation, relaxed by explicit
damped Newtonian dynamics while the target metric is dialled in) is not part of this project: build it
from its own source (``docs/peer.md``) and pass the build folder with ``--morphoshell DIR`` (the folder
holding ``morphoshell.exe``, its ``settings_gauss-codazzi-mainardi.txt`` and ``meshing_scripts/``).

The physics is matched as follows (``docs/peer.md``): a disk of radius 1 with a central hole of radius
0.05, the azimuthal +1 director, s0 = 1/2 → s = 0; MorphoShell gets the stretching-optimal metric of
the paper's model as its programmed metric (:func:`morphoshell_lce_parameters`,
:func:`morphoshell_target_metric`), λ1² along the director and λ1⁻² across it, so the predicted
half-angle is arcsin λ1² = 54.736° in both; MorphoShell's full thickness t = 0.01 is nemablend's
h = 0.005 (h is the half-thickness). Both codes' mid-surfaces are measured the same way:
:func:`nemablend.forms.defects.fit_cone` on the vertices with reference radius in ``--annulus``.

Every run is a fresh process under ``nice -n 10``; the two codes alternate so that both see the same
machine load (``uptime`` is recorded before every run). MorphoShell runs with 2 OpenMP threads from
its default start (the flat disk with its built-in noise) and, with ``--bias``, from a small curved
ansatz; its loop never stops by itself without glass slides, so the run is ended (its own process) at
the first equilibrium at dial factor 1, and its wall time is the time to that line of its log.
nemablend runs ``nemablend solve cone`` from its default start at each ``--sizes``, once untimed first
so that its JIT cache is warm. Results: ``benchmarks/results/peer/results.json`` and ``table.md``.

    .venv/bookworm/bin/python benchmarks/bench_peer_morphoshell.py --morphoshell /tmp/morphoshell \\
        --ms-edges 0.05 --bias 0.02 --sizes 0.3 0.2 0.14 --timeout 1500

When MorphoShell's default start ends folded, nemablend's Newton is also started from that surface
(:func:`nemablend_from_surface`, size ``--fold-size``) to see whether the paper's model holds it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "peer"

#: the cone scene's geometry and actuation (solver/scenes/cone.toml)
RADIUS, HOLE, S0, S = 1.0, 0.05, 0.5, 0.0
#: MorphoShell's full thickness; nemablend's h is half of it
THICKNESS = 0.01

BUILD_HELP = """MorphoShell build not found. Build it outside this project (docs/peer.md):
    mkdir -p /tmp/morphoshell && cd /tmp/morphoshell
    git clone https://github.com/Daniel-Duffy/MorphoShell.git .    # or unpack a copy of its source
    make morphoshell.exe CXX=g++ CXXFLAGS="-fopenmp -std=c++17 -O3 -march=native -I/usr/include/eigen3"
then: benchmarks/bench_peer_morphoshell.py --morphoshell /tmp/morphoshell"""


# -- the metric conversion ------------------------------------------------------------------------
def morphoshell_lce_parameters(s0: float, s: float) -> tuple[float, float]:
    """MorphoShell's liquid-crystal-elastomer form of the paper's stretching-optimal metric.

    MorphoShell programs ``ā = λ² m⊗m + λ^(−2ν) m⊥⊗m⊥`` (stretch λ along the director m, λ^(−ν)
    across). The paper's area-preserving optimum is ``C = λ1² m⊗m + λ1⁻² m⊥⊗m⊥`` with
    ``λ1 = ((s + 1)/(s0 + 1))^(1/4)``, so ``λ = λ1`` and ``ν = 1`` (not the material's Poisson ratio:
    the exponent that makes det ā = 1).

    Returns:
        ``(lam, nu)``.
    """
    from nemablend.forms.energies import lambda1

    return float(lambda1(s0, s)), 1.0


def morphoshell_target_metric(x: np.ndarray, y: np.ndarray, s0: float, s: float,
                              alpha_deg: float = 0.0) -> np.ndarray:
    """The programmed metric ``ā`` in Cartesian reference components for MorphoShell's input file.

    Args:
        x, y: reference points (triangle centroids), not at the origin.
        s0, s: order parameters.
        alpha_deg: director angle from ``e_θ`` (0: the azimuthal +1 defect of the ``cone`` scene).

    Returns:
        ``(N, 3)``: ``ā_xx, ā_xy, ā_yy`` per point (MorphoShell's ``abar_info`` row layout).
    """
    lam, nu = morphoshell_lce_parameters(s0, s)
    x, y = np.asarray(x, float), np.asarray(y, float)
    th = np.arctan2(y, x) + math.pi / 2 + math.radians(alpha_deg)  # the director's angle from e_x
    c, sn = np.cos(th), np.sin(th)
    a, b = lam ** 2, lam ** (-2 * nu)
    return np.stack([a * c * c + b * sn * sn, (a - b) * c * sn, b * c * c + a * sn * sn], -1)


def cone_sin_half_angle(abar: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``sin β`` of the cone a metric ``ā`` (Cartesian components) describes, point by point.

    In polar form ``E dr² + 2F dr dθ + G dθ²`` with ``E``, ``F/r``, ``G/r²`` constant and F = 0, a
    circle r has length ``2π √(G/r²) r`` at geodesic distance ``√E r`` from the tip, so
    ``sin β = √(G/r²)/√E``. Raises ValueError where F ≠ 0 (not a cone of this kind)."""
    r = np.hypot(x, y)
    er = np.stack([x / r, y / r], -1)
    et = np.stack([-y / r, x / r], -1)
    A = np.empty(abar.shape[:-1] + (2, 2))
    A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1] = abar[..., 0], abar[..., 1], abar[..., 1], abar[..., 2]
    E = np.einsum("...i,...ij,...j->...", er, A, er)
    F = np.einsum("...i,...ij,...j->...", er, A, et)
    G = np.einsum("...i,...ij,...j->...", et, A, et)
    if np.max(np.abs(F)) > 1e-12 * np.max(np.abs(E)):
        raise ValueError("the metric has a dr dθ term: not an azimuthal-director cone")
    return np.sqrt(G / E)


# -- MorphoShell: input files, run, output ----------------------------------------------------------
def morphoshell_mesh(build: Path, edge: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The annulus HOLE < r < RADIUS meshed by MorphoShell's own DistMesh (its ``meshing_scripts``),
    uniform edge length ``edge``; DistMesh's random rejection is seeded. Returns nodes, triangles."""
    sys.path.insert(0, str(build / "meshing_scripts"))
    import matplotlib

    matplotlib.use("Agg")
    import distmesh as dm  # the peer's meshing scripts, from its build folder

    np.random.seed(seed)
    fd = lambda p: dm.ddiff(dm.dcircle(p, 0, 0, RADIUS), dm.dcircle(p, 0, 0, HOLE))  # noqa: E731
    box = (-1.05 * RADIUS, -1.05 * RADIUS, 1.05 * RADIUS, 1.05 * RADIUS)
    nodes, tris = dm.distmesh2d(fd, dm.huniform, edge, box, fig=None)
    return np.asarray(nodes, float), np.asarray(tris, int)


def write_morphoshell_vtk(path: Path, header: str, nodes: np.ndarray, tris: np.ndarray,
                          abar: np.ndarray) -> None:
    """MorphoShell's input file (its strict subset of legacy VTK): nodes, triangles, per triangle
    ``abar_info`` (3 components), ``bbar_info`` (0), thickness and shear modulus (−1234: take the
    settings' uniform values), tags; per node constraint indicators and tags (0)."""
    n, m = len(nodes), len(tris)
    p3 = np.column_stack([nodes[:, :2], nodes[:, 2] if nodes.shape[1] == 3 else np.zeros(n)])
    fmt = "%.15e"
    with open(path, "w") as f:
        f.write(f"# vtk DataFile Version 2.0\n{header}\nASCII\nDATASET POLYDATA\nPOINTS {n} double\n")
        np.savetxt(f, p3, fmt=fmt)
        f.write(f"POLYGONS {m} {4 * m}\n")
        np.savetxt(f, np.column_stack([np.full(m, 3), tris]), fmt="%d")
        f.write(f"CELL_DATA {m}\nFIELD tri_quantities 5\nabar_info 3 {m} double\n")
        np.savetxt(f, abar, fmt=fmt)
        f.write(f"bbar_info 3 {m} double\n")
        np.savetxt(f, np.zeros((m, 3)), fmt=fmt)
        for name in ("ref_thicknesses", "ref_shear_moduli"):
            f.write(f"{name} 1 {m} double\n")
            np.savetxt(f, np.full(m, -1234.0), fmt=fmt)
        f.write(f"tri_tags 1 {m} int\n")
        np.savetxt(f, np.zeros(m, int), fmt="%d")
        f.write(f"POINT_DATA {n}\nFIELD node_quantities 2\n")
        for name in ("constraint_indicators", "node_tags"):
            f.write(f"{name} 1 {n} int\n")
            np.savetxt(f, np.zeros(n, int), fmt="%d")


def morphoshell_settings(build: Path, path: Path, thickness: float, from_ansatz: bool) -> None:
    """The peer's own settings file (``settings_gauss-codazzi-mainardi.txt``, whose order its reader
    needs) with the uniform thickness replaced and the metric dialled from the ansatz's own metric
    only when an ansatz is given (the peer refuses that setting without one); every other value
    (time-step and damping prefactors, equilibrium thresholds, Poisson ratio 0.5, no bend
    stiffening) is the peer's default."""
    text = (build / "settings_gauss-codazzi-mainardi.txt").read_text()
    for key, val in (("ref_thickness_if_uniform", repr(float(thickness))),
                     ("dialling_from_ansatz_rather_than_ref_state", "true" if from_ansatz else "false")):
        text, k = re.subn(rf"^{key}\s*=\s*[^;]*;", f"{key} = {val};", text, flags=re.M)
        if k != 1:
            raise RuntimeError(f"the peer's settings file has no {key} line")
    path.write_text(text)


def read_vtk_points(path: Path) -> np.ndarray:
    """The POINTS block of a MorphoShell VTK file, ``(N, 3)``."""
    with open(path) as f:
        for line in f:
            if line.startswith("POINTS"):
                n = int(line.split()[1])
                return np.loadtxt(f, max_rows=n)
    raise ValueError(f"{path}: no POINTS")


# -- the common measurement ------------------------------------------------------------------------
def measure(ref_xy: np.ndarray, xyz: np.ndarray, annulus: tuple[float, float]) -> dict:
    """Half-angle of the mid-surface vertices with reference radius in ``annulus``
    (:func:`fit_cone`), its error against arcsin λ1², and the shape class: ``cone`` when the height
    along the fitted axis is monotone in r over the whole sheet (outside the hole's first ring),
    ``folded`` when it turns (part of the sheet inverted, e.g. inner cone up and outer part down)."""
    from nemablend.forms.defects import DefectCone, fit_cone

    pred = math.degrees(DefectCone(S0, S, 0.0).half_angle)
    r = np.hypot(ref_xy[:, 0], ref_xy[:, 1])
    sel = (r > annulus[0]) & (r < annulus[1])
    fit = fit_cone(xyz[sel])
    # height along the fitted axis, binned in r: a cone's is monotone, a folded sheet's turns
    z = (xyz - np.asarray(fit["apex"])) @ np.asarray(fit["axis"])
    edges = np.linspace(HOLE + 0.05, RADIUS, 20)
    keep = [((r >= a) & (r < b)) for a, b in zip(edges[:-1], edges[1:])]
    rb = np.array([r[k].mean() for k in keep if k.any()])
    zb = np.array([z[k].mean() for k in keep if k.any()])
    dz = np.diff(zb)
    folded = bool((dz > 0).any() and (dz < 0).any())
    beta = math.degrees(fit["half_angle"])
    out = {"half_angle_deg": beta, "error_deg": beta - pred, "predicted_deg": pred,
           "fit_rms": float(fit["rms"]), "annulus": list(annulus), "points": int(sel.sum()),
           "shape": "folded" if folded else "cone", "z_span": float(np.ptp(xyz[:, 2])),
           "height_profile": {"r": rb.round(4).tolist(), "z": zb.round(5).tolist()}}
    if folded:  # the reference radius where the height along the axis turns
        out["fold_radius"] = float(rb[1:][np.argmax(np.sign(dz) != np.sign(dz[0]))])
    return out


def load_now() -> str:
    """The machine load as ``uptime`` prints it."""
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


_EQUIL = re.compile(r"Equilibrium reached\..*stepcount = (\d+), simulation time = \S+, dial_factor = (\S+)")
_WROTE = re.compile(r"Wrote VTK output at .*stepcount = (\d+),")
_STEPS = re.compile(r"Duration of each dialling phase = \S+ which is (\d+) timesteps")


def run_morphoshell(build: Path, edge: float, work: Path, bias: float = 0.0, threads: int = 2,
                    timeout: float = 3600.0, outputs_per_long_time: Optional[float] = None) -> dict:
    """One MorphoShell run on the DistMesh annulus of edge ``edge``, from the flat disk with the peer's
    built-in noise (``bias = 0``) or from the curved ansatz ``z = −bias r²``; the metric dialled in
    over the peer's default dial phase, then held until its equilibrium test passes (largest force
    and speed below 1e-6 and 1e-5 of their characteristic sizes). The process is ended at that first
    equilibrium at dial factor 1 (the peer's loop has no stop without glass slides).

    ``outputs_per_long_time`` overrides the peer's output frequency (400 per long time: an output
    file every ~850 steps); ``None`` keeps its default."""
    work.mkdir(parents=True, exist_ok=True)
    nodes, tris = morphoshell_mesh(build, edge)
    cen = nodes[tris].mean(1)
    write_morphoshell_vtk(work / "cone_ref.vtk", " ", nodes, tris, morphoshell_target_metric(cen[:, 0], cen[:, 1], S0, S))
    cmd = [str(build / "morphoshell.exe"), "settings.txt", "cone_ref.vtk"]
    if bias:
        r2 = (nodes ** 2).sum(1)
        write_morphoshell_vtk(work / "cone_ansatz.vtk", "dial_factor = 0.0", np.column_stack([nodes, -bias * r2]),
                              tris, np.zeros((len(tris), 3)))
        cmd.append("cone_ansatz.vtk")
    morphoshell_settings(build, work / "settings.txt", THICKNESS, from_ansatz=bool(bias))
    if outputs_per_long_time is not None:
        p = work / "settings.txt"
        p.write_text(re.sub(r"^outputs_per_char_long_time\s*=\s*[^;]*;",
                            f"outputs_per_char_long_time = {float(outputs_per_long_time)!r};", p.read_text(), flags=re.M))
    out_dir = work / "output_using_settings.txt"
    for old in (out_dir, work / "prev_output_using_settings.txt"):
        if old.exists():
            subprocess.run(["rm", "-rf", str(old)], check=True)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "OMP_PLACES": "cores", "OMP_PROC_BIND": "spread"}
    load = load_now()
    log = open(work / "stdout.txt", "w")
    t0 = time.perf_counter()
    proc = subprocess.Popen(["nice", "-n", "10"] + cmd, cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
    wall, step, status = None, None, "timeout"
    try:
        while time.perf_counter() - t0 < timeout:
            time.sleep(0.2)
            text = (work / "stdout.txt").read_text(errors="replace")
            m = _EQUIL.search(text)
            if m and float(m.group(2)) >= 1.0:
                wall = time.perf_counter() - t0  # the equilibrium line; its output file follows it
                step = int(m.group(1))
                while not any(int(w) == step for w in _WROTE.findall(text[m.end():])) and proc.poll() is None:
                    time.sleep(0.1)
                    text = (work / "stdout.txt").read_text(errors="replace")
                status = "equilibrium"
                break
            if proc.poll() is not None:
                status = f"exited {proc.returncode}"
                break
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
    text = (work / "stdout.txt").read_text(errors="replace")
    ms = _STEPS.search(text)
    row = {"code": "MorphoShell", "start": f"ansatz z = -{bias} r^2" if bias else "flat + built-in noise",
           "edge": edge, "vertices": int(len(nodes)), "triangles": int(len(tris)), "dofs": 3 * int(len(nodes)),
           "threads": threads, "wall_s": wall if wall is not None else time.perf_counter() - t0, "steps": step,
           "dial_phase_steps": int(ms.group(1)) if ms else None, "status": status, "load": load,
           "certified": False, "certificate": "none (force and speed thresholds only)"}
    if status != "equilibrium":  # measure the last output written (not an equilibrium: says so in status)
        done = sorted(int(w) for w in _WROTE.findall(text))
        step = done[-1] if done else None
    if step is not None and (out_dir / f"stepcount_{step}_output.vtk").is_file():
        xyz = read_vtk_points(out_dir / f"stepcount_{step}_output.vtk")
        row["measure"] = measure(nodes, xyz, ANNULUS)
        row["measure_scene_annulus"] = measure(nodes, xyz, scene_annulus())
        np.savetxt(work / "midsurface.csv", np.column_stack([nodes, xyz]), delimiter=",", header="x,y,X,Y,Z", comments="")
    return row


def scene_annulus(h: float = THICKNESS / 2) -> tuple[float, float]:
    """The ``cone`` scene's own measurement annulus at half-thickness ``h`` (``measurement_annulus``)."""
    inner = HOLE
    return inner + 3 * math.sqrt(h * RADIUS), RADIUS - 3 * math.sqrt(h * RADIUS)


#: the common annulus both codes are measured on (away from the tip and the rim)
ANNULUS = (0.35, 0.7)


def run_nemablend(size: float, work: Path, extra: tuple[str, ...] = ()) -> dict:
    """``nemablend solve cone --set h=0.005 --set domain.size=SIZE`` in a fresh process (default start:
    the flat sheet at s0, continuation to s), its wall time, Newton iterations, dofs, certificate."""
    cmd = ["nice", "-n", "10", sys.executable, "-m", "nemablend.solver.cli", "solve", "cone", "--quiet", "--overwrite",
           "--out", str(work), "--set", f"h={THICKNESS / 2!r}", "--set", f"domain.size={size!r}"]
    for e in extra:
        cmd += ["--set", e]
    load = load_now()
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    s = json.loads((work / "summary.json").read_text())
    row = {"code": "nemablend", "start": s["scene"]["resolved"]["start"]["kind"], "size": size,
           "extra": list(extra), "dofs": int(sum(s["dofs"].values())), "dofs_by_field": s["dofs"],
           "threads": 1, "wall_s": wall, "wall_solve_s": s["wall_time_s"]["solve"], "steps": s["newton_iterations"]["total"],
           "continuation_steps": s["continuation_steps"], "status": "converged" if s["converged"] else f"failed ({p.returncode})",
           "stable": s["stable"], "negative_eigenvalues": s["negative_eigenvalues"],
           "certified": bool(s["converged"] and s["stable"]),
           "certificate": "inertia (LDL^T pivots)", "energy": s["energy"], "load": load,
           "scene_reference_half_angle_deg": (s.get("reference") or {}).get("half_angle_deg")}
    mid = np.loadtxt(work / "midsurface.csv", delimiter=",", skiprows=1)
    row["vertices"] = int(len(mid))
    row["measure"] = measure(mid[:, :2], mid[:, 2:], ANNULUS)
    row["measure_scene_annulus"] = measure(mid[:, :2], mid[:, 2:], scene_annulus())
    return row



def nemablend_from_surface(csv: Path, size: float, work: Path) -> dict:
    """Newton from another code's final mid-surface (``csv``: ``x,y,X,Y,Z`` on its vertices, e.g. the
    MorphoShell folded state): the scene's ``start.kind = "surface"`` (the surface interpolated
    linearly over its reference vertices, nearest vertex outside their hull), at the target s without
    continuation; the same row as :func:`run_nemablend`."""
    row = run_nemablend(size, work, ("start.kind=surface", f"start.path={csv}"))
    row["start"] = "MorphoShell's final surface"
    return row


# -- the table ---------------------------------------------------------------------------------------
def table(rows: list[dict]) -> str:
    """The side-by-side Markdown table."""
    head = ("| code | start | mesh | vertices / dofs | wall s | iterations / steps | half-angle (°) | error vs 54.736° "
            "| shape | certified |\n|---|---|---|---|---|---|---|---|---|---|\n")
    out = []
    for r in rows:
        m = r.get("measure") or {}
        mesh = f"DistMesh edge {r['edge']}" if r["code"] == "MorphoShell" else f"size {r['size']}"
        its = (f"{r['steps']} time steps" if r["code"] == "MorphoShell" else
               f"{r['steps']} Newton its ({r['continuation_steps']} steps)") if r["steps"] is not None else r["status"]
        cert = ("no (force/speed thresholds only)" if r["code"] == "MorphoShell" else
                f"{'yes' if r['certified'] else 'no'} (stable={r['stable']}, neg. eig. {r['negative_eigenvalues']})")
        ang = f"{m['half_angle_deg']:.4f}" if m else "—"
        err = f"{m['error_deg']:+.4f}" if m else "—"
        out.append(f"| {r['code']} | {r['start']} | {mesh} | {r['vertices'] or '—'} / {r['dofs']} | {r['wall_s']:.1f} | {its} "
                   f"| {ang} | {err} | {m.get('shape', '—')} | {cert} |")
    return head + "\n".join(out) + "\n"


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--morphoshell", type=Path, help="the folder of a MorphoShell build (morphoshell.exe)")
    ap.add_argument("--ms-edges", type=float, nargs="+", default=[0.05],
                    help="DistMesh edge lengths (0.05: 1444 vertices, 0.025: ~5.8k)")
    ap.add_argument("--bias", type=float, default=0.0,
                    help="also run MorphoShell from the curved ansatz z = -BIAS r^2 (e.g. 0.02)")
    ap.add_argument("--skip-flat", action="store_true", help="run MorphoShell from the biased start only")
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.3, 0.2, 0.14], help="nemablend mesh sizes")
    ap.add_argument("--threads", type=int, default=2, help="MorphoShell's OpenMP threads")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per MorphoShell run")
    ap.add_argument("--work", type=Path, default=Path("/tmp/nemablend-peer"), help="scratch folder for the runs")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--fold-size", type=float, default=0.2,
                    help="nemablend size for the Newton from MorphoShell's final surface when it is folded")
    a = ap.parse_args(argv)
    if a.morphoshell is None or not (a.morphoshell / "morphoshell.exe").is_file():
        print(BUILD_HELP, file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    ms_jobs = ([] if a.skip_flat else [(e, 0.0) for e in a.ms_edges]) + ([(e, a.bias) for e in a.ms_edges] if a.bias else [])
    nb_jobs = list(a.sizes)
    print(f"warm-up (untimed): nemablend size {nb_jobs[0]}", flush=True)
    run_nemablend(nb_jobs[0], a.work / "nemablend_warmup")
    rows: list[dict] = []
    while ms_jobs or nb_jobs:  # alternate the two codes so that both see the same load
        if ms_jobs:
            e, b = ms_jobs.pop(0)
            rows.append(run_morphoshell(a.morphoshell, e, a.work / f"ms_e{e}_b{b}", bias=b, threads=a.threads,
                                        timeout=a.timeout))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
        if nb_jobs:
            sz = nb_jobs.pop(0)
            rows.append(run_nemablend(sz, a.work / f"nb_s{sz}"))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    for r in [r for r in rows if r["code"] == "MorphoShell" and (r.get("measure") or {}).get("shape") == "folded"]:
        work = a.work / f"ms_e{r['edge']}_b0.0"
        if r["start"].startswith("ansatz"):
            continue
        row = nemablend_from_surface(work / "midsurface.csv", a.fold_size, a.work / f"nb_from_ms_e{r['edge']}")
        rows.append(row)
        print(table(rows[-1:]).splitlines()[-1], flush=True)
    md = table(rows)
    meta = {"annulus": list(ANNULUS), "thickness_t": THICKNESS, "nemablend_h": THICKNESS / 2, "s0": S0, "s": S,
            "hole": HOLE, "radius": RADIUS, "cpu_count": os.cpu_count(), "load_end": load_now(),
            "command": " ".join([Path(sys.argv[0]).name] + (argv if argv is not None else sys.argv[1:]))}
    (a.out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=str))
    (a.out / "table.md").write_text(f"Measured on 0.35 < r < 0.7 ({meta['command']}); load per row in results.json.\n\n" + md)
    print("\n" + md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
