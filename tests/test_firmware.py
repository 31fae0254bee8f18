"""Firmware configurations in and out (deltalib.firmware), held to the firmwares' own
kinematics re-derived here from their documented geometry, independently of deltalib:

* Klipper's rotary_delta (docs/Config_Reference.md; klippy/kinematics/rotary_delta.py's
  elbow and trilateration; kin_rotary_delta.c's arm angle): the elbow of stepper k at arm
  angle s is ((SR + a_k cos s) cos alpha_k, (SR + a_k cos s) sin alpha_k, SH + a_k sin s),
  the effector the point below the elbows at the lower arms' lengths from them;
* Smoothieware's RotaryDeltaSolution.cpp (the Trossen tutorial's kinematics): base joints
  at f / sqrt(12) from the centre, leg 1 on the -y axis and the others at +-120 degrees,
  arm angles positive down, the kinematics' z shifted by delta_z_offset - tool - ee.

Here forward kinematics is solved by eliminating two sphere equations (a line) and meeting
the first sphere on it, not by deltalib's radical-plane formula; inverse kinematics per arm
by intersecting two circles in the arm's plane.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib.firmware import FirmwareError, klipper, smoothieware
from deltalib.firmware import fit as fwfit
from deltalib.frames import Frame
from deltalib.robot import Robot, fk, ik

# The kinematics sections of Klipper's config/example-rotary-delta.cfg (its numbers), with
# some of the file's other sections, which the import must ignore.
EXAMPLE = """\
# This file is an example config file for rotary delta style printers.

[stepper_a]
step_pin: ar54
dir_pin: ar55
enable_pin: !ar38
step_distance: 0.001963495
endstop_pin: ^ar2
homing_speed: 50
position_endstop: 252
upper_arm_length: 170.000
lower_arm_length: 320.000

[stepper_b]
step_pin: ar60
dir_pin: ar61
step_distance: 0.001963495
endstop_pin: ^ar15

[stepper_c]
step_pin: ar46
step_distance: 0.001963495
endstop_pin: ^ar19

[extruder]
step_pin: ar26
step_distance: .0022
nozzle_diameter: 0.400
heater_pin: ar10
control: pid
pid_Kp: 22.2

[heater_bed]
heater_pin: ar8
max_temp: 130

[mcu]
serial: /dev/ttyACM0

[printer]
kinematics: rotary_delta
max_velocity: 300
max_accel: 3000
max_z_velocity: 50
shoulder_radius: 33.900
shoulder_height: 412.900

[delta_calibrate]
radius: 50
"""
EXAMPLE_CFG = {"SR": 33.9, "SH": 412.9, "ua": [170.0] * 3, "la": [320.0] * 3, "angle": [30.0, 150.0, 270.0],
               "pe": [252.0] * 3}


# ---------------------------------------------------------------------- Klipper, re-derived
def _elbows(cfg, s):
    out = []
    for k in range(3):
        al = math.radians(cfg["angle"][k])
        rho = cfg["SR"] + cfg["ua"][k] * math.cos(s[k])
        out.append([rho * math.cos(al), rho * math.sin(al), cfg["SH"] + cfg["ua"][k] * math.sin(s[k])])
    return np.array(out)


def _meet(C, radii, pick):
    """The two points at distances radii from the centres C (3, 3): subtracting the first
    sphere's equation from the others leaves two planes whose line meets the first sphere;
    ``pick`` chooses one of the two points."""
    C, radii = np.asarray(C, float), np.asarray(radii, float)
    A = 2.0 * (C[1:] - C[0])
    rhs = radii[0] ** 2 - radii[1:] ** 2 + np.sum(C[1:] ** 2, axis=1) - np.sum(C[0] ** 2)
    n = np.cross(A[0], A[1])
    p0 = np.linalg.lstsq(A, rhs, rcond=None)[0]          # a point of the line
    d = p0 - C[0]
    qa, qb, qc = n @ n, 2.0 * (d @ n), d @ d - radii[0] ** 2
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0:
        return None
    pts = [p0 + ((-qb + sgn * math.sqrt(disc)) / (2.0 * qa)) * n for sgn in (1.0, -1.0)]
    return pick(pts)


def klipper_fk(cfg, s):
    """Klipper's effector position (mm, its frame) for arm angles s (radians, a, b, c)."""
    return _meet(_elbows(cfg, s), cfg["la"], lambda pts: min(pts, key=lambda p: p[2]))


