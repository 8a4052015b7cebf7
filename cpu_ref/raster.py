"""Scanline rasterizer with a z-buffer, in the seed's structure, with GL's rules.

What it does
------------
Fills polygons given in window coordinates (GL convention: x right, y up,
depth in [0, 1]) the way the seed does: for each polygon an edge table with
its edges bucketed by the scanline where they start, an active edge table
sorted by x at every scanline, and spans filled between successive pairs of
crossings.  Coverage follows the rules llvmpipe and the Khronos CTS reference
renderer use, so that it matches the GPU's:

- Sample points: pixel (i, j) is sampled at its centre (i + 0.5, j + 0.5).
- Sub-pixel precision: vertices are snapped to ``subpixel_bits`` fractional
  bits (default 8, llvmpipe's: 1/256 pixel; the driver's ``GL_SUBPIXEL_BITS``
  when predicting another driver's coverage), round half to even, and
  coverage is decided in exact integer arithmetic on the snapped positions,
  so no rounding can open a gap or double-hit a pixel.
- Fill rule: a centre exactly on an edge belongs to the polygon on the edge's
  right (left edges inclusive, right edges exclusive); on a horizontal edge it
  belongs to the polygon above (bottom edges inclusive, y up).  In scanline
  terms an edge from y0 < y1 is active on rows with y0 <= yc < y1, and pixel i
  is inside a span [xl, xr) when xl <= i + 0.5 < xr.  Two triangles sharing an
  edge therefore cover each pixel on it exactly once.
- Depth: window z is screen-linear (no 1/w), tested LESS against the buffer.
- Varyings: each vertex carries the linear interpolants Q = (z, 1/w, q_k),
  q_k = a_k/w for perspective-correct ("smooth") varyings and q_k = a_k for
  screen-linear ("noperspective") ones; Q is linear in window space, and a
  perspective-correct value is recovered per pixel as q_k / (1/w).  "flat"
  varyings take the polygon's last (provoking) vertex, as GL does.
  Interpolation uses the unsnapped float positions, as llvmpipe's plane
  equations do.

Three ways to evaluate Q at a pixel (the speed/accuracy switches):

- ``PLANE``: plane equations per pixel from barycentric coordinates
  (triangles only; what GL does).
- ``SCANLINE``: the seed's equations 2.2/2.5, evaluated directly: Q at each
  active edge lerped in y from the edge's endpoints, then lerped in x along
  the span.  For pentagons this is not the fan of triangles' result.
- ``INCREMENTAL``: the same, done incrementally as in the seed's code,
  x += 1/slope and Q += dQ/dy per scanline, Q += dQ/dx per pixel.  Rounding
  accumulates along edges and spans; coverage stays exact.

The per-polygon set-up (snapping, rows, culling, 1/area, each corner's
interpolants) is done once, in parallel over corners and polygons, into
arrays allocated once per call; then rows are split into horizontal bands
filled in parallel (numba threads), each band walking every polygon's
record (two loads to skip one outside the band).  In the direct modes a
pixel's value does not depend on the split.  Measured at 1024x1024 on an
icosphere of 1.3M triangles: 265 ms for the rasterizer when every band
repeated the set-up (and allocated its scratch arrays per polygon), 75 ms now.

What it does not do: clipping (polygons must be clipped so that w > 0 and
within the guard band, see ``clip.py``), back-face culling beyond the signed
area test below, blending, or any per-fragment shading.  It writes the
winning fragment's depth, primitive index and interpolated varyings; the
fragment stage runs afterwards on the visible pixels only, which gives the
same image as shading every fragment since nothing is blended.
"""

from __future__ import annotations

from ..runtime.jit_cache import numba  # numba, once its cache folder is settled
import numpy as np

# llvmpipe's sub-pixel precision (FIXED_ORDER in lp_rast.h), the default.  One
# pixel is 1 << bits in fixed point, and its centre is at half of that.
SUBPIXEL_BITS = 8
# Snapped coordinates and the products of two must fit in int64: inside the
# guard band (clip.py, |x|, |y| < 2^20 px) a coordinate has 20 + bits bits, and
# twice a product of two, 2 (20 + bits) + 1, stays below 63 up to 10 bits.
MAX_SUBPIXEL_BITS = 10

# Evaluation modes for the varyings.
PLANE, SCANLINE, INCREMENTAL = 0, 1, 2
# Varying qualifiers (GLSL interpolation qualifiers).
SMOOTH, NOPERSPECTIVE, FLAT = 0, 1, 2


