"""The usable workspace (deltalib.usable): modes, margins, joint limits, connection."""

import numpy as np
import pytest
from scipy.optimize import brentq

from deltalib import Geometry, fk, ik
from deltalib.errors import InputError
from deltalib.kinematics import checked_factors, singularity_measures
from deltalib.usable import (Limits, box_usable, check_limits, passive_angles, pose_check,
                             usable_grid)
from deltalib.workspace import box_grid, inside

G = Geometry(a=30, b=70, R=20, r=10)
FAR = np.array([-77.0, 0.0, 42.5])


def _type2_point():
    det = lambda s: checked_factors(G, G.home + s * (FAR - G.home), invalid="nan")[2]
    return G.home + brentq(det, 0.5, 1.0, xtol=1e-14) * (FAR - G.home)


def test_home_is_usable_and_far_pose_is_behind_a_type2_surface():
    chk = pose_check(G, np.array([G.home, FAR]))
    assert chk.ok[0] and chk.reachable.all()
    assert not chk.assembly[1] and not chk.ok[1]
    # independent: FK of IK does not return the far pose (the other assembly mode)
    assert np.linalg.norm(fk(G, ik(G, FAR)) - FAR) > 1.0


def test_box_crossing_a_type2_surface_is_rejected_although_inside_w():
    size, center = (4.0, 4.0, 4.0), np.array([-62.0, 0.0, 4.0])
    pts = box_grid(size, center, (9, 9, 9)).reshape(-1, 3)
    assert inside(G, pts, strict=True).all()                     # every point is in W
    # independent: det Jp takes both signs over the box, so a type II surface crosses it
    det = checked_factors(G, pts, invalid="nan")[2]
    assert det.min() < 0.0 < det.max()
    res = box_usable(G, size, center, n=(9, 9, 9))
    assert res.in_w and not res.usable and res.reason == "assembly mode"
    # the thesis's test and the whole-box test accept it
    from deltalib.workspace import box_check
    chk = box_check(G, size, center)
    assert chk.corners_inside and chk.box_inside
    # the type II pose on the way to (-77, 0, 42.5) is in W but not usable
    p2 = _type2_point()
    assert inside(G, p2) and not pose_check(G, p2 + 0.01 * (FAR - G.home)).ok


def test_margins_reject_and_report_minima():
    box = (40.0, 40.0, 30.0)
    res = box_usable(G, box, n=(11, 11, 9))
    pts = box_grid(box, G.home, (11, 11, 9)).reshape(-1, 3)
    t1, t2 = singularity_measures(G, pts)
    assert res.usable
    assert res.min_type1 == pytest.approx(t1.min()) and res.min_type2 == pytest.approx(t2.min())
    tight = box_usable(G, box, n=(11, 11, 9), limits=Limits(min_type1=t1.min() + 1e-3))
    assert not tight.usable and tight.reason == "type I margin"
    tight2 = box_usable(G, box, n=(11, 11, 9), limits=Limits(min_type2=t2.min() + 1e-3))
    assert not tight2.usable and tight2.reason == "type II margin"


def test_joint_limits():
    box = (40.0, 40.0, 30.0)
    pts = box_grid(box, G.home, (5, 5, 5)).reshape(-1, 3)
    th = np.degrees(ik(G, pts))
    ok = box_usable(G, box, n=(5, 5, 5), limits=Limits(theta1_range_deg=(th.min() - 1, th.max() + 1)))
    bad = box_usable(G, box, n=(5, 5, 5), limits=Limits(theta1_range_deg=(th.min() + 1, th.max() + 1)))
    assert ok.usable and not bad.usable and bad.reason == "joint limits"
    ang = passive_angles(G, pts)
    assert np.allclose(passive_angles(G, G.home), 0.0, atol=1e-6)
    assert box_usable(G, box, n=(5, 5, 5), limits=Limits(passive_cone_deg=ang.max() + 0.1)).usable
    assert not box_usable(G, box, n=(5, 5, 5), limits=Limits(passive_cone_deg=ang.max() - 0.1)).usable