def klipper_ik(cfg, P):
    """Klipper's arm angles (radians) for the effector at P: in stepper k's vertical plane,
    the elbow is where the circle of radius a_k about the shoulder meets the circle of
    radius sqrt(la^2 - d^2) about the effector's projection (d its distance off the plane),
    taking the outer elbow (kin_rotary_delta.c's choice)."""
    out = []
    for k in range(3):
        al = math.radians(cfg["angle"][k])
        x = P[0] * math.cos(al) + P[1] * math.sin(al) - cfg["SR"]
        y = P[2] - cfg["SH"]
        off = -P[0] * math.sin(al) + P[1] * math.cos(al)
        r1, r2 = cfg["ua"][k], math.sqrt(cfg["la"][k] ** 2 - off * off)
        dd = math.hypot(x, y)
        along = (r1 * r1 - r2 * r2 + dd * dd) / (2 * dd)
        h = math.sqrt(r1 * r1 - along * along)
        ex, ey = along * x / dd, along * y / dd
        cands = [(ex + h * y / dd, ey - h * x / dd), (ex - h * y / dd, ey + h * x / dd)]
        e = max(cands, key=lambda c: c[0])
        out.append(math.atan2(e[1], e[0]))
    return np.array(out)


def _config_text(cfg, step="step_distance: 0.001963495"):
    parts = ["[printer]", "kinematics: rotary_delta", f"shoulder_radius: {cfg['SR']!r}",
             f"shoulder_height: {cfg['SH']!r}"]
    for k, st in enumerate(("stepper_a", "stepper_b", "stepper_c")):
        parts += ["", f"[{st}]", step, f"upper_arm_length: {cfg['ua'][k]!r}", f"lower_arm_length: {cfg['la'][k]!r}",
                  f"angle: {cfg['angle'][k]!r}", f"position_endstop: {cfg['pe'][k]!r}"]
    return "\n".join(parts) + "\n"


def _random_cfg(rng):
    cfg = {"SR": float(rng.uniform(20, 60)), "SH": float(rng.uniform(350, 450)),
           "ua": [float(v) for v in rng.uniform(150, 190, 3)], "la": [float(v) for v in rng.uniform(300, 340, 3)],
           "angle": [float(a + rng.uniform(-4, 4)) for a in (30.0, 150.0, 270.0)]}
    # each endstop where its arm is 0.6-0.9 rad up with the effector at the build centre
    s = rng.uniform(0.6, 0.9, 3)
    cfg["pe"] = [cfg["SH"] + a * math.sin(t) - math.sqrt(b * b - (cfg["SR"] + a * math.cos(t)) ** 2)
                 for a, b, t in zip(cfg["ua"], cfg["la"], s)]
    return cfg


def _machine_fk(machine, s):
    """deltalib's forward kinematics in the machine's frame for the machine's arm angles."""
    fr = machine.frame
    return fr.from_thesis(fk(machine.robot, fr.angles_to_thesis(s), backend="numpy"))


def _check_fk(machine, cfg, rng, n=400):
    worst, count = 0.0, 0
    for _ in range(n):
        s = rng.uniform(-0.7, 1.1, 3)
        Pk = klipper_fk(cfg, s)
        if Pk is None:
            continue
        P = _machine_fk(machine, s)
        worst = max(worst, float(np.max(np.abs(P - Pk))))
        count += 1
    assert count > n // 2
    return worst


def test_example_config_imports_as_the_nominal_robot_klipper_describes():
    m = klipper.parse(EXAMPLE, source="example")
    rob = m.robot
    assert rob.is_nominal and rob.unit == "mm" and rob.frame == "klipper" and m.frame.height == 412.9
    g = rob.drawing
    assert (g.a, g.b) == (170.0, 320.0) and g.R - g.r == pytest.approx(33.9, abs=1e-12)
    assert m.firmware.position_endstop == (252.0, 252.0, 252.0)
    assert m.step_deg == pytest.approx(math.degrees(0.001963495), rel=1e-15)
    assert any("effector radius" in n for n in m.notes)


def test_example_fk_agrees_with_klippers_own_to_1e_9_mm():
    m = klipper.parse(EXAMPLE)
    assert _check_fk(m, EXAMPLE_CFG, np.random.default_rng(1)) <= 1e-9


