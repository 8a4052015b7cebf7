"""check's verdict on the demos and the extreme matrix: the bound's tightness, the unverifiable pixels.

    .venv/bin/python -P scripts study verdict [--size 24] [--gl egl|osmesa] [--driver llvmpipe|softpipe]
        [--json FILE]

Runs ``phongref check``'s comparison (:func:`phongref.validate.cases.run_case`:
the GPU frame on the headless GL backend, the CPU reference with its per-pixel
float32 bound image, check's rules and its default threshold) on the seed's
demos A to H with Phong, Gouraud and flat shading, and on every rendered case
of the extreme matrix (``study/extremes/lighting.py`` with each model it
applies to, ``study/extremes/geometry.py`` with each shading), every image at
most size x size (a case's own smaller size is kept).  Per case it records the
verdict, the unverifiable pixels against the covered ones and, over the pixels
both cover that are not edge pixels and whose bound is > 0, the actual
|GPU - CPU| / bound per pixel and channel (median, 99th percentile, max); then
the same over each group's pixels pooled, and over its verifiable pixels alone.  The exit status is 1 when a case
fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

import phongref
from phongref.cpu_ref.pipeline import CpuOptions
from phongref.cpu_ref.scene import Image, Shading
from phongref.seed.demos import DEMOS
from phongref.validate import cases, compare
from phongref.validate.results import CaseResult
from study import driver
from study.extremes import geometry, lighting
from study.record import Record

SHADINGS = ("phong", "gouraud", "flat")
GROUPS = ("demos", "extremes lighting", "extremes geometry")


def small(scene, size: int):
    """The scene with each image side at most ``size`` (the case's own smaller side kept)."""
    image = scene.image
    width, height = min(image.width, size), min(image.height, size)
    return dataclasses.replace(scene, image=dataclasses.replace(image, width=width, height=height))


def scenes(size: int):
    """(group, case name, shading, Scene) of every case the study runs, at most size x size."""
    for demo in DEMOS:
        for shading in SHADINGS:
            scene = demo.scene("phong", (size, size))
            yield "demos", demo.label, shading, dataclasses.replace(scene, shading=Shading(model=shading))
    for case in lighting.CASES:
        if case.refused is None:
            for model in case.models:
                yield "extremes lighting", case.name, model, small(phongref.load_scene(case.scene(model)), size)
    for case in geometry.CASES:
        for shading in case.shadings:
            yield "extremes geometry", case.name, shading, small(case.build(shading), size)


def ratios(result: CaseResult, verifiable: bool = False) -> np.ndarray:
    """|GPU - CPU| / bound per pixel and channel, over the pixels both cover off the edges whose bound is > 0
    (``verifiable``: and that are not unverifiable)."""
    bound = result.cpu.bound
    inside = result.gpu.covered & result.cpu.covered & ~result.edge
    if verifiable and result.unverified is not None:
        inside &= ~result.unverified
    diff = np.abs(np.asarray(result.gpu.rgb, np.float64) - np.asarray(result.cpu.rgb, np.float64))[inside]
    b = np.asarray(bound, np.float64)[inside]
    keep = (b > 0) & np.isfinite(diff)
    return diff[keep] / b[keep]


def summary(r: np.ndarray) -> dict:
    """median, 99th percentile and max of the ratios (None where there is none), and their count."""
    if r.size == 0:
        return {"median": None, "p99": None, "max": None, "values": 0}
    return {"median": float(np.median(r)), "p99": float(np.percentile(r, 99)), "max": float(r.max()),
            "values": int(r.size)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=24, help="the largest image side")
    driver.add_arguments(parser)
    args = parser.parse_args()
    record = Record("verdict", args, args.json)
    started = time.perf_counter()
    ctx = driver.chosen_context(args)
    options = cases.driver_options(CpuOptions(subpixel_bits=args.subpixel_bits), ctx)
    records, pooled, checked = [], {g: [] for g in GROUPS}, {g: [] for g in GROUPS}
    print("| group | case | shading | size | verdict | unverified / covered | median | 99th pct | max |")
    print("|---|---|---|---|---|---|---|---|---|")
    for group, name, shading, scene in scenes(args.size):
        result = cases.run_case(Path(f"{name}.{shading}.toml"), scene, ctx, options, None, None,
                                compare.DEFAULT_THRESHOLD)
        c = result.case.comparison
        r = ratios(result)
        pooled[group].append(r)
        checked[group].append(ratios(result, verifiable=True))
        verifiable_max = summary(checked[group][-1])["max"]
        row = {"group": group, "case": name, "shading": shading, "size": f"{scene.image.width}x{scene.image.height}",
               "verdict": c.verdict, "unverified": int(c.unverified), "covered": int(c.covered),
               "unverified_share": c.unverified / c.covered if c.covered else 0.0, **summary(r),
               "verifiable_max": verifiable_max}
        records.append(row)
        cells = " | ".join("-" if row[k] is None else f"{row[k]:.3g}" for k in ("median", "p99", "max"))
        print(f"| {group} | {name} | {shading} | {row['size']} | {c.verdict} | {c.unverified} / {c.covered} "
              f"| {cells} |", flush=True)
    groups = []
    for group in GROUPS:
        rows = [row for row in records if row["group"] == group]
        covered, unverified = sum(x["covered"] for x in rows), sum(x["unverified"] for x in rows)
        groups.append({"group": group, "cases": len(rows), "failed": sum(x["verdict"] == "FAIL" for x in rows),
                       "unverified_cases": sum(x["verdict"] == "UNVERIFIED" for x in rows),
                       "unverified": unverified, "covered": covered,
                       "unverified_share": unverified / covered if covered else 0.0,
                       **summary(np.concatenate(pooled[group])),
                       "verifiable": summary(np.concatenate(checked[group]))})
    every = np.concatenate([r for g in GROUPS for r in pooled[g]])
    verifiable = summary(np.concatenate([r for g in GROUPS for r in checked[g]]))
    print("\n| group | cases | FAIL | UNVERIFIED | unverified pixels / covered | median | 99th pct | max |")
    print("|---|---|---|---|---|---|---|---|")
    for g in groups:
        print(f"| {g['group']} | {g['cases']} | {g['failed']} | {g['unverified_cases']} | {g['unverified']} / "
              f"{g['covered']} ({100 * g['unverified_share']:.2f}%) | {g['median']:.3g} | {g['p99']:.3g} | "
              f"{g['max']:.3g} |")
    seconds = round(time.perf_counter() - started, 1)
    total = summary(every)
    print(f"\nall: |GPU - CPU| / bound median {total['median']:.3g}, 99th pct {total['p99']:.3g}, "
          f"max {total['max']:.3g} over {total['values']} values; at verifiable pixels median "
          f"{verifiable['median']:.3g}, 99th pct {verifiable['p99']:.3g}, max {verifiable['max']:.3g}; {seconds:.0f} s")
    record.write({"groups": groups, "all": total, "verifiable": verifiable, "records": records, "seconds": seconds},
                 ctx.info["GL_RENDERER"])
    return 1 if any(g["failed"] for g in groups) else 0


if __name__ == "__main__":
    sys.exit(main())
