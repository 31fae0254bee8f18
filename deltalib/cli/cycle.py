"""``deltalib cycle``: what the motors must do over the pick-and-place cycle, and the
holding torques at rest (:mod:`deltalib.dynamics`, :mod:`deltalib.motion`).

Positions are in the robot's length unit (a robot file's ``unit``, or ``--unit`` with
``--a --b --R --r``), in the robot's frame: the thesis frame (z down) for a drawing, a
firmware's frame (Klipper, Smoothieware: z up) for a robot file or a preset that states
one (:mod:`deltalib.frames`, :func:`~deltalib.cli.common.machine_io`): ``--at``,
``--center``, ``--box``, ``--grid`` and ``--direction-deg`` are typed in it, points are
printed in it, and the per-motor lists are in its actuators' order (signed torques in
its sense of the arm angles).  Every physical quantity is SI whatever the length unit:
masses in kg, inertias in kg m^2, torques in N m, times in s, speeds in rpm.  Torques and
speeds are at the motor shafts (through ``gear``).
"""

from __future__ import annotations

import math

import numpy as np

from .. import budget
from ..dynamics import Dynamics, Masses, Motor
from ..errors import InputError
from ..motion import (DEFAULT_LAW, DEFAULT_SAMPLES, LAWS, Cycle, CycleProfile, cycle_scale,
                      placements)
from .common import (CLIError, _fmt, add_geometry, int_triple, machine_io, number, positive_triple,
                     robot_of, triple)

__all__ = ["register", "cmd_cycle", "parse_pairs", "MOTOR_KEYS", "MASS_KEYS"]

#: The keys of --motor and --masses (the issue's public names), and the optional extras.
MOTOR_KEYS = ("max_torque_Nm", "max_speed_rpm", "inertia_kgm2", "gear")
MASS_KEYS = ("platform_kg", "payload_kg", "arm_kg", "rod_kg")
MASS_EXTRAS = ("rod_split", "arm_com", "arm_inertia_kgm2", "elbow_kg", "rods_per_leg")
#: Most instants per cycle, and placements times instants in all.
MAX_SAMPLES = 100_000
MAX_CYCLE_POINTS = 5_000_000
#: Peak bytes per sampled instant of the cycle's profile (the Jacobian's factors, the
#: torques' parts and their temporaries), an upper bound.
BYTES_PER_INSTANT = 2_000


def parse_pairs(text: str, allowed, option: str) -> dict:
    """``key=value,key=value`` as a dict of floats; unknown or repeated keys and values that
    are not finite numbers are one line naming them."""
    out: dict = {}
    for part in str(text).split(","):
        key, sep, value = part.strip().partition("=")
        key = key.strip()
        if not sep or not key:
            raise CLIError(f"{option} {text!r:.80}: expected key=value pairs separated by commas "
                           f"(keys: {', '.join(allowed)})")
        if key not in allowed:
            raise CLIError(f"{option}: unknown key {key!r} (known: {', '.join(allowed)})")
        if key in out:
            raise CLIError(f"{option}: {key} given twice")
        try:
            v = number(value.strip())
        except Exception:
            raise CLIError(f"{option}: {key} = {value.strip()!r:.40} is not a finite number") from None
        out[key] = v
    return out


def _masses(args, static: bool) -> Masses:
    if args.masses is None:
        raise CLIError("--masses is required: platform_kg=..,payload_kg=..,arm_kg=..,rod_kg=.. (kg)")
    given = parse_pairs(args.masses, MASS_KEYS + MASS_EXTRAS, "--masses")
    if not static:
        missing = [k for k in MASS_KEYS if k not in given]
        if missing:
            raise CLIError(f"--masses for a cycle needs every one of {', '.join(MASS_KEYS)} "
                           f"(missing: {', '.join(missing)}; only --static may leave the arms' and rods' out)")
    if "platform_kg" not in given:
        raise CLIError("--masses needs platform_kg (kg)")
    if "rods_per_leg" in given:
        r = given["rods_per_leg"]
        if r != int(r):
            raise CLIError(f"--masses: rods_per_leg = {r:g} must be an integer")
        given["rods_per_leg"] = int(r)
    masses = Masses(**given)
    for k in ("platform_kg",) + (() if static else ("arm_kg", "rod_kg")):
        if getattr(masses, k) <= 0.0:
            raise CLIError(f"--masses: {k} = {getattr(masses, k):g} must be positive"
                           + ("" if static else " for a cycle (a moving part has mass)"))
    return masses


