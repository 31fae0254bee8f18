"""The machine around a drawing: its motors, masses, task and links, as a design sees them.

A design config (:mod:`deltalib.config`) may describe the machine a drawing becomes, in
SI whatever the geometry's length unit (``[workspace] unit`` names that unit)::

    [motor]                   # each motor with its gearbox (deltalib.dynamics.Motor)
    max_torque_Nm = 3.8       # at the motor shaft
    max_speed_rpm = 5000
    inertia_kgm2 = 0.6e-4     # rotor and gearbox, on the motor shaft
    gear = 10                 # motor turns per arm turn
    stiffness_Nm_per_rad = 2e4  # the actuator's torsional stiffness at the arm (f_min)

    [masses]                  # deltalib.dynamics.Masses; lengths of a design vary, so
    platform_kg = 0.4         # the arms and rods may be given per metre instead:
    payload_kg = 0.5
    arm_kg_per_m = 0.94       # or arm_kg = ... (one arm, whatever its length)
    rod_kg_per_m = 0.093      # or rod_kg = ... (one rod; two a leg)

    [task]                    # what the robot must do at every point of W_P
    speed_m_s = 3.0           # the platform at any speed up to this, any direction,
    acceleration_m_s2 = 15.0  # while accelerating at up to this, any direction
    payload_kg = 0.3          # optional: replaces [masses] payload_kg for the task
    cycle_at = "center"       # the cycle_time objective: "center" or "worst"

    [links]                   # optional: elastic links (deltalib.links), for f_min
    arm = "tube:0.04,0.034,68.9e9,26e9"   # tube:OD,ID,E,G or rect:W,H,E,G (m, Pa)
    rod = "tube:0.012,0.010,68.9e9"       # one rod (E only); omitted: rigid rods
    rod_spacing_m = 0.1       # omitted: a quarter of the arm

With ``[motor]`` and ``[task]`` a design returns only the Pareto members whose motors can
serve the task at every grid point of W_P (:func:`box_served`, the exact demand of
:meth:`deltalib.dynamics.Dynamics.demand`), and Level 1 holds the same test over the
coarse grid as a constraint.  The Level 1 objectives ``cycle_time`` and ``f_min``
(:mod:`deltalib.objectives`) evaluate the machine of each design (:func:`cycle_time`,
:func:`f_min`), coarsely, since Level 1 evaluates thousands of designs: the cycle on
:data:`CYCLE_SAMPLES` instants with the closed-form shortest time, the frequency on a
sub-grid of at most :data:`F_MIN_GRID` points of W_P.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from .dynamics import LENGTH_UNITS, Dynamics, Masses, Motor, Task
from .errors import DeltaError, InputError
from .links import Links, lowest_frequency, parse_section
from .motion import LAWS, Cycle, CycleProfile, cycle_scale, placements
from .workspace import box_axes, grid_slabs

__all__ = ["Machine", "MACHINE_SECTIONS", "machine_from_tables", "box_served", "BoxServed",
           "demand_margin", "reject_unserved", "SERVED_GRID", "cycle_time", "f_min", "CYCLE_SAMPLES", "F_MIN_GRID", "CYCLE_AT"]

#: The config sections and their keys.
MACHINE_SECTIONS = {
    "motor": ("max_torque_Nm", "max_speed_rpm", "inertia_kgm2", "gear", "stiffness_Nm_per_rad"),
    "masses": ("platform_kg", "payload_kg", "arm_kg", "rod_kg", "arm_kg_per_m", "rod_kg_per_m",
               "rod_split", "arm_com", "arm_inertia_kgm2", "elbow_kg", "rods_per_leg"),
    "task": ("speed_m_s", "acceleration_m_s2", "payload_kg", "cycle_at", "law"),
    "links": ("arm", "rod", "rod_spacing_m"),
}
#: Instants of the cycle per evaluation of the ``cycle_time`` objective.
CYCLE_SAMPLES = 64
#: Most grid points per axis of the sub-grid of W_P for the ``f_min`` objective.
F_MIN_GRID = (5, 5, 4)
#: The coarse grid of W_P on which Level 1 holds the motors' demand as a constraint
#: (:func:`deltalib.level1.served_margin`; corners and faces included); the design
#: checks its Pareto members over the full grid (:func:`reject_unserved`).
SERVED_GRID = (5, 5, 4)
#: Where the ``cycle_time`` objective places the cycle.
CYCLE_AT = ("center", "worst")


def _num(key, v, *, positive=False, allow_zero=True):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"config key {key} = {v!r} must be a number")
    v = float(v)
    if not math.isfinite(v):
        raise InputError(f"config key {key} = {v!r} must be finite")
    if positive and v <= 0.0:
        raise InputError(f"config key {key} = {v!r} must be positive")
    if not allow_zero and v == 0.0:
        raise InputError(f"config key {key} = {v!r} must not be zero")
    if v < 0.0:
        raise InputError(f"config key {key} = {v!r} must not be negative")
    return v


@dataclass(frozen=True)
class Machine:
    """The machine of a design (module notes); every part optional but ``unit`` when any
    part is given.  Build it from config tables with :func:`machine_from_tables`.

    ``motor``: a :class:`~deltalib.dynamics.Motor` or None; ``stiffness_Nm_per_rad``: the
    actuators' stiffness k at the arm, N m/rad, or None; ``masses``: a dict of
    :class:`~deltalib.dynamics.Masses` keywords, possibly with ``arm_kg_per_m`` and
    ``rod_kg_per_m``, or None; ``task``: a :class:`~deltalib.dynamics.Task` or None;
    ``cycle_at``: "center" or "worst"; ``law``: the cycle's motion law; ``links``: a
    :class:`~deltalib.links.Links` or None; ``unit``: the geometry's length unit."""

    unit: str | None = None
    motor: Motor | None = None
    stiffness_Nm_per_rad: float | None = None
    masses: tuple | None = None        # sorted (key, value) pairs, hashable
    task: Task | None = None
    cycle_at: str = "center"
    law: str = "4567"
    links: Links | None = None

    @property
    def given(self) -> bool:
        return any(getattr(self, f.name) is not None for f in fields(self)
                   if f.name not in ("unit", "cycle_at", "law"))

    @property
    def serves(self) -> bool:
        """Whether the motors must serve a task: ``[motor]`` with a limit and ``[task]``."""
        return self.task is not None and self.motor is not None and self.motor.limited

    def masses_for(self, geometry) -> Masses:
        """The masses of ``geometry``'s machine (per-metre masses times its a and b)."""
        if self.masses is None:
            raise InputError("the machine needs its [masses] (platform_kg, ...)")
        kw = dict(self.masses)
        m = LENGTH_UNITS[self.unit]
        if "arm_kg_per_m" in kw:
            kw["arm_kg"] = kw.pop("arm_kg_per_m") * geometry.a * m
        if "rod_kg_per_m" in kw:
            kw["rod_kg"] = kw.pop("rod_kg_per_m") * geometry.b * m
        return Masses(**kw)

    def dynamics(self, geometry) -> Dynamics:
        """The :class:`~deltalib.dynamics.Dynamics` of ``geometry`` with this machine."""
        return Dynamics(geometry, self.masses_for(geometry), self.motor, unit=self.unit)

    def as_dict(self) -> dict:
        """The machine in the config's layout (sections and keys; empty sections left out)."""
        out: dict = {}
        if self.motor is not None or self.stiffness_Nm_per_rad is not None:
            mo = self.motor or Motor()
            sec = {k: getattr(mo, k) for k in ("max_torque_Nm", "max_speed_rpm", "inertia_kgm2", "gear")
                   if getattr(mo, k) is not None}
            if self.stiffness_Nm_per_rad is not None:
                sec["stiffness_Nm_per_rad"] = self.stiffness_Nm_per_rad
            out["motor"] = sec
        if self.masses is not None:
            out["masses"] = dict(self.masses)
        if self.task is not None:
            t = self.task
            out["task"] = {"speed_m_s": t.speed_m_s, "acceleration_m_s2": t.acceleration_m_s2,
                           **({} if t.payload_kg is None else {"payload_kg": t.payload_kg}),
                           "cycle_at": self.cycle_at, "law": self.law}
        if self.links is not None:
            ln = self.links
            out["links"] = {"arm": _section_text(ln.arm),
                            **({} if ln.rod is None else {"rod": _section_text(ln.rod)}),
                            **({} if ln.rod_spacing_m is None else {"rod_spacing_m": ln.rod_spacing_m})}
        return out


