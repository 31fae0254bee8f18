"""Calibration (deltalib.calibration): identification against independent computations
(finite-difference Jacobians and their rank, null spaces built from the geometry), the
estimate against the truth of simulated robots, plans against random poses, Klipper's
method against its own model re-derived here, and every refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib import Geometry, InputError
from deltalib import calibration as cal
from deltalib import robot as rb
from deltalib.calibration import identify as idf
from deltalib.calibration import klipper as kl
from deltalib.calibration import plan as pl

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
NOMINAL = rb.Robot.nominal(G_STAR, unit="cm")
BOX = (40.0, 40.0, 30.0)
#: Tolerances of the simulated robots (cm, radians): every parameter deviates.
TOL = (0.01, math.radians(0.01), math.radians(0.05))
NOISE = 0.001  # cm per axis


def built(seed):
    return cal.built_robot(NOMINAL, *TOL, seed=seed)


def size(robot):
    """The robot's size: its largest mean length (the calibration's scaling length)."""
    return max(float(np.mean(getattr(robot, p))) for p in ("a", "b", "R", "r"))


def fd_jacobian(robot, theta, coords=(0, 1, 2), h=1e-6):
    """d(measured coordinates)/dq by central differences of fk, in scaled units (a
    length parameter moved by h times the robot's size, an angle by h radians)."""
    L = size(robot)
    q = robot.vector()
    cols = []
    for j, name in enumerate(rb.NAMES):
        step = h if name.rsplit("_", 1)[0] in rb.ANGLES else h * L
        e = np.zeros(rb.N_PARAMETERS)
        e[j] = step
        d = (rb.fk(rb.Robot.from_vector(q + e), theta) - rb.fk(rb.Robot.from_vector(q - e), theta)) / (2 * h * L)
        cols.append(d[:, list(coords)].ravel())
    return np.array(cols).T


def fd_rank(J, rtol=1e-6):
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > rtol * s[0]))


def constructed_null_space(robot, z_only):
    """Directions of the 33 parameters that change no measured coordinate, built from the
    geometry (not from any Jacobian): per leg the base and platform joints moved together
    radially, vertically, tangentially (the axis kept); for z alone also the whole robot
    moved along x, y and turned about z."""
    vecs = []
    v = robot._values
    for i in range(3):
        for d in ([math.cos(v["phi"][i]), math.sin(v["phi"][i]), 0.0], [0.0, 0.0, 1.0],
                  [-math.sin(v["phi"][i]), math.cos(v["phi"][i]), 0.0]):
            vecs.append(move_joint_pair(robot, i, np.array(d)))
    if z_only:
        for d in ([1.0, 0, 0], [0, 1.0, 0]):
            vecs.append(sum(move_joint_pair(robot, i, np.array(d), platform=False) for i in range(3)))
        turn = np.zeros(rb.N_PARAMETERS)
        for i in range(3):
            turn[rb.NAMES.index(f"phi_{i + 1}")] = 1.0
            turn[rb.NAMES.index(f"psi_{i + 1}")] = 1.0
        vecs.append(turn)
    return np.array(vecs).T


def move_joint_pair(robot, i, d, platform=True):
    """Parameters' change for moving A_i (and, with ``platform``, C_i) by d, the axis kept."""
    v = robot._values
    out = np.zeros(rb.N_PARAMETERS)
    k = {p: rb.NAMES.index(f"{p}_{i + 1}") for p in rb.PARAMETERS}
    phi, psi = v["phi"][i], v["psi"][i]
    out[k["R"]] = d @ [math.cos(phi), math.sin(phi), 0.0]
    out[k["phi"]] = d @ [-math.sin(phi), math.cos(phi), 0.0] / v["R"][i]
    out[k["tilt_vertical"]] = -out[k["phi"]]
    out[k["h"]] = d[2]
    if platform:
        out[k["r"]] = d @ [math.cos(psi), math.sin(psi), 0.0]
        out[k["psi"]] = d @ [-math.sin(psi), math.cos(psi), 0.0] / v["r"][i]
        out[k["hp"]] = d[2]
    return out


def scaled(vec, robot):
    L = size(robot)
    f = np.array([1.0 if n.rsplit("_", 1)[0] in rb.ANGLES else L for n in rb.NAMES])
    return vec / f[:, None] if vec.ndim == 2 else vec / f