def test_fk_agrees_for_configs_with_different_arms_and_angles():
    rng = np.random.default_rng(7)
    for _ in range(6):
        cfg = _random_cfg(rng)
        m = klipper.parse(_config_text(cfg))
        assert not m.robot.is_nominal
        assert _check_fk(m, cfg, rng, n=150) <= 1e-9


def test_ik_agrees_with_klippers_arm_angles():
    rng = np.random.default_rng(3)
    for cfg in (EXAMPLE_CFG, _random_cfg(rng)):
        m = klipper.parse(_config_text(cfg))
        fr = m.frame
        for _ in range(60):
            s = rng.uniform(-0.5, 0.9, 3)
            P = klipper_fk(cfg, s)
            if P is None:
                continue
            got = fr.angles_from_thesis(ik(m.robot, fr.to_thesis(P), backend="numpy"))
            assert np.max(np.abs(got - klipper_ik(cfg, P))) <= 1e-9
            assert np.max(np.abs(got - s)) <= 1e-9


def test_export_then_import_returns_the_same_robot():
    rng = np.random.default_rng(11)
    texts = [EXAMPLE] + [_config_text(_random_cfg(rng)) for _ in range(8)]
    texts.append(_config_text(_random_cfg(rng), step="gear_ratio: 107:16, 60:16\nmicrosteps: 16"))
    for text in texts:
        m = klipper.parse(text)
        e = klipper.export(m)
        assert e.exact and e.error_max == 0.0
        back = klipper.parse(e.text)
        assert back.robot == m.robot
        assert back.frame == m.frame and back.firmware == m.firmware
        assert e.machine.same_as(m)


def test_step_angle_from_gear_ratio_and_microsteps():
    cfg = dict(EXAMPLE_CFG)
    m = klipper.parse(_config_text(cfg, step="gear_ratio: 80:16, 60:16\nmicrosteps: 32\nfull_steps_per_rotation: 400"))
    assert m.step_deg == pytest.approx(360.0 / (400 * 32 * (80 / 16) * (60 / 16)), rel=1e-15)


def test_stepper_b_and_c_default_to_stepper_a_and_the_angles_to_30_150_270():
    m = klipper.parse(EXAMPLE)
    fr = m.frame
    phi = np.degrees(fr.actuators_from_legs(list(m.robot.phi)))
    assert [fr.machine_angle_deg(p) for p in phi] == pytest.approx([30.0, 150.0, 270.0], abs=1e-12)
    assert np.all(m.robot.a == 170.0) and np.all(m.robot.b == 320.0)


def test_save_config_block_overrides_the_values_above_it():
    text = EXAMPLE + ("\n#*# <---------------------- SAVE_CONFIG ---------------------->\n"
                      "#*# DO NOT EDIT THIS BLOCK OR BELOW. The contents are auto-generated.\n#*#\n"
                      "#*# [printer]\n#*# shoulder_height = 413.25\n#*#\n#*# [stepper_b]\n#*# angle = 151.5\n")
    m = klipper.parse(text)
    assert m.frame.height == 413.25
    leg_b = m.frame.order.index(1)
    assert m.frame.machine_angle_deg(math.degrees(m.robot.phi[leg_b])) == pytest.approx(151.5, abs=1e-12)


def test_klippers_limits_by_its_own_formulas():
    m = klipper.parse(EXAMPLE)
    lim = klipper.limits(m)
    cfg = EXAMPLE_CFG
    assert lim.max_xy == pytest.approx(min(cfg["SR"] + 170.0, 320.0 - cfg["SR"]), abs=1e-12)
    assert lim.max_z == 252.0 and lim.min_z == 0.0
    # the endstops' arm angles by Klipper's inverse kinematics at the build centre, z = 252
    s = klipper_ik(cfg, [0.0, 0.0, 252.0])
    assert np.degrees(s) == pytest.approx(lim.endstop_deg, abs=1e-9)
    arm_z = [cfg["SH"] + 170.0 * math.sin(v) for v in s]
    assert lim.limit_z == pytest.approx(min(z - 320.0 for z in arm_z), abs=1e-9)
    P = np.array([[0, 0, 100], [lim.max_xy * 1.01, 0, 100], [0, 0, 253], [0, 0, -1],
                  [0, 45, 0.5 * (lim.limit_z + lim.max_z) + 25]])
    assert lim.allows(P).tolist() == [True, False, False, False,
                                      45 ** 2 <= (lim.max_z - P[4, 2]) ** 2 and P[4, 2] <= lim.max_z]


