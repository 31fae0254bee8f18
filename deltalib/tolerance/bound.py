"""A guaranteed upper bound of the raw pose error over the tolerance box, by interval
analysis (codac): what is *proved* about a toleranced robot, where
:func:`deltalib.tolerance.worst_case` says what is *found*.

The bound covers every parameter class (lengths, base-joint angles, actuator errors,
joint heights, axis tilts, platform-joint angles) around any reference robot, at a
point or over every point of a box W_P.  It bounds the raw error e(P, q); the error
after homing has no certified bound here (its two terms would only add up).

Proof (:func:`_sub_box_bound`).  Take P_0 in a sub-box, t_0 the reference robot's true
arm angles there and a deviation q with |q_j| <= t_j.  Along q(s) = s q, s in [0, 1], the
built pose P(s) starts at P_0 (e = 0 at s = 0) and moves with dP/ds = Jp^-1 l(s),
l_i = sum_p k_ip q_ip (the leg factors of :func:`deltalib.tolerance.leg_factors`), as long
as det Jp != 0.  If (P(s), t_0 + s dtheta0, s q) stays in the enclosure box X =
([lo, hi] + [-d, d]) x (t_ref([lo, hi]) + [-eps, eps]) x tolerance box, then
|l_i(s)| <= sigma_i = sum_p sup|k_ip| t_ip and |e_k| <= sum_i sup|Jinv_ki| sigma_i = U_k.
U < d then proves that P(s) never reaches the faces of the widened box, so the bound
holds at s = 1 (continuity); a finite enclosure of Jp^-1 excludes det Jp = 0.  For the
overall error, e = mid(Jinv) L + (Jinv - mid) l integrated, L in [-sigma, sigma]: |e| <=
max over the 8 sign vertices of |mid(Jinv) (s sigma)| + |rad(Jinv) sigma|.

Two sets of interval expressions implement it: for a nominal robot (a drawing)
toleranced only in a, b, R, r, phi and theta0, those of the drawing (the inverse
kinematics of :func:`deltalib.interval.ik_function` and the sensitivity of
:func:`_interval_sensitivity`); otherwise the robot model's own
(:func:`_robot_functions`), with every parameter of the reference robot and of the
deviation.  The second also checks that the inverse kinematics' root formula is the
branch the library takes (its F > 0 over the box).
"""

from __future__ import annotations

import heapq
import math
import time
from typing import NamedTuple

import numpy as np

from .. import budget as _budget
from .. import interrupt
from ..errors import DeltaError, InputError, SingularityError, UnreachableError
from ..geometry import as_points
from ..workspace import box_corners
from .estimators import Estimate, worst_case
from .model import CLASSIC, LEG_SIGNS, check_tolerances, reference

__all__ = ["Certificate", "certified"]


class Certificate(NamedTuple):
    """Result of :func:`certified`.

    ``upper``: guaranteed upper bounds (dx, dy, dz, overall) over every point of the
    region and every deviation of the tolerance box.  ``lower``: the largest errors
    actually found (:func:`deltalib.tolerance.worst_case` at the sub-box centres and
    corners), so the true maxima lie in [lower, upper].  ``n_boxes``: sub-boxes of the
    region evaluated; ``converged``: every bound within ``rtol`` of ``lower``;
    ``seconds``: wall time; ``snapshots``: {budget: Certificate}, the certificate that
    the same branch and bound gives with ``max_boxes`` = budget, for each budget asked of
    :func:`certified` (``seconds`` the time it took to reach it within this run).
    """

    upper: Estimate
    lower: Estimate
    n_boxes: int
    converged: bool
    seconds: float
    snapshots: dict = {}


