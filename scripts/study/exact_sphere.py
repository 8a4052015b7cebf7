"""Meshes against the exact surface they approximate: the README's "Accuracy against exact surfaces".

The seed's lighting (light at (0, 0, 20)) on icosphere:0 to 7 and the
dodecahedron, each shading model, on the CPU reference in float64, against
``cpu_ref.analytic``'s exact sphere: RMS and max |difference| over the pixels
both cover, and the silhouette mismatches (covered by one and not the other)
counted apart.

    .venv/bin/python -P scripts study exact_sphere [--size 257] [--n 100] [--json FILE]

``--json FILE`` also writes the table's numbers, with the benchmarks' header
(the machine and its load): the documentation's tables are generated from it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import phongref
from phongref.cpu_ref import pipeline
from phongref.cpu_ref.analytic import Sphere, render_exact
from study.record import Record

MODELS = ("phong", "gouraud", "flat")


def _scene(mesh: str, size: int, n: float, model: str = "phong"):
    return phongref.load_scene({"image": {"width": size, "height": size}, "model": {"mesh": mesh},
                                "material": {"n": n}, "shading": {"model": model}})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=257)
    parser.add_argument("--n", type=float, default=100.0)
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the numbers here, with the machine")
    args = parser.parse_args()
    record = Record("exact_sphere", args, args.json)
    records = []
    exact = render_exact(pipeline.prepare(_scene("icosphere:0", args.size, args.n)), Sphere())
    print(f"n = {args.n:g}, {args.size}x{args.size}, {int(exact.covered.sum())} pixels on the exact sphere")
    print("| mesh | triangles | " + " | ".join(f"{m} RMS (max)" for m in MODELS) + " | silhouette mismatches |")
    print("|---|---|" + "---|" * len(MODELS) + "---|")
    for mesh in [f"icosphere:{k}" for k in range(8)] + ["dodecahedron"]:
        cells, errors = [], {}
        for model in MODELS:
            image = phongref.render(_scene(mesh, args.size, args.n, model), "cpu")
            both = image.coverage & exact.covered
            diff = np.abs(image.rgba[..., :3][both].astype(np.float64) - exact.rgb[both][:, :1])
            errors[model] = {"rms": float(np.sqrt(np.mean(diff ** 2))), "max": float(diff.max())}
            cells.append(f"{errors[model]['rms']:.2e} ({errors[model]['max']:.2e})")
        mismatch = int(np.sum(image.coverage != exact.covered))
        triangles = int(np.sum(np.diff(phongref.load_scene({"model": {"mesh": mesh}}).models[0].mesh.offsets) - 2))
        print(f"| {mesh} | {triangles} | " + " | ".join(cells) + f" | {mismatch} |")
        records.append({"mesh": mesh, "triangles": triangles, **errors, "silhouette": mismatch})
    record.write({"size": args.size, "n": args.n, "exact_pixels": int(exact.covered.sum()), "records": records}, None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
