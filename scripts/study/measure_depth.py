"""Depth and distance at the extremes: z-fighting with standard and reversed depth,
and the error far from the origin with and without camera-relative coordinates.

    .venv/bin/python -P scripts study measure_depth [--size N]

Prints the tables of the README's "Depth and distance" (Mesa llvmpipe as the
GPU; the CPU reference in float64 and in float32).  A cell marked * is a scene
the float32 renderers refuse (``phongref.cpu_ref.representable``), rendered
with the refusal off to show what it prevents.
"""

from __future__ import annotations

import argparse

import numpy as np

import phongref
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.scene import Camera, Image, Lights, Model, PointLight, Scene, Shading
from study.unchecked import render

RENDERERS = (("GPU", "gpu", {}), ("CPU f64", "cpu", {"precision": "float64"}),
             ("CPU f32", "cpu", {"precision": "float32"}))
RATIOS = (1e-1, 1e-3, 1e-5, 1e-6, 1e-7)
# Models far from the origin are moved by d * DIRECTION: components that float64 rounds.
DIRECTION = (1.0, 0.6180339887498949, -0.41421356237309503)
FAR = 10.0  # the eye is 6 from the origin: near = ratio * FAR


def two_quads(gap: float):
    """A green square at z = -gap drawn first, a red one at z = 0 drawn over it."""
    quad = phongref.mesh_from_arrays([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2, 3]])
    flat_colour = lambda c: {"ka": c, "kd": 0.0, "ks": 0.0}  # noqa: E731
    return (Model(mesh=quad, translate=(0.0, 0.0, -gap), material=flat_colour((0.0, 1.0, 0.0))),
            Model(mesh=quad, material=flat_colour((1.0, 0.0, 0.0))))


def order_errors(image, truth) -> int:
    """Pixels the truth gives the red (near) square that show anything else."""
    red = truth.coverage & (truth.rgba[..., 0] > 0.5)
    return int(np.sum(red & ~(image.coverage & (image.rgba[..., 0] > 0.5))))


def z_fighting(size: int) -> None:
    print(f"two squares 6 from the eye, the farther drawn first, far = {FAR:g}: pixels (of the near "
          f"square's) where the farther wins; {size}x{size}")
    gaps = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
    truth = {}
    for gap in gaps:
        base = Scene(image=Image(size, size), models=two_quads(gap))
        truth[gap] = phongref.render(base, "cpu")
    print(f"{'gap':>8} {'near/far':>9} " + " ".join(f"{n + ' ' + d:>16}" for n, _, _ in RENDERERS
                                                      for d in ("standard", "reversed")))
    for gap in gaps:
        for ratio in RATIOS:
            cells = []
            for _, backend, options in RENDERERS:
                for depth in ("standard", "reversed"):
                    scene = Scene(image=Image(size, size), models=two_quads(gap),
                                  camera=Camera(near=ratio * FAR, far=FAR, depth=depth))
                    image, refused = render(scene, backend, **options)
                    cells.append(f"{order_errors(image, truth[gap])}{'*' if refused else ''}")
            print(f"{gap:8.0e} {ratio:9.0e} " + " ".join(f"{c:>16}" for c in cells))
    print(f"(the near square covers {int(truth[gaps[0]].coverage.sum())} pixels)")


def back_faces(size: int) -> None:
    print(f"\nthe seed's dodecahedron, far = {FAR:g}, against the float64 reference with back faces culled "
          f"(near/far fitted): pixels failing check's rules (coverage mismatches in brackets); {size}x{size}")
    for cull in (True, False):
        truth = phongref.render(Scene(image=Image(size, size)), "cpu")
        print(f"cull = {str(cull).lower()}")
        print(f"{'near/far':>9} " + " ".join(f"{n + ' ' + d:>18}" for n, _, _ in RENDERERS
                                            for d in ("standard", "reversed")))
        for ratio in RATIOS:
            cells = []
            for _, backend, options in RENDERERS:
                for depth in ("standard", "reversed"):
                    scene = Scene(image=Image(size, size), camera=Camera(near=ratio * FAR, far=FAR, depth=depth),
                                  shading=Shading(cull=cull))
                    image, refused = render(scene, backend, **options)
                    r = phongref.compare(image, truth)
                    cells.append(f"{r.nfail} [{r.coverage_mismatch}] {r.max_abs:.2g}{'*' if refused else ''}")
            print(f"{ratio:9.0e} " + " ".join(f"{c:>18}" for c in cells))


