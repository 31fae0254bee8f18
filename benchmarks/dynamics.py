"""Cost of what the motors must do: the dynamic model, the cycle, the links and the Level 1
objectives built on them, for the selected design G* with chapter 12's example machine.

    .venv/bin/python benchmarks/dynamics.py [--repeat 20] [--json]

Prints the wall time (the best of ``--repeat`` runs, after one warm-up) of

* the torques of eq. 12-model at 100,000 platform states (points per second);
* the exact demand of a task (``Dynamics.demand``) at 100,000 points, and over the
  thesis's 256,000-point grid of W_P (what a design pays per Pareto member for
  ``[motor]`` and ``[task]``);
* the stiffness with the links at 100,000 points;
* one evaluation of each Level 1 objective, ``cycle_time`` ("center" and "worst") and
  ``f_min``, and of the demand constraint on its coarse grid, with the extrapolation to
  a thesis-size Level 1 (20 x 400 = 8,000 evaluations);
* the CLI's work: the shortest cycle time anywhere in W_P (75 placements x 600 instants,
  by bisection).

Every figure is measured here, in this run, with the machine's CPU named.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import run  # benchmarks/run.py: the CPU's name and best_of

from deltalib import casestudy
from deltalib.dynamics import Dynamics, Masses, Motor, Task
from deltalib.geometry import Geometry
from deltalib.links import Links, link_stiffness, tube
from deltalib.machine import SERVED_GRID, box_served, cycle_time, demand_margin, f_min, machine_from_tables
from deltalib.motion import Cycle, CycleProfile, placements
from deltalib.objectives import GridPoints
from deltalib.workspace import box_axes, grid_of_axes

EXAMPLE = {"motor": dict(max_torque_Nm=3.8, max_speed_rpm=5000, inertia_kgm2=0.6e-4, gear=10,
                         stiffness_Nm_per_rad=2e4),
           "masses": dict(platform_kg=0.4, payload_kg=0.5, arm_kg_per_m=0.94, rod_kg_per_m=0.093),
           "task": dict(speed_m_s=3.0, acceleration_m_s2=15.0, payload_kg=0.3),
           "links": dict(arm="tube:0.04,0.034,68.9e9,26e9", rod="tube:0.012,0.010,68.9e9")}
LEVEL1_EVALUATIONS = 20 * 400


def best_of(f, repeat: int) -> float:
    """run.py's best_of after one call that compiles and warms what f needs."""
    f()
    return run.best_of(f, repeat)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=20, help="runs of each quick measurement (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    g = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
    machine = machine_from_tables(EXAMPLE, "cm")
    dyn = machine.dynamics(g)
    rng = np.random.default_rng(0)
    P = g.home + rng.uniform(-1, 1, (100_000, 3)) * np.array(casestudy.BOX) / 2
    v = rng.normal(size=P.shape)
    a = 10 * rng.normal(size=P.shape)
    task = machine.task
    links = machine.links
    out = {"cpu": run.cpu_model()}
    out["torques_s"] = best_of(lambda: dyn.torques(P, v, a), max(2, args.repeat // 10))
    out["demand_s"] = best_of(lambda: dyn.demand(P, task), max(2, args.repeat // 10))
    out["links_s"] = best_of(lambda: link_stiffness(g, P, links, k=2e4, unit="cm"), max(2, args.repeat // 10))
    t0 = time.perf_counter()
    served = box_served(g, machine, casestudy.BOX, n=casestudy.GRID)
    out["member_check_s"] = time.perf_counter() - t0
    points = GridPoints(*box_axes(casestudy.BOX, g.home, casestudy.GRID))
    worst = type(machine)(**{**machine.__dict__, "cycle_at": "worst"})
    coarse = grid_of_axes(*box_axes(casestudy.BOX, g.home, SERVED_GRID)).reshape(-1, 3)  # Level 1's
    out["cycle_time_center_s"] = best_of(lambda: cycle_time(g, points, machine), args.repeat)
    out["cycle_time_worst_s"] = best_of(lambda: cycle_time(g, points, worst), args.repeat)
    out["f_min_s"] = best_of(lambda: f_min(g, points, machine), args.repeat)
    out["demand_constraint_s"] = best_of(lambda: demand_margin(g, machine, coarse), args.repeat)
    centres = placements(casestudy.BOX, g.home, 0.01, scale=1.0, grid=(5, 5, 3))
    motor = machine.motor

    def cli_box():
        CycleProfile(dyn, [Cycle(c, 0.01) for c in centres], samples=600).min_cycle_time(motor)
    out["cycle_box_s"] = best_of(cli_box, max(2, args.repeat // 10))
    if args.json:
        print(json.dumps(out))
        return 0
    n = len(P)
    print(f"CPU: {out['cpu']}")
    print(f"torques (eq. 12-model)          {n / out['torques_s']:12,.0f} states/s")
    print(f"task demand (exact worst case)  {n / out['demand_s']:12,.0f} points/s")
    print(f"stiffness with the links        {n / out['links_s']:12,.0f} points/s")
    print(f"members' check over the 256,000-point grid: {out['member_check_s']:.2f} s a member "
          f"(G* served: {served.served}, worst demand {served.worst:.3f} of the limits)")
    for key, label in (("cycle_time_center_s", "cycle_time, center"), ("cycle_time_worst_s", "cycle_time, worst"),
                       ("f_min_s", "f_min"), ("demand_constraint_s", f"served constraint ({' x '.join(map(str, SERVED_GRID))})")):
        print(f"{label:<32} {1e3 * out[key]:8.2f} ms an evaluation, "
              f"{LEVEL1_EVALUATIONS * out[key]:6.1f} s over a thesis-size Level 1 ({LEVEL1_EVALUATIONS:,} evaluations)")
    print(f"deltalib cycle --box 40,40,30 (75 placements x 600 instants, bisection): {out['cycle_box_s']:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
