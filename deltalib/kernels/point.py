"""Scalar per-point arithmetic of the kernels, and the loops over a chunk of points.

What makes the kernels fast is mostly algorithmic; the compiler comes second.

* One pass per point, everything in registers: the closed-form inverse kinematics of
  eqs. 2.6-2.9, the distal-link directions n_i and J_theta of eqs. 2.32-2.38, K as the sum of
  three rank-one terms (section 3.2) and its eigenvalues in closed form by the steps of
  :func:`deltalib.stiffness.sym3_eigvalsh` (the lone eigenvalue of the characteristic cubic,
  deflation on its eigenvector, the smallest from det K).  No matrix routine per point; the
  scalar helpers are inlined so that the loop over a chunk of 256 points runs in SIMD lanes.
* No trigonometric call per point: with t = tan(theta_1i / 2) from eq. 2.9,
  cos theta_1i = (1 - t^2) / (1 + t^2) and sin theta_1i = 2 t / (1 + t^2); the eight
  corners theta_0 +/- eps of Algorithm 1 then follow by the angle-addition formulas with one
  cos eps and sin eps per call; cos(acos(r) / 3) of the cubic is a polynomial and a Newton
  step.
* Branch-free (selects only), so that the chunk loops vectorise; every point gets a status
  code of :mod:`.status` and the measure that goes with it (h_i of the leg that cannot
  reach, or the singularity measure), as the numpy reference path computes them.

Lengths in the geometry's unit, angles in radians.  Imports numpy, math and its siblings.
"""

import math

import numpy as np
from numpy.polynomial import chebyshev

from .jit import inline, jit
from .status import (COLLINEAR_TOL, NO_ASSEMBLY, REACH_TOL, SINGULAR_I, SINGULAR_II,
                     SINGULAR_TOL, STIFFNESS, UNREACHABLE_1, UNREACHABLE_2, UNREACHABLE_3)

_S3 = math.sqrt(3.0) / 2.0  # sin 120 deg, exactly as deltalib.geometry.E
_TOL = float(SINGULAR_TOL)
_REACH = float(REACH_TOL)
_COLL = float(COLLINEAR_TOL)
_U1, _U2, _U3 = float(UNREACHABLE_1), float(UNREACHABLE_2), float(UNREACHABLE_3)
_S1, _S2, _NA = float(SINGULAR_I), float(SINGULAR_II), float(NO_ASSEMBLY)


@inline
def leg_cs(u, v, w, a, b):
    """cos and sin of theta_1i for leg coordinates (u, v, w), whether the leg reaches, and
    the discriminant D of eq. 2.9 (-h_i of eq. 2.39).

    The root t = tan(theta_1i / 2) of eq. 2.9 with the smaller |t|, as in
    kinematics._ik_roots, with the two roots t_a = q / (G + E) and t_b = (G - E) / q
    compared by cross-multiplication; then cos = (1 - t^2)/(1 + t^2), sin = 2t/(1 + t^2),
    written with h = 1/t when |t| > 1 so that nothing overflows.  Two divisions in all.
    """
    G = u * u + v * v + w * w + (a * a - b * b)
    Ec = 2.0 * a * u
    Fc = 2.0 * a * w
    D = Ec * Ec + Fc * Fc - G * G
    scale = Ec * Ec + Fc * Fc
    sqrtD = math.sqrt(max(D, 0.0))
    q = Fc + sqrtD if Fc >= 0.0 else Fc - sqrtD
    den = G + Ec
    nb = Fc if q == 0.0 else G - Ec  # t_b = nb / db
    db = den if q == 0.0 else q
    take_a = abs(q) * abs(db) < abs(nb) * abs(den)  # |t_a| < |t_b|; t_a = 0/0 counts as inf
    num = q if take_a else nb
    dnm = den if take_a else db
    inv = abs(num) > abs(dnm)  # |t| > 1
    h = dnm / num if inv else num / dnm  # t, or 1/t
    ok = (D >= -_REACH * max(scale, 1e-300)) & (dnm != 0.0) & (h == h)
    h2 = h * h
    rden = 1.0 / (1.0 + h2)
    c = (1.0 - h2) * rden
    return (-c if inv else c), 2.0 * h * rden, ok, D


@inline
def leg_n(x, y, z, ce, se, a, ib, R, r, c1, s1):
    """Unit vector n_i of B_iC_i (a row of Jp, eqs. 2.32-2.33) and J_theta,ii (eq. 2.38);
    ib = 1/b."""
    radial = (r - R) - a * c1
    nx = (x + radial * ce) * ib
    ny = (y + radial * se) * ib
    nz = (z - a * s1) * ib
    return nx, ny, nz, a * (-s1 * (nx * ce + ny * se) + c1 * nz)


