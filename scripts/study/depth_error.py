"""The depth comparison's tightness: |GPU z - CPU z| against check's depth bound, per pixel.

    .venv/bin/python -P scripts study depth_error [--size N] [--gl egl|osmesa] [--driver llvmpipe|softpipe]

Renders the agreement suite (phongref/seed/suite.py: the seed's demos and a
varied set, every shading model and interpolation), the extreme geometry
matrix (scripts/study/extremes/geometry.py) and near/far 1e-3/1e6 in both
depth modes, on the headless GL backend and the CPU reference (float64), and
prints per group the largest |GPU z - CPU z| where both cover a pixel, the
bound there (:mod:`phongref.validate.depth`) and the largest error / bound,
off edge pixels and on them (an edge pixel may show a neighbour's depth; the
rule then takes the edge fragment's), the median and 99th percentile of
error / bound off the edges, and the largest error / bound without the bound's
snapped-plane term (half a sub-pixel step times the slope: what llvmpipe,
which sets its planes up from unsnapped corners, never uses).  The exit status
is 1 when a pixel off the edges exceeds its bound.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline
from phongref.cpu_ref.scene_file import load_scene
from phongref.seed.suite import write_suite
from phongref.validate import cases, compare, depth
from study import driver


def _ratios(gpu, cpu, edge, bound):
    """(max |dz|, bound at it, max |dz| / bound) off edge pixels and on them."""
    both = gpu.covered & cpu.covered
    dz = np.abs(gpu.depth.astype(np.float64) - cpu.depth)
    out = []
    for mask in (both & ~edge, both & edge):
        if not mask.any():
            out.append((0.0, 0.0, 0.0))
            continue
        r = np.where(mask, dz / bound, 0.0)
        at = np.unravel_index(np.argmax(r), r.shape)
        out.append((float(dz[mask].max()), float(bound[at]), float(r[at])))
    return out


def _gradient(prepared, options):
    """(H, W) each pixel's own depth plane slope (phongref.validate.depth.depth_gradient)."""
    target = pipeline.RasterTarget()
    _, geometry = pipeline.render_with_geometry(prepared, options, target=target)
    return depth.depth_gradient(geometry, target.prim_id)


def _extreme_scenes():
    from study.extremes.geometry import CASES, load, scene_doc

    for case in CASES:
        if "4096" in case.name or "fov just above" in case.name:
            continue  # the frame's size, not its depth, is what these stress
        for shading in case.shadings:
            yield f"{case.name} [{shading}]", case.build(shading)
    for mode in ("standard", "reversed"):
        for shading in ("phong", "flat"):
            for cull in (True, False):
                yield (f"near/far 1e-3/1e6 {mode} cull={cull} [{shading}]",
                       load(scene_doc(camera={"near": 1e-3, "far": 1e6, "depth": mode}, shading={"cull": cull}),
                            shading))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=96)
    driver.add_arguments(parser)
    args = parser.parse_args()
    ctx = driver.chosen_context(args)
    options = cases.driver_options(pipeline.CpuOptions(subpixel_bits=args.subpixel_bits), ctx)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        named = [(p.name, load_scene(p)) for p in write_suite(Path(tmp), args.size)]
    groups = [("agreement", named), ("extremes", list(_extreme_scenes()))]
    failed = 0
    spread = {group: [] for group, _ in groups}
    floats = {group: 0.0 for group, _ in groups}
    for group, scenes in groups:
        worst = [(0.0, 0.0, 0.0, ""), (0.0, 0.0, 0.0, "")]
        for name, scene in scenes:
            prepared = pipeline.prepare(scene)
            gpu, _ = cases.warm_gpu_frame(prepared, ctx)
            cpu = cases.render_cpu(prepared, options)
            bound = depth.scene_depth_bound(prepared, cpu.frame.depth)
            result, _ = compare.compare(gpu, cpu.frame, cpu.edge, fragments=cpu.fragments, depth_bound=bound)
            ratios = _ratios(gpu, cpu.frame, cpu.edge, bound)
            both = gpu.covered & cpu.frame.covered & ~cpu.edge
            dz = np.abs(gpu.depth.astype(np.float64) - cpu.frame.depth)[both]
            spread[group].append(dz / bound[both])
            unsnapped = depth.depth_bound(cpu.frame.depth, scene.camera.depth == "reversed",
                                          depth.corner_errors(prepared),
                                          _gradient(prepared, options),
                                          subpixel_bits=1000)
            floats[group] = max(floats[group], float(np.max(dz / unsnapped[both], initial=0.0)))
            rows.append({"group": group, "scene": name, "off_edge": ratios[0], "edge": ratios[1],
                         "depth_mismatch": result.depth_mismatch})
            failed += ratios[0][2] > 1
            for k in range(2):
                if ratios[k][2] > worst[k][2]:
                    worst[k] = (*ratios[k], name)
            if result.depth_mismatch:
                print(f"  {group} {name}: depth_mismatch {result.depth_mismatch}")
        for label, (dz, b, r, name) in zip(("off edges", "edge pixels"), worst):
            print(f"{group} ({len(scenes)} scenes), {label}: max error/bound {r:.3g} "
                  f"(|dz| {dz:.3g}, bound {b:.3g} = {b / 2**-24:.0f}u; {name})")
        every = np.concatenate(spread[group])
        print(f"{group}: error/bound off edges over {every.size} pixels: median {np.median(every):.3g}, "
              f"99th percentile {np.percentile(every, 99):.3g}; without the snapped-plane term the largest "
              f"is {floats[group]:.3g}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
