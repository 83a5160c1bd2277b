r"""# Patterned activation: which O(h³) energy does a 3D slab have when the thickness varies?

**What it shows.** A strip [0, 1]×[0, 1] with a uniform director is activated by a field s(x) chosen
so that the free-thickness stretching-optimal metric is *flat*: the sheet can reach its stretching
minimum in the plane (an annular sector), with no curvature at all. Its thickness ratio
J = ρ^{1/6}, ρ = (1 + s)/(1 + s₀), still varies across the sheet, and the O(h³) energy of this flat
optimum is then *only* the ∇J part of f₃. The two free-thickness 2D models disagree about it:

    fibre-normal ansatz (2d-blended-free):  f₃ = (2/3) J⁻⁴ [|∇J|² + (∇J·m)² (s₀ − s(1 + 1/ρ))/(s + 1)] > 0,
    fibres tilted optimally (2d-blended-free-relaxed):  f₃ = 0

(docs/theory.md, "Fibre tilt"; ``forms/graded.py``). The 3D slab (det F = 1 exactly) decides:
its energy is E = h F₁ + h³ F₃ + …, F₁ = ∫ 6ρ^{-1/3} dA the pointwise minimum (a strict lower bound of
the slab's energy), and the study measures c₃ = (E − h F₁)/(h³ A) as h shrinks, with two meshes.

**Scenes.** ``graded-strip`` (m = e_y across the gradient, s₀ = −½, s(x) = ½(1 + x)² − 1) and
``graded-strip-along`` (m = e_x along it, s₀ = 1, s(x) = 2(1 + x)⁻² − 1), both with a flat start
without perturbation and two 3D layers (a mesh symmetric about the mid-plane: the flat optimum is
mirror-symmetric, so the slab stays flat).

**Run.** ``mpirun -n 2 .venv/bookworm/bin/python demos/graded_strip_study.py --out results/graded``
(the same as ``nemablend study thickness graded-strip --hs ... --levels ...`` plus the closed-form
predictions). Writes ``OUT/<scene>/tables.md``, ``results.json``, ``c3.png`` and the points' folders;
a rerun reuses the finished points.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nemablend.forms.graded import SCENES as STRIPS
from nemablend.solver import hstudy, scene
from nemablend.solver.mpiutils import print0

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Patterned activation: the 3D slab against the two free-thickness "
                                             "models on the graded strips (see the module docstring).")
    ap.add_argument("--scenes", nargs="+", default=list(STRIPS), choices=list(STRIPS))
    ap.add_argument("--hs", type=float, nargs="+", default=[0.1, 0.07, 0.05, 0.035, 0.025])
    ap.add_argument("--levels", type=float, nargs="+", default=[1.0, 0.5], help="in-plane size factors")
    ap.add_argument("--size3d", type=float, default=None, help="3D base size (default: the scene rule, 0.25 here)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: h = 0.1, one coarse level")
    ap.add_argument("--out", default="results/graded")
    a = ap.parse_args(argv)
    if a.quick:
        a.hs, a.levels, a.size3d = [0.1], [1.0], a.size3d or 0.34
    cfg = hstudy.SceneStudy(hs=tuple(a.hs), levels=tuple(a.levels), continuation_step=0.5, size3d=a.size3d,
                            models=("3d", "2d-blended-free", "2d-blended-free-relaxed"))
    ok = True
    for name in a.scenes:
        strip = STRIPS[name]
        pred = strip.predictions()["c3_per_area"]
        base = scene.load(name)
        res = hstudy.run_study(Path(a.out) / name, base, cfg, predictions=pred)
        ok &= all(p["converged"] for p in res["points"])
        fine = [p for p in res["points"] if p["model"] == "3d" and p["level"] == min(a.levels) and "c3" in p]
        for p in sorted(fine, key=lambda p: -p["h"]):
            print0(f"{name}: h = {p['h']:g}: 3D c3 = {p['c3']:+.3e}  (relaxed model {pred['2d-blended-free-relaxed']:.3g}, "
                   f"fibre-normal model {pred['2d-blended-free']:.4g})")
    print0(f"tables and figures in {a.out}/<scene>/")
    return 0 if ok else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
