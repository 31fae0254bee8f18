"""The book's live explorers, computed in the reader's browser with no kernel.

One function per explorer; each returns an IPython display object whose HTML is the
explorer's root element (class ``deltalib-explorer``, ``data-explorer`` naming the kind,
``data-config`` its defaults as JSON) and a small loader script.  The loader finds the
book's ``_static`` folder from Sphinx's own ``documentation_options.js`` tag (so it works at
any page depth, over http and from ``file://``), loads the vendored plotly.js (shared with
:func:`deltalib.book.figures.show`), then ``_static/explorers/deltalib.js`` (the JavaScript port of
the core) and ``_static/explorers/explorers.js`` (the explorers' interface), all as classic
scripts, and mounts every explorer of the page.  The root stays hidden until then, so
with JavaScript disabled the page shows the chapter's static figures and a note instead.

* :func:`kinematics` (chapter 2): a, b, R, r and P = (x, y, z); the robot, theta, the section
  of W through P and whether the case study's box fits.
* :func:`stiffness` (chapter 3): kappa_s or eta_s on a plane z, over a, b, R, r, z and k.
* :func:`error` (chapter 4): the geometric model's errors on a plane z, over a, b, R, r, z, eps,
  and beside them the inverse condition numbers of J and the first-order / geometric ratio.
* :func:`level2` (chapter 5): the error curves f_i(eps) and eps_d over G, the box and targets.
* :func:`tolerance` (chapter 8): the worst-case pose error of a built robot at P over the
  tolerance box (every vertex) beside the linear estimate, over a, b, R, r, P, T, A and eps.
* :func:`firmware` (chapter 11): a pasted Klipper ``rotary_delta`` configuration, read in
  the page, and its accuracy at K steps or its reachable and usable region on a plane z of
  Klipper's frame, with Klipper's own limits (lengths in mm there).

(The folder is ``book/_static/explorers``, not ``book/_static/deltalib``: Sphinx applies the
book's ``exclude_patterns``, among them ``deltalib/**``, to the static files it copies.)

In a live kernel (JupyterLab) the same functions return an :class:`ExplorerWidget`
instead, an anywidget whose ES module is ``deltalib.js`` and ``explorers.js`` themselves,
read from ``book/_static/explorers`` (one implementation for both), followed by a short
``render`` that mounts the explorer with the widget's state; plotly.js comes from the plotly
package's own ``plotly.min.js`` (no CDN), sent as a trait with the first explorer a kernel
makes and evaluated once per page; the other explorers wait for ``window.Plotly``.  The widget's ``values`` trait holds the controls' values
(synced both ways: move a slider and Python sees it, set ``values`` from Python and the
controls move), so a notebook saved with its widget state re-renders at them when reopened.
The book build sets ``DELTALIB_BOOK_BUILD=1`` (``book/_ext/deltalib_book.py``): there, and
wherever no IPython kernel runs, the functions return the static HTML.

Lengths in cm (the case study's unit), angles in degrees.
"""

from __future__ import annotations

import functools
import html
import json
import os
from pathlib import Path

from .. import casestudy
from .figures import PAGE_LOADER_JS

__all__ = ["kinematics", "stiffness", "error", "level2", "tolerance", "firmware", "explorer_html", "widget_esm",
           "live", "ExplorerWidget"]

_KINDS = ("kinematics", "stiffness", "error", "level2", "tolerance", "firmware")

# After the page's load event: plotly.js (deltalib.book.figures.PAGE_LOADER_JS, once per
# page, shared with the figures), then the port and the explorers, then every explorer of
# the page is mounted.  %(fallback)s is the _static folder relative to a chapter page, for
# pages without Sphinx's script tag.
_LOADER_JS = r"""
(function () {
  function start() {
    var L = window.__deltalibLoad, b = L.base(%(fallback)s);
    if (!window.__deltalibExplorersLoad) {
      window.__deltalibExplorersLoad = L.plotly(%(fallback)s)
        .then(function () { return window.deltalib ? null : L.script(b + "explorers/deltalib.js"); })
        .then(function () { return window.deltalibExplorers ? null : L.script(b + "explorers/explorers.js"); });
    }
    window.__deltalibExplorersLoad.then(function () {
      var el = document.getElementById(%(id)s);
      if (el) { window.deltalibExplorers.mount(el); }
    }, function (err) {
      var el = document.getElementById(%(id)s);
      if (el) { el.removeAttribute("hidden"); el.textContent = "The live explorer could not load (" + err.message + "); it runs in the built book."; }
    });
  }
  // after the page's load event: the page shows (and its load event fires) without waiting
  // for plotly.js and the explorers' scripts
  if (document.readyState === "complete") { start(); }
  else { window.addEventListener("load", start); }
})();
"""

