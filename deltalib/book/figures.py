"""The book's figures: plotly figure builders of the chapters, and how they are shown.

``show(fig)`` displays a plotly figure, stored once: in JupyterLab as plotly's JSON
mimetype (drawn by JupyterLab's plotly renderer), in the book build
(``DELTALIB_BOOK_BUILD=1``) as an HTML snippet that loads the vendored plotly.js bundle of
the book on the pages that have a figure (the 2-D bundle unless a figure is 3-D), then
draws the figure (sliders, dropdowns and animation frames included) with no kernel and no
CDN.  In the HTML form, long float arrays are stored as float32 typed arrays.

Plotting functions of the chapters follow below ``show``.
"""

from __future__ import annotations

import base64 as _base64
import hashlib as _hashlib
import html as _html
import itertools as _itertools
import json as _json
import os as _os

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from ..accuracy import CORNERS, _fk_in_mode_of
from ..errors import InputError
from ..geometry import as_points, E, F
from ..kinematics import ik
from ..stiffness import ellipsoid
from ..workspace import h, workspace_field


__all__ = [
    "figure_bundle",
    "show",
    "glue_figure",
    "pareto_front",
    "workspace_and_box",
    "grid_convergence",
    "level2_curves",
    "worst_error_locations",
    "design_members_figure",
    "robot_points",
    "robot_traces",
    "robot_figure",
    "robot_path_slider",
    "workspace_presets",
    "workspace_slice",
    "plane_map",
    "plane_map_slider",
    "stiffness_ellipsoid_figure",
    "input_output_region",
    "mesh_study_figure",
    "workspace_section",
    "paving_slices",
    "paving_3d",
    "certified_leaves",
    "cost_bars",
    "tolerance_budget",
    "parallelogram_study",
]

_COUNTER = _itertools.count(1)

#: Trace types of the two plotly.js bundles the book ships (built from plotly.js's sources by
#: ``make vendor``, entry points ``book/_ext/plotly_2d.js`` and ``book/_ext/plotly_3d.js``):
#: ``vendor/plotly-2d.min.js`` for pages whose figures are all 2-D, ``vendor/plotly.min.js``
#: (2-D and 3-D) otherwise.  A figure with another trace type is refused (it would not draw).
TRACES_2D = ("scatter", "bar", "histogram", "heatmap", "contour")
TRACES_3D = ("scatter3d", "surface", "mesh3d", "isosurface")

#: Float arrays with at least this many values are stored as float32 in the book's HTML
#: (about 7 significant digits, more than any axis, colour bar or hover label shows);
#: shorter ones keep float64.  The figure object itself is not changed.
FLOAT32_MIN_SIZE = 256

#: The page's script loader, shared by the figures and the explorers
#: (deltalib.book.explorers): defined once per page by the first script that carries it, as
#: ``window.__deltalibLoad`` with ``base(fallback)`` (the book's _static folder, found from
#: Sphinx's own script tag at any page depth, else from ``data-content_root``, else
#: ``fallback``), ``script(src)`` (a promise; an AMD ``define`` hidden meanwhile, so that a
#: script always sets its global) and ``plotly(fallback)`` (plotly.js, once per page, loaded
#: when the page is parsed: the 2-D bundle unless a figure on the page is 3-D).
PAGE_LOADER_JS = r"""
window.__deltalibLoad = window.__deltalibLoad || (function () {
  var plotlyLoad = null;
  function base(fallback) {
    var opts = document.querySelector('script[src*="documentation_options.js"]');
    if (opts) { return opts.src.replace(/documentation_options\.js(\?.*)?$/, ""); }
    var root = document.documentElement.getAttribute("data-content_root");
    if (root !== null) { return root + "_static/"; }
    return fallback === undefined ? null : fallback;
  }
  function script(src) {
    return new Promise(function (resolve, reject) {
      var amd = (typeof window.define === "function") ? window.define.amd : undefined;
      if (amd) { window.define.amd = undefined; }
      var s = document.createElement("script");
      s.src = src;
      s.onload = function () { if (amd) { window.define.amd = amd; } resolve(); };
      s.onerror = function () { if (amd) { window.define.amd = amd; } reject(new Error("cannot load " + src)); };
      document.head.appendChild(s);
    });
  }
  function plotly(fallback) {
    if (window.Plotly) { return Promise.resolve(); }
    if (plotlyLoad) { return plotlyLoad; }
    var b = base(fallback);
    if (b === null) { return Promise.reject(new Error("no _static folder found")); }
    plotlyLoad = new Promise(function (resolve) {
      function go() {
        var three = document.querySelector(".deltalib-plotly[data-plotly-3d]");
        resolve(script(b + (three ? "vendor/plotly.min.js" : "vendor/plotly-2d.min.js")));
      }
      if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", go); }
      else { go(); }
    });
    return plotlyLoad;
  }
  return {base: base, script: script, plotly: plotly};
})();
"""

# One per figure, after PAGE_LOADER_JS.  The figure is drawn when it comes within a screen
# height of the viewport (so a page's load event waits for neither plotly.js nor the
# drawing).
_LOADER_JS = """
(function () {
  var el = document.getElementById(%(id)s);
  var spec = %(spec)s;
  var config = %(config)s;
  function expand(node) {  // a grid coordinate stored as its levels (figures._float32)
    if (Array.isArray(node)) { return node.map(expand); }
    if (!node || typeof node !== "object" || ArrayBuffer.isView(node)) { return node; }
    if (node.deltalib_grid) {
      var lv = node.deltalib_grid, m = lv.length, out = new Float64Array(node.n);
      for (var k = 0; k < node.n; k++) { out[k] = lv[Math.floor(k / node.inner) %% m]; }
      return out;
    }
    var copy = {};
    for (var key in node) { copy[key] = expand(node[key]); }
    return copy;
  }
  function draw() {
    if (!el || !window.Plotly) { return; }
    spec.data = expand(spec.data || []);
    if (spec.frames) { spec.frames = expand(spec.frames); }
    window.Plotly.newPlot(el, spec.data, spec.layout || {}, config).then(function (gd) {
      if (spec.frames && spec.frames.length) { return window.Plotly.addFrames(gd, spec.frames); }
    });
  }
  function plotly() { return window.__deltalibLoad.plotly(); }
  if (!el) { return; }
  if (!("IntersectionObserver" in window)) { plotly().then(draw); return; }
  var seen = new IntersectionObserver(function (entries) {
    if (entries.some(function (e) { return e.isIntersecting; })) {
      seen.disconnect();
      plotly().then(draw);
    }
  }, {rootMargin: "100%% 0px"});
  seen.observe(el);
})();
"""


def book_build() -> bool:
    """True while the book is built (``DELTALIB_BOOK_BUILD=1``, set by ``book/_ext``)."""
    return _os.environ.get("DELTALIB_BOOK_BUILD", "0") not in ("", "0")


