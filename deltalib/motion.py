"""Motion and cycle time: the pick-and-place cycle, its torques and speeds, and the shortest
cycle time the motors allow.

**The cycle.**  The industry's standard pick-and-place test cycle: 25 mm up, 305 mm across,
25 mm down, and back the same way (often called the Adept cycle), here with the platform
stopping at each corner: six rest-to-rest moves, each under the same smooth motion law,
whose durations go with the square roots of their lengths so that every move reaches the
same peak acceleration (a law's peak acceleration is its length times max|s''| over its
duration squared): with the standard lengths each 25 mm move takes 5 / (2 (5 + sqrt(305) +
5)) = 9.1 % of the cycle and each 305 mm move 31.8 %.  Real
controllers blend the corners, which is faster; stopping keeps the path exactly the
stated rectangle and the torques a conservative figure.

**Motion laws** (s(tau) on tau in [0, 1], rest to rest): ``"4567"`` the 4-5-6-7
polynomial s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 (zero velocity, acceleration and
jerk at both ends; peak |s''| = 7.51), the default; ``"cycloidal"`` s = tau -
sin(2 pi tau) / (2 pi) (zero velocity and acceleration at the ends; peak |s''| = 2 pi).

**Scaling.**  A cycle has a ``scale`` s: lift 25 s mm and stroke 305 s mm.  Placed in a
prescribed box W_P (:func:`cycle_scale`) s is the largest value up to 1 for which the
whole cycle fits in the box (the standard cycle when it fits, otherwise one shrunk
uniformly to the box's width along the stroke or its height); at a single point s = 1
unless given.  The cycle's ``center`` is the centre of its rectangle; "anywhere in W_P"
means every centre for which the whole cycle lies in the box (:func:`placements`).

**Loads.**  For a cycle time T the path is the same and the speeds scale: velocities by
1/T, accelerations by 1/T^2, and so does the inertial part of the torques
(:class:`deltalib.dynamics.TorqueParts`), while the gravity part does not.
:class:`CycleProfile` computes both parts once on ``samples`` instants (midpoints of equal
time steps) and gives, for any T, the peak and RMS torque and the peak speed per motor
(:class:`CycleLoads`), and with a :class:`~deltalib.dynamics.Motor`'s limits the shortest
cycle time, found by bisection on T (:meth:`CycleProfile.min_cycle_time`).  Torques and
speeds are at the motor shafts (through the gear ratio); peaks are over the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from . import interrupt
from . import kinematics as _kinematics
from .dynamics import RPM, Dynamics, Motor
from .errors import DeltaError, InputError
from .geometry import as_points

__all__ = [
    "STANDARD_LIFT_M", "STANDARD_STROKE_M", "MotionLaw", "LAWS", "DEFAULT_LAW", "law",
    "Cycle", "CycleSamples", "cycle_scale", "placements", "CycleProfile", "CycleLoads",
    "MinCycleTime", "DEFAULT_SAMPLES", "cycle_time_map",
]

#: The standard cycle's lift and stroke, metres (25 mm up, 305 mm across).
STANDARD_LIFT_M = 0.025
STANDARD_STROKE_M = 0.305
#: Instants per cycle by default.
DEFAULT_SAMPLES = 600
#: Instants (placements times samples) per pass of the dynamic model in
#: :class:`CycleProfile`; Ctrl-C is acted on between two passes.
CHUNK_SAMPLES = 1 << 16


@dataclass(frozen=True)
class MotionLaw:
    """A rest-to-rest motion law: s, s' and s'' of tau in [0, 1] (s(0) = 0, s(1) = 1)."""

    name: str
    description: str
    s: Callable[[np.ndarray], np.ndarray]
    ds: Callable[[np.ndarray], np.ndarray]
    dds: Callable[[np.ndarray], np.ndarray]

    @property
    def peak_acceleration(self) -> float:
        """max |s''| over [0, 1] (on a fine grid)."""
        return float(np.max(np.abs(self.dds(np.linspace(0.0, 1.0, 20001)))))


def _poly(c):
    return lambda t: np.polyval(c, t)