@inline
def pose(x, y, z, a, b, R, r):
    """IK and Jacobian factors at P: (status, cos/sin theta_1i, n_1, n_2, n_3, J_theta,
    det Jp, measure).

    status (a float holding a code of :mod:`.status`): OK, UNREACHABLE_i for the first leg
    i that cannot reach P (measure h_i = -D), else SINGULAR_I (measure min_i |J_theta,ii| / a)
    or SINGULAR_II (measure |det Jp|) when that measure is at most SINGULAR_TOL, as
    kinematics.checked_factors decides."""
    off = r - R
    c0, s0, ok0, D0 = leg_cs(x + off, y, z, a, b)
    c1, s1, ok1, D1 = leg_cs(x * -0.5 + y * _S3 + off, -x * _S3 + y * -0.5, z, a, b)
    c2, s2, ok2, D2 = leg_cs(x * -0.5 + y * -_S3 + off, x * _S3 + y * -0.5, z, a, b)
    ib = 1.0 / b
    ax, ay, az, d0 = leg_n(x, y, z, 1.0, 0.0, a, ib, R, r, c0, s0)
    bx, by, bz, d1 = leg_n(x, y, z, -0.5, _S3, a, ib, R, r, c1, s1)
    cx, cy, cz, d2 = leg_n(x, y, z, -0.5, -_S3, a, ib, R, r, c2, s2)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    t1 = min(abs(d0), abs(d1), abs(d2))
    regular1 = t1 > _TOL * a
    regular2 = abs(det) > _TOL
    code = 0.0 if regular2 else _S2
    measure = abs(det)
    code = code if regular1 else _S1
    measure = measure if regular1 else t1 / a
    code = code if ok2 else _U3
    measure = measure if ok2 else -D2
    code = code if ok1 else _U2
    measure = measure if ok1 else -D1
    code = code if ok0 else _U1
    measure = measure if ok0 else -D0
    return (code, c0, s0, c1, s1, c2, s2, ax, ay, az, bx, by, bz, cx, cy, cz, d0, d1, d2, det,
            measure)


def _third_angle_fit(degree: int = 8) -> tuple:
    """Power-basis coefficients, in t = 2 rr - 1, of the Chebyshev interpolant of
    cos(acos(rr) / 3) on rr in [0, 1] (analytic there: 4 f^3 - 3 f = rr has a simple root)."""
    nodes = np.cos(np.pi * (np.arange(64) + 0.5) / 64)
    coef = chebyshev.chebfit(nodes, np.cos(np.arccos(0.5 * (nodes + 1.0)) / 3.0), degree)
    return tuple(float(c) for c in chebyshev.cheb2poly(coef))


#: The coefficients of :func:`_third_angle_fit`, written out: the fit's last digits depend
#: on the process's linear-algebra state (a least-squares fit whose power basis amplifies
#: rounding; two processes of one test run gave 1.2082819929e-06 and 1.2082819917e-06 for
#: the last), and numba freezes them into the compiled kernels, so they are fixed here for
#: every process and every cache.  The tests hold them to the fit to 1e-6 relative.
_THIRD = (0.9396926205928783, 0.06582179542175046, -0.006431404428180512,
          0.0011068109409095531, -0.0002337206708982351, 5.436474012830737e-05,
          -1.3585117760425878e-05, 4.325623469557197e-06, -1.2082819929372867e-06)


@inline
def cos_third_acos(rr):
    """cos(acos(rr) / 3) for rr in [0, 1] without trigonometric calls.

    A degree-8 polynomial (relative error below 2e-9) and one Newton step on
    4 f^3 - 3 f = rr, whose slope 12 f^2 - 3 is at least 6 there: relative error below
    3e-16 on a 200,001-point scan against numpy's arccos and cos.
    """
    t = 2.0 * rr - 1.0
    f = _THIRD[8]
    f = f * t + _THIRD[7]
    f = f * t + _THIRD[6]
    f = f * t + _THIRD[5]
    f = f * t + _THIRD[4]
    f = f * t + _THIRD[3]
    f = f * t + _THIRD[2]
    f = f * t + _THIRD[1]
    f = f * t + _THIRD[0]
    return f - (4.0 * f * f * f - 3.0 * f - rr) / (12.0 * f * f - 3.0)


