"""``phongref check``: render scenes with both backends and compare them.

Exit status: 0 every case passed, 1 some case failed, 2 the input or the
environment was unusable.  Every scene is loaded and validated before
anything is rendered, and one GL context serves all of them.

A case fails when a pixel differs by more than its threshold: the absolute
floor ``--threshold`` (default compare.DEFAULT_THRESHOLD) plus, unless
``--threshold`` or ``--relative`` fixes them, the scene's float32 rounding
bound (:mod:`phongref.validate.bounds`: a part relative to the CPU value and
one from the lights' intensities), when a pixel is NaN or Inf, or when the CPU
reference covers fewer than ``--min-coverage`` pixels (default 1; off with
``--allow-empty``); ``Comparison.reasons`` says which, in the summary, the
JSON and the report.  The options, the report folder and the ``--junit-xml``
path (:mod:`phongref.validate.ci`, with the GitHub annotations) are checked
before anything renders.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import glob
import json
import math
import multiprocessing
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline, provenance, threads
from phongref.cpu_ref.errors import InputError
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.scene import Scene

from phongref.gpu import context, programs
from phongref.gpu import render as gpu_render
from . import bounds, ci, compare, references
from .report import write_html_report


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
    specular: str = "phong"
    vert: str | None = None  # user shader files as given; None: the built-in stage
    frag: str | None = None

    @property
    def variant(self) -> str:
        """The settings that tell cases of one scene apart, e.g. ``phong/perspective/phong 256x256``."""
        c = self.comparison
        shaders = "".join(f" {name}={path}" for name, path in (("vert", self.vert), ("frag", self.frag)) if path)
        return f"{self.shading}/{self.interpolation}/{self.specular} {c.width}x{c.height}{shaders}"

    def as_json(self) -> dict:
        c = asdict(self.comparison)
        doc = {"scene": self.scene, "shading": self.shading, "interpolation": self.interpolation,
               "specular": self.specular, "vert": self.vert, "frag": self.frag, "renderer": self.renderer}
        doc.update({k: c[k] for k in ("width", "height", "covered", "coverage_mismatch", "nonfinite")})
        doc.update({k: _finite_or_none(c[k]) for k in ("max_abs", "mean_abs", "rms", "psnr")})
        doc["max_at"] = self.comparison.max_at  # the worst pixel and channel, as idiff prints it
        doc.update({k: c[k] for k in ("nfail", "threshold", "relative_threshold", "scale_threshold", "min_coverage")})
        doc.update({"passed": self.comparison.passed, "reasons": self.comparison.reasons,
                    "gpu_ms": round(self.gpu_ms, 3), "cpu_ms": round(self.cpu_ms, 3)})
        return doc


def _finite_or_none(x: float) -> float | None:
    """JSON has no Inf or NaN: a non-finite metric is written as null."""
    return x if math.isfinite(x) else None


def scene_paths(args: list[Path]) -> list[Path]:
    """Scene files from the arguments: files as given, folders for their *.toml, and
    glob patterns (``scenes/**/*.toml``, quoted so the shell leaves them alone)."""
    paths: list[Path] = []
    for arg in args:
        if arg.is_dir():
            found = sorted(arg.glob("*.toml"))
            if not found:
                raise InputError(f"{arg}: folder holds no .toml scene files")
            paths.extend(found)
        elif not arg.exists() and any(c in str(arg) for c in "*?["):
            found = sorted(Path(p) for p in glob.glob(str(arg), recursive=True) if p.endswith(".toml"))
            if not found:
                raise InputError(f"{arg}: pattern matches no .toml scene files")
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


@dataclass(frozen=True)
class CaseResult:
    """A case with its images, for reports and stored references.

    case : Case
    gpu, cpu : Frame        the two renders
    diff : (H, W) float32   |GPU - CPU| per pixel, the largest over R, G, B (inf where non-finite)
    edge : (H, W) bool      the pixels given the edge allowance
    gpu_attributes, cpu_attributes : dict
        the two frames' provenance (cpu_ref.provenance), written into their files
    """

    case: Case
    gpu: Frame
    cpu: Frame
    diff: np.ndarray
    edge: np.ndarray
    gpu_attributes: dict = field(default_factory=dict)
    cpu_attributes: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CpuRender:
    """The CPU reference's part of a case; made in a worker process with --jobs.

    frame : Frame
    edge : (H, W) bool   pixels within the edge margin (compare.edge_margin of the
                         options' sub-pixel bits) of a drawn edge
    ms : float           warm frame time
    options : CpuOptions the switches it was rendered with
    fragments : EdgeFragments   what nearby triangles give at the edge pixels
    """

    frame: Frame
    edge: np.ndarray
    ms: float
    options: pipeline.CpuOptions = pipeline.CpuOptions()
    fragments: pipeline.EdgeFragments | None = None


def render_cpu(prepared: pipeline.PreparedScene, options: pipeline.CpuOptions) -> CpuRender:
    """Render the CPU reference with its edge pixels and edge fragments, then time a warm frame."""
    target = pipeline.RasterTarget()
    margin = compare.edge_margin(options.snap_bits)
    frame, geometry = pipeline.render_with_geometry(prepared, options, target=target, edge_margin=margin)
    _, ms = _warm_ms(pipeline.render_with_geometry, prepared, options, target=target)
    H, W = frame.alpha.shape
    return CpuRender(frame, geometry.edge_pixels(H, W, margin), ms, options, geometry.edge_fragments)


def driver_options(options: pipeline.CpuOptions, ctx) -> pipeline.CpuOptions:
    """``options`` with the context's sub-pixel precision (GL_SUBPIXEL_BITS) unless they name
    one, so that the CPU reference predicts the coverage of the driver being checked (at most
    MAX_SUBPIXEL_BITS: a finer grid than that moves edges by less than the edge margin)."""
    from phongref.cpu_ref.raster import MAX_SUBPIXEL_BITS

    if options.subpixel_bits is not None:
        return options
    bits = min(int(ctx.info["GL_SUBPIXEL_BITS"]), MAX_SUBPIXEL_BITS)
    return dataclasses.replace(options, subpixel_bits=bits)


def _render_cpu_in_worker(scene: Scene, options: pipeline.CpuOptions) -> CpuRender:
    threads.set_threads(1, "check --jobs worker")  # the worker processes share the cores between them
    return render_cpu(pipeline.prepare(scene), options)


def scene_bounds(scene: Scene, relative: float | None = None) -> tuple[float, float]:
    """(relative, scale) parts of a scene's threshold: derived from float32 rounding
    (phongref.validate.bounds) when ``relative`` is None, else ``relative`` and no scale part."""
    if relative is None:
        b = bounds.derived(scene)
        return b.relative, b.scale
    return relative, 0.0


def compare_case(path: Path, scene: Scene, renderer: str, gpu: Frame, gpu_ms: float, cpu: CpuRender,
                 threshold: float, min_coverage: int = compare.DEFAULT_MIN_COVERAGE,
                 vert: Path | None = None, frag: Path | None = None, relative: float | None = None) -> CaseResult:
    """Compare a GPU frame with the CPU reference's render of the same scene.

    ``relative`` None: the scene's derived float32 bound on top of ``threshold``;
    a number: that relative part and no other (0: absolute only)."""
    rel, scale = scene_bounds(scene, relative)
    result, diff = compare.compare(gpu, cpu.frame, cpu.edge, threshold, min_coverage, relative=rel, scale=scale,
                                   fragments=cpu.fragments)
    case = Case(
        scene=str(path),
        shading=scene.shading.model,
        interpolation=scene.shading.interpolation,
        renderer=renderer,
        comparison=result,
        gpu_ms=gpu_ms,
        cpu_ms=cpu.ms,
        specular=scene.shading.specular,
        vert=None if vert is None else str(vert),
        frag=None if frag is None else str(frag),
    )
    gpu_attributes = provenance.attributes(scene, renderer, shader_sha256=programs.shader_digest(scene, vert, frag))
    return CaseResult(case, gpu, cpu.frame, diff, cpu.edge, gpu_attributes,
                      provenance.cpu_attributes(scene, cpu.options))


def run_case(path: Path, scene: Scene, ctx, options: pipeline.CpuOptions, vert, frag,
             threshold: float, min_coverage: int = compare.DEFAULT_MIN_COVERAGE,
             relative: float | None = None) -> CaseResult:
    """Render one scene on both backends, in this process, and compare; the CPU reference
    snaps to the context's sub-pixel bits."""
    options = driver_options(options, ctx)
    prepared = pipeline.prepare(scene)  # one mesh and one set of matrices for both
    gpu_frame, gpu_ms = _warm_ms(gpu_render.render, prepared, ctx, vert=vert, frag=frag)
    return compare_case(path, scene, ctx.info["GL_RENDERER"], gpu_frame, gpu_ms, render_cpu(prepared, options),
                        threshold, min_coverage, vert, frag, relative)


def run_cases(paths: list[Path], scenes: list[Scene], ctx, options: pipeline.CpuOptions, vert, frag,
              threshold: float, jobs: int = 1, progress: bool = False,
              min_coverage: int = compare.DEFAULT_MIN_COVERAGE, relative: float | None = None) -> list[CaseResult]:
    """Every case, GPU renders in this process (one context), CPU references in
    ``jobs`` worker processes when jobs > 1, meanwhile."""
    from tqdm import tqdm

    options = driver_options(options, ctx)
    bar = tqdm(total=len(scenes), desc="check", unit="scene", disable=not progress, file=sys.stderr)
    renderer = ctx.info["GL_RENDERER"]
    results = []
    if jobs > 1:
        pool = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
        with pool:
            futures = [pool.submit(_render_cpu_in_worker, scene, options) for scene in scenes]
            gpu = [_warm_ms(gpu_render.render, pipeline.prepare(s), ctx, vert=vert, frag=frag) for s in scenes]
            for path, scene, (frame, ms), future in zip(paths, scenes, gpu, futures):
                results.append(compare_case(path, scene, renderer, frame, ms, future.result(), threshold,
                                            min_coverage, vert, frag, relative))
                bar.update()
    else:
        for path, scene in zip(paths, scenes):
            results.append(run_case(path, scene, ctx, options, vert, frag, threshold, min_coverage, relative))
            bar.update()
    bar.close()
    return results


def _report_dir(report: Path) -> Path:
    try:
        report.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{report}: cannot create report folder: {exc.strerror}") from None
    return report


def write_failure(report: Path, index: int, result: CaseResult) -> Path:
    """GPU and CPU images, the difference and its heat map of a failing case, in its own folder."""
    case = result.case
    folder = report / f"{index:03d}_{Path(case.scene).stem}_{case.shading}_{case.interpolation}"
    attributes = {"gpu": result.gpu_attributes, "cpu": result.cpu_attributes,
                  "diff": provenance.difference_attributes(result.gpu_attributes, "|gpu - cpu|")}
    references.write_comparison_images(folder, result.diff, threshold=case.comparison.threshold,
                                       attributes=attributes, gpu=result.gpu, cpu=result.cpu)
    return folder


def write_reference_failure(report: Path, index: int, result: CaseResult, ref: references.ReferenceResult) -> Path:
    """GPU and stored reference images, the difference and its heat map of a failing stored reference."""
    folder = report / f"{index:03d}_{Path(result.case.scene).stem}_reference"
    attributes = {"gpu": result.gpu_attributes,
                  "reference": {**references.stored_attributes(ref.path), "phongref:image": f"stored reference {ref.path}"},
                  "diff": provenance.difference_attributes(result.gpu_attributes, "|gpu - reference|")}
    references.write_comparison_images(folder, ref.diff, threshold=ref.comparison.threshold, attributes=attributes,
                                       gpu=result.gpu, reference=ref.reference)
    return folder


def summary_table(cases: list[Case], threshold: float = compare.DEFAULT_THRESHOLD,
                  min_coverage: int = compare.DEFAULT_MIN_COVERAGE, relative: float | None = 0.0) -> str:
    """A fixed-width table, failures first, then why each failing case failed and the totals line."""
    ordered = sorted(cases, key=lambda c: c.comparison.passed)
    rows = [("", "scene", "shading", "size", "max_abs", "at", "nfail", "cov.mis", "nonfin", "gpu ms", "cpu ms")]
    for c in ordered:
        m = c.comparison
        at = "-" if m.max_at is None else f"{m.max_x},{m.max_y} {m.max_channel}"  # idiff's "@ (x, y, channel)"
        rows.append(("PASS" if m.passed else "FAIL", c.scene, f"{c.shading}/{c.interpolation}", f"{m.width}x{m.height}",
                     f"{m.max_abs:.2e}", at, str(m.nfail), str(m.coverage_mismatch), str(m.nonfinite),
                     f"{c.gpu_ms:.1f}", f"{c.cpu_ms:.1f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(v.ljust(w) if i < 4 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))).rstrip() for r in rows]
    lines += [f"FAIL {c.scene} [{c.variant}]: {'; '.join(c.comparison.reasons)}" for c in ordered if not c.comparison.passed]
    # A derived bound this wide checks little: say so (float32 pow(s, n) at a large n).
    lines += [f"NOTE {c.scene} [{c.variant}]: the float32 bound allows {c.comparison.relative_threshold:.2g} relative "
              f"(threshold {c.comparison.rule}): this check cannot tell errors below it"
              for c in ordered if c.comparison.relative_threshold >= WIDE_RELATIVE]
    failed = sum(not c.comparison.passed for c in cases)
    coverage = f"min coverage {min_coverage} px" if min_coverage else "empty frames allowed"
    rule = threshold_rule(threshold, relative)
    lines.append(f"check: {len(cases) - failed} passed, {failed} failed (threshold {rule}, {coverage})")
    return "\n".join(lines)


# A relative part from this size up is noted in the summary: 1% is about 2.5 8-bit steps at full scale.
WIDE_RELATIVE = 0.01


def threshold_rule(threshold: float, relative: float | None) -> str:
    """The run's threshold in words: the floor and what is added to it."""
    if relative is None:
        return f"{threshold:g} + the scene's float32 bound"
    return f"{threshold:g} + {relative:g} * |CPU|" if relative else f"{threshold:g}"


def parse_relative(text: str) -> float:
    """``--relative``: a finite number >= 0 (0: absolute only)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"--relative: expected a finite number >= 0 such as 1e-4, got {text!r}")
    return value


def parse_threshold(text: str) -> float:
    """``--threshold``: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"--threshold: expected a positive finite number such as 1e-3, got {text!r}")
    return value


def coverage_rule(min_coverage: int | None, allow_empty: bool) -> int:
    """The minimum covered pixels from ``--min-coverage`` and ``--allow-empty`` (0: no rule)."""
    if allow_empty:
        if min_coverage is not None:
            raise InputError("--allow-empty: cannot be combined with --min-coverage; give one of them")
        return 0
    if min_coverage is None:
        return compare.DEFAULT_MIN_COVERAGE
    if min_coverage < 1:
        raise InputError(f"--min-coverage: expected 1 or more pixels, got {min_coverage}; "
                         "use --allow-empty to accept empty frames")
    return min_coverage


def main(args: argparse.Namespace, paths: list[Path], scenes: list[Scene], options: pipeline.CpuOptions) -> int:
    """``phongref check`` on scenes the command line has loaded, validated and overridden."""
    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs: expected 1 or more worker processes, got {args.jobs}")
    if args.update and not args.references:
        raise InputError("--update: needs --references DIR")
    threshold = compare.DEFAULT_THRESHOLD if args.threshold is None else parse_threshold(args.threshold)
    # The derived bound unless a number is given: --threshold alone is absolute only.
    relative = parse_relative(args.relative) if args.relative is not None else (
        None if args.threshold is None else 0.0)
    min_coverage = coverage_rule(args.min_coverage, args.allow_empty)
    junit = ci.check_junit_path(args.junit_xml) if args.junit_xml else None
    ctx = context.get_context(args.gl)
    for scene in scenes:  # every scene's light count against the context's limits, before compiling
        programs.check_light_count(ctx, scene, args.vert, args.frag)
    report = _report_dir(args.report) if args.report else None
    locations = None
    if args.references:  # every stored reference is checked before anything is rendered
        locations = references.locate_all(args.references, [(p.stem, s) for p, s in zip(paths, scenes)],
                                          ctx.info["GL_RENDERER"], args.update)
    results = run_cases(paths, scenes, ctx, options, args.vert, args.frag, threshold,
                        jobs=args.jobs, progress=sys.stderr.isatty(), min_coverage=min_coverage, relative=relative)
    stored = [None] * len(results)
    if locations is not None:
        # An update records only GPU frames that agree with the CPU reference.
        stored = references.check_references([r.gpu for r in results], locations, [r.edge for r in results],
                                             threshold,
                                             update=[args.update and r.case.comparison.passed for r in results],
                                             attributes=[r.gpu_attributes for r in results],
                                             bounds=[scene_bounds(s, relative) for s in scenes])
    if report is not None:
        for index, (result, ref) in enumerate(zip(results, stored), 1):
            if not result.case.comparison.passed:
                write_failure(report, index, result)
            if ref is not None and ref.status == "failed":
                write_reference_failure(report, index, result, ref)
        page = write_html_report(report, results, {"threshold": threshold,
                                                   "relative_threshold": "derived" if relative is None else relative,
                                                   "min_coverage": min_coverage,
                                                   "edge_margin": compare.edge_margin(
                                                       driver_options(options, ctx).snap_bits)})
    passed = all(r.case.comparison.passed and (ref is None or ref.passed) for r, ref in zip(results, stored))
    if junit is not None:
        ci.write_junit_xml(junit, results, stored, time.perf_counter() - started)
    if args.json:
        docs = []
        for result, ref in zip(results, stored):
            doc = result.case.as_json()
            if ref is not None:
                doc["reference"] = ref.as_json()
            docs.append(doc)
        print(json.dumps({"cases": docs, "passed": passed}, indent=2))
    else:
        print(summary_table([r.case for r in results], threshold, min_coverage, relative))
        refs = [(r, ref) for r, ref in zip(results, stored) if ref is not None]
        for result, ref in refs:
            if ref.status != "matched":
                print(ref.describe(refused=_refused(result) if args.update else None))
        if refs:
            counts = {status: sum(ref.status == status for _, ref in refs)
                      for status in ("matched", "written", "missing", "failed")}
            print("references: " + ", ".join(f"{n} {status}" for status, n in counts.items() if n))
        if report is not None:
            print(f"report: {page}")
    if ci.in_github_actions():
        annotations = ci.github_annotations(results, stored, os.environ.get("GITHUB_WORKSPACE"))
        if annotations:
            print("\n".join(annotations), file=sys.stderr if args.json else sys.stdout, flush=True)
    return 0 if passed else 1


def _refused(result: CaseResult) -> str | None:
    """Why ``--update`` did not record a case's GPU frame (None: it was trusted)."""
    c = result.case.comparison
    return None if c.passed else f"the GPU frame failed against the CPU reference ({'; '.join(c.reasons)})"