@numba.njit(cache=True)
def _ceil_div(a, b):
    """ceil(a / b) for integers, b > 0."""
    return -((-a) // b)


@numba.njit(cache=True)
def _first_row(Y, one):
    """The first row j whose centre one j + one/2 is >= Y (fixed point, one = 2^bits)."""
    return _ceil_div(Y - (one >> 1), one)


@numba.njit(cache=True)
def _crossing_pixel(Xa, Ya, Xb, Yb, Yc, one):
    """First pixel i whose centre is at or right of the edge at scanline Yc.

    The edge runs from (Xa, Ya) up to (Xb, Yb), Ya < Yb, in fixed point (one
    pixel = ``one``); the crossing x = Xa + (Yc - Ya)(Xb - Xa)/(Yb - Ya) is
    kept as a fraction, so the comparison with the centre one i + one/2 is exact.
    """
    dy = Yb - Ya
    num = Xa * dy + (Yc - Ya) * (Xb - Xa) - (one >> 1) * dy
    return _ceil_div(num, one * dy)


@numba.njit(cache=True, inline="always")
def _varying(q, w, k, qual, var, provoking):
    """What a fragment stores for varying component k, from its interpolant q and w = 1/(1/w).

    smooth: q/(1/w), perspective-correct; noperspective: q; flat: the provoking vertex's value.
    """
    if qual[k] == SMOOTH:
        return q * w
    if qual[k] == NOPERSPECTIVE:
        return q
    return var[provoking, k]


@numba.njit(cache=True, inline="always")
def _write_fragment(i, j, Q, prim, provoking, qual, var, depth, prim_id, out, ft):
    """Depth test (LESS), then store the fragment's depth, primitive and varyings from Q."""
    if not Q[0] < depth[j, i]:
        return
    depth[j, i] = Q[0]
    prim_id[j, i] = prim
    w = ft(1) / Q[1]  # one division per fragment, as the GPU's perspective divide
    for k in range(qual.shape[0]):
        out[j, i, k] = _varying(Q[2 + k], w, k, qual, var, provoking)


@numba.njit(cache=True)
def _interpolants(c, win, qual, var, Q):
    """Q = (z, 1/w, q_k) of corner c: the quantities that are linear in window space."""
    Q[0] = win[c, 2]
    Q[1] = win[c, 3]
    for k in range(qual.shape[0]):
        Q[2 + k] = var[c, k] * win[c, 3] if qual[k] == SMOOTH else var[c, k]


@numba.njit(cache=True, parallel=True)
def rasterize(win, var, qual, indices, offsets, mode, cull, depth, prim_id, out, ft, bands=1,
              subpixel_bits=SUBPIXEL_BITS, ties=None):
    """Rasterize polygons into the depth, primitive-index and varying buffers.

    Two passes.  The set-up, once per corner and once per polygon, in
    parallel over them: each corner snapped and its interpolants Q formed,
    each polygon's rows, signed area (culling) and, for a triangle, the
    reciprocal of its float area, written into arrays allocated once per
    call.  Then the fill, in parallel over bands of rows, from those records:
    a band skips a polygon outside its rows at the cost of two loads, and no
    pixel's value depends on which pass or band computed what.

    Parameters
    ----------
    win : (C, 4) float     window x, y (pixels, y up), z in [0, 1], and 1/w_clip per corner
    var : (C, K) float     varyings per corner
    qual : (K,) int64      SMOOTH, NOPERSPECTIVE or FLAT per varying component
    indices : (M,) int64   corners of the polygons, polygon p is indices[offsets[p]:offsets[p+1]]
    offsets : (P + 1,) int64
    mode : int             PLANE (triangles only), SCANLINE or INCREMENTAL
    cull : bool            discard polygons wound clockwise in the window (back faces)
    depth : (H, W) float   cleared to 1 (far); updated in place
    prim_id : (H, W) int32 cleared to -1; index of the polygon that won each pixel
    out : (H, W, K) float  varyings of the winning fragment (only written where prim_id >= 0)
    ft : np.float32 or np.float64, the arithmetic precision (all float arrays share it)
    bands : int            horizontal bands of rows filled in parallel.  Each band
                           walks every polygon, so the result does not depend on
                           the split in PLANE and SCANLINE modes; INCREMENTAL
                           restarts its edge walk at each band, so use 1 there.
    subpixel_bits : int    fractional bits vertices are snapped to (1 to MAX_SUBPIXEL_BITS)
    ties : (model, error, refused) or None
        Depth ties between models (PLANE mode; see :mod:`phongref.cpu_ref.ties`):
        ``model`` (P,) int64 the model of each polygon, ``error`` (P,) float64
        the bound on its corners' depth error; a fragment of a later model no
        nearer than the pixel's depth by more than the two fragments' bounds
        (corners plus interpolation) leaves the pixel to the earlier model.
        ``refused`` (bands, 2) int64, -1 on entry: per band, the first pair
        (earlier, later polygon) tied with different, coplanar triangles.
        None: plain LESS.
    """
    H = depth.shape[0]
    one = np.int64(1) << subpixel_bits
    C, P = win.shape[0], offsets.shape[0] - 1
    # Per corner: the interpolants Q = (z, 1/w, q_k), and the position snapped to the
    # sub-pixel grid (round half to even, as lrint does).
    Qc = _corner_interpolants(win, var, qual, ft)
    snapped = np.empty((C, 2), np.int64)
    for c in numba.prange(C):
        snapped[c, 0] = round(win[c, 0] * ft(one))
        snapped[c, 1] = round(win[c, 1] * ft(one))
    # Per polygon: its rows [j0, j1) (empty when it has no area or is culled), 1/area for a triangle.
    rows = np.empty((P, 2), np.int64)
    inv_area = np.zeros(P if mode == PLANE else 0, ft)
    u = 2.0 ** -53 if ft(1) + ft(2.0 ** -30) != ft(1) else 2.0 ** -24  # the precision's unit roundoff
    if ties is None:
        model, band, refused = np.zeros(0, np.int64), np.zeros(0), np.full((bands, 2), -1, np.int64)
    else:
        model, band, refused = ties[0], np.zeros(P), ties[2]
    for p in numba.prange(P):
        corners = indices[offsets[p]:offsets[p + 1]]
        rows[p, 0], rows[p, 1] = _drawn_rows(corners, snapped, cull, H, one)
        if mode == PLANE and rows[p, 0] < rows[p, 1]:
            inv_area[p] = _plane_setup(corners, win, ft)[6]
            if ties is not None:
                band[p] = ties[1][p] + _interpolation_error(corners, win, Qc, u)
    band_max = band.max() if band.shape[0] > 0 else 0.0
    # The fill, band by band; with ties, the plane fill compiled apart (the plain loop stays as
    # tight as it was) and their arrays packed once per band, not once per polygon.
    for b in numba.prange(bands):
        if ties is None:
            _fill_band(b, bands, rows, indices, offsets, snapped, Qc, inv_area, win, var, qual, mode, depth,
                       prim_id, out, ft, one, None)
        else:
            _fill_band(b, bands, rows, indices, offsets, snapped, Qc, inv_area, win, var, qual, mode, depth,
                       prim_id, out, ft, one, (indices, offsets, model, band, band_max, refused, b))


@numba.njit(cache=True)
def _fill_band(b, bands, rows, indices, offsets, snapped, Qc, inv_area, win, var, qual, mode, depth, prim_id, out,
               ft, one, tie):
    """Fill band b of ``bands`` (rows in proportion) with every polygon that reaches it."""
    H = depth.shape[0]
    lo, hi = b * H // bands, (b + 1) * H // bands
    for p in range(offsets.shape[0] - 1):
        j0, j1 = max(rows[p, 0], lo), min(rows[p, 1], hi)
        if j0 >= j1:
            continue
        corners = indices[offsets[p]:offsets[p + 1]]
        if mode == PLANE:
            _fill_plane(p, corners, snapped, Qc, inv_area[p], j0, j1, win, var, qual, depth, prim_id, out, ft,
                        one, tie)
        else:
            _fill_scanline(p, corners, snapped, Qc, j0, j1, win, var, qual, mode, depth, prim_id, out, ft, one)


@numba.njit(cache=True)
def _drawn_rows(corners, snapped, cull, H, one):
    """Rows [j0, j1) of the image a polygon covers: centres in [min Y, max Y); empty
    (j0 = j1) for a polygon with no area, or a back face when culling.

    The signed area is twice the exact area of the snapped polygon: > 0 is
    counter-clockwise (front facing).
    """
    n = corners.shape[0]
    y_min, y_max = snapped[corners[0], 1], snapped[corners[0], 1]
    area2 = np.int64(0)
    for v in range(n):
        a, b = corners[v], corners[(v + 1) % n]
        y_min, y_max = min(y_min, snapped[a, 1]), max(y_max, snapped[a, 1])
        area2 += snapped[a, 0] * snapped[b, 1] - snapped[b, 0] * snapped[a, 1]
    j0 = max(_first_row(y_min, one), 0)
    j1 = min(_first_row(y_max, one), H)
    if area2 == 0 or (cull and area2 < 0) or j0 >= j1:
        return j0, j0
    return j0, j1


@numba.njit(cache=True)
def _plane_setup(corners, win, ft):
    """A triangle's plane equations: its first corner, edge vectors and 1/area.

    Unsnapped positions, as llvmpipe's plane setup.  Returns
    (x0, y0, e1x, e1y, e2x, e2y, inv_area).
    """
    c0, c1, c2 = corners[0], corners[1], corners[2]
    x0, y0 = win[c0, 0], win[c0, 1]
    e1x, e1y = win[c1, 0] - x0, win[c1, 1] - y0
    e2x, e2y = win[c2, 0] - x0, win[c2, 1] - y0
    area = e1x * e2y - e2x * e1y
    inv_area = ft(1) / area if area != 0 else ft(0)
    return x0, y0, e1x, e1y, e2x, e2y, inv_area


@numba.njit(cache=True, parallel=True)
def _corner_interpolants(win, var, qual, ft):
    """(C, K + 2) the interpolants Q of every corner (see :func:`_interpolants`)."""
    Qc = np.empty((win.shape[0], qual.shape[0] + 2), ft)
    for c in numba.prange(win.shape[0]):
        _interpolants(c, win, qual, var, Qc[c])
    return Qc


@numba.njit(cache=True, inline="always")
def _plane_depth(b1, b2, Qc, c0, c1, c2):
    """Depth in the plane form z0 + b1 dz1 + b2 dz2, as llvmpipe sets up its depth plane.

    A triangle whose corners share one depth gives exactly that depth
    (b0 z0 + b1 z1 + b2 z2 is off by an ULP where b0 + b1 + b2 rounds away
    from 1), so coplanar faces tie and the earlier model keeps the pixel.
    """
    return Qc[c0, 0] + b1 * (Qc[c1, 0] - Qc[c0, 0]) + b2 * (Qc[c2, 0] - Qc[c0, 0])


@numba.njit(cache=True, inline="always")
def _plane_varyings(b1, b2, Qc, c0, c1, c2, qual, var, dest, j, i, ft):
    """dest[j, i, k] = varying k at barycentrics (1 - b1 - b2, b1, b2) of corners c0, c1, c2 (c2
    provoking): one division for 1/w per fragment.

    (Written in place: a temporary array per fragment costs 4x the time.)
    """
    b0 = ft(1) - b1 - b2
    w = ft(1) / (b0 * Qc[c0, 1] + b1 * Qc[c1, 1] + b2 * Qc[c2, 1])
    for k in range(qual.shape[0]):
        q = b0 * Qc[c0, 2 + k] + b1 * Qc[c1, 2 + k] + b2 * Qc[c2, 2 + k]
        dest[j, i, k] = _varying(q, w, k, qual, var, c2)


@numba.njit(cache=True)
def _interpolation_error(corners, win, Qc, u):
    """A bound on the rounding of :func:`_plane_depth` at any pixel centre of a triangle's
    rows (beyond its corners' own error, which the barycentrics, summing to 1, carry over).

    The barycentrics b = cross(p, e) / area are each within 5 roundings of
    their terms, |p| and |e| at most the triangle's extent E (x, y) plus a
    pixel, so |db| <= 5u 2 (Ex + 1)(Ey + 1) / |area|; the plane form adds 4
    roundings of its terms |z0| + |dz1| + |dz2|; u is the precision's unit roundoff.
    """
    c0, c1, c2 = corners[0], corners[1], corners[2]
    ex = max(abs(win[c1, 0] - win[c0, 0]), abs(win[c2, 0] - win[c0, 0])) + 1.0
    ey = max(abs(win[c1, 1] - win[c0, 1]), abs(win[c2, 1] - win[c0, 1])) + 1.0
    area = abs((win[c1, 0] - win[c0, 0]) * (win[c2, 1] - win[c0, 1]) - (win[c2, 0] - win[c0, 0]) * (win[c1, 1] - win[c0, 1]))
    dz = abs(Qc[c1, 0] - Qc[c0, 0]) + abs(Qc[c2, 0] - Qc[c0, 0])
    db = 10.0 * u * ex * ey / area if area > 0 else np.inf
    return 8.0 * u * (abs(Qc[c0, 0]) + dz) + db * dz


@numba.njit(cache=True)
def _same_triangle(p, q, indices, offsets, snapped, Qc, tolerance):
    """Whether polygons p and q have the same corners, in order: on the same sub-pixel
    grid points, their depths within ``tolerance``."""
    n = offsets[p + 1] - offsets[p]
    if offsets[q + 1] - offsets[q] != n:
        return False
    for v in range(n):
        a, b = indices[offsets[p] + v], indices[offsets[q] + v]
        if snapped[a, 0] != snapped[b, 0] or snapped[a, 1] != snapped[b, 1] or abs(Qc[a, 0] - Qc[b, 0]) > tolerance:
            return False
    return True


@numba.njit(cache=True)
def _coplanar(p, q, indices, offsets, win, Qc, tolerance):
    """Whether the planes of triangles p and q (window x, y, z) agree at the other's corners
    within ``tolerance`` (their corners' depth bounds) and the extension's own rounding."""
    return _plane_meets(p, q, indices, offsets, win, Qc, tolerance) and _plane_meets(q, p, indices, offsets, win, Qc,
                                                                                     tolerance)


@numba.njit(cache=True)
def _plane_meets(s, t, indices, offsets, win, Qc, tolerance):
    """Whether triangle s's depth plane, extended, meets polygon t's corners within ``tolerance``
    plus the rounding of the extension, computed in float64 (planes at an angle meet only
    along a line, away from which their depths part)."""
    u = 2.0 ** -53
    c0, c1, c2 = indices[offsets[s]], indices[offsets[s] + 1], indices[offsets[s] + 2]
    x0, y0, z0 = np.float64(win[c0, 0]), np.float64(win[c0, 1]), np.float64(Qc[c0, 0])
    e1x, e1y, dz1 = win[c1, 0] - x0, win[c1, 1] - y0, Qc[c1, 0] - z0
    e2x, e2y, dz2 = win[c2, 0] - x0, win[c2, 1] - y0, Qc[c2, 0] - z0
    area = e1x * e2y - e2x * e1y
    if area == 0:
        return False
    for v in range(offsets[t + 1] - offsets[t]):
        c = indices[offsets[t] + v]
        px, py = win[c, 0] - x0, win[c, 1] - y0
        b1 = (px * e2y - e2x * py) / area
        b2 = (e1x * py - px * e1y) / area
        z = z0 + b1 * dz1 + b2 * dz2
        # the barycentrics within 5 roundings of their terms, the plane form within 4 of its
        db = 5 * u * (abs(px * e2y) + abs(e2x * py) + abs(e1x * py) + abs(px * e1y)) / abs(area)
        rounding = 4 * u * (abs(z0) + abs(b1 * dz1) + abs(b2 * dz2)) + db * (abs(dz1) + abs(dz2))
        if abs(z - Qc[c, 0]) > tolerance + rounding:
            return False
    return True


@numba.njit(cache=True, inline="always")
def _tie(p, q, z, d, model, band):
    """Whether a fragment of polygon p at depth z and the pixel's (polygon q's, at d) are a
    tie between two models: within the sum of their depth bounds."""
    return q >= 0 and model[q] != model[p] and abs(z - d) <= band[p] + band[q]


@numba.njit(cache=True)
def _note_tie(p, q, indices, offsets, snapped, win, Qc, band, refused):
    """Record (q, p) in ``refused`` when the tied triangles differ and lie in one plane."""
    tolerance = band[p] + band[q]
    q = np.int64(q)
    if refused[0] >= 0 or _same_triangle(p, q, indices, offsets, snapped, Qc, tolerance):
        return
    if _coplanar(p, q, indices, offsets, win, Qc, 2 * tolerance):
        refused[0], refused[1] = q, p


@numba.njit(cache=True)
def _reach(p, tie):
    """How far apart two depths may be and still tie for polygon p: its depth bound and the
    largest of any other's; -1 (no depths) without ties."""
    if tie is None:
        return -1.0
    return tie[3][p] + tie[4]


@numba.njit(cache=True)
def _tied(p, q, z, d, snapped, win, Qc, tie):
    """For a fragment of polygon p at depth z within :func:`_reach` of the pixel's (polygon
    q's, at d): whether the pixel stays as it is, noting a tie the rule cannot settle.

    (Called only within the reach, out of line: the plain depth test's loop stays tight.)
    """
    if tie is None:  # (never called without ties: reach is -1)
        return not z < d
    indices, offsets, model, band, _, refused, b = tie
    if not _tie(p, q, z, d, model, band):
        return not z < d
    if z != d:  # within the rounding of equal: the earlier model keeps the pixel (LESS)
        _note_tie(p, q, indices, offsets, snapped, win, Qc, band, refused[b])
    return True


@numba.njit(cache=True)
def _fill_plane(p, corners, snapped, Qc, inv_area, j0, j1, win, var, qual, depth, prim_id, out, ft, one, tie):
    """Fill one triangle on rows [j0, j1); varyings from plane equations (barycentrics) per pixel.

    ``tie``: None (plain LESS), or (indices, offsets, model, band, band_max, refused, b)
    for the depth ties between models (see :func:`rasterize`).
    """
    W = depth.shape[1]
    x0, y0, e1x, e1y, e2x, e2y, _ = _plane_setup(corners, win, ft)
    c0, c1, c2 = corners[0], corners[1], corners[2]  # c2: the provoking vertex
    reach = _reach(p, tie)
    for j in range(j0, j1):
        i0, i1 = _span(corners, snapped, j, W, one)
        py = ft(j) + ft(0.5) - y0
        for i in range(i0, i1):
            px = ft(i) + ft(0.5) - x0
            b1 = (px * e2y - e2x * py) * inv_area
            b2 = (e1x * py - px * e1y) * inv_area
            # Depth test first (LESS); the varyings only for a fragment that passes.
            z = _plane_depth(b1, b2, Qc, c0, c1, c2)
            d = depth[j, i]
            if abs(z - d) <= reach:
                if _tied(p, prim_id[j, i], z, d, snapped, win, Qc, tie):
                    continue
            elif not z < d:
                continue
            depth[j, i] = z
            prim_id[j, i] = p
            _plane_varyings(b1, b2, Qc, c0, c1, c2, qual, var, out, j, i, ft)


@numba.njit(cache=True)
def _span(corners, snapped, j, W, one):
    """Pixels [i0, i1) of a convex polygon on row j: between its two active edges."""
    Yc = np.int64(j) * one + (one >> 1)
    n = corners.shape[0]
    lo, hi = np.int64(1) << 62, -(np.int64(1) << 62)
    for v in range(n):
        a, b = corners[v], corners[(v + 1) % n]
        if snapped[a, 1] == snapped[b, 1]:
            continue
        if snapped[a, 1] > snapped[b, 1]:
            a, b = b, a
        if snapped[a, 1] <= Yc < snapped[b, 1]:
            i = _crossing_pixel(snapped[a, 0], snapped[a, 1], snapped[b, 0], snapped[b, 1], Yc, one)
            lo, hi = min(lo, i), max(hi, i)
    return max(lo, 0), min(hi, W)


@numba.njit(cache=True)
def _fill_scanline(p, corners, snapped, Qc, j0, j1, win, var, qual, mode, depth, prim_id, out, ft, one):
    """Fill one polygon on rows [j0, j1) with the seed's edge table / active edge table."""
    W = depth.shape[1]
    K = qual.shape[0]
    n = corners.shape[0]
    provoking = corners[n - 1]
    # Edge table: non-horizontal edges, lower endpoint first (corner indices), sorted by first row.
    lower = np.empty(n, np.int64)
    upper = np.empty(n, np.int64)
    first = np.empty(n, np.int64)
    end = np.empty(n, np.int64)
    n_edges = 0
    for v in range(n):
        a, b = corners[v], corners[(v + 1) % n]
        if snapped[a, 1] == snapped[b, 1]:
            continue  # horizontal: covered by the half-open row rule
        if snapped[a, 1] > snapped[b, 1]:
            a, b = b, a
        lower[n_edges], upper[n_edges] = a, b
        first[n_edges], end[n_edges] = _first_row(snapped[a, 1], one), _first_row(snapped[b, 1], one)
        n_edges += 1
    order = np.argsort(first[:n_edges], kind="mergesort")
    # Per-edge state at the current row: float crossing x and interpolants Q.
    edge_x = np.empty(n_edges, ft)
    edge_Q = np.empty((n_edges, K + 2), ft)
    active = np.empty(n_edges, np.int64)
    cross = np.empty(n_edges, np.int64)
    n_active = 0
    next_edge = 0
    Q = np.empty(K + 2, ft)
    dQ = np.empty(K + 2, ft)
    for j in range(j0, j1):
        Yc = np.int64(j) * one + (one >> 1)
        ys = ft(j) + ft(0.5)
        # Drop finished edges; step the rest to this row (incremental mode).
        kept = 0
        for a in range(n_active):
            e = active[a]
            if end[e] > j:
                active[kept] = e
                kept += 1
                if mode == INCREMENTAL:
                    _step_edge(e, lower, upper, win, Qc, edge_x, edge_Q, ft)
        n_active = kept
        # Add the edges that start here (or below the image, on its first row).
        while next_edge < n_edges and max(first[order[next_edge]], j0) <= j:
            e = order[next_edge]
            next_edge += 1
            if end[e] > j:
                active[n_active] = e
                n_active += 1
                _edge_at(e, ys, lower, upper, win, Qc, edge_x, edge_Q)
        if mode == SCANLINE:
            for a in range(n_active):
                e = active[a]
                _edge_at(e, ys, lower, upper, win, Qc, edge_x, edge_Q)
        # Exact crossings, then sort the active edges by them (insertion sort).
        for a in range(n_active):
            e = active[a]
            ca, cb = lower[e], upper[e]
            cross[e] = _crossing_pixel(snapped[ca, 0], snapped[ca, 1], snapped[cb, 0], snapped[cb, 1], Yc, one)
        for a in range(1, n_active):
            e = active[a]
            b = a - 1
            while b >= 0 and (cross[active[b]] > cross[e] or (cross[active[b]] == cross[e] and edge_x[active[b]] > edge_x[e])):
                active[b + 1] = active[b]
                b -= 1
            active[b + 1] = e
        # Spans between successive pairs of crossings.
        for a in range(0, n_active - 1, 2):
            el, er = active[a], active[a + 1]
            i0, i1 = max(cross[el], 0), min(cross[er], W)
            if i0 >= i1:
                continue
            xl, xr = edge_x[el], edge_x[er]
            inv_dx = ft(1) / (xr - xl) if xr != xl else ft(0)
            if mode == INCREMENTAL:
                t = (ft(i0) + ft(0.5) - xl) * inv_dx
                for k in range(K + 2):
                    dQ[k] = (edge_Q[er, k] - edge_Q[el, k]) * inv_dx
                    Q[k] = edge_Q[el, k] + t * (edge_Q[er, k] - edge_Q[el, k])
            for i in range(i0, i1):
                if mode == INCREMENTAL:
                    if i > i0:
                        for k in range(K + 2):
                            Q[k] += dQ[k]  # the seed's I += deltaI (eq. 2.3)
                    _write_fragment(i, j, Q, p, provoking, qual, var, depth, prim_id, out, ft)
                    continue
                t = (ft(i) + ft(0.5) - xl) * inv_dx  # eq. 2.2, directly, depth first
                z = edge_Q[el, 0] + t * (edge_Q[er, 0] - edge_Q[el, 0])
                if not z < depth[j, i]:
                    continue
                depth[j, i] = z
                prim_id[j, i] = p
                w = ft(1) / (edge_Q[el, 1] + t * (edge_Q[er, 1] - edge_Q[el, 1]))
                for k in range(K):
                    q = edge_Q[el, 2 + k] + t * (edge_Q[er, 2 + k] - edge_Q[el, 2 + k])
                    out[j, i, k] = _varying(q, w, k, qual, var, provoking)


@numba.njit(cache=True)
def _edge_at(e, ys, lower, upper, win, Qc, edge_x, edge_Q):
    """Crossing x and Q of edge e (corners lower[e] to upper[e]) at scanline ys, lerped
    from its endpoints (eq. 2.2)."""
    ca, cb = lower[e], upper[e]
    t = (ys - win[ca, 1]) / (win[cb, 1] - win[ca, 1])
    edge_x[e] = win[ca, 0] + t * (win[cb, 0] - win[ca, 0])
    for k in range(Qc.shape[1]):
        edge_Q[e, k] = Qc[ca, k] + t * (Qc[cb, k] - Qc[ca, k])


@numba.njit(cache=True)
def _step_edge(e, lower, upper, win, Qc, edge_x, edge_Q, ft):
    """Advance edge e by one scanline: x += 1/slope, Q += dQ/dy."""
    ca, cb = lower[e], upper[e]
    inv_dy = ft(1) / (win[cb, 1] - win[ca, 1])
    edge_x[e] += (win[cb, 0] - win[ca, 0]) * inv_dy
    for k in range(Qc.shape[1]):
        edge_Q[e, k] += (Qc[cb, k] - Qc[ca, k]) * inv_dy


@numba.njit(cache=True)
def _point_segment_distance(px, py, x0, y0, x1, y1):
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    t = ((px - x0) * dx + (py - y0) * dy) / length2 if length2 > 0 else 0.0
    t = min(max(t, 0.0), 1.0)
    ex, ey = x0 + t * dx - px, y0 + t * dy - py
    return np.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True)
