"""Kinematic accuracy: the Jacobian and geometric error models (thesis chapter 4).

* Jacobian error model (section 4.1): the condition number of J in the 2-norm and in the
  Frobenius norm, and its inverse kappa^-1 in [0, 1] (1 = isotropic).
* Geometric error model (section 4.2, Algorithm 1): with every actuated angle uncertain
  by +/- eps about theta_0 = ik(P_0), forward kinematics at the eight corners of the input
  box theta_0 +/- eps gives the end-effector positions whose largest deviation from P_0,
  per axis and overall, is the maximum local positioning error.
* The first-order model beside it: dx_i ~= eps * sum_j |J_ij|, exact as eps -> 0.
* :func:`box_maximum` checks the corner assumption (Briot & Bonev): the true maximum over
  the whole input box, by dense sampling and local optimisation.

:func:`geometric_error` and :func:`workspace_errors` validate their inputs and then run
either the numpy reference path here or the compiled kernels (:mod:`deltalib.kernels`), as
:mod:`deltalib.backend` selects.

Every function takes a drawing (:class:`~deltalib.geometry.Geometry`) or a robot
(:class:`~deltalib.robot.Robot`): a nominal robot is computed as its drawing, a built one
by the robot model (:mod:`deltalib.robot`: its inverse kinematics, Jacobian factors and
forward kinematics in the assembly mode of the commanded point; the kernels of
:mod:`deltalib.kernels.robot` on the compiled path), in its unit, unscaled.

Lengths are in the geometry's unit; ``eps_rad`` in radians, between :data:`EPS_MIN_RAD`
and pi/2.  The models compute in the scaled units of :mod:`deltalib.geometry` and return
the errors in the caller's unit (an error too small or too large for double precision is
refused, :class:`~deltalib.errors.RangeError`).
"""

from __future__ import annotations

import math
from itertools import product
from typing import NamedTuple

import numpy as np
from scipy import optimize

from . import backend as _backend
from . import budget as _budget
from . import robot as _robot
from .errors import DeltaError, FirstBad, InputError, raise_first
from .geometry import Geometry, as_points, check_far, from_unit, to_unit
from .kernels.status import ERRORS, NO_ASSEMBLY, ROBOT_ERRORS
from .kinematics import (_check_mode, _checked, _elbows, _jacobian_from, _pose_status,
                         checked_factors, fk, ik, jacobian, raise_reduction)
from .stiffness import _eigen, _point_set
from .workspace import inside

__all__ = [
    "CORNERS",
    "ErrorBounds",
    "condition_number",
    "inverse_condition",
    "geometric_error",
    "first_order_error",
    "box_maximum",
    "workspace_errors",
    "boundary_distance",
    "plane_points",
    "ray_points",
    "mirror_residual",
    "EPS_MIN_RAD",
]

#: Smallest actuator error accepted, radians: Algorithm 1 takes differences of positions
#: (about eps times the robot's size) computed to rounding of the size, so below it fewer
#: than 7 significant digits would remain (:func:`first_order_error` is exact as eps -> 0).
EPS_MIN_RAD = 1e-9

#: Sign patterns of the eight corners E_1..E_8 of the input box (section 4.2).
CORNERS = np.array(list(product((1.0, -1.0), repeat=3)))


class ErrorBounds(NamedTuple):
    """Maximum positioning errors about P_0: per axis ``dx, dy, dz`` and ``overall``
    (largest distance |P - P_0|), each of shape (...,), in the length unit."""

    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    overall: np.ndarray


def _check_eps(eps_rad, minimum: float = EPS_MIN_RAD) -> np.ndarray:
    try:
        eps = np.asarray(eps_rad, float)
    except (TypeError, ValueError):
        raise DeltaError(f"actuator error eps_rad={eps_rad!r} is not a number (radians)") from None
    if not np.all(np.isfinite(eps)) or np.any(eps <= 0.0):
        raise DeltaError(f"actuator error eps_rad={eps_rad!r} must be positive and finite (radians)")
    if np.any(eps >= np.pi / 2):
        raise DeltaError(f"actuator error eps_rad={eps_rad!r} is not a small error: it must be below pi/2 rad")
    if np.any(eps < minimum):
        raise DeltaError(f"actuator error eps_rad={float(np.min(eps)):g} is below {minimum:g} rad: the "
                         "geometric model takes differences of positions, which keep fewer than 7 "
                         "digits below it (first_order_error is exact as eps -> 0)")
    return eps


