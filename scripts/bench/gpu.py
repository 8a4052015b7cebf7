"""GPU frame against CPU reference frame, side by side in one process.

    .venv/bin/python -P scripts bench gpu [--repeat N] [--gl egl|osmesa] [--section all|frames|targets]
                                          [--clock wall|cpu] [--json FILE]

Prints, for the dodecahedron with Phong and Gouraud shading at 256, 1024 and
2048 pixels square: the warm GPU frame (render + float readback of colour and
depth) and the warm CPU reference frame, and their ratio; then context
creation and shader compile times; then the project's GPU path against a bare
moderngl render of the same frame (same shaders, buffers and framebuffer
format: R32F for these grey scenes).
Medians [min-max] of N runs after one warm-up each, the three frames of a case
run in turn so that the machine's load falls on them alike.  The targets
section measures, for grey Phong frames, the RGBA32F colour target against an
R32F one with coverage taken from the depth: whole frame, clear and readback.

``--clock cpu`` times by the process's CPU time, every thread's (llvmpipe's
threads are the process's too): the work a frame takes, which other jobs on
a shared machine disturb far less than its wall time.
"""

from __future__ import annotations

import time

import moderngl
import numpy as np

from bench import harness
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render
from phongref.cpu_ref.programs import program as cpu_program
from phongref.cpu_ref.scene import Image, Scene, Shading
from phongref.gpu import context, programs
from phongref.gpu import render as gpu_render


def bare_moderngl_frame(ctx: moderngl.Context, prepared, components: int = 4, parts: str = "frame"):
    """The same frame with nothing but moderngl calls: returns a function that draws and reads it.

    components : 4, an RGBA32F colour target as the project's; 1, an R32F target
        (enough for a grey scene), coverage then read from the depth (a covered
        pixel passed LESS against the clear value 1, so its depth is below 1)
    parts : "frame" (clear, draw, read back) | "empty" (clear and read back, no draw:
        llvmpipe defers a clear to the next draw or read) | "read" (the readback alone)
    """
    scene = prepared.scene
    vert_name, frag_name = programs.PROGRAM_FILES[scene.shading.model]
    defines = programs.scene_defines(scene)
    vs = programs.expand(programs.package_file(vert_name), defines).text
    fs = programs.expand(programs.package_file(frag_name), defines).text
    prog = ctx.program(vertex_shader=vs, fragment_shader=fs)
    attributes = [name for name in programs.ATTRIBUTES if name in prog]
    inputs = vertex_inputs(prepared.mesh, tuple(attributes), "triangles")
    content = [(ctx.buffer(inputs.attributes[n].astype("f4").tobytes()), "3f", n) for n in attributes]
    vao = ctx.vertex_array(prog, content, index_buffer=ctx.buffer(inputs.primitives.indices.astype("u4").tobytes()),
                           index_element_size=4)
    t, light = prepared.transforms, prepared.lighting
    prog["u_model"].write(t.model.T.astype("f4").tobytes())
    prog["u_normal_matrix"].write(t.normal.T.astype("f4").tobytes())
    prog["u_view_projection"].write(t.view_projection.T.astype("f4").tobytes())
    prog["u_eye"].write(light.u_eye.astype("f4").tobytes())
    prog["u_light_position"].write(light.u_light_position.astype("f4").tobytes())
    prog["u_light_ip"].write(light.u_light_ip.astype("f4").tobytes())  # vec3 per light
    for name in ("u_Ia", "u_Ka", "u_Kd", "u_Ks"):  # vec3, R, G, B
        if name in prog:
            prog[name].write(np.asarray(getattr(light, name), "f4").tobytes())
    if "u_n" in prog:
        prog["u_n"].value = light.u_n
    width, height = scene.image.width, scene.image.height
    fbo = ctx.framebuffer([ctx.texture((width, height), components, dtype="f4")],
                          gpu_render._float_depth_texture(ctx, width, height))
    ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    colour = np.empty((height, width, components), np.float32)
    depth = np.empty((height, width), np.float32)

    def clear():
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)

    def read():
        fbo.read_into(colour, components=components, dtype="f4")
        fbo.read_into(depth, components=1, attachment=-1, dtype="f4")
        if components == 1:  # what a Frame needs: alpha from the depth, the grey channel as R, G, B
            return np.broadcast_to(colour, (height, width, 3)), (depth < 1).astype(np.float32), depth
        return colour[..., :3], colour[..., 3], depth

    def frame():
        clear()
        vao.render(moderngl.TRIANGLES)
        return read()

    def empty():
        clear()
        return read()

    return {"frame": frame, "empty": empty, "read": read}[parts]


