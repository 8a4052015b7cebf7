"""The numerical-stability table in the README: the zoomed highlight, stable against naive specular.

    .venv/bin/python -P scripts study stability [--size N] [--json FILE]

The seed's scene zoomed onto its highlight (fov 0.016 degrees, the view axis
through the peak, where R = V) at n = 1e4, 1e6 and 1e8: for each
``specular_eval``, the GPU (float32) and the CPU reference in float32 against
the CPU reference in float64 with the stable form, max |difference| over
covered pixels and the count of non-finite pixels, beside the bound
``specular_bound(n)`` of cpu_ref/rounding.py.  One point of the highlight is
also evaluated with mpmath (50 digits) to show that the float64 reference is
right there: the float64 equation against it, both forms.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import phongref
from phongref.cpu_ref.lighting import LightingUniforms, intensity
from phongref.cpu_ref.rounding import specular_bound

EXPONENTS = (1e4, 1e6, 1e8)


def zoomed_highlight(n: float, specular_eval: str, size: int) -> dict:
    """The scene: the seed's defaults, fov 0.016 degrees (the peak is on the view axis), exponent n."""
    return {"image": {"width": size, "height": size}, "camera": {"fov": 0.016}, "material": {"n": n},
            "shading": {"specular_eval": specular_eval}}


def mp_intensity(P, N, eye, light, ka, kd, ks, n, ia=1.0, ip=1.0, digits=50):
    """The equation at one point in mpmath, `digits` significant digits (R.V form)."""
    import mpmath
    mpmath.mp.dps = digits
    P, N, eye, light = ([mpmath.mpf(float(c)) for c in v] for v in (P, N, eye, light))
    unit = lambda v: [c / mpmath.sqrt(sum(x * x for x in v)) for c in v]  # noqa: E731
    N = unit(N)
    V = unit([e - p for e, p in zip(eye, P)])
    L = unit([q - p for q, p in zip(light, P)])
    NdotL = sum(a * b for a, b in zip(N, L))
    R = [2 * NdotL * a - b for a, b in zip(N, L)]
    RdotV = sum(a * b for a, b in zip(R, V))
    spec = RdotV ** mpmath.mpf(n) if RdotV > 0 else mpmath.mpf(0)
    return ia * ka + (ip * (kd * NdotL + ks * spec) if NdotL > 0 else 0)


def mp_point(n: float) -> dict:
    """A point 2e-5 off the peak (mid-highlight at n = 1e8), float64 stable and naive against mpmath."""
    P = np.array([[2e-5, 1e-5, 0.7946544722917661]])  # on the dodecahedron's front face, near the axis
    N = P / np.linalg.norm(P)  # Phong's interpolated normal there: the vertex normals are unit positions
    scene = phongref.load_scene({"material": {"n": n}})
    exact = mp_intensity(P[0], N[0], (0.0, 0.0, 6.0), (0.0, 0.0, 20.0), 0.2, 0.5, 0.5, n)
    out = {"n": n, "mpmath": float(exact)}
    for ev in ("stable", "naive"):
        u = LightingUniforms.from_scene(scene.with_overrides(shading={"specular_eval": ev}), np.array([0.0, 0.0, 6.0]))
        out[ev] = float(intensity(P, N, u)[0, 0]) - float(exact)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--json", help="also write the numbers here")
    args = parser.parse_args()
    rows = []
    print(f"zoomed highlight, {args.size}x{args.size}, fov 0.016 deg; max |X - CPU float64 stable| on covered pixels "
          "(non-finite pixels in brackets when not 0)\n")
    print("| n | eval | GPU float32 | CPU float32 | CPU float64 | bound |")
    print("|---|---|---|---|---|---|")
    for n in EXPONENTS:
        ref = phongref.render(zoomed_highlight(n, "stable", args.size), "cpu")
        covered = ref.coverage
        for ev in ("naive", "stable"):
            scene = zoomed_highlight(n, ev, args.size)
            cells = {}
            for name, image in (("gpu", phongref.render(scene, "gpu")),
                                ("cpu32", phongref.render(scene, "cpu", precision="float32")),
                                ("cpu64", phongref.render(scene, "cpu"))):
                rgb = image.rgba[..., :3][covered].astype(np.float64)
                bad = int((~np.isfinite(rgb)).any(axis=1).sum())
                with np.errstate(invalid="ignore"):
                    diff = np.abs(rgb - ref.rgba[..., :3][covered])
                cells[name] = (float(np.nanmax(np.where(np.isfinite(diff), diff, np.inf))), bad)
            bound = 0.5 * specular_bound(n)  # Ks Ip = 0.5
            rows.append({"n": n, "eval": ev, "bound": bound, **{k: {"max_abs": v[0], "nonfinite": v[1]} for k, v in cells.items()}})
            fmt = lambda c: f"{c[0]:.1e}" + (f" [{c[1]}]" if c[1] else "")  # noqa: E731
            print(f"| {n:.0e} | {ev} | {fmt(cells['gpu'])} | {fmt(cells['cpu32'])} | {fmt(cells['cpu64'])} | {bound:.1e} |")
    print("\none point against mpmath (50 digits), float64 equation - mpmath:\n")
    points = [mp_point(n) for n in EXPONENTS]
    for p in points:
        print(f"n = {p['n']:.0e}: I = {p['mpmath']:.15f}; stable {p['stable']:+.1e}, naive {p['naive']:+.1e}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "mpmath": points}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
