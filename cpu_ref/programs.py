"""Shading models as programs: a vertex stage and a fragment stage over batches.

A shading model is a pair of twins: one GLSL program (a vertex and a fragment
file, the interface documented in :mod:`phongref.gpu.programs`) and a
:class:`Program` subclass that computes the same thing on the CPU.  The
built-in phong, gouraud and flat models are defined this way, and so is a
user's model, loaded from ``file.py:Class`` (:func:`program_class`).

A program class declares, as class attributes, with the GLSL names:

- ``vertex_shader``, ``fragment_shader``: its GLSL files, looked up next to the
  module that defines the class, then in ``shaders/`` (so a user model may use
  ``"phong.vert"``); left out, ``<module>.vert`` and ``<module>.frag`` next to it;
- ``attributes``: the vertex attributes it reads (``in_position``, ``in_normal``,
  ``in_face_center``);
- ``varyings``: the :class:`Varying`\\ s its vertex stage writes and its
  fragment stage reads, with their interpolation qualifier (``flat``, else the
  scene's ``smooth`` or ``noperspective``, GLSL's ``INTERP``);
- ``uniforms``: its own uniforms beyond the renderer's, ``{name: GLSL type}``
  (``float``, ``int``, ``bool``, ``vec2``, ``vec3``, ``vec4``), given by the
  scene's ``[uniforms]`` or ``-u``;

and two stages over whole batches (numpy, numba optional):
``vertex(attrs, u) -> (gl_Position (C, 4), {varying: (C, size)})`` and
``fragment(varyings, u) -> colour (N, channels)``; optionally a third,
``bound(varyings, u, colour) -> (N, 3)``, the twin's declared float32 error
per fragment (see :meth:`Program.bound`).  ``u`` is the
:class:`Uniforms`: the transforms, ``u.lighting`` and the model's own uniforms
as attributes (``u.u_bands``), each in the frame's precision;
``self.defines`` holds every define the GLSL program is compiled with (the
renderer's, listed in :mod:`phongref.gpu.programs`, then the scene's and
``-D``'s), as strings; a twin may read them as its GLSL does (``Phong``
interpolates no normal under ``AMBIENT_ONLY``).  :func:`intensity` skips the
zero terms by itself, from the lighting uniforms.

Colour: the GLSL programs' colours are ``vec3`` (R, G, B).  A built-in
program (``grey = True``) built for a grey scene (``channels = 1``, see
``LightingUniforms.channels``) carries R alone through the rasterizer and its
fragment stage returns one channel, which the pipeline replicates into G and
B; a user program always gets ``channels = 3``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import sys
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..runtime.errors import InputError
from . import rounding
from .lighting import LightingUniforms, intensity, intensity_and_bound, interpolated_normal, normalize
from .scene import MODEL_SPEC, SHADING_MODELS, Scene

# GLSL types a user uniform may have: (components, scalar kind).
UNIFORM_TYPES = {"float": (1, "float"), "int": (1, "int"), "bool": (1, "bool"),
                 "vec2": (2, "float"), "vec3": (3, "float"), "vec4": (4, "float")}
INTERPOLATION_QUALIFIERS = {"perspective": "smooth", "screen": "noperspective"}


@dataclass(frozen=True)
class Varying:
    """A vertex output / fragment input: its name, component count and qualifier.

    colour : bool   an R, G, B value (``vec3`` in GLSL): one component on the
                    CPU for a grey scene of a built-in program
    """

    name: str
    size: int
    flat: bool = False  # GLSL `flat`; otherwise interpolated per the scene's mode
    colour: bool = False

    def sized(self, channels: int) -> "Varying":
        """This varying as a frame of ``channels`` colour channels carries it."""
        return dataclasses.replace(self, size=channels) if self.colour else self

    def qualifier(self, interpolation: str) -> str:
        """Its GLSL interpolation qualifier for a scene's ``interpolation``."""
        return "flat" if self.flat else INTERPOLATION_QUALIFIERS[interpolation]


