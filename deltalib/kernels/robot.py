"""Compiled kernels of the robot as built (:mod:`deltalib.robot`): per-point arithmetic on
a leg table, and parallel maps over points.

A robot enters as its leg table ``L`` (3 legs, :data:`NL` columns, :func:`deltalib.robot.
leg_table`): per leg, D = A - c (the base joint less the platform joint's offset, the only
way the two act on a pose), the arm's radial direction u, the actuator axis, the arm
plane's second direction w, then a, b, cos theta0 and sin theta0.  The compiled entry
points take it as that array and hand the per-point functions its 48 numbers as a flat
tuple (:func:`table`: leg i's column k is ``L[16 i + k]``), held in registers.  With that
table

* :func:`leg_ik` is the closed-form inverse kinematics of one leg (the half-angle root of
  :func:`deltalib.kernels.point.leg_cs`, in the leg's own coordinates d.u, d.axis, d.w with
  d = P - D), giving cos and sin of the arm's true angle;
* :func:`pose` gives, as :func:`deltalib.kernels.point.pose` for a drawing, the status, the
  true angles' cos and sin, the unit rods n_i, J_theta,ii and det Jp at a point;
* :func:`meet` intersects the three spheres |P - S_i| = b_i (unequal radii) for the true
  angles' cos and sin, the two intersections as m +/- e.

The models' kernels for a robot as built take the same table:

* :func:`eval_chunk` evaluates, on a chunk of points, the stiffness indices
  (:func:`stiffness_chunk`: K from the robot's n_i and J_theta,ii, its eigenvalues in closed
  form by :func:`deltalib.kernels.point.stiff`), the geometric errors of Algorithm 1
  (:func:`errors_chunk`: forward kinematics at the eight corners of the true angles +/- eps,
  each in the assembly mode of the commanded point, :func:`corner`) or the torus functions
  of the reach test (:func:`reach_chunk`), for the map and reduction drivers of
  :mod:`.drivers`, which dispatch on the kinds ROBOT_STIFFNESS, ROBOT_ERRORS and
  ROBOT_REACH of :mod:`.status`;
* :func:`check_map` is the usable workspace's pose check (:mod:`.singular` for a drawing):
  the singularity measures, the working and assembly modes and the joint limits.

A robot as built has no mirror symmetry: the drivers evaluate every point of a grid.
The numpy functions of :mod:`deltalib.robot` and the models are the reference; the tests
hold the two together.  Imports only numpy, math and its siblings, as every kernel.
"""

import math

import numpy as np

from .jit import inline, jit, pjit, prange
from .point import leg_cs, stiff
from .status import (COLLINEAR, COLLINEAR_TOL, NO_ASSEMBLY, ROBOT_ERRORS, ROBOT_STIFFNESS,
                     SINGULAR_I, SINGULAR_II, SINGULAR_TOL, UNREACHABLE_1, UNREACHABLE_3)

__all__ = ["NL", "leg_ik", "pose", "meet", "ik_map", "fk_map", "pose_map", "corner",
           "stiffness_chunk", "errors_chunk", "reach_chunk", "eval_chunk", "check_map"]

#: Columns of a leg table: D (3), u (3), axis (3), w (3), a, b, cos theta0, sin theta0.
NL = 16
_TOL = float(SINGULAR_TOL)
_COLL = float(COLLINEAR_TOL)


@inline
def table(A):
    """The leg table A (3, 16) as a flat tuple of its 48 numbers, row by row: what the
    per-point functions take, so that the compiler keeps the robot in registers and
    vectorises the loops over points (read from an array inside them, the robot's numbers
    would be loaded again for every point, the outputs possibly aliasing them)."""
    return (A[0, 0], A[0, 1], A[0, 2], A[0, 3], A[0, 4], A[0, 5], A[0, 6], A[0, 7],
            A[0, 8], A[0, 9], A[0, 10], A[0, 11], A[0, 12], A[0, 13], A[0, 14], A[0, 15],
            A[1, 0], A[1, 1], A[1, 2], A[1, 3], A[1, 4], A[1, 5], A[1, 6], A[1, 7],
            A[1, 8], A[1, 9], A[1, 10], A[1, 11], A[1, 12], A[1, 13], A[1, 14], A[1, 15],
            A[2, 0], A[2, 1], A[2, 2], A[2, 3], A[2, 4], A[2, 5], A[2, 6], A[2, 7],
            A[2, 8], A[2, 9], A[2, 10], A[2, 11], A[2, 12], A[2, 13], A[2, 14], A[2, 15])


