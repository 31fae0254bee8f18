"""Browser test of the built book (run by `make test` after the book build).

Serves ``_build/html`` on localhost and opens every page listed in ``_toc.yml`` in
Debian's headless Chromium (``/usr/bin/chromium``, driven by Playwright), each page in a new
browser context (a cold cache). Each page must load with no console error, no page error,
no failed request and no request to any other host; math must typeset, and every internal
link and anchor must resolve. Besides:

* equations that fit: no display equation wider than its column at 1280 px nor on a 390 px
  phone (every ``mjx-container`` measured against the block that holds it);
* code that fits: at 1280 px no visible code or output block is wider than its column
  (read without scrolling sideways), and no output shows a traceback;
* no dead controls: no ipywidgets (they do nothing without a kernel); every plotly figure
  drawn, and every slider and every menu button of every figure moved or pressed: the
  figure must change and keep its title and its axes' titles;
* light pages: the bytes transferred (every response until the network is idle, the page
  scrolled through; the server compresses text types with gzip, as a static web host does)
  and the time to the ``load`` event, printed for every page with the bytes of the files
  themselves and against the ``MAX_LOAD_S`` target; a chapter page at most
  ``MAX_PAGE_BYTES`` transferred in at most ``MAX_REQUESTS`` requests, nothing fetched
  before its ``load`` event that the page does not need then (``NOT_BEFORE_LOAD``), and its
  load within ``MAX_LOAD_RATIO`` times that of the book's lightest page
  (``MINIMAL_PAGE``) measured in the same run, the fastest of up to ``LOAD_TRIES`` cold
  loads each (a busy machine only adds, and slows both alike: the seconds themselves are
  the machine's, the ratio is the page's); the whole ``_build/html`` at most
  ``MAX_BOOK_BYTES``; with JavaScript disabled every plotly figure shows its static
  image;
* search offline: the search page, opened from ``file://`` and over http, lists hits with
  snippets of text (no TeX source).

Full-page screenshots of each page at both widths go to ``_build/screenshots/``.

Not collected by the unit-test run (``pytest tests --ignore=tests/browser``); it needs the
built book, so run it as ``pytest tests/browser`` after ``make book``.
"""

from __future__ import annotations

import functools
import gzip
import html.parser
import io
import http.server
import json
import os
import re
import socket
import threading
import time
from pathlib import Path
from urllib.parse import unquote, urljoin, urlsplit

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
# DELTALIB_BOOK_HTML: another built book to test (default: this tree's _build/html)
HTML = Path(os.environ.get("DELTALIB_BOOK_HTML", ROOT / "_build" / "html")).resolve()
SHOTS = ROOT / "_build" / "screenshots"
CHROMIUM = os.environ.get("DELTALIB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # every other host fails to resolve, so that a page cannot reach the network; requests
    # are watched, not intercepted (interception would put this process between the page
    # and each of its files, and into the time measured)
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1, EXCLUDE localhost",
]
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1", "[::1]"}
INERT_SCHEMES = {"data", "blob", "about", "chrome-error"}
TIMEOUT_MS = 60_000
VIEWPORTS = {"desktop": {"width": 1280, "height": 900}, "phone": {"width": 390, "height": 844}}
MAX_PAGE_BYTES = 3_000_000   # a chapter page, cold cache
MAX_REQUESTS = 50            # a chapter page, cold cache, scrolled through (29-39 here)
MAX_LOAD_S = 2.0             # the target of a chapter page's load event (printed, not asserted)
MINIMAL_PAGE = "book/references"   # the lightest page: the theme, the text, no figure
MAX_LOAD_RATIO = 5.0         # a chapter page's load event over MINIMAL_PAGE's (1.4-3.4 here)
LOAD_TRIES = 3               # cold loads at most, the fastest counts (see _load_s)
#: What no page needs before its load event: plotly.js (loaded when a figure comes near
#: the screen), the explorers' code and cases, a notebook, an ipywidgets manager or
#: RequireJS, MathJax's scripts (the math is typeset at build time) and Font Awesome's
#: script (its CSS replaces it).  (The theme loads the search index on every page, for
#: its search box.)
NOT_BEFORE_LOAD = (r"/vendor/plotly[^/]*\.js", r"/explorers/", r"\.ipynb$",
                   r"cases\.json", r"widget", r"require(\.min)?\.js", r"mathjax.*\.js$", r"tex-.*\.js",
                   r"fontawesome.*\.js")
