"""The robot as built: one per-leg model of a 3-RSS Delta, 11 parameters a leg, 33 in all.

A drawing G = (a, b, R, r) (:class:`~deltalib.geometry.Geometry`) says what the robot
should be; a :class:`Robot` says what one physical robot is.  Leg i = 1, 2, 3 has, in the
thesis frame (z down from the base, ``CONVENTIONS.md``):

* the base joint A_i = (R_i cos phi_i, R_i sin phi_i, h_i): radius ``R``, absolute angle
  ``phi`` (nominal 0, 120, 240 degrees) and height ``h`` (nominal 0);
* the actuator axis: nominally horizontal and tangent to the base circle at phi_i, it
  turns with phi_i; then turned by ``tilt_vertical`` about the vertical z and tilted by
  ``tilt_radial`` about the (turned) radial direction, both right-handed and nominally 0.
  The arm moves in the plane through A_i normal to the axis, spanned by the radial unit
  vector u_i = (cos(phi_i + tv_i), sin(phi_i + tv_i), 0) and
  w_i = cos(tr_i) z - sin(tr_i) f_i, with f_i = z x u_i the turned tangent; the axis itself
  is cos(tr_i) f_i + sin(tr_i) z;
* the upper arm, of length ``a``, at the true angle theta_i + ``theta0``_i when the
  controller commands theta_i (``theta0``: the actuator's zero offset, the encoder's or
  the endstop's error; the thesis's eps bounds it): the elbow is
  B_i = A_i + a_i (cos(theta_i + theta0_i) u_i + sin(theta_i + theta0_i) w_i);
* the lower arm, an ideal parallelogram whose rods have length ``b``;
* the platform joint C_i = P + (r_i cos psi_i, r_i sin psi_i, hp_i): radius ``r``, absolute
  angle ``psi`` (nominal = phi_i's nominal) and height ``hp`` (nominal 0).

The loop of leg i closes when |C_i - B_i| = b_i.  The nominal robot of a drawing
(:meth:`Robot.nominal`) has every deviation zero; every function here then gives the
drawing's answer of :mod:`deltalib.kinematics` to rounding (the tests hold them to 1e-12).

**What positions can and cannot see.**  Leg i constrains P to the sphere of radius b_i
about S_i = B_i - c_i, with c_i = C_i - P the platform joint's offset: the base joint and
the platform joint act on the pose only through their difference A_i - c_i.  Of a leg's
11 parameters, 3 combinations therefore never change a pose (moving A_i and c_i by the
same vector: R_i and r_i together along the radial direction, h_i and hp_i together, and
phi_i with psi_i and tilt_vertical_i so that A_i - c_i and the axis stay put), and 8 do:
the Jacobian of the pose with respect to all 33 parameters has rank 24
(:func:`pose_sensitivity`; a test computes it on random robots and poses).  Firmware
encodes the same fact: Klipper's ``shoulder_radius`` is R - r.

**Functions.**  :func:`ik` (closed form, each leg on its own, the branch rule of
:func:`deltalib.kinematics.ik` applied to the arm's true angle), :func:`fk` (three spheres
of unequal radii, the platform below the base, or the intersection nearer a reference
point), :func:`jacobian` and :func:`singularity_measures` (as in chapter 1, with leg i's
own a_i), :func:`pose_status` (the per-point checks, as the kernels compute them) and
:func:`pose_sensitivity` (dP/dq).  Each is the numpy reference; the compiled kernels of
:mod:`deltalib.kernels.robot` compute the same per point and the tests hold them together.
Lengths are in the robot's unit, angles in radians (degrees in files and on the command
line: the keys ending in ``_deg``).

A built robot computes in the unit of its lengths (no scaling as
:mod:`deltalib.geometry` does for drawings): its largest length must be between 2^-64 and
2^64 of that unit (about 5e-20 to 2e19), enough for any robot stated in mm, cm or m.

**The models take a robot.**  The workspace, stiffness, accuracy and usable-workspace
models (:mod:`deltalib.workspace`, :mod:`deltalib.stiffness`, :mod:`deltalib.accuracy`,
:mod:`deltalib.usable`), the Level 2 error models and :func:`deltalib.design.level2` take a
Robot wherever they take a Geometry: a nominal robot goes down its drawing's path
(:func:`drawing_of`; the same numbers to the last bit), a built one through this model
(:func:`as_built`): :func:`torus`, :func:`pose_status`, :func:`jacobian_factors` and
:func:`fk` with the commanded point as the reference, and on the compiled path the robot
kinds of :mod:`deltalib.kernels.robot` on :func:`leg_table`.

**Layout.**  The numpy functions compute in rows: a per-leg quantity is an array (3 legs,
m points), a point or a centre three component rows, so that every operation runs over
contiguous numbers (a built robot's ik and fk cost about what the drawing's do); the leg
coordinates follow the kernels' order of operations, so that both backends compute the
same discriminant and decide alike which points a leg reaches.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import NamedTuple

import numpy as np

from . import backend as _backend
from .errors import GeometryError, InputError, RangeError, raise_first
from .geometry import LENGTH_RANGE, LENGTH_RATIO, PHI, Geometry, as_angles, as_points
from .kernels.status import (COLLINEAR, COLLINEAR_TOL, NO_ASSEMBLY, REACH_TOL, SINGULAR_I,
                             SINGULAR_II, SINGULAR_TOL, UNREACHABLE_1)

__all__ = [
    "Robot", "PARAMETERS", "ANGLES", "LENGTHS", "KEYS", "NAMES", "N_LEG", "N_PARAMETERS",
    "UNITS", "FRAMES", "LegFrames", "RobotError", "as_robot", "nominal_geometry",
    "ik", "fk", "jacobian", "singularity_measures", "pose_status", "pose_sensitivity",
    "leg_coordinates", "three_spheres", "leg_table", "MAX_TILT_DEG", "MAX_THETA0_DEG",
    "AUTO_MIN_POINTS", "IKSolution", "JacobianFactors", "as_built", "drawing_of", "torus",
    "jacobian_factors",
]

#: The 11 parameters of a leg, in the order of :meth:`Robot.vector` (radians for angles).
PARAMETERS = ("R", "phi", "h", "tilt_radial", "tilt_vertical", "a", "theta0", "b", "r", "psi", "hp")
#: Angles among them (radians inside the library, degrees in files: ``<name>_deg``).
ANGLES = ("phi", "tilt_radial", "tilt_vertical", "theta0", "psi")
#: Lengths among them (the robot's unit).
LENGTHS = ("R", "h", "a", "b", "r", "hp")
#: Lengths that must be positive.
POSITIVE = ("R", "a", "b", "r")
#: The key of each parameter in robot files, JSON and tables (angles in degrees).
KEYS = {p: (f"{p}_deg" if p in ANGLES else p) for p in PARAMETERS}
N_LEG = len(PARAMETERS)
N_PARAMETERS = 3 * N_LEG
#: Names of the 33 entries of :meth:`Robot.vector`: parameter-major, ``R_1, R_2, R_3,
#: phi_1, ...`` (entry 3 k + i is parameter k of leg i + 1).
NAMES = tuple(f"{p}_{i}" for p in PARAMETERS for i in (1, 2, 3))
#: Units a robot may state.
UNITS = ("mm", "cm", "m")
#: Frames a robot may be stated in (what its user types and reads; the model is always in
#: the thesis frame).
FRAMES = ("thesis", "klipper", "smoothieware", "trossen")
#: Largest accepted actuator-axis tilt and actuator zero offset, degrees: the tilts are
#: small rotations of an axis mounted horizontal, the offset an error of its zero.
MAX_TILT_DEG = 45.0
MAX_THETA0_DEG = 90.0
#: Largest robot (binary exponent of its size) computed in its unit as it is.
_SAFE_EXP = 64
#: Points per call from which ``backend="auto"`` takes the compiled kernels for ik, fk
#: and the Jacobian (below it numpy is as fast and needs no compilation).
AUTO_MIN_POINTS = 100_000


class RobotError(GeometryError):
    """A robot's parameters are invalid (not numbers, a non-positive length, a leg that
    cannot assemble); the message names the parameter, the leg and the value."""


class LegFrames(NamedTuple):
    """What the kinematics needs of each leg, rows per leg (thesis frame, robot's unit).

    ``A`` (3, 3) the base joints; ``u``, ``f``, ``w`` (3, 3) the arm's radial direction,
    the turned tangent and the arm plane's second direction (u, w span the plane of the
    arm: B = A + a (cos t u + sin t w)); ``axis`` (3, 3) the actuator axes; ``c`` (3, 3)
    the platform joints' offsets C_i - P; ``a``, ``b``, ``theta0`` (3,)."""

    A: np.ndarray
    u: np.ndarray
    f: np.ndarray
    w: np.ndarray
    axis: np.ndarray
    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    theta0: np.ndarray


