"""The bi-level cascaded design (thesis chapter 5, case study chapter 6).

:func:`design` runs Level 1 (:mod:`deltalib.level1`: the Pareto set by NSGA-II), then
Level 2 (:mod:`deltalib.level2`: eps_d by Brent's method) on *every* Pareto member,
checks each member's whole box with :func:`deltalib.workspace.box_check` and its
singularity measures over the full grid of W_P, and selects, among the members whose
whole W_P lies inside W, the one with the largest eps_d (ties: the better first
objective, then the next; with the default objectives, the smaller kappa_s^W).
Rationale: all members are Pareto-optimal for stiffness, so the remaining requirement,
the accuracy of Table 6-1, is best served by the design that tolerates the coarsest
actuators; and the eight-corner test of Level 1 does not prove W_P inside W (the
workspace is not convex), so a member whose box leaves W is not selectable.  The thesis
leaves the choice to "other design considerations" (section 6.4).

Where the parts are: Level 1's problem and its GA in :mod:`deltalib.level1`, Level 2 in
:mod:`deltalib.level2`, the memory a run needs in :mod:`deltalib.sizing`, its checkpoint
and progress bars in :mod:`deltalib.runs`; this module is the cascade and the selection,
and the one place to import the design from: every public name of those modules is
here too (``from deltalib.design import level1, level2, design, ...``).

Orders: the Pareto members are listed best first in the first objective (by increasing
kappa_s^W for the default pair), ties by the next objective.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import budget, sizing
from . import objectives as _objectives
from .config import DesignConfig
from .errors import DeltaError, DesignError
from .geometry import Geometry
from . import interrupt
from .interrupt import interrupt_in
from .level1 import (CHECKPOINT_EVERY_S, CONSTRAINT_NAMES, CONSTRAINT_NAMES_USABLE, PLACEHOLDER_F,
                     ByName, DeltaDesignProblem, GenerationProgress, Level1Result, constraint_names,
                     dominates, evaluate_design, grid_axes, level1, prescribed_axes, prescribed_points,
                     usable_margin)
from .level2 import Level2Result, error_curves, level2, worst_error_points
from .runs import STAGES, as_checkpoint, bars
from .sizing import MEMBER_CHUNK, design_memory, ga_memory, sized, slab_points
from .machine import reject_unserved
from .usable import box_usable, grid_measures, reject_unusable
from .workspace import box_check, grid_slabs

__all__ = [
    "DesignError",
    "PLACEHOLDER_F",
    "CONSTRAINT_NAMES",
    "CONSTRAINT_NAMES_USABLE",
    "constraint_names",
    "usable_margin",
    "DeltaDesignProblem",
    "Level1Result",
    "Level2Result",
    "Member",
    "DesignResult",
    "prescribed_points",
    "prescribed_axes",
    "evaluate_design",
    "level1",
    "level2",
    "design",
    "design_memory",
    "ga_memory",
    "CHECKPOINT_EVERY_S",
    "dominates",
    "error_curves",
    "worst_error_points",
]

# the parts' names from before they had modules of their own
_GenerationProgress, _grid_axes, _slab_points = GenerationProgress, grid_axes, slab_points
_bars, _STAGES, _as_checkpoint, _sized = bars, STAGES, as_checkpoint, sized
_level2_bytes, _GRID_B = sizing.level2_bytes, sizing.GRID_B
_POSE_CHECK_B, _NUMPY_STIFFNESS_B = sizing.POSE_CHECK_B, sizing.NUMPY_STIFFNESS_B


@dataclass(frozen=True)
class Member(ByName):
    """One Pareto member: its ``geometry``, ``objectives`` (dict name -> value; each chosen
    objective also reads as an attribute, ``eta_W`` and ``kappa_W`` by default), its
    Level 2 answer ``level2`` (None, and ``level2_error`` says why, when Level 2 has no
    answer for it) and ``box_inside``, whether the whole box W_P lies inside W
    (:func:`deltalib.workspace.box_check`).  ``error``: None, or why a step of this
    member failed (Level 2 without an answer, or the box check, the singularity measures
    or Level 2 raising), the step named first; such a member is never selected.  ``min_type1``, ``min_type2``: the smallest
    type I and type II measures over the full grid of W_P (NaN if a grid point is
    outside W); ``usable``: the member keeps the config's margins and joint limits over
    the full grid (:func:`deltalib.usable.box_usable`; always True when none are set, and
    for every member :func:`design` returns: the others are in ``DesignResult.rejected``)."""

    geometry: Geometry
    objectives: dict
    level2: Level2Result | None
    level2_error: str | None = None
    box_inside: bool = True
    min_type1: float = float("nan")
    min_type2: float = float("nan")
    usable: bool = True
    error: str | None = None

    @property
    def selectable(self) -> bool:
        """No step failed, Level 2 has an answer, the whole box is inside W and the member
        is usable."""
        return self.error is None and self.level2 is not None and self.box_inside and self.usable

    @property
    def eps_d_deg(self) -> float | None:
        """The allowable actuator error in degrees, or None without a Level 2 answer."""
        return None if self.level2 is None else self.level2.eps_d_deg

    def as_dict(self) -> dict:
        """JSON-ready: a, b, R, r; ``eta_W`` and ``kappa_W`` when they are objectives (the
        layout before objectives were named); ``objectives`` (name -> value); ``eps_d_deg``
        (None without a Level 2 answer), ``box_inside``, ``min_type1`` and ``min_type2``
        (smallest singularity measures over the full grid of W_P, None if a grid point is
        outside W), ``usable``, ``level2_error`` (None or why), ``error`` (None, or why a
        step of the member failed, the step named first)
        and ``level2`` (:meth:`Level2Result.as_dict`, with the limiting ``axis``, or None)."""
        d = self.geometry.as_dict()
        d.update({k: float(self.objectives[k]) for k in ("eta_W", "kappa_W") if k in self.objectives})
        d["objectives"] = {k: float(v) for k, v in self.objectives.items()}
        d["eps_d_deg"] = self.eps_d_deg
        d["box_inside"] = bool(self.box_inside)
        d["min_type1"] = None if not np.isfinite(self.min_type1) else float(self.min_type1)
        d["min_type2"] = None if not np.isfinite(self.min_type2) else float(self.min_type2)
        d["usable"] = bool(self.usable)
        d["level2_error"] = self.level2_error
        d["error"] = self.error
        d["level2"] = None if self.level2 is None else self.level2.as_dict()
        return d


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`design`: the usable Pareto ``members`` (each with its Level 2
    result), the ``selected`` one, the Level 1 result, the total wall time ``seconds``,
    and ``rejected``: the Pareto members dropped for breaking the config's margins or
    joint limits over the full grid of W_P, one dict each with why
    (:func:`deltalib.usable.reject_unusable`; empty when none is set)."""

    members: tuple
    selected: Member
    level1: Level1Result
    seconds: float
    rejected: tuple = ()

    def rejected_line(self) -> str:
        """One line for a text report: how many Pareto members were dropped, and why."""
        if not self.rejected:
            return "rejected: none (every Pareto member keeps the margins over the full grid)"
        return (f"rejected: {len(self.rejected)} Pareto member(s) that break the margins over the "
                "full grid: " + "; ".join(f"(a, b, R, r) = ({r['a']:.4f}, {r['b']:.4f}, {r['R']:.4f}, "
                                            f"{r['r']:.4f}): {r['detail']}" for r in self.rejected))

    def as_dict(self) -> dict:
        """The JSON layout of ``deltalib design --json``: ``pareto`` (the members'
        :meth:`Member.as_dict`), ``selected`` (the same for the selected member),
        ``seconds``, and ``objectives`` (name, sense, unit, description of each, in
        order), ``level2_model``, ``n_evaluations`` (designs Level 1 evaluated), and
        ``rejected`` (the dropped members with why) with their count ``n_rejected``."""
        config = self.level1.config
        return {"pareto": [m.as_dict() for m in self.members], "selected": self.selected.as_dict(),
                "rejected": [dict(r) for r in self.rejected], "n_rejected": len(self.rejected),
                "seconds": float(self.seconds),
                "objectives": [{"name": o.name, "sense": o.sense, "unit": o.unit,
                                "description": o.description}
                               for o in _objectives.resolve(config.objectives)],
                "level2_model": config.error_model, "n_evaluations": int(self.level1.n_evaluations)}



