"""The depth allowance: how far a conformant GPU's window depth may lie from the CPU reference's.

Both frames carry window depth in the standard convention (``Frame.depth``,
float32, 0 at near, 1 at far and on the background; a reversed buffer's z is
reported as 1 - z).  ``check`` compares it where both frames cover a pixel
(:func:`phongref.validate.compare.compare`); a pixel fails when

    |GPU z - CPU z| > bound(pixel)

and :func:`depth_bound` derives the bound from the GLSL precision rules in
units of u = 2^-24 (one correct rounding), first order and worst case as
:mod:`phongref.validate.bounds` does for colour.  The GPU computes:

1. **The vertex transform** ``gl_Position = VP (M p)`` in float32, VP, M and p
   rounded to float32 (u each), two four-term products (4u of their absolute
   terms each, the second also carrying the first's error): every clip
   coordinate k is within ``VERTEX`` = 12u of T_k = (|VP| |M| |p|)_k, the
   product of the absolute values.  Clipping against near and far makes new
   corners from two old ones (a lerp in float32, its weight from a division):
   ``CLIPPED`` x the larger of the two; a corner made on the near plane has
   w = n, so a model that crosses a depth plane gets T_max / n (its error is
   real: float32 clip coordinates of magnitude T carry u T, which the divide
   by a small w magnifies).
2. **The perspective divide** z_c / w, 2.5 ULP = 5u relative (GLSL's
   division): NDC z is off by (e_z + |z_ndc| e_w) / w + 5u |z_ndc|, with
   |z_ndc| <= 1 inside the clip volume: at most ``VERTEX`` (T_z + T_w) / w +
   5u.
3. **The viewport**: standard, z * 0.5 + 0.5 (the product exact, the sum u):
   half the NDC error plus u; reversed (glClipControl's [0, 1]): z kept as it
   is, the whole NDC error.
4. **The rasterizer's plane** z0 + b1 (z1 - z0) + b2 (z2 - z0): the corners'
   errors enter with the screen-space weights b_i (>= 0, summing to 1; an
   edge fragment's, extrapolated within the edge margin, sum to barely more),
   so at most the largest corner's; the plane's own arithmetic (the two
   differences, the weights from the edge functions over the area at 3u, two
   products and two sums) adds at most 16u of the largest corner depth, <= 1:
   ``PLANE`` = 16u absolute.
5. **The buffer and the read-back**: the 32-bit float depth buffer rounds the
   value (u |z_buffer|); a reversed buffer is reported as 1 - z in float32 (u
   |z|); the CPU reference rounds its float64 depth to float32 once (u |z|):
   ``RESOLUTION``, the depth buffer's own resolution at that depth.

So, per pixel, with K = max over the model's corners of (T_z + T_w) / w (the
corners' own magnitudes over their own w: a unit model 5 away gives K ~ 4)::

    standard:  bound = 0.5 (12u CLIPPED K + 5u) + u + 16u + u (2 |z| + |z_buffer|)
    reversed:  bound =      12u CLIPPED K + 5u      + 16u + u (2 |z| + |z_buffer|)

K is the frame's largest (every model's corners), not the pixel's own: the
rasterizer's weights of an edge fragment or a clipped corner are not known
from the frame.  At the seed's scene the bound is 3.2e-6 (54u) on every
pixel; the measured |GPU z - CPU z| on llvmpipe is in the README's depth
section.  Without a scene (:data:`SCENE_FREE_K`) K is taken as 16, a model at
least its own size in front of the eye and inside the depth range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.float32 import U

VERTEX = 12 * U  # per clip coordinate, of its absolute terms' product (step 1)
CLIPPED = 2.0  # a corner the clipper made: a lerp of two corners' errors, its weight's rounding
DIVIDE = 5 * U  # z_c / w at 2.5 ULP
VIEWPORT = 1 * U  # standard: the sum in z * 0.5 + 0.5
PLANE = 16 * U  # the plane's arithmetic, of its largest corner depth (<= 1)
RESOLUTION = 1 * U  # per rounding to float32 of a depth of that magnitude
# K for comparisons with no scene to derive it from: a model at least its own size in
# front of the eye, inside the depth range ((T_z + T_w) / w <= 2 (sqrt(3) * 2 + 1) ~ 9, doubled).
SCENE_FREE_K = 16.0
# The corners' window x, y error (px) for comparisons with no scene: 1e-3 px, ~10x what
# float32 gives a 1024-px frame's corners at K = 16.
SCENE_FREE_XY = 1e-3


@dataclass(frozen=True)
class CornerErrors:
    """What float32 can do to the corners of a frame's primitives (the module text's steps 1-3).

    k : float    the largest (T_z + T_w) / w over the corners
    xy : float   the largest error of a corner's window x or y, in pixels
    """

    k: float
    xy: float


def corner_errors(prepared) -> CornerErrors:
    """:class:`CornerErrors` over every model's corners; a model whose corners are not all
    within the depth range (clipped against near or far) has corners made at w >= n."""
    k, xy = 0.0, 0.0
    for model in prepared.models:
        t = model.transforms
        mvp = t.view_projection @ t.model
        p = np.asarray(model.mesh.positions, np.float64)
        clip = p @ mvp[:, :3].T + mvp[:, 3]  # (V, 4)
        world = np.abs(p) @ np.abs(t.model[:3, :3]).T + np.abs(t.model[:3, 3])  # |M| |p~|, p~ = (p, 1)
        T = world @ np.abs(t.view_projection[:, :3]).T + np.abs(t.view_projection[:, 3])  # |VP| |M| |p~|
        w = clip[:, 3]
        inside = (w >= t.near) & (w <= t.far)
        if not inside.all():
            w = np.where(inside, w, t.near)  # the corners made on the near plane have w = n
            T = np.where(inside[:, None], T, T.max(axis=0))  # of magnitude up to the largest corner's
        half = np.array([t.width / 2.0, t.height / 2.0])
        ndc = np.abs(clip[:, :2]) / w[:, None]
        window_xy = half * (VERTEX * (T[:, :2] + ndc * T[:, 3:4]) / w[:, None] + DIVIDE * ndc) \
            + 2 * U * half * (ndc + 1.0)  # + 1, * W / 2
        k = max(k, float(np.max((T[:, 2] + T[:, 3]) / w)))
        xy = max(xy, float(np.max(window_xy)))
    return CornerErrors(CLIPPED * k, CLIPPED * xy)


def depth_gradient(geometry, prim_id: np.ndarray) -> np.ndarray:
    """(H, W) float32, row 0 at the top: |dz/dx| + |dz/dy| (window depth per pixel) of the
    primitive the CPU reference drew at each pixel (the plane of its first triangle, as the
    rasterizer's depth plane), 0 where none; ``prim_id`` is the rasterizer's (window rows)."""
    win, prims = np.asarray(geometry.win, np.float64), geometry.primitives
    first = prims.indices[prims.offsets[:-1, None] + np.arange(3)]  # (P, 3) corners
    x, y, z = (win[:, k][first] for k in range(3))
    e1x, e1y, e2x, e2y = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0], x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    d1, d2 = z[:, 1] - z[:, 0], z[:, 2] - z[:, 0]
    area = e1x * e2y - e2x * e1y
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (np.abs(d1 * e2y - d2 * e1y) + np.abs(d2 * e1x - d1 * e2x)) / np.abs(area)
    slope = np.append(np.where(np.isfinite(slope), slope, 0.0), 0.0).astype(np.float32)  # [-1]: no primitive
    return slope[prim_id[::-1]]


def depth_bound(depth: np.ndarray, reversed_depth: bool = False, corners: CornerErrors | None = None,
                gradient: np.ndarray | None = None, subpixel_bits: int = 8) -> np.ndarray:
    """(H, W) float32: the bound on |GPU z - CPU z| at each pixel of the CPU's ``depth``
    (standard convention), for a buffer in the ``reversed_depth`` mode (float32 keeps a
    frame's memory low; its rounding is 6e-8 of the bound).

    corners : CornerErrors, optional   :func:`corner_errors` of the scene; default the
                                       scene-free :data:`SCENE_FREE_K`, :data:`SCENE_FREE_XY`
    gradient : (H, W), optional        |dz/dx| + |dz/dy| per pixel (:func:`depth_gradient`);
                                       default estimated from ``depth`` (:func:`image_gradient`)
    subpixel_bits : int                the grid the GPU snaps corners to (step 6 of the module text)
    """
    corners = CornerErrors(SCENE_FREE_K, SCENE_FREE_XY) if corners is None else corners
    f32 = np.float32
    z = np.abs(np.asarray(depth, f32))
    if gradient is None:
        gradient = image_gradient(depth)
    vertex = VERTEX * corners.k + DIVIDE
    vertex = vertex if reversed_depth else 0.5 * vertex + VIEWPORT
    out = np.multiply(z, f32(2 * RESOLUTION), dtype=f32)  # the CPU's and the read-back's roundings
    out += (np.abs(f32(1) - z) if reversed_depth else z) * f32(RESOLUTION)  # the buffer's
    out += f32(vertex + PLANE)
    out += np.asarray(gradient, f32) * f32(corners.xy + 0.5 * 2.0 ** -subpixel_bits)
    return out


def image_gradient(depth: np.ndarray) -> np.ndarray:
    """(H, W): |dz/dx| + |dz/dy| estimated from a depth image alone, each the larger of the two
    one-sided differences to pixels off the background (a crease or a silhouette only widens it)."""
    z = np.asarray(depth, np.float64)
    z = np.where(z < 1.0, z, np.nan)
    padded = np.pad(z, 1, constant_values=np.nan)
    out = np.zeros(z.shape)
    for dy, dx in ((0, 1), (1, 0)):
        parts = []
        for sign in (-1, 1):
            other = padded[1 + sign * dy:1 + sign * dy + z.shape[0], 1 + sign * dx:1 + sign * dx + z.shape[1]]
            parts.append(np.abs(other - z))
        with np.errstate(invalid="ignore"):
            out += np.nan_to_num(np.fmax(parts[0], parts[1]), nan=0.0)
    return out


def scene_depth_bound(prepared, depth: np.ndarray, geometry=None, prim_id: np.ndarray | None = None,
                      subpixel_bits: int = 8) -> np.ndarray:
    """:func:`depth_bound` of a prepared scene's frame depth: its depth mode, its corners'
    errors and, given the render's geometry and ``prim_id``, each pixel's own plane's gradient."""
    gradient = None if geometry is None or prim_id is None else depth_gradient(geometry, prim_id)
    return depth_bound(depth, prepared.scene.camera.depth == "reversed", corner_errors(prepared), gradient,
                       subpixel_bits)
