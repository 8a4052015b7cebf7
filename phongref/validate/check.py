"""``phongref check``: render scenes with both backends and compare them.

Exit status: 0 every case passed, 1 some case failed, 2 the input or the
environment was unusable.  Every scene is loaded and validated, every
program compiled and every stored reference read before anything is
rendered.  The cases then run in ``--jobs`` worker processes
(:mod:`phongref.validate.workers`), each keeping one GL context: a worker
renders a case on both backends, compares, writes the case's failure images,
stored reference and report section at once, and hands back only its
metrics (:class:`Outcome`), so memory does not grow with the number of
cases.  A case whose worker dies or whose GPU work overruns ``--timeout``
fails with the reason (``Comparison.fault``) and the batch goes on.  The
report is built in a staging folder and swapped in at the end
(:func:`staged_report`).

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
import contextlib
import dataclasses
import glob
import json
import math
import os
import re
import shutil
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline, provenance
from phongref.runtime import tempfiles, threads
from phongref.runtime.errors import InputError
from phongref.runtime.options import option_number
from phongref.cpu_ref.output import Frame, check_writable_folder
from phongref.cpu_ref.programs import model_label, program_class, uniform_values
from phongref.cpu_ref.scene import Scene

from phongref.gpu import context, programs
from phongref.gpu import render as gpu_render
from . import bounds, ci, compare, references, report as html_report, terminal, workers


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
    cpu_checked: bool = True  # False (--no-cpu): the comparison is shown, not applied

    @property
    def cpu_ok(self) -> bool:
        """Nothing against the case from the CPU side: it agreed, or was not checked."""
        return not self.cpu_checked or self.comparison.passed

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
                    "gpu_ms": round(self.gpu_ms, 3), "cpu_ms": round(self.cpu_ms, 3),
                    "cpu_checked": self.cpu_checked})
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
    return _timed_ms(fn, *args, **kwargs)


def _timed_ms(fn, *args, **kwargs):
    """(fn's result, its time in milliseconds)."""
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
    """Render the CPU reference with its edge pixels and edge fragments, then time a warm frame.

    The first render is the warm-up of the timed one: it runs every kernel the timed frame
    runs (compiling them in a fresh process) and sizes the target's buffers."""
    target = pipeline.RasterTarget()
    margin = compare.edge_margin(options.snap_bits)
    frame, geometry = pipeline.render_with_geometry(prepared, options, target=target, edge_margin=margin)
    _, ms = _timed_ms(pipeline.render_with_geometry, prepared, options, target=target)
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
        shading=model_label(scene.shading.model),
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
              threshold: float, min_coverage: int = compare.DEFAULT_MIN_COVERAGE,
              relative: float | None = None) -> list[CaseResult]:
    """Every case in this process, images kept (for scripts over a small suite; ``check`` uses workers)."""
    return [run_case(path, scene, ctx, options, vert, frag, threshold, min_coverage, relative)
            for path, scene in zip(paths, scenes)]


# ``--timeout``: the seconds a case's GPU work (shader compile, warm-up and timed
# frame) may take.  llvmpipe draws the seed's scene with Phong shading at
# 4096x4096 in 2.0 s a frame on this project's 2-core machine (measured), so
# about 8 s at the 8192 cap and 16 s for the two frames; a minute leaves a
# loaded CI runner room and still ends a runaway shader well inside a CI
# job's own limit.  0: no limit.
DEFAULT_TIMEOUT_S = 60.0
FAULT_ENV = "PHONGREF_TEST_FAULT"  # test-only fault injection, see _inject_fault


@dataclass(frozen=True)
class Settings:
    """What every case of a run shares; sent once to each worker.

    report : Path or None   the report's staging folder: failure images and page sections go here
    thresholds : dict       the run's thresholds, shown on the report's cases
    """

    gl: str | None
    options: pipeline.CpuOptions
    vert: Path | None
    frag: Path | None
    threshold: float
    min_coverage: int
    relative: float | None
    threads: int | str | None
    threads_source: str
    update: bool = False
    report: Path | None = None
    thresholds: dict = field(default_factory=dict)
    cpu_checked: bool = True  # False (--no-cpu): GPU frames stored without the CPU reference's say


