"""Level 1, Level 2 and the cascade (deltalib.design, deltalib.config).

Coarse grids and few generations keep these fast; the cross-checks are independent of
the code under test: a brute-force scan of eps with forward kinematics written here,
the torus functions re-evaluated at the corners, the stiffness indices recomputed
point by point, and Pareto dominance checked pairwise.
"""

import math

import numpy as np
import pytest

from deltalib.config import ConfigError, DesignConfig, config_from_dict, load_config
from deltalib.design import (PLACEHOLDER_F, DesignError, design, dominates, evaluate_design,
                             level1, level2, prescribed_points)
from deltalib.geometry import Geometry
from deltalib.kinematics import fk, ik
from deltalib.stiffness import stiffness_indices
from deltalib.workspace import box_check, box_corners, h, inside

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)  # thesis's selected design
BOX = (40.0, 40.0, 30.0)
TARGETS = (0.175, 0.175, 0.200)
COARSE = (7, 7, 5)
SMALL = DesignConfig(grid=(5, 5, 4), population=12, generations=12, seed=3)


def brute_errors(g, points, eps):
    """Largest |x|, |y|, |z| deviations over points and the 8 input-box corners, by fk."""
    theta0 = ik(g, points)
    worst = np.zeros(3)
    for signs in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T:
        worst = np.maximum(worst, np.abs(fk(g, theta0 + eps * signs) - points).max(axis=0))
    return worst


@pytest.fixture(scope="module")
def small_l1():
    return level1(SMALL)


def test_level2_brackets_brute_force_scan():
    res = level2(G_STAR, TARGETS, box=BOX, grid=COARSE)
    pts = prescribed_points(G_STAR, BOX, None, COARSE)
    step = math.radians(0.0005)
    eps = np.arange(math.radians(0.001), math.radians(0.5), step)
    errs = np.array([brute_errors(G_STAR, pts, e) for e in eps])
    over = errs > np.asarray(TARGETS)
    first = int(np.argmax(over.any(axis=1)))
    assert over.any(axis=1)[first] and first > 0
    assert eps[first - 1] <= res.eps_d_rad <= eps[first]
    # each axis's root is bracketed by its own first crossing in the scan
    for i, root in enumerate(res.roots_rad):
        k = int(np.argmax(over[:, i]))
        assert over[k, i] and eps[k - 1] <= root <= eps[k]
        # and it is a root of f_i computed independently
        assert abs(brute_errors(G_STAR, pts, root)[i] - TARGETS[i]) < 1e-9
    assert res.eps_d_rad == min(res.roots_rad)
    assert res.axis == "xyz"[int(np.argmin(res.roots_rad))]
    assert math.isclose(res.eps_d_deg, math.degrees(res.eps_d_rad))


def test_level2_targets_never_met_names_axis():
    with pytest.raises(DesignError, match=r"the y target 1e-05 is not met.*0\.001"):
        level2(G_STAR, (1.0, 1e-5, 1.0), box=BOX, grid=COARSE)


def test_level2_target_met_everywhere_has_no_root():
    res = level2(G_STAR, (0.175, 0.175, 50.0), box=BOX, grid=COARSE)
    assert res.roots_rad[2] is None and res.roots_deg[2] is None
    assert len(res.notes) == 1 and res.notes[0].startswith("z: the target 50")
    assert res.eps_d_rad == min(res.roots_rad[:2])


def test_level2_all_met_everywhere_is_an_error():
    with pytest.raises(DesignError, match="every target holds.*widen"):
        level2(G_STAR, (50.0, 50.0, 50.0), box=BOX, grid=COARSE)


@pytest.mark.parametrize("targets", [(0.1, 0.1), (0.1, -0.1, 0.1), (0.1, float("nan"), 0.1)])
def test_level2_bad_targets(targets):
    with pytest.raises(DesignError, match="targets"):
        level2(G_STAR, targets, box=BOX, grid=COARSE)


