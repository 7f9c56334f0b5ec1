"""The import graph of the packages (docs/architecture.md, "Dependency direction"): no module imports, directly or
through others, a module that imports it back, and the packages import each other only in the allowed direction
(runtime/ none of the others). Every import statement counts, at module level or inside a function, and so does
one under ``if TYPE_CHECKING``: a cycle hidden in a function is still a cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("runtime", "drivers", "sim_twin", "learning", "export")
#: the packages each package may import (besides itself)
ALLOWED = {
    "runtime": set(),
    "drivers": {"runtime"},
    "sim_twin": {"runtime"},
    "learning": {"runtime", "sim_twin"},
    "export": {"runtime", "learning"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(("cograsp",) + (parts[:-1] if parts[-1] == "__init__" else parts))] = path
    return out


MODULES = _modules()


def _part(name: str) -> str:
    """The package part a module belongs to: ``cograsp.runtime.bus.keys`` -> ``runtime``."""
    return name.split(".")[1]


def _owner(name: str) -> str | None:
    """The module of ours that ``import name`` loads (a name inside a module: that module), or None."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(name: str, path: Path) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # ``from pkg import mod`` imports the module pkg.mod; ``from mod import name`` the module mod
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES else module for a in node.names]
        else:
            continue
        out |= {t for t in map(_owner, targets) if t is not None}
    out.discard(name)
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _path(graph: dict[str, set[str]], start: str, members: set[str]) -> list[str]:
    """One cycle through ``start`` within ``members`` (for the message)."""
    trail, seen = [start], {start}
    while True:
        step = sorted(w for w in graph[trail[-1]] if w in members)
        if start in step and len(trail) > 1:
            return trail + [start]
        nxt = next((w for w in step if w not in seen), None)
        if nxt is None:
            return trail + [step[0]] if step else trail
        trail.append(nxt)
        seen.add(nxt)


def test_the_walk_sees_every_package():
    assert {_part(name) for name in MODULES} == set(PACKAGES)
    assert "cograsp.runtime.planning.region_chain" in GRAPH["cograsp.runtime.planning.planner"]


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(_path(GRAPH, c[0], set(c))) for c in cycles)


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _path(graph, "a", {"a", "b", "c"}) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("package", PACKAGES)
def test_packages_import_in_the_documented_direction(package):
    wrong = sorted(f"{name} imports {target}" for name, targets in GRAPH.items() if _part(name) == package
                   for target in targets if _part(target) not in ALLOWED[package] | {package})
    assert not wrong, "\n".join(wrong)


def test_the_twin_does_not_import_the_mission_for_the_robot_model():
    """Arm poses and constants are the robot model's (runtime/arm); the twin imports the mission only to run it."""
    wrong = sorted(f"{name} imports {target}" for name, targets in GRAPH.items()
                   if name.startswith("cograsp.sim_twin.") and name != "cograsp.sim_twin.demo"
                   for target in targets if target.startswith("cograsp.runtime.mission"))
    assert not wrong, "\n".join(wrong)


def test_configs_import_no_other_part_of_the_runtime():
    """``cograsp.runtime.config`` reads and checks the YAML files; the scene model, the situations and what builds
    them from tasks and datasets (``cograsp.runtime.scene``) import it, not the other way round."""
    wrong = sorted(f"{name} imports {target}" for name, targets in GRAPH.items()
                   if name.startswith("cograsp.runtime.config")
                   for target in targets if target.startswith("cograsp.runtime.")
                   and target.split(".")[2] not in ("config", "errors", "geometry"))
    assert not wrong, "\n".join(wrong)


def test_every_import_names_the_cograsp_package():
    """The parts install as ``cograsp.<part>`` and nothing else: an import of a bare ``runtime`` (or ``learning``,
    ...) works only by accident, from the repository's root, and loads a second copy of the module."""
    wrong = []
    for folder in (*PACKAGES, "tests", "bench", "docs"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
                wrong += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}" for n in names
                          if n.split(".")[0] in PACKAGES or n.split(".")[0] == "bench"]
    assert not wrong, "\n".join(wrong)
