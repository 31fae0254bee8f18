"""Settings of the bi-level cascaded design (thesis chapters 5-6) and their TOML form.

:class:`DesignConfig` holds everything the cascade needs; its defaults are the thesis's
case study (chapter 6, in cm).  A TOML file (read with :mod:`tomllib`) may override any
of it.  Every key is optional; unknown sections or keys, wrong types and impossible
values are rejected with an error naming the key and the value.

Schema (all lengths in the geometry's unit, angles in degrees)::

    [targets]            # accuracy targets, Table 6-1
    dx = 0.175           # largest allowed |x error| over W_P
    dy = 0.175
    dz = 0.200

    [workspace]          # prescribed workspace W_P, Table 6-2
    box = [40, 40, 30]   # edge lengths LX, LY, LZ
    center = [0, 0, 60]  # optional; default: the home position (all theta_1i = 0)
                         # of each candidate design, as in section 6 (Fig. 6-1)
    grid = [80, 80, 40]  # grid points along x, y, z (256,000 as in section 6.1)
    constraint = "corners"  # the default: the thesis's test, the eight corners strictly
                            # inside W (eq. 2.41); "box": the whole box (workspace.box_check).
                            # Either way the cascade selects only a member whose whole
                            # box is inside W (deltalib.design).
    min_type1 = 0.0      # usable workspace (deltalib.usable), checked over W_P: smallest
    min_type2 = 0.0      # type I / type II measure (kinematics.singularity_measures, in
                         # [0, 1]); 0 and 0 with no joint limits is the thesis's problem
    theta1_range_deg = [-60, 90]  # optional: travel of every actuated angle theta_1i
    passive_cone_deg = 40  # optional: half-angle of the ball joints' cone, the largest
                         # angle between a distal link and its joint's axis (the link's
                         # direction at home; see deltalib.usable.passive_angles)

    [bounds]             # side constraints of section 6.1, [lower, upper]
    a = [5, 45]
    b = [55, 95]
    R = [10, 20]
    r = [5, 10]

    [ga]                 # NSGA-II settings, Table 6-3
    population = 20
    generations = 400
    crossover = 0.8      # probability that a mating pair is recombined (SBX)
    mutation = 0.08      # probability that each variable is mutated (polynomial mutation)
    seed = 1             # random seed: the same seed gives the same Pareto set

    [level1]             # what Level 1 optimises (section 5.1)
    objectives = ["kappa_W", "eta_W"]  # names in deltalib.objectives.OBJECTIVES (the
                         # thesis's pair; "gci" is the global conditioning index)

    [level2]             # Brent's method, section 6.2
    eps_deg = [0.001, 0.5]  # search interval of the actuator error eps
    model = "geometric"  # error model, deltalib.objectives.ERROR_MODELS: "geometric"
                         # (Algorithm 1, the thesis's) or "first_order"

    [motor], [masses], [task], [links]  # optional: the machine the drawing becomes, in SI
                         # (deltalib.machine): with [motor] and [task] a design returns only
                         # members whose motors serve the task at every grid point of W_P;
                         # the objectives "cycle_time" and "f_min" evaluate it.  They need
                         # the geometry's unit: [workspace] unit = "cm" (or "mm", "m")

    [limits]             # resources of the run
    max_memory_gb = 8    # optional: work estimated above this is refused before it
                         # starts (deltalib.budget; default: half the memory available)

``examples/case_study.toml`` is this schema filled with the thesis's values;
``examples/buildable.toml`` adds the singularity margins of chapter 6.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from . import casestudy
from .accuracy import EPS_MIN_RAD
from .errors import DeltaError, InputError
from .geometry import LENGTH_RANGE, LENGTH_RATIO
from .machine import MACHINE_SECTIONS, Machine, machine_from_tables
from .objectives import DEFAULT_ERROR_MODEL, DEFAULT_OBJECTIVES, ERROR_MODELS, OBJECTIVES
from .usable import Limits, check_limits

__all__ = ["ConfigError", "DesignConfig", "load_config", "config_from_dict", "read_toml", "THESIS_BOUNDS"]

#: Side constraints of section 6.1 (the text; the Appendix GA script uses others).
THESIS_BOUNDS = casestudy.SIDE_CONSTRAINTS

_SCHEMA = {
    "targets": ("dx", "dy", "dz"),
    "workspace": ("box", "center", "grid", "constraint", "min_type1", "min_type2",
                  "theta1_range_deg", "passive_cone_deg", "unit"),
    "bounds": ("a", "b", "R", "r"),
    "ga": ("population", "generations", "crossover", "mutation", "seed"),
    "level1": ("objectives",),
    "level2": ("eps_deg", "model"),
    "limits": ("max_memory_gb",),
    **MACHINE_SECTIONS,
}
_CONSTRAINTS = ("corners", "box")


class ConfigError(DeltaError):
    """A design configuration is invalid: the message names the key and the value."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(key: str, v, *, positive: bool = False) -> float:
    if not _is_number(v):
        raise ConfigError(f"config key {key} = {v!r} must be a number")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"config key {key} = {v!r} must be finite")
    if positive and v <= 0.0:
        raise ConfigError(f"config key {key} = {v!r} must be positive")
    return v


