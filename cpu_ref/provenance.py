"""Provenance: what every EXR phongref writes says about where its pixels came from.

String metadata in the file's header (OpenImageIO attributes, EXR string
attributes), read back with ``oiiotool --info -v`` or
``ImageInput.open(path).spec().getattribute(name)``:

``phongref:version``        ``phongref.__version__`` of the writer
``phongref:renderer``       GL_RENDERER for GPU frames, ``CPU_RENDERER`` for the CPU reference
``phongref:scene_sha256``   SHA-256 of the scene's canonical form (:func:`scene_canonical`)
``phongref:shader_sha256``  SHA-256 of the GLSL sources the GPU compiled, defines and
                            includes expanded (``gpu.programs.shader_digest``); GPU frames only
``phongref:cpu_options``    the CPU reference's switches, ``primitive/precision/evaluation``;
                            CPU frames only
``phongref:image``          what the file holds when it is not a frame: ``|gpu - cpu|``,
                            ``|gpu - reference|``
``phongref:checked_against`` a stored reference: ``cpu reference`` when the GPU frame was
                            written because it agreed with the CPU reference, ``none (gpu frame
                            stored without a CPU check)`` when written with ``--no-cpu`` /
                            ``cpu=False``
``Software``                ``phongref <version>``

The canonical form of a scene is its fields as JSON (keys sorted, floats in
Python's shortest round-trip form), without ``source`` (where it was read
from), with each loaded mesh replaced by the SHA-256 of its arrays, each
OBJ path not yet loaded by the SHA-256 of the file's bytes and a user shading
model's ``file.py:Class`` by the SHA-256 of the file and the class name: the
same scene gives the same digest wherever its files lie, and an edited OBJ or
model file gives another.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import weakref
from pathlib import Path
from typing import Any

import numpy as np

from .scene import MODEL_SPEC, Scene

PREFIX = "phongref:"
CPU_RENDERER = "phongref CPU reference"
CHECKED_AGAINST = PREFIX + "checked_against"
CHECKED_BY_CPU, NOT_CHECKED = "cpu reference", "none (gpu frame stored without a CPU check)"


def mesh_digest(mesh) -> str:
    """``mesh sha256:<hex>`` of a loaded Mesh's arrays (not its name or path), computed once per
    Mesh: meshes are immutable, and check digests a case's scene twice (icosphere:8 is 145 MiB)."""
    known = _MESH_DIGESTS.get(mesh)
    if known is None:
        digest = hashlib.sha256()
        for name in ("positions", "indices", "offsets", "corner_normals"):
            array = np.ascontiguousarray(getattr(mesh, name))
            digest.update(f"{name} {array.dtype.str} {array.shape}".encode())
            digest.update(array.tobytes())
        known = _MESH_DIGESTS[mesh] = "mesh sha256:" + digest.hexdigest()
    return known


_MESH_DIGESTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _canonical(value: Any, key: str | None = None) -> Any:
    if isinstance(value, dict):
        return {k: _canonical(v, k) for k, v in value.items() if k != "source"}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if key == "model" and isinstance(value, str) and MODEL_SPEC.match(value):
        match = MODEL_SPEC.match(value)
        try:
            return f"model sha256:{hashlib.sha256(Path(match['path']).read_bytes()).hexdigest()}:{match['cls']}"
        except OSError:
            return value
    if key == "mesh" and isinstance(value, str) and value.lower().endswith(".obj"):
        try:
            return "obj sha256:" + hashlib.sha256(Path(value).read_bytes()).hexdigest()
        except OSError:
            return value
    return value


def scene_canonical(scene: Scene) -> str:
    """The scene as canonical JSON (see the module docstring)."""
    # Loaded meshes become their digests first: asdict would copy their arrays.
    models = tuple(dataclasses.replace(m, mesh=mesh_digest(m.mesh)) if not isinstance(m.mesh, str) else m
                   for m in scene.models)
    return json.dumps(_canonical(dataclasses.asdict(dataclasses.replace(scene, models=models))), sort_keys=True,
                      separators=(",", ":"), allow_nan=False)


def scene_digest(scene: Scene) -> str:
    """SHA-256 (hex) of :func:`scene_canonical`."""
    return hashlib.sha256(scene_canonical(scene).encode("utf-8")).hexdigest()


@functools.cache
def installed_version() -> str:
    """The installed distribution's version (phongref.__version__ is its source); read once per
    process: reading a distribution's metadata takes milliseconds, twice per checked case."""
    return importlib.metadata.version("phongref")


def attributes(scene: Scene, renderer: str, *, shader_sha256: str | None = None,
               cpu_options: str | None = None, image: str | None = None) -> dict[str, str]:
    """The metadata of a file made from ``scene`` (see the module docstring for the names)."""
    __version__ = installed_version()
    attrs = {"Software": f"phongref {__version__}", PREFIX + "version": __version__,
             PREFIX + "renderer": renderer, PREFIX + "scene_sha256": scene_digest(scene)}
    for name, value in (("shader_sha256", shader_sha256), ("cpu_options", cpu_options), ("image", image)):
        if value is not None:
            attrs[PREFIX + name] = value
    return attrs


def cpu_attributes(scene: Scene, options) -> dict[str, str]:
    """The metadata of a CPU reference frame rendered with ``options`` (a pipeline.CpuOptions)."""
    return attributes(scene, CPU_RENDERER,
                      cpu_options=f"{options.primitive}/{options.precision}/{options.evaluation}")


def reference_attributes(gpu: dict[str, str], checked: bool) -> dict[str, str]:
    """The metadata of a GPU frame stored as a reference: says whether the CPU reference vouched for it."""
    return {**gpu, CHECKED_AGAINST: CHECKED_BY_CPU if checked else NOT_CHECKED}


def difference_attributes(of: dict[str, str], image: str) -> dict[str, str]:
    """The metadata of a difference image computed from a frame with metadata ``of``."""
    return {**of, PREFIX + "image": image}
