"""What a set of measurements can identify: the identification Jacobian, its rank, the
parameters fixed at nominal, the observability indices and the unseen combinations in words.

**The identification Jacobian.**  At the measured poses (commanded angles theta_k) the
model predicts P_k(q) = fk(robot(q), theta_k); its derivative with respect to the 33
parameters q (:data:`deltalib.robot.NAMES`) is :func:`deltalib.robot.pose_sensitivity`,
and the identification Jacobian keeps the rows of the coordinates that were measured
(pose by pose, x before y before z).

**Scaling.**  Lengths and angles are not comparable, so the Jacobian is decomposed in
scaled units: every length parameter is measured in units of the robot's size L (the
largest of its drawing's a, b, R, r), every angle in radians (1 rad), and the measured
coordinates in units of L too, so that the scaled Jacobian J~ = J diag(s) / L (s_j = L
for a length, 1 for an angle) is dimensionless.  Its singular values, its rank and the
observability indices below are those of J~ (:class:`Scaling` states it).

**Rank and fixed parameters.**  The rank is the number of singular values of J~ above
``rtol`` times the largest (:data:`RANK_RTOL` by default; the structural zeros of what a
measurement never sees are at rounding level, about 1e-16).  The parameters to estimate
are chosen by QR with column pivoting on J~ (Businger & Golub): at each step the column
with the largest part outside the span of the columns already chosen, and among columns
within 0.1 % of that largest, the first in the order of :data:`deltalib.robot.NAMES`
(base-side parameters before the platform's, so that ties between R_i and r_i, the two
halves of one unseen combination, are settled the same way every time); the other 33 -
rank parameters are fixed at their nominal values.

**Observability indices** of the chosen columns J~_I (singular values s_1 >= ... >= s_p,
p the rank, m poses):

* O1 = (s_1 s_2 ... s_p)^(1/p) / sqrt(m)  (Borm & Menq 1991; maximising it is D-optimal);
* O2 = s_p / s_1, the inverse of the condition number (Driels & Pathre 1990 used the
  condition number; written inverted, as Sun & Hollerbach 2008 do, so that all four are
  maximised);
* O3 = s_p, the smallest singular value (Nahvi, Hollerbach & Hayward 1994);
* O4 = s_p^2 / s_1, the noise amplification index (Nahvi & Hollerbach 1996).

**The unseen combinations in words.**  The null space of J~ (the right singular vectors
below the rank threshold) is described in a vocabulary of motions computed from the
robot: for each leg, its base joint A_i and platform joint C_i moved together radially,
vertically or tangentially (the axis kept); and the whole robot translated along x, y, z
or turned about them relative to the instrument.  A motion is named when it lies in the
null space (to 1e-6 of its length, in scaled units) and adds a direction the named ones
do not span; what the vocabulary does not cover is named by its largest components.
Nothing here is a list of what is unseen: the decomposition decides.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import robot as rb
from ..errors import AssemblyError, SingularityError
from .measurements import MeasurementError, Measurements

__all__ = ["RANK_RTOL", "PREFER_TOL", "Scaling", "scaling_of", "identification_jacobian",
           "Identifiability", "identifiability", "observability", "pivot_columns",
           "motion_vocabulary", "INDICES"]

#: Relative threshold of the rank: singular values of the scaled Jacobian below RANK_RTOL
#: times the largest count as unseen.  A combination seen 1e6 times more weakly than the
#: strongest would need a noise a million times below the other combinations' to be
#: estimated at their accuracy.
RANK_RTOL = 1e-6
#: Near-ties of the column pivoting: columns whose part outside the chosen span is within
#: this fraction of the largest count as tied (the first in NAMES order is taken).
PREFER_TOL = 1e-3
#: The observability indices, by name.
INDICES = ("O1", "O2", "O3", "O4")
#: A motion of the vocabulary is in the null space when its scaled unit vector is within
#: this distance of it.
_NULL_TOL = 1e-6

_ANGLE = np.array([n.rsplit("_", 1)[0] in rb.ANGLES for n in rb.NAMES])


class Scaling(NamedTuple):
    """How parameters and coordinates are scaled before a decomposition.

    ``length``: the robot's size L (its drawing's largest length, the robot's unit);
    ``factors`` (33,): s_j, L for a length parameter and 1 for an angle (radians):
    scaled parameter = deviation / s_j; coordinates are divided by L."""

    length: float
    factors: np.ndarray

    def describe(self, unit: str | None = None) -> str:
        u = f" {unit}" if unit else ""
        return (f"lengths (parameters and measured coordinates) in units of the robot's size "
                f"L = {self.length:.6g}{u} (its drawing's largest length), angles in radians")

    def as_dict(self, unit: str | None = None) -> dict:
        return {"length": float(self.length), "angle": 1.0, "length_unit": unit,
                "description": self.describe(unit)}


def scaling_of(robot: rb.Robot) -> Scaling:
    """The scaling of :class:`Scaling` for ``robot``."""
    g = robot.drawing
    L = float(max(g.a, g.b, g.R, g.r))
    factors = np.where(_ANGLE, 1.0, L)
    factors.setflags(write=False)
    return Scaling(L, factors)


def _pose_rows(robot, data: Measurements):
    """dP/dq at the poses, naming the first pose the robot cannot assemble or is singular at."""
    theta = data.theta
    P, ok = rb.fk(robot, theta, invalid="nan", backend="numpy")
    if not ok.all():
        k = int(np.argmax(~ok))
        where = data.where(data.rows[k])
        raise MeasurementError(f"{where}: the robot cannot reach the commanded angles "
                               f"{data.angles_text(k)} degrees "
                               "(its legs cannot close)")
    try:
        return rb.pose_sensitivity(robot, theta, points=P), P
    except SingularityError:
        n = (P[:, None, :] - rb._centres(robot.legs, theta)[0]) / robot.legs.b[:, None]
        det = np.abs(rb._det_rows(n))
        k = int(np.argmin(det))
        where = data.where(data.rows[k])
        raise MeasurementError(f"{where}: a singular pose (type II, |det Jp| = {det[k]:.2g}): "
                               "the parameters do not move it smoothly; leave it out") from None


def identification_jacobian(robot: rb.Robot, data: Measurements, *, points: bool = False):
    """The identification Jacobian (m, 33): d(measured coordinate)/dq at the poses of
    ``data``, rows of the measured coordinates pose by pose (x, y, z), in the robot's
    units (length per length, length per radian); with ``points`` also the predicted
    positions (n, 3)."""
    S, P = _pose_rows(robot, data)
    J = S[data.measured]  # (m, 33), pose-major, x before y before z
    return (J, P) if points else J


def pivot_columns(A: np.ndarray, rank: int, prefer_tol: float = PREFER_TOL) -> np.ndarray:
    """Indices of ``rank`` columns of ``A`` by QR with column pivoting (modified
    Gram-Schmidt, re-orthogonalised), near-ties going to the lower index (see the module)."""
    A = np.asarray(A, dtype=float)
    if A.shape[0] > A.shape[1]:  # the same residual norms on R of A = QR (Q orthonormal)
        A = np.linalg.qr(A, mode="r")
    R = np.array(A, dtype=float, copy=True)
    n = R.shape[1]
    chosen: list[int] = []
    free = np.ones(n, dtype=bool)
    for _ in range(rank):
        norms = np.where(free, np.linalg.norm(R, axis=0), -1.0)
        best = norms.max()
        j = int(np.argmax(norms >= (1.0 - prefer_tol) * best))
        chosen.append(j)
        free[j] = False
        q = R[:, j] / np.linalg.norm(R[:, j])
        for _ in range(2):
            R -= np.outer(q, q @ R)
    return np.array(sorted(chosen), dtype=int)


def observability(J_scaled: np.ndarray, n_poses: int) -> dict:
    """O1-O4 (see the module) of a scaled identification Jacobian's columns, with the
    singular values they come from."""
    s = np.linalg.svd(J_scaled, compute_uv=False)
    L = len(s)
    if L == 0 or s[-1] <= 0.0:
        return {"O1": 0.0, "O2": 0.0, "O3": 0.0, "O4": 0.0}
    return {"O1": float(np.exp(np.mean(np.log(s))) / math.sqrt(n_poses)),
            "O2": float(s[-1] / s[0]), "O3": float(s[-1]), "O4": float(s[-1] ** 2 / s[0])}


# ---------------------------------------------------------------------- the vocabulary
def _params_of(A, axis, c, theta_offset=0.0):
    """Per-leg (R, phi, h, tilt_radial, phi+tilt_vertical, r, psi, hp) of joints A (3,),
    axis (3,) and platform offset c (3,)."""
    R, phi, h = math.hypot(A[0], A[1]), math.atan2(A[1], A[0]), A[2]
    tr = math.asin(max(-1.0, min(1.0, axis[2])))
    turn = math.atan2(-axis[0], axis[1])  # axis = cos tr f + sin tr z, f = (-sin, cos, 0)
    r, psi, hp = math.hypot(c[0], c[1]), math.atan2(c[1], c[0]), c[2]
    return R, phi, h, tr, turn, r, psi, hp


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _rigid_vector(robot: rb.Robot, rot: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The parameters' change (33,) when the whole robot is moved by x -> rot x + shift
    (the instrument fixed); computed by re-reading the moved joints and axes."""
    L = robot.legs
    v = robot._values
    dq = np.zeros(rb.N_PARAMETERS)
    col = {p: rb.PARAMETERS.index(p) for p in rb.PARAMETERS}
    for i in range(3):
        A1 = rot @ L.A[i] + shift
        ax1 = rot @ L.axis[i]
        c1 = rot @ L.c[i]
        R, phi, h, tr, turn, r, psi, hp = _params_of(A1, ax1, c1)
        # the arm's zero direction u turns with the robot; in the model u is horizontal in the
        # plane normal to the axis, so the turn of u within that plane is a zero offset
        f1 = np.array([-math.sin(turn), math.cos(turn), 0.0])
        u1 = np.array([math.cos(turn), math.sin(turn), 0.0])
        w1 = math.cos(tr) * np.array([0.0, 0.0, 1.0]) - math.sin(tr) * f1
        ru = rot @ L.u[i]
        beta = math.atan2(ru @ w1, ru @ u1)
        new = {"R": R, "phi": phi, "h": h, "tilt_radial": tr, "tilt_vertical": turn - phi,
               "theta0": v["theta0"][i] - beta, "r": r, "psi": psi, "hp": hp}
        for p, val in new.items():
            old = v[p][i]
            d = val - old
            if p in rb.ANGLES:
                d = _wrap(d)
            dq[3 * col[p] + i] = d
    return dq


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _joint_pair_vector(robot: rb.Robot, leg: int, d: np.ndarray) -> np.ndarray:
    """The parameters' change (33,) per unit move of leg ``leg``'s base joint A_i and
    platform joint C_i together along d (3,), the actuator axis kept (first order)."""
    v = robot._values
    i = leg
    dq = np.zeros(rb.N_PARAMETERS)
    k = {p: 3 * rb.PARAMETERS.index(p) + i for p in rb.PARAMETERS}
    R, phi, r, psi = v["R"][i], v["phi"][i], v["r"][i], v["psi"][i]
    rad_A = np.array([math.cos(phi), math.sin(phi), 0.0])
    tan_A = np.array([-math.sin(phi), math.cos(phi), 0.0])
    rad_c = np.array([math.cos(psi), math.sin(psi), 0.0])
    tan_c = np.array([-math.sin(psi), math.cos(psi), 0.0])
    dq[k["R"]] = d @ rad_A
    dq[k["phi"]] = (d @ tan_A) / R
    dq[k["tilt_vertical"]] = -(d @ tan_A) / R  # the axis turns with phi + tilt_vertical: kept
    dq[k["h"]] = d[2]
    dq[k["r"]] = d @ rad_c
    dq[k["psi"]] = (d @ tan_c) / r
    dq[k["hp"]] = d[2]
    return dq


