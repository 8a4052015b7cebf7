"""Silhouette edges: the drawn edges along which a renderer may leave a pixel uncovered.

``check`` excuses an edge pixel that the GPU leaves uncovered, or covers where
the reference covers nothing, because sub-pixel rounding may move an edge by
a fraction of a pixel.  That holds at a *silhouette* edge only.  An edge
shared by two drawn triangles, one on each side, is watertight on any GL
implementation (both triangles use the same snapped vertices, and the fill
rule gives every pixel on it to exactly one of them): one of the two covers
a pixel near it, whatever the rounding, so a pixel there that the GPU leaves
uncovered is a fault (a shader that ``discard``\\s, say), not rounding.

An edge is a silhouette unless it is shared by two triangles that are
*surely drawn*, one on each side of it:

- shared: both endpoints are the same snapped window position (x, y on the
  driver's sub-pixel grid) of the same model, neither made by the clipper.
  Corners that clipping creates on a shared edge are computed once per
  polygon, from its two ends in either order, and need not agree (on the
  GPU either), so an edge with such an endpoint is a silhouette; a corner
  the clipper copies from inside the volume keeps its position exactly and
  is not one of them.  A fan's diagonals, and a mesh's interior edges
  between front faces, are shared; an edge between a front face and a back
  face (with culling), a face clipped away, or nothing, is not.
- surely drawn: drawn (not culled, not degenerate) on the reference and on
  any GPU whose window coordinates are within float32 rounding of the
  reference's.  Such a GPU snaps a vertex to the reference's grid point
  unless the exact position lies within its rounding error
  (:data:`SNAP_ERROR_ULPS`) of a half-step, and then one step away at most;
  a triangle whose snapped area keeps its sign under every such move, and
  whose float area keeps its sign under float32 rounding of its corners
  (for a GPU that culls from float positions), is surely drawn or surely
  not.  Every other triangle may be drawn by one renderer and not the
  other: all of its edges are silhouettes.  Such a triangle is a sliver
  (its area within a step times its perimeter): every pixel centre inside
  it lies within the edge margin of one of its edges.

The classification is exact integer arithmetic on the snapped positions and
float64 on the window positions; it runs on the reference's triangles (a
polygon's fan, as the GPU draws it).
"""

from __future__ import annotations

import numpy as np

from ..runtime.jit_cache import numba  # numba, once its first kernel runs
from .float32 import U
from .normals import fan_triangles

# How far (in float32 unit roundoffs of the image's width + height, plus of the
# vertex's own |x| + |y|) a GPU's float32 window coordinates may lie from the
# float64 reference's: the vertex stage's two matrix products, the divide and
# the viewport each round by a few units of the magnitudes involved, which are
# about the image's size in pixels.  64 is several times the sum.  At 8x8 it is
# 6e-5 px (1/64 of a step of llvmpipe's 8-bit grid), at 1024x1024 7.8e-3 px
# (two steps: every vertex may then snap a step away, and only triangles far
# from degenerate are surely drawn).
SNAP_ERROR_ULPS = 64


def clip_created(before: np.ndarray, after: np.ndarray) -> np.ndarray | None:
    """(C',) bool: the corners of ``after`` (the clipper's output) that clipping created,
    None when it created none.

    The clipper keeps the corners it is given, in order, and appends the
    corners of the polygons it clipped: those it copied from inside keep their
    gl_Position exactly (they are not created), the intersections with the
    planes are new.  A corner is matched bit for bit; one that matches no
    input corner counts as created.
    """
    n = len(before)
    if len(after) == n:
        return None
    created = np.zeros(len(after), bool)
    new = np.ascontiguousarray(after[n:])
    old = np.ascontiguousarray(before)
    if n == 0:
        created[n:] = True
        return created
    h_old, h_new = _row_hash(old), _row_hash(new)
    order = np.argsort(h_old, kind="stable")
    at = np.minimum(np.searchsorted(h_old[order], h_new), n - 1)
    candidate = order[at]
    same = (h_old[candidate] == h_new) & np.all(old[candidate].view(np.uint8) == new.view(np.uint8), axis=1)
    created[n:] = ~same
    return created


