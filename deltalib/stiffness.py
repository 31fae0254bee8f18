"""Jacobian (lumped) stiffness model of the Delta (thesis section 3.2).

With actuators as linear springs of stiffness k, the Cartesian stiffness matrix is
K = k (J J^T)^-1 (eq. 3.6 written with our J, v = J theta_dot; the thesis's J^T J uses the
inverse Jacobian).  Since J = Jp^-1 J_theta,

    K = k Jp^T J_theta^-2 Jp = k sum_i n_i n_i^T / (J_theta,ii)^2,

a sum of three rank-one terms in the distal-link directions n_i: no inversion is needed.
Its eigenvalues sigma_1 <= sigma_2 <= sigma_3 give the stiffness index
kappa_s = 1 / sigma_min (eq. 3.8) and the condition index eta_s = sigma_min / sigma_max
(eq. 3.10); over a set of points, kappa_s^W = max kappa_s (eq. 3.9) and
eta_s^W = min eta_s (eq. 3.11).

The numpy functions here are the reference path; :func:`stiffness_indices`,
:func:`workspace_indices` and :func:`grid_indices` validate their inputs and then run either
it or the compiled kernels (:mod:`deltalib.kernels`), as :mod:`deltalib.backend` selects.

Units: with lengths in L and angles in radians, K has units k / L^2 (k per rad^2 times
rad^2 per L^2), so kappa_s scales with L^2: the same robot in mm has a stiffness index 100
times the one in cm.  eta_s is scale-free.  With k in N m/rad and lengths in L = lambda m,
K in N/mm is k (J J^T)^-1 / (1000 lambda^2) (10 k (J J^T)^-1 for cm); kappa_s is then a
compliance, the largest deflection per unit force.  At a type I pose (a leg stretched or
folded, or a distal link parallel to its motor axis) the stiffness along that distal link
grows without bound and kappa_s = sigma_max(J)^2 / k stays finite; at a type II pose K is
singular and kappa_s grows without bound.  The model
is static (a constant load against the actuators' springs).

Every function takes a drawing (:class:`~deltalib.geometry.Geometry`) or a robot
(:class:`~deltalib.robot.Robot`): a nominal robot is computed as its drawing, a built one
by the robot model (its own n_i and J_theta,ii, :mod:`deltalib.robot`; the kernels of
:mod:`deltalib.kernels.robot` on the compiled path), in its unit, unscaled.

The arithmetic runs with k = 1 in the scaled units of :mod:`deltalib.geometry`; the results
are brought back to the caller's units (kappa_s times 2**(2 unit_exp) / k, K and its
eigenvalues times k / 2**(2 unit_exp)), and a value that double precision cannot represent
(k = 1e300 with lengths in metres, say) is refused with a
:class:`~deltalib.errors.RangeError` naming it and the limit, never returned as inf or 0.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import backend as _backend
from . import budget as _budget
from . import interrupt
from . import robot as _robot
from .errors import DeltaError, FirstBad, InputError, RangeError, raise_first
from .geometry import Geometry, as_points, check_far, from_unit, to_unit
from .kernels.status import ROBOT_STIFFNESS, STIFFNESS
from .kinematics import _check_mode, _checked, _pose_status, raise_reduction
from .workspace import grid_slabs

__all__ = [
    "stiffness_matrix",
    "stiffness_eigenvalues",
    "stiffness_indices",
    "workspace_indices",
    "grid_indices",
    "ellipsoid",
    "Ellipsoid",
    "sym3_eigvalsh",
    "pruning",
]

#: Whether :func:`grid_indices` prunes by default (``prune=None``): both paths then evaluate
#: only the blocks of the grid that can hold kappa_W or eta_W (:mod:`deltalib.kernels.pruning`
#: and its numpy twin), with the full pass's answer to the bit.  Set it with :func:`pruning`.
PRUNE = True


class pruning:
    """``with stiffness.pruning(False): ...`` runs :func:`grid_indices` (and so Level 1's
    kappa_W and eta_W) without pruning inside the block, for comparison (the benchmark);
    the previous setting is restored on exit."""

    def __init__(self, on: bool) -> None:
        self.on = bool(on)

    def __enter__(self):
        global PRUNE
        self.saved, PRUNE = PRUNE, self.on
        return self

    def __exit__(self, *exc) -> None:
        global PRUNE
        PRUNE = self.saved


def _check_k(k: float) -> float:
    try:
        k = float(k)
    except (TypeError, ValueError):
        raise DeltaError(f"actuator stiffness k={k!r} is not a number") from None
    if not np.isfinite(k) or k <= 0.0:
        raise DeltaError(f"actuator stiffness k={k!r} must be positive and finite")
    if k < np.finfo(float).tiny:
        raise RangeError(f"actuator stiffness k={k!r} is below the smallest normal double "
                         f"({np.finfo(float).tiny:.3g}): state it in another unit")
    return k


def _kappa_back(kappa, e: int, k: float, what: str = "stiffness index kappa_s", flat=False):
    """kappa_s computed at k = 1 in scaled units -> the caller's units (length^2 / k)."""
    return from_unit(kappa, 2 * e, divide=k, what=what, unit=" length^2/k", strict=True, flat=flat)


