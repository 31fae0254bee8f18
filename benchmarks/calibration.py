"""Cost of a calibration and of a pose plan, one machine.

    .venv/bin/python benchmarks/calibration.py [--poses 60] [--plan 30] [--candidates 5000]
                                               [--repeats 3] [--json]

For the case study's selected design G* and a robot built off it (every one of the 33
parameters within 0.1 mm and 0.01 degrees, zero offsets within 0.05 degrees), prints the
wall time (the best of ``--repeats`` runs) of

* one calibration from ``--poses`` measured positions (x, y, z with 10 um of noise):
  least squares on the 24 identifiable parameters and their standard errors, without and
  with the default 5-fold validation (which refits five times);
* one plan of ``--plan`` poses from about ``--candidates`` grid points of W_P (40 x 40 x
  30 cm at home): the candidates' usable poses, their identification Jacobian and its
  rank, and the D-optimal exchange, for x, y, z and for z alone;

with the CPU model, so that the figures can be quoted with the machine they come from.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

from deltalib import Geometry, casestudy
from deltalib import calibration as cal
from deltalib import robot as rb
from deltalib.calibration import plan as pl


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def best_of(repeats, work):
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = work()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--poses", type=int, default=60)
    p.add_argument("--plan", type=int, default=30)
    p.add_argument("--candidates", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = p.parse_args(argv)

    g = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
    nominal = rb.Robot.nominal(g, unit="cm")
    true = cal.built_robot(nominal, 0.01, math.radians(0.01), math.radians(0.05), seed=1)
    theta = cal.poses_in_box(nominal, args.poses, casestudy.BOX, seed=1)
    data = cal.simulate(true, theta, noise=0.001, seed=1)
    cal.calibrate(nominal, data, folds=0)  # warm-up (imports, first calls)

    t_fit, res = best_of(args.repeats, lambda: cal.calibrate(nominal, data, folds=0))
    t_val, res_v = best_of(args.repeats, lambda: cal.calibrate(nominal, data))
    t_plan, plan = best_of(args.repeats, lambda: pl.plan(nominal, args.plan, casestudy.BOX,
                                                         n_candidates=args.candidates))
    t_plan_z, plan_z = best_of(args.repeats, lambda: pl.plan(nominal, args.plan, casestudy.BOX,
                                                             n_candidates=args.candidates, z_only=True))
    machine = f"{cpu_model()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}"
    rows = [
        (f"calibration, {args.poses} poses (x, y, z), no validation", t_fit,
         f"rank {res.identifiability.rank}, {res.nfev} evaluations, rms {res.rms_after:.2g} cm"),
        (f"calibration, {args.poses} poses, 5-fold validation", t_val,
         f"held-out rms {res_v.validation['rms']:.2g} cm"),
        (f"plan, {args.plan} poses of {plan.candidates} candidates (x, y, z)", t_plan,
         f"O1 {plan.value:.4g}, {plan.sweeps} sweeps"),
        (f"plan, {args.plan} poses of {plan_z.candidates} candidates (z alone)", t_plan_z,
         f"O1 {plan_z.value:.4g}, {plan_z.sweeps} sweeps"),
    ]
    if args.json:
        print(json.dumps({"machine": machine, "repeats": args.repeats,
                          "rows": [{"what": w, "seconds": s, "result": r} for w, s, r in rows]}))
        return 0
    print(f"calibration of a robot built off G* (cm), best of {args.repeats} runs")
    print(f"machine: {machine}")
    for what, seconds, result in rows:
        print(f"{what:58s} {seconds:8.3f} s  {result}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
