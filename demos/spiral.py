r"""# Spiral defects: cones, a flat sheet at tan α = λ₁, excess cones

**What it shows.** A disk with a +1 director defect whose director makes the constant angle α with
the circles, m = cos α e_θ + sin α e_r, actuated from s₀ = 1/2 to s = 0. Sweeping α: a cone whose
half-angle opens as α grows (α = 0 is the ``cone`` scene), a flat sheet at α_flat, and beyond it an
excess-angle sheet (no cone exists: an e-cone with folds). One PNG: the fitted half-angle β against α
with the prediction, and the angle deficit Δ (measured from the circles' lengths, without any fit)
against its prediction on both sides of α_flat; a JSON table of every run.

**Equations.** The stretching-optimal metric C = λ₁² m⊗m + λ₁⁻² m⊥⊗m⊥ (times a uniform dilation for
the free-thickness model) is a cone metric (docs/theory.md, "Defect cones, spirals and anticones"):

    sin β = c_θθ(α) = λ₁² cos²α + λ₁⁻² sin²α,     Δ = 2π (1 − c_θθ),     flat at tan α_flat = λ₁

(λ₁ = ρ^{1/4}, ρ = (1 + s)/(1 + s₀); s₀ = 1/2, s = 0: α_flat = 42.1010°). Both 2D models give the same
angles (a dilation changes none). At α_flat the planar map y = r (cos θ', sin θ', 0),
θ' = θ + (λ₁ − 1/λ₁) ln r, realises the optimal metric with no bending: the energy is the lower
bound h f₁min × area, and the flat state is the minimiser. Near α_flat a flat sheet costs a
stretching ~ Y Δ² b²/(32π) (the flat-disclination energy, Y = 12h the 2D modulus of f₁ here) and a
shallow cone a bending h³ k₃ ln(b/a) Δ/2 (k₃ = 32/3): the sheet stays flat for
|Δ| < 16π h² k₃ ln(b/a)/(12 b²) ≈ 0.013 at h = 0.01, i.e. |α − α_flat| ≲ 0.3° (docs/gallery.md).

**Run.** ``mpirun -n 2 .venv/bookworm/bin/python demos/spiral.py --out results/spiral --size 0.2``
(each α is the built-in scene ``spiral``: ``nemablend solve spiral --set director.alpha_deg=30``).
Writes spiral.json, spiral.png and one folder per run (summary.json, midsurface.csv). Another
actuation: ``--s 0.25`` (or ``--set s=0.25``); α_flat, the predictions, the curves and the table's
header follow the resolved scene's s₀ and s.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from nemablend.forms.defects import DefectCone, alpha_flat_deg
from nemablend.forms.energies import min_stretching_density
from nemablend.solver import scene
from nemablend.solver.mpiutils import print0
from nemablend.solver.output import atomic_write_text, save_figure
from nemablend.solver.run import solve

S0, S = 0.5, 0.0  # the defaults of --s0 / --s (and of the scene)
MODELS = {"2d-blended": "area-preserving", "2d-blended-free": "free-thickness"}


def parse_alphas(text: str, flat: float) -> list[float]:
    """``"0,30,flat-5,flat,flat+5"`` → degrees (``flat`` is α_flat of the scene's s₀, s)."""
    out = []
    for tok in (t.strip() for t in text.split(",") if t.strip()):
        out.append(flat + float(tok[4:] or 0.0) if tok.startswith("flat") else float(tok))
    return out


def scene_orders(overrides: list[str], s0: float = S0, s: float = S) -> tuple[float, float]:
    """The order parameters (s₀, s) the runs will have: ``--s0``/``--s`` then any ``--set s0=…``/``--set
    s=…`` (the later wins, as in the solve), read back from the resolved scene so that α_flat, the
    predicted curves and the table's header are those of the scene that is solved."""
    sc = scene.load("spiral", [f"s0={s0!r}", f"s={s!r}", *overrides])
    if isinstance(sc.s, str):
        raise SystemExit(f"demos/spiral.py needs a uniform s (a number), not the expression {sc.s!r}")
    return float(sc.s0), float(sc.s)


def record(alpha: float, model: str, s: dict, wall: float) -> dict:
    """The row of one run: status, certificate, energies against the stretching bound, angles, deficits."""
    ref = s.get("reference") or {}
    gb = ref.get("gauss_bonnet", {})
    bound = ref.get("energy_bound", {})
    en = s.get("energy") or {}
    row = {"alpha_deg": alpha, "model": model, "converged": s["converged"], "stable": s["stable"],
           "negative_eigenvalues": s["negative_eigenvalues"], "flat": s["flat"],
           "z_span": s["midsurface"].get("z_span"), "newton_iterations": s["newton_iterations"]["total"],
           "dofs": s["dofs"], "wall_time_s": wall, "energy": en,
           "stretching_bound": bound.get("stretching_min"),
           "energy_over_bound_minus_1": (en["total"] / bound["stretching_min"] - 1)
           if en and bound.get("stretching_min") else None,
           "predicted": {k: ref.get("prediction", {}).get(k) for k in ("kind", "half_angle_deg", "deficit", "c_tt")},
           "half_angle_deg": ref.get("half_angle_deg"), "half_angle_error_deg": ref.get("half_angle_error_deg"),
           "deficit_length": gb.get("deficit_length"), "deficit_kg": gb.get("deficit_kg"),
           "K_integral_annulus": gb.get("K_integral_polyhedral"), "folds": ref.get("folds"),
           "econe": ref.get("econe"), "annulus": ref.get("annulus"), "failure": s["failure"]}
    return row


def plot(rows: list[dict], flat: float, path: Path, h: float, s0: float = S0, s: float = S) -> None:
    """β(α) and Δ(α), computed points on the predicted curves (rank 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    al = np.linspace(0.0, 90.0, 361)
    pred = [DefectCone(s0, s, a) for a in al]
    ctt = np.array([p.c_tt for p in pred])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=90)
    below = ctt < 1
    ax1.plot(al[below], np.degrees(np.arcsin(ctt[below])), "k-", lw=1, label=r"$\arcsin c_{\theta\theta}(\alpha)$")
    ax2.plot(al, 2 * np.pi * (1 - ctt), "k-", lw=1, label=r"$2\pi(1-c_{\theta\theta})$")
    style = {"2d-blended": dict(marker="o", color="C0", ms=6, ls="none", mfc="none"),
             "2d-blended-free": dict(marker="x", color="C3", ms=6, ls="none")}
    for model, st in style.items():
        rs = [r for r in rows if r["model"] == model and r["converged"]]
        cone = [r for r in rs if r["half_angle_deg"] is not None and r["predicted"]["kind"] == "cone"]
        ax1.plot([r["alpha_deg"] for r in cone], [r["half_angle_deg"] for r in cone], label=model, **st)
        flats = [r for r in rs if r["flat"]]
        ax1.plot([r["alpha_deg"] for r in flats], [90.0] * len(flats), **{**st, "marker": "s" if model == "2d-blended" else "+"})
        dd = [r for r in rs if r["deficit_length"] is not None]
        ax2.plot([r["alpha_deg"] for r in dd], [r["deficit_length"] for r in dd], label=model, **st)
    for ax in (ax1, ax2):
        ax.axvline(flat, color="0.6", lw=0.8, ls="--")
        ax.set_xlabel(r"director angle $\alpha$ from $e_\theta$ (deg)")
        ax.set_xlim(0, 90)
    ax1.text(flat + 1, 57, rf"$\alpha_{{flat}}$ = {flat:.2f}°" "\n(flat: squares)\nbeyond: excess cone,\nno half-angle",
             fontsize=7, va="bottom")
    ax1.set_ylabel(r"half-angle $\beta$ (deg)")
    ax1.set_ylim(50, 92)
    ax2.axhline(0, color="0.6", lw=0.8)
    ax2.set_ylabel(r"deficit $\Delta$ (rad), from the circles' lengths")
    ax2.text(flat + 1, 0.6, "cone side: Δ > 0\nexcess side: Δ < 0", fontsize=7)
    ax1.legend(fontsize=7, loc="lower right")
    ax2.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"spiral +1 defect, s0 = {s0} → s = {s}, h = {h}: computed (markers) vs metric prediction", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Spiral defects: cones, the flat sheet, excess cones (module docstring).")
    ap.add_argument("--out", default="results/spiral")
    ap.add_argument("--size", type=float, default=0.2, help="in-plane element size (default 0.2)")
    ap.add_argument("--h", type=float, default=0.01, help="half-thickness")
    ap.add_argument("--alphas", default="0,15,30,flat-5,flat,flat+5,60",
                    help="director angles (deg) for the paper's model; 'flat±d' = α_flat ± d")
    ap.add_argument("--free-alphas", default="30,flat", help="the same for the free-thickness model ('' for none)")
    ap.add_argument("--s0", type=float, default=S0, help=f"order parameter at cross-linking (default {S0})")
    ap.add_argument("--s", type=float, default=S, help=f"actuated order parameter (default {S}; --set s=… also works)")
    ap.add_argument("--step", type=float, default=0.5, help="first continuation step in s")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="any other key of the scene (nemablend scenes --keys)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    s0, s_act = scene_orders(a.overrides, a.s0, a.s)
    flat = alpha_flat_deg(s0, s_act)
    runs = [(al, "2d-blended") for al in parse_alphas(a.alphas, flat)]
    runs += [(al, "2d-blended-free") for al in parse_alphas(a.free_alphas, flat)]
    rows = []
    for al, model in runs:
        sets = [f"director.alpha_deg={al!r}", f"model={model}", f"h={a.h}", f"domain.size={a.size}",
                f"continuation.step={a.step}", f"s0={s0!r}", f"s={s_act!r}", "solver.verbose=false",
                "output.fields=false", "output.png=false"] + a.overrides
        t0 = time.perf_counter()
        s = solve(scene.load("spiral", sets), out / f"{model}-alpha{al:.3f}").summary
        row = record(al, model, s, time.perf_counter() - t0)
        rows.append(row)
        print0(f"alpha = {al:7.3f}°  {model:16s} {row['predicted']['kind']:11s} converged={s['converged']} "
               f"stable={s['stable']} flat={s['flat']}  beta = {row['half_angle_deg'] or float('nan'):.3f}° "
               f"(pred {row['predicted']['half_angle_deg']:.3f}°)  deficit {row['deficit_length'] or float('nan'):+.4f} "
               f"(pred {row['predicted']['deficit']:+.4f})  E/(h f1min A) - 1 = "
               f"{row['energy_over_bound_minus_1'] if row['energy_over_bound_minus_1'] is not None else float('nan'):+.2e}  "
               f"({row['wall_time_s']:.0f} s)")
    table = {"s0": s0, "s": s_act, "h": a.h, "size": a.size, "alpha_flat_deg": flat,
             "f1min": {m: float(min_stretching_density(s0, s_act, em)) for m, em in MODELS.items()},
             "flat_window_estimate": flat_window(a.h, flat, s0=s0, s=s_act), "runs": rows}
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "spiral.json", json.dumps(table, indent=1, default=float))
        plot(rows, flat, out / "spiral.png", a.h, s0, s_act)
    print0(f"results in {out}/: spiral.json, spiral.png")
    return 0 if all(r["converged"] for r in rows) else 1


def flat_window(h: float, flat: float, a: float = 0.05, b: float = 1.0, s0: float = S0, s: float = S) -> dict:
    """Scaling estimate of the flat window: flat when Y Δ² b²/(32π) < h³ k₃ ln(b/a) Δ/2 (module docstring),
    with Y = 12 h (2μ(1 + 2)·2h, μ = 2 in f₁'s units) and k₃ = 32/3; |dΔ/dα| at α_flat converts it to degrees."""
    k3, Y = 32.0 / 3.0, 12.0 * h
    dmax = 16 * math.pi * h ** 3 * k3 * math.log(b / a) / (Y * b * b)
    lam1 = DefectCone(s0, s).lambda1
    slope = 2 * math.pi * (lam1 ** -2 - lam1 ** 2) * math.sin(2 * math.radians(flat)) * math.pi / 180  # |dΔ/dα| per degree
    return {"deficit": dmax, "alpha_deg": dmax / slope, "note": "scaling estimate (prefactors of a flat disclination "
            "in an isotropic sheet and of a shallow ideal cone); the window grows like h²"}


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
