"""``phongref check --report DIR``: one self-contained HTML page of every case.

``DIR/index.html`` needs nothing but a browser: the images are embedded as
lossless full-size PNG ``data:`` URIs, the CSS and the script are inline, and
no fonts or scripts are fetched.  Failing cases come first, then UNVERIFIED ones,
then passing ones, each in the order given.  Per case the page shows the settings (shading,
interpolation, specular, size, renderer, the user shaders or "built-in"), why
a failing case failed (``Comparison.reasons``), a note where its float32 bound
is too wide to prove much at some pixels (``Case.notes``), the contract's metrics and
the thresholds (``threshold``, ``min_coverage``), the GPU image, the CPU
reference and the heat map of |GPU - CPU| (the largest difference over R, G and
B) side by side, its unverifiable pixels (``Comparison.unverified``: a bound wider
than the output can show) masked in cyan (magnified by a whole
factor when small, shrunk to fit the row when large), and a full-size view, magnified 1x to 16x, that flips
between GPU and CPU (hover, click, or the F key) so that a difference of a
pixel shows as motion.  Pixels are drawn unsmoothed (``image-rendering:
pixelated``).

The GPU and CPU images are the contract's 8-bit PNG of the colour,
clamp(RGB, 0, 1) with alpha; pixels no polygon covers show a blue checkerboard.
The page's frame, style and script are package data
(``phongref/validate/templates/report.html``, ``report.css``, ``report.js``).

``check`` builds the report in a staging folder (:func:`staged_report`) that
replaces the earlier report when the run ends; each case's worker writes its
failure images and section there as soon as the case is done
(:func:`write_case`).
"""

from __future__ import annotations

import base64
import contextlib
import functools
import html
import importlib.resources
import os
import re
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from phongref.cpu_ref import provenance
from phongref.cpu_ref.output import Frame, check_writable_folder, png_bytes, replaced_atomically, write_pixels
from phongref.runtime import tempfiles
from phongref.runtime.errors import InputError

from . import compare, references
from .results import Case, CaseResult

METRICS = ("covered", "coverage_mismatch", "nonfinite", "max_abs", "max_at", "mean_abs", "rms", "psnr", "nfail",
           "unverified", "gpu_ms", "cpu_ms")
ORDER = {"FAIL": 0, "UNVERIFIED": 1, "UNCHECKED": 2, "PASS": 2}  # the page's order of cases
ZOOMS = (1, 2, 4, 8, 16)  # whole magnifications, so that every pixel is a square of the same size
SIDE_BY_SIDE_PX = 320  # small images are magnified up to this width side by side
FLIP_PX = 768  # and up to this in the flip view


def write_html_report(report_dir: Path, results: list[CaseResult], thresholds: dict[str, float]) -> Path:
    """Write ``report_dir/index.html`` atomically and return its path.

    Parameters
    ----------
    report_dir : Path                created if missing
    results : list of CaseResult     in run order; case numbers on the page follow it
    thresholds : dict of str to float
        shown at the top, e.g. {"threshold": compare.DEFAULT_THRESHOLD,
        "edge_margin": compare.EDGE_MARGIN}; each case shows its own
        comparison threshold in place of "threshold".
    """
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    for number, result in enumerate(results, 1):
        write_section(report_dir, number, result, thresholds)
    return write_index(report_dir, [r.case for r in results], thresholds)


def write_section(report_dir: Path, number: int, result: CaseResult, thresholds: dict) -> Path:
    """Write one case's part of the page (its images embedded) as soon as the case is done.

    ``phongref check`` calls this in the worker that rendered the case, so that
    no process keeps the images of every case until the page is written.
    """
    folder = Path(report_dir) / SECTIONS
    folder.mkdir(exist_ok=True)
    path = folder / f"{number:06d}.html"
    path.write_text(_case_section(number, result, thresholds, _legend()), encoding="utf-8")
    return path


