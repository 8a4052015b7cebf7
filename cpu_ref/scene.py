"""The scene model shared by both renderers: its dataclasses and their defaults.

A scene file names only what differs from the defaults, which are the seed's
(Cornell MEng '96, "Phong Shading and Gouraud Shading"): camera at VRP
(0, 0, 1) with COP 5 behind it, so the eye is at (0, 0, 6); Ka 0.2, Kd 0.5,
Ks 0.5; one point light at (0, 0, 20).  Every field's default lives in its
dataclass; the loader (:mod:`.scene_file`) only overrides what the file gives.
"""

from __future__ import annotations

import dataclasses
import numbers
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..runtime import limits

if TYPE_CHECKING:  # the meshes' modules load numpy: only named here, so that --help never loads them
    from .mesh_type import Mesh
    from .normals import Normals

Vec3 = tuple[float, float, float]
# A coefficient or intensity: a scalar (grey: the same value in R, G and B) or
# an RGB triple.  Scalars stay floats, so grey scenes are exactly as before.
Colour = float | tuple[float, float, float]

SHADING_MODELS = ("phong", "gouraud", "flat")
# A user shading model: "path/to/toon.py:Toon", the path relative to the scene file
# (cpu_ref.programs loads it); once loaded, the path is absolute.
MODEL_SPEC = re.compile(r"^(?P<path>.+\.py):(?P<cls>[A-Za-z_]\w*)$")
# Set by the renderer or from the scene: a scene may not give them again.
BUILTIN_UNIFORMS = ("u_model", "u_normal_matrix", "u_view_projection", "u_eye", "u_light_position", "u_light_ip",
                    "u_Ia", "u_Ka", "u_Kd", "u_Ks", "u_n")
BUILTIN_DEFINES = ("NUM_LIGHTS", "INTERP", "SPECULAR_BLINN", "SPECULAR_NAIVE",
                   "NO_DIFFUSE", "NO_SPECULAR", "AMBIENT_ONLY")
INTERPOLATIONS = ("perspective", "screen")
SPECULARS = ("phong", "blinn")
DEPTH_MODES = ("standard", "reversed")
SPECULAR_EVALS = ("stable", "naive")  # exp(n log(1 - d)), d = |R - V|^2 / 2 | the seed's pow(R.V, n)


@dataclass(frozen=True)
class Image:
    """The frame's size in pixels; each of width and height 1 to MAX_IMAGE_SIZE, however it is set."""

    width: int = 512
    height: int = 512

    def __post_init__(self) -> None:
        # Every way a size arrives (scene file, --size, render(size=), the fixture's image=) ends here.
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, numbers.Integral) and not isinstance(value, (bool, int)):
                object.__setattr__(self, name, int(value))  # numpy integers
        limits.check_image_size(self.width, self.height)


@dataclass(frozen=True)
class Camera:
    vrp: Vec3 = (0.0, 0.0, 1.0)  # view reference point (world)
    vpn: Vec3 = (0.0, 0.0, -1.0)  # view plane normal = viewing direction
    vup: Vec3 = (0.0, 1.0, 0.0)  # up hint; need not be perpendicular to vpn
    cop: float = 5.0  # eye = vrp - cop * normalize(vpn)
    fov: float = 30.0  # vertical field of view, degrees
    near: float | None = None  # None: fitted to the scene's bounds
    far: float | None = None
    # "standard": NDC depth in [-1, 1], window depth 0 at near, 1 at far, tested LESS
    # against 1; "reversed": clip depth in [0, w] (glClipControl GL_ZERO_TO_ONE),
    # 1 at near, 0 at far, tested GREATER against 0 (the frame's Z is still reported
    # in the standard convention, see transforms.standard_depth)
    depth: str = "standard"
    # True: the eye is subtracted in float64 from the model matrices, lights and
    # eye before anything reaches float32, so far from the origin the programs
    # see small numbers (camera-relative rendering)
    relative: bool = False


