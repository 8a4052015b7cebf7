"""The rendered frame and its image files (EXR, PNG), written through OpenImageIO.

Every image returned or written has row 0 at the top of the view.  Files are
written to a temporary name in the target folder and renamed into place, so a
failed run never leaves a partial image.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..runtime import tempfiles
from ..runtime.errors import InputError
from ..runtime.limits import require_regular_file

FORMATS = (".exr", ".png")


@dataclass(frozen=True)
class Frame:
    """One rendered image, row 0 at the top.

    rgb : (H, W, 3) float      R, G, B, not clamped; 0 on the background.  May be a
                               view: a grey frame's one channel broadcast
                               (read-only), a GPU colour frame's slice of its
                               readback; copy it to modify it
    alpha : (H, W) float32     1 where a polygon covers the pixel, else 0
    depth : (H, W) float32     window depth in [0, 1]; 1 on the background
    bound : (H, W, 3) float64 or None   per pixel and channel, the bound on |GPU value -
                               exact value| that float32 rounding on a GLSL-conformant
                               GPU can cause, >= 0, 0 on the background; None: not
                               computed (the CPU reference's, ``render_with_geometry(...,
                               bound=True)``)
    """

    rgb: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    bound: np.ndarray | None = None

    @property
    def covered(self) -> np.ndarray:
        return self.alpha > 0.5

    def rgbaz(self) -> np.ndarray:
        """(H, W, 5) float32: the contract's R, G, B, A, Z channels."""
        out = np.empty((*self.alpha.shape, 5), np.float32)
        out[..., :3] = self.rgb
        out[..., 3] = self.alpha
        out[..., 4] = self.depth
        return out


def png_bytes(frame: Frame) -> np.ndarray:
    """(H, W, 4) uint8: clamp(v, 0, 1) * 255 rounded half to even (np.rint)."""
    rgba = frame.rgbaz()[..., :4].astype(np.float64)
    return np.rint(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)


def check_output_path(path: str | Path) -> Path:
    """Refuse, before rendering, an output path with an unknown extension, one that is a
    folder, or one whose folder is missing or cannot be written."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"{path}: output must end in .exr or .png")
    if path.is_dir():
        raise InputError(f"{path}: output is a folder; name a file in it, such as {path / ('out' + path.suffix)}")
    check_writable_folder(path.parent, "output folder")
    return path


def check_writable_folder(folder: str | Path, what: str) -> Path:
    """Refuse a folder that is missing, is not a folder, or cannot be written (``what`` names it)."""
    folder = Path(folder)
    if not folder.exists():
        raise InputError(f"{folder}: {what} does not exist")
    if not folder.is_dir():
        raise InputError(f"{folder}: {what} is not a folder")
    # access() says EROFS for a read-only file system even to root, whom permissions do not stop.
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{folder}: {what} cannot be written (read-only, or no write permission)")
    return folder


def write_image(frame: Frame, path: str | Path, attributes: dict[str, str] | None = None) -> Path:
    """Write a frame as EXR (float32 R, G, B, A, Z) or PNG (8-bit RGBA), atomically.

    ``attributes``: string metadata for the file's header (see write_pixels).
    """
    path = check_output_path(path)
    if path.suffix.lower() == ".exr":
        return write_pixels(frame.rgbaz(), ("R", "G", "B", "A", "Z"), path, attributes)
    return write_pixels(png_bytes(frame), ("R", "G", "B", "A"), path, attributes)


def write_pixels(pixels: np.ndarray, channels: tuple[str, ...], path: str | Path,
                 attributes: dict[str, str] | None = None) -> Path:
    """Write (H, W, C) pixels (float32 or uint8) with the given channel names, atomically.

    The format follows the extension; channels named A and Z are marked as
    alpha and depth.  ``attributes`` are string metadata set on the ImageSpec
    (EXR string attributes, PNG text chunks), e.g. the provenance of
    :mod:`cpu_ref.provenance`.
    """
    import OpenImageIO as oiio

    path = check_output_path(path)
    height, width, nchannels = pixels.shape
    spec = oiio.ImageSpec(width, height, nchannels, oiio.UINT8 if pixels.dtype == np.uint8 else oiio.FLOAT)
    spec.channelnames = channels
    spec.alpha_channel = channels.index("A") if "A" in channels else -1
    spec.z_channel = channels.index("Z") if "Z" in channels else -1
    for name, value in (attributes or {}).items():
        spec.attribute(name, str(value))
    with replaced_atomically(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise InputError(f"{path}: cannot write image: {oiio.geterror() or (out and out.geterror())}")
        ok = out.write_image(pixels)
        error = out.geterror()
        out.close()
        if not ok:
            raise InputError(f"{path}: cannot write image: {error}")
    return path


@contextlib.contextmanager
def replaced_atomically(path: Path):
    """Yield a temporary path beside ``path``; on success it is renamed over ``path``.

    A reader sees the old file or the new one, never a partial one: the
    temporary is flushed to disk (fsync) before the rename, and the rename to
    disk after it.  On an error, SIGINT or SIGTERM (runtime.tempfiles) the
    temporary is removed and ``path`` is left as it was; one that a SIGKILL
    left behind is named by runtime.tempfiles' scheme and removed by the next
    write into the folder.  The temporary name keeps the extension, which
    OpenImageIO reads the format from.
    """
    path = Path(path)
    tempfiles.remove_stale(path.parent)
    while True:
        tmp = path.parent / tempfiles.temporary_name(path.name, path.suffix)
        try:  # 0o666 less the umask: the permissions of any new file
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


def _fsync(path: Path) -> None:
    """Flush a file's or a folder's data to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_image(path: str | Path) -> tuple[np.ndarray, tuple[str, ...]]:
    """Read an image as float32 (H, W, C) with its channel names."""
    import OpenImageIO as oiio

    require_regular_file(path, "image")  # OpenImageIO would block on a FIFO, read a device forever
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"{path}: cannot read image: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        if pixels is None:
            raise InputError(f"{path}: cannot read image: {inp.geterror()}")
        return np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels), tuple(spec.channelnames)
    finally:
        inp.close()
