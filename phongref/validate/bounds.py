"""The frame-level float32 allowance: one number per scene and channel, from float32 rounding.

A pixel and channel fails when

    |GPU - CPU| > max(threshold, scale_threshold + relative_threshold * |CPU|)

``threshold`` is the absolute floor (1e-3); the two other parts bound what
float32 rounding in the GPU's lighting equation can do to a value the CPU
computes in float64, the worst case over the scene's lights, models and
terms.  Their derivation, and the GLSL precision rules it rests on, live with
the constants in :mod:`phongref.cpu_ref.rounding`, which also holds the per
point blocks the CPU reference's per-pixel bound image is made of
(``render_with_geometry(..., bound=True)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from phongref.cpu_ref.float32 import U  # one correct rounding, relative
from phongref.cpu_ref.rounding import (DOT, EXP2_CONSTANT, EXP2_GROWING, INTERPOLATED, LOG2_ABSOLUTE, PRODUCTS,
                                       SPECULAR_BASE, specular_bound)
from phongref.cpu_ref.scene import Scene, rgb


@dataclass(frozen=True)
class Bounds:
    """The derived parts of a scene's threshold."""

    relative: float  # times |CPU value| of the pixel and channel
    scale: tuple[float, float, float]  # absolute, per channel (R, G, B), from the lights' intensities


def derived(scene: Scene) -> Bounds:
    """The float32 rounding bound of the scene's lighting equation (see the module text)."""
    lights = scene.lights.points
    materials = [scene.material_of(m) for m in scene.models] or [scene.material]
    n = max(float(m.n) for m in materials)
    relative = INTERPOLATED + EXP2_CONSTANT + PRODUCTS + len(lights) * U
    if scene.shading.specular_eval == "naive":
        base = SPECULAR_BASE[scene.shading.specular]
        relative += n * (base + LOG2_ABSOLUTE * math.log(2))  # the exponent's amplification
        specular = base + EXP2_GROWING
    else:
        specular = float(specular_bound(n))  # absolute, on the specular factor
    kd = [max(abs(rgb(m.kd)[c]) for m in materials) for c in range(3)]
    ks = [max(abs(rgb(m.ks)[c]) for m in materials) for c in range(3)]
    scale = tuple(float(sum(abs(rgb(p.ip)[c]) for p in lights) * (kd[c] * DOT + ks[c] * specular))
                  for c in range(3))
    return Bounds(relative=float(relative), scale=scale)
