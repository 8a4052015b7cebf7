"""Choosing a mesh: `load_mesh`, the one place meshes are loaded, and its caches.

A model names a built-in solid (:mod:`.solids`) or an OBJ file (:mod:`.obj`);
`load_mesh` makes or reads it once and gives the same immutable
:class:`~.mesh_type.Mesh` to every scene and case that names it again.  This
module is the top of the meshes' modules: :mod:`.normals` <- :mod:`.mesh_type`
<- :mod:`.solids`, :mod:`.obj` <- this one, so none imports in a circle.
"""

from __future__ import annotations

import collections
import difflib
import pathlib
import re
import weakref

from ..runtime.errors import InputError
from .mesh_type import Mesh, record_recipe
from .normals import Normals
from .obj import read_obj
from .solids import cube, dodecahedron, icosphere

# Largest icosphere level `load_mesh` accepts: level 8 is 1,310,720 triangles,
# already 5 per pixel of a 512x512 image; level 9 would be 5.2M, all sub-pixel.
MAX_SUBDIVISIONS = 8

BUILT_INS = f"cube, dodecahedron, icosphere:N (N = 0..{MAX_SUBDIVISIONS})"
BUILT_IN_NAMES = ("cube", "dodecahedron", "icosphere")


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
        # A check case's scene goes to a worker process: a generated built-in travels by
        # what it was made from, and the worker makes it, or finds it kept.
        record_recipe(mesh, load_mesh, spec, None, normals)
        _keep_generated(key, mesh)
    return mesh


# Meshes loaded and still held somewhere (a scene, a GPU vertex array), by what
# was asked for: the same built-in, or the same unchanged OBJ file, with the
# same normals gives the same Mesh again (meshes are immutable), so scenes and
# cases that name one mesh share its memory and its vertex arrays.
_LOADED: weakref.WeakValueDictionary[tuple, Mesh] = weakref.WeakValueDictionary()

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