@dataclass(frozen=True)
class Job:
    """One case for a worker: its number (from 1), scene file, scene and stored reference's location."""

    index: int
    path: Path
    scene: Scene
    location: references.Location | None = None


@dataclass(frozen=True)
class Outcome:
    """A finished case without its images: all that the summary, the JSON, JUnit and the report's index read."""

    case: Case
    reference: references.ReferenceResult | None = None


@dataclass
class _WorkerState:
    """A worker's GL context (replaced once when it fails) and the run's settings."""

    settings: Settings
    ctx: object


def _worker_setup(settings: Settings) -> _WorkerState:
    threads.set_threads(settings.threads, settings.threads_source)
    return _WorkerState(settings, context.get_context(settings.gl))


def _run_job(job: Job, state: _WorkerState, reporter: workers.Reporter) -> Outcome:
    """One case in a worker: both renders, the comparisons, and at once its images and report section."""
    s = state.settings
    _inject_fault(job.index)
    prepared = pipeline.prepare(job.scene)
    reporter.timed(True)  # only the GPU work is bounded by --timeout: the CPU reference's cost is known
    gpu_frame, gpu_ms = _gpu_frame(job, prepared, state, reporter)
    reporter.timed(False)
    cpu = render_cpu(prepared, driver_options(s.options, state.ctx))  # the worker's driver's sub-pixel bits
    result = compare_case(job.path, job.scene, state.ctx.info["GL_RENDERER"], gpu_frame, gpu_ms,
                          cpu, s.threshold, s.min_coverage, s.vert, s.frag, s.relative)
    if not s.cpu_checked:
        result = dataclasses.replace(result, case=dataclasses.replace(result.case, cpu_checked=False))
    ref = None
    if job.location is not None:
        # An update records only GPU frames that agree with the CPU reference (all of them with --no-cpu).
        ref = references.check_reference(gpu_frame, job.location, result.edge, s.threshold,
                                         update=s.update and result.case.cpu_ok,
                                         attributes=provenance.reference_attributes(result.gpu_attributes,
                                                                                    s.cpu_checked),
                                         bounds=scene_bounds(job.scene, s.relative))
    if s.report is not None:
        _write_report_part(s.report, job.index, result, ref, s.thresholds)
    return Outcome(result.case, ref and dataclasses.replace(ref, reference=None, diff=None))


def _gpu_frame(job: Job, prepared: pipeline.PreparedScene, state: _WorkerState, reporter: workers.Reporter):
    """The GPU frame and its warm time; a context that fails is replaced once and the case rendered again."""
    import moderngl

    try:
        return _checked_render(job, prepared, state)
    except moderngl.Error as exc:
        reporter.note(f"{job.path}: the GL context failed ({_one_line(exc)}); created a new one, "
                      "rendering the case again")
    state.ctx = context.create_context(state.ctx.extra)
    try:
        return _checked_render(job, prepared, state, retry=True)
    except moderngl.Error as exc:
        raise workers.Fault(f"the GL context failed twice: {_one_line(exc)}") from None


def _checked_render(job: Job, prepared: pipeline.PreparedScene, state: _WorkerState, retry: bool = False):
    """A warm GPU frame, with the GL error state checked after it (GL_CONTEXT_LOST among others)."""
    import moderngl

    if not retry and os.environ.get(FAULT_ENV) == f"lose-context:{job.index}":
        raise moderngl.Error(f"context lost (injected by {FAULT_ENV})")
    s = state.settings
    result = _warm_ms(gpu_render.render, prepared, state.ctx, vert=s.vert, frag=s.frag)
    error = state.ctx.error
    if error != "GL_NO_ERROR":
        raise moderngl.Error(f"{error} after the frame")
    return result


