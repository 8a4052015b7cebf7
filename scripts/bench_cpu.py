"""Frame time of the CPU reference: the dodecahedron at several sizes, and larger meshes.

    .venv/bin/python scripts/bench_cpu.py [--repeat N] [--section all|frames|switches|colour|raster|steps]
                                          [--clock wall|cpu]

Warm frames: the numba kernels are compiled (and cached on disk) before
timing, the mesh is loaded once; a frame is the whole pipeline from vertex
stage to the finished image.  Prints the best of N runs and the median.

The colour section renders a grey and a colour version of the same scene
(the same geometry, coloured material and lights) side by side, their frames
taken in turn, and prints the colour/grey ratio of the best and median times:
a grey scene computes one channel and replicates it, a colour scene three.

The raster section times the rasterizer inside whole frames (large meshes
at 1024x1024, Phong): the frame and its ``raster.rasterize`` call, best and
median, and the rasterizer's share.

The steps section times single steps of a warm frame's work on that frame's
own data (Phong, 1024x1024: the dodecahedron's visible fragments, the
icosphere:8's clip positions), each the way the pipeline does it now and
the way it did before, in turn: lighting with the normal renormalized
inside the kernel against a renormalizing pass and then the kernel;
clipping's all-inside test against the plane distances' matrix product;
the divide and viewport in one kernel against numpy.  Both ways give the
same bits (the tests check it); the script checks it again.

``--clock cpu`` times frames by the process's CPU time (every thread's)
instead of the wall clock: the work a frame takes, which other processes on a
shared machine disturb far less than its wall time.  With
``NUMBA_NUM_THREADS=1`` as well, no frame waits for a thread another process
has delayed, and the colour/grey ratios repeat best.
"""

from __future__ import annotations

import argparse
import statistics
import time

CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
clock = time.perf_counter

from phongref.cpu_ref import raster
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render
from phongref.cpu_ref.programs import program
from phongref.cpu_ref.scene import Image, Lights, Model, PointLight, Scene, Shading


def frame_times(scene: Scene, options: CpuOptions, repeat: int) -> list[float]:
    return interleaved_frame_times([scene], options, repeat)[0]


def interleaved_frame_times(scenes: list[Scene], options: CpuOptions, repeat: int) -> list[list[float]]:
    """Warm frame times of several scenes, one frame of each in turn per repeat.

    Taking the frames in turn exposes the scenes to the same machine load, so
    their ratio means something on a shared machine.
    """
    runs = []
    for scene in scenes:
        prepared = prepare(scene)
        inputs = vertex_inputs(prepared.mesh, program(scene.shading.model).attributes, options.primitive)
        target = RasterTarget()
        render(prepared, options, inputs, target)  # warm-up: JIT (or cache load) and first-touch allocations
        runs.append((prepared, inputs, target))
    times: list[list[float]] = [[] for _ in scenes]
    for _ in range(repeat):
        for (prepared, inputs, target), t in zip(runs, times):
            start = clock()
            render(prepared, options, inputs, target)
            t.append(clock() - start)
    return times


def cases():
    for model in ("phong", "gouraud"):
        for size in (256, 1024, 2048):
            yield f"dodecahedron {model}", size, Scene(image=Image(size, size), shading=Shading(model=model))
    for mesh, label in (("icosphere:3", "1.3k"), ("icosphere:6", "82k"), ("icosphere:8", "1.3M")):
        for model in ("phong", "gouraud"):
            scene = Scene(image=Image(1024, 1024), models=(Model(mesh=mesh),), shading=Shading(model=model))
            yield f"{mesh} ({label} tris) {model}", 1024, scene


# The colour version of a grey scene: every coefficient and intensity an RGB
# triple with distinct channels, the geometry and the light positions unchanged.
COLOUR_MATERIAL = {"ka": (0.2, 0.1, 0.05), "kd": (0.5, 0.3, 0.1), "ks": (0.5, 0.45, 0.4)}


