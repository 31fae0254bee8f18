"""Browser test of the book's live explorers and of the JavaScript port behind them.

Needs the built book (``_build/html``) and Debian's Chromium, like ``test_book.py``; run
``pytest tests/browser`` after the book build.  Each chapter page with an explorer is
opened over http (a local server) and from ``file://``, offline (any request to another
host fails the test), and:

* the port ``window.deltalib`` answers every case that the book build exported to
  ``_static/explorers/cases.json`` (:func:`deltalib.book.port_cases.generate`: >= 1,000
  random cases with deltalib's answers and refusals; the test fails if the file is
  missing) as deltalib does, to the
  tolerances of :func:`deltalib.book.port_cases.agree` (1e-9 relative for ik, fk and
  stiffness, the workspace booleans equal outside a documented near-boundary band, 1e-6
  for error, level2, the built robot's forward kinematics and the tolerance estimates),
  and refuses what deltalib refuses;
* every control of every explorer is driven, by value changes and by the keyboard, and
  each change must change the figure; rapid input is coalesced into one redraw with the
  latest value; no update creates a WebGL context; a zoom survives an update; geometries
  that cannot assemble and points outside W are reported in the message line with nothing
  drawn for them; no console or page error;
* the latency from a control's ``input`` event to plotly's ``plotly_afterplot`` is
  measured and printed beside its target (median at most 50 ms for the kinematics
  explorer, 150 ms for the maps of 100 x 100 points, Level 2 on a 20 x 20 x 10 grid and
  the tolerance explorer's 262,144 built robots;
  ``benchmarks/explorers.py`` prints the same figures); the test fails only at
  ``BREAKAGE`` times the target, a redraw that rebuilds the figure instead of updating it.
* with JavaScript disabled the explorers stay hidden behind a note and the page keeps its
  figures' markup.
"""

from __future__ import annotations

import concurrent.futures
import functools
import http.server
import os
import statistics
import threading
from pathlib import Path
from urllib.parse import urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[2]
HTML = ROOT / "_build" / "html"
CHROMIUM = os.environ.get("DELTALIB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--allow-file-access-from-files"]
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1", "[::1]"}
TIMEOUT_MS = 60_000

#: A median latency this many times its target fails the test (see the check below).
BREAKAGE = 6.0
#: Chapter page -> its explorer and the latency target (median, ms) of item 5.
EXPLORERS = {
    "notebooks/01_kinematics": ("kinematics", 50.0),
    "notebooks/02_stiffness": ("stiffness", 150.0),
    "notebooks/03_error_models": ("error", 150.0),
    "notebooks/05_level2": ("level2", 150.0),
    "notebooks/08_tolerances": ("tolerance", 150.0),
}
LATENCIES: dict[str, list[float]] = {}

# Counts the canvases inside an explorer that get a WebGL context (installed before any
# page script). The chapters' own figures draw when they come near the screen, so a 3-D
# figure next to an explorer may make its WebGL context while the explorer is driven:
# only the explorers' canvases count.
_COUNT_WEBGL = """(() => {
  const orig = HTMLCanvasElement.prototype.getContext;
  window.__webglCanvases = 0;
  HTMLCanvasElement.prototype.getContext = function (type, ...rest) {
    const ctx = orig.call(this, type, ...rest);
    if (ctx && /webgl/.test(String(type)) && !this.__deltalibCounted
        && this.closest && this.closest(".deltalib-explorer")) {
      this.__deltalibCounted = true; window.__webglCanvases++;
    }
    return ctx;
  };
})();"""

# What the explorer's figure shows: its data and title (plotly keeps them on the graph div).
_STATE = """(gd) => JSON.stringify([gd.data, (gd.layout.title || {}).text || gd.layout.title,
                                     gd.layout.shapes || [], gd.layout.annotations || []])"""

