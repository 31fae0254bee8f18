"""Klipper's delta calibration for rotary deltas, re-derived as a peer to compare with.

What Klipper does (its documentation, docs/Delta_Calibrate.md and docs/Config_Reference.md,
and its sources klippy/extras/delta_calibrate.py, klippy/kinematics/rotary_delta.py and
klippy/mathutil.py, read for their method; nothing here is copied from them):

* **The model.**  Klipper's ``rotary_delta`` kinematics works in mm with z up above the bed;
  stepper a, b, c drive the arm of the tower at ``angle`` (default 30, 150, 270 degrees);
  the shoulder joints sit at ``shoulder_radius`` from the centre (the base radius minus the
  effector's, R - r) and ``shoulder_height`` above the bed; the arm angle is zero
  horizontal and positive up; ``upper_arm_length`` and ``lower_arm_length`` per stepper;
  ``position_endstop`` is the z of the effector at the build centre when the stepper's
  endstop triggers, so that the arm's absolute angle at the endstop is the inverse
  kinematics of (0, 0, position_endstop) under the current parameters.  A probed point is
  remembered as its "stable position", the steps each stepper moved since its endstop,
  which does not depend on the parameters being fitted.
* **What it fits.**  ``DELTA_CALIBRATE`` probes the bed (seven points by default) and fits,
  for a rotary delta, four parameters: ``shoulder_height`` and the three endstop positions.
  ``DELTA_ANALYZE CALIBRATE=extended``, which adds distances measured with calipers on a
  printed test object, fits seven: those four and ``shoulder_radius``, ``angle_a`` and
  ``angle_b`` (the arm lengths are never fitted for a rotary delta; for a linear delta the
  sets are six and nine, with the arm lengths in the extended one).
* **The minimiser.**  Coordinate descent: every parameter in turn is tried at +step and
  -step; an improvement is kept and that parameter's step grows by 1.1, otherwise the
  value is restored and the step shrinks by 0.9; the steps start at 1 (mm or degree) and
  the descent stops when they sum to less than 1e-5 or after 10,000 rounds.  The error is
  the sum of the squared differences between the model's z at each probed stable position
  and the probe's height (in the extended mode weighted against the squared distance
  errors).

Here the same model, parameters, error and minimiser are written for deltalib's data:
a measurement file's commanded angles (thesis frame) become stable positions through the
nominal parameters, the measured z becomes the probe's height in Klipper's frame, and the
fitted parameters become a :class:`deltalib.robot.Robot` (thesis frame) whose errors over
the bed and over W_P can be compared with :func:`deltalib.calibration.calibrate`'s.  The
seven-parameter set is fitted to the same heights (Klipper itself adds its three extra
parameters only with the test object's distances).

**The frames.**  Klipper's frame is :mod:`deltalib.frames`' ``klipper`` one, scaled to mm
and with the bed at z_K = 0: a thesis-frame point (x, y, z) (z down from the base) is
x_K = k y, y_K = -k x, z_K = k (H0 - z), with k the millimetres per robot unit and H0 the
bed's thesis z.  Leg i at phi_i then stands at Klipper's angle phi_i - 90 deg: legs 1, 2,
3 are steppers c, a, b (:data:`STEPPER_OF_LEG`); an arm angle t (thesis, positive down)
is -t in Klipper's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import interrupt
from .. import robot as rb
from ..errors import InputError
from .measurements import Measurements

__all__ = ["BASIC", "EXTENDED", "STEPPER_OF_LEG", "DEFAULT_ANGLES", "KlipperConfig", "KlipperFit",
           "klipper_config", "klipper_robot", "klipper_heights", "klipper_fk", "klipper_ik",
           "coordinate_descent", "klipper_calibrate", "MM_PER_UNIT"]

#: The parameters Klipper's DELTA_CALIBRATE fits for a rotary delta, and its extended set.
BASIC = ("shoulder_height", "endstop_a", "endstop_b", "endstop_c")
EXTENDED = BASIC + ("shoulder_radius", "angle_a", "angle_b")
#: Klipper's stepper (0 a, 1 b, 2 c) of each thesis leg, under the frame map of the module.
STEPPER_OF_LEG = (2, 0, 1)
#: Klipper's default tower angles of steppers a, b, c, degrees.
DEFAULT_ANGLES = (30.0, 150.0, 270.0)
#: Millimetres per unit of a robot's stated unit.
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


class KlipperConfig(NamedTuple):
    """A rotary delta as Klipper configures it (mm, degrees; per stepper a, b, c)."""

    shoulder_radius: float
    shoulder_height: float
    angles: tuple
    upper_arms: tuple
    lower_arms: tuple
    endstops: tuple

    def params(self) -> dict:
        """The parameters by the names coordinate descent varies (``angle_a``, ...)."""
        out = {"shoulder_radius": self.shoulder_radius, "shoulder_height": self.shoulder_height}
        for j, s in enumerate("abc"):
            out[f"angle_{s}"] = self.angles[j]
            out[f"upper_arm_{s}"] = self.upper_arms[j]
            out[f"lower_arm_{s}"] = self.lower_arms[j]
            out[f"endstop_{s}"] = self.endstops[j]
        return out

    @classmethod
    def of(cls, params: dict) -> "KlipperConfig":
        return cls(params["shoulder_radius"], params["shoulder_height"],
                   tuple(params[f"angle_{s}"] for s in "abc"),
                   tuple(params[f"upper_arm_{s}"] for s in "abc"),
                   tuple(params[f"lower_arm_{s}"] for s in "abc"),
                   tuple(params[f"endstop_{s}"] for s in "abc"))


def _arrays(cfg: KlipperConfig):
    ang = np.radians(np.asarray(cfg.angles, float))
    return (np.stack([np.cos(ang), np.sin(ang)], axis=1), np.asarray(cfg.upper_arms, float),
            np.asarray(cfg.lower_arms, float))


def klipper_ik(cfg: KlipperConfig, points) -> np.ndarray:
    """Klipper-frame arm angles (..., 3 steppers), radians, at effector points (..., 3) in
    Klipper's frame: each arm solves |elbow(s) - P| = lower arm, the root of smaller |s|
    (deltalib's branch rule; Klipper's solver starts from the arm's last angle)."""
    P = np.asarray(points, float)
    radial, ua, la = _arrays(cfg)
    rho = P[..., None, 0] * radial[:, 0] + P[..., None, 1] * radial[:, 1]
    tau = -P[..., None, 0] * radial[:, 1] + P[..., None, 1] * radial[:, 0]
    X = rho - cfg.shoulder_radius
    Z = P[..., None, 2] - cfg.shoulder_height
    K = (ua * ua + X * X + Z * Z + tau * tau - la * la) / (2.0 * ua)
    rr = np.hypot(X, Z)
    with np.errstate(invalid="ignore"):
        half = np.arccos(K / rr)
    base = np.arctan2(Z, X)
    s1 = (base + half + math.pi) % (2 * math.pi) - math.pi
    s2 = (base - half + math.pi) % (2 * math.pi) - math.pi
    return np.where(np.abs(s1) <= np.abs(s2), s1, s2)


def _elbows(cfg: KlipperConfig, spos):
    radial, ua, _ = _arrays(cfg)
    out = (cfg.shoulder_radius + ua * np.cos(spos))[..., None] * np.concatenate(
        [radial, np.zeros((3, 1))], axis=1)
    out[..., 2] = cfg.shoulder_height + ua * np.sin(spos)
    return out


def klipper_fk(cfg: KlipperConfig, spos) -> np.ndarray:
    """The effector (..., 3) in Klipper's frame at arm angles ``spos`` (..., 3), radians:
    the point at the lower arms' lengths from the three elbows, below them (NaN where the
    spheres do not meet)."""
    E = _elbows(cfg, np.asarray(spos, float))
    la = np.asarray(cfg.lower_arms, float)
    return _trilaterate(E, la)


def _cross(u, v):
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _trilaterate(S, radii):
    """The point at distances ``radii`` (3,) from the centres S (..., 3, 3) on the side of
    smaller z (below the elbows), NaN where the spheres do not meet: with n2 = S2 - S1,
    n3 = S3 - S1, d = n2 x n3, the point of the centres' plane equidistant in power from
    the three spheres is S1 + (c2 (n3 x d) + c3 (d x n2)) / |d|^2 with
    c_k = (|n_k|^2 + r1^2 - r_k^2) / 2, and the answer lies +-d sqrt(h) from it."""
    n2 = S[..., 1, :] - S[..., 0, :]
    n3 = S[..., 2, :] - S[..., 0, :]
    d = _cross(n2, n3)
    dd = np.sum(d * d, axis=-1)
    r1 = radii[0] ** 2
    c2 = 0.5 * (np.sum(n2 * n2, axis=-1) + r1 - radii[1] ** 2)
    c3 = 0.5 * (np.sum(n3 * n3, axis=-1) + r1 - radii[2] ** 2)
    q = (c2[..., None] * _cross(n3, d) + c3[..., None] * _cross(d, n2)) / dd[..., None]
    h = (r1 - np.sum(q * q, axis=-1)) / dd
    with np.errstate(invalid="ignore"):
        t = np.sqrt(h)
    sign = np.where(d[..., 2] > 0, -1.0, 1.0)  # towards smaller z
    return S[..., 0, :] + q + (sign * t)[..., None] * d


def _abs_endstops(cfg: KlipperConfig) -> np.ndarray:
    """Each arm's absolute angle when its endstop triggers (Klipper's frame, radians): the
    arm's inverse kinematics at (0, 0, position_endstop)."""
    pts = np.array([[0.0, 0.0, e] for e in cfg.endstops])
    return np.diagonal(klipper_ik(cfg, pts))  # arm j at its own endstop point


def klipper_heights(cfg: KlipperConfig, since_endstop) -> np.ndarray:
    """z (mm, Klipper's frame) of the effector at stable positions given as the angles
    each arm moved since its endstop (n, 3 steppers), radians (steps times step
    distance): the arm's angle is its absolute endstop angle minus that."""
    return klipper_fk(cfg, _abs_endstops(cfg) - np.asarray(since_endstop, float))[..., 2]


def _endstop_angle(sr, sh, ua, la, e):
    """An arm's angle (radians, Klipper's frame) with the effector at (0, 0, e): the root of
    smaller |s| of (ua cos s - sr)^2 + (sh + ua sin s - e)^2 = la^2 (scalars)."""
    X, Z = -sr, e - sh
    K = (ua * ua + X * X + Z * Z - la * la) / (2.0 * ua)
    rr = math.hypot(X, Z)
    if not rr or abs(K) > rr:
        return math.nan
    base, half = math.atan2(Z, X), math.acos(K / rr)
    s1 = (base + half + math.pi) % (2 * math.pi) - math.pi
    s2 = (base - half + math.pi) % (2 * math.pi) - math.pi
    return s1 if abs(s1) <= abs(s2) else s2


def _fast_heights(params: dict, since: np.ndarray) -> np.ndarray:
    """:func:`klipper_heights` for the descent's many evaluations: the same arithmetic on
    component arrays (``since`` (n, 3)), without building a configuration."""
    sr, sh = params["shoulder_radius"], params["shoulder_height"]
    ex, ey, ez = [], [], []
    for j, s in enumerate("abc"):
        ua, la = params[f"upper_arm_{s}"], params[f"lower_arm_{s}"]
        ang = math.radians(params[f"angle_{s}"])
        spos = _endstop_angle(sr, sh, ua, la, params[f"endstop_{s}"]) - since[:, j]
        rad = sr + ua * np.cos(spos)
        ex.append(rad * math.cos(ang))
        ey.append(rad * math.sin(ang))
        ez.append(sh + ua * np.sin(spos))
    r = [params[f"lower_arm_{s}"] ** 2 for s in "abc"]
    ax, ay, az = ex[1] - ex[0], ey[1] - ey[0], ez[1] - ez[0]      # n2
    bx, by, bz = ex[2] - ex[0], ey[2] - ey[0], ez[2] - ez[0]      # n3
    dx, dy, dz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    dd = dx * dx + dy * dy + dz * dz
    c2 = 0.5 * (ax * ax + ay * ay + az * az + r[0] - r[1])
    c3 = 0.5 * (bx * bx + by * by + bz * bz + r[0] - r[2])
    # q = (c2 (n3 x d) + c3 (d x n2)) / |d|^2
    qx = (c2 * (by * dz - bz * dy) + c3 * (dy * az - dz * ay)) / dd
    qy = (c2 * (bz * dx - bx * dz) + c3 * (dz * ax - dx * az)) / dd
    qz = (c2 * (bx * dy - by * dx) + c3 * (dx * ay - dy * ax)) / dd
    h = (r[0] - (qx * qx + qy * qy + qz * qz)) / dd
    with np.errstate(invalid="ignore"):
        t = np.sqrt(h)
    sign = np.where(dz > 0, -1.0, 1.0)
    return ez[0] + qz + sign * t * dz


def _mm_per_unit(robot: rb.Robot, mm_per_unit):
    if mm_per_unit is not None:
        k = float(mm_per_unit)
        if not (math.isfinite(k) and k > 0):
            raise InputError(f"mm_per_unit = {mm_per_unit!r} must be a positive number")
        return k
    return MM_PER_UNIT.get(robot.unit, 1.0)


def klipper_config(nominal: rb.Robot, *, bed_z: float, endstop_deg: float = -20.0,
                   mm_per_unit: float | None = None) -> KlipperConfig:
    """Klipper's configuration of the robot ``nominal`` (one Klipper can express: actuator
    axes untilted, every base joint at one height and every platform joint at the height
    of P, each platform joint at its base joint's angle, one R - r, no zero offsets),
    with the bed at thesis height ``bed_z`` and the endstops triggering at the commanded
    arm angle ``endstop_deg`` (thesis convention, negative above horizontal)."""
    v = nominal._values
    problems = [name for name, bad in (
        ("tilted actuator axes", np.any(v["tilt_radial"]) or np.any(v["tilt_vertical"])),
        ("base joints at different heights", np.ptp(v["h"]) != 0.0),
        ("platform joints off the platform's plane", np.any(v["hp"])),
        ("platform joints not at their base joints' angles", np.any(v["psi"] != v["phi"])),
        ("unequal R - r", np.ptp(v["R"] - v["r"]) > 1e-12 * float(np.max(v["R"]))),
        ("actuator zero offsets", np.any(v["theta0"]))) if bad]
    if problems:
        raise InputError(f"Klipper's rotary delta cannot express this robot: {', '.join(problems)}")
    k = _mm_per_unit(nominal, mm_per_unit)
    ang = [0.0] * 3
    for leg, j in enumerate(STEPPER_OF_LEG):
        ang[j] = (math.degrees(float(v["phi"][leg])) - 90.0) % 360.0
    arms = [0.0] * 3
    rods = [0.0] * 3
    for leg, j in enumerate(STEPPER_OF_LEG):
        arms[j] = k * float(v["a"][leg])
        rods[j] = k * float(v["b"][leg])
    end = rb.fk(nominal, np.full(3, math.radians(endstop_deg)), backend="numpy")
    z_end = k * (bed_z - float(end[2]))
    return KlipperConfig(k * float(v["R"][0] - v["r"][0]), k * (bed_z - float(v["h"][0])),
                         tuple(ang), tuple(arms), tuple(rods), (z_end, z_end, z_end))


def klipper_robot(nominal: rb.Robot, cfg: KlipperConfig, *, bed_z: float,
                  reference: KlipperConfig, mm_per_unit: float | None = None) -> rb.Robot:
    """The robot (thesis frame, ``nominal``'s unit) that Klipper's configuration ``cfg``
    describes, for a controller that commands angles through ``reference`` (the
    configuration the stable positions were recorded with): the endstops' absolute
    angles differ by the zero offsets theta0 = abs(reference) - abs(cfg)."""
    k = _mm_per_unit(nominal, mm_per_unit)
    d_end = _abs_endstops(reference) - _abs_endstops(cfg)
    kw = {p: np.array(getattr(nominal, p), float) for p in rb.PARAMETERS}
    for leg, j in enumerate(STEPPER_OF_LEG):
        phi = math.radians(cfg.angles[j] + 90.0)
        phi = float(nominal.phi[leg]) + (phi - float(nominal.phi[leg]) + math.pi) % (2 * math.pi) - math.pi
        kw["phi"][leg] = phi
        kw["psi"][leg] = phi
        kw["R"][leg] = cfg.shoulder_radius / k + nominal.r[leg]
        kw["h"][leg] = bed_z - cfg.shoulder_height / k
        kw["a"][leg] = cfg.upper_arms[j] / k
        kw["b"][leg] = cfg.lower_arms[j] / k
        kw["theta0"][leg] = d_end[j]
    return rb.Robot(**kw, unit=nominal.unit, frame=nominal.frame)


def coordinate_descent(adjust, params: dict, error, *, threshold: float = 1e-5,
                       max_rounds: int = 10_000):
    """Klipper's coordinate descent (see the module): returns (params, best error,
    rounds, evaluations)."""
    params = dict(params)
    step = {name: 1.0 for name in adjust}
    best = error(params)
    evaluations = 1
    rounds = 0
    while sum(step.values()) > threshold and rounds < max_rounds:
        interrupt.check()  # a safe point: each round of the descent
        rounds += 1
        for name in adjust:
            orig = params[name]
            for trial in (orig + step[name], orig - step[name]):
                params[name] = trial
                e = error(params)
                evaluations += 1
                if e < best:
                    best = e
                    step[name] *= 1.1
                    break
            else:
                params[name] = orig
                step[name] *= 0.9
    return params, best, rounds, evaluations


class KlipperFit(NamedTuple):
    """Klipper's calibration of one data set: the fitted ``config`` and the ``initial``
    one (Klipper's frame, mm and degrees), the ``robot`` it describes (thesis frame), the
    parameters ``adjusted``, the final sum of squared height errors (mm^2), ``rounds``
    and ``evaluations`` of the descent."""

    config: KlipperConfig
    initial: KlipperConfig
    robot: rb.Robot
    adjusted: tuple
    error: float
    rounds: int
    evaluations: int


def klipper_calibrate(nominal: rb.Robot, data: Measurements, *, bed_z: float,
                      extended: bool = False, endstop_deg: float = -20.0,
                      mm_per_unit: float | None = None) -> KlipperFit:
    """Klipper's height-only calibration of ``data`` (every pose must measure z; x and y
    are not used), starting from ``nominal``'s Klipper configuration (see the module):
    the four parameters of DELTA_CALIBRATE, or with ``extended`` the seven of its
    extended mode, fitted by Klipper's coordinate descent."""
    if not data.measured[:, 2].all():
        k = int(np.argmax(~data.measured[:, 2]))
        raise InputError(f"{data.where(data.rows[k])}: Klipper's calibration needs a height (z) at "
                         "every pose")
    k = _mm_per_unit(nominal, mm_per_unit)
    cfg0 = klipper_config(nominal, bed_z=bed_z, endstop_deg=endstop_deg, mm_per_unit=k)
    # stable positions: the angle each arm moved since its endstop, from the commanded
    # angles through the nominal configuration (the controller's own bookkeeping)
    spos_cmd = np.empty_like(data.theta)
    for leg, j in enumerate(STEPPER_OF_LEG):
        spos_cmd[:, j] = -data.theta[:, leg]
    since = _abs_endstops(cfg0) - spos_cmd
    target = k * (bed_z - data.values[:, 2])
    adjust = EXTENDED if extended else BASIC

    def error(params):
        z = _fast_heights(params, since)
        return float(np.sum((z - target) ** 2)) if np.all(np.isfinite(z)) else math.inf

    params, best, rounds, evals = coordinate_descent(adjust, cfg0.params(), error)
    cfg = KlipperConfig.of(params)
    robot = klipper_robot(nominal, cfg, bed_z=bed_z, reference=cfg0, mm_per_unit=k)
    return KlipperFit(cfg, cfg0, robot, adjust, best, rounds, evals)