def test_level2_inverted_interval():
    with pytest.raises(DesignError, match=r"eps interval.*\[0\.5, 0\.001\]"):
        level2(G_STAR, TARGETS, box=BOX, grid=COARSE, eps_deg=(0.5, 0.001))


def test_pareto_members_meet_constraints_independently(small_l1):
    cfg = small_l1.config
    assert len(small_l1) >= 2
    for g in small_l1.geometries:
        for name, (lo, hi) in cfg.bounds.items():
            assert lo <= getattr(g, name) <= hi
        assert g.b > abs(g.R + g.a - g.r)
        half = np.asarray(cfg.box) / 2  # the eight corners of W_P, written out
        corners = g.home + half * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        hv = h(g, corners)  # eq. 2.41, strict
        assert np.all(hv < 0.0)
        assert np.all(inside(g, prescribed_points(g, cfg.box, None, cfg.grid)))
    assert np.all(small_l1.constraints <= 0.0)


def test_pareto_objectives_recomputed_pointwise(small_l1):
    cfg = small_l1.config
    for g, eta_w, kappa_w in zip(small_l1.geometries, small_l1.eta_W, small_l1.kappa_W):
        kappa, eta = stiffness_indices(g, prescribed_points(g, cfg.box, None, cfg.grid))
        assert math.isclose(kappa.max(), kappa_w, rel_tol=1e-9)
        assert math.isclose(eta.min(), eta_w, rel_tol=1e-9)


def test_no_member_dominates_another(small_l1):
    F = np.column_stack([-small_l1.eta_W, small_l1.kappa_W])
    for i in range(len(F)):
        for j in range(len(F)):
            assert i == j or not dominates(F[i], F[j])
    # eta_W is maximised: along increasing kappa_W (stiffness lost) isotropy is gained
    assert np.all(np.diff(small_l1.kappa_W) >= 0) and np.all(np.diff(small_l1.eta_W) > 0)


def test_same_seed_same_pareto_set(small_l1):
    again = level1(SMALL)
    assert again.geometries == small_l1.geometries
    np.testing.assert_array_equal(again.kappa_W, small_l1.kappa_W)
    other = level1(SMALL.replace(seed=4))
    assert other.geometries != small_l1.geometries


def test_dominates():
    assert dominates((1, 1), (1, 2)) and not dominates((1, 2), (1, 2))
    assert not dominates((0, 3), (1, 2)) and not dominates((1, 2), (0, 3))


def test_infeasible_designs_get_placeholder():
    cfg = DesignConfig(grid=(3, 3, 3))
    small = Geometry(a=10, b=20, R=10, r=5)  # W_P of 40 x 40 x 30 cannot fit
    F, G = evaluate_design(small, cfg)
    assert F == PLACEHOLDER_F and G[1] > 0 and G[2] == 1.0
    F, G = evaluate_design(G_STAR, cfg)
    F = dict(zip(cfg.objectives, F))  # pymoo's form, keyed by name: eta_W negated
    assert max(G) <= 0 and F["eta_W"] < 0 and F["kappa_W"] > 0


#: Side constraints near the large-a, short-b corner, where designs with all eight corners
#: of W_P inside W but a pocket of W_P outside it are common (as POCKET below).
NEAR_POCKETS = SMALL.replace(bounds={"a": (40, 45), "b": (55, 60)}, generations=8)
#: Eight corners inside W, a pocket near the top face of W_P outside it (see the grid study).
POCKET = Geometry(a=44.98647480635361, b=55.005151861442314, R=13.135441819683905, r=9.135401199303033)