# Change one control and time input -> plotly_afterplot.
_DRIVE = """async ([sel, name, value, radio]) => {
  const root = document.querySelector(sel);
  const gd = root.querySelector('.deltalib-explorer-graph');
  const state = """ + _STATE + """;
  const input = radio ? root.querySelector(`input[name="${name}"][value="${value}"]`)
                      : root.querySelector(`input[name="${name}"]`);
  const before = state(gd);
  const ms = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('no plotly_afterplot within 10 s')), 10000);
    let t0;
    gd.once('plotly_afterplot', () => { clearTimeout(timer); resolve(performance.now() - t0); });
    t0 = performance.now();
    if (radio) { input.checked = true; } else { input.value = String(value); }
    input.dispatchEvent(new Event('input', {bubbles: true}));
  });
  return {ms, changed: state(gd) !== before, message: root.querySelector('.deltalib-message').textContent,
          shown: root.querySelector(`output[for="${input.id}"]`) ? root.querySelector(`output[for="${input.id}"]`).textContent : null};
}"""


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server():
    if not (HTML / "index.html").is_file():
        pytest.fail(f"{HTML} has no index.html: build the book first (make book)")
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(HTML)))
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


# Playwright's sync API allows one instance per thread, and test_book.py keeps its own for
# the whole session: this module drives its browser from a thread of its own.
_THREAD: dict = {}


def _thread_browser():
    if "browser" not in _THREAD:
        from playwright.sync_api import sync_playwright

        _THREAD["pw"] = sync_playwright().start()
        _THREAD["browser"] = _THREAD["pw"].chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
    return _THREAD["browser"]


def _thread_close():
    if "browser" in _THREAD:
        _THREAD.pop("browser").close()
        _THREAD.pop("pw").stop()


@pytest.fixture(scope="module")
def browser():
    """Stands for the browser; tests marked with :func:`_in_browser_thread` get the real one."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (make chromium)")
    _THREAD["worker"] = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="deltalib-explorers")
    yield "browser"
    _THREAD["worker"].submit(_thread_close).result()
    _THREAD.pop("worker").shutdown(wait=True)


def _in_browser_thread(test):
    """Run a test in the browser's thread, with the browser as its ``browser`` argument."""
    @functools.wraps(test)
    def run(*args, **kwargs):
        def body():
            kwargs["browser"] = _thread_browser()
            return test(*args, **kwargs)
        return _THREAD["worker"].submit(body).result()
    return run


@pytest.fixture(scope="module")
def cases():
    """The cases the book build exported (book/_ext/deltalib_book.py), as the page gets them."""
    import json

    path = HTML / "_static" / "explorers" / "cases.json"
    assert path.is_file(), f"{path} is missing: the book build exports the port's cases there"
    return json.loads(path.read_text(encoding="utf-8"))


def _url(server: str, scheme: str, docname: str) -> str:
    if scheme == "http":
        return server + f"{docname}.html"
    return (HTML / f"{docname}.html").as_uri()


class _Page:
    """A page opened offline, collecting console errors, page errors and foreign requests."""

    def __init__(self, browser, url: str, *, javascript: bool = True):
        self.problems: list[str] = []
        self.ctx = browser.new_context(viewport={"width": 1280, "height": 900}, java_script_enabled=javascript)
        self.ctx.set_default_timeout(TIMEOUT_MS)
        self.ctx.add_init_script(_COUNT_WEBGL)
        self.page = self.ctx.new_page()

        def route(r):
            parts = urlsplit(r.request.url)
            if parts.scheme in ("file", "data", "blob", "about") or parts.hostname in LOCAL_HOSTS:
                r.continue_()
            else:
                self.problems.append(f"request to another host: {r.request.url}")
                r.abort()

        self.page.route("**/*", route)
        self.page.on("console", lambda m: m.type == "error" and self.problems.append(f"console error: {m.text}"))
        self.page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        self.page.on("requestfailed", lambda r: self.problems.append(f"request failed: {r.url} ({r.failure})"))
        self.page.goto(url, wait_until="load")

    def close(self):
        self.ctx.close()


def _mounted(page, kind: str) -> str:
    sel = f'.deltalib-explorer[data-explorer="{kind}"]'
    page.wait_for_function(
        """(sel) => { const r = document.querySelector(sel);
             return r && !r.hidden && r.querySelector('.deltalib-explorer-graph.js-plotly-plot .main-svg'); }""",
        arg=sel, timeout=TIMEOUT_MS)
    return sel