def target_formats(ctx: moderngl.Context, repeat: int, clock_name: str, report: harness.Report) -> None:
    """RGBA32F against R32F (coverage from depth) for grey Phong frames, bare moderngl, in turn:
    the whole frame, an empty one (clear and readback) and the readback alone."""
    print(f"\ncolour target for a grey scene, bare moderngl, phong, median [min-max] of {repeat} (ms)")
    print(f"{'size':>9s} {'part':>6s} {'RGBA32F':>22s} {'R32F':>22s} {'R32F/RGBA':>10s}")
    report.section("colour target for a grey scene, bare moderngl, phong", clock=clock_name)
    for size in (1024, 2048):
        prepared = prepare(Scene(image=Image(size, size), shading=Shading(model="phong")))
        for part in ("frame", "empty", "read"):
            with ctx:
                rgba, r = (bare_moderngl_frame(ctx, prepared, components, part) for components in (4, 1))
            fns = [lambda fn=fn: _in_context(ctx, fn) for fn in (rgba, r)]
            rgba_t, r_t = harness.interleaved(fns, repeat, clock=harness.CLOCKS[clock_name])
            print(f"{size:>4d}x{size:<4d} {part:>6s} {rgba_t.cell(digits=2):>22s} {r_t.cell(digits=2):>22s} "
                  f"{r_t.median / rgba_t.median:10.2f}", flush=True)
            report.row(size=size, part=part, rgba32f=rgba_t, r32f=r_t)


def _in_context(ctx: moderngl.Context, fn):
    with ctx:
        fn()


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--gl", default="egl", choices=("egl", "osmesa"))
    parser.add_argument("--section", default="all", choices=("all", "frames", "targets"))
    parser.add_argument("--clock", default="wall", choices=tuple(harness.CLOCKS))
    args = parser.parse_args()
    reuse_freed_memory()

    start = time.perf_counter()
    ctx = context.create_context(args.gl)
    create_ms = (time.perf_counter() - start) * 1e3
    report = harness.Report("gpu", args, harness.gl_renderer(ctx))
    print(f"GL version: {ctx.info['GL_VERSION']} via {args.gl}")
    print(f"context creation: {create_ms:.1f} ms")
    report.section("start-up (ms, one each)")
    report.row(what="context creation", ms=create_ms, gl=args.gl, version=ctx.info["GL_VERSION"])
    for model in ("phong", "gouraud", "flat"):
        scene = Scene(image=Image(64, 64), shading=Shading(model=model))
        start = time.perf_counter()
        with ctx:
            programs.program_for(ctx, scene)
        compile_ms = (time.perf_counter() - start) * 1e3
        print(f"shader compile + link ({model}): {compile_ms:.1f} ms")
        report.row(what=f"shader compile + link ({model})", ms=compile_ms)

    if args.section in ("all", "frames"):
        frames(ctx, args.repeat, args.clock, report)
    if args.section in ("all", "targets"):
        target_formats(ctx, args.repeat, args.clock, report)
    report.write()


def frames(ctx: moderngl.Context, repeat: int, clock_name: str, report: harness.Report) -> None:
    """GPU, CPU and bare moderngl frames of the dodecahedron, side by side."""
    print(f"\nwarm frames, median [min-max] of {repeat} (ms, {'wall' if clock_name == 'wall' else 'CPU'} clock)")
    print(f"{'scene':24s} {'size':>9s} {'GPU':>22s} {'CPU':>22s} {'CPU/GPU':>8s} {'bare GL':>22s} {'overhead':>9s}")
    report.section("warm frames, dodecahedron", clock=clock_name)
    for model in ("phong", "gouraud"):
        for size in (256, 1024, 2048):
            prepared = prepare(Scene(image=Image(size, size), shading=Shading(model=model)))
            inputs = vertex_inputs(prepared.mesh, cpu_program(model).attributes, "triangles")
            target = RasterTarget()
            with ctx:
                bare = bare_moderngl_frame(ctx, prepared, 1 if prepared.channels == 1 else 4)  # the project's target

            def bare_frame():
                with ctx:
                    bare()

            gpu, cpu, bare_t = harness.interleaved(
                [lambda: gpu_render.render(prepared, ctx), lambda: render(prepared, CpuOptions(), inputs, target),
                 bare_frame], repeat, clock=harness.CLOCKS[clock_name])
            print(f"dodecahedron {model:11s} {size:>4d}x{size:<4d} {gpu.cell(digits=2):>22s} {cpu.cell(digits=2):>22s} "
                  f"{cpu.median / gpu.median:8.2f} {bare_t.cell(digits=2):>22s} "
                  f"{100 * (gpu.median / bare_t.median - 1):8.1f}%", flush=True)
            report.row(scene=f"dodecahedron {model}", size=size, gpu=gpu, cpu=cpu, bare_gl=bare_t)


if __name__ == "__main__":
    main()
