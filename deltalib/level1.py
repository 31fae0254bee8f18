"""Level 1 of the design (thesis sections 5.1, 6.1): the Pareto set by NSGA-II.

Find designs G = (a, b, R, r) within the side constraints whose prescribed workspace W_P
lies inside the workspace W and that are Pareto-optimal for the chosen objectives over
W_P.  The objectives are data (:mod:`deltalib.objectives`): ``config.objectives`` names
them, default the thesis's pair (eqs. 3.9, 3.11):

* kappa_s^W = max over W_P of the stiffness index 1/sigma_min(K): *minimised* (stiffer);
* eta_s^W = min over W_P of the condition index sigma_min/sigma_max: *maximised*
  (closer to isotropic).  The thesis writes "minimize (eta_s^W, kappa_s^W)", which read
  literally would favour an anisotropic stiffness; what its Appendix GA script does is
  minimise 1/eta_s (the "inverse condition number") at a single point, i.e. maximise
  eta_s.  We maximise eta_s^W (pymoo minimises -eta_s^W), as the chapter's aim of
  "maximum uniform stiffness" requires.

The problem (:class:`DeltaDesignProblem`, a pymoo problem naming its objectives and
constraints) is solved with NSGA-II (Deb et al. 2002, in pymoo) with the thesis's
settings (Table 6-3).  A design is feasible when (i) it assembles at theta = 0
(b > |R + a - r|), (ii) the workspace constraint holds: by default (``constraint =
"corners"``) the thesis's test, the eight corners of W_P strictly inside W (eq. 2.41),
or with ``constraint="box"`` the whole box (:func:`deltalib.workspace.box_check`), and
(iii) every point of the grid of W_P is reachable and regular, so that the objectives
exist.  The objectives of an infeasible design are not computed: it gets a finite
placeholder (:data:`PLACEHOLDER_F` for the default pair), which never matters because
pymoo's constraint domination ranks infeasible designs by their constraint violation only.

:func:`level1` runs the GA one generation at a time, so that its state can be kept in a
checkpoint between generations (:mod:`deltalib.runs`).  The Pareto members are listed
best first in the first objective (by increasing kappa_s^W for the default pair), ties
by the next objective.
"""

from __future__ import annotations

import pickle
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.callback import Callback
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM

from . import budget, casestudy, interrupt
from . import objectives as _objectives
from .config import DesignConfig
from .errors import DesignError, GeometryError
from .geometry import Geometry
from .objectives import GridPoints
from .runs import STAGES, as_checkpoint, bars
from .sizing import level1_memory, sized
from .usable import COARSE_GRID, pose_check
from .workspace import box_axes, box_check, box_corners, box_grid, h

__all__ = ["PLACEHOLDER_F", "CONSTRAINT_NAMES", "CONSTRAINT_NAMES_USABLE", "constraint_names",
           "usable_margin", "served_margin", "prescribed_points", "prescribed_axes", "grid_axes", "evaluate_design",
           "dominates", "best_first", "ByName", "Level1Result", "DeltaDesignProblem",
           "GenerationProgress", "CHECKPOINT_EVERY_S", "level1"]


#: Objective values (kappa_s^W, -eta_s^W) given, with the default objectives, to a design
#: that fails a constraint (each objective's ``placeholder``, in the order of the config).
PLACEHOLDER_F = tuple(_objectives.OBJECTIVES[n].placeholder for n in _objectives.DEFAULT_OBJECTIVES)
#: The three inequality constraints of Level 1 (feasible when <= 0), in order.
CONSTRAINT_NAMES = ("assembly", "workspace", "grid")
#: With margins or joint limits set (``config.limits`` not trivial) a fourth constraint,
#: the usable workspace over a coarse grid of W_P (:data:`deltalib.usable.COARSE_GRID`).
CONSTRAINT_NAMES_USABLE = CONSTRAINT_NAMES + ("usable",)


def constraint_names(config: DesignConfig) -> tuple:
    """The Level 1 constraints for ``config``: :data:`CONSTRAINT_NAMES`, plus "usable"
    when margins or joint limits are set (with none set, nothing is checked: no cost),
    plus "served" when the config's machine has a ``[motor]`` limit and a ``[task]``
    (:func:`served_margin`)."""
    names = CONSTRAINT_NAMES if config.limits.trivial else CONSTRAINT_NAMES_USABLE
    return names + (("served",) if config.machine.serves else ())


