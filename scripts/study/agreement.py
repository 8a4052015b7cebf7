"""The agreement suite, GPU against the CPU reference: the numbers in the README.

    .venv/bin/python -P scripts study agreement [--size N] [--gl egl|osmesa] [--driver llvmpipe|softpipe]
        [--specular-eval stable|naive] [--json FILE]

Renders every case of phongref/seed/suite.py (the seed's demos A to H and a varied set)
with each shading model and interpolation mode on the headless GL backend and
on the CPU reference, and prints max |GPU - CPU| over covered pixels and the
coverage mismatch per case, as a Markdown table; the exit status is 1 when a
case fails ``phongref check``'s rules.  ``--driver`` picks Mesa's gallium
driver (it sets GALLIUM_DRIVER, which Mesa reads when the context is made);
the CPU reference snaps to the context's GL_SUBPIXEL_BITS, as ``check`` does.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from phongref.cpu_ref.pipeline import CpuOptions
from phongref.cpu_ref.scene import SPECULAR_EVALS
from phongref.cpu_ref.scene_file import load_scene
from study import driver
from phongref.validate import cases, compare
from phongref.validate.results import CaseResult
from phongref.seed.suite import CASES, INTERPOLATIONS, MODELS, write_suite


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    driver.add_arguments(parser)
    parser.add_argument("--specular-eval", choices=SPECULAR_EVALS, help="override every case's [shading] specular_eval")
    args = parser.parse_args()
    ctx = driver.chosen_context(args)
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_suite(Path(tmp), args.size)
        scenes = [load_scene(p) for p in paths]
        if args.specular_eval:
            scenes = [s.with_overrides(shading={"specular_eval": args.specular_eval}) for s in scenes]
        options = cases.driver_options(CpuOptions(subpixel_bits=args.subpixel_bits), ctx)
        results = [cases.run_case(path, scene, ctx, options, None, None, compare.DEFAULT_THRESHOLD)
                   for path, scene in zip(paths, scenes)]
    by_name = {Path(r.case.scene).name: r.case for r in results}
    columns = [(m, i) for m in MODELS for i in INTERPOLATIONS]
    print(f"GL_RENDERER: {ctx.info['GL_RENDERER']} via {args.gl}; GL_SUBPIXEL_BITS {ctx.info['GL_SUBPIXEL_BITS']} "
          f"(CPU reference snapped to {options.snap_bits}); {args.size}x{args.size} unless the case sets its size"
          + (f"; specular_eval = {args.specular_eval}" if args.specular_eval else ""))
    print("max |GPU - CPU| on covered pixels (coverage mismatches in brackets when not 0)\n")
    print("| case | " + " | ".join(f"{m} {i}" for m, i in columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for name in CASES:
        cells = []
        for m, i in columns:
            c = by_name[f"{name}.{m}.{i}.toml"].comparison
            mark = "" if c.passed else " FAIL"
            mismatch = f" [{c.coverage_mismatch}]" if c.coverage_mismatch else ""
            cells.append(f"{c.max_abs:.1e}{mismatch}{mark}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    worst = max(results, key=lambda r: r.case.comparison.max_abs).case
    failed = [r.case for r in results if not r.case.comparison.passed]
    print(f"\n{len(results)} cases, {len(failed)} failed; worst max_abs {worst.comparison.max_abs:.2e} ({Path(worst.scene).name})")
    # Edge pixels may change hands between primitives (a flat face's colour for its
    # neighbour's): the agreement that measures the shading is off the edges.
    interior = {Path(r.case.scene).name: _interior_max(r) for r in results}
    for model in MODELS:
        name = max((n for n in interior if f".{model}." in n), key=interior.get)
        print(f"{model}: worst max |GPU - CPU| off edge pixels {interior[name]:.2e} ({name})")
    mismatched = [r for r in results if r.case.comparison.coverage_mismatch]
    off_edge = sum(int(((r.gpu.covered != r.cpu.covered) & ~r.edge).sum()) for r in results)
    print(f"coverage mismatches: {sum(r.case.comparison.coverage_mismatch for r in results)} pixels in "
          f"{len(mismatched)} cases, {off_edge} of them off edge pixels")
    if args.json:
        args.json.write_text(json.dumps([r.case.as_json() for r in results], indent=1))
    return 1 if failed else 0


def _interior_max(result: CaseResult) -> float:
    """max |GPU - CPU| over R, G, B of the pixels both cover that are not edge pixels."""
    inside = result.gpu.covered & result.cpu.covered & ~result.edge
    diff = np.abs(np.asarray(result.gpu.rgb, np.float64) - result.cpu.rgb)[inside]
    return float(diff.max(initial=0.0))


if __name__ == "__main__":
    sys.exit(main())