MAX_BOOK_BYTES = 20_000_000  # _build/html
#: page -> (bytes transferred, bytes of the files, load s, requests, load / minimal page's),
#: filled by test_page, printed at the end
WEIGHTS: dict[str, tuple[int, int, float, int, float]] = {}


def _raw_size(url: str) -> int:
    """The size of the file behind a local URL (what a server without compression sends)."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https"):
        return 0
    f = HTML / unquote(parts.path).lstrip("/")
    return f.stat().st_size if f.is_file() else 0


def toc_pages(toc_file: Path = ROOT / "_toc.yml") -> list[str]:
    """Docnames listed in a Jupyter Book 1.x ``_toc.yml``, in order (root first)."""
    toc = yaml.safe_load(toc_file.read_text(encoding="utf-8"))
    pages = [toc["root"]]

    def walk(node):
        if isinstance(node, dict):
            if "file" in node:
                pages.append(node["file"])
            for key in ("chapters", "sections", "parts"):
                for child in node.get(key, []) or []:
                    walk(child)
        elif isinstance(node, list):
            for child in node:
                walk(child)

    walk({k: v for k, v in toc.items() if k in ("chapters", "parts", "sections")})
    return [str(Path(p).with_suffix("")) if Path(p).suffix in (".md", ".ipynb") else p for p in pages]


PAGES = toc_pages()


class _Quiet(http.server.SimpleHTTPRequestHandler):
    # keep-alive, as a web host serves: without it every file costs a new connection
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):  # keep pytest output readable
        pass


#: Text types a static web host serves compressed (Content-Encoding: gzip)
_COMPRESSIBLE = {".html", ".js", ".css", ".json", ".svg", ".txt", ".map", ".inv"}


class _Host(_Quiet):
    """A static host as the book is served: files as they are, text types gzip-compressed
    when the browser accepts it (as GitHub Pages and common web servers do).  Fonts and
    images are sent as they are."""

    _gz: dict = {}

    @classmethod
    def _compressed(cls, path: Path) -> bytes:
        key = (str(path), path.stat().st_mtime_ns)
        if key not in cls._gz:
            cls._gz[key] = gzip.compress(path.read_bytes(), compresslevel=6, mtime=0)
        return cls._gz[key]

    @classmethod
    def compress_all(cls, root: Path) -> None:
        """Compress every text file once before serving, as a host serves precompressed
        files: the time a page takes to load is then the page's, not this server's."""
        for f in root.rglob("*"):
            if f.suffix in _COMPRESSIBLE and f.is_file():
                cls._compressed(f)

    def send_head(self):
        path = Path(self.translate_path(self.path))
        if (path.suffix not in _COMPRESSIBLE or not path.is_file()
                or "gzip" not in self.headers.get("Accept-Encoding", "")):
            return super().send_head()
        body = self._compressed(path)
        self.send_response(200)
        self.send_header("Content-Type", self.guess_type(str(path)))
        self.send_header("Content-Encoding", "gzip")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        return io.BytesIO(body)


class _IdCollector(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("id", "name") and value:
                self.ids.add(value)


@functools.lru_cache(maxsize=None)
def _ids_in(path: Path) -> frozenset[str]:
    parser = _IdCollector()
    parser.feed(path.read_text(encoding="utf-8", errors="replace"))
    return frozenset(parser.ids)


@pytest.fixture(scope="session")
def server():
    if not (HTML / "index.html").is_file():
        pytest.fail(f"{HTML} has no index.html: build the book first (make book)")
    handler = functools.partial(_Host, directory=str(HTML))
    _Host.compress_all(HTML)
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture(scope="session")
def browser():
    from playwright.sync_api import sync_playwright

    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (make chromium)")
    pw = sync_playwright().start()
    b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
    try:
        yield b
    finally:
        b.close()
        pw.stop()


def weights_report() -> list[str]:
    """The pages' weights and load times, for the run's summary (``conftest.py``)."""
    if not WEIGHTS:
        return []
    return (["page weights (cold cache, localhost; transferred with gzip / the files' bytes; "
             f"requests; load: the fastest of up to {LOAD_TRIES} cold loads, target {MAX_LOAD_S} s, "
             f"and its ratio to {MINIMAL_PAGE}'s, at most {MAX_LOAD_RATIO:g} for a chapter):"]
            + [f"  {doc:40s} {n / 1e6:6.2f} MB / {raw / 1e6:6.2f} MB {k:4d} req  load {t:5.2f} s "
               f"({ratio:4.2f} x)" for doc, (n, raw, t, k, ratio) in WEIGHTS.items()])


def _settle(page, pending: dict, problems: list[str], quiet_ms: int = 500) -> None:
    """Wait until no request of the page has been pending for ``quiet_ms``."""
    deadline = time.monotonic() + TIMEOUT_MS / 1000
    quiet_since = None
    while time.monotonic() < deadline:
        if pending:
            quiet_since = None
        elif quiet_since is None:
            quiet_since = time.monotonic()
        elif (time.monotonic() - quiet_since) * 1000 >= quiet_ms:
            return
        page.wait_for_timeout(100)
    problems.append(f"requests still pending after {TIMEOUT_MS // 1000} s: {sorted(set(pending.values()))[:10]}")


def _browser_own(url: str) -> bool:
    """The browser's own request for a site icon (the book has none), not one of the page's."""
    return urlsplit(url).path == "/favicon.ico"


def _console_error(m) -> bool:
    return m.type == "error" and not _browser_own((m.location or {}).get("url", ""))


def _is_local(url: str) -> bool:
    parts = urlsplit(url)
    return parts.scheme in INERT_SCHEMES or (parts.scheme in ("http", "https") and parts.hostname in LOCAL_HOSTS)


# What a figure draws, less its own sliders and menus (moving a slider always redraws
# the slider; the test wants the plot to change): its SVG, and for what WebGL draws (3-D
# scenes), the traces' visibility and a fingerprint of their data.
_DRAWN_JS = """(gd) => Array.from(gd.querySelectorAll('.main-svg')).map(s => {
    const c = s.cloneNode(true);
    c.querySelectorAll('.slider-container, .updatemenu-container, .modebar').forEach(e => e.remove());
    return c.innerHTML; }).join('\\n') + JSON.stringify((gd._fullData || []).map(t => [t.type, t.visible,
    ...['x', 'y', 'z', 'value'].map(k => t[k] && t[k].length ? [t[k].length, String(t[k][0]), String(t[k][t[k].length - 1])] : null)]))"""


def _svg_state(page, index: int) -> str:
    return page.evaluate(
        "(i) => { const gd = document.querySelectorAll('.js-plotly-plot')[i]; return (" + _DRAWN_JS + ")(gd); }",
        index,
    )


# The figure's titles as drawn: its own and each axis's (2-D axes and 3-D scenes), from
# plotly's full layout (3-D axis titles are drawn in WebGL, not in the SVG).
_TITLES_JS = """(i) => { const gd = document.querySelectorAll('.js-plotly-plot')[i];
  const fl = gd._fullLayout || {}; const out = {title: (fl.title && fl.title.text) || ''};
  for (const k of Object.keys(fl)) {
    if (/^[xy]axis\\d*$/.test(k) && fl[k] && fl[k].visible !== false) out[k] = (fl[k].title && fl[k].title.text) || '';
    if (/^scene\\d*$/.test(k) && fl[k]) for (const a of ['xaxis', 'yaxis', 'zaxis'])
      out[k + '.' + a] = (fl[k][a] && fl[k][a].title && fl[k][a].title.text) || '';
  }
  const shown = gd.querySelector('.gtitle'); out.drawn = shown ? shown.textContent : '';
  return out; }"""

# Every control of figure i: its sliders (visible, with >= 2 steps: the active step) and the
# buttons of its menus (visible menus; type, active button, and the buttons' count).
_CONTROLS_JS = """(i) => { const gd = document.querySelectorAll('.js-plotly-plot')[i];
  const L = gd.layout || {};
  return {
    sliders: (L.sliders || []).map((s, k) => ({k, visible: s.visible !== false,
        steps: (s.steps || []).filter(t => t.visible !== false).length, active: s.active || 0}))
      .filter(s => s.visible && s.steps > 1),
    menus: (L.updatemenus || []).map((m, k) => ({k, visible: m.visible !== false,
        type: m.type || 'dropdown', active: (m.active === undefined ? 0 : m.active),
        buttons: (m.buttons || []).filter(b => b.visible !== false).length}))
      .filter(m => m.visible && m.buttons > 0),
  }; }"""


def _wait_changed(page, i: int, before: str) -> bool:
    try:
        page.wait_for_function(
            "([i, before]) => { const gd = document.querySelectorAll('.js-plotly-plot')[i];"
            " return (" + _DRAWN_JS + ")(gd) !== before && !gd._transitioning; }",
            arg=[i, before],
            timeout=15_000,
        )
        page.wait_for_timeout(150)  # let a transition's last frame land
        return True
    except Exception:
        return False


def _check_move(page, i: int, before, titles, what: str, problems: list) -> bool:
    """After a control of figure ``i`` was moved: the drawing changed (else a problem, and
    False) and no title was lost (else a problem)."""
    if not _wait_changed(page, i, before):
        problems.append(f"{what} changed nothing drawn")
        return False
    lost = _titles_lost(titles, page.evaluate(_TITLES_JS, i))
    if lost:
        problems.append(f"{what} lost the title(s) {lost}")
    return True


def _titles_lost(before: dict, after: dict) -> list[str]:
    return [k for k, v in before.items() if v and not after.get(k)]


def _check_plotly(page, problems: list[str]) -> int:
    """Every figure drawn; every slider and menu button moves the figure and keeps its
    titles.  Returns the number of controls moved."""
    n_divs = page.locator(".deltalib-plotly, .js-plotly-plot, .plotly-graph-div").count()
    if n_divs == 0:
        return 0
    # figures draw when they come near the viewport: pass by every one
    page.evaluate("""async () => { for (const d of document.querySelectorAll('.deltalib-plotly')) {
        d.scrollIntoView(); await new Promise(r => setTimeout(r, 50)); } }""")
    try:
        page.wait_for_function(
            """() => Array.from(document.querySelectorAll('.deltalib-plotly, .plotly-graph-div'))
                 .every(d => d.classList.contains('js-plotly-plot') && d.querySelector('.main-svg'))""",
            timeout=TIMEOUT_MS,
        )
    except Exception:
        problems.append(f"{n_divs} plotly figure(s) on the page, not all drawn")
        return 0
    moved = 0
    figs = page.locator(".js-plotly-plot")
    for i in range(figs.count()):
        svg = _svg_state(page, i)
        if len(svg) < 200 or "<g" not in svg:
            problems.append(f"plotly figure {i}: .main-svg is empty")
            continue
        titles = page.evaluate(_TITLES_JS, i)
        name = f"plotly figure {i} ({titles['title'][:40]!r})"
        controls = page.evaluate(_CONTROLS_JS, i)
        rails = figs.nth(i).locator(".slider-container .slider-rail-touch-rect")
        if controls["sliders"] and rails.count() < len(controls["sliders"]):
            problems.append(f"{name}: layout has {len(controls['sliders'])} slider(s), {rails.count()} drawn")
            continue
        for n, sl in enumerate(controls["sliders"]):
            before = _svg_state(page, i)
            rail = rails.nth(n)
            rail.scroll_into_view_if_needed()
            box = rail.bounding_box()
            # to the far end of the rail from the active step
            frac = 0.02 if sl["active"] >= sl["steps"] - 1 else 0.98
            page.mouse.click(box["x"] + frac * box["width"], box["y"] + box["height"] / 2)
            moved += 1
            _check_move(page, i, before, titles, f"{name}: slider {n}", problems)
        # plotly draws one header group per visible menu, in order; a dropdown's buttons
        # appear in a group of their own when its header is clicked
        container = figs.nth(i).locator(".updatemenu-container")
        for pos, m in enumerate(controls["menus"]):
            for b in range(m["buttons"]):
                if b == m["active"]:
                    continue  # pressing the active button changes nothing
                before = _svg_state(page, i)
                group = container.locator(".updatemenu-header-group").nth(pos)
                if m["type"] == "dropdown":
                    header = group.locator(".updatemenu-header").first
                    header.scroll_into_view_if_needed()
                    header.click()
                    page.wait_for_timeout(200)
                    buttons = container.locator(".updatemenu-dropdown-button-group .updatemenu-dropdown-button")
                else:
                    buttons = group.locator(".updatemenu-button")
                if buttons.count() <= b:
                    problems.append(f"{name}: menu {m['k']} has {m['buttons']} buttons, {buttons.count()} drawn")
                    break
                buttons.nth(b).scroll_into_view_if_needed()
                buttons.nth(b).click()
                moved += 1
                if _check_move(page, i, before, titles, f"{name}: menu {m['k']} button {b}", problems):
                    m["active"] = b
    return moved


#: ipywidgets models that are no control (they show, they take no input)
_PASSIVE_WIDGETS = {"LayoutModel", "HTMLModel", "HTMLMathModel", "LabelModel", "FloatProgressModel",
                    "IntProgressModel", "HBoxModel", "VBoxModel", "BoxModel", "GridBoxModel", "OutputModel"}


def _check_no_widgets(page, problems: list[str]) -> None:
    """ipywidgets controls in the static HTML look alive and do nothing without a kernel
    (passive ones, e.g. a finished progress bar, are let through; no widget manager is
    shipped, so they are not drawn)."""
    states = page.eval_on_selector_all('script[type="application/vnd.jupyter.widget-state+json"]',
                                       "els => els.map(e => e.textContent)")
    models = set()
    for text in states:
        for model in (json.loads(text).get("state") or {}).values():
            models.add(model.get("model_name", "?"))
    live = sorted(m for m in models if m not in _PASSIVE_WIDGETS and not m.endswith("StyleModel"))
    if live:
        problems.append(f"ipywidgets controls in the static page (they need a kernel): {live}; "
                        "show the one-line note of deltalib.book.widgets instead")


def _check_math(page, problems: list[str]) -> None:
    """The math comes typeset with the page (book/_ext typesets it when the book is built):
    every .math element holds an mjx-container, no TeX source is left, no MathJax error, and
    no MathJax script is loaded."""
    report = page.evaluate("""() => {
        const els = Array.from(document.querySelectorAll('.math'));
        return {n: els.length,
                bare: els.filter(e => !e.querySelector('mjx-container')).map(e => e.textContent.slice(0, 60)),
                tex: els.filter(e => /\\\\[(\\[]/.test(e.textContent)).length,
                errors: document.querySelectorAll('mjx-merror').length,
                scripts: Array.from(document.scripts).map(s => s.src).filter(s => /mathjax/i.test(s))};
    }""")
    if report["bare"]:
        problems.append(f"{len(report['bare'])} math element(s) not typeset, e.g. {report['bare'][:3]}")
    if report["tex"]:
        problems.append(f"{report['tex']} math element(s) still show TeX source")
    if report["errors"]:
        problems.append(f"{report['errors']} MathJax error(s) in the typeset math")
    if report["scripts"]:
        problems.append(f"the page loads MathJax scripts: {report['scripts']}")


# Every display equation against its column: the width MathJax drew (mjx-math) against
# the content width of the block that holds it (the div.math, or the container's parent).
# The TeX comes from MathJax's own list of typeset math items.
_EQUATIONS_JS = """() => {
  const items = (window.MathJax && MathJax.startup && MathJax.startup.document)
      ? Array.from(MathJax.startup.document.math) : [];
  const tex = new Map(items.map(m => [m.typesetRoot, m.math]));
  const contentWidth = (el) => {
    const cs = getComputedStyle(el);
    return el.clientWidth - parseFloat(cs.paddingLeft) - parseFloat(cs.paddingRight);
  };
  return Array.from(document.querySelectorAll('mjx-container[display="true"]')).map(c => {
    const block = c.closest('div.math') || c.parentElement;
    const math = c.querySelector('mjx-math') || c;
    const eqno = block.querySelector('.eqno');
    const holder = c.closest('[id]');
    return {
      id: (block.id || (holder ? holder.id : '')).replace(/^equation-/, ''),
      number: eqno ? eqno.textContent.replace('#', '').trim() : '',
      tex: (tex.get(c) || c.getAttribute('data-tex') || c.textContent || '').replace(/\\s+/g, ' ').trim(),
      width: math.getBoundingClientRect().width,
      column: contentWidth(block),
      visible: c.getClientRects().length > 0,
    };
  });
}"""


def measure_equations(page) -> list[dict]:
    """Every display equation of the typeset page: id, number, TeX, width, column (px)."""
    page.evaluate("() => window.MathJax && MathJax.startup && MathJax.startup.promise")
    return page.evaluate(_EQUATIONS_JS)


def wide_equations(page, slack_px: float = 0.5) -> list[dict]:
    """The visible display equations wider than their column."""
    return [e for e in measure_equations(page) if e["visible"] and e["width"] > e["column"] + slack_px]


def describe_equation(e: dict) -> str:
    name = e["number"] or e["id"] or "unnumbered"
    if e["id"] and e["number"]:
        name = f"{e['number']} [{e['id']}]"
    return f"{name} \"{e['tex'][:60]}\": {e['width']:.0f} px in a {e['column']:.0f} px column"


# Every visible block of code or output text, measured: its lines must fit its column
# (no sideways scrolling to read a cell) and no output may carry a traceback.
_CODE_JS = """() => Array.from(document.querySelectorAll('div.cell_input pre, div.cell_output pre'))
  .filter(pre => pre.getClientRects().length > 0 && pre.innerText.trim() !== '')
  .map(pre => {
    const lines = pre.innerText.split('\\n');
    const longest = lines.reduce((a, l) => (l.length > a.length ? l : a), '');
    return {output: !!pre.closest('div.cell_output'), width: pre.scrollWidth, column: pre.clientWidth,
            longest: longest.slice(0, 90), traceback: pre.innerText.includes('Traceback (most recent call last)')};
  })"""


def _check_code(page, problems: list[str]) -> None:
    for c in page.evaluate(_CODE_JS):
        kind = "output" if c["output"] else "code"
        if c["traceback"]:
            problems.append(f"a cell's output shows a traceback: {c['longest']!r}")
        if c["width"] > c["column"] + 1:
            problems.append(f"{kind} wider than its column at 1280 px ({c['width']} px in {c['column']} px): "
                            f"{c['longest']!r}")


def _check_links(page, page_url: str, problems: list[str]) -> None:
    hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.getAttribute('href'))")
    for href in sorted(set(hrefs)):
        if not href or href == "#" or href.startswith(("javascript:", "mailto:")):
            continue
        url = urljoin(page_url, href)
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or parts.hostname not in LOCAL_HOSTS:
            continue  # links out of the book are allowed; they are never requested
        target = HTML / unquote(parts.path).lstrip("/")
        if parts.path.endswith("/"):
            target = target / "index.html"
        if not target.is_file():
            problems.append(f"broken link {href!r}: {target.relative_to(HTML)} is not in the build")
            continue
        frag = unquote(parts.fragment)
        if frag and target.suffix == ".html" and frag not in _ids_in(target):
            problems.append(f"broken anchor {href!r}: no id {frag!r} in {target.relative_to(HTML)}")


def test_toc_lists_existing_files():
    missing = [p for p in PAGES if not any((ROOT / (p + ext)).is_file() for ext in (".md", ".ipynb"))]
    assert not missing, f"_toc.yml lists files that do not exist: {missing}"
    assert PAGES, "_toc.yml lists no pages"


def _is_chapter(docname: str) -> bool:
    return docname.startswith("notebooks/")


#: Seconds from the navigation's start to the page's ``load`` event.
_LOAD_EVENT_JS = "() => performance.getEntriesByType('navigation')[0].loadEventStart / 1000"


#: The resources a page fetched before its ``load`` event (their fetch started before it).
_BEFORE_LOAD_JS = """() => { const t = performance.getEntriesByType('navigation')[0].loadEventStart;
  return performance.getEntriesByType('resource').filter(e => e.startTime < t).map(e => e.name); }"""


def _load_s(browser, url: str, first_s: float, enough: float = 0.0) -> float:
    """The time to a page's ``load`` event: the fastest of ``LOAD_TRIES`` cold loads (the
    first, ``first_s``, included; None: not loaded yet), stopping at the first within
    ``enough`` seconds.  Another process on the machine can only add to the time a load
    takes, never take from it, so the fastest load is the page's own time (as ``timeit``
    reports the best of its repeats)."""
    best = float("inf") if first_s is None else first_s
    for _ in range(LOAD_TRIES - (first_s is not None)):
        if best <= enough:
            break
        ctx = browser.new_context(viewport=VIEWPORTS["desktop"], device_scale_factor=1)
        try:
            page = ctx.new_page()
            page.goto(url, wait_until="load", timeout=TIMEOUT_MS)
            best = min(best, page.evaluate(_LOAD_EVENT_JS))
        finally:
            ctx.close()
    return best


@pytest.fixture
def minimal_load_s(server, browser):
    """The load event of MINIMAL_PAGE, the fastest of LOAD_TRIES cold loads, measured
    now: beside the page under test, since the machine's load changes during a run."""
    return lambda: _load_s(browser, server + f"{MINIMAL_PAGE}.html", None)