def _integer(key: str, v, *, minimum: int) -> int:
    if not isinstance(v, int) or isinstance(v, bool):
        raise ConfigError(f"config key {key} = {v!r} must be an integer")
    if v < minimum:
        raise ConfigError(f"config key {key} = {v!r} must be at least {minimum}")
    return int(v)


def _triple(key: str, v, *, positive: bool) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise ConfigError(f"config key {key} = {v!r} must be a list of three numbers")
    return tuple(_number(f"{key}[{i}]", x, positive=positive) for i, x in enumerate(v))


def _interval(key: str, v, *, positive: bool = True) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ConfigError(f"config key {key} = {v!r} must be a list [lower, upper]")
    lo, hi = (_number(f"{key}[{i}]", x, positive=positive) for i, x in enumerate(v))
    if not lo < hi:
        raise ConfigError(f"config key {key} = {list(v)!r}: the lower bound must be below the upper")
    return lo, hi


def _objectives(v) -> tuple[str, ...]:
    key = "level1.objectives"
    if not isinstance(v, (list, tuple)) or not all(isinstance(n, str) for n in v):
        raise ConfigError(f"config key {key} = {v!r} must be a list of objective names "
                          f"(known: {', '.join(OBJECTIVES)})")
    if not v:
        raise ConfigError(f"config key {key} = {list(v)!r} is empty: name at least one objective "
                          f"(known: {', '.join(OBJECTIVES)})")
    unknown = [n for n in v if n not in OBJECTIVES]
    if unknown:
        raise ConfigError(f"config key {key} = {list(v)!r}: unknown objective {unknown[0]!r} "
                          f"(known: {', '.join(OBJECTIVES)})")
    twice = [n for i, n in enumerate(v) if n in v[:i]]
    if twice:
        raise ConfigError(f"config key {key} = {list(v)!r} names {twice[0]!r} twice")
    return tuple(v)


