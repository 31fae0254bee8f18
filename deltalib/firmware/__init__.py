"""Firmware configurations in and out: a robot as its firmware describes it.

:mod:`~deltalib.firmware.klipper` reads and writes Klipper's ``rotary_delta`` kinematics,
:mod:`~deltalib.firmware.smoothieware` Smoothieware's rotary delta arm solution; each
documents its keys, their meaning in its firmware's source and every conversion's
formula.  A configuration becomes a :class:`~deltalib.firmware.machine.Machine`: the
robot as built (thesis frame inside), the firmware's frame (:mod:`deltalib.frames`) and
what the firmware knows beyond the geometry (the step angle, the endstops).
:mod:`~deltalib.firmware.fit` finds the nearest configuration a firmware can express for
a robot it cannot, and the error that leaves.
"""

from __future__ import annotations

from . import klipper, smoothieware
from .machine import Firmware, FirmwareError, Machine

__all__ = ["FORMATS", "Firmware", "FirmwareError", "Machine", "read", "parse", "export", "detect",
           "klipper", "smoothieware"]

#: The configuration formats, by name.
FORMATS = {"klipper": klipper, "smoothieware": smoothieware}


def _module(fmt: str):
    if fmt not in FORMATS:
        raise FirmwareError(f"format {fmt!r}: choose one of {', '.join(FORMATS)}")
    return FORMATS[fmt]


def detect(text: str) -> str | None:
    """The format a configuration's text looks like: ``"klipper"`` (a ``[printer]``
    section), ``"smoothieware"`` (an ``arm_solution`` line), or None."""
    import re

    if re.search(r"^\s*\[printer\]", text, re.M):
        return "klipper"
    if re.search(r"^\s*arm_solution\s", text, re.M):
        return "smoothieware"
    return None


def parse(text, fmt: str, *, source: str | None = None, **options) -> Machine:
    """The machine of a configuration's text in format ``fmt``."""
    mod = _module(fmt)
    return mod.parse(text, source=source or f"{fmt} config", **options)


def read(path, fmt: str | None = None, **options) -> Machine:
    """The machine of a configuration file (``fmt`` None: :func:`detect` it).
    ``options``: ``effector_radius`` for Klipper (:func:`deltalib.firmware.klipper.parse`)."""
    from .configtext import read_text

    text, source = read_text(path, f"{fmt or 'firmware'} config")
    if fmt is None:
        fmt = detect(text)
        if fmt is None:
            raise FirmwareError(f"{source} is neither a Klipper configuration (no [printer] section) nor a "
                                "Smoothieware one (no arm_solution line): give --format")
        source = f"{fmt} config {source.split(' ', 2)[2]}"
    if fmt == "smoothieware" and options.get("effector_radius") is not None:
        raise FirmwareError(f"{source}: the effector radius is Klipper's option (Smoothieware's delta_e "
                            "gives r)")
    options = {k: v for k, v in options.items() if v is not None}
    return _module(fmt).parse(text, source=source, **options)


def export(machine: Machine, fmt: str, **options):
    """A configuration for ``machine`` in format ``fmt`` (the module's ``Export``)."""
    return _module(fmt).export(machine, **options)
