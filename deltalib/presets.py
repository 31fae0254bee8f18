"""Published Delta robots, ready to compute with: ``--preset NAME`` wherever ``--robot
FILE`` works, and ``deltalib presets`` to list them.

Each :class:`Preset` types its source's numbers once (:attr:`Preset.published`, under
the source's own names and in its unit), says which robot quantities come straight from
them and which are estimated and how, and cites its source (a key of
``book/references.bib``: a citation, not a download).  :meth:`Preset.machine` builds the
machine from those numbers through the same conversions as a firmware import
(:mod:`deltalib.firmware`), so a preset and an imported configuration with the same
numbers are the same machine.

The ABB IRB 360 is the one estimate: ABB publishes its working range but not its link
lengths, so its preset is the drawing with the median proportions of the other rotary
presets, scaled to the smallest one whose usable workspace (the margins of chapter 6:
both normalised singularity measures at least 0.1 and 0.3) holds ABB's working range of
the IRB 360-1/1130, a cylinder 1130 mm across and 250 mm high (see
:data:`ABB_METHOD`; ``tests/test_presets.py`` re-derives it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import DeltaError
from .firmware import klipper, smoothieware
from .firmware.machine import Machine
from .frames import Frame
from .geometry import Geometry
from .robot import Robot

__all__ = ["Preset", "PRESETS", "preset", "names", "PresetError", "ABB_METHOD", "ABB_MARGINS"]


class PresetError(DeltaError):
    """An unknown preset name (the message lists the known ones)."""


@dataclass(frozen=True)
class Preset:
    """One published robot (see the module).

    ``key``: its name on the command line; ``title``; ``kind``: how ``published`` is read
    ("drawing": a, b, R, r; "klipper": Klipper's rotary_delta keys; "smoothieware":
    Smoothieware's; "trossen": the Trossen tutorial's e, f, re, rf with the base at z = 0);
    ``published``: the source's numbers under its own names; ``unit``; ``source``: the
    citation key; ``where``: where in the source; ``stated``: the robot quantities that
    are the source's numbers (or a formula of them only); ``estimated``: quantity -> how
    it was estimated (conventions included); ``note``."""

    key: str
    title: str
    kind: str
    published: dict
    unit: str
    source: str
    where: str
    stated: tuple
    estimated: dict = field(default_factory=dict)
    note: str = ""

    def machine(self) -> Machine:
        """The machine of the published numbers (see the module)."""
        p = self.published
        if self.kind == "drawing":
            robot = Robot.nominal(Geometry(a=p["a"], b=p["b"], R=p["R"], r=p["r"]), unit=self.unit)
            m = Machine(robot, Frame())
        elif self.kind == "klipper":
            m = klipper.parse(_klipper_text(p), source=f"preset {self.key}")
        elif self.kind in ("smoothieware", "trossen"):
            steps = None
            if "steps_per_2pi" in p:
                steps = (360.0 / p["steps_per_2pi"],) * 3
            height = 0.0
            if self.kind == "smoothieware":
                height = p["delta_z_offset"] - p["delta_tool_offset"] - p["delta_ee_offs"]
            names = ("delta_e", "delta_f", "delta_re", "delta_rf") if self.kind == "smoothieware" else \
                ("e", "f", "re", "rf")
            m = smoothieware.machine_from_triangles(
                e=p[names[0]], f=p[names[1]], re=p[names[2]], rf=p[names[3]], frame=self.kind,
                height=height, step_deg=steps,
                tool_offset=p.get("delta_tool_offset"), ee_offset=p.get("delta_ee_offs"))
        else:  # pragma: no cover - the table's kinds are the four above
            raise PresetError(f"preset {self.key}: unknown kind {self.kind!r}")
        return m.replace(name=self.title, source=self.source, notes=())

    def as_dict(self) -> dict:
        return {"key": self.key, "title": self.title, "kind": self.kind, "unit": self.unit,
                "frame": self.machine().frame.name, "published": dict(self.published),
                "stated": list(self.stated), "estimated": dict(self.estimated), "source": self.source,
                "where": self.where, "note": self.note}


def _klipper_text(p: dict) -> str:
    """The kinematics sections of a Klipper configuration with the published numbers."""
    step = f"step_distance: {p['step_distance']!r}"
    return "\n".join([
        "[printer]", "kinematics: rotary_delta", f"shoulder_radius: {p['shoulder_radius']!r}",
        f"shoulder_height: {p['shoulder_height']!r}", "",
        "[stepper_a]", step, f"position_endstop: {p['position_endstop']!r}",
        f"upper_arm_length: {p['upper_arm_length']!r}", f"lower_arm_length: {p['lower_arm_length']!r}", "",
        "[stepper_b]", step, "", "[stepper_c]", step, ""])


#: How the ABB IRB 360 estimate was made (shown by ``deltalib presets``).
ABB_METHOD = ("ABB publishes the working range, not the link lengths. Estimated here: b/a and "
              "(R - r)/a are the medians of the five rotary presets (klipper-example, "
              "firepick-delta, deltax-s, deltax-v2, trossen-tutorial: 2.423 and 0.3087), r/a the "
              "median of the four that state r (0.2925); a is the smallest whole mm whose drawing "
              "(b, R, r to 0.1 mm) has a usable workspace (singularity measures >= 0.1 and 0.3) "
              "holding the working range of the IRB 360-1/1130, a cylinder 1130 mm across and "
              "250 mm high, at some height")
#: The margins of the ABB estimate's usable workspace (type I, type II).
ABB_MARGINS = (0.1, 0.3)

#: The presets, by name.
PRESETS: dict = {p.key: p for p in (
    Preset("gstar", "G*, the thesis's selected design", "drawing",
           {"a": 39.9863, "b": 79.9235, "R": 10.0166, "r": 9.9834}, "cm", "ghazi2018",
           "Table 6-4, first row, read as [a b R r] (CONVENTIONS.md)", ("a", "b", "R", "r"),
           note="the thesis's drawing; no firmware, no step angle (its eps_d is chapter 6's)"),
    Preset("klipper-example", "Klipper's example rotary delta", "klipper",
           {"shoulder_radius": 33.9, "shoulder_height": 412.9, "upper_arm_length": 170.0,
            "lower_arm_length": 320.0, "position_endstop": 252.0, "step_distance": 0.001963495},
           "mm", "klipper", "config/example-rotary-delta.cfg", (
               "R - r = shoulder_radius", "a = upper_arm_length", "b = lower_arm_length",
               "frame height = shoulder_height", "step = step_distance (rad)", "position_endstop"),
           {"r": "not in Klipper's configuration (only R - r is): r = shoulder_radius by the import's "
                 "convention, which changes nothing computed"},
           note="stepper angles at Klipper's defaults 30, 150, 270 degrees"),
    Preset("firepick-delta", "FirePick Delta (Smoothieware's rotary delta defaults)", "smoothieware",
           {"delta_e": 131.636, "delta_f": 190.526, "delta_re": 270.0, "delta_rf": 90.0,
            "delta_z_offset": 290.7, "delta_ee_offs": 15.0, "delta_tool_offset": 30.5},
           "mm", "smoothieware", "src/modules/robot/arm_solutions/RotaryDeltaSolution.cpp, the keys' defaults",
           ("R = delta_f / sqrt(12)", "r = delta_e / sqrt(12)", "a = delta_rf", "b = delta_re",
            "frame height = delta_z_offset - delta_tool_offset - delta_ee_offs"),
           note="the source gives no steps per degree: no step angle"),
    Preset("deltax-s", "Delta X S", "trossen",
           {"f": 259.04, "e": 120.0, "rf": 130.0, "re": 315.0, "steps_per_2pi": 9600},
           "mm", "deltax-firmware", "Delta_Firmware/Geometry.h, block DELTA_X_PULY_S (DEFAULT_RD_F, "
           "DEFAULT_RD_E, DEFAULT_RD_RF, DEFAULT_RD_RE, THETA1_STEPS_PER_2PI)",
           ("R = f / sqrt(12)", "r = e / sqrt(12)", "a = rf", "b = re", "step = 360 / steps_per_2pi"),
           note="the firmware's kinematics (DeltaKinematics.cpp) are the Trossen tutorial's, base at z = 0; "
                "its moving area is 170 mm across"),
    Preset("deltax-v2", "Delta X V2", "trossen",
           {"f": 260.0, "e": 120.0, "rf": 120.0, "re": 305.0, "steps_per_2pi": 9600},
           "mm", "deltax-firmware", "Delta_Firmware/Geometry.h, block DELTA_X_V2",
           ("R = f / sqrt(12)", "r = e / sqrt(12)", "a = rf", "b = re", "step = 360 / steps_per_2pi")),
    Preset("trossen-tutorial", "The Trossen Robotics tutorial's robot", "trossen",
           {"e": 115.0, "f": 457.3, "re": 232.0, "rf": 112.0}, "mm", "zavatsky2009",
           "the tutorial's sample programs (robot geometry constants)",
           ("R = f / sqrt(12)", "r = e / sqrt(12)", "a = rf", "b = re"),
           note="no step angle in the source"),
    Preset("abb-irb360", "ABB IRB 360-1/1130 FlexPicker (estimate)", "drawing",
           {"a": 326.0, "b": 789.9, "R": 196.0, "r": 95.4}, "mm", "abb-irb360",
           "working range of the IRB 360-1/1130: 1130 mm across, 250 mm high",
           (), {"a": ABB_METHOD, "b": ABB_METHOD, "R": ABB_METHOD, "r": ABB_METHOD},
           note="an estimate, not ABB's drawing; servo-driven: no step angle"),
)}


def names() -> list:
    """The presets' names."""
    return list(PRESETS)


def preset(name: str) -> Preset:
    """The preset called ``name`` (:class:`PresetError` naming the known ones)."""
    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)} "
                          "(deltalib presets lists them)")
    return PRESETS[name]

