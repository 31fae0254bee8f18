"""Objectives and error models as data (deltalib.objectives) and their use by the design.

The cross-checks are independent of the code under test: the global conditioning index
from numpy's condition number of the Jacobian at every grid point, kappa_W and eta_W
from the stiffness indices point by point, the first-order Level 2 roots in closed form
from the Jacobian, and the evaluation count from a counter wrapped around the problem.
"""

import math

import numpy as np
import pytest

from deltalib import design as design_mod
from deltalib import objectives as obj
from deltalib.config import ConfigError, DesignConfig, config_from_dict
from deltalib.design import DesignError, design, dominates, evaluate_design, level1, level2, prescribed_points
from deltalib.errors import DeltaError
from deltalib.geometry import Geometry
from deltalib.kinematics import jacobian
from deltalib.stiffness import stiffness_indices

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
BOX = (40.0, 40.0, 30.0)
GRID = (6, 5, 4)
SMALL = DesignConfig(grid=(5, 5, 4), population=12, generations=10, seed=3)
BACKENDS = ["numpy", "numba"]


def grid_points(g, box=BOX, grid=GRID):
    axes = [np.linspace(-s / 2, s / 2, k) + c for s, k, c in zip(box, grid, g.home)]
    return obj.GridPoints(*axes)


def direct_gci(g, points):
    """Mean over the points of 1/cond_2(J), cond by numpy's SVD."""
    return float(np.mean(1.0 / np.linalg.cond(jacobian(g, points))))


