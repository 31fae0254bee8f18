"""Chapter 10 (calibration): the studies it runs and the figures it draws.

Studies (plain numbers, seeded):

* :func:`pose_errors`: what a controller's model leaves over a set of points: the
  controller commands ik(model, P) and the real robot goes to fk(real, .);
* :func:`before_after`: built robots measured at planned poses, calibrated, and their
  errors over W_P before and after, for several numbers of poses and noise levels;
* :func:`planned_vs_random`: the spread of the identified parameters and the error over
  W_P over repeated simulated measurements, planned poses against random ones;
* :func:`height_comparison`: Klipper's height-only calibration (4 and 7 parameters) and
  deltalib's least squares on the same simulated heights.

Figures (plotly, the book's card style of :mod:`deltalib.book.figures`): the singular
values of the identification Jacobian, the planned poses, planned against random, the
errors before and after calibration, and the bed's height error after each method.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .. import calibration as cal
from .. import robot as rb
from ..calibration import klipper as kl
from ..calibration import plan as pl
from .figures import _LEGEND_BELOW, _card

__all__ = ["pose_errors", "BeforeAfter", "before_after", "PlannedVsRandom", "planned_vs_random",
           "HeightComparison", "height_comparison", "singular_values_figure", "plan_figure",
           "planned_vs_random_figure", "before_after_figure", "bed_maps_figure",
           "height_profile_figure", "METHODS"]


def pose_errors(real: rb.Robot, model: rb.Robot, points) -> np.ndarray:
    """e (n, 3) = fk(real, ik(model, P)) - P at points P (n, 3): the error of a robot whose
    controller believes ``model``."""
    P = np.asarray(points, float)
    return rb.fk(real, rb.ik(model, P, backend="numpy"), backend="numpy") - P


# ---------------------------------------------------------------------- studies
class BeforeAfter(NamedTuple):
    """``before`` (robots, points) |e| with the nominal model; ``after`` (noises, counts,
    robots, points) |e| with the calibrated one; the settings ``counts``, ``noises``."""

    before: np.ndarray
    after: np.ndarray
    counts: tuple
    noises: tuple
    validation: np.ndarray  # (noises, counts, robots) held-out rms of a k-fold (0 if none)


def before_after(nominal: rb.Robot, tol, points, cands, *, counts=(15, 30, 60),
                 noises=(0.0005, 0.001, 0.002), robots: int = 10, seed: int = 0,
                 folds: int = 0) -> BeforeAfter:
    """``robots`` robots built within ``tol`` (:func:`deltalib.calibration.built_robot`'s
    three tolerances), each measured (x, y, z) at the D-optimal plan of each count among
    ``cands`` with each noise, calibrated, and judged over ``points``."""
    plans = {n: pl.plan(nominal, n, (1.0, 1.0, 1.0), cands=cands, seed=seed) for n in counts}
    built = [cal.built_robot(nominal, *tol, seed=seed + k) for k in range(robots)]
    before = np.stack([np.linalg.norm(pose_errors(r, nominal, points), axis=1) for r in built])
    after = np.zeros((len(noises), len(counts), robots, len(points)))
    val = np.zeros((len(noises), len(counts), robots))
    for a, noise in enumerate(noises):
        for b, n in enumerate(counts):
            for k, real in enumerate(built):
                data = cal.simulate(real, plans[n].theta, noise=noise, seed=1000 * a + 10 * b + k)
                res = cal.calibrate(nominal, data, folds=folds, seed=k)
                after[a, b, k] = np.linalg.norm(pose_errors(real, res.robot, points), axis=1)
                val[a, b, k] = res.validation["rms"] if res.validation else 0.0
    return BeforeAfter(before, after, tuple(counts), tuple(noises), val)


class PlannedVsRandom(NamedTuple):
    """Over ``repeats`` simulated measurements of one robot: the identified parameters'
    standard deviation (scaled units: lengths by the robot's size, angles in radians)
    for planned and random poses, (24,) each, with their ``names``; the largest |e| over
    W_P after each calibration, (repeats,) each; the plan's and the random sets' O1."""

    names: list
    spread_planned: np.ndarray
    spread_random: np.ndarray
    error_planned: np.ndarray
    error_random: np.ndarray
    o1_planned: float
    o1_random: np.ndarray


def planned_vs_random(nominal: rb.Robot, real: rb.Robot, n: int, cands, points, *,
                      noise: float = 0.001, repeats: int = 20, seed: int = 0) -> PlannedVsRandom:
    """N planned poses against N random poses of the same candidates (a new random set
    for every repetition), each measured ``repeats`` times with fresh noise."""
    plan = pl.plan(nominal, n, (1.0, 1.0, 1.0), cands=cands, seed=seed)
    ident = cal.identifiability(nominal, cal.simulate(nominal, plan.theta))
    cols = np.flatnonzero(ident.identified)
    scale = cal.scaling_of(nominal).factors[cols]
    rng = np.random.default_rng(seed)
    est = {"planned": [], "random": []}
    err = {"planned": [], "random": []}
    o1_random = []
    for k in range(repeats):
        pick = rng.choice(len(cands.theta), size=n, replace=False)
        for kind, theta in (("planned", plan.theta), ("random", cands.theta[pick])):
            data = cal.simulate(real, theta, noise=noise, seed=10_000 + 2 * k + (kind == "random"))
            res = cal.calibrate(nominal, data, folds=0)
            if kind == "random":
                o1_random.append(res.identifiability.observability["O1"])
            est[kind].append(res.robot.vector()[cols] / scale)
            err[kind].append(float(np.linalg.norm(pose_errors(real, res.robot, points), axis=1).max()))
    return PlannedVsRandom([rb.NAMES[j] for j in cols], np.std(est["planned"], axis=0),
                           np.std(est["random"], axis=0), np.array(err["planned"]),
                           np.array(err["random"]), float(plan.value), np.array(o1_random))


#: The methods of the height comparison, in the order shown.
METHODS = ("before", "Klipper, 4 parameters", "Klipper, 7 parameters", "deltalib")


class HeightComparison(NamedTuple):
    """Per robot and method (:data:`METHODS`): ``bed_rms`` the RMS height error over the
    bed grid, ``wp_max`` the largest |e| and ``wp_max_z`` the largest |e_z| over W_P,
    ``residual`` the RMS of the fit's height residuals at the measured poses (for
    "before", the nominal model's); ``bed_maps`` (robots, methods, ny, nx) the bed's
    height error; ``z_levels`` and ``z_rms`` (robots, methods, levels) the RMS |e_z| per
    height of the grid of W_P; ``plain_wp_max`` the largest |e| of plain least squares on
    the same heights (no prior); ``klipper_rounds`` (robots, 2) of the descents."""

    bed_rms: np.ndarray
    wp_max: np.ndarray
    wp_max_z: np.ndarray
    residual: np.ndarray
    bed_x: np.ndarray
    bed_y: np.ndarray
    bed_maps: np.ndarray
    z_levels: np.ndarray
    z_rms: np.ndarray
    plain_wp_max: np.ndarray
    klipper_rounds: np.ndarray


def height_comparison(nominal: rb.Robot, tol, theta, points, bed_z: float, *, noise: float,
                      robots: int = 3, seed: int = 0, bed_n: int = 11, bed_half: float = 20.0,
                      prior_std=None) -> HeightComparison:
    """Each of ``robots`` built robots measured in height (z alone, noise ``noise``) at the
    commanded angles ``theta``; calibrated by Klipper's method (4 and 7 parameters, the bed
    at ``bed_z``) and by deltalib's least squares with the tolerances as prior; judged
    over the bed (a ``bed_n`` x ``bed_n`` grid of half-width ``bed_half``) and ``points``."""
    prior = cal.tolerance_prior(*tol) if prior_std is None else prior_std
    xs = np.linspace(-bed_half, bed_half, bed_n)
    X, Y = np.meshgrid(xs, xs)
    bed = np.stack([X.ravel(), Y.ravel(), np.full(X.size, bed_z)], axis=1)
    levels = np.unique(np.round(np.asarray(points)[:, 2], 9))
    m = len(METHODS)
    out = {k: np.zeros((robots, m)) for k in ("bed_rms", "wp_max", "wp_max_z", "residual")}
    maps = np.zeros((robots, m, bed_n, bed_n))
    z_rms = np.zeros((robots, m, len(levels)))
    plain = np.zeros(robots)
    rounds = np.zeros((robots, 2), dtype=int)
    for k in range(robots):
        real = cal.built_robot(nominal, *tol, seed=seed + k)
        data = cal.simulate(real, theta, noise=noise, seed=seed + 100 + k, z_only=True)
        k4 = kl.klipper_calibrate(nominal, data, bed_z=bed_z)
        k7 = kl.klipper_calibrate(nominal, data, bed_z=bed_z, extended=True)
        ours = cal.calibrate(nominal, data, folds=0, prior_std=prior, noise=noise)
        rounds[k] = (k4.rounds, k7.rounds)
        for j, model in enumerate((nominal, k4.robot, k7.robot, ours.robot)):
            eb = pose_errors(real, model, bed)[:, 2]
            e = pose_errors(real, model, points)
            out["bed_rms"][k, j] = math.sqrt(float(np.mean(eb ** 2)))
            out["wp_max"][k, j] = float(np.linalg.norm(e, axis=1).max())
            out["wp_max_z"][k, j] = float(np.abs(e[:, 2]).max())
            r = cal.predict_errors(model, data)
            out["residual"][k, j] = math.sqrt(float(np.mean(r ** 2)))
            maps[k, j] = eb.reshape(bed_n, bed_n)
            for i, z in enumerate(levels):
                sel = np.isclose(np.asarray(points)[:, 2], z)
                z_rms[k, j, i] = math.sqrt(float(np.mean(e[sel, 2] ** 2)))
        bare = cal.calibrate(nominal, data, folds=0)
        plain[k] = float(np.linalg.norm(pose_errors(real, bare.robot, points), axis=1).max())
    return HeightComparison(out["bed_rms"], out["wp_max"], out["wp_max_z"], out["residual"],
                            xs, xs, maps, levels, z_rms, plain, rounds)


# ---------------------------------------------------------------------- figures
def singular_values_figure(series: dict, rtol: float, *, title=None):
    """The singular values of scaled identification Jacobians (log scale), one series per
    kind of data (``{label: singular values}``), relative to each one's largest, with the
    rank threshold."""
    fig = go.Figure()
    for label, s in series.items():
        s = np.asarray(s, float)
        rel = s / s[0]
        fig.add_trace(go.Scatter(x=np.arange(1, len(s) + 1), y=np.maximum(rel, 1e-18),
                                 mode="lines+markers", name=label))
    fig.add_hline(y=rtol, line=dict(color="crimson", dash="dash"),
                  annotation=dict(text="rank threshold", xanchor="left", yanchor="bottom",
                                  bgcolor="rgba(255,255,255,0.8)"),
                  annotation_position="bottom left")
    fig.update_layout(title=title or "Singular values of the scaled identification Jacobian",
                      xaxis=dict(title="index k", dtick=3),
                      yaxis=dict(type="log", title="s_k / s_1", exponentformat="power"),
                      height=480)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=60, b=120))


def plan_figure(cands, planned, random, *, title=None):
    """The candidates (grey), a plan and a random choice, in top (x, y) and side (x, z)
    views (z down)."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("top view (x, y)", "side view (x, z)"),
                        horizontal_spacing=0.12)
    for col, (i, j) in enumerate(((0, 1), (0, 2)), start=1):
        for pts, name, style in ((cands, "candidates", dict(size=3, color="#bbbbbb")),
                                 (random, "random poses", dict(size=7, color="#1f77b4", symbol="circle-open")),
                                 (planned, "planned poses", dict(size=8, color="crimson", symbol="x"))):
            fig.add_trace(go.Scatter(x=pts[:, i], y=pts[:, j], mode="markers", name=name,
                                     marker=style, showlegend=col == 1, legendgroup=name), 1, col)
    fig.update_xaxes(title_text="x")
    fig.update_yaxes(title_text="y", row=1, col=1)
    fig.update_yaxes(title_text="z (down)", autorange="reversed", row=1, col=2)
    fig.update_layout(title=title or "Planned and random poses", height=470)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=80, b=110))


