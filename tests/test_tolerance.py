"""The manufacturing-tolerance model and its four estimators (deltalib.tolerance).

References computed here without the module's arithmetic: the built robot is assembled
from its joints with rotation matrices and solved by Newton's method on the three loop
closures, or built as a deltalib.robot.Robot and solved by its own forward kinematics;
derivatives by central differences; the worst case by enumerating every vertex of the
tolerance box.  Deviations are of the robot's 33 parameters (deltalib.robot.NAMES);
``tl.from_classic`` places the 18 of a, b, R, r, phi, theta0."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib import casestudy
from deltalib import robot as rb
from deltalib import tolerance as tl
from deltalib.accuracy import geometric_error
from deltalib.errors import AssemblyError, DeltaError, InputError, UnreachableError
from deltalib.geometry import Geometry
from deltalib.kinematics import fk, ik, jacobian

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
G = Geometry(a=30, b=70, R=20, r=10)


def random_geometry(rng):
    """A design within the side constraints of section 6.1."""
    lo, hi = zip(*(casestudy.SIDE_CONSTRAINTS[k] for k in ("a", "b", "R", "r")))
    while True:
        a, b, R, r = rng.uniform(lo, hi)
        if b > abs(R + a - r) + 5:
            return Geometry(a=a, b=b, R=R, r=r)


def random_point(g, rng, spread=0.25):
    """A reachable point about home, regular enough for the model."""
    while True:
        P = g.home + rng.uniform(-1, 1, 3) * spread * np.array([g.a, g.a, 0.5 * g.a])
        try:
            jacobian(g, P)
        except DeltaError:
            continue
        return P


def built_by_newton(g, theta, q, start):
    """The built robot's pose from its joints, by Newton's method on |C_i - B_i| = b_i."""
    a = g.a + q[0:3]
    b = g.b + q[3:6]
    R = g.R + q[6:9]
    r = g.r + q[9:12]
    phi0 = np.radians([0.0, 120.0, 240.0])
    th = np.asarray(theta) + q[15:18]

    def rot(angle):
        c, s = math.cos(angle), math.sin(angle)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])

    A = [rot(phi0[i] + q[12 + i]) @ [R[i], 0, 0] for i in range(3)]
    B = [A[i] + rot(phi0[i] + q[12 + i]) @ [a[i] * math.cos(th[i]), 0, a[i] * math.sin(th[i])]
         for i in range(3)]
    P = np.array(start, float)
    for _ in range(60):
        C = [P + rot(phi0[i]) @ [r[i], 0, 0] for i in range(3)]
        D = np.array([C[i] - B[i] for i in range(3)])
        f = np.sum(D * D, axis=1) - b**2
        P = P - np.linalg.solve(2 * D, f)
    return P


def deviation_33(rng, length, angle):
    """A random deviation of all 33 parameters: lengths within +/- length, angles within
    +/- angle (radians)."""
    ang = np.isin(tl.KIND, [rb.PARAMETERS.index(p) for p in rb.ANGLES])
    return np.where(ang, rng.uniform(-angle, angle, 33), rng.uniform(-length, length, 33))


def test_zero_deviation_is_the_nominal_robot():
    rng = np.random.default_rng(0)
    for _ in range(5):
        g = random_geometry(rng)
        theta = rng.uniform(-0.4, 0.6, (20, 3))
        P, ok = fk(g, theta, invalid="nan")
        Pb = tl.built_fk(g, theta[ok], np.zeros(33))
        np.testing.assert_allclose(Pb, P[ok], atol=1e-10 * g.b)
        pts = np.array([random_point(g, rng) for _ in range(10)])
        np.testing.assert_allclose(tl.pose_error(g, pts, np.zeros(33)), 0.0, atol=1e-10 * g.b)


def test_built_robot_against_newton_on_its_joints():
    rng = np.random.default_rng(1)
    for _ in range(20):
        g = random_geometry(rng)
        P0 = random_point(g, rng)
        q = np.concatenate([rng.uniform(-0.3, 0.3, 12), rng.uniform(-0.01, 0.01, 6)])
        e = tl.pose_error(g, P0, tl.from_classic(q))
        ref = built_by_newton(g, ik(g, P0), q, P0)
        np.testing.assert_allclose(P0 + e, ref, atol=1e-9 * g.b)


def test_sensitivity_against_central_differences():
    rng = np.random.default_rng(2)
    for _ in range(8):
        g = random_geometry(rng)
        P0 = random_point(g, rng)
        q = deviation_33(rng, 0.2, 0.005)
        S = tl.sensitivity(g, P0, q)
        h = 1e-6
        num = np.empty((3, 33))
        for j in range(33):
            d = np.zeros(33)
            d[j] = h
            num[:, j] = (tl.pose_error(g, P0, q + d) - tl.pose_error(g, P0, q - d)) / (2 * h)
        np.testing.assert_allclose(S, num, atol=1e-6 * np.abs(S).max())


def test_actuator_columns_are_the_jacobian_and_legs_share_a_direction():
    pts = G_STAR.home + np.array([[0, 0, 0], [10, -5, 8], [-15, 12, -10.0]])
    S = tl.sensitivity(G_STAR, pts)
    np.testing.assert_allclose(S[:, :, tl.class_mask("eps")], jacobian(G_STAR, pts), atol=1e-10)
    # every parameter of leg i moves P along the same column of Jp^-1 (rank one per leg)
    for leg in range(3):
        cols = S[:, :, tl.LEG == leg]
        sv = np.linalg.svd(cols, compute_uv=False)
        assert np.all(sv[:, 1] <= 1e-9 * sv[:, 0])


def test_eps_only_worst_case_is_algorithm_1():
    pts = G_STAR.home + np.array([[0, 0, 0], [20, 20, 15], [-20, 10, -15.0]])
    eps = math.radians(0.13)
    wc = tl.worst_case(G_STAR, pts, tl.tolerance_vector(0, 0, eps), method="enumerate").estimate
    ref = geometric_error(G_STAR, pts, eps, backend="numpy")
    for a, b in zip(wc, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12)


def test_vertex_search_finds_the_enumerated_worst_case():
    rng = np.random.default_rng(3)
    for k in range(4):
        g = random_geometry(rng) if k else G_STAR
        pts = np.array([random_point(g, rng) for _ in range(3)])
        tol = tl.tolerance_vector(0.05 * g.r / 10, math.radians(0.05), 0.0)
        v = tl.worst_case(g, pts, tol).estimate.array()
        ex = tl.worst_case(g, pts, tol, method="enumerate").estimate.array()
        np.testing.assert_allclose(v, ex, rtol=1e-12)


def test_bounded_optimisation_does_not_beat_the_vertices():
    pts = G_STAR.home + np.array([[0, 0, 0], [20, 20, 15], [-20, -20, -15.0]])
    tol = tl.tolerance_vector(0.05, math.radians(0.02), math.radians(0.05))
    v = tl.worst_case(G_STAR, pts, tol).estimate.array()
    o = tl.worst_case(G_STAR, pts, tol, method="optimize").estimate.array()
    assert np.all(o >= v)
    np.testing.assert_allclose(o, v, rtol=1e-9)


def test_linear_against_worst_case_gap_is_first_order():
    P0 = G_STAR.home + np.array([12.0, -8.0, 6.0])
    gaps = []
    for T in (0.1, 0.01, 0.001):
        tol = tl.tolerance_vector(T, 0.0, 0.0)
        lin = tl.linear(G_STAR, P0, tol).array()
        wc = tl.worst_case(G_STAR, P0, tol).estimate.array()
        gaps.append(np.abs(wc - lin) / wc)
    gaps = np.array(gaps)
    # relative gap O(T): each tenfold smaller T gives about a tenfold smaller gap
    ratios = gaps[:-1] / gaps[1:]
    assert np.all((ratios > 5) & (ratios < 20)), ratios
    assert np.all(gaps[-1] < 1e-3)


def test_monte_carlo_below_worst_case_and_certified_above():
    rng = np.random.default_rng(4)
    for k in range(6):
        g = random_geometry(rng)
        P0 = random_point(g, rng, spread=0.15)
        tol = tl.tolerance_vector(rng.uniform(0.005, 0.05), math.radians(rng.uniform(0, 0.05)),
                                  math.radians(rng.uniform(0, 0.1)))
        wc = tl.worst_case(g, P0, tol).estimate.array()
        mc = tl.monte_carlo(g, P0, tol, samples=2000, seed=k).estimate.array()
        assert np.all(mc <= wc * (1 + 1e-12))
        cert = tl.certified(g, tol, point=P0)
        assert np.all(cert.upper.array() >= wc)
        assert np.all(cert.upper.array() <= 1.5 * wc)  # and it is a useful bound here


def test_certified_over_a_box_covers_its_grid():
    tol = tl.tolerance_vector(0.01, 0.0, math.radians(0.02))
    box, center = (4.0, 4.0, 3.0), G_STAR.home + np.array([15.0, 15.0, 10.0])
    cert = tl.certified(G_STAR, tol, box=box, center=center, max_boxes=60)
    from deltalib.workspace import box_grid

    pts = box_grid(box, center, (5, 5, 4)).reshape(-1, 3)
    wc = tl.worst_case(G_STAR, pts, tol).estimate.array().max(axis=0)
    assert np.all(cert.upper.array() >= wc)
    assert np.all(cert.lower.array() <= wc * (1 + 1e-9) + 1e-12)


def test_certified_reports_its_progress():
    """``progress(n, max_boxes)`` after each bisection, with n growing by the two halves, and
    ``progress(n, n)`` at the end with the certificate's count; reporting changes nothing."""
    tol = tl.tolerance_vector(0.01, 0.0, math.radians(0.02))
    box, center = (4.0, 4.0, 3.0), G_STAR.home + np.array([15.0, 15.0, 10.0])
    calls = []
    cert = tl.certified(G_STAR, tol, box=box, center=center, max_boxes=40, rtol=1e-3,
                        progress=lambda n, total: calls.append((n, total)))
    assert calls[-1] == (cert.n_boxes, cert.n_boxes)
    steps = calls[:-1]
    assert steps and all(total == 40 for _, total in steps)
    assert all(b - a == 2 for (a, _), (b, _) in zip(steps, steps[1:])) and steps[-1][0] <= 40
    quiet = tl.certified(G_STAR, tol, box=box, center=center, max_boxes=40, rtol=1e-3)
    assert quiet.upper == cert.upper and quiet.lower == cert.lower and quiet.n_boxes == cert.n_boxes


