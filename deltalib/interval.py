"""Certified workspace containment and certified accuracy by interval analysis.

The thesis (section 6.4) sets its cascade against interval analysis and set inversion
(SIVIA, :cite:`jaulin1993`) without running either.  This module runs them, with the
codac library (2.x), to obtain what sampling cannot give: guarantees.

* :func:`certify_box` -- a paving of a prescribed box W_P against the torus constraints
  h_i(G, P) <= 0 of eq. 2.39 (set inversion).  Inner boxes are proved inside W, outside
  boxes are proved outside W, boundary boxes are undecided at the chosen width.  The
  verdict is ``"inside"`` (the whole box is proved inside W), ``"outside"`` (a region of
  the box is proved outside W; a witness point is given) or ``"undecided"``.
* :func:`certify_accuracy` -- a guaranteed upper bound on the per-axis maximum error over
  the whole of W_P *and* the whole input box theta_0 +/- eps (not only its 8 corners),
  by the mean-value form with an interval enclosure of J, refined by branch and bound
  until it is within ``rtol`` of the best error actually found.
* :func:`certified_eps` -- from that bound, the largest eps for which per-axis accuracy
  targets are guaranteed.

Every enclosure is computed by codac in interval arithmetic with outward rounding, so
it holds for the real numbers, not only up to floating-point error; the geometry's four
lengths and the box bounds are taken as the exact binary floats given.  codac is
imported inside the functions: ``import deltalib`` does not need it, and calling a
function here without it raises an ``ImportError`` saying how to install it.

Lengths are in the geometry's unit, angles in radians.
"""

from __future__ import annotations

import functools
import heapq
import math
import time
from typing import NamedTuple

import contextlib
import ctypes
import ctypes.util
import platform
import sys

import numpy as np

from . import budget
from .accuracy import geometric_error
from .errors import DeltaError, InputError, SingularityError, UnreachableError
from .geometry import Geometry, check_unscaled
from .workspace import box_corners, h

__all__ = [
    "require_codac",
    "torus_function",
    "ik_function",
    "jacobian_function",
    "BoxPaving",
    "certify_box",
    "proved_outside",
    "AccuracyCertificate",
    "certify_accuracy",
    "EpsCertificate",
    "certified_eps",
    "codac_rounding",
]

#: Unit roundoff of IEEE doubles; float sums below are inflated by a few of these.
_U = 2.0**-53


def _fenv():
    """(fegetround, fesetround) of the C library."""
    libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
    return libm.fegetround, libm.fesetround


#: FE_UPWARD of <fenv.h> by machine, used if codac's own mode cannot be observed.
_FE_UPWARD = {"x86_64": 0x800, "AMD64": 0x800, "i686": 0x800, "aarch64": 0x400000, "arm64": 0x400000}
_CODAC_MODE: list[int] = []


def require_codac():
    """Import and return codac, or raise an ``ImportError`` that says what to install.

    Importing codac switches the whole process's floating-point rounding to upward (its
    interval arithmetic relies on it), which would change the last digit of every float
    computation elsewhere (``float('0.175')`` itself).  We record the mode codac wants and
    put the caller's rounding back (round-to-nearest); :func:`codac_rounding` switches to
    codac's mode only for the duration of an interval computation.
    """
    if _CODAC_MODE:  # seen before: codac's mode is recorded, the caller's is in force
        import codac

        return codac
    get, set_ = _fenv()
    before = get() if "codac" not in sys.modules else 0  # FE_TONEAREST is 0 everywhere
    try:
        import codac
    except ImportError:
        raise ImportError(
            "deltalib.interval needs the interval library codac 2.x "
            "(pip install 'codac==2.1.2', as pinned in environment/requirements.txt)"
        ) from None
    mode = get()
    _CODAC_MODE.append(mode if mode != before else _FE_UPWARD.get(platform.machine(), mode))
    set_(before)
    return codac