def _errors_back(values, e: int, flat: bool = False) -> ErrorBounds:
    """The four errors computed in scaled units -> the caller's length unit."""
    return ErrorBounds(*(from_unit(v, e, what=f"error {name}", strict=True, flat=flat)[()]
                         for name, v in zip(ErrorBounds._fields, values)))


def condition_number(geometry: Geometry, points, *, norm: str = "2", invalid: str = "raise"):
    """Condition number kappa of J at points (eq. 4.3), shape (...,), in [1, inf).

    ``norm="2"``: sigma_max(J) / sigma_min(J).  ``norm="fro"``: (1/3) ||J||_F ||J^-1||_F,
    normalised by 1/3 so that, like the 2-norm one, it is 1 at an isotropic pose (without
    the factor its minimum is 3 for a 3x3 matrix, not 1 as section 4.1 states).
    Both are computed in closed form from Jp and J_theta (no SVD per point).
    ``invalid="nan"`` returns ``(kappa, valid)``.
    """
    if norm not in ("2", "fro"):
        raise DeltaError(f"norm={norm!r}: choose '2' or 'fro'")
    _, _, n, dtheta, det, valid = _checked(geometry, points, invalid)
    if norm == "2":
        sig = _eigen(n, dtheta, det, 1.0)  # eigenvalues of (J J^T)^-1 = 1 / sigma_J^2
        kappa = np.sqrt(sig[..., 2] / sig[..., 0])
    else:
        J = _jacobian_from(n, dtheta, det)
        jf = np.sqrt(np.einsum("...ij,...ij->...", J, J))
        jinvf = np.sqrt(np.sum(1.0 / (dtheta * dtheta), axis=-1))  # J^-1 = J_theta^-1 Jp, unit rows
        kappa = jf * jinvf / 3.0
    if invalid == "raise":
        return kappa
    return np.where(valid, kappa, np.nan), valid


def inverse_condition(geometry: Geometry, points, *, norm: str = "2", invalid: str = "raise"):
    """The condition index kappa^-1 in (0, 1] shown in Figs. 4-2 and 4-3 (1 = isotropic)."""
    out = condition_number(geometry, points, norm=norm, invalid=invalid)
    if invalid == "raise":
        return 1.0 / out
    return 1.0 / out[0], out[1]


def _bounds_from_positions(P0, Pc) -> ErrorBounds:
    d = Pc - P0[..., None, :]
    ad = np.abs(d)
    return ErrorBounds(ad[..., 0].max(-1), ad[..., 1].max(-1), ad[..., 2].max(-1),
                       np.sqrt(np.einsum("...k,...k->...", d, d)).max(-1))


