"""Sphinx extension for the deltalib book.

``deltalib.plots.show`` outputs a figure as plotly's JSON mimetype (drawn by JupyterLab)
next to an HTML snippet (drawn offline in the book). myst-nb renders the HTML one and
warns that it skips the JSON one; with warnings as errors that would fail the build.
This drops exactly that message and nothing else: an output with no renderable
representation at all still fails the build (myst-nb's ``mime_priority`` warning).

It applies the kernel-reply polling fix of ``zmq_poll.py`` to notebook execution.
It numbers equations as the thesis does (see ``_thesis_equation_numbers``).
It lets ``{glue:text}`` format numpy scalars (numpy 2 reprs), and fixes the scripts of each page: drops scripts registered twice, and on pages
with widgets sets up require.js and MathJax for the vendored widget manager.
"""

from __future__ import annotations

import logging
import re

_SKIPPED = "skipping unknown output mime type: application/vnd.plotly.v1+json"


class _DropPlotlyMimeNotice(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        try:
            return _SKIPPED not in record.getMessage()
        except Exception:  # never break logging
            return True


# --- equation numbers as the thesis numbers them -------------------------------------

#: A label ``eq-N-M`` is the thesis's eq. N.M (``eq-N-M-K``: eqs. N.M-N.K, one block).
_THESIS_EQ = re.compile(r"^eq-(\d+)-(\d+)(?:-(\d+))?$")
#: Thesis chapter of each page; equations of ours (not in the thesis) are numbered
#: N.a, N.b, ... within that chapter, in reading order.
_PAGE_CHAPTER = {"01": 2, "02": 3, "03": 4, "04": 5, "05": 5, "06": 6, "07": 6, "08": 7}
_LETTERS = "abcdefghijklmnopqrstuvwxyz"


def _display_numbers(equations: dict) -> dict:
    """label -> number as printed, from the math domain's {label: (docname, serial)}."""
    shown, letters = {}, {}
    for label, (docname, serial) in sorted(equations.items(), key=lambda kv: (kv[1][0], str(kv[1][1]))):
        m = _THESIS_EQ.match(label)
        if m:
            ch, first, last = m.groups()
            shown[label] = f"{ch}.{first}" if last is None else f"{ch}.{first}\u2013{ch}.{last}"
            continue
        chapter = _PAGE_CHAPTER.get(docname.rsplit("/", 1)[-1][:2])
        if chapter is not None:
            k = letters.get(chapter, 0)
            letters[chapter] = k + 1
            shown[label] = f"{chapter}.{_LETTERS[k]}"
    return shown


def _thesis_equation_numbers(app, env):
    """Give equations the thesis's numbers instead of Sphinx's running ones, both where
    an equation is displayed and in every {eq} reference to it.

    Runs on ``env-get-updated`` after Sphinx has assigned figure numbers (with
    ``math_numfig`` the equation numbers are among them); returns no documents to
    re-read."""
    domain = env.get_domain("math")
    shown = _display_numbers(domain.equations)
    for label, number in shown.items():
        docname, _ = domain.equations[label]
        domain.equations[label] = (docname, number)  # used when math_numfig is off
        numbers = env.toc_fignumbers.get(docname, {}).get("displaymath", {})
        node_id = f"equation-{label}"
        if node_id in numbers:
            numbers[node_id] = tuple(number.split(".", 1))
    env.deltalib_equation_numbers = shown
    return []


def _number_equation_nodes(app, doctree, docname):
    from docutils import nodes

    shown = getattr(app.env, "deltalib_equation_numbers", {})
    for node in doctree.findall(nodes.math_block):
        if node.get("label") in shown:
            node["number"] = shown[node["label"]]


# --- glue of numpy scalars -------------------------------------------------------------

# numpy >= 2 writes scalars as ``np.float64(0.5)``; myst-nb's {glue:text}`key:.2f`
# parses the text/plain repr and fails on it. Unwrap numpy scalar reprs first.
_NP_SCALAR = re.compile(r"^\s*np\.(?:float|int|uint|complex|longdouble|clongdouble|bool|str)\w*\((.*)\)\s*$", re.S)


def _unwrap_numpy_scalar(text: str) -> str:
    m = _NP_SCALAR.match(text)
    if m:
        return m.group(1)
    return {"np.True_": "True", "np.False_": "False"}.get(text.strip(), text)


def _patch_glue_formatting() -> None:
    from myst_nb.core import variables
    from myst_nb.ext.glue import crossref, roles

    original = variables.format_plain_text
    if getattr(original, "_deltalib", False):
        return

    def format_plain_text(text: str, fmt_spec: str) -> str:
        return original(_unwrap_numpy_scalar(text), fmt_spec)

    format_plain_text._deltalib = True
    for module in (variables, roles, crossref):
        if hasattr(module, "format_plain_text"):
            module.format_plain_text = format_plain_text


# --- per-page script fixes ------------------------------------------------------------

# Run before require.js on pages with widgets:
#  * require.js baseUrl = the vendored npm folder, found from Sphinx's own script tag
#    at any page depth; the widget manager resolves its fonts against it.
#  * ipywidgets typesets labels with the MathJax 2 call MathJax.Hub.Queue; the book
#    ships MathJax 3, so give it a Hub.Queue that calls MathJax 3's typesetPromise.
_WIDGETS_PRELUDE = r"""
var require = {baseUrl: (function () {
  var s = document.querySelector('script[src*="documentation_options.js"]');
  return s ? s.src.replace(/documentation_options\.js(\?.*)?$/, "vendor/npm/") : "vendor/npm/";
})()};
(function () {
  function typeset(el) {
    var M = window.MathJax;
    if (!M || !el) { return; }
    if (M.typesetPromise) { M.typesetPromise([el]).catch(function () {}); }
    else if (M.startup && M.startup.promise) { M.startup.promise.then(function () { typeset(el); }); }
  }
  var hub = {Queue: function () {
    Array.prototype.forEach.call(arguments, function (a) {
      if (Array.isArray(a) && a[0] === "Typeset") { typeset(a[2]); }
    });
  }};
  function shim() {
    if (typeof window.MathJax === "undefined") { window.MathJax = {}; }
    if (!window.MathJax.Hub) { window.MathJax.Hub = hub; }
  }
  shim();
  document.addEventListener("DOMContentLoaded", shim, true);
  window.addEventListener("load", shim, true);
  var iv = setInterval(shim, 50);
  window.addEventListener("load", function () { setTimeout(function () { clearInterval(iv); }, 5000); });
})();
"""


def _js_name(js) -> str:
    name = getattr(js, "filename", js)
    return str(name) if name else ""


def _js_key(js) -> tuple:
    attrs = getattr(js, "attributes", {}) or {}
    return (_js_name(js), tuple(sorted((k, str(v)) for k, v in attrs.items())))


def _fix_page_scripts(app, pagename, templatename, context, doctree):
    files = context.get("script_files")
    if not files:
        return
    # 1. identical scripts registered twice (sphinx-thebe / togglebutton bodies under
    #    Sphinx 7.4: a second `const THEBE_JS_URL` is a page error)
    seen, unique = set(), []
    for js in files:
        key = _js_key(js)
        if key not in seen:
            seen.add(key)
            unique.append(js)
    # 2. the widget prelude, right before require.js, only on pages with widgets
    for i, js in enumerate(unique):
        if _js_name(js).endswith("vendor/require.js"):
            from sphinx.builders.html._assets import _JavaScript

            unique.insert(i, _JavaScript(None, body=_WIDGETS_PRELUDE, priority=getattr(js, "priority", 500)))
            break
    files[:] = unique


def setup(app):
    drop = _DropPlotlyMimeNotice()
    # Sphinx's own handlers (warning stream, warnings-as-errors) live on the "sphinx"
    # logger; put the filter first so the message is dropped before it is counted.
    for handler in logging.getLogger("sphinx").handlers:
        handler.filters.insert(0, drop)
    app.connect("html-page-context", _fix_page_scripts, priority=900)
    # after the toctree collector (priority 500) has numbered figures and equations
    app.connect("env-get-updated", _thesis_equation_numbers, priority=900)
    app.connect("doctree-resolved", _number_equation_nodes)
    _patch_glue_formatting()
    import zmq_poll  # beside this file; see its docstring

    zmq_poll.apply()
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
