"""How many threads the CPU reference renders with, set in one place.

Two thread pools share the cores while the CPU reference renders: numba's
(the rasterizer fills one band of rows per thread in the direct modes, and the
lighting and gather kernels split their loops across them) and the BLAS
library's that numpy links (OpenBLAS), which the vertex stage's matrix
products wake.  OpenBLAS's threads keep spinning for a while after a call and
then compete with numba's, and numba's fork-join loops wait for their slowest
thread: on a machine that is busy with other processes a frame with two
threads measured ten times slower than with one (``scripts bench threads``
and the README's speed section have the numbers).  So :func:`render_threads`,
which ``pipeline.render_with_geometry`` enters for every frame, sets numba's
thread count for the frame, limits the BLAS pools to one thread through
threadpoolctl, and puts both back afterwards.

The thread count, the first of these that is set:

1. :func:`set_threads` (the command line's ``--threads N``);
2. the environment variable ``PHONGREF_THREADS``;
3. the default, :func:`default_threads`: one thread in a pytest-xdist worker
   (``PYTEST_XDIST_WORKER``: the workers share the cores already); else the
   cores numba may use less the other processes' tasks that are running or
   waiting for a core (read from ``/proc`` at each frame), at least one.  On a
   two-core machine: two threads when it is otherwise idle, one as soon as
   anything else runs.

A count is capped at numba's ``NUMBA_NUM_THREADS`` (the cores, unless set),
the most threads numba starts.  The rasterizer gives every pixel the same
value whatever the number of bands in the direct modes, so the count changes
speed, never the image; ``incremental`` evaluation always fills one band.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from .errors import InputError

ENV = "PHONGREF_THREADS"
XDIST_WORKER = "PYTEST_XDIST_WORKER"
BLAS_THREADS = 1  # while the CPU reference renders

_requested: tuple[int, str] | None = None  # set_threads: (count, where it came from)
_last: Settings | None = None  # what the latest frame used
_controller = None  # threadpoolctl.ThreadpoolController, made once


@dataclass(frozen=True)
class Settings:
    """The thread settings of a CPU frame.

    threads : int              numba threads (and raster bands in the direct modes)
    source : str               where the count came from: "--threads", "PHONGREF_THREADS", "default ..."
    blas_threads : int | None  the BLAS pools' limit during the frame (None: left as they were)
    """

    threads: int
    source: str
    blas_threads: int | None = BLAS_THREADS


def parse_threads(value: str | int, where: str) -> int:
    """A thread count of 1 or more from ``where`` (an option or the variable); InputError otherwise."""
    try:
        count = int(value, 10) if isinstance(value, str) else value
        if isinstance(count, bool) or not isinstance(count, int):
            raise ValueError
    except ValueError:
        raise InputError(f"{where}: expected a whole number of threads (1 or more), got {value!r}") from None
    if count < 1:
        raise InputError(f"{where}: expected 1 or more threads, got {count}")
    return count


def set_threads(count: int | str | None, source: str = "--threads") -> None:
    """Fix the thread count for this process's frames (None: back to the variable and the default)."""
    global _requested
    _requested = None if count is None else (parse_threads(count, source), source)


def from_environment() -> int | None:
    """PHONGREF_THREADS as a count, None when unset or empty; InputError when malformed."""
    value = os.environ.get(ENV, "").strip()
    return parse_threads(value, ENV) if value else None


def max_threads() -> int:
    """The most threads numba runs (NUMBA_NUM_THREADS, the cores by default)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def other_runnable_tasks() -> int | None:
    """Tasks of other processes running or waiting for a core right now (None where unknown).

    The kernel's count of runnable tasks (the fourth field of /proc/loadavg,
    ``running/total``) less this process's own: the thread asking, and those
    of our pools still spinning after the previous frame, which would
    otherwise make a frame after a two-thread frame think the machine busy.
    """
    # When the kernel counts one runnable task, it is the thread asking: no
    # need to look at ours.  Otherwise our threads are counted between two
    # reads of the total and the smaller total taken, so that a thread of
    # ours (numba's, BLAS's, the GL driver's) that stops spinning meanwhile
    # does not pass for another process's task.  Sampled every millisecond on
    # this idle machine, 1% of samples still see another task (kernel
    # threads), and 1 to 3 of 15 CPU frames that each follow a GPU frame run
    # on one thread (median frame time within the noise of --threads 2).
    first = _runnable_tasks()
    if first is None or first <= 1:
        return None if first is None else 0
    own = _own_runnable_tasks()
    second = _runnable_tasks()
    return max(min(first, second if second is not None else first) - own, 0)


def _runnable_tasks() -> int | None:
    """The kernel's count of running or runnable tasks, the fourth field of /proc/loadavg."""
    try:
        with open("/proc/loadavg", "rb") as f:
            return int(f.read().split()[3].split(b"/")[0])
    except (OSError, ValueError, IndexError):
        return None


def _own_runnable_tasks() -> int:
    """This process's threads in state R (running or runnable), the caller included."""
    count = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return 1
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue  # the thread has ended
        if stat[stat.rindex(b")") + 2:][:1] == b"R":  # the state follows "(name) "
            count += 1
    return max(count, 1)


def default_threads() -> tuple[int, str]:
    """The default count and why (see the module docstring)."""
    if os.environ.get(XDIST_WORKER):
        return 1, f"default: one per pytest-xdist worker ({XDIST_WORKER})"
    available = min(cores(), max_threads())
    if available <= 1:
        return 1, "default: one core"
    others = other_runnable_tasks()
    if others:
        idle = max(available - others, 1)
        return idle, f"default: {others} other runnable tasks on {available} cores"
    return available, f"default: {available} cores"


def settings() -> Settings:
    """The settings a frame started now would use."""
    if _requested is not None:
        count, source = _requested
    elif (count := from_environment()) is not None:
        source = ENV
    else:
        count, source = default_threads()
    limit = max_threads()
    if count > limit:
        count, source = limit, f"{source}, capped at NUMBA_NUM_THREADS={limit}"
    return Settings(count, source)


def last_used() -> Settings | None:
    """The settings of the latest CPU frame in this process (None before the first)."""
    return _last


def _blas_pools():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


@contextmanager
def render_threads(blas_threads: int | None = BLAS_THREADS, threads: int | None = None) -> Iterator[Settings]:
    """Apply the thread settings for one CPU frame, and restore the previous ones afterwards.

    ``threads`` overrides the resolved count (the benchmark compares counts
    this way); ``blas_threads=None`` leaves the BLAS pools alone.
    """
    import numba

    global _last
    chosen = settings() if threads is None else Settings(min(parse_threads(threads, "threads"), max_threads()), "caller")
    chosen = Settings(chosen.threads, chosen.source, blas_threads)
    previous = numba.get_num_threads()
    numba.set_num_threads(chosen.threads)
    try:
        if blas_threads is None:
            _last = chosen
            yield chosen
        else:
            with _blas_pools().limit(limits=blas_threads, user_api="blas"):
                _last = chosen
                yield chosen
    finally:
        numba.set_num_threads(previous)
