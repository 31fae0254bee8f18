"""The book's live ipywidgets explorers for JupyterLab, one function per exploration.

Each function returns a widget to display; the static HTML book shows the
precomputed plotly figures of the same chapter instead.
"""

from __future__ import annotations

from contextlib import nullcontext
import importlib.util
import time

import numpy as np
import plotly.graph_objects as go

from .. import casestudy
from ..accuracy import first_order_error, geometric_error, inverse_condition, plane_points
from ..design import DesignError, error_curves, level2, prescribed_points
from ..errors import DeltaError
from ..geometry import Geometry
from ..interval import certify_box
from ..kinematics import ik
from ..stiffness import stiffness_indices
from ..workspace import box_check
from .figures import (figure_bundle, level2_curves, paving_slices, plane_map, _robot_scene,
                      _robot_trace_data, robot_traces, _workspace_isosurface)


# --- the bi-level design (chapters 5-6) ------------------------------------------------
def design_explorer(members, *, box=casestudy.BOX, center=None, grid=(20, 20, 10),
                    targets=casestudy.TARGETS, eps_deg=casestudy.EPS_INTERVAL_DEG):
    """Choose a Pareto member and the accuracy targets; eps_d follows live.

    ``members``: the Pareto members of :func:`deltalib.design.design` (or geometries).
    Level 2 is re-run on each change on the grid ``grid`` of W_P (default 20 x 20 x 10,
    coarser than the thesis's so that it answers within a second).
    """
    import ipywidgets as W

    geoms = [m if isinstance(m, Geometry) else m.geometry for m in members]
    labels = [(f"{k + 1}: a={g.a:.2f} b={g.b:.2f} R={g.R:.2f} r={g.r:.2f}", k) for k, g in enumerate(geoms)]
    pick = W.Dropdown(options=labels, value=0, description="design")
    sliders = [W.FloatSlider(value=t, min=0.02, max=0.5, step=0.005, description=f"d{ax} max",
                             readout_format=".3f", continuous_update=False)
               for t, ax in zip(targets, "xyz")]
    out = W.HTML()
    eps_grid = np.linspace(eps_deg[0], eps_deg[1], 25)
    plot = W.Output()
    cache = {}

    def update(*_):
        k = pick.value
        g = geoms[k]
        tg = np.array([s.value for s in sliders])
        if k not in cache:
            cache[k] = error_curves(g, prescribed_points(g, box, center, grid), np.radians(eps_grid))
        try:
            res = level2(g, tg, box=box, center=center, grid=grid, eps_deg=eps_deg)
            roots = ", ".join("none" if x is None else f"{x:.4f}" for x in res.roots_deg)
            out.value = (f"<b>eps_d = {res.eps_d_deg:.4f} deg</b> (set by the {res.axis} axis); "
                         f"roots x, y, z: {roots} deg; grid {grid[0]}x{grid[1]}x{grid[2]}")
            fig = level2_curves(eps_grid, cache[k], tg, eps_d_deg=res.eps_d_deg, roots_deg=res.roots_deg)
        except DesignError as exc:
            out.value = f"<b>no eps_d</b>: {exc}"
            fig = level2_curves(eps_grid, cache[k], tg)
        # replace the output area's content directly (output capture can stall a notebook run)
        plot.outputs = ({"output_type": "display_data", "data": figure_bundle(fig), "metadata": {}},)

    for w in (pick, *sliders):
        w.observe(update, names="value")
    update()
    return W.VBox([pick, W.HBox(sliders), out, plot])


