r"""# Anticones: an excess angle, and the folds the blended energy selects

**What it shows.** A disk with a radial +1 director defect (``anticone``: α = 90°), actuated from
s₀ = 1/2 to s < s₀: the rays shorten less than the circles, so the circles are too long for a flat
sheet or a cone, an *excess angle* ε = 2π(λ₁⁻² − 1). The sheet buckles into a generalised cone with
folds (an e-cone). Over a sweep of thickness h and of the excess angle (s), each certified state
reports its number of folds, the largest latitude of its generators about the cone's axis against
the thin-limit prediction, and its energy split against the bounds. The n-fold branches (n = 2 … 5)
are solved at every point within their symmetry class (``solver.symmetry = n`` on a D_n-invariant
mesh, from the isometric n-fold e-cone), where they are minima, and their unstable directions are
then counted on the full space: the index, against the literature's 2(n − 2). A last start, the
isometric 3-fold e-cone solved on the full space, shows where an excited state goes when nothing
holds its symmetry.

**Equations** (docs/theory.md, "Excess angle: e-cones"). The stretching-optimal metric of the radial
defect is the cone metric ``dR² + c_θθ² R² dθ²`` with ``c_θθ = λ₁⁻² > 1`` (λ₁ = ρ^{1/4},
ρ = (1 + s)/(1 + s₀)). Its isometric states are the generalised cones ``R γ(σ)``, γ a closed curve on
the unit sphere of length ``2π c_θθ = 2π + ε``; their bending is ``h³ (k₃/J) (1/4) ln(b/a) ∫κ_g² dσ``,
so in the thin limit the shape minimises ``∫κ_g²`` among such curves: the 2-fold e-cone
(``econe_elastica``; s = 0: ε = 1.412, ∫κ_g² = 5.460, generators' largest latitude 32.98°; s = 1/4:
ε = 0.600, 2.966, 20.90°). Bounds on the energy of the sheet ``a < r < b`` with free edges:

    h f₁min |S|  ≤  E_min  ≤  h f₁min |S| + h³ (k₃/J)(1/4) ln(b/a) ∫κ_g²     (the 2-fold e-cone is admissible)

The literature (Guven, Müller, Vázquez-Montejo 2011) finds the n-fold states of an inextensible
e-cone (n ≥ 3) unstable, with 2(n − 2) unstable modes: a minimiser started on them should leave.
Within the D_n-invariant states they are minima, and a critical point there is a critical point of the
full energy (symmetric criticality), so the class solve finds them; the excited state's energy above
the 2-fold one tends to ``h³ (k₃/J)(1/4) ln(b/a) (∫κ_g²(n) − ∫κ_g²(2))`` as h → 0.

**Run.** ``mpirun -n 2 .venv/bookworm/bin/python demos/anticone.py --out results/anticone``
(each point is the built-in scene ``anticone``: ``nemablend solve anticone --set h=0.02 --set s=0.25``).
Writes anticone.json, anticone.png, anticone_branches.png and one folder per run (summary.json,
midsurface.csv).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from nemablend.forms.defects import DefectCone
from nemablend.solver import scene
from nemablend.solver.mpiutils import print0
from nemablend.solver.output import atomic_write_text, save_figure
from nemablend.solver.run import solve

S0 = 0.5


def record(s: dict, wall: float, start: str) -> dict:
    """One run's row: certificate, folds and latitude against the thin limit, energy against the bounds."""
    ref = s.get("reference") or {}
    ec = ref.get("econe") or {}
    en = s.get("energy") or {}
    bound = (ref.get("energy_bound") or {}).get("stretching_min")
    row = {"model": s["model"], "h": s["h"], "s": s["s"], "start": start, "converged": s["converged"],
           "stable": s["stable"], "negative_eigenvalues": s["negative_eigenvalues"], "flat": s["flat"],
           "newton_iterations": s["newton_iterations"]["total"], "dofs": s["dofs"], "wall_time_s": wall,
           "size": s["scene"]["resolved"]["domain"]["size"], "ranks": s["ranks"],
           "energy": en, "stretching_min": bound, "bending_ideal_2fold": None,
           "n_folds": ec.get("n_folds"), "latitude_max_deg": ec.get("latitude_max_deg"),
           "latitude_max_predicted_deg": ec.get("latitude_max_predicted_deg"), "fit_rms": ec.get("fit_rms"),
           "excess": -ref.get("prediction", {}).get("deficit", float("nan")), "failure": s["failure"],
           "bending_ideal": ec.get("bending_ideal"), "kappa_g2_predicted": ec.get("kappa_g2_predicted")}
    sym = s.get("symmetry_class")
    if sym:  # a branch solved in its symmetry class: its certificates there and on the full space
        row["symmetry"] = {k: sym[k] for k in ("group", "class_stable", "class_negative_eigenvalues", "index",
                                               "negative_eigenvalues", "rotation_class_negative_eigenvalues",
                                               "full_residual", "symmetry_defect")}
    if ec.get("n_folds") == 2:
        row["bending_ideal_2fold"] = ec.get("bending_ideal")
    if en and bound:
        row["excess_energy"] = en["total"] - bound  # E − h f1min |S|: bending + the stretching above its minimum
        row["stretching_excess"] = en["stretching"] - bound
    return row