LAWS = {
    "4567": MotionLaw(
        "4567", "4-5-6-7 polynomial: s = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7",
        _poly([-20, 70, -84, 35, 0, 0, 0, 0]), _poly([-140, 420, -420, 140, 0, 0, 0]),
        _poly([-840, 2100, -1680, 420, 0, 0])),
    "cycloidal": MotionLaw(
        "cycloidal", "cycloidal: s = t - sin(2 pi t) / (2 pi)",
        lambda t: t - np.sin(2 * np.pi * t) / (2 * np.pi), lambda t: 1.0 - np.cos(2 * np.pi * t),
        lambda t: 2 * np.pi * np.sin(2 * np.pi * t)),
}
DEFAULT_LAW = "4567"


def law(name) -> MotionLaw:
    """The motion law ``name`` (or a :class:`MotionLaw` itself)."""
    if isinstance(name, MotionLaw):
        return name
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown motion law {name!r} (known: {', '.join(LAWS)})") from None


class CycleSamples(NamedTuple):
    """A cycle sampled at ``n`` instants for a cycle time of 1 s: ``t`` (n,) the instants as
    fractions of the cycle, ``points`` (n, 3) in the robot's unit, ``velocity`` (n, 3) m/s
    and ``acceleration`` (n, 3) m/s^2 (for a cycle time T: divide by T and T^2)."""

    t: np.ndarray
    points: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _finite_positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(f"{name} = {v:g} must be positive and finite")
    return v


