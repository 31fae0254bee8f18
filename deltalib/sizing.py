"""The memory a design needs, estimated before it starts (for :mod:`deltalib.budget`).

Each step of the cascade has an estimate in bytes per grid point plus fixed bytes:
Level 1's evaluation of one design (nothing per point on the compiled path with the
stiffness extrema, one slab of the grid on the numpy path, a per-point field for
objectives such as gci) and NSGA-II's own arrays (:func:`ga_memory`, quadratic in the
population); Level 2 over the grid of W_P (:func:`level2_bytes`); a member's singularity
measures and, with margins or joint limits, its pose check over the full grid, one slab
at a time.  :func:`design_memory` is the largest of them; :func:`deltalib.design.design`,
:func:`deltalib.level1.level1` and :func:`deltalib.level2.level2` refuse work above the
limit before it starts.  The per-point figures are peaks measured with tracemalloc
(numpy 2.4), plus about 12 %; tests/test_memory.py holds them against measured peaks.
"""

from __future__ import annotations

import math

import numpy as np

from . import backend as _backend
from . import budget
from . import objectives as _objectives
from .config import DesignConfig
from .workspace import SLAB_POINTS

__all__ = ["MEMBER_CHUNK", "design_memory", "ga_memory", "level1_memory", "level2_bytes",
           "slab_points", "sized", "grid_shape"]


def grid_shape(grid) -> tuple:
    """A grid as three integers (a single number for all three axes)."""
    return tuple(int(k) for k in ((grid,) * 3 if np.isscalar(grid) else grid))


#: Chunk of points of the per-member measures over the full grid (bounded memory).
MEMBER_CHUNK = 65536
# Bytes per grid point of the steps:
GRID_B = budget.GRID_BYTES_PER_POINT  # the grid of W_P (workspace.box_grid)
NUMPY_STIFFNESS_B = 850  # stiffness indices per point, numpy path (a field, or one slab at a time)
NUMBA_FIELD_B = 110  # a per-point stiffness field, compiled path (values, status, NaN mode)
NUMPY_CORNERS_B = 2700  # Algorithm 1 per point, numpy path (one chunk of 65,536 at a time)
FIRST_ORDER_B = 480  # first-order errors per point (one chunk at a time)
SINGULAR_B = 400  # singularity measures per point (one chunk at a time)
POSE_CHECK_B = 520  # usable.box_usable's pose check per point (one slab of the grid at a time)
# NSGA-II's own memory grows with the square of the population: pymoo's duplicate
# elimination (DefaultDuplicateElimination) holds the distances between every offspring
# and every member, with their indices and masks (about 17 B a pair measured), besides a
# few kB per individual (its Individual object, X, F, G and the mating's arrays)
GA_PAIR_B = 20
GA_INDIVIDUAL_B = 4000


def level2_bytes(model: str, backend: str) -> tuple[float, float]:
    """(bytes per point, fixed bytes) of Level 2 over a grid, the grid included."""
    if model == "first_order":
        return GRID_B, MEMBER_CHUNK * FIRST_ORDER_B
    if _backend.select(backend) == "numba":
        return GRID_B + 1, 0.0  # the kernels reduce: no per-point array but the grid
    return GRID_B, MEMBER_CHUNK * NUMPY_CORNERS_B  # one chunk of corners at a time


def ga_memory(config: DesignConfig) -> float:
    """Estimated peak memory of NSGA-II's own arrays for ``config.population``, bytes (not
    counting the designs' evaluations): quadratic in the population, 20 MB at 1,000 and
    2 GB at 10,000 individuals."""
    n = float(min(int(config.population), 10**100))  # beyond, any limit is exceeded anyway
    return GA_PAIR_B * n**2 + GA_INDIVIDUAL_B * n


def sized(config: DesignConfig, nbytes: float) -> tuple[str, str]:
    """What the budget's message names (the grid, and the population when its share of
    ``nbytes`` matters) and what it advises making smaller."""
    what, ga = budget.describe(config.grid), ga_memory(config)
    if ga >= 0.25 * nbytes and ga >= 10**8:
        return f"{what} with a population of {config.population:,}", "a smaller population"
    return what, budget.FEWER["points"]


def design_memory(config: DesignConfig, backend: str = "auto") -> float:
    """Estimated peak memory of :func:`deltalib.design.design` for ``config``, bytes: the larger of Level 1
    (per design: nothing per grid point on the compiled path with the stiffness extrema,
    one slab of the grid on the numpy path; a per-point field for objectives such as gci)
    and a member's steps (Level 2 over the grid of W_P; the singularity measures and, with
    margins or joint limits, the full-grid pose check, both one slab at a time).  Level 1
    counts NSGA-II's own memory too (:func:`ga_memory`), which grows with the square of
    the population."""
    n = math.prod(config.grid)
    slab = slab_points(config)
    level1 = level1_memory(config, backend)
    per2, fixed2 = level2_bytes(config.error_model, backend)
    steps = [per2 * n + fixed2, (GRID_B + SINGULAR_B) * slab]
    if not config.limits.trivial:
        steps.append((GRID_B + POSE_CHECK_B) * slab)
    return max(level1, max(steps))


def level1_memory(config: DesignConfig, backend: str) -> float:
    """Level 1's part of :func:`design_memory`: one design's grid work and NSGA-II's own."""
    n = math.prod(config.grid)
    field_ = any(o.measure is None or o.measure.name != "stiffness_extrema"
                 for o in _objectives.resolve(config.objectives))
    if _backend.select(backend) == "numba":
        grid = (NUMBA_FIELD_B + GRID_B) * n if field_ else 0.0
    else:
        grid = (NUMPY_STIFFNESS_B + GRID_B) * (n if field_ else slab_points(config))
    return grid + ga_memory(config)


def slab_points(config: DesignConfig) -> int:
    """Points of the largest slab of whole x-planes (workspace.grid_slabs) in which the
    numpy stiffness extrema, a member's measures and box_usable go over the grid: their
    memory does not grow with the grid."""
    return min(math.prod(config.grid), max(SLAB_POINTS, config.grid[1] * config.grid[2]))
