"""Work is sized before it starts (deltalib.budget), and large grids go through the compiled
drivers in bounded calls that give the same answers as one call."""

import json
import time
import tracemalloc

import numpy as np
import pytest
from helpers import cli_env, run_cli

from deltalib import budget, design as dz
from deltalib.backend import kernels
from deltalib.config import ConfigError, DesignConfig, config_from_dict
from deltalib.errors import DeltaError, InputError
from deltalib.geometry import Geometry
from deltalib.kinematics import ik
from deltalib.stiffness import grid_indices, stiffness_indices, workspace_indices
from deltalib.accuracy import workspace_errors
from deltalib.usable import Limits, box_usable, pose_check
from deltalib.workspace import SLAB_POINTS, box_grid

G = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
GEOM = ["--a", "30", "--b", "70", "--R", "20", "--r", "10"]


def run(*args, timeout=300):
    return run_cli(*args, timeout=timeout)


# --- refusals ----------------------------------------------------------------------------
def test_level2_on_a_billion_points_is_refused_at_once():
    """25 GB against a limit of 16 GB (set, so that the answer does not depend on the
    machine's memory; the default limit is tested below)."""
    level2 = ["level2", *GEOM, "--box", "20,20,10", "--center", "0,0,60", "--accuracy", "0.1,0.1,0.1"]
    start = time.perf_counter()
    p = run_cli(*level2, "--grid", "1000,1000,1000", timeout=60, env=cli_env(DELTALIB_MAX_MEMORY_GB="16"))
    elapsed = time.perf_counter() - start
    start = time.perf_counter()  # a whole level2 over 8 points, on the same machine now
    assert run_cli(*level2, "--grid", "2,2,2", timeout=120).returncode == 0
    minimal = time.perf_counter() - start
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and p.stdout == ""
    per, fixed = dz._level2_bytes("geometric", "auto")  # what the grid needs, from the estimate
    assert "1000 x 1000 x 1000 grid" in lines[0]
    assert f"needs about {budget.gb(1e9 * per + fixed)}" in lines[0]
    assert "above the limit of 16 GB (DELTALIB_MAX_MEMORY_GB)" in lines[0] and "--max-memory-gb" in lines[0]
    # no allocation was attempted: the refusal takes less than a whole small run
    assert elapsed < 1.5 * minimal, (elapsed, minimal)


def test_the_limit_option_moves_the_refusal():
    args = ["level2", *GEOM, "--box", "20,20,10", "--center", "0,0,60", "--accuracy", "0.1,0.1,0.1",
            "--grid", "20,20,10", "--json"]
    low = run(*args, "--max-memory-gb", "0.00005")  # 50 kB: 4,000 points x 25 B is more
    assert low.returncode == 2
    assert "above the limit of 0.05 MB (set)" in low.stderr, low.stderr
    ok = run(*args, "--max-memory-gb", "1")
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["eps_d_deg"] > 0
    bad = run(*args, "--max-memory-gb", "-3")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--max-memory-gb = -3.0 must be a positive" in bad.stderr


def _never(what):
    """A stand-in for a step that must not run (work refused before it starts)."""
    def called(*args, **kwargs):
        raise AssertionError(f"{what} started")
    return called


def test_the_design_is_refused_before_level1_starts(monkeypatch):
    monkeypatch.setenv(budget.ENV, "16")  # the same answer on any machine
    calls = []
    cfg = DesignConfig(grid=(1000, 1000, 1000), population=4, generations=1)
    monkeypatch.setattr("deltalib.level1.NSGA2", _never("the GA"))
    with pytest.raises(budget.MemoryLimitError, match=r"the design over a 1000 x 1000 x 1000 grid .* needs about"):
        dz.design(cfg, progress=lambda *a: calls.append(a))
    assert calls == []


