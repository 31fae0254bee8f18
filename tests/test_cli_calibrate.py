"""``deltalib calibrate`` as a user runs it (subprocess): a calibration end to end (the
robot file it writes is read by the other commands), a plan whose CSV reads back, and
two hostile-input tables, the measurement file's and the command line's: each case ends
with status 2, one line on stderr naming the problem (for the file: its name, the row
and the column), nothing on stdout, no traceback and nothing written."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import run_cli, run_cli_batch

from deltalib import Geometry
from deltalib import calibration as cal
from deltalib import robot as rb
from deltalib.robotfile import load_robot, save_robot

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
NOMINAL = rb.Robot.nominal(G_STAR, unit="cm")
G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
HEADER = "theta1_deg,theta2_deg,theta3_deg,x,y,z\n"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("calibrate")
    true = cal.built_robot(NOMINAL, 0.01, math.radians(0.01), math.radians(0.05), seed=1)
    theta = cal.poses_in_box(NOMINAL, 40, (40, 40, 30), seed=1)
    good = cal.simulate(true, theta, noise=0.001, seed=1)
    f = {"dir": tmp, "true": true}
    f["good"] = tmp / "good.csv"
    cal.write_measurements(f["good"], good.theta, good.values)
    f["nominal"] = tmp / "nominal.toml"
    save_robot(NOMINAL, f["nominal"])
    rows = cal.measurements_csv(good.theta, good.values).splitlines()
    f["rows"] = rows

    def csv(name, text, mode="w"):
        path = tmp / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
        f[name] = path

    body = "\n".join(rows[1:]) + "\n"
    csv("missing_col.csv", "theta1_deg,theta2_deg,theta3_deg,x,y\n1,2,3,4,5\n")
    csv("unknown_col.csv", "theta1_deg,theta2_deg,theta3_deg,x,y,z,w\n1,2,3,4,5,6,7\n")
    csv("dup_col.csv", "theta1_deg,theta2_deg,theta3_deg,x,y,z,z\n1,2,3,4,5,6,7\n")
    csv("text.csv", HEADER + rows[1] + "\n" + "1.5,abc,3,,,70\n" + body)
    csv("nan.csv", HEADER + rows[1] + "\n" + "1.5,2,3,nan,,70\n")
    csv("inf.csv", HEADER + "1.5,2,3,,,inf\n")
    csv("neg_inf.csv", HEADER + "1.5,-inf,3,,,70\n")
    csv("nothing.csv", HEADER + rows[1] + "\n" + "1.5,2,3,,,\n")
    csv("no_angle.csv", HEADER + "1.5,,3,0,0,70\n")
    csv("dup_row.csv", HEADER + rows[1] + "\n" + rows[2] + "\n" + rows[1] + "\n")
    csv("cells.csv", HEADER + rows[1] + "\n" + "1,2,3,4\n")
    csv("big_angle.csv", HEADER + "1,2,300,,,70\n")
    csv("latin1.csv", (HEADER + "1,2,3,,,70 # M\xfcller\n").encode("latin-1"))
    csv("binary.csv", b"\x00\x01\x02\xff\xfe")
    csv("empty.csv", "")
    csv("blank.csv", "\n\n  \n")
    csv("header_only.csv", HEADER)
    csv("underscore.csv", HEADER + "1_0,2,3,,,70\n")
    radians = cal.measurements_csv(np.radians(good.theta), good.values).splitlines()
    csv("radians.csv", HEADER + "\n".join(r for r in radians[1:]) + "\n")
    few = cal.measurements_csv(good.theta[:6], good.values[:6])
    csv("few.csv", few)
    alike = cal.simulate(true, np.radians([[5.0, 5.0, 5.0]]) + 1e-6 * np.arange(60).reshape(20, 3))
    csv("alike.csv", cal.measurements_csv(alike.theta, alike.values))
    # a robot whose legs cannot close at some commanded angles (G*'s always close)
    short = rb.Robot.nominal(Geometry(a=30, b=36, R=10, r=5))
    f["short"] = tmp / "short.toml"
    save_robot(short, f["short"])
    near = cal.simulate(short, np.radians(np.random.default_rng(3).uniform(-20, 20, (12, 3))))
    srows = cal.measurements_csv(near.theta, near.values).splitlines()
    csv("unreachable.csv", "\n".join(srows[:3] + ["-118,-71,-9,0,0,40"] + srows[3:]) + "\n")
    # positions that no robot near the nominal one explains: z written with the wrong sign
    # (measured upwards), and each row's position taken from another row
    flipped = good.values * [1.0, 1.0, -1.0]
    csv("z_upwards.csv", cal.measurements_csv(good.theta, flipped))
    shuffled = good.values[np.random.default_rng(0).permutation(len(good.values))]
    csv("shuffled.csv", cal.measurements_csv(good.theta, shuffled))
    f["klipper"] = tmp / "klipper.toml"
    save_robot(NOMINAL.replace(frame="klipper"), f["klipper"])
    f["a_dir"] = tmp / "a_dir"
    f["a_dir"].mkdir()
    return f


def _run(*args, **kw):
    return run_cli(*[str(a) for a in args], timeout=300, **kw)


# ------------------------------------------------------------------ end to end
def test_a_calibration_writes_a_robot_file_that_every_command_reads(files):
    out = files["dir"] / "built.toml"
    p = _run("calibrate", "--robot", files["nominal"], "--measurements", files["good"],
             "--out", out, "--json", "--folds", "4")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    for key in ("rank", "n_parameters", "parameters", "rms_before", "rms_after", "max_before",
                "max_after", "condition_number", "observability", "validation", "unidentifiable"):
        assert key in rep, key
    assert rep["rank"] == 24 and rep["n_parameters"] == 33
    assert rep["rms_after"] < 0.1 * rep["rms_before"]
    assert rep["validation"]["folds"] == 4
    robot = load_robot(out)
    # the file holds the report's values; the library's fit of the same file, in this
    # process, lands on the same robot within a thousandth of each parameter's standard
    # error (the least squares stop at 1e-12 of the cost, and two processes may round
    # their BLAS calls differently, which moves a poorly observed parameter by ~1e-8 cm)
    def model_units(key):  # the report's degrees as the robot vector's radians; 0 if absent
        values = [p[key] if p[key] is not None else 0.0 for p in rep["parameters"]]
        return np.array([math.radians(v) if p["name"].endswith("_deg") else v
                         for v, p in zip(values, rep["parameters"])])

    np.testing.assert_allclose(robot.vector(), model_units("value"), rtol=1e-13, atol=0)
    lib = cal.calibrate(NOMINAL, cal.read_measurements(files["good"]), folds=0)
    ident = np.array([p["identified"] for p in rep["parameters"]])
    std = np.where(ident, model_units("std"), 0.0)
    assert ident.sum() == 24 and np.all(std[ident] > 0)
    diff = np.abs(robot.vector() - lib.robot.vector())
    assert np.all(diff[~ident] == 0.0)            # fixed at nominal in both
    assert np.all(diff[ident] <= 1e-3 * std[ident]), np.max(diff[ident] / std[ident])
    # the identified robot predicts the true one's positions to the noise
    theta = cal.poses_in_box(NOMINAL, 30, (40, 40, 30), seed=9)
    assert np.max(np.abs(rb.fk(robot, theta) - rb.fk(files["true"], theta))) < 0.005
    q = _run("fk", "--robot", out, "--theta-deg", "0,0,0", "--json")
    assert q.returncode == 0, q.stderr
    np.testing.assert_allclose(json.loads(q.stdout)["point"], robot.home, atol=1e-9)
    text = _run("calibrate", *G, "--measurements", files["good"], "--folds", "0")
    assert text.returncode == 0 and "rank 24 of 33" in text.stdout
    assert "radially" in text.stdout and "fixed at nominal" in text.stdout
    # a robust loss, and the default 5-fold validation
    r = _run("calibrate", *G, "--measurements", files["good"], "--loss", "soft_l1", "--json")
    assert r.returncode == 0, r.stderr
    robust = json.loads(r.stdout)
    assert robust["loss"] == "soft_l1" and robust["validation"]["folds"] == 5
    assert sum(robust["validation"]["fold_poses"]) == 40
    assert robust["rms_after"] < 0.1 * robust["rms_before"]


def test_a_plan_is_a_measurement_file_to_fill_in(files):
    out = files["dir"] / "plan.csv"
    p = _run("calibrate", *G, "--plan", "12", "--box", "40,40,30", "--candidates", "400",
             "--out", out, "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["n_poses"] == 12 and rep["index"] == "O1" and rep["rank"] == 24
    text = out.read_text()
    lines = text.splitlines()
    assert lines[0] == HEADER.strip() and len(lines) == 13
    assert all(line.endswith(",,,") for line in lines[1:])
    theta = np.radians([[float(v) for v in line.split(",")[:3]] for line in lines[1:]])
    np.testing.assert_allclose(rb.fk(NOMINAL, theta), [q["point"] for q in rep["poses"]], atol=1e-9)
    # filled in with what the instrument measured, it calibrates
    filled = cal.simulate(files["true"], theta, noise=0.001, seed=2)
    full = files["dir"] / "filled.csv"
    cal.write_measurements(full, filled.theta, filled.values)
    q = _run("calibrate", *G, "--measurements", full, "--folds", "0", "--json")
    assert q.returncode == 0, q.stderr and json.loads(q.stdout)["rank"] == 24
    # without --out the CSV goes to stdout
    r = _run("calibrate", *G, "--plan", "12", "--box", "40,40,30", "--candidates", "400")
    assert r.returncode == 0 and r.stdout.splitlines()[0] == HEADER.strip()
    assert r.stdout == text


def test_the_tolerances_as_prior_on_the_command_line(files):
    p = _run("calibrate", *G, "--measurements", files["good"], "--folds", "0", "--json",
             "--tol-length", "0.01", "--tol-angle-deg", "0.01", "--tol-theta0-deg", "0.05",
             "--noise", "0.001")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["prior"] is True and rep["rank"] == 24


def test_a_klipper_robot_is_planned_measured_and_calibrated_in_klippers_frame(files):
    """A Klipper user plans, measures and calibrates in Klipper's frame: the plan's angles
    are Klipper's (steppers a, b, c, positive up; checked by Klipper's kinematics as
    re-derived in test_firmware), the file is filled in with positions in Klipper's frame
    (mm, z up from the bed; turned from the thesis frame by hand here), and the robot
    written back keeps Klipper's frame and predicts the built robot."""
    from test_firmware import EXAMPLE_CFG, klipper_fk

    from deltalib.presets import preset
    from deltalib.robotfile import load_machine, save_machine

    machine = preset("klipper-example").machine()
    kfile = files["dir"] / "klipper_robot.toml"
    save_machine(machine, kfile)
    plan_csv = files["dir"] / "klipper_plan.csv"
    p = _run("calibrate", "--robot", kfile, "--plan", "40", "--box", "200,160,100",
             "--candidates", "800", "--out", plan_csv, "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["rank"] == 24 and rep["frame"]["name"] == "klipper"
    assert rep["frame"]["actuators_of_legs"] == ["c", "a", "b"]
    lines = plan_csv.read_text().splitlines()
    assert lines[0] == HEADER.strip() and len(lines) == 41
    # the preset is the same robot: the same plan on stdout
    pre = _run("calibrate", "--preset", "klipper-example", "--plan", "40", "--box", "200,160,100",
               "--candidates", "800")
    assert pre.returncode == 0 and pre.stdout == plan_csv.read_text(), pre.stderr
    # --center is typed in Klipper's frame: its home, given, is the default's plan
    home = klipper_fk(EXAMPLE_CFG, np.zeros(3))
    cen = _run("calibrate", "--preset", "klipper-example", "--plan", "40", "--box", "200,160,100",
               "--candidates", "800", "--center", ",".join(repr(float(v)) for v in home))
    assert cen.returncode == 0, cen.stderr

    def angles(text):
        return np.array([[float(v) for v in line.split(",")[:3]] for line in text.splitlines()[1:]])

    np.testing.assert_allclose(angles(cen.stdout), angles(pre.stdout), atol=1e-9)
    s = np.radians([[float(v) for v in line.split(",")[:3]] for line in lines[1:]])
    pts = np.array([q["point"] for q in rep["poses"]])
    for si, q in zip(s, pts):   # Klipper's own forward kinematics of Klipper's angles
        np.testing.assert_allclose(klipper_fk(EXAMPLE_CFG, si), q, atol=1e-7)
    home = klipper_fk(EXAMPLE_CFG, np.zeros(3))  # the box's default centre: all arms level
    assert np.all(np.abs(pts - home) <= np.array([100, 80, 50]) + 1e-9)  # the box, Klipper's axes
    # the robot as built (mm, degrees), measured by an instrument in Klipper's frame
    true = cal.built_robot(machine.robot, 0.2, math.radians(0.02), math.radians(0.1), seed=4)
    theta = -s[:, [2, 0, 1]]           # leg 1 = stepper c, 2 = a, 3 = b; Klipper's up = -down
    P = rb.fk(true, theta)
    SH, noise = EXAMPLE_CFG["SH"], 0.005
    klip = np.column_stack([P[:, 1], -P[:, 0], SH - P[:, 2]])
    klip += np.random.default_rng(4).normal(size=klip.shape) * noise
    filled = files["dir"] / "klipper_measured.csv"
    filled.write_text(HEADER + "".join(f"{line[:-3]},{float(x)!r},{float(y)!r},{float(z)!r}\n"
                                       for line, (x, y, z) in zip(lines[1:], klip)))
    built_toml = files["dir"] / "klipper_built.toml"
    q = _run("calibrate", "--robot", kfile, "--measurements", filled, "--out", built_toml,
             "--json", "--folds", "4")
    assert q.returncode == 0, q.stderr
    got = json.loads(q.stdout)
    assert got["rank"] == 24 and got["frame"]["name"] == "klipper"
    assert got["rms_after"] < 1.3 * noise < 0.05 * got["rms_before"]
    assert got["validation"]["rms"] < 2.0 * noise
    built = load_machine(built_toml)
    assert built.frame == machine.frame and built.firmware == machine.firmware
    fresh = cal.poses_in_box(machine.robot, 50, (200, 200, 100), seed=5)
    assert np.max(np.abs(rb.fk(built.robot, fresh) - rb.fk(true, fresh))) < 5 * noise
    # fk of the written robot, typed and printed in Klipper's frame, finds what was measured
    a = _run("fk", "--robot", built_toml, "--theta-deg", ",".join(lines[1].split(",")[:3]),
             "--json")
    assert a.returncode == 0, a.stderr
    assert np.max(np.abs(np.array(json.loads(a.stdout)["point"]) - klip[0])) < 5 * noise
    # the same file read in the thesis frame is no calibration of this robot
    thesis = files["dir"] / "klipper_as_thesis.toml"
    save_robot(machine.robot.replace(frame="thesis"), thesis)
    t = _run("calibrate", "--robot", thesis, "--measurements", filled, "--folds", "0", "--json")
    assert t.returncode == 2 or json.loads(t.stdout)["rms_after"] > 100 * noise


def test_a_z_probe_in_klippers_frame_keeps_its_heights():
    """A file in Klipper's frame with z alone measured reads as thesis z (x, y unmeasured),
    and a file with x alone as thesis y: the mask follows the axes."""
    from deltalib.presets import preset

    frame = preset("klipper-example").machine().frame
    text = HEADER + "10,20,30,,,250.5\n-5,0,5,12.5,,\n"
    data = cal.in_thesis_frame(cal.parse_measurements(text), frame)
    np.testing.assert_array_equal(data.measured, [[False, False, True], [False, True, False]])
    assert data.values[0, 2] == pytest.approx(frame.height - 250.5, abs=1e-12)
    assert data.values[1, 1] == 12.5
    np.testing.assert_allclose(np.degrees(data.theta), [[-30, -10, -20], [-5, 5, 0]])
    back = cal.parse_measurements(cal.measurements_csv(data.theta, data.values, frame=frame))
    np.testing.assert_allclose(back.theta, np.radians([[10, 20, 30], [-5, 0, 5]]), atol=1e-15)
    np.testing.assert_allclose(back.values[back.measured], [250.5, 12.5], atol=1e-12)
    assert data.angles_text(0) == "10, 20, 30"


# ------------------------------------------------------------------ hostile input
def _case(name, args, words):
    return pytest.param(name, args, words, id=name)


FILE_CASES = [
    _case("missing column", "missing_col.csv", ["row 1", "no column z"]),
    _case("unknown column", "unknown_col.csv", ["row 1", "unknown column 'w'"]),
    _case("duplicated column", "dup_col.csv", ["row 1", "column 'z' appears 2 times"]),
    _case("text in a number", "text.csv", ["row 3", "column theta2_deg", "'abc' is not a number"]),
    _case("NaN", "nan.csv", ["row 3", "column x", "NaN"]),
    _case("infinite value", "inf.csv", ["row 2", "column z", "infinite"]),
    _case("minus infinity in an angle", "neg_inf.csv", ["row 2", "column theta2_deg", "infinite"]),
    _case("row measuring nothing", "nothing.csv", ["row 3", "columns x, y, z", "all empty"]),
    _case("angle left empty", "no_angle.csv", ["row 2", "column theta2_deg", "required"]),
    _case("duplicated row", "dup_row.csv", ["row 4", "repeats row 2"]),
    _case("too few cells", "cells.csv", ["row 3", "4 cells, expected 6"]),
    _case("angle out of range", "big_angle.csv", ["row 2", "column theta3_deg", "outside -180..180"]),
    _case("not UTF-8", "latin1.csv", ["not UTF-8", "row 2"]),
    _case("binary file", "binary.csv", ["not UTF-8"]),
    _case("empty file", "empty.csv", ["is empty"]),
    _case("blank lines only", "blank.csv", ["is empty"]),
    _case("header only", "header_only.csv", ["no measurement rows"]),
    _case("digit separator", "underscore.csv", ["row 2", "column theta1_deg", "'1_0' is not a number"]),
    _case("angles in radians", "radians.csv", ["columns theta1_deg, theta2_deg, theta3_deg", "radians"]),
    _case("too few poses", "few.csv", ["too few poses"]),
    _case("poses all alike", "alike.csv", ["all alike"]),
    _case("unreachable pose", "unreachable.csv", ["row 4", "cannot reach"]),
    _case("fit does not converge (z upwards)", "z_upwards.csv", ["does not converge"]),
    _case("fit does not converge (positions of other rows)", "shuffled.csv",
          ["did not converge", "turns singular"]),
    _case("missing file", "nonexistent.csv", ["does not exist"]),
    _case("a directory", "a_dir", ["is a directory"]),
]


@pytest.fixture(scope="module")
def file_runs(files):
    """Each bad file's calibration, all run by one interpreter (run_cli_batch: its
    imports paid once)."""
    def one(name):
        path = files.get(name, files["dir"] / name)
        out = files["dir"] / f"out_{name}.toml"
        robot = files["short"] if name == "unreachable.csv" else files["nominal"]
        return [str(a) for a in ("calibrate", "--robot", robot, "--measurements", path, "--out", out)], out

    cases = {c.values[1]: one(c.values[1]) for c in FILE_CASES}
    done = run_cli_batch({k: argv for k, (argv, _) in cases.items()})
    return {k: (done[k], out) for k, (_, out) in cases.items()}


def _one_line(p, words):
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stdout == "", p.stdout
    lines = [line for line in p.stderr.splitlines() if "done in" not in line]
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("deltalib: error: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize("name,file,words", FILE_CASES)
def test_a_bad_measurement_file_is_one_line_naming_the_file_row_and_column(name, file, words, file_runs):
    p, out = file_runs[file]
    _one_line(p, words)
    assert "measurement file" in p.stderr and file in p.stderr
    assert not out.exists()


CLI_CASES = [
    _case("neither mode", [*G], ["give --measurements"]),
    _case("both modes", [*G, "--measurements", "x.csv", "--plan", "5", "--box", "1,1,1"], ["not both"]),
    _case("plan without box", [*G, "--plan", "5"], ["--plan N needs --box"]),
    _case("plan zero", [*G, "--plan", "0", "--box", "40,40,30"], ["--plan", "positive integer"]),
    _case("plan negative", [*G, "--plan", "-3", "--box", "40,40,30"], ["--plan", "positive integer"]),
    _case("plan text", [*G, "--plan", "many", "--box", "40,40,30"], ["--plan", "positive integer"]),
    _case("plan too few", [*G, "--plan", "4", "--box", "40,40,30", "--candidates", "300"],
          ["plan at least 9 poses"]),
    _case("plan more than candidates", [*G, "--plan", "50", "--box", "1,1,1", "--candidates", "8"],
          ["fewer than the 50"]),
    _case("box bad", [*G, "--plan", "10", "--box", "40,-40,30"], ["--box", "positive"]),
    _case("box nan", [*G, "--plan", "10", "--box", "nan,40,30"], ["--box", "finite"]),
    _case("center bad", [*G, "--plan", "10", "--box", "40,40,30", "--center", "0,0"], ["--center"]),
    _case("candidates zero", [*G, "--plan", "10", "--box", "40,40,30", "--candidates", "0"],
          ["--candidates", "positive integer"]),
    _case("candidates huge", [*G, "--plan", "10", "--box", "40,40,30", "--candidates", "99999999"],
          ["between 1 and 1,000,000"]),
    _case("index bad", [*G, "--plan", "10", "--box", "40,40,30", "--index", "O9"], ["--index"]),
    _case("margin bad", [*G, "--plan", "10", "--box", "40,40,30", "--min-type1", "1.5"],
          ["--min-type1", "[0, 1)"]),
    _case("loss bad", [*G, "--measurements", "GOOD", "--loss", "cauchy"], ["--loss"]),
    _case("folds one", [*G, "--measurements", "GOOD", "--folds", "1"], ["folds = 1"]),
    _case("folds negative", [*G, "--measurements", "GOOD", "--folds", "-2"], ["folds = -2"]),
    _case("folds too many", [*G, "--measurements", "GOOD", "--folds", "500"], ["--folds 500"]),
    _case("folds text", [*G, "--measurements", "GOOD", "--folds", "five"], ["--folds", "integer"]),
    _case("rtol bad", [*G, "--measurements", "GOOD", "--rtol", "2"], ["--rtol", "between 0 and 1"]),
    _case("f-scale negative", [*G, "--measurements", "GOOD", "--f-scale", "-1"], ["--f-scale", "positive"]),
    _case("tolerances incomplete", [*G, "--measurements", "GOOD", "--tol-length", "0.01"],
          ["missing: --tol-angle-deg --tol-theta0-deg"]),
    _case("noise without tolerances", [*G, "--measurements", "GOOD", "--noise", "0.001"],
          ["--noise goes with the tolerances"]),
    _case("tolerance too big", [*G, "--measurements", "GOOD", "--tol-length", "60", "--tol-angle-deg",
                                "0.01", "--tol-theta0-deg", "0.01"], ["--tol-length 60"]),
    _case("prior with robust loss", [*G, "--measurements", "GOOD", "--loss", "huber", "--tol-length",
                                     "0.01", "--tol-angle-deg", "0.01", "--tol-theta0-deg", "0.01"],
          ["plain squared loss"]),
    _case("plan option in a calibration", [*G, "--measurements", "GOOD", "--z-only"], ["--z-only is for --plan"]),
    _case("calibration option in a plan", [*G, "--plan", "10", "--box", "40,40,30", "--loss", "huber"],
          ["--loss is for a calibration"]),
    _case("robot file out as CSV", [*G, "--measurements", "GOOD", "--out", "robot.csv"], ["robot file (TOML"]),
    _case("plan out as TOML", [*G, "--plan", "10", "--box", "40,40,30", "--out", "plan.toml"],
          ["measurement file (CSV"]),
    _case("out in a missing folder", [*G, "--measurements", "GOOD", "--out", "/nonexistent/dir/r.toml"],
          ["cannot write --out"]),
    _case("out is a directory", [*G, "--measurements", "GOOD", "--out", "DIR"], ["is a directory"]),
    _case("robot and drawing", ["--robot", "NOMINAL", "--a", "3", "--measurements", "GOOD"],
          ["--robot FILE replaces"]),
    _case("no robot", ["--measurements", "GOOD"], ["the robot is required"]),
    _case("klipper robot without its height", ["--robot", "KLIPPER", "--measurements", "GOOD"],
          ["base_height", "klipper frame"]),
    _case("memory limit", [*G, "--plan", "10", "--box", "40,40,30", "--candidates", "1000000",
                           "--max-memory-gb", "0.001"], ["of memory"]),
]


def _fill(args, files):
    sub = {"GOOD": str(files["good"]), "DIR": str(files["a_dir"]), "NOMINAL": str(files["nominal"]),
           "KLIPPER": str(files["klipper"])}
    return [sub.get(a, a) for a in args]


@pytest.fixture(scope="module")
def cli_runs(files):
    """Each hostile command line, all run by one interpreter (run_cli_batch)."""
    return run_cli_batch({c.values[0]: ["calibrate", *_fill(c.values[1], files)] for c in CLI_CASES})


@pytest.mark.parametrize("name,args,words", CLI_CASES)
def test_hostile_command_lines_are_one_line_and_status_2(name, args, words, cli_runs):
    _one_line(cli_runs[name], words)


def test_the_tables_cover_the_issues_classes():
    names = " ".join(c.values[0] for c in FILE_CASES)
    for word in ("missing column", "text in a number", "NaN", "infinite", "measuring nothing",
                 "duplicated row", "radians", "not UTF-8", "empty file", "too few poses",
                 "all alike", "unreachable pose", "fit does not converge"):
        assert word in names, word
