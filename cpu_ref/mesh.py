"""Meshes: the built-in solids and OBJ files, as polygons with corner normals.

This is the input-assembly stage shared by both backends. Polygons stay
polygons here, because the seed's vertex normals and flat shading are defined
on polygons; the fan split the GPU needs is `fan_triangles`, applied when the
draw is assembled.

Terms used throughout:

- a *vertex* is a row of ``positions``;
- a *corner* is one use of a vertex by one polygon, i.e. one entry of
  ``indices``; per-corner arrays (``corner_normals``) run parallel to it;
- polygon ``p`` is ``indices[offsets[p]:offsets[p + 1]]``, counter-clockwise
  seen from outside, with at least 3 corners.
"""

from __future__ import annotations

import collections
import difflib
import functools
import itertools
import pathlib
import re
import weakref
from dataclasses import dataclass

from ..runtime.jit_cache import numba  # numba, once its cache folder is settled
import numpy as np

from ..runtime import limits
from ..runtime.errors import InputError
from .float32 import FLOAT32_MAX
from .scene import NORMALS_MODES

PHI = (1.0 + np.sqrt(5.0)) / 2.0  # the golden ratio

# Largest icosphere level `load_mesh` accepts: level 8 is 1,310,720 triangles,
# already 5 per pixel of a 512x512 image; level 9 would be 5.2M, all sub-pixel.
MAX_SUBDIVISIONS = 8

BUILT_INS = f"cube, dodecahedron, icosphere:N (N = 0..{MAX_SUBDIVISIONS})"
BUILT_IN_NAMES = ("cube", "dodecahedron", "icosphere")

# How corner normals are made when a file gives none (OBJ ``vn``): the seed's
# average over the polygons sharing a vertex, each polygon's plane normal
# (scene.NORMALS_MODES), or a number, a crease angle in degrees (see `corner_normals`).
Normals = str | float

# A polygon joins a corner's average when the cosine between the two polygons'
# normals is >= cos(crease) - this.  Newell normals of planes at exactly the
# crease angle (the cube's faces at 90 degrees) give cosines off by rounding
# (~1e-16), and cos(radians(90)) is 6e-17, not 0: without slack "within the
# angle" would not include the angle itself.  It moves the crease by at most
# 1e-12 / sin(crease) radians (1.4e-6 rad at a crease of 0).
CREASE_COSINE_SLACK = 1e-12

# The largest OBJ index read: a mesh file of at most limits.MAX_FILE_BYTES["mesh"]
# holds fewer vertices than that, and every index fits int64.
MAX_OBJ_INDEX = 2**31 - 1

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


