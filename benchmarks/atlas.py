"""Scaling of the design atlas on dask.distributed: one atlas with 1 and with 2 workers.

    .venv/bin/python benchmarks/atlas.py [--population 20] [--generations 100]
                                         [--grid 20,20,12] [--seeds 4] [--json]

The atlas is 2 boxes x 1 accuracy level x ``--seeds`` seeds of the case study at the given
GA settings.  It prints, all measured in this run:

* the wall time of the cells run one after the other with plain
  :func:`deltalib.design.design` calls in this process (numba on one thread);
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
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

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

    import numba

    base = DesignConfig(population=args.population, generations=args.generations, grid=args.grid)
    atlas = Atlas(base, ((30.0, 30.0, 20.0), casestudy.BOX), (casestudy.TARGETS,),
                  tuple(range(1, args.seeds + 1)))
    cells = atlas.cells()
    design(base.replace(generations=1))  # compile (or load the cache) outside the timings

    numba.set_num_threads(1)
    t_plain = float("inf")
    for _ in range(args.repeat):
        t = time.perf_counter()
        plain = [design(c.config).selected.eps_d_deg for c in cells]
        t_plain = min(t_plain, time.perf_counter() - t)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)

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