# ------------------------------------------------------------------ identifiability
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("z_only", [False, True])
def test_the_rank_is_the_number_of_combinations_a_finite_difference_jacobian_sees(seed, z_only):
    robot = built(seed)
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=10 + seed)
    data = cal.simulate(robot, theta, noise=NOISE, seed=seed, z_only=z_only)
    ident = cal.identifiability(robot, data)
    J = fd_jacobian(robot, theta, coords=(2,) if z_only else (0, 1, 2))
    N = scaled(constructed_null_space(robot, z_only), robot)
    N /= np.linalg.norm(N, axis=0)
    # the constructed directions are independent, and the data do not see them
    assert np.linalg.matrix_rank(N, tol=1e-8) == N.shape[1]
    assert np.max(np.abs(J @ N)) < 1e-7 * np.max(np.abs(J))
    # and nothing else is unseen: rank + their number = 33
    assert fd_rank(J) == rb.N_PARAMETERS - N.shape[1]
    assert ident.rank == fd_rank(J) == (21 if z_only else 24)
    # the null space the calibration reports spans the constructed one
    P = ident.null_space @ ident.null_space.T
    assert np.max(np.abs(P @ N - N)) < 1e-6


def test_planar_z_data_see_fewer_combinations_than_z_in_space_and_the_rank_says_so():
    """Heights probed on one plane: the rank is computed, not assumed (here lower than 21)."""
    robot = built(3)
    xy = np.random.default_rng(3).uniform(-19, 19, (60, 2))
    bed = NOMINAL.home[2] + BOX[2] / 2
    data = cal.probe_bed(robot, NOMINAL, xy, bed, noise=NOISE, seed=3)
    ident = cal.identifiability(NOMINAL, data)
    J = fd_jacobian(NOMINAL, data.theta, coords=(2,))
    assert ident.rank == fd_rank(J) < 21


def test_the_fixed_parameters_leave_a_full_rank_set_and_prefer_the_base_side():
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=4)
    ident = cal.identifiability(NOMINAL, cal.simulate(NOMINAL, theta))
    assert sorted(ident.fixed) == sorted(f"{p}_{i}" for p in ("r", "psi", "hp") for i in (1, 2, 3))
    J = fd_jacobian(NOMINAL, theta)
    assert np.linalg.matrix_rank(J[:, ident.identified], tol=1e-6 * np.abs(J).max()) == 24


def test_the_unseen_combinations_are_named_in_words():
    robot = built(5)
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=5)
    full = cal.identifiability(robot, cal.simulate(robot, theta))
    assert len(full.unidentifiable) == 9
    for i in (1, 2, 3):
        for how in ("radially", "vertically", "tangentially"):
            assert sum(f"leg {i}:" in w and how in w for w in full.unidentifiable) == 1
    z = cal.identifiability(robot, cal.simulate(robot, theta, z_only=True))
    assert len(z.unidentifiable) == 12
    text = " ".join(z.unidentifiable)
    for words in ("moved along x", "moved along y", "turned about the z axis"):
        assert words in text
    # every motion the words name is unseen by a finite-difference Jacobian
    J = fd_jacobian(robot, theta, coords=(2,))
    vocabulary = dict(idf.motion_vocabulary(robot))
    for words in z.unidentifiable:
        v = scaled(vocabulary[words.split(" (changes")[0]], robot)
        assert np.linalg.norm(J @ v) < 1e-6 * np.abs(J).max() * np.linalg.norm(v), words


def test_observability_indices_follow_their_definitions():
    theta = cal.poses_in_box(NOMINAL, 40, BOX, seed=6)
    data = cal.simulate(NOMINAL, theta)
    ident = cal.identifiability(NOMINAL, data)
    J = cal.identification_jacobian(NOMINAL, data)
    sc = cal.scaling_of(NOMINAL)
    Js = (J * sc.factors / sc.length)[:, ident.identified]
    ev = np.linalg.eigvalsh(Js.T @ Js)        # squares of the singular values
    L = len(ev)
    o = ident.observability
    assert o["O1"] == pytest.approx(np.prod(ev) ** (1 / (2 * L)) / math.sqrt(40), rel=1e-8)
    assert o["O2"] == pytest.approx(math.sqrt(ev[0] / ev[-1]), rel=1e-6)
    assert o["O3"] == pytest.approx(math.sqrt(ev[0]), rel=1e-6)
    assert o["O4"] == pytest.approx(ev[0] / math.sqrt(ev[-1]), rel=1e-6)
    assert ident.condition_number == pytest.approx(1 / o["O2"], rel=1e-9)


