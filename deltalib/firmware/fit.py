"""What a firmware cannot express: the best fit of its family of robots to a robot as built,
and the position error that fit leaves over the workspace.

A firmware describes a smaller family of robots than :class:`~deltalib.robot.Robot`
(Klipper's ``rotary_delta``: one shoulder radius and height, no axis tilts; Smoothieware:
three identical legs at 0, 120, 240 degrees).  :func:`sample_poses` takes the robot's
workspace points (a grid over the region it reaches, kept where the singularity measures
are at least :data:`MARGIN`, so that the comparison is not dominated by poses no machine
uses: the margins of chapter 6, examples/buildable.toml) and the commanded angles the
robot needs for them; :func:`fit` finds the family
member whose forward kinematics at those angles is nearest the points in the least-squares
sense (scipy's ``least_squares``, from the member the plain projection gives), and
:func:`position_error` is the largest and the root-mean-square distance
|fk_member(theta_k) - P_k| over the sample: what a controller using the member's
configuration would miss by when driving the robot as built.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..robot import Robot, fk, ik, pose_status
from .machine import FirmwareError

__all__ = ["Sample", "sample_poses", "position_error", "controller_error", "fit", "MARGIN", "GRID"]

#: Smallest singularity measures (type I, type II, in [0, 1]) of a sampled pose.
MARGIN = (0.1, 0.3)
#: Grid over the workspace's bounding box (x, y, z points).
GRID = (21, 21, 13)


class Sample(NamedTuple):
    """Workspace points P (n, 3) of the robot (thesis frame) and their commanded angles
    theta (n, 3), radians."""

    points: np.ndarray
    theta: np.ndarray


def sample_poses(robot: Robot, grid=GRID, margin=MARGIN) -> Sample:
    """The robot's workspace on a grid (see the module): its bounding box is
    [-e, e]^2 in x, y (e = the longest R + a + b) and, in z, from above the base joints'
    lowest plane to the farthest reach of an arm and a rod below it."""
    v = {p: np.asarray(getattr(robot, p)) for p in ("R", "a", "b", "r", "h")}
    e = float(np.max(v["R"] + v["a"] + v["b"]))
    z0 = float(np.min(v["h"]) - np.max(v["a"]))
    z1 = float(np.max(v["h"]) + np.max(v["a"] + v["b"]))
    xs = np.linspace(-e, e, grid[0])
    ys = np.linspace(-e, e, grid[1])
    zs = np.linspace(z0, z1, grid[2])
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    th, ok = ik(robot, P, invalid="nan", backend="numpy")
    P, th = P[ok], th[ok]
    if len(P):
        _, n, dtheta, det, status, _ = pose_status(robot, P)
        type1 = np.min(np.abs(dtheta) / robot.legs.a, axis=-1)
        keep = (status == 0) & (type1 >= margin[0]) & (np.abs(det) >= margin[1])
        # the assembly mode of the robot's own forward kinematics (below the base)
        Pf, okf = fk(robot, th, invalid="nan", backend="numpy")
        keep &= okf & (np.linalg.norm(np.where(okf[:, None], Pf, 0.0) - P, axis=-1)
                       <= 1e-9 * max(e, 1.0))
        P, th = P[keep], th[keep]
    if len(P) < 20:
        raise FirmwareError(f"{robot} keeps only {len(P)} points of its workspace clear of the "
                            "singularities: the fit of a firmware's geometry needs more")
    return Sample(P, th)


def position_error(candidate: Robot, sample: Sample) -> tuple[float, float]:
    """``(largest, rms)`` of |fk(candidate, theta_k) - P_k| over the sample (the robot's
    unit): how far the candidate's model puts the poses the robot reaches at its commanded
    angles; infinite where the candidate cannot assemble at some theta_k."""
    P, ok = fk(candidate, sample.theta, invalid="nan", backend="numpy")
    if not ok.all():
        return float("inf"), float("inf")
    d = np.linalg.norm(P - sample.points, axis=-1)
    return float(d.max()), float(np.sqrt(np.mean(d * d)))


def controller_error(robot: Robot, model: Robot, sample: Sample) -> tuple[float, float]:
    """``(largest, rms)`` of |fk(robot, ik(model, P_k)) - P_k| over the sample: how far the
    robot as built lands from each P_k when a controller computes its commands with
    ``model`` (both in the same thesis frame, commanded angles from the same zeros);
    infinite where the model cannot reach a P_k or the robot cannot close there."""
    th, ok = ik(model, sample.points, invalid="nan", backend="numpy")
    if not ok.all():
        return float("inf"), float("inf")
    P, okf = fk(robot, th, reference=sample.points, invalid="nan", backend="numpy")
    if not okf.all():
        return float("inf"), float("inf")
    d = np.linalg.norm(P - sample.points, axis=-1)
    return float(d.max()), float(np.sqrt(np.mean(d * d)))


def fit(build, p0, sample: Sample, x_scale):
    """The parameters p of ``build(p) -> Robot`` nearest the sample: least squares on
    fk(build(p), theta_k) - P_k from ``p0``, each parameter's typical step in
    ``x_scale``.  Returns ``(p, build(p))``; ``p0`` itself when no better is found."""
    from scipy.optimize import least_squares

    size = float(np.max(np.abs(sample.points))) + 1.0
    penalty = 10.0 * size

    def residual(p):
        try:
            cand = build(p)
        except Exception:  # a step outside the robots' domain (a negative length)
            return np.full(sample.points.size, penalty)
        P, ok = fk(cand, sample.theta, invalid="nan", backend="numpy")
        return np.where(ok[:, None], P - sample.points, penalty).ravel()

    p0 = np.asarray(p0, float)
    res = least_squares(residual, p0, x_scale=np.asarray(x_scale, float), xtol=1e-15, ftol=1e-15,
                        gtol=1e-15, max_nfev=100 * (len(p0) + 1))
    best = res.x if np.sum(residual(res.x) ** 2) < np.sum(residual(p0) ** 2) else p0
    return best, build(best)