# --------------------------------------------------------------------------- expressions
def _interval_sensitivity(geometry):
    """codac functions of (x, y, z, theta_1..3, q_1..15): Jp^-1 row by row (9), and the
    leg factors k (3 x 5, split 10 + 5), without their b column (k_b = 1 exactly), for a
    drawing toleranced in (a, b, R, r, phi) per leg (q in that order, parameter-major).

    The expressions of the leg factors with P, theta (the actual actuated angles) and
    the 15 geometric deviations as independent variables: at a built pose it is the
    sensitivity there; its enclosure over a box contains it at every pose in the box."""
    from ..interval import require_codac

    c = require_codac()
    a0, b0, R0, r0 = (c.Interval(v) for v in (geometry.a, geometry.b, geometry.R, geometry.r))
    s3 = c.sqrt(c.Interval(3.0)) / 2.0
    legs = [(c.Interval(1.0), c.Interval(0.0)), (c.Interval(-0.5), s3), (c.Interval(-0.5), -s3)]
    Y = c.VectorVar(21)
    n, ks = [], []
    for i, (ci, si) in enumerate(legs):
        a, b, R, r = a0 + Y[6 + i], b0 + Y[9 + i], R0 + Y[12 + i], r0 + Y[15 + i]
        cp, sp = c.cos(Y[18 + i]), c.sin(Y[18 + i])
        ex, ey = cp * ci - sp * si, cp * si + sp * ci        # e_i = E_i rotated by dphi_i
        px, py = -sp * ci - cp * si, -sp * si + cp * ci      # d e_i / d phi_i
        ct, st = c.cos(Y[3 + i]), c.sin(Y[3 + i])
        radial = R + a * ct
        S = (radial * ex - r * ci, radial * ey - r * si, a * st)
        ni = ((Y[0] - S[0]) / b, (Y[1] - S[1]) / b, (Y[2] - S[2]) / b)
        ne = ni[0] * ex + ni[1] * ey
        n.append(ni)
        ks += [ct * ne + st * ni[2], ne, -(ni[0] * ci + ni[1] * si),
               radial * (ni[0] * px + ni[1] * py), a * (-st * ne + ct * ni[2])]  # k_b = 1 exactly
    entries = _jinv_entries(n)
    # codac's vec takes at most 10 entries: three functions of the same variables
    return (c.AnalyticFunction([Y], c.vec(*entries)), c.AnalyticFunction([Y], c.vec(*ks[:10])),
            c.AnalyticFunction([Y], c.vec(*ks[10:])))


def _jinv_entries(n):
    def cross(p, w):
        return (p[1] * w[2] - p[2] * w[1], p[2] * w[0] - p[0] * w[2], p[0] * w[1] - p[1] * w[0])

    cols = [cross(n[1], n[2]), cross(n[2], n[0]), cross(n[0], n[1])]
    det = n[0][0] * cols[0][0] + n[0][1] * cols[0][1] + n[0][2] * cols[0][2]
    return [cols[j][row] / det for row in range(3) for j in range(3)]


#: The kinds of the robot model's variables (deltalib.robot.PARAMETERS indices), in
#: the order of :func:`_robot_functions`' deviations: R, phi, h, tilt_radial,
#: tilt_vertical, a, b, r, psi, hp (theta0 enters through the arm angle).
_GENERAL_KINDS = (0, 1, 2, 3, 4, 5, 7, 8, 9, 10)
#: The kinds of the leg factors it returns: R, phi, h, tilt_radial, tilt_vertical, a,
#: theta0, r, psi, hp (k_b = 1 exactly).
_FACTOR_KINDS = (0, 1, 2, 3, 4, 5, 6, 8, 9, 10)


