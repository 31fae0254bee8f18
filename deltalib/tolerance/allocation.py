"""Tolerance allocation: a tolerance per parameter class, at the least cost that meets the
accuracy targets over W_P.

With a cost w_c / T_c for the tolerance T_c of class c (a tighter tolerance costs more),
the first-order errors per axis are linear in the tolerances: at every grid point P and
axis k, sum_c a_c(P, k) T_c + f(P, k) <= D_k, with a_c(P, k) = sum over the entries j of
class c of |de_k/dq_j| and f the fixed classes' part.  Minimising sum_c w_c / T_c under
these linear constraints is a convex problem (a geometric program); :func:`allocate`
solves it by a log-barrier Newton method in log T, which also gives Lagrange multipliers
and with them a lower bound of the optimal cost (the dual function), so that the answer
comes with a certificate: its cost is within ``gap`` of the optimum of the first-order
problem.  The allocation is then checked with the worst case
(:func:`deltalib.tolerance.worst_case`) over the grid and, where a target is missed (the
errors grow slightly faster than linearly), every allocated tolerance is shrunk by the
same factor until the targets hold (Brent's method).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import optimize

from .. import casestudy
from ..errors import DeltaError, InputError
from ..geometry import as_points
from .allowable import DEFAULT_GRID, prescribed_points
from .estimators import worst_case
from .model import (ANGULAR_CLASSES, CLASSES, _nominal_sensitivity, check_tolerances, class_mask,
                    class_tolerances, home_point, reference)

__all__ = ["Allocation", "DEFAULT_COSTS", "allocate", "solve_allocation"]

#: The default costs: 1 per class with lengths in the robot's unit and angles in degrees
#: (the command line's units), i.e. pi / 180 per radian for the angular classes; every
#: class but the actuators' (eps, which the thesis's Level 2 allocates).
DEFAULT_COSTS = {c: (math.pi / 180.0 if c in ANGULAR_CLASSES else 1.0) for c in CLASSES if c != "eps"}
_AXES = ("x", "y", "z")


class Allocation(NamedTuple):
    """Result of :func:`allocate` (tolerances in the robot's unit and radians).

    ``tolerances``: {class: T}, the allocation after the worst-case check;
    ``linear``: {class: T}, the optimum of the first-order problem; ``shrink``: the factor
    (<= 1) that took one to the other; ``cost`` and ``linear_cost``: sum_c w_c / T_c of
    each; ``dual_bound``: a lower bound of the first-order optimum's cost (from the
    multipliers), so ``linear_cost - dual_bound`` certifies its optimality; ``errors``:
    the worst-case (dx, dy, dz) over the grid at ``tolerances``; ``binding``: the axes
    whose constraints hold with equality at the first-order optimum, with their
    multipliers' share; ``costs``: the weights used."""

    tolerances: dict
    linear: dict
    shrink: float
    cost: float
    linear_cost: float
    dual_bound: float
    errors: tuple
    binding: dict
    costs: dict


