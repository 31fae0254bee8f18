"""``deltalib robot``: a robot as built, leg by leg (:mod:`deltalib.robot`)."""

from __future__ import annotations

from .common import _fmt, add_geometry, machine_of

__all__ = ["register", "cmd_robot"]

_ROWS = (("R", "R"), ("phi_deg", "phi (deg)"), ("h", "h"), ("tilt_radial_deg", "tilt radial (deg)"),
         ("tilt_vertical_deg", "tilt vertical (deg)"), ("a", "a"), ("theta0_deg", "theta0 (deg)"),
         ("b", "b"), ("r", "r"), ("psi_deg", "psi (deg)"), ("hp", "hp"))


def cmd_robot(args):
    machine = machine_of(args)
    robot = machine.robot
    out = robot.as_dict()
    unit = robot.unit or "the robot's unit"
    lines = [f"{'parameter':<20} {'leg 1':>14} {'leg 2':>14} {'leg 3':>14}"]
    for key, label in _ROWS:
        lines.append(f"{label:<20} " + " ".join(f"{_fmt(leg[key]):>14}" for leg in out["legs"]))
    lines.append(f"home (theta = 0): {', '.join(_fmt(v) for v in out['home'])}")
    lines.append(f"lengths in {unit}; frame: {robot.frame}; "
                 + ("nominal (every deviation zero)" if robot.is_nominal else "built (deviations from the drawing)"))
    if not machine.frame.is_thesis or machine.step_deg is not None or machine.name:
        # the machine's frame and firmware data (deltalib.firmware.machine), beside the legs
        out["machine"] = machine.as_dict()
        fr = machine.frame
        if not fr.is_thesis:
            legs = ", ".join(f"{fr.actuators[fr.order[i]]} = leg {i + 1}" for i in range(3))
            lines.append(f"{fr.describe()}; {legs}")
            lines.append(f"home in the {fr.name} frame: {', '.join(_fmt(v) for v in out['machine']['home'])}")
        if machine.step_deg is not None:
            lines.append(f"step angle: {_fmt(machine.step_deg)} deg (--eps-steps counts these)")
        if machine.name:
            lines.append(f"{machine.name}" + (f" [{machine.source}]" if machine.source else ""))
    return out, "\n".join(lines)


def register(command) -> None:
    p = command("robot", cmd_robot, "a robot as built, leg by leg: the 11 parameters of each leg "
                "(base joint R, phi_deg, h; actuator axis tilt_radial_deg, tilt_vertical_deg; arm a, "
                "zero offset theta0_deg; rod b; platform joint r, psi_deg, hp) and its home position")
    add_geometry(p)
