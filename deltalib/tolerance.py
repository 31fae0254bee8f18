"""Manufacturing tolerances: the pose error of a robot built off its drawing.

The thesis designs for one error source, the actuators' angle error eps.  This module
adds the other one a built Delta has: link lengths and joint placements that differ from
the drawing while the controller keeps the nominal model.

**Model.**  Leg i = 1, 2, 3 is built with its own lengths a_i, b_i, R_i, r_i and with the
base joint A_i (the joint and its axis) rotated about z by dphi_i from its nominal angle
phi_i; the platform joints stay at their nominal angles.  The deviations from the nominal
geometry form the vector ``q`` of :data:`PARAMETERS` (18 entries, in this order):

    q = (da_1..3, db_1..3, dR_1..3, dr_1..3, dphi_1..3, dtheta_1..3)

where dtheta_i is the actuator error of the thesis (Algorithm 1).  The controller
commands theta = IK_nominal(P); the built robot goes to FK_built(theta + dtheta), and the
pose error is

    e(P, q) = FK_built(IK_nominal(P) + dtheta; a_i, b_i, R_i, r_i, dphi_i) - P.

Leg i's sphere centre is S_i = (R_i + a_i cos theta_i) e_i + a_i sin theta_i z - r_i E_i,
with e_i the built direction of A_i (E_i rotated by dphi_i) and E_i the nominal one, and
its radius is b_i.  FK_built is the three-sphere intersection with unequal radii, in the
assembly mode of the commanded point (of the two mirror-image intersections, the one on
the commanded point's side of the plane of the centres, as :mod:`deltalib.accuracy`).

**Tolerances.**  A tolerance vector ``tol`` (18,) bounds each deviation: |q_j| <= tol_j.
:func:`tolerance_vector` builds the usual one: T on the twelve lengths, A on the three
angles, eps on the three actuators.

**Estimators** of the largest |e_x|, |e_y|, |e_z| and |e| over the tolerance box:

* :func:`linear` -- first order, from the analytic sensitivity de/dq (:func:`sensitivity`);
* :func:`worst_case` -- exact over the box up to the vertex property (the first-order
  vertices, refined by a vertex ascent; full enumeration and bounded optimisation are
  there to check it);
* :func:`monte_carlo` -- N seeded samples, uniform or truncated normal (sigma = tol / 3);
* :func:`certified` -- a guaranteed upper bound by interval analysis (codac), at a point
  or over a box W_P.

Every leg parameter acts on the pose through one scalar, the change l_i of leg i's
"effective distal length" along the unit vector n_i of B_iC_i: to first order
e = Jp^-1 l with l_i = sum_j k_ij q_ij (see :func:`leg_factors`).  That structure makes
the first-order maxima exact over 8 sign patterns instead of 2^15 vertices.

:func:`allowable_length` is the manufacturing Level 2: the largest uniform length
tolerance T_d meeting accuracy targets over W_P (Brent's method), and :func:`tradeoff`
gives T_d against the actuator error eps.

The per-point arithmetic lives in small functions on raw arrays (``_built_centres``,
``_three_spheres``, ``_leg_sensitivity``) so that compiled kernels can replace them.
Lengths are in the geometry's unit, angles in radians.
"""

from __future__ import annotations

import heapq
import math
import time
from itertools import product
from typing import NamedTuple

import numpy as np
from scipy import optimize

from . import backend as _backend
from . import budget as _budget
from . import casestudy, interrupt
from .errors import AssemblyError, DeltaError, InputError, SingularityError, UnreachableError
from .geometry import E, Geometry, as_points, check_unscaled
from .kinematics import ik
from .workspace import box_corners, box_grid

__all__ = [
    "PARAMETERS",
    "LEG",
    "KIND",
    "N_PARAMETERS",
    "DEFAULT_GRID",
    "AUTO_MIN_WORK",
    "QUANTILES",
    "Estimate",
    "WorstCase",
    "MonteCarlo",
    "Certificate",
    "Allowable",
    "tolerance_vector",
    "built_fk",
    "built_joints",
    "pose_error",
    "sensitivity",
    "leg_factors",
    "linear",
    "worst_case",
    "monte_carlo",
    "certified",
    "workspace_estimates",
    "allowable_length",
    "tradeoff",
    "sample_deviations",
]

#: Names of the 18 deviations of q, in order.
PARAMETERS = tuple(f"{k}_{i}" for k in ("a", "b", "R", "r", "phi", "theta") for i in (1, 2, 3))
N_PARAMETERS = len(PARAMETERS)
#: Leg (0, 1, 2) and kind (0 a, 1 b, 2 R, 3 r, 4 phi, 5 theta) of each deviation of q.
LEG = np.tile(np.arange(3), 6)
KIND = np.repeat(np.arange(6), 3)
#: Default grid of W_P for the tolerance estimators (the thesis's 80 x 80 x 40 is an option).
DEFAULT_GRID = (11, 11, 9)
#: Quantiles the Monte Carlo estimator reports.
QUANTILES = (0.5, 0.9, 0.99)
#: Sign patterns of the three legs' effective length changes.
LEG_SIGNS = np.array(list(product((1.0, -1.0), repeat=3)))
_Z = np.array([0.0, 0.0, 1.0])
#: Unit vectors perpendicular to E in the base plane (d e_i / d phi_i).
_EP = np.stack([-E[:, 1], E[:, 0], np.zeros(3)], axis=1)
_DISTRIBUTIONS = ("uniform", "normal")
_METHODS = ("vertex", "enumerate", "optimize")


class Estimate(NamedTuple):
    """Largest errors |e_x|, |e_y|, |e_z| and |e|, each of shape (...,), length unit."""

    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    overall: np.ndarray

    def as_dict(self) -> dict:
        """The four values as floats (for one point or a reduced workspace)."""
        return {k: float(v) for k, v in zip(self._fields, self)}

    def array(self) -> np.ndarray:
        """Stacked (..., 4) array dx, dy, dz, overall."""
        return np.stack([np.asarray(v, float) for v in self], axis=-1)


class WorstCase(NamedTuple):
    """Result of :func:`worst_case`: ``estimate`` (the maxima) and ``deviation`` (..., 4, 18),
    the deviation vector q at which each of dx, dy, dz, overall is reached."""

    estimate: Estimate
    deviation: np.ndarray


class MonteCarlo(NamedTuple):
    """Result of :func:`monte_carlo`.

    ``estimate``: the largest sampled errors; ``quantiles``: {0.5, 0.9, 0.99 ->
    :class:`Estimate`} of |e_x|, |e_y|, |e_z|, |e| over the samples; ``samples``: N.
    """

    estimate: Estimate
    quantiles: dict
    samples: int


class Certificate(NamedTuple):
    """Result of :func:`certified`.

    ``upper``: guaranteed upper bounds (dx, dy, dz, overall) over every point of the
    region and every deviation of the tolerance box.  ``lower``: the largest errors
    actually found (:func:`worst_case` at the sub-box centres and corners), so the true
    maxima lie in [lower, upper].  ``n_boxes``: sub-boxes of the region evaluated;
    ``converged``: every bound within ``rtol`` of ``lower``; ``seconds``: wall time.
    """

    upper: Estimate
    lower: Estimate
    n_boxes: int
    converged: bool
    seconds: float


