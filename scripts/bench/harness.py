"""What every benchmark shares: warm-up, interleaved rounds, medians and ranges, the header, JSON.

A benchmark times *candidates* (functions: a frame, a command, a step) with
:func:`interleaved`: each is run ``warmup`` times untimed (JIT or cache
load, shader compile, first-touch allocations), then ``rounds`` times, one
run of every candidate per round, in turn, so that a drift in the machine's
load (other jobs on a shared machine, a CPU's clock) falls on all of them
alike and their ratios mean something.  Each candidate's samples make a
:class:`Timing`: its median and its range (min-max).

:class:`Report` prints the header first (the machine: CPU model and cores,
the GL renderer, the load average) and gathers what the benchmark prints as
sections of rows, which ``--json FILE`` writes at the end, atomically (a
reader never sees half a file); see README.md for the shape.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import random
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from phongref.cpu_ref.output import check_writable_folder, replaced_atomically
from phongref.runtime.errors import InputError

# --clock cpu: the process's CPU time (every thread's, llvmpipe's and numba's
# too), the work a run takes, which other jobs on a shared machine disturb far
# less than its wall time.
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
SCRIPTS = Path(__file__).resolve().parent.parent  # the folder `python -P scripts` runs


@dataclass
class Timing:
    """The timed samples of one candidate, in seconds, in the order taken (its label, when it has one)."""

    label: str | None = None
    seconds: list[float] = field(default_factory=list)

    def add(self, seconds: float) -> None:
        self.seconds.append(seconds)

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)

    @property
    def min(self) -> float:
        return min(self.seconds)

    @property
    def max(self) -> float:
        return max(self.seconds)

    def quartiles(self) -> tuple[float, float, float]:
        """Lower quartile, median, upper quartile (all the one sample when there is one)."""
        if len(self.seconds) < 2:
            return (self.seconds[0],) * 3
        q = statistics.quantiles(self.seconds, n=4)
        return q[0], self.median, q[2]

    def cell(self, scale: float = 1e3, digits: int = 1) -> str:
        """``median [min-max]``, in milliseconds unless ``scale`` says otherwise (1: seconds)."""
        f = f".{digits}f"
        return f"{self.median * scale:{f}} [{self.min * scale:{f}}-{self.max * scale:{f}}]"

    def as_json(self) -> dict[str, Any]:
        named = {} if self.label is None else {"label": self.label}
        return {**named, "median_s": self.median, "min_s": self.min, "max_s": self.max,
                "samples_s": list(self.seconds)}


@dataclass(frozen=True)
class Candidate:
    """One thing timed: ``run``, under ``around`` (entered and left outside the timed part) when given."""

    label: str | None
    run: Callable[[], object]
    around: Callable[[], AbstractContextManager] | None = None


def timed(fn: Callable[[], object], clock: Callable[[], float] = time.perf_counter) -> float:
    """The seconds one call of ``fn`` takes by ``clock``."""
    start = clock()
    fn()
    return clock() - start


def interleaved(candidates: Sequence[Candidate | Callable[[], object]], rounds: int, *, warmup: int = 1,
                clock: Callable[[], float] = time.perf_counter, shuffle: random.Random | None = None) -> list[Timing]:
    """Time candidates in turn, round after round, after ``warmup`` untimed runs of each.

    Parameters
    ----------
    candidates : Candidate or plain functions (unlabelled)
    rounds : int                  timed runs of each candidate, one per round
    warmup : int                  untimed runs of each first
    clock : callable              a CLOCKS value
    shuffle : random.Random       when given, each round runs the candidates in an order drawn
        from it (a run right after another may find that one's threads still spinning:
        the order spreads that after-effect over all of them)

    Returns
    -------
    list of Timing, in ``candidates``' order
    """
    todo = [c if isinstance(c, Candidate) else Candidate(None, c) for c in candidates]
    for _ in range(warmup):
        for c in todo:
            with (c.around or nullcontext)():
                c.run()
    timings = [Timing(c.label) for c in todo]
    for _ in range(rounds):
        order = shuffle.sample(range(len(todo)), len(todo)) if shuffle else range(len(todo))
        for k in order:
            with (todo[k].around or nullcontext)():
                timings[k].add(timed(todo[k].run, clock))
    return timings


def medians_ms(candidates: Sequence[Candidate | Callable[[], object]], rounds: int, **kwargs) -> list[float]:
    """:func:`interleaved`'s medians, in milliseconds."""
    return [t.median * 1e3 for t in interleaved(candidates, rounds, **kwargs)]


