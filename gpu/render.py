"""The GPU renderer: the GLSL programs drawn headless, read back as a Frame.

It is fed exactly what the CPU reference gets (:func:`cpu_ref.pipeline.prepare`):
the same mesh, the same float64 matrices (uploaded as float32, transposed so
that GLSL's column-major matrices are the same matrices) and the same lighting
uniforms, and the same per-corner vertex buffer and fan triangles
(:func:`cpu_ref.geometry.vertex_inputs`).  The interface a program must offer,
for user shaders too, is documented in :mod:`gpu.programs`.

Render state, per frame:

- colour: one RGBA32F texture, cleared to 0, no blending, read back unclamped;
  for a grey scene drawn by a built-in program (whose R, G and B are then the
  same numbers), an R32F texture instead, its one channel read back as R, G
  and B, and coverage (A) read from the depth: a covered pixel passed the
  depth test against the clear value, so its depth differs from it.  Clearing
  and reading back a quarter of the colour bytes makes a grey 1024x1024 Phong
  frame about 0.7x as long (``scripts bench gpu --section targets``);
- depth: a 32-bit float depth texture (moderngl's 24-bit one, its storage
  specified again as GL_DEPTH_COMPONENT32F), cleared to 1, test LESS, with
  glClipControl(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE) (GL's default); with
  ``[camera] depth = "reversed"``: glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE),
  cleared to 0, test GREATER, and the depth read back reported as 1 - z (the
  standard convention's value at the same distance);
- back faces (clockwise in the window) culled when ``scene.shading.cull``;
- the GL defaults otherwise: last-vertex provoking convention (flat varyings),
  no multisampling, viewport = the image;
- one draw per model, in the scene's order, each with its own matrices and
  material uniforms, into the same colour and depth buffers.

Rows are flipped on readback, so row 0 of the Frame is the top of the view.
Framebuffers (the MAX_CACHED_TARGETS sizes used last) and vertex arrays
(one per mesh and program, shared by the models that use the same mesh, the
MAX_CACHED_MESHES used last) are kept per context, so a second render of
the same scene at the same size is a warm frame: no GL object is created and
no shader compiled, while a run over many sizes and meshes holds a bounded
number of GL objects.

Known driver defect: Mesa llvmpipe (22.3, ``draw_pipe_clip.c``) gives wrong
or NaN ``noperspective`` varyings (``interpolation = "screen"``) on a
triangle clipped by two planes, when the edge the second plane cuts was made
by the first: its screen-space lerp factor is 0/0.  Scenes whose geometry
crosses two borders of the image hit it; perspective-correct interpolation
and scenes that fit in the image do not.
"""

from __future__ import annotations

import ctypes
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import moderngl
import numpy as np

from phongref.runtime.errors import InputError
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.mesh_type import Mesh
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.pipeline import PreparedModel, PreparedScene
from phongref.cpu_ref.programs import typed_uniform

from .context import get_context, gl_function
from .programs import PROGRAM_FILES, GpuProgram, program_for

# Meshes whose vertex arrays stay on the GPU per context; the oldest is
# released past this (a scene's models, or the cases of a benchmark or check run).
MAX_CACHED_MESHES = 64
# Framebuffers (one per image size) kept per context; the least recently used
# is released past this.  Each is 20 bytes a pixel (RGBA32F + float depth,
# 84 MB at 2048x2048), 24 once a grey frame adds its R32F colour: a run over
# many sizes must not keep one per size.
MAX_CACHED_TARGETS = 3


@dataclass
class _Target:
    """A framebuffer of one size: RGBA32F colour and depth textures, and for grey
    frames, made on the first, an R32F colour texture with the same depth."""

    colour: moderngl.Texture
    depth: moderngl.Texture
    fbo: moderngl.Framebuffer
    grey_colour: moderngl.Texture | None = None
    grey_fbo: moderngl.Framebuffer | None = None

    def framebuffer(self, ctx: moderngl.Context, grey: bool) -> moderngl.Framebuffer:
        if not grey:
            return self.fbo
        if self.grey_fbo is None:
            self.grey_colour = ctx.texture(self.fbo.size, 1, dtype="f4")
            self.grey_fbo = ctx.framebuffer([self.grey_colour], self.depth)
        return self.grey_fbo

    def release(self) -> None:
        for obj in (self.grey_fbo, self.grey_colour, self.fbo, self.colour, self.depth):
            if obj is not None:
                obj.release()