def test_a_zero_offset_is_expressed_through_position_endstop():
    m = klipper.parse(EXAMPLE)
    t0 = np.radians([0.3, -0.2, 0.15])
    built = m.replace(robot=m.robot.replace(theta0=t0))
    e = klipper.export(built)
    assert e.exact
    back = klipper.parse(e.text)
    # the true arm angle at each endstop is what Klipper now derives from position_endstop
    fr = m.frame
    for k in range(3):
        leg = fr.order.index(k)
        cmd = ik(m.robot, fr.to_thesis([0.0, 0.0, 252.0]), backend="numpy")[leg]
        true_thesis = cmd + t0[leg]
        klipper_s = klipper_ik(_cfg_of(back), [0.0, 0.0, back.firmware.position_endstop[k]])[k]
        assert -klipper_s == pytest.approx(true_thesis, abs=1e-9)


def _cfg_of(machine):
    p = klipper.parameters(machine)
    return {"SR": p["shoulder_radius"], "SH": p["shoulder_height"], "ua": p["upper_arm_length"],
            "la": p["lower_arm_length"], "angle": p["angle"], "pe": p["position_endstop"]}


def test_what_klipper_cannot_express_is_fitted_and_its_error_reported():
    m = klipper.parse(EXAMPLE)
    built = m.replace(robot=m.robot.replace(h=np.array([0.0, 0.3, -0.2]), tilt_radial=np.radians([0.2, 0.0, 0.0])))
    e = klipper.export(built)
    assert not e.exact
    text = " ".join(e.notes)
    assert "per-leg base heights" in text and "axis tilts" in text and "mm" in text
    assert 0.0 < e.error_rms <= e.error_max < 10.0
    # the reported error, recomputed from the written text: Klipper homes on the endstops
    # (the switch of arm k triggers where the robot as built has its effector at the build
    # centre, z = position_endstop = 252) and believes the angle it derives there from the
    # written position_endstop; it then commands the angles the written geometry needs, and
    # the robot as built goes where its own kinematics say
    back = klipper.parse(e.text)
    cfg = _cfg_of(back)
    fr = built.frame
    true_e = fr.angles_from_thesis(ik(built.robot, fr.to_thesis([0.0, 0.0, 252.0]), backend="numpy"))
    believed_e = np.array([klipper_ik(cfg, [0.0, 0.0, back.firmware.position_endstop[k]])[k] for k in range(3)])
    sample = fwfit.sample_poses(built.robot)
    d = []
    for p in fr.from_thesis(sample.points):
        s = klipper_ik(cfg, p) - believed_e + true_e
        d.append(np.linalg.norm(_machine_fk(built, s) - p))
    assert len(d) == e.points
    assert max(d) == pytest.approx(e.error_max, rel=1e-6)
    assert math.sqrt(np.mean(np.square(d))) == pytest.approx(e.error_rms, rel=1e-6)
    assert f"{e.error_max:.4g}" in text


def test_a_robot_in_the_thesis_frame_exports_in_mm_with_the_bed_below_the_reach():
    from deltalib.presets import preset

    g = preset("gstar").machine()                  # cm, thesis frame
    e = klipper.export(g)
    assert e.exact and any("shoulder_height not known" in n for n in e.notes)
    back = klipper.parse(e.text)
    assert back.robot.a[0] == pytest.approx(399.863, rel=1e-15)
    # the bed is the lowest point the effector reaches on the axis: a hair above it is
    # reachable, a hair below it is not
    fr = back.frame
    _, ok = ik(back.robot, fr.to_thesis([[0, 0, 1e-6], [0, 0, -1e-3]]), invalid="nan", backend="numpy")
    assert ok.tolist() == [True, False]


# ---------------------------------------------------------------------- Smoothieware, re-derived
SMOOTHIE = """\
# Robot module configurations : general handling of movement G-codes and slicing into moves
arm_solution                                 rotary_delta     # the FirePick Delta
delta_e                                      131.636
delta_f                                      190.526
delta_re                                     270.0
delta_rf                                     90.0
delta_z_offset                               290.7
delta_ee_offs                                15.0
delta_tool_offset                            30.5
alpha_steps_per_mm                           44.44444444   # steps per degree
beta_steps_per_mm                            44.44444444
gamma_steps_per_mm                           44.44444444
alpha_step_pin                               2.0
"""