@pytest.mark.parametrize("scheme", ["http", "file"])
@_in_browser_thread
def test_port_agrees_with_deltalib(scheme, server, browser, cases):
    from deltalib.book import port_cases

    p = _Page(browser, _url(server, scheme, "notebooks/01_kinematics"))
    try:
        p.page.wait_for_function("() => window.deltalib && window.deltalib.level2", timeout=TIMEOUT_MS)
        got = p.page.evaluate(
            """(cases) => cases.map(c => { try { return {value: window.deltalib[c.fn](...c.args)}; }
                                          catch (e) { return {error: String(e.message)}; } })""",
            cases)
    finally:
        p.close()
    assert not p.problems, p.problems
    assert len(got) == len(cases) >= 1000
    bad = [f"{c['fn']} {c['args']}: {m}" for c, g in zip(cases, got) if (m := port_cases.agree(c, g))]
    per_fn = {fn: sum(c["fn"] == fn for c in cases) for fn in ("builtFk", "tolerance")}
    assert min(per_fn.values()) >= 100, per_fn
    refused = sum("error" in c for c in cases)
    near = sum(1 for c, g in zip(cases, got) if c["fn"] == "workspace" and "value" in g
               and g["value"]["box_inside"] != c["expect"]["box_inside"])
    print(f"\n[{scheme}] {len(cases)} cases through window.deltalib: {len(cases) - len(bad)} agree "
          f"({refused} refusals; {near} workspace answers differ inside the near-boundary band; "
          f"{per_fn['builtFk']} builtFk and {per_fn['tolerance']} tolerance cases)")
    assert not bad, f"{len(bad)} case(s) disagree:\n  " + "\n  ".join(bad[:20])


def _controls(page, sel: str) -> list[dict]:
    return page.evaluate(
        """(sel) => Array.from(document.querySelector(sel).querySelectorAll('input')).map(i => ({
             name: i.name, type: i.type, id: i.id, value: i.value, min: i.min, max: i.max, step: i.step,
             checked: i.checked,
             label: (document.querySelector(`label[for="${i.id}"]`) || {}).textContent || null,
             shown: (document.querySelector(`output[for="${i.id}"]`) || {}).textContent || null }))""",
        sel)


def _other_value(c: dict) -> float:
    v, lo, hi, step = (float(c[k]) for k in ("value", "min", "max", "step"))
    up = v + 3 * step
    return round(up if up <= hi else v - 3 * step, 10)


