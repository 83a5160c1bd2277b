"""Defect cones, spirals and anticones (forms/defects.py) against independent references: the
metric pulled back to polar coordinates by sympy from C_optimal, Brioschi's formula, numerical
circumference / geodesic-radius integrals of the Cartesian metric, complex-step embeddings,
Gauss quadrature of the pointwise energy densities, and direct spherical-curve computations.
Also the sign of K and the bending-optimal director angle of the heated ribbon.  No dolfinx."""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from nemablend.forms import energies as E
from nemablend.forms.defects import (DefectCone, alpha_flat_deg, charge_gaussian_curvature,
                                     econe_elastica, econe_small_excess, fit_cone, fold_spectrum,
                                     spiral_director)
from nemablend.forms.directors import ribbon_director
from nemablend.forms.symbolic import brioschi_gaussian_curvature

MODELS = [E.AREA_PRESERVING, E.FREE_THICKNESS]
EPS = 1e-30
RNG = np.random.default_rng(11)


def is_zero(expr) -> bool:
    return sp.expand(sp.numer(sp.together(sp.expand(expr)))) == 0


# ----------------------------------------------------------------------------------------------
# the metric in polar coordinates (sympy, from C_optimal; independent of the closed form)
# ----------------------------------------------------------------------------------------------
def _polar_metric_sympy(model, s0, s):
    """g = P^T C P with C = C_optimal(m) in Cartesian components, P = d(x, y)/d(r, theta)."""
    r, th = sp.symbols("r theta", positive=True)
    al = sp.Symbol("alpha", real=True)
    er = sp.Matrix([sp.cos(th), sp.sin(th)])
    et = sp.Matrix([-sp.sin(th), sp.cos(th)])
    m = sp.cos(al) * et + sp.sin(al) * er
    C = E.C_optimal(m, s0, s, model)
    P = sp.Matrix([[sp.cos(th), -r * sp.sin(th)], [sp.sin(th), r * sp.cos(th)]])
    g = (P.T * C * P).applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
    return g, r, th, al


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("s0,s", [(sp.Rational(1, 2), sp.Integer(0)), (sp.Rational(-1, 5), sp.Rational(1, 2))])
def test_polar_metric_is_a_cone_metric(model, s0, s):
    """From C_optimal (sympy, exact s0, s; alpha symbolic): E = g_rr, F = g_rt/r, G = g_tt/r^2 are
    constants; with the dilation d2 = sqrt(EG - F^2) (1 or rho^(1/6)), the geodesic radius
    R = d2 r/sqrt(G) and the shear theta' = theta + (F/G) ln r, the metric is exactly
    dR^2 + c^2 R^2 dtheta'^2 with c = G/d2 = lambda1^2 cos^2 alpha + lambda1^-2 sin^2 alpha (both
    models) = the code's c_tt: a cone metric, sin(half-angle) = c.  (Generic lambda1: the
    Brioschi test below.)"""
    g, r, th, al = _polar_metric_sympy(model, s0, s)
    E_, F_, G_ = g[0, 0], sp.expand(g[0, 1] / r), sp.expand(g[1, 1] / r ** 2)
    for e in (E_, F_, G_):
        assert sp.diff(e, r) == 0 and sp.trigsimp(sp.diff(e, th)) == 0
    d2 = sp.sqrt(sp.nsimplify(sp.trigsimp(sp.expand(E_ * G_ - F_ ** 2))))
    q = F_ / G_
    R, tp = sp.symbols("R tp", positive=True)
    # new coordinates (R, theta'): r = R sqrt(G)/d2, theta = theta' - q ln r
    r_of = R * sp.sqrt(G_) / d2
    th_of = tp - q * sp.log(r_of)
    Jac = sp.Matrix([[sp.diff(r_of, R), sp.diff(r_of, tp)], [sp.diff(th_of, R), sp.diff(th_of, tp)]])
    gn = Jac.T * g.subs(r, r_of) * Jac
    c = G_ / d2
    assert sp.trigsimp(sp.expand(gn[0, 0] - 1)) == 0
    assert sp.trigsimp(sp.expand(gn[0, 1])) == 0
    assert sp.trigsimp(sp.expand(gn[1, 1] / R ** 2 - c ** 2)) == 0
    lam2 = sp.sqrt((1 + s) / (1 + s0))
    assert sp.trigsimp(sp.expand(c - (lam2 * sp.cos(al) ** 2 + sp.sin(al) ** 2 / lam2))) == 0
    for av in (0.0, 37.0, 80.0):
        sub = {al: np.radians(av)}
        dc = DefectCone(float(s0), float(s), av, model)
        assert dc.c_tt == pytest.approx(float(c.subs(sub)), rel=1e-13)
        assert dc.q == pytest.approx(float(q.subs(sub)), rel=1e-12, abs=1e-15)
        pm = dc.polar_metric()
        assert pm["E"] == pytest.approx(float(E_.subs(sub)), rel=1e-13)
        assert pm["F_over_r"] == pytest.approx(float(F_.subs(sub)), rel=1e-12, abs=1e-15)
        assert pm["G_over_r2"] == pytest.approx(float(G_.subs(sub)), rel=1e-13)


