"""Random cases that hold the book's JavaScript port (``book/_static/explorers/deltalib.js``)
to deltalib.

:func:`generate` draws random geometries, points, actuated angles, actuator errors,
boxes and accuracy targets, and answers each case with deltalib exactly as the command
line does (the ``cmd_*`` functions of :mod:`deltalib.cli`, so the same quantities, units
and JSON keys: lengths in the geometry's unit, angles in degrees).  A case deltalib
refuses records the refusal (``"error"``: the message), and the port must refuse it too.

Each case is a dict ``{"fn", "args", "expect" | "error", "meta"}``:

* ``fn``: one of ``ik, fk, workspace, stiffness, error, level2, builtFk, tolerance,
  klipperConfig, klipperFk, klipperIk, klipperError`` (the port's names);
* ``args``: the port's positional arguments, in order, JSON-ready
  (``ik(G, P)``, ``fk(G, theta_deg)``, ``workspace(G, box, center)``,
  ``stiffness(G, P, k)``, ``error(G, P, eps_deg)``,
  ``level2(G, box, accuracy, {center, grid, eps_deg})``,
  ``builtFk(G, theta_deg, deviation, reference)``,
  ``tolerance(G, P, tol_length, tol_angle_deg, eps_deg)``) with ``G = {a, b, R, r}``;
* ``expect``: deltalib's JSON answer, or ``error``: deltalib's message;
* ``meta``: what the agreement test needs beyond the answer (for ``workspace``, the
  largest h_i deltalib found over the box, ``worst_h``, length^4).

The manufacturing-tolerance functions have no command-line twin of the same shape (the
``tolerance`` sub-command also runs Monte Carlo and the certified bound), so they are
answered by :mod:`deltalib.tolerance` directly, in the command line's units: ``builtFk`` by
:func:`deltalib.tolerance.built_fk` (the port's short deviation of 18, a, b, R, r, phi,
theta0 per leg with its six angles in degrees, placed in the robot's 33 parameters by
:func:`deltalib.tolerance.from_classic`; ``reference`` None for the larger z),
``tolerance`` by
:func:`deltalib.tolerance.linear` and :func:`deltalib.tolerance.worst_case` with
``method="enumerate"`` (every vertex of the tolerance box: what the port computes) at one
point, as ``{"linear": {dx, dy, dz, overall}, "worst_case": {...}, "vertices": 2^m}``.
These cases are drawn from their own random stream (``seed + 1``), after the others, so
that adding them left the earlier cases as they were.

The Klipper cases (``seed + 2``, last) hold the port's reading of a pasted configuration
(the paste-your-configuration explorer of chapter 11) to :mod:`deltalib.firmware.klipper`:
``klipperConfig(text)`` is ``deltalib import --format klipper FILE --json`` (its ``robot``
and ``machine``, the source's name left out), ``klipperFk(text, theta_deg)``,
``klipperIk(text, point)`` and ``klipperError(text, point, steps)`` are ``deltalib fk / ik
/ error --robot FILE`` (``--eps-steps``) of the imported robot, in Klipper's frame.  The
configurations are random rotary deltas (per-stepper arms and angles among them, so built
robots too; comments, continuation lines, a SAVE_CONFIG block, the two ways of stating the
step) and refusals of every class (:func:`_klipper_text`).

:func:`tolerances` states the agreement required of the port, and :func:`agree` applies
it; both are shared by the browser test and the unit test of this module.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .. import casestudy, cli
from .. import tolerance as _tol
from ..errors import DeltaError
from ..geometry import Geometry
from ..kinematics import fk
from ..workspace import box_check, h


__all__ = ["generate", "answer", "agree", "tolerances", "KINDS", "TOLERANCE_KINDS", "KLIPPER_KINDS",
           "NEAR_BOUNDARY"]

#: How many cases of each kind :func:`generate` draws per 1,000 (level2 is the costly one).
KINDS = {"ik": 200, "fk": 170, "workspace": 110, "boundary": 10, "stiffness": 200, "error": 200, "level2": 40,
         "refusals": 60}
#: Cases of the manufacturing-tolerance functions per 1,000 of :data:`KINDS` (drawn after
#: them, from their own random stream), refusals included.
TOLERANCE_KINDS = {"builtFk": 120, "tolerance": 120}
#: Cases of the Klipper functions per 1,000 of :data:`KINDS` (their own random stream).
KLIPPER_KINDS = {"klipperConfig": 60, "klipperFk": 40, "klipperIk": 40, "klipperError": 40}
#: Near-boundary band of the workspace check, as |max h_i over the box| / (a + b)^4: the
#: port refines the worst grid point of each h_i by a projected gradient ascent, deltalib by
#: L-BFGS-B; both stop within this of the local maximum, so ``box_inside`` may differ only
#: when deltalib's largest h_i is inside the band (the box touches the boundary of W).
NEAR_BOUNDARY = 1e-7


def tolerances() -> dict:
    """Relative agreement required per function (see :func:`agree`)."""
    return {"ik": 1e-9, "fk": 1e-9, "stiffness": 1e-9, "workspace": 1e-9, "error": 1e-6, "level2": 1e-6,
            "builtFk": 1e-6, "tolerance": 1e-6, "klipperConfig": 1e-12, "klipperFk": 1e-9, "klipperIk": 1e-9,
            "klipperError": 1e-6}


def _cli(command: str, G: dict, **options) -> dict:
    """Run one sub-command through the command line's own parser (its defaults, its
    checks) and return its JSON object.  Floats are passed as their repr, which reads
    back exactly; None options are left out."""
    argv = [command] + [x for k in ("a", "b", "R", "r") for x in (f"--{k}", repr(float(G[k])))]
    for name, value in options.items():
        if value is None:
            continue
        text = ",".join(repr(v) for v in value) if isinstance(value, (list, tuple)) else repr(value)
        argv += [f"--{name.replace('_', '-')}", text]
    args = cli.parse_args(argv)
    out, _ = args.func(args)
    return out


def answer(fn: str, args: list) -> dict:
    """deltalib's answer to one case as the command line gives it: ``{"expect": json}`` or
    ``{"error": message}`` (``meta`` added for ``workspace``)."""
    G = args[0]
    try:
        if fn == "ik":
            out = _cli("ik", G, point=args[1])
        elif fn == "fk":
            out = _cli("fk", G, theta_deg=args[1])
        elif fn == "workspace":
            out = _cli("workspace", G, box=args[1], center=args[2])
        elif fn == "stiffness":
            out = _cli("stiffness", G, point=args[1], k=args[2])
        elif fn == "error":
            out = _cli("error", G, point=args[1], eps_deg=args[2])
        elif fn == "level2":
            opts = args[3]
            out = _cli("level2", G, box=args[1], accuracy=args[2], center=opts.get("center"),
                       grid=opts["grid"], eps_deg=opts["eps_deg"])
        elif fn == "builtFk":
            out = _built_fk(G, *args[1:])
        elif fn == "tolerance":
            out = _tolerance(G, *args[1:])
        elif fn.startswith("klipper"):
            out = _klipper(fn, *args)
        else:
            raise ValueError(f"unknown function {fn!r}")
    except (DeltaError, cli.CLIError, _Refused) as exc:
        return {"error": str(exc)}
    res = {"expect": out}
    if fn == "workspace":
        g = Geometry(**G)
        chk = box_check(g, args[1], g.home if args[2] is None else args[2])
        res["meta"] = {"worst_h": float(chk.worst_h), "scale": (g.a + g.b) ** 4}
    return res


class _Refused(Exception):
    """A command line run that ended with status 2 (its one line)."""


_PARSER: list = []


def _run_cli(argv) -> dict:
    """The JSON answer of ``deltalib ARGV --json`` (its parser built once), or
    :class:`_Refused` with the one line the command line prints."""
    import json

    if not _PARSER:
        _PARSER.append(cli.build_parser())
    try:
        args = _PARSER[0].parse_args(cli._join_negative_values([*argv, "--json"]))
        out, _ = args.func(args)
    except (cli.CLIError, DeltaError) as exc:
        raise _Refused(str(exc).replace("\n", " ")) from None
    return json.loads(cli.json_text(out))


def _klipper(fn: str, text: str, *rest) -> dict:
    """deltalib's answer to a Klipper case (module docstring), through a temporary file."""
    import tempfile
    from pathlib import Path

    from ..firmware import klipper
    from ..robotfile import save_machine

    with tempfile.TemporaryDirectory() as tmp:
        try:
            return _klipper_in(fn, text, rest, Path(tmp), klipper, save_machine)
        except _Refused as exc:  # the messages name the file: the same for every run
            raise _Refused(str(exc).replace(tmp + os.sep, "")) from None
        except DeltaError as exc:
            raise _Refused(str(exc).replace(tmp + os.sep, "")) from None


