"""Exceptions raised by deltalib, and the one function that raises them for bad points.

Every error names the problem and the offending value (and, for arrays, the index of the
first offending element), so that a caller never meets a silent NaN.  All of them derive
from :class:`DeltaError`, itself a ``ValueError``.

Both backends compute a status per point (the codes of :mod:`deltalib.kernels.status`:
ok, unreachable by leg i, singular of type I or II, cannot assemble, non-finite);
:func:`raise_first` turns the first bad one into the exception.  The exception carries
what it names as attributes: ``index`` (the n-d index of the point in the caller's array),
``flat_index``, ``point``, ``kind``, ``leg`` and ``measure``.
"""

from __future__ import annotations

import math
from decimal import Context, Decimal

import numpy as np

from .kernels.status import (COLLINEAR, NO_ASSEMBLY, NONFINITE, OK, PRECEDENCE, SINGULAR_I,
                             SINGULAR_II, SINGULAR_TOL, UNREACHABLE_1, UNREACHABLE_2,
                             UNREACHABLE_3)

__all__ = [
    "DeltaError",
    "GeometryError",
    "InputError",
    "UnreachableError",
    "AssemblyError",
    "DesignError",
    "SingularityError",
    "RangeError",
    "first_bad_index",
    "FirstBad",
    "scaled_value",
    "format_scaled",
    "raise_first",
    "KINDS",
]


class DeltaError(ValueError):
    """Base class of every error deltalib raises on bad input.

    Errors about one point of an array also carry, as attributes (None when not
    applicable): ``index`` (tuple, the n-d index in the caller's array), ``flat_index``
    (int, the same in C order), ``point`` (ndarray (3,): the point, or for forward
    kinematics the actuated angles in radians), ``kind`` (one of :data:`KINDS`), ``leg``
    (1, 2 or 3 for an unreachable point) and ``measure`` (h_i for an unreachable point,
    the singularity measure for a singular one, the shortfall of b for legs that cannot
    close)."""

    def __init__(self, message: str = "", *, index=None, flat_index=None, point=None,
                 kind=None, leg=None, measure=None):
        super().__init__(message)
        self.index = index
        self.flat_index = flat_index
        self.point = point
        self.kind = kind
        self.leg = leg
        self.measure = measure


class GeometryError(DeltaError):
    """The geometry G = (a, b, R, r) is invalid (non-positive, non-finite, cannot assemble)."""


class InputError(DeltaError):
    """An array argument has the wrong shape or holds NaN/inf."""


class UnreachableError(DeltaError):
    """A point lies outside the workspace: inverse kinematics has no real solution."""


class AssemblyError(DeltaError):
    """Actuated angles for which the three legs cannot close (no forward-kinematics solution)."""


class SingularityError(DeltaError):
    """A pose at (or numerically at) a type I or type II singularity."""


class DesignError(DeltaError):
    """The design problem has no answer as posed (no feasible design, targets that
    cannot be met in the eps interval, ...); the message says which and why."""


class RangeError(InputError):
    """A value, given or computed, beyond what double precision carries (a result that would
    overflow or underflow in the caller's units, or an input outside the accepted range);
    the message names the value and the limit."""


#: The smallest normal double; below it a value has lost digits.
_TINY = 2.2250738585072014e-308
#: Exponent range of Decimal values used to name results beyond the range of a float.
_DEC = Context(prec=17, Emax=10**6, Emin=-10**6)


def scaled_value(x: float, exp2: int = 0, divide: float = 1.0) -> float:
    """``x * 2**exp2 / divide`` as a float: +-inf when it overflows, 0 when it underflows
    (never an exception)."""
    x = float(x)
    if not math.isfinite(x) or x == 0.0:
        return x / divide if math.isfinite(divide) else x
    m, e = math.frexp(x)
    total = e + int(exp2)
    if total > 1100:
        return math.copysign(math.inf, x) * math.copysign(1.0, divide)
    if total < -1200:
        return math.copysign(0.0, x)
    with np.errstate(all="ignore"):
        return float(np.ldexp(np.float64(m), total) / np.float64(divide))