def solve_allocation(B, w, *, gap_rtol: float = 1e-9, max_newton: int = 100):
    """The optimum of min sum_c w_c / T_c subject to B T <= 1 (rows of B >= 0), T > 0.

    1. A log-barrier Newton method in y = log T (the problem is convex there: the
       objective sum w e^-y and the constraints b . e^y - 1 are convex): for t = t_0,
       10 t_0, ... the minimiser of t f(y) - sum_r log(1 - b_r . e^y), until the duality
       gap R / t is below ``gap_rtol`` of the cost.
    2. The KKT conditions on the rows the barrier found active (w_c / T_c^2 =
       sum_r lambda_r b_rc, b_r . T = 1), solved by Newton's method, when that gives
       multipliers >= 0 and a feasible T (else the barrier's T, scaled onto the
       constraints).
    3. The certificate: multipliers lambda >= 0 on the active rows by non-negative least
       squares on the stationarity condition, and the dual function
       g(lambda) = sum_c 2 sqrt(w_c mu_c) - sum_r lambda_r, mu = B^T lambda, a lower bound
       of the optimal cost for any lambda >= 0 (weak duality): cost - g bounds the
       suboptimality of T.

    Returns (T (m,), cost, dual bound, multipliers (R,))."""
    B = np.asarray(B, float)
    w = np.asarray(w, float)
    R, m = B.shape
    top = B.max(axis=0)
    if np.any(top <= 0):
        raise DeltaError("a class has no first-order effect on the errors: its tolerance is not bounded")
    y = np.log(0.5 / (m * top))
    tb = R / float(np.sum(w * np.exp(-y)))

    def phi(y, tb):
        s = 1.0 - B @ np.exp(y)
        if np.any(s <= 0):
            return math.inf
        return tb * float(np.sum(w * np.exp(-y))) - float(np.sum(np.log(s)))

    for _ in range(60):
        for _ in range(max_newton):
            x = np.exp(y)
            s = 1.0 - B @ x
            Bx = B * x
            grad = -tb * w / x + Bx.T @ (1.0 / s)
            H = np.diag(tb * w / x + Bx.T @ (1.0 / s)) + Bx.T @ (Bx / (s * s)[:, None])
            dy = -np.linalg.solve(H, grad)
            dec = float(-grad @ dy)                     # the Newton decrement squared
            if dec <= 1e-20:
                break
            alpha, f0 = 1.0, phi(y, tb)
            while True:                                 # backtracking: feasible, and decreasing
                f1 = phi(y + alpha * dy, tb)
                if math.isfinite(f1) and (dec < 1e-6 or f1 <= f0 - 0.25 * alpha * dec):
                    break
                alpha *= 0.5
                if alpha < 1e-12:
                    break
            y = y + alpha * dy
            if dec < 1e-14:
                break
        cost = float(np.sum(w * np.exp(-y)))
        if R / tb <= gap_rtol * cost:
            break
        tb *= 10.0
    x = np.exp(y)
    s = 1.0 - B @ x
    lam_b = 1.0 / (tb * s)
    active = np.flatnonzero(lam_b >= 1e-6 * lam_b.max())
    T = x / max(1.0, float(np.max(B @ x)))
    # KKT on the active rows
    if len(active) <= m:
        BA = B[active]
        z = np.concatenate([x, lam_b[active]])
        for _ in range(50):
            Tz, lz = z[:m], z[m:]
            F = np.concatenate([w / Tz**2 - BA.T @ lz, BA @ Tz - 1.0])
            J = np.block([[np.diag(-2.0 * w / Tz**3), -BA.T], [BA, np.zeros((len(active), len(active)))]])
            try:
                dz = np.linalg.solve(J, -F)
            except np.linalg.LinAlgError:
                break
            z = z + dz
            if np.max(np.abs(dz) / np.maximum(np.abs(z), 1e-300)) < 1e-15:
                break
        Tz, lz = z[:m], z[m:]
        if np.all(Tz > 0) and np.all(lz >= 0) and np.max(B @ Tz) <= 1.0 + 1e-12:
            T = Tz / max(1.0, float(np.max(B @ Tz)))
    cost = float(np.sum(w / T))
    lam = np.zeros(R)
    sol, _ = optimize.nnls(B[active].T, w / T**2)
    lam[active] = sol
    mu = B.T @ lam
    bound = float(np.sum(2.0 * np.sqrt(w * mu)) - np.sum(lam))
    return T, cost, bound, lam