def _klipper_in(fn, text, rest, tmp, klipper, save_machine) -> dict:
    """_klipper's work in the folder ``tmp``."""
    cfg = tmp / "printer.cfg"
    cfg.write_text(text, encoding="utf-8")
    if fn == "klipperConfig":
        out = _run_cli(["import", "--format", "klipper", str(cfg)])
        machine = {k: v for k, v in out["machine"].items() if k != "source"}
        return {"robot": out["robot"], "machine": machine}
    m = klipper.read(cfg)
    path = tmp / "robot.toml"
    save_machine(m, path)
    join = lambda v: ",".join(repr(float(x)) for x in v)  # noqa: E731
    if fn == "klipperFk":
        return _run_cli(["fk", "--robot", str(path), "--theta-deg", join(rest[0])])
    if fn == "klipperIk":
        return _run_cli(["ik", "--robot", str(path), "--point", join(rest[0])])
    point, steps = rest
    return _run_cli(["error", "--robot", str(path), "--point", join(point), "--eps-steps", repr(float(steps))])


def _built_fk(G: dict, theta_deg, deviation, reference) -> dict:
    """deltalib.tolerance.built_fk in the port's units (angles in degrees)."""
    g = Geometry(**G)
    q = np.asarray(deviation, float)
    if q.shape == (len(_tol.CLASSIC),):
        q = _tol.from_classic(np.concatenate([q[:12], np.radians(q[12:])]))
    P = _tol.built_fk(g, np.radians(np.asarray(theta_deg, float)), q, reference=reference)
    return {"point": [float(v) for v in P]}