def served_margin(geometry: Geometry, config: DesignConfig, n=None) -> float:
    """The "served" constraint value (feasible when <= 0) over an ``n`` grid of W_P
    (default :data:`deltalib.machine.SERVED_GRID`, 5 x 5 x 4): the largest demand of the config's
    ``[task]`` over the ``[motor]``'s limit at any grid point, minus 1
    (:func:`deltalib.machine.demand_margin`; +1 when a point is unreachable or
    singular).  The design itself holds the same test over the full grid."""
    from .machine import SERVED_GRID, demand_margin

    center = geometry.home if config.center is None else np.asarray(config.center, float)
    pts = box_grid(config.box, center, SERVED_GRID if n is None else n).reshape(-1, 3)
    return demand_margin(geometry, config.machine, pts)


def usable_margin(geometry: Geometry, config: DesignConfig, n=None) -> float:
    """The "usable" constraint value (feasible when <= 0) over an ``n`` grid of W_P
    (default :data:`deltalib.usable.COARSE_GRID`, 11 x 11 x 9): when every grid point is
    in W, in home's working and assembly modes and within the joint limits,
    max(min_type1 - smallest type I measure, min_type2 - smallest type II measure);
    otherwise 1 + the fraction of grid points that fail those tests."""

    lim = config.limits
    center = geometry.home if config.center is None else np.asarray(config.center, float)
    pts = box_grid(config.box, center, COARSE_GRID if n is None else n).reshape(-1, 3)
    chk = pose_check(geometry, pts, lim)
    hard = chk.reachable & chk.working & chk.assembly & chk.joints
    if not hard.all():
        return 1.0 + float(np.mean(~hard))
    t1, t2 = float(np.min(chk.type1)), float(np.min(chk.type2))
    if t1 <= 0.0 or t2 <= 0.0:
        return 1.0
    return max(lim.min_type1 - t1, lim.min_type2 - t2)


_VAR_NAMES = ("a", "b", "R", "r")


def prescribed_points(geometry: Geometry, box, center=None, grid=casestudy.GRID) -> np.ndarray:
    """Grid of the prescribed workspace W_P (faces included), shape (nx ny nz, 3).

    ``center`` defaults to the home position of ``geometry`` (all theta_1i = 0, as the
    case study places W_P, Fig. 6-1)."""
    center = geometry.home if center is None else center
    return box_grid(box, center, grid).reshape(-1, 3)


def _corner_margin(geometry: Geometry, box, center) -> float:
    """max_i,corner h_i / (4 a^2 b^2): negative when the eight corners are strictly inside W."""
    hv = h(geometry, box_corners(box, center))
    return float(hv.max() / (4.0 * geometry.a**2 * geometry.b**2))


