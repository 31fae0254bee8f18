"""The toleranced robot: deviations of the 33 parameters of :mod:`deltalib.robot` about a
reference robot, the pose error they cause, and its first-order sensitivity.

A deviation ``q`` (33,) is a change of the reference robot's parameter vector (the order
of :data:`deltalib.robot.NAMES`: parameter-major, ``R_1, R_2, R_3, phi_1, ...``; radians
for the angles).  The robot built with it is ``reference.deviated(q)``; its controller
keeps the reference model, so it commands theta = IK_reference(P) and reaches
FK_built(theta), the pose error being

    e(P, q) = FK_built(IK_reference(P)) - P

in the assembly mode of the commanded point (of the two mirror-image intersections, the
one on P's side of the plane of the sphere centres).  The actuator error eps of the
thesis is a deviation of theta0 (the true arm angle is the commanded one plus theta0).

Every per-point computation goes through the built robot's *leg table* (3 legs x 16: D =
A - c, u, axis, w, a, b, cos theta0, sin theta0), the form of
:func:`deltalib.robot.leg_table` that the kernels of :mod:`deltalib.kernels.robot` take.
A built robot's angles are the reference's turned by the deviation (cos(phi + dphi) =
cos phi cos dphi - sin phi sin dphi with the reference's exact cos and sin), so that a
zero deviation gives the reference's table to the last bit.

Parameter classes (:data:`CLASSES`) group the 33 entries for tolerancing: ``length`` (a,
b, R, r: 12 entries), ``angle`` (the base joints' phi: 3), ``eps`` (the actuators' theta0:
3), ``height`` (the joints' heights h and hp: 6), ``tilt`` (the actuator axes'
tilt_radial and tilt_vertical: 6) and ``platform_angle`` (the platform joints' psi: 3).
"""

from __future__ import annotations

import math

import numpy as np

from .. import robot as _robot
from ..errors import AssemblyError, InputError, SingularityError
from ..geometry import Geometry, as_points, check_unscaled
from ..kinematics import ik as _drawing_ik
from ..kernels.status import SINGULAR_TOL
from ..robot import Robot, cos_sin

__all__ = [
    "PARAMETERS", "N_PARAMETERS", "LEG", "KIND", "CLASSES", "CLASS_OF", "CLASS_UNITS",
    "ANGULAR_CLASSES", "CLASSIC", "LEG_SIGNS", "Reference", "reference", "tolerance_vector",
    "class_tolerances", "class_mask", "deviation", "from_classic", "check_tolerances",
    "check_deviation", "built_fk", "built_joints", "pose_error", "homed_error",
    "sensitivity", "leg_factors", "home_point",
]

#: Names of the 33 deviations of q, in the order of :data:`deltalib.robot.NAMES`.
PARAMETERS = _robot.NAMES
N_PARAMETERS = len(PARAMETERS)
#: Leg (0, 1, 2) and parameter (index into :data:`deltalib.robot.PARAMETERS`) of each entry.
LEG = np.tile(np.arange(3), _robot.N_LEG)
KIND = np.repeat(np.arange(_robot.N_LEG), 3)
_P = {p: k for k, p in enumerate(_robot.PARAMETERS)}
#: Parameter classes: the robot parameters each tolerance class covers.
CLASSES = {"length": ("a", "b", "R", "r"), "angle": ("phi",), "eps": ("theta0",),
           "height": ("h", "hp"), "tilt": ("tilt_radial", "tilt_vertical"),
           "platform_angle": ("psi",)}
#: The class of each of the 33 entries.
CLASS_OF = tuple(next(c for c, ps in CLASSES.items() if p in ps) for p in _robot.PARAMETERS
                 for _ in range(3))
#: Classes whose tolerances are angles (radians here, degrees on the command line).
ANGULAR_CLASSES = ("angle", "eps", "tilt", "platform_angle")
#: Unit of each class's tolerance ("length": the robot's unit).
CLASS_UNITS = {c: ("rad" if c in ANGULAR_CLASSES else "length") for c in CLASSES}
#: The entries of the short deviation vector (a, b, R, r, phi, theta0 per leg; 18) that
#: earlier versions of this module used, and the book's JavaScript port still uses.
CLASSIC = np.array([3 * _P[p] + i for p in ("a", "b", "R", "r", "phi", "theta0") for i in range(3)])
#: Sign patterns of the three legs' effective length changes.
LEG_SIGNS = np.array([[s0, s1, s2] for s0 in (1.0, -1.0) for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)])
#: Largest tilt and zero offset of a robot (deltalib.robot's limits), radians.
_MAX_TILT = math.radians(_robot.MAX_TILT_DEG)
_MAX_THETA0 = math.radians(_robot.MAX_THETA0_DEG)