# ------------------------------------------------------------------ estimation
def invariants(robot, z_only):
    """What the measurements can determine, as functions of the 33 parameters: per leg
    D = A - c, the axis direction, a, theta0, b (24); for z alone, those that do not
    change when the whole robot moves in x, y or turns about z."""
    L = robot.legs
    D = L.A - L.c
    out = []
    for i in range(3):
        out += [float(L.a[i]), float(L.theta0[i]), float(L.b[i]),
                float(robot.tilt_radial[i])]
        if not z_only:
            out += list(D[i]) + [float(robot.phi[i] + robot.tilt_vertical[i])]
        else:
            out.append(float(D[i, 2]))
    if z_only:
        for i, j in ((0, 1), (1, 2), (2, 0)):
            out.append(float(np.linalg.norm(D[i, :2] - D[j, :2])))
        ref = math.atan2(*(D[1, :2] - D[0, :2])[::-1])
        for i in range(3):
            out.append(float(robot.phi[i] + robot.tilt_vertical[i] - ref))
    return np.array(out)


def invariant_std(result, z_only, h=1e-7):
    q = result.robot.vector()
    base = invariants(result.robot, z_only)
    G = np.zeros((len(base), rb.N_PARAMETERS))
    for j in range(rb.N_PARAMETERS):
        e = np.zeros(rb.N_PARAMETERS)
        e[j] = h
        G[:, j] = (invariants(rb.Robot.from_vector(q + e), z_only)
                   - invariants(rb.Robot.from_vector(q - e), z_only)) / (2 * h)
    return np.sqrt(np.einsum("ij,jk,ik->i", G, result.covariance, G))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("z_only", [False, True])
def test_a_calibration_recovers_what_the_data_see_within_four_standard_errors(seed, z_only):
    true = built(seed)
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=20 + seed)
    data = cal.simulate(true, theta, noise=NOISE, seed=seed, z_only=z_only)
    folds = 5 if seed == 0 else 0   # the validation once per kind of data (it refits 5 times)
    result = cal.calibrate(NOMINAL, data, folds=folds, seed=seed)
    assert result.identifiability.rank == (21 if z_only else 24)
    # held-out poses (not among the 60), measured with the same noise
    fresh = cal.poses_in_box(NOMINAL, 200, BOX, seed=1000 + seed)
    held = cal.simulate(true, fresh, noise=NOISE, seed=2000 + seed, z_only=z_only)
    r = cal.predict_errors(result.robot, held)
    assert math.sqrt(np.mean(r**2)) <= 1.5 * NOISE
    # and every identifiable combination within 4 standard errors of the truth
    est, ref = invariants(result.robot, z_only), invariants(true, z_only)
    std = invariant_std(result, z_only)
    assert np.all(std > 0)
    assert np.all(np.abs(est - ref) <= 4 * std), np.max(np.abs(est - ref) / std)
    # the report's numbers
    assert result.rms_after < result.rms_before
    if folds:
        v = result.validation
        assert v["folds"] == 5 and sum(v["fold_poses"]) == 60
        assert result.rms_after < v["rms"] < 2.0 * NOISE   # held out: worse than the fit, not much
    assert result.residual_std == pytest.approx(NOISE, rel=0.35)


def test_noise_free_data_give_the_true_robot_to_rounding():
    true = built(7)
    theta = cal.poses_in_box(NOMINAL, 40, BOX, seed=7)
    result = cal.calibrate(NOMINAL, cal.simulate(true, theta), folds=0)
    assert np.max(np.abs(invariants(result.robot, False) - invariants(true, False))) < 1e-9
    fresh = cal.poses_in_box(NOMINAL, 50, BOX, seed=8)
    assert np.max(np.abs(rb.fk(result.robot, fresh) - rb.fk(true, fresh))) < 1e-9


