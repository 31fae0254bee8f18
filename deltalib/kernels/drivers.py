"""The parallel drivers of the kernels, and the Python entry points the models call.

Two compiled drivers serve every per-point evaluation of :mod:`.point` (a drawing, given
by its lengths a, b, R, r) and of :mod:`.robot` (a robot as built, given by its leg table):

* :func:`map_points` -- one value set per point (maps, the ``invalid="nan"`` mode);
* :func:`reduce_points` -- the maxima (or minima) over a point set, reduced inside the
  kernel block by block, so that no per-point array is built and each block's points stay
  in cache (the workspace figures of eqs. 3.9, 3.11 and the u, v, w of eq. 5.1).

Both evaluate the points of a range [lo, hi) of linear positions, split into ``nblocks``
blocks run on numba's threads (``prange``), each block in chunks of ``CHUNK`` = 256 points
gathered into scratch arrays; both dispatch on the integer ``kind``
(:func:`.point.eval_chunk` for a drawing's, :func:`.robot.eval_chunk` for a robot's), so
that one compiled driver, cached on disk, serves every kind.  Every point gets a status
(:mod:`.status`); the reduction keeps, per block, the first flat index of each class of
bad status with its code and measure, so that the caller can name the first bad point
without evaluating anything again.

Interruption.  A compiled call cannot be interrupted, and a signal's handler must not
raise inside one (numba's boxing of the returned arrays runs Python code; see
:mod:`deltalib.interrupt`).  The Python entry points below therefore hand the kernels at
most :data:`MAX_POINTS` points per call, in a loop, and run each call inside
:data:`guard`, which acts on a signal between two calls (a few milliseconds to a few tens
of them on two threads); a large grid then also needs no more scratch memory than a
small one.  The blocks of every call are kept and merged as the blocks of one call would be, so
the results, the first bad point of each class included, do not depend on the split
(tests/test_memory.py holds them equal).

Inputs are raw: floats (a, b, R, r), a leg table and C-contiguous float64 arrays.  A
robot's reductions evaluate every point (:func:`reduce_robot`, :func:`reduce_robot_axes`):
the mirror symmetry that halves a drawing's grid does not hold for a robot as built.  Imports numpy,
math and its siblings.
"""

import math

import numpy as np

from .grids import (MIRROR_TOL, as_grid, axes_index, axis_mirrored, first_nonfinite,
                    gather_axes, gather_grid, gather_points)
from .jit import inline, jit, pjit, prange, threads
from .point import eval_chunk
from .robot import NL
from .robot import eval_chunk as robot_chunk
from .status import (CHUNK, ERRORS, NONFINITE, NVALUES, ROBOT_ERRORS, ROBOT_REACH,
                     ROBOT_STIFFNESS, SINGULAR_II, STIFFNESS, UNREACHABLE_3)

__all__ = ["STIFFNESS", "ERRORS", "ROBOT_STIFFNESS", "ROBOT_ERRORS", "ROBOT_REACH",
           "MAX_POINTS", "map_points", "reduce_points", "map_values", "reduce_values",
           "reduce_axes", "map_robot", "reduce_robot", "reduce_robot_axes", "mirror_rows",
           "threads", "Reduction", "spans"]

_NF = float(NONFINITE)
_U3 = float(UNREACHABLE_3)
_S2 = float(SINGULAR_II)


@inline
def _eval(kind, X, Y, Z, n, a, b, R, r, p0, p1, L, V0, V1, V2, V3, S, M):
    """A drawing's kind (:func:`.point.eval_chunk`, lengths a, b, R, r) or a robot's
    (:func:`.robot.eval_chunk`, its leg table L), dispatched on the integer ``kind``."""
    if kind < ROBOT_STIFFNESS:
        eval_chunk(kind, X, Y, Z, n, a, b, R, r, p0, p1, V0, V1, V2, V3, S, M)
    else:
        robot_chunk(kind, X, Y, Z, n, L, p0, p1, V0, V1, V2, V3, S, M)


@inline
def _stiffness(kind):
    """Whether ``kind`` computes (kappa_s, eta_s), reduced as (max, min)."""
    return kind == STIFFNESS or kind == ROBOT_STIFFNESS


