"""No import cycles: every project module's imports (function-local and relative ones included) form a DAG.

The graph is read from the source with ``ast``, not by importing anything: an ``import`` or
``from ... import`` anywhere in a module (top level, inside a function, under ``TYPE_CHECKING``)
and ``importlib.import_module("literal")`` are edges. ``from pkg import name`` is an edge to
``pkg.name`` when that is a module, else to ``pkg``. A package's own submodules do not import the
package's ``__init__`` implicitly here (Python runs it first, so that is no cycle).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.helpers.paths import REPO_ROOT

ROOT = REPO_ROOT
PACKAGES = ("slotnet", "datagen", "train", "slerp")


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the project packages."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _resolve_relative(module: str, is_package: bool, level: int, target: str | None) -> str:
    """The absolute name of ``from {'.' * level}{target} import ...`` written in ``module``."""
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules that ``module`` (the file ``path``) imports, anywhere in its body."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found: set[str] = set()

    def add(name: str) -> None:
        # `import a.b.c` names a.b.c; an unknown tail (an attribute) falls back to the longest module prefix
        parts = name.split(".")
        for end in range(len(parts), 0, -1):
            candidate = ".".join(parts[:end])
            if candidate in modules:
                found.add(candidate)
                return

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_relative(module, is_package, node.level, node.module) if node.level else (node.module or "")
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                add(submodule if submodule in modules else base)
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if name in ("import_module", "__import__"):
                add(node.args[0].value)
    found.discard(module)
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    modules = project_modules(root)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted by name."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = 0

    def visit(start: str) -> None:  # iterative Tarjan: no recursion limit on deep graphs
        nonlocal counter
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))

    for name in sorted(graph):
        if name not in index:
            visit(name)
    return sorted(components)


def _cycle_in(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest closed path a -> ... -> a through the component's first module (breadth-first)."""
    members = set(component)
    start = component[0]
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [start] + path[::-1][1:] + [start] if len(path) > 1 else [start, node, start]
                if child not in parents:
                    parents[child] = node
                    following.append(child)
        frontier = following
    return component  # unreachable for a strongly connected component


def describe(component: list[str], graph: dict[str, set[str]]) -> str:
    """'a -> b -> a (modules in the circle: a, b, c)'."""
    return f"{' -> '.join(_cycle_in(component, graph))} (modules in the circle: {', '.join(component)})"


def test_the_graph_sees_every_kind_of_import(tmp_path) -> None:
    """The walker on a hand-made package: local, relative, TYPE_CHECKING and import_module imports are edges."""
    package = tmp_path / "slotnet"
    (package / "sub").mkdir(parents=True)
    for name in ("datagen", "train", "slerp"):
        (tmp_path / name).mkdir()
    files = {
        "__init__.py": "",
        "a.py": "def f():\n    from slotnet import b\n",
        "b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .sub.c import X\n",
        "sub/__init__.py": "from . import c\n",
        "sub/c.py": "import importlib\n\ndef g():\n    return importlib.import_module('slotnet.d')\n",
        "d.py": "from ..slotnet.a import f\nimport slotnet.a as alias\nimport os\n",
    }
    for name, text in files.items():
        (package / name).write_text(text)
    graph = import_graph(tmp_path)
    assert graph["slotnet.a"] == {"slotnet.b"}
    assert graph["slotnet.b"] == {"slotnet.sub.c"}
    assert graph["slotnet.sub"] == {"slotnet.sub.c"}
    assert graph["slotnet.sub.c"] == {"slotnet.d"}
    assert graph["slotnet.d"] == {"slotnet.a"}
    assert find_cycles(graph) == [["slotnet.a", "slotnet.b", "slotnet.d", "slotnet.sub.c"]]
    assert describe(find_cycles(graph)[0], graph).startswith("slotnet.a -> slotnet.b -> slotnet.sub.c -> slotnet.d -> slotnet.a")
    (package / "d.py").write_text("import os\n")
    assert find_cycles(import_graph(tmp_path)) == []


def test_relative_import_resolution() -> None:
    assert _resolve_relative("datagen.removal.opencv", False, 1, "types") == "datagen.removal.types"
    assert _resolve_relative("datagen.removal", True, 1, "opencv") == "datagen.removal.opencv"
    assert _resolve_relative("datagen.removal.opencv", False, 2, "types") == "datagen.types"
    assert _resolve_relative("datagen.removal.opencv", False, 1, None) == "datagen.removal"


def test_the_project_graph_covers_the_packages() -> None:
    graph = import_graph()
    for package in PACKAGES:
        assert package in graph, package
    assert "slotnet.state_dicts" in graph["slotnet.model"]
    assert "slotnet.model" in graph["slotnet.checkpoints"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycles(package: str) -> None:
    """No cycle that passes through a module of ``package`` (the whole project is checked, one package per case)."""
    graph = import_graph()
    cycles = [component for component in find_cycles(graph) if any(m.split(".")[0] == package for m in component)]
    assert not cycles, "import cycles:\n" + "\n".join(describe(component, graph) for component in cycles)


def test_slotnet_model_is_below_its_checkpoint_and_export_code() -> None:
    """The model module imports none of checkpoints / export / sam_convert; state_dicts imports no project
    module but errors and the atomic writes (fsutil, itself a leaf above errors)."""
    graph = import_graph()
    assert not graph["slotnet.model"] & {"slotnet.checkpoints", "slotnet.export", "slotnet.sam_convert"}
    assert graph["slotnet.state_dicts"] <= {"slotnet.errors", "slotnet.fsutil"}
    assert graph["slotnet.fsutil"] <= {"slotnet.errors"}
    assert "slotnet.checkpoints" not in graph["slotnet.sam_convert"]
