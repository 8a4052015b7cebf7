"""The package's modules import in one direction, and only each other's public names.

Layers, bottom to top: process plumbing (runtime: errors, options, limits,
threads, signals, temporary files, numba's cache, the allocator), the scene
model and CPU reference (cpu_ref), the GL renderer (gpu), validation
(compare, check, references, report), the seed's demos, and on top the API,
the command line, the pytest plugin and the study (phongref.study, imported
only by the command line).  Each layer imports only the layers below it; no
modules import each other in a cycle, even within a layer; and no module
imports another's private names (a leading underscore, not a dunder).

Every import is read from the sources with :mod:`ast`, including those
deferred into functions and those under ``if TYPE_CHECKING:``: a deferred
import still ties the modules together, it only moves the failure to run
time.
"""

from __future__ import annotations

import ast
import re
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import pytest

import phongref

ROOT = Path(phongref.__file__).parent
LAYERS = ["phongref.runtime", "phongref.cpu_ref", "phongref.gpu", "phongref.validate", "phongref.seed", "phongref"]
PACKAGES = ("phongref", "phongref.runtime", "phongref.cpu_ref", "phongref.gpu", "phongref.validate", "phongref.seed",
            "phongref.study")


def _layer(module: str) -> int:
    """The layer of a module name: the first prefix that matches, from the bottom."""
    for rank, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return rank
    raise AssertionError(module)


def _modules() -> dict[str, Path]:
    """phongref's modules by dotted name, whichever folder each is installed from."""
    found = {}
    for package in PACKAGES:
        folder = Path(__import__(package, fromlist=["_"]).__file__).parent
        for path in folder.glob("*.py"):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            found[name] = path
    return found


MODULES = _modules()


@dataclass(frozen=True)
class Import:
    """One import statement's target in a module of phongref."""

    module: str  # the phongref module imported: ``from a import b`` names a.b when b is a module
    line: int
    names: tuple[str, ...] = ()  # the names a ``from`` import takes from ``module``


def _absolute(node: ast.ImportFrom, package: str) -> str:
    """The absolute module name of a ``from`` import, relative ones resolved against ``package``."""
    base = node.module or ""
    if node.level:
        parts = package.split(".")
        base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
    return base


def _is_phongref(module: str) -> bool:
    return module == "phongref" or module.startswith("phongref.")


def _tree(name: str) -> ast.Module:
    return ast.parse(MODULES[name].read_text(), str(MODULES[name]))


def _import_statements(name: str) -> list[Import]:
    """Every import of a phongref module that module ``name`` makes, wherever it is in the file."""
    package = name if MODULES[name].stem == "__init__" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(_tree(name)):
        if isinstance(node, ast.Import):
            out += [Import(a.name, node.lineno) for a in node.names if _is_phongref(a.name)]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, package)
            if not _is_phongref(base):
                continue
            taken = []
            for alias in node.names:
                if f"{base}.{alias.name}" in MODULES:  # a submodule: the import is of that module
                    out.append(Import(f"{base}.{alias.name}", node.lineno))
                else:
                    taken.append(alias.name)
            if taken:
                out.append(Import(base, node.lineno, tuple(taken)))
    return out


def _imports(name: str) -> list[str]:
    """The phongref modules that module ``name`` imports."""
    return [i.module for i in _import_statements(name)]


def test_every_layer_has_modules():
    assert {_layer(name) for name in MODULES} == set(range(len(LAYERS)))


@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_module_imports_only_its_own_layer_and_the_ones_below(name):
    own = _layer(name)
    above = [m for m in _imports(name) if _layer(m) > own]
    assert not above, f"{name} imports {above} from a higher layer"


def test_validation_does_not_import_the_command_line():
    for name in MODULES:
        if name.startswith("phongref.validate"):
            assert "phongref.cli" not in _imports(name)


def test_only_the_command_line_imports_the_study():
    # The study (phongref.study) sits on top with the API, whose renderers it times:
    # nothing below it, nor the API itself, may depend on it.
    for name in MODULES:
        if not (name.startswith("phongref.study") or name == "phongref.cli"):
            assert not any(m.startswith("phongref.study") for m in _imports(name)), name


# --- no cycles ----------------------------------------------------------------