def test_the_config_key_and_the_option(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[workspace]\ngrid = [4, 4, 3]\n[ga]\npopulation = 8\ngenerations = 2\n"
                   "[limits]\nmax_memory_gb = 1e-7\n")
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert "the design over a 4 x 4 x 3 grid" in p.stderr and "above the limit of" in p.stderr
    p = run("design", "--config", str(cfg), "--json", "--max-memory-gb", "2")  # the option wins
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["selected"]["eps_d_deg"] > 0
    with pytest.raises(ConfigError, match="limits.max_memory_gb"):
        config_from_dict({"limits": {"max_memory_gb": 0}})
    with pytest.raises(ConfigError, match="unknown config key limits.memory"):
        config_from_dict({"limits": {"memory": 1}})
    c = config_from_dict({"limits": {"max_memory_gb": 3}})
    assert c.max_memory_gb == 3.0 and config_from_dict(c.as_dict()) == c
    assert "limits" not in DesignConfig().as_dict()  # unchanged layout when not set


def test_limit_sources(monkeypatch):
    monkeypatch.delenv(budget.ENV, raising=False)
    avail = budget.available_bytes()
    assert avail is None or avail > 0
    limit, source = budget.limit_bytes()
    if avail is not None:
        assert limit == pytest.approx(budget.DEFAULT_FRACTION * budget.available_bytes(), rel=0.2)
        assert "available" in source
    monkeypatch.setattr(budget, "available_bytes", lambda: None)
    assert budget.limit_bytes() == (budget.FALLBACK_BYTES, "the memory available could not be read")
    monkeypatch.setenv(budget.ENV, "3")
    assert budget.limit_bytes() == (3e9, budget.ENV)
    with budget.limited(0.5):
        assert budget.limit_bytes() == (5e8, "set")
        with budget.limited(None):  # None: unchanged
            assert budget.limit_bytes()[0] == 5e8
    assert budget.limit_bytes()[0] == 3e9
    monkeypatch.setenv(budget.ENV, "lots")
    with pytest.raises(InputError, match="DELTALIB_MAX_MEMORY_GB"):
        budget.limit_bytes()
    for bad in (0, -1, float("nan"), float("inf"), "x"):
        with pytest.raises(InputError):
            budget.set_limit(bad)


def test_maps_and_intervals_are_sized(monkeypatch):
    from deltalib.accuracy import geometric_error
    from deltalib.stiffness import stiffness_indices

    pts = box_grid((40, 40, 30), G.home, (20, 20, 10)).reshape(-1, 3)  # 4,000 points
    with budget.limited(4000 * 40 / 1e9):  # below 56 B per point of the compiled map
        with pytest.raises(budget.MemoryLimitError, match="the stiffness map over 4,000 points"):
            stiffness_indices(G, pts)
        with pytest.raises(budget.MemoryLimitError, match="the error map over 4,000 points"):
            geometric_error(G, pts, 1e-3)
    with budget.limited(4000 * 60 / 1e9):  # enough for the compiled map, not for numpy's
        stiffness_indices(G, pts, backend="numba")
        with pytest.raises(budget.MemoryLimitError):
            stiffness_indices(G, pts, backend="numpy")
    from deltalib.tolerance import monte_carlo, tolerance_vector
    with pytest.raises(budget.MemoryLimitError,
                       match="the Monte Carlo over 1,000,000,000,000 samples .*; use fewer samples, or"):
        monte_carlo(G, pts[:1], tolerance_vector(0.01), samples=10**12)
    pytest.importorskip("codac")
    from deltalib.interval import certify_accuracy, certify_box
    from deltalib.tolerance import certified
    with pytest.raises(budget.MemoryLimitError, match="the paving of the box over .* boxes"):
        certify_box(G, (40, 40, 30), tol=1e-4)
    with pytest.raises(budget.MemoryLimitError,
                       match="the branch and bound over 1,000,000,000 boxes .*; use fewer sub-boxes, or"):
        certify_accuracy(G, (40, 40, 30), eps_rad=1e-3, max_boxes=10**9)
    # the tolerance's bound over a box: refused before it starts (no worst case, no sub-box)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("deltalib.tolerance.bound.worst_case", _never("the worst case"))
        mp.setattr("deltalib.tolerance.bound._sub_box_bound", _never("the branch and bound"))
        with pytest.raises(budget.MemoryLimitError, match="the certified bound's branch and bound over "
                                                          "1,000,000,000,000 boxes"):
            certified(G, tolerance_vector(0.01), box=(10, 10, 10), max_boxes=10**12)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_level2_estimate_bounds_its_peak(backend):
    """The estimate is an upper bound of what Level 2 allocates (measured by tracemalloc),
    over a grid of a little more than one chunk of the numpy path (65,536 points), with
    Brent's method to 1e-7 rad (what is allocated does not depend on the iterations)."""
    grid = (68, 41, 24)
    assert np.prod(grid) > dz.MEMBER_CHUNK
    per, fixed = dz._level2_bytes("geometric", backend)
    estimate = np.prod(grid) * per + fixed
    dz.level2(G, (0.175, 0.175, 0.2), box=(40, 40, 30), grid=(4, 4, 3), backend=backend)  # compile
    tracemalloc.start()
    try:
        dz.level2(G, (0.175, 0.175, 0.2), box=(40, 40, 30), grid=grid, backend=backend, xtol_rad=1e-7)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert 0.5 * np.prod(grid) * budget.GRID_BYTES_PER_POINT < peak <= estimate


