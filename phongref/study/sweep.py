"""Measuring what a configuration buys: its error against the exact surface, and its warm frame time.

A *setting* fixes what the user's scene fixes (the surface, the lighting,
the image size, the interpolation); a *candidate* is what the user chooses
(shading model, tessellation level, backend and precision).  :func:`measure`
renders every candidate of one setting: one frame each for the errors
(:mod:`phongref.study.metrics`), which also warms it up (JIT, shader
compilation, buffers), then ``repeats`` rounds in which every candidate
renders once in turn, so that all of them are timed side by side under the
same load; a candidate's time is the median of its rounds.  Times are frame
times as ``check`` reports them: render plus readback (GPU) or the CPU
reference's frame, without context creation, compilation or scene loading.

Errors depend only on the frames, which are deterministic: a rerun gives the
same errors exactly, and times within the machine's noise.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.analytic import Ellipsoid, Sphere, render_exact
from phongref.cpu_ref.mesh_type import Mesh
from phongref.cpu_ref.normals import corner_normals
from phongref.cpu_ref.solids import icosphere
from phongref.cpu_ref.scene import Scene
from phongref.study.metrics import Reference, errors

MODELS = ("flat", "gouraud", "phong")
LEVELS = tuple(range(8))  # icosphere:0 (20 triangles) to icosphere:7 (327680)
# backend name -> (renderer, precision); the GPU computes in float32
BACKENDS = {"gpu": ("gpu", "float32"), "cpu-float32": ("cpu", "float32"), "cpu-float64": ("cpu", "float64")}
INTERPOLATIONS = ("perspective", "screen")
SIZES = (256, 512, 1024)


@dataclass(frozen=True)
class Lighting:
    """A lighting set-up of the study: one point light, the seed's coefficients, exponent n."""

    name: str
    n: float
    light: tuple[float, float, float] = (0.0, 0.0, 2.0)


LIGHTINGS = {lighting.name: lighting for lighting in (
    Lighting("seed", 100.0),  # the seed's exponent and light position
    Lighting("matte", 10.0),
    Lighting("glossy", 1000.0),
)}

# The analytic surfaces and how their meshes are made from icosphere:N (vertices on the surface).
ELLIPSOID_RADII = (1.4, 0.6, 0.9)
SURFACES = {"sphere": Sphere(1.0), "ellipsoid": Ellipsoid(ELLIPSOID_RADII)}


@dataclass(frozen=True)
class Candidate:
    """What a user chooses: shading model, icosphere level, backend (with its precision)."""

    model: str
    level: int
    backend: str

    @property
    def renderer(self) -> str:
        return BACKENDS[self.backend][0]

    @property
    def precision(self) -> str:
        return BACKENDS[self.backend][1]


@dataclass(frozen=True)
class Measurement:
    """A candidate measured in one setting: its triangle count, warm frame time and errors."""

    candidate: Candidate
    triangles: int
    ms: float
    errors: dict[str, float | int | None]


def candidates(models: Iterable[str] = MODELS, levels: Iterable[int] = LEVELS,
               backends: Iterable[str] = tuple(BACKENDS)) -> list[Candidate]:
    """Every combination, models outermost."""
    return [Candidate(m, k, b) for m in models for k in levels for b in backends]


def surface_mesh(surface: str, level: int) -> str | Mesh:
    """The mesh of ``surface`` at ``level``: the built-in ``icosphere:N`` for the sphere; for the
    ellipsoid its vertices scaled by the radii (so they lie on it), with the seed's averaged normals."""
    if surface == "sphere":
        return f"icosphere:{level}"
    base = icosphere(level)
    positions = base.positions * np.asarray(ELLIPSOID_RADII)
    normals = corner_normals(positions, base.indices, base.offsets, "averaged")
    return Mesh(f"ellipsoid:{level}", positions, base.indices, base.offsets, normals)


def study_scene(lighting: Lighting, size: int, interpolation: str) -> Scene:
    """The seed's scene (camera, coefficients) with the study's light, exponent, size and interpolation."""
    from phongref.api import load_scene

    return load_scene({"image": {"width": size, "height": size}, "material": {"n": lighting.n},
                       "lights": {"points": [{"position": list(lighting.light)}]},
                       "shading": {"interpolation": interpolation}})


def reference(scene: Scene, surface: Ellipsoid) -> Reference:
    """The exact image of ``surface`` in ``scene`` (its camera, placement, lighting and size)."""
    from phongref.cpu_ref import pipeline

    prepared = pipeline.prepare(scene)
    return Reference.from_frames(render_exact(prepared, surface), render_exact(prepared, surface, "specular"))


def triangle_count(mesh: Mesh) -> int:
    """Triangles drawn: each polygon of k corners is a fan of k - 2."""
    return int(np.sum(np.diff(mesh.offsets) - 2))


