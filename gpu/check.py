"""``phongref check``: render scenes with both backends and compare them.

Exit status: 0 every case passed, 1 some case failed, 2 the input or the
environment was unusable.  Every scene is loaded and validated before
anything is rendered, and one GL context serves all of them.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cpu_ref import pipeline
from cpu_ref.errors import InputError
from cpu_ref.output import Frame, write_image, write_pixels
from cpu_ref.scene import Scene, load_scene

from . import compare, context
from . import render as gpu_render


@dataclass(frozen=True)
class Case:
    """One scene's result, in the contract's JSON fields."""

    scene: str
    shading: str
    interpolation: str
    renderer: str
    comparison: compare.Comparison
    gpu_ms: float
    cpu_ms: float

    def as_json(self) -> dict:
        c = asdict(self.comparison)
        c.pop("threshold")
        doc = {"scene": self.scene, "shading": self.shading, "interpolation": self.interpolation, "renderer": self.renderer}
        doc.update({k: c[k] for k in ("width", "height", "covered", "coverage_mismatch", "nonfinite")})
        doc.update({k: _finite_or_none(c[k]) for k in ("max_abs", "mean_abs", "rms", "psnr")})
        doc.update({"nfail": c["nfail"], "passed": self.comparison.passed, "gpu_ms": round(self.gpu_ms, 3), "cpu_ms": round(self.cpu_ms, 3)})
        return doc


def _finite_or_none(x: float) -> float | None:
    """JSON has no Inf or NaN: a non-finite metric is written as null."""
    return x if math.isfinite(x) else None


def scene_paths(args: list[Path]) -> list[Path]:
    """Scene files from the arguments: files as given, folders for their *.toml."""
    paths: list[Path] = []
    for arg in args:
        if arg.is_dir():
            found = sorted(arg.glob("*.toml"))
            if not found:
                raise InputError(f"{arg}: folder holds no .toml scene files")
            paths.extend(found)
        else:
            paths.append(arg)
    return paths


def _warm_ms(fn, *args, **kwargs):
    """Run once to warm up (JIT, shader compile, allocations), then time a second run."""
    fn(*args, **kwargs)
    start = time.perf_counter()
    result = fn(*args, **kwargs)
    return result, (time.perf_counter() - start) * 1e3


def run_case(path: Path, scene: Scene, ctx, options: pipeline.CpuOptions, vert, frag, threshold: float):
    """Render one scene on both backends and compare; returns the Case and the images."""
    prepared = pipeline.prepare(scene)
    gpu_frame, gpu_ms = _warm_ms(gpu_render.render, prepared, ctx, vert=vert, frag=frag)
    (cpu_frame, geometry), cpu_ms = _warm_ms(pipeline.render_with_geometry, prepared, options,
                                             target=pipeline.RasterTarget())
    H, W = cpu_frame.intensity.shape
    result, diff = compare.compare(gpu_frame, cpu_frame, geometry.edge_pixels(H, W, compare.EDGE_MARGIN), threshold)
    case = Case(
        scene=str(path),
        shading=scene.shading.model,
        interpolation=scene.shading.interpolation,
        renderer=ctx.info["GL_RENDERER"],
        comparison=result,
        gpu_ms=gpu_ms,
        cpu_ms=cpu_ms,
    )
    return case, gpu_frame, cpu_frame, diff


def _report_dir(report: Path) -> Path:
    try:
        report.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{report}: cannot create report folder: {exc.strerror}") from None
    return report


def write_failure(report: Path, index: int, case: Case, gpu: Frame, cpu: Frame, diff: np.ndarray) -> Path:
    """GPU and CPU images and the diff heat map of a failing case, in its own folder."""
    folder = _report_dir(report / f"{index:03d}_{Path(case.scene).stem}_{case.shading}_{case.interpolation}")
    write_image(gpu, folder / "gpu.exr")
    write_image(cpu, folder / "cpu.exr")
    write_pixels(diff[..., None], ("Y",), folder / "diff.exr")
    heat = np.rint(compare.heat_map(diff) * 255).astype(np.uint8)
    write_pixels(heat, ("R", "G", "B"), folder / "diff_heat.png")
    return folder


def _summary_line(case: Case) -> str:
    c = case.comparison
    status = "PASS" if c.passed else "FAIL"
    return (f"{status} {case.scene} {case.shading}/{case.interpolation} {c.width}x{c.height}: "
            f"max_abs {c.max_abs:.3g} nfail {c.nfail} coverage_mismatch {c.coverage_mismatch} "
            f"nonfinite {c.nonfinite} gpu {case.gpu_ms:.1f} ms cpu {case.cpu_ms:.1f} ms")


def main(args: argparse.Namespace) -> int:
    from .cli import apply_overrides, cpu_options

    paths = scene_paths(args.scenes)
    scenes = [apply_overrides(load_scene(p), args) for p in paths]  # all validated before rendering
    options = cpu_options(args)
    report = _report_dir(args.report) if args.report else None
    ctx = context.get_context(args.gl)
    cases = []
    for index, (path, scene) in enumerate(zip(paths, scenes)):
        case, gpu, cpu, diff = run_case(path, scene, ctx, options, args.vert, args.frag, compare.DEFAULT_THRESHOLD)
        cases.append(case)
        if not args.json:
            print(_summary_line(case), flush=True)
        if report is not None and not case.comparison.passed:
            folder = write_failure(report, index, case, gpu, cpu, diff)
            if not args.json:
                print(f"     diff images in {folder}", flush=True)
    passed = all(c.comparison.passed for c in cases)
    if args.json:
        print(json.dumps({"cases": [c.as_json() for c in cases], "passed": passed}, indent=2))
    else:
        failed = sum(not c.comparison.passed for c in cases)
        print(f"{len(cases) - failed} passed, {failed} failed")
    return 0 if passed else 1
