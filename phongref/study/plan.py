"""``phongref plan``: the cheapest configuration whose error against the exact surface stays under a bound.

For the scene's own camera, placement, lighting, interpolation and size,
every candidate (shading model x ``icosphere:N`` x backend and precision,
:mod:`phongref.study.sweep`) is rendered and measured against the exact
image of the sphere the scene's mesh approximates; the plan is the candidate
with the smallest measured frame time among those whose error (``rms``,
``max`` or ``flip``, :mod:`phongref.study.metrics`) is at most the bound,
and the runner-up the next one.  Nothing is extrapolated: a scene whose
exact image phongref cannot compute is refused (:func:`exact_surface`).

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
    """

    metric: str
    max_error: float
    chosen: sweep.Measurement | None
    runner_up: sweep.Measurement | None
    best: sweep.Measurement
    measured: list[sweep.Measurement]
    cached: int


def plan(scene: Scene, max_error: float, metric: str = "rms", *, models: Sequence[str] = sweep.MODELS,
         levels: Sequence[int] = sweep.LEVELS, backends: Sequence[str] = tuple(sweep.BACKENDS), repeats: int = 5,
         gl: str | None = None, cache: Cache | None = None, tick: Callable[[], None] = lambda: None) -> Plan:
    """Measure the candidates in ``scene`` (those not cached) and choose.

    Raises
    ------
    InputError
        For a scene no exact reference covers (:func:`exact_surface`).
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    surface = exact_surface(scene)
    cache = cache or Cache(None)
    chosen = sweep.candidates(models, levels, backends)
    keys = [cache_key(scene, c, gl) for c in chosen]
    found = [cache.get(k) for k in keys]
    missing = [c for c, m in zip(chosen, found) if m is None]
    if missing:
        fresh = iter(sweep.measure(scene, surface, missing, lambda level: f"icosphere:{level}", repeats, gl, tick))
        for i, (key, m) in enumerate(zip(keys, found)):
            if m is None:
                found[i] = next(fresh)
                cache.put(key, found[i])
    within = sorted((m for m in found if m.errors[metric] <= max_error), key=lambda m: m.ms)
    best = min(found, key=lambda m: (m.errors[metric], m.ms))
    return Plan(metric, max_error, within[0] if within else None, within[1] if len(within) > 1 else None,
                best, found, len(chosen) - len(missing))


def describe(m: sweep.Measurement, metric: str) -> str:
    """``phong, icosphere:4 (5120 triangles), gpu (float32): rms 3.1e-04, 4.20 ms``."""
    c = m.candidate
    return (f"{c.model}, icosphere:{c.level} ({m.triangles} triangles), {c.renderer} ({c.precision}): "
            f"{metric} {m.errors[metric]:.3g}, {m.ms:.2f} ms")


def as_json(p: Plan, source: str) -> dict:
    """The plan as one JSON document (``phongref plan --json``)."""
    rec = lambda m: None if m is None else sweep.record(m)  # noqa: E731
    return {"scene": source, "metric": p.metric, "max_error": p.max_error, "met": p.chosen is not None,
            "chosen": rec(p.chosen), "runner_up": rec(p.runner_up), "best": rec(p.best), "cached": p.cached,
            "candidates": [rec(m) for m in p.measured]}
