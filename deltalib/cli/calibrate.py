"""``deltalib calibrate``: identify a built robot from measurements, or plan the poses to
measure (:mod:`deltalib.calibration`).

Calibrate::

    deltalib calibrate --robot nominal.toml --measurements poses.csv --out built.toml --json

reads the measurement file (commanded angles, measured x, y, z; a cell left empty for a
coordinate not measured), identifies the robot by least squares and writes it as a robot
file for every other command's ``--robot``; the report (``--json``) has ``rank``,
``n_parameters``, ``parameters`` (``name``, ``leg``, ``nominal``, ``value``, ``std``,
``identified``), ``rms_before``, ``rms_after``, ``max_before``, ``max_after``,
``condition_number``, ``observability`` (O1-O4), ``validation`` (k-fold: ``folds``,
``rms``, ``max`` and per fold) and ``unidentifiable`` (the unseen combinations in words),
and beside them ``fixed``, ``scaling``, ``residual_std`` and the counts.  Nothing is
written when the data are refused (status 2, one line).

Plan::

    deltalib calibrate --a 39.9863 --b 79.9235 --R 10.0166 --r 9.9834 --plan 30 --box 40,40,30 --out plan.csv

writes N poses of the usable workspace that maximise an observability index (D-optimal by
default) as a measurement file with x, y, z left empty, to fill in (on stdout without
``--out``).

The robot's frame: a robot imported from firmware (``--robot`` of a file with ``frame =
"klipper"``, ``--preset klipper-example``) is calibrated as its user works with it: the
measurement file's angles are the firmware's (Klipper's steppers a, b, c, positive up) and
its positions the firmware frame's (mm, z up from the bed); a plan's ``--box`` and
``--center`` are typed, and its poses written, in that frame; the identified robot is
written with the same frame and ``[firmware]`` table, so that every other command reads
and prints it in the same frame again (:func:`deltalib.cli.common.machine_io`).  The
report's ``parameters`` are the robot file's (the per-leg model, legs numbered as in the
file; ``frame`` says which actuator each leg is).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from .common import (CLIError, StageProgress, _fmt, add_geometry, add_memory_limit, machine_io,
                     machine_of, number, positive_triple, robot_of, triple)

__all__ = ["register", "cmd_calibrate"]


def _positive_int(text: str) -> int:
    try:
        if "_" in text or len(text.strip()) > 12:
            raise ValueError(text)
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r:.40}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r:.40}")
    return v


def _count(text: str) -> int:
    try:
        if "_" in text or len(text.strip()) > 12:
            raise ValueError(text)
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r:.40}") from None
    return v


def _fraction(text: str) -> float:
    v = number(text)
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r:.40}")
    return v


def _margin(text: str) -> float:
    v = number(text)
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r:.40}")
    return v


def _length(text: str) -> float:
    v = number(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a positive length, got {text!r:.40}")
    return v


def _progress(args):
    return StageProgress() if (not args.json or args.progress) else None


def _prior(args, robot):
    from ..calibration import tolerance_prior

    given = {k: getattr(args, k) for k in ("tol_length", "tol_angle_deg", "tol_theta0_deg")}
    if all(v is None for v in given.values()):
        if args.noise is not None:
            raise CLIError("--noise goes with the tolerances (--tol-length, --tol-angle-deg, "
                           "--tol-theta0-deg): without them the fit estimates the noise itself")
        return None
    missing = [f"--{k.replace('_', '-')}" for k, v in given.items() if v is None]
    if missing:
        raise CLIError(f"the tolerances as a prior need all of --tol-length, --tol-angle-deg and "
                       f"--tol-theta0-deg (missing: {' '.join(missing)})")
    for k in ("tol_angle_deg", "tol_theta0_deg"):
        if given[k] >= 45.0:
            raise CLIError(f"--{k.replace('_', '-')} {given[k]:g}: a tolerance of a joint angle must be "
                           "below 45 degrees")
    if given["tol_length"] >= 0.5 * robot.drawing.b:
        raise CLIError(f"--tol-length {given['tol_length']:g} is not small beside the robot's "
                       f"lengths (rod {robot.drawing.b:g})")
    return tolerance_prior(given["tol_length"], math.radians(given["tol_angle_deg"]),
                           math.radians(given["tol_theta0_deg"]))


def _save(path: str, write) -> None:
    try:
        write(path)
    except IsADirectoryError:
        raise CLIError(f"--out {path!r} is a directory; give a file name") from None
    except OSError as exc:
        raise CLIError(f"cannot write --out {path!r}: {exc.strerror or exc}") from None


def _frame_report(frame) -> dict:
    """The report's ``frame``: the frame the measurements and plans are in, and which of
    the machine's actuators each leg of the report's parameters is."""
    return {"name": frame.name, "description": frame.describe(),
            "actuators_of_legs": [frame.actuators[frame.order[i]] for i in range(3)]}


def _machine_words(text: str, frame) -> str:
    """A thesis-frame description of an unseen motion ("moved along x", "about the y
    axis") with the axes named as the robot's frame names them."""
    if frame.is_thesis or not frame.axis_swap:
        return text
    import re

    text = re.sub(r"\balong ([xy])\b", lambda m: f"along {frame.axis_name(m.group(1))}", text)
    return re.sub(r"\bthe ([xy]) axis\b", lambda m: f"the {frame.axis_name(m.group(1))} axis", text)


def _calibrate(args, robot):
    from ..calibration import calibrate, in_thesis_frame, read_measurements
    from ..robotfile import save_machine

    if args.out is not None and args.out.lower().endswith(".csv"):
        raise CLIError(f"--out {args.out!r}: a calibration writes the identified robot as a robot "
                       "file (TOML, e.g. built.toml); --out FILE.csv is for --plan")
    machine = machine_of(args)
    # the file is written in the robot's frame: the firmware's angles and positions
    data = in_thesis_frame(read_measurements(args.measurements), machine.frame)
    prior = _prior(args, robot)
    progress = _progress(args)
    result = calibrate(robot, data, loss=args.loss, folds=args.folds, seed=args.seed,
                       rtol=args.rtol, f_scale=args.f_scale, prior_std=prior, noise=args.noise,
                       progress=progress)
    out = result.report()
    out["unidentifiable"] = [_machine_words(w, machine.frame) for w in out["unidentifiable"]]
    out["frame"] = _frame_report(machine.frame)
    if args.out is not None:
        built = machine.replace(robot=result.robot, name="calibrated robot",
                                source=f"deltalib calibrate of {args.measurements}", notes=())
        _save(args.out, lambda p: save_machine(built, p))
        out["robot_file"] = args.out
    return out, _calibration_text(result, out)


def _calibration_text(result, out) -> str:
    unit = result.nominal.unit or "robot unit"
    lines = [f"calibrated from {out['n_poses']} poses ({out['n_values']} measured coordinates): "
             f"rank {out['rank']} of {out['n_parameters']} parameters"
             + (" (tolerances as prior)" if out["prior"] else "")]
    fr = out["frame"]
    if fr["name"] != "thesis":
        lines.append(f"poses read in the robot's {fr['description']}; the parameters are the "
                     f"robot file's, legs 1, 2, 3 = {', '.join(fr['actuators_of_legs'])}")
    lines.append(f"{'parameter':<18} {'leg':>3} {'nominal':>14} {'value':>14} {'std':>11}  "
                 "identified")
    for p in out["parameters"]:
        std = "-" if p["std"] is None else f"{p['std']:.3g}"
        lines.append(f"{p['name']:<18} {p['leg']:>3} {_fmt(p['nominal']):>14} {_fmt(p['value']):>14} "
                     f"{std:>11}  {'yes' if p['identified'] else 'no (fixed at nominal)'}")
    lines.append(f"measured coordinates, {unit}: rms {out['rms_before']:.4g} before, "
                 f"{out['rms_after']:.4g} after; largest {out['max_before']:.4g} before, "
                 f"{out['max_after']:.4g} after")
    v = out["validation"]
    if v is not None:
        lines.append(f"held out ({v['folds']}-fold validation): rms {v['rms']:.4g}, largest "
                     f"{v['max']:.4g} {unit}")
    o = out["observability"]
    lines.append(f"observability: O1 {o['O1']:.4g}, O2 {o['O2']:.4g}, O3 {o['O3']:.4g}, "
                 f"O4 {o['O4']:.4g}; condition number {out['condition_number']:.4g}")
    lines.append(f"scaling: {out['scaling']['description']}")
    if out["unidentifiable"]:
        lines.append(f"not seen by the data, fixed at nominal ({', '.join(out['fixed'])}):")
        lines += [f"  - {w}" for w in out["unidentifiable"]]
    if out.get("robot_file"):
        lines.append(f"identified robot written to {out['robot_file']}")
    return "\n".join(lines)


def _plan(args, robot):
    from ..calibration import measurements_csv, write_measurements
    from ..calibration.plan import plan

    if args.out is not None and args.out.lower().endswith(".toml"):
        raise CLIError(f"--out {args.out!r}: a plan is a measurement file (CSV, e.g. plan.csv)")
    progress = _progress(args)
    frame, io = machine_of(args).frame, machine_io(args)
    # the box and its centre are typed in the robot's frame, the poses written in it
    p = plan(robot, args.plan, io.axes(args.box), io.point(args.center), index=args.index,
             seed=args.seed, z_only=args.z_only, n_candidates=args.candidates,
             min_type1=args.min_type1, min_type2=args.min_type2, progress=progress)
    out = {"n_poses": int(len(p.theta)), "index": p.index, "index_value": p.value,
           "observability": p.observability, "rank": p.rank, "fixed": p.fixed,
           "unidentifiable": [_machine_words(w, frame) for w in p.unidentifiable],
           "candidates": p.candidates, "sweeps": p.sweeps,
           "z_only": p.z_only, "seed": args.seed, "frame": _frame_report(frame),
           "poses": [{"theta_deg": [float(t) for t in np.rad2deg(io.theta_out(th))],
                      "point": [float(c) for c in io.point_out(pt)]}
                     for th, pt in zip(p.theta, p.points)]}
    summary = (f"planned {len(p.theta)} poses of {p.candidates} usable candidates "
               f"({'z only' if p.z_only else 'x, y, z'} measured): {p.index} = {p.value:.4g}, "
               f"rank {p.rank} of 33")
    if not frame.is_thesis:
        summary += f"; poses in the robot's {frame.describe()}"
    if args.out is not None:
        _save(args.out, lambda f: write_measurements(f, p.theta, frame=frame))
        out["plan_file"] = args.out
        return out, summary + f"\nplan written to {args.out} (fill in x, y, z as measured)"
    if not args.json:
        print(summary, file=sys.stderr)
    return out, measurements_csv(p.theta, frame=frame).rstrip("\n")


def cmd_calibrate(args):
    robot = robot_of(args)  # in its own frame: poses are read and written in it (module)
    if (args.measurements is None) == (args.plan is None):
        raise CLIError("give --measurements FILE.csv to calibrate, or --plan N --box LX,LY,LZ to "
                       "plan the poses to measure (not both)")
    if args.plan is not None:
        if args.box is None:
            raise CLIError("--plan N needs --box LX,LY,LZ (the region to measure in)")
        bad = [o for o, v in (("--loss", args.loss != "linear"), ("--f-scale", args.f_scale),
                              ("--noise", args.noise), ("--tol-length", args.tol_length))
               if v]
        if bad:
            raise CLIError(f"{bad[0]} is for a calibration (--measurements), not for --plan")
        return _plan(args, robot)
    bad = [o for o, v in (("--box", args.box), ("--center", args.center), ("--z-only", args.z_only))
           if v]
    if bad:
        raise CLIError(f"{bad[0]} is for --plan, not for a calibration (--measurements)")
    return _calibrate(args, robot)


def register(command) -> None:
    from ..calibration import DEFAULT_FOLDS, LOSSES, RANK_RTOL
    from ..calibration.plan import DEFAULT_CANDIDATES, MIN_TYPE1, MIN_TYPE2
    from ..calibration.identify import INDICES

    p = command("calibrate", cmd_calibrate,
                "calibration: identify the built robot from measured poses (--measurements "
                "FILE.csv, --out FILE.toml), or plan the poses to measure (--plan N --box "
                "LX,LY,LZ)")
    add_memory_limit(p)
    add_geometry(p)
    p.add_argument("--measurements", metavar="FILE.csv",
                   help="measurement file: header theta1_deg,theta2_deg,theta3_deg,x,y,z, one row per "
                   "pose (commanded angles, measured position in the robot's frame and unit: a "
                   "Klipper robot's angles are its steppers a, b, c, positive up; an empty cell "
                   "for a coordinate not measured)")
    p.add_argument("--out", metavar="FILE",
                   help="calibration: write the identified robot as a robot file (TOML); plan: write "
                   "the planned poses as a measurement file (CSV) to fill in")
    p.add_argument("--loss", choices=LOSSES, default="linear",
                   help="least-squares loss: linear (default), or soft_l1 / huber for outliers")
    p.add_argument("--f-scale", type=_length, metavar="F",
                   help="robust losses: residual (robot's unit) beyond which a coordinate counts as "
                   "an outlier (default 1.345 times the residuals' robust spread after a plain fit)")
    p.add_argument("--folds", type=_count, default=DEFAULT_FOLDS, metavar="K",
                   help=f"k-fold validation: the held-out error (default {DEFAULT_FOLDS}; 0 for none)")
    p.add_argument("--seed", type=_count, default=0, metavar="S",
                   help="seed of the folds' shuffle and of the plan's start (default 0)")
    p.add_argument("--rtol", type=_fraction, default=RANK_RTOL, metavar="X",
                   help=f"rank threshold: singular values of the scaled identification Jacobian below X "
                   f"times the largest count as unseen (default {RANK_RTOL:g})")
    p.add_argument("--tol-length", type=_length, metavar="T",
                   help="tolerances as a prior: the lengths were built within +-T (robot's unit); with "
                   "--tol-angle-deg and --tol-theta0-deg")
    p.add_argument("--tol-angle-deg", type=_length, metavar="A",
                   help="tolerances as a prior: joint angles and axis tilts within +-A degrees")
    p.add_argument("--tol-theta0-deg", type=_length, metavar="E",
                   help="tolerances as a prior: actuator zero offsets within +-E degrees")
    p.add_argument("--noise", type=_length, metavar="SIGMA",
                   help="with the tolerances: the instrument's standard deviation per coordinate "
                   "(robot's unit; default: estimated by the plain fit)")
    p.add_argument("--plan", type=_positive_int, metavar="N", help="plan N poses to measure")
    p.add_argument("--box", type=positive_triple, metavar="LX,LY,LZ",
                   help="plan: the box to measure in (edge lengths along the robot's axes)")
    p.add_argument("--center", type=triple, metavar="X,Y,Z",
                   help="plan: the box's centre in the robot's frame (default: the home position)")
    p.add_argument("--index", choices=INDICES, default="O1",
                   help="plan: the observability index to maximise (default O1, D-optimal)")
    p.add_argument("--z-only", action="store_true",
                   help="plan for an instrument that measures z alone")
    p.add_argument("--candidates", type=_positive_int, default=DEFAULT_CANDIDATES, metavar="N",
                   help=f"plan: grid points of the box tried as candidates (default {DEFAULT_CANDIDATES})")
    p.add_argument("--min-type1", type=_margin, default=MIN_TYPE1, metavar="M",
                   help=f"plan: smallest type I singularity measure of a usable candidate "
                   f"(default {MIN_TYPE1:g})")
    p.add_argument("--min-type2", type=_margin, default=MIN_TYPE2, metavar="M",
                   help=f"plan: smallest type II singularity measure of a usable candidate "
                   f"(default {MIN_TYPE2:g})")
    p.add_argument("--progress", action="store_true",
                   help="report progress on stderr also with --json")