def cpu_model() -> str:
    """The CPU's model name, from /proc/cpuinfo (Linux), else what the platform says."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Hardware", "Processor", "cpu model"):
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine() -> dict[str, Any]:
    """The machine a benchmark ran on: CPU model, cores (all, and those this process may use), load."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "usable_cores": usable,
            "loadavg": list(os.getloadavg()), "platform": platform.platform(),
            "python": platform.python_version()}


PROBE = "from phongref.gpu.context import get_context; print(get_context().info['GL_RENDERER'])"


def gl_renderer(ctx=None) -> str:
    """The GL_RENDERER string of ``ctx``; without one, of the context a fresh process gets
    (for the benchmarks whose GL runs in child processes, or later)."""
    if ctx is not None:
        return ctx.info["GL_RENDERER"]
    try:
        done = subprocess.run([sys.executable, "-P", "-c", PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "unknown (no context in 120 s)"
    lines = done.stdout.strip().splitlines()
    return lines[-1] if done.returncode == 0 and lines else f"unknown (exit {done.returncode})"


def parser(doc: str) -> argparse.ArgumentParser:
    """A benchmark's argument parser: described by its docstring's first line, with ``--json FILE``."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the results here (JSON)")
    return p


def _plain(value: Any) -> Any:
    """Options and rows as JSON values: paths as text, timings as their numbers."""
    if isinstance(value, Timing):
        return value.as_json()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


class Report:
    """A benchmark's results: the header printed at once, sections of rows, JSON at the end.

    Parameters
    ----------
    name : str                    the benchmark (``gpu`` for ``scripts bench gpu``)
    args : argparse.Namespace     its options, recorded
    gl : str or None              the GL renderer string (:func:`gl_renderer`); None: the
        benchmark draws nothing with GL
    """

    def __init__(self, name: str, args: argparse.Namespace, gl: str | None) -> None:
        self.path: Path | None = getattr(args, "json", None)
        if self.path is not None:  # refused now, not after the measurements
            try:
                check_writable_folder(self.path.parent, "--json folder")
            except InputError as exc:
                sys.exit(str(exc))
        about = machine()
        self.doc: dict[str, Any] = {
            "benchmark": name,
            "options": _plain({k: v for k, v in vars(args).items() if k != "json"}),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "machine": about,
            "gl_renderer": gl,
            "sections": [],
        }
        load = " ".join(f"{x:.2f}" for x in about["loadavg"])
        print(f"machine: {about['cpu']}, {about['cores']} cores ({about['usable_cores']} usable); "
              f"load average {load}")
        print(f"GL: {gl if gl is not None else 'not used'}", flush=True)

    def section(self, title: str, **about: Any) -> None:
        """Start a section (a table): its title and what else describes it (units, sizes)."""
        self.doc["sections"].append({"title": title, **_plain(about), "rows": []})

    def row(self, **fields: Any) -> None:
        """Add a row to the current section (one is started, untitled, if none is)."""
        if not self.doc["sections"]:
            self.section("")
        self.doc["sections"][-1]["rows"].append(_plain(fields))

    def write(self) -> None:
        """Write the JSON file, when ``--json`` asked for one: whole, or not at all."""
        if self.path is None:
            return
        self.doc["finished"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        self.doc["loadavg_end"] = list(os.getloadavg())
        with replaced_atomically(self.path) as tmp:
            tmp.write_text(json.dumps(self.doc, indent=1) + "\n")


def command(group: str, name: str, *args: str) -> list[str]:
    """The command line that runs ``scripts GROUP NAME ARGS`` in a fresh process of this Python."""
    return [sys.executable, "-P", str(SCRIPTS), group, name, *args]
