r"""Analytic predictions for disk sheets with a director defect at the centre (cones, spirals,
anticones / e-cones), for both 2D models.

Reference disk (polar coordinates ``r, theta`` about the defect), spiral +1 director at the
constant angle ``alpha`` from the azimuthal direction:

.. math:: m = \cos\alpha\, e_\theta + \sin\alpha\, e_r
          \qquad (\alpha = 0 \text{ azimuthal},\ \alpha = 90^\circ \text{ radial}).

The stretching-optimal metric ``C = delta^2 (lambda1^2 m(x)m + lambda1^-2 mp(x)mp)`` (``delta = 1``
for the paper's model, ``delta^2 = rho^(1/6)`` for the free-thickness one) has, in the orthonormal
polar frame, constant components ``c_rr``, ``c_rt``, ``c_tt`` (times ``delta^2``), so

.. math:: ds^2 = \delta^2\big(c_{rr}\,dr^2 + 2c_{rt}\,r\,dr\,d\theta + c_{tt}\,r^2 d\theta^2\big)
          = \delta^2\Big(\frac{dr^2}{c_{tt}} + c_{tt}\,r^2\,d\theta'^2\Big),\quad
          \theta' = \theta + q\ln r,\ q = c_{rt}/c_{tt}

(completing the square, ``c_rr c_tt - c_rt^2 = 1``).  With the geodesic distance from the tip
``R_g = delta r/sqrt(c_tt)`` this is ``dR_g^2 + c_tt^2 R_g^2 dtheta'^2``: a cone metric whose
circles have circumference ``2 pi c_tt R_g``.  Hence, for both models,

* ``sin(half-angle) = c_tt = lambda1^2 cos^2 alpha + lambda1^-2 sin^2 alpha`` (when ``< 1``);
* total angle ``2 pi c_tt``, angle deficit ``2 pi (1 - c_tt)`` (negative: an excess angle);
* flat at ``tan alpha_flat = lambda1`` (any ``s0 != s``);
* the material radial lines make the constant angle ``chi`` with the generators,
  ``sin chi = lambda1 cos alpha/sqrt(c_tt)``.

Derivation: docs/theory.md, section "Defect cones, spirals and anticones"; checks:
tests/test_theory_defects.py.  The e-cone formulas (excess angle) are the small-excess limit of
the inextensible bending problem; see :func:`econe_small_excess` and :func:`econe_elastica`.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from .energies import (AREA_PRESERVING, MODELS, C_optimal, bending_density_f3,
                       lambda1 as _lambda1, min_stretching_density, rho as _rho)

__all__ = ["DefectCone", "spiral_director", "alpha_flat_deg", "charge_gaussian_curvature",
           "econe_small_excess", "econe_elastica", "econe_measure", "fit_cone", "fold_spectrum", "gauss_bonnet_measure"]

#: |c_tt - 1| below which a defect is reported as flat
FLAT_TOL = 1e-12


def spiral_director(x: Any, y: Any, alpha: float) -> np.ndarray:
    """``m = cos alpha e_theta + sin alpha e_r`` at the points ``(x, y)`` (shape ``(..., 2)``).

    The director angle from ``e_x`` is ``theta + pi/2 - alpha``.
    """
    th = np.arctan2(y, x)
    ang = th + np.pi / 2 - alpha
    return np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def alpha_flat_deg(s0: float, s: float) -> float:
    """The spiral angle (from ``e_theta``, degrees) with zero deficit: ``arctan(lambda1)``.

    Model-independent (a uniform dilation does not change angles).  ``45 deg`` at ``s = s0``
    (where every angle is flat), ``> 45`` for ``s > s0``, ``< 45`` for ``s < s0``.
    """
    return float(np.degrees(np.arctan(float(_lambda1(s0, s)))))


def charge_gaussian_curvature(k: float, phi0: float, lam1: float, x: Any, y: Any) -> Any:
    r"""Gaussian curvature of the area-preserving optimal metric of a charge-``k`` director,
    ``m`` at the angle ``k theta + phi0`` from ``e_x`` (eq. theorema_egregium_reduced):

    .. math:: K = (\lambda_1^2 - \lambda_1^{-2})\,k(k-1)\,\frac{\cos 2\psi}{r^2},\qquad
              \psi = (k-1)\theta + \phi_0

    (``psi`` the angle of ``m`` from ``e_r``).  ``k = 1``: ``K = 0`` (cone metric, all
    curvature at the tip); ``k = -1``: ``K = 2(lambda1^2 - lambda1^-2) cos(2 phi0 - 4 theta)/r^2``,
    four positive and four negative sectors, zero mean on every circle.  Multiply by
    ``rho^(-1/6)`` for the free-thickness model (metric scaled by ``rho^(1/6)``).
    """
    r2 = np.asarray(x) ** 2 + np.asarray(y) ** 2
    th = np.arctan2(y, x)
    return (lam1 ** 2 - lam1 ** -2) * k * (k - 1) * np.cos(2 * ((k - 1) * th + phi0)) / r2


class DefectCone:
    """The stretching-optimal shape of a disk with a +1 spiral defect at the origin.

    Args:
        s0, s: order parameters (``s != s0`` for a non-trivial metric).
        alpha_deg: director angle from ``e_theta`` in degrees (0 azimuthal, 90 radial).
        model: ``"area-preserving"`` (the paper's) or ``"free-thickness"``.

    Attributes:
        lambda1, rho: as in :mod:`forms.energies`.
        dilation: ``delta`` = 1 or ``rho^(1/12)`` (lengths of the free-thickness optimum).
        c_rr, c_rt, c_tt: area-preserving metric components in the polar frame (the model's
            metric is ``dilation**2`` times these).
        q: ``c_rt/c_tt``: the optimal shape maps the reference angle ``theta`` to the cone's
            azimuth ``theta' = theta + q ln r`` (material radial lines become log spirals).
        sin_half_angle: ``c_tt`` (circumference per unit geodesic radius over 2 pi).
        total_angle, deficit: ``2 pi c_tt`` and ``2 pi (1 - c_tt)``.
        kind: ``"cone"`` (deficit > 0), ``"flat"`` or ``"excess cone"`` (deficit < 0).
        half_angle: ``arcsin(c_tt)`` (radians) for a cone, ``pi/2`` if flat, ``nan`` otherwise.
        chi: angle between the conveyed director ``n`` and the generators (radians).
    """

    def __init__(self, s0: float = 0.5, s: float = 0.0, alpha_deg: float = 0.0,
                 model: str = AREA_PRESERVING):
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}")
        if not (s0 > -1 and s > -1):
            raise ValueError("need s0, s > -1")
        self.s0, self.s, self.model = float(s0), float(s), model
        self.alpha_deg = float(alpha_deg)
        self.alpha = np.radians(self.alpha_deg)
        self.lambda1 = float(_lambda1(s0, s))
        self.rho = float(_rho(s0, s))
        self.dilation = 1.0 if model == AREA_PRESERVING else self.rho ** (1.0 / 12.0)
        l2, ca, sa = self.lambda1 ** 2, np.cos(self.alpha), np.sin(self.alpha)
        self.c_rr = l2 * sa ** 2 + ca ** 2 / l2
        self.c_tt = l2 * ca ** 2 + sa ** 2 / l2
        self.c_rt = (l2 - 1 / l2) * sa * ca
        self.q = self.c_rt / self.c_tt
        self.sin_half_angle = self.c_tt
        self.total_angle = 2 * np.pi * self.c_tt
        self.deficit = 2 * np.pi * (1 - self.c_tt)
        if abs(self.c_tt - 1) <= FLAT_TOL:
            self.kind, self.half_angle = "flat", np.pi / 2
        elif self.c_tt < 1:
            self.kind, self.half_angle = "cone", float(np.arcsin(self.c_tt))
        else:
            self.kind, self.half_angle = "excess cone", float("nan")
        self.chi = float(np.arcsin(min(1.0, self.lambda1 * abs(ca) / np.sqrt(self.c_tt))))
        self.alpha_flat_deg = alpha_flat_deg(s0, s)

    # -- geometry -------------------------------------------------------------------------------
    def director(self, x: Any, y: Any) -> np.ndarray:
        """The imprinted director at ``(x, y)``."""
        return spiral_director(x, y, self.alpha)

    def C_target(self, x: Any, y: Any) -> np.ndarray:
        """The model's optimal metric in Cartesian reference coordinates, ``(..., 2, 2)``."""
        return C_optimal(self.director(x, y), self.s0, self.s, self.model)

    def polar_metric(self) -> dict:
        """The model's metric ``E dr^2 + 2F dr dtheta + G dtheta^2`` as ``E, F/r, G/r^2``."""
        d2 = self.dilation ** 2
        return {"E": d2 * self.c_rr, "F_over_r": d2 * self.c_rt, "G_over_r2": d2 * self.c_tt}

    def geodesic_radius(self, r: Any) -> Any:
        """Distance from the tip along the surface, ``dilation r/sqrt(c_tt)``."""
        return self.dilation * np.asarray(r) / np.sqrt(self.c_tt)

    def azimuth(self, r: Any, theta: Any) -> Any:
        """Cone azimuth ``theta' = theta + q ln r`` of the reference point ``(r, theta)``."""
        return np.asarray(theta) + self.q * np.log(np.asarray(r))

    def shape(self, x: Any, y: Any, z_sign: float = 1.0) -> np.ndarray:
        """Predicted mid-surface (cone or flat): apex at 0, axis ``e_z``, opening towards
        ``-z_sign e_z`` (the two orientations have the same energy).  ``(N, 3)``; complex
        input allowed (complex-step derivatives).

        Only for ``kind in ("cone", "flat")``: an excess cone has no rotationally symmetric
        isometric embedding (see :func:`econe_elastica`).
        """
        if self.kind == "excess cone":
            raise ValueError("an excess cone has no axisymmetric embedding; use econe_elastica")
        x, y = np.broadcast_arrays(np.ravel(x), np.ravel(y))
        r = np.sqrt(x * x + y * y)
        ph = self.q * np.log(r)  # rotate (x, y)/r by q ln r: analytic, complex-step safe
        ct = (x * np.cos(ph) - y * np.sin(ph)) / r
        st = (x * np.sin(ph) + y * np.cos(ph)) / r
        Rg = self.geodesic_radius(r)
        sb = self.c_tt
        cb = np.sqrt(max(1 - sb * sb, 0.0))
        return np.stack([Rg * sb * ct, Rg * sb * st, -z_sign * Rg * cb], -1)

    def econe(self, n: int = 2) -> dict:
        """:func:`econe_elastica` of this defect's excess angle with ``n`` folds (computed once)."""
        if self.kind != "excess cone":
            raise ValueError(f"an e-cone needs an excess angle (this defect is a {self.kind})")
        cache = self.__dict__.setdefault("_econes", {})
        if int(n) not in cache:
            cache[int(n)] = econe_elastica(-self.deficit, int(n))
        return cache[int(n)]

    def econe_shape(self, x: Any, y: Any, n: int = 2) -> np.ndarray:
        """The isometric n-fold e-cone of an excess-angle defect (``kind == "excess cone"``):
        ``R_g(r) gamma(c_tt theta')``, with ``gamma`` the closed spherical curve of
        :func:`econe_elastica` (length ``2 pi c_tt``, parametrised by arc length), its symmetry axis
        along ``e_z`` and a mirror plane through ``theta' = 0``.  Every circle ``r`` keeps its
        optimal length and every radial line its optimal length: the metric is the model's
        optimum exactly (up to the polygonal interpolation of ``gamma``), so the stretching is
        minimal, and the bending is the n-fold e-cone's.  ``(N, 3)``.
        """
        ec = self.econe(n)
        pts, axis = np.asarray(ec["points"]), np.asarray(ec["axis"])
        # rotation taking the axis to e_z and the first point (s = 0, on a mirror plane) to the x-z plane
        e3 = axis / np.linalg.norm(axis)
        p0 = pts[0] - (pts[0] @ e3) * e3
        e1 = p0 / np.linalg.norm(p0)
        Rot = np.array([e1, np.cross(e3, e1), e3])
        g = pts @ Rot.T
        x, y = np.broadcast_arrays(np.ravel(x), np.ravel(y))
        r = np.hypot(x, y)
        th = np.mod(self.azimuth(r, np.arctan2(y, x)), 2 * np.pi)
        u = th / (2 * np.pi) * len(g)  # arc-length index: the curve's length is 2 pi c_tt = the total angle
        i0 = np.floor(u).astype(int) % len(g)
        w = (u - np.floor(u))[:, None]
        gam = (1 - w) * g[i0] + w * g[(i0 + 1) % len(g)]
        gam /= np.linalg.norm(gam, axis=1)[:, None]
        return self.geodesic_radius(r)[:, None] * gam

    # -- curvatures and energies -----------------------------------------------------------------
    def curvatures(self, r: Any) -> dict:
        """``|H|``, ``K``, ``|a1hat|`` of the ideal cone at reference radius ``r``.

        Generators are straight; the transverse principal curvature is ``cot(beta)/R_g``; the
        conveyed director makes the angle ``chi`` with the generator, so
        ``a1hat = (cot(beta)/R_g) sin^2 chi`` (signs follow the normal; f3 is even in them).
        """
        Rg = self.geodesic_radius(r)
        if self.kind == "excess cone":
            raise ValueError("no axisymmetric ideal shape for an excess cone")
        cot = np.sqrt(max(1 - self.c_tt ** 2, 0.0)) / self.c_tt
        k2 = cot / Rg
        return {"H": k2 / 2, "K": 0 * Rg, "a1hat": k2 * np.sin(self.chi) ** 2}

    def bending_coefficient(self) -> float:
        """``k3 = f3/H^2`` on any developable state of this metric (``K = 0``, generators
        straight, ``n`` at the angle ``chi`` from them, uniform ``J``): ``f3 = k3 H^2``.

        Same for the circular cone and for every e-cone of the metric (``chi`` is intrinsic).
        """
        m = np.array([1.0, 0.0])
        C = C_optimal(m, self.s0, self.s, self.model)
        return float(bending_density_f3(C, m, 1.0, 0.0, 2 * np.sin(self.chi) ** 2,
                                        self.s0, self.s, self.model))

    @property
    def J(self) -> float:
        """Area stretch ``sqrt(det C)`` of the optimum: 1 or ``rho^(1/6)``."""
        return self.dilation ** 2

    def energy(self, h: float, a: float, b: float) -> dict:
        """Blended energy of the ideal cone on the annulus ``a < r < b`` (reference radii).

        * ``stretching = h f1_min pi (b^2 - a^2)``: the optimal metric everywhere, so this is
          also a **lower bound** on the stretching energy of any state of the annulus;
        * ``bending = h^3 k3 (1/J) (1/4) ln(b/a) int kappa_g^2``, with
          ``int kappa_g^2 = 2 pi cos^2 beta/sin beta`` (the circle of latitude ``beta`` on the
          unit sphere), i.e. ``h^3 int f3 dA`` of the exact ideal shape;
        * ``total``: the blended energy of an admissible state of the annulus with free edges,
          hence an **upper bound** on its minimum.  On a full disk the tip costs
          ``~ ln(b/core)``: the log-divergent bending must be cut off by a core ``~ h``, so
          there the number is an estimate, not a bound.
        """
        if self.kind == "excess cone":
            raise ValueError("use econe_small_excess / econe_elastica for an excess cone")
        st = h * float(min_stretching_density(self.s0, self.s, self.model)) * np.pi * (b * b - a * a)
        sb = self.c_tt
        kg2 = 2 * np.pi * (1 - sb * sb) / sb
        be = h ** 3 * self.bending_coefficient() * np.log(b / a) * kg2 / (4 * self.J)
        return {"stretching": st, "bending": be, "total": st + be,
                "note": "ideal cone on a < r < b: stretching = lower bound (any state), "
                        "total = upper bound (annulus with free edges)"}

    def gauss_bonnet(self, a: float, b: float) -> dict:
        """Curvature bookkeeping of the ideal cone for the annulus ``a < r < b``.

        ``int_{a<r<b} K dA = 0`` (``K = 0`` off the tip); the geodesic curvature of every circle
        integrates to ``total_angle = 2 pi c_tt``; the tip carries ``deficit`` (Gauss-Bonnet on
        the disk ``r < b``: ``int K + oint k_g = 2 pi``).  A computed sheet: ``int_{r<r1} K_h dA``
        (regularised core) or ``int_{a<r<r1} K_h dA + (2 pi - oint_{r=a} k_g)`` (hole) should equal
        ``deficit`` for ``r1`` in the measurement annulus, and ``int_{r1<r<r2} K_h dA`` should be 0.
        """
        return {"K_integral_annulus": 0.0, "kg_integral_circle": self.total_angle,
                "tip_curvature": self.deficit, "K_integral_disk": self.deficit, "a": a, "b": b}

    def summary(self) -> dict:
        """The defect's numbers (for reports and docs)."""
        d = {"model": self.model, "s0": self.s0, "s": self.s, "alpha_deg": self.alpha_deg,
             "lambda1": self.lambda1, "dilation": self.dilation, "c_rr": self.c_rr,
             "c_rt": self.c_rt, "c_tt": self.c_tt, "q": self.q, "kind": self.kind,
             "sin_half_angle": self.sin_half_angle, "half_angle_deg": float(np.degrees(self.half_angle)),
             "total_angle": self.total_angle, "deficit": self.deficit,
             "alpha_flat_deg": self.alpha_flat_deg, "chi_deg": float(np.degrees(self.chi)),
             "bending_coefficient_k3": self.bending_coefficient()}
        if self.kind == "excess cone":
            d["econe_n2_small_excess"] = econe_small_excess(-self.deficit, 2)
        return d


# ----------------------------------------------------------------------------------------------
# excess cones (e-cones)
# ----------------------------------------------------------------------------------------------
def econe_small_excess(excess: float, n: int) -> dict:
    r"""The n-fold e-cone at small excess angle ``eps`` (inextensible bending, leading order).

    A developable cone is ``R_g gamma(s)`` with ``gamma`` a closed curve on the unit sphere of
    length ``2 pi + eps``; its bending energy is ``(1/4) ln(b/a) int kappa_g^2 ds`` times the
    model's coefficient.  Near the equator, latitude ``z(phi)``: length
    ``2 pi + (1/2) int (z'^2 - z^2)``, ``kappa_g = z + z''``.  For ``z = A cos(n phi)``:
    ``eps = (pi/2)(n^2 - 1) A^2`` and ``int kappa_g^2 = pi (n^2 - 1)^2 A^2 = 2 eps (n^2 - 1)``
    (the Rayleigh quotient ``n^2 - 1`` over the Fourier modes: each symmetry class n >= 2 is
    minimised by the pure mode, and n = 2 is the ground state).

    Returns ``{"n", "amplitude"`` (the generators' latitude amplitude ``A``, radians),
    ``"kappa_g2"`` (``int kappa_g^2 ds``), ``"energy_ratio_to_n2"`` ``(n^2 - 1)/3}``.
    """
    if n < 2:
        raise ValueError("n >= 2")
    A = np.sqrt(2 * excess / (np.pi * (n * n - 1)))
    return {"n": n, "amplitude": float(A), "kappa_g2": float(2 * excess * (n * n - 1)),
            "energy_ratio_to_n2": (n * n - 1) / 3.0}


def _rotations(w: np.ndarray) -> np.ndarray:
    """Batched Rodrigues formula: ``exp([w]_x)`` for ``w`` of shape ``(N, 3)``."""
    th = np.linalg.norm(w, axis=1)
    k = w / th[:, None]
    Kx = np.zeros((len(w), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kx[:, 1, 0], Kx[:, 2, 0], Kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    return np.eye(3) + np.sin(th)[:, None, None] * Kx + (1 - np.cos(th))[:, None, None] * Kx @ Kx


def _frame_product(R: np.ndarray) -> np.ndarray:
    """``R[0] @ R[1] @ ... @ R[N-1]`` by pairwise (tree) reduction."""
    while len(R) > 1:
        if len(R) % 2:
            R = np.concatenate([R, np.eye(3)[None]])
        R = R[0::2] @ R[1::2]
    return R[0]


def _spherical_curve(kappa: np.ndarray, ds: float, points: bool = False) -> tuple:
    """Integrate ``gamma' = t, t' = -gamma + kappa (gamma x t)`` on a uniform grid (midpoint
    values ``kappa``, exact rotation per step).  Frame columns ``(gamma, t, gamma x t)``; in the
    body frame the angular velocity is ``(kappa, 0, 1)``.  Returns (points or None, final frame)."""
    w = np.stack([kappa, np.zeros_like(kappa), np.ones_like(kappa)], 1) * ds
    R = _rotations(w)
    if not points:
        return None, _frame_product(R)
    F = np.eye(3)
    pts = [F[:, 0].copy()]
    for Rk in R:
        F = F @ Rk
        pts.append(F[:, 0].copy())
    return np.array(pts), F


def econe_elastica(excess: float, n: int = 2, modes: int = 6, steps: int = 400) -> dict:
    """The n-fold e-cone of excess angle ``excess`` by direct minimisation (no small-angle
    approximation): closed curves on the unit sphere of length ``L = 2 pi + excess`` with
    n-fold dihedral symmetry, minimising ``int kappa_g^2 ds``.

    ``kappa_g(s) = sum_j c_j cos(2 pi j n s/L)`` (``j = 0..modes-1``, even about ``s = 0`` and
    ``s = L/(2n)``, so the curve has two mirror planes per period); closure is one equation, the
    angle ``pi/n`` between consecutive mirror planes (the map over one period is then the
    rotation by ``2 pi/n`` about their intersection).  Solved with SLSQP from the small-excess
    mode; ``steps`` (even) steps per period.

    Returns ``{"n", "kappa_g2", "amplitude"`` (max latitude of the generators about the plane
    perpendicular to the symmetry axis), ``"min_gap"`` (smallest distance on the sphere
    between points of the curve more than a quarter period apart: ~0 means self-contact),
    ``"coefficients", "axis"`` (the symmetry axis), ``"points"`` (the curve, uniform in arc length
    from ``s = 0``), ``"success"}``.
    """
    from scipy.optimize import minimize

    L = 2 * np.pi + excess
    P = L / n
    ds = P / steps
    sm = (np.arange(steps) + 0.5) * ds
    basis = np.cos(2 * np.pi * np.outer(np.arange(modes), sm) / P)
    weight = np.array([1.0] + [0.5] * (modes - 1)) * L

    def energy(c):
        return float(np.sum(weight * c * c))

    half = steps // 2
    cos_pn = np.cos(np.pi / n)

    def closure(c):
        # kappa is even about s = 0 and s = P/2: the curve is mirror-symmetric in the planes
        # normal to t(0) = e2 and to t(P/2); they meet along the symmetry axis at the angle
        # pi/n iff t(P/2).e2 = cos(pi/n) (non-degenerate, unlike trace(F) = 1 + 2cos(2pi/n) at n = 2)
        _, F = _spherical_curve((c @ basis)[:half], ds)
        return F[1, 1] - cos_pn

    A0 = np.sqrt(2 * excess / (np.pi * (n * n - 1)))
    c0 = np.zeros(modes)
    c0[1] = -A0 * (n * n - 1)
    res = minimize(energy, c0, constraints=[{"type": "eq", "fun": closure}], method="SLSQP",
                   options={"ftol": 1e-14, "maxiter": 500})
    c = res.x
    pts1, F = _spherical_curve(c @ basis, ds, points=True)
    # symmetry axis: the intersection of the mirror planes normal to t(0) = e2 and t(P/2)
    _, Fh = _spherical_curve((c @ basis)[:half], ds)
    w = np.cross(np.array([0.0, 1.0, 0.0]), Fh[:, 1])
    axis = w / np.linalg.norm(w)
    pts = [pts1[:-1]]
    R = np.eye(3)
    for _ in range(1, n):
        R = R @ F
        pts.append(pts1[:-1] @ R.T)
    pts = np.concatenate(pts)
    lat = np.arcsin(np.clip(pts @ axis, -1, 1))
    N = len(pts)
    idx = np.arange(N)
    far = np.abs((idx[:, None] - idx[None, :] + N // 2) % N - N // 2) > steps // 4
    dist = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    return {"n": n, "kappa_g2": energy(c), "amplitude": float(np.max(np.abs(lat - lat.mean()))),
            "min_gap": float(np.min(dist[far])), "coefficients": c, "axis": axis,
            "closure_residual": float(abs(closure(c))), "success": bool(res.success), "points": pts}


# ----------------------------------------------------------------------------------------------
# measurements on a computed mid-surface
# ----------------------------------------------------------------------------------------------
def fit_cone(points: np.ndarray, apex0: Optional[np.ndarray] = None) -> dict:
    """Least-squares circular cone through ``points`` (``(N, 3)``, e.g. mid-surface nodes in the
    measurement annulus).  Unknowns: apex, axis (unit), half-angle ``beta``; residual = signed
    distance ``rho cos beta - z sin beta`` with ``z`` along the axis, ``rho`` from it.

    Returns ``{"half_angle", "apex", "axis", "rms"}`` (the axis is oriented so that the points lie
    at ``z > 0``).  Start: apex at ``apex0`` (default: the point nearest the centroid's axis
    line), axis the normal of the best plane.
    """
    from scipy.optimize import least_squares

    P = np.asarray(points, float)
    cen = P.mean(0)
    _, _, Vt = np.linalg.svd(P - cen)
    ax0 = Vt[2]
    if apex0 is None:
        d = P - cen
        rad = np.linalg.norm(d - np.outer(d @ ax0, ax0), axis=1)
        apex0 = P[np.argmin(rad)]
    z0 = (P - apex0) @ ax0
    if z0.mean() < 0:
        ax0 = -ax0
        z0 = -z0
    rho0 = np.linalg.norm((P - apex0) - np.outer(z0, ax0), axis=1)
    beta0 = np.arctan2(rho0.mean(), max(z0.mean(), 1e-12))

    def unpack(p):
        th, ph = p[3], p[4]
        ax = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        return p[:3], ax, p[5]

    th0 = np.arccos(np.clip(ax0[2], -1, 1))
    ph0 = np.arctan2(ax0[1], ax0[0])

    def resid(p):
        apex, ax, beta = unpack(p)
        d = P - apex
        z = d @ ax
        rho = np.linalg.norm(d - np.outer(z, ax), axis=1)
        return rho * np.cos(beta) - z * np.sin(beta)

    sol = least_squares(resid, np.r_[apex0, th0, ph0, beta0], x_scale="jac", xtol=1e-14, ftol=1e-14)
    apex, ax, beta = unpack(sol.x)
    return {"half_angle": float(beta), "apex": apex, "axis": ax,
            "rms": float(np.sqrt(np.mean(sol.fun ** 2)))}


def fold_spectrum(theta: np.ndarray, height: np.ndarray, nmax: int = 8) -> dict:
    """Fourier amplitudes of ``height(theta)`` around a ring (e.g. the height of the mid-surface
    along the fitted axis on a reference circle): ``|c_n|``, ``n = 0..nmax``, least squares on
    scattered angles.  ``"n_folds"``: the dominant ``n >= 2`` (n = 1 is a rigid tilt)."""
    th = np.asarray(theta, float)
    z = np.asarray(height, float)
    cols = [np.ones_like(th)]
    for k in range(1, nmax + 1):
        cols += [np.cos(k * th), np.sin(k * th)]
    A = np.stack(cols, 1)
    c, *_ = np.linalg.lstsq(A, z, rcond=None)
    amp = np.r_[abs(c[0]), np.hypot(c[1::2], c[2::2])]
    return {"amplitudes": amp, "n_folds": int(2 + np.argmax(amp[2:]))}


def econe_measure(ref_xy: np.ndarray, def_xyz: np.ndarray, a: float, b: float, harmonics: int = 12,
                  nmax: int = 8) -> dict:
    """The generalised cone through a computed mid-surface, measured in the annulus ``a < r < b``
    (reference radii about the defect at the origin): its apex, its spherical curve and the folds.

    On every cone of a defect metric the geodesic distance from the tip is proportional to the
    reference radius (``R_g = dilation r/sqrt(c_tt)``), so the sheet is ``y = apex + r G(theta)``
    with ``G`` periodic.  ``apex`` and a Fourier series of ``G`` (``harmonics`` terms, fewer if the annulus has fewer than 6 vertices per
    term) are fitted to
    the vertices by linear least squares; ``gamma = G/|G|`` is the cone's curve on the unit sphere,
    its symmetry axis the normal of the plane through the centre that fits it best (an e-cone's curve
    oscillates about a great circle), and the latitude ``asin(gamma . axis)`` on a uniform angle grid
    gives the folds (:func:`fold_spectrum`) and their amplitude, to compare with
    :func:`econe_elastica` (``amplitude``: the largest latitude).

    Returns ``{"apex", "axis", "n_folds", "amplitudes"`` (Fourier amplitudes of the latitude, rad),
    ``"latitude_max"`` (the largest |latitude| about its mean, rad), ``"fit_rms"`` (rms distance of
    the vertices from the fitted cone: 0 on a generalised cone), ``"points"}``.
    """
    ref_xy, def_xyz = np.asarray(ref_xy, float), np.asarray(def_xyz, float)
    r = np.hypot(ref_xy[:, 0], ref_xy[:, 1])
    sel = (r > a) & (r < b)
    M = int(min(harmonics, sel.sum() // 6))  # at least 3 points per unknown of each coordinate's fit
    if M < 4:
        raise ValueError(f"only {int(sel.sum())} vertices in the annulus {a:g} < r < {b:g} (need 24)")

    def basis(th: np.ndarray) -> np.ndarray:
        k = np.arange(1, M + 1)
        return np.hstack([np.ones((len(th), 1)), np.cos(np.outer(th, k)), np.sin(np.outer(th, k))])

    th, rr, Y = np.arctan2(ref_xy[sel, 1], ref_xy[sel, 0]), r[sel], def_xyz[sel]
    B = basis(th) * rr[:, None]
    A = np.hstack([np.ones((len(th), 1)), B])  # the same design for each coordinate: apex_i + r G_i(theta)
    coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
    apex, cG = coef[0], coef[1:]
    fit_rms = float(np.sqrt(np.mean(np.sum((A @ coef - Y) ** 2, 1))))
    grid = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    G = basis(grid) @ cG
    g = G / np.linalg.norm(G, axis=1)[:, None]
    _, v = np.linalg.eigh(g.T @ g)
    axis = v[:, 0]
    lat = np.arcsin(np.clip(g @ axis, -1, 1))
    fs = fold_spectrum(grid, lat, nmax)
    return {"apex": apex, "axis": axis, "n_folds": fs["n_folds"], "amplitudes": fs["amplitudes"],
            "latitude_max": float(np.max(np.abs(lat - lat.mean()))), "fit_rms": fit_rms, "points": int(sel.sum())}


def gauss_bonnet_measure(ref_xy: np.ndarray, def_xyz: np.ndarray, a: float, b: float,
                         samples: int = 512) -> dict:
    r"""Curvature bookkeeping of a computed mid-surface in the reference annulus ``a < r < b``.

    Input: the mesh vertices (reference ``(N, 2)``, deformed ``(N, 3)``); the surface between them is
    the C¹ piecewise-cubic (Clough-Tocher) interpolant of the vertex positions on the reference
    Delaunay triangulation, the reference circles ``r = c`` are sampled at ``samples`` angles and
    differentiated spectrally (they are periodic).  Three measurements, independent in what they use:

    * ``K_integral_polyhedral``: ``∫_{a<r<b} K dA`` as the sum of the angle defects
      ``2π − Σ(angles)`` of the deformed vertex polyhedron at the vertices with ``a < r < b``
      (discrete Gauss-Bonnet: the polyhedron's curvature sits at its vertices);
    * ``kg_integral``: ``∮ k_g ds`` of the images of the circles ``r = a`` and ``r = b``,
      ``k_g ds = (dT/dθ)·(N × T) dθ`` with the unit tangent ``T`` and the surface normal ``N``
      (``∂_r y × ∂_θ y``), and from them ``deficit_kg = 2π − ∮ k_g ds`` per circle and
      ``K_integral_gauss_bonnet = ∮_{r=a} k_g − ∮_{r=b} k_g`` (Gauss-Bonnet on the annulus, both
      circles counter-clockwise);
    * ``deficit_length = 2π − (L_b − L_a)/d``: the lengths ``L`` of the two image circles and their
      distance ``d`` (mean over the outer circle of the distance to the inner one).  On any
      generalised cone (straight generators from the tip: cone, flat sheet, e-cone) the circle at
      distance ``ρ`` from the tip has length ``Θ ρ``, ``Θ`` the total angle, and the shortest
      distance between two of them is ``ρ_b − ρ_a`` along a generator: no fit and no apex needed.

    For an ideal cone all three K integrals are 0 and both deficits equal ``2π(1 − sin β)``.

    Returns:
        dict with the keys above, ``lengths`` ``[L_a, L_b]``, ``distance`` ``d``, ``vertices`` (the
        number in the annulus), ``samples``.
    """
    from scipy.interpolate import CloughTocher2DInterpolator
    from scipy.spatial import Delaunay

    # lexicographic order first: a mesh has cocircular vertices, whose Delaunay triangulation (and so the
    # interpolant) would otherwise depend on the input order, i.e. on the partition the rows came from
    order = np.lexsort((np.asarray(ref_xy, float)[:, 1], np.asarray(ref_xy, float)[:, 0]))
    ref = np.asarray(ref_xy, float)[order, :2]
    X = np.asarray(def_xyz, float)[order]
    tri = Delaunay(ref)
    T = tri.simplices
    P = X[T]  # (ntri, 3 corners, 3)
    sumang = np.zeros(len(ref))
    for i in range(3):
        u, v = P[:, (i + 1) % 3] - P[:, i], P[:, (i + 2) % 3] - P[:, i]
        np.add.at(sumang, T[:, i], np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), (u * v).sum(1)))
    r = np.hypot(ref[:, 0], ref[:, 1])
    inside = (r > a) & (r < b)
    f = CloughTocher2DInterpolator(tri, X)
    th = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    k = np.fft.fftfreq(samples, 1.0 / samples)[:, None]

    def curve(c: float) -> np.ndarray:
        return f(c * np.cos(th), c * np.sin(th))

    def dtheta(g: np.ndarray) -> np.ndarray:
        return np.real(np.fft.ifft(1j * k * np.fft.fft(g, axis=0), axis=0))

    def kg_integral(c: float, eps: float) -> float:
        g = curve(c)
        gp = dtheta(g)
        N = np.cross((curve(c + eps) - curve(c - eps)) / (2 * eps), gp)
        N /= np.linalg.norm(N, axis=1)[:, None]
        t = gp / np.linalg.norm(gp, axis=1)[:, None]
        return float((dtheta(t) * np.cross(N, t)).sum(1).mean() * 2 * np.pi)

    eps = 1e-3 * (b - a)
    ga, gb = curve(a), curve(b)
    if not (np.isfinite(ga).all() and np.isfinite(gb).all()):
        raise ValueError("a measurement circle leaves the triangulated vertices")
    La = float(np.linalg.norm(np.roll(ga, -1, 0) - ga, axis=1).sum())
    Lb = float(np.linalg.norm(np.roll(gb, -1, 0) - gb, axis=1).sum())
    d = float(np.mean([np.linalg.norm(ga - p, axis=1).min() for p in gb]))
    ka, kb = kg_integral(a, eps), kg_integral(b, eps)
    return {"K_integral_polyhedral": float((2 * np.pi - sumang[inside]).sum()),
            "kg_integral": [ka, kb], "deficit_kg": [2 * np.pi - ka, 2 * np.pi - kb],
            "K_integral_gauss_bonnet": ka - kb,
            "lengths": [La, Lb], "distance": d, "deficit_length": 2 * np.pi - (Lb - La) / d,
            "vertices": int(inside.sum()), "samples": samples}
