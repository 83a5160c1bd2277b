"""Imprinted director fields (planar unit 2-vectors, numpy; batched over the leading axes)."""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["uniform_director", "ribbon_omega", "ribbon_director", "director_from_angle", "perp"]


def director_from_angle(angle: Any) -> np.ndarray:
    """``m = (cos angle, sin angle)`` with shape ``angle.shape + (2,)``."""
    angle = np.asarray(angle, dtype=float)
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def uniform_director(angle: float = 0.0) -> np.ndarray:
    """A uniform director ``(cos angle, sin angle)`` (shape ``(2,)``)."""
    return director_from_angle(float(angle))


def perp(m: Any) -> np.ndarray:
    """``m_perp = e3 x m = (-m_y, m_x)``."""
    m = np.asarray(m)
    return np.stack([-m[..., 1], m[..., 0]], axis=-1)


def ribbon_omega(y: Any) -> np.ndarray:
    """Director angle of the sphere ribbon, eq. solution: ``omega = arccos(1 - 2 y^2)/2``.

    For ``0 <= y <= 1`` this is ``arcsin y`` (``cos 2 omega = 1 - 2 y^2``); it solves eq.
    differential_equation ``omega'' sin(2 omega)/2 + omega'^2 cos(2 omega) = 1`` with
    ``omega(0) = 0``, ``omega(1) = pi/2``.  The argument is clipped to [-1, 1] against round-off.
    """
    y = np.asarray(y, dtype=float)
    return 0.5 * np.arccos(np.clip(1.0 - 2.0 * y ** 2, -1.0, 1.0))


def ribbon_director(y: Any) -> np.ndarray:
    """``m(y) = (cos omega, sin omega) = (sqrt(1 - y^2), y)`` on ``0 <= y <= 1``.

    Evaluated without trigonometry so that it is exact at ``y = 1`` (``m = e_y``):
    ``sin omega = y``, ``cos omega = sqrt(max(1 - y^2, 0))``.
    """
    y = np.asarray(y, dtype=float)
    return np.stack([np.sqrt(np.maximum(1.0 - y ** 2, 0.0)), y], axis=-1)