# --- kinematics (chapter 2) -------------------------------------------------------------
def kinematics_explorer(geometry=None, point=None, *, n_workspace: int = 21):
    """Sliders for a, b, R, r and the end-effector position (x, y, z): the robot is redrawn
    live and the workspace W follows the geometry.

    The position sliders update while dragging (only the six line traces change); the
    geometry sliders update on release, recomputing W on a coarse n_workspace^3 grid
    (default 21^3, about 0.1 s).  Uses a plotly ``FigureWidget`` when ``anywidget`` is
    installed, otherwise redraws a static figure in an output area.  Unreachable points and
    geometries that cannot assemble are reported in the message line; nothing is drawn
    for them.  Returns the widget.
    """
    import ipywidgets as W

    g0 = geometry or Geometry(a=30.0, b=70.0, R=20.0, r=10.0)
    p0 = np.asarray(g0.home if point is None else point, float)

    def slider(name, value, lo, hi, step, live):
        return W.FloatSlider(value=value, min=lo, max=hi, step=step, description=name,
                             continuous_update=live, readout_format=".2f",
                             layout=W.Layout(width="260px"))

    # the case study's side constraints (section 6.1) bound the geometry sliders
    steps = {"a": 0.5, "b": 0.5, "R": 0.25, "r": 0.25}
    geo = {name: slider(name, getattr(g0, name), lo, hi, steps[name], False)
           for name, (lo, hi) in casestudy.SIDE_CONSTRAINTS.items()}
    pos = [slider(n, float(v), lo, hi, 0.5, True)
           for n, v, lo, hi in (("x", p0[0], -60, 60), ("y", p0[1], -60, 60), ("z", p0[2], 0, 140))]
    show_w = W.Checkbox(value=True, description="show the workspace W")
    message = W.HTML()
    state = {"g": g0}

    traces = robot_traces(g0, p0) + [_workspace_isosurface(g0, n_workspace)]
    # plotly's FigureWidget needs anywidget; ask before constructing one (a failed
    # construction leaves a half-built figure behind that can stall a notebook run)
    live = importlib.util.find_spec("anywidget") is not None
    fig = go.FigureWidget(traces) if live else go.Figure(traces)
    area = fig if live else W.Output()
    fig.update_layout(scene=_robot_scene(g0), height=560, margin=dict(l=0, r=0, t=10, b=0),
                      legend=dict(x=0.0, y=1.0), uirevision="keep")

    def render():
        if not live:  # replace the output area's content directly (no output capture)

            area.outputs = ({"output_type": "display_data", "data": figure_bundle(fig), "metadata": {}},)

    def update_pose(*_):
        g = state["g"]
        if g is None:
            return
        p = [s.value for s in pos]
        try:
            data = _robot_trace_data(g, p)
        except DeltaError as exc:
            message.value = f"<span style='color:crimson'>{exc}</span>"
            return
        theta = np.rad2deg(ik(g, p))
        message.value = ("theta = (" + ", ".join(f"{t:.3f}" for t in theta) + ") deg; home z = "
                         f"{g.home[2]:.3f}")
        with fig.batch_update() if live else nullcontext():
            for trace, d in zip(fig.data[:6], data):
                trace.x, trace.y, trace.z = d["x"], d["y"], d["z"]
        render()

    def update_geometry(*_):
        try:
            g = Geometry(**{k: s.value for k, s in geo.items()})
        except DeltaError as exc:
            state["g"] = None
            message.value = f"<span style='color:crimson'>{exc}</span>"
            return
        state["g"] = g
        iso = _workspace_isosurface(g, n_workspace)
        with fig.batch_update() if live else nullcontext():
            w = fig.data[6]
            w.x, w.y, w.z, w.value = iso.x, iso.y, iso.z, iso.value
            w.visible = show_w.value
            fig.layout.scene = _robot_scene(g)
        update_pose()

    def toggle(*_):
        fig.data[6].visible = show_w.value
        render()

    for s in geo.values():
        s.observe(update_geometry, names="value")
    for s in pos:
        s.observe(update_pose, names="value")
    show_w.observe(toggle, names="value")
    update_pose()
    return W.VBox([W.HBox(list(geo.values())), W.HBox(pos + [show_w]), message, area])


# --- stiffness and accuracy maps (chapters 3-4) -----------------------------------------
def _geometry_sliders(a=30.0, b=70.0, R=20.0, r=10.0):
    import ipywidgets as W

    spec = [("a", a, 5.0, 45.0), ("b", b, 40.0, 95.0), ("R", R, 5.0, 30.0), ("r", r, 2.0, 15.0)]
    return [W.FloatSlider(value=v, min=lo, max=hi, step=0.5, description=name,
                          continuous_update=False) for name, v, lo, hi in spec]


def _map_explorer(quantities, compute, extra, *, title, n):
    """Shared body of the map explorers: geometry sliders + ``extra`` widgets, a
    quantity dropdown, the map redrawn on each change with its computing time."""
    import ipywidgets as W

    geo = _geometry_sliders()
    pick = W.Dropdown(options=list(quantities), value=list(quantities)[0], description="map")
    z = W.FloatSlider(value=67.0, min=10.0, max=120.0, step=0.5, description="plane z",
                      continuous_update=False)
    info = W.HTML()
    plot = W.Output()

    def update(*_):
        try:
            g = Geometry(a=geo[0].value, b=geo[1].value, R=geo[2].value, r=geo[3].value)
            t0 = time.perf_counter()
            x, y, P = plane_points(g, z.value, n)
            values = compute(g, P, pick.value, *[w.value for w in extra])
            ms = 1e3 * (time.perf_counter() - t0)
        except DeltaError as exc:
            info.value = f"<b>no map</b>: {exc}"
            plot.outputs = ()
            return
        info.value = (f"{P.shape[0] * P.shape[1]:,} points computed in {ms:.0f} ms; "
                      f"{int(np.isfinite(values).sum()):,} with a value (blank: outside W, "
                      f"singular or a corner that cannot assemble)")
        fig = plane_map(x, y, values, title=f"{title}: {pick.value} at z = {z.value:g} for {g}",
                        colorbar_title=quantities[pick.value])
        # replace the output area's content directly (output capture can stall a notebook run)
        plot.outputs = ({"output_type": "display_data", "data": figure_bundle(fig), "metadata": {}},)

    for w in (*geo, pick, z, *extra):
        w.observe(update, names="value")
    update()
    return W.VBox([W.HBox(geo[:2]), W.HBox(geo[2:]), W.HBox([z, *extra]), pick, info, plot])