def _grid_axis(values: np.ndarray):
    """``values`` as (levels, inner) when it is a flattened grid's coordinate, i.e.
    ``values[k] == levels[(k // inner) % len(levels)]`` exactly (what ``np.meshgrid(...).ravel()``
    gives for the x, y, z of an isosurface), with at most a quarter as many levels as values."""
    n = values.size
    if n < FLOAT32_MIN_SIZE or not np.all(np.isfinite(values)):
        return None
    changes = np.flatnonzero(values[1:] != values[:-1])
    inner = int(changes[0]) + 1 if changes.size else n
    if n % inner:
        return None
    runs = values[::inner]
    period = np.flatnonzero(runs == runs[0])
    m = int(period[1]) if period.size > 1 else runs.size
    if m > n // 4 or (runs.size % m):
        return None
    levels = runs[:m]
    if not np.array_equal(values, levels[(np.arange(n) // inner) % m]):
        return None
    return levels, inner


def _float32(node):
    """``node`` (a figure dict from ``fig.to_dict()``) with its long float64 typed arrays
    (plotly's ``{"dtype": "f8", "bdata": base64}``) made smaller: a flattened grid's (float64
    or float32)
    coordinate becomes ``{"deltalib_grid": [levels], "inner": k, "n": n}`` (exact; the page's
    loader expands it, see ``_LOADER_JS``), other arrays are recast to float32."""
    if isinstance(node, dict):
        dtype = node.get("dtype")
        if dtype in ("f8", "f4") and isinstance(node.get("bdata"), str):
            values = np.frombuffer(_base64.b64decode(node["bdata"]), dtype="<" + dtype)
            if values.size < FLOAT32_MIN_SIZE:
                return node
            grid = None if "shape" in node else _grid_axis(values)
            if grid is not None:
                levels, inner = grid
                return {"deltalib_grid": [float(v) for v in levels], "inner": inner, "n": int(values.size)}
            if dtype == "f4":
                return node
            return dict(node, dtype="f4",
                        bdata=_base64.b64encode(values.astype("<f4").tobytes()).decode("ascii"))
        return {k: _float32(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_float32(v) for v in node]
    return node


def _title_objects(node):
    """A layout update (a slider step's or menu button's ``relayout``/``update`` argument)
    with every title given as a bare string turned into ``{"text": ...}``: plotly.js 3 and
    later ignore the string form, and the figure would lose its title when the control moves."""
    if isinstance(node, dict):
        out = {}
        for key, value in node.items():
            if (key == "title" or key.endswith(".title")) and isinstance(value, str):
                out[key + ".text" if "." in key else key] = value if "." in key else {"text": value}
            else:
                out[key] = _title_objects(value)
        return out
    if isinstance(node, list):
        return [_title_objects(v) for v in node]
    return node


def _controls_keep_titles(layout: dict) -> dict:
    """``layout`` with the layout updates of its sliders and menus passed through
    :func:`_title_objects` (the ``args`` of ``relayout`` and ``update`` methods)."""
    layout = dict(layout)
    for kind, items in (("sliders", "steps"), ("updatemenus", "buttons")):
        controls = []
        for control in layout.get(kind) or []:
            control = dict(control)
            entries = []
            for entry in control.get(items) or []:
                entry = dict(entry)
                args = list(entry.get("args") or [])
                at = {"relayout": 0, "update": 1}.get(entry.get("method"))
                if at is not None and len(args) > at:
                    args[at] = _title_objects(args[at])
                    entry["args"] = args
                entries.append(entry)
            if items in control:
                control[items] = entries
            controls.append(control)
        if kind in layout:
            layout[kind] = controls
    return layout


def _trace_types(fig_dict: dict) -> set[str]:
    traces = list(fig_dict.get("data") or [])
    for frame in fig_dict.get("frames") or []:
        traces += list(frame.get("data") or [])
    return {t.get("type", "scatter") for t in traces}


def _book_spec(fig) -> tuple[str, bool]:
    """The figure as the book stores it: compact JSON with long float arrays as float32,
    safe inside a <script>; and whether it needs the 3-D bundle."""
    d = fig.to_dict()
    types = _trace_types(d)
    unknown = sorted(types - set(TRACES_2D) - set(TRACES_3D))
    if unknown:
        raise InputError(f"plotly trace type(s) {unknown} are not in the book's plotly.js bundles "
                         f"(TRACES_2D + TRACES_3D in deltalib/book/figures.py and book/_ext/plotly_*.js)")
    d = {"data": _float32(d.get("data", [])), "layout": _controls_keep_titles(d.get("layout", {})),
         **({"frames": _float32(d["frames"])} if d.get("frames") else {})}
    from plotly.utils import PlotlyJSONEncoder

    spec = _json.dumps(d, cls=PlotlyJSONEncoder, separators=(",", ":"))
    # keep "</script>" and friends out of the inline script
    spec = spec.replace("</", "<\\/").replace("<!--", "<\\!--")
    return spec, bool(types & set(TRACES_3D))


def _html_for(fig, div_id: str, config: dict, book_spec: tuple[str, bool] | None = None) -> str:
    spec, three = book_spec or _book_spec(fig)
    height = fig.layout.height
    style = "width:100%;height:" + (f"{int(height)}px" if height else "480px") + ";"
    js = PAGE_LOADER_JS + _LOADER_JS % {
        "id": _json.dumps(div_id),
        "spec": spec,
        "config": _json.dumps(config),
    }
    flag = " data-plotly-3d" if three else ""
    return (
        f'<div id="{_html.escape(div_id)}" class="deltalib-plotly plotly-graph-div"{flag} '
        f'style="{style}"></div>\n<script type="text/javascript">{js}</script>'
    )


def figure_bundle(fig, *, config: dict | None = None, book: bool | None = None) -> dict:
    """The mime bundle of a plotly figure, as a dict, with the figure stored once.

    In the book build (``book=True``, default: :func:`book_build`) a self-contained HTML
    snippet, drawn by the vendored plotly.js with no kernel; elsewhere (JupyterLab, nbmake)
    plotly's JSON mimetype, drawn by JupyterLab's plotly renderer.  Both with a one-line
    text/plain.  ``config``: plotly.js config entries added to the defaults (responsive, no
    logo; used by the book's HTML form).  Used by :func:`show`, :func:`glue_figure` and the
    widgets' output areas."""
    text = f"<plotly figure: {len(fig.data)} trace(s)>"
    if not (book_build() if book is None else book):
        spec = _json.loads(pio.to_json(fig, validate=False))
        spec["layout"] = _controls_keep_titles(spec.get("layout", {}))
        return {"application/vnd.plotly.v1+json": spec, "text/plain": text}
    cfg = {"responsive": True, "displaylogo": False, **(config or {})}
    # deterministic id: same notebook, same outputs (unique per page via the counter)
    book_spec = _book_spec(fig)
    digest = _hashlib.sha1(book_spec[0].encode("utf-8")).hexdigest()[:10]
    div_id = f"deltalib-fig-{next(_COUNTER)}-{digest}"
    return {"text/html": _html_for(fig, div_id, cfg, book_spec), "text/plain": text}


def show(fig, *, config: dict | None = None) -> None:
    """Display a plotly figure in JupyterLab or in the static HTML book
    (the bundle of :func:`figure_bundle`)."""
    from IPython.display import display

    display(figure_bundle(fig, config=config), raw=True)


class _Bundle:
    """An object whose rich display is a prepared mime bundle (for myst-nb's glue)."""

    def __init__(self, bundle: dict) -> None:
        self._bundle = bundle

    def _repr_mimebundle_(self, include=None, exclude=None):
        return self._bundle


def glue_figure(name: str, fig, *, config: dict | None = None, display: bool = True) -> None:
    """Show a plotly figure and glue it under ``name`` for a numbered, captioned figure.

    The text places it with myst-nb's ``{glue:figure}`` directive, which gives it its
    number and caption (``:name: fig-...`` for ``{numref}``).  The cell that calls this
    is tagged ``remove-output`` so that the book shows the figure once, where the
    directive puts it; in JupyterLab the figure is the cell's output (``display=True``).
    The bundle is made once and shared by the cell's output and the glued value."""
    from myst_nb import glue as _glue

    _glue(name, _Bundle(figure_bundle(fig, config=config)), display=display)


# --- shared styling of the figure functions ---------------------------------------------
# Every figure is a light card (white paper, dark text) so that it stays readable when the
# book is read in its dark mode; legends sit below the plot area so that they never cover
# data; slider steps and menu buttons change only the data (``restyle``), or carry the
# title as ``title.text`` (plotly.js >= 3 drops a bare string ``title``, which wiped it).
_CARD = dict(paper_bgcolor="white", font=dict(color="#222222"))
_LEGEND_BELOW = dict(orientation="h", x=0.0, xanchor="left", y=-0.14, yanchor="top")
_LEGEND_BELOW_3D = dict(orientation="h", x=0.0, xanchor="left", y=0.0, yanchor="top")
LOG_SPAN = 100.0   # a map whose positive values span more than this ratio gets a log scale


def _card(fig, *, legend=None, margin=None):
    """Apply the book's card style (see above) and, optionally, a legend and margins."""
    fig.update_layout(**_CARD)
    # the title at the top of the card, clear of a legend or a menu above the plot area
    fig.update_layout(title=dict(y=0.98, yanchor="top", yref="container"))
    if legend is not None:
        fig.update_layout(legend=legend)
    if margin is not None:
        fig.update_layout(margin=margin)
    return fig


def _extent(*arrays):
    """(lo, hi) of the finite coordinates of point arrays (..., 3) or x/y/z lists with None."""
    pts = []
    for a in arrays:
        a = np.asarray([np.nan if v is None else v for v in np.ravel(a)], float) \
            if not isinstance(a, np.ndarray) else np.asarray(a, float)
        pts.append(a.reshape(-1, 3))
    pts = np.concatenate(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts.min(axis=0), pts.max(axis=0)


def _xyz(xs, ys, zs):
    """Point array (m, 3) of x, y, z lists that may hold None separators."""
    f = lambda v: np.asarray([np.nan if c is None else c for c in v], float)
    return np.stack([f(xs), f(ys), f(zs)], axis=-1)


def _scene(lo, hi, *, z_down=True, titles=("x", "y", "z (down)"), pad=0.06,
           min_ratio=0.3, eye=(1.45, -1.45, 0.8)):
    """A 3-D scene framed to the content between ``lo`` and ``hi`` (each (3,)).

    The axis ranges are the extent padded by ``pad`` of each span, the aspect ratio is
    the ranges' proportions (``aspectmode="manual"``: true proportions, no blank bands;
    a span shorter than ``min_ratio`` of the longest is drawn at that ratio so that a
    flat set stays visible), z points down when ``z_down`` (as in the thesis), and the
    camera looks from ``eye`` (scene units) at the centre."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    span = np.maximum(hi - lo, 1e-9 * max(1.0, float(np.abs(hi).max())))
    lo, hi = lo - pad * span, hi + pad * span
    span = hi - lo
    ratio = np.maximum(span / span.max(), min_ratio)
    zrange = [float(hi[2]), float(lo[2])] if z_down else [float(lo[2]), float(hi[2])]
    axis = lambda t, r: dict(title=dict(text=t), range=r)
    return dict(xaxis=axis(titles[0], [float(lo[0]), float(hi[0])]),
                yaxis=axis(titles[1], [float(lo[1]), float(hi[1])]),
                zaxis=axis(titles[2], zrange),
                aspectmode="manual",
                aspectratio=dict(x=float(ratio[0]), y=float(ratio[1]), z=float(ratio[2])),
                camera=dict(eye=dict(x=eye[0], y=eye[1], z=eye[2]), up=dict(x=0, y=0, z=1),
                            center=dict(x=0, y=0, z=0)))


_MARGIN_3D = dict(l=10, r=10, t=60, b=60)


# --- the bi-level design (chapters 5-6) ------------------------------------------------
def _box_edges(size, center):
    """x, y, z lists (None-separated) of the 12 edges of an axis-aligned box."""
    lo = np.asarray(center, float) - np.asarray(size, float) / 2
    hi = lo + np.asarray(size, float)
    c = [[(hi if (k >> j) & 1 else lo)[j] for j in range(3)] for k in range(8)]
    xs, ys, zs = [], [], []
    for i in range(8):
        for j in range(3):
            k = i | (1 << j)
            if k != i:
                for p in (c[i], c[k], (None, None, None)):
                    xs.append(p[0]); ys.append(p[1]); zs.append(p[2])
    return xs, ys, zs


def pareto_front(eta_W, kappa_W, *, selected=None, thesis=None, title=None):
    """Level 1 Pareto front (cf. thesis Fig. 6-2): kappa_s^W against eta_s^W.

    ``selected``: index of the member to highlight; ``thesis``: optional (eta, kappa)
    pairs of Table 6-4, drawn on a second y axis because their scale differs."""
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=list(eta_W), y=list(kappa_W), mode="markers+lines",
                             name="our Pareto set", marker=dict(size=9),
                             hovertemplate="eta_W=%{x:.4f}<br>kappa_W=%{y:.5g}<extra></extra>"))
    if selected is not None:
        fig.add_trace(go.Scatter(x=[eta_W[selected]], y=[kappa_W[selected]], mode="markers",
                                 name="selected", marker=dict(size=16, symbol="star", color="crimson")))
    if thesis is not None:
        te, tk = zip(*thesis)
        fig.add_trace(go.Scatter(x=te, y=tk, mode="markers", name="thesis Table 6-4 (right axis)",
                                 marker=dict(size=9, symbol="x", color="grey"), yaxis="y2"))
        fig.update_layout(yaxis2=dict(title="thesis kappa_s^W", overlaying="y", side="right"))
    fig.update_layout(title=title or "Pareto front of Level 1 (cf. thesis Fig. 6-2)",
                      xaxis_title="condition index eta_s^W (min over W_P)",
                      yaxis_title="stiffness index kappa_s^W (max over W_P)", height=500)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=60, b=120))


def workspace_and_box(geometry, box, center=None, *, n: int = 45, title=None):
    """The workspace W (zero isosurface of workspace_field) with the prescribed box W_P
    drawn inside it (cf. thesis Fig. 6-3); z points down, as in the thesis."""
    center = geometry.home if center is None else center
    fig = go.Figure()
    iso, inside = _workspace_isosurface(geometry, n, with_inside=True)  # zero level of max_i h_i
    fig.add_trace(iso)
    xs, ys, zs = _box_edges(box, center)
    fig.add_trace(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line=dict(color="crimson", width=5),
                               name="W_P"))
    lo, hi = _extent(inside, _xyz(xs, ys, zs))
    fig.update_layout(title=title or "Workspace W and the prescribed box W_P (cf. thesis Fig. 6-3)",
                      scene=_scene(lo, hi), height=560)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=_MARGIN_3D)


def grid_convergence(counts, kappa_W, eta_W, *, chosen=None):
    """kappa_s^W and eta_s^W against the number of grid points of W_P (two panels)."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("stiffness index kappa_s^W",
                                                        "condition index eta_s^W"))
    fig.add_trace(go.Scatter(x=list(counts), y=list(kappa_W), mode="lines+markers", name="kappa_W"), 1, 1)
    fig.add_trace(go.Scatter(x=list(counts), y=list(eta_W), mode="lines+markers", name="eta_W"), 1, 2)
    if chosen is not None:
        for col in (1, 2):
            fig.add_vline(x=chosen, line_dash="dot", line_color="grey", row=1, col=col)
    fig.update_xaxes(type="log", title_text="grid points of W_P")
    fig.update_layout(height=400, showlegend=False,
                      title="Grid convergence of the Level 1 objectives")
    return _card(fig, margin=dict(t=80))


def level2_curves(eps_deg, errors, targets, *, eps_d_deg=None, roots_deg=None, title=None):
    """f_i(eps) = (largest error along axis i over W_P) - target_i against eps
    (cf. thesis Fig. 6-4), with the roots and eps_d marked."""
    f = np.asarray(errors, float) - np.asarray(targets, float)
    fig = go.Figure()
    for i, name in enumerate(("f_1 (x)", "f_2 (y)", "f_3 (z)")):
        fig.add_trace(go.Scatter(x=list(eps_deg), y=f[:, i].tolist(), mode="lines", name=name))
    if roots_deg is not None:
        xs = [x for x in roots_deg if x is not None]
        fig.add_trace(go.Scatter(x=xs, y=[0.0] * len(xs), mode="markers", name="roots",
                                 marker=dict(size=9, color="black")))
    if eps_d_deg is not None:
        fig.add_vline(x=eps_d_deg, line_dash="dash", line_color="crimson",
                      annotation=dict(text=f"eps_d = {eps_d_deg:.4f} deg", xanchor="left",
                                      yanchor="bottom", bgcolor="rgba(255,255,255,0.8)"),
                      annotation_position="top right")
    fig.add_hline(y=0.0, line_color="grey")
    fig.update_layout(title=title or "f_i(eps) over W_P (cf. thesis Fig. 6-4)",
                      xaxis_title="actuator error eps, degrees", yaxis_title="f_i(eps), length unit",
                      height=480)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=80, b=110, r=40))


def worst_error_locations(points, values, box, center, *, labels=("x", "y", "z")):
    """Where in W_P each axis's largest error sits: markers inside the box wireframe."""
    fig = go.Figure()
    xs, ys, zs = _box_edges(box, center)
    fig.add_trace(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line=dict(color="grey", width=3),
                               name="W_P"))
    colours = ("#1f77b4", "#ff7f0e", "#2ca02c")
    for p, v, lab, col in zip(points, values, labels, colours):
        fig.add_trace(go.Scatter3d(x=[p[0]], y=[p[1]], z=[p[2]], mode="markers+text",
                                   marker=dict(size=8, color=col), text=[f"max |d{lab}| = {v:.4g}"],
                                   textposition="top center", name=f"largest {lab} error"))
    lo, hi = _extent(_xyz(xs, ys, zs), np.asarray(points, float))
    fig.update_layout(title="Where the largest error along each axis sits in W_P",
                      scene=_scene(lo, hi, pad=0.15), height=560)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=_MARGIN_3D)