def plot(rows: list[dict], path: Path, model: str = "2d-blended-free") -> None:
    """Largest latitude of the generators against h, with the thin-limit prediction, and (E − h f1min|S|)/h³
    against the 2-fold e-cone's bending coefficient (rank 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=90)
    for k, s in enumerate(sorted({r["s"] for r in rows})):
        rs = sorted((r for r in rows if r["s"] == s and r["start"] == "flat" and r["converged"]
                     and r["model"] == model and r["latitude_max_deg"] is not None), key=lambda r: r["h"])
        if not rs:
            continue
        c = f"C{k}"
        pred = rs[0]["latitude_max_predicted_deg"]
        ax1.plot([r["h"] for r in rs], [r["latitude_max_deg"] for r in rs], "o-", color=c,
                 label=f"s = {s:g} (ε = {rs[0]['excess']:.3f}), computed")
        ax1.axhline(pred, color=c, ls="--", lw=0.8, label=f"2-fold e-cone, thin limit: {pred:.2f}°")
        ax2.plot([r["h"] for r in rs], [r["excess_energy"] / r["h"] ** 3 for r in rs], "o-", color=c,
                 label=f"s = {s:g}: (E − h f1min|S|)/h³")
        ideal = [r["bending_ideal_2fold"] / r["h"] ** 3 for r in rs if r["bending_ideal_2fold"]]
        if ideal:
            ax2.axhline(ideal[0], color=c, ls="--", lw=0.8, label="ideal 2-fold e-cone (upper bound)")
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.set_xlabel("half-thickness h")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    ax1.set_ylabel("largest latitude of the generators (deg)")
    ax2.set_ylabel(r"$(E - h f_{1,min}|S|)/h^3$")
    ax2.set_ylim(bottom=0)
    fig.suptitle(f"anticone (radial +1 defect), s0 = {S0}: 2-fold e-cones, {model}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def plot_branches(rows: list[dict], path: Path, model: str = "2d-blended-free") -> None:
    """The n-fold branches (rank 0): energy above the stretching bound over h³ against n, with the
    ideal e-cones' bending coefficient (the thin limit), and the full-space index against 2(n − 2)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    br = [r for r in rows if r["start"].startswith("class-") and r["converged"] and r["model"] == model
          and r.get("excess_energy") is not None]
    if not br:
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=90)
    keys = sorted({(r["s"], r["h"]) for r in br})
    for k, (s, h) in enumerate(keys):
        rs = sorted((r for r in br if (r["s"], r["h"]) == (s, h)), key=lambda r: int(r["start"][6:]))
        n = [int(r["start"][6:]) for r in rs]
        ax1.plot(n, [r["excess_energy"] / h ** 3 for r in rs], "o-", color=f"C{k}", label=f"s = {s:g}, h = {h:g}")
        ax2.plot(n, [r["symmetry"]["index"] for r in rs], "o", color=f"C{k}", ms=8 - k)
    for s in sorted({s for s, _ in keys}):
        rs = {int(r["start"][6:]): r for r in br if r["s"] == s and r["bending_ideal"]}
        ns = sorted(rs)
        ax1.plot(ns, [rs[m]["bending_ideal"] / rs[m]["h"] ** 3 for m in ns], "k--", lw=0.8)
    ns = sorted({int(r["start"][6:]) for r in br})
    ax2.plot(ns, [2 * (m - 2) for m in ns], "k--", lw=0.8, label="2(n − 2) (literature)")
    ax1.set_xlabel("folds n")
    ax1.set_ylabel(r"$(E - h f_{1,min}|S|)/h^3$")
    ax1.legend(fontsize=7, title="dashed: ideal e-cone", title_fontsize=7)
    ax2.set_xlabel("folds n")
    ax2.set_ylabel("unstable directions on the full space")
    ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.set_xticks(ns)
    fig.suptitle(f"anticone: the n-fold e-cone branches, each solved in its D_n class, {model}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Anticones: excess angle and folds (module docstring).")
    ap.add_argument("--out", default="results/anticone")
    ap.add_argument("--size", type=float, default=0.1, help="in-plane element size (default 0.1)")
    ap.add_argument("--hs", default="0.04,0.02,0.01", help="half-thicknesses")
    ap.add_argument("--ss", default="0,0.25", help="actuated order parameters s < s0 (the excess angle)")
    ap.add_argument("--model", default="2d-blended-free")
    ap.add_argument("--paper-check", action="store_true", help="also the paper's model at the thinnest h, first s")
    ap.add_argument("--folds", default="3", help="e-cone starts with n folds on a D_n mesh solved on the full "
                                                  "space, at the thinnest h and first s ('' for none)")
    ap.add_argument("--branches", default="2,3,4,5", help="the n-fold branches solved in their D_n class at "
                                                         "every (h, s) ('' for none)")
    ap.add_argument("--branches-only", action="store_true", help="only the --branches runs (the table and figures "
                                                                    "still gather every run folder in --out with --analyse-only)")
    ap.add_argument("--step", type=float, default=0.25, help="first continuation step in s")
    ap.add_argument("--quick", action="store_true", help="one coarse point (the CI's run)")
    ap.add_argument("--analyse-only", action="store_true",
                    help="solve nothing: tabulate and plot the runs already in --out (one folder per run)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="any other key of the scene (nemablend scenes --keys)")
    a = ap.parse_args(argv)
    hs = [float(v) for v in a.hs.split(",") if v.strip()]
    ss = [float(v) for v in a.ss.split(",") if v.strip()]
    folds = [int(v) for v in a.folds.split(",") if v.strip()]
    branches = [int(v) for v in a.branches.split(",") if v.strip()]
    if a.quick:
        hs, ss, folds, branches, a.size = [0.04], [0.0], [], [3], 0.2
    for s in ss:  # bad input ends here, before any mesh
        if not (-1 < s < S0):
            raise scene.SceneError(f"scene key 's' = {s}: the anticone needs -1 < s < s0 = {S0} (an excess angle)")
    out = Path(a.out)
    base = ["solver.verbose=false", "output.fields=false", f"domain.size={a.size}", f"s0={S0}",
            f"continuation.step={a.step}"]
    runs = [] if a.branches_only else [(h, s, a.model, "flat", []) for s in ss for h in hs]
    if a.paper_check:
        runs.append((min(hs), ss[0], "2d-blended", "flat", []))
    for n in folds:
        runs.append((min(hs), ss[0], a.model, f"econe-{n}",
                     ["start.kind=econe", f"start.folds={n}", f"domain.symmetry={n}", "start.perturbation=0"]))
    runs += [(h, s, a.model, f"class-{n}", ["start.kind=econe", f"start.folds={n}", f"domain.symmetry={n}",
                                             "start.perturbation=0", f"solver.symmetry={n}"])
             for n in branches for s in ss for h in hs]
    rows = []
    if a.analyse_only:  # the folders a sweep wrote: <model>-h<h>-s<s>-<start>/summary.json
        runs = []
        for f in sorted(out.glob("*/summary.json")):
            summ = json.loads(f.read_text())
            name = f.parent.name
            start = next((name[name.index(f"-{k}-") + 1:] for k in ("econe", "class") if f"-{k}-" in name),
                         name.rsplit("-", 1)[-1])
            rows.append(record(summ, summ["wall_time_s"]["total"], start))
    for h, s, model, start, extra in runs:
        sets = base + [f"h={h}", f"s={s}", f"model={model}", f"output.png={'true' if h == min(hs) else 'false'}"] \
            + extra + a.overrides
        t0 = time.perf_counter()
        summ = solve(scene.load("anticone", sets), out / f"{model}-h{h:g}-s{s:g}-{start}").summary
        row = record(summ, time.perf_counter() - t0, start)
        rows.append(row)
        print0(f"h = {h:<6g} s = {s:<5g} {model:16s} start {start:8s} converged={row['converged']} "
               f"stable={row['stable']} folds={row['n_folds']}  latitude {row['latitude_max_deg'] or float('nan'):.2f}° "
               f"(thin limit {row['latitude_max_predicted_deg'] or float('nan'):.2f}°)  (E - h f1min|S|)/h^3 = "
               f"{row.get('excess_energy', float('nan')) / h ** 3:.4f}  {row['newton_iterations']} its "
               f"({row['wall_time_s']:.0f} s)" + (f"  index {row['symmetry']['index']} (2(n-2) = "
                                                  f"{2 * (int(start[6:]) - 2)})" if "symmetry" in row else ""))
    predicted = {}
    for s in ss:  # one cone per s: its e-cones are computed once (DefectCone.econe caches them)
        cone = DefectCone(S0, s, 90.0)
        predicted[f"s={s:g}"] = {"excess": -cone.deficit,
                                 **{f"n={n}": {k: cone.econe(n)[k] for k in ("kappa_g2", "amplitude")}
                                    for n in sorted({2, 3, 4} | set(branches))}}
    table = {"s0": S0, "size": a.size, "predicted": predicted, "runs": rows}
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "anticone.json", json.dumps(table, indent=1, default=float))
        plot(rows, out / "anticone.png", a.model)
        plot_branches(rows, out / "anticone_branches.png", a.model)
    print0(f"results in {out}/: anticone.json, anticone.png, anticone_branches.png")
    return 0 if all(r["converged"] for r in rows) else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
