"""The package's layout follows dreamer_drake/layers.py, computed from the source:
every import (at module level and inside functions) is mapped to the part of the
package it names (a subpackage or a top-level module), and the test fails on a cycle
between parts, on an import of a part in a layer above (or beside) the importer's, and
on an import inside a function or class whose line does not state why (`# lazy: ...`)."""

import ast
from pathlib import Path

import pytest

from dreamer_drake.layers import LAYERS

PACKAGE = Path(__file__).resolve().parents[1] / "dreamer_drake"
LAZY_TAG = "# lazy:"


def _part_of(path: Path, root: Path) -> str:
    """The part a file belongs to: its subpackage, or its own name at the top level."""
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imported(node, module: str, is_package: bool, root_name: str) -> list:
    """The dotted names an import statement of `module` names (relative ones resolved)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = module.split(".") if is_package else module.split(".")[:-1]
    if node.level:
        base = base[:len(base) - node.level + 1]
        name = ".".join(base + ([node.module] if node.module else []))
    else:
        name = node.module or ""
    if name == root_name:  # `from dreamer_drake import x`: x is the part
        return [f"{root_name}.{a.name}" for a in node.names]
    return [name]


def scan(root: Path):
    """(edges, unstated): edges = [(part, imported part, file, line)] between different
    parts; unstated = [(file, line, text)] imports inside a function or class without
    a LAZY_TAG comment on one of their lines."""
    root_name = root.name
    edges, unstated = [], []
    for path in sorted(root.rglob("*.py")):
        source = path.read_text()
        lines = source.splitlines()
        tree = ast.parse(source, str(path))
        rel = path.relative_to(root.parent).with_suffix("")
        is_package = rel.name == "__init__"
        module = ".".join(rel.parts[:-1] if is_package else rel.parts)
        part = _part_of(path, root)
        if part == "__init__":
            part = "layers"  # the package's own __init__ holds only its version
        nested = set()
        for scope in ast.walk(tree):
            if isinstance(scope, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                nested.update(id(n) for n in ast.walk(scope)
                              if isinstance(n, (ast.Import, ast.ImportFrom)))
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            where = f"{path.relative_to(root.parent)}:{node.lineno}"
            if id(node) in nested:
                text = lines[node.lineno - 1:node.end_lineno]
                if not any(LAZY_TAG in line for line in text):
                    unstated.append((where, text[0].strip()))
            for name in _imported(node, module, is_package, root_name):
                names = name.split(".")
                if names[0] != root_name or len(names) < 2:
                    continue
                if names[1] != part:
                    edges.append((part, names[1], where))
    return edges, unstated


def find_cycle(edges):
    """A cycle of the parts' import graph as [a, b, ..., a], or None."""
    graph = {}
    for a, b, _ in edges:
        graph.setdefault(a, set()).add(b)
    state = {}  # part -> 1 on the current path, 2 done

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = 2
        return None
    for start in sorted(graph):
        if start not in state:
            found = visit(start, [start])
            if found:
                return found
    return None


def wrong_way(edges, layers=LAYERS):
    """The imports of a part from a layer above its own or beside it."""
    level = {part: k for k, parts in enumerate(layers) for part in parts}
    return [(a, b, where) for a, b, where in edges
            if a in level and b in level and level[b] >= level[a]]


@pytest.fixture(scope="module")
def scanned():
    return scan(PACKAGE)


def test_every_part_has_one_layer(scanned):
    listed = [part for parts in LAYERS for part in parts]
    assert len(listed) == len(set(listed)), f"a part listed twice in LAYERS: {listed}"
    parts = {_part_of(p, PACKAGE) for p in PACKAGE.rglob("*.py")} - {"__init__"}
    edges, _ = scanned
    parts |= {b for _, b, _ in edges}
    missing = sorted(parts - set(listed))
    assert not missing, f"parts of the package not in dreamer_drake/layers.py: {missing}"


def test_no_cycle_between_parts(scanned):
    edges, _ = scanned
    cycle = find_cycle(edges)
    if cycle:
        pairs = list(zip(cycle, cycle[1:]))
        shown = [f"{a} -> {b} ({next(w for x, y, w in edges if (x, y) == (a, b))})"
                 for a, b in pairs]
        pytest.fail("import cycle between parts: " + "; ".join(shown))


def test_no_import_upwards_or_sideways(scanned):
    edges, _ = scanned
    bad = wrong_way(edges)
    assert not bad, "imports against dreamer_drake/layers.py (importer -> imported):\n" + \
        "\n".join(f"  {a} -> {b}  {where}" for a, b, where in bad)


def test_imports_inside_functions_state_why(scanned):
    _, unstated = scanned
    assert not unstated, (
        f"imports inside a function or class without a `{LAZY_TAG} <reason>` comment "
        "(move them to the module's top):\n" +
        "\n".join(f"  {where}: {text}" for where, text in unstated))


def test_the_check_catches_what_it_should(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "low").mkdir(parents=True)
    (pkg / "high").mkdir()
    for d in (pkg, pkg / "low", pkg / "high"):
        (d / "__init__.py").write_text("")
    (pkg / "high" / "a.py").write_text("from pkg.low import b\n")
    (pkg / "low" / "b.py").write_text(
        "def f():\n    from ..high import a\n    import os  # lazy: only in f\n")
    (pkg / "low" / "c.py").write_text("from . import b\nfrom pkg import high\n")
    edges, unstated = scan(pkg)
    assert sorted((a, b) for a, b, _ in edges) == [("high", "low"), ("low", "high"),
                                                   ("low", "high")]
    assert find_cycle(edges) in (["high", "low", "high"], ["low", "high", "low"])
    assert [(a, b) for a, b, _ in wrong_way(edges, (("low",), ("high",)))] == \
        [("low", "high"), ("low", "high")]
    assert [where for where, _ in unstated] == ["pkg/low/b.py:2"]