def _robot_functions(ref):
    """codac functions of the robot model for the reference ``ref``:

    * P (3) -> (h_1..3, t_1..3, F_1..3): the discriminants' negatives -D_i (< 0 inside
      the workspace), the true arm angles of the reference robot (the half-angle root
      t = (G - E) / (F + sqrt D), which is the library's branch where F > 0) and F_i;
    * Y = (x, y, z, t_1..3, dq) with dq the deviations of (R, phi, h, tilt_radial,
      tilt_vertical, a, b, r, psi, hp) x legs (30, parameter-major) -> Jp^-1 (9), and one
      function per leg -> its 10 leg factors (R, phi, h, tilt_radial, tilt_vertical, a,
      theta0, r, psi, hp).

    The reference's cosines and sines are those of :attr:`deltalib.robot.Robot.legs`, a
    built robot's angles the reference's turned by the deviation (as
    :mod:`deltalib.tolerance` computes them), so that a zero deviation is the reference
    exactly."""
    from ..interval import require_codac

    c = require_codac()
    I = c.Interval
    base, trig = ref.base, ref.trig

    def const(x):
        return I(float(x))

    X = c.VectorVar(3)
    hs, ts, Fs = [], [], []
    for i in range(3):
        R, h, a, b, r, hp = (const(base[3 * k + i]) for k in (0, 2, 5, 7, 8, 10))
        cp, sp, cu, su, ct, st, cq, sq = (const(trig[i, j]) for j in range(8))
        D = (R * cp - r * cq, R * sp - r * sq, h - hp)
        d = (X[0] - D[0], X[1] - D[1], X[2] - D[2])
        uu = d[0] * cu + d[1] * su
        vv = d[0] * (-(ct * su)) + d[1] * (ct * cu) + d[2] * st
        ww = d[0] * (st * su) + d[1] * (-(st * cu)) + d[2] * ct
        G = c.sqr(uu) + c.sqr(vv) + c.sqr(ww) + (c.sqr(a) - c.sqr(b))
        E = 2.0 * a * uu
        F = 2.0 * a * ww
        Dd = c.sqr(E) + c.sqr(F) - c.sqr(G)
        hs.append(-Dd)
        ts.append(2.0 * c.atan((G - E) / (F + c.sqrt(Dd))))
        Fs.append(F)
    fik = c.AnalyticFunction([X], c.vec(*hs, *ts, *Fs))

    Y = c.VectorVar(36)

    def dev(kind, i):
        return Y[6 + 3 * _GENERAL_KINDS.index(kind) + i]

    def turned(cv, sv, d):
        cd, sd = c.cos(d), c.sin(d)
        return cv * cd - sv * sd, sv * cd + cv * sd

    n, legs = [], []
    for i in range(3):
        R = const(base[i]) + dev(0, i)
        h = const(base[6 + i]) + dev(2, i)
        a = const(base[15 + i]) + dev(5, i)
        b = const(base[21 + i]) + dev(7, i)
        r = const(base[24 + i]) + dev(8, i)
        hp = const(base[30 + i]) + dev(10, i)
        cp, sp = turned(const(trig[i, 0]), const(trig[i, 1]), dev(1, i))
        cu, su = turned(const(trig[i, 2]), const(trig[i, 3]), dev(1, i) + dev(4, i))
        ct, st = turned(const(trig[i, 4]), const(trig[i, 5]), dev(3, i))
        cq, sq = turned(const(trig[i, 6]), const(trig[i, 7]), dev(9, i))
        cs, sn = c.cos(Y[3 + i]), c.sin(Y[3 + i])
        S = (R * cp - r * cq + a * (cs * cu + sn * (st * su)),
             R * sp - r * sq + a * (cs * su - sn * (st * cu)),
             h - hp + a * (sn * ct))
        ni = ((Y[0] - S[0]) / b, (Y[1] - S[1]) / b, (Y[2] - S[2]) / b)
        n.append(ni)
        nu = ni[0] * cu + ni[1] * su
        nf = -(ni[0] * su) + ni[1] * cu
        nw = ni[0] * (st * su) - ni[1] * (st * cu) + ni[2] * ct
        turn = a * (cs * nf + sn * (st * nu))
        legs.append(c.AnalyticFunction([Y], c.vec(
            ni[0] * cp + ni[1] * sp,                       # R
            R * (-(ni[0] * sp) + ni[1] * cp) + turn,       # phi
            ni[2],                                         # h
            a * sn * (-(st * ni[2]) - ct * nf),            # tilt_radial
            turn,                                          # tilt_vertical
            cs * nu + sn * nw,                             # a
            a * (-(sn * nu) + cs * nw),                    # theta0
            -(ni[0] * cq + ni[1] * sq),                    # r
            -(r * (-(ni[0] * sq) + ni[1] * cq)),           # psi
            -ni[2])))                                      # hp
    fJ = c.AnalyticFunction([Y], c.vec(*_jinv_entries(n)))
    return fik, fJ, legs


