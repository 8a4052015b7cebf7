"""What computing only what the scene uses saves, on both backends side by side.

    .venv/bin/python -P scripts bench terms [--size 1024] [--mesh-size 512] [--repeat 9] [--json FILE]

Three Markdown tables of warm frame medians (ms; ``--json`` has their ranges
too), the GPU (llvmpipe) and the CPU reference (float64) measured in one
process, each case's frames run in turn (bench.harness):

1. Terms, the seed's dodecahedron at SIZE x SIZE, Phong and Gouraud: the seed's
   material, Ks = 0, Kd = 0, both, and no lights; each with the skips (the
   GLSL's NO_SPECULAR, NO_DIFFUSE, AMBIENT_ONLY; the CPU kernel's switches)
   and with every term evaluated (the defines left out, the switches on).
2. Shared vertices, Gouraud on icosphere:6 and :7 at MESH_SIZE: the vertex
   stage once per vertex (the mesh as it is) against once per polygon corner
   (the same mesh with every corner a vertex of its own).
3. Channels, the dodecahedron at SIZE: a grey scene as drawn (the CPU carries
   one channel) against the same scene carried in three; the GPU's programs are
   vec3 either way, so its two columns time the same frame.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from bench import harness
from phongref.cpu_ref import programs as cpu_programs
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.mesh_type import Mesh
from phongref.cpu_ref.pipeline import prepare, render
from phongref.cpu_ref.scene import Image, Model, Scene, Shading
from phongref.gpu import context
from phongref.gpu import programs as gpu_programs
from phongref.gpu import render as gpu_render

TERMS = (("the seed's material", {}), ("Ks = 0", {"ks": 0.0}), ("Kd = 0", {"kd": 0.0}),
         ("Kd = Ks = 0", {"kd": 0.0, "ks": 0.0}), ("no lights", None))
SKIPS = ("NO_DIFFUSE", "NO_SPECULAR", "AMBIENT_ONLY")


def _scene(size: int, shading: str, material: dict | None, mesh: str = "dodecahedron") -> Scene:
    scene = Scene(image=Image(size, size), shading=Shading(model=shading), models=(Model(mesh=mesh),))
    if material is None:
        return scene.with_overrides(lights={"points": ()})
    return scene.with_overrides(material=material) if material else scene


@contextlib.contextmanager
def every_term():
    """Both backends' programs built without the skip defines (the CPU twin reads them too)."""
    full = cpu_programs.scene_defines
    without = lambda scene: tuple(d for d in full(scene) if d[0] not in SKIPS)  # noqa: E731
    gpu_programs.scene_defines = cpu_programs.scene_defines = without
    try:
        yield
    finally:
        gpu_programs.scene_defines = cpu_programs.scene_defines = full


def _lighting(prepared, **changes):
    """The prepared scene with its models' lighting uniforms changed (skip_zero_terms, channels)."""
    models = tuple(dataclasses.replace(m, lighting=dataclasses.replace(m.lighting, **changes))
                   for m in prepared.models)
    return dataclasses.replace(prepared, models=models)


def _per_corner(prepared):
    """The same scene with every polygon corner a vertex of its own: nothing shared."""
    def unshared(mesh: Mesh) -> Mesh:
        return Mesh(mesh.name, mesh.positions[mesh.indices], np.arange(len(mesh.indices)), mesh.offsets,
                    mesh.corner_normals)
    models = tuple(dataclasses.replace(m, mesh=unshared(m.mesh)) for m in prepared.models)
    return dataclasses.replace(prepared, models=models)


def _gpu(ctx, prepared, full: bool = False):
    def frame():
        with every_term() if full else contextlib.nullcontext():
            gpu_render.render(prepared, ctx)
    return frame


def _cpu(prepared, full: bool = False):
    if full:
        prepared = _lighting(prepared, skip_zero_terms=False)

    def frame():
        with every_term() if full else contextlib.nullcontext():
            render(prepared)
    return frame


def _table(report: harness.Report, title: str, columns: tuple[str, ...]) -> None:
    print(f"\n{title}\n")
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    report.section(title, columns=columns)


def _cells(times: list[harness.Timing]) -> str:
    return " | ".join(f"{t.median * 1e3:.1f}" for t in times)


def terms(ctx, size: int, repeat: int, report: harness.Report) -> None:
    columns = ("GPU", "GPU, every term", "CPU", "CPU, every term")
    _table(report, f"Terms: dodecahedron, {size}x{size}", ("shading", "case", *columns))
    for shading in ("phong", "gouraud"):
        prepared = [prepare(_scene(size, shading, m)) for _, m in TERMS]
        fns = [f for p in prepared for f in (_gpu(ctx, p), _gpu(ctx, p, True), _cpu(p), _cpu(p, True))]
        times = harness.interleaved(fns, repeat)
        for k, (name, _) in enumerate(TERMS):
            print(f"| {shading} | {name} | " + _cells(times[4 * k:4 * k + 4]) + " |")
            report.row(shading=shading, case=name, **dict(zip(columns, times[4 * k:4 * k + 4])))


def shared_vertices(ctx, size: int, repeat: int, report: harness.Report) -> None:
    columns = ("GPU shared", "GPU per corner", "CPU shared", "CPU per corner")
    _table(report, f"Shared vertices: Gouraud, {size}x{size}", ("mesh", "vertices", "corners", *columns))
    for level in (6, 7):
        shared = prepare(_scene(size, "gouraud", {}, f"icosphere:{level}"))
        corners = _per_corner(shared)
        times = harness.interleaved([_gpu(ctx, shared), _gpu(ctx, corners), _cpu(shared), _cpu(corners)], repeat)
        mesh = shared.mesh
        print(f"| icosphere:{level} | {mesh.n_vertices} | {len(mesh.indices)} | " + _cells(times) + " |")
        report.row(mesh=f"icosphere:{level}", vertices=int(mesh.n_vertices), corners=len(mesh.indices),
                   **dict(zip(columns, times)))


def channels(ctx, size: int, repeat: int, report: harness.Report) -> None:
    columns = ("GPU", "GPU (same frame)", "CPU 1 channel", "CPU 3 channels")
    _table(report, f"Channels: dodecahedron, {size}x{size}, a grey scene", ("shading", *columns))
    for shading in ("phong", "gouraud"):
        grey = prepare(_scene(size, shading, {}))
        rgb = _lighting(grey, channels=3)
        times = harness.interleaved([_gpu(ctx, grey), _gpu(ctx, rgb), _cpu(grey), _cpu(rgb)], repeat)
        print(f"| {shading} | " + _cells(times) + " |")
        report.row(shading=shading, **dict(zip(columns, times)))


def main() -> int:
    parser = harness.parser(__doc__)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--mesh-size", type=int, default=512)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    reuse_freed_memory()
    ctx = context.get_context()
    report = harness.Report("terms", args, harness.gl_renderer(ctx))
    print(f"warm frame medians of {args.repeat}, ms")
    terms(ctx, args.size, args.repeat, report)
    shared_vertices(ctx, args.mesh_size, args.repeat, report)
    channels(ctx, args.size, args.repeat, report)
    report.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
