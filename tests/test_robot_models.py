"""The models take a robot (deltalib.robot.Robot): the workspace, stiffness, accuracy and
usable-workspace models, the Level 2 error models and Level 2 itself, and the commands
that run them.

* A nominal robot is its drawing: every answer is the Geometry's to the last bit (and so
  is every error it raises).
* The robot path forced on nominal robots (every robot taken as built) agrees with the
  drawing's to 1e-12 relative, over random geometries, on both backends.
* A built robot's answers agree with independent computations: the stiffness with
  k (J J^T)^-1 and the SVD of a Jacobian taken by finite differences of its forward
  kinematics, the geometric errors with the closure equations solved at the eight
  corners by a least-squares solver, the largest error over the input box with dense
  sampling, the workspace with inverse kinematics and with the distance from each platform
  joint to its elbow's circle, Level 2 with the errors at its answer.
* The kernels agree with numpy to 1e-9 on random built robots, and name the same first
  bad point.
* The command line takes built robot files.
"""

from __future__ import annotations

import json
import math
import re
import sys

import numpy as np
import pytest
from helpers import run_cli
from scipy import optimize

from deltalib import Geometry, accuracy, backend, objectives, stiffness, usable, workspace
from deltalib import robot as rb
from deltalib.design import level2, prescribed_points
from deltalib.errors import (AssemblyError, DeltaError, InputError, RangeError,
                             SingularityError, UnreachableError)
from deltalib.kernels.status import ROBOT_STIFFNESS
from deltalib.kinematics import SINGULAR_TOL
from deltalib.objectives import GridPoints
from deltalib.robotfile import load_robot, save_robot

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_robot import G_STAR, built, random_geometry  # noqa: E402

BACKENDS = ("numpy", "numba")
EPS = math.radians(0.1309)
BOX = (40.0, 40.0, 30.0)
TARGETS = (0.175, 0.175, 0.2)
LIMITS = usable.Limits(min_type1=0.05, min_type2=0.05, theta1_range_deg=(-50.0, 70.0),
                       passive_cone_deg=35.0)


def regular_points(model, rng, n=60, spread=0.12, margin=0.02):
    """Random points about ``model``'s home, reachable and away from singularities (by the
    numpy path's measures)."""
    size = float(np.max(np.asarray(rb.as_robot(model).reach)))
    P = model.home + rng.normal(0.0, spread * size, (20 * n, 3))
    ok = rb.ik(rb.as_robot(model), P, invalid="nan", backend="numpy")[1]
    P = P[ok]
    t1, t2 = usable.grid_measures(model, P, backend="numpy")
    P = P[(t1 > margin) & (t2 > margin)]
    assert len(P) >= n, "not enough regular points sampled"
    return P[:n]


def rel(x, y):
    """Largest difference relative to the largest magnitude of the reference."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    assert x.shape == y.shape
    return float(np.max(np.abs(x - y)) / max(float(np.max(np.abs(y))), 1e-300))


def parts(value):
    """A result as a flat list of arrays (tuples, named tuples and dataclasses unpacked)."""
    if isinstance(value, (tuple, list)):
        return [p for v in value for p in parts(v)]
    if hasattr(value, "as_dict") and not isinstance(value, Geometry):
        return parts(list(value.as_dict().values()))
    if isinstance(value, dict):
        return parts(list(value.values()))
    if value is None or isinstance(value, str):
        return [value]
    return [np.asarray(value)]


def outcome(f, *args, **kw):
    """("ok", parts) or the error's (type, message, attributes)."""
    try:
        return ("ok", parts(f(*args, **kw)))
    except DeltaError as exc:
        return (type(exc), str(exc), exc.index, exc.flat_index, exc.kind, exc.leg)


def same(a, b) -> bool:
    if a[0] != "ok" or b[0] != "ok":
        return a == b
    if len(a[1]) != len(b[1]):
        return False
    for x, y in zip(a[1], b[1]):
        if isinstance(x, str) or x is None:
            if x != y:
                return False
        elif not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


@pytest.fixture
def forced(monkeypatch):
    """Every robot taken as built: the robot model's path, also for nominal robots."""
    monkeypatch.setattr(rb.Robot, "is_nominal", property(lambda self: False))


