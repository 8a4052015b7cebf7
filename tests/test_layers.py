"""The package's layers import only the layers below them.

Bottom to top: process plumbing (runtime: errors, options, limits, threads,
signals, temporary files, numba's cache, the allocator), the scene model and
CPU reference (cpu_ref), the GL renderer
(gpu), validation (compare, check, references, report), the seed's demos,
and on top the API, the command line, the pytest plugin and the study
(phongref.study, imported only by the command line).  Every import is
read from the sources, including those deferred into functions.
"""

import ast
from pathlib import Path

import pytest

import phongref

ROOT = Path(phongref.__file__).parent
LAYERS = ["phongref.runtime", "phongref.cpu_ref", "phongref.gpu", "phongref.validate", "phongref.seed", "phongref"]


def _layer(module: str) -> int:
    """The layer of a module name: the first prefix that matches, from the bottom."""
    for rank, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return rank
    raise AssertionError(module)


def _modules() -> dict[str, Path]:
    """phongref's modules by dotted name, whichever folder each is installed from."""
    found = {}
    for package in ("phongref", "phongref.runtime", "phongref.cpu_ref", "phongref.gpu", "phongref.validate", "phongref.seed",
                    "phongref.study"):
        folder = Path(__import__(package, fromlist=["_"]).__file__).parent
        for path in folder.glob("*.py"):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            found[name] = path
    return found


def _imports(name: str, path: Path) -> list[str]:
    package = name if path.stem == "__init__" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            out.append(base)
    return [m for m in out if m == "phongref" or m.startswith("phongref.")]


MODULES = _modules()


def test_every_layer_has_modules():
    assert {_layer(name) for name in MODULES} == set(range(len(LAYERS)))


@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_module_imports_only_its_own_layer_and_the_ones_below(name):
    own = _layer(name)
    above = [m for m in _imports(name, MODULES[name]) if _layer(m) > own]
    assert not above, f"{name} imports {above} from a higher layer"


def test_validation_does_not_import_the_command_line():
    for name, path in MODULES.items():
        if name.startswith("phongref.validate"):
            assert "phongref.cli" not in _imports(name, path)


def test_only_the_command_line_imports_the_study():
    # The study (phongref.study) sits on top with the API, whose renderers it times:
    # nothing below it, nor the API itself, may depend on it.
    for name, path in MODULES.items():
        if not (name.startswith("phongref.study") or name == "phongref.cli"):
            assert not any(m.startswith("phongref.study") for m in _imports(name, path)), name
