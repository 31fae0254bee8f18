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

import numpy as np
from tqdm import tqdm

from .. import atlas as _atlas
from .. import budget, casestudy
from .. import interrupt as _interrupt
from .. import objectives as _objectives
from ..accuracy import geometric_error
from ..config import DesignConfig, load_config
from ..design import design, level2
from ..errors import DeltaError
from ..kinematics import fk, ik
from ..stiffness import stiffness_indices
from ..workspace import box_check
from .common import (MAX_GRID_AXIS, MAX_GRID_POINTS, CLIError, StageProgress, _fmt, _Parser,
                     add_geometry, add_memory_limit, eps_deg_of, geometry_of, int_triple, json_text,
                     machine_io, machine_of, number, output_error, positive_triple, robot_of, triple,
                     triple_interval, write_output)

from . import calibrate as _calibrate_commands
from . import cycle as _cycle_commands
from . import firmware as _firmware_commands
from . import links as _link_commands
from . import robot as _robot_commands
from . import tolerance as _tolerance_commands

#: Modules of further commands, each with ``register(command)`` (see :func:`build_parser`).
COMMAND_MODULES: tuple = (_robot_commands, _tolerance_commands, _calibrate_commands, _firmware_commands,
                           _cycle_commands)

__all__ = ["main", "build_parser", "parse_args", "json_text", "write_output", "output_error",
           "CLIError", "StageProgress", "MAX_GRID_AXIS", "MAX_GRID_POINTS"]

# --- commands -------------------------------------------------------------------------
def cmd_ik(args):
    io = machine_io(args)  # points and angles in the robot's frame (deltalib.frames)
    theta = io.theta_out(np.rad2deg(ik(geometry_of(args), io.point(args.point))))
    out = {"theta_deg": [float(t) for t in theta]}
    text = "theta_deg = " + ", ".join(_fmt(t) for t in out["theta_deg"])
    return out, text


def cmd_fk(args):
    if max(abs(t) for t in args.theta_deg) > 360.0:
        raise CLIError(f"--theta-deg values must be within -360..360 degrees, got "
                       f"{','.join(f'{t:g}' for t in args.theta_deg)}")
    io = machine_io(args)
    P = io.point_out(fk(geometry_of(args), np.deg2rad(io.theta_in(args.theta_deg))))
    out = {"point": [float(v) for v in P]}
    return out, "point = " + ", ".join(_fmt(v) for v in out["point"])


def cmd_workspace(args):
    g, io = geometry_of(args), machine_io(args)
    res = box_check(g, io.axes(args.box), g.home if args.center is None else io.point(args.center))
    outside = io.point_out(res.outside_point)
    out = {
        "corners_inside": res.corners_inside,
        "box_inside": res.box_inside,
        "outside_point": None if outside is None else [float(v) for v in outside],
    }
    text = (f"corners inside W (thesis eq. 2.41): {res.corners_inside}\n"
            f"whole box inside W: {res.box_inside}")
    if outside is not None:
        text += "\npoint of the box outside W: " + ", ".join(_fmt(v) for v in outside)
    return out, text


def cmd_stiffness(args):
    robot, io = robot_of(args), machine_io(args)  # the point typed in the robot's frame
    model = robot.drawing if robot.is_nominal else robot   # as geometry_of(args)
    point = io.point(args.point)
    k = 1.0 if args.k is None else args.k
    kappa, eta = stiffness_indices(model, point, k=k)
    out = {"stiffness_index": float(kappa), "condition_index": float(eta)}
    text = f"stiffness index kappa_s = {_fmt(kappa)}\ncondition index eta_s = {_fmt(eta)}"
    more, lines = _link_commands.link_report(args, model, robot, point)  # K in the robot's axes
    out.update(more)
    return out, "\n".join([text, *lines])


def cmd_error(args):
    eps_deg, io = eps_deg_of(args), machine_io(args)  # --eps-deg, or --eps-steps K steps
    if not 0 < eps_deg < 90:
        raise CLIError(f"--eps-deg must be positive and below 90 degrees, got {eps_deg:g}")
    e = geometric_error(geometry_of(args), io.point(args.point), math.radians(eps_deg))
    out = io.errors({"dx": float(e.dx), "dy": float(e.dy), "dz": float(e.dz), "overall": float(e.overall)})
    return out, "\n".join(f"{k} = {_fmt(v)}" for k, v in out.items())


# --- output ---------------------------------------------------------------------------