def boundary(model, d=(1.0, 0.3, 0.2)):
    """A point on the boundary of W to the last bit, by bisection from home along ``d``
    with the model's own inside(): the first point outside, where h_i > 0 by rounding
    only, which inverse kinematics reaches (within its tolerance) with the leg stretched
    (a type I singularity)."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    lo, hi = 0.0, 4.0 * float(np.max(rb.as_robot(model).reach))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if workspace.inside(model, model.home + mid * d, backend="numpy") else (lo, mid)
    return model.home + hi * d


# ---------------------------------------------------------------- nominal robot = drawing
def _calls(P, bad, axes):
    """The models' calls, each a function of the model (drawing or robot)."""
    c = P[0]
    dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.6, 0.8, 0]])
    mixed = np.concatenate([P[:5], bad])
    grid = workspace.grid_of_axes(*axes)
    out = {
        "h": lambda m: workspace.h(m, P), "inside": lambda m: workspace.inside(m, mixed),
        "inside strict": lambda m: workspace.inside(m, mixed, strict=True),
        "box_check": lambda m: workspace.box_check(m, BOX),
        "box_check outside": lambda m: workspace.box_check(m, (200.0, 40.0, 30.0), n=7),
        "workspace_field": lambda m: workspace.workspace_field(m, n=9),
        "sample_workspace": lambda m: workspace.sample_workspace(m, n=9),
        "stiffness_matrix": lambda m: stiffness.stiffness_matrix(m, P, k=3.0),
        "stiffness_matrix nan": lambda m: stiffness.stiffness_matrix(m, mixed, invalid="nan"),
        "stiffness_eigenvalues": lambda m: stiffness.stiffness_eigenvalues(m, P),
        "ellipsoid": lambda m: stiffness.ellipsoid(m, c, k=2.0),
        "condition 2": lambda m: accuracy.condition_number(m, P),
        "condition fro": lambda m: accuracy.condition_number(m, mixed, norm="fro", invalid="nan"),
        "inverse_condition": lambda m: accuracy.inverse_condition(m, P),
        "first_order_error": lambda m: accuracy.first_order_error(m, P, EPS),
        "box_maximum": lambda m: accuracy.box_maximum(m, c, EPS, n=4),
        "boundary_distance": lambda m: accuracy.boundary_distance(m, c, dirs),
        "plane_points": lambda m: accuracy.plane_points(m, float(m.home[2]) + 5.0, n=6),
        "ray_points": lambda m: accuracy.ray_points(m, float(m.home[2]), 30.0, n=5),
        "passive_angles": lambda m: usable.passive_angles(m, P),
        "usable_grid": lambda m: usable.usable_grid(m, grid, LIMITS),
        "ray_profile": lambda m: usable.ray_profile(m, m.home, [1.0, 0.2, 0.1], np.linspace(0, 0.9, 5)),
        "input_box_type1": lambda m: usable.input_box_type1(m, c, EPS, n=3),
        "prescribed_points": lambda m: prescribed_points(m, BOX, grid=(3, 3, 2)),
        "objectives": lambda m: objectives.evaluate(("kappa_W", "eta_W", "gci"), m, GridPoints(*axes)),
        "level2": lambda m: level2(m, TARGETS, box=BOX, grid=(6, 6, 4)),
        "level2 first order": lambda m: level2(m, TARGETS, box=BOX, grid=(6, 6, 4), model="first_order"),
        "unreachable": lambda m: stiffness.stiffness_indices(m, mixed, backend="numpy"),
    }
    for b in BACKENDS:
        out.update({
            f"h {b}": lambda m, b=b: workspace.h(m, mixed, backend=b),
            f"stiffness_indices {b}": lambda m, b=b: stiffness.stiffness_indices(m, P, backend=b),
            f"stiffness_indices nan {b}": lambda m, b=b: stiffness.stiffness_indices(
                m, mixed, invalid="nan", backend=b),
            f"workspace_indices {b}": lambda m, b=b: stiffness.workspace_indices(m, P, backend=b),
            f"grid_indices {b}": lambda m, b=b: stiffness.grid_indices(m, *axes, backend=b),
            f"geometric_error {b}": lambda m, b=b: accuracy.geometric_error(m, P, EPS, backend=b),
            f"geometric_error nan {b}": lambda m, b=b: accuracy.geometric_error(
                m, mixed, EPS, invalid="nan", backend=b),
            f"workspace_errors {b}": lambda m, b=b: accuracy.workspace_errors(m, P, EPS, backend=b),
            f"workspace_errors bad {b}": lambda m, b=b: accuracy.workspace_errors(m, mixed, EPS, backend=b),
            f"pose_check {b}": lambda m, b=b: usable.pose_check(m, mixed, LIMITS, backend=b),
            f"grid_measures {b}": lambda m, b=b: usable.grid_measures(m, P, backend=b),
            f"box_usable {b}": lambda m, b=b: usable.box_usable(m, BOX, n=(4, 4, 3), limits=LIMITS,
                                                                backend=b),
            f"level2 {b}": lambda m, b=b: level2(m, TARGETS, box=BOX, grid=(5, 5, 3), backend=b),
        })
    return out


def test_a_nominal_robot_gets_its_drawings_answers_to_the_last_bit():
    rng = np.random.default_rng(40)
    for g in (G_STAR, random_geometry(rng)):
        nominal = rb.Robot.nominal(g)
        P = regular_points(g, rng, 12)
        bad = g.home + np.array([[500.0, 0.0, 0.0], [0.0, 0.0, 1e3]])
        axes = workspace.box_axes(BOX, g.home, (5, 4, 3))
        for name, f in _calls(P, bad, axes).items():
            a, b = outcome(f, g), outcome(f, nominal)
            assert same(a, b), name
        # ... a robot read from a file of the drawing too, and the errors it raises
        assert same(outcome(workspace.box_check, rb.Robot(a=g.a, b=g.b, R=g.R, r=g.r), BOX),
                    outcome(workspace.box_check, g, BOX))
    assert outcome(stiffness.stiffness_indices, G_STAR, bad)[0] is UnreachableError


