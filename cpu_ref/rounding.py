"""The GLSL precision rules as building blocks: how far float32 may move each step of a shader.

A GLSL-conformant GPU computes in float32 under the GLSL 4.x "Range and
Precision" rules: + - * correctly rounded, inversesqrt 2 ULP, a/b 2.5 ULP,
log2 an absolute 2^-21 inside [0.5, 2] (3 ULP outside), exp2 (3 + 2|x|) ULP,
pow(x, y) inherited from exp2(y * log2(x)).  The analysis is first order and
worst case (errors add linearly, as the CTS's interval checks do), in units of
u = 2^-24 (``U`` of :mod:`phongref.cpu_ref.float32`), the relative error of one
correct rounding (1 ULP <= 2u relative).

Two kinds of blocks live here:

- the constants of the frame-level bound (:mod:`phongref.validate.bounds`),
  one number per scene, and :func:`specular_bound`;
- per point functions, which the CPU reference's lighting kernel
  (:mod:`phongref.cpu_ref.lighting`) calls per pixel or vertex and a user
  model's twin may call in its ``Program.bound`` over numpy arrays: they are
  written with arithmetic and numpy ufuncs only, so that they work on scalars
  and arrays alike and compile in numba.  Each returns an *absolute* error.

The frame-level constants
-------------------------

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
8-bit step relative), at Ip = 1 the absolute part is 5e-6.  Where n *
SPECULAR_BASE approaches 1 (n ~ 1e5 for R.V) the relative part passes
anything: the naive float32 ``pow(R.V, n)`` cannot resolve such exponents.

The stable form (``specular_eval = "stable"``, the default: 1 - R.V as
|R - V|^2 / 2, the power as exp(n log(1 - d))) has no exponent amplification:
its specular factor is within B(n) ~ 1.0e-6 sqrt(n) of the exact one, an
absolute bound (:func:`specular_bound`, derived from the same rules).  Then
the relative part keeps only interpolation, exp's constant, the products and
the sum, u * (10 + 6 + 4 + L), and the specular's whole error goes into the
absolute part:

    scale_threshold_c = sum_i Ip_i,c * (|Kd_c| * DOT + |Ks_c| * B(n))

The per point blocks
--------------------

They count what the frame-level constants leave out: the magnitudes.  A
point P carries an absolute error proportional to |P| (its transform, its
interpolation), so the direction normalize(light - P) carries that error
divided by |light - P|: a model 300 units from the origin lit from 0.05 above
its surface has directions good to 1e-2, not to 1e-6.  And a power's error is
taken over the interval its base may lie in, (s + e)^n - s^n, which is the
exponent's amplification n e s^(n-1) where that is small and saturates at the
power's own range where it is not (the specular term only: ambient and
diffuse have no exponent).  Used by the lighting kernel per point, they make
the bound image of ``render_with_geometry(..., bound=True)``.

A twin's example, Cook-Torrance's Beckmann distribution D = exp(-t^2 / m^2)
/ (pi m^2 c^4), t^2 = (1 - c^2) / c^2, c = N.H: with ``e = dot_unit(c,
normal(...), halfway(...))`` the error of c, D's relative error is about
2 e (1 + t^2) / (m^2 c) + 4 e / c (the 1/m^2 amplification of a rough
exponent), so its ``bound`` returns ``Ip * Ks * F G / (4 N.L N.V) * D *
that``, plus the sum's rounding (:func:`sum_rounding`).
"""

from __future__ import annotations

import math

import numpy as np

from ..runtime.jit_cache import numba  # numba, once a block is first called
from .float32 import U

SQRT3 = math.sqrt(3.0)

# --- the frame-level constants (phongref.validate.bounds) ---------------------------------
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

