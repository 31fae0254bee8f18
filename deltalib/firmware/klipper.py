"""Klipper's ``rotary_delta`` kinematics: configurations in and out.

**What Klipper's configuration says** (docs/Config_Reference.md, "Rotary delta
Kinematics"; klippy/kinematics/rotary_delta.py, klippy/chelper/kin_rotary_delta.c):

* ``[printer]`` ``kinematics: rotary_delta``; ``shoulder_radius`` (required, > 0): the
  radius of the shoulder joints' circle *minus* that of the effector joints';
  ``shoulder_height`` (required, > 0): the shoulder joints above the bed, minus the
  effector's tool height; ``minimum_z_position`` (default 0, at most the lowest endstop).
* ``[stepper_a]``, ``[stepper_b]``, ``[stepper_c]``: ``upper_arm_length`` and
  ``lower_arm_length`` (> 0) and ``position_endstop`` (the z at the build centre where the
  endstop triggers), required in ``stepper_a`` and defaulting to its values in ``b`` and
  ``c``; ``angle`` (degrees about z; default 30, 150, 270); the step: ``gear_ratio``
  (``"80:16, 60:16"``: the product of the teeth ratios) with ``microsteps`` and
  ``full_steps_per_rotation`` (default 200, a multiple of 4), or the older
  ``step_distance`` (radians per step).  ``rotation_distance`` is not valid for a rotary
  stepper.
* Klipper's elbow of stepper k at arm angle s (radians, 0 horizontal, positive up) is
  ``((SR + a_k cos s) cos alpha_k, (SR + a_k cos s) sin alpha_k, SH + a_k sin s)`` and the
  effector point is the intersection of the three spheres of radii ``lower_arm_length``
  about the elbows below them.

**Conversion** (:mod:`deltalib.frames`, frame ``klipper``).  Stepper k at ``angle``
alpha_k is the thesis leg with phi = psi = alpha_k + 90 degrees (c, a, b are legs 1, 2,
3), ``a = upper_arm_length``, ``b = lower_arm_length``, ``R - r = shoulder_radius``, the
frame's height = ``shoulder_height``, h = hp = 0, no tilts, theta0 = 0 and
theta = -s.  Klipper has no effector radius: positions, the Jacobian, the stiffness and
the errors see only R - r (``CONVENTIONS.md``), so the import takes ``r`` = the
``effector_radius`` given, or ``shoulder_radius`` (``R = 2 shoulder_radius``), a choice
that changes nothing but the drawing.  The step angle is ``step_distance`` in degrees, or
``360 / (full_steps_per_rotation * microsteps * gear_ratio)`` degrees.

**What Klipper cannot express**: per-leg R - r (one ``shoulder_radius``), per-leg base
heights h - hp (one ``shoulder_height``), axis tilts, platform joints off their legs'
angles (psi != phi).  A zero offset theta0 it can, through ``position_endstop``: the arm's
true angle at the endstop is the angle Klipper derives from position_endstop.
:func:`export` writes the exact configuration when the robot is in Klipper's family, and
otherwise the member of the family nearest it (:mod:`deltalib.firmware.fit`), with the
position error that member leaves over the workspace.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import numpy as np

from ..errors import DeltaError
from ..frames import Frame
from ..robot import Robot, degrees
from . import fit as _fit
from .configtext import check_text, number, read_text
from .machine import Firmware, FirmwareError, Machine, in_mm, preimage

__all__ = ["parse", "read", "sections", "export", "limits", "Limits", "Export", "STEPPERS",
           "DEFAULT_ANGLES_DEG", "KINEMATIC_SECTIONS", "parameters", "inexpressible", "lowest_on_axis",
           "DEFAULT_STEP_DEG"]

STEPPERS = ("stepper_a", "stepper_b", "stepper_c")
DEFAULT_ANGLES_DEG = (30.0, 150.0, 270.0)
KINEMATIC_SECTIONS = ("printer",) + STEPPERS
FRAME_NAME = "klipper"
_AUTOSAVE = "#*# <---------------------- SAVE_CONFIG ---------------------->"


# ---------------------------------------------------------------------- the text
def sections(text: str, source: str = "klipper config") -> dict:
    """The sections of a Klipper configuration: ``{section: {key: (value, line)}}``.

    Klipper's syntax (Python's configparser as klippy/configfile.py sets it up): ``[name]``
    headers, ``key: value`` or ``key = value`` options (keys are case-insensitive),
    comments from ``#`` or ``;`` at a line's start or after whitespace, indented lines
    continuing a value, and the block after ``#*# <--- SAVE_CONFIG --->`` whose ``#*# ``
    lines override what precedes them (Klipper writes its calibration there).  A
    kinematics section given twice, or a key twice in one, is refused (one line naming the
    file, the section, the key and both lines); other sections are kept but not checked.
    ``[include ...]`` sections are listed under the key ``"include"`` (not followed)."""
    text = check_text(text, source)
    main, auto = [], []
    in_auto = False
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip().startswith("#*# <") and "SAVE_CONFIG" in line:
            in_auto = True
            continue
        if in_auto:
            if line.startswith("#*#"):
                body = line[4:] if line[3:4] == " " else line[3:]
                if auto or body.strip().startswith("["):  # Klipper's header lines come first
                    auto.append((n, body))
            continue
        main.append((n, line))
    out: dict = {}
    _read_lines(main, out, source, override=False)
    if auto:
        _read_lines(auto, out, source, override=True)
    return out


def _strip_comment(value: str) -> str:
    # configparser's inline comments: a prefix preceded by whitespace
    m = re.search(r"\s[#;]", value)
    return (value[:m.start()] if m else value).strip()


def _read_lines(lines, out: dict, source: str, *, override: bool) -> None:
    seen_here: dict = {}
    section, key = None, None
    for n, raw in lines:
        stripped = raw.strip()
        if not stripped or stripped[0] in "#;":
            continue
        if raw[0] in " \t" and key is not None and section is not None:  # continuation
            v, ln = out[section][key]
            out[section][key] = ((v + "\n" + _strip_comment(raw)).strip(), ln)
            continue
        m = re.match(r"\[(.+)\]\s*(?:[#;].*)?$", stripped)
        if m:
            section, key = m.group(1).strip(), None
            if section in seen_here and section in KINEMATIC_SECTIONS:
                raise FirmwareError(f"{source}: section [{section}] is given twice (lines {seen_here[section]} "
                                    f"and {n}); Klipper would merge them, give it once")
            seen_here.setdefault(section, n)
            out.setdefault(section, {})
            continue
        m = re.match(r"([^:=\s][^:=]*?)\s*[:=]\s*(.*)$", stripped)
        if not m:
            where = f"[{section}]" if section else "before any section"
            raise FirmwareError(f"{source}: line {n} ({where}) is not 'key: value': {stripped!r:.60}")
        if section is None:
            raise FirmwareError(f"{source}: line {n}: option {m.group(1)!r} before any [section]")
        key = m.group(1).strip().lower()
        value = _strip_comment(m.group(2)) if m.group(2) else ""
        if key in out[section] and not override and section in KINEMATIC_SECTIONS:
            raise FirmwareError(f"{source}: [{section}] key {key} is given twice (lines "
                                f"{out[section][key][1]} and {n})")
        out[section][key] = (value, n)


def read(path, *, effector_radius: float | None = None) -> Machine:
    """The machine of the Klipper configuration file ``path`` (see :func:`parse`)."""
    text, source = read_text(path, "klipper config")
    return parse(text, source=source, effector_radius=effector_radius)


# ---------------------------------------------------------------------- import
def _get(secs, section, key, source, *, default=None, positive=False):
    if key in secs.get(section, {}):
        value, line = secs[section][key]
        return number(value, f"{source}: [{section}] {key} (line {line})", positive=positive)
    return default


def _step_deg(secs, section, source) -> float:
    """One step of this stepper in degrees of arm rotation (see the module)."""
    s = secs.get(section, {})
    where = f"{source}: [{section}]"
    if "rotation_distance" in s:
        raise FirmwareError(f"{where} rotation_distance (line {s['rotation_distance'][1]}) is not valid for a "
                            "rotary_delta stepper: give gear_ratio (with microsteps) instead")
    if "gear_ratio" in s and "step_distance" in s:
        raise FirmwareError(f"{where} gives both gear_ratio (line {s['gear_ratio'][1]}) and step_distance "
                            f"(line {s['step_distance'][1]}): give one")
    if "gear_ratio" in s:
        text, line = s["gear_ratio"]
        ratio = 1.0
        pairs = [p for p in text.split(",")]
        if not pairs or not text.strip():
            raise FirmwareError(f"{where} gear_ratio (line {line}) is empty: give it as 'teeth:teeth, ...'")
        for pair in pairs:
            parts = pair.split(":")
            if len(parts) != 2:
                raise FirmwareError(f"{where} gear_ratio = {text!r:.60} (line {line}) must be 'teeth:teeth' "
                                    "pairs separated by commas")
            g1 = number(parts[0], f"{where} gear_ratio (line {line}) term", positive=True)
            g2 = number(parts[1], f"{where} gear_ratio (line {line}) term", positive=True)
            ratio *= g1 / g2
        if "microsteps" not in s:
            raise FirmwareError(f"{where} is missing the key microsteps (required with gear_ratio)")
        ms = number(s["microsteps"][0], f"{where} microsteps (line {s['microsteps'][1]})", integer=True,
                    at_least=1)
        fs = 200
        if "full_steps_per_rotation" in s:
            fs = number(s["full_steps_per_rotation"][0],
                        f"{where} full_steps_per_rotation (line {s['full_steps_per_rotation'][1]})",
                        integer=True, at_least=1)
            if fs % 4:
                raise FirmwareError(f"{where} full_steps_per_rotation = {fs} (line "
                                    f"{s['full_steps_per_rotation'][1]}) must be a multiple of 4")
        step = 360.0 / (fs * ms * ratio)
        if not (math.isfinite(step) and step > 0):
            raise FirmwareError(f"{where} gear_ratio = {text!r:.60} gives no finite step angle")
        return step
    if "step_distance" in s:
        text, line = s["step_distance"]
        v = number(text, f"{where} step_distance (line {line})", positive=True)
        return math.degrees(v)
    raise FirmwareError(f"{where} is missing the key gear_ratio (with microsteps; or the older "
                        "step_distance in radians): the step of the arm")


def parse(text, *, source: str = "klipper config", effector_radius: float | None = None) -> Machine:
    """The machine of a Klipper ``rotary_delta`` configuration's text (see the module).

    ``effector_radius``: r, the effector joints' radius in mm (default: shoulder_radius;
    it changes no computed quantity).  A configuration that is not rotary_delta, a missing
    required key, a value Klipper would reject (a non-positive length), a kinematics
    section given twice, or text that is not text raises :class:`FirmwareError`, one line
    naming the source, the section and the key.  Sections that do not concern the
    kinematics (heaters, extruders, pins, macros) are ignored."""
    secs = sections(text, source)
    includes = [s for s in secs if s.lower().startswith("include")]
    hint = (f" (the file has [{includes[0]}], which import does not follow: paste the included "
            "file's sections into one)") if includes else ""
    if "printer" not in secs:
        raise FirmwareError(f"{source} has no [printer] section{hint}: a Klipper configuration says its "
                            "kinematics there")
    if "kinematics" not in secs["printer"]:
        raise FirmwareError(f"{source}: [printer] is missing the key kinematics{hint}")
    kin, line = secs["printer"]["kinematics"]
    if kin.strip() != "rotary_delta":
        raise FirmwareError(f"{source}: [printer] kinematics = {kin.strip()!r:.40} (line {line}) is not "
                            "rotary_delta; this reads Klipper's rotary delta configurations only")
    for key in ("shoulder_radius", "shoulder_height"):
        if key not in secs["printer"]:
            raise FirmwareError(f"{source}: [printer] is missing the required key {key}{hint}")
    SR = _get(secs, "printer", "shoulder_radius", source, positive=True)
    SH = _get(secs, "printer", "shoulder_height", source, positive=True)
    for st in STEPPERS:
        if st not in secs:
            raise FirmwareError(f"{source} has no [{st}] section{hint}: rotary_delta needs stepper_a, "
                                "stepper_b and stepper_c")
    for key in ("upper_arm_length", "lower_arm_length", "position_endstop"):
        if key not in secs["stepper_a"]:
            raise FirmwareError(f"{source}: [stepper_a] is missing the required key {key}{hint}")
    ua = _get(secs, "stepper_a", "upper_arm_length", source, positive=True)
    la = _get(secs, "stepper_a", "lower_arm_length", source, positive=True)
    pe_a = _get(secs, "stepper_a", "position_endstop", source)
    arms, rods, angles, pes, steps = [], [], [], [], []
    for st, default_angle in zip(STEPPERS, DEFAULT_ANGLES_DEG):
        arms.append(_get(secs, st, "upper_arm_length", source, default=ua, positive=True))
        rods.append(_get(secs, st, "lower_arm_length", source, default=la, positive=True))
        angles.append(_get(secs, st, "angle", source, default=default_angle))
        pes.append(_get(secs, st, "position_endstop", source, default=pe_a))
        steps.append(_step_deg(secs, st, source))
    min_z = _get(secs, "printer", "minimum_z_position", source, default=0.0)
    if "minimum_z_position" in secs["printer"] and min_z > min(pes):
        line = secs["printer"]["minimum_z_position"][1]
        raise FirmwareError(f"{source}: [printer] minimum_z_position = {min_z:g} (line {line}) is above the "
                            f"lowest position_endstop {min(pes):g} (Klipper's maxval)")
    if effector_radius is None:
        r = SR
        notes = (f"Klipper has no effector radius (only R - r = shoulder_radius = {SR:g} mm matters): "
                 f"r = shoulder_radius = {SR:g} mm, R = {2 * SR:g} mm",)
    else:
        r = float(effector_radius)
        if not (math.isfinite(r) and r > 0):
            raise FirmwareError(f"effector radius = {effector_radius!r} must be a positive number (mm)")
        notes = (f"effector radius r = {r:g} mm as given, R = shoulder_radius + r",)
    values = dict(a=arms, b=rods, angles=angles)
    machine = _machine(SR, SH, values, r, pes, steps, min_z, source, notes)
    _check_endstops(machine, secs, source)
    return machine


def _machine(SR, SH, values, r, pes, steps, min_z, source, notes=()) -> Machine:
    fr = Frame.make(FRAME_NAME, SH)
    per_leg = {k: fr.legs_from_actuators(v) for k, v in values.items()}
    phi = np.deg2rad([fr.leg_angle_deg(a) for a in per_leg["angles"]])
    try:
        robot = Robot(R=SR + r, r=r, a=per_leg["a"], b=per_leg["b"], phi=phi, psi=phi, unit="mm",
                      frame=FRAME_NAME)
    except DeltaError as exc:
        raise FirmwareError(f"{source}: {exc}") from None
    fw = Firmware(step_deg=tuple(float(s) for s in steps), position_endstop=tuple(float(p) for p in pes),
                  minimum_z_position=float(min_z))
    return Machine(robot, fr, fw, source=source, notes=tuple(notes))


def _endstop_angles(machine: Machine):
    """Klipper's arm angle of each stepper at its endstop (radians, positive up, the
    steppers' order): leg i's inverse kinematics at the centre, z = position_endstop."""
    fr = machine.frame
    out = []
    for k, pe in enumerate(machine.firmware.position_endstop):
        P = fr.to_thesis([0.0, 0.0, pe])
        th, ok = _leg_angles(machine.robot, P)
        leg = fr.order.index(k)
        out.append(float(-th[leg]) if ok[leg] else float("nan"))
    return out


def _leg_angles(robot, P):
    from ..robot import _roots, leg_coordinates

    L = robot.legs
    u, v, w = leg_coordinates(robot, np.asarray(P, float))
    t, D, ok = _roots(L.a, L.b, u, v, w)
    return 2.0 * np.arctan(t) - L.theta0, ok


def _check_endstops(machine: Machine, secs, source) -> None:
    for k, s in enumerate(_endstop_angles(machine)):
        if not math.isfinite(s):
            st = STEPPERS[k]
            key = "position_endstop"
            where = f"[{st}] {key}" + (f" (line {secs[st][key][1]})" if key in secs.get(st, {}) else
                                       f" (from [stepper_a], line {secs['stepper_a'][key][1]})")
            raise FirmwareError(f"{source}: {where} = {machine.firmware.position_endstop[k]:g}: the arm of "
                                f"{st} cannot reach the build centre at that height")


# ---------------------------------------------------------------------- Klipper's limits
class Limits(NamedTuple):
    """Klipper's boundary checks (rotary_delta.py ``check_move``), mm in its frame:
    moves must keep x^2 + y^2 <= ``max_xy``^2 and ``min_z`` <= z <= ``max_z``, and above
    ``limit_z`` x^2 + y^2 <= (max_z - z)^2.  ``max_xy`` = min(shoulder_radius + the
    shortest upper arm, the shortest lower arm - shoulder_radius); ``max_z`` the lowest
    position_endstop; ``limit_z`` the lowest elbow at the endstops minus its lower arm.
    ``endstop_deg``: each stepper's arm angle at its endstop (degrees, positive up)."""

    max_xy: float
    min_z: float
    max_z: float
    limit_z: float
    endstop_deg: tuple

    def allows(self, points) -> np.ndarray:
        """Whether Klipper accepts a move to each point (..., 3) of its frame."""
        P = np.asarray(points, float)
        rr = P[..., 0] ** 2 + P[..., 1] ** 2
        z = P[..., 2]
        lim = np.where(z > self.limit_z, np.minimum(self.max_xy ** 2, (self.max_z - z) ** 2), self.max_xy ** 2)
        return (rr <= lim) & (z >= self.min_z) & (z <= self.max_z)