# ---------------------------------------------------------------- forced robot path = drawing
def test_the_robot_path_on_nominal_robots_agrees_with_the_drawing_to_1e12(forced):
    rng = np.random.default_rng(41)
    for _ in range(4):
        g = random_geometry(rng)
        robot = rb.Robot.nominal(g)
        assert rb.as_built(robot) is robot  # the robot path, forced
        P = regular_points(g, rng, 40)
        eps = rng.uniform(1e-3, 1e-2)
        grid = workspace.box_grid((8.0, 8.0, 6.0), g.home, (5, 4, 3))
        axes = workspace.box_axes((8.0, 8.0, 6.0), g.home, (5, 4, 3))
        for b in BACKENDS:
            for x, y in zip(stiffness.stiffness_indices(robot, P, backend=b),
                            stiffness.stiffness_indices(g, P, backend=b)):
                assert rel(x, y) < 1e-12
            assert rel(stiffness.workspace_indices(robot, grid, backend=b),
                       stiffness.workspace_indices(g, grid, backend=b)) < 1e-12
            assert rel(stiffness.grid_indices(robot, *axes, backend=b),
                       stiffness.grid_indices(g, *axes, backend=b)) < 1e-12
            for x, y in zip(accuracy.geometric_error(robot, P, eps, backend=b),
                            accuracy.geometric_error(g, P, eps, backend=b)):
                assert rel(x, y) < 1e-12
            assert rel(accuracy.workspace_errors(robot, grid, eps, backend=b),
                       accuracy.workspace_errors(g, grid, eps, backend=b)) < 1e-12
            assert rel(workspace.h(robot, P, backend=b), workspace.h(g, P)) < 1e-12
            for x, y in zip(usable.grid_measures(robot, P, backend=b),
                            usable.grid_measures(g, P, backend=b)):
                assert rel(x, y) < 1e-12
            c1, c2 = usable.pose_check(robot, P, LIMITS, backend=b), usable.pose_check(g, P, LIMITS, backend=b)
            for name in ("ok", "reachable", "working", "assembly", "joints"):
                np.testing.assert_array_equal(getattr(c1, name), getattr(c2, name), name)
            assert rel(c1.type1, c2.type1) < 1e-12 and rel(c1.type2, c2.type2) < 1e-12
        assert rel(stiffness.stiffness_matrix(robot, P), stiffness.stiffness_matrix(g, P)) < 1e-12
        assert rel(stiffness.stiffness_eigenvalues(robot, P), stiffness.stiffness_eigenvalues(g, P)) < 1e-12
        assert rel(stiffness.ellipsoid(robot, P[0]).semi_axes, stiffness.ellipsoid(g, P[0]).semi_axes) < 1e-12
        for norm in ("2", "fro"):
            assert rel(accuracy.condition_number(robot, P, norm=norm),
                       accuracy.condition_number(g, P, norm=norm)) < 1e-12
        for x, y in zip(accuracy.first_order_error(robot, P, eps), accuracy.first_order_error(g, P, eps)):
            assert rel(x, y) < 1e-12
        for x, y in zip(accuracy.box_maximum(robot, P[0], eps, n=5), accuracy.box_maximum(g, P[0], eps, n=5)):
            assert rel(x, y) < 1e-9  # the optimiser's end point: its finite differences see rounding
        assert rel(usable.passive_angles(robot, P), usable.passive_angles(g, P)) < 1e-12
        dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.6, 0.8, 0]])
        assert rel(accuracy.boundary_distance(robot, g.home, dirs),
                   accuracy.boundary_distance(g, g.home, dirs)) < 1e-12
        assert rel(workspace.workspace_field(robot, n=7)[1], workspace.workspace_field(g, n=7)[1]) < 1e-12
        c1, c2 = workspace.box_check(robot, BOX), workspace.box_check(g, BOX)
        assert (c1.corners_inside, c1.box_inside) == (c2.corners_inside, c2.box_inside)
        # the worst h_i is the end point of a local search (L-BFGS-B from the worst grid
        # point, stopped by its own tolerance): rounding can send it to the mirror image of
        # the drawing's maximum, which it has found to about 1e-6 of h's scale
        assert abs(c1.worst_h_relative - c2.worst_h_relative) < 1e-5
        for model in ("geometric", "first_order"):
            r1 = level2(robot, TARGETS, box=(8.0, 8.0, 6.0), grid=(6, 6, 4), model=model)
            r2 = level2(g, TARGETS, box=(8.0, 8.0, 6.0), grid=(6, 6, 4), model=model)
            assert r1.axis == r2.axis
            # Brent's roots are found to xtol = 1e-12 rad each
            assert abs(r1.eps_d_rad - r2.eps_d_rad) <= 4e-12