def _sigma_back(sig, e: int, k: float, what: str, strict: bool):
    """K or its eigenvalues computed at k = 1 in scaled units -> k / length^2."""
    return from_unit(sig, -2 * e, divide=1.0 / k, what=what, unit=" k/length^2", strict=strict)


def _assemble(n, dtheta, k):
    w = k / (dtheta * dtheta)  # (..., 3)
    return np.einsum("...i,...ij,...ik->...jk", w, n, n)


def stiffness_matrix(geometry: Geometry, points, *, k: float = 1.0, invalid: str = "raise"):
    """K = k (J J^T)^-1 at points, shape (..., 3, 3), units k / length^2.

    ``invalid`` as in :func:`deltalib.kinematics.jacobian`: ``"raise"`` (unreachable or
    singular poses raise) or ``"nan"`` (return ``(K, valid)``).
    """
    k = _check_k(k)
    _, e, n, dtheta, _, valid = _checked(geometry, points, invalid)
    K = _sigma_back(_assemble(n, dtheta, 1.0), e, k, "stiffness matrix entry", False)
    if invalid == "raise":
        return K
    return np.where(valid[..., None, None], K, np.nan), valid


def sym3_eigvalsh(A, det=None):
    """Eigenvalues, ascending, of a stack of symmetric 3x3 matrices, in closed form.

    1. The trigonometric solution of the characteristic cubic (Smith 1961) gives the
       eigenvalue farthest from the mean, the "lone" one (the largest when the two others
       are closer to each other, else the smallest); where the cosine is flat there, it is
       accurate even when the other two coincide.
    2. Its eigenvector, the longest cross product of two rows of A - lambda I, is well
       separated, so the other two are the eigenvalues of the 2x2 matrix A restricted to
       the orthogonal plane (Rayleigh-Ritz deflation), by the quadratic formula.
    3. With the determinant passed in (when known more accurately than from A, as for the
       stiffness matrix) the smallest is det / (sigma_mid sigma_max), so that it keeps its
       relative accuracy however small it is.

    Accurate to rounding of ||A|| for every eigenvalue, including repeated and clustered
    ones (a plain deflation by the trace and determinant loses half the digits when the
    two smaller eigenvalues are close).  Shape (..., 3, 3) -> (..., 3).
    """
    A = np.asarray(A, float)
    a11, a22, a33 = A[..., 0, 0], A[..., 1, 1], A[..., 2, 2]
    a12, a13, a23 = A[..., 0, 1], A[..., 0, 2], A[..., 1, 2]
    q = (a11 + a22 + a33) / 3.0
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    b11, b22, b33 = a11 - q, a22 - q, a33 - q
    p = np.sqrt((b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1) / 6.0)
    detB = (b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13)
            + a13 * (a12 * a23 - b22 * a13))
    with np.errstate(divide="ignore", invalid="ignore"):
        rr = np.where(p > 0.0, detB / (2.0 * p**3), 0.0)
    phi = np.arccos(np.clip(rr, -1.0, 1.0)) / 3.0  # in [0, pi/3]
    top = phi <= np.pi / 6.0  # the lone eigenvalue is the largest
    lone = q + 2.0 * p * np.where(top, np.cos(phi), np.cos(phi + 2.0 * np.pi / 3.0))
    # eigenvector of the lone eigenvalue: longest cross product of rows of A - lone I
    M = A - lone[..., None, None] * np.eye(3)
    c = np.stack([np.cross(M[..., 1, :], M[..., 2, :]), np.cross(M[..., 2, :], M[..., 0, :]),
                  np.cross(M[..., 0, :], M[..., 1, :])], axis=-2)
    cn = np.einsum("...ij,...ij->...i", c, c)
    v = np.take_along_axis(c, np.argmax(cn, axis=-1)[..., None, None], axis=-2)[..., 0, :]
    vn = np.sqrt(np.einsum("...k,...k->...", v, v))
    degenerate = ~(vn > 0.0)  # A = q I (p = 0): any basis will do
    v = np.where(degenerate[..., None], [0.0, 0.0, 1.0], v / np.where(degenerate, 1.0, vn)[..., None])
    # orthonormal basis (u1, u2) of the plane orthogonal to v
    axis = np.eye(3)[np.argmin(np.abs(v), axis=-1)]
    u1 = np.cross(v, axis)
    u1 /= np.sqrt(np.einsum("...k,...k->...", u1, u1))[..., None]
    u2 = np.cross(v, u1)
    Au1 = np.einsum("...ij,...j->...i", A, u1)
    Au2 = np.einsum("...ij,...j->...i", A, u2)
    c11 = np.einsum("...k,...k->...", u1, Au1)
    c22 = np.einsum("...k,...k->...", u2, Au2)
    c12 = np.einsum("...k,...k->...", u1, Au2)
    mean = 0.5 * (c11 + c22)
    rad = np.hypot(0.5 * (c11 - c22), c12)
    hi2, lo2 = mean + rad, mean - rad
    lmax = np.where(top, lone, hi2)
    lmid = np.where(top, hi2, lo2)
    lmin = np.where(top, lo2, lone)
    if det is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            scaled = np.asarray(det, float) / (lmid * lmax)
        lmin = np.where(lmid * lmax > 0.0, np.minimum(scaled, lmid), lmin)
    lmid = np.clip(lmid, lmin, lmax)
    return np.stack([lmin, lmid, lmax], axis=-1)