def test_design_estimate_bounds_its_peak():
    cfg = DesignConfig(grid=(50, 50, 40), population=4, generations=2, seed=1)
    dz.design(DesignConfig(grid=(4, 4, 3), population=4, generations=1))  # compile, import
    tracemalloc.start()
    try:
        try:
            dz.design(cfg)
        except dz.DesignError:
            pass  # the peak is what is measured
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert 0.5 * 100_000 * budget.GRID_BYTES_PER_POINT < peak <= dz.design_memory(cfg)  # members ran
    big = cfg.replace(grid=(200, 200, 100))
    assert dz.design_memory(big.replace(objectives=("kappa_W", "gci"))) > dz.design_memory(big)
    assert dz.design_memory(big, "numpy") > dz.design_memory(big)
    # the margins' full-grid pose check goes one slab at a time: it does not grow the run
    margins = big.replace(min_type1=0.01)
    assert dz.design_memory(margins) == dz.design_memory(big)
    assert dz.design_memory(margins) < (dz._GRID_B + dz._POSE_CHECK_B) * np.prod(big.grid) / 2


# --- chunked drivers ---------------------------------------------------------------------
@pytest.fixture
def small_calls(monkeypatch):
    """Drivers limited to 777 points per compiled call; records the size of every call."""
    d = kernels()
    sizes = []
    for name in ("reduce_points", "map_points"):
        real = getattr(d, name)

        def wrapped(*args, real=real):
            lo, hi = args[-3], args[-2]
            sizes.append(hi - lo)
            return real(*args)
        monkeypatch.setattr(d, name, wrapped)
    monkeypatch.setattr(d, "MAX_POINTS", 777)
    return sizes


def _outcome(f):
    try:
        return ("ok", f())
    except DeltaError as exc:
        return (type(exc).__name__, exc.flat_index, exc.kind, str(exc))


def _cases():
    good = box_grid((40, 40, 30), G.home, (23, 24, 11))  # y-symmetric: half evaluated
    off = box_grid((40, 40, 30), G.home + [0, 3.0, 0], (23, 24, 11))  # not symmetric
    bad = good.copy()
    bad[17, 20, 4] = [0, 0, 500.0]  # unreachable, late in the grid
    bad[3, 2, 9] = [0, 0, 600.0]  # unreachable, earlier: this one is named
    nonfinite = good.copy()
    nonfinite[20, 22, 1, 0] = np.nan  # in the mirror half
    nonfinite[19, 1, 2, 2] = np.inf
    return {"good": good, "off": off, "bad": bad, "nonfinite": nonfinite}