def planned_vs_random_figure(study: PlannedVsRandom, *, unit: str = "cm", title=None):
    """Left: each identified parameter's spread over the repetitions, planned against
    random (log scale). Right: the largest error over W_P after each calibration."""
    fig = make_subplots(rows=1, cols=2, column_widths=[0.68, 0.32], horizontal_spacing=0.1,
                        subplot_titles=("spread of the identified parameters (scaled)",
                                        f"largest |e| over W_P ({unit})"))
    for name, vals, color in (("planned", study.spread_planned, "crimson"),
                              ("random", study.spread_random, "#1f77b4")):
        fig.add_trace(go.Bar(x=study.names, y=vals, name=f"{name} poses", marker_color=color,
                             legendgroup=name), 1, 1)
    for name, vals, color in (("planned", study.error_planned, "crimson"),
                              ("random", study.error_random, "#1f77b4")):
        fig.add_trace(go.Scatter(x=[name] * len(vals), y=vals, mode="markers", name=name,
                                 showlegend=False, legendgroup=name,
                                 marker=dict(color=color, size=7, opacity=0.7)), 1, 2)
    fig.update_yaxes(type="log", title_text="standard deviation", exponentformat="power", row=1, col=1)
    fig.update_yaxes(title_text=unit, rangemode="tozero", row=1, col=2)
    fig.update_xaxes(tickangle=-60, tickfont=dict(size=10), row=1, col=1)
    fig.update_layout(barmode="group", height=520,
                      title=title or "Planned against random poses, repeated measurements")
    return _card(fig, legend=_LEGEND_BELOW | dict(y=-0.32), margin=dict(t=80, b=150))


