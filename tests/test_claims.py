"""Statements of the chapters that a computation backs, computed here, so that the prose
cannot drift from the numbers (the chapters print the same values through ``{eval}``).

* chapter 6 and examples/buildable.toml: what the type II margin |det Jp| >= 0.3 bounds;
* the type I singularity: sin theta_3i = 0 too, on the boundary of W;
* chapter 9: which requirements of the atlas have a design is counted, not written.
"""

import math
import re
import tomllib
from pathlib import Path

import nbformat
import numpy as np
import pytest

from deltalib import casestudy
from deltalib.geometry import Geometry
from deltalib.kinematics import ik, jacobian_factors, singularity_measures
from deltalib.stiffness import stiffness_indices
from deltalib.usable import compliance_amplification, largest_type2_amplification
from deltalib.workspace import h

ROOT = Path(__file__).resolve().parents[1]
G = Geometry(**dict(zip("abRr", casestudy.SELECTED)))


def unit_rows(rng, n):
    m = rng.normal(size=(n, 3, 3))
    return m / np.linalg.norm(m, axis=-1, keepdims=True)


def tilted_triple(alpha):
    """Three unit vectors 120 degrees apart about the vertical, tilted by alpha from it."""
    phi = np.radians([0.0, 120.0, 240.0])
    return np.stack([np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi),
                     np.full(3, np.cos(alpha))], axis=-1)


def test_sigma_min_of_unit_rows_is_at_least_two_thirds_of_det():
    """sigma_1^2 + sigma_2^2 + sigma_3^2 = 3 for unit rows, so sigma_1 sigma_2 <= 3/2 and
    sigma_min >= 2 |det| / 3; the amplification 1/sigma_min^2 stays within
    largest_type2_amplification(|det|) <= 9 / (4 det^2)."""
    m = unit_rows(np.random.default_rng(7), 200_000)
    s = np.linalg.svd(m, compute_uv=False)
    det = np.abs(np.linalg.det(m))
    assert np.all(s[:, -1] >= 2.0 * det / 3.0 * (1 - 1e-12))
    bound = np.array([largest_type2_amplification(d) for d in det[det > 1e-3]])
    amp = 1.0 / s[det > 1e-3, -1] ** 2
    assert np.all(amp <= bound * (1 + 1e-9))
    assert np.all(bound <= 9.0 / (4.0 * det[det > 1e-3] ** 2) * (1 + 1e-12))


def test_the_tilted_triple_reaches_the_largest_amplification_at_det_0_3():
    """At |det Jp| = 0.3 the amplification reaches 24.3, more than twice the 1/0.3^2 = 11
    that chapter 6 once stated: the margin bounds it by 25, not 11."""
    from scipy.optimize import brentq

    alpha = brentq(lambda a: abs(np.linalg.det(tilted_triple(a))) - 0.3, math.radians(60), math.radians(89.9))
    s = np.linalg.svd(tilted_triple(alpha), compute_uv=False)
    amp = 1.0 / s[-1] ** 2
    assert amp == pytest.approx(largest_type2_amplification(0.3), rel=1e-9)
    assert 24.3 < amp < 24.4 < 9.0 / (4.0 * 0.3**2) == pytest.approx(25.0)
    assert amp > 2 * (1.0 / 0.3**2)
    assert largest_type2_amplification(1.0) == pytest.approx(1.0)  # orthonormal rows


def test_compliance_amplification_bounds_kappa():
    """kappa_s = 1/sigma_min(K) <= amplification * max_i J_theta,ii^2 / k at every point."""
    pts = G.home + np.random.default_rng(3).uniform(-15, 15, size=(2000, 3))
    amp = compliance_amplification(G, pts)
    n, dtheta = jacobian_factors(G, pts)
    np.testing.assert_allclose(amp, 1.0 / np.linalg.svd(n, compute_uv=False)[:, -1] ** 2, rtol=1e-12)
    kappa, _ = stiffness_indices(G, pts)
    assert np.all(kappa <= amp * np.max(dtheta**2, axis=-1) * (1 + 1e-9))


def test_buildable_example_states_the_true_bound():
    """examples/buildable.toml's comment on min_type2 names the computed amplification."""
    text = (ROOT / "examples" / "buildable.toml").read_text()
    m2 = tomllib.loads(text)["workspace"]["min_type2"]
    assert f"{largest_type2_amplification(m2):.3g}" in text
    assert "= 11" not in text


def test_type1_is_reached_where_a_distal_link_is_parallel_to_its_motor_axis():
    """sin theta_3i = 0: leg 1's distal link along its motor axis (the y axis for phi = 0),
    with its arm at any angle: the type I measure is 0 there, and the point is on the
    boundary of W (h_1 = 0), though no leg is stretched or folded."""
    th = math.radians(30.0)
    B1 = np.array([G.R + G.a * math.cos(th), 0.0, G.a * math.sin(th)])  # the elbow of leg 1
    P = B1 + np.array([0.0, G.b, 0.0]) - np.array([G.r, 0.0, 0.0])     # C_1 - B_1 = (0, b, 0)
    t1, _ = singularity_measures(G, P)
    assert t1 == pytest.approx(0.0, abs=1e-7)
    assert abs(h(G, P[None])[0, 0]) <= 1e-9 * (4 * G.a**2 * G.b**2)
    assert ik(G, P)[0] == pytest.approx(th, abs=1e-5)  # the arm is at 30 degrees, not stretched


def _source(name, kind=None):
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    return "\n".join(c.source for c in nb.cells if kind is None or c.cell_type == kind)


@pytest.mark.parametrize("stale", [
    "1/0.3^2 \\approx 11",                  # chapter 6: the amplification is 24.3 (bound 25)
    "Every requirement of this atlas has a design",       # chapter 9: counted, not written
    "even the largest box here\nkeeps a design",
    "is a ridge",                           # chapter 9: a 12 x 40 GA does not show it
    "where the errors and\n$\\kappa$ are largest",        # the type II surfaces do it
    "restricting the\nargument to the faces and edges",   # chapter 3: the step does not hold
])
def test_corrected_statements_are_gone(stale):
    text = "\n".join(_source(n, "markdown") for n in ("03_error_models.ipynb", "06_case_study.ipynb",
                                                      "09_design_atlas.ipynb"))
    assert stale not in text


def test_chapter_9_counts_the_requirements_without_a_design():
    """The sentences on feasibility follow the atlas's count (AtlasResult.n_infeasible)."""
    code, prose = _source("09_design_atlas.ipynb", "code"), _source("09_design_atlas.ipynb", "markdown")
    assert "res.n_infeasible" in code and "res.infeasible" in code
    for name in ("n_infeasible_txt", "largest_box_txt", "ex_boxes_txt"):
        assert re.search(r"\{eval\}`" + name + "`", prose), name