def limits(machine: Machine) -> Limits:
    """Klipper's limits for an exactly expressible machine (see :class:`Limits`)."""
    p = parameters(machine)
    SR, SH = p["shoulder_radius"], p["shoulder_height"]
    ends = _endstop_angles(machine)
    max_xy = min(min(SR + a for a in p["upper_arm_length"]), min(b - SR for b in p["lower_arm_length"]))
    arm_z = [SH + a * math.sin(s) for a, s in zip(p["upper_arm_length"], ends)]
    limit_z = min(z - b for z, b in zip(arm_z, p["lower_arm_length"]))
    return Limits(float(max_xy), float(p["minimum_z_position"]), float(min(p["position_endstop"])),
                  float(limit_z), tuple(math.degrees(s) for s in ends))


# ---------------------------------------------------------------------- export
class Export(NamedTuple):
    """A configuration written for a machine: ``text`` (the kinematics sections), ``exact``
    (the robot is in the firmware's family), ``notes`` (lines for stderr: defaults taken,
    what the firmware cannot express and the error the fit leaves), ``error_max``,
    ``error_rms`` (mm over ``points`` workspace poses: how far a controller using the
    written configuration misses; 0 when exact) and ``machine``, the machine the text
    describes (as :func:`parse` reads it back)."""

    text: str
    exact: bool
    notes: tuple
    error_max: float
    error_rms: float
    points: int
    machine: Machine


