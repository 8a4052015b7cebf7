"""The README's "Speed against accuracy" numbers: run ``phongref tradeoff``, then read its JSON.

    .venv/bin/python -P scripts study tradeoff [--sizes 256,512,1024] [--out DIR] [--json FILE]
    .venv/bin/python -P scripts study tradeoff --from DIR/tradeoff.json

The first form runs the whole sweep (every shading model, icosphere level 0
to 7, backend and precision, interpolation and lighting set-up at the given
sizes) into DIR/tradeoff.json and DIR/tradeoff.png (default ./tradeoff-out),
then prints the conclusions; ``--from`` prints them from a stored run (either
file).  ``--json FILE`` also writes the sweep's JSON with the benchmarks'
header (the machine, its load average at the start and the end, the GL
renderer, the options, the times): the documentation's tables are generated
from such a file.  The conclusions, per lighting set-up (exponent) and size:

- how many triangles Gouraud needs to match Phong's RMS error at each level
  (interpolated in log-log between Gouraud's levels), and its frame time
  there against Phong's, on the GPU;
- float32 against float64 (the CPU reference at both, the GPU): the largest
  relative difference of the RMS and highlight errors;
- screen-linear against perspective-correct interpolation: the ratio of
  their RMS errors per shading model and level.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from phongref import cli
from study.record import Record
from bench import harness


def _index(records):
    return {(r["lighting"], r["size"], r["interpolation"], r["model"], r["level"], r["backend"]): r for r in records}


def _settings(records):
    return sorted({(r["n"], r["lighting"], r["size"]) for r in records})


def triangles_to_match(gouraud: list[dict], target: float) -> float | None:
    """Triangles at which Gouraud's RMS error reaches ``target``, log-log between its levels; None if never."""
    points = sorted((r["triangles"], r["rms"]) for r in gouraud)
    for (t0, e0), (t1, e1) in zip(points, points[1:]):
        if e0 >= target >= e1 and e0 > e1:
            f = (math.log(e0) - math.log(target)) / (math.log(e0) - math.log(e1))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
        if e0 <= target:
            return float(t0)
    return None


def gouraud_against_phong(records, errors_from: str = "cpu-float64") -> list[str]:
    """Per exponent and size: for each Phong level, Gouraud's triangles for the same RMS error and the
    frame times (GPU, CPU float64) of Gouraud's first level that reaches it against Phong's."""
    index, lines = _index(records), []
    levels = sorted({r["level"] for r in records})
    for n, lighting, size in _settings(records):
        get = lambda model, k, b=errors_from: index.get((lighting, size, "perspective", model, k, b))  # noqa: E731
        gouraud = [get("gouraud", k) for k in levels if get("gouraud", k)]
        cells = []
        for k in levels:
            phong = get("phong", k)
            if phong is None or not gouraud:
                continue
            needed = triangles_to_match(gouraud, phong["rms"])
            if needed is None:
                cells.append(f"L{k} {phong['rms']:.1e}: not reached by L{levels[-1]}")
                continue
            at = next(g for g in sorted(gouraud, key=lambda r: r["level"]) if g["rms"] <= phong["rms"])
            times = ", ".join(f"{b} {get('gouraud', at['level'], b)['ms']:.1f} vs {get('phong', k, b)['ms']:.1f} ms"
                              for b in ("gpu", "cpu-float64") if get("gouraud", at["level"], b) and get("phong", k, b))
            cells.append(f"L{k} {phong['rms']:.1e}: x{needed / phong['triangles']:.1f} triangles "
                         f"(Gouraud L{at['level']}: {times})")
        lines.append(f"n = {n:g}, {size}x{size}:\n  " + "\n  ".join(cells))
    return lines


def float32_difference(records) -> list[str]:
    """Per exponent and size and float32 backend: the largest change of the RMS error (relative) and of
    the max error (absolute) against the CPU reference in float64 on the same mesh and model."""
    index, lines = _index(records), []
    for n, lighting, size in _settings(records):
        cells = []
        for backend in ("gpu", "cpu-float32"):
            rel, where, absolute = 0.0, "", 0.0
            for r in records:
                if (r["lighting"], r["size"], r["backend"]) != (lighting, size, backend):
                    continue
                ref = index[(lighting, size, r["interpolation"], r["model"], r["level"], "cpu-float64")]
                change = abs(r["rms"] - ref["rms"]) / ref["rms"]
                if change > rel:
                    rel, where = change, f"{r['model']} L{r['level']}, rms {ref['rms']:.1e}"
                absolute = max(absolute, abs(r["max"] - ref["max"]))
            cells.append(f"{backend}: rms {rel:.1e} relative ({where}), max {absolute:.1e} absolute")
        lines.append(f"n = {n:g}, {size}x{size}: " + "; ".join(cells))
    return lines


def screen_against_perspective(records, backend: str = "cpu-float64") -> list[str]:
    index, lines = _index(records), []
    levels = sorted({r["level"] for r in records})
    for n, lighting, size in _settings(records):
        cells = []
        for model in ("gouraud", "phong"):
            ratios = []
            for k in levels:
                p = index.get((lighting, size, "perspective", model, k, backend))
                s = index.get((lighting, size, "screen", model, k, backend))
                if p and s:
                    ratios.append(f"L{k} {s['rms'] / p['rms']:.2f}")
            cells.append(f"{model}: " + " ".join(ratios))
        lines.append(f"n = {n:g}, {size}x{size}: " + "; ".join(cells))
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256,512,1024")
    parser.add_argument("--out", type=Path, default=Path("tradeoff-out"))
    parser.add_argument("--from", dest="source", type=Path, help="read a stored run instead of measuring")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write the sweep's JSON here, with the machine, its load and the GL renderer")
    args = parser.parse_args()
    if args.json is not None and args.source is not None:
        parser.error("--json records a measured run: it does not go with --from")
    source = args.source
    if source is None:
        record = Record("tradeoff", args, args.json)
        args.out.mkdir(parents=True, exist_ok=True)
        source = args.out / "tradeoff.json"
        code = cli.main(["tradeoff", "--sizes", args.sizes, "--json", str(source),
                         "--plot", str(args.out / "tradeoff.png")])
        if code:
            return code
        if args.json is not None:
            record.write(json.loads(source.read_text()), harness.gl_renderer())
    records = json.loads(source.read_text())["records"]
    for title, lines in (("Gouraud's triangles for Phong's RMS error (perspective)", gouraud_against_phong(records)),
                         ("float32 against float64: largest relative change of the error",
                          float32_difference(records)),
                         ("screen-linear / perspective-correct RMS error", screen_against_perspective(records))):
        print(f"\n{title}")
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