@dataclass(frozen=True, eq=False)
class Mesh:
    """A polygon mesh, polygons kept as polygons (not triangulated).

    The arrays are private read-only copies, so a mesh can be shared freely.

    Attributes
    ----------
    name : str
        The built-in name (``"icosphere:3"``) or the OBJ path.
    positions : (V, 3) float64
        Vertex positions in object space.
    indices : (M,) int64
        Polygon corners: polygon ``p`` is ``indices[offsets[p]:offsets[p + 1]]``,
        counter-clockwise seen from outside.
    offsets : (P + 1,) int64
        ``offsets[0] == 0``, ``offsets[-1] == M``, at least 3 corners per polygon.
    corner_normals : (M, 3) float64
        Unit normal at each polygon corner.
    """

    name: str
    positions: np.ndarray
    indices: np.ndarray
    offsets: np.ndarray
    corner_normals: np.ndarray

    def __post_init__(self) -> None:
        for field, dtype in (("positions", np.float64), ("indices", np.int64),
                             ("offsets", np.int64), ("corner_normals", np.float64)):
            array = np.array(getattr(self, field), dtype=dtype)  # a copy we own
            array.flags.writeable = False
            object.__setattr__(self, field, array)
        self._check_layout()

    def _check_layout(self) -> None:
        # Shapes are a programming contract between stages, hence ValueError.
        m = self.indices.shape[0]
        if self.positions.ndim != 2 or self.positions.shape[1] != 3:
            raise ValueError(f"positions must be (V, 3), got {self.positions.shape}")
        if self.indices.ndim != 1 or self.corner_normals.shape != (m, 3):
            raise ValueError(f"indices must be (M,) and corner_normals (M, 3), got "
                             f"{self.indices.shape} and {self.corner_normals.shape}")
        if self.offsets.ndim != 1 or self.offsets[0] != 0 or self.offsets[-1] != m:
            raise ValueError("offsets must run from 0 to len(indices)")
        if np.any(np.diff(self.offsets) < 3):
            raise ValueError("every polygon needs at least 3 corners")
        if m and (self.indices.min() < 0 or self.indices.max() >= len(self.positions)):
            raise ValueError("indices out of range of positions")

    def __reduce__(self):
        # A generated built-in travels by what it was made from (a check case's scene goes to a
        # worker process): the worker makes it, or finds it kept, instead of unpickling its arrays.
        made = _GENERATED.get(self)
        if made is not None:
            return load_mesh, (made[0], None, made[1])
        return Mesh, (self.name, self.positions, self.indices, self.offsets, self.corner_normals)

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return sum(a.nbytes for a in (self.positions, self.indices, self.offsets, self.corner_normals))

    @property
    def n_vertices(self) -> int:
        """V, the number of rows of `positions`."""
        return self.positions.shape[0]

    @property
    def n_polygons(self) -> int:
        """P, the number of polygons."""
        return self.offsets.shape[0] - 1

    def polygon(self, p: int) -> np.ndarray:
        """Vertex indices of polygon `p`, (k,) int64, in winding order."""
        return self.indices[self.offsets[p]:self.offsets[p + 1]]

    # What every frame of a mesh derives from it, made once: the arrays are read-only, so
    # the results cannot go stale (functools.cached_property writes the instance's __dict__,
    # which a frozen dataclass allows; pickling goes by __reduce__ and leaves them out).

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """(P, 3) float64, read-only: each polygon's plane normal (:func:`newell_normals`)."""
        return _read_only(newell_normals(self.positions, self.indices, self.offsets))

    @functools.cached_property
    def face_centers(self) -> np.ndarray:
        """(P, 3) float64, read-only: each polygon's centre (:func:`polygon_centers`)."""
        return _read_only(polygon_centers(self.positions, self.indices, self.offsets))

    @functools.cached_property
    def shared_vertex_normals(self) -> np.ndarray | None:
        """(V, 3) float64, read-only, if every corner of a vertex has the same normal (the
        seed's averaged vertex normals), else None (an OBJ with its own ``vn`` per corner)."""
        normals = np.zeros_like(self.positions)
        normals[self.indices] = self.corner_normals  # one corner's normal per vertex wins
        return _read_only(normals) if np.array_equal(normals[self.indices], self.corner_normals) else None


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


# --- choosing a mesh --------------------------------------------------------


def load_mesh(spec: "str | Mesh", base_dir: pathlib.Path | None = None,
              normals: Normals = "averaged") -> Mesh:
    """The mesh a model names; the one place meshes are loaded.

    Parameters
    ----------
    spec : str or Mesh
        ``"dodecahedron"``, ``"cube"``, ``"icosphere:N"`` (N in
        0..`MAX_SUBDIVISIONS`), or a path ending in ``.obj``.  A `Mesh` is
        returned as it is (its corner normals included; `normals` does not
        apply to it).
    base_dir : pathlib.Path, optional
        Directory a relative OBJ path is resolved against (the scene file's);
        the current directory when None. Absolute paths are used as given.
    normals : "averaged", "face" or a crease angle in degrees
        How the corner normals are made (`corner_normals`); OBJ ``vn``
        normals win when every corner names one.

    Raises
    ------
    InputError
        For an unknown name (with the nearest built-in suggested), a bad
        icosphere level, or an unusable OBJ file.
    """
    if isinstance(spec, Mesh):
        return spec
    key = _loaded_key(spec, base_dir, normals)
    mesh = _LOADED.get(key) if key is not None else None
    if mesh is None:
        mesh = _build_mesh(spec, base_dir, normals)
        if key is not None:
            _LOADED[key] = mesh
    if not spec.lower().endswith(".obj"):
        _GENERATED[mesh] = (spec, normals)
        _keep_generated(key, mesh)
    return mesh