class Allowable(NamedTuple):
    """Result of :func:`allowable_length`.

    ``tol_length``: T_d, the largest uniform length tolerance for which the worst-case
    errors over the grid of W_P meet every target.  ``axis``: the axis that sets it;
    ``roots``: T at which each axis meets its target (None when it never binds below
    ``upper``); ``errors``: worst-case dx, dy, dz over the grid at T_d.
    """

    tol_length: float
    axis: str
    roots: tuple
    errors: tuple


# --------------------------------------------------------------------------- validation


def tolerance_vector(tol_length: float, tol_angle_rad: float = 0.0, eps_rad: float = 0.0) -> np.ndarray:
    """The tolerance vector (18,): ``tol_length`` on the 12 lengths (length unit),
    ``tol_angle_rad`` on the 3 base-joint angles and ``eps_rad`` on the 3 actuators (radians)."""
    out = []
    for name, v in (("tol_length", tol_length), ("tol_angle_rad", tol_angle_rad), ("eps_rad", eps_rad)):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{name}={v!r} is not a number") from None
        if not math.isfinite(fv) or fv < 0.0:
            raise InputError(f"{name}={v!r} must be finite and non-negative")
        out.append(fv)
    T, A, eps = out
    if A >= math.pi / 2 or eps >= math.pi / 2:
        raise InputError(f"angle tolerances must be below pi/2 rad; got tol_angle_rad={A!r}, eps_rad={eps!r}")
    return np.concatenate([np.full(12, T), np.full(3, A), np.full(3, eps)])


def _check_tol(geometry: Geometry, tol) -> np.ndarray:
    check_unscaled(geometry, "the tolerance model")
    try:
        t = np.asarray(tol, float)
    except (TypeError, ValueError):
        raise InputError(f"tolerances must be numbers; got {tol!r:.80}") from None
    if t.shape != (N_PARAMETERS,):
        raise InputError(f"tolerances must be a vector of {N_PARAMETERS} values ({', '.join(PARAMETERS)}); "
                         f"got shape {t.shape}")
    bad = ~np.isfinite(t) | (t < 0.0)
    if bad.any():
        j = int(np.argmax(bad))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {t[j]!r} must be finite and non-negative")
    nominal = np.repeat([geometry.a, geometry.b, geometry.R, geometry.r], 3)
    too_big = t[:12] >= nominal
    if too_big.any():
        j = int(np.argmax(too_big))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {t[j]:g} is not smaller than "
                         f"its nominal length {nominal[j]:g}")
    if np.any(t[12:] >= math.pi / 2):
        j = 12 + int(np.argmax(t[12:] >= math.pi / 2))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {t[j]:g} rad must be below pi/2")
    return t


def _check_deviation(deviation) -> np.ndarray:
    q = np.asarray(deviation, float)
    if q.ndim == 0 or q.shape[-1] != N_PARAMETERS:
        raise InputError(f"deviation must have shape (..., {N_PARAMETERS}) ({', '.join(PARAMETERS)}); "
                         f"got shape {q.shape}")
    bad = ~np.isfinite(q)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"deviation contains NaN or inf at index {idx} ({PARAMETERS[idx[-1]]})")
    return q


def _nominal(geometry: Geometry) -> np.ndarray:
    return np.array([geometry.a, geometry.b, geometry.R, geometry.r])


#: Built robots per call from which ``backend="auto"`` takes the compiled path: below it
#: the numpy path is as fast and needs no compilation.
AUTO_MIN_WORK = 2_000_000


def _resolve(name: str, work: float = math.inf) -> str:
    """``"numpy"`` or ``"numba"`` for ``name`` in auto / numpy / numba
    (:func:`deltalib.backend.select`), except that ``"auto"`` takes numba only when the call
    evaluates at least :data:`AUTO_MIN_WORK` built robots (``work``).  The compiled kernels
    are :mod:`deltalib.kernels.tolerance`."""
    chosen = _backend.select(name)
    return "numpy" if name == "auto" and work < AUTO_MIN_WORK else chosen


# --------------------------------------------------------------------------- raw arithmetic


def _built_legs(nominal, q):
    """Per-leg built parameters from the deviations q (..., 18): a, b, R, r, dphi, dtheta (..., 3)."""
    a, b, R, r = nominal
    return (a + q[..., 0:3], b + q[..., 3:6], R + q[..., 6:9], r + q[..., 9:12],
            q[..., 12:15], q[..., 15:18])


def _built_centres(nominal, theta, q):
    """Sphere centres S_i (..., 3, 3) and radii b_i (..., 3) of the built robot at
    commanded angles ``theta`` (..., 3), plus the pieces the sensitivity needs."""
    a, b, R, r, dphi, dth = _built_legs(nominal, q)
    th = theta + dth
    c, s = np.cos(dphi), np.sin(dphi)
    e = c[..., None] * E + s[..., None] * _EP        # built directions of A_i
    ep = -s[..., None] * E + c[..., None] * _EP      # d e_i / d phi_i
    ct, st = np.cos(th), np.sin(th)
    radial = R + a * ct
    S = radial[..., None] * e - r[..., None] * E
    S[..., 2] += a * st
    return S, b, (a, R, ct, st, e, ep, radial)


