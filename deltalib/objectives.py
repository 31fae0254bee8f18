"""What the design measures, as data: the objectives of Level 1 and the error models of Level 2.

**Level 1 objectives.**  An :class:`Objective` is a named figure of a design over the points
of its prescribed workspace W_P, with a sense (``"min"`` or ``"max"``), a unit and a
function of (geometry, points).  :data:`OBJECTIVES` is the registry the TOML key
``[level1] objectives`` chooses from; three are registered:

* ``kappa_W``: kappa_s^W = max over W_P of the stiffness index 1/sigma_min(K) (eq. 3.9),
  minimised (stiffer); length^2 / k;
* ``eta_W``: eta_s^W = min over W_P of the condition index sigma_min(K)/sigma_max(K)
  (eq. 3.11), maximised (closer to isotropic); dimensionless;
* ``gci``: the global conditioning index of Gosselin and Angeles (1991), here the mean
  over the grid of W_P of 1/cond_2(J), maximised; dimensionless, in (0, 1].  The thesis
  does not use it.  With k = 1, K = (J J^T)^-1, so eta_s = (sigma_min(J)/sigma_max(J))^2
  and 1/cond_2(J) = sqrt(eta_s): the index is the mean of sqrt(eta_s) over the grid.

Several objectives may reduce one pointwise computation: an objective may name a
:class:`Measure` (``kappa_W`` and ``eta_W`` both reduce the ``stiffness_extrema`` measure,
one pass of :func:`deltalib.stiffness.grid_indices`), and :func:`evaluate` computes each
measure once per design.  A measure may also be derived from another one when both are
needed (the extrema from the pointwise field of ``gci``), so that the kernel runs once.

A new objective is one function and one registry line::

    register(Objective("my_index", "max", "1", "what it is", my_function))

with ``my_function(geometry, points, backend)`` returning a float; ``points`` is a
:class:`GridPoints` (the axes of a regular grid: call ``points.array()`` for the (n, 3)
points) or an array of shape (..., 3).  A design for which the objective does not exist
(some point unreachable or singular) returns NaN or raises a
:class:`~deltalib.errors.DeltaError`.

**Level 2 error models.**  An :class:`ErrorModel` gives, for one design and the points of
W_P, the largest errors u, v, w along x, y, z as a function of the actuator error eps
(eq. 5.1).  :data:`ERROR_MODELS` holds ``"geometric"`` (Algorithm 1 at every point,
:func:`deltalib.accuracy.workspace_errors`, the thesis's model and the default) and
``"first_order"`` (the maxima over W_P of :func:`deltalib.accuracy.first_order_error`,
exact as eps -> 0); the TOML key ``[level2] model`` chooses.

Both error models, and the objectives' measures, take a drawing or a robot as built
(:class:`deltalib.robot.Robot`) for ``geometry``: the models they call
(:func:`deltalib.accuracy.workspace_errors`, :func:`~deltalib.accuracy.first_order_error`,
:mod:`deltalib.stiffness`) compute a nominal robot as its drawing and a built one by the
robot model, so that :func:`deltalib.design.level2` runs on a calibrated or imported robot.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from . import interrupt
from .accuracy import first_order_error, workspace_errors
from .errors import DeltaError
from .geometry import Geometry
from .stiffness import grid_indices, stiffness_indices
from .workspace import grid_of_axes

__all__ = [
    "GridPoints",
    "Measure",
    "Objective",
    "OBJECTIVES",
    "MEASURES",
    "register",
    "get",
    "resolve",
    "evaluate",
    "DEFAULT_OBJECTIVES",
    "ErrorModel",
    "ERROR_MODELS",
    "register_error_model",
    "error_model",
    "DEFAULT_ERROR_MODEL",
]

SENSES = ("min", "max")
#: The thesis's pair (section 5.1): stiffness index minimised, condition index maximised.
DEFAULT_OBJECTIVES = ("kappa_W", "eta_W")
#: The thesis's Level 2 model (Algorithm 1).
DEFAULT_ERROR_MODEL = "geometric"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class GridPoints(NamedTuple):
    """A regular grid xs x ys x zs of W_P given by its 1-D axes (length unit).

    Level 1 passes its points this way so that a measure that reduces in the kernel
    (:func:`deltalib.stiffness.grid_indices`) never builds the grid; :meth:`array` builds it
    for a measure that needs every point."""

    xs: np.ndarray
    ys: np.ndarray
    zs: np.ndarray

    def array(self) -> np.ndarray:
        """The grid points, shape (nx ny nz, 3), x slowest (as :func:`deltalib.workspace.box_grid`)."""
        return grid_of_axes(self.xs, self.ys, self.zs).reshape(-1, 3)

    @property
    def size(self) -> int:
        """The number of points."""
        return len(self.xs) * len(self.ys) * len(self.zs)


def _as_array(points) -> np.ndarray:
    return points.array() if isinstance(points, GridPoints) else np.asarray(points, float).reshape(-1, 3)


@dataclass(frozen=True)
class Measure:
    """A pointwise computation over W_P that several objectives reduce.

    ``function(geometry, points, backend)`` returns the measure's value, or None when it
    does not exist (some point unreachable or singular).  ``derive`` maps the name of
    another measure to a function of that measure's value giving this one's, used when
    both are needed for one design so that the points are evaluated once."""

    name: str
    function: Callable[[Geometry, Any, str], Any]
    derive: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Objective:
    """One Level 1 objective.

    ``name``: the key in the TOML config, the results and the JSON output.
    ``sense``: ``"min"`` or ``"max"``.  ``unit``: its unit ("1" when dimensionless).
    ``description``: one line.  ``function``: without ``measure``,
    ``function(geometry, points, backend) -> float``; with ``measure`` (a
    :class:`Measure`), ``function(value) -> float`` of the measure's value.
    ``placeholder``: the value pymoo sees (in its minimised form) for a design without
    objectives; it never ranks such a design, which fails a constraint.
    ``machine``: the function takes the design's machine too,
    ``function(geometry, points, backend, machine)`` (:class:`deltalib.machine.Machine`,
    the config's ``[motor]``, ``[masses]``, ``[task]``, ``[links]``).
    Call the objective as ``objective(geometry, points, backend="auto")`` (and
    ``machine=...`` for one that needs it).
    """

    name: str
    sense: str
    unit: str
    description: str
    function: Callable
    measure: Measure | None = None
    placeholder: float = 1.0e12
    machine: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise DeltaError(f"objective name {self.name!r} must be an identifier (letters, digits, _)")
        if self.sense not in SENSES:
            raise DeltaError(f"objective {self.name}: sense {self.sense!r} must be 'min' or 'max'")
        if not callable(self.function):
            raise DeltaError(f"objective {self.name}: function {self.function!r} is not callable")

    def __call__(self, geometry: Geometry, points, backend: str = "auto", machine=None) -> float:
        """The objective of ``geometry`` over ``points`` (NaN when it does not exist)."""
        value = evaluate((self,), geometry, points, backend=backend, machine=machine)
        return math.nan if value is None else value[self.name]

    def minimised(self, value: float) -> float:
        """The value in the form pymoo minimises: itself, or its negative for ``"max"``."""
        return value if self.sense == "min" else -value

    def better_first(self, values) -> np.ndarray:
        """Sort key, smaller is better: ``values`` or ``-values``."""
        v = np.asarray(values, float)
        return v if self.sense == "min" else -v


#: The registry of Level 1 objectives, name -> :class:`Objective` (in registration order).
OBJECTIVES: dict[str, Objective] = {}
#: The measures the registered objectives reduce, name -> :class:`Measure`.
MEASURES: dict[str, Measure] = {}


def register(objective: Objective, *, replace: bool = False) -> Objective:
    """Add ``objective`` to :data:`OBJECTIVES` (``replace=True`` to redefine a name)."""
    if not isinstance(objective, Objective):
        raise DeltaError(f"register takes an Objective, got {objective!r}")
    if objective.name in OBJECTIVES and not replace:
        raise DeltaError(f"an objective named {objective.name!r} is already registered")
    if objective.measure is not None:
        MEASURES.setdefault(objective.measure.name, objective.measure)
    OBJECTIVES[objective.name] = objective
    return objective


def get(name: str) -> Objective:
    """The registered objective ``name``; an unknown name raises, listing the known ones."""
    try:
        return OBJECTIVES[name]
    except (KeyError, TypeError):
        raise DeltaError(f"unknown objective {name!r} (known: {', '.join(OBJECTIVES)})") from None


def resolve(names) -> tuple[Objective, ...]:
    """The objectives named in ``names`` (names or :class:`Objective` records), in order."""
    return tuple(n if isinstance(n, Objective) else get(n) for n in names)


def evaluate(objectives, geometry: Geometry, points, *, backend: str = "auto",
             machine=None) -> dict | None:
    """The objectives of one design: a dict name -> float in the order given, or None when
    one of them does not exist for it (a point unreachable or singular, a cycle its motors
    cannot run).  ``machine``: the design's :class:`deltalib.machine.Machine`, for the
    objectives that need one (``cycle_time``, ``f_min``; a missing one raises).

    Each :class:`Measure` is computed once however many objectives reduce it, and a
    measure that can be derived from another one needed too is derived, not recomputed.
    """
    objectives = resolve(objectives)
    needed = {o.measure.name: o.measure for o in objectives if o.measure is not None}
    memo: dict[str, Any] = {}
    # measures others can be derived from first
    order = sorted(needed.values(), key=lambda m: not any(m.name in o.derive for o in needed.values()))
    for m in order:
        source = next((s for s in m.derive if s in memo), None)
        if source is not None:
            memo[m.name] = None if memo[source] is None else m.derive[source](memo[source])
        else:
            memo[m.name] = m.function(geometry, points, backend)
        if memo[m.name] is None:
            return None
    out = {}
    for o in objectives:
        if o.machine and (machine is None or not machine.given):
            raise DeltaError(f"the objective {o.name} needs the design's machine ([motor], [masses], "
                             "workspace.unit of the config)")
        try:
            if o.measure is not None:
                v = o.function(memo[o.measure.name])
            elif o.machine:
                v = o.function(geometry, points, backend, machine)
            else:
                v = o.function(geometry, points, backend)
        except DeltaError:
            return None
        v = float(v)
        if not math.isfinite(v):
            return None
        out[o.name] = v
    return out


# --- the stiffness measures and the three objectives --------------------------------------
def _stiffness_field(geometry: Geometry, points, backend: str):
    """kappa_s and eta_s at every point (eqs. 3.8, 3.10), or None if a point is bad."""
    kappa, eta, valid = stiffness_indices(geometry, _as_array(points), invalid="nan", backend=backend)
    return (kappa, eta) if bool(np.all(valid)) else None


def _stiffness_extrema(geometry: Geometry, points, backend: str):
    """(kappa_s^W, eta_s^W) (eqs. 3.9, 3.11) in one pass, or None if a point is bad."""
    if isinstance(points, GridPoints):
        kappa_w, eta_w, valid = grid_indices(geometry, *points, invalid="nan", backend=backend)
        return (kappa_w, eta_w) if valid else None
    field_ = _stiffness_field(geometry, points, backend)
    return None if field_ is None else _extrema_of(field_)


def _extrema_of(field_) -> tuple[float, float]:
    kappa, eta = field_
    return float(np.max(kappa)), float(np.min(eta))


STIFFNESS_FIELD = Measure("stiffness_field", _stiffness_field)
STIFFNESS_EXTREMA = Measure("stiffness_extrema", _stiffness_extrema, {"stiffness_field": _extrema_of})

register(Objective(
    "kappa_W", "min", "length^2/k",
    "kappa_s^W: max over W_P of the stiffness index 1/sigma_min(K) (eq. 3.9); smaller is stiffer",
    lambda v: v[0], STIFFNESS_EXTREMA))
register(Objective(
    "eta_W", "max", "1",
    "eta_s^W: min over W_P of the condition index sigma_min(K)/sigma_max(K) (eq. 3.11); 1 is isotropic",
    lambda v: v[1], STIFFNESS_EXTREMA, placeholder=1.0))
register(Objective(
    "gci", "max", "1",
    "global conditioning index (Gosselin and Angeles 1991): mean over the grid of W_P of "
    "1/cond_2(J) = sqrt(eta_s)",
    lambda v: float(np.mean(np.sqrt(v[1]))), STIFFNESS_FIELD, placeholder=1.0))


# --- the machine's objectives (deltalib.machine): coarse, Level 1 evaluates thousands ------
def _cycle_time(geometry: Geometry, points, backend: str, machine) -> float:
    from .machine import cycle_time
    return cycle_time(geometry, points, machine)


def _f_min(geometry: Geometry, points, backend: str, machine) -> float:
    from .machine import f_min
    return f_min(geometry, points, machine)


register(Objective(
    "cycle_time", "min", "s",
    "the shortest pick-and-place cycle time the motors allow (25 mm up, 305 mm across, down and "
    "back, scaled to W_P), at the centre of W_P or its slowest placement ([task] cycle_at); 64 "
    "instants, deltalib.machine.cycle_time",
    _cycle_time, machine=True))
register(Objective(
    "f_min", "max", "Hz",
    "the lowest natural frequency over a 5 x 5 x 4 sub-grid of W_P, actuators and [links] in "
    "series, the moving mass of [masses]; deltalib.machine.f_min",
    _f_min, machine=True, placeholder=1.0))


# --- Level 2 error models ------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorModel:
    """One Level 2 error model.

    ``prepare(geometry, points, backend)`` (``geometry`` a drawing or a robot) returns ``u(eps_rad) -> (dx, dy, dz)``, the
    largest errors along x, y, z over ``points`` (array (..., 3)) at the actuator error
    eps (radians), length unit: u, v, w of eq. 5.1.  ``prepare`` does the work that does
    not depend on eps, once per design."""

    name: str
    description: str
    prepare: Callable[[Geometry, np.ndarray, str], Callable[[float], np.ndarray]]


def _geometric(geometry: Geometry, points, backend: str):
    def u(eps_rad: float) -> np.ndarray:
        e = workspace_errors(geometry, points, eps_rad, backend=backend)
        return np.array([e.dx, e.dy, e.dz])
    return u


def _first_order(geometry: Geometry, points, backend: str, *, chunk: int = 65536):
    # first_order_error is eps * sum_j |J_ij|: linear in eps, so the largest row sums over
    # the points are computed once; eps * max(s) = max(eps * s) exactly (rounding is monotone)
    P = np.asarray(points, float).reshape(-1, 3)
    s = np.full(3, -np.inf)
    for start in range(0, len(P), chunk):
        interrupt.check()  # a safe point between two chunks
        e = first_order_error(geometry, P[start:start + chunk], 1.0)
        s = np.maximum(s, [e.dx.max(), e.dy.max(), e.dz.max()])

    def u(eps_rad: float) -> np.ndarray:
        return eps_rad * s
    return u


#: The registry of Level 2 error models, name -> :class:`ErrorModel`.
ERROR_MODELS: dict[str, ErrorModel] = {}


def register_error_model(model: ErrorModel, *, replace: bool = False) -> ErrorModel:
    """Add ``model`` to :data:`ERROR_MODELS` (``replace=True`` to redefine a name)."""
    if not isinstance(model, ErrorModel):
        raise DeltaError(f"register_error_model takes an ErrorModel, got {model!r}")
    if model.name in ERROR_MODELS and not replace:
        raise DeltaError(f"an error model named {model.name!r} is already registered")
    ERROR_MODELS[model.name] = model
    return model


def error_model(model) -> ErrorModel:
    """The error model named ``model`` (or ``model`` itself when an :class:`ErrorModel`)."""
    if isinstance(model, ErrorModel):
        return model
    try:
        return ERROR_MODELS[model]
    except (KeyError, TypeError):
        raise DeltaError(f"unknown Level 2 error model {model!r} (known: {', '.join(ERROR_MODELS)})") from None


register_error_model(ErrorModel(
    "geometric", "Algorithm 1 at every point of W_P (accuracy.workspace_errors), the thesis's model",
    _geometric))
register_error_model(ErrorModel(
    "first_order", "max over W_P of eps sum_j |J_ij| (accuracy.first_order_error), exact as eps -> 0",
    _first_order))
