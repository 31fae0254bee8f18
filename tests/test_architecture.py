"""The structure of deltalib: the import graph between its modules has no cycle, and the
kernel layer (deltalib/kernels) imports nothing but numpy, numba, math and itself.

Modules are discovered by walking the package and every import is read with ``ast``, at
module level and inside functions, absolute (``import deltalib.x``, ``from deltalib import
x``) and relative (``from . import x``, ``from .x import y``, ``from .. import z``)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import deltalib

ROOT = Path(deltalib.__file__).parent
KERNEL_DEPS = {"numpy", "numba", "math"}


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    found = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> tuple[set[str], set[str]]:
    """(deltalib modules, top-level outside packages) that the module ``name`` imports."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    inside, outside = set(), set()

    def resolve(target: str):
        # the deepest deltalib module that the dotted target names (a name imported from a
        # module is not a module: "from .geometry import E" imports deltalib.geometry)
        while target and target not in known:
            target = target.rpartition(".")[0]
        return target or None

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "deltalib":
                    mod = resolve(alias.name)
                    if mod:
                        inside.add(mod)
                else:
                    outside.add(alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
                if stem.split(".")[0] != "deltalib":
                    outside.add(stem.split(".")[0])
                    continue
            for alias in node.names:
                mod = resolve(f"{stem}.{alias.name}") or resolve(stem)
                if mod:
                    inside.add(mod)
    inside.discard(name)
    return inside, outside


@pytest.fixture(scope="module")
def graph():
    mods = modules()
    known = set(mods)
    return {name: imports(name, path, known) for name, path in mods.items()}


def test_the_walk_finds_the_layers(graph):
    # a sanity check of the discovery itself, not a list of the modules
    assert {"deltalib", "deltalib.kinematics", "deltalib.backend", "deltalib.kernels",
            "deltalib.kernels.drivers"} <= set(graph)
    assert "deltalib.kernels.drivers" in graph["deltalib.backend"][0]
    assert "deltalib.errors" in graph["deltalib.geometry"][0]
    assert "numpy" in graph["deltalib.kernels.point"][1]


def _cycle(edges: dict[str, set[str]]):
    """A cycle of the directed graph as a list of nodes, or None (depth-first search)."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_cycles():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_import_graph_has_no_cycle(graph):
    # a package's __init__ importing its own submodules is not a cycle of the layers
    # unless a submodule imports the package back; both directions are kept as edges
    edges = {name: deps for name, (deps, _) in graph.items()}
    cycle = _cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_kernels_import_only_numpy_numba_math_and_themselves(graph):
    kernels = [name for name in graph if name == "deltalib.kernels"
               or name.startswith("deltalib.kernels.")]
    assert len(kernels) >= 2
    for name in kernels:
        inside, outside = graph[name]
        assert outside <= KERNEL_DEPS, f"{name} imports {sorted(outside - KERNEL_DEPS)}"
        above = {m for m in inside if not (m == "deltalib.kernels" or m.startswith("deltalib.kernels."))}
        assert not above, f"{name} imports {sorted(above)} from above the kernel layer"


def test_the_parser_sees_relative_absolute_and_function_level_imports(tmp_path):
    pkg = tmp_path / "deltalib"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("import numpy\n\ndef f():\n    from .b import x\n    import deltalib.c\n")
    (pkg / "b.py").write_text("from deltalib import c\n")
    (pkg / "c.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .. import a\nfrom . import d\n")
    (pkg / "sub" / "d.py").write_text("from ..b import y\n")
    known = {"deltalib", "deltalib.a", "deltalib.b", "deltalib.c", "deltalib.sub", "deltalib.sub.d"}
    assert imports("deltalib.a", pkg / "a.py", known) == ({"deltalib.b", "deltalib.c"}, {"numpy"})
    assert imports("deltalib.b", pkg / "b.py", known) == ({"deltalib.c"}, set())
    assert imports("deltalib.sub", pkg / "sub" / "__init__.py", known)[0] == {"deltalib.a", "deltalib.sub.d"}
    assert imports("deltalib.sub.d", pkg / "sub" / "d.py", known)[0] == {"deltalib.b"}
