"""The parallelogram rod by rod: each lower arm as two rods with their own lengths and
joint positions, and the platform's six-degree-of-freedom pose that they give.

:mod:`deltalib.robot` models each lower arm as an ideal parallelogram: its two rods of
equal length b_i on joints spaced equally at the elbow and at the platform, so that the
platform only translates and leg i constrains P to one sphere.  A built parallelogram is
two rods: rod j = 0, 1 of leg i has its own length L_ij, its elbow joint at

    B_ij = B_i + E_ij[0] e1_i + E_ij[1] axis_i + E_ij[2] e3_i

(offsets in the upper arm's frame: e1_i = cos t u_i + sin t w_i along the arm, the
actuator axis, e3_i = -sin t u_i + cos t w_i; t the true arm angle), and its platform
joint at P + Rot (c_i + F_ij), with offsets F_ij in the platform's frame (c_i the robot
model's platform-joint offset) and Rot the platform's orientation.  The six constraints
|P + Rot (c_i + F_ij) - B_ij| = L_ij fix the platform's position and orientation; unequal
rods or spacings turn it, which the translation-only model cannot show.

:func:`ideal` builds the ideal parallelogram of a robot (the rods of length b_i, the joints
at +/- spacing / 2 along the actuator axis at both ends: then Rot = I and P is the robot
model's); :func:`pose` solves the six constraints by Newton's method from the ideal
solution (the robot model's forward kinematics with each leg's mean rod length, no
rotation) and raises :class:`ParallelogramError` when it does not converge;
:func:`pose_errors` gives, for robots built with rod deviations and commanded by the
robot model, the position error beside that of the ideal-parallelogram model and the
platform's orientation error.  Lengths in the robot's unit, angles in radians.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import interrupt
from . import robot as _robot
from .errors import DeltaError, InputError
from .geometry import as_angles, as_points
from .robot import Robot

__all__ = ["Parallelogram", "RodPose", "PoseErrors", "RodStudy", "ParallelogramError", "ideal", "pose",
           "pose_errors", "rod_tolerances", "rotation_angles", "MAX_ITER"]

#: Newton steps before :func:`pose` gives up.
MAX_ITER = 40


class ParallelogramError(DeltaError):
    """The rod-by-rod pose could not be solved (Newton's method did not converge from the
    ideal solution, or the rods' constraints are singular there)."""


class Parallelogram(NamedTuple):
    """Two rods per leg on a robot (see the module).

    ``robot``: the :class:`~deltalib.robot.Robot` (its upper arms, base and platform
    joints); ``rods`` (3, 2): the rods' lengths; ``elbow`` (3, 2, 3): the elbow joints'
    offsets from B_i in the arm's frame (along the arm, along the axis, normal);
    ``platform`` (3, 2, 3): the platform joints' offsets from C_i in the platform's frame.
    """

    robot: Robot
    rods: np.ndarray
    elbow: np.ndarray
    platform: np.ndarray

    def deviated(self, rods=0.0, elbow=0.0, platform=0.0) -> "Parallelogram":
        """A copy with the rods' lengths (3, 2) and the joints' offsets (3, 2, 3) changed by
        the given deviations."""
        return Parallelogram(self.robot, self.rods + np.asarray(rods, float),
                             self.elbow + np.asarray(elbow, float), self.platform + np.asarray(platform, float))


def ideal(robot, spacing) -> Parallelogram:
    """The ideal parallelogram of ``robot`` (a Robot or a Geometry): the rods of length b_i,
    their joints at -spacing / 2 and +spacing / 2 along the actuator axis, at the elbow and
    on the platform.  ``spacing``: one length, or three (per leg)."""
    robot = _robot.as_robot(robot)
    s = np.broadcast_to(np.asarray(spacing, float), (3,)).copy()
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError(f"the rods' joint spacing must be positive and finite, got {np.asarray(spacing).tolist()}")
    half = np.stack([-s / 2, s / 2], axis=1)                              # (3, 2)
    elbow = np.zeros((3, 2, 3))
    elbow[:, :, 1] = half
    platform = half[:, :, None] * robot.legs.axis[:, None, :]
    rods = np.repeat(np.asarray(robot.b, float)[:, None], 2, axis=1)
    return Parallelogram(robot, rods, elbow, platform)


class RodPose(NamedTuple):
    """Result of :func:`pose` (shapes (...,) of the angles' batch): ``P`` (..., 3) the
    platform's position; ``R`` (..., 3, 3) its orientation (columns: the platform frame's
    axes); ``rotation`` (..., 3) the rotation vector of R (axis times angle, radians);
    ``tilt`` (...,) the angle of the platform's normal from z, radians; ``yaw`` (...,) its
    rotation about z, radians; ``iterations``: Newton steps taken; ``residual``: the
    largest | |rod| - L_ij | at the solution."""

    P: np.ndarray
    R: np.ndarray
    rotation: np.ndarray
    tilt: np.ndarray
    yaw: np.ndarray
    iterations: int
    residual: float


def _skew_exp(w):
    """Rotation matrices exp([w]x) (..., 3, 3) of rotation vectors w (..., 3) (Rodrigues)."""
    th = np.sqrt(np.einsum("...k,...k->...", w, w))
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def rotation_angles(R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rotation vector (..., 3), tilt (...,), yaw (...,)) of rotation matrices R."""
    R = np.asarray(R, float)
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(tr)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):
        rot = np.where((s > 1e-12)[..., None], v * (ang / (2.0 * s))[..., None], 0.5 * v)
    tilt = np.arccos(np.clip(R[..., 2, 2], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1])
    return rot, tilt, yaw


def _elbows(par: Parallelogram, theta):
    """The elbow joints B_ij (..., 3, 2, 3) at commanded angles theta (..., 3)."""
    L = par.robot.legs
    t = theta + L.theta0
    cs, sn = np.cos(t)[..., None], np.sin(t)[..., None]
    e1 = cs * L.u + sn * L.w                                               # (..., 3, 3)
    e3 = -sn * L.u + cs * L.w
    B = L.A + L.a[:, None] * e1
    E = par.elbow
    return (B[..., :, None, :] + E[..., 0, None] * e1[..., :, None, :]
            + E[..., 1, None] * L.axis[:, None, :] + E[..., 2, None] * e3[..., :, None, :])


def pose(par: Parallelogram, theta, *, start=None, max_iter: int = MAX_ITER, tol: float = 1e-13) -> RodPose:
    """The platform's pose (position and orientation) for commanded angles theta (..., 3),
    from the six rod constraints |P + Rot p_ij - B_ij| = L_ij, p_ij = c_i + F_ij.

    Newton's method on (P, rotation), the rotation updated as Rot <- exp([dw]x) Rot, from
    ``start`` (..., 3) with Rot = I (default: the ideal solution, the robot model's
    forward kinematics with each leg's mean rod length).  The residuals' Jacobian rows
    are (2 d_ij, 2 (Rot p_ij) x d_ij) with d_ij = P + Rot p_ij - B_ij.  Converged when
    every step is below ``tol`` times the rods' length (and ``tol`` radians).  The rods
    (..., 3, 2) and offsets (..., 3, 2, 3) of ``par`` may carry a batch of their own,
    broadcast against theta's.  Raises :class:`ParallelogramError` when Newton's method
    does not converge within ``max_iter`` steps or meets a singular system (no assembly
    near the ideal pose)."""
    th = as_angles(theta)
    batch = np.broadcast_shapes(th.shape[:-1], np.shape(par.rods)[:-2], np.shape(par.elbow)[:-3],
                                np.shape(par.platform)[:-3])
    th = np.broadcast_to(th, batch + (3,))
    if start is None:
        P = _mean_fk(par.robot, th, np.broadcast_to(par.rods, batch + (3, 2)).mean(axis=-1))
    else:
        P = np.broadcast_to(as_points(start, "start"), batch + (3,)).copy()
    return _solve(par, th, P, max_iter, tol)


def _mean_fk(robot: Robot, th, mean):
    """The robot model's forward kinematics with per-sample rod lengths ``mean`` (..., 3)
    (the ideal-parallelogram model of rods whose mean length is that)."""
    L = robot.legs
    t = th + L.theta0
    S = (L.A - L.c) + L.a[:, None] * (np.cos(t)[..., None] * L.u + np.sin(t)[..., None] * L.w)
    P, ok = _robot.three_spheres(S, mean, None)
    if not np.all(ok):
        raise ParallelogramError("no ideal solution to start from: a leg with its mean rod length "
                                 "cannot close at these angles")
    return P


def _solve(par: Parallelogram, th, P, max_iter: int, tol: float) -> RodPose:
    L = par.robot.legs
    batch = th.shape[:-1]
    rods = np.broadcast_to(par.rods, batch + (3, 2))
    B = _elbows(par, th)
    p = np.broadcast_to(L.c[:, None, :] + par.platform, batch + (3, 2, 3))
    R = np.broadcast_to(np.eye(3), batch + (3, 3)).copy()
    P = np.array(P, float)
    scale = float(np.max(rods))
    step = np.zeros(batch + (6,))
    for it in range(1, max_iter + 1):
        interrupt.check()  # a safe point at each Newton step
        q = np.einsum("...ab,...ijb->...ija", R, p)                        # Rot p_ij
        d = P[..., None, None, :] + q - B
        r = np.einsum("...k,...k->...", d, d) - rods**2                     # (..., 3, 2)
        J = np.concatenate([2.0 * d, 2.0 * np.cross(q, d)], axis=-1).reshape(batch + (6, 6))
        with np.errstate(all="ignore"):
            try:
                step = np.linalg.solve(J, -r.reshape(batch + (6, 1)))[..., 0]
            except np.linalg.LinAlgError:
                step = np.full(batch + (6,), np.nan)
        if not np.all(np.isfinite(step)):
            raise ParallelogramError("Newton's method on the six rods met a singular system "
                                     "(no assembly near the ideal pose)")
        P = P + step[..., :3]
        R = _skew_exp(step[..., 3:]) @ R
        if np.max(np.abs(step[..., :3])) <= tol * scale and np.max(np.abs(step[..., 3:])) <= tol:
            break
    else:
        raise ParallelogramError(f"the rod-by-rod pose did not converge from the ideal solution within "
                                 f"{max_iter} Newton steps (last step {float(np.max(np.abs(step))):.3g}): "
                                 "the rods' deviations are too large for an assembly near the ideal pose")
    q = np.einsum("...ab,...ijb->...ija", R, p)
    d = P[..., None, None, :] + q - B
    residual = float(np.max(np.abs(np.sqrt(np.einsum("...k,...k->...", d, d)) - rods)))
    rot, tilt, yaw = rotation_angles(R)
    return RodPose(P, R, rot, tilt, yaw, it, residual)


class PoseErrors(NamedTuple):
    """Result of :func:`pose_errors` (each of shape (...,) or (..., 3)):
    ``rod`` (..., 3) the position error of the rod-by-rod model; ``ideal`` (..., 3) that
    of the ideal-parallelogram model of the same robot (each leg's mean rod length);
    ``tilt``, ``yaw`` (...,) the platform's orientation error (radians); ``rotation``
    (..., 3) its rotation vector."""

    rod: np.ndarray
    ideal: np.ndarray
    tilt: np.ndarray
    yaw: np.ndarray
    rotation: np.ndarray


def pose_errors(par: Parallelogram, points, rods=0.0, elbow=0.0, platform=0.0) -> PoseErrors:
    """Errors of robots built with rod deviations, commanded to ``points`` (..., 3) by the
    robot model (theta = IK(P) of ``par.robot``): the rod-by-rod position error beside
    that of the ideal-parallelogram model with each leg's mean rod length, and the
    platform's orientation.  ``rods`` (..., 3, 2), ``elbow`` and ``platform``
    (..., 3, 2, 3) are deviations of ``par``'s, broadcast against the points' batch."""
    P0 = as_points(points)
    theta = _robot.ik(par.robot, P0, backend="numpy")
    built = par.deviated(rods, elbow, platform)
    rp = pose(built, theta)
    batch = rp.P.shape[:-1]
    ideal_P = _mean_fk(par.robot, np.broadcast_to(theta, batch + (3,)),
                       np.broadcast_to(built.rods, batch + (3, 2)).mean(axis=-1))
    return PoseErrors(rp.P - P0, ideal_P - P0, rp.tilt, rp.yaw, rp.rotation)


class RodStudy(NamedTuple):
    """Result of :func:`rod_tolerances`, per point (n,): the largest |e| of the rod-by-rod
    model (``rod``) and of the ideal-parallelogram model (``ideal``), the largest e_x of
    each (``rod_x``, ``ideal_x``) and the largest platform tilt (``tilt``, radians), over
    the vertices of the rods' tolerance box."""

    rod: np.ndarray
    ideal: np.ndarray
    rod_x: np.ndarray
    ideal_x: np.ndarray
    tilt: np.ndarray


def rod_tolerances(par: Parallelogram, points, tol: float, mismatch: float) -> RodStudy:
    """The rods of leg i built as b_i + d_i - m_i / 2 and b_i + d_i + m_i / 2, with
    |d_i| <= ``tol`` (the pair's common deviation, which the ideal-parallelogram model
    sees as a change of b_i) and |m_i| <= ``mismatch`` (their difference, which only the
    rod-by-rod model sees): the errors of both models at ``points`` (n, 3) over the 2^6
    vertices of that box (:class:`RodStudy`; a search over vertices, not a bound)."""
    P = as_points(points).reshape(-1, 3)
    if not (np.isfinite(tol) and np.isfinite(mismatch) and tol >= 0 and mismatch >= 0):
        raise InputError(f"rod tolerance and mismatch must be finite and non-negative, got {tol!r}, {mismatch!r}")
    signs = np.array([[s0, s1, s2] for s0 in (1.0, -1.0) for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)])
    d = signs[:, None, :] * tol                                            # (8, 1, 3)
    m = signs[None, :, :] * mismatch                                       # (1, 8, 3)
    rods = np.stack([d - m / 2, d + m / 2], axis=-1).reshape(64, 3, 2)
    e = pose_errors(par, P[:, None, :], rods=rods[None])
    return RodStudy(np.linalg.norm(e.rod, axis=-1).max(axis=1), np.linalg.norm(e.ideal, axis=-1).max(axis=1),
                    np.abs(e.rod[..., 0]).max(axis=1), np.abs(e.ideal[..., 0]).max(axis=1), e.tilt.max(axis=1))
