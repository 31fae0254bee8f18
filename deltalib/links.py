"""Links that bend: the arms' and the rods' compliance in series with the actuators, and the
lowest natural frequency.

The thesis's stiffness model (chapter 2 of the book, :mod:`deltalib.stiffness`) counts the
actuators only: K = k (J J^T)^-1 with rigid links.  Here each upper arm is an elastic beam
clamped to its motor's shaft, which is itself a torsional spring k (N m/rad), and each
rod an elastic bar; the platform is a rigid body whose six displacements the three legs
restrain (a small finite-element model with one beam per arm, solved in closed form):

* **arm i**: a straight prismatic Euler-Bernoulli beam of length a_i from the actuator
  axis to the elbow B_i, of a stated section and material (:class:`Section`: a tube or a
  rectangle, E and G given).  Its tip compliance in the arm's frame (r along the arm, t
  the tangent in its plane, k = r x t the actuator axis) is the cantilever's: axial
  a / (E A); in-plane bending a^3 / (3 E I_k), a^2 / (2 E I_k), a / (E I_k) (force along
  t, moment about k); out-of-plane bending with I_t; torsion a / (G J).  The actuator
  adds (a t, k) (a t, k)^T / k_act: its turn psi about k moves the tip by a t psi;
* **the parallelogram of leg i**: two rods (spacing ``rod_spacing``, along the actuator
  axis) from the elbow's cross bar to the platform's, parallel to the rod direction n_i,
  each an axial spring b_i / (E A_rod) (or rigid), with ball joints at both ends;
* **the platform**: rigid, at P; a force at P moves it and turns it.

Leg i's two rod forces lambda (tension) then satisfy (G_e C_arm G_e^T + C_rod) lambda =
G_p u_p, with G_p, G_e the rods' elongation per platform and elbow displacement and C_arm
the arm's tip compliance (6 x 6, in the base frame), so the leg's stiffness on the
platform is K_i = G_p^T (G_e C_arm G_e^T + C_rod)^-1 G_p (6 x 6, rank 2).  The platform's
stiffness K = sum_i K_i; under a force at P (no moment) its translational stiffness is the
Schur complement K_tt - K_tr K_rr^-1 K_rt (the platform free to turn as the legs let it).
With stiff links this tends to the thesis's k (J J^T)^-1 (the tests hold it there, and
the whole model against an independent finite-element assembly and, at home, against the
closed-form series springs of each leg).

**Natural frequency.**  The lowest natural frequency of the platform on these springs is
f = sqrt(lambda_min(M^-1 K)) / (2 pi), with M the moving mass: by default the platform, the
payload and the rods' share at the platform (m I, :attr:`deltalib.dynamics.Masses.moving_kg`),
with ``arms=True`` also the arms' and motors' inertia seen at the platform,
J^-T diag(I) J^-1 (:meth:`deltalib.dynamics.Dynamics.cartesian_mass_matrix`; exact for the
actuators' springs, an approximation when the arms themselves bend).

Units: SI throughout (N/m inside; the reports in N/mm), the robot's lengths converted by
its unit (:func:`deltalib.dynamics.metres_per_unit`); sections in metres, E and G in Pa.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import interrupt
from . import kinematics as _kinematics
from .dynamics import Dynamics, Masses, Motor, metres_per_unit
from .errors import DeltaError, InputError
from .geometry import as_points
from .robot import as_robot

__all__ = [
    "Section", "tube", "rect", "solid", "parse_section", "Links", "DEFAULT_SPACING",
    "arm_compliance", "lumped_stiffness", "link_stiffness", "LinkStiffness", "compare_stiffness",
    "natural_frequencies", "lowest_frequency", "SECTION_KINDS",
]

#: The rods' spacing when none is given, as a fraction of the arm length a (an assumption:
#: the thesis does not draw the parallelogram; industrial Deltas have cross bars of about
#: a fifth to a third of their arm).
DEFAULT_SPACING = 0.25
SECTION_KINDS = ("tube", "rect", "solid")
#: Points per pass of :func:`lowest_frequency` (a map is evaluated in chunks; Ctrl-C is
#: acted on between two).
FREQUENCY_CHUNK = 1 << 15


def _positive(name: str, value, *, zero: bool = False) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name} = {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not zero):
        raise InputError(f"{name} = {v:g} must be {'non-negative' if zero else 'positive'} and finite")
    return v


@dataclass(frozen=True)
class Section:
    """A prismatic link's cross-section and material, SI.

    ``kind``: "tube" (outer and inner diameter), "rect" (``width`` along the actuator axis,
    ``height`` in the arm's plane) or "solid" (a round bar).  ``E``, ``G``: Young's and the
    shear modulus, Pa (G is needed for an arm's torsion, not for a rod).  Properties:
    ``area`` (m^2), ``I_axis`` (second moment for bending in the arm's plane, about the
    actuator axis), ``I_tangent`` (for bending out of it), ``J`` (torsion constant), m^4.
    """

    kind: str
    dims: tuple
    E: float
    G: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in SECTION_KINDS:
            raise InputError(f"section kind {self.kind!r}: choose one of {', '.join(SECTION_KINDS)}")
        object.__setattr__(self, "E", _positive(f"{self.kind} E", self.E))
        if self.G is not None:
            object.__setattr__(self, "G", _positive(f"{self.kind} G", self.G))
        if self.kind == "tube":
            od, idia = (_positive("tube OD", self.dims[0]), _positive("tube ID", self.dims[1], zero=True))
            if not idia < od:
                raise InputError(f"tube ID = {idia:g} must be smaller than OD = {od:g}")
            dims = (od, idia)
        elif self.kind == "rect":
            dims = (_positive("rect width", self.dims[0]), _positive("rect height", self.dims[1]))
        else:
            dims = (_positive("solid diameter", self.dims[0]),)
        object.__setattr__(self, "dims", dims)

    @property
    def area(self) -> float:
        if self.kind == "tube":
            od, idia = self.dims
            return math.pi * (od * od - idia * idia) / 4.0
        if self.kind == "rect":
            return self.dims[0] * self.dims[1]
        return math.pi * self.dims[0] ** 2 / 4.0

    @property
    def I_axis(self) -> float:
        """Second moment for bending in the arm's plane (deflection along its tangent)."""
        if self.kind == "rect":
            w, h = self.dims
            return w * h**3 / 12.0
        return self._round_I()

    @property
    def I_tangent(self) -> float:
        """Second moment for bending out of the arm's plane (deflection along the axis)."""
        if self.kind == "rect":
            w, h = self.dims
            return h * w**3 / 12.0
        return self._round_I()

    def _round_I(self) -> float:
        od, idia = self.dims if self.kind == "tube" else (self.dims[0], 0.0)
        return math.pi * (od**4 - idia**4) / 64.0

    @property
    def J(self) -> float:
        """Torsion constant, m^4: the polar moment 2 I of a round section (exact); for a
        rectangle of sides w >= t, w t^3 (1/3 - 0.21 (t/w) (1 - (t/w)^4 / 12)) (Roark's
        formulas, Young and Budynas 2002, within 1 % for any aspect ratio)."""
        if self.kind == "rect":
            w, t = max(self.dims), min(self.dims)
            return w * t**3 * (1.0 / 3.0 - 0.21 * (t / w) * (1.0 - (t / w) ** 4 / 12.0))
        return 2.0 * self._round_I()

    def describe(self) -> str:
        dims = {"tube": "OD {0:g} m, ID {1:g} m", "rect": "{0:g} m wide (along the axis), {1:g} m high",
                "solid": "diameter {0:g} m"}[self.kind].format(*self.dims)
        g = "" if self.G is None else f", G = {self.G:g} Pa"
        return f"{self.kind} {dims}, E = {self.E:g} Pa{g}"


def tube(od: float, id: float, E: float, G: float | None = None) -> Section:  # noqa: A002
    """A round tube of outer and inner diameters ``od``, ``id`` (m), moduli E, G (Pa)."""
    return Section("tube", (od, id), E, G)


def rect(width: float, height: float, E: float, G: float | None = None) -> Section:
    """A rectangle ``width`` (along the actuator axis) by ``height`` (in the arm's plane), m."""
    return Section("rect", (width, height), E, G)


def solid(d: float, E: float, G: float | None = None) -> Section:
    """A solid round bar of diameter ``d`` (m)."""
    return Section("solid", (d,), E, G)


def parse_section(text: str, *, what: str = "--link", need_g: bool = True) -> Section:
    """A section from ``KIND:numbers``: ``tube:OD,ID,E,G``, ``rect:W,H,E,G`` or
    ``solid:D,E,G`` (SI: m and Pa; G may be left out where ``need_g`` is False)."""
    kind, sep, rest = str(text).partition(":")
    counts = {"tube": 4, "rect": 4, "solid": 3}
    g = ",G" if need_g else "[,G]"
    forms = {"tube": f"tube:OD,ID,E{g}", "rect": f"rect:W,H,E{g}", "solid": f"solid:D,E{g}"}
    if not sep or kind not in counts:
        raise InputError(f"{what} {text!r:.60}: expected {' or '.join(forms.values())} (m and Pa)")
    try:
        vals = [float(v) for v in rest.split(",")] if rest.strip() else []
    except ValueError:
        raise InputError(f"{what} {text!r:.60}: expected numbers as in {forms[kind]} (m and Pa)") from None
    n = counts[kind]
    if len(vals) == n - 1 and not need_g:
        vals.append(None)
    if len(vals) != n:
        count = f"{n}" if need_g else f"{n - 1} or {n}"
        raise InputError(f"{what} {text!r:.60}: expected {forms[kind]} ({count} numbers, m and Pa)")
    *dims, E, G = vals
    return Section(kind, tuple(dims), E, G)


@dataclass(frozen=True)
class Links:
    """The links' elasticity: ``arm`` (the upper arms' :class:`Section`, E and G both
    needed), ``rod`` (one rod's section, or None for rigid rods), ``rod_spacing_m`` (the
    distance between a parallelogram's two rods, m; None: :data:`DEFAULT_SPACING` times
    each arm's length)."""

    arm: Section
    rod: Section | None = None
    rod_spacing_m: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.arm, Section):
            raise InputError(f"Links.arm must be a Section, got {type(self.arm).__name__}")
        if self.arm.G is None:
            raise InputError("the arm's section needs its shear modulus G (Pa) for the torsion")
        if self.rod is not None and not isinstance(self.rod, Section):
            raise InputError(f"Links.rod must be a Section or None, got {type(self.rod).__name__}")
        if self.rod_spacing_m is not None:
            object.__setattr__(self, "rod_spacing_m", _positive("rod_spacing_m", self.rod_spacing_m))


def arm_compliance(a_m: float, section: Section, k: float | None) -> np.ndarray:
    """The arm's tip compliance (6, 6) in its own frame (r, t, k), SI: [displacement;
    rotation] of the elbow per [force; moment] there; the cantilever's terms and, with
    ``k`` (N m/rad), the actuator's turn about the axis (module notes)."""
    L, E, G = float(a_m), section.E, section.G
    A, Ik, It, J = section.area, section.I_axis, section.I_tangent, section.J
    C = np.zeros((6, 6))
    C[0, 0] = L / (E * A)                                   # axial
    C[1, 1] = L**3 / (3 * E * Ik)                           # force along t: bends about k
    C[1, 5] = C[5, 1] = L**2 / (2 * E * Ik)
    C[5, 5] = L / (E * Ik)
    C[2, 2] = L**3 / (3 * E * It)                           # force along k: bends about -t
    C[2, 4] = C[4, 2] = -L**2 / (2 * E * It)
    C[4, 4] = L / (E * It)
    C[3, 3] = L / (G * J)                                   # torsion about r
    if k is not None:
        h = np.array([0.0, L, 0.0, 0.0, 0.0, 1.0])
        C += np.outer(h, h) / k
    return C


def _k(k) -> float:
    return _positive("actuator stiffness k (N m/rad)", k)


def lumped_stiffness(model, points, *, k: float, unit: str | None = None) -> np.ndarray:
    """The thesis's K = k (J J^T)^-1 in N/m (k in N m/rad, J in m/rad), (..., 3, 3), for a
    drawing or a robot as built."""
    k = _k(k)
    s = metres_per_unit(model, unit)
    fac = _kinematics.jacobian(model, as_points(points), factors=True)
    jth = np.diagonal(fac.Jtheta, axis1=-2, axis2=-1) * s
    return k * np.einsum("...i,...ij,...ik->...jk", 1.0 / jth**2, fac.Jp, fac.Jp)


def _cross_rows(r, n):
    return np.cross(r, n)


def link_stiffness(model, points, links: Links, *, k: float, unit: str | None = None,
                   platform: bool = False) -> np.ndarray:
    """The platform's translational stiffness with elastic links in series with the
    actuators, (..., 3, 3), N/m (module notes).  ``k``: the actuators' torsional stiffness,
    N m/rad.  With ``platform`` the whole 6 x 6 stiffness (force and moment at P per
    displacement and rotation) instead."""
    if not isinstance(links, Links):
        raise InputError(f"links must be a Links, got {type(links).__name__}")
    k = _k(k)
    s = metres_per_unit(model, unit)
    robot = as_robot(model)
    P = as_points(points)
    theta = _kinematics.ik(model, P)
    _kinematics.jacobian(model, P)  # refuses singular poses, naming them
    L = robot.legs
    t = theta + L.theta0
    c, sn = np.cos(t)[..., None], np.sin(t)[..., None]
    r_hat = c * L.u + sn * L.w
    t_hat = -sn * L.u + c * L.w
    k_hat = np.broadcast_to(np.cross(L.u, L.w), r_hat.shape)
    a = L.a * s
    B = L.A * s + a[:, None] * r_hat
    C = (P[..., None, :] + L.c) * s
    n = C - B
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    # the arms' tip compliance in the base frame: T C_local T^T, T = diag(R, R)
    R = np.stack([r_hat, t_hat, k_hat], axis=-1)                  # columns r, t, k
    C_loc = np.stack([arm_compliance(a[i], links.arm, k) for i in range(3)])
    T = np.zeros(R.shape[:-2] + (6, 6))
    T[..., :3, :3] = R
    T[..., 3:, 3:] = R
    C_arm = T @ C_loc @ np.swapaxes(T, -1, -2)
    spacing = links.rod_spacing_m if links.rod_spacing_m is not None else DEFAULT_SPACING * a
    half = 0.5 * np.broadcast_to(spacing, (3,))
    rows_p, rows_e = [], []
    for sign in (1.0, -1.0):
        off = sign * half[:, None] * k_hat                         # along the axis
        r_p = L.c * s + off
        rows_p.append(np.concatenate([n, np.cross(r_p, n)], axis=-1))
        rows_e.append(-np.concatenate([n, np.cross(off, n)], axis=-1))
    Gp = np.stack(rows_p, axis=-2)                                  # (..., 3 legs, 2 rods, 6)
    Ge = np.stack(rows_e, axis=-2)
    X = Ge @ C_arm @ np.swapaxes(Ge, -1, -2)
    if links.rod is not None:
        c_rod = (L.b * s) / (links.rod.E * links.rod.area)
        X = X + c_rod[:, None, None] * np.eye(2)
    K6 = np.einsum("...lri,...lrs,...lsj->...ij", Gp, np.linalg.inv(X), Gp)
    if platform:
        return K6
    Ktt, Ktr, Krr = K6[..., :3, :3], K6[..., :3, 3:], K6[..., 3:, 3:]
    return Ktt - Ktr @ np.linalg.solve(Krr, np.swapaxes(Ktr, -1, -2))


class LinkStiffness(NamedTuple):
    """The stiffness without and with the links at some points, N/mm: ``without`` and
    ``with_links`` (..., 3, 3) matrices, ``min_without`` and ``min_with`` (...,) their
    smallest eigenvalues (the stiffness in the weakest direction), ``ratio`` (...,)
    min_with / min_without (how much of the actuators' stiffness the links leave)."""

    without: np.ndarray
    with_links: np.ndarray
    min_without: np.ndarray
    min_with: np.ndarray
    ratio: np.ndarray


def compare_stiffness(model, points, links: Links, *, k: float, unit: str | None = None) -> LinkStiffness:
    """The stiffness at ``points`` without and with the links (:class:`LinkStiffness`, N/mm)."""
    K0 = lumped_stiffness(model, points, k=k, unit=unit) * 1e-3
    K1 = link_stiffness(model, points, links, k=k, unit=unit) * 1e-3
    m0 = np.linalg.eigvalsh(K0)[..., 0]
    m1 = np.linalg.eigvalsh(K1)[..., 0]
    return LinkStiffness(K0, K1, m0, m1, m1 / m0)


def natural_frequencies(K, M) -> np.ndarray:
    """The natural frequencies (..., 3), Hz, ascending, of stiffness K (N/m) and mass M
    (kg), each (..., 3, 3) symmetric positive definite: sqrt(eig(M^-1 K)) / (2 pi)."""
    K = np.asarray(K, float)
    M = np.asarray(M, float)
    Lc = np.linalg.cholesky(M)
    Li = np.linalg.inv(Lc)
    A = Li @ K @ np.swapaxes(Li, -1, -2)
    lam = np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))
    if np.any(lam <= 0):
        raise DeltaError("the stiffness is not positive definite at some point: no natural frequency")
    return np.sqrt(lam) / (2.0 * math.pi)


def lowest_frequency(model, points, masses: Masses, *, k: float, unit: str | None = None,
                     links: Links | None = None, motor: Motor | None = None,
                     arms: bool = False) -> np.ndarray:
    """The lowest natural frequency f = sqrt(lambda_min(M^-1 K)) / (2 pi) at ``points``
    (...,), Hz: K with the links (``links``) or the actuators' alone, M the moving mass
    (``arms``: also the arms and the motors of ``motor`` seen at the platform)."""
    P = as_points(points)
    dyn = Dynamics(model, masses, motor, unit=unit)
    flat = P.reshape(-1, 3)
    out = np.empty(len(flat))
    for i in range(0, len(flat), FREQUENCY_CHUNK):  # a map: chunks, a safe point before each
        interrupt.check()
        pts = flat[i:i + FREQUENCY_CHUNK]
        K = (lumped_stiffness(model, pts, k=k, unit=unit) if links is None
             else link_stiffness(model, pts, links, k=k, unit=unit))
        out[i:i + FREQUENCY_CHUNK] = natural_frequencies(K, dyn.cartesian_mass_matrix(pts, arms=arms))[..., 0]
    return out.reshape(P.shape[:-1])