def test_the_report_has_the_keys_the_issue_names():
    true = built(8)
    data = cal.simulate(true, cal.poses_in_box(NOMINAL, 30, BOX, seed=8), noise=NOISE, seed=8)
    rep = cal.calibrate(NOMINAL, data, folds=3).report()
    for key in ("rank", "n_parameters", "parameters", "rms_before", "rms_after", "max_before",
                "max_after", "condition_number", "observability", "validation", "unidentifiable"):
        assert key in rep
    assert set(rep["observability"]) == {"O1", "O2", "O3", "O4"}
    assert len(rep["parameters"]) == 33
    for p in rep["parameters"]:
        assert set(p) == {"name", "leg", "nominal", "value", "std", "identified"}
        assert (p["std"] is None) == (not p["identified"])
        if not p["identified"]:
            assert p["value"] == p["nominal"]
    theta0 = [p for p in rep["parameters"] if p["name"] == "theta0_deg"]
    assert [p["leg"] for p in theta0] == [1, 2, 3]
    assert theta0[0]["value"] == pytest.approx(math.degrees(float(cal.calibrate(
        NOMINAL, data, folds=0).robot.theta0[0])))
    assert rep["scaling"]["length"] == pytest.approx(G_STAR.b)


def test_a_robust_loss_resists_outliers_that_the_plain_fit_follows():
    true = built(9)
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=9)
    data = cal.simulate(true, theta, noise=NOISE, seed=9)
    values = data.values.copy()
    values[[3, 17, 40], 2] += 0.2     # three gross outliers, 200 times the noise
    bad = data._replace(values=values)
    fresh = cal.poses_in_box(NOMINAL, 100, BOX, seed=99)
    err = {}
    for loss in ("linear", "soft_l1", "huber"):
        robot = cal.calibrate(NOMINAL, bad, loss=loss, folds=0).robot
        err[loss] = float(np.max(np.abs(rb.fk(robot, fresh) - rb.fk(true, fresh))))
    assert err["soft_l1"] < 0.2 * err["linear"] and err["huber"] < 0.2 * err["linear"]
    assert err["soft_l1"] < 5 * NOISE


def test_the_tolerances_as_prior_keep_unmeasured_coordinates_near_nominal():
    """With z alone the plain fit moves the combinations z barely sees with the noise; the
    tolerances as prior keep them within their tolerance, and x, y stay as good as before."""
    true = built(0)
    theta = cal.poses_in_box(NOMINAL, 60, BOX, seed=30)
    data = cal.simulate(true, theta, noise=NOISE, seed=30, z_only=True)
    prior = cal.tolerance_prior(*TOL)
    plain = cal.calibrate(NOMINAL, data, folds=0)
    mapped = cal.calibrate(NOMINAL, data, folds=0, prior_std=prior, noise=NOISE)
    estimated = cal.calibrate(NOMINAL, data, folds=0, prior_std=prior)
    pts = rb.fk(NOMINAL, cal.poses_in_box(NOMINAL, 200, BOX, seed=31))

    def worst(model):
        return float(np.max(np.linalg.norm(rb.fk(true, rb.ik(model, pts)) - pts, axis=1)))

    assert worst(mapped.robot) < worst(NOMINAL) < worst(plain.robot)
    assert worst(estimated.robot) < worst(NOMINAL)
    dev = np.abs(mapped.robot.vector() - NOMINAL.vector())
    assert np.all(dev <= 4 * np.sqrt(3) * prior)   # within (a few) tolerances
    # the posterior standard errors are below the prior's
    ok = mapped.identifiability.identified
    assert np.all(mapped.std[ok] < prior[ok])