def _motor(args) -> Motor:
    if args.motor is None:
        return Motor()
    return Motor(**parse_pairs(args.motor, MOTOR_KEYS, "--motor"))


def _dynamics(args, static: bool):
    robot = robot_of(args)
    if args.robot is None and args.preset is None and args.unit is None:
        raise CLIError("--unit mm|cm|m is required with --a --b --R --r: the dynamics is in SI units")
    if args.robot is not None and robot.unit is None and args.unit is None:
        raise CLIError(f"the robot file {args.robot} states no unit: add unit = \"mm\" (or cm, m) to it, or give --unit")
    return Dynamics(robot, _masses(args, static), _motor(args), unit=args.unit), robot


def _static(args, dyn: Dynamics, robot, io):
    for opt, v in (("--box", args.box), ("--cycle-time", args.cycle_time), ("--grid", args.grid),
                   ("--center", args.center), ("--scale", args.scale)):
        if v is not None:
            raise CLIError(f"--static gives the holding torques at one point (--at): {opt} does not apply")
    P = robot.home if args.at is None else io.point(args.at)
    shown = io.point_out(P)
    arm = dyn.static_torques(P)
    motor = arm / dyn.motor.gear
    # torques are conjugate to the arm angles: the robot's order and sense, as its angles
    motor_out, arm_out = io.theta_out(motor), io.theta_out(arm)
    out = {"point": [float(v) for v in shown], "unit": dyn.unit, "torque_Nm": [float(v) for v in motor_out],
           "arm_torque_Nm": [float(v) for v in arm_out], "gear": dyn.motor.gear, "moving_kg": dyn.moving_kg}
    frame = "z down" if io.thesis else io.frame.describe()
    lines = [f"holding torques at rest at {', '.join(_fmt(v) for v in shown)} ({dyn.unit}; {frame})",
             f"{'motor':<8} {'torque_Nm':>12} {'arm_torque_Nm':>14}"]
    for i in range(3):
        lines.append(f"{_motor_name(io, i):<8} {motor_out[i]:12.6g} {arm_out[i]:14.6g}")
    sense = ("the motor turns its arm up (against the weight)" if io.thesis or io.frame.angle_sign > 0
             else "the motor turns its arm down")
    lines.append(f"negative: {sense}; at the motor shaft through gear = {dyn.motor.gear:g}")
    if dyn.motor.max_torque_Nm is not None:
        worst = float(max(abs(motor)))
        lines.append(f"largest holding torque {worst:.6g} N m of max_torque_Nm = {dyn.motor.max_torque_Nm:g}")
        out["holds"] = worst < dyn.motor.max_torque_Nm
    return out, "\n".join(lines)


def _motor_name(io, i: int) -> str:
    """The name of the robot's i-th actuator (its own order): 1, 2, 3 or a, b, c, ..."""
    return str(i + 1) if io.thesis else io.frame.actuators[i]


def _per_motor(io, values) -> list:
    """Per-leg magnitudes (thesis legs) in the robot's actuators' order."""
    return [float(v) for v in (values if io.thesis else io.frame.actuators_from_legs(list(values)))]


