"""The pruned reduction of a drawing's stiffness indices over a grid: the full pass's
extrema, from a fraction of its points.

kappa_s^W is a maximum and eta_s^W a minimum over the grid xs x ys[:nj] x zs (eqs. 3.9,
3.11; :func:`.drivers.reduce_points` evaluates every point).  Most points cannot hold
either extremum, and a rigorous bound over a block of them says so without evaluating
them.  :func:`prune_stiffness` cuts the grid's index space into *leaves* of sx x sy x sz
points (:data:`LEAF`) and *parents* of 2 x 2 x 2 leaves, and:

1. bounds every parent over the box of its points (:func:`.boxes.stiffness_boxes`: whether
   every point is proved good, an upper bound of kappa_s and a lower bound of eta_s);
2. evaluates a sample (the grid's corners and each parent's middle point), then the parent
   with the largest kappa bound and the one with the smallest eta bound in full, which
   gives a first maximum kbest and minimum ebest;
3. bounds the leaves of the parents not proved good and evaluates those of them not
   proved good (evaluated whatever the extrema, they often hold one: the smallest eta_s
   lies near a singularity); then prunes every parent that is well conditioned (so that
   the bounds may prune it; see :mod:`.tmgen`) and whose bounds cannot reach the extrema,
   ``K (1 + margin) < kbest and E (1 - margin) > ebest``, and bounds the leaves of the
   others;
4. evaluates the remaining leaves: first those not proved good, then the others best
   first, in rounds of doubling size, the extrema updated and the remaining leaves pruned
   again after each round.

Why the answer is the full pass's to the bit.  A pruned block is proved good, with
margins far above the kernels' rounding, so the kernels give each of its points the
status 0: it holds no bad point, and the first bad point of each class (smallest flat
index) lies in the evaluated blocks, which are evaluated whole (a bad point of the sample
lies in one of them too).  Every value the kernels compute at a point of a pruned block
is below kbest (above ebest): the bound holds for the exact indices, and ``margin``
(:data:`MARGIN`, relative) covers the kernels' own rounding error at a well-conditioned
point, below 1e-13 where tests/test_pruning.py measures it against an independent
computation and at most about C u / WELL_REACH ~ 2e-10 C for a chain of C roundings.
kbest and ebest are values the kernels computed at good grid points (the sample's are
folded into the result), so the maximum over the evaluated points is the maximum over all
points, and max and min do not round: the same float.

:func:`reduce_axes` is the Python entry point, :func:`.drivers.reduce_axes`'s twin for
STIFFNESS.  Units: the caller's lengths (scaled as the drivers scale them).  Imports numpy,
math and its siblings.
"""

import math

import numpy as np

from .boxes import stiffness_boxes
from .drivers import MAX_POINTS, _call, _class, _result, reduce_axes as _full_axes
from .grids import axis_mirrored
from .jit import jit, pjit, prange, threads
from .point import eval_chunk
from .status import CHUNK, PRUNE_LEAF, PRUNE_MARGIN, STIFFNESS

#: Relative margin by which a block's bound must clear the extremum found so far for the
#: block to be pruned (:data:`.status.PRUNE_MARGIN`).
MARGIN = PRUNE_MARGIN
#: Points of a leaf along x, y, z: 8 x 4 x 2 = 64 points, a parent 512 (:data:`.status.PRUNE_LEAF`).
LEAF = PRUNE_LEAF
#: Leaves evaluated per thread in one round of step 4 before the extrema prune again.
ROUND = 2
_U = 2.0 ** -52


@jit
def _span(v, lo, hi):
    """(centre, half width) of an interval that holds v[lo:hi], padded so that it holds
    them in exact arithmetic despite the rounding of the centre and half width."""
    mn, mx = v[lo], v[lo]
    for i in range(lo + 1, hi):
        mn = min(mn, v[i])
        mx = max(mx, v[i])
    c = 0.5 * (mn + mx)
    h = 0.5 * (mx - mn)
    return c, h * (1.0 + 8.0 * _U) + 8.0 * _U * max(abs(mn), abs(mx)) + 1e-300


