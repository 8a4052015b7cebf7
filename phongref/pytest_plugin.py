"""pytest plugin shipped with phongref (entry point ``pytest11``).

A test renders a scene on the GPU, optionally with its own shaders, and
asserts that the frame agrees with the CPU reference and, when given, with a
stored reference image::

    def test_my_phong_shader(phongref):
        phongref.check("scenes/seed.toml", frag="shaders/my_phong.frag",
                       reference="references", image={"width": 128, "height": 128})

Fixture ``phongref``
--------------------
``phongref.check(scene, *, model=None, vert=None, frag=None, reference=None, cpu=True,
threshold=None, relative=None, min_coverage=None, allow_empty=False, name=None,
options=None, unverifiable_above=None, allow_unverified=False, **overrides) -> Checked``

- ``scene``: a scene file (TOML) or a :class:`cpu_ref.scene.Scene`;
  ``overrides`` replace fields per section, as ``Scene.with_overrides``:
  ``shading={"model": "gouraud"}``, ``image={"width": 64, "height": 64}``.
- ``model``: the shading model, a built-in name or your own ``"toon.py:Toon"``
  (its GLSL pair on the GPU, its CPU twin on the CPU; see :mod:`cpu_ref.programs`);
  its uniforms as ``uniforms={"u_bands": 4}``, defines as ``defines={"BANDS": 4}``.
  A mapping instead overrides the scene's ``[model]`` section, as the other
  sections' keywords do: ``model={"rotate": [30.0, 0.0, 0.0]}``.
- ``vert``, ``frag``: user shader files (the interface of :mod:`gpu.programs`).
- ``reference``: a folder of stored references (named and looked up per
  renderer as :mod:`phongref.validate.references` describes; the name's stem is ``name``,
  else the scene file's stem, else the test's name), or one ``.exr`` file.
- ``cpu``: also compare with the CPU reference (the default).  Without it
  the CPU reference still runs: its geometry gives the edge pixels; a
  reference written then says so in its metadata
  (``phongref:checked_against``, :mod:`cpu_ref.provenance`).
- ``threshold``, ``relative``: as ``phongref check --threshold T --relative R``.
  The check against the CPU reference is check's own
  (:func:`phongref.validate.cases.compare_case`): by default a channel fails
  above the larger of :data:`phongref.validate.compare.DEFAULT_THRESHOLD`
  (1e-3) and the CPU frame's float32 bound at that pixel and channel (its bound image,
  ``phongref.render(..., "cpu").bound``); ``threshold`` alone is an absolute
  threshold, ``relative`` adds ``relative * |CPU value|`` instead of the
  bound.  ``options``: the CPU reference's :class:`cpu_ref.pipeline.CpuOptions`.
- ``min_coverage``: the check fails when the CPU reference covers fewer
  pixels (default 1, as ``phongref check --min-coverage``): an empty frame,
  the model off-screen or behind the eye, proves nothing.  ``allow_empty=True``
  lets it pass (as ``--allow-empty``); giving both, a threshold that is not
  a positive finite number or a min_coverage below 1 is a ValueError.

- ``unverifiable_above``, ``allow_unverified``: as ``phongref check
  --unverifiable-above F --allow-unverified``.  A check against the CPU
  reference whose verdict is UNVERIFIED (no rule fails, but some covered
  pixel's float32 bound exceeds F, default 1/256, times max(1, |CPU value|):
  the check cannot prove it) fails the test with ``UNVERIFIED`` and the worst
  such pixel in its message, unless ``allow_unverified=True`` or the option
  ``--phongref-allow-unverified`` is given; the count is the user property
  ``phongref.unverified``, the verdict ``phongref.verdict``.

Relative paths (scene, shaders, reference) are taken from the test file's
folder, so a suite passes from any working directory.

A disagreement raises AssertionError with one line per finding: the metrics
(nfail, coverage_mismatch, nonfinite, max_abs, mean_abs, rms, psnr) and the
path of the diff heat map, written with the two frames (EXR) and the raw
difference under the test's ``tmp_path`` (or ``--phongref-report DIR``).  A
missing stored reference fails too, unless ``--phongref-update`` is given.

A check whose float32 bound is too wide to prove much at some pixels
(:attr:`phongref.validate.results.Case.notes`, its unverifiable pixels: the
naive ``pow(R.V, n)`` at a large n, the stable form at a huge one) says so:
each note is a ``NOTE`` line in the terminal summary's ``phongref`` section,
a line of the failure's message when the check fails, and the user property
``phongref.note``; with no failing rule the check is UNVERIFIED and fails
the test unless allowed (above).

Each check records its settings and metrics with ``record_property``
(``phongref.scene``, ``phongref.shading``, ... ``phongref.max_abs``,
``phongref.nfail``, ``phongref.passed``, ``phongref.reference_status``), so
pytest's ``--junitxml`` file carries them as ``<property>`` elements of the
test; a test with several checks repeats the names, in order.  Images written
by the plugin (diff folders, references) carry the provenance metadata of
:mod:`cpu_ref.provenance`.

Options
-------
``--phongref-update``: write missing and failing stored references (the GPU
frame) instead of failing on them, only where the frame agrees with the CPU
reference (or ``cpu=False``); matching ones are left untouched, and the
terminal summary lists what was written, by this process or, under
pytest-xdist (``-n N``), by every worker (each check that writes records
the property ``phongref.reference_written``, which reaches the controller
with the test's report).  Workers updating one folder take its lock
(:func:`phongref.validate.references.check_reference`): two tests of the same
reference never refuse or clobber each other's file.
``--phongref-allow-unverified``: let UNVERIFIED checks pass (their unverifiable
pixels are noted as a ``NOTE``), as ``allow_unverified=True`` on every check.
``--phongref-report DIR``: write the diff images of failing checks under DIR,
one folder per test, and at the end of the session ``DIR/index.html``: the
self-contained HTML report of ``phongref check --report``
(:mod:`phongref.validate.report`) with one case per check made against the
CPU reference (``cpu=True``), failures first.  Its ``gpu_ms`` and ``cpu_ms``
are the times of the check's one render each (not warm frames).  The
session's frames are kept in memory until then.  DIR is created at start-up;
one that cannot be is a usage error.

One GL context serves the whole session (:func:`gpu.context.get_context`,
``PHONGREF_GL`` picks the backend).  The CPU reference's threads follow
``PHONGREF_THREADS``, else :mod:`runtime.threads`' default (one per
pytest-xdist worker).  Importing this module loads neither GL,
numba nor OpenImageIO: it is imported by every pytest run in an environment
where phongref is installed.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from phongref.cpu_ref.output import Frame
    from phongref.cpu_ref.pipeline import CpuOptions
    from phongref.cpu_ref.scene import Scene
    from phongref.validate.cases import CpuRender
    from phongref.validate.compare import Comparison
    from phongref.validate.references import Location, ReferenceResult

UPDATE_OPTION = "--phongref-update"
ALLOW_UNVERIFIED_OPTION = "--phongref-allow-unverified"
REPORT_OPTION = "--phongref-report"
# The user property of a check that wrote a stored reference (its describe() line).  It travels
# with the test's report, so the controller of a pytest-xdist run sees what each worker wrote.
WRITTEN_PROPERTY = "phongref.reference_written"
# The user property of each note of a check whose float32 bound is too wide to prove much (unverifiable pixels)
# (phongref.validate.results.Case.notes), "<scene> (<settings>): <note>"; it travels as the one above.
NOTE_PROPERTY = "phongref.note"
_RESULTS = pytest.StashKey[list]()  # CaseResult of every check against the CPU reference, for the report
_PAGE = pytest.StashKey[Path]()  # the report written


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("phongref", "phongref image checks")
    group.addoption(UPDATE_OPTION, action="store_true",
                    help="write missing and failing stored references instead of failing on them")
    group.addoption(ALLOW_UNVERIFIED_OPTION, action="store_true",
                    help="let checks whose verdict is UNVERIFIED (a float32 bound wider than the output can show "
                         "at some pixel) pass instead of failing")
    group.addoption(REPORT_OPTION, metavar="DIR", type=Path,
                    help="write an HTML report of the session's checks (DIR/index.html) and the diff images "
                         "of failing checks here (default: diff images in each test's tmp_path)")


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_RESULTS] = []
    report = config.getoption(REPORT_OPTION, None)
    if report is not None:
        try:
            report.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise pytest.UsageError(f"{REPORT_OPTION} {report}: cannot create report folder: {exc.strerror}") from None
        if not os.access(report, os.W_OK | os.X_OK):  # read-only even for root (EROFS)
            raise pytest.UsageError(f"{REPORT_OPTION} {report}: report folder cannot be written")


def pytest_sessionfinish(session: pytest.Session, exitstatus) -> None:
    config = session.config
    report = config.getoption(REPORT_OPTION, None)
    if report is None or hasattr(config, "workerinput"):  # xdist workers leave the page to the controller
        return
    from phongref.validate import compare
    from phongref.validate.report import write_html_report

    config.stash[_PAGE] = write_html_report(report, config.stash.get(_RESULTS, []),
                                            {"edge_margin": compare.EDGE_MARGIN})


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    written = written_references(terminalreporter.stats)
    notes = reported(terminalreporter.stats, NOTE_PROPERTY)
    page = config.stash.get(_PAGE, None)
    if written or notes or page:
        terminalreporter.section("phongref")
    for note in notes:
        terminalreporter.write_line(f"NOTE {note}")
    if written:
        terminalreporter.write_line(f"{len(written)} stored reference(s) written:")
        for line in written:
            terminalreporter.write_line(f"  {line}")
    if page:
        terminalreporter.write_line(f"phongref report: {page}")


def written_references(stats: dict[str, list]) -> list[str]:
    """The references written this session, from the tests' reports (this process's or, under
    pytest-xdist, the workers'), in the order the tests were reported."""
    return reported(stats, WRITTEN_PROPERTY)


