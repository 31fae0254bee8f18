"""``deltalib import``, ``deltalib export`` and ``deltalib presets``: firmware configurations
in and out (:mod:`deltalib.firmware`) and the published robots (:mod:`deltalib.presets`).

``import`` reads a Klipper ``rotary_delta`` or Smoothieware rotary delta configuration and
writes the robot file (``--out``; the robot file's text on stdout without it); what it
assumed (defaults, the effector radius Klipper does not have) goes to stderr.  ``export``
writes the kinematics sections of a configuration for any robot (stdout, or ``--out``);
what the firmware cannot express, and the position error the nearest configuration
leaves over the workspace, goes to stderr.
"""

from __future__ import annotations

import sys

from .common import CLIError, _fmt, add_geometry, machine_of, number

__all__ = ["register", "cmd_import", "cmd_export", "cmd_presets", "level2_steps"]


def _say(lines) -> None:
    for line in lines:
        print(f"deltalib: {line}", file=sys.stderr, flush=True)


def cmd_import(args):
    from .. import firmware
    from ..robotfile import machine_toml, save_machine

    options = {} if args.effector_radius is None else {"effector_radius": args.effector_radius}
    machine = firmware.read(args.config, args.format, **options)
    text = machine_toml(machine)
    if args.out is not None:
        try:
            save_machine(machine, args.out)
        except OSError as exc:
            raise CLIError(f"cannot write the robot file {args.out!r}: {exc.strerror or exc}") from None
    fr = machine.frame
    out = {"format": fr.name, "source": machine.source, "robot": machine.robot.as_dict(),
           "machine": machine.as_dict(), "notes": list(machine.notes), "out": args.out,
           "robot_file": text}
    if args.out is None and not args.json:
        if machine.notes:
            _say(machine.notes)
        return out, text.rstrip("\n")
    g = machine.robot.drawing
    lines = [f"read {machine.source}: {fr.describe()}",
             f"robot: a = {_fmt(g.a)}, b = {_fmt(g.b)}, R = {_fmt(g.R)}, r = {_fmt(g.r)} mm"
             + ("" if machine.robot.is_nominal else " (means of the legs; per leg in the robot file)"),
             "step: " + ("not known" if machine.step_deg is None else f"{_fmt(machine.step_deg)} deg"),
             *[f"note: {n}" for n in machine.notes]]
    if args.out is not None:
        lines.append(f"wrote {args.out}")
    return out, "\n".join(lines)


def cmd_export(args):
    from .. import firmware

    machine = machine_of(args)
    opts = {}
    if args.shoulder_height is not None:
        if args.format != "klipper":
            raise CLIError("--shoulder-height is Klipper's; for Smoothieware give --z-offset")
        opts["shoulder_height"] = args.shoulder_height
    if args.z_offset is not None:
        if args.format != "smoothieware":
            raise CLIError("--z-offset is Smoothieware's delta_z_offset; for Klipper give --shoulder-height")
        opts["z_offset"] = args.z_offset
    res = firmware.export(machine, args.format, **opts)
    if args.out is not None:
        from pathlib import Path

        from ..robotfile import _write_atomic

        try:
            _write_atomic(Path(args.out), res.text)
        except OSError as exc:
            raise CLIError(f"cannot write {args.out!r}: {exc.strerror or exc}") from None
    _say(res.notes)  # on stderr also with --json (whose "notes" hold the same lines)
    out = {"format": args.format, "config": res.text, "exact": res.exact, "notes": list(res.notes),
           "error_max_mm": res.error_max, "error_rms_mm": res.error_rms, "points": res.points,
           "out": args.out}
    if args.out is None:
        text = res.text.rstrip("\n")
    else:
        text = f"wrote {args.out}" + ("" if res.exact else
                                      f" (nearest configuration: misses by up to {res.error_max:.4g} mm)")
    return out, text