def test_box_constraint_option():
    """With ``constraint="box"`` every Pareto member has its whole box inside W, where the
    same run with the corner test keeps some member whose box is not (so the option
    changes the Pareto set)."""
    corners = level1(NEAR_POCKETS)
    assert not all(box_check(g, BOX).box_inside for g in corners.geometries), "premise: corners admit pockets"
    res = level1(NEAR_POCKETS.replace(constraint="box"))
    assert res.geometries != corners.geometries
    for g in res.geometries:
        assert box_check(g, BOX).box_inside
        # and independently: a fine grid of the box is strictly inside W
        assert np.all(h(g, prescribed_points(g, BOX, None, (21, 21, 16))) < 0.0)
    assert np.all(res.constraints[:, 1] < 0.0)


def test_pocket_geometry_premise():
    """POCKET passes the corner test, its coarse grid is inside W, a fine one is not."""
    assert np.all(h(POCKET, box_corners(BOX, POCKET.home)) < 0.0)
    assert np.all(inside(POCKET, prescribed_points(POCKET, BOX, None, (5, 5, 4))))
    assert not np.all(inside(POCKET, prescribed_points(POCKET, BOX, None, (120, 120, 60))))
    assert not box_check(POCKET, BOX).box_inside and box_check(G_STAR, BOX).box_inside


def test_empty_feasible_set_is_an_error():
    cfg = SMALL.replace(bounds={"a": (5, 6), "b": (55, 56)}, generations=2, population=6)
    with pytest.raises(DesignError, match="no feasible design"):
        level1(cfg)


def test_cascade_selects_largest_eps_d():
    res = design(SMALL.replace(generations=6, population=8))
    ok = [m for m in res.members if m.level2 is not None and box_check(m.geometry, SMALL.box).box_inside]
    assert res.selected.level2.eps_d_rad == max(m.level2.eps_d_rad for m in ok)
    assert [m.box_inside for m in res.members] == [box_check(m.geometry, SMALL.box).box_inside
                                                   for m in res.members]
    d = res.as_dict()
    assert set(d) >= {"pareto", "selected", "seconds"}
    assert set(d["selected"]) >= {"a", "b", "R", "r", "eta_W", "kappa_W", "eps_d_deg"}
    assert all(set(m) >= {"a", "b", "R", "r", "eta_W", "kappa_W"} for m in d["pareto"])
    # every member carries its Level 2 answer, box check and objectives by name
    for m, dm in zip(res.members, d["pareto"]):
        assert dm["box_inside"] == m.box_inside and dm["objectives"] == m.objectives
        assert dm["eps_d_deg"] == (None if m.level2 is None else m.level2.eps_d_deg)
        assert dm["level2_error"] == m.level2_error
        assert dm["level2"] is None or dm["level2"]["axis"] == m.level2.axis
    assert d["selected"]["level2"]["axis"] == res.selected.level2.axis


def _cascade_with(monkeypatch, rows, config=SMALL):
    """The cascade on a Pareto set given here: rows of (geometry, kappa_W, eta_W, eps_d
    in degrees or None for no Level 2 answer); Level 1 and Level 2 are replaced by these
    values so that the selection rule alone is tested."""
    import deltalib.design as dd

    geoms = tuple(r[0] for r in rows)
    objectives = {"kappa_W": np.array([r[1] for r in rows], float), "eta_W": np.array([r[2] for r in rows], float)}
    fake1 = dd.Level1Result(geoms, objectives, np.zeros((len(rows), 3)), len(rows), 0.0, config)
    eps = {id(r[0]): r[3] for r in rows}

    def fake2(g, targets, **kw):
        e = eps[id(g)]
        if e is None:
            raise DesignError("the x target is not met at any eps (planted)")
        return dd.Level2Result(math.radians(e), (math.radians(e), None, None), "x")

    monkeypatch.setattr(dd, "level1", lambda config, **kw: fake1)
    monkeypatch.setattr(dd, "level2", fake2)
    return design(config)


def _copy(g):
    return Geometry(a=g.a, b=g.b, R=g.R, r=g.r)