def measure(scene: Scene, surface: Ellipsoid, chosen: Sequence[Candidate], mesh_of: Callable[[int], str | Mesh],
            repeats: int = 5, gl: str | None = None, tick: Callable[[], None] = lambda: None,
            over_image: tuple[str, ...] = ()) -> list[Measurement]:
    """Measure candidates in one setting, side by side.

    Parameters
    ----------
    scene : Scene               one model; its mesh and shading model are replaced per candidate
    surface : Ellipsoid         the exact surface its meshes approximate
    chosen : candidates
    mesh_of : level -> mesh     a built-in name or a Mesh
    repeats : int               timed rounds (>= 1); the time is their median
    gl : str, optional          the headless GL backend for GPU candidates
    tick : callable             called after every frame rendered (progress)
    over_image : metric names   also measured over the image, silhouette included (:func:`metrics.errors`)

    Returns
    -------
    list of Measurement, in ``chosen``'s order
    """
    from phongref.cpu_ref import pipeline

    ref = reference(scene, surface)
    meshes = {level: mesh_of(level) for level in sorted({c.level for c in chosen})}
    frames, results = [], []
    for c in chosen:
        prepared = pipeline.prepare(scene.with_overrides(shading={"model": c.model}, model={"mesh": meshes[c.level]}))
        draw = _frame_function(prepared, c, gl)
        frame = draw()  # also the warm-up
        tick()
        frames.append(draw)
        results.append((c, triangle_count(prepared.mesh), errors(frame.rgb, frame.alpha > 0.5, ref, over_image)))
        del frame
    times: list[list[float]] = [[] for _ in chosen]
    for _ in range(repeats):
        for draw, spent in zip(frames, times):
            start = time.perf_counter()
            draw()
            spent.append((time.perf_counter() - start) * 1e3)
            tick()
    return [Measurement(c, triangles, statistics.median(spent), errs)
            for (c, triangles, errs), spent in zip(results, times)]


def _frame_function(prepared, c: Candidate, gl: str | None) -> Callable:
    """A function that renders one frame of ``prepared`` as candidate ``c`` does, reusing its buffers."""
    from phongref.cpu_ref import pipeline

    if c.renderer == "cpu":
        options, target = pipeline.CpuOptions(precision=c.precision), pipeline.RasterTarget()
        return lambda: pipeline.render_with_geometry(prepared, options, target=target)[0]
    from phongref.gpu import context
    from phongref.gpu import render as gpu_render

    ctx = context.get_context(gl)
    return lambda: gpu_render.render(prepared, ctx)


# --- the study's sweep ------------------------------------------------------


@dataclass(frozen=True)
class Axes:
    """What ``phongref tradeoff`` sweeps; every axis may be restricted."""

    surfaces: tuple[str, ...] = ("sphere",)
    lightings: tuple[str, ...] = tuple(LIGHTINGS)
    sizes: tuple[int, ...] = SIZES
    interpolations: tuple[str, ...] = INTERPOLATIONS
    models: tuple[str, ...] = MODELS
    levels: tuple[int, ...] = LEVELS
    backends: tuple[str, ...] = tuple(BACKENDS)
    repeats: int = 5

    def settings(self) -> list[tuple[str, str, int, str]]:
        """(surface, lighting, size, interpolation) for every setting, in the order they run."""
        return [(s, li, z, i) for s in self.surfaces for li in self.lightings for z in self.sizes
                for i in self.interpolations]

    def frames(self) -> int:
        """Frames the sweep renders (for progress): one for the errors and ``repeats`` timed, per configuration."""
        return len(self.settings()) * len(self.models) * len(self.levels) * len(self.backends) * (1 + self.repeats)


# The quick preset: every axis, fewer values (the full sweep at 256, 512 and 1024 takes 7 to 20 min on two
# shared cores, by their load).
QUICK = Axes(sizes=(256,), levels=(0, 2, 4, 6), repeats=3)


def sweep(axes: Axes, gl: str | None = None, tick: Callable[[], None] = lambda: None) -> list[dict]:
    """Run the sweep; one record (a JSON-ready dict) per configuration, in the order measured."""
    records = []
    chosen = candidates(axes.models, axes.levels, axes.backends)
    for surface, lighting_name, size, interpolation in axes.settings():
        lighting = LIGHTINGS[lighting_name]
        scene = study_scene(lighting, size, interpolation)
        mesh_of = lambda level, s=surface: surface_mesh(s, level)  # noqa: E731
        for m in measure(scene, SURFACES[surface], chosen, mesh_of, axes.repeats, gl, tick):
            records.append(record(m, surface=surface, lighting=lighting_name, n=lighting.n, size=size,
                                  interpolation=interpolation))
    return records


def record(m: Measurement, **setting) -> dict:
    """A measurement as a JSON-ready dict: the setting, the candidate, triangles, ms and the errors."""
    c = m.candidate
    return {**setting, "model": c.model, "level": c.level, "backend": c.backend, "renderer": c.renderer,
            "precision": c.precision, "triangles": m.triangles, "ms": round(m.ms, 3), **m.errors}