def test_brioschi_K_zero_off_the_tip_and_charge_formula():
    """Brioschi's formula on the polar metric (generic alpha, lambda): K = 0 for r > 0.  For a
    charge-k director (angle k theta + phi0) on the Cartesian metric, Brioschi's K equals
    charge_gaussian_curvature (k = -1: 2(l^2 - l^-2) cos(2 phi0 - 4 theta)/r^2; k = 2 too)."""
    r, th, al = sp.symbols("r theta alpha", positive=True)
    L = sp.Symbol("L", positive=True)  # lambda1^2
    ca, sa = sp.cos(al), sp.sin(al)
    Eg = L * sa ** 2 + ca ** 2 / L
    Fg = (L - 1 / L) * sa * ca * r
    Gg = (L * ca ** 2 + sa ** 2 / L) * r ** 2
    assert sp.simplify(brioschi_gaussian_curvature(Eg, Fg, Gg, r, th)) == 0
    x, y = sp.symbols("x y", real=True)
    for k, phi0 in [(-1, 0.3), (2, 1.1)]:
        ang = k * sp.atan2(y, x) + phi0
        m = sp.Matrix([sp.cos(ang), sp.sin(ang)])
        mp = sp.Matrix([-sp.sin(ang), sp.cos(ang)])
        C = L * m * m.T + mp * mp.T / L
        K = brioschi_gaussian_curvature(C[0, 0], C[0, 1], C[1, 1], x, y)
        f = sp.lambdify((x, y, L), K, "numpy")
        pts = RNG.uniform(-1, 1, (6, 2))
        lv = 0.8
        got = np.array([f(px, py, lv) for px, py in pts])
        ref = charge_gaussian_curvature(k, phi0, np.sqrt(lv), pts[:, 0], pts[:, 1])
        assert np.allclose(got, ref, rtol=1e-10, atol=1e-12)
    # +1 via the formula: zero for every alpha
    assert np.allclose(charge_gaussian_curvature(1, 0.4, 0.9, pts[:, 0], pts[:, 1]), 0)


# ----------------------------------------------------------------------------------------------
# numerical circumference / radial geodesic length from the Cartesian metric
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("s0,s,alpha", [(0.5, 0.0, 0.0), (0.5, 0.2, 25.0), (1.0, 0.3, 60.0),
                                        (0.5, 0.0, 90.0), (-0.2, 0.5, 10.0)])
