"""Reading a firmware configuration's text: the file, its size, that it is text.

Shared by :mod:`deltalib.firmware.klipper` and :mod:`deltalib.firmware.smoothieware`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .machine import FirmwareError

__all__ = ["read_text", "check_text", "number", "MAX_BYTES"]

#: Largest configuration accepted, bytes (a printer.cfg is a few kB).
MAX_BYTES = 4_000_000


def check_text(text, source: str) -> str:
    """``text`` as a str of configuration text, or :class:`FirmwareError` naming ``source``:
    not a str, too large, or holding a NUL or other control character (binary data)."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FirmwareError(f"{source} is not UTF-8 text (byte {exc.start}: "
                                f"{text[exc.start:exc.start + 1]!r})") from None
    if not isinstance(text, str):
        raise FirmwareError(f"{source}: a configuration is text, got {type(text).__name__}")
    if len(text) > MAX_BYTES:
        raise FirmwareError(f"{source} holds {len(text):,} characters, more than the {MAX_BYTES:,} a "
                            "configuration may (is it the right file?)")
    for i, ch in enumerate(text):
        if ch < " " and ch not in "\t\n\r\f\v":
            line = text.count("\n", 0, i) + 1
            raise FirmwareError(f"{source} is not text: control character {ch!r} on line {line}")
    return text[1:] if text.startswith("\ufeff") else text


def read_text(path, what: str) -> tuple[str, str]:
    """``(text, source)`` of the configuration file ``path``; ``source`` names it in
    messages ("klipper config 'printer.cfg'").  A file that is missing, a directory,
    unreadable, too large or not text raises :class:`FirmwareError`, one line."""
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise FirmwareError(f"{what} name {path!r} must be a path")
    name = str(path)
    source = f"{what} {name!r}"
    p = Path(path)
    try:
        size = p.stat().st_size
        if p.is_dir():
            raise FirmwareError(f"{source} is a directory, not a file")
        if size > MAX_BYTES:
            raise FirmwareError(f"{source} has {size:,} bytes, more than the {MAX_BYTES:,} a configuration "
                                "may (is it the right file?)")
        with p.open("rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise FirmwareError(f"{source} does not exist") from None
    except PermissionError:
        raise FirmwareError(f"{source} cannot be read: permission denied") from None
    except IsADirectoryError:
        raise FirmwareError(f"{source} is a directory, not a file") from None
    except OSError as exc:
        raise FirmwareError(f"{source} cannot be read: {exc.strerror or exc}") from None
    return check_text(data, source), source


def number(text: str, where: str, *, positive: bool = False, integer: bool = False,
           at_least: float | None = None):
    """One number of a configuration, or :class:`FirmwareError` naming ``where`` (the file,
    the section and the key) and the value: finite, positive when asked, an integer when
    asked (Klipper's getint: no decimal point)."""
    t = text.strip()
    if integer:
        try:
            if "_" in t:
                raise ValueError(t)
            v = int(t, 10)
        except ValueError:
            raise FirmwareError(f"{where} = {t!r:.60} is not an integer") from None
    else:
        try:
            if "_" in t:
                raise ValueError(t)
            v = float(t)
        except ValueError:
            raise FirmwareError(f"{where} = {t!r:.60} is not a number") from None
        if not math.isfinite(v):
            raise FirmwareError(f"{where} = {t!r:.60} is not finite")
    if positive and not v > 0:
        raise FirmwareError(f"{where} = {t!r:.60} must be positive")
    if at_least is not None and v < at_least:
        raise FirmwareError(f"{where} = {t!r:.60} must be at least {at_least:g}")
    return v
