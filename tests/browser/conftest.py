"""The browser tests' summary: the page weights and load times that test_book measured,
printed at the end of the run even under ``-q`` (so that CI's log shows the margins).

Under pytest-xdist (``make browser`` runs the test files in parallel processes) test_book
runs in a worker: the worker hands its lines to the controlling process through xdist's
``workeroutput``, and the controller prints them."""

import sys

import pytest

_KEY = "deltalib_page_weights"
_FROM_WORKERS: list[str] = []


def _lines() -> list[str]:
    book = sys.modules.get("test_book")
    return book.weights_report() if book is not None else []


def pytest_sessionfinish(session):
    out = getattr(session.config, "workeroutput", None)
    if out is not None:  # an xdist worker
        out[_KEY] = _lines()


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """xdist's controller: a worker has finished (only called when xdist is in use)."""
    _FROM_WORKERS.extend(getattr(node, "workeroutput", {}).get(_KEY, []))


def pytest_terminal_summary(terminalreporter):
    lines = _lines() + _FROM_WORKERS
    if lines:
        terminalreporter.write_sep("-", "page weights")
        # each process's report starts with the same header line: print it once
        header = [line for line in lines if not line.startswith(" ")]
        for line in header[:1] + [line for line in lines if line.startswith(" ")]:
            terminalreporter.write_line(line)
