"""The extreme-scene matrix, geometry half: camera, model and image parameters at their edges.

The cases and their measurement, shared by the test that holds both
renderers to check's rules on each (tests/test_extremes_geometry.py) and the
study that prints the README's table ("Extreme scenes: geometry",
``scripts study extremes_geometry``).  Each :class:`Case` builds its scene for
a shading model; :func:`measure` renders it on both renderers and compares.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

import phongref
from phongref.cpu_ref.scene_file import min_fov_degrees

SHADINGS = ("phong", "gouraud", "flat")
SIZE = 48
# Far from the origin: components that float64 rounds when the eye is subtracted.
DIRECTION = np.array([1.0, 0.6180339887498949, -0.41421356237309503])


def square(half=1.0, z=0.0, x=0.0):
    """A square of side 2 half in the plane z, facing +z, its centre moved by x."""
    p = np.array([[-half + x, -half, z], [half + x, -half, z], [half + x, half, z], [-half + x, half, z]])
    return phongref.mesh_from_arrays(p, [[0, 1, 2, 3]])


def dodecahedron():
    """The seed's dodecahedron mesh."""
    return phongref.load_scene({}).models[0].mesh


def scaled_dodecahedron(k):
    """The dodecahedron scaled by k."""
    m = dodecahedron()
    return phongref.mesh_from_arrays(m.positions * k, m.indices, offsets=m.offsets)


def with_meshes(scene, *meshes):
    """The scene with its models' meshes replaced, in order."""
    models = tuple(dataclasses.replace(model, mesh=mesh) for model, mesh in zip(scene.models, meshes))
    return dataclasses.replace(scene, models=models)


def scene_doc(width=SIZE, height=SIZE, **sections):
    """A scene document of that size with those sections."""
    doc = {"image": {"width": width, "height": height}}
    doc.update(sections)
    return doc


@dataclass(frozen=True)
class Case:
    """One extreme scene: its name in the table, its scene for a shading model, the models it applies to."""

    name: str
    build: Callable[[str], phongref.Scene]  # shading model -> scene
    shadings: tuple[str, ...] = SHADINGS


def load(doc, shading, **extra_shading):
    """The document's scene with that shading model (and more ``[shading]`` keys)."""
    doc = dict(doc)
    doc["shading"] = {"model": shading, **doc.get("shading", {}), **extra_shading}
    return phongref.load_scene(doc)


def far_scene(d, relative):
    """The seed's scene moved d along DIRECTION (model, camera and light), camera-relative or not."""
    o = d * DIRECTION

    def build(shading):
        return load(scene_doc(camera={"vrp": list(o + [0, 0, 1]), "relative": relative},
                          model={"translate": list(o)},
                          lights={"points": [{"position": list(o + [0, 0, 20])}]}), shading)
    return build


def scaled_scene(k):
    """The seed's scene with model, camera and light scaled by k."""
    def build(shading):
        scene = load(scene_doc(camera={"vrp": [0, 0, k], "cop": 5 * k},
                           lights={"points": [{"position": [0, 0, 20 * k]}]}), shading)
        return with_meshes(scene, scaled_dodecahedron(k))
    return build


def mesh_scene(mesh, width=SIZE, height=SIZE, **sections):
    """The scene of ``scene_doc(width, height, **sections)`` with the mesh ``mesh()`` made."""
    def build(shading):
        return with_meshes(load(scene_doc(width, height, **sections), shading), mesh())
    return build