def cmd_level2(args):
    io = machine_io(args)  # boxes, targets and grids along the robot's axes
    try:
        res = level2(geometry_of(args), io.axes(args.accuracy), box=io.axes(args.box),
                     center=io.point(args.center), grid=io.axes(args.grid), eps_deg=args.eps_deg,
                     model=args.model)
    except DeltaError as exc:
        raise type(exc)(io.text(str(exc))) from None
    out = res.as_dict()  # eps_d_deg, roots_deg, and the limiting axis, notes, model
    out.update(roots_deg=io.axes(out["roots_deg"]), axis=io.axis(out["axis"]),
               notes=[io.text(n) for n in out["notes"]])
    roots = ", ".join("none" if x is None else _fmt(x) for x in out["roots_deg"])
    text = "\n".join([f"eps_d = {_fmt(res.eps_d_deg)} deg (set by the {out['axis']} axis)",
                      f"roots of f_x, f_y, f_z (deg) = {roots}", *out["notes"]])
    return _firmware_commands.level2_steps(args, out, text)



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
    try:  # Ctrl-C / SIGTERM: the cluster closes on the way out, main() reports
        with _atlas.atlas_client(args.scheduler, args.workers) as (client, threads):
            if args.scheduler is None:
                print(f"dask dashboard: {client.dashboard_link}", file=sys.stderr, flush=True)
            res = _atlas.run_atlas(spec, args.out, client, numba_threads=threads, progress=progress)
    except (OSError, TimeoutError) as exc:
        if args.scheduler is None:
            raise
        raise CLIError(f"cannot use the Dask scheduler at {args.scheduler!r}: {exc}") from None
    finally:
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
    p.add_argument("--eps-deg", type=number, metavar="E", help="actuator error, degrees")
    p.add_argument("--eps-steps", type=number, metavar="K",
                   help="actuator error as K steps of the robot's step angle (a robot with one: "
                   "imported from firmware, a preset, or step_deg in [firmware]), in place of --eps-deg")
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
    p.add_argument("--eps-steps", type=number, metavar="K",
                   help="the robot's actuator error as K steps of its step angle: also say whether K "
                   "steps meet the targets, and eps_d in steps")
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


def _interrupted(exc: KeyboardInterrupt) -> int:
    _interrupt.quiet()
    print("interrupted", file=sys.stderr, flush=True)
    return _interrupt.exit_status(exc)


def main(argv=None) -> int:
    """Run one command; returns the exit status (see :data:`EXIT_OK` and the others).

    Ctrl-C (SIGINT) or SIGTERM at any point prints the one line ``interrupted`` on stderr
    and returns 130 or 143, without a traceback; what a command keeps on interruption
    (``design --checkpoint``, the atlas's finished cells) is written before it returns.
    The signal is recorded when it arrives and acted on at the command's next safe point
    (:mod:`deltalib.interrupt`), at the latest once the command has its answer, before
    the answer is written.  A bug prints one line naming the exception and returns 1."""
    argv = sys.argv[1:] if argv is None else list(argv)
    with _interrupt.handlers():
        try:
            try:
                _interrupt.check()  # a signal during the imports (deltalib.entry)
                args = parse_args(argv)
                with budget.limited(getattr(args, "max_memory_gb", None), "--max-memory-gb"):
                    out, text = args.func(args)
                _interrupt.check()  # arrived after the command's last safe point
            except BrokenPipeError as exc:  # --help (or other text) into a closed pipe
                return output_error(exc)
            except SystemExit as exc:  # --help
                return int(exc.code or 0)
            except (CLIError, DeltaError) as exc:
                print(f"deltalib: error: {exc}".replace("\n", " "), file=sys.stderr)
                return EXIT_INPUT
            except MemoryError:
                print("deltalib: error: out of memory; use a coarser grid, or a lower --max-memory-gb "
                      "so that such work is refused before it starts", file=sys.stderr)
                return EXIT_INPUT
            except Exception as exc:  # a bug (or an interrupt wrapped by other code)
                stop = _interrupt.interrupt_in(exc)
                if stop is not None:
                    return _interrupted(stop)
                print(f"deltalib: internal error (please report it with the command line): "
                      f"{type(exc).__name__}: {exc}".replace("\n", " "), file=sys.stderr)
                return EXIT_BUG
            return write_output(out, text, args.json)
        except KeyboardInterrupt as exc:  # Ctrl-C / SIGTERM, at a safe point of a command
            return _interrupted(exc)
