"""Tolerances on the whole robot model (deltalib.tolerance over deltalib.robot): every one
of the 33 parameters, around any reference robot; the worst case against enumeration and
a continuous optimiser (and the box's interior maximum of issue 20); the certified bound
for every class; errors after homing; the allocation against brute force and its KKT
conditions; the class budget.

Independent references: the built robot as a deltalib.robot.Robot solved by its own
forward kinematics; central differences; enumeration of vertices and of sign vectors;
a grid search of the allocation problem."""

from __future__ import annotations

import math
from itertools import product

import numpy as np
import pytest

from deltalib import casestudy
from deltalib import robot as rb
from deltalib import tolerance as tl
from deltalib.errors import DeltaError, InputError
from deltalib.geometry import Geometry
from deltalib.tolerance.estimators import _zonotope_max

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
SPREAD = {"R": 0.05, "phi": 0.01, "h": 0.05, "tilt_radial": 0.01, "tilt_vertical": 0.01,
          "a": 0.05, "theta0": 0.01, "b": 0.05, "r": 0.05, "psi": 0.01, "hp": 0.05}
ANGLE = np.isin(tl.KIND, [rb.PARAMETERS.index(p) for p in rb.ANGLES])


def built(rng, g=G_STAR, scale=1.0):
    """A random robot built off the drawing g: every one of the 33 parameters deviates."""
    q = rb.Robot.nominal(g).vector()
    dq = np.concatenate([rng.normal(0.0, SPREAD[p] * scale, 3) for p in rb.PARAMETERS])
    return rb.Robot.from_vector(q + dq)


def deviation(rng, length=0.03, angle=0.003):
    return np.where(ANGLE, rng.uniform(-angle, angle, 33), rng.uniform(-length, length, 33))


def all_classes(T=0.02, A=math.radians(0.02)):
    return tl.tolerance_vector(T, A, A, tol_height=T, tol_tilt_rad=A, tol_platform_angle_rad=A)


def points(robot, rng, n=6, spread=8.0):
    home = rb.as_robot(robot).home
    return home + rng.uniform(-spread, spread, (n, 3)) * [1, 1, 0.6]


# --------------------------------------------------------------------------- the model
def test_pose_error_is_the_built_robot_of_deltalib_robot():
    """e(P, q) = fk(reference.deviated(q), ik(reference, P), reference=P) - P, with the robot
    built as a Robot and solved by deltalib.robot, for built references and all classes."""
    rng = np.random.default_rng(1)
    for k in range(6):
        ref = G_STAR if k == 0 else built(rng)
        robot = rb.as_robot(ref)
        P = points(ref, rng)
        theta = rb.ik(robot, P, backend="numpy")
        for _ in range(3):
            q = deviation(rng)
            want = rb.fk(robot.deviated(q), theta, reference=P, backend="numpy") - P
            np.testing.assert_allclose(tl.pose_error(ref, P, q), want, rtol=0, atol=1e-11)
            home = robot.home
            want_h = want - (rb.fk(robot.deviated(q), np.zeros(3), reference=home, backend="numpy") - home)
            np.testing.assert_allclose(tl.homed_error(ref, P, q), want_h, rtol=0, atol=1e-11)


def test_a_zero_deviation_is_the_reference_to_the_last_bit():
    rng = np.random.default_rng(2)
    for ref in (G_STAR, built(rng)):
        r = tl.reference(ref)
        np.testing.assert_array_equal(tl.model.table(r, np.zeros(33)), rb.leg_table(r.robot))


def test_leg_factors_are_those_of_pose_sensitivity():
    """The estimators' leg factors (built_factors) against deltalib.robot.pose_sensitivity,
    at the reference pose and, for a built robot, at its own pose."""
    rng = np.random.default_rng(3)
    for k in range(4):
        ref = G_STAR if k == 0 else built(rng)
        r = tl.reference(ref)
        P = points(ref, rng)
        th = r.ik(P)
        S = tl.sensitivity(ref, P)
        np.testing.assert_allclose(tl.model._nominal_sensitivity(r, P, th), S, rtol=0, atol=1e-12 * np.abs(S).max())
        q = deviation(rng)
        Pb = P + tl.pose_error(ref, P, q)
        want = rb.pose_sensitivity(r.robot.deviated(q), th, points=Pb)
        np.testing.assert_allclose(tl.sensitivity(ref, P, q), want, rtol=0, atol=1e-10 * np.abs(want).max())