@dataclass(frozen=True)
class DesignConfig:
    """Settings of the cascade; the defaults are the thesis's case study (chapter 6, cm).

    ``targets``: (dx, dy, dz) of Table 6-1.  ``box``: edge lengths of W_P (Table 6-2).
    ``center``: centre of W_P, or None for the home position of each design.
    ``grid``: grid points of W_P per axis.  ``constraint``: Level 1's workspace
    constraint, "corners" (the default, the thesis's test: the eight corners of W_P
    strictly inside W, eq. 2.41) or "box" (the whole box, :func:`deltalib.workspace.box_check`).
    ``min_type1``, ``min_type2``, ``theta1_range_deg``, ``passive_cone_deg``: margins and
    joint limits of the usable workspace (:class:`deltalib.usable.Limits`), constraints of
    Level 1 over W_P (default: none, the thesis's problem).
    ``bounds``: side constraints as a dict name -> (lower, upper) for a, b, R, r.
    ``population``, ``generations``, ``crossover``, ``mutation``, ``seed``: NSGA-II (Table 6-3).
    ``objectives``: names of the Level 1 objectives (:data:`deltalib.objectives.OBJECTIVES`),
    default the thesis's ("kappa_W", "eta_W").
    ``eps_deg``: Level 2 search interval, degrees.  ``error_model``: the Level 2 error
    model (:data:`deltalib.objectives.ERROR_MODELS`), default "geometric" (Algorithm 1).
    Invalid values raise :class:`ConfigError` naming the key.
    """

    targets: tuple = casestudy.TARGETS
    box: tuple = casestudy.BOX
    center: tuple | None = None
    grid: tuple = casestudy.GRID
    constraint: str = "corners"
    min_type1: float = 0.0
    min_type2: float = 0.0
    theta1_range_deg: tuple | None = None
    passive_cone_deg: float | None = None
    bounds: dict = field(default_factory=lambda: dict(THESIS_BOUNDS))
    population: int = casestudy.GA["population"]
    generations: int = casestudy.GA["generations"]
    crossover: float = casestudy.GA["crossover"]
    mutation: float = casestudy.GA["mutation"]
    seed: int = 1
    eps_deg: tuple = casestudy.EPS_INTERVAL_DEG
    objectives: tuple = DEFAULT_OBJECTIVES
    error_model: str = DEFAULT_ERROR_MODEL
    max_memory_gb: float | None = None  # [limits]: memory limit (deltalib.budget), None: default
    unit: str | None = None  # [workspace] unit: the geometry's length unit, for the machine
    machine: Machine = field(default_factory=Machine)  # [motor], [masses], [task], [links]

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if not isinstance(self.targets, (list, tuple)) or len(self.targets) != 3:
            raise ConfigError(f"config key targets = {self.targets!r} must be three numbers dx, dy, dz")
        set_("targets", tuple(_number(f"targets.{k}", v, positive=True)
                              for k, v in zip(("dx", "dy", "dz"), self.targets)))
        set_("box", _triple("workspace.box", self.box, positive=True))
        if self.center is not None:
            set_("center", _triple("workspace.center", self.center, positive=False))
        if not isinstance(self.grid, (list, tuple)) or len(self.grid) != 3:
            raise ConfigError(f"config key workspace.grid = {self.grid!r} must be three integers")
        set_("grid", tuple(_integer(f"workspace.grid[{i}]", n, minimum=2) for i, n in enumerate(self.grid)))
        if self.constraint not in _CONSTRAINTS:
            raise ConfigError(f"config key workspace.constraint = {self.constraint!r}: "
                              f"choose one of {', '.join(map(repr, _CONSTRAINTS))}")
        try:
            lim = check_limits(self.min_type1, self.min_type2, self.theta1_range_deg,
                               self.passive_cone_deg, prefix="config key workspace.")
        except InputError as exc:
            raise ConfigError(str(exc)) from None
        set_("min_type1", lim.min_type1)
        set_("min_type2", lim.min_type2)
        set_("theta1_range_deg", lim.theta1_range_deg)
        set_("passive_cone_deg", lim.passive_cone_deg)
        if not isinstance(self.bounds, dict):
            raise ConfigError(f"config key bounds = {self.bounds!r} must be a table of a, b, R, r")
        unknown = sorted(set(self.bounds) - set(_SCHEMA["bounds"]))
        if unknown:
            raise ConfigError(f"unknown config key bounds.{unknown[0]} (allowed: a, b, R, r)")
        merged = dict(THESIS_BOUNDS)
        merged.update(self.bounds)
        set_("bounds", {k: _interval(f"bounds.{k}", merged[k]) for k in _SCHEMA["bounds"]})
        lo_len, hi_len = LENGTH_RANGE
        for k, (lo, hi) in self.bounds.items():
            if lo < lo_len or hi > hi_len:
                raise ConfigError(f"config key bounds.{k} = {[lo, hi]!r} leaves the accepted range "
                                  f"[{lo_len:g}, {hi_len:g}] of a length")
        longest = max(hi for _, hi in self.bounds.values())
        for k, (lo, hi) in self.bounds.items():
            if lo < LENGTH_RATIO * longest:
                raise ConfigError(f"config key bounds.{k} = {[lo, hi]!r}: the lower bound must be at least "
                                  f"{LENGTH_RATIO:g} times the largest upper bound ({longest:g}), the "
                                  "shortest length a geometry may have against its longest")
        set_("population", _integer("ga.population", self.population, minimum=4))
        set_("generations", _integer("ga.generations", self.generations, minimum=1))
        for key, name in (("ga.crossover", "crossover"), ("ga.mutation", "mutation")):
            p = _number(key, getattr(self, name))
            if not 0.0 <= p <= 1.0:
                raise ConfigError(f"config key {key} = {p!r} must be a probability in [0, 1]")
            set_(name, p)
        set_("seed", _integer("ga.seed", self.seed, minimum=0))
        lo, hi = _interval("level2.eps_deg", self.eps_deg)
        if hi >= 90.0:
            raise ConfigError(f"config key level2.eps_deg = {[lo, hi]!r}: eps must stay below 90 degrees")
        if math.radians(lo) < EPS_MIN_RAD:
            raise ConfigError(f"config key level2.eps_deg = {[lo, hi]!r}: the lower end must be at least "
                              f"{math.degrees(EPS_MIN_RAD):.3g} degrees ({EPS_MIN_RAD:g} rad), below which "
                              "the geometric error model keeps fewer than 7 digits")
        set_("eps_deg", (lo, hi))
        set_("objectives", _objectives(self.objectives))
        if not isinstance(self.error_model, str) or self.error_model not in ERROR_MODELS:
            raise ConfigError(f"config key level2.model = {self.error_model!r}: unknown error model "
                              f"(known: {', '.join(ERROR_MODELS)})")
        # [limits] max_memory_gb: the memory limit of the run (deltalib.budget), gigabytes
        if self.max_memory_gb is not None:
            set_("max_memory_gb", _number("limits.max_memory_gb", self.max_memory_gb, positive=True))
        # the machine (deltalib.machine) and the unit it converts the lengths with
        if not isinstance(self.machine, Machine):
            raise ConfigError(f"config machine = {self.machine!r:.60} must be a deltalib.machine.Machine")
        if self.unit is not None and self.unit not in ("mm", "cm", "m"):
            raise ConfigError(f"config key workspace.unit = {self.unit!r}: choose one of mm, cm, m")
        if self.machine.given and self.machine.unit != self.unit:
            if self.machine.unit is not None and self.unit is not None:
                raise ConfigError(f"config key workspace.unit = {self.unit!r} differs from the machine's "
                                  f"unit {self.machine.unit!r}")
            set_("machine", replace(self.machine, unit=self.unit or self.machine.unit))
            if self.unit is None:
                set_("unit", self.machine.unit)
        for name in self.objectives:
            missing = _machine_missing(name, self.machine)
            if missing:
                raise ConfigError(f"config key level1.objectives names {name!r}, which needs {missing}")

    @property
    def limits(self):
        """The margins and joint limits as a :class:`deltalib.usable.Limits`."""
        return Limits(self.min_type1, self.min_type2, self.theta1_range_deg, self.passive_cone_deg)

    def replace(self, **changes) -> "DesignConfig":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings in the TOML schema's layout (sections and keys)."""
        workspace = self._workspace_dict()
        if self.unit is not None:
            workspace["unit"] = self.unit
        return {
            "targets": dict(zip(("dx", "dy", "dz"), self.targets)),
            "workspace": workspace,
            "bounds": {k: list(v) for k, v in self.bounds.items()},
            "ga": {"population": self.population, "generations": self.generations,
                   "crossover": self.crossover, "mutation": self.mutation, "seed": self.seed},
            "level1": {"objectives": list(self.objectives)},
            "level2": {"eps_deg": list(self.eps_deg), "model": self.error_model},
            **({} if self.max_memory_gb is None else {"limits": {"max_memory_gb": self.max_memory_gb}}),
            **self.machine.as_dict(),
        }

    def _workspace_dict(self) -> dict:
        return {"box": list(self.box), "center": None if self.center is None else list(self.center),
                "grid": list(self.grid), "constraint": self.constraint,
                "min_type1": self.min_type1, "min_type2": self.min_type2,
                "theta1_range_deg": None if self.theta1_range_deg is None else list(self.theta1_range_deg),
                "passive_cone_deg": self.passive_cone_deg}


