"""Extreme scenes, the geometry half: the table of README "Extreme scenes: geometry".

For each case of the matrix (study/extremes/geometry.py, which
tests/test_extremes_geometry.py holds to check's rules) and each shading model: what
the renderers do, max |GPU - CPU float64| over the pixels both cover,
coverage mismatches (all at edge pixels when the case passes) and check's
derived bound; then the refused scenes.  "Before" is the same case with this
project's extreme-scene measures off where they can be turned off: the seed's
specular form, standard depth, absolute coordinates, and no float32 refusal.

    .venv/bin/python -P scripts study extremes_geometry
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

import phongref
from phongref.runtime.errors import InputError
from study.extremes import geometry as cases
from study.unchecked import refusals_off

# The coplanar case's fix (depth as z0 + b1 (z1 - z0) + b2 (z2 - z0)) cannot be
# turned off; its "before" was measured on the code it replaced.
COPLANAR_BEFORE = "CPU: the later square won 34 px (depth as b0 z0 + b1 z1 + b2 z2)"


def before(scene):
    """The scene with the seed's specular form, standard depth and absolute coordinates."""
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, depth="standard", relative=False),
                               shading=dataclasses.replace(scene.shading, specular_eval="naive"))


def _before_cell(scenes) -> str:
    cells, mism = [], 0
    with refusals_off():
        for scene in scenes:
            m = cases.measure(before(scene))
            cells.append(f"{m.result.max_abs:.1e}" + ("" if m.result.passed else " fails"))
            mism += m.result.coverage_mismatch
    return " / ".join(cells) + f" [{mism}]"


def _md(text):
    """Text for a Markdown table cell."""
    return text.replace("|", "\\|")


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    print("| case | size | renderers | max abs GPU - CPU, Phong / Gouraud / flat | coverage mismatches (at edges) "
          "| bound | before: max abs [coverage mismatches] |")
    print("|---|---|---|---|---|---|---|")
    for case in cases.CASES:
        maxes, mism, edge, does, rules = [], 0, 0, set(), set()
        for shading in case.shadings:
            m = cases.measure(case.build(shading))
            finite = all(np.isfinite(x.rgba).all() for x in (m.gpu, m.cpu))
            does.add(("agree" if m.result.passed else "DISAGREE") + ("" if finite else ", NON-FINITE"))
            maxes.append(f"{m.result.max_abs:.1e}")
            mism += m.result.coverage_mismatch
            edge += m.edge_mismatches
            rules.add(m.bound)
        size = f"{m.cpu.width}x{m.cpu.height}"
        was = COPLANAR_BEFORE if case.name.startswith("coplanar") else _before_cell(
            [case.build(shading) for shading in case.shadings])
        print(f"| {case.name} | {size} | {', '.join(sorted(does))} | {' / '.join(maxes)} | {mism} ({edge}) | "
              f"{_md('; '.join(sorted(rules)))} | {was} |")
    narrow = phongref.load_scene(cases.scene_doc(128, 128))
    narrow = dataclasses.replace(narrow, camera=dataclasses.replace(narrow.camera, fov=1e-6))
    refused = [("fov 1e-6", "128x128", lambda: cases.load(cases.scene_doc(128, 128, camera={"fov": 1e-6}), "phong"),
                narrow),
               ("near/far 1e-7, standard", "48x48",
                lambda: cases.load(cases.scene_doc(camera={"near": 1e-6, "far": 10.0}), "phong"), None),
               ("model at 1e8, absolute", "48x48", lambda: cases.far_scene(1e8, False)("phong"), None)]
    for name, size, build, unchecked in refused:
        try:
            scene = build()
            phongref.render(scene, "gpu")
            does = "rendered (not refused!)"
        except InputError as exc:
            does = f"refused, exit 2: {_md(str(exc).split(': ', 1)[1])}"
        print(f"| {name} (phong) | {size} | {does} | - | - | - | {_before_cell([unchecked or build()])} |")
    maxes = []
    for shading in cases.SHADINGS:
        scene = cases.long_spans(shading)
        d = phongref.render(scene, "cpu", precision="float32")
        i = phongref.render(scene, "cpu", precision="float32", evaluation="incremental")
        diff = np.abs(i.rgba.astype(np.float64) - d.rgba).max()
        maxes.append(f"{diff:.1e}")
        assert np.array_equal(i.coverage, d.coverage)
    print(f"| 8192-pixel spans, CPU float32 incremental against direct | 8192x2 | CPU only | {' / '.join(maxes)} | "
          f"0 | {8192 * 2.0 ** -24 * 1.2:.1e} (8192 u max I) | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
