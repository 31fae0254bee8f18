"""Ctrl-C (SIGINT) and SIGTERM: a command stops soon, even inside the compiled kernels,
prints the one line ``interrupted``, exits 130 / 143 without a traceback, and ``design
--checkpoint`` keeps what it finished and resumes to the uninterrupted answer.  The
command line runs in a subprocess, as a user runs it.

No test here waits for a fixed time: each signal is sent once the command shows the
state it is meant to land in (a checkpoint of the wanted stage, the CPU time of a whole
minimal run spent), and a stop is timed against a minimal run of the same command
measured in the same test, not against seconds that depend on the machine."""

import json
import os
import random
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_env, run_cli, start_cli

from deltalib import design as dz
from deltalib import interrupt
from deltalib.cli import main
from deltalib.config import load_config
from deltalib.interrupt import Terminated, interrupt_in

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")

G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]

# Level 1 of some seconds (about 3 s on a quiet 2-core machine); its first checkpoint is
# written after CHECKPOINT_EVERY_S = 1 s of generations, so a signal sent when it appears
# lands in Level 1 with seconds to spare
CONFIG = """
[workspace]
grid = [10, 10, 8]
[ga]
population = 12
generations = 300
seed = 3
"""
# a short Level 1 and a Level 2 of a fraction of a second per member, 12 members
CONFIG_LEVEL2 = """
[workspace]
grid = [60, 60, 40]
[ga]
population = 12
generations = 12
seed = 3
"""
TINY = "[workspace]\ngrid = [4, 4, 3]\n[ga]\npopulation = 4\ngenerations = 2\n"


def wait_until(ready, proc, what, timeout=300):
    """Poll ``ready()`` until it holds (the command still running), every few milliseconds."""
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, (what, proc.communicate())
        assert time.monotonic() - t0 < timeout, f"{what} never happened"
        time.sleep(0.005)