def design_members_figure(members, eps_deg, curves, targets):
    """Static explorer of the cascade: a slider over Pareto members, each step showing
    that member's f_i(eps) curves and eps_d (precomputed ``curves[k]``, shape (n, 3))."""
    targets = np.asarray(targets, float)
    fig = go.Figure()
    steps = []
    for k, (m, cur) in enumerate(zip(members, curves)):
        f = np.asarray(cur) - targets
        for i, name in enumerate(("f_1 (x)", "f_2 (y)", "f_3 (z)")):
            fig.add_trace(go.Scatter(x=list(eps_deg), y=f[:, i].tolist(), mode="lines", name=name,
                                     visible=(k == 0), line=dict(color=("#1f77b4", "#ff7f0e", "#2ca02c")[i])))
        eps_d = None if m.level2 is None else m.level2.eps_d_deg
        fig.add_trace(go.Scatter(x=[] if eps_d is None else [eps_d, eps_d], y=[] if eps_d is None else
                                 [float(f.min()), float(f.max())], mode="lines", name="eps_d",
                                 visible=(k == 0), line=dict(color="crimson", dash="dash")))
        g = m.geometry
        label = (f"Pareto member {k + 1}: a={g.a:.2f} b={g.b:.2f} R={g.R:.2f} r={g.r:.2f}"
                 f"<br>eta_W={m.eta_W:.4f}, kappa_W={m.kappa_W:.4g}, eps_d="
                 + ("none" if eps_d is None else f"{eps_d:.4f} deg"))
        # "update" with the title as title.text: the data and the title change together
        steps.append(dict(method="update", label=str(k + 1),
                          args=[{"visible": [j // 4 == k for j in range(4 * len(members))]},
                                {"title.text": label}]))
    first = steps[0]["args"][1]["title.text"] if steps else "Pareto members"
    fig.add_hline(y=0.0, line_color="grey")
    fig.update_layout(title=dict(text=first, y=0.97, yanchor="top", yref="container"),
                      sliders=[dict(active=0, steps=steps, pad=dict(t=60),
                                    currentvalue=dict(prefix="Pareto member "))],
                      xaxis_title="actuator error eps, degrees", yaxis_title="f_i(eps)", height=560)
    return _card(fig, legend=dict(orientation="h", x=1.0, xanchor="right", y=1.02,
                                  yanchor="bottom"), margin=dict(t=110, b=60))


# --- kinematics and workspace (chapter 2) ----------------------------------------------
def _segments(pairs):
    """x, y, z lists of line segments (p, q), separated by None, for one Scatter3d."""
    xs, ys, zs = [], [], []
    for p, q in pairs:
        for v in (p, q, (None, None, None)):
            xs.append(v[0]); ys.append(v[1]); zs.append(v[2])
    return xs, ys, zs


def robot_points(geometry, point, *, width: float | None = None):
    """Joint positions of the robot at end-effector position ``point`` (lower mode, IK branch).

    Returns a dict of arrays: ``A`` (3, 3) revolute joint centres, ``B`` (3, 3) elbows,
    ``C`` (3, 3) platform mid-joints, ``P`` (3,), ``theta`` (3,) radians, and the four
    corners of each distal parallelogram, ``B2`` and ``C2`` (3, 2, 3): B_i -/+ w f_i and
    C_i -/+ w f_i with half-width w (default r/3; the thesis gives no value, it only sets
    the drawing).  Raises :class:`deltalib.errors.UnreachableError` outside W.
    """
    P = as_points(point, "point")
    if P.shape != (3,):
        raise InputError(f"point must be one (x, y, z); got shape {P.shape}")
    theta = ik(geometry, P)
    w = geometry.r / 3.0 if width is None else float(width)
    z = np.array([0.0, 0.0, 1.0])
    A = geometry.R * E
    B = A + geometry.a * (np.cos(theta)[:, None] * E + np.sin(theta)[:, None] * z)
    C = P + geometry.r * E
    offs = np.stack([-w * F, w * F], axis=1)  # (3 legs, 2 sides, 3)
    return {"A": A, "B": B, "C": C, "P": P, "theta": theta,
            "B2": B[:, None, :] + offs, "C2": C[:, None, :] + offs}


def _robot_trace_data(geometry, point):
    """Data of the six robot traces (see :func:`robot_traces`), as a list of dicts."""
    k = robot_points(geometry, point)
    A, B, B2, C2, P = k["A"], k["B"], k["B2"], k["C2"], k["P"]
    base = [(A[i], A[(i + 1) % 3]) for i in range(3)] + [(B2[i, 0] - B[i] + A[i], B2[i, 1] - B[i] + A[i]) for i in range(3)]
    prox = [(A[i], B[i]) for i in range(3)] + [(B2[i, 0], B2[i, 1]) for i in range(3)]
    dist = [(B2[i, s], C2[i, s]) for i in range(3) for s in range(2)]
    ring = [C2[i, s] for i in range(3) for s in range(2)]
    plat = [(ring[j], ring[(j + 1) % 6]) for j in range(6)]
    joints = np.concatenate([A, B2.reshape(-1, 3), C2.reshape(-1, 3)])
    out = []
    for segs in (base, prox, dist, plat):
        x, y, z = _segments(segs)
        out.append(dict(x=x, y=y, z=z))
    out.append(dict(x=joints[:, 0].tolist(), y=joints[:, 1].tolist(), z=joints[:, 2].tolist()))
    out.append(dict(x=[float(P[0])], y=[float(P[1])], z=[float(P[2])]))
    return out


def robot_traces(geometry, point):
    """Plotly traces of the robot at ``point``: base with joint axes, proximal links with
    the elbow bars, the distal parallelograms, the platform, the joints and P."""
    data = _robot_trace_data(geometry, point)
    styles = [("base", dict(color="#444", width=7)), ("proximal links a", dict(color="#1f77b4", width=9)),
              ("distal parallelograms b", dict(color="#ff7f0e", width=4)),
              ("platform r", dict(color="#2ca02c", width=7))]
    traces = [go.Scatter3d(mode="lines", name=n, line=l, hoverinfo="skip", **d)
              for (n, l), d in zip(styles, data[:4])]
    traces.append(go.Scatter3d(mode="markers", name="joints", marker=dict(size=3, color="#222"),
                               hoverinfo="skip", **data[4]))
    traces.append(go.Scatter3d(mode="markers", name="P", marker=dict(size=6, color="crimson"),
                               hovertemplate="P = (%{x:.3f}, %{y:.3f}, %{z:.3f})<extra></extra>", **data[5]))
    return traces


def _robot_scene(geometry, extent=None):
    """A fixed 3-D scene around the robot, z reversed (positive downwards, as in the thesis)."""
    reach = geometry.a + geometry.b
    ext = extent if extent is not None else max(geometry.R, geometry.r) + geometry.a + 0.5 * geometry.b
    return dict(xaxis=dict(range=[-ext, ext], title="x"), yaxis=dict(range=[-ext, ext], title="y"),
                zaxis=dict(range=[reach + 5, -0.4 * reach], title="z (down)"),
                aspectmode="manual", aspectratio=dict(x=1, y=1, z=(1.4 * reach + 5) / (2 * ext)),
                camera=dict(eye=dict(x=1.35, y=-1.35, z=-0.55), up=dict(x=0, y=0, z=-1),
                            center=dict(x=0, y=0, z=0)))


def robot_figure(geometry, point, *, title=None):
    """The robot drawn at end-effector position ``point`` (cf. thesis Figs. 2-1 and 2-2)."""
    fig = go.Figure(robot_traces(geometry, point))
    th = np.rad2deg(robot_points(geometry, point)["theta"])
    fig.update_layout(title=title or (f"P = ({point[0]:.4g}, {point[1]:.4g}, {point[2]:.4g}), theta = ("
                                      + ", ".join(f"{t:.2f}" for t in th) + ") deg"),
                      scene=_robot_scene(geometry), height=580)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=_MARGIN_3D)


def robot_path_slider(geometry, points, *, labels=None, title=None):
    """The robot at each of ``points`` (m, 3), one slider step per point (frames precomputed,
    so the slider works in the static book).  ``labels``: slider step labels."""
    points = np.asarray(points, float)
    labels = labels if labels is not None else [str(k) for k in range(len(points))]
    frames, steps = [], []
    for k, (p, lab) in enumerate(zip(points, labels)):
        th = np.rad2deg(robot_points(geometry, p)["theta"])
        name = f"f{k}"
        text = (f"P = ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}); theta = ("
                + ", ".join(f"{t:.2f}" for t in th) + ") deg")
        frames.append(go.Frame(name=name, data=[go.Scatter3d(**d) for d in _robot_trace_data(geometry, p)],
                               traces=list(range(6)), layout=dict(title_text=text)))
        steps.append(dict(method="animate", label=lab,
                          args=[[name], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                             transition=dict(duration=0))]))
    fig = go.Figure(robot_traces(geometry, points[0]), frames=frames)
    fig.update_layout(title=title or frames[0].layout.title.text, scene=_robot_scene(geometry),
                      height=640, legend=dict(orientation="h", x=1.0, xanchor="right", y=1.0,
                                              yanchor="bottom"),
                      sliders=[dict(active=0, steps=steps, currentvalue=dict(prefix="step: "),
                                    pad=dict(t=10))])
    return _card(fig, margin=dict(l=10, r=10, t=90, b=40))


