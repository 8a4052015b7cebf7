"""What skipping unused terms saves: warm frames with and without the specular term.

    .venv/bin/python -P scripts/bench_terms.py [--size 1024] [--repeat 9]

The seed's dodecahedron, Phong and Gouraud, at SIZE x SIZE: the seed's
material, Ks = 0 (the specular term not evaluated: NO_SPECULAR in GLSL, no R
and no power on the CPU), and no lights (ambient only), on the GPU and the CPU
reference (float64), each case's frames run in turn (medians, see bench_gpu).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # python -P leaves the script's folder out

from phongref.cpu_ref.allocator import reuse_freed_memory  # noqa: E402
from phongref.cpu_ref.pipeline import prepare, render  # noqa: E402
from phongref.cpu_ref.scene import Image, Lights, Scene, Shading  # noqa: E402
from phongref.gpu import context  # noqa: E402
from phongref.gpu import render as gpu_render  # noqa: E402
from bench_gpu import interleaved_medians_ms  # noqa: E402

CASES = (("the seed's material", {}), ("Ks = 0", {"ks": 0.0}), ("no lights", None))


def _scene(size: int, shading: str, material: dict | None) -> Scene:
    scene = Scene(image=Image(size, size), shading=Shading(model=shading))
    if material is None:
        return scene.with_overrides(lights={"points": ()})
    return scene.with_overrides(material=material) if material else scene


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    reuse_freed_memory()
    ctx = context.get_context()
    print(f"{args.size}x{args.size}, {ctx.info['GL_RENDERER']}; warm frame medians of {args.repeat}, ms")
    print("| shading | case | GPU | CPU |")
    print("|---|---|---|---|")
    for shading in ("phong", "gouraud"):
        prepared = [prepare(_scene(args.size, shading, m)) for _, m in CASES]
        gpu = interleaved_medians_ms([lambda p=p: gpu_render.render(p, ctx) for p in prepared], args.repeat)
        cpu = interleaved_medians_ms([lambda p=p: render(p) for p in prepared], args.repeat)
        for (name, _), g, c in zip(CASES, gpu, cpu):
            print(f"| {shading} | {name} | {g:.1f} | {c:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
