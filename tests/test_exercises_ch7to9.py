"""The worked solutions of the exercises of chapters 7-9 agree with the library.

Each test runs the solution's method, on inputs small enough for the unit tests, and
compares it with the library function that the chapter's check cell calls; and the claims
that the solutions make in prose (equal radius deviations cancel exactly) are checked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from deltalib import Geometry, casestudy, interval
from deltalib import tolerance as tl
from deltalib.book.exercises import NotYet, check
from deltalib.workspace import box_grid

G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
TARGETS = np.array(casestudy.TARGETS)


def test_7_2_certified_eps_from_the_bounds_by_hand():
    # eq. eq-interval-epscert applied by hand to a certificate, against certified_eps
    size, center = (6.0, 6.0, 4.0), G_STAR.home + [5.0, 3.0, 2.0]
    eps_t = math.radians(0.05)
    res = interval.certified_eps(G_STAR, size, center, targets=TARGETS / 20, eps_trial=eps_t,
                                 rtol=0.2, max_boxes=40)
    cert = res.certificate
    by_hand = min(cert.eps_rad, float(np.min((TARGETS / 20) / (cert.upper / cert.eps_rad))))
    assert by_hand < eps_t          # the tightened targets bind: the formula is exercised
    check("7.2", math.degrees(by_hand), math.degrees(res.eps_certified), rtol=1e-9)
    with pytest.raises(NotYet):
        check("7.2", math.degrees(cert.eps_rad), math.degrees(res.eps_certified), rtol=1e-9)


def test_8_1_equal_radius_deviations_cancel_exactly():
    pts = box_grid((20.0, 20.0, 10.0), G_STAR.home, (3, 3, 3)).reshape(-1, 3)
    for leg in range(1, 4):
        q = tl.deviation(**{f"R_{leg}": 1.0, f"r_{leg}": 1.0})   # delta R_i = delta r_i = 1 cm
        assert np.abs(tl.pose_error(G_STAR, pts, q)).max() < 1e-9
        q = tl.deviation(**{f"R_{leg}": 1.0})                    # delta R_i alone moves the platform
        assert np.abs(tl.pose_error(G_STAR, pts, q)).max() > 1e-2
    # with the base joint rotated they do not
    q = tl.deviation(R_1=1.0, r_1=1.0, phi_1=math.radians(1.0))
    q_r = tl.deviation(phi_1=math.radians(1.0))
    assert not np.allclose(tl.pose_error(G_STAR, pts, q), tl.pose_error(G_STAR, pts, q_r))


def test_8_2_brent_by_hand_equals_allowable_length():
    grid = (3, 3, 3)
    pts = box_grid(casestudy.BOX, G_STAR.home, grid).reshape(-1, 3)
    half = TARGETS / 2

    def wc_at(T):
        return tl.worst_case(G_STAR, pts, tl.tolerance_vector(T)).estimate.array().max(axis=0)[:3]

    T_full = tl.allowable_length(G_STAR, TARGETS, box=casestudy.BOX, grid=grid).tol_length
    roots = [brentq(lambda T: wc_at(T)[k] - half[k], 0.0, T_full, xtol=1e-13)
             for k in range(3) if wc_at(T_full)[k] > half[k]]
    expected = tl.allowable_length(G_STAR, half, box=casestudy.BOX, grid=grid).tol_length
    check("8.2", min(roots), expected, rtol=1e-6)  # raises NotYet when they differ
    # the first-order prediction T_d / 2 is close but a little below the exact answer
    assert 0.5 * T_full == pytest.approx(expected, rel=0.02) and 0.5 * T_full < expected
