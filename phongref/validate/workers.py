"""Worker processes that a batch outlives: a case whose worker dies or hangs fails, the rest go on.

``phongref check`` renders every case in a worker process (``--jobs N`` of
them, each keeping one GL context and a warm JIT), never in its own: GPU
work cannot be interrupted inside a process (a user shader that loops for
seconds per frame holds the driver's threads), but a process can be killed.
The supervisor here (:func:`run_batch`) hands the workers one job at a time
and watches them:

- a worker that dies (SIGKILL, the kernel's out-of-memory killer, a crash in
  the driver) fails its job with the reason, e.g. ``worker died: signal 9
  (SIGKILL)``, and a new worker takes its place;
- a worker that stays longer than ``timeout`` seconds in a *timed* phase
  (the job marks it: check times the GPU work, not its own CPU reference) is
  killed, its job fails with ``timed out``, and a new worker takes its place;
- an InputError in a worker (something the user can fix), or an OSError
  (a full disk), stops the batch with that one line, as it would in one
  process;
- workers die with the supervisor (PR_SET_PDEATHSIG on Linux), ignore SIGINT
  (the supervisor ends them), and are asked to stop, then killed, when the
  batch ends for any reason.

Workers are started with the "spawn" method: a fresh interpreter, with
nothing of the parent's GL context or threads.

check's jobs
------------
A :class:`Job` is one case; :func:`worker_setup` gives each worker its GL
context and thread settings (:class:`Settings`, sent once), and
:func:`run_job` runs a case there (:func:`phongref.validate.cases.run_case`,
its GPU frame bounded by the timeout, on a context replaced once when it
fails), writes its failure images, stored reference and report section at
once, and returns its :class:`~phongref.validate.results.Outcome`.
:func:`faulted` is the Outcome of a case that could not finish.  For the
tests, ``PHONGREF_TEST_FAULT`` (:data:`FAULT_ENV`) injects faults: ``kill:N``
makes the worker on case N kill itself, ``lose-context:N`` fails its GL
context once.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from phongref.cpu_ref import pipeline, provenance
from phongref.cpu_ref.scene import Scene
from phongref.runtime import signals, threads
from phongref.runtime.errors import InputError

from phongref.gpu import context
from . import cases, compare, references, report as html_report
from .results import Case, Outcome

# How long a worker asked to stop may take before it is killed.
STOP_GRACE_S = 2.0
PR_SET_PDEATHSIG = 1
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class Fault(Exception):
    """Raised by a job that cannot finish for a reason of the environment (not the user's input):
    the job fails with this reason and the batch goes on."""


class Reporter:
    """What a job may tell the supervisor while it runs (passed to ``work``)."""

    def __init__(self, conn: multiprocessing.connection.Connection) -> None:
        self._conn = conn

    def timed(self, on: bool) -> None:
        """Enter (True) or leave (False) the phase that the timeout bounds."""
        self._conn.send(("timed", on))

    def note(self, text: str) -> None:
        """A line for the user (printed on stderr by the supervisor's ``on_note``)."""
        self._conn.send(("note", text))


def worker_died(exitcode: int | None) -> str:
    """The reason a job fails when its worker process ended, from its exit code."""
    if exitcode is not None and exitcode < 0:
        try:
            name = f" ({signal.Signals(-exitcode).name})"
        except ValueError:
            name = ""
        return f"worker died: signal {-exitcode}{name}"
    return f"worker died: exit status {exitcode}"


def timed_out(timeout: float) -> str:
    """The reason a job fails when its worker stayed too long in the timed phase."""
    return f"timed out: the GPU work took more than {timeout:g} s (--timeout); its worker was killed"


def run_batch(jobs: Sequence[Any], setup: Callable[[Any], Any], work: Callable[[Any, Any, Reporter], Any],
              settings: Any, workers: int, timeout: float | None, fault: Callable[[Any, str], Any],
              on_result: Callable[[Any], None] = lambda result: None,
              on_note: Callable[[str], None] = lambda text: None) -> list:
    """Run ``work`` on every job in worker processes; results in the jobs' order.

    Parameters
    ----------
    jobs : sequence                  picklable; each is run once
    setup : settings -> state        run once in each worker (e.g. create a GL context)
    work : (job, state, Reporter) -> result   picklable result
    settings : picklable             passed to ``setup``
    workers : int                    worker processes, 1 or more
    timeout : float or None          seconds a job may spend in its timed phase (None: no limit)
    fault : (job, reason) -> result  the result of a job whose worker died or timed out
    on_result : result -> None       called as each job finishes, in finishing order
    on_note : str -> None            a job's notes (Reporter.note)

    Raises
    ------
    InputError
        A job (or a worker's setup) raised one.
    RuntimeError
        A job raised anything else: a bug, with the worker's traceback.
    """
    results: dict[int, Any] = {}
    pending = list(range(len(jobs)))[::-1]
    pool: list[_Worker] = []
    try:
        pool = [_Worker.start(setup, work, settings) for _ in range(min(workers, len(jobs)))]
        while pending or any(w.job is not None for w in pool):
            for i, w in enumerate(pool):
                if w.job is None and pending:
                    if not w.process.is_alive():  # ended between jobs: its successor takes the next one
                        w.kill()
                        pool[i] = w = _Worker.start(setup, work, settings)
                    w.assign(pending.pop(), jobs)
            busy = [w for w in pool if w.job is not None]
            deadlines = [w.deadline for w in busy if w.deadline is not None]
            wait = None if not deadlines else max(0.0, min(deadlines) - time.monotonic())
            multiprocessing.connection.wait([x for w in busy for x in (w.conn, w.process.sentinel)], wait)
            for i, w in enumerate(pool):
                if w.job is None:
                    continue
                index, event = w.job, w.poll(timeout, on_note)
                if event is None:
                    continue
                kind, value = event
                results[index] = value if kind == "done" else fault(jobs[index], value)
                on_result(results[index])
                if kind == "lost":  # died or timed out: a fresh worker takes its place
                    w.kill()
                    pool[i] = _Worker.start(setup, work, settings)
    finally:
        _stop_all(pool)
    return [results[i] for i in range(len(jobs))]


def _stop_all(pool: list[_Worker]) -> None:
    """Ask every worker to end (EOF on its pipe, then SIGTERM), all at once, and kill those that
    have not within STOP_GRACE_S: workers compiling a kernel end when the compile does."""
    try:
        for w in pool:
            w.conn.close()
        _join_all(pool, 0.2)
        for w in pool:
            if w.process.is_alive():
                w.process.terminate()
        _join_all(pool, STOP_GRACE_S)
    finally:
        for w in pool:
            w.kill()


def _join_all(pool: list[_Worker], seconds: float) -> None:
    end = time.monotonic() + seconds
    for w in pool:
        w.process.join(max(0.0, end - time.monotonic()))


@dataclass
class _Worker:
    """One worker process, its end of the pipe and the job it is on."""

    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    job: int | None = None
    deadline: float | None = None  # monotonic time its timed phase must end by

    @classmethod
    def start(cls, setup, work, settings) -> _Worker:
        parent, child = multiprocessing.get_context("spawn").Pipe()
        process = multiprocessing.get_context("spawn").Process(
            target=_worker_main, args=(child, setup, work, settings), daemon=True)
        # SIGINT and SIGTERM wait until the new process has its start-up data: interrupted
        # between the two, it would print the bootstrap's traceback (EOFError) after we are gone.
        # The mask keeps them from this thread, and the child inherits it and lifts it in
        # _worker_main; a signal another thread of ours takes (OpenImageIO's, numba's) still
        # runs the Python handler here, in the main thread, so the handler holds it too.
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        signals.hold_signals()
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            signals.release_signals()  # raises for a signal held meanwhile, the child started
        child.close()
        return cls(process, parent)

    def assign(self, index: int, jobs: Sequence[Any]) -> None:
        self.job, self.deadline = index, None
        self.conn.send((index, jobs[index]))

    def poll(self, timeout: float | None, on_note):
        """Read what the worker sent; None while its job runs, else (kind, value):
        ("done", result), ("fault", reason) with the worker still usable, or
        ("lost", reason) when it died or overran the timeout."""
        try:
            while self.conn.poll():
                kind, value = self.conn.recv()
                if kind == "timed":
                    self.deadline = time.monotonic() + timeout if value and timeout else None
                elif kind == "note":
                    on_note(value)
                elif kind in ("done", "fault"):
                    self.job, self.deadline = None, None
                    return kind, value
                elif kind == "input-error":
                    raise InputError(value)
                else:  # "crash"
                    raise RuntimeError(f"a check worker failed:\n{value}")
        except (EOFError, OSError):  # the pipe closed: the process is gone
            self.process.join(STOP_GRACE_S)
        if not self.process.is_alive():
            self.process.join()
            return "lost", worker_died(self.process.exitcode)
        if self.deadline is not None and time.monotonic() >= self.deadline:
            return "lost", timed_out(timeout)
        return None

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def _worker_main(conn, setup, work, settings) -> None:
    """A worker's loop: set up once, then run each job received until the pipe closes."""
    from phongref.runtime.signals import Terminated, stop_signals_raise

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the supervisor ends workers
    _die_with_parent()
    try:
        # SIGTERM raises, so that a job's temporary files are removed; once out of this block it
        # just ends the process (no Terminated in the exit handlers)
        with stop_signals_raise():
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # blocked by _Worker.start; may raise Terminated
            _serve(conn, setup(settings), work)
    except (Terminated, BrokenPipeError, EOFError):
        return
    except InputError as exc:
        _send(conn, ("input-error", str(exc)))
    except BaseException:  # a bug: the supervisor shows the traceback
        _send(conn, ("crash", traceback.format_exc()))


def _serve(conn, state, work) -> None:
    """Run each job received until the pipe closes, sending back its result or why it has none."""
    while True:
        try:
            index, job = conn.recv()
        except EOFError:
            return
        try:
            conn.send(("done", work(job, state, Reporter(conn))))
        except InputError as exc:
            conn.send(("input-error", str(exc)))
        except OSError as exc:  # a full disk, a folder made unwritable: the environment, not a bug
            conn.send(("input-error", f"{exc.filename or 'a file'}: {exc.strerror or exc}"))
        except Fault as exc:
            conn.send(("fault", str(exc)))
        except MemoryError:  # the job's arrays did not fit; the next job may
            conn.send(("fault", "out of memory in the worker"))


def _send(conn, message) -> None:
    try:
        conn.send(message)
    except OSError:
        pass


def _die_with_parent() -> None:
    """Have the kernel kill this process when its parent dies (Linux; elsewhere the pipe's EOF ends it)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


# check's jobs ----------------------------------------------------------------------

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
    unverifiable: float | None = compare.UNVERIFIABLE  # --unverifiable-above
    allow_unverified: bool = False  # --allow-unverified


@dataclass(frozen=True)
class Job:
    """One case for a worker: its number (from 1), scene file, scene and stored reference's location."""

    index: int
    path: Path
    scene: Scene
    location: references.Location | None = None


@dataclass
class WorkerState:
    """A worker's GL context (replaced once when it fails) and the run's settings."""

    settings: Settings
    ctx: object


def worker_setup(settings: Settings) -> WorkerState:
    """What each worker does first: its thread settings and its GL context."""
    threads.set_threads(settings.threads, settings.threads_source)
    return WorkerState(settings, context.get_context(settings.gl))


def run_job(job: Job, state: WorkerState, reporter: Reporter) -> Outcome:
    """One case in a worker: both renders, the comparisons, and at once its images and report section."""
    s = state.settings
    _inject_fault(job.index)

    def gpu_frame(prepared: pipeline.PreparedScene):
        reporter.timed(True)  # only the GPU work is bounded by --timeout: the CPU reference's cost is known
        frame = _gpu_frame(job, prepared, state, reporter)
        reporter.timed(False)
        return frame

    # the CPU reference snaps to the sub-pixel bits of the worker's driver
    result = cases.run_case(job.path, job.scene, state.ctx, s.options, s.vert, s.frag, s.threshold,
                            s.min_coverage, s.relative, gpu_frame=gpu_frame, unverifiable=s.unverifiable,
                            allow_unverified=s.allow_unverified)
    if not s.cpu_checked:
        result = dataclasses.replace(result, case=dataclasses.replace(result.case, cpu_checked=False))
    ref = None
    if job.location is not None:
        # An update records only GPU frames that agree with the CPU reference (all of them with --no-cpu).
        ref = references.check_reference(result.gpu, job.location, result.edge, s.threshold,
                                         update=s.update and result.case.cpu_ok,
                                         attributes=provenance.reference_attributes(result.gpu_attributes,
                                                                                    s.cpu_checked),
                                         bounds=cases.scene_bounds(job.scene, s.relative))
    if s.report is not None:
        html_report.write_case(s.report, job.index, result, ref, s.thresholds)
    return Outcome(result.case, ref and dataclasses.replace(ref, reference=None, diff=None))


def _gpu_frame(job: Job, prepared: pipeline.PreparedScene, state: WorkerState, reporter: Reporter):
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
        raise Fault(f"the GL context failed twice: {_one_line(exc)}") from None


def _checked_render(job: Job, prepared: pipeline.PreparedScene, state: WorkerState, retry: bool = False):
    """A warm GPU frame, with the GL error state checked after it (GL_CONTEXT_LOST among others)."""
    import moderngl

    if not retry and os.environ.get(FAULT_ENV) == f"lose-context:{job.index}":
        raise moderngl.Error(f"context lost (injected by {FAULT_ENV})")
    s = state.settings
    result = cases.warm_gpu_frame(prepared, state.ctx, s.vert, s.frag)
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
