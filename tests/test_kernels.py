"""The compiled kernels (deltalib.kernels, the numba backend) against the numpy reference path.

Every comparison runs both backends on the same input: random geometries within the
case study's side constraints and random regular points of their workspaces, grids of
prescribed boxes, and bad points of each kind.  The mirror shortcut is checked against
the full grid, including grids built to defeat it.
"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import boundary_point

from deltalib import backend
from deltalib.accuracy import geometric_error, workspace_errors
from deltalib.errors import (AssemblyError, DeltaError, SingularityError, UnreachableError)
from deltalib.geometry import Geometry
from deltalib.kinematics import SINGULAR_TOL, checked_factors, fk
from deltalib.stiffness import grid_indices, stiffness_indices, workspace_indices
from deltalib.workspace import box_grid, inside

pytestmark = pytest.mark.skipif(not backend.HAVE_NUMBA, reason="numba is not installed")
if backend.HAVE_NUMBA:
    from deltalib.kernels import drivers, point


def mirror_rows(g, points):
    return drivers.mirror_rows(points, g.a, g.b, g.R, g.r)


def _rounding_mode() -> int:
    import ctypes
    import ctypes.util

    return ctypes.CDLL(ctypes.util.find_library("m")).fegetround()


@pytest.fixture(autouse=True)
def round_to_nearest():
    # Both paths, and the bisection that places points on the boundary of W to the last
    # bit, assume IEEE round-to-nearest.  Say so plainly if something in the process (an
    # interval library at import, say) has switched the rounding mode.
    mode = _rounding_mode()
    assert mode == 0, f"the floating-point rounding mode is {mode}, not round-to-nearest (0)"
    yield

RTOL = 1e-9
CASE = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
EPS = np.deg2rad(0.1309)


def random_geometry(rng) -> Geometry:
    # the side constraints of thesis section 6.1; every such design assembles (b > |R + a - r|)
    return Geometry(a=rng.uniform(5, 45), b=rng.uniform(55, 95), R=rng.uniform(10, 20),
                    r=rng.uniform(5, 10))


def regular_points(g: Geometry, n: int, rng, margin: float = 1e-3) -> np.ndarray:
    """Random points of W, reachable and away from singularities (numpy path decides)."""
    theta = rng.uniform(-0.8, 1.4, size=(20 * n, 3))  # actuated angles, radians
    P, assembled = fk(g, theta, invalid="nan")
    P = P[assembled]
    _, dtheta, det, ok = checked_factors(g, P, invalid="nan")
    keep = ok & (np.min(np.abs(dtheta), axis=-1) / g.a > margin) & (np.abs(det) > margin)
    assert keep.sum() >= n, "not enough regular points sampled"
    return P[keep][:n]


def assert_rel(got, ref, rtol=RTOL):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape
    assert np.all(np.isfinite(ref))
    rel = np.abs(got - ref) / np.abs(ref)
    assert rel.max() <= rtol, f"largest relative difference {rel.max():.3g} at {np.argmax(rel)}"


# --- per-point values ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_stiffness_indices_equal_numpy_on_random_geometries(seed):
    rng = np.random.default_rng(seed)
    g = random_geometry(rng)
    P = regular_points(g, 300, rng)
    k = rng.uniform(0.5, 3.0)
    ref = stiffness_indices(g, P, k=k, backend="numpy")
    got = stiffness_indices(g, P, k=k, backend="numba")
    for x, y in zip(got, ref):
        assert_rel(x, y)
    # shape (..., 3) is kept
    got2 = stiffness_indices(g, P[:12].reshape(3, 4, 3), k=k, backend="numba")
    assert got2[0].shape == (3, 4)
    assert_rel(got2[0].ravel(), ref[0][:12])


@pytest.mark.parametrize("seed", range(6))
def test_geometric_error_equals_numpy_on_random_geometries(seed):
    rng = np.random.default_rng(100 + seed)
    g = random_geometry(rng)
    P = regular_points(g, 200, rng, margin=0.02)
    eps = np.deg2rad(rng.uniform(0.001, 0.5))
    ref = geometric_error(g, P, eps, backend="numpy")
    got = geometric_error(g, P, eps, backend="numba")
    for x, y in zip(got, ref):
        assert_rel(x, y)


def test_auto_is_numba_and_gives_the_same_numbers(monkeypatch):
    """"auto" runs the compiled kernels (their driver is called) and its numbers are the
    numba path's to the bit and the numpy reference's to RTOL."""
    rng = np.random.default_rng(7)
    P = regular_points(CASE, 50, rng)
    assert backend.select("auto") == "numba"
    ref = stiffness_indices(CASE, P, backend="numpy")
    numba_path = stiffness_indices(CASE, P, backend="numba")
    calls = []
    real = drivers.map_values
    monkeypatch.setattr(drivers, "map_values", lambda *a: calls.append(a[0]) or real(*a))
    auto = stiffness_indices(CASE, P)
    assert len(calls) == 1
    for x, y, z in zip(auto, numba_path, ref):
        np.testing.assert_array_equal(x, y)
        assert_rel(x, z)
    # the error model too
    ref = geometric_error(CASE, P, EPS, backend="numpy")
    auto = geometric_error(CASE, P, EPS)
    assert len(calls) == 2
    for x, y in zip(auto, ref):
        assert_rel(x, y)


def test_eigenvalues_where_two_coincide():
    # On the z axis the two horizontal eigenvalues of K coincide (three-fold symmetry): a
    # deflation by trace and determinant would lose half the digits there.
    z = np.linspace(45.0, 110.0, 9)
    axis = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    P = np.vstack([axis, axis + [1e-7, -3e-6, 0.0], axis + [2e-4, 1e-4, 0.0]])
    P = P[inside(CASE, P, strict=True)]
    ref = stiffness_indices(CASE, P, backend="numpy")
    got = stiffness_indices(CASE, P, backend="numba")
    for x, y in zip(got, ref):
        assert_rel(x, y, rtol=1e-13)


def test_cos_third_acos_against_numpy_trig():
    # the polynomial-plus-Newton cos(acos(rr)/3) of the eigenvalue cubic
    rr = np.linspace(0.0, 1.0, 4001)
    got = np.array([point.cos_third_acos(x) for x in rr])
    ref = np.cos(np.arccos(rr) / 3.0)
    assert np.max(np.abs(got - ref) / ref) < 5e-16


def test_the_written_out_coefficients_are_the_chebyshev_fit():
    # the fit, redone here, gives the kernel's constants up to its own last digits
    fit = np.array(point._third_angle_fit())
    assert len(point._THIRD) == len(fit) == 9
    np.testing.assert_allclose(point._THIRD, fit, rtol=1e-6, atol=0)
    assert all(isinstance(c, float) for c in point._THIRD)


def test_joint_angles_agree_with_ik_through_the_pose():
    # the kernel's cos/sin of theta_1i (rational half-angle forms) against numpy's ik
    from deltalib.kinematics import ik

    rng = np.random.default_rng(3)
    for _ in range(3):
        g = random_geometry(rng)
        P = regular_points(g, 100, rng)
        theta = ik(g, P)
        for p, th in zip(P, theta):
            pose = point.pose(p[0], p[1], p[2], g.a, g.b, g.R, g.r)
            assert pose[0] == 0.0
            cs = np.array(pose[1:7]).reshape(3, 2)
            np.testing.assert_allclose(cs[:, 0], np.cos(th), rtol=0, atol=4e-16)
            np.testing.assert_allclose(cs[:, 1], np.sin(th), rtol=0, atol=4e-16)


def test_masked_mode_agrees_point_by_point():
    rng = np.random.default_rng(11)
    g = random_geometry(rng)
    span = g.a + g.b
    P = g.home + rng.uniform(-1.0, 1.0, size=(400, 3)) * span  # many outside W
    k0, e0, v0 = stiffness_indices(g, P, invalid="nan", backend="numpy")
    k1, e1, v1 = stiffness_indices(g, P, invalid="nan", backend="numba")
    assert 0 < v0.sum() < len(P)
    np.testing.assert_array_equal(v0, v1)
    assert np.isnan(k1[~v1]).all() and np.isnan(e1[~v1]).all()
    assert_rel(k1[v1], k0[v0])
    assert_rel(e1[v1], e0[v0])
    r0, w0 = geometric_error(g, P, EPS, invalid="nan", backend="numpy")
    r1, w1 = geometric_error(g, P, EPS, invalid="nan", backend="numba")
    np.testing.assert_array_equal(w0, w1)
    for x, y in zip(r1, r0):
        assert np.isnan(x[~w1]).all()
        assert_rel(x[w1], y[w0])


# --- the mirror symmetry ------------------------------------------------------------------
def test_indices_and_errors_are_even_in_y():
    # the property the shortcut rests on, checked with the numpy path alone
    rng = np.random.default_rng(5)
    g = random_geometry(rng)
    P = regular_points(g, 200, rng, margin=0.02)
    Q = P * [1.0, -1.0, 1.0]
    for x, y in zip(stiffness_indices(g, P, backend="numpy"), stiffness_indices(g, Q, backend="numpy")):
        assert_rel(x, y, rtol=1e-12)
    for x, y in zip(geometric_error(g, P, EPS, backend="numpy"), geometric_error(g, Q, EPS, backend="numpy")):
        assert_rel(x, y, rtol=1e-9)


@pytest.mark.parametrize("n", [(6, 8, 5), (5, 7, 4)])
def test_reductions_on_a_y_symmetric_box_use_half_the_grid(n):
    grid = box_grid((40, 40, 30), CASE.home, n)
    npts = int(np.prod(n))
    half = n[0] * ((n[1] + 1) // 2) * n[2]
    ref_s = workspace_indices(CASE, grid, backend="numpy")
    ref_e = workspace_errors(CASE, grid, EPS, backend="numpy")
    for pts in (grid, grid.reshape(-1, 3)):  # the grid, and the same points flattened
        assert mirror_rows(CASE, pts) == half < npts
        assert_rel(workspace_indices(CASE, pts, backend="numba"), ref_s)
        assert_rel(workspace_errors(CASE, pts, EPS, backend="numba"), ref_e)
    # and the half agrees with the maxima over the full grid evaluated point by point
    kappa, eta = stiffness_indices(CASE, grid, backend="numba")
    assert_rel(workspace_indices(CASE, grid, backend="numba"), (kappa.max(), eta.min()))


def test_reductions_off_centre_in_y_use_the_whole_grid():
    grid = box_grid((40, 40, 30), CASE.home + [0.0, 3.0, 0.0], (6, 8, 5))
    assert mirror_rows(CASE, grid) == grid[..., 0].size
    assert mirror_rows(CASE, grid.reshape(-1, 3)) == grid[..., 0].size
    assert_rel(workspace_indices(CASE, grid, backend="numba"), workspace_indices(CASE, grid, backend="numpy"))
    assert_rel(workspace_errors(CASE, grid, EPS, backend="numba"),
               workspace_errors(CASE, grid, EPS, backend="numpy"))


def test_a_grid_symmetric_except_one_point_is_evaluated_in_full():
    # The ends of the grid are mirror images (so the cheap pre-test passes) but one interior
    # point of the second half is moved towards the edge of W, where kappa_s is largest: the
    # shortcut would miss it.  The kernel's point-by-point check must catch this.
    grid = box_grid((40, 40, 30), CASE.home, (6, 8, 5)).copy()
    kmax = stiffness_indices(CASE, grid, backend="numpy")[0].max()
    candidates = regular_points(CASE, 400, np.random.default_rng(21))
    kc = stiffness_indices(CASE, candidates, backend="numpy")[0]
    assert kc.max() > 1.5 * kmax
    grid[2, 6, 2] = candidates[np.argmax(kc)]  # row 6 of 8: in the half the shortcut skips
    ref = workspace_indices(CASE, grid, backend="numpy")
    kappa, _ = stiffness_indices(CASE, grid, backend="numpy")
    assert np.unravel_index(np.argmax(kappa), kappa.shape) == (2, 6, 2)  # the moved point sets the max
    assert mirror_rows(CASE, grid) == grid[..., 0].size
    assert_rel(workspace_indices(CASE, grid, backend="numba"), ref)
    assert_rel(workspace_errors(CASE, grid, EPS, backend="numba"),
               workspace_errors(CASE, grid, EPS, backend="numpy"))


def test_unstructured_points_are_evaluated_in_full():
    rng = np.random.default_rng(9)
    P = regular_points(CASE, 500, rng)
    assert mirror_rows(CASE, P) == len(P)
    assert_rel(workspace_indices(CASE, P, backend="numba"), workspace_indices(CASE, P, backend="numpy"))
    assert_rel(workspace_errors(CASE, P, EPS, backend="numba"),
               workspace_errors(CASE, P, EPS, backend="numpy"))


# --- errors: the same exception, the same message -----------------------------------------

def _outcome(f, *args, **kw):
    try:
        return ("ok", f(*args, **kw))
    except DeltaError as exc:
        return (type(exc), str(exc))


def _error(f, *args, **kw):
    try:
        f(*args, **kw)
    except DeltaError as exc:
        return exc
    raise AssertionError("expected an error")


_MEASURE = re.compile(r"\(measure [^ ]+ <= ")


def _same_error(f, *args, **kw):
    """Both backends raise the same error: same class, same message and attributes.

    Each backend reports the measure it computed itself (nothing is evaluated again to
    word the error).  At a singular point that measure is rounding noise (a leg stretched
    to the last bit: about 1e-16), different in the two paths' arithmetic, so the message
    is compared without its digits, and both measures must be below the tolerance."""
    a = _error(f, *args, backend="numpy", **kw)
    b = _error(f, *args, backend="numba", **kw)
    assert type(a) is type(b)
    if isinstance(a, SingularityError):
        assert _MEASURE.sub("(measure # <= ", str(a)) == _MEASURE.sub("(measure # <= ", str(b))
        assert a.measure <= SINGULAR_TOL and b.measure <= SINGULAR_TOL
    else:
        assert str(a) == str(b)
        assert a.measure == b.measure or (a.measure is not None and np.isnan(a.measure)
                                           and np.isnan(b.measure))
    for name in ("index", "flat_index", "kind", "leg"):
        assert getattr(a, name) == getattr(b, name), name
    if a.point is not None:
        np.testing.assert_array_equal(a.point, b.point)
    return type(a)


def _non_assembling(g: Geometry, eps: float) -> np.ndarray:
    """A regular, reachable point at which a corner of theta_0 +/- eps cannot assemble."""
    d = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    for s in np.linspace(0.5, 1.0, 400)[::-1]:
        P = boundary_point(g) + (s - 1.0) * 30.0 * d
        try:
            checked_factors(g, P)
        except DeltaError:
            continue
        if _outcome(geometric_error, g, P, eps, backend="numpy")[0] is AssemblyError:
            return P
    raise AssertionError("no non-assembling corner found")


def test_bad_points_raise_the_same_named_errors():
    g = CASE
    boundary = boundary_point(g)
    outside = g.home + 1.01 * (boundary - g.home)
    rng = np.random.default_rng(2)
    good = regular_points(g, 20, rng)
    for bad, kind in ((boundary, SingularityError), (outside, UnreachableError)):
        assert _same_error(stiffness_indices, g, bad) is kind
        assert _same_error(geometric_error, g, bad, EPS) is kind
        for shape in ((20, 3), (4, 5, 3)):
            P = good.copy()
            P[13] = bad
            P = P.reshape(shape)
            assert _same_error(stiffness_indices, g, P) is kind
            assert _same_error(geometric_error, g, P, EPS) is kind
            assert _same_error(workspace_indices, g, P) is kind
            assert _same_error(workspace_errors, g, P, EPS) is kind
    # unreachable is reported before singular, wherever they sit
    P = good.copy()
    P[3], P[15] = boundary, outside
    assert _same_error(stiffness_indices, g, P) is UnreachableError
    assert _same_error(workspace_indices, g, P) is UnreachableError
    assert _same_error(workspace_errors, g, P, EPS) is UnreachableError
    # ... also by the chunked numpy reduction, whose chunks do not change which point is
    # named, nor its index (the flat index in the whole input, not within a chunk)
    exc = _error(workspace_errors, g, P, EPS, chunk=7, backend="numpy")
    assert type(exc) is UnreachableError and "at index (15,)" in str(exc)
    assert _same_error(workspace_errors, g, P, EPS, chunk=7) is UnreachableError
    P[3], P[15] = good[3], boundary
    for b in ("numpy", "numba"):
        exc = _error(workspace_errors, g, P, EPS, chunk=7, backend=b)
        assert type(exc) is SingularityError and "at index (15,)" in str(exc)
        assert exc.index == (15,) and exc.flat_index == 15
    assert _same_error(workspace_errors, g, P, EPS, chunk=7) is SingularityError


def test_a_corner_that_cannot_assemble_raises_the_same_error():
    eps = 0.35
    g = Geometry(a=30, b=70, R=20, r=10)
    bad = _non_assembling(g, eps)
    rng = np.random.default_rng(4)
    P = regular_points(g, 10, rng, margin=0.2)
    P[6] = bad
    assert _same_error(geometric_error, g, bad, eps) is AssemblyError
    assert _same_error(geometric_error, g, P, eps) is AssemblyError
    assert _same_error(workspace_errors, g, P, eps) is AssemblyError
    r0, v0 = geometric_error(g, P, eps, invalid="nan", backend="numpy")
    r1, v1 = geometric_error(g, P, eps, invalid="nan", backend="numba")
    np.testing.assert_array_equal(v0, v1)
    assert not v1[6]


def test_bad_arguments_raise_the_same_errors():
    P = np.array([[0.0, 0.0, CASE.home[2]], [np.nan, 0.0, 60.0]])
    assert _same_error(stiffness_indices, CASE, P) is not None
    assert _same_error(workspace_indices, CASE, P) is not None
    assert _same_error(geometric_error, CASE, P, EPS) is not None
    assert _same_error(stiffness_indices, CASE, P[:1], k=-1.0) is not None
    for eps in (0.0, -1e-3, np.inf, 2.0):
        assert _same_error(geometric_error, CASE, P[:1], eps) is not None
        assert _same_error(workspace_errors, CASE, P[:1], eps) is not None
    assert _same_error(stiffness_indices, CASE, P[:1], invalid="ignore") is not None


def test_array_eps_goes_to_the_reference_path():
    rng = np.random.default_rng(8)
    P = regular_points(CASE, 10, rng)
    eps = np.linspace(1e-4, 5e-3, 10)
    for x, y in zip(geometric_error(CASE, P, eps, backend="numba"),
                    geometric_error(CASE, P, eps, backend="numpy")):
        np.testing.assert_array_equal(x, y)


# --- the backend switch -------------------------------------------------------------------
def test_backend_names():
    assert backend.select("numpy") == "numpy"
    assert backend.select("numba") == "numba"
    with pytest.raises(DeltaError, match="backend='cuda'"):
        stiffness_indices(CASE, CASE.home, backend="cuda")
    with pytest.raises(DeltaError, match="backend='fast'"):
        workspace_errors(CASE, CASE.home, EPS, backend="fast")


def test_without_numba_auto_is_numpy(monkeypatch):
    # every model function taking a backend goes through the one choice
    grid = box_grid((40, 40, 30), CASE.home, (4, 4, 3))
    axes = [np.unique(grid[..., j]) for j in range(3)]
    calls = [lambda b: stiffness_indices(CASE, grid, backend=b),
             lambda b: workspace_indices(CASE, grid, backend=b),
             lambda b: grid_indices(CASE, *axes, backend=b),
             lambda b: geometric_error(CASE, grid, EPS, backend=b),
             lambda b: workspace_errors(CASE, grid, EPS, backend=b)]
    compiled = [call("numba") for call in calls]  # the other path, as the reference
    monkeypatch.setattr(backend, "HAVE_NUMBA", False)

    def no_kernels(*args, **kwargs):
        raise AssertionError("the compiled kernels were called without numba")

    monkeypatch.setattr(backend, "kernels", no_kernels)
    assert backend.select("auto") == "numpy"
    assert backend.threads() == 1
    with pytest.raises(DeltaError, match="numba package"):
        backend.select("numba")
    for call, ref in zip(calls, compiled):
        with pytest.raises(DeltaError, match="backend='numba' needs the numba package"):
            call("numba")
        auto, numpy_path = call("auto"), call("numpy")
        for x, y, z in zip(auto, numpy_path, ref):
            np.testing.assert_array_equal(x, y)
            assert_rel(x, z)


def test_importing_deltalib_loads_neither_numba_nor_the_kernels():
    code = ("import sys, deltalib, deltalib.stiffness, deltalib.accuracy\n"
            "from deltalib.stiffness import stiffness_indices\n"
            "g = deltalib.Geometry(a=30, b=70, R=20, r=10)\n"
            "stiffness_indices(g, g.home, backend='numpy')\n"
            "print('numba' in sys.modules, 'deltalib.kernels.drivers' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_a_nan_in_the_half_the_shortcut_skips_is_reported():
    grid = box_grid((40, 40, 30), CASE.home, (6, 8, 5)).copy()
    grid[3, 7, 1, 2] = np.nan  # row 7 of 8: never evaluated under the mirror shortcut
    from deltalib.errors import InputError

    assert _same_error(workspace_indices, CASE, grid) is InputError
    assert _same_error(workspace_errors, CASE, grid, EPS) is InputError
    assert _same_error(workspace_indices, CASE, grid.reshape(-1, 3)) is InputError


def test_a_new_process_loads_the_kernels_from_the_cache():
    # numba's cache must serve a second process: no kernel compiled (and saved) again.
    # (A kernel taking a function as an argument, or closing over one, would be.)
    code = ("import numpy as np\n"
            "from deltalib import Geometry\n"
            "from deltalib.stiffness import stiffness_indices, workspace_indices, grid_indices\n"
            "from deltalib.accuracy import geometric_error, workspace_errors\n"
            "from deltalib.workspace import box_grid\n"
            "g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)\n"
            "grid = box_grid((40, 40, 30), g.home, (6, 8, 5))\n"
            "stiffness_indices(g, grid, backend='numba')\n"
            "workspace_indices(g, grid, backend='numba')\n"
            "grid_indices(g, *(np.unique(grid[..., j]) for j in range(3)), backend='numba')\n"
            "geometric_error(g, grid, 0.002, backend='numba')\n"
            "workspace_errors(g, grid, 0.002, backend='numba')\n")
    import os

    env = dict(os.environ, NUMBA_DEBUG_CACHE="1")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True, env=env).stdout for _ in range(2)]
    assert "[cache] data loaded" in runs[1]
    assert "[cache] data saved" not in runs[1], runs[1]
