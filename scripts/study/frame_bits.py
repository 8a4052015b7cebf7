"""Every frame of a set of CPU scenes, saved, or compared byte for byte with a saved set.

    .venv/bin/python -P scripts study frame_bits save before.npz      # on the code before a change
    .venv/bin/python -P scripts study frame_bits compare before.npz   # on the code after it: exit 1 if any differs

For changes that must not move a single bit.  160 scenes: the dodecahedron
and icosphere:4; Phong, Gouraud and flat; both interpolations, both specular
forms, stable and naive, grey and colour; clipped by the near plane (also
with reversed depth), reversed depth alone, two models camera-relative; no
lights; Ks = 0; each in float32 and float64, triangles direct and
incremental and polygons.  Compared: colour, alpha, depth and the window
coordinates the rasterizer was given.
"""
import argparse
import dataclasses
import os
import sys
import tempfile

import numpy as np

from phongref.cpu_ref.pipeline import CpuOptions, prepare, render_with_geometry
from phongref.cpu_ref.scene import Camera, Image, Lights, Model, PointLight, Scene, Shading

COLOUR_MATERIAL = {"ka": (0.2, 0.1, 0.05), "kd": (0.5, 0.3, 0.1), "ks": (0.5, 0.45, 0.4)}
OPTIONS = tuple(CpuOptions(primitive=primitive, precision=precision, evaluation=evaluation)
                for precision in ("float64", "float32")
                for primitive, evaluation in (("triangles", "direct"), ("triangles", "incremental"),
                                              ("polygons", "direct")))


def coloured(scene: Scene) -> Scene:
    """The scene with distinct R, G and B in the material and the lights."""
    points = tuple(PointLight(p.position, (1.0, 0.7, 0.4)) for p in scene.lights.points)
    return scene.with_overrides(material=COLOUR_MATERIAL, lights={"ia": (1.0, 0.9, 0.8), "points": points})


def scenes():
    """(name, Scene) pairs: see the module docstring."""
    lights = Lights(points=(PointLight((0, 0, 2)), PointLight((3, 1, 1), 0.5)))
    for mesh in ("dodecahedron", "icosphere:4"):
        for model in ("phong", "gouraud", "flat"):
            for interpolation in ("perspective", "screen"):
                for specular in ("phong", "blinn"):
                    for evaluation in ("stable", "naive"):
                        shading = Shading(model=model, interpolation=interpolation, specular=specular,
                                          specular_eval=evaluation)
                        base = Scene(image=Image(200, 160), models=(Model(mesh=mesh, rotate=(20, 30, 0)),),
                                     shading=shading, lights=lights)
                        name = f"{mesh}-{model}-{interpolation}-{specular}-{evaluation}"
                        yield name, base
                        yield f"{name}-colour", coloured(base)
                name = f"{mesh}-{model}-{interpolation}"
                clipped = Scene(image=Image(180, 150), camera=Camera(cop=1.2, near=0.6, far=3.0),
                                models=(Model(mesh=mesh, rotate=(10, 40, 5)),),
                                shading=Shading(model=model, interpolation=interpolation, cull=False))
                yield f"{name}-clipped", clipped
                yield f"{name}-clipped-colour", coloured(clipped)
                yield f"{name}-clipped-reversed", dataclasses.replace(
                    clipped, camera=Camera(cop=1.2, near=0.6, far=3.0, depth="reversed"))
                yield f"{name}-reversed", dataclasses.replace(base, camera=Camera(depth="reversed"))
                two = (Model(mesh=mesh, translate=(0.3, 0.1, -0.5)),
                       Model(mesh="cube", translate=(-0.5, -0.3, -1), rotate=(5, 5, 5)))
                yield f"{name}-two-models-relative", dataclasses.replace(base, camera=Camera(relative=True), models=two)
        yield f"{mesh}-ambient", Scene(image=Image(120, 100), models=(Model(mesh=mesh),), lights=Lights(points=()))
        yield f"{mesh}-nospec", Scene(image=Image(120, 100), models=(Model(mesh=mesh, material={"ks": 0.0}),))


def frames() -> dict[str, np.ndarray]:
    """Every scene under every option set: {"scene-options:array": array}."""
    out = {}
    for name, scene in scenes():
        prepared = prepare(scene)
        for options in OPTIONS:
            frame, geometry = render_with_geometry(prepared, options)
            key = f"{name}-{options.precision}-{options.primitive}-{options.evaluation}"
            out[key + ":rgb"] = np.ascontiguousarray(frame.rgb)
            out[key + ":alpha"] = frame.alpha
            out[key + ":depth"] = frame.depth
            out[key + ":win"] = geometry.win
    return out


def differing(now: dict[str, np.ndarray], saved) -> list[str]:
    """Keys whose arrays differ in dtype, shape or any byte, or that one side lacks."""
    keys = set(now) | set(saved.files)
    return sorted(k for k in keys if k not in now or k not in saved.files or now[k].dtype != saved[k].dtype
                  or now[k].shape != saved[k].shape or now[k].tobytes() != saved[k].tobytes())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=__doc__.split("\n\n")[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=("save", "compare"))
    parser.add_argument("path")
    args = parser.parse_args()
    mode, path = args.mode, args.path
    now = frames()
    if mode == "save":
        fd, tmp = tempfile.mkstemp(suffix=".npz", dir=os.path.dirname(os.path.abspath(path)))
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **now)
        os.replace(tmp, path)  # atomically: a half-written set is never left
        print(len(now), "arrays saved")
        return 0
    bad = differing(now, np.load(path))
    print(f"{len(now)} arrays compared; {len(bad)} differ or are missing")
    for key in bad[:20]:
        print("  ", key)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
