"""Shape diagnostics against exact geometric references (numpy only)."""
from __future__ import annotations

import numpy as np
import pytest

from nemablend.solver.diagnostics import (end_gap, fit_sphere, ribbon_sample_points, rigid_align,
                                          sampled_sphere_radius)


def _sphere_points(n, c, R, rng, cap=1.0):
    th = np.arccos(1 - cap * rng.random(n))
    ph = 2 * np.pi * rng.random(n)
    return c + R * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=1)


def test_fit_sphere_exact_on_a_cap():
    rng = np.random.default_rng(1)
    c, R = np.array([0.3, -1.2, 2.0]), 1.861
    p = _sphere_points(400, c, R, rng, cap=0.2)  # a shallow cap: the ill-conditioned case
    fit = fit_sphere(p)
    assert abs(fit["radius"] - R) < 1e-10 and np.allclose(fit["center"], c, atol=1e-10)
    assert fit["rms"] < 1e-12


def test_fit_sphere_noise_and_flat_rejected():
    rng = np.random.default_rng(2)
    c, R = np.zeros(3), 2.0
    p = _sphere_points(2000, c, R, rng)
    p += 1e-3 * rng.standard_normal(p.shape)
    fit = fit_sphere(p)
    assert abs(fit["radius"] - R) < 2e-4  # noise σ = 1e-3, 2000 points: the radius error is ~σ/√N
    assert 0.5e-3 < fit["rms"] < 2e-3  # the geometric rms reproduces σ
    flat = np.c_[rng.random((50, 2)), np.zeros(50)]
    with pytest.raises(ValueError, match="coplanar"):
        fit_sphere(flat)


def test_rigid_align_recovers_rotation():
    rng = np.random.default_rng(3)
    P = rng.random((100, 3))
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    Q = P @ q.T + np.array([1.0, 2.0, 3.0])
    out = rigid_align(P, Q)
    assert out["max"] < 1e-12 and np.allclose(out["rotation"], q, atol=1e-12)


def test_end_gap_ring_and_arc():
    y = np.linspace(0, 1, 11)
    x = np.linspace(0, 2 * np.pi, 41)
    X, Y = np.meshgrid(x, y)
    ref = np.c_[X.ravel(), Y.ravel()]
    ring = np.c_[np.cos(ref[:, 0]), ref[:, 1], np.sin(ref[:, 0])]
    assert end_gap(ref, ring, 0.0, 2 * np.pi) < 1e-12
    arc = np.c_[np.cos(ref[:, 0] / 2), ref[:, 1], np.sin(ref[:, 0] / 2)]  # half circle: ends 2 apart
    assert abs(end_gap(ref, arc, 0.0, 2 * np.pi) - 2.0) < 1e-12


def test_sampled_radius_uses_the_same_material_points_on_every_mesh():
    """A 3 × 1 sheet mapped onto a sphere of radius 2 (x, y → longitude, latitude angles / 2): the
    fit through the 21 sample points is 2 on meshes of any density, since those points are vertices
    (nodal values, no interpolation error), and it stays 2 when the vertices between them move off
    the sphere; a point outside the triangulation is an error, not a silent NaN."""

    def sphere(xy, R=2.0):
        lon, lat = xy[:, 0] / R, (xy[:, 1] - 0.5) / R
        return np.c_[R * np.cos(lat) * np.sin(lon), R * np.sin(lat), R * np.cos(lat) * np.cos(lon)]

    pts = ribbon_sample_points(0.0, 3.0)
    assert len(pts) == 21
    for n in (2, 4, 8):
        X, Y = np.meshgrid(np.linspace(0, 3, 3 * n + 1), np.linspace(0, 1, n + 1))
        xy = np.c_[X.ravel(), Y.ravel()]
        assert sampled_sphere_radius(xy, sphere(xy), pts) == pytest.approx(2.0, rel=1e-12)
        # the same map, perturbed off the sphere away from the sample points only: the radius does not move
        bump = np.sin(2 * np.pi * xy[:, 0]) ** 2 * np.sin(2 * np.pi * xy[:, 1]) ** 2  # 0 on x, y ∈ ½ℤ
        moved = sphere(xy) * (1 + 0.05 * bump)[:, None]
        assert sampled_sphere_radius(xy, moved, pts) == pytest.approx(2.0, rel=1e-12)
        if n > 2:  # (n = 2: every vertex is a sample point) the all-vertex fit moves
            assert fit_sphere(moved)["radius"] != pytest.approx(2.0, rel=1e-3)
    with pytest.raises(ValueError):
        sampled_sphere_radius(xy[xy[:, 0] < 2.9], sphere(xy[xy[:, 0] < 2.9]), pts)