def write_index(report_dir: Path, cases: list[Case], thresholds: dict) -> Path:
    """Write ``report_dir/index.html`` (atomically) from the cases' summaries and their sections.

    The page is streamed section by section, so its size does not count in
    memory; the sections' folder is removed afterwards.  A case without a
    section (it could not be rendered: ``Comparison.fault``) gets one that says why.
    """
    report_dir = Path(report_dir)
    numbered = sorted(enumerate(cases, 1), key=lambda item: ORDER[_status(item[1])])  # stable: failures first
    head, tail = _template("report.html").format(
        title=_e(_counts_text(cases)),
        counts=_counts_html(cases),
        thresholds=_dl("thresholds", thresholds),
        summary="".join(_summary_row(n, c) for n, c in numbered),
        cases=_CASES_MARK,
        css=_template("report.css"),
        js=_template("report.js"),
    ).split(_CASES_MARK)
    sections = report_dir / SECTIONS
    try:
        with replaced_atomically(report_dir / "index.html") as tmp, open(tmp, "w", encoding="utf-8") as page:
            page.write(head)
            for number, case in numbered:
                section = sections / f"{number:06d}.html"
                page.write(section.read_text(encoding="utf-8") if section.exists() else _fault_section(number, case))
            page.write(tail)
    finally:
        shutil.rmtree(sections, ignore_errors=True)
    return report_dir / "index.html"


SECTIONS = ".sections"  # the cases' parts of the page, until it is written
_CASES_MARK = "\0cases\0"
TEMPLATES = "templates"  # the page's files, package data beside this module


@functools.cache
def _template(name: str) -> str:
    """A file of the page (report.html, report.css, report.js), read once per process."""
    return (importlib.resources.files(__package__) / TEMPLATES / name).read_text(encoding="utf-8")


def _legend() -> str:
    return _data_uri(compare.heat_map_bytes(np.logspace(*compare.HEAT_DECADES, 256, dtype=np.float32)[None, :]),
                     ("R", "G", "B"))


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value) -> str:
    return str(value) if isinstance(value, (str, int, np.integer)) else f"{value:.4g}"


def _status(case: Case) -> str:
    if not case.cpu_checked:
        return "UNCHECKED"  # --no-cpu: the CPU comparison is shown, not applied
    return case.comparison.verdict  # PASS, FAIL or UNVERIFIED


def _counts(cases: list[Case]) -> tuple[int, int, int]:
    """(failed, unverified, passed) cases against the CPU reference."""
    failed = sum(c.verdict == "FAIL" for c in cases)
    unverified = sum(c.verdict == "UNVERIFIED" for c in cases)
    return failed, unverified, len(cases) - failed - unverified


def _counts_text(cases: list[Case]) -> str:
    failed, unverified, passed = _counts(cases)
    middle = f", {unverified} unverified" if unverified else ""
    return f"phongref check: {failed} failed{middle}, {passed} passed"


def _counts_html(cases: list[Case]) -> str:
    failed, unverified, passed = _counts(cases)
    middle = f', <span class="UNVERIFIED">{unverified} unverified</span>' if unverified else ""
    return (f'<span class="FAIL">{failed} failed</span>{middle}, <span class="PASS">{passed} passed</span>'
            f" of {len(cases)} case{'' if len(cases) == 1 else 's'}")


def _dl(caption: str, values: dict) -> str:
    items = "".join(f"<div><dt>{_e(k)}</dt><dd>{_e(_fmt(v))}</dd></div>" for k, v in values.items())
    return f'<dl class="values"><div class="caption">{caption}</div>{items}</dl>'


def _scale_rgb(c: compare.Comparison) -> dict:
    """``{"scale_threshold_rgb": "r, g, b"}`` where the channels' scale parts differ, else nothing."""
    r, g, b = c.scale_threshold_rgb
    return {} if r == g == b else {"scale_threshold_rgb": ", ".join(_fmt(v) for v in (r, g, b))}