def test_selection_skips_a_member_whose_box_is_not_inside(monkeypatch):
    """The largest eps_d belongs to POCKET, whose box is not inside W: never selected."""
    res = _cascade_with(monkeypatch, [(POCKET, 1.0, 0.5, 0.3), (G_STAR, 2.0, 0.6, 0.2)])
    assert [m.box_inside for m in res.members] == [False, True]
    assert res.selected.geometry is G_STAR and math.isclose(res.selected.eps_d_deg, 0.2)
    assert res.as_dict()["pareto"][0]["box_inside"] is False
    with pytest.raises(DesignError, match="of 1 members, 0 have the whole box inside W"):
        _cascade_with(monkeypatch, [(POCKET, 1.0, 0.5, 0.3)])


def test_selection_takes_the_largest_eps_d_then_the_smaller_kappa_w(monkeypatch):
    g1, g2, g3 = G_STAR, _copy(G_STAR), _copy(G_STAR)
    # largest eps_d wins even with the worst objectives
    res = _cascade_with(monkeypatch, [(g1, 1.0, 0.9, 0.2), (g2, 5.0, 0.1, 0.25), (g3, 2.0, 0.5, None)])
    assert res.selected.geometry is g2 and res.members[2].level2 is None
    # a tie in eps_d goes to the smaller kappa_W (the first objective, minimised) ...
    for rows in ([(g1, 2.0, 0.5, 0.2), (g2, 1.0, 0.4, 0.2)], [(g2, 1.0, 0.4, 0.2), (g1, 2.0, 0.5, 0.2)]):
        res = _cascade_with(monkeypatch, rows)
        assert res.selected.geometry is g2 and res.selected.kappa_W == 1.0
    # ... and a tie in both to the larger eta_W (maximised)
    for rows in ([(g1, 1.0, 0.4, 0.2), (g2, 1.0, 0.5, 0.2)], [(g2, 1.0, 0.5, 0.2), (g1, 1.0, 0.4, 0.2)]):
        res = _cascade_with(monkeypatch, rows)
        assert res.selected.geometry is g2 and res.selected.eta_W == 0.5


def test_selection_with_no_level2_answer(monkeypatch):
    with pytest.raises(DesignError, match=r"Level 2 has no answer for any of the 2 Pareto members: the x target"):
        _cascade_with(monkeypatch, [(G_STAR, 1.0, 0.5, None), (_copy(G_STAR), 2.0, 0.6, None)])


def test_level2_upper_bound_in_degrees():
    """eps_hi is read in degrees: an interval ending just above eps_d finds it, one ending
    just below it has no root (every target holds up to eps_hi), both checked against the
    errors by forward kinematics."""
    pts = prescribed_points(G_STAR, BOX, None, COARSE)
    full = level2(G_STAR, TARGETS, box=BOX, grid=COARSE)
    d = full.eps_d_deg
    assert 0.05 < d < 0.45
    above = level2(G_STAR, TARGETS, box=BOX, grid=COARSE, eps_deg=(0.001, 1.02 * d))
    assert math.isclose(above.eps_d_rad, full.eps_d_rad, rel_tol=1e-9)
    assert np.any(brute_errors(G_STAR, pts, math.radians(1.02 * d)) > TARGETS)
    assert np.all(brute_errors(G_STAR, pts, math.radians(0.98 * d)) <= TARGETS)
    with pytest.raises(DesignError, match=rf"every target holds.*exceeds {0.98 * d:g} deg") as exc:
        level2(G_STAR, TARGETS, box=BOX, grid=COARSE, eps_deg=(0.001, 0.98 * d))
    at_hi = brute_errors(G_STAR, pts, math.radians(0.98 * d))
    listed = [float(v) for v in str(exc.value).rsplit("[", 1)[1].rstrip("])").split(",")]
    np.testing.assert_allclose(listed, at_hi, atol=1e-6)
    # the lower bound likewise: an interval starting just above eps_d has no eps meeting the targets
    with pytest.raises(DesignError, match=r"not met at any eps"):
        level2(G_STAR, TARGETS, box=BOX, grid=COARSE, eps_deg=(1.02 * d, 0.5))
    assert level2(G_STAR, TARGETS, box=BOX, grid=COARSE, eps_deg=(0.98 * d, 0.5)).eps_d_rad == \
        pytest.approx(full.eps_d_rad, rel=1e-9)


