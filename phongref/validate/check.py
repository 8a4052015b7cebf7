"""``phongref check``: render scenes with both backends and compare them.

Exit status: 0 every case passed, 1 some case failed, 3 none failed but some
case is UNVERIFIED (some covered pixel's float32 bound is wider than the output
can show, :func:`phongref.validate.compare.verdict_rules`; 0 with
``--allow-unverified``), 2 the input or the environment was unusable.  The command line checks the options and builds
the run's :class:`CheckSettings`; every scene is loaded and validated, every
program compiled (:func:`check_programs`) and every stored reference read
before anything is rendered.  The cases then run in ``--jobs`` worker
processes (:mod:`phongref.validate.workers`), each keeping one GL context: a
worker renders a case on both backends and compares
(:func:`phongref.validate.cases.run_case`), writes the case's failure images,
stored reference and report section at once, and hands back only its metrics
(:class:`~phongref.validate.results.Outcome`), so memory does not grow with
the number of cases.  A case whose worker dies or whose GPU work overruns
``--timeout`` fails with the reason (``Comparison.fault``) and the batch goes
on.  The report is built in a staging folder and swapped in at the end
(:func:`phongref.validate.report.staged_report`).

A case fails when a pixel differs by more than its threshold: the absolute
floor ``--threshold`` (default compare.DEFAULT_THRESHOLD) plus, unless
``--threshold`` or ``--relative`` fixes them, the scene's float32 rounding
bound (:mod:`phongref.validate.bounds`: a part relative to the CPU value and
one from the lights' intensities), when a pixel is NaN or Inf, or when the CPU
reference covers fewer than ``--min-coverage`` pixels (default 1; off with
``--allow-empty``); ``Comparison.reasons`` says which, in the summary, the
JSON and the report.  A case that does not fail but has unverifiable pixels is
UNVERIFIED (``Comparison.verdict``): its own line in the summary, ``"verdict"``
in the JSON, a skipped testcase in JUnit, a ``::warning`` annotation.  The summary, the JSON, JUnit XML and the GitHub
annotations (:mod:`phongref.validate.ci`) are written here.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from phongref.cpu_ref import pipeline
from phongref.cpu_ref.programs import program_class, uniform_values
from phongref.cpu_ref.scene import Scene

from phongref.gpu import context, programs
from . import ci, compare, references, report as html_report, terminal, workers
from .cases import driver_options
from .results import Case, Outcome

# ``--timeout``: the seconds a case's GPU work (shader compile, warm-up and timed
# frame) may take.  llvmpipe draws the seed's scene with Phong shading at
# 4096x4096 in 2.0 s a frame on this project's 2-core machine (measured), so
# about 8 s at the 8192 cap and 16 s for the two frames; a minute leaves a
# loaded CI runner room and still ends a runaway shader well inside a CI
# job's own limit.  0: no limit.
DEFAULT_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class CheckSettings:
    """A ``phongref check`` run's settings, as the command line has checked them.

    gl : str or None                the headless GL backend (None: $PHONGREF_GL or auto)
    options : CpuOptions            the CPU reference's switches
    vert, frag : Path or None       user shader files
    threads : int, str or None      numba threads for the CPU reference (``--threads``)
    jobs : int                      worker processes, 1 or more
    cluster : str or None           a Dask cluster's address instead (phongref.validate.cluster)
    timeout : float or None         seconds a case's GPU work may take (None: no limit)
    threshold : float               the absolute floor of a pixel's threshold
    relative : float or None        the relative part (None: the scene's derived float32 bound)
    min_coverage : int              the fewest pixels the CPU reference must cover (0: no rule)
    references : Path or None       stored references to compare the GPU frames with
    update : bool                   write missing and failing references
    cpu_checked : bool              False (``--no-cpu``): the stored references alone judge
    report : Path or None           the HTML report's folder
    junit_xml : Path or None        the JUnit XML file
    json : bool                     one JSON document on stdout instead of the summary
    quiet : bool                    no progress bar; of the summary, only failures and totals
    unverifiable : float or None    a covered pixel whose bound exceeds this times max(1, |CPU|) is
                                    unverifiable (``--unverifiable-above``; None: no such rule)
    allow_unverified : bool         unverifiable pixels do not make a case UNVERIFIED (exit 0, not 3)
    """

    gl: str | None = None
    options: pipeline.CpuOptions = pipeline.CpuOptions()
    vert: Path | None = None
    frag: Path | None = None
    threads: int | str | None = None
    jobs: int = 1
    cluster: str | None = None
    timeout: float | None = DEFAULT_TIMEOUT_S
    threshold: float = compare.DEFAULT_THRESHOLD
    relative: float | None = None
    min_coverage: int = compare.DEFAULT_MIN_COVERAGE
    references: Path | None = None
    update: bool = False
    cpu_checked: bool = True
    report: Path | None = None
    junit_xml: Path | None = None
    json: bool = False
    quiet: bool = False
    unverifiable: float | None = compare.UNVERIFIABLE
    allow_unverified: bool = False


# check's exit statuses (2, an unusable input or environment, is the command line's).
EXIT_PASSED, EXIT_FAILED, EXIT_UNVERIFIED = 0, 1, 3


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


def run_jobs(jobs: list[workers.Job], settings: workers.Settings, workers_n: int, timeout: float | None,
             renderer: str, progress: bool = False, cluster: str | None = None) -> list[Outcome]:
    """Every case in ``workers_n`` worker processes (phongref.validate.workers); outcomes in the jobs' order.

    A case whose worker dies or whose GPU work overruns ``timeout`` fails with
    the reason; the others go on.  Notes from the workers (a GL context
    replaced) are printed on stderr.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc="check", unit="scene", disable=not progress, file=sys.stderr)

    def fault(job: workers.Job, reason: str) -> Outcome:
        if settings.report is not None:  # what the case's worker may have begun to write
            for folder in settings.report.glob(f"{job.index:03d}_*"):
                shutil.rmtree(folder, ignore_errors=True)
        return workers.faulted(job, reason, settings.threshold, settings.min_coverage, renderer)

    on_result = lambda outcome: bar.update()  # noqa: E731
    on_note = lambda text: print(f"phongref: {text}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        if cluster is not None:  # the same jobs on a Dask cluster (phongref.validate.cluster)
            from . import cluster as dask_cluster
            with dask_cluster.client_for(cluster) as client:
                return dask_cluster.run_batch(client, jobs, workers.worker_setup, workers.run_job, settings,
                                              timeout, fault, on_result=on_result, on_note=on_note)
        return workers.run_batch(jobs, workers.worker_setup, workers.run_job, settings, workers_n, timeout, fault,
                                 on_result=on_result, on_note=on_note)
    finally:
        bar.close()


def summary_table(cases: list[Case], threshold: float = compare.DEFAULT_THRESHOLD,
                  min_coverage: int = compare.DEFAULT_MIN_COVERAGE, relative: float | None = 0.0,
                  quiet: bool = False) -> str:
    """A fixed-width table, failures first, then why each failing case failed and the totals line
    (``quiet``: without the table).  Scene names are shown made safe for a terminal."""
    cases = [dataclasses.replace(c, scene=terminal.safe(c.scene)) for c in cases]
    ordered = sorted(cases, key=lambda c: VERDICT_ORDER[c.comparison.verdict])  # stable: FAIL, UNVERIFIED, PASS
    rows = [("", "scene", "shading", "size", "max_abs", "at", "nfail", "cov.mis", "nonfin", "unver", "gpu ms",
             "cpu ms")]
    for c in ordered:
        m = c.comparison
        at = "-" if m.max_at is None else f"{m.max_x},{m.max_y} {m.max_channel}"  # idiff's "@ (x, y, channel)"
        rows.append((m.verdict, c.scene, f"{c.shading}/{c.interpolation}", f"{m.width}x{m.height}",
                     f"{m.max_abs:.2e}", at, str(m.nfail), str(m.coverage_mismatch), str(m.nonfinite),
                     str(m.unverified), f"{c.gpu_ms:.1f}", f"{c.cpu_ms:.1f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(v.ljust(w) if i < 4 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))).rstrip() for r in rows]
    if quiet:
        lines = []
    lines += [f"FAIL {c.scene} [{c.variant}]: {'; '.join(c.comparison.reasons)}" for c in ordered if c.comparison.failed]
    lines += worst_lines(ordered)
    lines += [f"UNVERIFIED {c.scene} [{c.variant}]: {c.comparison.unverified_text}" for c in ordered
              if c.comparison.verdict == "UNVERIFIED"]
    lines += [f"NOTE {c.scene} [{c.variant}]: {note}" for c in ordered for note in c.notes
              if c.comparison.verdict != "UNVERIFIED"]  # an UNVERIFIED line says it already
    counts = {v: sum(c.comparison.verdict == v for c in cases) for v in VERDICT_ORDER}
    coverage = f"min coverage {min_coverage} px" if min_coverage else "empty frames allowed"
    rule = threshold_rule(threshold, relative)
    unverified = f", {counts['UNVERIFIED']} unverified" if counts["UNVERIFIED"] else ""
    lines.append(f"check: {counts['PASS']} passed, {counts['FAIL']} failed{unverified} (threshold {rule}, {coverage})")
    return "\n".join(lines)


VERDICT_ORDER = {"FAIL": 0, "UNVERIFIED": 1, "PASS": 2}  # the summary's and the report's order


def run_verdict(outcomes: list[Outcome]) -> str:
    """The run's verdict: ``"FAIL"`` when a case fails (against the CPU or a stored reference), else
    ``"UNVERIFIED"`` when a case is, else ``"PASS"``."""
    verdicts = {("FAIL" if o.reference is not None and not o.reference.passed else o.case.verdict)
                for o in outcomes}
    return next((v for v in VERDICT_ORDER if v in verdicts), "PASS")


def exit_status(verdict: str) -> int:
    """check's exit status for the run's verdict: 0 PASS, 1 FAIL, 3 UNVERIFIED."""
    return {"PASS": EXIT_PASSED, "FAIL": EXIT_FAILED, "UNVERIFIED": EXIT_UNVERIFIED}[verdict]


def worst_lines(cases: list[Case]) -> list[str]:
    """``WORST <scene> [<variant>]: ...`` for each failing case that names its worst pixel's values
    (:meth:`phongref.validate.suspect.Worst.describe`)."""
    return [f"WORST {c.scene} [{c.variant}]: {terminal.safe(c.worst.describe(c.scene))}"
            for c in cases if c.worst is not None and c.comparison.failed]


def threshold_rule(threshold: float, relative: float | None) -> str:
    """The run's threshold in words: the floor, or the pixel's bound where that is wider."""
    if relative is None:
        return f"max({threshold:g}, each pixel's float32 bound)"
    return f"max({threshold:g}, {relative:g} * |CPU|)" if relative else f"{threshold:g}"


def main(settings: CheckSettings, paths: list[Path], scenes: list[Scene]) -> int:
    """``phongref check`` on scenes the command line has loaded, validated and overridden."""
    started = time.perf_counter()
    s = settings
    ctx = context.get_context(s.gl)
    check_programs(ctx, scenes, s.vert, s.frag)  # every program compiled and checked before rendering
    renderer = ctx.info["GL_RENDERER"]
    locations = [None] * len(scenes)
    if s.references:  # every stored reference is checked before anything is rendered
        locations = references.locate_all(s.references, [(p.stem, sc) for p, sc in zip(paths, scenes)],
                                          renderer, s.update)
    margin = compare.edge_margin(driver_options(s.options, ctx).snap_bits)
    thresholds = {"threshold": s.threshold, "relative_threshold": "derived" if s.relative is None else s.relative,
                  "min_coverage": s.min_coverage, "edge_margin": margin,
                  "unverifiable_above": "off" if s.unverifiable is None else s.unverifiable,
                  "allow_unverified": "yes" if s.allow_unverified else "no"}
    jobs = [workers.Job(i, p, sc, loc) for i, (p, sc, loc) in enumerate(zip(paths, scenes, locations), 1)]
    with html_report.staged_report(s.report) as staging:
        job_settings = workers.Settings(s.gl, s.options, s.vert, s.frag, s.threshold, s.min_coverage, s.relative,
                                        threads=1 if s.jobs > 1 else s.threads,
                                        threads_source="check --jobs worker" if s.jobs > 1 else "--threads",
                                        update=s.update, report=staging, thresholds=thresholds,
                                        cpu_checked=s.cpu_checked, unverifiable=s.unverifiable,
                                        allow_unverified=s.allow_unverified)
        outcomes = run_jobs(jobs, job_settings, s.jobs, s.timeout, renderer,
                            progress=terminal.progress_wanted(sys.stderr, s.quiet), cluster=s.cluster)
        if staging is not None:
            html_report.write_index(staging, [o.case for o in outcomes], thresholds)
    page = s.report / "index.html" if s.report else None
    results, stored = outcomes, [o.reference for o in outcomes]
    verdict = run_verdict(results)
    passed = verdict == "PASS"
    if s.junit_xml is not None:
        ci.write_junit_xml(s.junit_xml, results, stored, time.perf_counter() - started)
    if s.json:
        docs = []
        for result, ref in zip(results, stored):
            doc = result.case.as_json()
            if ref is not None:
                doc["reference"] = ref.as_json()
            docs.append(doc)
        print(json.dumps({"cases": docs, "passed": passed, "verdict": verdict}, indent=2))
    else:
        if s.cpu_checked:
            print(summary_table([r.case for r in results], s.threshold, s.min_coverage, s.relative, quiet=s.quiet))
        else:
            print(f"check: {len(results)} GPU frames rendered, not compared with the CPU reference (--no-cpu)")
        refs = [(r, ref) for r, ref in zip(results, stored) if ref is not None]
        for result, ref in refs:
            if ref.status != "matched":
                print(terminal.safe(ref.describe(refused=_refused(result) if s.update else None)))
        if refs:
            counts = {status: sum(ref.status == status for _, ref in refs)
                      for status in ("matched", "written", "missing", "failed")}
            print("references: " + ", ".join(f"{n} {status}" for status, n in counts.items() if n))
        if page is not None:
            print(terminal.safe(f"report: {page}"))
    if ci.in_github_actions():
        annotations = ci.github_annotations(results, stored, os.environ.get("GITHUB_WORKSPACE"))
        if annotations:
            print(terminal.safe("\n".join(annotations)), file=sys.stderr if s.json else sys.stdout, flush=True)
    return exit_status(verdict)


def _refused(result: Outcome) -> str | None:
    """Why ``--update`` did not record a case's GPU frame (None: it was trusted)."""
    c = result.case.comparison
    if c.passed:
        return None
    if not c.failed:
        return f"the GPU frame could not be verified against the CPU reference ({c.unverified_text})"
    return f"the GPU frame failed against the CPU reference ({'; '.join(c.reasons)})"