def test_certified_snapshots_are_the_runs_of_smaller_budgets():
    """One branch and bound to 40 sub-boxes keeps, at the budgets asked, the certificate
    that a run with that budget gives (each run separately here); a budget below the
    box's first subdivision is refused by name."""
    tol = tl.tolerance_vector(0.01, 0.0, math.radians(0.02))
    box, center = (4.0, 4.0, 3.0), G_STAR.home + np.array([15.0, 15.0, 10.0])
    big = tl.certified(G_STAR, tol, box=box, center=center, max_boxes=40, rtol=1e-3, snapshots=(9, 20, 40))
    assert set(big.snapshots) == {9, 20, 40}
    for budget, snap in big.snapshots.items():
        alone = tl.certified(G_STAR, tol, box=box, center=center, max_boxes=budget, rtol=1e-3)
        assert snap.upper == alone.upper and snap.lower == alone.lower
        assert (snap.n_boxes, snap.converged) == (alone.n_boxes, alone.converged)
    assert big.snapshots[40].upper == big.upper and big.snapshots[9].n_boxes < big.snapshots[20].n_boxes
    assert np.all(big.snapshots[9].upper.array() >= big.upper.array())
    with pytest.raises(InputError, match="between 1 and max_boxes"):
        tl.certified(G_STAR, tol, box=box, center=center, max_boxes=40, snapshots=(50,))
    with pytest.raises(InputError, match="another subdivision of the box"):
        tl.certified(G_STAR, tol, box=casestudy.BOX, max_boxes=60, snapshots=(10,))