@dataclass(frozen=True)
class Model:
    """One mesh placed in the scene, with its own normals rule and material.

    mesh : a built-in name, an .obj path, or a Mesh (used as it is); the
        loader puts the loaded Mesh here.
    normals : "averaged" | "face" | a crease angle in degrees (see
        ``normals.corner_normals``); applied when the mesh is loaded by name.
    material : Material fields (ka, kd, ks, n) that override the scene's
        [material] for this model; the others are the scene's.
    """

    mesh: str | Mesh = "dodecahedron"  # built-in name or .obj path (absolute once resolved), or a Mesh
    rotate: Vec3 = (0.0, 0.0, 0.0)  # degrees about X, then Y, then Z
    translate: Vec3 = (0.0, 0.0, 0.0)  # applied after the rotation
    normals: Normals = "averaged"
    material: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Material:
    ka: Colour = 0.2  # each of ka, kd, ks: a scalar (grey) or (r, g, b)
    kd: Colour = 0.5
    ks: Colour = 0.5
    n: float = 100.0  # specular exponent


@dataclass(frozen=True)
class PointLight:
    position: Vec3 = (0.0, 0.0, 20.0)  # world
    ip: Colour = 1.0  # scalar (grey) or (r, g, b)


@dataclass(frozen=True)
class Lights:
    ia: Colour = 1.0  # ambient intensity: scalar (grey) or (r, g, b)
    points: tuple[PointLight, ...] = (PointLight(),)


@dataclass(frozen=True)
class Shading:
    model: str = "phong"  # "phong" | "gouraud" | "flat" | "path/to/model.py:Class" (absolute once loaded)
    interpolation: str = "perspective"  # "perspective" (smooth) | "screen" (noperspective)
    specular: str = "phong"  # "phong": (R.V)^n | "blinn": (N.H)^n
    specular_eval: str = "stable"  # "stable": no cancellation in 1 - R.V | "naive": the seed's pow(R.V, n)
    cull: bool = True  # back faces removed


@dataclass(frozen=True)
class Scene:
    image: Image = field(default_factory=Image)
    camera: Camera = field(default_factory=Camera)
    models: tuple[Model, ...] = (Model(),)  # drawn in this order into one frame
    material: Material = field(default_factory=Material)  # every model's, unless it overrides keys
    lights: Lights = field(default_factory=Lights)
    shading: Shading = field(default_factory=Shading)
    # The shading model's own uniforms ([uniforms], -u): (name, value) pairs, value a
    # number, a bool or a tuple of numbers; typed by the program's declarations.
    uniforms: tuple[tuple[str, Any], ...] = ()
    # Program defines ([defines], -D): (NAME, value) pairs, inserted after the scene's.
    defines: tuple[tuple[str, str], ...] = ()
    source: str = "<defaults>"  # where the scene came from, for messages

    @property
    def model(self) -> Model:
        """The scene's only model (a scene of several models has no single one)."""
        if len(self.models) != 1:
            raise ValueError(f"{self.source}: the scene has {len(self.models)} models; use Scene.models")
        return self.models[0]

    def material_of(self, model: Model) -> Material:
        """A model's material: the scene's, with the keys the model gives replaced."""
        return dataclasses.replace(self.material, **model.material) if model.material else self.material

    def with_overrides(self, **sections: dict[str, Any]) -> "Scene":
        """A copy with fields of the named sections replaced, e.g. ``shading={"model": "flat"}``.

        ``model={...}`` replaces fields of the only model of a one-model scene;
        ``uniforms={...}`` and ``defines={...}`` add to or replace the scene's pairs.
        """
        changes = {
            name: dataclasses.replace(getattr(self, name), **values)
            for name, values in sections.items()
            if values and name not in ("model", "uniforms", "defines")
        }
        for name in ("uniforms", "defines"):
            if sections.get(name):
                changes[name] = tuple({**dict(getattr(self, name)), **dict(sections[name])}.items())
        if sections.get("model"):
            changes["models"] = (dataclasses.replace(self.model, **sections["model"]),)
        return dataclasses.replace(self, **changes)


def is_grey(c: Colour) -> bool:
    """A scalar, or a triple with equal components: the same value in R, G and B."""
    return not isinstance(c, tuple) or c[0] == c[1] == c[2]


def rgb(c: Colour) -> Vec3:
    """A colour as (r, g, b); a scalar in all three."""
    return c if isinstance(c, tuple) else (c, c, c)