def _inject_fault(index: int) -> None:
    """Test-only: ``PHONGREF_TEST_FAULT=kill:N`` makes the worker on case N kill itself
    (as the out-of-memory killer would), ``lose-context:N`` fails its GL context once."""
    if os.environ.get(FAULT_ENV) == f"kill:{index}":
        os.kill(os.getpid(), signal.SIGKILL)


def _one_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def faulted(job: Job, reason: str, threshold: float, min_coverage: int, renderer: str) -> Outcome:
    """The failing Outcome of a case that could not finish (its worker died or timed out)."""
    W, H = job.scene.image.width, job.scene.image.height
    nan = math.nan
    comparison = compare.Comparison(W, H, covered=0, coverage_mismatch=0, nonfinite=0, max_abs=nan, mean_abs=nan,
                                    rms=nan, psnr=nan, nfail=0, threshold=threshold, min_coverage=min_coverage,
                                    fault=reason)
    s = job.scene.shading
    return Outcome(Case(scene=str(job.path), shading=s.model, interpolation=s.interpolation, renderer=renderer,
                        comparison=comparison, gpu_ms=0.0, cpu_ms=0.0, specular=s.specular))


def run_jobs(jobs: list[Job], settings: Settings, workers_n: int, timeout: float | None, renderer: str,
             progress: bool = False, cluster: str | None = None) -> list[Outcome]:
    """Every case in ``workers_n`` worker processes (phongref.validate.workers); outcomes in the jobs' order.

    A case whose worker dies or whose GPU work overruns ``timeout`` fails with
    the reason; the others go on.  Notes from the workers (a GL context
    replaced) are printed on stderr.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc="check", unit="scene", disable=not progress, file=sys.stderr)

    def fault(job: Job, reason: str) -> Outcome:
        if settings.report is not None:  # what the case's worker may have begun to write
            for folder in settings.report.glob(f"{job.index:03d}_*"):
                shutil.rmtree(folder, ignore_errors=True)
        return faulted(job, reason, settings.threshold, settings.min_coverage, renderer)

    on_result = lambda outcome: bar.update()  # noqa: E731
    on_note = lambda text: print(f"phongref: {text}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        if cluster is not None:  # the same jobs on a Dask cluster (phongref.validate.cluster)
            from . import cluster as dask_cluster
            with dask_cluster.client_for(cluster) as client:
                return dask_cluster.run_batch(client, jobs, _worker_setup, _run_job, settings, timeout, fault,
                                              on_result=on_result, on_note=on_note)
        return workers.run_batch(jobs, _worker_setup, _run_job, settings, workers_n, timeout, fault,
                                 on_result=on_result, on_note=on_note)
    finally:
        bar.close()


REPORT_MARK = ".phongref-report"  # marks a folder as a report that a later run may replace


@contextlib.contextmanager
def staged_report(report: Path | None):
    """A staging folder beside ``report`` (None: none), swapped in for it when the run succeeds.

    An interrupted, killed or disk-full run leaves the earlier report as it
    was (and its own staging folder, named by runtime.tempfiles' scheme, is
    removed then, or by the next run); a finished run replaces the whole
    folder, so no failure folder of an earlier run stays.  A folder that holds
    anything but a phongref report is refused rather than replaced.
    """
    if report is None:
        yield None
        return
    _check_report_target(report)
    try:
        report.parent.mkdir(parents=True, exist_ok=True)
        tempfiles.remove_stale(report.parent)
        staging = tempfiles.make_staging(report.parent, report.name)
    except OSError as exc:
        raise InputError(f"{report}: cannot create report folder: {exc.strerror}") from None
    try:
        yield staging
        (staging / REPORT_MARK).touch()
        _swap_in(staging, report)
    except OSError as exc:  # a full disk, a folder that became unwritable: the earlier report stays
        raise InputError(f"{report}: cannot write report: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _check_report_target(report: Path) -> None:
    if report.exists() and not report.is_dir():
        raise InputError(f"{report}: cannot create report folder: it is a file")
    if report.is_dir():  # it is replaced at the end: refuse up front what could not be
        check_writable_folder(report, "report folder")
    if report.is_dir() and any(report.iterdir()) and not _is_report(report):
        raise InputError(f"{report}: report folder holds files that are not a phongref report; "
                         "give a new or empty folder")


def _is_report(folder: Path) -> bool:
    """A folder this command wrote (its mark, or an earlier version's index.html)."""
    if (folder / REPORT_MARK).exists():
        return True
    try:
        with open(folder / "index.html", encoding="utf-8", errors="replace") as page:
            return "<h1>phongref check</h1>" in page.read(4096)
    except OSError:
        return False


def _swap_in(staging: Path, report: Path) -> None:
    """Put the staging folder in the report's place; the earlier report is removed after."""
    old = report.parent / tempfiles.temporary_name(report.name) if report.exists() else None
    try:
        if old is not None:
            os.rename(report, old)
        try:
            os.rename(staging, report)
        except OSError:
            if old is not None:  # the earlier report back in its place
                os.rename(old, report)
            raise
    except OSError as exc:
        raise InputError(f"{report}: cannot replace report folder: {exc.strerror}") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _write_report_part(report: Path, index: int, result: CaseResult, ref: references.ReferenceResult | None,
                       thresholds: dict) -> None:
    """A finished case's failure images and its section of the page, written at once."""
    if not result.case.cpu_ok:
        write_failure(report, index, result)
    if ref is not None and ref.status == "failed":
        write_reference_failure(report, index, result, ref)
    html_report.write_section(report, index, result, thresholds)


def write_failure(report: Path, index: int, result: CaseResult) -> Path:
    """GPU and CPU images, the difference and its heat map of a failing case, in its own folder."""
    case = result.case
    folder = report / re.sub(r"[^\w.-]", "_", f"{index:03d}_{Path(case.scene).stem}_{case.shading}_{case.interpolation}")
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
                  min_coverage: int = compare.DEFAULT_MIN_COVERAGE, relative: float | None = 0.0,
                  quiet: bool = False) -> str:
    """A fixed-width table, failures first, then why each failing case failed and the totals line
    (``quiet``: without the table).  Scene names are shown made safe for a terminal."""
    cases = [dataclasses.replace(c, scene=terminal.safe(c.scene)) for c in cases]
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
    if quiet:
        lines = []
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
    return option_number(text, "--relative", positive=False, example="1e-4")


