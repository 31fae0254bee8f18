"""What each kind of singularity does to the stiffness and the errors, the physical units
of K, and the monotonicity of Level 2's f_i in eps (independent computations throughout)."""

import numpy as np
import pytest
from scipy.optimize import brentq

from deltalib import Geometry, casestudy, fk, ik, jacobian
from deltalib.accuracy import boundary_distance, box_maximum, geometric_error
from deltalib.design import error_curves, prescribed_points
from deltalib.kinematics import jacobian_factors, singularity_measures
from deltalib.stiffness import stiffness_indices, stiffness_matrix
from deltalib.usable import input_box_type1, ray_profile

G = Geometry(a=30, b=70, R=20, r=10)
G_STAR = Geometry(**dict(zip("abRr", casestudy.SELECTED)))


def _type1_ray(n_gap=12):
    """Points from home along (1, 0, -1) ever closer to the boundary, where leg 1 stretches."""
    d = np.array([1.0, 0.0, -1.0]) / np.sqrt(2.0)
    s_b = float(boundary_distance(G, G.home, d))
    gaps = np.logspace(-1, -n_gap, n_gap)  # cm left to the boundary
    return G.home + (s_b - gaps)[:, None] * d, gaps


def test_type1_stretched_leg_is_stiff_along_itself_and_kappa_stays_bounded():
    P, _ = _type1_ray()
    t1, t2 = singularity_measures(G, P)
    assert np.all(np.diff(t1) < 0) and t1[-1] < 1e-6          # approaching a type I pose
    assert t2.min() > 0.3                                       # far from type II
    K = stiffness_matrix(G, P)
    n, dth = jacobian_factors(G, P)
    leg = np.argmin(np.abs(dth[-1]))
    k_leg = np.einsum("nk,nkl,nl->n", n[:, leg], K, n[:, leg])
    assert np.all(np.diff(k_leg) > 0) and k_leg[-1] / k_leg[0] > 1e8   # stiffness along the leg -> inf
    # kappa_s = 1/sigma_min(K) = sigma_max(J)^2, by an SVD of J (independent of the eigen-solver)
    kappa_svd = np.linalg.svd(jacobian(G, P), compute_uv=False)[:, 0] ** 2
    assert np.all(np.isfinite(kappa_svd)) and kappa_svd.max() < 2.0 * kappa_svd[0]
    prof = ray_profile(G, G.home, [1.0, 0.0, -1.0], np.linspace(0.0, 1.0, 2001))
    assert np.nanmax(prof.kappa_s) < 2000.0 and np.isfinite(prof.kappa_s[-1])
    k_np = stiffness_indices(G, prof.points[:1500], backend="numpy")[0]
    np.testing.assert_allclose(prof.kappa_s[:1500], k_np, rtol=1e-10)


def test_type2_kappa_grows_without_bound():
    """On the ray +x at z = 67, det Jp changes sign before the boundary; kappa_s ~ 1/det^2."""
    c, d = np.array([0.0, 0.0, 67.0]), np.array([1.0, 0.0, 0.0])
    s_b = float(boundary_distance(G, c, d))
    det = lambda s: float(np.linalg.det(jacobian_factors(G, c + s * d)[0]))
    s_star = brentq(det, 0.5 * s_b, s_b * (1 - 1e-12), xtol=1e-14)
    assert s_star < s_b - 0.5                                    # strictly inside W
    offs = np.logspace(-1, -6, 6)
    P = c + (s_star - offs)[:, None] * d
    kappa = stiffness_indices(G, P, backend="numpy")[0]
    t2 = singularity_measures(G, P)[1]
    assert np.all(np.diff(kappa) > 0) and kappa[-1] > 1e12
    prod = kappa * t2**2
    assert prod.max() / prod.min() < 1.5                         # the 1/det^2 law
    # the same on the compiled path
    kappa_b = stiffness_indices(G, P, backend="auto")[0]
    np.testing.assert_allclose(kappa_b, kappa, rtol=1e-6)
    # and at the boundary itself (type I) kappa_s is finite again
    pr = ray_profile(G, c, d, np.array([0.0, 1.0]))
    assert 1e3 < pr.kappa_s[-1] < 1e4 and pr.type1[-1] < 1e-6


def test_type1_error_stays_finite_type2_error_blows_up():
    P, _ = _type1_ray(8)
    e = geometric_error(G, P, 1.09e-3).overall
    assert np.all(np.isfinite(e)) and e.max() < 0.1
    c, d = np.array([0.0, 0.0, 67.0]), np.array([1.0, 0.0, 0.0])
    det = lambda s: float(np.linalg.det(jacobian_factors(G, c + s * d)[0]))
    s_star = brentq(det, 30.0, 59.0, xtol=1e-14)
    near = c + (s_star - np.array([1e-1, 1e-2, 1e-3]))[:, None] * d
    e2 = geometric_error(G, near, 1e-6).overall
    assert np.all(np.diff(e2) > 0) and e2[-1] > 100 * e.max() * 1e-6 / 1.09e-3