def parameters(machine: Machine) -> dict:
    """Klipper's parameters of a machine in Klipper's family and frame, per stepper in
    Klipper's order (:class:`FirmwareError` otherwise): ``shoulder_radius``,
    ``shoulder_height``, ``upper_arm_length``, ``lower_arm_length``, ``angle``,
    ``position_endstop``, ``minimum_z_position``, ``step_deg``."""
    if machine.frame.name != FRAME_NAME:
        raise FirmwareError(f"the machine's frame is {machine.frame.name}, not Klipper's")
    problems = inexpressible(machine.robot)
    if problems:
        raise FirmwareError("the machine is not in Klipper's rotary_delta family: " + "; ".join(problems))
    return _parameters(machine)


def _canonical(robot: Robot) -> bool:
    """Legs as Klipper's import makes them: one R and one r, psi = phi, no tilt."""
    return (np.ptp(robot.R) == 0.0 and np.ptp(robot.r) == 0.0 and np.array_equal(robot.psi, robot.phi)
            and not np.any(robot.tilt_vertical) and not np.any(robot.tilt_radial))


def _parameters(machine: Machine, true_endstops=None) -> dict:
    """Klipper's parameters of a machine in its family; ``true_endstops``: the arms' true
    angles at the endstops (thesis legs, radians) when they come from another robot (the
    robot as built, for a fit), else the machine's own (:func:`_true_endstops`)."""
    rob, fr, fw = machine.robot, machine.frame, machine.firmware
    L = rob.legs
    D = L.A - L.c
    if _canonical(rob):
        R, r = float(rob.R[0]), float(rob.r[0])
        SR = preimage(lambda s: s + r, R, R - r)
        angles = [_angle_of(fr, float(p)) for p in fr.actuators_from_legs(rob.phi)]
    else:  # equivalent kinematics (R - r and psi = phi by other numbers): from the legs' frames
        SR = float(np.mean(np.hypot(D[:, 0], D[:, 1])))
        angles = [fr.machine_angle_deg(math.degrees(math.atan2(u[1], u[0])))
                  for u in fr.actuators_from_legs(list(L.u))]
    offset = float(np.mean(D[:, 2]))
    SH = fr.height - offset
    pes = list(fw.position_endstop) if fw.position_endstop is not None else None
    if true_endstops is not None or pes is None or np.any(rob.theta0 != 0.0) or offset != 0.0:
        if true_endstops is None:
            true_endstops = _true_endstops(rob, fr, pes)
        pes = _endstops_for(rob, fr, true_endstops)
    return {"shoulder_radius": SR, "shoulder_height": SH,
            "upper_arm_length": [float(v) for v in fr.actuators_from_legs(rob.a)],
            "lower_arm_length": [float(v) for v in fr.actuators_from_legs(rob.b)],
            "angle": angles, "position_endstop": pes,
            "minimum_z_position": 0.0 if fw.minimum_z_position is None else fw.minimum_z_position,
            "step_deg": None if fw.step_deg is None else list(fw.step_deg)}