# ------------------------------------------------------------------ refusals
def test_too_few_poses_alike_poses_unreachable_poses_and_radians_are_refused():
    true = built(10)
    few = cal.simulate(true, cal.poses_in_box(NOMINAL, 7, BOX, seed=10), noise=NOISE, seed=1)
    with pytest.raises(cal.CalibrationError, match="too few poses"):
        cal.calibrate(NOMINAL, few)
    alike = cal.simulate(true, np.radians([[1.0, 2.0, 3.0]]) + 1e-5 * np.arange(90).reshape(30, 3),
                         noise=NOISE, seed=2)
    with pytest.raises(cal.CalibrationError, match="all alike"):
        cal.calibrate(NOMINAL, alike)
    theta = cal.poses_in_box(NOMINAL, 30, BOX, seed=11)
    data = cal.simulate(true, theta, noise=NOISE, seed=3)
    # G*'s legs close at any commanded angles; a shorter robot's do not at these
    short = rb.Robot.nominal(Geometry(a=30, b=36, R=10, r=5))
    near = cal.simulate(short, np.radians(np.random.default_rng(3).uniform(-20, 20, (12, 3))))
    th = near.theta.copy()
    th[4] = np.radians([-118.0, -71.0, -9.0])
    with pytest.raises(cal.MeasurementError, match="row 5: .*cannot reach"):
        cal.calibrate(short, near._replace(theta=th))
    rad = data._replace(theta=np.radians(data.theta))  # the file's numbers were radians
    with pytest.raises(cal.CalibrationError, match="look like radians"):
        cal.calibrate(NOMINAL, rad)
    with pytest.raises(cal.CalibrationError, match="training fold"):
        cal.calibrate(NOMINAL, cal.simulate(true, theta[:9], noise=NOISE, seed=4), folds=9)
    with pytest.raises(cal.CalibrationError, match="did not converge"):
        cal.fit_parameters(NOMINAL, data, cal.identifiability(NOMINAL, data).identified, max_nfev=1)


def test_small_angles_in_degrees_are_not_taken_for_radians():
    """A data set whose angles all lie within +-1.57 degrees is still degrees when the
    positions fit them so."""
    true = built(12)
    theta = np.radians(np.random.default_rng(12).uniform(-1.5, 1.5, (40, 3)))
    data = cal.simulate(true, theta, noise=1e-4, seed=12)
    assert cal.calibrate(NOMINAL, data, folds=0).rms_after < 3e-4


# ------------------------------------------------------------------ plans
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("z_only,index", [(False, "O1"), (True, "O1"), (False, "O3"), (True, "O4")])
def test_planned_poses_beat_random_poses_on_the_chosen_index(seed, z_only, index):
    cands = pl.candidates(NOMINAL, BOX, n=600)
    p = pl.plan(NOMINAL, 30, BOX, index=index, seed=seed, z_only=z_only, cands=cands)
    rand = pl.random_index(NOMINAL, cands, 30, p, seed=100 + seed, repeats=30)
    assert p.value > rand.max()
    assert len(set(map(tuple, p.points))) == 30   # distinct poses
    # the plan's index, computed here from the singular values of its poses' scaled
    # Jacobian on the parameters the plan identifies
    cols = [j for j, n in enumerate(rb.NAMES) if n not in p.fixed]
    S = rb.pose_sensitivity(NOMINAL, p.theta)[:, [2] if z_only else [0, 1, 2], :]
    L = size(NOMINAL)
    f = np.array([1.0 if n.rsplit("_", 1)[0] in rb.ANGLES else L for n in rb.NAMES])
    sv = np.linalg.svd((S * f / L)[:, :, cols].reshape(-1, len(cols)), compute_uv=False)
    want = {"O1": np.exp(np.mean(np.log(sv))) / math.sqrt(30), "O3": sv[-1],
            "O4": sv[-1] ** 2 / sv[0]}[index]
    assert p.value == pytest.approx(want, rel=1e-9)
    assert cal.identifiability(NOMINAL, cal.simulate(NOMINAL, p.theta, z_only=z_only)).rank == p.rank


def test_the_exchange_finds_the_best_design_of_a_small_problem():
    """D-optimal by exchange against brute force over every design of 2 among 9."""
    import itertools
    cands = pl.candidates(NOMINAL, (10.0, 10.0, 8.0), n=27)
    cands = pl.Candidates(cands.points[:9], cands.theta[:9], 9)
    # a small parameter set: a model where only theta0 and b are free (6 columns)
    S = rb.pose_sensitivity(NOMINAL, cands.theta)
    cols = [rb.NAMES.index(f"{p}_{i}") for p in ("theta0", "b") for i in (1, 2, 3)]
    B = S[:, :, cols]
    best = max(itertools.combinations(range(9), 2),
               key=lambda c: np.linalg.det(np.einsum("kdi,kdj->ij", B[list(c)], B[list(c)])))
    found = set()
    for seed in range(10):
        design, _ = pl._exchange_d(B, np.random.default_rng(seed).choice(9, 2, replace=False), 50)
        found.add(tuple(sorted(int(d) for d in design)))
    assert tuple(best) in found


