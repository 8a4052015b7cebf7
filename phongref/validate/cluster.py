"""``check --cluster ADDRESS``: the cases of one run on a Dask distributed cluster.

The same jobs as ``--jobs N`` (:func:`phongref.validate.check.run_jobs`), on
workers that may be on other machines, gathered into the same outcomes, so
the summary, the JSON, JUnit and the report do not change:

- each Dask worker thread keeps one GL context and a warm JIT for the run
  (created by its first case, kept on the worker, keyed by the run's settings);
- a case whose worker dies fails with the reason and the batch goes on (the
  scheduler may first retry it elsewhere, as it does for any task);
- ``--timeout`` is kept by a watchdog in the worker: a case whose GPU work
  overruns it sets a Dask ``Event`` for the case and ends its worker's
  process (the nanny starts a new one); when the scheduler retries the case,
  it fails at once with ``timed out`` instead of running again;
- notes (a GL context replaced) come back as Dask events and are printed on
  stderr as with ``--jobs``.

``ADDRESS`` is a scheduler (``tcp://host:8786``, as ``dask scheduler``
prints), or ``local:N`` for a local cluster of N worker processes on this
machine (one thread each).  Scene files, meshes, shaders, references and the
report's folder are read and written by the workers at the paths this
machine gives, so on a real cluster they must be on a file system every
worker sees at the same path.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Callable, Sequence

from phongref.runtime.errors import InputError

from . import workers

NOTES = "phongref-notes"  # the pub/sub topic the workers' notes and timeouts go to


def parse_address(text: str) -> tuple[str | None, int]:
    """(scheduler address, 0) or (None, N) for ``local:N``."""
    if text.startswith("local:"):
        count = text.partition(":")[2]
        if not count.isdigit() or int(count) < 1:
            raise InputError(f"--cluster: expected local:N with N >= 1 worker processes, got {text!r}")
        return None, int(count)
    if "://" not in text and ":" not in text:
        raise InputError(f"--cluster: expected a scheduler address such as tcp://host:8786, or local:N, got {text!r}")
    return text, 0


@contextlib.contextmanager
def client_for(address: str):
    """A connected Dask client: to the scheduler at ``address``, or to a local cluster it starts."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("--cluster: needs Dask distributed; pip install 'phongref[cluster]'") from None
    scheduler, local = parse_address(address)
    settings = {"distributed.worker.daemon": False, "logging": {"distributed": "error"},
                # a local cluster fails a case whose worker dies at once, as --jobs does; a
                # scheduler of your own keeps its own allowed-failures (3 retries by default)
                "distributed.scheduler.allowed-failures": 0}
    with dask.config.set(settings), contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                                                       dashboard_address=None))
            scheduler = cluster.scheduler_address
        try:
            client = stack.enter_context(Client(scheduler, timeout="10s"))
        except OSError as exc:
            raise InputError(f"--cluster: cannot reach the scheduler at {scheduler}: {exc}") from None
        yield client


class _Watchdog(workers.Reporter):
    """A job's reporter on a Dask worker: ``timed`` phases bounded by the timeout, notes sent as events."""

    def __init__(self, worker, marker: str, timeout: float | None) -> None:
        self._worker, self._marker, self._timeout, self._timer = worker, marker, timeout, None

    def timed(self, on: bool) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if on and self._timeout:
            self._timer = threading.Timer(self._timeout, self._overrun)
            self._timer.daemon = True
            self._timer.start()

    def note(self, text: str) -> None:
        self._worker.log_event(NOTES, text)

    def _overrun(self) -> None:
        from distributed import Event
        Event(self._marker).set()  # the scheduler's retry of the case fails at once
        os.kill(os.getpid(), signal.SIGKILL)  # GPU work cannot be interrupted; the process can


def _run_on_worker(job, settings, setup: Callable, work: Callable, timeout: float | None, marker: str):
    """A Dask task: one job on this worker thread, with its state made once per run and thread."""
    from distributed import Event, get_worker

    if Event(marker).is_set():  # a case that timed out before is not run again
        raise workers.Fault(workers.timed_out(timeout))
    worker = get_worker()
    states = worker.__dict__.setdefault("_phongref_states", {})
    key = (repr(settings), threading.get_ident())
    if key not in states:
        if len(states) >= 8:  # runs of the past on a long-lived cluster: their contexts go
            states.clear()
        states[key] = setup(settings)
    reporter = _Watchdog(worker, marker, timeout)
    try:
        return work(job, states[key], reporter)
    finally:
        reporter.timed(False)


def _lost(exc: BaseException) -> str:
    """The reason a case fails when the cluster could not finish it."""
    if type(exc).__name__ == "KilledWorker":
        return "worker died: the cluster lost the worker running it (KilledWorker)"
    return f"worker lost: {type(exc).__name__}: {exc}".splitlines()[0]


def run_batch(client, jobs: Sequence, setup: Callable, work: Callable, settings, timeout: float | None,
              fault: Callable, on_result: Callable = lambda outcome: None,
              on_note: Callable = lambda text: None) -> list:
    """Every job on the cluster; outcomes in the jobs' order (see :func:`workers.run_batch`)."""
    from distributed import Event, as_completed

    run = f"{os.getpid()}-{id(jobs)}"
    markers = [f"phongref-timeout-{run}-{i}" for i in range(len(jobs))]
    futures = {client.submit(_run_on_worker, job, settings, setup, work, timeout, markers[i],
                             pure=False, key=f"phongref-case-{run}-{i}"): i
               for i, job in enumerate(jobs)}
    outcomes: list = [None] * len(jobs)
    shown = 0

    def notes() -> None:
        nonlocal shown
        events = client.get_events(NOTES)
        for _, text in events[shown:]:
            on_note(text)
        shown = len(events)

    try:
        for future in as_completed(list(futures)):
            i = futures[future]
            try:
                outcomes[i] = future.result()
            except (InputError, OSError):  # the user's to fix, or the disk's: the batch stops, as in one process
                raise
            except workers.Fault as exc:
                outcomes[i] = fault(jobs[i], str(exc))
            except Exception as exc:  # noqa: BLE001 (a worker lost: the case fails, the batch goes on)
                overran = Event(markers[i], client=client).is_set()  # its watchdog ended the worker
                outcomes[i] = fault(jobs[i], workers.timed_out(timeout) if overran else _lost(exc))
            notes()
            on_result(outcomes[i])
    finally:
        client.cancel(list(futures))
    return outcomes
