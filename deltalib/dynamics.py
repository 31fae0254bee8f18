"""What the motors must do: the simplified dynamic model of the Delta (Codourey 1998).

The model the Delta literature uses for sizing motors and for computed-torque control
(Codourey 1998) keeps the three arms and the platform and lumps everything else:

* each rod's mass is split between its two ends, a share ``rod_split`` (default one half,
  which keeps the rods' total mass and their centre of mass) at the elbow B_i and the rest
  at the platform;
* the upper arm, the motor's rotor and the gearbox turn about the actuator axis as one
  rigid body of inertia I_i = I_rotor n^2 + I_arm + m_elbow a_i^2 (n the gear ratio,
  I_rotor the rotor's and the gearbox's inertia on the motor shaft, I_arm the arm's about
  the actuator axis, m_elbow the rods' share at the elbow);
* the platform, the payload and the rods' other share are one point mass m at P.

With J the Jacobian of chapter 1 (v = J theta_dot, :func:`deltalib.kinematics.jacobian`,
for a robot as built :func:`deltalib.robot.jacobian`), the torques at the arms are

    tau = I theta_ddot + tau_arms(theta) + J^T m (p_ddot - g),

with tau_arms,i = dV_i/dtheta_i the gravity of arm i and its elbow mass about its axis.
This is Lagrange's equation of the lumped system, exactly: the platform's point mass
contributes d/dt dT/dtheta_dot - dT/dtheta = J^T m p_ddot (the principle of virtual
work), and the arms turn about fixed axes, so that the only velocity-product terms are
those inside theta_ddot (the tests hold the model against finite differences of the
kinetic and potential energy along random trajectories).  The arm's angular
acceleration follows from the loop closure |C_i - B_i| = b_i differentiated twice:

    theta_ddot_i = (n_i . p_ddot + a_i theta_dot_i^2 (n_i . r_i) + |p_dot - B_dot_i|^2 / b_i)
                   / J_theta,ii,

with n_i the unit rod vector, r_i the arm's unit vector and B_dot_i = a_i t_i theta_dot_i
(t_i the arm's unit tangent) and theta_dot = J^-1 p_dot (row i: n_i . p_dot / J_theta,ii).

**Frame and units.**  The thesis frame has z down (``CONVENTIONS.md``), so gravity is
g = (0, 0, +9.80665) m/s^2 and a positive torque turns an arm downwards.  Positions are
in the robot's length unit, as everywhere in deltalib; every physical quantity is SI
whatever that unit: velocities in m/s, accelerations in m/s^2, masses in kg, inertias in
kg m^2, torques in N m (the motor's speeds in rpm on the command line).  The length unit
is the robot's (:attr:`deltalib.robot.Robot.unit`, a robot file's ``unit``) or, for a
drawing, the ``unit`` argument ("mm", "cm" or "m").

Torques are reported at the arm (``torques``) and at the motor shaft (``motor_torques``:
divided by the gear ratio, an ideal gearbox without losses).  At rest the motors hold the
platform with tau = -J^T m g (+ the arms' gravity): the weight m g acts along +z, and its
torque J^T m g is balanced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from . import kinematics as _kinematics
from .errors import InputError
from .geometry import Geometry, as_points
from .robot import Robot, as_robot
from .stiffness import sym3_eigvalsh

__all__ = [
    "GRAVITY", "LENGTH_UNITS", "metres_per_unit", "Masses", "Motor", "Task", "Dynamics",
    "JointMotion", "TorqueParts", "Demand", "RPM",
]

#: Standard gravity, m/s^2; in the thesis frame (z down) the vector g = (0, 0, +GRAVITY).
GRAVITY = 9.80665
#: Metres per length unit.
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: rad/s per rpm.
RPM = 2.0 * math.pi / 60.0


def metres_per_unit(model, unit: str | None = None) -> float:
    """Metres per length unit of ``model``: its own unit (a robot's ``unit``) or ``unit``.

    A robot that states a unit and a different ``unit`` argument, or neither, raise
    :class:`~deltalib.errors.InputError` naming them."""
    own = model.unit if isinstance(model, Robot) else None
    if unit is not None and unit not in LENGTH_UNITS:
        raise InputError(f"length unit = {unit!r}: choose one of {', '.join(LENGTH_UNITS)}")
    if own is not None and unit is not None and own != unit:
        raise InputError(f"the robot states its lengths in {own}, not in {unit}: give one unit")
    chosen = own or unit
    if chosen is None:
        raise InputError("the dynamics needs the length unit of the robot (mm, cm or m): a robot "
                         "file's unit, or unit= / --unit with the drawing")
    return LENGTH_UNITS[chosen]


def _nonnegative(owner: str, name: str, value, *, positive: bool = False, upper=None) -> float:
    if isinstance(value, bool):
        raise InputError(f"{owner} {name} = {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{owner} {name} = {value!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{owner} {name} = {v:g} is not finite")
    if positive and v <= 0.0:
        raise InputError(f"{owner} {name} = {v:g} must be positive")
    if v < 0.0:
        raise InputError(f"{owner} {name} = {v:g} must not be negative")
    if upper is not None and v > upper:
        raise InputError(f"{owner} {name} = {v:g} must be at most {upper:g}")
    return v


@dataclass(frozen=True)
class Masses:
    """The moving masses of the lumped model, SI.

    ``platform_kg``: the platform (travelling plate) with its joints' halves and the tool.
    ``payload_kg``: what it carries.  ``arm_kg``: one upper arm.  ``rod_kg``: one rod; a
    leg's parallelogram has ``rods_per_leg`` (default 2).  ``rod_split``: the share of
    each rod's mass at the elbow, the rest at the platform (default 0.5: the two ends
    carry half each, which keeps the rods' mass and centre of mass).  ``arm_com``: the
    arm's centre of mass as a fraction of a from the actuator axis (default 0.5, a
    uniform arm).  ``arm_inertia_kgm2``: the arm's inertia about the actuator axis
    (default arm_kg a^2 / 3, a uniform slender bar of length a).  ``elbow_kg``: a further
    mass at each elbow (the joints' hardware; default 0).
    """

    platform_kg: float
    payload_kg: float = 0.0
    arm_kg: float = 0.0
    rod_kg: float = 0.0
    rods_per_leg: int = 2
    rod_split: float = 0.5
    arm_com: float = 0.5
    arm_inertia_kgm2: float | None = None
    elbow_kg: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "rods_per_leg":
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 16:
                    raise InputError(f"masses rods_per_leg = {v!r} must be an integer from 1 to 16")
                continue
            if f.name == "arm_inertia_kgm2" and v is None:
                continue
            upper = 1.0 if f.name in ("rod_split", "arm_com") else None
            object.__setattr__(self, f.name, _nonnegative("masses", f.name, v, upper=upper))

    @property
    def elbow_share_kg(self) -> float:
        """Mass at each elbow: the rods' share and ``elbow_kg``, kg."""
        return self.rods_per_leg * self.rod_kg * self.rod_split + self.elbow_kg

    @property
    def moving_kg(self) -> float:
        """The point mass at P: platform, payload and the rods' share at the platform, kg."""
        return self.platform_kg + self.payload_kg + 3 * self.rods_per_leg * self.rod_kg * (1.0 - self.rod_split)

    def replace(self, **changes) -> "Masses":
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw.update(changes)
        return Masses(**kw)


@dataclass(frozen=True)
class Motor:
    """A motor with its gearbox, SI (speeds in rpm).

    ``max_torque_Nm``: the largest torque at the motor shaft (None: not limited).
    ``max_speed_rpm``: the largest speed of the motor shaft (None: not limited).
    ``inertia_kgm2``: the rotor's and the gearbox's inertia on the motor shaft (it acts on
    the arm times gear^2).  ``gear``: the reduction ratio n, motor turns per arm turn
    (1: direct drive); the gearbox is ideal (no losses, no backlash)."""

    max_torque_Nm: float | None = None
    max_speed_rpm: float | None = None
    inertia_kgm2: float = 0.0
    gear: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_torque_Nm", "max_speed_rpm"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _nonnegative("motor", name, v, positive=True))
        object.__setattr__(self, "inertia_kgm2", _nonnegative("motor", "inertia_kgm2", self.inertia_kgm2))
        object.__setattr__(self, "gear", _nonnegative("motor", "gear", self.gear, positive=True))

    @property
    def limited(self) -> bool:
        """Whether a torque or a speed limit is given."""
        return self.max_torque_Nm is not None or self.max_speed_rpm is not None


@dataclass(frozen=True)
class Task:
    """What the robot must do at every pose it serves, SI: move the platform at up to
    ``speed_m_s`` in any direction while accelerating it at up to ``acceleration_m_s2`` in
    any direction (the two independent), carrying ``payload_kg`` (None: the masses'
    own ``payload_kg``)."""

    speed_m_s: float
    acceleration_m_s2: float
    payload_kg: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed_m_s", _nonnegative("task", "speed_m_s", self.speed_m_s))
        object.__setattr__(self, "acceleration_m_s2",
                           _nonnegative("task", "acceleration_m_s2", self.acceleration_m_s2))
        if self.payload_kg is not None:
            object.__setattr__(self, "payload_kg", _nonnegative("task", "payload_kg", self.payload_kg))


class Demand(NamedTuple):
    """What a task asks of the motors at each pose (:meth:`Dynamics.demand`), each (..., 3)
    per motor at the motor shaft: ``torque_Nm``, the largest |torque| over every platform
    velocity and acceleration the task allows (exact for the model), and ``speed_rpm``, the
    largest |speed|; ``served`` (...,): both within the motor's limits at every motor."""

    torque_Nm: np.ndarray
    speed_rpm: np.ndarray
    served: np.ndarray


class JointMotion(NamedTuple):
    """The arms' motion for a platform motion, each (..., 3): ``theta`` (rad, commanded),
    ``theta_dot`` (rad/s), ``theta_ddot`` (rad/s^2), and ``J`` (..., 3, 3), the Jacobian
    in m/rad."""

    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    J: np.ndarray


class TorqueParts(NamedTuple):
    """The arms' torques split by what they scale with, each (..., 3), N m at the arm:
    ``inertial`` = I theta_ddot + J^T m p_ddot (quadratic in the speed of a given path:
    times 1/T^2 when the path is run in T instead of 1 s), ``gravity`` = tau_arms -
    J^T m g (at rest)."""

    inertial: np.ndarray
    gravity: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.inertial + self.gravity


def _vector(name: str, value, shape) -> np.ndarray:
    arr = np.zeros(shape) if value is None else np.asarray(value, dtype=float)
    try:
        arr = np.broadcast_to(arr, shape)
    except ValueError:
        raise InputError(f"{name} must have the shape of the points {shape}, got {np.shape(value)}") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


class Dynamics:
    """The lumped dynamic model of one robot with its masses and motors (module notes).

    Parameters
    ----------
    model : Geometry or Robot
        The drawing (its nominal robot) or a robot as built.
    masses : Masses
    motor : Motor, optional (default: a direct drive without rotor inertia or limits)
    unit : "mm", "cm" or "m"
        The robot's length unit, when it does not state it itself.

    Attributes: ``robot`` (the Robot), ``scale`` (metres per length unit), ``inertia``
    (3,) I_i about the actuator axes at the arm side, kg m^2, ``arm_moment`` (3,) the
    arms' and elbow masses' first moment about the axes, kg m, ``moving_kg`` the point
    mass at P.
    """

    def __init__(self, model, masses: Masses, motor: Motor | None = None, *, unit: str | None = None):
        if not isinstance(model, (Geometry, Robot)):
            raise InputError(f"expected a Geometry or a Robot, got {type(model).__name__}")
        if not isinstance(masses, Masses):
            raise InputError(f"masses must be a Masses, got {type(masses).__name__}")
        motor = Motor() if motor is None else motor
        if not isinstance(motor, Motor):
            raise InputError(f"motor must be a Motor, got {type(motor).__name__}")
        self.model = model
        self.robot = as_robot(model)
        self.masses = masses
        self.motor = motor
        self.scale = metres_per_unit(model, unit)
        self.unit = self.robot.unit or unit
        a = self.robot.legs.a * self.scale
        self.a_m = a
        self.b_m = self.robot.legs.b * self.scale
        arm_i = masses.arm_kg * a * a / 3.0 if masses.arm_inertia_kgm2 is None else np.full(3, masses.arm_inertia_kgm2)
        self.inertia = motor.inertia_kgm2 * motor.gear**2 + arm_i + masses.elbow_share_kg * a * a
        self.arm_moment = masses.arm_kg * masses.arm_com * a + masses.elbow_share_kg * a
        self.moving_kg = masses.moving_kg

    # ------------------------------------------------------------------ kinematics
    def _arm_frames(self, theta):
        L = self.robot.legs
        t = theta + L.theta0
        c, s = np.cos(t)[..., None], np.sin(t)[..., None]
        return c * L.u + s * L.w, -s * L.u + c * L.w          # r_i, t_i (..., 3, 3)

    def joint_motion(self, points, velocity=None, acceleration=None) -> JointMotion:
        """theta, theta_dot, theta_ddot and J (m/rad) for the platform at ``points``
        (..., 3; length unit) moving at ``velocity`` (m/s) with ``acceleration`` (m/s^2),
        both (..., 3) or None for zero.  Unreachable and singular poses raise, naming the
        point (:func:`deltalib.kinematics.jacobian`)."""
        P = as_points(points)
        v = _vector("velocity", velocity, P.shape)
        acc = _vector("acceleration", acceleration, P.shape)
        theta = _kinematics.ik(self.model, P)
        fac = _kinematics.jacobian(self.model, P, factors=True)
        J = fac.J * self.scale
        n = fac.Jp
        jth = np.diagonal(fac.Jtheta, axis1=-2, axis2=-1) * self.scale
        r_hat, t_hat = self._arm_frames(theta)
        theta_dot = np.einsum("...ik,...k->...i", n, v) / jth
        rel = v[..., None, :] - (self.a_m * theta_dot)[..., None] * t_hat   # p_dot - B_dot_i
        theta_ddot = (np.einsum("...ik,...k->...i", n, acc)
                      + self.a_m * theta_dot**2 * np.einsum("...ik,...ik->...i", n, r_hat)
                      + np.einsum("...ik,...ik->...i", rel, rel) / self.b_m) / jth
        return JointMotion(theta, theta_dot, theta_ddot, J)

    # ------------------------------------------------------------------ torques
    def torque_parts(self, points, velocity=None, acceleration=None) -> TorqueParts:
        """The arms' torques (N m at the arm) split as :class:`TorqueParts`."""
        return self.motion_and_torques(points, velocity, acceleration)[1]

    def motion_and_torques(self, points, velocity=None, acceleration=None):
        """``(JointMotion, TorqueParts)`` of one pass: :meth:`joint_motion` and
        :meth:`torque_parts` together."""
        jm = self.joint_motion(points, velocity, acceleration)
        P = np.asarray(points, float)
        acc = _vector("acceleration", acceleration, P.shape)
        m = self.moving_kg
        _, t_hat = self._arm_frames(jm.theta)
        inertial = self.inertia * jm.theta_ddot + m * np.einsum("...ji,...j->...i", jm.J, acc)
        g = np.array([0.0, 0.0, GRAVITY])
        arms = -GRAVITY * self.arm_moment * t_hat[..., 2]
        gravity = arms - m * np.einsum("...ji,...j->...i", jm.J, np.broadcast_to(g, P.shape))
        return jm, TorqueParts(inertial, gravity)

    def torques(self, points, velocity=None, acceleration=None) -> np.ndarray:
        """tau = I theta_ddot + tau_arms + J^T m (p_ddot - g), (..., 3), N m at the arm."""
        return self.torque_parts(points, velocity, acceleration).total

    def motor_torques(self, points, velocity=None, acceleration=None) -> np.ndarray:
        """The torques at the motor shafts, N m: :meth:`torques` over the gear ratio."""
        return self.torques(points, velocity, acceleration) / self.motor.gear

    def static_torques(self, points) -> np.ndarray:
        """The arms' holding torques at rest, (..., 3), N m at the arm: tau_arms - J^T m g."""
        return self.torques(points)

    def motor_speeds_rpm(self, points, velocity) -> np.ndarray:
        """The motor shafts' speeds, rpm (signed), for the platform velocity (m/s)."""
        return self.joint_motion(points, velocity).theta_dot * self.motor.gear / RPM

    # ------------------------------------------------------------------ a task's demand
    def demand(self, points, task: Task) -> Demand:
        """The largest motor torque and speed a :class:`Task` needs at each pose (..., 3).

        The task lets the platform move at any velocity v with |v| <= V and accelerate at
        any a with |a| <= A, independently.  Motor i's speed is |j_i . v| gear with j_i the
        row i of J^-1 (n_i / J_theta,ii), largest V |j_i| gear: the speed limit bounds the
        rows of the inverse Jacobian, |j_i| <= omega_max / (gear V).  Its torque is
        g_i . a + c_i + v^T Q_i v with g_i = I_i j_i + m J[:, i] (linear in a), c_i the
        holding torque and Q_i the velocity-product terms of I_i theta_ddot_i (module
        notes); over the two balls its largest magnitude is exactly
        A |g_i| + max(|c_i + V^2 max(lambda_max(Q_i), 0)|, |c_i + V^2 min(lambda_min(Q_i), 0)|),
        since v^T Q_i v takes every value between V^2 min(lambda_min, 0) and
        V^2 max(lambda_max, 0) on the ball.  ``served`` compares both with the motor's
        ``max_torque_Nm`` and ``max_speed_rpm`` (a limit not given never binds).  The task's
        ``payload_kg`` replaces the masses' when given."""
        if not isinstance(task, Task):
            raise InputError(f"task must be a Task, got {type(task).__name__}")
        dyn = self
        if task.payload_kg is not None and task.payload_kg != self.masses.payload_kg:
            dyn = Dynamics(self.model, self.masses.replace(payload_kg=task.payload_kg), self.motor,
                           unit=self.unit)
        P = as_points(points)
        theta = _kinematics.ik(dyn.model, P)
        fac = _kinematics.jacobian(dyn.model, P, factors=True)
        J = fac.J * dyn.scale
        n = fac.Jp
        jth = np.diagonal(fac.Jtheta, axis1=-2, axis2=-1) * dyn.scale
        r_hat, t_hat = dyn._arm_frames(theta)
        j = n / jth[..., None]                                           # rows of J^-1, 1/m
        g = dyn.inertia[:, None] * j + dyn.moving_kg * np.swapaxes(J, -1, -2)
        # the holding torques (the gravity part of eq. tau at rest), from the same J
        c = (-GRAVITY * dyn.arm_moment * t_hat[..., 2]
             - dyn.moving_kg * GRAVITY * J[..., 2, :])
        a, b = dyn.a_m[:, None, None], dyn.b_m[:, None, None]
        jj = j[..., :, None] * j[..., None, :]                           # (..., 3 legs, 3, 3)
        M = np.eye(3) - a * t_hat[..., :, None] * j[..., None, :]       # v -> v - B_dot_i
        Q = (a * np.einsum("...ik,...ik->...i", n, r_hat)[..., None, None] * jj
             + np.swapaxes(M, -1, -2) @ M / b)
        Q = Q * (dyn.inertia / jth)[..., None, None]
        lam = sym3_eigvalsh(0.5 * (Q + np.swapaxes(Q, -1, -2)))
        V2 = task.speed_m_s**2
        hi = c + V2 * np.maximum(lam[..., -1], 0.0)
        lo = c + V2 * np.minimum(lam[..., 0], 0.0)
        arm = task.acceleration_m_s2 * np.linalg.norm(g, axis=-1) + np.maximum(np.abs(hi), np.abs(lo))
        torque = arm / dyn.motor.gear
        speed = task.speed_m_s * np.linalg.norm(j, axis=-1) * dyn.motor.gear / RPM
        served = np.ones(P.shape[:-1], dtype=bool)
        if dyn.motor.max_torque_Nm is not None:
            served &= np.all(torque <= dyn.motor.max_torque_Nm, axis=-1)
        if dyn.motor.max_speed_rpm is not None:
            served &= np.all(speed <= dyn.motor.max_speed_rpm, axis=-1)
        return Demand(torque, speed, served)

    # ------------------------------------------------------------------ mass matrices
    def joint_mass_matrix(self, points) -> np.ndarray:
        """M(theta) = diag(I) + m J^T J, (..., 3, 3), kg m^2: T = theta_dot^T M theta_dot / 2."""
        J = _kinematics.jacobian(self.model, as_points(points)) * self.scale
        return np.eye(3) * self.inertia + self.moving_kg * np.einsum("...ki,...kj->...ij", J, J)

    def cartesian_mass_matrix(self, points, *, arms: bool = True) -> np.ndarray:
        """The mass the platform's motion meets, (..., 3, 3), kg: m I + J^-T diag(I) J^-1
        (``arms``), or m I alone (the platform, the payload and the rods' share)."""
        P = as_points(points)
        M = np.broadcast_to(self.moving_kg * np.eye(3), P.shape[:-1] + (3, 3)).copy()
        if arms:
            Jinv = np.linalg.inv(_kinematics.jacobian(self.model, P) * self.scale)
            M += np.einsum("...ki,...k,...kj->...ij", Jinv, np.broadcast_to(self.inertia, P.shape), Jinv)
        return M

    def __repr__(self) -> str:
        return (f"Dynamics({self.robot!s}, unit={self.unit!r}, moving_kg={self.moving_kg:g}, "
                f"inertia_kgm2={np.array2string(self.inertia, precision=4)})")