def _tolerance(G: dict, point, tol_length, tol_angle_deg, eps_deg) -> dict:
    """The linear estimate and the worst case over every vertex of the tolerance box at
    one point (deltalib.tolerance.linear, worst_case(method="enumerate"))."""
    g = Geometry(**G)
    tol = _tol.tolerance_vector(tol_length, math.radians(tol_angle_deg), math.radians(eps_deg))
    lin = _tol.linear(g, point, tol)
    wc = _tol.worst_case(g, point, tol, method="enumerate", backend="auto" if np.count_nonzero(tol) < 18 else "numba")

    def est(e):
        return {k: float(v) for k, v in e._asdict().items()}
    return {"linear": est(lin), "worst_case": est(wc.estimate), "vertices": 2 ** int(np.count_nonzero(tol))}


def _geometry(rng, valid=True) -> dict:
    while True:
        G = {"a": float(rng.uniform(5, 45)), "b": float(rng.uniform(40, 95)),
             "R": float(rng.uniform(5, 25)), "r": float(rng.uniform(2, 15))}
        ok = G["b"] > abs(G["R"] + G["a"] - G["r"])
        if ok == valid:
            return G


def _home(G) -> list:
    reach = G["R"] + G["a"] - G["r"]
    return [0.0, 0.0, math.sqrt(G["b"] ** 2 - reach**2)]


def _reachable_point(rng, G) -> list:
    """A point of W: FK of random actuated angles (retry until the legs assemble)."""
    g = Geometry(**G)
    while True:
        th = np.radians(rng.uniform(-35, 65, 3))
        P, ok = fk(g, th, invalid="nan")
        if ok:
            return [float(v) for v in P]


def _case(fn, args) -> dict:
    return {"fn": fn, "args": args, **answer(fn, args)}


