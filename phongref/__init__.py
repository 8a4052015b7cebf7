"""phongref: GLSL Gouraud and Phong shading checked pixel by pixel against a CPU reference.

::

    import phongref

    scene = phongref.load_scene("seed.toml")
    result = phongref.compare(phongref.render(scene, "gpu"), phongref.render(scene, "cpu"))

The names below load on first use, so ``import phongref`` (which pytest does
for the plugin in every run) loads neither numpy, numba nor GL.

Subpackages, bottom to top: :mod:`phongref.cpu_ref` (the scene model and the
CPU reference), :mod:`phongref.gpu` (the GL renderer), :mod:`phongref.shaders`
(GLSL), :mod:`phongref.validate` (comparison, check, references, report),
:mod:`phongref.seed` (the seed's demos); on top the API (:mod:`phongref.api`),
the command line (:mod:`phongref.cli`) and the pytest plugin.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

__all__ = [
    "__version__",
    "Comparison",
    "Image",
    "InputError",
    "Mesh",
    "Scene",
    "compare",
    "load_scene",
    "mesh_from_arrays",
    "mesh_from_trimesh",
    "render",
]

_LAZY = {
    "Comparison": "phongref.validate.compare",
    "Image": "phongref.api",
    "InputError": "phongref.runtime.errors",
    "Mesh": "phongref.cpu_ref.mesh_type",
    "Scene": "phongref.cpu_ref.scene",
    "compare": "phongref.api",
    "load_scene": "phongref.api",
    "mesh_from_arrays": "phongref.api",
    "mesh_from_trimesh": "phongref.api",
    "render": "phongref.api",
}

if TYPE_CHECKING:
    from phongref.api import Image, compare, load_scene, mesh_from_arrays, mesh_from_trimesh, render
    from phongref.runtime.errors import InputError
    from phongref.cpu_ref.mesh_type import Mesh
    from phongref.cpu_ref.scene import Scene
    from phongref.validate.compare import Comparison


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'phongref' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