@jit
def _box_ranges(ix, iy, iz, sx, sy, sz, nx, nj, nz):
    """Index ranges [i0, i1) x [j0, j1) x [k0, k1) of block (ix, iy, iz) of sx x sy x sz
    points."""
    i0, j0, k0 = ix * sx, iy * sy, iz * sz
    return i0, min(i0 + sx, nx), j0, min(j0 + sy, nj), k0, min(k0 + sz, nz)


@jit
def _eval_block(xs, ys, zs, i0, i1, j0, j1, k0, k1, ny, a, b, R, r, X, Y, Z, V0, V1, V2, V3,
                S, M, IDX, out, first, fcode, fmeas, row, locate):
    """Evaluate every point of a block: out[row] = (max kappa_s, min eta_s over its good
    points, number of bad points, number of points); the first bad point of each class of
    the block into first[row], fcode[row], fmeas[row] (flat indices of the whole grid).
    Without ``locate`` stops at its first chunk holding a bad point."""
    nz = zs.shape[0]
    kmax, emin, nbad, npts = -math.inf, math.inf, 0.0, 0.0
    for cls in range(4):
        first[row, cls] = -1
        fcode[row, cls] = 0.0
        fmeas[row, cls] = 0.0
    n = 0
    i, j, k = i0, j0, k0
    while i < i1:
        X[n], Y[n], Z[n] = xs[i], ys[j], zs[k]
        IDX[n] = (i * ny + j) * nz + k
        n += 1
        k += 1
        if k == k1:
            k = k0
            j += 1
            if j == j1:
                j = j0
                i += 1
        if n == CHUNK or i == i1:
            eval_chunk(STIFFNESS, X, Y, Z, n, a, b, R, r, 1.0, 0.0, V0, V1, V2, V3, S, M)
            bad = 0.0
            for c in range(n):
                ok = S[c] == 0.0
                kmax = max(kmax, V0[c] if ok else -math.inf)
                emin = min(emin, V1[c] if ok else math.inf)
                bad += 0.0 if ok else 1.0
            npts += n
            if bad > 0.0:
                nbad += bad
                for c in range(n):
                    code = S[c]
                    if code != 0.0:
                        cls = _class(code)
                        if first[row, cls] < 0 or IDX[c] < first[row, cls]:
                            first[row, cls] = IDX[c]
                            fcode[row, cls] = code
                            fmeas[row, cls] = M[c]
                if not locate:
                    break
            n = 0
    out[row, 0], out[row, 1], out[row, 2], out[row, 3] = kmax, emin, nbad, npts


@jit
def _add_leaves(p, py, pz, lx, ly, lz, state, pend, npend):
    """Append to pend the leaves of parent p not yet evaluated; returns their new count."""
    ix, rest = p // (py * pz), p % (py * pz)
    iy, iz = rest // pz, rest % pz
    for dx in range(2):
        for dy in range(2):
            for dz in range(2):
                qx, qy, qz = 2 * ix + dx, 2 * iy + dy, 2 * iz + dz
                if qx < lx and qy < ly and qz < lz:
                    q = (qx * ly + qy) * lz + qz
                    if state[q] == 0:
                        pend[npend] = q
                        npend += 1
    return npend