def _angle_of(fr: Frame, phi: float) -> float:
    """The stepper ``angle`` (degrees) whose leg has exactly the double phi (radians)."""
    guess = fr.machine_angle_deg(degrees(phi))
    return preimage(lambda a: float(np.deg2rad(fr.leg_angle_deg(a))), phi, guess)


def _true_endstops(rob: Robot, fr: Frame, configured) -> np.ndarray:
    """The arms' true angles (thesis legs, radians) where the endstops trigger: the angle
    commanded there plus the zero offset theta0.  The commanded angle at an endstop is the
    one the robot's geometry gives at the build centre, z = position_endstop (what Klipper
    derives from it); with no position_endstop, the arms are taken as horizontal there
    (commanded 0)."""
    if configured is None:
        cmd = np.zeros(3)
    else:
        nominal = rob.replace(theta0=np.zeros(3))
        cmd = np.zeros(3)
        for k in range(3):
            leg = fr.order.index(k)
            th, ok = _leg_angles(nominal, fr.to_thesis([0.0, 0.0, configured[k]]))
            if not ok[leg]:
                raise FirmwareError(f"position_endstop = {configured[k]:g} of {STEPPERS[k]} is out of its arm's "
                                    "reach")
            cmd[leg] = th[leg]
    return cmd + np.asarray(rob.theta0)


