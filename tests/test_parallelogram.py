"""The parallelogram rod by rod (deltalib.parallelogram): the ideal-parallelogram limit
(equal rods and spacings give no rotation and the robot model's position), the six-rod
pose against an independent least-squares solver in Euler angles, and the refusal of a
pose that does not assemble."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize
from scipy.spatial.transform import Rotation

from deltalib import casestudy
from deltalib import parallelogram as pg
from deltalib import robot as rb
from deltalib.geometry import Geometry

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
SPREAD = {"R": 0.05, "phi": 0.01, "h": 0.05, "tilt_radial": 0.01, "tilt_vertical": 0.01,
          "a": 0.05, "theta0": 0.01, "b": 0.05, "r": 0.05, "psi": 0.01, "hp": 0.05}


def built(rng):
    q = rb.Robot.nominal(G_STAR).vector()
    dq = np.concatenate([rng.normal(0.0, SPREAD[p], 3) for p in rb.PARAMETERS])
    return rb.Robot.from_vector(q + dq)


def joints(robot, par, theta):
    """Elbow and platform joints written out from the module's definition."""
    L = robot.legs
    t = theta + L.theta0
    out = []
    for i in range(3):
        e1 = np.cos(t[i]) * L.u[i] + np.sin(t[i]) * L.w[i]
        e3 = -np.sin(t[i]) * L.u[i] + np.cos(t[i]) * L.w[i]
        B = L.A[i] + L.a[i] * e1
        for j in range(2):
            E = par.elbow[i, j]
            out.append((B + E[0] * e1 + E[1] * L.axis[i] + E[2] * e3, L.c[i] + par.platform[i, j], par.rods[i, j]))
    return out


def by_least_squares(robot, par, theta, start):
    """The six-rod pose by scipy's least squares on (P, XYZ Euler angles), from a start
    off the ideal solution."""
    rods = joints(robot, par, theta)

    def res(x):
        Rm = Rotation.from_euler("xyz", x[3:]).as_matrix()
        return [np.linalg.norm(x[:3] + Rm @ p - B) - L for B, p, L in rods]

    sol = optimize.least_squares(res, np.r_[start, 1e-3, -1e-3, 1e-3], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return sol.x[:3], Rotation.from_euler("xyz", sol.x[3:]).as_matrix()


def test_the_ideal_parallelogram_is_the_robot_model():
    rng = np.random.default_rng(1)
    for k in range(5):
        robot = rb.as_robot(G_STAR) if k == 0 else built(rng)
        par = pg.ideal(robot, rng.uniform(2.0, 8.0, 3))
        theta = rng.uniform(-0.5, 0.5, (8, 3))
        P, ok = rb.fk(robot, theta, invalid="nan", backend="numpy")
        pose = pg.pose(par, theta[ok])
        np.testing.assert_allclose(pose.P, P[ok], rtol=0, atol=1e-11)
        assert np.max(pose.tilt) < 1e-12 and np.max(np.abs(pose.yaw)) < 1e-12
        # both rods of each leg longer by the same amount: still a parallelogram, with the
        # robot model's b_i plus that amount
        d = rng.uniform(-0.05, 0.05, 3)
        pose = pg.pose(par.deviated(rods=np.repeat(d[:, None], 2, axis=1)), theta[ok])
        np.testing.assert_allclose(pose.P, rb.fk(robot.replace(b=robot.b + d), theta[ok], backend="numpy"),
                                   rtol=0, atol=1e-11)
        assert np.max(pose.tilt) < 1e-12


def test_the_six_rod_pose_against_least_squares():
    rng = np.random.default_rng(2)
    for k in range(6):
        robot = rb.as_robot(G_STAR) if k % 2 == 0 else built(rng)
        par = pg.ideal(robot, 5.0).deviated(rods=rng.uniform(-0.05, 0.05, (3, 2)),
                                            elbow=rng.uniform(-0.05, 0.05, (3, 2, 3)),
                                            platform=rng.uniform(-0.05, 0.05, (3, 2, 3)))
        theta = rng.uniform(-0.4, 0.4, 3)
        pose = pg.pose(par, theta)
        assert pose.residual < 1e-11 and pose.tilt > 1e-6
        P, Rm = by_least_squares(robot, par, theta, pose.P + rng.uniform(-0.1, 0.1, 3))
        np.testing.assert_allclose(pose.P, P, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose.R, Rm, rtol=0, atol=1e-10)
        for B, p, L in joints(robot, par, theta):
            assert np.linalg.norm(pose.P + pose.R @ p - B) == pytest.approx(L, abs=1e-11)
        rot, tilt, yaw = pg.rotation_angles(Rm)
        np.testing.assert_allclose(Rotation.from_rotvec(rot).as_matrix(), Rm, atol=1e-12)
        assert tilt == pytest.approx(np.arccos(Rm[2, 2]), abs=1e-12)


def test_pose_errors_beside_the_ideal_model():
    rng = np.random.default_rng(3)
    par = pg.ideal(G_STAR, 5.0)
    P = G_STAR.home + rng.uniform(-10, 10, (4, 3))
    dr = rng.uniform(-0.02, 0.02, (4, 3, 2))
    err = pg.pose_errors(par, P, rods=dr)
    theta = rb.ik(rb.as_robot(G_STAR), P, backend="numpy")
    for n in range(4):
        mean = rb.as_robot(G_STAR).replace(b=G_STAR.b + dr[n].mean(axis=1))
        np.testing.assert_allclose(err.ideal[n], rb.fk(mean, theta[n], backend="numpy") - P[n], atol=1e-11)
        one = pg.pose(par.deviated(rods=dr[n]), theta[n])
        np.testing.assert_allclose(err.rod[n], one.P - P[n], atol=1e-11)
        assert err.tilt[n] == pytest.approx(float(one.tilt), abs=1e-14)


def test_a_pose_that_does_not_assemble_is_refused():
    par = pg.ideal(G_STAR, 5.0)
    with pytest.raises(pg.ParallelogramError, match="did not converge|singular"):
        pg.pose(par.deviated(rods=[[0.0, -20.0], [0.0, 0.0], [0.0, 0.0]]), np.zeros(3))
    with pytest.raises(pg.ParallelogramError, match="no ideal solution"):
        pg.pose(par.deviated(rods=-0.7 * G_STAR.b), np.zeros(3))
    with pytest.raises(ValueError, match="spacing must be positive"):
        pg.ideal(G_STAR, 0.0)


def test_rod_tolerances_without_mismatch_are_the_ideal_model():
    """Matched pairs (no mismatch) are ideal parallelograms: both models agree and nothing
    tilts; a mismatch tilts the platform by about mismatch / spacing."""
    par = pg.ideal(G_STAR, 5.0)
    P = G_STAR.home + np.array([[0.0, 0.0, 0.0], [10.0, -10.0, 8.0]])
    s = pg.rod_tolerances(par, P, 0.01, 0.0)
    np.testing.assert_allclose(s.rod, s.ideal, rtol=1e-9)
    assert np.max(s.tilt) < 1e-12
    s = pg.rod_tolerances(par, P, 0.0, 0.01)
    assert np.max(s.ideal) < 1e-12 and np.min(s.rod) > 1e-4
    assert 0.3 < float(np.max(s.tilt)) / (0.01 / 5.0) < 3.0