def mark_edge_pixels(win, indices, offsets, cull, margin, mask):
    """Mark pixels whose centre lies within `margin` pixels of an edge of a drawn polygon.

    These are the pixels whose coverage or value may legitimately depend on
    sub-pixel rounding (snapping, the GPU's float window coordinates), the
    "partial" pixels of the CTS rasterization verifier.

    Parameters
    ----------
    win : (C, 4) float       window coordinates as given to :func:`rasterize`
    indices, offsets : int64 the polygons, as for :func:`rasterize`
    cull : bool              skip back faces, as the rasterizer does
    margin : float           distance in pixels
    mask : (H, W) bool       set to True in place (window rows, y up)
    """
    H, W = mask.shape
    for p in range(offsets.shape[0] - 1):
        start, n = offsets[p], offsets[p + 1] - offsets[p]
        area2 = 0.0
        for v in range(n):
            a, b = indices[start + v], indices[start + (v + 1) % n]
            area2 += win[a, 0] * win[b, 1] - win[b, 0] * win[a, 1]
        if area2 == 0.0 or (cull and area2 < 0.0):
            continue
        for v in range(n):
            a, b = indices[start + v], indices[start + (v + 1) % n]
            x0, y0, x1, y1 = win[a, 0], win[a, 1], win[b, 0], win[b, 1]
            j0, j1 = _band_rows(y0, y1, margin, H)
            for j in range(j0, j1):
                i0, i1 = _band_columns(x0, y0, x1, y1, margin, j, W)
                for i in range(i0, i1):
                    if _point_segment_distance(i + 0.5, j + 0.5, x0, y0, x1, y1) <= margin:
                        mask[j, i] = True