def test_half_angle_from_numeric_metric(model, s0, s, alpha):
    """sin(half-angle) = (circumference of r = r1)/(2 pi x geodesic distance tip -> circle),
    both from the numeric Cartesian C_optimal: the circumference by the trapezoidal rule (spectral
    for a periodic integrand), the radial length per dr as min_u |e_r + u e_theta|_C (shortest
    direction across the circles, minimised numerically); scale invariance makes both linear in r."""
    from scipy.optimize import minimize_scalar

    dc = DefectCone(s0, s, alpha, model)
    r1 = 0.7
    th = np.linspace(0, 2 * np.pi, 257)[:-1]
    x, y = r1 * np.cos(th), r1 * np.sin(th)
    m = spiral_director(x, y, np.radians(alpha))
    C = E.C_optimal(m, s0, s, model)
    t = r1 * np.stack([-np.sin(th), np.cos(th)], -1)
    circ = np.mean(np.sqrt(np.einsum("ni,nij,nj->n", t, C, t))) * 2 * np.pi
    # at one point (scale- and rotation-invariant metric): length per dr of the best crossing
    p = np.array([r1, 0.0])
    Cp = E.C_optimal(spiral_director(p[0], p[1], np.radians(alpha)), s0, s, model)

    def per_dr(u):
        v = np.array([1.0, u / r1 * r1])  # e_r + u e_theta at theta = 0 (u = r dtheta/dr)
        return np.sqrt(v @ Cp @ v)

    best = minimize_scalar(per_dr, bracket=(-1, 1), tol=1e-12).fun
    geo = best * r1
    assert geo == pytest.approx(dc.geodesic_radius(r1), rel=1e-9)
    assert circ / (2 * np.pi * geo) == pytest.approx(dc.sin_half_angle, rel=1e-9)
    assert dc.deficit == pytest.approx(2 * np.pi - circ / geo, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_embedding_metric_cone_fit_curvatures(model):
    """The closed-form shape: (grad y)^T grad y = C_optimal to 1e-12 (complex step); its points lie
    on a cone of the predicted half-angle (fit_cone on randomly rotated points); H, K, a1hat from
    curvature_invariants (grad nu by central differences of the complex-step normal) match
    DefectCone.curvatures, and f3 = k3 H^2."""
    s0, s, alpha = 0.5, 0.2, 30.0
    dc = DefectCone(s0, s, alpha, model)
    rr = RNG.uniform(0.2, 1.0, 40)
    tt = RNG.uniform(0, 2 * np.pi, 40)
    x, y = rr * np.cos(tt), rr * np.sin(tt)

    def grad(fx, fy):
        gx = dc.shape(fx + 1j * EPS, fy + 0j).imag / EPS
        gy = dc.shape(fx + 0j, fy + 1j * EPS).imag / EPS
        return np.stack([gx, gy], -1)

    G = grad(x, y)
    C = np.swapaxes(G, -1, -2) @ G
    assert np.max(np.abs(C - dc.C_target(x, y))) < 1e-12
    # cone fit on rotated, shifted points
    Q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
    P = dc.shape(x, y) @ Q.T + np.array([0.3, -0.2, 0.5])
    fit = fit_cone(P, apex0=np.array([0.3, -0.2, 0.5]) + 0.05)
    assert fit["half_angle"] == pytest.approx(dc.half_angle, abs=1e-8)
    assert fit["rms"] < 1e-10
    # curvatures
    def normal(fx, fy):
        g = grad(fx, fy)
        nv = np.cross(g[..., 0], g[..., 1])
        return nv / np.linalg.norm(nv, axis=-1)[:, None]

    hh = 1e-5
    dnx = (normal(x + hh, y) - normal(x - hh, y)) / (2 * hh)
    dny = (normal(x, y + hh) - normal(x, y - hh)) / (2 * hh)
    gnu = np.stack([dnx, dny], -1)
    m = dc.director(x, y)
    H, K, a1 = E.curvature_invariants(G, gnu, m)
    cv = dc.curvatures(rr)
    assert np.max(np.abs(np.abs(H) - cv["H"]) / cv["H"]) < 1e-7
    assert np.max(np.abs(K)) < 1e-6 * np.max(cv["H"]) ** 2
    assert np.max(np.abs(np.abs(a1) - cv["a1hat"]) / cv["H"]) < 1e-7
    f3 = E.bending_density_f3(C, m, H, K, a1, s0, s, model)
    assert np.allclose(f3, dc.bending_coefficient() * H ** 2, rtol=1e-6)


@pytest.mark.parametrize("model", MODELS)
def test_ideal_cone_energy_by_quadrature(model):
    """DefectCone.energy on a < r < b equals Gauss quadrature (in ln r and theta) of h f1 + h^3 f3
    evaluated pointwise on the closed-form shape (f1 from its metric, f3 from its curvatures)."""
    s0, s, alpha, h, a, b = 0.5, 0.2, 20.0, 0.02, 0.1, 1.0
    dc = DefectCone(s0, s, alpha, model)
    xg, wg = np.polynomial.legendre.leggauss(12)
    lr = np.log(a) + (xg + 1) / 2 * np.log(b / a)
    wr = wg / 2 * np.log(b / a)
    nt = 16
    th = np.arange(nt) * 2 * np.pi / nt + 0.1
    LR, TH = np.meshgrid(lr, th, indexing="ij")
    W = (wr[:, None] * np.ones(nt)[None, :] * 2 * np.pi / nt).ravel()
    r = np.exp(LR).ravel()
    x, y = r * np.cos(TH.ravel()), r * np.sin(TH.ravel())
    gx = dc.shape(x + 1j * EPS, y + 0j).imag / EPS
    gy = dc.shape(x + 0j, y + 1j * EPS).imag / EPS
    G = np.stack([gx, gy], -1)
    C = np.swapaxes(G, -1, -2) @ G
    m = dc.director(x, y)
    f1 = E.stretching_density_f1(C, m, s0, s, model)
    cv = dc.curvatures(r)
    f3 = E.bending_density_f3(C, m, cv["H"], cv["K"], cv["a1hat"], s0, s, model)
    dA = W * r * r  # dA = r dr dtheta = r^2 d(ln r) dtheta
    en = dc.energy(h, a, b)
    assert np.sum(h * f1 * dA) == pytest.approx(en["stretching"], rel=1e-12)
    assert np.sum(h ** 3 * f3 * dA) == pytest.approx(en["bending"], rel=1e-10)


def test_gauss_bonnet_on_the_embedding():
    """oint k_g ds of the image of a reference circle = total angle 2 pi c_tt (spectral
    differentiation of the closed-form image), so the tip carries the deficit; the ideal annulus
    has int K = 0 (K = 0 off the tip, checked above)."""
    dc = DefectCone(0.5, 0.0, 15.0)
    n = 256
    th = np.arange(n) * 2 * np.pi / n
    for r1 in (0.3, 0.9):
        P = dc.shape(r1 * np.cos(th), r1 * np.sin(th))
        k = np.fft.fftfreq(n, 1.0 / n)
        d1 = np.real(np.fft.ifft(1j * k[:, None] * np.fft.fft(P, axis=0), axis=0))
        d2 = np.real(np.fft.ifft(-(k ** 2)[:, None] * np.fft.fft(P, axis=0), axis=0))
        x, y = r1 * np.cos(th), r1 * np.sin(th)
        gx = dc.shape(x + 1j * EPS, y + 0j).imag / EPS
        gy = dc.shape(x + 0j, y + 1j * EPS).imag / EPS
        nu = np.cross(gx, gy)
        nu /= np.linalg.norm(nu, axis=1)[:, None]
        sp_ = np.linalg.norm(d1, axis=1)
        kg_ds = np.einsum("ni,ni->n", d2, np.cross(nu, d1 / sp_[:, None])) / sp_
        total = np.mean(kg_ds) * 2 * np.pi
        assert total == pytest.approx(dc.total_angle, rel=1e-10)
        assert 2 * np.pi - total == pytest.approx(dc.gauss_bonnet(r1, 1.0)["tip_curvature"], rel=1e-9)


def test_gauss_bonnet_measure_on_the_ideal_cone_in_any_vertex_order():
    """gauss_bonnet_measure on the closed-form cone sampled at polar vertices (rings of cocircular points):
    no curvature in the annulus (polyhedral sum 0 to round-off: the ideal cone's vertex polyhedron is
    developable), the deficit from the circles' lengths 2π(1 − sin β) to 1e-5 (the chords of 48-gon
    circles: both lengths shrink by the same factor 1 − O(1/48²), the distance by less), and the same
    numbers, bitwise, for the vertices in another order (the rows of another partition)."""
    from nemablend.forms.defects import gauss_bonnet_measure

    dc = DefectCone(0.5, 0.0, 0.0)
    r, t = np.linspace(0.1, 1, 19), np.linspace(0, 2 * np.pi, 48, endpoint=False)
    R, T = np.meshgrid(r, t)
    ref = np.c_[(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()]
    X = dc.shape(ref[:, 0], ref[:, 1])
    a = gauss_bonnet_measure(ref, X, 0.35, 0.7)
    assert abs(a["K_integral_polyhedral"]) < 1e-12
    assert a["deficit_length"] == pytest.approx(2 * np.pi * (1 - dc.c_tt), rel=1e-5)
    p = np.random.default_rng(1).permutation(len(ref))
    b = gauss_bonnet_measure(ref[p], X[p], 0.35, 0.7)
    assert a == b


# ----------------------------------------------------------------------------------------------
# flat angle, classification, model independence
# ----------------------------------------------------------------------------------------------
def test_flat_angle_closed_form_and_sides():
    """c_tt = 1 solved by sympy: cos^2 alpha = 1/(1 + lambda1^2), i.e. tan alpha_flat = lambda1;
    the code's alpha_flat gives c_tt = 1 to 1e-14 and a cone on one side, an excess cone on the
    other (s < s0: cone below alpha_flat; s > s0: above)."""
    L, c2 = sp.symbols("L c2", positive=True)  # lambda1^2, cos^2 alpha
    sol = sp.solve(sp.Eq(L * c2 + (1 - c2) / L, 1), c2)
    assert len(sol) == 1 and sp.simplify(sol[0] - 1 / (1 + L)) == 0
    for s0, s in [(0.5, 0.0), (0.5, 0.2), (0.0, 0.8), (1.0, -0.5)]:
        af = alpha_flat_deg(s0, s)
        lam = float(E.lambda1(s0, s))
        assert np.tan(np.radians(af)) == pytest.approx(lam, rel=1e-14)
        assert np.cos(np.radians(af)) ** 2 == pytest.approx(1 / (1 + lam ** 2), rel=1e-13)
        assert abs(DefectCone(s0, s, af).c_tt - 1) < 1e-14
        assert DefectCone(s0, s, af).kind == "flat"
        lo, hi = DefectCone(s0, s, af - 5), DefectCone(s0, s, af + 5)
        if s < s0:
            assert lo.kind == "cone" and hi.kind == "excess cone"
        else:
            assert lo.kind == "excess cone" and hi.kind == "cone"
    # the gallery's scenes (s < s0): azimuthal = cone with sin(beta) = lambda1^2, radial = excess
    assert DefectCone(0.5, 0.0, 0.0).sin_half_angle == pytest.approx(float(E.lambda1(0.5, 0.0)) ** 2)
    assert DefectCone(0.5, 0.0, 90.0).total_angle == pytest.approx(2 * np.pi / float(E.lambda1(0.5, 0.0)) ** 2)


def test_model_independence_of_the_angles():
    """Everything angular (c_tt, q, deficit, half-angle, chi, flat angle) is the same in both
    models for random parameters; only lengths differ, by the dilation rho^(1/12)."""
    for _ in range(20):
        s0, s = RNG.uniform(-0.8, 1.5, 2)
        al = RNG.uniform(0, 90)
        a, f = DefectCone(s0, s, al, E.AREA_PRESERVING), DefectCone(s0, s, al, E.FREE_THICKNESS)
        for key in ("c_tt", "q", "deficit", "chi", "alpha_flat_deg", "sin_half_angle"):
            assert getattr(a, key) == pytest.approx(getattr(f, key), rel=1e-14, abs=1e-15)
        assert a.kind == f.kind
        assert f.geodesic_radius(1.0) / a.geodesic_radius(1.0) == pytest.approx(float(E.rho(s0, s)) ** (1 / 12))


# ----------------------------------------------------------------------------------------------
# excess cones
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 4])
def test_econe_small_excess_against_direct_spherical_curve(n):
    """For the trial curve z = A cos(n phi) on the unit sphere (latitude z), the excess length
    and int kappa_g^2 computed directly (spectral derivatives, kappa_g = gamma''.(gamma x t)/|.|^3)
    approach econe_small_excess: eps/A^2 -> (pi/2)(n^2 - 1), int kappa^2/eps -> 2(n^2 - 1)."""
    A = 1e-3
    N = 512
    ph = np.arange(N) * 2 * np.pi / N
    z = A * np.cos(n * ph)
    g = np.stack([np.cos(z) * np.cos(ph), np.cos(z) * np.sin(ph), np.sin(z)], -1)
    k = np.fft.fftfreq(N, 1.0 / N)
    d1 = np.real(np.fft.ifft(1j * k[:, None] * np.fft.fft(g, axis=0), axis=0))
    d2 = np.real(np.fft.ifft(-(k ** 2)[:, None] * np.fft.fft(g, axis=0), axis=0))
    sp_ = np.linalg.norm(d1, axis=1)
    kg = np.einsum("ni,ni->n", d2, np.cross(g, d1)) / sp_ ** 3
    L = np.mean(sp_) * 2 * np.pi
    eps = L - 2 * np.pi
    kg2 = np.mean(kg ** 2 * sp_) * 2 * np.pi
    ref = econe_small_excess(eps, n)
    assert ref["amplitude"] == pytest.approx(A, rel=1e-5)
    assert kg2 == pytest.approx(ref["kappa_g2"], rel=1e-4)