def generate(n: int = 1000, seed: int = 2026) -> list[dict]:
    """At least ``n`` random cases (mixed kinds, in the proportions of :data:`KINDS`),
    reproducible from ``seed``, each answered by deltalib (see the module docstring)."""
    rng = np.random.default_rng(seed)
    scale = n / 1000.0
    count = {k: max(1, math.ceil(v * scale)) for k, v in KINDS.items()}
    cases: list[dict] = []
    for _ in range(count["ik"]):
        G = _geometry(rng)
        if rng.random() < 0.8:
            P = _reachable_point(rng, G)
        else:  # anywhere about home, often outside W
            h = _home(G)
            span = G["a"] + G["b"]
            P = [float(h[0] + rng.uniform(-span, span)), float(h[1] + rng.uniform(-span, span)),
                 float(h[2] + rng.uniform(-span, span))]
        cases.append(_case("ik", [G, P]))
    for _ in range(count["fk"]):
        G = _geometry(rng)
        lim = 60 if rng.random() < 0.85 else 170  # wide angles: some cannot assemble
        cases.append(_case("fk", [G, [float(t) for t in rng.uniform(-lim, lim, 3)]]))
    for _ in range(count["workspace"]):
        G = _geometry(rng)
        h = _home(G)
        size = [float(v) for v in rng.uniform(0.05, 0.8, 3) * G["b"]]
        center = None if rng.random() < 0.5 else [float(h[0] + rng.normal(0, 5)), float(h[1] + rng.normal(0, 5)),
                                                  float(h[2] + rng.normal(0, 5))]
        cases.append(_case("workspace", [G, size, center]))
    # boxes that touch the boundary of W: the edge scale bisected on deltalib's box_inside,
    # then the last inside and the first outside box (a pair per draw)

    for _ in range(count["boundary"]):
        G = _geometry(rng)
        g = Geometry(**G)
        shape = rng.uniform(0.3, 1.0, 3)
        lo, hi = 0.0, 2.0 * G["b"]
        for _ in range(26):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if box_check(g, mid * shape).box_inside else (lo, mid)
        if lo > 0.0:
            cases.append(_case("workspace", [G, [float(v) for v in lo * shape], None]))
        cases.append(_case("workspace", [G, [float(v) for v in hi * shape], None]))
    for _ in range(count["stiffness"]):
        G = _geometry(rng)
        k = 1.0 if rng.random() < 0.5 else float(10 ** rng.uniform(-2, 3))
        cases.append(_case("stiffness", [G, _reachable_point(rng, G), k]))
    for _ in range(count["error"]):
        G = _geometry(rng)
        eps = float(10 ** rng.uniform(-3.5, 0.5))
        cases.append(_case("error", [G, _reachable_point(rng, G), eps]))
    for _ in range(count["level2"]):
        G = _geometry(rng)
        size = [float(v) for v in rng.uniform(0.05, 0.4, 3) * G["b"]]
        grid = [int(v) for v in rng.integers(2, 7, 3)]
        targets = [float(v) for v in rng.uniform(0.02, 0.6, 3)]
        lo = float(rng.choice([0.001, 0.01]))
        hi = float(rng.choice([0.5, 1.0, 2.0]))
        opts = {"center": None, "grid": grid, "eps_deg": [lo, hi]}
        cases.append(_case("level2", [G, size, targets, opts]))
    # refusals by construction: geometries that cannot assemble, bad numbers
    for j in range(count["refusals"]):
        kind = j % 6
        G = _geometry(rng, valid=kind != 0)
        if kind == 0:
            cases.append(_case("ik", [G, [0.0, 0.0, 50.0]]))
        elif kind == 1:
            cases.append(_case("error", [G, _reachable_point(rng, G), float(rng.choice([0.0, -0.1, 90.0, 120.0]))]))
        elif kind == 2:
            cases.append(_case("stiffness", [G, _reachable_point(rng, G), float(rng.choice([0.0, -1.0]))]))
        elif kind == 3:
            cases.append(_case("workspace", [G, [10.0, -5.0, 10.0], None]))
        elif kind == 4:
            bad = dict(G, **{str(rng.choice(["a", "b", "R", "r"])): float(rng.choice([0.0, -3.0]))})
            cases.append(_case("fk", [bad, [0.0, 0.0, 0.0]]))
        else:
            opts = {"center": None, "grid": [3, 3, 3], "eps_deg": list(casestudy.EPS_INTERVAL_DEG)}
            cases.append(_case("level2", [G, [5.0, 5.0, 5.0], [0.1, -0.2, 0.1], opts]))
    cases += _tolerance_cases(np.random.default_rng(seed + 1), scale)
    cases += _klipper_cases(np.random.default_rng(seed + 2), scale)
    return cases


