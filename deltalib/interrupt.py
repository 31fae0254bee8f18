"""Interruption: Ctrl-C (SIGINT) and SIGTERM are recorded when they arrive and acted on
at safe points, never inside compiled code.

Why the handlers only record.  Python runs a signal's handler in the main thread at the
next bytecode it executes, and compiled code executes bytecode too: numba's boxing of a
compiled function's returned arrays calls ``numba.core.serialize._numba_unpickle`` (a
Python function) for each array's type and passes the answer on unchecked, LLVM calls
back into Python while numba loads or compiles a kernel, finalizers run wherever objects
are freed.  A handler that raises there makes ``_numba_unpickle`` return NULL, which
numba hands to numpy as the array's type (a segmentation fault), or leaves an exception
set under a result (a ``SystemError`` "returned a result with an exception set", after
which every call of that kernel fails the same way), or is printed as "Exception
ignored" and lost.  So the handlers of :func:`install` and :func:`handlers` only note
which signal arrived, and the work loops call :func:`check` at safe points: around each
bounded call of the kernels (at most 2^20 points, :func:`compiled`, see
:mod:`deltalib.kernels.drivers`), for each design Level 1 evaluates and each
generation, at each of Brent's evaluations in Level 2, for each slab or chunk of the
numpy paths, for each sub-box of the tolerance's certified bound, every
:data:`deltalib.atlas.WAIT_S` while the atlas waits for its cells, and once a command has
its answer.  :func:`check` raises :class:`KeyboardInterrupt` (SIGINT) or
:class:`Terminated` (SIGTERM) there, from Python, so that every clean-up written for
Ctrl-C (a checkpoint's last write, the atlas's cluster) runs for both.  Should no safe
point come for :data:`GRACE_S` seconds (the kernels' first compilation, once per clone),
the command line's watchdog ends the process with the same line and status.

Library use (a notebook, a script without handlers of its own): :func:`deferred` holds
a signal that arrives inside its block, when the handler in place is a Python function
(Python's default SIGINT handler, which raises KeyboardInterrupt, is one), and hands it
to that handler at the next :func:`check` or at the block's end.  The kernel drivers'
calls and the long entry points (:func:`deltalib.design.design`,
:func:`deltalib.level1.level1`, :func:`deltalib.level2.level2`,
:func:`deltalib.atlas.run_atlas`) run inside it, so that Ctrl-C stops a design in a
notebook at a safe point too.

Exit statuses: :data:`EXIT_SIGINT` = 130 and :data:`EXIT_SIGTERM` = 143 (128 + the
signal's number, as a shell reports a process killed by it).

Only the standard library is imported here: the entry point installs the handlers
before numpy, scipy or numba are imported (:mod:`deltalib.entry`).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from contextlib import contextmanager
from functools import wraps

__all__ = ["Terminated", "EXIT_SIGINT", "EXIT_SIGTERM", "install", "handlers", "check",
           "pending", "deferred", "deferring", "compiled", "patient", "interrupt_in",
           "exit_status", "quiet"]

EXIT_SIGINT = 128 + int(signal.SIGINT)
EXIT_SIGTERM = 128 + int(signal.SIGTERM)
_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Signals received and not yet acted on, in their order (appending is atomic).
_received: list[int] = []


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by :func:`check` at a safe point."""


def _record(signum, frame) -> None:
    """The handler: note the signal, nothing else (it may run inside compiled code)."""
    _received.append(signum)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _recording() -> bool:
    return signal.getsignal(signal.SIGTERM) is _record and signal.getsignal(signal.SIGINT) is _record


def _set_handlers() -> None:
    signal.signal(signal.SIGINT, _record)
    signal.signal(signal.SIGTERM, _record)  # last: a caught SIGTERM means both are set


#: A signal not acted on within this many seconds ends the process (:func:`install`).
GRACE_S = 2.0
_watching = threading.Event()
_patient = [0]  # blocks of patient() open: the watchdog waits for them


def _watchdog() -> None:
    """The last resort of :func:`install`: when a recorded signal has waited
    :data:`GRACE_S` seconds for a safe point (the main thread is inside something that
    has none: the kernels' first compilation by numba, a long call into a library), end
    the process from this thread: the one line ``interrupted`` and the signal's status.
    Files the commands keep are written atomically, so none is left half written."""
    since = None
    while _watching.is_set():
        time.sleep(0.05)
        if pending() is None or _patient[0]:
            since = None
            continue
        since = time.monotonic() if since is None else since
        if time.monotonic() - since >= GRACE_S and _watching.is_set():
            term = signal.SIGTERM in list(_received)
            try:
                os.write(2, b"interrupted\n")
            finally:
                os._exit(EXIT_SIGTERM if term else EXIT_SIGINT)


