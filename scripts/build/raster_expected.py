"""Write the rasterizer's stored expectation, tests/fixtures/raster/expected.npz.

    .venv/bin/python -P scripts/build/raster_expected.py

For each case below the script renders the scene, captures what the
pipeline hands :func:`cpu_ref.raster.rasterize` (window coordinates,
varyings, qualifiers, primitives, mode, cull, bands, sub-pixel bits) and
what the rasterizer wrote (depth, primitive index, and the varyings of the
covered pixels), and stores both.  ``tests/test_raster_expected.py`` feeds
the stored inputs to the rasterizer and requires the stored outputs bit for
bit, so a change to how the rasterizer is organised (its per-triangle set-up,
its bands) cannot change a single value.  The inputs are stored, not
recomputed, so the vertex stage's BLAS on another machine does not enter.

Rerun it only when the rasterizer's results are meant to change, and say so
in the commit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline, raster
from phongref.cpu_ref.pipeline import CpuOptions, prepare, render
from phongref.cpu_ref.scene import Camera, Image, Model, Scene

OUT = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "raster" / "expected.npz"

TILTED = Model(mesh="dodecahedron", rotate=(20.0, 30.0, 10.0))
# The eye inside the dodecahedron's bounds: polygons cut by the near plane and
# the image borders, so the rasterizer gets clipped polygons (n-gons) and their fans.
CLIPPED = Scene(image=Image(64, 48), camera=Camera(cop=1.2, near=1.6, far=4.0), models=(TILTED,))


def cases():
    """(name, scene, options, bands) of every stored case."""
    base = Scene(image=Image(64, 48), models=(TILTED,))
    screen = base.with_overrides(shading={"interpolation": "screen"})
    yield "phong_plane", base, CpuOptions(), 2
    yield "phong_plane_float32_screen", screen, CpuOptions(precision="float32"), 3
    yield "gouraud_polygons", base.with_overrides(shading={"model": "gouraud"}), CpuOptions(primitive="polygons"), 2
    yield "flat_nocull_plane", base.with_overrides(shading={"model": "flat", "cull": False}), CpuOptions(), 2
    yield "flat_polygons_screen", screen.with_overrides(shading={"model": "flat"}), CpuOptions(primitive="polygons"), 2
    yield "phong_incremental", base, CpuOptions(evaluation="incremental"), 1
    yield "clipped_plane", CLIPPED, CpuOptions(), 2
    yield "clipped_plane_nocull_screen", CLIPPED.with_overrides(shading={"cull": False, "interpolation": "screen"}), \
        CpuOptions(), 2
    yield "clipped_polygons", CLIPPED, CpuOptions(primitive="polygons"), 2
    yield "clipped_polygons_incremental_float32", CLIPPED, \
        CpuOptions(primitive="polygons", evaluation="incremental", precision="float32"), 1
    sphere = Scene(image=Image(80, 72), models=(Model(mesh="icosphere:3", rotate=(10.0, 20.0, 0.0)),))
    yield "icosphere_plane_4bits", sphere, CpuOptions(subpixel_bits=4), 2
    yield "icosphere_gouraud_plane_float32", sphere.with_overrides(shading={"model": "gouraud"}), \
        CpuOptions(precision="float32"), 7


def captured(scene: Scene, options: CpuOptions, bands: int) -> dict[str, np.ndarray]:
    """The rasterizer's inputs and outputs during one CPU render of the scene."""
    seen = {}
    original = raster.rasterize

    def capture(*args):
        args = (*args[:11], bands, *args[12:])  # bands: rasterize's twelfth argument
        (win, var, qual, indices, offsets, mode, cull, depth, prim_id, out, ft, bands_, bits) = args
        seen.update(win=win.copy(), var=var.copy(), qual=qual.copy(), indices=indices.copy(), offsets=offsets.copy(),
                    params=np.array([mode, cull, bands_, bits], np.int64), clear=np.array(depth[0, 0]))
        result = original(*args)
        covered = prim_id >= 0
        seen.update(depth=depth.copy(), prim_id=prim_id.copy(), out=out[covered])
        return result

    raster.rasterize = capture
    try:
        render(prepare(scene), options, target=pipeline.RasterTarget())
    finally:
        raster.rasterize = original
    return seen


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    arrays = {}
    for name, scene, options, bands in cases():
        for key, value in captured(scene, options, bands).items():
            arrays[f"{name}/{key}"] = value
        covered = int((arrays[f"{name}/prim_id"] >= 0).sum())
        polygons = len(arrays[f"{name}/offsets"]) - 1
        print(f"{name:40s} {polygons:5d} polygons {covered:6d} pixels covered")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
