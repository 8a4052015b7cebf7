"""Vertex input assembly: the vertex buffer both renderers draw.

Vertices are the mesh's own where every polygon sees the same vertex normal,
and per polygon corner otherwise, so that a corner can carry a normal of its
own (OBJ ``vn``) and flat shading can carry its polygon's centre and plane
normal.  Primitives index these vertices: either the mesh's polygons or
their fan triangles (v0, vk, vk+1), which is what the GPU draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh_type import Mesh
from .normals import fan_triangles


@dataclass(frozen=True)
class Primitives:
    """Polygons over corner indices.

    indices : (M,) int64   corner indices; primitive p is indices[offsets[p]:offsets[p+1]]
    offsets : (P + 1,) int64
    """

    indices: np.ndarray
    offsets: np.ndarray

    @property
    def count(self) -> int:
        return len(self.offsets) - 1

    @classmethod
    def triangles(cls, tris: np.ndarray) -> "Primitives":
        """From (T, 3) corner indices."""
        return cls(tris.reshape(-1).astype(np.int64), np.arange(0, 3 * len(tris) + 1, 3, dtype=np.int64))


@dataclass(frozen=True)
class VertexInputs:
    """Per-corner attributes (object space, float64) and the primitives over them.

    attributes : {"in_position": (C, 3), "in_normal": (C, 3)[, "in_face_center": (C, 3)]},
                 C vertices (mesh vertices or polygon corners)
    primitives : Primitives
    """

    attributes: dict[str, np.ndarray]
    primitives: Primitives


def _corner_polygon(mesh: Mesh) -> np.ndarray:
    """(M,) int64: the polygon each corner belongs to."""
    return np.repeat(np.arange(mesh.n_polygons, dtype=np.int64), np.diff(mesh.offsets))


def vertex_inputs(mesh: Mesh, attributes: tuple[str, ...], primitive: str = "triangles") -> VertexInputs:
    """Build the attributes a program reads and the primitives to draw.

    Vertices are shared between polygons where that changes nothing (each
    vertex has one normal, and the program does not read per-polygon
    attributes), so the vertex stage runs once per mesh vertex; otherwise they
    are per polygon corner.

    Parameters
    ----------
    mesh : Mesh
    attributes : names the program reads (``Program.attributes``)
    primitive : "triangles" (fan split, as on the GPU) or "polygons" (the seed's n-gon fill)
    """
    flat = "in_face_center" in attributes
    shared = None if flat else mesh.shared_vertex_normals
    if shared is not None:
        attrs = {"in_position": mesh.positions, "in_normal": shared}
        vertex_of_corner = mesh.indices.astype(np.int64)
    else:
        attrs = {"in_position": mesh.positions[mesh.indices], "in_normal": mesh.corner_normals}
        if flat:
            owner = _corner_polygon(mesh)
            attrs["in_normal"] = mesh.face_normals[owner]
            attrs["in_face_center"] = mesh.face_centers[owner]
        vertex_of_corner = np.arange(len(mesh.indices), dtype=np.int64)
    if primitive == "polygons":
        prims = Primitives(vertex_of_corner, mesh.offsets.astype(np.int64))
    else:
        prims = Primitives.triangles(vertex_of_corner[fan_triangles(vertex_of_corner, mesh.offsets)])
    return VertexInputs(attrs, prims)