def motion_vocabulary(robot: rb.Robot) -> list[tuple[str, np.ndarray]]:
    """(words, parameter change (33,)) for the motions the unseen combinations are
    described with (see the module), in the order they are tried."""
    out = []
    for i in range(3):
        phi = float(robot.phi[i])
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        tangential = np.array([-math.sin(phi), math.cos(phi), 0.0])
        for name, d in (("radially", radial), ("vertically", np.array([0.0, 0.0, 1.0])),
                        ("tangentially", tangential)):
            out.append((f"leg {i + 1}: its base joint A_{i + 1} and platform joint C_{i + 1} moved "
                        f"together {name}", _joint_pair_vector(robot, i, d)))
    eps = 1e-6 * robot.drawing.b
    for k, ax in enumerate("xyz"):
        e = np.zeros(3)
        e[k] = eps
        dq = (_rigid_vector(robot, np.eye(3), e) - _rigid_vector(robot, np.eye(3), -e)) / (2 * eps)
        out.append((f"the whole robot moved along {ax} relative to the instrument", dq))
    h = 1e-7
    for k, ax in ((2, "z"), (0, "x"), (1, "y")):
        dq = (_rigid_vector(robot, _axis_rotation(k, h), np.zeros(3))
              - _rigid_vector(robot, _axis_rotation(k, -h), np.zeros(3))) / (2 * h)
        out.append((f"the whole robot turned about the {ax} axis relative to the instrument", dq))
    return out


