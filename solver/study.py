"""Studies: resumable sequences of solves, and the tools that compare their outputs.

A study is a list of *points* (a model at a parameter value, e.g. ``3d`` at h = 0.01). Each
finished point is a folder ``points/<key>/`` holding the solve's ``summary.json`` and
``midsurface.csv`` (docs/outputs.md); rerunning the study skips finished points.

Comparison tools (numpy/scipy, rank 0):
- :func:`fit_slope` — observed rate: least-squares slope of log|e| against log h over the finest levels;
- :func:`surface_distance` — distance between two deformed mid-surfaces after rigid alignment,
  matched through their *reference* coordinates (the meshes need not coincide);
- :func:`loglog_plot`, :func:`markdown_table` — figures and tables for docs/validation.md.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from nemablend.solver.diagnostics import rigid_align


def fit_slope(h: Sequence[float], err: Sequence[float], finest: int = 3) -> dict:
    """Observed rate p in err ≈ c·h^p, fitted over the ``finest`` smallest h (non-finite/zero dropped).

    Returns:
        dict with ``slope``, ``constant`` and ``levels`` (the h used); slope is nan with < 2 levels.
    """
    h = np.asarray(h, dtype=float)
    e = np.abs(np.asarray(err, dtype=float))
    ok = np.isfinite(h) & np.isfinite(e) & (h > 0) & (e > 0)
    h, e = h[ok], e[ok]
    order = np.argsort(h)[:finest]
    if len(order) < 2:
        return {"slope": float("nan"), "constant": float("nan"), "levels": h[order].tolist()}
    A = np.c_[np.log(h[order]), np.ones(len(order))]
    (p, logc), *_ = np.linalg.lstsq(A, np.log(e[order]), rcond=None)
    return {"slope": float(p), "constant": float(np.exp(logc)), "levels": h[order].tolist()}


def read_midsurface(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(reference x, y; deformed X, Y, Z) from a ``midsurface.csv``."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != 5:
        raise ValueError(f"{path}: expected columns x,y,X,Y,Z, found {data.shape[1]}")
    return data[:, :2], data[:, 2:]


def surface_distance(ref_a: np.ndarray, def_a: np.ndarray, ref_b: np.ndarray, def_b: np.ndarray) -> dict:
    """Distance between surface a and surface b after the best rigid motion of a onto b.

    b's deformed positions are interpolated (piecewise linearly, on a Delaunay triangulation of b's
    reference points) at a's reference points; points of a outside b's reference hull are dropped.
    For P1-interpolated data the interpolation error is O(size²·curvature).

    Returns:
        dict with ``rms``, ``max`` (length units) and ``points`` (number compared).
    """
    from scipy.interpolate import LinearNDInterpolator

    interp = LinearNDInterpolator(ref_b, def_b)
    q = interp(ref_a)
    ok = np.all(np.isfinite(q), axis=1)
    if ok.sum() < 4:
        raise ValueError("surface_distance: the two reference domains do not overlap")
    al = rigid_align(def_a[ok], q[ok])
    return {"rms": al["rms"], "max": al["max"], "points": int(ok.sum())}


class PointStore:
    """Finished study points on disk: ``<root>/points/<key>/summary.json`` (+ the solve's other files)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def folder(self, key: str) -> Path:
        return self.root / "points" / key

    def done(self, key: str) -> bool:
        """True if the point has a summary of a converged solve."""
        p = self.folder(key) / "summary.json"
        if not p.is_file():
            return False
        try:
            return bool(json.loads(p.read_text()).get("converged"))
        except json.JSONDecodeError:
            return False

    def load(self, key: str) -> dict:
        return json.loads((self.folder(key) / "summary.json").read_text())


def run_points(keys: Iterable[str], solve: Callable[[str, Path], dict], store: PointStore,
               log: Callable[[str], None] = print) -> dict[str, dict]:
    """Solve every point not yet done (``solve(key, folder)`` writes the folder), load all summaries."""
    out = {}
    for key in keys:
        if store.done(key):
            log(f"[study] {key}: done before, skipped")
        else:
            log(f"[study] {key}: solving")
            solve(key, store.folder(key))
        out[key] = store.load(key) if store.done(key) else None
    return out


def loglog_plot(path: str | Path, series: dict[str, tuple[Sequence[float], Sequence[float]]], xlabel: str,
                ylabel: str, title: str = "", finest: int = 3) -> dict[str, float]:
    """Log-log plot of each series with its fitted slope in the legend; returns the slopes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    slopes = {}
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for label, (x, y) in series.items():
        x, y = np.asarray(x, float), np.abs(np.asarray(y, float))
        fit = fit_slope(x, y, finest)
        slopes[label] = fit["slope"]
        ax.loglog(x, y, "o-", label=f"{label} (slope {fit['slope']:.2f})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    from nemablend.solver.output import save_figure

    save_figure(fig, path, dpi=120, bbox_inches="tight")
    return slopes


def markdown_table(rows: Sequence[dict], columns: Sequence[str], fmt: str = "{:.6g}") -> str:
    """A Markdown table of ``rows`` (dicts) restricted to ``columns``."""
    def cell(v):
        if isinstance(v, (float, np.floating)):
            return fmt.format(v)
        return "" if v is None else str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"
