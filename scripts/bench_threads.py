"""The CPU reference's thread settings, on an idle machine and under load: a table of frame times.

    .venv/bin/python scripts/bench_threads.py [--repeat N] [--load N,N,...] [--size S]

Two 512x512 Phong frames (the dodecahedron, and icosphere:6 with about 80k
triangles), each with 1 and 2 numba threads (up to the cores numba may use),
with the BLAS pools limited to one thread during the frame (threadpoolctl, as
``runtime.threads`` does) and left as they are, and with the default that
``runtime.threads`` chooses.  First idle, then under each load of ``--load``
busy processes (default: one fewer than the cores, and one per core), each
a Python loop that ends by itself
after at most ``--max-load-seconds``, started here and stopped when the
measurement ends.

Warm frames (the JIT compiled, the mesh loaded, the buffers reused).  The
configurations are measured in rounds, one frame of each in a shuffled
order (a frame right after a two-thread one finds the threads of that frame
still spinning), so that the machine's own background (other users' jobs)
and that after-effect fall on all of them alike; the table gives the median
of ``--repeat`` rounds, and the quartiles' spread.
"""

from __future__ import annotations

import argparse
import random
import statistics
import subprocess
import sys
import time
from collections import Counter

from phongref.runtime import threads
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render_frame
from phongref.cpu_ref.programs import program
from phongref.cpu_ref.scene import Image, Model, Scene, Shading

BUSY_LOOP = "import time, sys\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


class Case:
    """One scene, prepared once, with its vertex buffer and raster buffers kept."""

    def __init__(self, label: str, scene: Scene) -> None:
        self.label = label
        self.prepared = prepare(scene)
        self.options = CpuOptions()
        self.inputs = vertex_inputs(self.prepared.mesh, program(scene.shading.model).attributes, "triangles")
        self.target = RasterTarget()
        self.triangles = len(self.inputs.primitives.offsets) - 1

    def frame(self, count: int | None, blas: int | None) -> tuple[float, int]:
        """One frame's seconds and the numba threads it ran with (count None: the default)."""
        with threads.render_threads(blas_threads=blas, threads=count) as chosen:
            start = time.perf_counter()
            render_frame(self.prepared, self.options, self.inputs, self.target)
            return time.perf_counter() - start, chosen.threads


def configurations(max_threads: int) -> list[tuple[str, int | None, int | None]]:
    """(label, numba threads or None for the default, BLAS limit or None)."""
    counts = sorted({1, min(2, max_threads)})
    configs = [(f"{n} thread{'s' * (n > 1)}, BLAS {'limited' if blas else 'as is'}", n, blas)
               for n in counts for blas in (threads.BLAS_THREADS, None)]
    configs.append(("default (runtime.threads)", None, threads.BLAS_THREADS))
    return configs


def measure(cases: list[Case], configs, repeat: int) -> dict:
    """{(case label, config label): (times, Counter of thread counts)}, in interleaved rounds."""
    results = {(c.label, label): ([], Counter()) for c in cases for label, _, _ in configs}
    for case in cases:
        for _, count, blas in configs:
            case.frame(count, blas)  # warm-up: JIT (or cache load), first-touch pages
    order = random.Random(1)
    for _ in range(repeat):
        for case in cases:
            for label, count, blas in order.sample(configs, len(configs)):
                seconds, used = case.frame(count, blas)
                times, counts = results[(case.label, label)]
                times.append(seconds)
                counts[used] += 1
    return results


class Load:
    """N busy processes, bounded in time, stopped on exit."""

    def __init__(self, count: int, max_seconds: float) -> None:
        self.count, self.max_seconds = count, max_seconds
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Load:
        self.procs = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP, str(self.max_seconds)])
                      for _ in range(self.count)]
        time.sleep(0.5)  # let them start spinning
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            p.wait()


def quartiles(times: list[float]) -> tuple[float, float, float]:
    q = statistics.quantiles(times, n=4) if len(times) > 1 else [times[0]] * 3
    return q[0] * 1e3, statistics.median(times) * 1e3, q[2] * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="rounds per condition (default 15)")
    cores = threads.cores()
    parser.add_argument("--load", default=",".join(str(n) for n in sorted({max(cores - 1, 1), cores})),
                        help="busy processes for the loaded runs, comma-separated (default: cores - 1 and cores)")
    parser.add_argument("--size", type=int, default=512, help="image side in pixels (default 512)")
    parser.add_argument("--max-load-seconds", type=float, default=300.0, help="the busy processes end by themselves after this")
    args = parser.parse_args()
    reuse_freed_memory()

    image = Image(args.size, args.size)
    cases = [Case("dodecahedron", Scene(image=image, shading=Shading(model="phong"))),
             Case("icosphere:6", Scene(image=image, models=(Model(mesh="icosphere:6"),), shading=Shading(model="phong")))]
    configs = configurations(threads.max_threads())
    print(f"CPU reference, Phong, {args.size}x{args.size}, float64; {threads.cores()} cores, "
          f"numba {threads.max_threads()} threads at most; median of {args.repeat} interleaved rounds (ms), "
          f"[lower-upper quartile]")
    conditions = [("idle", 0)] + [(f"load {n}", n) for n in (int(v) for v in args.load.split(","))]
    table = {}
    for name, load in conditions:
        before = open("/proc/loadavg").read().split()
        start = time.perf_counter()
        with Load(load, args.max_load_seconds):
            table[name] = measure(cases, configs, args.repeat)
        print(f"  {name}: {time.perf_counter() - start:.1f} s, /proc/loadavg before: {' '.join(before[:4])}", flush=True)

    header = f"{'scene':26s} {'configuration':28s}" + "".join(f"{name:>24s}" for name, _ in conditions)
    print(header)
    for case in cases:
        for label, count, _ in configs:
            cells = []
            for name, _ in conditions:
                times, used = table[name][(case.label, label)]
                lo, med, hi = quartiles(times)
                cells.append(f"{med:8.1f} [{lo:5.1f}-{hi:5.1f}]")
            extra = ""
            if count is None:
                extra = "   threads used: " + "; ".join(
                    f"{name} " + ", ".join(f"{n}x{k}" for k, n in sorted(table[name][(case.label, label)][1].items()))
                    for name, _ in conditions)
            print(f"{case.label + f' ({case.triangles} tris)':26s} {label:28s}" + "".join(f"{c:>24s}" for c in cells) + extra)


if __name__ == "__main__":
    main()