def _components(v_scaled: np.ndarray, top: int = 6) -> str:
    """The largest components of a scaled direction, as words."""
    order = np.argsort(-np.abs(v_scaled))
    parts = []
    big = np.abs(v_scaled[order[0]])
    for j in order[:top]:
        if abs(v_scaled[j]) < 0.2 * big:
            break
        parts.append(f"{v_scaled[j]:+.2f} {rb.NAMES[j]}")
    return " ".join(parts)


def _describe_null(robot: rb.Robot, N: np.ndarray, scaling: Scaling) -> list[str]:
    """Words for the null space N (33, k) of the scaled Jacobian (orthonormal columns)."""
    k = N.shape[1]
    if k == 0:
        return []
    words: list[str] = []
    basis = np.zeros((rb.N_PARAMETERS, 0))
    for text, dq in motion_vocabulary(robot):
        v = dq / scaling.factors
        nv = np.linalg.norm(v)
        if nv == 0.0:
            continue
        v = v / nv
        if np.linalg.norm(v - N @ (N.T @ v)) > _NULL_TOL:
            continue  # seen by the data
        if basis.shape[1]:
            rest = v - basis @ (basis.T @ v)
            if np.linalg.norm(rest) < 0.1:
                continue  # spanned by the motions already named
        else:
            rest = v
        basis = np.column_stack([basis, rest / np.linalg.norm(rest)])
        named = ", ".join(rb.NAMES[j] for j in np.argsort(-np.abs(dq))
                          if abs(v[j]) >= 0.05 * np.abs(v).max())
        words.append(f"{text} (changes {named})")
        if basis.shape[1] == k:
            return words
    # what the vocabulary does not cover: the rest of the null space, by its components
    rest = N - basis @ (basis.T @ N)
    U, s, _ = np.linalg.svd(rest, full_matrices=False)
    for j in range(k - basis.shape[1]):
        words.append(f"a combination the data do not see (scaled units): {_components(U[:, j])}")
    return words