@pytest.mark.parametrize("docname", PAGES)
def test_page(docname, server, browser, minimal_load_s):
    html_file = HTML / f"{docname}.html"
    assert html_file.is_file(), f"{docname} is in _toc.yml but {html_file} was not built"

    problems: list[str] = []
    foreign: list[str] = []

    # a new context per page: a cold cache, so that the page's weight is all it loads
    ctx = browser.new_context(viewport=VIEWPORTS["desktop"], device_scale_factor=1)
    ctx.set_default_timeout(TIMEOUT_MS)
    page = ctx.new_page()
    pending: dict = {}
    finished: list = []
    page.on("request", lambda r: (pending.__setitem__(id(r), r.url),
                                  _is_local(r.url) or foreign.append(r.url)))
    page.on("requestfinished", lambda r: (pending.pop(id(r), None), finished.append(r)))
    page.on("requestfailed", lambda r: pending.pop(id(r), None))
    page.on("console", lambda m: _console_error(m) and problems.append(f"console error: {m.text} @ {m.location}"))
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: _is_local(r.url) and problems.append(f"request failed: {r.url} ({r.failure})"))
    page.on("response", lambda r: r.status >= 400 and not _browser_own(r.url) and problems.append(f"HTTP {r.status}: {r.url}"))
    shot = docname.replace("/", "__")
    try:
        url = server + f"{docname}.html"
        page.goto(url, wait_until="load")
        _settle(page, pending, problems)
        load_s = page.evaluate(_LOAD_EVENT_JS)
        early = [u for u in page.evaluate(_BEFORE_LOAD_JS)
                 if any(re.search(p, urlsplit(u).path) for p in NOT_BEFORE_LOAD)]
        # scroll through the page so that anything loaded on the way counts too
        page.evaluate("""async () => { for (let y = 0; y < document.body.scrollHeight; y += 700) {
            window.scrollTo(0, y); await new Promise(r => setTimeout(r, 30)); } window.scrollTo(0, 0); }""")
        _settle(page, pending, problems)
        sent = raw = 0
        for r in finished:
            sizes = r.sizes()
            sent += sizes["responseBodySize"] + sizes["responseHeadersSize"]
            raw += _raw_size(r.url)
        minimal_s = minimal_load_s()
        if _is_chapter(docname):  # a slow first load is measured again, the fastest counts
            load_s = _load_s(browser, url, load_s, enough=MAX_LOAD_RATIO * minimal_s)
            minimal_s = min(minimal_s, minimal_load_s())  # and the minimal page after it
        ratio = load_s / minimal_s
        WEIGHTS[docname] = (sent, raw, load_s, len(finished), ratio)
        print(f"{docname}: {sent / 1e6:.2f} MB transferred ({raw / 1e6:.2f} MB of files) in "
              f"{len(finished)} requests, load event {load_s:.2f} s (target {MAX_LOAD_S} s), "
              f"{ratio:.2f} x {MINIMAL_PAGE}'s {minimal_s:.2f} s")
        problems += [f"fetched before the load event, which the page does not need then: {u}"
                     for u in early]
        if _is_chapter(docname):
            if sent > MAX_PAGE_BYTES:
                heavy = sorted(finished, key=lambda r: -r.sizes()["responseBodySize"])[:5]
                problems.append(f"{sent / 1e6:.2f} MB transferred (at most {MAX_PAGE_BYTES / 1e6:.0f} MB); heaviest: "
                                + ", ".join(f"{r.url.rsplit('/', 1)[-1][:40]} {r.sizes()['responseBodySize'] / 1e6:.2f} MB"
                                            for r in heavy))
            if len(finished) > MAX_REQUESTS:
                problems.append(f"{len(finished)} requests (at most {MAX_REQUESTS})")
            if ratio > MAX_LOAD_RATIO:
                problems.append(f"load event after {load_s:.2f} s, the fastest of {LOAD_TRIES} cold "
                                f"loads: {ratio:.2f} times {MINIMAL_PAGE}'s {minimal_s:.2f} s "
                                f"(at most {MAX_LOAD_RATIO:g} times)")
        _check_math(page, problems)
        problems += [f"equation wider than its column at 1280 px: {describe_equation(e)}" for e in wide_equations(page)]
        _check_no_widgets(page, problems)
        _check_code(page, problems)
        _check_plotly(page, problems)
        _check_links(page, url, problems)
        _settle(page, pending, problems)
        page.evaluate("() => { if (document.activeElement) document.activeElement.blur(); window.scrollTo(0, 0); }")
        page.wait_for_timeout(300)
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / f"{shot}.png"), full_page=True)
        # the phone: the same page, reflowed
        page.set_viewport_size(VIEWPORTS["phone"])
        page.wait_for_timeout(500)
        problems += [f"equation wider than its column at 390 px: {describe_equation(e)}" for e in wide_equations(page)]
        page.evaluate("() => window.scrollTo(0, 0)")
        page.screenshot(path=str(SHOTS / f"{shot}.phone.png"), full_page=True)
    finally:
        page.close()
        ctx.close()
    problems += [f"request to another host: {u}" for u in foreign]
    assert not problems, f"{docname}:\n  " + "\n  ".join(problems)