def _endstops_for(rob: Robot, fr: Frame, true_endstops) -> list:
    """position_endstop of each stepper (Klipper's order) such that Klipper's arm angle at
    the endstop, derived from it with the robot's geometry, is the arm's true angle there:
    leg i's elbow S_i at that angle, and the build centre b_i below it."""
    L = rob.legs
    out = []
    for k in range(3):
        leg = fr.order.index(k)
        true = float(true_endstops[leg])
        S = (L.A - L.c)[leg] + L.a[leg] * (math.cos(true) * L.u[leg] + math.sin(true) * L.w[leg])
        rho2 = S[0] ** 2 + S[1] ** 2
        if rho2 > L.b[leg] ** 2:
            raise FirmwareError(f"the arm of {STEPPERS[k]} at {math.degrees(true):.6g} deg cannot reach the build "
                                "centre: no position_endstop expresses its zero offset")
        z = S[2] + math.sqrt(L.b[leg] ** 2 - rho2)
        out.append(float(fr.from_thesis([0.0, 0.0, z])[2]))
    return out


def inexpressible(robot: Robot, rel: float = 1e-12) -> list:
    """What of the robot Klipper's rotary_delta cannot express, one phrase each with its
    size (empty: Klipper's family).  Klipper's leg k is its shoulder-minus-effector offset
    D_k = shoulder_radius u_k + (a common height) z with the arm turning in the vertical
    plane of u_k; the zero offsets go into position_endstop."""
    L = robot.legs
    D = L.A - L.c
    size = float(np.max(robot.a + robot.b))
    out = []
    tilt = np.degrees(np.max(np.abs(robot.tilt_radial)))
    if tilt > 0.0:
        out.append(f"axis tilts about the radial direction (up to {tilt:.4g} deg)")
    along = np.einsum("ij,ij->i", D, L.u)
    side = np.einsum("ij,ij->i", D, L.f)
    if np.max(np.abs(side)) > rel * size:
        out.append(f"base or platform joints off their arm's plane (by up to {np.max(np.abs(side)):.4g} "
                   f"{robot.unit or 'units'}: a vertical axis tilt, or psi != phi)")
    if np.ptp(along) > rel * size:
        out.append(f"per-leg radii (R - r = {', '.join(f'{x:.6g}' for x in along)}; Klipper has one "
                   "shoulder_radius)")
    if np.ptp(D[:, 2]) > rel * size:
        out.append(f"per-leg base heights (h - hp = {', '.join(f'{x:.6g}' for x in D[:, 2])}; Klipper "
                   "has one shoulder_height)")
    return out