def cos_sin(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of angles (radians), exact at the multiples of 30 degrees.

    A nominal robot's legs at 120 and 240 degrees then have the exact cos -1/2 and
    sin +-sqrt(3)/2 of :data:`deltalib.geometry.E`, so that the 120-degree symmetry holds
    to the last bit as it does for a drawing (numpy's cos(2 pi / 3) is -0.4999999999999998).
    An angle counts as a multiple of 30 degrees within 4 units in the last place."""
    angle = np.asarray(angle, float)
    c, s = np.cos(angle), np.sin(angle)
    k = np.rint(angle / (math.pi / 6.0))
    near = np.abs(angle - k * (math.pi / 6.0)) <= 4.0 * np.spacing(np.maximum(np.abs(angle), 1.0))
    if near.any():
        m = np.mod(k, 12).astype(int)
        h = math.sqrt(3.0) / 2.0
        table_c = np.array([1.0, h, 0.5, 0.0, -0.5, -h, -1.0, -h, -0.5, 0.0, 0.5, h])
        table_s = np.roll(table_c, 3)  # sin(x) = cos(x - 90 deg)
        c = np.where(near, table_c[m], c)
        s = np.where(near, table_s[m], s)
    return c, s


def degrees(angle: float) -> float:
    """An angle in radians as degrees, with the fewest digits whose radians are the same
    double (so that 120 degrees reads 120, not 119.99999999999999, and reads back exactly);
    where no double in degrees maps back to it exactly (the conversion is not onto), the
    nearest does, within one unit in the last place."""
    exact = math.degrees(angle)
    for digits in range(1, 18):
        shown = float(f"{exact:.{digits}g}")
        if math.radians(shown) == angle:
            return shown
    best, x = exact, exact
    for _ in range(8):  # the neighbours of the 17-digit value
        x = math.nextafter(x, math.inf if math.radians(x) < angle else -math.inf)
        if abs(math.radians(x) - angle) < abs(math.radians(best) - angle):
            best = x
        if math.radians(x) == angle:
            return x
    return best


def _leg_values(name: str, value, key: str | None = None) -> np.ndarray:
    """A parameter as three per-leg floats: a number for all three legs or three numbers."""
    key = key or name
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotError(f"robot parameter {key} = {value!r:.80} is not a number or three numbers "
                         "(one per leg)") from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise RobotError(f"robot parameter {key} = {value!r:.80} must be a number or three numbers "
                         f"(one per leg), got shape {arr.shape}")
    return arr


class Robot:
    """A 3-RSS Delta as built: 11 parameters for each of its three legs (see the module).

    Parameters (keywords; each a number for all three legs or three numbers, one per leg)
    ----------
    R, a, b, r : lengths, the robot's unit, positive (required)
    phi : base joints' angles, radians (default 0, 120, 240 degrees)
    h : base joints' z coordinates (thesis frame, z down), length (default 0)
    tilt_radial, tilt_vertical : actuator axes' tilts about the radial direction and
        about the vertical, radians (default 0; at most 45 degrees)
    theta0 : actuator zero offsets, radians: true arm angle = commanded + theta0
        (default 0; below 90 degrees)
    psi : platform joints' angles, radians (default: phi's nominal 0, 120, 240 degrees)
    hp : platform joints' z offsets, length (default 0)
    unit : "mm", "cm", "m" or None (unstated: the caller's unit)
    frame : "thesis" (default), "klipper", "smoothieware" or "trossen": the frame its user
        types and reads (:mod:`deltalib.frames`; the command line converts, the model
        itself is always in the thesis frame)

    A robot is immutable.  Bad values raise :class:`RobotError` naming the parameter, the
    leg and the value; so does a robot whose legs cannot assemble at theta = 0.

    Examples
    --------
    >>> from deltalib import Geometry
    >>> g = Geometry(a=30, b=70, R=20, r=10)
    >>> Robot.nominal(g).home.round(8)
    array([ 0.        ,  0.        , 57.44562647])
    >>> built = Robot(a=30, b=[70.02, 69.99, 70.0], R=20, r=10, theta0=[1e-3, 0, 0])
    >>> built.is_nominal
    False
    """

    def __init__(self, *, R, a, b, r, phi=None, h=0.0, tilt_radial=0.0, tilt_vertical=0.0,
                 theta0=0.0, psi=None, hp=0.0, unit: str | None = None, frame: str = "thesis",
                 _keys: dict | None = None, _drawing: Geometry | None = None) -> None:
        given = {"R": R, "phi": PHI if phi is None else phi, "h": h, "tilt_radial": tilt_radial,
                 "tilt_vertical": tilt_vertical, "a": a, "theta0": theta0, "b": b, "r": r,
                 "psi": PHI if psi is None else psi, "hp": hp}
        keys = _keys or {p: p for p in PARAMETERS}
        values = {}
        for name in PARAMETERS:
            arr = _leg_values(name, given[name], keys[name])
            values[name] = arr
        if _drawing is None:
            _validate(values, keys)
        if unit is not None and unit not in UNITS:
            raise RobotError(f"robot unit = {unit!r}: choose one of {', '.join(UNITS)}")
        if frame not in FRAMES:
            raise RobotError(f"robot frame = {frame!r}: choose one of {', '.join(FRAMES)}")
        for name, arr in values.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "unit", unit)
        object.__setattr__(self, "frame", frame)
        if _drawing is None:
            _check_assembly(self, keys)
        else:  # a nominal robot: its drawing was checked (and may be of any size: it scales)
            self.__dict__["drawing"] = _drawing

    def __setattr__(self, name, value):
        raise AttributeError(f"a Robot is immutable: use replace({name}=...) for a changed copy")

    # ------------------------------------------------------------------ construction
    @classmethod
    def nominal(cls, geometry: Geometry, *, unit: str | None = None, frame: str = "thesis") -> "Robot":
        """The nominal robot of a drawing: every leg as drawn, every deviation zero."""
        if not isinstance(geometry, Geometry):
            raise RobotError(f"Robot.nominal needs a Geometry, got {type(geometry).__name__}")
        return cls(R=geometry.R, a=geometry.a, b=geometry.b, r=geometry.r, unit=unit, frame=frame,
                   _drawing=geometry)

    @classmethod
    def from_vector(cls, q, *, unit: str | None = None, frame: str = "thesis") -> "Robot":
        """The robot of the 33 parameters ``q`` in the order of :data:`NAMES`."""
        q = np.asarray(q, float)
        if q.shape != (N_PARAMETERS,):
            raise InputError(f"a robot's parameter vector must have shape ({N_PARAMETERS},), got {q.shape}")
        return cls(**{p: q[3 * k: 3 * k + 3] for k, p in enumerate(PARAMETERS)}, unit=unit, frame=frame)

    def replace(self, **changes) -> "Robot":
        """A copy with some parameters (radians for angles), ``unit`` or ``frame`` changed."""
        kw = {p: self._values[p] for p in PARAMETERS}
        kw.update(unit=self.unit, frame=self.frame)
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise RobotError(f"unknown robot parameter {unknown[0]!r} (known: {', '.join(PARAMETERS)})")
        kw.update(changes)
        return Robot(**kw)

    def deviated(self, dq) -> "Robot":
        """The robot whose parameters are these plus ``dq`` (33,), in the order of :data:`NAMES`."""
        dq = np.asarray(dq, float)
        if dq.shape != (N_PARAMETERS,):
            raise InputError(f"a deviation vector must have shape ({N_PARAMETERS},), got {dq.shape}")
        return Robot.from_vector(self.vector() + dq, unit=self.unit, frame=self.frame)

    # ------------------------------------------------------------------ parameters
    def vector(self) -> np.ndarray:
        """The 33 parameters in the order of :data:`NAMES` (radians for angles)."""
        return np.concatenate([self._values[p] for p in PARAMETERS])

    def legs_table(self) -> list[dict]:
        """The three legs as dicts keyed as in robot files (:data:`KEYS`: angles in degrees)."""
        out = []
        for i in range(3):
            leg = {}
            for p in PARAMETERS:
                v = float(self._values[p][i])
                leg[KEYS[p]] = degrees(v) if p in ANGLES else v
            out.append(leg)
        return out

    def as_dict(self) -> dict:
        """``{"unit", "frame", "legs": [{R, phi_deg, ...} x 3], "home": [x, y, z]}`` (JSON)."""
        return {"unit": self.unit, "frame": self.frame, "legs": self.legs_table(),
                "home": [float(v) for v in self.home]}

    @cached_property
    def drawing(self) -> Geometry:
        """The drawing nearest the robot: a Geometry of the legs' mean a, b, R, r."""
        return Geometry(**{p: float(np.mean(self._values[p])) for p in POSITIVE})

    @cached_property
    def is_nominal(self) -> bool:
        """Whether this is the nominal robot of :attr:`drawing` (every deviation exactly zero)."""
        nominal = {"phi": PHI, "psi": PHI, "h": 0.0, "hp": 0.0, "tilt_radial": 0.0,
                   "tilt_vertical": 0.0, "theta0": 0.0}
        for p, v in nominal.items():
            if not np.array_equal(self._values[p], np.broadcast_to(v, (3,))):
                return False
        return all(np.all(self._values[p] == self._values[p][0]) for p in POSITIVE)

    @cached_property
    def size_exp(self) -> int:
        """Binary exponent of the robot's size (its largest length)."""
        return math.frexp(max(float(np.max(np.abs(self._values[p]))) for p in LENGTHS))[1]

    @property
    def unit_exp(self) -> int:
        """Binary exponent of the unit the robot computes in, as a drawing's
        (:attr:`deltalib.geometry.Geometry.unit_exp`): a nominal robot's is its drawing's,
        a built robot's always 0 (its lengths as they are; :func:`_validate` refuses a size
        beyond 2^-64 .. 2^64), so that the models' error reports read it alike."""
        return self.drawing.unit_exp if self.is_nominal else 0

    @cached_property
    def reach(self) -> float:
        """The legs' largest a_i + b_i, length: the scale of the workspace (the drawing's
        a + b)."""
        return float(np.max(self._values["a"] + self._values["b"]))

    @cached_property
    def _arm_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(D = A - c, a u, a w), each (3 legs, 3): S_i = D_i + cos t a_i u_i + sin t a_i w_i."""
        L = self.legs
        out = (np.ascontiguousarray(L.A - L.c), L.a[:, None] * L.u, L.a[:, None] * L.w)
        for arr in out:
            arr.setflags(write=False)
        return out

    @cached_property
    def legs(self) -> LegFrames:
        """The legs' joints and frames (:class:`LegFrames`)."""
        v = self._values
        cp, sp = cos_sin(v["phi"])
        cu, su = cos_sin(v["phi"] + v["tilt_vertical"]) if np.any(v["tilt_vertical"]) else (cp, sp)
        ct, st = cos_sin(v["tilt_radial"])
        zero = np.zeros(3)
        A = np.stack([v["R"] * cp, v["R"] * sp, v["h"]], axis=1)
        u = np.stack([cu, su, zero], axis=1)
        f = np.stack([-su, cu, zero], axis=1)
        z = np.array([0.0, 0.0, 1.0])
        w = ct[:, None] * z - st[:, None] * f
        axis = ct[:, None] * f + st[:, None] * z
        cq, sq = cos_sin(v["psi"])
        c = np.stack([v["r"] * cq, v["r"] * sq, v["hp"]], axis=1)
        frames = LegFrames(A, u, f, w, axis, c, v["a"], v["b"], v["theta0"])
        for arr in frames:
            arr.setflags(write=False)
        return frames

    @cached_property
    def home(self) -> np.ndarray:
        """End-effector position with every commanded angle zero, the robot's unit (a
        nominal robot's is its drawing's, on the axis to the last bit)."""
        P = self.drawing.home if self.is_nominal else fk(self, np.zeros(3))
        P.setflags(write=False)
        return P

    def __eq__(self, other) -> bool:
        if not isinstance(other, Robot):
            return NotImplemented
        return (self.unit == other.unit and self.frame == other.frame
                and all(np.array_equal(self._values[p], other._values[p]) for p in PARAMETERS))

    def __hash__(self) -> int:
        return hash((self.unit, self.frame, self.vector().tobytes()))

    def __repr__(self) -> str:
        def show(p):
            arr = self._values[p]
            shown = [degrees(x) for x in arr] if p in ANGLES else arr
            if np.all(arr == arr[0]):
                return f"{KEYS[p]}={shown[0]:.10g}"
            return f"{KEYS[p]}=[{', '.join(f'{x:.10g}' for x in shown)}]"

        if self.is_nominal:
            inner = ", ".join(show(p) for p in POSITIVE)
            return f"Robot.nominal({inner}{f', unit={self.unit!r}' if self.unit else ''})"
        inner = ", ".join(show(p) for p in PARAMETERS)
        return f"Robot({inner}{f', unit={self.unit!r}' if self.unit else ''})"

    def __str__(self) -> str:
        """Short, for messages: the nominal robot's repr, or the built robot's drawing."""
        if self.is_nominal:
            return repr(self)
        g = self.drawing
        return f"the built robot near a={g.a:.6g}, b={g.b:.6g}, R={g.R:.6g}, r={g.r:.6g}"


def _validate(values: dict, keys: dict) -> None:
    """Each parameter finite, the lengths positive and within range, the angles small where
    they must be; errors name the key, the leg and the value."""
    for name in PARAMETERS:
        arr = values[name]
        for i, x in enumerate(arr):
            shown = math.degrees(x) if name in ANGLES and math.isfinite(x) else x
            where = f"{keys[name]} of leg {i + 1} = {shown:g}"
            if not math.isfinite(x):
                raise RobotError(f"robot parameter {where} is not finite")
            if name in POSITIVE:
                if x <= 0.0:
                    raise RobotError(f"robot parameter {where} must be positive (a length)")
                lo, hi = LENGTH_RANGE
                if not lo <= x <= hi:
                    raise RobotError(f"robot parameter {where} is outside the accepted range "
                                     f"[{lo:g}, {hi:g}] of a length")
            if name in ("tilt_radial", "tilt_vertical") and abs(x) > math.radians(MAX_TILT_DEG):
                raise RobotError(f"robot parameter {where} degrees: an axis tilt must be at most "
                                 f"{MAX_TILT_DEG:g} degrees (a small rotation of an axis mounted horizontal)")
            if name == "theta0" and abs(x) >= math.radians(MAX_THETA0_DEG):
                raise RobotError(f"robot parameter {where} degrees: a zero offset must be below "
                                 f"{MAX_THETA0_DEG:g} degrees")
    sizes = [float(np.max(np.abs(values[p]))) for p in LENGTHS]
    longest = max(sizes)
    for name in POSITIVE:
        for i, x in enumerate(values[name]):
            if x < LENGTH_RATIO * longest:
                raise RobotError(f"robot parameter {keys[name]} of leg {i + 1} = {x:g} is less than "
                                 f"{LENGTH_RATIO:g} times the longest length ({longest:g})")
    e = math.frexp(longest)[1]
    if abs(e) > _SAFE_EXP:
        raise RangeError(f"a built robot computes in the unit of its lengths, whose largest must be "
                         f"between {math.ldexp(1.0, -_SAFE_EXP):.2g} and {math.ldexp(1.0, _SAFE_EXP):.2g}: "
                         f"it is {longest:g}; state the robot in another unit")


def _check_assembly(robot: Robot, keys: dict) -> None:
    """Refuse a robot whose legs cannot close at theta = 0 (the spheres do not meet)."""
    S, radii = _centres(robot.legs, np.zeros(3))
    P, ok, short = three_spheres(S, radii, None, shortfall=True)
    if bool(ok):
        return
    v = robot._values
    # name the rods, the parameter that closes the loop of each leg
    shown = ", ".join(f"{x:g}" for x in v["b"])
    raise RobotError(f"robot cannot assemble at theta = 0: the legs' spheres (rods {keys['b']} = "
                     f"[{shown}]) do not meet; they are {float(short):.6g} too short")


# ---------------------------------------------------------------------- results
# (shared with deltalib.kinematics, the drawing's kinematics, which imports them from here)
class IKSolution(NamedTuple):
    """Joint angles of the three legs, radians, each of shape (..., 3).

    ``theta1`` are the actuated angles theta_1i.  ``theta2`` and ``theta3`` are the passive
    angles of eqs. 2.2-2.4 and 2.10-2.11: theta_3i = arccos(v_i / b) in (0, pi) is the angle
    between the joint axis f_i and B_iC_i, and theta_2i is the angle, measured from the
    outward axis x_i in the x_i z_i plane, of the projection of B_iC_i on that plane (the
    absolute angle that eqs. 2.10-2.11 compute; the thesis's text and its Appendix measure
    it from A_iB_i instead, i.e. theta_2i - theta_1i here).
    """

    theta1: np.ndarray
    theta2: np.ndarray
    theta3: np.ndarray


class JacobianFactors(NamedTuple):
    """The two factors of the velocity equation Jp v = J_theta theta_dot (eq. 2.36).

    ``Jp`` (..., 3, 3) has the unit vectors of B_iC_i as rows (eqs. 2.32-2.33, 2.37);
    ``Jtheta`` (..., 3, 3) is diagonal with entries a sin(theta_2i - theta_1i) sin(theta_3i)
    (eq. 2.38); ``J`` = Jp^-1 J_theta maps actuated rates to the platform velocity,
    v = J theta_dot.
    """

    J: np.ndarray
    Jp: np.ndarray
    Jtheta: np.ndarray


def _jacobian_from(n, dtheta, det):
    """J = Jp^-1 J_theta from the rows n_i of Jp, the diagonal of J_theta and det Jp.

    Jp^-1 has the columns (n_2 x n_3, n_3 x n_1, n_1 x n_2) / det Jp, so no matrix is
    inverted; shape (..., 3, 3)."""
    adj = np.stack([np.cross(n[..., 1, :], n[..., 2, :]), np.cross(n[..., 2, :], n[..., 0, :]),
                    np.cross(n[..., 0, :], n[..., 1, :])], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return adj * (dtheta[..., None, :] / det[..., None, None])



# ---------------------------------------------------------------------- model dispatch
def as_robot(model) -> Robot:
    """A :class:`Robot` for a robot or a drawing (its nominal robot)."""
    if isinstance(model, Robot):
        return model
    if isinstance(model, Geometry):
        return Robot.nominal(model)
    raise RobotError(f"expected a Robot or a Geometry, got {type(model).__name__}")


def as_built(model) -> "Robot | None":
    """``model`` when it is a built robot, which the robot model computes; None for a
    drawing or a nominal robot, which the drawing's models compute (to the last bit)."""
    return model if isinstance(model, Robot) and not model.is_nominal else None


def drawing_of(model):
    """What the drawing's models take for ``model``: a nominal robot's drawing, else
    ``model`` itself (a Geometry, or a built robot for :func:`as_built` to route)."""
    return model.drawing if isinstance(model, Robot) and model.is_nominal else model


def nominal_geometry(model) -> Geometry | None:
    """The drawing whose models compute for ``model``: a Geometry itself, a nominal robot's
    drawing, or None for a built robot (which the robot model computes)."""
    if isinstance(model, Geometry):
        return model
    if isinstance(model, Robot):
        return model.drawing if model.is_nominal else None
    raise RobotError(f"expected a Robot or a Geometry, got {type(model).__name__}")


# ---------------------------------------------------------------------- raw arithmetic
# The numpy reference computes in rows: a quantity per leg is an array (3 legs, m points)
# whose rows are contiguous, and a point or a centre is three such component rows, so that
# every operation runs over m contiguous numbers (the (m, 3 legs, 3 coordinates) layout
# the functions take and return would make numpy loop over runs of three).
def _rows(X) -> np.ndarray:
    """(..., 3) values as a C-contiguous (3, m) array, m the number of triples."""
    return np.ascontiguousarray(np.asarray(X, float).reshape(-1, 3).T)


def _coordinate_rows(robot: Robot, P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`leg_coordinates` as rows (3 legs, m) at validated points P (..., 3): with
    d = P - (A_i - c_i), the components d.u_i, d.axis_i, d.w_i, in the order of operations
    of the kernels' :func:`deltalib.kernels.robot.leg_ik`, so that both backends compute the
    same discriminant and decide reachability alike."""
    L = robot.legs
    D = robot._arm_terms[0]
    x, y, z = _rows(P)
    X = np.empty((9, x.shape[0]))
    dx, dy, dz = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    tmp = np.empty_like(x)
    for i in range(3):
        np.subtract(x, D[i, 0], out=dx)
        np.subtract(y, D[i, 1], out=dy)
        np.subtract(z, D[i, 2], out=dz)
        for j, V in enumerate((L.u, L.axis, L.w)):
            out = X[3 * j + i]
            np.multiply(dx, V[i, 0], out=out)
            out += np.multiply(dy, V[i, 1], out=tmp)
            out += np.multiply(dz, V[i, 2], out=tmp)
    return X[0:3], X[3:6], X[6:9]


def leg_coordinates(robot: Robot, P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinates of C_i - A_i along u_i, the axis and w_i: three arrays (..., 3 legs).

    With d = C_i - A_i, the closure |d - a (cos t u + sin t w)| = b_i reads
    E cos t + F sin t = G with E = 2 a (d.u), F = 2 a (d.w), G = |d|^2 + a^2 - b^2: the
    half-angle quadratic of eq. 2.9 in these coordinates."""
    P = np.asarray(P, float)
    return tuple(x.T.reshape(P.shape) for x in _coordinate_rows(robot, P))


def _roots(a, b, u, v, w):
    """The root t = tan(t/2) with the smaller |t| of E cos t + F sin t = G (per leg, a and b
    per leg), its discriminant D and whether the leg reaches; as kinematics._ik_roots."""
    G = u * u + v * v + w * w + (a * a - b * b)
    Ec = 2.0 * a * u
    Fc = 2.0 * a * w
    D = Ec * Ec + Fc * Fc - G * G
    scale = Ec * Ec + Fc * Fc
    sqrtD = np.sqrt(np.maximum(D, 0.0))
    q = Fc + np.where(Fc >= 0.0, sqrtD, -sqrtD)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_a = q / (G + Ec)
        t_b = (G - Ec) / q
        t_double = Fc / (G + Ec)
    t_a = np.where(np.isnan(t_a), np.inf, t_a)
    t_b = np.where(q == 0.0, t_double, t_b)
    t = np.where(np.abs(t_a) < np.abs(t_b), t_a, t_b)
    reachable = D >= -REACH_TOL * np.maximum(scale, 1e-300)
    return t, D, reachable & np.isfinite(t)


def torus(robot: Robot, points) -> np.ndarray:
    """The torus functions h_i of the legs at validated points (..., 3), shape (..., 3 legs),
    length^4: h_i = G^2 - E^2 - F^2 in the closure E cos t + F sin t = G of leg i
    (:func:`leg_coordinates`), minus the discriminant of its inverse kinematics, as eq. 2.39
    for a drawing: h_i <= 0 where leg i reaches P."""
    P = np.asarray(points, float)
    L = robot.legs
    u, v, w = _coordinate_rows(robot, P)
    a, b = L.a[:, None], L.b[:, None]
    G = u * u + v * v + w * w + (a * a - b * b)
    Ec = 2.0 * a * u
    Fc = 2.0 * a * w
    return (G * G - (Ec * Ec + Fc * Fc)).T.reshape(P.shape)


def _centres(L: LegFrames, theta):
    """Sphere centres S_i = B_i - c_i (..., 3, 3) and radii b_i (3,) at commanded angles
    theta (..., 3) (the true arm angle is theta + theta0)."""
    cs, sn = np.cos(theta + L.theta0), np.sin(theta + L.theta0)
    S = (L.A - L.c) + L.a[:, None] * (cs[..., :, None] * L.u + sn[..., :, None] * L.w)
    return S, L.b


def _centre_rows(robot: Robot, theta) -> list:
    """The sphere centres of :func:`_centres` as nine component rows [x_1, y_1, z_1, x_2,
    ..., z_3], each (m,) for the m angle triples of theta (..., 3)."""
    # a new array: _rows returns the caller's own memory when theta is Fortran-ordered
    # (a column selection such as theta[:, [2, 0, 1]]), which an in-place add would change
    t = _rows(theta) + robot.legs.theta0[:, None]
    cs, sn = np.cos(t), np.sin(t)
    D, au, aw = robot._arm_terms
    return [D[i, k] + au[i, k] * cs[i] + aw[i, k] * sn[i] for i in range(3) for k in range(3)]


def _meet(C, radii, reference=None, *, shortfall: bool = False):
    """:func:`three_spheres` on component rows: C the nine rows of the centres (each (m,)),
    radii (3,) or (3, m), reference None or its three rows.  Returns ``(P, ok, collinear,
    short)``: P as three rows (NaN where not ok), and ``short`` None unless asked for."""
    x0, y0, z0, x1, y1, z1, x2, y2, z2 = C
    n2x, n2y, n2z = x1 - x0, y1 - y0, z1 - z0
    n3x, n3y, n3z = x2 - x0, y2 - y0, z2 - z0
    dx = n2y * n3z - n2z * n3y
    dy = n2z * n3x - n2x * n3z
    dz = n2x * n3y - n2y * n3x
    dd = dx * dx + dy * dy + dz * dz
    r1 = radii[0] ** 2
    c2 = 0.5 * ((n2x * n2x + n2y * n2y + n2z * n2z) + r1 - radii[1] ** 2)
    c3 = 0.5 * ((n3x * n3x + n3y * n3y + n3z * n3z) + r1 - radii[2] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        qx = (c2 * (n3y * dz - n3z * dy) + c3 * (dy * n2z - dz * n2y)) / dd
        qy = (c2 * (n3z * dx - n3x * dz) + c3 * (dz * n2x - dx * n2z)) / dd
        qz = (c2 * (n3x * dy - n3y * dx) + c3 * (dx * n2y - dy * n2x)) / dd
        h2 = (r1 - (qx * qx + qy * qy + qz * qz)) / dd
    big = np.abs(x0)
    for c in (y0, z0, x1, y1, z1, x2, y2, z2):
        np.maximum(big, np.abs(c), out=big)
    big *= big
    scale = big * big + 1e-300
    collinear = ~(dd > COLLINEAR_TOL * scale)
    ok = ~collinear & (h2 >= 0.0)
    if reference is None:
        up = dz >= 0.0
    else:
        rx, ry, rz = reference
        up = ((rx - x0) - qx) * dx + ((ry - y0) - qy) * dy + ((rz - z0) - qz) * dz >= 0.0
    with np.errstate(invalid="ignore"):
        step = np.sqrt(np.maximum(h2, 0.0))
    step = np.where(up, step, -step)
    P = [(x0 + qx) + step * dx, (y0 + qy) + step * dy, (z0 + qz) + step * dz]
    if not ok.all():
        P = [np.where(ok, c, np.nan) for c in P]
    short = None
    if shortfall:
        with np.errstate(invalid="ignore"):
            short = np.where(ok | collinear, 0.0, np.sqrt(np.maximum(-h2 * dd, 0.0)))
    return P, ok, collinear, short


def three_spheres(S, radii, reference=None, *, shortfall: bool = False):
    """The point on the three spheres |P - S_i| = radii_i (unequal radii).

    Of the two mirror-image intersections, the one with the larger z (the platform below
    the base: ``reference`` None) or the one on the side of the plane of the centres where
    ``reference`` (..., 3) lies.  Returns ``(P, ok)`` with P (..., 3); ok is False where the
    spheres do not meet or their centres are collinear (P is then NaN).  With
    ``shortfall`` also the length by which the spheres miss (0 where they meet).

    The line of the two radical planes passes through the point Q of the plane of the
    centres equidistant in power from the three spheres; with n_2 = S_2 - S_1,
    n_3 = S_3 - S_1, d = n_2 x n_3 and c_k = (|n_k|^2 + r_1^2 - r_k^2) / 2,
    Q - S_1 = (c_2 (n_3 x d) + c_3 (d x n_2)) / |d|^2, and P = Q +/- d sqrt(h2) with
    h2 = (r_1^2 - |Q - S_1|^2) / |d|^2."""
    S = np.asarray(S, float)
    radii = np.asarray(radii, float)
    lead = np.broadcast_shapes(S.shape[:-2], radii.shape[:-1])
    if reference is not None:
        lead = np.broadcast_shapes(lead, np.shape(reference)[:-1])
    S = np.broadcast_to(S, lead + (3, 3)).reshape(-1, 9)
    C = [np.ascontiguousarray(S[:, j]) for j in range(9)]
    radii = _rows(np.broadcast_to(radii, lead + (3,))) if radii.ndim > 1 else radii
    ref = None if reference is None else _rows(np.broadcast_to(reference, lead + (3,)))
    P, ok, _, short = _meet(C, radii, ref, shortfall=shortfall)
    P = np.stack(P, axis=-1).reshape(lead + (3,))
    ok = ok.reshape(lead)
    if not shortfall:
        return P, ok
    return P, ok, short.reshape(lead)


def _factors(L: LegFrames, P, theta):
    """Unit vectors n_i of B_iC_i (..., 3, 3) and J_theta,ii = n_i . dB_i/dtheta_i (..., 3)
    at points P (..., 3) and commanded angles theta (..., 3)."""
    cs, sn = np.cos(theta + L.theta0), np.sin(theta + L.theta0)
    arm = cs[..., :, None] * L.u + sn[..., :, None] * L.w              # (B_i - A_i) / a_i
    tangent = -sn[..., :, None] * L.u + cs[..., :, None] * L.w         # d arm / d theta
    n = (P[..., None, :] + (L.c - L.A) - L.a[:, None] * arm) / L.b[:, None]
    dtheta = L.a * np.einsum("...ik,...ik->...i", n, tangent)
    return n, dtheta


def jacobian_factors(robot: Robot, points, theta=None):
    """Unit rods n_i (..., 3, 3) and J_theta,ii (..., 3, length per radian) at points
    (..., 3), as :func:`deltalib.kinematics.jacobian_factors` for a drawing; ``theta``
    (the commanded angles) is solved by :func:`ik` (raising if unreachable) when None."""
    robot = _check_robot(robot)
    P = as_points(points)
    if theta is None:
        theta = ik(robot, P, backend="numpy")
    return _factors(robot.legs, P, np.asarray(theta, float))


def _det_rows(n):
    return np.einsum("...k,...k->...", n[..., 0, :], np.cross(n[..., 1, :], n[..., 2, :]))


def _check_mode(invalid: str) -> None:
    if invalid not in ("raise", "nan"):
        raise InputError(f"invalid={invalid!r}: choose 'raise' or 'nan'")


def _check_robot(robot) -> Robot:
    if not isinstance(robot, Robot):
        raise RobotError(f"expected a Robot, got {type(robot).__name__} (deltalib.robot.as_robot "
                         "makes one of a Geometry)")
    return robot


def leg_table(robot: Robot) -> np.ndarray:
    """The robot as the kernels take it (:mod:`deltalib.kernels.robot`): (3 legs, 16) rows
    D = A - c, u, axis, w, a, b, cos theta0, sin theta0."""
    L = robot.legs
    c0, s0 = cos_sin(L.theta0)
    return np.ascontiguousarray(np.concatenate(
        [L.A - L.c, L.u, L.axis, L.w, L.a[:, None], L.b[:, None], c0[:, None], s0[:, None]], axis=1))


def _kernels(backend: str, n: int):
    """The robot kernels when ``backend`` asks for them (``"auto"``: from
    :data:`AUTO_MIN_POINTS` points), else None for the numpy path."""
    chosen = _backend.select(backend)
    if chosen == "numpy" or (backend == "auto" and n < AUTO_MIN_POINTS):
        return None
    return _backend.kernels("robot")


# ---------------------------------------------------------------------- the model
def _ik_raw(robot: Robot, P):
    """theta (..., 3), D (..., 3) and ok (..., 3) per leg at validated points P."""
    L = robot.legs
    P = np.asarray(P, float)
    u, v, w = _coordinate_rows(robot, P)
    t, D, ok = _roots(L.a[:, None], L.b[:, None], u, v, w)
    theta = np.arctan(t)
    theta *= 2.0
    theta -= L.theta0[:, None]
    shape = P.shape
    return (np.ascontiguousarray(theta.T).reshape(shape), D.T.reshape(shape),
            ok.T.reshape(shape))


def _reach_status(ok, D):
    leg = np.argmax(~ok, axis=-1)
    status = np.where(ok.all(axis=-1), 0, UNREACHABLE_1 + leg).astype(np.int8)
    measure = -np.take_along_axis(D, leg[..., None], axis=-1)[..., 0]
    return status, measure


def ik(robot: Robot, points, *, passive: bool = False, invalid: str = "raise",
       backend: str = "auto"):
    """Commanded angles for end-effector positions P (..., 3): closed form, leg by leg.

    Each leg solves E cos t + F sin t = G (:func:`leg_coordinates`) for the arm's true
    angle t, taking of the two roots the one with the smaller |t| (the branch rule of
    :func:`deltalib.kinematics.ik`, applied to the physical posture); the commanded angle
    is t - theta0_i.  ``invalid="raise"``: an unreachable point raises
    :class:`~deltalib.errors.UnreachableError` naming the point, its index and the leg;
    ``"nan"``: returns ``(theta, valid)``.  With ``passive`` also the passive angles as
    :class:`deltalib.kinematics.IKSolution` (theta3 = arccos of the rod's component along
    the actuator axis over b_i; theta2 the angle of its projection on the arm's plane,
    from u_i towards w_i).  ``backend``: "numpy", "numba" or "auto" (the kernels from
    :data:`AUTO_MIN_POINTS` points; the passive angles always on numpy)."""
    _check_mode(invalid)
    robot = _check_robot(robot)
    P = as_points(points)
    kern = None if passive else _kernels(backend, P.size // 3)
    if kern is not None:
        flat = np.ascontiguousarray(P.reshape(-1, 3))
        theta = np.empty_like(flat)
        status = np.empty(len(flat))
        measure = np.empty(len(flat))
        kern.ik_map(flat, leg_table(robot), theta, status, measure)
        theta = theta.reshape(P.shape)
        ok = (status == 0).reshape(P.shape[:-1])
        if invalid == "raise":
            raise_first(status.astype(np.int8), P, geometry=robot, measure=measure)
            return theta
        return np.where(ok[..., None], theta, np.nan), ok
    theta, D, ok = _ik_raw(robot, P)
    if invalid == "raise" and not ok.all():
        status, measure = _reach_status(ok, D)
        raise_first(status, P, geometry=robot, measure=measure)
    result = theta
    if passive:
        L = robot.legs
        u, v, w = leg_coordinates(robot, P)
        true = theta + L.theta0
        theta3 = np.arccos(np.clip(v / L.b, -1.0, 1.0))
        theta2 = np.arctan2(w - L.a * np.sin(true), u - L.a * np.cos(true))
        result = IKSolution(theta, theta2, theta3)
    if invalid == "raise":
        return result
    valid = ok.all(axis=-1)
    mask = ~valid[..., None]
    if passive:
        result = type(result)(*(np.where(mask, np.nan, x) for x in result))
    else:
        result = np.where(mask, np.nan, result)
    return result, valid


def fk(robot: Robot, theta, *, reference=None, invalid: str = "raise", backend: str = "auto"):
    """End-effector positions for commanded angles theta (..., 3), radians.

    The three spheres |P - S_i| = b_i, S_i = B_i - c_i, meet in two mirror-image points;
    the one with the larger z (the platform below the base, the assembly mode of a
    nominal robot) is returned, or with ``reference`` (..., 3) the one on its side of the
    plane of the centres (the error models keep the mode of the commanded point).
    ``invalid="raise"``: angles for which the legs cannot close raise
    :class:`~deltalib.errors.AssemblyError`; ``"nan"``: returns ``(points, valid)``.
    ``backend``: "numpy", "numba" or "auto" (the kernels from :data:`AUTO_MIN_POINTS`
    angle triples and without ``reference``)."""
    _check_mode(invalid)
    robot = _check_robot(robot)
    th = as_angles(theta)
    kern = None if reference is not None else _kernels(backend, th.size // 3)
    if kern is not None:
        flat = np.ascontiguousarray(th.reshape(-1, 3))
        P = np.empty_like(flat)
        status = np.empty(len(flat))
        kern.fk_map(flat, leg_table(robot), P, status)
        ok = (status == 0).reshape(th.shape[:-1])
        P = P.reshape(th.shape)
        if invalid == "nan":
            return P, ok
        if ok.all():
            return P
        # the first bad triple, named with the shortfall that numpy computes for it
        first = int(np.argmax(status != 0))
        S, radii = _centres(robot.legs, flat[first])
        measure = np.zeros(len(flat))
        measure[first] = float(three_spheres(S, radii, None, shortfall=True)[2])
        raise_first(status.astype(np.int8), th, geometry=robot, measure=measure, name="theta",
                    subject="theta")
    lead = th.shape[:-1]
    ref = None
    if reference is not None:
        ref = _rows(np.broadcast_to(np.asarray(reference, float), lead + (3,)))
    P, ok, collinear, _ = _meet(_centre_rows(robot, th), robot.legs.b, ref)
    P = np.stack(P, axis=-1).reshape(th.shape)
    ok = ok.reshape(lead)
    if invalid == "raise" and not ok.all():
        S, radii = _centres(robot.legs, th)
        short = three_spheres(S, radii, reference, shortfall=True)[2]
        status = np.where(collinear.reshape(lead), COLLINEAR, np.where(ok, 0, NO_ASSEMBLY))
        raise_first(status, th, geometry=robot, measure=short, name="theta", subject="theta")
    if invalid == "raise":
        return P
    return P, ok


def pose_status(robot: Robot, P, theta=None):
    """Factors, status and measure at validated points P (..., 3): the numpy reference of
    the robot kernels' pose, as :func:`deltalib.kinematics._pose_status` for a drawing.

    Returns ``(theta, n, dtheta, det, status, measure)``: the commanded angles (..., 3),
    n (..., 3, 3), dtheta (..., 3), det Jp (...,), evaluated at the robot's home where P is
    unreachable; status UNREACHABLE_i (measure h_i = -D), SINGULAR_I (measure
    min_i |J_theta,ii| / a_i), SINGULAR_II (measure |det Jp|) or OK (measure |det Jp|)."""
    P = np.asarray(P, float)
    th, D, ok = _ik_raw(robot, P)
    reach = ok.all(axis=-1)
    if not reach.all():
        th = np.where(reach[..., None], th, 0.0)
        P = np.where(reach[..., None], P, robot.home)
    n, dtheta = _factors(robot.legs, P, th)
    det = _det_rows(n)
    type1 = np.min(np.abs(dtheta) / robot.legs.a, axis=-1)
    type2 = np.abs(det)
    regular1, regular2 = type1 > SINGULAR_TOL, type2 > SINGULAR_TOL
    status = np.where(regular1, np.where(regular2, 0, SINGULAR_II), SINGULAR_I).astype(np.int8)
    measure = np.where(regular1, type2, type1)
    if not reach.all():
        rs, rm = _reach_status(ok, D)
        status = np.where(reach, status, rs)
        measure = np.where(reach, measure, rm)
    return th, n, dtheta, det, status, measure


def _checked(robot: Robot, points, invalid: str, name: str = "points", backend: str = "numpy"):
    _check_mode(invalid)
    robot = _check_robot(robot)
    P = as_points(points, name)
    kern = _kernels(backend, P.size // 3)
    if kern is not None:
        th, n, dtheta, det, status, measure = _pose_kernel(kern, robot, P)
    else:
        th, n, dtheta, det, status, measure = pose_status(robot, P)
    if invalid == "raise":
        raise_first(status, P, geometry=robot, measure=measure, name=name)
        return P, th, n, dtheta, det, np.ones(P.shape[:-1], dtype=bool)
    return P, th, n, dtheta, det, status == 0


def _pose_kernel(kern, robot: Robot, P):
    """:func:`pose_status` on the kernels (theta is not computed there: None)."""
    flat = np.ascontiguousarray(P.reshape(-1, 3))
    m = len(flat)
    n, dtheta, det = np.empty((m, 3, 3)), np.empty((m, 3)), np.empty(m)
    status, measure = np.empty(m), np.empty(m)
    kern.pose_map(flat, leg_table(robot), n, dtheta, det, status, measure)
    shape = P.shape[:-1]
    return (None, n.reshape(shape + (3, 3)), dtheta.reshape(shape + (3,)), det.reshape(shape),
            status.astype(np.int8).reshape(shape), measure.reshape(shape))


def jacobian(robot: Robot, points, *, factors: bool = False, invalid: str = "raise",
             backend: str = "auto"):
    """J with v = J theta_dot (length per radian), J = Jp^-1 J_theta, at points (..., 3).

    Jp has the unit vectors n_i of B_iC_i as rows and J_theta,ii = n_i . dB_i/dtheta_i,
    as in :func:`deltalib.kinematics.jacobian`; ``factors`` returns
    :class:`~deltalib.kinematics.JacobianFactors`.  Unreachable and singular poses raise
    (``invalid="raise"``) or are NaN with ``(result, valid)`` (``"nan"``).  ``backend``:
    "numpy", "numba" or "auto" (the kernels from :data:`AUTO_MIN_POINTS` points)."""
    _, _, n, dtheta, det, valid = _checked(robot, points, invalid, backend=backend)
    J = _jacobian_from(n, dtheta, det)
    Jtheta = dtheta[..., :, None] * np.eye(3)
    result = JacobianFactors(J, n, Jtheta) if factors else J
    if invalid == "raise":
        return result
    m = ~valid[..., None, None]
    if factors:
        result = JacobianFactors(*(np.where(m, np.nan, x) for x in result))
    else:
        result = np.where(m, np.nan, result)
    return result, valid


def singularity_measures(robot: Robot, points):
    """``(type1, type2)`` at points (..., 3), each in [0, 1]: min_i |J_theta,ii| / a_i and
    |det Jp| (unit rows), as :func:`deltalib.kinematics.singularity_measures`.  Raises
    :class:`~deltalib.errors.UnreachableError` for points outside the workspace."""
    robot = _check_robot(robot)
    P = as_points(points)
    theta = ik(robot, P)
    n, dtheta = _factors(robot.legs, P, theta)
    return np.min(np.abs(dtheta) / robot.legs.a, axis=-1), np.abs(_det_rows(n))


def _leg_derivatives(robot: Robot, theta):
    """d(S_i)/dq_i (..., 3 legs, 11 parameters, 3 coords) for the leg's own parameters in
    the order of :data:`PARAMETERS`, and dS/db = 0 (b enters as the radius)."""
    v, L = robot._values, robot.legs
    true = theta + L.theta0
    cs, sn = np.cos(true), np.sin(true)
    cp, sp = cos_sin(v["phi"])
    cq, sq = cos_sin(v["psi"])
    ct, st = cos_sin(v["tilt_radial"])
    z = np.array([0.0, 0.0, 1.0])
    zero = np.zeros(3)
    shape = np.shape(theta)[:-1] + (3, N_LEG, 3)
    dS = np.zeros(shape)
    radial = np.stack([cp, sp, zero], axis=1)
    tangent = np.stack([-sp, cp, zero], axis=1)
    # d u / d(phi + tv) = f, d w / d(phi + tv) = sin(tr) u  (w = cos tr z - sin tr f)
    du_turn = L.f
    dw_turn = st[:, None] * L.u
    dw_tilt = -st[:, None] * z - ct[:, None] * L.f
    a = L.a[:, None]
    turn = a * (cs[..., None] * du_turn + sn[..., None] * dw_turn)
    dS[..., 0, :] = radial                                                      # R
    dS[..., 1, :] = v["R"][:, None] * tangent + turn                            # phi
    dS[..., 2, :] = z                                                           # h
    dS[..., 3, :] = a * sn[..., None] * dw_tilt                                 # tilt_radial
    dS[..., 4, :] = turn                                                        # tilt_vertical
    dS[..., 5, :] = cs[..., None] * L.u + sn[..., None] * L.w                   # a
    dS[..., 6, :] = a * (-sn[..., None] * L.u + cs[..., None] * L.w)            # theta0
    # b: index 7, no change of the centre
    dS[..., 8, :] = -np.stack([cq, sq, zero], axis=1)                           # r
    dS[..., 9, :] = -v["r"][:, None] * np.stack([-sq, cq, zero], axis=1)        # psi
    dS[..., 10, :] = -z                                                         # hp
    return dS


def pose_sensitivity(robot: Robot, theta, *, points=None):
    """dP/dq (..., 3, 33): how the pose P = fk(robot, theta) moves with each of the 33
    parameters (columns in the order of :data:`NAMES`), at commanded angles theta (..., 3).

    With n_i the unit vector of S_i P, differentiating |P - S_i|^2 = b_i^2 gives
    n_i . dP = n_i . dS_i + db_i = l_i, so dP = Jp^-1 l: each parameter of leg i moves the
    pose along Jp^-1's column i by its effect on leg i's "effective rod length" l_i.
    ``points`` (the poses, when known) saves the forward kinematics.  Raises
    :class:`~deltalib.errors.AssemblyError` where the legs cannot close and
    :class:`~deltalib.errors.SingularityError` at a type II singular pose (where the
    pose is not a differentiable function of the parameters)."""
    robot = _check_robot(robot)
    th = as_angles(theta)
    P = fk(robot, th) if points is None else as_points(points)
    S, radii = _centres(robot.legs, th)
    n = (P[..., None, :] - S) / radii[:, None]
    det = _det_rows(n)
    bad = ~(np.abs(det) > SINGULAR_TOL)
    if bad.any():
        raise_first(np.where(bad, SINGULAR_II, 0), P, geometry=robot, measure=np.abs(det))
    dS = _leg_derivatives(robot, th)
    k = np.einsum("...ik,...ijk->...ij", n, dS)        # (..., 3 legs, 11)
    k[..., 7] = 1.0                                    # d l_i / d b_i
    adj = np.stack([np.cross(n[..., 1, :], n[..., 2, :]), np.cross(n[..., 2, :], n[..., 0, :]),
                    np.cross(n[..., 0, :], n[..., 1, :])], axis=-1)
    Jinv = adj / det[..., None, None]                   # columns: Jp^-1 e_i
    out = np.empty(th.shape[:-1] + (3, N_PARAMETERS))
    for p in range(N_LEG):
        for i in range(3):
            out[..., :, 3 * p + i] = Jinv[..., :, i] * k[..., i, p][..., None]
    return out
