"""check on emulated conformant GPUs: false failures, the bound's tightness, the wrong shaders.

    .venv/bin/python -P scripts study emulator [--size 24] [--count 500] [--seed 0] [--json FILE]

Renders the agreement suite (every case, the seed's demos A to H among them,
model and interpolation) and ``count`` generated scenes, size x size, and
issue 17's item 7 (the seed's model 200 to 400 from the origin, the light
0.01 to 0.05 above it; 48x48), with
each emulated GPU of ``study.conformant_ops.ARITHMETICS`` (the built-in
programs' float32 operations each moved within its GLSL allowance: nearest,
up, down, random, worst+/-, FMA contraction on and off, the specification's
division-based normalize; the interpolated varyings by 10u) and compares each
frame with the float64 reference by check's rules.  Prints, per emulated GPU,
the cases that fail (false failures: every such frame is one a conformant GPU
may render) and the distribution of actual error over allowance per pixel off
the edges (max over channels; the allowance is the float32 part of the
threshold, the reference's per-pixel bound where it carries one, else the
frame-level derived parts), then the verdict on each of issue 17's wrong
shaders.  No GL context is used.  Exit status 1 when an emulated GPU fails a
case falsely, the reference fails on a scene, or a wrong shader passes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline
from phongref.runtime.errors import InputError
from study import conformant, conformant_suite
from study.conformant_ops import ARITHMETICS, Arithmetic
from study.record import Record

# The emulated GPUs the wrong shaders are checked against.
WRONG_SHADER_GPUS = (Arithmetic("nearest"), Arithmetic("random"), Arithmetic("worst+"), Arithmetic("worst-"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=24)
    parser.add_argument("--count", type=int, default=500, help="generated scenes")
    parser.add_argument("--seed", type=int, default=0, help="the generated stream")
    parser.add_argument("--json", type=Path, help="write the results here (docs/measured/emulator.json)")
    args = parser.parse_args()
    record = Record("emulator", args, args.json)
    started = time.perf_counter()
    allowance = "per-pixel bound" if conformant.per_pixel_bound() else "frame-level derived bound"
    print(f"{len(ARITHMETICS)} emulated GPUs; {args.size}x{args.size}; allowance: {allowance}")
    results = {"allowance": allowance, "arithmetics": [a.label for a in ARITHMETICS]}
    with tempfile.TemporaryDirectory() as tmp:
        suites = {"agreement": conformant_suite.agreement_scenes(Path(tmp), args.size),
                  "generated": conformant_suite.generated_scenes(args.count, args.size, args.seed),
                  "far": conformant_suite.far_scenes()}
        for suite, scenes in suites.items():
            tally, errors = conformant_suite.Tally(), []
            for i, (name, scene) in enumerate(scenes):
                try:
                    tally.add(name, conformant_suite.measure(scene, seed=i))
                except InputError as exc:  # the reference itself refuses or fails: said, not hidden
                    errors.append(f"{name}: {exc}")
                    print(f"ERROR {name}: {exc}", flush=True)
            results[suite] = tally.summary()
            results[f"{suite}_errors"] = errors
            _print(suite, len(scenes), results[suite])
    # One flat row per suite and emulated GPU, for the documentation's tables.
    results["records"] = [
        {"suite": suite, "gpu": label, "cases": v["cases"], "false_failures": v["false_failures"],
         "unverified": v["unverified"], "pixels": v["pixels"], **v["error_over_allowance"],
         "above_allowance": v["above_allowance"], "max_over_threshold": v["error_over_threshold"]["max"]}
        for suite in suites for label, v in results[suite].items()]
    results["wrong_shaders"] = _wrong_shaders(args.size)
    false_failures = sum(s["false_failures"] for suite in suites for s in results[suite].values())
    errors = sum(len(results[f"{suite}_errors"]) for suite in suites)
    passed_wrong = [w for w in results["wrong_shaders"] if "PASS" in w["verdicts"].values()]
    results["seconds"] = round(time.perf_counter() - started, 1)
    print(f"\n{false_failures} false failures; {errors} scenes the reference failed on; "
          f"{len(passed_wrong)} wrong shaders passed; {results['seconds']:.0f} s")
    record.write(results, None)
    return 1 if false_failures or errors or passed_wrong else 0


def _print(suite: str, count: int, summary: dict) -> None:
    print(f"\n{suite}: {count} scenes; |error| / allowance per pixel off the edges\n")
    print("| emulated GPU | false failures | pixels | median | 99th pct | max | above 1 | max / threshold |")
    print("|---|---|---|---|---|---|---|---|")
    for label, s in summary.items():
        r = s["error_over_allowance"]
        print(f"| {label} | {s['false_failures']} | {s['pixels']} | {r['median']:.3g} | {r['p99']:.3g} | "
              f"{r['max']:.3g} | {s['above_allowance']} | {s['error_over_threshold']['max']:.3g} |")
        for failure in s["failing"]:
            print(f"    FAIL {failure}")
    for label, s in summary.items():
        where = s["error_over_allowance"]["where"]
        print(f"{label}: largest at {where['case']} pixel {where['pixel']}")


def _wrong_shaders(size: int) -> list[dict]:
    print("\nwrong shaders (check must not pass them):")
    out = []
    for name in conformant_suite.WRONG_SHADERS:
        scene, alter = conformant_suite.wrong_shader(name, size)
        prepared = pipeline.prepare(scene)
        cpu = conformant.reference(prepared)
        verdicts, right = {}, {}
        for a in WRONG_SHADER_GPUS:
            gpu = conformant.emulated_frame(prepared, a)
            right[a.label] = conformant_suite.verdict_of(conformant.verdict(scene, gpu, cpu))
            wrong = conformant_suite.altered(gpu, alter(np.asarray(gpu.rgb, np.float64)))
            verdicts[a.label] = conformant_suite.verdict_of(conformant.verdict(scene, wrong, cpu))
        out.append({"shader": name, "verdicts": verdicts, "right_shader": right})
        print(f"  {name}: wrong shader " + ", ".join(f"{k} {v}" for k, v in verdicts.items())
              + "; right shader " + ", ".join(f"{k} {v}" for k, v in right.items()))
    return out


if __name__ == "__main__":
    sys.exit(main())
