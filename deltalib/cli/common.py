"""What the commands share: the parsers of numbers and triples, the geometry options, the
strict JSON writer and the output's error handling, the progress reporter on stderr.

The command modules of :mod:`deltalib.cli` import from here (and never from the package
itself), so that a new command is a module of its own with a ``register(command)``
function.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from ..geometry import Geometry

__all__ = ["CLIError", "triple", "number", "int_triple", "positive_triple", "triple_interval",
           "add_geometry", "robot_of", "machine_of", "machine_io", "MachineIO", "geometry_of",
           "eps_deg_of", "json_text", "output_error", "write_output", "StageProgress",
           "add_memory_limit", "MAX_GRID_AXIS", "MAX_GRID_POINTS"]

#: Largest number of grid points along one axis, and in a whole grid, that ``--grid`` accepts.
MAX_GRID_AXIS = 100_000
MAX_GRID_POINTS = 10**9


class CLIError(Exception):
    """Bad command-line input: reported on stderr with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, as argparse does, but our wording
        raise CLIError(f"{self.prog}: {message}")


def _floats(text: str) -> list[float]:
    """Comma-separated numbers (ValueError for anything else, e.g. '1_0' or '0x10')."""
    parts = text.split(",")
    vals = []
    for p in parts:
        p = p.strip()
        if not p or "_" in p:
            raise ValueError(text)
        vals.append(float(p))
    return vals


def triple(text: str) -> list[float]:
    """Parse 'X,Y,Z' into three finite floats."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    try:
        vals = _floats(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"values must be finite, got {text!r}")
    return vals


def number(text: str) -> float:
    """Parse one finite number."""
    try:
        if "_" in text:
            raise ValueError(text)
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def add_geometry(p: argparse.ArgumentParser) -> None:
    """The robot's options: the drawing ``--a --b --R --r``, or ``--robot FILE`` (a robot
    file, :mod:`deltalib.robotfile`) or ``--preset NAME`` (:mod:`deltalib.presets`) in their
    place.  A robot in a firmware's frame (Klipper, Smoothieware) takes and prints points and
    angles in that frame (:func:`machine_io`)."""
    g = p.add_argument_group("robot: the drawing --a --b --R --r (length unit of your choice; the "
                             "case study uses cm), or --robot FILE, or --preset NAME")
    g.add_argument("--a", type=number, help="proximal link length")
    g.add_argument("--b", type=number, help="distal link length")
    g.add_argument("--R", type=number, help="base radius O to A_i")
    g.add_argument("--r", type=number, help="platform radius P to C_i")
    g.add_argument("--robot", metavar="FILE",
                   help="a robot file (TOML, [robot] table: per-leg parameters, see "
                   "`deltalib robot --help`) in place of --a --b --R --r; points and angles are typed "
                   "and printed in the robot's frame (its [robot] frame key)")
    g.add_argument("--preset", metavar="NAME",
                   help="a published robot (`deltalib presets` lists them) in place of --a --b --R --r; "
                   "points and angles in its frame")


def machine_of(args):
    """The machine the options name (:class:`~deltalib.firmware.machine.Machine`): from
    ``--robot`` (its frame and [firmware] table), ``--preset``, or the nominal robot of
    ``--a --b --R --r`` in the thesis frame.  Read once per command (kept on ``args``)."""
    cached = getattr(args, "_machine", None)
    if cached is not None:
        return cached
    from ..firmware.machine import Machine
    from ..robot import Robot

    lengths = {k: getattr(args, k, None) for k in ("a", "b", "R", "r")}
    given = [f"--{k}" for k, v in lengths.items() if v is not None]
    robot_file, preset = getattr(args, "robot", None), getattr(args, "preset", None)
    if robot_file is not None and preset is not None:
        raise CLIError("--robot FILE and --preset NAME each name the robot: give one, not both")
    if robot_file is not None or preset is not None:
        if given:
            which = "--robot FILE" if robot_file is not None else "--preset NAME"
            raise CLIError(f"{which} replaces --a --b --R --r: give one or the other, not both "
                           f"(also given: {' '.join(given)})")
        if robot_file is not None:
            from ..robotfile import load_machine

            machine = load_machine(robot_file)
        else:
            from ..presets import preset as _preset

            machine = _preset(preset).machine()
    else:
        missing = [f"--{k}" for k, v in lengths.items() if v is None]
        if missing:
            raise CLIError(f"the robot is required: --robot FILE, --preset NAME, or all of --a --b --R --r "
                           f"(missing: {' '.join(missing)})")
        machine = Machine(Robot.nominal(Geometry(**lengths)))
    args._machine = machine
    return machine


def robot_of(args):
    """The robot the options name: a :class:`~deltalib.robot.Robot` (from ``--robot`` or
    ``--preset``) or, for ``--a --b --R --r``, the nominal robot of that drawing."""
    return machine_of(args).robot


class MachineIO:
    """What a command types and prints, converted between the robot's frame and the thesis
    frame the models compute in (:class:`deltalib.frames.Frame`); the identity for a robot
    in the thesis frame, so that a drawing's outputs are unchanged."""

    def __init__(self, frame):
        self.frame = frame
        self.thesis = frame.is_thesis

    def point(self, P):
        """A point typed in the robot's frame, in the thesis frame."""
        return P if self.thesis or P is None else self.frame.to_thesis(P)

    def point_out(self, P):
        """A thesis-frame point in the robot's frame."""
        return P if self.thesis or P is None else self.frame.from_thesis(P)

    def theta_in(self, theta):
        """Actuated angles typed in the robot's order and sign, as the thesis legs'."""
        return theta if self.thesis else self.frame.angles_to_thesis(theta)

    def theta_out(self, theta):
        """The thesis legs' actuated angles in the robot's order and sign."""
        return theta if self.thesis else self.frame.angles_from_thesis(theta)

    def axes(self, triple):
        """A per-axis triple (box edges, targets, grid counts, errors) between the frames'
        axes (its own inverse)."""
        return triple if self.thesis or triple is None else list(self.frame.axes_to_thesis(triple))

    def errors(self, d: dict) -> dict:
        """A dict with dx, dy, dz (and other keys) in the robot's axes."""
        if self.thesis or not self.frame.axis_swap or not {"dx", "dy"} <= set(d):
            return d
        out = dict(d)
        out["dx"], out["dy"] = d["dy"], d["dx"]
        return out

    def matrix(self, K):
        """A 3 x 3 matrix of the thesis frame's axes that maps displacements to forces (a
        stiffness, N/mm) in the robot's axes: ``T K T^T``, T's columns the thesis axes in
        the robot's frame (a quarter turn and a flip of z: every entry keeps its size)."""
        if self.thesis:
            return K
        T = self.frame.vector_from_thesis(np.eye(3)).T
        return T @ np.asarray(K, float) @ T.T

    def axis(self, name: str) -> str:
        return name if self.thesis else self.frame.axis_name(name)

    def text(self, message: str) -> str:
        return message if self.thesis else self.frame.relabel(message)


