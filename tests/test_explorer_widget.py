"""The JupyterLab side of the live explorers (deltalib.book.explorers.ExplorerWidget).

The widget must carry the book's own explorer code (book/_static/explorers/deltalib.js and
explorers.js, verbatim: one implementation for the built book and JupyterLab), plotly.js
from the plotly package (no CDN), and state that survives a save and reload (its traits
round-trip through the widget protocol's state).  Outside a kernel, and in the book build,
the same calls give the static HTML.
"""

from __future__ import annotations

import html as html_lib
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

anywidget = pytest.importorskip("anywidget")

from deltalib import casestudy  # noqa: E402
from deltalib.book import explorers  # noqa: E402

STATIC = Path(__file__).resolve().parents[1] / "book" / "_static" / "explorers"


def test_the_widget_carries_the_books_explorer_code_verbatim():
    W = explorers.ExplorerWidget
    assert issubclass(W, anywidget.AnyWidget)
    w = W(kind="stiffness")
    esm = w._esm
    for name in ("deltalib.js", "explorers.js"):
        assert (STATIC / name).read_text(encoding="utf-8") in esm, f"{name} is not in the widget's module"
    # the mount code itself, and the render contract of anywidget
    assert "function mount(elm, options)" in esm and "root.deltalibExplorers = {mount: mount" in esm
    assert "window.deltalibExplorers.mount(box" in esm
    assert esm.rstrip().endswith("export default { render };")
    # nothing loaded from elsewhere: no import statement or dynamic import at all
    assert not re.search(r"^\s*import\s|\bimport\s*\(", esm, re.M)


def test_plotly_comes_from_the_plotly_package_once(monkeypatch):
    import plotly

    W = explorers.ExplorerWidget
    monkeypatch.setattr(W, "plotly_sent", False)  # as in a fresh kernel
    first, second = W(kind="error"), W(kind="level2")
    shipped = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text(encoding="utf-8")
    assert first._plotly_js == shipped and len(shipped) > 1_000_000
    assert second._plotly_js == ""  # the page has it already
    assert "_plotly_js" in first.get_state()


def test_traits_round_trip_through_the_widget_state():
    W = explorers.ExplorerWidget
    cfg = {"a": 31.5, "b": 72.0, "R": 18.0, "r": 9.5, "z": 64.0, "k": 2.0, "n": 100}
    values = {"a": 31.5, "b": 72.0, "R": 18.0, "r": 9.5, "z": 70.5, "k": 2.0, "map": "eta"}
    w = W(kind="stiffness", config=cfg, values=values)
    state = w.get_state()
    assert state["kind"] == "stiffness" and state["config"] == cfg and state["values"] == values
    # what a saved notebook holds (JSON), read back into a fresh model
    saved = json.loads(json.dumps({k: state[k] for k in ("kind", "config", "values")}))
    again = W()
    again.set_state(saved)
    assert (again.kind, again.config, again.values) == ("stiffness", cfg, values)
    # and a front end's update of the controls reaches Python
    again.set_state({"values": {**values, "z": 80.0}})
    assert again.values["z"] == 80.0


def test_an_unknown_kind_is_refused():
    with pytest.raises(Exception, match="explorer kind 'robot'"):
        explorers.ExplorerWidget(kind="robot")


def test_live_kernel_gets_the_widget_and_the_book_the_html(monkeypatch):
    # no kernel here: the static HTML
    assert not explorers.live()
    html = explorers.kinematics(a=31.0, point=(1.0, 2.0, 60.0))
    assert html.kind == "kinematics" and 'data-explorer="kinematics"' in html.markup
    static_cfg = json.loads(html_lib.unescape(html.markup.split('data-config="')[1].split('"')[0]))
    # in a kernel the same call gives the widget, with the same defaults
    monkeypatch.setattr(explorers, "live", lambda: True)
    w = explorers.kinematics(a=31.0, point=(1.0, 2.0, 60.0))
    assert isinstance(w, explorers.ExplorerWidget)
    assert w.kind == "kinematics"
    assert w.config == {"a": 31.0, "b": 70.0, "R": 20.0, "r": 10.0, "x": 1.0, "y": 2.0, "z": 60.0,
                        "box": [float(v) for v in casestudy.BOX]}
    assert static_cfg == w.config  # the book's page and the widget start the explorer alike


def test_the_book_build_variable_wins_over_a_kernel(monkeypatch):
    class Shell:
        kernel = object()

    import IPython

    monkeypatch.setattr(IPython, "get_ipython", lambda: Shell())
    monkeypatch.delenv("DELTALIB_BOOK_BUILD", raising=False)
    assert explorers.live()
    monkeypatch.setenv("DELTALIB_BOOK_BUILD", "1")
    assert not explorers.live()
    assert not isinstance(explorers.level2(), explorers.ExplorerWidget)


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_the_module_loads_and_exports_render(tmp_path):
    """The module is valid ES: node imports it (with a stand-in window) and finds render."""
    mod = tmp_path / "widget.mjs"
    mod.write_text("globalThis.window = globalThis;\n" + explorers.widget_esm(), encoding="utf-8")
    probe = ("import(process.argv[1]).then(m => { console.log(typeof m.default.render, "
             "typeof window.deltalib.ik, typeof window.deltalibExplorers.mount); });")
    out = subprocess.run(["node", "-e", probe, mod.as_uri()], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["function", "function", "function"]
