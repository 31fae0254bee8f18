"""Compiled kernels (numba) of the manufacturing-tolerance model, :mod:`deltalib.tolerance`.

A robot built within its tolerances is the reference robot's 33 parameters (the order of
:data:`deltalib.robot.NAMES`, ``base``) plus a deviation.  Per point and deviation the
kernels build the built robot's leg table (the form of :mod:`deltalib.kernels.robot`, as
its flat tuple of 48 numbers: D = A - c, u, axis, w, a, b, cos theta0, sin theta0 per
leg) from ``base``, the reference's
cosines and sines ``trig`` (3 legs x 10: phi, phi + tilt_vertical, tilt_radial, psi,
theta0) turned by the deviation's angles, then intersect the three spheres with
:func:`deltalib.kernels.robot.meet` at the true arm angles
(:func:`deltalib.kernels.robot.true_angle` of the commanded ones) and take the
intersection on the commanded point's side of the plane of the centres.  The numpy
functions of :mod:`deltalib.tolerance` stay the reference; the tests hold the two to 1e-9.

A deviation enters as its non-zero columns: ``Q[..., c]`` is the deviation of parameter
``cols[c]`` (every other parameter is as the reference's).

* :func:`errors` -- e for every point and deviation, (n, K, 3), and a mask;
* :func:`gradient` -- at one deviation per point, an objective (|e_x|, |e_y|, |e_z| or
  |e|) and its gradient in the deviation's columns, from the built robot's leg factors;
* :func:`mc_reduce` -- the Monte Carlo reduction in the kernel: per point, the largest
  |e_x|, |e_y|, |e_z|, |e| over K deviations and their quantiles (numpy's default
  "linear" definition), without storing the n x K errors.

With ``homed`` the error is that after homing, e(P, q) - e(H, q), H the home point
commanded with the angles ``thH``.

Imports only numpy, math and its siblings, as every kernel.
"""

import math

import numpy as np

from .jit import inline, jit, pjit, prange
from .robot import NL, meet, table, true_angle

__all__ = ["errors", "gradient", "mc_tables", "mc_reduce", "NQ"]

#: Entries of a deviation vector (11 parameters x 3 legs, parameter-major).
NQ = 33
#: Numbers per leg of the derivative pieces: R, cos phi, sin phi, r, cos psi, sin psi, cos
#: and sin of tilt_radial.
NX = 8


@inline
def _rot(c, s, d):
    """cos and sin of (angle + d) from the angle's cosine c and sine s (exact for d = 0)."""
    if d == 0.0:
        return c, s
    cd = math.cos(d)
    sd = math.sin(d)
    return c * cd - s * sd, s * cd + c * sd


@jit
def _leg(base, trig, dev, i):
    """Leg i of the robot base + dev: its 16 leg-table numbers and 8 derivative pieces."""
    R = base[i] + dev[i]
    h = base[6 + i] + dev[6 + i]
    a = base[15 + i] + dev[15 + i]
    b = base[21 + i] + dev[21 + i]
    r = base[24 + i] + dev[24 + i]
    hp = base[30 + i] + dev[30 + i]
    dphi = dev[3 + i]
    cp, sp = _rot(trig[i, 0], trig[i, 1], dphi)
    cu, su = _rot(trig[i, 2], trig[i, 3], dphi + dev[12 + i])
    ct, st = _rot(trig[i, 4], trig[i, 5], dev[9 + i])
    cq, sq = _rot(trig[i, 6], trig[i, 7], dev[27 + i])
    c0, s0 = _rot(trig[i, 8], trig[i, 9], dev[18 + i])
    row = (R * cp - r * cq, R * sp - r * sq, h - hp, cu, su, 0.0, -ct * su, ct * cu, st,
           st * su, -st * cu, ct, a, b, c0, s0)
    return row, (R, cp, sp, r, cq, sq, ct, st)


@jit
def _table(base, trig, dev):
    """The leg table of the robot base + dev as the flat tuple of
    :func:`deltalib.kernels.robot.table` (48 numbers), and its derivative pieces (24)."""
    l0, x0 = _leg(base, trig, dev, 0)
    l1, x1 = _leg(base, trig, dev, 1)
    l2, x2 = _leg(base, trig, dev, 2)
    return l0 + l1 + l2, x0 + x1 + x2


@inline
def _scatter(Q, p, k, cols, dev):
    for j in range(NQ):
        dev[j] = 0.0
    for c in range(cols.shape[0]):
        dev[cols[c]] = Q[p, k, c]


