"""Frame time against the light count, GPU and CPU reference, in one process.

    .venv/bin/python -P scripts bench lights [--size N] [--repeat N] [--gl egl|osmesa] [--json FILE]

Prints, for the dodecahedron with Phong and Gouraud shading at N x N pixels
(default 256) lit by 1, 16, 256 and the most lights the program takes on this
context (gpu.programs.max_lights): the warm GPU frame (render + float
readback) and the warm CPU reference frame, medians [min-max] of N runs
after one warm-up each, the two run in turn; then whether the two frames
agree by ``check``'s rule.
"""

from __future__ import annotations

import math

from bench import harness
from phongref.cpu_ref.pipeline import CpuOptions, RasterTarget, prepare, render, render_with_geometry
from phongref.cpu_ref.scene import Image, Lights, PointLight, Scene, Shading
from phongref.gpu import context, programs
from phongref.gpu import render as gpu_render
from phongref.validate import bounds, compare


def ring(lights: int) -> tuple[PointLight, ...]:
    """Point lights on a ring in front of the model, Ip = 1 / lights each."""
    return tuple(PointLight(position=(2 * math.cos(2 * math.pi * i / lights), 2 * math.sin(2 * math.pi * i / lights),
                                      2 + 0.3 * (i % 7)), ip=1 / lights) for i in range(lights))


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--gl", default=None)
    args = parser.parse_args()
    ctx = context.get_context(args.gl)
    report = harness.Report("lights", args, harness.gl_renderer(ctx))
    print(f"{args.size}x{args.size}, medians [min-max] of {args.repeat}")
    print(f"{'shading':8} {'lights':>6} {'gpu ms':>22} {'cpu ms':>22} {'max_abs':>9}  agree")
    report.section(f"frame time against the light count, {args.size}x{args.size}")
    for model in ("phong", "gouraud"):
        base = Scene(image=Image(args.size, args.size), shading=Shading(model=model))
        limit = programs.max_lights(ctx, base)[0]
        for lights in (1, 16, 256, limit):
            scene = Scene(image=base.image, shading=base.shading, lights=Lights(points=ring(lights)))
            prepared = prepare(scene)
            target = RasterTarget()
            gpu_t, cpu_t = harness.interleaved([lambda: gpu_render.render(prepared, ctx),
                                                lambda: render(prepared, CpuOptions(), target=target)], args.repeat)
            gpu = gpu_render.render(prepared, ctx)
            cpu, geometry = render_with_geometry(prepared, CpuOptions(), target=RasterTarget())
            b = bounds.derived(scene)
            result, _ = compare.compare(gpu, cpu, geometry.edge_pixels(args.size, args.size, compare.EDGE_MARGIN),
                                        relative=b.relative, scale=b.scale)
            print(f"{model:8} {lights:6d} {gpu_t.cell():>22} {cpu_t.cell():>22} {result.max_abs:9.2e}  {result.passed}",
                  flush=True)
            report.row(shading=model, lights=lights, gpu=gpu_t, cpu=cpu_t, max_abs=float(result.max_abs),
                       agree=bool(result.passed))
    report.write()


if __name__ == "__main__":
    main()