@inline
def leg_ik(L, i, x, y, z):
    """cos and sin of leg i's true arm angle at P = (x, y, z), whether it reaches, and the
    discriminant D (-h_i)."""
    dx, dy, dz = x - L[16 * i + 0], y - L[16 * i + 1], z - L[16 * i + 2]
    u = dx * L[16 * i + 3] + dy * L[16 * i + 4] + dz * L[16 * i + 5]
    v = dx * L[16 * i + 6] + dy * L[16 * i + 7] + dz * L[16 * i + 8]
    w = dx * L[16 * i + 9] + dy * L[16 * i + 10] + dz * L[16 * i + 11]
    return leg_cs(u, v, w, L[16 * i + 12], L[16 * i + 13])


@inline
def leg_n(L, i, x, y, z, c, s):
    """Unit rod n_i and J_theta,ii at P for the true angle's cos c and sin s."""
    a, ib = L[16 * i + 12], 1.0 / L[16 * i + 13]
    ax = c * L[16 * i + 3] + s * L[16 * i + 9]
    ay = c * L[16 * i + 4] + s * L[16 * i + 10]
    az = c * L[16 * i + 5] + s * L[16 * i + 11]
    nx = (x - L[16 * i + 0] - a * ax) * ib
    ny = (y - L[16 * i + 1] - a * ay) * ib
    nz = (z - L[16 * i + 2] - a * az) * ib
    tx = -s * L[16 * i + 3] + c * L[16 * i + 9]
    ty = -s * L[16 * i + 4] + c * L[16 * i + 10]
    tz = -s * L[16 * i + 5] + c * L[16 * i + 11]
    return nx, ny, nz, a * (nx * tx + ny * ty + nz * tz)


@inline
def pose(x, y, z, L):
    """Status, the true angles' cos and sin, n_1, n_2, n_3, J_theta, det Jp and the measure
    at P (the 21 values of :func:`deltalib.kernels.point.pose`, in its order), with the
    checks of :func:`deltalib.robot.pose_status`."""
    c0, s0, ok0, D0 = leg_ik(L, 0, x, y, z)
    c1, s1, ok1, D1 = leg_ik(L, 1, x, y, z)
    c2, s2, ok2, D2 = leg_ik(L, 2, x, y, z)
    ax, ay, az, d0 = leg_n(L, 0, x, y, z, c0, s0)
    bx, by, bz, d1 = leg_n(L, 1, x, y, z, c1, s1)
    cx, cy, cz, d2 = leg_n(L, 2, x, y, z, c2, s2)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    t1 = min(abs(d0) / L[12], abs(d1) / L[28], abs(d2) / L[44])
    regular1 = t1 > _TOL
    regular2 = abs(det) > _TOL
    code = 0.0 if regular2 else float(SINGULAR_II)
    measure = abs(det)
    code = code if regular1 else float(SINGULAR_I)
    measure = measure if regular1 else t1
    code = code if ok2 else float(UNREACHABLE_1 + 2)
    measure = measure if ok2 else -D2
    code = code if ok1 else float(UNREACHABLE_1 + 1)
    measure = measure if ok1 else -D1
    code = code if ok0 else float(UNREACHABLE_1)
    measure = measure if ok0 else -D0
    return (code, c0, s0, c1, s1, c2, s2, ax, ay, az, bx, by, bz, cx, cy, cz, d0, d1, d2, det,
            measure)