@inline
def _pose(L, px, py, pz, ct, st, out):
    """The built pose for commanded angles (cos, sin per leg ct, st (3,)) on the side of
    (px, py, pz): out (3,); False where the legs cannot close."""
    ca, sa = true_angle(ct[0], st[0], L, 0)
    cb, sb = true_angle(ct[1], st[1], L, 1)
    cc, sc = true_angle(ct[2], st[2], L, 2)
    code, mx, my, mz, ex, ey, ez = meet(ca, sa, cb, sb, cc, sc, L)
    if code != 0.0:
        return False
    side = (px - mx) * ex + (py - my) * ey + (pz - mz) * ez
    if side >= 0.0:
        out[0] = mx + ex
        out[1] = my + ey
        out[2] = mz + ez
    else:
        out[0] = mx - ex
        out[1] = my - ey
        out[2] = mz - ez
    return True


@inline
def _error(L, P, p, ct, st, H, hct, hst, homed, out, tmp):
    """e (out, 3) of the built robot L commanded to P[p] (angles' cos ct, sin st), or, with
    ``homed``, e(P) - e(H); False where the legs cannot close."""
    if not _pose(L, P[p, 0], P[p, 1], P[p, 2], ct, st, out):
        return False
    out[0] -= P[p, 0]
    out[1] -= P[p, 1]
    out[2] -= P[p, 2]
    if homed:
        if not _pose(L, H[0], H[1], H[2], hct, hst, tmp):
            return False
        out[0] -= tmp[0] - H[0]
        out[1] -= tmp[1] - H[1]
        out[2] -= tmp[2] - H[2]
    return True


@pjit
def errors(base, trig, P, theta, Q, cols, H, thH, homed):
    """e (n, K, 3) and ok (n, K) for points P (n, 3), commanded angles theta (n, 3) and
    deviations Q (n, K, m) or (1, K, m) in the columns ``cols`` (m,) (the same K deviations
    at every point); ``homed``: e(P) - e(H) with H (3,) commanded with thH (3,)."""
    n = P.shape[0]
    K = Q.shape[1]
    stride = 0 if Q.shape[0] == 1 else 1
    e = np.full((n, K, 3), np.nan)
    ok = np.zeros((n, K), dtype=np.bool_)
    hct = np.cos(thH)
    hst = np.sin(thH)
    for p in prange(n):
        out = np.empty(3)
        tmp = np.empty(3)
        dev = np.empty(NQ)
        ct = np.cos(theta[p])
        st = np.sin(theta[p])
        row = np.int64(p) * stride
        for k in range(K):
            _scatter(Q, row, k, cols, dev)
            L, X = _table(base, trig, dev)
            if _error(L, P, p, ct, st, H, hct, hst, homed, out, tmp):
                e[p, k, 0] = out[0]
                e[p, k, 1] = out[1]
                e[p, k, 2] = out[2]
                ok[p, k] = True
    return e, ok


@inline
def _leg_k(kind, i, nx, ny, nz, L, X, cs, sn):
    """Leg factor k = n_i . dS_i / dq of parameter ``kind`` (deltalib.robot.PARAMETERS
    order) of leg i at the unit rod n and the true angle's cos cs, sin sn."""
    if kind == 7:  # b
        return 1.0
    if kind == 2:  # h
        return nz
    if kind == 10:  # hp
        return -nz
    a = L[16 * i + 12]
    cu, su = L[16 * i + 3], L[16 * i + 4]
    nu = nx * cu + ny * su
    nw = nx * L[16 * i + 9] + ny * L[16 * i + 10] + nz * L[16 * i + 11]
    if kind == 5:  # a
        return cs * nu + sn * nw
    if kind == 6:  # theta0
        return a * (-sn * nu + cs * nw)
    R, cp, sp = X[NX * i], X[NX * i + 1], X[NX * i + 2]
    r, cq, sq = X[NX * i + 3], X[NX * i + 4], X[NX * i + 5]
    ct, st = X[NX * i + 6], X[NX * i + 7]
    nf = -nx * su + ny * cu
    if kind == 0:  # R
        return nx * cp + ny * sp
    if kind == 8:  # r
        return -(nx * cq + ny * sq)
    if kind == 9:  # psi
        return -r * (-nx * sq + ny * cq)
    if kind == 3:  # tilt_radial
        return a * sn * (-st * nz - ct * nf)
    turn = a * (cs * nf + sn * st * nu)
    if kind == 4:  # tilt_vertical
        return turn
    return R * (-nx * sp + ny * cp) + turn  # phi