def _summary_row(number: int, case: Case) -> str:
    c = case.comparison
    cells = [f'<a href="#case-{number}">{_status(case)}</a>', f'<a href="#case-{number}">{_e(case.scene)}</a>',
             f"{_e(case.shading)}/{_e(case.interpolation)}", f"{c.width}&times;{c.height}",
             *(_e(_fmt(v)) for v in (c.max_abs, c.nfail, c.coverage_mismatch, c.nonfinite, case.gpu_ms, case.cpu_ms))]
    return f'<tr class="{_status(case)}"><td>{number}</td>' + "".join(f"<td>{x}</td>" for x in cells) + "</tr>"


def _case_section(number: int, result: CaseResult, thresholds: dict, legend: str) -> str:
    case, c = result.case, result.case.comparison
    at = c.max_at  # the worst pixel (x, y, channel), row 0 at the top, as idiff prints it
    values = {**asdict(c), "max_at": f"({at['x']}, {at['y']}, {at['channel']})" if at else "none",
              "gpu_ms": case.gpu_ms, "cpu_ms": case.cpu_ms}
    small = _zoom(c.width, c.height, SIDE_BY_SIDE_PX)
    big = _zoom(c.width, c.height, FLIP_PX)
    w, h = c.width * small, c.height * small
    gpu = _data_uri(png_bytes(_png_safe(result.gpu)), ("R", "G", "B", "A"))
    cpu = _data_uri(png_bytes(_png_safe(result.cpu)), ("R", "G", "B", "A"))
    heat = _data_uri(compare.heat_map_bytes(result.diff, result.unverified), ("R", "G", "B"))
    at = 100.0 * float(compare.heat_level(c.threshold))
    zooms = "".join(f'<button type="button" data-zoom="{z}"{" class=on" if z == big else ""}>{z}&times;</button>'
                    for z in ZOOMS)
    return f"""
<section class="case {_status(case)}" id="case-{number}">
<h2><span class="badge">{_status(case)}</span> {number}. {_e(case.scene)}</h2>
<p class="meta">{_e(case.shading)} / {_e(case.interpolation)} &middot; specular {_e(case.specular)}
 &middot; {c.width}&times;{c.height} &middot; {_e(case.renderer)}</p>
<p class="meta">vert {_e(case.vert or "built-in")} &middot; frag {_e(case.frag or "built-in")}</p>
{_reasons(c)}
{_worst(case)}
{_notes(case)}
{_dl("metrics", {k: values[k] for k in METRICS})}
{_dl("thresholds", {**thresholds, "threshold": c.threshold, "relative_threshold": c.relative_threshold,
                    "scale_threshold": c.scale_threshold, **_scale_rgb(c), "min_coverage": c.min_coverage,
                    "bound": _bound_text(c)})}
<div class="images">
<figure style="flex: 0 1 {w}px"><img id="gpu-{number}" class="px" src="{gpu}" width="{w}" height="{h}" alt="GPU">
<figcaption>GPU</figcaption></figure>
<figure style="flex: 0 1 {w}px"><img id="cpu-{number}" class="px" src="{cpu}" width="{w}" height="{h}" alt="CPU reference">
<figcaption>CPU reference</figcaption></figure>
<figure style="flex: 0 1 {w}px"><img id="diff-{number}" class="px" src="{heat}" width="{w}" height="{h}" alt="|GPU - CPU| heat map">
<figcaption>|GPU &minus; CPU|, log scale{_mask_caption(c)}
<span class="legend"><img class="px" src="{legend}" alt="heat map scale"><i style="left:{at:.1f}%"></i></span>
<span class="ticks"><span>1e-7</span><span class="at" style="left:{at:.1f}%">threshold {_e(_fmt(c.threshold))}</span>
<span>&ge; 1, NaN</span></span>
</figcaption></figure>
</div>
<div class="flip" tabindex="0" data-gpu="gpu-{number}" data-cpu="cpu-{number}">
<p class="bar">Showing <b class="shown">GPU</b> &middot; hover, click or press F to flip GPU/CPU &middot; zoom {zooms}</p>
<div class="view"><img class="px" width="{c.width * big}" height="{c.height * big}" alt="GPU/CPU flip view"></div>
</div>
</section>"""