def _one_r(robot: Robot) -> float:
    """The robot's platform radius: its r when the legs share one, else their mean."""
    return float(robot.r[0]) if np.ptp(robot.r) == 0.0 else float(np.mean(robot.r))


def _family(robot: Robot, p) -> Robot:
    """Klipper's family as robots (thesis frame, mm): p = (SR, dz, phi_1..3, a_1..3,
    b_1..3), r the robot's mean r, and the robot's own zero offsets (Klipper's absolute
    angles are anchored at the endstops' true angles, so a member is compared with the
    robot at the robot's true angles)."""
    r = _one_r(robot)
    phi = np.asarray(p[2:5])
    return Robot(R=p[0] + r, r=r, phi=phi, psi=phi, h=p[1], a=p[5:8], b=p[8:11], theta0=robot.theta0,
                 unit="mm", frame=robot.frame)


#: Step angle written when the machine states none: a 200-step motor at 16 microsteps
#: driving the arm directly (degrees).
DEFAULT_STEP_DEG = 360.0 / (200 * 16)


def export(machine: Machine, *, shoulder_height: float | None = None) -> Export:
    """Klipper's ``[printer]`` and ``[stepper_a|b|c]`` kinematics for a machine (see the
    module).  The robot is converted to mm; the frame's height (the bed at z = 0) is the
    machine's own when it is in a firmware frame with a bed (Klipper's, Smoothieware's),
    else ``shoulder_height`` or, by default, the bed at the lowest point the effector
    reaches on the axis.  Outside Klipper's family the nearest member is written and
    :attr:`Export.notes` says what was lost and the error it leaves over the workspace."""
    rob, k = in_mm(machine.robot, "export to Klipper")
    notes: list = []
    height = _height(machine, k, rob, shoulder_height, notes, "shoulder_height")
    fr = Frame.make(FRAME_NAME, height)
    fw = _firmware_for(machine, fr, notes)
    rob = rob.replace(frame=FRAME_NAME)
    problems = inexpressible(rob)
    if not problems:
        m = Machine(rob, fr, fw, name=machine.name, source=machine.source)
        params = _parameters(m)
        out = _reread(params, rob, fw, machine)
        return Export(_text(params, machine), True, tuple(notes), 0.0, 0.0, 0, out)
    sample = _fit.sample_poses(rob)
    L = rob.legs
    D = L.A - L.c
    p0 = np.concatenate([[float(np.mean(np.einsum("ij,ij->i", D, L.u))), float(np.mean(D[:, 2]))],
                         np.arctan2(L.u[:, 1], L.u[:, 0]), rob.a, rob.b])
    size = float(np.max(rob.a + rob.b))
    scale = np.concatenate([[size, size], [1e-3] * 3, [size] * 6])
    p, best = _fit.fit(lambda q: _family(rob, q), p0, sample, scale)
    e0 = _fit.controller_error(rob, _family(rob, p0), sample)
    e1 = _fit.controller_error(rob, best, sample)
    if not e1[0] <= e0[0]:
        best, e1 = _family(rob, p0), e0
    ends = _true_endstops(rob, fr, fw.position_endstop)  # the robot's own, not the fit's
    params = _parameters(Machine(best, fr, fw, name=machine.name, source=machine.source), ends)
    out = _reread(params, best, fw, machine)
    notes.append(f"Klipper's rotary_delta cannot express this robot's {'; '.join(problems)}")
    notes.append(f"wrote the nearest Klipper configuration (least squares over {len(sample.points)} workspace "
                 "poses with chapter 6's singularity margins, type I >= 0.1 and type II >= 0.3): Klipper "
                 f"driving the robot with it misses by up to {e1[0]:.4g} mm (rms {e1[1]:.4g} mm) over those "
                 f"poses; the plain projection would miss by {e0[0]:.4g} mm")
    return Export(_text(params, machine), False, tuple(notes), e1[0], e1[1], len(sample.points), out)