@pjit
def map_points(P, kind, a, b, R, r, p0, p1, L, OUT, S, M, lo, hi, nblocks):
    """Evaluate ``kind`` at the points P[lo:hi] of P (n, 3): values into the rows of OUT
    (nvalues, n), status into S (n,) and measure into M (n,), at the same positions.  ``L``:
    the leg table of a robot as built for its kinds (unused by a drawing's)."""
    n = hi - lo
    nout = OUT.shape[0]
    j2 = min(2, nout - 1)  # a kind with fewer values never writes rows 2 and 3
    j3 = min(3, nout - 1)
    for blk in prange(nblocks):
        X, Y, Z = np.empty(CHUNK), np.empty(CHUNK), np.empty(CHUNK)
        p = lo + blk * n // nblocks
        end = lo + (blk + 1) * n // nblocks
        while p < end:
            m = min(CHUNK, end - p)
            gather_points(P, p, m, X, Y, Z)
            _eval(kind, X, Y, Z, m, a, b, R, r, p0, p1, L, OUT[0, p:p + m], OUT[1, p:p + m],
                  OUT[j2, p:p + m], OUT[j3, p:p + m], S[p:p + m], M[p:p + m])
            p += m


@jit
def _class(code):
    """Precedence class of a bad status: 0 non-finite, 1 unreachable, 2 singular, 3 assembly."""
    if code == _NF:
        return 0
    if code <= _U3:
        return 1
    if code <= _S2:
        return 2
    return 3


@jit
def _note_first(S, M, IDX, n, first, fcode, fmeas, blk):
    """Record in first[blk] the smallest flat index of each class of bad status of a chunk,
    with its code and measure."""
    for c in range(n):
        code = S[c]
        if code != 0.0:
            cls = _class(code)
            if first[blk, cls] < 0 or IDX[c] < first[blk, cls]:
                first[blk, cls] = IDX[c]
                fcode[blk, cls] = code
                fmeas[blk, cls] = M[c]


@jit
def _reduce_chunk(kind, V0, V1, V2, V3, S, n, acc):
    """Fold the good points of a chunk into the block's accumulators ``acc``: for
    STIFFNESS the max of V0 and the min of V1, for ERRORS the max of V0..V3.  Returns the
    number of bad points.  One loop per kind with the accumulators in registers (a generic
    loop over the values costs the reductions about 8 %)."""
    nbad = 0.0
    if _stiffness(kind):
        kmax, emin = acc[0], acc[1]
        for c in range(n):
            ok = S[c] == 0.0
            kmax = max(kmax, V0[c] if ok else -math.inf)
            emin = min(emin, V1[c] if ok else math.inf)
            nbad += 0.0 if ok else 1.0
        acc[0], acc[1] = kmax, emin
    else:
        mx, my, mz, mo = acc[0], acc[1], acc[2], acc[3]
        for c in range(n):
            ok = S[c] == 0.0
            mx = max(mx, V0[c] if ok else 0.0)
            my = max(my, V1[c] if ok else 0.0)
            mz = max(mz, V2[c] if ok else 0.0)
            mo = max(mo, V3[c] if ok else 0.0)
            nbad += 0.0 if ok else 1.0
        acc[0], acc[1], acc[2], acc[3] = mx, my, mz, mo
    return nbad


