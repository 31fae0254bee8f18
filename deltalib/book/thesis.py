"""The thesis as printed: its chapter 2 formulas and a faithful re-implementation of its
Appendix A GA fitness, kept apart from the library so that the book can compare them with
our models.  Its published numbers (Tables 6-1 to 6-4, side constraints, the selected
design) are defined in :mod:`deltalib.casestudy`, which this module reads.

Chapter 2 (``notebooks/01_kinematics.ipynb``):

The book's kinematics chapter checks a few printed formulas numerically; this module holds
them verbatim (in our symbols), next to a finite-difference Jacobian to judge them by.

* :func:`mobility`: the Gruebler-Kutzbach count F = lambda (n - j - 1) + sum f_i of
  section 2.2.1.
* :func:`h_as_printed`: eq. 2.39 as printed, with the leg angle phi_i read for theta_1i.
* :func:`jacobian_variants`: J = Jp^-1 J_theta assembled from eq. 2.33 or from the
  Appendix's rows, with J_theta from eq. 2.35 or eq. 2.38.
* :func:`fd_jacobian`: central differences of forward kinematics, dP/dtheta.

Chapters 5-6 and the Appendix:

Nothing here is used by the design code; it exists to answer, with computation, the
questions the case study raises (``notebooks/06_case_study.ipynb``).

The Appendix scripts (Level 1 "Genetic Algorithm") evaluate a design x0 = [a, b, f, e]:

* at **one point** px = py = 10, pz = sqrt(b^2 - a^2) + 1e-10 + 5, not over W_P;
* after converting f and e with ``(f/2)*tan(30 deg)`` (the inradius of an equilateral
  triangle of side f) into the base and platform radii;
* with the passive angle ``O2 = asin((pw - a*sin(O1))/b*sin(O3))``: MATLAB evaluates
  ``x/b*sin(O3)`` as ``(x/b)*sin(O3)``, so the sine multiplies instead of dividing
  (eq. 2.11 divides), and ``asin`` keeps O2 in [-90, 90] deg whatever the quadrant;
* returning [1/sigma_min(K), 1/eta] with K = inv(J J^T): the stiffness index and the
  *inverse* of the condition index, both minimised by ``gamultiobj``.

:func:`appendix_jacobian` follows those lines; ``theta2="corrected"`` replaces the O2
line by the relative angle atan2(pw - a sin O1, pu + c - a cos O1) - O1 that eqs. 2.10-2.11
give, and ``convert=False`` drops the conversion.  With both, it reproduces
:func:`deltalib.kinematics.jacobian` (a test checks it).
"""

from __future__ import annotations

import math

import numpy as np

from .. import casestudy
from ..design import dominates
from ..errors import DeltaError
from ..geometry import as_angles, as_points, Geometry, PHI
from ..kinematics import fk, ik
from ..stiffness import workspace_indices
from ..workspace import box_check, box_grid


__all__ = [
    "appendix_point", "appendix_plane", "appendix_jacobian", "appendix_indices",
    "appendix_fitness", "table_6_4_readings", "dominated_rows", "mobility", "h_as_printed",
    "jacobian_variants", "fd_jacobian",
]

_TAN30 = math.tan(math.radians(30.0))


def appendix_point(a: float, b: float) -> np.ndarray:
    """The single point at which the Appendix GA fitness evaluates a design."""
    return np.array([10.0, 10.0, math.sqrt(b * b - a * a) + 1e-10 + 5.0])


def appendix_jacobian(a, b, f, e, points, *, convert: bool = True, theta2: str = "appendix"):
    """J (v = J theta_dot) as the Appendix computes it, shape (..., 3, 3).

    ``f``, ``e``: the third and fourth design variables (fixed and moving platform);
    ``convert``: apply ``(f/2)*tan(30 deg)`` to both; ``theta2``: ``"appendix"`` (the
    script's line, see the module notes) or ``"corrected"``.  Raises
    :class:`DeltaError` where the script would print 'Posture Not Valid'.
    """
    if theta2 not in ("appendix", "corrected"):
        raise DeltaError(f"theta2={theta2!r}: choose 'appendix' or 'corrected'")
    P = np.asarray(points, float)
    px, py, pz = P[..., 0], P[..., 1], P[..., 2]
    r = f / 2 * _TAN30 if convert else f
    c = e / 2 * _TAN30 if convert else e
    JF, JI = [], []
    for O in PHI:
        pu = px * math.cos(O) + py * math.sin(O) - r
        pv = -px * math.sin(O) + py * math.cos(O)
        pw = pz
        O3 = np.arccos(pv / b)
        s3 = np.sin(O3)
        l0 = pu**2 + pw**2 + 2 * c * pu - 2 * a * pu + a**2 + c**2 - b**2 * s3**2 - 2 * a * c
        l1 = -4 * a * pw
        l2 = pw**2 + pu**2 + 2 * pu * c + 2 * a * pu + a**2 + c**2 - b**2 * s3**2 + 2 * a * c
        disc = l1 * l1 - 4 * l2 * l0
        if np.any(disc < 0) or np.any(np.isnan(O3)):
            raise DeltaError(f"Posture Not Valid (leg at {math.degrees(O):g} deg) for a={a}, b={b}, "
                             f"f={f}, e={e}")
        O1a = 2 * np.arctan((-l1 + np.sqrt(disc)) / (2 * l2))
        O1b = 2 * np.arctan((-l1 - np.sqrt(disc)) / (2 * l2))
        O1 = np.where(np.abs(O1a) <= np.abs(O1b), O1a, O1b)
        if theta2 == "appendix":
            O2 = np.arcsin((pw - a * np.sin(O1)) / b * s3)
        else:
            O2 = np.arctan2(pw - a * np.sin(O1), pu + c - a * np.cos(O1)) - O1
        JF.append(np.stack([np.cos(O1 + O2) * s3 * math.cos(O) - np.cos(O3) * math.sin(O),
                            np.cos(O1 + O2) * s3 * math.sin(O) + np.cos(O3) * math.cos(O),
                            np.sin(O1 + O2) * s3], axis=-1))
        JI.append(a * s3 * np.sin(O2))
    JF = np.stack(JF, axis=-2)
    JI = np.stack(JI, axis=-1)
    return np.linalg.solve(JF, JI[..., None, :] * np.eye(3))  # J = inv(JF) * JI