@pytest.mark.parametrize("scheme", ["http", "file"])
@pytest.mark.parametrize("docname", list(EXPLORERS))
@_in_browser_thread
def test_explorer(docname, scheme, server, browser):
    kind, target_ms = EXPLORERS[docname]
    p = _Page(browser, _url(server, scheme, docname))
    page = p.page
    try:
        sel = _mounted(page, kind)
        page.wait_for_timeout(300)
        model = page.locator(sel + " .deltalib-model").inner_text()
        assert "grid" in model and "model" in model.lower(), model
        controls = _controls(page, sel)
        names = {c["name"] for c in controls}
        expected = {"kinematics": {"a", "b", "R", "r", "x", "y", "z"},
                    "stiffness": {"a", "b", "R", "r", "z", "k", "map"},
                    "error": {"a", "b", "R", "r", "z", "eps_deg", "map"},
                    "level2": {"a", "b", "R", "r", "LX", "LY", "LZ", "dx", "dy", "dz"},
                    "tolerance": {"a", "b", "R", "r", "x", "y", "z", "tol_length", "tol_angle_deg", "eps_deg"}}[kind]
        assert names == expected, names
        for c in controls:
            assert c["label"], f"input {c['name']} has no label"
            if c["type"] == "range":
                assert c["shown"] and any(ch.isdigit() for ch in c["shown"]), f"{c['name']}: value not shown"
        webgl_before = page.evaluate("() => window.__webglCanvases")

        times = []
        for c in controls:
            if c["type"] == "radio":
                if c["checked"]:
                    continue
                r = page.evaluate(_DRIVE, [sel, c["name"], c["value"], True])
                assert r["changed"], f"{kind}: choosing {c['name']}={c['value']} changed nothing drawn"
                times.append(r["ms"])
                continue
            v0 = float(c["value"])
            for v in (_other_value(c), v0):
                r = page.evaluate(_DRIVE, [sel, c["name"], v, False])
                assert r["changed"], f"{kind}: {c['name']} -> {v} changed nothing drawn"
                assert r["shown"].split()[0] == f"{v:.{len(c['step'].split('.')[1]) if '.' in c['step'] else 0}f}", r
                times.append(r["ms"])
                page.wait_for_timeout(30)
        # the keyboard: focus each range input, arrow right then left, each redraws
        for c in controls:
            if c["type"] != "range":
                continue
            for key in ("ArrowRight", "ArrowLeft"):
                before = page.evaluate("(sel) => (" + _STATE + ")(document.querySelector(sel + ' .deltalib-explorer-graph'))", sel)
                page.focus(f"#{c['id']}")
                page.keyboard.press(key)
                page.wait_for_function(
                    "([sel, before]) => (" + _STATE + ")(document.querySelector(sel + ' .deltalib-explorer-graph')) !== before",
                    arg=[sel, before], timeout=10_000)
        radios = [c for c in controls if c["type"] == "radio"]
        if radios:  # arrow keys move between the options of a radio group
            first = radios[0]
            page.focus(f"#{first['id']}")
            checked_before = page.evaluate(f"() => document.querySelector('{sel} input[name=\"{first['name']}\"]:checked').value")
            page.keyboard.press("ArrowRight")
            page.wait_for_function(
                f"(v) => document.querySelector('{sel} input[name=\"{first['name']}\"]:checked').value !== v",
                arg=checked_before, timeout=10_000)

        # rapid input: twenty events in one task give one redraw, with the last value
        burst = page.evaluate(
            """async ([sel, name, lo, hi]) => {
                 const root = document.querySelector(sel), gd = root.querySelector('.deltalib-explorer-graph');
                 const input = root.querySelector(`input[name="${name}"]`);
                 let n = 0; const count = () => { n++; }; gd.on('plotly_afterplot', count);
                 for (let i = 0; i < 20; i++) { input.value = String(lo + (hi - lo) * i / 19); input.dispatchEvent(new Event('input', {bubbles: true})); }
                 await new Promise(r => setTimeout(r, 800));
                 gd.removeListener('plotly_afterplot', count);
                 return {n, title: (gd.layout.title || {}).text, value: input.value}; }""",
            [sel, "a", 30.0, 35.0] if kind != "level2" else [sel, "a", 39.0, 39.9863])
        assert burst["n"] == 1, f"{kind}: 20 rapid inputs gave {burst['n']} redraws"
        last = float(burst["value"])
        assert f"{last:g}" in burst["title"], (burst, last)

        # geometries that cannot assemble and points outside W: said, not drawn
        limits = {c["name"]: c for c in controls if c["type"] == "range"}
        for name, end in (("b", "min"), ("R", "max"), ("r", "min"), ("a", "max")):
            bad = page.evaluate(_DRIVE, [sel, name, float(limits[name][end]), False])
        assert "cannot assemble" in bad["message"], bad["message"]
        drawn = page.evaluate("(sel) => document.querySelector(sel + ' .deltalib-explorer-graph').data.map(t => (t.x || []).length)", sel)
        assert not any(drawn), f"{kind}: a geometry that cannot assemble was drawn: {drawn}"
        for name in ("a", "b", "R", "r"):  # back to the defaults
            page.evaluate(_DRIVE, [sel, name, float(limits[name]["value"]), False])
        if kind == "tolerance":
            out = page.evaluate(_DRIVE, [sel, "z", 140.0, False])
            assert "outside the workspace" in out["message"], out["message"]
            drawn = page.evaluate("(sel) => document.querySelector(sel + ' .deltalib-explorer-graph').data.map(t => (t.x || []).length)", sel)
            assert not any(drawn), f"a point outside W was drawn: {drawn}"
            back = page.evaluate(_DRIVE, [sel, "z", float(limits["z"]["value"]), False])
            assert "vertices of the tolerance box" in back["message"], back["message"]
            # the figure is the port's answer at the point shown (deltalib is checked on the cases)
            shown = page.evaluate("""(sel) => { const gd = document.querySelector(sel + ' .deltalib-explorer-graph');
                const v = document.querySelector(sel).__deltalibExplorer.values;
                const r = window.deltalib.tolerance({a: v.a, b: v.b, R: v.R, r: v.r}, [v.x, v.y, v.z], v.tol_length,
                                                    v.tol_angle_deg, v.eps_deg);
                return [gd.data.map(t => t.y), [r.worst_case, r.linear].map(e => [e.dx, e.dy, e.dz, e.overall])]; }""", sel)
            assert shown[0] == shown[1], shown
        if kind == "kinematics":
            out = page.evaluate(_DRIVE, [sel, "z", 140.0, False])
            assert "outside the workspace" in out["message"], out["message"]
            robot = page.evaluate("(sel) => document.querySelector(sel + ' .deltalib-explorer-graph').data.filter(t => t.type === 'scatter' && !/box/.test(t.name)).map(t => t.x.length)", sel)
            assert len(robot) == 10 and not any(robot), f"a point outside W was drawn: {robot}"
        if kind in ("stiffness", "error"):  # a zoom survives an update (uirevision)
            gd = page.locator(sel + " .nsewdrag").first
            gd.scroll_into_view_if_needed()
            box = gd.bounding_box()
            page.mouse.move(box["x"] + 0.3 * box["width"], box["y"] + 0.3 * box["height"])
            page.mouse.down()
            page.mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.6 * box["height"], steps=5)
            page.mouse.up()
            page.wait_for_timeout(300)
            rng = page.evaluate("(sel) => document.querySelector(sel + ' .deltalib-explorer-graph')._fullLayout.xaxis.range.slice()", sel)
            assert abs(rng[0] + rng[1]) > 1e-3 * abs(rng[1] - rng[0]), f"the drag did not zoom: {rng}"
            page.evaluate(_DRIVE, [sel, "z", 70.0, False])
            after = page.evaluate("(sel) => document.querySelector(sel + ' .deltalib-explorer-graph')._fullLayout.xaxis.range.slice()", sel)
            assert after == pytest.approx(rng), f"the zoom was lost: {rng} -> {after}"
        webgl_after = page.evaluate("() => window.__webglCanvases")
        assert webgl_after == webgl_before, f"{kind}: updates created {webgl_after - webgl_before} WebGL context(s)"
    finally:
        p.close()
    assert not p.problems, f"{docname} ({scheme}):\n  " + "\n  ".join(p.problems)
    med = statistics.median(times)
    LATENCIES[f"{kind} ({scheme})"] = times
    print(f"\n{kind} explorer ({scheme}): input -> plotly_afterplot over {len(times)} changes: median {med:.1f} ms, "
          f"max {max(times):.1f} ms (target: median <= {target_ms:g} ms)")
    # The targets are checked by benchmarks/explorers.py, which prints the figures; a test
    # on a shared CI machine only catches what no load explains: a redraw that rebuilds the
    # figure (the old explorers took 1.3-1.6 s a step) instead of updating it in place.
    assert med <= BREAKAGE * target_ms, (f"{kind}: median latency {med:.1f} ms exceeds {BREAKAGE:g} x "
                                         f"the {target_ms:g} ms target")


