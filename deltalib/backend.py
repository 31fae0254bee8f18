"""The choice of backend, defined once: ``backend="auto" | "numpy" | "numba"``.

The model functions that evaluate many points (:func:`deltalib.stiffness.stiffness_indices`,
:func:`~deltalib.stiffness.workspace_indices`, :func:`~deltalib.stiffness.grid_indices`,
:func:`deltalib.accuracy.geometric_error`, :func:`~deltalib.accuracy.workspace_errors`)
take this keyword.  ``"numpy"`` is the vectorised reference path of each model;
``"numba"`` runs the compiled kernels of :mod:`deltalib.kernels`; ``"auto"`` (the default)
picks numba when it is installed.  Both give the same numbers to rounding (the tests hold
them to 1e-9 relative; the differences seen there are about 5e-15 for the stiffness
indices and 2e-12 for the geometric errors) and the same errors, each naming the point
where the caller put it.

numba is optional and heavy: this module checks that it is installed without importing it,
and :func:`kernels` imports the kernels (and so numba) the first time a model runs the
numba backend, so ``import deltalib`` never loads it.  Kernels compile on first use and are
cached on disk.
"""

from __future__ import annotations

import os
from importlib.util import find_spec

from . import interrupt
from .errors import DeltaError

__all__ = ["BACKENDS", "HAVE_NUMBA", "select", "kernels", "threads"]

#: Accepted values of the ``backend`` keyword.
BACKENDS = ("auto", "numpy", "numba")
#: Whether numba is installed (checked without importing it).
HAVE_NUMBA = find_spec("numba") is not None


def select(backend: str) -> str:
    """Resolve ``backend`` to ``"numpy"`` or ``"numba"``.

    ``"auto"`` is numba when installed, else numpy.  ``"numba"`` without numba installed
    raises :class:`~deltalib.errors.DeltaError`, as does an unknown name.
    """
    if backend not in BACKENDS:
        raise DeltaError(f"backend={backend!r}: choose one of {', '.join(map(repr, BACKENDS))}")
    if backend == "auto":
        return "numba" if HAVE_NUMBA else "numpy"
    if backend == "numba" and not HAVE_NUMBA:
        raise DeltaError("backend='numba' needs the numba package, which is not installed")
    return backend


def kernels(module: str = "drivers"):
    """A module of the kernel layer, ``deltalib.kernels.<module>``, imported on first use:
    by default the drivers the models call, ``"tolerance"`` for the manufacturing
    tolerance model's kernels, ``"singular"`` for the usable workspace's pose check,
    ``"robot"`` for the robot as built, or ``"pruning"`` for the pruned stiffness reduction."""
    if module not in _KERNELS:
        # OpenMP worker threads that spin between parallel regions take the core from the
        # Python thread that prepares the next call: on a 2-core machine that more than
        # doubled the time of a Level 1 evaluation.  Sleeping workers, unless the user chose
        # otherwise (read when numba starts its threading layer, at the first parallel call).
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        # these import numba: an optional, heavy dependency
        if module == "drivers":
            from .kernels import drivers as loaded

            # a signal is acted on between two compiled calls, never inside one
            loaded.guard = interrupt.compiled
        elif module == "tolerance":
            from .kernels import tolerance as loaded
        elif module == "singular":
            from .kernels import singular as loaded
        elif module == "robot":
            from .kernels import robot as loaded
        elif module == "pruning":
            # the drivers' guard is set first: the pruned reduction calls through it
            kernels("drivers")
            from .kernels import pruning as loaded
        else:
            raise DeltaError(f"no kernel module {module!r}: choose 'drivers', 'tolerance', "
                             "'singular', 'robot' or 'pruning'")
        _KERNELS[module] = loaded
    return _KERNELS[module]


_KERNELS: dict = {}


def threads() -> int:
    """Number of threads the parallel kernels use (1 without numba)."""
    return kernels().threads() if HAVE_NUMBA else 1

