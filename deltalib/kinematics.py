"""Inverse and forward kinematics and the Jacobian of the 3-RSS Delta (thesis chapter 2).

Every function is vectorised over any (..., 3) array of points or angles and takes the
geometry by name, e.g. ``ik(g, P)`` with ``g = Geometry(a=30, b=70, R=20, r=10)``.
:func:`ik`, :func:`fk`, :func:`jacobian` and :func:`singularity_measures` also take a
robot as built (:class:`deltalib.robot.Robot`): a nominal robot is computed here as its
drawing, a built one by :mod:`deltalib.robot`.

Bad input raises a :class:`~deltalib.errors.DeltaError` naming the problem and the index of
the offending element.  Each vectorised call also has an explicit masked mode,
``invalid="nan"``, that returns ``(values, valid)``: NaN where there is no answer and a
boolean mask saying where the values are good.  Nothing returns a NaN silently.

Every function computes in the scaled units of :mod:`deltalib.geometry` (lengths times
``2**-geometry.unit_exp``; nothing is scaled for robots of ordinary size) and returns
lengths in the caller's unit, so that the answers do not depend on the unit.

This module is the numpy reference of the pose checks: it computes, per point, the status
codes of :mod:`deltalib.kernels.status` (unreachable by leg i, singular of type I or II,
legs that cannot close) with their measures, as the compiled kernels do, and
:func:`deltalib.errors.raise_first` turns the first bad one into the exception.

Leg frame (eq. 2.1).  For leg i with outward unit vector e_i = (cos phi_i, sin phi_i, 0),
joint-axis vector f_i = (-sin phi_i, cos phi_i, 0) and z downwards, the platform joint
C_i = P + r e_i seen from A_i = R e_i has coordinates

    u_i = x cos phi_i + y sin phi_i + r - R,   v_i = -x sin phi_i + y cos phi_i,   w_i = z,

the elbow is B_i = A_i + a (cos theta_1i e_i + sin theta_1i z) and the loop closes when
|C_i - B_i| = b.
"""

from __future__ import annotations

import numpy as np

from .errors import DeltaError, raise_first
from .geometry import E, Geometry, as_angles, as_points, check_far, from_unit, to_unit
from . import robot as _robot
from .robot import IKSolution, JacobianFactors, Robot, _jacobian_from
from .kernels.status import (COLLINEAR, COLLINEAR_TOL, NO_ASSEMBLY, NONFINITE, REACH_TOL,
                             SINGULAR_I, SINGULAR_II, SINGULAR_TOL, UNREACHABLE_1)

__all__ = [
    "IKSolution",
    "JacobianFactors",
    "ik",
    "fk",
    "jacobian",
    "jacobian_factors",
    "singularity_measures",
    "leg_coordinates",
    "checked_factors",
    "SINGULAR_TOL",
]

_INVALID_MODES = ("raise", "nan")


def _check_mode(invalid: str) -> None:
    if invalid not in _INVALID_MODES:
        raise DeltaError(f"invalid={invalid!r}: choose 'raise' or 'nan'")