def _bound_text(c: compare.Comparison) -> str:
    """The bound image's summary: median and largest, where."""
    top = c.bound_max
    if top is None:
        return "none"
    return f"median {c.bound_median:.2g}, max {top.bound:.2g} at {top}"


def _mask_caption(c: compare.Comparison) -> str:
    """The heat map's caption for its mask: the unverifiable pixels in cyan (nothing when none)."""
    if not c.unverified:
        return ""
    return (f'<br><span class="mask">cyan: {c.unverified} unverifiable pixel{"" if c.unverified == 1 else "s"}'
            f" (bound above {c.unverifiable_above:.3g} &times; max(1, |CPU|))</span>")


def _fault_section(number: int, case: Case) -> str:
    """A case that could not be rendered (its worker died or timed out): why, and no images."""
    return f"""
<section class="case FAIL" id="case-{number}">
<h2><span class="badge">FAIL</span> {number}. {_e(case.scene)}</h2>
<p class="meta">{_e(case.shading)} / {_e(case.interpolation)} &middot; specular {_e(case.specular)}
 &middot; {case.comparison.width}&times;{case.comparison.height} &middot; {_e(case.renderer)}</p>
{_reasons(case.comparison)}
</section>"""


def _worst(case: Case) -> str:
    """A failing case's worst pixel with the GPU, CPU and exact values (results.Case.worst); nothing when none."""
    if case.worst is None or not case.comparison.failed:
        return ""
    return f'<p class="worst">{_e(case.worst.describe(case.scene))}</p>'


def _notes(case: Case) -> str:
    """The case's notes (results.Case.notes: a bound too wide to prove much), as a list; nothing when none."""
    if not case.notes:
        return ""
    return '<ul class="notes">' + "".join(f"<li>NOTE {_e(n)}</li>" for n in case.notes) + "</ul>"


def _reasons(c: compare.Comparison) -> str:
    """Why a case failed (compare.Comparison.reasons), as a list; nothing when it passed."""
    if not c.failed:
        return ""
    return '<ul class="reasons">' + "".join(f"<li>{_e(r)}</li>" for r in c.reasons) + "</ul>"


def _zoom(width: int, height: int, target: int) -> int:
    """The largest of ZOOMS that fits an image into ``target`` pixels (1 at least)."""
    return max([z for z in ZOOMS if z * max(width, height) <= target], default=1)


def _png_safe(frame: Frame) -> Frame:
    """NaN has no 8-bit value: shown as 0 (the heat map marks it white-hot)."""
    return Frame(np.where(np.isnan(frame.rgb), 0.0, frame.rgb), frame.alpha, frame.depth)


def _data_uri(pixels: np.ndarray, channels: tuple[str, ...]) -> str:
    """A lossless PNG ``data:`` URI of (H, W, C) uint8 pixels."""
    with tempfile.TemporaryDirectory() as tmp:
        path = write_pixels(pixels, channels, Path(tmp) / "image.png")
        return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


# check's report folder ----------------------------------------------------------------

REPORT_MARK = ".phongref-report"  # marks a folder as a report that a later run may replace