@inline
def _factors(L, x, y, z, ct, st, Nn, C, cs3, sn3):
    """Unit rods Nn (3, 3) at the pose (x, y, z), the adjugate columns C (3 legs, 3) of
    Jp, the true angles' cos and sin (cs3, sn3); returns det Jp."""
    for i in range(3):
        c, s = true_angle(ct[i], st[i], L, i)
        cs3[i] = c
        sn3[i] = s
        o = 16 * i
        a, ib = L[o + 12], 1.0 / L[o + 13]
        Nn[i, 0] = (x - L[o] - a * (c * L[o + 3] + s * L[o + 9])) * ib
        Nn[i, 1] = (y - L[o + 1] - a * (c * L[o + 4] + s * L[o + 10])) * ib
        Nn[i, 2] = (z - L[o + 2] - a * (c * L[o + 5] + s * L[o + 11])) * ib
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        C[i, 0] = Nn[j, 1] * Nn[k, 2] - Nn[j, 2] * Nn[k, 1]
        C[i, 1] = Nn[j, 2] * Nn[k, 0] - Nn[j, 0] * Nn[k, 2]
        C[i, 2] = Nn[j, 0] * Nn[k, 1] - Nn[j, 1] * Nn[k, 0]
    return Nn[0, 0] * C[0, 0] + Nn[0, 1] * C[0, 1] + Nn[0, 2] * C[0, 2]


@pjit
def gradient(base, trig, P, theta, Q, cols, obj, H, thH, homed):
    """At the deviation Q[p, 0] (m columns ``cols``) of each point P[p] (commanded with
    theta[p]): the objective ``obj[p]`` (0, 1, 2: |e_x|, |e_y|, |e_z|; 3: |e|) in f (n,)
    and its gradient in the m columns in G (n, m), the built robot's first-order
    sensitivity (:func:`deltalib.tolerance.built_factors`); ok (n,) False where the legs
    cannot close or the pose is singular (f, G NaN).  ``homed`` as in :func:`errors`."""
    n = P.shape[0]
    m = cols.shape[0]
    f = np.full(n, np.nan)
    G = np.full((n, m), np.nan)
    ok = np.zeros(n, dtype=np.bool_)
    hct = np.cos(thH)
    hst = np.sin(thH)
    for p in prange(n):
        dev = np.empty(NQ)
        out = np.empty(3)
        pb = np.empty(3)
        hb = np.empty(3)
        Nn = np.empty((3, 3))
        C = np.empty((3, 3))
        CH = np.empty((3, 3))
        NH = np.empty((3, 3))
        cs3 = np.empty(3)
        sn3 = np.empty(3)
        hs3 = np.empty(3)
        hn3 = np.empty(3)
        ct = np.cos(theta[p])
        st = np.sin(theta[p])
        _scatter(Q, p, 0, cols, dev)
        L, X = _table(base, trig, dev)
        if not _pose(L, P[p, 0], P[p, 1], P[p, 2], ct, st, pb):
            continue
        det = _factors(L, pb[0], pb[1], pb[2], ct, st, Nn, C, cs3, sn3)
        if not abs(det) > 1e-9:
            continue
        out[0] = pb[0] - P[p, 0]
        out[1] = pb[1] - P[p, 1]
        out[2] = pb[2] - P[p, 2]
        detH = 1.0
        if homed:
            if not _pose(L, H[0], H[1], H[2], hct, hst, hb):
                continue
            detH = _factors(L, hb[0], hb[1], hb[2], hct, hst, NH, CH, hs3, hn3)
            if not abs(detH) > 1e-9:
                continue
            out[0] -= hb[0] - H[0]
            out[1] -= hb[1] - H[1]
            out[2] -= hb[2] - H[2]
        o = obj[p]
        wx, wy, wz = 0.0, 0.0, 0.0
        if o == 3:
            val = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
            if val > 0.0:
                wx, wy, wz = out[0] / val, out[1] / val, out[2] / val
        else:
            val = abs(out[o])
            sg = 1.0 if out[o] >= 0.0 else -1.0
            if o == 0:
                wx = sg
            elif o == 1:
                wy = sg
            else:
                wz = sg
        f[p] = val
        for c in range(m):
            j = cols[c]
            kind, i = j // 3, j % 3
            k = _leg_k(kind, i, Nn[i, 0], Nn[i, 1], Nn[i, 2], L, X, cs3[i], sn3[i])
            g = (wx * C[i, 0] + wy * C[i, 1] + wz * C[i, 2]) / det * k
            if homed:
                kh = _leg_k(kind, i, NH[i, 0], NH[i, 1], NH[i, 2], L, X, hs3[i], hn3[i])
                g -= (wx * CH[i, 0] + wy * CH[i, 1] + wz * CH[i, 2]) / detH * kh
            G[p, c] = g
        ok[p] = True
    return f, G, ok