def machine_io(args) -> MachineIO:
    """The conversions of the robot the options name (see :class:`MachineIO`)."""
    return MachineIO(machine_of(args).frame)


def eps_deg_of(args, *, required: bool = True):
    """The actuator error of ``--eps-deg E`` or ``--eps-steps K`` (K steps of the robot's
    step angle, its [firmware] step_deg: the largest of its actuators'), degrees; None
    when neither is given and not ``required``."""
    eps = getattr(args, "eps_deg", None)
    steps = getattr(args, "eps_steps", None)
    if steps is not None:
        if eps is not None:
            raise CLIError("--eps-deg and --eps-steps both give the actuator error: give one")
        if not steps > 0:
            raise CLIError(f"--eps-steps must be positive, got {steps:g}")
        step = machine_of(args).step_deg
        if step is None:
            raise CLIError("--eps-steps needs the robot's step angle: a robot imported from a firmware "
                           "configuration (deltalib import), a preset with one, or step_deg in the "
                           "robot file's [firmware] table")
        return steps * step
    if eps is None and required:
        raise CLIError("the actuator error is required: --eps-deg E (degrees) or --eps-steps K")
    return eps


def geometry_of(args):
    """What the models take for the robot the options name: its drawing (a
    :class:`~deltalib.geometry.Geometry`) when the robot is nominal, else the built
    :class:`~deltalib.robot.Robot` itself."""
    robot = robot_of(args)
    return robot.drawing if robot.is_nominal else robot


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def int_triple(text: str) -> list[int]:
    """Parse 'NX,NY,NZ' into three integers of at least 2 and at most :data:`MAX_GRID_AXIS`,
    :data:`MAX_GRID_POINTS` in all."""
    parts = text.split(",")
    try:
        vals = [int(p) for p in parts if len(p.strip()) <= 12 and "_" not in p]
    except ValueError:
        vals = []
    if len(parts) != 3 or len(vals) != 3 or min(vals) < 2:
        raise argparse.ArgumentTypeError(f"expected three integers >= 2 like 80,80,40, got {text!r:.60}")
    if max(vals) > MAX_GRID_AXIS:
        raise argparse.ArgumentTypeError(f"at most {MAX_GRID_AXIS} grid points along an axis, got {text!r}")
    if math.prod(vals) > MAX_GRID_POINTS:
        raise argparse.ArgumentTypeError(f"at most {MAX_GRID_POINTS:.0e} grid points in all, got {text!r} "
                                         f"({math.prod(vals):.3g} points)")
    return vals


def positive_triple(text: str) -> list[float]:
    vals = triple(text)
    if min(vals) <= 0:
        raise argparse.ArgumentTypeError(f"expected three positive numbers, got {text!r}")
    return vals