def test_cascade_unreachable_targets():
    with pytest.raises(DesignError, match="Level 2 has no answer.*not met at any eps"):
        design(SMALL.replace(generations=3, population=6, targets=(1e-6, 1e-6, 1e-6)))


# --- configuration ---------------------------------------------------------------------
def test_example_file_is_the_default():
    assert load_config("examples/case_study.toml") == DesignConfig()


def test_buildable_example_is_the_case_study_with_chapter_6s_margins():
    cfg = load_config("examples/buildable.toml")
    # the thresholds come from chapter 12's motors (tests/test_machine.py recomputes them)
    assert cfg == DesignConfig().replace(min_type1=0.144, min_type2=0.362, passive_cone_deg=40.0)
    assert cfg.limits.theta1_range_deg is None and cfg.limits.passive_cone_deg == 40.0


@pytest.mark.parametrize("data, pattern", [
    ({"ga": {"populaton": 20}}, r"unknown config key ga\.populaton"),
    ({"gaa": {}}, r"unknown config section \[gaa\]"),
    ({"bounds": {"c": [1, 2]}}, r"unknown config key bounds\.c"),
    ({"bounds": {"a": [45, 5]}}, r"bounds\.a = \[45, 5\].*lower bound"),
    ({"ga": {"population": "20"}}, r"ga\.population = '20' must be an integer"),
    ({"ga": {"population": 20.0}}, r"ga\.population = 20\.0 must be an integer"),
    ({"ga": {"mutation": 1.5}}, r"ga\.mutation = 1\.5 must be a probability"),
    ({"targets": {"dx": -1}}, r"targets\.dx = -1\.0 must be positive"),
    ({"targets": {"dz": True}}, r"targets\.dz = True must be a number"),
    ({"workspace": {"box": [40, 40]}}, r"workspace\.box"),
    ({"workspace": {"grid": [80, 80, 1]}}, r"workspace\.grid\[2\] = 1"),
    ({"workspace": {"constraint": "faces"}}, r"workspace\.constraint = 'faces'"),
    ({"level2": {"eps_deg": [0.5, 0.001]}}, r"level2\.eps_deg"),
    ({"targets": 3}, r"\[targets\] must be a table"),
])
def test_bad_config_names_key(data, pattern):
    with pytest.raises(ConfigError, match=pattern):
        config_from_dict(data)


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga\npopulation = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    good = tmp_path / "good.toml"
    good.write_text("[ga]\nseed = 7\n[targets]\ndz = 0.3\n")
    cfg = load_config(good)
    assert cfg.seed == 7 and cfg.targets == (0.175, 0.175, 0.3) and cfg.population == 20