def _section_text(s) -> str:
    vals = list(s.dims) + [s.E] + ([] if s.G is None else [s.G])
    return f"{s.kind}:" + ",".join(repr(float(v)) for v in vals)


def machine_from_tables(tables: dict, unit: str | None) -> Machine:
    """A :class:`Machine` from the config's ``[motor]``, ``[masses]``, ``[task]`` and
    ``[links]`` tables (dicts; missing ones None) and ``[workspace] unit``.  Bad keys
    and values raise :class:`~deltalib.errors.InputError` naming ``section.key``."""
    for section, table in tables.items():
        if table is None:
            continue
        if not isinstance(table, dict):
            raise InputError(f"config section [{section}] must be a table, got {table!r:.60}")
        for key in table:
            if key not in MACHINE_SECTIONS[section]:
                raise InputError(f"unknown config key {section}.{key} "
                                 f"(allowed in [{section}]: {', '.join(MACHINE_SECTIONS[section])})")
    given = [s for s, t in tables.items() if t is not None]
    if given and unit is None:
        raise InputError(f"config section [{given[0]}] needs the geometry's length unit: "
                         f"workspace.unit = \"mm\", \"cm\" or \"m\" (the machine is in SI units)")
    if unit is not None and unit not in LENGTH_UNITS:
        raise InputError(f"config key workspace.unit = {unit!r}: choose one of {', '.join(LENGTH_UNITS)}")
    motor = stiffness = masses = task = links = None
    cycle_at, law = "center", "4567"
    t = tables.get("motor")
    if t is not None:
        kw = {k: _num(f"motor.{k}", v) for k, v in t.items() if k != "stiffness_Nm_per_rad"}
        try:
            motor = Motor(**kw)
        except InputError as exc:
            raise InputError(f"config [motor]: {exc}") from None
        if "stiffness_Nm_per_rad" in t:
            stiffness = _num("motor.stiffness_Nm_per_rad", t["stiffness_Nm_per_rad"], positive=True)
    t = tables.get("masses")
    if t is not None:
        for a, b in (("arm_kg", "arm_kg_per_m"), ("rod_kg", "rod_kg_per_m")):
            if a in t and b in t:
                raise InputError(f"config [masses]: give {a} or {b}, not both")
        if "platform_kg" not in t:
            raise InputError("config [masses] needs platform_kg")
        kw = {}
        for k, v in t.items():
            if k == "rods_per_leg":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise InputError(f"config key masses.rods_per_leg = {v!r} must be an integer")
                kw[k] = v
            else:
                kw[k] = _num(f"masses.{k}", v)
        probe = {k: v for k, v in kw.items() if not k.endswith("_per_m")}
        try:
            Masses(**probe)
        except InputError as exc:
            raise InputError(f"config [masses]: {exc}") from None
        masses = tuple(sorted(kw.items()))
    t = tables.get("task")
    if t is not None:
        for k in ("speed_m_s", "acceleration_m_s2"):
            if k not in t:
                raise InputError(f"config [task] needs {k}")
        cycle_at = t.get("cycle_at", "center")
        if cycle_at not in CYCLE_AT:
            raise InputError(f"config key task.cycle_at = {cycle_at!r}: choose one of {', '.join(CYCLE_AT)}")
        law = t.get("law", "4567")
        if law not in LAWS:
            raise InputError(f"config key task.law = {law!r}: choose one of {', '.join(LAWS)}")
        try:
            task = Task(_num("task.speed_m_s", t["speed_m_s"]), _num("task.acceleration_m_s2", t["acceleration_m_s2"]),
                        None if "payload_kg" not in t else _num("task.payload_kg", t["payload_kg"]))
        except InputError as exc:
            raise InputError(f"config [task]: {exc}") from None
    t = tables.get("links")
    if t is not None:
        if "arm" not in t:
            raise InputError("config [links] needs arm = \"tube:OD,ID,E,G\" (or rect:W,H,E,G; m and Pa)")
        for k in ("arm", "rod"):
            if k in t and not isinstance(t[k], str):
                raise InputError(f"config key links.{k} = {t[k]!r} must be text like \"tube:OD,ID,E,G\"")
        arm = parse_section(t["arm"], what="config key links.arm")
        rod = None if "rod" not in t else parse_section(t["rod"], what="config key links.rod", need_g=False)
        spacing = None if "rod_spacing_m" not in t else _num("links.rod_spacing_m", t["rod_spacing_m"], positive=True)
        links = Links(arm, rod, spacing)
    if task is not None and (motor is None or not motor.limited):
        raise InputError("config [task] needs a [motor] with max_torque_Nm or max_speed_rpm to serve it")
    if task is not None and masses is None:
        raise InputError("config [task] needs the [masses] the motors move")
    return Machine(unit, motor, stiffness, masses, task, cycle_at, law, links)