_CACHE: dict = {}


def _functions(ref, classic: bool):
    """The interval functions for ``ref`` (cached per reference robot)."""
    from ..interval import ik_function

    key = ("classic", ref.drawing) if classic else ("robot", ref.base.tobytes(), ref.trig.tobytes())
    if key not in _CACHE:
        from ..interval import codac_rounding

        with codac_rounding():
            _CACHE[key] = ((ik_function(ref.drawing), _interval_sensitivity(ref.drawing)) if classic
                           else _robot_functions(ref))
    return _CACHE[key]


# --------------------------------------------------------------------------- one sub-box
def _widen_loop(c, make_X, eval_sens, lo, hi, d_guess):
    """The margin iteration of :func:`_sub_box_bound`: ``make_X(d)`` the enclosure box for
    the margin d, ``eval_sens(X)`` -> (Jl, Ju (3, 3), sigma (3,)) or None (unbounded)."""
    d = np.array(d_guess, float)
    best, unbounded = None, False
    for _ in range(8):
        out = eval_sens(make_X(d))
        if out is None:
            unbounded = True
            break
        Jl, Ju, sigma = out
        mag = np.maximum(np.abs(Jl), np.abs(Ju))
        U = (mag @ sigma) * (1.0 + 32 * 2.0**-53)
        if np.all(U < d):
            mid = 0.5 * (Jl + Ju)
            rad = np.maximum(Ju - mid, mid - Jl)
            moves = (LEG_SIGNS * sigma) @ mid.T
            ov = (np.sqrt((moves**2).sum(axis=1)).max() + np.linalg.norm(rad @ sigma)) * (1.0 + 1e-12)
            ov = min(ov, float(np.sqrt(U @ U)) * (1.0 + 1e-12))
            best = (np.append(U, ov), d)
            if np.all(d <= 1.5 * U):
                break
            d = 1.2 * U
        elif best is not None:
            break
        else:
            d = 1.5 * U + 1e-12
    if best is None:
        return None, np.array(d_guess, float), "singular" if unbounded else "loose"
    return best[0], best[1], "ok"