def triple_interval(text: str) -> list[float]:
    """Parse 'LO,HI' into two finite numbers."""
    parts = text.split(",")
    try:
        vals = _floats(text)
    except ValueError:
        vals = []
    if len(parts) != 2 or len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected two comma-separated numbers LO,HI, got {text!r}")
    return vals  # LO < HI: checked by the command (deltalib.design.level2 names the interval)


def _plain(value, reasons: dict, key: str):
    """``value`` as plain JSON data; a non-finite float becomes None, its reason kept in
    ``reasons[key]``."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            sub: dict = {}
            out[str(k)] = _plain(v, sub, str(k))
            for rk, reason in sub.items():
                out[f"{rk}_null_reason"] = reason
        return out
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        items, bad = [], []
        for i, v in enumerate(value):
            sub = {}
            items.append(_plain(v, sub, key))
            if sub:
                bad.append(f"[{i}] {next(iter(sub.values()))}")
        if bad:
            reasons[key] = "; ".join(bad)
        return items
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            reasons[key] = "not a number" if math.isnan(v) else ("+infinity" if v > 0 else "-infinity")
            return None
        return v
    if value is None or isinstance(value, str):
        return value
    return str(value)


def json_text(out) -> str:
    """``out`` (a dict of the command's results) as strict JSON: numpy values as plain
    numbers, and a value that is not finite as null with ``<key>_null_reason`` beside it
    (``json.dumps(..., allow_nan=False)``, so no NaN or Infinity can slip through)."""
    reasons: dict = {}
    data = _plain(out, reasons, "value")
    if reasons:  # a bare non-finite value at the top
        data = {"value": data, **{f"{k}_null_reason": r for k, r in reasons.items()}}
    return json.dumps(data, allow_nan=False)


def output_error(exc: OSError, stream=None) -> int:
    """The exit status for an error while writing the output, after dealing with it.

    A closed pipe (``BrokenPipeError``, EPIPE: the reader, e.g. ``head``, has gone): quiet,
    status 0, as Unix tools do.  Any other (ENOSPC, a full disk; EIO): one line on stderr,
    status 2.  Either way stdout is pointed at /dev/null, so that the interpreter's final
    flush of what is still buffered neither fails nor prints."""
    stream = sys.stdout if stream is None else stream
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    if isinstance(exc, BrokenPipeError) or getattr(exc, "errno", None) == errno.EPIPE:
        return 0
    reason = os.strerror(exc.errno) if getattr(exc, "errno", None) else str(exc)
    try:
        print(f"deltalib: error: cannot write the output: {reason}", file=sys.stderr, flush=True)
    except OSError:
        pass
    return 2


def write_output(out, text: str, as_json: bool, stream=None) -> int:
    """Write a command's result (:func:`json_text` of ``out`` with ``as_json``, else
    ``text``) and a newline to ``stream`` (stdout), flushed; return the exit status: 0, or
    that of :func:`output_error` when the writing fails."""
    stream = sys.stdout if stream is None else stream
    try:
        stream.write((json_text(out) if as_json else text) + "\n")
        stream.flush()
    except OSError as exc:
        return output_error(exc, stream)
    return 0

class StageProgress:
    """Progress of ``design`` on stderr, ``progress(stage, i, n)`` as :func:`deltalib.design.design`
    calls it: a tqdm bar per stage when ``live`` (stderr a terminal), else one line per
    stage when it ends ("Level 1 generation  400/400  done in 27.8 s")."""

    LABELS = {"level1": ("Level 1 generation", "Level 1 (NSGA-II)", "gen"),
              "level2": ("Level 2 member    ", "Level 2 (Brent)", "member"),
              "certified": ("certified sub-box ", "certified bound (codac)", "box")}

    def __init__(self, stream=None, live: bool | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.live = bool(getattr(self.stream, "isatty", lambda: False)()) if live is None else live
        self.bars: dict = {}
        self.ended: set = set()
        self.since = time.perf_counter()

    def __call__(self, stage: str, i: int, n: int) -> None:
        if stage in self.ended:  # reported once; a last call that repeats the end adds nothing
            return
        if i >= n:
            self.ended.add(stage)
        line, desc, unit = self.LABELS.get(stage, (stage, stage, "it"))
        if self.live:
            bar = self.bars.get(stage)
            if bar is None:
                bar = self.bars[stage] = tqdm(total=n, desc=desc, unit=unit, file=self.stream)
            bar.total = n  # a stage may end before its budget (a converged branch and bound)
            bar.update(i - bar.n)
            if i >= n:
                bar.close()
        elif i >= n:
            now = time.perf_counter()
            print(f"{line} {i:>4}/{n:<4} done in {now - self.since:.1f} s", file=self.stream, flush=True)
            self.since = now

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()

def add_memory_limit(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-memory-gb", type=float, metavar="GB",
                   help="memory limit in GB (10^9 bytes): work estimated above it is refused before "
                   "it starts (default: half the memory available; design: also [limits] max_memory_gb)")