def class_mask(name: str) -> np.ndarray:
    """Boolean mask (33,) of the entries of parameter class ``name``."""
    if name not in CLASSES:
        raise InputError(f"unknown parameter class {name!r}: choose one of {', '.join(CLASSES)}")
    return np.array([c == name for c in CLASS_OF])


# --------------------------------------------------------------------------- the reference
class Reference:
    """The reference robot of a toleranced model, prepared for the per-point arithmetic.

    ``model``: what the caller gave (a Geometry or a Robot), used for messages and, for a
    nominal robot, for the drawing's own inverse kinematics; ``robot``: the
    :class:`~deltalib.robot.Robot`; ``base`` (33,): its parameters; ``trig`` (3, 10): per
    leg cos and sin of phi, of phi + tilt_vertical, of tilt_radial, of psi and of theta0
    (exact at multiples of 30 degrees, as :attr:`deltalib.robot.Robot.legs`)."""

    def __init__(self, model) -> None:
        if isinstance(model, Geometry):
            check_unscaled(model, "the tolerance model")
        self.model = model
        self.robot = _robot.as_robot(model)
        if self.robot.is_nominal:
            check_unscaled(self.robot.drawing, "the tolerance model")
        self.nominal = self.robot.is_nominal
        self.drawing = self.robot.drawing if self.nominal else None
        v = self.robot._values
        self.base = np.ascontiguousarray(self.robot.vector())
        cp, sp = cos_sin(v["phi"])
        cu, su = cos_sin(v["phi"] + v["tilt_vertical"]) if np.any(v["tilt_vertical"]) else (cp, sp)
        ct, st = cos_sin(v["tilt_radial"])
        cq, sq = cos_sin(v["psi"])
        c0, s0 = cos_sin(v["theta0"])
        self.trig = np.ascontiguousarray(np.stack([cp, sp, cu, su, ct, st, cq, sq, c0, s0], axis=1))
        self.home = np.array(self.robot.home, float)

    def __str__(self) -> str:
        return str(self.model)

    def ik(self, P):
        """Commanded angles IK_reference(P) (..., 3); an unreachable point raises by name."""
        if self.nominal:
            return _drawing_ik(self.drawing if isinstance(self.model, Robot) else self.model, P)
        return _robot.ik(self.robot, P, backend="numpy")


def reference(model) -> Reference:
    """The :class:`Reference` of a Geometry (its nominal robot) or a Robot (as built);
    a Reference passes through."""
    if isinstance(model, Reference):
        return model
    return Reference(model)


_ref = reference  # for functions with an argument named ``reference``


# --------------------------------------------------------------------------- validation
def _number(name, v) -> float:
    try:
        fv = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name}={v!r} is not a number") from None
    if not math.isfinite(fv) or fv < 0.0:
        raise InputError(f"{name}={v!r} must be finite and non-negative")
    return fv


def class_tolerances(tolerances: dict) -> np.ndarray:
    """The tolerance vector (33,) of per-class tolerances ``{class: value}`` (length unit
    for ``length`` and ``height``, radians for the angular classes; a class not given is
    0).  Values are checked to be finite and non-negative."""
    out = np.zeros(N_PARAMETERS)
    for name, value in tolerances.items():
        out[class_mask(name)] = _number(f"tolerance of class {name}", value)
    return out