def _fk_in_mode_of(geometry: Geometry, theta, P0, *, invalid: str = "nan"):
    """Forward kinematics in the assembly mode of the nominal pose P_0.

    :func:`deltalib.kinematics.fk` returns the larger-z intersection of the three spheres.
    The robot at P_0 moves continuously, so for the small input box of Algorithm 1 the
    physical pose is the intersection on P_0's side of the plane of the sphere centres,
    i.e. the one of the two (mirror images in that plane) nearer to P_0.  Where the
    centres' plane is nearly vertical the two rules differ, and the larger-z rule would
    measure the distance to the other assembly mode (tens of cm) instead of an error.
    ``P0`` broadcasts against ``theta`` (..., 3).  A built robot's is
    :func:`deltalib.robot.fk` with P_0 as the reference (the intersection on its side of the
    plane of the centres, the nearer one).
    """
    robot = _robot.as_built(geometry)
    if robot is not None:
        return _robot.fk(robot, theta, reference=P0, invalid=invalid, backend="numpy")
    geometry = _robot.drawing_of(geometry)
    Pc, ok = fk(geometry, theta, invalid="nan")
    if invalid == "raise" and not ok.all():
        fk(geometry, theta)  # raises the named AssemblyError
    S = _elbows(geometry, np.asarray(theta, float))
    d = np.cross(S[..., 1, :] - S[..., 0, :], S[..., 2, :] - S[..., 0, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = d / np.sqrt(np.einsum("...k,...k->...", d, d))[..., None]
    mirror = Pc - 2.0 * np.einsum("...k,...k->...", Pc - S[..., 0, :], d)[..., None] * d
    dist = lambda X: np.einsum("...k,...k->...", X - P0, X - P0)  # noqa: E731
    Pc = np.where((dist(mirror) < dist(Pc))[..., None], mirror, Pc)
    return (Pc, ok) if invalid == "nan" else Pc


def geometric_error(geometry: Geometry, points, eps_rad, *, invalid: str = "raise",
                    backend: str = "auto") -> ErrorBounds:
    """Maximum local positioning errors about P_0 by the geometric model (Algorithm 1).

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Nominal positions P_0.
    eps_rad : float
        Uncertainty +/- eps of every actuated angle, radians (0 < eps < pi/2).
    invalid : {"raise", "nan"}
        ``"raise"``: an unreachable P_0, a singular pose, or a corner at which the legs
        cannot assemble raises, naming the point.  ``"nan"``: return
        ``(ErrorBounds, valid)`` with NaN where there is no answer.

    Returns
    -------
    ErrorBounds
        dx, dy, dz (eq. 4.4 per axis) and overall (eq. 4.4), length unit.

    Notes
    -----
    Algorithm 1 takes the maximum over the eight corners only; that this is the maximum
    over the whole input box is Briot & Bonev's result under the condition that the input
    box contains no type I configuration (:func:`deltalib.usable.input_box_type1` checks
    it).  :func:`box_maximum` tests the result at a point.
    The corner poses keep P_0's assembly mode (of the two sphere intersections, the one
    nearer to P_0), not the larger-z rule of :func:`~deltalib.kinematics.fk`; the two differ
    where the plane of the sphere centres is near vertical.

    ``backend``: ``"numpy"`` is the reference path below, ``"numba"`` the compiled kernels
    (:mod:`deltalib.backend`), ``"auto"`` numba when installed; same results, same errors.
    """
    _check_mode(invalid)
    _budget.check_points("the error map", points, 92 if _backend.select(backend) == "numba" else 2650)
    eps = _check_eps(eps_rad)
    P0 = as_points(points)
    robot = _robot.as_built(geometry)
    geometry = robot or _robot.drawing_of(geometry)
    gs, e = (robot, 0) if robot is not None else (geometry.reduced(), geometry.unit_exp)
    shape = P0.shape[:-1]
    if _backend.select(backend) == "numba" and eps.ndim == 0:  # an eps per point: numpy
        ee = float(eps)
        if robot is not None:
            out, status, measure = _backend.kernels().map_robot(
                ROBOT_ERRORS, P0.reshape(-1, 3), _robot.leg_table(robot), math.cos(ee), math.sin(ee))
        else:
            out, status, measure = _backend.kernels().map_values(
                ERRORS, (np.ldexp(P0, -e) if e else P0).reshape(-1, 3), gs.a, gs.b, gs.R, gs.r,
                math.cos(ee), math.sin(ee))
        if status.any():  # a point too far for the arithmetic is always a bad one
            check_far(geometry, P0)
        res = [x.reshape(shape) for x in out]
        valid = (status == 0.0).reshape(shape)
    else:
        if eps.ndim and eps.shape != shape:
            try:
                np.broadcast_to(eps, shape)
            except ValueError:
                raise InputError(f"eps_rad of shape {eps.shape} does not match the points' shape "
                                 f"{shape}") from None
        P0u, Pc, status, measure = _corner_positions(gs, to_unit(geometry, P0), eps)
        valid = status == 0
        res = _bounds_from_positions(P0u, np.where(valid[..., None, None], Pc, np.nan))
    if invalid == "raise":
        raise_first(status, P0, geometry=geometry, measure=measure, eps=eps, scale_exp=e)
        return _errors_back(res, e)
    return _errors_back([np.where(valid, x, np.nan) for x in res], e), np.asarray(valid)[()]


def _corner_positions(geometry: Geometry, P0, eps):
    """Algorithm 1 on the numpy path at validated points P0 (..., 3): ``(P0u, Pc, status,
    measure)``, Pc (..., 8, 3) the corner positions about P0u, which is P0 with bad points
    replaced by the home pose; status and measure as kinematics._pose_status, and
    NO_ASSEMBLY for a regular point whose corners cannot all close.  ``geometry``: a
    reduced drawing (scaled units), or a built robot (its unit)."""
    if isinstance(geometry, _robot.Robot):
        return _robot_corner_positions(geometry, P0, eps)
    _, _, _, status, measure = _pose_status(geometry, P0)
    ok = status == 0
    P0u = P0 if ok.all() else np.where(ok[..., None], P0, geometry.home)
    theta0 = ik(geometry, P0u)
    theta = theta0[..., None, :] + np.asarray(eps)[..., None, None] * CORNERS  # (..., 8, 3)
    Pc, assembled = _fk_in_mode_of(geometry, theta, P0u[..., None, :])
    assembled = assembled.all(axis=-1)
    status = np.where(ok & ~assembled, NO_ASSEMBLY, status).astype(np.int8)
    return P0u, Pc, status, measure


def _robot_corner_positions(robot, P0, eps):
    """:func:`_corner_positions` of a built robot: the corners theta_0 +/- eps of the
    commanded angles theta_0 = ik(P_0), through the robot's forward kinematics in the
    assembly mode of P_0 (:func:`deltalib.robot.fk` with P_0 as the reference)."""
    theta0, _, _, _, status, measure = _robot.pose_status(robot, P0)
    ok = status == 0
    P0u = P0
    if not ok.all():
        P0u = np.where(ok[..., None], P0, robot.home)
        theta0 = np.where(ok[..., None], theta0, 0.0)  # the commanded angles of home
    theta = theta0[..., None, :] + np.asarray(eps)[..., None, None] * CORNERS  # (..., 8, 3)
    Pc, assembled = _robot.fk(robot, theta, reference=P0u[..., None, :], invalid="nan",
                              backend="numpy")
    assembled = assembled.all(axis=-1)
    status = np.where(ok & ~assembled, NO_ASSEMBLY, status).astype(np.int8)
    return P0u, Pc, status, measure


def first_order_error(geometry: Geometry, points, eps_rad) -> ErrorBounds:
    """First-order (Jacobian) errors: dx_i = eps sum_j |J_ij|, overall = eps max_s |J s|
    over the corner sign patterns s.  Exact in the limit eps -> 0; length unit."""
    eps = _check_eps(eps_rad)
    J = jacobian(geometry, points)
    per_axis = np.asarray(eps)[..., None] * np.abs(J).sum(axis=-1)
    moves = np.einsum("...ij,cj->...ci", J, CORNERS)
    overall = np.asarray(eps) * np.sqrt(np.einsum("...ci,...ci->...c", moves, moves)).max(-1)
    return ErrorBounds(per_axis[..., 0], per_axis[..., 1], per_axis[..., 2], overall)


def box_maximum(geometry: Geometry, point, eps_rad, *, n: int = 11) -> ErrorBounds:
    """True maxima of the errors over the whole input box theta_0 +/- eps, at one P_0.

    Samples the box on an n x n x n grid (corners included) and refines each of the four
    maxima with a bounded local optimisation from its best sample.  Compare with
    :func:`geometric_error` (corners only) to test the corner assumption.
    """
    eps = float(_check_eps(eps_rad))
    P0 = as_points(point, "point")
    if P0.shape != (3,):
        raise DeltaError(f"box_maximum takes one point (x, y, z); got shape {P0.shape}")
    geometry = _robot.as_built(geometry) or _robot.drawing_of(geometry)
    theta0 = ik(geometry, P0)
    checked_factors(geometry, P0)
    e = geometry.unit_exp
    if not isinstance(geometry, _robot.Robot):  # a built robot computes in its unit
        geometry, P0 = geometry.reduced(), to_unit(geometry, P0, "point")  # scaled units from here
    s = np.linspace(-1.0, 1.0, n)
    grid = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    Pg = _fk_in_mode_of(geometry, theta0 + eps * grid, P0, invalid="raise")
    dev = Pg - P0
    objectives = [lambda d, k=k: abs(d[k]) for k in range(3)] + [lambda d: float(np.sqrt(d @ d))]
    values = np.column_stack([np.abs(dev), np.linalg.norm(dev, axis=1)])

    def deviation(x):
        return _fk_in_mode_of(geometry, theta0 + eps * x, P0, invalid="raise") - P0

    best = []
    for k, f in enumerate(objectives):
        start = grid[np.argmax(values[:, k])]
        res = optimize.minimize(lambda x: -f(deviation(x)), start,
                                method="L-BFGS-B", bounds=[(-1, 1)] * 3)
        best.append(max(values[:, k].max(), -res.fun))
    return _errors_back([np.float64(b) for b in best], e)


def workspace_errors(geometry: Geometry, points, eps_rad, *, chunk: int = 65536,
                     backend: str = "auto") -> ErrorBounds:
    """Largest errors over a point set: the maxima of :func:`geometric_error` over
    ``points`` (any shape (..., 3)), as floats.  These are u(eps), v(eps), w(eps) of
    eq. 5.1 when ``points`` is a grid of the prescribed workspace W_P.  Every point must
    be reachable and regular, and every corner must assemble (otherwise an error names
    the first that is not, by its flat index in ``points``: unreachable points first, then
    singular ones, then corners that cannot assemble; the exception's ``index`` is its n-d
    index).  The numpy path works in chunks of ``chunk`` points to bound memory.
    ``backend`` as in :func:`geometric_error`; the numba path reduces in the kernel and, for
    a grid (nx, ny, nz, 3) symmetric about y = 0, evaluates half of it."""
    chunk = check_chunk(chunk)
    robot = _robot.as_built(geometry)
    geometry = robot or _robot.drawing_of(geometry)
    e = geometry.unit_exp
    gs = geometry.reduced() if robot is None else robot
    if _backend.select(backend) == "numba":
        P = _point_set(points)
        eps = _check_eps(eps_rad)
        if eps.ndim == 0:
            ee = float(eps)
            # finiteness is checked inside the kernel (a non-finite point has its own status)
            if robot is not None:
                red = _backend.kernels().reduce_robot(ROBOT_ERRORS, P, _robot.leg_table(robot),
                                                      math.cos(ee), math.sin(ee))
            else:
                red = _backend.kernels().reduce_values(
                    ERRORS, np.ldexp(P, -e) if e else P, gs.a, gs.b, gs.R, gs.r, math.cos(ee), math.sin(ee))
            raise_reduction(geometry, P, red.status, measure=red.measure, where=red.where,
                            flat_message=True, eps=eps)
            return ErrorBounds(*(float(v) for v in _errors_back(red.values, e)))
    P = as_points(points, flat=True)
    _point_set(P)
    eps = _check_eps(eps_rad)
    if eps.ndim:
        raise InputError(f"workspace_errors takes one eps_rad for all points; got shape {eps.shape}")
    Ps = to_unit(geometry, P, flat=True)
    flat = Ps.reshape(-1, 3)
    bad = FirstBad()  # the first bad point of each class: nothing kept per point
    best = np.full(4, -np.inf)
    for start in range(0, len(flat), int(chunk)):
        P0u, Pc, status, measure = _corner_positions(gs, flat[start:start + int(chunk)], eps)
        if not bad.note(status, measure, start):
            best = np.maximum(best, [x.max() for x in _bounds_from_positions(P0u, Pc)])
    bad.raise_first(P, geometry=geometry, flat_message=True, eps=eps, scale_exp=e)
    return ErrorBounds(*(float(v) for v in _errors_back(best, e)))


def check_chunk(chunk) -> int:
    """A chunk size: a positive integer number of points (a bool or a fraction is refused)."""
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)):
        if isinstance(chunk, (float, np.floating)) and float(chunk).is_integer():
            chunk = int(chunk)
        else:
            raise DeltaError(f"chunk={chunk!r} must be a positive integer number of points")
    if int(chunk) < 1:
        raise DeltaError(f"chunk={chunk!r} must be a positive number of points")
    return int(chunk)


