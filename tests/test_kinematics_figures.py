"""The chapter 2 figures draw what the kinematics says."""

from __future__ import annotations

import numpy as np
import pytest

from deltalib import Geometry, UnreachableError, casestudy, ik
from deltalib.book import figures
from deltalib.book.thesis import h_as_printed

CASE = Geometry(a=30, b=70, R=20, r=10)


def test_robot_points_close_the_loops():
    P = CASE.home + [6.0, -4.0, 5.0]
    k = figures.robot_points(CASE, P)
    assert np.allclose(np.linalg.norm(k["B"] - k["A"], axis=1), CASE.a)
    assert np.allclose(np.linalg.norm(k["C"] - k["B"], axis=1), CASE.b)
    # both bars of every parallelogram have length b and stay parallel (pure translation)
    bars = k["C2"] - k["B2"]
    assert np.allclose(np.linalg.norm(bars, axis=-1), CASE.b)
    assert np.allclose(bars[:, 0], bars[:, 1])
    assert np.allclose(k["theta"], ik(CASE, P))
    with pytest.raises(UnreachableError):
        figures.robot_points(CASE, [0, 0, 500])


def test_robot_figure_and_path_slider():
    fig = figures.robot_figure(CASE, CASE.home)
    assert len(fig.data) == 6 and fig.layout.scene.zaxis.range[0] > fig.layout.scene.zaxis.range[1]
    pts = CASE.home + np.array([[0, 0, 0], [10, 0, 0], [0, 10, 5]])
    fig = figures.robot_path_slider(CASE, pts, labels=["a", "b", "c"])
    assert len(fig.frames) == 3 and len(fig.layout.sliders[0].steps) == 3
    last = fig.frames[2].data[5]
    assert np.allclose([last.x[0], last.y[0], last.z[0]], pts[2])


def test_workspace_presets_toggle_one_design_at_a_time():
    gs = [CASE, Geometry(a=40, b=80, R=10, r=10)]
    fig = figures.workspace_presets(gs, ["one", "two"], box=casestudy.BOX, n=11)
    assert len(fig.data) == 4
    vis = [b.args[0]["visible"] for b in fig.layout.updatemenus[0].buttons]
    assert vis == [[True, True, False, False], [False, False, True, True]]


def test_workspace_slice_has_both_regions():
    fig = figures.workspace_slice(CASE, CASE.home[2], printed=h_as_printed, n=41)
    ours, printed = (np.asarray(t.z) for t in fig.data)
    X, Y = np.meshgrid(fig.data[0].x, fig.data[0].y, indexing="xy")
    pts = np.stack([X, Y, np.full_like(X, CASE.home[2])], -1)
    _, solvable = ik(CASE, pts, invalid="nan")
    assert np.array_equal(ours <= 0, solvable)  # the drawn zero level bounds the IK region
    assert ((printed <= 0) != solvable).any()


def test_workspace_section_marks_the_boxes():
    fig = figures.workspace_section(CASE, boxes=[("box", (40, 40, 38), CASE.home)],
                                  points=[("outside", CASE.home - [0, 0, 19])], n=41)
    assert len(fig.data) == 3
    assert min(fig.data[1].y) == pytest.approx(CASE.home[2] - 19)
    assert fig.layout.yaxis.autorange == "reversed"
