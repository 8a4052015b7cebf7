"""Stored reference images: expected GPU frames kept on disk, per renderer.

A project that keeps expected images compares every GPU frame with its stored
reference as well as with the CPU reference (``phongref check --references
DIR``, or the pytest plugin's ``reference=`` argument).

File names
----------
One EXR per case, named after the scene file and every setting the command
line can override::

    <scene stem>.<shading>.<interpolation>.<specular>.<W>x<H>.exr
    e.g. seed_phong.phong.perspective.phong.256x256.exr

so that ``--shading gouraud`` or ``--size 64x64`` looks for a reference of its
own instead of failing against another setting's.  A reference holds the
contract's float32 channels R, G, B, A, Z as ``phongref render`` writes them;
R, G, B (all three, by the rules of ``check``) and A (coverage, and alpha
where both cover) are compared, Z is kept for inspection; a frame with NaN
or Inf in any channel is never written.

Variant folders
---------------
Drivers rasterize and round differently, so references may be kept per
renderer, as render test suites keep them per driver.  The GL_RENDERER string
names a variant folder under DIR, lower-cased with every run of characters
other than letters, digits and dots turned into one hyphen::

    "llvmpipe (LLVM 15.0.6, 256 bits)" -> DIR/llvmpipe-llvm-15.0.6-256-bits/

- Reading: the variant folder's file when it exists, else DIR's; so a variant
  folder need only hold the references that differ on that renderer.
- Writing (``--update``): into the variant folder when that folder exists,
  else into DIR.  Variant folders are never created: make one (``mkdir``) to
  start keeping references for a renderer apart.

Updating
--------
Without ``--update`` nothing is written: a missing reference is reported as
missing and a reference that does not match as failed.  With ``--update``
only missing and failing references are written (the GPU frame, atomically);
matching ones are left untouched.  A reference that cannot be used (not
readable, not an OpenEXR file whatever its name says, wrong size, no R, G, B,
A or Z channel) is an error even with ``--update``, never overwritten: it may
be a file that did not arrive intact (a Git LFS pointer, a truncated download).
Delete it to have ``--update`` write a new one.

A caller passes ``update`` only for frames it trusts: ``phongref check`` and
the pytest plugin pass it only when the GPU frame agrees with the CPU
reference, so a reference never records a frame the CPU reference rejects.

A run, in order::

    locations = locate_all(DIR, [(stem, scene), ...], renderer, update)  # before rendering
    result = check_reference(gpu_frame, location, edge, update=...)      # per case, as it finishes

``locate_all`` refuses an unusable folder or reference, reading each existing
one whole, so an unusable reference stops the run before anything is
rendered or written.  Each file written replaces its predecessor in one
rename (a reader sees the old file or the new one), and the decision to
write is taken under a lock on the folder, so that several processes
updating one folder (``check --update`` runs, pytest-xdist workers) neither
refuse nor clobber each other's references.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from phongref.runtime import tempfiles
from phongref.runtime.errors import InputError
from phongref.runtime.limits import require_regular_file
from phongref.cpu_ref.output import Frame, read_image, write_image, write_pixels
from phongref.cpu_ref.programs import model_label
from phongref.cpu_ref.scene import Scene

from . import compare

REQUIRED_CHANNELS = ("R", "G", "B", "A", "Z")


def reference_name(stem: str, scene: Scene) -> str:
    """The file name of a case's reference: ``<stem>.<shading>.<interpolation>.<specular>.<W>x<H>.exr``;
    a user model's ``<shading>`` is ``<module>.<Class>`` (``toon.Toon``)."""
    s = scene.shading
    model = re.sub(r"[^\w.-]+", "_", model_label(s.model).replace(".py:", "."))
    return f"{stem}.{model}.{s.interpolation}.{s.specular}.{scene.image.width}x{scene.image.height}.exr"


def variant_name(renderer: str) -> str:
    """The variant folder of a GL_RENDERER string: lower case, other runs than [a-z0-9.] as one '-'."""
    return re.sub(r"[^a-z0-9.]+", "-", renderer.lower()).strip("-.") or "unknown-renderer"