def test_mirror_symmetry_of_the_worst_case():
    P0 = np.array([[7.0, 9.0, 70.0], [-12.0, 4.0, 80.0]])
    tol = tl.tolerance_vector(0.02, math.radians(0.03), math.radians(0.05))
    a = tl.worst_case(G_STAR, P0, tol).estimate.array()
    b = tl.worst_case(G_STAR, P0 * [1, -1, 1], tol).estimate.array()
    np.testing.assert_allclose(a, b, rtol=1e-9)


def test_monte_carlo_is_seeded_and_ordered():
    P0 = G_STAR.home + [5.0, 5.0, 5.0]
    tol = tl.tolerance_vector(0.02, math.radians(0.02), 0.0)
    for dist in ("uniform", "normal"):
        m1 = tl.monte_carlo(G_STAR, P0, tol, samples=500, seed=7, distribution=dist)
        m2 = tl.monte_carlo(G_STAR, P0, tol, samples=500, seed=7, distribution=dist)
        np.testing.assert_array_equal(m1.estimate.array(), m2.estimate.array())
        q = np.array([m1.quantiles[p].array() for p in tl.QUANTILES])
        assert np.all(np.diff(q, axis=0) >= 0) and np.all(q[-1] <= m1.estimate.array())
    u = tl.sample_deviations(tol, 20000, seed=1, distribution="normal")
    assert np.all(np.abs(u) <= tol)
    nz = tol > 0
    np.testing.assert_allclose(u[:, nz].std(axis=0), tol[nz] / 3 * 0.986, rtol=0.05)  # sigma of the truncated normal
    n = tl.monte_carlo(G_STAR, P0, tol, samples=4000, seed=1, distribution="normal")
    uu = tl.monte_carlo(G_STAR, P0, tol, samples=4000, seed=1, distribution="uniform")
    assert n.quantiles[0.9].dx < uu.quantiles[0.9].dx  # a normal budget is tighter


