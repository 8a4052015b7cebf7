"""The built-in solids: the seed's dodecahedron, the cube and geodesic icospheres.

Each is made from its vertices alone (the faces are found from their
directions), in an order fixed by the docstrings, since the order decides how
polygons are fanned and so what Gouraud images show.  Imports the Mesh type
(:mod:`.mesh_type`) and the corner normals (:mod:`.normals`); :mod:`.mesh`'s
``load_mesh`` names these solids and keeps what it made.
"""

from __future__ import annotations

import itertools

import numpy as np

from .mesh_type import Mesh
from .normals import Normals, corner_normals

PHI = (1.0 + np.sqrt(5.0)) / 2.0  # the golden ratio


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
