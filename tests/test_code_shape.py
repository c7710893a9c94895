"""The code's shape (the project's standards): small modules and functions, no import cycle inside a
package, viser only in the workbench. Read from the sources with `ast`; nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planner_core", "workbench")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
#: Over the limits today (none).
KNOWN_LONG: set[str] = set()


def sources() -> dict[str, Path]:
    """Module name → file, for every Python module of the packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imported_modules(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules that module `name` imports anywhere (top level, functions, TYPE_CHECKING)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            targets = [module] + [f"{module}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def cycle_in(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` (module → modules it imports), or None."""
    state: dict[str, int] = {}   # 1 on the current path, 2 done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                return path[path.index(child):] + [child]
            if child not in state and (found := visit(child, path + [child])):
                return found
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start, [start])):
            return found
    return None


def test_modules_and_functions_are_small():
    too_long = []
    for path in sources().values():
        relative = path.relative_to(ROOT).as_posix()
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES and relative not in KNOWN_LONG:
            too_long.append(f"{relative}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES and f"{relative}:{node.name}" not in KNOWN_LONG:
                    too_long.append(f"{relative}:{node.lineno} {node.name}(): {length} lines")
    assert not too_long, "over the size limits:\n" + "\n".join(too_long)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle_inside_a_package(package):
    modules = {name: path for name, path in sources().items() if name.split(".")[0] == package}
    graph = {name: imported_modules(name, path, set(modules)) for name, path in modules.items()}
    # a module importing its own package (`from . import _ik`, a compiled extension) is no cycle
    graph = {name: {d for d in deps if not (name.startswith(d + ".") and modules[d].name == "__init__.py")}
             for name, deps in graph.items()}
    assert cycle_in(graph) is None, " -> ".join(cycle_in(graph))


def test_cycle_finder_finds_a_cycle():
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle_in({"a": {"b"}, "b": set()}) is None


def test_planner_core_never_imports_viser():
    offenders = [name for name, path in sources().items() if name.startswith("planner_core")
                 and any(isinstance(node, (ast.Import, ast.ImportFrom)) and "viser" in ast.unparse(node)
                         for node in ast.walk(ast.parse(path.read_text())))]
    assert not offenders