def install() -> None:
    """The command line's handlers, for the rest of the process: SIGINT and SIGTERM are
    recorded, and raised by :func:`check` at the command's next safe point.  SIGTERM's is
    installed last, so that a process whose SIGTERM is caught (``SigCgt`` of
    ``/proc/PID/status``) records both.  A daemon thread ends the process should a
    signal wait more than :data:`GRACE_S` seconds for a safe point (:func:`_watchdog`);
    :func:`quiet` stops it."""
    if not _main_thread():
        return
    _set_handlers()
    if not _watching.is_set():
        _watching.set()
        threading.Thread(target=_watchdog, name="deltalib-interrupt", daemon=True).start()


@contextmanager
def patient():
    """A block that has no safe point but ends on its own within seconds and must not be
    cut short (a Dask cluster starting or closing: its worker processes would be left
    behind): the watchdog of :func:`install` waits for it to end, and a signal recorded
    meanwhile is acted on at the next safe point after it."""
    _patient[0] += 1
    try:
        yield
    finally:
        _patient[0] -= 1


def pending() -> int | None:
    """The first signal received and not yet acted on, or None."""
    try:
        return _received[0]
    except IndexError:  # none, or cleared by check() meanwhile
        return None


#: Inside :func:`deferred`: the handlers it replaced (signal -> handler), else None.
_previous: dict | None = None


def check() -> None:
    """Act on a recorded signal, here, and clear the record; nothing when none arrived.

    Under :func:`install` or :func:`handlers`: raise :class:`Terminated` if a SIGTERM
    arrived, else :class:`KeyboardInterrupt`.  Inside :func:`deferred`: call the handler
    that was installed before (Python's default one raises KeyboardInterrupt)."""
    if not _received:
        return
    got = list(dict.fromkeys(_received))
    _received.clear()
    if _previous is None:
        raise Terminated() if signal.SIGTERM in got else KeyboardInterrupt()
    for sig in got:
        handler = _previous.get(sig)
        if callable(handler):
            handler(sig, None)


@contextmanager
def handlers():
    """Inside the block, SIGINT and SIGTERM are recorded and :func:`check` raises them
    (in the main thread; elsewhere nothing is installed).  When :func:`install` has set
    the handlers already (the entry point, before its imports) they are kept, and so is a
    signal recorded during the imports; otherwise the previous handlers come back
    afterwards and a signal not acted on is dropped with them."""
    global _previous
    if not _main_thread() or _recording():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in _SIGNALS}
    outer, _previous = _previous, None
    _set_handlers()
    try:
        yield
    finally:
        _received.clear()
        _previous = outer
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


@contextmanager
def deferred():
    """Hold SIGINT and SIGTERM during the block when their handlers are Python functions
    (Python's default SIGINT handler among them; main thread only; reentrant): a signal
    that arrives is recorded, and :func:`check` inside the block, or the block's end,
    hands it to that handler.  A signal under its default action (SIGTERM, usually) or
    ignored is left as it is: it never runs Python code.  Under :func:`install` or
    :func:`handlers` this does nothing: their handlers record already."""
    global _previous
    if not _main_thread() or _previous is not None or _recording():
        yield
        return
    taken = {}
    for sig in _SIGNALS:
        handler = signal.getsignal(sig)
        if callable(handler) and handler is not _record:
            taken[sig] = handler
            signal.signal(sig, _record)
    if not taken:
        yield
        return
    _previous = taken
    try:
        yield
        check()  # a signal that arrived after the block's last check
    finally:
        _previous = None
        _received.clear()
        for sig, handler in taken.items():
            signal.signal(sig, handler)


def deferring(func):
    """``func`` run inside :func:`deferred` (a decorator for long entry points)."""

    @wraps(func)
    def run(*args, **kwargs):
        with deferred():
            return func(*args, **kwargs)

    return run


@contextmanager
def compiled():
    """Around one bounded call of compiled code (the kernel drivers): a signal recorded
    before it is acted on first; one that arrives during it is held until it returns and
    acted on then, from Python."""
    check()
    with deferred():
        yield
    check()


def interrupt_in(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt that ``exc`` is or was caused by (its ``__cause__`` /
    ``__context__`` chain), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def exit_status(exc: KeyboardInterrupt) -> int:
    """143 for SIGTERM (``exc`` a :class:`Terminated`), else 130."""
    return EXIT_SIGTERM if isinstance(exc, Terminated) else EXIT_SIGINT


def quiet() -> None:
    """Ignore further SIGINT / SIGTERM (while an interrupted command reports and exits,
    and once a command has written its answer, so that the process ends with its own
    status; :func:`handlers` puts the previous handlers back when its block ends)."""
    if _main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _watching.clear()  # the command reports now: nothing is left to stop