def test_candidates_are_usable_poses_of_the_box():
    c = pl.candidates(NOMINAL, BOX, n=500, min_type1=0.2, min_type2=0.2)
    assert 0 < len(c.points) <= c.tried
    t1, t2 = rb.singularity_measures(NOMINAL, c.points)
    assert t1.min() >= 0.2 and t2.min() >= 0.2
    np.testing.assert_allclose(rb.fk(NOMINAL, c.theta), c.points, atol=1e-9)
    lo, hi = NOMINAL.home - np.array(BOX) / 2, NOMINAL.home + np.array(BOX) / 2
    assert np.all(c.points >= lo - 1e-12) and np.all(c.points <= hi + 1e-12)


# ------------------------------------------------------------------ simulation
def test_simulated_measurements_have_the_stated_noise_and_mask():
    true = built(13)
    theta = cal.poses_in_box(NOMINAL, 2000, BOX, seed=13)
    m = cal.simulate(true, theta, noise=[0.001, 0.002, 0.003], seed=1)
    dev = m.values - rb.fk(true, theta)
    np.testing.assert_allclose(dev.std(axis=0), [0.001, 0.002, 0.003], rtol=0.06)
    z = cal.simulate(true, theta[:10], noise=0.001, seed=1, z_only=True)
    assert not z.measured[:, :2].any() and z.measured[:, 2].all()


def test_a_bed_probe_records_the_angles_at_which_the_real_robot_touches_the_bed():
    true = built(14)
    bed = NOMINAL.home[2] + 10.0
    xy = np.array([[0.0, 0.0], [12.0, -5.0], [-15.0, 9.0]])
    m = cal.probe_bed(true, NOMINAL, xy, bed)
    P = rb.fk(true, m.theta)
    np.testing.assert_allclose(P[:, 2], bed, atol=1e-10)
    # the controller commanded (x, y) as it believes them
    np.testing.assert_allclose(rb.fk(NOMINAL, m.theta)[:, :2], xy, atol=1e-10)


# ------------------------------------------------------------------ Klipper
def klipper_trilateration(centres, radius2):
    """Trilateration as Klipper's documentation describes it (the wikipedia construction:
    an orthonormal frame ex, ey, ez on the three centres), re-derived here, the solution
    with negative ez component (below the elbows for Klipper's stepper order)."""
    p1, p2, p3 = (np.asarray(c, float) for c in centres)
    d = np.linalg.norm(p2 - p1)
    ex = (p2 - p1) / d
    i = ex @ (p3 - p1)
    ey = p3 - p1 - i * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    j = ey @ (p3 - p1)
    x = (radius2[0] - radius2[1] + d * d) / (2 * d)
    y = (radius2[0] - radius2[2] - x * x + (x - i) ** 2 + j * j) / (2 * j)
    z = -math.sqrt(radius2[0] - x * x - y * y)
    return p1 + x * ex + y * ey + z * ez


def klipper_position(cfg, spos):
    """Klipper's rotary-delta forward kinematics from its description: elbow of arm j at
    ((sr + ua cos s) cos ang, (sr + ua cos s) sin ang, sh + ua sin s)."""
    elbows = []
    for j in range(3):
        ang = math.radians(cfg.angles[j])
        rad = cfg.shoulder_radius + cfg.upper_arms[j] * math.cos(spos[j])
        elbows.append([rad * math.cos(ang), rad * math.sin(ang),
                       cfg.shoulder_height + cfg.upper_arms[j] * math.sin(spos[j])])
    return klipper_trilateration(elbows, [la * la for la in cfg.lower_arms])