def reported(stats: dict[str, list], prop: str) -> list[str]:
    """The values of the user property ``prop`` in the tests' reports (this process's or, under
    pytest-xdist, the workers'), in the order the tests were reported."""
    reports = sorted((r for rs in stats.values() for r in rs if getattr(r, "when", None) == "call"),
                     key=lambda r: getattr(r, "start", 0.0))
    return [value for r in reports for name, value in getattr(r, "user_properties", ()) if name == prop]


@dataclass(frozen=True)
class Checked:
    """What a passing ``phongref.check`` saw.

    gpu : Frame                       the GPU frame
    cpu : Comparison | None           against the CPU reference (None with cpu=False)
    reference : ReferenceResult | None  against the stored reference (None without one)
    """

    gpu: Frame
    cpu: Comparison | None
    reference: ReferenceResult | None


@dataclass(frozen=True)
class _Rendered:
    """One check's renders: the GPU frame, the CPU reference's render as check's cases make it
    (:class:`phongref.validate.cases.CpuRender`: its frame with the bound image, edge pixels, edge
    fragments, silhouette, depth allowance), GL_RENDERER, the GPU frame's time (ms), provenance."""

    gpu: Frame
    reference: CpuRender
    renderer: str
    gpu_ms: float
    gpu_attributes: dict
    cpu_attributes: dict

    @property
    def cpu(self) -> Frame:
        return self.reference.frame

    @property
    def edge(self):
        return self.reference.edge