def test_econe_elastica():
    """Direct minimisation: closed (closure residual < 1e-10, chord length = 2 pi + eps), converged
    in the step count, tends to the small-excess result (rel. difference ~0.3 eps at small eps),
    and the 2-fold state is the lowest of n = 2, 3, 4 at small and at large excess (the radial
    anticone of s0 = 1/2, s = 0 has eps = 1.412)."""
    eps = 0.02
    for n in (2, 3):
        r = econe_elastica(eps, n)
        assert r["closure_residual"] < 1e-10
        pts = r["points"]
        chord = np.sum(np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1))
        assert chord == pytest.approx(2 * np.pi + eps, rel=1e-5)
        assert r["kappa_g2"] / econe_small_excess(eps, n)["kappa_g2"] == pytest.approx(1, abs=0.015)
    big = -DefectCone(0.5, 0.0, 90.0).deficit
    assert big == pytest.approx(1.412, abs=1e-3)
    e = {n: econe_elastica(big, n) for n in (2, 3, 4)}
    assert e[2]["kappa_g2"] < e[3]["kappa_g2"] < e[4]["kappa_g2"]
    fine = econe_elastica(big, 2, steps=800)
    assert fine["kappa_g2"] == pytest.approx(e[2]["kappa_g2"], rel=1e-4)
    assert e[2]["min_gap"] > 0.1  # no self-contact at this excess


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("alpha, n", [(90.0, 2), (90.0, 3), (70.0, 2)])
def test_econe_shape_is_an_isometry_of_the_optimal_metric(model, alpha, n):
    """The e-cone start: its metric (central differences of the map) is the model's optimal metric
    C_optimal at random points of the sheet (radial anticone and a spiral past alpha_flat = 54.7 deg,
    where theta' = theta + q ln r winds), to the polygonal interpolation of the spherical curve
    (800 points per period: ~(2 pi/800)^2 ~ 6e-5); its height on a circle has n folds."""
    c = DefectCone(0.5, 0.0, alpha, model=model)
    assert c.kind == "excess cone"
    r = RNG.uniform(0.2, 0.9, 60)
    t = RNG.uniform(0, 2 * np.pi, 60)
    x, y, e = r * np.cos(t), r * np.sin(t), 1e-6
    Yx = (c.econe_shape(x + e, y, n) - c.econe_shape(x - e, y, n)) / (2 * e)
    Yy = (c.econe_shape(x, y + e, n) - c.econe_shape(x, y - e, n)) / (2 * e)
    C = np.array([[np.sum(Yx * Yx, 1), np.sum(Yx * Yy, 1)], [np.sum(Yx * Yy, 1), np.sum(Yy * Yy, 1)]])
    assert np.abs(C.transpose(2, 0, 1) - c.C_target(x, y)).max() < 2e-4
    th = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    z = c.econe_shape(0.5 * np.cos(th), 0.5 * np.sin(th), n)[:, 2]
    assert fold_spectrum(th, z)["n_folds"] == n
    with pytest.raises(ValueError):
        DefectCone(0.5, 0.0, 0.0, model=model).econe_shape(x, y, n)  # a cone has no e-cone


