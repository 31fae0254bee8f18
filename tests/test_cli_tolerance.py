"""``deltalib tolerance``, run as a user runs it: ``python -m deltalib tolerance ...`` in a
subprocess.  The JSON is checked for its keys, for finite numbers (no NaN), for the order
the estimators must keep, and against the library called directly."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import run_cli

from deltalib import casestudy
from deltalib import tolerance as tl
from deltalib.geometry import Geometry

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
GEOM = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
KEYS = {"dx", "dy", "dz", "overall"}


def run(*args):
    return run_cli("tolerance", *GEOM, *args, timeout=300)


def parse(stdout):
    def no_nan(token):
        raise AssertionError(f"non-finite number {token} in the JSON")

    return json.loads(stdout, parse_constant=no_nan)


def check_order(out):
    for k in KEYS:
        assert out["monte_carlo"][k] <= out["worst_case"][k] <= out["certified"][k]
        q = [out["monte_carlo"]["quantiles"][p][k] for p in ("0.5", "0.9", "0.99")]
        assert q == sorted(q) and q[-1] <= out["monte_carlo"][k]


def test_point_json_matches_the_library():
    res = run("--point", "5,-5,75", "--tol-length", "0.01", "--tol-angle-deg", "0.01", "--eps-deg", "0.02",
              "--samples", "500", "--seed", "3", "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    assert set(out) == {"linear", "worst_case", "monte_carlo", "certified"}
    for key in ("linear", "worst_case"):
        assert set(out[key]) == KEYS
    assert set(out["monte_carlo"]) == KEYS | {"samples", "quantiles"}
    assert set(out["monte_carlo"]["quantiles"]) == {"0.5", "0.9", "0.99"}
    assert KEYS <= set(out["certified"])
    assert out["monte_carlo"]["samples"] == 500
    check_order(out)
    tol = tl.tolerance_vector(0.01, math.radians(0.01), math.radians(0.02))
    P = [5.0, -5.0, 75.0]
    ref = tl.worst_case(G_STAR, P, tol).estimate.as_dict()
    assert out["worst_case"] == pytest.approx(ref, rel=1e-12)
    lin = tl.linear(G_STAR, P, tol).as_dict()
    assert out["linear"] == pytest.approx(lin, rel=1e-12)
    mc = tl.monte_carlo(G_STAR, P, tol, samples=500, seed=3)
    assert out["monte_carlo"]["quantiles"]["0.9"] == pytest.approx(mc.quantiles[0.9].as_dict(), rel=1e-12)


def test_case_study_box_with_allowable_tolerance():
    res = run("--box", "40,40,30", "--grid", "3,3,3", "--tol-length", "0.01", "--samples", "200",
              "--accuracy", "0.175,0.175,0.2", "--max-boxes", "60", "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    check_order(out)
    T_d = out["allowable"]["tol_length"]
    pts = tl.prescribed_points(G_STAR, casestudy.BOX, None, (3, 3, 3))
    at = tl.worst_case(G_STAR, pts, tl.tolerance_vector(T_d)).estimate.array().max(axis=0)[:3]
    above = tl.worst_case(G_STAR, pts, tl.tolerance_vector(1.01 * T_d)).estimate.array().max(axis=0)[:3]
    assert np.all(at <= casestudy.TARGETS) and np.any(above > casestudy.TARGETS)


def test_box_progress_on_stderr_only_when_asked_with_json():
    args = ("--box", "40,40,30", "--grid", "3,3,3", "--tol-length", "0.01", "--samples", "50",
            "--max-boxes", "30", "--json")
    quiet, told = run(*args), run(*args, "--progress")
    assert quiet.returncode == told.returncode == 0, (quiet.stderr, told.stderr)
    assert quiet.stderr == ""
    n = parse(told.stdout)["certified"]["n_boxes"]
    assert parse(told.stdout) == parse(quiet.stdout)
    lines = told.stderr.splitlines()  # stderr is a pipe: one line when the stage ends
    assert len(lines) == 1 and lines[0].startswith(f"certified sub-box  {n:>4}/{n:<4} done in "), told.stderr


def test_text_output_and_normal_distribution():
    res = run("--point", "0,0,75", "--tol-length", "0.02", "--distribution", "normal", "--samples", "300")
    assert res.returncode == 0, res.stderr
    assert "worst case" in res.stdout and "certified bound" in res.stdout and "nan" not in res.stdout.lower()


@pytest.mark.parametrize("args, message", [
    (["--point", "0,0,75"], "--tol-length"),
    (["--tol-length", "0.01"], "--point"),
    (["--point", "0,0,75", "--box", "40,40,30", "--tol-length", "0.01"], "not allowed with"),
    (["--point", "0,0,75", "--tol-length", "-0.01"], "--tol-length must be non-negative"),
    (["--point", "0,0,75", "--tol-length", "nan"], "finite"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--samples", "0"], "--samples must be a positive"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--distribution", "cauchy"], "invalid choice"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--grid", "3,3,3"], "go with --box"),
    (["--point", "0,0,500", "--tol-length", "0.01"], "outside the workspace"),
    (["--point", "0,0,75", "--tol-length", "50"], "not smaller than its nominal length"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--eps-deg", "1", "--accuracy", "0.175,0.175,0.2"],
     "missed even with exact links"),
])
def test_bad_input_one_line_exit_2(args, message):
    res = run(*args, "--json")
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


# --------------------------------------------------------------------------- the old options
#: What ``tolerance`` printed (--json) for the old options before the tolerances covered
#: the robot model's 33 parameters: the 18-entry model of deltalib/tolerance.py at commit
#: 8ab5f01, run once with these arguments.
OLD_POINT = ["--point", "5,-5,75", "--tol-length", "0.01", "--tol-angle-deg", "0.01", "--eps-deg", "0.02",
             "--samples", "500", "--seed", "3"]
OLD_POINT_JSON = (
    {'linear': {'dx': 0.09908988270812044,
                'dy': 0.08861393742588872,
                'dz': 0.04210336627275452,
                'overall': 0.10192029246699866},
     'worst_case': {'dx': 0.09910170889997527,
                    'dy': 0.08864351815137894,
                    'dz': 0.042119485677744706,
                    'overall': 0.1019602427271},
     'monte_carlo': {'dx': 0.05075105476951247,
                     'dy': 0.05663120185147985,
                     'dz': 0.020159465065319182,
                     'overall': 0.057078275428492774,
                     'samples': 500,
                     'quantiles': {'0.5': {'dx': 0.01234261666868175,
                                           'dy': 0.012630958810138981,
                                           'dz': 0.005017253042673531,
                                           'overall': 0.022327066865279917},
                                   '0.9': {'dx': 0.029770689308068744,
                                           'dy': 0.027602824569892628,
                                           'dz': 0.011400591822365415,
                                           'overall': 0.0373431260182098},
                                   '0.99': {'dx': 0.04319962621909065,
                                            'dy': 0.04208823725384764,
                                            'dz': 0.018226639835921495,
                                            'overall': 0.04801681972625093}}},
     'certified': {'dx': 0.09962615249398987,
                   'dy': 0.08911896804838683,
                   'dz': 0.04276000488440945,
                   'overall': 0.10285745277444858,
                   'lower': {'dx': 0.09910170889997527,
                             'dy': 0.08864351815137894,
                             'dz': 0.042119485677744706,
                             'overall': 0.1019602427271},
                   'converged': True,
                   'n_boxes': 1}})
OLD_BOX = ["--box", "40,40,30", "--grid", "5,5,4", "--tol-length", "0.01", "--tol-angle-deg", "0.005",
           "--accuracy", "0.175,0.175,0.2", "--max-boxes", "30", "--samples", "200", "--seed", "1"]
OLD_BOX_JSON = (
    {'linear': {'dx': 0.08033878365036667,
                'dy': 0.07326983902889475,
                'dz': 0.033105729252599865,
                'overall': 0.08058950725597319},
     'worst_case': {'dx': 0.08035912974908044,
                    'dy': 0.07328908249505695,
                    'dz': 0.03313648451323559,
                    'overall': 0.08060934615581791},
     'monte_carlo': {'dx': 0.041312385925134976,
                     'dy': 0.04636019128038882,
                     'dz': 0.019604844789149922,
                     'overall': 0.04780822946257322,
                     'samples': 200,
                     'quantiles': {'0.5': {'dx': 0.011690925554884685,
                                           'dy': 0.009442499119647091,
                                           'dz': 0.005398964253224392,
                                           'overall': 0.01898339920895553},
                                   '0.9': {'dx': 0.024880631789290675,
                                           'dy': 0.02360670691863955,
                                           'dz': 0.011511485405989674,
                                           'overall': 0.03283939707656913},
                                   '0.99': {'dx': 0.037754697630326385,
                                            'dy': 0.039664568982462935,
                                            'dz': 0.016598189933891498,
                                            'overall': 0.04103564135931755}}},
     'certified': {'dx': 0.6817054316072376,
                   'dy': 0.6271639345095897,
                   'dz': 0.26895289207733547,
                   'overall': 0.8562252780156335,
                   'lower': {'dx': 0.07589843625681425,
                             'dy': 0.0715441662789047,
                             'dz': 0.03313648451323559,
                             'overall': 0.07838808789512265},
                   'converged': False,
                   'n_boxes': 30},
     'allowable': {'tol_length': 0.021877577395889244, 'axis': 'x'}})
#: The first-order T_d of G* over the default 11 x 11 x 9 grid, the twelve lengths alone,
#: by the same module (min over points and axes of target / first-order error per unit T).
OLD_T_D_LINEAR = 0.021837770071814155


def differences(new, old, where="json"):
    """{path: (new, old)} of the numbers that differ by more than 1e-11 relative (rounding),
    and the keys or values of other types that differ."""
    out = {}
    if isinstance(old, dict):
        for k in old:
            out.update(differences(new[k], old[k], f"{where}.{k}") if k in new else {f"{where}.{k}": (None, old[k])})
    elif isinstance(old, float):
        if new != pytest.approx(old, rel=1e-11, abs=1e-15):
            out[where] = (new, old)
    elif new != old:
        out[where] = (new, old)
    return out


def test_the_old_options_keep_their_numbers():
    """A nominal robot with the old options (--tol-length, --tol-angle-deg, --eps-deg) gives
    the old numbers: at a point all of them; over a box with a base-angle tolerance all but
    those of the worst case, which is now the maximum over the box and no longer over its
    vertices alone (it may only grow, by the interior gain of issue 20: a relative 1e-6
    here), and what follows from it (the certified bound's lower end and starting margin,
    T_d, which may only shrink)."""
    res = run(*OLD_POINT, "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    assert differences(out, OLD_POINT_JSON) == {}
    assert set(out["certified"]) - set(OLD_POINT_JSON["certified"]) == {"gap", "covers"}
    res = run(*OLD_BOX, "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    diff = differences(out, OLD_BOX_JSON)
    follows = {"json.worst_case.dx", "json.certified.lower.dx", "json.allowable.tol_length"}
    follows |= {f"json.certified.{k}" for k in KEYS}
    assert set(diff) <= follows, set(diff) - follows
    for path, (new, old) in diff.items():
        if path in ("json.worst_case.dx", "json.certified.lower.dx"):
            assert old < new <= old * (1 + 2e-6)
        elif path == "json.allowable.tol_length":
            assert old * (1 - 2e-6) <= new < old
        else:  # the bound: sound either way, from another starting margin
            assert new == pytest.approx(old, rel=1e-7)
    got = tl.allowable_length(G_STAR, casestudy.TARGETS, grid=tl.DEFAULT_GRID, estimator="linear")
    assert got.tol_length == pytest.approx(OLD_T_D_LINEAR, rel=1e-12)
    # issue 20: with the joint heights at +/- T too it drops to about 0.130 mm
    both = tl.allowable_length(G_STAR, casestudy.TARGETS, grid=tl.DEFAULT_GRID, classes=("length", "height"),
                               estimator="linear")
    assert 0.0125 < both.tol_length < 0.0135


# --------------------------------------------------------------------------- the whole model
NEW = ["--tol-height", "0.01", "--tol-tilt-deg", "0.01", "--tol-platform-angle-deg", "0.01"]


def full_tol():
    return tl.tolerance_vector(0.01, math.radians(0.01), math.radians(0.02), tol_height=0.01,
                               tol_tilt_rad=math.radians(0.01), tol_platform_angle_rad=math.radians(0.01))


def test_new_classes_and_after_homing_match_the_library():
    res = run("--point", "5,-5,75", "--tol-length", "0.01", "--tol-angle-deg", "0.01", "--eps-deg", "0.02",
              *NEW, "--samples", "300", "--seed", "3", "--after-homing", "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    assert set(out) == {"linear", "worst_case", "monte_carlo", "certified", "after_homing"}
    P, tol = [5.0, -5.0, 75.0], full_tol()
    assert out["worst_case"] == pytest.approx(tl.worst_case(G_STAR, P, tol).estimate.as_dict(), rel=1e-12)
    h = out["after_homing"]
    assert h["worst_case"] == pytest.approx(tl.worst_case(G_STAR, P, tol, homed=True).estimate.as_dict(), rel=1e-12)
    assert h["linear"] == pytest.approx(tl.linear(G_STAR, P, tol, homed=True).as_dict(), rel=1e-12)
    assert h["certified"] is None
    for k in KEYS:  # the certified bound covers every class; the gap is reported beside it
        assert out["worst_case"][k] <= out["certified"][k]
        assert out["certified"]["gap"][k] == pytest.approx(out["certified"][k] / out["worst_case"][k] - 1, rel=1e-9)
        assert h["monte_carlo"][k] <= h["worst_case"][k]


def test_allocation_on_the_command_line():
    res = run("--box", "40,40,30", "--grid", "3,3,3", "--tol-length", "0.01", "--samples", "50",
              "--max-boxes", "60", "--accuracy", "0.175,0.175,0.2", "--allocate",
              "--cost", "length=1,height=2,angle=1,tilt=1", "--json")
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    assert set(out["allocation"]) == {"length", "height", "angle", "tilt"}
    pts = tl.prescribed_points(G_STAR, casestudy.BOX, None, (3, 3, 3))
    deg = math.pi / 180
    a = tl.allocate(G_STAR, casestudy.TARGETS, {"length": 1.0, "height": 2.0, "angle": deg, "tilt": deg},
                    points=pts)
    for c, v in a.tolerances.items():
        assert out["allocation"][c] == pytest.approx(math.degrees(v) if c in tl.ANGULAR_CLASSES else v, rel=1e-9)
    rep = out["allocation_report"]
    assert rep["units"]["angle"] == "deg" and rep["dual_bound"] <= rep["linear_cost"] * (1 + 1e-12)
    assert all(rep["errors"][k] <= t for k, t in zip(("dx", "dy", "dz"), casestudy.TARGETS))


def test_a_robot_file_is_toleranced_as_it_is(tmp_path):
    from deltalib import robot as rb
    from deltalib.robotfile import load_robot, save_robot

    robot = rb.Robot.nominal(G_STAR).replace(b=[79.95, 79.90, 79.93], theta0=[1e-3, 0, -2e-3],
                                              tilt_radial=[0.002, 0, 0])
    path = tmp_path / "built.toml"
    save_robot(robot, path)
    loaded = load_robot(path)
    res = run_cli("tolerance", "--robot", str(path), "--point", "3,2,72", "--tol-length", "0.01", "--tol-height", "0.01",
                  "--samples", "100", "--json", timeout=300)
    assert res.returncode == 0, res.stderr
    out = parse(res.stdout)
    tol = tl.tolerance_vector(0.01, tol_height=0.01)
    assert out["worst_case"] == pytest.approx(tl.worst_case(loaded, [3.0, 2.0, 72.0], tol).estimate.as_dict(),
                                              rel=1e-12)
    nominal = tl.worst_case(G_STAR, [3.0, 2.0, 72.0], tol).estimate.as_dict()
    assert out["worst_case"]["dx"] != pytest.approx(nominal["dx"], rel=1e-6)


@pytest.mark.parametrize("args, message", [
    (["--point", "0,0,75", "--tol-length", "0.01", "--allocate"], "--allocate needs the targets"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--cost", "length=1"], "--cost goes with --allocate"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--accuracy", "0.175,0.175,0.2", "--allocate",
      "--cost", "width=1"], "unknown parameter class 'width'"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--accuracy", "0.175,0.175,0.2", "--allocate",
      "--cost", "length=-1"], "must be positive"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--accuracy", "0.175,0.175,0.2", "--allocate",
      "--cost", "length"], "class=weight pairs"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-height", "-1"], "--tol-height must be non-negative"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-tilt-deg", "50"], "beyond deltalib.robot's limit"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-platform-angle-deg", "95"], "below 90 degrees"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-height", "nan"], "--tol-height: expected a finite"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-tilt-deg", "-1"], "--tol-tilt-deg must be non-negative"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-platform-angle-deg", "-0.5"],
     "--tol-platform-angle-deg must be non-negative"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-height", "100"], "h_1 = 100) cannot assemble"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--accuracy", "0.175,0.175,0.2", "--allocate",
      "--cost", "length=1,length=2"], "class length given twice"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--accuracy", "0.175,0.175,0.2", "--allocate",
      "--cost", "length=inf"], "length = 'inf' is not a finite number"),
    (["--point", "0,0,75", "--tol-length", "0.01", "--tol-height", "0.01", "--after-homing",
      "--accuracy", "0.001,0.001,0.001"], "missed even with exact links"),
])
def test_bad_new_options_one_line_exit_2(args, message):
    res = run(*args, "--json")
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
