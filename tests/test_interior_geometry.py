"""The interior curvature and director-angle statistics of a 2D solution (``sheet2d.interior_geometry``),
the heated ribbon's diagnostic of the reduced theory's K < 0 predictions.

Independent reference: the saddle z = a(x − x_c)(y − y_c) over a square, whose K, H and principal
directions are closed-form (a graph's fundamental forms), integrated here by Gauss–Legendre in numpy.
The map is quadratic, so its P2 interpolant is exact and so is the lifted Hessian (the gradient has no
jumps); the box is aligned with the cells, so the indicator is exact too. What remains is the
quadrature of smooth rational integrands on the cells (measured: K 3e-10, H 4e-8, sin²2φ 6e-12
relative); the tolerance is 1e-6.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

A = 1.5  #: the saddle's amplitude
SIDE, CELLS = 0.4, 8
BOX = (0.1, 0.3, 0.05, 0.35)  #: on cell boundaries (multiples of SIDE/CELLS = 0.05)


def _reference(box: tuple[float, float, float, float], n: int = 48) -> dict:
    """Area means over the box of K, H², sin²2φ and [|φ − 45°| < 10°] for the saddle, by numpy."""
    xg, wg = np.polynomial.legendre.leggauss(n)
    x0, x1, y0, y1 = box
    X = 0.5 * (x1 - x0) * (xg + 1) + x0
    Y = 0.5 * (y1 - y0) * (xg + 1) + y0
    w = np.outer(0.5 * (x1 - x0) * wg, 0.5 * (y1 - y0) * wg).ravel()
    U, V = (g.ravel() - SIDE / 2 for g in np.meshgrid(X, Y, indexing="ij"))
    W2 = 1 + A ** 2 * (U ** 2 + V ** 2)
    K = -A ** 2 / W2 ** 2
    H = -A ** 3 * U * V / W2 ** 1.5  # (z_uu(1+z_v²) − 2 z_u z_v z_uv + z_vv(1+z_u²)) / (2 W³), up to sign
    s2, near = np.empty_like(U), np.empty_like(U)
    for i, (u, v) in enumerate(zip(U, V)):
        G = np.array([[1.0, 0.0], [0.0, 1.0], [A * v, A * u]])  # columns r_u, r_v
        C = G.T @ G
        b = np.array([[0.0, A], [A, 0.0]]) / np.sqrt(W2[i])
        _, vecs = np.linalg.eig(np.linalg.solve(C, b))
        tau = G @ vecs[:, 0].real
        nvec = G[:, 0]  # the director e_x, conveyed
        phi = np.arccos(min(abs(tau @ nvec) / np.linalg.norm(tau) / np.linalg.norm(nvec), 1.0))
        s2[i], near[i] = np.sin(2 * phi) ** 2, float(abs(phi - np.pi / 4) < np.pi / 18)
    area = w.sum()
    return {"area": area, "K_h_mean": w @ K / area, "H_rms": np.sqrt(w @ H ** 2 / area),
            "sin2_2phi_mean": w @ s2 / area, "phi_within_10deg_of_45": w @ near / area}


@pytest.mark.mpi
def test_interior_geometry_of_a_saddle_against_its_closed_form():
    from nemablend.solver import scene as scn
    from nemablend.solver.run import mesh_2d, resolve, sheet_problem
    from nemablend.solver.sheet2d import interior_geometry

    comm = MPI.COMM_WORLD
    sc = resolve(scn.load("graded-strip", ["model=2d-blended-free", "h=0.01", "s0=0.5", "s=0.2",
                                           "director.angle_deg=0", f"domain.length={SIDE}",
                                           f"domain.width={SIDE}", f"domain.cells=[{CELLS},{CELLS}]"]))
    msh, _ = mesh_2d(sc, comm)
    P = sheet_problem(sc, msh, comm, prefix="igeo_")
    c = SIDE / 2
    P.y.interpolate(lambda x: np.vstack([x[0], x[1], A * (x[0] - c) * (x[1] - c)]))
    P.y.x.scatter_forward()
    got = interior_geometry(P, lambda1=None, box=BOX)
    ref = _reference(BOX)
    assert got["area"] == pytest.approx(ref["area"], rel=1e-12)
    for k in ("K_h_mean", "H_rms", "sin2_2phi_mean"):
        assert got[k] == pytest.approx(ref[k], rel=1e-6), (k, got[k], ref[k])
    # the indicator |φ − 45°| < 10° is discontinuous, so the two quadratures may differ by a cell's
    # share of the box (1/24); here φ stays in the band (measured: both 1 to round-off)
    assert abs(got["phi_within_10deg_of_45"] - ref["phi_within_10deg_of_45"]) < 1 / 24
    assert got["K_target_mean"] is None and got["K_l2_relative"] is None  # no metric given: no target