def grid_axes(config: DesignConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The axes of the grid of W_P about the origin, as :func:`box_grid` lays them out."""
    return box_axes(config.box, (0.0, 0.0, 0.0), config.grid)


def prescribed_axes(geometry: Geometry, box, center=None, grid=casestudy.GRID):
    """The axes (xs, ys, zs) of :func:`prescribed_points`' grid, nothing per point."""
    return box_axes(box, geometry.home if center is None else center, grid)


def evaluate_design(geometry: Geometry, config: DesignConfig, axes=None, *, backend: str = "auto"):
    """Level 1 evaluation of one design: ``(F, G)``.

    ``F``: the objectives ``config.objectives`` in the form pymoo minimises (a "max"
    objective negated; (kappa_s^W, -eta_s^W) by default), or each objective's placeholder
    (:data:`PLACEHOLDER_F` by default) when the design is infeasible.
    ``G`` = three constraint values (:data:`CONSTRAINT_NAMES`), feasible when every one
    is <= 0: [assembly (|R + a - r| - b) / b, workspace margin max h_i / (4 a^2 b^2) at
    the corners (the default, the thesis's test) or over the box with
    ``constraint="box"``, 0 if every grid point of W_P is reachable and regular else 1],
    and with margins or joint limits set a fourth, :func:`usable_margin` over the coarse
    grid, and with a ``[motor]`` and a ``[task]`` one more, :func:`served_margin`
    (:func:`constraint_names`).  The objectives that evaluate the machine
    (``cycle_time``, ``f_min``) receive ``config.machine``.
    ``axes``: the axes of the grid of W_P about the origin (precomputed by the
    optimiser); the objectives receive the grid as its axes
    (:class:`deltalib.objectives.GridPoints`), so the kappa_W / eta_W pass
    (:func:`deltalib.stiffness.grid_indices`) never builds it, and objectives that reduce
    the same measure share one kernel pass.  ``backend``: the stiffness kernels' backend
    ("numpy", "numba" or "auto").
    """
    objs = _objectives.resolve(config.objectives)
    placeholder = tuple(o.placeholder for o in objs)
    a, b, R, r = geometry.a, geometry.b, geometry.R, geometry.r
    g_asm = (abs(R + a - r) - b) / b
    center = geometry.home if config.center is None else np.asarray(config.center, float)
    if config.constraint == "corners":
        g_ws = _corner_margin(geometry, config.box, center)
    else:
        g_ws = box_check(geometry, config.box, center).worst_h_relative  # h / (4 a^2 b^2)
    n_extra = len(constraint_names(config)) - len(CONSTRAINT_NAMES)
    if g_ws >= 0.0:  # eq. 2.41 is strict: a corner on the boundary of W fails
        return placeholder, (g_asm, max(g_ws, 1e-16), 1.0) + (1.0,) * n_extra
    extra = ()
    if not config.limits.trivial:
        g_us = usable_margin(geometry, config)
        if g_us > 0.0:  # not usable: skip the objectives (and the motors' test)
            return placeholder, (g_asm, g_ws, 1.0, g_us) + (1.0,) * (n_extra - 1)
        extra = (g_us,)
    if config.machine.serves:
        g_sv = served_margin(geometry, config)
        if g_sv > 0.0:  # the motors cannot serve the task everywhere: skip the objectives
            return placeholder, (g_asm, g_ws, 1.0) + extra + (g_sv,)
        extra += (g_sv,)
    axes = grid_axes(config) if axes is None else axes
    points = GridPoints(*(ax + c for ax, c in zip(axes, center)))
    values = _objectives.evaluate(objs, geometry, points, backend=backend,
                                  machine=config.machine if config.machine.given else None)
    if values is None:  # a grid point outside W or singular: the objectives do not exist
        return placeholder, (g_asm, g_ws, 1.0) + extra
    return tuple(o.minimised(values[o.name]) for o in objs), (g_asm, g_ws, 0.0) + extra


def dominates(f1, f2) -> bool:
    """Pareto dominance (Definition 1, section 5.1) for minimised objective vectors."""
    f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
    return bool(np.all(f1 <= f2) and np.any(f1 < f2))


def best_first(objs, values: dict) -> np.ndarray:
    """Indices best first in the first objective, ties by the next ones."""
    keys = [o.better_first(values[o.name]) for o in objs]
    return np.lexsort(keys[::-1])


class ByName:
    """Objectives read as attributes (``result.kappa_W``) when they were chosen."""

    def __getattr__(self, name):
        objs = self.__dict__.get("objectives")
        if objs is not None and name in _objectives.OBJECTIVES:
            if name in objs:
                return objs[name]
            raise AttributeError(f"{name} is not an objective of this run "
                                 f"(objectives: {', '.join(objs)})")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")



@dataclass(frozen=True)
class Level1Result(ByName):
    """The Pareto set of Level 1.

    ``geometries``: the Pareto-optimal designs, best first in the first objective, ties
    by the next (by increasing kappa_s^W for the default objectives);
    ``objectives``: dict name -> array of their values, in the order of
    ``config.objectives``; each chosen objective also reads as an attribute
    (``eta_W``, ``kappa_W`` by default, eqs. 3.11, 3.9); ``constraints``: (n, 3), or (n, 4) with margins,
    constraint values of :func:`evaluate_design` (all <= 0); ``n_evaluations``: designs
    evaluated, as pymoo's evaluator counts them; ``seconds``: wall time; ``config``: the
    settings used.
    """

    geometries: tuple
    objectives: dict
    constraints: np.ndarray
    n_evaluations: int
    seconds: float
    config: DesignConfig = field(repr=False)

    def __len__(self) -> int:
        return len(self.geometries)

    @property
    def F(self) -> np.ndarray:
        """(n, m) objective values in the form pymoo minimises (a "max" objective negated)."""
        objs = _objectives.resolve(self.objectives)
        return np.column_stack([o.better_first(self.objectives[o.name]) for o in objs])


class DeltaDesignProblem(Problem):
    """Level 1 as a pymoo problem: variables a, b, R, r within the side constraints;
    objectives ``objective_names`` (``config.objectives``, minimised in pymoo's form:
    a "max" objective is negated); inequality constraints :data:`CONSTRAINT_NAMES`
    (:func:`evaluate_design`).  ``backend``: the stiffness kernels' backend."""

    var_names = _VAR_NAMES
    constraint_names = CONSTRAINT_NAMES

    def __init__(self, config: DesignConfig, *, backend: str = "auto") -> None:
        self.config = config
        self.backend = backend
        self.objectives = _objectives.resolve(config.objectives)
        self.objective_names = tuple(o.name for o in self.objectives)
        self.axes = grid_axes(config)
        self.constraint_names = constraint_names(config)
        super().__init__(n_var=4, n_obj=len(self.objectives), n_ieq_constr=len(self.constraint_names),
                         xl=np.array([config.bounds[k][0] for k in _VAR_NAMES]),
                         xu=np.array([config.bounds[k][1] for k in _VAR_NAMES]), vtype=float)

    def __reduce__(self):
        # a checkpoint pickles the algorithm, which holds the problem: rebuild it from its
        # config (the objectives' functions are found again by name)
        return (DeltaDesignProblem, (self.config,), {"backend": self.backend})

    def __setstate__(self, state):
        self.backend = state["backend"]

    def _evaluate(self, X, out, *args, **kwargs):
        F = np.empty((len(X), self.n_obj))
        G = np.empty((len(X), self.n_ieq_constr))
        placeholder = tuple(o.placeholder for o in self.objectives)
        for k, (a, b, R, r) in enumerate(X):
            interrupt.check()  # a safe point between two designs
            try:
                geom = Geometry(a=a, b=b, R=R, r=r)
            except GeometryError:  # cannot assemble at theta = 0
                F[k] = placeholder
                G[k] = ((abs(R + a - r) - b) / b,) + (1.0,) * (self.n_ieq_constr - 1)
                continue
            F[k], G[k] = evaluate_design(geom, self.config, self.axes, backend=self.backend)
        out["F"], out["G"] = F, G



class GenerationProgress(Callback):
    """pymoo callback: ``progress(generation, generations)`` after each generation.  The
    callable is not part of a checkpoint (it is set again on resuming)."""

    def __init__(self, progress, generations: int) -> None:
        super().__init__()
        self.progress, self.generations = progress, generations

    def notify(self, algorithm):
        if self.progress:
            self.progress(algorithm.n_gen, self.generations)

    def __getstate__(self):
        return {**self.__dict__, "progress": None}


#: Least wall time between two checkpoint writes during Level 1, seconds (the last finished
#: generation is also written when Level 1 ends or is interrupted).
CHECKPOINT_EVERY_S = 1.0


@interrupt.deferring  # Ctrl-C in a notebook too is acted on at a safe point
def level1(config: DesignConfig | None = None, *, progress: Callable | bool | None = None,
           backend: str = "auto", checkpoint=None) -> Level1Result:
    """Level 1 design by NSGA-II (sections 5.1, 6.1).

    Parameters
    ----------
    config : DesignConfig, default the thesis's case study (Table 6-3 settings,
        80 x 80 x 40 grid, side constraints of section 6.1, objectives kappa_W and eta_W,
        the corner test as the workspace constraint).
    progress : callable(generation, generations), called after each generation, or
        True for a progress bar (tqdm.auto: a widget in a notebook), or None.
    backend : the stiffness kernels' backend, "numpy", "numba" or "auto".
    checkpoint : None, or a file (path) where the state of the GA after its last finished
        generation is kept: written atomically at most every :data:`CHECKPOINT_EVERY_S`
        seconds, when Level 1 ends, and when it is interrupted (KeyboardInterrupt); a
        re-run with the same file resumes from it and gives the same Pareto set as an
        uninterrupted run.  A file written for another config is refused
        (:class:`deltalib.checkpoint.CheckpointError`).

    The GA settings map onto pymoo as follows: population ``config.population``;
    ``config.generations`` generations (the run always goes the full count; the thesis's
    function tolerance 1e-6 is a MATLAB stopping rule with no pymoo twin); simulated
    binary crossover applied to a mating pair with probability ``config.crossover``;
    polynomial mutation of each variable with probability ``config.mutation``.
    ``config.seed`` fixes every random draw: the same seed gives the same Pareto set.

    Raises :class:`DesignError` when the final population holds no feasible design, and
    :class:`deltalib.budget.MemoryLimitError` before it starts when its memory (the grid
    work of an evaluation and NSGA-II's own, :func:`ga_memory`) would exceed the limit.
    """
    config = DesignConfig() if config is None else config
    with budget.limited(config.max_memory_gb, "limits.max_memory_gb"):
        need = level1_memory(config, backend)
        what, fewer = sized(config, need)
        budget.check(f"Level 1 over {what}", need, fewer)
    ck = as_checkpoint(checkpoint, config, backend)
    saved = None if ck is None else ck.load()
    if saved is not None and saved.get("stage") != "level1":
        return saved["level1"]  # Level 1 was finished
    close = None
    if progress is True:
        bar, close = bars(STAGES)
        progress = lambda i, n: bar("level1", i, n)  # noqa: E731
    try:
        return _level1(config, progress, backend, ck, saved)
    finally:
        if close is not None:
            close()


def _level1(config: DesignConfig, progress, backend: str, ck, saved) -> Level1Result:
    start = time.perf_counter()
    before = 0.0  # wall time of the runs before this one (resumed from a checkpoint)
    if saved is not None:
        algorithm = pickle.loads(saved["algorithm"])
        algorithm.callback.progress = progress
        before = float(saved.get("seconds", 0.0))
        problem = algorithm.problem
        if progress:
            progress(algorithm.n_gen - 1, config.generations)
    else:
        problem = DeltaDesignProblem(config, backend=backend)
        algorithm = NSGA2(pop_size=config.population, crossover=SBX(prob=config.crossover, eta=15),
                          mutation=PM(prob=1.0, prob_var=config.mutation, eta=20),
                          eliminate_duplicates=True)
        # what pymoo's minimize(problem, algorithm, ("n_gen", G), seed=...) does, one
        # generation at a time so that the state can be kept between generations
        algorithm.setup(problem, termination=("n_gen", config.generations), seed=config.seed,
                        callback=GenerationProgress(progress, config.generations),
                        verbose=False, save_history=False)
    snapshot, written, last_write = None, True, time.perf_counter()

    def state():
        return {"stage": "level1", "algorithm": snapshot,
                "seconds": before + time.perf_counter() - start}

    try:
        while algorithm.has_next():
            interrupt.check()  # and between two generations
            algorithm.next()
            if ck is not None:
                snapshot, written = pickle.dumps(algorithm, protocol=pickle.HIGHEST_PROTOCOL), False
                if time.perf_counter() - last_write >= CHECKPOINT_EVERY_S:
                    ck.save(state())
                    written, last_write = True, time.perf_counter()
    except BaseException:  # Ctrl-C, SIGTERM, or an error: keep the last finished generation
        if ck is not None and not written and snapshot is not None:
            ck.save(state())
        raise
    res = algorithm.result()
    seconds = before + time.perf_counter() - start
    opt = res.opt
    G = np.empty((0, problem.n_ieq_constr)) if opt is None else opt.get("G")
    feasible = np.all(G <= 0.0, axis=1)
    if not feasible.any():
        lo = {k: v for k, v in config.bounds.items()}
        raise DesignError(f"Level 1 found no feasible design within the side constraints {lo} "
                          f"for the box {list(config.box)} after {config.generations} generations "
                          f"(workspace constraint: {config.constraint})")
    X, F, G = opt.get("X")[feasible], opt.get("F")[feasible], G[feasible]
    objs = problem.objectives
    values = {o.name: o.better_first(F[:, j]) for j, o in enumerate(objs)}  # undo the negation
    order = best_first(objs, values)
    geoms = tuple(Geometry(a=x[0], b=x[1], R=x[2], r=x[3]) for x in X[order])
    result = Level1Result(geoms, {name: v[order] for name, v in values.items()}, G[order],
                          int(algorithm.evaluator.n_eval), seconds, config)
    if ck is not None:
        ck.save({"stage": "level2", "level1": result, "members": []})
    return result