def check_environment() -> None:
    """Refuse a malformed PHONGREF_THREADS before the first check, with its one-line message."""
    from phongref.runtime import threads

    threads.from_environment()


@pytest.fixture(scope="session")
def _phongref_session() -> None:
    check_environment()


@pytest.fixture
def phongref(request: pytest.FixtureRequest, _phongref_session: None) -> Phongref:
    """Render scenes on the GPU and check them against the CPU and stored references."""
    return Phongref(request)


class Phongref:
    """The ``phongref`` fixture's value; see the module docstring."""

    def __init__(self, request: pytest.FixtureRequest) -> None:
        self._request = request
        self._base = Path(request.path).parent
        self._count = 0  # checks so far in this test, to keep their image folders apart

    @property
    def update(self) -> bool:
        return bool(self._request.config.getoption(UPDATE_OPTION))

    def check(self, scene: str | Path | Scene, *, model: str | Mapping | None = None,
              vert: str | Path | None = None, frag: str | Path | None = None,
              reference: str | Path | None = None, cpu: bool = True, threshold: float | None = None,
              relative: float | None = None, min_coverage: int | None = None, allow_empty: bool = False,
              name: str | None = None, options: CpuOptions | None = None, unverifiable_above: float | None = None,
              allow_unverified: bool = False, **overrides: dict) -> Checked:
        """Render ``scene`` on the GPU and assert agreement; see the module docstring."""
        __tracebackhide__ = True
        from phongref.cpu_ref.scene_file import load_scene
        from phongref.validate.compare import DEFAULT_MIN_COVERAGE, DEFAULT_THRESHOLD

        if allow_empty and min_coverage is not None:
            raise ValueError("phongref.check: give min_coverage or allow_empty, not both")
        if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
            raise ValueError(f"phongref.check: threshold must be a positive finite number, got {threshold!r}")
        if relative is not None and not (math.isfinite(relative) and relative >= 0):
            raise ValueError(f"phongref.check: relative must be a finite number >= 0, got {relative!r}")
        if unverifiable_above is not None and not (math.isfinite(unverifiable_above) and unverifiable_above > 0):
            raise ValueError("phongref.check: unverifiable_above must be a positive finite number, "
                             f"got {unverifiable_above!r}")
        if min_coverage is not None and min_coverage < 1:
            raise ValueError(f"phongref.check: min_coverage must be 1 or more, got {min_coverage!r}; "
                             "pass allow_empty=True to accept empty frames")
        self._count += 1
        threshold_given = threshold is not None
        threshold = DEFAULT_THRESHOLD if threshold is None else threshold
        min_coverage = 0 if allow_empty else DEFAULT_MIN_COVERAGE if min_coverage is None else min_coverage
        if isinstance(scene, (str, Path)):
            name = name or Path(scene).stem
            scene = load_scene(self._path(scene))
        if isinstance(model, Mapping):  # the [model] section's keys, as image= and shading= are theirs
            overrides["model"], model = model, None
        scene = scene.with_overrides(**overrides)
        if model is not None:
            from phongref.api import with_model

            scene = with_model(scene, model, base_dir=self._base)
        name = name or re.sub(r"[^A-Za-z0-9._-]+", "_", self._request.node.name)

        from phongref.validate.cases import scene_bounds
        from phongref.validate.compare import UNVERIFIABLE

        # check's rule: the derived float32 bound unless a number is given (threshold alone: absolute only)
        relative = 0.0 if relative is None and threshold_given else relative
        bounds = scene_bounds(scene, relative)
        verdict = {"relative": relative, "unverifiable": UNVERIFIABLE if unverifiable_above is None
                   else float(unverifiable_above),
                   "allow_unverified": allow_unverified or bool(self._request.config.getoption(ALLOW_UNVERIFIED_OPTION))}
        r = self._render(scene, vert, frag, options)
        shading, image = scene.shading, scene.image
        from phongref.cpu_ref.programs import model_label

        label = f"{scene.source} ({model_label(shading.model)}/{shading.interpolation} {image.width}x{image.height})"
        problems = []
        cpu_result = None
        if cpu:
            cpu_result, problem = self._against_cpu(label, scene, r, threshold, min_coverage, vert, frag, verdict)
            problems.append(problem)
        ref_result = None
        if reference is not None:
            location = self._location(reference, name, scene, r.renderer)
            ref_result, problem = self._against_reference(label, r, location, threshold, cpu_result, bounds)
            problems.append(problem)
        self._record(scene, r.renderer, cpu_result, ref_result)
        problems = [p for p in problems if p]
        if problems:
            raise AssertionError("\n".join(problems))
        return Checked(r.gpu, cpu_result, ref_result)

    def _render(self, scene: Scene, vert, frag, options: CpuOptions | None) -> _Rendered:
        """Both frames (through the API), the CPU geometry's edge pixels, GL_RENDERER, times, provenance."""
        import time

        from phongref import api
        from phongref.cpu_ref.pipeline import CpuOptions

        from phongref.gpu.context import get_context
        from phongref.validate.cases import CpuRender, driver_options

        # The CPU reference snaps to the sub-pixel grid of the context the GPU frame comes from.
        options = driver_options(options or CpuOptions(), get_context())
        vert, frag = self._path(vert), self._path(frag)
        start = time.perf_counter()
        gpu = api.render(scene, "gpu", vert=vert, frag=frag)
        middle = time.perf_counter()
        cpu = api.render(scene, "cpu", precision=options.precision, primitive=options.primitive,
                         evaluation=options.evaluation, subpixel_bits=options.subpixel_bits)
        end = time.perf_counter()
        reference = CpuRender(cpu.frame, cpu.edges, (end - middle) * 1e3, options, cpu.edge_fragments,
                              cpu.depth_bound, cpu.silhouette)
        return _Rendered(gpu.frame, reference, gpu.renderer, (middle - start) * 1e3, gpu.provenance(),
                         cpu.provenance())

    def _against_cpu(self, label: str, scene: Scene, r: _Rendered, threshold: float, min_coverage: int,
                     vert, frag, verdict: dict):
        """The Comparison, and the failure's line (None when it passed); kept for the report.

        The case is check's (:func:`phongref.validate.cases.compare_case`, the same rules, bound
        image and allowances); ``verdict``: ``relative`` (None: the bound image), ``unverifiable``,
        ``allow_unverified``."""
        import dataclasses

        from phongref.cpu_ref.provenance import difference_attributes
        from phongref.validate.cases import compare_case
        from phongref.validate.references import format_metrics
        from phongref.validate.results import CaseResult

        checked = compare_case(Path(str(scene.source)), scene, r.renderer, r.gpu, r.gpu_ms, r.reference, threshold,
                               min_coverage, self._path(vert), self._path(frag), verdict["relative"],
                               verdict["unverifiable"], verdict["allow_unverified"])
        # the case names the shaders as the test gave them (the provenance read the resolved files)
        case = dataclasses.replace(checked.case, scene=str(scene.source), vert=None if vert is None else str(vert),
                                   frag=None if frag is None else str(frag))
        result, diff, worst = case.comparison, checked.diff, case.worst
        self._request.config.stash[_RESULTS].append(
            CaseResult(case, r.gpu, r.cpu, diff, r.edge, r.gpu_attributes, r.cpu_attributes,
                       unverified=checked.unverified))
        notes = [f"{label}: {note}" for note in case.notes]
        self._request.node.user_properties.extend((NOTE_PROPERTY, note) for note in notes)
        if result.passed:
            return result, None
        if not result.failed:  # UNVERIFIED: nothing wrong was seen, and the check could not prove the pixels
            return result, (f"UNVERIFIED {label}: {result.unverified_text} "
                            f"(allow_unverified=True or {ALLOW_UNVERIFIED_OPTION} lets it pass)")
        attributes = {"gpu": r.gpu_attributes, "cpu": r.cpu_attributes,
                      "diff": difference_attributes(r.gpu_attributes, "|gpu - cpu|")}
        heat = self._images("cpu", diff, threshold, attributes, gpu=r.gpu, cpu=r.cpu)
        shown = "" if worst is None else f"; {worst.describe(str(scene.source))}"
        return result, "\n".join([f"GPU and CPU reference disagree on {label}: {'; '.join(result.reasons)}: "
                                   f"{format_metrics(result)}{shown}; diff image {heat}", *(f"NOTE {n}" for n in notes)])

    def _against_reference(self, label: str, r: _Rendered, location: Location, threshold: float,
                           cpu_result: Comparison | None, bounds: tuple = (0.0, 0.0)):
        """The ReferenceResult, and the failure's line (None when matched or written).

        An update writes only a trusted frame: one the CPU reference accepted
        (or any with cpu=False).
        """
        from phongref.cpu_ref.provenance import difference_attributes, reference_attributes
        from phongref.validate.references import check_reference, stored_attributes

        trusted = cpu_result is None or cpu_result.passed
        result = check_reference(r.gpu, location, r.edge, threshold, update=self.update and trusted,
                                 attributes=reference_attributes(r.gpu_attributes, cpu_result is not None),
                                 bounds=bounds)
        if result.status == "written":
            self._request.node.user_properties.append((WRITTEN_PROPERTY, result.describe(UPDATE_OPTION)))
        if result.passed:
            return result, None
        refused = None
        if self.update and not trusted:
            refused = (f"the GPU frame disagrees with the CPU reference ({'; '.join(cpu_result.reasons)})"
                       if cpu_result.failed else
                       f"the GPU frame could not be verified against the CPU reference ({cpu_result.unverified_text})")
        line = f"{label}: {result.describe(UPDATE_OPTION, refused)}"
        if result.status == "failed":
            attributes = {"gpu": r.gpu_attributes,
                          "reference": {**stored_attributes(result.path),
                                        "phongref:image": f"stored reference {result.path}"},
                          "diff": difference_attributes(r.gpu_attributes, "|gpu - reference|")}
            heat = self._images("reference", result.diff, threshold, attributes, gpu=r.gpu, reference=result.reference)
            line += f"; diff image {heat}"
        return result, line

    def _record(self, scene: Scene, renderer: str, cpu: Comparison | None, ref: ReferenceResult | None) -> None:
        """The check's settings and metrics as the test's user properties (pytest's record_property)."""
        from phongref.cpu_ref.programs import model_label

        s = scene.shading
        values = {"scene": str(scene.source), "shading": model_label(s.model), "interpolation": s.interpolation,
                  "specular": s.specular, "size": f"{scene.image.width}x{scene.image.height}", "renderer": renderer}
        if cpu is not None:
            values.update({k: getattr(cpu, k) for k in ("covered", "coverage_mismatch", "nonfinite", "max_abs",
                                                         "mean_abs", "rms", "psnr", "nfail", "threshold",
                                                         "min_coverage", "unverified")})
            values.update({"passed": cpu.passed, "verdict": cpu.verdict, "reasons": "; ".join(cpu.reasons)})
        if ref is not None:
            values.update({"reference": str(ref.path), "reference_status": ref.status})
        for key, value in values.items():
            self._request.node.user_properties.append((f"phongref.{key}", value))

    def _path(self, path: str | Path | None) -> Path | None:
        """A path as given when absolute, else relative to the test file's folder."""
        return None if path is None else self._base / Path(path)

    def _location(self, reference: str | Path, name: str, scene: Scene, renderer: str) -> Location:
        from phongref.validate import references

        path = self._path(reference)
        if path.suffix.lower() == ".exr":
            references.check_reference_dir(path.parent, self.update)
            return references.Location(path, path)
        references.check_reference_dir(path, self.update)
        return references.locate(path, name, scene, renderer)

    def _images(self, kind: str, diff, threshold: float, attributes: dict, **frames: Frame) -> Path:
        """Write a failing comparison's images; returns the heat map's path."""
        from phongref.validate.references import write_comparison_images

        report = self._request.config.getoption(REPORT_OPTION)
        if report is not None:
            base = report / re.sub(r"[^A-Za-z0-9._-]+", "_", self._request.node.nodeid)
        else:
            base = self._request.getfixturevalue("tmp_path") / "phongref"
        return write_comparison_images(base / f"{self._count}-{kind}", diff, threshold=threshold,
                                       attributes=attributes, **frames)
