"""Kernels compiled ahead of use: ``make kernels`` (and so ``make test``) calls
:func:`compile_kernels` once, so that the processes that follow load the kernels from
numba's on-disk cache instead of each compiling them."""

from __future__ import annotations

import time

from . import accuracy, casestudy, stiffness, workspace
from .backend import HAVE_NUMBA
from .geometry import Geometry

__all__ = ["compile_kernels"]


def compile_kernels() -> float:
    """Compile the kernels that Level 1 and Level 2 call on the grid of W_P into numba's
    on-disk cache, and return the seconds it took (0 without numba).

    A kernel compiles on its first call in a process and is then loaded from the cache by
    every later process.  In a fresh clone this took 3.6 min on the 2-core AMD EPYC, most
    of it the pruned reduction's bounds (:mod:`deltalib.kernels.boxes`).  Processes that
    start before the cache holds a kernel each compile it again, so ``make test`` calls
    this once before its parallel stages."""
    if not HAVE_NUMBA:
        return 0.0

    start = time.perf_counter()
    g = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))  # the thesis's G*, cm
    axes = workspace.box_axes(casestudy.BOX, g.home, casestudy.GRID)
    stiffness.grid_indices(g, *axes, invalid="nan", backend="numba")
    small = workspace.box_grid(casestudy.BOX, g.home, (5, 5, 4))
    accuracy.workspace_errors(g, small, 1e-3, backend="numba")
    return time.perf_counter() - start
