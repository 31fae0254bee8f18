"""``deltalib stiffness --link ...``: the stiffness with the links' compliance in series
with the actuators (:mod:`deltalib.links`), beside the actuators' alone, in N/mm.

The options are added to the ``stiffness`` command (:func:`add_link_options`); with
``--link`` the command also reports, at its point, the platform's stiffness matrix
without and with the links, their smallest eigenvalues (the stiffness in the weakest
direction) and the share the links leave.  Sections in metres, moduli in Pa, the
actuators' stiffness ``--k`` in N m/rad, the robot's unit from its file or ``--unit``.
"""

from __future__ import annotations

import numpy as np

from ..dynamics import metres_per_unit
from ..links import DEFAULT_SPACING, Links, compare_stiffness, parse_section
from .common import CLIError, _fmt, machine_io, number

__all__ = ["add_link_options", "link_report"]


def add_link_options(p) -> None:
    g = p.add_argument_group("links that bend (SI: m, Pa; with --link the report adds the stiffness in N/mm)")
    g.add_argument("--link", metavar="KIND:..",
                   help="the upper arms' section and material: tube:OD,ID,E,G or rect:W,H,E,G (W along the "
                   "actuator axis, H in the arm's plane), m and Pa; needs --k in N m/rad")
    g.add_argument("--rods", metavar="KIND:..",
                   help="each rod's section: tube:OD,ID,E or solid:D,E (m, Pa; default: rigid rods)")
    g.add_argument("--rod-spacing", type=number, metavar="M",
                   help=f"distance between a parallelogram's two rods, m (default {DEFAULT_SPACING:g} a)")
    g.add_argument("--unit", choices=("mm", "cm", "m"),
                   help="length unit of --a --b --R --r and --point (a robot file states its own)")


def link_report(args, model, robot, point):
    """``(out, lines)`` of the links' part of the report, or ``({}, [])`` without --link."""
    if args.link is None:
        for opt, v in (("--rods", args.rods), ("--rod-spacing", args.rod_spacing)):
            if v is not None:
                raise CLIError(f"{opt} goes with --link (the arms' section)")
        return {}, []
    if args.k is None:
        raise CLIError("--link needs the actuators' stiffness --k in N m/rad (the default 1 is a unit value)")
    if args.robot is None and getattr(args, "preset", None) is None and args.unit is None:
        raise CLIError("--link needs the length unit: --unit mm|cm|m with --a --b --R --r")
    if args.robot is not None and robot.unit is None and args.unit is None:
        raise CLIError(f"the robot file {args.robot} states no unit: add unit = \"mm\" (or cm, m) to it, or give --unit")
    arm = parse_section(args.link, what="--link")
    rods = None if args.rods is None else parse_section(args.rods, what="--rods", need_g=False)
    if args.rod_spacing is not None and not args.rod_spacing > 0:
        raise CLIError(f"--rod-spacing must be positive (m), got {args.rod_spacing:g}")
    links = Links(arm, rods, args.rod_spacing)
    metres = metres_per_unit(robot, args.unit)        # refuses a unit that contradicts the file's
    unit = robot.unit or args.unit
    res = compare_stiffness(model, point, links, k=args.k, unit=unit)
    io = machine_io(args)
    spacing = (args.rod_spacing if args.rod_spacing is not None
               else float(np.mean(robot.legs.a)) * DEFAULT_SPACING * metres)
    out = {"stiffness_without_links_N_per_mm": float(res.min_without),
           "stiffness_with_links_N_per_mm": float(res.min_with),
           "links_share": float(res.ratio),
           "K_without_links_N_per_mm": np.asarray(io.matrix(res.without)).tolist(),  # the robot's axes
           "K_with_links_N_per_mm": np.asarray(io.matrix(res.with_links)).tolist(),
           "link": arm.describe(), "rods": "rigid" if rods is None else rods.describe(),
           "rod_spacing_m": spacing}
    lines = [f"stiffness in the weakest direction (k = {_fmt(args.k)} N m/rad): "
             f"{_fmt(res.min_without)} N/mm without the links, {_fmt(res.min_with)} N/mm with them "
             f"({100 * float(res.ratio):.1f} % left)",
             f"links: arms {arm.describe()}; rods {out['rods']}; rod spacing {_fmt(out['rod_spacing_m'])} m"]
    return out, lines

