r"""Energy densities of nematic polymer networks, written once for UFL, numpy and sympy.

All densities are in the paper's scaling: the free energy divided by :math:`\tfrac12\mu a_0/a`
(Ozenda, Sonnet & Virga, "A blend of stretching and bending in nematic polymer networks").
Equation labels below are the paper's ``\label``\ s; ``docs/theory.md`` lists the errata.

Two 2D models are provided (argument ``model``):

``"area-preserving"``
    the paper's model: the mid-surface is inextensible in area, ``det C = 1`` (eq. det_C=1),
    f1 of eq. f_s and f3 of eq. f_b.  The formulas are the paper's, which *use* ``det C = 1``;
    off the constraint they are not a 3D energy (the constraint must be enforced exactly).
``"free-thickness"``
    the generalisation in which the mid-surface may change its area, ``J = sqrt(det C)``; the
    incompressible slab then changes its thickness (``phi'(x, 0) = 1/J``).  f1 is twice the 3D
    density on ``C3 = diag(C, 1/det C)``; f3 is the J-generalised eq. f_b plus a term in
    ``grad J``.  Both reduce to the paper's at ``J = 1``.  Its f1 is the 3D slab's; its f3 is the
    slab's *within the fibre-normal ansatz* ``f = y + phi nu`` -- exact where ``grad J = 0`` (e.g.
    on the stretching optimum, the sphere ribbon), an upper bound otherwise.
``"free-thickness-relaxed"``
    the free-thickness model with the material fibres free to tilt: ``f = y + phi nu`` plus a
    tangential ``x3**2 (grad y) w / 2`` minimised over ``w`` (``forms.symbolic``,
    tests/test_theory_tilt.py).  The optimal tilt ``w = C^{-1} grad J / J**3`` removes the
    transverse shear ``d_3 f . d_alpha f`` at O(x3) and lowers f3 by
    :func:`fibre_tilt_correction_f3` (< 0 iff ``grad J != 0``); f1 is unchanged.  This is the
    O(h^3) energy of the 3D slab with a given mid-surface (all through-thickness fields relaxed).

Conventions: ``C`` is the 2x2 right Cauchy-Green tensor of the mid-surface deformation ``y``
(in reference coordinates), ``m`` the (unit, planar) imprinted director as a 2-vector,
``H = tr(grad_s nu)/2`` and ``K = det(grad_s nu)`` the mean and Gaussian curvatures of the
deformed surface with the normal ``nu = y_,1 x y_,2 / |.|``, ``a1hat = n . (grad_s nu) n`` with
``n = (grad y) m / |(grad y) m|`` (eq. a_1_hat).
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from .backend import ops_for

AREA_PRESERVING = "area-preserving"
FREE_THICKNESS = "free-thickness"
FREE_THICKNESS_RELAXED = "free-thickness-relaxed"
MODELS = (AREA_PRESERVING, FREE_THICKNESS, FREE_THICKNESS_RELAXED)

__all__ = [
    "AREA_PRESERVING", "FREE_THICKNESS", "FREE_THICKNESS_RELAXED", "MODELS",
    "lambda1", "rho", "free_thickness_stretches", "C0", "C_free", "C_optimal",
    "bulk_energy_density", "trace_formula", "step_length_inverse",
    "stretching_density_f1", "bending_density_f3", "blended_energy_density",
    "curvature_invariants", "kl_profile", "min_stretching_density",
    "optimal_fibre_tilt", "fibre_tilt_correction_f3",
]


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")


# ----------------------------------------------------------------------------------------------
# parameters and optimal stretching tensors
# ----------------------------------------------------------------------------------------------
def rho(s0: Any, s: Any) -> Any:
    """Actuation ratio ``rho = (1 + s)/(1 + s0)`` (``lambda1**4``, eq. lambda_1_2)."""
    return (1 + s) / (1 + s0)


def lambda1(s0: Any, s: Any) -> Any:
    """Principal stretch along ``m`` of the area-preserving optimum, eq. lambda_1_2.

    ``lambda1 = ((s + 1)/(s0 + 1))**(1/4)``; ``lambda2 = 1/lambda1``.
    """
    if _is_symbolic(s0, s):
        import sympy as sp

        return rho(s0, s) ** sp.Rational(1, 4)
    return rho(s0, s) ** 0.25


def free_thickness_stretches(s0: Any, s: Any) -> tuple:
    """Principal stretches of the free-thickness optimum (the 3D spontaneous deformation).

    Returns ``(rho**(1/3), rho**(-1/6), rho**(-1/6))``: along ``m``, along ``m_perp`` and across
    the thickness.  Then ``C_free = rho**(2/3) m(x)m + rho**(-1/3) mp(x)mp = rho**(1/6) C0`` and
    ``det C_free = rho**(1/3)`` (derived in tests/test_theory_symbolic.py).
    """
    r = rho(s0, s)
    if _is_symbolic(s0, s):
        import sympy as sp

        return r ** sp.Rational(1, 3), r ** sp.Rational(-1, 6), r ** sp.Rational(-1, 6)
    return r ** (1.0 / 3.0), r ** (-1.0 / 6.0), r ** (-1.0 / 6.0)


def _is_symbolic(*xs: Any) -> bool:
    return any(type(x).__module__.split(".")[0] == "sympy" for x in xs)


def _per_point(v: Any, ops) -> Any:
    """A per-point numpy scalar (shape (n,)) made to scale (n, 2, 2) tensors; anything else unchanged."""
    if ops.name == "numpy" and np.ndim(v) > 0:
        return np.asarray(v)[..., None, None]
    return v


def C0(m: Any, s0: Any, s: Any) -> Any:
    """Minimiser of the stretching energy under ``det C = 1``, eq. C_stationary.

    ``C0 = lambda1**2 m(x)m + lambda1**-2 m_perp(x)m_perp`` with ``m`` a 2-vector
    (``(..., 2)`` arrays are batched).
    """
    ops = ops_for(m, s0, s)
    l2 = _per_point(lambda1(s0, s) ** 2, ops)
    mp = ops.perp(m)
    return l2 * ops.outer(m, m) + ops.outer(mp, mp) / l2


def C_free(m: Any, s0: Any, s: Any) -> Any:
    """Minimiser of the free-thickness stretching energy: ``rho**(2/3) m(x)m + rho**(-1/3) mp(x)mp``."""
    ops = ops_for(m, s0, s)
    lm, lp, _ = free_thickness_stretches(s0, s)
    mp = ops.perp(m)
    return _per_point(lm ** 2, ops) * ops.outer(m, m) + _per_point(lp ** 2, ops) * ops.outer(mp, mp)


def C_optimal(m: Any, s0: Any, s: Any, model: str = AREA_PRESERVING) -> Any:
    """``C0`` or ``C_free`` according to ``model``."""
    _check_model(model)
    return C0(m, s0, s) if model == AREA_PRESERVING else C_free(m, s0, s)


def min_stretching_density(s0: Any, s: Any, model: str = AREA_PRESERVING) -> Any:
    """Minimum of f1 over C: ``2 + 4/lambda1**2`` (area-preserving), ``6 rho**(-1/3)`` (free)."""
    _check_model(model)
    if model == AREA_PRESERVING:
        return 2 + 4 / lambda1(s0, s) ** 2
    return 6 * free_thickness_stretches(s0, s)[2] ** 2


# ----------------------------------------------------------------------------------------------
# 3D
# ----------------------------------------------------------------------------------------------
def bulk_energy_density(Cf: Any, m: Any, s0: Any, s: Any) -> Any:
    r"""Neo-classical energy density of a nematic polymer network, eq. bulk_energy_density.

    .. math:: F(C_f) = \operatorname{tr} C_f + \frac{s_0}{s+1}\, m\cdot C_f m
              - \frac{s}{s+1}\frac{m\cdot C_f^2 m}{m\cdot C_f m},

    scaled by ``mu a0/(2a)`` (eq. F_definition); the director is locked, ``n = Fm/|Fm|``
    (eq. n), and ``det F = 1`` is *not* used (it is a constraint of the 3D problem).

    Args:
        Cf: 3x3 right Cauchy-Green tensor (UFL, numpy ``(..., 3, 3)`` or sympy); a 2x2 tensor
            gives the same formula in 2D (used by eq. pre_f_s).
        m: imprinted director, a 3-vector or a planar 2-vector (padded with a zero for 3x3 Cf).
        s0, s: nematic order parameters at cross-linking and now.
    """
    ops = ops_for(Cf, m, s0, s)
    m3 = ops.pad3(m) if ops.mdim(Cf) == 3 else m
    Cm = ops.dot(Cf, m3)
    mCm = ops.inner(m3, Cm)
    return ops.tr(Cf) + s0 / (s + 1) * mCm - s / (s + 1) * ops.inner(Cm, Cm) / mCm


def step_length_inverse(n: Any, s: Any, a: float = 1.0) -> Any:
    """Inverse of ``L_n = a (I + s n(x)n)`` (eq. L_n): ``(I - s/(1+s) n(x)n)/a`` (numpy).

    Eq. L_n_inverse of the paper prints ``m(x)n`` in place of ``n(x)n`` (erratum).
    """
    ops = ops_for(n, s)
    return (ops.identity(3) - s / (1 + s) * ops.outer(n, n)) / a


def trace_formula(F: Any, m: Any, s0: Any, s: Any, a0: float = 1.0, a: float = 1.0) -> Any:
    r"""``tr(F^T L_n^{-1} F L_m) * a/a0`` straight from the definitions (eqs. L_m, L_n, n,
    energy_density), with ``n = Fm/|Fm|``; numpy, batched ``(..., 3, 3)``.

    Equals :func:`bulk_energy_density` of ``C_f = F^T F`` for every F (checked in the tests);
    the factor ``a/a0`` removes the scaling of eq. F_definition.
    """
    import numpy as np

    F = np.asarray(F)
    m3 = np.asarray(m)
    if m3.shape[-1] == 2:
        m3 = np.concatenate([m3, np.zeros(m3.shape[:-1] + (1,))], axis=-1)
    m3 = np.broadcast_to(m3, F.shape[:-1])
    Fm = np.einsum("...ij,...j->...i", F, m3)
    n = Fm / np.sqrt(np.sum(Fm * Fm, axis=-1))[..., None]
    Lm = a0 * (np.eye(3) + s0 * m3[..., :, None] * m3[..., None, :])
    Ln = a * (np.eye(3) + s * n[..., :, None] * n[..., None, :])
    M = np.swapaxes(F, -1, -2) @ np.linalg.solve(Ln, F) @ Lm
    return np.trace(M, axis1=-2, axis2=-1) * a / a0


# ----------------------------------------------------------------------------------------------
# 2D (blended) densities
# ----------------------------------------------------------------------------------------------
def _invariants(C, m, ops):
    Cm = ops.dot(C, m)
    return ops.tr(C), ops.inner(m, Cm), ops.det(C), Cm


def stretching_density_f1(C: Any, m: Any, s0: Any, s: Any, model: str = AREA_PRESERVING,
                          bounded: bool = False) -> Any:
    r"""O(h) coefficient f1 of the blended energy (energy per unit reference area = h f1 + h^3 f3).

    ``"area-preserving"`` -- eq. f_s (valid for ``det C = 1``):

    .. math:: f_1 = 2\Big\{1 + \frac{1}{s+1}\Big[\operatorname{tr}C + s_0\,m\cdot Cm
              + \frac{s}{m\cdot Cm}\Big]\Big\}

    ``"free-thickness"`` -- ``2 F(diag(C, 1/det C))`` (with ``J**2 = det C``):

    .. math:: f_1 = 2\Big\{\frac{1}{J^2} + \frac{1}{s+1}\Big[\operatorname{tr}C + s_0\,m\cdot Cm
              + \frac{sJ^2}{m\cdot Cm}\Big]\Big\}

    Note the paper's ``f_s = h f1 - 2h`` (eq. f_1): the constant ``2h`` *is* included here.

    ``bounded`` (area-preserving only): the extension off ``det C = 1`` that the discrete model uses.
    The paper's f₁ holds on the constraint; off it, for s < 0, it is unbounded below (in the director's
    frame C = diag(a, c): s/a → −∞ as a → 0 at fixed c, while det C − 1 → −1), and an augmented
    Lagrangian whose constraint holds in cell means only then has no inner minimum. The bounded form
    replaces s/(m·Cm) by (s + s⁻(det C − 1))/(m·Cm), s⁻ = min(s, 0): equal on det C = 1, the paper's
    own formula for s ≥ 0, and s det C/(m·Cm) for s < 0, for which f₁ ≥ 2 for every C (with
    det C/(m·Cm) ≤ m⊥·Cm⊥: f₁/2 − 1 ≥ [(1 + s₀) m·Cm + (1 + s) m⊥·Cm⊥]/(s + 1) ≥ 0).

    Args:
        C: 2x2 stretching tensor ``(grad y)^T grad y``.
        m: planar director (2-vector).
        s0, s: order parameters.
        model: ``"area-preserving"`` or ``"free-thickness"``.
    """
    _check_model(model)
    ops = ops_for(C, m, s0, s)
    trC, a2, detC, _ = _invariants(C, m, ops)
    if model == AREA_PRESERVING:
        if bounded:
            s_neg = (s - ops.sqrt(s * s)) / 2  # min(s, 0), branch-free (s may be a field s(x))
            return 2 * (1 + (trC + s0 * a2 + (s + s_neg * (detC - 1)) / a2) / (s + 1))
        return 2 * (1 + (trC + s0 * a2 + s / a2) / (s + 1))
    return 2 * (1 / detC + (trC + s0 * a2 + s * detC / a2) / (s + 1))


def bending_density_f3(C: Any, m: Any, H: Any, K: Any, a1hat: Any, s0: Any, s: Any,
                       model: str = AREA_PRESERVING, gradJ: Optional[Any] = None) -> Any:
    r"""O(h^3) coefficient f3 of the blended energy.

    ``"area-preserving"`` -- eq. f_b (``det C = 1``, ``a^2 = m.Cm``):

    .. math:: f_3 = \frac23\Big\{2(8H^2-K) + \frac{1}{s+1}\Big[\Big(\frac{3s}{a^2} - s_0a^2
              - \operatorname{tr}C\Big)K - \frac{4s}{a^2}(2H-\hat a_1)\hat a_1\Big]\Big\}

    ``"free-thickness"`` -- with ``J**2 = det C`` the profile is ``phi = chi(x3/J)``
    (``chi`` the J = 1 profile of eq. phi_powers) and

    .. math:: f_3 = \frac{2}{3J^2}\Big\{\frac{2(8H^2-K)}{J^2} + \frac{1}{s+1}\Big[\Big(
              \frac{3sJ^2}{a^2} - s_0a^2 - \operatorname{tr}C\Big)K
              - \frac{4sJ^2}{a^2}(2H-\hat a_1)\hat a_1\Big]\Big\} + f_3^{\nabla J},

    .. math:: f_3^{\nabla J} = \frac{2}{3J^4}\Big\{|g|^2 + \frac{s_0}{s+1}(g\cdot m)^2
              - \frac{s}{s+1}\Big[\frac{2(g\cdot m)(g\cdot Cm) + (g\cdot m)^2/J^2}{a^2}
              - \frac{|Cm|^2 (g\cdot m)^2}{a^4}\Big]\Big\},\quad g = \nabla J,

    which comes from ``grad phi = -x3 grad J / J**2 + O(x3**2)`` (it vanishes for the paper's
    model and for any uniform J, e.g. on the free-thickness optimum).  ``gradJ=None`` omits it.

    ``"free-thickness-relaxed"`` -- the free-thickness f3 plus :func:`fibre_tilt_correction_f3`
    (the fibre tilt minimised out); with ``gradJ=None`` both ``grad J`` terms are omitted.  The
    ``grad J`` part of this f3 alone is

    .. math:: \frac{2}{3J^4}\Big\{|g|^2 - \frac{g\cdot C^{-1}g}{J^2} + \frac{s_0}{s+1}(g\cdot m)^2
              - \frac{s}{s+1}\Big[\frac{2(g\cdot m)(g\cdot Cm)}{a^2}
              - \frac{|Cm|^2 (g\cdot m)^2}{a^4}\Big]\Big\}

    (the ``(g.m)^2/J^2`` shear term of ``f_3^{grad J}`` is cancelled by the tilt).

    Args:
        C: 2x2 stretching tensor.
        m: planar director (2-vector).
        H, K: mean and Gaussian curvature of the deformed surface (``H = tr(grad_s nu)/2``).
        a1hat: ``n . (grad_s nu) n`` (eq. a_1_hat).
        s0, s: order parameters.
        model: ``"area-preserving"``, ``"free-thickness"`` or ``"free-thickness-relaxed"``.
        gradJ: reference gradient of ``J = sqrt(det C)`` (2-vector), free-thickness models only.
    """
    _check_model(model)
    ops = ops_for(C, m, H, K, a1hat, s0, s, *(() if gradJ is None else (gradJ,)))
    trC, a2, detC, Cm = _invariants(C, m, ops)
    if model == AREA_PRESERVING:
        br = (3 * s / a2 - s0 * a2 - trC) * K - 4 * s / a2 * (2 * H - a1hat) * a1hat
        return 2 * (2 * (8 * H ** 2 - K) + br / (s + 1)) / 3
    J2 = detC
    br = (3 * s * J2 / a2 - s0 * a2 - trC) * K - 4 * s * J2 / a2 * (2 * H - a1hat) * a1hat
    f3 = 2 * (2 * (8 * H ** 2 - K) / J2 + br / (s + 1)) / (3 * J2)
    if gradJ is not None:
        g = gradJ
        gm = ops.inner(g, m)
        gg = ops.inner(g, g)
        gCm = ops.inner(g, Cm)
        CmCm = ops.inner(Cm, Cm)
        f3 = f3 + 2 * (gg + s0 / (s + 1) * gm ** 2
                       - s / (s + 1) * ((2 * gm * gCm + gm ** 2 / J2) / a2 - CmCm * gm ** 2 / a2 ** 2)
                       ) / (3 * J2 ** 2)
        if model == FREE_THICKNESS_RELAXED:
            f3 = f3 + fibre_tilt_correction_f3(C, m, gradJ, s0, s)
    return f3


def bending_margin(C: Any, m: Any, s0: Any, s: Any, model: str = AREA_PRESERVING) -> Any:
    r"""The smallest value of f3/|B|² over curvature tensors B: f3's curvature part as a quadratic form.

    At a point, f3 (:func:`bending_density_f3`, without its ``grad J`` terms) depends on the surface
    only through the shape operator B in an orthonormal frame of the deformed tangent plane with the
    deformed director n as first vector: H = tr B/2, K = det B, â1 = B₁₁. With B = [[p, q], [q, r]],
    α = 1/J², J² = det C (α = 1 for the paper's model, on det C = 1), a² = m·Cm and

    .. math:: c = \frac{3sJ^2/a^2 - s_0 a^2 - \operatorname{tr}C}{s+1},\quad
              d = \frac{4sJ^2}{a^2(s+1)},\quad e = 6\alpha + c - d,

    f3 = (2/(3J²)) [4α p² + 4α r² + e p r + (2α − c) q²]. In the coordinates (p, r, √2 q), whose norm
    is |B|, its matrix has the eigenvalues 4α ± e/2 and (2α − c)/2, so

    .. math:: \min_B \frac{f_3}{|B|^2} = \frac{2}{3J^2}\min\Big(4\alpha - \frac{|e|}{2},\ \alpha - \frac c2\Big).

    Positive: f3 is positive definite in the curvature at this metric (bending costs energy in every
    mode); negative: some curvature mode lowers the energy without bound — the two-term reduced
    energy h f1 + h³ f3 is then not bounded below there. For s ≥ 0 on the stretching-optimal metric
    the margin is positive; for s < 0 it is positive near the optimal metric and negative away from it
    (docs/stress.md). Works on numpy, UFL and sympy arguments.
    """
    _check_model(model)
    ops = ops_for(C, m, s0, s)
    trC, a2, detC, _ = _invariants(C, m, ops)
    J2 = 1 if model == AREA_PRESERVING else detC
    alpha = 1 / J2
    c = (3 * s * J2 / a2 - s0 * a2 - trC) / (s + 1)
    d = 4 * s * J2 / (a2 * (s + 1))
    e = 6 * alpha + c - d
    return 2 * ops.minimum(4 * alpha - ops.abs(e) / 2, alpha - c / 2) / (3 * J2)


def bending_optimum_on_negative_K(s0: float, s: float, model: str = AREA_PRESERVING) -> dict:
    """The pointwise minimum of f3 on the stretching-optimal metric of a director with κ = 1 when
    s < s0 (so K = (λ1² − λ1⁻²)/√det C < 0: the heated ribbon) and s > 0.

    With K fixed by the metric, ``f3 = A H² + B K − c s (H² − K) sin²2φ`` (docs/theory.md, "The
    heated ribbon"; c > 0, A − cs > 0): for s > 0 the minimum is at φ = 45° and H = 0, where n is an
    asymptotic direction (â1 = 0). Returns ``K``, ``f3`` (that minimum: what the two-step minimisation
    would give per area if a surface realised it everywhere) and ``f3_principal`` (φ = 0, H = 0, for
    comparison).
    """
    import numpy as np

    if not (s < s0 and s > 0):
        raise ValueError(f"needs 0 < s < s0 (K < 0 and a preferred angle of 45 degrees); got s0 = {s0}, s = {s}")
    _check_model(model)
    m = np.array([1.0, 0.0])
    C = np.asarray(C_optimal(m, s0, s, model), dtype=float)
    # C_free = ρ^(1/6) C0 = √det C · C0: a uniform dilation divides Gauss's K by it
    K = (float(lambda1(s0, s)) ** 2 - float(lambda1(s0, s)) ** -2) / float(np.sqrt(np.linalg.det(C)))
    f3 = float(bending_density_f3(C, m, 0.0, K, 0.0, s0, s, model))
    k1 = np.sqrt(-K)  # φ = 0: n along the principal direction of κ1 = +√(−K) (H = 0)
    return {"K": K, "f3": f3, "f3_principal": float(bending_density_f3(C, m, 0.0, K, k1, s0, s, model))}


def optimal_fibre_tilt(C: Any, gradJ: Any) -> Any:
    r"""The fibre tilt that minimises the O(h^3) slab energy: ``w = C^{-1} grad J / J**3``.

    With ``f = y + phi nu + (x3^2/2)(grad y) w`` the fibre ``d_3 f = phi' nu + x3 (grad y) w +
    O(x3^2)`` leans along ``(grad y) C^{-1} grad J``; the transverse shear
    ``d_3 f . d_alpha f = x3 (C w - grad J/J**3)_alpha + O(x3^2)`` then vanishes at O(x3), i.e.
    the fibres stay normal to the deformed layers ``x3 = const`` (derived in ``forms.symbolic``).
    ``w`` is independent of ``m``, ``s0``, ``s`` and of the curvature.

    Args:
        C: 2x2 stretching tensor.
        gradJ: reference gradient of ``J = sqrt(det C)`` (2-vector).
    """
    ops = ops_for(C, gradJ)
    J = ops.sqrt(ops.det(C))
    v = ops.dot(ops.inv(C), gradJ)
    if ops.name == "numpy":  # batched: a scalar per point scales the last axis
        return v / (J ** 3)[..., None]
    return v / J ** 3


def fibre_tilt_correction_f3(C: Any, m: Any, gradJ: Any, s0: Any, s: Any) -> Any:
    r"""Change of the free-thickness f3 when the fibres tilt optimally (:func:`optimal_fibre_tilt`).

    .. math:: \Delta f_3 = -rac{2}{3J^6}\Big[g\cdot C^{-1}g - rac{s}{s+1}
              rac{(g\cdot m)^2}{m\cdot Cm}\Big],\qquad g = 
abla J,

    ``<= -(2/3) g.C^{-1}g / ((s+1) J^6) < 0`` for ``g != 0`` (Cauchy-Schwarz:
    ``(g.m)^2 <= (g.C^{-1}g)(m.Cm)``), zero iff ``grad J = 0``.  It does not depend on ``s0`` nor
    on the curvature, and it is pointwise: the tilt's own surface gradient pairs only with the
    membrane stress ``d f1/d(grad y)`` and is removed by taking the tangential mid-surface as the
    thickness average (tilt ``(x3^2 - h^2/3)(grad y) w/2``); see ``docs/theory.md``.

    Args:
        C: 2x2 stretching tensor.
        m: planar director (2-vector).
        gradJ: reference gradient of ``J = sqrt(det C)`` (2-vector).
        s0, s: order parameters (``s0`` unused, kept for a uniform signature).
    """
    ops = ops_for(C, m, gradJ, s0, s)
    detC = ops.det(C)
    gCig = ops.inner(gradJ, ops.dot(ops.inv(C), gradJ))
    gm = ops.inner(gradJ, m)
    return -2 * (gCig - s / (s + 1) * gm ** 2 / ops.inner(m, ops.dot(C, m))) / (3 * detC ** 3)


def blended_energy_density(C: Any, m: Any, H: Any, K: Any, a1hat: Any, h: Any, s0: Any, s: Any,
                           model: str = AREA_PRESERVING, gradJ: Optional[Any] = None) -> Any:
    r"""Energy per unit reference area ``h f1 + h^3 f3`` (eq. energy_splitting), 2h the thickness.

    This is ``\int_{-h}^{h} F(C_f) dx3`` up to O(h^5) -- the spec's scaling: it contains the
    constant ``2h`` (per unit area, area-preserving model) that the paper's f_s drops.
    """
    return (h * stretching_density_f1(C, m, s0, s, model)
            + h ** 3 * bending_density_f3(C, m, H, K, a1hat, s0, s, model, gradJ))


# ----------------------------------------------------------------------------------------------
# kinematic helpers
# ----------------------------------------------------------------------------------------------
def curvature_invariants(grad_y: Any, grad_nu: Any, m: Any) -> tuple:
    r"""``(H, K, a1hat)`` from ``grad y`` and ``grad nu`` (both 3x2, reference gradients).

    With ``B = (grad y)^T grad nu`` (symmetric, ``= (grad y)^T (grad_s nu) grad y``, eq.
    curvature_tensor_old) and ``C = (grad y)^T grad y``:
    ``H = tr(C^{-1} B)/2``, ``K = det B / det C``, ``a1hat = m.Bm / m.Cm`` (eq. a_1_hat).
    Works for UFL (``grad_nu = ufl.grad(nu)``), numpy ``(..., 3, 2)`` and sympy.
    """
    ops = ops_for(grad_y, grad_nu, m)
    Gt = ops.transpose(grad_y)
    C = ops.matmul(Gt, grad_y)
    B = ops.matmul(Gt, grad_nu)
    H = ops.tr(ops.matmul(ops.inv(C), B)) / 2
    K = ops.det(B) / ops.det(C)
    a1hat = ops.inner(m, ops.dot(B, m)) / ops.inner(m, ops.dot(C, m))
    return H, K, a1hat


def kl_profile(x3: Any, H: Any, K: Any, J: Any = 1.0, exact: bool = False) -> Any:
    r"""Modified Kirchhoff-Love profile ``phi(x, x3)`` (numpy).

    Incompressibility, ``det F = phi' sqrt(det C) (1 + 2H phi + K phi^2) = 1`` (exact, even with
    the ``grad phi`` terms), integrates to ``phi + H phi^2 + K phi^3/3 = x3/J``.
    ``exact=False`` returns the cubic of eq. phi_powers in ``t = x3/J``,
    ``t - H t^2 + (6H^2 - K) t^3/3``; ``exact=True`` solves the cubic by Newton's method
    (works on complex arrays too, for complex-step differentiation).
    """
    import numpy as np

    t = np.asarray(x3) / J
    phi = t - H * t ** 2 + (6 * H ** 2 - K) * t ** 3 / 3
    if not exact:
        return phi
    for _ in range(50):
        g = phi + H * phi ** 2 + K * phi ** 3 / 3 - t
        dphi = g / (1 + 2 * H * phi + K * phi ** 2)
        phi = phi - dphi
        if np.all(np.abs(dphi) <= 1e-15 * (1 + np.abs(phi))):
            break
    return phi
