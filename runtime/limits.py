"""The limits on what phongref reads and renders, and the one way user files are read.

Every file a user names (a scene, an OBJ mesh, a GLSL file or one it
includes, a stored reference) may be something other than a file: a FIFO,
which blocks the reader until someone writes to it, a device such as
``/dev/zero``, which never ends, or a file far larger than anything the
program could use.  :func:`read_user_file` opens without blocking
(``O_NONBLOCK``), refuses anything but a regular file, and reads at most the
limit for that kind of file, so a bad path ends in one line, never a hang.

Image sizes are capped by one rule, :func:`image_side_error`, whichever way the
size arrives (a scene file, ``--size``, ``render(size=...)``, the pytest
fixture's ``image=``), and a frame is refused before any buffer is allocated
when its estimated memory exceeds what the machine has available
(:func:`check_frame_memory`).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import InputError

MiB = 1 << 20

# Largest files read, by kind.  A scene with the most lights a program takes
# (2728, see gpu.programs.STAGE_LIMITS) is about 200 KB of TOML; the built-in
# shaders are a few KB each.  Parsing an OBJ takes about 15 times its size in
# memory and 0.4 s per MB (icosphere:7 written as OBJ, 13.3 MB and 327,680
# triangles: 5.7 s, 200 MB above the interpreter's own), so a mesh of the
# largest size, some 3 million triangles, parses in under a minute in about 2 GB.
MAX_FILE_BYTES = {
    "scene file": 16 * MiB,
    "mesh": 128 * MiB,
    "shader file": 1 * MiB,
}

# Folders user files may also come from, os.pathsep-separated (the command line's
# --mesh-dir and --include-dir add to them): OBJ meshes besides the scene file's
# folder, #include files besides the including file's folder and the built-ins.
MESH_PATH_ENV = "PHONGREF_MESH_PATH"
INCLUDE_PATH_ENV = "PHONGREF_INCLUDE_PATH"

# Shader #includes, per stage: how deep they nest, how many files (repeats
# counted) and how much text they expand to.  The built-in programs use one
# include, 1 deep, 8 KB; a file that includes the next one twice, 24 deep,
# would otherwise expand to 2^24 copies.
MAX_INCLUDE_DEPTH = 16
MAX_INCLUDES = 256
MAX_EXPANDED_BYTES = 4 * MiB

# Width and height, each, in pixels: a 8192x8192 CPU frame peaks near
# FRAME_BYTES_PER_PIXEL * 8192^2 = 16 GB.
MAX_IMAGE_SIZE = 8192

# Peak memory of one frame per pixel: the growth of the resident set while the
# seed's Phong scene renders at 1024x1024 and 2048x2048 was 244 and 231 bytes
# on the CPU reference as check and the API render it, with its per-pixel
# float32 bound image (float64 varyings, depth, coverage, the frame, the bound
# and its temporaries, the API's RGBA copy); 98 and 102 without the bound (a
# plain ``render``) and 61 on the GPU path; the estimate takes the largest.
FRAME_BYTES_PER_PIXEL = 245


def regular_file_error(info: os.stat_result) -> str | None:
    """Why a file of this type cannot be read as data (None: a regular file)."""
    mode = info.st_mode
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a regular file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a regular file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a regular file"
    return "is not a regular file"


def require_regular_file(path: str | Path, kind: str) -> None:
    """Refuse a path that is missing or is not a regular file, without opening it.

    For files read by a library that opens them itself (OpenImageIO): a FIFO
    would block it.  ``kind`` names the file in the message (``"reference"``).
    """
    try:
        info = os.stat(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read {kind}: {exc.strerror or exc}") from None
    reason = regular_file_error(info)
    if reason is not None:
        raise InputError(f"{path}: cannot read {kind}: {reason}")


def read_user_file(path: str | Path, kind: str) -> bytes:
    """A user's file, all of it, refusing what is not a regular file or is too large.

    Parameters
    ----------
    path : path
    kind : "scene file" | "mesh" | "shader file"
        Picks the size limit (`MAX_FILE_BYTES`) and names the file in messages.

    Raises
    ------
    InputError
        ``path: cannot read <kind>: <why>``: missing, unreadable, a folder,
        FIFO, device or socket, or larger than the limit.
    """
    limit = MAX_FILE_BYTES[kind]
    try:
        # O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise InputError(f"{path}: cannot read {kind}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)  # the file opened, not what the name pointed at a moment before
        reason = regular_file_error(info)
        if reason is None and info.st_size <= limit:
            data = _read_at_most(fd, limit + 1)  # bounded even if the file grows while it is read
    except OSError as exc:
        raise InputError(f"{path}: cannot read {kind}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if reason is not None:
        raise InputError(f"{path}: cannot read {kind}: {reason}")
    if info.st_size > limit or len(data) > limit:
        raise InputError(f"{path}: cannot read {kind}: larger than the {_bytes(limit)} a {kind} may have")
    return data


def _bytes(n: int) -> str:
    return f"{n // MiB} MiB" if n >= MiB else f"{n} bytes"


def _read_at_most(fd: int, n: int) -> bytes:
    chunks, left = [], n
    while left > 0:
        chunk = os.read(fd, min(left, 4 * MiB))
        if not chunk:
            break
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def image_side_error(value: object) -> str | None:
    """Why ``value`` cannot be an image's width or height (None: it can): the one image-size rule."""
    if isinstance(value, bool) or not isinstance(value, int):
        return f"expected an integer, got {value!r}"
    if not 0 < value <= MAX_IMAGE_SIZE:
        return f"expected 1 to {MAX_IMAGE_SIZE} pixels, got {value}"
    return None