def _eigen(n, dtheta, det_jp, k):
    K = _assemble(n, dtheta, k)
    detK = k**3 * det_jp**2 / np.prod(dtheta * dtheta, axis=-1)
    return sym3_eigvalsh(K, detK)


def stiffness_eigenvalues(geometry: Geometry, points, *, k: float = 1.0, invalid: str = "raise"):
    """Eigenvalues sigma_1 <= sigma_2 <= sigma_3 of K at points, shape (..., 3).

    They are the semi-axes of the stiffness ellipsoid taken as the image {K u : |u| = 1}
    of the unit sphere (Fig. 3-5); the ellipsoid of the quadratic form dP^T K dP = 1 has
    semi-axes 1/sqrt(sigma_i) instead.  Units k / length^2.  ``invalid="nan"`` returns ``(sigma, valid)``.
    """
    k = _check_k(k)
    _, e, n, dtheta, det, valid = _checked(geometry, points, invalid)
    sig = _eigen(n, dtheta, det, 1.0)
    sig = _sigma_back(np.where(valid[..., None], sig, np.nan), e, k, "stiffness eigenvalue", True)
    if invalid == "raise":
        return sig
    return np.where(valid[..., None], sig, np.nan), valid


def stiffness_indices(geometry: Geometry, points, *, k: float = 1.0, invalid: str = "raise",
                      backend: str = "auto"):
    """Stiffness index kappa_s = 1/sigma_min (eq. 3.8) and condition index eta_s =
    sigma_min/sigma_max (eq. 3.10) at points.

    Returns ``(kappa_s, eta_s)``, each shape (...,); kappa_s in length^2 / k, eta_s in
    (0, 1].  Smaller kappa_s means stiffer; eta_s = 1 is an isotropic pose.
    ``invalid="nan"`` returns ``(kappa_s, eta_s, valid)``.  ``backend``: ``"numpy"`` is
    the reference path below, ``"numba"`` the compiled kernels (:mod:`deltalib.backend`),
    ``"auto"`` numba when installed; same results, same errors.
    """
    _check_mode(invalid)
    k = _check_k(k)
    _budget.check_points("the stiffness map", points, 56 if _backend.select(backend) == "numba" else 800)
    robot = _robot.as_built(geometry)
    geometry = robot or _robot.drawing_of(geometry)
    if _backend.select(backend) == "numba":
        P = as_points(points)
        shape = P.shape[:-1]
        e = geometry.unit_exp
        if robot is not None:
            (kappa, eta), status, measure = _backend.kernels().map_robot(
                ROBOT_STIFFNESS, P.reshape(-1, 3), _robot.leg_table(robot), 1.0)
        else:
            (kappa, eta), status, measure = _backend.kernels().map_values(
                STIFFNESS, (np.ldexp(P, -e) if e else P).reshape(-1, 3), *_abrr(geometry.reduced()), 1.0)
        if status.any():  # a point too far for the arithmetic is always a bad one
            check_far(geometry, P)
        valid = (status == 0.0).reshape(shape)
        kappa, eta = kappa.reshape(shape), eta.reshape(shape)
        if invalid == "raise":
            raise_first(status, P, geometry=geometry, measure=measure, scale_exp=e)
    else:
        _, e, n, dtheta, det, valid = _checked(geometry, points, invalid)
        sig = _eigen(n, dtheta, det, 1.0)
        kappa = 1.0 / sig[..., 0]
        eta = sig[..., 0] / sig[..., 2]
    if invalid == "raise":
        return _kappa_back(kappa, e, k)[()], np.asarray(eta)[()]
    kappa = np.where(valid, kappa, np.nan)
    eta = np.where(valid, eta, np.nan)
    return _kappa_back(kappa, e, k)[()], eta[()], np.asarray(valid)[()]