def tolerance_vector(tol_length: float, tol_angle_rad: float = 0.0, eps_rad: float = 0.0, *,
                     tol_height: float = 0.0, tol_tilt_rad: float = 0.0,
                     tol_platform_angle_rad: float = 0.0) -> np.ndarray:
    """The tolerance vector (33,) in the order of :data:`PARAMETERS`: ``tol_length`` on
    the 12 lengths a, b, R, r, ``tol_angle_rad`` on the 3 base-joint angles, ``eps_rad``
    on the 3 actuators' zero offsets, ``tol_height`` on the 6 joint heights h, hp,
    ``tol_tilt_rad`` on the 6 actuator-axis tilts and ``tol_platform_angle_rad`` on the 3
    platform-joint angles (lengths in the robot's unit, angles in radians)."""
    values = {"length": _number("tol_length", tol_length), "angle": _number("tol_angle_rad", tol_angle_rad),
              "eps": _number("eps_rad", eps_rad), "height": _number("tol_height", tol_height),
              "tilt": _number("tol_tilt_rad", tol_tilt_rad),
              "platform_angle": _number("tol_platform_angle_rad", tol_platform_angle_rad)}
    big = [f"{k}={v!r}" for k, v in (("tol_angle_rad", values["angle"]), ("eps_rad", values["eps"]),
                                     ("tol_tilt_rad", values["tilt"]),
                                     ("tol_platform_angle_rad", values["platform_angle"])) if v >= math.pi / 2]
    if big:
        raise InputError(f"angle tolerances must be below pi/2 rad; got {', '.join(big)}")
    return class_tolerances(values)


def deviation(**entries) -> np.ndarray:
    """A deviation vector (33,) from named entries, ``deviation(R_1=1.0, r_1=1.0)``
    (names of :data:`PARAMETERS`; radians for angles); every other entry is 0."""
    q = np.zeros(N_PARAMETERS)
    for name, value in entries.items():
        if name not in PARAMETERS:
            raise InputError(f"unknown deviation {name!r}: the entries are {', '.join(PARAMETERS)}")
        q[PARAMETERS.index(name)] = float(value)
    return q


def from_classic(q18) -> np.ndarray:
    """The deviation (..., 33) of a short deviation vector (..., 18) ordered (a_1..3,
    b_1..3, R_1..3, r_1..3, phi_1..3, theta0_1..3), as the JavaScript port writes it."""
    q18 = np.asarray(q18, float)
    if q18.ndim == 0 or q18.shape[-1] != 18:
        raise InputError(f"a short deviation vector has 18 entries (a, b, R, r, phi, theta0 per leg); "
                         f"got shape {q18.shape}")
    out = np.zeros(q18.shape[:-1] + (N_PARAMETERS,))
    out[..., CLASSIC] = q18
    return out


def check_tolerances(ref: Reference, tol) -> np.ndarray:
    """The tolerance vector (33,) checked for the reference robot: finite, non-negative,
    each length's below its value (every robot of the box has positive lengths), each
    angle's below pi/2, the tilts and zero offsets within deltalib.robot's limits."""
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
    base = ref.base
    lengths = np.isin(KIND, [_P[p] for p in _robot.POSITIVE])
    too_big = lengths & (t >= base)
    if too_big.any():
        j = int(np.argmax(too_big))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {t[j]:g} is not smaller than "
                         f"its nominal length {base[j]:g}")
    angles = np.isin(KIND, [_P[p] for p in _robot.ANGLES])
    wide = angles & (t >= math.pi / 2)
    if wide.any():
        j = int(np.argmax(wide))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {t[j]:g} rad must be below pi/2")
    tilts = np.isin(KIND, [_P["tilt_radial"], _P["tilt_vertical"]])
    over = tilts & (np.abs(base) + t > _MAX_TILT)
    if over.any():
        j = int(np.argmax(over))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {math.degrees(t[j]):g} degrees takes the "
                         f"tilt beyond deltalib.robot's limit of {_robot.MAX_TILT_DEG:g} degrees")
    zero = KIND == _P["theta0"]
    over = zero & (np.abs(base) + t >= _MAX_THETA0)
    if over.any():
        j = int(np.argmax(over))
        raise InputError(f"tolerance of {PARAMETERS[j]} (index {j}) = {math.degrees(t[j]):g} degrees takes the "
                         f"zero offset to {_robot.MAX_THETA0_DEG:g} degrees")
    return t