@pjit
def _bound_leaves(xs, ys, zs, nx, nj, nz, sx, sy, sz, ly, lz, pend, m0, m1, LB, a, b, R, r,
                  G2, K2, E2, T, prune):
    """Bound the leaves pend[m0:m1] into G2, K2, E2[m0:m1] (not proved good without
    ``prune``); returns how many boxes were bounded."""
    for m in range(m0, m1):
        q = pend[m]
        qx, rest = q // (ly * lz), q % (ly * lz)
        qy, qz = rest // lz, rest % lz
        i0, i1, j0, j1, k0, k1 = _box_ranges(qx, qy, qz, sx, sy, sz, nx, nj, nz)
        LB[0, m], LB[3, m] = _span(xs, i0, i1)
        LB[1, m], LB[4, m] = _span(ys, j0, j1)
        LB[2, m], LB[5, m] = _span(zs, k0, k1)
    n = m1 - m0
    if not prune or n <= 0:
        for m in range(m0, m1):
            G2[m], K2[m], E2[m] = 0.0, math.inf, -math.inf
        return 0
    for t in prange(T):
        lo, hi = m0 + t * n // T, m0 + (t + 1) * n // T
        stiffness_boxes(LB[0, lo:hi], LB[1, lo:hi], LB[2, lo:hi], LB[3, lo:hi], LB[4, lo:hi],
                        LB[5, lo:hi], hi - lo, a, b, R, r, G2[lo:hi], K2[lo:hi], E2[lo:hi])
    return n


@jit
def _prunable(good, K, E, kbest, ebest, margin):
    """Whether a block bounded by (good, K, E) can be skipped given the extrema so far."""
    return good == 2.0 and K * (1.0 + margin) < kbest and E * (1.0 - margin) > ebest