def _klipper_cfg(rng) -> dict:
    """A random rotary delta: Klipper's example scaled, its steppers' arms and angles often
    different, each endstop where its arm is 0.5-0.9 rad up above the build centre."""
    k = float(rng.uniform(0.5, 2.0))
    cfg = {"SR": float(rng.uniform(15, 60)) * k, "SH": float(rng.uniform(380, 440)) * k,
           "ua": [170.0 * k] * 3, "la": [320.0 * k] * 3, "angle": [None] * 3, "pe": None}
    if rng.random() < 0.5:      # a built robot: each stepper its own
        cfg["ua"] = [float(v) for v in 170.0 * k * rng.uniform(0.97, 1.03, 3)]
        cfg["la"] = [float(v) for v in 320.0 * k * rng.uniform(0.97, 1.03, 3)]
        cfg["angle"] = [float(a + rng.uniform(-3, 3)) for a in (30.0, 150.0, 270.0)]
    s = rng.uniform(0.5, 0.9, 3)
    cfg["pe"] = [cfg["SH"] + a * math.sin(t) - math.sqrt(b * b - (cfg["SR"] + a * math.cos(t)) ** 2)
                 for a, b, t in zip(cfg["ua"], cfg["la"], s)]
    return cfg


def _klipper_text(rng, cfg, bad: str | None = None) -> str:
    """A Klipper configuration of ``cfg`` in one of the forms Klipper reads (sections in any
    order, comments, continuation lines, '=' or ':', the step as step_distance or as
    gear_ratio with microsteps, defaults taken from stepper_a, a SAVE_CONFIG block), or with
    one defect ``bad`` (:data:`_KLIPPER_BAD`)."""
    sep = ": " if rng.random() < 0.7 else " = "
    steps = []
    for _ in range(3):
        if rng.random() < 0.5:
            steps.append(["step_distance" + sep + repr(float(2 * math.pi / rng.choice([3200, 6400, 12800])))])
        else:
            ms = int(rng.choice([8, 16, 32]))
            steps.append(["microsteps" + sep + str(ms),
                          "gear_ratio" + sep + f"{int(rng.integers(40, 120))}:16, {int(rng.integers(20, 60))}:16"]
                         + (["full_steps_per_rotation" + sep + "400"] if rng.random() < 0.3 else []))
    printer = ["[printer]", "kinematics" + sep + "rotary_delta", "max_velocity" + sep + "300",
               "shoulder_radius" + sep + repr(cfg["SR"]), "shoulder_height" + sep + repr(cfg["SH"])]
    stp = []
    for i, name in enumerate(("stepper_a", "stepper_b", "stepper_c")):
        body = [f"[{name}]", "step_pin" + sep + f"PA{i}  # the pin", *steps[i]]
        if i == 0 or cfg["ua"][i] != cfg["ua"][0] or rng.random() < 0.3:
            body.append("upper_arm_length" + sep + repr(cfg["ua"][i]))
        if i == 0 or cfg["la"][i] != cfg["la"][0] or rng.random() < 0.3:
            body.append("lower_arm_length" + sep + repr(cfg["la"][i]))
        body.append("position_endstop" + sep + repr(cfg["pe"][i]))
        if cfg["angle"][i] is not None:
            body.append("angle" + sep + repr(cfg["angle"][i]))
        stp.append(body)
    other = [["[extruder]", "step_pin: PB1", "rotation_distance: 22.6", "heater_pin: PB2"],
             ["[gcode_macro START]", "gcode:", "    G28", "    G1 Z10 ; up"], ["[mcu]", "serial: /dev/ttyACM0"]]
    blocks = [printer, *stp, *other]
    order = rng.permutation(len(blocks))
    text = "\n\n".join("\n".join(blocks[j]) for j in order) + "\n"
    if rng.random() < 0.2:
        text += ("\n#*# <---------------------- SAVE_CONFIG ---------------------->\n#*# DO NOT EDIT THIS BLOCK OR "
                 f"BELOW. The contents are auto-generated.\n#*#\n#*# [printer]\n"
                 f"#*# shoulder_height = {cfg['SH'] + 0.5!r}\n")
    if bad == "not rotary":
        text = text.replace("kinematics" + sep + "rotary_delta", "kinematics" + sep + "delta")
    elif bad == "missing key":
        text = text.replace("shoulder_radius" + sep + repr(cfg["SR"]) + "\n", "")
    elif bad == "negative length":
        text = text.replace("lower_arm_length" + sep + repr(cfg["la"][0]), "lower_arm_length" + sep + "-3")
    elif bad == "section twice":
        text += "\n[stepper_b]\nangle: 150\n"
    elif bad == "not a number":
        text = text.replace("shoulder_height" + sep + repr(cfg["SH"]), "shoulder_height" + sep + "4l2")
    elif bad == "no step":
        text = text.replace("\n".join(steps[2]), "dir_pin: PC2")
    elif bad == "endstop out of reach":
        text = text.replace("position_endstop" + sep + repr(cfg["pe"][1]), "position_endstop" + sep + "-1e4")
    elif bad == "rods too short":
        text = text.replace("lower_arm_length" + sep + repr(cfg["la"][0]), "lower_arm_length" + sep + "20")
    elif bad == "binary":
        text = text.replace("[mcu]", "[mcu]\x00")
    return text


