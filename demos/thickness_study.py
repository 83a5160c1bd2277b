r"""# The h-study: 3D thin slabs against the reduced 2D theories

**What it shows.** How, and how fast, the full 3D neo-classical slab S×[−h, h] (det F = 1 exactly)
approaches the 2D reduced theories as the half-thickness h shrinks — and *which* reduced theory it
approaches — for the paper's sphere ribbon (director m(y) = (√(1−y²), y), s₀ = 1/2 → s = 1).
At every h, on the same reference domain S and with the same director, it solves

* the 3D slab (``solver/slab3d.py``): P3 tetrahedra (q = 4; AL on the cell mean of J plus the
  pointwise penalty ½κ(J − 1)², κ = 10³), in-plane size 0.7√(hR) (cap 0.125), 1 layer, started from
  the lifted 2D free-thickness solution (``--p2-legacy``: the first study's P2 tetrahedra, which
  lock in bending; ``--degree3d/--quadrature3d/--start3d/--size-factor`` set each field),
* the paper's area-preserving blended model h f₁ + h³ f₃ with det C = 1 (``2d-blended``),
* the free-thickness blended model (J = √det C free, the thickness 2h/J; ``2d-blended-free``),
* stretching only, h f₁ with det C = 1 (``2d-stretch``),

and compares (a) the energy per unit area, (b) the mid-surfaces after rigid alignment (and the
analytic spheres), (c) the through-thickness profile φ(x₃) with the modified Kirchhoff–Love
profile of eq. phi_powers,

    φ = t − H t² + (6H² − K) t³/3,   t = x₃/J      (J = 1 in the paper),

and the classical φ = x₃, (d) the deformed thickness with eq. thickness,
2h′ = 2h/J + ⅔ h³ (6H² − K)/J³, (e) the sphere radius, with the h → 0 limits
R = λ₁/|d₁₁| = 1.8612 (paper) and ρ^{1/12} λ₁/|d₁₁| = 1.9064 (free thickness), plus the critical
thickness below which the flat state stops being a stable minimum (bisection with the inertia
certificate), in 3D and in the 2D models.

**Cost-saving reduction.** S is a segment [0, L]×[0, 1] of the ribbon (default L = 1 < ℓ = 10.88):
the scene is invariant along x, so the segment curves into the same sphere-like zone, but its free
ends (x = 0, L) relax over a length ~√(hR); both 3D and 2D are solved on the same segment, so the
comparison is like for like. ``--segment-check H`` solves one h also on the full ribbon.

**Discretisation error.** At h = 0.01 and 0.0035 the 3D point is re-solved with the in-plane
size ×0.7, with 2 layers, and with κ ×10, and the free-thickness 2D point with 1.5× the cells; the
tables set each change beside the 3D–2D difference it must resolve.

**Resumable.** Every finished point is ``OUT/points/<model>_h<h>/`` (summary.json, midsurface.csv);
a rerun skips it. Outputs: ``OUT/tables.md``, ``OUT/results.json``, ``OUT/*.png``.

    mpirun -n 2 .venv/bookworm/bin/python demos/thickness_study.py --out results/thickness
    mpirun -n 2 .venv/bookworm/bin/python demos/thickness_study.py --quick --out results/thickness_quick

(the same as ``nemablend study thickness ...``; ``--help`` lists the options).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nemablend.solver import thickness  # noqa: E402


def main(argv=None) -> int:
    """Parse the arguments (``solver.thickness.add_arguments``) and run the study."""
    return thickness.main(list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