def test_passive_angle_platform_side_independently():
    """The platform joint's angle is the angle between the distal link at P and at home,
    the elbow joint's the angle to the home link turned with the proximal link."""
    from deltalib.geometry import E

    def links(P):
        th = ik(G, P)
        B = (G.R + G.a * np.cos(th))[:, None] * E + np.outer(G.a * np.sin(th), [0, 0, 1])
        C = P + G.r * E
        return (C - B) / G.b, th

    P = G.home + np.array([8.0, 3.0, -4.0])
    n, th = links(P)
    n0, th0 = links(G.home)
    ang_c = np.degrees(np.arccos(np.einsum("ik,ik->i", n, n0)))
    ang_b = []
    for i in range(3):
        e, f, z = E[i], np.array([-E[i, 1], E[i, 0], 0.0]), np.array([0.0, 0.0, 1.0])
        d = th[i] - th0[i]
        # rotation about f by d turning e towards z (theta positive downwards)
        axis = (n0[i] @ e) * (np.cos(d) * e + np.sin(d) * z) + (n0[i] @ z) * (-np.sin(d) * e + np.cos(d) * z) \
            + (n0[i] @ f) * f
        ang_b.append(np.degrees(np.arccos(np.clip(n[i] @ axis, -1, 1))))
    np.testing.assert_allclose(passive_angles(G, P), np.maximum(ang_c, ang_b), atol=1e-9)


def test_usable_grid_is_connected_to_home():
    xs = np.linspace(-100, 100, 41)
    zs = np.linspace(0, 100, 21)
    grid = np.stack(np.meshgrid(xs, [0.0], zs, indexing="ij"), -1)
    mask, chk = usable_grid(G, grid)
    i = np.unravel_index(np.argmin(np.linalg.norm(grid - G.home, axis=-1)), mask.shape)
    assert mask[i]
    assert mask.sum() <= chk.ok.sum() < chk.reachable.sum()      # the usable part is smaller than W
    # independent flood fill from home over the points that pass
    for limits in (Limits(), Limits(min_type1=0.2, min_type2=0.2)):
        mask, chk = usable_grid(G, grid, limits)
        seen, todo = {i}, [i]
        while todo:
            a = todo.pop()
            for ax in range(3):
                for step in (-1, 1):
                    b = list(a); b[ax] += step; b = tuple(b)
                    if 0 <= b[ax] < mask.shape[ax] and b not in seen and chk.ok[b]:
                        seen.add(b); todo.append(b)
        ref = np.zeros(mask.shape, bool)
        ref[tuple(np.array(sorted(seen)).T)] = True
        assert np.array_equal(mask, ref)


@pytest.mark.parametrize("kw, word", [
    (dict(min_type1=-0.1), "min_type1"), (dict(min_type2=1.5), "min_type2"),
    (dict(theta1_range_deg=[10, -10]), "theta1_range_deg"), (dict(theta1_range_deg=[1]), "theta1_range_deg"),
    (dict(passive_cone_deg=0), "passive_cone_deg"), (dict(min_type1=float("nan")), "min_type1"),
])
def test_check_limits_names_the_key(kw, word):
    with pytest.raises(InputError, match=word):
        check_limits(**kw)
    assert check_limits().trivial and not check_limits(min_type1=0.1).trivial


# --- margins in the design cascade ---------------------------------------------------------
from deltalib import design as design_mod  # noqa: E402
from deltalib import level1 as level1_mod  # noqa: E402
from deltalib.config import ConfigError, DesignConfig, config_from_dict  # noqa: E402


