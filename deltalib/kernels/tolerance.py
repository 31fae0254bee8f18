"""Compiled kernels (numba) of the manufacturing-tolerance model, :mod:`deltalib.tolerance`.

The per-point arithmetic of the built robot -- the sphere centres of eq. (tolerance
chapter) S_i = (R_i + a_i cos theta_i) e_i + a_i sin theta_i z - r_i E_i, the intersection
of three spheres of unequal radii on the commanded point's side of the plane of the
centres, and the pose error e = P_built - P -- written once per point and deviation, with
the loops over points run in parallel.  The numpy functions of :mod:`deltalib.tolerance`
stay the reference; the tests hold the two to 1e-9.

* :func:`errors` -- e for every point and every deviation vector, (n, K, 3), and a mask.
* :func:`mc_reduce` -- the Monte Carlo reduction in the kernel: per point, the largest
  |e_x|, |e_y|, |e_z|, |e| over K deviations and their quantiles (numpy's default
  "linear" definition), without storing the n x K errors.

Imports only numpy, math and the kernels' numba decorators (:mod:`.jit`), as every kernel.
"""

import math

import numpy as np

from .jit import inline, jit, pjit, prange

__all__ = ["errors", "mc_reduce"]

_S3 = math.sqrt(3.0) / 2.0
#: Nominal leg directions E_i (exactly as deltalib.geometry.E) and their perpendiculars.
_EX = np.array([1.0, -0.5, -0.5])
_EY = np.array([0.0, _S3, -_S3])


@inline
def _centre(nominal, i, ct, st, Q, k, trig, kt):
    """Sphere centre S_i (x, y, z) and radius b_i of built leg i.  ``ct``, ``st``: cos and
    sin of the commanded angle theta_i; the deviation is the row ``Q[k]`` (18,) and
    ``trig[kt]`` (12,) holds its cos dphi_1..3, sin dphi_1..3, cos dtheta_1..3,
    sin dtheta_1..3 (rows, not views: no reference counting in the inner loop)."""
    a = nominal[0] + Q[k, i]
    b = nominal[1] + Q[k, 3 + i]
    R = nominal[2] + Q[k, 6 + i]
    r = nominal[3] + Q[k, 9 + i]
    c, s = trig[kt, i], trig[kt, 3 + i]
    Ex, Ey = _EX[i], _EY[i]
    ex = c * Ex - s * Ey
    ey = c * Ey + s * Ex
    cd, sd = trig[kt, 6 + i], trig[kt, 9 + i]
    cth = ct * cd - st * sd          # cos(theta_i + dtheta_i)
    sth = st * cd + ct * sd          # sin(theta_i + dtheta_i)
    radial = R + a * cth
    return radial * ex - r * Ex, radial * ey - r * Ey, a * sth, b


@jit
def _trig(Q, k, trig, kt):
    for i in range(3):
        trig[kt, i] = math.cos(Q[k, 12 + i])
        trig[kt, 3 + i] = math.sin(Q[k, 12 + i])
        trig[kt, 6 + i] = math.cos(Q[k, 15 + i])
        trig[kt, 9 + i] = math.sin(Q[k, 15 + i])