@dataclass
class _Geometry:
    """A mesh's vertex array for one program; ``mesh`` pins the id used as key."""

    mesh: Mesh
    buffers: list[moderngl.Buffer]
    vao: moderngl.VertexArray

    def release(self) -> None:
        self.vao.release()
        for buffer in self.buffers:
            buffer.release()


@dataclass
class _Resources:
    """One context's reusable GPU objects."""

    targets: OrderedDict[tuple[int, int], _Target] = field(default_factory=OrderedDict)
    geometry: OrderedDict[tuple[int, int], _Geometry] = field(default_factory=OrderedDict)


_RESOURCES: weakref.WeakKeyDictionary[moderngl.Context, _Resources] = weakref.WeakKeyDictionary()


def render(prepared: PreparedScene, ctx: moderngl.Context | None = None,
           vert: str | Path | None = None, frag: str | Path | None = None) -> Frame:
    """Render a prepared scene with GLSL.

    Parameters
    ----------
    prepared : PreparedScene   from phongref.cpu_ref.pipeline.prepare
    ctx : moderngl.Context     default: gpu.context.get_context()
    vert, frag : path          user shader files replacing the shading model's stages

    Returns
    -------
    Frame
        rgb (H, W, 3) float32, alpha (H, W) float32, depth (H, W) float32
        window depth; row 0 at the top.

    Raises
    ------
    InputError
        A scene float32 cannot represent (:mod:`phongref.cpu_ref.representable`),
        a shader that cannot be read, compiled or linked, or that leaves the
        documented interface; a frame larger than the context renders
        (:func:`check_target_size`).
    """
    prepared.require_float32()
    ctx = ctx if ctx is not None else get_context()
    with ctx:
        prog = program_for(ctx, prepared.scene, vert, frag)
        target = _target(ctx, prepared.scene.image.width, prepared.scene.image.height)
        reversed_z = prepared.scene.camera.depth == "reversed"
        fbo = target.framebuffer(ctx, _grey(prepared, vert, frag))
        _set_state(ctx, prepared.scene.shading.cull, reversed_z)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=0.0 if reversed_z else 1.0)
        _set_user_uniforms(prog, prepared.scene)
        for model in prepared.models:
            vao = _geometry(ctx, prog, model.mesh).vao
            _set_uniforms(prog, model)
            vao.render(moderngl.TRIANGLES)
        return _read_frame(fbo, reversed_z)


def _grey(prepared: PreparedScene, vert: str | Path | None, frag: str | Path | None) -> bool:
    """Whether the frame needs one colour channel: a grey scene drawn by a built-in program.

    A user's shader may make colour of grey uniforms, so its three channels are
    all read back (and compared), whatever the scene.
    """
    return prepared.channels == 1 and vert is None and frag is None and prepared.scene.shading.model in PROGRAM_FILES


def max_target_size(info: dict) -> tuple[int, int]:
    """The largest (width, height) this context can render into: its texture, renderbuffer
    and viewport limits (GL_MAX_TEXTURE_SIZE, GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS)."""
    side = min(int(info["GL_MAX_TEXTURE_SIZE"]), int(info["GL_MAX_RENDERBUFFER_SIZE"]))
    viewport_w, viewport_h = (int(v) for v in info["GL_MAX_VIEWPORT_DIMS"])
    return min(side, viewport_w), min(side, viewport_h)


def check_target_size(info: dict, width: int, height: int) -> None:
    """Refuse a frame larger than the context's limits (``ctx.info``), before allocating it.

    Raises
    ------
    InputError
        Naming the size, the renderer and its limit.
    """
    max_w, max_h = max_target_size(info)
    if width > max_w or height > max_h:
        raise InputError(f"image size {width}x{height}: {info['GL_RENDERER']} renders at most {max_w}x{max_h} "
                         f"(GL_MAX_TEXTURE_SIZE, GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS)")


def _target(ctx: moderngl.Context, width: int, height: int) -> _Target:
    """The framebuffer of this size, made on first use; at most MAX_CACHED_TARGETS kept."""
    targets = _RESOURCES.setdefault(ctx, _Resources()).targets
    key = (width, height)
    if key in targets:
        targets.move_to_end(key)
        return targets[key]
    check_target_size(ctx.info, width, height)
    colour = ctx.texture((width, height), 4, dtype="f4")
    depth = _float_depth_texture(ctx, width, height)
    targets[key] = _Target(colour, depth, ctx.framebuffer([colour], depth))
    while len(targets) > MAX_CACHED_TARGETS:
        targets.popitem(last=False)[1].release()
    return targets[key]