@numba.njit(cache=True)
def mark_segment_pixels(win, starts, ends, margin, mask):
    """Mark pixels whose centre lies within `margin` pixels of one of the given segments.

    What :func:`mark_edge_pixels` does for every edge of the drawn polygons,
    for a chosen set of edges (:mod:`cpu_ref.silhouette`'s silhouettes).

    Parameters
    ----------
    win : (C, 4) float       window coordinates as given to :func:`rasterize`
    starts, ends : (S,) int64  the segments' corners, from win[starts[s]] to win[ends[s]]
    margin : float           distance in pixels
    mask : (H, W) bool       set to True in place (window rows, y up)
    """
    H, W = mask.shape
    for s in range(starts.shape[0]):
        a, b = starts[s], ends[s]
        x0, y0, x1, y1 = win[a, 0], win[a, 1], win[b, 0], win[b, 1]
        j0, j1 = _band_rows(y0, y1, margin, H)
        for j in range(j0, j1):
            i0, i1 = _band_columns(x0, y0, x1, y1, margin, j, W)
            for i in range(i0, i1):
                if _point_segment_distance(i + 0.5, j + 0.5, x0, y0, x1, y1) <= margin:
                    mask[j, i] = True


@numba.njit(cache=True)
def _band_rows(y0, y1, margin, H):
    """Rows [j0, j1) that may hold centres within `margin` of the segment from y0 to y1."""
    return max(int(np.floor(min(y0, y1) - margin)), 0), min(int(np.ceil(max(y0, y1) + margin)), H)