@inline
def meet(ca, sa, cb, sb, cc, sc, L):
    """The three spheres of the legs at true angles (cos, sin per leg): (code, m, e) with
    the intersections m + e and m - e, m + e the one with the larger z; code 0, NO_ASSEMBLY
    or COLLINEAR, as :func:`deltalib.robot.three_spheres`."""
    x0 = L[0] + L[12] * (ca * L[3] + sa * L[9])
    y0 = L[1] + L[12] * (ca * L[4] + sa * L[10])
    z0 = L[2] + L[12] * (ca * L[5] + sa * L[11])
    x1 = L[16] + L[28] * (cb * L[19] + sb * L[25])
    y1 = L[17] + L[28] * (cb * L[20] + sb * L[26])
    z1 = L[18] + L[28] * (cb * L[21] + sb * L[27])
    x2 = L[32] + L[44] * (cc * L[35] + sc * L[41])
    y2 = L[33] + L[44] * (cc * L[36] + sc * L[42])
    z2 = L[34] + L[44] * (cc * L[37] + sc * L[43])
    n2x, n2y, n2z = x1 - x0, y1 - y0, z1 - z0
    n3x, n3y, n3z = x2 - x0, y2 - y0, z2 - z0
    dx = n2y * n3z - n2z * n3y
    dy = n2z * n3x - n2x * n3z
    dz = n2x * n3y - n2y * n3x
    dd = dx * dx + dy * dy + dz * dz
    r1 = L[13] * L[13]
    c2 = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z + r1 - L[29] * L[29])
    c3 = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z + r1 - L[45] * L[45])
    idd = 1.0 / dd
    qx = (c2 * (n3y * dz - n3z * dy) + c3 * (dy * n2z - dz * n2y)) * idd
    qy = (c2 * (n3z * dx - n3x * dz) + c3 * (dz * n2x - dx * n2z)) * idd
    qz = (c2 * (n3x * dy - n3y * dx) + c3 * (dx * n2y - dy * n2x)) * idd
    h2 = (r1 - (qx * qx + qy * qy + qz * qz)) * idd
    scale = max(abs(x0), abs(y0), abs(z0), abs(x1), abs(y1), abs(z1), abs(x2), abs(y2), abs(z2))
    scale = scale ** 4 + 1e-300
    collinear = not dd > _COLL * scale
    code = float(COLLINEAR) if collinear else (0.0 if h2 >= 0.0 else float(NO_ASSEMBLY))
    step = math.sqrt(max(h2, 0.0))
    step = step if dz >= 0.0 else -step
    return code, x0 + qx, y0 + qy, z0 + qz, step * dx, step * dy, step * dz


@inline
def commanded(c, s, L, i):
    """cos and sin of the commanded angle theta_i = true angle - theta0_i."""
    c0, s0 = L[16 * i + 14], L[16 * i + 15]
    return c * c0 + s * s0, s * c0 - c * s0


@inline
def true_angle(ct, st, L, i):
    """cos and sin of the true angle theta_i + theta0_i from the commanded one's."""
    c0, s0 = L[16 * i + 14], L[16 * i + 15]
    return ct * c0 - st * s0, st * c0 + ct * s0


@pjit
def ik_map(P, A, TH, S, M):
    """Commanded angles TH (n, 3), status S (n,) and measure M (n,) at points P (n, 3):
    the status and measure of the reach test only (UNREACHABLE_i and -D_i, else OK)."""
    L = table(A)
    for p in prange(P.shape[0]):
        x, y, z = P[p, 0], P[p, 1], P[p, 2]
        code, meas = 0.0, 0.0
        for i in range(2, -1, -1):
            c, s, ok, D = leg_ik(L, i, x, y, z)
            cc, ss = commanded(c, s, L, i)
            TH[p, i] = math.atan2(ss, cc)
            if not ok:
                code, meas = float(UNREACHABLE_1 + i), -D
        S[p] = code
        M[p] = meas


@pjit
def fk_map(TH, A, P, S):
    """Points P (n, 3) for commanded angles TH (n, 3), platform below the base, with the
    status S (n,): 0, NO_ASSEMBLY or COLLINEAR (P is NaN there)."""
    L = table(A)
    for p in prange(TH.shape[0]):
        ca, sa = true_angle(math.cos(TH[p, 0]), math.sin(TH[p, 0]), L, 0)
        cb, sb = true_angle(math.cos(TH[p, 1]), math.sin(TH[p, 1]), L, 1)
        cc, sc = true_angle(math.cos(TH[p, 2]), math.sin(TH[p, 2]), L, 2)
        code, mx, my, mz, ex, ey, ez = meet(ca, sa, cb, sb, cc, sc, L)
        ok = code == 0.0
        P[p, 0] = mx + ex if ok else np.nan
        P[p, 1] = my + ey if ok else np.nan
        P[p, 2] = mz + ez if ok else np.nan
        S[p] = code