#: The defects of the refused Klipper configurations.
_KLIPPER_BAD = ("not rotary", "missing key", "negative length", "section twice", "not a number", "no step",
                "endstop out of reach", "rods too short", "binary")


def _klipper_cases(rng, scale: float) -> list[dict]:
    """The Klipper cases (module docstring): configurations, then fk, ik and the error."""
    from ..firmware import klipper

    cases: list[dict] = []
    count = {k: max(1, math.ceil(v * scale)) for k, v in KLIPPER_KINDS.items()}
    for j in range(count["klipperConfig"]):
        cfg = _klipper_cfg(rng)
        bad = _KLIPPER_BAD[(j // 3) % len(_KLIPPER_BAD)] if j % 3 == 2 else None
        cases.append(_case("klipperConfig", [_klipper_text(rng, cfg, bad)]))

    def valid():
        while True:
            text = _klipper_text(rng, _klipper_cfg(rng))
            try:
                return text, klipper.parse(text)
            except DeltaError:  # (a drawn robot that cannot assemble: draw again)
                continue

    def reachable(m):
        while True:
            s = rng.uniform(-0.5, 0.9, 3)
            Pm, ok = fk(m.robot, m.frame.angles_to_thesis(s), invalid="nan")
            if ok:
                return [float(v) for v in m.frame.from_thesis(Pm)]

    for j in range(count["klipperFk"]):
        text, m = valid()
        lim = 175 if j % 8 == 4 else 60    # wide angles: some cannot assemble
        theta = [float(t) for t in rng.uniform(-lim, lim, 3)]
        if j % 8 == 0:
            theta[1] = 400.0                 # refused by the command line
        cases.append(_case("klipperFk", [text, theta]))
    for j in range(count["klipperIk"]):
        text, m = valid()
        P = reachable(m)
        if j % 8 == 7:   # outside the workspace
            P = [P[0] * 5.0, P[1], P[2]]
        cases.append(_case("klipperIk", [text, P]))
    for j in range(count["klipperError"]):
        text, m = valid()
        P = reachable(m)
        steps = float(rng.choice([1.0, 2.0, 0.5, 10.0])) if j % 10 else float(rng.choice([0.0, -1.0]))
        cases.append(_case("klipperError", [text, P, steps]))
    return cases



def _tolerance_cases(rng, scale: float) -> list[dict]:
    """The built robot's forward kinematics and the tolerance estimates (module docstring)."""
    cases: list[dict] = []
    count = {k: max(1, math.ceil(v * scale)) for k, v in TOLERANCE_KINDS.items()}
    for j in range(count["builtFk"]):
        G = _geometry(rng)
        th = [float(t) for t in rng.uniform(-40, 70, 3)]
        size = float(rng.choice([0.01, 0.3, 3.0]))
        q = [float(v) for v in np.concatenate([rng.normal(0, size, 12), rng.normal(0, 5 * size, 6)])]
        kind = j % 10
        ref = None
        if kind in (1, 2, 3, 4):  # the side of the commanded pose, or the mirror side
            P, ok = fk(Geometry(**G), np.radians(th), invalid="nan")
            if ok:
                ref = [float(v) for v in P] if kind < 4 else [float(P[0]), float(P[1]), float(-P[2])]
        if kind == 5:  # distal links far too short: cannot assemble
            q[3:6] = [-0.6 * G["b"]] * 3
            th = [float(t) for t in rng.uniform(-170, 170, 3)]
        if kind == 6 and j % 20 == 6:  # a wrong vector
            q = q[:17]
        cases.append(_case("builtFk", [G, th, q, ref]))
    for j in range(count["tolerance"]):
        G = _geometry(rng)
        P = _reachable_point(rng, G)
        T = float(10 ** rng.uniform(-3, -0.5))
        A = float(rng.choice([0.0, 10 ** rng.uniform(-3, -0.5)]))
        eps = float(rng.choice([0.0, 10 ** rng.uniform(-3, -0.5)]))
        kind = j % 12
        if kind == 1:
            T = 0.0 if j % 24 == 1 else T
        elif kind == 2:  # often outside W
            h = _home(G)
            span = G["a"] + G["b"]
            P = [float(h[k] + rng.uniform(-span, span)) for k in range(3)]
        elif kind == 3:  # bad tolerances
            T, A, eps = [(-0.01, A, eps), (min(G.values()) * 1.01, A, eps), (T, 95.0, eps), (T, A, 90.0)][(j // 12) % 4]
        elif kind == 4:  # coarse tolerances: some built robots cannot assemble near the boundary
            T = float(rng.uniform(0.5, 0.9) * min(G.values()))
        cases.append(_case("tolerance", [G, P, T, A, eps]))
    return cases


def _rel(x, y, scale) -> float:
    return abs(float(x) - float(y)) / max(abs(float(scale)), 1e-300)


def _check_outside(case: dict, point) -> str | None:
    """The port's outside point must lie in the box and outside W (by deltalib's h_i)."""
    G, size, center = case["args"][:3]
    g = Geometry(**G)
    c = np.asarray(g.home if center is None else center, float)
    p, half = np.asarray(point, float), np.asarray(size, float) / 2
    if np.any(np.abs(p - c) > half * (1 + 1e-12) + 1e-12):
        return f"outside_point {point} is not in the box {size} about {c.tolist()}"
    if not np.max(h(g, p)) > 0.0:
        return f"outside_point {point} is inside W (max h_i = {np.max(h(g, p)):.3g})"
    return None


def _nested(val, exp, rel: float, where: str) -> str | None:
    """None when ``val`` matches ``exp``: the same keys and lengths, equal strings and
    booleans, numbers within ``rel`` of max(|number|, 1); else where they differ."""
    if isinstance(exp, dict):
        if not isinstance(val, dict) or set(val) != set(exp):
            return f"{where or 'answer'}: keys {sorted(val) if isinstance(val, dict) else val} vs {sorted(exp)}"
        for k in exp:
            bad = _nested(val[k], exp[k], rel, f"{where}.{k}" if where else k)
            if bad:
                return bad
        return None
    if isinstance(exp, list):
        if not isinstance(val, list) or len(val) != len(exp):
            return f"{where}: {val} vs {exp}"
        for i, (a, b) in enumerate(zip(val, exp)):
            bad = _nested(a, b, rel, f"{where}[{i}]")
            if bad:
                return bad
        return None
    if isinstance(exp, (bool, str)) or exp is None:
        return None if val == exp else f"{where}: {val!r} vs {exp!r}"
    if not isinstance(val, (int, float)) or isinstance(val, bool):
        return f"{where}: {val!r} vs {exp!r}"
    return None if abs(val - exp) <= rel * max(abs(exp), 1.0) else f"{where}: {val!r} vs {exp!r}"


def agree(case: dict, got: dict) -> str | None:
    """None when the port's result ``got`` (``{"value": json}`` or ``{"error": message}``)
    agrees with deltalib's answer in ``case``; else a line saying how it does not.

    Agreement: refusals match refusals; ik and fk to 1e-9 of the largest component
    (angles, coordinates); stiffness to 1e-9 relative per index; error to 1e-6 relative
    to the overall error (dx, dy, dz and overall); level2 to 1e-6 relative per root,
    ``None`` roots in the same places, the same limiting axis, model and number of notes;
    workspace: ``corners_inside`` equal,
    ``box_inside`` equal unless deltalib's largest h_i is within :data:`NEAR_BOUNDARY`
    of zero, and ``outside_point`` given exactly when the box is not inside.
    """
    tol = tolerances()
    fn = case["fn"]
    if "error" in case:
        return None if "error" in got else f"deltalib refuses ({case['error']}) but the port answers {got.get('value')}"
    if "error" in got:
        return f"the port refuses ({got['error']}) but deltalib answers {case['expect']}"
    exp, val = case["expect"], got["value"]
    if fn == "klipperConfig":
        return _nested(val, exp, tol[fn], "")
    if fn in ("klipperFk", "klipperIk"):
        key = "point" if fn == "klipperFk" else "theta_deg"
        if set(val) != {key}:
            return f"keys {sorted(val)} differ from deltalib's {[key]}"
        scale = max(abs(v) for v in exp[key])
        err = max(_rel(a, b, scale) for a, b in zip(val[key], exp[key]))
        return None if err <= tol[fn] else f"{key} {val[key]} vs {exp[key]}: relative {err:.2e}"
    if fn == "klipperError":
        if set(val) != set(exp):
            return f"keys {sorted(val)} differ from deltalib's {sorted(exp)}"
        err = max(_rel(val[k], exp[k], exp["overall"]) for k in exp)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if set(val) != set(exp):
        return f"keys {sorted(val)} differ from deltalib's {sorted(exp)}"
    if fn in ("ik", "fk"):
        key = "theta_deg" if fn == "ik" else "point"
        scale = max(abs(v) for v in exp[key])
        err = max(_rel(a, b, scale) for a, b in zip(val[key], exp[key]))
        return None if err <= tol[fn] else f"{key} {val[key]} vs {exp[key]}: relative {err:.2e}"
    if fn == "stiffness":
        err = max(_rel(val[k], exp[k], exp[k]) for k in exp)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "error":
        err = max(_rel(val[k], exp[k], exp["overall"]) for k in exp)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "level2":
        if [r is None for r in val["roots_deg"]] != [r is None for r in exp["roots_deg"]]:
            return f"roots {val['roots_deg']} vs {exp['roots_deg']}"
        if (val["axis"], val["model"], len(val["notes"])) != (exp["axis"], exp["model"], len(exp["notes"])):
            return (f"axis, model, notes {val['axis']}, {val['model']}, {val['notes']} vs "
                    f"{exp['axis']}, {exp['model']}, {exp['notes']}")
        pairs = [(val["eps_d_deg"], exp["eps_d_deg"])] + [
            (a, b) for a, b in zip(val["roots_deg"], exp["roots_deg"]) if b is not None]
        err = max(_rel(a, b, b) for a, b in pairs)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "builtFk":
        scale = max(abs(v) for v in exp["point"])
        err = max(_rel(a, b, scale) for a, b in zip(val["point"], exp["point"]))
        return None if err <= tol[fn] else f"point {val['point']} vs {exp['point']}: relative {err:.2e}"
    if fn == "tolerance":
        if val["vertices"] != exp["vertices"]:
            return f"vertices {val['vertices']} vs {exp['vertices']}"
        errs = [_rel(val[e][k], exp[e][k], exp[e]["overall"]) for e in ("linear", "worst_case") for k in exp[e]]
        if set(val["linear"]) != set(exp["linear"]) or set(val["worst_case"]) != set(exp["worst_case"]):
            return f"estimate keys {sorted(val['linear'])}, {sorted(val['worst_case'])} differ from deltalib's"
        err = max(errs)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "workspace":
        if val["corners_inside"] != exp["corners_inside"]:
            return f"corners_inside {val['corners_inside']} vs {exp['corners_inside']}"
        if (val["outside_point"] is None) != bool(val["box_inside"]):
            return f"outside_point {val['outside_point']} with box_inside {val['box_inside']}"
        if val["box_inside"] != exp["box_inside"]:
            band = abs(case["meta"]["worst_h"]) / case["meta"]["scale"]
            if band > NEAR_BOUNDARY:
                return (f"box_inside {val['box_inside']} vs {exp['box_inside']} with max h_i / (a + b)^4 = "
                        f"{band:.2e}, outside the near-boundary band {NEAR_BOUNDARY:g}")
        if val["outside_point"] is not None:
            return _check_outside(case, val["outside_point"])
        return None
    return f"unknown function {fn!r}"