def test_every_leg_parameter_acts_through_the_legs_effective_length():
    """Rank one per leg of de/dq over all 11 parameters of a leg, for a built reference."""
    rng = np.random.default_rng(4)
    ref = built(rng)
    S = tl.sensitivity(ref, points(ref, rng))
    for leg in range(3):
        sv = np.linalg.svd(S[:, :, tl.LEG == leg], compute_uv=False)
        assert np.all(sv[:, 1] <= 1e-9 * sv[:, 0])


def test_the_classes_cover_the_33_entries_once():
    masks = np.array([tl.class_mask(c) for c in tl.CLASSES])
    assert np.all(masks.sum(axis=0) == 1)
    assert [int(m.sum()) for m in masks] == [12, 3, 3, 6, 6, 3]
    t = tl.tolerance_vector(1.0, 2.0 * 0.1, 3.0 * 0.1, tol_height=4.0, tol_tilt_rad=5.0 * 0.1,
                            tol_platform_angle_rad=6.0 * 0.1)
    assert [float(t[m][0]) for m in masks] == [1.0, 0.2, 0.30000000000000004, 4.0, 0.5, 0.6000000000000001]
    np.testing.assert_array_equal(tl.from_classic(np.arange(18.0))[tl.CLASSIC], np.arange(18.0))


def test_monte_carlo_draws_of_the_classic_entries_do_not_depend_on_the_others():
    t0 = tl.tolerance_vector(0.01, 0.001, 0.002)
    t1 = tl.tolerance_vector(0.01, 0.001, 0.002, tol_height=0.01, tol_tilt_rad=0.001, tol_platform_angle_rad=0.001)
    for dist in ("uniform", "normal"):
        a = tl.sample_deviations(t0, 500, seed=3, distribution=dist)
        b = tl.sample_deviations(t1, 500, seed=3, distribution=dist)
        np.testing.assert_array_equal(a[:, tl.CLASSIC], b[:, tl.CLASSIC])
        assert np.all(np.abs(b) <= t1) and np.all(b != 0) and np.all(a[:, t0 == 0] == 0)


# --------------------------------------------------------------------------- estimators
def test_worst_case_against_enumeration_and_optimisation_for_every_class():
    """Built references, every class: the search is never below the enumerated vertices,
    Monte Carlo never above it, and L-BFGS-B from its result does not improve it."""
    rng = np.random.default_rng(5)
    ref = built(rng)
    P = points(ref, rng, n=2)
    A = math.radians(0.02)
    for t, bk in ((tl.tolerance_vector(0.02, A), "numpy"),  # 15 active entries each
                  (tl.tolerance_vector(0.0, tol_height=0.02, tol_tilt_rad=A, tol_platform_angle_rad=A), "numba")):
        v = tl.worst_case(ref, P, t, backend=bk)
        ex = tl.worst_case(ref, P, t, method="enumerate", backend=bk)
        assert np.all(v.estimate.array() >= ex.estimate.array() * (1 - 1e-12))
        # every deviation returned lies in the box and reaches its value
        assert np.all(np.abs(v.deviation) <= t * (1 + 1e-12))
        e = tl.pose_error(ref, P[:, None, :], v.deviation)
        got = np.concatenate([np.abs(e), np.linalg.norm(e, axis=-1)[..., None]], axis=-1)
        np.testing.assert_allclose(np.einsum("noo->no", got), v.estimate.array(), rtol=1e-12)
    op = tl.worst_case(ref, P, t, method="optimize")
    np.testing.assert_allclose(op.estimate.array(), v.estimate.array(), rtol=1e-9)
    mc = tl.monte_carlo(ref, P, all_classes(), samples=500, seed=1)
    assert np.all(mc.estimate.array() <= tl.worst_case(ref, P, all_classes()).estimate.array() * (1 + 1e-12))


