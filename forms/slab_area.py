r"""The area-preserving mid-surface constraint of a 3D slab (pure UFL).

The paper's reduced theory assumes an area-preserving mid-surface, det C = 1 with
C = (∂_α f · ∂_β f) the metric of f(·, 0) (eq. det_C=1). A 3D slab built on ``forms.slab`` does not
impose it (it converges to the free-thickness model, ``docs/validation.md``). These helpers give
the constraint for a slab on the scaled mesh (ζ = x₃/h): the first two columns of
F = I + ∇u·diag(1, 1, 1/h) are ∂₁f, ∂₂f and do not involve h, and on a horizontal facet
(ζ = const) they are *tangential* derivatives, hence single-valued for a continuous u; on the
interior facets at ζ = 0 (tag ``mid`` of ``meshes.slab_3d`` with an even number of layers) they are
taken as the average of the two sides (equal up to round-off).
"""
from __future__ import annotations

from typing import Any

import ufl

__all__ = ["midsurface_tangents", "midsurface_metric", "midsurface_area_defect", "midsurface_area_stretch"]


def midsurface_tangents(u: Any, restricted: bool = True) -> tuple[Any, Any]:
    """(∂₁f, ∂₂f) = (e₁ + ∂₁u, e₂ + ∂₂u); ``restricted``: averaged over the two sides of an interior facet."""
    G = ufl.grad(u)
    if restricted:
        G = ufl.avg(G)
    a1 = ufl.as_vector([1.0 + G[0, 0], G[1, 0], G[2, 0]])
    a2 = ufl.as_vector([G[0, 1], 1.0 + G[1, 1], G[2, 1]])
    return a1, a2


def midsurface_metric(u: Any, restricted: bool = True) -> Any:
    """C_mid = (∂_α f · ∂_β f), the 2×2 metric of the deformed surface ζ = const."""
    a1, a2 = midsurface_tangents(u, restricted)
    return ufl.as_matrix([[ufl.inner(a1, a1), ufl.inner(a1, a2)], [ufl.inner(a2, a1), ufl.inner(a2, a2)]])


def midsurface_area_defect(u: Any, restricted: bool = True) -> Any:
    """g = det C_mid − 1 (= |∂₁f × ∂₂f|² − 1, Lagrange's identity), the constrained quantity."""
    return ufl.det(midsurface_metric(u, restricted)) - 1.0


def midsurface_area_stretch(u: Any, restricted: bool = True) -> Any:
    """J_mid = √det C_mid = |∂₁f × ∂₂f| (local area ratio of the mid-surface)."""
    a1, a2 = midsurface_tangents(u, restricted)
    c = ufl.cross(a1, a2)
    return ufl.sqrt(ufl.inner(c, c))