@inline
def stiff(ax, ay, az, bx, by, bz, cx, cy, cz, d0, d1, d2, det, k):
    """kappa_s = 1/sigma_min (eq. 3.8) and eta_s = sigma_min/sigma_max (eq. 3.10) of
    K = k sum_i n_i n_i^T / J_theta,ii^2, by the steps of stiffness.sym3_eigvalsh: the lone
    eigenvalue from the characteristic cubic, deflation on its eigenvector for the other two,
    and sigma_min = det K / (sigma_mid sigma_max)."""
    i012 = 1.0 / (d0 * d1 * d2)
    i0 = d1 * d2 * i012
    i1 = d0 * d2 * i012
    i2 = d0 * d1 * i012
    w0 = k * (i0 * i0)
    w1 = k * (i1 * i1)
    w2 = k * (i2 * i2)
    a11 = w0 * ax * ax + w1 * bx * bx + w2 * cx * cx
    a22 = w0 * ay * ay + w1 * by * by + w2 * cy * cy
    a33 = w0 * az * az + w1 * bz * bz + w2 * cz * cz
    a12 = w0 * ax * ay + w1 * bx * by + w2 * cx * cy
    a13 = w0 * ax * az + w1 * bx * bz + w2 * cx * cz
    a23 = w0 * ay * az + w1 * by * bz + w2 * cy * cz
    q = (a11 + a22 + a33) * (1.0 / 3.0)
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    b11 = a11 - q
    b22 = a22 - q
    b33 = a33 - q
    p = math.sqrt((b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1) * (1.0 / 6.0))
    detB = (b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13)
            + a13 * (a12 * a23 - b22 * a13))
    rr = detB / (2.0 * p * p * p) if p > 0.0 else 0.0
    rr = min(max(rr, -1.0), 1.0)
    top = rr >= 0.0  # the lone eigenvalue is the largest (else the smallest)
    sgn = 1.0 if top else -1.0
    # cos(phi) or cos(phi + 2 pi / 3) = -cos(acos(-rr) / 3), phi = acos(rr) / 3
    lone = q + sgn * 2.0 * p * cos_third_acos(sgn * rr)
    # its eigenvector: the longest cross product of two rows of M = K - lone I
    m11, m22, m33 = a11 - lone, a22 - lone, a33 - lone
    c1x, c1y, c1z = a12 * a23 - a13 * m22, a13 * a12 - m11 * a23, m11 * m22 - a12 * a12
    c2x, c2y, c2z = m22 * m33 - a23 * a23, a23 * a13 - a12 * m33, a12 * a23 - m22 * a13
    c3x, c3y, c3z = a23 * a13 - m33 * a12, m33 * m11 - a13 * a13, a13 * a12 - a23 * m11
    n1 = c1x * c1x + c1y * c1y + c1z * c1z
    n2 = c2x * c2x + c2y * c2y + c2z * c2z
    n3 = c3x * c3x + c3y * c3y + c3z * c3z
    # order of the rows in stiffness.sym3_eigvalsh: (M2 x M3, M3 x M1, M1 x M2)
    pick2 = (n2 >= n3) & (n2 >= n1)
    pick3 = (~pick2) & (n3 >= n1)
    vx = c2x if pick2 else (c3x if pick3 else c1x)
    vy = c2y if pick2 else (c3y if pick3 else c1y)
    vz = c2z if pick2 else (c3z if pick3 else c1z)
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    degenerate = not (vn > 0.0)  # K = q I: any basis will do
    ivn = 1.0 / (1.0 if degenerate else vn)
    vx = 0.0 if degenerate else vx * ivn
    vy = 0.0 if degenerate else vy * ivn
    vz = 1.0 if degenerate else vz * ivn
    # u1 = v x (the axis least aligned with v), u2 = v x u1
    ux_, uy_, uz_ = abs(vx), abs(vy), abs(vz)
    ex = (ux_ <= uy_) & (ux_ <= uz_)
    ey = (~ex) & (uy_ <= uz_)
    ez = ~(ex | ey)
    u1x = (vy * (1.0 if ez else 0.0) - vz * (1.0 if ey else 0.0))
    u1y = (vz * (1.0 if ex else 0.0) - vx * (1.0 if ez else 0.0))
    u1z = (vx * (1.0 if ey else 0.0) - vy * (1.0 if ex else 0.0))
    iu = 1.0 / math.sqrt(u1x * u1x + u1y * u1y + u1z * u1z)
    u1x, u1y, u1z = u1x * iu, u1y * iu, u1z * iu
    u2x, u2y, u2z = vy * u1z - vz * u1y, vz * u1x - vx * u1z, vx * u1y - vy * u1x
    k1x = a11 * u1x + a12 * u1y + a13 * u1z
    k1y = a12 * u1x + a22 * u1y + a23 * u1z
    k1z = a13 * u1x + a23 * u1y + a33 * u1z
    k2x = a11 * u2x + a12 * u2y + a13 * u2z
    k2y = a12 * u2x + a22 * u2y + a23 * u2z
    k2z = a13 * u2x + a23 * u2y + a33 * u2z
    c11 = u1x * k1x + u1y * k1y + u1z * k1z
    c22 = u2x * k2x + u2y * k2y + u2z * k2z
    c12 = u1x * k2x + u1y * k2y + u1z * k2z
    mean = 0.5 * (c11 + c22)
    hd = 0.5 * (c11 - c22)
    rad = math.sqrt(hd * hd + c12 * c12)
    hi2 = mean + rad
    lo2 = mean - rad
    lmax = lone if top else hi2
    lmid = hi2 if top else lo2
    lmin = lo2 if top else lone
    detK = (det * det) * (w0 * w1 * w2)  # det K = k^3 det(Jp)^2 / prod J_theta,ii^2
    mm = lmid * lmax
    lmin = min(detK / mm, lmid) if mm > 0.0 else lmin
    return 1.0 / lmin, lmin / lmax


