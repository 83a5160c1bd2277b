"""The h-study on any scene: the 3D slab against the 2D models as the thickness shrinks.

Every *point* (a model at one half-thickness h and one mesh level) is the scene with ``model``, ``h``
and the in-plane size ``level × size₀`` set, solved by the one path :func:`nemablend.solver.run.solve`
(``size₀``: the scene's ``domain.size``, else its length-scale rule at that h). A point is stored in
``<out>/points/<model>_h<h>_r<level>/`` (the solve's summary.json and midsurface.csv) and reused by a
rerun only if its scene key (:meth:`Scene.key`, a hash of every setting that defines the result)
matches; a folder holding a point computed with other settings is refused, never relabelled.

The comparison: the energy per area, its excess over the stretching bound,

    c(h) = (E − h F₁) / (h³ A),    F₁ = ∫ f₁,min(s(x)) dA

(the pointwise minimum of the stretching density of the model's family: free thickness for ``3d`` and
the free-thickness 2D models, area-preserving for the paper's; for the 3D slab h F₁ is a strict lower
bound, so c ≥ 0 up to the discretisation; on a disk F₁ and A are those of the meshed polygon, whose
area the defect diagnostics report), i.e. the O(h³) coefficient of E = h F₁ + h³ F₃ + …, and
the gaps (E_3d − E_model)/A with their fitted rates in h: a 2D model that is the slab's limit at O(h³)
has a gap o(h³). Tables (Markdown), a figure (PNG) and ``results.json`` are written to ``<out>``.

The sphere ribbon has its own study with the closed-form comparisons (:mod:`nemablend.solver.thickness`);
``nemablend study thickness SCENE`` runs this one for every other scene.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from mpi4py import MPI

from nemablend.solver.errors import UserError
from nemablend.solver.mpiutils import collective, print0
from nemablend.solver.scene import Scene, validate
from nemablend.solver.study import PointStore, fit_slope, markdown_table

MODELS = ("3d", "2d-blended-free", "2d-blended-free-relaxed", "2d-blended")


@dataclasses.dataclass
class SceneStudy:
    """What the study solves.

    Attributes:
        hs: half-thicknesses.
        models: scene models to compare (the first ``3d`` is the reference of the gaps).
        levels: in-plane size factors (1: the base size; < 1 refines).
        continuation_step: the continuation step of every point (None: the scene's).
        size3d, size2d: base in-plane size of the 3D / 2D points (None: the scene's ``domain.size``,
            else its length-scale rule at each h).
    """

    hs: Sequence[float] = (0.1, 0.07, 0.05, 0.035)
    models: Sequence[str] = MODELS
    levels: Sequence[float] = (1.0, 0.5)
    continuation_step: float | None = None
    size3d: float | None = None
    size2d: float | None = None

    def validate(self) -> None:
        from nemablend.solver.scene import MODELS as SCENE_MODELS

        if not self.hs or any(not (isinstance(h, (int, float)) and 0 < h <= 1) for h in self.hs):
            raise UserError(f"study key 'hs' = {list(self.hs)}: half-thicknesses in (0, 1]")
        bad = [m for m in self.models if m not in SCENE_MODELS or m == "3d-area"]
        if bad or not self.models:
            raise UserError(f"study key 'models' = {list(self.models)}: choose from "
                            f"{', '.join(m for m in SCENE_MODELS if m != '3d-area')}")
        if not self.levels or any(not (0 < f <= 4) for f in self.levels):
            raise UserError(f"study key 'levels' = {list(self.levels)}: size factors in (0, 4]")
        for k in ("size3d", "size2d", "continuation_step"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise UserError(f"study key '{k}' = {v!r}: a number in (0, 1], or unset")


def point_key(model: str, h: float, level: float) -> str:
    """The folder name of a point; :func:`point_level` reads the level back."""
    return f"{model}_h{h:g}_r{level:g}"


def point_level(key: str) -> float:
    """The mesh level of a :func:`point_key`."""
    return float(key.rsplit("_r", 1)[1])


def point_scene(base: Scene, model: str, h: float, level: float, step: float | None = None,
                size0: float | None = None) -> Scene:
    """The scene of one point: ``base`` with the model, h and in-plane size ``level × size0`` set (no
    fields, no PNG); ``size0`` None: the scene's ``domain.size``, else its rule at h."""
    from nemablend.solver import run

    sc = dataclasses.replace(base, model=model, h=h, name=f"{base.name}-{point_key(model, h, level)}",
                             domain=dataclasses.replace(base.domain, cells=None),
                             output=dataclasses.replace(base.output, fields=False, png=False),
                             solver=dataclasses.replace(base.solver, verbose=False),
                             continuation=dataclasses.replace(base.continuation,
                                                              step=step or base.continuation.step))
    size0 = size0 or base.domain.size or run.default_size(dataclasses.replace(sc, domain=dataclasses.replace(sc.domain, size=None)))
    sc.domain.size = level * size0
    return validate(sc)


def plan(base: Scene, cfg: SceneStudy) -> dict[str, Scene]:
    """The points, thick to thin, coarse to fine (cheap points first)."""
    pts = {}
    for h in sorted(cfg.hs, reverse=True):
        for level in sorted(cfg.levels, reverse=True):
            for m in cfg.models:
                size0 = cfg.size3d if m.startswith("3d") else cfg.size2d
                pts[point_key(m, h, level)] = point_scene(base, m, h, level, cfg.continuation_step, size0)
    return pts


# ---------------------------------------------------------------------------- the stretching bound
def stretching_bound(sc: Scene, n: int = 200) -> tuple[float, float] | None:
    """(F₁, A): ``∫ f₁,min(s(x)) dA`` over S for the scene's model family, and the area, by Gauss
    quadrature on the reference domain (rectangles and ribbons, disks and annuli; None for mesh files).
    Independent of the finite elements; the integrand is smooth, n = 200 points per direction
    integrate it to round-off for the built-in fields."""
    from nemablend.forms.energies import AREA_PRESERVING, FREE_THICKNESS, min_stretching_density
    from nemablend.forms.expressions import parse_field
    from nemablend.solver import run

    d = sc.domain
    xg, wg = np.polynomial.legendre.leggauss(n)
    if d.kind in ("ribbon", "rectangle"):
        L, W = run.domain_length(sc), d.width
        X, Y = np.meshgrid(0.5 * L * (xg + 1), 0.5 * W * (xg + 1), indexing="ij")
        w = np.outer(0.5 * L * wg, 0.5 * W * wg)
    elif d.kind in ("disk", "annulus"):
        r0 = run.hole_radius(sc)
        r = r0 + 0.5 * (d.radius - r0) * (xg + 1)
        t = math.pi * (xg + 1)
        R, T = np.meshgrid(r, t, indexing="ij")
        X, Y = R * np.cos(T) + sc.director.center[0], R * np.sin(T) + sc.director.center[1]
        w = np.outer(0.5 * (d.radius - r0) * wg * r, math.pi * wg)
    else:
        return None
    s = sc.s if sc.uniform_activation else np.asarray(parse_field(sc.s, name="s").numpy(X, Y), dtype=float)
    family = FREE_THICKNESS if sc.free_thickness else AREA_PRESERVING
    f1 = np.broadcast_to(min_stretching_density(sc.s0, s, family), X.shape)
    return float(np.sum(w * f1)), float(np.sum(w))


# ---------------------------------------------------------------------------- running
def _check_stored(store: PointStore, pts: dict[str, Scene]) -> None:
    for key, sc in pts.items():
        if store.done(key) and store.load(key).get("study_point", {}).get("scene_key") != sc.key():
            raise UserError(f"study folder {store.root}: point {key} was computed with other settings (scene key "
                            f"{store.load(key).get('study_point', {}).get('scene_key')} != {sc.key()}); "
                            f"use another --out, or remove {store.folder(key)}")


def run_study(out: str | Path, base: Scene, cfg: SceneStudy, comm=MPI.COMM_WORLD, predictions: dict | None = None,
              analyse_only: bool = False) -> dict:
    """Solve every point not yet stored, then compare (``<out>``: tables.md, results.json, PNG).

    ``predictions``: optional closed-form O(h³) coefficients per model (``{model: c₃}``, per area),
    drawn and tabulated beside the computed ones."""
    from nemablend.solver import run
    from nemablend.solver.output import write_summary

    cfg.validate()
    out = Path(out)
    store = PointStore(out)
    pts = plan(base, cfg)
    with collective(comm, "study folder"):
        if comm.rank == 0:
            _check_stored(store, pts)
            out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not analyse_only:
        for i, (key, sc) in enumerate(pts.items()):
            if store.done(key):
                print0(f"[study] {key}: done before, skipped", comm=comm)
                continue
            t = time.perf_counter()
            print0(f"[study] point {i + 1}/{len(pts)} {key}: size {sc.domain.size:.4g}", comm=comm)
            res = run.solve(sc, store.folder(key), comm=comm, existing="clean")
            summ = dict(res.summary)
            summ["study_point"] = {"scene_key": sc.key(), "model": sc.model, "h": sc.h,
                                   "level": point_level(key), "size": sc.domain.size}
            write_summary(store.folder(key), summ, comm=comm)
            print0(f"[study] {key}: E = {summ['energy']['total']:.12g}, {summ['newton_iterations']['total']} Newton its, "
                   f"converged {summ['converged']}, stable {summ['stable']}, {time.perf_counter() - t:.0f} s "
                   f"(study {time.perf_counter() - t0:.0f} s)", comm=comm)
    res = analyse(out, base, cfg, pts, predictions) if comm.rank == 0 else None
    return comm.bcast(res, root=0)


# ---------------------------------------------------------------------------- analysis (rank 0)
def analyse(out: Path, base: Scene, cfg: SceneStudy, pts: dict[str, Scene], predictions: dict | None = None) -> dict:
    """Tables, figure and results.json from the stored points."""
    store = PointStore(out)
    held = base.support.kind == "ends"
    rows = []
    for key, sc in pts.items():
        s = store.load(key) if (store.folder(key) / "summary.json").is_file() else None
        bound = stretching_bound(sc)
        area = bound[1] if bound else None
        if held:  # the pointwise minimum is not reached by a held sheet: F₁ comes from the 2D points (below)
            bound = None
        row = {"model": sc.model, "h": sc.h, "level": point_level(key), "size": sc.domain.size,
               "converged": bool(s and s.get("converged")), "stable": s.get("stable") if s else None,
               "flat": s.get("flat") if s else None, "dofs": sum(v for v in (s or {}).get("dofs", {}).values()
                                                                   if isinstance(v, (int, float))) or None,
               "newton": (s or {}).get("newton_iterations", {}).get("total"),
               "wall_s": (s or {}).get("wall_time_s", {}).get("total")}
        if s and s.get("converged") and bound is not None:
            F1, A = bound
            eb = (s.get("reference") or {}).get("energy_bound") or {}
            if eb.get("area"):  # a disk's mesh is a polygon: its own area (an O(size²) smaller one) rescales F₁
                F1, A = F1 * eb["area"] / A, eb["area"]
            E = float(s["energy"]["total"])
            row.update({"E": E, "E_per_area": E / A, "F1": F1, "A": A, "excess_per_area": (E - sc.h * F1) / A,
                        "c3": (E - sc.h * F1) / (sc.h ** 3 * A)})
        if held and s and s.get("converged") and area:
            row.update({"E": float(s["energy"]["total"]), "A": area, "E_stretching": s["energy"].get("stretching")})
        g = (s or {}).get("interior_geometry") if row["converged"] else None
        if g:  # the heated ribbon's K < 0 diagnostics (run._heated_ribbon_geometry)
            Kt = g.get("K_target_mean")
            row.update({"K_ratio": g["K_h_mean"] / Kt if Kt else None, "K_l2_relative": g.get("K_l2_relative"),
                        "H_rms_over_sqrt_minus_K": g["H_rms"] / math.sqrt(-Kt) if Kt and Kt < 0 else None,
                        "sin2_2phi": g["sin2_2phi_mean"], "phi_near_45": g["phi_within_10deg_of_45"]})
        rows.append(row)
    finest = min(cfg.levels)
    by = {(r["model"], r["h"], r["level"]): r for r in rows}
    if held:
        _held_reference(rows, by, cfg, finest)
    gaps, fits, excluded = [], {}, []
    ref = "3d" if "3d" in cfg.models else None
    for h in sorted(cfg.hs):
        for m in cfg.models:
            if ref is None or m == ref:
                continue
            a, b = by.get((ref, h, finest)), by.get((m, h, finest))
            if a and b and "E" in a and "E" in b:
                if not (a["stable"] and b["stable"] and a["flat"] == b["flat"]):  # two different states
                    excluded.append({"model": m, "h": h, "reason": f"3d stable {a['stable']}, flat {a['flat']}; "
                                                                   f"{m} stable {b['stable']}, flat {b['flat']}"})
                    continue
                gaps.append({"model": m, "h": h, "gap_per_area": (a["E"] - b["E"]) / a["A"],
                             "gap_over_h3": (a["E"] - b["E"]) / (a["A"] * h ** 3)})
    if held and ref is not None:  # the model without any ∇J term: h F₁ on this flat state (see _held_reference)
        for h in sorted(cfg.hs):
            a = by.get((ref, h, finest))
            if a and "c3" in a and a["stable"] and a["flat"]:
                gaps.append({"model": NO_GRADJ, "h": h, "gap_per_area": a["excess_per_area"], "gap_over_h3": a["c3"]})
    for m in sorted({g["model"] for g in gaps}):  # a set: sorted, so results.json is the same on every run
        g = [x for x in gaps if x["model"] == m]
        fits[m] = fit_slope([x["h"] for x in g], [x["gap_per_area"] for x in g], finest=3)
    # E − hF₁ ≈ C h^p: p = 3 where the stretching-optimal metric is reached with bounded bending;
    # fitted over the finest three h of the curved (not flat) points of each model
    excess = {}
    for m in cfg.models:
        r = [x for x in rows if x["model"] == m and x["level"] == finest and "c3" in x and not x.get("flat")]
        if len(r) >= 2:
            excess[m] = fit_slope([x["h"] for x in r], [x["excess_per_area"] for x in r], finest=3)
    res = {"scene": base.to_dict(), "config": dataclasses.asdict(cfg), "points": rows, "gaps": gaps,
           "gaps_excluded": excluded, "gap_rates": fits, "excess_rates": excess, "predictions": predictions or {}}
    res = json.loads(json.dumps(res, default=lambda o: list(o) if isinstance(o, (tuple, set)) else str(o)))
    _write(out, base, cfg, res)
    return res


#: the label of the comparison with no ∇J term at all (held scenes: E = h F₁ on their flat state)
NO_GRADJ = "no ∇J term (h F₁)"


def _held_reference(rows: list[dict], by: dict, cfg: SceneStudy, finest: float) -> None:
    """F₁ of a held (frustrated) scene, where the pointwise minimum of f₁ is not reached.

    F₁ is the minimum of ∫ f₁ over the held states, the O(h) term. A 2D free-thickness point at h is
    y_h = y₀ + O(h²) with y₀ that minimiser, and F₁ is stationary at y₀, so its stretching energy is
    h F₁ + O(h⁵): F₁(h) = (stretching part of the finest 2D relaxed (else fibre-normal) point)/h, with
    that point's discretisation error. On a flat state the curvature terms of f₃ vanish, so h F₁ is also
    the energy of a model with no ∇J term, to O(h⁵), and c₃ = (E − h F₁)/(h³ A) the O(h³) coefficient.
    """
    src = next((m for m in ("2d-blended-free-relaxed", "2d-blended-free") if m in cfg.models), None)
    for r in rows:
        b = by.get((src, r["h"], finest)) if src else None
        if "E" not in r or not b or b.get("E_stretching") is None or not (b["flat"] and b["stable"]):
            continue  # F₁ is read off the flat branch only (a buckled sheet's stretching part is not h F₁)
        F1, A, E, h = b["E_stretching"] / r["h"], r["A"], r["E"], r["h"]
        r.update({"E_per_area": E / A, "F1": F1, "F1_from": f"{src} r{finest:g}", "excess_per_area": (E - h * F1) / A,
                  "c3": (E - h * F1) / (h ** 3 * A)})


def _write(out: Path, base: Scene, cfg: SceneStudy, res: dict) -> None:
    from nemablend.solver.output import atomic_write_json, atomic_write_text

    cols = ["model", "h", "level", "size", "dofs", "newton", "converged", "stable", "flat", "E_per_area", "c3"]
    f1_text = ("F₁ = min ∫ f₁ over the held states, from the stretching part of the finest 2D relaxed point at each h "
               "(h F₁ + O(h⁵)); on this flat state h F₁ is also the energy with no ∇J term"
               if base.support.kind == "ends" else "F₁ = ∫ f₁,min dA of the model's family")
    text = [f"# h-study of the scene `{base.name}`\n",
            f"c3 = (E − h F₁)/(h³ A): the O(h³) coefficient of the energy per area ({f1_text}).\n",
            "## Points\n", markdown_table(res["points"], cols, fmt="{:.8g}")]
    if res.get("excess_rates"):
        text += ["fitted rates of the excess over the stretching bound ((E − h F₁)/A ≈ C h^p, finest level, the "
                 "thinnest three curved points): " + ", ".join(f"{m}: p = {f['slope']:.2f}" for m, f in
                                                               sorted(res["excess_rates"].items())) + "\n"]
    geo = [r for r in res["points"] if "sin2_2phi" in r]
    if geo:
        text += ["## Interior geometry (a box 0.2 inside the edges)\n",
                 "K_ratio = mean K_h / K of the stretching-optimal metric; H_rms/√(−K); sin²2φ and the area "
                 "fraction with |φ − 45°| < 10° (φ: the director's angle to the principal directions).\n",
                 markdown_table(geo, ["model", "h", "level", "flat", "K_ratio", "K_l2_relative",
                                      "H_rms_over_sqrt_minus_K", "sin2_2phi", "phi_near_45"], fmt="{:.4g}")]
    if res["predictions"]:
        text += ["## Predictions (h → 0)\n",
                 markdown_table([{"model": k, "c3": v} for k, v in res["predictions"].items()], ["model", "c3"])]
    if res["gaps"]:
        text += [f"## Gaps to the 3D slab on the finest level ({min(cfg.levels):g})\n",
                 markdown_table(res["gaps"], ["model", "h", "gap_per_area", "gap_over_h3"], fmt="{:.4g}"),
                 "fitted rates (|E_3d − E_model|/A ≈ C h^p over the finest three h): "
                 + ", ".join(f"{m}: p = {f['slope']:.2f}" for m, f in sorted(res["gap_rates"].items())) + "\n"]
    if res.get("gaps_excluded"):
        text += ["Left out of the gaps (the two points are not the same state: a saddle, or flat against curved):\n",
                 markdown_table(res["gaps_excluded"], ["model", "h", "reason"])]
    atomic_write_text(out / "tables.md", "\n".join(text))
    atomic_write_json(out / "results.json", res)
    _figure(out / "c3.png", base, cfg, res)


def _figure(path: Path, base: Scene, cfg: SceneStudy, res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    marks = {lvl: mk for lvl, mk in zip(sorted(cfg.levels, reverse=True), "os^vD")}
    for i, m in enumerate(cfg.models):
        col = f"C{i}"
        for lvl in sorted(cfg.levels, reverse=True):
            pts = sorted((r["h"], r["c3"]) for r in res["points"] if r["model"] == m and r["level"] == lvl and "c3" in r)
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, marks[lvl] + ("-" if lvl == min(cfg.levels) else ":"), color=col,
                        label=f"{m}, size ×{lvl:g}")
        if m in res["predictions"]:
            ax.axhline(res["predictions"][m], color=col, ls="--", lw=1, label=f"{m}: h → 0 prediction")
    ax.set_xscale("log")
    ax.set_xlabel("half-thickness h")
    ax.set_ylabel("c3 = (E − h F1)/(h³ A)")
    ax.set_title(f"{base.name}: O(h³) coefficient of the energy")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    from nemablend.solver.output import save_figure

    save_figure(fig, path, dpi=110, bbox_inches="tight")


# ---------------------------------------------------------------------------- command line
def config_from_args(a) -> SceneStudy:
    """The study of ``nemablend study thickness SCENE`` (non-ribbon scenes) from the parsed arguments."""
    kw = {}
    if a.hs:
        kw["hs"] = tuple(a.hs)
    if getattr(a, "models_given", False):
        kw["models"] = tuple(a.models)
    if getattr(a, "levels", None):
        kw["levels"] = tuple(a.levels)
    if getattr(a, "continuation_step", None):
        kw["continuation_step"] = a.continuation_step
    for k, arg in (("size3d", "size"), ("size2d", "size2d")):  # the ribbon study's flags, same meaning
        if getattr(a, arg, None) is not None:
            kw[k] = getattr(a, arg)
    return SceneStudy(**kw)


def main(a, comm=MPI.COMM_WORLD) -> int:
    from nemablend.solver import scene as scn

    base = scn.load(a.scene, list(a.overrides))
    cfg = config_from_args(a)
    cfg.validate()
    t0 = time.perf_counter()
    print0(f"[study] h-study of {base.name} in {a.out}: hs = {list(cfg.hs)}, models {list(cfg.models)}, "
           f"levels {list(cfg.levels)}, {comm.size} rank(s)", comm=comm)
    res = run_study(a.out, base, cfg, comm, analyse_only=a.analyse_only)
    if comm.rank == 0:
        print((Path(a.out) / "tables.md").read_text(), flush=True)
    print0(f"[study] finished in {time.perf_counter() - t0:.0f} s; tables: {a.out}/tables.md", comm=comm)
    return 0 if all(r["converged"] for r in res["points"]) else 1


__all__ = ["SceneStudy", "MODELS", "plan", "point_scene", "run_study", "analyse", "stretching_bound"]
