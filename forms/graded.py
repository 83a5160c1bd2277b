r"""Graded strips: patterned activation whose free-thickness optimal metric is flat, with ∇J ≠ 0.

A rectangle ``[0, L] x [0, W]`` with a uniform director and an activation that varies along x only.
The free-thickness optimum ``C_free = rho^(2/3) m(x)m + rho^(-1/3) mp(x)mp`` (``rho = (1+s)/(1+s0)``)
then gives the metric ``A(x) dx^2 + B(x) dy^2``, which is flat iff ``d sqrt(B)/du`` is constant along
the arc length ``du = sqrt(A) dx`` (its Gaussian curvature is ``-(sqrt B)_uu/sqrt B``). Two families:

* ``"across"`` (``m = e_y``, the director across the gradient): ``A = rho^(-1/3)``, ``B = rho^(2/3)``,
  flat iff ``rho = (1 + b x)^2``;
* ``"along"`` (``m = e_x``, the director along the gradient): ``A = rho^(2/3)``, ``B = rho^(-1/3)``,
  flat iff ``rho = (1 + b x)^(-2)``.

Both metrics are polar, ``dR^2 + (c R)^2 dy^2``: the stretching-optimal state is the planar map
``(R cos(c y), R sin(c y), 0)`` — an annular sector — with zero curvature, so the whole O(h^3)
energy of the flat optimum is the ``grad J`` part of ``f3`` (``J = rho^(1/6)``, ``g = grad J``):

* free-thickness model (fibre-normal ansatz): ``f3 = (2/3) J^-4 [|g|^2 + (g.m)^2 (s0 - s(1 + 1/rho))/(s + 1)]``
  (the general formula of ``forms.energies.bending_density_f3`` at ``C = C_free``, H = K = 0);
* relaxed model (the fibre tilt minimised out): ``f3 = 0`` — its ``grad J`` part vanishes identically at
  ``C = C_free``, for any g and any director (docs/theory.md).

So the 3D slab's energy ``E(h) = h F1 + h^3 F3 + ...`` separates the two: ``F3`` is the free model's
``∫ f3 dA > 0`` or the relaxed model's 0 (``F1 = ∫ 6 rho^(-1/3) dA``, the pointwise minimum of the
3D energy, a strict lower bound of the slab's energy). Checks: tests/test_graded.py.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .energies import FREE_THICKNESS, FREE_THICKNESS_RELAXED, C_free, bending_density_f3, min_stretching_density

KINDS = ("across", "along")


@dataclasses.dataclass(frozen=True)
class GradedStrip:
    """The graded strip of one family (see the module docstring).

    Attributes:
        kind: ``"across"`` (director e_y) or ``"along"`` (director e_x).
        s0: order parameter at cross-linking.
        b: grading rate (``rho = (1 + b x)^(+-2)``, ``1 + b x > 0`` on the strip).
        length, width: the rectangle ``[0, L] x [0, W]``.
    """

    kind: str = "across"
    s0: float = -0.5
    b: float = 1.0
    length: float = 1.0
    width: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not (self.length > 0 and self.width > 0 and 1 + self.b * self.length > 0):
            raise ValueError("need L > 0, W > 0 and 1 + b x > 0 on [0, L]")

    # ------------------------------------------------------------------ the pattern
    @property
    def power(self) -> int:
        return 2 if self.kind == "across" else -2

    @property
    def angle_deg(self) -> float:
        """The director's angle from e_x (the scene's ``director.angle_deg``)."""
        return 90.0 if self.kind == "across" else 0.0

    def rho(self, x):
        return (1 + self.b * np.asarray(x, dtype=float)) ** self.power

    def s(self, x):
        """The activation s(x) = (1 + s0) rho(x) − 1."""
        return (1 + self.s0) * self.rho(x) - 1

    def s_expression(self) -> str:
        """s(x) in the scenes' expression syntax."""
        return f"{1 + self.s0!r}*(1 + {self.b!r}*x)**({self.power}) - 1"

    def J(self, x):
        """Thickness ratio of the free-thickness optimum, ``rho^(1/6)``."""
        return self.rho(x) ** (1 / 6)

    def dJ(self, x):
        return self.power / 6 * self.b * (1 + self.b * np.asarray(x, dtype=float)) ** (self.power / 6 - 1)

    def director(self) -> np.ndarray:
        a = math.radians(self.angle_deg)
        return np.array([math.cos(a), math.sin(a)])

    # ------------------------------------------------------------------ the flat optimum
    def planar_map(self, x, y) -> np.ndarray:
        """The stretching-optimal planar map ``(R cos(c y), R sin(c y), 0)`` (an annular sector)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        t = 1 + self.b * x
        if self.kind == "across":  # u = (3/(2b)) t^(2/3), sqrt(B) = t^(2/3) = (2b/3) u
            R, c = 1.5 / self.b * t ** (2 / 3), 2 * self.b / 3
        else:  # u = (3/b) t^(1/3), sqrt(B) = t^(1/3) = (b/3) u
            R, c = 3 / self.b * t ** (1 / 3), self.b / 3
        return np.stack([R * np.cos(c * y), R * np.sin(c * y), 0 * R], axis=-1)

    def _quadrature(self, n: int = 400):
        xg, wg = np.polynomial.legendre.leggauss(n)
        return 0.5 * self.length * (xg + 1), 0.5 * self.length * wg * self.width

    def area(self) -> float:
        return self.length * self.width

    def F1(self) -> float:
        """``∫ f1_min dA = ∫ 6 rho^(-1/3) dA`` (free thickness; the 3D slab's lower bound is h·F1)."""
        x, w = self._quadrature()
        return float(np.sum(w * min_stretching_density(self.s0, self.s(x), FREE_THICKNESS)))

    def F3(self, model: str = FREE_THICKNESS) -> float:
        """``∫ f3 dA`` of the flat optimum for a free-thickness model (``forms.energies.bending_density_f3``)."""
        x, w = self._quadrature()
        s = self.s(x)
        m = np.broadcast_to(self.director(), (len(x), 2))
        C = C_free(m, self.s0, s)
        g = np.stack([self.dJ(x), 0 * x], axis=-1)
        z = 0 * x
        return float(np.sum(w * bending_density_f3(C, m, z, z, z, self.s0, s, model=model, gradJ=g)))

    def predictions(self) -> dict:
        """F1, the F3 of both free-thickness models and the energy coefficients per area."""
        A = self.area()
        F3 = {"2d-blended-free": self.F3(FREE_THICKNESS), "2d-blended-free-relaxed": self.F3(FREE_THICKNESS_RELAXED)}
        return {"F1": self.F1(), "area": A, "F3": F3,
                "c3_per_area": {k: v / A for k, v in F3.items()},
                "rho_range": [float(self.rho(0.0)), float(self.rho(self.length))],
                "s_range": [float(self.s(0.0)), float(self.s(self.length))],
                "J_range": [float(self.J(0.0)), float(self.J(self.length))]}


#: the built-in scenes of these strips (solver/scenes/graded-strip*.toml hold the same values; tests/test_graded.py checks it)
SCENES = {"graded-strip": GradedStrip("across", s0=-0.5, b=1.0), "graded-strip-along": GradedStrip("along", s0=1.0, b=1.0)}