def format_scaled(x: float, exp2: int = 0, divide: float = 1.0, spec: str = ".6g") -> str:
    """``x * 2**exp2 / divide`` formatted with ``spec``, exactly also beyond the range of a
    float (1.8e308), where the value is named in decimal with its exponent."""
    v = scaled_value(x, exp2, divide)
    x = float(x)
    if x == 0.0 or not math.isfinite(x) or (math.isfinite(v) and abs(v) >= _TINY):
        return format(v, spec)
    d = _DEC.divide(_DEC.multiply(Decimal(x), _DEC.power(Decimal(2), int(exp2))), Decimal(float(divide)))
    return format(d, spec)


#: The ``kind`` attribute of an error about a point, by status code.
KINDS = {NONFINITE: "non-finite", UNREACHABLE_1: "unreachable", UNREACHABLE_2: "unreachable",
         UNREACHABLE_3: "unreachable", SINGULAR_I: "singular type I",
         SINGULAR_II: "singular type II", NO_ASSEMBLY: "cannot assemble",
         COLLINEAR: "cannot assemble"}


def first_bad_index(bad: np.ndarray) -> tuple[int, ...]:
    """Index (as a tuple) of the first True element of a boolean array."""
    idx = np.argwhere(np.asarray(bad))[0]
    return tuple(int(i) for i in idx)


def _first(status, where):
    """(position in ``status``, code) of the first bad status by :data:`PRECEDENCE`:
    the smallest flat index within the first class present."""
    for codes in PRECEDENCE:
        mask = np.isin(status, codes)
        if mask.any():
            if where is None:
                pos = int(np.argmax(mask))
            else:
                cand = np.flatnonzero(mask)
                pos = int(cand[np.argmin(where[cand])])
            return pos, int(status[pos])
    return -1, OK


class FirstBad:
    """The first bad point of each class (:data:`PRECEDENCE`) over a point set seen in
    pieces, in order (slabs of a grid): what :func:`raise_first` needs to name the first
    bad point of the whole set, kept in a few numbers instead of a status per point.

    ``note(status, measure, offset)`` takes the statuses (and measures) of the piece whose
    first point has the flat index ``offset`` and says whether it has a bad point;
    ``raise_first(points, **kw)`` raises as :func:`raise_first` would over the whole set."""

    def __init__(self) -> None:
        self.seen: dict[int, tuple[int, int, float]] = {}  # class -> (flat index, code, measure)

    def note(self, status, measure=None, offset: int = 0) -> bool:
        status = np.asarray(status).reshape(-1)
        if not status.any():
            return False
        meas = None if measure is None else np.asarray(measure, float).reshape(-1)
        for k, codes in enumerate(PRECEDENCE):
            if k in self.seen:
                continue  # an earlier piece had one: it comes first in C order
            mask = np.isin(status, codes)
            if mask.any():
                pos = int(np.argmax(mask))
                self.seen[k] = (int(offset) + pos, int(status[pos]),
                                math.nan if meas is None else float(meas[pos]))
        return True

    def note_at(self, status, measure, where) -> bool:
        """As :meth:`note` for a piece whose points have the flat indices ``where``
        (increasing), pieces in any order: a class keeps its smallest flat index."""
        status = np.asarray(status).reshape(-1)
        if not status.any():
            return False
        meas = np.asarray(measure, float).reshape(-1)
        for k, codes in enumerate(PRECEDENCE):
            mask = np.isin(status, codes)
            if mask.any():
                pos = int(np.argmax(mask))
                if k not in self.seen or int(where[pos]) < self.seen[k][0]:
                    self.seen[k] = (int(where[pos]), int(status[pos]), float(meas[pos]))
        return True

    def raise_first(self, points, **kw) -> None:
        if not self.seen:
            return
        flat, code, meas = (np.array(v) for v in zip(*(self.seen[k] for k in sorted(self.seen))))
        raise_first(code.astype(np.int8), points, where=flat, measure=meas, **kw)


