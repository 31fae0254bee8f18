"""``deltalib tolerance``: the largest pose errors of a robot built within its tolerances
(:mod:`deltalib.tolerance`), the allowable length tolerance, the errors after homing and
a tolerance allocation per parameter class."""

from __future__ import annotations

import math
from functools import partial

from .. import tolerance as tl
from ..errors import DeltaError
from .common import (CLIError, StageProgress, _fmt, add_geometry, add_memory_limit, int_triple,
                     machine_io, number, positive_triple, robot_of, triple)

__all__ = ["register", "cmd_tolerance", "parse_costs"]

_KEYS = ("dx", "dy", "dz", "overall")
#: The command line's tolerance options: (option, attribute, class, angular).
_OPTIONS = (("--tol-length", "tol_length", "length", False), ("--tol-angle-deg", "tol_angle_deg", "angle", True),
            ("--eps-deg", "eps_deg", "eps", True), ("--tol-height", "tol_height", "height", False),
            ("--tol-tilt-deg", "tol_tilt_deg", "tilt", True),
            ("--tol-platform-angle-deg", "tol_platform_angle_deg", "platform_angle", True))


def parse_costs(text: str) -> dict:
    """``length=1,height=2,...`` -> {class: weight} (each class of
    :data:`deltalib.tolerance.CLASSES` at most once, weights positive and finite)."""
    out = {}
    for part in text.split(","):
        name, eq, value = part.strip().partition("=")
        name = name.strip()
        if not eq or not name:
            raise CLIError(f"--cost takes class=weight pairs separated by commas (classes: "
                           f"{', '.join(tl.CLASSES)}), got {text!r}")
        if name not in tl.CLASSES:
            raise CLIError(f"--cost: unknown parameter class {name!r}; choose among {', '.join(tl.CLASSES)}")
        if name in out:
            raise CLIError(f"--cost: class {name} given twice")
        try:
            w = number(value.strip())
        except Exception:
            raise CLIError(f"--cost: the weight of {name} = {value.strip()!r} is not a finite number") from None
        if not w > 0:
            raise CLIError(f"--cost: the weight of {name} must be positive, got {w:g}")
        out[name] = w
    return out


def _units(unit):
    return {c: ("deg" if c in tl.ANGULAR_CLASSES else unit or "length unit") for c in tl.CLASSES}


def _to_cli(c, v):
    return math.degrees(v) if c in tl.ANGULAR_CLASSES else v


def cmd_tolerance(args):
    """Manufacturing tolerances: the four estimators of the worst-case pose error; a
    refusal of the models (thesis axes) is said in the robot's axes, as level2's."""
    try:
        return _tolerance(args)
    except DeltaError as exc:
        machine = getattr(args, "_machine", None)      # cached once the robot was read
        if machine is None or machine.frame.is_thesis:
            raise
        raise type(exc)(machine.frame.relabel(str(exc))) from None


