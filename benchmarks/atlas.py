"""Scaling of the design atlas on dask.distributed: one atlas with 1 and with 2 workers.

    .venv/bin/python benchmarks/atlas.py [--population 20] [--generations 100]
                                         [--grid 20,20,12] [--seeds 4] [--json]

The atlas is 2 boxes x 1 accuracy level x ``--seeds`` seeds of the case study at the given
GA settings.  It prints, all measured in this run:

* the wall time of the cells run one after the other with plain
  :func:`deltalib.design.design` calls, in a process of their own with the workers'
  environment (numba, OpenMP and BLAS on one thread);
* the wall time of the same atlas on a :class:`distributed.LocalCluster` with 1 and with 2
  worker processes (one thread each, numba on one thread per worker, so that the cells
  themselves cost the same), from the submission of the cells to the last result stored,
  and the cluster's start-up apart;
* the speed-up 1 -> 2 workers (target: at least 1.8 on 2 cores) and the cluster's
  overhead per cell against the plain calls: (1-worker wall - plain wall) / cells.

Each timing is the fastest of ``--repeat`` runs (default 2: the machine may be shared).
The cells are computed afresh each time (a new output folder); numba's kernels are
compiled once beforehand (on-disk cache) so that no timing includes a compilation.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, ROOT)

from deltalib import casestudy  # noqa: E402
from deltalib.atlas import Atlas, atlas_client, run_atlas  # noqa: E402
from deltalib.config import DesignConfig  # noqa: E402
from deltalib.design import design  # noqa: E402


def _ints(text):
    return tuple(int(v) for v in text.split(","))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=20)
    ap.add_argument("--generations", type=int, default=100)
    ap.add_argument("--grid", type=_ints, default=(20, 20, 12))
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each timing; the fastest is kept")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    base = DesignConfig(population=args.population, generations=args.generations, grid=args.grid)
    atlas = Atlas(base, ((30.0, 30.0, 20.0), casestudy.BOX), (casestudy.TARGETS,),
                  tuple(range(1, args.seeds + 1)))
    cells = atlas.cells()
    design(base.replace(generations=1))  # compile (or load the cache) outside the timings

    # the plain calls run in a process of their own with the workers' environment (one
    # numba thread, one OpenMP / BLAS thread), so that only the cluster differs
    code = (
        "import json, sys, time\n"
        "from deltalib.config import config_from_dict\n"
        "from deltalib.design import design\n"
        "cfgs = [config_from_dict(d) for d in json.loads(sys.stdin.read())]\n"
        "design(cfgs[0].replace(generations=1))\n"
        f"best = float('inf')\n"
        f"for _ in range({args.repeat}):\n"
        "    t = time.perf_counter(); eps = [design(c).selected.eps_d_deg for c in cfgs]\n"
        "    best = min(best, time.perf_counter() - t)\n"
        "print(json.dumps({'seconds': best, 'eps': eps}))\n")
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(p for p in (ROOT, os.environ.get("PYTHONPATH")) if p)}
    done = subprocess.run([sys.executable, "-c", code], input=json.dumps([c.config.as_dict() for c in cells]),
                          capture_output=True, text=True, env=env, check=True)
    plain_out = json.loads(done.stdout)
    t_plain, plain = plain_out["seconds"], plain_out["eps"]

    runs = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        with atlas_client(workers=n, numba_threads=1, dashboard_address=":0") as (client, threads):
            client.run(design, base.replace(generations=1))  # each worker loads the kernels once
            t1 = time.perf_counter()
            wall = float("inf")
            for _ in range(args.repeat):
                t = time.perf_counter()
                with tempfile.TemporaryDirectory() as out:
                    res = run_atlas(atlas, out, client, numba_threads=1)
                wall = min(wall, time.perf_counter() - t)
        assert [c["selected"]["eps_d_deg"] for c in res.cells] == plain, "the atlas differs from plain design"
        runs[n] = {"wall_s": wall, "startup_s": t1 - t0,
                   "workers_used": len({c["worker"] for c in res.cells})}
    speedup = runs[1]["wall_s"] / runs[2]["wall_s"]
    overhead = (runs[1]["wall_s"] - t_plain) / len(cells)
    out = {"cells": len(cells), "settings": {"population": args.population, "generations": args.generations,
                                             "grid": list(args.grid)},
           "plain_design_s": t_plain, "plain_per_cell_s": t_plain / len(cells), "workers": runs,
           "speedup_1_to_2": speedup, "overhead_per_cell_s": overhead, "cores": os.cpu_count(),
           "machine": platform.processor() or platform.machine()}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"atlas of {len(cells)} cells (population {args.population}, {args.generations} generations, "
          f"grid {'x'.join(map(str, args.grid))}), {os.cpu_count()} cores")
    print(f"plain design calls, one after the other: {t_plain:8.2f} s ({t_plain / len(cells):.3f} s per cell)")
    for n, r in runs.items():
        print(f"LocalCluster, {n} worker{'s' if n > 1 else ' '}:              {r['wall_s']:8.2f} s "
              f"(start-up {r['startup_s']:.1f} s apart; {r['workers_used']} worker(s) used)")
    print(f"speed-up 1 -> 2 workers: {speedup:.2f} (target >= 1.8 on 2 cores)")
    print(f"cluster overhead per cell against a plain design call: {overhead * 1000:.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