def allocate(model, targets, costs=None, *, fixed=None, points=None, box=casestudy.BOX, center=None,
             grid=DEFAULT_GRID, homed: bool = False, refine: bool = True,
             backend: str = "auto") -> Allocation:
    """Tolerances T_c per class that meet the per-axis ``targets`` over the grid of W_P
    at the least total cost sum_c w_c / T_c (:class:`Allocation`; the module's method).

    ``costs`` {class: w} names the classes allocated and their weights (the weight of an
    angular class applies to its tolerance in radians; default :data:`DEFAULT_COSTS`);
    ``fixed`` {class: T} the tolerances of the other classes (default 0).  ``homed``:
    the errors after homing.  Raises :class:`~deltalib.errors.DeltaError` when the fixed
    classes alone miss a target."""
    ref = reference(model)
    tg = np.asarray(targets, float)
    if tg.shape != (3,) or not np.all(np.isfinite(tg)) or np.any(tg <= 0):
        raise InputError(f"accuracy targets must be three positive numbers dx, dy, dz; got {np.asarray(targets).tolist()}")
    costs = dict(DEFAULT_COSTS if costs is None else costs)
    if not costs:
        raise InputError("the allocation needs at least one class with a cost")
    for c, v in costs.items():
        if c not in CLASSES:
            raise InputError(f"unknown parameter class {c!r} in the costs: choose among {', '.join(CLASSES)}")
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"the cost weight of class {c} = {v!r} must be a positive number")
    fixed = dict(fixed or {})
    both = sorted(set(fixed) & set(costs))
    if both:
        raise InputError(f"class {both[0]} is both allocated (a cost) and fixed (a tolerance)")
    tf = check_tolerances(ref, class_tolerances(fixed))
    names = list(costs)
    P = as_points(points).reshape(-1, 3) if points is not None else prescribed_points(ref, box, center, grid)
    S = _nominal_sensitivity(ref, P, ref.ik(P))
    if homed:
        H, thH = home_point(ref)
        S = S - _nominal_sensitivity(ref, H, thH)
    A = np.abs(S)                                                   # (n, 3, 33)
    f = A @ tf                                                      # (n, 3)
    room = tg - f
    if np.any(room <= 0):
        i = int(np.argmax(np.any(room <= 0, axis=0)))
        raise DeltaError(f"the {_AXES[i]} target {tg[i]:g} is missed to first order by the fixed tolerances "
                         f"alone ({float(f[:, i].max()):.6g}): nothing is left to allocate")
    a = np.stack([A[..., class_mask(c)].sum(axis=-1) for c in names], axis=-1)   # (n, 3, m)
    B = (a / room[..., None]).reshape(-1, len(names))
    keep = B.max(axis=1) > 0
    rows = np.flatnonzero(keep)
    w = np.array([costs[c] for c in names], float)
    T, lin_cost, bound, lam = solve_allocation(B[rows], w)
    share = np.zeros(3)
    np.add.at(share, rows % 3, lam)
    binding = {_AXES[k]: float(share[k] / share.sum()) for k in range(3) if share[k] > 1e-9 * share.sum()}
    linear_alloc = {c: float(v) for c, v in zip(names, T)}

    def tol(scale):
        t = tf.copy()
        for c, v in zip(names, T):
            t[class_mask(c)] = scale * v
        return t

    cache: dict = {}

    def err(scale):
        if scale not in cache:
            cache[scale] = worst_case(ref, P, tol(scale), homed=homed, refine=refine,
                                      backend=backend).estimate.array().max(axis=0)[:3]
        return cache[scale]

    check_tolerances(ref, tol(1.0))
    scale = 1.0
    if np.any(err(1.0) > tg):
        roots = [optimize.brentq(lambda s, k=k: err(s)[k] - tg[k], 0.0, 1.0, xtol=1e-12, rtol=1e-12)
                 for k in range(3) if err(1.0)[k] > tg[k]]
        scale = min(roots)
        while np.any(err(scale) > tg) and scale > 0:
            scale = max(0.0, scale - 1e-12)
    alloc = {c: float(scale * v) for c, v in zip(names, T)}
    cost = float(np.sum(w / (scale * T))) if scale > 0 else math.inf
    return Allocation(alloc, linear_alloc, float(scale), cost, lin_cost, bound,
                      tuple(float(v) for v in err(scale)), binding, costs)