def check_deviation(deviation) -> np.ndarray:
    """Deviations (..., 33), finite."""
    q = np.asarray(deviation, float)
    if q.ndim == 0 or q.shape[-1] != N_PARAMETERS:
        raise InputError(f"deviation must have shape (..., {N_PARAMETERS}) ({', '.join(PARAMETERS)}); "
                         f"got shape {q.shape}")
    bad = ~np.isfinite(q)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"deviation contains NaN or inf at index {idx} ({PARAMETERS[idx[-1]]})")
    return q


# --------------------------------------------------------------------------- raw arithmetic
def _turn(c, s, d):
    """cos and sin of (angle + d) from the angle's c, s (exact when d = 0)."""
    if not np.any(d):
        return np.broadcast_to(c, np.shape(d)), np.broadcast_to(s, np.shape(d))
    cd, sd = np.cos(d), np.sin(d)
    return c * cd - s * sd, s * cd + c * sd


def parts(q) -> dict:
    """The non-zero parameter blocks of deviations q (..., 33): {name: (..., 3)}, the
    deviation of each robot parameter's three legs (a parameter whose deviations are all
    zero is left out, and the arithmetic uses the reference's value)."""
    q = np.asarray(q, float)
    out = {}
    for k, name in enumerate(_robot.PARAMETERS):
        block = q[..., 3 * k:3 * k + 3]
        if np.any(block):
            out[name] = block
    return out


def active_parts(Qa, active) -> dict:
    """:func:`parts` of deviations given in the columns ``active`` (m,) only, Qa (..., m)."""
    out = {}
    kinds = KIND[active]
    for k in np.unique(kinds):
        sel = np.flatnonzero(kinds == k)
        block = np.zeros(np.shape(Qa)[:-1] + (3,))
        block[..., LEG[active[sel]]] = Qa[..., sel]
        out[_robot.PARAMETERS[k]] = block
    return out


def _built(ref: Reference, q):
    """The built robots' per-leg quantities for deviations q (..., 33) or their
    :func:`parts`: a dict of arrays (3,) or (..., 3) (R, h, a, b, r, hp and the cosines
    and sines cp, sp, cu, su, ctr, str_, cq, sq, c0, s0); a parameter that does not
    deviate keeps the reference's (3,) values."""
    dev = q if isinstance(q, dict) else parts(q)
    base, tr = ref.base, ref.trig
    out = {}
    for name in ("R", "h", "a", "b", "r", "hp"):
        k = _P[name]
        out[name] = base[3 * k:3 * k + 3] + dev[name] if name in dev else base[3 * k:3 * k + 3]
    zero = np.zeros(3)
    dphi = dev.get("phi", zero)
    out["cp"], out["sp"] = _turn(tr[:, 0], tr[:, 1], dphi)
    turn = dphi + dev["tilt_vertical"] if "tilt_vertical" in dev else dphi
    out["cu"], out["su"] = _turn(tr[:, 2], tr[:, 3], turn)
    out["ctr"], out["str_"] = _turn(tr[:, 4], tr[:, 5], dev.get("tilt_radial", zero))
    out["cq"], out["sq"] = _turn(tr[:, 6], tr[:, 7], dev.get("psi", zero))
    out["c0"], out["s0"] = _turn(tr[:, 8], tr[:, 9], dev.get("theta0", zero))
    return out


def _tables(b: dict) -> tuple:
    """D (..., 3 legs, 3), u, axis, w (..., 3, 3) of built legs ``b`` (:func:`_built`)."""
    cu, su, ct, st = np.broadcast_arrays(b["cu"], b["su"], b["ctr"], b["str_"])
    D = np.stack(np.broadcast_arrays(b["R"] * b["cp"] - b["r"] * b["cq"], b["R"] * b["sp"] - b["r"] * b["sq"],
                                     b["h"] - b["hp"]), axis=-1)
    u = np.stack([cu, su, np.zeros_like(cu)], axis=-1)
    axis = np.stack([-ct * su, ct * cu, st], axis=-1)
    w = np.stack([st * su, -st * cu, ct], axis=-1)
    return D, u, axis, w


def table(ref: Reference, q) -> np.ndarray:
    """Leg tables (..., 3, 16) of the robots built with deviations q (..., 33), in the form
    of :func:`deltalib.robot.leg_table` (a zero deviation gives the reference's, bit for
    bit)."""
    q = np.asarray(q, float)
    b = _built(ref, q)
    D, u, axis, w = (np.broadcast_to(x, q.shape[:-1] + (3, 3)) for x in _tables(b))
    col = [np.broadcast_to(b[k], q.shape[:-1] + (3,))[..., None] for k in ("a", "b", "c0", "s0")]
    return np.concatenate([D, u, axis, w, *col], axis=-1)