# --- planes and rays of the workspace, for the maps of Figs. 3-4 and 4-2 to 4-7 --------
def boundary_distance(geometry: Geometry, center, directions, *, iters: int = 60) -> np.ndarray:
    """Distance from ``center`` (a point of W) to the boundary of W along unit
    ``directions`` (..., 3), by bisection on :func:`deltalib.workspace.inside`; length unit.
    Along each direction the first exit is found only if W is star-shaped about ``center``
    along it (the bracket starts at the reach a + b + R + r)."""
    geometry = _robot.as_built(geometry) or _robot.drawing_of(geometry)
    c = as_points(center, "center")
    if c.shape != (3,) or not inside(geometry, c):
        raise DeltaError(f"center {np.asarray(center).tolist()} must be one point inside W of {geometry}")
    d = np.asarray(directions, float)
    lo = np.zeros(d.shape[:-1])
    if isinstance(geometry, _robot.Robot):  # the farthest a platform centre can be from O
        L = geometry.legs
        span = np.linalg.norm(L.A, axis=1) + L.a + L.b + np.linalg.norm(L.c, axis=1)
        hi = np.full(d.shape[:-1], float(span.max()))
    else:
        hi = np.full(d.shape[:-1], geometry.a + geometry.b + geometry.R + geometry.r)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok = inside(geometry, c + mid[..., None] * d)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return lo


