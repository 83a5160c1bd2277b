"""Shape diagnostics on gathered point clouds (numpy only; run them on rank 0).

- :func:`fit_sphere`: best-fitting sphere (algebraic fit, then Gauss–Newton on the geometric
  distances), with RMS and max deviation;
- :func:`rigid_align`: the rotation + translation that best maps one point set onto another
  (Kabsch), for shape errors "after rigid alignment";
- :func:`end_gap`: distance between the deformed images of the two ends of a ribbon;
- :func:`sampled_sphere_radius`: the sphere through the images of fixed material points
  (:func:`ribbon_sample_points`), a radius whose sample does not change with the mesh.
"""
from __future__ import annotations

import numpy as np


def fit_sphere(points: np.ndarray, iterations: int = 20) -> dict:
    """Least-squares sphere through ``points`` (N×3).

    The algebraic fit |p|² = 2c·p + d is linear and exact for points on a sphere; a few Gauss–Newton
    steps then minimise Σ(|p − c| − R)², the geometric error reported as ``rms`` and ``max_dev``.

    Returns:
        dict with ``center`` (3,), ``radius``, ``rms``, ``max_dev`` (absolute, in length units).

    Raises:
        ValueError: fewer than 4 points, or coplanar points (no finite sphere; a flat sheet).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ValueError(f"fit_sphere needs N ≥ 4 points in 3D, got shape {p.shape}")
    A = np.hstack([2 * p, np.ones((len(p), 1))])
    rhs = np.sum(p * p, axis=1)
    sol, _, rank, sv = np.linalg.lstsq(A, rhs, rcond=None)
    if rank < 4 or sv[-1] < 1e-12 * sv[0]:
        raise ValueError("fit_sphere: the points are (nearly) coplanar — no finite sphere fits")
    c = sol[:3]
    r2 = sol[3] + c @ c
    scale = np.ptp(p, axis=0).max()
    if not np.isfinite(r2) or r2 <= 0 or np.sqrt(r2) > 1e6 * scale:
        raise ValueError("fit_sphere: the points are (nearly) coplanar — no finite sphere fits")
    R = np.sqrt(r2)
    for _ in range(iterations):
        d = p - c
        dist = np.linalg.norm(d, axis=1)
        res = dist - R
        Jc = -d / dist[:, None]
        J = np.hstack([Jc, -np.ones((len(p), 1))])
        delta, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c, R = c + delta[:3], R + delta[3]
        if np.linalg.norm(delta) < 1e-15 * max(R, 1.0):
            break
    dev = np.linalg.norm(p - c, axis=1) - R
    return {"center": c, "radius": float(R), "rms": float(np.sqrt(np.mean(dev ** 2))),
            "max_dev": float(np.max(np.abs(dev)))}


def rigid_align(P: np.ndarray, Q: np.ndarray) -> dict:
    """Rotate and translate ``P`` onto ``Q`` (both N×3, corresponding rows) in the least-squares sense.

    Returns:
        dict with ``aligned`` (P mapped), ``rotation`` (3×3, det +1), ``translation`` (3,),
        ``rms`` and ``max`` of the pointwise distances after alignment.
    """
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"rigid_align needs two N×3 arrays of the same shape, got {P.shape} and {Q.shape}")
    cp, cq = P.mean(axis=0), Q.mean(axis=0)
    H = (P - cp).T @ (Q - cq)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    Rm = Vt.T @ D @ U.T
    t = cq - Rm @ cp
    aligned = P @ Rm.T + t
    dist = np.linalg.norm(aligned - Q, axis=1)
    return {"aligned": aligned, "rotation": Rm, "translation": t, "rms": float(np.sqrt(np.mean(dist ** 2))),
            "max": float(dist.max())}


def end_gap(ref_xy: np.ndarray, def_xyz: np.ndarray, x_left: float, x_right: float,
            tol: float = 1e-8, samples: int = 21) -> float:
    """Largest distance between the deformed left (x = x_left) and right (x = x_right) ends of a ribbon.

    The two edges are matched by their reference coordinate y (linear interpolation on each edge),
    so the edges need not have the same vertices. A ribbon that closes into a ring has gap 0.
    """
    ref_xy = np.asarray(ref_xy)
    def_xyz = np.asarray(def_xyz)
    left = np.abs(ref_xy[:, 0] - x_left) < tol
    right = np.abs(ref_xy[:, 0] - x_right) < tol
    if left.sum() < 2 or right.sum() < 2:
        raise ValueError("end_gap: no vertices found on the ribbon's ends (check x_left, x_right, tol)")
    ylo = max(ref_xy[left, 1].min(), ref_xy[right, 1].min())
    yhi = min(ref_xy[left, 1].max(), ref_xy[right, 1].max())
    ys = np.linspace(ylo, yhi, samples)

    def edge(mask):
        order = np.argsort(ref_xy[mask, 1])
        yy = ref_xy[mask, 1][order]
        pts = def_xyz[mask][order]
        return np.stack([np.interp(ys, yy, pts[:, k]) for k in range(3)], axis=1)

    return float(np.max(np.linalg.norm(edge(left) - edge(right), axis=1)))


def ribbon_sample_points(x0: float, x1: float, width: float = 1.0, spacing: float = 0.5) -> np.ndarray:
    """Fixed material points of a ribbon [x0, x1] × [0, width]: a grid of about ``spacing`` (the ends
    and the edges included; on the 3 × 1 segment {0, 0.5, …, 3} × {0, 0.5, 1}, 21 points)."""
    nx = max(2, int(round((x1 - x0) / spacing)))
    ny = max(2, int(round(width / spacing)))
    X, Y = np.meshgrid(np.linspace(x0, x1, nx + 1), np.linspace(0.0, width, ny + 1))
    return np.c_[X.ravel(), Y.ravel()]


def sampled_sphere_radius(ref_xy: np.ndarray, def_xyz: np.ndarray, points: np.ndarray) -> float:
    """Radius of the least-squares sphere through the deformed positions of fixed material points.

    The sphere fitted through all mesh vertices (:func:`fit_sphere` of the mid-surface) has a sample
    that changes with the mesh: its edge rows weigh as much as the interior, an O(size) bias of the
    diagnostic whatever the element degree (2D P3 on the segment: 2.246 → 2.219 over 4 … 16 cells
    across, while this radius settles to 5e-5). Here the sample is the same material points on every
    mesh: the mid-surface map, piecewise linear between the vertices, is evaluated there (exact nodal
    values where the points are vertices, else an O(size²) interpolation error).

    Raises:
        ValueError: a point outside the triangulation of ``ref_xy``, or a flat image.
    """
    from scipy.interpolate import LinearNDInterpolator

    xyz = LinearNDInterpolator(np.asarray(ref_xy)[:, :2], np.asarray(def_xyz))(np.asarray(points, dtype=float))
    if not np.all(np.isfinite(xyz)):
        raise ValueError("a sample point lies outside the mid-surface triangulation")
    return float(fit_sphere(xyz)["radius"])