def _true_trig(b, theta):
    """cos and sin of the built robots' true arm angles for commanded angles theta."""
    ct, st = np.cos(theta), np.sin(theta)
    return ct * b["c0"] - st * b["s0"], st * b["c0"] + ct * b["s0"]


def _centres(b, theta):
    """Sphere centres S_i (..., 3, 3) of built legs ``b`` at commanded angles theta, and
    the true angles' cos and sin: S_i = D_i + a_i (cos t u_i + sin t w_i), component by
    component in the order of :func:`deltalib.kernels.robot.meet`."""
    cs, sn = _true_trig(b, theta)
    a = b["a"]
    Sx = (b["R"] * b["cp"] - b["r"] * b["cq"]) + a * (cs * b["cu"] + sn * (b["str_"] * b["su"]))
    Sy = (b["R"] * b["sp"] - b["r"] * b["sq"]) + a * (cs * b["su"] + sn * (-b["str_"] * b["cu"]))
    Sz = (b["h"] - b["hp"]) + a * (cs * 0.0 + sn * b["ctr"])
    return np.stack(np.broadcast_arrays(Sx, Sy, Sz), axis=-1), (cs, sn)


def _raise_assembly(ok, P, q, ref):
    if isinstance(q, dict):  # parts: the full deviations, for the message
        full = np.zeros(np.broadcast_shapes(*(v.shape[:-1] for v in q.values())) + (N_PARAMETERS,))
        for name, v in q.items():
            k = _P[name]
            full[..., 3 * k:3 * k + 3] = v
        q = full
    bad = ~np.asarray(ok)
    idx = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
    where = f" at index {idx}" if idx else ""
    qq = np.broadcast_to(q, bad.shape + (N_PARAMETERS,))[idx]
    worst = int(np.argmax(np.abs(qq)))
    raise AssemblyError(
        f"the robot built with deviations q{where} (largest: {PARAMETERS[worst]} = {qq[worst]:.6g}) "
        f"cannot assemble near the point {np.broadcast_to(P, bad.shape + (3,))[idx].tolist()} "
        f"of {ref}: the legs' spheres do not meet")


def _error_raw(ref: Reference, P, theta, q, *, invalid="raise"):
    """e (..., 3) of built robots q (..., 33) (or their :func:`parts`) commanded to P
    (..., 3) with angles theta."""
    b = _built(ref, q)
    S, _ = _centres(b, theta)
    Pb, ok = _robot.three_spheres(S, b["b"], P)
    e = Pb - P
    if invalid == "raise":
        if not np.all(ok):
            _raise_assembly(ok, P, q, ref)
        return e
    return np.where(ok[..., None], e, np.nan), ok


def home_point(ref: Reference):
    """The homing point H (the reference's home, theta = 0) and its commanded angles."""
    return ref.home, np.zeros(3)


# --------------------------------------------------------------------------- the model
def built_fk(model, theta, deviation, *, reference=None, invalid: str = "raise"):
    """Forward kinematics of robots built with deviations (..., 33) from ``model`` (a
    Geometry or a Robot), at commanded angles ``theta`` (..., 3), radians.

    ``reference`` (..., 3): a point on the side of the plane of the sphere centres whose
    intersection is wanted (the commanded point); default the larger z.  ``invalid``:
    ``"raise"`` (:class:`~deltalib.errors.AssemblyError` where the legs cannot close) or
    ``"nan"`` (returns ``(points, ok)``)."""
    if invalid not in ("raise", "nan"):
        raise InputError(f"invalid={invalid!r}: choose 'raise' or 'nan'")
    ref = _ref(model)
    th = np.asarray(theta, float)
    if th.ndim == 0 or th.shape[-1] != 3 or not np.all(np.isfinite(th)):
        raise InputError(f"theta must be finite with shape (..., 3); got {np.asarray(theta).tolist()!r:.80}")
    q = check_deviation(deviation)
    b = _built(ref, q)
    S, _ = _centres(b, th)
    side = None if reference is None else as_points(reference, "reference")
    P, ok = _robot.three_spheres(S, b["b"], side)
    if invalid == "raise":
        if not np.all(ok):
            _raise_assembly(ok, np.zeros(3) if side is None else side, q, ref)
        return P
    return np.where(ok[..., None], P, np.nan), ok