def test_allowable_length_meets_the_targets_and_one_percent_more_does_not():
    grid = (4, 4, 3)
    eps = math.radians(0.05)
    res = tl.allowable_length(G_STAR, casestudy.TARGETS, box=casestudy.BOX, grid=grid, eps_rad=eps)
    pts = tl.prescribed_points(G_STAR, casestudy.BOX, None, grid)

    def errs(T):
        return tl.worst_case(G_STAR, pts, tl.tolerance_vector(T, 0, eps)).estimate.array().max(axis=0)[:3]

    assert np.all(errs(res.tol_length) <= casestudy.TARGETS)
    assert np.any(errs(1.01 * res.tol_length) > casestudy.TARGETS)
    assert res.axis in "xyz"


def test_tradeoff_decreases_and_reaches_level2():
    from deltalib.design import level2

    grid = (3, 3, 3)
    l2 = level2(G_STAR, casestudy.TARGETS, box=casestudy.BOX, grid=grid)
    eps = l2.eps_d_rad * np.array([0.0, 0.5, 0.9, 1.05])
    T = tl.tradeoff(G_STAR, casestudy.TARGETS, eps, grid=grid)
    assert np.all(np.diff(T[:3]) < 0) and T[2] > 0
    assert math.isnan(T[3])  # beyond Level 2's eps_d no length tolerance is left


@pytest.mark.parametrize("tol, match", [
    (np.zeros(17), "vector of 33"),
    (np.r_[np.full(32, 0.001), -1.0], "hp_3 .index 32"),
    (np.r_[np.nan, np.zeros(32)], "R_1 .index 0"),
    (tl.deviation(b_1=100.0), "b_1 .index 21. = 100 is not smaller"),
    (tl.deviation(tilt_radial_2=math.radians(50)), "tilt_radial_2 .index 10. = 50 degrees"),
    (tl.deviation(psi_1=2.0), "psi_1 .index 27. = 2 rad must be below pi/2"),
])
def test_bad_tolerances_are_named(tol, match):
    with pytest.raises(InputError, match=match):
        tl.linear(G_STAR, G_STAR.home, tol)


def test_other_bad_input():
    tol = tl.tolerance_vector(0.01)
    with pytest.raises(InputError, match="tol_length=-1"):
        tl.tolerance_vector(-1)
    with pytest.raises(UnreachableError):
        tl.worst_case(G_STAR, [0, 0, 500.0], tol)
    with pytest.raises(InputError, match="distribution"):
        tl.monte_carlo(G_STAR, G_STAR.home, tol, distribution="cauchy")
    with pytest.raises(InputError, match="samples"):
        tl.monte_carlo(G_STAR, G_STAR.home, tol, samples=0)
    with pytest.raises(InputError, match="deviation contains NaN"):
        tl.pose_error(G_STAR, G_STAR.home, np.r_[np.nan, np.zeros(32)])
    with pytest.raises(DeltaError, match="method"):
        tl.worst_case(G_STAR, G_STAR.home, tol, method="guess")
    with pytest.raises(InputError, match="exactly one"):
        tl.certified(G_STAR, tol)
    q = tl.deviation(b_1=-79.0)  # a distal link far too short to close
    with pytest.raises(AssemblyError, match="b_1 = -79"):
        tl.pose_error(G_STAR, G_STAR.home, q)
    with pytest.raises(DeltaError, match="missed even with exact links"):
        tl.allowable_length(G_STAR, casestudy.TARGETS, grid=(2, 2, 2), eps_rad=math.radians(0.5))