def test_chunked_reductions_equal_one_call(small_calls):
    d = kernels()
    cases = _cases()
    chunked = {k: (_outcome(lambda v=v: workspace_indices(G, v)),
                   _outcome(lambda v=v: workspace_errors(G, v, 2e-3))) for k, v in cases.items()}
    assert small_calls and max(small_calls) <= 777 and len(small_calls) > 20
    d.MAX_POINTS = 1 << 30
    small_calls.clear()
    whole = {k: (_outcome(lambda v=v: workspace_indices(G, v)),
                 _outcome(lambda v=v: workspace_errors(G, v, 2e-3))) for k, v in cases.items()}
    assert chunked == whole
    assert whole["good"][0][0] == "ok" and whole["bad"][0][1] == np.ravel_multi_index((3, 2, 9), (23, 24, 11))
    # the numpy path (no chunking of this kind) names the same point
    ref = _outcome(lambda: workspace_indices(G, cases["bad"], backend="numpy"))
    assert ref[:3] == whole["bad"][0][:3]
    assert whole["nonfinite"][0][1] == np.ravel_multi_index((19, 1, 2), (23, 24, 11))


def test_chunked_axes_and_maps_equal_one_call(small_calls):
    d = kernels()
    xs, ys, zs = (np.linspace(-20, 20, 31), np.linspace(-20, 20, 30), np.linspace(50, 125, 17))
    pts = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    from deltalib.accuracy import geometric_error
    from deltalib.stiffness import stiffness_indices

    def all_of():
        return (_outcome(lambda: grid_indices(G, xs, ys, zs)),
                grid_indices(G, xs, ys, zs, invalid="nan"),
                stiffness_indices(G, pts, invalid="nan"),
                geometric_error(G, pts, 1e-3, invalid="nan"))

    chunked = all_of()
    assert max(small_calls) <= 777
    d.MAX_POINTS = 1 << 30
    whole = all_of()
    assert chunked[0] == whole[0] and chunked[1] == whole[1]
    assert chunked[0][0] != "ok"  # z up to 125: some points are outside W
    for a, b in zip(chunked[2] + tuple(chunked[3][0]), whole[2] + tuple(whole[3][0])):
        np.testing.assert_array_equal(a, b)


# --- the full-grid pose check in slabs -------------------------------------------------------
def _box_usable_whole(g, size, center, n, limits):
    """box_usable as one pass over the whole grid (the reference for the slabs)."""
    pts = box_grid(size, center, n).reshape(-1, 3)
    chk = pose_check(g, pts, limits)
    in_w = bool(chk.reachable.all())
    t1 = float(chk.type1.min()) if in_w else float("nan")
    t2 = float(chk.type2.min()) if in_w else float("nan")
    first = None if chk.ok.all() else pts[int(np.argmax(~chk.ok))]
    return chk.ok.all(), in_w, t1, t2, first


@pytest.mark.parametrize("case", ["usable", "type I margin", "outside W", "joint limits"])
def test_box_usable_in_slabs_equals_the_whole_grid(case):
    """The slabs of whole x-planes (one plane, a few, the whole grid) give the answer of a
    single pass over the grid: the same minima, the same first failing point."""
    size, center, n, limits = (40.0, 40.0, 30.0), G.home, (13, 11, 9), Limits()
    pts = box_grid(size, center, n).reshape(-1, 3)
    if case == "type I margin":  # a margin that a part of the box misses
        t1 = pose_check(G, pts).type1
        limits = Limits(min_type1=float(np.quantile(t1, 0.3)))
    elif case == "outside W":
        size = (40.0, 40.0, 180.0)
    elif case == "joint limits":  # the range of theta_1 minus a part of it
        th = np.degrees(ik(G, pts))
        limits = Limits(theta1_range_deg=(float(np.quantile(th, 0.2)), float(th.max()) + 1.0))
    ok, in_w, t1, t2, first = _box_usable_whole(G, size, center, n, limits)
    assert ok == (case == "usable")
    for slab in (1, 2 * 11 * 9 + 5, 10**9):
        res = box_usable(G, size, center, n=n, limits=limits, slab=slab)
        assert (res.usable, res.in_w) == (ok, in_w)
        np.testing.assert_array_equal([res.min_type1, res.min_type2], [t1, t2])
        if first is None:
            assert res.first_bad is None and res.reason == ""
        else:
            np.testing.assert_array_equal(res.first_bad, first)
            assert res.reason == case