def _workspace_isosurface(geometry, n, name="W", visible=True, with_inside=False):
    """The zero isosurface of W; with ``with_inside`` also the grid points inside W
    (m, 3), from which a scene is framed to the drawn surface."""
    pts, field = workspace_field(geometry, n)
    f4 = lambda v: v.ravel().astype("float32")  # half the bytes; ample for a drawing
    iso = go.Isosurface(x=f4(pts[..., 0]), y=f4(pts[..., 1]), z=f4(pts[..., 2]),
                        value=f4(field), isomin=0.0, isomax=0.0, surface=dict(count=1),
                        caps=dict(x_show=False, y_show=False, z_show=False), opacity=0.35,
                        colorscale=[[0, "#6baed6"], [1, "#6baed6"]], showscale=False, name=name,
                        visible=visible, hoverinfo="skip", showlegend=True)
    if not with_inside:
        return iso
    inside = pts[field <= 0.0]
    return iso, (inside if len(inside) else pts.reshape(-1, 3))


def workspace_presets(geometries, labels, *, box=None, n: int = 31, title=None):
    """Workspaces of several designs, one dropdown entry per design (static-book friendly).

    ``box``: optional (LX, LY, LZ), drawn about each design's home position.
    """
    traces, per, extents = [], 2 if box is not None else 1, []
    for k, (g, lab) in enumerate(zip(geometries, labels)):
        iso, inside = _workspace_isosurface(g, n, name=f"W, {lab}", visible=(k == 0),
                                            with_inside=True)
        traces.append(iso)
        extents.append(inside)
        if box is not None:
            xs, ys, zs = _box_edges(box, g.home)
            traces.append(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", name="box about home",
                                       line=dict(color="crimson", width=5), visible=(k == 0)))
            extents.append(_xyz(xs, ys, zs))
    buttons = []
    for k, lab in enumerate(labels):
        vis = [j // per == k for j in range(len(traces))]
        # restyle: only the traces' visibility changes; the title and the scene stay
        buttons.append(dict(label=lab, method="restyle", args=[{"visible": vis}]))
    lo, hi = _extent(*extents)   # one frame for all designs, so that they compare
    fig = go.Figure(traces)
    # the title at the top of the card, the menu below it, just above the scene
    fig.update_layout(title=dict(text=title or "Workspace W for several designs", y=0.98,
                                 yanchor="top", yref="container"),
                      updatemenus=[dict(buttons=buttons, direction="down", x=0.0, xanchor="left",
                                        y=1.0, yanchor="bottom", pad=dict(b=6),
                                        showactive=True)],
                      scene=_scene(lo, hi), height=620)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=dict(l=10, r=10, t=100, b=60))


