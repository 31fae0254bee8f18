"""The Delta's workspace W as an intersection of three tori (thesis section 2.3.2).

Leg i can close at P exactly when the platform joint C_i lies at distance b from the
circle of radius a that the elbow B_i sweeps about A_i.  In leg coordinates (u_i, v_i,
w_i) of :func:`deltalib.kinematics.leg_coordinates` this is the torus inequality

    h_i(G, P) = (u_i^2 + v_i^2 + w_i^2 + a^2 - b^2)^2 - 4 a^2 (u_i^2 + w_i^2) <= 0,

eq. 2.39 with u_i = x cos phi_i + y sin phi_i + r - R and v_i = -x sin phi_i + y cos phi_i.
(The thesis prints the first bracket as ``x cos theta_1i + y cos theta_1i - R - r``: the
angle there must be the leg's fixed position phi_i, the second cosine a sine, and the
platform radius enters with the opposite sign of the base radius, since C_i = P + r e_i.)
h_i = 0 is a spindle torus when b > a, and h_i <= 0 the solid spindle torus minus its
inner "lemon" (points within b of every point of the elbow's circle), not a plain solid
torus.  W contains poses behind type II surfaces; :mod:`deltalib.usable` computes the
part a machine can use.  h_i is -1 times the discriminant of the inverse-kinematics quadratic of eq. 2.9, so
``h_i <= 0`` and "ik succeeds" are the same test.

A prescribed box W_P (eqs. 2.40-2.41) is checked two ways: the thesis's test of its eight
corners, and a search over the whole box, which matters because W is not convex.

Every function computes in the scaled units of :mod:`deltalib.geometry`; h_i, in length^4,
is scaled back only by :func:`h` itself (which refuses a value beyond the range of a
float), the tests of W use its sign.

Every function takes a drawing or a robot (:class:`~deltalib.robot.Robot`): a nominal
robot is computed as its drawing, a built one by its own legs (:func:`deltalib.robot.torus`:
h_i = G_i^2 - E_i^2 - F_i^2 of leg i's closure, minus the discriminant of its inverse
kinematics, with its own a_i, b_i, joints and axes), in its unit, unscaled; its torus
functions also run on the compiled kernels (``backend``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import optimize

from . import backend as _backend
from . import budget, casestudy
from . import robot as _robot
from .errors import DeltaError, InputError, scaled_value
from .geometry import Geometry, as_points, from_unit, to_unit
from .kernels.status import ROBOT_REACH
from .kinematics import leg_coordinates

__all__ = [
    "h",
    "inside",
    "box_corners",
    "box_grid",
    "box_axes",
    "grid_of_axes",
    "grid_slabs",
    "SLAB_POINTS",
    "BoxCheck",
    "box_check",
    "workspace_field",
    "sample_workspace",
    "THESIS_GRID",
]

#: Grid of the prescribed box used by the thesis's Level 1: 80 x 80 x 40 = 256,000 points.
THESIS_GRID = casestudy.GRID


def h(geometry: Geometry, points, *, backend: str = "auto") -> np.ndarray:
    """Torus functions h_i(G, P) of eq. 2.39 (corrected, see module notes), shape (..., 3).

    Units: length^4.  Negative inside leg i's reach, zero on its boundary.  A value beyond
    the range of a float (lengths of 1e77 and more) raises
    :class:`~deltalib.errors.RangeError`; :func:`inside` needs only the signs.
    ``backend`` ("numpy", "numba", "auto") chooses a built robot's path (``"auto"``: the
    kernels from :data:`deltalib.robot.AUTO_MIN_POINTS` points); a drawing has one, numpy.
    """
    robot = _robot.as_built(geometry)
    if robot is not None:
        return _robot_h(robot, points, backend)
    geometry = _robot.drawing_of(geometry)
    _backend.select(backend)
    return from_unit(_h(geometry.reduced(), to_unit(geometry, as_points(points))),
                     4 * geometry.unit_exp, what="h_i", unit=" length^4")


def _robot_h(robot, points, backend: str = "numpy") -> np.ndarray:
    """A built robot's h_i at points (..., 3) (validated here), on ``backend``."""
    P = to_unit(robot, as_points(points))
    kern = _robot._kernels(backend, P.size // 3)
    if kern is None:
        return _robot.torus(robot, P)
    out, _, _ = _backend.kernels().map_robot(ROBOT_REACH, P.reshape(-1, 3), _robot.leg_table(robot), 0.0)
    return np.ascontiguousarray(out.T).reshape(P.shape)


def _h_of(model, P) -> np.ndarray:
    """h_i at validated points P in the units ``model`` computes in: a reduced drawing's
    (:func:`_h`) or a built robot's (numpy)."""
    if isinstance(model, _robot.Robot):
        return _robot.torus(model, P)
    return _h(model, P)


def _h(geometry: Geometry, P) -> np.ndarray:
    """h_i at validated points P in the units of ``geometry`` (no scaling)."""
    u, v, w = leg_coordinates(geometry, P)
    a, b = geometry.a, geometry.b
    s = u * u + v * v + w * w + (a * a - b * b)
    return s * s - 4.0 * a * a * (u * u + w * w)


def inside(geometry: Geometry, points, *, strict: bool = False, backend: str = "auto") -> np.ndarray:
    """True where P is in W: every h_i <= 0 (``strict``: every h_i < 0, eq. 2.41), shape (...,).
    ``backend`` as in :func:`h` (a built robot's path)."""
    robot = _robot.as_built(geometry)
    if robot is not None:
        hv = _robot_h(robot, points, backend)
        return np.all(hv < 0.0, axis=-1) if strict else np.all(hv <= 0.0, axis=-1)
    geometry = _robot.drawing_of(geometry)
    _backend.select(backend)
    hv = _h(geometry.reduced(), to_unit(geometry, as_points(points)))
    return np.all(hv < 0.0, axis=-1) if strict else np.all(hv <= 0.0, axis=-1)


def _box_args(size, center) -> tuple[np.ndarray, np.ndarray]:
    size = np.asarray(size, dtype=float)
    if size.shape != (3,):
        raise InputError(f"box size must be three lengths LX, LY, LZ; got {size.tolist()}")
    if not np.all(np.isfinite(size)) or np.any(size <= 0.0):
        raise InputError(f"box size must be positive and finite; got {size.tolist()}")
    center = as_points(center, "box center")
    if center.shape != (3,):
        raise InputError(f"box center must be one point (x, y, z); got shape {center.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        ends = np.concatenate([center - 0.5 * size, center + 0.5 * size])
    if not np.all(np.isfinite(ends)):
        raise InputError(f"box of size {size.tolist()} about {center.tolist()} reaches beyond the "
                         "range of a float")
    return size, center


def box_corners(size, center) -> np.ndarray:
    """The eight corners of the axis-aligned box of edge lengths ``size`` about ``center``, (8, 3)."""
    size, center = _box_args(size, center)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return center + 0.5 * signs * size


def box_grid(size, center, n=THESIS_GRID) -> np.ndarray:
    """Regular grid over the box including its faces, shape (nx, ny, nz, 3).

    ``n`` is the number of points along x, y and z (default: the thesis's 80 x 80 x 40 =
    256,000).  An int gives the same count along every axis.
    """
    axes = box_axes(size, center, n)
    shape = tuple(len(v) for v in axes)
    budget.check_grid("the box", shape, budget.GRID_BYTES_PER_POINT)
    return grid_of_axes(*axes)


def grid_of_axes(xs, ys, zs) -> np.ndarray:
    """The grid xs x ys x zs, shape (nx, ny, nz, 3), filled coordinate by coordinate: it is
    the only array of its size (np.stack over np.meshgrid holds twice as much at its
    peak); the same values."""
    grid = np.empty((len(xs), len(ys), len(zs), 3))
    grid[..., 0] = xs[:, None, None]
    grid[..., 1] = ys[None, :, None]
    grid[..., 2] = zs[None, None, :]
    return grid


def box_axes(size, center, n=THESIS_GRID) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three axes (xs, ys, zs) of :func:`box_grid`'s grid (the same values, faces
    included), validated as it validates them; nothing per grid point is allocated."""
    size, center = _box_args(size, center)
    n = (n, n, n) if np.isscalar(n) else tuple(n)
    if len(n) != 3 or any(int(k) < 2 for k in n):
        raise InputError(f"grid must be at least 2 points per axis; got {n}")
    return tuple(np.linspace(c - s / 2, c + s / 2, int(k)) for c, s, k in zip(center, size, n))


#: Most points of one slab of :func:`grid_slabs` (at least one x-plane is always whole).
SLAB_POINTS = 1 << 16


def grid_slabs(axes, max_points: int | None = None):
    """The grid xs x ys x zs in slabs of whole x-planes, about ``max_points`` points each
    (default :data:`SLAB_POINTS`; one plane when a plane is larger): yields
    ``(start, points)``, ``points`` of shape
    (k ny nz, 3) and ``start`` the flat index (x slowest, z fastest, as :func:`box_grid`)
    of its first point.  The slabs in order are the grid's points in order, so a
    reduction over them equals one over the whole grid, in bounded memory."""
    xs, ys, zs = (np.asarray(v, float) for v in axes)
    plane = len(ys) * len(zs)
    step = max(1, int(SLAB_POINTS if max_points is None else max_points) // max(plane, 1))
    for i in range(0, len(xs), step):
        yield i * plane, grid_of_axes(xs[i:i + step], ys, zs).reshape(-1, 3)


class BoxCheck(NamedTuple):
    """Result of :func:`box_check`.

    ``corners_inside``: the thesis's test (eq. 2.41), all eight corners strictly inside W.
    ``box_inside``: no point of the box found outside W (h_i <= 0 everywhere searched).
    ``outside_point``: a point of the box outside W, or None.  ``worst_h``: the largest
    h_i found over the box, length^4 (negative means a margin; +-inf when its magnitude is
    beyond the range of a float, lengths of 1e77 and more).  ``worst_h_relative``: the same
    divided by 4 a^2 b^2, dimensionless, always finite.
    """

    corners_inside: bool
    box_inside: bool
    outside_point: np.ndarray | None
    worst_h: float
    worst_h_relative: float = float("nan")


def box_check(geometry: Geometry, size, center=None, *, n: int = 21) -> BoxCheck:
    """Is the prescribed box W_P inside the workspace W (eqs. 2.40-2.41)?

    Reports both the thesis's eight-corner test and a check of the whole box: every h_i
    on an n x n x n grid over the box (faces included), then a bounded local maximisation
    of each h_i from its worst grid point, so that a bulge of the complement of W between
    grid points is still found.  The whole-box answer is a careful search, not a proof;
    :mod:`deltalib.interval` (when available) certifies it.

    Parameters
    ----------
    size : (LX, LY, LZ) edge lengths.
    center : (x, y, z), default the home position ``geometry.home``.
    n : grid points per axis for the search.

    A built robot's legs have their own a_i, b_i: ``worst_h_relative`` divides the worst
    h_i by 4 a_i^2 b_i^2 of its leg.
    """
    geometry = _robot.as_built(geometry) or _robot.drawing_of(geometry)
    built = isinstance(geometry, _robot.Robot)
    center = geometry.home if center is None else center
    corners = box_corners(size, center)
    size, center = _box_args(size, center)
    to_unit(geometry, corners, "box corner")  # refuses a box too far for the arithmetic
    corners_inside = bool(inside(geometry, corners, strict=True, backend="numpy").all())
    e = geometry.unit_exp
    g = geometry if built else geometry.reduced()  # scaled units from here
    size_s, center_s = (np.ldexp(size, -e), np.ldexp(center, -e)) if e else (size, center)
    pts = box_grid(size_s, center_s, n).reshape(-1, 3)
    hv = _h_of(g, pts)
    lo, hi = center_s - size_s / 2, center_s + size_s / 2
    best_h, best_p, best_leg = -np.inf, None, 0
    scale = g.reach ** 4 if built else (g.a + g.b) ** 4
    for leg in range(3):
        start = pts[np.argmax(hv[:, leg])]
        res = optimize.minimize(
            lambda p: -_h_of(g, p)[leg] / scale, start, method="L-BFGS-B",
            bounds=list(zip(lo, hi)),
        )
        for p in (start, np.clip(res.x, lo, hi)):
            val = float(_h_of(g, p)[leg])
            if val > best_h:
                best_h, best_p, best_leg = val, np.asarray(p, float), leg
    box_inside = best_h <= 0.0
    outside = None if box_inside else from_unit(best_p, e, what="outside point")
    if built:
        a, b = float(g.a[best_leg]), float(g.b[best_leg])
        relative = best_h / (4.0 * a * a * b * b)
    else:
        relative = best_h / (4.0 * g.a * g.a * g.b * g.b)
    return BoxCheck(corners_inside, box_inside, outside, scaled_value(best_h, 4 * e), relative)


def workspace_field(geometry: Geometry, n: int = 41, bounds=None):
    """A scalar field whose zero level set is the boundary of W, for plotting.

    Returns ``(points, field)`` with points (n, n, n, 3) over ``bounds`` (default: the
    cube of width 2(a + b) centred below the base, z in [0, a + b], as the thesis
    suggests) and field = max_i h_i / (4 a^2 b^2), negative inside W.  Plot its zero
    isosurface (e.g. plotly ``go.Isosurface(isomin=-inf..0)``) to draw W.  A built robot's
    field divides each leg's h_i by its own 4 a_i^2 b_i^2; its default cube has the width
    of its longest leg, max_i (a_i + b_i + |h_i - hp_i|) + max_i |R_i - r_i| about the axis.
    """
    geometry = _robot.as_built(geometry) or _robot.drawing_of(geometry)
    built = isinstance(geometry, _robot.Robot)
    if built:
        v = geometry
        reach = float(np.max(v.a + v.b + np.abs(v.h - v.hp)))
        offset = float(np.max(np.abs(v.R - v.r)))
    else:
        reach = geometry.a + geometry.b
        offset = abs(geometry.R - geometry.r)
    if bounds is None:
        ext = reach + offset
        bounds = ((-ext, ext), (-ext, ext), (0.0, reach))
    bounds = np.asarray(bounds, float)
    if bounds.shape != (3, 2) or np.any(bounds[:, 1] <= bounds[:, 0]):
        raise InputError(f"bounds must be ((x0, x1), (y0, y1), (z0, z1)) with x0 < x1; got {bounds.tolist()}")
    if not np.all(np.isfinite(bounds)):
        raise InputError(f"bounds must be finite; got {bounds.tolist()}")
    axes = [np.linspace(lo, hi, n) for lo, hi in bounds]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    if built:
        P = to_unit(geometry, pts, "bounds")
        field = (_robot_h(geometry, P, "auto") / (4.0 * geometry.a**2 * geometry.b**2)).max(axis=-1)
        return pts, field
    g = geometry.reduced()
    field = _h(g, to_unit(geometry, pts, "bounds")).max(axis=-1) / (4.0 * g.a**2 * g.b**2)
    return pts, field


def sample_workspace(geometry: Geometry, n: int = 41, bounds=None) -> np.ndarray:
    """Points of the grid of :func:`workspace_field` that lie in W (z >= 0), shape (m, 3)."""
    pts, field = workspace_field(geometry, n, bounds)
    keep = (field <= 0.0) & (pts[..., 2] >= 0.0)
    if not keep.any():
        raise DeltaError(f"no grid point of the given bounds lies in the workspace of {geometry}")
    return pts[keep]