def test_the_klipper_model_matches_its_description_and_our_robot_of_it():
    bed = NOMINAL.home[2] + 15.0
    cfg0 = kl.klipper_config(NOMINAL, bed_z=bed)
    assert cfg0.angles == pytest.approx((30.0, 150.0, 270.0))
    assert cfg0.shoulder_radius == pytest.approx(10 * (G_STAR.R - G_STAR.r))
    np.testing.assert_allclose(kl.klipper_robot(NOMINAL, cfg0, bed_z=bed, reference=cfg0).vector(),
                               NOMINAL.vector(), atol=1e-12)
    rng = np.random.default_rng(15)
    params = cfg0.params()
    for name in kl.EXTENDED + ("upper_arm_b", "lower_arm_c"):
        params[name] += rng.normal(0, 0.5)
    cfg = kl.KlipperConfig.of(params)
    robot = kl.klipper_robot(NOMINAL, cfg, bed_z=bed, reference=cfg0)
    theta = cal.poses_in_box(NOMINAL, 25, BOX, seed=15)
    P = rb.fk(robot, theta)
    # the stable positions of the commanded angles, through the nominal configuration
    abs0 = kl._abs_endstops(cfg0)
    abs1 = kl._abs_endstops(cfg)
    for t, p in zip(theta, P):
        spos_cmd = [0.0] * 3
        for leg, j in enumerate(kl.STEPPER_OF_LEG):
            spos_cmd[j] = -t[leg]
        spos = [abs1[j] - (abs0[j] - spos_cmd[j]) for j in range(3)]
        ref = klipper_position(cfg, spos)
        # Klipper's frame (CONVENTIONS.md): x_K = y, y_K = -x, z up from the bed; in mm
        np.testing.assert_allclose(ref, [10 * p[1], -10 * p[0], 10 * (bed - p[2])], atol=1e-9)
    # the descent's fast height model is the general one
    since = abs0[None, :] - np.array([[-t[list(kl.STEPPER_OF_LEG).index(j)] for j in range(3)]
                                      for t in theta])
    np.testing.assert_allclose(kl._fast_heights(params, since), kl.klipper_heights(cfg, since),
                               atol=1e-9)
    # the endstop's absolute angle is the arm's angle with the effector at (0, 0, endstop)
    for j in range(3):
        single = kl.KlipperConfig(cfg.shoulder_radius, cfg.shoulder_height, cfg.angles,
                                  cfg.upper_arms, cfg.lower_arms, (cfg.endstops[j],) * 3)
        q = klipper_position(single, kl._abs_endstops(single))
        assert q[:2] == pytest.approx([0.0, 0.0], abs=1e-9) and q[2] == pytest.approx(cfg.endstops[j])


def test_the_coordinate_descent_is_klippers():
    """On a quadratic, the descent's steps grow by 1.1 and shrink by 0.9 from 1, and it
    stops when they sum to less than 1e-5."""
    calls = []

    def err(p):
        calls.append(dict(p))
        return (p["u"] - 3.0) ** 2 + 2 * (p["v"] + 1.5) ** 2

    out, best, rounds, evals = kl.coordinate_descent(("u", "v"), {"u": 0.0, "v": 0.0, "w": 7.0}, err)
    assert out["u"] == pytest.approx(3.0, abs=1e-4) and out["v"] == pytest.approx(-1.5, abs=1e-4)
    assert out["w"] == 7.0 and evals == len(calls)
    # u + 1 improves (kept); then v + 1 fails and v - 1 improves
    assert calls[1] == {"u": 1.0, "v": 0.0, "w": 7.0}
    assert calls[2] == {"u": 1.0, "v": 1.0, "w": 7.0} and calls[3] == {"u": 1.0, "v": -1.0, "w": 7.0}
    # round 2: the steps grew by 1.1 after the improvements
    assert calls[4]["u"] == pytest.approx(2.1) and calls[4]["v"] == -1.0
    # a budget of rounds is respected
    _, _, r2, _ = kl.coordinate_descent(("u", "v"), {"u": 0.0, "v": 0.0}, err, max_rounds=3)
    assert r2 == 3