@pjit
def pose_map(P, A, N, DT, DET, S, M):
    """At points P (n, 3): the unit rods N (n, 3, 3), J_theta DT (n, 3), det Jp DET (n,),
    status S and measure M (n,), as :func:`deltalib.robot.pose_status` (evaluated at the
    point even where it is unreachable; callers mask by the status)."""
    L = table(A)
    for p in prange(P.shape[0]):
        r = pose(P[p, 0], P[p, 1], P[p, 2], L)
        for k in range(9):
            N[p, k // 3, k % 3] = r[7 + k]
        DT[p, 0] = r[16]
        DT[p, 1] = r[17]
        DT[p, 2] = r[18]
        DET[p] = r[19]
        S[p] = r[0]
        M[p] = r[20]


# ---------------------------------------------------------------------- the models' kinds
_NA = float(NO_ASSEMBLY)
_U1 = float(UNREACHABLE_1)
_U3 = float(UNREACHABLE_3)
#: FK(IK(P)) = P to this fraction of the largest a_i + b_i (as deltalib.usable.pose_check).
_SAME = 1e-7


@inline
def corner(ca, sa, cb, sb, cc, sc, x, y, z, L):
    """Forward kinematics (:func:`meet`) of one corner of the input box, true angles' cos
    and sin per leg, keeping of the two intersections the one nearer to P_0 = (x, y, z)
    (the assembly mode of the commanded pose).  Returns (ok, dx, dy, dz) = P - P_0."""
    code, mx, my, mz, ex, ey, ez = meet(ca, sa, cb, sb, cc, sc, L)
    ux, uy, uz = (mx + ex) - x, (my + ey) - y, (mz + ez) - z
    vx, vy, vz = (mx - ex) - x, (my - ey) - y, (mz - ez) - z
    near = (vx * vx + vy * vy + vz * vz) < (ux * ux + uy * uy + uz * uz)
    return code == 0.0, (vx if near else ux), (vy if near else uy), (vz if near else uz)


@jit
def stiffness_chunk(X, Y, Z, n, A, k, KAP, ETA, S, M):
    """kappa_s and eta_s of the robot at the n points (X, Y, Z), with their status S and
    measure M (as :func:`deltalib.kernels.point.stiffness_chunk` for a drawing)."""
    L = table(A)
    for c in range(n):
        r = pose(X[c], Y[c], Z[c], L)
        kap, eta = stiff(r[7], r[8], r[9], r[10], r[11], r[12], r[13], r[14], r[15], r[16],
                         r[17], r[18], r[19], k)
        KAP[c] = kap
        ETA[c] = eta
        S[c] = r[0]
        M[c] = r[20]


@jit
def errors_chunk(X, Y, Z, n, A, ce, se, EX, EY, EZ, EO, S, M):
    """Algorithm 1 for the robot at n points: the largest |dx|, |dy|, |dz| and |P - P_0| over
    the 8 corners of the input box (the true angles theta_0 + theta0_i +/- eps, by angle
    addition with ce = cos eps, se = sin eps), with the status S (NO_ASSEMBLY for a regular
    point whose corners cannot all close) and measure M of each point."""
    L = table(A)
    for i in range(n):
        x, y, z = X[i], Y[i], Z[i]
        r = pose(x, y, z, L)
        c0, s0, c1, s1, c2, s2 = r[1], r[2], r[3], r[4], r[5], r[6]
        p0c, p0s, m0c, m0s = c0 * ce - s0 * se, s0 * ce + c0 * se, c0 * ce + s0 * se, s0 * ce - c0 * se
        p1c, p1s, m1c, m1s = c1 * ce - s1 * se, s1 * ce + c1 * se, c1 * ce + s1 * se, s1 * ce - c1 * se
        p2c, p2s, m2c, m2s = c2 * ce - s2 * se, s2 * ce + c2 * se, c2 * ce + s2 * se, s2 * ce - c2 * se
        k1, x1, y1, z1 = corner(p0c, p0s, p1c, p1s, p2c, p2s, x, y, z, L)
        k2, x2, y2, z2 = corner(p0c, p0s, p1c, p1s, m2c, m2s, x, y, z, L)
        k3, x3, y3, z3 = corner(p0c, p0s, m1c, m1s, p2c, p2s, x, y, z, L)
        k4, x4, y4, z4 = corner(p0c, p0s, m1c, m1s, m2c, m2s, x, y, z, L)
        k5, x5, y5, z5 = corner(m0c, m0s, p1c, p1s, p2c, p2s, x, y, z, L)
        k6, x6, y6, z6 = corner(m0c, m0s, p1c, p1s, m2c, m2s, x, y, z, L)
        k7, x7, y7, z7 = corner(m0c, m0s, m1c, m1s, p2c, p2s, x, y, z, L)
        k8, x8, y8, z8 = corner(m0c, m0s, m1c, m1s, m2c, m2s, x, y, z, L)
        EX[i] = max(abs(x1), abs(x2), abs(x3), abs(x4), abs(x5), abs(x6), abs(x7), abs(x8))
        EY[i] = max(abs(y1), abs(y2), abs(y3), abs(y4), abs(y5), abs(y6), abs(y7), abs(y8))
        EZ[i] = max(abs(z1), abs(z2), abs(z3), abs(z4), abs(z5), abs(z6), abs(z7), abs(z8))
        EO[i] = math.sqrt(max(x1 * x1 + y1 * y1 + z1 * z1, x2 * x2 + y2 * y2 + z2 * z2,
                              x3 * x3 + y3 * y3 + z3 * z3, x4 * x4 + y4 * y4 + z4 * z4,
                              x5 * x5 + y5 * y5 + z5 * z5, x6 * x6 + y6 * y6 + z6 * z6,
                              x7 * x7 + y7 * y7 + z7 * z7, x8 * x8 + y8 * y8 + z8 * z8))
        assembled = k1 & k2 & k3 & k4 & k5 & k6 & k7 & k8
        code = r[0]
        S[i] = code if (code != 0.0 or assembled) else _NA
        M[i] = r[20]


@jit
def reach_chunk(X, Y, Z, n, A, H0, H1, H2, S, M):
    """The torus functions h_i = -D_i of the three legs at n points (the reach test), with
    the status S (UNREACHABLE_i for the first leg that cannot reach, else OK) and measure M
    (that leg's h_i)."""
    L = table(A)
    for c in range(n):
        x, y, z = X[c], Y[c], Z[c]
        _, _, ok0, D0 = leg_ik(L, 0, x, y, z)
        _, _, ok1, D1 = leg_ik(L, 1, x, y, z)
        _, _, ok2, D2 = leg_ik(L, 2, x, y, z)
        H0[c], H1[c], H2[c] = -D0, -D1, -D2
        code, meas = 0.0, 0.0
        code, meas = (code, meas) if ok2 else (_U1 + 2.0, -D2)
        code, meas = (code, meas) if ok1 else (_U1 + 1.0, -D1)
        code, meas = (code, meas) if ok0 else (_U1, -D0)
        S[c] = code
        M[c] = meas


@inline
def eval_chunk(kind, X, Y, Z, n, L, p0, p1, V0, V1, V2, V3, S, M):
    """Evaluate a robot's ``kind`` at n points: ROBOT_STIFFNESS (V0, V1 = kappa_s, eta_s;
    p0 = k), ROBOT_ERRORS (V0..V3 = dx, dy, dz, overall; p0, p1 = cos eps, sin eps) or
    ROBOT_REACH (V0..V2 = h_1, h_2, h_3).  Dispatched on the integer, as the drawing's
    :func:`deltalib.kernels.point.eval_chunk`."""
    if kind == ROBOT_STIFFNESS:
        stiffness_chunk(X, Y, Z, n, L, p0, V0, V1, S, M)
    elif kind == ROBOT_ERRORS:
        errors_chunk(X, Y, Z, n, L, p0, p1, V0, V1, V2, V3, S, M)
    else:
        reach_chunk(X, Y, Z, n, L, V0, V1, V2, S, M)


@inline
def _sign(v):
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@inline
def _acos_deg(c):
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


@inline
def _cone(L, i, nx, ny, nz, n0, d):
    """Leg i's ball-joint angle, degrees: the larger of the angles between the rod n and the
    platform socket's axis n0_i and the elbow socket's, n0_i turned with the arm about the
    actuator axis by d (radians), as :func:`deltalib.usable.passive_angles`."""
    ang_c = _acos_deg(nx * n0[i, 0] + ny * n0[i, 1] + nz * n0[i, 2])
    e0 = n0[i, 0] * L[16 * i + 3] + n0[i, 1] * L[16 * i + 4] + n0[i, 2] * L[16 * i + 5]
    f0 = n0[i, 0] * L[16 * i + 6] + n0[i, 1] * L[16 * i + 7] + n0[i, 2] * L[16 * i + 8]
    z0 = n0[i, 0] * L[16 * i + 9] + n0[i, 1] * L[16 * i + 10] + n0[i, 2] * L[16 * i + 11]
    cd, sd = math.cos(d), math.sin(d)
    ue = e0 * cd - z0 * sd
    uz = e0 * sd + z0 * cd
    ax = ue * L[16 * i + 3] + f0 * L[16 * i + 6] + uz * L[16 * i + 9]
    ay = ue * L[16 * i + 4] + f0 * L[16 * i + 7] + uz * L[16 * i + 10]
    az = ue * L[16 * i + 5] + f0 * L[16 * i + 8] + uz * L[16 * i + 11]
    return max(ang_c, _acos_deg(nx * ax + ny * ay + nz * az))


@pjit
def check_map(P, A, sdth, sdet, n0, th0, lo, hi, cone, use_range, use_cone):
    """The usable workspace's pose check of every point of P (n, 3) for the robot: the
    arguments and results of :func:`deltalib.kernels.singular.pose_map` (``th0`` and the
    range [lo, hi] in commanded angles), with the leg table ``A`` for the drawing."""
    L = table(A)
    n = P.shape[0]
    status = np.zeros(n, dtype=np.int8)
    measure = np.zeros(n)
    type1 = np.full(n, np.nan)
    type2 = np.full(n, np.nan)
    working = np.zeros(n, dtype=np.bool_)
    assembly = np.zeros(n, dtype=np.bool_)
    joints = np.zeros(n, dtype=np.bool_)
    tol = _SAME * max(L[12] + L[13], L[28] + L[29], L[44] + L[45])
    for p in prange(n):
        x, y, z = P[p, 0], P[p, 1], P[p, 2]
        (code, c0, s0, c1, s1, c2, s2, ax, ay, az, bx, by, bz, cx, cy, cz, d0, d1, d2, det,
         meas) = pose(x, y, z, L)
        if _U1 <= code <= _U3:  # unreachable (a singular pose is reachable: measured below)
            status[p] = np.int8(code)
            measure[p] = meas
            continue
        type1[p] = min(abs(d0) / L[12], abs(d1) / L[28], abs(d2) / L[44])
        type2[p] = abs(det)
        working[p] = (_sign(d0) == sdth[0]) and (_sign(d1) == sdth[1]) and (_sign(d2) == sdth[2])
        back, mx, my, mz, ex, ey, ez = meet(c0, s0, c1, s1, c2, s2, L)
        dist = math.sqrt((mx + ex - x) ** 2 + (my + ey - y) ** 2 + (mz + ez - z) ** 2)
        assembly[p] = (_sign(det) == sdet) and back == 0.0 and dist <= tol
        k0, q0 = commanded(c0, s0, L, 0)
        k1, q1 = commanded(c1, s1, L, 1)
        k2, q2 = commanded(c2, s2, L, 2)
        t0, t1, t2 = math.atan2(q0, k0), math.atan2(q1, k1), math.atan2(q2, k2)
        good = True
        if use_range:
            good = (lo <= t0 <= hi) and (lo <= t1 <= hi) and (lo <= t2 <= hi)
        if use_cone and good:
            worst = max(_cone(L, 0, ax, ay, az, n0, t0 - th0[0]),
                        _cone(L, 1, bx, by, bz, n0, t1 - th0[1]),
                        _cone(L, 2, cx, cy, cz, n0, t2 - th0[2]))
            good = worst <= cone
        joints[p] = good
    return status, measure, type1, type2, working, assembly, joints
