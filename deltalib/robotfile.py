"""Robot files: one physical robot (:class:`deltalib.robot.Robot`) as TOML.

A robot file has one table, ``[robot]``::

    [robot]
    unit = "mm"                    # mm, cm or m
    a = 399.863                    # every parameter: one number for the three legs ...
    b = [799.255, 799.21, 799.3]   # ... or three, the legs' own values (leg 1, 2, 3)
    R = 100.166
    r = 99.834
    theta0_deg = [0.12, -0.05, 0.0]

``a``, ``b``, ``R`` and ``r`` are required; every other parameter defaults to its nominal
value: ``phi_deg`` 0, 120, 240; ``h`` 0; ``tilt_radial_deg`` and ``tilt_vertical_deg`` 0;
``theta0_deg`` 0; ``psi_deg`` = phi's nominal; ``hp`` 0 (the names of
:data:`deltalib.robot.KEYS`; angles in degrees, lengths in ``unit``).  Optional keys:
``frame`` ("thesis", the default, "klipper", "smoothieware" or "trossen": the frame its
user types and reads, :mod:`deltalib.frames`), ``name`` and ``source`` (text: which robot,
and where its numbers come from).

An optional second table, ``[firmware]``, says what a firmware knows beyond the geometry
(:class:`deltalib.firmware.machine.Firmware`); its per-actuator values are in the
*firmware's own order* (Klipper's steppers a, b, c; Smoothieware's alpha, beta, gamma),
each one number for the three or three numbers::

    [robot]
    unit = "mm"
    frame = "klipper"
    ...

    [firmware]
    base_height = 412.9        # the base joints' plane above the machine's z = 0 (required
                               # in the klipper and smoothieware frames: Klipper's
                               # shoulder_height; Smoothieware's delta_z_offset -
                               # delta_tool_offset - delta_ee_offs)
    step_deg = 0.1125          # one actuator step, degrees of arm rotation (any frame)
    position_endstop = 252.0   # klipper: z at the build centre where each endstop triggers
    minimum_z_position = 0.0   # klipper
    mirror_xy = false          # smoothieware: delta_mirror_xy
    tool_offset = 30.5         # smoothieware: delta_tool_offset
    ee_offset = 15.0           # smoothieware: delta_ee_offs

``step_deg`` makes ``--eps-steps`` work with the robot; a key that does not belong to the
robot's frame is refused.  :func:`load_machine` reads both tables into a
:class:`~deltalib.firmware.machine.Machine`, :func:`load_robot` returns its robot.

A file that cannot be read, is not TOML, has an unknown table or key, a missing or bad
value, a negative length or legs that cannot assemble raises :class:`RobotFileError`, one
line naming the file, the table, the key and the value.  :func:`robot_toml` writes the same format,
each number with the digits that read back to the same double.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .config import ConfigError, read_toml
from .errors import DeltaError
from .robot import ANGLES, FRAMES, KEYS, PARAMETERS, UNITS, Robot, degrees

__all__ = ["RobotFileError", "load_robot", "load_machine", "robot_from_table", "machine_from_tables",
           "robot_toml", "machine_toml", "save_robot", "save_machine", "REQUIRED", "OPTIONAL"]

#: Keys a robot file must give, and the optional keys beside the parameters.
REQUIRED = ("a", "b", "R", "r")
OPTIONAL = ("unit", "frame", "name", "source")


class RobotFileError(DeltaError):
    """A robot file (or table) that cannot be read as a robot; the message names the file,
    the key and the value."""


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def robot_from_table(table, *, source: str = "robot table") -> Robot:
    """The robot of a ``[robot]`` table (a dict as :mod:`tomllib` reads it).  ``source``
    names it in errors (the file's name)."""
    if not isinstance(table, dict):
        raise RobotFileError(f"{source}: [robot] must be a table of parameters, got {table!r:.60}")
    known = set(KEYS.values()) | set(OPTIONAL)
    for key in table:
        if key not in known:
            hint = ""
            stem = key[:-4] if key.endswith("_deg") else key
            if stem in KEYS and KEYS[stem] != key:
                hint = f" (did you mean {KEYS[stem]}?)"
            elif f"{key}_deg" in known:
                hint = f" (angles are in degrees: {key}_deg)"
            raise RobotFileError(f"{source}: unknown key {key!r} in [robot]{hint}; known keys: "
                                 f"{', '.join(sorted(known))}")
    for key in REQUIRED:
        if key not in table:
            raise RobotFileError(f"{source}: [robot] is missing the required key {key!r} "
                                 f"(a, b, R and r are required)")
    for key in ("unit", "frame", "name", "source"):
        if key in table and not isinstance(table[key], str):
            raise RobotFileError(f"{source}: key {key} = {table[key]!r:.60} must be text")
    unit = table.get("unit")
    if unit is not None and unit not in UNITS:
        raise RobotFileError(f"{source}: key unit = {unit!r} must be one of {', '.join(UNITS)}")
    frame = table.get("frame", "thesis")
    if frame not in FRAMES:
        raise RobotFileError(f"{source}: key frame = {frame!r} must be one of {', '.join(FRAMES)}")
    kw = {}
    for p in PARAMETERS:
        key = KEYS[p]
        if key not in table:
            continue
        v = table[key]
        if isinstance(v, list):
            if len(v) != 3 or not all(_number(x) for x in v):
                raise RobotFileError(f"{source}: key {key} = {v!r:.80} must be a number or a list of "
                                     "three numbers (legs 1, 2, 3)")
            arr = np.array(v, dtype=float)
        elif _number(v):
            arr = np.full(3, float(v))
        else:
            raise RobotFileError(f"{source}: key {key} = {v!r:.80} must be a number or a list of three "
                                 "numbers (legs 1, 2, 3)")
        bad = ~np.isfinite(arr)
        if bad.any():
            raise RobotFileError(f"{source}: key {key} = {v!r:.80} is not finite")
        kw[p] = np.deg2rad(arr) if p in ANGLES else arr
    try:
        return Robot(**kw, unit=unit, frame=frame, _keys=KEYS)
    except DeltaError as exc:
        raise RobotFileError(f"{source}: {exc}") from None


def _read(path) -> tuple[dict, str]:
    name = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else path
    if not isinstance(name, str):
        raise RobotFileError(f"robot file name {path!r} must be a path")
    try:
        data = read_toml(name, what="robot file")
    except ConfigError as exc:
        raise RobotFileError(str(exc)) from None
    source = f"robot file {name!r}"
    unknown = sorted(set(data) - {"robot", "firmware"})
    if unknown:
        raise RobotFileError(f"{source}: unknown table or key {unknown[0]!r} (a robot file has the tables "
                             "[robot] and, optionally, [firmware])")
    if "robot" not in data:
        raise RobotFileError(f"{source} has no [robot] table")
    return data, source


def load_robot(path) -> Robot:
    """The robot of the TOML file ``path`` (see the module docstring; a ``[firmware]``
    table is checked too)."""
    return load_machine(path).robot


def load_machine(path):
    """The :class:`~deltalib.firmware.machine.Machine` of the TOML file ``path``: the robot,
    its frame and its ``[firmware]`` table (see the module docstring)."""
    data, source = _read(path)
    return machine_from_tables(data, source=source)


def _firmware_number(v, key, source, *, positive=False, three=False):
    """One number, or (``three``) one number or three, of the [firmware] table."""
    where = f"{source}: [firmware] key {key}"
    vals = v if (three and isinstance(v, list)) else [v]
    if three and isinstance(v, list) and len(v) != 3:
        raise RobotFileError(f"{where} = {v!r:.80} must be a number or three numbers (the firmware's "
                             "actuators, in its order)")
    out = []
    for x in vals:
        if not _number(x):
            raise RobotFileError(f"{where} = {v!r:.80} must be a number" + (" or three numbers" if three else ""))
        x = float(x)
        if not np.isfinite(x):
            raise RobotFileError(f"{where} = {v!r:.80} is not finite")
        if positive and not x > 0:
            raise RobotFileError(f"{where} = {v!r:.80} must be positive")
        out.append(x)
    if three:
        return tuple(out * 3) if len(out) == 1 else tuple(out)
    return out[0]


def machine_from_tables(data: dict, *, source: str = "robot file"):
    """The machine of a robot file's tables (``{"robot": ..., "firmware": ...}``)."""
    from .firmware.machine import FIRMWARE_KEYS, Firmware, Machine
    from .frames import Frame

    robot = robot_from_table(data["robot"], source=source)
    table = data.get("firmware", {})
    if not isinstance(table, dict):
        raise RobotFileError(f"{source}: [firmware] must be a table, got {table!r:.60}")
    frame_name = robot.frame
    for key in table:
        if key not in FIRMWARE_KEYS:
            raise RobotFileError(f"{source}: unknown key {key!r} in [firmware]; known keys: "
                                 f"{', '.join(FIRMWARE_KEYS)}")
        frames = FIRMWARE_KEYS[key]
        if frames is not None and frame_name not in frames:
            raise RobotFileError(f"{source}: [firmware] key {key} belongs to the {' and '.join(frames)} "
                                 f"frame{'s' if len(frames) > 1 else ''}, and the robot's frame is "
                                 f"{frame_name!r}")
    if frame_name in ("klipper", "smoothieware") and "base_height" not in table:
        raise RobotFileError(f"{source}: [firmware] is missing the key base_height, the base joints' plane "
                             f"above the machine's z = 0 (a robot in the {frame_name} frame needs it)")
    height = _firmware_number(table["base_height"], "base_height", source) if "base_height" in table else 0.0
    mirror = table.get("mirror_xy", False)
    if not isinstance(mirror, bool):
        raise RobotFileError(f"{source}: [firmware] key mirror_xy = {mirror!r:.60} must be true or false")
    steps = None
    if "step_deg" in table:
        steps = _firmware_number(table["step_deg"], "step_deg", source, positive=True, three=True)
        if max(steps) >= 90.0:
            raise RobotFileError(f"{source}: [firmware] key step_deg = {table['step_deg']!r:.60} must be "
                                 "below 90 degrees (one step of an actuator)")
    pe = (_firmware_number(table["position_endstop"], "position_endstop", source, three=True)
          if "position_endstop" in table else None)
    fw = Firmware(step_deg=steps, position_endstop=pe,
                  minimum_z_position=(_firmware_number(table["minimum_z_position"], "minimum_z_position", source)
                                      if "minimum_z_position" in table else None),
                  tool_offset=(_firmware_number(table["tool_offset"], "tool_offset", source)
                               if "tool_offset" in table else None),
                  ee_offset=(_firmware_number(table["ee_offset"], "ee_offset", source)
                             if "ee_offset" in table else None))
    try:
        frame = Frame.make(frame_name, height, mirror)
    except DeltaError as exc:
        raise RobotFileError(f"{source}: [firmware] {exc}") from None
    rt = data["robot"]
    return Machine(robot, frame, fw, name=rt.get("name"), source=rt.get("source"))


def robot_toml(robot: Robot, *, name: str | None = None, source: str | None = None) -> str:
    """The robot as a robot file's text (:func:`load_robot` reads it back to an equal robot)."""
    lines = ["[robot]"]
    if name:
        lines.append(f"name = {_quote(name)}")
    if source:
        lines.append(f"source = {_quote(source)}")
    if robot.unit:
        lines.append(f'unit = "{robot.unit}"')
    if robot.frame != "thesis":
        lines.append(f'frame = "{robot.frame}"')
    nominal = Robot.nominal(robot.drawing)
    for p in PARAMETERS:
        values = getattr(robot, p)
        if p not in REQUIRED and np.array_equal(values, getattr(nominal, p)):
            continue  # the default
        # repr: the shortest decimal that reads back to the same double (an angle: whose
        # radians do, robot.degrees)
        shown = [repr(degrees(v) if p in ANGLES else float(v)) for v in values]
        text = shown[0] if len(set(shown)) == 1 else f"[{', '.join(shown)}]"
        lines.append(f"{KEYS[p]} = {text}")
    return "\n".join(lines) + "\n"


def machine_toml(machine) -> str:
    """A machine as a robot file's text: ``[robot]`` and, when there is anything to say,
    ``[firmware]`` (:func:`load_machine` reads it back to the same machine)."""
    text = robot_toml(machine.robot, name=machine.name, source=machine.source)
    fw, fr = machine.firmware, machine.frame
    lines = []
    if fr.name in ("klipper", "smoothieware"):
        lines.append(f"base_height = {float(fr.height)!r}")
    if fr.mirror_xy:
        lines.append("mirror_xy = true")
    for key in ("step_deg", "position_endstop"):
        v = getattr(fw, key)
        if v is not None:
            shown = [repr(float(x)) for x in v]
            lines.append(f"{key} = {shown[0] if len(set(shown)) == 1 else '[' + ', '.join(shown) + ']'}")
    for key in ("minimum_z_position", "tool_offset", "ee_offset"):
        v = getattr(fw, key)
        if v is not None:
            lines.append(f"{key} = {float(v)!r}")
    if lines:
        text += "\n[firmware]\n" + "\n".join(lines) + "\n"
    return text


def save_machine(machine, path) -> None:
    """Write :func:`machine_toml` to ``path`` atomically (as :func:`save_robot`)."""
    _write_atomic(Path(path), machine_toml(machine))


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def save_robot(robot: Robot, path, **kw) -> None:
    """Write :func:`robot_toml` to ``path`` atomically (a temporary file in the same folder,
    then renamed over it), so that a reader never sees half a file."""
    _write_atomic(Path(path), robot_toml(robot, **kw))


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
