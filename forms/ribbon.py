r"""The analytic sphere ribbon of Sec. VI (Example) in closed form.

Reference ribbon ``S = [0, ell] x [0, 1]`` (lengths in units of the width), imprinted director
``m(y) = (cos omega, sin omega) = (sqrt(1 - y^2), y)`` (eq. solution), actuation ``s > s0``.
The stretching minimiser ``C0 = lambda1^2 m(x)m + lambda1^-2 mp(x)mp`` is realised by a zone of
the sphere of radius ``R = lambda1/|d11|`` centred at ``c = (0, 0, -R)``, clamped at the origin
as in eq. cond (``n = e_x``, ``n_perp = e_y``, ``nu = e_z``):

.. math::

    y(x, y) = c + R\,(\cos\psi\,\sin\alpha,\ \sin\psi,\ \cos\psi\,\cos\alpha),\qquad
    \sin\psi = \sigma y,\quad \sigma = \sqrt{1-\lambda_1^{-4}},\qquad
    \alpha = k x + \beta(y),\quad k = |d_{11}|,

.. math::

    \beta(y) = k\Big[1 - w - q\Big(\arctan\frac1q - \arctan\frac wq\Big)\Big],\qquad
    w = \sqrt{1-y^2},\quad q = (\lambda_1^4-1)^{-1/2}.

Rows ``y = const`` go to parallels about the ``e_y`` axis (their height ``R sigma y`` is linear
in ``y``), the bottom edge to the great circle in the (x, z) plane, the top edge to the parallel
of radius ``r = R/lambda1^2`` at latitude ``theta = arccos(1/lambda1^2)``; ``beta`` comes from
the off-diagonal part of the metric (``beta' = k C_xy/C_xx``), so the top edge is rotated by
``beta(1)`` about ``e_y`` relative to the bottom one.  Derivation: docs/theory.md; checks:
tests/test_theory_ribbon.py.

The free-thickness variant is the same surface dilated by ``rho^(1/12)`` (its metric is
``rho^(1/6) C0``, the free-thickness optimum); ``d11``, ``d22`` and hence ``ell`` are unchanged.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .energies import (AREA_PRESERVING, MODELS, C_optimal, bending_density_f3,
                       lambda1 as _lambda1, rho as _rho, stretching_density_f1)

__all__ = ["SphereRibbon"]


def _sqrt_1my2(y):
    """``sqrt(1 - y^2)``: guarded against round-off for real input, analytic for complex input."""
    if np.iscomplexobj(y):
        return np.sqrt(1 - y ** 2)
    return np.sqrt(np.maximum(1 - y ** 2, 0.0))


class SphereRibbon:
    """Closed-form lifting of the decorated ribbon onto a sphere zone.

    Args:
        s0, s: order parameters, ``-1 < s0 < s`` (so that ``lambda1 > 1`` and ``K > 0``).
        model: ``"area-preserving"`` (the paper's) or ``"free-thickness"``.

    Attributes:
        lambda1: principal stretch (eq. lambda_1_2).
        d11, d22: curvature connectors (eq. d_11_d_22_choices), both negative.
        ell: ribbon length ``2 pi/|d11|`` (eq. ell_expression).
        R: sphere radius (``lambda1/|d11|`` times the dilation, eq. R).
        r: radius of the top edge ``R/lambda1^2`` (eq. r, with ``|d11|``).
        theta: meridian amplitude ``arccos(1/lambda1^2)``.
        dilation: 1 (area-preserving) or ``rho^(1/12)`` (free-thickness).
        sphere_center: ``(0, 0, -R)``.
    """

    def __init__(self, s0: float = 0.5, s: float = 1.0, model: str = AREA_PRESERVING):
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}")
        if not (-1 < s0 < s):
            raise ValueError("the sphere ribbon needs -1 < s0 < s")
        self.s0, self.s, self.model = float(s0), float(s), model
        self.lambda1 = float(_lambda1(s0, s))
        self.rho = float(_rho(s0, s))
        self.dilation = 1.0 if model == AREA_PRESERVING else self.rho ** (1.0 / 12.0)
        self.d11 = -np.sqrt((s - s0) / (1 + s0))
        self.d22 = -np.sqrt((s - s0) / (1 + s))
        self.k = abs(self.d11)
        self.ell = 2 * np.pi / self.k
        self.R = self.dilation * self.lambda1 / self.k
        self.r = self.R / self.lambda1 ** 2
        self.theta = float(np.arccos(1 / self.lambda1 ** 2))
        self.sigma = np.sqrt(1 - self.lambda1 ** -4)
        self.q = 1 / np.sqrt(self.lambda1 ** 4 - 1)
        self.sphere_center = np.array([0.0, 0.0, -self.R])
        self.H = 1 / self.R
        self.K = 1 / self.R ** 2
        self.a1hat = 1 / self.R
        self.kappa = 1.0  # eq. kappa with K rescaled to the width (eq. constraint_K)

    # -- director and connector --------------------------------------------------------------
    @staticmethod
    def director(y: Any) -> np.ndarray:
        """``m(y) = (sqrt(1 - y^2), y)`` (:func:`forms.directors.ribbon_director`)."""
        from .directors import ribbon_director

        return ribbon_director(y)

    @staticmethod
    def c1(y: Any) -> Any:
        """``c . m = omega' sin omega = y/sqrt(1 - y^2)`` (eq. solution_c_1_c_2 prints sin y)."""
        y = np.asarray(y)
        return y / _sqrt_1my2(y)

    @staticmethod
    def c2(y: Any) -> Any:
        """``c . m_perp = omega' cos omega = 1``."""
        return np.ones_like(np.asarray(y, dtype=float))

    # -- closed form --------------------------------------------------------------------------
    def beta(self, y: Any) -> Any:
        """Azimuthal shift of the row ``y`` (``beta(0) = 0``)."""
        w = _sqrt_1my2(np.asarray(y))
        q = self.q
        return self.k * ((1 - w) - q * (np.arctan(1 / q) - np.arctan(w / q)))

    def beta_prime(self, y: Any) -> Any:
        """``beta'(y) = k C_xy/C_xx = k D y w/(B + D w^2)``, ``B = lambda1^-2``, ``D = lambda1^2 - B``."""
        y = np.asarray(y)
        w = _sqrt_1my2(y)
        B = self.lambda1 ** -2
        D = self.lambda1 ** 2 - B
        return self.k * D * y * w / (B + D * w ** 2)

    def _angles(self, x, y):
        x = np.asarray(x)
        y = np.asarray(y)
        sp = self.sigma * y
        cp = np.sqrt(1 - sp ** 2)
        alpha = self.k * x + self.beta(y)
        return sp, cp, alpha

    def shape(self, x: Any, y: Any) -> np.ndarray:
        """Deformed position ``y(x, y)``, shape ``(N, 3)`` for flattened inputs (complex allowed)."""
        x, y = np.broadcast_arrays(np.ravel(x), np.ravel(y))
        sp, cp, al = self._angles(x, y)
        return self.sphere_center + self.R * np.stack([cp * np.sin(al), sp, cp * np.cos(al)], axis=-1)

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        """Analytic ``grad y``, shape ``(N, 3, 2)`` (columns d/dx, d/dy)."""
        x, y = np.broadcast_arrays(np.ravel(x), np.ravel(y))
        sp, cp, al = self._angles(x, y)
        tx = np.stack([np.cos(al), 0 * al, -np.sin(al)], axis=-1)  # d/d alpha of the unit vector / cos psi
        dpsi = self.sigma / cp
        dx = self.R * self.k * cp[:, None] * tx
        dy = self.R * (dpsi[:, None] * np.stack([-sp * np.sin(al), cp, -sp * np.cos(al)], axis=-1)
                       + (cp * self.beta_prime(y))[:, None] * tx)
        return np.stack([dx, dy], axis=-1)

    def C(self, x: Any, y: Any) -> np.ndarray:
        """Metric of the closed-form shape, ``(grad y)^T grad y`` from :meth:`gradient`, ``(N, 2, 2)``.

        Equals the model's optimum (``C0`` or ``rho^(1/6) C0``) of ``m(y)``: see :meth:`C_target`.
        """
        G = self.gradient(x, y)
        return np.swapaxes(G, -1, -2) @ G

    def C_target(self, y: Any) -> np.ndarray:
        """The model's optimal stretching tensor for ``m(y)`` (``(N, 2, 2)``)."""
        return C_optimal(self.director(np.ravel(y)), self.s0, self.s, self.model)

    def normal(self, x: Any, y: Any) -> np.ndarray:
        """Outer unit normal ``(y - c)/R``, ``(N, 3)``."""
        return (self.shape(x, y) - self.sphere_center) / self.R

    def frame(self, x: Any, y: Any) -> tuple:
        """``(n, n_perp, nu)``, each ``(N, 3)``: ``n = (grad y) m/|.|``, ``n_perp = nu x n``."""
        x, y = np.broadcast_arrays(np.ravel(x), np.ravel(y))
        G = self.gradient(x, y)
        a = np.einsum("nij,nj->ni", G, self.director(y))
        n = a / np.linalg.norm(a, axis=-1)[:, None]
        nu = self.normal(x, y)
        return n, np.cross(nu, n), nu

    # -- energies ------------------------------------------------------------------------------
    def densities(self) -> dict:
        """``f1``, ``f3`` of the model on the zone (uniform: ``H = a1hat = 1/R``, ``K = 1/R^2``)."""
        m = self.director(0.3)
        C = self.C_target(0.3)[0]
        f1 = float(stretching_density_f1(C, m, self.s0, self.s, self.model))
        f3 = float(bending_density_f3(C, m, self.H, self.K, self.a1hat, self.s0, self.s, self.model))
        return {"f1": f1, "f3": f3}

    def zone_multiplier(self, h: float) -> float:
        """The multiplier of det C = 1 on the analytic zone (the paper's model), to leading order in h.

        C₀ minimises f₁ on det C = 1, so the only direction the multiplier must balance is the
        dilation C₀ → tC₀: stationarity of ``h f₁(tC₀) + λ (det(tC₀) − 1)`` at t = 1 gives
        ``λ₀ = −(h/2) d/dt f₁(tC₀)|₁`` (det(tC₀) = t²). Uniform over S (f₁ on the zone is); the
        derivative by a central difference (step 1e-6: error ~1e-12 relative).
        """
        m = self.director(0.3)
        C = self.C_target(0.3)[0]
        eps = 1e-6
        # the derivative off the constraint: of the extension the 2D sheet minimises (bounded)
        f = lambda t: float(stretching_density_f1(t * C, m, self.s0, self.s, self.model, bounded=True))  # noqa: E731
        return -0.5 * h * (f(1 + eps) - f(1 - eps)) / (2 * eps)

    def energy(self, h: float) -> dict:
        """Exact blended energy of the analytic shape over ``S = [0, ell] x [0, 1]``.

        Returns ``{"stretching": h f1 ell, "bending": h^3 f3 ell, "total", "area", "f1", "f3"}``
        in the spec's scaling (the constant ``2h`` per unit area is included in ``stretching``).
        """
        d = self.densities()
        area = self.ell * 1.0
        st = h * d["f1"] * area
        be = h ** 3 * d["f3"] * area
        return {"stretching": st, "bending": be, "total": st + be, "area": area, **d}

    def summary(self) -> dict:
        """The ribbon's numbers (for reports and docs)."""
        return {"model": self.model, "s0": self.s0, "s": self.s, "lambda1": self.lambda1,
                "d11": self.d11, "d22": self.d22, "ell": self.ell, "R": self.R, "r": self.r,
                "theta": self.theta, "dilation": self.dilation, "beta1": float(self.beta(1.0)),
                **self.densities()}
