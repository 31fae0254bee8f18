"""Interruption under stress: SIGINT or SIGTERM at random moments, beside a CPU-hungry
process, to each long command (design, level2, tolerance --box with and without the
33-parameter options, atlas, calibrate and calibrate --plan, cycle --box).

Each run starts the command, waits until its entry point has installed the signal
handlers (SIGTERM caught in ``/proc/PID/status``: the first lines of deltalib.entry, before
numpy is imported; a signal before that meets the interpreter's defaults, which no code
of ours can change), then waits a random time and sends the signal.  The delays are
drawn up to a multiple of a whole minimal run measured first on the same machine (a
level2 over 8 points: the imports, the kernels' first load, a few compiled calls, the
exit), so that on a quiet machine and a busy one alike they cover the imports, the
kernels' load and the work itself.  Every run must end with 130
(SIGINT) or 143 (SIGTERM) and the one line ``interrupted`` on stderr: never a negative
status (a crash, or death by the signal), never a traceback.  A run that finished before
its signal is not the command's fault, but it proves nothing: the runs are counted, and
most must have been interrupted (the workloads run for many times the longest delay).

``DELTALIB_STRESS_RUNS`` sets the number of runs (default 16, two per command, about a
minute and a half on a quiet machine here); ``make stress`` runs hundreds with two
CPU-hungry processes
(``DELTALIB_STRESS_HOGS``).
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import run_cli, start_cli

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="Linux /proc")

RUNS = int(os.environ.get("DELTALIB_STRESS_RUNS", "16"))
HOGS = int(os.environ.get("DELTALIB_STRESS_HOGS", "1"))
SEED = int(os.environ.get("DELTALIB_STRESS_SEED", str(int(time.time()))))

G = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
DESIGN = "[workspace]\ngrid = [20, 20, 12]\n[ga]\npopulation = 12\ngenerations = 2000\n"
ATLAS = ("[workspace]\ngrid = [10, 10, 6]\n[ga]\npopulation = 8\ngenerations = 5000\n"
         "[atlas]\nboxes = [[40, 40, 30]]\ntargets = [[0.175, 0.175, 0.2]]\nseeds = [1, 2]\n")
# (command line, longest delay after the handlers are in place, in minimal runs); the
# atlas's local cluster takes a few more seconds to start
WORKLOADS = {
    "design": (lambda d: ["design", "--config", str(d / "design.toml"), "--json"], 1.5),
    "level2": (lambda d: ["level2", *G, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2",
                          "--grid", "300,300,100", "--json"], 1.5),
    "tolerance": (lambda d: ["tolerance", *G, "--box", "40,40,30", "--tol-length", "0.01",
                             "--max-boxes", "100000", "--json"], 1.5),
    "atlas": (lambda d: ["atlas", "--config", str(d / "atlas.toml"), "--out", str(d / "atlas_out"),
                         "--workers", "1", "--json"], 3.0),
    # the heights and tilts, after homing, the allocation and its worst-case checks
    "tolerance33": (lambda d: ["tolerance", *G, "--box", "40,40,30", "--tol-length", "0.01",
                               "--tol-height", "0.01", "--tol-tilt-deg", "0.01", "--after-homing",
                               "--accuracy", "0.175,0.175,0.2", "--allocate", "--max-boxes", "100000",
                               "--json"], 1.5),
    # the fit of 12000 measured poses and its 20-fold validation (3000 poses and 10 folds
    # could end before a signal 3.4 s in, on a quiet machine)
    "calibrate": (lambda d: ["calibrate", *G, "--measurements", str(d / "poses.csv"), "--folds", "20",
                             "--out", str(d / "built.toml"), "--json"], 1.5),
    "plan": (lambda d: ["calibrate", *G, "--plan", "60", "--box", "40,40,30", "--candidates", "20000",
                        "--index", "O2", "--out", str(d / "plan.csv"), "--json"], 1.5),
    # the shortest cycle time by bisection over 4800 placements
    "cycle": (lambda d: ["cycle", *G, "--unit", "cm", "--motor", "max_torque_Nm=3,max_speed_rpm=3000,gear=10",
                         "--masses", "platform_kg=0.5,payload_kg=0.2,arm_kg=0.3,rod_kg=0.03",
                         "--box", "40,40,30", "--grid", "20,20,12", "--json"], 1.5),
}
MINIMAL = ["level2", *G, "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2", "--grid", "2,2,2"]


def handlers_installed(pid: int) -> bool:
    """SIGTERM is caught (the entry point's handlers are in), or the process is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except (FileNotFoundError, ProcessLookupError):
        return True
    return False


@pytest.fixture(scope="module")
def hogs():
    """CPU-hungry processes beside the runs (a slow, busy machine)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(HOGS)]
    yield procs
    for p in procs:
        p.kill()
        p.wait()


def write_poses(path):
    """12000 poses of a robot built off the case study's, measured with 0.001 cm of noise."""
    import math

    from deltalib import calibration as cal
    from deltalib import robot as rb
    from deltalib.geometry import Geometry

    nominal = rb.Robot.nominal(Geometry(*(float(v) for v in G[1::2])), unit="cm")
    built = cal.built_robot(nominal, 0.01, math.radians(0.01), math.radians(0.05), seed=1)
    theta = cal.poses_in_box(nominal, 12000, (40, 40, 30), seed=2)
    cal.write_measurements(path, theta, cal.simulate(built, theta, noise=0.001, seed=3).values)


def one_run(name, folder, rng, minimal_s):
    args, longest = WORKLOADS[name]
    sig = rng.choice([signal.SIGINT, signal.SIGTERM])
    delay = rng.uniform(0.0, longest * minimal_s)
    proc = start_cli(*args(folder))
    t0 = time.monotonic()
    while not handlers_installed(proc.pid):
        assert time.monotonic() - t0 < 60, "the handlers were never installed"
        time.sleep(0.001)
    time.sleep(delay)  # the random moment itself, not a wait for a state
    sent = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=300)
    return {"command": name, "signal": sig.name, "delay": delay, "status": proc.returncode,
            "stop": time.monotonic() - sent, "stdout": out, "stderr": err,
            "want": 130 if sig == signal.SIGINT else 143}