def cmd_cycle(args):
    if args.samples < 12 or args.samples > MAX_SAMPLES:
        raise CLIError(f"--samples must be an integer from 12 to {MAX_SAMPLES}, got {args.samples}")
    if args.cycle_time is not None and not args.cycle_time > 0:
        raise CLIError(f"--cycle-time must be positive (seconds), got {args.cycle_time:g}")
    if args.scale is not None and not args.scale > 0:
        raise CLIError(f"--scale must be positive, got {args.scale:g}")
    if args.box is None and (args.center is not None or args.grid is not None):
        raise CLIError("--center and --grid go with --box, not with --at")
    dyn, robot = _dynamics(args, args.static)
    io = machine_io(args)  # points, boxes and directions typed in the robot's frame
    if args.static:
        return _static(args, dyn, robot, io)
    motor = dyn.motor
    if args.cycle_time is None and not motor.limited:
        raise CLIError("give --cycle-time S, or motor limits (--motor max_torque_Nm=..,max_speed_rpm=..) "
                       "for the shortest cycle time")
    unit_m = dyn.scale
    # the stroke's direction: the robot's xy axes are the thesis's turned by quarter turns
    direction = args.direction_deg if io.thesis else args.direction_deg + 90.0 * io.frame.quarter_turns
    box = io.axes(args.box)
    if args.box is not None:
        center = robot.home if args.center is None else io.point(args.center)
        scale = cycle_scale(box, unit_m, direction) if args.scale is None else args.scale
        grid = (5, 5, 3) if args.grid is None else tuple(io.axes(args.grid))
        try:
            centres = placements(box, center, unit_m, scale=scale, direction_deg=direction, grid=grid)
        except InputError as exc:
            raise InputError(io.text(str(exc)) if io.thesis else
                             str(exc).replace(f"box {', '.join(f'{v:g}' for v in box)}",
                                              f"box {', '.join(f'{v:g}' for v in args.box)}")) from None
    else:
        scale = 1.0 if args.scale is None else args.scale
        centres = [robot.home if args.at is None else io.point(args.at)]
    n = len(centres) * args.samples
    if n > MAX_CYCLE_POINTS:
        raise CLIError(f"{len(centres)} placements of {args.samples} instants ({n:,}) is more than "
                       f"{MAX_CYCLE_POINTS:,}: use a coarser --grid or fewer --samples")
    budget.check_grid("the cycle's torques", n, BYTES_PER_INSTANT, unit="samples")
    cycles = [Cycle(c, unit_m, scale=scale, direction_deg=direction, law=args.law) for c in centres]
    prof = CycleProfile(dyn, cycles, samples=args.samples, show_point=None if io.thesis else io.point_out)
    out = {"unit": dyn.unit, "law": args.law, "scale": scale, "lift_mm": 1000 * cycles[0].lift_m,
           "stroke_mm": 1000 * cycles[0].stroke_m, "direction_deg": args.direction_deg,
           "samples": args.samples, "placements": len(cycles), "gear": motor.gear,
           "moving_kg": dyn.moving_kg, "inertia_kgm2": _per_motor(io, dyn.inertia)}
    lines = []
    best = None
    if motor.limited:
        best = prof.min_cycle_time(motor)
        limiting = best.motor if io.thesis else io.frame.order[best.motor - 1] + 1  # the robot's own
        out.update(min_cycle_time_s=best.seconds, limited_by=best.limited_by, limiting_motor=limiting,
                   worst_center=[float(v) for v in io.point_out(np.asarray(cycles[best.placement].center))])
        if not io.thesis:
            out["limiting_actuator"] = io.frame.actuators[limiting - 1]
    T = best.seconds if args.cycle_time is None else args.cycle_time
    if best is not None and T < best.seconds * (1.0 - 1e-12):
        raise InputError(f"--cycle-time {T:g} s is shorter than the motors allow: the shortest is "
                         f"{best.seconds:.6g} s, set by the {best.limited_by} of motor "
                         f"{_motor_name(io, out['limiting_motor'] - 1)}")
    loads = prof.loads(T)
    out.update(loads.as_dict())
    for key in ("peak_torque_Nm", "rms_torque_Nm", "peak_speed_rpm", "peak_arm_torque_Nm"):
        out[key] = _per_motor(io, out[key])
    shown_at = io.point_out(np.asarray(cycles[0].center))
    where = (f"at {', '.join(_fmt(v) for v in shown_at)}" if args.box is None else
             f"over {len(cycles)} placements in the box {'x'.join(f'{v:g}' for v in args.box)}")
    lines.append(f"cycle: {out['lift_mm']:.4g} mm up, {out['stroke_mm']:.4g} mm across, down and back "
                 f"(scale {scale:.6g}; {LAWS[args.law].description}; rest at each corner) {where}")
    if best is not None:
        lines.append(f"shortest cycle time: {best.seconds:.6g} s ({60 / best.seconds:.4g} picks per minute), "
                     f"set by the {best.limited_by} of motor {_motor_name(io, out['limiting_motor'] - 1)}"
                     + ("" if args.box is None else
                        f" at the cycle about {', '.join(_fmt(v) for v in out['worst_center'])}"))
    lines.append(f"at a cycle time of {T:.6g} s (motor shafts, gear {motor.gear:g}):")
    lines.append(f"{'motor':<8} {'peak_torque_Nm':>15} {'rms_torque_Nm':>14} {'peak_speed_rpm':>15}")
    for i in range(3):
        lines.append(f"{_motor_name(io, i):<8} {out['peak_torque_Nm'][i]:15.6g} {out['rms_torque_Nm'][i]:14.6g} "
                     f"{out['peak_speed_rpm'][i]:15.6g}")
    return out, "\n".join(lines)