_NOSCRIPT = ("<noscript><p><em>The live {kind} explorer needs JavaScript; the figures above are "
             "its static counterpart.</em></p></noscript>")


class _ExplorerHTML:
    """An IPython display object: the explorer's HTML (text/html) and a short text/plain."""

    def __init__(self, kind: str, markup: str):
        self.kind, self.markup = kind, markup

    def _repr_mimebundle_(self, include=None, exclude=None):
        return {"text/html": self.markup,
                "text/plain": f"<deltalib {self.kind} explorer: runs in the built book's pages>"}

    def __html__(self):  # noqa: D105 (for templating engines)
        return self.markup


def explorer_html(kind: str, config: dict | None = None, *, static: str = "../_static/") -> str:
    """The markup of one explorer: its root element and the loader script.

    ``kind``: one of ``kinematics, stiffness, error, level2, tolerance, firmware``; ``config``: defaults for its
    controls (JSON-ready; see ``DEFAULTS`` in ``explorers.js``); ``static``: the book's
    ``_static`` folder relative to the page, used only where Sphinx's script tag is missing.
    """
    if kind not in _KINDS:
        raise ValueError(f"explorer kind {kind!r}: choose one of {', '.join(_KINDS)}")
    cfg = json.dumps(config or {}, sort_keys=True)
    # deterministic id: the same notebook gives the same page
    import hashlib

    ident = f"deltalib-explorer-{kind}-{hashlib.sha1(cfg.encode()).hexdigest()[:8]}"
    js = PAGE_LOADER_JS + _LOADER_JS % {"id": json.dumps(ident), "fallback": json.dumps(static)}
    return (f'<div id="{ident}" class="deltalib-explorer" data-explorer="{kind}" '
            f'data-config="{html.escape(cfg, quote=True)}" hidden></div>\n'
            f"{_NOSCRIPT.format(kind=kind)}\n"
            f'<script type="text/javascript">{js}</script>')


#: The explorers' sources, shared by the built book (as classic scripts) and the widget.
STATIC = Path(__file__).resolve().parents[2] / "book" / "_static" / "explorers"

# After deltalib.js and explorers.js in the widget's ES module: anywidget's render contract.
_WIDGET_RENDER_JS = r"""
// --- the JupyterLab widget (anywidget): mounts the explorer above with the model's state --
function deltalibPlotly(model) {
  // plotly.js from the plotly package (the trait _plotly_js, sent with a kernel's first
  // explorer only), evaluated once per page; the other explorers wait for it
  if (!window.Plotly && model.get("_plotly_js")) {
    const m = {exports: {}};
    (new Function("module", "exports", model.get("_plotly_js")))(m, m.exports);
    window.Plotly = m.exports;
  }
  const t0 = Date.now();
  return new Promise((resolve, reject) => {
    (function wait() {
      if (window.Plotly) { resolve(window.Plotly); }
      else if (Date.now() - t0 > 60000) {
        reject(new Error("plotly.js did not load (it comes with the first explorer of the kernel; run that cell again)"));
      } else { setTimeout(wait, 50); }
    })();
  });
}
function deltalibSame(a, b) {
  const ka = Object.keys(a || {}).sort(), kb = Object.keys(b || {}).sort();
  return ka.length === kb.length && ka.every((k, i) => k === kb[i] && a[k] === b[k]);
}
function render({ model, el }) {
  const box = document.createElement("div");
  box.className = "deltalib-explorer";
  box.setAttribute("data-explorer", model.get("kind"));
  box.setAttribute("data-config", JSON.stringify(model.get("config") || {}));
  el.appendChild(box);
  let ex = null, gone = false;
  const onValues = () => { if (ex) { ex.set(model.get("values") || {}); } };
  const start = () => {
    if (gone) { return; }
    if (!el.isConnected) { requestAnimationFrame(start); return; }   // plotly sizes from the page
    ex = window.deltalibExplorers.mount(box, {
      values: model.get("values") || {},
      onChange(values) {
        if (deltalibSame(values, model.get("values"))) { return; }
        model.set("values", values);
        model.save_changes();
      },
    });
    model.on("change:values", onValues);
  };
  deltalibPlotly(model).then(start, (err) => { box.textContent = err.message; });
  return () => { gone = true; model.off("change:values", onValues); if (ex) { ex.destroy(); } };
}
export default { render };
"""