def raise_first(status, points, *, geometry=None, measure=None, where=None, shape=None,
                flat_message: bool = False, eps=None, name: str = "points",
                subject: str = "point", scale_exp: int = 0) -> None:
    """Raise the error for the first bad point; return quietly if every status is OK.

    Parameters
    ----------
    status : array_like of int
        Status codes (:mod:`deltalib.kernels.status`), one per point in C order of the
        caller's array, or, with ``where``, for the points of flat indices ``where`` only
        (a reduction reports the first point of each kind it met).
    points : ndarray (..., 3) or callable
        The caller's points (or angles), or a function of the flat index giving one.
    geometry : Geometry, named in the message.
    measure : array_like of float, optional
        Per status entry: h_i (unreachable), the singularity measure (singular), or the
        shortfall of b (legs that cannot close, forward kinematics).
    shape : tuple, optional
        Shape of the caller's array of points, default ``points.shape[:-1]``.
    flat_message : bool
        Name the flat index ``(i,)`` in the message (the reductions over a point set)
        instead of the n-d index; the exception carries both either way.
    eps : float or array, optional
        The actuator error of Algorithm 1: a point whose input box cannot assemble.
    name : str
        Name of the argument in the message for a non-finite value.
    subject : {"point", "theta"}
        ``"theta"`` for actuated angles (forward kinematics): named in degrees.
    scale_exp : int
        The arithmetic ran in units of ``2**scale_exp`` times the caller's length unit
        (:attr:`deltalib.geometry.Geometry.unit_exp`): ``measure`` is converted back (h_i
        scales with length^4, the shortfall of b with length, the singularity measures not
        at all); the message names the value exactly even beyond the range of a float,
        the ``measure`` attribute is then +-inf or 0.

    The first bad point is the first, in C order, of the first class present among:
    non-finite, unreachable, singular (type I or II), cannot assemble.
    """
    status = np.asarray(status).reshape(-1)
    if not status.any():  # the common case, quickly (a reduction passes an empty status)
        return
    w = None if where is None else np.asarray(where).reshape(-1)
    pos, code = _first(status, w)
    if pos < 0:
        return
    flat = int(pos if w is None else w[pos])
    if callable(points):
        point = np.asarray(points(flat), float)
        shape = () if shape is None else tuple(shape)
    else:
        arr = np.asarray(points, float)
        shape = arr.shape[:-1] if shape is None else tuple(shape)
        point = arr.reshape(-1, 3)[flat]
    index = tuple(int(i) for i in np.unravel_index(flat, shape)) if shape else ()
    shown = (flat,) if flat_message else index
    at = f" at index {shown}" if shown else ""
    leg = code - UNREACHABLE_1 + 1 if UNREACHABLE_1 <= code <= UNREACHABLE_3 else None
    measured = leg is not None or code in (SINGULAR_I, SINGULAR_II) or (
        subject == "theta" and code != NONFINITE)
    raw = float(np.asarray(measure).reshape(-1)[pos]) if measured and measure is not None else None
    power = 4 if leg is not None else (1 if subject == "theta" and code != NONFINITE
                                       and code not in (SINGULAR_I, SINGULAR_II) else 0)
    exp2 = power * int(scale_exp)
    value = None if raw is None else scaled_value(raw, exp2)
    shown_value = "" if raw is None else format_scaled(raw, exp2)
    attrs = dict(index=index, flat_index=flat, point=point, kind=KINDS[code], leg=leg,
                 measure=value)
    if code == NONFINITE:
        raise InputError(f"{name} contains NaN or inf{at}: {point.tolist()}", **attrs)
    if leg is not None:
        raise UnreachableError(
            f"point {point.tolist()}{at} is outside the workspace of {geometry}: "
            f"leg {leg} cannot reach it (h_{leg} = {shown_value} > 0)", **attrs)
    if code in (SINGULAR_I, SINGULAR_II):
        what = ("type I (a leg stretched or folded, or a distal link along its motor axis)"
                if code == SINGULAR_I else "type II (distal links parallel to one plane)")
        raise SingularityError(
            f"point {point.tolist()}{at} is at a {what} singularity of {geometry} "
            f"(measure {value:.3g} <= {SINGULAR_TOL:g})", **attrs)
    if subject == "theta":
        # degrees as the user typed them: 12 significant digits undo the deg -> rad -> deg rounding
        deg = [float(f"{v:.12g}") for v in np.rad2deg(point)]
        if code == COLLINEAR:
            raise AssemblyError(f"theta = {deg} deg{at}: the three sphere centres are collinear",
                                **attrs)
        raise AssemblyError(
            f"theta = {deg} deg{at} cannot assemble with {geometry}: the legs' spheres do not "
            f"meet (b is shorter than the circumradius of the centres by {shown_value})", **attrs)
    raise AssemblyError(
        f"point {point.tolist()}{at}: a corner of the input box theta_0 +/- "
        f"{float(np.max(eps)):g} rad cannot assemble with {geometry}", **attrs)