@pjit
def prune_stiffness(xs, ys, zs, nj, a, b, R, r, locate, sx, sy, sz, margin, nthreads, prune):
    """The stiffness reduction of :func:`.drivers.reduce_points` (kind STIFFNESS, k = 1)
    over the grid xs x ys[:nj] x zs, pruned (see the module's docstring); ``prune=False``
    evaluates every block (the same code path with nothing skipped, for comparison).

    Returns (best (1, 2): max kappa_s, min eta_s over the good points; diag (1, 3):
    [0, 0, number of bad points met]; first, fcode, fmeas (1, 4) per class of bad status as
    the drivers give them; stats (4,): points evaluated, boxes bounded, leaves evaluated,
    rounds)."""
    nx, ny, nz = xs.shape[0], ys.shape[0], zs.shape[0]
    lx, ly, lz = -(-nx // sx), -(-nj // sy), -(-nz // sz)
    px, py, pz = -(-lx // 2), -(-ly // 2), -(-lz // 2)
    npar = px * py * pz
    T = max(1, nthreads)
    # scratch per thread
    SX, SY, SZ = np.empty((T, CHUNK)), np.empty((T, CHUNK)), np.empty((T, CHUNK))
    SV = np.empty((T, 4, CHUNK))
    SS, SM = np.empty((T, CHUNK)), np.empty((T, CHUNK))
    SI = np.empty((T, CHUNK), np.int64)
    # 1. parents' boxes and bounds
    PB = np.empty((6, npar))
    for p in range(npar):
        ix, rest = p // (py * pz), p % (py * pz)
        iy, iz = rest // pz, rest % pz
        i0, i1, j0, j1, k0, k1 = _box_ranges(ix, iy, iz, 2 * sx, 2 * sy, 2 * sz, nx, nj, nz)
        PB[0, p], PB[3, p] = _span(xs, i0, i1)
        PB[1, p], PB[4, p] = _span(ys, j0, j1)
        PB[2, p], PB[5, p] = _span(zs, k0, k1)
    GP, KP, EP = np.empty(npar), np.empty(npar), np.empty(npar)
    if prune:
        for t in prange(T):
            lo, hi = t * npar // T, (t + 1) * npar // T
            stiffness_boxes(PB[0, lo:hi], PB[1, lo:hi], PB[2, lo:hi], PB[3, lo:hi], PB[4, lo:hi],
                            PB[5, lo:hi], hi - lo, a, b, R, r, GP[lo:hi], KP[lo:hi], EP[lo:hi])
    else:
        for p in range(npar):
            GP[p], KP[p], EP[p] = 0.0, math.inf, -math.inf
    # the leaves: index, bounds, and state (0 pending, 1 pruned, 2 evaluated)
    nleaf = lx * ly * lz
    GL, KL, EL = np.empty(nleaf), np.empty(nleaf), np.empty(nleaf)
    state = np.zeros(nleaf, np.int64)
    out = np.empty((nleaf, 4))
    first = np.empty((nleaf, 4), np.int64)
    fcode = np.empty((nleaf, 4))
    fmeas = np.empty((nleaf, 4))
    kbest, ebest = -math.inf, math.inf
    nbox = npar if prune else 0
    found_bad = False
    nsample = 0.0
    if prune:
        # 2a. first extrema from a sample: the grid's 8 corners and each parent's middle
        # point (good points only: a bad one lies in a leaf not proved good, evaluated whole)
        ns = 0
        for p in range(npar + 8):
            if p < npar:
                ix, rest = p // (py * pz), p % (py * pz)
                iy, iz = rest // pz, rest % pz
                i0, i1, j0, j1, k0, k1 = _box_ranges(ix, iy, iz, 2 * sx, 2 * sy, 2 * sz, nx, nj, nz)
                i, j, k = (i0 + i1 - 1) // 2, (j0 + j1 - 1) // 2, (k0 + k1 - 1) // 2
            else:
                c = p - npar
                i = nx - 1 if c & 1 else 0
                j = nj - 1 if c & 2 else 0
                k = nz - 1 if c & 4 else 0
            SX[0, ns], SY[0, ns], SZ[0, ns] = xs[i], ys[j], zs[k]
            ns += 1
            if ns == CHUNK or p == npar + 7:
                eval_chunk(STIFFNESS, SX[0], SY[0], SZ[0], ns, a, b, R, r, 1.0, 0.0, SV[0, 0],
                           SV[0, 1], SV[0, 2], SV[0, 3], SS[0], SM[0])
                for c in range(ns):
                    if SS[0, c] == 0.0:
                        kbest = max(kbest, SV[0, 0, c])
                        ebest = min(ebest, SV[0, 1, c])
                nsample += ns
                ns = 0
    ksample, esample = kbest, ebest
    # 2. the parents most likely to hold the extrema, evaluated in full (serially)
    pk, pe = 0, 0
    for p in range(npar):
        if GP[p] > 0.0 and (GP[pk] == 0.0 or KP[p] > KP[pk]):
            pk = p
        if GP[p] > 0.0 and (GP[pe] == 0.0 or EP[p] < EP[pe]):
            pe = p
    if prune:
        for p in (pk, pe):
            ix, rest = p // (py * pz), p % (py * pz)
            iy, iz = rest // pz, rest % pz
            for dx in range(2):
                for dy in range(2):
                    for dz in range(2):
                        qx, qy, qz = 2 * ix + dx, 2 * iy + dy, 2 * iz + dz
                        if qx >= lx or qy >= ly or qz >= lz:
                            continue
                        q = (qx * ly + qy) * lz + qz
                        if state[q] == 2 or (found_bad and not locate):
                            continue
                        i0, i1, j0, j1, k0, k1 = _box_ranges(qx, qy, qz, sx, sy, sz, nx, nj, nz)
                        _eval_block(xs, ys, zs, i0, i1, j0, j1, k0, k1, ny, a, b, R, r,
                                    SX[0], SY[0], SZ[0], SV[0, 0], SV[0, 1], SV[0, 2], SV[0, 3],
                                    SS[0], SM[0], SI[0], out, first, fcode, fmeas, q, locate)
                        state[q] = 2
                        kbest = max(kbest, out[q, 0])
                        ebest = min(ebest, out[q, 1])
                        found_bad = found_bad or out[q, 2] > 0.0
    # 3. the leaves of the parents not proved good, bounded, and those of them not proved
    # good evaluated now: the extrema often lie there (eta_s is smallest near a singularity)
    # and the parents are then pruned with extrema that hold them; then the leaves of the
    # parents that still cannot be pruned, bounded
    pend = np.empty(nleaf, np.int64)
    LB = np.empty((6, nleaf))
    G2, K2, E2 = np.empty(nleaf), np.empty(nleaf), np.empty(nleaf)
    npend = 0
    for p in range(npar):
        if GP[p] == 0.0:
            npend = _add_leaves(p, py, pz, lx, ly, lz, state, pend, npend)
    n1 = npend
    if not (found_bad and not locate):
        nbox += _bound_leaves(xs, ys, zs, nx, nj, nz, sx, sy, sz, ly, lz, pend, 0, n1, LB,
                              a, b, R, r, G2, K2, E2, T, prune)
        first1 = np.empty(n1, np.int64)
        nf = 0
        for m in range(n1):
            if G2[m] == 0.0:
                first1[nf] = m
                nf += 1
        for t in prange(T):
            for s in range(t, nf, T):
                q = pend[first1[s]]
                qx, rest = q // (ly * lz), q % (ly * lz)
                qy, qz = rest // lz, rest % lz
                i0, i1, j0, j1, k0, k1 = _box_ranges(qx, qy, qz, sx, sy, sz, nx, nj, nz)
                _eval_block(xs, ys, zs, i0, i1, j0, j1, k0, k1, ny, a, b, R, r,
                            SX[t], SY[t], SZ[t], SV[t, 0], SV[t, 1], SV[t, 2], SV[t, 3],
                            SS[t], SM[t], SI[t], out, first, fcode, fmeas, q, locate)
                state[q] = 2
        for s in range(nf):
            q = pend[first1[s]]
            kbest = max(kbest, out[q, 0])
            ebest = min(ebest, out[q, 1])
            found_bad = found_bad or out[q, 2] > 0.0
    for p in range(npar):
        if GP[p] != 0.0 and not _prunable(GP[p], KP[p], EP[p], kbest, ebest, margin):
            npend = _add_leaves(p, py, pz, lx, ly, lz, state, pend, npend)
    if not (found_bad and not locate):
        nbox += _bound_leaves(xs, ys, zs, nx, nj, nz, sx, sy, sz, ly, lz, pend, n1, npend, LB,
                              a, b, R, r, G2, K2, E2, T, prune)
    # evaluated leaves are not pending any more
    keep = 0
    for m in range(npend):
        if state[pend[m]] == 0:
            pend[keep] = pend[m]
            G2[keep], K2[keep], E2[keep] = G2[m], K2[m], E2[m]
            keep += 1
    npend = keep
    # 4. the remaining leaves, best first: unproven ones first, then by how far their bounds
    # reach beyond the extrema so far
    prio = np.empty(max(npend, 1))
    for m in range(npend):
        if G2[m] == 0.0:
            prio[m] = -math.inf
        else:
            pk_ = K2[m] / kbest if kbest > 0.0 else math.inf
            pe_ = ebest / E2[m] if E2[m] > 0.0 else math.inf
            prio[m] = -max(pk_, pe_)
    order = np.argsort(prio[:npend], kind="mergesort")
    todo = np.empty(max(npend, 1), np.int64)
    ntodo = 0
    for m in order:
        todo[ntodo] = m
        ntodo += 1
    nunproven = 0
    for m in range(npend):
        nunproven += 1 if G2[m] == 0.0 else 0
    rounds = 0
    size = ROUND * T
    while ntodo > 0 and not (found_bad and not locate):
        # keep what the extrema so far cannot prune, in order
        keep = 0
        for s in range(ntodo):
            m = todo[s]
            if not _prunable(G2[m], K2[m], E2[m], kbest, ebest, margin):
                todo[keep] = m
                keep += 1
        ntodo = keep
        if ntodo == 0:
            break
        # a round: first every leaf not proved good (they are first in the order and are
        # evaluated whatever the extrema); then ROUND leaves a thread, doubling each round
        if not prune:
            take = ntodo
        elif rounds == 0 and nunproven > 0:
            take = min(ntodo, nunproven)
        else:
            take = min(ntodo, size)
            size *= 2
        for t in prange(T):
            for s in range(t, take, T):
                m = todo[s]
                q = pend[m]
                qx, rest = q // (ly * lz), q % (ly * lz)
                qy, qz = rest // lz, rest % lz
                i0, i1, j0, j1, k0, k1 = _box_ranges(qx, qy, qz, sx, sy, sz, nx, nj, nz)
                _eval_block(xs, ys, zs, i0, i1, j0, j1, k0, k1, ny, a, b, R, r,
                            SX[t], SY[t], SZ[t], SV[t, 0], SV[t, 1], SV[t, 2], SV[t, 3],
                            SS[t], SM[t], SI[t], out, first, fcode, fmeas, q, locate)
                state[q] = 2
        for s in range(take):
            q = pend[todo[s]]
            kbest = max(kbest, out[q, 0])
            ebest = min(ebest, out[q, 1])
            found_bad = found_bad or out[q, 2] > 0.0
        for s in range(take, ntodo):
            todo[s - take] = todo[s]
        ntodo -= take
        rounds += 1
    # the result, as the drivers' blocks
    best = np.empty((1, 2))
    diag = np.zeros((1, 3))
    f1 = np.empty((1, 4), np.int64)
    c1 = np.zeros((1, 4))
    m1 = np.zeros((1, 4))
    for cls in range(4):
        f1[0, cls] = -1
    # the sample's values are values at good grid points: they belong to the extrema
    kmax, emin, bad, npts, nev = ksample, esample, 0.0, nsample, 0.0
    for q in range(nleaf):
        if state[q] != 2:
            continue
        kmax = max(kmax, out[q, 0])
        emin = min(emin, out[q, 1])
        bad += out[q, 2]
        npts += out[q, 3]
        nev += 1.0
        for cls in range(4):
            w = first[q, cls]
            if w >= 0 and (f1[0, cls] < 0 or w < f1[0, cls]):
                f1[0, cls] = w
                c1[0, cls] = fcode[q, cls]
                m1[0, cls] = fmeas[q, cls]
    best[0, 0], best[0, 1] = kmax, emin
    diag[0, 2] = bad
    stats = np.empty(4)
    stats[0], stats[1], stats[2], stats[3] = npts, nbox, nev, rounds
    return best, diag, f1, c1, m1, stats


def reduce_axes(kind: int, xs, ys, zs, a, b, R, r, p0, p1=0.0, *, locate: bool = True):
    """:func:`.drivers.reduce_axes`, pruned: for STIFFNESS with k = 1 (``p0 == 1``) only
    the blocks of points that can hold an extremum are evaluated, with the same values, bad
    flag and first bad point of each class as the full pass, to the bit; the Reduction's
    ``computed`` says how many points were evaluated and ``boxes`` how many blocks were
    bounded.  Another kind, or a grid of more than :data:`.drivers.MAX_POINTS` points (one
    pruned call is not interruptible), is reduced in full by :func:`.drivers.reduce_axes`."""
    if kind == STIFFNESS and float(p0) == 1.0:
        xs, ys, zs = (np.ascontiguousarray(v, dtype=np.float64) for v in (xs, ys, zs))
        ny = ys.shape[0]
        nj = (ny + 1) // 2 if axis_mirrored(ys) else ny
        total = xs.shape[0] * nj * zs.shape[0]
        if total <= MAX_POINTS:
            best, diag, first, fcode, fmeas, stats = _call(
                prune_stiffness, xs, ys, zs, nj, float(a), float(b), float(R), float(r),
                bool(locate), LEAF[0], LEAF[1], LEAF[2], MARGIN, threads(), True)
            red = _result(STIFFNESS, best, diag, first, fcode, fmeas, total)
            red.computed, red.boxes = int(stats[0]), int(stats[1])
            return red
    return _full_axes(kind, xs, ys, zs, a, b, R, r, p0, p1, locate=locate)
