"""The pruned stiffness reduction: the case study with pruning on and off, in one run.

Run with ``make bench`` (or ``python benchmarks/pruning.py``; ``--quick`` for a smoke run
of 10 generations).  Prints, measured here in this run on this machine (CPU, cores and load
first):

* the case study (``deltalib design`` at the thesis's settings, seed 1) with pruning off
  and on: wall time of each, their ratio, and whether the two results are the same --
  the JSON of ``deltalib design --json`` identical but for ``seconds``, so the same Pareto
  set and eps_d;
* the fraction of the grid's points the pruned Level 1 evaluated, and the blocks it bounded;
* the per-evaluation speed-up of kappa_W, eta_W over the case study's 80 x 80 x 40 grid,
  on the Pareto members of the run and on random designs inside the side constraints
  (each timing the fastest of ``--repeat``), with the fraction of points evaluated.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

from run import machine  # noqa: E402

from deltalib import backend, stiffness  # noqa: E402
from deltalib.cli.common import json_text  # noqa: E402
from deltalib.config import DesignConfig  # noqa: E402
from deltalib.design import design  # noqa: E402
from deltalib.errors import DeltaError  # noqa: E402
from deltalib.geometry import Geometry  # noqa: E402
from deltalib.workspace import box_axes  # noqa: E402


def without_seconds(data):
    """The JSON data with every ``seconds`` key removed (the one field that may differ)."""
    if isinstance(data, dict):
        return {k: without_seconds(v) for k, v in data.items() if k != "seconds"}
    if isinstance(data, list):
        return [without_seconds(v) for v in data]
    return data


class Counted:
    """Wraps the pruned reduction's entry point to add up the points it was asked for and
    the points it evaluated."""

    def __init__(self, module):
        self.module, self.f = module, module.reduce_axes
        self.calls = self.points = self.computed = self.boxes = 0

    def __call__(self, *args, **kwargs):
        red = self.f(*args, **kwargs)
        self.calls += 1
        self.points += red.evaluated
        self.computed += red.computed
        self.boxes += red.boxes
        return red

    def __enter__(self):
        self.module.reduce_axes = self
        return self

    def __exit__(self, *exc):
        self.module.reduce_axes = self.f


def best_of(f, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def per_evaluation(label, geometries, cfg, repeat, pruning):
    """Time kappa_W, eta_W over the config's grid about each design's home, pruned and not."""
    t_off = t_on = 0.0
    points = computed = 0
    n = 0
    for g in geometries:
        axes = box_axes(cfg.box, g.home, cfg.grid)
        try:
            off = stiffness.grid_indices(g, *axes, invalid="nan", prune=False)
        except DeltaError:
            continue
        if not off[2]:
            continue  # a design Level 1 rejects: the full pass stops at its first bad chunk
        with Counted(pruning) as c:
            on = stiffness.grid_indices(g, *axes, invalid="nan", prune=True)
        assert on == off, (g, on, off)
        t_off += best_of(lambda: stiffness.grid_indices(g, *axes, invalid="nan", prune=False), repeat)
        t_on += best_of(lambda: stiffness.grid_indices(g, *axes, invalid="nan", prune=True), repeat)
        points += c.points
        computed += c.computed
        n += 1
    if n == 0:
        print(f"  {label:<34} no design with every point good")
        return
    print(f"  {label:<34} {n:4d} designs  full {t_off / n * 1e3:7.3f} ms  pruned {t_on / n * 1e3:7.3f} ms"
          f"  speed-up x{t_off / t_on:5.2f}  points evaluated {computed / points:7.2%}  (same values)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 generations (a smoke run)")
    ap.add_argument("--random", type=int, default=200, help="random designs for the per-evaluation rows")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each per-evaluation timing; the fastest is kept")
    args = ap.parse_args(argv)
    cfg = DesignConfig(seed=1)
    if args.quick:
        cfg = cfg.replace(generations=10)

    print("deltalib benchmark: the pruned stiffness reduction"
          + (" (--quick: 10 generations, not the issue's figures)" if args.quick else ""))
    for line in machine():
        print("  " + line)
    pruning = backend.kernels("pruning")
    t = time.perf_counter()
    design(cfg.replace(generations=1, population=4))  # compile or load every kernel once
    print(f"  kernels        compiled or loaded from cache in {time.perf_counter() - t:.2f} s")
    print()

    # --- the case study, pruning off then on ------------------------------------------
    runs = {}
    for on in (False, True):
        with stiffness.pruning(on), Counted(pruning) as c:
            t = time.perf_counter()
            res = design(cfg)
            runs[on] = (time.perf_counter() - t, res, c)
    (t_off, r_off, _), (t_on, r_on, c) = runs[False], runs[True]
    same = json_text(without_seconds(r_off.as_dict())) == json_text(without_seconds(r_on.as_dict()))
    sel = r_on.selected
    print(f"  the case study (Level 1: population {cfg.population}, {cfg.generations} generations, "
          f"grid {' x '.join(map(str, cfg.grid))}; Level 2 on every Pareto member), seed {cfg.seed}")
    print(f"    pruning off  {t_off:7.2f} s   (Level 1 {r_off.level1.seconds:6.2f} s)")
    print(f"    pruning on   {t_on:7.2f} s   (Level 1 {r_on.level1.seconds:6.2f} s)   "
          f"x{t_off / t_on:.2f} faster")
    print(f"    the same result: {'yes' if same else 'NO'} (the JSON of deltalib design identical but "
          f"for seconds: {len(r_on.members)} Pareto members, selected a={sel.geometry.a:.4f} "
          f"b={sel.geometry.b:.4f} R={sel.geometry.R:.4f} r={sel.geometry.r:.4f}, "
          f"eps_d = {sel.level2.eps_d_deg:.6f} deg)")
    print(f"    pruned Level 1: {c.calls} grid reductions, {c.computed:,} of {c.points:,} grid points "
          f"evaluated ({c.computed / max(c.points, 1):.2%}), {c.boxes:,} blocks bounded")
    print()

    # --- per evaluation ---------------------------------------------------------------------
    print(f"  kappa_W, eta_W over the {' x '.join(map(str, cfg.grid))} grid of W_P about each design's "
          f"home (fastest of {args.repeat})")
    per_evaluation("Pareto members of the run", [m.geometry for m in r_on.members], cfg, args.repeat, pruning)
    rng = np.random.default_rng(0)
    lo = np.array([cfg.bounds[k][0] for k in ("a", "b", "R", "r")])
    hi = np.array([cfg.bounds[k][1] for k in ("a", "b", "R", "r")])
    randoms = []
    while len(randoms) < args.random:
        p = rng.uniform(lo, hi)
        try:
            randoms.append(Geometry(a=p[0], b=p[1], R=p[2], r=p[3]))
        except DeltaError:
            continue
    per_evaluation("random designs (side constraints)", randoms, cfg, args.repeat, pruning)
    print()
    print(f"  {'met   ' if same else 'MISSED'} the same case study result with pruning on and off")
    print(f"  {'met   ' if t_off >= 3 * t_on else 'MISSED'} the case study at least 3 x faster pruned "
          f"(x{t_off / t_on:.2f})")
    load = os.getloadavg() if hasattr(os, "getloadavg") else ()
    if load:
        print(f"  load average at the end: {', '.join(f'{x:.2f}' for x in load)}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