# ---------------------------------------------------------------------- serving a task
class BoxServed(NamedTuple):
    """Whether the motors serve the task over a grid of W_P (:func:`box_served`):
    ``served``; ``worst`` the largest demand over its limit (torque or speed, any motor;
    <= 1 when served); ``first_bad`` the first grid point not served, or None; ``reason``
    ("torque of motor i" / "speed of motor i", or "")."""

    served: bool
    worst: float
    first_bad: np.ndarray | None
    reason: str


def _ratios(machine: Machine, dyn: Dynamics, pts):
    d = dyn.demand(pts, machine.task)
    parts = []
    if dyn.motor.max_torque_Nm is not None:
        parts.append(("torque", d.torque_Nm / dyn.motor.max_torque_Nm))
    if dyn.motor.max_speed_rpm is not None:
        parts.append(("speed", d.speed_rpm / dyn.motor.max_speed_rpm))
    return parts


def box_served(geometry, machine: Machine, size, center=None, *, n=(11, 11, 9)) -> BoxServed:
    """Do the motors serve the task at every point of an ``n`` grid of the box ``size``
    about ``center`` (default home)?  The exact demand of each point
    (:meth:`deltalib.dynamics.Dynamics.demand`) against the motor's limits, over the grid
    in slabs (:func:`deltalib.workspace.grid_slabs`)."""
    if not machine.serves:
        raise InputError("box_served needs a machine with a [motor] limit and a [task]")
    dyn = machine.dynamics(geometry)
    center = geometry.home if center is None else center
    worst, bad, reason = -math.inf, None, ""
    for _, pts in grid_slabs(box_axes(size, center, n)):
        for what, r in _ratios(machine, dyn, pts):
            m = r.max(axis=-1)
            worst = max(worst, float(m.max()))
            if bad is None and np.any(m > 1.0):
                i = int(np.argmax(m > 1.0))
                bad, reason = pts[i].copy(), f"{what} of motor {int(np.argmax(r[i])) + 1}"
    return BoxServed(bad is None, worst, bad, reason)


