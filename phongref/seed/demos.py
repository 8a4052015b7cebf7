"""The seed's demos A to H: Phong against Gouraud on the dodecahedron.

Ka 0.2, Ks 0.5, Kd 0.5 throughout (the seed's "Results"); demos A to E move
n from 800 down to 1 with the light at (0, 0, 2), F to H keep n = 100 and
move the light.

``write_demos`` writes, into one folder:

- ``{label}_{shading}_{backend}.{exr,png}`` for every demo, shading and backend;
- ``contact_sheet.png``: rows A to H; columns Phong GPU, Gouraud GPU and the
  two |GPU - CPU| heat maps.  With the CPU backend alone the sheet shows the
  CPU images and has no diff columns; with the GPU alone the CPU reference is
  still rendered for the diffs, but not written;
- ``highlight.csv``, ``highlight.txt``, ``highlight.png``: the highlight
  study of :mod:`phongref.seed.highlight`, on the GPU when it is used, else on the CPU.

Everything is written into a staging folder inside the output folder and
renamed into place at the end, so a run that fails leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline, provenance
from phongref.runtime import tempfiles
from phongref.runtime.errors import InputError
from phongref.cpu_ref.mesh import load_mesh
from phongref.cpu_ref.output import Frame, png_bytes, write_image, write_pixels
from phongref.cpu_ref.scene import Image, Lights, Material, PointLight, Scene, Shading

from phongref.validate import compare
from . import highlight

SHADINGS = ("phong", "gouraud")
BACKENDS = ("cpu", "gpu", "both")
SHEET_NAME = "contact_sheet.png"


@dataclass(frozen=True)
class Demo:
    label: str
    light: tuple[float, float, float]
    n: float

    def scene(self, shading: str, size: tuple[int, int]) -> Scene:
        return Scene(
            image=Image(*size),
            material=Material(ka=0.2, kd=0.5, ks=0.5, n=self.n),
            lights=Lights(points=(PointLight(position=self.light, ip=1.0),)),
            shading=Shading(model=shading),
            source=f"demo {self.label}",
        )

    @property
    def caption(self) -> tuple[str, str]:
        """The light position and n, as the sheet labels the row."""
        return f"light ({', '.join(f'{c:g}' for c in self.light)})", f"n = {self.n:g}"


DEMOS = (
    Demo("A", (0.0, 0.0, 2.0), 800.0),
    Demo("B", (0.0, 0.0, 2.0), 100.0),
    Demo("C", (0.0, 0.0, 2.0), 25.0),
    Demo("D", (0.0, 0.0, 2.0), 10.0),
    Demo("E", (0.0, 0.0, 2.0), 1.0),
    Demo("F", (2.0, 2.0, 2.0), 100.0),
    Demo("G", (20.0, 0.0, 20.0), 100.0),
    Demo("H", (2.0, 0.0, 2.0), 100.0),
)
# The highlight study sweeps n under the seed's first light, (0, 0, 2).
HIGHLIGHT_BASE = DEMOS[0]


@dataclass(frozen=True)
class Shaded:
    """One demo in one shading, as the contact sheet shows it.

    shown : Frame                   the GPU frame, or the CPU one without a GPU
    diff : (H, W) float32 or None   |GPU - CPU| (phongref.validate.compare.compare), None without a GPU
    comparison : Comparison or None
    """

    shown: Frame
    diff: np.ndarray | None
    comparison: compare.Comparison | None


def write_demos(out_dir: Path, backend: str, size: tuple[int, int], gl: str | None = None,
                echo: bool = True, quiet: bool = False) -> list[Path]:
    """Render the demos, the contact sheet and the highlight study into ``out_dir``.

    Parameters
    ----------
    out_dir : Path            created if missing
    backend : "cpu" | "gpu" | "both"
    size : (width, height)    of each demo image
    gl : str or None          headless GL backend, as for gpu.context.get_context
    echo : bool               print the highlight table on stdout
    quiet : bool              no progress bar

    A progress bar goes to stderr when stderr is a terminal (terminal.progress_wanted);
    nothing otherwise.

    Returns
    -------
    The paths written, in out_dir.

    Raises
    ------
    InputError
        An unknown backend, an output folder that cannot be created or written,
        or no usable GL context; nothing is written then.
    """
    if backend not in BACKENDS:
        raise InputError(f"--backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    backends = ("cpu", "gpu") if backend == "both" else (backend,)
    ctx = None
    if "gpu" in backends:
        from phongref.gpu import context

        ctx = context.get_context(gl)
    renderer = ctx.info["GL_RENDERER"] if ctx is not None else "CPU reference"
    base = HIGHLIGHT_BASE.scene("phong", size)
    mesh = load_mesh(base.model.mesh, None, base.model.normals)  # loaded once, one vertex array on the GPU
    total = len(DEMOS) * len(SHADINGS) + highlight.steps() + 2
    with _staged(out_dir) as stage, _progress(total, quiet) as bar:
        rows = []
        for demo in DEMOS:
            shaded = {}
            for shading in SHADINGS:
                scene = demo.scene(shading, size).with_overrides(model={"mesh": mesh})
                frames, shaded[shading] = _render_demo(pipeline.prepare(scene), ctx)
                for b in backends:
                    for ext in ("exr", "png"):
                        write_image(frames[b], stage / f"{demo.label}_{shading}_{b}.{ext}", _provenance(scene, b, ctx))
                bar.update()
            rows.append(shaded)
        write_pixels(contact_sheet(rows, renderer), ("R", "G", "B"), stage / SHEET_NAME)
        bar.update()
        study = highlight.sweep(_renderer(ctx), base, tick=bar.update)
        highlight.write_outputs(study, base, renderer, stage)
        bar.update()
        names = sorted(p.name for p in stage.iterdir())
    if echo:
        print(highlight.table_text(study, base, renderer), end="", flush=True)
    return [out_dir / name for name in names]


def _provenance(scene: Scene, backend: str, ctx) -> dict[str, str]:
    """The metadata of a demo image (cpu_ref.provenance)."""
    if backend == "cpu":
        return provenance.cpu_attributes(scene, pipeline.CpuOptions())
    from phongref.gpu import programs

    return provenance.attributes(scene, ctx.info["GL_RENDERER"], shader_sha256=programs.shader_digest(scene))


def _renderer(ctx) -> highlight.Renderer:
    """The GPU renderer on ``ctx``, or the CPU reference without one."""
    if ctx is None:
        return pipeline.render
    from phongref.gpu import render

    return lambda prepared: render.render(prepared, ctx)


def _render_demo(prepared: pipeline.PreparedScene, ctx) -> tuple[dict[str, Frame], Shaded]:
    """The CPU frame, the GPU frame when there is a context, and what the sheet shows."""
    cpu, geometry = pipeline.render_with_geometry(prepared)
    if ctx is None:
        return {"cpu": cpu}, Shaded(cpu, None, None)
    from phongref.gpu import render

    gpu = render.render(prepared, ctx)
    H, W = cpu.alpha.shape
    comparison, diff = compare.compare(gpu, cpu, geometry.edge_pixels(H, W, compare.EDGE_MARGIN))
    return {"cpu": cpu, "gpu": gpu}, Shaded(gpu, diff, comparison)


@contextmanager
def _staged(out_dir: Path) -> Iterator[Path]:
    """A staging folder inside ``out_dir`` whose files are moved into it on success.

    On failure the staging folder is removed, and so is ``out_dir`` if this
    call created it and it is still empty.  Its name carries this process's
    id (runtime.tempfiles), so that the next run removes one a SIGKILL left.
    """
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        tempfiles.remove_stale(out_dir)  # the staging folders of killed runs
        stage = tempfiles.make_staging(out_dir, "demos")
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot create or write output folder: {exc.strerror or exc}") from None
    done = False
    try:
        yield stage
        for path in sorted(stage.iterdir()):
            os.replace(path, out_dir / path.name)
        done = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if created and not done:
            try:
                out_dir.rmdir()
            except OSError:
                pass


@contextmanager
def _progress(total: int, quiet: bool = False):
    """A tqdm bar on stderr when it is a terminal; a bar that draws nothing otherwise."""
    from tqdm import tqdm

    from phongref.validate import terminal

    bar = tqdm(total=total, desc="phongref demos", unit="step", file=sys.stderr, leave=False,
               disable=not terminal.progress_wanted(sys.stderr, quiet))
    try:
        yield bar
    finally:
        bar.close()


# ---------------------------------------------------------------------------
# The contact sheet
# ---------------------------------------------------------------------------



@dataclass(frozen=True)
class SheetLayout:
    """Where everything lies on the contact sheet, in pixels, row 0 at the top.

    Tiles are the demo images unscaled, so a tile's pixels are the PNG's.
    Text sizes follow the tile height so that labels stay readable when the
    sheet is viewed whole.
    """

    tile_width: int
    tile_height: int
    columns: int  # 4 with diffs, 2 without
    rows: int = len(DEMOS)

    @property
    def font(self) -> int:
        return max(10, round(self.tile_height / 20))

    @property
    def gap(self) -> int:
        return max(2, self.font // 3)

    @property
    def label_width(self) -> int:
        return 12 * self.font

    @property
    def header(self) -> int:
        return 5 * self.font

    @property
    def footer(self) -> int:
        return 4 * self.font if self.columns > 2 else self.font

    @property
    def pitch(self) -> int:
        """Rows start this far apart: a tile, or the row's label if taller, and a gap."""
        return max(self.tile_height, 9 * self.font) + self.gap

    @property
    def column_pitch(self) -> int:
        """Columns start this far apart: a tile, or the column's title if wider, and a gap."""
        return max(self.tile_width, 11 * self.font) + self.gap

    @property
    def width(self) -> int:
        return self.label_width + self.columns * self.column_pitch

    @property
    def height(self) -> int:
        return self.header + self.rows * self.pitch + self.footer

    def tile(self, row: int, column: int) -> tuple[int, int]:
        """(top, left) of a tile."""
        inset = (self.column_pitch - self.gap - self.tile_width) // 2  # centred in its column
        return self.header + row * self.pitch, self.label_width + column * self.column_pitch + inset


