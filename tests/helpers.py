"""Helpers shared by the test modules (imported as ``helpers``: pytest puts ``tests/`` on
the path of the modules it collects there).

* :func:`run_cli` / :func:`start_cli`: the command line of this tree (``python -m
  deltalib`` with the tree first on ``PYTHONPATH``), run to its end or started;
* :func:`run_cli_batch`: many command lines run one after the other by
  :func:`deltalib.cli.main` in one fresh interpreter (its imports paid once);
* :func:`boundary_point`: a point on the boundary of W to the last bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DELTALIB = [sys.executable, "-m", "deltalib"]


def cli_env(**extra) -> dict:
    """The environment of a command line run: this tree's deltalib first, and ``extra``."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, **extra}


def run_cli(*args, timeout: float = 300, env: dict | None = None, **kw) -> subprocess.CompletedProcess:
    """Run ``deltalib ARGS`` to its end; stdout and stderr captured as text.

    ``timeout`` (s) only guards against a hang: it is no assertion of speed, and is set
    far above what a busy 2-core machine running the tests in parallel needs."""
    return subprocess.run([*DELTALIB, *args], capture_output=True, text=True, timeout=timeout,
                          env=cli_env() if env is None else env, **kw)


_BATCH = r"""
import contextlib, io, json, sys, warnings
from deltalib.cli import main
results = {}
for name, argv in json.load(sys.stdin).items():
    warnings.simplefilter("default")  # each case shows its warnings, as a fresh process would
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exc:
            status = exc.code if isinstance(exc.code, int) else 1
    results[name] = [status, out.getvalue(), err.getvalue()]
json.dump(results, sys.stdout)
"""


def run_cli_batch(cases: dict, timeout: float = 600) -> dict:
    """Run each command line of ``cases`` (name -> argv list) through
    :func:`deltalib.cli.main`, one after the other in one fresh interpreter of this tree,
    stdout and stderr captured per case: name -> ``CompletedProcess`` (returncode, stdout,
    stderr).  The interpreter itself must write nothing else on stderr."""
    p = subprocess.run([sys.executable, "-c", _BATCH], input=json.dumps(cases), capture_output=True,
                       text=True, timeout=timeout, env=cli_env())
    assert p.returncode == 0 and p.stderr == "", p.stderr[-3000:]
    return {name: subprocess.CompletedProcess(cases[name], status, out, err)
            for name, (status, out, err) in json.loads(p.stdout).items()}


def start_cli(*args, env: dict | None = None) -> subprocess.Popen:
    """Start ``deltalib ARGS`` (stdout and stderr piped, text), for a signal to reach it."""
    return subprocess.Popen([*DELTALIB, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=cli_env() if env is None else env)


def boundary_point(g) -> np.ndarray:
    """A point on the boundary of W to the last bit (a leg stretched: type I singular),
    by bisection along a fixed direction from home."""
    from deltalib.workspace import inside

    d = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    lo, hi = 0.0, 2 * (g.a + g.b)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(g, g.home + mid * d) else (lo, mid)
    return g.home + lo * d
