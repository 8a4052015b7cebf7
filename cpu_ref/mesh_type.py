"""The Mesh type: polygons kept as polygons, with a normal at every corner.

This is the input-assembly stage shared by both backends. Polygons stay
polygons here, because the seed's vertex normals and flat shading are defined
on polygons; the fan split the GPU needs is :func:`.normals.fan_triangles`,
applied when the draw is assembled.  The terms (vertex, corner, polygon) are
those of :mod:`.normals`.

Where meshes come from sits above this module, so that nothing imports in a
circle: :mod:`.normals` (plain arrays) <- this module (the type) <-
:mod:`.solids` (the built-in solids) and :mod:`.obj` (OBJ files) <-
:mod:`.mesh` (``load_mesh``, which chooses between them, and its caches).
A mesh that ``load_mesh`` generated is pickled as the call that makes it
again (:func:`record_recipe`).
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .normals import newell_normals, polygon_centers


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
        # A mesh with a recipe (a generated built-in) travels by the call that makes it again,
        # instead of its arrays (see record_recipe).
        made = _RECIPES.get(self)
        if made is not None:
            return made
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


# How a mesh can be made again, for pickling: a function and its arguments, recorded by
# whoever made it (`.mesh.load_mesh`, for the generated built-ins); meshes of arrays
# (OBJ files, the caller's own) have none and travel with their arrays.
_RECIPES: weakref.WeakKeyDictionary[Mesh, tuple[Callable[..., Mesh], tuple]] = weakref.WeakKeyDictionary()


def record_recipe(mesh: Mesh, make: Callable[..., Mesh], *args) -> None:
    """Have `mesh` pickled as ``make(*args)``, a call that gives the same mesh again.

    Parameters
    ----------
    mesh : Mesh
    make : callable
        A module-level function (pickled by name), such as ``load_mesh``.
    *args
        Its arguments, themselves picklable.
    """
    _RECIPES[mesh] = (make, args)