@pytest.mark.parametrize("table, key", [
    ({"min_type1": 1.5}, "workspace.min_type1"), ({"min_type2": "a"}, "workspace.min_type2"),
    ({"theta1_range_deg": [30, 10]}, "workspace.theta1_range_deg"),
    ({"passive_cone_deg": -5}, "workspace.passive_cone_deg"),
])
def test_config_rejects_bad_margins_naming_the_key(table, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict({"workspace": table})


def test_config_margins_round_trip():
    c = config_from_dict({"workspace": {"min_type1": 0.1, "min_type2": 0.2, "theta1_range_deg": [-40, 80],
                                        "passive_cone_deg": 45}})
    assert c.limits == Limits(0.1, 0.2, (-40.0, 80.0), 45.0)
    ws = c.as_dict()["workspace"]
    assert ws["min_type1"] == 0.1 and ws["theta1_range_deg"] == [-40.0, 80.0] and ws["passive_cone_deg"] == 45.0
    assert DesignConfig().limits.trivial


def test_trivial_margins_cost_nothing(monkeypatch):
    """With no margin and no joint limit the usable check is never run."""
    def boom(*a, **k):
        raise AssertionError("usable check ran")
    monkeypatch.setattr(level1_mod, "usable_margin", boom)
    cfg = DesignConfig(grid=(8, 8, 5))
    f, gv = design_mod.evaluate_design(Geometry(**dict(zip("abRr", (39.9863, 79.9235, 10.0166, 9.9834)))), cfg)
    assert len(gv) == 3
    assert design_mod.DeltaDesignProblem(cfg).n_ieq_constr == 3
    assert design_mod.DeltaDesignProblem(cfg.replace(min_type2=0.1)).n_ieq_constr == 4


def test_usable_margin_matches_pose_check():
    g = Geometry(a=40.0, b=60.0, R=12.0, r=9.0)
    cfg = DesignConfig(min_type1=0.05, min_type2=0.05)
    pts = box_grid(cfg.box, g.home, (11, 11, 9)).reshape(-1, 3)
    t1, t2 = singularity_measures(g, pts)
    assert design_mod.usable_margin(g, cfg) == pytest.approx(max(0.05 - t1.min(), 0.05 - t2.min()))


@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_design_with_margins_members_keep_them_over_the_full_grid(backend):
    cfg = DesignConfig(population=8, generations=4, grid=(16, 16, 9), min_type1=0.15, min_type2=0.3, seed=3)
    res = design_mod.design(cfg, backend=backend)
    assert any(m.usable for m in res.members)
    for m in res.members:
        pts = box_grid(cfg.box, m.geometry.home, cfg.grid).reshape(-1, 3)
        t1, t2 = singularity_measures(m.geometry, pts)           # independent of deltalib.usable
        assert m.min_type1 == pytest.approx(t1.min()) and m.min_type2 == pytest.approx(t2.min())
        assert m.usable == bool(t1.min() >= 0.15 and t2.min() >= 0.3 and pose_check(m.geometry, pts).ok.all())
        d = m.as_dict()
        assert d["min_type1"] == pytest.approx(t1.min()) and d["min_type2"] == pytest.approx(t2.min())
    assert res.selected.usable
    assert res.level1.constraints.shape[1] == 4 and np.all(res.level1.constraints <= 0)


def test_cli_design_json_carries_the_measures_and_rejects_bad_margins(tmp_path):
    import json
    import subprocess
    import sys

    def run(*args):
        return subprocess.run([sys.executable, "-m", "deltalib", *args], capture_output=True, text=True,
                              timeout=300)
    cfg = tmp_path / "m.toml"
    cfg.write_text("[workspace]\ngrid = [6, 6, 4]\nmin_type1 = 0.15\nmin_type2 = 0.3\n"
                   "[ga]\npopulation = 8\ngenerations = 3\nseed = 2\n")
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for m in out["pareto"]:
        g = Geometry(a=m["a"], b=m["b"], R=m["R"], r=m["r"])
        t1, t2 = singularity_measures(g, box_grid((40, 40, 30), g.home, (6, 6, 4)).reshape(-1, 3))
        assert m["min_type1"] == pytest.approx(t1.min()) and m["min_type2"] == pytest.approx(t2.min())
    assert out["selected"]["min_type1"] >= 0.15 and out["selected"]["min_type2"] >= 0.3
    cfg.write_text("[workspace]\nmin_type2 = 3\n")
    p = run("design", "--config", str(cfg), "--json")
    assert p.returncode == 2 and "workspace.min_type2" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_design_without_margins_reports_the_measures_too():
    cfg = DesignConfig(population=8, generations=3, grid=(10, 10, 6), seed=4)
    res = design_mod.design(cfg)
    assert res.level1.constraints.shape[1] == 3
    for m in res.members:
        t1, t2 = singularity_measures(m.geometry, box_grid(cfg.box, m.geometry.home, cfg.grid).reshape(-1, 3))
        assert m.usable and m.min_type1 == pytest.approx(t1.min()) and m.min_type2 == pytest.approx(t2.min())


# --- the compiled pose check (deltalib.kernels.singular) --------------------------------------
from deltalib.backend import HAVE_NUMBA  # noqa: E402
from deltalib.errors import UnreachableError  # noqa: E402
from deltalib.usable import grid_measures, reject_unusable  # noqa: E402

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")


def _random_case(rng):
    g = Geometry(a=rng.uniform(15, 45), b=rng.uniform(55, 95), R=rng.uniform(10, 20), r=rng.uniform(5, 10))
    # boxes from small to larger than W about a random centre: in W, outside W, near both kinds
    # of singularity
    grid = box_grid(rng.uniform(5, 160, 3), g.home + rng.normal(0, 15, 3), tuple(rng.integers(3, 12, 3)))
    lim = Limits(rng.uniform(0, 0.3), rng.uniform(0, 0.4),
                 tuple(sorted(rng.uniform(-60, 90, 2))) if rng.random() < 0.7 else None,
                 rng.uniform(10, 70) if rng.random() < 0.7 else None)
    return g, grid, lim


@needs_numba
def test_compiled_pose_check_agrees_with_numpy_on_random_grids():
    rng = np.random.default_rng(11)
    worst, seen = 0.0, dict(unreachable=0, usable=0, failing=0)
    for _ in range(60):
        g, grid, lim = _random_case(rng)
        ref = pose_check(g, grid, lim, backend="numpy")
        got = pose_check(g, grid, lim, backend="numba")
        for name in ("ok", "reachable", "working", "assembly", "joints"):
            assert np.array_equal(getattr(ref, name), getattr(got, name)), name
        for name in ("type1", "type2"):
            x, y = getattr(ref, name), getattr(got, name)
            assert x.shape == y.shape == grid.shape[:-1]
            assert np.array_equal(np.isnan(x), np.isnan(y))
            m = ~np.isnan(x)
            rel = np.abs(x[m] - y[m]) / np.maximum(np.abs(x[m]), 1e-15)
            worst = max(worst, float(rel.max(initial=0.0)))
        seen["unreachable"] += int((~ref.reachable).sum())
        seen["usable"] += int(ref.ok.sum())
        seen["failing"] += int((ref.reachable & ~ref.ok).sum())
    assert worst <= 1e-12, worst
    assert min(seen.values()) > 100, seen          # the cases cover every outcome
    # the measures over a grid in W agree with deltalib.kinematics.singularity_measures
    g = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
    pts = box_grid((40, 40, 30), g.home, (20, 20, 12))
    for x, y in zip(singularity_measures(g, pts), grid_measures(g, pts, backend="numba")):
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=0)