def test_built_joints_close_every_leg():
    rng = np.random.default_rng(5)
    q = np.concatenate([rng.uniform(-1, 1, 12), rng.uniform(-0.05, 0.05, 6)])
    j = tl.built_joints(G_STAR, G_STAR.home + [3.0, -4.0, 5.0], tl.from_classic(q))
    np.testing.assert_allclose(np.linalg.norm(j["C"] - j["B"], axis=1), G_STAR.b + q[3:6], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(j["B"] - j["A"], axis=1), G_STAR.a + q[0:3], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(j["A"], axis=1), G_STAR.R + q[6:9], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(j["C"] - j["P"], axis=1), G_STAR.r + q[9:12], rtol=1e-12)



def test_kernel_errors_equal_the_numpy_path():
    pytest.importorskip("numba")  # the compiled path is optional
    from deltalib.kernels import tolerance as tk

    rng = np.random.default_rng(6)
    for _ in range(3):
        g = random_geometry(rng)
        P = np.array([random_point(g, rng) for _ in range(7)])
        theta = ik(g, P)
        q = np.stack([deviation_33(rng, 0.3, 0.01) for _ in range(5)])
        ref_ = tl.reference(g)
        cols = np.arange(33)
        for homed in (False, True):
            e, ok = tk.errors(ref_.base, ref_.trig, P, theta, q[None], cols, ref_.home, np.zeros(3), homed)
            f = tl.homed_error if homed else tl.pose_error
            ref = f(g, P[:, None, :], q[None, :, :])
            assert ok.all()
            np.testing.assert_allclose(e, ref, rtol=0, atol=1e-9)
    ref_ = tl.reference(G_STAR)
    bad = np.zeros((1, 1, 1))
    bad[0, 0, 0] = -79.0
    e, ok = tk.errors(ref_.base, ref_.trig, G_STAR.home[None], ik(G_STAR, G_STAR.home)[None], bad,
                      np.array([tl.PARAMETERS.index("b_1")]), ref_.home, np.zeros(3), False)
    assert not ok.any() and np.isnan(e).all()


def test_both_backends_agree():
    pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    g = random_geometry(rng)
    P = np.array([random_point(g, rng, spread=0.15) for _ in range(40)])
    tol = tl.tolerance_vector(0.02, math.radians(0.02), math.radians(0.03))
    for method in ("vertex", "enumerate"):
        a = tl.worst_case(g, P[:4] if method == "enumerate" else P, tol, method=method, backend="numpy")
        b = tl.worst_case(g, P[:4] if method == "enumerate" else P, tol, method=method, backend="numba")
        np.testing.assert_allclose(a.estimate.array(), b.estimate.array(), rtol=0, atol=1e-9)
    for dist in ("uniform", "normal"):
        a = tl.monte_carlo(g, P, tol, samples=777, seed=5, distribution=dist, backend="numpy")
        b = tl.monte_carlo(g, P, tol, samples=777, seed=5, distribution=dist, backend="numba")
        np.testing.assert_allclose(a.estimate.array(), b.estimate.array(), rtol=0, atol=1e-9)
        for p in tl.QUANTILES:
            np.testing.assert_allclose(a.quantiles[p].array(), b.quantiles[p].array(), rtol=0, atol=1e-9)
    with pytest.raises(AssemblyError):
        tl.monte_carlo(G_STAR, G_STAR.home, tl.deviation(b_1=79.0, b_2=79.0, b_3=79.0),
                       samples=50, backend="numba")
    with pytest.raises(DeltaError, match="backend"):
        tl.worst_case(G_STAR, G_STAR.home, tl.tolerance_vector(0.01), backend="gpu")
