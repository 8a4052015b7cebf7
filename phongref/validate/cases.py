"""Running a ``phongref check`` case: render a scene on both backends and compare.

:func:`run_case` renders one scene on the GPU (a warm, timed frame) and with
the CPU reference, snapped to the context's sub-pixel bits
(:func:`driver_options`), and compares them (:func:`compare_case`) under the
scene's threshold (:func:`scene_bounds`).  check's workers run every case
through it (:mod:`phongref.validate.workers`, which bound the GPU frame by
``--timeout``), and so does ``phongref watch``, so that a watched scene passes
or fails by check's rules; the pytest plugin uses the steps.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from phongref.cpu_ref import pipeline, provenance
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.programs import model_label
from phongref.cpu_ref.scene import Scene

from phongref.gpu import programs
from phongref.gpu import render as gpu_render
from . import bounds, compare, depth, suspect
from .results import Case, CaseResult, cpu_peak


def _timed_ms(fn, *args, **kwargs):
    """(fn's result, its time in milliseconds)."""
    start = time.perf_counter()
    result = fn(*args, **kwargs)
    return result, (time.perf_counter() - start) * 1e3


def warm_gpu_frame(prepared: pipeline.PreparedScene, ctx, vert=None, frag=None) -> tuple[Frame, float]:
    """(the GPU frame, its time in milliseconds): rendered once to warm up (shader compile,
    allocations), then timed on a second render."""
    gpu_render.render(prepared, ctx, vert=vert, frag=frag)
    return _timed_ms(gpu_render.render, prepared, ctx, vert=vert, frag=frag)


@dataclass(frozen=True)
class CpuRender:
    """The CPU reference's part of a case; made in a worker process with --jobs.

    frame : Frame
    edge : (H, W) bool   pixels within the edge margin (compare.edge_margin of the
                         options' sub-pixel bits) of a drawn edge
    ms : float           warm frame time
    options : CpuOptions the switches it was rendered with
    fragments : EdgeFragments   what nearby triangles give at the edge pixels
    depth_bound : (H, W) float  the allowance on |GPU depth - CPU depth| per pixel
                                (:func:`phongref.validate.depth.scene_depth_bound`); None: the scene-free one
    silhouette : (H, W) bool    pixels within the edge margin of a silhouette edge, the only
                                ones whose coverage may differ (None: every edge pixel's may)
    """

    frame: Frame
    edge: np.ndarray
    ms: float
    options: pipeline.CpuOptions = pipeline.CpuOptions()
    fragments: pipeline.EdgeFragments | None = None
    depth_bound: np.ndarray | None = None
    silhouette: np.ndarray | None = None


def render_cpu(prepared: pipeline.PreparedScene, options: pipeline.CpuOptions,
               target: pipeline.RasterTarget | None = None) -> CpuRender:
    """Render the CPU reference with its edge pixels, silhouette pixels, edge fragments and float32
    bound image (``frame.bound``), then time a warm frame.

    The first render is the warm-up of the timed one: it runs every kernel the timed frame
    runs (compiling them in a fresh process) and sizes the target's buffers.  Given a
    ``target`` a caller keeps warm across frames (``phongref watch``), the kernels and
    buffers are warm already: the one render, edge fragments included, is the timed frame."""
    margin = compare.edge_margin(options.snap_bits)
    if target is None:
        target = pipeline.RasterTarget()
        frame, geometry = pipeline.render_with_geometry(prepared, options, target=target, edge_margin=margin,
                                                        bound=True)
        _, ms = _timed_ms(pipeline.render_with_geometry, prepared, options, target=target)
    else:
        (frame, geometry), ms = _timed_ms(pipeline.render_with_geometry, prepared, options, target=target,
                                          edge_margin=margin, bound=True)
    return cpu_render(prepared, options, frame, geometry, target, ms)


def cpu_render(prepared: pipeline.PreparedScene, options: pipeline.CpuOptions, frame: Frame,
               geometry: pipeline.WindowGeometry, target: pipeline.RasterTarget, ms: float = 0.0) -> CpuRender:
    """The :class:`CpuRender` of a frame just drawn into ``target`` by ``render_with_geometry(prepared,
    options, target=target, edge_margin=compare.edge_margin(options.snap_bits), bound=True)``: its
    edge pixels, silhouette pixels and depth allowance (read from ``target.prim_id``, so before the
    target draws another frame).  :func:`render_cpu` makes check's this way, and so does the API's
    CPU render (``phongref.render(..., "cpu")``), so that both compare by the same rules."""
    margin = compare.edge_margin(options.snap_bits)
    H, W = frame.alpha.shape
    return CpuRender(frame, geometry.edge_pixels(H, W, margin), ms, options, geometry.edge_fragments,
                     depth.scene_depth_bound(prepared, frame.depth, geometry, target.prim_id, options.snap_bits),
                     silhouette=geometry.silhouette_pixels(H, W, margin))


def driver_options(options: pipeline.CpuOptions, ctx) -> pipeline.CpuOptions:
    """``options`` with the context's sub-pixel precision (GL_SUBPIXEL_BITS) unless they name
    one, so that the CPU reference predicts the coverage of the driver being checked (at most
    MAX_SUBPIXEL_BITS: a finer grid than that moves edges by less than the edge margin)."""
    from phongref.cpu_ref.raster import MAX_SUBPIXEL_BITS

    if options.subpixel_bits is not None:
        return options
    bits = min(int(ctx.info["GL_SUBPIXEL_BITS"]), MAX_SUBPIXEL_BITS)
    return dataclasses.replace(options, subpixel_bits=bits)


def scene_bounds(scene: Scene, relative: float | None = None) -> tuple[float, tuple[float, float, float]]:
    """(relative, scale) parts of a scene's threshold, scale per channel (R, G, B): derived from
    float32 rounding (phongref.validate.bounds) when ``relative`` is None, else ``relative`` and no
    scale part."""
    if relative is None:
        b = bounds.derived(scene)
        return b.relative, b.scale
    return relative, (0.0, 0.0, 0.0)


def case_allowance(scene: Scene, cpu: Frame, relative: float | None = None) -> dict:
    """compare.compare's allowance keywords for a case: ``relative`` None, the CPU frame's own bound
    image where it carries one (``bound`` left to compare), else the scene's derived frame-level parts
    (``relative``, ``scale``); a number, ``bound`` = that times |CPU value| and nothing else."""
    if relative is not None:
        return {"relative": relative, "bound": compare.allowance_image(cpu.rgb, relative, 0.0)}
    if cpu.bound is not None:
        return {}
    rel, scale = scene_bounds(scene)
    return {"relative": rel, "scale": scale}


def compare_case(path: Path, scene: Scene, renderer: str, gpu: Frame, gpu_ms: float, cpu: CpuRender,
                 threshold: float, min_coverage: int = compare.DEFAULT_MIN_COVERAGE,
                 vert: Path | None = None, frag: Path | None = None, relative: float | None = None,
                 unverifiable: float | None = compare.UNVERIFIABLE, allow_unverified: bool = False) -> CaseResult:
    """Compare a GPU frame with the CPU reference's render of the same scene.

    ``relative`` None: the CPU frame's bound image on top of ``threshold`` (``Frame.bound``;
    where it has none, the scene's derived frame-level bound); a number: that relative part
    and no other (0: absolute only).  ``unverifiable``, ``allow_unverified``: as
    :func:`phongref.validate.compare.compare`."""
    allowance = case_allowance(scene, cpu.frame, relative)
    result, diff = compare.compare(gpu, cpu.frame, cpu.edge, threshold, min_coverage, fragments=cpu.fragments,
                                   unverifiable=unverifiable, allow_unverified=allow_unverified,
                                   depth_bound=cpu.depth_bound, silhouette=cpu.silhouette, **allowance)
    mask = compare.unverifiable_pixels(cpu.frame, unverifiable, **allowance) if result.unverified else None
    case = Case(
        scene=str(path),
        shading=model_label(scene.shading.model),
        interpolation=scene.shading.interpolation,
        renderer=renderer,
        comparison=result,
        gpu_ms=gpu_ms,
        cpu_ms=cpu.ms,
        specular=scene.shading.specular,
        vert=None if vert is None else str(vert),
        frag=None if frag is None else str(frag),
        cpu_peak=cpu_peak(cpu.frame),
        # Only where a pixel fails: a case failing on its coverage count alone (an empty frame)
        # has no pixel to suspect either side of.
        worst=suspect.worst_pixel(scene, gpu, cpu.frame, result.max_x, result.max_y, result.max_channel)
        if result.nfail or result.depth_mismatch or result.nonfinite else None,
    )
    gpu_attributes = provenance.attributes(scene, renderer, shader_sha256=programs.shader_digest(scene, vert, frag))
    return CaseResult(case, gpu, cpu.frame, diff, cpu.edge, gpu_attributes,
                      provenance.cpu_attributes(scene, cpu.options), unverified=mask)


GpuFrame = Callable[[pipeline.PreparedScene], tuple[Frame, float]]


def run_case(path: Path, scene: Scene, ctx, options: pipeline.CpuOptions, vert, frag,
             threshold: float, min_coverage: int = compare.DEFAULT_MIN_COVERAGE,
             relative: float | None = None, gpu_frame: GpuFrame | None = None,
             unverifiable: float | None = compare.UNVERIFIABLE, allow_unverified: bool = False,
             target: pipeline.RasterTarget | None = None) -> CaseResult:
    """Render one scene on both backends, in this process, and compare; the CPU reference
    snaps to the context's sub-pixel bits.

    Parameters
    ----------
    path : Path                 the scene's file, as the case names it
    ctx : moderngl.Context      the GPU frame's context; its driver gives the sub-pixel bits and the renderer
    options : CpuOptions        the CPU reference's switches
    vert, frag : Path or None   user shader files
    threshold, min_coverage, relative, unverifiable, allow_unverified
        as :func:`compare_case`
    gpu_frame : prepared -> (Frame, ms), optional
        makes the GPU frame on ``ctx``'s driver (default :func:`warm_gpu_frame` on ``ctx``);
        check's workers bound it by ``--timeout`` and replace a context that fails
    target : RasterTarget, optional
        the CPU reference's buffers, kept warm by a caller that runs case after case
        (``phongref watch``; :func:`render_cpu`)
    """
    options = driver_options(options, ctx)
    renderer = ctx.info["GL_RENDERER"]
    prepared = pipeline.prepare(scene)  # one mesh and one set of matrices for both
    if gpu_frame is None:
        frame, gpu_ms = warm_gpu_frame(prepared, ctx, vert, frag)
    else:
        frame, gpu_ms = gpu_frame(prepared)
    return compare_case(path, scene, renderer, frame, gpu_ms, render_cpu(prepared, options, target),
                        threshold, min_coverage, vert, frag, relative, unverifiable, allow_unverified)
