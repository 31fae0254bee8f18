"""The chapters' studies: computations that exist to be shown in the book, not to design.

* :func:`grid_study` (chapter 5, Level 1): kappa_s^W and eta_s^W of one design on finer and
  finer grids of W_P, behind the thesis's choice of 256,000 points (section 6.1).
* :func:`compare_containment` (section 6.4): the eight-corner test, the sampled whole-box
  check and the certified paving side by side, with their wall times.
* :func:`cost_comparison` (section 6.4): wall time and work of Level 2 beside the interval
  methods on one design.

Times are wall-clock seconds of one run (``time.perf_counter``); lengths in the
geometry's unit (cm in the case study).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from .. import casestudy
from ..design import level2, prescribed_points
from ..errors import DeltaError, UnreachableError
from ..geometry import Geometry
from ..interval import certified_eps, certify_box
from ..stiffness import workspace_indices
from ..workspace import box_check

__all__ = ["GridStudy", "grid_study", "compare_containment", "cost_comparison"]


class GridStudy(NamedTuple):
    """Result of :func:`grid_study`: ``counts``, ``kappa_W``, ``eta_W`` over the grids on
    which every point is reachable and regular, and ``failures``, a list of
    (count, message) for the grids on which some point is not."""

    counts: np.ndarray
    kappa_W: np.ndarray
    eta_W: np.ndarray
    failures: list


def grid_study(geometry: Geometry, box, grids, center=None) -> GridStudy:
    """kappa_s^W and eta_s^W of one design on successively finer grids of W_P, for the
    grid-convergence study behind the thesis's choice of 256,000 points (section 6.1).

    A grid with a point outside W (or singular) is not dropped silently: it is listed in
    ``failures`` with the error that names the point."""
    counts, kap, eta, failures = [], [], [], []
    for n in grids:
        try:
            k, e = workspace_indices(geometry, prescribed_points(geometry, box, center, n))
        except DeltaError as exc:
            failures.append((int(np.prod(n)), str(exc)))
            continue
        counts.append(int(np.prod(n)))
        kap.append(k)
        eta.append(e)
    return GridStudy(np.array(counts), np.array(kap), np.array(eta), failures)


def compare_containment(designs: dict, size, *, tol: float = 1.0, n: int = 21) -> list[dict]:
    """The three answers to "is W_P inside W?" for each design, each W_P centred at home.

    ``designs`` maps a name to a :class:`Geometry`.  For each, one dict with the thesis's
    eight-corner test (``corners_inside``), the sampled whole-box search of
    :func:`deltalib.workspace.box_check` (``sampled_inside``, ``sampled_point``: a point
    found outside, ``sampled_seconds``) and the certified paving of
    :func:`deltalib.interval.certify_box` (``certified``: its verdict, ``witness``,
    ``n_boxes``, ``certified_seconds``, ``outside_volume``, ``boundary_volume``; or the
    error message when the whole box is unreachable).  ``n``: grid points per axis of the sampled search.
    """
    rows = []
    for name, g in designs.items():
        t0 = time.perf_counter()
        chk = box_check(g, size, n=n)
        t1 = time.perf_counter()
        row = {"name": name, "geometry": g, "corners_inside": chk.corners_inside,
               "sampled_inside": chk.box_inside, "sampled_point": chk.outside_point,
               "sampled_seconds": t1 - t0}
        try:
            pav = certify_box(g, size, tol=tol)
        except UnreachableError as exc:
            row.update(certified="unreachable", witness=None, n_boxes=0, certified_seconds=math.nan,
                       outside_volume=float(np.prod(size)), boundary_volume=0.0, why=str(exc))
        else:
            row.update(certified=pav.verdict, witness=pav.witness, n_boxes=pav.n_boxes,
                       certified_seconds=pav.seconds, outside_volume=pav.volumes[2],
                       boundary_volume=pav.volumes[1], why=None)
        rows.append(row)
    return rows


def cost_comparison(geometry: Geometry, targets, size, center=None, *, grid=casestudy.GRID,
                    tol: float = 1.0, rtol: float = 0.05, max_boxes: int = 20000) -> dict:
    """Wall time and work of the cascade's Level 2 beside the interval methods, one run.

    * ``level2``: :func:`deltalib.design.level2` (Brent's method on the grid ``grid`` of
      W_P, Algorithm 1 at every point): ``eps_d_rad``, ``seconds``, ``points``.
    * ``containment``: :func:`deltalib.interval.certify_box` (SIVIA with width ``tol``):
      ``verdict``, ``seconds``, ``n_boxes``; and the sampled check ``sampled_seconds``.
    * ``accuracy``: :func:`deltalib.interval.certified_eps` at the Level 2 eps_d:
      ``eps_certified_rad``, ``refuted``, ``upper``, ``lower`` (at eps_d), ``seconds``,
      ``n_boxes``, ``converged`` and the :class:`deltalib.interval.AccuracyCertificate`
      itself (``certificate``).
    Same design, same targets, same machine, one after the other.
    """
    center = geometry.home if center is None else np.asarray(center, float)
    out = {}
    t0 = time.perf_counter()
    l2 = level2(geometry, targets, box=size, center=center, grid=grid)
    out["level2"] = {"eps_d_rad": l2.eps_d_rad, "axis": l2.axis, "seconds": time.perf_counter() - t0,
                     "points": int(np.prod(grid))}
    t0 = time.perf_counter()
    chk = box_check(geometry, size, center)
    sampled = time.perf_counter() - t0
    pav = certify_box(geometry, size, center, tol=tol)
    out["containment"] = {"verdict": pav.verdict, "seconds": pav.seconds, "n_boxes": pav.n_boxes,
                          "sampled_inside": chk.box_inside, "sampled_seconds": sampled}
    res = certified_eps(geometry, size, center, targets=targets, eps_trial=l2.eps_d_rad,
                        rtol=rtol, max_boxes=max_boxes)
    cert = res.certificate
    out["accuracy"] = {"eps_certified_rad": res.eps_certified, "refuted": res.refuted,
                       "upper": cert.upper, "lower": cert.lower, "seconds": cert.seconds,
                       "n_boxes": cert.n_boxes, "converged": cert.converged, "rtol": rtol,
                       "certificate": cert}
    return out