def test_the_maximum_over_the_box_is_not_always_at_a_vertex():
    """Issue 20's example: G*, P = (5, 0, 54.18) cm, T = 0.05 cm, A = 0.02 deg.  Setting
    dphi_1 = 0 at the best of all 2^15 vertices beats every vertex by about 7e-7 cm, and
    the worst case finds it (on both backends)."""
    P = np.array([5.0, 0.0, 54.18])
    t = tl.tolerance_vector(0.05, math.radians(0.02))
    ex = tl.worst_case(G_STAR, P, t, method="enumerate")
    j = tl.PARAMETERS.index("phi_1")
    q = ex.deviation[0].copy()
    q[j] = 0.0
    interior = abs(float(tl.pose_error(G_STAR, P, q)[0]))
    gain = interior - float(ex.estimate.dx)
    assert 3e-7 < gain < 2e-6
    for bk in ("numpy", "numba"):
        wc = tl.worst_case(G_STAR, P, t, backend=bk)
        assert wc.interior[0] and not wc.interior[1]
        assert float(wc.estimate.dx) >= interior * (1 - 1e-12)
        assert abs(float(wc.deviation[0, j])) < 1e-3 * t[j]
    no_ascent = tl.worst_case(G_STAR, P, t, refine=False)
    assert float(no_ascent.estimate.dx) < interior


def test_linear_is_the_first_order_maximum_for_every_class_and_after_homing():
    rng = np.random.default_rng(6)
    ref = built(rng)
    P = points(ref, rng, n=3)
    t = all_classes()
    active = np.flatnonzero(t)
    S = tl.sensitivity(ref, P)
    H = rb.as_robot(ref).home
    SH = rb.pose_sensitivity(rb.as_robot(ref), np.zeros(3), points=H)
    for homed, M in ((False, S), (True, S - SH)):
        lin = tl.linear(ref, P, t, homed=homed).array()
        np.testing.assert_allclose(lin[:, :3], np.abs(M) @ t, rtol=1e-12)
        # overall: the largest |M q| over sign vectors, by a random search from below and
        # the zonotope's vertex enumeration checked against brute force on fewer entries
        G = M[..., active] * t[active]
        s = rng.choice([-1.0, 1.0], (4000, len(active)))
        sampled = np.linalg.norm(np.einsum("nkm,sm->nsk", G, s), axis=-1).max(axis=1)
        assert np.all(lin[:, 3] >= sampled * (1 - 1e-12))


def test_zonotope_maximum_against_brute_force():
    rng = np.random.default_rng(7)
    for m in (1, 2, 3, 5, 9, 12):
        G = rng.normal(size=(4, 3, m))
        if m >= 3:
            G[0, :, 1] = -2.5 * G[0, :, 0]        # parallel generators
            G[1, :, 2] = G[1, :, 0] + G[1, :, 1]  # coplanar ones
        best, arg = _zonotope_max(G)
        signs = np.array(list(product((1.0, -1.0), repeat=m)))
        brute = np.linalg.norm(np.einsum("nkm,sm->nsk", G, signs), axis=-1).max(axis=1)
        np.testing.assert_allclose(best, brute, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(np.einsum("nkm,nm->nk", G, arg), axis=-1), best, rtol=1e-12)


def test_homed_errors_vanish_at_home_and_are_a_difference_of_raw_errors():
    rng = np.random.default_rng(8)
    ref = built(rng)
    robot = rb.as_robot(ref)
    q = deviation(rng)
    np.testing.assert_allclose(tl.homed_error(ref, robot.home, q), 0.0, atol=1e-12)
    P = points(ref, rng)
    t = all_classes()
    wh = tl.worst_case(ref, P, t, homed=True)
    mh = tl.monte_carlo(ref, P, t, samples=400, seed=2, homed=True)
    assert np.all(mh.estimate.array() <= wh.estimate.array() * (1 + 1e-12))
    e = tl.homed_error(ref, P[:, None, :], wh.deviation)
    got = np.concatenate([np.abs(e), np.linalg.norm(e, axis=-1)[..., None]], axis=-1)
    np.testing.assert_allclose(np.einsum("noo->no", got), wh.estimate.array(), rtol=1e-12)
    # the homed Monte Carlo is the raw one less the error at home, sample by sample
    q = tl.sample_deviations(t, 400, seed=2)
    e = tl.pose_error(ref, P[:, None, :], q) - tl.pose_error(ref, robot.home, q)
    np.testing.assert_allclose(mh.estimate.dx, np.abs(e[..., 0]).max(axis=1), rtol=0, atol=1e-12)