# --- the Appendix re-implementation (deltalib.book.thesis) ------------------------------
def test_appendix_jacobian_corrected_is_ours_and_printed_one_is_not():
    from deltalib import casestudy
    from deltalib.book import thesis
    from deltalib.kinematics import jacobian

    a, b, f, e = casestudy.SELECTED
    g = Geometry(a=a, b=b, R=f, r=e)
    P = np.array([[10.0, 10.0, 75.0], [3.0, -5.0, 60.0], [-12.0, 8.0, 80.0]])
    J = jacobian(g, P)
    # our J itself against central differences of fk (step 1e-6 rad)
    th = ik(g, P)
    fd = np.stack([(fk(g, th + 1e-6 * d) - fk(g, th - 1e-6 * d)) / 2e-6 for d in np.eye(3)], axis=-1)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7 * np.abs(J).max())
    Jc = thesis.appendix_jacobian(a, b, f, e, P, convert=False, theta2="corrected")
    np.testing.assert_allclose(Jc, J, rtol=0, atol=1e-10 * np.abs(J).max())
    Ja = thesis.appendix_jacobian(a, b, f, e, P, convert=False)
    assert np.abs(Ja - J).max() > 0.1 * np.abs(J).max()
    # with the conversion the corrected script is our J for the converted radii
    t = math.tan(math.radians(30)) / 2
    Jt = thesis.appendix_jacobian(a, b, f, e, P, theta2="corrected")
    np.testing.assert_allclose(Jt, jacobian(Geometry(a=a, b=b, R=f * t, r=e * t), P),
                               rtol=0, atol=1e-10 * np.abs(J).max())


# --- helpers behind the chapters -------------------------------------------------------
def test_grid_study_lists_failing_grids():
    from deltalib.book.studies import grid_study

    # corners and the 80 x 80 x 40 grid inside W, but a pocket near the top face is not
    g = Geometry(a=44.98647480635361, b=55.005151861442314, R=13.135441819683905, r=9.135401199303033)
    assert box_check(g, BOX).corners_inside and not box_check(g, BOX).box_inside
    study = grid_study(g, BOX, [(6, 6, 3), (120, 120, 60)])
    assert study.counts.tolist() == [108]
    assert [n for n, _ in study.failures] == [864000] and "outside the workspace" in study.failures[0][1]
    kappa, eta = stiffness_indices(g, prescribed_points(g, BOX, None, (6, 6, 3)))
    assert math.isclose(study.kappa_W[0], kappa.max(), rel_tol=1e-12)


def test_worst_error_points_match_maxima():
    from deltalib.accuracy import geometric_error, workspace_errors
    from deltalib.design import error_curves, worst_error_points

    pts = prescribed_points(G_STAR, BOX, None, COARSE)
    eps = math.radians(0.1)
    where, values = worst_error_points(G_STAR, pts, eps, chunk=37)
    ref = workspace_errors(G_STAR, pts, eps)
    np.testing.assert_allclose(values, [ref.dx, ref.dy, ref.dz], rtol=1e-12)
    for i, p in enumerate(where):
        assert math.isclose(geometric_error(G_STAR, p, eps)[i], values[i], rel_tol=1e-12)
    np.testing.assert_allclose(error_curves(G_STAR, pts, [eps])[0], values, rtol=1e-12)
    np.testing.assert_allclose(brute_errors(G_STAR, pts, eps), values, rtol=1e-9)


def test_design_explorer_follows_level2():
    from deltalib.book.widgets import design_explorer

    w = design_explorer([G_STAR], grid=COARSE)
    pick, sliders, info, plot = w.children
    sliders.children[0].value = 0.1
    res = level2(G_STAR, (0.1, 0.175, 0.2), box=BOX, grid=COARSE)
    assert f"eps_d = {res.eps_d_deg:.4f} deg" in info.value and len(plot.outputs) == 1
    sliders.children[1].value = 0.02
    res = level2(G_STAR, (0.1, 0.02, 0.2), box=BOX, grid=COARSE)
    assert f"eps_d = {res.eps_d_deg:.4f} deg" in info.value


def test_no_progress_widgets_while_the_book_is_built(monkeypatch, capsys):
    """progress=True draws tqdm bars, except in the static book's build (no kernel there)."""
    from deltalib.design import _STAGES, _bars

    monkeypatch.setenv("DELTALIB_BOOK_BUILD", "1")
    callback, close = _bars(_STAGES)
    callback("level1", 5, 10)
    close()
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("DELTALIB_BOOK_BUILD", "0")
    callback, close = _bars(_STAGES)
    callback("level1", 10, 10)
    close()
    assert "10/10" in capsys.readouterr().err