def test_klippers_calibration_recovers_a_robot_that_its_parameters_describe():
    bed = NOMINAL.home[2] + 15.0
    cfg0 = kl.klipper_config(NOMINAL, bed_z=bed)
    params = cfg0.params()
    params.update(shoulder_height=params["shoulder_height"] + 0.8, endstop_a=params["endstop_a"] - 0.5,
                  endstop_b=params["endstop_b"] + 0.3, endstop_c=params["endstop_c"] + 0.1)
    true = kl.klipper_robot(NOMINAL, kl.KlipperConfig.of(params), bed_z=bed, reference=cfg0)
    xy = np.random.default_rng(16).uniform(-18, 18, (30, 2))
    data = cal.probe_bed(true, NOMINAL, xy, bed)
    fit = kl.klipper_calibrate(NOMINAL, data, bed_z=bed)
    got = fit.config.params()
    # the descent stops on the sum of its steps (1e-5), not on the parameters: along the
    # direction heights on one plane barely see (the shoulder height against the three
    # endstops together) it stops a few micrometres off, with the heights fitted closely
    for name in kl.BASIC:
        assert got[name] == pytest.approx(params[name], abs=3e-3), name
    assert math.sqrt(fit.error / len(xy)) < 1e-4   # mm
    assert fit.adjusted == kl.BASIC and kl.klipper_calibrate(
        NOMINAL, data, bed_z=bed, extended=True).adjusted == kl.EXTENDED


def test_klippers_calibration_needs_heights():
    data = cal.simulate(NOMINAL, cal.poses_in_box(NOMINAL, 10, BOX, seed=1))
    xy_only = data._replace(measured=data.measured & [True, True, False])
    with pytest.raises(InputError, match="height"):
        kl.klipper_calibrate(NOMINAL, xy_only, bed_z=80.0)


def test_a_calibration_leaves_its_inputs_as_they_were():
    """The commanded angles of a file in a firmware's frame come as a column selection
    (Fortran-ordered); nothing the calibration calls may write into them."""
    true = built(13)
    theta = cal.poses_in_box(NOMINAL, 30, BOX, seed=13)
    data = cal.simulate(true, theta, noise=NOISE, seed=13)
    fortran = data._replace(theta=np.asfortranarray(data.theta))
    before = fortran.theta.copy()
    a = cal.calibrate(NOMINAL, fortran, folds=3)
    np.testing.assert_array_equal(fortran.theta, before)
    b = cal.calibrate(NOMINAL, data, folds=3)
    assert a.rms_after == pytest.approx(b.rms_after, rel=1e-9)
    assert a.validation["rms"] == pytest.approx(b.validation["rms"], rel=1e-9)


# ------------------------------------------------------------------ Ctrl-C
def _interrupted_in(excinfo) -> list[str]:
    return [entry.name for entry in excinfo.traceback]


def test_ctrl_c_stops_the_fit_the_validation_and_the_exchange_at_their_safe_points():
    """A signal recorded by the command line's handlers is raised at the next safe point:
    the least squares' next trial robot, the validation's next fold, the exchange's next
    design point (deltalib.interrupt)."""
    import os
    import signal

    from deltalib import interrupt

    true = built(14)
    data = cal.simulate(true, cal.poses_in_box(NOMINAL, 30, BOX, seed=14), noise=NOISE, seed=14)
    folds_done = []

    def progress(stage, i, n):
        folds_done.append(i)
        os.kill(os.getpid(), signal.SIGINT)   # Ctrl-C once the first fold is done

    with interrupt.handlers():
        with pytest.raises(KeyboardInterrupt) as info:
            cal.calibrate(NOMINAL, data, folds=3, progress=progress)
    assert folds_done == [1]
    assert _interrupted_in(info)[-2:] == ["cross_validate", "check"]   # the next fold
    with interrupt.handlers():
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt) as info:
            cal.calibrate(NOMINAL, data, folds=0)
    assert _interrupted_in(info)[-2:] == ["evaluate", "check"]   # the fit's first trial
    cands = pl.candidates(NOMINAL, BOX, n=300)
    with interrupt.handlers():
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt) as info:
            pl.plan(NOMINAL, 12, BOX, cands=cands)
    assert _interrupted_in(info)[-2:] == ["_exchange_d", "check"]
    B = pl._blocks(NOMINAL, cands.theta, np.arange(24), False)   # the O2-O4 exchange
    with interrupt.handlers():
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt) as info:
            pl._exchange_index(B, np.arange(12), "O3", 5)
    assert _interrupted_in(info)[-2:] == ["_exchange_index", "check"]
    # after it, a run completes: nothing is left recorded
    assert cal.calibrate(NOMINAL, data, folds=0).identifiability.rank == 24