def reject_unserved(members, machine: Machine, size, center=None, *, n):
    """Split a Pareto set into the members whose motors serve the task at every point of
    the ``n`` grid of the box ``size`` about ``center`` (default each member's home) and
    the others: ``(kept, rejected)``, as :func:`deltalib.usable.reject_unusable` does.

    ``kept``: the served members in their order, and the members whose own steps failed
    (they carry their ``error``).  ``rejected``: one JSON-ready dict per other member:
    ``a``, ``b``, ``R``, ``r``, ``objectives``, ``min_type1``, ``min_type2``, ``reason``
    ("motors: torque of motor i" or "motors: speed of motor i", or "motors: outside W"),
    ``point`` (the first grid point not served), ``worst`` (the largest demand over its
    limit) and ``detail`` (one line).  A machine that does not serve a task
    (:attr:`Machine.serves`) keeps every member and evaluates nothing."""
    if not machine.serves:
        return tuple(members), ()
    kept, rejected = [], []
    for m in members:
        if getattr(m, "error", None) is not None:
            kept.append(m)
            continue
        try:
            res = box_served(m.geometry, machine, size, center, n=n)
        except InputError:
            raise
        except DeltaError as exc:  # a grid point unreachable or singular
            res = BoxServed(False, math.inf, None, f"outside W ({exc})")
        if res.served:
            kept.append(m)
            continue
        pt = None if res.first_bad is None else [float(v) for v in res.first_bad]
        worst = float(res.worst)
        detail = (f"the {res.reason} exceeds its limit at the grid point {pt} (largest demand "
                  f"{worst:.4g} times the limit)" if pt is not None else f"the motors: {res.reason}")
        rejected.append({**m.geometry.as_dict(), "objectives": {k: float(v) for k, v in m.objectives.items()},
                         "min_type1": _finite_or_none(getattr(m, "min_type1", None)),
                         "min_type2": _finite_or_none(getattr(m, "min_type2", None)),
                         "reason": f"motors: {res.reason}", "point": pt,
                         "worst": worst if math.isfinite(worst) else None, "detail": detail})
    return tuple(kept), tuple(rejected)