# --- the per point constants ---------------------------------------------------------------
# A float64 value (a uniform, a vertex attribute) rounded to float32: 1u relative.
ROUNDED = U
# A point or a normal through a 4x4 or 3x3 matrix: three products and three sums, relative
# to its magnitude (the matrix's own rounding to float32 included).
TRANSFORM = 4 * U + ROUNDED
# normalize(v) of a vector v known exactly, relative per component (so also in norm, for a
# unit result): the difference that formed v 1u, the division by v's largest component
# (lighting.glsl's scaling) 2.5 ULP = 5u, dot(v, v) 3u halved by the root, inversesqrt 2 ULP
# = 4u, the product 1u.
NORMALIZE = 1 * U + 5 * U + 1.5 * U + 4 * U + 1 * U
# An interpolated attribute per pixel, relative to its magnitude: a rasterizer's plane
# equations for a/w and 1/w evaluated from the window's or a tile's origin, where they may be
# larger than at the pixel (llvmpipe measured 25u on a constant attribute), more than the
# frame-level INTERPOLATED's 10u of weights normalized at the pixel.
PLANE = 32 * U
# A vertex's world position, absolute per component: TRANSFORM times its largest component.
VERTEX_POSITION = TRANSFORM
# A vertex's world normal normalize(u_normal_matrix * in_normal), in norm: its input and the
# product's rounding (sqrt(3) components), then normalize's own.
VERTEX_NORMAL = NORMALIZE + SQRT3 * TRANSFORM
# A vertex's window position (gl_Position, the divide by w, the viewport), absolute in pixels
# relative to the viewport's larger side: the clip transform 5u, the division 5u, the viewport's
# scale and offset 2u.  The attributes a fragment gets are those of a point that far off, and
# a triangle's three corners move independently: twice it, times the value's gradient.
WINDOW_POSITION = 12 * U
# The smallest distance a block divides by: below it every direction is unknown anyway.
_NEAR_ZERO = 1e-300
_BELOW_ONE = 1.0 - 2.0**-53  # log1p(-d) stays finite; the clamp makes d >= 1 give 0
_LN2 = math.log(2.0)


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


@numba.njit(cache=True)
def attribute(magnitude, relative=VERTEX_POSITION + PLANE):
    """Absolute error per component of a point of largest component ``magnitude``:
    ``relative`` times it (default: a vertex position, then interpolated)."""
    return relative * magnitude


@numba.njit(cache=True)
def direction(error_a, error_b, distance):
    """Error (in norm) of the unit vector normalize(a - b).

    error_a, error_b : absolute error per component of a and b, at their own
                       magnitudes (:func:`attribute`, or ROUNDED times a
                       uniform's largest component)
    distance         : |a - b|

    The inputs' errors move a - b by at most sqrt(3) (error_a + error_b) in
    norm, which turns the direction by that over |a - b|; normalize adds its
    own rounding.  At most 2 (two unit vectors differ by no more).
    """
    return np.minimum(NORMALIZE + SQRT3 * (error_a + error_b) / np.maximum(distance, _NEAR_ZERO), 2.0)


@numba.njit(cache=True)
def normal(error, length):
    """Error (in norm) of normalize(v) for a vector v of ``length`` with an absolute error
    ``error`` in norm (an interpolated normal, shortened by the interpolation).  At most 2."""
    return np.minimum(NORMALIZE + error / np.maximum(length, _NEAR_ZERO), 2.0)


@numba.njit(cache=True)
def dot(error_a, error_b):
    """Absolute error of the dot of two unit vectors with errors (in norm) error_a and error_b:
    each moves it by at most its error, the products and sums by 3u."""
    return error_a + error_b + 3 * U


@numba.njit(cache=True)
def dot_unit(cosine, error_a, error_b):
    """Absolute error of the dot of two *normalized* vectors at angle arccos(``cosine``), with
    errors (in norm) error_a and error_b: an error along a vector changes only its length,
    which normalize holds to NORMALIZE, so it moves the dot by that times |cosine|; an error
    across it moves the dot by sin(angle) times itself.  Near cosine 1 (a highlight's peak,
    a light along the normal) this is far below :func:`dot`'s; at the terminator the same."""
    sine = np.sqrt(np.maximum(1.0 - cosine * cosine, 0.0))
    return np.minimum(np.abs(cosine) * 2 * NORMALIZE + sine * (error_a + error_b), error_a + error_b) + 3 * U


@numba.njit(cache=True)
def reflect(error_dot, error_N, error_L):
    """Error (in norm) of R = 2 (N.L) N - L from those of N.L, N and L; its products and
    difference round at |2 (N.L) N| + |L| <= 3: 6u."""
    return 2 * error_dot + 2 * error_N + error_L + 6 * U


@numba.njit(cache=True)
def halfway(error_L, error_V, length):
    """Error (in norm) of Blinn's H = normalize(L + V), ``length`` = |L + V|."""
    return np.minimum(NORMALIZE + (error_L + error_V + 2 * U) / np.maximum(length, _NEAR_ZERO), 2.0)


@numba.njit(cache=True)
def half_square(length, error):
    """Absolute error of d = |D|^2 / 2 (1 - R.V, 1 - N.H in the stable form) from D's
    ``length`` and its error in norm; dot(D, D) rounds by 3u of |D|^2."""
    return length * error + 0.5 * error * error + 1.5 * U * length * length


@numba.njit(cache=True)
def _pow(base, n):
    """base^n for base > 0, 0 for base <= 0 (the GLSL's clamp: pow(0, n) is 0, n = 0 too)."""
    return np.exp(n * np.log(np.maximum(base, _NEAR_ZERO))) * np.sign(np.maximum(base, 0.0))