def check_image_size(width: object, height: object) -> tuple[int, int]:
    """(width, height), refused unless each is an integer from 1 to `MAX_IMAGE_SIZE`.

    Raises
    ------
    InputError
        ``image size WxH: width: ...`` (callers add where the size came from).
    """
    for name, value in (("width", width), ("height", height)):
        error = image_side_error(value)
        if error is not None:
            raise InputError(f"image size {width}x{height}: {name}: {error}")
    return width, height


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation: MemAvailable (Linux), else free pages; None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def frame_bytes(width: int, height: int) -> int:
    """Estimated peak memory of rendering one frame of this size."""
    return width * height * FRAME_BYTES_PER_PIXEL


def check_frame_memory(width: int, height: int, available: int | None = None, frames: int = 1) -> None:
    """Refuse a frame whose estimated memory exceeds the memory available, before allocating it.

    Parameters
    ----------
    width, height : int
    available : int, optional
        Bytes available; default :func:`available_memory` (no check when unknown).
    frames : int
        Frames of this size in memory at once (``check --jobs N``: one per worker).

    Raises
    ------
    InputError
        With the estimate and the memory available, in MiB.
    """
    available = available_memory() if available is None else available
    need = frame_bytes(width, height) * frames
    if available is not None and need > available:
        what = "a frame needs" if frames == 1 else f"{frames} frames at once need"
        raise InputError(f"image size {width}x{height}: {what} about {need // MiB} MiB "
                         f"({FRAME_BYTES_PER_PIXEL} bytes per pixel) but only {available // MiB} MiB of memory "
                         f"is available; render a smaller image" + ("" if frames == 1 else " or use fewer --jobs"))


def env_folders(variable: str) -> tuple[Path, ...]:
    """The folders an environment variable lists (``os.pathsep``-separated; empty entries skipped)."""
    return tuple(Path(p) for p in os.environ.get(variable, "").split(os.pathsep) if p)


def inside(path: str | Path, folders) -> bool:
    """Whether ``path``, its links followed, lies inside one of ``folders`` (theirs followed too)."""
    real = Path(os.path.realpath(path))
    return any(real.is_relative_to(os.path.realpath(folder)) for folder in folders)