def test_the_forced_path_names_the_same_bad_points_as_the_drawing(forced):
    g = Geometry(a=30, b=70, R=20, r=10)
    robot = rb.Robot.nominal(g)
    rng = np.random.default_rng(42)
    P = regular_points(g, rng, 20)
    P[7] = g.home + [300.0, 0.0, 0.0]
    for f, args in ((stiffness.stiffness_indices, ()), (accuracy.geometric_error, (EPS,)),
                    (stiffness.workspace_indices, ()), (accuracy.workspace_errors, (EPS,))):
        for b in BACKENDS:
            e1 = outcome(f, robot, P, *args, backend=b)
            e2 = outcome(f, g, P, *args, backend=b)
            assert e1[0] is e2[0] is UnreachableError
            assert e1[2:] == e2[2:]  # index, flat index, kind, leg


# ---------------------------------------------------------------- built robots, independently
def _fd_jacobian(robot, theta, h=1e-6):
    """dP/dtheta by central differences of the robot's forward kinematics, (n, 3, 3)."""
    cols = []
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        cols.append((rb.fk(robot, theta + step, backend="numpy")
                     - rb.fk(robot, theta - step, backend="numpy")) / (2 * h))
    return np.stack(cols, axis=-1)


def test_a_built_robots_stiffness_is_k_over_J_J_T_with_J_by_finite_differences():
    rng = np.random.default_rng(43)
    k = 2.5
    for _ in range(4):
        robot = built(rng, scale=2.0)
        P = regular_points(robot, rng, 30)
        theta = rb.ik(robot, P, backend="numpy")
        J = _fd_jacobian(robot, theta)
        assert rel(rb.jacobian(robot, P, backend="numpy"), J) < 1e-7
        K = k * np.linalg.inv(J @ J.swapaxes(-1, -2))
        sv = np.linalg.svd(J, compute_uv=False)
        kappa, eta = sv[:, 0] ** 2 / k, (sv[:, -1] / sv[:, 0]) ** 2
        assert rel(stiffness.stiffness_matrix(robot, P, k=k), K) < 1e-7
        assert rel(stiffness.stiffness_eigenvalues(robot, P, k=k), np.linalg.eigvalsh(K)) < 1e-7
        assert rel(stiffness.ellipsoid(robot, P[3], k=k).semi_axes, np.linalg.eigvalsh(K[3])) < 1e-7
        for b in BACKENDS:
            got = stiffness.stiffness_indices(robot, P, k=k, backend=b)
            assert rel(got[0], kappa) < 1e-7 and rel(got[1], eta) < 1e-7
            kw, ew = stiffness.workspace_indices(robot, P, k=k, backend=b)
            assert abs(kw / kappa.max() - 1) < 1e-7 and abs(ew / eta.min() - 1) < 1e-7
        # the condition number of J (the Jacobian error model) from the same SVD
        assert rel(accuracy.condition_number(robot, P), sv[:, 0] / sv[:, -1]) < 1e-7
        # and the first-order errors, eps sum_j |J_ij|
        fo = accuracy.first_order_error(robot, P, EPS)
        assert rel(np.stack([fo.dx, fo.dy, fo.dz], -1), EPS * np.abs(J).sum(-1)) < 1e-7
        # the grid figures are the point figures over the grid's points
        axes = workspace.box_axes((10.0, 8.0, 6.0), robot.home, (6, 5, 4))
        pts = workspace.grid_of_axes(*axes).reshape(-1, 3)
        ref = stiffness.workspace_indices(robot, pts, backend="numpy")
        for b in BACKENDS:
            assert rel(stiffness.grid_indices(robot, *axes, backend=b), ref) < 1e-12


