"""The pick-and-place cycle and its cycle time (deltalib.motion): the motion laws against
their own derivatives, the sampled path against finite differences, the loads at a cycle
time against the dynamic model called directly, the bisection against the closed form
that the model's 1/T^2 scaling gives, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib import Geometry
from deltalib.dynamics import RPM, Dynamics, Masses, Motor
from deltalib.errors import InputError
from deltalib.motion import (LAWS, STANDARD_LIFT_M, STANDARD_STROKE_M, Cycle, CycleProfile, cycle_time_map,
                             cycle_scale, law, placements)

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
MASSES = Masses(platform_kg=0.5, payload_kg=0.5, arm_kg=0.6, rod_kg=0.05)
MOTOR = Motor(max_torque_Nm=3.0, max_speed_rpm=3000, inertia_kgm2=1.2e-4, gear=10)


def dyn(motor=MOTOR, masses=MASSES):
    return Dynamics(G_STAR, masses, motor, unit="cm")


@pytest.mark.parametrize("name", list(LAWS))
def test_the_laws_are_rest_to_rest_and_their_derivatives_are_theirs(name):
    f = law(name)
    t = np.linspace(0, 1, 2001)
    assert f.s(np.array(0.0)) == 0.0 and math.isclose(f.s(np.array(1.0)), 1.0, abs_tol=1e-15)
    for d in (f.ds, f.dds):
        assert abs(d(np.array(0.0))) < 1e-12 and abs(d(np.array(1.0))) < 1e-12
    h = 1e-5
    assert np.allclose((f.s(t + h) - f.s(t - h)) / (2 * h), f.ds(t), atol=1e-8)
    assert np.allclose((f.ds(t + h) - f.ds(t - h)) / (2 * h), f.dds(t), atol=1e-6)
    assert np.all(np.diff(f.s(t)) >= 0)  # never goes back


def test_the_laws_peak_accelerations():
    assert math.isclose(LAWS["cycloidal"].peak_acceleration, 2 * math.pi, rel_tol=1e-9)
    # 4-5-6-7: s''' = 840 t (1 - 6 t + 10 t^2 - 5 t^3) vanishes at t = 1/2 - sqrt(5)/10 ...
    t = 0.5 - math.sqrt(5) / 10
    # ... where s'' is the peak (a root of 1 - 6 t + 10 t^2 - 5 t^3, checked here)
    assert abs(1 - 6 * t + 10 * t * t - 5 * t**3) < 1e-12
    assert math.isclose(LAWS["4567"].peak_acceleration, float(LAWS["4567"].dds(np.array(t))), rel_tol=1e-6)


@pytest.mark.parametrize("name", list(LAWS))
def test_the_sampled_cycle_is_the_rectangle_with_its_own_derivatives(name):
    c = Cycle(G_STAR.home, 0.01, law=name, direction_deg=30.0)
    n = 6000
    s = c.sample(n)
    q = c.corners()
    L, H = STANDARD_STROKE_M / 0.01, STANDARD_LIFT_M / 0.01
    assert math.isclose(np.linalg.norm(q[2] - q[1]), L, rel_tol=1e-12)
    assert math.isclose(q[0][2] - q[1][2], H, rel_tol=1e-12)   # up is -z
    # every sample lies on the rectangle's three sides
    P = s.points
    on_lift = np.isclose(np.linalg.norm((P - q[0])[:, :2], axis=1), 0, atol=1e-9) | \
        np.isclose(np.linalg.norm((P - q[3])[:, :2], axis=1), 0, atol=1e-9)
    on_top = np.isclose(P[:, 2], q[1][2], atol=1e-9)
    assert np.all(on_lift | on_top)
    # velocity and acceleration are the time derivatives of the positions (T = 1 s)
    dt = 1.0 / n
    v_fd = np.gradient(P * 0.01, dt, axis=0)
    inner = slice(5, -5)
    assert np.max(np.abs(v_fd[inner] - s.velocity[inner])) < 2e-3 * np.max(np.abs(s.velocity))
    a_fd = np.gradient(s.velocity, dt, axis=0)
    assert np.max(np.abs(a_fd[inner] - s.acceleration[inner])) < 2e-2 * np.max(np.abs(s.acceleration))
    # each move reaches the same peak acceleration
    _, dur = c.segments()
    k = np.searchsorted(np.cumsum(dur), s.t)
    peaks = [np.max(np.linalg.norm(s.acceleration[k == j], axis=1)) for j in range(6)]
    assert max(peaks) / min(peaks) < 1.002


def test_scaling_to_the_box():
    assert cycle_scale([40, 40, 30], 0.01) == 1.0
    assert math.isclose(cycle_scale([10, 40, 30], 0.01), 0.1 / 0.305, rel_tol=1e-15)
    assert math.isclose(cycle_scale([40, 40, 1.0], 0.01), 0.4, rel_tol=1e-15)
    assert math.isclose(cycle_scale([40, 20, 30], 0.01, direction_deg=90), 0.2 / 0.305, rel_tol=1e-12)
    centres = placements([40, 40, 30], G_STAR.home, 0.01, scale=1.0, grid=(3, 3, 3))
    lo, hi = G_STAR.home - [20, 20, 15], G_STAR.home + [20, 20, 15]
    for c in centres:
        P = Cycle(c, 0.01).sample(60).points
        assert np.all(P >= lo - 1e-9) and np.all(P <= hi + 1e-9)
    # the extreme centres touch the box
    assert math.isclose(centres[:, 0].max() + 30.5 / 2, hi[0], rel_tol=1e-12)
    with pytest.raises(InputError, match="does not fit in the box.*largest scale that fits is 0.327869"):
        placements([10, 40, 30], G_STAR.home, 0.01, scale=1.0)


def test_the_loads_at_a_cycle_time_are_the_models_torques():
    d = dyn()
    c = Cycle(G_STAR.home + [2, -3, 4], 0.01)
    prof = CycleProfile(d, c, samples=240)
    s = c.sample(240)
    for T in (0.4, 1.3):
        tau = d.motor_torques(s.points, s.velocity / T, s.acceleration / T**2)
        assert np.allclose(prof.torques(T)[0], tau, rtol=1e-12, atol=1e-12)
        loads = prof.loads(T)
        assert np.allclose(loads.peak_torque_Nm, np.max(np.abs(tau), axis=0), rtol=1e-12)
        assert np.allclose(loads.rms_torque_Nm, np.sqrt(np.mean(tau**2, axis=0)), rtol=1e-12)
        speed = d.motor_speeds_rpm(s.points, s.velocity / T)
        assert np.allclose(loads.peak_speed_rpm, np.max(np.abs(speed), axis=0), rtol=1e-12)


def test_the_rms_converges_with_the_samples():
    d = dyn()
    c = Cycle(G_STAR.home, 0.01)
    coarse = CycleProfile(d, c, samples=600).loads(0.8).rms_torque_Nm
    fine = CycleProfile(d, c, samples=6000).loads(0.8).rms_torque_Nm
    assert np.allclose(coarse, fine, rtol=1e-4)


def closed_form_min_time(prof: CycleProfile, motor: Motor) -> float:
    """tau(T) = D / T^2 + G at every sample: |D u + G| <= limit for u = 1/T^2 up to
    (limit - sign(D) G) / |D|; the speeds scale as 1/T."""
    lim = motor.max_torque_Nm * motor.gear
    D, G = prof.inertial, prof.gravity
    with np.errstate(divide="ignore"):
        u = np.where(D != 0, (lim - np.sign(D) * G) / np.abs(D), np.inf)
    T_torque = 1 / np.sqrt(u.min())
    if motor.max_speed_rpm is None:
        return T_torque
    T_speed = np.max(np.abs(prof.speed)) * motor.gear / RPM / motor.max_speed_rpm
    return max(T_torque, T_speed)


@pytest.mark.parametrize("motor", [MOTOR, Motor(max_torque_Nm=8.0, max_speed_rpm=600, inertia_kgm2=1e-4, gear=8),
                                   Motor(max_torque_Nm=25.0, inertia_kgm2=1e-3)])
def test_the_bisection_finds_the_closed_form_shortest_time(motor):
    d = dyn(motor)
    centres = placements([40, 40, 30], G_STAR.home, 0.01, scale=1.0, grid=(3, 2, 2))
    prof = CycleProfile(d, [Cycle(c, 0.01) for c in centres], samples=300)
    best = prof.min_cycle_time(motor)
    expect = max(closed_form_min_time(CycleProfile(d, Cycle(c, 0.01), samples=300), motor) for c in centres)
    assert math.isclose(best.seconds, expect, rel_tol=1e-10)
    closed = prof.min_cycle_time(motor, method="closed")
    assert math.isclose(closed.seconds, best.seconds, rel_tol=1e-10)
    assert (closed.limited_by, closed.motor, closed.placement) == (best.limited_by, best.motor, best.placement)
    # at the shortest time a limit is just met, slightly faster it is exceeded
    loads = prof.loads(best.seconds)
    if best.limited_by == "torque":
        assert math.isclose(loads.peak_torque_Nm.max(), motor.max_torque_Nm, rel_tol=1e-9)
    else:
        assert math.isclose(loads.peak_speed_rpm.max(), motor.max_speed_rpm, rel_tol=1e-9)
    faster = prof.loads(best.seconds * 0.999)
    over = (faster.peak_torque_Nm.max() > motor.max_torque_Nm
            or (motor.max_speed_rpm is not None and faster.peak_speed_rpm.max() > motor.max_speed_rpm))
    assert over


def test_a_speed_limit_alone_and_a_stronger_motor():
    d = dyn(Motor(max_speed_rpm=3000, inertia_kgm2=1.2e-4, gear=10))
    prof = CycleProfile(d, Cycle(G_STAR.home, 0.01), samples=300)
    t = prof.min_cycle_time(d.motor)
    assert t.limited_by == "speed" and t.by_torque_s == 0
    strong = Motor(max_torque_Nm=6.0, max_speed_rpm=3000, inertia_kgm2=1.2e-4, gear=10)
    weak = CycleProfile(dyn(), Cycle(G_STAR.home, 0.01), samples=300).min_cycle_time(MOTOR)
    fast = CycleProfile(dyn(strong), Cycle(G_STAR.home, 0.01), samples=300).min_cycle_time(strong)
    assert fast.seconds < weak.seconds


def test_refusals():
    d = dyn(Motor(max_torque_Nm=0.05, inertia_kgm2=1e-4, gear=1))
    prof = CycleProfile(d, Cycle(G_STAR.home, 0.01), samples=60)
    with pytest.raises(InputError, match="cannot hold the robot at rest.*max_torque_Nm = 0.05"):
        prof.min_cycle_time(d.motor)
    with pytest.raises(InputError, match="needs a motor limit"):
        prof.min_cycle_time(Motor())
    with pytest.raises(InputError, match=r"the cycle about \(0, 0, 130\) cannot be run"):
        CycleProfile(dyn(), Cycle([0, 0, 130.0], 0.01), samples=60)
    with pytest.raises(InputError, match="unknown motion law"):
        Cycle(G_STAR.home, 0.01, law="trapezoid")
    with pytest.raises(InputError, match="samples"):
        Cycle(G_STAR.home, 0.01).sample(3)
    with pytest.raises(InputError, match="cycle time = -1 must be positive"):
        prof.torques(-1.0)


def test_the_cycle_time_map_is_each_cycles_own_and_blank_outside_w():
    d = dyn()
    xs = np.array([-15.0, 0.0, 70.0])
    centres = np.stack([xs, np.zeros(3), np.full(3, G_STAR.home[2])], axis=-1)
    T = cycle_time_map(d, centres, samples=120)
    assert np.isnan(T[2]) and np.all(np.isfinite(T[:2]))   # x = 70: the stroke leaves W
    for c, t in zip(centres[:2], T[:2]):
        one = CycleProfile(d, Cycle(c, 0.01), samples=120).min_cycle_time(MOTOR)
        assert math.isclose(t, one.seconds, rel_tol=1e-10)


def test_a_cycle_over_a_box_and_a_frequency_map_reach_safe_points(monkeypatch):
    """Ctrl-C is acted on at deltalib.interrupt.check(): the cycle's profile calls it
    between its chunks of instants, the bisection at every step, the cycle-time map and
    the frequency map between their chunks, so a long `cycle --box` ends cleanly."""
    from deltalib import interrupt, links, motion
    from deltalib.dynamics import Dynamics, Masses, Motor
    from deltalib.links import lowest_frequency

    calls = []
    monkeypatch.setattr(interrupt, "check", lambda: calls.append(1))
    monkeypatch.setattr(motion, "CHUNK_SAMPLES", 1000)
    monkeypatch.setattr(links, "FREQUENCY_CHUNK", 100)
    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    motor = Motor(max_torque_Nm=3.0, max_speed_rpm=3000, inertia_kgm2=1e-4, gear=10)
    dyn = Dynamics(g, Masses(platform_kg=0.5, payload_kg=0.5, arm_kg=0.6, rod_kg=0.05), motor, unit="cm")
    centres = motion.placements([40, 40, 30], g.home, 0.01, scale=1.0, grid=(3, 3, 2))
    cycles = [motion.Cycle(c, 0.01) for c in centres]
    prof = motion.CycleProfile(dyn, cycles, samples=200)
    assert len(calls) == math.ceil(len(cycles) / 5)          # 5 placements of 200 a chunk
    n = len(calls)
    T = prof.min_cycle_time(motor).seconds
    assert len(calls) - n >= 30                               # one per bisection step
    # chunks change nothing: the same profile in one pass
    monkeypatch.setattr(motion, "CHUNK_SAMPLES", 1 << 20)
    whole = motion.CycleProfile(dyn, cycles, samples=200)
    assert np.array_equal(whole.inertial, prof.inertial) and whole.min_cycle_time(motor).seconds == T
    n = len(calls)
    P = g.home + np.random.default_rng(0).uniform(-10, 10, (450, 3))
    f = lowest_frequency(g, P, dyn.masses, k=2e4, unit="cm")
    assert len(calls) - n == 5
    monkeypatch.setattr(links, "FREQUENCY_CHUNK", 1 << 15)
    assert np.allclose(lowest_frequency(g, P, dyn.masses, k=2e4, unit="cm"), f, rtol=1e-14)