def _finite_or_none(v):
    return None if v is None or not math.isfinite(float(v)) else float(v)


def demand_margin(geometry, machine: Machine, points) -> float:
    """The largest demand over its limit at ``points`` minus 1 (<= 0: served), for Level
    1's constraint; +1 when a point is unreachable or singular."""
    try:
        parts = _ratios(machine, machine.dynamics(geometry), points)
    except InputError:
        raise
    except DeltaError:  # a point unreachable or singular: not served
        return 1.0
    return max(float(r.max()) for _, r in parts) - 1.0


# ---------------------------------------------------------------------- the objectives
def _box_of(points):
    """(size, center) of a grid of W_P given as axes (GridPoints) or points (..., 3)."""
    if hasattr(points, "xs"):
        axes = [np.asarray(v, float) for v in (points.xs, points.ys, points.zs)]
        lo = np.array([v.min() for v in axes])
        hi = np.array([v.max() for v in axes])
    else:
        P = np.asarray(points, float).reshape(-1, 3)
        lo, hi = P.min(0), P.max(0)
    return hi - lo, 0.5 * (lo + hi)


def cycle_time(geometry, points, machine: Machine) -> float:
    """The shortest pick-and-place cycle time (s) of ``geometry`` with this machine, the
    cycle scaled to fit W_P (the grid ``points``) and placed at its centre
    (``cycle_at="center"``) or the slowest of the centre and the eight corners of the
    region where the whole cycle fits (``"worst"``); :data:`CYCLE_SAMPLES` instants, the
    closed form of :meth:`deltalib.motion.CycleProfile.min_cycle_times`."""
    if machine.motor is None or not machine.motor.limited or machine.masses is None:
        raise InputError("the cycle_time objective needs a [motor] with a limit and the [masses]")
    size, center = _box_of(points)
    m = LENGTH_UNITS[machine.unit]
    scale = 1.0
    if np.all(size > 0):
        scale = cycle_scale(size, m)
    if machine.cycle_at == "center" or not np.all(size > 0):
        centres = [center]
    else:
        corners = placements(size, center, m, scale=scale, grid=(2, 2, 2))
        centres = [center, *corners]
    dyn = machine.dynamics(geometry)
    prof = CycleProfile(dyn, [Cycle(c, m, scale=scale, law=machine.law) for c in centres],
                        samples=CYCLE_SAMPLES)
    return float(np.max(prof.min_cycle_times(machine.motor, method="closed")[0]))


def f_min(geometry, points, machine: Machine) -> float:
    """The lowest natural frequency (Hz) over a sub-grid of W_P (at most
    :data:`F_MIN_GRID` points per axis, ends included) of ``geometry`` with this machine:
    the actuators' stiffness ``stiffness_Nm_per_rad`` in series with the ``[links]`` when
    given, the moving mass of the ``[masses]`` (:func:`deltalib.links.lowest_frequency`)."""
    if machine.stiffness_Nm_per_rad is None or machine.masses is None:
        raise InputError("the f_min objective needs [motor] stiffness_Nm_per_rad and the [masses]")
    if hasattr(points, "xs"):
        axes = []
        for v, k in zip((points.xs, points.ys, points.zs), F_MIN_GRID):
            v = np.asarray(v, float)
            idx = np.unique(np.round(np.linspace(0, len(v) - 1, min(k, len(v)))).astype(int))
            axes.append(v[idx])
        P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    else:
        P = np.asarray(points, float).reshape(-1, 3)
    f = lowest_frequency(geometry, P, machine.masses_for(geometry), k=machine.stiffness_Nm_per_rad,
                         unit=machine.unit, links=machine.links)
    return float(np.min(f))

