"""Cost of the cascade's Level 2 against interval analysis, same design, same machine, one run.

    .venv/bin/python benchmarks/interval.py [--grid 80,80,40] [--rtol 0.05] [--tol 1.0] [--json]

For the selected design of the case study (thesis section 6.3) and the targets of Table
6-1 over the box of Table 6-2 centred at home, prints the wall time and the work of

* Level 2 (Brent's method on the grid of W_P, the thesis's 256,000 points by default),
* the sampled whole-box containment check and the certified SIVIA paving,
* the certified largest eps (branch and bound on the mean-value bound, started at the
  Level 2 eps_d),

and the answers themselves, so that the cost and what it buys can be read together.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys

import numpy as np

from deltalib import Geometry, casestudy
from deltalib.book.studies import cost_comparison


def _triple(text):
    vals = [int(v) for v in text.split(",")]
    if len(vals) != 3 or min(vals) < 2:
        raise argparse.ArgumentTypeError(f"expected three grid counts >= 2 like 80,80,40, got {text!r}")
    return tuple(vals)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grid", type=_triple, default=casestudy.GRID,
                   help="Level 2 grid of W_P (default: the thesis's, %s)" % ",".join(map(str, casestudy.GRID)))
    p.add_argument("--rtol", type=float, default=0.05, help="relative gap of the accuracy branch and bound")
    p.add_argument("--tol", type=float, default=1.0, help="width of the SIVIA paving, cm")
    p.add_argument("--max-boxes", type=int, default=40000)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = p.parse_args(argv)

    a, b, R, r = casestudy.SELECTED  # Table 6-4 row 1 read as [a b R r]
    g = Geometry(a=a, b=b, R=R, r=r)
    out = cost_comparison(g, casestudy.TARGETS, casestudy.BOX, grid=args.grid, tol=args.tol,
                          rtol=args.rtol, max_boxes=args.max_boxes)
    l2, cb, ac = out["level2"], out["containment"], out["accuracy"]
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}"
    if args.json:
        def plain(v):
            return v.tolist() if isinstance(v, np.ndarray) else v
        print(json.dumps({"geometry": g.as_dict(), "machine": machine,
                          **{k: {kk: plain(vv) for kk, vv in d.items() if kk != "certificate"}
                             for k, d in out.items()}}))
        return 0
    print(f"design {g}, targets {casestudy.TARGETS} cm, W_P {casestudy.BOX} cm at home")
    print(f"machine: {machine}")
    print(f"{'method':44s} {'seconds':>9s} {'work':>18s}  answer")
    print(f"{'Level 2, Brent on the grid':44s} {l2['seconds']:9.3f} {l2['points']:>11d} points  "
          f"eps_d = {math.degrees(l2['eps_d_rad']):.6f} deg (axis {l2['axis']})")
    print(f"{'containment, sampled whole box':44s} {cb['sampled_seconds']:9.3f} {'':>18s}  "
          f"inside: {cb['sampled_inside']}")
    print(f"{'containment, SIVIA paving (certified)':44s} {cb['seconds']:9.3f} {cb['n_boxes']:>12d} boxes  "
          f"{cb['verdict']}")
    print(f"{'accuracy, branch and bound (certified)':44s} {ac['seconds']:9.3f} {ac['n_boxes']:>12d} boxes  "
          f"eps <= {math.degrees(ac['eps_certified_rad']):.6f} deg proved; at eps_d the errors lie in "
          f"[{', '.join(f'{v:.4f}' for v in ac['lower'])}] .. [{', '.join(f'{v:.4f}' for v in ac['upper'])}] cm"
          f"{'' if ac['converged'] else ' (box budget reached)'}")
    ratio = (cb["seconds"] + ac["seconds"]) / l2["seconds"]
    print(f"interval methods / Level 2 wall time: {ratio:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