def cached_targets(ctx: moderngl.Context) -> list[tuple[int, int]]:
    """The image sizes whose framebuffers this context keeps, least recently used first."""
    resources = _RESOURCES.get(ctx)
    return [] if resources is None else list(resources.targets)


def gl_object_counts(ctx: moderngl.Context) -> dict[str, int]:
    """Live GL objects of this context by kind: textures, framebuffers, buffers, vertex arrays, programs.

    Each kind's names are probed with glIs* from 1 up to a name generated
    for the purpose (and deleted again): Mesa hands out names upwards, so that
    bounds every live one.  For leak checks (the soak script, the tests),
    not for every frame: it costs a call per name ever handed out.
    """
    c_uint, c_int, c_ubyte, p_uint = ctypes.c_uint, ctypes.c_int, ctypes.c_ubyte, ctypes.POINTER(ctypes.c_uint)
    counts = {}
    with ctx:
        for kind, noun in (("textures", "Texture"), ("framebuffers", "Framebuffer"), ("buffers", "Buffer"),
                           ("vertex_arrays", "VertexArray")):
            name = c_uint()
            gl_function(ctx, f"glGen{noun}s", None, c_int, p_uint)(1, ctypes.byref(name))
            gl_function(ctx, f"glDelete{noun}s", None, c_int, p_uint)(1, ctypes.byref(name))
            probe = gl_function(ctx, f"glIs{noun}", c_ubyte, c_uint)
            counts[kind] = sum(bool(probe(i)) for i in range(1, name.value))
        top = gl_function(ctx, "glCreateProgram", c_uint)()
        gl_function(ctx, "glDeleteProgram", None, c_uint)(top)
        probe = gl_function(ctx, "glIsProgram", c_ubyte, c_uint)
        counts["programs"] = sum(bool(probe(i)) for i in range(1, top))
    return counts


GL_TEXTURE_2D, GL_DEPTH_COMPONENT, GL_FLOAT, GL_DEPTH_COMPONENT32F = 0x0DE1, 0x1902, 0x1406, 0x8CAC


def _float_depth_texture(ctx: moderngl.Context, width: int, height: int) -> moderngl.Texture:
    """A GL_DEPTH_COMPONENT32F depth texture.

    moderngl 5.13's depth_texture is always 24-bit fixed point; its storage is
    specified again here as 32-bit float, so the depth test and the Z read
    back are in float32, like the CPU reference's depth (and not in steps of
    1/(2^24 - 1)).
    """
    depth = ctx.depth_texture((width, height))
    c_uint, c_int = ctypes.c_uint, ctypes.c_int
    bind = gl_function(ctx, "glBindTexture", None, c_uint, c_uint)
    image = gl_function(ctx, "glTexImage2D", None, c_uint, c_int, c_int, c_int, c_int, c_int, c_uint, c_uint,
                        ctypes.c_void_p)
    bind(GL_TEXTURE_2D, depth.glo)
    image(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT32F, width, height, 0, GL_DEPTH_COMPONENT, GL_FLOAT, None)
    bind(GL_TEXTURE_2D, 0)
    return depth


def _geometry(ctx: moderngl.Context, prog: GpuProgram, mesh: Mesh) -> _Geometry:
    """The vertex array of a mesh for this program, built on first use."""
    cache = _RESOURCES.setdefault(ctx, _Resources()).geometry
    key = (id(prog.program), id(mesh))
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    inputs = vertex_inputs(mesh, prog.attributes, "triangles")
    buffers = [ctx.buffer(np.ascontiguousarray(inputs.attributes[name], dtype="f4").tobytes())
               for name in prog.attributes]
    index = ctx.buffer(inputs.primitives.indices.astype("u4").tobytes())
    content = [(buffer, "3f", name) for buffer, name in zip(buffers, prog.attributes)]
    vao = ctx.vertex_array(prog.program, content, index_buffer=index, index_element_size=4)
    cache[key] = _Geometry(mesh, [*buffers, index], vao)
    while len(cache) > MAX_CACHED_MESHES:
        cache.popitem(last=False)[1].release()
    return cache[key]