def fan(n, radius=1.0):
    """A disc of n sliver triangles around its centre, facing +z."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([radius * np.cos(t), radius * np.sin(t), 0 * t], 1)])
    tri = [[0, 1 + i, 1 + (i + 1) % n] for i in range(n)]
    return phongref.mesh_from_arrays(p, tri)


def needle():
    """One triangle 2.8 long and 0.02 (half a pixel) wide at its base: thinner than a pixel, across the frame."""
    return phongref.mesh_from_arrays(np.array([[-1.2, -1.0, 0.0], [1.2, 1.0, 0.0], [1.2, 1.02, 0.0]]),
                                     [[0, 1, 2]])


def coplanar_squares(first_kd, second_kd):
    """Two overlapping squares in one plane, the first drawn first, with those Kd."""
    def build(shading):
        doc = scene_doc(models=[{"mesh": "cube", "material": {"kd": first_kd}},
                           {"mesh": "cube", "material": {"kd": second_kd}}])
        return with_meshes(load(doc, shading), square(0.8, x=-0.3), square(0.8, x=0.3))
    return build


CASES = [
    Case("near/far 1e-5, standard", lambda s: load(scene_doc(camera={"near": 1e-4, "far": 10.0}), s)),
    Case("near/far 1e-7, reversed",
         lambda s: load(scene_doc(camera={"near": 1e-6, "far": 10.0, "depth": "reversed"}), s)),
    Case("near/far 1e-7, reversed, back faces drawn",
         lambda s: load(scene_doc(camera={"near": 1e-6, "far": 10.0, "depth": "reversed"}, shading={"cull": False}),
                        s)),
    Case("fov just above the float32 limit (128 px)",
         lambda s: load(scene_doc(128, 128, camera={"fov": 1.01 * min_fov_degrees(128)}), s)),
    Case("fov 0.016 (zoomed highlight)", lambda s: load(scene_doc(camera={"fov": 0.016}), s)),
    Case("fov 90", lambda s: load(scene_doc(camera={"fov": 90.0}), s)),
    Case("fov 179.9, eye inside, back faces drawn",
         lambda s: load(scene_doc(camera={"fov": 179.9, "vrp": [0.013, 0.021, 0.034], "cop": 0.0},
                              lights={"points": [{"position": [0.1, 0.2, 0.3]}]}, shading={"cull": False}), s)),
    Case("model at 1e8, camera-relative", far_scene(1e8, True)),
    Case("tiny model (1e-6)", scaled_scene(1e-6)),
    Case("huge model (1e6)", scaled_scene(1e6)),
    Case("sub-pixel triangles (icosphere:5, 32 px)",
         lambda s: load(scene_doc(32, 32, model={"mesh": "icosphere:5"}), s)),
    Case("4096 sliver triangles (fan)", mesh_scene(lambda: fan(4096), 64, 64)),
    Case("needle thinner than a pixel", mesh_scene(needle, 64, 64)),
    Case("coplanar overlapping squares", coplanar_squares(0.5, 0.1)),
    Case("coplanar overlapping squares, swapped", coplanar_squares(0.1, 0.5)),
    Case("image 1x1", mesh_scene(lambda: square(), 1, 1)),
    Case("image 1x4096", lambda s: load(scene_doc(1, 4096), s)),
    Case("image 4096x1 (fov 0.0073: the model across the row)",
         lambda s: load(scene_doc(4096, 1, camera={"fov": 0.0073}), s)),
    Case("image 4096x4096", lambda s: load(scene_doc(4096, 4096), s), shadings=("gouraud",)),
]


@dataclass
class Measured:
    """Both renderers' images of a scene and check's comparison of them."""

    gpu: phongref.Image
    cpu: phongref.Image
    result: object  # phongref.compare's Comparison

    @property
    def edge_mismatches(self) -> int:
        return int(np.sum((self.gpu.coverage != self.cpu.coverage) & self.cpu.edges))

    @property
    def bound(self) -> str:
        return self.result.rule


def measure(scene) -> Measured:
    """Render the scene on both renderers (the CPU reference in float64) and compare."""
    gpu = phongref.render(scene, "gpu")
    cpu = phongref.render(scene, "cpu")
    return Measured(gpu, cpu, phongref.compare(gpu, cpu))


def long_spans(shading):
    """A square wider than an 8192x2 frame: every span is 8192 pixels; the light
    off-centre so that intensity varies along them."""
    scene = load(scene_doc(8192, 2, camera={"fov": 0.0073 / 2}, lights={"points": [{"position": [1.5, 0.3, 1.0]}]}),
                 shading)
    return with_meshes(scene, square(2.0))