@pytest.mark.parametrize("docname", list(EXPLORERS))
@_in_browser_thread
def test_without_javascript(docname, server, browser):
    kind, _ = EXPLORERS[docname]
    p = _Page(browser, _url(server, "http", docname), javascript=False)
    try:
        root = p.page.locator(f'.deltalib-explorer[data-explorer="{kind}"]')
        assert root.count() == 1
        assert root.get_attribute("hidden") is not None, "the explorer must stay hidden without JavaScript"
        assert "needs JavaScript" in p.page.locator("body").inner_text()
        assert p.page.locator(".deltalib-plotly").count() > 0, "the chapter's figures are gone"
    finally:
        p.close()


@pytest.mark.parametrize("which", ["log10kappa", "kappa", "eta", "dx", "dy", "dz", "overall", "inv2", "invF", "ratio"])
@_in_browser_thread
def test_maps_agree_with_deltalib(which, server, browser):
    """The explorers' maps (deltalib.internal.planeMap) against deltalib on the same grid:
    the same points blank, and the values to 1e-9 (stiffness, condition numbers) or 1e-6
    (the geometric model's errors and the first-order ratio) relative."""
    import numpy as np

    from deltalib.accuracy import first_order_error, geometric_error, inverse_condition
    from deltalib.geometry import Geometry
    from deltalib.stiffness import stiffness_indices

    G, z, n, hw = {"a": 31.0, "b": 68.5, "R": 18.25, "r": 9.5}, 70.5, 61, 62.0
    param = 2.5 if which in ("log10kappa", "kappa", "eta") else np.radians(0.07)
    p = _Page(browser, _url(server, "http", "notebooks/03_error_models"))
    try:
        p.page.wait_for_function("() => window.deltalib && window.deltalib.internal", timeout=TIMEOUT_MS)
        got = p.page.evaluate("([G, z, n, which, param, hw]) => window.deltalib.internal.planeMap(G, z, n, which, param, hw)",
                              [G, z, n, which, float(param), hw])
    finally:
        p.close()
    assert not p.problems, p.problems
    g = Geometry(**G)
    xs = np.linspace(-hw, hw, n)
    X, Y = np.meshgrid(xs, xs, indexing="xy")  # rows are y, as plotly's heatmap
    P = np.stack([X, Y, np.full_like(X, z)], axis=-1)
    if which in ("log10kappa", "kappa", "eta"):
        kappa, eta, ok = stiffness_indices(g, P, k=param, invalid="nan", backend="numpy")
        ref = {"log10kappa": np.log10(kappa), "kappa": kappa, "eta": eta}[which]
        tol = 1e-9
    elif which in ("inv2", "invF"):
        ref, ok = inverse_condition(g, P, norm="2" if which == "inv2" else "fro", invalid="nan")
        tol = 1e-9
    else:
        err, ok = geometric_error(g, P, param, invalid="nan", backend="numpy")
        if which == "ratio":
            Q = np.where(ok[..., None], P, g.home)
            ref = first_order_error(g, Q, param).overall / err.overall
        else:
            ref = np.log10(getattr(err, which))
        tol = 1e-6
    vals = np.array([[np.nan if v is None else v for v in row] for row in got["z"]], float)
    assert np.allclose(got["x"], xs, rtol=0, atol=0) and np.allclose(got["y"], xs, rtol=0, atol=0)
    have = np.isfinite(vals)
    assert (have == ok).all(), f"{int((have != ok).sum())} points blank in one map and not the other"
    assert ok.sum() > 0.3 * n * n
    if which.startswith("log10") or which in ("dx", "dy", "dz", "overall"):
        vals, ref = 10**vals, 10**ref
    rel = np.abs(vals[ok] - ref[ok]) / np.abs(ref[ok])
    print(f"\nmap {which}: {int(ok.sum())} points, largest relative difference {rel.max():.2e}")
    assert rel.max() <= tol