@inline
def fk_meet(ca, sa, cb, sb, cc, sc, a, b, R, r):
    """Forward kinematics (eqs. 2.19-2.22) from cos and sin of the three actuated angles:
    the three-sphere construction of kinematics.fk.  Returns (ok, mx, my, mz, ex, ey, ez):
    the two intersections are m + e and m - e, m + e the one with the larger z (as
    kinematics.fk); ok is False where the spheres do not meet or their centres are
    collinear."""
    off = R - r
    ra = off + a * ca
    rb = off + a * cb
    rc = off + a * cc
    s0x, s0z = ra, a * sa
    s1x, s1y, s1z = rb * -0.5, rb * _S3, a * sb
    s2x, s2y, s2z = rc * -0.5, rc * -_S3, a * sc
    n2x, n2y, n2z = s1x - s0x, s1y, s1z - s0z
    n3x, n3y, n3z = s2x - s0x, s2y, s2z - s0z
    dx = n2y * n3z - n2z * n3y
    dy = n2z * n3x - n2x * n3z
    dz = n2x * n3y - n2y * n3x
    dd = dx * dx + dy * dy + dz * dz
    h2n = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z)
    h3n = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z)
    idd = 1.0 / dd
    qx = (h2n * (n3y * dz - n3z * dy) + h3n * (dy * n2z - dz * n2y)) * idd
    qy = (h2n * (n3z * dx - n3x * dz) + h3n * (dz * n2x - dx * n2z)) * idd
    qz = (h2n * (n3x * dy - n3y * dx) + h3n * (dx * n2y - dy * n2x)) * idd
    h2 = (b * b - (qx * qx + qy * qy + qz * qz)) * idd
    ok = (dd > _COLL * a ** 4) & (h2 >= 0.0)
    step = math.sqrt(max(h2, 0.0))
    step = step if dz >= 0.0 else -step  # + step: the larger-z intersection, as kinematics.fk
    return ok, s0x + qx, qy, s0z + qz, step * dx, step * dy, step * dz


@inline
def corner(ca, sa, cb, sb, cc, sc, x, y, z, a, b, R, r):
    """Forward kinematics (:func:`fk_meet`) of one corner of the input box, keeping of the
    two intersections the one nearer to P_0 = (x, y, z) (the assembly mode of the nominal
    pose, as accuracy.geometric_error does).  Returns (ok, dx, dy, dz) = P - P_0."""
    ok, bx, by, bz, ex, ey, ez = fk_meet(ca, sa, cb, sb, cc, sc, a, b, R, r)
    ux, uy, uz = (bx + ex) - x, (by + ey) - y, (bz + ez) - z
    vx, vy, vz = (bx - ex) - x, (by - ey) - y, (bz - ez) - z
    near = (vx * vx + vy * vy + vz * vz) < (ux * ux + uy * uy + uz * uz)
    return ok, (vx if near else ux), (vy if near else uy), (vz if near else uz)


@jit
def stiffness_chunk(X, Y, Z, n, a, b, R, r, k, KAP, ETA, S, M):
    """kappa_s and eta_s at the n points (X, Y, Z), with their status S and measure M."""
    for c in range(n):
        pose_ = pose(X[c], Y[c], Z[c], a, b, R, r)
        kap, eta = stiff(pose_[7], pose_[8], pose_[9], pose_[10], pose_[11], pose_[12],
                         pose_[13], pose_[14], pose_[15], pose_[16], pose_[17], pose_[18],
                         pose_[19], k)
        KAP[c] = kap
        ETA[c] = eta
        S[c] = pose_[0]
        M[c] = pose_[20]