def stiffness_explorer(*, n: int = 224):
    """Stiffness index kappa_s and condition index eta_s (thesis section 3.2) on a plane
    z = const, live over a, b, R, r and z; n x n points (224^2 = 50,176 by default)."""
    quantities = {"stiffness index kappa_s": "kappa_s", "log10 kappa_s": "log10 kappa_s",
                  "condition index eta_s": "eta_s"}

    def compute(g, P, which):
        kappa, eta, valid = stiffness_indices(g, P, invalid="nan")
        if which == "condition index eta_s":
            return np.where(valid, eta, np.nan)
        return np.where(valid, np.log10(kappa) if which.startswith("log10") else kappa, np.nan)

    return _map_explorer(quantities, compute, [], title="Stiffness", n=n)


def error_explorer(*, n: int = 224):
    """Maximum positioning errors by the geometric model (Algorithm 1), the condition
    indices and the first-order/geometric ratio on a plane z = const, live over a, b, R,
    r, eps and z; n x n points."""
    import ipywidgets as W

    quantities = {"overall error": "overall", "dx": "dx", "dy": "dy", "dz": "dz",
                  "inverse condition number (2-norm)": "1/kappa_2",
                  "inverse condition number (Frobenius)": "1/kappa_F",
                  "first-order / geometric (overall)": "ratio"}
    eps = W.BoundedFloatText(value=float(np.degrees(0.00109)), min=1e-4, max=5.0, step=0.01,
                             description="eps (deg)")

    def compute(g, P, which, eps_deg):
        e = np.radians(eps_deg)
        if which.startswith("inverse"):
            val, ok = inverse_condition(g, P, norm="2" if "2-norm" in which else "fro", invalid="nan")
            return np.where(ok, val, np.nan)
        err, valid = geometric_error(g, P, e, invalid="nan")
        if which.startswith("first-order"):
            Q = np.where(valid[..., None], P, g.home)
            return np.where(valid, first_order_error(g, Q, e).overall / err.overall, np.nan)
        return np.where(valid, getattr(err, quantities[which]), np.nan)

    return _map_explorer(quantities, compute, [eps], title="Accuracy", n=n)


# --- interval validation (section 6.4) -------------------------------------------------
def paving_explorer(*, box=casestudy.BOX):
    """Certified containment live: geometry sliders, the SIVIA width and a section height;
    shows the eight-corner answer, the sampled whole-box check and the certified verdict
    (:func:`deltalib.interval.certify_box`) with the paving's section at that height."""
    import ipywidgets as W

    geo = _geometry_sliders(a=39.2, b=56.2, R=16.1, r=5.4)
    tol = W.Dropdown(options=[4.0, 2.0, 1.0, 0.5], value=2.0, description="width (cm)")
    frac = W.FloatSlider(value=0.0, min=0.0, max=1.0, step=0.05, description="section",
                         continuous_update=False, readout_format=".0%")
    info = W.HTML()
    plot = W.Output()

    def update(*_):
        try:
            g = Geometry(a=geo[0].value, b=geo[1].value, R=geo[2].value, r=geo[3].value)
            chk = box_check(g, box)
            pav = certify_box(g, box, tol=tol.value)
        except DeltaError as exc:
            info.value = f"<b>no paving</b>: {exc}"
            plot.outputs = ()
            return
        yes = lambda v: "yes" if v else "no"  # noqa: E731
        info.value = (f"8 corners inside: <b>{yes(chk.corners_inside)}</b>; sampled box inside: "
                      f"<b>{yes(chk.box_inside)}</b>; certified: <b>{pav.verdict}</b> "
                      f"({pav.n_boxes} boxes, {1e3 * pav.seconds:.0f} ms)")
        z = pav.lo[2] + frac.value * (pav.hi[2] - pav.lo[2])
        fig = paving_slices(pav, [z], title=f"Paving of W_P for {g}")
        # replace the output area's content directly (output capture can stall a notebook run)
        plot.outputs = ({"output_type": "display_data", "data": figure_bundle(fig), "metadata": {}},)

    for w in (*geo, tol, frac):
        w.observe(update, names="value")
    update()
    return W.VBox([W.HBox(geo[:2]), W.HBox(geo[2:]), W.HBox([tol, frac]), info, plot])