def _tolerance(args):
    for name, attr, _, angular in _OPTIONS:
        v = getattr(args, attr)
        if v < 0:
            raise CLIError(f"{name} must be non-negative, got {v:g}")
    if args.tol_angle_deg >= 90 or args.eps_deg >= 90:
        raise CLIError("--tol-angle-deg and --eps-deg must be below 90 degrees")
    if args.tol_tilt_deg >= 90 or args.tol_platform_angle_deg >= 90:
        raise CLIError("--tol-tilt-deg and --tol-platform-angle-deg must be below 90 degrees")
    if args.samples < 1:
        raise CLIError(f"--samples must be a positive integer, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.max_boxes < 1:
        raise CLIError(f"--max-boxes must be a positive integer, got {args.max_boxes}")
    if args.point is not None and (args.center is not None or args.grid is not None):
        raise CLIError("--center and --grid go with --box, not with --point")
    if args.allocate and args.accuracy is None:
        raise CLIError("--allocate needs the targets --accuracy DX,DY,DZ")
    if args.cost is not None and not args.allocate:
        raise CLIError("--cost goes with --allocate")
    costs = parse_costs(args.cost) if args.cost is not None else None
    robot, io = robot_of(args), machine_io(args)  # typed and printed in the robot's frame
    g = robot.drawing if robot.is_nominal else robot
    shown_point, shown_box, shown_grid = args.point, args.box, args.grid
    args.point, args.box, args.center = io.point(args.point), io.axes(args.box), io.point(args.center)
    args.grid, args.accuracy = io.axes(args.grid), io.axes(args.accuracy)
    tol = tl.tolerance_vector(args.tol_length, math.radians(args.tol_angle_deg), math.radians(args.eps_deg),
                              tol_height=args.tol_height, tol_tilt_rad=math.radians(args.tol_tilt_deg),
                              tol_platform_angle_rad=math.radians(args.tol_platform_angle_deg))
    grid = tuple(args.grid) if args.grid is not None else tl.DEFAULT_GRID
    progress = StageProgress() if (args.box is not None and (args.progress or not args.json)) else None
    try:
        res = tl.workspace_estimates(g, tol, point=args.point, box=args.box, center=args.center, grid=grid,
                                     samples=args.samples, seed=args.seed, distribution=args.distribution,
                                     max_boxes=args.max_boxes, after_homing=args.after_homing,
                                     progress=None if progress is None else partial(progress, "certified"))
    finally:
        if progress is not None:
            progress.close()
    mc, cert = res["monte_carlo"], res["certified"]
    wc = res["worst_case"]

    ax = io.errors  # dx, dy, dz along the robot's axes

    def mc_dict(m):
        return {**ax(m.estimate.as_dict()), "samples": m.samples,
                "quantiles": {str(p): ax(q.as_dict()) for p, q in m.quantiles.items()}}

    found = {k: max(getattr(wc, k), getattr(cert.lower, k)) for k in _KEYS}
    gap = ax({k: (getattr(cert.upper, k) / found[k] - 1.0) if found[k] > 0 else None for k in _KEYS})
    out = {"linear": ax(res["linear"].as_dict()), "worst_case": ax(wc.as_dict()), "monte_carlo": mc_dict(mc),
           "certified": {**ax(cert.upper.as_dict()), "lower": ax(cert.lower.as_dict()),
                         "converged": cert.converged, "n_boxes": cert.n_boxes, "gap": gap,
                         "covers": "the raw errors, every parameter class"}}
    where = (f"point {', '.join(_fmt(v) for v in shown_point)}" if shown_point is not None else
             f"box {', '.join(_fmt(v) for v in shown_box)} "
             f"({'x'.join(str(k) for k in (io.axes(grid) if shown_grid is None else shown_grid))} grid)")
    lines = [f"largest errors over the tolerance box at the {where}:",
             f"{'estimator':<24} {'dx':>11} {'dy':>11} {'dz':>11} {'overall':>11}"]

    def table(rows):
        for label, d in rows:
            lines.append(f"{label:<24} " + " ".join(f"{d[k]:11.6g}" for k in _KEYS))

    rows = [("linear (first order)", out["linear"]), ("worst case (found)", out["worst_case"]),
            (f"Monte Carlo max ({mc.samples})", out["monte_carlo"])]
    rows += [(f"Monte Carlo q{p}", out["monte_carlo"]["quantiles"][p]) for p in out["monte_carlo"]["quantiles"]]
    rows.append(("certified bound (proved)", out["certified"]))
    table(rows)
    lines.append("the true maxima lie between the worst case found (a deviation in the box reaches it) and "
                 "the certified bound; gap (bound / found - 1): "
                 + ", ".join(f"{k} {'-' if v is None else f'{v:.3g}'}" for k, v in gap.items()))
    if args.box is not None and not cert.converged:
        lines.append(f"(certified: the bound over the whole box after {cert.n_boxes} sub-boxes; "
                     "raise --max-boxes to tighten it)")
    if args.after_homing:
        h = res["after_homing"]
        out["after_homing"] = {"linear": ax(h["linear"].as_dict()), "worst_case": ax(h["worst_case"].as_dict()),
                               "monte_carlo": mc_dict(h["monte_carlo"]), "certified": None}
        lines.append("after homing (the error at home, theta = 0, subtracted; no certified bound):")
        table([("linear (first order)", out["after_homing"]["linear"]),
               ("worst case (found)", out["after_homing"]["worst_case"]),
               (f"Monte Carlo max ({h['monte_carlo'].samples})", out["after_homing"]["monte_carlo"])])
    if args.accuracy is not None:
        kw = dict(points=args.point, box=args.box, center=args.center, grid=grid,
                  tol_angle_rad=math.radians(args.tol_angle_deg), eps_rad=math.radians(args.eps_deg),
                  tol_height=args.tol_height, tol_tilt_rad=math.radians(args.tol_tilt_deg),
                  tol_platform_angle_rad=math.radians(args.tol_platform_angle_deg))
        allow = tl.allowable_length(g, args.accuracy, **kw)
        out["allowable"] = {"tol_length": allow.tol_length, "axis": io.axis(allow.axis)}
        lines.append(f"allowable length tolerance T_d = {_fmt(allow.tol_length)} (set by the "
                     f"{io.axis(allow.axis)} axis)")
        if args.after_homing:
            ah = tl.allowable_length(g, args.accuracy, homed=True, **kw)
            out["after_homing"]["allowable"] = {"tol_length": ah.tol_length, "axis": io.axis(ah.axis)}
            lines.append(f"after homing T_d = {_fmt(ah.tol_length)} (set by the {io.axis(ah.axis)} axis)")
    if args.allocate:
        lib_costs = None if costs is None else {c: (w * math.pi / 180.0 if c in tl.ANGULAR_CLASSES else w)
                                                for c, w in costs.items()}
        names = list(tl.DEFAULT_COSTS) if costs is None else list(costs)
        fixed = {c: float(tol[tl.class_mask(c)].max()) for c in tl.CLASSES
                 if c not in names and tol[tl.class_mask(c)].max() > 0}
        a = tl.allocate(g, args.accuracy, lib_costs, fixed=fixed, points=args.point, box=args.box,
                        center=args.center, grid=grid, homed=args.after_homing)
        units = _units(robot.unit)
        out["allocation"] = {c: _to_cli(c, v) for c, v in a.tolerances.items()}
        out["allocation_report"] = {
            "units": {c: units[c] for c in a.tolerances}, "errors": ax(dict(zip(("dx", "dy", "dz"), a.errors))),
            "after_homing": bool(args.after_homing),
            "linear": {c: _to_cli(c, v) for c, v in a.linear.items()}, "shrink": a.shrink,
            "cost": a.cost, "linear_cost": a.linear_cost, "dual_bound": a.dual_bound,
            "costs": {c: (costs or {}).get(c, 1.0) for c in a.tolerances},
            "fixed": {c: _to_cli(c, v) for c, v in fixed.items()}, "binding": a.binding}
        lines.append("allocation (least cost sum w_c / T_c, lengths in the robot's unit, angles in degrees"
                     + (", errors after homing" if args.after_homing else "") + "):")
        for c, v in out["allocation"].items():
            lines.append(f"  {c:<16} +/- {_fmt(v)} {units[c]}   (first order {_fmt(out['allocation_report']['linear'][c])})")
        e = out["allocation_report"]["errors"]
        lines.append(f"  worst case at the allocation: dx {e['dx']:.6g}, dy {e['dy']:.6g}, "
                     f"dz {e['dz']:.6g}; cost {a.cost:.6g}")
        lines.append(f"  the first-order optimum (cost {a.linear_cost:.6g}, at most {a.linear_cost - a.dual_bound:.3g} "
                     f"above the optimum: the multipliers' dual bound {a.dual_bound:.6g}) times {a.shrink:.9g} "
                     "to meet the targets by the worst case")
    return out, "\n".join(lines)


def register(command) -> None:
    p = command("tolerance", cmd_tolerance, "manufacturing tolerances: largest pose errors of a robot "
                "built within +/- T on its links and +/- A on its joint placements (first order, "
                "worst case, Monte Carlo, certified bound), after homing, and an allocation per class")
    add_memory_limit(p)
    add_geometry(p)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--point", type=triple, metavar="X,Y,Z")
    where.add_argument("--box", type=positive_triple, metavar="LX,LY,LZ", help="edge lengths of W_P")
    p.add_argument("--center", type=triple, metavar="X,Y,Z", help="box centre (default: home position)")
    p.add_argument("--grid", type=int_triple, metavar="NX,NY,NZ", help="grid points of the box (default 11,11,9)")
    p.add_argument("--tol-length", type=number, required=True, metavar="T", help="tolerance of the 12 lengths")
    p.add_argument("--tol-angle-deg", type=number, default=0.0, metavar="A",
                   help="tolerance of the base-joint placement angles, degrees (default 0)")
    p.add_argument("--eps-deg", type=number, default=0.0, metavar="E", help="actuator error, degrees (default 0)")
    p.add_argument("--tol-height", type=number, default=0.0, metavar="T",
                   help="tolerance of the base and platform joints' heights h, hp (default 0)")
    p.add_argument("--tol-tilt-deg", type=number, default=0.0, metavar="A",
                   help="tolerance of the actuator axes' two tilts, degrees (default 0)")
    p.add_argument("--tol-platform-angle-deg", type=number, default=0.0, metavar="A",
                   help="tolerance of the platform joints' angles psi, degrees (default 0)")
    p.add_argument("--samples", type=int, default=1000, metavar="N", help="Monte Carlo samples (default 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="Monte Carlo seed (default 0)")
    p.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                   help="of the deviations: uniform, or normal with sigma = tolerance / 3 truncated")
    p.add_argument("--accuracy", type=positive_triple, metavar="DX,DY,DZ",
                   help="targets: also print the allowable length tolerance T_d")
    p.add_argument("--after-homing", action="store_true",
                   help="also the errors (and T_d, and the allocation's) after homing: the error at the "
                   "home position (theta = 0) subtracted, as on a machine homed or registered there")
    p.add_argument("--allocate", action="store_true",
                   help="with --accuracy: a tolerance per parameter class at the least cost sum w_c / T_c "
                   "(first order, exact; then checked with the worst case and shrunk where it fails)")
    p.add_argument("--cost", metavar="CLASS=W,...",
                   help="the classes to allocate and their weights, e.g. length=1,height=2,angle=1,tilt=1 "
                   "(classes: " + ", ".join(tl.CLASSES) + "; T in the robot's unit or degrees; default "
                   "every class but eps at 1; classes not named keep their option's tolerance)")
    p.add_argument("--max-boxes", type=int, default=200, metavar="N",
                   help="sub-boxes of the certified bound over a box (default 200)")
    p.add_argument("--progress", action="store_true",
                   help="report the certified bound's progress on stderr also with --json")
