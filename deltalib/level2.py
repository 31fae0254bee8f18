"""Level 2 of the design (thesis sections 5.2, 6.2): the allowable actuator error eps_d.

For one design, f_i(eps) = (largest error along axis i over W_P) - target_i (eq. 5.1) is
solved for its root in [eps_lo, eps_hi] by Brent's method (scipy's ``brentq``, Brent
1973); the allowable actuator error eps_d is the smallest of the three roots (eq. 5.2).
The error model is a parameter (:data:`deltalib.objectives.ERROR_MODELS`):
``"geometric"`` (Algorithm 1, the default) or ``"first_order"``.  :func:`error_curves`
and :func:`worst_error_points` show the curves of eq. 5.1 and where each axis's error
is largest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from . import budget, casestudy, interrupt
from . import objectives as _objectives
from .accuracy import geometric_error, workspace_errors
from .errors import DesignError
from .geometry import Geometry
from .level1 import prescribed_points
from .sizing import grid_shape, level2_bytes

__all__ = ["Level2Result", "level2", "error_curves", "worst_error_points"]

_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Level2Result:
    """Allowable actuator error of one design (section 5.2).

    ``eps_d_rad``: the largest eps with every per-axis error within its target, the
    smallest root; ``roots_rad``: the root of f_x, f_y, f_z, or None for an axis whose
    target holds over the whole interval; ``axis``: the axis that sets eps_d;
    ``notes``: one line per axis without a root; ``model``: the error model's name
    (:data:`deltalib.objectives.ERROR_MODELS`).  Degrees via ``eps_d_deg``, ``roots_deg``.
    """

    eps_d_rad: float
    roots_rad: tuple
    axis: str
    notes: tuple = ()
    model: str = _objectives.DEFAULT_ERROR_MODEL

    @property
    def eps_d_deg(self) -> float:
        return math.degrees(self.eps_d_rad)

    @property
    def roots_deg(self) -> list:
        return [None if x is None else math.degrees(x) for x in self.roots_rad]

    def as_dict(self) -> dict:
        """JSON-ready: ``eps_d_deg``, ``roots_deg``, ``axis``, ``notes``, ``model``."""
        return {"eps_d_deg": self.eps_d_deg, "roots_deg": self.roots_deg, "axis": self.axis,
                "notes": list(self.notes), "model": self.model}


@interrupt.deferring
def level2(geometry: Geometry, targets, *, box, center=None, grid=casestudy.GRID,
           eps_deg=casestudy.EPS_INTERVAL_DEG, xtol_rad: float = 1e-12,
           model=_objectives.DEFAULT_ERROR_MODEL, backend: str = "auto") -> Level2Result:
    """Level 2 design (sections 5.2, 6.2): eps_d by Brent's method on eq. 5.1.

    Parameters
    ----------
    geometry : the design G*.
    targets : (dx, dy, dz) largest allowed errors along x, y, z, length unit (Table 6-1).
    box, center, grid : the prescribed workspace W_P and its grid (centre default: the
        home position); u, v, w of eq. 5.1 are the largest errors over this grid by the
        error model.
    eps_deg : search interval [eps_lo, eps_hi] in degrees (thesis: [0.001, 0.5]).
    xtol_rad : absolute tolerance of each root, radians.
    model : the error model, a name in :data:`deltalib.objectives.ERROR_MODELS` or an
        :class:`~deltalib.objectives.ErrorModel`: ``"geometric"`` (default, Algorithm 1
        at every point, :func:`deltalib.accuracy.workspace_errors`) or ``"first_order"``.
    backend : the error kernels' backend ("numpy", "numba", "auto"), for the models
        that have two.

    Returns a :class:`Level2Result`.  Raises :class:`DesignError` naming the axis when a
    target is exceeded already at eps_lo (no eps in the interval meets it), or when every
    target holds over the whole interval (eps_d lies beyond eps_hi: widen the interval).
    """
    targets = np.asarray(targets, float)
    if targets.shape != (3,) or not np.all(np.isfinite(targets)) or np.any(targets <= 0):
        raise DesignError(f"accuracy targets must be three positive numbers dx, dy, dz; got {targets.tolist()}")
    lo_deg, hi_deg = (float(v) for v in eps_deg)
    if not (math.isfinite(lo_deg) and math.isfinite(hi_deg) and 0.0 < lo_deg < hi_deg < 90.0):
        raise DesignError(f"eps interval must satisfy 0 < eps_lo < eps_hi < 90 degrees; got {[lo_deg, hi_deg]}")
    lo, hi = math.radians(lo_deg), math.radians(hi_deg)
    em = _objectives.error_model(model)
    budget.check_grid("Level 2", grid_shape(grid), *level2_bytes(em.name, backend))
    points = prescribed_points(geometry, box, center, grid)
    largest = em.prepare(geometry, points, backend)
    cache: dict[float, np.ndarray] = {}

    def errors(eps: float) -> np.ndarray:
        interrupt.check()  # a safe point: each of Brent's evaluations
        if eps not in cache:
            cache[eps] = np.asarray(largest(eps), float)
        return cache[eps]

    f_lo, f_hi = errors(lo) - targets, errors(hi) - targets
    bad = [i for i in range(3) if f_lo[i] > 0.0]
    if bad:
        i = bad[0]
        raise DesignError(
            f"the {_AXES[i]} target {targets[i]:g} is not met at any eps in [{lo_deg:g}, {hi_deg:g}] deg: "
            f"already at eps = {lo_deg:g} deg the largest {_AXES[i]} error over W_P is "
            f"{errors(lo)[i]:.6g}")
    roots, notes = [], []
    for i in range(3):
        if f_hi[i] <= 0.0:
            roots.append(None)
            notes.append(f"{_AXES[i]}: the target {targets[i]:g} holds at every eps up to {hi_deg:g} deg "
                         f"(largest {_AXES[i]} error there {errors(hi)[i]:.6g}): no root in the interval")
            continue
        roots.append(optimize.brentq(lambda e, i=i: errors(e)[i] - targets[i], lo, hi,
                                     xtol=xtol_rad, rtol=4 * np.finfo(float).eps))
    found = [(x, i) for i, x in enumerate(roots) if x is not None]
    if not found:
        raise DesignError(f"every target holds at every eps in [{lo_deg:g}, {hi_deg:g}] deg, so eps_d "
                          f"exceeds {hi_deg:g} deg; widen the interval (largest errors at "
                          f"{hi_deg:g} deg: {np.round(errors(hi), 6).tolist()})")
    eps_d, axis = min(found)
    return Level2Result(float(eps_d), tuple(None if x is None else float(x) for x in roots),
                        _AXES[axis], tuple(notes), em.name)


def error_curves(geometry: Geometry, points, eps_rad) -> np.ndarray:
    """u, v, w of eq. 5.1 (largest x, y, z errors over ``points``) at each eps, shape (n, 3).

    The curves f_i(eps) of Fig. 6-4 are these minus the targets."""
    eps = np.atleast_1d(np.asarray(eps_rad, float))
    out = np.empty((len(eps), 3))
    for k, e in enumerate(eps):
        err = workspace_errors(geometry, points, float(e))
        out[k] = err.dx, err.dy, err.dz
    return out


def worst_error_points(geometry: Geometry, points, eps_rad: float, *, chunk: int = 65536):
    """Where over ``points`` each axis's error is largest: ``(locations, values)``, each
    shape (3,) per axis x, y, z (locations (3, 3), one point per row)."""

    P = np.asarray(points, float).reshape(-1, 3)
    best = np.full(3, -np.inf)
    where = np.zeros((3, 3))
    for start in range(0, len(P), chunk):
        e = geometric_error(geometry, P[start:start + chunk], eps_rad)
        for i, d in enumerate((e.dx, e.dy, e.dz)):
            k = int(np.argmax(d))
            if d[k] > best[i]:
                best[i], where[i] = d[k], P[start + k]
    return where, best