@dataclass(frozen=True)
class Location:
    """Where a case's reference is read from and where an update writes it.

    read : Path    the variant folder's file, else DIR's; ``write`` when neither exists
    write : Path   in the variant folder when that folder exists, else in DIR
    """

    read: Path
    write: Path


def locate(ref_dir: str | Path, stem: str, scene: Scene, renderer: str) -> Location:
    """A case's reference files under DIR (see the module docstring for the rules)."""
    ref_dir = Path(ref_dir)
    name = reference_name(stem, scene)
    variant = ref_dir / variant_name(renderer)
    write = variant / name if variant.is_dir() else ref_dir / name
    read = next((p for p in (variant / name, ref_dir / name) if p.exists()), write)
    return Location(read, write)


def find_reference(ref_dir: str | Path, scene_path: str | Path, scene: Scene, renderer: str) -> Path:
    """The reference file a scene file's case is compared with (it may not exist yet)."""
    return locate(ref_dir, Path(scene_path).stem, scene, renderer).read


def check_reference_dir(ref_dir: str | Path, update: bool) -> Path:
    """Refuse a reference folder that cannot serve, before anything is rendered.

    A folder that does not exist is fine without ``update`` (every reference is
    then missing); with ``update`` it is created, and it (and its variant
    folders) must be writable; stale temporary files that a killed update left
    in them (runtime.tempfiles) are removed.

    Raises
    ------
    InputError
        DIR is not a folder, cannot be created, or cannot be written with ``update``.
    """
    ref_dir = Path(ref_dir)
    if ref_dir.exists() and not ref_dir.is_dir():
        raise InputError(f"{ref_dir}: reference folder is not a folder")
    if not update:
        return ref_dir
    try:
        ref_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{ref_dir}: cannot create reference folder: {exc.strerror}") from None
    for folder in (ref_dir, *(p for p in ref_dir.iterdir() if p.is_dir() and not tempfiles.is_temporary(p.name))):
        if not os.access(folder, os.W_OK | os.X_OK):
            raise InputError(f"{folder}: reference folder is not writable; fix its permissions or drop --update")
        tempfiles.remove_stale(folder)  # what a killed update left (a reader never takes them: not their names)
    return ref_dir


def locate_all(ref_dir: str | Path, cases: Sequence[tuple[str, Scene]], renderer: str,
               update: bool) -> list[Location]:
    """Every case's Location, with the folder and each existing reference's header checked.

    Run before rendering, so that an unusable reference or folder stops the
    run before any reference is written: each existing reference is read
    whole (and not kept).

    Parameters
    ----------
    ref_dir : path               DIR
    cases : sequence of (stem, Scene)
    renderer : str               GL_RENDERER
    update : bool                references will be written (creates DIR)

    Raises
    ------
    InputError
        See check_reference_dir and load_reference; also two cases that map
        to the same reference file.
    """
    check_reference_dir(ref_dir, update)
    locations, seen = [], {}
    for stem, scene in cases:
        location = locate(ref_dir, stem, scene, renderer)
        if location.write in seen:
            raise InputError(f"{seen[location.write]} and {scene.source} both map to reference "
                             f"{location.write.name}; rename one of the scene files")
        seen[location.write] = scene.source
        if location.read.exists():  # read whole: a file cut short after its header is refused here too
            load_reference(location.read, (scene.image.width, scene.image.height))
        locations.append(location)
    return locations


def load_reference(path: str | Path, expected_size: tuple[int, int]) -> Frame:
    """Read a stored reference, refusing anything but an OpenEXR file of the contract's layout.

    Parameters
    ----------
    path : path
    expected_size : (W, H)   the scene's image size

    Returns
    -------
    Frame
        rgb (H, W, 3) float32 from R, G, B, alpha from A, depth from Z
        (depth is not compared).

    Raises
    ------
    InputError
        One line naming the file: unreadable, corrupt or cut short, not an
        OpenEXR file (a PNG renamed .exr), wrong size, or lacking one of the
        channels R, G, B, A, Z.
    """
    path = Path(path)
    width, height, channels = _header(path)  # the format, size and channels before any pixel is read
    _check_layout(path, width, height, channels, expected_size)
    try:
        pixels, channels = read_image(path)
    except InputError as exc:
        raise InputError(f"{_first_line(str(exc))}; delete it to have --update write a new one") from None
    channel = {name: pixels[..., channels.index(name)] for name in REQUIRED_CHANNELS}
    rgb = np.stack([channel["R"], channel["G"], channel["B"]], axis=-1)
    return Frame(rgb=rgb, alpha=channel["A"], depth=channel["Z"])


