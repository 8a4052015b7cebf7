"""The lighting half of the extreme-scene matrix, as the README's table ("Extreme scenes: lighting").

    .venv/bin/python -P scripts study extremes_lighting [--json FILE]

Each case of the matrix (study/extremes/lighting.py, which tests/test_extremes_lighting.py
holds to check's rules; 48x48) on each shading model it applies to:
what the renderers do (render, or refuse with exit 2) and check's verdict (pass,
UNVERIFIED where float32 cannot show an error, FAIL), max |GPU - CPU float64| over the
pixels both cover with check's allowance at its widest pixel (the larger of the floor and
the bound image's largest value), the CPU reference against the value worked by hand where the frame is
one value, the coverage mismatches (all at edge pixels, or the row says so) and, where the
specular form matters, the same GPU measurement with ``specular_eval = "naive"`` (the seed's
pow(R.V, n), the "before"), still against the stable float64 reference.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from study.extremes import lighting as matrix

LETTER = {"phong": "P", "gouraud": "G", "flat": "F"}


def cell(values: list[str]) -> str:
    return " / ".join(values) if len(set(values)) > 1 else values[0]


def _naive_mark(verdict: str) -> str:
    """What the "before" column adds to a naive GPU measurement: " fails", " unverified", or nothing."""
    return {"FAIL": " fails", "UNVERIFIED": " unverified"}.get(verdict, "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the measurements here")
    args = parser.parse_args(argv)
    rows: list[bool] = []
    records = []
    print("| case | renderers | max abs GPU - CPU | bound | CPU vs hand | coverage mismatches "
          "| naive GPU - CPU (before) |")
    print("|---|---|---|---|---|---|---|")
    for case in matrix.CASES:
        models = "/".join(LETTER[m] for m in case.models)
        if case.refused is not None:
            with tempfile.TemporaryDirectory() as folder:
                runs = {m: matrix.refusal(case, m, Path(folder)) for m in case.models}
            first = next(iter(runs.values()))
            gpu_says = first["gpu"]["err"].strip().split(": ", 2)[-1]
            if case.name == "lights_max_plus_1":
                said = "; ".join(f"{LETTER[m]} {len(case.scene(m)['lights']['points'])}" for m in case.models)
                what = (f"GPU refused, exit 2, nothing compiled ({said} lights): \"{gpu_says}\"; "
                        f"CPU renders (exit {first['cpu']['code']})")
            else:
                what = f"both refused, exit {first['gpu']['code']}: \"{gpu_says}\""
            records.append({"case": case.name, "refused": {m: r for m, r in runs.items()}})
            rows.append(all(r["gpu"]["code"] == 2 and r["gpu"]["compiled"] == 0 and not r["gpu"]["written"]
                            for r in runs.values()))
            print(f"| {case.name}: {case.what} | {what} | - | - | - | - | - |", flush=True)
            continue
        ms = {m: matrix.measure(case, m) for m in case.models}
        naive = {m: matrix.measure(case, m, "naive") for m in case.models} if case.naive else {}
        records.append({"case": case.name, "measured": {m: vars(x) for m, x in ms.items()},
                        "naive": {m: vars(x) for m, x in naive.items()}})
        # UNVERIFIED is check's verdict where float32 cannot show an error: not a failure of the case
        ok = all(x.verdict != "FAIL" and x.nonfinite == 0 and x.off_edge_mismatch == 0 for x in ms.values())
        hand_vals = [f"{ms[m].vs_expected:.1e} ({ms[m].expected_tol:.0e})" if ms[m].vs_expected is not None else "-"
                     for m in case.models]
        mism = [f"{x.coverage_mismatch}" + (f" ({x.off_edge_mismatch} off edges)" if x.off_edge_mismatch else "")
                for x in ms.values()]
        lights = ""
        if case.name == "lights_max":
            counts = ", ".join(f"{LETTER[m]} {len(case.scene(m)['lights']['points'])}" for m in case.models)
            lights = f" ({counts})"
        verdicts = cell([x.verdict for x in ms.values()])
        what = f"{models} render{lights}, " + (("finite, pass" if verdicts == "PASS" else f"finite, {verdicts}")
                                                 if ok else "FAIL")
        naive_cell = cell([f"{naive[m].max_abs:.1e}" + _naive_mark(naive[m].verdict) for m in case.models]) \
            if naive else "-"
        print(f"| {case.name}: {case.what} | {what} | {cell([f'{x.max_abs:.1e}' for x in ms.values()])} "
              f"| {cell([f'{x.bound:.1e}' for x in ms.values()])} | {cell(hand_vals)} | {cell(mism)} | {naive_cell} |",
              flush=True)
        rows.append(ok)
    if args.json:
        args.json.write_text(json.dumps(records, indent=1, default=str))
    return 0 if all(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
