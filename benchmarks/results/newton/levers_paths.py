"""Path statistics of the first AL loop from a ``bench_newton.py`` results.json written *with* histories
(the stored copies next to this file have them stripped): steps, the path's l2 length Σ‖δu‖₂, the median
step, full steps (line search) or interior steps / radius / ρ counts (trust region).

    python benchmarks/results/newton/levers_paths.py /tmp/lev40/results.json
"""
import json
import sys

import numpy as np

for x in json.load(open(sys.argv[1])):
    h = [e for e in x["histories"][0] if e["step"] > 0]
    sn = np.array([e["step_norm"] for e in h])
    s = f"{x['model']} {x['variant']}: {len(h)} steps, path {sn.sum():.2f}, median |du| {np.median(sn):.3f}"
    if "radius" in h[0]:
        rad, rho = np.array([e["radius"] for e in h]), np.array([e["rho"] for e in h])
        s += (f", interior {sum(e['shift'] == e['inertia_shift'] for e in h)}, with rejections "
              f"{sum(1 for e in h if e['tr_rejections'])}, radius 10/50/90 %: {np.percentile(rad, [10, 50, 90]).round(4)}, "
              f"rho < 0.25: {(rho < 0.25).sum()}, rho > 0.75: {(rho > 0.75).sum()}")
    else:
        s += f", full steps {sum(e['step'] == 1 for e in h)}"
    print(s)
