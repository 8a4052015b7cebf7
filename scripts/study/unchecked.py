"""Rendering with the float32 refusals off, for the scripts that measure what they prevent.

The refusals (``phongref.cpu_ref.representable`` and the fov limit) keep users
from scenes float32 renders wrong; the measurement scripts render those scenes
anyway to show the "before", and mark each such cell.
"""

from __future__ import annotations

import contextlib
from unittest import mock

import phongref
from phongref.cpu_ref import pipeline, transforms
from phongref.runtime.errors import InputError


@contextlib.contextmanager
def refusals_off():
    """The float32 refusals off, to measure what they prevent: the representability check
    (``PreparedScene.require_float32``) and the fov limit the transforms hold a scene to
    (``require_resolvable_pixels``; the loader's is left on)."""
    with mock.patch.object(pipeline.PreparedScene, "require_float32", lambda self: None), \
            mock.patch.object(transforms, "require_resolvable_pixels", lambda *args: None):
        yield


def refused(scene) -> bool:
    """Whether a float32 renderer refuses the scene."""
    try:
        pipeline.prepare(scene).require_float32()
    except InputError:
        return True
    return False


def render(scene, backend: str, **options) -> tuple[phongref.Image, bool]:
    """The image as rendered with the refusals off, and whether this backend refuses the scene."""
    float32 = backend == "gpu" or options.get("precision") == "float32"
    refuses = float32 and refused(scene)
    with refusals_off():
        return phongref.render(scene, backend, **options), refuses