@numba.njit(cache=True)
def _one_minus_pow(d, n):
    """(1 - d)^n for d < 1, 0 for d >= 1 (the stable form's clamp), without forming 1 - d."""
    return np.exp(n * np.log1p(-np.minimum(d, _BELOW_ONE))) * np.sign(np.maximum(1.0 - d, 0.0))


@numba.njit(cache=True)
def _exponent_times(base, p, n):
    """|n log2(base)| times p = base^n: the exponent x times 2^x."""
    return np.abs(n * np.log2(np.maximum(base, _NEAR_ZERO))) * p


@numba.njit(cache=True)
def _log1m_times(d, p, n):
    """|n log(1 - d)| times p = (1 - d)^n: the exponent x times e^x."""
    return np.abs(n * np.log1p(-np.minimum(d, _BELOW_ONE))) * p


@numba.njit(cache=True)
def power(s, error, n):
    """Bound on |pow(s', n) - s^n| over |s' - s| <= ``error`` (the naive form, exp2(n log2 s')),
    and pow's own rounding.

    The interval's ends give the exponent's amplification exactly (n e s^(n-1) where that is
    small, the power's whole range where it is not; s' above 1 grows as (1 + e)^n).  Its own
    rounding: log2's absolute 2^-21 times n and its 3 ULP relative, n's rounding, the product
    and exp2's (3 + 2|x|) ULP, x = n log2 s', relative to the power.
    """
    lo, hi = np.maximum(s - error, 0.0), s + error
    f, f_lo, f_hi = _pow(s, n), _pow(lo, n), _pow(hi, n)
    spread = np.maximum(f_hi - f, f - f_lo)
    # |x| 2^x at the interval's ends and its middle (largest 1 / (e ln 2) at x = -1/ln 2)
    growing = np.maximum(np.maximum(_exponent_times(hi, f_hi, n), _exponent_times(lo, f_lo, n)),
                         _exponent_times(s, f, n))
    return spread + f_hi * (_LN2 * n * LOG2_ABSOLUTE + 6 * U) + (4 + 8 * _LN2) * U * growing


@numba.njit(cache=True)
def power_stable(d, error, n):
    """Bound on |exp(n log1m(d')) - (1 - d)^n| over |d' - d| <= ``error`` (the stable form), and
    its own rounding: log1m's 8 ULP and n's rounding, the product, exp's (3 + 2|x|) ULP,
    x = n log(1 - d'), relative to the power (so about 22u |x| e^x <= 22u / e at most)."""
    lo, hi = np.maximum(d - error, 0.0), d + error
    f, f_lo, f_hi = _one_minus_pow(d, n), _one_minus_pow(lo, n), _one_minus_pow(hi, n)
    spread = np.maximum(f_lo - f, f - f_hi)
    growing = np.maximum(np.maximum(_log1m_times(hi, f_hi, n), _log1m_times(lo, f_lo, n)),
                         _log1m_times(d, f, n))
    return spread + 6 * U * f_lo + 22 * U * growing


@numba.njit(cache=True)
def sum_rounding(magnitude, terms):
    """Absolute error of a sum of ``terms`` products of rounded uniforms, of total
    ``magnitude`` (the sum of the terms' absolute values): the uniforms' rounding
    (three per product), the products and the sums."""
    return (3 * ROUNDED + PRODUCTS + terms * U) * magnitude


def window_shift(value: np.ndarray, owner: np.ndarray, size: int) -> np.ndarray:
    """Bound (H, W, C) on what the float32 rounding of the vertices' window positions can do to
    interpolated values: the value's gradient (the largest difference to a neighbour pixel of
    the same model, along x and along y) times ``2 * WINDOW_POSITION * size`` pixels.

    value : (H, W, C) float    the frame's values (0 where ``owner`` < 0)
    owner : (H, W) int         the model each pixel shows, -1 on the background
    size : int                 the viewport's larger side, pixels

    Plain numpy, not a kernel: it runs once per bound frame.
    """
    value = np.asarray(value, np.float64)
    gradient = np.zeros(value.shape)
    for axis in (0, 1):
        steepest = np.zeros(value.shape)
        n = value.shape[axis]
        for a, b in ((slice(1, n), slice(0, n - 1)), (slice(0, n - 1), slice(1, n))):
            here, there = [slice(None)] * 2, [slice(None)] * 2
            here[axis], there[axis] = a, b
            here, there = tuple(here), tuple(there)
            same = (owner[here] == owner[there]) & (owner[here] >= 0)
            difference = np.abs(value[here] - value[there]) * same[..., None]
            steepest[here] = np.maximum(steepest[here], difference)
        gradient += steepest
    return gradient * (2 * WINDOW_POSITION * size)
