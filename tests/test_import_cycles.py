"""No import cycle inside rrmon (issue 25, item 2), read statically from the source.

Every module of ``src/rrmon`` is parsed with ``ast``; an import of another rrmon module
is an edge (``from rrmon.pkg import sub`` to the submodule ``sub`` when it is one, else to
``rrmon.pkg``; relative imports resolved). Imports under ``if TYPE_CHECKING:`` are not
edges: they never run. A package's ``__init__`` that Python runs before a submodule is
not an edge either (importing ``rrmon.sources.base`` does not make ``base`` depend on the
dispatch in ``rrmon.sources``).

Two graphs are checked: the imports at module level (run on import), and every import
including those deferred into functions (run on first call; the four cycles of issue 25
all went through such deferred imports, so a check of module-level imports alone would
have passed on them).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import rrmon

SRC = Path(rrmon.__file__).resolve().parent
Graph = dict[str, set[str]]


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.Module, deferred: bool) -> list[ast.Import | ast.ImportFrom]:
    """The import statements that run: at module level, and with ``deferred`` in bodies."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(nodes: list[ast.stmt]) -> None:
        for node in nodes:
            if isinstance(node, ast.Import | ast.ImportFrom):
                found.append(node)
            elif isinstance(node, ast.If) and _type_checking(node):
                visit(node.orelse)
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                if deferred or isinstance(node, ast.ClassDef):
                    visit(node.body)
            else:  # if, try, with, for, while, match: the statements inside
                for field in ("body", "orelse", "finalbody"):
                    visit(getattr(node, field, []))
                for part in (*getattr(node, "handlers", []), *getattr(node, "cases", [])):
                    visit(part.body)

    visit(tree.body)
    return found


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_pkg: bool) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        package = module.split(".") if is_pkg else module.split(".")[:-1]
        package = package[: len(package) - (node.level - 1)]
        base = ".".join([*package, base] if base else package)
    return [f"{base}.{alias.name}" for alias in node.names] + [base]


def import_graph(deferred: bool) -> Graph:
    """rrmon module → the rrmon modules it imports (see the module docstring)."""
    modules = _modules()
    graph: Graph = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        edges: set[str] = set()
        for node in _imports(ast.parse(path.read_text(), str(path)), deferred):
            targets = _targets(node, name, is_pkg)
            if isinstance(node, ast.ImportFrom):  # the submodules named, else the package
                subs = [t for t in targets[:-1] if t in modules]
                targets = subs if len(subs) == len(targets) - 1 else [*subs, targets[-1]]
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.add(target)
        graph[name] = edges
    return graph


def cycles(graph: Graph) -> list[list[str]]:
    """One cycle (``[a, b, …, a]``) through each strongly connected group of modules."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[set[str]] = []

    def connect(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    out = []
    for group in groups:
        start = min(group)
        path, seen = [start], {start}
        while True:  # walk inside the group until the walk closes
            nxt = sorted(w for w in graph[path[-1]] if w in group)
            back = [w for w in nxt if w in seen]
            if back:
                first = path.index(back[0])
                out.append([*path[first:], back[0]])
                break
            path.append(nxt[0])
            seen.add(nxt[0])
    return out


def test_the_checker_finds_a_cycle_and_ignores_type_checking() -> None:
    tree = ast.parse(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from rrmon.b import B\n"
        "def f():\n    from rrmon.c import C\n"
    )
    assert [type(n).__name__ for n in _imports(tree, deferred=False)] == ["ImportFrom"]
    assert len(_imports(tree, deferred=True)) == 2
    found = cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert found == [["a", "b", "c", "a"]]


def test_the_graph_sees_relative_and_submodule_imports() -> None:
    graph = import_graph(deferred=True)
    assert "rrmon.sources.camera" in graph["rrmon.sources"]  # a deferred import
    assert "rrmon.sources.base" in graph["rrmon.sources.camera"]
    assert "rrmon.simulate" not in graph["rrmon.simulate.scenario"]


@pytest.mark.parametrize("deferred", [False, True], ids=["module-level", "with-deferred"])
def test_no_import_cycle(deferred: bool) -> None:
    found = cycles(import_graph(deferred))
    assert not found, "import cycles: " + "; ".join(" → ".join(c) for c in found)