def _graph() -> dict[str, dict[str, int]]:
    """Module -> {module it imports: the line of its first such import}; a module's own name left out."""
    graph: dict[str, dict[str, int]] = {name: {} for name in MODULES}
    for name in MODULES:
        for i in sorted(_import_statements(name), key=lambda i: i.line):
            if i.module != name and i.module in MODULES:
                graph[name].setdefault(i.module, i.line)
    return graph


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The shortest import cycle through each module that lies on one, each cycle once.

    A cycle is listed from its smallest module name, which is repeated at the end.
    """
    found = set()
    for start in sorted(graph):
        # breadth first from start's imports back to start: the shortest way round
        came_from = {}
        queue = deque(graph[start])
        for first in graph[start]:
            came_from.setdefault(first, start)
        while queue and start not in came_from:
            module = queue.popleft()
            for nxt in graph[module]:
                if nxt not in came_from:
                    came_from[nxt] = module
                    queue.append(nxt)
        if start not in came_from:
            continue
        path, module = [start], came_from[start]
        while module != start:
            path.append(module)
            module = came_from[module]
        path.reverse()  # start -> ... -> the module that imports start
        turn = path.index(min(path))
        found.add(tuple(path[turn:] + path[:turn]))
    return [list(cycle) + [cycle[0]] for cycle in sorted(found)]


def _describe(cycle: list[str], graph: dict[str, dict[str, int]]) -> str:
    steps = [cycle[0]] + [f"{b} (line {graph[a][b]} of {a.rpartition('.')[2]}.py)" for a, b in zip(cycle, cycle[1:])]
    return " -> ".join(steps)


def test_cycles_are_found_with_the_lines_that_close_them():
    graph = {"p.a": {"p.b": 3}, "p.b": {"p.c": 5, "p.a": 9}, "p.c": {"p.b": 2}, "p.d": {"p.a": 1}}
    cycles = _cycles(graph)
    assert cycles == [["p.a", "p.b", "p.a"], ["p.b", "p.c", "p.b"]]
    assert _describe(cycles[0], graph) == "p.a -> p.b (line 3 of a.py) -> p.a (line 9 of b.py)"
    assert _cycles({"p.a": {"p.b": 1}, "p.b": {}}) == []


def test_no_modules_import_each_other_in_a_cycle():
    # A cycle works only while every module of it imports the others lazily or
    # late enough; it also means neither module can be read, tested or moved
    # without the other.
    graph = _graph()
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(c, graph) for c in cycles)


# --- public names only ----------------------------------------------------------


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _dotted(node: ast.expr) -> str | None:
    """``a.b.c`` for a chain of attributes on a name, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return head and f"{head}.{node.attr}"
    return None


def _private_uses(name: str) -> list[str]:
    """Where module ``name`` takes a private name from another phongref module: ``from m import _x`` or ``m._x``.

    Names bound to phongref modules are read from the import statements
    anywhere in the file, scopes ignored (a local of the same name as an
    imported module would be counted as that module).
    """
    tree = _tree(name)
    package = name if MODULES[name].stem == "__init__" else name.rpartition(".")[0]
    bound = {}  # a local name -> the phongref module it stands for
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _is_phongref(alias.name):
                    # import a.b.c binds a (to the package a); import a.b.c as x binds x to a.b.c
                    bound[alias.asname or "phongref"] = alias.name if alias.asname else "phongref"
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, package)
            if not _is_phongref(base):
                continue
            for alias in node.names:
                if f"{base}.{alias.name}" in MODULES:
                    bound[alias.asname or alias.name] = f"{base}.{alias.name}"
                elif _private(alias.name) and base != name:
                    found.append(f"line {node.lineno}: from {base} import {alias.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            dotted = _dotted(node.value)
            head, _, rest = (dotted or "").partition(".")
            if head in bound:
                module = bound[head] + (f".{rest}" if rest else "")
                if module in MODULES and module != name:
                    found.append(f"line {node.lineno}: {module}.{node.attr}")
    return sorted(set(found), key=lambda f: (int(f.split(":")[0].split()[1]), f))


def test_private_uses_are_found_in_both_forms(tmp_path, monkeypatch):
    source = tmp_path / "user.py"
    source.write_text("from phongref.cpu_ref.mesh import _a, b, __all__\n"
                      "from phongref.cpu_ref import mesh as m, scene\n"
                      "import phongref.cpu_ref.clip\n"
                      "def f():\n"
                      "    return m._c, scene.d, phongref.cpu_ref.clip._e, scene.__name__, f._g\n")
    monkeypatch.setitem(MODULES, "phongref.cpu_ref.user", source)
    assert _private_uses("phongref.cpu_ref.user") == [
        "line 1: from phongref.cpu_ref.mesh import _a",
        "line 5: phongref.cpu_ref.clip._e",
        "line 5: phongref.cpu_ref.mesh._c",
    ]


def test_no_module_uses_another_modules_private_names():
    # A leading underscore says "not part of this module's interface": a name
    # another module needs is public, and named as such where it is defined.
    found = [f"{name}, {use}" for name in sorted(MODULES) for use in _private_uses(name)]
    assert not found, "private names used from another module:\n" + "\n".join(found)


def test_the_api_reference_documents_every_module():
    # docs/api.md is where a reader finds a module: one added without an entry there is missing
    # from the documentation site (and a removed one breaks its build).
    api = Path(__file__).resolve().parent.parent / "docs" / "api.md"
    documented = set(re.findall(r"automodule:: (\S+)", api.read_text()))
    assert sorted(set(MODULES) - documented) == []