@pjit
def reduce_points(G, xs, ys, zs, from_axes, nj, check, kind, a, b, R, r, p0, p1, L, locate,
                  lo, hi, nblocks):
    """Reduce ``kind`` over the points G[:, :nj] of a grid G (nx, ny, nz, 3), or with
    ``from_axes`` over xs x ys[:nj] x zs (G unused), skipping bad points; only the linear
    positions [lo, hi) of that point sequence (C order over (nx, nj, nz)).

    ``check``: verify that row ny-1-j of G mirrors row j.  ``locate``: find the first bad
    point of each class; without it a block stops at its first chunk holding a bad point
    (for a caller that only needs to know whether every point is good).  Returns per block:
    the reduced values (nblocks, nvalues) (STIFFNESS: max kappa_s, min eta_s; ERRORS: the
    four maxima); [mirror mismatch, largest coordinate, number of bad points met]; and, per
    class of bad status (non-finite, unreachable, singular, assembly), the first flat index
    (-1: none), its code and its measure.  ``L``: the leg table of a robot as built for
    its kinds (unused by a drawing's)."""
    nz = zs.shape[0] if from_axes else G.shape[2]
    total = hi - lo
    nout = 2 if _stiffness(kind) else 4
    # np.empty only: numba would run np.zeros or np.full as parallel loops of their own, and
    # every parallel region wakes the sleeping threads (about 40 us each here)
    best = np.empty((nblocks, nout))
    diag = np.empty((nblocks, 3))
    first = np.empty((nblocks, 4), np.int64)
    fcode = np.empty((nblocks, 4))
    fmeas = np.empty((nblocks, 4))
    for blk in prange(nblocks):
        for cls in range(4):
            first[blk, cls] = -1
            fcode[blk, cls] = 0.0
            fmeas[blk, cls] = 0.0
        X, Y, Z = np.empty(CHUNK), np.empty(CHUNK), np.empty(CHUNK)
        V0, V1, V2, V3 = np.empty(CHUNK), np.empty(CHUNK), np.empty(CHUNK), np.empty(CHUNK)
        S, M = np.empty(CHUNK), np.empty(CHUNK)
        IDX = np.empty(CHUNK, np.int64)
        acc = np.empty(4)
        acc[0] = -math.inf if _stiffness(kind) else 0.0
        acc[1] = math.inf if _stiffness(kind) else 0.0
        acc[2], acc[3] = 0.0, 0.0
        worst, big, bad = 0.0, 0.0, 0.0
        p = lo + blk * total // nblocks
        end = lo + (blk + 1) * total // nblocks
        while p < end:
            n = min(CHUNK, end - p)
            if from_axes:
                gather_axes(xs, ys, zs, p, n, nj, X, Y, Z)
            else:
                w, bg, nbad = gather_grid(G, p, n, nj, check, X, Y, Z, IDX)
                worst, big = max(worst, w), max(big, bg)
                if nbad > 0:
                    nf = first_nonfinite(G, IDX, n, check)
                    if first[blk, 0] < 0 or nf < first[blk, 0]:
                        first[blk, 0] = nf
                        fcode[blk, 0] = _NF
                        fmeas[blk, 0] = math.nan
            _eval(kind, X, Y, Z, n, a, b, R, r, p0, p1, L, V0, V1, V2, V3, S, M)
            nbad = _reduce_chunk(kind, V0, V1, V2, V3, S, n, acc)
            p += n
            if nbad > 0.0:
                bad += nbad
                if not locate:
                    break
                if from_axes:
                    axes_index(p - n, n, nj, ys.shape[0], nz, IDX)
                _note_first(S, M, IDX, n, first, fcode, fmeas, blk)
        for j in range(nout):
            best[blk, j] = acc[j]
        diag[blk, 0], diag[blk, 1], diag[blk, 2] = worst, big, bad
    return best, diag, first, fcode, fmeas


# ---------------------------------------------------------------------------------------
# Python entry points
# ---------------------------------------------------------------------------------------

_NO_GRID = np.empty((0, 0, 0, 3))
_NO_AXIS = np.empty(0)
_NO_TABLE = np.empty((0, NL))  # a drawing's kinds read no leg table

#: Most points one call of a compiled driver evaluates (about 2^20: 4 ms of stiffness,
#: 15 ms of error corners on two threads; the Level 1 grid of 256,000 points is one call).
#: The entry points loop over calls of this size; see "Interruption" above.
MAX_POINTS = 1 << 20