def _firmware_for(machine: Machine, fr: Frame, notes: list) -> Firmware:
    """The firmware data an export keeps: Klipper's own, or the step angle of another
    firmware (re-ordered to Klipper's steppers); a default step when none is known."""
    fw = machine.firmware
    if machine.frame.name == FRAME_NAME and fw.step_deg is not None:
        return fw
    steps = None
    if fw.step_deg is not None:
        steps = tuple(fr.actuators_from_legs(machine.frame.legs_from_actuators(fw.step_deg)))
    if steps is None:
        steps = (DEFAULT_STEP_DEG,) * 3
        notes.append(f"the machine states no step angle: wrote {DEFAULT_STEP_DEG:g} deg (a 200-step motor, 16 "
                     "microsteps, driving the arm directly); set your gear_ratio")
    if machine.frame.name == FRAME_NAME:
        return Firmware(step_deg=steps, position_endstop=fw.position_endstop,
                        minimum_z_position=fw.minimum_z_position)
    return Firmware(step_deg=steps)


def _reread(p, robot, fw, machine) -> Machine:
    """The machine the written parameters describe, as :func:`parse` reads them back."""
    values = dict(a=p["upper_arm_length"], b=p["lower_arm_length"], angles=p["angle"])
    steps = [_step_back(s) for s in p["step_deg"]]
    m = _machine(p["shoulder_radius"], p["shoulder_height"], values, _one_r(robot),
                 p["position_endstop"], steps, p["minimum_z_position"], machine.source or "export")
    return m.replace(name=machine.name)