def test_other_hosts_are_seen_and_unreachable(server, browser):
    """What test_page relies on to keep a page off the network: a request to another host is
    seen (and reported there) and fails at once, while the local server is reached.  The other
    host is this machine by its own name, which would reach the book's server if it resolved."""
    other = server.replace("127.0.0.1", socket.gethostname()) + "_static/file.png"
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        seen: list[str] = []
        failed: list[str] = []
        page.on("request", lambda r: seen.append(r.url))
        page.on("requestfailed", lambda r: failed.append(r.url))
        page.goto(server + f"{PAGES[-1]}.html", wait_until="load")
        t0 = time.monotonic()
        page.evaluate("""(url) => new Promise(done => { const i = new Image();
            i.onload = i.onerror = done; i.src = url; })""", other)
        assert other in seen
        assert other in failed, f"{other} was reached"
        assert time.monotonic() - t0 < 5, "a request to another host took more than 5 s to fail"
        assert not [u for u in failed if _is_local(u)], failed
    finally:
        ctx.close()


def test_book_size():
    """The whole built book (pages, assets, static images) within MAX_BOOK_BYTES."""
    files = [f for f in HTML.rglob("*") if f.is_file()]
    total = sum(f.stat().st_size for f in files)
    heavy = sorted(files, key=lambda f: -f.stat().st_size)[:8]
    listing = ", ".join(f"{f.relative_to(HTML)} {f.stat().st_size / 1e6:.2f} MB" for f in heavy)
    print(f"_build/html: {total / 1e6:.2f} MB in {len(files)} files; heaviest: {listing}")
    assert total <= MAX_BOOK_BYTES, f"_build/html is {total / 1e6:.2f} MB (at most {MAX_BOOK_BYTES / 1e6:.0f} MB): {listing}"