def cmd_presets(args):
    from ..presets import PRESETS

    rows, out = [], []
    for p in PRESETS.values():
        m = p.machine()
        g = m.robot.drawing
        d = p.as_dict()
        d.update(robot=m.robot.as_dict(), machine=m.as_dict())
        out.append(d)
        step = "-" if m.step_deg is None else f"{m.step_deg:.4g}"
        rows.append(f"{p.key:<17} {g.a:>8.5g} {g.b:>8.5g} {g.R:>8.5g} {g.r:>8.5g} {p.unit:>4} "
                    f"{m.frame.name:>12} {step:>8}  {p.title} [{p.source}]")
    head = (f"{'preset':<17} {'a':>8} {'b':>8} {'R':>8} {'r':>8} {'unit':>4} {'frame':>12} "
            f"{'step deg':>8}  robot [source in book/references.bib]")
    foot = ["", "estimated: " + "; ".join(f"{p.key}: {', '.join(p.estimated)}" for p in PRESETS.values()
                                          if p.estimated),
            "(deltalib presets --json gives each preset's published numbers, what is stated and what is "
            "estimated and how; deltalib robot --preset NAME prints one leg by leg)"]
    return {"presets": out}, "\n".join([head, *rows, *foot])


def level2_steps(args, out: dict, text: str):
    """Add to ``level2``'s answer, for a robot with a step angle: eps_d in steps, and with
    ``--eps-steps K`` whether K steps of error meet the targets."""
    machine = machine_of(args)
    step = machine.step_deg
    k = getattr(args, "eps_steps", None)
    if step is None:
        if k is not None:
            raise CLIError("--eps-steps needs the robot's step angle: a robot imported from a firmware "
                           "configuration (deltalib import), a preset with one, or step_deg in the robot "
                           "file's [firmware] table")
        return out, text
    out["step_deg"] = step
    out["eps_d_steps"] = out["eps_d_deg"] / step
    lines = [text, f"eps_d = {_fmt(out['eps_d_steps'])} steps of {_fmt(step)} deg"]
    if k is not None:
        if not k > 0:
            raise CLIError(f"--eps-steps must be positive, got {k:g}")
        out["eps_steps"] = k
        out["eps_steps_deg"] = k * step
        out["meets_targets"] = bool(k * step <= out["eps_d_deg"])
        lines.append(f"{_fmt(k)} steps = {_fmt(k * step)} deg: the targets "
                     + ("hold over the box" if out["meets_targets"] else "are NOT met over the box"))
    return out, "\n".join(lines)


def register(command) -> None:
    from ..firmware import FORMATS

    p = command("import", cmd_import, "read a firmware configuration (Klipper rotary_delta, Smoothieware "
                "rotary delta) into a robot file, in the firmware's frame, with its step angle")
    p.add_argument("config", metavar="CONFIG", help="the configuration file (printer.cfg, config)")
    p.add_argument("--format", choices=list(FORMATS),
                   help="the configuration's firmware (default: from its text: [printer] for Klipper, "
                   "arm_solution for Smoothieware)")
    p.add_argument("--out", metavar="FILE", help="write the robot file there (default: print it)")
    p.add_argument("--effector-radius", type=number, metavar="MM",
                   help="Klipper: the effector joints' radius r, mm (Klipper has only R - r = "
                   "shoulder_radius; default r = shoulder_radius; no computed quantity depends on it)")
    p = command("export", cmd_export, "write a firmware configuration's kinematics for a robot; what the "
                "firmware cannot express is reported on stderr with the position error the nearest "
                "configuration leaves over the workspace")
    add_geometry(p)
    p.add_argument("--format", choices=list(FORMATS), required=True, help="the firmware")
    p.add_argument("--out", metavar="FILE", help="write the configuration there (default: print it)")
    p.add_argument("--shoulder-height", type=number, metavar="MM",
                   help="Klipper's shoulder_height for a robot without a bed frame (default: the bed at "
                   "the lowest point the effector reaches on the axis)")
    p.add_argument("--z-offset", type=number, metavar="MM",
                   help="Smoothieware's delta_z_offset for a robot without a bed frame")
    command("presets", cmd_presets, "list the published robots that --preset NAME names: dimensions, "
            "unit, frame, step angle, what is estimated, and their sources")
