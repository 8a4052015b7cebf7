"""The CPU reference pipeline: the stages a GPU runs, in order, in numpy and numba.

    scene -> vertex inputs -> vertex stage -> clip -> divide + viewport
          -> rasterize (cull, scanline fill, depth test) -> fragment stage -> frame

A scene of several models runs the first stages per model (its own matrices
and material), rasterizes all of them into one target with one depth
buffer, and runs the fragment stage per model on the pixels it won.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass

from ..runtime.jit_cache import numba  # numba, once its first kernel runs
import numpy as np

from . import raster, representable, rounding, silhouette
from . import ties as depth_ties
from ..runtime import threads
from .clip import clip, clip_planes
from .geometry import Primitives, VertexInputs, vertex_inputs
from .lighting import LightingUniforms
from .mesh_type import Mesh
from .normals import fan_triangles
from ..runtime.options import EVALUATIONS, PRECISIONS, PRIMITIVES
from .output import Frame
from ..runtime.errors import InputError
from .programs import Program, Uniforms, link, program, uniform_values
from .scene import Scene
from .scene_file import loaded_models
from .transforms import Transforms, model_transforms, standard_depth, window_coordinates



@dataclass(frozen=True)
class CpuOptions:
    """The reference's speed/accuracy switches.

    primitive : "triangles" (fan split, as the GPU draws) | "polygons" (the seed's n-gon fill)
    precision : "float64" | "float32" (every stage computes in this type)
    evaluation : "direct" (plane equations, or eq. 2.2 per pixel for polygons)
                 | "incremental" (the seed's x += 1/slope, I += dI)
    subpixel_bits : int or None  the fractional bits vertices are snapped to before
                 coverage is decided; None: the driver's GL_SUBPIXEL_BITS where a GL
                 context is at hand (``check`` reads it), else llvmpipe's 8 (``snap_bits``)
    """

    primitive: str = "triangles"
    precision: str = "float64"
    evaluation: str = "direct"
    subpixel_bits: int | None = None

    def __post_init__(self) -> None:
        for name, allowed in (("primitive", PRIMITIVES), ("precision", PRECISIONS), ("evaluation", EVALUATIONS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        bits = self.subpixel_bits
        if bits is not None and (isinstance(bits, bool) or not isinstance(bits, int)
                                 or not 1 <= bits <= raster.MAX_SUBPIXEL_BITS):
            raise ValueError(f"subpixel_bits must be None or an int from 1 to {raster.MAX_SUBPIXEL_BITS}, "
                             f"got {bits!r}")

    @property
    def snap_bits(self) -> int:
        """The sub-pixel bits the rasterizer snaps to: ``subpixel_bits``, or llvmpipe's 8."""
        return raster.SUBPIXEL_BITS if self.subpixel_bits is None else self.subpixel_bits

    @property
    def raster_mode(self) -> int:
        if self.evaluation == "incremental":
            return raster.INCREMENTAL
        return raster.PLANE if self.primitive == "triangles" else raster.SCANLINE


@dataclass(frozen=True)
class PreparedModel:
    """One model as both renderers draw it.

    mesh : Mesh
    transforms : Transforms          its model and normal matrices, the scene's camera
    lighting : LightingUniforms      the scene's lights and eye, the model's material
    """

    mesh: Mesh
    transforms: Transforms
    lighting: LightingUniforms


@dataclass(frozen=True)
class PreparedScene:
    """What both renderers are fed: the same meshes, matrices and uniforms.

    scene : Scene                        its models' meshes loaded
    models : tuple of PreparedModel      in ``scene.models`` order, the order they are drawn in

    ``mesh``, ``transforms`` and ``lighting`` are those of a one-model scene's model.
    """

    scene: Scene
    models: tuple[PreparedModel, ...]

    def _only(self) -> PreparedModel:
        if len(self.models) != 1:
            raise ValueError(f"the scene has {len(self.models)} models; use PreparedScene.models")
        return self.models[0]

    @property
    def mesh(self) -> Mesh:
        return self._only().mesh

    @property
    def transforms(self) -> Transforms:
        return self._only().transforms

    @property
    def lighting(self) -> LightingUniforms:
        return self._only().lighting

    def require_float32(self) -> None:
        """Raise InputError when float32 cannot represent this scene (see :mod:`cpu_ref.representable`)."""
        self._representable_in_float32  # noqa: B018 (checked once: warm frames redraw one prepared scene)

    @functools.cached_property
    def _representable_in_float32(self) -> bool:
        representable.require_float32(self.scene, [m.transforms for m in self.models],
                                      [m.mesh.positions for m in self.models])
        return True

    @property
    def channels(self) -> int:
        """1 when every colour of every model is grey (the CPU computes R and replicates it), else 3."""
        return self.models[0].lighting.channels


def prepare(scene: Scene) -> PreparedScene:
    """Load the models' meshes (a Mesh is used as it is) and compute their matrices and uniforms.

    Near and far, when fitted, enclose every model.
    """
    scene = dataclasses.replace(scene, models=loaded_models(scene))
    meshes = [model.mesh for model in scene.models]
    transforms = model_transforms(scene, [mesh.positions for mesh in meshes])
    lighting = [_relative_lighting(LightingUniforms.from_scene(scene, t.eye, scene.material_of(model)), t)
                for t, model in zip(transforms, scene.models)]
    if any(light.channels == 3 for light in lighting):  # one frame, one program: colour for every model
        lighting = [dataclasses.replace(light, channels=3) for light in lighting]
    models = tuple(PreparedModel(mesh, t, light) for mesh, t, light in zip(meshes, transforms, lighting))
    return PreparedScene(scene, models)


def _relative_lighting(light: LightingUniforms, t: Transforms) -> LightingUniforms:
    """The lights in the programs' coordinates: shifted by -origin in float64 (camera-relative mode)."""
    if not t.origin.any():
        return light
    return dataclasses.replace(light, u_light_position=light.u_light_position - t.origin)


def uniforms(prepared: PreparedModel, dtype, channels: int | None = None,
             values: dict | None = None) -> Uniforms:
    """A model's program uniforms in the given precision, for a program computing
    ``channels`` (default: the lighting's) with its own uniforms ``values``."""
    t = prepared.transforms
    light = prepared.lighting
    if channels is not None and channels != light.channels:
        light = dataclasses.replace(light, channels=channels)
    cast = lambda a: np.asarray(a, dtype=dtype)  # noqa: E731
    return Uniforms(
        u_model=cast(t.model),
        u_normal_matrix=cast(t.normal),
        u_view_projection=cast(t.view_projection),
        lighting=light,
        values=values or {},
    )


def qualifiers(prog: Program, interpolation: str) -> np.ndarray:
    """(K,) int64 qualifier per varying component, in declaration order."""
    smooth = raster.SMOOTH if interpolation == "perspective" else raster.NOPERSPECTIVE
    per_varying = [np.full(v.size, raster.FLAT if v.flat else smooth) for v in link(prog)]
    return np.concatenate(per_varying).astype(np.int64)


@dataclass(frozen=True)
class EdgeFragments:
    """What the triangles would give at the pixels sub-pixel rounding may hand them.

    For every pixel whose centre lies within the render's ``edge_margin`` of
    a drawn triangle that did not win it (and that would pass the depth test
    there), the colour that triangle gives at the centre, its plane equations
    extrapolated: the value a renderer that covers the pixel with that
    triangle must show (:func:`raster.edge_fragments`).  A pixel may have
    several (one per triangle near it).

    rows, cols : (N,) int64   the pixels, row 0 at the top
    rgb : (N, 3) float        their colours, in the render's precision
    depth : (N,) float64 or None
        their window depth in the standard convention (as ``Frame.depth``), the
        triangle's depth plane at the centre; None: not known
    bound : (N, 3) float64 or None   their float32 rounding bounds (the program's
                              :meth:`Program.bound`), when the render computed them
    """

    rows: np.ndarray
    cols: np.ndarray
    rgb: np.ndarray
    depth: np.ndarray | None = None
    bound: np.ndarray | None = None


@dataclass(frozen=True)
class WindowGeometry:
    """The primitives as the rasterizer saw them (after clipping), for image comparison.

    win : (C, 4) float       window x, y (y up), z, 1/w
    primitives : Primitives
    cull : bool
    edge_fragments : EdgeFragments or None   when the render was given an edge margin
    subpixel_bits : int      the grid the rasterizer snapped to
    model_corners : tuple of int or None     corners per model, model after model (None: one model)
    clip_created : (C,) bool or None         the corners clipping created (None: none)
    """

    win: np.ndarray
    primitives: Primitives
    cull: bool
    edge_fragments: EdgeFragments | None = None
    subpixel_bits: int = raster.SUBPIXEL_BITS
    model_corners: tuple[int, ...] | None = None
    clip_created: np.ndarray | None = None

    def edge_pixels(self, height: int, width: int, margin: float) -> np.ndarray:
        """(H, W) bool, row 0 at the top: centres within `margin` pixels of a drawn edge."""
        mask = np.zeros((height, width), bool)
        raster.mark_edge_pixels(self.win.astype(np.float64), self.primitives.indices, self.primitives.offsets,
                                self.cull, float(margin), mask)
        return mask[::-1]

    def silhouette_pixels(self, height: int, width: int, margin: float) -> np.ndarray:
        """(H, W) bool, row 0 at the top: centres within `margin` pixels of a silhouette edge
        (:mod:`cpu_ref.silhouette`): a drawn edge that no other drawn triangle shares from its
        other side, or an edge of a triangle that rounding may draw on one renderer and not
        the other.  Away from these, the union of the drawn triangles covers a pixel on every
        renderer or on none."""
        mask = np.zeros((height, width), bool)
        win = self.win.astype(np.float64)
        origin = silhouette.corner_origin(len(win), self.model_corners, self.clip_created)
        starts, ends = silhouette.silhouette_edges(
            win, silhouette.triangles_of(self.primitives.indices, self.primitives.offsets), origin, self.cull,
            self.subpixel_bits, width, height)
        raster.mark_segment_pixels(win, starts, ends, float(margin), mask)
        return mask[::-1]


class RasterTarget:
    """The rasterizer's working buffers, kept by a caller that renders many frames.

    Like a GPU framebuffer, it is allocated once per size and reused, so that a
    warm frame does not pay for fresh pages; so are the visible fragments'
    varyings.  Frames never alias it.

    depth : (H, W) float, prim_id : (H, W) int32, varyings : (H, W, K) float
    """

    def __init__(self) -> None:
        self.depth = self.prim_id = self.varyings = np.empty(0)
        self._fragments: dict[str, np.ndarray] = {}

    def buffers(self, height: int, width: int, components: int, dtype: np.dtype, clear: float = 1.0):
        if self.varyings.shape != (height, width, components) or self.varyings.dtype != dtype:
            self.depth = np.empty((height, width), dtype)
            self.prim_id = np.empty((height, width), np.int32)
            self.varyings = np.empty((height, width, components), dtype)
        self.depth.fill(clear)  # the far plane
        self.prim_id.fill(-1)
        return self.depth, self.prim_id, self.varyings

    def fragments(self, name: str, count: int, size: int, dtype: np.dtype) -> np.ndarray:
        """(count, size) buffer for one varying of the visible fragments, reused across frames."""
        buffer = self._fragments.get(name)
        if buffer is None or buffer.shape[0] < count or buffer.shape[1] != size or buffer.dtype != dtype:
            buffer = self._fragments[name] = np.empty((count, size), dtype)
        return buffer[:count]


def grey_to_rgb(grey: np.ndarray) -> np.ndarray:
    """(H, W) -> (H, W, 3): one channel replicated into R, G and B, as a read-only broadcast view.

    Measured at 1024x1024 (float64, 600k covered pixels), making the image
    and then using it as check does (EXR channels, finiteness, float32 cast):
    a broadcast 38 ms, scattering the channel into all three 40 ms, a copy
    (np.repeat) 47 ms; the users read a broadcast as fast as a copy, so the
    broadcast saves the copy.  A grey frame's rgb is therefore read-only:
    copy it to modify it.
    """
    return np.broadcast_to(grey[:, :, None], (*grey.shape, 3))


def render(prepared: PreparedScene, options: CpuOptions = CpuOptions(),
           inputs: VertexInputs | Sequence[VertexInputs] | None = None,
           target: RasterTarget | None = None) -> Frame:
    """Render a prepared scene on the CPU.

    ``inputs`` (the vertex buffers: one VertexInputs for a one-model scene,
    else one per model) and ``target`` (the rasterizer's buffers) may be
    passed to reuse them across frames.
    """
    return render_with_geometry(prepared, options, inputs, target)[0]


def render_with_geometry(prepared: PreparedScene, options: CpuOptions = CpuOptions(),
                         inputs: VertexInputs | Sequence[VertexInputs] | None = None,
                         target: RasterTarget | None = None,
                         edge_margin: float | None = None, bound: bool = False) -> tuple[Frame, WindowGeometry]:
    """Render, and also return the window-space primitives that were rasterized (every model's)
    and, given ``edge_margin`` (pixels), the :class:`EdgeFragments` within it.

    ``bound``: the frame also carries ``frame.bound``, per pixel and channel the bound on
    what float32 rounding on a GLSL-conformant GPU can do to the value (the program's
    :meth:`Program.bound`), and the edge fragments theirs.

    The frame runs under the thread settings of :mod:`runtime.threads`.
    """
    with threads.render_threads():
        return render_frame(prepared, options, inputs, target, edge_margin, bound)


def _model_primitives(prepared: PreparedModel, prog: Program, qual: np.ndarray, options: CpuOptions,
                      inputs: VertexInputs | None, dtype: np.dtype, planes: np.ndarray, values: dict):
    """Vertex stage and clipping of one model: gl_Position (C, 4), varyings (C, K), primitives."""
    # 1. Vertex inputs: per-corner attributes and the primitives over them.
    if inputs is None:
        inputs = vertex_inputs(prepared.mesh, prog.attributes, options.primitive)
    attrs = {k: _read_only(v.astype(dtype, copy=False)) for k, v in inputs.attributes.items()}

    # 2. Vertex stage: gl_Position and the varyings, packed (C, K) in declaration order.
    u = uniforms(prepared, dtype, prog.channels, values)
    gl_Position, outputs = _vertex_stage(prog, attrs, u)
    var = np.concatenate([outputs[v.name].reshape(len(gl_Position), v.size) for v in prog.vertex_outputs], axis=1)

    # 3. Clip against near, far and the guard band; fan-split again what clipping produced.
    unclipped = gl_Position
    gl_Position, var, prims = clip(gl_Position, var, qual, inputs.primitives, planes)
    if options.primitive == "triangles" and np.any(np.diff(prims.offsets) != 3):
        prims = Primitives.triangles(prims.indices[fan_triangles(prims.indices, prims.offsets)])
    return gl_Position, var, prims, u, silhouette.clip_created(unclipped, gl_Position)


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view: the vertex inputs are the caller's, kept across frames, and
    (as a vertex shader's attributes) not the program's to change."""
    view = a.view()
    view.flags.writeable = False
    return view


def _stage_error(prog: Program, stage: str, what: str) -> InputError:
    return InputError(f"{prog.source or prog.name}: {type(prog).__name__}.{stage}: {what}")


def _vertex_stage(prog: Program, attrs: dict, u: Uniforms):
    """The program's vertex stage, its results checked against its declarations:
    gl_Position (C, 4) and every declared varying (C, size), in the frame's dtype."""
    corners = len(next(iter(attrs.values())))
    gl_Position, outputs = prog.vertex(attrs, u)
    dtype = attrs["in_position"].dtype
    gl_Position = np.asarray(gl_Position)
    if gl_Position.shape != (corners, 4):
        raise _stage_error(prog, "vertex", f"gl_Position has shape {gl_Position.shape}, expected ({corners}, 4)")
    checked = {}
    for v in prog.vertex_outputs:
        if v.name not in outputs:
            raise _stage_error(prog, "vertex", f"does not write the declared varying {v.name}")
        value = np.asarray(outputs[v.name])
        if value.reshape(corners, -1).shape != (corners, v.size):
            raise _stage_error(prog, "vertex", f"varying {v.name} has shape {value.shape}, expected ({corners}, {v.size})")
        checked[v.name] = value.astype(dtype, copy=False)
    return gl_Position.astype(dtype, copy=False), checked


def _fragment_stage(prog: Program, fragments: dict, u: Uniforms, count: int, dtype) -> np.ndarray:
    """The program's fragment stage, its colour checked to be (count, channels)."""
    colour = np.asarray(prog.fragment(fragments, u))
    if colour.shape != (count, prog.channels):
        raise _stage_error(prog, "fragment", f"returned shape {colour.shape}, expected ({count}, {prog.channels})")
    return colour.astype(dtype, copy=False)


def _bound_stage(prog: Program, fragments: dict, u: Uniforms, colour: np.ndarray) -> np.ndarray:
    """The program's declared bound of its fragments, (count, 3) float64, checked: (count, 3)
    or, for a grey program, (count, 1); finite and >= 0."""
    count = len(colour)
    bound = np.asarray(prog.bound(fragments, u, colour), dtype=np.float64)
    if bound.shape not in ((count, 3), (count, prog.channels)):
        raise _stage_error(prog, "bound", f"returned shape {bound.shape}, expected ({count}, 3)")
    if not np.all(bound >= 0):  # NaN too
        raise _stage_error(prog, "bound", "returned a negative or NaN bound")
    return np.broadcast_to(bound, (count, 3))


def _concatenate(parts) -> tuple[np.ndarray, np.ndarray, Primitives]:
    """The models' corners and primitives as one draw list, model after model."""
    corner_base = np.cumsum([0] + [len(p[0]) for p in parts])
    index_base = np.cumsum([0] + [p[2].offsets[-1] for p in parts])
    indices = np.concatenate([p[2].indices + base for p, base in zip(parts, corner_base)])
    offsets = np.concatenate([[0]] + [p[2].offsets[1:] + base for p, base in zip(parts, index_base)])
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            Primitives(indices.astype(np.int64), offsets.astype(np.int64)))


def render_frame(prepared: PreparedScene, options: CpuOptions = CpuOptions(),
                 inputs: VertexInputs | Sequence[VertexInputs] | None = None,
                 target: RasterTarget | None = None,
                 edge_margin: float | None = None, bound: bool = False) -> tuple[Frame, WindowGeometry]:
    """:func:`render_with_geometry` under the thread settings in force (numba's count
    for this thread, the BLAS pools as they are): for callers that set them."""
    scene = prepared.scene
    dtype = np.dtype(options.precision)
    if dtype == np.float32:
        prepared.require_float32()
    ft = dtype.type
    W, H = scene.image.width, scene.image.height
    prog = program(scene, prepared.channels)
    if bound:
        prog.carry_bound()
    values = uniform_values(type(prog), scene, dtype)
    qual = qualifiers(prog, scene.shading.interpolation)
    if inputs is None or isinstance(inputs, VertexInputs):
        inputs = [inputs] * len(prepared.models)
    if len(inputs) != len(prepared.models):
        raise ValueError(f"inputs: {len(inputs)} vertex inputs for {len(prepared.models)} models")

    # 1 to 3 per model, each with its own matrices and material: vertex stage, clipping.
    depth_mode = scene.camera.depth
    planes = clip_planes(W, H, dtype, depth_mode)
    parts = [_model_primitives(m, prog, qual, options, i, dtype, planes, values)
             for m, i in zip(prepared.models, inputs)]
    if len(parts) == 1:
        gl_Position, var, prims = parts[0][:3]
    else:
        gl_Position, var, prims = _concatenate(parts)

    # 4. Perspective divide and viewport; the rasterizer gets (x, y, z, 1/w).
    win = window_coordinates(gl_Position, W, H, depth_mode)

    # 5. Rasterize every model into one target: back-face cull, scanline fill,
    #    LESS depth test against far = 1; at equal depth the earlier model keeps the pixel.
    #    Reversed depth tests GREATER against far = 0: the rasterizer is given -z and
    #    a buffer cleared to 0 and tests LESS, which is the same test exactly (IEEE
    #    rounding is symmetric, so every interpolated -z is the negated z).
    target = target if target is not None else RasterTarget()
    reversed_z = depth_mode == "reversed"
    depth, prim_id, out = target.buffers(H, W, len(qual), dtype, 0.0 if reversed_z else 1.0)
    bands = 1 if options.evaluation == "incremental" else numba.get_num_threads()
    raster_win = np.ascontiguousarray(win)
    if reversed_z:
        raster_win = raster_win.copy()
        raster_win[:, 2] = -raster_win[:, 2]
    # The tie rule is the float64 reference's (its rounding of two equal placements); the
    # float32 reference renders as a GPU does, plain LESS: a band of float32's rounding would
    # swallow depths that a reversed buffer resolves near 0 (tests/test_depth_distance.py).
    ties = _ties(prepared, parts, depth_mode, dtype, bands) \
        if len(parts) > 1 and options.raster_mode == raster.PLANE and dtype == np.float64 else None
    raster.rasterize(
        raster_win, np.ascontiguousarray(var), qual, prims.indices, prims.offsets,
        options.raster_mode, scene.shading.cull, depth, prim_id, out, ft, bands, options.snap_bits, ties,
    )
    if ties is not None and (ties[2] >= 0).any():
        pair = ties[2][np.flatnonzero(ties[2][:, 0] >= 0)[0]]
        earlier, later = _model_of(parts, pair)
        raise depth_ties.refusal(scene.source, (int(earlier), int(later)))

    # 5b. For check: the fragments the triangles would give at the pixels near
    #     their edges that they did not win (sub-pixel rounding may hand them over).
    edges = None
    if edge_margin is not None:
        edges = _edge_fragments(prog, qual, parts, raster_win, var, prims, scene.shading.cull, edge_margin,
                                depth, prim_id, ft, reversed_z)

    # 6. Fragment stage on the visible pixels, per model with its uniforms, each varying gathered contiguous.
    visible = np.flatnonzero(prim_id.reshape(-1) >= 0)
    if len(parts) == 1:
        won = [visible]
    else:
        owner = _model_of(parts, prim_id.reshape(-1)[visible])
        won = [visible[owner == k] for k in range(len(parts))]
    flat_out = out.reshape(-1, len(qual))
    channels = prog.channels
    # The colours of the visible pixels in raster order: one model's are its fragment stage's result.
    colour = np.empty((len(visible), channels), dtype) if len(parts) > 1 else None
    bounds = np.zeros((len(visible), 3)) if bound else None
    for k, (pixels, part) in enumerate(zip(won, parts)):
        if len(pixels) == 0:
            continue
        fragments, start = {}, 0
        for v in prog.fragment_inputs:
            fragments[v.name] = target.fragments(v.name, len(pixels), v.size, dtype)
            raster.gather(flat_out, pixels, start, fragments[v.name])
            start += v.size
        model_colour = _fragment_stage(prog, fragments, part[3], len(pixels), dtype)
        if bound:
            bounds[owner == k if len(parts) > 1 else slice(None)] = _bound_stage(prog, fragments, part[3],
                                                                                 model_colour)
        if colour is None:
            colour = model_colour
        else:
            colour[owner == k] = model_colour
    if colour is None:  # one model, no pixel visible
        colour = np.empty((0, channels), dtype)

    # 7. Frame with row 0 at the top (GL's window rows run bottom-up), in one pass over
    # the pixels; a grey scene's one channel is replicated into R, G and B.  The frame's
    # depth is in the standard convention (1 on the background) whichever mode drew it.
    row_start = np.searchsorted(visible, np.arange(H + 1, dtype=np.int64) * W)
    image = np.zeros((H, W, channels), dtype)
    alpha = np.zeros((H, W), np.float32)
    z = np.empty((H, W), np.float32)
    raster.resolve(standard_depth(-depth, depth_mode) if reversed_z else depth,
                   np.ascontiguousarray(colour), visible, row_start, image, alpha, z)
    rgb = image if channels == 3 else grey_to_rgb(image[:, :, 0])
    bound_image = None
    if bound:  # scattered as the colours are: window row j is the frame's row H - 1 - j
        bound_image = np.zeros((H * W, 3))
        bound_image[visible] = bounds
        bound_image = np.ascontiguousarray(bound_image.reshape(H, W, 3)[::-1])
        if prog.declares_bound and np.any(qual != raster.FLAT):
            # interpolated varyings: the vertices' window positions round too, which moves
            # where in the triangle a pixel samples (a twin declaring nothing gets nothing)
            owner = np.full(H * W, -1, np.int64)
            owner[visible] = 0 if len(parts) == 1 else _model_of(parts, prim_id.reshape(-1)[visible])
            bound_image += rounding.window_shift(rgb, owner.reshape(H, W)[::-1], max(W, H))
    frame = Frame(rgb=rgb, alpha=alpha, depth=z, bound=bound_image)
    return frame, WindowGeometry(win, prims, scene.shading.cull, edges, options.snap_bits, *_corner_models(parts))


def _corner_models(parts) -> tuple[tuple[int, ...] | None, np.ndarray | None]:
    """(corners per model or None for one model, the corners clipping created or None), for WindowGeometry."""
    created = [p[4] for p in parts]
    if all(c is None for c in created):
        created = None
    else:
        created = np.concatenate([np.zeros(len(p[0]), bool) if c is None else c for p, c in zip(parts, created)])
    return (None if len(parts) == 1 else tuple(len(p[0]) for p in parts)), created


def _ties(prepared: PreparedScene, parts, depth_mode: str, dtype, bands: int):
    """The rasterizer's ``ties`` argument: each polygon's model and the bound on its
    corners' depth error (:func:`depth_ties.depth_error`), and the refusals' slots."""
    errors = [depth_ties.depth_error(part[0], m.mesh.positions, m.transforms.model, m.transforms.view_projection,
                                     model.rotate, depth_mode, dtype)
              for part, m, model in zip(parts, prepared.models, prepared.scene.models)]
    counts = [part[2].count for part in parts]
    model = np.repeat(np.arange(len(parts), dtype=np.int64), counts)
    return model, np.repeat(np.asarray(errors, np.float64), counts), np.full((bands, 2), -1, np.int64)


def _model_of(parts, prims: np.ndarray) -> np.ndarray:
    """(N,) the model each primitive index of the draw list belongs to (the primitives
    of model k end before prim_ends[k])."""
    prim_ends = np.cumsum([p[2].count for p in parts])
    return np.searchsorted(prim_ends, prims, side="right")


# Depth rounding an edge fragment may exceed the depth buffer by, on top of the
# planes' own divergence within the margin (raster.edge_fragments): window
# depth in [0, 1], 16 float32 steps at 1.
EDGE_DEPTH_SLACK = 2.0 ** -20


def _edge_fragments(prog: Program, qual: np.ndarray, parts, raster_win: np.ndarray, var: np.ndarray,
                    prims: Primitives, cull: bool, margin: float, depth: np.ndarray, prim_id: np.ndarray,
                    ft, reversed_z: bool = False) -> EdgeFragments:
    """The fragment stage run on :func:`raster.edge_fragments` of the draw list's triangles."""
    H, W = depth.shape
    counts = np.diff(prims.offsets)
    triangles = prims.indices[fan_triangles(prims.indices, prims.offsets)]  # polygons mode: their fans
    owner = np.repeat(np.arange(prims.count, dtype=np.int64), counts - 2)
    first = (np.cumsum(counts - 2) - (counts - 2)).astype(np.int64)
    var = np.ascontiguousarray(var)
    capacity = 4 * int(np.count_nonzero(prim_id >= 0) ** 0.5 + 16)  # a guess; retried when short
    while True:
        pixel = np.empty(capacity, np.int64)
        tri = np.empty(capacity, np.int64)
        out = np.empty((capacity, 1, len(qual)), var.dtype)  # (N, 1, K): rasterize's (H, W, K) layout
        n = raster.edge_fragments(raster_win, var, qual, triangles, owner, first, cull, float(margin), depth,
                                  prim_id, EDGE_DEPTH_SLACK, ft, pixel, tri, out)
        if n <= capacity:
            break
        capacity = n
    pixel, model, out = pixel[:n], _model_of(parts, owner[tri[:n]]), out[:n, 0]
    rgb = np.empty((n, 3), var.dtype)
    bound = np.zeros((n, 3)) if prog.bounded else None
    for k, part in enumerate(parts):
        rows = np.flatnonzero(model == k)
        fragments, start = {}, 0
        for v in prog.fragment_inputs:
            fragments[v.name] = np.ascontiguousarray(out[rows, start:start + v.size])
            start += v.size
        if not len(rows):
            continue
        colour = prog.fragment(fragments, part[3])
        rgb[rows] = colour  # (n, 1) grey broadcasts
        if bound is not None:
            bound[rows] = _bound_stage(prog, fragments, part[3], np.asarray(colour))
    j, i = np.divmod(pixel, W)
    z = _fragment_depth(raster_win, triangles[tri[:n]], i, j)
    return EdgeFragments(rows=H - 1 - j, cols=i, rgb=rgb, depth=1.0 + z if reversed_z else z, bound=bound)


def _fragment_depth(win: np.ndarray, corners: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(N,) float64: each triangle's depth plane at the centre of window pixel (i, j), in the
    plane form :func:`raster.edge_fragments` tests it in (``win``'s z, as the rasterizer got it)."""
    x, y, z = (np.asarray(win[:, k], np.float64)[corners] for k in range(3))  # (N, 3) each
    e1x, e1y, e2x, e2y = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0], x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    area = e1x * e2y - e2x * e1y
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_area = np.where(area != 0, 1.0 / area, 0.0)
    px, py = i + 0.5 - x[:, 0], j + 0.5 - y[:, 0]
    b1 = (px * e2y - e2x * py) * inv_area
    b2 = (e1x * py - px * e1y) * inv_area
    return z[:, 0] + b1 * (z[:, 1] - z[:, 0]) + b2 * (z[:, 2] - z[:, 0])
