"""Homogeneous clipping in clip space, before the perspective divide.

Polygons are clipped against the near plane (z >= -w, which also keeps
w > 0 so that geometry behind the eye cannot wrap around), the far plane
(z <= w), or with reversed depth (clip z in [0, w], GL_ZERO_TO_ONE) against
near z <= w (which keeps w >= near > 0) and far z >= 0, and a guard band |x|, |y| <= G w far outside the viewport, which
bounds window coordinates so the rasterizer's fixed-point arithmetic cannot
overflow.  Inside the viewport the guard band changes nothing, as on the GPU.

Clipped vertices interpolate varyings linearly in clip space, which is exact
for perspective-correct ("smooth") varyings; screen-linear ("noperspective")
ones are interpolated at the window-space parameter instead, as the GL spec
requires, and "flat" ones are equal at every corner of a polygon already.
"""

from __future__ import annotations

from ..runtime.jit_cache import numba  # numba, once its first kernel runs
import numpy as np

from .geometry import Primitives
from .raster import NOPERSPECTIVE

# Guard band half-width in pixels: window |x|, |y| stay below about 2^20 pixels,
# so fixed-point products in the rasterizer stay below 2^60.
GUARD_BAND_PIXELS = float(1 << 20)


def clip_planes(width: int, height: int, dtype, depth: str = "standard") -> np.ndarray:
    """(6, 4) plane coefficients c such that a clip-space vertex v is inside when c . v >= 0.

    depth : "standard" (clip z in [-w, w]) | "reversed" (z in [0, w], near at z = w)
    """
    gx = GUARD_BAND_PIXELS / (width / 2.0)
    gy = GUARD_BAND_PIXELS / (height / 2.0)
    near_far = ([[0, 0, -1, 1], [0, 0, 1, 0]] if depth == "reversed"  # near: w - z >= 0; far: z >= 0
                else [[0, 0, 1, 1], [0, 0, -1, 1]])  # near: z + w >= 0; far: w - z >= 0
    return np.array(
        [
            *near_far,
            [-1, 0, 0, gx],  # guard band right
            [1, 0, 0, gx],  # left
            [0, -1, 0, gy],  # top
            [0, 1, 0, gy],  # bottom
        ],
        dtype=dtype,
    )


def clip(position: np.ndarray, varyings: np.ndarray, qual: np.ndarray, prims: Primitives, planes: np.ndarray):
    """Clip primitives; returns the new corner arrays and primitives.

    Parameters
    ----------
    position : (C, 4) float   gl_Position per corner
    varyings : (C, K) float
    qual : (K,) int64         raster.SMOOTH / NOPERSPECTIVE / FLAT per component
    prims : Primitives
    planes : (6, 4) float     from :func:`clip_planes`

    Returns
    -------
    position : (C', 4), varyings : (C', K), prims : Primitives
        Primitives wholly inside are kept as they are (same corners, same order);
        those wholly outside one plane are dropped; the rest are replaced by
        their clipped polygons, whose new corners are appended.
    """
    if _certainly_inside(position, planes):  # the usual case: nothing to clip, no product formed
        return position, varyings, prims
    return _clip_uncertain(position, varyings, qual, prims, planes)


# A corner is certainly inside a plane when its distance, as computed here, exceeds
# CERTAIN_ULPS units of roundoff of the sum of |terms|: a 4-term dot product in any
# order, with or without fused multiply-adds (as BLAS forms position @ planes.T), is
# within 4 such units of the exact one, so every evaluation then finds it >= 0 (16
# leaves room for the rounding of the sum of |terms| itself).  UNDERFLOW_SLACK
# covers terms that underflow, which the relative bound does not.
CERTAIN_ULPS = 16
UNDERFLOW_SLACK = 2.0 ** -100


def _certainly_inside(position: np.ndarray, planes: np.ndarray) -> bool:
    """Whether every corner is inside every plane by more than any rounding of the
    distance could take back, so that :func:`_clip_uncertain` would keep them all.

    Each of :func:`clip_planes`'s planes has two nonzero coefficients, and only
    those terms are formed (a zero coefficient's term is exactly 0, unless the
    coordinate is inf or NaN, and then a plane that reads it is not certain);
    other planes are never certain here, and the distances decide.
    """
    if len(position) == 0:
        return True
    nonzero = planes != 0
    if not ((nonzero.sum(axis=1) <= 2).all() and nonzero.any(axis=0).all()):
        return False
    columns = np.argsort(~nonzero, axis=1, kind="stable")[:, :2].astype(np.int64)  # the nonzero ones first
    coefficients = np.take_along_axis(planes, columns, axis=1).astype(position.dtype)
    ft = position.dtype.type
    margin = ft(CERTAIN_ULPS * np.finfo(position.dtype).eps / 2)
    return _count_uncertain(np.ascontiguousarray(position), coefficients, columns, margin, ft(UNDERFLOW_SLACK)) == 0