def verdict(run) -> str:
    """"interrupted", "finished" (before its signal) or why the run failed."""
    status, err = run["status"], run["stderr"]
    if "Traceback" in err or "Exception ignored" in err:
        return "traceback"
    if status == 0:
        json.loads(run["stdout"])  # a complete answer
        return "finished"
    if status != run["want"]:
        return f"status {status}"
    lines = err.splitlines()
    extra = [ln for ln in lines[:-1] if not ln.startswith("dask dashboard: ")]
    if extra and "UserWarning: Port 8787 is already in use." in extra[0]:
        extra = extra[4:]  # another cluster on this machine has the dashboard's port
    if not lines or lines[-1] != "interrupted" or extra or run["stdout"]:
        return "output"
    return "interrupted"


def test_random_signals_always_end_as_interrupted(tmp_path, hogs):
    (tmp_path / "design.toml").write_text(DESIGN)
    (tmp_path / "atlas.toml").write_text(ATLAS)
    write_poses(tmp_path / "poses.csv")
    t0 = time.monotonic()
    assert run_cli(*MINIMAL, timeout=300).returncode == 0
    minimal_s = time.monotonic() - t0
    rng = random.Random(SEED)
    names = [list(WORKLOADS)[k % len(WORKLOADS)] for k in range(RUNS)]
    rng.shuffle(names)
    runs = []
    for name in names:
        run = one_run(name, tmp_path, rng, minimal_s)
        run["verdict"] = verdict(run)
        runs.append(run)
    print(f"\nstress: {len(runs)} runs (seed {SEED}, {HOGS} CPU-hungry process(es) beside; a "
          f"whole minimal run took {minimal_s:.2f} s; delays up to {WORKLOADS['design'][1]:g} "
          f"and, for the atlas, {WORKLOADS['atlas'][1]:g} times that)")
    for name in WORKLOADS:
        mine = [r for r in runs if r["command"] == name]
        counts = {v: sum(r["verdict"] == v for r in mine) for v in ("interrupted", "finished")}
        stops = sorted(r["stop"] for r in mine if r["verdict"] == "interrupted")
        print(f"  {name:<11} {len(mine):>4} runs: {counts['interrupted']:>4} interrupted, "
              f"{counts['finished']} finished first, {len(mine) - sum(counts.values())} failed; "
              f"stop after the signal: median {stops[len(stops) // 2] if stops else 0:.2f} s, "
              f"longest {stops[-1] if stops else 0:.2f} s")
    failed = [r for r in runs if r["verdict"] not in ("interrupted", "finished")]
    for r in failed:
        print(f"  FAILED {r['command']} {r['signal']} after {r['delay']:.2f} s: {r['verdict']}\n{r['stderr'][-2000:]}")
    assert not failed, [(r["command"], r["signal"], round(r["delay"], 2), r["verdict"]) for r in failed]
    interrupted = sum(r["verdict"] == "interrupted" for r in runs)
    assert interrupted >= 0.9 * len(runs), f"only {interrupted} of {len(runs)} runs were interrupted"
