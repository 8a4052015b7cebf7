"""The CPU reference's thread settings, on an idle machine and under load: a table of frame times.

    .venv/bin/python -P scripts bench threads [--repeat N] [--load N,N,...] [--size S] [--json FILE]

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
scenes' configurations are measured in rounds, one frame of each in a
shuffled order (a frame right after a two-thread one finds the threads of
that frame still spinning), so that the machine's own background (other
users' jobs) and that after-effect fall on all of them alike; the table gives
the median of ``--repeat`` rounds, and the quartiles' spread (``--json``: the
range too).  The thread settings are entered and left outside the timed
frame.
"""

from __future__ import annotations

import contextlib
import random
import subprocess
import sys
import time
from collections import Counter

from bench import harness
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

    def frame(self) -> None:
        render_frame(self.prepared, self.options, self.inputs, self.target)

    @contextlib.contextmanager
    def settings(self, count: int | None, blas: int | None, used: list[int]):
        """The thread settings of one frame (count None: the default); the numba threads chosen go to ``used``."""
        with threads.render_threads(blas_threads=blas, threads=count) as chosen:
            used.append(chosen.threads)
            yield


def configurations(max_threads: int) -> list[tuple[str, int | None, int | None]]:
    """(label, numba threads or None for the default, BLAS limit or None)."""
    counts = sorted({1, min(2, max_threads)})
    configs = [(f"{n} thread{'s' * (n > 1)}, BLAS {'limited' if blas else 'as is'}", n, blas)
               for n in counts for blas in (threads.BLAS_THREADS, None)]
    configs.append(("default (runtime.threads)", None, threads.BLAS_THREADS))
    return configs


def measure(cases: list[Case], configs, repeat: int) -> dict:
    """{(case label, config label): (Timing, Counter of thread counts)}, in interleaved rounds."""
    keys, candidates, used = [], [], []
    for case in cases:
        for label, count, blas in configs:
            keys.append((case.label, label))
            used.append([])
            candidates.append(harness.Candidate(f"{case.label}, {label}", case.frame,
                                                lambda c=case, n=count, b=blas, u=used[-1]: c.settings(n, b, u)))
    # warm-up: JIT (or cache load), first-touch pages; the first thread count of each is the warm-up's
    timings = harness.interleaved(candidates, repeat, shuffle=random.Random(1))
    return {key: (timing, Counter(seen[1:])) for key, timing, seen in zip(keys, timings, used)}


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


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=15, help="rounds per condition (default 15)")
    cores = threads.cores()
    parser.add_argument("--load", default=",".join(str(n) for n in sorted({max(cores - 1, 1), cores})),
                        help="busy processes for the loaded runs, comma-separated (default: cores - 1 and cores)")
    parser.add_argument("--size", type=int, default=512, help="image side in pixels (default 512)")
    parser.add_argument("--max-load-seconds", type=float, default=300.0, help="the busy processes end by themselves after this")
    args = parser.parse_args()
    reuse_freed_memory()
    report = harness.Report("threads", args, None)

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
        report.section(name, busy_processes=load, loadavg_before=before[:4])
        for (case_label, label), (timing, used) in table[name].items():
            report.row(scene=case_label, configuration=label, frame=timing, threads_used=dict(used))

    header = f"{'scene':26s} {'configuration':28s}" + "".join(f"{name:>24s}" for name, _ in conditions)
    print(header)
    for case in cases:
        for label, count, _ in configs:
            cells = []
            for name, _ in conditions:
                lo, med, hi = (1e3 * t for t in table[name][(case.label, label)][0].quartiles())
                cells.append(f"{med:8.1f} [{lo:5.1f}-{hi:5.1f}]")
            extra = ""
            if count is None:
                extra = "   threads used: " + "; ".join(
                    f"{name} " + ", ".join(f"{n}x{k}" for k, n in sorted(table[name][(case.label, label)][1].items()))
                    for name, _ in conditions)
            print(f"{case.label + f' ({case.triangles} tris)':26s} {label:28s}" + "".join(f"{c:>24s}" for c in cells) + extra)
    report.write()


if __name__ == "__main__":
    main()
