"""Polygon geometry and normals, vectorized over all polygons of a mesh.

Newell plane normals, polygon centres, the seed's vertex normals, the corner
normals a model's ``normals`` rule makes (averaged, face, or a crease angle,
honouring OBJ smoothing groups), and the fan split the GPU draws.  Everything
here works on plain arrays (``positions``, ``indices``, ``offsets``, as a
:class:`~.mesh_type.Mesh` holds them) and imports no other module of
cpu_ref: the Mesh type (:mod:`.mesh_type`), the built-in solids
(:mod:`.solids`), the OBJ reader (:mod:`.obj`) and `load_mesh`
(:mod:`.mesh`) build on it, in that order.

Terms used throughout:

- a *vertex* is a row of ``positions``;
- a *corner* is one use of a vertex by one polygon, i.e. one entry of
  ``indices``; per-corner arrays (``corner_normals``) run parallel to it;
- polygon ``p`` is ``indices[offsets[p]:offsets[p + 1]]``, counter-clockwise
  seen from outside, with at least 3 corners.
"""

from __future__ import annotations

from ..runtime.jit_cache import numba  # numba, once its cache folder is settled
import numpy as np

# How corner normals are made when a file gives none (OBJ ``vn``): the seed's
# average over the polygons sharing a vertex, or each polygon's plane normal
# (or a crease angle: a number, in degrees; see `corner_normals`).
NORMALS_MODES = ("averaged", "face")
# A model's ``normals``: one of NORMALS_MODES or a crease angle in degrees.
Normals = str | float

# A polygon joins a corner's average when the cosine between the two polygons'
# normals is >= cos(crease) - this.  Newell normals of planes at exactly the
# crease angle (the cube's faces at 90 degrees) give cosines off by rounding
# (~1e-16), and cos(radians(90)) is 6e-17, not 0: without slack "within the
# angle" would not include the angle itself.  It moves the crease by at most
# 1e-12 / sin(crease) radians (1.4e-6 rad at a crease of 0).
CREASE_COSINE_SLACK = 1e-12

# Smoothing group of a polygon that smooths with nothing (OBJ ``s off``, ``s 0``).
SMOOTHING_OFF = 0
# Smoothing group of polygons before a file's first ``s`` line: they smooth
# together, as every polygon of a file without ``s`` lines does.
SMOOTHING_DEFAULT = -1

# A polygon is degenerate when its Newell vector (twice its area) is shorter
# than this times its squared radius (largest corner distance from its centre).
# Float64 rounding in the cross products is ~1e-15 of the squared radius, so a
# Newell vector below 1e-12 of it would carry a relative error above 1e-3.
DEGENERATE_AREA = 1e-12

# A vertex normal is undefined when the sum of its polygons' unit normals is
# shorter than this. Summing a few unit vectors rounds at ~1e-16; any sum of
# real geometry (even a 179.99-degree fold) is many orders longer.
CANCELLED_NORMAL = 1e-12


