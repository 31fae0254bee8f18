"""The core package never imports what serves only the book (deltalib.book).

Every module of ``deltalib`` outside ``deltalib/book/`` is parsed and every import
statement in it (module level, inside functions, classes, conditionals) is checked:
neither ``import deltalib.book...``, ``from deltalib.book... import``, ``from deltalib
import book`` nor their relative forms (``from .book import``, ``from . import book``,
``from ..book`` from a sub-package) may appear.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "deltalib"


def _module_name(path: Path, root: Path = PACKAGE) -> list[str]:
    """Dotted parts of the module at ``path`` under the package folder ``root`` (a
    package's __init__ is the package)."""
    parts = ["deltalib", *path.relative_to(root).with_suffix("").parts]
    return parts[:-1] if parts[-1] == "__init__" else parts


def _resolve(path: Path, node: ast.ImportFrom, root: Path) -> str:
    """Absolute module of a ``from X import ...`` statement in the file ``path``."""
    if node.level == 0:
        return node.module or ""
    parts = _module_name(path, root)
    package = parts if path.name == "__init__.py" else parts[:-1]
    base = package[:len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def book_imports(path: Path, root: Path = PACKAGE) -> list[str]:
    """'line: statement' for each import of deltalib.book in the file ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(path, node, root)
            targets = [module] + [f"{module}.{alias.name}" for alias in node.names]
        if any(t == "deltalib.book" or t.startswith("deltalib.book.") for t in targets):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


CORE = sorted(p for p in PACKAGE.rglob("*.py") if "book" not in p.relative_to(PACKAGE).parts)


def test_the_core_modules_are_found():
    names = {".".join(_module_name(p)) for p in CORE}
    assert {"deltalib", "deltalib.design", "deltalib.interval", "deltalib.kinematics",
            "deltalib.casestudy", "deltalib.cli"} <= names
    assert not any(n.startswith("deltalib.book") for n in names)


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_core_module_does_not_import_the_book(path):
    assert book_imports(path) == [], f"{path.relative_to(PACKAGE.parent)} imports deltalib.book"


@pytest.mark.parametrize("source, where, expected", [
    ("import deltalib.book.figures\n", "design.py", True),
    ("from deltalib.book import figures\n", "design.py", True),
    ("from deltalib import book\n", "design.py", True),
    ("def f():\n    from .book.glue import glue\n", "design.py", True),
    ("from . import book\n", "design.py", True),
    ("class A:\n    if True:\n        from ..book import tables\n", "kernels/x.py", True),
    ("from .. import casestudy\n", "kernels/x.py", False),
    ("from . import casestudy, design\n", "design.py", False),
    ("import deltalib.bookkeeping\n", "design.py", False),
    ("from .design import book_value\n", "cli.py", False),
])
def test_the_check_sees_every_form_of_import(tmp_path, source, where, expected):
    fake = tmp_path / "deltalib"
    (fake / where).parent.mkdir(parents=True, exist_ok=True)
    (fake / where).write_text(source, encoding="utf-8")
    assert bool(book_imports(fake / where, fake)) is expected