# Meshes loaded and still held somewhere (a scene, a GPU vertex array), by what
# was asked for: the same built-in, or the same unchanged OBJ file, with the
# same normals gives the same Mesh again (meshes are immutable), so scenes and
# cases that name one mesh share its memory and its vertex arrays.
_LOADED: weakref.WeakValueDictionary[tuple, Mesh] = weakref.WeakValueDictionary()

# Generated built-ins and what they were made from (a spec and normals), for pickling.
_GENERATED: weakref.WeakKeyDictionary[Mesh, tuple] = weakref.WeakKeyDictionary()

# Generated built-ins are also kept after their last user lets go, most recently used
# last: ``check`` loads each case's meshes afresh (in its own process and in the
# case's worker), and icosphere:8 takes about a second to generate.  Up to this many
# bytes of arrays are kept (icosphere:8 is 145 MiB) and always the latest mesh; the
# arrays are read-only, so no caller can change what the next one gets.
KEPT_GENERATED_BYTES = 256 * 2**20
_KEPT: collections.OrderedDict[tuple, Mesh] = collections.OrderedDict()


def _keep_generated(key: tuple, mesh: Mesh) -> None:
    _KEPT[key] = mesh
    _KEPT.move_to_end(key)
    while len(_KEPT) > 1 and sum(m.nbytes for m in _KEPT.values()) > KEPT_GENERATED_BYTES:
        _KEPT.popitem(last=False)


def _loaded_key(spec: str, base_dir: pathlib.Path | None, normals: Normals) -> tuple | None:
    mode = normals if isinstance(normals, str) else float(normals)
    if not spec.lower().endswith(".obj"):
        return (spec, mode)
    path = pathlib.Path(spec) if base_dir is None else base_dir / spec
    try:
        stat = path.stat()
    except OSError:
        return None  # read_obj says why
    return (str(path.resolve()), stat.st_mtime_ns, stat.st_size, mode)


def _build_mesh(spec: str, base_dir: pathlib.Path | None, normals: Normals) -> Mesh:
    if spec == "dodecahedron":
        return dodecahedron(normals)
    if spec == "cube":
        return cube(normals)
    if spec == "icosphere" or spec.startswith("icosphere:"):
        return icosphere(_parse_subdivisions(spec), normals)
    if spec.lower().endswith(".obj"):
        # Joining an absolute path onto base_dir yields the absolute path.
        return read_obj(pathlib.Path(spec) if base_dir is None else base_dir / spec, normals)
    raise InputError(f"{spec!r} is not a built-in mesh ({BUILT_INS}) nor an .obj path{_did_you_mean(spec)}")


def _did_you_mean(spec: str) -> str:
    """``"; did you mean 'dodecahedron'?"`` for a near miss of a built-in name, else ``""``."""
    name, colon, level = spec.partition(":")
    near = difflib.get_close_matches(name.lower(), BUILT_IN_NAMES, n=1, cutoff=0.6)
    if not near:
        return ""
    suggestion = near[0]
    if suggestion == "icosphere":
        suggestion += colon + level if colon else ":N"
    return f"; did you mean '{suggestion}'?"


def _parse_subdivisions(spec: str) -> int:
    match = re.fullmatch(r"icosphere:([0-9]+)", spec)
    if match is None or int(match[1]) > MAX_SUBDIVISIONS:
        raise InputError(f"{spec!r}: write icosphere:N with N an integer "
                         f"in 0..{MAX_SUBDIVISIONS}")
    return int(match[1])


# --- built-in solids --------------------------------------------------------


