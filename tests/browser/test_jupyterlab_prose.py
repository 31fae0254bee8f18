"""A chapter read in JupyterLab 4 (jupyterlab-myst): its prose shows the numbers.

The chapters state their numbers with ``{eval}`name``` roles (set by
``deltalib.book.glue.prose``), which myst-nb evaluates in the book and jupyterlab-myst in
JupyterLab.  This test opens a chapter in JupyterLab with a kernel, runs all its cells,
and checks each markdown cell of prose as JupyterLab renders it: no ``{eval}``, ``{glue``
or ``{numref}`` markup is left as text, and every name a role refers to shows the value
the kernel holds for it.  (The captions of glued figures are not read: jupyterlab-myst
shows myst-nb's ``{glue:figure}`` as an unknown directive, caption as raw text.)  The chapter is the quickest to run (chapter 5, Level 2).
"""

from __future__ import annotations

import concurrent.futures
import json
import re
import shutil

from test_jupyterlab import (CHROMIUM, CHROMIUM_ARGS, ROOT, TIMEOUT_MS, lab,  # noqa: F401
                             open_notebook, wait_idle)

CHAPTER = "05_level2.ipynb"
_EVAL = re.compile(r"\{eval\}`([A-Za-z_][A-Za-z0-9_]*)`")


def _kernel_texts(path, names: list[str]) -> dict:
    """The text each name holds after the chapter ran top to bottom (nbclient, a kernel
    of its own): what the rendered prose must show."""
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(
        "import json as _json\nprint(_json.dumps({n: str(globals()[n]) for n in %r}))" % names))
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    return json.loads(nb.cells[-1].outputs[0]["text"])


def _session(url: str, wanted: list[str]) -> dict:
    """Run the chapter in JupyterLab and read its markdown cells once every text of
    ``wanted`` shows in them and no ``{eval}`` is left as text (jupyterlab-myst renders
    the roles again with the kernel's values after the cells ran; if one never shows,
    the test's assertions say which)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            open_notebook(page, url, CHAPTER)
            page.locator(".jp-Notebook").click()
            page.locator("text=Run").first.click()
            page.locator(".lm-Menu-item:has-text('Run All Cells')").first.click()
            page.wait_for_function(
                """() => [...document.querySelectorAll('.jp-Notebook .jp-CodeCell .jp-InputPrompt')]
                          .every(p => /\\[\\d+\\]/.test(p.textContent))""", timeout=TIMEOUT_MS * 3)
            wait_idle(page)
            try:
                page.wait_for_function(
                    """(wanted) => { const t = [...document.querySelectorAll('.jp-Notebook .jp-MarkdownCell')]
                                     .map(c => c.textContent).join('\\n');
                                     return !t.includes('{eval}') && wanted.every(w => t.includes(w)); }""",
                    arg=wanted, timeout=TIMEOUT_MS)
            except PlaywrightTimeout:
                pass
            texts = page.evaluate("""() => [...document.querySelectorAll('.jp-Notebook .jp-MarkdownCell')]
                                     .map(c => { const r = c.querySelector('.jp-RenderedMarkdown, .jp-RenderedHTMLCommon, .myst');
                                                 return r ? r.textContent : ''; })""")
            shot = ROOT / "_build" / "screenshots"
            shot.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shot / "jupyterlab_chapter5.png"), full_page=False)
            return {"texts": texts}
        finally:
            browser.close()


def test_chapter_prose_shows_its_numbers_in_jupyterlab(lab):
    url, notebook = lab
    # every cell in the page, rendered (JupyterLab 4 otherwise renders only those near the
    # viewport): the notebook's windowing off, read when the page loads
    tracker = notebook.parent.parent / "settings" / "@jupyterlab" / "notebook-extension"
    tracker.mkdir(parents=True, exist_ok=True)
    (tracker / "tracker.jupyterlab-settings").write_text(json.dumps({"windowingMode": "none"}),
                                                         encoding="utf-8")
    src = ROOT / "notebooks" / CHAPTER
    shutil.copy(src, notebook.parent / CHAPTER)
    nb = json.loads(src.read_text(encoding="utf-8"))
    md = [("".join(c["source"]) if isinstance(c["source"], list) else c["source"])
          for c in nb["cells"] if c["cell_type"] == "markdown"]
    names = sorted({n for text in md for n in _EVAL.findall(text)})
    assert names, f"{CHAPTER} states no number with {{eval}}"
    expected = _kernel_texts(src, names)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        out = pool.submit(_session, url, sorted(set(expected.values()))).result()
    texts = out["texts"]
    assert len(texts) == len(md), (len(texts), len(md))
    for k, (source, shown) in enumerate(zip(md, texts)):
        if "```{glue:figure}" in source:
            # jupyterlab-myst does not know myst-nb's glue directives: a figure's caption
            # shows there as an unknown directive's raw text (the figure itself is the
            # output of the cell above); the prose around it is what this test reads
            continue
        for markup in ("{eval}", "{glue", "{numref}"):
            assert markup not in shown, f"markdown cell {k} shows raw {markup}: {shown[:300]!r}"
        for name in _EVAL.findall(source):
            assert expected[name] in shown, (
                f"markdown cell {k}: {name} = {expected[name]!r} not shown: {shown[:300]!r}")
