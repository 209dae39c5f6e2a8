"""The package layering: no two drift_testbed packages import each other, directly or
through others. Read from the source with ast (every import, at module top or inside a
function), so a cycle hidden behind a function-level import is found too."""

from __future__ import annotations

import ast
from pathlib import Path

import drift_testbed

ROOT = Path(drift_testbed.__file__).parent


def unit_of(module: str) -> str:
    """The unit a module belongs to: its top-level subpackage of drift_testbed
    (drift_testbed.plants.mujoco.plant -> drift_testbed.plants), or itself for a module
    at the top (drift_testbed.scenario)."""
    parts = module.split(".")
    if len(parts) >= 2 and (ROOT / parts[1]).is_dir():
        return ".".join(parts[:2])
    return module


def modules() -> dict[str, Path]:
    found = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def imported_modules(module: str, path: Path) -> set[str]:
    names = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            names.add(target)
            names.update(f"{target}.{a.name}" for a in node.names)
    return {n for n in names if n == "drift_testbed" or n.startswith("drift_testbed.")}


def unit_graph() -> dict[str, set[str]]:
    """unit -> the units it imports (a name that is not a module, e.g. a function
    imported from a package, counts as that package)."""
    mods = modules()
    graph: dict[str, set[str]] = {unit_of(m): set() for m in mods}
    for module, path in mods.items():
        for name in imported_modules(module, path):
            while name not in mods:
                name = name.rpartition(".")[0]
            if name != "drift_testbed" and unit_of(name) != unit_of(module):
                graph[unit_of(module)].add(unit_of(name))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one unit (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_two_packages_import_each_other():
    graph = unit_graph()
    assert "drift_testbed.plants" in graph["drift_testbed.characterise"]  # the check sees edges
    assert cycles(graph) == []


def test_the_check_finds_a_cycle_through_three_packages():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