@interrupt.deferring
def design(config: DesignConfig | None = None, *, progress: Callable | bool | None = None,
           backend: str = "auto", checkpoint=None) -> DesignResult:
    """The bi-level cascade: Level 1, Level 2 on every Pareto member, and the selection.

    ``progress``: a callable ``progress(stage, i, n)``, called with stage "level1" after
    each generation and "level2" after each member; or True for progress bars (tqdm.auto:
    widgets in a notebook, text on a terminal); or None.  ``backend``: the kernels'
    backend ("numpy", "numba", "auto").  Level 2 uses ``config.error_model``.

    Before Level 1 starts, the memory of the whole run is estimated
    (:func:`design_memory`) and a run that would not fit is refused
    (:class:`deltalib.budget.MemoryLimitError`, one line naming the estimate and the
    limit; ``config.max_memory_gb`` sets the limit).

    ``checkpoint``: None, or a file where the run keeps what it finished, written
    atomically as it goes: Level 1's state after its last finished generation (see
    :func:`level1`), then Level 1's result and every finished member.  Re-running with the
    same file resumes from there and gives the same result as an uninterrupted run; a file
    written for another config (or backend, or version) is refused with one line
    (:class:`deltalib.checkpoint.CheckpointError`).  A finished run's file holds all of
    it, so a re-run returns at once.

    Every member carries its smallest type I and type II measures over the full grid of
    W_P (on ``backend``).  Members that break the config's margins or joint limits there
    (Level 1 checks them on a coarse grid only) are dropped: ``members`` is the usable
    Pareto set, and ``rejected`` lists the others with the test each fails.  A member
    whose box check, measures or Level 2 fails carries the reason in ``error`` and the run
    goes on.  The selected member is, among the members with no error whose whole box is
    inside W and for which Level 2 has an answer, the one with the largest eps_d; ties go
    to the better first objective, then the next (the smaller kappa_s^W with the default
    objectives).  Raises :class:`DesignError` if every member is rejected or none is
    selectable (saying why: every member failed, with the first reason, or which tests
    the members passed).
    """
    config = DesignConfig() if config is None else config
    with budget.limited(config.max_memory_gb, "limits.max_memory_gb"):
        need = design_memory(config, backend)
        what, fewer = sized(config, need)
        budget.check(f"the design over {what}", need, fewer)
        ck = as_checkpoint(checkpoint, config, backend)
        close = None
        if progress is True:
            progress, close = bars(STAGES)
        try:
            return _design(config, progress, backend, ck)
        finally:
            if close is not None:
                close()


