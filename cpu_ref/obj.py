"""Wavefront OBJ files: the reader (`read_obj`) and its line-by-line parser.

Imports the Mesh type (:mod:`.mesh_type`), the polygon geometry and normals
(:mod:`.normals`) and float32's largest value (:mod:`.float32`);
:mod:`.mesh`'s ``load_mesh`` reads a model's ``.obj`` path with it.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

from ..runtime import limits
from ..runtime.errors import InputError
from .float32 import FLOAT32_MAX
from .mesh_type import Mesh
from .normals import (SMOOTHING_DEFAULT, SMOOTHING_OFF, Normals, corner_normals, corner_polygons,
                      degenerate_polygons)

# The largest OBJ index read: a mesh file of at most limits.MAX_FILE_BYTES["mesh"]
# holds fewer vertices than that, and every index fits int64.
MAX_OBJ_INDEX = 2**31 - 1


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
    polygon_of = corner_polygons(data.offsets)
    order = np.lexsort((data.indices, polygon_of))  # by polygon, then vertex
    vertex, polygon = data.indices[order], polygon_of[order]
    repeats = np.flatnonzero((vertex[1:] == vertex[:-1]) & (polygon[1:] == polygon[:-1]))
    if repeats.size:
        line = data.face_lines[polygon[repeats[0]]]
        raise InputError(f"{path}:{line}: face uses vertex {vertex[repeats[0]] + 1} twice")
    degenerate = np.flatnonzero(degenerate_polygons(data.positions, data.indices, data.offsets))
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