def _abrr(geometry: Geometry):
    return geometry.a, geometry.b, geometry.R, geometry.r


def workspace_indices(geometry: Geometry, points, *, k: float = 1.0, backend: str = "auto"):
    """Workspace figures over a point set: ``(kappa_W, eta_W)`` = (max kappa_s, min eta_s)
    (eqs. 3.9, 3.11).  Every point must be reachable and regular (otherwise an error
    names the first that is not, by its flat index; the exception's ``index`` is its
    n-d index).  ``backend`` as in :func:`stiffness_indices`; the numba path reduces in the
    kernel and, for a grid (nx, ny, nz, 3) symmetric about y = 0, evaluates half of it
    (see :mod:`deltalib.kernels.grids`)."""
    k = _check_k(k)
    robot = _robot.as_built(geometry)
    geometry = robot or _robot.drawing_of(geometry)
    e = geometry.unit_exp
    if _backend.select(backend) == "numba":
        P = _point_set(points)
        Ps = np.ldexp(P, -e) if e else P
        # finiteness is checked inside the kernel (a non-finite point has its own status)
        if robot is not None:
            red = _backend.kernels().reduce_robot(ROBOT_STIFFNESS, P, _robot.leg_table(robot), 1.0)
        else:
            red = _backend.kernels().reduce_values(STIFFNESS, Ps, *_abrr(geometry.reduced()), 1.0)
        raise_reduction(geometry, P, red.status, measure=red.measure, where=red.where,
                        flat_message=True)
        kappa_w, eta_w = red.values[0], red.values[1]
    else:
        P = as_points(points, flat=True)
        _point_set(P)
        n, dtheta, det, status, measure = _pose(geometry, P)
        raise_first(status, P, geometry=geometry, measure=measure, flat_message=True, scale_exp=e)
        sig = _eigen(n, dtheta, det, 1.0)
        kappa_w, eta_w = (1.0 / sig[..., 0]).max(), (sig[..., 0] / sig[..., 2]).min()
    return float(_kappa_back(kappa_w, e, k, "stiffness index kappa_W")), float(eta_w)