def test_registry_holds_the_three_objectives():
    assert list(obj.OBJECTIVES)[:3] == ["kappa_W", "eta_W", "gci"]
    senses = {n: obj.get(n).sense for n in ("kappa_W", "eta_W", "gci")}
    assert senses == {"kappa_W": "min", "eta_W": "max", "gci": "max"}
    assert obj.DEFAULT_OBJECTIVES == ("kappa_W", "eta_W") == DesignConfig().objectives
    with pytest.raises(DeltaError, match=r"unknown objective 'x' \(known: kappa_W, eta_W, gci"):
        obj.get("x")
    with pytest.raises(DeltaError, match="already registered"):
        obj.register(obj.get("gci"))
    with pytest.raises(DeltaError, match="sense"):
        obj.Objective("y", "minimise", "1", "", lambda g, p, b: 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gci_against_numpy_condition_number(backend):
    pts = grid_points(G_STAR)
    ref = direct_gci(G_STAR, pts.array())
    assert 0.0 < ref < 1.0
    assert math.isclose(obj.get("gci")(G_STAR, pts, backend), ref, rel_tol=1e-10)
    # the same from an array of points, and through the evaluation Level 1 uses
    arr = prescribed_points(G_STAR, BOX, None, GRID)
    assert math.isclose(obj.get("gci")(G_STAR, arr, backend), direct_gci(G_STAR, arr), rel_tol=1e-10)
    both = obj.evaluate(["kappa_W", "gci"], G_STAR, pts, backend=backend)
    assert math.isclose(both["gci"], ref, rel_tol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_kappa_eta_against_pointwise_indices(backend):
    pts = grid_points(G_STAR)
    kappa, eta = stiffness_indices(G_STAR, pts.array(), backend="numpy")
    for names in (["kappa_W", "eta_W"], ["eta_W"], ["gci", "eta_W", "kappa_W"]):
        v = obj.evaluate(names, G_STAR, pts, backend=backend)
        assert list(v) == names
        assert "kappa_W" not in v or math.isclose(v["kappa_W"], kappa.max(), rel_tol=1e-10)
        assert "eta_W" not in v or math.isclose(v["eta_W"], eta.min(), rel_tol=1e-10)


def test_shared_measure_is_one_kernel_pass(monkeypatch):
    calls = {"grid": 0, "points": 0}
    grid_indices, stiff = obj.grid_indices, obj.stiffness_indices

    def counting_grid(*a, **k):
        calls["grid"] += 1
        return grid_indices(*a, **k)

    def counting_points(*a, **k):
        calls["points"] += 1
        return stiff(*a, **k)

    monkeypatch.setattr(obj, "grid_indices", counting_grid)
    monkeypatch.setattr(obj, "stiffness_indices", counting_points)
    pts = grid_points(G_STAR)
    obj.evaluate(["kappa_W", "eta_W"], G_STAR, pts)
    assert calls == {"grid": 1, "points": 0}
    obj.evaluate(["kappa_W", "gci"], G_STAR, pts)  # the extrema come from gci's field
    assert calls == {"grid": 1, "points": 1}
    obj.evaluate(["gci"], G_STAR, pts)
    assert calls == {"grid": 1, "points": 2}


def test_objectives_do_not_exist_off_the_workspace():
    g = Geometry(a=10, b=20, R=10, r=5)
    pts = grid_points(g)  # W_P of 40 x 40 x 30 cannot fit this robot
    assert obj.evaluate(["kappa_W", "eta_W"], g, pts) is None
    assert obj.evaluate(["gci"], g, pts) is None
    assert math.isnan(obj.get("gci")(g, pts))


@pytest.mark.parametrize("backend", BACKENDS)
def test_level1_with_gci_end_to_end(backend):
    cfg = SMALL.replace(objectives=("kappa_W", "gci"))
    res = level1(cfg, backend=backend)
    assert list(res.objectives) == ["kappa_W", "gci"] and len(res) >= 2
    for k, g in enumerate(res.geometries):
        pts = prescribed_points(g, cfg.box, None, cfg.grid)
        assert math.isclose(res.objectives["gci"][k], direct_gci(g, pts), rel_tol=1e-9)
        kappa, _ = stiffness_indices(g, pts, backend="numpy")
        assert math.isclose(res.kappa_W[k], kappa.max(), rel_tol=1e-9)
    assert np.all(np.diff(res.kappa_W) >= 0)  # listed by increasing kappa_W
    F = res.F
    np.testing.assert_array_equal(F[:, 1], -res.objectives["gci"])
    for i in range(len(F)):
        assert not any(dominates(F[j], F[i]) for j in range(len(F)))
    with pytest.raises(AttributeError, match="eta_W is not an objective of this run"):
        res.eta_W
    F, G = evaluate_design(res.geometries[0], cfg, backend=backend)
    assert max(G) <= 0 and F == (res.kappa_W[0], -res.objectives["gci"][0])


def test_first_objective_sets_the_order():
    res = level1(SMALL.replace(objectives=("gci", "kappa_W")))
    gci = res.objectives["gci"]
    assert np.all(np.diff(gci) <= 0)  # best (largest) gci first
    assert list(res.objectives) == ["gci", "kappa_W"]


def test_evaluations_counted_by_pymoo(monkeypatch):
    rows = [0]
    evaluate = design_mod.DeltaDesignProblem._evaluate

    def counting(self, X, out, *a, **k):
        rows[0] += len(X)
        return evaluate(self, X, out, *a, **k)

    monkeypatch.setattr(design_mod.DeltaDesignProblem, "_evaluate", counting)
    cfg = SMALL.replace(generations=5)
    res = level1(cfg)
    assert res.n_evaluations == rows[0] == cfg.population * cfg.generations


def test_problem_names_its_objectives_and_constraints():
    p = design_mod.DeltaDesignProblem(SMALL.replace(objectives=("eta_W", "gci", "kappa_W")))
    assert p.objective_names == ("eta_W", "gci", "kappa_W") and p.n_obj == 3
    assert p.constraint_names == ("assembly", "workspace", "grid") and p.n_ieq_constr == 3
    assert p.var_names == ("a", "b", "R", "r")
    np.testing.assert_array_equal(p.xl, [SMALL.bounds[k][0] for k in "abRr"])


def test_a_new_objective_is_one_function_and_one_line(monkeypatch):
    def mean_kappa(geometry, points, backend):
        kappa, _ = stiffness_indices(geometry, points.array(), backend=backend)
        return kappa.mean()

    monkeypatch.setattr(obj, "OBJECTIVES", dict(obj.OBJECTIVES))
    monkeypatch.setattr(design_mod._objectives, "OBJECTIVES", obj.OBJECTIVES)
    import deltalib.config as config_mod
    monkeypatch.setattr(config_mod, "OBJECTIVES", obj.OBJECTIVES)
    obj.register(obj.Objective("mean_kappa", "min", "length^2/k", "mean stiffness index", mean_kappa))
    cfg = SMALL.replace(objectives=("mean_kappa", "eta_W"), generations=4)
    res = level1(cfg)
    for k, g in enumerate(res.geometries):
        kappa, _ = stiffness_indices(g, prescribed_points(g, cfg.box, None, cfg.grid))
        assert math.isclose(res.objectives["mean_kappa"][k], kappa.mean(), rel_tol=1e-9)
    assert np.all(np.diff(res.objectives["mean_kappa"]) >= 0)


# --- Level 2 error models ------------------------------------------------------------
def test_first_order_model_roots_in_closed_form():
    targets = np.array([0.175, 0.175, 0.2])
    res = level2(G_STAR, targets, box=BOX, grid=GRID, model="first_order")
    J = jacobian(G_STAR, prescribed_points(G_STAR, BOX, None, GRID))
    roots = targets / np.abs(J).sum(axis=-1).max(axis=0)  # eps * max sum_j |J_ij| = target
    np.testing.assert_allclose(res.roots_rad, roots, rtol=1e-9)
    assert res.model == "first_order" and res.axis == "xyz"[int(np.argmin(roots))]
    geo = level2(G_STAR, targets, box=BOX, grid=GRID)
    assert geo.model == "geometric"
    # the first-order model is the small-eps limit: close to Algorithm 1 at these eps
    assert abs(res.eps_d_rad / geo.eps_d_rad - 1.0) < 0.05
    with pytest.raises(DeltaError, match=r"unknown Level 2 error model 'exact' \(known: geometric, first_order"):
        level2(G_STAR, targets, box=BOX, grid=GRID, model="exact")


def test_design_with_gci_and_first_order_end_to_end():
    cfg = SMALL.replace(objectives=("kappa_W", "gci"), error_model="first_order", generations=5, population=8)
    res = design(cfg)
    assert all(m.level2 is None or m.level2.model == "first_order" for m in res.members)
    ok = [m for m in res.members if m.selectable]
    best = max(m.level2.eps_d_rad for m in ok)
    assert res.selected.level2.eps_d_rad == best
    tied = [m for m in ok if m.level2.eps_d_rad == best]
    assert res.selected.kappa_W == min(m.kappa_W for m in tied)  # ties: the first objective
    d = res.as_dict()
    assert [o["name"] for o in d["objectives"]] == ["kappa_W", "gci"] and d["level2_model"] == "first_order"
    assert all("eta_W" not in m and set(m["objectives"]) == {"kappa_W", "gci"} for m in d["pareto"])


def test_progress_callable_and_bar(capsys):
    seen = []
    design(SMALL.replace(generations=3, population=6), progress=lambda *a: seen.append(a))
    stages = [s for s, _, _ in seen]
    assert stages[:3] == ["level1"] * 3 and seen[2] == ("level1", 3, 3)
    assert set(stages[3:]) == {"level2"} and seen[-1][1] == seen[-1][2]
    design(SMALL.replace(generations=3, population=6), progress=True)
    err = capsys.readouterr().err
    assert "Level 1 (NSGA-II)" in err and "3/3" in err and "Level 2 (Brent)" in err


# --- configuration ---------------------------------------------------------------------
@pytest.mark.parametrize("value, pattern", [
    (["kappa_W", "gcii"], r"unknown objective 'gcii' \(known: kappa_W, eta_W, gci"),
    ([], r"level1\.objectives = \[\] is empty.*known: kappa_W, eta_W, gci"),
    (["gci", "gci"], r"names 'gci' twice"),
    ("gci", r"must be a list of objective names"),
    ([1, 2], r"must be a list of objective names"),
])
def test_bad_objectives_rejected_in_one_line(value, pattern):
    with pytest.raises(ConfigError, match=pattern) as exc:
        config_from_dict({"level1": {"objectives": value}})
    assert "\n" not in str(exc.value)


def test_config_objectives_and_model_round_trip():
    cfg = config_from_dict({"level1": {"objectives": ["kappa_W", "gci"]}, "level2": {"model": "first_order"}})
    assert cfg.objectives == ("kappa_W", "gci") and cfg.error_model == "first_order"
    assert config_from_dict(cfg.as_dict() | {"workspace": {k: v for k, v in cfg.as_dict()["workspace"].items()
                                                           if v is not None}}) == cfg
    with pytest.raises(ConfigError, match=r"level2\.model = 'exact'.*known: geometric, first_order"):
        config_from_dict({"level2": {"model": "exact"}})
    with pytest.raises(ConfigError, match=r"unknown config key level1\.objective "):
        config_from_dict({"level1": {"objective": ["gci"]}})
    assert DesignConfig().constraint == "corners"  # the thesis's test stays the default


def test_no_feasible_design_still_named_with_gci():
    cfg = SMALL.replace(bounds={"a": (5, 6), "b": (55, 56)}, generations=2, population=6,
                        objectives=("gci",))
    with pytest.raises(DesignError, match="no feasible design"):
        level1(cfg)


def test_gci_example_file():
    from deltalib.config import load_config

    cfg = load_config("examples/stiffness_and_gci.toml")
    assert cfg == DesignConfig(objectives=("kappa_W", "gci"))