def before_after_figure(study: BeforeAfter, *, unit: str = "cm", title=None):
    """The worst and the 99 % error over W_P of all the robots, before calibration (grey
    lines) and after, against the number of poses, one line per noise level."""
    fig = make_subplots(rows=1, cols=2, horizontal_spacing=0.12,
                        subplot_titles=("largest |e| over W_P, all robots",
                                        "99 % of |e| over W_P, all robots"))
    before = study.before.ravel()
    colors = ("#2ca02c", "#1f77b4", "#9467bd", "#d62728", "#ff7f0e")
    for col, stat in ((1, lambda v: float(np.max(v))), (2, lambda v: float(np.quantile(v, 0.99)))):
        b = stat(before)
        fig.add_trace(go.Scatter(x=list(study.counts), y=[b] * len(study.counts), mode="lines",
                                 name="before calibration", line=dict(color="#888888", dash="dash"),
                                 showlegend=col == 1, legendgroup="before"), 1, col)
        for a, noise in enumerate(study.noises):
            y = [stat(study.after[a, k]) for k in range(len(study.counts))]
            fig.add_trace(go.Scatter(x=list(study.counts), y=y, mode="lines+markers",
                                     name=f"after, noise {noise:g} {unit}",
                                     line=dict(color=colors[a % len(colors)]),
                                     showlegend=col == 1, legendgroup=f"n{a}"), 1, col)
    fig.update_xaxes(title_text="planned poses measured", type="log",
                     tickvals=list(study.counts))
    fig.update_yaxes(type="log", title_text=unit, exponentformat="power")
    fig.update_layout(title=title or "Errors over W_P before and after calibration", height=500)
    return _card(fig, legend=_LEGEND_BELOW | dict(y=-0.2), margin=dict(t=80, b=130))