def test_box_usable_memory_does_not_grow_with_the_grid():
    """Over 480,000 points the pose check holds one slab of about 65,536 points at a time:
    its peak (tracemalloc) is a fraction of that of one pass over the whole grid, and
    within the estimate the design's budget counts for it."""
    limits = Limits(min_type1=0.01)
    box_usable(G, (40, 40, 30), n=(4, 4, 3), limits=limits)  # compile
    n = (200, 60, 40)
    peaks = {}
    for slab in (None, 10**9):
        tracemalloc.start()
        try:
            res = box_usable(G, (40, 40, 30), n=n, limits=limits, slab=slab)
            peaks[slab] = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert res.usable
    assert peaks[None] < peaks[10**9] / 3, peaks
    assert peaks[None] <= (dz._GRID_B + dz._POSE_CHECK_B) * SLAB_POINTS


def _grid_outcomes(axes, slab, monkeypatch):
    import deltalib.workspace as ws

    monkeypatch.setattr(ws, "SLAB_POINTS", slab)
    return (_outcome(lambda: grid_indices(G, *axes, backend="numpy")),
            grid_indices(G, *axes, backend="numpy", invalid="nan"))


@pytest.mark.parametrize("case", ["good", "unreachable", "unreachable in the first slab"])
def test_numpy_grid_indices_in_slabs_equal_the_whole_grid(case, monkeypatch):
    """The numpy path of grid_indices goes over the grid in slabs: its answer, and with a
    bad point the error it raises (type, index, message), are those of
    workspace_indices / stiffness_indices over the whole grid built at once."""
    xs, ys, zs = np.linspace(-20, 20, 13), np.linspace(-20, 20, 12), np.linspace(70, 100, 7)
    if case == "unreachable":
        zs = np.linspace(70, 160, 7)  # the deepest planes leave W
    elif case == "unreachable in the first slab":
        xs = np.linspace(-200, 20, 13)  # the plane x = -200 leaves W
    axes = (xs, ys, zs)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    whole = _outcome(lambda: workspace_indices(G, grid, backend="numpy"))
    kappa, eta, valid = stiffness_indices(G, grid, invalid="nan", backend="numpy")
    whole_nan = ((float(kappa.max()), float(eta.min()), True) if valid.all()
                 else (np.nan, np.nan, False))
    assert (whole[0] == "ok") == (case == "good")
    for slab in (1, 12 * 7 * 3, 10**9):
        raised, nan = _grid_outcomes(axes, slab, monkeypatch)
        assert raised == whole
        np.testing.assert_array_equal(nan, whole_nan)


def test_first_bad_over_pieces_names_the_point_one_status_array_names():
    """FirstBad keeps the first point of each class over pieces seen in order; it raises
    what raise_first raises over the statuses of the whole set, class precedence included
    (an unreachable point late in the set beats a singular one early)."""
    from deltalib.errors import FirstBad, raise_first
    from deltalib.kernels import status as st

    rng = np.random.default_rng(7)
    codes = [st.UNREACHABLE_1, st.SINGULAR_I, st.SINGULAR_II, st.NO_ASSEMBLY]
    pts = rng.uniform(-20, 20, (400, 3))
    for trial in range(40):
        status = np.zeros(400, np.int8)
        bad = rng.choice(400, size=rng.integers(1, 6), replace=False)
        status[bad] = rng.choice(codes, size=len(bad))
        measure = rng.uniform(0, 1, 400)
        kw = dict(geometry=G, flat_message=True, eps=1e-3)
        whole = _outcome(lambda: raise_first(status, pts, measure=measure, **kw))
        cuts = np.sort(rng.choice(np.arange(1, 400), size=rng.integers(0, 8), replace=False))
        first = FirstBad()
        for lo, hi in zip([0, *cuts], [*cuts, 400]):
            first.note(status[lo:hi], measure[lo:hi], lo)
        pieces = _outcome(lambda: first.raise_first(pts, **kw))
        assert pieces == whole and whole[0] != "ok"