def _sub_box_bound(c, fns, lo, hi, t, d_guess, classic: bool):
    """Guaranteed (dx, dy, dz, overall) over P_0 in [lo, hi] and the tolerance box t (33,)
    (the module's proof).  Returns (bound (4,) or None, margin, status), status "ok",
    "outside", "boundary" (not proved inside W, or not on the library's branch),
    "singular" (no finite enclosure) or "loose" (U < d never holds)."""
    box = c.IntervalVector([[float(a), float(b)] for a, b in zip(lo, hi)])
    if classic:
        fik, fS = fns
        t18 = t[CLASSIC]
        pose = fik.eval(box)
        h_lb, h_ub = np.array(pose.lb())[:3], np.array(pose.ub())[:3]
        if np.any(h_lb > 0.0):
            return None, d_guess, "outside"
        if np.any(h_ub >= 0.0) or lo[2] <= 0.0:
            return None, d_guess, "boundary"
        th_lb = np.array(pose.lb())[3:] - t18[15:]
        th_ub = np.array(pose.ub())[3:] + t18[15:]
        dev = [[-float(v), float(v)] for v in t18[:15]]

        def make_X(d):
            return c.IntervalVector([[float(a - m), float(b + m)] for a, b, m in zip(lo, hi, d)]
                                    + [[float(a), float(b)] for a, b in zip(th_lb, th_ub)] + dev)

        def eval_sens(X):
            outs = [f.eval(c.EvalMode.DEFAULT, X) for f in fS]
            if any(o.is_unbounded() for o in outs):
                return None
            lb = np.concatenate([np.array(o.lb()) for o in outs])
            ub = np.concatenate([np.array(o.ub()) for o in outs])
            kmag = np.insert(np.maximum(np.abs(lb[9:]), np.abs(ub[9:])).reshape(3, 5), 1, 1.0, axis=1)
            sigma = np.einsum("ij,ji->i", kmag, t18.reshape(6, 3)) * (1.0 + 32 * 2.0**-53)
            return lb[:9].reshape(3, 3), ub[:9].reshape(3, 3), sigma

        return _widen_loop(c, make_X, eval_sens, lo, hi, d_guess)
    fik, fJ, flegs = fns
    pose = fik.eval(box)
    lb, ub = np.array(pose.lb()), np.array(pose.ub())
    if np.any(lb[:3] > 0.0):
        return None, d_guess, "outside"
    if np.any(ub[:3] >= 0.0) or np.any(lb[6:9] <= 0.0):
        return None, d_guess, "boundary"
    eps = t[18:21]
    th_lb, th_ub = lb[3:6] - eps, ub[3:6] + eps
    dev = [[-float(t[3 * k + i]), float(t[3 * k + i])] for k in _GENERAL_KINDS for i in range(3)]
    tk = t.reshape(11, 3)

    def make_X(d):
        return c.IntervalVector([[float(a - m), float(b + m)] for a, b, m in zip(lo, hi, d)]
                                + [[float(a), float(b)] for a, b in zip(th_lb, th_ub)] + dev)

    def eval_sens(X):
        J = fJ.eval(c.EvalMode.DEFAULT, X)
        legs = [f.eval(c.EvalMode.DEFAULT, X) for f in flegs]
        if J.is_unbounded() or any(o.is_unbounded() for o in legs):
            return None
        sigma = np.empty(3)
        for i, o in enumerate(legs):
            kmag = np.maximum(np.abs(np.array(o.lb())), np.abs(np.array(o.ub())))
            sigma[i] = float(kmag @ tk[list(_FACTOR_KINDS), i]) + tk[7, i]  # k_b = 1
        sigma *= 1.0 + 64 * 2.0**-53
        return np.array(J.lb()).reshape(3, 3), np.array(J.ub()).reshape(3, 3), sigma

    return _widen_loop(c, make_X, eval_sens, lo, hi, d_guess)