def register(command) -> None:
    p = command("cycle", cmd_cycle, "what the motors must do: peak and RMS torque and peak speed per "
                "motor over the pick-and-place cycle (25 mm up, 305 mm across, 25 mm down and back), the "
                "shortest cycle time the motors allow, or (--static) the holding torques at rest; SI units")
    add_geometry(p)
    p.add_argument("--unit", choices=("mm", "cm", "m"),
                   help="length unit of --a --b --R --r and of the points (a robot file states its own)")
    p.add_argument("--motor", metavar="K=V,..",
                   help="motor and gearbox: max_torque_Nm (at the motor shaft), max_speed_rpm, inertia_kgm2 "
                   "(rotor and gearbox, on the motor shaft; default 0), gear (motor turns per arm turn; default 1)")
    p.add_argument("--masses", metavar="K=V,..",
                   help="platform_kg, payload_kg, arm_kg (one upper arm), rod_kg (one rod; two a leg), kg; "
                   "optional rod_split (share at the elbow, default 0.5), arm_com (fraction of a, default "
                   "0.5), arm_inertia_kgm2 (default arm_kg a^2/3), elbow_kg, rods_per_leg (default 2)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--at", type=triple, metavar="X,Y,Z", help="the cycle's centre, in the robot's frame (default: home)")
    where.add_argument("--box", type=positive_triple, metavar="LX,LY,LZ",
                       help="W_P: the cycle anywhere in this box, edges along the robot's axes (the worst placement counts)")
    p.add_argument("--center", type=triple, metavar="X,Y,Z", help="box centre (default: home)")
    p.add_argument("--grid", type=int_triple, metavar="NX,NY,NZ",
                   help="placements of the cycle's centre in the box (default 5,5,3; an axis the cycle fills has one)")
    p.add_argument("--cycle-time", type=number, metavar="S",
                   help="cycle time, seconds (default: the shortest the motor limits allow)")
    p.add_argument("--law", choices=list(LAWS), default=DEFAULT_LAW,
                   help=f"motion law of each move (default {DEFAULT_LAW}: the 4-5-6-7 polynomial)")
    p.add_argument("--scale", type=number, metavar="S",
                   help="scale of the cycle (default 1 at a point; with --box the largest up to 1 that fits)")
    p.add_argument("--direction-deg", type=number, default=0.0, metavar="D",
                   help="direction of the 305 mm stroke in the robot's xy plane, degrees from its x axis (default 0)")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, metavar="N",
                   help=f"instants per cycle (default {DEFAULT_SAMPLES})")
    p.add_argument("--static", action="store_true",
                   help="the holding torques at rest at --at (torque_Nm per motor); the arms' and rods' masses "
                   "may be left out")
    p.add_argument("--max-memory-gb", type=float, metavar="GB", help="memory limit in GB (default: half the "
                   "memory available)")
