"""Smoothieware's rotary delta arm solution: configurations in and out.

**What the configuration says** (src/modules/robot/arm_solutions/RotaryDeltaSolution.cpp,
the arm solution of the Trossen Robotics delta robot tutorial; Smoothieware's v1 config
syntax, ``key value  # comment``):

* ``arm_solution rotary_delta``;
* ``delta_f`` the side of the base joints' equilateral triangle and ``delta_e`` the
  effector joints' (the joints sit at the sides' midpoints, at the triangles' inradii:
  the source's ``y1 = -f tan 30 / 2`` and ``y0 -= e tan 30 / 2``), ``delta_rf`` the upper
  arm ("servo horn"), ``delta_re`` the rod ("carbon rod");
* ``delta_z_offset`` the actuators' plane above the bed, ``delta_ee_offs`` the joints'
  plane above the effector's bottom, ``delta_tool_offset`` (``tool_offset`` in older
  versions) the tool below that: the kinematics run at
  ``z + z_calc_offset``, ``z_calc_offset = -(delta_z_offset - delta_tool_offset -
  delta_ee_offs)``, so the base joints' plane is at ``delta_z_offset - delta_tool_offset -
  delta_ee_offs`` in the firmware's z (up, the bed at 0);
* ``delta_mirror_xy`` (in later versions): the kinematics see (-x, -y);
* actuator alpha on the -y axis, beta and gamma at +-120 degrees from it (30 and 150
  degrees about z), each angle zero horizontal and positive down (``z1 = -rf sin theta1``);
* ``alpha_steps_per_mm``, ``beta_steps_per_mm``, ``gamma_steps_per_mm``: for a rotary
  delta the actuators' units are degrees, so these are steps per degree.

Every key has a default in the source (delta_e 131.636, delta_f 190.526, delta_re 270,
delta_rf 90, delta_z_offset 290.7, delta_ee_offs 15, tool offset 30.5: the FirePick
Delta's); a key the configuration does not give takes it, and the import says so.

**Conversion** (frame ``smoothieware``, :mod:`deltalib.frames`): ``R = delta_f /
sqrt(12)``, ``r = delta_e / sqrt(12)``, ``a = delta_rf``, ``b = delta_re``, legs 1, 2, 3
= alpha, beta, gamma at phi = psi = 0, 120, 240 degrees, theta = the actuator's angle,
the frame's height = ``delta_z_offset - delta_tool_offset - delta_ee_offs``, the step
angle ``1 / steps_per_mm`` degrees.  The inverse: ``delta_f = sqrt(12) R``, ``delta_e =
sqrt(12) r``.

**What Smoothieware cannot express**: anything per leg (one e, f, re, rf), legs off 0,
120, 240 degrees, axis tilts, base heights, zero offsets; :func:`export` writes the
nearest member of the family (:mod:`deltalib.firmware.fit`) and says what it misses by.

(The forward kinematics of the older v1 source adds ``z_calc_offset`` where its inverse
subtracts it; the later source subtracts in both, as the inverse kinematics that drive
the motors do, and so does this module.)
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DeltaError
from ..frames import Frame
from ..geometry import PHI
from ..robot import Robot
from . import fit as _fit
from .configtext import check_text, number, read_text
from .machine import Firmware, FirmwareError, Machine, in_mm, preimage

__all__ = ["parse", "read", "lines", "export", "machine_from_triangles", "DEFAULTS", "KEYS",
           "SQRT12"]

SQRT12 = math.sqrt(12.0)
FRAME_NAME = "smoothieware"
#: The source's defaults (the FirePick Delta), mm.
DEFAULTS = {"delta_e": 131.636, "delta_f": 190.526, "delta_re": 270.0, "delta_rf": 90.0,
            "delta_z_offset": 290.7, "delta_ee_offs": 15.0, "delta_tool_offset": 30.5}
STEP_KEYS = ("alpha_steps_per_mm", "beta_steps_per_mm", "gamma_steps_per_mm")
#: The keys this module reads.
KEYS = ("arm_solution",) + tuple(DEFAULTS) + ("tool_offset", "delta_mirror_xy") + STEP_KEYS
_POSITIVE = ("delta_e", "delta_f", "delta_re", "delta_rf")


def lines(text: str, source: str = "smoothieware config") -> dict:
    """The ``key value`` lines of a Smoothieware configuration: ``{key: (value, line)}``
    (comments from ``#``; only the first word after the key is its value).  A key this
    module reads given twice is refused, naming both lines."""
    text = check_text(text, source)
    out: dict = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 1)
        key = parts[0]
        value = parts[1].split()[0] if len(parts) > 1 else ""
        if key in out and key in KEYS:
            raise FirmwareError(f"{source}: key {key} is given twice (lines {out[key][1]} and {n})")
        out.setdefault(key, (value, n))
    return out


def read(path) -> Machine:
    """The machine of the Smoothieware configuration file ``path`` (:func:`parse`)."""
    text, source = read_text(path, "smoothieware config")
    return parse(text, source=source)


def parse(text, *, source: str = "smoothieware config") -> Machine:
    """The machine of a Smoothieware rotary delta configuration's text (see the module).
    A configuration that is not a rotary delta, a bad value (a non-positive length, a word
    where a number goes), a key given twice or text that is not text raises
    :class:`FirmwareError`, one line naming the source, the key and its line."""
    kv = lines(text, source)
    if "arm_solution" not in kv:
        raise FirmwareError(f"{source} has no arm_solution line: a Smoothieware configuration names its "
                            "arm solution there (arm_solution rotary_delta)")
    sol, line = kv["arm_solution"]
    if sol != "rotary_delta":
        raise FirmwareError(f"{source}: arm_solution = {sol!r:.40} (line {line}) is not rotary_delta; this "
                            "reads Smoothieware's rotary delta configurations only")
    if "tool_offset" in kv and "delta_tool_offset" in kv:
        raise FirmwareError(f"{source} gives both delta_tool_offset (line {kv['delta_tool_offset'][1]}) and "
                            f"its older name tool_offset (line {kv['tool_offset'][1]}): give one")
    if "tool_offset" in kv:
        kv["delta_tool_offset"] = kv["tool_offset"]
    val, notes = {}, []
    for key, default in DEFAULTS.items():
        if key in kv:
            v, ln = kv[key]
            val[key] = number(v, f"{source}: key {key} (line {ln})", positive=key in _POSITIVE)
        else:
            val[key] = default
            notes.append(f"{key} not given: Smoothieware's default {default:g} mm")
    mirror = False
    if "delta_mirror_xy" in kv:
        v, ln = kv["delta_mirror_xy"]
        if v.lower() in ("true", "1", "yes"):
            mirror = True
        elif v.lower() not in ("false", "0", "no"):
            raise FirmwareError(f"{source}: key delta_mirror_xy = {v!r:.40} (line {ln}) must be true or false")
    given = [k for k in STEP_KEYS if k in kv]
    steps = None
    if given and len(given) < 3:
        missing = [k for k in STEP_KEYS if k not in kv][0]
        raise FirmwareError(f"{source} is missing the key {missing} (the other actuators state their steps "
                            "per degree)")
    if given:
        steps = tuple(1.0 / number(kv[k][0], f"{source}: key {k} (line {kv[k][1]})", positive=True)
                      for k in STEP_KEYS)
    else:
        notes.append("no alpha/beta/gamma_steps_per_mm: the step angle is not known")
    height = val["delta_z_offset"] - val["delta_tool_offset"] - val["delta_ee_offs"]
    return machine_from_triangles(
        e=val["delta_e"], f=val["delta_f"], re=val["delta_re"], rf=val["delta_rf"], frame=FRAME_NAME,
        height=height, mirror_xy=mirror, step_deg=steps, tool_offset=val["delta_tool_offset"],
        ee_offset=val["delta_ee_offs"], source=source, notes=tuple(notes))


def machine_from_triangles(*, e, f, re, rf, frame: str = FRAME_NAME, height: float = 0.0,
                           mirror_xy: bool = False, step_deg=None, tool_offset=None, ee_offset=None,
                           source=None, name=None, notes=()) -> Machine:
    """The machine of the Trossen tutorial's geometry (triangle sides e, f, arm rf, rod re,
    mm) in ``frame`` ("smoothieware" or "trossen"): R = f / sqrt(12), r = e / sqrt(12)."""
    fr = Frame.make(frame, height, mirror_xy)
    try:
        robot = Robot(R=f / SQRT12, r=e / SQRT12, a=rf, b=re, unit="mm", frame=frame)
    except DeltaError as exc:
        raise FirmwareError(f"{source or 'config'}: {exc}") from None
    fw = Firmware(step_deg=None if step_deg is None else tuple(float(s) for s in step_deg),
                  tool_offset=None if tool_offset is None else float(tool_offset),
                  ee_offset=None if ee_offset is None else float(ee_offset))
    return Machine(robot, fr, fw, name=name, source=source, notes=tuple(notes))


# ---------------------------------------------------------------------- export
def inexpressible(robot: Robot, rel: float = 1e-12) -> list:
    """What of the robot Smoothieware's rotary delta cannot express (empty: its family):
    three identical legs at 0, 120, 240 degrees, D_i = d u_i + dz z, no zero offsets."""
    L = robot.legs
    D = L.A - L.c
    size = float(np.max(robot.a + robot.b))
    out = []
    nominal_u = np.stack([np.cos(PHI), np.sin(PHI), np.zeros(3)], axis=1)
    turn = np.degrees(np.max(np.abs(np.angle(np.exp(1j * (np.arctan2(L.u[:, 1], L.u[:, 0]) - PHI))))))
    if np.max(np.abs(L.u - nominal_u)) > rel:
        out.append(f"legs off the nominal 0, 120, 240 degrees (arm planes turned by up to {turn:.4g} deg)")
    tilt = np.degrees(np.max(np.abs(robot.tilt_radial)))
    if np.max(np.abs(L.w - [0.0, 0.0, 1.0])) > rel:
        out.append(f"axis tilts (up to {tilt:.4g} deg about the radial direction)")
    along = np.einsum("ij,ij->i", D, L.u)
    side = np.einsum("ij,ij->i", D, L.f)
    if np.max(np.abs(side)) > rel * size:
        out.append(f"joints off their arm's plane (by up to {np.max(np.abs(side)):.4g} mm)")
    for name, v in (("radii R - r", along), ("upper arms a", robot.a), ("rods b", robot.b)):
        if np.ptp(v) > rel * size:
            out.append(f"per-leg {name} ({', '.join(f'{x:.6g}' for x in v)})")
    if np.ptp(D[:, 2]) > rel * size:
        out.append(f"per-leg base heights (h - hp = {', '.join(f'{x:.6g}' for x in D[:, 2])})")
    if np.any(robot.theta0 != 0.0):
        out.append(f"zero offsets (theta0 up to {np.degrees(np.max(np.abs(robot.theta0))):.4g} deg)")
    return out


def _family(robot: Robot, p) -> Robot:
    r = float(robot.r[0]) if np.ptp(robot.r) == 0.0 else float(np.mean(robot.r))
    return Robot(R=p[0] + r, r=r, h=p[1], a=p[2], b=p[3], unit="mm", frame=robot.frame)


def export(machine: Machine, *, z_offset: float | None = None):
    """Smoothieware's rotary delta keys for a machine (see the module), as a
    :class:`deltalib.firmware.klipper.Export`: the exact
    configuration in the family, else the nearest member with what it misses by.  The
    frame's height is the machine's own when it has a bed (Klipper's or Smoothieware's
    frame), else from ``z_offset`` (``delta_z_offset``) or the bed at the lowest point the
    effector reaches on the axis."""
    from .klipper import Export, _height

    rob, k = in_mm(machine.robot, "export to Smoothieware")
    notes: list = []
    fw = machine.firmware
    tool = fw.tool_offset if machine.frame.name == FRAME_NAME and fw.tool_offset is not None else 0.0
    ee = fw.ee_offset if machine.frame.name == FRAME_NAME and fw.ee_offset is not None else 0.0
    given = None if z_offset is None else float(z_offset) - tool - ee
    height = _height(machine, k, rob, given, notes, "delta_z_offset")
    mirror = machine.frame.mirror_xy
    fr = Frame.make(FRAME_NAME, height, mirror)
    steps = None
    if fw.step_deg is not None:
        steps = tuple(fr.actuators_from_legs(machine.frame.legs_from_actuators(fw.step_deg)))
    rob = rob.replace(frame=FRAME_NAME)
    problems = inexpressible(rob)
    if not problems:
        best, exact = rob, True
        e1, npts = (0.0, 0.0), 0
    else:
        sample = _fit.sample_poses(rob)
        L = rob.legs
        D = L.A - L.c
        p0 = np.array([float(np.mean(np.einsum("ij,ij->i", D, L.u))), float(np.mean(D[:, 2])),
                       float(np.mean(rob.a)), float(np.mean(rob.b))])
        size = float(np.max(rob.a + rob.b))
        p, best = _fit.fit(lambda q: _family(rob, q), p0, sample, [size] * 4)
        e0 = _fit.controller_error(rob, _family(rob, p0), sample)
        e1 = _fit.controller_error(rob, best, sample)
        if not e1[0] <= e0[0]:
            best, e1 = _family(rob, p0), e0
        exact, npts = False, len(sample.points)
        notes.append(f"Smoothieware's rotary delta cannot express this robot's {'; '.join(problems)}")
        notes.append(f"wrote the nearest Smoothieware configuration (least squares over {npts} workspace poses "
                     "with chapter 6's singularity margins, type I >= 0.1 and type II >= 0.3): Smoothieware "
                     f"driving the robot with it misses by up to {e1[0]:.4g} mm (rms {e1[1]:.4g} mm) over those "
                     f"poses; the plain projection would miss by {e0[0]:.4g} mm")
    keys = _keys(best, height, mirror, steps, tool, ee)
    out = parse(_text(keys, machine), source=machine.source or "export")
    out = out.replace(name=machine.name, notes=())
    return Export(_text(keys, machine), exact, tuple(notes), e1[0], e1[1], npts, out)


def _keys(robot: Robot, height: float, mirror: bool, steps, tool: float, ee: float) -> dict:
    L = robot.legs
    D = L.A - L.c
    dz = float(np.mean(D[:, 2]))
    if np.ptp(robot.R) == 0.0 and np.ptp(robot.r) == 0.0:
        R, r = float(robot.R[0]), float(robot.r[0])
    else:
        r = float(np.mean(robot.r))
        R = float(np.mean(np.einsum("ij,ij->i", D, L.u))) + r
    f = preimage(lambda x: x / SQRT12, R, R * SQRT12)
    e = preimage(lambda x: x / SQRT12, r, r * SQRT12)
    sh = height - dz
    zo = preimage(lambda x: x - tool - ee, sh, sh + tool + ee)
    out = {"delta_e": e, "delta_f": f, "delta_re": float(robot.b[0]), "delta_rf": float(robot.a[0]),
           "delta_z_offset": zo, "delta_ee_offs": ee, "delta_tool_offset": tool}
    if mirror:
        out["delta_mirror_xy"] = "true"
    if steps is not None:
        for key, s in zip(STEP_KEYS, steps):
            out[key] = preimage(lambda x: 1.0 / x, s, 1.0 / s)
    return out


def _text(keys: dict, machine: Machine) -> str:
    out = ["# Smoothieware rotary delta arm solution written by deltalib"
           + (f" for {machine.name}" if machine.name else ""),
           "# (the rest of the config is yours; alpha/beta/gamma_steps_per_mm are steps per degree)",
           f"{'arm_solution':<30} rotary_delta"]
    for k, v in keys.items():
        out.append(f"{k:<30} {v if isinstance(v, str) else repr(float(v))}")
    return "\n".join(out) + "\n"