def _row_hash(rows: np.ndarray) -> np.ndarray:
    """(N,) uint64 hash of each row's bytes (rows of 8-byte multiples: 4 float32s or 4 float64s)."""
    words = rows.view(np.uint8).reshape(len(rows), -1).view(np.uint64)
    h = np.zeros(len(rows), np.uint64)
    for k in range(words.shape[1]):
        h = (h ^ words[:, k]) * np.uint64(0x100000001B3) + np.uint64(k + 1)
    return h


def triangles_of(indices: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 3) corner indices of the primitives' triangles: their fans (what the GPU draws)."""
    return indices[fan_triangles(indices, offsets)]


def corner_origin(corners: int, model_corners: tuple[int, ...] | None, created: np.ndarray | None) -> np.ndarray:
    """(C,) int64: the model each corner belongs to, -1 for a corner clipping created."""
    if model_corners is None:
        origin = np.zeros(corners, np.int64)
    else:
        origin = np.repeat(np.arange(len(model_corners), dtype=np.int64), model_corners)
    if created is not None:
        origin[created] = -1
    return origin


def silhouette_edges(win: np.ndarray, triangles: np.ndarray, origin: np.ndarray, cull: bool, subpixel_bits: int,
                     width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The silhouette edges of the drawn triangles, as (starts, ends) corner indices.

    Parameters
    ----------
    win : (C, 4) float          window x, y (y up), z, 1/w, as rasterized
    triangles : (T, 3) int64    corner indices
    origin : (C,) int64         :func:`corner_origin`
    cull : bool                 back faces are culled
    subpixel_bits : int         the grid the rasterizer snaps to
    width, height : int         the image's size (float32 rounding of window coordinates scales with it)

    Returns
    -------
    starts, ends : (S,) int64   every edge of a triangle that is drawn on one renderer and
                                perhaps not the other, and every edge of a surely drawn
                                triangle that no surely drawn triangle shares from the other side
    """
    xy = np.asarray(win[:, :2], np.float64)
    if len(triangles) == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty
    one = float(1 << subpixel_bits)
    scaled = xy * one  # exact: a power of two
    snapped = np.rint(scaled).astype(np.int64)  # the rasterizer's round half to even
    error_px = SNAP_ERROR_ULPS * U * (width + height + np.abs(xy).sum(axis=1))  # (C,) in pixels
    unstable = np.abs(scaled - np.floor(scaled) - 0.5) <= (error_px * one)[:, None]  # (C, 2)
    sign, never = _drawn(snapped, unstable, xy, error_px, triangles, cull)
    sure = sign != 0
    uncertain = ~sure & ~never

    starts = [triangles[uncertain].reshape(-1)]
    ends = [np.roll(triangles[uncertain], -1, axis=1).reshape(-1)]
    drawn = triangles[sure]
    if len(drawn):
        vid = _vertex_ids(snapped, origin, xy, unstable.any(axis=1))
        a, b = drawn.reshape(-1), np.roll(drawn, -1, axis=1).reshape(-1)
        side = np.repeat(sign[sure], 3)  # +1: the triangle lies left of a -> b
        va, vb = vid[a], vid[b]
        side = np.where(va < vb, side, -side)
        key = np.minimum(va, vb) * np.int64(vid.max() + 1) + np.maximum(va, vb)
        _, group = np.unique(key, return_inverse=True)
        group = group.reshape(-1)
        left = np.bincount(group, weights=side > 0)
        right = np.bincount(group, weights=side < 0)
        lone = ~((left > 0) & (right > 0))[group]
        starts.append(a[lone])
        ends.append(b[lone])
    return np.concatenate(starts).astype(np.int64), np.concatenate(ends).astype(np.int64)


def _drawn(snapped: np.ndarray, unstable: np.ndarray, xy: np.ndarray, error_px: np.ndarray, triangles: np.ndarray,
           cull: bool) -> tuple[np.ndarray, np.ndarray]:
    """(sign, never), (T,) each: the sign of twice the area (+1 counter-clockwise) of a triangle drawn
    whatever the rounding, 0 for the others; True for those drawn by none (:func:`_classify`)."""
    sign = np.empty(len(triangles), np.int8)
    never = np.empty(len(triangles), bool)
    _classify(snapped, unstable, xy, error_px, np.ascontiguousarray(triangles), cull, sign, never)
    return sign, never


@numba.njit(cache=True, parallel=True)
def _classify(snapped, unstable, xy, error_px, triangles, cull, sign, never):
    """Each triangle surely drawn, surely not, or neither, from twice its signed area.

    Moving corner v by d changes twice the area by d x (next - prev) to first
    order; with two or more corners moving, by a product of two moves more.
    On the snapped grid an unstable coordinate moves by one step: the change
    is at most sum |(next - prev)_y| over unstable x plus |(next - prev)_x|
    over unstable y, plus 8 when two corners move (exact, in integers).  In
    float positions every coordinate may move by its corner's error, and the
    float area rounds by a few units of its terms' size.
    """
    eps = np.finfo(np.float64).eps
    for t in numba.prange(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        area = ((snapped[b, 0] - snapped[a, 0]) * (snapped[c, 1] - snapped[a, 1])
                - (snapped[c, 0] - snapped[a, 0]) * (snapped[b, 1] - snapped[a, 1]))
        f_area = (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[c, 0] - xy[a, 0]) * (xy[b, 1] - xy[a, 1])
        slack = np.int64(0)
        moving = 0
        f_slack = 0.0
        e = 0.0
        size = 0.0
        for v in range(3):
            k, nxt, prv = triangles[t, v], triangles[t, (v + 1) % 3], triangles[t, (v + 2) % 3]
            if unstable[k, 0]:
                slack += abs(snapped[nxt, 1] - snapped[prv, 1])
            if unstable[k, 1]:
                slack += abs(snapped[nxt, 0] - snapped[prv, 0])
            if unstable[k, 0] or unstable[k, 1]:
                moving += 1
            f_slack += error_px[k] * (abs(xy[nxt, 0] - xy[prv, 0]) + abs(xy[nxt, 1] - xy[prv, 1]))
            e = max(e, error_px[k])
            size += abs(xy[k, 0]) + abs(xy[k, 1])
        if moving >= 2:
            slack += 8
        f_slack += 8 * e * e + 8 * eps * size * size
        if cull:
            sure = area > slack and f_area > f_slack
            never[t] = area + slack <= 0 and f_area + f_slack <= 0
        else:
            sure = abs(area) > slack and abs(f_area) > f_slack and (area > 0) == (f_area > 0)
            never[t] = False  # a float area is never surely 0
        sign[t] = (1 if area > 0 else -1) if sure else 0


def _vertex_ids(snapped: np.ndarray, origin: np.ndarray, xy: np.ndarray, unstable: np.ndarray) -> np.ndarray:
    """(C,) int64: one id per distinct (model, snapped x, snapped y); each created corner its own.

    A corner a GPU may snap a step away (``unstable``) is one vertex with another only where
    their window positions are the same bit for bit (copies of one vertex, which the GPU
    computes alike): two positions that snap together on the reference's grid may snap apart
    on the GPU's.
    """
    vid = _ids(snapped, np.where(unstable, -1, origin))
    if unstable.any():
        bits = np.ascontiguousarray(xy[unstable]).view(np.int64)
        own = _ids(bits, origin[unstable], packed=False)
        vid[unstable] = vid.max() + 1 + own
    return vid


def _ids(keys: np.ndarray, origin: np.ndarray, packed: bool = True) -> np.ndarray:
    """(C,) int64: one id per distinct (origin, keys[:, 0], keys[:, 1]); each origin -1 its own."""
    if not len(keys):
        return np.zeros(0, np.int64)
    lo = keys.min(axis=0)
    nx, ny = (keys.max(axis=0) - lo + 1).tolist() if packed else (2 ** 62, 2 ** 62)
    models = int(origin.max()) + 2
    if nx * ny * models < 2 ** 62:  # one packed key: one sort instead of three
        key = ((origin + 1) * ny + (keys[:, 1] - lo[1])) * nx + (keys[:, 0] - lo[0])
        order = np.argsort(key)
        k = key[order]
        new = np.ones(len(order), bool)
        new[1:] = k[1:] != k[:-1]
    else:
        order = np.lexsort((keys[:, 1], keys[:, 0], origin))
        s, o = keys[order], origin[order]
        new = np.ones(len(order), bool)
        new[1:] = (o[1:] != o[:-1]) | (s[1:, 0] != s[:-1, 0]) | (s[1:, 1] != s[:-1, 1])
    new |= origin[order] < 0
    vid = np.empty(len(order), np.int64)
    vid[order] = np.cumsum(new) - 1
    return vid