@jit
def errors_chunk(X, Y, Z, n, a, b, R, r, ce, se, EX, EY, EZ, EO, S, M):
    """Algorithm 1 at n points: the largest |dx|, |dy|, |dz| and |P - P_0| over the 8
    corners theta_0 +/- eps (corner angles by angle addition with ce = cos eps, se = sin eps),
    with the status S (NO_ASSEMBLY for a regular point whose corners cannot all close) and
    measure M of each point."""
    for i in range(n):
        x, y, z = X[i], Y[i], Z[i]
        pose_ = pose(x, y, z, a, b, R, r)
        c0, s0, c1, s1, c2, s2 = pose_[1], pose_[2], pose_[3], pose_[4], pose_[5], pose_[6]
        p0c, p0s, m0c, m0s = c0 * ce - s0 * se, s0 * ce + c0 * se, c0 * ce + s0 * se, s0 * ce - c0 * se
        p1c, p1s, m1c, m1s = c1 * ce - s1 * se, s1 * ce + c1 * se, c1 * ce + s1 * se, s1 * ce - c1 * se
        p2c, p2s, m2c, m2s = c2 * ce - s2 * se, s2 * ce + c2 * se, c2 * ce + s2 * se, s2 * ce - c2 * se
        k1, x1, y1, z1 = corner(p0c, p0s, p1c, p1s, p2c, p2s, x, y, z, a, b, R, r)
        k2, x2, y2, z2 = corner(p0c, p0s, p1c, p1s, m2c, m2s, x, y, z, a, b, R, r)
        k3, x3, y3, z3 = corner(p0c, p0s, m1c, m1s, p2c, p2s, x, y, z, a, b, R, r)
        k4, x4, y4, z4 = corner(p0c, p0s, m1c, m1s, m2c, m2s, x, y, z, a, b, R, r)
        k5, x5, y5, z5 = corner(m0c, m0s, p1c, p1s, p2c, p2s, x, y, z, a, b, R, r)
        k6, x6, y6, z6 = corner(m0c, m0s, p1c, p1s, m2c, m2s, x, y, z, a, b, R, r)
        k7, x7, y7, z7 = corner(m0c, m0s, m1c, m1s, p2c, p2s, x, y, z, a, b, R, r)
        k8, x8, y8, z8 = corner(m0c, m0s, m1c, m1s, m2c, m2s, x, y, z, a, b, R, r)
        EX[i] = max(abs(x1), abs(x2), abs(x3), abs(x4), abs(x5), abs(x6), abs(x7), abs(x8))
        EY[i] = max(abs(y1), abs(y2), abs(y3), abs(y4), abs(y5), abs(y6), abs(y7), abs(y8))
        EZ[i] = max(abs(z1), abs(z2), abs(z3), abs(z4), abs(z5), abs(z6), abs(z7), abs(z8))
        EO[i] = math.sqrt(max(x1 * x1 + y1 * y1 + z1 * z1, x2 * x2 + y2 * y2 + z2 * z2,
                              x3 * x3 + y3 * y3 + z3 * z3, x4 * x4 + y4 * y4 + z4 * z4,
                              x5 * x5 + y5 * y5 + z5 * z5, x6 * x6 + y6 * y6 + z6 * z6,
                              x7 * x7 + y7 * y7 + z7 * z7, x8 * x8 + y8 * y8 + z8 * z8))
        assembled = k1 & k2 & k3 & k4 & k5 & k6 & k7 & k8
        code = pose_[0]
        S[i] = code if (code != 0.0 or assembled) else _NA
        M[i] = pose_[20]


@inline
def eval_chunk(kind, X, Y, Z, n, a, b, R, r, p0, p1, V0, V1, V2, V3, S, M):
    """Evaluate ``kind`` (STIFFNESS: V0, V1 = kappa_s, eta_s, parameter p0 = k; ERRORS:
    V0..V3 = dx, dy, dz, overall, parameters p0, p1 = cos eps, sin eps) at n points.

    The drivers dispatch on this integer rather than take the chunk loop as an argument:
    one compiled driver serves every kind and is loaded from numba's cache by a new
    process (see :mod:`.jit`)."""
    if kind == STIFFNESS:
        stiffness_chunk(X, Y, Z, n, a, b, R, r, p0, V0, V1, S, M)
    else:
        errors_chunk(X, Y, Z, n, a, b, R, r, p0, p1, V0, V1, V2, V3, S, M)
