"""How frame time grows with triangles and pixels, for both backends; the CPU reference's memory.

    .venv/bin/python -P scripts bench growth [--repeat N] [--clock wall|cpu]
                                             [--section all|triangles|pixels|memory|profile] [--json FILE]

- triangles: generated icospheres of 80 to 1.3M triangles (levels 1 to 8) at
  1024x1024, Phong; the GPU and CPU frames taken in turn (side by side, one
  process), medians [min-max] of N warm frames;
- pixels: the seed's dodecahedron at 256^2 to 4096^2 pixels, the same way;
- for each, the exponent b of time ~ a count^b, fitted by least squares on
  log time against log count, over every point and over the large end (the
  points from 10^4 triangles, from 1024^2 pixels), where fixed costs no
  longer hide the growth;
- memory: the CPU reference's peak at 4096x4096 (Phong, float64), in a fresh
  child process, for the first frame (which makes the raster target) and a
  warm one: numpy's allocations through tracemalloc, and the resident set's
  peak growth (Linux's VmHWM, which also sees numba's own allocations), against
  the size of one image-sized float64 buffer;
- profile: where a warm CPU frame's time goes, by function (cProfile's own
  time per function over N frames), for the dodecahedron at 1024x1024 and the
  1.3M-triangle icosphere.

``--clock cpu`` times by the process's CPU time (every thread's, llvmpipe's
too): the work a frame takes, which other jobs on a shared machine disturb
less than its wall time.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import subprocess

import numpy as np

from bench import harness
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render
from phongref.cpu_ref.programs import program
from phongref.cpu_ref.scene import Image, Model, Scene, Shading

LEVELS = range(1, 9)  # icosphere:k has 20 * 4^k triangles: 80 to 1.3M
SIZES = (256, 512, 1024, 2048, 4096)
MEMORY_SIZE = 4096


def icosphere_scene(level: int, size: int = 1024) -> Scene:
    return Scene(image=Image(size, size), models=(Model(mesh=f"icosphere:{level}"),), shading=Shading(model="phong"))


def dodecahedron_scene(size: int) -> Scene:
    return Scene(image=Image(size, size), shading=Shading(model="phong"))


def cpu_frame(scene: Scene):
    """A function drawing a warm CPU frame of the scene (vertex buffers and raster target kept)."""
    prepared = prepare(scene)
    inputs = vertex_inputs(prepared.mesh, program(scene.shading.model).attributes, "triangles")
    target = RasterTarget()
    return prepared, lambda: render(prepared, CpuOptions(), inputs, target)


def side_by_side(scene: Scene, ctx, repeat: int, clock) -> list[harness.Timing]:
    """GPU and CPU frame times, frames taken in turn after one warm-up each."""
    from phongref.gpu import render as gpu_render

    prepared, cpu = cpu_frame(scene)
    return harness.interleaved([harness.Candidate("GPU", lambda: gpu_render.render(prepared, ctx)),
                                harness.Candidate("CPU", cpu)], repeat, clock=clock)


def exponent(counts, times) -> float:
    """b in time ~ a count^b: the least-squares slope of log time against log count."""
    return float(np.polyfit(np.log(np.asarray(counts, float)), np.log(np.asarray(times, float)), 1)[0])


def sweep(label: str, points, ctx, repeat: int, clock, large_from: int, report: harness.Report) -> None:
    """Print GPU and CPU times over (count, scene) points, then the fitted exponents (of the medians)."""
    print(f"\n{label}: warm frames, median [min-max] of {repeat} (ms)")
    print(f"{'count':>10s} {'GPU':>24s} {'CPU':>24s} {'CPU/GPU':>8s}")
    report.section(label)
    counts, gpu, cpu = [], [], []
    for count, scene in points:
        g, c = side_by_side(scene, ctx, repeat, clock)
        counts.append(count)
        gpu.append(g.median * 1e3)
        cpu.append(c.median * 1e3)
        print(f"{count:>10d} {g.cell(digits=2):>24s} {c.cell(digits=2):>24s} {c.median / g.median:8.2f}", flush=True)
        report.row(count=count, gpu=g, cpu=c)
    large = [k for k, n in enumerate(counts) if n >= large_from]
    for name, times in (("GPU", gpu), ("CPU", cpu)):
        every, end = exponent(counts, times), exponent([counts[k] for k in large], [times[k] for k in large])
        print(f"exponent {name}: {every:.2f} over all points, {end:.2f} from {large_from}")
        report.row(exponent=name, all_points=every, large_end=end, large_from=large_from)


def triangle_points():
    for level in LEVELS:
        yield 20 * 4 ** level, icosphere_scene(level)


def pixel_points():
    for size in SIZES:
        yield size * size, dodecahedron_scene(size)


def _resident() -> tuple[int, int]:
    """(current, peak) resident set of this process in bytes, from /proc/self/status."""
    fields = dict(line.split(":", 1) for line in open("/proc/self/status"))
    return tuple(int(fields[name].split()[0]) * 1024 for name in ("VmRSS", "VmHWM"))


def _reset_resident_peak() -> None:
    """Start the peak (VmHWM) again from the current resident set (Linux: clear_refs 5)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def peak_memory_child(size: int) -> dict:
    """Run in a child process: peak memory of one first and one warm CPU frame at size x size,
    above what the process held before each."""
    import tracemalloc

    reuse_freed_memory()
    render(prepare(dodecahedron_scene(64)), CpuOptions())  # JIT cache loaded, small buffers made
    prepared = prepare(dodecahedron_scene(size))
    target = RasterTarget()
    result = {}
    for name in ("first", "warm"):  # the first frame also makes the target's buffers
        _reset_resident_peak()
        before = _resident()[0]
        tracemalloc.start()
        frame = render(prepared, CpuOptions(), target=target)
        result[f"{name}_traced"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        result[f"{name}_resident"] = _resident()[1] - before
        del frame
    result["target"] = target.depth.nbytes + target.prim_id.nbytes + target.varyings.nbytes + sum(
        buffer.nbytes for buffer in target._fragments.values())
    return result


def memory(size: int, report: harness.Report) -> None:
    out = subprocess.run(harness.command("bench", "growth", "--memory-child", str(size)), capture_output=True,
                         text=True, check=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    image = size * size * 8  # one float64 value per pixel
    mib = 2.0 ** 20
    print(f"\nCPU reference peak memory, Phong float64 {size}x{size} (one float64 image buffer: {image / mib:.0f} MiB)")
    report.section(f"CPU reference peak memory, Phong float64 {size}x{size} (bytes)", image_buffer=image)
    report.row(**result)
    for key, what in (("first_traced", "first frame, numpy allocations (tracemalloc peak)"),
                      ("first_resident", "first frame, resident set growth (VmHWM - VmRSS before)"),
                      ("warm_traced", "warm frame, numpy allocations made in it (tracemalloc peak)"),
                      ("warm_resident", "warm frame, resident set growth"),
                      ("target", "kept between frames: raster target and fragment buffers")):
        print(f"{what:60s} {result[key] / mib:8.0f} MiB {result[key] / image:6.2f} buffers")


def profile(repeat: int, report: harness.Report) -> None:
    """Each function's own time over `repeat` warm CPU frames, as a share of the frames' total."""
    for label, scene in (("dodecahedron phong 1024x1024", dodecahedron_scene(1024)),
                         ("icosphere:8 (1.3M tris) phong 1024x1024", icosphere_scene(8))):
        _, frame = cpu_frame(scene)
        frame()
        profiler = cProfile.Profile()
        profiler.enable()
        for _ in range(repeat):
            frame()
        profiler.disable()
        stats = pstats.Stats(profiler).stats
        total = sum(entry[2] for entry in stats.values())
        print(f"\nwhere the time goes: {label}, {1e3 * total / repeat:.1f} ms a frame under the profiler")
        report.section(f"where the time goes: {label}", frame_s=total / repeat)
        rows = sorted(((entry[2], f"{func[0].rsplit('/', 1)[-1]}:{func[2]}") for func, entry in stats.items()),
                      reverse=True)
        for own, name in rows[:12]:
            print(f"  {100 * own / total:5.1f}%  {1e3 * own / repeat:7.2f} ms  {name}")
            report.row(function=name, share=own / total, own_s=own / repeat)


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--clock", default="wall", choices=tuple(harness.CLOCKS))
    parser.add_argument("--section", default="all", choices=("all", "triangles", "pixels", "memory", "profile"))
    parser.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)  # memory()'s fresh process
    args = parser.parse_args()
    if args.memory_child:
        print(json.dumps(peak_memory_child(args.memory_child)))
        return
    reuse_freed_memory()
    clock = harness.CLOCKS[args.clock]
    ctx = None
    if args.section in ("all", "triangles", "pixels"):
        from phongref.gpu import context

        ctx = context.create_context()
    report = harness.Report("growth", args, None if ctx is None else harness.gl_renderer(ctx))
    print(f"{args.clock} clock")
    if args.section in ("all", "triangles"):
        sweep("triangles (icosphere levels 1-8, phong, 1024x1024)", triangle_points(), ctx, args.repeat, clock,
              10 ** 4, report)
    if args.section in ("all", "pixels"):
        sweep("pixels (dodecahedron, phong)", pixel_points(), ctx, args.repeat, clock, 1024 ** 2, report)
    if args.section in ("all", "memory"):
        memory(MEMORY_SIZE, report)
    if args.section in ("all", "profile"):
        profile(args.repeat, report)
    report.write()


if __name__ == "__main__":
    main()