def stop(proc, sig):
    """Send ``sig``; (exit status, stdout, stderr, seconds until it exited)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err, time.monotonic() - t0


def seconds_of(*args):
    """Wall time of a whole run of ``deltalib ARGS`` (imports, kernels, answer, exit)."""
    t0 = time.monotonic()
    p = run_cli(*args, timeout=300)
    assert p.returncode == 0, p.stderr
    return time.monotonic() - t0


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process (``/proc/PID/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def without_seconds(text):
    d = json.loads(text)
    d.pop("seconds")
    return d


def stage_of(key):
    def stage():
        try:
            saved = key.load()
        except Exception:  # noqa: BLE001 - being replaced: read again
            return None
        return saved and saved["stage"]
    return stage


@pytest.fixture(scope="module")
def configs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cfg")
    paths = {}
    for name, text in (("level1", CONFIG), ("level2", CONFIG_LEVEL2), ("tiny", TINY)):
        paths[name] = folder / f"{name}.toml"
        paths[name].write_text(text)
    return paths


@pytest.fixture(scope="module")
def uninterrupted(configs):
    out = {}
    for name in ("level1", "level2"):
        p = run_cli("design", "--config", str(configs[name]), "--json", timeout=300)
        assert p.returncode == 0, p.stderr
        out[name] = without_seconds(p.stdout)
    return out


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_design_keeps_level1_and_resumes(configs, uninterrupted, tmp_path, sig, status):
    config, ck = configs["level1"], tmp_path / "run.ck"
    key = dz._as_checkpoint(ck, load_config(config), "auto")
    proc = start_cli("design", "--config", str(config), "--json", "--checkpoint", str(ck))
    wait_until(lambda: stage_of(key)() == "level1", proc, "a Level 1 checkpoint")
    code, out, err, seconds = stop(proc, sig)
    assert code == status, err
    assert err == "interrupted\n" and out == ""  # one line, no traceback, no JSON
    saved = key.load()  # valid and of this config
    assert saved["stage"] == "level1"
    p = run_cli("design", "--config", str(config), "--json", "--checkpoint", str(ck), timeout=300)
    assert p.returncode == 0, p.stderr
    assert without_seconds(p.stdout) == uninterrupted["level1"]


def test_an_interrupt_in_level2_keeps_the_finished_members(configs, uninterrupted, tmp_path):
    """The signal is sent once two members are in the checkpoint; ten more remain."""
    config, ck = configs["level2"], tmp_path / "run.ck"
    key = dz._as_checkpoint(ck, load_config(config), "auto")
    proc = start_cli("design", "--config", str(config), "--json", "--progress", "--checkpoint", str(ck))

    def two_members():
        try:
            saved = key.load()
        except Exception:  # noqa: BLE001 - being replaced: read again
            return False
        return bool(saved) and saved["stage"] == "level2" and len(saved["members"]) >= 2

    wait_until(two_members, proc, "two finished members")
    code, out, err, seconds = stop(proc, signal.SIGINT)
    assert code == 130 and out == ""
    lines = err.strip().splitlines()
    assert lines[-1] == "interrupted" and "Traceback" not in err
    assert all(line.startswith(("Level 1", "Level 2")) for line in lines[:-1])  # progress lines
    saved = key.load()
    assert 2 <= len(saved["members"]) < len(uninterrupted["level2"]["pareto"])
    p = run_cli("design", "--config", str(config), "--json", "--checkpoint", str(ck), timeout=300)
    assert p.returncode == 0, p.stderr
    assert without_seconds(p.stdout) == uninterrupted["level2"]


def test_a_large_grid_stops_inside_the_kernels(configs, tmp_path):
    """Level 1 over a 256 x 256 x 256 grid (16.8 million points, eight compiled calls a
    design): the signal is sent once the first generation is in the checkpoint, and the
    command stops within one call of the drivers (2^20 points), in less time than a whole
    run of a tiny design takes on the same machine in the same test."""
    cfg, ck = tmp_path / "big.toml", tmp_path / "big.ck"
    cfg.write_text("[workspace]\ngrid = [256, 256, 256]\nbox = [20, 20, 10]\n"
                   "[ga]\npopulation = 8\ngenerations = 50\n")
    key = dz._as_checkpoint(ck, load_config(cfg), "auto")
    proc = start_cli("design", "--config", str(cfg), "--progress", "--checkpoint", str(ck))
    wait_until(lambda: stage_of(key)() == "level1", proc, "the first generation")
    code, out, err, seconds = stop(proc, signal.SIGINT)
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err
    minimal = seconds_of("design", "--config", str(configs["tiny"]), "--json")
    print(f"stopped in {seconds:.2f} s; a whole tiny design: {minimal:.2f} s")
    assert seconds < minimal


def test_sigterm_on_another_command():
    """level2 over 24 million points (0.6 GB, allowed): SIGTERM once the command has spent
    more CPU time than a whole level2 over 8 points takes (imports, the kernels loaded,
    Brent's method), i.e. inside the Brent iterations over the big grid; it stops with
    143 and the one line, in less time than that whole small run."""
    level2 = ["level2", *G, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    minimal = seconds_of(*level2, "--grid", "2,2,2")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    minimal_cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    proc = start_cli(*level2, "--grid", "400,300,200", "--max-memory-gb", "3")
    wait_until(lambda: cpu_seconds(proc.pid) > minimal_cpu + 0.5, proc, "the Brent iterations")
    code, out, err, seconds = stop(proc, signal.SIGTERM)
    assert (code, out, err) == (143, "", "interrupted\n")
    print(f"stopped in {seconds:.2f} s; a whole level2 over 8 points: {minimal:.2f} s")
    assert seconds < minimal


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_inside_a_finalizer_still_stops_the_command(monkeypatch, capsys, sig, status):
    """A signal that arrives while a ``__del__`` runs (numba's first compilation frees
    LLVM objects that way) is recorded there, not raised where Python cannot propagate it
    ("Exception ignored in ..."), and the command stops at its next safe point: one line,
    130 / 143, no output."""
    ran_on, checks = [], []

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), sig)  # the handler runs here, inside the finalizer
            checks.append(interrupt.pending())

    def design_with_a_finalizer(*args, **kwargs):
        Finalized()  # freed at once
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0:
            interrupt.check()  # the safe points of the work
        ran_on.append(time.monotonic() - t0)
        raise AssertionError("the command ran on after the interrupt")

    monkeypatch.setattr("deltalib.cli.design", design_with_a_finalizer)
    assert main(["design", "--json"]) == status
    assert checks == [sig] and not ran_on  # recorded in the finalizer, acted on after it
    assert capsys.readouterr() == ("", "interrupted\n")


def test_interrupts_in_process(monkeypatch, capsys):
    """main() on a KeyboardInterrupt, a Terminated, and an interrupt wrapped by other code
    (a SystemError caused by it): one line, 130 / 143; the handlers are put back."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)

    def raising(exc):
        def f(*a, **k):
            raise exc
        return f

    def wrapped():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<dispatcher> returned a result with an exception set") from ki

    cases = [(KeyboardInterrupt(), 130), (Terminated(), 143)]
    for exc, status in cases:
        monkeypatch.setattr("deltalib.cli.design", raising(exc))
        assert main(["design", "--json"]) == status
        assert capsys.readouterr().err == "interrupted\n"
    monkeypatch.setattr("deltalib.cli.design", lambda *a, **k: wrapped())
    assert main(["design", "--json"]) == 130
    assert capsys.readouterr().err == "interrupted\n"
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    try:
        wrapped()
    except SystemError as exc:
        assert isinstance(interrupt_in(exc), KeyboardInterrupt)
    assert interrupt_in(ValueError("x")) is None
    # a bug: one line, status 1
    monkeypatch.setattr("deltalib.cli.design", raising(ZeroDivisionError("boom")))
    assert main(["design"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "ZeroDivisionError: boom" in err


def test_a_signal_after_the_answer_is_computed_is_still_an_interrupt(monkeypatch, capsys):
    """A signal recorded after the command's last safe point stops it before its answer
    is written: the one line and 143, nothing on stdout."""

    def ik_then_sigterm(g, point):
        os.kill(os.getpid(), signal.SIGTERM)
        return np.zeros(3)

    monkeypatch.setattr("deltalib.cli.ik", ik_then_sigterm)
    assert main(["ik", *G, "--point", "0,0,70"]) == 143
    assert capsys.readouterr() == ("", "interrupted\n")


def test_deferred_holds_a_signal_until_a_safe_point():
    """Library use (a notebook): inside deferred() Python's default SIGINT handler does
    not run where the signal lands; check() hands the signal to it, which raises
    KeyboardInterrupt there.  SIGTERM under its default action is left alone, and the
    handlers are put back."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert before[0] is signal.default_int_handler  # pytest leaves Python's default
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            assert signal.getsignal(signal.SIGTERM) is before[1]
            os.kill(os.getpid(), signal.SIGINT)
            steps.append("after the signal")  # the handler did not raise at the kill
            interrupt.check()
            steps.append("after the check")
    assert steps == ["after the signal"]
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    # a signal after the block's last check is acted on at the block's end
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            steps.append("end of the block")
    assert steps[-1] == "end of the block" and interrupt.pending() is None


def test_signals_during_kernel_calls_never_break_them():
    """The root cause of the crash: numba's boxing of a compiled function's returned
    arrays calls back into Python, and a handler that raised there made the call return
    NULL into numpy (a segmentation fault) or left an exception set under its result (a
    SystemError, and numba's state broken for every later call).  With the handlers only
    recording, signals sent every few milliseconds while the kernels run make each call
    either return its answer or raise KeyboardInterrupt at a safe point, never anything
    else, and a call afterwards still gives the same answer."""
    from deltalib.backend import kernels
    from deltalib.kernels.status import ERRORS

    d = kernels()
    xs, ys, zs = np.linspace(-20, 20, 64), np.linspace(-20, 20, 48), np.linspace(55, 85, 32)
    g = (39.9863, 79.9235, 10.0166, 9.9834, 0.999, 0.002)
    reference = d.reduce_axes(ERRORS, xs, ys, zs, *g).values
    main_thread, done = threading.main_thread().ident, threading.Event()

    def sender():
        rng = random.Random(1)
        while not done.is_set():
            time.sleep(rng.uniform(0.0005, 0.005))
            signal.pthread_kill(main_thread, signal.SIGINT)

    outcomes = {"answer": 0, "interrupted": 0}
    with interrupt.handlers():
        thread = threading.Thread(target=sender, daemon=True)
        thread.start()
        try:
            for _ in range(400):
                try:
                    values = d.reduce_axes(ERRORS, xs, ys, zs, *g).values
                except KeyboardInterrupt:
                    outcomes["interrupted"] += 1
                else:
                    np.testing.assert_array_equal(values, reference)
                    outcomes["answer"] += 1
        finally:
            done.set()
            thread.join()  # its last signal is recorded here, and dropped with the handlers
    assert outcomes["interrupted"] > 0, outcomes
    np.testing.assert_array_equal(d.reduce_axes(ERRORS, xs, ys, zs, *g).values, reference)


def test_importing_the_entry_point_imports_nothing_heavy():
    """``python -m deltalib`` imports the package, then deltalib.entry, whose first line
    installs the handlers: neither may import numpy (or scipy, numba) before that."""
    code = ("import sys, deltalib, deltalib.entry, deltalib.interrupt\n"
            "print(sorted(m for m in ('numpy', 'scipy', 'numba', 'pymoo') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(),
                       timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_the_console_script_stops_cleanly_during_its_imports(sig, status):
    """The installed ``deltalib`` script (deltalib.entry:main): a signal sent as soon as
    its handlers are in, while numpy and the rest are being imported, ends as 130 / 143
    with the one line."""
    script = Path(sys.executable).with_name("deltalib")
    if not script.exists():
        pytest.skip("deltalib is not installed as a console script in this environment")
    proc = subprocess.Popen([str(script), "level2", *G, "--box", "40,40,30", "--accuracy",
                             "0.175,0.175,0.2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=cli_env())
    wait_until(lambda: _caught(proc.pid, signal.SIGTERM), proc, "the handlers")
    code, out, err, _ = stop(proc, sig)
    assert (code, out, err) == (status, "", "interrupted\n")


def _caught(pid: int, sig) -> bool:
    """Whether the process catches ``sig`` (``SigCgt`` of ``/proc/PID/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    return False


# --- the safe points of the long library loops -------------------------------------------
def _safe_points(monkeypatch, module_file, stop_at=None):
    """Count the calls of interrupt.check() made from ``module_file`` (a path's tail); with
    ``stop_at``, the call of that number raises KeyboardInterrupt there, as a signal
    recorded before it would."""
    calls = []
    real = interrupt.check

    def check():
        if sys._getframe(1).f_code.co_filename.endswith(module_file):
            calls.append(1)
            if stop_at is not None and len(calls) == stop_at:
                raise KeyboardInterrupt
        real()

    monkeypatch.setattr(interrupt, "check", check)
    return calls


def _reaches_safe_points(monkeypatch, module_file, run, at_least):
    """``run()`` calls check() from ``module_file`` at least ``at_least`` times, and an
    interrupt at its middle safe point propagates out of it (nothing swallows it)."""
    calls = _safe_points(monkeypatch, module_file)
    run()
    n = len(calls)
    assert n >= at_least, (module_file, n, at_least)
    _safe_points(monkeypatch, module_file, stop_at=max(1, n // 2))
    with pytest.raises(KeyboardInterrupt):
        run()
    return n


def test_the_calibration_loops_reach_safe_points(monkeypatch):
    """calibrate: every new evaluation of the least-squares fit and every validation fold;
    calibrate --plan: every step of the exchange (numpy over all candidates)."""
    import math

    from deltalib import calibration as cal
    from deltalib import robot as rb
    from deltalib.calibration import plan as pl
    from deltalib.geometry import Geometry

    nominal = rb.Robot.nominal(Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834), unit="cm")
    built = cal.built_robot(nominal, 0.01, math.radians(0.01), math.radians(0.05), seed=1)
    data = cal.simulate(built, cal.poses_in_box(nominal, 40, (40, 40, 30), seed=2), noise=0.001, seed=3)
    ident = cal.identifiability(nominal, data).identified
    fit = cal.fit_parameters(nominal, data, ident)
    # one safe point per new parameter vector: at least one per evaluation but the last
    _reaches_safe_points(monkeypatch, "calibration/fit.py",
                         lambda: cal.fit_parameters(nominal, data, ident), fit.nfev - 1)
    _reaches_safe_points(monkeypatch, "calibration/fit.py",
                         lambda: cal.cross_validate(nominal, data, ident, 3), 3)
    n = 12
    _reaches_safe_points(monkeypatch, "calibration/plan.py",
                         lambda: pl.plan(nominal, n, (40, 40, 30), n_candidates=300), n)


def test_the_shortest_cycle_bisection_reaches_safe_points(monkeypatch):
    """cycle --box: each bisection step is numpy over every placement and sample."""
    from deltalib.dynamics import Dynamics, Masses, Motor
    from deltalib.geometry import Geometry
    from deltalib.motion import Cycle, CycleProfile, placements

    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    motor = Motor(max_torque_Nm=3.0, inertia_kgm2=1.2e-4, gear=10)
    d = Dynamics(g, Masses(platform_kg=0.5, payload_kg=0.5, arm_kg=0.6, rod_kg=0.05), motor, unit="cm")
    centres = placements([40, 40, 30], g.home, 0.01, scale=1.0, grid=(3, 2, 2))
    prof = CycleProfile(d, [Cycle(c, 0.01) for c in centres], samples=60)
    # from hi / 1000 to a relative width of 1e-12 on a log scale: log2(ln(1e3) / 1e-12) > 40 steps
    _reaches_safe_points(monkeypatch, "deltalib/motion.py", lambda: prof.min_cycle_times(motor), 40)


@pytest.mark.parametrize("method", ["vertex", "optimize"])
def test_the_worst_case_search_reaches_safe_points(monkeypatch, method):
    """tolerance --box: the vertex search (each flip), the local ascent (each step) and
    the continuous local maximisation (each evaluation), on the numpy path (the numba one
    has the compiled calls' safe points too)."""
    from deltalib.geometry import Geometry
    from deltalib.tolerance import tolerance_vector, worst_case

    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    pts = g.home + np.array([[0.0, 0.0, 0.0], [10.0, -5.0, 8.0], [-12.0, 9.0, -6.0]])
    tol = tolerance_vector(0.01, np.radians(0.02), np.radians(0.01))
    # 4 objectives x 2 starts of the flip ascent, each at least one step
    _reaches_safe_points(monkeypatch, "tolerance/estimators.py",
                         lambda: worst_case(g, pts, tol, method=method, backend="numpy"),
                         8 + (3 * 4 if method == "optimize" else 0))