def polygon_centers(positions: np.ndarray, indices: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Average of each polygon's vertices (where flat shading is evaluated).

    Parameters
    ----------
    positions : (V, 3) float64
    indices : (M,) int64
    offsets : (P + 1,) int64
        At least 3 corners per polygon.

    Returns
    -------
    (P, 3) float64
    """
    return _polygon_means(positions[indices], offsets)


def newell_normals(positions: np.ndarray, indices: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Unit plane normals by Newell's method.

    ``N = sum_i (p_i - c) x (p_(i+1) - c)``, c the polygon's centre: twice the
    area vector, well defined for non-planar polygons. Subtracting c changes
    nothing mathematically but avoids cancellation far from the origin.

    Parameters
    ----------
    positions : (V, 3) float64
    indices : (M,) int64
    offsets : (P + 1,) int64
        At least 3 corners per polygon, none of zero area (`read_obj` rejects
        those; their normal would be NaN).

    Returns
    -------
    (P, 3) float64
        Pointing to the side from which the polygon is counter-clockwise.
    """
    vectors = _newell_vectors(_corners_from_center(positions, indices, offsets), offsets)
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def vertex_normals(positions: np.ndarray, indices: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The seed's vertex normals: normalized, unweighted sum of polygon normals.

    Each polygon that uses a vertex adds its unit Newell normal once, whatever
    its area, angle or number of triangles.

    Parameters
    ----------
    positions : (V, 3) float64
    indices : (M,) int64
    offsets : (P + 1,) int64

    Returns
    -------
    (V, 3) float64
        Unit normals; (0, 0, 0) for a vertex no polygon uses, or whose
        polygons' normals cancel (`read_obj` rejects such files).
    """
    per_corner = np.repeat(newell_normals(positions, indices, offsets), np.diff(offsets), axis=0)
    # bincount is a scatter-add about ten times faster than np.add.at.
    sums = np.stack([np.bincount(indices, weights=per_corner[:, k], minlength=positions.shape[0])
                     for k in range(3)], axis=1)
    lengths = np.linalg.norm(sums, axis=1, keepdims=True)
    return np.divide(sums, lengths, out=np.zeros_like(sums), where=lengths >= CANCELLED_NORMAL)


def corner_normals(positions: np.ndarray, indices: np.ndarray, offsets: np.ndarray,
                   normals: Normals = "averaged", groups: np.ndarray | None = None) -> np.ndarray:
    """The normal at every polygon corner, made as a model's ``normals`` says.

    - ``"averaged"`` (the seed's rule): the normalized, unweighted sum of the
      unit normals of the polygons sharing the corner's vertex
      (`vertex_normals`).
    - ``"face"``: each corner gets its polygon's unit plane normal
      (`newell_normals`), so every polygon is lit as a plane.
    - a number, a crease angle in degrees: as ``"averaged"``, but a polygon
      takes part in a corner's sum only when its normal is within that angle
      (inclusive) of the corner's own polygon's normal.  0 gives ``"face"``,
      180 (or more) ``"averaged"``.

    Smoothing groups (OBJ ``s``) restrict the averaging further: a corner
    sums only over polygons of its own polygon's group, and a polygon in
    group `SMOOTHING_OFF` gets its plane normal.  ``"face"`` ignores them.

    Parameters
    ----------
    positions : (V, 3) float64
    indices : (M,) int64
    offsets : (P + 1,) int64
    normals : "averaged", "face" or a number in [0, 180]
    groups : (P,) int64, optional
        The smoothing group of each polygon; None: all in one group.

    Returns
    -------
    (M, 3) float64
        Unit normals; (0, 0, 0) where the polygons summed cancel (`read_obj`
        rejects such files).  Where a corner's sum holds its own polygon
        only, exactly that polygon's plane normal.
    """
    if isinstance(normals, str) and normals not in NORMALS_MODES:
        raise ValueError(f"normals must be one of {NORMALS_MODES} or a crease angle, got {normals!r}")
    crease = 180.0 if normals == "averaged" else 0.0 if normals == "face" else float(normals)
    grouped = groups is not None and np.any(groups != SMOOTHING_DEFAULT)
    if crease >= 180.0 and not grouped:  # the seed's rule, as it always was computed
        return vertex_normals(positions, indices, offsets)[indices]
    face = newell_normals(positions, indices, offsets)
    owner = corner_polygons(offsets)
    if normals == "face":
        return face[owner]
    # Corners sorted by vertex: the corners of one vertex form a run.
    order = np.argsort(indices, kind="stable")
    runs = np.flatnonzero(np.diff(indices[order], prepend=-1, append=-1)).astype(np.int64)
    limit = np.cos(np.radians(crease)) - CREASE_COSINE_SLACK if crease < 180.0 else -np.inf
    sums = np.zeros((indices.shape[0], 3))
    count = np.zeros(indices.shape[0], np.int64)
    no_groups = np.full(face.shape[0], SMOOTHING_DEFAULT, np.int64)
    _crease_sums(order, runs, owner, face, groups if grouped else no_groups, limit, sums, count)
    lengths = np.linalg.norm(sums, axis=1, keepdims=True)
    result = np.divide(sums, lengths, out=np.zeros_like(sums), where=lengths >= CANCELLED_NORMAL)
    alone = count == 1  # only its own polygon: its plane normal, exactly
    result[alone] = face[owner[alone]]
    return result


@numba.njit(cache=True)
def _crease_sums(order, runs, owner, face, groups, limit, sums, count):
    """For each corner, the sum of the unit normals of the polygons on its vertex that
    share its polygon's smoothing group (not SMOOTHING_OFF) and whose normal's dot
    product with its polygon's is >= limit; its own polygon always.  Time is the sum
    over vertices of (corners on it) squared; memory stays (M, 3)."""
    for r in range(runs.shape[0] - 1):
        for a in range(runs[r], runs[r + 1]):
            c = order[a]
            p = owner[c]
            for b in range(runs[r], runs[r + 1]):
                q = owner[order[b]]
                if q != p:
                    if groups[p] != groups[q] or groups[p] == SMOOTHING_OFF:
                        continue
                    if face[p, 0] * face[q, 0] + face[p, 1] * face[q, 1] + face[p, 2] * face[q, 2] < limit:
                        continue
                sums[c, 0] += face[q, 0]
                sums[c, 1] += face[q, 1]
                sums[c, 2] += face[q, 2]
                count[c] += 1


def fan_triangles(indices: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Split polygons into fans from their first corner, as the GPU draws them.

    Polygon corners ``c0 .. c(k-1)`` give triangles ``(c0, cj, c(j+1))`` for
    j = 1 .. k-2; exact for the convex polygons the contract expects.

    Parameters
    ----------
    indices : (M,) int64
    offsets : (P + 1,) int64
        At least 3 corners per polygon, ``offsets[-1] == M``.

    Returns
    -------
    (T, 3) int64
        *Corner* indices (positions into `indices` and into per-corner arrays
        such as ``corner_normals``), T = M - 2P, polygon by polygon. Vertex
        indices are ``indices[fan_triangles(indices, offsets)]``.
    """
    if offsets[-1] != indices.shape[0]:
        raise ValueError("offsets[-1] must equal len(indices)")
    fans = np.diff(offsets) - 2  # triangles per polygon
    first = np.repeat(offsets[:-1], fans)
    # j - 1 for each triangle: its rank within its own polygon's fan.
    rank = np.arange(first.shape[0]) - np.repeat(np.cumsum(fans) - fans, fans)
    return np.stack([first, first + rank + 1, first + rank + 2], axis=1).astype(np.int64)


def corner_polygons(offsets: np.ndarray) -> np.ndarray:
    """(M,) int64: the polygon each corner belongs to."""
    return np.repeat(np.arange(offsets.shape[0] - 1), np.diff(offsets))


def _corners_from_center(positions: np.ndarray, indices: np.ndarray,
                         offsets: np.ndarray) -> np.ndarray:
    """(M, 3) float64: each corner's position minus its polygon's centre."""
    corners = positions[indices]
    centers = _polygon_means(corners, offsets)
    return corners - np.repeat(centers, np.diff(offsets), axis=0)


def _polygon_means(corner_values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(P, 3) float64: the mean of (M, 3) per-corner values over each polygon."""
    sums = np.add.reduceat(corner_values, offsets[:-1], axis=0)
    return sums / np.diff(offsets)[:, None]


def _newell_vectors(spokes: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(P, 3) float64: Newell vectors (twice the area vector) from centred corners."""
    following = np.arange(1, spokes.shape[0] + 1)
    following[offsets[1:] - 1] = offsets[:-1]  # the last corner wraps to the first
    return np.add.reduceat(np.cross(spokes, spokes[following]), offsets[:-1], axis=0)


def degenerate_polygons(positions: np.ndarray, indices: np.ndarray,
                        offsets: np.ndarray) -> np.ndarray:
    """(P,) bool: polygons too small against their own size to have a normal."""
    spokes = _corners_from_center(positions, indices, offsets)
    radii2 = np.maximum.reduceat(np.sum(spokes * spokes, axis=1), offsets[:-1])
    lengths = np.linalg.norm(_newell_vectors(spokes, offsets), axis=1)
    return ~(lengths >= DEGENERATE_AREA * radii2)  # also true when radius is 0