def _level_zero(x, y, values, name, color, dash=None):
    """A contour line at level 0 of ``values`` (rows along y), for W's boundary."""
    return go.Contour(x=x, y=y, z=values.astype("float32"), showscale=False, name=name,
                      contours=dict(start=0.0, end=0.0, size=1.0, coloring="none"),
                      line=dict(color=color, width=3, dash=dash), showlegend=True, hoverinfo="skip")


def workspace_slice(geometry, z, *, printed=None, n: int = 121, title=None):
    """Horizontal section z = const of W: the curve max_i h_i = 0, which bounds the points
    where IK is solvable, and (if ``printed`` is given, a function h(geometry, points) ->
    (..., 3)) the curve max_i printed_i = 0 of that formula."""
    ext = max(geometry.R, geometry.r) + geometry.a + geometry.b
    xs = np.linspace(-ext, ext, n)
    X, Y = np.meshgrid(xs, xs, indexing="xy")
    pts = np.stack([X, Y, np.full_like(X, z)], axis=-1)
    scale = 4.0 * geometry.a**2 * geometry.b**2
    fig = go.Figure(_level_zero(xs, xs, h(geometry, pts).max(axis=-1) / scale,
                                "W: max h_i = 0 (eq. 2.39 corrected; IK solvable inside)", "#1f77b4"))
    if printed is not None:
        fig.add_trace(_level_zero(xs, xs, printed(geometry, pts).max(axis=-1) / scale,
                                  "eq. 2.39 as printed", "crimson", "dash"))
    fig.update_layout(title=title or f"Section z = {z:.4g} of the workspace",
                      xaxis_title="x", yaxis=dict(title="y", scaleanchor="x"), height=560)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=60, b=110))