@dataclass(frozen=True)
class Cycle:
    """The pick-and-place cycle (module notes) about ``center`` (x, y, z, robot unit).

    ``unit_m``: metres per length unit of the robot.  ``scale``: lift 25 scale mm, stroke
    305 scale mm.  ``direction_deg``: the stroke's direction in the xy plane, degrees from
    +x.  ``law``: the motion law's name.  Up is -z (the thesis frame has z down)."""

    center: tuple
    unit_m: float
    scale: float = 1.0
    direction_deg: float = 0.0
    law: str = DEFAULT_LAW

    def __post_init__(self) -> None:
        c = as_points(self.center, "cycle center")
        if c.shape != (3,):
            raise InputError(f"a cycle's center is one point (x, y, z), got shape {c.shape}")
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "unit_m", _finite_positive("unit_m", self.unit_m))
        object.__setattr__(self, "scale", _finite_positive("cycle scale", self.scale))
        d = float(self.direction_deg)
        if not math.isfinite(d):
            raise InputError(f"cycle direction_deg = {d:g} is not finite")
        object.__setattr__(self, "direction_deg", d)
        law(self.law)

    @property
    def lift_m(self) -> float:
        return STANDARD_LIFT_M * self.scale

    @property
    def stroke_m(self) -> float:
        return STANDARD_STROKE_M * self.scale

    @property
    def direction(self) -> np.ndarray:
        q, rest = divmod(self.direction_deg, 90.0)
        if rest == 0.0:  # along an axis: exact (a firmware frame's x is the thesis's y)
            return np.array([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)][int(q) % 4])
        d = math.radians(self.direction_deg)
        return np.array([math.cos(d), math.sin(d), 0.0])

    def corners(self) -> np.ndarray:
        """The rectangle's corners (4, 3), robot unit: start (bottom), its top, the far top,
        the far bottom."""
        c = np.asarray(self.center)
        L, H = self.stroke_m / self.unit_m, self.lift_m / self.unit_m
        up = np.array([0.0, 0.0, -1.0])
        q0 = c - 0.5 * L * self.direction - 0.5 * H * up
        return np.array([q0, q0 + H * up, q0 + H * up + L * self.direction, q0 + L * self.direction])

    def segments(self):
        """The six moves as (start, end) pairs (robot unit) and their durations as
        fractions of the cycle, proportional to the square roots of their lengths."""
        q = self.corners()
        order = [0, 1, 2, 3, 2, 1, 0]
        moves = [(q[order[k]], q[order[k + 1]]) for k in range(6)]
        lengths = np.array([np.linalg.norm(e - s) for s, e in moves]) * self.unit_m
        w = np.sqrt(lengths)
        return moves, w / w.sum()

    def sample(self, n: int = DEFAULT_SAMPLES) -> CycleSamples:
        """The cycle at ``n`` instants (the midpoints of n equal steps) for T = 1 s."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 12:
            raise InputError(f"samples = {n!r} must be an integer of at least 12")
        f = law(self.law)
        moves, dur = self.segments()
        ends = np.concatenate([[0.0], np.cumsum(dur)])
        ends[-1] = 1.0
        t = (np.arange(n) + 0.5) / n
        k = np.clip(np.searchsorted(ends, t, side="right") - 1, 0, 5)
        tau = (t - ends[k]) / dur[k]
        start = np.array([m[0] for m in moves])[k]
        delta = np.array([m[1] - m[0] for m in moves])[k]            # robot unit
        s, ds, dds = f.s(tau), f.ds(tau), f.dds(tau)
        points = start + s[:, None] * delta
        velocity = (ds / dur[k])[:, None] * delta * self.unit_m
        acceleration = (dds / dur[k] ** 2)[:, None] * delta * self.unit_m
        return CycleSamples(t, points, velocity, acceleration)


def _box(size, unit_m: float) -> np.ndarray:
    size = np.asarray(size, float)
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise InputError(f"box size must be three positive lengths LX, LY, LZ; got {np.ravel(size).tolist()}")
    return size * unit_m


def cycle_scale(size, unit_m: float, direction_deg: float = 0.0) -> float:
    """The largest scale up to 1 for which the cycle fits in a box of edge lengths ``size``
    (robot unit; ``unit_m`` metres per unit): its stroke along ``direction_deg`` within the
    box's horizontal extent, its lift within the box's height."""
    box = _box(size, unit_m)
    d = math.radians(float(direction_deg))
    limits = [1.0, box[2] / STANDARD_LIFT_M]
    for extent, comp in ((box[0], abs(math.cos(d))), (box[1], abs(math.sin(d)))):
        if comp > 1e-12:
            limits.append(extent / (STANDARD_STROKE_M * comp))
    return float(min(limits))


def placements(size, center, unit_m: float, *, scale: float, direction_deg: float = 0.0,
               grid=(5, 5, 3)) -> np.ndarray:
    """Cycle centres (k, 3), robot unit: a grid over every centre for which the whole cycle
    (of ``scale``, along ``direction_deg``) lies in the box ``size`` about ``center``; an
    axis along which the cycle fills the box has one centre."""
    box = _box(size, unit_m)
    c = as_points(center, "box center")
    d = math.radians(float(direction_deg))
    need = np.array([STANDARD_STROKE_M * abs(math.cos(d)), STANDARD_STROKE_M * abs(math.sin(d)),
                     STANDARD_LIFT_M]) * scale
    room = box - need
    if np.any(room < -1e-12 * box):
        fit = cycle_scale(size, unit_m, direction_deg)
        raise InputError(f"the cycle scaled by {scale:g} (stroke {1000 * STANDARD_STROKE_M * scale:g} mm, "
                         f"lift {1000 * STANDARD_LIFT_M * scale:g} mm) does not fit in the box "
                         f"{', '.join(f'{v:g}' for v in size)}: the largest scale that fits is {fit:.6g}")
    grid = tuple(int(g) for g in grid)
    if len(grid) != 3 or min(grid) < 1:
        raise InputError(f"placement grid must be three positive integers, got {grid}")
    axes = []
    for i in range(3):
        half = 0.5 * max(room[i], 0.0) / unit_m
        k = 1 if half <= 1e-12 * box[i] / unit_m else grid[i]
        axes.append(np.linspace(c[i] - half, c[i] + half, k) if k > 1 else np.array([c[i]]))
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


class CycleLoads(NamedTuple):
    """What the motors do over the cycle at ``cycle_time_s``, each (3,) per motor (at the
    motor shaft; over several placements, the worst of them): ``peak_torque_Nm``,
    ``rms_torque_Nm``, ``peak_speed_rpm`` (absolute values), ``peak_arm_torque_Nm``."""

    cycle_time_s: float
    peak_torque_Nm: np.ndarray
    rms_torque_Nm: np.ndarray
    peak_speed_rpm: np.ndarray
    peak_arm_torque_Nm: np.ndarray

    def as_dict(self) -> dict:
        return {"cycle_time_s": float(self.cycle_time_s),
                "picks_per_minute": 60.0 / float(self.cycle_time_s),
                **{k: [float(v) for v in getattr(self, k)] for k in
                   ("peak_torque_Nm", "rms_torque_Nm", "peak_speed_rpm", "peak_arm_torque_Nm")}}


class MinCycleTime(NamedTuple):
    """The shortest cycle time the motor allows: ``seconds``, ``limited_by`` ("torque" or
    "speed"), ``motor`` (1, 2 or 3: the motor that binds), ``placement`` (the index of the
    cycle that binds), ``by_torque_s`` and ``by_speed_s`` (each limit alone; 0 when that
    limit is not given)."""

    seconds: float
    limited_by: str
    motor: int
    placement: int
    by_torque_s: float
    by_speed_s: float


class CycleProfile:
    """The cycle's torques and speeds, computed once for T = 1 s, for one or several
    placements (cycles of the same shape about several centres).

    Parameters
    ----------
    dynamics : Dynamics
    cycles : Cycle or sequence of Cycle
    samples : instants per cycle (default :data:`DEFAULT_SAMPLES`)

    A cycle that leaves the workspace or passes through a singularity raises
    :class:`~deltalib.errors.InputError` naming its centre and the first bad point.
    ``show_point``: how such a message shows a centre (a function of a thesis-frame
    point; default the point itself), for a robot typed in a firmware's frame.
    Attributes (stacked over placements k and instants n): ``inertial`` (k, n, 3) and
    ``gravity`` (k, n, 3) arm torques (N m at T = 1 s), ``speed`` (k, n, 3) arm speeds
    (rad/s at T = 1 s), ``points`` (k, n, 3).
    """

    def __init__(self, dynamics: Dynamics, cycles, samples: int = DEFAULT_SAMPLES, *, show_point=None):
        if not isinstance(dynamics, Dynamics):
            raise InputError(f"expected a Dynamics, got {type(dynamics).__name__}")
        cycles = [cycles] if isinstance(cycles, Cycle) else list(cycles)
        if not cycles or not all(isinstance(c, Cycle) for c in cycles):
            raise InputError("cycles must be one Cycle or a non-empty sequence of them")
        self.dynamics, self.cycles = dynamics, cycles
        self._show = (lambda p: p) if show_point is None else show_point
        first = cycles[0]
        same = all((c.unit_m, c.scale, c.direction_deg, c.law) == (first.unit_m, first.scale, first.direction_deg,
                                                                   first.law) for c in cycles)
        if same:  # one shape about several centres: sampled once, moved
            shot = first.sample(samples)
            shift = np.asarray([c.center for c in cycles]) - np.asarray(first.center)
            P = shot.points[None, :, :] + shift[:, None, :]
            v = np.broadcast_to(shot.velocity, P.shape)
            acc = np.broadcast_to(shot.acceleration, P.shape)
            t = shot.t
        else:
            shots = [c.sample(samples) for c in cycles]
            P = np.stack([s.points for s in shots])
            v = np.stack([s.velocity for s in shots])
            acc = np.stack([s.acceleration for s in shots])
            t = shots[0].t
        # the placements in chunks of about CHUNK_SAMPLES instants, with a safe point for
        # Ctrl-C before each (deltalib.interrupt): a box of many placements is a long pass
        per = max(1, CHUNK_SAMPLES // P.shape[1])
        inertial, gravity, speed = (np.empty(P.shape) for _ in range(3))
        k0 = 0
        try:
            for k0 in range(0, P.shape[0], per):
                interrupt.check()
                sl = slice(k0, k0 + per)
                jm, parts = dynamics.motion_and_torques(P[sl], v[sl], acc[sl])
                inertial[sl], gravity[sl], speed[sl] = parts.inertial, parts.gravity, jm.theta_dot
        except DeltaError as exc:
            index = None if not getattr(exc, "index", None) else (int(exc.index[0]) + k0,
                                                                   *(int(i) for i in exc.index[1:]))
            k = index[0] if index else 0
            where = self._where(k)
            if show_point is not None and index:
                # the kinematics names the point in the thesis frame: show it as the user's
                bad = np.asarray(self._show(P[index]), float)
                why = "outside the workspace" if "outside" in str(exc) else "at or near a singularity"
                raise InputError(f"the cycle about ({where}) cannot be run: it reaches "
                                 f"({', '.join(f'{x:.6g}' for x in bad)}), {why}") from None
            raise InputError(f"the cycle about ({where}) cannot be run: {exc}") from None
        self.t = t
        self.points, self.inertial, self.gravity, self.speed = P, inertial, gravity, speed
        self.gear = dynamics.motor.gear

    def _where(self, k: int) -> str:
        """The centre of cycle ``k`` as a message shows it (``show_point``: a robot's frame)."""
        return ", ".join(f"{x:.6g}" for x in np.asarray(self._show(np.asarray(self.cycles[k].center)), float))

    def torques(self, cycle_time_s: float) -> np.ndarray:
        """Motor torques (k, n, 3), N m, for the cycle run in ``cycle_time_s``."""
        T = _finite_positive("cycle time", cycle_time_s)
        return (self.inertial / T**2 + self.gravity) / self.gear

    def speeds_rpm(self, cycle_time_s: float) -> np.ndarray:
        """Motor speeds (k, n, 3), rpm (signed), for the cycle run in ``cycle_time_s``."""
        T = _finite_positive("cycle time", cycle_time_s)
        return self.speed / T * self.gear / RPM

    def loads_per_placement(self, cycle_time_s: float):
        """(peak torque, RMS torque, peak speed, peak arm torque), each (k, 3)."""
        tau = self.torques(cycle_time_s)
        return (np.max(np.abs(tau), axis=1), np.sqrt(np.mean(tau**2, axis=1)),
                np.max(np.abs(self.speeds_rpm(cycle_time_s)), axis=1), np.max(np.abs(tau), axis=1) * self.gear)

    def loads(self, cycle_time_s: float) -> CycleLoads:
        """:class:`CycleLoads` at ``cycle_time_s``: per motor, the worst over the placements."""
        peak, rms, speed, arm = self.loads_per_placement(cycle_time_s)
        return CycleLoads(float(cycle_time_s), peak.max(0), rms.max(0), speed.max(0), arm.max(0))

    # ------------------------------------------------------------------ the shortest cycle
    def _torque_ok(self, T: np.ndarray, limit: float) -> np.ndarray:
        """Per placement, whether every sampled motor torque is within ``limit`` at T (k,)."""
        tau = (self.inertial / T[:, None, None] ** 2 + self.gravity) / self.gear
        return np.max(np.abs(tau), axis=(1, 2)) <= limit

    def min_cycle_times(self, motor: Motor, *, rtol: float = 1e-12, method: str = "bisection"):
        """The shortest cycle time of each placement, (k,) seconds, by bisection on T, and
        its two parts (by torque, by speed; 0 for a limit not given).

        ``method="closed"`` uses instead the closed form that the torques' form
        D / T^2 + G gives at each sample: |D u + G| <= tau_max holds for u = 1/T^2 up to
        (tau_max - sign(D) G) / |D| (G within the limit), so T_torque = 1 / sqrt(min of
        those); the same answer to rounding (the tests hold the two together), without the
        iterations, for the Level 1 objective that evaluates it thousands of times."""
        if method not in ("bisection", "closed"):
            raise InputError(f"method = {method!r}: choose 'bisection' or 'closed'")
        if not isinstance(motor, Motor) or not motor.limited:
            raise InputError("the shortest cycle time needs a motor limit: max_torque_Nm or max_speed_rpm")
        k = len(self.cycles)
        by_speed = np.zeros(k)
        if motor.max_speed_rpm is not None:  # speeds scale exactly as 1/T
            by_speed = np.max(np.abs(self.speed), axis=(1, 2)) * self.gear / RPM / motor.max_speed_rpm
        by_torque = np.zeros(k)
        if motor.max_torque_Nm is not None:
            limit = motor.max_torque_Nm
            hold = np.max(np.abs(self.gravity), axis=(1, 2)) / self.gear
            if np.any(hold >= limit):
                i = int(np.argmax(hold))
                where = self._where(i)
                raise InputError(f"the motors cannot hold the robot at rest on the cycle about ({where}): "
                                 f"{hold[i]:.6g} N m at the motor shaft, max_torque_Nm = {limit:g}")
            if method == "closed":
                lim = limit * self.gear
                D, G = self.inertial, self.gravity
                with np.errstate(divide="ignore", invalid="ignore"):
                    u = np.where(D != 0.0, (lim - np.sign(D) * G) / np.abs(D), np.inf)
                umin = np.min(u, axis=(1, 2))
                by_torque = np.where(np.isfinite(umin), 1.0 / np.sqrt(umin), 0.0)
                return np.maximum(by_torque, by_speed), by_torque, by_speed
            # feasible from T_hi on: |D/T^2 + G| <= |D|/T^2 + |G| <= limit
            D = np.max(np.abs(self.inertial), axis=(1, 2)) / self.gear
            hi = np.sqrt(D / (limit - hold))
            moving = D > 0.0
            lo = hi * 1e-3
            for _ in range(60):  # lower bounds where the limit is exceeded
                interrupt.check()  # a safe point at each step (a box's profile is large)
                ok = self._torque_ok(np.where(moving, lo, 1.0), limit) & moving
                if not ok.any():
                    break
                lo = np.where(ok, lo * 1e-3, lo)
            for _ in range(200):
                interrupt.check()  # a safe point at each bisection step
                mid = np.sqrt(lo * hi)
                ok = self._torque_ok(np.where(moving, mid, 1.0), limit)
                hi = np.where(moving & ok, mid, hi)
                lo = np.where(moving & ~ok, mid, lo)
                if np.all(~moving | (hi <= lo * (1.0 + rtol))):
                    break
            by_torque = np.where(moving, hi, 0.0)
        return np.maximum(by_torque, by_speed), by_torque, by_speed

    def min_cycle_time(self, motor: Motor, *, rtol: float = 1e-12, method: str = "bisection") -> MinCycleTime:
        """The shortest cycle time over every placement (the slowest placement's), with
        which limit binds there and for which motor (``method`` as in
        :meth:`min_cycle_times`)."""
        T, by_torque, by_speed = self.min_cycle_times(motor, rtol=rtol, method=method)
        i = int(np.argmax(T))
        if by_torque[i] >= by_speed[i]:
            tau = self.torques(T[i])[i]
            motor_i = int(np.argmax(np.max(np.abs(tau), axis=0)))
            what = "torque"
        else:
            motor_i = int(np.argmax(np.max(np.abs(self.speed[i]), axis=0)))
            what = "speed"
        return MinCycleTime(float(T[i]), what, motor_i + 1, i, float(by_torque[i]), float(by_speed[i]))


def cycle_time_map(dynamics: Dynamics, centres, motor: Motor | None = None, *, scale: float = 1.0,
                   direction_deg: float = 0.0, law: str = DEFAULT_LAW, samples: int = 120,
                   method: str = "closed") -> np.ndarray:
    """The shortest cycle time (s) of the cycle about each of ``centres`` (..., 3), NaN
    where the cycle leaves the workspace or meets a singularity (a map over a plane, say).
    ``motor``: the limits (default the dynamics' own motor); ``method`` as in
    :meth:`CycleProfile.min_cycle_times` (the closed form by default, the same to
    rounding as the bisection)."""
    motor = dynamics.motor if motor is None else motor
    C = as_points(centres, "cycle centres")
    flat = C.reshape(-1, 3)
    shape = Cycle(flat[0], dynamics.scale, scale=scale, direction_deg=direction_deg, law=law)
    path = shape.sample(samples).points - np.asarray(shape.center)
    P = flat[:, None, :] + path[None, :, :]
    runnable = np.empty(len(flat), dtype=bool)
    per = max(1, CHUNK_SAMPLES // P.shape[1])
    for k0 in range(0, len(flat), per):  # in chunks, with a safe point for Ctrl-C before each
        interrupt.check()
        _, valid = _kinematics.jacobian(dynamics.model, P[k0:k0 + per], invalid="nan")
        runnable[k0:k0 + per] = np.all(valid, axis=1)
    out = np.full(len(flat), np.nan)
    if runnable.any():
        cycles = [Cycle(c, dynamics.scale, scale=scale, direction_deg=direction_deg, law=law)
                  for c in flat[runnable]]
        prof = CycleProfile(dynamics, cycles, samples=samples)
        out[runnable] = prof.min_cycle_times(motor, method=method)[0]
    return out.reshape(C.shape[:-1])