def _machine_missing(objective: str, machine: Machine) -> str:
    """What the objective ``objective`` needs of the machine and the config lacks ("" when
    nothing is missing or the objective needs no machine)."""
    if objective == "cycle_time":
        if machine.motor is None or not machine.motor.limited or machine.masses is None:
            return "[motor] with max_torque_Nm or max_speed_rpm, [masses] and workspace.unit"
    if objective == "f_min":
        if machine.stiffness_Nm_per_rad is None or machine.masses is None:
            return "[motor] stiffness_Nm_per_rad, [masses] and workspace.unit"
    return ""


_FIELD_OF = {
    ("targets", "dx"): None, ("targets", "dy"): None, ("targets", "dz"): None,
    ("workspace", "box"): "box", ("workspace", "center"): "center", ("workspace", "grid"): "grid",
    ("workspace", "constraint"): "constraint",
    ("workspace", "min_type1"): "min_type1", ("workspace", "min_type2"): "min_type2",
    ("workspace", "theta1_range_deg"): "theta1_range_deg", ("workspace", "passive_cone_deg"): "passive_cone_deg",
    ("ga", "population"): "population", ("ga", "generations"): "generations",
    ("ga", "crossover"): "crossover", ("ga", "mutation"): "mutation", ("ga", "seed"): "seed",
    ("level1", "objectives"): "objectives",
    ("level2", "eps_deg"): "eps_deg", ("level2", "model"): "error_model",
    ("limits", "max_memory_gb"): "max_memory_gb",
    ("workspace", "unit"): "unit",
}