@pytest.mark.parametrize("n", [2, 3])
def test_econe_measure_recovers_a_rigidly_moved_econe(n):
    """On the exact n-fold e-cone (econe_shape) moved by a random rotation and translation and
    sampled at scattered vertices, econe_measure finds the apex (to 1e-4), the fold number and the
    largest latitude of econe_elastica's curve (its independent output, to 0.01 deg: the fit's
    12 harmonics against the curve's 800-point polygon), with a fit residual at that polygon's level."""
    from scipy.spatial.transform import Rotation

    from nemablend.forms.defects import econe_measure

    c = DefectCone(0.5, 0.0, 90.0)
    rng = np.random.default_rng(n)
    r, t = np.sqrt(rng.uniform(0.05 ** 2, 1, 3000)), rng.uniform(0, 2 * np.pi, 3000)
    xy = np.c_[r * np.cos(t), r * np.sin(t)]
    shift = np.array([0.3, -0.2, 1.0])
    Y = c.econe_shape(xy[:, 0], xy[:, 1], n) @ Rotation.random(random_state=n).as_matrix().T + shift
    m = econe_measure(xy, Y, 0.3, 0.8)
    assert np.abs(m["apex"] - shift).max() < 1e-4
    assert m["n_folds"] == n
    amp = c.econe(n)["amplitude"]  # econe_elastica's curve, independent of the fit
    assert np.degrees(abs(m["latitude_max"] - amp)) < 0.01
    assert m["fit_rms"] < 1e-3
    with pytest.raises(ValueError, match="vertices in the annulus"):
        econe_measure(xy[:20], Y[:20], 0.3, 0.8)


