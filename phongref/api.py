"""The Python API: load a scene, render it on either backend, compare two images.

::

    import phongref

    scene = phongref.load_scene("seed.toml", shading={"model": "gouraud"})
    gpu = phongref.render(scene, "gpu", size=(256, 256))
    cpu = phongref.render(scene, "cpu", size=(256, 256))
    result = phongref.compare(gpu, cpu)
    assert result.passed, result

The command line (``phongref render``) and the pytest plugin render through
:func:`render`; :func:`compare` applies the rules of ``phongref check``, with
check's own code: against a CPU render (which carries its bound image) it
gives check's verdict and counts.

Arguments of the wrong type, shape or dtype raise ``ValueError`` naming the
argument; an unusable scene, mesh or shader raises
:class:`phongref.InputError` (a ``ValueError`` too) with the one-line message
the command line prints.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phongref.runtime.errors import InputError
from phongref.cpu_ref.provenance import CPU_RENDERER
from phongref.cpu_ref.scene import Scene
from phongref.cpu_ref.scene_file import SECTIONS, parse_scene, parse_toml, read_scene_document

if TYPE_CHECKING:
    import numpy as np

    from phongref.cpu_ref.mesh_type import Mesh
    from phongref.validate.compare import Comparison

BACKENDS = ("gpu", "cpu")


@dataclass(frozen=True, eq=False)
class Image:
    """A rendered frame, row 0 at the top of the view.

    Attributes
    ----------
    rgba : (H, W, 4) float32, C-contiguous
        R, G, B not clamped (0 on the background); A is 1 where covered.
    depth : (H, W) float32
        Window depth in [0, 1]; 1 on the background.
    coverage : (H, W) bool
        Where a polygon covers the pixel centre.
    backend : str
        "gpu" or "cpu".
    renderer : str
        GL_RENDERER for GPU frames, "phongref CPU reference" for CPU ones.
    scene : Scene or None
        The scene it was rendered from; lets :func:`compare` find edge pixels.
    edges : (H, W) bool or None
        CPU renders: the pixels whose centre lies within the edge margin of a
        drawn edge (4 steps of the sub-pixel grid the reference snapped to:
        4/256 px on the default 8 bits, ``phongref.validate.compare.edge_margin``),
        the ones :func:`compare` gives the edge allowance.
    edge_fragments : EdgeFragments or None
        CPU renders: what the triangles near those pixels give there
        (:class:`phongref.cpu_ref.pipeline.EdgeFragments`); :func:`compare`
        accepts an edge pixel that shows one of them.
    silhouette : (H, W) bool or None
        CPU renders: the pixels within the same margin of a silhouette edge
        (``WindowGeometry.silhouette_pixels``), the only ones where
        :func:`compare` lets the other image's coverage differ.
    bound : (H, W, 3) float64 or None
        CPU renders (``render(..., bound=True)``, the default): per pixel and
        channel, the bound on what float32 rounding on a GLSL-conformant GPU
        can do to the value (``Frame.bound``, 0 on the background): the
        allowance :func:`compare` gives where it exceeds the 1e-3 floor, and
        what makes a pixel unverifiable, as ``phongref check``.
    depth_bound : (H, W) float or None
        CPU renders: check's allowance on ``|GPU depth - CPU depth|`` per pixel
        (:func:`phongref.validate.depth.scene_depth_bound`, each pixel's own
        plane's gradient included).
    """

    rgba: np.ndarray
    depth: np.ndarray
    coverage: np.ndarray
    backend: str = ""
    renderer: str = ""
    scene: Scene | None = None
    edges: np.ndarray | None = field(default=None, repr=False)
    edge_fragments: Any = field(default=None, repr=False)
    silhouette: np.ndarray | None = field(default=None, repr=False)
    bound: np.ndarray | None = field(default=None, repr=False)
    depth_bound: np.ndarray | None = field(default=None, repr=False)
    _made_with: dict[str, Any] = field(default_factory=dict, repr=False)  # options or shaders, for provenance

    @property
    def rgb(self) -> np.ndarray:
        """(H, W, 3) float32 view of the colour channels."""
        return self.rgba[..., :3]

    @property
    def width(self) -> int:
        return self.rgba.shape[1]

    @property
    def height(self) -> int:
        return self.rgba.shape[0]

    @property
    def frame(self):
        """The image as the pipeline's :class:`phongref.cpu_ref.output.Frame` (views, no copy)."""
        return _frame(self)

    def provenance(self) -> dict[str, str] | None:
        """The metadata an EXR of this image carries (:mod:`phongref.cpu_ref.provenance`);
        None for an image not made by :func:`render`."""
        from phongref.cpu_ref import provenance

        if self.scene is None or self.backend not in BACKENDS:
            return None
        if self.backend == "cpu":
            return provenance.cpu_attributes(self.scene, self._made_with["options"])
        from phongref.gpu import programs

        digest = programs.shader_digest(self.scene, self._made_with["vert"], self._made_with["frag"])
        return provenance.attributes(self.scene, self.renderer, shader_sha256=digest)

    def save(self, path: str | Path) -> Path:
        """Write the image as EXR (float32 R, G, B, A, Z, with :meth:`provenance`) or PNG
        (8-bit RGBA), atomically."""
        from phongref.cpu_ref.output import write_image

        return write_image(self.frame, path, self.provenance())


def load_scene(source: str | Path | Mapping[str, Any], *, mesh_dirs: Sequence[str | Path] = (),
               **overrides: Mapping[str, Any]) -> Scene:
    """A validated scene from a file, a TOML text or a dict, with sections overridden.

    Parameters
    ----------
    source : path, TOML text or mapping
        A ``Path`` or a string naming a ``.toml`` file (OBJ paths in it are
        relative to it); a string holding TOML text; or a mapping shaped like
        the TOML document (``{"shading": {"model": "flat"}}``, OBJ paths
        relative to the current folder).
    mesh_dirs : paths, optional
        Folders OBJ paths may lead into besides the scene file's (or the
        current folder); also ``$PHONGREF_MESH_PATH``.  Any other is refused.
    **overrides : mapping per section
        Keys replacing the source's, e.g. ``image={"width": 64}``; validated
        with the same rules as the file.

    Raises
    ------
    InputError
        One line naming the source, the section and key, and what was expected.
    """
    for name, value in overrides.items():
        if name not in SECTIONS:
            raise ValueError(f"load_scene: unknown section {name!r}; expected one of {', '.join(SECTIONS)}")
        if not isinstance(value, Mapping):
            raise ValueError(f"load_scene: {name}= must be a mapping of keys to values, got {type(value).__name__}")
    if isinstance(source, Mapping):
        return parse_scene(_merged(dict(source), overrides), "<dict>", Path.cwd(), tuple(mesh_dirs))
    if isinstance(source, str) and _is_toml_text(source):
        doc = parse_toml(source, "<toml text>")
        return parse_scene(_merged(doc, overrides), "<toml text>", Path.cwd(), tuple(mesh_dirs))
    if not isinstance(source, (str, Path)):
        raise ValueError(f"load_scene: source must be a path, TOML text or a mapping, got {type(source).__name__}")
    path = Path(source)
    return parse_scene(_merged(read_scene_document(path), overrides), str(path), path.parent, tuple(mesh_dirs))


def _is_toml_text(text: str) -> bool:
    """A string is TOML text unless it looks like a file name (one line, ending in .toml)."""
    return "\n" in text or "=" in text or "[" in text.lstrip()[:1]


def _merged(doc: dict, overrides: Mapping[str, Mapping[str, Any]]) -> dict:
    doc = dict(doc)
    for name, values in overrides.items():
        section = doc.get(name, {})
        doc[name] = {**section, **values} if isinstance(section, dict) else dict(values)
    return doc


def _scene(scene: Scene | str | Path | Mapping[str, Any]) -> Scene:
    return scene if isinstance(scene, Scene) else load_scene(scene)


def render(scene: Scene | str | Path | Mapping[str, Any], backend: str = "gpu", *,
           model: str | Path | None = None, uniforms: Mapping[str, Any] | None = None,
           defines: Mapping[str, Any] | None = None,
           vert: str | Path | None = None, frag: str | Path | None = None,
           size: tuple[int, int] | None = None, mesh: Mesh | Any | None = None,
           precision: str = "float64", primitive: str = "triangles", evaluation: str = "direct",
           threads: int | None = None, gl: str | None = None, subpixel_bits: int | None = None,
           bound: bool = True) -> Image:
    """Render a scene on the GPU (GLSL, headless) or the CPU reference.

    Parameters
    ----------
    scene : Scene, or anything :func:`load_scene` takes
    backend : "gpu" | "cpu"
    model : str, optional
        The shading model: a built-in name, or your own as ``"path/to/toon.py:Toon"``
        (relative to the current folder): its GLSL program on the GPU, its CPU
        twin (:mod:`phongref.cpu_ref.programs`) on the CPU.
    uniforms : mapping, optional
        The model's own uniforms, ``{"u_bands": 4}``, added to the scene's ``[uniforms]``.
    defines : mapping, optional
        Program defines, ``{"BANDS": 4}`` (``True``: 1), added to the scene's ``[defines]``.
    vert, frag : path, optional
        Your own GLSL stages replacing the shading model's (GPU only); the
        interface is documented in :mod:`phongref.gpu.programs`.
    size : (width, height), optional
        Overrides the scene's image size: integers from 1 to 8192
        (:data:`phongref.runtime.limits.MAX_IMAGE_SIZE`), as in scene files.
    mesh : Mesh or trimesh.Trimesh, optional
        Replaces the mesh of a one-model scene (see :func:`mesh_from_arrays`).
    precision, primitive, evaluation : str
        The CPU reference's switches: "float64" | "float32", "triangles" |
        "polygons", "direct" | "incremental".
    threads : int, optional
        The CPU reference's thread count for this frame; default ``--threads``
        or ``$PHONGREF_THREADS``, else :func:`phongref.runtime.threads.default_threads`.
    gl : "auto" | "egl" | "osmesa", optional
        The headless GL backend; default ``$PHONGREF_GL``, else auto.
    subpixel_bits : int, optional
        The sub-pixel bits the CPU reference snaps vertices to (1 to 10):
        the GL_SUBPIXEL_BITS of the driver whose coverage it is to predict;
        default llvmpipe's 8.
    bound : bool
        CPU renders: carry the float32 bound image (``Image.bound``), so that
        :func:`compare` applies check's rules to this image as the reference
        (check's depth allowance, ``Image.depth_bound``, comes either way);
        False skips it: a plain frame, about 4x faster on the seed's scene
        (docs/api.md), and :func:`compare` falls back to the scene's wider
        frame-level bound.

    Returns
    -------
    Image

    Raises
    ------
    InputError
        Also for a frame whose estimated memory exceeds the memory available
        (:func:`phongref.runtime.limits.check_frame_memory`), before anything is allocated.

    Notes
    -----
    One GL context serves the process: it is created on the first GPU render
    and reused.  The first render also raises glibc's malloc thresholds for
    the process (:mod:`phongref.runtime.allocator`), so that frame-sized
    arrays reuse memory instead of faulting in fresh pages every frame.
    """
    from phongref.cpu_ref import pipeline
    from phongref.runtime import limits

    if backend not in BACKENDS:
        raise ValueError(f"render: backend must be one of {BACKENDS}, got {backend!r}")
    scene = with_model(_scene(scene), model, uniforms, defines)
    if size is not None:
        width, height = _size(size)
        scene = scene.with_overrides(image={"width": width, "height": height})
    if backend == "cpu" and (vert is not None or frag is not None):
        raise ValueError("render: vert= and frag= are GLSL stages; they need backend='gpu'")
    options = pipeline.CpuOptions(primitive=primitive, precision=precision, evaluation=evaluation,
                                  subpixel_bits=subpixel_bits)
    limits.check_frame_memory(scene.image.width, scene.image.height)
    _tune_process()
    if mesh is not None:  # the only model's mesh; a scene of several models says so
        scene = scene.with_overrides(model={"mesh": _mesh(mesh)})
    prepared = pipeline.prepare(scene)
    if backend == "cpu":
        from phongref.runtime.threads import render_threads

        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise ValueError(f"render: threads must be an integer >= 1, got {threads!r}")
        from phongref.validate.cases import cpu_render
        from phongref.validate.compare import edge_margin

        target = _raster_target()
        with render_threads(threads=threads):
            frame, geometry = pipeline.render_frame(prepared, options, target=target,
                                                    edge_margin=edge_margin(options.snap_bits), bound=bound)
        # check's CPU render (edge pixels, silhouette, depth allowance), read before the target is reused
        cpu = cpu_render(prepared, options, frame, geometry, target)
        return _image(frame, "cpu", CPU_RENDERER, scene, cpu.edge, {"options": options}, cpu.fragments,
                      cpu.silhouette, frame.bound, cpu.depth_bound)
    from phongref.gpu import context
    from phongref.gpu import render as gpu_render

    ctx = context.get_context(gl)
    frame = gpu_render.render(prepared, ctx, vert=vert, frag=frag)
    return _image(frame, "gpu", ctx.info["GL_RENDERER"], scene, None, {"vert": vert, "frag": frag})


def with_model(scene: Scene, model: str | Path | None = None, uniforms: Mapping[str, Any] | None = None,
               defines: Mapping[str, Any] | None = None, base_dir: Path | None = None) -> Scene:
    """The scene with another shading model (a user model's file relative to ``base_dir``,
    default the current folder) and more uniforms and defines, validated as in a scene file."""
    from phongref.cpu_ref.scene_file import Where, define_value, shading_model, uniform_value

    shading = {}
    if model is not None:
        try:
            shading["model"] = shading_model(str(model), base_dir)
        except InputError as exc:
            raise InputError(f"model={str(model)!r}: {exc}") from None
    for name, values in (("uniforms", uniforms), ("defines", defines)):
        if values is not None and not isinstance(values, Mapping):
            raise ValueError(f"render: {name}= must be a mapping of names to values, got {type(values).__name__}")
    where = Where("render", None)
    given = {k: v for k, v in (uniform_value(k, list(v) if isinstance(v, tuple) else v, where)
                                for k, v in (uniforms or {}).items())}
    defined = dict(define_value(k, v, where) for k, v in (defines or {}).items())
    return scene.with_overrides(shading=shading, uniforms=given, defines=defined)


def _size(size: Any) -> tuple[int, int]:
    """(width, height) checked by the one image-size rule (limits.check_image_size)."""
    from phongref.runtime import limits

    if not isinstance(size, Sequence) or len(size) != 2:
        raise ValueError(f"render: size must be (width, height), two integers from 1 to {limits.MAX_IMAGE_SIZE}, "
                         f"got {size!r}")
    try:
        return limits.check_image_size(size[0], size[1])
    except InputError as exc:
        raise InputError(f"render: size must be (width, height) within the cap: {exc}") from None


@functools.cache
def _tune_process() -> None:
    from phongref.runtime.allocator import reuse_freed_memory

    reuse_freed_memory()


@functools.cache
def _raster_target():
    """The CPU rasterizer's buffers, reused across API renders (frames never alias them)."""
    from phongref.cpu_ref.pipeline import RasterTarget

    return RasterTarget()


def _image(frame, backend: str, renderer: str, scene: Scene, edges, made_with: dict[str, Any],
           edge_fragments=None, silhouette=None, bound=None, depth_bound=None) -> Image:
    """An Image from a pipeline Frame: contiguous RGBA, depth and coverage."""
    import numpy as np

    H, W = frame.alpha.shape
    rgba = np.empty((H, W, 4), np.float32)
    rgba[..., :3] = frame.rgb
    rgba[..., 3] = frame.alpha
    return Image(rgba, np.ascontiguousarray(frame.depth, dtype=np.float32), rgba[..., 3] > 0.5,
                 backend, renderer, scene, edges, edge_fragments=edge_fragments, silhouette=silhouette,
                 bound=bound, depth_bound=depth_bound, _made_with=made_with)


def _frame(image: Image):
    """The pipeline Frame of an Image (views), for the writers and the comparison rules."""
    from phongref.cpu_ref.output import Frame

    return Frame(rgb=image.rgb, alpha=image.rgba[..., 3], depth=image.depth, bound=image.bound)


# --- comparing --------------------------------------------------------------


def compare(a: Image | np.ndarray, b: Image | np.ndarray, *, threshold: float | None = None,
            relative: float | None = None, edges: np.ndarray | None = None,
            scene: Scene | str | Path | Mapping[str, Any] | None = None, bound: np.ndarray | None = None,
            unverifiable_above: float | None = None, allow_unverified: bool = False) -> Comparison:
    """Compare two images pixel by pixel with the rules of ``phongref check``.

    Parameters
    ----------
    a, b : Image, or arrays
        Images from :func:`render`, or arrays of the same size: (H, W, 4)
        RGBA (coverage where A > 0.5), (H, W, 3) RGB or (H, W) grey (every
        pixel covered); float, finite or not.
    threshold : float, optional
        The absolute floor per channel; default 1e-3.  Given without
        ``relative``, the threshold is absolute only.
    relative : float, optional
        A channel may also differ by ``relative * |b|`` (b is the reference);
        0: absolute only.  When neither is given, the default is ``check``'s,
        through its code (:func:`phongref.validate.cases.case_allowance`): the
        larger of 1e-3 and ``b``'s own bound image where ``b`` carries one (a
        CPU Image, ``Image.bound``), else, when a scene is known (``scene=``, or the scene
        an Image was rendered from), the scene's frame-level float32 rounding
        bound (:mod:`phongref.validate.bounds`); with neither, 1e-3 alone.
        Depth is compared where both cover a pixel, within
        :mod:`phongref.validate.depth`'s bound (``b``'s ``depth_bound`` where it
        is a CPU Image of the scene, else the scene's when one is known).
    edges : (H, W) bool, optional
        Pixels given the edge allowance (they pass when they match a pixel of
        the other image's 3x3 neighbourhood, both ways).  Default: the CPU
        reference's edge pixels for the scene (``scene=``, else the scene an
        Image was rendered from: its own when it is a CPU Image, within 4/256
        px of a drawn edge on the default 8 sub-pixel bits), which also pass
        when ``a`` leaves them uncovered or shows one of the reference's edge
        fragments there (coverage may differ only at the reference's
        silhouette pixels: on an edge two drawn triangles share, one of them
        covers the pixel); for plain arrays with no scene, the pixels whose
        3x3 neighbourhood in either image mixes covered and uncovered ones
        (silhouettes only).  Given ``edges``, and for plain arrays, every edge
        pixel may change coverage.
    bound : (H, W, 3) float, optional
        The allowance per pixel and channel where it exceeds ``threshold`` (b's
        float32 bound, >= 0), replacing the default (the frame's own bound
        image where ``b`` carries one, else the scene's derived frame-level
        bound or ``relative``).
    unverifiable_above : float, optional
        A pixel ``b`` covers is unverifiable where the bound in some channel
        exceeds this times max(1, |b|) (default 1/256, as ``check``).
    allow_unverified : bool
        Count unverifiable pixels without making the verdict UNVERIFIED.

    Returns
    -------
    Comparison
        ``verdict`` ("PASS", "FAIL" or "UNVERIFIED"), ``passed`` (the verdict
        is PASS), ``unverified``, and the metrics ``check`` reports.
    """
    import numpy as np

    from phongref.validate import compare as rules

    derive = threshold is None and relative is None
    threshold = rules.DEFAULT_THRESHOLD if threshold is None else _threshold(threshold)
    relative = 0.0 if relative is None else _threshold(relative, "relative")
    fa, fb = _as_frame(a, "a"), _as_frame(b, "b")
    if fa.alpha.shape != fb.alpha.shape:
        raise ValueError(f"compare: a and b differ in size: {fa.alpha.shape[::-1]} and {fb.alpha.shape[::-1]} (W, H)")
    fragments = silhouette = None
    if edges is not None:
        edges = np.asarray(edges)
        if edges.dtype != bool or edges.shape != fa.alpha.shape:
            raise ValueError(f"compare: edges must be an (H, W) bool array of the images' size {fa.alpha.shape}, "
                             f"got {edges.dtype} {edges.shape}")
    else:
        edges, fragments, silhouette = _find_edges(a, b, scene, fa, fb)
    known = _known_scene(a, b, scene)
    if derive and known is None:  # b's own bound image where it carries one, else the floor alone
        allowance = {}
    else:  # check's rule (validate.cases): b's bound image, else the scene's frame-level bound; a number replaces it
        from phongref.validate.cases import case_allowance

        allowance = case_allowance(known, fb, None if derive else relative)
    if bound is not None:
        allowance = {**allowance, "bound": bound}
    unverifiable = rules.UNVERIFIABLE if unverifiable_above is None else _threshold(unverifiable_above,
                                                                                     "unverifiable_above")
    return rules.compare(fa, fb, edges, threshold, fragments=fragments, unverifiable=unverifiable,
                         allow_unverified=allow_unverified, depth_bound=_depth_bound(known, b, fb),
                         silhouette=silhouette, **allowance)[0]


def _depth_bound(scene: Scene | None, b, reference) -> np.ndarray | None:
    """The depth allowance at the reference's pixels (phongref.validate.depth): check's own when
    ``b`` is a CPU render of the scene that carries it (``Image.depth_bound``), else from the
    scene's depth mode and corners when one is known, else None (the scene-free one)."""
    if scene is None:
        return None
    if isinstance(b, Image) and b.depth_bound is not None and b.scene == scene \
            and b.depth_bound.shape == reference.alpha.shape:
        return b.depth_bound
    from phongref.cpu_ref import pipeline
    from phongref.validate import depth

    prepared = pipeline.prepare(scene.with_overrides(image={"width": reference.alpha.shape[1],
                                                            "height": reference.alpha.shape[0]}))
    return depth.depth_bound(reference.depth, scene.camera.depth == "reversed", depth.corner_errors(prepared))


def _known_scene(a, b, scene) -> Scene | None:
    """``scene`` when given, else the scene an Image was rendered from (None: none)."""
    if scene is not None:
        return _scene(scene)
    return next((x.scene for x in (a, b) if isinstance(x, Image) and x.scene is not None), None)


def _threshold(value: Any, name: str = "threshold") -> float:
    import math

    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ValueError(f"compare: {name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _as_frame(x: Image | np.ndarray, name: str):
    """A pipeline Frame from an Image or an array; ValueError naming the argument otherwise."""
    import numpy as np

    if isinstance(x, Image):
        return _frame(x)
    try:
        array = np.asarray(x)
    except Exception:  # noqa: BLE001 - anything numpy cannot read is the caller's error
        raise ValueError(f"compare: {name} must be an Image or a float array, got {type(x).__name__}") from None
    if array.dtype.kind not in "fiu" or array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] not in (3, 4)):
        raise ValueError(f"compare: {name} must be an (H, W), (H, W, 3) or (H, W, 4) float array, "
                         f"got {array.dtype} {array.shape}")
    array = array.astype(np.float32)
    H, W = array.shape[:2]
    rgb = np.repeat(array[..., None], 3, axis=2) if array.ndim == 2 else array[..., :3]
    alpha = array[..., 3] if array.ndim == 3 and array.shape[2] == 4 else np.ones((H, W), np.float32)
    return _frame(Image(np.concatenate([rgb, alpha[..., None]], axis=2), np.ones((H, W), np.float32), alpha > 0.5))


