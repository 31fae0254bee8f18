"""The workspace level of the tolerance model: the estimators over the grid of a box W_P,
the allowable tolerance T_d (the manufacturing Level 2), its trade-off against the
actuator error, and the tolerance budget of the parameter classes."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import optimize

from .. import casestudy
from ..errors import DeltaError, InputError
from ..geometry import as_points
from ..workspace import box_grid
from .bound import certified
from .estimators import Estimate, linear, worst_case
from .model import (_MAX_THETA0, _MAX_TILT, _P, ANGULAR_CLASSES, CLASS_OF, CLASSES, KIND,
                    _nominal_sensitivity, check_tolerances, class_mask, class_tolerances, home_point,
                    reference, tolerance_vector)
from .montecarlo import MonteCarlo, monte_carlo

__all__ = ["DEFAULT_GRID", "Allowable", "Budget", "prescribed_points", "workspace_estimates",
           "allowable_length", "tradeoff", "class_budget"]

#: Default grid of W_P for the tolerance estimators (the thesis's 80 x 80 x 40 is an option).
DEFAULT_GRID = (11, 11, 9)
_AXES = ("x", "y", "z")


class Allowable(NamedTuple):
    """Result of :func:`allowable_length`.

    ``tol_length``: T_d, the largest uniform tolerance of the scaled classes (the twelve
    lengths by default) for which the errors over the grid of W_P meet every target.
    ``axis``: the axis that sets it; ``roots``: T at which each axis meets its target
    (None when it never binds below ``upper``); ``errors``: the errors dx, dy, dz over the
    grid at T_d (worst case, or first order with ``estimator="linear"``).
    """

    tol_length: float
    axis: str
    roots: tuple
    errors: tuple


class Budget(NamedTuple):
    """Result of :func:`class_budget`.

    ``contribution``: {class: (dx, dy, dz)}, each class's first-order share of the error
    (length unit) at ``points``, the grid point where the worst case of each axis is
    largest (3 x 3); ``shares``: the same as fractions of their sum per axis;
    ``worst_case``: (dx, dy, dz) there with every class; ``alone``: {class: (dx, dy, dz)}
    the worst case there with that class only; ``T_d``: {"all": T_d, class: T_d without
    that class} (the scaled classes at T, the others at their tolerances; None where a
    class removed leaves no scaled class), or None when not computed; ``T_d_linear``: the
    same from the first-order estimate."""

    contribution: dict
    shares: dict
    worst_case: tuple
    alone: dict
    points: np.ndarray
    T_d: dict
    T_d_linear: dict


def prescribed_points(model, box, center, grid) -> np.ndarray:
    """The grid points (n, 3) of a box W_P (centre: the reference robot's home)."""
    center = reference(model).home if center is None else center
    return box_grid(box, center, grid).reshape(-1, 3)



def workspace_estimates(model, tol, *, point=None, box=None, center=None, grid=DEFAULT_GRID,
                        samples: int = 1000, seed=0, distribution: str = "uniform",
                        certify: bool = True, rtol: float = 0.05, max_boxes: int = 200,
                        after_homing: bool = False, backend: str = "auto", progress=None) -> dict:
    """All four estimators at one point or over the grid of a box W_P (the largest value
    over the grid points; for Monte Carlo quantiles, the largest per-point quantile).

    Returns {"linear", "worst_case", "monte_carlo", "certified"}: each an
    :class:`Estimate` of floats, except "monte_carlo": a :class:`MonteCarlo` of floats and
    "certified": a :class:`~deltalib.tolerance.Certificate` (or None when ``certify`` is
    False).  The certified bound covers the whole box W_P, not only the grid.  With
    ``after_homing`` also "after_homing": {"linear", "worst_case", "monte_carlo"} of the
    errors after homing (no certified bound: it covers the raw errors).
    ``progress(n, max_boxes)`` follows the certified bound's branch and bound."""
    if (point is None) == (box is None):
        raise InputError("give exactly one of point=(x, y, z) or box=(LX, LY, LZ)")
    ref = reference(model)
    t = check_tolerances(ref, tol)
    if point is not None:
        P = as_points(point, "point")
        if P.shape != (3,):
            raise InputError(f"point must be one point (x, y, z); got shape {P.shape}")
        P = P[None]
    else:
        P = prescribed_points(ref, box, center, grid)

    def red(est):
        return Estimate(*(float(np.max(v)) for v in est))

    def estimates(homed):
        out = {"linear": red(linear(ref, P, t, homed=homed)),
               "worst_case": red(worst_case(ref, P, t, homed=homed, backend=backend).estimate)}
        mc = monte_carlo(ref, P, t, samples=samples, seed=seed, distribution=distribution, homed=homed,
                         backend=backend)
        out["monte_carlo"] = MonteCarlo(red(mc.estimate), {p: red(v) for p, v in mc.quantiles.items()},
                                        mc.samples)
        return out

    out = estimates(False)
    out["certified"] = None
    if certify:
        out["certified"] = (certified(ref, t, point=P[0], rtol=rtol) if point is not None else
                            certified(ref, t, box=box, center=center, rtol=rtol, max_boxes=max_boxes,
                                      progress=progress))
    if after_homing:
        out["after_homing"] = estimates(True)
    return out


def _scaled_mask(classes) -> np.ndarray:
    if isinstance(classes, str):
        classes = (classes,)
    classes = tuple(classes)
    if not classes:
        raise InputError("the allowable tolerance needs at least one class to scale")
    mask = np.zeros(len(CLASS_OF), dtype=bool)
    for c in classes:
        mask |= class_mask(c)
    return mask


def _limit(ref, mask) -> float:
    """Half the smallest value the scaled tolerances must stay below."""
    base = ref.base
    lengths = np.isin(KIND, [_P[p] for p in ("a", "b", "R", "r")])
    bounds = []
    if np.any(mask & lengths):
        bounds.append(float(np.min(base[mask & lengths])))
    heights = np.isin(KIND, [_P["h"], _P["hp"]])
    if np.any(mask & heights):
        bounds.append(float(np.min(base[lengths])))
    angles = np.isin(KIND, [_P["phi"], _P["psi"]])
    if np.any(mask & angles):
        bounds.append(math.pi / 2)
    tilts = np.isin(KIND, [_P["tilt_radial"], _P["tilt_vertical"]])
    if np.any(mask & tilts):
        bounds.append(float(np.min(_MAX_TILT - np.abs(base[mask & tilts]))))
    zero = KIND == _P["theta0"]
    if np.any(mask & zero):
        bounds.append(float(np.min(_MAX_THETA0 - np.abs(base[mask & zero]))))
    return 0.5 * min(bounds)


def allowable_length(model, targets, *, points=None, box=casestudy.BOX, center=None,
                     grid=DEFAULT_GRID, tol_angle_rad: float = 0.0, eps_rad: float = 0.0,
                     tol_height: float = 0.0, tol_tilt_rad: float = 0.0,
                     tol_platform_angle_rad: float = 0.0, classes=("length",),
                     homed: bool = False, estimator: str = "worst_case", refine: bool = True,
                     rtol: float = 1e-6, backend: str = "auto") -> Allowable:
    """Level 2 of manufacturing: the largest uniform tolerance T_d of the classes
    ``classes`` (default the twelve lengths; ``("length", "height")`` puts the joint
    heights at +/- T too) for which the errors over the grid of W_P meet the per-axis
    ``targets``, every other class at its tolerance (``tol_angle_rad``, ``eps_rad``,
    ``tol_height``, ``tol_tilt_rad``, ``tol_platform_angle_rad``).

    ``estimator``: ``"worst_case"`` (:func:`deltalib.tolerance.worst_case`): as the
    thesis's Level 2, Brent's method finds for each axis the T at which its largest error
    over the grid equals its target (the errors grow with T: the tolerance boxes are
    nested); T_d is the smallest of these roots, stepped down if needed so that the
    targets hold at T_d itself.  ``"linear"``: the first-order estimate, which is linear
    in T at every point, so T_d = min over points and axes of (target - fixed part) /
    slope, in closed form.  ``homed``: the errors after homing.  ``points`` (..., 3),
    when given, replaces the grid of ``box``.  Raises :class:`~deltalib.errors.DeltaError`
    when a target is missed already at T = 0 (the other classes alone exceed it).
    """
    ref = reference(model)
    tg = np.asarray(targets, float)
    if tg.shape != (3,) or not np.all(np.isfinite(tg)) or np.any(tg <= 0):
        raise InputError(f"accuracy targets must be three positive numbers dx, dy, dz; got {np.asarray(targets).tolist()}")
    if estimator not in ("worst_case", "linear"):
        raise InputError(f"estimator={estimator!r}: choose 'worst_case' or 'linear'")
    P = as_points(points).reshape(-1, 3) if points is not None else prescribed_points(ref, box, center, grid)
    mask = _scaled_mask(classes)
    fixed = tolerance_vector(0.0, tol_angle_rad, eps_rad, tol_height=tol_height, tol_tilt_rad=tol_tilt_rad,
                             tol_platform_angle_rad=tol_platform_angle_rad)
    fixed[mask] = 0.0
    limit = _limit(ref, mask)
    names = " and ".join(sorted({CLASS_OF[j] for j in np.flatnonzero(mask)}, key=list(CLASSES).index))

    def vector(T):
        t = fixed.copy()
        t[mask] = T
        return t

    if estimator == "linear":
        S = _nominal_sensitivity(ref, P, ref.ik(P))
        if homed:
            H, thH = home_point(ref)
            S = S - _nominal_sensitivity(ref, H, thH)
        A = np.abs(S)
        f = A @ fixed                                              # (n, 3)
        slope = A[..., mask].sum(axis=-1)                          # (n, 3)
        if np.any(f > tg):
            i = int(np.argmax(np.any(f > tg, axis=0)))
            raise DeltaError(f"the {_AXES[i]} target {tg[i]:g} is missed to first order even with exact "
                             f"{names}: the other tolerances alone give {float(f[:, i].max()):.6g}")
        with np.errstate(divide="ignore"):
            per = np.where(slope > 0, (tg - f) / slope, np.inf)   # (n, 3)
        roots = per.min(axis=0)
        axis = int(np.argmin(roots))
        T_d = float(roots[axis])
        if not math.isfinite(T_d):
            raise DeltaError(f"no target binds the tolerance of {names} to first order")
        errs = (A @ vector(T_d)).max(axis=0)
        return Allowable(T_d, _AXES[axis], tuple(float(r) if math.isfinite(r) else None for r in roots),
                         tuple(float(v) for v in errs))

    cache: dict[float, np.ndarray] = {}

    def err(T):
        if T not in cache:
            cache[T] = worst_case(ref, P, vector(T), refine=refine, homed=homed,
                                  backend=backend).estimate.array().max(axis=0)[:3]
        return cache[T]

    f0 = err(0.0) - tg
    if np.any(f0 > 0):
        i = int(np.argmax(f0 > 0))
        others = ", ".join(f"{c} {float(fixed[class_mask(c)].max()):g}{' rad' if c in ANGULAR_CLASSES else ''}"
                           for c in CLASSES if np.any(fixed[class_mask(c)] > 0))
        raise DeltaError(f"the {_AXES[i]} target {tg[i]:g} is missed even with exact links: with the other "
                         f"tolerances alone ({others}) the largest {_AXES[i]} error over W_P is "
                         f"{err(0.0)[i]:.6g}")
    # bracket from the first-order slope, then doubling
    unit = np.zeros_like(fixed)
    unit[mask] = 1.0
    lin = linear(ref, P, unit, homed=homed).array().max(axis=0)[:3]
    hi = float(min(limit, 2.0 * np.min(-f0 / np.maximum(lin, 1e-300))))
    while np.all(err(hi) - tg <= 0):
        if hi >= limit:
            raise DeltaError(f"every target holds up to a tolerance of {limit:g} of {names} (half its "
                             "largest admissible value): no allowable tolerance below it binds")
        hi = min(limit, 2.0 * hi)
    roots = []
    for i in range(3):
        if err(hi)[i] - tg[i] <= 0:
            roots.append(None)
            continue
        roots.append(optimize.brentq(lambda T, i=i: err(T)[i] - tg[i], 0.0, hi, xtol=rtol * hi * 1e-3,
                                     rtol=1e-12))
    T_d, axis = min((x, i) for i, x in enumerate(roots) if x is not None)
    step = rtol * hi * 1e-3
    while np.any(err(T_d) - tg > 0) and T_d > 0:
        T_d = max(0.0, T_d - step)
    return Allowable(float(T_d), _AXES[axis], tuple(None if x is None else float(x) for x in roots),
                     tuple(float(v) for v in err(T_d)))


def tradeoff(model, targets, eps_rad_values, *, box=casestudy.BOX, center=None,
             grid=DEFAULT_GRID, tol_angle_rad: float = 0.0, refine: bool = True,
             backend: str = "auto", **classes) -> np.ndarray:
    """T_d (:func:`allowable_length`) for each actuator error in ``eps_rad_values``:
    the trade-off between the two error budgets, shape (n,), NaN where eps alone already
    misses a target (no length tolerance is allowable).  Further keywords (``tol_height``,
    ``classes``, ``homed``, ...) go to :func:`allowable_length`."""
    out = []
    for eps in np.atleast_1d(np.asarray(eps_rad_values, float)):
        try:
            out.append(allowable_length(model, targets, box=box, center=center, grid=grid,
                                        tol_angle_rad=tol_angle_rad, eps_rad=float(eps), refine=refine,
                                        backend=backend, **classes).tol_length)
        except DeltaError as exc:
            if "missed even with exact links" not in str(exc):
                raise
            out.append(math.nan)
    return np.array(out)


def class_budget(model, targets, tolerances: dict, *, scaled=("length", "height"), points=None,
                 box=casestudy.BOX, center=None, grid=DEFAULT_GRID, homed: bool = False,
                 worst_T_d: bool = True, backend: str = "auto") -> Budget:
    """The tolerance budget of the parameter classes (:class:`Budget`).

    ``tolerances`` {class: value} is the tolerance box (length unit, radians); at the grid
    point where the worst case of each axis is largest, each class's first-order share
    of that axis's error (the first-order error per axis is a sum over the entries, so it
    splits exactly by class), and the worst case there with each class alone.  Then T_d
    (:func:`allowable_length`, worst case and first order) with the classes ``scaled``
    at a common T and the others at their tolerances, with every class and without each
    class (that class exact).  ``worst_T_d`` False skips the worst-case T_d (``T_d`` is
    then None): each is a Brent search over worst cases, the first-order ones are closed
    forms."""
    ref = reference(model)
    t = check_tolerances(ref, class_tolerances(tolerances))
    P = as_points(points).reshape(-1, 3) if points is not None else prescribed_points(ref, box, center, grid)
    wc = worst_case(ref, P, t, homed=homed, backend=backend).estimate.array()[:, :3]
    where = wc.argmax(axis=0)                                      # (3,) per axis
    pts = P[where]
    S = _nominal_sensitivity(ref, pts, ref.ik(pts))                # (3 points, 3, 33)
    if homed:
        H, thH = home_point(ref)
        S = S - _nominal_sensitivity(ref, H, thH)
    present = [c for c in CLASSES if np.any(t[class_mask(c)] > 0) or c in scaled]
    contribution, alone = {}, {}
    for c in present:
        m = class_mask(c)
        contribution[c] = tuple(float((np.abs(S[k, k, m]) * t[m]).sum()) for k in range(3))
        ta = np.where(m, t, 0.0)
        w = worst_case(ref, pts, ta, homed=homed, backend=backend).estimate.array()
        alone[c] = tuple(float(w[k, k]) for k in range(3))
    total = [sum(contribution[c][k] for c in present) for k in range(3)]
    shares = {c: tuple(contribution[c][k] / total[k] if total[k] > 0 else 0.0 for k in range(3))
              for c in present}

    def T_d(drop, estimator):
        keep = tuple(c for c in scaled if c != drop)
        if not keep:
            return None
        kw = {"tol_angle_rad": 0.0, "eps_rad": 0.0}
        fixed = {c: float(np.max(t[class_mask(c)])) for c in CLASSES if c not in scaled and c != drop}
        kw.update(tol_angle_rad=fixed.get("angle", 0.0), eps_rad=fixed.get("eps", 0.0),
                  tol_height=fixed.get("height", 0.0), tol_tilt_rad=fixed.get("tilt", 0.0),
                  tol_platform_angle_rad=fixed.get("platform_angle", 0.0))
        return allowable_length(ref, targets, points=P, classes=keep, homed=homed, estimator=estimator,
                                backend=backend, **kw).tol_length

    T_lin = {c: T_d(None if c == "all" else c, "linear") for c in ["all", *present]}
    T_all = ({c: T_d(None if c == "all" else c, "worst_case") for c in ["all", *present]}
             if worst_T_d else None)
    return Budget(contribution, shares, tuple(float(wc[where[k], k]) for k in range(3)), alone, pts,
                  T_all, T_lin)