@jit
def _error_one(nominal, px, py, pz, ct, st, Q, k, trig, kt, out):
    """Pose error of one built robot at one commanded point; returns False where the
    built legs cannot close.  ``ct``, ``st`` (3,): cos and sin of the nominal IK angles;
    ``Q[k]`` (18,): the deviations, ``trig[kt]`` their cosines and sines (:func:`_trig`)."""
    x0, y0, z0, b0 = _centre(nominal, 0, ct[0], st[0], Q, k, trig, kt)
    x1, y1, z1, b1 = _centre(nominal, 1, ct[1], st[1], Q, k, trig, kt)
    x2, y2, z2, b2 = _centre(nominal, 2, ct[2], st[2], Q, k, trig, kt)
    n2x, n2y, n2z = x1 - x0, y1 - y0, z1 - z0
    n3x, n3y, n3z = x2 - x0, y2 - y0, z2 - z0
    dx = n2y * n3z - n2z * n3y
    dy = n2z * n3x - n2x * n3z
    dz = n2x * n3y - n2y * n3x
    dd = dx * dx + dy * dy + dz * dz
    b1sq = b0 * b0
    c2 = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z + b1sq - b1 * b1)
    c3 = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z + b1sq - b2 * b2)
    ax = n3y * dz - n3z * dy           # n3 x d
    ay = n3z * dx - n3x * dz
    az = n3x * dy - n3y * dx
    bx = dy * n2z - dz * n2y           # d x n2
    by = dz * n2x - dx * n2z
    bz = dx * n2y - dy * n2x
    scale = max(abs(x0), abs(y0), abs(z0), abs(x1), abs(y1), abs(z1), abs(x2), abs(y2), abs(z2))
    scale = scale**4 + 1e-300
    if not dd > 1e-24 * scale:
        return False
    Qx = (c2 * ax + c3 * bx) / dd
    Qy = (c2 * ay + c3 * by) / dd
    Qz = (c2 * az + c3 * bz) / dd
    h2 = (b1sq - (Qx * Qx + Qy * Qy + Qz * Qz)) / dd
    if not h2 >= 0.0:
        return False
    side = (px - x0 - Qx) * dx + (py - y0 - Qy) * dy + (pz - z0 - Qz) * dz
    t = math.sqrt(h2) if side >= 0.0 else -math.sqrt(h2)
    out[0] = x0 + Qx + t * dx - px
    out[1] = y0 + Qy + t * dy - py
    out[2] = z0 + Qz + t * dz - pz
    return True


@pjit
def errors(nominal, P, theta, Q):
    """e (n, K, 3) and ok (n, K) for points P (n, 3), nominal angles theta (n, 3) and
    deviations Q (n, K, 18) or (1, K, 18) (the same K deviations at every point)."""
    n = P.shape[0]
    K = Q.shape[1]
    stride = 0 if Q.shape[0] == 1 else 1
    e = np.full((n, K, 3), np.nan)
    ok = np.zeros((n, K), dtype=np.bool_)
    for p in prange(n):
        out = np.empty(3)
        trig = np.empty((1, 12))
        ct = np.cos(theta[p])
        st = np.sin(theta[p])
        Qp = Q[np.int64(p) * stride]
        for k in range(K):
            _trig(Qp, k, trig, 0)
            if _error_one(nominal, P[p, 0], P[p, 1], P[p, 2], ct, st, Qp, k, trig, 0, out):
                e[p, k, 0] = out[0]
                e[p, k, 1] = out[1]
                e[p, k, 2] = out[2]
                ok[p, k] = True
    return e, ok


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
def mc_reduce(nominal, P, theta, Q, qs):
    """Per point: the largest |e_x|, |e_y|, |e_z|, |e| over the K deviations Q (K, 18)
    (mx, (n, 4)), their quantiles qs (quant, (len(qs), n, 4)), and ok (n,): False where
    some built robot cannot close at that point (its values are then NaN)."""
    n = P.shape[0]
    K = Q.shape[0]
    nq = qs.shape[0]
    mx = np.full((n, 4), np.nan)
    quant = np.full((nq, n, 4), np.nan)
    ok = np.ones(n, dtype=np.bool_)
    trig = np.empty((K, 12))                 # the deviations' cosines and sines, once
    for k in range(K):
        _trig(Q, k, trig, k)
    for p in prange(n):
        out = np.empty(3)
        vals = np.empty((4, K))
        ct = np.cos(theta[p])
        st = np.sin(theta[p])
        good = True
        for k in range(K):
            if not _error_one(nominal, P[p, 0], P[p, 1], P[p, 2], ct, st, Q, k, trig, k, out):
                good = False
                break
            vals[0, k] = abs(out[0])
            vals[1, k] = abs(out[1])
            vals[2, k] = abs(out[2])
            vals[3, k] = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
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
    return mx, quant, ok