@contextlib.contextmanager
def codac_rounding():
    """Context in which codac's interval arithmetic runs with the rounding it needs.

    Yields the codac module; on exit the caller's rounding mode is restored, so that
    numpy results outside interval computations are bit-for-bit the usual ones.
    """
    codac = require_codac()
    get, set_ = _fenv()
    before = get()
    set_(_CODAC_MODE[0])
    try:
        yield codac
    finally:
        set_(before)


@contextlib.contextmanager
def _nearest_rounding():
    """Round-to-nearest inside an interval computation, for the float computations there
    (the lower bounds of the geometric model): numba compiles a kernel the first time it
    runs and caches it on disk, so a kernel first run under codac's upward rounding would
    be compiled, constants folded, with that rounding and give other numbers ever after."""
    get, set_ = _fenv()
    before = get()
    set_(0)  # FE_TONEAREST
    try:
        yield
    finally:
        set_(before)


def _with_codac_rounding(func):
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with codac_rounding():
            return func(*args, **kwargs)

    return wrapper


def _check_eps(eps_rad) -> float:
    try:
        eps = float(eps_rad)
    except (TypeError, ValueError):
        raise DeltaError(f"actuator error eps_rad={eps_rad!r} is not a number (radians)") from None
    if not math.isfinite(eps) or eps <= 0.0 or eps >= math.pi / 2:
        raise DeltaError(f"actuator error eps_rad={eps_rad!r} must be positive, finite and below "
                         "pi/2 (radians)")
    return eps