def coloured(scene: Scene) -> Scene:
    lights = Lights(ia=(1.0, 0.9, 0.8), points=tuple(PointLight(p.position, (1.0, 0.7, 0.4)) for p in scene.lights.points))
    return scene.with_overrides(material=COLOUR_MATERIAL, lights={"ia": lights.ia, "points": lights.points})


def colour_cases():
    for model in ("phong", "gouraud"):
        yield f"dodecahedron {model}", Scene(image=Image(1024, 1024), shading=Shading(model=model))
    for mesh, label in (("icosphere:6", "82k"), ("icosphere:8", "1.3M")):
        for model in ("phong", "gouraud"):
            yield f"{mesh} ({label} tris) {model}", Scene(image=Image(1024, 1024), models=(Model(mesh=mesh),),
                                                          shading=Shading(model=model))


def raster_times(scene: Scene, repeat: int) -> tuple[list[float], list[float]]:
    """Warm frame times and the times of the rasterizer call within them."""
    inner, rasterize = [], raster.rasterize

    def timed(*args):
        start = clock()
        rasterize(*args)
        inner.append(clock() - start)

    raster.rasterize = timed
    try:
        frames = frame_times(scene, CpuOptions(), repeat)
    finally:
        raster.rasterize = rasterize
    return frames, inner[-repeat:]


def _in_turn(now, before, repeat: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """Best and median times of two ways of doing a step, one run of each in turn."""
    now(), before()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeat):
        for fn, t in zip((now, before), times):
            start = clock()
            fn()
            t.append(clock() - start)
    return tuple((min(t), statistics.median(t)) for t in times)


def step_cases(repeat: int):
    """(label, best/median now, best/median before) for the steps the pipeline does in one kernel now."""
    import numpy as np

    from phongref.cpu_ref.clip import _certainly_inside, clip_planes
    from phongref.cpu_ref.lighting import intensity, interpolated_normal
    from phongref.cpu_ref.transforms import viewport, window_coordinates

    scene = Scene(image=Image(1024, 1024), shading=Shading(model="phong"))
    prepared, target = prepare(scene), RasterTarget()
    render(prepared, target=target)
    P, N = (np.ascontiguousarray(target._fragments[name]) for name in ("v_position", "v_normal"))  # the frame's
    u = prepared.lighting
    now, before = (lambda: intensity(P, N, u, renormalize=True)), (lambda: intensity(P, interpolated_normal(N), u))
    assert now().tobytes() == before().tobytes()
    yield f"lighting, {len(P)} fragments", *_in_turn(now, before, repeat)

    big = Scene(image=Image(1024, 1024), models=(Model(mesh="icosphere:8"),), shading=Shading(model="phong"))
    prepared = prepare(big)
    prog = program(big.shading.model)
    inputs = vertex_inputs(prepared.mesh, prog.attributes)
    from phongref.cpu_ref.pipeline import uniforms

    position = prog.vertex(inputs.attributes, uniforms(prepared.models[0], np.float64))[0]
    planes = clip_planes(1024, 1024, np.float64)
    now, before = (lambda: _certainly_inside(position, planes)), (lambda: not (position @ planes.T < 0).any())
    assert now() and before()
    yield f"clip test, {len(position)} corners", *_in_turn(now, before, repeat)

    def old_window():
        inv_w = 1.0 / position[:, 3]
        win = np.empty((len(position), 4))
        win[:, :3] = viewport(position[:, :3] * inv_w[:, None], 1024, 1024)
        win[:, 3] = inv_w
        return win

    now = lambda: window_coordinates(position, 1024, 1024)  # noqa: E731
    assert now().tobytes() == old_window().tobytes()
    yield f"divide + viewport, {len(position)} corners", *_in_turn(now, old_window, repeat)