def compare_to_reference(gpu: Frame, reference: Frame, edge: np.ndarray,
                         threshold: float = compare.DEFAULT_THRESHOLD, relative: float = 0.0,
                         scale: float | tuple[float, float, float] = 0.0) -> tuple[compare.Comparison, np.ndarray]:
    """Compare a GPU frame with a stored reference, by the rules of phongref.validate.compare.

    The reference plays the CPU frame's role: ``covered`` counts its pixels,
    and ``edge`` (from the CPU reference's WindowGeometry.edge_pixels for the
    same scene) says where coverage may shift by a pixel.  The minimum
    coverage is the CPU comparison's rule, not applied here: a stored
    reference of an empty frame that was accepted (``--allow-empty``) matches
    an empty GPU frame.

    Returns
    -------
    Comparison, and the (H, W) float32 absolute difference, the largest over R, G, B.
    """
    # The unverifiable pixels are the CPU comparison's rule: a stored reference matches or not.
    return compare.compare(gpu, reference, edge, threshold, min_coverage=0, relative=relative, scale=scale,
                           unverifiable=None)


def update_reference(path: str | Path, frame: Frame, overwrite: bool,
                     attributes: dict[str, str] | None = None) -> Path:
    """Write a frame as a reference (EXR R, G, B, A, Z), atomically, with its provenance
    ``attributes`` (cpu_ref.provenance) in the header.

    A frame with NaN or Inf in any channel is refused: a reference records
    what a frame must be, and no frame compares equal to a non-finite value.

    Raises
    ------
    InputError
        The file exists and ``overwrite`` is false, the frame is not finite,
        or it cannot be written.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise InputError(f"{path}: reference exists; pass --update to replace it")
    pixels = frame.rgbaz()
    finite = np.isfinite(pixels)
    if not finite.all():
        channels = ",".join(name for k, name in enumerate(REQUIRED_CHANNELS) if not finite[..., k].all())
        raise InputError(f"{path}: cannot write reference: {np.count_nonzero(~finite.all(axis=-1))} pixels of the "
                         f"frame are NaN or Inf (in {channels}); a reference must be finite")
    try:
        return write_image(frame, path, attributes)
    except OSError as exc:
        raise InputError(f"{path}: cannot write reference: {exc.strerror or exc}") from None


@dataclass(frozen=True)
class ReferenceResult:
    """One case against its stored reference.

    path : Path                   the reference compared with, or the file written
    status : str                  "missing" | "matched" | "failed" | "written"
    comparison : Comparison | None
        GPU against the stored reference; None when there was none.  For
        "written" it is the failing comparison that caused the write (None
        when the reference was missing).
    reference : Frame | None      the stored frame, when there was one
    diff : (H, W) float32 | None  |GPU - reference| per pixel, the largest over R, G, B
    """

    path: Path
    status: str
    comparison: compare.Comparison | None = None
    reference: Frame | None = None
    diff: np.ndarray | None = None

    @property
    def passed(self) -> bool:
        """Matched, or written by an update."""
        return self.status in ("matched", "written")

    def describe(self, update_option: str = "--update", refused: str | None = None) -> str:
        """One line for people, e.g. ``reference refs/a.exr: missing; rerun with --update to write it``.

        ``refused``: why an update that was asked for did not write this
        reference (the frame was not trusted); said instead of the hint to rerun.
        """
        head = f"reference {self.path}: "
        if self.status == "matched":
            return head + f"matched (max_abs {self.comparison.max_abs:.3g})"
        if self.status == "missing":
            return head + (f"missing; not written: {refused}" if refused else
                           f"missing; rerun with {update_option} to write it")
        if self.status == "failed":
            return head + f"FAIL {format_metrics(self.comparison)}; " + (
                f"not replaced: {refused}" if refused else f"rerun with {update_option} to replace it")
        if self.comparison is None:
            return head + "written (was missing)"
        return head + f"written (replaced a failing reference: {format_metrics(self.comparison)})"

    def as_json(self) -> dict:
        """``{"path", "status"}`` and, when compared, the metrics of phongref.validate.results.Case.as_json."""
        doc = {"path": str(self.path), "status": self.status}
        if self.comparison is not None:
            c = self.comparison
            doc.update({"coverage_mismatch": c.coverage_mismatch, "alpha_mismatch": c.alpha_mismatch,
                        "nonfinite": c.nonfinite})
            # JSON has no Inf or NaN: a non-finite metric is written as null, as in the cases.
            doc.update({k: v if math.isfinite(v) else None for k, v in
                        (("max_abs", c.max_abs), ("mean_abs", c.mean_abs), ("rms", c.rms), ("psnr", c.psnr))})
            doc["max_at"] = c.max_at
            doc["nfail"] = c.nfail
        return doc


def check_reference(gpu: Frame, location: Location, edge: np.ndarray,
                    threshold: float = compare.DEFAULT_THRESHOLD, update: bool = False,
                    attributes: dict[str, str] | None = None,
                    bounds: tuple = (0.0, 0.0)) -> ReferenceResult:
    """Compare a GPU frame with its stored reference; with ``update``, write it where missing or failing.

    The decision to write is taken again under the folder's lock
    (:func:`folder_lock`), against the file as it is then: another process
    (a concurrent ``check --update``, a pytest-xdist worker) may have written
    it since.  A reference that matches is left alone, a valid failing one is
    replaced in one rename, and an unusable one is an error, never replaced.

    Parameters
    ----------
    gpu : Frame
    location : Location          from locate or locate_all
    edge : (H, W) bool           the CPU reference's edge pixels for this scene
    threshold : float
    update : bool                write a missing or failing reference (the GPU frame)
    attributes : dict            the GPU frame's provenance, written into a new reference
    bounds : (relative, scale)   the scale-aware threshold parts, scale one number or (R, G, B)
                                 (0, 0: absolute only)

    Raises
    ------
    InputError
        The stored reference cannot be used, or the new one cannot be written.
    """
    result = _compare_stored(gpu, location, edge, threshold, *bounds)
    if not update or result.status == "matched":
        return result
    with folder_lock(location.write.parent):
        # What is stored now: the file an update writes, once it exists, is the one read first.
        now = Location(location.write if location.write.exists() else location.read, location.write)
        result = _compare_stored(gpu, now, edge, threshold, *bounds)
        if result.status == "matched":
            return result
        path = update_reference(location.write, gpu, overwrite=result.status == "failed", attributes=attributes)
        return dataclasses.replace(result, path=path, status="written")


@contextlib.contextmanager
def folder_lock(folder: str | Path):
    """Hold an exclusive lock (flock) on a reference folder, between processes.

    The folder itself is locked, so no lock file is left among the references.
    """
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def _compare_stored(gpu: Frame, location: Location, edge: np.ndarray, threshold: float,
                    relative: float = 0.0, scale: float | tuple[float, float, float] = 0.0) -> ReferenceResult:
    """Status "missing", "matched" or "failed"; nothing written."""
    if not location.read.exists():
        return ReferenceResult(location.read, "missing")
    H, W = gpu.alpha.shape
    reference = load_reference(location.read, (W, H))
    comparison, diff = compare_to_reference(gpu, reference, edge, threshold, relative, scale)
    return ReferenceResult(location.read, "matched" if comparison.passed else "failed", comparison, reference, diff)


def write_comparison_images(folder: str | Path, diff: np.ndarray, *, threshold: float = compare.DEFAULT_THRESHOLD,
                            attributes: dict[str, dict[str, str]] | None = None, **frames: Frame) -> Path:
    """Write a comparison's images into one folder.

    Each frame as NAME.exr (float, as ``render`` writes it) and NAME.png
    (8 bits), the difference as diff.exr, its heat map as diff_heat.png and
    the heat map's legend (colour bar, decades, the threshold marked) as
    diff_legend.png.

    Parameters
    ----------
    folder : path                created when missing
    diff : (H, W) float32        absolute difference (the largest over R, G, B), from compare
    threshold : float            marked on the legend
    attributes : dict            provenance (cpu_ref.provenance) per NAME and for "diff"
    frames : Frame               e.g. ``gpu=..., reference=...``

    Returns
    -------
    Path of diff_heat.png (phongref.validate.compare.heat_map: log scale, 1e-3 4/7 up).
    """
    from .legend import heat_legend

    folder = Path(folder)
    attributes = attributes or {}
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create report folder: {exc.strerror}") from None
    for name, frame in frames.items():
        write_image(frame, folder / f"{name}.exr", attributes.get(name))
        write_image(_png_safe(frame), folder / f"{name}.png", attributes.get(name))
    write_pixels(diff[..., None], ("Y",), folder / "diff.exr", attributes.get("diff"))
    write_pixels(heat_legend(threshold), ("R", "G", "B"), folder / "diff_legend.png")
    return write_pixels(compare.heat_map_bytes(diff), ("R", "G", "B"), folder / "diff_heat.png", attributes.get("diff"))


def _png_safe(frame: Frame) -> Frame:
    """NaN has no 8-bit value: written as 0 in the PNG (the heat map marks it white-hot)."""
    return Frame(np.where(np.isnan(frame.rgb), 0.0, frame.rgb), frame.alpha, frame.depth)


def stored_attributes(path: str | Path) -> dict[str, str]:
    """The provenance (``phongref:*`` and ``Software``) in a stored image's header; {} if none."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return {}
    try:
        return {a.name: str(a.value) for a in inp.spec().extra_attribs
                if a.name.startswith("phongref:") or a.name == "Software"}
    finally:
        inp.close()


