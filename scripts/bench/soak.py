"""Soak: render and check thousands of varied scenes in one process, watching memory, GL objects and time.

    .venv/bin/python -P scripts bench soak [--count 5000] [--gl both|egl|osmesa] [--checkpoints 10] [--seed 1]
                                           [--json FILE]

Each scene is drawn at random (seeded): an image size out of 48 (16 to 200
pixels a side, more sizes than the GPU renderer keeps framebuffers for),
the dodecahedron, the cube or an icosphere, a random rotation, one or two
lights, and every shading model, interpolation and specular form.  Each is
rendered on the GPU (one context per backend, alternating between the two
with ``--gl both``) and by the CPU reference, and compared, by check's own
:func:`phongref.validate.cases.run_case` (warm frames: each render twice).  At each checkpoint the script prints the resident
memory (VmRSS, and the peak ru_maxrss), the live GL objects of each context
(:func:`gpu.render.gl_object_counts`) and the warm frame time of one fixed
probe scene (128x128 Phong, median of 7) on each backend, so that drift is
not hidden by the scenes' own variety.  At the end: the growth of each from
the first checkpoint (after warm-up) to the last; exit status 1 when memory
grew by 5% or more, or a context's GL objects (all kinds together) did.  Warm-up is long: the
renderer keeps up to 64 meshes' vertex arrays and one program per shading
variant per context, so the first checkpoint should come after a few hundred
cases (the default: a tenth of the count).  Failing cases are counted and
printed; they are a matter for the agreement suite, not the soak.
"""

from __future__ import annotations

import random
import resource
import statistics
import sys
import time
from pathlib import Path

from bench import harness
from phongref.cpu_ref import pipeline
from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.scene_file import parse_scene
from phongref.gpu import context
from phongref.gpu import render as gpu_render
from phongref.validate import compare
from phongref.validate import cases

SIZES = [16 + 4 * k for k in range(47)] + [200]  # 48 sizes
MESHES = ("dodecahedron", "cube", "icosphere:1", "icosphere:2")
MODELS = ("phong", "gouraud", "flat")
GROWTH_LIMIT = 0.05  # the bound on memory growth after warm-up


def random_scene_doc(rng: random.Random) -> dict:
    """A varied ordinary scene as a scene document (what a TOML file would hold)."""
    w, h = rng.choice(SIZES), rng.choice(SIZES)
    lights = [{"position": [rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(2, 8)], "ip": rng.uniform(0.4, 1.0)}
              for _ in range(rng.choice((1, 2)))]
    return {
        "image": {"width": w, "height": h},
        "model": {"mesh": rng.choice(MESHES), "rotate": [rng.uniform(-180, 180) for _ in range(3)]},
        "material": {"ka": 0.2, "kd": rng.uniform(0.3, 0.7), "ks": rng.uniform(0.2, 0.6), "n": rng.choice((5, 20, 100))},
        "lights": {"points": lights},
        "shading": {"model": rng.choice(MODELS), "interpolation": rng.choice(("perspective", "screen")),
                    "specular": rng.choice(("phong", "blinn"))},
    }


def rss_kb() -> int:
    """Resident memory now (VmRSS), in kB."""
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))


def check_one(scene, ctx) -> bool:
    """Render on both backends and compare, exactly as ``check`` does (in this process); True when it passes."""
    return cases.run_case(Path(scene.source), scene, ctx, pipeline.CpuOptions(), None, None,
                          compare.DEFAULT_THRESHOLD).case.comparison.passed


def probe_ms(ctx) -> float:
    """The median of 7 warm frames (render and readback) of the probe scene, after one to warm up."""
    probe = pipeline.prepare(parse_scene({"image": {"width": 128, "height": 128}}))
    return harness.medians_ms([lambda: gpu_render.render(probe, ctx)], 7)[0]


def main() -> int:
    parser = harness.parser(__doc__)
    parser.add_argument("--count", type=int, default=5000)
    parser.add_argument("--gl", choices=("both", "egl", "osmesa"), default="both")
    parser.add_argument("--checkpoints", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    reuse_freed_memory()  # as the command line does
    backends = ("egl", "osmesa") if args.gl == "both" else (args.gl,)
    contexts = {b: context.create_context(b) for b in backends}
    report = harness.Report("soak", args, "; ".join(f"{b}: {harness.gl_renderer(c)}" for b, c in contexts.items()))
    report.section("checkpoints", probe="128x128 Phong, median of 7 warm frames (ms)")
    rng = random.Random(args.seed)
    every = max(1, args.count // args.checkpoints)
    rows, failed, start = [], 0, time.perf_counter()
    print(f"{'cases':>6} {'VmRSS MB':>9} {'maxrss MB':>9}  " + "  ".join(
        f"{b} GL objects (tex/fbo/buf/vao/prog)  {b} probe ms" for b in backends))
    for i in range(1, args.count + 1):
        backend = backends[i % len(backends)]
        failed += not check_one(parse_scene(random_scene_doc(rng)), contexts[backend])
        if i % every == 0 or i == args.count:
            row = {"cases": i, "rss": rss_kb() / 1024, "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                   "gl": {b: gpu_render.gl_object_counts(c) for b, c in contexts.items()},
                   "probe": {b: probe_ms(c) for b, c in contexts.items()}}
            rows.append(row)
            report.row(**row)
            print(f"{i:>6} {row['rss']:>9.1f} {row['maxrss']:>9.1f}  " + "  ".join(
                f"{'/'.join(str(v) for v in row['gl'][b].values()):>34}  {row['probe'][b]:>12.2f}" for b in backends),
                flush=True)
    first, last = rows[0], rows[-1]
    growth = last["rss"] / first["rss"] - 1
    # The vertex arrays' buffers vary with the programs of the meshes in the cache (1 to 4 each),
    # so the total is compared, with the memory's margin.
    gl_grew = [b for b in backends if sum(last["gl"][b].values()) > (1 + GROWTH_LIMIT) * sum(first["gl"][b].values())]
    elapsed = time.perf_counter() - start
    print(f"\n{args.count} cases in {elapsed:.0f} s ({1e3 * elapsed / args.count:.1f} ms a case), {failed} failed")
    print(f"VmRSS from the first checkpoint to the last: {first['rss']:.1f} -> {last['rss']:.1f} MB ({100 * growth:+.1f}%)")
    for b in backends:
        probes = [r["probe"][b] for r in rows]
        print(f"{b}: GL objects {'grew' if b in gl_grew else 'flat'}; probe frame {probes[0]:.2f} -> {probes[-1]:.2f} ms "
              f"(median {statistics.median(probes):.2f}, range {min(probes):.2f} .. {max(probes):.2f})")
    report.section("totals")
    report.row(cases=args.count, seconds=elapsed, failed=failed, rss_growth=growth, gl_grew=gl_grew)
    report.write()
    return 1 if growth >= GROWTH_LIMIT or gl_grew else 0


if __name__ == "__main__":
    sys.exit(main())