# --------------------------------------------------------------------------- the bound
def certified(model, tol, *, point=None, box=None, center=None, rtol: float = 0.05,
              max_boxes: int = 400, progress=None, snapshots=()) -> Certificate:
    """Guaranteed upper bound on the raw errors over the tolerance box, with codac.

    ``model``: a Geometry (its nominal robot) or a Robot; ``tol`` (33,), any classes.
    Give either ``point`` (x, y, z) or ``box`` (LX, LY, LZ) with ``center`` (default:
    home).  The bound is the mean-value form of the module's proof.  Over a box W_P, a
    branch and bound bisects the sub-box whose bound is furthest above the largest error
    found (:func:`deltalib.tolerance.worst_case` at sub-box centres), starting from
    sub-boxes no wider than b / 6, until every bound is within ``rtol`` of it or
    ``max_boxes`` sub-boxes have been evaluated (``converged`` False; the bound is
    guaranteed either way).  ``progress(n, max_boxes)``, when given, is called after
    each bisection with the sub-boxes evaluated so far, and once at the end as
    ``progress(n, n)``.  ``snapshots``: budgets below ``max_boxes`` at which to keep the
    certificate too (:attr:`Certificate.snapshots`): the branch and bound is deterministic
    and its first steps do not depend on the budget, so one run gives the certificates
    of several budgets at the cost of the largest.

    Raises :class:`~deltalib.errors.UnreachableError` when part of the region is not
    proved inside W, :class:`~deltalib.errors.SingularityError` when J cannot be enclosed
    finitely.
    """
    from ..interval import codac_rounding, require_codac

    ref = reference(model)
    t = check_tolerances(ref, tol)
    if (point is None) == (box is None):
        raise InputError("certified needs exactly one of point=(x, y, z) or box=(LX, LY, LZ)")
    rtol = float(rtol)
    if not (math.isfinite(rtol) and rtol > 0):
        raise InputError(f"rtol={rtol!r} must be positive and finite")
    if int(max_boxes) < 1:
        raise InputError(f"max_boxes={max_boxes!r} must be at least 1")
    try:
        wanted = sorted({int(s) for s in snapshots})
    except (TypeError, ValueError):
        raise InputError(f"snapshots={snapshots!r} must be budgets of sub-boxes (integers)") from None
    if wanted and (wanted[0] < 1 or wanted[-1] > int(max_boxes)):
        raise InputError(f"snapshots={snapshots!r} must lie between 1 and max_boxes = {max_boxes}")
    taken: dict = {}
    if box is not None:  # a leaf of the branch and bound: corners, bounds, deviation (~1 kB)
        _budget.check_grid("the certified bound's branch and bound", int(max_boxes), 1000, unit="boxes")
    if point is not None:
        p = as_points(point, "point")
        if p.shape != (3,):
            raise InputError(f"point must be one point (x, y, z); got shape {p.shape}")
        ref.ik(p)  # unreachable raises by name
        lo, hi = p.copy(), p.copy()
    else:
        corners = box_corners(box, ref.home if center is None else center)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
    classic = ref.nominal and not np.any(np.delete(t, CLASSIC))
    start = time.perf_counter()
    # Mirror symmetry: y -> -y maps a nominal robot onto itself (leg 1 fixed, legs 2 and 3
    # swapped) and a deviation q onto q' (the lengths, heights and actuator errors of legs
    # 2 and 3 swapped, the angles about z and the tilts turned the other way); e_x, e_z
    # keep their values and e_y changes sign.  When the tolerance box maps onto itself
    # (legs 2 and 3 with the same tolerances) the maxima over a box symmetric about y = 0
    # are those over its half y >= 0.
    swap = np.array([0, 2, 1])
    t_legs = t.reshape(11, 3)
    if (box is not None and ref.nominal and lo[1] == -hi[1]
            and np.array_equal(t_legs, t_legs[:, swap])):
        lo = lo.copy()
        lo[1] = 0.0
    # lower bounds: the worst case at the corners (or the point)
    pts = box_corners(hi - lo, (lo + hi) / 2) if box is not None else lo[None]
    L = worst_case(ref, pts, t).estimate.array().max(axis=0)
    span = hi - lo
    fns = _functions(ref, classic)
    c = require_codac()
    # the leaves in a heap on their ratio U / L (largest first, then the oldest, as a scan of
    # the leaves in order would pick); a key computed with an earlier L is never below the
    # leaf's ratio now, since L only grows, so the top is re-keyed until its key is current
    leaves, n_boxes = [], 0
    pending = []
    b_min = float(np.min(ref.robot.b))

    def ratio(U):
        return float(np.max(U / np.maximum(L, 1e-300)))

    # the branch and bound: interval evaluations under codac's rounding only
    def bound(blo, bhi, d_guess):
        nonlocal n_boxes
        interrupt.check()  # a safe point: before each sub-box's interval evaluation
        n_boxes += 1
        with codac_rounding():
            U, d, status = _sub_box_bound(c, fns, blo, bhi, t, d_guess, classic)
        if status == "outside":
            raise UnreachableError(f"part of the region {blo.tolist()} .. {bhi.tolist()} is proved outside "
                                   f"the workspace of {ref}")
        if status != "ok":
            if float(np.max(bhi - blo)) <= 1e-9 * max(1.0, float(np.max(np.abs(bhi)))):
                if status == "boundary":
                    raise UnreachableError(f"the region near {((blo + bhi) / 2).tolist()} touches the boundary "
                                           f"of the workspace of {ref} (or z <= 0): no bound can be proved")
                if status == "loose":
                    raise DeltaError(f"the certified bound does not close near {((blo + bhi) / 2).tolist()} "
                                     f"for {ref}: the tolerances are too large for its mean-value form "
                                     "(the motion they allow leaves every enclosure tried)")
                raise SingularityError(f"no finite enclosure of Jp^-1 near {((blo + bhi) / 2).tolist()} for "
                                       f"{ref} with these tolerances (a type II singularity nearby, or tolerances "
                                       "too large for the enclosure)")
            U = np.full(4, np.inf)
        else:
            pending.append((blo + bhi) / 2)
        heapq.heappush(leaves, (-ratio(U), n_boxes, blo, bhi, U, d))

    # start from sub-boxes no wider than b / 6: over wider ones the enclosure of Jp^-1 is
    # rarely finite, and splitting down to this width would spend the budget
    counts = np.maximum(1, np.ceil(span / (b_min / 6.0))).astype(int)
    if int(np.prod(counts)) + 2 > max_boxes:
        counts = np.ones(3, int)
    if wanted and int(np.prod(counts)) > 1 and int(np.prod(counts)) + 2 > wanted[0]:
        raise InputError(f"snapshots={snapshots!r}: a budget below {int(np.prod(counts)) + 2} sub-boxes "
                         f"starts from another subdivision of the box than max_boxes = {max_boxes}; ask "
                         "budgets of at least that")
    d0 = 1.5 * L[:3] + 1e-9 * max(1.0, float(np.max(span)))
    edges = [np.linspace(lo[k], hi[k], counts[k] + 1) for k in range(3)]
    for i in range(counts[0]):
        for j in range(counts[1]):
            for k in range(counts[2]):
                blo = np.array([edges[0][i], edges[1][j], edges[2][k]])
                bhi = np.array([edges[0][i + 1], edges[1][j + 1], edges[2][k + 1]])
                bound(blo, bhi, d0)
    converged = False

    def snapshot(done):
        up = np.max([leaf[4] for leaf in leaves], axis=0)
        return Certificate(Estimate(*up), Estimate(*L), n_boxes, done, time.perf_counter() - start)

    while True:
        if pending:
            wc = worst_case(ref, np.array(pending), t).estimate.array().max(axis=0)
            pending.clear()
            L = np.maximum(L, wc)
        while True:
            key, seq, blo, bhi, U, d = leaves[0]
            now = ratio(U)
            if now == -key:
                break
            heapq.heapreplace(leaves, (-now, seq, blo, bhi, U, d))
        if now <= 1.0 + rtol:
            converged = True
            break
        for s in wanted:  # a run with this budget would stop here
            if s not in taken and (n_boxes + 2 > s or box is None):
                taken[s] = snapshot(False)
        if n_boxes + 2 > max_boxes or box is None:
            break
        heapq.heappop(leaves)
        axis = int(np.argmax(bhi - blo))
        cut = 0.5 * (blo[axis] + bhi[axis])
        left_hi, right_lo = bhi.copy(), blo.copy()
        left_hi[axis] = cut
        right_lo[axis] = cut
        bound(blo, left_hi, d)
        bound(right_lo, bhi, d)
        if progress is not None:
            progress(n_boxes, max_boxes)
    if progress is not None:
        progress(n_boxes, n_boxes)
    upper = np.max([leaf[4] for leaf in leaves], axis=0)
    if not np.all(np.isfinite(upper)):
        raise SingularityError(f"no finite bound for {ref} with these tolerances within "
                               f"{max_boxes} sub-boxes (the enclosure of Jp^-1 over the largest ones is "
                               "unbounded): allow more sub-boxes")
    final = Certificate(Estimate(*upper), Estimate(*L), n_boxes, converged, time.perf_counter() - start)
    for s in wanted:  # budgets the run did not stop at (it converged first, or the largest)
        taken.setdefault(s, final)
    for s, c in taken.items():
        if not np.all(np.isfinite(c.upper.array())):
            raise SingularityError(f"no finite bound for {ref} with these tolerances within {s} sub-boxes "
                                   "(the enclosure of Jp^-1 over the largest ones is unbounded): allow more "
                                   "sub-boxes, or ask no snapshot at that budget")
    return final._replace(snapshots={s: taken[s] for s in wanted})
