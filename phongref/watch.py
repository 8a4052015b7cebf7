"""``phongref watch``: render and check a scene again whenever one of its files changes.

One process keeps the GL context, the compiled programs (cached by their
expanded sources), the CPU reference's JIT and its raster buffers warm, so
a run after a save pays only for what changed: reading and checking the
files, a compile when a shader changed, one GPU frame, one CPU frame, the
comparison and the images.

Each run prints one line, ``HH:MM:SS PASS|FAIL max_abs ... nfail ... gpu ...
ms cpu ... ms (... ms in all)``, and writes the latest ``gpu.png``,
``cpu.png`` and ``diff_heat.png`` (with ``diff_legend.png``) into the output
folder, each file atomically; ``phongref check --report`` gives the EXRs.  Input that cannot be rendered (a
compile error, mapped to ``file:LINE: ... : source line``; a deleted file; a
bad uniform) prints ``HH:MM:SS ERROR <the one-line message>`` and leaves the
last good images in place.

The files watched are the scene, the user model's ``.py``, and every GLSL file
of the program that is not a built-in one (stages and their includes); the
set is read again after each run, so a new ``#include`` is watched from then
on.  Changes come from the ``watchfiles`` library (the OS's file events),
watching the folders that hold those files.

``--sweep NAME=LO:HI:log|lin:N`` renders N frames per run, NAME set to N
values from LO to HI (geometric or linear): ``u_n`` is the material's
exponent, a uniform the program declares takes the value with its type (an
``int`` rounded), any other NAME is a define; the frames go to
``sweep/`` in the output folder with a contact sheet, ``sweep/contact_sheet.png``:
GPU frames over their |GPU - CPU| heat maps.
"""

from __future__ import annotations

import math
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline
from phongref.runtime.errors import InputError
from phongref.cpu_ref.output import png_bytes, write_pixels
from phongref.cpu_ref.programs import program_class
from phongref.cpu_ref.scene import Scene
from phongref.gpu import context, programs
from phongref.gpu import render as gpu_render
from phongref.validate import cases, check, compare
from phongref.validate.results import CaseResult
from phongref.validate.legend import heat_legend

SWEEP_DIR = "sweep"
SHEET_NAME = "contact_sheet.png"
_SWEEP = re.compile(r"^(?P<name>[A-Za-z_]\w*)=(?P<lo>[^:]+):(?P<hi>[^:]+):(?P<scale>log|lin):(?P<count>\d+)$")


@dataclass(frozen=True)
class Sweep:
    """``--sweep NAME=LO:HI:log|lin:N``: a parameter and the values it takes."""

    name: str
    values: tuple[float, ...]

    @classmethod
    def parse(cls, text: str) -> "Sweep":
        match = _SWEEP.match(text)
        problem = "expected NAME=LO:HI:log|lin:N such as u_n=1:1000:log:9"
        if match is None:
            raise InputError(f"--sweep {text}: {problem}")
        try:
            lo, hi = float(match["lo"]), float(match["hi"])
        except ValueError:
            raise InputError(f"--sweep {text}: LO and HI must be numbers; {problem}") from None
        count = int(match["count"])
        if not (math.isfinite(lo) and math.isfinite(hi)) or not 2 <= count <= 64:
            raise InputError(f"--sweep {text}: LO and HI must be finite and N from 2 to 64")
        if match["scale"] == "log":
            if lo <= 0 or hi <= 0:
                raise InputError(f"--sweep {text}: a log sweep needs LO and HI > 0")
            values = np.geomspace(lo, hi, count)
        else:
            values = np.linspace(lo, hi, count)
        return cls(match["name"], tuple(float(v) for v in values))

    def scene(self, scene: Scene, value: float) -> Scene:
        """The scene with the parameter set to ``value``."""
        if self.name == "u_n":
            return scene.with_overrides(material={"n": value})
        declared = _declared_uniforms(scene)
        if self.name in declared:
            typed = round(value) if declared[self.name] == "int" else value
            return scene.with_overrides(uniforms={self.name: typed})
        return scene.with_overrides(defines={self.name: f"{value:.9g}"})


def _declared_uniforms(scene: Scene) -> dict[str, str]:
    """The model's own uniforms and their GLSL types (its CPU twin's declarations)."""
    return dict(program_class(scene.shading.model).uniforms)