def report_case(size: int) -> None:
    print(f"\nthe seed's scene with near = 1e-6 (far fitted, near/far = 1.4e-7): GPU against the CPU "
          f"reference of the same scene (float64) and against the float64 reference with near/far fitted "
          f"and back faces culled: failing pixels [coverage mismatches] max |difference|; {size}x{size}")
    truth = phongref.render(Scene(image=Image(size, size)), "cpu")
    for cull in (True, False):
        for depth in ("standard", "reversed"):
            scene = Scene(image=Image(size, size), camera=Camera(near=1e-6, depth=depth), shading=Shading(cull=cull))
            gpu, refused = render(scene, "gpu")
            cells = []
            for ref in (phongref.render(scene, "cpu"), truth):
                r = phongref.compare(gpu, ref)
                cells.append(f"{r.nfail} [{r.coverage_mismatch}] {r.max_abs:.2g}{'*' if refused else ''}")
            print(f"cull = {str(cull).lower():5} {depth:9} vs CPU: {cells[0]:>18}   vs truth: {cells[1]:>18}")


def translated(offset: float, relative: bool, shading: str, size: int) -> Scene:
    """The seed's scene with the model, camera and light moved by offset * DIRECTION."""
    o = offset * np.array(DIRECTION)
    move = lambda p: tuple(float(x) for x in np.asarray(p) + o)  # noqa: E731
    return Scene(image=Image(size, size), camera=Camera(vrp=move(Camera().vrp), relative=relative),
                 models=(Model(translate=move((0.0, 0.0, 0.0))),),
                 lights=Lights(points=(PointLight(position=move(PointLight().position)),)),
                 shading=Shading(model=shading))


def distance(size: int) -> None:
    print(f"\nthe seed's scene moved by d * (1, 0.618, -0.414) (model, camera and light), against the float64 "
          f"reference at the origin: max |difference| over the pixels both cover, [coverage mismatches], "
          f"(non-finite pixels); {size}x{size}")
    for shading in ("phong", "gouraud", "flat"):
        truth = phongref.render(translated(0.0, False, shading, size), "cpu")
        print(shading)
        print(f"{'d':>6} " + " ".join(f"{n + (' relative' if rel else ' absolute'):>22}"
                                      for n, _, _ in RENDERERS for rel in (False, True)))
        for offset in (0.0, 1e4, 1e6, 1e8):
            cells = []
            for _, backend, options in RENDERERS:
                for rel in (False, True):
                    image, refused = render(translated(offset, rel, shading, size), backend, **options)
                    both = image.coverage & truth.coverage
                    finite = np.isfinite(image.rgba).all(axis=-1)
                    diff = np.abs(image.rgba[..., :3].astype(np.float64) - truth.rgba[..., :3])[both & finite]
                    worst = diff.max() if diff.size else float("nan")
                    cells.append(f"{worst:.1e} [{int(np.sum(image.coverage != truth.coverage))}] "
                                 f"({int(np.sum(~finite))}){'*' if refused else ''}")
            print(f"{offset:6.0e} " + " ".join(f"{c:>22}" for c in cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    args = parser.parse_args()
    reuse_freed_memory()
    z_fighting(args.size)
    back_faces(args.size)
    report_case(args.size)
    distance(args.size)


if __name__ == "__main__":
    main()