# a word every chapter uses, and one that is in the math's neighbourhood
SEARCH_WORDS = ("stiffness", "jacobian")


@pytest.mark.parametrize("scheme", ["file", "http"])
def test_search(scheme, server, browser):
    """The search page lists hits with snippets of text, from file:// too, without TeX."""
    base = HTML.as_uri() + "/" if scheme == "file" else server
    ctx = browser.new_context(viewport=VIEWPORTS["desktop"])
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("console", lambda m: _console_error(m) and errors.append(f"console error: {m.text} @ {m.location}"))
    page.on("response", lambda r: r.status >= 400 and not _browser_own(r.url) and errors.append(f"HTTP {r.status}: {r.url}"))
    try:
        for word in SEARCH_WORDS:
            page.goto(base + f"search.html?q={word}", wait_until="load")
            page.wait_for_function(
                "() => document.querySelectorAll('#search-results li').length > 0"
                " && Array.from(document.querySelectorAll('#search-results li'))"
                "      .every(li => li.querySelector('p.context'))", timeout=TIMEOUT_MS)
            snippets = page.eval_on_selector_all("#search-results li p.context", "els => els.map(e => e.textContent)")
            assert snippets, f"{scheme}: no snippet for {word!r}"
            assert any(word in s.lower() for s in snippets), f"{scheme}: no snippet shows {word!r}: {snippets[:3]}"
            tex = [s for s in snippets if re.search(r"\\[(\[]|\\[a-zA-Z]+\{|\\(frac|theta|mathbf|sigma|kappa)\b", s)]
            assert not tex, f"{scheme}: snippets with TeX source for {word!r}: {tex[:3]}"
    finally:
        page.close()
        ctx.close()
    assert not errors, f"search page ({scheme}):\n  " + "\n  ".join(errors)


CHAPTERS = [p for p in PAGES if _is_chapter(p)]


@pytest.mark.parametrize("docname", CHAPTERS)
def test_static_figures_without_javascript(docname, server, browser):
    """With JavaScript disabled, each plotly figure of the page shows its static image."""
    html = (HTML / f"{docname}.html").read_text(encoding="utf-8")
    n_figs = len(re.findall(r'<div id="deltalib-fig-[^"]*" class="deltalib-plotly', html))
    ctx = browser.new_context(viewport=VIEWPORTS["desktop"], java_script_enabled=False)
    page = ctx.new_page()
    try:
        page.goto(server + f"{docname}.html", wait_until="load")
        imgs = page.eval_on_selector_all(
            "img.deltalib-static-figure",
            "els => els.map(e => ({src: e.getAttribute('src'), w: e.naturalWidth, shown: e.getBoundingClientRect().width}))")
    finally:
        page.close()
        ctx.close()
    assert len(imgs) == n_figs, f"{docname}: {n_figs} figure(s), {len(imgs)} static image(s)"
    broken = [i["src"] for i in imgs if not i["w"] or not i["shown"]]
    assert not broken, f"{docname}: static images not shown: {broken}"
