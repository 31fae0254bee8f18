"""The entry point of the command line: ``deltalib`` (the console script) and ``python -m
deltalib`` both run :func:`main`.

Its first lines install the handlers of SIGINT and SIGTERM (:func:`deltalib.interrupt.install`),
before numpy, scipy, pymoo or numba are imported: a Ctrl-C or a SIGTERM during the second
or so of imports is recorded like a later one and ends the same way, with the one line
``interrupted`` and status 130 or 143, as soon as the imports are done.  This module and
the package's ``__init__`` import only the standard library, so that nothing heavy runs
before the handlers are in place.  Once the command has written its answer, further
signals are ignored, so that the process ends with the command's own status (a handler
written in Python would be reset to the default action while the interpreter shuts down).
"""

from __future__ import annotations

import sys

from . import interrupt


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns its exit status."""
    interrupt.install()
    from .cli import main as run  # numpy, scipy, pymoo: after the handlers

    status = run(argv)
    interrupt.quiet()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader that went away: the status stands
            pass
    return status
