"""The CLI's analysis commands, run as a user runs them: ``python -m deltalib ...`` in a
subprocess.  Numbers are checked against references computed here without the library's
stiffness and error code (eigvalsh of J J^T; Newton's method for the corner poses)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import run_cli

from deltalib.geometry import E, Geometry
from deltalib.kinematics import ik

G = Geometry(a=30, b=70, R=20, r=10)
GEOM = ["--a", "30", "--b", "70", "--R", "20", "--r", "10"]
#: The eight corners of the input box theta_0 +/- eps, written out (not the library's table).
SIGNS = [(sx, sy, sz) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)]


def closure_jacobian(P):
    """dP/dtheta from the derivative of the closures |P + r e_i - B_i(theta_i)|^2 = b^2."""
    P = np.asarray(P, float)
    t = ik(G, P)[:, None]
    z = np.array([0.0, 0.0, 1.0])
    D = P + G.r * E - ((G.R + G.a * np.cos(t)) * E + G.a * np.sin(t) * z)
    dB = G.a * (-np.sin(t) * E + np.cos(t) * z)
    return np.linalg.solve(D, np.diag(np.sum(D * dB, axis=1)))


def run(*args):
    return run_cli(*args, timeout=300)


def corner_errors(P0, eps):
    """Per-axis and overall maxima over the eight corners, by Newton on the spheres."""
    P0 = np.asarray(P0, float)
    out = []
    for s in SIGNS:
        theta = ik(G, P0) + eps * np.array(s, float)
        B = np.array([(G.R + G.a * np.cos(t)) * e + [0, 0, G.a * np.sin(t)] for t, e in zip(theta, E)])
        P = P0.copy()
        for _ in range(50):
            D = P + G.r * E - B
            P = P - np.linalg.solve(2 * D, np.sum(D * D, axis=1) - G.b**2)
        out.append(P - P0)
    d = np.array(out)
    return {"dx": np.abs(d[:, 0]).max(), "dy": np.abs(d[:, 1]).max(), "dz": np.abs(d[:, 2]).max(),
            "overall": np.linalg.norm(d, axis=1).max()}


@pytest.mark.parametrize("point", ["0,0,67", "-12.5,7,70", "20,-15,60"])
def test_stiffness_json(point):
    res = run("stiffness", *GEOM, "--point", point, "--json")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    out = json.loads(res.stdout)
    assert list(out) == ["stiffness_index", "condition_index"]
    J = closure_jacobian([float(v) for v in point.split(",")])
    lam = np.linalg.eigvalsh(J @ J.T)  # eigenvalues of K^-1
    assert out["stiffness_index"] == pytest.approx(lam[-1], rel=1e-12)
    assert out["condition_index"] == pytest.approx(lam[0] / lam[-1], rel=1e-9)


def test_stiffness_k_and_text_output():
    a = json.loads(run("stiffness", *GEOM, "--point", "5,5,70", "--json").stdout)
    b = json.loads(run("stiffness", *GEOM, "--point", "5,5,70", "--k", "4", "--json").stdout)
    assert b["stiffness_index"] == pytest.approx(a["stiffness_index"] / 4, rel=1e-12)
    assert b["condition_index"] == pytest.approx(a["condition_index"], rel=1e-12)
    text = run("stiffness", *GEOM, "--point", "5,5,70")
    assert text.returncode == 0
    lines = text.stdout.strip().splitlines()
    assert lines[0].startswith("stiffness index kappa_s = ")
    assert float(lines[0].split("=")[1]) == pytest.approx(a["stiffness_index"], rel=1e-9)
    assert float(lines[1].split("=")[1]) == pytest.approx(a["condition_index"], rel=1e-9)


@pytest.mark.parametrize("point, eps_deg", [("0,0,67", 0.0625), ("-5,3,67", 0.1309), ("15,-20,75", 0.5)])
def test_error_json(point, eps_deg):
    res = run("error", *GEOM, "--point", point, "--eps-deg", str(eps_deg), "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert list(out) == ["dx", "dy", "dz", "overall"]
    ref = corner_errors([float(v) for v in point.split(",")], math.radians(eps_deg))
    for key in out:
        assert out[key] == pytest.approx(ref[key], rel=1e-9), key


def test_error_text_output_matches_json():
    args = ("error", *GEOM, "--point", "-5,3,67", "--eps-deg", "0.1")
    js = json.loads(run(*args, "--json").stdout)
    text = run(*args).stdout.strip().splitlines()
    assert [ln.split(" = ")[0] for ln in text] == ["dx", "dy", "dz", "overall"]
    for ln in text:
        key, val = ln.split(" = ")
        assert float(val) == pytest.approx(js[key], rel=1e-9)


@pytest.mark.parametrize("args, needle", [
    (["stiffness", *GEOM, "--point", "0,0,500"], "outside the workspace"),
    (["stiffness", *GEOM, "--point", "0,0"], "three comma-separated numbers"),
    (["stiffness", *GEOM, "--point", "0,nan,67"], "finite"),
    (["stiffness", *GEOM, "--point", "0,0,67", "--k", "0"], "k=0"),
    (["stiffness", "--a", "30", "--b", "7", "--R", "20", "--r", "10", "--point", "0,0,67"],
     "cannot assemble"),
    (["stiffness", "--a", "-30", "--b", "70", "--R", "20", "--r", "10", "--point", "0,0,67"],
     "a=-30"),
    (["stiffness", "--b", "70", "--R", "20", "--r", "10", "--point", "0,0,67"], "--a"),
    (["error", *GEOM, "--point", "0,0,67"], "--eps-deg"),
    (["error", *GEOM, "--point", "0,0,67", "--eps-deg", "-1"], "-1"),
    (["error", *GEOM, "--point", "0,0,67", "--eps-deg", "0"], "positive"),
    (["error", *GEOM, "--point", "0,0,67", "--eps-deg", "100"], "90 degrees, got 100"),
    (["error", *GEOM, "--point", "0,0,67", "--eps-deg", "abc"], "'abc'"),
    (["error", *GEOM, "--point", "200,0,60", "--eps-deg", "0.1"], "outside the workspace"),
    (["error", *GEOM, "--point", "-64,-4,67", "--eps-deg", "3"], "cannot assemble"),
])
def test_bad_input_exits_2_with_one_line(args, needle):
    res = run(*args, "--json")
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("deltalib: error: ")
    assert needle in lines[0]
    assert "Traceback" not in res.stderr


def test_negative_coordinates_are_values_not_options():
    res = run("error", *GEOM, "--point", "-5,-3,67", "--eps-deg", "0.1", "--json")
    assert res.returncode == 0, res.stderr
    ref = corner_errors([-5, -3, 67], math.radians(0.1))
    assert json.loads(res.stdout)["overall"] == pytest.approx(ref["overall"], rel=1e-9)
