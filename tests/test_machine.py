"""The machine of a design (deltalib.machine): its config tables, the cycle_time and f_min
objectives against the models called directly, and whether the motors serve a task over
a grid of W_P against an optimiser over the model's torques."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_dynamics import brute_worst

from deltalib import Geometry, casestudy
from deltalib.dynamics import Dynamics, Masses, Motor, Task
from deltalib.errors import InputError
from deltalib.links import Links, lowest_frequency, tube
from deltalib.machine import Machine, box_served, cycle_time, demand_margin, f_min, machine_from_tables
from deltalib.motion import Cycle, CycleProfile, cycle_scale, placements
from deltalib.objectives import GridPoints
from deltalib.workspace import box_axes, grid_of_axes

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
TABLES = {"motor": dict(max_torque_Nm=3.8, max_speed_rpm=5000, inertia_kgm2=0.6e-4, gear=10,
                        stiffness_Nm_per_rad=2e4),
          "masses": dict(platform_kg=0.4, payload_kg=0.5, arm_kg_per_m=0.94, rod_kg_per_m=0.093),
          "task": dict(speed_m_s=3.0, acceleration_m_s2=15.0, payload_kg=0.3),
          "links": dict(arm="tube:0.04,0.034,68.9e9,26e9", rod="tube:0.012,0.010,68.9e9")}


def machine(**changes):
    tables = {k: dict(v) for k, v in TABLES.items()}
    for key, value in changes.items():
        section, _, name = key.partition("__")
        if value is None:
            tables[section].pop(name, None)
        else:
            tables[section][name] = value
    return machine_from_tables(tables, "cm")


def test_the_tables_make_the_machine():
    m = machine()
    assert m.serves and m.motor.gear == 10 and m.stiffness_Nm_per_rad == 2e4
    assert m.links.arm == tube(0.04, 0.034, 68.9e9, 26e9) and m.links.rod.G is None
    masses = m.masses_for(G_STAR)          # per metre times the design's own lengths
    assert math.isclose(masses.arm_kg, 0.94 * G_STAR.a / 100, rel_tol=1e-15)
    assert math.isclose(masses.rod_kg, 0.093 * G_STAR.b / 100, rel_tol=1e-15)
    again = machine_from_tables({k: v for k, v in m.as_dict().items()}, "cm")
    assert again == m


@pytest.mark.parametrize("change, word", [
    (dict(motor__torque=3), "unknown config key motor.torque"),
    (dict(motor__max_torque_Nm=-1.0), "motor.max_torque_Nm = -1.0 must not be negative"),
    (dict(motor__max_torque_Nm=0), "max_torque_Nm = 0 must be positive"),
    (dict(masses__arm_kg=0.3), "give arm_kg or arm_kg_per_m, not both"),
    (dict(masses__platform_kg=None), "needs platform_kg"),
    (dict(masses__payload_kg=-0.5), "payload_kg = -0.5 must not be negative"),
    (dict(task__speed_m_s=None), "needs speed_m_s"),
    (dict(task__cycle_at="edge"), "task.cycle_at = 'edge'"),
    (dict(task__law="trapezoid"), "task.law = 'trapezoid'"),
    (dict(links__arm="pipe:1,2,3,4"), "expected tube:OD,ID,E,G"),
    (dict(links__arm="tube:0.04,0.034,68.9e9"), "expected tube:OD,ID,E,G"),
    (dict(motor__max_torque_Nm=None, motor__max_speed_rpm=None), "needs a [motor] with max_torque_Nm"),
])
def test_bad_tables_are_one_line_naming_the_key(change, word):
    with pytest.raises(InputError, match=word.replace("[", r"\[").replace("]", r"\]")):
        machine(**change)


def test_a_machine_needs_the_unit():
    with pytest.raises(InputError, match="workspace.unit"):
        machine_from_tables({"motor": {"gear": 10}}, None)
    with pytest.raises(InputError, match="choose one of mm, cm, m"):
        machine_from_tables({"motor": {"gear": 10}}, "inch")


def test_the_cycle_time_objective_is_the_cycles_bisection():
    m = machine()
    points = GridPoints(*box_axes(casestudy.BOX, G_STAR.home, (8, 8, 6)))
    centre = cycle_time(G_STAR, points, m)
    dyn = Dynamics(G_STAR, m.masses_for(G_STAR), m.motor, unit="cm")
    s = cycle_scale(casestudy.BOX, 0.01)
    ref = CycleProfile(dyn, Cycle(G_STAR.home, 0.01, scale=s), samples=64).min_cycle_time(m.motor)
    assert math.isclose(centre, ref.seconds, rel_tol=1e-10)
    worst = cycle_time(G_STAR, points, Machine(**{**m.__dict__, "cycle_at": "worst"}))
    corners = placements(casestudy.BOX, G_STAR.home, 0.01, scale=s, grid=(2, 2, 2))
    each = [CycleProfile(dyn, Cycle(c, 0.01, scale=s), samples=64).min_cycle_time(m.motor).seconds
            for c in corners]
    assert math.isclose(worst, max(max(each), centre), rel_tol=1e-10) and worst >= centre
    # a finer sampling moves the coarse objective little
    fine = CycleProfile(dyn, Cycle(G_STAR.home, 0.01, scale=s), samples=2000).min_cycle_time(m.motor)
    assert abs(centre / fine.seconds - 1) < 0.01


def test_the_f_min_objective_is_the_lowest_frequency_on_its_sub_grid():
    m = machine()
    axes = box_axes(casestudy.BOX, G_STAR.home, (9, 9, 7))
    got = f_min(G_STAR, GridPoints(*axes), m)
    sub = [axes[0][[0, 2, 4, 6, 8]], axes[1][[0, 2, 4, 6, 8]], axes[2][[0, 2, 4, 6]]]
    P = grid_of_axes(*sub).reshape(-1, 3)
    ref = lowest_frequency(G_STAR, P, m.masses_for(G_STAR), k=2e4, unit="cm",
                           links=Links(tube(0.04, 0.034, 68.9e9, 26e9), tube(0.012, 0.010, 68.9e9)))
    assert math.isclose(got, float(ref.min()), rel_tol=1e-12)


@pytest.mark.parametrize("torque, served", [(3.8, True), (1.0, False)])
def test_box_served_against_an_optimiser_over_the_models_torques(torque, served):
    m = machine(motor__max_torque_Nm=torque)
    box = (20.0, 20.0, 15.0)
    res = box_served(G_STAR, m, box, n=(3, 3, 3))
    assert res.served is served
    dyn = m.dynamics(G_STAR)
    task = Task(3.0, 15.0, payload_kg=0.3)
    rng = np.random.default_rng(0)
    if served:
        # at the corners of the box, where the demand is largest, nothing allowed exceeds it
        worst = max(brute_worst(Dynamics(G_STAR, dyn.masses.replace(payload_kg=0.3), dyn.motor, unit="cm"),
                                c, task, i, rng)
                    for c in grid_of_axes(*box_axes(box, G_STAR.home, (2, 2, 2))).reshape(-1, 3)[:2]
                    for i in range(3))
        assert worst <= torque and res.worst <= 1.0
    else:
        i = int(res.reason.split()[-1]) - 1
        heavy = Dynamics(G_STAR, dyn.masses.replace(payload_kg=0.3), dyn.motor, unit="cm")
        assert brute_worst(heavy, res.first_bad, task, i, rng) > torque
        assert res.reason.startswith("torque of motor") and res.worst > 1.0
    margin = demand_margin(G_STAR, m, grid_of_axes(*box_axes(box, G_STAR.home, (3, 3, 3))).reshape(-1, 3))
    assert math.isclose(margin, res.worst - 1.0, rel_tol=1e-12)


# ------------------------------------------------------------------ in the design config
def test_the_config_holds_the_machine_and_reads_back():
    from deltalib.config import DesignConfig, config_from_dict

    data = {"workspace": {"unit": "cm"}, **TABLES, "level1": {"objectives": ["kappa_W", "cycle_time", "f_min"]}}
    cfg = config_from_dict(data)
    assert cfg.unit == "cm" and cfg.machine == machine()
    assert config_from_dict(cfg.as_dict()) == cfg
    # a config without the machine is the thesis's, to the last key of its layout
    assert DesignConfig().as_dict() == config_from_dict({}).as_dict()
    assert "unit" not in DesignConfig().as_dict()["workspace"] and "motor" not in DesignConfig().as_dict()


@pytest.mark.parametrize("data, words", [
    ({"level1": {"objectives": ["kappa_W", "cycle_time"]}}, "needs [motor] with max_torque_Nm"),
    ({"workspace": {"unit": "cm"}, "masses": {"platform_kg": 1.0},
      "level1": {"objectives": ["f_min"]}}, "needs [motor] stiffness_Nm_per_rad"),
    ({"motor": {"gear": 10}}, "needs the geometry's length unit"),
    ({"workspace": {"unit": "inch"}}, "workspace.unit = 'inch'"),
    ({"workspace": {"unit": "cm"}, "motor": {"gear": 10, "brake": 1}}, "unknown config key motor.brake"),
    ({"workspace": {"unit": "cm"}, "task": {"speed_m_s": 1, "acceleration_m_s2": 1}}, "needs a [motor]"),
])
def test_bad_machine_configs_name_the_key(data, words):
    from deltalib.config import ConfigError, config_from_dict

    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        config_from_dict(data)


def test_the_objectives_need_the_machine_and_evaluate_it():
    from deltalib import objectives
    from deltalib.errors import DeltaError

    points = GridPoints(*box_axes(casestudy.BOX, G_STAR.home, (6, 6, 5)))
    with pytest.raises(DeltaError, match="cycle_time needs the design's machine"):
        objectives.evaluate(("cycle_time",), G_STAR, points)
    m = machine()
    got = objectives.evaluate(("kappa_W", "cycle_time", "f_min"), G_STAR, points, machine=m)
    assert got["cycle_time"] == cycle_time(G_STAR, points, m) and got["f_min"] == f_min(G_STAR, points, m)
    assert objectives.get("cycle_time").sense == "min" and objectives.get("f_min").sense == "max"
    # a design whose motors cannot even hold it has no cycle time: the objective does not exist
    weak = machine(motor__max_torque_Nm=0.01)
    assert objectives.evaluate(("cycle_time",), G_STAR, points, machine=weak) is None


# ------------------------------------------------------------------ a design with motors
def _design_config(**level1):
    from deltalib.config import config_from_dict

    return config_from_dict({
        "workspace": {"unit": "cm", "grid": [12, 12, 8]}, "ga": {"population": 10, "generations": 4},
        "motor": dict(max_torque_Nm=50.0, max_speed_rpm=2500.0, inertia_kgm2=0.6e-4, gear=10),
        "masses": dict(platform_kg=0.4, payload_kg=0.5, arm_kg_per_m=0.94, rod_kg_per_m=0.093),
        "task": dict(speed_m_s=3.0, acceleration_m_s2=15.0), **({"level1": level1} if level1 else {})})


def _speed_rpm_over_grid(geometry, config):
    """Every motor's largest speed at every grid point of W_P, rpm, from the inverse of
    the Jacobian alone: the platform at 3 m/s along row i of J^-1 turns motor i fastest."""
    from deltalib import kinematics
    from deltalib.dynamics import RPM
    from deltalib.workspace import box_grid

    P = box_grid(config.box, geometry.home, config.grid).reshape(-1, 3)
    Jinv = np.linalg.inv(kinematics.jacobian(geometry, P) * 0.01)
    return config.machine.task.speed_m_s * np.linalg.norm(Jinv, axis=-1) * config.machine.motor.gear / RPM, P


def _torque_ok_over_grid(geometry, config):
    from deltalib.workspace import box_grid

    P = box_grid(config.box, geometry.home, config.grid).reshape(-1, 3)
    need = config.machine.dynamics(geometry).demand(P, config.machine.task).torque_Nm
    return bool(np.all(need <= config.machine.motor.max_torque_Nm))


def test_a_design_with_motors_returns_only_members_served_at_every_grid_point(monkeypatch):
    from deltalib import design as D
    from deltalib import level1 as L1

    cfg = _design_config()
    assert L1.constraint_names(cfg)[-1] == "served"
    # Level 1 told that every design is served: the design's own test over the full grid
    # must drop the members whose motors run too fast somewhere
    monkeypatch.setattr(L1, "served_margin", lambda g, c, n=None: -1.0)
    res = D.design(cfg)
    assert res.rejected, "the speed limit should bind for some members"
    for m in res.members:
        rpm, _ = _speed_rpm_over_grid(m.geometry, cfg)
        assert rpm.max() <= 2500.0 and _torque_ok_over_grid(m.geometry, cfg)
    for r in res.rejected:
        g = Geometry(a=r["a"], b=r["b"], R=r["R"], r=r["r"])
        rpm, P = _speed_rpm_over_grid(g, cfg)
        assert r["reason"].startswith("motors: speed of motor")
        i = int(r["reason"].split()[-1]) - 1
        k = int(np.argmin(np.linalg.norm(P - np.asarray(r["point"]), axis=1)))
        assert rpm[k, i] > 2500.0 and math.isclose(r["worst"], rpm.max() / 2500.0, rel_tol=1e-9)
        assert "speed of motor" in r["detail"]
    # with Level 1's own coarse test the members are served too
    monkeypatch.undo()
    res = D.design(cfg)
    for m in res.members:
        rpm, _ = _speed_rpm_over_grid(m.geometry, cfg)
        assert rpm.max() <= 2500.0 and _torque_ok_over_grid(m.geometry, cfg)


def test_level1_with_cycle_time_runs_end_to_end():
    from deltalib import design as D
    from deltalib.level1 import prescribed_axes

    cfg = _design_config(objectives=["kappa_W", "cycle_time"])
    res = D.design(cfg)
    assert tuple(res.level1.objectives) == ("kappa_W", "cycle_time")
    for m in res.members:
        pts = GridPoints(*prescribed_axes(m.geometry, cfg.box, cfg.center, cfg.grid))
        assert m.objectives["cycle_time"] == cycle_time(m.geometry, pts, cfg.machine)
    # the Pareto front: a stiffer member is never also faster
    ct = [m.objectives["cycle_time"] for m in res.members]
    kw = [m.objectives["kappa_W"] for m in res.members]
    for i in range(len(ct)):
        for j in range(len(ct)):
            assert not (kw[i] < kw[j] and ct[i] < ct[j])


# ------------------------------------------------------------------ examples/buildable.toml
def test_buildable_example_states_its_thresholds_from_the_motor_example():
    """The margins of examples/buildable.toml from chapter 12's example machine: the speed
    limit's type I threshold n V / (a omega_max), the platform's type II share
    1.5 m (A + g) a / (n tau_max), each rounded up to three decimals, and the ball joints'
    cone over W_P for G*, all recomputed here from the example's data."""
    import tomllib
    from pathlib import Path

    from deltalib.config import load_config
    from deltalib.dynamics import GRAVITY, RPM
    from deltalib.usable import box_usable, passive_angles
    from deltalib.workspace import box_grid

    path = Path(__file__).resolve().parents[1] / "examples" / "buildable.toml"
    text = path.read_text()
    ws = tomllib.loads(text)["workspace"]
    rho, a_m = 2700.0, G_STAR.a / 100
    arm_per_m = rho * math.pi / 4 * (0.040**2 - 0.034**2)
    rod_per_m = rho * math.pi / 4 * (0.012**2 - 0.010**2)
    gear, V, A, tau_max, omega = 10.0, 3.0, 15.0, 3.8, 5000 * 2 * math.pi / 60
    t1 = gear * V / (a_m * omega)
    m_task = 0.4 + 0.3 + 3 * 2 * rod_per_m * G_STAR.b / 100 * 0.5     # the rods' half at P
    t2 = 1.5 * m_task * (A + 9.80665) * a_m / (gear * tau_max)
    assert ws["min_type1"] == math.ceil(t1 * 1000) / 1000 and f"{t1:.4f}" in text
    assert f"{math.degrees(math.acos(t1)):.1f} degrees" in text
    assert ws["min_type2"] == math.ceil(t2 * 1000) / 1000 and f"{t2:.4f}" in text
    # the same numbers as the library's (chapter 12 computes them so)
    m = machine(masses__arm_kg_per_m=arm_per_m, masses__rod_kg_per_m=rod_per_m)
    dyn = m.dynamics(G_STAR)
    assert math.isclose(dyn.moving_kg - 0.5 + 0.3, m_task, rel_tol=1e-12)
    assert math.isclose(m.motor.gear * V / (a_m * m.motor.max_speed_rpm * RPM), t1, rel_tol=1e-12)
    assert GRAVITY == 9.80665
    # the cone: the largest ball-joint angle over the grid of W_P, and its limit above it
    P = box_grid(ws["box"], G_STAR.home, ws["grid"]).reshape(-1, 3)
    cone = float(passive_angles(G_STAR, P).max())
    assert f"reach {cone:.1f}" not in text and f"up to {cone:.1f} degrees" in text
    assert cone == pytest.approx(34.8, abs=0.05) and ws["passive_cone_deg"] > cone
    assert f"arm_kg_per_m = {arm_per_m:.4f}" in text and f"rod_kg_per_m = {rod_per_m:.4f}" in text
    # G* keeps every margin and the cone over the coarse grid, so the example admits it
    cfg = load_config(path)
    assert box_usable(G_STAR, cfg.box, None, n=(11, 11, 9), limits=cfg.limits).usable
