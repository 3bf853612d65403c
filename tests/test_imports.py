"""The house has no cycles: the package import graph, read from the source (imports inside
functions included), is acyclic, and the methods keep to their layers (issue 11).

Packages are the subpackages of ``hevstudy`` (``hevstudy.convex``, ``hevstudy.dp``, ...) and its
top-level modules (``hevstudy.errors``); a module's imports of its own package are not edges.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "hevstudy"
#: one xdist worker for the module: the package is parsed once there (``_parsed_imports``)
pytestmark = pytest.mark.xdist_group("tests/test_imports.py")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every hevstudy module ``path`` imports, anywhere in the file."""
    return set(_parsed_imports(path, path.stat().st_mtime_ns))


@functools.cache
def _parsed_imports(path: Path, _mtime_ns: int) -> frozenset[str]:
    """``_imports`` of one version of the file: each test reads the whole package (about 1.5 s
    of parsing per test), so each file is parsed once per session (the key has its mtime)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = _module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("hevstudy"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("hevstudy"):
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)  # "from pkg import module"
    return frozenset(out)


def _package(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return module
    top = ROOT / parts[1]
    return ".".join(parts[:2]) if top.is_dir() or top.with_suffix(".py").is_file() else module


def package_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        src = _package(_module_name(path))
        if src == "hevstudy":
            continue  # the package root re-exports; it is nobody's dependency
        for mod in _imports(path):
            dst = _package(mod)
            if dst not in (src, "hevstudy"):
                graph.setdefault(src, set()).add(dst)
        graph.setdefault(src, set())
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_package_import_graph_is_acyclic():
    cycle = _cycle(package_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_graph_reader_sees_imports_inside_functions(tmp_path):
    f = ROOT / "planner" / "execute.py"
    assert "hevstudy.convex.from_study" in _imports(f) or "hevstudy.convex" in _imports(f)


def test_methods_keep_to_their_layers():
    g = package_graph()
    assert "hevstudy.dp" not in g["hevstudy.convex"], "convex imports dp"
    assert "hevstudy.convex" not in g["hevstudy.dp"], "dp imports convex"
    for neutral in (
        "hevstudy.powertrain",
        "hevstudy.physics",
        "hevstudy.schemas",
        "hevstudy.cycles",
        "hevstudy.results",
    ):
        assert not {"hevstudy.convex", "hevstudy.dp"} & g[neutral], f"{neutral} imports a solver"


def test_ecms_keeps_to_its_layer():
    # a controller on the method-neutral model: it reads the convex co-state and compares with
    # the DP only through the planner (planner/ecms_chain.py)
    allowed = {
        "hevstudy.powertrain",
        "hevstudy.physics",
        "hevstudy.results",
        "hevstudy.schemas",
        "hevstudy.cycles",
        "hevstudy.errors",
    }
    g = package_graph()
    assert g["hevstudy.ecms"] <= allowed, g["hevstudy.ecms"] - allowed
    for other in g:
        if other not in ("hevstudy.planner", "hevstudy.ecms"):
            assert "hevstudy.ecms" not in g[other], f"{other} imports ecms"


def test_only_the_planners_method_table_knows_both_methods():
    both = []
    for path in sorted(ROOT.rglob("*.py")):
        pk = {_package(m) for m in _imports(path)}
        if {"hevstudy.convex", "hevstudy.dp"} <= pk:
            both.append(_module_name(path))
    assert both == ["hevstudy.planner.execute"], both


def module_graph() -> dict[str, set[str]]:
    """Module -> the hevstudy modules it imports (packages' ``__init__`` re-exports left out)."""
    names = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        if path.name == "__init__.py":
            continue
        deps = set()
        for mod in _imports(path):
            if mod in names and names[mod].name != "__init__.py" and mod != name:
                deps.add(mod)
        graph[name] = deps
    return graph


def test_no_two_modules_import_each_other_even_inside_functions():
    cycle = _cycle(module_graph())
    assert cycle is None, "module import cycle: " + " -> ".join(cycle or [])