def test_stiffness_in_newtons_per_mm_matches_a_sprung_deflection():
    """K = k (J J^T)^-1 with k in N m/rad: in SI, K is in N/m; from the model in cm,
    K [N/mm] = 10 k (J J^T)^-1 [1/cm^2].  Checked against FK of theta + J^T F / k."""
    k = 5000.0                                                 # N m / rad
    g_m = G_STAR.scaled(0.01)                                  # metres
    P_m = g_m.home + np.array([0.02, -0.01, 0.03])
    K_si = stiffness_matrix(g_m, P_m, k=k)                      # N/m
    F = np.array([10.0, -20.0, 30.0])                           # N
    th = ik(g_m, P_m)
    J = jacobian(g_m, P_m)                                      # m / rad
    dP_fd = fk(g_m, th + J.T @ F / k) - P_m                     # m
    dP_lin = np.linalg.solve(K_si, F)
    assert np.linalg.norm(dP_fd - dP_lin) < 2e-2 * np.linalg.norm(dP_lin)
    # halving the load halves the deflection up to second order
    dP_half = fk(g_m, th + J.T @ (F / 2) / k) - P_m
    assert np.linalg.norm(2 * dP_half - dP_lin) < 0.5 * np.linalg.norm(dP_fd - dP_lin)
    K_cm = stiffness_matrix(G_STAR, 100.0 * P_m, k=1.0)        # 1/cm^2
    np.testing.assert_allclose(10.0 * k * K_cm, K_si / 1000.0, rtol=1e-10)   # N/mm
    # kappa_s is a compliance: kappa_s[cm^2] / (10 k) is the largest deflection per newton, mm/N
    kappa_cm = float(stiffness_indices(G_STAR, 100.0 * P_m)[0])
    w, V = np.linalg.eigh(K_si)
    assert np.isclose(kappa_cm / (10 * k), 1000.0 / w[0], rtol=1e-9)


@pytest.mark.parametrize("design", [
    G_STAR,
    Geometry(**dict(zip("abRr", casestudy.TABLE_6_4[3][0]))),
    Geometry(a=30, b=70, R=20, r=10),
])
def test_level2_errors_grow_with_eps(design):
    """f_i(eps) = u, v, w - targets grows with eps on a fine scan: the argument is that the
    input boxes are nested (eps1 < eps2 gives box1 inside box2), so the true maximum over a
    box cannot fall; Algorithm 1's corner maximum equals it while no input box contains a
    type I configuration, which we check at the worst points."""
    pts = prescribed_points(design, casestudy.BOX, None, (9, 9, 7))
    eps = np.radians(np.linspace(0.001, 0.5, 120))
    curves = error_curves(design, pts, eps)
    assert np.all(np.diff(curves, axis=0) > 0)
    # nested boxes: the whole-box maximum at one point is monotone as well, and the corners attain it
    p = pts[np.argmax(np.linalg.norm(pts - design.home, axis=1))]
    prev = 0.0
    for e in np.radians([0.05, 0.2, 0.5]):
        assert not input_box_type1(design, p, e)[0]
        whole, corner = box_maximum(design, p, e, n=5), geometric_error(design, p, e)
        assert whole.overall >= prev
        assert whole.overall == pytest.approx(float(corner.overall), rel=1e-6)
        prev = whole.overall


def test_input_box_type1_detects_the_condition():
    d = np.array([1.0, 0.0, 0.0])
    c = np.array([0.0, 0.0, 67.0])
    s_b = float(boundary_distance(G, c, d))
    q = c + 0.999999 * s_b * d
    assert input_box_type1(G, q, 0.01)[0]
    assert not input_box_type1(G, c, 0.01)[0]
    # where the condition holds, corners give the whole-box maximum; where it fails here, not
    whole, corner = box_maximum(G, q, 0.01), geometric_error(G, q, 0.01)
    assert max(float(w) / float(k) - 1 for w, k in zip(whole, corner)) > 1e-3


def test_theta3_sign_with_theta2_plus_pi_is_the_same_posture():
    sol = ik(G, G.home + [5.0, -3.0, 4.0], passive=True)
    t2, t3 = sol.theta2, sol.theta3
    v1 = np.stack([np.sin(t3) * np.cos(t2), np.cos(t3), np.sin(t3) * np.sin(t2)], -1)
    v2 = np.stack([np.sin(-t3) * np.cos(t2 + np.pi), np.cos(-t3), np.sin(-t3) * np.sin(t2 + np.pi)], -1)
    np.testing.assert_allclose(v1, v2, atol=1e-15)
    # and v1 is the distal link's direction in the leg frame (e_i, f_i, z)
    from deltalib.geometry import E
    n, _ = jacobian_factors(G, G.home + [5.0, -3.0, 4.0])
    f = np.stack([-E[:, 1], E[:, 0], 0 * E[:, 0]], -1)
    leg = np.stack([np.einsum("ik,ik->i", n, E), np.einsum("ik,ik->i", n, f), n[:, 2]], -1)
    np.testing.assert_allclose(leg, v1, atol=1e-12)