def _pose(model, P):
    """(n, dtheta, det, status, measure) at the caller's points P (..., 3), in the units the
    model computes in: a drawing's :func:`deltalib.kinematics._pose_status` in its scaled
    units, or a built robot's :func:`deltalib.robot.pose_status` (the robot's unit)."""
    if isinstance(model, _robot.Robot):
        check_far(model, P, flat=True)
        return _robot.pose_status(model, P)[1:]
    return _pose_status(model.reduced(), to_unit(model, P, flat=True))


def _point_set(points) -> np.ndarray:
    """A non-empty point set (..., 3) as a C-contiguous float64 array (the shape checked,
    the values left to the callers), for the reductions over W."""
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        P = as_points(points)  # raises the InputError naming the argument
    if P.ndim == 0 or P.shape[-1] != 3:
        as_points(P)  # raises the InputError naming the shape
    P = np.ascontiguousarray(P)
    if P.size == 0:
        raise InputError(f"points must hold at least one point to reduce over; got shape {P.shape}")
    return P


def grid_indices(geometry: Geometry, xs, ys, zs, *, k: float = 1.0, backend: str = "auto",
                 invalid: str = "raise", prune: bool | None = None):
    """:func:`workspace_indices` over the regular grid xs x ys x zs (1-D axes, any
    lengths), without building the grid: ``(kappa_W, eta_W)``.

    The same numbers as ``workspace_indices`` on ``np.stack(np.meshgrid(xs, ys, zs,
    indexing="ij"), -1)``, and with ``invalid="raise"`` the same error naming the first
    bad (unreachable or singular) point.  ``invalid="nan"`` returns
    ``(kappa_W, eta_W, valid)`` instead, NaN figures and ``valid=False`` when some grid
    point is bad: Level 1 only needs to know that the objectives do not exist.  The
    compiled path generates the points from the axes chunk by chunk (Level 1 calls this
    for every design, on the 256,000-point grid of W_P).

    ``prune`` (default :data:`PRUNE`): on the compiled path, for a drawing, evaluate only
    the blocks of points whose rigorous bounds can still reach an extremum
    (:mod:`deltalib.kernels.pruning`): the same kappa_W and eta_W, to the last bit, and the
    same first bad point, from a fraction of the points; the numpy path prunes with the
    same bounds computed on arrays (:mod:`deltalib.kernels.boxes_np`).  A robot as built
    is reduced over every point."""
    _check_mode(invalid)
    try:
        axes = [np.asarray(v, dtype=float) for v in (xs, ys, zs)]
    except (TypeError, ValueError):
        raise InputError(f"grid axes must be 1-D arrays of numbers; got {xs!r:.40}, {ys!r:.40}, "
                         f"{zs!r:.40}") from None
    for name, v in zip("xyz", axes):
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
            raise InputError(f"grid axis {name} must be a non-empty 1-D array of finite values; "
                             f"got shape {v.shape}")
    k = _check_k(k)
    robot = _robot.as_built(geometry)
    geometry = robot or _robot.drawing_of(geometry)
    e = geometry.unit_exp
    for name, v in zip("xyz", axes):
        check_far(geometry, np.stack([v, v, v], axis=-1), f"grid axis {name}")
    if _backend.select(backend) == "numba":
        scaled = [np.ldexp(v, -e) for v in axes] if e else axes
        if robot is not None:
            red = _backend.kernels().reduce_robot_axes(ROBOT_STIFFNESS, *axes, _robot.leg_table(robot),
                                                       1.0, locate=invalid == "raise")
        else:
            pruned = PRUNE if prune is None else bool(prune)
            red = _backend.kernels("pruning" if pruned else "drivers").reduce_axes(
                STIFFNESS, *scaled, *_abrr(geometry.reduced()), 1.0, locate=invalid == "raise")
        if red.bad:
            if invalid == "nan":
                return np.nan, np.nan, False
            shape = tuple(v.size for v in axes)

            def point(flat):
                i, j, m = np.unravel_index(flat, shape)
                return [axes[0][i], axes[1][j], axes[2][m]]

            raise_first(red.status, point, geometry=geometry, measure=red.measure,
                        where=red.where, shape=shape, flat_message=True, scale_exp=e)
        res = float(_kappa_back(red.values[0], e, k, "stiffness index kappa_W")), float(red.values[1])
        return res if invalid == "raise" else (*res, True)
    # numpy: the grid in slabs of whole x-planes (workspace.grid_slabs), so that the
    # per-point arrays of the eigenvalues (about 850 bytes a point) stay one slab's size
    shape = tuple(v.size for v in axes)
    bad = FirstBad()
    kappa_max, eta_min = -math.inf, math.inf
    if robot is None and (PRUNE if prune is None else bool(prune)):
        kappa_max, eta_min = _pruned_numpy(geometry, axes, bad, invalid == "nan")
        if bad.seen and invalid == "nan":
            return np.nan, np.nan, False
    else:
        for start, pts in grid_slabs(axes):
            n, dtheta, det, status, measure = _pose(geometry, pts)
            if bad.note(status, measure, start):
                if invalid == "nan":
                    return np.nan, np.nan, False
                continue  # only the first bad point of each class is wanted now
            sig = _eigen(n, dtheta, det, 1.0)
            kappa_max = max(kappa_max, float((1.0 / sig[..., 0]).max()))
            eta_min = min(eta_min, float((sig[..., 0] / sig[..., 2]).min()))

    def point(flat):
        i, j, m = np.unravel_index(flat, shape)
        return [axes[0][i], axes[1][j], axes[2][m]]

    bad.raise_first(point, geometry=geometry, shape=shape, flat_message=True, scale_exp=e)
    res = float(_kappa_back(kappa_max, e, k, "stiffness index kappa_W")), float(eta_min)
    return res if invalid == "raise" else (*res, True)