def dodecahedron(normals: Normals = "averaged") -> Mesh:
    """The regular dodecahedron inscribed in the unit sphere.

    Vertex order (it fixes how pentagons are fanned, which Gouraud images
    show): the 8 cube corners ``(x, y, z)`` for x, y, z in (-1, 1), x
    outermost; then for a in (-1, 1), b in (-1, 1), a outermost, the three
    vertices ``(0, a/phi, b*phi)``, ``(a/phi, b*phi, 0)``, ``(a*phi, 0, b/phi)``;
    all scaled by 1/sqrt(3).

    Each pentagon is counter-clockwise seen from outside and starts at its
    lowest-numbered vertex; the 12 pentagons are ordered by their sorted
    vertex tuples.

    Returns
    -------
    Mesh
        20 vertices, 12 pentagons; with the default averaged normals, radial
        vertex normals.
    """
    positions = _dodecahedron_vertices() / np.sqrt(3.0)
    # The face directions of a dodecahedron are its dual's vertices.
    faces = _faces_around(positions, _icosahedron_vertices(), corners=5)
    return _mesh_from_faces("dodecahedron", positions, faces, normals)


def cube(normals: Normals = "averaged") -> Mesh:
    """The cube inscribed in the unit sphere.

    Vertices ``(x, y, z) / sqrt(3)`` for x, y, z in (-1, 1), x outermost; 6
    quads counter-clockwise seen from outside, each starting at its
    lowest-numbered vertex, ordered by their sorted vertex tuples.
    """
    positions = _cube_corners() / np.sqrt(3.0)
    directions = np.concatenate([np.eye(3), -np.eye(3)])
    return _mesh_from_faces("cube", positions, _faces_around(positions, directions, corners=4), normals)


def icosphere(subdivisions: int, normals: Normals = "averaged") -> Mesh:
    """A geodesic sphere: the icosahedron with each triangle split in 4, repeatedly.

    The base icosahedron has its 12 vertices on the unit sphere in the order
    ``(0, a*phi, b)``, ``(a*phi, b, 0)``, ``(b, 0, a*phi)`` for a in (-1, 1),
    b in (-1, 1), a outermost (normalized); its 20 triangles start at their
    lowest vertex and are ordered by sorted vertex tuples. Each level replaces
    a triangle ``(a, b, c)`` by ``(a, ab, ca), (ab, b, bc), (ca, bc, c),
    (ab, bc, ca)``, where the edge midpoints are pushed onto the unit sphere,
    shared by both triangles of an edge, and appended in order of
    ``(lower, higher)`` vertex index of their edge.

    Parameters
    ----------
    subdivisions : int
        Number of levels N >= 0.
    normals : "averaged", "face" or a crease angle in degrees

    Returns
    -------
    Mesh
        ``10 * 4**N + 2`` vertices and ``20 * 4**N`` triangles, counter-clockwise
        seen from outside.
    """
    if subdivisions < 0:
        raise ValueError(f"subdivisions must be >= 0, got {subdivisions}")
    base = _icosahedron_vertices()
    positions = base / np.linalg.norm(base, axis=1, keepdims=True)
    # The face directions of an icosahedron are its dual's vertices.
    triangles = _faces_around(positions, _dodecahedron_vertices(), corners=3)
    for _ in range(subdivisions):
        positions, triangles = _split_triangles(positions, triangles)
    return _mesh_from_faces(f"icosphere:{subdivisions}", positions, triangles, normals)


def _cube_corners() -> np.ndarray:
    """(8, 3) float64: (x, y, z) for x, y, z in (-1, 1), x outermost."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def _dodecahedron_vertices() -> np.ndarray:
    """(20, 3) float64: the contract's dodecahedron, unscaled (radius sqrt(3))."""
    rest = [[(0.0, a / PHI, b * PHI), (a / PHI, b * PHI, 0.0), (a * PHI, 0.0, b / PHI)]
            for a, b in itertools.product((-1.0, 1.0), repeat=2)]
    return np.concatenate([_cube_corners(), np.reshape(rest, (12, 3))])