def test_both_backends_agree_on_every_class():
    rng = np.random.default_rng(9)
    ref = built(rng)
    P = points(ref, rng, n=12)
    t = all_classes()
    for homed in (False, True):
        a = tl.worst_case(ref, P, t, homed=homed, backend="numpy").estimate.array()
        b = tl.worst_case(ref, P, t, homed=homed, backend="numba").estimate.array()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        a = tl.monte_carlo(ref, P, t, samples=333, seed=5, homed=homed, backend="numpy")
        b = tl.monte_carlo(ref, P, t, samples=333, seed=5, homed=homed, backend="numba")
        np.testing.assert_allclose(a.estimate.array(), b.estimate.array(), rtol=0, atol=1e-9)
        for p in tl.QUANTILES:
            np.testing.assert_allclose(a.quantiles[p].array(), b.quantiles[p].array(), rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- certified
def test_certified_covers_every_class_around_built_robots():
    pytest.importorskip("codac")
    rng = np.random.default_rng(10)
    for k in range(3):
        ref = G_STAR if k == 0 else built(rng, scale=0.5)
        P = points(ref, rng, n=1, spread=5.0)[0]
        t = all_classes(0.01, math.radians(0.01))
        wc = tl.worst_case(ref, P, t).estimate.array()
        cert = tl.certified(ref, t, point=P)
        assert np.all(cert.upper.array() >= wc) and np.all(cert.upper.array() <= 1.5 * wc)
    box, center = (3.0, 3.0, 2.0), rb.as_robot(ref).home + np.array([5.0, -4.0, 3.0])
    cert = tl.certified(ref, t, box=box, center=center, max_boxes=30)
    grid = tl.prescribed_points(ref, box, center, (3, 3, 3))
    wc = tl.worst_case(ref, grid, t).estimate.array().max(axis=0)
    assert np.all(cert.upper.array() >= wc)


def test_certified_keeps_its_classic_numbers():
    """The lengths, base angles and actuators of a drawing keep the drawing's interval
    expressions; the robot model's give a bound above the same worst case too."""
    pytest.importorskip("codac")
    from deltalib.tolerance import bound as cm

    t = tl.tolerance_vector(0.01, math.radians(0.01), math.radians(0.02))
    P = G_STAR.home + [5.0, -5.0, 5.0]
    r = tl.reference(G_STAR)
    classic = tl.certified(G_STAR, t, point=P)
    assert ("classic", G_STAR) in cm._CACHE
    from deltalib.interval import codac_rounding, require_codac

    fns = cm._functions(r, False)
    with codac_rounding():
        U, _, status = cm._sub_box_bound(require_codac(), fns, P, P, t, 1.5 * classic.lower.array()[:3], False)
    assert status == "ok"
    assert np.all(U >= classic.lower.array()) and np.all(U <= 1.5 * classic.lower.array())


# --------------------------------------------------------------------------- allowable
def test_joint_heights_lower_the_first_order_T_d():
    """Issue 20: with the joint heights at +/- T too, the first-order T_d of G* drops; the
    first-order T_d is min over points and axes of target / sum of |de/dq| (computed here
    from deltalib.robot.pose_sensitivity)."""
    grid = (5, 5, 4)
    P = tl.prescribed_points(G_STAR, casestudy.BOX, None, grid)
    S = np.abs(tl.sensitivity(G_STAR, P))
    T = {}
    for classes in (("length",), ("length", "height")):
        mask = np.any([tl.class_mask(c) for c in classes], axis=0)
        want = float(np.min(np.array(casestudy.TARGETS) / S[..., mask].sum(axis=-1)))
        got = tl.allowable_length(G_STAR, casestudy.TARGETS, points=P, classes=classes, estimator="linear")
        assert got.tol_length == pytest.approx(want, rel=1e-12)
        T[classes] = got.tol_length
    ratio = T[("length", "height")] / T[("length",)]
    assert 0.5 < ratio < 0.7
    wc = tl.allowable_length(G_STAR, casestudy.TARGETS, points=P, classes=("length", "height"))
    assert wc.tol_length == pytest.approx(T[("length", "height")], rel=0.01) and wc.tol_length < T[("length", "height")]


def test_homed_T_d_meets_the_targets_after_homing():
    grid = (3, 3, 3)
    P = tl.prescribed_points(G_STAR, casestudy.BOX, None, grid)
    res = tl.allowable_length(G_STAR, casestudy.TARGETS, points=P, homed=True)
    raw = tl.allowable_length(G_STAR, casestudy.TARGETS, points=P)
    assert res.tol_length > raw.tol_length

    def err(T):
        return tl.worst_case(G_STAR, P, tl.tolerance_vector(T), homed=True).estimate.array().max(axis=0)[:3]

    assert np.all(err(res.tol_length) <= casestudy.TARGETS)
    assert np.any(err(1.01 * res.tol_length) > casestudy.TARGETS)


def test_class_budget_splits_the_first_order_error():
    grid = (3, 3, 3)
    tol = {"length": 0.01, "height": 0.01, "angle": math.radians(0.01), "tilt": math.radians(0.01),
           "platform_angle": math.radians(0.01)}
    b = tl.class_budget(G_STAR, casestudy.TARGETS, tol, grid=grid)
    for k in range(3):
        assert sum(b.shares[c][k] for c in b.shares) == pytest.approx(1.0, rel=1e-12)
        lin = tl.linear(G_STAR, b.points[k], tl.class_tolerances(tol)).array()[k]
        assert sum(b.contribution[c][k] for c in b.contribution) == pytest.approx(lin, rel=1e-12)
    assert b.T_d["height"] > b.T_d["all"] and b.T_d["length"] > b.T_d["all"]
    assert all(b.T_d[c] >= b.T_d["all"] * (1 - 1e-6) for c in b.T_d)


# --------------------------------------------------------------------------- allocation
def test_allocation_is_the_optimum_of_the_first_order_problem():
    """Two classes, a small grid: no T on a fine grid of feasible tolerance pairs costs less
    than the allocation; its KKT conditions hold with the returned multipliers' bound."""
    grid = (3, 3, 3)
    costs = {"length": 1.0, "height": 2.0}
    P = tl.prescribed_points(G_STAR, casestudy.BOX, None, grid)
    a = tl.allocate(G_STAR, casestudy.TARGETS, costs, points=P)
    assert a.dual_bound <= a.linear_cost <= a.dual_bound * (1 + 1e-9)
    S = np.abs(tl.sensitivity(G_STAR, P))
    cols = [S[..., tl.class_mask(c)].sum(axis=-1) for c in costs]       # (n, 3) each
    tg = np.array(casestudy.TARGETS)

    def feasible(T1, T2):
        return np.all(cols[0] * T1[..., None, None] + cols[1] * T2[..., None, None] <= tg * (1 + 1e-12),
                      axis=(-1, -2))

    T1, T2 = a.linear["length"], a.linear["height"]
    assert feasible(np.array(T1), np.array(T2))
    X, Y = np.meshgrid(np.linspace(0.2 * T1, 3 * T1, 241), np.linspace(0.2 * T2, 3 * T2, 241))
    ok = feasible(X, Y)
    cost = costs["length"] / X + costs["height"] / Y
    assert cost[ok].min() >= a.linear_cost * (1 - 1e-12)
    assert cost[ok].min() <= a.linear_cost * 1.01  # the grid comes close to it
    # the worst case at the allocation meets the targets; 0.5 % more does not (shrunk)
    assert np.all(np.array(a.errors) <= tg)
    if a.shrink < 1:
        more = tl.class_tolerances({c: 1.005 * v for c, v in a.tolerances.items()})
        over = tl.worst_case(G_STAR, P, more).estimate.array().max(axis=0)[:3]
        assert np.any(over > tg)


def test_solve_allocation_kkt_and_a_closed_form():
    """One constraint: T_c = sqrt(w_c / b_c) / sum_c sqrt(w_c b_c) (Lagrange); many
    random ones: stationarity w_c / T_c^2 = sum_r lambda_r b_rc and complementary slackness."""
    rng = np.random.default_rng(11)
    b = rng.uniform(0.5, 2.0, 4)
    w = rng.uniform(0.5, 3.0, 4)
    T, cost, bound, lam = tl.solve_allocation(b[None], w)
    np.testing.assert_allclose(T, np.sqrt(w / b) / np.sum(np.sqrt(w * b)), rtol=1e-9)
    B = rng.uniform(0.0, 1.0, (200, 3))
    w = rng.uniform(0.5, 3.0, 3)
    T, cost, bound, lam = tl.solve_allocation(B, w)
    slack = 1.0 - B @ T
    assert np.all(slack >= -1e-12) and cost - bound <= 1e-9 * cost
    np.testing.assert_allclose(w / T**2, B.T @ lam, rtol=1e-6)
    assert np.all(lam * slack <= 1e-8 * cost)


def test_allocation_bad_input():
    with pytest.raises(InputError, match="unknown parameter class 'width'"):
        tl.allocate(G_STAR, casestudy.TARGETS, {"width": 1.0}, grid=(2, 2, 2))
    with pytest.raises(InputError, match="must be a positive number"):
        tl.allocate(G_STAR, casestudy.TARGETS, {"length": 0.0}, grid=(2, 2, 2))
    with pytest.raises(DeltaError, match="missed to first order by the fixed tolerances"):
        tl.allocate(G_STAR, casestudy.TARGETS, {"length": 1.0}, fixed={"eps": math.radians(1.0)}, grid=(2, 2, 2))


# --------------------------------------------------------------------------- safe points
def test_the_searches_and_the_monte_carlo_stop_at_safe_points(monkeypatch):
    """deltalib.interrupt.check() runs at every evaluation of the worst case's searches
    (vertices, ascents, enumeration), between the compiled Monte Carlo's bounded calls, on
    both backends, and between the first-order estimate's chunks of points; splitting
    changes no result, and a signal raised there ends the estimate (nothing swallows
    it)."""
    from deltalib import interrupt
    from deltalib.tolerance import montecarlo

    rng = np.random.default_rng(12)
    P = points(G_STAR, rng, n=40)
    t = all_classes()
    calls = []
    monkeypatch.setattr(interrupt, "check", lambda: calls.append(1))
    for bk in ("numpy", "numba"):
        for kw in ({}, {"method": "enumerate"}):
            calls.clear()
            tl.worst_case(G_STAR, P[:2], tl.tolerance_vector(0.02) if kw else t, backend=bk, **kw)
            # the enumeration: one evaluation (a compiled call: a check on each side); the
            # search: the first-order vertices, then the ascents of 4 objectives x 2 starts
            assert len(calls) >= ((2 if bk == "numba" else 1) if kw else 4 * 2 + 1)
    calls.clear()
    monkeypatch.setattr(montecarlo, "MC_CALL_ROBOTS", 10 * 200)  # 10 points a call
    a = tl.monte_carlo(G_STAR, P, t, samples=200, backend="numba")
    assert len(calls) >= 2 * 4
    monkeypatch.setattr(montecarlo, "MC_CALL_ROBOTS", 1 << 40)  # one call
    b = tl.monte_carlo(G_STAR, P, t, samples=200, backend="numba")
    np.testing.assert_array_equal(a.estimate.array(), b.estimate.array())  # the split changes nothing
    for p in tl.QUANTILES:
        np.testing.assert_array_equal(a.quantiles[p].array(), b.quantiles[p].array())

    from deltalib.tolerance import estimators

    for homed in (False, True):  # the first-order estimate: a safe point per chunk of points
        whole = tl.linear(G_STAR, P, t, homed=homed).array()
        calls.clear()
        monkeypatch.setattr(estimators, "LINEAR_CHUNK", 10)
        np.testing.assert_array_equal(tl.linear(G_STAR, P, t, homed=homed).array(), whole)
        assert len(calls) == 4
        monkeypatch.setattr(estimators, "LINEAR_CHUNK", 32_768)

    def signal_at(k):
        def check():
            calls.append(1)
            if len(calls) == k:
                raise KeyboardInterrupt

        return check

    for bk in ("numpy", "numba"):
        calls.clear()
        monkeypatch.setattr(interrupt, "check", signal_at(5))
        with pytest.raises(KeyboardInterrupt):
            tl.worst_case(G_STAR, P, t, backend=bk)
    calls.clear()
    monkeypatch.setattr(interrupt, "check", signal_at(1))  # one chunk here
    with pytest.raises(KeyboardInterrupt):
        tl.monte_carlo(G_STAR, P, t, samples=200, backend="numpy")