CHUNK = 4096  # corners per task: each task's corners stay in cache across the planes


@numba.njit(cache=True, parallel=True)
def _count_uncertain(position, coefficients, columns, margin, slack):
    """(corner, plane) pairs whose distance is not certainly >= 0 (NaN and inf included).

    coefficients, columns : (planes, 2)  each plane's two terms.  A plane at a
    time over a chunk of corners, without branches.
    """
    n = position.shape[0]
    chunks = (n + CHUNK - 1) // CHUNK
    counts = np.zeros(chunks, np.int64)
    for chunk in numba.prange(chunks):
        lo = chunk * CHUNK
        hi = min(lo + CHUNK, n)
        count = 0
        for p in range(coefficients.shape[0]):
            a, b = coefficients[p, 0], coefficients[p, 1]
            i, j = columns[p, 0], columns[p, 1]
            for k in range(lo, hi):
                ta, tb = a * position[k, i], b * position[k, j]
                count += not ta + tb > margin * (abs(ta) + abs(tb)) + slack
        counts[chunk] = count
    return counts.sum()


def _clip_uncertain(position: np.ndarray, varyings: np.ndarray, qual: np.ndarray, prims: Primitives,
                    planes: np.ndarray):
    """:func:`clip` once some corner may be outside: the plane distances decide."""
    distance = position @ planes.T  # (C, 6)
    outside = distance < 0
    if not outside.any():  # the usual case: nothing to clip
        return position, varyings, prims
    per_corner = outside[prims.indices]  # (M, 6)
    any_out = np.logical_or.reduceat(per_corner, prims.offsets[:-1], axis=0).any(axis=1)
    all_out = np.logical_and.reduceat(per_corner, prims.offsets[:-1], axis=0).any(axis=1)
    if not any_out.any():
        return position, varyings, prims

    counts = np.diff(prims.offsets)
    keep = ~any_out
    kept_idx = prims.indices[np.repeat(keep, counts)]
    new_pos, new_var, new_counts = [], [], []
    n_corners = len(position)
    for p in np.flatnonzero(any_out & ~all_out):
        corners = prims.indices[prims.offsets[p]:prims.offsets[p + 1]]
        poly_pos, poly_var = _clip_polygon(position[corners], varyings[corners], qual, planes)
        if len(poly_pos) >= 3:
            new_pos.append(poly_pos)
            new_var.append(poly_var)
            new_counts.append(len(poly_pos))

    added = sum(new_counts)
    indices = np.concatenate([kept_idx, np.arange(n_corners, n_corners + added, dtype=np.int64)])
    all_counts = np.concatenate([counts[keep], np.array(new_counts, dtype=np.int64)])
    offsets = np.concatenate([[0], np.cumsum(all_counts)]).astype(np.int64)
    if added:
        position = np.concatenate([position, *new_pos])
        varyings = np.concatenate([varyings, *new_var])
    return position, varyings, Primitives(indices, offsets)


def _clip_polygon(pos: np.ndarray, var: np.ndarray, qual: np.ndarray, planes: np.ndarray):
    """Sutherland-Hodgman against each plane in turn; (n, 4), (n, K) -> (m, 4), (m, K)."""
    screen_linear = qual == NOPERSPECTIVE
    for plane in planes:
        if len(pos) == 0:
            break
        d = pos @ plane
        out_pos, out_var = [], []
        for a in range(len(pos)):
            b = (a + 1) % len(pos)
            if d[a] >= 0:
                out_pos.append(pos[a])
                out_var.append(var[a])
            if (d[a] >= 0) != (d[b] >= 0):
                t = d[a] / (d[a] - d[b])
                p = pos[a] + t * (pos[b] - pos[a])
                # Screen-linear varyings use the window-space parameter s = t w_b / w(t).
                s = t * pos[b, 3] / p[3]
                tv = np.where(screen_linear, s, t)
                out_pos.append(p)
                out_var.append(var[a] + tv * (var[b] - var[a]))
        pos = np.array(out_pos, dtype=pos.dtype).reshape(-1, 4)
        var = np.array(out_var, dtype=var.dtype).reshape(-1, var.shape[1])
    return pos, var