def _box_bounds(size, center, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    check_unscaled(geometry, "the interval method")
    center = geometry.home if center is None else center
    corners = box_corners(size, center)  # validates size (> 0, finite) and center
    return corners.min(axis=0), corners.max(axis=0)


def _legs(c):
    """Exact interval constants (cos phi_i, sin phi_i) of the three legs."""
    s3 = c.sqrt(c.Interval(3.0)) / 2.0
    return [(c.Interval(1.0), c.Interval(0.0)), (c.Interval(-0.5), s3), (c.Interval(-0.5), -s3)]


def _leg_coords(c, geometry, X, cos_i, sin_i):
    """u_i, v_i, w_i of eq. 2.1 (see :func:`deltalib.kinematics.leg_coordinates`)."""
    offset = c.Interval(geometry.r) - c.Interval(geometry.R)
    u = X[0] * cos_i + X[1] * sin_i + offset
    v = -X[0] * sin_i + X[1] * cos_i
    return u, v, X[2]


@_with_codac_rounding
@functools.lru_cache(maxsize=64)
def torus_function(geometry: Geometry):
    """codac function P -> (h_1, h_2, h_3), the torus functions of eq. 2.39 (length^4).

    The same expression as :func:`deltalib.workspace.h`, written for interval evaluation.
    """
    c = require_codac()
    A, B = c.Interval(geometry.a), c.Interval(geometry.b)
    X = c.VectorVar(3)
    hs = []
    for cos_i, sin_i in _legs(c):
        u, v, w = _leg_coords(c, geometry, X, cos_i, sin_i)
        s = c.sqr(u) + c.sqr(v) + c.sqr(w) + (c.sqr(A) - c.sqr(B))
        hs.append(c.sqr(s) - 4.0 * c.sqr(A) * (c.sqr(u) + c.sqr(w)))
    return c.AnalyticFunction([X], c.vec(*hs))


@_with_codac_rounding
@functools.lru_cache(maxsize=64)
def ik_function(geometry: Geometry):
    """codac function P -> (h_1, h_2, h_3, theta_11, theta_12, theta_13): eq. 2.39 and the
    inverse kinematics of eqs. 2.6-2.9 (radians) in one evaluation.

    With G = u^2 + v^2 + w^2 + a^2 - b^2, E = 2 a u, F = 2 a w and D = E^2 + F^2 - G^2
    (= -h_i), the roots of eq. 2.9 are t = (F +/- sqrt D) / (G + E).  Their sum is
    2F/(G + E), so for F > 0 the root of smaller |t| -- the branch rule of section 2.2.2
    applied by :func:`deltalib.kinematics.ik` -- is the "-" one, which equals

        t = (G - E) / (F + sqrt D),       theta_1i = 2 atan t.

    This form has a positive denominator wherever z > 0 and D >= 0, so over a box with
    z > 0 on which the enclosure of every h_i is < 0 it is smooth, and its interval
    evaluation encloses the actuated angles that ``ik`` returns at every point of the box.
    (Where the enclosure of D reaches below 0, codac's sqrt keeps only its non-negative
    part: the theta enclosure then holds only for the reachable points of the box, which
    is why callers check the h_i first.)
    """
    c = require_codac()
    A, B = c.Interval(geometry.a), c.Interval(geometry.b)
    X = c.VectorVar(3)
    hs, th = [], []
    for cos_i, sin_i in _legs(c):
        u, v, w = _leg_coords(c, geometry, X, cos_i, sin_i)
        G = c.sqr(u) + c.sqr(v) + c.sqr(w) + (c.sqr(A) - c.sqr(B))
        E = 2.0 * A * u
        F = 2.0 * A * w
        D = c.sqr(E) + c.sqr(F) - c.sqr(G)
        hs.append(-D)
        th.append(2.0 * c.atan((G - E) / (F + c.sqrt(D))))
    return c.AnalyticFunction([X], c.vec(*hs, *th))


@_with_codac_rounding
@functools.lru_cache(maxsize=64)
def jacobian_function(geometry: Geometry):
    """codac function (x, y, z, theta_11, theta_12, theta_13) -> J row by row (9,).

    J = Jp^-1 J_theta (eqs. 2.32-2.38) written, as in :func:`deltalib.kinematics.jacobian`,
    with n_i = (C_i - B_i)/b, C_i - B_i = P + (r - R - a cos theta_1i) e_i - a sin theta_1i z,
    J_theta,ii = a (-sin theta_1i n_i.e_i + cos theta_1i n_i.z) and
    Jp^-1 = [n_2 x n_3, n_3 x n_1, n_1 x n_2] / det Jp.

    P and theta enter as *independent* variables.  At a pose of the robot (P, theta)
    satisfies the loop closure |C_i - B_i| = b and the expression is the Jacobian there;
    elsewhere it is just a function.  Its enclosure over a box P-box x theta-box therefore
    contains the Jacobian at every pose whose position and angles lie in those boxes.
    An enclosure of det Jp containing 0 makes the entries unbounded.
    """
    c = require_codac()
    A, B = c.Interval(geometry.a), c.Interval(geometry.b)
    offset = c.Interval(geometry.r) - c.Interval(geometry.R)
    Y = c.VectorVar(6)
    n, dth = [], []
    for i, (cos_i, sin_i) in enumerate(_legs(c)):
        ct, st = c.cos(Y[3 + i]), c.sin(Y[3 + i])
        radial = offset - A * ct
        ni = ((Y[0] + radial * cos_i) / B, (Y[1] + radial * sin_i) / B, (Y[2] - A * st) / B)
        n.append(ni)
        dth.append(A * (-st * (ni[0] * cos_i + ni[1] * sin_i) + ct * ni[2]))

    def cross(p, q):
        return (p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0])

    cols = [cross(n[1], n[2]), cross(n[2], n[0]), cross(n[0], n[1])]
    det = n[0][0] * cols[0][0] + n[0][1] * cols[0][1] + n[0][2] * cols[0][2]
    entries = [cols[j][i] * dth[j] / det for i in range(3) for j in range(3)]
    return c.AnalyticFunction([Y], c.vec(*entries))


def _ivec(c, lo, hi):
    return c.IntervalVector([[float(l), float(h)] for l, h in zip(lo, hi)])


def _as_array(c, boxes) -> np.ndarray:
    """codac boxes -> array (n, 2, 3) of [lower corner, upper corner]."""
    arr = [[list(b.lb()), list(b.ub())] for b in boxes if not b.is_empty()]
    return np.array(arr, dtype=float).reshape(-1, 2, 3)


def _volume(boxes: np.ndarray) -> float:
    return float(np.prod(boxes[:, 1] - boxes[:, 0], axis=1).sum()) if len(boxes) else 0.0