@dataclass
class Session:
    """What stays warm between runs: the GL context, the raster buffers, the last good run.

    load : () -> Scene     reads and overrides the scene file again (the command line's options)
    """

    scene_path: Path
    load: Callable[[], Scene]
    out_dir: Path
    vert: Path | None = None
    frag: Path | None = None
    options: pipeline.CpuOptions = pipeline.CpuOptions()
    gl: str | None = None
    sweep: Sweep | None = None
    echo: Callable[[str], None] = print
    last_good: str | None = None  # the clock time of the last run that rendered
    verdict: str | None = None  # its verdict, check's: "PASS", "FAIL" or "UNVERIFIED"
    files: set[Path] = field(default_factory=set)
    stamps: dict[Path, tuple[int, int] | None] = field(default_factory=dict)  # the files as the last run read them
    target: pipeline.RasterTarget = field(default_factory=pipeline.RasterTarget)

    def __post_init__(self) -> None:
        self.ctx = context.get_context(self.gl)
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self.out_dir}: cannot create output folder: {exc.strerror or exc}") from None
        given = [self.scene_path, self.vert, self.frag]
        self.files = {Path(p).resolve() for p in given if p is not None}

    def run(self) -> bool | None:
        """Render, check and write once; print the line.  True: passed, False: failed,
        None: the input could not be rendered (the last good images stay)."""
        started = time.perf_counter()
        clock = time.strftime("%H:%M:%S")
        self.stamps = _stamps(self.files)  # before reading: a save during the run is seen after it
        try:
            scene = self.load()
            new = self._files_of(scene) - self.files
            self.files |= new
            self.stamps.update(_stamps(new))
            check.check_programs(self.ctx, [scene], self.vert, self.frag)
            result = self._case(scene)
            self._write(result)
            swept = self._sweep(scene) if self.sweep is not None else ""
        except InputError as exc:
            shown = f" (showing the result of {self.last_good})" if self.last_good else ""
            self.echo(f"{clock} ERROR {exc}{shown}")
            return None
        self.last_good = clock
        c = result.case
        m = c.comparison
        self.verdict = m.verdict
        total = (time.perf_counter() - started) * 1e3
        self.echo(f"{clock} {m.verdict} max_abs {m.max_abs:.2e} nfail {m.nfail} "
                  f"gpu {c.gpu_ms:.1f} ms cpu {c.cpu_ms:.1f} ms ({total:.0f} ms in all){swept}")
        return m.passed

    def stale(self) -> bool:
        """A file changed since the last run read it (a save the watcher was not yet started to see)."""
        return _stamps(self.files) != self.stamps

    def _write(self, result: CaseResult) -> None:
        """The latest images, 8-bit PNG (EXR would cost more than the frames: ~0.1 s each at 512x512)."""
        write_pixels(png_bytes(result.gpu), ("R", "G", "B", "A"), self.out_dir / "gpu.png", result.gpu_attributes)
        write_pixels(png_bytes(result.cpu), ("R", "G", "B", "A"), self.out_dir / "cpu.png", result.cpu_attributes)
        write_pixels(compare.heat_map_bytes(result.diff), ("R", "G", "B"), self.out_dir / "diff_heat.png")
        legend = self.out_dir / "diff_legend.png"
        if not legend.exists():
            write_pixels(heat_legend(result.case.comparison.threshold), ("R", "G", "B"), legend)

    def _case(self, scene: Scene, path: Path | None = None) -> CaseResult:
        """One frame on each backend (warm after the first run: no second frame to time) and their
        comparison, through check's own case (:func:`phongref.validate.cases.run_case`): the driver's
        sub-pixel bits, the edge fragments, every rule check applies."""

        def gpu_frame(prepared: pipeline.PreparedScene):
            start = time.perf_counter()
            frame = gpu_render.render(prepared, self.ctx, vert=self.vert, frag=self.frag)
            return frame, (time.perf_counter() - start) * 1e3

        return cases.run_case(path or self.scene_path, scene, self.ctx, self.options, self.vert, self.frag,
                              compare.DEFAULT_THRESHOLD, gpu_frame=gpu_frame, target=self.target)

    def _sweep(self, scene: Scene) -> str:
        """The sweep's frames and contact sheet; returns the summary's tail."""
        folder = self.out_dir / SWEEP_DIR
        try:
            folder.mkdir(exist_ok=True)
        except OSError as exc:
            raise InputError(f"{folder}: cannot create the sweep's folder: {exc.strerror or exc}") from None
        results = []
        for index, value in enumerate(self.sweep.values):
            variant = self.sweep.scene(scene, value)
            check.check_programs(self.ctx, [variant], self.vert, self.frag)
            result = self._case(variant)
            stem = f"{index:02d}_{self.sweep.name}={value:.4g}"
            write_pixels(png_bytes(result.gpu), ("R", "G", "B", "A"), folder / f"{stem}_gpu.png")
            write_pixels(compare.heat_map_bytes(result.diff), ("R", "G", "B"), folder / f"{stem}_diff_heat.png")
            results.append(result)
        write_pixels(sweep_sheet(self.sweep, results), ("R", "G", "B"), folder / SHEET_NAME)
        worst = max(r.case.comparison.max_abs for r in results)
        failed = sum(not r.case.comparison.passed for r in results)
        return f"; sweep {self.sweep.name} x{len(results)}: {failed} failed, max_abs {worst:.2e}"

    def _files_of(self, scene: Scene) -> set[Path]:
        """The user's files the scene's program is made of (the model's .py, its GLSL files, their includes)."""
        files = set()
        cls = program_class(scene.shading.model)
        if cls.source:
            files.add(Path(cls.source))
        defines = programs.scene_defines(scene)
        for stage in programs.stage_files(scene, self.vert, self.frag):
            if not stage.packaged:
                files.update(Path(f.path).resolve() for f in programs.expand(stage, defines).files if not f.packaged)
        return files