def bed_maps_figure(cmp: HeightComparison, robot: int = 0, *, unit: str = "cm", title=None):
    """The bed's height error of one robot after each method, on one colour scale."""
    n = len(METHODS)
    fig = make_subplots(rows=1, cols=n, subplot_titles=METHODS, horizontal_spacing=0.04)
    maps = cmp.bed_maps[robot]
    lim = float(np.max(np.abs(maps)))
    for j in range(n):
        fig.add_trace(go.Heatmap(x=cmp.bed_x, y=cmp.bed_y, z=maps[j], zmin=-lim, zmax=lim,
                                 colorscale="RdBu", reversescale=True, showscale=j == n - 1,
                                 colorbar=dict(title=dict(text=f"e_z ({unit})"))), 1, j + 1)
        fig.update_xaxes(title_text="x", row=1, col=j + 1)
        fig.update_yaxes(showticklabels=j == 0, scaleanchor=f"x{j + 1 if j else ''}",
                         row=1, col=j + 1)
    fig.update_yaxes(title_text="y", row=1, col=1)
    fig.update_layout(title=title or "Height error over the bed after each calibration",
                      height=380)
    return _card(fig, margin=dict(t=90, b=60, l=60, r=40))


def height_profile_figure(cmp: HeightComparison, *, unit: str = "cm", title=None):
    """The RMS height error |e_z| over each level of the grid of W_P (z down), mean over
    the robots, for each method."""
    fig = go.Figure()
    z = cmp.z_rms.mean(axis=0)
    for j, name in enumerate(METHODS):
        fig.add_trace(go.Scatter(x=z[j], y=cmp.z_levels, mode="lines+markers", name=name))
    fig.update_layout(title=title or "Height error against height, mean over the robots",
                      xaxis=dict(title=f"RMS |e_z| over the level ({unit})", type="log",
                                 exponentformat="power"),
                      yaxis=dict(title="z (down)", autorange="reversed"), height=480)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=60, b=120))
