"""``deltalib stiffness --link``: the stiffness with and without the links in N/mm, as the
library computes it, the existing output unchanged, and bad input as one line."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from helpers import run_cli_batch

from deltalib import Geometry, cli
from deltalib.links import Links, compare_stiffness, tube
from deltalib.stiffness import stiffness_indices

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
ARM, RODS = "tube:0.04,0.034,68.9e9,26e9", "tube:0.012,0.010,68.9e9"


def run_json(*args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["stiffness", *args, "--json"]) == 0
    return json.loads(out.getvalue())


def test_the_links_report_is_the_librarys_and_the_indices_stay():
    P = [3.0, -4.0, 75.0]
    out = run_json(*G, "--point", "3,-4,75", "--k", "2e4", "--unit", "cm", "--link", ARM, "--rods", RODS,
                   "--rod-spacing", "0.08")
    ref = compare_stiffness(G_STAR, P, Links(tube(0.04, 0.034, 68.9e9, 26e9), tube(0.012, 0.010, 68.9e9), 0.08),
                            k=2e4, unit="cm")
    assert out["stiffness_without_links_N_per_mm"] == pytest.approx(float(ref.min_without), rel=1e-12)
    assert out["stiffness_with_links_N_per_mm"] == pytest.approx(float(ref.min_with), rel=1e-12)
    assert np.allclose(out["K_with_links_N_per_mm"], ref.with_links, rtol=1e-12)
    assert 0 < out["links_share"] < 1 and out["rod_spacing_m"] == 0.08
    kappa, eta = stiffness_indices(G_STAR, P, k=2e4)
    assert out["stiffness_index"] == pytest.approx(float(kappa), rel=1e-15)
    # without --link the output is what it was: the two indices, k = 1 by default
    plain = run_json(*G, "--point", "3,-4,75")
    kappa1, eta1 = stiffness_indices(G_STAR, P)
    assert plain == {"stiffness_index": float(kappa1), "condition_index": float(eta1)}


def test_a_robot_file_in_mm_gives_the_same_n_per_mm(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text('[robot]\nunit = "mm"\na = 399.863\nb = 799.235\nR = 100.166\nr = 99.834\n')
    mm = run_json("--robot", str(f), "--point", "30,-40,750", "--k", "2e4", "--link", ARM)
    cm = run_json(*G, "--point", "3,-4,75", "--k", "2e4", "--unit", "cm", "--link", ARM)
    assert mm["stiffness_with_links_N_per_mm"] == pytest.approx(cm["stiffness_with_links_N_per_mm"], rel=1e-9)


BAD_LINKS = [
    (["--link", ARM, "--unit", "cm"], "--link needs the actuators' stiffness --k"),
    (["--link", ARM, "--k", "2e4"], "--link needs the length unit"),
    (["--link", "tube:0.04,0.05,68.9e9,26e9", "--k", "2e4", "--unit", "cm"], "ID = 0.05 must be smaller than OD = 0.04"),
    (["--link", "tube:0.04,0.034,68.9e9", "--k", "2e4", "--unit", "cm"], "expected tube:OD,ID,E,G"),
    (["--link", ARM, "--rods", "tube:0.01", "--k", "2e4", "--unit", "cm"], "expected tube:OD,ID,E[,G]"),
    (["--rods", RODS], "--rods goes with --link"),
    (["--link", ARM, "--k", "-5", "--unit", "cm"], "must be positive"),
    (["--link", ARM, "--k", "2e4", "--unit", "cm", "--rod-spacing", "0"], "--rod-spacing must be positive"),
]


@pytest.fixture(scope="module")
def bad_links():
    """The refused command lines of BAD_LINKS, run by one interpreter (run_cli_batch)."""
    return run_cli_batch({str(k): ["stiffness", *G, "--point", "0,0,70", *args]
                          for k, (args, _) in enumerate(BAD_LINKS)})


@pytest.mark.parametrize("k", range(len(BAD_LINKS)), ids=[w for _, w in BAD_LINKS])
def test_bad_link_input_is_one_line_and_status_2(bad_links, k):
    words = BAD_LINKS[k][1]
    p = bad_links[str(k)]
    assert p.returncode == 2 and p.stdout == "" and "Traceback" not in p.stderr
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and words in lines[0], p.stderr


def test_a_klipper_robots_matrices_are_along_its_own_axes():
    """--preset needs no --unit, and the stiffness matrices of a robot in Klipper's frame
    are along Klipper's axes: X = -y, Y = x, Z = -z (deltalib.frames' notes) for a
    displacement, so K_klipper[i, j] = sum R[a, i] R[b, j] K_thesis[a, b] with R below."""
    from deltalib.presets import preset

    robot = preset("klipper-example").machine().robot
    at = np.array([20.0, 10.0, 100.0])
    out = run_json("--preset", "klipper-example", "--point", "20,10,100", "--k", "2e4", "--link", ARM)
    P = np.array([-at[1], at[0], 412.9 - at[2]])
    ref = compare_stiffness(robot, P, Links(tube(0.04, 0.034, 68.9e9, 26e9)), k=2e4, unit="mm")
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # thesis = R klipper
    for key, K in (("K_without_links_N_per_mm", ref.without), ("K_with_links_N_per_mm", ref.with_links)):
        assert np.allclose(out[key], R.T @ np.asarray(K) @ R, rtol=1e-12, atol=1e-12 * np.abs(K).max())
    assert not np.allclose(out["K_with_links_N_per_mm"], ref.with_links)   # the frames differ here
    assert out["stiffness_with_links_N_per_mm"] == pytest.approx(float(ref.min_with), rel=1e-12)
