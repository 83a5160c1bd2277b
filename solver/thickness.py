"""The h-study: 3D thin slabs against the 2D reduced models as the thickness shrinks.

For the sphere ribbon (s₀ = 1/2, s = 1) and a list of half-thicknesses h, every *point* — a model
at one h — is solved on the same reference domain S and with the same director:

* ``3d``: the neo-classical slab S×[−h, h], det F = 1 exactly (``solver.slab3d``), lift2d start;
* ``2d-blended``: the paper's area-preserving blended model (det C = 1, ``solver.sheet2d``);
* ``2d-blended-free``: the free-thickness blended model (J = √det C free);
* ``2d-stretch``: the paper's stretching energy h f₁ alone (det C = 1, no bending).

S is a *segment* [0, L]×[0, 1] of the ribbon (default L = 1 < ℓ = 10.88): the scene is invariant
along x, so a segment with free ends curves into the same sphere-like zone; what it changes — the
free ends x = 0, L relax over a length ~√(hR), the flat state is stiffer (a larger critical
thickness window), the end gap is no ring closure — applies to 3D and 2D alike, since both are
solved on the same segment. :func:`segment_check` quantifies it against the full ribbon.

Each point is a scene (:func:`point_scene`) solved by the one scene path, ``solver.run.solve``; each
finished point is a folder ``<out>/points/<key>/`` (summary.json and midsurface.csv,
``docs/outputs.md``); a rerun skips it (``solver.study.PointStore``). h is a
``fem.Constant`` in every form of both solvers, so the FFCx cache is hit for every thickness and
mesh (the compiled kernels do not depend on either); the flat-state bisection reuses one problem
for all h (``h.value`` changes, nothing is recompiled).

Comparisons (rank 0, from the stored points; :func:`analyse`): (a) energy per unit area; (b)
mid-surface distances after rigid alignment, 3D to each 2D surface and to the analytic spheres;
(c) through-thickness profiles φ(x₃) against eq. phi_powers (``forms.energies.kl_profile``, with
the measured J for the free-thickness model) and the classical φ = x₃; (d) the deformed thickness
2h′ against eq. thickness and its free-thickness counterpart 2h/J + ⅔h³(6H² − K)/J³; (e) the
sphere radius. Plus the critical thickness of the flat state (bisection with the inertia
certificate) in 3D and in the 2D models, and a refinement at the smallest h (discretisation
error of each reported quantity). Tables (Markdown), figures (log-log PNG with fitted slopes) and
``results.json`` are written to ``<out>``.

Entry points: :func:`run_study` (library), :func:`add_parser` / :func:`main` (``nemablend study
thickness``), ``demos/thickness_study.py`` (literate demo).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from mpi4py import MPI

from nemablend.forms import SphereRibbon
from nemablend.forms.energies import (AREA_PRESERVING, FREE_THICKNESS, kl_profile, min_stretching_density, rho)
from nemablend.solver.mpiutils import print0
from nemablend.solver.output import atomic_write_text, save_figure
from nemablend.solver.scene import Scene
from nemablend.solver.study import PointStore, loglog_plot, markdown_table, read_midsurface, run_points, surface_distance

MODELS_2D = ("2d-blended", "2d-blended-free", "2d-stretch")
ALL_MODELS = ("3d",) + MODELS_2D

# ====================================================================== configuration
@dataclasses.dataclass
class StudyConfig:
    """What the study solves. Mesh sizes follow the thickness: size = factor·√(h R_free).

    The 3D discretisation is explicit here and passed to ``SlabOptions`` field by field (the
    study does not depend on SlabOptions' defaults). Default: P3 tetrahedra, quadrature 4, cell-mean
    AL with the pointwise penalty (κ), lift2d start — P2 locks in bending (docs/solver3d.md, "Mesh
    study"); the P2 path of the first study is :data:`P2_LEGACY`.

    Attributes:
        hs: half-thicknesses (units of the ribbon width).
        length: segment length L (``None``: the full ribbon ℓ).
        s0, s: actuation.
        degree3d: Lagrange degree of the 3D displacement (2: centroid AL, 3: cell-mean AL + pointwise penalty).
        quadrature3d: quadrature degree of the 3D energy density (P2: 2, P3: 4).
        start3d: 3D start, ``"lift2d"`` (the 2D free-thickness model solved on S at h and lifted;
            its in-plane size is the study's 2D size) or ``"sphere"`` (the analytic zone).
        size_factor: 3D in-plane size relative to √(hR_free) (P3: 0.7, P2: 0.5).
        size_max, size_min: clamps of the 3D size.
        size_fixed: one 3D size for every h (overrides the rule; CI runs).
        layers: element layers through the thickness of the curved solves.
        size2d_factor, size2d_max, size2d_min: 2D in-plane size rule (P2 triangles, independent of the
            3D rule; the default is the first study's 0.7·min(0.125, 0.5√(hR)), so its 2D points are reused).
        size2d_fixed: one 2D size for every h (overrides the rule).
        models: which of :data:`ALL_MODELS` to solve.
        refine: also solve the h in ``refine_hs`` on refined meshes (3D in-plane size ×refine_factor;
            3D with layers + 1 on the coarse in-plane mesh; 2D free with 1.5× the cells per direction).
        refine_hs: where to refine (those among ``hs``; ``None``: the smallest h only).
        refine_kappa_factor: also solve the refined h's 3D point with κ × this factor (same mesh;
            ``None``: no). For P3 the pointwise penalty ½κ(J − 1)² is part of the discrete model.
        critical: bisect the critical thickness of the flat state (3D and 2D blended models).
        crit_bracket: (h where flat is unstable, h where it is stable), initial bisection bracket.
        crit_rtol: relative width of the final bracket.
        crit_size, crit_layers: 3D mesh of the flat-state bisection (2 layers: exact mirror symmetry).
        crit_size2d: 2D mesh size of the 2D bisections.
        crit_size2d_fine: also bisect the 2D models on this size (mesh dependence of h_c; ``None``: no).
        crit_check_size: certify the 3D flat state at both ends of the 3D bracket on this finer size
            (``None``: no).
        samples_y: y of the through-thickness sample points (at x = L/2).
        kappa: AL parameter of the 3D slab (P3: also the pointwise penalty ½κ(J − 1)²).
        al_tol3d: max |J − 1| of the 3D constraint quantity (centroid value P2, cell mean P3).
    """

    hs: Sequence[float] = (0.03, 0.02, 0.014, 0.01, 0.007, 0.005, 0.0035, 0.0025)
    length: float | None = 1.0
    s0: float = 0.5
    s: float = 1.0
    degree3d: int = 3
    quadrature3d: int = 4
    start3d: str = "lift2d"
    size_factor: float = 0.7
    size_max: float = 0.125
    size_min: float = 0.02
    size_fixed: float | None = None
    layers: int = 1
    size2d_factor: float = 0.35
    size2d_max: float = 0.0875
    size2d_min: float = 0.014
    size2d_fixed: float | None = None
    models: Sequence[str] = ALL_MODELS
    refine: bool = True
    refine_factor: float = 0.7
    refine_hs: Sequence[float] | None = (0.01, 0.0035)
    refine_kappa_factor: float | None = 10.0
    critical: bool = True
    crit_bracket: tuple = (0.01, 0.03)
    crit_rtol: float = 0.05
    crit_size: float = 0.1
    crit_layers: int = 2
    crit_size2d: float = 0.07
    crit_size2d_fine: float | None = 0.035
    crit_check_size: float | None = 0.07
    samples_y: Sequence[float] = (0.25, 0.5, 0.75)
    kappa: float = 1000.0
    al_tol3d: float = 1e-10

    def validate(self) -> None:
        if not self.hs or any(not (h > 0) for h in self.hs):
            raise ValueError(f"hs must be positive half-thicknesses, got {list(self.hs)}")
        bad = [m for m in self.models if m not in ALL_MODELS]
        if bad:
            from nemablend.solver.errors import UserError

            raise UserError(f"--models {' '.join(bad)}: the ribbon study solves {', '.join(ALL_MODELS)}")
        if self.length is not None and not (0 < self.length):
            raise ValueError(f"length must be positive, got {self.length}")
        if self.layers < 1 or self.crit_layers < 2 or self.crit_layers % 2:
            raise ValueError("layers >= 1; crit_layers even >= 2 (the flat state needs the mirror-symmetric mesh)")
        if self.degree3d not in (2, 3):
            raise ValueError(f"degree3d must be 2 or 3, got {self.degree3d}")
        if self.start3d not in ("sphere", "lift2d"):
            raise ValueError(f"start3d must be 'sphere' or 'lift2d', got {self.start3d!r}")

    @property
    def L(self) -> float:
        return SphereRibbon(self.s0, self.s).ell if self.length is None else float(self.length)

    @staticmethod
    def _R_free(s0: float, s: float) -> float:
        return SphereRibbon(s0, s, model=FREE_THICKNESS).R

    def size3d(self, h: float) -> float:
        """3D in-plane size at h: size_factor·√(h R_free), clamped (or size_fixed)."""
        if self.size_fixed is not None:
            return float(self.size_fixed)
        R = self._R_free(self.s0, self.s)
        return float(min(self.size_max, max(self.size_min, self.size_factor * math.sqrt(h * R))))

    def size2d(self, h: float) -> float:
        """2D in-plane size at h: size2d_factor·√(h R_free), clamped (or size2d_fixed)."""
        if self.size2d_fixed is not None:
            return float(self.size2d_fixed)
        R = self._R_free(self.s0, self.s)
        return float(min(self.size2d_max, max(self.size2d_min, self.size2d_factor * math.sqrt(h * R))))

    def refinement_hs(self) -> list[float]:
        """The thicknesses refined (``refine_hs``, default the smallest h)."""
        if not self.refine:
            return []
        hs = [h for h in self.refine_hs if h in self.hs] if self.refine_hs is not None else [min(self.hs)]
        return sorted(hs, reverse=True)

    def cells2d(self, size2d: float, length: float | None = None) -> tuple[int, int]:
        """(nx, ny) of the 2D mesh of in-plane size ``size2d``, nx even (the 3-2-1 support needs x = L/2)."""
        L = self.L if length is None else length
        nx = max(2, int(math.ceil(L / size2d)))
        nx += nx % 2
        ny = max(2, int(math.ceil(1.0 / size2d)))
        return nx, ny


#: the 3D discretisation of the first (P2) study, benchmarks/results/thickness/ (locks in bending at small h)
P2_LEGACY = dict(degree3d=2, quadrature3d=2, start3d="sphere", size_factor=0.5, refine_hs=None, refine_kappa_factor=None)


def point_key(model: str, h: float, tag: str = "") -> str:
    """Folder name of a point, e.g. ``3d_h0.005`` or ``2d-blended_h0.005_fine``."""
    return f"{model}_h{h:.6g}" + (f"_{tag}" if tag else "")


# ====================================================================== point solvers
def point_scene(cfg: StudyConfig, model: str, h: float, length: float | None = None, *, size: float | None = None,
                layers: int | None = None, nx: int | None = None, ny: int | None = None,
                kappa: float | None = None) -> Scene:
    """The scene of one point of the ribbon study: the segment [0, L]×[0, 1] of the sphere ribbon at h,
    solved by the one scene path (:func:`solver.run.solve`) with the study's discretisation set explicitly.

    3D: P``degree3d`` with quadrature ``quadrature3d``, in-plane ``size``, ``layers``, κ, the AL tolerance
    ``al_tol3d``, the start ``start3d`` (``lift2d``: the 2D free-thickness model at the study's 2D size
    for h, lifted), the seeded perturbation 1e-2 (seed 1), through-thickness profiles at ``samples_y``.
    2D: P2 on ``nx`` × ``ny`` cells, the model's sphere zone with the seeded perturbation 1e-3 (seed
    2026), at most 400 Newton iterations; the stretching-only model (degenerate: every isometric
    immersion of C0 is a minimiser, so the Newton converges linearly along the valley) stops at a
    residual of 1e-3 h and its constraint at 1e-4 (measured at h = 0.03: its energy is then the exact
    minimum h f1min |S| to 2e-7 relative). No fields or PNG; the closed-form comparisons are on.
    """
    from nemablend.solver.scene import Discretisation, Domain, Output, Solver, Start, validate

    L = cfg.L if length is None else float(length)
    if model == "3d":
        sc = Scene(name="sphere_ribbon_segment", model="3d", h=h, s0=cfg.s0, s=cfg.s,
                   domain=Domain(kind="ribbon", length=L, size=size),
                   discretisation=Discretisation(degree=cfg.degree3d, quadrature=cfg.quadrature3d,
                                                 layers=cfg.layers if layers is None else layers,
                                                 kappa=cfg.kappa if kappa is None else kappa,
                                                 size2d=cfg.size2d(h) if cfg.start3d == "lift2d" else None),
                   solver=Solver(al_tol=cfg.al_tol3d, verbose=False),
                   start=Start(kind=cfg.start3d, perturbation=1e-2, seed=1),
                   output=Output(fields=False, png=False, profiles_y=[float(y) for y in cfg.samples_y]))
    else:
        stretch = model.startswith("2d-stretch")
        sc = Scene(name="sphere_ribbon_segment", model=model, h=h, s0=cfg.s0, s=cfg.s,
                   domain=Domain(kind="ribbon", length=L, cells=[nx, ny]),
                   discretisation=Discretisation(degree=2),
                   solver=Solver(max_it=200 if stretch else 400, atol=1e-3 * h if stretch else None,
                                 al_tol=1e-4 if stretch else 1e-9, verbose=False),
                   start=Start(kind="sphere", perturbation=1e-3, seed=2026),
                   output=Output(fields=False, png=False))
    return validate(sc)


def _solve_point(folder: Path, sc: Scene, comm) -> dict:
    """Solve a point's scene into its folder; its summary gains the study's per-area energies."""
    from nemablend.solver import run
    from nemablend.solver.output import write_summary

    print0(f"[thickness] {sc.model} h = {sc.h:g}: L = {run.domain_length(sc):.4g}", comm=comm)
    summary = dict(run.solve(sc, folder, comm=comm, existing="clean").summary)
    area = run.domain_length(sc) * sc.domain.width
    en = dict(summary["energy"])
    en["per_area"] = en["total"] / area
    if sc.is3d:
        f1min = float(min_stretching_density(sc.s0, float(sc.s), FREE_THICKNESS))
        en.update(stretching_minimum=sc.h * f1min * area, excess_over_stretching_minimum=en["total"] - sc.h * f1min * area)
    summary["energy"] = en
    write_summary(folder, summary, comm=comm)
    return summary


def solve_3d_point(folder: Path, h: float, size: float, layers: int, cfg: StudyConfig,
                   length: float | None = None, comm=MPI.COMM_WORLD) -> dict:
    """The 3D slab on the segment at half-thickness h (:func:`point_scene`); writes the point folder."""
    return _solve_point(folder, point_scene(cfg, "3d", h, length, size=size, layers=layers), comm)


def solve_2d_point(folder: Path, model: str, h: float, nx: int, ny: int, cfg: StudyConfig,
                   length: float | None = None, comm=MPI.COMM_WORLD) -> dict:
    """A 2D model on the segment on nx × ny cells (:func:`point_scene`); writes the point folder."""
    return _solve_point(folder, point_scene(cfg, model, h, length, nx=nx, ny=ny), comm)


# ====================================================================== critical thickness
def _bisect(evaluate, lo: float, hi: float, rtol: float, log) -> dict:
    """Bisection in log h: ``evaluate(h) -> bool`` (flat stable); lo unstable, hi stable expected."""
    states = []
    s_hi = evaluate(hi)
    states.append((hi, s_hi))
    while not s_hi and hi < 0.3:  # widen upwards until flat is stable
        lo, hi = hi, hi * 3
        s_hi = evaluate(hi)
        states.append((hi, s_hi))
    s_lo = evaluate(lo)
    states.append((lo, s_lo))
    while s_lo and s_hi and lo > 3e-4:  # widen downwards until flat is unstable
        hi, lo = lo, lo / 3
        s_lo = evaluate(lo)
        states.append((lo, s_lo))
    if not s_hi or s_lo:
        log(f"[thickness] critical: no bracket found (stable at lo = {lo:g}: {s_lo}, at hi = {hi:g}: {s_hi})")
        return {"bracket": None, "h_critical": None, "states": states}
    while hi / lo > 1 + rtol:
        hm = math.sqrt(hi * lo)
        st = evaluate(hm)
        states.append((hm, st))
        if st:
            hi = hm
        else:
            lo = hm
    return {"bracket": [lo, hi], "h_critical": math.sqrt(lo * hi), "states": states}


def flat_scene(cfg: StudyConfig, model: str, h: float, *, size: float | None = None, nx: int | None = None,
               ny: int | None = None) -> Scene:
    """The scene of a flat-branch certificate: the study's point scene (:func:`point_scene`) on the flat
    start without perturbation, continued in s with first step 1/4, the saddle escape off (the iterates
    keep the z → −z symmetry of mesh and start) and no closed-form comparison (the state is flat).
    3D: ``crit_layers`` (even: the mesh is mirror-symmetric) and no through-thickness profiles."""
    from nemablend.solver.scene import Continuation, validate

    sc = point_scene(cfg, model, h, size=size, layers=cfg.crit_layers, nx=nx, ny=ny)
    sc = dataclasses.replace(sc, start=dataclasses.replace(sc.start, kind="flat", perturbation=0.0),
                             continuation=Continuation(step=0.25),
                             output=dataclasses.replace(sc.output, reference=False, profiles_y=[]))
    if not sc.is3d:
        sc.solver = dataclasses.replace(sc.solver, max_it=400, atol=None, al_tol=None,
                                        newton={"escape_saddles": False})
    return validate(sc)


def _flat_branch(sc: Scene, comm):
    """A session of a flat scene (:func:`flat_scene`) followed on its flat branch to the target s at the
    scene's h (continuation in s from the stress-free reference, unstable steps kept: the flat state is
    followed, not left) — the start of every flat-state certificate, which then changes only h
    (:meth:`SlabProblem.flat_state`; in 2D a solve at the new h)."""
    from nemablend.solver import run

    S = run.Session(sc, comm)
    res = S.solve()
    if not res.converged:
        S.close()
        raise RuntimeError(f"the flat branch of {sc.model} did not reach s = {sc.s}: {res.summary['failure']['reason']}")
    return S


def _flat_branch_3d(cfg: StudyConfig, size: float, comm):
    """The 3D flat branch on the segment at h = ``crit_bracket[1]`` (mirror-symmetric mesh: ``crit_layers``)."""
    return _flat_branch(flat_scene(cfg, "3d", cfg.crit_bracket[1], size=size), comm)


def _certified(states: list[dict]) -> bool:
    """Every flat state of a bisection or check was solved and certified (its inertia was counted)."""
    return bool(states) and all(st.get("negative_eigenvalues") is not None for st in states)


def critical_3d(folder: Path, cfg: StudyConfig, comm=MPI.COMM_WORLD) -> dict:
    """Critical thickness of the flat segment in 3D (mirror-symmetric mesh, no perturbation)."""
    from nemablend.solver.output import write_summary

    t0 = time.perf_counter()
    lo, hi = cfg.crit_bracket
    session = _flat_branch_3d(cfg, cfg.crit_size, comm)
    prob = session.problem
    opts = prob.opts
    rec = []

    def evaluate(h):
        st = prob.flat_state(h)
        rec.append(st)
        print0(f"[thickness] critical 3d: h = {h:.5g}: negative pivots {st['negative_eigenvalues']} "
               f"(10κ: {st['negative_eigenvalues_10kappa']})", comm=comm)
        return bool(st["stable"])

    # evaluate from thick to thin (each flat state starts from the previous one)
    out = _bisect(evaluate, lo, hi, cfg.crit_rtol, lambda s: print0(s, comm=comm))
    summary = {"scene": {"name": "sphere_ribbon_segment", "length": cfg.L, "size": cfg.crit_size,
                         "layers": cfg.crit_layers, "degree": opts.degree, "quadrature": opts.quadrature,
                         "kappa": opts.kappa, "al_tol": opts.al_tol}, "model": "3d", "s0": cfg.s0, "s": cfg.s,
               "dofs": prob.dofs(), "converged": _certified(rec), "bracket_found": out["bracket"] is not None, "critical": out,
               "states": rec,
               "wall_time_s": {"total": time.perf_counter() - t0}}
    write_summary(folder, summary, comm=comm)
    session.close()
    return summary


def flat_certificate_3d(h: float, sizes: Sequence[float], cfg: StudyConfig, comm=MPI.COMM_WORLD) -> list[dict]:
    """The 3D flat-state certificate at one h on several in-plane sizes (mesh dependence of h_c).

    The flat branch is followed as in :func:`critical_3d` (continuation in s at h = crit_bracket[1],
    then h directly); returns the negative pivots at κ and 10κ per size."""
    rows = []
    for size in sizes:
        t0 = time.perf_counter()
        with _flat_branch_3d(cfg, size, comm) as session:
            prob = session.problem
            st = prob.flat_state(h)
            st.update({"size": size, "layers": cfg.crit_layers, "degree": cfg.degree3d, "quadrature": cfg.quadrature3d,
                       "dofs": prob.dofs(), "wall_time": time.perf_counter() - t0})
        print0(f"[thickness] flat 3d h = {h:g}, size {size:g}: negative pivots {st['negative_eigenvalues']} "
               f"(10κ: {st['negative_eigenvalues_10kappa']}), {st['dofs']}", comm=comm)
        rows.append(st)
    return rows


def critical_check_3d(folder: Path, bracket: Sequence[float] | None, cfg: StudyConfig, comm=MPI.COMM_WORLD) -> dict:
    """The 3D flat-state certificate at both ends of the bisection's bracket on ``cfg.crit_check_size``.

    The flat branch is followed as in :func:`critical_3d` (continuation in s at crit_bracket[1], then
    h, thick to thin): the bracket is mesh-converged if hi is stable and lo unstable on this mesh too."""
    from nemablend.solver.output import write_summary

    t0 = time.perf_counter()
    states = []
    if bracket:
        with _flat_branch_3d(cfg, cfg.crit_check_size, comm) as session:
            prob = session.problem
            for h in sorted(bracket, reverse=True):
                st = prob.flat_state(h)
                st.update({"size": cfg.crit_check_size, "layers": cfg.crit_layers, "dofs": prob.dofs()})
                print0(f"[thickness] critical check 3d h = {h:.5g}, size {cfg.crit_check_size:g}: negative pivots "
                       f"{st['negative_eigenvalues']} (10κ: {st['negative_eigenvalues_10kappa']})", comm=comm)
                states.append(st)
    summary = {"scene": {"name": "sphere_ribbon_segment", "length": cfg.L, "size": cfg.crit_check_size,
                         "layers": cfg.crit_layers, "degree": cfg.degree3d, "quadrature": cfg.quadrature3d,
                         "kappa": cfg.kappa}, "model": "3d", "s0": cfg.s0, "s": cfg.s, "bracket": bracket,
               "converged": _certified(states), "states": states,
               "consistent": bool(states and states[0]["stable"] and not states[-1]["stable"]),
               "wall_time_s": {"total": time.perf_counter() - t0}}
    write_summary(folder, summary, comm=comm)
    return summary


def critical_2d(folder: Path, model: str, nx: int, ny: int, cfg: StudyConfig, comm=MPI.COMM_WORLD) -> dict:
    """Critical thickness of the flat segment for a 2D model: flat start without perturbation,
    continuation in s to the target at the largest h (saddle escape off: the iterates stay planar
    by the z → −z symmetry), then one solve per h of the bisection and its inertia."""
    from nemablend.solver.output import write_summary

    t0 = time.perf_counter()
    lo, hi = cfg.crit_bracket
    session = _flat_branch(flat_scene(cfg, model, hi, nx=nx, ny=ny), comm)
    P = session.problem
    rec = []

    def evaluate(h):
        P.set_h(h)  # the multiplier ∝ h, from the previous point's h (the first: the session's, = hi)
        r = P.solve(f"{model} flat h={h:.4g}")
        zmax = comm.allreduce(float(np.abs(P.y.x.array.reshape(-1, 3)[:, 2]).max(initial=0.0)), op=MPI.MAX)
        rec.append({"h": h, "negative_eigenvalues": r.negative_eigenvalues, "null_pivots": r.zero_pivots,
                    "stable": r.stable, "z_max": zmax, "newton_iterations": r.iterations,
                    "energy": P.energies()["total"]})
        print0(f"[thickness] critical {model}: h = {h:.5g}: negative pivots {r.negative_eigenvalues}, "
               f"null {r.zero_pivots}, max|z| {zmax:.1e}", comm=comm)
        return bool(r.stable)

    out = _bisect(evaluate, lo, hi, cfg.crit_rtol, lambda s: print0(s, comm=comm))
    summary = {"scene": {"name": "sphere_ribbon_segment", "length": cfg.L, "nx": nx, "ny": ny, "degree": 2},
               "model": model, "s0": cfg.s0, "s": cfg.s, "dofs": {"y": P.dofs()["y"]},
               "converged": _certified(rec), "bracket_found": out["bracket"] is not None, "critical": out, "states": rec,
               "wall_time_s": {"total": time.perf_counter() - t0}}
    write_summary(folder, summary, comm=comm)
    session.close()
    return summary


# ====================================================================== the study
def plan(cfg: StudyConfig) -> list[tuple[str, dict]]:
    """The points of the study, (key, how to solve it), thick to thin (cheap points first)."""
    pts = []
    hs = sorted(cfg.hs, reverse=True)
    for h in hs:
        size = cfg.size3d(h)
        nx, ny = cfg.cells2d(cfg.size2d(h))
        for m in cfg.models:
            spec = {"model": m, "h": h, "size": size, "layers": cfg.layers, "nx": nx, "ny": ny}
            pts.append((point_key(m, h), spec))
    for h in cfg.refinement_hs():
        size = cfg.size3d(h)
        nx, ny = cfg.cells2d(cfg.size2d(h))
        # 2D: the free-thickness model only (the one 3D is compared with), 1.5× the cells per direction
        # (2× took > 6 min per Newton pass at 61k dofs for the AL-constrained model on this machine)
        for m in [m for m in cfg.models if m in ("3d", "2d-blended-free")]:
            spec = {"model": m, "h": h, "size": size * cfg.refine_factor if m == "3d" else size, "layers": cfg.layers,
                    "nx": 2 * int(math.ceil(0.75 * nx)), "ny": int(math.ceil(1.5 * ny))}
            pts.append((point_key(m, h, "fine"), spec))
        if "3d" in cfg.models:
            pts.append((point_key("3d", h, "layers"), {"model": "3d", "h": h, "size": size, "layers": cfg.layers + 1}))
            if cfg.refine_kappa_factor:  # P3: the pointwise penalty is part of the discrete model
                pts.append((point_key("3d", h, "kappa"), {"model": "3d", "h": h, "size": size, "layers": cfg.layers,
                                                          "kappa": cfg.kappa * cfg.refine_kappa_factor}))
    if cfg.critical:
        nx, ny = cfg.cells2d(cfg.crit_size2d)
        for m in ("3d", "2d-blended", "2d-blended-free"):
            if m in cfg.models:
                pts.append((f"critical_{m}", {"model": m, "critical": True, "nx": nx, "ny": ny}))
        if cfg.crit_check_size is not None and "3d" in cfg.models:
            pts.append(("critical_3d_check", {"model": "3d", "critical_check": True}))
        if cfg.crit_size2d_fine is not None:  # mesh dependence of the 2D brackets
            nx, ny = cfg.cells2d(cfg.crit_size2d_fine)
            for m in ("2d-blended", "2d-blended-free"):
                if m in cfg.models:
                    pts.append((f"critical_{m}_fine", {"model": m, "critical": True, "nx": nx, "ny": ny}))
    return pts


def point_settings(cfg: StudyConfig, spec: dict) -> dict:
    """Every setting that defines a point's result (its spec, the actuation, the segment and the
    discretisation of its model): a stored point is reused only if these match."""
    s = {"s0": cfg.s0, "s": cfg.s, "length": cfg.L, **{k: v for k, v in spec.items()}}
    if spec.get("model") == "3d":
        s.pop("nx", None), s.pop("ny", None)  # the 2D mesh of the plan's row: not the 3D point's
        s.update(degree3d=cfg.degree3d, quadrature3d=cfg.quadrature3d, start3d=cfg.start3d, al_tol3d=cfg.al_tol3d,
                 kappa=spec.get("kappa", cfg.kappa))
        if spec.get("critical") or spec.get("critical_check"):
            s.update(crit_bracket=list(cfg.crit_bracket), crit_rtol=cfg.crit_rtol, crit_size=cfg.crit_size,
                     crit_layers=cfg.crit_layers, crit_check_size=cfg.crit_check_size)
        elif cfg.start3d == "lift2d":
            s["size2d"] = cfg.size2d(spec["h"])
    elif spec.get("critical"):
        s.update(crit_bracket=list(cfg.crit_bracket), crit_rtol=cfg.crit_rtol)
    return json.loads(json.dumps(s, default=list))


def _settings_key(settings: dict) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


def _check_stored_points(store: PointStore, specs: dict, cfg: StudyConfig) -> None:
    """Refuse a study folder whose finished points were computed with other settings (before anything
    is solved or config.json rewritten): a point is never relabelled with settings it was not computed with."""
    from nemablend.solver.errors import UserError

    for key, sp in specs.items():
        if not store.done(key):
            continue
        stored = store.load(key).get("study_point")
        if stored is None:  # computed before the settings were recorded (published studies): reused as is
            continue
        want = point_settings(cfg, sp)
        if stored.get("key") != _settings_key(want):
            diff = sorted(k for k in set(want) | set(stored.get("settings", {}))
                          if want.get(k) != stored.get("settings", {}).get(k))
            raise UserError(f"study folder {store.root}: point {key} was computed with other settings "
                            f"({', '.join(diff)}); use another --out, or remove {store.folder(key)}")


def run_study(out: str | Path, cfg: StudyConfig, comm=MPI.COMM_WORLD, analyse_only: bool = False) -> dict:
    """Solve every point not yet on disk, then compare (tables, figures, ``results.json`` in ``out``).

    A finished point is reused only if it was computed with this study's settings for it
    (:func:`point_settings`); otherwise the study is refused before anything is solved."""
    from nemablend.solver.mpiutils import collective
    from nemablend.solver.output import write_summary

    cfg.validate()
    out = Path(out)
    store = PointStore(out)
    specs = dict(plan(cfg))
    if not analyse_only:
        with collective(comm, "study folder"):
            if comm.rank == 0:
                _check_stored_points(store, specs, cfg)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "config.json", json.dumps(dataclasses.asdict(cfg), indent=1, default=list) + "\n")
    comm.Barrier()
    t0 = time.perf_counter()

    def solve(key: str, folder: Path) -> dict:
        sp = specs[key]
        m = sp["model"]
        t = time.perf_counter()
        if sp.get("critical_check"):
            res = critical_check_3d(folder, store.load("critical_3d")["critical"]["bracket"], cfg, comm)
        elif sp.get("critical"):
            res = critical_3d(folder, cfg, comm) if m == "3d" else critical_2d(folder, m, sp["nx"], sp["ny"], cfg, comm)
        elif m == "3d":
            c3 = dataclasses.replace(cfg, kappa=sp["kappa"]) if "kappa" in sp else cfg
            res = solve_3d_point(folder, sp["h"], sp["size"], sp["layers"], c3, comm=comm)
        else:
            res = solve_2d_point(folder, m, sp["h"], sp["nx"], sp["ny"], cfg, comm=comm)
        settings = point_settings(cfg, sp)
        res["study_point"] = {"settings": settings, "key": _settings_key(settings)}
        write_summary(folder, res, comm=comm)
        print0(f"[thickness] {key}: done in {time.perf_counter() - t:.1f} s (study {time.perf_counter() - t0:.0f} s)",
               comm=comm)
        return res

    if not analyse_only:
        run_points(list(specs), solve, store, log=lambda s: print0(s, comm=comm))
    results = None
    if comm.rank == 0:
        results = analyse(out, cfg, specs)
    return comm.bcast(results, root=0)


# ====================================================================== analysis (rank 0)
_MIRROR = np.array([1.0, 1.0, -1.0])


def _distance(ref_a: np.ndarray, X_a: np.ndarray, ref_b: np.ndarray, X_b: np.ndarray) -> float:
    """rms distance of two mid-surfaces after rigid alignment, up to the mirror x₃ → −x₃.

    The mirror image of a state is an equivalent state (the director is planar and uniform through
    the thickness, so the energy is invariant under x₃ → −x₃), and a proper rigid motion cannot map a
    cap curving up onto one curving down: near the transition (h = 0.014) the 3D and 2D solves end
    in mirror-image states."""
    return min(surface_distance(ref_a, X_a, ref_b, X_b)["rms"], surface_distance(ref_a, X_a * _MIRROR, ref_b, X_b)["rms"])


def _align_rms(X: np.ndarray, target: np.ndarray) -> float:
    """rms after rigid alignment of X onto target, up to the mirror x₃ → −x₃ (see :func:`_distance`)."""
    from nemablend.solver.diagnostics import rigid_align

    return min(rigid_align(X, target)["rms"], rigid_align(X * _MIRROR, target)["rms"])


def _grid_radius(ref: np.ndarray, X: np.ndarray, L: float, n: int = 41) -> float | None:
    """Radius of the sphere fitted to a surface sampled on a common n×n grid of S = [0, L]×[0, 1].

    The vertex fits (``sphere_radius``) weight each model's mesh differently; this samples every
    model at the same reference points, the surface interpolated linearly from its vertex values
    (the interpolation sag ~size²/(8R) is ≤ 6e-4 on the study's meshes). None if flat."""
    from scipy.interpolate import LinearNDInterpolator

    from nemablend.solver.diagnostics import fit_sphere

    g = np.linspace(0.0, 1.0, n)
    G = np.column_stack([np.repeat(g * L, n), np.tile(g, n)])
    q = LinearNDInterpolator(ref, X)(G)
    q = q[np.all(np.isfinite(q), axis=1)]
    try:
        R = fit_sphere(q)["radius"]
    except ValueError:
        return None
    return float(R) if R < 1e3 else None


def _profile_predictions(prof: dict, H: float, K: float) -> dict:
    """Compare one 3D profile with eq. phi_powers (J = 1 and measured J) and φ = x₃."""
    x3 = np.asarray(prof["x3"])
    phi = np.asarray(prof["phi"])
    J = prof["J"]
    h = float(x3.max())
    kl_free = kl_profile(x3, H, K, J)
    kl_paper = kl_profile(x3, H, K, 1.0)
    thick = float(phi[-1] - phi[0])
    pred_paper = 2 * h + (2 / 3) * h ** 3 * (6 * H ** 2 - K)
    pred_free = 2 * h / J + (2 / 3) * h ** 3 * (6 * H ** 2 - K) / J ** 3
    return {"x": prof["x"], "y": prof["y"], "J": J, "phi_prime0": prof["phi_prime0"], "inv_J": 1 / J,
            "phi_quadratic": prof["phi_quadratic"], "pred_quadratic_free": -H / J ** 2, "pred_quadratic_paper": -H,
            "dev_kl_free": float(np.max(np.abs(phi - kl_free))), "dev_kl_paper": float(np.max(np.abs(phi - kl_paper))),
            "dev_classical": float(np.max(np.abs(phi - x3))),
            "thickness_2h_prime": thick, "thickness_pred_free": pred_free, "thickness_pred_paper": pred_paper,
            "thickness_err_free": thick - pred_free, "thickness_err_paper": thick - pred_paper,
            "max_tangential_offset": prof.get("max_tangential_offset")}


def _orientation(mid: dict, ref_def: tuple) -> float:
    """+1 if the sphere's centre lies on the −ν side (ν = ∂ₓf×∂ᵧf/|·|, H = +1/R), −1 otherwise."""
    ref, X = ref_def
    c = np.asarray(mid.get("sphere_center") or [0, 0, 0], float)
    # normal at the vertex nearest the centre of S by a local plane fit of the deformed neighbours
    i = np.argmin(np.sum((ref - ref.mean(axis=0)) ** 2, axis=1))
    d = np.sum((ref - ref[i]) ** 2, axis=1)
    nb = np.argsort(d)[:12]
    A = np.c_[ref[nb] - ref[i], np.ones(len(nb))]
    coef, *_ = np.linalg.lstsq(A, X[nb], rcond=None)
    nu = np.cross(coef[0], coef[1])
    nu /= np.linalg.norm(nu)
    return 1.0 if (X[i] - c) @ nu > 0 else -1.0


def analyse(out: Path, cfg: StudyConfig, specs: dict | None = None) -> dict:
    """Tables, figures and ``results.json`` from the stored points (rank 0 only; numpy/matplotlib)."""
    out = Path(out)
    store = PointStore(out)
    specs = specs if specs is not None else dict(plan(cfg))
    L = cfg.L
    ribs = {"paper": SphereRibbon(cfg.s0, cfg.s, model=AREA_PRESERVING),
            "free": SphereRibbon(cfg.s0, cfg.s, model=FREE_THICKNESS)}
    f1 = {k: float(min_stretching_density(cfg.s0, cfg.s, m)) for k, m in (("paper", AREA_PRESERVING), ("free", FREE_THICKNESS))}
    f3 = {k: r.densities()["f3"] for k, r in ribs.items()}

    def load(key):
        return store.load(key) if store.done(key) else None

    def mid(key):
        return read_midsurface(store.folder(key) / "midsurface.csv")

    hs = sorted(cfg.hs, reverse=True)
    rows_e, rows_d, rows_r, rows_p, rows_t = [], [], [], [], []
    for h in hs:
        pts = {m: load(point_key(m, h)) for m in cfg.models}
        e = {m: (p["energy"]["per_area"] if p else float("nan")) for m, p in pts.items()}
        row = {"h": h, **{f"E/A {m}": e[m] for m in cfg.models}}
        for m in MODELS_2D:
            if m in e and "3d" in e:
                row[f"3d - {m}"] = e["3d"] - e[m]
        row["h f1 (free)"] = h * f1["free"]
        row["h f1 (paper)"] = h * f1["paper"]
        row["h^3 f3 (free)"] = h ** 3 * f3["free"]
        if pts.get("3d"):
            row["3d excess"] = e["3d"] - h * f1["free"]
            row["3d excess / h^3 f3"] = row["3d excess"] / (h ** 3 * f3["free"])
        if pts.get("2d-blended-free"):  # the free model's bending + edge energy on the segment
            row["free excess / h^3 f3"] = (e["2d-blended-free"] - h * f1["free"]) / (h ** 3 * f3["free"])
        rows_e.append(row)
        # (b) distances
        drow = {"h": h}
        if pts.get("3d"):
            r3, X3 = mid(point_key("3d", h))
            for m in MODELS_2D:
                if pts.get(m):
                    r2, X2 = mid(point_key(m, h))
                    drow[f"3d-{m} rms"] = _distance(r3, X3, r2, X2)
            for k, rib in ribs.items():
                drow[f"3d-sphere {k} rms"] = _align_rms(X3, rib.shape(r3[:, 0], r3[:, 1]))
        for m in MODELS_2D:
            if pts.get(m):
                r2, X2 = mid(point_key(m, h))
                rib = ribs["free"] if m.endswith("free") else ribs["paper"]
                drow[f"{m}-own sphere rms"] = _align_rms(X2, rib.shape(r2[:, 0], r2[:, 1]))
        rows_d.append(drow)
        # (e) radii
        rrow = {"h": h}
        for m in cfg.models:
            rrow[f"R {m}"] = pts[m]["midsurface"].get("sphere_radius") if pts.get(m) else None
            rrow[f"sphere rms {m}"] = pts[m]["midsurface"].get("sphere_rms") if pts.get(m) else None
        for m in cfg.models:  # the same sample points for every model (vertex fits weight the meshes differently)
            rrow[f"Rg {m}"] = _grid_radius(*mid(point_key(m, h)), L) if pts.get(m) else None
        rows_r.append(rrow)
        # (c), (d) profiles
        p3 = pts.get("3d")
        if p3 and p3.get("thickness_profiles"):
            R3 = p3["midsurface"].get("sphere_radius") or float("inf")
            sign = _orientation(p3["midsurface"], mid(point_key("3d", h))) if np.isfinite(R3) else 1.0
            H, K = sign / R3, 1 / R3 ** 2
            for prof in p3["thickness_profiles"]:
                c = _profile_predictions(prof, H, K)
                rows_p.append({"h": h, **c})
            rows_t.append({"h": h, **{k: np.mean([r[k] for r in rows_p if r["h"] == h]) for k in
                                      ("J", "thickness_2h_prime", "thickness_pred_free", "thickness_pred_paper",
                                       "thickness_err_free", "thickness_err_paper")}})
    res: dict[str, Any] = {"config": dataclasses.asdict(cfg), "energy": rows_e, "distance": rows_d, "radius": rows_r,
                           "profiles": rows_p, "thickness": rows_t,
                           "reference": {"R_paper": ribs["paper"].R, "R_free": ribs["free"].R, "f1": f1, "f3": f3,
                                         "J_free": float(rho(cfg.s0, cfg.s)) ** (1 / 6)}}
    # ---------------- fitted slopes (finest 3 levels) and figures
    hh = [r["h"] for r in rows_e]
    slopes = {}
    figs = {}
    ser = {}
    for m in MODELS_2D:
        k = f"3d - {m}"
        if any(k in r for r in rows_e):
            ser[f"|E3d - E {m}|/A"] = (hh, [r.get(k, np.nan) for r in rows_e])
    if any("3d excess" in r for r in rows_e):
        ser["E3d/A - h f1min (free)"] = (hh, [r.get("3d excess", np.nan) for r in rows_e])
        ser["h^3 f3 (free, analytic)"] = (hh, [r["h^3 f3 (free)"] for r in rows_e])
    if ser:
        slopes["energy"] = loglog_plot(out / "energy.png", ser, "h", "energy per unit area",
                                       "(a) 3D vs 2D: energy per unit area differences")
        figs["energy"] = "energy.png"
    ser = {k: (hh, [r.get(k, np.nan) for r in rows_d]) for k in rows_d[0] if k != "h"} if rows_d else {}
    if ser:
        slopes["distance"] = loglog_plot(out / "distance.png", ser, "h", "rms distance after rigid alignment",
                                         "(b) mid-surface distances")
        figs["distance"] = "distance.png"
    if rows_p:
        hp = sorted({r["h"] for r in rows_p}, reverse=True)
        agg = lambda k: [np.max([abs(r[k]) for r in rows_p if r["h"] == h]) for h in hp]  # noqa: E731
        ser = {"max|phi3d - phiKL(J)|": (hp, agg("dev_kl_free")), "max|phi3d - phiKL(J=1)|": (hp, agg("dev_kl_paper")),
               "max|phi3d - x3|": (hp, agg("dev_classical")),
               "|phi'(0) - 1/J|": (hp, [np.max([abs(r["phi_prime0"] - r["inv_J"]) for r in rows_p if r["h"] == h]) for h in hp])}
        slopes["profile"] = loglog_plot(out / "profile.png", ser, "h", "deviation", "(c) through-thickness profile")
        figs["profile"] = "profile.png"
        ht = [r["h"] for r in rows_t]
        ser = {"|2h' - pred free|": (ht, [r["thickness_err_free"] for r in rows_t]),
               "|2h' - pred paper|": (ht, [r["thickness_err_paper"] for r in rows_t])}
        slopes["thickness"] = loglog_plot(out / "thickness.png", ser, "h", "thickness error", "(d) deformed thickness 2h'")
        figs["thickness"] = "thickness.png"
        _profile_figure(out / "profiles_phi.png", rows_p, store, hs)
        figs["profiles_phi"] = "profiles_phi.png"
    ser = {}
    for m, key in (("3d", "free"), ("2d-blended", "paper"), ("2d-blended-free", "free")):
        if m in cfg.models:
            ser[f"Rg {m} - R0 ({key})"] = (hh, [(r.get(f"Rg {m}") or np.nan) - ribs[key].R for r in rows_r])
    if ser:
        slopes["radius"] = loglog_plot(out / "radius.png", ser, "h", "R(h) - R(h->0)",
                                       "(e) sphere radius (fit on a common 41x41 grid of S)")
        figs["radius"] = "radius.png"
    res["slopes"] = slopes
    res["figures"] = figs
    # ---------------- refinement (discretisation error) at the refined h
    res["refinement"] = [r for h in cfg.refinement_hs() for r in _refinement(store, cfg, h, rows_e, rows_r)]
    # ---------------- critical thicknesses
    crit = {}
    for m in ("3d", "2d-blended", "2d-blended-free", "2d-blended_fine", "2d-blended-free_fine"):
        p = load(f"critical_{m}")
        if p:
            crit[m] = {"bracket": p["critical"]["bracket"], "h_critical": p["critical"]["h_critical"],
                       "mesh": p["scene"], "dofs": p["dofs"]}
    res["critical"] = crit
    chk = load("critical_3d_check")
    res["critical_check"] = chk["states"] if chk else []
    res["tables"] = write_tables(out, res, cfg)
    atomic_write_text(out / "results.json", json.dumps(_clean(res), indent=1) + "\n")
    return _clean(res)


def _profile_figure(path: Path, rows_p: list, store: PointStore, hs: Sequence[float]) -> None:
    """φ(x₃)/h − x₃/h (the deviation from the classical profile) of 3D vs eq. phi_powers, per h."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for h in hs:
        p = store.load(point_key("3d", h)) if store.done(point_key("3d", h)) else None
        if not p or not p.get("thickness_profiles"):
            continue
        prof = p["thickness_profiles"][len(p["thickness_profiles"]) // 2]
        c = [r for r in rows_p if r["h"] == h and abs(r["y"] - prof["y"]) < 1e-12][0]
        x3, phi = np.asarray(prof["x3"]), np.asarray(prof["phi"])
        ln = ax.plot(x3 / h, (phi - x3) / h, "o", label=f"3D h={h:g}")[0]
        z = np.linspace(-1, 1, 41) * h
        H = -c["pred_quadratic_paper"]
        K = H ** 2
        ax.plot(z / h, (kl_profile(z, H, K, c["J"]) - z) / h, "-", color=ln.get_color(), label=f"KL(J) h={h:g}")
    ax.axhline(0, color="k", lw=0.8, label="classical φ = x₃")
    ax.set_xlabel("x₃/h")
    ax.set_ylabel("(φ − x₃)/h")
    ax.set_title("(c) φ(x₃) at (L/2, 1/2): 3D vs eq. phi_powers with J")
    ax.legend(fontsize=7)
    save_figure(fig, path, dpi=120, bbox_inches="tight")


def _refinement(store: PointStore, cfg: StudyConfig, h: float, rows_e: list | None = None,
                rows_r: list | None = None) -> list[dict]:
    """|Q(coarse) − Q(refined)| at h for each model and refinement, beside the 3D–2D effects it must resolve.

    For the 3D rows the discretisation-error estimate (the change under refinement) of E/A, R and the
    mid-surface is reported next to the differences the study reports at this h: |E3D − E_free|/A,
    |E3D − E_paper|/A, |R3D − R_free| and the rms distance 3D–free 2D surface, and each ratio
    error/effect (< 1: the effect is resolved by this refinement)."""
    rows = []
    e_row = next((r for r in rows_e or [] if r["h"] == h), {})
    r_row = next((r for r in rows_r or [] if r["h"] == h), {})
    dist = None
    if store.done(point_key("3d", h)) and store.done(point_key("2d-blended-free", h)):
        r3, X3 = read_midsurface(store.folder(point_key("3d", h)) / "midsurface.csv")
        r2, X2 = read_midsurface(store.folder(point_key("2d-blended-free", h)) / "midsurface.csv")
        dist = _distance(r3, X3, r2, X2)
    labels = {"fine": f"in-plane x{cfg.refine_factor:g}", "layers": "layers +1",
              "kappa": f"kappa x{cfg.refine_kappa_factor:g}" if cfg.refine_kappa_factor else "kappa"}
    for m, variant in [(m, v) for m in cfg.models for v in ("fine", "layers", "kappa")]:
        a, b = point_key(m, h), point_key(m, h, variant)
        if not (store.done(a) and store.done(b)):
            continue
        pa, pb = store.load(a), store.load(b)
        row = {"model": m, "refined": labels[variant] if m == "3d" else "cells x1.5", "h": h,
               "dofs coarse": sum(v for v in pa["dofs"].values() if isinstance(v, (int, float))),
               "dofs fine": sum(v for v in pb["dofs"].values() if isinstance(v, (int, float))),
               "E/A coarse": pa["energy"]["per_area"], "E/A fine": pb["energy"]["per_area"],
               "dE/A": abs(pa["energy"]["per_area"] - pb["energy"]["per_area"]),
               "R coarse": pa["midsurface"].get("sphere_radius"), "R fine": pb["midsurface"].get("sphere_radius")}
        ra, Xa = read_midsurface(store.folder(a) / "midsurface.csv")
        rb, Xb = read_midsurface(store.folder(b) / "midsurface.csv")
        row["Rg coarse"], row["Rg fine"] = _grid_radius(ra, Xa, cfg.L), _grid_radius(rb, Xb, cfg.L)
        if row["Rg coarse"] and row["Rg fine"]:
            row["dRg"] = abs(row["Rg coarse"] - row["Rg fine"])
        row["surface rms coarse-fine"] = _distance(ra, Xa, rb, Xb)
        if m == "3d":
            if pa.get("thickness_profiles") and pb.get("thickness_profiles"):
                row["dphi'(0)"] = max(abs(u["phi_prime0"] - v["phi_prime0"]) for u, v in
                                      zip(pa["thickness_profiles"], pb["thickness_profiles"]))
            eff = {"abs(E3d-Efree)/A": abs(e_row.get("3d - 2d-blended-free", np.nan)),
                   "abs(E3d-Epaper)/A": abs(e_row.get("3d - 2d-blended", np.nan)),
                   "abs(Rg3d-Rgfree)": abs((r_row.get("Rg 3d") or np.nan) - (r_row.get("Rg 2d-blended-free") or np.nan)),
                   "rms 3d-free": dist if dist is not None else np.nan}
            row.update(eff)
            row["dE/abs(E3d-Efree)"] = row["dE/A"] / eff["abs(E3d-Efree)/A"]
            row["dE/abs(E3d-Epaper)"] = row["dE/A"] / eff["abs(E3d-Epaper)/A"]
            if "dRg" in row:
                row["dRg/abs(Rg3d-Rgfree)"] = row["dRg"] / eff["abs(Rg3d-Rgfree)"]
            row["dsurf/rms 3d-free"] = row["surface rms coarse-fine"] / eff["rms 3d-free"]
            kf = point_key("2d-blended-free", h, "fine")
            if variant == "fine" and store.done(kf):  # the difference with both sides refined
                pf = store.load(kf)
                row["E3d-Efree both refined"] = pb["energy"]["per_area"] - pf["energy"]["per_area"]
                rb2, Xb2 = read_midsurface(store.folder(kf) / "midsurface.csv")
                row["rms 3d-free both refined"] = _distance(rb, Xb, rb2, Xb2)
                row["Rg 3d fine"] = _grid_radius(rb, Xb, cfg.L)
                row["Rg free fine"] = _grid_radius(rb2, Xb2, cfg.L)
        rows.append(row)
    return rows


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_tables(out: Path, res: dict, cfg: StudyConfig) -> str:
    """All tables as one Markdown file ``tables.md`` (also returned)."""
    md = [f"# h-study tables (segment L = {cfg.L:.4g}, s0 = {cfg.s0}, s = {cfg.s})\n"]
    r = res["reference"]
    md.append(f"h → 0 references: R paper {r['R_paper']:.6f}, R free {r['R_free']:.6f}; f1min paper {r['f1']['paper']:.6f}, "
              f"free {r['f1']['free']:.6f}; f3 paper {r['f3']['paper']:.6f}, free {r['f3']['free']:.6f}; "
              f"J free {r['J_free']:.6f}.\n")
    sec = [("(a) energy per unit area", "energy"), ("(b) rms distances after rigid alignment", "distance"),
           ("(e) sphere radius", "radius")]
    for title, k in sec:
        rows = res[k]
        if rows:
            cols = list(dict.fromkeys(c for row in rows for c in row))
            md.append(f"## {title}\n\n" + markdown_table(rows, cols))
    if res["profiles"]:
        cols = ["h", "y", "J", "phi_prime0", "inv_J", "phi_quadratic", "pred_quadratic_free", "dev_kl_free",
                "dev_kl_paper", "dev_classical"]
        md.append("## (c) through-thickness profiles at (L/2, y)\n\n" + markdown_table(res["profiles"], cols))
        cols = ["h", "J", "thickness_2h_prime", "thickness_pred_free", "thickness_pred_paper", "thickness_err_free",
                "thickness_err_paper"]
        md.append("## (d) deformed thickness 2h' (mean over the sample points)\n\n" + markdown_table(res["thickness"], cols))
    if res.get("slopes"):
        lines = ["## fitted slopes (finest 3 levels)\n"]
        for fig, d in res["slopes"].items():
            for lab, v in d.items():
                lines.append(f"- {fig}: {lab}: {v:.3f}" if v is not None and np.isfinite(v) else f"- {fig}: {lab}: n/a")
        md.append("\n".join(lines) + "\n")
    if res["refinement"]:
        cols = ["model", "refined", "h", "dofs coarse", "dofs fine", "E/A coarse", "E/A fine", "dE/A", "Rg coarse",
                "Rg fine", "dRg", "R coarse", "R fine", "surface rms coarse-fine", "dphi'(0)"]
        md.append("## refinement (discretisation error)\n\n" + markdown_table(res["refinement"], cols))
        rows3 = [r for r in res["refinement"] if r["model"] == "3d"]
        if rows3:
            cols = ["refined", "h", "dE/A", "abs(E3d-Efree)/A", "dE/abs(E3d-Efree)", "abs(E3d-Epaper)/A", "dE/abs(E3d-Epaper)", "dRg",
                    "abs(Rg3d-Rgfree)", "dRg/abs(Rg3d-Rgfree)", "surface rms coarse-fine", "rms 3d-free", "dsurf/rms 3d-free"]
            md.append("## 3D discretisation error against the 3D–2D differences it must resolve (ratio < 1: resolved)\n\n"
                      + markdown_table(rows3, cols))
            rowsb = [r for r in rows3 if "E3d-Efree both refined" in r]
            if rowsb:
                md.append("## 3D − free 2D with both sides refined (in-plane 3D ×0.7, 2D cells ×1.5)\n\n" + markdown_table(
                    rowsb, ["h", "abs(E3d-Efree)/A", "E3d-Efree both refined", "rms 3d-free", "rms 3d-free both refined",
                            "Rg 3d fine", "Rg free fine"]))
    if res["critical"]:
        rows = [{"model": m, "h_c": v["h_critical"], "bracket": v["bracket"], "mesh": v["mesh"], "dofs": v.get("dofs")}
                for m, v in res["critical"].items()]
        md.append("## critical thickness of the flat state\n\n" + markdown_table(rows, ["model", "h_c", "bracket", "mesh", "dofs"]))
    if res.get("critical_check"):
        md.append("## 3D flat-state certificate at the bracket ends on a finer mesh\n\n" + markdown_table(
            res["critical_check"], ["h", "size", "layers", "dofs", "negative_eigenvalues", "negative_eigenvalues_10kappa",
                                    "stable", "newton_iterations", "midsurface_z_span"]))
    text = "\n".join(md)
    atomic_write_text(out / "tables.md", text)
    return text


# ====================================================================== segment vs full ribbon
def segment_check(out: str | Path, h: float, cfg: StudyConfig, comm=MPI.COMM_WORLD,
                  lengths: dict | None = None) -> dict:
    """How much the segment reduction changes what the study reports, at one h.

    Solves, at the study's mesh size for h, the 3D slab and the free-thickness 2D model on segments
    of several lengths (default: 3D on L and 2L; 2D also on the full ribbon ℓ — a full 3D ribbon
    at the study's resolution is ~10× the dofs of L = 1, beyond this machine), and reports E/A, the
    energy above the stretching minimum (E/A − h f₁min, free), R (vertex fit) and Rg (the fit on a
    41×41 grid of [0, L]×[0, 1], as in the study's tables), the 3D − 2D energy difference per area
    and the wall-time ratios. Points are stored like the study's (resumable)."""
    out = Path(out)
    store = PointStore(out)
    ell = SphereRibbon(cfg.s0, cfg.s).ell
    L = cfg.L
    lengths = lengths or {"3d": [L, 2 * L], "2d-blended-free": [L, 2 * L, ell]}
    size = cfg.size3d(h)
    specs = {}
    for m, Ls in lengths.items():
        for Lk in Ls:
            tag = "full" if abs(Lk - ell) < 1e-9 else f"L{Lk:.4g}"
            key = point_key(m, h, tag) if abs(Lk - L) > 1e-12 else point_key(m, h)
            nx, ny = cfg.cells2d(cfg.size2d(h), Lk)
            specs[key] = (m, Lk, nx, ny)

    def solve(key, folder):
        m, Lk, nx, ny = specs[key]
        if m == "3d":
            return solve_3d_point(folder, h, size, cfg.layers, cfg, length=Lk, comm=comm)
        return solve_2d_point(folder, m, h, nx, ny, cfg, length=Lk, comm=comm)

    pts = run_points(list(specs), solve, store, log=lambda s: print0(s, comm=comm))
    res = {}
    if comm.rank == 0:
        rows = []
        f1min = float(min_stretching_density(cfg.s0, cfg.s, FREE_THICKNESS))
        allL = sorted({Lk for (_, Lk, _, _) in specs.values()})
        t_ref = {}
        for Lk in allL:
            row = {"L": Lk}
            for key, (m, L2, _, _) in specs.items():
                if L2 != Lk or not pts.get(key):
                    continue
                p = pts[key]
                row[f"E/A {m}"] = p["energy"]["per_area"]
                row[f"excess/A {m}"] = p["energy"]["per_area"] - h * f1min
                row[f"R {m}"] = p["midsurface"].get("sphere_radius")
                ref, X = read_midsurface(store.folder(key) / "midsurface.csv")
                row[f"Rg {m}"] = _grid_radius(ref, X, Lk)
                row[f"dofs {m}"] = sum(v for v in p["dofs"].values() if isinstance(v, (int, float)))
                t = p["wall_time_s"]["total"]
                t_ref.setdefault(m, t)
                row[f"time {m} (s)"] = t
                row[f"cost ratio {m}"] = t / t_ref[m]
            if "E/A 3d" in row and "E/A 2d-blended-free" in row:
                row["E/A 3d - 2d-free"] = row["E/A 3d"] - row["E/A 2d-blended-free"]
            rows.append(row)
        res = {"h": h, "size": size, "rows": rows}
        cols = list(dict.fromkeys(c for row in rows for c in row))
        atomic_write_text(out / "segment_check.md", f"# segment length check, h = {h}, 3D size {size:.4g} "
                          f"(ℓ = {ell:.4f})\n\n" + markdown_table(rows, cols))
        atomic_write_text(out / "segment_check.json", json.dumps(_clean(res), indent=1) + "\n")
    return comm.bcast(res, root=0)


# ====================================================================== command line
#: the CI-sized study (tests/test_thickness_study.py, ``--quick``): two thicknesses in the curved regime
QUICK = dict(hs=(0.01, 0.007), size_fixed=0.14, size2d_fixed=0.07, refine=False, critical=False,
             models=("3d", "2d-blended", "2d-blended-free"))


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments of ``nemablend study thickness`` and of ``demos/thickness_study.py``."""
    ap.add_argument("scene", nargs="?", default=None,
                    help="a scene (built-in name or TOML file); the sphere ribbon (ribbon domain and director, "
                         "uniform s > s0) gets the study with the closed-form comparisons, any other scene the "
                         "scene study (3D against the 2D models through nemablend solve's path); default: the "
                         "ribbon segment L = 1 at s0 = 0.5, s = 1")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the scene (as for nemablend solve)")
    ap.add_argument("--out", default="results/thickness", help="study folder (points are reused when rerun)")
    ap.add_argument("--hs", type=float, nargs="+", default=None, help="half-thicknesses (default 0.03 … 0.0025)")
    ap.add_argument("--length", default="1.0", help="segment length L, or 'full' for the ribbon's ℓ")
    ap.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                    help=f"models to solve (ribbon study: {', '.join(ALL_MODELS)}; scene study: any scene model "
                         f"but 3d-area, default 3d 2d-blended-free 2d-blended-free-relaxed 2d-blended)")
    ap.add_argument("--levels", type=float, nargs="+", default=None,
                    help="scene study: in-plane size factors of the mesh refinement (default 1 0.5)")
    ap.add_argument("--continuation-step", type=float, default=None,
                    help="scene study: the continuation step of every point (default: the scene's)")
    ap.add_argument("--p2-legacy", action="store_true",
                    help="the first study's 3D discretisation (P2, q = 2, sphere start, size 0.5√(hR)): locks in bending")
    ap.add_argument("--degree3d", type=int, default=None, choices=(2, 3), help="3D Lagrange degree (default 3)")
    ap.add_argument("--quadrature3d", type=int, default=None, help="3D quadrature degree (default 4)")
    ap.add_argument("--start3d", default=None, choices=("sphere", "lift2d"), help="3D start (default lift2d)")
    ap.add_argument("--size-factor", type=float, default=None, help="3D size = factor·√(hR) (default 0.7)")
    ap.add_argument("--size-max", type=float, default=None, help="largest 3D size (default 0.125)")
    ap.add_argument("--size", type=float, default=None, help="one 3D size for all h (overrides the rule)")
    ap.add_argument("--size2d", type=float, default=None, help="one 2D size for all h (overrides the rule)")
    ap.add_argument("--layers", type=int, default=None, help="3D element layers through the thickness (default 1)")
    ap.add_argument("--kappa", type=float, default=None, help="3D AL/penalty parameter (default 1e3)")
    ap.add_argument("--refine-hs", type=float, nargs="+", default=None, help="refine at these h (default 0.01 0.0035)")
    ap.add_argument("--no-refine", action="store_true", help="skip the refinement")
    ap.add_argument("--no-critical", action="store_true", help="skip the critical-thickness bisections")
    ap.add_argument("--crit-size", type=float, default=None, help="3D size of the flat-state bisection (default 0.1)")
    ap.add_argument("--crit-rtol", type=float, default=None, help="relative bracket width (default 0.05)")
    ap.add_argument("--segment-check", type=float, default=None, metavar="H",
                    help="also compare segment and full ribbon at this h (3D and 2D free-thickness)")
    ap.add_argument("--quick", action="store_true", help="the CI-sized study: h = 0.01, 0.007, 3D P3 size 0.14, 2D size 0.07, "
                    "no stretch model, no bisection/refinement")
    ap.add_argument("--analyse-only", action="store_true", help="only recompute tables/figures from stored points")


def is_sphere_ribbon(name_or_file: str, overrides: Sequence[str] = ()) -> bool:
    """Whether a scene is the sphere ribbon (this module's study) rather than any other scene (``solver.hstudy``)."""
    from nemablend.solver import scene as scn

    sc = scn.load(name_or_file, list(overrides))
    return (sc.domain.kind == "ribbon" and sc.director.kind == "ribbon" and sc.uniform_activation
            and sc.s > sc.s0)


def scene_settings(name_or_file: str, overrides: Sequence[str] = ()) -> dict:
    """s0, s and the segment length of a ribbon scene for the study (validated like ``nemablend solve``).

    The study's point solvers and its analysis (the closed-form zones of both models, their f₁ minima
    and f₃) are those of the sphere ribbon: a scene with another domain, director or a patterned
    activation is refused with one line naming the key."""
    from nemablend.solver import scene as scn

    sc = scn.load(name_or_file, list(overrides))
    if sc.domain.kind != "ribbon":
        raise scn.SceneError(f"scene key 'domain.kind' = {sc.domain.kind!r}: the h-study runs on ribbon scenes "
                             "(its analysis compares with the closed-form sphere ribbon)")
    if sc.director.kind != "ribbon":
        raise scn.SceneError(f"scene key 'director.kind' = {sc.director.kind!r}: the h-study needs the ribbon director")
    if not sc.uniform_activation or not sc.s > sc.s0:
        raise scn.SceneError(f"scene key 's' = {sc.s!r}: the h-study needs a uniform s > s0 (the sphere ribbon)")
    return {"s0": sc.s0, "s": sc.s, "length": None if sc.domain.length == "full" else float(sc.domain.length)}


def config_from_args(a: argparse.Namespace) -> StudyConfig:
    kw: dict[str, Any] = {}
    if a.p2_legacy:
        kw.update(P2_LEGACY)
    if a.quick:
        kw.update(QUICK)
    if a.hs:
        kw["hs"] = tuple(a.hs)
    kw["length"] = None if str(a.length) == "full" else float(a.length)
    if getattr(a, "scene", None):
        kw.update(scene_settings(a.scene, a.overrides))
    if a.models is not None:
        kw["models"] = tuple(a.models)
    for name in ("degree3d", "quadrature3d", "start3d", "size_factor", "size_max", "layers", "kappa", "crit_size",
                 "crit_rtol"):
        if getattr(a, name) is not None:
            kw[name] = getattr(a, name)
    if a.size is not None:
        kw["size_fixed"] = a.size
    if a.size2d is not None:
        kw["size2d_fixed"] = a.size2d
    if a.refine_hs:
        kw["refine_hs"] = tuple(a.refine_hs)
    if a.no_refine:
        kw["refine"] = False
    if a.no_critical:
        kw["critical"] = False
    return StudyConfig(**kw)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``thickness`` on the ``nemablend study`` sub-parsers (called by solver/cli.py)."""
    p = subparsers.add_parser("thickness", help="the h-study: 3D slab vs the 2D models",
                              description=__doc__.split("\n")[0])
    add_arguments(p)
    return p


def main(args: argparse.Namespace | Sequence[str] | None = None, rest: Sequence[str] | None = None) -> int:
    """Run the study from parsed ``args`` (the CLI) or from an argv list (the demo)."""
    if args is None or isinstance(args, (list, tuple)):
        ap = argparse.ArgumentParser(prog="nemablend study thickness", description=__doc__.split("\n")[0])
        add_arguments(ap)
        args = ap.parse_args(list(args) if args is not None else None)
    elif rest:
        raise SystemExit(f"nemablend study thickness: unrecognised arguments {list(rest)}")
    if args.scene and not is_sphere_ribbon(args.scene, args.overrides):
        from nemablend.solver import hstudy

        args.models_given = args.models is not None
        return hstudy.main(args)
    for name in ("levels", "continuation_step"):
        if getattr(args, name) is not None:
            raise SystemExit(f"nemablend study thickness: --{name.replace('_', '-')} is an option of the scene study "
                             "(scenes other than the sphere ribbon)")
    cfg = config_from_args(args)
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    print0(f"[thickness] study in {args.out}: hs = {list(cfg.hs)}, L = {cfg.L:.4g}, models {list(cfg.models)}, "
           f"{comm.size} rank(s)", comm=comm)
    res = run_study(args.out, cfg, comm, analyse_only=args.analyse_only)
    if args.segment_check:
        segment_check(args.out, args.segment_check, cfg, comm)
    if comm.rank == 0:
        print(res["tables"], flush=True)
    print0(f"[thickness] finished in {time.perf_counter() - t0:.0f} s; tables: {args.out}/tables.md", comm=comm)
    return 0
