"""The scale-aware part of ``check``'s threshold, derived from float32 rounding.

A pixel and channel fails when

    |GPU - CPU| > threshold + scale_threshold + relative_threshold * |CPU|

``threshold`` is the absolute floor (1e-3); the two other parts bound what
float32 rounding in the GPU's lighting equation can do to a value the CPU
computes in float64, from the GLSL precision rules (GLSL 4.x "Range and
Precision"): + - * correctly rounded, inversesqrt 2 ULP, a/b 2.5 ULP, log2 an
absolute 2^-21 inside [0.5, 2], exp2 (3 + 2|x|) ULP, pow(x, y) inherited from
exp2(y * log2(x)).  The analysis is first order and worst case (errors add
linearly, as the CTS's interval checks do), in units of u = 2^-24, the
relative error of one correct rounding (1 ULP <= 2u relative):

- an interpolated attribute (P, N, or Gouraud's intensity): perspective-correct
  weights b_i / w_i normalized by their sum (a division 5u, a sum 2u), three
  products and two sums (3u): ``INTERPOLATED`` = 10u relative;
- a direction, normalize(a - b): the difference 1u on an interpolated input,
  dot(x, x) 3u, inversesqrt 4u plus half the dot's 3u, the product 1u:
  ``DIRECTION`` = 10 + 1 + 1.5 + 4 + 1 = 17.5u per component;
- a dot product of two such unit vectors, N.L: 3u for its products and sums
  plus both directions' errors, an *absolute* error (relative to |N||L| = 1,
  not to N.L, which cancels towards the terminator): ``DOT`` = 3 + 2 * 17.5 = 38u;
- the specular base s: R.V with R = 2 (N.L) N - L (2 * 38 + 2 * 17.5 + 2u for
  R's products and difference, 113u, then R.V adds 3u and V's 17.5u: 133.5u),
  or Blinn's N.H with H = normalize(L + V) (17.5 + 17.5 + 1 + 6.5u for H,
  then N.H adds 3u and N's 17.5u: 63u): ``SPECULAR_BASE``, absolute;
- the power, exp2(n * log2(s)): an error e in s becomes a relative error
  n * e / s in s^n (the exponent's amplification; s is near 1 where the
  power is visible), log2's absolute 2^-21 = 8u times n becomes
  ln 2 * 8u * n, the product n * log2(s) adds ln 2 * |x| * u and exp2 itself
  (6 + 4|x|)u, x = log2(s^n).  The parts that grow with |x| are at most
  (4 + ln 2)u * |x| * 2^x <= (4 + ln 2)u / (e ln 2) of Ip * Ks, an absolute error;
- the sum Ia*Ka + sum_i Ip_i * (Kd * N.L_i + Ks * s_i^n): three products and
  a sum per light (4u) and one sum per light and the ambient term (L u); every
  term is >= 0 where it is added (lit lights only), so this is relative to the
  value itself.

Collected, for the seed's naive form (``specular_eval = "naive"``): a
relative part, on the CPU value of the pixel and channel,

    relative_threshold = u * (10 + 6 + 4 + L) + n * (SPECULAR_BASE + 8u ln 2)

(interpolation, exp2's constant, the products, the sum over L lights; then
the exponent's amplification), and an absolute part from the scene's
intensities, for the cancellations, one per channel c of R, G and B, from
that channel's own intensities and coefficients (a light bright in red
widens red's allowance only):

    scale_threshold_c = sum_i Ip_i,c * (|Kd_c| * DOT + |Ks_c| * (SPECULAR_BASE + 2.5u))

At the seed's n = 100 the relative part is 8.3e-4 (below a quarter of an
8-bit step relative), at Ip = 1 the absolute part is 5e-6: a scene lit at
Ip = 1 keeps the 1e-3 floor in effect, a scene lit at Ip = 1000 gets a
threshold about 1000 times larger where it is that bright.  Where n *
SPECULAR_BASE approaches 1 (n ~ 1e5 for R.V) the relative part passes
anything: the naive float32 ``pow(R.V, n)`` cannot resolve such exponents,
and the bound says so (:func:`derived` reports it; the summary prints it).

The stable form (``specular_eval = "stable"``, the default: 1 - R.V as
|R - V|^2 / 2, the power as exp(n log(1 - d))) has no exponent amplification:
its specular factor is within B(n) ~ 1.0e-6 sqrt(n) of the exact one, an
absolute bound (:func:`specular_bound`, derived
from the same rules).  Then the relative part keeps only interpolation,
exp's constant, the products and the sum, u * (10 + 6 + 4 + L), and the
specular's whole error goes into the absolute part:

    scale_threshold_c = sum_i Ip_i,c * (|Kd_c| * DOT + |Ks_c| * B(n))

For the seed's scene (Ks 0.5, Ip 1) at n = 100 that is 1.3e-6 relative and
6.4e-6 absolute; at n = 1e6 still 1.3e-6 relative and 5.0e-4 absolute, where
the naive bound allows 83% relative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.float32 import U  # one correct rounding, relative
from phongref.cpu_ref.scene import Scene, rgb

INTERPOLATED = 10 * U
DIRECTION = INTERPOLATED + 1 * U + 1.5 * U + 4 * U + 1 * U
DOT = 3 * U + 2 * DIRECTION
SPECULAR_BASE = {
    "phong": (2 * DOT + 2 * DIRECTION + 2 * U) + 3 * U + DIRECTION,
    "blinn": (2 * DIRECTION + 1 * U + 6.5 * U) + 3 * U + DIRECTION,
}
LOG2_ABSOLUTE = 2.0**-21  # log2 inside [0.5, 2]
EXP2_CONSTANT = 6 * U  # exp2's 3 ULP
# exp2's 2|x| ULP and the product's rounding, times 2^x, largest at x = -1/ln 2
EXP2_GROWING = (4 + math.log(2)) * U / (math.e * math.log(2))
PRODUCTS = 4 * U  # Ip * (Kd * N.L + Ks * s^n)


@dataclass(frozen=True)
class Bounds:
    """The derived parts of a scene's threshold."""

    relative: float  # times |CPU value| of the pixel and channel
    scale: tuple[float, float, float]  # absolute, per channel (R, G, B), from the lights' intensities


def specular_bound(n: float) -> float:
    """Bound on |specular_float32 - specular_exact| (the specular factor, before Ks Ip), stable form.

    From the GLSL precision rules: each component of D = R - V (or N - H)
    carries at most k = 16 u absolute error (R and V each: the float32
    inputs, the difference, the division by the largest component at 2.5 ULP,
    normalize's dot product and inversesqrt at 2 ULP: <= 8 u per unit
    component).  Then |dd| <= |D| sqrt(3) k u = sqrt(2 d) sqrt(3) k u, and with
    t = n d, spec ~ e^-t moves by e^-t n |dd| = e^-t sqrt(2 n t) sqrt(3) k u,
    at most sqrt(n) sqrt(3) k u e^-1/2 (at t = 1/2).  log1m's 8 ULP and exp's
    (3 + 2|x|) ULP add e^-t (3 + 10 t) u <= 7 u.  So

        B(n) = (sqrt(3) * 16 * e^-1/2 * sqrt(n) + 7) * u ~ 1.0e-6 sqrt(n) + 4e-7,

    which grows as sqrt(n), where the naive pow(R.V, n) grows as n: its R.V
    carries ~8 u absolute, which pow turns into a factor exp(8 u n).
    """
    k = 16.0
    return (np.sqrt(3.0) * k * np.exp(-0.5) * np.sqrt(n) + 7.0) * U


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