def _icosahedron_vertices() -> np.ndarray:
    """(12, 3) float64: the icosahedron dual to the contract's dodecahedron, unnormalized.

    The cyclic permutations of (0, a*phi, b): each points at the centre of
    one dodecahedron pentagon, and each dodecahedron vertex at the centre of
    one of its triangles.
    """
    return np.array([v for a, b in itertools.product((-1.0, 1.0), repeat=2)
                     for v in ((0.0, a * PHI, b), (a * PHI, b, 0.0), (b, 0.0, a * PHI))])


def _faces_around(positions: np.ndarray, directions: np.ndarray, corners: int) -> np.ndarray:
    """Faces of a convex solid centred on the origin, from its face directions.

    Parameters
    ----------
    positions : (V, 3) float64
        The solid's vertices.
    directions : (F, 3) float64
        One outward direction per face (any length).
    corners : int
        k, the number of vertices on every face.

    Returns
    -------
    (F, k) int64
        Face f is the k vertices furthest along ``directions[f]``, sorted
        counter-clockwise seen from outside, rotated to start at the lowest
        vertex; faces ordered by their sorted vertex tuples.
    """
    normals = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    faces = np.argsort(-(normals @ positions.T), axis=1)[:, :corners]
    # Angles about the normal in the right-handed frame (e1, n x e1, n), so
    # increasing angle is counter-clockwise seen from the normal's tip.
    spokes = positions[faces] - positions[faces].mean(axis=1, keepdims=True)
    e1 = spokes[:, :1]
    e2 = np.cross(normals[:, None], e1)
    angles = np.arctan2(np.sum(spokes * e2, axis=2), np.sum(spokes * e1, axis=2))
    faces = np.take_along_axis(faces, np.argsort(angles, axis=1), axis=1)
    start = np.argmin(faces, axis=1)[:, None]
    faces = np.take_along_axis(faces, (start + np.arange(corners)) % corners, axis=1)
    keys = np.sort(faces, axis=1)
    return faces[np.lexsort(keys.T[::-1])]


