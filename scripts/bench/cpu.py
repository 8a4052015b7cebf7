"""Frame time of the CPU reference: the dodecahedron at several sizes, and larger meshes.

    .venv/bin/python -P scripts bench cpu [--repeat N] [--section all|frames|switches|colour|raster|steps]
                                          [--clock wall|cpu] [--json FILE]

Warm frames: the numba kernels are compiled (and cached on disk) before
timing, the mesh is loaded once; a frame is the whole pipeline from vertex
stage to the finished image.  Prints the median of N runs and their range
(min-max).

The colour section renders a grey and a colour version of the same scene
(the same geometry, coloured material and lights) side by side, their frames
taken in turn, and prints the colour/grey ratio of the fastest and median times:
a grey scene computes one channel and replicates it, a colour scene three.

The raster section times the rasterizer inside whole frames (large meshes
at 1024x1024, Phong): the frame and its ``raster.rasterize`` call, median
and range, and the rasterizer's share.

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

from bench import harness
from phongref.cpu_ref import raster
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render
from phongref.cpu_ref.programs import program
from phongref.cpu_ref.scene import Image, Lights, Model, PointLight, Scene, Shading


def frame_times(scene: Scene, options: CpuOptions, repeat: int, clock) -> harness.Timing:
    return interleaved_frame_times([scene], options, repeat, clock)[0]


def interleaved_frame_times(scenes: list[Scene], options: CpuOptions, repeat: int, clock) -> list[harness.Timing]:
    """Warm frame times of several scenes, one frame of each in turn per repeat.

    Taking the frames in turn exposes the scenes to the same machine load, so
    their ratio means something on a shared machine.  The warm-up frame
    compiles the kernels (or loads them from the cache) and makes the
    target's buffers.
    """
    frames = []
    for scene in scenes:
        prepared = prepare(scene)
        inputs = vertex_inputs(prepared.mesh, program(scene.shading.model).attributes, options.primitive)
        target = RasterTarget()
        frames.append(lambda prepared=prepared, inputs=inputs, target=target: render(prepared, options, inputs, target))
    return harness.interleaved(frames, repeat, clock=clock)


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


def raster_times(scene: Scene, repeat: int, clock) -> tuple[harness.Timing, harness.Timing]:
    """Warm frame times and the times of the rasterizer call within them."""
    inner, rasterize = harness.Timing("rasterize"), raster.rasterize

    def timed(*args):
        start = clock()
        rasterize(*args)
        inner.add(clock() - start)

    raster.rasterize = timed
    try:
        frames = frame_times(scene, CpuOptions(), repeat, clock)
    finally:
        raster.rasterize = rasterize
    inner.seconds[:] = inner.seconds[-repeat:]  # the timed frames' calls, not the warm-up's
    return frames, inner


def step_cases(repeat: int, clock):
    """(label, Timing now, Timing before) for the steps the pipeline does in one kernel now."""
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
    yield f"lighting, {len(P)} fragments", *harness.interleaved([now, before], repeat, clock=clock)

    big = Scene(image=Image(1024, 1024), models=(Model(mesh="icosphere:8"),), shading=Shading(model="phong"))
    prepared = prepare(big)
    prog = program(big.shading.model)
    inputs = vertex_inputs(prepared.mesh, prog.attributes)
    from phongref.cpu_ref.pipeline import uniforms

    position = prog.vertex(inputs.attributes, uniforms(prepared.models[0], np.float64))[0]
    planes = clip_planes(1024, 1024, np.float64)
    now, before = (lambda: _certainly_inside(position, planes)), (lambda: not (position @ planes.T < 0).any())
    assert now() and before()
    yield f"clip test, {len(position)} corners", *harness.interleaved([now, before], repeat, clock=clock)

    def old_window():
        inv_w = 1.0 / position[:, 3]
        win = np.empty((len(position), 4))
        win[:, :3] = viewport(position[:, :3] * inv_w[:, None], 1024, 1024)
        win[:, 3] = inv_w
        return win

    now = lambda: window_coordinates(position, 1024, 1024)  # noqa: E731
    assert now().tobytes() == old_window().tobytes()
    yield f"divide + viewport, {len(position)} corners", *harness.interleaved([now, old_window], repeat, clock=clock)


SWITCHES = ({}, {"precision": "float32"}, {"evaluation": "incremental"}, {"primitive": "polygons"},
            {"primitive": "polygons", "evaluation": "incremental"})


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--precision", default="float64", choices=("float64", "float32"))
    parser.add_argument("--section", default="all", choices=("all", "frames", "switches", "colour", "raster", "steps"))
    parser.add_argument("--clock", default="wall", choices=tuple(harness.CLOCKS))
    args = parser.parse_args()
    clock = harness.CLOCKS[args.clock]
    reuse_freed_memory()
    report = harness.Report("cpu", args, None)
    options = CpuOptions(precision=args.precision)
    print(f"CPU reference, {args.precision}, warm frames, median [min-max] of {args.repeat}, {args.clock} clock")
    if args.section in ("all", "frames"):
        print(f"{'scene':40s} {'size':>9s} {'ms':>24s}")
        report.section("frames", precision=args.precision, clock=args.clock)
        for label, size, scene in cases():
            times = frame_times(scene, options, args.repeat, clock)
            print(f"{label:40s} {size:>4d}x{size:<4d} {times.cell():>24s}", flush=True)
            report.row(scene=label, size=size, frame=times)
    if args.section in ("all", "switches"):
        print("\nthe accuracy switches, dodecahedron phong 1024x1024")
        report.section("the accuracy switches, dodecahedron phong 1024x1024", clock=args.clock)
        scene = Scene(image=Image(1024, 1024), shading=Shading(model="phong"))
        for switches in SWITCHES:
            times = frame_times(scene, CpuOptions(**switches), args.repeat, clock)
            label = ", ".join(f"{k}={v}" for k, v in switches.items()) or "defaults (triangles, float64, direct)"
            print(f"{label:50s} {times.cell():>24s}", flush=True)
            report.row(switches=switches, frame=times)
    if args.section in ("all", "colour"):
        print("\ngrey and colour versions of the same scene at 1024x1024, frames in turn; ms median [min-max]")
        print(f"{'scene':36s} {'grey':>24s} {'colour':>24s} {'colour/grey fastest, median':>28s}")
        report.section("grey and colour versions of the same scene at 1024x1024", precision=args.precision,
                       clock=args.clock)
        for label, scene in colour_cases():
            grey, colour = interleaved_frame_times([scene, coloured(scene)], options, args.repeat, clock)
            print(f"{label:36s} {grey.cell():>24s} {colour.cell():>24s}"
                  f" {colour.min / grey.min:13.2f}x {colour.median / grey.median:13.2f}x", flush=True)
            report.row(scene=label, grey=grey, colour=colour)

    if args.section in ("all", "raster"):
        print("\nthe rasterizer within the frame, phong 1024x1024; ms median [min-max]")
        print(f"{'scene':36s} {'frame':>24s} {'rasterize':>24s} {'share':>6s}")
        report.section("the rasterizer within the frame, phong 1024x1024", clock=args.clock)
        for mesh, label in (("icosphere:6", "82k"), ("icosphere:7", "328k"), ("icosphere:8", "1.3M")):
            scene = Scene(image=Image(1024, 1024), models=(Model(mesh=mesh),), shading=Shading(model="phong"))
            frames, inner = raster_times(scene, args.repeat, clock)
            print(f"{mesh + ' (' + label + ' tris)':36s} {frames.cell():>24s} {inner.cell():>24s} "
                  f"{inner.median / frames.median:6.0%}", flush=True)
            report.row(scene=f"{mesh} ({label} tris)", frame=frames, rasterize=inner)

    if args.section in ("all", "steps"):
        print("\nsteps of a warm frame, one thread, now and before, in turn; ms median [min-max]")
        print(f"{'step':36s} {'now':>24s} {'before':>24s} {'now/before':>11s}")
        report.section("steps of a warm frame, one thread, now and before", clock=args.clock)
        from phongref.runtime.threads import render_threads

        # As in a frame, BLAS on one thread; numba on one too: the kernels alone, not a second thread's luck.
        with render_threads(threads=1):
            for label, n, b in step_cases(args.repeat, clock):
                print(f"{label:36s} {n.cell(digits=2):>24s} {b.cell(digits=2):>24s} {n.median / b.median:10.2f}x",
                      flush=True)
                report.row(step=label, now=n, before=b)
    report.write()


if __name__ == "__main__":
    main()