def appendix_indices(a, b, f, e, points, *, convert: bool = True, theta2: str = "appendix"):
    """(kappa_s, eta_s) from the Appendix's J: K = inv(J J^T), kappa_s = 1/min eig(K),
    eta_s = min eig / max eig, each shape (...,)."""
    J = appendix_jacobian(a, b, f, e, points, convert=convert, theta2=theta2)
    K = np.linalg.inv(J @ np.swapaxes(J, -1, -2))
    w = np.linalg.eigvalsh(K)
    return 1.0 / w[..., 0], w[..., 0] / w[..., -1]


def appendix_fitness(x0, *, convert: bool = True, theta2: str = "appendix"):
    """The Appendix GA fitness of x0 = [a, b, f, e]: (1/sigma_min, 1/eta) at
    :func:`appendix_point`, both minimised by the script."""
    a, b, f, e = (float(v) for v in x0)
    kappa, eta = appendix_indices(a, b, f, e, appendix_point(a, b), convert=convert, theta2=theta2)
    return float(kappa), float(1.0 / eta)


def appendix_plane(a: float, b: float) -> float:
    """Height z = sqrt(b^2 - a^2) + 1e-10 at which the Appendix scripts centre W_P
    ("plane"); the home position sqrt(b^2 - (R + a - r)^2) that section 6 names is
    the same only when R = r."""
    return math.sqrt(b * b - a * a) + 1e-10


def table_6_4_readings(grid=casestudy.GRID, box=casestudy.BOX, *, center: str = "home"):
    """Each row of Table 6-4 read as [a b R r] and as [a b r R] (the header's order).

    ``center``: "home" (the box centred at the home position, section 6 and Fig. 6-1) or
    "appendix" (at (0, 0, :func:`appendix_plane`)).  Returns a list (one entry per row)
    of dicts keyed by the reading ("abRr", "abrR"), each with ``corners_inside`` and
    ``box_inside`` (:func:`deltalib.workspace.box_check`), and ``kappa_W``, ``eta_W``
    over the grid of W_P (None when a grid point is outside W, with ``why``).
    """
    if center not in ("home", "appendix"):
        raise DeltaError(f"center={center!r}: choose 'home' or 'appendix'")

    out = []
    for (c1, c2, c3, c4), _ in casestudy.TABLE_6_4:
        row = {}
        for name, (R, r) in (("abRr", (c3, c4)), ("abrR", (c4, c3))):
            g = Geometry(a=c1, b=c2, R=R, r=r)
            ctr = g.home if center == "home" else np.array([0.0, 0.0, appendix_plane(c1, c2)])
            chk = box_check(g, box, ctr)
            entry = {"corners_inside": chk.corners_inside, "box_inside": chk.box_inside,
                     "kappa_W": None, "eta_W": None, "why": None}
            try:
                entry["kappa_W"], entry["eta_W"] = workspace_indices(g, box_grid(box, ctr, grid))
            except DeltaError as exc:
                entry["why"] = str(exc).split(":")[0]
            row[name] = entry
        out.append(row)
    return out


def dominated_rows(pairs, *, maximise_eta: bool):
    """Indices of the (eta, kappa) pairs dominated by another pair, with kappa minimised
    and eta maximised (``maximise_eta=True``) or minimised (the thesis's wording)."""
    F = [((-e if maximise_eta else e), k) for e, k in pairs]
    return [i for i, fi in enumerate(F) if any(dominates(fj, fi) for j, fj in enumerate(F) if j != i)]


