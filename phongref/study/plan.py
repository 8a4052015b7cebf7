"""``phongref plan``: the cheapest configuration whose error against the exact surface stays under a bound.

For the scene's own camera, placement, lighting, interpolation and size,
every candidate (shading model x ``icosphere:N`` x backend and precision,
:mod:`phongref.study.sweep`) is rendered and measured against the exact
image of the sphere the scene's mesh approximates; the plan is the candidate
with the smallest measured frame time among those whose error (``rms``,
``max`` or ``flip``, :mod:`phongref.study.metrics`) is at most the bound,
and the runner-up the next one.  The error is over the image by default
(``over = "image"``: every pixel either image covers, so a silhouette the
mesh gets wrong counts as the value it shows or misses), or over the pixels
both cover (``over = "both"``, the shading alone, as ``tradeoff`` reports
it); the output says which.  Nothing is extrapolated: a scene whose exact
image phongref cannot compute is refused (:func:`exact_surface`), and so is
one where a bound would be met on no pixel (:func:`require_pixels`).

Measurements are cached, one JSON file per scene and candidate, named by a
digest of everything that determines them (:func:`cache_key`): the parts of
the scene that change the image, the candidate, the GL backend asked for,
the package version and the machine.  The folder is
``$XDG_CACHE_HOME/phongref/plan`` (``~/.cache/phongref/plan``); when that
cannot be written (a read-only or missing home), a private folder under the
temporary folder, as the JIT cache does (:mod:`phongref.runtime.jit_cache`);
when neither can, nothing is cached.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from phongref import __version__
from phongref.cpu_ref.analytic import Ellipsoid, surface_of
from phongref.runtime.errors import InputError
from phongref.cpu_ref.scene import SHADING_MODELS, Scene
from phongref.study import sweep

METRICS = ("rms", "max", "flip")
# What a plan's error is over: "image" (the pixels either image covers: silhouettes count)
# or "both" (the pixels both cover: the shading alone).
OVER = ("image", "both")


def exact_surface(scene: Scene) -> Ellipsoid:
    """The exact surface the scene's one model approximates.

    Raises
    ------
    InputError
        ``<scene>: no exact reference covers this scene: ...``, saying why: several
        models, a mesh that approximates no known surface (a cube, an OBJ file),
        or a shading model of the user's (the exact image lights with the built-in
        reflection model).
    """
    why = None
    if len(scene.models) != 1:
        why = f"it holds {len(scene.models)} models, an exact reference is for one"
    else:
        mesh = scene.model.mesh
        name = mesh if isinstance(mesh, str) else mesh.name
        if surface_of(name) is None:
            why = (f"its mesh {name} approximates no surface phongref computes exactly (the unit sphere, "
                   f"of icosphere:N and dodecahedron)")
        elif scene.shading.model not in SHADING_MODELS:
            why = f"its shading model {scene.shading.model} is not a built-in one, whose lighting the exact image uses"
    if why is not None:
        raise InputError(f"{scene.source}: no exact reference covers this scene: {why}; plan measures only against one")
    return surface_of(name)


def error_key(metric: str, over: str) -> str:
    """The measurement's errors entry a plan bounds: ``rms`` over both, ``image_rms`` over the image."""
    return metric if over == "both" else f"image_{metric}"


def scope(metric: str, over: str) -> str:
    """The error in words, as the output names it: ``rms over the image (silhouette pixels counted)``."""
    return (f"{metric} over the image (silhouette pixels counted)" if over == "image"
            else f"{metric} over the pixels both cover (silhouette pixels left out)")


def require_pixels(scene: Scene, surface: Ellipsoid) -> None:
    """Refuse a scene on whose pixels no candidate can be measured against the exact image.

    Raises
    ------
    InputError
        ``<scene>: ...: a plan's error would be over 0 pixels`` when the exact image
        covers no pixel (the model off-screen, behind the eye, beyond the far plane),
        or the eye is inside the surface with back faces culled (the exact image is the
        inside, which no candidate draws).
    """
    import numpy as np

    from phongref.cpu_ref import pipeline

    why = None
    if not sweep.reference(scene, surface).covered.any():
        why = "its exact image covers no pixel (the model is off-screen or behind the eye)"
    elif scene.shading.cull:
        t = pipeline.prepare(scene).transforms
        inv = np.linalg.inv(t.model)
        eye = (inv[:3, :3] @ t.eye + inv[:3, 3]) / np.asarray(surface.radii)
        if float(eye @ eye) < 1.0:
            why = "the eye is inside the sphere and back faces are culled, so no candidate draws a pixel of it"
    if why is not None:
        raise InputError(f"{scene.source}: {why}: a plan's error would be over 0 pixels")