@numba.njit(cache=True)
def _band_columns(x0, y0, x1, y1, margin, j, W):
    """Columns [i0, i1) of row j that may hold centres within `margin` of the segment:
    its x-extent within the band |y - (j + 0.5)| <= margin, widened by margin."""
    yc = j + 0.5
    if y1 != y0:
        ta = min(max((yc - margin - y0) / (y1 - y0), 0.0), 1.0)
        tb = min(max((yc + margin - y0) / (y1 - y0), 0.0), 1.0)
    else:
        ta, tb = 0.0, 1.0
    xa, xb = x0 + ta * (x1 - x0), x0 + tb * (x1 - x0)
    return max(int(np.floor(min(xa, xb) - margin - 0.5)), 0), min(int(np.ceil(max(xa, xb) + margin + 0.5)), W)


@numba.njit(cache=True)
def _front_facing(win, corners, cull):
    """False for a triangle with no area, or a back face (clockwise) when culling, in float positions."""
    area2 = 0.0
    for v in range(3):
        a, b = corners[v], corners[(v + 1) % 3]
        area2 += win[a, 0] * win[b, 1] - win[b, 0] * win[a, 1]
    return area2 != 0.0 and not (cull and area2 < 0.0)


@numba.njit(cache=True)
def _depth_gradients(win, triangles):
    """(T,) |grad z| of each triangle's depth plane, per pixel (0 for a triangle with no area)."""
    grad = np.zeros(triangles.shape[0])
    for t in range(triangles.shape[0]):
        c0, c1, c2 = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        e1x, e1y, dz1 = win[c1, 0] - win[c0, 0], win[c1, 1] - win[c0, 1], win[c1, 2] - win[c0, 2]
        e2x, e2y, dz2 = win[c2, 0] - win[c0, 0], win[c2, 1] - win[c0, 1], win[c2, 2] - win[c0, 2]
        area = e1x * e2y - e2x * e1y
        if area != 0:
            grad[t] = np.hypot((dz1 * e2y - dz2 * e1y) / area, (dz2 * e1x - dz1 * e2x) / area)
    return grad