def nblocks(total: int) -> int:
    """Blocks of a driver: 8 per thread (load balance), at least one chunk each."""
    return max(1, min(8 * threads(), -(-total // CHUNK)))


def spans(total: int, size: int | None = None):
    """The ranges (lo, hi) that cover [0, total) in calls of at most ``size`` points
    (default :data:`MAX_POINTS`), in order."""
    size = MAX_POINTS if size is None else max(1, int(size))
    return [(lo, min(total, lo + size)) for lo in range(0, total, size)]


#: A context manager factory around every compiled call of the entry points, or None:
#: :func:`deltalib.interrupt.compiled`, set by :func:`deltalib.backend.kernels` (this layer
#: imports nothing of deltalib's), which acts on a recorded Ctrl-C or SIGTERM before and
#: after the call and holds one that arrives during it.
guard = None


def _call(kernel, *args):
    """``kernel(*args)``, inside :data:`guard`."""
    if guard is None:
        return kernel(*args)
    with guard():
        return kernel(*args)


def _args(a, b, R, r, p0, p1, table=None) -> tuple:
    """The parameters the drivers take after ``kind``: a drawing's lengths, the kind's two
    parameters and a robot's leg table (C-contiguous float64; empty for a drawing)."""
    L = _NO_TABLE if table is None else np.ascontiguousarray(table, dtype=np.float64)
    return float(a), float(b), float(R), float(r), float(p0), float(p1), L


def map_values(kind: int, P, a, b, R, r, p0, p1=0.0):
    """``kind`` at the points P (n, 3): (values (nvalues, n), status (n,), measure (n,)),
    status as floats holding the codes of :mod:`.status`."""
    return _map(kind, P, _args(a, b, R, r, p0, p1))


def map_robot(kind: int, P, table, p0, p1=0.0):
    """A robot's ``kind`` (ROBOT_STIFFNESS, ROBOT_ERRORS, ROBOT_REACH) at the points P
    (n, 3) for its leg table (:func:`deltalib.robot.leg_table`), as :func:`map_values`."""
    return _map(kind, P, _args(0.0, 0.0, 0.0, 0.0, p0, p1, table))


def _map(kind, P, g):
    P = np.ascontiguousarray(P, dtype=np.float64)
    n = P.shape[0]
    out, S, M = np.empty((NVALUES[kind], n)), np.empty(n), np.empty(n)
    for lo, hi in spans(n):
        _call(map_points, P, kind, *g, out, S, M, lo, hi, nblocks(hi - lo))
    return out, S, M


class Reduction:
    """Result of :func:`reduce_values` and :func:`reduce_axes`.

    ``values`` (nvalues,): over the good points, max kappa_s and min eta_s (STIFFNESS) or
    the maxima of dx, dy, dz and the overall error (ERRORS);
    ``status``, ``where``, ``measure``: the first bad point of each class met (code, flat
    index, measure), empty when every point is good; ``evaluated``: how many points were
    evaluated (half a y-symmetric grid); ``bad``: whether some point was bad."""

    __slots__ = ("values", "status", "where", "measure", "evaluated", "bad", "computed", "boxes")

    def __init__(self, values, status, where, measure, evaluated, bad, computed=None, boxes=0):
        self.values, self.status, self.where = values, status, where
        self.measure, self.evaluated, self.bad = measure, evaluated, bad
        #: points the kernels actually evaluated (fewer than ``evaluated`` when pruned), and
        #: boxes of points bounded (:mod:`.pruning`)
        self.computed = evaluated if computed is None else computed
        self.boxes = boxes


def _reduce(G, xs, ys, zs, from_axes, nj, check, kind, g, locate, total, stop_at_bad):
    """:func:`reduce_points` over [0, total) in calls of at most :data:`MAX_POINTS` points,
    their blocks stacked as the blocks of one call.  ``stop_at_bad``: stop after the first
    call that met a bad point (``locate=False``: only whether one exists is asked)."""
    parts = []
    for lo, hi in spans(total):
        part = _call(reduce_points, G, xs, ys, zs, from_axes, nj, check, kind, *g, locate, lo, hi,
                     nblocks(hi - lo))
        parts.append(part)
        if stop_at_bad and part[1][:, 2].max() > 0.0:
            break
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(5))


def _result(kind, best, diag, first, fcode, fmeas, evaluated) -> Reduction:
    if kind in (STIFFNESS, ROBOT_STIFFNESS):
        values = np.array([best[:, 0].max(), best[:, 1].min()])
    else:
        values = best.max(axis=0)
    bad = bool(diag[:, 2].max() > 0.0) or bool(first[:, 0].max() >= 0)
    if first.max() < 0:  # every point good, or not located
        return Reduction(values, _NO_AXIS, _NO_AXIS, _NO_AXIS, evaluated, bad)
    has = first >= 0
    return Reduction(values, fcode[has], first[has], fmeas[has], evaluated, bad)


def reduce_values(kind: int, points, a, b, R, r, p0, p1=0.0) -> Reduction:
    """Reduce ``kind`` over points (..., 3), C-contiguous float64, finite or not (a
    non-finite point gets the status NONFINITE).  A grid whose y-rows mirror each other is
    evaluated over its first half, checked point by point (:mod:`.grids`)."""
    return _reduce_points(kind, points, _args(a, b, R, r, p0, p1), True)


def reduce_robot(kind: int, points, table, p0, p1=0.0) -> Reduction:
    """A robot's ``kind`` (ROBOT_STIFFNESS or ROBOT_ERRORS) reduced over points (..., 3)
    for its leg table, as :func:`reduce_values` but over every point: a robot as built is
    not mirror-symmetric."""
    return _reduce_points(kind, points, _args(0.0, 0.0, 0.0, 0.0, p0, p1, table), False)


def _reduce_points(kind, points, g, mirror: bool) -> Reduction:
    G, maybe = as_grid(points)
    maybe = maybe and mirror
    ny = G.shape[1]
    for half in ((True, False) if maybe else (False,)):
        nj = (ny + 1) // 2 if half else ny
        total = G.shape[0] * nj * G.shape[2]
        best, diag, first, fcode, fmeas = _reduce(
            G, _NO_AXIS, _NO_AXIS, _NO_AXIS, False, nj, half, kind, g, True, total, False)
        if not half or first[:, 0].max() >= 0 or diag[:, 0].max() <= MIRROR_TOL * diag[:, 1].max():
            break
    return _result(kind, best, diag, first, fcode, fmeas, total)


def reduce_axes(kind: int, xs, ys, zs, a, b, R, r, p0, p1=0.0, *, locate: bool = True) -> Reduction:
    """Reduce ``kind`` over the grid xs x ys x zs (finite 1-D axes), generating its points
    chunk by chunk; flat indices are those of the grid (nx, ny, nz).  When ys mirrors
    itself only ys[: (ny + 1) // 2] is evaluated.  ``locate=False``: only say whether some
    point is bad (``bad``), stopping early (Level 1 needs no more of a design that has one).
    :func:`.pruning.reduce_axes` gives the same for STIFFNESS from fewer points."""
    return _reduce_axes(kind, xs, ys, zs, _args(a, b, R, r, p0, p1), locate, True)


def reduce_robot_axes(kind: int, xs, ys, zs, table, p0, p1=0.0, *, locate: bool = True) -> Reduction:
    """A robot's ``kind`` reduced over the grid xs x ys x zs for its leg table, as
    :func:`reduce_axes` but over every point (no mirror symmetry)."""
    return _reduce_axes(kind, xs, ys, zs, _args(0.0, 0.0, 0.0, 0.0, p0, p1, table), locate, False)


def _reduce_axes(kind, xs, ys, zs, g, locate, mirror: bool) -> Reduction:
    xs, ys, zs = (np.ascontiguousarray(v, dtype=np.float64) for v in (xs, ys, zs))
    ny = ys.shape[0]
    nj = (ny + 1) // 2 if (mirror and axis_mirrored(ys)) else ny
    total = xs.shape[0] * nj * zs.shape[0]
    best, diag, first, fcode, fmeas = _reduce(
        _NO_GRID, xs, ys, zs, True, nj, False, kind, g, bool(locate), total, not locate)
    return _result(kind, best, diag, first, fcode, fmeas, total)


def mirror_rows(points, a, b, R, r) -> int:
    """How many of ``points`` the reductions evaluate: half a grid (rounded up) when its
    rows are mirror images in the plane y = 0, else all of them (for tests and the
    benchmark)."""
    P = np.ascontiguousarray(points, dtype=np.float64)
    return reduce_values(STIFFNESS, P, a, b, R, r, 1.0).evaluated