def built_joints(model, point, deviation) -> dict:
    """Joint positions of the robot built with ``deviation`` (33,) commanded to ``point``
    (3,), for drawing: ``A``, ``B``, ``C`` (3 legs, 3) and ``P`` (3,), where it goes."""
    ref = _ref(model)
    P0 = as_points(point, "point")
    q = check_deviation(deviation)
    if P0.shape != (3,) or q.shape != (N_PARAMETERS,):
        raise InputError(f"built_joints takes one point and one deviation vector; got shapes {P0.shape}, {q.shape}")
    theta = ref.ik(P0)
    P = P0 + _error_raw(ref, P0, theta, q)
    b = _built(ref, q)
    _, u, axis, w = _tables(b)
    cs, sn = _true_trig(b, theta)
    A = np.stack([b["R"] * b["cp"], b["R"] * b["sp"], b["h"]], axis=-1)
    B = A + b["a"][:, None] * (cs[:, None] * u + sn[:, None] * w)
    C = P + np.stack([b["r"] * b["cq"], b["r"] * b["sq"], b["hp"]], axis=-1)
    return {"A": A, "B": B, "C": C, "P": P}


def pose_error(model, points, deviation, *, invalid: str = "raise"):
    """Pose error e = FK_built(IK_reference(P)) - P, shape (..., 3), length unit.

    ``points`` (..., 3) and ``deviation`` (..., 33) broadcast against each other; the
    reference is ``model`` (a Geometry: its nominal robot; or a Robot).  An unreachable
    point raises :class:`~deltalib.errors.UnreachableError`; a built robot that cannot
    assemble raises :class:`~deltalib.errors.AssemblyError` (``invalid="nan"``: returns
    ``(e, ok)``)."""
    ref = _ref(model)
    P = as_points(points)
    q = check_deviation(deviation)
    return _error_raw(ref, P, ref.ik(P), q, invalid=invalid)


def homed_error(model, points, deviation, *, invalid: str = "raise"):
    """The pose error after homing: e(P, q) - e(H, q), with H the reference robot's home
    (theta = 0), shape (..., 3).

    A machine homed at a known point (or whose work frame is registered there) removes
    the constant translation e(H, q) that its built robot has at H; what remains is this
    error.  Arguments as :func:`pose_error`."""
    ref = _ref(model)
    P = as_points(points)
    q = check_deviation(deviation)
    H, thH = home_point(ref)
    if invalid == "raise":
        return _error_raw(ref, P, ref.ik(P), q) - _error_raw(ref, H, thH, q)
    e, ok = _error_raw(ref, P, ref.ik(P), q, invalid="nan")
    eh, okh = _error_raw(ref, H, thH, q, invalid="nan")
    return e - eh, ok & okh


# --------------------------------------------------------------------------- sensitivity
def _check_regular(ref, det, P):
    bad = ~(np.abs(det) > SINGULAR_TOL)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
        where = f" at index {idx}" if idx else ""
        raise SingularityError(f"point {np.broadcast_to(P, bad.shape + (3,))[idx].tolist()}{where} is at a "
                               f"type II singularity of {ref} (det Jp = {float(det[idx]):.3g})")


def _nominal_factors(ref: Reference, P, theta):
    """Jp^-1 (..., 3, 3) and the leg factors k (..., 3, 11) of the reference robot at its
    poses P with angles theta: those of :func:`deltalib.robot.pose_sensitivity`
    (:func:`built_factors` at q = 0, which computes them for arrays of robots and whose
    agreement with it the tests check)."""
    Jinv, k, det = built_factors(ref, P, theta, np.zeros(N_PARAMETERS))
    _check_regular(ref, det, P)
    return Jinv, k


def _nominal_sensitivity(ref: Reference, P, theta):
    """dP/dq (..., 3, 33) of the reference robot at its poses P with angles theta."""
    return sens_matrix(*_nominal_factors(ref, P, theta))


