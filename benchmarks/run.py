"""Speed of deltalib on this machine: the compiled (numba) path against the numpy path.

Run with ``make bench`` (or ``python benchmarks/run.py``; ``--quick`` for a small smoke
run).  Every figure is measured here, in this run, on this machine, whose CPU, core count,
load and numba threads are printed first: quote them with any number taken from here.

Measured:

* IK + FK round trip over 1,000,000 points (vectorised numpy, no loop over points);
* the robot model's IK and FK (deltalib.robot) over 1,000,000 points on both backends, for
  G*'s nominal robot and for a robot built off G* (every one of its 33 parameters
  deviating), beside the drawing's (deltalib.kinematics);
* stiffness indices and geometric errors (Algorithm 1) at 256,000 points, per point and
  reduced over the grid (the per-evaluation cost of Level 1 and Level 2), both backends;
* a 50,000-point stiffness map and error map, as an interactive figure redraws them, for
  G* and for the built robot;
* Level 1 at the thesis's settings (population 20, 400 generations, both objectives over
  the 80 x 80 x 40 grid at every evaluation), Level 2 over the same grid, and the whole
  case study (Level 1, then Level 2 for every Pareto member), with the compiled path;
  Level 2 for the built robot too.

The numpy path runs Level 2 in full.  Level 1 and the case study would take hours with
it, so their numpy figures are extrapolated: the compiled run's wall time with its grid
evaluations replaced by the same number of numpy evaluations, each timed here.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from functools import partial

import numpy as np

from deltalib import accuracy, backend, design, kinematics, objectives, stiffness
from deltalib import robot as rb
from deltalib.config import DesignConfig
from deltalib.geometry import Geometry
from deltalib.workspace import THESIS_GRID, box_grid

THESIS_G = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)  # thesis's selected G*
THESIS_EPS = np.deg2rad(0.1309)  # thesis's eps_d
TARGETS = {"case study": 30.0, "50k map": 0.2, "Level 2": 2.0}  # seconds, issue 7
#: A built robot costs at most this many times its nominal one (issue 20).
BUILT_RATIO = 2.0
#: Typical deviation of each robot parameter (cm, radians) of the benchmark's built robot.
SPREAD = {"R": 0.05, "phi": 0.01, "h": 0.05, "tilt_radial": 0.01, "tilt_vertical": 0.01,
          "a": 0.05, "theta0": 0.01, "b": 0.05, "r": 0.05, "psi": 0.01, "hp": 0.05}


def built_robot(g: Geometry, seed: int = 20) -> rb.Robot:
    """A robot built off the drawing g: every one of its 33 parameters deviates."""
    rng = np.random.default_rng(seed)
    dq = np.concatenate([rng.normal(0.0, SPREAD[p], 3) for p in rb.PARAMETERS])
    return rb.Robot.nominal(g).deviated(dq)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> list[str]:
    import numba
    import scipy

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",)
    return [
        f"CPU            {cpu_model()}",
        f"cores          {cores} usable ({os.cpu_count()} logical)",
        f"load average   {', '.join(f'{x:.2f}' for x in load)} (1, 5, 15 min) at start",
        f"python         {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}",
        f"numba          {numba.__version__}, {backend.threads()} threads",
    ]


def best_of(f, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls, seconds."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


class Timed:
    """Wrap a function, counting calls and their wall time."""

    def __init__(self, f):
        self.f, self.calls, self.seconds = f, 0, 0.0

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return self.f(*args, **kwargs)
        finally:
            self.calls += 1
            self.seconds += time.perf_counter() - t


def row(name, n_points, t_fast, t_numpy, note=""):
    rate = f"{n_points / t_fast:12,.0f} pts/s" if n_points else " " * 18
    ratio = f"x{t_numpy / t_fast:7.1f}" if t_numpy else "        "
    tn = f"{t_numpy:9.4f} s" if t_numpy else " " * 11
    print(f"  {name:<36} {t_fast:9.4f} s {rate}   numpy {tn}  {ratio}  {note}")


def kinematics_rows(g: Geometry, robot: rb.Robot, n: int, repeat: int) -> dict:
    """IK and FK over n points: the drawing's numpy path, and the robot model on both
    backends for g's nominal robot and for ``robot``; prints the rows, returns the times."""
    nominal = rb.Robot.nominal(g)
    rng = np.random.default_rng(1)
    theta = rng.uniform(-0.3, 0.9, size=(n, 3))
    P = {"drawing": kinematics.fk(g, theta), "nominal": rb.fk(nominal, theta, backend="numpy"),
         "built": rb.fk(robot, theta, backend="numpy")}
    assert np.all(np.isfinite(P["built"])), "the built robot assembles at every benchmark angle"
    calls = {
        ("ik", "drawing", "numpy"): lambda: kinematics.ik(g, P["drawing"]),
        ("fk", "drawing", "numpy"): lambda: kinematics.fk(g, theta),
    }
    for who, m in (("nominal", nominal), ("built", robot)):
        for b in ("numba", "numpy"):
            calls[("ik", who, b)] = lambda m=m, who=who, b=b: rb.ik(m, P[who], backend=b)
            calls[("fk", who, b)] = lambda m=m, b=b: rb.fk(m, theta, backend=b)
    for f in calls.values():  # compile, and warm the caches
        f()
    times = {key: best_of(f, repeat) for key, f in calls.items()}
    labels = {"drawing": "the drawing G* (deltalib.kinematics)",
              "nominal": "G*'s nominal robot (deltalib.robot)",
              "built": "a robot built off G* (33 parameters)"}
    print(f"  IK and FK of {n:,} points: the robot model (deltalib.robot) beside the drawing's")
    for what in ("ik", "fk"):
        for who in ("drawing", "nominal", "built"):
            t_fast = times.get((what, who, "numba"))
            t_np = times[(what, who, "numpy")]
            fast = (f"{t_fast:9.4f} s {n / t_fast:12,.0f} pts/s" if t_fast else
                    f"{'(no kernel)':>11} {'':18}")
            print(f"    {what} {labels[who]:<37} {fast}   numpy {t_np:9.4f} s {n / t_np:12,.0f} pts/s")
        r_np = times[(what, "built", "numpy")] / times[(what, "drawing", "numpy")]
        r_fast = times[(what, "built", "numba")] / times[(what, "nominal", "numba")]
        print(f"       built / nominal: numpy x{r_np:.2f} (against the drawing's path), compiled "
              f"x{r_fast:.2f} (against the nominal robot's); target <= {BUILT_RATIO:g}")
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes and 10 generations (a smoke run)")
    args = ap.parse_args(argv)
    quick = args.quick
    grid_n = (20, 20, 10) if quick else THESIS_GRID
    n_roundtrip = 50_000 if quick else 1_000_000
    n_map = 50_000
    repeat = 3

    print("deltalib benchmark" + (" (--quick: reduced sizes, not the issue's figures)" if quick else ""))
    for line in machine():
        print("  " + line)
    g = THESIS_G
    grid = box_grid((40.0, 40.0, 30.0), g.home, grid_n)  # the case study's W_P about G*'s home
    flat = grid.reshape(-1, 3)
    npts = len(flat)
    axes = [np.unique(grid[..., j]) for j in range(3)]  # the same grid, as Level 1 passes it

    # JIT: compile or load every kernel once, on a few points, and say how long it took
    t = time.perf_counter()
    stiffness.stiffness_indices(g, flat[:4], backend="numba")
    stiffness.workspace_indices(g, grid[:2, :2, :2], backend="numba")
    stiffness.grid_indices(g, *(ax[:2] for ax in axes), backend="numba")
    accuracy.geometric_error(g, flat[:4], THESIS_EPS, backend="numba")
    accuracy.workspace_errors(g, grid[:2, :2, :2], THESIS_EPS, backend="numba")
    print(f"  kernels        compiled or loaded from cache in {time.perf_counter() - t:.2f} s "
          f"(threading layer {__import__('numba').threading_layer()})")
    print()
    print(f"  {'':<36} {'compiled':>11} {'':18}   {'':5} {'':11}  {'ratio':>8}")

    # --- IK + FK round trip (numpy; issue 2) ---------------------------------------------
    rng = np.random.default_rng(0)
    theta = rng.uniform(-0.3, 0.9, size=(n_roundtrip, 3))
    P = kinematics.fk(g, theta)

    def roundtrip():
        return kinematics.fk(g, kinematics.ik(g, P))

    t_rt = best_of(roundtrip, repeat)
    err = float(np.abs(roundtrip() - P).max())
    print(f"  IK + FK round trip, {n_roundtrip:,} points (the drawing's numpy path)")
    row("  ik then fk", n_roundtrip, t_rt, None, f"max |fk(ik(P)) - P| = {err:.1e}")

    # --- the robot model's IK and FK (issue 20) -------------------------------------------
    robot = built_robot(g)
    kin = kinematics_rows(g, robot, n_roundtrip, repeat)

    # --- per-point models and their reductions over the grid ------------------------------
    print(f"  over the {npts:,}-point grid of W_P ({' x '.join(map(str, grid_n))})")
    cases = [
        ("stiffness indices, per point", lambda b: stiffness.stiffness_indices(g, flat, backend=b)),
        ("kappa_W, eta_W over the points", lambda b: stiffness.workspace_indices(g, flat, backend=b)),
        ("kappa_W, eta_W (Level 1 objective)", lambda b: stiffness.grid_indices(g, *axes, backend=b)),
        ("geometric errors, per point", lambda b: accuracy.geometric_error(g, flat, THESIS_EPS, backend=b)),
        ("u, v, w of eq. 5.1 (Level 2 step)", lambda b: accuracy.workspace_errors(g, flat, THESIS_EPS, backend=b)),
    ]
    per_eval = {}
    for name, f in cases:
        t_fast = best_of(lambda: f("numba"), repeat)
        t_np = best_of(lambda: f("numpy"), 1 if not quick else repeat)
        per_eval[name] = (t_fast, t_np)
        row("  " + name, npts, t_fast, t_np)
    half = backend.kernels().mirror_rows(flat, g.a, g.b, g.R, g.r)
    print(f"    (the reductions evaluate {half:,} of the {npts:,} points: W_P is symmetric in y)")

    # --- interactive maps -----------------------------------------------------------------
    side = int(round(np.sqrt(n_map)))
    xs = np.linspace(-35, 35, side)
    plane = np.stack(np.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    plane = np.column_stack([plane, np.full(len(plane), g.home[2] + 10.0)])
    nm = len(plane)
    print(f"  a {nm:,}-point map (plane z = {g.home[2] + 10:.1f}, points outside W masked)")
    for name, f in [("stiffness map", lambda m, b: stiffness.stiffness_indices(m, plane, invalid="nan", backend=b)),
                    ("error map", lambda m, b: accuracy.geometric_error(m, plane, THESIS_EPS, invalid="nan",
                                                                       backend=b))]:
        for who, m in (("", g), (" built", robot)):
            f(m, "numba")
            t_fast = best_of(lambda: f(m, "numba"), repeat)
            t_np = best_of(lambda: f(m, "numpy"), repeat)
            per_eval[name + who] = (t_fast, t_np)
            row(f"  {name}{', built robot' if who else ''}", nm, t_fast, t_np,
                f"target <= {TARGETS['50k map']} s")

    # --- Level 2 for G*, both paths -------------------------------------------------------
    cfg = DesignConfig(generations=10, grid=grid_n) if quick else DesignConfig()
    print(f"  Level 2 for the thesis's G* over the {npts:,}-point grid (brentq, eps in "
          f"[{cfg.eps_deg[0]}, {cfg.eps_deg[1]}] deg)")
    l2 = {}
    for b in ("numba", "numpy"):
        timed = Timed(partial(accuracy.workspace_errors, backend=b))
        objectives.workspace_errors, saved = timed, objectives.workspace_errors
        try:
            t = time.perf_counter()
            res = design.level2(g, cfg.targets, box=cfg.box, grid=cfg.grid, eps_deg=cfg.eps_deg,
                                backend=b)
            l2[b] = (time.perf_counter() - t, timed.calls, timed.seconds, res)
        finally:
            objectives.workspace_errors = saved
    (tf, nf, _, rf), (tn, nn, sn, rn) = l2["numba"], l2["numpy"]
    row("  Level 2", None, tf, tn, f"eps_d = {rf.eps_d_deg:.6f} deg (numpy {rn.eps_d_deg:.6f}), "
        f"{nf} grid evaluations; target <= {TARGETS['Level 2']} s")
    numpy_per_l2_eval = sn / nn
    l2b = {}
    for b in ("numba", "numpy"):
        t = time.perf_counter()
        res = design.level2(robot, cfg.targets, box=cfg.box, grid=cfg.grid, eps_deg=cfg.eps_deg, backend=b)
        l2b[b] = (time.perf_counter() - t, res)
    (tbf, rbf), (tbn, rbn) = l2b["numba"], l2b["numpy"]
    row("  Level 2, built robot", None, tbf, tbn, f"eps_d = {rbf.eps_d_deg:.6f} deg (numpy "
        f"{rbn.eps_d_deg:.6f}; G*: {rf.eps_d_deg:.6f}), W_P about its home, every point evaluated")

    # --- the whole case study, compiled; numpy extrapolated -------------------------------
    print(f"  the case study: Level 1 (population {cfg.population}, {cfg.generations} generations, "
          f"objectives over the grid at every evaluation), then Level 2 for every Pareto member")
    # Level 1 evaluates its objectives, and Level 2 its error model, through deltalib.objectives
    w_idx = Timed(stiffness.grid_indices)
    w_err = Timed(accuracy.workspace_errors)
    saved = objectives.grid_indices, objectives.workspace_errors
    objectives.grid_indices, objectives.workspace_errors = w_idx, w_err
    try:
        t = time.perf_counter()
        res = design.design(cfg)
        t_case = time.perf_counter() - t
    finally:
        objectives.grid_indices, objectives.workspace_errors = saved
    l1 = res.level1
    t_np_idx = per_eval["kappa_W, eta_W (Level 1 objective)"][1]
    l1_grid = w_idx.seconds  # all grid evaluations of the run happen in Level 1
    l1_numpy = l1.seconds - l1_grid + w_idx.calls * t_np_idx
    case_numpy = t_case - w_idx.seconds - w_err.seconds + w_idx.calls * t_np_idx + w_err.calls * numpy_per_l2_eval
    row("  Level 1", None, l1.seconds, l1_numpy,
        f"{l1.n_evaluations} designs, {w_idx.calls} with the grid evaluated "
        f"({w_idx.calls * npts:,} stiffness evaluations); numpy extrapolated")
    other = l1.seconds - l1_grid
    print(f"    Level 1 split: grid evaluations {l1_grid:.2f} s ({l1_grid / max(w_idx.calls, 1) * 1e3:.2f} ms "
          f"each), the rest of evaluate_design and pymoo {other:.2f} s "
          f"({other / max(l1.n_evaluations, 1) * 1e3:.2f} ms per design)")
    row("  case study (Level 1 + Level 2 x %d)" % len(res.members), None, t_case, case_numpy,
        f"{w_err.calls} Level 2 grid evaluations; numpy extrapolated; target <= {TARGETS['case study']} s")
    sel = res.selected
    print(f"    selected a={sel.geometry.a:.4f} b={sel.geometry.b:.4f} R={sel.geometry.R:.4f} "
          f"r={sel.geometry.r:.4f}, eps_d = {sel.level2.eps_d_deg:.4f} deg")

    # --- the targets ----------------------------------------------------------------------
    print()
    checks = [("case study <= 30 s", t_case <= TARGETS["case study"]),
              ("50,000-point stiffness map <= 0.2 s", per_eval["stiffness map"][0] <= TARGETS["50k map"]),
              ("50,000-point error map <= 0.2 s", per_eval["error map"][0] <= TARGETS["50k map"]),
              ("Level 2 over the grid <= 2 s", tf <= TARGETS["Level 2"]),
              ("built robot's Level 2 over the grid <= 2 s", tbf <= TARGETS["Level 2"])]
    for what in ("ik", "fk"):
        r_np = kin[(what, "built", "numpy")] / kin[(what, "drawing", "numpy")]
        r_fast = kin[(what, "built", "numba")] / kin[(what, "nominal", "numba")]
        checks.append((f"built robot's {what} <= {BUILT_RATIO:g} x nominal (numpy x{r_np:.2f}, "
                       f"compiled x{r_fast:.2f})", max(r_np, r_fast) <= BUILT_RATIO))
    for name, ok in checks:
        print(f"  {'met   ' if ok else 'MISSED'} {name}" + ("" if not quick else " (quick sizes)"))
    load = os.getloadavg() if hasattr(os, "getloadavg") else ()
    if load:
        print(f"  load average at the end: {', '.join(f'{x:.2f}' for x in load)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