# --- stiffness and accuracy maps (chapters 3-4) ----------------------------------------
def _wants_log(arrays, zmin=None, zmax=None, log=None) -> bool:
    """Whether maps of ``arrays`` get a log colour scale: ``log`` if given, else when every
    finite value (and zmin) is positive and max/min exceeds :data:`LOG_SPAN`."""
    if log is not None:
        return bool(log)
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays])
    vals = vals[np.isfinite(vals)]
    if not len(vals) or vals.min() <= 0.0 or (zmin is not None and zmin <= 0.0):
        return False
    lo = vals.min() if zmin is None else max(vals.min(), zmin)
    hi = vals.max() if zmax is None else min(vals.max(), zmax)
    return bool(hi / lo > LOG_SPAN)


def _log_ticks(lo: float, hi: float):
    """Colour-bar ticks of a log scale between positive ``lo`` and ``hi``: positions in
    log10 and labels in the quantity's own units (1, 2, 5 per decade when few decades)."""
    e0, e1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi)))
    mantissas = (1, 2, 5) if e1 - e0 <= 3 else (1,)
    vals = [m * 10.0**e for e in range(e0, e1 + 1) for m in mantissas]
    vals = [v for v in vals if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9)] or [lo, hi]
    return [float(np.log10(v)) for v in vals], [f"{v:.3g}" for v in vals]


def _heatmap(x, y, values, *, colorbar_title, zmin=None, zmax=None, colorscale="Viridis",
             hover="value", log=False):
    """A heatmap trace of a map values[ix, iy] on the grid (x, y); NaN (outside W) blank.

    With ``log`` the colours follow log10 of the values (zmin/zmax in the values' units),
    the colour bar is labelled in the values' units and the hover shows the value."""
    v = np.asarray(values, float).T  # plotly rows are y; NaN is drawn as a gap
    v = np.where(np.isfinite(v), v, np.nan)
    colorbar = dict(title=dict(text=colorbar_title, side="right"), exponentformat="power")
    if log:
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(v > 0, np.log10(v), np.nan)
        lo = 10.0 ** np.nanmin(c) if zmin is None else zmin
        hi = 10.0 ** np.nanmax(c) if zmax is None else zmax
        tickvals, ticktext = _log_ticks(lo, hi)
        colorbar.update(tickvals=tickvals, ticktext=ticktext)
        # float32 keeps 7 digits for the colours and halves the page size of the book
        return go.Heatmap(x=np.asarray(x), y=np.asarray(y), z=c.astype(np.float32),
                          customdata=v.astype(np.float32), zmin=float(np.log10(lo)),
                          zmax=float(np.log10(hi)), colorscale=colorscale, colorbar=colorbar,
                          hovertemplate="x=%{x:.2f}<br>y=%{y:.2f}<br>" + hover
                          + "=%{customdata:.5g}<extra></extra>")
    return go.Heatmap(x=np.asarray(x), y=np.asarray(y), z=v.astype(np.float32),
                      zmin=zmin, zmax=zmax, colorscale=colorscale, colorbar=colorbar,
                      hovertemplate="x=%{x:.2f}<br>y=%{y:.2f}<br>" + hover + "=%{z:.5g}<extra></extra>")


def _map_layout(fig, title, height=520, *, slider=False):
    fig.update_layout(title=title, xaxis_title="x", yaxis_title="y",
                      yaxis=dict(scaleanchor="x", scaleratio=1), height=height)
    return _card(fig, margin=dict(l=60, r=20, t=60, b=110 if slider else 50))


def plane_map(x, y, values, *, title, colorbar_title, zmin=None, zmax=None,
              colorscale="Viridis", height=520, log=None):
    """One map on a plane z = const (cf. thesis Figs. 3-4, 4-2 to 4-7): values[ix, iy]
    on the grid of :func:`deltalib.accuracy.plane_points`, NaN outside W.

    ``log``: colour by log10 of the values (True), linearly (False), or (None, the
    default) log when the positive values span more than a factor :data:`LOG_SPAN`, so
    that a map over decades is not one flat colour; the colour bar is then labelled in
    the values' units.  ``colorbar_title`` should name the quantity and its unit."""
    use_log = _wants_log([values], zmin, zmax, log)
    fig = go.Figure(_heatmap(x, y, values, colorbar_title=colorbar_title, zmin=zmin, zmax=zmax,
                             colorscale=colorscale, hover=colorbar_title, log=use_log))
    return _map_layout(fig, title, height)


def plane_map_slider(frames, labels, *, title, colorbar_title, slider_prefix, zmin=None,
                     zmax=None, colorscale="Viridis", height=580, log=None):
    """Maps over precomputed frames with a slider, drawn without a kernel in the book.

    ``frames``: list of (x, y, values) on each frame's grid; ``labels``: slider labels.
    The colour range is shared by all frames (from ``zmin``/``zmax`` or the data), on a
    log scale under the rule of :func:`plane_map`.  The slider animates to frames that
    hold data only, so the title and the axes stay as they are."""
    use_log = _wants_log([v for _, _, v in frames], zmin, zmax, log)
    finite = lambda v: np.asarray(v, float)[np.isfinite(np.asarray(v, float))
                                            & ((np.asarray(v, float) > 0) if use_log else True)]
    if zmin is None:
        zmin = float(min(finite(v).min() for _, _, v in frames))
    if zmax is None:
        zmax = float(max(finite(v).max() for _, _, v in frames))
    traces = [_heatmap(x, y, v, colorbar_title=colorbar_title, zmin=zmin, zmax=zmax,
                       colorscale=colorscale, hover=colorbar_title, log=use_log)
              for x, y, v in frames]
    fig = go.Figure(traces[0], frames=[go.Frame(data=[t], name=str(k)) for k, t in enumerate(traces)])
    steps = [dict(method="animate", label=str(lab),
                  args=[[str(k)], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                       transition=dict(duration=0))])
             for k, lab in enumerate(labels)]
    fig.update_layout(sliders=[dict(active=0, steps=steps, currentvalue=dict(prefix=slider_prefix),
                                    pad=dict(t=50))])
    return _map_layout(fig, title, height, slider=True)


def stiffness_ellipsoid_figure(geometry, point, *, k: float = 1.0, n: int = 40, title=None):
    """The stiffness ellipsoid at one pose (cf. thesis Fig. 3-5): semi-axes sigma_1..3
    (eigenvalues of K) along the principal directions, drawn in 3-D with its axes."""
    ax, V = ellipsoid(geometry, point, k=k)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    X = (sphere * ax) @ V.T
    fig = go.Figure(go.Surface(x=X[..., 0], y=X[..., 1], z=X[..., 2], opacity=0.55,
                               colorscale="Blues", showscale=False, name="ellipsoid",
                               hoverinfo="skip"))
    colors = ["crimson", "darkorange", "seagreen"]
    for i in range(3):
        end = ax[i] * V[:, i]
        fig.add_trace(go.Scatter3d(x=[-end[0], end[0]], y=[-end[1], end[1]], z=[-end[2], end[2]],
                                   mode="lines", line=dict(color=colors[i], width=7),
                                   name=f"sigma_{i + 1} = {ax[i]:.4g}"))
    span = float(ax.max()) * 1.1
    fig.update_layout(title=title or ("Stiffness ellipsoid at P = (" + ", ".join(f"{c:.4g}" for c in point)
                                      + ") (cf. thesis Fig. 3-5)"),
                      scene=_scene([-span] * 3, [span] * 3, pad=0.0), height=560)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=_MARGIN_3D)