def _split_triangles(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One icosphere level: each triangle into 4, midpoints on the unit sphere.

    Parameters
    ----------
    positions : (V, 3) float64
    triangles : (T, 3) int64

    Returns
    -------
    positions : (V + E, 3) float64
        The old vertices, then one per edge in order of (lower, higher) index.
    triangles : (4T, 3) int64
        The four children of triangle t at rows 4t .. 4t + 3.
    """
    v = positions.shape[0]
    a, b, c = triangles.T
    edges = np.stack([np.stack([a, b], 1), np.stack([b, c], 1), np.stack([c, a], 1)])
    lo, hi = edges.min(axis=2), edges.max(axis=2)
    # Both triangles of an edge map it to one key, so they share its midpoint.
    keys, edge_ids = np.unique(lo * v + hi, return_inverse=True)
    lo_u, hi_u = np.divmod(keys, v)
    midpoints = positions[lo_u] + positions[hi_u]
    midpoints /= np.linalg.norm(midpoints, axis=1, keepdims=True)
    ab, bc, ca = v + edge_ids.reshape(3, -1)
    children = np.stack([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                         np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)], axis=1)
    return np.concatenate([positions, midpoints]), children.reshape(-1, 3)


def _mesh_from_faces(name: str, positions: np.ndarray, faces: np.ndarray, normals: Normals) -> Mesh:
    """A mesh of equal-sized faces, (P, k) int64, with corner normals made as `normals` says."""
    indices = faces.reshape(-1).astype(np.int64)
    offsets = np.arange(faces.shape[0] + 1, dtype=np.int64) * faces.shape[1]
    return Mesh(name, positions, indices, offsets, corner_normals(positions, indices, offsets, normals))


# --- polygon geometry (vectorized over all polygons) ------------------------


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
    owner = _corner_polygons(offsets)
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


def _corner_polygons(offsets: np.ndarray) -> np.ndarray:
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


def _degenerate_polygons(positions: np.ndarray, indices: np.ndarray,
                         offsets: np.ndarray) -> np.ndarray:
    """(P,) bool: polygons too small against their own size to have a normal."""
    spokes = _corners_from_center(positions, indices, offsets)
    radii2 = np.maximum.reduceat(np.sum(spokes * spokes, axis=1), offsets[:-1])
    lengths = np.linalg.norm(_newell_vectors(spokes, offsets), axis=1)
    return ~(lengths >= DEGENERATE_AREA * radii2)  # also true when radius is 0


# --- OBJ files --------------------------------------------------------------


class _LineError(Exception):
    """What is wrong with one OBJ line; `read_obj` adds the path and line."""


@dataclass(frozen=True, eq=False)
class _ObjData:
    """An OBJ file's geometry as read, before its references are checked.

    Vertex and normal indices are 0-based with negative (relative) references
    resolved; normal index -1 means the corner names none.
    """

    positions: np.ndarray  # (V, 3) float64
    position_lines: np.ndarray  # (V,) int64, the `v` line of each vertex
    normals: np.ndarray  # (N, 3) float64, as written
    indices: np.ndarray  # (M,) int64
    normal_indices: np.ndarray  # (M,) int64
    offsets: np.ndarray  # (P + 1,) int64
    face_lines: np.ndarray  # (P,) int64, the `f` line of each polygon
    groups: np.ndarray  # (P,) int64, smoothing group: SMOOTHING_OFF, SMOOTHING_DEFAULT or s N


def read_obj(path: pathlib.Path, normals: Normals = "averaged") -> Mesh:
    """Read a Wavefront OBJ file's polygons.

    Reads ``v x y z [w]`` (also the common ``v x y z r g b`` with vertex
    colours; w and colours are ignored), ``vn x y z`` and ``f`` lines with
    corners ``v``, ``v/t``, ``v//n`` or ``v/t/n``; indices count from 1, and
    negative ones count back from the last vertex (normal) read before the
    line. Positive vertex indices may refer forward. Texture indices must be
    integers and are otherwise ignored, as are every other keyword, comments
    (``#`` to the end of the line) and blank lines.

    Smoothing groups: ``s N`` (N > 0) puts the faces that follow in group N,
    ``s off`` or ``s 0`` in no group (each keeps its plane normal); faces
    before the first ``s`` line form one group of their own, so a file
    without ``s`` lines smooths all its faces together.

    Faces are counter-clockwise seen from outside and kept as polygons. If
    every corner of every face names a normal, those (normalized) are the
    corner normals, whatever `normals` says; otherwise `corner_normals`
    makes them, honouring the smoothing groups.

    Parameters
    ----------
    path : pathlib.Path
    normals : "averaged", "face" or a crease angle in degrees

    Returns
    -------
    Mesh
        Named after `path`; positions and their order as in the file,
        including vertices no face uses.

    Raises
    ------
    InputError
        One line, ``path:line: what``, for an unreadable file, a malformed
        ``v``/``vn``/``f`` line, a zero-length normal, a face with fewer than 3
        corners, an index of 0 or out of range, a face that repeats a vertex or
        has zero area, a file without faces, a malformed ``s`` line, or a
        vertex whose polygons' normals cancel.
    """
    data = _parse_obj(path, _read_text(path))
    _check_references(path, data)
    _check_polygons(path, data)
    if np.all(data.normal_indices >= 0):
        named = data.normals[data.normal_indices]
        corner_normals = named / np.linalg.norm(named, axis=1, keepdims=True)
    else:
        corner_normals = _checked_corner_normals(path, data, normals)
    return Mesh(str(path), data.positions, data.indices, data.offsets, corner_normals)


def _read_text(path: pathlib.Path) -> str:
    raw = limits.read_user_file(path, "mesh")  # a regular file of at most MAX_FILE_BYTES["mesh"]
    # Comments and names may be in any encoding; the data we read is ASCII.
    return raw.decode("utf-8", errors="replace")


def _parse_obj(path: pathlib.Path, text: str) -> _ObjData:
    """Read every line; only per-line errors are found here."""
    positions, position_lines, normals, n_texcoords = [], [], [], 0
    indices, normal_indices, sizes, face_lines, groups = [], [], [], [], []
    group = SMOOTHING_DEFAULT
    for line_no, line in enumerate(text.split("\n"), start=1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        keyword, args = fields[0], fields[1:]
        try:
            if keyword == "v":
                positions.append(_parse_position(args))
                position_lines.append(line_no)
            elif keyword == "vn":
                normals.append(_parse_normal(args))
            elif keyword == "vt":
                n_texcoords += 1  # only to resolve relative texture indices
            elif keyword == "f":
                corners = _parse_face(args, (len(positions), n_texcoords, len(normals)))
                indices += [v for v, _ in corners]
                normal_indices += [n for _, n in corners]
                sizes.append(len(corners))
                face_lines.append(line_no)
                groups.append(group)
            elif keyword == "s":
                group = _parse_smoothing_group(args)
        except _LineError as exc:
            raise InputError(f"{path}:{line_no}: {exc}") from None
    if not sizes:
        raise InputError(f"{path}: no faces (the file has no 'f' lines)")
    return _ObjData(
        positions=np.array(positions, dtype=np.float64).reshape(-1, 3),
        position_lines=np.array(position_lines, dtype=np.int64),
        normals=np.array(normals, dtype=np.float64).reshape(-1, 3),
        indices=np.array(indices, dtype=np.int64),
        normal_indices=np.array(normal_indices, dtype=np.int64),
        offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        face_lines=np.array(face_lines, dtype=np.int64),
        groups=np.array(groups, dtype=np.int64),
    )


def _parse_numbers(keyword: str, args: list[str]) -> list[float]:
    values = []
    for text in args:
        try:
            value = float(text)
        except ValueError:
            raise _LineError(f"{keyword}: {text!r} is not a number") from None
        if not np.isfinite(value):
            raise _LineError(f"{keyword}: {text!r} is not finite")
        if abs(value) > FLOAT32_MAX:  # the GPU reads every coordinate as float32: it would be inf there
            raise _LineError(f"{keyword}: {text!r} is beyond float32's largest value {FLOAT32_MAX:.4g}")
        values.append(value)
    return values


def _parse_position(args: list[str]) -> list[float]:
    # 4 values carry a rational weight, 6 a vertex colour: neither matters here.
    if len(args) not in (3, 4, 6):
        raise _LineError(f"v needs x y z (optionally w, or r g b), got {len(args)} values")
    return _parse_numbers("v", args)[:3]


def _parse_smoothing_group(args: list[str]) -> int:
    if len(args) != 1:
        raise _LineError(f"s needs one group number or 'off', got {len(args)} values")
    if args[0].lower() == "off":
        return SMOOTHING_OFF
    if not (args[0].isascii() and args[0].isdigit()) or int(args[0]) > MAX_OBJ_INDEX:
        raise _LineError(f"s: {args[0][:24]!r} is not a group number (0, 1, 2, ... {MAX_OBJ_INDEX}) or 'off'")
    return int(args[0])


def _parse_normal(args: list[str]) -> list[float]:
    if len(args) != 3:
        raise _LineError(f"vn needs x y z, got {len(args)} values")
    normal = _parse_numbers("vn", args)
    if not np.linalg.norm(normal) > 0.0:
        raise _LineError("vn has zero length")
    return normal


def _parse_face(args: list[str], counts: tuple[int, int, int]) -> list[tuple[int, int]]:
    """Corners of one ``f`` line as (vertex, normal or -1), 0-based.

    `counts` are the vertices, texture coordinates and normals read so far.
    """
    if len(args) < 3:
        raise _LineError(f"face has {len(args)} corners (a polygon needs at least 3)")
    return [_parse_corner(token, *counts) for token in args]


def _parse_corner(token: str, n_positions: int, n_texcoords: int,
                  n_normals: int) -> tuple[int, int]:
    parts = token.split("/")
    well_formed = parts[0] != "" and (len(parts) == 1 or (len(parts) == 2 and parts[1] != "")
                                      or (len(parts) == 3 and parts[2] != ""))
    if not well_formed:
        raise _LineError(f"face corner {token!r} is not v, v/t, v//n or v/t/n")
    vertex = _resolve(parts[0], n_positions, "face index", "vertices")
    if len(parts) > 1 and parts[1] != "":
        _resolve(parts[1], n_texcoords, "face texture index", "texture coordinates")
    normal = _resolve(parts[2], n_normals, "face normal index", "normals") if len(parts) == 3 else -1
    return vertex, normal


def _resolve(text: str, count_before: int, what: str, plural: str) -> int:
    """A 1-based or negative OBJ index as 0-based; positive ones unchecked above."""
    try:
        index = int(text)
    except ValueError:
        raise _LineError(f"{what} {text!r} is not an integer") from None
    if abs(index) > MAX_OBJ_INDEX:  # past int64 it could not even be stored; no file has this many
        raise _LineError(f"{what} {text[:24]}{'...' if len(text) > 24 else ''} is out of range "
                         f"(more than {MAX_OBJ_INDEX} {plural})")
    if index == 0:
        raise _LineError(f"{what} 0 is invalid (OBJ indices count from 1)")
    if index > 0:
        return index - 1  # may refer forward: checked once the file is read
    if -index > count_before:
        raise _LineError(f"{what} {index} out of range ({count_before} {plural} precede this line)")
    return count_before + index


def _check_references(path: pathlib.Path, data: _ObjData) -> None:
    """Positive indices against the whole file's vertex and normal counts."""
    for refs, count, what, plural in ((data.indices, len(data.positions), "face index", "vertices"),
                                      (data.normal_indices, len(data.normals),
                                       "face normal index", "normals")):
        bad = np.flatnonzero(refs >= count)
        if bad.size:
            line = _line_of_corner(data, bad[0])
            raise InputError(f"{path}:{line}: {what} {refs[bad[0]] + 1} out of range "
                             f"(the file has {count} {plural})")


def _check_polygons(path: pathlib.Path, data: _ObjData) -> None:
    """Faces that repeat a vertex or have no area have no usable normal."""
    polygon_of = _corner_polygons(data.offsets)
    order = np.lexsort((data.indices, polygon_of))  # by polygon, then vertex
    vertex, polygon = data.indices[order], polygon_of[order]
    repeats = np.flatnonzero((vertex[1:] == vertex[:-1]) & (polygon[1:] == polygon[:-1]))
    if repeats.size:
        line = data.face_lines[polygon[repeats[0]]]
        raise InputError(f"{path}:{line}: face uses vertex {vertex[repeats[0]] + 1} twice")
    degenerate = np.flatnonzero(_degenerate_polygons(data.positions, data.indices, data.offsets))
    if degenerate.size:
        line = data.face_lines[degenerate[0]]
        raise InputError(f"{path}:{line}: face has zero area, so no plane normal")


def _checked_corner_normals(path: pathlib.Path, data: _ObjData, normals: Normals) -> np.ndarray:
    """`corner_normals`, refusing a corner whose polygons' normals cancel."""
    result = corner_normals(data.positions, data.indices, data.offsets, normals, data.groups)
    cancelled = np.flatnonzero(~np.any(result, axis=1))
    if cancelled.size:
        v = data.indices[cancelled[0]]
        raise InputError(f"{path}:{data.position_lines[v]}: vertex {v + 1} has no normal: "
                         f"the polygons sharing it face opposite ways (add vn normals)")
    return result


def _line_of_corner(data: _ObjData, corner: int) -> int:
    polygon = np.searchsorted(data.offsets, corner, side="right") - 1
    return int(data.face_lines[polygon])
