"""Every public function taking points names a bad point where the caller put it.

One bad point (unreachable, singular, non-finite, or, for the error model, with a corner of
its input box that cannot assemble) sits at flat index 69,999 of 70,400 points: past the
numpy path's first chunk of 65,536 points (the old chunked reduction named it at index
(4463,)), past 273 of the kernels' chunks of 256 points and in the last of their thread
blocks (16 of 4,400 points with two threads; a grid case puts it past several).  Both backends must raise the error for that point, with its flat and n-d
index, the point itself, the kind, the leg and the measure as attributes, and the message
naming the same index.  The expected values are computed independently: the leg and h_i
from the torus functions of deltalib.workspace, the index by construction.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import boundary_point

from deltalib import backend
from deltalib.accuracy import (condition_number, first_order_error, geometric_error,
                               workspace_errors)
from deltalib.errors import (AssemblyError, DeltaError, InputError, SingularityError,
                             UnreachableError)
from deltalib.geometry import Geometry
from deltalib.kinematics import SINGULAR_TOL, checked_factors, fk, ik, jacobian
from deltalib.stiffness import (grid_indices, stiffness_eigenvalues, stiffness_indices,
                                workspace_indices)
from deltalib.workspace import h, inside

CASE = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
EPS = np.deg2rad(0.1309)
N, SHAPE = 70_400, (320, 220)
BAD = 69_999
BAD_ND = (BAD // 220, BAD % 220)  # (318, 39)
BACKENDS = ["numpy", "numba"] if backend.HAVE_NUMBA else ["numpy"]


def _regular(g: Geometry, n: int, margin: float = 0.2) -> np.ndarray:
    rng = np.random.default_rng(1)
    P, ok = fk(g, rng.uniform(-0.3, 0.9, size=(50 * n, 3)), invalid="nan")
    _, dtheta, det, valid = checked_factors(g, P[ok], invalid="nan")
    keep = valid & (np.min(np.abs(dtheta), axis=-1) / g.a > margin) & (np.abs(det) > margin)
    return P[ok][keep][:n]



@pytest.fixture(scope="module")
def good():
    pts = _regular(CASE, 16)
    return np.tile(pts, (N // len(pts) + 1, 1))[:N]


def _with(good, bad, shape):
    P = good.copy()
    P[BAD] = bad
    return P.reshape(*shape, 3)


def _caught(f, *args, **kw) -> DeltaError:
    with pytest.raises(DeltaError) as info:
        f(*args, **kw)
    return info.value


def _check(exc, cls, kind, point, shape, *, flat_message, shown=None):
    assert type(exc) is cls, (type(exc), str(exc))
    nd = np.unravel_index(BAD, shape)
    assert exc.flat_index == BAD
    assert exc.index == tuple(int(i) for i in nd)
    assert exc.kind == kind
    np.testing.assert_array_equal(exc.point, point)
    named = (BAD,) if flat_message else exc.index
    assert f" at index {named}" in str(exc), str(exc)
    if cls is not InputError:
        assert str(np.asarray(point, float).tolist() if shown is None else shown) in str(exc)


def _unreachable():
    P = CASE.home + np.array([0.0, 30.0, 60.0])
    hv = h(CASE, P)
    assert (hv > 0).any()
    return P, int(np.argmax(hv > 0)) + 1, float(hv[np.argmax(hv > 0)])


POINT_FUNCTIONS = [  # (name, call, message names the flat index)
    ("ik", lambda P, b: ik(CASE, P), False),
    ("jacobian", lambda P, b: jacobian(CASE, P), False),
    ("stiffness_eigenvalues", lambda P, b: stiffness_eigenvalues(CASE, P), False),
    ("condition_number", lambda P, b: condition_number(CASE, P), False),
    ("first_order_error", lambda P, b: first_order_error(CASE, P, EPS), False),
    ("stiffness_indices", lambda P, b: stiffness_indices(CASE, P, backend=b), False),
    ("geometric_error", lambda P, b: geometric_error(CASE, P, EPS, backend=b), False),
    ("workspace_indices", lambda P, b: workspace_indices(CASE, P, backend=b), True),
    ("workspace_errors", lambda P, b: workspace_errors(CASE, P, EPS, backend=b), True),
]
SINGULAR_FREE = {"ik"}  # ik does not check singularities


@pytest.mark.parametrize("b", BACKENDS)
@pytest.mark.parametrize("shape", [(N,), SHAPE])
@pytest.mark.parametrize("name,call,flat", POINT_FUNCTIONS, ids=[f[0] for f in POINT_FUNCTIONS])
def test_unreachable_nonfinite_and_singular_points_are_named_where_they_are(good, shape, name,
                                                                            call, flat, b):
    bad, leg, hval = _unreachable()
    exc = _caught(call, _with(good, bad, shape), b)
    _check(exc, UnreachableError, "unreachable", bad, shape, flat_message=flat)
    assert exc.leg == leg and f"leg {leg} cannot reach it" in str(exc)
    assert exc.measure == pytest.approx(hval, rel=1e-9)

    nan = np.array([4.0, np.nan, 60.0])
    exc = _caught(call, _with(good, nan, shape), b)
    _check(exc, InputError, "non-finite", nan, shape, flat_message=flat)
    assert "contains NaN or inf" in str(exc) and exc.leg is None

    if name not in SINGULAR_FREE:
        sing = boundary_point(CASE)
        exc = _caught(call, _with(good, sing, shape), b)
        _check(exc, SingularityError, "singular type I", sing, shape, flat_message=flat)
        assert "type I (a leg stretched or folded, or a distal link along its motor axis) singularity" in str(exc)
        assert exc.measure <= SINGULAR_TOL and exc.leg is None


@pytest.mark.parametrize("b", BACKENDS)
@pytest.mark.parametrize("shape", [(N,), SHAPE])
def test_a_corner_that_cannot_assemble_is_named_where_it_is(shape, b):
    g, eps = Geometry(a=30, b=70, R=20, r=10), 0.35
    d = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    edge = boundary_point(g)
    for s in np.linspace(0.5, 1.0, 400)[::-1]:  # walk in from the boundary
        bad = edge + (s - 1.0) * 30.0 * d
        if checked_factors(g, bad, invalid="nan")[3] and not geometric_error(
                g, bad, eps, invalid="nan", backend="numpy")[1]:
            break
    else:
        raise AssertionError("no point with a non-assembling corner found")
    pts = _regular(g, 16, margin=0.2)
    P = _with(np.tile(pts, (N // 16 + 1, 1))[:N], bad, shape)
    assert geometric_error(g, P.reshape(-1, 3)[:BAD], eps, invalid="nan", backend="numpy")[1].all()
    for f, flat in ((geometric_error, False), (workspace_errors, True)):
        exc = _caught(f, g, P, eps, backend=b)
        _check(exc, AssemblyError, "cannot assemble", bad, shape, flat_message=flat)
        assert "a corner of the input box theta_0 +/- 0.35 rad cannot assemble" in str(exc)


@pytest.mark.parametrize("shape", [(N,), SHAPE])
def test_fk_names_angles_that_cannot_assemble_where_they_are(shape):
    g = Geometry(a=30, b=45, R=20, r=10)  # short distal links: some angles cannot close
    rng = np.random.default_rng(3)
    theta = rng.uniform(-3.1, 3.1, size=(4000, 3))
    ok = fk(g, theta, invalid="nan")[1]
    assert ok.any() and not ok.all()
    good, bad = theta[ok][:16], theta[~ok][0]
    exc = _caught(fk, g, _with(np.tile(good, (N // 16 + 1, 1))[:N], bad, shape))
    deg = [float(f"{v:.12g}") for v in np.rad2deg(bad)]
    _check(exc, AssemblyError, "cannot assemble", bad, shape, flat_message=False, shown=deg)
    assert "the legs' spheres do not meet" in str(exc)
    # the measure: sqrt(rc^2 - b^2), rc the circumradius of the sphere centres S_i
    phi = np.deg2rad([0.0, 120.0, 240.0])
    radial = g.R - g.r + g.a * np.cos(bad)
    S = np.column_stack([radial * np.cos(phi), radial * np.sin(phi), g.a * np.sin(bad)])
    sides = [np.linalg.norm(S[i] - S[j]) for i, j in ((0, 1), (1, 2), (2, 0))]
    area = 0.5 * np.linalg.norm(np.cross(S[1] - S[0], S[2] - S[0]))
    rc = np.prod(sides) / (4.0 * area)
    assert exc.measure == pytest.approx(np.sqrt(rc**2 - g.b**2), rel=1e-9)


@pytest.mark.parametrize("b", BACKENDS)
def test_grid_indices_names_the_first_bad_grid_point(b):
    # x runs out of W at its far end only: the first bad point is late in the grid
    xs = np.linspace(-20.0, 75.0, 48)
    ys = np.linspace(-20.0, 20.0, 41)
    zs = np.linspace(CASE.home[2] - 15.0, CASE.home[2] + 15.0, 40)
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1)
    bad = ~inside(CASE, grid).reshape(-1)
    first = int(np.argmax(bad))
    assert bad.any() and first > 65_536
    exc = _caught(grid_indices, CASE, xs, ys, zs, backend=b)
    assert type(exc) is UnreachableError
    assert exc.flat_index == first
    assert exc.index == tuple(int(i) for i in np.unravel_index(first, grid.shape[:-1]))
    np.testing.assert_array_equal(exc.point, grid.reshape(-1, 3)[first])
    assert f" at index ({first},)" in str(exc)
    leg = int(np.argmax(h(CASE, grid.reshape(-1, 3)[first]) > 0)) + 1
    assert exc.leg == leg


@pytest.mark.skipif(not backend.HAVE_NUMBA, reason="numba is not installed")
def test_a_bad_point_in_a_mirrored_grid_is_named_by_its_first_image():
    # a y-symmetric grid evaluated over its first half by the kernels; the bad point and its
    # mirror image are both bad, and the first of the two (the evaluated one) is named
    from deltalib.workspace import box_grid

    grid = box_grid((40.0, 40.0, 30.0), CASE.home, (44, 40, 40)).copy()
    far = CASE.home + np.array([0.0, 30.0, 60.0])
    i, j, m = 41, 9, 17
    grid[i, j, m] = far
    grid[i, 39 - j, m] = far * [1.0, -1.0, 1.0]
    flat = (i * 40 + j) * 40 + m
    assert flat > 65_536
    for b in BACKENDS:
        for f, args in ((workspace_indices, ()), (workspace_errors, (EPS,))):
            exc = _caught(f, CASE, grid, *args, backend=b)
            assert type(exc) is UnreachableError
            assert exc.flat_index == flat and exc.index == (i, j, m)
            assert f" at index ({flat},)" in str(exc)