def input_output_region(geometry, point, eps_rad, *, n: int = 9, title=None):
    """The input box theta_0 +/- eps with its corners E_1..E_8 (joint space, degrees
    about theta_0) and the output region it maps to (task space, about P_0), side by side
    (cf. thesis Fig. 4-1).  The output region is forward kinematics of an n^3 sample of the
    input box; the corners' images are marked."""
    P0 = np.asarray(point, float)
    theta0 = ik(geometry, P0)
    s = np.linspace(-1.0, 1.0, n)
    grid = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    out = _fk_in_mode_of(geometry, theta0 + eps_rad * grid, P0, invalid="raise") - P0
    corners_out = _fk_in_mode_of(geometry, theta0 + eps_rad * CORNERS, P0, invalid="raise") - P0
    deg = np.degrees(eps_rad)
    fig = make_subplots(rows=1, cols=2, specs=[[{"type": "scene"}, {"type": "scene"}]],
                        subplot_titles=("input box R (joint space, deg about theta_0)",
                                        "output region (task space, about P_0)"))
    edges = _box_edges([2 * deg] * 3, [0, 0, 0])
    fig.add_trace(go.Scatter3d(x=edges[0], y=edges[1], z=edges[2], mode="lines",
                               line=dict(color="grey"), name="input box", showlegend=False), 1, 1)
    labels = [f"E{k + 1}" for k in range(8)]
    fig.add_trace(go.Scatter3d(x=deg * CORNERS[:, 0], y=deg * CORNERS[:, 1], z=deg * CORNERS[:, 2],
                               mode="markers+text", text=labels, marker=dict(size=5, color="crimson"),
                               name="corners E_1..E_8"), 1, 1)
    fig.add_trace(go.Scatter3d(x=out[:, 0], y=out[:, 1], z=out[:, 2], mode="markers",
                               marker=dict(size=2, color="steelblue", opacity=0.5),
                               name=f"FK of a {n}^3 sample of the box"), 1, 2)
    fig.add_trace(go.Scatter3d(x=corners_out[:, 0], y=corners_out[:, 1], z=corners_out[:, 2],
                               mode="markers+text", text=labels, marker=dict(size=5, color="crimson"),
                               name="images of the corners", showlegend=False), 1, 2)
    span_in = 1.15 * deg
    lo_out, hi_out = _extent(out, corners_out)
    fig.update_layout(
        title=title or (f"Input box and output region at P_0 = ({', '.join(f'{c:.4g}' for c in P0)}), "
                        f"eps = {eps_rad:g} rad (cf. thesis Fig. 4-1)"),
        scene=_scene([-span_in] * 3, [span_in] * 3, z_down=False, pad=0.0,
                     titles=("d theta_11 (deg)", "d theta_12 (deg)", "d theta_13 (deg)")),
        scene2=_scene(lo_out, hi_out, z_down=False, titles=("dx", "dy", "dz")),
        height=540)
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=dict(l=10, r=10, t=90, b=60))


def mesh_study_figure(nodes, deflection_mm, *, title=None):
    """Maximum end-point deflection against mesh size (thesis Table 3-3)."""
    fig = go.Figure(go.Scatter(x=list(nodes), y=list(deflection_mm), mode="lines+markers",
                               name="Table 3-3"))
    fig.update_layout(title=title or "Mesh study of thesis Table 3-3",
                      xaxis_title="mesh size (number of nodes)",
                      yaxis_title="maximum deflection at the end point (mm)", height=400)
    return _card(fig, margin=dict(t=60))


def workspace_section(geometry, *, y: float = 0.0, boxes=(), points=(), n: int = 161, title=None):
    """Vertical section y = const of W (the x-z plane through the axis by default): the
    curve max_i h_i = 0, the x-z outlines of boxes given as (label, size, center), and
    marked points given as (label, (x, y, z)).  z points down."""
    ext = max(geometry.R, geometry.r) + geometry.a + geometry.b
    xs = np.linspace(-ext, ext, n)
    zs = np.linspace(0.0, geometry.a + geometry.b, n)
    X, Z = np.meshgrid(xs, zs, indexing="xy")
    pts = np.stack([X, np.full_like(X, y), Z], axis=-1)
    field = h(geometry, pts).max(axis=-1) / (4.0 * geometry.a**2 * geometry.b**2)
    fig = go.Figure(_level_zero(xs, zs, field, "boundary of W", "#1f77b4"))
    colors = ["crimson", "#2ca02c", "#9467bd", "#8c564b"]
    for k, (label, size, center) in enumerate(boxes):
        lo = np.asarray(center, float) - np.asarray(size, float) / 2
        hi = lo + np.asarray(size, float)
        fig.add_trace(go.Scatter(x=[lo[0], hi[0], hi[0], lo[0], lo[0]], y=[lo[2], lo[2], hi[2], hi[2], lo[2]],
                                 mode="lines+markers", name=label,
                                 line=dict(color=colors[k % len(colors)], width=2, dash="dash" if k else "solid")))
    for label, p in points:
        fig.add_trace(go.Scatter(x=[p[0]], y=[p[2]], mode="markers", name=label,
                                 marker=dict(size=10, symbol="x", color="black")))
    fig.update_layout(title=title or f"Section y = {y:.4g} of the workspace", xaxis_title="x",
                      yaxis=dict(title="z (down)", autorange="reversed", scaleanchor="x"),
                      height=560)
    return _card(fig, legend=_LEGEND_BELOW, margin=dict(t=60, b=110))


# --- interval validation (section 6.4) -------------------------------------------------
_PAVING_STYLE = (("inner", "inside W (proved)", "rgba(46, 139, 87, 0.55)"),
                 ("boundary", "undecided", "rgba(255, 191, 0, 0.85)"),
                 ("outside", "outside W (proved)", "rgba(200, 30, 45, 0.8)"))


def _rectangles(boxes, i, j):
    """x, y lists (None-separated closed rectangles) of boxes projected on axes i, j."""
    xs, ys = [], []
    for lo, hi in boxes:
        xs += [lo[i], hi[i], hi[i], lo[i], lo[i], None]
        ys += [lo[j], lo[j], hi[j], hi[j], lo[j], None]
    return xs, ys


def paving_slices(paving, levels, *, axis: int = 2, title=None):
    """Sections of a SIVIA paving (:func:`deltalib.interval.certify_box`) by the planes
    coordinate[axis] = level, one slider step per level: the boxes cut by the plane,
    green proved inside W, amber undecided, red proved outside.  Works without a kernel."""
    names = "xyz"
    i, j = [k for k in range(3) if k != axis]
    fig = go.Figure()
    for n, level in enumerate(levels):
        for key, label, color in _PAVING_STYLE:
            boxes = getattr(paving, key)
            cut = boxes[(boxes[:, 0, axis] <= level) & (boxes[:, 1, axis] >= level)] if len(boxes) else boxes
            xs, ys = _rectangles(cut, i, j)
            fig.add_trace(go.Scatter(x=xs, y=ys, fill="toself", mode="lines", name=label,
                                     line=dict(width=0.5, color="rgba(60,60,60,0.6)"),
                                     fillcolor=color, visible=(n == 0), legendgroup=key,
                                     showlegend=True, hoverinfo="skip"))
    steps = []
    for n, level in enumerate(levels):
        vis = [False] * (3 * len(levels))
        vis[3 * n:3 * n + 3] = [True] * 3
        # restyle: only the visibility of the traces changes; title and axes stay
        steps.append(dict(method="restyle", label=f"{level:.4g}", args=[{"visible": vis}]))
    lo, hi = np.asarray(paving.lo), np.asarray(paving.hi)
    fig.update_layout(
        title=title or "SIVIA paving of W_P",
        sliders=[dict(active=0, steps=steps, currentvalue=dict(prefix=f"{names[axis]} = "), pad=dict(t=40))],
        xaxis=dict(title=names[i], range=[lo[i], hi[i]]),
        yaxis=dict(title=names[j], range=[lo[j], hi[j]], scaleanchor="x"),
        height=620)
    return _card(fig, legend=dict(orientation="h", x=1.0, xanchor="right", y=1.0, yanchor="bottom"),
                 margin=dict(t=100, b=110))


