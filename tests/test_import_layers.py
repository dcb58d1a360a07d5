"""The import layers of pyproject.toml's [tool.importlinter]: the contracts hold (lint-imports), every module
is in a layer, and no two modules import each other, however indirectly.

The layers contract of import-linter checks only the modules it lists, and it sees no circle between two
modules of one layer; the walk below covers both. It reads every module's source (no import), counting the
imports at its top and inside its functions alike: a lazy import is still a dependency.
"""
from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
ROOT_PACKAGES = tuple(CONFIG["root_packages"])

def module_files() -> dict[str, Path]:
    """Dotted name -> source file of every module of the root packages (a package is its __init__)."""
    modules = {}
    for root in ROOT_PACKAGES:
        for path in sorted((REPO / root).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


MODULES = module_files()


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> Iterator[str]:
    """The modules of the root packages that one import statement names (a name imported from a package
    counts as its submodule when it is one)."""
    if isinstance(node, ast.Import):
        yield from (alias.name for alias in node.names)
        return
    if node.level:   # relative: from the module's package, one level up per extra dot
        package = module if is_package else module.rpartition(".")[0]
        for _ in range(node.level - 1):
            package = package.rpartition(".")[0]
        base = f"{package}.{node.module}" if node.module else package
    else:
        base = node.module or ""
    for alias in node.names:
        yield f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of the root packages it imports (anywhere in its source)."""
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        is_package = path.name == "__init__.py"
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for name in _imported(node, module, is_package):
                    while name and name not in MODULES:   # `import a.b.c` of a name inside a module: its module
                        name = name.rpartition(".")[0]
                    if name and name != module:
                        targets.add(name)
        graph[module] = targets
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    circles.append(frozenset(component))
    return circles


def _path_through(graph: dict[str, set[str]], circle: frozenset[str]) -> str:
    """One closed path through a circle's modules, for the message."""
    start = min(circle)
    path, seen = [start], {start}
    while True:
        nexts = sorted(graph[path[-1]] & circle)
        back = start if start in nexts else None
        step = next((n for n in nexts if n not in seen), back)
        if step is None or step == start:
            return " -> ".join([*path, start])
        path.append(step)
        seen.add(step)


def test_the_contracts_hold() -> None:
    """lint-imports over pyproject.toml's contracts (layers, independence, the oracle's privacy)."""
    done = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports; "
                           "sys.exit(lint_imports(no_cache=True, no_logo=True))"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr


def test_every_module_is_in_a_layer() -> None:
    """Every module falls in a layer of the top contract, and every module inside a contract's container in
    one of its layers (the container's own __init__ aside): a new module must be given its place."""
    contracts = [c for c in CONFIG["contracts"] if c["type"] == "layers"]
    top = [c for c in contracts if not c.get("containers")]
    assert top, "no layers contract over the root packages"

    def layer_names(contract: dict) -> list[str]:
        names = [name.strip() for layer in contract["layers"] for name in layer.replace(":", "|").split("|")]
        return [f"{container}.{name}" for container in contract.get("containers", []) for name in names] or names

    def inside(module: str, package: str) -> bool:
        return module == package or module.startswith(package + ".")

    unplaced = []
    for module in MODULES:
        if not any(inside(module, layer) for c in top for layer in layer_names(c)):
            unplaced.append(f"{module} (not in any of {', '.join(layer_names(top[0]))})")
        for contract in contracts:
            for container in contract.get("containers", []):
                if inside(module, container) and module != container and \
                        not any(inside(module, layer) for layer in layer_names(contract)):
                    unplaced.append(f"{module} (not in a layer of '{contract['name']}')")
    assert not unplaced, "modules outside every layer: " + "; ".join(unplaced)


def test_no_import_circle() -> None:
    graph = import_graph()
    assert graph["cosim.cli"], "the import walk found no import at all"   # the walk itself works
    circles = import_circles(graph)
    assert not circles, "import circles: " + "; ".join(_path_through(graph, c) for c in circles)
