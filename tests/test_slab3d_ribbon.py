"""The sphere ribbon in 3D on coarse settings: flat-stability transition, a regression, parallel agreement.

References (all from runs of a *different*, finer or independent computation, see docs/solver3d.md):
- flat stability: the bisection of benchmarks/bench_slab3d_critical.py on the same mesh
  (segment 1.5×1, size 0.125, 2 layers) bracketed h_c ∈ [0.00800, 0.00825]; the test certifies the
  flat state on both sides with a margin of ~1.35× (stable at h = 0.011, unstable at h = 0.006);
- regression: radius and energy of the coarse curved state against the refinement study
  (benchmarks/results/slab3d_bench.jsonl, segment L = 3, h = 0.01): against the stored value of
  this coarse setting to solver tolerance (1e-8 in E, 1e-5 in R), and bracketed by the finest run
  (size 0.05: membrane locking makes the coarse radius 91 % too large and its energy 3.3e-5 too
  high: the coarse setting is a regression guard, not an accuracy claim);
- parallel: the same demo run serially and under mpirun -n 2 (the energy is a sum of the same
  cell contributions: agreement to solver tolerance, 1e-8 relative).
"""
from __future__ import annotations

from helpers import run_demo
from solver.slab3d import SlabOptions, ribbon_problem

#: coarse regression setting and the values measured for it (docs/solver3d.md, refinement study)
COARSE = {"length": 3.0, "size": 0.14, "layers": 1, "h": 0.01}


def test_flat_state_loses_stability_between_the_measured_bracket():
    prob = ribbon_problem(1.5, 0.125, 2, SlabOptions(h=0.011, kappa=1000.0, perturbation=0.0, verbose=False,
                                                     prefix="flatcrit_"))
    prob.start_flat()
    prob.continuation_s(1.0, step=0.5, perturb_unstable=False, label="s flat")
    thick = prob.flat_state(0.011)
    thin = prob.flat_state(0.006)
    # above h_c: a strict local minimum (0 negative pivots, at κ and 10κ)
    assert thick["stable"] and thick["negative_eigenvalues"] == 0 and thick["negative_eigenvalues_10kappa"] == 0
    # below h_c: the same (still flat, by symmetry) state is a saddle with one unstable mode
    assert thin["negative_eigenvalues"] == 1 and thin["negative_eigenvalues_10kappa"] == 1 and not thin["stable"]
    assert thick["midsurface_z_span"] < 1e-9 and thin["midsurface_z_span"] < 1e-9  # both exactly flat
    prob.destroy()


def test_coarse_ribbon_regression_and_parallel(shared_tmp_path):
    args = ["--length", str(COARSE["length"]), "--size", str(COARSE["size"]), "--layers", str(COARSE["layers"]),
            "--h", str(COARSE["h"]), "--no-fields"]
    runs = {n: run_demo("demos/sphere_ribbon_3d.py", shared_tmp_path / f"np{n}", args, nprocs=n, timeout=600)
            for n in (1, 2)}
    for n, s in runs.items():
        assert s["stable"] is True and s["negative_eigenvalues"] == 0, n
        assert s["constraint_residual"]["max"] < 1e-9, n
        assert s["support_reaction_max"] < 1e-10, n
    E1, R1 = runs[1]["energy"]["total"], runs[1]["midsurface"]["sphere_radius"]
    E2, R2 = runs[2]["energy"]["total"], runs[2]["midsurface"]["sphere_radius"]
    # parallel: the same discrete problem, solved to tolerance
    assert abs(E1 - E2) < 1e-8 * abs(E1), (E1, E2)
    assert abs(R1 - R2) < 1e-6 * R1, (R1, R2)
    # regression against the stored coarse value (solver tolerance and platform round-off)
    assert abs(E1 - REF["energy"]) < 1e-8 * REF["energy"], (E1, REF["energy"])
    assert abs(R1 - REF["radius"]) < 1e-5 * REF["radius"], (R1, REF["radius"])
    # the finest run of the refinement study: the coarse mesh is stiffer (membrane locking), so its
    # radius is larger and its energy higher; both within the measured discretisation gap
    assert FINEST["radius"] < R1 < 2.0 * FINEST["radius"]
    assert 0 < E1 - FINEST["energy"] < 1e-4 * FINEST["energy"]
    # sphere-like: rms distance to the fitted sphere below 0.2 % of R (measured 0.14 %)
    assert runs[1]["midsurface"]["sphere_rms"] < 2e-3 * R1


# values from the refinement study (benchmarks/results/slab3d_bench.jsonl; docs/solver3d.md)
# (segment 3×1, h = 0.01, 1 layer, q = 2, AL κ = 1e3, sphere start; measured on dolfinx 0.5.2)
REF = {"energy": 0.1635493999924034, "radius": 4.322914256423403}  # size 0.14 (this test's setting)
FINEST = {"energy": 0.16354403019793687, "radius": 2.2658509924581853}  # size 0.05, the finest run
