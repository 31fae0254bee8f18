"""Chapter 10's studies and figures (deltalib.book.calibration): the studies' numbers
against direct computations, and the figures in the book's style (a light card, the
title kept, legends outside the plot, trace types the book's plotly bundle draws)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deltalib import Geometry
from deltalib import calibration as cal
from deltalib import robot as rb
from deltalib.book import calibration as bc
from deltalib.book.figures import TRACES_2D
from deltalib.calibration import plan as pl

NOMINAL = rb.Robot.nominal(Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834), unit="cm")
BOX = (40.0, 40.0, 30.0)
TOL = (0.01, math.radians(0.01), math.radians(0.05))


@pytest.fixture(scope="module")
def small():
    cands = pl.candidates(NOMINAL, BOX, n=200)
    pts = NOMINAL.home + np.array([[0, 0, 0], [10, -5, 8], [-12, 9, -10], [15, 15, 14.0]])
    loop = bc.before_after(NOMINAL, TOL, pts, cands, counts=(12, 20), noises=(0.001,), robots=2)
    study = bc.planned_vs_random(NOMINAL, cal.built_robot(NOMINAL, *TOL, seed=3), 15, cands, pts,
                                 repeats=3)
    plan_z = pl.plan(NOMINAL, 30, BOX, cands=cands, z_only=True)
    heights = bc.height_comparison(NOMINAL, TOL, plan_z.theta, pts, NOMINAL.home[2] + 15,
                                   noise=0.0005, robots=1, bed_n=5)
    return cands, pts, loop, study, heights


def test_pose_errors_are_what_the_real_robot_does_with_the_models_angles():
    real = cal.built_robot(NOMINAL, *TOL, seed=1)
    P = NOMINAL.home + np.array([[3.0, -2.0, 5.0], [0.0, 0.0, 0.0]])
    e = bc.pose_errors(real, NOMINAL, P)
    np.testing.assert_allclose(e, rb.fk(real, rb.ik(NOMINAL, P)) - P, atol=1e-15)
    assert np.all(np.abs(bc.pose_errors(real, real, P)) < 1e-12)


def test_the_studies_numbers(small):
    cands, pts, loop, study, heights = small
    assert loop.before.shape == (2, len(pts)) and loop.after.shape == (1, 2, 2, len(pts))
    real = cal.built_robot(NOMINAL, *TOL, seed=0)
    np.testing.assert_allclose(loop.before[0], np.linalg.norm(bc.pose_errors(real, NOMINAL, pts), axis=1))
    assert np.all(loop.after.max(axis=-1) < 0.2 * loop.before.max(axis=-1))
    assert len(study.names) == 24 and study.spread_planned.shape == (24,)
    assert study.o1_planned > study.o1_random.max()
    # deltalib's calibration and Klipper's on the same heights, and "before" is the nominal
    assert heights.wp_max.shape == (1, len(bc.METHODS))
    np.testing.assert_allclose(heights.wp_max[0, 0], np.linalg.norm(
        bc.pose_errors(cal.built_robot(NOMINAL, *TOL, seed=0), NOMINAL, pts), axis=1).max())
    assert np.all(heights.bed_rms[:, 1:] < heights.bed_rms[:, :1])


def _figures(small):
    cands, pts, loop, study, heights = small
    idt = cal.identifiability(NOMINAL, cal.simulate(NOMINAL, cands.theta[:40]))
    return {
        "singular_values_figure": bc.singular_values_figure({"x, y, z": idt.singular_values}, 1e-6),
        "plan_figure": bc.plan_figure(cands.points, cands.points[:10], cands.points[10:20]),
        "planned_vs_random_figure": bc.planned_vs_random_figure(study),
        "before_after_figure": bc.before_after_figure(loop),
        "bed_maps_figure": bc.bed_maps_figure(heights),
        "height_profile_figure": bc.height_profile_figure(heights),
    }


def test_every_figure_function_is_drawn_in_the_books_style(small):
    figs = _figures(small)
    assert set(figs) == {n for n in bc.__all__ if n.endswith("_figure")}
    for name, fig in figs.items():
        layout = fig.layout
        assert layout.paper_bgcolor == "white", name
        assert layout.title.text, name
        assert {t.type for t in fig.data} <= set(TRACES_2D), name
        if any(t.showlegend is not False for t in fig.data) and len(fig.data) > 1 \
                and name != "bed_maps_figure":
            assert layout.legend.y is not None and layout.legend.y < 0, name
