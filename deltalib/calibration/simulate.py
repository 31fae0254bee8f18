"""Simulated measurement: what an instrument would measure on a robot, and robots to measure.

* :func:`simulate`: the effector positions a robot reaches at commanded angles, with
  Gaussian noise per axis, all three coordinates or z alone (a dial gauge or a probe that
  reads heights);
* :func:`probe_bed`: a height probe on a flat bed, as firmware calibrations do it: at each
  (x, y) the controller lowers the effector (nominal model) until the real one touches the
  bed, and records the commanded angles and the bed's height;
* :func:`built_robot`: a robot built off its drawing, every one of the 33 parameters drawn
  uniformly within tolerances (lengths +-T, the joints' angles and axis tilts +-A, the
  actuators' zero offsets +-eps: the tolerances of chapter 8, for all parameters);
* :func:`poses_in_box`: commanded angles for random points of a box (the nominal IK).

Lengths in the robot's unit, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize

from .. import robot as rb
from ..errors import InputError
from ..geometry import as_points
from .measurements import Measurements, measurements

__all__ = ["simulate", "probe_bed", "built_robot", "poses_in_box"]


def _noise_vector(noise) -> np.ndarray:
    try:
        s = np.broadcast_to(np.asarray(noise, float), (3,)).copy()
    except (TypeError, ValueError):
        raise InputError(f"noise = {noise!r:.60} must be a number or three numbers (x, y, z)") from None
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(f"noise = {noise!r:.60} must be finite and non-negative")
    return s


def simulate(robot: rb.Robot, theta, *, noise=0.0, seed=None, z_only: bool = False,
             source: str = "simulated measurements") -> Measurements:
    """What an instrument measures when ``robot`` is commanded to ``theta`` (n, 3), radians.

    The true positions fk(robot, theta) plus independent Gaussian noise of standard
    deviation ``noise`` per axis (a number, or three for x, y, z; the robot's unit),
    from ``numpy.random.default_rng(seed)``; with ``z_only`` only z is measured (x and y
    left unmeasured, as a probe of heights reads them).  Raises where the robot cannot
    reach the angles."""
    th = np.atleast_2d(np.asarray(theta, float))
    s = _noise_vector(noise)
    P = rb.fk(robot, th)
    rng = np.random.default_rng(seed)
    values = P + rng.normal(size=P.shape) * s
    if z_only:
        values[:, :2] = np.nan
    return measurements(th, values, source=source)


def probe_bed(robot: rb.Robot, nominal: rb.Robot, xy, bed_z: float, *, noise: float = 0.0,
              seed=None, source: str = "simulated bed probe") -> Measurements:
    """A height probe on a flat bed at z = ``bed_z`` (thesis frame, z down): at each point
    of ``xy`` (n, 2) the controller, which believes ``nominal``, lowers the effector along z
    until ``robot`` (the real one) touches the bed; the commanded angles at that moment
    are recorded, with the bed's height plus Gaussian noise ``noise`` as the measured z
    (x and y unmeasured).  The commanded height solves fk(robot, ik(nominal, (x, y, z)))_z
    = bed_z by Brent's method."""
    xy = np.atleast_2d(np.asarray(xy, float))
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"xy must have shape (n, 2); got {xy.shape}")
    span = float(nominal.drawing.b)
    theta = np.empty((len(xy), 3))
    for k, (x, y) in enumerate(xy):
        def gap(z):
            return float(rb.fk(robot, rb.ik(nominal, [x, y, z], backend="numpy"), backend="numpy")[2]) - bed_z
        lo, hi = bed_z - 0.05 * span, bed_z + 0.05 * span
        z = optimize.brentq(gap, lo, hi, xtol=1e-14 * span, rtol=4 * np.finfo(float).eps)
        theta[k] = rb.ik(nominal, [x, y, z], backend="numpy")
    rng = np.random.default_rng(seed)
    values = np.full((len(xy), 3), np.nan)
    values[:, 2] = bed_z + rng.normal(size=len(xy)) * float(noise)
    return measurements(theta, values, source=source)


def built_robot(nominal: rb.Robot, tol_length: float, tol_angle_rad: float, tol_theta0_rad: float,
                *, seed=None) -> rb.Robot:
    """A robot built off ``nominal``: each length parameter (R, h, a, b, r, hp) off by a
    uniform deviation within +-``tol_length``, each joint angle and axis tilt (phi,
    tilt_radial, tilt_vertical, psi) within +-``tol_angle_rad``, each actuator zero offset
    theta0 within +-``tol_theta0_rad``; drawn from ``numpy.random.default_rng(seed)``."""
    for name, v in (("tol_length", tol_length), ("tol_angle_rad", tol_angle_rad),
                    ("tol_theta0_rad", tol_theta0_rad)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(f"{name} = {v!r} must be a finite non-negative number")
    rng = np.random.default_rng(seed)
    half = np.array([tol_theta0_rad if n.startswith("theta0") else
                     (tol_angle_rad if n.rsplit("_", 1)[0] in rb.ANGLES else tol_length)
                     for n in rb.NAMES])
    return nominal.deviated(rng.uniform(-1.0, 1.0, rb.N_PARAMETERS) * half)


def poses_in_box(nominal: rb.Robot, n: int, box, center=None, *, seed=None) -> np.ndarray:
    """Commanded angles (n, 3) of ``n`` points drawn uniformly in the box of sides ``box``
    about ``center`` (default the robot's home), by the nominal inverse kinematics."""
    size = np.asarray(box, float)
    c = nominal.home if center is None else as_points(center)
    rng = np.random.default_rng(seed)
    P = c + (rng.uniform(size=(int(n), 3)) - 0.5) * size
    return rb.ik(nominal, P, backend="numpy")