@jit
def _select(v, lo, hi, k):
    """Reorder v[lo:hi] in place so that v[k] is its (k - lo)-th smallest value, with
    v[lo:k] <= v[k] <= v[k + 1:hi] (quickselect, Hoare partition, median-of-three)."""
    while hi - lo > 1:
        mid = (lo + hi - 1) // 2
        a, b, c = v[lo], v[mid], v[hi - 1]
        pivot = max(min(a, b), min(max(a, b), c))
        i, j = lo, hi - 1
        while i <= j:
            while v[i] < pivot:
                i += 1
            while v[j] > pivot:
                j -= 1
            if i <= j:
                v[i], v[j] = v[j], v[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j + 1
        elif k >= i:
            lo = i
        else:
            return


@jit
def _quantiles(v, qs, res, row):
    """numpy's default ("linear") quantiles of v for the ascending qs, into res[:, row];
    v is reordered in place."""
    N = v.shape[0]
    start = 0
    for j in range(qs.shape[0]):
        pos = qs[j] * (N - 1)
        lo = int(math.floor(pos))
        if lo >= start:
            _select(v, start, N, lo)
            start = lo + 1
        vlo = v[lo]
        vhi = vlo
        if lo + 1 < N and pos > lo:
            vhi = np.min(v[lo + 1:])
        res[j, row] = vlo + (vhi - vlo) * (pos - lo)


@pjit
def _tables(base, trig, Q, cols, H, thH, homed, T, EH, okH):
    """The leg tables T (K, 3, NL) of the K deviations Q (1, K, m), and with ``homed``
    their errors at home EH (K, 3) (okH False where a robot cannot close there)."""
    K = Q.shape[1]
    hct = np.cos(thH)
    hst = np.sin(thH)
    for k in prange(K):
        dev = np.empty(NQ)
        hb = np.empty(3)
        _scatter(Q, 0, k, cols, dev)
        L, X = _table(base, trig, dev)
        for i in range(3):
            for c in range(NL):
                T[k, i, c] = L[NL * i + c]
        okH[k] = True
        if homed:
            if _pose(L, H[0], H[1], H[2], hct, hst, hb):
                EH[k, 0] = hb[0] - H[0]
                EH[k, 1] = hb[1] - H[1]
                EH[k, 2] = hb[2] - H[2]
            else:
                okH[k] = False


@pjit
def _reduce(T, EH, homed, P, theta, qs, mx, quant, ok):
    n = P.shape[0]
    K = T.shape[0]
    nq = qs.shape[0]
    for p in prange(n):
        out = np.empty(3)
        vals = np.empty((4, K))
        ct = np.cos(theta[p])
        st = np.sin(theta[p])
        good = True
        for k in range(K):
            L = table(T[k])  # the 48 numbers of robot k, in registers
            if not _pose(L, P[p, 0], P[p, 1], P[p, 2], ct, st, out):
                good = False
                break
            ex = out[0] - P[p, 0]
            ey = out[1] - P[p, 1]
            ez = out[2] - P[p, 2]
            if homed:
                ex -= EH[k, 0]
                ey -= EH[k, 1]
                ez -= EH[k, 2]
            vals[0, k] = abs(ex)
            vals[1, k] = abs(ey)
            vals[2, k] = abs(ez)
            vals[3, k] = math.sqrt(ex * ex + ey * ey + ez * ez)
        if not good:
            ok[p] = False
            continue
        res = np.empty((nq, 4))
        for o in range(4):
            mx[p, o] = np.max(vals[o])  # before the reordering of _quantiles
            _quantiles(vals[o], qs, res, o)
        for j in range(nq):
            for o in range(4):
                quant[j, p, o] = res[j, o]


def mc_tables(base, trig, Q, cols, H, thH, homed):
    """The leg tables T (K, 3, NL) of the K built robots Q (1, K, m), their errors at home
    EH (K, 3) (with ``homed``) and okH (K,): False where one cannot close at home."""
    K = Q.shape[1]
    T = np.empty((K, 3, NL))
    EH = np.zeros((K, 3))
    okH = np.ones(K, dtype=np.bool_)
    _tables(base, trig, Q, cols, H, thH, homed, T, EH, okH)
    return T, EH, okH


def mc_reduce(base, trig, P, theta, Q, cols, H, thH, homed, qs, tables=None):
    """Per point: the largest |e_x|, |e_y|, |e_z|, |e| over the K deviations Q (1, K, m)
    (mx, (n, 4)), their quantiles qs (quant, (len(qs), n, 4)), and ok (n,): False where
    some built robot cannot close at that point or at home (its values are then NaN).
    ``tables``: the robots' :func:`mc_tables`, when computed already (a caller that
    splits the points into several calls builds them once)."""
    n = P.shape[0]
    T, EH, okH = mc_tables(base, trig, Q, cols, H, thH, homed) if tables is None else tables
    mx = np.full((n, 4), np.nan)
    quant = np.full((len(qs), n, 4), np.nan)
    ok = np.ones(n, dtype=np.bool_)
    if not okH.all():
        ok[:] = False
        return mx, quant, ok
    _reduce(T, EH, homed, P, theta, qs, mx, quant, ok)
    return mx, quant, ok