@needs_numba
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_grid_measures_name_the_bad_point_as_singularity_measures(backend):
    pts = box_grid((40.0, 40.0, 30.0), G.home, (5, 4, 3)).copy()
    pts[3, 2, 1] = [500.0, 0.0, 10.0]                       # outside W
    pts[4, 1, 2] = [300.0, 0.0, 10.0]                       # outside W too, later in C order
    with pytest.raises(UnreachableError) as ref:
        singularity_measures(G, pts)
    with pytest.raises(UnreachableError) as got:
        grid_measures(G, pts, backend=backend)
    assert str(got.value) == str(ref.value)
    assert got.value.index == ref.value.index == (3, 2, 1) and got.value.leg == ref.value.leg
    assert got.value.measure == pytest.approx(ref.value.measure, rel=1e-12)
    pts[0, 1, 0] = [np.nan, 0.0, 0.0]
    with pytest.raises(InputError) as ref:
        singularity_measures(G, pts)
    with pytest.raises(InputError) as got:
        grid_measures(G, pts, backend=backend)
    assert str(got.value) == str(ref.value) and got.value.index == (0, 1, 0)


@needs_numba
def test_compiled_pose_check_runs_through_the_backend_and_raise_first():
    import inspect

    from deltalib import backend as be
    from deltalib import usable

    assert be.kernels("singular").pose_map is be.kernels(module="singular").pose_map
    src = inspect.getsource(usable)
    assert 'kernels("singular")' in src and "raise_first(" in src
    assert "import deltalib.kernels" not in src and "from .kernels" not in src