def _member_measures(g: Geometry, config: DesignConfig, backend: str = "auto") -> dict:
    """Smallest type I / type II measures of a member over the full grid of W_P, and
    whether it keeps the config's margins and joint limits there (on ``backend``).  With
    none set only the measures are computed (the modes and limits are not checked: the
    thesis's problem), one slab of about :data:`MEMBER_CHUNK` points at a time, generated
    from the grid's axes (:func:`deltalib.workspace.grid_slabs`)."""
    if config.limits.trivial:
        t1, t2 = math.inf, math.inf
        axes = prescribed_axes(g, config.box, config.center, config.grid)
        try:
            for _, pts in grid_slabs(axes, MEMBER_CHUNK):
                m1, m2 = grid_measures(g, pts, backend=backend)
                t1, t2 = min(t1, float(m1.min())), min(t2, float(m2.min()))
        except DeltaError:  # a grid point outside W
            return dict(min_type1=float("nan"), min_type2=float("nan"), usable=True)
        return dict(min_type1=t1, min_type2=t2, usable=True)
    us = box_usable(g, config.box, config.center, n=config.grid, limits=config.limits, backend=backend)
    return dict(min_type1=us.min_type1, min_type2=us.min_type2, usable=us.usable)


def _why(step: str, exc: Exception) -> str:
    """One line: the failed step and the exception (its type too when not deltalib's).
    An interrupt wrapped by compiled code (:func:`deltalib.interrupt.interrupt_in`) is
    raised again: it is not the member's failure."""
    stop = interrupt_in(exc)
    if stop is not None:
        raise stop from None
    text = str(exc).replace("\n", " ")
    return f"{step}: {text}" if isinstance(exc, DeltaError) else f"{step}: {type(exc).__name__}: {text}"