def config_from_dict(data: dict, base: DesignConfig | None = None) -> DesignConfig:
    """Build a :class:`DesignConfig` from a TOML-shaped dict (see the module schema),
    starting from ``base`` (default: the thesis's case study)."""
    base = DesignConfig() if base is None else base
    if not isinstance(data, dict):
        raise ConfigError(f"a design configuration must be a table of sections, got {data!r}")
    changes: dict = {}
    targets = list(base.targets)
    machine_tables = {k: v for k, v in base.machine.as_dict().items()}
    machine_given = False
    for section, table in data.items():
        if section not in _SCHEMA:
            raise ConfigError(f"unknown config section [{section}] (allowed: {', '.join(_SCHEMA)})")
        if not isinstance(table, dict):
            raise ConfigError(f"config section [{section}] must be a table, got {table!r}")
        if section in MACHINE_SECTIONS:
            machine_tables[section] = table
            machine_given = True
            continue
        for key, value in table.items():
            if key not in _SCHEMA[section]:
                raise ConfigError(f"unknown config key {section}.{key} "
                                  f"(allowed in [{section}]: {', '.join(_SCHEMA[section])})")
            if section == "targets":
                targets[("dx", "dy", "dz").index(key)] = _number(f"targets.{key}", value, positive=True)
            elif section == "bounds":
                changes.setdefault("bounds", dict(base.bounds))[key] = value
            else:
                changes[_FIELD_OF[(section, key)]] = value
    changes["targets"] = tuple(targets)
    unit = changes.get("unit", base.unit)
    if machine_given or ("unit" in changes and base.machine.given):
        if unit is not None and not isinstance(unit, str):
            raise ConfigError(f"config key workspace.unit = {unit!r} must be \"mm\", \"cm\" or \"m\"")
        try:
            changes["machine"] = machine_from_tables(
                {s: machine_tables.get(s) for s in MACHINE_SECTIONS}, unit)
        except InputError as exc:
            raise ConfigError(str(exc)) from None
    return replace(base, **changes)


def read_toml(path, what: str = "config file") -> dict:
    """The tables of the TOML file ``path``.  A file that cannot be read (missing, a
    directory, an empty name, no permission, not UTF-8 text) or is not valid TOML raises
    :class:`ConfigError` naming the file (as ``what``: "config file", "robot file") and the
    reason, in one line."""
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)):
        raise ConfigError(f"{what} name {path!r} must be a path")
    name = str(path)
    if name == "":
        raise ConfigError(f"{what} name is empty")
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise ConfigError(f"{what} {name!r} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} {name!r} is a directory, not a file") from None
    except PermissionError:
        raise ConfigError(f"{what} {name!r} cannot be read: permission denied") from None
    except OSError as exc:
        raise ConfigError(f"{what} {name!r} cannot be read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {name!r} is not UTF-8 text (byte {exc.start}: "
                          f"{data[exc.start:exc.start + 1]!r})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {name!r} is not valid TOML: {exc}".replace("\n", " ")) from None


def load_config(path) -> DesignConfig:
    """Read a TOML design configuration (see the module docstring for the schema)."""
    return config_from_dict(read_toml(path))

