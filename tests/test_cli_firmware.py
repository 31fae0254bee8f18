"""The command line with firmware configurations, presets and machine frames: deltalib
import / export / presets, --preset, --eps-steps, and the machine's frame in ik, fk,
workspace, error, level2, stiffness and tolerance.  Hostile configurations and robot
files: one line naming the file, the section and the key, status 2, nothing on stdout.

The commands run in-process (:func:`deltalib.cli.main`); ``test_hostile_cli.py`` runs
them as fresh interpreters too.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from deltalib import cli
from deltalib.firmware import klipper
from deltalib.robotfile import load_machine, machine_toml

from test_firmware import EXAMPLE, EXAMPLE_CFG, klipper_fk, klipper_ik


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out), err


@pytest.fixture
def example(tmp_path):
    path = tmp_path / "printer.cfg"
    path.write_text(EXAMPLE)
    return path


def test_import_writes_a_robot_file_that_reads_back_to_the_machine(capsys, example, tmp_path):
    out = tmp_path / "robot.toml"
    rc, text, err = run(capsys, "import", "--format", "klipper", str(example), "--out", str(out))
    assert rc == 0, err
    assert "klipper frame" in text and "wrote" in text
    m = load_machine(out)
    assert m.same_as(klipper.read(example))
    # without --out the robot file is printed, the notes go to stderr
    rc, text, err = run(capsys, "import", str(example))
    assert rc == 0 and text.startswith("[robot]") and "effector radius" in err
    assert "[firmware]" in text and "base_height = 412.9" in text


def test_import_json_and_effector_radius(capsys, example):
    data, _ = run_json(capsys, "import", str(example), "--effector-radius", "20")
    legs = data["robot"]["legs"]
    assert [leg["r"] for leg in legs] == [20.0] * 3
    assert [leg["R"] - leg["r"] for leg in legs] == pytest.approx([33.9] * 3, abs=1e-12)
    assert data["machine"]["frame"]["name"] == "klipper" and data["format"] == "klipper"


def test_fk_and_ik_speak_klippers_frame(capsys):
    rng = np.random.default_rng(4)
    for _ in range(5):
        s = rng.uniform(-0.4, 0.8, 3)
        data, _ = run_json(capsys, "fk", "--preset", "klipper-example", "--theta-deg",
                           ",".join(repr(float(v)) for v in np.degrees(s)))
        assert np.max(np.abs(np.array(data["point"]) - klipper_fk(EXAMPLE_CFG, s))) <= 1e-9
        P = klipper_fk(EXAMPLE_CFG, s)
        data, _ = run_json(capsys, "ik", "--preset", "klipper-example", "--point", ",".join(repr(float(v)) for v in P))
        assert np.max(np.abs(np.radians(data["theta_deg"]) - klipper_ik(EXAMPLE_CFG, P))) <= 1e-9


def _thesis_twin(tmp_path, machine):
    """The same robot in the thesis frame (a robot file without its frame)."""
    path = tmp_path / "twin.toml"
    path.write_text(machine_toml(machine.replace(robot=machine.robot.replace(frame="thesis"),
                                                 frame=type(machine.frame)())).replace(
        "[firmware]\nbase_height = 412.9\n", "[firmware]\n").replace("position_endstop = 252.0\n", "").replace(
        "minimum_z_position = 0.0\n", ""))
    return path


def test_errors_targets_and_boxes_follow_the_machines_axes(capsys, tmp_path):
    from deltalib.presets import preset

    m = preset("klipper-example").machine()
    fr = m.frame
    twin = _thesis_twin(tmp_path, m)
    Pk = [30.0, -50.0, 120.0]
    Pt = fr.to_thesis(Pk)
    a, _ = run_json(capsys, "error", "--preset", "klipper-example", "--point", "30,-50,120", "--eps-steps", "1")
    b, _ = run_json(capsys, "error", "--robot", str(twin), "--point", ",".join(repr(float(v)) for v in Pt),
                    "--eps-deg", repr(m.step_deg))
    # Klipper's x is the thesis's y: dx and dy swap, dz and the overall error stay
    assert (a["dx"], a["dy"], a["dz"], a["overall"]) == (b["dy"], b["dx"], b["dz"], b["overall"])
    # one step of error, K steps: the model is linear for small eps
    c, _ = run_json(capsys, "error", "--preset", "klipper-example", "--point", "30,-50,120", "--eps-steps", "2")
    assert c["overall"] == pytest.approx(2 * a["overall"], rel=2e-3)
    # a box and targets along Klipper's axes are the thesis's swapped
    box, acc = "120,60,40", "0.5,0.3,0.4"
    home = fr.from_thesis(m.robot.home)
    centre = f"{float(home[0])!r},{float(home[1])!r},{float(home[2]) - 10!r}"
    lk, _ = run_json(capsys, "level2", "--preset", "klipper-example", "--box", box, "--accuracy", acc,
                     "--center", centre, "--grid", "7,5,4", "--eps-steps", "1")
    ct = fr.to_thesis([home[0], home[1], home[2] - 10])
    lt, _ = run_json(capsys, "level2", "--robot", str(twin), "--box", "60,120,40", "--accuracy", "0.3,0.5,0.4",
                     "--center", ",".join(repr(float(v)) for v in ct), "--grid", "5,7,4")
    assert lk["eps_d_deg"] == lt["eps_d_deg"]
    assert lk["roots_deg"] == [lt["roots_deg"][1], lt["roots_deg"][0], lt["roots_deg"][2]]
    assert {"x": "y", "y": "x", "z": "z"}[lt["axis"]] == lk["axis"]
    assert lk["eps_d_steps"] == pytest.approx(lk["eps_d_deg"] / m.step_deg, rel=1e-15)
    assert lk["meets_targets"] is (m.step_deg <= lk["eps_d_deg"])
    wk, _ = run_json(capsys, "workspace", "--preset", "klipper-example", "--box", "700,40,40")
    wt, _ = run_json(capsys, "workspace", "--robot", str(twin), "--box", "40,700,40")
    assert wk["box_inside"] == wt["box_inside"] is False
    assert np.allclose(fr.to_thesis(wk["outside_point"]), wt["outside_point"], atol=1e-9)


def test_stiffness_is_the_same_in_every_frame(capsys, tmp_path):
    from deltalib.presets import preset

    m = preset("klipper-example").machine()
    twin = _thesis_twin(tmp_path, m)
    a, _ = run_json(capsys, "stiffness", "--preset", "klipper-example", "--point", "20,10,100")
    b, _ = run_json(capsys, "stiffness", "--robot", str(twin), "--point",
                    ",".join(repr(float(v)) for v in m.frame.to_thesis([20, 10, 100])))
    assert a == b


def test_export_reports_what_klipper_cannot_express_on_stderr(capsys, tmp_path, example):
    m = klipper.read(example)
    built = m.replace(robot=m.robot.replace(h=np.array([0.0, 0.4, 0.0])))
    path = tmp_path / "built.toml"
    path.write_text(machine_toml(built))
    rc, out, err = run(capsys, "export", "--robot", str(path), "--format", "klipper")
    assert rc == 0
    assert out.startswith("# Klipper rotary_delta") and "[stepper_c]" in out
    assert "per-leg base heights" in err and "misses by up to" in err
    data, _ = run_json(capsys, "export", "--robot", str(path), "--format", "klipper")
    assert data["exact"] is False and data["error_max_mm"] > 0 and data["points"] > 100
    # the exact case: nothing on stderr
    rc, out, err = run(capsys, "export", "--preset", "klipper-example", "--format", "klipper")
    assert rc == 0 and err == ""
    assert klipper.parse(out).same_as(klipper.read(example))


def test_presets_list_and_robot_preset_json(capsys):
    data, _ = run_json(capsys, "presets")
    keys = [p["key"] for p in data["presets"]]
    for k in ("gstar", "klipper-example", "firepick-delta", "deltax-s", "deltax-v2", "trossen-tutorial",
              "abb-irb360"):
        assert k in keys
    rc, text, _ = run(capsys, "presets")
    assert rc == 0 and "abb-irb360" in text and "[ghazi2018]" in text


def test_eps_steps_needs_a_step_angle(capsys):
    rc, out, err = run(capsys, "error", "--preset", "gstar", "--point", "0,0,70", "--eps-steps", "1")
    assert rc == 2 and out == "" and "step angle" in err and len(err.splitlines()) == 1
    rc, out, err = run(capsys, "error", "--preset", "klipper-example", "--point", "0,0,120", "--eps-steps", "1",
                       "--eps-deg", "0.1")
    assert rc == 2 and "give one" in err


def test_a_drawings_outputs_are_unchanged(capsys):
    """The thesis frame is the identity: the drawing and its preset give the same answers."""
    G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
    for argv in (["ik", "--point", "3,-4,70"], ["fk", "--theta-deg", "5,-3,10"],
                 ["error", "--point", "3,-4,70", "--eps-deg", "0.13"], ["stiffness", "--point", "3,-4,70"]):
        a, _ = run_json(capsys, *argv, *G)
        b, _ = run_json(capsys, *argv, "--preset", "gstar")
        assert a == b


# ---------------------------------------------------------------------- hostile input
HOSTILE = [
    ("not rotary delta", EXAMPLE.replace("kinematics: rotary_delta", "kinematics: delta"),
     ["printer.cfg", "[printer]", "kinematics", "'delta'", "not rotary_delta"]),
    ("no printer section", EXAMPLE.replace("[printer]", "[printer_x]"), ["printer.cfg", "[printer]"]),
    ("missing shoulder_radius", EXAMPLE.replace("shoulder_radius: 33.900\n", ""),
     ["printer.cfg", "[printer]", "shoulder_radius"]),
    ("missing lower arm", EXAMPLE.replace("lower_arm_length: 320.000\n", ""),
     ["printer.cfg", "[stepper_a]", "lower_arm_length"]),
    ("missing step", EXAMPLE.replace("[stepper_c]\nstep_pin: ar46\nstep_distance: 0.001963495\n",
                                     "[stepper_c]\nstep_pin: ar46\n"),
     ["printer.cfg", "[stepper_c]", "gear_ratio"]),
    ("negative length", EXAMPLE.replace("upper_arm_length: 170.000", "upper_arm_length: -170"),
     ["printer.cfg", "[stepper_a]", "upper_arm_length", "'-170'", "positive"]),
    ("zero shoulder radius", EXAMPLE.replace("shoulder_radius: 33.900", "shoulder_radius: 0"),
     ["printer.cfg", "[printer]", "shoulder_radius", "'0'", "positive"]),
    ("not a number", EXAMPLE.replace("shoulder_height: 412.900", "shoulder_height: tall"),
     ["printer.cfg", "[printer]", "shoulder_height", "'tall'", "not a number"]),
    ("nan", EXAMPLE.replace("shoulder_height: 412.900", "shoulder_height: nan"),
     ["printer.cfg", "[printer]", "shoulder_height", "'nan'", "not finite"]),
    ("section twice", EXAMPLE + "\n[stepper_b]\nangle: 151\n", ["printer.cfg", "[stepper_b]", "twice"]),
    ("key twice", EXAMPLE.replace("shoulder_height: 412.900", "shoulder_height: 412.900\nshoulder_height: 400"),
     ["printer.cfg", "[printer]", "shoulder_height", "twice"]),
    ("rotation distance", EXAMPLE.replace("[stepper_b]\n", "[stepper_b]\nrotation_distance: 40\n"),
     ["printer.cfg", "[stepper_b]", "rotation_distance"]),
    ("bad gear ratio", EXAMPLE.replace("[stepper_b]\nstep_pin: ar60\ndir_pin: ar61\nstep_distance: 0.001963495\n",
                                       "[stepper_b]\ngear_ratio: 80/16\nmicrosteps: 16\n"),
     ["printer.cfg", "[stepper_b]", "gear_ratio"]),
    ("microsteps not integer", EXAMPLE.replace("[stepper_b]\nstep_pin: ar60\ndir_pin: ar61\nstep_distance: 0.001963495\n",
                                               "[stepper_b]\ngear_ratio: 80:16\nmicrosteps: 16.5\n"),
     ["printer.cfg", "[stepper_b]", "microsteps", "integer"]),
    ("endstop out of reach", EXAMPLE.replace("position_endstop: 252", "position_endstop: -500"),
     ["printer.cfg", "[stepper_a]", "position_endstop", "-500"]),
    ("minimum z above endstops", EXAMPLE.replace("max_z_velocity: 50", "minimum_z_position: 300"),
     ["printer.cfg", "[printer]", "minimum_z_position", "300"]),
    ("option before a section", "shoulder_radius: 3\n" + EXAMPLE, ["printer.cfg", "line 1", "section"]),
    ("binary", b"\x00\x01\x02[printer]\x00", ["printer.cfg", "not text", "line 1"]),
    ("latin-1", "[printer]\n# M\xfcller\n".encode("latin-1"), ["printer.cfg", "UTF-8"]),
    ("include only", "[include kinematics.cfg]\n[printer]\nkinematics: rotary_delta\n",
     ["printer.cfg", "[printer]", "shoulder_radius", "include"]),
]


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_configurations_are_one_line_and_status_2(case, capsys, tmp_path):
    name, content, words = case
    path = tmp_path / "printer.cfg"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    rc, out, err = run(capsys, "import", "--format", "klipper", str(path))
    assert rc == 2 and out == "", (rc, out)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("deltalib: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])


SMOOTHIE_HOSTILE = [
    ("not rotary", "arm_solution linear_delta\n", ["config", "arm_solution", "not rotary_delta"]),
    ("no arm solution", "delta_e 100\n", ["config", "arm_solution"]),
    ("negative rod", "arm_solution rotary_delta\ndelta_re -3\n", ["config", "delta_re", "line 2", "'-3'", "positive"]),
    ("key twice", "arm_solution rotary_delta\ndelta_rf 90\ndelta_rf 91\n", ["delta_rf", "twice"]),
    ("both tool offsets", "arm_solution rotary_delta\ntool_offset 3\ndelta_tool_offset 3\n", ["tool_offset"]),
    ("one steps key", "arm_solution rotary_delta\nalpha_steps_per_mm 10\n", ["beta_steps_per_mm"]),
    ("bad mirror", "arm_solution rotary_delta\ndelta_mirror_xy maybe\n", ["delta_mirror_xy", "'maybe'"]),
]


@pytest.mark.parametrize("case", SMOOTHIE_HOSTILE, ids=[c[0] for c in SMOOTHIE_HOSTILE])
def test_hostile_smoothieware_configurations(case, capsys, tmp_path):
    name, content, words = case
    path = tmp_path / "config"
    path.write_text(content)
    rc, out, err = run(capsys, "import", "--format", "smoothieware", str(path))
    assert rc == 2 and out == "" and len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)


ROBOT_FILE = '[robot]\nunit = "mm"\nframe = "klipper"\na = 170\nb = 320\nR = 67.8\nr = 33.9\n'
FIRMWARE_HOSTILE = [
    ("missing base height", ROBOT_FILE, ["robot.toml", "[firmware]", "base_height"]),
    ("unknown key", ROBOT_FILE + "[firmware]\nbase_height = 400\nsteps = 3\n", ["[firmware]", "steps"]),
    ("key of another frame", ROBOT_FILE + "[firmware]\nbase_height = 400\nmirror_xy = true\n",
     ["[firmware]", "mirror_xy", "smoothieware"]),
    ("negative step", ROBOT_FILE + "[firmware]\nbase_height = 400\nstep_deg = -0.1\n",
     ["[firmware]", "step_deg", "positive"]),
    ("huge step", ROBOT_FILE + "[firmware]\nbase_height = 400\nstep_deg = 120\n", ["[firmware]", "step_deg", "90"]),
    ("two steps", ROBOT_FILE + "[firmware]\nbase_height = 400\nstep_deg = [0.1, 0.2]\n",
     ["[firmware]", "step_deg", "three"]),
    ("text height", ROBOT_FILE + '[firmware]\nbase_height = "high"\n', ["[firmware]", "base_height"]),
    ("nan endstop", ROBOT_FILE + "[firmware]\nbase_height = 400\nposition_endstop = nan\n",
     ["[firmware]", "position_endstop", "finite"]),
    ("firmware not a table", ROBOT_FILE.replace("[robot]", "firmware = 3\n[robot]"), ["firmware"]),
    ("thesis with height", ROBOT_FILE.replace('frame = "klipper"\n', "") + "[firmware]\nbase_height = 400\n",
     ["[firmware]", "base_height", "thesis"]),
]


@pytest.mark.parametrize("case", FIRMWARE_HOSTILE, ids=[c[0] for c in FIRMWARE_HOSTILE])
def test_hostile_firmware_tables_in_robot_files(case, capsys, tmp_path):
    name, content, words = case
    path = tmp_path / "robot.toml"
    path.write_text(content)
    rc, out, err = run(capsys, "robot", "--robot", str(path))
    assert rc == 2 and out == "" and len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)


def test_preset_and_robot_conflict_and_unknown_preset(capsys, example):
    rc, _, err = run(capsys, "robot", "--preset", "nope")
    assert rc == 2 and "unknown preset 'nope'" in err and "gstar" in err
    rc, _, err = run(capsys, "robot", "--preset", "gstar", "--a", "3")
    assert rc == 2 and "--preset NAME replaces" in err
    rc, _, err = run(capsys, "robot", "--preset", "gstar", "--robot", str(example))
    assert rc == 2 and "give one" in err


def test_machine_files_round_trip(tmp_path):
    from deltalib.presets import PRESETS

    for p in PRESETS.values():
        m = p.machine()
        path = tmp_path / f"{p.key}.toml"
        path.write_text(machine_toml(m))
        back = load_machine(path)
        assert back.same_as(m), p.key
        assert math.isclose(back.frame.height, m.frame.height)


def test_every_command_speaks_the_frame_of_a_klipper_robot(capsys, tmp_path):
    """ik, fk, workspace, stiffness (with --link), error, level2 and tolerance, given a Klipper
    robot whose steppers differ (a built robot: arms, rods and angles per stepper), each
    against the thesis-frame model of the same robot, its inputs and outputs converted here
    by deltalib.frames (not by the command line's own conversions)."""
    from deltalib import tolerance as tl
    from deltalib.accuracy import geometric_error
    from deltalib.kinematics import fk, ik
    from deltalib.level2 import level2
    from deltalib.links import Links, compare_stiffness, parse_section
    from deltalib.stiffness import stiffness_indices
    from deltalib.workspace import box_check

    from test_firmware import _config_text, _random_cfg

    cfg = _random_cfg(np.random.default_rng(23))
    printer = tmp_path / "printer.cfg"
    printer.write_text(_config_text(cfg))
    path = tmp_path / "robot.toml"
    rc, _, err = run(capsys, "import", "--format", "klipper", str(printer), "--out", str(path))
    assert rc == 0, err
    m = load_machine(path)
    rob, fr = m.robot, m.frame
    assert fr.name == "klipper" and not rob.is_nominal
    R = ["--robot", str(path)]

    def csv(v):
        return ",".join(repr(float(x)) for x in v)

    P = np.array([25.0, -40.0, 130.0])                  # Klipper's frame, mm above the bed
    Pt = fr.to_thesis(P)
    home = fr.from_thesis(rob.home)

    # ik: Klipper's arm angles, in its stepper order and sign
    got, _ = run_json(capsys, "ik", *R, "--point", csv(P))
    want = fr.angles_from_thesis(np.degrees(ik(rob, Pt)))
    assert np.max(np.abs(np.array(got["theta_deg"]) - want)) <= 1e-9
    assert np.max(np.abs(np.radians(got["theta_deg"]) - klipper_ik(cfg, P))) <= 1e-9

    # fk: the point above the bed for Klipper's arm angles
    s_deg = [12.0, -7.5, 21.0]
    got, _ = run_json(capsys, "fk", *R, "--theta-deg", csv(s_deg))
    want = fr.from_thesis(fk(rob, np.radians(fr.angles_to_thesis(s_deg))))
    assert np.max(np.abs(np.array(got["point"]) - want)) <= 1e-9
    assert np.max(np.abs(np.array(got["point"]) - klipper_fk(cfg, np.radians(s_deg)))) <= 1e-9

    # workspace: a box along Klipper's axes, long in its x, about a centre of its frame
    centre = [home[0] + 5.0, home[1] - 3.0, home[2] - 40.0]
    for box in ([60.0, 40.0, 30.0], [900.0, 40.0, 30.0]):
        got, _ = run_json(capsys, "workspace", *R, "--box", csv(box), "--center", csv(centre))
        res = box_check(rob, fr.axes_to_thesis(box), fr.to_thesis(centre))
        assert (got["corners_inside"], got["box_inside"]) == (res.corners_inside, res.box_inside)
        if res.outside_point is None:
            assert got["outside_point"] is None
        else:
            assert np.max(np.abs(np.array(got["outside_point"]) - fr.from_thesis(res.outside_point))) <= 1e-9
            assert abs(got["outside_point"][0] - centre[0]) > 30.0   # outside along Klipper's long x
    assert got["box_inside"] is False

    # stiffness, with the arms' compliance: the indices do not depend on the frame, the
    # matrices K (N/mm) are the thesis's turned into Klipper's axes, T K T^T
    link = "tube:0.02,0.016,7e10,2.6e10"
    got, _ = run_json(capsys, "stiffness", *R, "--point", csv(P), "--k", "40", "--link", link)
    kappa, eta = stiffness_indices(rob, Pt, k=40.0)
    assert got["stiffness_index"] == pytest.approx(float(kappa), rel=1e-12)
    assert got["condition_index"] == pytest.approx(float(eta), rel=1e-12)
    ls = compare_stiffness(rob, Pt, Links(parse_section(link, what="--link"), None, None), k=40.0, unit="mm")
    T = fr.vector_from_thesis(np.eye(3)).T               # columns: the thesis axes in Klipper's
    for key, K in (("K_without_links_N_per_mm", ls.without), ("K_with_links_N_per_mm", ls.with_links)):
        Km = np.array(got[key])
        assert np.max(np.abs(Km - T @ np.asarray(K) @ T.T)) <= 1e-9 * np.max(np.abs(K))
        # a displacement along Klipper's x is resisted by Klipper's K: F = K d in its frame
        d = np.array([0.01, 0.0, 0.0])
        assert np.allclose(fr.vector_to_thesis(Km @ d), np.asarray(K) @ fr.vector_to_thesis(d), rtol=1e-12)
    assert got["stiffness_with_links_N_per_mm"] == pytest.approx(float(ls.min_with), rel=1e-12)

    # error at two of the machine's steps: dx, dy, dz along Klipper's axes
    got, _ = run_json(capsys, "error", *R, "--point", csv(P), "--eps-steps", "2")
    e = geometric_error(rob, Pt, math.radians(2 * m.step_deg))
    want = fr.axes_from_thesis([float(e.dx), float(e.dy), float(e.dz)])
    assert [got["dx"], got["dy"], got["dz"]] == pytest.approx(want, rel=1e-12)
    assert got["overall"] == pytest.approx(float(e.overall), rel=1e-12)
    assert got["dx"] != pytest.approx(float(e.dx), rel=1e-3)   # the swap is seen

    # level2: box, targets and grid along Klipper's axes
    box, acc, grid = [60.0, 40.0, 30.0], [0.5, 0.3, 0.4], [5, 4, 3]
    got, _ = run_json(capsys, "level2", *R, "--box", csv(box), "--accuracy", csv(acc), "--center", csv(centre),
                      "--grid", ",".join(map(str, grid)), "--eps-steps", "1")
    res = level2(rob, fr.axes_to_thesis(acc), box=fr.axes_to_thesis(box), center=fr.to_thesis(centre),
                 grid=fr.axes_to_thesis(grid))
    assert got["eps_d_deg"] == pytest.approx(res.eps_d_deg, rel=1e-12)
    assert got["roots_deg"] == fr.axes_from_thesis(res.as_dict()["roots_deg"])
    assert got["axis"] == fr.axis_name(res.as_dict()["axis"])
    assert got["eps_d_steps"] == pytest.approx(res.eps_d_deg / m.step_deg, rel=1e-12)

    # tolerance at the point, with targets along Klipper's axes
    got, _ = run_json(capsys, "tolerance", *R, "--point", csv(P), "--tol-length", "0.05", "--eps-deg", "0.01",
                      "--samples", "200", "--accuracy", csv(acc))
    tol = tl.tolerance_vector(0.05, 0.0, math.radians(0.01))
    est = tl.workspace_estimates(rob, tol, point=Pt, samples=200, seed=0)
    for key in ("linear", "worst_case"):
        d = est[key].as_dict()
        assert [got[key]["dx"], got[key]["dy"], got[key]["dz"]] == pytest.approx(
            fr.axes_from_thesis([d["dx"], d["dy"], d["dz"]]), rel=1e-9)
    mc = est["monte_carlo"].estimate.as_dict()
    assert [got["monte_carlo"]["dx"], got["monte_carlo"]["dy"]] == pytest.approx([mc["dy"], mc["dx"]], rel=1e-12)
    allow = tl.allowable_length(rob, fr.axes_to_thesis(acc), points=Pt, eps_rad=math.radians(0.01))
    assert got["allowable"]["tol_length"] == pytest.approx(allow.tol_length, rel=1e-9)
    assert got["allowable"]["axis"] == fr.axis_name(allow.axis)
    # a refusal names Klipper's axis and target, not the thesis's
    rc, out, err = run(capsys, "tolerance", *R, "--point", csv(P), "--tol-length", "0.05", "--eps-deg", "0.1",
                       "--accuracy", "0.5,0.02,0.4")
    assert rc == 2 and out == "" and len(err.splitlines()) == 1, err
    assert "the y target 0.02" in err, err