def format_metrics(c: compare.Comparison) -> str:
    """A comparison's metrics on one line, failures first."""
    return (f"nfail {c.nfail} of {c.covered} covered pixels, coverage_mismatch {c.coverage_mismatch}, "
            f"nonfinite {c.nonfinite}, max_abs {c.max_abs:.3g}{_at(c)}, mean_abs {c.mean_abs:.3g}, rms {c.rms:.3g}, "
            f"psnr {c.psnr:.1f} dB (threshold {c.rule})")


def _at(c: compare.Comparison) -> str:
    """`` at (x, y, channel)``, as idiff writes the worst pixel; empty when nothing is covered."""
    return f" at ({c.max_x}, {c.max_y}, {c.max_channel})" if c.max_at is not None else ""


def _header(path: Path) -> tuple[int, int, tuple[str, ...]]:
    """(W, H, channel names) from an image's header, without reading its pixels; only OpenEXR is accepted."""
    import OpenImageIO as oiio

    require_regular_file(path, "reference")  # OpenImageIO would block on a FIFO
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"{path}: cannot read reference: {_first_line(oiio.geterror())}; "
                         "delete it to have --update write a new one")
    try:
        # OpenImageIO reads a file by its content: a PNG named .exr opens as a PNG.
        if inp.format_name() != "openexr":
            raise InputError(f"{path}: reference is not an OpenEXR file (its content is {inp.format_name()}); "
                             "delete it to have --update write a new one")
        spec = inp.spec()
        return spec.width, spec.height, tuple(spec.channelnames)
    finally:
        inp.close()


def _check_layout(path: Path, width: int, height: int, channels: tuple[str, ...],
                  expected_size: tuple[int, int]) -> None:
    W, H = expected_size
    if (width, height) != (W, H):
        raise InputError(f"{path}: reference is {width}x{height}, the scene renders {W}x{H}; "
                         "delete it to have --update write a new one")
    missing = [c for c in REQUIRED_CHANNELS if c not in channels]
    if missing:
        raise InputError(f"{path}: reference has channels {','.join(channels)}, lacks {','.join(missing)}; "
                         "delete it to have --update write a new one")


def _first_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else "unknown error"