def contact_sheet(rows: list[dict[str, Shaded]], renderer: str) -> np.ndarray:
    """(H, W, 3) uint8: rows A to H, the shown images then (with a GPU) the diff heat maps.

    ``rows`` holds one {shading: Shaded} per demo, in DEMOS order.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first = rows[0]["phong"]
    tile_h, tile_w = first.shown.alpha.shape
    with_diffs = first.diff is not None
    layout = SheetLayout(tile_w, tile_h, 4 if with_diffs else 2)
    dpi = 100
    # Half a pixel of slack: Agg truncates the figure's size in pixels.
    fig = Figure(figsize=((layout.width + 0.5) / dpi, (layout.height + 0.5) / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    points = layout.font * 72 / dpi

    def text(top: float, left: float, s: str, scale: float = 1.0, **kw) -> None:
        fig.text(left / layout.width, 1 - top / layout.height, s, fontsize=points * scale, va="top", **kw)

    def image(pixels: np.ndarray, top: int, left: int) -> None:
        fig.figimage(pixels, xo=left, yo=layout.height - top - pixels.shape[0], origin="upper")

    source = "GPU" if with_diffs else "CPU"
    what = (f"GPU: {renderer}; diffs against the CPU reference" if with_diffs
            else "CPU reference only (no GPU rendered): no diff columns")
    text(layout.font * 0.4, layout.gap, f"Demos A to H, {tile_w}x{tile_h}: Ka 0.2, Kd 0.5, Ks 0.5\n{what}", 1.1)
    titles = [f"Phong {source}", f"Gouraud {source}"]
    if with_diffs:
        titles += [f"|Phong {source} - CPU|", f"|Gouraud {source} - CPU|"]
    for column, title in enumerate(titles):
        top, left = layout.tile(0, column)
        text(top - 1.6 * layout.font, left + tile_w / 2, title, ha="center")

    for row, (demo, shaded) in enumerate(zip(DEMOS, rows)):
        top, _ = layout.tile(row, 0)
        light, n = demo.caption
        text(top, layout.gap, demo.label, 2.0, weight="bold")
        text(top + 2.4 * layout.font, layout.gap, f"{light}\n{n}", linespacing=1.3)
        for column, shading in enumerate(SHADINGS):
            image(png_bytes(shaded[shading].shown)[..., :3], *layout.tile(row, column))
            if with_diffs:
                image(compare.heat_map_bytes(shaded[shading].diff), *layout.tile(row, column + 2))
        if with_diffs:
            maxima = "\n".join(["max |GPU - CPU|"] + [f"{s.capitalize()} {shaded[s].comparison.max_abs:.1e}"
                                                       for s in SHADINGS])
            text(top + 5.4 * layout.font, layout.gap, maxima, 0.8, linespacing=1.3)

    if with_diffs:
        _colour_bar(layout, image, text)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())
    assert pixels.shape[:2] == (layout.height, layout.width), (pixels.shape, layout)
    return np.ascontiguousarray(pixels[..., :3])


def _colour_bar(layout: SheetLayout, image, text) -> None:
    """The heat maps' scale under the diff columns, with a tick per decade."""
    top = layout.tile(layout.rows, 2)[0] + layout.gap
    left = layout.label_width + 2 * layout.column_pitch
    width = 2 * layout.column_pitch - layout.gap
    lo, hi = compare.HEAT_DECADES
    values = np.logspace(lo, hi, width)
    image(np.repeat(compare.heat_map_bytes(values[None, :]), layout.font, axis=0), top, left)
    # Every decade labelled when the labels (about 3.5 fonts wide) fit, else every other one.
    step = 1 if width / (hi - lo) >= 3.5 * layout.font else 2
    for decade in range(lo, hi + 1, step):
        x = left + (decade - lo) / (hi - lo) * (width - 1)
        align = "left" if decade == lo else "right" if decade == hi else "center"
        text(top + 1.2 * layout.font, x, f"1e{decade}" if decade else "1", 0.8, ha=align)
    text(top + 2.4 * layout.font, left + width / 2,
         f"|GPU - CPU|, log scale; a pixel fails above {compare.DEFAULT_THRESHOLD:g}", 0.8, ha="center")
