"""Sphinx extension for the deltalib book.

What the configuration cannot say, in small pieces:

* Equations carry the thesis's numbers (``_thesis_equation_numbers``).
* Pages with widgets get a script before require.js that sets up require.js and MathJax
  for the vendored widget manager, added with ``app.add_js_file`` on the page's
  ``html-page-context`` (Sphinx's documented way to add a script to one page); scripts
  registered twice on a page are dropped.
* ``deltalib.book.figures.show`` outputs plotly's JSON mimetype next to an HTML snippet;
  myst-nb renders the HTML one and would warn that it skips the JSON one, which
  ``suppress_warnings: mystnb.unknown_mime_type`` (``_config.yml``) silences.  That
  silences every unknown mime type, so ``_check_outputs`` fails the build instead when a
  notebook output has *no* representation myst-nb can render (it would vanish from the page).
* Notebook execution gets the kernel-reply polling fix of ``zmq_poll.py`` (myst-nb
  executes the notebooks in this process), and ``DELTALIB_BOOK_BUILD=1`` in its
  environment (inherited by the kernels), so that ``deltalib.book.explorers`` embeds the
  explorers' static HTML rather than a JupyterLab widget.
* When the HTML build finishes, ``deltalib_pages.py`` swaps the theme's Font Awesome
  script for its webfont CSS, typesets the math with MathJax in node (npm's mathjax-full,
  ``environment/node_modules``), gives each plotly figure a ``<noscript>`` static image of
  itself (drawn in headless Chromium, /usr/bin/chromium or ``DELTALIB_CHROMIUM``) and writes the search page's text table (snippets from
  file://, math as text); the search page loads it (``_search_page_scripts``).
* Two extensions of Jupyter Book's that do not declare whether pages may be read in
  several processes are declared safe for it (``_PARALLEL_READ_SAFE`` says why), so
  that ``build_parallel.py`` can execute the notebooks side by side.
* When the HTML build finishes, ``_export_port_cases`` writes the random cases of
  ``deltalib.book.port_cases`` (deltalib's answers to >= 1,000 inputs) to
  ``_static/explorers/cases.json`` in the output, for the browser test of the port.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

# Written for Sphinx 7.4 (the equation numbers are set in the math domain's data and in
# env.toc_fignumbers) and myst-nb 1.4 (its renderable mime types, its jupyter_execute
# folder and jupyter-cache): another version may change those internals, so say so.
_WRITTEN_FOR = {"sphinx": (7, 4), "myst_nb": (1, 4)}


def _check_versions(app, config):
    import myst_nb
    import sphinx
    from sphinx.util import logging

    found = {"sphinx": tuple(sphinx.version_info[:2]),
             "myst_nb": tuple(int(v) for v in myst_nb.__version__.split(".")[:2])}
    for name, version in found.items():
        if version != _WRITTEN_FOR[name]:
            logging.getLogger(__name__).warning(
                "book/_ext/deltalib_book.py was written for %s %s, found %s: check its "
                "equation numbering and output check against this version",
                name, ".".join(map(str, _WRITTEN_FOR[name])), ".".join(map(str, version)),
                type="deltalib", subtype="version")


#: Extensions the book loads that do not say whether Sphinx may read pages in several
#: processes (``book/_ext/build_parallel.py``), with why they may: neither keeps state
#: of its own while the pages are read.
_PARALLEL_READ_SAFE = {
    "sphinx_multitoc_numbering": "replaces the toctree collector's section numbering, which "
                                 "runs in the main process once every page is read and merged",
    "sphinx_jupyterbook_latex": "adds transforms for the LaTeX builder only; the book is HTML",
}


def _declare_parallel_read(app):
    for name in _PARALLEL_READ_SAFE:
        ext = app.extensions.get(name)
        if ext is not None and ext.parallel_read_safe is None:
            ext.parallel_read_safe = True


# --- equation numbers as the thesis numbers them -------------------------------------

#: A label ``eq-N-M`` is the thesis's eq. N.M (``eq-N-M-K``: eqs. N.M-N.K, one block).
_THESIS_EQ = re.compile(r"^eq-(\d+)-(\d+)(?:-(\d+))?$")
#: Thesis chapter of each page; equations of ours (not in the thesis) are numbered
#: N.a, N.b, ... within that chapter, in reading order.
_PAGE_CHAPTER = {"01": 2, "02": 3, "03": 4, "04": 5, "05": 5, "06": 6, "07": 6, "08": 7, "09": 8}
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
    an equation is displayed and in every {eq} reference to it (Sphinx has no option
    for numbers given by label).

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


# --- every notebook output must be renderable ------------------------------------------

#: What myst-nb 1.4 renders by itself (myst_nb.core.render.NbElementRenderer.render_mime_type).
_RENDERED = frozenset({
    "text/plain", "text/html", "text/latex", "text/markdown", "application/javascript",
    "image/png", "image/jpeg", "image/gif", "image/svg+xml", "application/pdf",
    "application/vnd.jupyter.widget-view+json",
})


def _executed_notebook(app, docname):
    """The notebook ``docname`` as myst-nb executed it, or None for other pages."""
    import nbformat

    path = Path(app.outdir).parent / "jupyter_execute" / (docname + ".ipynb")
    if not str(app.env.doc2path(docname)).endswith(".ipynb") or not path.exists():
        return None
    nb = nbformat.read(path, as_version=4)
    if not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"):
        # taken from the execution cache, myst-nb writes it without outputs: read them there
        # (nb_execution_cache_path, by default .jupyter_cache beside the output folder)
        from jupyter_cache import get_cache

        cache = app.config.nb_execution_cache_path or Path(app.outdir).parent / ".jupyter_cache"
        try:
            _, nb = get_cache(str(cache)).merge_match_into_notebook(nb)
        except KeyError:
            pass
    return nb


def _check_outputs(app, doctree):
    """Warn (an error under -W) for each display output with no renderable mime type."""
    from sphinx.util import logging

    docname = app.env.docname
    nb = _executed_notebook(app, docname)
    if nb is None:
        return
    for k, cell in enumerate(nb.cells):
        for output in cell.get("outputs", []):
            data = output.get("data") or {}
            if output.get("output_type") not in ("display_data", "execute_result") or not data:
                continue
            if output.get("metadata", {}).get("scrapbook", {}).get("mime_prefix"):
                continue  # glued with display=False: shown only where the text refers to it
            if not _RENDERED.intersection(data):
                logging.getLogger(__name__).warning(
                    "cell %d has an output with no mime type the book can render (%s)",
                    k, ", ".join(sorted(data)), location=docname, type="deltalib",
                    subtype="output")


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
    files[:] = unique
    # 2. the widget prelude, right before require.js, only on pages with widgets: added to
    #    this page by app.add_js_file, then moved before require.js with its priority
    #    (Sphinx sorts the page's scripts by priority after this event, keeping ties in order)
    at = next((i for i, js in enumerate(files) if _js_name(js).endswith("vendor/require.js")), None)
    if at is None:
        return
    app.add_js_file(None, body=_WIDGETS_PRELUDE, priority=getattr(files[at], "priority", 500))
    prelude = next(i for i, js in enumerate(files)
                   if (getattr(js, "attributes", {}) or {}).get("body") == _WIDGETS_PRELUDE)
    files.insert(at, files.pop(prelude))


# --- the port's cases, exported with the book --------------------------------------------

def _export_port_cases(app, exception):
    """Write ``<outdir>/_static/explorers/cases.json``: deltalib's answers to the random
    cases of :func:`deltalib.book.port_cases.generate` (default size and seed)."""
    if exception is not None or app.builder.format != "html":
        return
    from deltalib.book import port_cases

    out = Path(app.outdir) / "_static" / "explorers" / "cases.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(port_cases.generate()), encoding="utf-8")


# --- lighter pages, search offline (deltalib_pages.py) -------------------------------------

def _search_page_scripts(app, pagename, templatename, context, doctree):
    """The search page answers its snippet requests from _static/search-text.js."""
    if pagename == "search":
        app.add_js_file("search-text.js", priority=900)
        app.add_js_file("deltalib-search.js", priority=901)


def _finish_pages(app, exception):
    if exception is not None or app.builder.format != "html":
        return
    import deltalib_pages  # beside this file

    from sphinx.util import logging

    log = logging.getLogger(__name__)
    out = Path(app.outdir)
    deltalib_pages.swap_fontawesome(out)
    node_modules = Path(app.srcdir) / "environment" / "node_modules"
    n = deltalib_pages.typeset_math(out, node=os.environ.get("DELTALIB_NODE", "node"),
                                    node_path=str(node_modules))
    log.info("deltalib: %d formula(s) typeset with MathJax in node", n)
    chromium = os.environ.get("DELTALIB_CHROMIUM", "/usr/bin/chromium")
    if os.access(chromium, os.X_OK):
        n = deltalib_pages.static_figures(out, sorted(app.env.found_docs), chromium)
        log.info("deltalib: %d static figure image(s) for pages read without JavaScript", n)
    else:
        log.warning("no Chromium at %s (DELTALIB_CHROMIUM): the figures get no static image for "
                    "pages read without JavaScript (make chromium)", chromium,
                    type="deltalib", subtype="static")
    deltalib_pages.write_search_text(out, sorted(app.env.found_docs))


def setup(app):
    os.environ["DELTALIB_BOOK_BUILD"] = "1"  # read by deltalib.book.explorers in the kernels
    app.add_css_file("deltalib.css")  # book/_static: the code cells' font size
    app.connect("build-finished", _export_port_cases)
    app.connect("build-finished", _finish_pages)
    app.connect("html-page-context", _search_page_scripts)
    app.connect("config-inited", _check_versions)
    app.connect("builder-inited", _declare_parallel_read)
    app.connect("html-page-context", _fix_page_scripts, priority=900)
    # after the toctree collector (priority 500) has numbered figures and equations
    app.connect("env-get-updated", _thesis_equation_numbers, priority=900)
    app.connect("doctree-resolved", _number_equation_nodes)
    app.connect("doctree-read", _check_outputs)
    import zmq_poll  # beside this file; see its docstring

    zmq_poll.apply()
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