@contextlib.contextmanager
def staged_report(report: Path | None):
    """A staging folder beside ``report`` (None: none), swapped in for it when the run succeeds.

    An interrupted, killed or disk-full run leaves the earlier report as it
    was (and its own staging folder, named by runtime.tempfiles' scheme, is
    removed then, or by the next run); a finished run replaces the whole
    folder, so no failure folder of an earlier run stays.  A folder that holds
    anything but a phongref report is refused rather than replaced.
    """
    if report is None:
        yield None
        return
    _check_report_target(report)
    try:
        report.parent.mkdir(parents=True, exist_ok=True)
        tempfiles.remove_stale(report.parent)
        staging = tempfiles.make_staging(report.parent, report.name)
    except OSError as exc:
        raise InputError(f"{report}: cannot create report folder: {exc.strerror}") from None
    try:
        yield staging
        (staging / REPORT_MARK).touch()
        _swap_in(staging, report)
    except OSError as exc:  # a full disk, a folder that became unwritable: the earlier report stays
        raise InputError(f"{report}: cannot write report: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _check_report_target(report: Path) -> None:
    if report.exists() and not report.is_dir():
        raise InputError(f"{report}: cannot create report folder: it is a file")
    if report.is_dir():  # it is replaced at the end: refuse up front what could not be
        check_writable_folder(report, "report folder")
    if report.is_dir() and any(report.iterdir()) and not _is_report(report):
        raise InputError(f"{report}: report folder holds files that are not a phongref report; "
                         "give a new or empty folder")


def _is_report(folder: Path) -> bool:
    """A folder this command wrote (its mark, or an earlier version's index.html)."""
    if (folder / REPORT_MARK).exists():
        return True
    try:
        with open(folder / "index.html", encoding="utf-8", errors="replace") as page:
            return "<h1>phongref check</h1>" in page.read(4096)  # the heading of templates/report.html
    except OSError:
        return False


def _swap_in(staging: Path, report: Path) -> None:
    """Put the staging folder in the report's place; the earlier report is removed after."""
    old = report.parent / tempfiles.temporary_name(report.name) if report.exists() else None
    try:
        if old is not None:
            os.rename(report, old)
        try:
            os.rename(staging, report)
        except OSError:
            if old is not None:  # the earlier report back in its place
                os.rename(old, report)
            raise
    except OSError as exc:
        raise InputError(f"{report}: cannot replace report folder: {exc.strerror}") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_case(report: Path, index: int, result: CaseResult, ref: references.ReferenceResult | None,
               thresholds: dict) -> None:
    """A finished case's failure images and its section of the page, written at once."""
    if result.case.verdict == "FAIL":
        write_failure(report, index, result)
    if ref is not None and ref.status == "failed":
        write_reference_failure(report, index, result, ref)
    write_section(report, index, result, thresholds)


def write_failure(report: Path, index: int, result: CaseResult) -> Path:
    """GPU and CPU images, the difference and its heat map of a failing case, in its own folder."""
    case = result.case
    folder = report / re.sub(r"[^\w.-]", "_", f"{index:03d}_{Path(case.scene).stem}_{case.shading}_{case.interpolation}")
    attributes = {"gpu": result.gpu_attributes, "cpu": result.cpu_attributes,
                  "diff": provenance.difference_attributes(result.gpu_attributes, "|gpu - cpu|")}
    references.write_comparison_images(folder, result.diff, threshold=case.comparison.threshold,
                                       attributes=attributes, gpu=result.gpu, cpu=result.cpu)
    return folder


def write_reference_failure(report: Path, index: int, result: CaseResult, ref: references.ReferenceResult) -> Path:
    """GPU and stored reference images, the difference and its heat map of a failing stored reference."""
    folder = report / f"{index:03d}_{Path(result.case.scene).stem}_reference"
    attributes = {"gpu": result.gpu_attributes,
                  "reference": {**references.stored_attributes(ref.path), "phongref:image": f"stored reference {ref.path}"},
                  "diff": provenance.difference_attributes(result.gpu_attributes, "|gpu - reference|")}
    references.write_comparison_images(folder, ref.diff, threshold=ref.comparison.threshold, attributes=attributes,
                                       gpu=result.gpu, reference=ref.reference)
    return folder