#: Boxes the numpy path bounds in one call of :func:`deltalib.kernels.boxes_np.stiffness_boxes`
#: (about 20 MB of temporaries).
BOX_PIECE = 256


def _block_boxes(v, size):
    """(first index, end index, centre, half width) of the blocks of ``size`` consecutive
    entries of the axis v, each interval padded to hold its entries in exact arithmetic
    (as :func:`deltalib.kernels.pruning._span`)."""
    start = np.arange(0, v.size, size)
    end = np.minimum(start + size, v.size)
    lo, hi = np.minimum.reduceat(v, start), np.maximum.reduceat(v, start)
    u = 2.0 ** -52
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo) * (1.0 + 8.0 * u) + 8.0 * u * np.maximum(np.abs(lo), np.abs(hi)) + 1e-300
    return start, end, c, h


def _pruned_numpy(geometry: Geometry, axes, bad: FirstBad, stop_at_bad: bool):
    """The numpy path's twin of :mod:`deltalib.kernels.pruning` over the whole grid of
    ``axes`` (no mirror half, as the numpy path): (max kappa_s, min eta_s) in the scaled
    unit over the points not proved to lie below them, the first bad points noted in
    ``bad``.  The same blocks and bounds (:mod:`deltalib.kernels.boxes_np`, the numba
    bounds' arithmetic on arrays), the same sample and pruning rule; the leaves not proved
    good first, then the most promising eighth of the others, then the rest the extrema so
    far cannot prune (in slabs of workspace.SLAB_POINTS points, a safe point between two),
    their values those of the full pass point for point, so the extrema and the first bad
    points are the full pass's."""
    from .kernels import boxes_np
    from .kernels.status import PRUNE_LEAF, PRUNE_MARGIN
    from .workspace import SLAB_POINTS

    e = geometry.unit_exp
    g = geometry.reduced()
    scaled = [np.ldexp(v, -e) if e else v for v in axes]
    nx, ny, nz = (v.size for v in axes)
    m = PRUNE_MARGIN
    state = {"k": -math.inf, "e": math.inf, "n": 0}

    def boxes(size, blocks=None):
        """Bounds of the blocks of ``size`` (x, y, z) points, all of them or those of the
        index triples ``blocks`` (3, n), C order: (starts, ends, GOOD, KAPPA, ETA)."""
        parts = [_block_boxes(v, s) for v, s in zip(scaled, size)]
        if blocks is None:
            blocks = np.indices([p[0].size for p in parts]).reshape(3, -1)
        s0 = [parts[j][0][blocks[j]] for j in range(3)]
        s1 = [parts[j][1][blocks[j]] for j in range(3)]
        c = [parts[j][2][blocks[j]] for j in range(3)]
        h = [parts[j][3][blocks[j]] for j in range(3)]
        # in pieces of BOX_PIECE boxes: the generated code keeps about 10,000 temporaries
        # per box alive until it returns (80 kB a box)
        out = np.empty((3, c[0].size))
        for lo in range(0, c[0].size, BOX_PIECE):
            interrupt.check()  # a safe point between two pieces
            sl = slice(lo, lo + BOX_PIECE)
            out[:, sl] = boxes_np.stiffness_boxes(*(v[sl] for v in c), *(v[sl] for v in h),
                                                  g.a, g.b, g.R, g.r)
        return s0, s1, out[0], out[1], out[2]

    def flat_of(s0, s1, sel):
        """The flat indices of the points of the boxes ``sel`` (increasing)."""
        idx = []
        for b in np.flatnonzero(sel):
            i = np.arange(s0[0][b], s1[0][b])
            j = np.arange(s0[1][b], s1[1][b])
            k = np.arange(s0[2][b], s1[2][b])
            idx.append(((i[:, None, None] * ny + j[None, :, None]) * nz + k[None, None, :]).ravel())
        return np.sort(np.concatenate(idx)) if idx else np.empty(0, np.int64)

    def evaluate(flat):
        for lo in range(0, flat.size, SLAB_POINTS):
            interrupt.check()  # a safe point between two slabs
            f = flat[lo:lo + SLAB_POINTS]
            i, rest = np.divmod(f, ny * nz)
            j, k = np.divmod(rest, nz)
            P = np.stack([axes[0][i], axes[1][j], axes[2][k]], axis=-1)
            n, dtheta, det, status, measure = _pose(geometry, P)
            state["n"] += f.size
            if bad.note_at(status, measure, f):
                if stop_at_bad:
                    return
                continue
            if bad.seen:
                continue  # the answer is an error: only the first bad points are wanted
            sig = _eigen(n, dtheta, det, 1.0)
            state["k"] = max(state["k"], float((1.0 / sig[..., 0]).max()))
            state["e"] = min(state["e"], float((sig[..., 0] / sig[..., 2]).min()))

    def prunable(G, K, E):
        return (G == 2.0) & (K * (1.0 + m) < state["k"]) & (E * (1.0 - m) > state["e"])

    # parents: bounded; a sample (the grid's corners and each parent's middle point, its
    # good points only: a bad one lies in a leaf not proved good, evaluated whole), then
    # the two parents most likely to hold the extrema evaluated in full
    p0, p1, GP, KP, EP = boxes([2 * s for s in PRUNE_LEAF])
    mid = [(a + b - 1) // 2 for a, b in zip(p0, p1)]
    ends = [np.array([0, 0, 0, 0, v.size - 1, v.size - 1, v.size - 1, v.size - 1]) for v in axes]
    ends = [ends[0], ends[1][[0, 0, 4, 4, 0, 0, 4, 4]], ends[2][[0, 4, 0, 4, 0, 4, 0, 4]]]
    P = np.stack([axes[j][np.concatenate([mid[j], ends[j]])] for j in range(3)], axis=-1)
    n, dtheta, det, status, _ = _pose(geometry, P)
    ok = status == 0
    if ok.any():
        sig = _eigen(n[ok], dtheta[ok], det[ok], 1.0)
        state["k"] = float((1.0 / sig[..., 0]).max())
        state["e"] = float((sig[..., 0] / sig[..., 2]).min())
    good = GP > 0.0
    pk = int(np.argmax(np.where(good, KP, -np.inf))) if good.any() else 0
    pe = int(np.argmin(np.where(good, EP, np.inf))) if good.any() else 0
    first = np.zeros(GP.size, bool)
    first[[pk, pe]] = True
    done = flat_of(p0, p1, first)
    evaluate(done)
    if bad.seen and stop_at_bad:
        return state["k"], state["e"]
    # leaves of the parents not proved good: bounded, and those not proved good evaluated
    # (whatever the extrema: they often hold one); then the leaves of the parents that the
    # extrema so far cannot prune, bounded
    nl = [-(-v.size // s) for v, s in zip(axes, PRUNE_LEAF)]
    npar = [-(-v // 2) for v in nl]
    li = np.indices(nl).reshape(3, -1)
    parent = ((li[0] // 2) * npar[1] + li[1] // 2) * npar[2] + li[2] // 2
    unproven_parent = ~first & (GP == 0.0)
    la = li[:, unproven_parent[parent]]
    if la.shape[1]:
        a0, a1, GA, KA, EA = boxes(PRUNE_LEAF, la)
        evaluate(flat_of(a0, a1, GA == 0.0))
        if bad.seen and stop_at_bad:
            return state["k"], state["e"]
        leaves = [(a0, a1, GA, KA, EA, GA != 0.0)]
    else:
        leaves = []
    lb = li[:, (~first & (GP != 0.0) & ~prunable(GP, KP, EP))[parent]]
    if lb.shape[1]:
        b0, b1, GB, KB, EB = boxes(PRUNE_LEAF, lb)
        leaves.append((b0, b1, GB, KB, EB, np.ones(GB.size, bool)))
    # the remaining leaves not proved good, then the most promising eighth of the others,
    # then what the extrema so far cannot prune
    for l0, l1, GL, KL, EL, pending in leaves:
        evaluate(flat_of(l0, l1, pending & (GL == 0.0)))
    if bad.seen and stop_at_bad:
        return state["k"], state["e"]
    for l0, l1, GL, KL, EL, pending in leaves:
        with np.errstate(divide="ignore", invalid="ignore"):
            reach = np.maximum(KL / state["k"], state["e"] / np.where(EL > 0.0, EL, np.nan))
        rest = np.flatnonzero(pending & (GL != 0.0) & ~prunable(GL, KL, EL))
        top = rest[np.argsort(-np.nan_to_num(reach[rest], nan=np.inf), kind="stable")[:max(1, rest.size // 8)]]
        sel = np.zeros(GL.size, bool)
        sel[top] = True
        evaluate(flat_of(l0, l1, sel))
        pending &= ~sel
    for l0, l1, GL, KL, EL, pending in leaves:
        evaluate(flat_of(l0, l1, pending & (GL != 0.0) & ~prunable(GL, KL, EL)))
    return state["k"], state["e"]


class Ellipsoid(NamedTuple):
    """Stiffness ellipsoid at a pose, as the image of the unit sphere under K:
    ``semi_axes`` (3,) ascending (the eigenvalues of K)
    and ``directions`` (3, 3) with the unit principal directions as columns."""

    semi_axes: np.ndarray
    directions: np.ndarray


def ellipsoid(geometry: Geometry, point, *, k: float = 1.0) -> Ellipsoid:
    """Semi-axes and principal directions of the stiffness ellipsoid at one pose (Fig. 3-5),
    the ellipsoid being the image of the unit sphere under K (semi-axes sigma_i)."""
    P = as_points(point, "point")
    if P.shape != (3,):
        raise InputError(f"ellipsoid takes one point (x, y, z); got shape {P.shape}")
    k = _check_k(k)
    _, e, n, dtheta, _, _ = _checked(geometry, P, "raise", "point")
    w, V = np.linalg.eigh(_assemble(n, dtheta, 1.0))
    return Ellipsoid(_sigma_back(w, e, k, "stiffness ellipsoid semi-axis", True), V)