# --- chapter 2 formulas as printed ---------------------------------------------------
def mobility(n_links: int, freedoms, lam: int = 6) -> int:
    """Gruebler-Kutzbach mobility F = lam (n - j - 1) + sum_i f_i (section 2.2.1).

    ``n_links`` counts every rigid body including the base, ``freedoms`` lists the
    freedom f_i of each of the j joints, ``lam`` = 6 in space (3 in the plane).
    """
    freedoms = [int(f) for f in freedoms]
    return lam * (int(n_links) - len(freedoms) - 1) + sum(freedoms)


def h_as_printed(geometry: Geometry, points) -> np.ndarray:
    """Eq. 2.39 exactly as printed, with phi_i in place of theta_1i, shape (..., 3).

    (x cos phi + y cos phi - R - r)^2 + (x sin phi - y cos phi)^2 + z^2 + a^2 - b^2, squared,
    minus 4 a^2 ((x cos phi + y cos phi - R - r)^2 + z^2).  Compare
    :func:`deltalib.workspace.h`, where the first bracket is x cos phi + y sin phi + r - R.
    """
    P = as_points(points)
    x, y, z = P[..., 0:1], P[..., 1:2], P[..., 2:3]
    c, s = np.cos(PHI), np.sin(PHI)
    a, b = geometry.a, geometry.b
    u = x * c + y * c - geometry.R - geometry.r
    v = x * s - y * c
    q = u * u + v * v + z * z + a * a - b * b
    return q * q - 4.0 * a * a * (u * u + z * z)


def _rows(phi, theta2, theta3, sign):
    """Rows (J_ix, J_iy, J_iz) with the cos(theta_3) terms carrying ``sign`` as in
    J_ix = s3 c2 cos(phi) + sign c3 sin(phi), J_iy = -sign s3 c2 sin(phi)... see callers."""
    s3, c3 = np.sin(theta3), np.cos(theta3)
    c2, s2 = np.cos(theta2), np.sin(theta2)
    cp, sp = np.cos(phi), np.sin(phi)
    if sign > 0:  # eq. 2.33 as printed
        jx = s3 * c2 * cp + c3 * sp
        jy = -s3 * c2 * sp + c3 * cp
    else:  # the Appendix
        jx = s3 * c2 * cp - c3 * sp
        jy = s3 * c2 * sp + c3 * cp
    return np.stack([jx, jy, s3 * s2], axis=-1)


def jacobian_variants(geometry: Geometry, points) -> dict[str, np.ndarray]:
    """J = Jp^-1 J_theta (v = J theta_dot) built four ways from the thesis's formulas.

    Passive angles come from :func:`deltalib.ik` (theta_2 measured from x_i, as eqs.
    2.10-2.11 compute it; theta_2 - theta_1 is the angle from A_iB_i that the text and
    the Appendix use).  Keys:

    ``"eq 2.33 + eq 2.38"``: rows of eq. 2.33 with the absolute theta_2, J_theta of eq. 2.38.
    ``"Appendix + eq 2.38"``: the Appendix's rows (cos(theta_1 + theta_2) with the relative
    theta_2, i.e. the absolute angle), J_theta of eq. 2.38.
    ``"Appendix + eq 2.35"``: the same rows, J_theta = -a sin(theta_2) sin(theta_3) with
    the relative theta_2 (eq. 2.35; its minus sign comes from eq. 2.34's omega = -theta_dot).
    ``"eq 2.33 + eq 2.35"``: both printed forms together.

    Returns a dict of arrays of shape (..., 3, 3).
    """
    P = as_points(points)
    sol = ik(geometry, P, passive=True)
    t1, t2abs, t3 = sol.theta1, sol.theta2, sol.theta3
    t2rel = t2abs - t1
    a = geometry.a
    rows_233 = _rows(PHI, t2abs, t3, +1)
    rows_app = _rows(PHI, t2abs, t3, -1)  # cos(O11 + O21) with O21 relative = absolute angle
    jt_238 = a * np.sin(t2abs - t1) * np.sin(t3)
    jt_235 = -a * np.sin(t2rel) * np.sin(t3)
    out = {}
    for name, rows, jt in (("eq 2.33 + eq 2.38", rows_233, jt_238),
                           ("Appendix + eq 2.38", rows_app, jt_238),
                           ("Appendix + eq 2.35", rows_app, jt_235),
                           ("eq 2.33 + eq 2.35", rows_233, jt_235)):
        out[name] = np.linalg.solve(rows, jt[..., :, None] * np.eye(3))
    return out


def fd_jacobian(geometry: Geometry, theta, step: float = 1e-5) -> np.ndarray:
    """Central differences of :func:`deltalib.fk`: dP/dtheta_j, shape (..., 3, 3).

    ``step`` in radians; the error is O(step^2) plus rounding O(eps / step).
    """
    th = as_angles(theta)
    cols = []
    for j in range(3):
        d = np.zeros(3)
        d[j] = step
        cols.append((fk(geometry, th + d) - fk(geometry, th - d)) / (2.0 * step))
    return np.stack(cols, axis=-1)
