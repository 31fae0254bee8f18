"""Command line: ``python -m deltalib`` (installed as ``deltalib``).

Every command takes ``--json`` and then prints one JSON object on stdout, always valid
JSON (:func:`json_text`: no NaN or Infinity; a value that is not finite becomes null with
a ``<key>_null_reason`` beside it).  Bad input exits with status 2 and one clear line on
stderr, nothing on stdout.  Output errors (:func:`write_output`, :func:`output_error`):
a reader that closed the pipe ends the command quietly with status 0, as Unix tools do;
any other failure to write (a full disk) is one line on stderr and status 2.  Lengths
are in the geometry's unit, angles in degrees.

``design`` reports its progress on stderr: a live bar per stage (Level 1, Level 2) on a
terminal, one line per stage when stderr is not a terminal (a log, a pipe), and nothing
with ``--json`` unless ``--progress`` asks for it; so do ``tolerance --box`` (its certified
bound's branch and bound) and ``atlas`` (a line per cell).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from functools import partial

import numpy as np
from tqdm import tqdm

from .. import atlas as _atlas
from .. import budget, casestudy
from .. import interrupt as _interrupt
from .. import objectives as _objectives
from .. import tolerance as tl
from ..accuracy import geometric_error
from ..config import DesignConfig, load_config
from ..design import design, level2
from ..errors import DeltaError
from ..kinematics import fk, ik
from ..stiffness import stiffness_indices
from ..workspace import box_check
from .common import (MAX_GRID_AXIS, MAX_GRID_POINTS, CLIError, StageProgress, _fmt, _Parser, robot_of,
                     add_geometry, add_memory_limit, geometry_of, int_triple, json_text, number,
                     output_error, positive_triple, triple, triple_interval, write_output)

from . import cycle as _cycle_commands
from . import links as _link_commands
from . import robot as _robot_commands

#: Modules of further commands, each with ``register(command)`` (see :func:`build_parser`).
COMMAND_MODULES: tuple = (_robot_commands, _cycle_commands)

__all__ = ["main", "build_parser", "parse_args", "json_text", "write_output", "output_error",
           "CLIError", "StageProgress", "MAX_GRID_AXIS", "MAX_GRID_POINTS"]

# --- commands -------------------------------------------------------------------------
def cmd_ik(args):
    theta = np.rad2deg(ik(geometry_of(args), args.point))
    out = {"theta_deg": [float(t) for t in theta]}
    text = "theta_deg = " + ", ".join(_fmt(t) for t in out["theta_deg"])
    return out, text


def cmd_fk(args):
    if max(abs(t) for t in args.theta_deg) > 360.0:
        raise CLIError(f"--theta-deg values must be within -360..360 degrees, got "
                       f"{','.join(f'{t:g}' for t in args.theta_deg)}")
    P = fk(geometry_of(args), np.deg2rad(args.theta_deg))
    out = {"point": [float(v) for v in P]}
    return out, "point = " + ", ".join(_fmt(v) for v in out["point"])


def cmd_workspace(args):
    g = geometry_of(args)
    res = box_check(g, args.box, g.home if args.center is None else args.center)
    out = {
        "corners_inside": res.corners_inside,
        "box_inside": res.box_inside,
        "outside_point": None if res.outside_point is None else [float(v) for v in res.outside_point],
    }
    text = (f"corners inside W (thesis eq. 2.41): {res.corners_inside}\n"
            f"whole box inside W: {res.box_inside}")
    if res.outside_point is not None:
        text += "\npoint of the box outside W: " + ", ".join(_fmt(v) for v in res.outside_point)
    return out, text


def cmd_stiffness(args):
    robot = robot_of(args)
    model = robot.drawing if robot.is_nominal else robot   # as geometry_of(args)
    k = 1.0 if args.k is None else args.k
    kappa, eta = stiffness_indices(model, args.point, k=k)
    out = {"stiffness_index": float(kappa), "condition_index": float(eta)}
    text = f"stiffness index kappa_s = {_fmt(kappa)}\ncondition index eta_s = {_fmt(eta)}"
    more, lines = _link_commands.link_report(args, model, robot, args.point)
    out.update(more)
    return out, "\n".join([text, *lines])


def cmd_error(args):
    if not 0 < args.eps_deg < 90:
        raise CLIError(f"--eps-deg must be positive and below 90 degrees, got {args.eps_deg:g}")
    e = geometric_error(geometry_of(args), args.point, math.radians(args.eps_deg))
    out = {"dx": float(e.dx), "dy": float(e.dy), "dz": float(e.dz), "overall": float(e.overall)}
    return out, "\n".join(f"{k} = {_fmt(v)}" for k, v in out.items())


# --- output ---------------------------------------------------------------------------

def cmd_level2(args):
    res = level2(geometry_of(args), args.accuracy, box=args.box, center=args.center,
                 grid=args.grid, eps_deg=args.eps_deg, model=args.model)
    out = res.as_dict()  # eps_d_deg, roots_deg, and the limiting axis, notes, model
    roots = ", ".join("none" if x is None else _fmt(x) for x in res.roots_deg)
    text = "\n".join([f"eps_d = {_fmt(res.eps_d_deg)} deg (set by the {res.axis} axis)",
                      f"roots of f_x, f_y, f_z (deg) = {roots}", *res.notes])
    return out, text



def cmd_design(args):
    config = DesignConfig() if args.config is None else load_config(args.config)
    if args.seed is not None:
        if args.seed < 0:
            raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
        config = config.replace(seed=args.seed)
    if args.max_memory_gb is not None:  # the option wins over the config's [limits]
        config = config.replace(max_memory_gb=args.max_memory_gb)
    progress = StageProgress() if (args.progress or not args.json) else None
    try:
        res = design(config, progress=progress, checkpoint=args.checkpoint)
    finally:
        if progress is not None:
            progress.close()
    out = res.as_dict()
    names = list(config.objectives)
    lines = [f"{'a':>9} {'b':>9} {'R':>9} {'r':>9} " + " ".join(f"{n:>11}" for n in names)
             + f" {'eps_d_deg':>10}"]
    for m in res.members:
        eps = "none" if m.level2 is None else f"{m.level2.eps_d_deg:.6g}"
        mark = "  <- selected" if m is res.selected else ("" if m.box_inside else "  (box leaves W)")
        if m.error is not None:
            mark += f"  (failed: {m.error})"
        lines.append(f"{m.geometry.a:9.4f} {m.geometry.b:9.4f} {m.geometry.R:9.4f} {m.geometry.r:9.4f} "
                     + " ".join(f"{m.objectives[n]:11.6g}" for n in names) + f" {eps:>10}{mark}")
    first = _objectives.get(names[0])
    lines.append("selected: largest eps_d among the members whose whole box is inside W "
                 f"(ties: {'smaller' if first.sense == 'min' else 'larger'} {first.name})")
    if res.rejected:
        lines.append(res.rejected_line())
    lines.append(f"seconds: {res.seconds:.1f}")
    return out, "\n".join(lines)


def cmd_tolerance(args):
    """Manufacturing tolerances: the four estimators of the worst-case pose error."""
    for name, v in (("--tol-length", args.tol_length), ("--tol-angle-deg", args.tol_angle_deg),
                    ("--eps-deg", args.eps_deg)):
        if v < 0:
            raise CLIError(f"{name} must be non-negative, got {v:g}")
    if args.tol_angle_deg >= 90 or args.eps_deg >= 90:
        raise CLIError("--tol-angle-deg and --eps-deg must be below 90 degrees")
    if args.samples < 1:
        raise CLIError(f"--samples must be a positive integer, got {args.samples}")
    if args.seed < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.max_boxes < 1:
        raise CLIError(f"--max-boxes must be a positive integer, got {args.max_boxes}")
    if args.point is not None and (args.center is not None or args.grid is not None):
        raise CLIError("--center and --grid go with --box, not with --point")
    g = geometry_of(args)
    tol = tl.tolerance_vector(args.tol_length, math.radians(args.tol_angle_deg), math.radians(args.eps_deg))
    grid = tuple(args.grid) if args.grid is not None else tl.DEFAULT_GRID
    progress = StageProgress() if (args.box is not None and (args.progress or not args.json)) else None
    try:
        res = tl.workspace_estimates(g, tol, point=args.point, box=args.box, center=args.center, grid=grid,
                                     samples=args.samples, seed=args.seed, distribution=args.distribution,
                                     max_boxes=args.max_boxes,
                                     progress=None if progress is None else partial(progress, "certified"))
    finally:
        if progress is not None:
            progress.close()
    mc, cert = res["monte_carlo"], res["certified"]
    out = {"linear": res["linear"].as_dict(), "worst_case": res["worst_case"].as_dict(),
           "monte_carlo": {**mc.estimate.as_dict(), "samples": mc.samples,
                           "quantiles": {str(p): q.as_dict() for p, q in mc.quantiles.items()}},
           "certified": {**cert.upper.as_dict(), "lower": cert.lower.as_dict(),
                         "converged": cert.converged, "n_boxes": cert.n_boxes}}
    where = (f"point {', '.join(_fmt(v) for v in args.point)}" if args.point is not None else
             f"box {', '.join(_fmt(v) for v in args.box)} ({'x'.join(str(k) for k in grid)} grid)")
    lines = [f"largest errors over the tolerance box at the {where}:",
             f"{'estimator':<22} {'dx':>11} {'dy':>11} {'dz':>11} {'overall':>11}"]
    rows = [("linear (first order)", out["linear"]), ("worst case", out["worst_case"]),
            (f"Monte Carlo max ({mc.samples})", out["monte_carlo"])]
    rows += [(f"Monte Carlo q{p}", out["monte_carlo"]["quantiles"][p]) for p in out["monte_carlo"]["quantiles"]]
    rows.append(("certified bound", out["certified"]))
    for label, d in rows:
        lines.append(f"{label:<22} " + " ".join(f"{d[k]:11.6g}" for k in ("dx", "dy", "dz", "overall")))
    if args.box is not None and not cert.converged:
        lines.append(f"(certified: the bound over the whole box after {cert.n_boxes} sub-boxes; "
                     "raise --max-boxes to tighten it)")
    if args.accuracy is not None:
        allow = tl.allowable_length(g, args.accuracy, points=args.point, box=args.box, center=args.center,
                                    grid=grid, tol_angle_rad=math.radians(args.tol_angle_deg),
                                    eps_rad=math.radians(args.eps_deg))
        out["allowable"] = {"tol_length": allow.tol_length, "axis": allow.axis}
        lines.append(f"allowable length tolerance T_d = {_fmt(allow.tol_length)} (set by the {allow.axis} axis)")
    return out, "\n".join(lines)


# --- atlas: the cascade over a product of requirements, on dask.distributed -----------
class AtlasProgress:
    """Progress of ``atlas`` on stderr, called as ``progress(done, total, record)``: a tqdm
    bar on a terminal, else one line per cell (cells done / total, elapsed, estimated
    remaining from the cells computed so far)."""

    def __init__(self, stream=None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.live = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar = None
        self.start = time.perf_counter()
        self.first = 0

    def __call__(self, done: int, total: int, record) -> None:
        if record is None:  # the start: cells reused from the output folder
            self.first = done
            if self.live:
                self.bar = tqdm(total=total, initial=done, desc="atlas", unit="cell", file=self.stream)
            else:
                print(f"atlas: {total} cells, {done} reused, {total - done} to compute",
                      file=self.stream, flush=True)
            return
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            return
        elapsed = time.perf_counter() - self.start
        rate = elapsed / max(1, done - self.first)
        sel = record["selected"]
        what = "no feasible design" if sel is None else f"eps_d = {sel['eps_d_deg']:.6g} deg"
        print(f"atlas: {done}/{total} cells, elapsed {elapsed:.1f} s, remaining ~{rate * (total - done):.0f} s "
              f"(box {record['box']}, targets {record['targets']}, seed {record['seed']}: {what})",
              file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cmd_atlas(args):
    """The design atlas (deltalib.atlas): one cascade per box x targets x seed, on Dask."""

    if args.workers is not None and args.workers < 1:
        raise CLIError(f"--workers must be a positive integer, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise CLIError("--workers is for the local cluster; the cluster at --scheduler has its own workers")
    spec = _atlas.load_atlas(args.config)
    progress = AtlasProgress() if (args.progress or not args.json) else None
    try:
        try:
            with _atlas.atlas_client(args.scheduler, args.workers) as (client, threads):
                if args.scheduler is None:
                    print(f"dask dashboard: {client.dashboard_link}", file=sys.stderr, flush=True)
                res = _atlas.run_atlas(spec, args.out, client, numba_threads=threads, progress=progress)
        except (OSError, TimeoutError) as exc:
            if args.scheduler is None:
                raise
            raise CLIError(f"cannot use the Dask scheduler at {args.scheduler!r}: {exc}") from None
    except KeyboardInterrupt:
        if progress is not None:
            progress.close()
        print("interrupted", file=sys.stderr, flush=True)
        raise SystemExit(130) from None
    if progress is not None:
        progress.close()
    out = res.as_dict()
    names = list(spec.base.objectives)
    lines = [f"{'box':>16} {'targets':>20} {'seed':>4} {'a':>8} {'b':>8} {'R':>8} {'r':>8} "
             + " ".join(f"{n:>11}" for n in names) + f" {'eps_d_deg':>10}"]
    for c in res.cells:
        head = (f"{'x'.join(f'{v:g}' for v in c['box']):>16} {','.join(f'{v:g}' for v in c['targets']):>20} "
                f"{c['seed']:>4} ")
        s = c["selected"]
        if s is None:
            lines.append(head + "no feasible design: " + c["error"].splitlines()[0])
        else:
            lines.append(head + " ".join(f"{s[k]:8.4f}" for k in ("a", "b", "R", "r")) + " "
                         + " ".join(f"{s[n]:11.6g}" for n in names) + f" {s['eps_d_deg']:10.6g}")
    lines.append(f"computed {res.computed}, reused {res.reused}; cells and {_atlas.TABLE_NAME} in {args.out}")
    return out, "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="deltalib", description="Accuracy-based design of 3-RSS Delta robots "
                     "(after Ghazi 2018). Angles in degrees, lengths in the geometry's unit.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name, func, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.set_defaults(func=func)
        return p

    p = command("ik", cmd_ik, "inverse kinematics: actuated angles for a point")
    add_geometry(p)
    p.add_argument("--point", type=triple, required=True, metavar="X,Y,Z")
    p = command("fk", cmd_fk, "forward kinematics: the point for three actuated angles")
    add_geometry(p)
    p.add_argument("--theta-deg", type=triple, required=True, metavar="T1,T2,T3")
    p = command("workspace", cmd_workspace, "is a prescribed box inside the workspace?")
    add_memory_limit(p)
    add_geometry(p)
    p.add_argument("--box", type=positive_triple, required=True, metavar="LX,LY,LZ", help="edge lengths")
    p.add_argument("--center", type=triple, metavar="X,Y,Z", help="box centre (default: home position)")
    p = command("stiffness", cmd_stiffness, "stiffness and condition indices at a point")
    add_memory_limit(p)
    add_geometry(p)
    p.add_argument("--point", type=triple, required=True, metavar="X,Y,Z")
    p.add_argument("--k", type=number, metavar="K",
                   help="actuator (joint) stiffness, torque per radian (default 1). K = k (J J^T)^-1 with "
                        "J in length/rad, so kappa_s = 1/sigma_min(K) is in length^2 per unit of k: with "
                        "k in N m/rad and lengths in metres, K is in N/m and kappa_s in m/N (a compliance); "
                        "with lengths in L = lambda m, K in N/mm is k (J J^T)^-1 / (1000 lambda^2), "
                        "i.e. 10 k (J J^T)^-1 for cm and 1000 k (J J^T)^-1 for mm")
    _link_commands.add_link_options(p)
    p = command("error", cmd_error, "maximum positioning errors at a point (geometric model)")
    add_memory_limit(p)
    add_geometry(p)
    p.add_argument("--point", type=triple, required=True, metavar="X,Y,Z")
    p.add_argument("--eps-deg", type=number, required=True, metavar="E", help="actuator error, degrees")
    p = command("level2", cmd_level2, "Level 2 design: allowable actuator error eps_d for "
                "accuracy targets over a prescribed box (Brent's method)")
    add_memory_limit(p)
    add_geometry(p)
    p.add_argument("--box", type=positive_triple, required=True, metavar="LX,LY,LZ", help="edge lengths")
    p.add_argument("--accuracy", type=positive_triple, required=True, metavar="DX,DY,DZ",
                   help="largest allowed errors along x, y, z")
    p.add_argument("--center", type=triple, metavar="X,Y,Z", help="box centre (default: home position)")
    p.add_argument("--grid", type=int_triple, default=list(casestudy.GRID), metavar="NX,NY,NZ",
                   help="grid points of the box (default 80,80,40)")
    p.add_argument("--eps-deg", type=triple_interval, default=list(casestudy.EPS_INTERVAL_DEG), metavar="LO,HI",
                   help="search interval of eps, degrees (default 0.001,0.5)")
    p.add_argument("--model", choices=list(_objectives.ERROR_MODELS), default=_objectives.DEFAULT_ERROR_MODEL,
                   help="error model (default: geometric, Algorithm 1)")
    p = command("design", cmd_design, "the bi-level cascaded design (Level 1 NSGA-II, Level 2 "
                "on every Pareto member); default: the thesis's case study")
    add_memory_limit(p)
    p.add_argument("--config", metavar="FILE", help="TOML settings (see examples/case_study.toml)")
    p.add_argument("--seed", type=int, help="random seed of the GA (overrides the config)")
    p.add_argument("--progress", action="store_true",
                   help="report progress on stderr also with --json (a bar on a terminal, "
                   "one line per stage otherwise)")
    p.add_argument("--checkpoint", metavar="FILE",
                   help="keep what is finished in FILE (Level 1's last generation, then each Pareto "
                   "member), written atomically; re-running the same command resumes from it and "
                   "gives the same result; a FILE written for another config is refused")
    p = command("tolerance", cmd_tolerance, "manufacturing tolerances: largest pose errors of a robot "
                "built within +/- T on its links and +/- A on its joint placements (first order, "
                "worst case, Monte Carlo, certified bound)")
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
    p.add_argument("--samples", type=int, default=1000, metavar="N", help="Monte Carlo samples (default 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="Monte Carlo seed (default 0)")
    p.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                   help="of the deviations: uniform, or normal with sigma = tolerance / 3 truncated")
    p.add_argument("--accuracy", type=positive_triple, metavar="DX,DY,DZ",
                   help="targets: also print the allowable length tolerance T_d")
    p.add_argument("--max-boxes", type=int, default=200, metavar="N",
                   help="sub-boxes of the certified bound over a box (default 200)")
    p.add_argument("--progress", action="store_true",
                   help="report the certified bound's progress on stderr also with --json")
    p = command("atlas", cmd_atlas, "the design atlas: the cascade for every box x accuracy targets x "
                "seed of the config's [atlas] section, on dask.distributed (a local cluster, or --scheduler)")
    p.add_argument("--config", metavar="FILE", required=True,
                   help="TOML: the design settings plus [atlas] boxes, targets, seeds (see examples/atlas.toml)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="folder of the finished cells (one JSON file each) and atlas.csv; a re-run reuses them")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (tcp://host:8786); default: a local cluster")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: the cores)")
    p.add_argument("--progress", action="store_true", help="report progress on stderr also with --json")
    for module in COMMAND_MODULES:  # each adds its commands through the same ``command``
        module.register(command)
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
    """Let ``--point -1,2,3`` work: argparse would read '-1,2,3' as an option."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (tok.startswith("--") and "=" not in tok and nxt is not None and nxt.startswith("-")
                and len(nxt) > 1 and (nxt[1].isdigit() or nxt[1] == ".")):
            out.append(f"{tok}={nxt}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The parsed command line ``argv`` (without the program name), as :func:`main` reads it;
    bad input raises :class:`CLIError` with the one-line message."""
    return build_parser().parse_args(_join_negative_values(list(argv)))


#: Exit statuses (README, "Exit codes"): 0 done, 1 an internal error (a bug), 2 bad input
#: (one line on stderr), 130 / 143 interrupted by Ctrl-C / SIGTERM (deltalib.interrupt).
EXIT_OK, EXIT_BUG, EXIT_INPUT = 0, 1, 2


def _interrupted(exc: KeyboardInterrupt, state) -> int:
    _interrupt.quiet()
    print("interrupted", file=sys.stderr, flush=True)
    return _interrupt.exit_status(exc, state)


def main(argv=None) -> int:
    """Run one command; returns the exit status (see :data:`EXIT_OK` and the others).

    Ctrl-C (SIGINT) or SIGTERM at any point prints the one line ``interrupted`` on stderr
    and returns 130 or 143, without a traceback; what a command keeps on interruption
    (``design --checkpoint``, the atlas's finished cells) is written before it returns.
    A bug prints one line naming the exception and returns 1."""
    argv = sys.argv[1:] if argv is None else list(argv)
    with _interrupt.handlers() as state:
        try:
            try:
                args = parse_args(argv)
                with budget.limited(getattr(args, "max_memory_gb", None), "--max-memory-gb"):
                    out, text = args.func(args)
            except BrokenPipeError as exc:  # --help (or other text) into a closed pipe
                return output_error(exc)
            except SystemExit as exc:  # --help, or a command that stopped on an interrupt itself
                code = int(exc.code or 0)
                return _interrupt.EXIT_SIGTERM if code == _interrupt.EXIT_SIGINT and state["term"] else code
            except (CLIError, DeltaError) as exc:
                print(f"deltalib: error: {exc}".replace("\n", " "), file=sys.stderr)
                return EXIT_INPUT
            except MemoryError:
                print("deltalib: error: out of memory; use a coarser grid, or a lower --max-memory-gb "
                      "so that such work is refused before it starts", file=sys.stderr)
                return EXIT_INPUT
            except Exception as exc:  # a bug (or an interrupt wrapped by compiled code)
                stop = _interrupt.interrupt_in(exc)
                if stop is not None:
                    return _interrupted(stop, state)
                print(f"deltalib: internal error (please report it with the command line): "
                      f"{type(exc).__name__}: {exc}".replace("\n", " "), file=sys.stderr)
                return EXIT_BUG
            return write_output(out, text, args.json)
        except KeyboardInterrupt as exc:  # Ctrl-C / SIGTERM, in a command or while reporting
            return _interrupted(exc, state)
