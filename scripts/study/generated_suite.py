"""A generated suite through ``phongref check``'s rules: the false-failure count in the README.

    .venv/bin/python -P scripts study generated_suite [--count 1000] [--size 512] [--seed 0]
        [--start 0] [--gl egl|osmesa] [--driver llvmpipe|softpipe] [--subpixel-bits N] [--json FILE]

Renders scenes ``start`` .. ``start + count - 1`` of the seeded stream of
phongref/seed/generated.py (random rotations, the built-in meshes and
icospheres, one or two lights, Phong, Gouraud and flat, both interpolations)
on the headless GL backend and on the CPU reference (snapped to the
context's GL_SUBPIXEL_BITS), one case at a time, and prints every failing
case, the coverage mismatches (all at edge pixels when the suite passes) and
the totals.  Exit status 1 when a case fails.  ``--driver`` picks Mesa's
gallium driver (GALLIUM_DRIVER, read when the context is made);
``--subpixel-bits`` snaps the CPU reference to another grid than the
context's, to measure how a driver positions its geometry.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from phongref.runtime.allocator import reuse_freed_memory
from phongref.cpu_ref.pipeline import CpuOptions
from phongref.cpu_ref.scene_file import load_scene
from study import driver
from phongref.seed.generated import write_generated
from phongref.validate import compare
from phongref.validate.cases import driver_options, run_case
from phongref.validate.results import CaseResult


# The cases the neighbourhood rule alone would fail are named up to this many.
LISTED = 12


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--start", type=int, default=0)
    driver.add_arguments(parser)
    args = parser.parse_args()
    reuse_freed_memory()
    ctx = driver.chosen_context(args)
    options = driver_options(CpuOptions(subpixel_bits=args.subpixel_bits), ctx)
    bits = options.snap_bits
    print(f"GL_RENDERER: {ctx.info['GL_RENDERER']} via {args.gl}; GL_SUBPIXEL_BITS {ctx.info['GL_SUBPIXEL_BITS']} "
          f"(CPU reference snaps to {bits}, edge margin {compare.edge_margin(bits):g} px); "
          f"scenes {args.start}..{args.start + args.count - 1} of seed {args.seed} at {args.size}x{args.size}",
          flush=True)
    started = time.perf_counter()
    cases, neighbourhood_only = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for path in write_generated(Path(tmp), args.count, args.seed, args.size, args.start):
            # One case at a time: only its metrics are kept, not its images.
            result = run_case(path, load_scene(path), ctx, options, None, None, compare.DEFAULT_THRESHOLD)
            case, c = result.case, result.case.comparison
            cases.append(case)
            if not c.passed:
                print(f"FAIL {path.stem} [{case.variant}]: {'; '.join(c.reasons)}; max_abs {c.max_abs:.2e} "
                      f"at {c.max_at}, coverage mismatches {c.coverage_mismatch}", flush=True)
            if not _neighbourhood_rule_passes(result):
                neighbourhood_only.append(path.stem)
    elapsed = time.perf_counter() - started
    failed = [c for c in cases if not c.comparison.passed]
    mismatch = [c for c in cases if c.comparison.coverage_mismatch]
    worst = max(cases, key=lambda c: c.comparison.max_abs)
    print(f"{len(cases)} cases, {len(failed)} failed; {sum(c.comparison.coverage_mismatch for c in cases)} "
          f"coverage mismatches in {len(mismatch)} cases (edge pixels); worst max_abs "
          f"{worst.comparison.max_abs:.2e} ({Path(worst.scene).stem}, {worst.shading}/{worst.interpolation}); "
          f"{elapsed:.0f} s")
    listed = ", ".join(neighbourhood_only[:LISTED]) + (", ..." if len(neighbourhood_only) > LISTED else "")
    print(f"with the neighbourhood rule alone (no edge fragments) {len(neighbourhood_only)} would fail"
          + (f": {listed}" if neighbourhood_only else ""))
    if args.json:
        args.json.write_text(json.dumps([c.as_json() for c in cases], indent=1))
    return 1 if failed else 0


def _neighbourhood_rule_passes(result: CaseResult) -> bool:
    """Whether the case passes check's rules without the edge fragments (the rule before them)."""
    c = result.case.comparison
    again, _ = compare.compare(result.gpu, result.cpu, result.edge, c.threshold, c.min_coverage,
                               relative=c.relative_threshold, scale=c.scale_threshold_rgb)
    return again.passed


if __name__ == "__main__":
    sys.exit(main())