def leg_coordinates(geometry: Geometry, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinates (u_i, v_i, w_i) of C_i relative to A_i in the frame of leg i (eq. 2.1).

    Returns three arrays of shape (..., 3), the last axis running over the legs.
    """
    P = as_points(points)
    x, y, z = P[..., 0:1], P[..., 1:2], P[..., 2:3]
    c, s = E[:, 0], E[:, 1]
    u = x * c + y * s + (geometry.r - geometry.R)
    v = -x * s + y * c
    w = np.broadcast_to(z, u.shape)
    return u, v, w


def _ik_roots(geometry: Geometry, u, v, w):
    """Half-angle quadratic of eqs. 2.6-2.9 in leg coordinates.

    With G = u^2 + v^2 + w^2 + a^2 - b^2, E = 2 a u and F = 2 a w the closure equation is
    E cos(theta) + F sin(theta) = G; t = tan(theta/2) turns it into
    (G + E) t^2 - 2 F t + (G - E) = 0 (eq. 2.9) with discriminant D = E^2 + F^2 - G^2,
    which is -h_i of eq. 2.39.  Returns (t with the smaller |t|, D).
    """
    a, b = geometry.a, geometry.b
    G = u * u + v * v + w * w + (a * a - b * b)
    Ec = 2.0 * a * u
    Fc = 2.0 * a * w
    D = Ec * Ec + Fc * Fc - G * G
    scale = Ec * Ec + Fc * Fc
    sqrtD = np.sqrt(np.maximum(D, 0.0))
    q = Fc + np.where(Fc >= 0.0, sqrtD, -sqrtD)
    # a zero or tiny denominator gives inf (or nan, mapped to inf below): the other root
    # formula is then the one taken, so none of these is worth a warning
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_a = q / (G + Ec)
        t_b = (G - Ec) / q
        t_double = Fc / (G + Ec)
    t_a = np.where(np.isnan(t_a), np.inf, t_a)
    t_b = np.where(q == 0.0, t_double, t_b)
    t = np.where(np.abs(t_a) < np.abs(t_b), t_a, t_b)
    # tolerance: points on the boundary (D = 0 up to rounding) are reachable
    reachable = D >= -REACH_TOL * np.maximum(scale, 1e-300)
    return t, D, reachable & np.isfinite(t)


def _reach_status(ok, D):
    """Status (UNREACHABLE_i for the first leg i that cannot reach, else OK) and measure
    (h_i = -D of that leg) per point, from the per-leg ``ok`` and D of :func:`_ik_roots`."""
    leg = np.argmax(~ok, axis=-1)
    status = np.where(ok.all(axis=-1), 0, UNREACHABLE_1 + leg).astype(np.int8)
    measure = -np.take_along_axis(D, leg[..., None], axis=-1)[..., 0]
    return status, measure


def ik(geometry: Geometry, points, *, passive: bool = False, invalid: str = "raise"):
    """Inverse kinematics in closed form (eqs. 2.5-2.11).

    Parameters
    ----------
    geometry : Geometry or Robot
    points : array_like, shape (..., 3)
        End-effector positions P = (x, y, z), z positive downwards, length unit.
    passive : bool
        Also return the passive angles: the result is then an :class:`IKSolution`.
    invalid : {"raise", "nan"}
        ``"raise"``: an unreachable point raises :class:`UnreachableError` naming the
        point, its index and the leg.  ``"nan"``: return ``(result, valid)`` with NaN
        where a point is unreachable and ``valid`` of shape (...,).

    Returns
    -------
    theta1 : ndarray, shape (..., 3)
        Actuated angles theta_1i, radians (or an :class:`IKSolution` if ``passive``).

    Notes
    -----
    Branch rule (thesis section 2.2.2, criterion i): of the two roots of eq. 2.9 the one
    with the smallest |theta_1i| is taken, always; for the usual designs and the lower
    workspace this is the knee-outward posture (criterion ii).  The rule is applied per
    leg and never silently changed.  theta_3i takes the + sign of eq. 2.5, in (0, pi);
    the - sign with theta_2i + pi describes the same posture (the same direction of
    B_iC_i), not a different one.
    """
    if isinstance(geometry, Robot):  # a built robot has its own model; a nominal one, its drawing
        if not geometry.is_nominal:
            return _robot.ik(geometry, points, passive=passive, invalid=invalid)
        geometry = geometry.drawing
    _check_mode(invalid)
    P = as_points(points)
    gs = geometry.reduced()
    u, v, w = leg_coordinates(gs, to_unit(geometry, P))
    t, D, ok = _ik_roots(gs, u, v, w)
    if invalid == "raise" and not ok.all():
        status, measure = _reach_status(ok, D)
        raise_first(status, P, geometry=geometry, measure=measure, scale_exp=geometry.unit_exp)
    theta1 = 2.0 * np.arctan(t)
    if passive:
        a, b = gs.a, gs.b
        c1, s1 = np.cos(theta1), np.sin(theta1)
        theta3 = np.arccos(np.clip(v / b, -1.0, 1.0))
        theta2 = np.arctan2(w - a * s1, u - a * c1)
        result = IKSolution(theta1, theta2, theta3)
    else:
        result = theta1
    if invalid == "raise":
        return result
    legs_ok = ok.all(axis=-1)
    mask = ~legs_ok[..., None]
    if passive:
        result = IKSolution(*(np.where(mask, np.nan, x) for x in result))
    else:
        result = np.where(mask, np.nan, result)
    return result, legs_ok


def _elbows(geometry: Geometry, theta1):
    """Sphere centres S_i = B_i - r e_i (eq. 2.19) for actuated angles theta1 (..., 3)."""
    c1, s1 = np.cos(theta1), np.sin(theta1)
    radial = (geometry.R - geometry.r) + geometry.a * c1  # (..., 3)
    S = radial[..., :, None] * E  # (..., 3 legs, 3 coords)
    S[..., 2] = geometry.a * s1
    return S


def fk(geometry: Geometry, theta, *, invalid: str = "raise"):
    """Forward kinematics in closed form: the three-sphere intersection (eqs. 2.19-2.22).

    Leg i constrains P to the sphere of radius b about S_i = B_i - r e_i (eq. 2.19).
    Subtracting the sphere of leg 1 from those of legs 2 and 3 gives two planes (eqs.
    2.20-2.21) whose line meets the spheres in two points, mirror images in the plane of
    the centres.  We write the line through the circumcentre Q of S_1 S_2 S_3 with
    direction d = (S_2 - S_1) x (S_3 - S_1), so the quadratic of eq. 2.22 collapses to
    P = Q +/- d sqrt(b^2 - |Q - S_1|^2) / |d|; the sign giving the larger z (platform
    below the base) is the assembly mode returned.

    Parameters
    ----------
    theta : array_like, shape (..., 3)
        Actuated angles (theta_11, theta_12, theta_13), radians.
    invalid : {"raise", "nan"}
        ``"raise"``: angles for which the legs cannot close raise :class:`AssemblyError`;
        ``"nan"``: return ``(points, valid)``.

    Returns
    -------
    points : ndarray, shape (..., 3)
    """
    if isinstance(geometry, Robot):
        if not geometry.is_nominal:
            return _robot.fk(geometry, theta, invalid=invalid)
        geometry = geometry.drawing
    _check_mode(invalid)
    th = as_angles(theta)
    gs, e = geometry.reduced(), geometry.unit_exp
    S = _elbows(gs, th)
    n2 = S[..., 1, :] - S[..., 0, :]
    n3 = S[..., 2, :] - S[..., 0, :]
    d = np.cross(n2, n3)
    dd = np.einsum("...k,...k->...", d, d)
    q0 = (0.5 * np.einsum("...k,...k->...", n2, n2)[..., None] * np.cross(n3, d)
          + 0.5 * np.einsum("...k,...k->...", n3, n3)[..., None] * np.cross(d, n2))
    with np.errstate(divide="ignore", invalid="ignore"):
        q0 = q0 / dd[..., None]
        h2 = (gs.b**2 - np.einsum("...k,...k->...", q0, q0)) / dd
    degenerate = ~(dd > COLLINEAR_TOL * gs.a**4)
    ok = ~degenerate & (h2 >= 0.0)
    if invalid == "raise" and not ok.all():
        status = np.where(degenerate, COLLINEAR, np.where(ok, 0, NO_ASSEMBLY))
        with np.errstate(invalid="ignore"):
            short = np.where(h2 < 0, np.sqrt(np.maximum(-h2 * dd, 0.0)), 0.0)  # b's shortfall
        raise_first(status, th, geometry=geometry, measure=short, name="theta", subject="theta",
                    scale_exp=e)
    sign = np.where(d[..., 2] >= 0.0, 1.0, -1.0)
    with np.errstate(invalid="ignore"):
        step = sign * np.sqrt(np.maximum(h2, 0.0))
    P = from_unit(S[..., 0, :] + q0 + step[..., None] * d, e, what="position")
    if invalid == "raise":
        return P
    return np.where(ok[..., None], P, np.nan), ok


def jacobian_factors(geometry: Geometry, points, theta1=None):
    """Unit distal-link vectors n_i (rows of Jp) and the diagonal of J_theta at points.

    Returns ``(n, dtheta)`` with n of shape (..., 3, 3) (leg, coordinate) and dtheta of
    shape (..., 3): n_i = (C_i - B_i)/b and dtheta_i = n_i . dB_i/dtheta_1i =
    a sin(theta_2i - theta_1i) sin(theta_3i) (eq. 2.38).  ``theta1`` may be passed when
    already known; otherwise it is solved by :func:`ik` (raising if unreachable).  A built
    robot's are :func:`deltalib.robot.jacobian_factors` (with its own a_i).
    """
    built = _robot.as_built(geometry)
    if built is not None:
        return _robot.jacobian_factors(built, points, theta1)
    geometry = _robot.drawing_of(geometry)
    P = as_points(points)
    Ps = to_unit(geometry, P)
    if theta1 is None:
        theta1 = ik(geometry, P)
    n, dtheta = _factors(geometry.reduced(), Ps, theta1)
    return n, from_unit(dtheta, geometry.unit_exp, what="J_theta")


def _factors(geometry: Geometry, P, theta1):
    """n_i and dtheta_i of :func:`jacobian_factors` at points P (..., 3) and their angles
    theta1, in the units of ``geometry`` (no validation, no scaling)."""
    c1, s1 = np.cos(theta1), np.sin(theta1)
    a = geometry.a
    # C_i - B_i = P + (r - R - a cos th) e_i - a sin th z
    radial = (geometry.r - geometry.R) - a * c1
    n = P[..., None, :] + radial[..., :, None] * E
    n[..., 2] -= a * s1
    n /= geometry.b
    # dB_i/dtheta = a (-sin th e_i + cos th z); its dot with n_i
    n_e = np.einsum("...ik,ik->...i", n, E)
    dtheta = a * (-s1 * n_e + c1 * n[..., 2])
    return n, dtheta


def singularity_measures(geometry: Geometry, points):
    """Normalised distances from type I and type II singularities, each in [0, 1].

    ``type1`` = min_i |J_theta,ii| / a = min_i |sin(theta_2i - theta_1i) sin(theta_3i)|: zero
    when a leg is stretched or folded (A_iB_i parallel to B_iC_i seen along the axis) or a
    distal link is parallel to its motor axis (sin theta_3i = 0), the workspace boundary, where J_theta is singular (serial singularity: the platform loses
    the freedom along that distal link, and the stiffness along it grows without bound).
    ``type2`` = |det Jp|: zero when the three distal links lie parallel to one plane and
    the platform gains a freedom (parallel singularity: K becomes singular, kappa_s and
    the errors grow without bound; such surfaces run inside W).  Returns ``(type1, type2)``, each
    of shape (...,).  Raises :class:`UnreachableError` for points outside the workspace.
    """
    if isinstance(geometry, Robot):
        if not geometry.is_nominal:
            return _robot.singularity_measures(geometry, points)
        geometry = geometry.drawing
    P = as_points(points)
    Ps = to_unit(geometry, P)
    theta1 = ik(geometry, P)
    gs = geometry.reduced()
    n, dtheta = _factors(gs, Ps, theta1)
    det = _det_rows(n)
    return np.min(np.abs(dtheta), axis=-1) / gs.a, np.abs(det)


def _pose_status(geometry: Geometry, P):
    """Factors, status and measure at validated points P (..., 3): the numpy reference of
    the kernels' pose.

    Returns ``(n, dtheta, det, status, measure)``: n (..., 3, 3), dtheta (..., 3) and det
    (...,) as :func:`checked_factors`, evaluated at the home pose where P is unreachable;
    status (..., int8) UNREACHABLE_i (measure h_i), SINGULAR_I (measure the type I measure
    of :func:`singularity_measures`), SINGULAR_II (the type II measure) when that measure
    is at most ``SINGULAR_TOL``, else OK.  In the units of ``geometry`` (callers pass the
    reduced geometry and points, :func:`deltalib.geometry.to_unit`)."""
    u, v, w = leg_coordinates(geometry, P)
    t, D, ok = _ik_roots(geometry, u, v, w)
    reach = ok.all(axis=-1)
    if reach.all():
        theta1 = 2.0 * np.arctan(t)
    else:
        theta1 = np.where(reach[..., None], 2.0 * np.arctan(t), 0.0)
        P = np.where(reach[..., None], P, geometry.home)
    n, dtheta = _factors(geometry, P, theta1)
    det = _det_rows(n)
    type1 = np.min(np.abs(dtheta), axis=-1) / geometry.a
    type2 = np.abs(det)
    regular1, regular2 = type1 > SINGULAR_TOL, type2 > SINGULAR_TOL
    status = np.where(regular1, np.where(regular2, 0, SINGULAR_II), SINGULAR_I).astype(np.int8)
    measure = np.where(regular1, type2, type1)
    if not reach.all():
        rs, rm = _reach_status(ok, D)
        status = np.where(reach, status, rs)
        measure = np.where(reach, measure, rm)
    return n, dtheta, det, status, measure


def checked_factors(geometry: Geometry, points, *, invalid: str = "raise"):
    """Distal-link unit vectors, J_theta diagonal and det Jp at points, with checks.

    Returns ``(n, dtheta, det, valid)``: n (..., 3, 3), dtheta (..., 3), det (...,) and a
    boolean ``valid`` (...,).  With ``invalid="raise"`` an unreachable point raises
    :class:`UnreachableError` and a pose whose type I or type II measure (see
    :func:`singularity_measures`) is at most ``SINGULAR_TOL`` raises
    :class:`SingularityError` (unreachable points are reported first, wherever they are);
    ``valid`` is then all True.  With ``invalid="nan"`` such points are evaluated at the
    home pose instead and flagged False in ``valid``; callers must mask them.  This is the
    one place where poses are checked for the Jacobian, stiffness and error models.
    """
    _, e, n, dtheta, det, valid = _checked(geometry, points, invalid)
    return n, from_unit(dtheta, e, what="J_theta"), det, valid


def _checked(geometry: Geometry, points, invalid: str, name: str = "points"):
    """:func:`checked_factors` in scaled units: ``(gs, e, n, dtheta, det, valid)`` with gs
    the reduced geometry, e its ``unit_exp`` and dtheta in units of 2**e (errors are raised
    naming the caller's geometry, points and units).  A built robot
    (:class:`~deltalib.robot.Robot`) is computed by its own model, unscaled: ``gs`` is the
    robot and e = 0; a nominal robot as its drawing."""
    _check_mode(invalid)
    built = _robot.as_built(geometry)
    if built is not None:  # the robot model, in the robot's unit (unscaled: e = 0)
        P = as_points(points, name)
        check_far(built, P, name)
        _, _, n, dtheta, det, valid = _robot._checked(built, P, invalid, name)
        return built, 0, n, dtheta, det, valid
    geometry = _robot.drawing_of(geometry)
    P = as_points(points, name)
    gs, e = geometry.reduced(), geometry.unit_exp
    n, dtheta, det, status, measure = _pose_status(gs, to_unit(geometry, P, name))
    if invalid == "raise":
        raise_first(status, P, geometry=geometry, measure=measure, scale_exp=e, name=name)
        return gs, e, n, dtheta, det, np.ones(P.shape[:-1], dtype=bool)
    return gs, e, n, dtheta, det, status == 0


def raise_reduction(geometry: Geometry, P, status, **kw) -> None:
    """Raise the error for the first bad point a compiled reduction or map reported
    (``status`` and the keywords of :func:`deltalib.errors.raise_first`): a non-finite point
    first, then a point too far for the arithmetic (:func:`deltalib.geometry.check_far`,
    checked only here, when some point is bad), then the others."""
    status = np.asarray(status).reshape(-1)
    if not status.any():
        return
    if not callable(P) and not np.isin(NONFINITE, status):
        check_far(geometry, np.asarray(P, float), kw.get("name", "points"),
                  flat=kw.get("flat_message", False))
    raise_first(status, P, geometry=geometry, scale_exp=geometry.unit_exp, **kw)


def _det_rows(n):
    return np.einsum("...k,...k->...", n[..., 0, :], np.cross(n[..., 1, :], n[..., 2, :]))


def jacobian(geometry: Geometry, points, *, factors: bool = False, invalid: str = "raise"):
    """The Jacobian J with v = J theta_dot, J = Jp^-1 J_theta (eqs. 2.25-2.38).

    Parameters
    ----------
    points : array_like, shape (..., 3)
    factors : bool
        Return a :class:`JacobianFactors` (J, Jp, Jtheta) instead of J alone.
    invalid : {"raise", "nan"}
        ``"raise"``: an unreachable point raises :class:`UnreachableError`, a pose with a
        singularity measure at most ``SINGULAR_TOL`` raises :class:`SingularityError`
        naming the type, the index and the measure.  ``"nan"``: return ``(result, valid)``.

    Returns
    -------
    J : ndarray, shape (..., 3, 3)
        Platform velocity per unit actuated rate (length unit per radian).

    Notes
    -----
    Jp has the unit vectors n_i of B_iC_i as rows, so Jp^-1 has the columns
    (n_2 x n_3, n_3 x n_1, n_1 x n_2) / det Jp: no matrix inversion is needed
    (:func:`_jacobian_from`).
    """
    if isinstance(geometry, Robot):
        if not geometry.is_nominal:
            return _robot.jacobian(geometry, points, factors=factors, invalid=invalid)
        geometry = geometry.drawing
    _, e, n, dtheta, det, valid = _checked(geometry, points, invalid)
    J = from_unit(_jacobian_from(n, dtheta, det), e, what="J")
    Jtheta = from_unit(dtheta, e, what="J_theta")[..., :, None] * np.eye(3)
    result = JacobianFactors(J, n, Jtheta) if factors else J
    if invalid == "raise":
        return result
    m = ~valid[..., None, None]
    if factors:
        result = JacobianFactors(*(np.where(m, np.nan, x) for x in result))
    else:
        result = np.where(m, np.nan, result)
    return result, valid