def test_numpy_grid_indices_memory_does_not_grow_with_the_grid():
    """The numpy Level 1 objectives over 480,000 points: the peak (tracemalloc) of the
    slabs is a fraction of that of the whole grid's eigenvalues at once, and the answer the
    same."""
    axes = np.linspace(-20, 20, 200), np.linspace(-20, 20, 60), np.linspace(70, 100, 40)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    peaks, answers = [], []
    for f in (lambda: grid_indices(G, *axes, backend="numpy"),
              lambda: workspace_indices(G, grid, backend="numpy")):
        tracemalloc.start()
        try:
            answers.append(f())
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert answers[0] == answers[1]
    assert peaks[0] < peaks[1] / 3 and peaks[0] <= dz._NUMPY_STIFFNESS_B * SLAB_POINTS, peaks


def test_a_huge_population_is_refused_before_level1_starts(monkeypatch):
    """NSGA-II's memory grows with the square of the population (pymoo's duplicate
    elimination): 100,000 individuals need about 200 GB, refused at once, naming the
    population, by design and by level1 alone, and on the command line."""
    monkeypatch.setenv(budget.ENV, "16")
    cfg = DesignConfig(grid=(10, 10, 8), population=100_000, generations=1)
    # quadratic: twice the population, about four times the memory
    assert dz.ga_memory(cfg.replace(population=200_000)) / dz.ga_memory(cfg) == pytest.approx(4, rel=0.01)
    need = budget.gb(dz.design_memory(cfg))
    monkeypatch.setattr("deltalib.level1.NSGA2", _never("the GA"))
    monkeypatch.setattr("deltalib.level1.DeltaDesignProblem", _never("Level 1's problem"))
    for run_it, what in ((dz.design, "the design"), (dz.level1, "Level 1")):
        with pytest.raises(budget.MemoryLimitError) as err:  # before Level 1 is set up
            run_it(cfg)
        assert str(err.value).startswith(f"{what} over a 10 x 10 x 8 grid (800 points) with a "
                                         f"population of 100,000 needs about {need}")
        assert "; use a smaller population, or" in str(err.value)


def test_the_population_estimate_bounds_its_peak(tmp_path):
    """Level 1 with 2,000 individuals on a small grid: NSGA-II's peak (tracemalloc) is
    within the estimate, and more than half of it (the estimate follows the square, which
    is most of it already: 80 MB of pairs beside 8 MB of individuals)."""
    small = DesignConfig(grid=(4, 4, 3), population=8, generations=1)
    dz.level1(small)  # compile, import
    cfg = small.replace(population=2000, generations=2)
    tracemalloc.start()
    try:
        dz.level1(cfg)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert 0.5 * dz.ga_memory(cfg) < peak <= dz.ga_memory(cfg), (peak, dz.ga_memory(cfg))
    cli = tmp_path / "c.toml"
    cli.write_text("[workspace]\ngrid = [10, 10, 8]\n[ga]\npopulation = 100000\n")
    p = run_cli("design", "--config", str(cli), "--json", env=cli_env(DELTALIB_MAX_MEMORY_GB="16"))
    assert p.returncode == 2 and p.stdout == "" and len(p.stderr.strip().splitlines()) == 1
    need = budget.gb(dz.design_memory(DesignConfig(grid=(10, 10, 8), population=100_000)))
    assert f"with a population of 100,000 needs about {need}" in p.stderr