class Identifiability(NamedTuple):
    """What the data identify (see the module).

    ``rank``; ``identified`` (33,) bool, the parameters estimated (the others fixed at
    nominal); ``singular_values``: all of the scaled Jacobian's (min(m, 33)); ``rtol`` the
    rank threshold; ``scaling`` (:class:`Scaling`); ``null_space`` (33, 33 - rank): the
    unseen directions in scaled units (orthonormal); ``unidentifiable``: those in words;
    ``observability``: O1-O4 of the identified columns; ``condition_number`` of those
    columns (s_1 / s_p)."""

    rank: int
    identified: np.ndarray
    singular_values: np.ndarray
    rtol: float
    scaling: Scaling
    null_space: np.ndarray
    unidentifiable: list
    observability: dict
    condition_number: float

    @property
    def fixed(self) -> list[str]:
        return [rb.NAMES[j] for j in np.flatnonzero(~self.identified)]


def identifiability(robot: rb.Robot, data: Measurements | None = None, *, jacobian=None,
                    n_poses: int | None = None, rtol: float = RANK_RTOL) -> Identifiability:
    """What ``data`` (or a given unscaled identification ``jacobian`` (m, 33) of
    ``n_poses`` poses) can identify of ``robot`` (see the module)."""
    if not (0.0 < rtol < 1.0):
        raise MeasurementError(f"rank tolerance rtol = {rtol!r} must be between 0 and 1")
    scaling = scaling_of(robot)
    if jacobian is None:
        jacobian = identification_jacobian(robot, data)
        n_poses = data.n_poses
    Js = jacobian * scaling.factors / scaling.length
    if Js.shape[0] > Js.shape[1]:
        # R of Js = QR has Js's singular values, right singular vectors and pivoting
        Js = np.linalg.qr(Js, mode="r")
    _, s, Vt = np.linalg.svd(Js, full_matrices=True)
    rank = int(np.sum(s > rtol * s[0])) if len(s) and s[0] > 0 else 0
    N = Vt[rank:].T
    cols = pivot_columns(Js, rank)
    identified = np.zeros(rb.N_PARAMETERS, dtype=bool)
    identified[cols] = True
    obs = observability(Js[:, identified], n_poses or 1)
    sI = np.linalg.svd(Js[:, identified], compute_uv=False)
    cond = float(sI[0] / sI[-1]) if len(sI) and sI[-1] > 0 else math.inf
    words = _describe_null(robot, N, scaling)
    return Identifiability(rank, identified, s, rtol, scaling, N, words, obs, cond)