# --- the paste-your-configuration explorer (chapter 11) ---------------------------------
FIRMWARE_PAGE = "notebooks/11_real_machines"
_SECOND = """[printer]
kinematics: rotary_delta
shoulder_radius: 25
shoulder_height: 350
[stepper_a]
gear_ratio: 80:20
microsteps: 16
position_endstop: 210
upper_arm_length: 140
lower_arm_length: 260
[stepper_b]
gear_ratio: 80:20
microsteps: 16
lower_arm_length: 262
angle: 148
[stepper_c]
gear_ratio: 80:20
microsteps: 16
"""

# Set the explorer's text box (or a control) and wait for the redraw.
_TYPE = """async ([sel, name, value]) => {
  const root = document.querySelector(sel);
  const gd = root.querySelector('.deltalib-explorer-graph');
  const el = root.querySelector(`[name="${name}"]`);
  const state = """ + _STATE + """;
  const before = state(gd);
  const ms = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('no plotly_afterplot within 10 s')), 10000);
    let t0;
    gd.once('plotly_afterplot', () => { clearTimeout(timer); resolve(performance.now() - t0); });
    t0 = performance.now();
    el.value = value;
    el.dispatchEvent(new Event('input', {bubbles: true}));
  });
  const heat = gd.data[0];
  return {ms, changed: state(gd) !== before, message: root.querySelector('.deltalib-message').textContent,
          title: (gd.layout.title || {}).text, text: root.querySelector('textarea').value,
          x: heat.x, y: heat.y, z: heat.z, edge: gd.data[1].x.length};
}"""


def _klipper_numbers(text):
    from deltalib.firmware import klipper

    m = klipper.parse(text)
    return m, klipper.limits(m)


