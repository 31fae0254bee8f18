"""Frames: points, directions and actuated angles between the thesis frame and a machine's.

The library computes in the thesis frame (``CONVENTIONS.md``): origin O at the centre of
the base joints' plane, z positive downwards (towards the end-effector), leg i at
phi_i = 0, 120, 240 degrees, the actuated angle theta_i measured from the outward
horizontal, positive downwards.  A robot imported from firmware keeps its firmware's frame
for what its user types and reads (:attr:`deltalib.robot.Robot.frame`); a :class:`Frame`
converts.

Each firmware frame is the thesis frame turned about the vertical by a quarter turn (so
that every axis of one frame is an axis of the other: a box stays a box, a per-axis error
stays a per-axis error), its z axis flipped and shifted by the frame's ``height`` (the z
of the base joints' plane in the machine's frame), its arms' angles possibly counted the
other way, and its legs possibly in another order:

``thesis``
    identity (``height`` 0).
``klipper``
    Klipper's ``rotary_delta`` (klippy/kinematics/rotary_delta.py): mm, z up from the bed,
    steppers a, b, c at ``angle`` 30, 150, 270 degrees by default, each arm angle zero
    horizontal and positive *up*.  A stepper at ``angle`` alpha is the thesis leg at
    phi = alpha + 90 degrees: c (270) is leg 1 (0), a (30) is leg 2 (120), b (150) is leg
    3 (240).  With (x, y, z) Klipper's and (X, Y, Z) the thesis's::

        X = -y,  Y = x,  Z = height - z,     theta_leg = -s_stepper,

    ``height`` = Klipper's ``shoulder_height`` (the shoulders above the bed, minus the
    effector's tool height: the point Klipper moves is in the plane of the effector
    joints, as the thesis's P is).
``smoothieware``
    Smoothieware's rotary delta (RotaryDeltaSolution.cpp, the arm solution of the Trossen
    Robotics tutorial): mm, z up, actuators alpha, beta, gamma at 270, 30, 150 degrees
    (alpha on the -y axis), arm angles positive *down*, as the thesis's.  Alpha, beta,
    gamma are legs 1, 2, 3::

        X = -y,  Y = x,  Z = height - z,     theta_leg = theta_actuator,

    ``height`` = ``delta_z_offset - delta_tool_offset - delta_ee_offs`` (the actuators'
    plane above the bed, less the tool and the effector below the joints' plane).  With
    ``mirror_xy`` (``delta_mirror_xy``), the firmware's (x, y) are the kinematics' (-x, -y):
    ``X = y, Y = -x``.
``trossen``
    the frame of the Trossen Robotics tutorial and of the Delta X firmware
    (DeltaKinematics.cpp): as ``smoothieware`` with the origin in the base joints' plane
    (``height`` 0: z is negative below the base).

Every conversion is exact in floating point (a quarter turn swaps and negates
coordinates); only the z shift rounds, once.  Lengths are in the robot's unit, angles in
radians unless a name says degrees.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .errors import InputError

__all__ = ["Frame", "FRAME_NAMES", "THESIS", "frame"]

#: The frames a robot may be stated in (:data:`deltalib.robot.FRAMES` lists the same).
FRAME_NAMES = ("thesis", "klipper", "smoothieware", "trossen")

# per frame: the quarter turns q (thesis xy = Rot(q * 90 deg) machine xy), the sign of
# the arm angles (theta_thesis = sign * theta_machine), the machine's actuator of each
# thesis leg, whether z is flipped, the actuators' names
_SPEC = {
    "thesis": (0, 1.0, (0, 1, 2), False, ("1", "2", "3")),
    "klipper": (1, -1.0, (2, 0, 1), True, ("a", "b", "c")),
    "smoothieware": (1, 1.0, (0, 1, 2), True, ("alpha", "beta", "gamma")),
    "trossen": (1, 1.0, (0, 1, 2), True, ("1", "2", "3")),
}
_AXES = ("x", "y", "z")


def _turn(xy0, xy1, q: int):
    """Rotate (x, y) by q quarter turns (exact)."""
    q %= 4
    if q == 0:
        return xy0, xy1
    if q == 1:
        return -xy1, xy0
    if q == 2:
        return -xy0, -xy1
    return xy1, -xy0


class Frame(NamedTuple):
    """The frame a robot's user types and reads (see the module).

    ``name``: one of :data:`FRAME_NAMES`; ``height``: the z of the base joints' plane in
    the machine's frame, the robot's unit (0 for ``thesis`` and ``trossen``);
    ``mirror_xy``: Smoothieware's ``delta_mirror_xy``."""

    name: str = "thesis"
    height: float = 0.0
    mirror_xy: bool = False

    @classmethod
    def make(cls, name: str = "thesis", height: float = 0.0, mirror_xy: bool = False) -> "Frame":
        """A validated frame (:class:`~deltalib.errors.InputError` naming the bad value)."""
        if name not in _SPEC:
            raise InputError(f"frame {name!r}: choose one of {', '.join(FRAME_NAMES)}")
        if isinstance(height, bool) or not isinstance(height, (int, float, np.floating, np.integer)) \
                or not math.isfinite(float(height)):
            raise InputError(f"frame height = {height!r} must be a finite number (the base joints' "
                             "plane in the machine's frame)")
        if name in ("thesis", "trossen") and float(height) != 0.0:
            raise InputError(f"the {name} frame has its origin in the base joints' plane: height = "
                             f"{float(height):g} must be 0")
        if mirror_xy and name != "smoothieware":
            raise InputError(f"mirror_xy is Smoothieware's delta_mirror_xy; the {name} frame has none")
        return cls(name, float(height), bool(mirror_xy))

    # ------------------------------------------------------------------ properties
    @property
    def is_thesis(self) -> bool:
        return self.name == "thesis"

    @property
    def quarter_turns(self) -> int:
        """q: thesis (X, Y) = Rot(q * 90 degrees) of the machine's (x, y)."""
        q = _SPEC[self.name][0]
        return q + 2 if self.mirror_xy else q

    @property
    def angle_sign(self) -> float:
        """theta_thesis = angle_sign * theta_machine (-1: the machine's angles count up)."""
        return _SPEC[self.name][1]

    @property
    def order(self) -> tuple:
        """``order[i]``: the machine's actuator (0, 1, 2 in its own order) of thesis leg i."""
        return _SPEC[self.name][2]

    @property
    def actuators(self) -> tuple:
        """The machine's names of its three actuators, in its own order."""
        return _SPEC[self.name][4]

    @property
    def axis_swap(self) -> bool:
        """Whether the machine's x axis is the thesis's y axis (an odd number of quarter turns)."""
        return self.quarter_turns % 2 == 1

    def leg_angle_deg(self, machine_angle_deg: float) -> float:
        """phi of the thesis leg whose actuator stands at ``machine_angle_deg`` about the
        machine's z axis (degrees, in [0, 360))."""
        return (float(machine_angle_deg) + 90.0 * self.quarter_turns) % 360.0

    def machine_angle_deg(self, phi_deg: float) -> float:
        """The inverse of :meth:`leg_angle_deg` (degrees, in [0, 360))."""
        return (float(phi_deg) - 90.0 * self.quarter_turns) % 360.0

    # ------------------------------------------------------------------ points
    def to_thesis(self, points) -> np.ndarray:
        """Points (..., 3) of the machine's frame in the thesis frame."""
        P = np.asarray(points, float)
        if self.is_thesis:
            return P.copy()
        X, Y = _turn(P[..., 0], P[..., 1], self.quarter_turns)
        return np.stack([X, Y, self.height - P[..., 2]], axis=-1)

    def from_thesis(self, points) -> np.ndarray:
        """Points (..., 3) of the thesis frame in the machine's frame."""
        P = np.asarray(points, float)
        if self.is_thesis:
            return P.copy()
        x, y = _turn(P[..., 0], P[..., 1], -self.quarter_turns)
        return np.stack([x + 0.0, y + 0.0, self.height - P[..., 2]], axis=-1)  # no -0.0

    def vector_to_thesis(self, v) -> np.ndarray:
        """Displacements (..., 3) (no origin shift) into the thesis frame."""
        V = np.asarray(v, float)
        if self.is_thesis:
            return V.copy()
        X, Y = _turn(V[..., 0], V[..., 1], self.quarter_turns)
        return np.stack([X, Y, -V[..., 2]], axis=-1)

    def vector_from_thesis(self, v) -> np.ndarray:
        """Displacements (..., 3) of the thesis frame in the machine's frame."""
        V = np.asarray(v, float)
        if self.is_thesis:
            return V.copy()
        x, y = _turn(V[..., 0], V[..., 1], -self.quarter_turns)
        return np.stack([x + 0.0, y + 0.0, 0.0 - V[..., 2]], axis=-1)

    # ------------------------------------------------------------------ per-axis triples
    def axes_to_thesis(self, triple):
        """A per-axis triple of magnitudes (box edges, accuracy targets, grid counts, the
        largest errors dx, dy, dz) of the machine's axes, ordered as the thesis's axes."""
        t = list(triple)
        return [t[1], t[0], t[2]] if self.axis_swap else t

    def axes_from_thesis(self, triple):
        """The inverse of :meth:`axes_to_thesis` (a swap is its own inverse)."""
        return self.axes_to_thesis(triple)

    def axis_name(self, thesis_axis: str) -> str:
        """The machine's name of a thesis axis ("x", "y" or "z")."""
        if self.axis_swap and thesis_axis in ("x", "y"):
            return "y" if thesis_axis == "x" else "x"
        return thesis_axis

    def relabel(self, text: str) -> str:
        """A thesis-frame message with its axis names (``the x target``, ``largest y
        error``, a leading ``x:``) written as the machine's."""
        if not self.axis_swap or not text:
            return text
        import re

        def swap(m):
            return m.group(1) + self.axis_name(m.group(2)) + m.group(3)
        text = re.sub(r"(^|\bthe |\blargest )([xy])(\b(?: target| error|:))", swap, text)
        return text

    # ------------------------------------------------------------------ actuated angles
    def angles_to_thesis(self, theta) -> np.ndarray:
        """Actuated angles (..., 3) in the machine's order and sign -> the thesis legs'
        (radians or degrees alike: no offset is added)."""
        T = np.asarray(theta, float)
        if self.is_thesis:
            return T.copy()
        return self.angle_sign * T[..., list(self.order)]

    def angles_from_thesis(self, theta) -> np.ndarray:
        """The thesis legs' actuated angles (..., 3) in the machine's order and sign."""
        T = np.asarray(theta, float)
        if self.is_thesis:
            return T.copy()
        out = np.empty_like(T)
        for leg, actuator in enumerate(self.order):
            out[..., actuator] = self.angle_sign * T[..., leg]
        return out

    def legs_from_actuators(self, values) -> list:
        """Per-actuator values (machine order) as per-leg values (thesis order)."""
        v = list(values)
        return [v[self.order[i]] for i in range(3)]

    def actuators_from_legs(self, values) -> list:
        """Per-leg values (thesis order) as per-actuator values (machine order)."""
        v = list(values)
        out = [None] * 3
        for leg, actuator in enumerate(self.order):
            out[actuator] = v[leg]
        return out

    def describe(self) -> str:
        """One line: what the frame's coordinates are."""
        if self.is_thesis:
            return "thesis frame (origin at the base centre, z down, theta positive down)"
        up = "z up"
        where = {"klipper": f"z = 0 at the bed, the shoulders at z = {self.height:g}; arm angles "
                            "positive up, steppers a, b, c",
                 "smoothieware": f"z = 0 at the bed, the actuators' plane at z = {self.height:g}; arm "
                                 "angles positive down, actuators alpha, beta, gamma"
                                 + ("; x, y mirrored" if self.mirror_xy else ""),
                 "trossen": "z = 0 in the base joints' plane; arm angles positive down, legs 1, 2, 3"}
        return f"{self.name} frame ({up}, {where[self.name]})"


#: The thesis frame.
THESIS = Frame()


def frame(name: str = "thesis", height: float = 0.0, mirror_xy: bool = False) -> Frame:
    """:meth:`Frame.make`."""
    return Frame.make(name, height, mirror_xy)