def _source(name: str) -> str:
    path = STATIC / name
    if not path.is_file():
        raise FileNotFoundError(f"the explorers' source {path} is missing: the live explorers need "
                                "deltalib from its source tree (pip install -e .)")
    return path.read_text(encoding="utf-8")


def widget_esm() -> str:
    """The widget's ES module: ``deltalib.js`` and ``explorers.js`` verbatim (classic scripts
    that set ``window.deltalib`` and ``window.deltalibExplorers``), then ``render``."""
    return ("// deltalib.js\n" + _source("deltalib.js") + "\n// explorers.js\n" + _source("explorers.js")
            + "\n" + _WIDGET_RENDER_JS)


def _plotly_js() -> str:
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return path.read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def _widget_class():
    import anywidget
    import traitlets

    class ExplorerWidget(anywidget.AnyWidget):
        """One live explorer in JupyterLab: ``kind`` (kinematics, stiffness, error, level2, tolerance),
        ``config`` (its defaults, as ``data-config`` of the static page) and ``values`` (the
        controls' values by name, lengths in cm and angles in degrees; synced both ways)."""

        _esm = widget_esm()
        #: plotly.min.js, sent with the first explorer made in this process only (a page
        #: evaluates it once; a saved notebook keeps one copy, 4.8 MB, not one per explorer)
        _plotly_js = traitlets.Unicode("").tag(sync=True)
        plotly_sent = False

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            # (the class itself: add_traits gives each instance a subclass of its own)
            if not ExplorerWidget.plotly_sent:
                self._plotly_js = _plotly_js()
                ExplorerWidget.plotly_sent = True
        kind = traitlets.Unicode("kinematics").tag(sync=True)
        config = traitlets.Dict().tag(sync=True)
        values = traitlets.Dict().tag(sync=True)

        @traitlets.validate("kind")
        def _check_kind(self, proposal):
            if proposal["value"] not in _KINDS:
                raise ValueError(f"explorer kind {proposal['value']!r}: choose one of {', '.join(_KINDS)}")
            return proposal["value"]

    ExplorerWidget.__module__ = __name__
    ExplorerWidget.__qualname__ = "ExplorerWidget"
    return ExplorerWidget


def __getattr__(name):
    if name == "ExplorerWidget":  # built on first use: anywidget (and ipywidgets) stay lazy
        return _widget_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def live() -> bool:
    """True in an IPython kernel outside the book build (``DELTALIB_BOOK_BUILD`` unset or 0)."""
    if os.environ.get("DELTALIB_BOOK_BUILD", "0") not in ("", "0"):
        return False
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and getattr(shell, "kernel", None) is not None


def _explorer(kind: str, cfg: dict):
    if live():
        return _widget_class()(kind=kind, config=cfg)
    return _ExplorerHTML(kind, explorer_html(kind, cfg))


def _lengths(**values) -> dict:
    out = {}
    for name, v in values.items():
        v = float(v)
        if not v == v or v in (float("inf"), float("-inf")):
            raise ValueError(f"{name}={v!r} must be finite")
        out[name] = v
    return out


def kinematics(a: float = 30.0, b: float = 70.0, R: float = 20.0, r: float = 10.0, *,
               point=(12.0, -8.0, 63.4), box=casestudy.BOX):
    """The kinematics explorer (chapter 2): geometry (cm), end-effector position ``point``
    (cm) and the case study's ``box`` (cm) whose fit about home is reported."""
    cfg = _lengths(a=a, b=b, R=R, r=r, x=point[0], y=point[1], z=point[2])
    cfg["box"] = [float(v) for v in box]
    return _explorer("kinematics", cfg)