def test_fold_spectrum():
    """Recovers the dominant n >= 2 and its amplitude from scattered ring samples (n = 1 tilt and
    a constant offset are ignored)."""
    th = RNG.uniform(0, 2 * np.pi, 300)
    z = 0.3 + 0.5 * np.cos(th) + 0.2 * np.cos(3 * th + 0.4) + 0.05 * np.sin(2 * th)
    fs = fold_spectrum(th, z)
    assert fs["n_folds"] == 3
    assert fs["amplitudes"][3] == pytest.approx(0.2, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# the heated ribbon: K < 0 and the bending-optimal director angle
# ----------------------------------------------------------------------------------------------
def test_heated_ribbon_K_negative():
    """The ribbon director m = (sqrt(1 - y^2), y) with the metric C0: Brioschi gives
    K = lambda1^2 - lambda1^-2 exactly (uniform; kappa = 1), negative for s < s0; the
    free-thickness metric rho^(1/6) C0 has K rho^(-1/6)."""
    x, y = sp.symbols("x y", real=True)
    L = sp.Symbol("L", positive=True)
    m = sp.Matrix([sp.sqrt(1 - y ** 2), y])
    mp = sp.Matrix([-y, sp.sqrt(1 - y ** 2)])
    C = L * m * m.T + mp * mp.T / L
    K = sp.simplify(brioschi_gaussian_curvature(C[0, 0], C[0, 1], C[1, 1], x, y))
    assert sp.simplify(K - (L - 1 / L)) == 0
    d = sp.Symbol("d", positive=True)
    Kf = sp.simplify(brioschi_gaussian_curvature(d * C[0, 0], d * C[0, 1], d * C[1, 1], x, y))
    assert sp.simplify(Kf - (L - 1 / L) / d) == 0
    lam = float(E.lambda1(0.5, 0.25))
    assert lam < 1 and lam ** 2 - lam ** -2 < 0
    assert np.allclose(ribbon_director(np.array([0.5])), [[np.sqrt(0.75), 0.5]])


@pytest.mark.parametrize("model", MODELS)
def test_bending_optimal_angle_when_K_negative(model):
    """On the stretching optimum (C = C_optimal, a^2 = m.Cm), with principal curvatures k1, k2
    and n at the angle phi from the k1 direction (a1hat = k1 cos^2 + k2 sin^2):
    (2H - a1hat) a1hat = K + (H^2 - K) sin^2(2 phi), so f3 = A H^2 + B K + S sin^2(2 phi) with
    S = -(coefficient) s (H^2 - K): for K < 0 (H^2 - K > 0) the bending optimum is phi = 45 deg
    (n bisects the principal directions) if s > 0, phi = 0/90 deg if s < 0, degenerate at s = 0;
    and A > 0 makes H = 0 optimal (then n is an asymptotic direction, a1hat = 0)."""
    k1, k2, ph = sp.symbols("k1 k2 phi", real=True)
    s0, s = sp.Rational(1, 2), sp.Symbol("s", real=True)
    m = sp.Matrix([1, 0])
    C = E.C_optimal(m, s0, s, model)
    H, K = (k1 + k2) / 2, k1 * k2
    a1 = k1 * sp.cos(ph) ** 2 + k2 * sp.sin(ph) ** 2
    assert sp.simplify(sp.expand_trig((2 * H - a1) * a1 - K - (H ** 2 - K) * sp.sin(2 * ph) ** 2)) == 0
    f3 = E.bending_density_f3(C, m, H, K, a1, s0, s, model)
    dS = sp.simplify(sp.diff(f3, ph) / sp.diff(sp.sin(2 * ph) ** 2, ph))  # df3/d(sin^2 2phi)
    assert sp.simplify(sp.diff(dS, ph)) == 0
    Ka = sp.Symbol("Ka", positive=True)
    for sv in (sp.Rational(1, 4), sp.Rational(-1, 4)):
        # saddle with H = 0: k1 = -k2 = sqrt(Ka)
        val = dS.subs(s, sv).subs({k1: sp.sqrt(Ka), k2: -sp.sqrt(Ka)})
        assert sp.sign(sp.simplify(val / Ka)) == -sp.sign(sv)
    assert sp.simplify(dS.subs(s, 0)) == 0
    # H^2 coefficient positive at the optimum angle (H = 0 is optimal for fixed K)
    hh = sp.Symbol("hh", real=True)
    # a1hat at phi = 45 deg is (k1 + k2)/2 = H
    s4 = sp.Rational(1, 4)
    f3H = E.bending_density_f3(E.C_optimal(m, s0, s4, model), m, hh, -Ka, hh, s0, s4, model)
    assert sp.diff(f3H, hh, 2).is_positive


@pytest.mark.parametrize("model", MODELS)
def test_bending_optimum_on_negative_K_is_the_numerical_minimum(model):
    """``bending_optimum_on_negative_K`` (H = 0, φ = 45°) against a brute-force minimisation of f3 over
    H and φ on the same metric (scipy, several starts): the same value to 1e-9, at H = 0 and φ = 45°;
    K equal to Gauss's curvature of the (dilated) C0 by Brioschi's formula is tested above."""
    from scipy.optimize import minimize

    s0, s = 0.5, 0.2
    ref = E.bending_optimum_on_negative_K(s0, s, model)
    m = np.array([1.0, 0.0])
    C = np.asarray(E.C_optimal(m, s0, s, model), dtype=float)
    K = ref["K"]
    J = np.sqrt(np.linalg.det(C))
    lam = float(E.lambda1(s0, s))
    assert K == pytest.approx((lam ** 2 - lam ** -2) / J, rel=1e-12) and K < 0

    def f3(p):
        H, ph = p
        r = np.sqrt(H * H - K)
        return float(E.bending_density_f3(C, m, H, K, (H + r) * np.cos(ph) ** 2 + (H - r) * np.sin(ph) ** 2,
                                          s0, s, model))
    best = min((minimize(f3, [H0, p0], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15})
                for H0 in (-0.5, 0.0, 0.5) for p0 in (0.1, 0.8, 1.4)), key=lambda r: r.fun)
    assert best.fun == pytest.approx(ref["f3"], rel=1e-9)
    assert abs(best.x[0]) < 1e-6 and abs(np.degrees(best.x[1]) % 90 - 45) < 1e-4
    assert ref["f3_principal"] == pytest.approx(f3([0.0, 0.0]), rel=1e-12) and ref["f3_principal"] > ref["f3"]
    with pytest.raises(ValueError):
        E.bending_optimum_on_negative_K(0.5, -0.2, model)