def plane_points(geometry: Geometry, z: float, n: int = 224, half_width: float | None = None):
    """Square n x n grid on the plane z about the z axis: ``(x, y, points)`` with points of
    shape (n, n, 3) indexed [ix, iy].  The thesis discretises its planes into 50,000 points;
    n = 224 gives 50,176.  ``half_width`` defaults to 1.02 times the largest extent of the
    section of W (bisection on 72 directions), so the grid covers the whole section."""
    if int(n) < 2:
        raise DeltaError(f"plane grid needs n >= 2 points per side, got n={n!r}")
    if half_width is None:
        ang = np.radians(np.arange(0.0, 360.0, 5.0))
        dirs = np.column_stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)])
        half_width = 1.02 * float(boundary_distance(geometry, [0.0, 0.0, z], dirs).max())
    elif not (np.isfinite(half_width) and half_width > 0):
        raise DeltaError(f"half_width={half_width!r} must be positive and finite")
    x = np.linspace(-half_width, half_width, int(n))
    X, Y = np.meshgrid(x, x, indexing="ij")
    return x, x.copy(), np.stack([X, Y, np.full_like(X, float(z))], axis=-1)


def ray_points(geometry: Geometry, z: float, angle_deg: float, *, n: int = 60,
               fraction: float = 0.95) -> np.ndarray:
    """n points on the plane z from the z axis towards the boundary of W along the
    direction at ``angle_deg`` from +x, up to ``fraction`` of the boundary distance; (n, 3)."""
    if not 0.0 < fraction <= 1.0:
        raise DeltaError(f"fraction={fraction!r} must be in (0, 1]")
    t = np.radians(angle_deg)
    d = np.array([np.cos(t), np.sin(t), 0.0])
    s = boundary_distance(geometry, [0.0, 0.0, z], d)
    return np.array([0.0, 0.0, z]) + np.linspace(0.0, fraction * float(s), int(n))[:, None] * d


def mirror_residual(values) -> float:
    """Largest |f(x, y) - f(x, -y)| relative to the largest |f| for a map on a grid
    symmetric in y (axis 1 is y), ignoring NaN; 0 for an exactly mirror-symmetric map."""
    v = np.asarray(values, float)
    diff = np.abs(v - v[:, ::-1])
    return float(np.nanmax(diff) / np.nanmax(np.abs(v)))
