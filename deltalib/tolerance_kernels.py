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

Imports only numpy, numba and math, so that it can move with the other kernels.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["errors", "mc_reduce"]

_S3 = math.sqrt(3.0) / 2.0
#: Nominal leg directions E_i (exactly as deltalib.geometry.E) and their perpendiculars.
_EX = np.array([1.0, -0.5, -0.5])
_EY = np.array([0.0, _S3, -_S3])


@nb.njit(cache=True, fastmath=False)
def _error_one(nominal, px, py, pz, theta, q, out):
    """Pose error of one built robot at one commanded point; returns False where the
    built legs cannot close.  ``theta`` (3,): nominal IK angles; ``q`` (18,): deviations."""
    a0, b0, R0, r0 = nominal[0], nominal[1], nominal[2], nominal[3]
    Sx = np.empty(3)
    Sy = np.empty(3)
    Sz = np.empty(3)
    rad = np.empty(3)
    for i in range(3):
        a = a0 + q[i]
        rad[i] = b0 + q[3 + i]
        R = R0 + q[6 + i]
        r = r0 + q[9 + i]
        c, s = math.cos(q[12 + i]), math.sin(q[12 + i])
        Ex, Ey = _EX[i], _EY[i]
        ex = c * Ex - s * Ey
        ey = c * Ey + s * Ex
        th = theta[i] + q[15 + i]
        radial = R + a * math.cos(th)
        Sx[i] = radial * ex - r * Ex
        Sy[i] = radial * ey - r * Ey
        Sz[i] = a * math.sin(th)
    n2x, n2y, n2z = Sx[1] - Sx[0], Sy[1] - Sy[0], Sz[1] - Sz[0]
    n3x, n3y, n3z = Sx[2] - Sx[0], Sy[2] - Sy[0], Sz[2] - Sz[0]
    dx = n2y * n3z - n2z * n3y
    dy = n2z * n3x - n2x * n3z
    dz = n2x * n3y - n2y * n3x
    dd = dx * dx + dy * dy + dz * dz
    b1sq = rad[0] * rad[0]
    c2 = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z + b1sq - rad[1] * rad[1])
    c3 = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z + b1sq - rad[2] * rad[2])
    # n3 x d and d x n2
    ax = n3y * dz - n3z * dy
    ay = n3z * dx - n3x * dz
    az = n3x * dy - n3y * dx
    bx = dy * n2z - dz * n2y
    by = dz * n2x - dx * n2z
    bz = dx * n2y - dy * n2x
    scale = 0.0
    for i in range(3):
        scale = max(scale, abs(Sx[i]), abs(Sy[i]), abs(Sz[i]))
    scale = scale**4 + 1e-300
    if not dd > 1e-24 * scale:
        return False
    Qx = (c2 * ax + c3 * bx) / dd
    Qy = (c2 * ay + c3 * by) / dd
    Qz = (c2 * az + c3 * bz) / dd
    h2 = (b1sq - (Qx * Qx + Qy * Qy + Qz * Qz)) / dd
    if not h2 >= 0.0:
        return False
    side = (px - Sx[0] - Qx) * dx + (py - Sy[0] - Qy) * dy + (pz - Sz[0] - Qz) * dz
    t = math.sqrt(h2) if side >= 0.0 else -math.sqrt(h2)
    out[0] = Sx[0] + Qx + t * dx - px
    out[1] = Sy[0] + Qy + t * dy - py
    out[2] = Sz[0] + Qz + t * dz - pz
    return True


@nb.njit(parallel=True, cache=True)
def errors(nominal, P, theta, Q):
    """e (n, K, 3) and ok (n, K) for points P (n, 3), nominal angles theta (n, 3) and
    deviations Q (n, K, 18) or (1, K, 18) (the same K deviations at every point)."""
    n = P.shape[0]
    K = Q.shape[1]
    stride = 0 if Q.shape[0] == 1 else 1
    e = np.full((n, K, 3), np.nan)
    ok = np.zeros((n, K), dtype=np.bool_)
    for p in nb.prange(n):
        out = np.empty(3)
        qi = np.int64(p) * stride
        for k in range(K):
            if _error_one(nominal, P[p, 0], P[p, 1], P[p, 2], theta[p], Q[qi, k], out):
                e[p, k, 0] = out[0]
                e[p, k, 1] = out[1]
                e[p, k, 2] = out[2]
                ok[p, k] = True
    return e, ok


@nb.njit(cache=True)
def _quantile_sorted_select(v, qs, res, row):
    """numpy's default (linear) quantiles of v for each q in qs, by selection: v is
    partially reordered."""
    N = v.shape[0]
    for j in range(qs.shape[0]):
        pos = qs[j] * (N - 1)
        lo = int(math.floor(pos))
        hi = min(lo + 1, N - 1)
        part = np.partition(v, lo)
        vlo = part[lo]
        vhi = vlo
        if hi > lo:
            vhi = np.min(part[lo + 1:])
        res[j, row] = vlo + (vhi - vlo) * (pos - lo)


@nb.njit(parallel=True, cache=True)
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
    for p in nb.prange(n):
        out = np.empty(3)
        vals = np.empty((4, K))
        good = True
        for k in range(K):
            if not _error_one(nominal, P[p, 0], P[p, 1], P[p, 2], theta[p], Q[k], out):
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
            mx[p, o] = np.max(vals[o])
            _quantile_sorted_select(vals[o].copy(), qs, res, o)
        for j in range(nq):
            for o in range(4):
                quant[j, p, o] = res[j, o]
    return mx, quant, ok
