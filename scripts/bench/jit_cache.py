"""First-process cost of numba's JIT: a fresh cache, a fresh cache with the shipped kernels, a kept cache.

    .venv/bin/python -P scripts bench jit_cache [--repeat N] [--kernels] [--json FILE]

Each measurement is a fresh process with ``NUMBA_CACHE_DIR`` pointing at a
folder of this script's.  "cold" runs start with the folder empty and no
shipped kernels (``cpu_ref/jit-cache`` moved aside for the run): everything
is compiled.  "shipped" runs start with the folder empty and the kernels
``scripts/build/build_jit_cache.py`` made (it is run first when they are missing):
they are copied in and loaded.  "warm" runs find the folder the cold run
filled.  Three commands: ``phongref check`` of the seed's Phong scene
(256x256), ``phongref render`` of it at 512x512 on the CPU, and the test
suite's first test (``tests/test_check.py``, a ``phongref check`` of the
expected-image scenes).  Prints the wall time of the whole process, median
[min-max] of ``--repeat`` rounds, each round running every command cold,
warm and shipped in turn (no warm-up: what is measured is the first
process's state).

``--kernels`` first lists what a cold ``phongref check`` of that scene
compiles: each kernel specialization numba compiles at its first call (the
kernels it calls are compiled with it, inside its time), from numba's
compile events, in a fresh process that renders the case's CPU frame as
check's worker does.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from bench import harness

ROOT = harness.SCRIPTS.parent
SHIPPED = ROOT / "cpu_ref" / "jit-cache"
SCENE = ROOT / "tests" / "fixtures" / "vectors" / "seed_phong.toml"
FIRST_TEST = "tests/test_check.py::test_check_passes_the_vectors_and_prints_the_contract_json"

KERNELS = """
import sys, time
import numba.core.event as event

class Compiles(event.Listener):
    def __init__(self):
        self.open, self.done = [], []
    def on_start(self, e):
        self.open.append(time.perf_counter())
    def on_end(self, e):
        start = self.open.pop()
        if not self.open:  # a kernel called first from Python; its callees are compiled inside it
            f = e.data["dispatcher"].py_func
            self.done.append((time.perf_counter() - start, f"{f.__module__.rsplit('.', 1)[-1]}.{f.__name__}",
                              e.data["args"]))

compiles = Compiles()
event.register("numba:compile", compiles)
from phongref import api
from phongref.cpu_ref import pipeline
from phongref.validate import cases

start = time.perf_counter()
cases.render_cpu(pipeline.prepare(api.load_scene(sys.argv[1])), pipeline.CpuOptions(subpixel_bits=8))
total = time.perf_counter() - start
for seconds, name, args in compiles.done:
    dtypes = sorted({str(a.dtype) for a in args if hasattr(a, "dtype")})
    print(f"  {seconds:6.2f} s  {name:32s} {'/'.join(dtypes)}")
print(f"  {sum(s for s, _, _ in compiles.done):6.2f} s  {len(compiles.done)} specializations compiled "
      f"(first CPU frame {total:.2f} s)")
"""


def commands(out: Path) -> dict[str, list[str]]:
    phongref = str(Path(sys.executable).parent / "phongref")
    return {
        "phongref check (seed, 256x256)": [phongref, "check", str(SCENE)],
        "phongref render (CPU, 512x512)": [phongref, "render", str(SCENE), "--backend", "cpu", "--size", "512x512",
                                           "-o", str(out / "frame.exr")],
        "pytest, the suite's first test": [sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider", FIRST_TEST],
    }


def timed(command: list[str], cache: Path) -> float:
    """The wall seconds of the command, run with NUMBA_CACHE_DIR=cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    return harness.timed(lambda: subprocess.run(command, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL,
                                                stderr=subprocess.DEVNULL))


@contextlib.contextmanager
def without_shipped():
    """The shipped kernels moved aside while the block runs."""
    aside = SHIPPED.with_name(SHIPPED.name + ".aside")
    SHIPPED.rename(aside)
    try:
        yield
    finally:
        aside.rename(SHIPPED)


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--kernels", action="store_true", help="first list what a cold check compiles")
    args = parser.parse_args()
    report = harness.Report("jit_cache", args, harness.gl_renderer())
    if not SHIPPED.is_dir():
        subprocess.run([sys.executable, "-P", str(ROOT / "scripts" / "build" / "build_jit_cache.py")], check=True)
    with tempfile.TemporaryDirectory(prefix="phongref-jit-") as tmp:
        tmp = Path(tmp)
        if args.kernels:
            print("what a cold `phongref check` of the seed scene compiles (seconds, kernel, dtypes):")
            with without_shipped():
                env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "kernels"))
                subprocess.run([sys.executable, "-P", "-c", KERNELS, str(SCENE)], env=env, check=True)
        print(f"fresh process each, NUMBA_CACHE_DIR under {tmp}; wall seconds, median [min-max] of {args.repeat}")
        timings = {label: (harness.Timing("cold"), harness.Timing("shipped"), harness.Timing("warm"))
                   for label in commands(tmp)}
        for i in range(args.repeat):  # rounds: every command in turn, cold and warm, then shipped
            for k, (label, command) in enumerate(commands(tmp).items()):
                cold, shipped, warm = timings[label]
                cache = tmp / f"cache-{i}-{k}"
                with without_shipped():
                    cold.add(timed(command, cache))
                    warm.add(timed(command, cache))
                shutil.rmtree(cache)
                shipped.add(timed(command, cache))
                shutil.rmtree(cache)
        print(f"{'command':32s} {'cold (empty cache)':>20s} {'shipped kernels':>20s} {'warm (cache kept)':>20s}")
        report.section("first-process wall time (seconds)")
        for label, (cold, shipped, warm) in timings.items():
            cells = [t.cell(scale=1, digits=1) for t in (cold, shipped, warm)]
            print(f"{label:32s} {cells[0]:>20s} {cells[1]:>20s} {cells[2]:>20s}", flush=True)
            report.row(command=label, cold=cold, shipped=shipped, warm=warm)
    report.write()


if __name__ == "__main__":
    main()