def _find_edges(a, b, scene, fa, fb) -> tuple[np.ndarray, Any, np.ndarray | None]:
    """The edge pixels, the edge fragments and the silhouette pixels: of a scene's CPU render
    when one is known (the Image's own, or rendered here), else the pixels next to a change of
    coverage, None and None (every edge pixel may change coverage)."""
    import numpy as np

    scene = _known_scene(a, b, scene)
    H, W = fa.alpha.shape
    if scene is not None:
        stored = next((x for x in (a, b) if isinstance(x, Image) and x.edges is not None and x.scene == scene
                       and x.edges.shape == (H, W)), None)
        if stored is None:
            # the geometry only: the allowance is b's own bound image or the scene's frame-level one
            stored = render(scene.with_overrides(image={"width": W, "height": H}), "cpu", bound=False)
        return stored.edges, stored.edge_fragments, stored.silhouette
    covered = np.stack([fa.covered, fb.covered])
    padded = np.pad(covered, ((0, 0), (1, 1), (1, 1)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, (3, 3), axis=(1, 2))
    mixed = windows.any(axis=(-1, -2)) & ~windows.all(axis=(-1, -2))
    return mixed.any(axis=0), None, None


# --- meshes from arrays -----------------------------------------------------


def mesh_from_arrays(positions: Any, polygons: Any, *, offsets: Any = None, normals: Any = None,
                     name: str = "<arrays>") -> Mesh:
    """A mesh from numpy arrays.

    Parameters
    ----------
    positions : (V, 3) float
        Vertex positions, object space, finite.
    polygons : (P, k) int, a list of index sequences, or (M,) int with ``offsets``
        Vertex indices of each polygon (at least 3), counter-clockwise seen
        from outside.
    offsets : (P + 1,) int, optional
        With flat ``polygons``: polygon p is ``polygons[offsets[p]:offsets[p+1]]``.
    normals : (V, 3) or (M, 3) float, optional
        Per-vertex or per-corner normals (normalized here); default the seed's
        averaged vertex normals.
    name : str
        Shown in messages.

    Returns
    -------
    Mesh
    """
    import numpy as np

    from phongref.cpu_ref.mesh_type import Mesh
    from phongref.cpu_ref.normals import degenerate_polygons, vertex_normals

    P = _float_array(positions, "positions")
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise ValueError(f"mesh_from_arrays: positions must be a (V, 3) float array with V >= 1, got shape {P.shape}")
    indices, offs = _polygon_arrays(polygons, offsets)
    if indices.size and (indices.min() < 0 or indices.max() >= len(P)):
        bad = int(indices[(indices < 0) | (indices >= len(P))][0])
        raise ValueError(f"mesh_from_arrays: polygons: index {bad} is out of range for {len(P)} positions")
    degenerate = np.flatnonzero(degenerate_polygons(P, indices, offs))
    if degenerate.size:
        raise ValueError(f"mesh_from_arrays: polygons: polygon {int(degenerate[0])} has no area, so no normal")
    if normals is None:
        per_vertex = vertex_normals(P, indices, offs)
        corner = per_vertex[indices]
    else:
        n = _float_array(normals, "normals")
        if n.ndim != 2 or n.shape[1] != 3 or n.shape[0] not in (len(P), len(indices)):
            raise ValueError(f"mesh_from_arrays: normals must be (V, 3) = ({len(P)}, 3) or (M, 3) = "
                             f"({len(indices)}, 3), got shape {n.shape}")
        corner = n[indices] if n.shape[0] == len(P) and len(P) != len(indices) else n
        lengths = np.linalg.norm(corner, axis=1, keepdims=True)
        if np.any(lengths == 0):
            raise ValueError("mesh_from_arrays: normals: a used normal is the zero vector")
        corner = corner / lengths
    return Mesh(name, P, indices, offs, corner)


def mesh_from_trimesh(mesh: Any, *, use_normals: bool = False) -> Mesh:
    """A mesh from a ``trimesh.Trimesh`` (trimesh is optional, not a dependency).

    Its triangles become polygons; vertex normals follow the seed's rule
    (the unweighted average of the faces' normals) unless ``use_normals``
    takes trimesh's ``vertex_normals``.
    """
    if not (hasattr(mesh, "vertices") and hasattr(mesh, "faces")):
        raise ValueError(f"mesh_from_trimesh: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    normals = mesh.vertex_normals if use_normals else None
    return mesh_from_arrays(mesh.vertices, mesh.faces, normals=normals,
                            name=f"<trimesh {len(mesh.vertices)} vertices>")


def _mesh(mesh: Any) -> Mesh:
    from phongref.cpu_ref.mesh_type import Mesh

    if isinstance(mesh, Mesh):
        return mesh
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        return mesh_from_trimesh(mesh)
    raise ValueError(f"render: mesh must be a phongref Mesh or a trimesh.Trimesh, got {type(mesh).__name__}")


def _float_array(value: Any, name: str) -> np.ndarray:
    import numpy as np

    try:
        array = np.asarray(value)
    except Exception:  # noqa: BLE001
        raise ValueError(f"mesh_from_arrays: {name} must be a float array, got {type(value).__name__}") from None
    if array.dtype.kind not in "fiu":
        raise ValueError(f"mesh_from_arrays: {name} must be a float array, got dtype {array.dtype}")
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"mesh_from_arrays: {name} holds NaN or Inf")
    return array


def _polygon_arrays(polygons: Any, offsets: Any) -> tuple[np.ndarray, np.ndarray]:
    """(indices (M,), offsets (P + 1,)) int64 from any of the accepted forms."""
    import numpy as np

    def ints(value, what):
        array = np.asarray(value)
        if array.dtype.kind not in "iu":
            raise ValueError(f"mesh_from_arrays: {what} must be integers, got dtype {array.dtype}")
        return array.astype(np.int64)

    if offsets is not None:
        indices, offs = ints(polygons, "polygons"), ints(offsets, "offsets")
        if indices.ndim != 1 or offs.ndim != 1 or len(offs) < 2 or offs[0] != 0 or offs[-1] != len(indices):
            raise ValueError("mesh_from_arrays: with offsets, polygons must be (M,) and offsets (P + 1,) "
                             "running from 0 to M")
    elif isinstance(polygons, np.ndarray) or (isinstance(polygons, Sequence) and polygons
                                              and all(isinstance(p, Sequence) or isinstance(p, np.ndarray)
                                                      for p in polygons)
                                              and len({len(p) for p in polygons}) == 1):
        array = ints(polygons, "polygons")
        if array.ndim != 2:
            raise ValueError(f"mesh_from_arrays: polygons must be (P, k), a list of index lists, or (M,) with "
                             f"offsets=, got shape {array.shape}")
        indices = array.reshape(-1)
        offs = np.arange(0, array.size + 1, max(array.shape[1], 1), dtype=np.int64)
    elif isinstance(polygons, Sequence) and polygons:
        parts = [ints(p, "polygons") for p in polygons]
        if any(p.ndim != 1 for p in parts):
            raise ValueError("mesh_from_arrays: polygons must be a list of index lists")
        indices = np.concatenate(parts)
        offs = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    else:
        raise ValueError(f"mesh_from_arrays: polygons must be (P, k) ints or a list of index lists, "
                         f"got {type(polygons).__name__}")
    if len(offs) < 2:
        raise ValueError("mesh_from_arrays: polygons: no polygon given")
    if np.any(np.diff(offs) < 3):
        bad = int(np.flatnonzero(np.diff(offs) < 3)[0])
        raise ValueError(f"mesh_from_arrays: polygons: polygon {bad} has fewer than 3 corners")
    return indices, offs