def stiffness(a: float = 30.0, b: float = 70.0, R: float = 20.0, r: float = 10.0, *,
              z: float = 67.0, k: float = 1.0, n: int = 100):
    """The stiffness explorer (chapter 3): kappa_s, log10 kappa_s or eta_s on the plane z
    (cm) on an n x n grid (at least 100 x 100 by default), actuator stiffness k."""
    cfg = _lengths(a=a, b=b, R=R, r=r, z=z, k=k)
    cfg["n"] = int(n)
    return _explorer("stiffness", cfg)


def error(a: float = 30.0, b: float = 70.0, R: float = 20.0, r: float = 10.0, *,
          z: float = 67.0, eps_deg: float = 0.062, n: int = 100):
    """The error explorer (chapter 4): the geometric model's dx, dy, dz or overall error
    (log10) on the plane z (cm) for an actuator error eps_deg (degrees), n x n points."""
    cfg = _lengths(a=a, b=b, R=R, r=r, z=z, eps_deg=eps_deg)
    cfg["n"] = int(n)
    return _explorer("error", cfg)


def level2(geometry=None, *, box=casestudy.BOX, targets=casestudy.TARGETS, grid=(20, 20, 10),
           eps_deg=casestudy.EPS_INTERVAL_DEG):
    """The Level 2 explorer (chapter 5): f_i(eps) and eps_d for a geometry (default the
    thesis's selected G*), the box (cm), the targets (cm) on a coarse grid (default
    20 x 20 x 10; the chapter's figure uses the thesis's 80 x 80 x 40)."""
    a, b, R, r = casestudy.SELECTED if geometry is None else (geometry.a, geometry.b, geometry.R, geometry.r)
    cfg = _lengths(a=a, b=b, R=R, r=r)
    cfg.update(box=[float(v) for v in box], targets=[float(v) for v in targets],
               grid=[int(v) for v in grid], eps_deg=[float(v) for v in eps_deg],
               thesis_grid=list(casestudy.GRID))
    return _explorer("level2", cfg)


def tolerance(geometry=None, *, point=(5.0, -5.0, 75.0), tol_length: float = 0.01,
              tol_angle_deg: float = 0.01, eps_deg: float = 0.02):
    """The tolerance explorer (chapter 8): at the point ``point`` (cm), the largest |e_x|,
    |e_y|, |e_z|, |e| of a built robot over every vertex of the tolerance box (T =
    ``tol_length`` cm on the twelve lengths, A = ``tol_angle_deg`` on the base joints, eps
    = ``eps_deg`` on the actuators, degrees) beside the linear estimate, for a geometry
    (default the thesis's selected G*, rounded to the sliders' 0.01 cm)."""
    a, b, R, r = casestudy.SELECTED if geometry is None else (geometry.a, geometry.b, geometry.R, geometry.r)
    cfg = {k: round(float(v), 2) for k, v in _lengths(a=a, b=b, R=R, r=r).items()}
    cfg.update(_lengths(x=point[0], y=point[1], z=point[2], tol_length=tol_length,
                        tol_angle_deg=tol_angle_deg, eps_deg=eps_deg))
    return _explorer("tolerance", cfg)


def firmware(config: str | None = None, *, example: str = "example", z: float = 60.0, steps: float = 1.0,
             map: str = "error", n: int = 61):
    """The paste-your-configuration explorer (chapter 11): a Klipper ``rotary_delta``
    configuration (``config``, its text; default the ``example`` one: "example", Klipper's
    example rotary delta, or "geared"), read in the page as ``deltalib import`` reads it, and
    on the plane ``z`` (mm above the bed, Klipper's frame) its overall error at ``steps``
    steps of its step angle (``map="error"``) or its reachable and usable region
    (``"usable"``), on an n x n grid, with Klipper's own limits."""
    if example not in ("example", "geared"):
        raise ValueError(f"example {example!r}: choose 'example' or 'geared'")
    if map not in ("error", "usable"):
        raise ValueError(f"map {map!r}: choose 'error' or 'usable'")
    cfg = _lengths(z=z, steps=steps)
    cfg.update(example=example, map=map, n=int(n))
    if config is not None:
        cfg["config"] = str(config)
    return _explorer("firmware", cfg)
