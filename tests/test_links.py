"""Links that bend (deltalib.links) against independent computations: a finite-element
assembly of the whole robot (3-D Euler-Bernoulli frame elements for the arms, bar elements
for the rods, the platform a rigid node), the cantilever's closed form, the series springs
of each leg at home, the thesis's stiffness in the limit of stiff links, and the natural
frequencies against scipy's generalised eigenvalues."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from deltalib import Geometry, kinematics
from deltalib import robot as rb
from deltalib.dynamics import Dynamics, Masses, Motor
from deltalib.errors import InputError
from deltalib.links import (DEFAULT_SPACING, Links, arm_compliance, compare_stiffness, link_stiffness,
                            lowest_frequency, lumped_stiffness, natural_frequencies, parse_section, rect,
                            solid, tube)

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
ARM = tube(0.04, 0.034, 70e9, 26e9)
ROD = tube(0.012, 0.010, 70e9)
K_ACT = 2.0e4   # N m/rad


# ------------------------------------------------------------------ an independent FE model
def frame_element(L, E, G, A, Iz, Iy, J):
    """The 12 x 12 stiffness of a 3-D Euler-Bernoulli frame element in its local frame
    (x along the element; order u, v, w, rx, ry, rz at each end; Iz for bending in the
    xy plane, Iy in the xz plane)."""
    K = np.zeros((12, 12))
    a = E * A / L
    K[np.ix_([0, 6], [0, 6])] = a * np.array([[1, -1], [-1, 1]])
    t = G * J / L
    K[np.ix_([3, 9], [3, 9])] = t * np.array([[1, -1], [-1, 1]])
    bz = E * Iz / L**3 * np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                                   [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    K[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = bz
    by = E * Iy / L**3 * np.array([[12, -6 * L, -12, -6 * L], [-6 * L, 4 * L * L, 6 * L, 2 * L * L],
                                   [-12, 6 * L, 12, 6 * L], [-6 * L, 2 * L * L, 6 * L, 4 * L * L]])
    K[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = by
    return K


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def fe_cantilever_compliance(L, section, k, elements=4):
    """Tip compliance (6 x 6, local frame) of a cantilever of ``elements`` frame elements
    whose root may only turn about z, against a spring k (None: clamped)."""
    le = L / elements
    Ke = frame_element(le, section.E, section.G, section.area, section.I_axis, section.I_tangent, section.J)
    n = 6 * (elements + 1)
    K = np.zeros((n, n))
    for e in range(elements):
        idx = np.arange(6 * e, 6 * e + 12)
        K[np.ix_(idx, idx)] += Ke
    free = list(range(6, n))
    if k is not None:
        K[5, 5] += k
        free = [5] + free
    Kf = K[np.ix_(free, free)]
    tip = [free.index(i) for i in range(n - 6, n)]
    C = np.linalg.inv(Kf)
    return C[np.ix_(tip, tip)]


def fe_robot_stiffness(model, P, links: Links, k, unit_m, elements=3):
    """The platform's translational stiffness (N/m) by a global finite-element assembly:
    per leg the root's turn psi and the arm's nodes (6 DOF each), the platform node P (6
    DOF); rods are bars between rigid offsets of the elbow node and of P; unit forces at P."""
    robot = rb.as_robot(model)
    Lf = robot.legs
    theta = kinematics.ik(model, P)
    ndof = 3 * (1 + 6 * elements) + 6
    K = np.zeros((ndof, ndof))
    plat = ndof - 6
    for i in range(3):
        base = i * (1 + 6 * elements)
        t = theta[i] + Lf.theta0[i]
        r = math.cos(t) * Lf.u[i] + math.sin(t) * Lf.w[i]
        tt = -math.sin(t) * Lf.u[i] + math.cos(t) * Lf.w[i]
        kk = np.cross(Lf.u[i], Lf.w[i])
        Rm = np.stack([r, tt, kk], axis=1)                 # local -> global
        T = np.kron(np.eye(4), Rm.T)                        # global -> local, 12 x 12
        a = Lf.a[i] * unit_m
        sec = links.arm
        Ke = T.T @ frame_element(a / elements, sec.E, sec.G, sec.area, sec.I_axis, sec.I_tangent, sec.J) @ T
        # node 0 (the root) moves only by psi about kk: [0; kk] psi
        root = np.zeros((6, 1))
        root[3:, 0] = kk
        for e in range(elements):
            if e == 0:
                # map (psi, node 1) to the element's 12 DOF
                Mmap = np.zeros((12, 7))
                Mmap[:6, :1] = root
                Mmap[6:, 1:] = np.eye(6)
                idx = [base] + list(range(base + 1, base + 7))
                K[np.ix_(idx, idx)] += Mmap.T @ Ke @ Mmap
            else:
                idx = list(range(base + 1 + 6 * (e - 1), base + 1 + 6 * (e + 1)))
                K[np.ix_(idx, idx)] += Ke
        K[base, base] += k
        tip = list(range(base + 1 + 6 * (elements - 1), base + 1 + 6 * elements))
        B = Lf.A[i] * unit_m + a * r
        C = (P + Lf.c[i]) * unit_m
        spacing = links.rod_spacing_m or DEFAULT_SPACING * a
        for sign in (1.0, -1.0):
            off = 0.5 * sign * spacing * kk
            se, sp = B + off, C + off
            nvec = (sp - se) / np.linalg.norm(sp - se)
            L_rod = np.linalg.norm(sp - se)
            k_rod = links.rod.E * links.rod.area / L_rod
            # translations of the two ends from the nodes' 6 DOF (rigid offsets)
            Se = np.hstack([np.eye(3), -skew(off)])
            Sp = np.hstack([np.eye(3), -skew(sp - P * unit_m)])
            bar = k_rod * np.outer(nvec, nvec)
            idx = tip + list(range(plat, plat + 6))
            S = np.zeros((6, 12))
            S[:3, :6] = Se
            S[3:, 6:] = Sp
            Kb = np.block([[bar, -bar], [-bar, bar]])
            K[np.ix_(idx, idx)] += S.T @ Kb @ S
    F = np.zeros((ndof, 3))
    F[plat:plat + 3] = np.eye(3)
    U = np.linalg.solve(K, F)
    return np.linalg.inv(U[plat:plat + 3])


def built(rng):
    spread = {"R": 0.05, "phi": 0.01, "h": 0.05, "tilt_radial": 0.01, "tilt_vertical": 0.01,
              "a": 0.05, "theta0": 0.01, "b": 0.05, "r": 0.05, "psi": 0.01, "hp": 0.05}
    q = rb.Robot.nominal(G_STAR).vector()
    dq = np.concatenate([rng.normal(0.0, spread[p], 3) for p in rb.PARAMETERS])
    return rb.Robot.from_vector(q + dq, unit="cm")


# ------------------------------------------------------------------ the tests
@pytest.mark.parametrize("section", [ARM, rect(0.03, 0.05, 70e9, 26e9), rect(0.05, 0.02, 200e9, 80e9)])
@pytest.mark.parametrize("k", [None, K_ACT])
def test_the_arms_tip_compliance_is_the_finite_element_cantilevers(section, k):
    C = arm_compliance(0.4, section, k)
    for elements in (1, 5):
        fe = fe_cantilever_compliance(0.4, section, k, elements)
        assert np.max(np.abs(C - fe)) <= 1e-9 * np.max(np.abs(fe))


def test_the_cantilevers_textbook_deflections():
    # a tip force P bends a cantilever by P L^3 / (3 E I) and turns it by P L^2 / (2 E I); a
    # tip torque T twists it by T L / (G J)
    L, s = 0.35, ARM
    C = arm_compliance(L, s, None)
    I = math.pi * (0.04**4 - 0.034**4) / 64
    assert math.isclose(C[1, 1], L**3 / (3 * s.E * I), rel_tol=1e-14)
    assert math.isclose(C[5, 1], L**2 / (2 * s.E * I), rel_tol=1e-14)
    assert math.isclose(C[3, 3], L / (s.G * 2 * I), rel_tol=1e-14)


@pytest.mark.parametrize("kind", ["drawing", "built"])
def test_the_link_model_is_a_finite_element_assembly_of_the_robot(kind):
    rng = np.random.default_rng(5)
    links = Links(rect(0.03, 0.05, 70e9, 26e9), ROD, rod_spacing_m=0.09)
    for _ in range(4):
        model = G_STAR if kind == "drawing" else built(rng)
        home = rb.as_robot(model).home
        P = home + rng.uniform(-15, 15, 3)
        K = link_stiffness(model, P, links, k=K_ACT, unit="cm" if kind == "drawing" else None)
        fe = fe_robot_stiffness(model, P, links, K_ACT, 0.01)
        assert np.max(np.abs(K - fe)) <= 1e-8 * np.max(np.abs(fe))


def test_at_home_each_leg_is_springs_in_series():
    # a vertical force at home: by symmetry the platform neither turns nor moves sideways and
    # each leg's two rods carry equal forces, so leg i is a spring along its rod of
    # compliance (actuator) + (arm's bending and stretching along n) + (two rods in parallel)
    links = Links(ARM, ROD)
    P = G_STAR.home
    K = link_stiffness(G_STAR, P, links, k=K_ACT, unit="cm")
    s = 0.01
    n, _ = kinematics.jacobian_factors(G_STAR, P)
    theta = kinematics.ik(G_STAR, P)
    a, b = G_STAR.a * s, G_STAR.b * s
    kz = 0.0
    E = rb.Robot.nominal(G_STAR).legs
    I = ARM.I_axis
    for i in range(3):
        r = math.cos(theta[i]) * E.u[i] + math.sin(theta[i]) * E.w[i]
        t = -math.sin(theta[i]) * E.u[i] + math.cos(theta[i]) * E.w[i]
        nt, nr = n[i] @ t, n[i] @ r
        c = ((a * nt) ** 2 / K_ACT + nt**2 * a**3 / (3 * ARM.E * I) + nr**2 * a / (ARM.E * ARM.area)
             + 0.5 * b / (ROD.E * ROD.area))
        kz += n[i, 2] ** 2 / c
    assert math.isclose(K[2, 2], kz, rel_tol=1e-11)
    assert abs(K[0, 2]) < 1e-9 * K[2, 2] and abs(K[1, 2]) < 1e-9 * K[2, 2]


@pytest.mark.parametrize("model", [G_STAR, "built"])
def test_stiff_links_give_the_thesis_stiffness(model):
    model = built(np.random.default_rng(1)) if model == "built" else G_STAR
    stiff = Links(tube(0.04, 0.034, 70e9 * 1e7, 26e9 * 1e7), tube(0.012, 0.010, 70e9 * 1e7))
    P = rb.as_robot(model).home + np.array([[0, 0, 0], [8, -6, 9], [-12, 10, -8.0]])
    unit = "cm" if isinstance(model, Geometry) else None
    K0 = lumped_stiffness(model, P, k=K_ACT, unit=unit)
    K1 = link_stiffness(model, P, stiff, k=K_ACT, unit=unit)
    assert np.max(np.abs(K1 - K0)) <= 1e-5 * np.max(np.abs(K0))
    if isinstance(model, Geometry):  # the thesis's K in N/m: k (J J^T)^-1 with J in m/rad
        J = kinematics.jacobian(model, P) * 0.01
        ref = K_ACT * np.linalg.inv(J @ np.swapaxes(J, -1, -2))
        assert np.max(np.abs(K0 - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_links_only_soften_and_softer_links_soften_more():
    rng = np.random.default_rng(2)
    P = G_STAR.home + rng.uniform(-15, 15, (20, 3))
    K0 = lumped_stiffness(G_STAR, P, k=K_ACT, unit="cm")
    soft_rods = Links(ARM, tube(0.008, 0.007, 70e9))
    prev = K0
    for links in (Links(ARM), Links(ARM, ROD), soft_rods):
        K = link_stiffness(G_STAR, P, links, k=K_ACT, unit="cm")
        # springs in series: prev - K is positive semi-definite at every point
        assert np.all(np.linalg.eigvalsh(prev - K) >= -1e-9 * np.max(np.abs(K0)))
        prev = K


def test_the_arms_torsion_enters_off_centre():
    # at home a vertical force twists no arm; at a point off the axis the legs' rod forces
    # differ and the arms twist: a lower G lowers the stiffness there, not at home
    lo, hi = rect(0.03, 0.05, 70e9, 2e9), rect(0.03, 0.05, 70e9, 26e9)
    home, off = G_STAR.home, G_STAR.home + [15.0, 10.0, 8.0]
    z = [link_stiffness(G_STAR, home, Links(s, ROD), k=K_ACT, unit="cm")[2, 2] for s in (lo, hi)]
    assert math.isclose(z[0], z[1], rel_tol=1e-12)
    e = [np.linalg.eigvalsh(link_stiffness(G_STAR, off, Links(s, ROD), k=K_ACT, unit="cm"))[0] for s in (lo, hi)]
    assert e[0] < 0.99 * e[1]


def test_sections():
    sq = rect(0.02, 0.02, 1.0, 1.0)
    assert math.isclose(sq.J, 0.1406 * 0.02**4, rel_tol=2e-3)   # Roark: a square's 0.1406 a^4
    strip = rect(0.1, 0.0001, 1.0, 1.0)
    assert math.isclose(strip.J, 0.1 * 0.0001**3 / 3, rel_tol=1e-3)  # a thin strip's w t^3 / 3
    t = tube(0.04, 0.034, 1.0, 1.0)
    assert math.isclose(t.area, math.pi * (0.04**2 - 0.034**2) / 4, rel_tol=1e-15)
    assert math.isclose(solid(0.01, 1.0).I_axis, math.pi * 0.01**4 / 64, rel_tol=1e-15)
    r = rect(0.03, 0.05, 1.0, 1.0)
    assert r.I_axis > r.I_tangent  # taller in the arm's plane: stiffer in it
    assert parse_section("tube:0.04,0.034,70e9,26e9") == tube(0.04, 0.034, 70e9, 26e9)
    assert parse_section("solid:0.01,200e9", need_g=False) == solid(0.01, 200e9)


@pytest.mark.parametrize("text, word", [
    ("tube:0.04,0.05,70e9,26e9", "ID = 0.05 must be smaller than OD = 0.04"),
    ("tube:0.04,0.03,-70e9,26e9", "E = -7e\\+10 must be positive"),
    ("pipe:1,2,3,4", "expected tube:OD,ID,E,G"),
    ("tube:0.04,0.03,70e9", "expected tube:OD,ID,E,G"),
    ("rect:a,b,c,d", "expected numbers"),
])
def test_bad_sections_are_one_line(text, word):
    with pytest.raises(InputError, match=word):
        parse_section(text)


def test_natural_frequencies_are_the_generalised_eigenvalues():
    rng = np.random.default_rng(4)
    P = G_STAR.home + rng.uniform(-10, 10, (5, 3))
    masses = Masses(platform_kg=0.6, payload_kg=0.4, arm_kg=0.5, rod_kg=0.05)
    motor = Motor(inertia_kgm2=1e-4, gear=10)
    K = link_stiffness(G_STAR, P, Links(ARM, ROD), k=K_ACT, unit="cm")
    M = Dynamics(G_STAR, masses, motor, unit="cm").cartesian_mass_matrix(P)
    f = natural_frequencies(K, M)
    for j in range(len(P)):
        lam = scipy.linalg.eigh(K[j], M[j], eigvals_only=True)
        assert np.allclose(f[j], np.sqrt(lam) / (2 * np.pi), rtol=1e-12)
    # with the moving mass alone, f = sqrt(sigma_min(K) / m) / (2 pi)
    f0 = lowest_frequency(G_STAR, P, masses, k=K_ACT, unit="cm")
    K0 = lumped_stiffness(G_STAR, P, k=K_ACT, unit="cm")
    expect = np.sqrt(np.linalg.eigvalsh(K0)[:, 0] / masses.moving_kg) / (2 * np.pi)
    assert np.allclose(f0, expect, rtol=1e-12)
    # the arms' inertia and the links' compliance each lower it
    f1 = lowest_frequency(G_STAR, P, masses, k=K_ACT, unit="cm", motor=motor, arms=True)
    f2 = lowest_frequency(G_STAR, P, masses, k=K_ACT, unit="cm", links=Links(ARM, ROD))
    assert np.all(f1 < f0) and np.all(f2 < f0)


def test_compare_reports_n_per_mm():
    res = compare_stiffness(G_STAR, G_STAR.home, Links(ARM, ROD), k=K_ACT, unit="cm")
    K0 = lumped_stiffness(G_STAR, G_STAR.home, k=K_ACT, unit="cm")
    assert math.isclose(res.min_without, np.linalg.eigvalsh(K0)[0] / 1000, rel_tol=1e-12)
    assert 0 < res.ratio < 1
