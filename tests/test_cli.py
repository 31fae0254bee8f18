"""The command line for ik, fk and workspace, run as a user would (a subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import run_cli_batch

from deltalib import Geometry, fk, ik
from deltalib.workspace import box_check

CASE = Geometry(a=30, b=70, R=20, r=10)
GEO = ["--a", "30", "--b", "70", "--R", "20", "--r", "10"]
SCRIPT = Path(sys.executable).parent / "deltalib"


def run(*args, exe=None):
    cmd = [exe] if exe else [sys.executable, "-m", "deltalib"]
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run(cmd + list(args), capture_output=True, text=True, env=env, timeout=300)


def run_json(*args):
    res = run(*args, "--json")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1  # one JSON object on one line
    return json.loads(lines[0])


def test_ik_json_matches_the_library_with_a_negative_coordinate():
    out = run_json("ik", *GEO, "--point", "-5,3,60")
    assert set(out) == {"theta_deg"}
    expected = np.rad2deg(ik(CASE, [-5.0, 3.0, 60.0]))
    assert np.allclose(out["theta_deg"], expected, rtol=0, atol=1e-12)


def test_fk_json_matches_the_library_and_inverts_ik():
    theta = ik(CASE, [-5.0, 3.0, 60.0])
    text = ",".join(repr(float(t)) for t in np.rad2deg(theta))
    out = run_json("fk", *GEO, "--theta-deg", text)
    assert set(out) == {"point"}
    assert np.allclose(out["point"], fk(CASE, theta), rtol=0, atol=1e-12)
    assert np.allclose(out["point"], [-5, 3, 60], rtol=0, atol=1e-9)
    neg = run_json("fk", *GEO, "--theta-deg", "-10,5,-2.5")  # leading minus sign
    assert np.allclose(neg["point"], fk(CASE, np.deg2rad([-10, 5, -2.5])), atol=1e-12)


def test_workspace_json_default_center_is_home():
    out = run_json("workspace", *GEO, "--box", "40,40,38")
    assert set(out) == {"corners_inside", "box_inside", "outside_point"}
    lib = box_check(CASE, (40, 40, 38))
    assert out["corners_inside"] is True and out["box_inside"] is False
    assert np.allclose(out["outside_point"], lib.outside_point)
    # home typed out: the closed form sqrt(b^2 - (R + a - r)^2) = sqrt(3300) for this design
    explicit = run_json("workspace", *GEO, "--box", "40,40,38", "--center", f"0,0,{3300 ** 0.5!r}")
    assert explicit["corners_inside"] is True and explicit["box_inside"] is False
    assert np.allclose(explicit["outside_point"], out["outside_point"], rtol=0, atol=1e-9)
    # and the default is not some other centre: 5 cm higher the answer changes
    higher = run_json("workspace", *GEO, "--box", "40,40,38", "--center", f"0,0,{3300 ** 0.5 - 5!r}")
    assert higher["corners_inside"] is False
    inside = run_json("workspace", *GEO, "--box", "40,40,30")
    assert inside == {"corners_inside": True, "box_inside": True, "outside_point": None}


def test_workspace_with_a_center_off_the_axis():
    out = run_json("workspace", *GEO, "--box", "10,10,10", "--center", "-60,0,40")
    lib = box_check(CASE, (10, 10, 10), (-60, 0, 40))
    assert out["corners_inside"] == lib.corners_inside and out["box_inside"] == lib.box_inside


def test_text_output():
    res = run("ik", *GEO, "--point", "0,0,57.44562646538029")
    assert res.returncode == 0 and res.stdout.startswith("theta_deg = ")
    values = [float(v) for v in res.stdout.split("=")[1].split(",")]
    assert np.allclose(values, 0, atol=1e-6)


BAD_INPUT = [
    (["ik", *GEO, "--point", "0,0,200"], "outside the workspace"),
    (["ik", *GEO, "--point", "0,0"], "three comma-separated numbers"),
    (["ik", *GEO, "--point", "0,nan,60"], "finite"),
    (["ik", "--a", "30", "--b", "70", "--R", "20", "--r", "-10", "--point", "0,0,60"], "r=-10"),
    (["ik", "--a", "30", "--b", "40", "--R", "20", "--r", "10", "--point", "0,0,60"], "cannot assemble"),
    (["ik", "--a", "30", "--b", "70", "--R", "20", "--point", "0,0,60"], "--r"),
    (["fk", *GEO, "--theta-deg", "180,-60,40"], "cannot assemble"),
    (["fk", *GEO, "--theta-deg", "1,2,x"], "three comma-separated numbers"),
    (["workspace", *GEO, "--box", "40,-40,30"], "positive"),
    (["workspace", *GEO, "--box", "40,40,30", "--center", "0,0"], "three comma-separated"),
    (["nosuchcommand"], "invalid choice"),
]


@pytest.fixture(scope="module")
def bad_input():
    """Each refused command line of BAD_INPUT, with and without --json, run by one
    interpreter (run_cli_batch: its imports paid once; test_installed_console_script and
    tests/test_hostile_cli.py run refusals as processes of their own)."""
    cases = {f"{k} {extra}": [*args, *extra] for k, (args, _) in enumerate(BAD_INPUT)
             for extra in ([], ["--json"])}
    return run_cli_batch(cases)


@pytest.mark.parametrize("k", range(len(BAD_INPUT)), ids=[w for _, w in BAD_INPUT])
def test_bad_input_exit_2_one_line_on_stderr_nothing_on_stdout(bad_input, k):
    words = BAD_INPUT[k][1]
    for extra in ([], ["--json"]):
        res = bad_input[f"{k} {extra}"]
        assert res.returncode == 2, (res.stdout, res.stderr)
        assert res.stdout == ""
        lines = res.stderr.splitlines()
        assert len(lines) == 1, res.stderr
        assert lines[0].startswith("deltalib") and words in lines[0]


def test_the_fk_failure_names_the_angles():
    res = run("fk", *GEO, "--theta-deg", "180,-60,40")
    assert "[180.0, -60.0, 40.0]" in res.stderr


@pytest.mark.skipif(not SCRIPT.exists(), reason="no console script next to this interpreter")
def test_installed_console_script():
    res = run("ik", *GEO, "--point", "-5,3,60", "--json", exe=str(SCRIPT))
    assert res.returncode == 0
    assert np.allclose(json.loads(res.stdout)["theta_deg"], np.rad2deg(ik(CASE, [-5, 3, 60])))
    bad = run("ik", *GEO, "--point", "0,0,200", exe=str(SCRIPT))
    assert bad.returncode == 2 and bad.stdout == "" and len(bad.stderr.splitlines()) == 1


def test_help_exits_cleanly():
    res = run("ik", "--help")
    assert res.returncode == 0 and "--point" in res.stdout and res.stderr == ""