SWITCHES = ({}, {"precision": "float32"}, {"evaluation": "incremental"}, {"primitive": "polygons"},
            {"primitive": "polygons", "evaluation": "incremental"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--precision", default="float64", choices=("float64", "float32"))
    parser.add_argument("--section", default="all", choices=("all", "frames", "switches", "colour", "raster", "steps"))
    parser.add_argument("--clock", default="wall", choices=tuple(CLOCKS))
    args = parser.parse_args()
    global clock
    clock = CLOCKS[args.clock]
    reuse_freed_memory()
    options = CpuOptions(precision=args.precision)
    print(f"CPU reference, {args.precision}, warm frames, best and median of {args.repeat}, {args.clock} clock")
    if args.section in ("all", "frames"):
        print(f"{'scene':40s} {'size':>9s} {'best ms':>9s} {'median ms':>10s}")
        for label, size, scene in cases():
            times = frame_times(scene, options, args.repeat)
            print(f"{label:40s} {size:>4d}x{size:<4d} {min(times) * 1e3:9.1f} {statistics.median(times) * 1e3:10.1f}",
                  flush=True)
    if args.section in ("all", "switches"):
        print("\nthe accuracy switches, dodecahedron phong 1024x1024")
        scene = Scene(image=Image(1024, 1024), shading=Shading(model="phong"))
        for switches in SWITCHES:
            times = frame_times(scene, CpuOptions(**switches), args.repeat)
            label = ", ".join(f"{k}={v}" for k, v in switches.items()) or "defaults (triangles, float64, direct)"
            print(f"{label:50s} {min(times) * 1e3:9.1f} {statistics.median(times) * 1e3:10.1f}", flush=True)
    if args.section in ("all", "colour"):
        print("\ngrey and colour versions of the same scene at 1024x1024, frames in turn; ms best / median")
        print(f"{'scene':36s} {'grey':>15s} {'colour':>15s} {'colour/grey':>16s}")
        for label, scene in colour_cases():
            grey, colour = interleaved_frame_times([scene, coloured(scene)], options, args.repeat)
            g, c = (min(grey), statistics.median(grey)), (min(colour), statistics.median(colour))
            print(f"{label:36s} {g[0] * 1e3:7.1f} {g[1] * 1e3:7.1f} {c[0] * 1e3:7.1f} {c[1] * 1e3:7.1f}"
                  f" {c[0] / g[0]:7.2f}x {c[1] / g[1]:7.2f}x", flush=True)

    if args.section in ("all", "raster"):
        print("\nthe rasterizer within the frame, phong 1024x1024; ms best / median")
        print(f"{'scene':36s} {'frame':>15s} {'rasterize':>15s} {'share':>6s}")
        for mesh, label in (("icosphere:6", "82k"), ("icosphere:7", "328k"), ("icosphere:8", "1.3M")):
            scene = Scene(image=Image(1024, 1024), models=(Model(mesh=mesh),), shading=Shading(model="phong"))
            frames, inner = raster_times(scene, args.repeat)
            f, r = (min(frames), statistics.median(frames)), (min(inner), statistics.median(inner))
            print(f"{mesh + ' (' + label + ' tris)':36s} {f[0] * 1e3:7.1f} {f[1] * 1e3:7.1f} {r[0] * 1e3:7.1f} "
                  f"{r[1] * 1e3:7.1f} {r[1] / f[1]:6.0%}", flush=True)

    if args.section in ("all", "steps"):
        print("\nsteps of a warm frame, one thread, now and before, in turn; ms best / median")
        print(f"{'step':36s} {'now':>15s} {'before':>15s} {'now/before':>11s}")
        from phongref.runtime.threads import render_threads

        # As in a frame, BLAS on one thread; numba on one too: the kernels alone, not a second thread's luck.
        with render_threads(threads=1):
            for label, n, b in step_cases(args.repeat):
                print(f"{label:36s} {n[0] * 1e3:7.2f} {n[1] * 1e3:7.2f} {b[0] * 1e3:7.2f} {b[1] * 1e3:7.2f}"
                      f" {n[1] / b[1]:10.2f}x", flush=True)


if __name__ == "__main__":
    main()