def _three_spheres(S, radii, reference):
    """Intersection of the spheres |P - S_i| = radii_i (unequal radii) on the side of the
    plane of the centres where ``reference`` lies (``None``: the larger z).

    Returns (P, ok) with P (..., 3); ok is False where the spheres do not meet or the
    centres are collinear."""
    n2 = S[..., 1, :] - S[..., 0, :]
    n3 = S[..., 2, :] - S[..., 0, :]
    d = np.cross(n2, n3)
    dd = np.einsum("...k,...k->...", d, d)
    b1sq = radii[..., 0] ** 2
    c2 = 0.5 * (np.einsum("...k,...k->...", n2, n2) + b1sq - radii[..., 1] ** 2)
    c3 = 0.5 * (np.einsum("...k,...k->...", n3, n3) + b1sq - radii[..., 2] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        Q = (c2[..., None] * np.cross(n3, d) + c3[..., None] * np.cross(d, n2)) / dd[..., None]
        h2 = (b1sq - np.einsum("...k,...k->...", Q, Q)) / dd
    scale = np.max(np.abs(S), axis=(-1, -2)) ** 4 + 1e-300
    ok = (dd > 1e-24 * scale) & (h2 >= 0.0)
    if reference is None:
        sign = np.where(d[..., 2] >= 0.0, 1.0, -1.0)
    else:
        side = np.einsum("...k,...k->...", reference - S[..., 0, :] - Q, d)
        sign = np.where(side >= 0.0, 1.0, -1.0)
    P = S[..., 0, :] + Q + (sign * np.sqrt(np.maximum(h2, 0.0)))[..., None] * d
    return P, ok


def _leg_sensitivity(nominal, P, theta, q):
    """Jp^-1 (..., 3, 3) and the leg factors k (..., 3 legs, 6 kinds) at a built pose.

    With n_i = (P - S_i) / b_i, differentiating |P - S_i|^2 = b_i^2 gives
    n_i . dP = n_i . dS_i + db_i = l_i, so dP = Jp^-1 l (Jp has rows n_i) and
    l_i = sum over the kinds of k_i,kind dq_i,kind with
    k_a = n.(cos th e + sin th z), k_b = 1, k_R = n.e, k_r = -n.E,
    k_phi = (R + a cos th) n.e', k_theta = a n.(-sin th e + cos th z).
    Also returns det Jp (...,)."""
    S, b, (a, R, ct, st, e, ep, radial) = _built_centres(nominal, theta, q)
    n = (P[..., None, :] - S) / b[..., None]
    ne = np.einsum("...ik,...ik->...i", n, e)
    nz = n[..., 2]
    k = np.stack([
        ct * ne + st * nz,
        np.ones_like(ne),
        ne,
        -np.einsum("...ik,ik->...i", n, E),
        radial * np.einsum("...ik,...ik->...i", n, ep),
        a * (-st * ne + ct * nz),
    ], axis=-1)
    c0 = np.cross(n[..., 1, :], n[..., 2, :])
    c1 = np.cross(n[..., 2, :], n[..., 0, :])
    c2 = np.cross(n[..., 0, :], n[..., 1, :])
    det = np.einsum("...k,...k->...", n[..., 0, :], c0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Jinv = np.stack([c0, c1, c2], axis=-1) / det[..., None, None]
    return Jinv, k, det


def _sens_matrix(Jinv, k):
    """de/dq (..., 3, 18) from Jp^-1 and the leg factors: column j is Jp^-1[:, leg j] k[leg j, kind j]."""
    return Jinv[..., :, LEG] * k[..., LEG, KIND][..., None, :]


# --------------------------------------------------------------------------- the model


def _nominal_angles(geometry, P):
    return ik(geometry, P)  # UnreachableError names the point


def _raise_assembly(ok, P, q, geometry):
    bad = ~np.asarray(ok)
    idx = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
    where = f" at index {idx}" if idx else ""
    qq = np.broadcast_to(q, bad.shape + (N_PARAMETERS,))[idx]
    worst = int(np.argmax(np.abs(qq)))
    raise AssemblyError(
        f"the robot built with deviations q{where} (largest: {PARAMETERS[worst]} = {qq[worst]:.6g}) "
        f"cannot assemble near the point {np.broadcast_to(P, bad.shape + (3,))[idx].tolist()} "
        f"of {geometry}: the legs' spheres do not meet")


def built_fk(geometry: Geometry, theta, deviation, *, reference=None, invalid: str = "raise"):
    """Forward kinematics of the built robot (unequal legs, rotated base joints).

    Parameters
    ----------
    theta : array_like (..., 3)
        Commanded actuated angles, radians (the actuator errors dtheta of ``deviation``
        are added to them).
    deviation : array_like (..., 18)
        Deviations q (:data:`PARAMETERS`), broadcast against ``theta``.
    reference : array_like (..., 3), optional
        A point on the side of the plane of the sphere centres whose intersection is
        wanted (the commanded point); default: the larger z, as
        :func:`deltalib.kinematics.fk`.
    invalid : {"raise", "nan"}
        ``"nan"`` returns ``(points, ok)`` with NaN where the built legs cannot close.
    """
    if invalid not in ("raise", "nan"):
        raise DeltaError(f"invalid={invalid!r}: choose 'raise' or 'nan'")
    th = np.asarray(theta, float)
    if th.ndim == 0 or th.shape[-1] != 3 or not np.all(np.isfinite(th)):
        raise InputError(f"theta must be finite with shape (..., 3); got {np.asarray(theta).tolist()!r:.80}")
    q = _check_deviation(deviation)
    S, b, _ = _built_centres(_nominal(geometry), th, q)
    ref = None if reference is None else as_points(reference, "reference")
    P, ok = _three_spheres(S, b, ref)
    if invalid == "raise":
        if not ok.all():
            _raise_assembly(ok, np.zeros(3) if ref is None else ref, q, geometry)
        return P
    return np.where(ok[..., None], P, np.nan), ok


def built_joints(geometry: Geometry, point, deviation) -> dict:
    """Joint positions of the built robot commanded to ``point`` (one point (3,), one
    deviation (18,)), for drawing: ``A``, ``B``, ``C`` (3 legs, 3) and ``P`` (3,), where it
    actually goes (FK_built of the nominal IK).  Length unit."""
    P0 = as_points(point, "point")
    q = _check_deviation(deviation)
    if P0.shape != (3,) or q.shape != (N_PARAMETERS,):
        raise InputError(f"built_joints takes one point and one deviation vector; got shapes {P0.shape}, {q.shape}")
    theta = _nominal_angles(geometry, P0)
    P = P0 + _error_raw(geometry, P0, theta, q)
    a, b, R, r, dphi, dth = _built_legs(_nominal(geometry), q)
    th = theta + dth
    e = np.cos(dphi)[:, None] * E + np.sin(dphi)[:, None] * _EP
    A = R[:, None] * e
    B = A + a[:, None] * (np.cos(th)[:, None] * e + np.sin(th)[:, None] * _Z)
    C = P + r[:, None] * E
    return {"A": A, "B": B, "C": C, "P": P}


def pose_error(geometry: Geometry, points, deviation, *, invalid: str = "raise"):
    """Pose error e = FK_built(IK_nominal(P) + dtheta) - P, shape (..., 3), length unit.

    ``points`` (..., 3) and ``deviation`` (..., 18) broadcast against each other.
    An unreachable point raises :class:`UnreachableError`; a built robot that cannot
    assemble raises :class:`AssemblyError` (``invalid="nan"``: returns ``(e, ok)``).
    """
    P = as_points(points)
    q = _check_deviation(deviation)
    theta = _nominal_angles(geometry, P)
    return _error_raw(geometry, P, theta, q, invalid=invalid)


def _error_raw(geometry, P, theta, q, *, invalid="raise"):
    S, b, _ = _built_centres(_nominal(geometry), theta, q)
    Pb, ok = _three_spheres(S, b, P)
    e = Pb - P
    if invalid == "raise":
        if not ok.all():
            _raise_assembly(ok, P, q, geometry)
        return e
    return np.where(ok[..., None], e, np.nan), ok


def leg_factors(geometry: Geometry, points, deviation=None):
    """``(Jinv, k)``: Jp^-1 (..., 3, 3) and the leg factors k (..., 3, 6) of
    :func:`_leg_sensitivity` at the built pose (nominal pose when ``deviation`` is None).

    To first order, e = Jinv l with l_i = sum_kind k[i, kind] q[kind, i]: every parameter
    of leg i moves the platform along the same column of Jp^-1.  k is dimensionless for
    the lengths and a length per radian for phi and theta."""
    P = as_points(points)
    theta = _nominal_angles(geometry, P)
    if deviation is None:
        q = np.zeros(P.shape[:-1] + (N_PARAMETERS,))
        Pb = P
    else:
        q = _check_deviation(deviation)
        Pb = P + _error_raw(geometry, P, theta, q)
    Jinv, k, det = _leg_sensitivity(_nominal(geometry), Pb, np.broadcast_to(theta, Pb.shape), q)
    _check_regular(geometry, det, Pb)
    return Jinv, k


def _check_regular(geometry, det, P):
    bad = ~(np.abs(det) > 1e-9)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
        where = f" at index {idx}" if idx else ""
        raise SingularityError(f"point {np.broadcast_to(P, bad.shape + (3,))[idx].tolist()}{where} is at a "
                               f"type II singularity of {geometry} (det Jp = {float(det[idx]):.3g})")


def sensitivity(geometry: Geometry, points, deviation=None) -> np.ndarray:
    """The sensitivity matrix de/dq, shape (..., 3, 18), analytically (implicit function
    theorem on the three loop closures), at the built pose with deviations ``deviation``
    (default: the nominal robot).  Columns follow :data:`PARAMETERS`; units: length per
    length for the lengths, length per radian for the angles."""
    Jinv, k = leg_factors(geometry, points, deviation)
    return _sens_matrix(Jinv, k)


# --------------------------------------------------------------------------- estimators


def _first_order(Jinv, k, tol):
    """Linear estimate from Jp^-1 and the leg factors: (dx, dy, dz, overall) (..., 4) and
    the leg budgets sigma_i = sum |k_ij| tol_j (..., 3)."""
    sigma = np.einsum("...ij,ji->...i", np.abs(k), tol.reshape(6, 3))
    per_axis = np.einsum("...ki,...i->...k", np.abs(Jinv), sigma)
    moves = np.einsum("...ki,si,...i->...sk", Jinv, LEG_SIGNS, sigma)
    overall = np.sqrt(np.einsum("...sk,...sk->...s", moves, moves)).max(axis=-1)
    return np.concatenate([per_axis, overall[..., None]], axis=-1), sigma


def linear(geometry: Geometry, points, tol) -> Estimate:
    """First-order (Jacobian) estimate of the largest errors over the tolerance box.

    Per axis, dx_k = sum_j |de_k/dq_j| tol_j, the maximum of the linearised error over the
    box.  Overall, the maximum of |linearised e| over the box, which sits at one of the
    8 vertices given by the legs' signs (the linearised error is Jp^-1 l with each l_i
    in [-sigma_i, sigma_i]).  Exact as tol -> 0; no promise otherwise.
    """
    t = _check_tol(geometry, tol)
    Jinv, k = leg_factors(geometry, points)
    est, _ = _first_order(Jinv, k, t)
    return Estimate(*np.moveaxis(est, -1, 0))


def _objectives(e):
    """(..., 4): |e_x|, |e_y|, |e_z|, |e| of errors e (..., 3)."""
    return np.concatenate([np.abs(e), np.sqrt(np.einsum("...k,...k->...", e, e))[..., None]], axis=-1)


def _vertex_candidates(k, tol):
    """The 8 first-order vertices (..., 8, 18): q_j = s_leg(j) sign(k_j) tol_j."""
    sk = np.where(k[..., LEG, KIND] >= 0.0, 1.0, -1.0)  # (..., 18)
    return LEG_SIGNS[:, LEG] * (sk * tol)[..., None, :]


def _eval_objectives(geometry, P, theta, q, backend="numpy"):
    """Objectives (n, K, 4) at deviations q (n, K, 18) or (K, 18) for points P (n, 3)."""
    if backend == "numba":
        errors = _backend.kernels("tolerance").errors

        Q = np.ascontiguousarray(q if q.ndim == 3 else q[None], dtype=float)
        e, ok = errors(_nominal(geometry), np.ascontiguousarray(P, float), np.ascontiguousarray(theta, float), Q)
        if not ok.all():
            _raise_assembly(ok, P[:, None, :], q, geometry)
        return _objectives(e)
    e = _error_raw(geometry, P[..., None, :], theta[..., None, :], q)
    return _objectives(e)


def _chunks(n, per_point, budget=2_000_000):
    step = max(1, budget // max(per_point, 1))
    for s in range(0, n, step):
        yield slice(s, min(n, s + step))


def worst_case(geometry: Geometry, points, tol, *, method: str = "vertex", refine: bool = True,
               backend: str = "auto") -> WorstCase:
    """Largest errors over the whole tolerance box |q_j| <= tol_j (nonlinear model).

    ``method``:

    * ``"vertex"`` (default): the errors at the 8 first-order vertices (each leg's
      parameters at the ends of their tolerances that push its effective length the same
      way), then, with ``refine``, an ascent over the vertices of the box: from the two
      best of them for each objective, flip the single deviation that increases the
      objective most, until none does.  Exact when the maximum is at a vertex and the ascent finds
      it, which the tolerance chapter checks against ``"enumerate"`` and ``"optimize"``.
    * ``"enumerate"``: every vertex of the box (2^m for the m non-zero tolerances;
      m <= 18), exact among vertices.
    * ``"optimize"``: ``"vertex"`` followed by a bounded local maximisation (L-BFGS-B with
      the analytic gradient) over the continuous box for each objective; never below
      ``"vertex"``.

    ``backend``: ``"numpy"`` (the reference), ``"numba"`` (the error evaluations in the
    compiled kernels of :mod:`deltalib.kernels.tolerance`), ``"auto"`` (numba when
    installed and the call is large, :data:`AUTO_MIN_WORK`); same results to rounding.

    Returns a :class:`WorstCase` (maxima (...,) and the maximising deviations (..., 4, 18)).
    """
    if method not in _METHODS:
        raise DeltaError(f"method={method!r}: choose one of {', '.join(map(repr, _METHODS))}")
    t = _check_tol(geometry, tol)
    P0 = as_points(points)
    m_active = int(np.count_nonzero(t))
    per_point = 2.0**m_active if method == "enumerate" else 8 + 16 * m_active
    bk = _resolve(backend, per_point * P0[..., 0].size)
    shape = P0.shape[:-1]
    P = P0.reshape(-1, 3)
    theta = _nominal_angles(geometry, P)
    active = np.flatnonzero(t > 0.0)
    best = np.zeros((len(P), 4))
    arg = np.zeros((len(P), 4, N_PARAMETERS))
    if len(active) == 0:
        return WorstCase(Estimate(*(np.zeros(shape) for _ in range(4))), arg.reshape(shape + (4, N_PARAMETERS)))
    if method == "enumerate":
        m = len(active)
        verts = np.zeros((2**m, N_PARAMETERS))
        verts[:, active] = np.array(list(product((1.0, -1.0), repeat=m))) * t[active]
        for sl in _chunks(len(P), 2**m):
            vals = _eval_objectives(geometry, P[sl], theta[sl], verts, bk)  # (n, V, 4)
            i = vals.argmax(axis=1)
            best[sl] = np.take_along_axis(vals, i[:, None, :], axis=1)[:, 0]
            arg[sl] = verts[i]
    else:
        for sl in _chunks(len(P), 8 + 8 * len(active)):
            b_, a_ = _vertex_search(geometry, P[sl], theta[sl], t, active, refine, bk)
            best[sl], arg[sl] = b_, a_
        if method == "optimize":
            for n_ in range(len(P)):
                for o in range(4):
                    val, q = _local_max(geometry, P[n_], theta[n_], t, active, arg[n_, o], o)
                    if val > best[n_, o]:
                        best[n_, o], arg[n_, o] = val, q
    est = Estimate(*(best[:, o].reshape(shape) for o in range(4)))
    return WorstCase(est, arg.reshape(shape + (4, N_PARAMETERS)))


def _vertex_search(geometry, P, theta, t, active, refine, bk="numpy"):
    Jinv, k, det = _leg_sensitivity(_nominal(geometry), P, theta, np.zeros((len(P), N_PARAMETERS)))
    _check_regular(geometry, det, P)
    cand = _vertex_candidates(k, t)  # (n, 8, 18)
    vals = _eval_objectives(geometry, P, theta, cand, bk)  # (n, 8, 4)
    i = vals.argmax(axis=1)  # (n, 4)
    best = np.take_along_axis(vals, i[:, None, :], axis=1)[:, 0]
    arg = np.take_along_axis(cand, i[:, :, None], axis=1)  # (n, 4, 18)
    if not refine:
        return best, arg
    flip = np.ones((len(active), N_PARAMETERS))
    flip[np.arange(len(active)), active] = -1.0
    # ascend from the two best first-order vertices of each objective (for a per-axis
    # objective they are typically the mirror pair +e_k / -e_k, whose second-order terms
    # differ; a single-flip ascent cannot pass from one to the other)
    order = np.argsort(-vals, axis=1)  # (n, 8, 4)
    rows = np.arange(len(P))
    for o in range(4):
        for start in range(2):
            cur = cand[rows, order[:, start, o]].copy()
            val = vals[rows, order[:, start, o], o].copy()
            todo = rows.copy()
            for _ in range(len(active)):
                trial = cur[todo, None, :] * flip  # (n', m, 18)
                v = _eval_objectives(geometry, P[todo], theta[todo], trial, bk)[..., o]  # (n', m)
                j = v.argmax(axis=1)
                gain = v[np.arange(len(todo)), j]
                up = gain > val[todo] * (1.0 + 1e-13) + 1e-300
                if not up.any():
                    break
                sel = todo[up]
                cur[sel] = trial[up, j[up]]
                val[sel] = gain[up]
                todo = sel
            better = val > best[:, o]
            arg[better, o], best[better, o] = cur[better], val[better]
    return best, arg


def _local_max(geometry, P, theta, t, active, start, o):
    """Bounded maximisation of objective o over the box, from ``start`` (18,)."""
    scale = t[active]

    def fun(u):
        q = np.zeros(N_PARAMETERS)
        q[active] = u * scale
        e, ok = _error_raw(geometry, P, theta, q, invalid="nan")
        if not ok:
            return 0.0, np.zeros_like(u)
        Jinv, k, _ = _leg_sensitivity(_nominal(geometry), P + e, theta, q)
        Sm = _sens_matrix(Jinv, k)[:, active] * scale  # de/du
        if o < 3:
            val, grad = abs(e[o]), np.sign(e[o]) * Sm[o]
        else:
            val = float(np.sqrt(e @ e))
            grad = (e @ Sm) / max(val, 1e-300)
        return -val, -grad

    res = optimize.minimize(fun, start[active] / scale, jac=True, method="L-BFGS-B",
                            bounds=[(-1.0, 1.0)] * len(active))
    q = np.zeros(N_PARAMETERS)
    q[active] = np.clip(res.x, -1.0, 1.0) * scale
    return -float(fun(res.x)[0]), q


def sample_deviations(tol, samples: int, *, seed=0, distribution: str = "uniform") -> np.ndarray:
    """``samples`` deviation vectors (samples, 18) within the tolerance box, seeded.

    ``"uniform"``: each q_j uniform in [-tol_j, tol_j].  ``"normal"``: each q_j normal with
    sigma_j = tol_j / 3, truncated at +/- tol_j (redrawn outside)."""
    if distribution not in _DISTRIBUTIONS:
        raise InputError(f"distribution={distribution!r}: choose 'uniform' or 'normal'")
    if int(samples) != samples or int(samples) < 1:
        raise InputError(f"samples={samples!r} must be a positive integer")
    t = np.asarray(tol, float)
    rng = np.random.default_rng(seed)
    n = int(samples)
    if distribution == "uniform":
        u = rng.uniform(-1.0, 1.0, (n, len(t)))
    else:
        u = rng.normal(0.0, 1.0 / 3.0, (n, len(t)))
        out = np.abs(u) > 1.0
        while out.any():
            u[out] = rng.normal(0.0, 1.0 / 3.0, int(out.sum()))
            out = np.abs(u) > 1.0
    return u * t


def monte_carlo(geometry: Geometry, points, tol, *, samples: int = 1000, seed=0,
                distribution: str = "uniform", backend: str = "auto") -> MonteCarlo:
    """Monte Carlo estimate: the errors of ``samples`` built robots drawn within the
    tolerance box (:func:`sample_deviations`, the same draws at every point), per point:
    the largest sampled |e_x|, |e_y|, |e_z|, |e| and their quantiles :data:`QUANTILES`.
    The maximum is a lower bound of the worst case; the quantiles say how likely large
    errors are.  ``backend`` as in :func:`worst_case`; the compiled path reduces in the
    kernel (no n x N array of errors)."""
    t = _check_tol(geometry, tol)
    # per sample: the draws, their cosines and sines, a row of errors per thread (~2.5 kB)
    _budget.check_grid("the Monte Carlo", int(samples) if isinstance(samples, (int, np.integer)) and samples > 0
                       else 1, 2500, unit="samples")
    q = sample_deviations(t, samples, seed=seed, distribution=distribution)
    P0 = as_points(points)
    bk = _resolve(backend, float(len(q)) * P0[..., 0].size)
    shape = P0.shape[:-1]
    P = P0.reshape(-1, 3)
    theta = _nominal_angles(geometry, P)
    mx = np.zeros((len(P), 4))
    qs = np.zeros((len(QUANTILES), len(P), 4))
    if bk == "numba":
        mc_reduce = _backend.kernels("tolerance").mc_reduce

        mx, qs, ok = mc_reduce(_nominal(geometry), np.ascontiguousarray(P), np.ascontiguousarray(theta, float),
                               np.ascontiguousarray(q), np.array(QUANTILES))
        if not ok.all():
            i = int(np.argmin(ok))
            _error_raw(geometry, P[i:i + 1, None, :], theta[i:i + 1, None, :], q)  # raises by name
    else:
        for sl in _chunks(len(P), len(q)):
            vals = _eval_objectives(geometry, P[sl], theta[sl], q)  # (n, N, 4)
            mx[sl] = vals.max(axis=1)
            qs[:, sl] = np.quantile(vals, QUANTILES, axis=1)
    est = Estimate(*(mx[:, o].reshape(shape) for o in range(4)))
    quant = {p: Estimate(*(qs[i, :, o].reshape(shape) for o in range(4))) for i, p in enumerate(QUANTILES)}
    return MonteCarlo(est, quant, len(q))


# --------------------------------------------------------------------------- certified


def _interval_sensitivity(geometry: Geometry):
    """codac functions of (x, y, z, theta_1..3, q_1..15): Jp^-1 row by row (9), and the
    leg factors k (3 x 5, split 10 + 5), without their b column (k_b = 1 exactly).

    The expressions of :func:`_leg_sensitivity` with P, theta (the actual actuated angles)
    and the 15 geometric deviations as independent variables: at a built pose it is the
    sensitivity there; its enclosure over a box contains it at every pose in the box."""
    from .interval import require_codac

    c = require_codac()
    a0, b0, R0, r0 = (c.Interval(v) for v in _nominal(geometry))
    s3 = c.sqrt(c.Interval(3.0)) / 2.0
    legs = [(c.Interval(1.0), c.Interval(0.0)), (c.Interval(-0.5), s3), (c.Interval(-0.5), -s3)]
    Y = c.VectorVar(21)
    n, ks = [], []
    for i, (ci, si) in enumerate(legs):
        a, b, R, r = a0 + Y[6 + i], b0 + Y[9 + i], R0 + Y[12 + i], r0 + Y[15 + i]
        cp, sp = c.cos(Y[18 + i]), c.sin(Y[18 + i])
        ex, ey = cp * ci - sp * si, cp * si + sp * ci        # e_i = E_i rotated by dphi_i
        px, py = -sp * ci - cp * si, -sp * si + cp * ci      # d e_i / d phi_i
        ct, st = c.cos(Y[3 + i]), c.sin(Y[3 + i])
        radial = R + a * ct
        S = (radial * ex - r * ci, radial * ey - r * si, a * st)
        ni = ((Y[0] - S[0]) / b, (Y[1] - S[1]) / b, (Y[2] - S[2]) / b)
        ne = ni[0] * ex + ni[1] * ey
        n.append(ni)
        ks += [ct * ne + st * ni[2], ne, -(ni[0] * ci + ni[1] * si),
               radial * (ni[0] * px + ni[1] * py), a * (-st * ne + ct * ni[2])]  # k_b = 1 exactly

    def cross(p, w):
        return (p[1] * w[2] - p[2] * w[1], p[2] * w[0] - p[0] * w[2], p[0] * w[1] - p[1] * w[0])

    cols = [cross(n[1], n[2]), cross(n[2], n[0]), cross(n[0], n[1])]
    det = n[0][0] * cols[0][0] + n[0][1] * cols[0][1] + n[0][2] * cols[0][2]
    entries = [cols[j][row] / det for row in range(3) for j in range(3)]
    # codac's vec takes at most 10 entries: three functions of the same variables
    return (c.AnalyticFunction([Y], c.vec(*entries)), c.AnalyticFunction([Y], c.vec(*ks[:10])),
            c.AnalyticFunction([Y], c.vec(*ks[10:])))


_SENS_CACHE: dict = {}


def _sub_box_bound(c, fns, lo, hi, t, d_guess, mode="default"):
    """Guaranteed (dx, dy, dz, overall) over P_0 in [lo, hi] and the tolerance box.

    Proof.  Take P_0 in the box, theta_0 = IK_nominal(P_0) and a deviation q with
    |q_j| <= t_j.  Along q(s) = s q, s in [0, 1], the built pose P(s) starts at P_0
    (e = 0 at s = 0) and moves with dP/ds = Jp^-1 l(s), l_i = sum_j k_ij q_ij, as long as
    det Jp != 0.  If (P(s), theta_0 + s dtheta, s q) stays in the enclosure box X =
    ([lo, hi] + [-d, d]) x (IK([lo, hi]) + [-eps, eps]) x tolerance box, then
    |l_i(s)| <= sigma_i = sum_j sup|k_ij| t_j and |e_k| <= sum_i sup|Jinv_ki| sigma_i = U_k.
    U < d then proves that P(s) never reaches the faces of the widened box, so the bound
    holds at s = 1 (continuity); a finite enclosure of Jp^-1 excludes det Jp = 0.  For the
    overall error, e = mid(Jinv) L + (Jinv - mid) l integrated, L in [-sigma, sigma]: |e| <=
    max over the 8 sign vertices of |mid(Jinv) (s sigma)| + |rad(Jinv) sigma|.
    Returns (bound (4,) or None, margin, status), status "ok", "outside", "boundary" (not
    proved inside W), "singular" (no finite enclosure) or "loose" (U < d never holds)."""
    fik, fS = fns
    box = c.IntervalVector([[float(a), float(b)] for a, b in zip(lo, hi)])
    pose = fik.eval(box)
    h_lb, h_ub = np.array(pose.lb())[:3], np.array(pose.ub())[:3]
    if np.any(h_lb > 0.0):
        return None, d_guess, "outside"
    if np.any(h_ub >= 0.0) or lo[2] <= 0.0:
        return None, d_guess, "boundary"
    th_lb = np.array(pose.lb())[3:] - t[15:]
    th_ub = np.array(pose.ub())[3:] + t[15:]
    dev = [[-float(v), float(v)] for v in t[:15]]
    d = np.array(d_guess, float)
    best, unbounded = None, False
    for _ in range(8):
        X = c.IntervalVector([[float(a - m), float(b + m)] for a, b, m in zip(lo, hi, d)]
                             + [[float(a), float(b)] for a, b in zip(th_lb, th_ub)] + dev)
        em = c.EvalMode.NATURAL if mode == "natural" else c.EvalMode.DEFAULT
        outs = [f.eval(em, X) for f in fS]
        if any(o.is_unbounded() for o in outs):
            unbounded = True
            break
        lb = np.concatenate([np.array(o.lb()) for o in outs])
        ub = np.concatenate([np.array(o.ub()) for o in outs])
        Jl, Ju = lb[:9].reshape(3, 3), ub[:9].reshape(3, 3)
        kmag = np.insert(np.maximum(np.abs(lb[9:]), np.abs(ub[9:])).reshape(3, 5), 1, 1.0, axis=1)
        sigma = np.einsum("ij,ji->i", kmag, t.reshape(6, 3)) * (1.0 + 32 * 2.0**-53)
        mag = np.maximum(np.abs(Jl), np.abs(Ju))
        U = (mag @ sigma) * (1.0 + 32 * 2.0**-53)
        if np.all(U < d):
            mid = 0.5 * (Jl + Ju)
            rad = np.maximum(Ju - mid, mid - Jl)
            moves = (LEG_SIGNS * sigma) @ mid.T
            ov = (np.sqrt((moves**2).sum(axis=1)).max() + np.linalg.norm(rad @ sigma)) * (1.0 + 1e-12)
            ov = min(ov, float(np.sqrt(U @ U)) * (1.0 + 1e-12))
            best = (np.append(U, ov), d)
            if np.all(d <= 1.5 * U):
                break
            d = 1.2 * U
        elif best is not None:
            break
        else:
            d = 1.5 * U + 1e-12
    if best is None:
        return None, np.array(d_guess, float), "singular" if unbounded else "loose"
    return best[0], best[1], "ok"


def certified(geometry: Geometry, tol, *, point=None, box=None, center=None, rtol: float = 0.05,
              max_boxes: int = 400, progress=None) -> Certificate:
    """Guaranteed upper bound on the errors over the tolerance box, with codac.

    Give either ``point`` (x, y, z) or ``box`` (LX, LY, LZ) with ``center`` (default:
    home).  The bound is the mean-value form of :func:`_sub_box_bound` (interval
    enclosures of Jp^-1 and of the leg factors over the widened region, every deviation
    of the box, and the actuator errors).  Over a box W_P, a branch and bound bisects the
    sub-box whose bound is furthest above the largest error found (:func:`worst_case` at
    sub-box centres), starting from sub-boxes no wider than b / 6, until every bound is
    within ``rtol`` of it or ``max_boxes`` sub-boxes have been evaluated (``converged`` False; the bound is guaranteed either way).
    ``progress(n, max_boxes)``, when given, is called after each bisection with the
    sub-boxes evaluated so far, and once at the end as ``progress(n, n)``.

    Raises :class:`UnreachableError` when part of the region is not proved inside W,
    :class:`SingularityError` when J cannot be enclosed finitely.
    """
    from .interval import codac_rounding, ik_function

    t = _check_tol(geometry, tol)
    if (point is None) == (box is None):
        raise InputError("certified needs exactly one of point=(x, y, z) or box=(LX, LY, LZ)")
    rtol = float(rtol)
    if not (math.isfinite(rtol) and rtol > 0):
        raise InputError(f"rtol={rtol!r} must be positive and finite")
    if int(max_boxes) < 1:
        raise InputError(f"max_boxes={max_boxes!r} must be at least 1")
    if box is not None:  # a leaf of the branch and bound: corners, bounds, deviation (~1 kB)
        _budget.check_grid("the certified bound's branch and bound", int(max_boxes), 1000, unit="boxes")
    if point is not None:
        p = as_points(point, "point")
        if p.shape != (3,):
            raise InputError(f"point must be one point (x, y, z); got shape {p.shape}")
        ik(geometry, p)  # unreachable raises by name
        lo, hi = p.copy(), p.copy()
    else:
        corners = box_corners(box, geometry.home if center is None else center)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
    start = time.perf_counter()
    # Mirror symmetry: y -> -y maps the nominal robot onto itself (leg 1 fixed, legs 2 and 3
    # swapped) and a deviation q onto q' (the lengths and actuator errors of legs 2 and 3
    # swapped, dphi_1 -> -dphi_1, dphi_2 <-> -dphi_3); e_x, e_z keep their values and e_y
    # changes sign.  When the tolerance box maps onto itself (legs 2 and 3 with the same
    # tolerances) the maxima over a box symmetric about y = 0 are those over its half y >= 0.
    swap = np.array([0, 2, 1])
    t_legs = t.reshape(6, 3)
    if box is not None and lo[1] == -hi[1] and np.array_equal(t_legs, t_legs[:, swap]):
        lo = lo.copy()
        lo[1] = 0.0
    # lower bounds: the worst case at the corners (or the point)
    pts = box_corners(hi - lo, (lo + hi) / 2) if box is not None else lo[None]
    L = worst_case(geometry, pts, t).estimate.array().max(axis=0)
    span = hi - lo
    key = (geometry.a, geometry.b, geometry.R, geometry.r)
    with codac_rounding() as c:
        if key not in _SENS_CACHE:
            _SENS_CACHE[key] = _interval_sensitivity(geometry)
        fns = (ik_function(geometry), _SENS_CACHE[key])
    # the leaves in a heap on their ratio U / L (largest first, then the oldest, as a scan of
    # the leaves in order would pick); a key computed with an earlier L is never below the
    # leaf's ratio now, since L only grows, so the top is re-keyed until its key is current
    leaves, n_boxes = [], 0
    pending = []

    def ratio(U):
        return float(np.max(U / np.maximum(L, 1e-300)))

    # the branch and bound: interval evaluations under codac's rounding only
    def bound(blo, bhi, d_guess):
        nonlocal n_boxes
        interrupt.check()  # a safe point: before each sub-box's interval evaluation
        n_boxes += 1
        with codac_rounding():
            U, d, status = _sub_box_bound(c, fns, blo, bhi, t, d_guess)
        if status == "outside":
            raise UnreachableError(f"part of the region {blo.tolist()} .. {bhi.tolist()} is proved outside "
                                   f"the workspace of {geometry}")
        if status != "ok":
            if float(np.max(bhi - blo)) <= 1e-9 * max(1.0, float(np.max(np.abs(bhi)))):
                if status == "boundary":
                    raise UnreachableError(f"the region near {((blo + bhi) / 2).tolist()} touches the boundary "
                                           f"of the workspace of {geometry} (or z <= 0): no bound can be proved")
                if status == "loose":
                    raise DeltaError(f"the certified bound does not close near {((blo + bhi) / 2).tolist()} "
                                     f"for {geometry}: the tolerances are too large for its mean-value form "
                                     "(the motion they allow leaves every enclosure tried)")
                raise SingularityError(f"no finite enclosure of Jp^-1 near {((blo + bhi) / 2).tolist()} for "
                                       f"{geometry} with these tolerances (a type II singularity nearby, or tolerances "
                                       "too large for the enclosure)")
            U = np.full(4, np.inf)
        else:
            pending.append((blo + bhi) / 2)
        heapq.heappush(leaves, (-ratio(U), n_boxes, blo, bhi, U, d))

    # start from sub-boxes no wider than b / 6: over wider ones the enclosure of Jp^-1 is
    # rarely finite, and splitting down to this width would spend the budget
    counts = np.maximum(1, np.ceil(span / (geometry.b / 6.0))).astype(int)
    if int(np.prod(counts)) + 2 > max_boxes:
        counts = np.ones(3, int)
    d0 = 1.5 * L[:3] + 1e-9 * max(1.0, float(np.max(span)))
    edges = [np.linspace(lo[k], hi[k], counts[k] + 1) for k in range(3)]
    for i in range(counts[0]):
        for j in range(counts[1]):
            for k in range(counts[2]):
                blo = np.array([edges[0][i], edges[1][j], edges[2][k]])
                bhi = np.array([edges[0][i + 1], edges[1][j + 1], edges[2][k + 1]])
                bound(blo, bhi, d0)
    converged = False
    while True:
        if pending:
            wc = worst_case(geometry, np.array(pending), t).estimate.array().max(axis=0)
            pending.clear()
            L = np.maximum(L, wc)
        while True:
            key, seq, blo, bhi, U, d = leaves[0]
            now = ratio(U)
            if now == -key:
                break
            heapq.heapreplace(leaves, (-now, seq, blo, bhi, U, d))
        if now <= 1.0 + rtol:
            converged = True
            break
        if n_boxes + 2 > max_boxes or box is None:
            break
        heapq.heappop(leaves)
        axis = int(np.argmax(bhi - blo))
        cut = 0.5 * (blo[axis] + bhi[axis])
        left_hi, right_lo = bhi.copy(), blo.copy()
        left_hi[axis] = cut
        right_lo[axis] = cut
        bound(blo, left_hi, d)
        bound(right_lo, bhi, d)
        if progress is not None:
            progress(n_boxes, max_boxes)
    if progress is not None:
        progress(n_boxes, n_boxes)
    upper = np.max([leaf[4] for leaf in leaves], axis=0)
    if not np.all(np.isfinite(upper)):
        raise SingularityError(f"no finite bound for {geometry} with these tolerances within "
                               f"{max_boxes} sub-boxes (the enclosure of Jp^-1 over the largest ones is "
                               "unbounded): allow more sub-boxes")
    return Certificate(Estimate(*upper), Estimate(*L), n_boxes, converged, time.perf_counter() - start)


# --------------------------------------------------------------------------- workspace level


def _prescribed_points(geometry, box, center, grid):
    center = geometry.home if center is None else center
    return box_grid(box, center, grid).reshape(-1, 3)


def workspace_estimates(geometry: Geometry, tol, *, point=None, box=None, center=None,
                        grid=DEFAULT_GRID, samples: int = 1000, seed=0, distribution: str = "uniform",
                        certify: bool = True, rtol: float = 0.05, max_boxes: int = 200,
                        backend: str = "auto", progress=None) -> dict:
    """All four estimators at one point or over the grid of a box W_P (the largest value
    over the grid points; for Monte Carlo quantiles, the largest per-point quantile).

    Returns {"linear", "worst_case", "monte_carlo", "certified"}: each an
    :class:`Estimate` of floats, except "monte_carlo": a :class:`MonteCarlo` of floats and
    "certified": a :class:`Certificate` (or None when ``certify`` is False).  The
    certified bound covers the whole box W_P, not only the grid.  ``progress(n, max_boxes)``
    follows the certified bound's branch and bound (see :func:`certified`)."""
    if (point is None) == (box is None):
        raise InputError("give exactly one of point=(x, y, z) or box=(LX, LY, LZ)")
    t = _check_tol(geometry, tol)
    if point is not None:
        P = as_points(point, "point")
        if P.shape != (3,):
            raise InputError(f"point must be one point (x, y, z); got shape {P.shape}")
        P = P[None]
    else:
        P = _prescribed_points(geometry, box, center, grid)

    def red(est):
        return Estimate(*(float(np.max(v)) for v in est))

    out = {"linear": red(linear(geometry, P, t)),
           "worst_case": red(worst_case(geometry, P, t, backend=backend).estimate)}
    mc = monte_carlo(geometry, P, t, samples=samples, seed=seed, distribution=distribution, backend=backend)
    out["monte_carlo"] = MonteCarlo(red(mc.estimate), {p: red(v) for p, v in mc.quantiles.items()}, mc.samples)
    out["certified"] = None
    if certify:
        out["certified"] = (certified(geometry, t, point=P[0], rtol=rtol) if point is not None else
                            certified(geometry, t, box=box, center=center, rtol=rtol, max_boxes=max_boxes,
                                      progress=progress))
    return out


_AXES = ("x", "y", "z")


def allowable_length(geometry: Geometry, targets, *, points=None, box=casestudy.BOX, center=None,
                     grid=DEFAULT_GRID, tol_angle_rad: float = 0.0, eps_rad: float = 0.0,
                     refine: bool = True, rtol: float = 1e-6, backend: str = "auto") -> Allowable:
    """Level 2 of manufacturing: the largest uniform length tolerance T_d for which the
    worst-case errors (:func:`worst_case`) over the grid of W_P meet the per-axis
    ``targets``, with the angle tolerance and the actuator error fixed.

    As the thesis's Level 2, Brent's method finds for each axis the T at which its
    largest error over the grid equals its target (the errors grow with T: the tolerance
    boxes are nested); T_d is the smallest of these roots, stepped down if needed so that
    the targets hold at T_d itself.  ``points`` (..., 3), when given, replaces the grid of
    ``box``.  Raises :class:`DeltaError` when a target is missed
    already at T = 0 (the angle and actuator budgets alone exceed it).
    """
    check_unscaled(geometry, "the tolerance model")
    tg = np.asarray(targets, float)
    if tg.shape != (3,) or not np.all(np.isfinite(tg)) or np.any(tg <= 0):
        raise InputError(f"accuracy targets must be three positive numbers dx, dy, dz; got {np.asarray(targets).tolist()}")
    if points is not None:
        P = as_points(points).reshape(-1, 3)
    else:
        P = _prescribed_points(geometry, box, center, grid)
    tolerance_vector(0.0, tol_angle_rad, eps_rad)  # validates
    limit = 0.5 * min(geometry.a, geometry.b, geometry.R, geometry.r)
    cache: dict[float, np.ndarray] = {}

    def err(T):
        if T not in cache:
            t = tolerance_vector(T, tol_angle_rad, eps_rad)
            cache[T] = worst_case(geometry, P, t, refine=refine, backend=backend).estimate.array().max(axis=0)[:3]
        return cache[T]

    f0 = err(0.0) - tg
    if np.any(f0 > 0):
        i = int(np.argmax(f0 > 0))
        raise DeltaError(f"the {_AXES[i]} target {tg[i]:g} is missed even with exact links: with the angle "
                         f"tolerance {tol_angle_rad:g} rad and eps {eps_rad:g} rad alone the largest "
                         f"{_AXES[i]} error over W_P is {err(0.0)[i]:.6g}")
    # bracket from the first-order slope, then doubling
    lin = np.max([linear(geometry, P, tolerance_vector(1.0, 0, 0)).array().max(axis=0)[:3]], axis=0)
    hi = float(min(limit, 2.0 * np.min(-f0 / np.maximum(lin, 1e-300))))
    while np.all(err(hi) - tg <= 0):
        if hi >= limit:
            raise DeltaError(f"every target holds up to a length tolerance of {limit:g} (half the shortest "
                             "link): no allowable tolerance below it binds")
        hi = min(limit, 2.0 * hi)
    roots = []
    for i in range(3):
        if err(hi)[i] - tg[i] <= 0:
            roots.append(None)
            continue
        roots.append(optimize.brentq(lambda T, i=i: err(T)[i] - tg[i], 0.0, hi, xtol=rtol * hi * 1e-3,
                                     rtol=1e-12))
    T_d, axis = min((x, i) for i, x in enumerate(roots) if x is not None)
    step = rtol * hi * 1e-3
    while np.any(err(T_d) - tg > 0) and T_d > 0:
        T_d = max(0.0, T_d - step)
    return Allowable(float(T_d), _AXES[axis], tuple(None if x is None else float(x) for x in roots),
                     tuple(float(v) for v in err(T_d)))


def tradeoff(geometry: Geometry, targets, eps_rad_values, *, box=casestudy.BOX, center=None,
             grid=DEFAULT_GRID, tol_angle_rad: float = 0.0, refine: bool = True,
             backend: str = "auto") -> np.ndarray:
    """T_d (:func:`allowable_length`) for each actuator error in ``eps_rad_values``:
    the trade-off between the two error budgets, shape (n,), NaN where eps alone already
    misses a target (no length tolerance is allowable)."""
    out = []
    for eps in np.atleast_1d(np.asarray(eps_rad_values, float)):
        try:
            out.append(allowable_length(geometry, targets, box=box, center=center, grid=grid,
                                        tol_angle_rad=tol_angle_rad, eps_rad=float(eps), refine=refine,
                                        backend=backend).tol_length)
        except DeltaError as exc:
            if "missed even with exact links" not in str(exc):
                raise
            out.append(math.nan)
    return np.array(out)