@pytest.mark.parametrize("scheme", ["http", "file"])
@_in_browser_thread
def test_firmware_explorer_reads_pasted_configurations(scheme, server, browser):
    """Two configurations pasted (Klipper's example, then another with a gear ratio and a
    stepper off its angle), the other example chosen, a configuration Klipper rejects: each
    read as deltalib reads it (Klipper's limits in the message), the map redrawn; the
    accuracy map's values are deltalib's geometric model at those points."""
    import numpy as np

    from deltalib.robot import fk as robot_fk
    from deltalib.robot import ik as robot_ik

    p = _Page(browser, _url(server, scheme, FIRMWARE_PAGE))
    page = p.page
    try:
        sel = _mounted(page, "firmware")
        names = {c["name"] for c in _controls(page, sel)}
        assert names == {"example", "z", "steps", "map"}, names
        assert page.locator(sel + " textarea[name=config]").count() == 1
        assert page.locator(f'{sel} label[for="{page.locator(sel + " textarea").get_attribute("id")}"]').count() == 1
        times = []
        first = page.locator(sel + " textarea").input_value()
        for text in (first, _SECOND):
            r = page.evaluate(_TYPE, [sel, "config", text + ("\n# again\n" if text is first else "")])
            times.append(r["ms"])
            m, lim = _klipper_numbers(text)
            assert f"max_xy {lim.max_xy:.1f} mm" in r["message"], r["message"]
            assert f"one step {m.step_deg:.4g}" in r["message"] or f"one step {m.step_deg:.4}" in r["message"], r["message"]
            assert r["edge"] > 0, "Klipper's limit not drawn"
            # the map's values: deltalib's Algorithm 1 at K = 1 step, at a few grid points
            fr = m.frame
            eps = np.radians(m.step_deg)
            z = float(page.evaluate(f"() => document.querySelector('{sel}').__deltalibExplorer.values.z"))
            checked = 0
            for iy in range(0, len(r["y"]), 7):
                for ix in range(0, len(r["x"]), 7):
                    v = r["z"][iy][ix]
                    if v is None:
                        continue
                    P = fr.to_thesis([r["x"][ix], r["y"][iy], z])
                    th = robot_ik(m.robot, P, backend="numpy")
                    corners = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)
                    Pc = robot_fk(m.robot, th + eps * corners, reference=np.broadcast_to(P, (8, 3)), backend="numpy")
                    want = np.max(np.linalg.norm(Pc - P, axis=1))
                    assert 10 ** v == pytest.approx(want, rel=1e-6), (r["x"][ix], r["y"][iy], z)
                    checked += 1
            assert checked > 10
        # the other example: its text in the box, its machine read
        r = page.evaluate(_DRIVE, [sel, "example", "geared", True])
        assert r["changed"]
        text = page.locator(sel + " textarea").input_value()
        assert "geared" in text
        m, lim = _klipper_numbers(text)
        assert f"max_xy {lim.max_xy:.1f} mm" in r["message"], r["message"]
        # the sliders and the map
        for name, value in (("z", 120.0), ("steps", 4.0)):
            r = page.evaluate(_DRIVE, [sel, name, value, False])
            assert r["changed"], name
            times.append(r["ms"])
        r = page.evaluate(_DRIVE, [sel, "map", "usable", True])
        assert r["changed"] and "usable" in r["message"], r["message"]
        # a configuration Klipper rejects: said, nothing drawn
        bad = page.evaluate(_TYPE, [sel, "config", text.replace("kinematics: rotary_delta", "kinematics: delta")])
        assert "not rotary_delta" in bad["message"], bad["message"]
        assert not bad["x"] and bad["edge"] == 0
        bad = page.evaluate(_TYPE, [sel, "config", text.replace("upper_arm_length: 130", "upper_arm_length: -130")])
        assert "upper_arm_length" in bad["message"] and "positive" in bad["message"], bad["message"]
    finally:
        p.close()
    assert not p.problems, f"{FIRMWARE_PAGE} ({scheme}):\n  " + "\n  ".join(p.problems)
    LATENCIES[f"firmware ({scheme})"] = times
    med = statistics.median(times)
    print(f"\nfirmware explorer ({scheme}): input -> plotly_afterplot over {len(times)} changes: median {med:.1f} ms, "
          f"max {max(times):.1f} ms (target: median <= 150 ms)")
    assert med <= BREAKAGE * 150.0


@_in_browser_thread
def test_firmware_explorer_without_javascript(server, browser):
    p = _Page(browser, _url(server, "http", FIRMWARE_PAGE), javascript=False)
    try:
        root = p.page.locator('.deltalib-explorer[data-explorer="firmware"]')
        assert root.count() == 1 and root.get_attribute("hidden") is not None
        assert "needs JavaScript" in p.page.locator("body").inner_text()
        assert p.page.locator(".deltalib-plotly").count() > 0
    finally:
        p.close()