def _independent_usable(m, cfg):
    """The margins over the whole grid, with deltalib.kinematics (no deltalib.usable)."""
    pts = box_grid(cfg.box, m.geometry.home, cfg.grid).reshape(-1, 3)
    t1, t2 = singularity_measures(m.geometry, pts)
    return t1.min(), t2.min(), bool(t1.min() >= cfg.limits.min_type1 and t2.min() >= cfg.limits.min_type2)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_design_returns_only_members_that_keep_the_margins_over_the_whole_grid(backend, monkeypatch):
    """Level 1 is given a weaker coarse-grid check (a third of the margins), so that its
    Pareto set holds designs that break the margins; the cascade must drop them, say why,
    and return only members that keep the margins at every point of the grid of W_P."""
    weak = design_mod.usable_margin
    monkeypatch.setattr(level1_mod, "usable_margin",
                        lambda g, c, n=None: weak(g, c.replace(min_type1=0.05, min_type2=0.1), n))
    cfg = DesignConfig(population=12, generations=10, grid=(12, 12, 8), min_type1=0.15, min_type2=0.3, seed=2)
    res = design_mod.design(cfg, backend=backend)
    assert len(res.members) + len(res.rejected) == len(res.level1)
    assert res.members and res.rejected                      # both outcomes occur
    for m in res.members:
        t1, t2, keeps = _independent_usable(m, cfg)
        assert keeps and m.usable and m.min_type1 == pytest.approx(t1, rel=1e-12)
        pts = box_grid(cfg.box, m.geometry.home, cfg.grid).reshape(-1, 3)
        assert pose_check(m.geometry, pts, cfg.limits, backend="numpy").ok.all()
    kept = {m.geometry.as_dict()["a"] for m in res.members}
    for r in res.rejected:
        g = Geometry(a=r["a"], b=r["b"], R=r["R"], r=r["r"])
        assert r["a"] not in kept
        pts = box_grid(cfg.box, g.home, cfg.grid).reshape(-1, 3)
        t1, t2 = singularity_measures(g, pts)
        assert r["min_type1"] == pytest.approx(t1.min(), rel=1e-12)
        assert r["min_type2"] == pytest.approx(t2.min(), rel=1e-12)
        breaks = {"type I margin": t1.min() < 0.15, "type II margin": t2.min() < 0.3}
        assert breaks.get(r["reason"], not pose_check(g, pts, cfg.limits, backend="numpy").ok.all())
        assert r["reason"] in r["detail"] or "min_type" in r["detail"]
    d = res.as_dict()
    assert d["n_rejected"] == len(res.rejected) == len(d["rejected"])
    assert len(d["pareto"]) == len(res.members) and all(m["usable"] for m in d["pareto"])
    assert res.rejected_line().startswith(f"rejected: {len(res.rejected)} ")
    assert res.selected in res.members


def test_reject_unusable_keeps_order_and_reports_every_test():
    class M:  # a member as deltalib.design.Member: geometry, usable, objectives
        def __init__(self, g, usable):
            self.geometry, self.usable, self.objectives = g, usable, {"kappa_W": 1.0}
    box, n = (40.0, 40.0, 30.0), (7, 7, 5)
    pts = box_grid(box, G.home, n).reshape(-1, 3)
    t1, _ = singularity_measures(G, pts)
    lim = Limits(min_type1=t1.min() + 1e-3)
    ms = [M(G, True), M(G, False), M(G, True)]
    kept, rejected = reject_unusable(ms, box, n=n, limits=lim)
    assert kept == (ms[0], ms[2]) and len(rejected) == 1
    r = rejected[0]
    assert r["reason"] == "type I margin" and r["min_type1"] == pytest.approx(t1.min())
    assert f"{t1.min():.6g}" in r["detail"] and r["point"] is not None
    far = reject_unusable([M(G, False)], (300.0, 300.0, 300.0), n=(3, 3, 3), limits=lim)[1][0]
    assert far["reason"] == "outside W" and far["min_type1"] is None and "outside W" in far["detail"]
