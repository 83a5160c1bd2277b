r"""# The sphere ribbon as a 3D slab

**What it shows.** A thin slab of nematic polymer network, S×[−h, h] with S a ribbon of width 1,
whose director is blueprinted as m(y) = (√(1−y²), y, 0) (the paper's Sec. VI example, ω = arcsin y),
actuated from s₀ = 1/2 to s = 1. In the vanishing-thickness limit the paper lifts the ribbon onto a
zone of a sphere of radius R = λ₁/|d₁₁| (≈ 1.861; ≈ 1.906 for the free-thickness model a 3D slab
approaches). At finite h the full 3D energy, with det F = 1 enforced exactly, is minimised here and
the shape certified as a strict local minimum.

**Equations.** With F = ∇f, C = FᵀF and n = Fm/|Fm| (eq. n), the energy (units of ½μa₀/a) is

    E[f] = ∫_{S×[−h,h]} tr C + s₀/(s+1) m·Cm − s/(s+1) (m·C²m)/(m·Cm) dV      (eq. bulk_energy_density)

minimised subject to det F = 1 (augmented Lagrangian on the cell means of J, DG0 multiplier, with a
consistent in-cell penalty; P3 displacements, docs/solver3d.md "Discretisation"), rigid motions removed
by a 3-2-1 point support on the mid-surface.

**Default run.** h = 0.01 on a *segment* of the ribbon, [0, 3]×[0, 1] (the ribbon is invariant
along x: a shorter piece with free ends still curves into a sphere-like zone, but its free ends
relax over a length ~√(hR), which biases the fitted radius; ``--length full`` takes the paper's
ℓ = 2π/|d₁₁| ≈ 10.88), in-plane size 0.14 and 1 layer of P3 through the thickness (20 100 dofs),
started from the 2D free-thickness solution on the same segment and h, lifted into the slab
(``--start lift2d``). Accuracy (docs/solver3d.md, mesh study and "P3"): on this segment the P3 radius
converges to the mesh-converged 2D free-thickness radius (R_grid 2.2507 / 2.2532 / 2.2546 at sizes
0.14 / 0.1 / 0.07 against 2.2545): the default is **0.17 % from the finest run** (the fitted
vertex radius R = 2.266, +0.35 %), within the 1 % target including the κ-dependence of the in-cell
penalty (0.4 % at this size, κ = 10³ → 10⁴). ``--degree 2`` gives the P2 slab, which locks in bending:
R = 2.266 needs size 0.05 (45k dofs) and the radius is still falling at 176k dofs.

    mpirun -n 2 .venv/bookworm/bin/python demos/sphere_ribbon_3d.py --out results/ribbon3d

The demo is the built-in scene ``ribbon-segment`` with ``model = "3d"``; its flags are ``--set``
overrides (``nemablend solve ribbon-segment --set model=3d`` runs the same solve).

Writes, in ``--out``: summary.json, midsurface.csv (docs/outputs.md), slab.xdmf
(ParaView: displacement, director n, det F, thickness stretch on the physical slab) and
ribbon-segment.png (the deformed mid-surface coloured by the thickness stretch |Fe₃|).
"""
from __future__ import annotations

import argparse
import sys

from nemablend.solver import scene
from nemablend.solver.mpiutils import print0
from nemablend.solver.run import solve


def parse(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description="The sphere ribbon as a 3D slab (see the module docstring).")
    ap.add_argument("--h", type=float, default=0.01, help="half-thickness (units of the width)")
    ap.add_argument("--out", default="results/sphere_ribbon_3d", help="output folder")
    ap.add_argument("--length", default="3.0", help="ribbon length, or 'full' for the paper's ℓ")
    ap.add_argument("--size", type=float, default=None,
                    help="in-plane element size (default 0.14·√(h/0.01): docs/solver3d.md, mesh study)")
    ap.add_argument("--degree", type=int, default=3, choices=[2, 3],
                    help="Lagrange degree of the displacement (P2 locks in bending: docs/solver3d.md)")
    ap.add_argument("--layers", type=int, default=1, help="layers through the thickness")
    ap.add_argument("--start", default="lift2d", choices=["sphere", "flat", "lift2d"],
                    help="start strategy: analytic sphere zone, flat + continuation in s, or the 2D free-thickness "
                         "solution (same S and h) lifted into the slab")
    ap.add_argument("--size2d", type=float, default=0.07,
                    help="in-plane size of the 2D solve of --start lift2d (its radius is converged to 1e-4 at 0.07)")
    ap.add_argument("--s0", type=float, default=0.5)
    ap.add_argument("--s", type=float, default=1.0)
    ap.add_argument("--kappa", type=float, default=1000.0, help="augmented-Lagrangian penalty")
    ap.add_argument("--quadrature", type=int, default=None,
                    help="quadrature degree of the energy (default: 2 for P2, 4 for P3)")
    ap.add_argument("--no-fields", action="store_true", help="skip the XDMF/PNG output (tests)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    a = parse(argv)
    length = '"full"' if a.length == "full" else float(a.length)
    sets = ["model=3d", f"h={a.h}", f"s0={a.s0}", f"s={a.s}", f"domain.length={length}",
            f"discretisation.degree={a.degree}", f"discretisation.layers={a.layers}", f"discretisation.kappa={a.kappa}",
            f"discretisation.size2d={a.size2d}", f"start.kind={a.start}", "solver.verbose=false"]
    sets += [f"{k}={v}" for k, v in (("domain.size", a.size), ("discretisation.quadrature", a.quadrature)) if v is not None]
    if a.no_fields:
        sets += ["output.fields=false", "output.png=false"]
    s = solve(scene.load("ribbon-segment", sets), a.out).summary
    mid = s["midsurface"]
    print0(f"solved from the {s['start']} start: {s['newton_iterations']['total']} Newton iterations, "
           f"{s['al_outer_iterations']} AL updates, converged = {s['converged']}, stable = {s['stable']}")
    if "sphere_radius" in mid:
        print0(f"fitted sphere radius {mid['sphere_radius']:.5f} (h → 0: {s['reference']['R_free_thickness']:.5f}, "
               f"free-thickness), sphere rms {mid['sphere_rms']:.2e}, end gap {mid.get('end_gap', float('nan')):.4f}, "
               f"energy {s['energy']['total']:.10e}")
    print0(f"wrote {a.out}/ ({', '.join(s['files'].values())}, summary.json) in {s['wall_time_s']['total']:.1f} s")
    return 0 if s["converged"] else 1


if __name__ == "__main__":
    from nemablend.solver.mpiutils import run_main

    sys.exit(run_main(main))  # an error on any rank ends every rank with one line
