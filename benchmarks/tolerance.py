"""Cost of the four tolerance estimators over the thesis's grid of W_P, beside Level 2.

    .venv/bin/python benchmarks/tolerance.py [--grid 80,80,40] [--samples 10000]
                                              [--mc-stride 1] [--max-boxes 200] [--json]

For the selected design G* of the case study and the box of Table 6-2 centred at home,
with every length toleranced +/- T (default 0.01 cm), prints the wall time of

* the first-order estimate (numpy; closed form) over the grid;
* the worst case (first-order vertices, vertex ascent, local ascent into the box) over the
  grid, compiled and numpy, and compiled with every parameter class toleranced (the
  lengths and joint heights +/- T, the four angle classes +/- 0.01 degree) and after homing;
* Monte Carlo with ``--samples`` built robots per grid point, compiled (reduced in the
  kernel), and numpy timed on a subset and extrapolated;
* the certified bound over the whole box (codac branch and bound, ``--max-boxes``);
* Level 2 of the thesis (Brent's method on the same grid, compiled path),

with the largest errors each estimator gives, so that cost and answer read together.
The Monte Carlo over the full grid evaluates grid x samples built robots (2.56e9 at the
defaults; minutes on two cores): ``--mc-stride k`` runs it on every k-th grid point and
extrapolates, and says so.  Every figure is measured here, in this run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from deltalib import casestudy
from deltalib import tolerance as tl
from deltalib.design import level2
from deltalib.geometry import Geometry
from deltalib.workspace import box_grid


def _grid(text):
    vals = [int(v) for v in text.split(",")]
    if len(vals) != 3 or min(vals) < 2:
        raise argparse.ArgumentTypeError(f"expected three grid counts >= 2 like 80,80,40, got {text!r}")
    return tuple(vals)


def _timed(f):
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grid", type=_grid, default=casestudy.GRID, help="grid of W_P (default 80,80,40)")
    p.add_argument("--tol-length", type=float, default=0.01, help="length tolerance T, cm (default 0.01)")
    p.add_argument("--samples", type=int, default=10_000, help="Monte Carlo samples per point (default 10000)")
    p.add_argument("--mc-stride", type=int, default=1, help="Monte Carlo on every k-th grid point, extrapolated")
    p.add_argument("--numpy-points", type=int, default=256, help="grid points of the numpy Monte Carlo subset")
    p.add_argument("--max-boxes", type=int, default=200, help="sub-boxes of the certified bound")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = p.parse_args(argv)
    if args.mc_stride < 1 or args.samples < 1 or args.numpy_points < 1:
        p.error("--mc-stride, --samples and --numpy-points must be positive")

    import numba

    g = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
    pts = box_grid(casestudy.BOX, g.home, args.grid).reshape(-1, 3)
    n = len(pts)
    tol = tl.tolerance_vector(args.tol_length)
    # compile the kernels before timing (numba caches them on disk after the first run)
    tl.worst_case(g, pts[:4], tol, backend="numba")
    tl.worst_case(g, pts[:4], tol, homed=True, backend="numba")
    tl.monte_carlo(g, pts[:4], tol, samples=16, backend="numba")
    level2(g, casestudy.TARGETS, box=casestudy.BOX, grid=(2, 2, 2))

    rows = []

    def add(name, work, seconds, est, note=""):
        rows.append({"estimator": name, "work": work, "seconds": seconds,
                     "dx": None if est is None else float(est[0]),
                     "overall": None if est is None else float(est[3]), "note": note})

    lin, t = _timed(lambda: tl.linear(g, pts, tol).array().max(axis=0))
    add("linear (numpy)", f"{n} points", t, lin)
    wc, t = _timed(lambda: tl.worst_case(g, pts, tol, backend="numba").estimate.array().max(axis=0))
    add("worst case (compiled)", f"{n} points", t, wc)
    wc_np, t = _timed(lambda: tl.worst_case(g, pts, tol, backend="numpy").estimate.array().max(axis=0))
    add("worst case (numpy)", f"{n} points", t, wc_np)
    A = np.radians(0.01)
    every = tl.tolerance_vector(args.tol_length, A, A, tol_height=args.tol_length, tol_tilt_rad=A,
                                tol_platform_angle_rad=A)
    wc_all, t = _timed(lambda: tl.worst_case(g, pts, every, backend="numba").estimate.array().max(axis=0))
    add("worst case, every class (compiled)", f"{n} points, 33 deviations", t, wc_all)
    wc_h, t = _timed(lambda: tl.worst_case(g, pts, tol, homed=True, backend="numba").estimate.array().max(axis=0))
    add("worst case after homing (compiled)", f"{n} points", t, wc_h)
    sub = pts[::args.mc_stride]
    mc, t = _timed(lambda: tl.monte_carlo(g, sub, tol, samples=args.samples, backend="numba"))
    note = "" if args.mc_stride == 1 else f"measured on {len(sub)} points, x{n / len(sub):.4g} extrapolated"
    add("Monte Carlo (compiled)", f"{n} x {args.samples} robots", t * n / len(sub), mc.estimate.array().max(axis=0), note)
    few = pts[np.linspace(0, n - 1, min(args.numpy_points, n)).astype(int)]
    mc_np, t = _timed(lambda: tl.monte_carlo(g, few, tol, samples=args.samples, backend="numpy"))
    add("Monte Carlo (numpy)", f"{n} x {args.samples} robots", t * n / len(few), None,
        f"measured on {len(few)} points, x{n / len(few):.4g} extrapolated")
    cert, t = _timed(lambda: tl.certified(g, tol, box=casestudy.BOX, max_boxes=args.max_boxes))
    add("certified bound (codac)", f"{cert.n_boxes} sub-boxes, whole box", t, cert.upper.array(),
        f"bound / largest found (dx) = {cert.upper.dx / cert.lower.dx:.3g}"
        + ("" if cert.converged else ", budget reached"))
    l2, t = _timed(lambda: level2(g, casestudy.TARGETS, box=casestudy.BOX, grid=args.grid))
    add("Level 2 of the thesis (compiled)", f"Brent, {n} points per step", t, None,
        f"eps_d = {l2.eps_d_deg:.5f} deg")

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    machine = (f"{platform.processor() or platform.machine()}, {cores} cores available, load "
               f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}, numba {numba.__version__} with "
               f"{numba.get_num_threads()} threads, Python {platform.python_version()}")
    if args.json:
        print(json.dumps({"geometry": g.as_dict(), "tol_length": args.tol_length, "grid": list(args.grid),
                          "samples": args.samples, "machine": machine, "rows": rows}))
        return 0
    print(f"design {g}, W_P {casestudy.BOX} cm at home, grid {'x'.join(map(str, args.grid))} = {n} points, "
          f"T = {args.tol_length:g} cm on the 12 lengths")
    print(f"machine: {machine}")
    print(f"{'estimator':34s} {'seconds':>10s}  {'work':34s} {'dx (cm)':>10s} {'|e| (cm)':>10s}  note")
    for r in rows:
        dx = "" if r["dx"] is None else f"{r['dx']:.6g}"
        ov = "" if r["overall"] is None else f"{r['overall']:.6g}"
        print(f"{r['estimator']:34s} {r['seconds']:10.3f}  {r['work']:34s} {dx:>10s} {ov:>10s}  {r['note']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
