"""The lumped dynamic model (deltalib.dynamics) against independent computations: Lagrange's
equations from finite differences of the kinetic and potential energy along random joint
trajectories (positions from the forward kinematics only, no Jacobian), and the static
holding torques from the force balance of the platform and the moments about the axes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib import Geometry, kinematics
from deltalib import robot as rb
from deltalib.dynamics import GRAVITY, Dynamics, Masses, Motor, Task, metres_per_unit
from deltalib.errors import DeltaError, InputError

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
SPREAD = {"R": 0.05, "phi": 0.01, "h": 0.05, "tilt_radial": 0.01, "tilt_vertical": 0.01,
          "a": 0.05, "theta0": 0.01, "b": 0.05, "r": 0.05, "psi": 0.01, "hp": 0.05}

# 8th-order central differences: first and second derivative, offsets -4..4
D1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
D2 = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560])
OFFSETS = np.arange(-4, 5)


def built(rng, g=G_STAR, scale=1.0):
    q = rb.Robot.nominal(g).vector()
    dq = np.concatenate([rng.normal(0.0, SPREAD[p] * scale, 3) for p in rb.PARAMETERS])
    return rb.Robot.from_vector(q + dq, unit="cm")


def random_masses(rng):
    return Masses(platform_kg=rng.uniform(0.2, 1.0), payload_kg=rng.uniform(0.0, 0.5),
                  arm_kg=rng.uniform(0.1, 0.6), rod_kg=rng.uniform(0.02, 0.1),
                  rod_split=rng.uniform(0.3, 0.7), arm_com=rng.uniform(0.3, 0.6),
                  elbow_kg=rng.uniform(0.0, 0.05))


class Energy:
    """T(theta, omega) and V(theta) of the lumped system from positions alone: the platform
    from the forward kinematics, the elbows and the arms' centres of mass from the legs'
    frames; velocities as 8th-order central differences of positions along omega."""

    def __init__(self, model, masses: Masses, motor: Motor, scale: float, h: float = 2e-3):
        self.model, self.m, self.motor, self.s, self.h = model, masses, motor, scale, h
        self.robot = rb.as_robot(model)
        L = self.robot.legs
        a = L.a * scale
        arm_i = masses.arm_kg * a * a / 3.0
        self.I_rot = motor.inertia_kgm2 * motor.gear**2 + arm_i   # rotor and arm about the axis
        self.m_e = masses.rods_per_leg * masses.rod_kg * masses.rod_split + masses.elbow_kg
        self.m_p = masses.platform_kg + masses.payload_kg + 3 * masses.rods_per_leg * masses.rod_kg * (1 - masses.rod_split)

    def platform(self, theta):
        return kinematics.fk(self.model, theta) * self.s

    def elbows(self, theta, fraction=1.0):
        L = self.robot.legs
        t = theta + L.theta0
        arm = np.cos(t)[..., None] * L.u + np.sin(t)[..., None] * L.w
        return (L.A + fraction * L.a[:, None] * arm) * self.s

    def _rate(self, f, theta, omega):
        """d/de f(theta + e omega) at e = 0 (8th order)."""
        h = self.h
        pts = theta[None, :] + (OFFSETS * h)[:, None] * omega[None, :]
        vals = f(pts)
        return np.tensordot(D1, vals, axes=(0, 0)) / h

    def T(self, theta, omega):
        pdot = self._rate(self.platform, theta, omega)
        bdot = self._rate(self.elbows, theta, omega)
        return (0.5 * np.sum(self.I_rot * omega**2) + 0.5 * self.m_e * np.sum(bdot**2)
                + 0.5 * self.m_p * np.sum(pdot**2))

    def V(self, theta):
        com = self.elbows(theta, self.m.arm_com)
        return -GRAVITY * (self.m.arm_kg * np.sum(com[..., 2], -1) + self.m_e * np.sum(self.elbows(theta)[..., 2], -1)
                           + self.m_p * self.platform(theta)[..., 2])

    def dT_domega(self, theta, omega):
        # T is quadratic in omega: a central difference of step 1 is exact
        return np.array([(self.T(theta, omega + e) - self.T(theta, omega - e)) / 2.0 for e in np.eye(3)])

    def grad(self, f, theta, h=1e-2):
        return np.array([np.dot(D1, [f(theta + k * h * e) for k in OFFSETS]) / h for e in np.eye(3)])


def trajectory(rng):
    c = rng.uniform(-0.3, 0.5, 3)
    A = rng.uniform(0.05, 0.25, 3)
    w = rng.uniform(2.0, 8.0, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)

    def at(t):
        return (c + A * np.sin(w * t + ph), A * w * np.cos(w * t + ph), -A * w * w * np.sin(w * t + ph))
    return at


def lagrange_torques(E: Energy, traj, t, ht=4e-3):
    theta, omega, alpha = traj(t)
    p_t = np.array([E.dT_domega(*traj(t + k * ht)[:2]) for k in OFFSETS])
    ddt = np.tensordot(D1, p_t, axes=(0, 0)) / ht
    dT = E.grad(lambda th: E.T(th, omega), theta)
    dV = E.grad(E.V, theta)
    return ddt - dT, dV


def cartesian_state(E: Energy, traj, t, ht=5e-3):
    """p (robot unit), p_dot (m/s), p_ddot (m/s^2) of the platform along the joint trajectory,
    by central differences in time of the forward kinematics."""
    pts = np.array([E.platform(traj(t + k * ht)[0]) for k in OFFSETS])
    return (pts[4] / E.s, np.tensordot(D1, pts, axes=(0, 0)) / ht,
            np.tensordot(D2, pts, axes=(0, 0)) / ht**2)


@pytest.mark.parametrize("kind", ["drawing", "built"])
def test_the_model_is_lagranges_equation_to_1e8_on_random_trajectories(kind):
    rng = np.random.default_rng(7 if kind == "drawing" else 8)
    worst = 0.0
    for trial in range(4):
        model = G_STAR if kind == "drawing" else built(rng)
        unit = "cm" if kind == "drawing" else None
        masses = random_masses(rng)
        motor = Motor(inertia_kgm2=rng.uniform(1e-5, 1e-4), gear=rng.uniform(1.0, 10.0))
        dyn = Dynamics(model, masses, motor, unit=unit)
        E = Energy(model, masses, motor, dyn.scale)
        traj = trajectory(rng)
        for t in rng.uniform(0.0, 3.0, 2):
            kinetic, potential = lagrange_torques(E, traj, t)
            P, v, acc = cartesian_state(E, traj, t)
            parts = dyn.torque_parts(P, v, acc)
            # each part on its own: the inertial one is not hidden behind the weight
            for mine, theirs in ((parts.inertial, kinetic), (parts.gravity, potential),
                                 (parts.total, kinetic + potential)):
                worst = max(worst, np.max(np.abs(mine - theirs)) / np.max(np.abs(theirs)))
            # the joint motion the model infers is the trajectory's
            jm = dyn.joint_motion(P, v, acc)
            th, om, al = traj(t)
            assert np.allclose(jm.theta, th, rtol=0, atol=1e-10)
            assert np.allclose(jm.theta_dot, om, rtol=1e-8, atol=1e-9)
            assert np.allclose(jm.theta_ddot, al, rtol=1e-7, atol=1e-7)
    assert worst < 1e-8, worst


def test_the_velocity_terms_matter_so_the_check_sees_them():
    # the same pose and acceleration without the velocity gives other torques: the
    # comparison above would fail if theta_ddot dropped its centripetal terms
    dyn = Dynamics(G_STAR, Masses(platform_kg=0.5, arm_kg=0.4, rod_kg=0.05), Motor(inertia_kgm2=5e-5, gear=5), unit="cm")
    P = G_STAR.home + [3.0, -2.0, 5.0]
    v, acc = np.array([2.0, -1.0, 1.5]), np.array([10.0, 5.0, -20.0])
    assert np.max(np.abs(dyn.torques(P, v, acc) - dyn.torques(P, 0 * v, acc))) > 1e-2


def static_by_force_balance(dyn: Dynamics, P):
    """Holding torques from statics: the rod forces f_i n_i balance the weight on the
    platform, and each motor balances the moment of its rod force and of its arm's weight
    about its axis (k_i = u_i x w_i, the sense in which theta grows)."""
    robot = dyn.robot
    L = robot.legs
    s = dyn.scale
    theta = kinematics.ik(dyn.model, P)
    t = theta + L.theta0
    arm = np.cos(t)[:, None] * L.u + np.sin(t)[:, None] * L.w
    B = (L.A + L.a[:, None] * arm) * s
    C = (P + L.c) * s
    n = (C - B) / np.linalg.norm(C - B, axis=1)[:, None]
    g = np.array([0.0, 0.0, GRAVITY])
    f = np.linalg.solve(n.T, -dyn.moving_kg * g)            # sum f_i n_i + m g = 0
    k = np.cross(L.u, L.w)
    tau = np.empty(3)
    m = dyn.masses
    for i in range(3):
        A = L.A[i] * s
        on_arm = -f[i] * n[i]                               # the rod pulls the elbow back
        weight_e = dyn.masses.elbow_share_kg * g
        com = A + m.arm_com * (B[i] - A)
        moment = (np.cross(B[i] - A, on_arm + weight_e) + np.cross(com - A, m.arm_kg * g))
        tau[i] = -np.dot(k[i], moment)                        # the motor balances it
    return tau


@pytest.mark.parametrize("kind", ["drawing", "built"])
def test_static_torques_are_the_force_balance_to_1e12(kind):
    rng = np.random.default_rng(3)
    for _ in range(10):
        model = G_STAR if kind == "drawing" else built(rng)
        dyn = Dynamics(model, random_masses(rng), unit="cm" if kind == "drawing" else None)
        home = rb.as_robot(model).home
        P = home + rng.uniform(-15, 15, 3) * [1, 1, 0.7]
        tau = dyn.static_torques(P)
        ref = static_by_force_balance(dyn, P)
        assert np.max(np.abs(tau - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_with_only_the_platform_the_holding_torque_is_minus_J_transpose_m_g():
    dyn = Dynamics(G_STAR, Masses(platform_kg=2.0), unit="cm")
    P = G_STAR.home + [5.0, 3.0, -4.0]
    J = kinematics.jacobian(G_STAR, P) * 0.01
    expected = -J.T @ np.array([0.0, 0.0, 2.0 * GRAVITY])
    assert np.max(np.abs(dyn.static_torques(P) - expected)) <= 1e-12 * np.max(np.abs(expected))
    # the platform below the base pulls the arms down: the motors hold them up
    assert np.all(expected < 0)


def test_the_unit_changes_nothing_physical():
    masses = Masses(platform_kg=0.5, payload_kg=0.2, arm_kg=0.3, rod_kg=0.04)
    P = G_STAR.home + [4.0, -3.0, 2.0]
    v, acc = np.array([1.0, 0.5, -0.3]), np.array([8.0, -4.0, 12.0])
    cm = Dynamics(G_STAR, masses, unit="cm").torques(P, v, acc)
    g_mm = Geometry(a=G_STAR.a * 10, b=G_STAR.b * 10, R=G_STAR.R * 10, r=G_STAR.r * 10)
    mm = Dynamics(g_mm, masses, unit="mm").torques(P * 10, v, acc)
    assert np.max(np.abs(cm - mm)) <= 1e-12 * np.max(np.abs(cm))


def test_the_gear_ratio_reflects_the_rotor_by_its_square():
    masses = Masses(platform_kg=0.5)
    a = Dynamics(G_STAR, masses, Motor(inertia_kgm2=1e-4, gear=1.0), unit="cm")
    b = Dynamics(G_STAR, masses, Motor(inertia_kgm2=1e-4, gear=7.0), unit="cm")
    assert math.isclose(b.inertia[0] - a.inertia[0], 1e-4 * 48, rel_tol=1e-12)
    P, acc = G_STAR.home, np.array([0.0, 0.0, 5.0])
    assert np.allclose(b.motor_torques(P, None, acc), b.torques(P, None, acc) / 7.0, rtol=1e-15)


def test_the_mass_matrix_is_the_kinetic_energy():
    rng = np.random.default_rng(11)
    masses, motor = random_masses(rng), Motor(inertia_kgm2=3e-5, gear=4)
    dyn = Dynamics(G_STAR, masses, motor, unit="cm")
    E = Energy(G_STAR, masses, motor, dyn.scale)
    theta, omega = np.array([0.1, -0.2, 0.3]), np.array([1.0, -2.0, 0.5])
    P = kinematics.fk(G_STAR, theta)
    M = dyn.joint_mass_matrix(P)
    assert math.isclose(0.5 * omega @ M @ omega, E.T(theta, omega), rel_tol=1e-10)
    Mx = dyn.cartesian_mass_matrix(P)
    v = kinematics.jacobian(G_STAR, P) @ omega * dyn.scale
    assert math.isclose(0.5 * v @ Mx @ v, 0.5 * omega @ M @ omega, rel_tol=1e-12)


@pytest.mark.parametrize("kw, word", [
    (dict(platform_kg=-1.0), "platform_kg = -1 must not be negative"),
    (dict(platform_kg=1.0, rod_split=1.5), "rod_split = 1.5 must be at most 1"),
    (dict(platform_kg=float("nan")), "not finite"),
    (dict(platform_kg="x"), "is not a number"),
    (dict(platform_kg=1.0, rods_per_leg=0), "rods_per_leg"),
])
def test_bad_masses_are_one_line_naming_the_value(kw, word):
    with pytest.raises(InputError, match=word):
        Masses(**kw)


@pytest.mark.parametrize("kw, word", [
    (dict(max_torque_Nm=0.0), "max_torque_Nm = 0 must be positive"),
    (dict(max_speed_rpm=-3.0), "max_speed_rpm = -3 must be positive"),
    (dict(gear=0.0), "gear = 0 must be positive"),
    (dict(inertia_kgm2=-1e-5), "inertia_kgm2 = -1e-05 must not be negative"),
])
def test_bad_motors_are_one_line_naming_the_value(kw, word):
    with pytest.raises(InputError, match=word):
        Motor(**kw)


def test_the_unit_must_be_known_and_agree():
    with pytest.raises(InputError, match="length unit"):
        Dynamics(G_STAR, Masses(platform_kg=1.0))
    robot = rb.Robot.nominal(G_STAR, unit="cm")
    assert metres_per_unit(robot) == 0.01
    with pytest.raises(InputError, match="states its lengths in cm, not in mm"):
        Dynamics(robot, Masses(platform_kg=1.0), unit="mm")


def test_a_point_outside_the_workspace_is_named():
    dyn = Dynamics(G_STAR, Masses(platform_kg=1.0), unit="cm")
    with pytest.raises(DeltaError, match="outside|unreachable"):
        dyn.static_torques([0.0, 0.0, 500.0])


# ------------------------------------------------------------------ a task's demand
def brute_worst(dyn: Dynamics, P, task: Task, motor_i: int, rng):
    """The largest |torque| of one motor over |v| <= V, |a| <= A by sampling the spheres and
    then a constrained optimiser from the best samples, on the model's torques alone."""
    V, A = task.speed_m_s, task.acceleration_m_s2
    u = rng.normal(size=(120, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    vs = np.vstack([np.zeros(3), V * u])
    best, x_best = -1.0, None
    for v in vs:
        tau = dyn.motor_torques(np.broadcast_to(P, (len(u), 3)), np.broadcast_to(v, (len(u), 3)), A * u)
        k = int(np.argmax(np.abs(tau[:, motor_i])))
        if abs(tau[k, motor_i]) > best:
            best, x_best = abs(tau[k, motor_i]), np.concatenate([v, A * u[k]])
    from scipy.optimize import minimize
    cons = [{"type": "ineq", "fun": lambda x: V * V - x[:3] @ x[:3]},
            {"type": "ineq", "fun": lambda x: A * A - x[3:] @ x[3:]}]
    res = minimize(lambda x: -abs(dyn.motor_torques(P, x[:3], x[3:])[motor_i]), x_best,
                   constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    return max(best, -res.fun)


@pytest.mark.parametrize("kind", ["drawing", "built"])
def test_the_tasks_worst_torque_is_the_largest_over_every_allowed_motion(kind):
    rng = np.random.default_rng(21)
    task = Task(speed_m_s=2.5, acceleration_m_s2=30.0)
    for _ in range(2):
        model = G_STAR if kind == "drawing" else built(rng)
        dyn = Dynamics(model, random_masses(rng), Motor(inertia_kgm2=5e-5, gear=8),
                       unit="cm" if kind == "drawing" else None)
        P = rb.as_robot(model).home + rng.uniform(-15, 15, 3)
        d = dyn.demand(P, task)
        for i in range(3):
            worst = brute_worst(dyn, P, task, i, rng)
            assert worst <= d.torque_Nm[i] * (1 + 1e-10)       # nothing allowed exceeds it
            assert worst >= d.torque_Nm[i] * (1 - 1e-7)        # and it is reached
        # the speed: the largest |theta_dot| gear over |v| <= V, at v along row i of J^-1
        J = kinematics.jacobian(model, P) * dyn.scale
        Jinv = np.linalg.inv(J)
        for i in range(3):
            v = task.speed_m_s * Jinv[i] / np.linalg.norm(Jinv[i])
            rpm = abs(dyn.motor_speeds_rpm(P, v)[i])
            assert math.isclose(rpm, d.speed_rpm[i], rel_tol=1e-12)


def test_a_task_is_served_within_the_limits_only():
    masses = Masses(platform_kg=0.5, payload_kg=0.5, arm_kg=0.6, rod_kg=0.05)
    P = G_STAR.home + np.array([[0, 0, 0], [15, 10, 10], [-18, 0, -12.0]])
    task = Task(speed_m_s=3.0, acceleration_m_s2=40.0)
    need = Dynamics(G_STAR, masses, Motor(inertia_kgm2=1e-4, gear=10), unit="cm").demand(P, task)
    per_point = np.max(need.torque_Nm, axis=-1)
    limit_t = float(np.sort(per_point)[1])   # enough for two of the three points
    limit_s = float(np.max(need.speed_rpm)) * 1.01
    dyn = Dynamics(G_STAR, masses, Motor(max_torque_Nm=limit_t, max_speed_rpm=limit_s,
                                         inertia_kgm2=1e-4, gear=10), unit="cm")
    served = dyn.demand(P, task).served
    expect = np.all(need.torque_Nm <= limit_t, axis=-1)
    assert np.array_equal(served, expect) and served.sum() == 2
    # the task's payload replaces the masses'
    heavier = dyn.demand(P, Task(3.0, 40.0, payload_kg=2.0))
    assert np.all(heavier.torque_Nm > need.torque_Nm)
    with pytest.raises(InputError, match="acceleration_m_s2 = -1 must not be negative"):
        Task(speed_m_s=1.0, acceleration_m_s2=-1.0)