def trossen_fk(e, f, re, rf, theta_deg, z_shift=0.0, mirror=False):
    """The Trossen tutorial's (Smoothieware's) effector position: leg i's elbow is its base
    joint (at f / sqrt(12) along the leg's outward direction, leg 1 along -y, the others
    turned by +-120 degrees) plus rf (cos theta outward, -sin theta up); the effector is
    e / sqrt(12) inward of its joint, re from the elbow, below the base."""
    C = []
    for i, t in enumerate(np.radians(theta_deg)):
        ang = math.radians(270.0 + 120.0 * i)
        u = np.array([math.cos(ang), math.sin(ang), 0.0])
        J = (f / math.sqrt(12.0) + rf * math.cos(t)) * u + np.array([0.0, 0.0, -rf * math.sin(t)])
        C.append(J - (e / math.sqrt(12.0)) * u)
    P = _meet(np.array(C), [re] * 3, lambda pts: min(pts, key=lambda p: p[2]))
    if P is None:
        return None
    P = P + [0.0, 0.0, z_shift]
    return np.array([-P[0], -P[1], P[2]]) if mirror else P


@pytest.mark.parametrize("mirror", [False, True])
def test_smoothieware_fk_agrees_with_its_own_to_1e_9_mm(mirror):
    text = SMOOTHIE + ("delta_mirror_xy true\n" if mirror else "")
    m = smoothieware.parse(text)
    assert m.robot.is_nominal and m.frame.mirror_xy is mirror
    assert m.step_deg == pytest.approx(1 / 44.44444444, rel=1e-15)
    rng = np.random.default_rng(5)
    worst, n = 0.0, 0
    for _ in range(400):
        th = rng.uniform(-40, 60, 3)
        Ps = trossen_fk(131.636, 190.526, 270.0, 90.0, th, 290.7 - 30.5 - 15.0, mirror)
        if Ps is None:
            continue
        P = m.frame.from_thesis(fk(m.robot, m.frame.angles_to_thesis(np.radians(th)), backend="numpy"))
        worst = max(worst, float(np.max(np.abs(P - Ps))))
        n += 1
    assert n > 200 and worst <= 1e-9


def test_smoothieware_fk_agrees_for_every_key_off_its_default():
    """Each of delta_e, delta_f, delta_re, delta_rf, delta_z_offset, delta_ee_offs and
    delta_tool_offset away from the defaults (which the configuration above keeps), with
    and without the mirror: the import still agrees with the tutorial's kinematics, and
    export then import returns the same robot."""
    rng = np.random.default_rng(19)
    for trial in range(6):
        v = {"delta_e": rng.uniform(60, 140), "delta_f": rng.uniform(180, 320), "delta_re": rng.uniform(220, 330),
             "delta_rf": rng.uniform(80, 140), "delta_z_offset": rng.uniform(250, 400),
             "delta_ee_offs": rng.uniform(0, 30), "delta_tool_offset": rng.uniform(0, 60)}
        mirror = bool(trial % 2)
        text = "arm_solution rotary_delta\n" + "".join(f"{k} {x!r}\n" for k, x in v.items()) + \
            ("delta_mirror_xy true\n" if mirror else "")
        m = smoothieware.parse(text)
        assert not any("not given" in n for n in m.notes)
        shift = v["delta_z_offset"] - v["delta_tool_offset"] - v["delta_ee_offs"]
        worst, n = 0.0, 0
        for _ in range(120):
            th = rng.uniform(-40, 60, 3)
            Ps = trossen_fk(v["delta_e"], v["delta_f"], v["delta_re"], v["delta_rf"], th, shift, mirror)
            if Ps is None:
                continue
            P = m.frame.from_thesis(fk(m.robot, m.frame.angles_to_thesis(np.radians(th)), backend="numpy"))
            worst = max(worst, float(np.max(np.abs(P - Ps))))
            n += 1
        assert n > 40 and worst <= 1e-9
        e = smoothieware.export(m)
        assert e.exact
        back = smoothieware.parse(e.text)
        assert back.robot == m.robot and back.frame == m.frame