@dataclass(frozen=True)
class Uniforms:
    """Transform and lighting uniforms, already in the program's precision.

    u_model : (4, 4)            object -> world
    u_normal_matrix : (3, 3)    object normals -> world normals
    u_view_projection : (4, 4)  world -> clip
    lighting : LightingUniforms
    values : {name: value}      the model's own uniforms (readable as attributes, ``u.u_bands``):
                                float and vecN in the frame's dtype, int as np.int32, bool
    """

    u_model: np.ndarray
    u_normal_matrix: np.ndarray
    u_view_projection: np.ndarray
    lighting: LightingUniforms
    values: Mapping[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "values":  # copy and pickle look these up before the fields exist
            raise AttributeError(name)
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(f"no uniform {name}") from None


def _transform(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(4, 4) matrix applied to (C, 3) points, w = 1; returns (C, 3), the x, y, z of the result."""
    out = p @ m[:3, :3].T
    out += m[:3, 3]  # in place: the same sums, one temporary fewer
    return out


def world(attrs: dict[str, np.ndarray], u: Uniforms, position: str = "in_position"):
    """World position (C, 3) and unit world normal (C, 3), as every vertex shader starts."""
    P = _transform(u.u_model, attrs[position])
    N = normalize(attrs["in_normal"] @ u.u_normal_matrix.T)
    return P, N


def clip_position(attrs: dict[str, np.ndarray], u: Uniforms, world_position: np.ndarray | None = None) -> np.ndarray:
    """gl_Position = u_view_projection * (u_model * in_position); returns (C, 4).

    world_position : (C, 3), optional   u_model * in_position when the caller has it
                                        already (:func:`world`'s P): not computed again
    """
    p = _transform(u.u_model, attrs["in_position"]) if world_position is None else world_position
    out = p @ u.u_view_projection[:, :3].T
    out += u.u_view_projection[:, 3]
    return out


class Program:
    """A shading model's CPU twin: declarations and two stages (see the module docstring).

    An instance is built per frame for its channels and defines:
    ``vertex_outputs`` and ``fragment_inputs`` are ``varyings`` sized for them.

    A twin declares the error float32 rounding on a GLSL-conformant GPU may
    cause in its shader by :meth:`bound`, per fragment; one that does not
    declares none and its frames are held to the comparison's floor alone,
    never to an allowance worked out from scene keys it may not read.  A
    bound that needs values from the vertex stage (a vertex-lit model's
    vertex bounds, to be interpolated) names them in ``bound_varyings``:
    CPU-only varyings, not part of the GLSL interface, which the vertex stage
    writes (and the fragment stage gets) only when the frame's bound is asked
    for (``self.bounded``, set by :meth:`carry_bound`), so that plain frames
    pay nothing for them.
    """

    name: str = ""
    vertex_shader: str | None = None
    fragment_shader: str | None = None
    attributes: tuple[str, ...] = ("in_position", "in_normal")
    varyings: tuple[Varying, ...] = ()
    uniforms: Mapping[str, str] = {}
    grey: bool = False  # True: computes one channel for a grey scene (the built-ins)
    source: str = ""  # the file the class comes from (set by program_class), for messages
    bound_varyings: tuple[Varying, ...] = ()  # CPU-only, written when self.bounded
    bounded: bool = False  # the frame asks for the bound: the vertex stage writes bound_varyings

    def __init__(self, channels: int = 3, defines: Mapping[str, str] | None = None) -> None:
        self.channels = channels if self.grey else 3
        self.defines = dict(defines or {})
        self.vertex_outputs = self.fragment_inputs = tuple(v.sized(self.channels) for v in self.varyings)

    def carry_bound(self) -> None:
        """Prepare a frame that computes the bound: ``bounded`` True, and ``bound_varyings``
        carried from the vertex stage to the fragment stage after the declared varyings."""
        self.bounded = True
        extra = tuple(v.sized(self.channels) for v in self.bound_varyings)
        self.vertex_outputs = (*self.vertex_outputs, *extra)
        self.fragment_inputs = (*self.fragment_inputs, *extra)

    def vertex(self, attrs: dict[str, np.ndarray], u: Uniforms):
        """Returns gl_Position (C, 4) and {varying name: (C, size)}."""
        raise NotImplementedError

    def fragment(self, varyings: dict[str, np.ndarray], u: Uniforms) -> np.ndarray:
        """Returns the colour (N, C) of N fragments from their varyings (N, size); C = self.channels."""
        raise NotImplementedError

    def bound(self, varyings: dict[str, np.ndarray], u: Uniforms, colour: np.ndarray) -> np.ndarray:
        """The bound (N, 3), >= 0, on |GPU colour - exact colour| that float32 rounding in this
        model's GLSL can cause at each of N fragments, R, G, B; ``colour`` is what
        :meth:`fragment` returned for them.

        The default declares nothing: zeros, so the comparison's floor alone applies.  A
        twin whose model amplifies rounding (a sharp exponent, a 1/m^2 roughness) declares
        it from the blocks of :mod:`phongref.cpu_ref.rounding` (directions, dots, powers
        with their amplification); docs/shading-models.md has the Cook-Torrance case.  A
        grey built-in (``channels == 1``) may return (N, 1), replicated into R, G, B.
        """
        return np.zeros((len(colour), 3))

    @property
    def declares_bound(self) -> bool:
        """Whether the class declares its error (overrides :meth:`bound`): then the pipeline
        adds what the rounding of the vertices' window positions does to interpolated values."""
        return type(self).bound is not Program.bound


class Gouraud(Program):
    """Vertex-lit: the equation at each vertex, the colour (C channels) interpolated."""

    name = "gouraud"
    vertex_shader, fragment_shader = "gouraud.vert", "gouraud.frag"
    varyings = (Varying("v_intensity", 3, colour=True),)
    bound_varyings = (Varying("v_intensity_bound", 3, colour=True),)
    grey = True

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        if not self.bounded:
            return clip_position(attrs, u, P), {"v_intensity": intensity(P, N, u.lighting)}
        I, B = intensity_and_bound(P, N, u.lighting, rounding.VERTEX_POSITION, rounding.VERTEX_NORMAL)
        # Interpolated with the intensity (weights >= 0 inside a triangle bound the interpolated
        # error by the interpolated bound), with the interpolation's own rounding of |I|.
        return clip_position(attrs, u, P), {"v_intensity": I,
                                            "v_intensity_bound": B + rounding.PLANE * np.abs(I)}

    def fragment(self, varyings, u):
        return varyings["v_intensity"]

    def bound(self, varyings, u, colour):
        """The vertices' bounds, interpolated (their interpolation's rounding included).

        At an edge fragment (a pixel centre just outside the triangle, which a GPU that
        snaps the corners differently may hand to it) the interpolation extrapolates, and
        a steep bound can go a little below 0 there: it is 0 at least (the comparison
        takes the larger of a fragment's bound and the bounds of the pixels around it)."""
        return np.maximum(varyings["v_intensity_bound"], 0.0)


class Phong(Program):
    """Fragment-lit: position and normal interpolated, normal renormalized, equation per pixel."""

    name = "phong"
    vertex_shader, fragment_shader = "phong.vert", "phong.frag"
    varyings = (Varying("v_position", 3), Varying("v_normal", 3))
    grey = True

    def __init__(self, channels: int = 3, defines: Mapping[str, str] | None = None) -> None:
        super().__init__(channels, defines)
        # AMBIENT_ONLY: phong.frag does not read v_normal, so it is not interpolated.
        self.ambient_only = "AMBIENT_ONLY" in self.defines
        if self.ambient_only:
            self.vertex_outputs = self.fragment_inputs = tuple(
                v for v in self.vertex_outputs if v.name != "v_normal")

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        return clip_position(attrs, u, P), {"v_position": P, "v_normal": N}

    def fragment(self, varyings, u):
        P = varyings["v_position"]
        if self.ambient_only:
            return intensity(P, np.zeros(P.shape, P.dtype), u.lighting)  # as phong.frag: the normal is not read
        # Interpolation shortens normals: made unit again inside the kernel, as
        # interpolated_normal does; (0, 0, 0) if they cancel.
        return intensity(P, varyings["v_normal"], u.lighting, renormalize=True)

    def bound(self, varyings, u, colour):
        """Per pixel, at the interpolated P and N, with their interpolation's rounding: P's
        relative to its magnitude, N's over its interpolated length."""
        P = varyings["v_position"]
        position = rounding.VERTEX_POSITION + rounding.PLANE
        if self.ambient_only:
            return intensity_and_bound(P, np.zeros(P.shape, P.dtype), u.lighting, position, 0.0)[1]
        normal = rounding.VERTEX_NORMAL + rounding.SQRT3 * rounding.PLANE
        return intensity_and_bound(P, varyings["v_normal"], u.lighting, position, normal, renormalize=True)[1]


class Flat(Program):
    """Once per polygon: at the average of its vertices, with its Newell normal."""

    name = "flat"
    vertex_shader, fragment_shader = "flat.vert", "flat.frag"
    attributes = ("in_position", "in_normal", "in_face_center")
    varyings = (Varying("v_intensity", 3, flat=True, colour=True),)
    bound_varyings = (Varying("v_intensity_bound", 3, flat=True, colour=True),)
    grey = True

    def vertex(self, attrs, u):
        P, N = world(attrs, u, position="in_face_center")
        if not self.bounded:
            return clip_position(attrs, u), {"v_intensity": intensity(P, N, u.lighting)}
        I, B = intensity_and_bound(P, N, u.lighting, rounding.VERTEX_POSITION, rounding.VERTEX_NORMAL)
        return clip_position(attrs, u), {"v_intensity": I, "v_intensity_bound": B}

    def fragment(self, varyings, u):
        return varyings["v_intensity"]

    def bound(self, varyings, u, colour):
        """The face's bound."""
        return varyings["v_intensity_bound"]


PROGRAMS: dict[str, type[Program]] = {"phong": Phong, "gouraud": Gouraud, "flat": Flat}
assert tuple(sorted(PROGRAMS)) == tuple(sorted(SHADING_MODELS))

# User model classes by (file, class, the file's mtime and size): a file saved
# again is imported again, an unchanged one once per process.
_LOADED: dict[tuple[str, str, int, int], type[Program]] = {}


def program_class(model: str) -> type[Program]:
    """The Program class of a shading model: a built-in name, or ``/abs/file.py:Class``.

    Raises
    ------
    InputError
        The file does not exist or does not import (the error and its line),
        it has no such class, the class is not a Program, lacks a stage or
        declares something malformed.
    """
    if model in PROGRAMS:
        return PROGRAMS[model]
    match = MODEL_SPEC.match(model)
    if match is None:
        raise InputError(f"shading model {model!r}: expected one of {', '.join(PROGRAMS)} or 'file.py:Class'")
    path, name = Path(match["path"]), match["cls"]
    try:
        stat = path.stat()
    except OSError:
        raise InputError(f"{path}: model file does not exist") from None
    key = (str(path), name, stat.st_mtime_ns, stat.st_size)
    if key not in _LOADED:
        cls = _checked_class(_import(path), name, path)
        for old in [k for k in _LOADED if k[:2] == key[:2]]:  # an earlier save of the file
            del _LOADED[old]
        _LOADED[key] = cls
    return _LOADED[key]


def _import(path: Path):
    """Import a model file as a module of its own (named after its path, so two files
    of the same name do not collide), without leaving it in sys.modules."""
    module_name = "phongref_user_model_" + hashlib.sha256(str(path).encode()).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # dataclasses and pickling look the module up while it runs
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 - any error in the user's file is input
        raise InputError(f"{_where_raised(exc, path)}: model file does not import: "
                         f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    finally:
        sys.modules.pop(module_name, None)
    return module


def _where_raised(exc: BaseException, path: Path) -> str:
    """``file:line`` of the deepest frame of the traceback inside the model file."""
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f"{path}:{exc.lineno}"
    lines = [f.lineno for f in traceback.extract_tb(exc.__traceback__) if Path(f.filename) == path]
    return f"{path}:{lines[-1]}" if lines else str(path)


def _checked_class(module, name: str, path: Path) -> type[Program]:
    """The class ``name`` of a model module, checked to be a complete Program."""
    cls = getattr(module, name, None)
    if cls is None:
        found = sorted(n for n, v in vars(module).items() if isinstance(v, type) and issubclass(v, Program)
                       and v.__module__ == module.__name__)
        hint = f"; it defines {', '.join(found)}" if found else "; it defines no Program subclass"
        raise InputError(f"{path}: no class {name}{hint}")
    if not (isinstance(cls, type) and issubclass(cls, Program)):
        raise InputError(f"{path}: {name} is not a subclass of phongref.cpu_ref.programs.Program")
    for stage in ("vertex", "fragment"):
        if getattr(cls, stage) is getattr(Program, stage):
            raise InputError(f"{path}: {name} has no {stage} stage; define {name}.{stage}(self, ...)")
    if not cls.varyings or not all(isinstance(v, Varying) for v in cls.varyings):
        raise InputError(f"{path}: {name}.varyings: expected a tuple of Varying(name, size, flat=...)")
    for uniform, glsl in cls.uniforms.items():
        if glsl not in UNIFORM_TYPES:
            raise InputError(f"{path}: {name}.uniforms: {uniform}: type {glsl!r} is not one of "
                             f"{', '.join(UNIFORM_TYPES)}")
    cls.source = str(path)
    cls.name = cls.__dict__.get("name") or f"{path.name}:{name}"  # not a built-in parent's
    return cls


def model_label(model: str) -> str:
    """A shading model as shown in summaries: a built-in name, or ``file.py:Class`` without the folder."""
    match = MODEL_SPEC.match(model)
    return model if match is None else f"{Path(match['path']).name}:{match['cls']}"


def scene_defines(scene: Scene) -> tuple[tuple[str, str], ...]:
    """The defines that specialize a program for a scene, as (name, value) pairs: the
    renderer's (light count, interpolation, specular form, the terms the scene does not
    use; each documented in :mod:`phongref.gpu.programs`), then the scene's own."""
    defines = [
        ("NUM_LIGHTS", str(len(scene.lights.points))),
        ("INTERP", INTERPOLATION_QUALIFIERS[scene.shading.interpolation]),
    ]
    if scene.shading.specular == "blinn":
        defines.append(("SPECULAR_BLINN", "1"))
    if scene.shading.specular_eval == "naive":
        defines.append(("SPECULAR_NAIVE", "1"))
    # Only what the scene uses: a term whose coefficient is 0 on every model and
    # channel is not evaluated; with neither term, or no light, only the ambient.
    no_diffuse, no_specular = _zero_everywhere(scene, "kd"), _zero_everywhere(scene, "ks")
    if no_diffuse:
        defines.append(("NO_DIFFUSE", "1"))
    if no_specular:
        defines.append(("NO_SPECULAR", "1"))
    if not scene.lights.points or (no_diffuse and no_specular):
        defines.append(("AMBIENT_ONLY", "1"))
    return (*defines, *scene.defines)


def _zero_everywhere(scene: Scene, coefficient: str) -> bool:
    """Whether a material coefficient ("kd", "ks") is 0 in every channel of every model."""
    return not any(np.any(np.asarray(getattr(scene.material_of(m), coefficient)) != 0) for m in scene.models)


def program(model: str | Scene, channels: int = 3) -> Program:
    """The program for a shading model name or spec, or for a scene (its model, with its
    defines), computing ``channels`` (3, or 1 for grey where the program allows it)."""
    if isinstance(model, Scene):
        return program_class(model.shading.model)(channels, dict(scene_defines(model)))
    return program_class(model)(channels)


def uniform_values(cls: type[Program], scene: Scene, dtype=np.float64) -> dict[str, Any]:
    """The model's own uniforms from the scene, checked against the class's declarations
    and converted to their types (float and vecN in ``dtype``).

    Raises
    ------
    InputError
        A declared uniform the scene does not give, one it gives that is not
        declared, or a value of the wrong type; naming the uniform, the scene
        and the model file.
    """
    if not cls.source:  # the built-in models take none: a scene's uniforms go to user stages (--frag)
        return {}
    given = dict(scene.uniforms)
    where = cls.source
    for name in given:
        if name not in cls.uniforms:
            declared = ", ".join(f"{t} {n}" for n, t in cls.uniforms.items()) or "none"
            raise InputError(f"{scene.source}: uniform {name} is not declared by the shading model "
                             f"{cls.name} ({where} declares {declared})")
    values = {}
    for name, glsl in cls.uniforms.items():
        if name not in given:
            raise InputError(f"{scene.source}: uniform {glsl} {name} declared by {where} is not given; "
                             f"set it in [uniforms] or with -u {name}=VALUE")
        values[name] = typed_uniform(name, glsl, given[name], dtype, f"{scene.source}: uniform {name}")
    return values


def typed_uniform(name: str, glsl: str, value: Any, dtype, where: str) -> Any:
    """A scene value as a uniform of GLSL type ``glsl``; InputError when it is not one."""
    components, kind = UNIFORM_TYPES[glsl]
    value = tuple(value) if isinstance(value, list) else value
    got = _describe(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected a bool (true or false) for bool {name}, got {got}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not -2**31 <= value < 2**31:
            raise InputError(f"{where}: expected a 32-bit integer for int {name}, got {got}")
        return np.int32(value)
    numbers = value if isinstance(value, tuple) else (value,)
    if (len(numbers) != components or not isinstance(value, tuple) and components > 1
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in numbers)):
        shape = "a number" if components == 1 else f"an array of {components} numbers"
        raise InputError(f"{where}: expected {shape} for {glsl} {name}, got {got}")
    array = np.asarray(numbers, dtype=dtype)
    return array[0] if components == 1 else array


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, tuple):
        return f"array of {len(value)}"
    return f"{type(value).__name__} {value!r}"


def link(prog: Program) -> tuple[Varying, ...]:
    """Check that the vertex outputs match the fragment inputs; return them.

    Raises
    ------
    ValueError
        A varying read by the fragment stage is not written, or differs in size or qualifier.
    """
    written = {v.name: v for v in prog.vertex_outputs}
    for v in prog.fragment_inputs:
        if written.get(v.name) != v:
            raise ValueError(f"program {prog.name}: fragment input {v.name} does not match any vertex output")
    if len(written) != len(prog.fragment_inputs):
        unused = set(written) - {v.name for v in prog.fragment_inputs}
        raise ValueError(f"program {prog.name}: vertex outputs {sorted(unused)} are not read")
    return prog.fragment_inputs