# --------------------------------------------------------------------------- containment


class BoxPaving(NamedTuple):
    """Result of :func:`certify_box`.

    ``verdict``: ``"inside"`` (every point of the box is proved in W), ``"outside"`` (a
    region of the box is proved outside W) or ``"undecided"`` (no point proved outside,
    but boundary boxes remain at width ``tol``).  ``inner``, ``boundary``, ``outside``:
    the boxes of the paving, arrays (n, 2, 3) of [lower corner, upper corner].
    ``volumes``: their total volumes (inner, boundary, outside), length^3.
    ``witness``: a point of W_P proved outside W (the centre of the largest outside box,
    or, when the part outside W is thinner than ``tol`` and no box could be proved
    outside, a vertex or centre of a boundary box proved outside by
    :func:`proved_outside`), or None.  ``n_boxes``: leaves of the paving.  ``seconds``: wall time of the paving.
    ``lo``, ``hi``: the corners of W_P; ``tol``: the paving's width.
    """

    verdict: str
    inner: np.ndarray
    boundary: np.ndarray
    outside: np.ndarray
    volumes: tuple[float, float, float]
    witness: np.ndarray | None
    n_boxes: int
    seconds: float
    lo: np.ndarray
    hi: np.ndarray
    tol: float


@_with_codac_rounding
def certify_box(geometry: Geometry, size, center=None, *, tol: float = 1.0) -> BoxPaving:
    """Certified answer to "is the box W_P inside the workspace W?" (eqs. 2.39-2.41).

    Set inversion (SIVIA, :cite:`jaulin1993`) with codac's ``sivia``: the box is bisected
    until each sub-box is proved inside W (the interval enclosure of every h_i on it is
    <= 0), proved outside W (some h_i > 0 on all of it), or narrower than ``tol``
    (boundary).  The torus functions are evaluated by codac in its default mode (the
    intersection of the natural and the centred interval extensions, with outward
    rounding), so "proved" holds in real arithmetic.

    Parameters
    ----------
    size : (LX, LY, LZ)
        Edge lengths of W_P.
    center : (x, y, z), default ``geometry.home`` (the case study's centring).
    tol : float
        Width (length unit) below which boxes are not bisected.  It decides how close
        to the boundary of W the paving can go, not whether its answers are right.

    Returns
    -------
    BoxPaving

    Raises
    ------
    InputError
        Bad size, centre or tolerance (e.g. an edge of length zero: an empty box).
    UnreachableError
        The whole box is proved outside W: no point of it can be reached.
    """
    lo, hi = _box_bounds(size, center, geometry)
    tol = float(tol)
    if not math.isfinite(tol) or tol <= 0.0:
        raise InputError(f"paving width tol={tol!r} must be positive and finite (length unit)")
    # boxes of width tol along a boundary as large as 4 times the box's faces, ~1 kB each
    budget.check_grid("the paving of the box", math.ceil(8.0 * float(np.sum((hi - lo) * np.roll(hi - lo, 1)))
                                                          / tol**2), 1000, unit="boxes")
    c = require_codac()
    f = torus_function(geometry)
    y = c.IntervalVector([[-c.oo, 0.0]] * 3)
    start = time.perf_counter()
    paving = c.sivia(_ivec(c, lo, hi), f, y, tol)
    seconds = time.perf_counter() - start
    inner = _as_array(c, paving.boxes(c.PavingInOut.inner))
    boundary = _as_array(c, paving.boxes(c.PavingInOut.bound))
    outside = _as_array(c, paving.boxes(c.PavingInOut.outer_complem))
    volumes = (_volume(inner), _volume(boundary), _volume(outside))
    if not len(inner) and not len(boundary):
        raise UnreachableError(
            f"box {lo.tolist()} .. {hi.tolist()} lies entirely outside the workspace of "
            f"{geometry}: no point of it is reachable"
        )
    witness = None
    if len(outside):
        vols = np.prod(outside[:, 1] - outside[:, 0], axis=1)
        witness = outside[int(np.argmax(vols))].mean(axis=0)
        verdict = "outside"
    elif len(boundary):
        # a region of the complement thinner than tol: try the centre and the corners of
        # the boundary boxes, each a degenerate box on which the interval evaluation can
        # still prove h_i > 0 (largest sampled h first)
        verdict = "undecided"
        signs = np.array([[0, 0, 0]] + [[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        cand = np.where(signs[None, :, :] == 0, boundary[:, None, 0, :], boundary[:, None, 1, :])
        cand[:, 0] = boundary.mean(axis=1)
        cand = cand.reshape(-1, 3)
        order = np.argsort(-h(geometry, cand).max(axis=1))
        for p in cand[order[:64]]:
            if proved_outside(geometry, p):
                witness, verdict = p, "outside"
                break
    else:
        verdict = "inside"
    return BoxPaving(verdict, inner, boundary, outside, volumes, witness,
                     len(inner) + len(boundary) + len(outside), seconds, lo, hi, tol)


@_with_codac_rounding
def proved_outside(geometry: Geometry, point) -> bool:
    """True if the interval evaluation of eq. 2.39 at ``point`` proves some h_i > 0
    (the point is outside W in real arithmetic, not only up to rounding)."""
    c = require_codac()
    p = np.asarray(point, float).reshape(3)
    hv = torus_function(geometry).eval(_ivec(c, p, p))
    return bool(np.any(np.array(hv.lb()) > 0.0))


# --------------------------------------------------------------------------- accuracy


class AccuracyCertificate(NamedTuple):
    """Result of :func:`certify_accuracy`, all per axis (x, y, z), length unit.

    ``upper``: guaranteed upper bounds on max |Delta x|, |Delta y|, |Delta z| over every
    P_0 in W_P and every input in theta_0 +/- eps (the whole cube, not only its corners).
    ``lower``: the largest errors actually found (geometric model, Algorithm 1, at the
    centres of the sub-boxes and the corners of W_P) -- the true maxima lie in
    [lower, upper].  ``worst``: the points P_0 where ``lower`` was found, (3, 3).
    ``converged``: the stopping test of :func:`certify_accuracy` was met (``upper <=
    (1 + rtol) lower`` on every axis, or on the axis nearest its target when targets were
    given).  ``n_boxes``: sub-boxes
    evaluated; ``leaves``: the final sub-boxes (n, 2, 3) with their bounds ``leaf_upper``
    (n, 3).  ``seconds``: wall time.  For a W_P symmetric about y = 0 only its half
    y >= 0 is paved (mirror symmetry, see the code), so ``leaves`` cover that half.
    """

    upper: np.ndarray
    lower: np.ndarray
    worst: np.ndarray
    eps_rad: float
    rtol: float
    converged: bool
    n_boxes: int
    seconds: float
    leaves: np.ndarray
    leaf_upper: np.ndarray


def _sub_box_bound(c, fns, lo, hi, eps, d_guess):
    """Guaranteed bound on the per-axis error over P_0 in [lo, hi] and the input cube.

    Returns ``(U, d, status)``: U (3,) or None, the pose margin used, and
    ``"ok" | "boundary" | "outside" | "singular"``.

    Proof (for one sub-box B).  Let P_0 in B, theta_0 = ik(P_0), and |delta|_inf <= eps.
    1. Theta = theta-part of ik_function(B) + [-eps, eps]^3 is a box containing theta_0 and
       theta_0 + delta, hence the segment theta(t) = theta_0 + t delta, t in [0, 1].
    2. Let B' = B + [-d, d] and M_ij = sup |J_ij| over B' x Theta (interval enclosure of
       :func:`jacobian_function`, finite only if det Jp excludes 0 there).  Let P(t) be the
       pose reached by moving the actuators continuously along theta(t) from P_0.  While
       P(s) stays in B' for s <= t, (P(s), theta(s)) is a regular pose in B' x Theta, the
       motion is smooth (no type II singularity, det Jp != 0), and
       |P_i(t) - P_0i| = |int_0^t (J delta)_i ds| <= t eps sum_j M_ij.
    3. If eps sum_j M_ij < d_i for every i, P(t) can never reach the faces of B', so it
       stays in B' for all t in [0, 1] (continuity) and the bound of 2 holds at t = 1:
       |Delta P_i| <= eps sum_j M_ij = U_i.
    The margin d is found by iteration from ``d_guess``.  Step 1 needs B strictly inside W
    with z > 0 (checked on the enclosure of h_i and z): otherwise status is
    ``"boundary"`` (undecided, bisect) or ``"outside"`` (some h_i > 0 on all of B).
    """
    fik, fJ = fns
    pose = fik.eval(_ivec(c, lo, hi))
    h_lb, h_ub = np.array(pose.lb())[:3], np.array(pose.ub())[:3]
    if np.any(h_lb > 0.0):
        return None, d_guess, "outside"
    if np.any(h_ub >= 0.0):
        return None, d_guess, "boundary"
    theta = pose.subvector(3, 5)
    theta.inflate(float(eps))
    d = np.array(d_guess, float)
    best = None
    for _ in range(4):
        ext = _ivec(c, lo - d, hi + d)
        Jb = fJ.eval(c.cart_prod(ext, theta))
        if Jb.is_unbounded():
            break
        M = np.array(Jb.mag()).reshape(3, 3)
        # eps * row sums, rounded upwards (3 additions and one product: < 5 ulp)
        U = eps * M.sum(axis=1) * (1.0 + 8.0 * _U)
        if np.all(U < d):
            best = (U, d)
            if np.all(d <= 1.5 * U):
                break
            d = 1.2 * U  # a tighter margin gives a tighter enclosure of J
        elif best is not None:
            break
        else:
            d = 1.5 * U
    if best is None:
        return None, np.array(d_guess, float), "singular"
    return best[0], best[1], "ok"


def _check_targets(targets) -> np.ndarray:
    t = np.asarray(targets, float)
    if t.shape != (3,) or not np.all(np.isfinite(t)) or np.any(t <= 0.0):
        raise InputError(f"targets must be three positive lengths (dx, dy, dz); "
                         f"got {np.asarray(targets).tolist()}")
    return t


@_with_codac_rounding
def certify_accuracy(geometry: Geometry, size, center=None, *, eps_rad: float,
                     targets=None, rtol: float = 0.02,
                     max_boxes: int = 20000) -> AccuracyCertificate:
    """Guaranteed per-axis maximum errors over the whole box W_P and the whole input box.

    Branch and bound over sub-boxes of W_P.  On each sub-box the mean-value form gives
    |Delta P_i| <= eps sum_j sup |J_ij|, with J enclosed over every pose the robot can take
    while its actuators move within theta_0 +/- eps (see :func:`_sub_box_bound` for the
    proof).  The sub-box whose bound is furthest above the best error found so far is
    bisected along its longest edge, until the bounds are within ``rtol`` of the errors
    found, or ``max_boxes`` sub-boxes have been evaluated (``converged`` is then False;
    ``upper`` is guaranteed either way).

    Even on a tiny sub-box the bound exceeds the error by a relative O(eps): J is bounded
    over the whole eps-neighbourhood of poses, while the error is an average of J along
    the motion.  ``rtol`` must leave room for that (about 0.5-1.5 % for the case study at
    eps = 0.13 degrees).

    Parameters
    ----------
    size, center : the box W_P, as in :func:`certify_box` (default centre ``geometry.home``).
    eps_rad : float
        Actuator uncertainty +/- eps, radians.
    targets : (dx, dy, dz), optional
        When given, only the axis closest to its target needs to be tight: the search
        stops when max_i upper_i / target_i <= (1 + rtol) max_i lower_i / target_i.
        Without targets, every axis: upper_i <= (1 + rtol) lower_i.
    rtol : float
        Relative gap between guaranteed bound and error found at which to stop.

    Raises
    ------
    InputError
        Bad box (e.g. empty), targets, ``rtol`` or ``max_boxes``; or part of W_P at z <= 0.
    DeltaError
        ``eps_rad`` not in (0, pi/2).
    UnreachableError
        Part of W_P is proved outside W (no error can be bounded there), or the boundary
        of W crosses W_P (boxes touching it cannot be proved regular).
    SingularityError
        No finite enclosure of J near some point of W_P (a type II singularity).
    """
    eps = _check_eps(eps_rad)
    lo, hi = _box_bounds(size, center, geometry)
    weights = None if targets is None else 1.0 / _check_targets(targets)
    rtol = float(rtol)
    if not (math.isfinite(rtol) and rtol > 0.0):
        raise InputError(f"rtol={rtol!r} must be positive and finite")
    if int(max_boxes) < 1:
        raise InputError(f"max_boxes={max_boxes!r} must be at least 1")
    if lo[2] <= 0.0:
        raise InputError(f"box {lo.tolist()} .. {hi.tolist()} reaches z = {lo[2]:g} <= 0: "
                         "W_P must lie below the base (z > 0)")
    budget.check_grid("the branch and bound", int(max_boxes), 4000, unit="boxes")  # a sub-box and its bounds, ~4 kB
    c = require_codac()
    fns = (ik_function(geometry), jacobian_function(geometry))
    start = time.perf_counter()
    # Mirror symmetry: the reflection y -> -y maps the robot onto itself (leg 1 fixed,
    # legs 2 and 3 swapped) and the input cube onto itself, so the error set at (x, -y, z)
    # is the mirror image of the one at (x, y, z) and |Delta x|, |Delta y|, |Delta z| are
    # the same.  For a W_P symmetric about y = 0 the half y >= 0 has the same maxima.
    symmetric = bool(lo[1] == -hi[1])
    if symmetric:
        lo = lo.copy()
        lo[1] = 0.0
    span = hi - lo
    min_width = 1e-9 * float(np.max(span)) + 1e-12 * float(np.max(np.abs(hi)))

    # lower bounds: the geometric model (Algorithm 1) at the 8 corners of W_P, then at
    # the centres of the sub-boxes, evaluated in batches (stale lower bounds only make
    # the priorities larger, never wrong)
    L = np.zeros(3)
    worst = np.zeros((3, 3))
    pending = [p for p in box_corners(span, (lo + hi) / 2)]

    def flush():
        nonlocal L, worst
        if not pending:
            return
        pts = np.array(pending)
        pending.clear()
        with _nearest_rounding():
            e = geometric_error(geometry, pts, eps)
        errs = np.stack([np.asarray(e.dx), np.asarray(e.dy), np.asarray(e.dz)], axis=1)
        k = np.argmax(errs, axis=0)
        v = errs[k, [0, 1, 2]]
        better = v > L
        L = np.where(better, v, L)
        worst = np.where(better[:, None], pts[k], worst)

    flush()

    def priority(U):
        if weights is None:
            return float(np.max(U / np.maximum(L, 1e-300)))
        return float(np.max(U * weights) / max(float(np.max(L * weights)), 1e-300))

    heap, count, n_boxes = [], 0, 0

    def push(blo, bhi, d_guess):
        nonlocal count, n_boxes
        n_boxes += 1
        U, d, status = _sub_box_bound(c, fns, blo, bhi, eps, d_guess)
        if status == "outside":
            raise UnreachableError(
                f"part of W_P is outside the workspace of {geometry}: the sub-box "
                f"{blo.tolist()} .. {bhi.tolist()} is proved unreachable (some h_i > 0 on it)")
        mid = (blo + bhi) / 2
        if status != "ok" and float(np.max(bhi - blo)) < min_width:
            if status == "boundary":
                raise UnreachableError(
                    f"W_P touches the boundary of the workspace of {geometry} near "
                    f"{mid.tolist()}: no bound can be proved there (a type I singularity: a leg "
                    "stretched or folded, or a distal link along its motor axis)")
            raise SingularityError(
                f"no finite enclosure of J near {mid.tolist()} for {geometry}: "
                "a type II singularity in or next to W_P")
        if status == "ok":
            pending.append(mid)
            if len(pending) >= 64:
                flush()
        Ub = U if status == "ok" else np.full(3, np.inf)
        heapq.heappush(heap, (-priority(Ub), count, blo, bhi, Ub, d))
        count += 1

    push(lo.copy(), hi.copy(), np.full(3, 1e-3 * float(np.max(span))))
    converged = False
    while True:
        negp, k, blo, bhi, Ub, d = heapq.heappop(heap)
        p = priority(Ub)  # L only grows: stored priorities are upper bounds
        if heap and p < -heap[0][0]:
            heapq.heappush(heap, (-p, k, blo, bhi, Ub, d))
            continue
        if p <= 1.0 + rtol and pending:
            flush()  # decide on up-to-date lower bounds
            heapq.heappush(heap, (-priority(Ub), k, blo, bhi, Ub, d))
            continue
        if p <= 1.0 + rtol or n_boxes + 2 > max_boxes:
            converged = p <= 1.0 + rtol
            heapq.heappush(heap, (-p, k, blo, bhi, Ub, d))
            break
        axis = int(np.argmax(bhi - blo))
        cut = 0.5 * (blo[axis] + bhi[axis])
        left_hi, right_lo = bhi.copy(), blo.copy()
        left_hi[axis] = cut
        right_lo[axis] = cut
        push(blo, left_hi, d)
        push(right_lo, bhi, d)
    flush()

    leaves = np.array([[item[2], item[3]] for item in heap])
    leaf_upper = np.array([item[4] for item in heap])
    upper = leaf_upper.max(axis=0)
    return AccuracyCertificate(upper, L, worst, eps, rtol, converged, n_boxes,
                               time.perf_counter() - start, leaves, leaf_upper)


class EpsCertificate(NamedTuple):
    """Result of :func:`certified_eps`.

    ``eps_certified``: the largest eps (radians) for which the targets are proved met
    over all of W_P and the whole input box, by this bound.  ``eps_trial``: the eps at
    which J was enclosed.  ``refuted``: True when errors found at ``eps_trial`` already
    exceed a target (so ``eps_trial`` itself is proved too large; the true eps_d is below
    it).  ``certificate``: the :class:`AccuracyCertificate` at ``eps_trial``.
    """

    eps_certified: float
    eps_trial: float
    targets: np.ndarray
    refuted: bool
    certificate: AccuracyCertificate


@_with_codac_rounding
def certified_eps(geometry: Geometry, size, center=None, *, targets, eps_trial: float,
                  rtol: float = 0.01, max_boxes: int = 20000) -> EpsCertificate:
    """Largest actuator error eps for which the per-axis targets are guaranteed.

    Runs :func:`certify_accuracy` once at ``eps_trial`` (typically the Level 2 eps_d of a
    grid).  Its bounds are U_i = eps_trial S_i with S_i a sum of sup |J_ij| over every pose
    reachable with inputs within +/- eps_trial.  For any eps <= eps_trial those poses are a
    subset, so eps S_i still bounds the error, and

        eps_certified = min(eps_trial, min_i target_i / S_i)

    is proved to meet every target.  The true largest eps (over the continuum) lies in
    [eps_certified, ...]; when ``refuted`` is True it also lies below ``eps_trial``,
    because the true maximum error is non-decreasing in eps (the input cubes are nested).

    Parameters
    ----------
    targets : (dx, dy, dz)
        Per-axis error targets, length unit, positive (Table 6-1: 0.175, 0.175, 0.200 cm).
    eps_trial : float
        Radians.
    """
    t = _check_targets(targets)
    cert = certify_accuracy(geometry, size, center, eps_rad=eps_trial, targets=t, rtol=rtol,
                            max_boxes=max_boxes)
    S = cert.upper / cert.eps_rad
    # round the quotient down so that eps_certified * S_i <= target_i holds exactly
    eps_c = min(cert.eps_rad, float(np.min(t / S)) * (1.0 - 4.0 * _U))
    # refuted only by a margin far above the rounding of the float geometric model
    return EpsCertificate(eps_c, cert.eps_rad, t, bool(np.any(cert.lower > t * (1.0 + 1e-9))), cert)