def parse_threshold(text: str) -> float:
    """``--threshold``: a positive finite number."""
    return option_number(text, "--threshold", positive=True, example="1e-3")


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


def parse_timeout(value: float | None) -> float | None:
    """``--timeout``: seconds >= 0 (None: the default; 0: no limit, returned as None)."""
    value = DEFAULT_TIMEOUT_S if value is None else value
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"--timeout: expected seconds >= 0 (0: no limit), got {value!r}")
    return value or None


def check_programs(ctx, scenes: list[Scene], vert: Path | None, frag: Path | None) -> None:
    """Load, compile and check every scene's program and CPU twin before anything is drawn:
    the interface between the stages and with the twin, the uniforms' types and values, and
    float32's and the context's limits (light count).

    Raises
    ------
    InputError
        The first problem, in one line naming the files.
    """
    for scene in scenes:
        pipeline.prepare(scene).require_float32()
        programs.program_for(ctx, scene, vert, frag)  # the light count first, then interface and compile
        uniform_values(program_class(scene.shading.model), scene)


def main(args: argparse.Namespace, paths: list[Path], scenes: list[Scene], options: pipeline.CpuOptions) -> int:
    """``phongref check`` on scenes the command line has loaded, validated and overridden."""
    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs: expected 1 or more worker processes, got {args.jobs}")
    if args.update and not args.references:
        raise InputError("--update: needs --references DIR")
    if args.cluster is not None:
        from .cluster import parse_address
        parse_address(args.cluster)
        if args.jobs != 1:
            raise InputError("--cluster: the cluster's workers replace --jobs; give one of them")
    threshold = compare.DEFAULT_THRESHOLD if args.threshold is None else parse_threshold(args.threshold)
    # The derived bound unless a number is given: --threshold alone is absolute only.
    relative = parse_relative(args.relative) if args.relative is not None else (
        None if args.threshold is None else 0.0)
    min_coverage = coverage_rule(args.min_coverage, args.allow_empty)
    timeout = parse_timeout(args.timeout)
    junit = ci.check_junit_path(args.junit_xml) if args.junit_xml else None
    if args.no_cpu and not args.references:
        raise InputError("--no-cpu: needs --references DIR; without the CPU reference only stored references "
                         "check anything")
    ctx = context.get_context(args.gl)
    check_programs(ctx, scenes, args.vert, args.frag)  # every program compiled and checked before rendering
    renderer = ctx.info["GL_RENDERER"]
    locations = [None] * len(scenes)
    if args.references:  # every stored reference is checked before anything is rendered
        locations = references.locate_all(args.references, [(p.stem, s) for p, s in zip(paths, scenes)],
                                          renderer, args.update)
    margin = compare.edge_margin(driver_options(options, ctx).snap_bits)
    thresholds = {"threshold": threshold, "relative_threshold": "derived" if relative is None else relative,
                  "min_coverage": min_coverage, "edge_margin": margin}
    jobs = [Job(i, p, s, loc) for i, (p, s, loc) in enumerate(zip(paths, scenes, locations), 1)]
    cpu_checked = not args.no_cpu
    with staged_report(args.report) as staging:
        settings = Settings(args.gl, options, args.vert, args.frag, threshold, min_coverage, relative,
                            threads=1 if args.jobs > 1 else args.threads,
                            threads_source="check --jobs worker" if args.jobs > 1 else "--threads",
                            update=args.update, report=staging, thresholds=thresholds, cpu_checked=cpu_checked)
        outcomes = run_jobs(jobs, settings, args.jobs, timeout, renderer,
                            progress=terminal.progress_wanted(sys.stderr, args.quiet), cluster=args.cluster)
        if staging is not None:
            html_report.write_index(staging, [o.case for o in outcomes], thresholds)
    page = args.report / "index.html" if args.report else None
    results, stored = outcomes, [o.reference for o in outcomes]
    passed = all(r.case.cpu_ok and (ref is None or ref.passed) for r, ref in zip(results, stored))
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
        if cpu_checked:
            print(summary_table([r.case for r in results], threshold, min_coverage, relative, quiet=args.quiet))
        else:
            print(f"check: {len(results)} GPU frames rendered, not compared with the CPU reference (--no-cpu)")
        refs = [(r, ref) for r, ref in zip(results, stored) if ref is not None]
        for result, ref in refs:
            if ref.status != "matched":
                print(terminal.safe(ref.describe(refused=_refused(result) if args.update else None)))
        if refs:
            counts = {status: sum(ref.status == status for _, ref in refs)
                      for status in ("matched", "written", "missing", "failed")}
            print("references: " + ", ".join(f"{n} {status}" for status, n in counts.items() if n))
        if page is not None:
            print(terminal.safe(f"report: {page}"))
    if ci.in_github_actions():
        annotations = ci.github_annotations(results, stored, os.environ.get("GITHUB_WORKSPACE"))
        if annotations:
            print(terminal.safe("\n".join(annotations)), file=sys.stderr if args.json else sys.stdout, flush=True)
    return 0 if passed else 1


def _refused(result: Outcome) -> str | None:
    """Why ``--update`` did not record a case's GPU frame (None: it was trusted)."""
    c = result.case.comparison
    return None if c.passed else f"the GPU frame failed against the CPU reference ({'; '.join(c.reasons)})"
