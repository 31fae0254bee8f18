"""The usable workspace: the part of W a real machine can work in.

W (:mod:`deltalib.workspace`) is every pose the three legs can reach.  A machine can use
only the poses that it reaches from its home pose without passing through a singularity
and without changing its working mode (the knee posture of each leg, the IK branch) or its
assembly mode (the FK solution), and that keep its joints within their travel.  This
module owns that test, built from the public models:

* working mode: the sign of each J_theta,ii = a sin(theta_2i - theta_1i) sin(theta_3i)
  (eq. 2.38) as at home.  It changes sign only through J_theta,ii = 0, a type I (serial)
  singularity, so equal signs with a margin mean the same knee posture;
* assembly mode: the sign of det Jp as at home, and FK(IK(P)) = P.  det Jp changes sign
  only through a type II (parallel) singularity, where the three distal links are
  parallel to one plane;
* margins: the normalised measures of :func:`deltalib.kinematics.singularity_measures`,
  ``type1 >= min_type1`` and ``type2 >= min_type2`` (both in [0, 1]).  type1 = 0 where a
  leg is stretched or folded (sin(theta_2i - theta_1i) = 0) or its distal link is parallel
  to the motor axis (sin theta_3i = 0), both on the boundary of W; what a type II margin
  bounds is :func:`compliance_amplification`, at most
  :func:`largest_type2_amplification` of it.  They are geometric
  proxies.  The type I measure |J_theta,ii| / a = |n_i . t_i| (t_i the elbow's unit
  velocity) is the cosine of the transmission angle between the rod's force and the
  velocity of the point it drives, the input transmission index of Wang, Wu and Liu
  (2010): ``min_type1 = 0.1`` allows an angle of 84 degrees, where a "good transmission"
  asks about 45 (an index of 0.7).  The type II measure is |det Jp| with unit rows, the
  volume the three rod directions span.  What the motors can serve is the meaningful
  test (:mod:`deltalib.machine`, the ``[motor]`` and ``[task]`` of a design): a motor's
  speed limit is exactly ``type1 >= gear V / (a omega_max)`` for a platform speed V, and
  its torque bounds the inverse Jacobian's rows and the platform's share of J;
* joint limits (optional): ``theta1_range_deg = (lo, hi)``, the motor's travel, and
  ``passive_cone_deg``, the ball joints' cone (defined at :func:`passive_angles`);
* connected to home: on a grid, the usable points are the connected component (6-
  neighbour) of the grid point nearest home.

The pose check runs on numpy (the reference) or, with ``backend="numba"`` (``"auto"``, the
default, when numba is installed), in one compiled pass (:mod:`deltalib.kernels.singular`);
the tests hold the two together.  A box W_P about home is usable when every point of a grid
over it passes (the box is convex and contains home, so connection is implied).
:func:`reject_unusable` keeps, of a Pareto set, the members whose whole grid of W_P is
usable and says of every other one which test it fails.

Every function takes a drawing or a robot (:class:`~deltalib.robot.Robot`): a nominal
robot is tested as its drawing, a built one with its own legs (each leg's J_theta,ii
normalised by its own a_i, the joint limits on the commanded angles, the elbow socket
turning with the arm about the leg's actuator axis), on numpy or in one compiled pass
(:func:`deltalib.kernels.robot.check_map`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import backend as _backend
from . import robot as _robot
from .accuracy import boundary_distance, geometric_error
from .errors import InputError, raise_first
from .geometry import E, Geometry, as_points
from .kinematics import fk, ik, jacobian_factors, singularity_measures
from .workspace import box_axes, grid_slabs

__all__ = [
    "Limits",
    "check_limits",
    "PoseCheck",
    "pose_check",
    "grid_measures",
    "passive_angles",
    "usable_grid",
    "BoxUsable",
    "box_usable",
    "reject_unusable",
    "RayProfile",
    "ray_profile",
    "input_box_type1",
    "compliance_amplification",
    "largest_type2_amplification",
    "COARSE_GRID",
]

#: Grid of W_P on which Level 1 evaluates the margins (x, y, z points).
COARSE_GRID = (11, 11, 9)


def compliance_amplification(geometry: Geometry, points) -> np.ndarray:
    """1 / sigma_min(Jp)^2 at ``points`` (..., 3): how much the parallel part of the
    Jacobian can amplify the compliance.  The compliance is K^-1 = J J^T / k with
    J = Jp^-1 J_theta (:mod:`deltalib.stiffness`), so its largest eigenvalue, kappa_s, is
    at most sigma_max(Jp^-1)^2 max_i J_theta,ii^2 / k = (1 / sigma_min(Jp)^2)
    max_i J_theta,ii^2 / k, and the first factor, 1 for orthonormal distal links, is the
    type II amplification (Jp's rows are the unit distal vectors)."""
    n, _ = jacobian_factors(geometry, points)
    smallest = np.linalg.svd(n, compute_uv=False)[..., -1]
    with np.errstate(divide="ignore"):
        return 1.0 / smallest**2


def largest_type2_amplification(min_type2: float) -> float:
    """The largest :func:`compliance_amplification` over all poses with
    |det Jp| >= ``min_type2`` (0 < min_type2 <= 1).

    Jp has unit rows, so sigma_1^2 + sigma_2^2 + sigma_3^2 = ||Jp||_F^2 = 3 and
    sigma_1 sigma_2 <= (3 - sigma_3^2) / 2; with sigma_1 sigma_2 sigma_3 = |det Jp| this
    gives sigma_3 (3 - sigma_3^2) >= 2 |det Jp|, so sigma_min is at least the root in
    (0, 1] of s (3 - s^2) = 2 min_type2, reached when sigma_1 = sigma_2: by three unit
    vectors 120 degrees apart about the vertical, tilted until |det Jp| = min_type2.  At
    min_type2 = 0.3 the answer is 24.3 (the simpler sigma_min >= 2 |det Jp| / 3 gives
    9 / (4 min_type2^2) = 25), not 1 / min_type2^2 = 11."""
    d = float(min_type2)
    if not 0.0 < d <= 1.0:
        raise InputError(f"min_type2 must be in (0, 1], got {min_type2!r}")
    # s^3 - 3 s + 2 d = 0 with s = 2 cos(phi) is cos(3 phi) = -d; its root in (0, 1]
    s = 2.0 * math.cos((math.acos(-d) + 4.0 * math.pi) / 3.0)
    return 1.0 / s**2


class Limits(NamedTuple):
    """Margins and joint limits of the usable workspace.

    ``min_type1``, ``min_type2``: smallest allowed normalised singularity measures, in
    [0, 1] (geometric proxies: the cosine of the transmission angle, and |det Jp| with
    unit rows; see the module notes).  ``theta1_range_deg``: (lo, hi) in degrees for every actuated angle theta_1i,
    or None.  ``passive_cone_deg``: half-angle in degrees of the ball joints' cone (see
    :func:`passive_angles`), or None.
    """

    min_type1: float = 0.0
    min_type2: float = 0.0
    theta1_range_deg: tuple | None = None
    passive_cone_deg: float | None = None

    @property
    def trivial(self) -> bool:
        """No margin and no joint limit: the thesis's problem (nothing to check)."""
        return (self.min_type1 == 0.0 and self.min_type2 == 0.0
                and self.theta1_range_deg is None and self.passive_cone_deg is None)


def check_limits(min_type1=0.0, min_type2=0.0, theta1_range_deg=None, passive_cone_deg=None,
                 *, prefix: str = "") -> Limits:
    """Validate margins and joint limits; one :class:`InputError` line naming key and value."""
    def number(key, v, lo, hi):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not np.isfinite(v) or not lo <= float(v) <= hi:
            raise InputError(f"{prefix}{key} = {v!r} must be a number in [{lo:g}, {hi:g}]")
        return float(v)
    m1 = number("min_type1", min_type1, 0.0, 1.0)
    m2 = number("min_type2", min_type2, 0.0, 1.0)
    rng = None
    if theta1_range_deg is not None:
        if not isinstance(theta1_range_deg, (list, tuple)) or len(theta1_range_deg) != 2:
            raise InputError(f"{prefix}theta1_range_deg = {theta1_range_deg!r} must be [lo, hi] in degrees")
        lo, hi = (number("theta1_range_deg", v, -180.0, 180.0) for v in theta1_range_deg)
        if not lo < hi:
            raise InputError(f"{prefix}theta1_range_deg = {list(theta1_range_deg)!r} needs lo < hi")
        rng = (lo, hi)
    cone = None if passive_cone_deg is None else number("passive_cone_deg", passive_cone_deg, 0.0, 180.0)
    if cone == 0.0:
        raise InputError(f"{prefix}passive_cone_deg = {passive_cone_deg!r} must be positive")
    return Limits(m1, m2, rng, cone)


def _home_signs(geometry: Geometry):
    n, dth = jacobian_factors(geometry, geometry.home)
    det = float(np.linalg.det(n))
    return np.sign(dth), np.sign(det), n


def passive_angles(geometry: Geometry, points, theta1=None) -> np.ndarray:
    """Ball-joint angles of the three legs in degrees, shape (..., 3).

    Each ball joint is mounted so that at home its axis lies along the distal link there,
    n_i(home).  The platform joint C_i's socket is fixed to the platform, which only
    translates, so its axis stays n_i(home); the elbow joint B_i's socket is fixed to the
    proximal link, so its axis is n_i(home) turned about the joint axis f_i by
    theta_1i - theta_1i(home).  The value returned for leg i is the larger of the two
    angles between the distal link n_i and these axes: the cone half-angle that leg i
    needs at P.  ``passive_cone_deg`` bounds it.  A built robot's arm turns in the plane
    of its u_i and w_i about its actuator axis (:class:`deltalib.robot.LegFrames`), and
    theta1 are its commanded angles.
    """
    geometry = _model(geometry)
    P = as_points(points)
    if theta1 is None:
        theta1 = ik(geometry, P)
    n, _ = jacobian_factors(geometry, P, theta1)
    n0, _ = jacobian_factors(geometry, geometry.home)
    th0 = ik(geometry, geometry.home)
    ang_c = np.degrees(np.arccos(np.clip(np.einsum("...ik,ik->...i", n, n0), -1.0, 1.0)))
    # rotate n0_i about f_i by d = theta1 - theta1(home); in the leg frame (e_i, f_i, z)
    # the proximal link turns in the e_i z plane: (e, z) -> (e cos d - z sin d, e sin d + z cos d)
    d = theta1 - th0
    if isinstance(geometry, _robot.Robot):  # the frame (u_i, axis_i, w_i) of each leg
        L = geometry.legs
        e0, f0, z0 = (np.einsum("ik,ik->i", n0, X) for X in (L.u, L.axis, L.w))
        ce, cz = e0 * np.cos(d) - z0 * np.sin(d), e0 * np.sin(d) + z0 * np.cos(d)
        axis = ce[..., None] * L.u + f0[:, None] * L.axis + cz[..., None] * L.w
        ang_b = np.degrees(np.arccos(np.clip(np.einsum("...ik,...ik->...i", n, axis), -1.0, 1.0)))
        return np.maximum(ang_b, ang_c)
    f = np.stack([-E[:, 1], E[:, 0], np.zeros(3)], axis=-1)
    e0 = np.einsum("ik,ik->i", n0, E)
    f0 = np.einsum("ik,ik->i", n0, f)
    z0 = n0[:, 2]
    ce, cz = e0 * np.cos(d) - z0 * np.sin(d), e0 * np.sin(d) + z0 * np.cos(d)
    axis = ce[..., None] * E + f0[:, None] * f
    axis[..., 2] += cz
    ang_b = np.degrees(np.arccos(np.clip(np.einsum("...ik,...ik->...i", n, axis), -1.0, 1.0)))
    return np.maximum(ang_b, ang_c)


class PoseCheck(NamedTuple):
    """Result of :func:`pose_check`, each array of shape (...,).

    ``ok``: the pose passes every test below.  ``reachable``: in W.  ``type1``, ``type2``:
    the normalised singularity measures (NaN outside W).  ``working``: every J_theta,ii has
    its sign at home.  ``assembly``: det Jp has its sign at home and FK(IK(P)) = P.
    ``joints``: within the joint limits (True when none are set).
    """

    ok: np.ndarray
    reachable: np.ndarray
    type1: np.ndarray
    type2: np.ndarray
    working: np.ndarray
    assembly: np.ndarray
    joints: np.ndarray


def pose_check(geometry: Geometry, points, limits: Limits = Limits(), *,
               backend: str = "auto") -> PoseCheck:
    """Test every pose of ``points`` (..., 3) for the usable workspace (module notes).

    ``backend``: "numpy" (the reference), "numba" (:func:`deltalib.kernels.singular.pose_map`,
    or :func:`deltalib.kernels.robot.check_map` for a built robot) or "auto"."""
    geometry = _model(geometry)
    P = as_points(points)
    if _backend.select(backend) == "numba":
        status, _, type1, type2, working, assembly, joints = _pose_map(geometry, P, limits)
        reach = status == 0
        margins = (type1 >= limits.min_type1) & (type2 >= limits.min_type2) & (type1 > 0) & (type2 > 0)
        ok = reach & working & assembly & joints & margins
        return PoseCheck(*(v.reshape(P.shape[:-1]) for v in (ok, reach, type1, type2, working,
                                                              assembly, joints)))
    theta1, reach = ik(geometry, P, invalid="nan")
    Ps = np.where(reach[..., None], P, geometry.home)
    th = np.where(reach[..., None], theta1, 0.0)
    n, dth = jacobian_factors(geometry, Ps, th)
    det = np.einsum("...k,...k->...", n[..., 0, :], np.cross(n[..., 1, :], n[..., 2, :]))
    s_dth, s_det, _ = _home_signs(geometry)
    type1 = _type1(geometry, dth)
    type2 = np.abs(det)
    working = np.all(np.sign(dth) == s_dth, axis=-1) & reach
    back, ok_fk = fk(geometry, th, invalid="nan")
    same = ok_fk & (np.linalg.norm(np.where(ok_fk[..., None], back, 0.0) - Ps, axis=-1)
                    <= 1e-7 * _reach(geometry))
    assembly = (np.sign(det) == s_det) & same & reach
    joints = reach.copy()
    if limits.theta1_range_deg is not None:
        lo, hi = np.radians(limits.theta1_range_deg)
        joints &= np.all((th >= lo) & (th <= hi), axis=-1)
    if limits.passive_cone_deg is not None:
        joints &= np.all(passive_angles(geometry, Ps, th) <= limits.passive_cone_deg, axis=-1)
    margins = (type1 >= limits.min_type1) & (type2 >= limits.min_type2) & (type1 > 0) & (type2 > 0)
    ok = reach & working & assembly & joints & margins
    nan = np.where(reach, 1.0, np.nan)
    return PoseCheck(ok, reach, type1 * nan, type2 * nan, working, assembly, joints)


def _model(geometry):
    """A built robot itself, or the drawing of a nominal robot (or a drawing)."""
    return _robot.as_built(geometry) or _robot.drawing_of(geometry)


def _type1(geometry, dth):
    """The type I measure min_i |J_theta,ii| / a (a built robot: each leg's own a_i)."""
    if isinstance(geometry, _robot.Robot):
        return np.min(np.abs(dth) / geometry.legs.a, axis=-1)
    return np.min(np.abs(dth), axis=-1) / geometry.a


def _reach(geometry) -> float:
    """a + b, or a built robot's largest a_i + b_i: the scale of FK(IK(P)) = P."""
    return geometry.reach if isinstance(geometry, _robot.Robot) else geometry.a + geometry.b


def _pose_map(geometry: Geometry, P, limits: Limits):
    """The compiled pose check of the validated points P (..., 3), flat: (status, measure,
    type1, type2, working, assembly, joints), each (n,)."""
    s_dth, s_det, n0 = _home_signs(geometry)
    th0 = ik(geometry, geometry.home)
    rng = limits.theta1_range_deg
    lo, hi = (0.0, 0.0) if rng is None else (float(np.radians(rng[0])), float(np.radians(rng[1])))
    cone = 0.0 if limits.passive_cone_deg is None else float(limits.passive_cone_deg)
    flat = np.ascontiguousarray(P.reshape(-1, 3), dtype=float)
    if isinstance(geometry, _robot.Robot):
        return _backend.kernels("robot").check_map(
            flat, _robot.leg_table(geometry), np.ascontiguousarray(s_dth, float), float(s_det),
            np.ascontiguousarray(n0, float), np.ascontiguousarray(th0, float), lo, hi, cone,
            rng is not None, limits.passive_cone_deg is not None)
    return _backend.kernels("singular").pose_map(
        flat, geometry.a, geometry.b, geometry.R, geometry.r, np.ascontiguousarray(s_dth, float),
        float(s_det), np.ascontiguousarray(n0, float), np.ascontiguousarray(th0, float), lo, hi,
        cone, rng is not None, limits.passive_cone_deg is not None)


def grid_measures(geometry: Geometry, points, *, backend: str = "auto"):
    """The normalised singularity measures ``(type1, type2)`` at ``points`` (..., 3), each
    of shape (...,), on either backend: :func:`deltalib.kinematics.singularity_measures`
    (numpy) or one compiled pass (numba).  A non-finite point raises
    :class:`~deltalib.errors.InputError`, a point outside W
    :class:`~deltalib.errors.UnreachableError`, naming its index, on both backends."""
    geometry = _model(geometry)
    if _backend.select(backend) == "numpy":
        return singularity_measures(geometry, points)
    P = as_points(points)
    status, measure, type1, type2, *_ = _pose_map(geometry, P, Limits())
    raise_first(status, P, geometry=geometry, measure=measure)
    return type1.reshape(P.shape[:-1]), type2.reshape(P.shape[:-1])


def usable_grid(geometry: Geometry, grid, limits: Limits = Limits()):
    """The usable points of a regular grid (nx, ny, nz, 3): ``(mask, check)``.

    ``mask`` (nx, ny, nz) marks the points that pass :func:`pose_check` and are connected
    (through 6-neighbours that pass) to the grid point nearest home; ``check`` is the
    :class:`PoseCheck` of every point.
    """
    from scipy import ndimage

    geometry = _model(geometry)
    grid = np.asarray(grid, float)
    if grid.ndim != 4 or grid.shape[-1] != 3:
        raise InputError(f"grid must have shape (nx, ny, nz, 3); got {grid.shape}")
    chk = pose_check(geometry, grid, limits)
    labels, _ = ndimage.label(chk.ok)
    d = np.linalg.norm(grid - geometry.home, axis=-1)
    idx = np.unravel_index(np.argmin(d), d.shape)
    lab = labels[idx]
    mask = (labels == lab) if lab > 0 else np.zeros(d.shape, bool)
    return mask, chk


class BoxUsable(NamedTuple):
    """Result of :func:`box_usable`.

    ``usable``: every grid point of the box passes :func:`pose_check`.  ``in_w``: every
    grid point is in W.  ``min_type1``, ``min_type2``: smallest measures over the grid
    (NaN when a point is outside W).  ``first_bad``: a failing point, or None; ``reason``:
    which test it fails ("outside W", "working mode", "assembly mode", "joint limits",
    "type I margin", "type II margin"), or "".
    """

    usable: bool
    in_w: bool
    min_type1: float
    min_type2: float
    first_bad: np.ndarray | None
    reason: str


def box_usable(geometry: Geometry, size, center=None, *, n=COARSE_GRID,
               limits: Limits = Limits(), backend: str = "auto",
               slab: int | None = None) -> BoxUsable:
    """Is the box W_P (edge lengths ``size``, about ``center``, default home) usable?

    Every point of an ``n`` grid over it (faces included) is tested by :func:`pose_check`
    (on ``backend``); since a sign change of J_theta,ii or det Jp between grid points
    needs a singularity, a fine enough grid with positive margins finds every crossing.
    The grid is generated and checked in slabs of about ``slab`` points (default
    :data:`deltalib.workspace.SLAB_POINTS`; :func:`deltalib.workspace.grid_slabs`), so that the memory does not grow with it;
    ``first_bad`` is the first failing point in the grid's order, as over the whole grid.
    """
    geometry = _model(geometry)
    center = geometry.home if center is None else center
    in_w, t1, t2, failed = True, math.inf, math.inf, None
    for _, pts in grid_slabs(box_axes(size, center, n), slab):
        chk = pose_check(geometry, pts, limits, backend=backend)
        in_w = in_w and bool(chk.reachable.all())
        if in_w:
            t1, t2 = min(t1, float(np.min(chk.type1))), min(t2, float(np.min(chk.type2)))
        if failed is None and not chk.ok.all():
            i = int(np.argmax(~chk.ok))
            failed = (chk, i, pts[i].copy())
        if failed is not None and not in_w:
            break  # the answer (not usable, not in W, measures NaN) cannot change
    if not in_w:
        t1 = t2 = float("nan")
    if failed is None:
        return BoxUsable(True, in_w, t1, t2, None, "")
    chk, i, point = failed
    if not chk.reachable[i]:
        reason = "outside W"
    elif not chk.working[i]:
        reason = "working mode"
    elif not chk.assembly[i]:
        reason = "assembly mode"
    elif not chk.joints[i]:
        reason = "joint limits"
    elif not chk.type1[i] >= limits.min_type1 or chk.type1[i] == 0:
        reason = "type I margin"
    else:
        reason = "type II margin"
    return BoxUsable(False, in_w, t1, t2, point, reason)


class RayProfile(NamedTuple):
    """Quantities along a ray from a centre to the boundary of W (:func:`ray_profile`),
    each of shape (n,).  ``s``: distance from the centre, length unit; ``fraction``: s
    over the boundary distance.  ``kappa_s`` (length^2 / k), ``eta_s``: stiffness
    indices (k = 1).  ``type1``, ``type2``: normalised singularity measures; ``det``: the
    signed det Jp.  ``k_leg``: the largest stiffness along a distal link,
    max_i n_i^T K n_i (k / length^2).  ``error``: the overall error of Algorithm 1 at
    ``eps_rad`` (length unit), NaN where a corner cannot assemble.
    """

    s: np.ndarray
    fraction: np.ndarray
    points: np.ndarray
    kappa_s: np.ndarray
    eta_s: np.ndarray
    type1: np.ndarray
    type2: np.ndarray
    det: np.ndarray
    k_leg: np.ndarray
    error: np.ndarray


def ray_profile(geometry: Geometry, center, direction, fraction, *, eps_rad: float = 1.09e-3) -> RayProfile:
    """kappa_s, eta_s, the error and both singularity measures along a ray of W.

    ``fraction`` (n,) in [0, 1]: positions as fractions of the distance from ``center`` to
    the boundary of W along ``direction`` (:func:`deltalib.accuracy.boundary_distance`).
    Evaluated on numpy, point by point, so that singular poses give inf / NaN instead of
    an error.
    """
    geometry = _model(geometry)
    c = np.asarray(center, float)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    f = np.asarray(fraction, float)
    sb = float(boundary_distance(geometry, c, d))
    s = f * sb
    P = c + s[:, None] * d
    theta1, reach = ik(geometry, P, invalid="nan")
    th = np.where(reach[:, None], theta1, 0.0)
    n, dth = jacobian_factors(geometry, np.where(reach[:, None], P, geometry.home), th)
    det = np.einsum("...k,...k->...", n[:, 0], np.cross(n[:, 1], n[:, 2]))
    # kappa_s = sigma_max(J)^2 and eta_s = (sigma_min(J) / sigma_max(J))^2 from the singular
    # values of J = Jp^-1 J_theta, which stay accurate as J_theta,ii -> 0 (type I), where
    # the eigenvalues of K = (J J^T)^-1 lose the small ones to rounding of the large.
    adj = np.stack([np.cross(n[:, 1], n[:, 2]), np.cross(n[:, 2], n[:, 0]), np.cross(n[:, 0], n[:, 1])], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        J = adj * (dth[:, None, :] / det[:, None, None])
        finite = np.all(np.isfinite(J), axis=(-2, -1))
        sv = np.linalg.svd(np.where(finite[:, None, None], J, 0.0), compute_uv=False)
        kappa = np.where(finite, sv[:, 0] ** 2, np.inf)
        eta = np.where(finite, (sv[:, -1] / sv[:, 0]) ** 2, 0.0)
        # n_i^T K n_i = sum_j (n_i . n_j)^2 / J_theta,jj^2
        k_leg = (np.einsum("nik,njk->nij", n, n) ** 2 / (dth * dth)[:, None, :]).sum(-1).max(-1)
    kappa = np.where(reach, kappa, np.nan)
    eta = np.where(reach, eta, np.nan)
    k_leg = np.where(reach, k_leg, np.nan)
    type1 = np.where(reach, _type1(geometry, dth), np.nan)
    type2 = np.where(reach, np.abs(det), np.nan)
    err = np.full(len(f), np.nan)
    regular = reach & (type1 > 1e-9) & (type2 > 1e-9)
    if regular.any():
        e, ok = geometric_error(geometry, P[regular], eps_rad, invalid="nan", backend="numpy")
        err[regular] = np.where(ok, e.overall, np.nan)
    return RayProfile(s, f, P, kappa, eta, type1, type2, np.where(reach, det, np.nan), k_leg, err)


def _fk_near(geometry: Geometry, theta, P0):
    """The FK solution nearer P0: :func:`deltalib.kinematics.fk`'s (larger z) or its mirror
    in the plane of the three sphere centres (eq. 2.19).  Returns ``(points, assembled)``;
    a built robot's: :func:`deltalib.robot.fk` with P0 as the reference."""
    if isinstance(geometry, _robot.Robot):
        return _robot.fk(geometry, theta, reference=P0, invalid="nan", backend="numpy")
    P, ok = fk(geometry, theta, invalid="nan")
    S = ((geometry.R - geometry.r) + geometry.a * np.cos(theta))[..., None] * E
    S[..., 2] = geometry.a * np.sin(theta)
    nrm = np.cross(S[..., 1, :] - S[..., 0, :], S[..., 2, :] - S[..., 0, :])
    nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    dist = np.einsum("...k,...k->...", P - S[..., 0, :], nrm)
    M = P - 2.0 * dist[..., None] * nrm
    use_m = np.linalg.norm(M - P0, axis=-1) < np.linalg.norm(P - P0, axis=-1)
    return np.where(use_m[..., None], M, P), ok


def input_box_type1(geometry: Geometry, point, eps_rad: float, *, n: int = 11):
    """Does the input box theta_0 +/- eps about P_0 contain a type I configuration?

    The condition under which the largest error over the box is said to be reached at a
    vertex (Briot and Bonev 2008): no type I configuration inside the input box (chapter 3
    checks the corner property against the whole box, :func:`deltalib.accuracy.box_maximum`:
    an empirical finding there, not a proof).  Tested on an
    n x n x n grid of the box (vertices included), in the assembly mode of P_0: a leg's
    J_theta,ii changing sign, or a box point that cannot assemble, means the box contains
    one.  Returns ``(contains, smallest type I measure over the grid)``.
    """
    geometry = _model(geometry)
    P0 = as_points(point, "point")
    s = np.linspace(-1.0, 1.0, int(n))
    grid = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    th = ik(geometry, P0) + float(eps_rad) * grid
    P, ok = _fk_near(geometry, th, P0)
    if not ok.all():
        return True, float("nan")
    _, dth = jacobian_factors(geometry, P, th)
    sg = np.sign(dth)
    return bool(np.any(sg != sg[0])), float(np.min(_type1(geometry, dth)))


def reject_unusable(members, size, center=None, *, n, limits: Limits, backend: str = "auto"):
    """Split a Pareto set into its usable members and the others: ``(kept, rejected)``.

    ``members``: objects with ``geometry`` and ``usable`` (:class:`deltalib.design.Member`:
    ``usable`` is :func:`box_usable` over the ``n`` grid of the box ``size`` about
    ``center``, default each member's home).  ``kept``: the usable members, in their
    order, and the members whose own steps failed (they carry their ``error``, and no
    selection takes them).  ``rejected``: one JSON-ready dict per other member, in their order: ``a``,
    ``b``, ``R``, ``r``, ``objectives`` (name -> value), ``min_type1`` and ``min_type2``
    over the grid (None when a grid point is outside W), ``reason`` (the first failing
    test of :func:`box_usable`: "outside W", "working mode", "assembly mode", "joint
    limits", "type I margin", "type II margin"), ``point`` (the first grid point that
    fails it, length unit) and ``detail`` (one line saying so with the numbers).  With no
    margin and no joint limit set every member is usable and nothing is evaluated.
    """
    kept, rejected = [], []
    for m in members:
        if m.usable or getattr(m, "error", None) is not None:
            # usable, or failed in a step of its own (it carries its error): kept as it is
            kept.append(m)
            continue
        us = box_usable(m.geometry, size, center, n=n, limits=limits, backend=backend)
        t1 = None if not np.isfinite(us.min_type1) else float(us.min_type1)
        t2 = None if not np.isfinite(us.min_type2) else float(us.min_type2)
        pt = None if us.first_bad is None else [float(v) for v in us.first_bad]
        if us.reason == "type I margin" and t1 is not None:
            detail = f"smallest type I measure {t1:.6g} < min_type1 = {limits.min_type1:g}"
        elif us.reason == "type II margin" and t2 is not None:
            detail = f"smallest type II measure {t2:.6g} < min_type2 = {limits.min_type2:g}"
        else:
            detail = f"{us.reason} at the grid point {pt}"
        g = m.geometry
        rejected.append({**g.as_dict(), "objectives": {k: float(v) for k, v in m.objectives.items()},
                         "min_type1": t1, "min_type2": t2, "reason": us.reason or "usable",
                         "point": pt, "detail": detail})
    return tuple(kept), tuple(rejected)