def _closure_corner(robot, theta, P0):
    """The pose at commanded angles theta nearest P0: the three leg closures
    |P + c_i - B_i| = b_i solved by least squares from P0 (no sphere construction)."""
    L = robot.legs
    true = theta + robot.theta0
    B = L.A + L.a[:, None] * (np.cos(true)[:, None] * L.u + np.sin(true)[:, None] * L.w)
    sol = optimize.least_squares(lambda x: np.linalg.norm(x + L.c - B, axis=1) - robot.b, P0,
                                 xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.max(np.abs(sol.fun)) < 1e-10
    return sol.x


def test_a_built_robots_geometric_errors_are_its_closures_at_the_eight_corners():
    rng = np.random.default_rng(44)
    for _ in range(3):
        robot = built(rng, scale=2.0)
        P = regular_points(robot, rng, 8)
        eps = rng.uniform(5e-4, 5e-3)
        theta0 = rb.ik(robot, P, backend="numpy")
        ref = []
        for p, t in zip(P, theta0):
            d = np.array([_closure_corner(robot, t + eps * s, p) - p for s in accuracy.CORNERS])
            ref.append([*np.abs(d).max(axis=0), np.linalg.norm(d, axis=1).max()])
        ref = np.array(ref)
        for b in BACKENDS:
            got = accuracy.geometric_error(robot, P, eps, backend=b)
            assert rel(np.stack(got, -1), ref) < 1e-9
            assert rel(accuracy.workspace_errors(robot, P, eps, backend=b), ref.max(axis=0)) < 1e-9
        # first order: the same errors as eps -> 0
        small = 1e-6
        geo = accuracy.geometric_error(robot, P, small, backend="numpy")
        fo = accuracy.first_order_error(robot, P, small)
        assert rel(np.stack(fo, -1), np.stack(geo, -1)) < 1e-4


def test_the_largest_error_over_a_built_robots_input_box_bounds_dense_sampling():
    rng = np.random.default_rng(45)
    robot = built(rng, scale=2.0)
    s = np.linspace(-1.0, 1.0, 21)
    box = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    for p in regular_points(robot, rng, 4):
        eps = 0.02
        theta0 = rb.ik(robot, p, backend="numpy")
        Pc = rb.fk(robot, theta0 + eps * box, reference=p, backend="numpy")
        d = Pc - p
        dense = np.array([*np.abs(d).max(axis=0), np.linalg.norm(d, axis=1).max()])
        top = np.array(accuracy.box_maximum(robot, p, eps))
        corners = np.array(accuracy.geometric_error(robot, p, eps, backend="numpy"))
        assert np.all(top >= dense * (1 - 1e-12)) and np.all(top >= corners * (1 - 1e-12))
        # the sampled maximum is within the grid's resolution of the search's
        assert np.all(top <= dense * (1 + 1e-3))


def _circle_test(robot, P, n=4001):
    """Leg by leg, whether C_i is within b_i of some point of its elbow's circle, by the
    distances from C_i to n points of the circle: (reachable (m, 3), margin (m, 3)) with
    margin the distance of b_i from the nearer end of [min, max] distance."""
    L = robot.legs
    t = np.linspace(0.0, 2 * np.pi, n)
    out, margin = [], []
    for i in range(3):
        B = L.A[i] + L.a[i] * (np.cos(t)[:, None] * L.u[i] + np.sin(t)[:, None] * L.w[i])
        dist = np.linalg.norm(P[:, None, :] + L.c[i] - B[None], axis=-1)
        lo, hi = dist.min(axis=1), dist.max(axis=1)
        out.append((lo <= L.b[i]) & (L.b[i] <= hi))
        margin.append(np.minimum(np.abs(L.b[i] - lo), np.abs(hi - L.b[i])))
    return np.stack(out, -1), np.stack(margin, -1)


def test_a_built_robots_workspace_is_where_each_platform_joint_meets_its_elbows_circle():
    rng = np.random.default_rng(46)
    for _ in range(3):
        robot = built(rng, scale=3.0)
        P = robot.home + rng.normal(0.0, 45.0, (300, 3))
        reach, margin = _circle_test(robot, P)
        clear = np.all(margin > 1e-3, axis=-1)  # the sampled circle decides these
        valid = rb.ik(robot, P, invalid="nan", backend="numpy")[1]
        assert 200 < clear.sum() and 0 < valid.sum() < len(P)
        np.testing.assert_array_equal(valid[clear], reach.all(-1)[clear])
        for b in BACKENDS:
            hv = workspace.h(robot, P, backend=b)
            np.testing.assert_array_equal((hv <= 0.0)[clear], reach[clear])
            np.testing.assert_array_equal(workspace.inside(robot, P, backend=b)[clear],
                                          reach.all(-1)[clear])
        # h_i is G^2 - E^2 - F^2 of the leg's closure, written from its frames here
        L = robot.legs
        d = P[:, None, :] + L.c - L.A
        E = 2 * L.a * np.einsum("nik,ik->ni", d, L.u)
        F = 2 * L.a * np.einsum("nik,ik->ni", d, L.w)
        G = np.einsum("nik,nik->ni", d, d) + L.a ** 2 - L.b ** 2
        assert rel(workspace.h(robot, P), G ** 2 - E ** 2 - F ** 2) < 1e-12
        # the field's zero level set is the boundary of W
        pts, field = workspace.workspace_field(robot, n=11)
        ok = rb.ik(robot, pts, invalid="nan", backend="numpy")[1]
        hv = workspace.h(robot, pts)
        sure = np.min(np.abs(hv), axis=-1) > 1e-9 * robot.reach ** 4
        np.testing.assert_array_equal((field <= 0)[sure], ok[sure])


def test_a_built_robots_box_check_agrees_with_inverse_kinematics_over_the_box():
    rng = np.random.default_rng(47)
    robot = built(rng, scale=2.0)
    for size, inside_expected in ((BOX, True), ((160.0, 40.0, 30.0), False)):
        res = workspace.box_check(robot, size)
        grid = workspace.box_grid(size, robot.home, 25).reshape(-1, 3)
        all_reach = bool(rb.ik(robot, grid, invalid="nan", backend="numpy")[1].all())
        assert res.box_inside is all_reach is inside_expected
        corners = workspace.box_corners(size, robot.home)
        assert res.corners_inside is bool(rb.ik(robot, corners, invalid="nan")[1].all())
        if not inside_expected:
            assert not rb.ik(robot, res.outside_point, invalid="nan")[1]
            lo, hi = robot.home - np.array(size) / 2, robot.home + np.array(size) / 2
            assert np.all(res.outside_point >= lo - 1e-9) and np.all(res.outside_point <= hi + 1e-9)
            assert res.worst_h > 0 and res.worst_h_relative > 0
        else:
            assert res.outside_point is None and res.worst_h < 0 and res.worst_h_relative < 0


def test_level2_of_a_built_robot_meets_its_target_at_its_answer():
    rng = np.random.default_rng(48)
    robot = built(rng)
    grid = (8, 8, 6)
    pts = prescribed_points(robot, BOX, grid=grid)
    np.testing.assert_allclose(pts.reshape(grid + (3,)).mean(axis=(0, 1, 2)), robot.home, atol=1e-12)
    answers = {b: level2(robot, TARGETS, box=BOX, grid=grid, backend=b) for b in BACKENDS}
    assert abs(answers["numba"].eps_d_rad / answers["numpy"].eps_d_rad - 1) < 1e-9
    res = answers["numpy"]
    i = "xyz".index(res.axis)
    errors = accuracy.workspace_errors(robot, pts, res.eps_d_rad, backend="numpy")
    assert abs(errors[i] / TARGETS[i] - 1) < 1e-8
    # the map of the errors at eps_d, point by point, has the same largest value
    per_point = accuracy.geometric_error(robot, pts, res.eps_d_rad, backend="numpy")
    assert abs(per_point[i].max() / TARGETS[i] - 1) < 1e-8
    fo = level2(robot, TARGETS, box=BOX, grid=grid, model="first_order")
    J = rb.jacobian(robot, pts, backend="numpy")
    s = np.abs(J).sum(-1).max(axis=0)
    assert abs(fo.eps_d_rad - min(t / v for t, v in zip(TARGETS, s))) < 1e-12


def test_a_built_robots_passive_angles_turn_with_the_arm_about_its_own_axis():
    rng = np.random.default_rng(49)
    robot = built(rng, scale=3.0)
    P = regular_points(robot, rng, 30)
    ang = usable.passive_angles(robot, P)
    # rebuilt here with rotation matrices about each leg's actuator axis (Rodrigues)
    L = robot.legs
    theta = rb.ik(robot, P)
    th0 = rb.ik(robot, robot.home)
    n, _ = rb.jacobian_factors(robot, P, theta)
    n0, _ = rb.jacobian_factors(robot, robot.home, th0)
    ref = np.empty_like(ang)
    for i in range(3):
        k = L.axis[i]
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        for m, d in enumerate(theta[:, i] - th0[i]):
            # the arm turns from u towards w: about -axis when (u, axis, w) is right-handed
            sign = np.sign(np.dot(np.cross(L.u[i], L.axis[i]), L.w[i]))
            Rm = np.eye(3) + np.sin(-sign * d) * K + (1 - np.cos(d)) * K @ K
            elbow = Rm @ n0[i]
            ref[m, i] = max(np.degrees(np.arccos(np.clip(n[m, i] @ n0[i], -1, 1))),
                            np.degrees(np.arccos(np.clip(n[m, i] @ elbow, -1, 1))))
    assert np.max(np.abs(ang - ref)) < 1e-9


# ---------------------------------------------------------------- kernels against numpy
def test_the_kernels_agree_with_numpy_on_built_robots():
    rng = np.random.default_rng(50)
    for _ in range(4):
        robot = built(rng, scale=3.0)
        P = regular_points(robot, rng, 300, spread=0.2)
        far = robot.home + rng.normal(0.0, 80.0, (200, 3))
        mixed = np.concatenate([P, far])
        eps = rng.uniform(1e-4, 1e-2)
        got = {b: stiffness.stiffness_indices(robot, mixed, invalid="nan", backend=b) for b in BACKENDS}
        np.testing.assert_array_equal(got["numpy"][2], got["numba"][2])
        ok = got["numpy"][2]
        assert 300 <= ok.sum() < len(mixed)
        for x, y in zip(got["numba"][:2], got["numpy"][:2]):
            assert rel(x[ok], y[ok]) < 1e-9
        err = {b: accuracy.geometric_error(robot, mixed, eps, invalid="nan", backend=b) for b in BACKENDS}
        np.testing.assert_array_equal(err["numpy"][1], err["numba"][1])
        ok = err["numpy"][1]
        for x, y in zip(err["numba"][0], err["numpy"][0]):
            assert rel(x[ok], y[ok]) < 1e-9
        assert rel(stiffness.workspace_indices(robot, P, backend="numba"),
                   stiffness.workspace_indices(robot, P, backend="numpy")) < 1e-9
        assert rel(accuracy.workspace_errors(robot, P, eps, backend="numba"),
                   accuracy.workspace_errors(robot, P, eps, backend="numpy")) < 1e-9
        assert rel(workspace.h(robot, mixed, backend="numba"), workspace.h(robot, mixed, backend="numpy")) < 1e-12
        for x, y in zip(usable.grid_measures(robot, P, backend="numba"),
                        usable.grid_measures(robot, P, backend="numpy")):
            assert rel(x, y) < 1e-9
        c1, c2 = (usable.pose_check(robot, mixed, LIMITS, backend=b) for b in BACKENDS)
        for name in ("ok", "reachable", "working", "assembly", "joints"):
            np.testing.assert_array_equal(getattr(c1, name), getattr(c2, name), name)
        assert 0 < c1.ok.sum() < c1.reachable.sum()  # the limits bite, but not everywhere
        r = c1.reachable
        assert rel(c1.type1[r], c2.type1[r]) < 1e-9 and rel(c1.type2[r], c2.type2[r]) < 1e-9
        u1, u2 = (usable.box_usable(robot, BOX, n=(7, 7, 5), limits=LIMITS, backend=b) for b in BACKENDS)
        assert (u1.usable, u1.in_w, u1.reason) == (u2.usable, u2.in_w, u2.reason)
        assert abs(u1.min_type1 / u2.min_type1 - 1) < 1e-9
        # a grid of a built robot is evaluated in full: it has no mirror symmetry
        grid = workspace.box_grid((40.0, 40.0, 30.0), [0.0, 0.0, robot.home[2]], (6, 6, 4))
        drivers = backend.kernels()
        assert drivers.reduce_robot(ROBOT_STIFFNESS, grid, rb.leg_table(robot), 1.0).evaluated == grid.size // 3
        assert drivers.mirror_rows(grid, G_STAR.a, G_STAR.b, G_STAR.R, G_STAR.r) < grid.size // 3
        assert rel(stiffness.workspace_indices(robot, grid, backend="numba"),
                   stiffness.workspace_indices(robot, grid.reshape(-1, 3)[::-1], backend="numpy")) < 1e-9


_MEASURE = re.compile(r"\(measure [^ ]+ <= ")


def _same_error(f, *args, **kw):
    """Both backends raise the same error (type, message, attributes); at a singular point
    the measure is rounding noise and only its being below the tolerance is compared."""
    errors = []
    for b in BACKENDS:
        try:
            f(*args, backend=b, **kw)
        except DeltaError as exc:
            errors.append(exc)
        else:
            raise AssertionError(f"{f.__name__} on {b} raised nothing")
    a, c = errors
    assert type(a) is type(c)
    if isinstance(a, SingularityError):
        assert _MEASURE.sub("#", str(a)) == _MEASURE.sub("#", str(c))
        assert a.measure <= SINGULAR_TOL and c.measure <= SINGULAR_TOL
    else:
        assert str(a) == str(c)
    for name in ("index", "flat_index", "kind", "leg"):
        assert getattr(a, name) == getattr(c, name), name
    np.testing.assert_array_equal(a.point, c.point)
    return type(a), a


def _non_assembling(robot, eps):
    """A regular, reachable point at which a corner of theta_0 +/- eps cannot assemble."""
    edge = boundary(robot)
    d = (edge - robot.home) / np.linalg.norm(edge - robot.home)
    for s in np.linspace(0.0, 30.0, 600):
        P = edge - s * d
        try:
            stiffness.stiffness_indices(robot, P, backend="numpy")
            accuracy.geometric_error(robot, P, eps, backend="numpy")
        except AssemblyError:
            return P
        except DeltaError:
            continue
    raise AssertionError("no non-assembling corner found")


def test_bad_points_of_built_robots_are_named_the_same_on_both_backends():
    rng = np.random.default_rng(51)
    robot = built(rng)
    good = regular_points(robot, rng, 20)
    edge = boundary(robot)
    outside = robot.home + 1.05 * (edge - robot.home)
    for bad, kind in ((edge, SingularityError), (outside, UnreachableError),
                      (np.array([np.nan, 0.0, 70.0]), InputError)):
        for shape in ((20, 3), (4, 5, 3)):
            P = good.copy()
            P[13] = bad
            P = P.reshape(shape)
            for f, args in ((stiffness.stiffness_indices, ()), (accuracy.geometric_error, (EPS,)),
                            (stiffness.workspace_indices, ()), (accuracy.workspace_errors, (EPS,)),
                            (usable.grid_measures, ())):
                if kind is SingularityError and f is usable.grid_measures:
                    continue  # the measures of a singular pose are answers, not errors
                got, exc = _same_error(f, robot, P, *args)
                assert got is kind, (f.__name__, kind)
                index = tuple(int(i) for i in np.unravel_index(13, shape[:-1]))
                assert exc.flat_index == 13 and exc.index == index
                # the reductions over a point set name the flat index, the maps the n-d one
                flat = f in (stiffness.workspace_indices, accuracy.workspace_errors)
                assert f"at index {(13,) if flat else index}" in str(exc)
    # a point too far for the arithmetic (beyond 2^120 times the robot's size) is refused
    # with its index, as for a drawing, by the maps and the reductions
    P = good.copy()
    P[9] = [0.0, 1e60, 0.0]
    for f, args in ((stiffness.stiffness_indices, ()), (accuracy.geometric_error, (EPS,)),
                    (stiffness.workspace_indices, ()), (accuracy.workspace_errors, (EPS,))):
        got, exc = _same_error(f, robot, P, *args)
        assert got is RangeError and exc.flat_index == 9, f.__name__
    with pytest.raises(RangeError, match=r"index \(9,\)"):
        workspace.h(robot, P)
    # unreachable before singular, wherever they sit
    P = good.copy()
    P[3], P[15] = edge, outside
    for f, args in ((stiffness.stiffness_indices, ()), (accuracy.workspace_errors, (EPS,))):
        got, exc = _same_error(f, robot, P, *args)
        assert got is UnreachableError and exc.flat_index == 15 and "built robot" in str(exc)
    # a corner of the input box that cannot close (a robot of shorter rods, a large eps)
    eps = 0.35
    robot = built(rng, g=Geometry(a=30, b=70, R=20, r=10))
    bad = _non_assembling(robot, eps)
    P = regular_points(robot, rng, 10)
    P[6] = bad
    for f in (accuracy.geometric_error, accuracy.workspace_errors):
        got, exc = _same_error(f, robot, P, eps)
        assert got is AssemblyError and exc.flat_index == 6
    # a grid's axes reaching outside W name the grid point
    axes = workspace.box_axes((150.0, 40.0, 30.0), robot.home, (7, 3, 3))
    got, exc = _same_error(stiffness.grid_indices, robot, *axes)
    assert got is UnreachableError and len(exc.index) == 3


# ---------------------------------------------------------------- the command line
ROBOT_FILE = '''[robot]
unit = "cm"
a = 39.9863
b = [79.9235, 79.93, 79.92]
R = 10.0166
r = 9.9834
theta0_deg = [0.12, -0.05, 0.0]
h = [0.02, 0.0, -0.01]
tilt_radial_deg = [0.1, 0.0, -0.05]
psi_deg = [0.05, 120.0, 240.0]
'''
G_ARGS = ["--a", "39.9863", "--b", "79.9235", "--R", "10.0166", "--r", "9.9834"]
COMMANDS = [["ik", "--point", "1,2,70"], ["fk", "--theta-deg", "1,2,3"],
            ["workspace", "--box", "40,40,30"], ["workspace", "--box", "200,40,30"],
            ["stiffness", "--point", "1,2,70", "--k", "3"],
            ["error", "--point", "1,2,70", "--eps-deg", "0.1309"],
            ["level2", "--box", "40,40,30", "--accuracy", "0.175,0.175,0.2", "--grid", "8,8,6"]]


def test_the_commands_take_a_built_robot_file(tmp_path):
    path = tmp_path / "built.toml"
    path.write_text(ROBOT_FILE)
    robot = load_robot(path)
    assert not robot.is_nominal
    outs = {}
    for args in COMMANDS:
        res = run_cli(*args, "--robot", str(path), "--json")
        assert res.returncode == 0, (args, res.stderr)
        drawing = run_cli(*args, *G_ARGS, "--json")
        assert drawing.returncode == 0
        out, ref = json.loads(res.stdout), json.loads(drawing.stdout)
        assert set(out) == set(ref), args  # the same keys
        assert out != ref or args[0] == "workspace", args  # ... and the built robot's numbers
        outs[" ".join(args[:3])] = out
    # the library's answers for the robot, printed
    np.testing.assert_allclose(outs["ik --point 1,2,70"]["theta_deg"], np.degrees(rb.ik(robot, [1, 2, 70])),
                               rtol=1e-15)
    np.testing.assert_allclose(outs["fk --theta-deg 1,2,3"]["point"], rb.fk(robot, np.radians([1, 2, 3])),
                               rtol=1e-15)
    box = workspace.box_check(robot, (200.0, 40.0, 30.0))
    assert outs["workspace --box 200,40,30"]["box_inside"] is False and not box.box_inside
    np.testing.assert_allclose(outs["workspace --box 200,40,30"]["outside_point"], box.outside_point)
    assert outs["workspace --box 40,40,30"]["box_inside"] is True
    kappa, eta = stiffness.stiffness_indices(robot, [1, 2, 70], k=3.0)
    assert outs["stiffness --point 1,2,70"] == {"stiffness_index": float(kappa), "condition_index": float(eta)}
    e = accuracy.geometric_error(robot, [1, 2, 70], math.radians(0.1309))
    assert outs["error --point 1,2,70"] == {k: float(getattr(e, k)) for k in ("dx", "dy", "dz", "overall")}
    l2 = level2(robot, TARGETS, box=BOX, grid=(8, 8, 6))
    assert outs["level2 --box 40,40,30"] == json.loads(json.dumps(l2.as_dict()))


def test_a_nominal_robot_file_prints_what_the_drawing_prints(tmp_path):
    path = tmp_path / "nominal.toml"
    save_robot(rb.Robot.nominal(G_STAR, unit="cm"), path)
    for args in COMMANDS[2:]:
        by_file = run_cli(*args, "--robot", str(path), "--json")
        by_drawing = run_cli(*args, *G_ARGS, "--json")
        assert by_file.returncode == 0 and by_file.stdout == by_drawing.stdout, args


def test_a_bad_point_of_a_built_robot_is_one_line_on_the_command_line(tmp_path):
    path = tmp_path / "built.toml"
    path.write_text(ROBOT_FILE)
    for args in (["stiffness", "--point", "100,2,70"], ["error", "--point", "100,2,70", "--eps-deg", "0.1"],
                 ["level2", "--box", "400,40,30", "--accuracy", "0.175,0.175,0.2", "--grid", "5,5,4"]):
        res = run_cli(*args, "--robot", str(path))
        assert res.returncode == 2 and not res.stdout, args
        assert len(res.stderr.strip().splitlines()) == 1 and "built robot" in res.stderr, res.stderr
        assert "outside the workspace" in res.stderr
