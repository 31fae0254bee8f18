"""The design configuration (deltalib.config): every check at its boundary, both sides.

Each rejected value is paired with the nearest accepted one, so a check that is dropped,
loosened or tightened fails here; the messages must name the key and the value.  The
expected values are written out by hand (the thesis's case study, chapter 6), not read
from the library.
"""

from __future__ import annotations

import math

import pytest

from deltalib.config import ConfigError, DesignConfig, config_from_dict, load_config, read_toml

THESIS = {"a": (5.0, 45.0), "b": (55.0, 95.0), "R": (10.0, 20.0), "r": (5.0, 10.0)}


def test_defaults_are_the_case_study():
    c = DesignConfig()
    assert c.targets == (0.175, 0.175, 0.2) and c.box == (40.0, 40.0, 30.0)
    assert c.center is None and c.grid == (80, 80, 40) and c.constraint == "corners"
    assert c.bounds == THESIS
    assert (c.population, c.generations, c.crossover, c.mutation, c.seed) == (20, 400, 0.8, 0.08, 1)
    assert c.eps_deg == (0.001, 0.5) and c.objectives == ("kappa_W", "eta_W")
    assert c.error_model == "geometric"
    assert (c.min_type1, c.min_type2, c.theta1_range_deg, c.passive_cone_deg) == (0.0, 0.0, None, None)
    assert c.limits.trivial


# --- level2.eps_deg: 0 < lo < hi < 90 -------------------------------------------------
@pytest.mark.parametrize("eps", [[0.001, 90], [0.001, 90.0], [1, 120], [0.001, 1e300]])
def test_eps_interval_reaching_90_degrees_is_rejected(eps):
    with pytest.raises(ConfigError, match=r"level2\.eps_deg.*below 90 degrees"):
        config_from_dict({"level2": {"eps_deg": eps}})


@pytest.mark.parametrize("eps", [[0.001, 89.999], [1e-6, 0.5], [10, 80]])
def test_eps_interval_below_90_degrees_is_kept(eps):
    assert config_from_dict({"level2": {"eps_deg": eps}}).eps_deg == tuple(float(v) for v in eps)


@pytest.mark.parametrize("eps, words", [
    ([0.0, 0.5], r"level2\.eps_deg\[0\] = 0\.0 must be positive"),
    ([-0.1, 0.5], r"level2\.eps_deg\[0\] = -0\.1 must be positive"),
    ([0.5, 0.5], r"level2\.eps_deg = \[0\.5, 0\.5\]: the lower bound must be below the upper"),
    ([0.5, 0.001], r"level2\.eps_deg = \[0\.5, 0\.001\]"),
    ([0.001], r"level2\.eps_deg = \[0\.001\] must be a list \[lower, upper\]"),
    ([0.001, 0.2, 0.5], r"level2\.eps_deg = \[0\.001, 0\.2, 0\.5\] must be a list"),
    ("0.5", r"level2\.eps_deg = '0\.5' must be a list"),
    ([0.001, float("nan")], r"level2\.eps_deg\[1\] = nan must be finite"),
    ([0.001, float("inf")], r"level2\.eps_deg\[1\] = inf must be finite"),
])
def test_bad_eps_intervals(eps, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict({"level2": {"eps_deg": eps}})


# --- ga.seed >= 0, population >= 4, generations >= 1 -------------------------------------
@pytest.mark.parametrize("seed", [-1, -2**31])
def test_negative_seed_is_rejected(seed):
    with pytest.raises(ConfigError, match=rf"ga\.seed = {seed} must be at least 0"):
        config_from_dict({"ga": {"seed": seed}})
    with pytest.raises(ConfigError, match=r"ga\.seed"):
        DesignConfig(seed=seed)


def test_seed_zero_and_large_are_kept():
    assert config_from_dict({"ga": {"seed": 0}}).seed == 0
    assert config_from_dict({"ga": {"seed": 2**40}}).seed == 2**40


@pytest.mark.parametrize("key, low, ok", [("population", 3, 4), ("generations", 0, 1)])
def test_ga_sizes_at_their_minimum(key, low, ok):
    with pytest.raises(ConfigError, match=rf"ga\.{key} = {low} must be at least {ok}"):
        config_from_dict({"ga": {key: low}})
    assert getattr(config_from_dict({"ga": {key: ok}}), key) == ok


@pytest.mark.parametrize("value", [1.5, "3", True, None])
def test_seed_must_be_an_integer(value):
    with pytest.raises(ConfigError, match=r"ga\.seed = .* must be an integer"):
        config_from_dict({"ga": {"seed": value}})


@pytest.mark.parametrize("key", ["crossover", "mutation"])
def test_probabilities_at_their_bounds(key):
    for p in (0.0, 1.0, 0.5):
        assert getattr(config_from_dict({"ga": {key: p}}), key) == p
    assert getattr(config_from_dict({"ga": {key: 1}}), key) == 1.0
    for p in (-1e-12, 1.0000001, 2):
        with pytest.raises(ConfigError, match=rf"ga\.{key} = .* must be a probability in \[0, 1\]"):
            config_from_dict({"ga": {key: p}})
    with pytest.raises(ConfigError, match=rf"ga\.{key} = '0\.5' must be a number"):
        config_from_dict({"ga": {key: "0.5"}})


# --- workspace.center, box, grid ----------------------------------------------------------
@pytest.mark.parametrize("center", [[0, 60], [0.0], [], [0, 0, 60, 1], 60, "0,0,60"])
def test_center_must_have_three_components(center):
    with pytest.raises(ConfigError, match=r"workspace\.center = .* must be a list of three numbers"):
        config_from_dict({"workspace": {"center": center}})
    with pytest.raises(ConfigError, match=r"workspace\.center"):
        DesignConfig(center=center)


def test_center_of_three_numbers_is_kept_negative_or_zero():
    assert config_from_dict({"workspace": {"center": [0, -5, 60]}}).center == (0.0, -5.0, 60.0)
    assert DesignConfig(center=(0, 0, 0)).center == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match=r"workspace\.center\[1\] = nan must be finite"):
        DesignConfig(center=(0, float("nan"), 60))
    with pytest.raises(ConfigError, match=r"workspace\.center\[2\] = '60' must be a number"):
        DesignConfig(center=(0, 0, "60"))