def built_factors(ref: Reference, Pb, theta, q):
    """Jp^-1 (..., 3, 3), the leg factors k (..., 3 legs, 11) and det Jp (...,) of the
    robots built with q (..., 33) at their poses Pb, commanded with theta: to first order
    a change dq moves Pb by Jinv l with l_i = sum_p k[i, p] dq[p, i]
    (:func:`deltalib.robot.pose_sensitivity` for arrays of robots; k for b is 1)."""
    b = _built(ref, q)
    S, (cs, sn) = _centres(b, theta)
    _, u, _, w = _tables(b)
    n = (Pb[..., None, :] - S) / b["b"][..., None]

    def vec(x, y):
        x, y = np.broadcast_arrays(x, y)
        return np.stack([x, y, np.zeros_like(x)], axis=-1)

    def dot(x):
        return np.einsum("...ik,...ik->...i", n, np.broadcast_to(x, n.shape))

    nf, nu, nw = dot(vec(-b["su"], b["cu"])), dot(u), dot(w)
    nz = n[..., 2]
    turn = b["a"] * (cs * nf + sn * b["str_"] * nu)
    k = np.stack(np.broadcast_arrays(
        dot(vec(b["cp"], b["sp"])),                               # R
        b["R"] * dot(vec(-b["sp"], b["cp"])) + turn,              # phi
        nz,                                                       # h
        b["a"] * sn * (-b["str_"] * nz - b["ctr"] * nf),          # tilt_radial
        turn,                                                     # tilt_vertical
        cs * nu + sn * nw,                                        # a
        b["a"] * (-sn * nu + cs * nw),                            # theta0
        np.ones_like(nz),                                         # b
        -dot(vec(b["cq"], b["sq"])),                              # r
        -b["r"] * dot(vec(-b["sq"], b["cq"])),                    # psi
        -nz,                                                      # hp
    ), axis=-1)
    c0 = np.cross(n[..., 1, :], n[..., 2, :])
    c1 = np.cross(n[..., 2, :], n[..., 0, :])
    c2 = np.cross(n[..., 0, :], n[..., 1, :])
    det = np.einsum("...k,...k->...", n[..., 0, :], c0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Jinv = np.stack([c0, c1, c2], axis=-1) / det[..., None, None]
    return Jinv, k, det


def sens_matrix(Jinv, k) -> np.ndarray:
    """de/dq (..., 3, 33) from Jp^-1 and the leg factors (column j: Jinv[:, leg j] k[leg j, kind j])."""
    return Jinv[..., :, LEG] * k[..., LEG, KIND][..., None, :]


def leg_factors(model, points, deviation=None):
    """``(Jinv, k)``: Jp^-1 (..., 3, 3) and the leg factors k (..., 3 legs, 11 parameters of
    :data:`deltalib.robot.PARAMETERS`) at the reference pose (``deviation`` None) or at the
    pose of the robot built with ``deviation``.

    To first order e = Jinv l with l_i = sum_p k[i, p] q[p, i]: every parameter of leg i
    moves the platform along the same column of Jp^-1.  k is dimensionless for lengths
    and a length per radian for angles; k for b is 1."""
    ref = _ref(model)
    P = as_points(points)
    theta = ref.ik(P)
    if deviation is None:
        return _nominal_factors(ref, P, theta)
    q = check_deviation(deviation)
    Pb = P + _error_raw(ref, P, theta, q)
    Jinv, k, det = built_factors(ref, Pb, np.broadcast_to(theta, Pb.shape), q)
    _check_regular(ref, det, Pb)
    return Jinv, k


def sensitivity(model, points, deviation=None) -> np.ndarray:
    """The sensitivity matrix de/dq, shape (..., 3, 33), analytically, at the reference
    pose (``deviation`` None: :func:`deltalib.robot.pose_sensitivity`) or at the pose of
    the robot built with ``deviation``.  Columns follow :data:`PARAMETERS`; units: length
    per length for lengths, length per radian for angles."""
    ref = _ref(model)
    if deviation is None:
        P = as_points(points)
        return _robot.pose_sensitivity(ref.robot, ref.ik(P), points=P)
    return sens_matrix(*leg_factors(ref, points, deviation))
