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
])
def test_bad_new_options_one_line_exit_2(args, message):
    res = run(*args, "--json")
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