@numba.njit(cache=True)
def edge_fragments(win, var, qual, triangles, owner, first, cull, margin, depth, prim_id, slack, ft, pixel, tri, out):
    """The fragments triangles would give at the pixels near them that they did not win.

    A pixel whose centre lies within ``margin`` px of a triangle's edge is
    one whose coverage sub-pixel rounding may hand to that triangle (the
    GPU's float32 window coordinates snap to the other grid point when the
    exact position lies within their rounding error of a half-step).  For
    each such pixel the triangle does not own in ``prim_id``, and where it
    would pass the depth test, the fragment it would give there: its
    varyings from its plane equations at the centre, exactly as
    :func:`rasterize` would have computed them had it covered the pixel.

    The depth test: surfaces that meet within the margin (the neighbour
    across an edge, the triangles around a vertex) differ there by at most
    2 margin (|grad z| of one + of the other), so a candidate within that
    (plus ``slack`` for rounding) of the pixel's depth may own the pixel; a
    surface farther behind stays hidden, as on the GPU.

    Parameters
    ----------
    win, var, qual : as for :func:`rasterize`
    triangles : (T, 3) int64       corner indices, counter-clockwise when front facing
    owner : (T,) int64             the primitive of ``prim_id`` each triangle belongs to
    first : (P,) int64             the first triangle of each primitive (its depth plane)
    cull : bool                    skip back faces
    margin : float                 distance in pixels
    depth : (H, W) float           the rasterized depth buffer; prim_id : (H, W) int32
    slack : float                  depth rounding allowed on top
    ft : the precision
    pixel : (N,) int64, tri : (N,) int64, out : (N, 1, K) float
        filled with the window pixel index j * W + i, the triangle and the
        varyings of the first N fragments found

    Returns
    -------
    int : the number of fragments found (call again with larger arrays when above N)
    """
    H, W = depth.shape
    grad = _depth_gradients(win, triangles)
    Qc = _corner_interpolants(win, var, qual, ft)
    count = 0
    for t in range(triangles.shape[0]):
        corners = triangles[t]
        if not _front_facing(win, corners, cull):
            continue
        x0, y0, e1x, e1y, e2x, e2y, inv_area = _plane_setup(corners, win, ft)
        c0, c1, c2 = corners[0], corners[1], corners[2]
        for v in range(3):
            a, b = corners[v], corners[(v + 1) % 3]
            j0, j1 = _band_rows(win[a, 1], win[b, 1], margin, H)
            for j in range(j0, j1):
                i0, i1 = _band_columns(win[a, 0], win[a, 1], win[b, 0], win[b, 1], margin, j, W)
                for i in range(i0, i1):
                    if prim_id[j, i] == owner[t] or not _nearest_edge(win, corners, v, i + 0.5, j + 0.5, margin):
                        continue
                    px, py = ft(i) + ft(0.5) - x0, ft(j) + ft(0.5) - y0
                    b1 = (px * e2y - e2x * py) * inv_area
                    b2 = (e1x * py - px * e1y) * inv_area
                    won = prim_id[j, i]
                    allowed = slack + (2 * margin * (grad[t] + grad[first[won]]) if won >= 0 else 0.0)
                    if not _plane_depth(b1, b2, Qc, c0, c1, c2) < depth[j, i] + allowed:
                        continue
                    if count < pixel.shape[0]:
                        pixel[count], tri[count] = j * W + i, t
                        _plane_varyings(b1, b2, Qc, c0, c1, c2, qual, var, out, count, 0, ft)
                    count += 1
    return count