def test_flat_spiral_is_a_planar_twist():
    """At alpha_flat the optimal shape is planar, y = dilation r (cos theta', sin theta', 0), with
    the in-plane twist theta' - theta = q ln r, q = lambda1 - 1/lambda1 (closed form from
    tan alpha = lambda1), its metric is C_optimal (complex step) and its bending energy is 0."""
    for model in MODELS:
        s0, s = 0.5, 0.25
        dc = DefectCone(s0, s, alpha_flat_deg(s0, s), model)
        lam = dc.lambda1
        assert dc.q == pytest.approx(lam - 1 / lam, rel=1e-12)
        x, y = RNG.uniform(-1, 1, (2, 30))
        P = dc.shape(x, y)
        assert np.max(np.abs(P[:, 2])) < 1e-6 * np.max(np.abs(P))  # cos(beta) = sqrt(1 - c_tt^2) ~ 1e-8
        gx = dc.shape(x + 1j * EPS, y + 0j).imag / EPS
        gy = dc.shape(x + 0j, y + 1j * EPS).imag / EPS
        G = np.stack([gx, gy], -1)
        assert np.max(np.abs(np.swapaxes(G, -1, -2) @ G - dc.C_target(x, y))) < 1e-12
        en = dc.energy(0.01, 0.1, 1.0)
        assert en["bending"] == pytest.approx(0, abs=1e-12)
