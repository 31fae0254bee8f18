"""Measurement files: the poses a robot was commanded to and what an instrument measured.

A measurement file is CSV text (UTF-8), one header line and one row per pose::

    theta1_deg,theta2_deg,theta3_deg,x,y,z
    0,0,0,0.0012,-0.0031,70.1254
    10.5,-3.25,7,,,68.9921        <- a probe that measures only z: x and y left empty

The three angles are the actuated angles the controller commanded (degrees, the thesis's
convention: zero horizontal, positive down); x, y, z the effector position the instrument
measured, in the robot's frame and unit.  A cell left empty means that coordinate was not
measured; the angles are always required and at least one coordinate per row.

:func:`read_measurements` refuses, with one line naming the file, the row (the file's
line number, the header being row 1) and the column, every file it cannot read as that:
a missing, duplicated or unknown column, a row with too many or too few cells, text in a
number, NaN or an infinite value, an angle outside -180..180 degrees, a row that measures
nothing, a row that repeats an earlier row exactly (a pasted duplicate; the same pose
measured again with another result is kept), a file that is not UTF-8 text, an empty
file or one with only its header.  (Angles written in radians by mistake are caught where
the robot is known, by :func:`deltalib.calibration.calibrate`.)  :func:`write_measurements`
writes the same format, every number with the digits that read back to the same double.

**The robot's frame.**  A robot imported from firmware keeps its firmware's frame
(:mod:`deltalib.frames`): its user commands the firmware's angles (Klipper's steppers a, b,
c, positive up) and measures in the firmware's frame (Klipper's: mm, z up from the bed).
Such a file is read as it is written and then turned into the thesis frame the models
compute in by :func:`in_thesis_frame` (angles reordered and signed, positions turned and
shifted, the measured mask following x and y where the frame swaps them); its
:attr:`Measurements.frame` remembers the file's frame, so that a message shows the
angles as the file gives them.  ``write_measurements(..., frame=)`` writes thesis-frame
poses in the robot's frame.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError

__all__ = ["COLUMNS", "ANGLE_COLUMNS", "COORDINATE_COLUMNS", "MAX_ANGLE_DEG", "MAX_ROWS",
           "MAX_BYTES", "Measurements", "MeasurementError", "measurements", "read_measurements",
           "parse_measurements", "write_measurements", "measurements_csv", "in_thesis_frame"]

ANGLE_COLUMNS = ("theta1_deg", "theta2_deg", "theta3_deg")
COORDINATE_COLUMNS = ("x", "y", "z")
#: The columns of a measurement file, in the order written.
COLUMNS = ANGLE_COLUMNS + COORDINATE_COLUMNS
#: Largest commanded angle accepted, degrees.
MAX_ANGLE_DEG = 180.0
#: Most poses a file may hold, and its largest size in bytes: a calibration needs tens to
#: thousands of poses; a bigger file is refused before it is read (memory, time).
MAX_ROWS = 1_000_000
MAX_BYTES = 200_000_000


class MeasurementError(InputError):
    """A measurement file (or array) that cannot be read as poses and measurements; the
    message names the file, the row and the column."""


class Measurements(NamedTuple):
    """Poses and what was measured at them.

    ``theta`` (n, 3): commanded angles, radians; ``values`` (n, 3): measured x, y, z in the
    robot's unit (NaN where not measured); ``measured`` (n, 3) bool: which coordinates
    were measured; ``rows`` (n,): the file's line number of each pose (or 1-based
    indices for arrays); ``source``: the file's name (or a description); ``frame``: the
    :class:`deltalib.frames.Frame` the file was written in when it was not the thesis
    frame (``theta`` and ``values`` are the thesis frame's all the same, see
    :func:`in_thesis_frame`), else None."""

    theta: np.ndarray
    values: np.ndarray
    measured: np.ndarray
    rows: np.ndarray
    source: str
    frame: object = None

    @property
    def n_poses(self) -> int:
        return len(self.theta)

    @property
    def n_values(self) -> int:
        """Number of measured coordinates (scalars)."""
        return int(self.measured.sum())

    def subset(self, index) -> "Measurements":
        """The poses ``index`` (an index array or a boolean mask)."""
        index = np.asarray(index)
        return Measurements(self.theta[index], self.values[index], self.measured[index],
                            self.rows[index], self.source, self.frame)

    def where(self, row: int) -> str:
        """How a message names pose ``row`` (its file row)."""
        return f"{self.source}, row {int(row)}"

    def angles_text(self, k: int) -> str:
        """Pose ``k``'s commanded angles as the file gives them (degrees, the file's frame:
        order and sign), for a message."""
        th = self.theta[k] if self.frame is None else self.frame.angles_from_thesis(self.theta[k])
        return ", ".join(f"{math.degrees(float(t)):.6g}" for t in th)


def measurements(theta, values, *, source: str = "measurements") -> Measurements:
    """Measurements from arrays: ``theta`` (n, 3) commanded angles in radians, ``values``
    (n, 3) measured x, y, z with NaN where a coordinate was not measured.  Checked as a
    file is (finite angles within 180 degrees, something measured on each row)."""
    try:
        th = np.array(theta, dtype=float)
        val = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise MeasurementError(f"{source}: theta and values must be arrays of numbers") from None
    if th.ndim != 2 or th.shape[1] != 3 or val.shape != th.shape:
        raise MeasurementError(f"{source}: theta and values must both have shape (n, 3); got "
                               f"{th.shape} and {val.shape}")
    if len(th) == 0:
        raise MeasurementError(f"{source}: no poses")
    measured = ~np.isnan(val)
    rows = np.arange(1, len(th) + 1)
    for k in range(len(th)):
        for j in range(3):
            if not math.isfinite(th[k, j]):
                raise MeasurementError(f"{source}, pose {k + 1}, {ANGLE_COLUMNS[j]}: {th[k, j]} is not finite")
            if abs(math.degrees(th[k, j])) > MAX_ANGLE_DEG:
                raise MeasurementError(f"{source}, pose {k + 1}, {ANGLE_COLUMNS[j]}: "
                                       f"{math.degrees(th[k, j]):g} degrees is outside "
                                       f"-{MAX_ANGLE_DEG:g}..{MAX_ANGLE_DEG:g}")
            if measured[k, j] and not math.isfinite(val[k, j]):
                raise MeasurementError(f"{source}, pose {k + 1}, {COORDINATE_COLUMNS[j]}: "
                                       f"{val[k, j]} is not finite")
        if not measured[k].any():
            raise MeasurementError(f"{source}, pose {k + 1}: no coordinate measured (x, y and z "
                                   "all NaN)")
    return Measurements(th, val, measured, rows, source)


def in_thesis_frame(data: Measurements, frame) -> Measurements:
    """``data`` as read from a file written in ``frame`` (a :class:`deltalib.frames.Frame`:
    angles in the machine's actuator order and sign, positions in its frame), in the
    thesis frame; the identity for the thesis frame.  Exact but for the z shift, which
    rounds once (:mod:`deltalib.frames`)."""
    if frame is None or frame.is_thesis:
        return data
    theta = np.ascontiguousarray(frame.angles_to_thesis(data.theta))
    values = np.ascontiguousarray(frame.to_thesis(data.values))  # NaN stays NaN, axis by axis
    return Measurements(theta, values, ~np.isnan(values), data.rows.copy(), data.source, frame)


def _decode(data: bytes, source: str) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MeasurementError(f"{source} is not UTF-8 text: byte 0x{data[exc.start]:02x} at row "
                               f"{line} (save the file as UTF-8 CSV)") from None
    return text[1:] if text.startswith("\ufeff") else text  # a byte-order mark, as spreadsheets write


def _cell(text: str, source: str, line: int, column: str) -> float:
    """One number of a row (NaN for an empty coordinate cell)."""
    t = text.strip()
    if not t:
        return math.nan
    shown = t if len(t) <= 40 else t[:37] + "..."
    try:
        if "_" in t:  # float() accepts 1_000; a person did not mean that
            raise ValueError(t)
        v = float(t)
    except ValueError:
        raise MeasurementError(f"{source}, row {line}, column {column}: {shown!r} is not a number") from None
    if math.isnan(v):
        raise MeasurementError(f"{source}, row {line}, column {column}: {shown!r} is not a number "
                               "(NaN); leave the cell empty for a coordinate that was not measured")
    if math.isinf(v):
        raise MeasurementError(f"{source}, row {line}, column {column}: {shown!r} is infinite")
    return v


def parse_measurements(text: str, *, source: str = "measurements") -> Measurements:
    """Measurements from the text of a measurement file (see the module)."""
    if not text.strip():
        raise MeasurementError(f"{source} is empty: expected the header {','.join(COLUMNS)} and "
                               "one row per pose")
    if "\x00" in text:
        line = text.count("\n", 0, text.index("\x00")) + 1
        raise MeasurementError(f"{source}, row {line}: a NUL character; this is not a CSV text file")
    reader = csv.reader(io.StringIO(text, newline=""))
    header = None
    header_line = 0
    theta, values, rows = [], [], []
    seen: dict[tuple, int] = {}
    try:
        for record in reader:
            line = reader.line_num
            if header is None:
                if not any(c.strip() for c in record):
                    continue  # blank lines before the header
                header = [c.strip() for c in record]
                header_line = line
                _check_header(header, source, line)
                index = [header.index(c) for c in COLUMNS]
                continue
            if not any(c.strip() for c in record):
                continue  # a blank line (a trailing newline, a spacer)
            if len(record) != len(header):
                raise MeasurementError(f"{source}, row {line}: {len(record)} cells, expected "
                                       f"{len(header)} (the header's {', '.join(header)})")
            if len(rows) >= MAX_ROWS:
                raise MeasurementError(f"{source}: more than {MAX_ROWS:,} poses; a calibration needs "
                                       "far fewer (split or thin the file)")
            cells = [record[i] for i in index]
            ang = []
            for col, c in zip(ANGLE_COLUMNS, cells[:3]):
                v = _cell(c, source, line, col)
                if math.isnan(v):
                    raise MeasurementError(f"{source}, row {line}, column {col}: empty; the commanded "
                                           "angles are required on every row")
                if abs(v) > MAX_ANGLE_DEG:
                    raise MeasurementError(f"{source}, row {line}, column {col}: {v:g} degrees is "
                                           f"outside -{MAX_ANGLE_DEG:g}..{MAX_ANGLE_DEG:g}")
                ang.append(v)
            xyz = [_cell(c, source, line, col) for col, c in zip(COORDINATE_COLUMNS, cells[3:])]
            if all(math.isnan(v) for v in xyz):
                raise MeasurementError(f"{source}, row {line}, columns x, y, z: all empty; a row must "
                                       "measure at least one coordinate")
            key = tuple(ang) + tuple(None if math.isnan(v) else v for v in xyz)
            if key in seen:
                raise MeasurementError(f"{source}, row {line}: repeats row {seen[key]} exactly "
                                       "(a duplicated row; a pose measured again gives other values)")
            seen[key] = line
            theta.append(ang)
            values.append(xyz)
            rows.append(line)
    except csv.Error as exc:
        raise MeasurementError(f"{source}, row {reader.line_num}: not CSV ({exc})") from None
    if header is None:
        raise MeasurementError(f"{source} is empty: expected the header {','.join(COLUMNS)}")
    if not rows:
        raise MeasurementError(f"{source} has a header (row {header_line}) but no measurement rows")
    val = np.array(values, dtype=float)
    return Measurements(np.deg2rad(np.array(theta, dtype=float)), val, ~np.isnan(val),
                        np.array(rows), source)


def _check_header(header: list[str], source: str, line: int) -> None:
    for c in header:
        if header.count(c) > 1:
            raise MeasurementError(f"{source}, row {line}: column {c!r} appears {header.count(c)} times")
    for c in header:
        if c not in COLUMNS:
            hint = ""
            low = c.lower()
            if low in COLUMNS:
                hint = f" (did you mean {low}?)"
            elif low in ("theta1", "theta2", "theta3", "theta_1", "theta_2", "theta_3"):
                hint = f" (angles are in degrees: theta{low[-1]}_deg)"
            raise MeasurementError(f"{source}, row {line}: unknown column {c[:40]!r}{hint}; the columns "
                                   f"are {','.join(COLUMNS)}")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise MeasurementError(f"{source}, row {line}: no column {', '.join(missing)} (the header must "
                               f"name {','.join(COLUMNS)}; leave a cell empty for a coordinate not "
                               "measured)")


def read_measurements(path) -> Measurements:
    """The measurements of the file ``path`` (see the module)."""
    name = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else path
    if not isinstance(name, str):
        raise MeasurementError(f"measurement file name {path!r} must be a path")
    source = f"measurement file {name!r}"
    try:
        size = os.stat(name).st_size
        if size > MAX_BYTES:
            raise MeasurementError(f"{source} is {size / 1e6:.0f} MB, above the {MAX_BYTES / 1e6:.0f} MB "
                                   "a measurement file may have")
        with open(name, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except MeasurementError:
        raise
    except IsADirectoryError:
        raise MeasurementError(f"{source} is a directory, not a file") from None
    except FileNotFoundError:
        raise MeasurementError(f"{source} does not exist") from None
    except OSError as exc:
        raise MeasurementError(f"{source} cannot be read: {exc.strerror or exc}") from None
    return parse_measurements(_decode(data, source), source=source)


def _num(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def measurements_csv(theta, values=None, *, frame=None) -> str:
    """The text of a measurement file: ``theta`` (n, 3) radians; ``values`` (n, 3) with NaN
    for what was not measured, or None for a plan (x, y, z left empty to fill in).  With
    ``frame`` (a :class:`deltalib.frames.Frame`) ``theta`` and ``values`` are the thesis
    frame's and are written in that frame (the machine's angles and positions)."""
    th = np.asarray(theta, float)
    val = np.full(th.shape, np.nan) if values is None else np.asarray(values, float)
    if frame is not None and not frame.is_thesis:
        th = frame.angles_from_thesis(th)
        val = frame.from_thesis(val)
    th = np.rad2deg(th)
    out = io.StringIO()
    out.write(",".join(COLUMNS) + "\n")
    for t, v in zip(th, val):
        out.write(",".join([repr(float(x)) for x in t] + [_num(x) for x in v]) + "\n")
    return out.getvalue()


def write_measurements(path, theta, values=None, *, frame=None) -> None:
    """Write :func:`measurements_csv` (in ``frame``, by default the thesis frame) to
    ``path`` atomically (a temporary file in the same folder, then renamed over it)."""
    path = Path(path)
    text = measurements_csv(theta, values, frame=frame)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
