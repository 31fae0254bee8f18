"""``deltalib cycle`` as a user runs it: its JSON against the library, a robot file's unit,
the holding torques of --static, and a table of hostile inputs (each one line on stderr,
status 2, nothing on stdout)."""

from __future__ import annotations

import contextlib
import io
import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from helpers import run_cli

from deltalib import Geometry, cli
from deltalib.dynamics import Dynamics, Masses, Motor
from deltalib.motion import Cycle, CycleProfile, cycle_scale, placements

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
MOTOR = "max_torque_Nm=3,max_speed_rpm=3000,inertia_kgm2=1.2e-4,gear=10"
MASSES = "platform_kg=0.5,payload_kg=0.5,arm_kg=0.6,rod_kg=0.05"
M = ["--motor", MOTOR, "--masses", MASSES]
MOTOR_LIB = Motor(max_torque_Nm=3, max_speed_rpm=3000, inertia_kgm2=1.2e-4, gear=10)
MASSES_LIB = Masses(platform_kg=0.5, payload_kg=0.5, arm_kg=0.6, rod_kg=0.05)


def run_json(*args):
    """The command in this process (the hostile table below runs it as a user does)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = cli.main(["cycle", *args, "--json"])
    assert status == 0
    return json.loads(out.getvalue())


def test_the_cycle_at_a_point_is_the_librarys():
    out = run_json(*G, "--unit", "cm", *M, "--samples", "300")
    dyn = Dynamics(G_STAR, MASSES_LIB, MOTOR_LIB, unit="cm")
    prof = CycleProfile(dyn, Cycle(G_STAR.home, 0.01), samples=300)
    best = prof.min_cycle_time(MOTOR_LIB)
    assert out["min_cycle_time_s"] == pytest.approx(best.seconds, rel=1e-12)
    assert out["cycle_time_s"] == out["min_cycle_time_s"]
    loads = prof.loads(best.seconds)
    for key in ("peak_torque_Nm", "rms_torque_Nm", "peak_speed_rpm"):
        assert len(out[key]) == 3
        assert np.allclose(out[key], getattr(loads, key), rtol=1e-12)
    assert out["limited_by"] in ("torque", "speed") and out["limiting_motor"] in (1, 2, 3)
    assert out["scale"] == 1.0 and out["stroke_mm"] == pytest.approx(305.0)


def test_a_given_cycle_time_and_the_box():
    out = run_json(*G, "--unit", "cm", *M, "--box", "40,40,30", "--grid", "3,3,2", "--samples", "200",
                   "--cycle-time", "1.5", "--law", "cycloidal")
    dyn = Dynamics(G_STAR, MASSES_LIB, MOTOR_LIB, unit="cm")
    s = cycle_scale([40, 40, 30], 0.01)
    centres = placements([40, 40, 30], G_STAR.home, 0.01, scale=s, grid=(3, 3, 2))
    prof = CycleProfile(dyn, [Cycle(c, 0.01, scale=s, law="cycloidal") for c in centres], samples=200)
    assert out["placements"] == len(centres) == 18
    assert out["cycle_time_s"] == 1.5
    assert np.allclose(out["peak_torque_Nm"], prof.loads(1.5).peak_torque_Nm, rtol=1e-12)
    assert out["min_cycle_time_s"] == pytest.approx(prof.min_cycle_time(MOTOR_LIB).seconds, rel=1e-12)
    # the worst placement is no faster than the centre's cycle
    centre = run_json(*G, "--unit", "cm", *M, "--samples", "200", "--law", "cycloidal")
    assert out["min_cycle_time_s"] >= centre["min_cycle_time_s"]


def test_a_small_box_scales_the_cycle_and_says_so():
    out = run_json(*G, "--unit", "cm", *M, "--box", "12,12,10", "--grid", "2,2,2", "--samples", "120")
    assert out["scale"] == pytest.approx(0.12 / 0.305, rel=1e-12)
    assert out["stroke_mm"] == pytest.approx(120.0, rel=1e-12)


def test_a_robot_file_in_mm_gives_the_same_physics(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text('[robot]\nunit = "mm"\na = 399.863\nb = 799.235\nR = 100.166\nr = 99.834\n')
    mm = run_json("--robot", str(f), *M, "--samples", "200")
    cm = run_json(*G, "--unit", "cm", *M, "--samples", "200")
    assert mm["unit"] == "mm"
    assert mm["min_cycle_time_s"] == pytest.approx(cm["min_cycle_time_s"], rel=1e-9)
    assert np.allclose(mm["peak_torque_Nm"], cm["peak_torque_Nm"], rtol=1e-9)
    p = run_cli("cycle", "--robot", str(f), "--unit", "cm", *M)
    assert p.returncode == 2 and "states its lengths in mm, not in cm" in p.stderr


def test_static_holding_torques():
    out = run_json(*G, "--unit", "cm", "--masses", "platform_kg=1.5,payload_kg=0.5", "--static", "--at", "5,-3,75")
    dyn = Dynamics(G_STAR, Masses(platform_kg=1.5, payload_kg=0.5), unit="cm")
    assert np.allclose(out["torque_Nm"], dyn.static_torques([5, -3, 75]), rtol=1e-12)
    assert all(t < 0 for t in out["torque_Nm"])  # the motors hold the platform up
    geared = run_json(*G, "--unit", "cm", "--masses", "platform_kg=1.5,payload_kg=0.5", "--static",
                      "--at", "5,-3,75", "--motor", "gear=20")
    assert np.allclose(np.array(geared["torque_Nm"]) * 20, out["torque_Nm"], rtol=1e-12)


HOSTILE = [
    ("negative mass", [*G, "--unit", "cm", "--motor", MOTOR, "--masses",
                       "platform_kg=0.5,payload_kg=-0.5,arm_kg=0.6,rod_kg=0.05"],
     "payload_kg = -0.5 must not be negative"),
    ("zero platform mass", [*G, "--unit", "cm", "--motor", MOTOR, "--masses",
                            "platform_kg=0,payload_kg=0.5,arm_kg=0.6,rod_kg=0.05"], "platform_kg = 0 must be positive"),
    ("zero torque", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "max_torque_Nm=0,gear=10"],
     "max_torque_Nm = 0 must be positive"),
    ("negative speed", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "max_speed_rpm=-10"],
     "max_speed_rpm = -10 must be positive"),
    ("zero gear", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "max_torque_Nm=3,gear=0"],
     "gear = 0 must be positive"),
    ("nan mass", [*G, "--unit", "cm", "--motor", MOTOR, "--masses",
                  "platform_kg=nan,payload_kg=0.5,arm_kg=0.6,rod_kg=0.05"], "platform_kg = 'nan' is not a finite number"),
    ("unknown motor key", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "torque=3"], "unknown key 'torque'"),
    ("not key=value", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "3,3000"], "expected key=value pairs"),
    ("mass given twice", [*G, "--unit", "cm", "--motor", MOTOR, "--masses", "platform_kg=1,platform_kg=2"],
     "platform_kg given twice"),
    ("missing masses", [*G, "--unit", "cm", "--motor", MOTOR, "--masses", "platform_kg=1"],
     "missing: payload_kg, arm_kg, rod_kg"),
    ("no masses", [*G, "--unit", "cm", "--motor", MOTOR], "--masses is required"),
    ("no unit", [*G, *M], "--unit mm|cm|m is required"),
    ("trajectory outside W", [*G, "--unit", "cm", *M, "--at", "0,0,118"], "cannot be run"),
    ("trajectory through the base", [*G, "--unit", "cm", *M, "--at", "0,0,1"], "cannot be run"),
    ("cycle time below what the motors allow", [*G, "--unit", "cm", *M, "--cycle-time", "0.05"],
     "shorter than the motors allow"),
    ("motors too weak to hold", [*G, "--unit", "cm", "--masses", MASSES, "--motor", "max_torque_Nm=0.01"],
     "cannot hold the robot at rest"),
    ("negative cycle time", [*G, "--unit", "cm", *M, "--cycle-time", "-1"], "--cycle-time must be positive"),
    ("no time and no limit", [*G, "--unit", "cm", "--masses", MASSES], "give --cycle-time S"),
    ("cycle larger than the box", [*G, "--unit", "cm", *M, "--box", "40,40,30", "--scale", "2"],
     "does not fit in the box"),
    ("too many samples", [*G, "--unit", "cm", *M, "--samples", "10000000"], "--samples must be an integer"),
    ("too many placements", [*G, "--unit", "cm", *M, "--box", "40,40,30", "--grid", "1000,1000,10"],
     "use a coarser --grid"),
    ("static with a box", [*G, "--unit", "cm", "--masses", "platform_kg=1", "--static", "--box", "40,40,30"],
     "--box does not apply"),
    ("grid without a box", [*G, "--unit", "cm", *M, "--grid", "3,3,3"], "--center and --grid go with --box"),
    ("unknown law", [*G, "--unit", "cm", *M, "--law", "trapezoid"], "invalid choice"),
    ("bad unit", [*G, "--unit", "inch", *M], "invalid choice"),
]


@pytest.fixture(scope="module")
def hostile_runs():
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {name: pool.submit(run_cli, "cycle", *args) for name, args, _ in HOSTILE}
        return {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize("name, words", [(n, w) for n, _, w in HOSTILE], ids=[n for n, _, _ in HOSTILE])
def test_hostile_input_is_one_line_and_status_2(name, words, hostile_runs):
    p = hostile_runs[name]
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1, p.stderr
    assert words in lines[0], (words, lines[0])


# ------------------------------------------------------------------ a robot in Klipper's frame
KLIPPER_MOTOR = "max_torque_Nm=1.5,max_speed_rpm=3000,inertia_kgm2=1e-5,gear=5"
KLIPPER_MASSES = "platform_kg=0.2,payload_kg=0.1,arm_kg=0.1,rod_kg=0.02"


@pytest.fixture(scope="module")
def klipper_robot(tmp_path_factory):
    """Klipper's example printer.cfg imported as a robot file (mm, Klipper's frame: z up
    from the bed, steppers a, b, c, arm angles positive up)."""
    from test_firmware import EXAMPLE

    from deltalib.firmware import klipper
    from deltalib.robotfile import save_machine

    path = tmp_path_factory.mktemp("klipper") / "robot.toml"
    save_machine(klipper.parse(EXAMPLE, source="example"), path)
    return str(path)


def _klipper_to_thesis(P):
    """Klipper's (x, y, z) in the thesis frame, written out from deltalib.frames' notes:
    X = -y, Y = x, Z = shoulder_height - z (412.9 mm in the example)."""
    x, y, z = P
    return np.array([-y, x, 412.9 - z])


def _legs_as_steppers(legs):
    """Per-leg values (thesis legs 1, 2, 3) as Klipper's steppers a, b, c: stepper c is
    leg 1, a is leg 2, b is leg 3."""
    return [legs[1], legs[2], legs[0]]


def test_a_klipper_robot_types_and_reads_the_cycle_in_its_own_frame(klipper_robot):
    from deltalib.robotfile import load_machine

    robot = load_machine(klipper_robot).robot
    at = [12.0, -8.0, 110.0]                       # Klipper's frame: above the bed
    out = run_json("--robot", klipper_robot, "--motor", KLIPPER_MOTOR, "--masses", KLIPPER_MASSES,
                   "--at", ",".join(map(str, at)), "--samples", "240", "--scale", "0.3")
    motor = Motor(max_torque_Nm=1.5, max_speed_rpm=3000, inertia_kgm2=1e-5, gear=5)
    masses = Masses(platform_kg=0.2, payload_kg=0.1, arm_kg=0.1, rod_kg=0.02)
    dyn = Dynamics(robot, masses, motor)
    # the stroke along Klipper's x is along the thesis's y (direction 90 degrees)
    cyc = Cycle(_klipper_to_thesis(at), 1e-3, scale=0.3, direction_deg=90.0)
    prof = CycleProfile(dyn, cyc, samples=240)
    best = prof.min_cycle_time(motor)
    loads = prof.loads(best.seconds)
    assert out["unit"] == "mm" and out["min_cycle_time_s"] == pytest.approx(best.seconds, rel=1e-12)
    for key in ("peak_torque_Nm", "rms_torque_Nm", "peak_speed_rpm"):
        assert np.allclose(out[key], _legs_as_steppers(getattr(loads, key)), rtol=1e-12), key
    # off the axis the three motors differ, so the order is seen
    assert len({round(v, 9) for v in out["rms_torque_Nm"]}) == 3
    assert out["limiting_actuator"] == "abc"[out["limiting_motor"] - 1]
    assert _legs_as_steppers([1, 2, 3])[out["limiting_motor"] - 1] == best.motor


def test_a_klipper_robots_holding_torques_are_the_derivative_of_its_weight(klipper_robot):
    """At rest the motors hold the weight: tau_k = m g dz/ds_k, z Klipper's height of the
    effector and s_k its arm angles (positive up), from Klipper's own forward kinematics
    re-derived in test_firmware (no deltalib frame code)."""
    from test_firmware import EXAMPLE_CFG, klipper_fk, klipper_ik

    at = np.array([25.0, 15.0, 95.0])
    out = run_json("--robot", klipper_robot, "--masses", "platform_kg=1.5", "--static",
                   "--at", ",".join(map(str, at)))
    assert np.allclose(out["point"], at, rtol=0, atol=1e-12)
    s = klipper_ik(EXAMPLE_CFG, at)
    h = 1e-6
    dz = [(klipper_fk(EXAMPLE_CFG, s + h * e)[2] - klipper_fk(EXAMPLE_CFG, s - h * e)[2]) / (2 * h)
          for e in np.eye(3)]
    expected = 1.5 * 9.80665 * np.array(dz) * 1e-3       # mm/rad -> m/rad
    assert np.allclose(out["torque_Nm"], expected, rtol=1e-6)
    assert all(t > 0 for t in out["torque_Nm"])          # the arms are held up: positive in Klipper's sense


def test_a_klipper_robots_box_is_along_its_own_axes(klipper_robot):
    from deltalib.robotfile import load_machine

    robot = load_machine(klipper_robot).robot
    out = run_json("--robot", klipper_robot, "--motor", KLIPPER_MOTOR, "--masses", KLIPPER_MASSES,
                   "--box", "100,60,40", "--center", "0,0,120", "--grid", "3,3,2", "--samples", "200")
    # the stroke along Klipper's x fits its 100 mm, not the 60 mm along y
    assert out["scale"] == pytest.approx(0.1 / 0.305, rel=1e-12)
    motor = Motor(max_torque_Nm=1.5, max_speed_rpm=3000, inertia_kgm2=1e-5, gear=5)
    dyn = Dynamics(robot, Masses(platform_kg=0.2, payload_kg=0.1, arm_kg=0.1, rod_kg=0.02), motor)
    s = 0.1 / 0.305
    centres = placements([60, 100, 40], _klipper_to_thesis([0, 0, 120]), 1e-3, scale=s, direction_deg=90,
                         grid=(3, 3, 2))
    prof = CycleProfile(dyn, [Cycle(c, 1e-3, scale=s, direction_deg=90) for c in centres], samples=200)
    best = prof.min_cycle_time(motor)
    assert out["placements"] == len(centres) == 6
    assert out["min_cycle_time_s"] == pytest.approx(best.seconds, rel=1e-12)
    assert np.allclose(_klipper_to_thesis(out["worst_center"]), centres[best.placement], atol=1e-9)
    # every placement's centre lies in the box Klipper's user typed
    w = np.array(out["worst_center"])
    assert np.all(np.abs(w - [0, 0, 120]) <= np.array([50, 30, 20]) + 1e-9)
    # the same robot named by its preset gives the same answer
    again = run_json("--preset", "klipper-example", "--motor", KLIPPER_MOTOR, "--masses", KLIPPER_MASSES,
                     "--box", "100,60,40", "--center", "0,0,120", "--grid", "3,3,2", "--samples", "200")
    assert again["min_cycle_time_s"] == pytest.approx(out["min_cycle_time_s"], rel=1e-12)


@pytest.mark.parametrize("args, words", [
    (["--at", "0,0,300"], "the cycle about (0, 0, 300) cannot be run: it reaches (-152.5, 0, 307.5"),
    (["--box", "100,60,40", "--center", "0,0,120", "--scale", "1"], "does not fit in the box 100, 60, 40"),
])
def test_a_klipper_robots_refusals_speak_its_frame(klipper_robot, args, words):
    p = run_cli("cycle", "--robot", klipper_robot, "--motor", KLIPPER_MOTOR, "--masses", KLIPPER_MASSES, *args)
    assert p.returncode == 2 and p.stdout == "" and len(p.stderr.splitlines()) == 1
    assert words in p.stderr, p.stderr