def paving_3d(paving, *, keys=("boundary", "outside"), title=None):
    """The boxes of a paving as 3-D meshes (default: undecided and proved-outside boxes;
    the inner boxes fill the rest), with the outline of W_P.  z down, as in the thesis."""
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    bits = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)])
    fig = go.Figure()
    for key, label, color in _PAVING_STYLE:
        if key not in keys:
            continue
        boxes = getattr(paving, key)
        if not len(boxes):
            continue
        verts = np.where(bits[None], boxes[:, None, 1, :], boxes[:, None, 0, :]).reshape(-1, 3)
        tri = (faces[None] + 8 * np.arange(len(boxes))[:, None, None]).reshape(-1, 3)
        fig.add_trace(go.Mesh3d(x=verts[:, 0], y=verts[:, 1], z=verts[:, 2], i=tri[:, 0], j=tri[:, 1],
                                k=tri[:, 2], color=color.replace("rgba", "rgb").rsplit(",", 1)[0] + ")",
                                opacity=0.6, name=f"{label} ({len(boxes)} boxes)", showlegend=True,
                                flatshading=True, hoverinfo="skip"))
    lo, hi = np.asarray(paving.lo), np.asarray(paving.hi)
    xs, ys, zs = _box_edges(hi - lo, (lo + hi) / 2)
    fig.add_trace(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line=dict(color="black", width=3),
                               name="W_P", hoverinfo="skip"))
    if paving.witness is not None:
        w = paving.witness
        fig.add_trace(go.Scatter3d(x=[w[0]], y=[w[1]], z=[w[2]], mode="markers", name="witness (proved outside)",
                                   marker=dict(size=5, color="black", symbol="x")))
    fig.update_layout(title=title or "Paving of W_P", height=580, scene=_scene(lo, hi))
    return _card(fig, legend=_LEGEND_BELOW_3D, margin=_MARGIN_3D)


def certified_leaves(cert, *, targets=None, unit="length unit", title=None):
    """Sub-boxes of the accuracy branch and bound (:func:`deltalib.interval.certify_accuracy`)
    drawn at their centres, sized by width and coloured by their guaranteed bound
    (max over axes of bound / target, or of the bound itself): where the bisection had to go."""
    c = cert.leaves.mean(axis=1)
    w = (cert.leaves[:, 1] - cert.leaves[:, 0]).max(axis=1)
    if targets is not None:
        val = (cert.leaf_upper / np.asarray(targets, float)).max(axis=1)
        cbar = "bound / target"
    else:
        val = cert.leaf_upper.max(axis=1)
        cbar = f"bound ({unit})"
    size = 3 + 12 * (w / w.max())
    fig = go.Figure(go.Scatter3d(
        x=c[:, 0], y=c[:, 1], z=c[:, 2], mode="markers",
        marker=dict(size=size, color=val, colorscale="Viridis", opacity=0.8,
                    colorbar=dict(title=dict(text=cbar, side="right"))),
        text=[f"width {a:.3g}, {cbar} {b:.4g}" for a, b in zip(w, val)], hoverinfo="text",
        name="sub-boxes"))
    lo, hi = _extent(cert.leaves[:, 0], cert.leaves[:, 1])
    fig.update_layout(title=title or f"Branch and bound: {len(c)} sub-boxes", height=580,
                      scene=_scene(lo, hi))
    return _card(fig, margin=_MARGIN_3D)


def cost_bars(labels, seconds, work, *, title=None):
    """Wall time of each method on a log axis, annotated with its work (boxes, points)."""
    fig = go.Figure(go.Bar(x=list(labels), y=list(seconds), text=list(work), textposition="outside",
                           cliponaxis=False))
    t = np.asarray(seconds, float)
    t = t[np.isfinite(t) & (t > 0)]
    # headroom above the tallest bar (log axis: in decades) for its text outside
    rng = None if not len(t) else [float(np.log10(t.min())) - 0.3, float(np.log10(t.max())) + 0.6]
    fig.update_layout(title=title or "Wall time, same design, same machine, one run",
                      yaxis=dict(type="log", title="seconds", range=rng), height=480)
    return _card(fig, margin=dict(t=70, b=90))


#: Line colours of the figures with several series (plotly's default sequence).
_PALETTE = ("#636efa", "#ef553b", "#00cc96", "#ab63fa", "#ffa15a")
#: Axis labels of the tolerance classes (deltalib.tolerance.CLASSES) in the book's figures.
_CLASS_LABELS = {"length": "lengths a, b, R, r", "angle": "base angles phi", "eps": "actuators theta0",
                 "height": "heights h, hp", "tilt": "axis tilts", "platform_angle": "platform angles psi"}


def tolerance_budget(shares, *, tolerances=None, title=None):
    """Each parameter class's share (%) of the first-order error along x, y and z at the
    point of W_P where that axis's worst case is largest: grouped bars, one group per
    class (``shares`` {class: (sx, sy, sz)}, fractions; ``tolerances`` {class: text}
    for the axis labels)."""
    names = list(shares)
    labels = [_CLASS_LABELS.get(c, c) + (f" ({tolerances[c]})" if tolerances and c in tolerances else "")
              for c in names]
    fig = go.Figure([go.Bar(name=f"e_{ax}", x=labels, y=[100.0 * shares[c][k] for c in names],
                            text=[f"{100.0 * shares[c][k]:.1f}" for c in names], textposition="outside",
                            cliponaxis=False)
                     for k, ax in enumerate("xyz")])
    top = max(100.0 * max(v) for v in shares.values())
    fig.update_layout(barmode="group", height=480, yaxis=dict(title="share of the error (%)", range=[0, 1.15 * top]),
                      title=title or "Tolerance budget: each class's share of the worst-case error")
    return _card(fig, legend=_LEGEND_BELOW | dict(y=-0.22), margin=dict(t=70, b=130))


def parallelogram_study(mismatch, ratio, tilt_deg, *, threshold=None, title=None):
    """The rod-by-rod parallelogram against the ideal one: left, the worst position error
    of the rod-by-rod model over that of the ideal-parallelogram model against the rods'
    mismatch within a pair (as a fraction of their common tolerance); right, the largest
    platform tilt (degrees).  ``ratio`` and ``tilt_deg`` {label: values} (one line each,
    e.g. per joint spacing); ``threshold`` the ratio drawn dashed (1.1: off by 10 %)."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("|e| rod by rod / |e| ideal parallelogram",
                                                        "largest platform tilt (deg)"))
    for k, (label, values) in enumerate(ratio.items()):
        fig.add_trace(go.Scatter(x=list(mismatch), y=list(values), mode="lines+markers", name=label,
                                 legendgroup=label, line=dict(color=_PALETTE[k % len(_PALETTE)])), 1, 1)
        fig.add_trace(go.Scatter(x=list(mismatch), y=list(tilt_deg[label]), mode="lines+markers", name=label,
                                 legendgroup=label, showlegend=False,
                                 line=dict(color=_PALETTE[k % len(_PALETTE)])), 1, 2)
    if threshold is not None:
        fig.add_hline(y=threshold, line=dict(color="gray", dash="dash"), row=1, col=1)
    fig.update_xaxes(title="mismatch of a pair / rod tolerance")
    fig.update_yaxes(title="ratio", row=1, col=1)
    fig.update_yaxes(title="deg", row=1, col=2)
    fig.update_layout(height=480, title=title or "The parallelogram rod by rod")
    return _card(fig, legend=_LEGEND_BELOW | dict(y=-0.2), margin=dict(t=80, b=130))
