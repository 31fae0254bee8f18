"""A machine: a robot as built (:class:`~deltalib.robot.Robot`, thesis frame inside), the
frame its user types and reads (:class:`~deltalib.frames.Frame`) and what its firmware
knows beyond the geometry (:class:`Firmware`: the step angle, the endstops).

Robot files carry the last two in the ``[robot]`` key ``frame`` and an optional
``[firmware]`` table (:mod:`deltalib.robotfile`); a firmware configuration is read into a
machine by :mod:`deltalib.firmware.klipper` and :mod:`deltalib.firmware.smoothieware`, and
a preset (:mod:`deltalib.presets`) is one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import DeltaError
from ..frames import Frame
from ..robot import Robot

__all__ = ["Machine", "Firmware", "FirmwareError", "UNIT_MM", "FIRMWARE_KEYS", "preimage"]

#: Millimetres per unit of a robot.
UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}

#: The ``[firmware]`` keys of a robot file, and the frames each belongs to (None: any).
FIRMWARE_KEYS = {
    "base_height": ("klipper", "smoothieware"),
    "step_deg": None,
    "position_endstop": ("klipper",),
    "minimum_z_position": ("klipper",),
    "mirror_xy": ("smoothieware",),
    "tool_offset": ("smoothieware",),
    "ee_offset": ("smoothieware",),
}


class FirmwareError(DeltaError):
    """A firmware configuration (or a robot file's ``[firmware]`` table) that cannot be
    read as a machine; the message names the file, the section and the key."""


@dataclass(frozen=True)
class Firmware:
    """What a firmware needs beyond the geometry, per actuator in the *firmware's own
    order* (Klipper's steppers a, b, c; Smoothieware's alpha, beta, gamma).

    ``step_deg``: the actuator's resolution, one step in degrees of arm rotation (a full
    step divided by the microsteps and the gear ratio), three values or None;
    ``position_endstop``: Klipper's z at the build centre where each endstop triggers
    (mm), three values or None; ``minimum_z_position``: Klipper's lowest z (mm) or None;
    ``tool_offset``, ``ee_offset``: Smoothieware's ``delta_tool_offset`` and
    ``delta_ee_offs`` (mm), which with ``delta_z_offset`` make the frame's height."""

    step_deg: tuple | None = None
    position_endstop: tuple | None = None
    minimum_z_position: float | None = None
    tool_offset: float | None = None
    ee_offset: float | None = None

    def as_dict(self) -> dict:
        out = {}
        for k in ("step_deg", "position_endstop", "minimum_z_position", "tool_offset", "ee_offset"):
            v = getattr(self, k)
            if v is not None:
                out[k] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Machine:
    """A robot in its machine's frame, with its firmware's data (see the module).

    ``robot.frame`` is ``frame.name``; ``name`` and ``source`` say which machine and where
    its numbers come from; ``notes``: what the reader of a configuration assumed (defaults
    taken, conventions chosen), one line each."""

    robot: Robot
    frame: Frame = Frame()
    firmware: Firmware = field(default_factory=Firmware)
    name: str | None = None
    source: str | None = None
    notes: tuple = ()

    def __post_init__(self):
        if not isinstance(self.robot, Robot):
            raise FirmwareError(f"a machine needs a Robot, got {type(self.robot).__name__}")
        if self.robot.frame != self.frame.name:
            raise FirmwareError(f"the robot states frame {self.robot.frame!r} but the machine's frame "
                                f"is {self.frame.name!r}")

    @property
    def step_deg(self) -> float | None:
        """The largest of the actuators' step angles, degrees (None when not known): the
        resolution one step of error means (``--eps-steps``)."""
        s = self.firmware.step_deg
        return None if s is None else float(max(s))

    def replace(self, **changes) -> "Machine":
        return replace(self, **changes)

    def same_as(self, other: "Machine") -> bool:
        """Same robot, frame and firmware data (names, sources and notes aside)."""
        return (isinstance(other, Machine) and self.robot == other.robot and self.frame == other.frame
                and self.firmware == other.firmware)

    def as_dict(self) -> dict:
        """JSON-ready: the frame (name, height, mirror_xy, actuators) and the firmware data."""
        fr = {"name": self.frame.name, "height": self.frame.height, "actuators": list(self.frame.actuators),
              "legs_of_actuators": [self.frame.order.index(k) + 1 for k in range(3)]}
        if self.frame.mirror_xy:
            fr["mirror_xy"] = True
        out = {"frame": fr, "firmware": self.firmware.as_dict(),
               "home": [float(v) for v in self.frame.from_thesis(self.robot.home)]}
        if self.step_deg is not None:
            out["step_deg"] = self.step_deg
        for k in ("name", "source"):
            if getattr(self, k):
                out[k] = getattr(self, k)
        return out


def preimage(fn, target: float, guess: float, *, ulps: int = 64) -> float:
    """A double x near ``guess`` with ``fn(x) == target`` exactly (searching ``ulps`` units
    in the last place either side), so that a value written by an export reads back to
    the very double it came from; the nearest candidate when none is exact."""
    best, best_err = guess, abs(fn(guess) - target)
    if best_err == 0.0:
        return guess
    lo = hi = guess
    for _ in range(ulps):
        lo = math.nextafter(lo, -math.inf)
        hi = math.nextafter(hi, math.inf)
        for x in (lo, hi):
            e = abs(fn(x) - target)
            if e == 0.0:
                return x
            if e < best_err:
                best, best_err = x, e
    return best


def in_mm(robot: Robot, what: str) -> tuple[Robot, float]:
    """The robot with its lengths in mm and the factor used (firmware speaks mm); a robot
    whose unit is not stated is refused, naming ``what`` wanted it."""
    if robot.unit is None:
        raise FirmwareError(f"{what} needs the robot's unit of length (firmware speaks mm): the robot "
                            "states none; add unit = \"mm\" (or cm, m) to its [robot] table")
    k = UNIT_MM[robot.unit]
    if k == 1.0:
        return robot, k
    v = {p: getattr(robot, p) for p in ("R", "phi", "h", "tilt_radial", "tilt_vertical", "a", "theta0",
                                        "b", "r", "psi", "hp")}
    for p in ("R", "h", "a", "b", "r", "hp"):
        v[p] = np.asarray(v[p]) * k
    return Robot(**v, unit="mm", frame=robot.frame), k
