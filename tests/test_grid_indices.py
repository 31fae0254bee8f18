"""stiffness.grid_indices (Level 1's objective over a grid given by its axes) against
workspace_indices on the grid built explicitly, on both backends."""

import numpy as np
import pytest

from deltalib import Geometry, InputError, UnreachableError
from deltalib.stiffness import grid_indices, stiffness_indices, workspace_indices

G = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)


def _axes(center, size=(40.0, 40.0, 30.0), n=(12, 10, 7)):
    return [np.linspace(-s / 2, s / 2, k) + c for s, k, c in zip(size, n, center)]


def _grid(axes):
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("shift_y", [0.0, 3.0])  # symmetric in y (half evaluated) or not
def test_equals_workspace_indices_on_the_built_grid(backend, shift_y):
    rng = np.random.default_rng(5)
    for _ in range(3):
        g = Geometry(a=rng.uniform(30, 45), b=rng.uniform(70, 95), R=rng.uniform(10, 20),
                     r=rng.uniform(5, 10))
        axes = _axes(g.home + np.array([0.0, shift_y, 0.0]), size=(20.0, 20.0, 15.0))
        ref = workspace_indices(g, _grid(axes).reshape(-1, 3), backend="numpy")
        got = grid_indices(g, *axes, backend=backend)
        np.testing.assert_allclose(got, ref, rtol=1e-12)
        k, e, ok = grid_indices(g, *axes, backend=backend, invalid="nan")
        assert ok and (k, e) == got


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_bad_grid_point_is_named_or_flagged(backend):
    axes = _axes(G.home + np.array([0.0, 0.0, 40.0]))  # the lower part leaves W
    with pytest.raises(UnreachableError) as got:
        grid_indices(G, *axes, backend=backend)
    with pytest.raises(UnreachableError) as ref:
        workspace_indices(G, _grid(axes), backend="numpy")
    assert str(got.value) == str(ref.value)
    k, e, ok = grid_indices(G, *axes, backend=backend, invalid="nan")
    assert not ok and np.isnan(k) and np.isnan(e)


def test_bad_axes_are_rejected():
    xs, ys, zs = _axes(G.home)
    with pytest.raises(InputError, match="axis y"):
        grid_indices(G, xs, np.array([]), zs)
    with pytest.raises(InputError, match="axis z"):
        grid_indices(G, xs, ys, np.array([G.home[2], np.nan]))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_masked_mode_flags_exactly_the_designs_with_a_bad_point(backend):
    # Level 1's use: many random designs, some with grid points outside W; the compiled
    # path stops at the first bad chunk of each block, so check that it flags the same
    # designs as a point-by-point evaluation of the built grid, with the same figures
    rng = np.random.default_rng(12)
    axes = _axes(np.array([0.0, 0.0, 80.0]), n=(14, 12, 9))
    grid = _grid(axes)
    flagged = 0
    for _ in range(25):
        g = Geometry(a=rng.uniform(5, 45), b=rng.uniform(55, 95), R=rng.uniform(10, 20),
                     r=rng.uniform(5, 10))
        kappa, eta, valid = stiffness_indices(g, grid, invalid="nan", backend="numpy")
        k, e, ok = grid_indices(g, *axes, backend=backend, invalid="nan")
        assert ok == bool(valid.all())
        if ok:
            np.testing.assert_allclose((k, e), (kappa.max(), eta.min()), rtol=1e-12)
        else:
            flagged += 1
            assert np.isnan(k) and np.isnan(e)
    assert 0 < flagged < 25
