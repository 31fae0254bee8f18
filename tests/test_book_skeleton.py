"""Every chapter has the textbook's skeleton, and its prose's numbers are set before use.

Read from the stored notebooks (no execution): the H2 headings Overview, Summary and
Exercises in that order (and Checking the thesis before Summary where the chapter checks
the thesis), learning objectives and prerequisites in the overview, 2-4 numbered exercises
with a solution each and at least one check cell, no ``{glue:text}`` left in the prose,
every ``{eval}`name``` set by an earlier code cell (inline execution evaluates a paragraph
where it stands), every figure glued for a numbered ``{glue:figure}``, and visible code
lines of at most 79 characters (what the book's code column shows at 1280 px).
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHAPTERS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
_EVAL = re.compile(r"\{eval\}`([^`]*)`")
_HIDDEN = {"remove-input", "remove-cell", "hide-input", "hide-cell"}


def _cells(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        src = cell["source"]
        yield cell["cell_type"], ("".join(src) if isinstance(src, list) else src), \
            set(cell.get("metadata", {}).get("tags", []))


def _names_set(code: str) -> set[str]:
    """Names a code cell sets: assignments, imports, defs, and prose(...) keywords."""
    try:
        tree = ast.parse(code)
    except SyntaxError:  # IPython magics: no names from this cell
        return set()
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "prose":
            names.update(k.arg for k in node.keywords if k.arg)
            if any(k.arg is None for k in node.keywords):  # prose(**texts): names built
                names.update(_fstring_patterns(tree))     # from f-strings in the cell
    return names


class _Pattern(str):
    """A name pattern from an f-string key (f"cv_{a}_txt" -> cv_\\w+_txt)."""

    def __eq__(self, other):
        return isinstance(other, str) and re.fullmatch(str.__str__(self), other) is not None

    __hash__ = str.__hash__


def _fstring_patterns(tree) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            parts = [re.escape(v.value) if isinstance(v, ast.Constant) else r"\w+"
                     for v in node.values]
            out.add(_Pattern("".join(parts)))
    return out


def _is_set(name: str, known: set) -> bool:
    return name in known or any(isinstance(k, _Pattern) and k == name for k in known)


@pytest.fixture(params=CHAPTERS, ids=lambda p: p.stem)
def chapter(request):
    return request.param, list(_cells(request.param))


def test_skeleton_headings_in_order(chapter):
    path, cells = chapter
    heads = [line[3:].strip() for kind, src, _ in cells if kind == "markdown"
             for line in src.splitlines() if line.startswith("## ")]
    for h in ("Overview", "Summary", "Exercises"):
        assert h in heads, f"{path.name}: no '## {h}' (headings: {heads})"
    assert heads.index("Overview") < heads.index("Summary") < heads.index("Exercises"), heads
    assert heads[0] == "Overview", f"{path.name}: the chapter must open with its Overview"
    if "Checking the thesis" in heads:
        assert heads.index("Checking the thesis") < heads.index("Summary"), heads


def test_overview_states_objectives_and_prerequisites(chapter):
    path, cells = chapter
    text = "\n".join(src for kind, src, _ in cells if kind == "markdown")
    overview = text.split("## Overview", 1)[1].split("\n## ", 1)[0]
    assert re.search(r"learning objectives", overview, re.I), f"{path.name}: no learning objectives"
    assert re.search(r"prerequisites", overview, re.I), f"{path.name}: no prerequisites"
    bullets = [l for l in overview.splitlines() if re.match(r"\s*[-*] |\s*\d+\. ", l)]
    assert len(bullets) >= 3, f"{path.name}: {len(bullets)} bullet lines in the overview"


def test_exercises_numbered_solved_and_checked(chapter):
    path, cells = chapter
    text = "\n".join(src for kind, src, _ in cells if kind == "markdown")
    exercises = re.findall(r"```\{exercise\}[^\n]*\n:label: ([\w-]+)", text)
    assert 2 <= len(exercises) <= 4, f"{path.name}: {len(exercises)} exercises"
    solved = set(re.findall(r"```\{solution(?:-start)?\} ([\w-]+)", text))
    assert set(exercises) <= solved, f"{path.name}: unsolved {set(exercises) - solved}"
    code = [src for kind, src, _ in cells if kind == "code"]
    assert any(re.search(r"\bcheck\(\s*[\"']\d+\.\d+[\"']", src) for src in code), \
        f"{path.name}: no check cell"


def test_prose_numbers_are_eval_roles_set_before_use(chapter):
    path, cells = chapter
    known: set[str] = set()
    for k, (kind, src, _) in enumerate(cells):
        if kind == "code":
            known |= _names_set(src)
            continue
        assert "{glue:text}" not in src and "{glue}" not in src, \
            f"{path.name} cell {k}: {{glue:text}} left in the prose"
        for name in _EVAL.findall(src):
            assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name), \
                f"{path.name} cell {k}: {{eval}} takes a name, got {name!r}"
            assert _is_set(name, known), f"{path.name} cell {k}: {{eval}}`{name}` before it is set"


def test_every_figure_is_numbered(chapter):
    path, cells = chapter
    text = "\n".join(src for kind, src, _ in cells if kind == "markdown")
    assert "*Figure.*" not in text, f"{path.name}: an unnumbered '*Figure.*' paragraph"
    glued = set()
    for kind, src, tags in cells:
        if kind == "code":
            glued |= set(re.findall(r"glue_figure\(\s*[\"'](\w+)[\"']", src))
            assert not re.search(r"(^|\n)\s*show\(", src), \
                f"{path.name}: a figure shown with show(), not numbered: {src[:120]!r}"
    placed = set(re.findall(r"```\{glue:figure\} (\w+)\n:name: ", text))
    assert glued <= placed, f"{path.name}: glued but never placed: {glued - placed}"


def test_visible_code_fits_the_column(chapter):
    """Visible code lines are at most 79 characters: what the book's code column shows
    at 1280 px, so no visible line overflows sideways."""
    path, cells = chapter
    for k, (kind, src, tags) in enumerate(cells):
        if kind == "code" and not tags & _HIDDEN:
            long = [l for l in src.splitlines() if len(l) > 79]
            assert not long, f"{path.name} cell {k}: {len(long)} visible line(s) over 79: {long[0][:100]!r}"