def test_smoothieware_defaults_and_the_older_tool_offset_key():
    m = smoothieware.parse("arm_solution rotary_delta\ntool_offset 20\n")
    assert any("delta_e not given" in n for n in m.notes)
    assert m.frame.height == pytest.approx(290.7 - 20.0 - 15.0, abs=1e-12)
    assert m.robot.R[0] == pytest.approx(190.526 / math.sqrt(12), rel=1e-15)
    assert m.step_deg is None


@pytest.mark.parametrize("mirror", [False, True])
def test_smoothieware_export_then_import_returns_the_same_robot(mirror):
    m = smoothieware.parse(SMOOTHIE + ("delta_mirror_xy true\n" if mirror else ""))
    e = smoothieware.export(m)
    assert e.exact
    back = smoothieware.parse(e.text)
    assert back.robot == m.robot and back.frame == m.frame and back.firmware == m.firmware


def test_between_firmwares_the_physical_machine_is_kept():
    km = klipper.parse(EXAMPLE)
    e = smoothieware.export(km)
    assert e.exact
    sm = smoothieware.parse(e.text)
    # the same points in the two frames for the same physical arms (Klipper's angles count
    # up, Smoothieware's down; Klipper's a, b, c are Smoothieware's beta, gamma, alpha)
    rng = np.random.default_rng(2)
    for _ in range(50):
        s = rng.uniform(-0.4, 0.8, 3)
        Pk = _machine_fk(km, s)
        th = np.degrees(-np.array([s[2], s[0], s[1]]))
        Ps = trossen_fk(sm_e := float(sm.robot.r[0] * math.sqrt(12)), float(sm.robot.R[0] * math.sqrt(12)),
                        320.0, 170.0, th, sm.frame.height)
        assert sm_e > 0 and np.max(np.abs(Pk - Ps)) <= 1e-9


def test_smoothieware_cannot_express_per_leg_arms():
    m = smoothieware.parse(SMOOTHIE)
    built = m.replace(robot=m.robot.replace(b=np.array([270.0, 270.4, 269.8])))
    e = smoothieware.export(built)
    assert not e.exact and "per-leg rods b" in " ".join(e.notes)
    assert 0.0 < e.error_max < 5.0


# ---------------------------------------------------------------------- frames
def test_frames_are_exact_inverses_and_map_axes_to_axes():
    rng = np.random.default_rng(0)
    P = rng.normal(0, 100, (50, 3))
    for fr in (Frame.make("klipper", 412.9), Frame.make("smoothieware", 245.2, True),
               Frame.make("smoothieware", 245.2), Frame.make("trossen")):
        back = fr.from_thesis(fr.to_thesis(P))
        assert np.array_equal(back[:, :2], P[:, :2])          # a quarter turn is exact
        assert np.max(np.abs(back[:, 2] - P[:, 2])) <= 2 * np.spacing(500.0)  # z: one shift
        T = rng.normal(0, 1, (50, 3))
        assert np.array_equal(fr.angles_from_thesis(fr.angles_to_thesis(T)), T)
        box = [1.0, 2.0, 3.0]
        # a displacement along the machine's x is one along a thesis axis: the axes map
        for k in range(3):
            e = np.zeros(3)
            e[k] = box[k]
            v = np.abs(fr.vector_to_thesis(e))
            assert sorted(v) == [0.0, 0.0, box[k]]
            assert v[[0, 1, 2].index(int(np.argmax(v)))] == fr.axes_to_thesis(box)[int(np.argmax(v))]


def test_klipper_steppers_are_the_thesis_legs_at_angle_plus_90():
    fr = Frame.make("klipper", 400.0)
    assert [fr.leg_angle_deg(a) for a in (30.0, 150.0, 270.0)] == [120.0, 240.0, 0.0]
    assert fr.legs_from_actuators(["a", "b", "c"]) == ["c", "a", "b"]
    assert fr.relabel("the x target 0.2 is not met: the largest y error 0.3") == \
        "the y target 0.2 is not met: the largest x error 0.3"


def test_firmware_errors_name_the_file_section_and_key(tmp_path):
    path = tmp_path / "printer.cfg"
    path.write_text(EXAMPLE.replace("lower_arm_length: 320.000", "lower_arm_length: -320"))
    with pytest.raises(FirmwareError, match=r"printer\.cfg.*\[stepper_a\] lower_arm_length .*must be positive"):
        klipper.read(path)