@numba.njit(cache=True)
def _nearest_edge(win, corners, v, x, y, margin):
    """Whether edge v of the triangle is the first of its edges within `margin` of (x, y),
    so that a pixel near two edges is visited once."""
    for u in range(v + 1):
        a, b = corners[u], corners[(u + 1) % 3]
        if _point_segment_distance(x, y, win[a, 0], win[a, 1], win[b, 0], win[b, 1]) <= margin:
            return u == v
    return False


@numba.njit(cache=True, parallel=True)
def gather(flat, rows, start, dest):
    """dest[n, c] = flat[rows[n], start + c]: one varying of the visible fragments, contiguous.

    flat : (H*W, K) float, rows : (N,) int64, dest : (N, size) float
    """
    for n in numba.prange(rows.shape[0]):
        for c in range(dest.shape[1]):
            dest[n, c] = flat[rows[n], start + c]


@numba.njit(cache=True, parallel=True)
def resolve(depth, colour, visible, row_start, rgb, alpha, z):
    """The frame's arrays from the raster target and the visible fragments' colours, row 0 at the top.

    One pass, in parallel over rows, instead of a scatter of the colours into
    an image and two flipped float32 copies (alpha, depth).  ``rgb`` and
    ``alpha`` come zeroed (np.zeros: a large one is mapped zero pages that
    the background never touches) and only covered pixels are written.

    depth : (H, W) float        the target's, window rows (row 0 at the bottom)
    colour : (N, C) float       the visible pixels' colours
    visible : (N,) int64        their flat window-pixel indices j * W + i, increasing
    row_start : (H + 1,) int64  visible[row_start[j]:row_start[j + 1]] lie on window row j
    rgb : (H, W, C) float       zeros; the colours written in
    alpha : (H, W) float32      zeros; 1 written where covered
    z : (H, W) float32          written: depth rounded to float32
    """
    H, W = depth.shape
    for j in numba.prange(H):
        r = H - 1 - j
        for i in range(W):
            z[r, i] = depth[j, i]
        for n in range(row_start[j], row_start[j + 1]):
            i = visible[n] - j * W
            alpha[r, i] = 1
            for c in range(colour.shape[1]):
                rgb[r, i, c] = colour[n, c]