def _member(g: Geometry, values: dict, config: DesignConfig, backend: str) -> Member:
    """One Pareto member's steps; a step that fails is recorded in ``error`` (the first
    failure) and the later steps still run, so that the member says all it can.
    KeyboardInterrupt (Ctrl-C, SIGTERM) is not caught."""
    errors = []
    try:
        inside = box_check(g, config.box, config.center).box_inside
    except Exception as exc:  # noqa: BLE001 - one member's failure is not the run's
        inside = False
        errors.append(_why("box check", exc))
    try:
        keep = _member_measures(g, config, backend)
    except Exception as exc:  # noqa: BLE001
        keep = dict(min_type1=float("nan"), min_type2=float("nan"), usable=False)
        errors.append(_why("singularity measures", exc))
    res, l2err = None, None
    try:
        res = level2(g, config.targets, box=config.box, center=config.center,
                     grid=config.grid, eps_deg=config.eps_deg, model=config.error_model,
                     backend=backend)
    except DesignError as exc:  # Level 2 has no answer for this member
        l2err = str(exc)
        errors.append(_why("Level 2", exc))
    except Exception as exc:  # noqa: BLE001
        l2err = _why("Level 2", exc)[len("Level 2: "):]
        errors.append(_why("Level 2", exc))
    return Member(g, values, res, l2err, inside, **keep, error=errors[0] if errors else None)


def _design(config: DesignConfig, progress, backend: str, ck) -> DesignResult:
    start = time.perf_counter()
    saved = None if ck is None else ck.load()
    if saved is not None and saved.get("stage") == "level2":
        l1, members = saved["level1"], list(saved["members"])
        if progress:
            progress("level1", config.generations, config.generations)
    else:
        cb1 = None if not progress else (lambda i, n: progress("level1", i, n))
        l1 = level1(config, progress=cb1, backend=backend, checkpoint=ck)
        members = []
    names = tuple(l1.objectives)
    for k in range(len(members), len(l1)):
        g = l1.geometries[k]
        values = {name: float(l1.objectives[name][k]) for name in names}
        members.append(_member(g, values, config, backend))
        if ck is not None:
            ck.save({"stage": "level2", "level1": l1, "members": list(members)})
        if progress:
            progress("level2", k + 1, len(l1))
    # --- the usable Pareto set: a member that breaks the margins or joint limits over the
    # full grid of W_P (Level 1 checks them on a coarse grid) is dropped and listed, with
    # the test it fails, in ``rejected`` (deltalib.usable.reject_unusable)
    members, rejected = reject_unusable(members, config.box, config.center, n=config.grid,
                                        limits=config.limits, backend=backend)
    # --- with a [motor] and a [task]: a member whose motors cannot serve the task at every
    # point of the full grid of W_P (Level 1 checks the coarse grid) is dropped too
    # (deltalib.machine.reject_unserved)
    members, unserved = reject_unserved(members, config.machine, config.box, config.center, n=config.grid)
    rejected = rejected + unserved
    if not members:
        raise DesignError(f"every one of the {len(rejected)} Pareto members breaks the margins, joint "
                          f"limits or the motors' limits over the full grid of W_P: "
                          + "; ".join(r["detail"] for r in rejected))
    ok = [m for m in members if m.selectable]
    if not ok:
        if all(m.level2 is None for m in members) and all(m.level2_error for m in members):
            raise DesignError(f"Level 2 has no answer for any of the {len(members)} Pareto members: "
                              + members[0].level2_error)
        if all(m.error is not None for m in members):
            raise DesignError(f"every one of the {len(members)} Pareto members failed; the first: "
                              + members[0].error)
        dropped = (f" ({len(rejected)} more were dropped for breaking the margins over the full "
                   "grid)" if rejected else "")
        raise DesignError(f"no Pareto member is selectable: of {len(members)} members, "
                          f"{sum(m.box_inside for m in members)} have the whole box inside W, "
                          f"{sum(m.level2 is not None for m in members)} a Level 2 answer and "
                          f"{sum(m.error is None for m in members)} no failed step, but none all of "
                          f"these{dropped}")
    objs = _objectives.resolve(names)
    selected = min(ok, key=lambda m: (-m.level2.eps_d_rad,
                                      *(float(o.better_first(m.objectives[o.name])) for o in objs)))
    return DesignResult(tuple(members), selected, l1, time.perf_counter() - start, rejected)