def _height(machine: Machine, k: float, rob: Robot, given, notes: list, key: str) -> float:
    """The frame's height for an export (mm): ``given``, the machine's own (a firmware frame
    with its bed at z = 0), or the bed at the lowest point the effector reaches on the axis."""
    if given is not None:
        h = float(given)
        if not (math.isfinite(h) and h > 0):
            raise FirmwareError(f"{key} = {given!r} must be a positive number (mm)")
        return h
    if machine.frame.name in ("klipper", "smoothieware"):
        return machine.frame.height * k
    z = lowest_on_axis(rob)
    notes.append(f"{key} not known (the robot is in the {machine.frame.name} frame): the bed is put at the "
                 f"lowest point the effector reaches on the axis, {key} = {z:.6g} mm")
    return z


def lowest_on_axis(robot: Robot) -> float:
    """The largest z (thesis frame, down) on the axis x = y = 0 that every leg reaches:
    for each leg, the lowest point of its sphere of radius b about the elbow over the arm's
    circle, at its best arm angle (a scan of 0.1 degree, refined by a golden search)."""
    L = robot.legs

    def reach(i, t):
        S = (L.A - L.c)[i] + L.a[i] * (math.cos(t) * L.u[i] + math.sin(t) * L.w[i])
        rr = S[0] ** 2 + S[1] ** 2
        return S[2] + math.sqrt(L.b[i] ** 2 - rr) if rr <= L.b[i] ** 2 else -math.inf

    zs = []
    for i in range(3):
        ts = np.linspace(-math.pi, math.pi, 3601)
        vals = [reach(i, t) for t in ts]
        j = int(np.argmax(vals))
        lo, hi = ts[max(j - 1, 0)], ts[min(j + 1, len(ts) - 1)]
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(80):
            m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
            if reach(i, m1) < reach(i, m2):
                lo = m1
            else:
                hi = m2
        zs.append(max(vals[j], reach(i, 0.5 * (lo + hi))))
    return float(min(zs))


def _fmt(v: float) -> str:
    return repr(float(v))


def _gear_for(step_deg: float) -> float:
    """The one-stage gear ratio g with 200 full steps and 16 microsteps whose step angle
    360 / (3200 g) reads back to exactly ``step_deg``."""
    return preimage(lambda x: 360.0 / (200 * 16 * x), step_deg, 360.0 / (200 * 16 * step_deg))


def _step_back(step_deg: float) -> float:
    """The step angle :func:`parse` reads from the written gear ratio."""
    return 360.0 / (200 * 16 * _gear_for(step_deg))


def _text(p: dict, machine: Machine) -> str:
    head = ["# Klipper rotary_delta kinematics written by deltalib"
            + (f" for {machine.name}" if machine.name else ""),
            "# (pins, endstops, heaters and the rest of printer.cfg are yours to add)", "",
            "[printer]", "kinematics: rotary_delta",
            f"shoulder_radius: {_fmt(p['shoulder_radius'])}",
            f"shoulder_height: {_fmt(p['shoulder_height'])}"]
    if p["minimum_z_position"] != 0.0:
        head.append(f"minimum_z_position: {_fmt(p['minimum_z_position'])}")
    for k, st in enumerate(STEPPERS):
        head += ["", f"[{st}]", f"# one step = {p['step_deg'][k]:.10g} deg of arm rotation",
                 "microsteps: 16", "full_steps_per_rotation: 200",
                 f"gear_ratio: {_fmt(_gear_for(p['step_deg'][k]))}:1",
                 f"position_endstop: {_fmt(p['position_endstop'][k])}",
                 f"upper_arm_length: {_fmt(p['upper_arm_length'][k])}",
                 f"lower_arm_length: {_fmt(p['lower_arm_length'][k])}",
                 f"angle: {_fmt(p['angle'][k])}"]
    return "\n".join(head) + "\n"