def _stamps(files) -> dict[Path, tuple[int, int] | None]:
    """(mtime_ns, size) of each file, None for one that is missing."""
    stamps = {}
    for path in files:
        try:
            st = path.stat()
            stamps[path] = (st.st_mtime_ns, st.st_size)
        except OSError:
            stamps[path] = None
    return stamps


def sweep_sheet(sweep: Sweep, results: list[CaseResult]) -> np.ndarray:
    """(H, W, 3) uint8: the GPU frames in a row over their heat maps, each captioned with its value."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tile_h, tile_w = results[0].gpu.alpha.shape
    font, gap = max(10, tile_h // 16), max(2, tile_h // 64)
    header = 3 * font
    width = len(results) * (tile_w + gap) + gap
    height = header + 2 * (tile_h + gap) + 2 * font
    dpi = 100
    fig = Figure(figsize=((width + 0.5) / dpi, (height + 0.5) / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    points = font * 72 / dpi
    fig.text(gap / width, 1 - 0.3 * font / height, f"{sweep.name}: GPU frames over |GPU - CPU| (log scale)",
             fontsize=points, va="top")
    for column, (value, result) in enumerate(zip(sweep.values, results)):
        left = gap + column * (tile_w + gap)
        fig.text((left + tile_w / 2) / width, 1 - 1.6 * font / height, f"{value:.4g}", fontsize=points,
                 va="top", ha="center")
        for row, pixels in enumerate((png_bytes(result.gpu)[..., :3], compare.heat_map_bytes(result.diff))):
            top = header + row * (tile_h + gap)
            fig.figimage(pixels, xo=left, yo=height - top - tile_h, origin="upper")
        m = result.case.comparison
        fig.text((left + tile_w / 2) / width, 1 - (header + 2 * (tile_h + gap) + 0.2 * font) / height,
                 f"{m.verdict} {m.max_abs:.1e}", fontsize=0.8 * points, va="top", ha="center")
    fig.canvas.draw()
    return np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[:height, :width, :3])


def file_changes(session: Session, stop: threading.Event | None = None, step_ms: int = 30) -> Iterable[set]:
    """Batches of changes to the session's files, from watchfiles, until ``stop`` is set.

    The folders holding the files are watched (editors often save by writing
    a new file and renaming it over the old one); after each batch the set of
    files may have grown, and the folders are looked at again.  A save made
    before the watcher started (between a run and the next watch) is caught
    by comparing the files' stamps with the last run's while no event comes.
    """
    import watchfiles

    while stop is None or not stop.is_set():
        folders = sorted({str(p.parent) for p in session.files if p.parent.is_dir()})
        watched = set(session.files)
        keep = lambda change, path: Path(path).resolve() in watched  # noqa: E731
        for changes in watchfiles.watch(*folders, watch_filter=keep, recursive=False, step=step_ms,
                                        stop_event=stop, raise_interrupt=False, rust_timeout=250,
                                        yield_on_timeout=True):
            if not changes and not session.stale():
                continue
            yield changes
            if session.files != watched:
                break  # a new include (maybe in another folder): watch the new set
        else:
            return


def watch(session: Session, changes: Iterable | None = None, runs: int | None = None) -> int:
    """Run once, then once per batch of changes (default: :func:`file_changes`).

    ``runs``: stop after this many runs (None: until interrupted).  Returns
    the exit status of the last run, check's: 0 passed, 1 failed, 3 unverified, 2 unusable input.
    """
    status = _status(session, session.run())
    done = 1
    if runs is not None and done >= runs:
        return status
    for _ in changes if changes is not None else file_changes(session):
        sys.stdout.flush()
        status = _status(session, session.run())
        done += 1
        if runs is not None and done >= runs:
            break
    return status


def _status(session: Session, passed: bool | None) -> int:
    """check's exit status for the run's verdict (0 PASS, 1 FAIL, 3 UNVERIFIED), 2 for unusable input."""
    return 2 if passed is None else check.exit_status(session.verdict)