@pytest.mark.parametrize("box, words", [
    ([40, 40], r"workspace\.box = \[40, 40\] must be a list of three numbers"),
    ([40, 0, 30], r"workspace\.box\[1\] = 0\.0 must be positive"),
    ([40, 40, -30], r"workspace\.box\[2\] = -30\.0 must be positive"),
    ([40, True, 30], r"workspace\.box\[1\] = True must be a number"),
])
def test_bad_boxes(box, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict({"workspace": {"box": box}})


def test_small_box_and_grid_at_minimum_are_kept():
    c = config_from_dict({"workspace": {"box": [1e-6, 2, 3], "grid": [2, 2, 2]}})
    assert c.box == (1e-6, 2.0, 3.0) and c.grid == (2, 2, 2)


@pytest.mark.parametrize("grid, words", [
    ([80, 80], r"workspace\.grid = \[80, 80\] must be three integers"),
    ([80, 1, 40], r"workspace\.grid\[1\] = 1 must be at least 2"),
    ([80, 80, 4.0], r"workspace\.grid\[2\] = 4\.0 must be an integer"),
    (80, r"workspace\.grid = 80 must be three integers"),
])
def test_bad_grids(grid, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict({"workspace": {"grid": grid}})


def test_constraint_names():
    assert config_from_dict({"workspace": {"constraint": "box"}}).constraint == "box"
    assert config_from_dict({"workspace": {"constraint": "corners"}}).constraint == "corners"
    with pytest.raises(ConfigError, match=r"workspace\.constraint = 'Box': choose one of 'corners', 'box'"):
        config_from_dict({"workspace": {"constraint": "Box"}})


def test_margins_and_joint_limits_are_checked_and_kept():
    c = config_from_dict({"workspace": {"min_type1": 0.1, "min_type2": 0.2,
                                        "theta1_range_deg": [-60, 90], "passive_cone_deg": 40}})
    assert (c.min_type1, c.min_type2, c.theta1_range_deg, c.passive_cone_deg) == (0.1, 0.2, (-60.0, 90.0), 40.0)
    assert not c.limits.trivial
    assert c.limits.min_type1 == 0.1 and c.limits.passive_cone_deg == 40.0
    with pytest.raises(ConfigError, match=r"config key workspace\.min_type1"):
        config_from_dict({"workspace": {"min_type1": -0.1}})


# --- targets, bounds ----------------------------------------------------------------
def test_targets_replace_one_axis_and_are_positive():
    c = config_from_dict({"targets": {"dy": 0.3}})
    assert c.targets == (0.175, 0.3, 0.2)
    assert config_from_dict({"targets": {"dx": 1}}).targets == (1.0, 0.175, 0.2)
    for bad, words in ((0, "must be positive"), (-1, "must be positive"), ("1", "must be a number"),
                       (float("inf"), "must be finite")):
        with pytest.raises(ConfigError, match=rf"targets\.dz = .* {words}"):
            config_from_dict({"targets": {"dz": bad}})
    with pytest.raises(ConfigError, match=r"targets = \(0\.1, 0\.1\) must be three numbers"):
        DesignConfig(targets=(0.1, 0.1))
    with pytest.raises(ConfigError, match=r"targets\.dy = -0\.1 must be positive"):
        DesignConfig(targets=(0.1, -0.1, 0.1))


def test_bounds_merge_with_the_thesis_and_check_order():
    c = config_from_dict({"bounds": {"a": [20, 30]}})
    assert c.bounds == dict(THESIS, a=(20.0, 30.0))
    c = config_from_dict({"bounds": {"r": [6, 7]}}, base=c)
    assert c.bounds == dict(THESIS, a=(20.0, 30.0), r=(6.0, 7.0))
    with pytest.raises(ConfigError, match=r"bounds\.R = \[20, 20\]: the lower bound must be below"):
        config_from_dict({"bounds": {"R": [20, 20]}})
    with pytest.raises(ConfigError, match=r"bounds\.b\[0\] = 0\.0 must be positive"):
        config_from_dict({"bounds": {"b": [0, 20]}})
    with pytest.raises(ConfigError, match=r"bounds\.a = \[5\] must be a list \[lower, upper\]"):
        config_from_dict({"bounds": {"a": [5]}})
    with pytest.raises(ConfigError, match=r"unknown config key bounds\.c \(allowed: a, b, R, r\)"):
        DesignConfig(bounds={"c": (1, 2)})
    with pytest.raises(ConfigError, match=r"bounds = \[1, 2\] must be a table"):
        DesignConfig(bounds=[1, 2])


# --- level1.objectives, level2.model ------------------------------------------------------
def test_objectives():
    assert config_from_dict({"level1": {"objectives": ["gci"]}}).objectives == ("gci",)
    assert config_from_dict({"level1": {"objectives": ["eta_W", "kappa_W"]}}).objectives == ("eta_W", "kappa_W")
    with pytest.raises(ConfigError, match=r"level1\.objectives = \['kappa_W', 'kappa_W'\] names 'kappa_W' twice"):
        config_from_dict({"level1": {"objectives": ["kappa_W", "kappa_W"]}})
    for bad, words in (([], "is empty"), (["kappa"], "unknown objective 'kappa'"),
                       ("kappa_W", "must be a list of objective names"), ([1], "must be a list of objective names")):
        with pytest.raises(ConfigError, match=rf"level1\.objectives .*{words}.*known: kappa_W, eta_W"):
            config_from_dict({"level1": {"objectives": bad}})


def test_error_model():
    assert config_from_dict({"level2": {"model": "first_order"}}).error_model == "first_order"
    for bad in ("linear", 1, None):
        with pytest.raises(ConfigError, match=r"level2\.model = .*unknown error model \(known: geometric"):
            config_from_dict({"level2": {"model": bad}})


# --- the TOML layout ----------------------------------------------------------------
def test_as_dict_is_the_toml_layout_and_reads_back():
    c = config_from_dict({"targets": {"dx": 0.1}, "workspace": {"center": [1, 2, 60], "grid": [5, 6, 7],
                                                                "constraint": "box", "passive_cone_deg": 35},
                          "bounds": {"a": [20, 30]}, "ga": {"seed": 0, "population": 6},
                          "level1": {"objectives": ["gci"]}, "level2": {"model": "first_order"}})
    d = c.as_dict()
    assert d["targets"] == {"dx": 0.1, "dy": 0.175, "dz": 0.2}
    assert d["workspace"] == {"box": [40.0, 40.0, 30.0], "center": [1.0, 2.0, 60.0], "grid": [5, 6, 7],
                              "constraint": "box", "min_type1": 0.0, "min_type2": 0.0,
                              "theta1_range_deg": None, "passive_cone_deg": 35.0}
    assert d["bounds"]["a"] == [20.0, 30.0] and d["bounds"]["b"] == [55.0, 95.0]
    assert d["ga"] == {"population": 6, "generations": 400, "crossover": 0.8, "mutation": 0.08, "seed": 0}
    assert d["level1"] == {"objectives": ["gci"]}
    assert d["level2"] == {"eps_deg": [0.001, 0.5], "model": "first_order"}
    d["workspace"] = {k: v for k, v in d["workspace"].items() if v is not None}
    assert config_from_dict(d) == c
    assert DesignConfig().as_dict()["workspace"]["center"] is None


def test_replace_validates_again():
    c = DesignConfig().replace(seed=5)
    assert c.seed == 5 and c.population == 20
    with pytest.raises(ConfigError, match=r"ga\.seed = -5"):
        c.replace(seed=-5)


@pytest.mark.parametrize("data, words", [
    ([1, 2], r"a design configuration must be a table of sections, got \[1, 2\]"),
    ({"ga": 3}, r"config section \[ga\] must be a table, got 3"),
    ({"workspace": {"centre": [0, 0, 60]}}, r"unknown config key workspace\.centre \(allowed in \[workspace\]: box,"),
    ({"level3": {}}, r"unknown config section \[level3\] \(allowed: targets, workspace, bounds, ga, level1, level2, limits, motor, masses, task, links\)"),
])
def test_bad_layouts(data, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict(data)


def test_base_config_is_the_starting_point():
    base = DesignConfig(seed=9, targets=(0.3, 0.3, 0.3))
    c = config_from_dict({"targets": {"dz": 0.4}}, base=base)
    assert c.seed == 9 and c.targets == (0.3, 0.3, 0.4)
    assert config_from_dict({}) == DesignConfig()


def test_files(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[workspace]\ncenter = [0, 60]\n")
    with pytest.raises(ConfigError, match=r"workspace\.center = \[0, 60\]"):
        load_config(f)
    f.write_text("[level2]\neps_deg = [0.001, 90]\n")
    with pytest.raises(ConfigError, match=r"level2\.eps_deg = \[0\.001, 90\.0\]: eps must stay below 90"):
        load_config(f)
    f.write_text("[ga]\nseed = -1\n")
    with pytest.raises(ConfigError, match=r"ga\.seed = -1 must be at least 0"):
        load_config(f)
    f.write_text("[ga]\nseed = 4\n")
    assert load_config(f) == DesignConfig(seed=4) and read_toml(f) == {"ga": {"seed": 4}}
    with pytest.raises(ConfigError, match=r"config file '.*missing\.toml' does not exist"):
        read_toml(tmp_path / "missing.toml")
    f.write_text("seed = = 4\n")
    with pytest.raises(ConfigError, match=r"config file '.*c\.toml' is not valid TOML"):
        load_config(f)
    assert math.isclose(load_config("examples/case_study.toml").targets[2], 0.2)


def test_values_are_normalised_to_tuples_of_floats():
    """Lists and integers from TOML are stored as the documented tuples of floats."""
    c = DesignConfig(targets=[1, 2, 3], box=[40, 40, 30], center=[0, 0, 60], grid=[5, 6, 7],
                     min_type1=0, min_type2=1, theta1_range_deg=[-60, 90], passive_cone_deg=40,
                     crossover=1, mutation=0, eps_deg=[1, 2])
    assert c.targets == (1.0, 2.0, 3.0) and c.box == (40.0, 40.0, 30.0) and c.center == (0.0, 0.0, 60.0)
    assert c.grid == (5, 6, 7) and c.eps_deg == (1.0, 2.0) and c.theta1_range_deg == (-60.0, 90.0)
    for v in (*c.targets, *c.box, *c.center, *c.eps_deg, *c.theta1_range_deg, c.min_type1, c.min_type2,
              c.passive_cone_deg, c.crossover, c.mutation):
        assert type(v) is float
    assert c.as_dict()["workspace"]["theta1_range_deg"] == [-60.0, 90.0]
    assert c.as_dict()["workspace"]["min_type2"] == 1.0


@pytest.mark.parametrize("targets, key", [((-1, 1, 1), "dx"), ((1, 0, 1), "dy"), ((1, 1, -2), "dz")])
def test_target_errors_name_the_axis(targets, key):
    with pytest.raises(ConfigError, match=rf"config key targets\.{key} = "):
        DesignConfig(targets=targets)


def test_error_model_message_lists_the_models():
    with pytest.raises(ConfigError, match=r"\(known: geometric, first_order\)"):
        DesignConfig(error_model="linear")