def _set_uniforms(prog: GpuProgram, prepared: PreparedModel) -> None:
    """Upload a model's transforms and lighting uniforms that the program uses."""
    t, light = prepared.transforms, prepared.lighting
    # numpy is row-major and GLSL column-major: the transpose's bytes are the matrix.
    matrices = {"u_model": t.model, "u_normal_matrix": t.normal, "u_view_projection": t.view_projection}
    values = {
        **{name: np.ascontiguousarray(m.T, dtype="f4") for name, m in matrices.items()},
        "u_eye": light.u_eye.astype("f4"),
        "u_light_position": light.u_light_position.astype("f4"),
        "u_light_ip": light.u_light_ip.astype("f4"),  # (L, 3): vec3 per light
        **{name: np.asarray(getattr(light, name), "f4") for name in ("u_Ia", "u_Ka", "u_Kd", "u_Ks")},  # vec3
        "u_n": np.float32(light.u_n),
    }
    for name in prog.uniforms:
        prog.program[name].write(values[name].tobytes())


def _set_user_uniforms(prog: GpuProgram, scene) -> None:
    """Upload the program's own uniforms from the scene, as their declared GLSL types
    (floats rounded to float32 as the CPU twin's float32 frames are)."""
    given = dict(scene.uniforms)
    for name, glsl in prog.user_uniforms.items():
        value = typed_uniform(name, glsl, given[name], np.float32, f"{scene.source}: uniform {name}")
        prog.program[name].value = value.tolist() if isinstance(value, np.generic | np.ndarray) else value


GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE, GL_ZERO_TO_ONE = 0x8CA1, 0x935E, 0x935F
_CLIP_CONTROL: weakref.WeakKeyDictionary[moderngl.Context, object] = weakref.WeakKeyDictionary()


def _clip_control(ctx: moderngl.Context, depth_mode: int) -> None:
    """glClipControl(GL_LOWER_LEFT, depth_mode) (GL 4.5 / ARB_clip_control), looked up once per context."""
    if ctx not in _CLIP_CONTROL:
        _CLIP_CONTROL[ctx] = gl_function(ctx, "glClipControl", None, ctypes.c_uint, ctypes.c_uint)
    _CLIP_CONTROL[ctx](GL_LOWER_LEFT, depth_mode)


def _set_state(ctx: moderngl.Context, cull: bool, reversed_z: bool = False) -> None:
    """Depth test LESS (reversed: GREATER, clip depth [0, w]), back faces culled
    (counter-clockwise is front) or not, no blending."""
    ctx.enable_only(moderngl.DEPTH_TEST | (moderngl.CULL_FACE if cull else moderngl.NOTHING))
    ctx.depth_func = ">" if reversed_z else "<"
    ctx.front_face = "ccw"
    ctx.cull_face = "back"
    _clip_control(ctx, GL_ZERO_TO_ONE if reversed_z else GL_NEGATIVE_ONE_TO_ONE)


def _read_frame(fbo: moderngl.Framebuffer, reversed_z: bool = False) -> Frame:
    """Colour and depth read back as float32, rows flipped so row 0 is the top;
    a reversed depth buffer's z as 1 - z, in float32 (one rounding).

    The Frame's arrays are views (flipped rows; R, G, B and A of the RGBA
    array, or an R32F target's one channel broadcast to R, G and B) of the
    arrays read into: copying them would take longer than the readback itself.
    An R32F target has no A: coverage is where the depth test passed, the
    depth no longer the clear value.
    """
    width, height = fbo.size
    components = fbo.color_attachments[0].components
    colour = np.empty((height, width, components), np.float32)
    depth = np.empty((height, width), np.float32)
    fbo.read_into(colour, components=components, dtype="f4")
    fbo.read_into(depth, components=1, attachment=-1, dtype="f4")
    if components == 1:
        covered = depth > 0 if reversed_z else depth < 1
        rgb, alpha = np.broadcast_to(colour[::-1], (height, width, 3)), covered[::-1].astype(np.float32)
    else:
        rgb, alpha = colour[::-1, :, :3], colour[::-1, :, 3]
    if reversed_z:
        np.subtract(np.float32(1), depth, out=depth)
    return Frame(rgb=rgb, alpha=alpha, depth=depth[::-1])
