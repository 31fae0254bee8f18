"""The numba decorators of the kernels: the one module of deltalib that imports numba.

* ``jit``: compiled, cached on disk (``cache=True``), GIL released, numpy's error model
  (a division by zero gives inf or NaN, never an exception);
* ``inline``: the same, inlined at numba-IR level into its callers, so that the loops
  over a chunk of points vectorise;
* ``pjit``: parallel (``prange`` runs the blocks of a driver on numba's threads).

No kernel takes a function as an argument or closes over one: numba's on-disk cache keys
such functions by objects that differ from one process to the next, so they would be
compiled again in every new process.  The drivers dispatch on an integer instead.

The OpenMP wait policy of numba's threads is chosen by :func:`deltalib.backend.kernels`,
which imports this module.
"""

import numba

jit = numba.njit(cache=True, nogil=True, error_model="numpy")
inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
pjit = numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
prange = numba.prange


def threads() -> int:
    """Number of threads the parallel drivers use."""
    return int(numba.get_num_threads())


def threading_layer() -> str:
    """numba's threading layer (after a first parallel call)."""
    return str(numba.threading_layer())