def cache_key(scene: Scene, candidate: sweep.Candidate, gl: str | None = None) -> str:
    """A digest of what determines a candidate's measurement in ``scene``."""
    model = scene.model
    content = {
        "version": __version__, "machine": [platform.node(), platform.machine(), os.cpu_count()],
        "gl": gl or os.environ.get("PHONGREF_GL") or "auto",
        "image": dataclasses.asdict(scene.image), "camera": dataclasses.asdict(scene.camera),
        "model": {"rotate": model.rotate, "translate": model.translate, "normals": model.normals},
        "material": dataclasses.asdict(scene.material_of(model)), "lights": dataclasses.asdict(scene.lights),
        "shading": {k: getattr(scene.shading, k) for k in ("interpolation", "specular", "specular_eval", "cull")},
        "candidate": dataclasses.asdict(candidate),
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()


def cache_folder() -> Path | None:
    """Where measurements are cached (see the module's docstring); None when nothing can be written."""
    from phongref.runtime.jit_cache import own_temp_folder, writable

    home = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    if home and not home.startswith("~") and writable(Path(home) / "phongref" / "plan"):
        return Path(home) / "phongref" / "plan"
    # someone else's folder or a link could feed us measurements: only our own (else nothing)
    return own_temp_folder("phongref-plan")


@dataclass(frozen=True)
class Cache:
    """Measurements by key, one JSON file each; ``folder`` None: a cache that keeps nothing."""

    folder: Path | None

    def get(self, key: str) -> sweep.Measurement | None:
        if self.folder is None:
            return None
        try:
            data = json.loads((self.folder / f"{key}.json").read_text())
            return sweep.Measurement(sweep.Candidate(**data["candidate"]), data["triangles"], data["ms"],
                                     data["errors"])
        except (OSError, ValueError, KeyError, TypeError):
            return None  # missing, or damaged: measured again

    def put(self, key: str, m: sweep.Measurement) -> None:
        if self.folder is None:
            return
        from phongref.cpu_ref.output import replaced_atomically

        data = {"candidate": dataclasses.asdict(m.candidate), "triangles": m.triangles, "ms": m.ms,
                "errors": m.errors}
        try:
            with replaced_atomically(self.folder / f"{key}.json") as tmp:
                tmp.write_text(json.dumps(data))
        except OSError:
            pass  # a cache that cannot be written only costs the next run the measurement


@dataclass(frozen=True)
class Plan:
    """What ``plan`` found.

    chosen, runner_up : Measurement or None   the fastest and next fastest within the bound
    best : Measurement                        the smallest error measured (what is achievable)
    measured : list of Measurement            every candidate
    cached : int                              how many came from the cache
    over : "image" | "both"                   what the error is over (see :data:`OVER`)
    """

    metric: str
    max_error: float
    chosen: sweep.Measurement | None
    runner_up: sweep.Measurement | None
    best: sweep.Measurement
    measured: list[sweep.Measurement]
    cached: int
    over: str = "image"


def plan(scene: Scene, max_error: float, metric: str = "rms", *, models: Sequence[str] = sweep.MODELS,
         levels: Sequence[int] = sweep.LEVELS, backends: Sequence[str] = tuple(sweep.BACKENDS), repeats: int = 5,
         gl: str | None = None, cache: Cache | None = None, tick: Callable[[], None] = lambda: None,
         over: str = "image") -> Plan:
    """Measure the candidates in ``scene`` (those not cached) and choose.

    ``over``: "image" (the error over every pixel either image covers, silhouettes
    included) or "both" (over the pixels both cover).  A candidate that shares no
    pixel with the exact image meets no bound.

    Raises
    ------
    InputError
        For a scene no exact reference covers (:func:`exact_surface`), one on whose
        pixels nothing can be measured (:func:`require_pixels`), and one where no
        candidate shares a pixel with the exact image.
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    if over not in OVER:
        raise ValueError(f"over must be one of {OVER}, got {over!r}")
    surface = exact_surface(scene)
    require_pixels(scene, surface)
    key_of = error_key(metric, over)
    cache = cache or Cache(None)
    chosen = sweep.candidates(models, levels, backends)
    keys = [cache_key(scene, c, gl) for c in chosen]
    found = [cache.get(k) for k in keys]
    found = [m if m is not None and key_of in m.errors else None for m in found]  # measured before, without it
    missing = [c for c, m in zip(chosen, found) if m is None]
    if missing:
        fresh = iter(sweep.measure(scene, surface, missing, lambda level: f"icosphere:{level}", repeats, gl, tick,
                                   over_image=(metric,) if over == "image" else ()))
        for i, (key, m) in enumerate(zip(keys, found)):
            if m is None:
                found[i] = next(fresh)
                cache.put(key, found[i])
    if not any(m.errors["both"] for m in found):
        raise InputError(f"{scene.source}: no candidate covers a pixel the exact image covers: a plan's error "
                         f"would be over 0 pixels")
    within = sorted((m for m in found if m.errors["both"] and m.errors[key_of] <= max_error), key=lambda m: m.ms)
    best = min(found, key=lambda m: (not m.errors["both"], m.errors[key_of], m.ms))
    return Plan(metric, max_error, within[0] if within else None, within[1] if len(within) > 1 else None,
                best, found, len(chosen) - len(missing), over)


def describe(m: sweep.Measurement, metric: str, over: str = "both") -> str:
    """``phong, icosphere:4 (5120 triangles), gpu (float32): rms 3.1e-04, 4.20 ms``."""
    c = m.candidate
    return (f"{c.model}, icosphere:{c.level} ({m.triangles} triangles), {c.renderer} ({c.precision}): "
            f"{metric} {m.errors[error_key(metric, over)]:.3g}, {m.ms:.2f} ms")


def as_json(p: Plan, source: str) -> dict:
    """The plan as one JSON document (``phongref plan --json``)."""
    rec = lambda m: None if m is None else sweep.record(m)  # noqa: E731
    return {"scene": source, "metric": p.metric, "over": p.over, "max_error": p.max_error, "met": p.chosen is not None,
            "chosen": rec(p.chosen), "runner_up": rec(p.runner_up), "best": rec(p.best), "cached": p.cached,
            "candidates": [rec(m) for m in p.measured]}
