"""What continuous integration reads from ``phongref check``: JUnit XML and GitHub annotations.

JUnit XML (``--junit-xml FILE``)
--------------------------------
One ``<testsuite name="phongref check">`` with one ``<testcase>`` per case:
``classname="phongref.check"``, ``name="<scene> [<variant>]"`` (the variant is
``shading/interpolation/specular WxH`` and any user shader), ``time`` the sum
of the case's two warm frame times in seconds.  Each testcase carries its
metrics as ``<property>`` elements; a failing one has a ``<failure>`` whose
``message`` is its first line (the rules broken, the metrics and the worst
pixel's values) and whose text adds the stored reference's verdict.  A case
whose float32 bound is too wide to prove much (:attr:`~phongref.validate.results.Case.notes`: its unverifiable
pixels) has one ``<property name="note">`` per note and the notes in ``<system-out>``.
Every testcase has ``<property name="verdict">`` (PASS, FAIL or UNVERIFIED) and
``unverified`` (the count).  An UNVERIFIED case, one that fails no rule but has
unverifiable pixels, is a distinct state: ``<skipped type="phongref.unverified"
message="UNVERIFIED: ...">`` (counted in the suite's ``skipped``), neither a pass
nor a failure, since nothing wrong was seen but the check could not prove the
pixels; with ``--allow-unverified`` it is a passing testcase with the note.  The
file is written atomically, and its path is checked before anything is rendered
(:func:`check_junit_path`).

GitHub Actions annotations
--------------------------
When ``GITHUB_ACTIONS=true``, one ``::error`` per failing case, and a ``::warning``
per note of a case whose bound is too wide to prove much, beginning ``UNVERIFIED``
where the case is (not allowed)::

    ::error file=scenes/seed.toml,title=phongref check::phong/perspective/phong 256x256: ...
    ::warning file=scenes/sharp.toml,title=phongref check::phong/perspective/phong 256x256: UNVERIFIED 812 of ...

on stdout (on stderr with ``--json``, which keeps stdout one JSON document;
the runner reads workflow commands from both).  The file is the scene path,
relative to ``GITHUB_WORKSPACE`` when it lies inside it.  Values are escaped
as the Actions toolkit escapes them: ``%``, CR and LF as ``%25``, ``%0D``,
``%0A`` everywhere, and ``:`` and ``,`` as ``%3A`` and ``%2C`` in properties.
"""

from __future__ import annotations

import math
import os
import re
import socket
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

from phongref.runtime.errors import InputError
from phongref.cpu_ref.output import replaced_atomically

from .references import ReferenceResult, format_metrics
from .results import Outcome

SUITE = "phongref check"
CLASSNAME = "phongref.check"
METRICS = ("covered", "coverage_mismatch", "nonfinite", "max_abs", "mean_abs", "rms", "psnr", "nfail",
           "threshold", "relative_threshold", "scale_threshold", "min_coverage", "verdict", "unverified",
           "bound_median")


def case_name(result: Outcome) -> str:
    """``<scene> [<variant>]``: the testcase name in JUnit XML."""
    return f"{result.case.scene} [{result.case.variant}]"


def failure_lines(result: Outcome, reference: ReferenceResult | None) -> list[str]:
    """Why a case failed, one line per comparison that failed; empty when it passed."""
    lines = []
    c = result.case.comparison
    if c.fault is not None:  # not rendered: there are no metrics to give
        lines.append(c.fault)
    elif result.case.cpu_checked and c.failed:  # an UNVERIFIED case is not a failure: unverified_line
        worst = "" if result.case.worst is None else f"; {result.case.worst.describe(result.case.scene)}"
        lines.append(f"{'; '.join(c.reasons)}: {format_metrics(c)}{worst}")
    if reference is not None and not reference.passed:
        lines.append(reference.describe())
    return lines


def unverified_line(result: Outcome) -> str | None:
    """``UNVERIFIED <count> of ...`` for a case whose verdict is UNVERIFIED; None otherwise."""
    case = result.case
    if case.verdict != "UNVERIFIED":
        return None
    return f"UNVERIFIED {case.comparison.unverified_text}"


def check_junit_path(path: str | Path) -> Path:
    """Refuse a JUnit XML path that cannot be written, before anything is rendered.

    Raises
    ------
    InputError
        The path is a folder, its folder does not exist or is not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"--junit-xml {path}: is a folder; give a file name such as {path / 'phongref.xml'}")
    if not path.parent.is_dir():
        raise InputError(f"--junit-xml {path}: folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise InputError(f"--junit-xml {path}: folder {path.parent} is not writable")
    return path


def junit_xml(results: Sequence[Outcome], references: Sequence[ReferenceResult | None],
              elapsed_s: float) -> str:
    """The JUnit XML document of a run (see the module docstring)."""
    failures = sum(bool(failure_lines(r, ref)) for r, ref in zip(results, references))
    skipped = sum(unverified_line(r) is not None and not failure_lines(r, ref) for r, ref in zip(results, references))
    counts = {"tests": str(len(results)), "failures": str(failures), "errors": "0"}
    root = ET.Element("testsuites", {"name": SUITE, **counts, "time": f"{elapsed_s:.3f}"})
    suite = ET.SubElement(root, "testsuite", {
        "name": SUITE, **counts, "skipped": str(skipped), "time": f"{elapsed_s:.3f}",
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S"), "hostname": socket.gethostname()})
    for result, ref in zip(results, references):
        case = result.case
        testcase = ET.SubElement(suite, "testcase", {
            "classname": CLASSNAME, "name": _safe(case_name(result)),
            "time": f"{(case.gpu_ms + case.cpu_ms) / 1000:.6f}"})
        properties = ET.SubElement(testcase, "properties")
        values = {"scene": case.scene, "shading": case.shading, "interpolation": case.interpolation,
                  "specular": case.specular, "vert": case.vert or "", "frag": case.frag or "",
                  "renderer": case.renderer,
                  **{k: getattr(case.comparison, k) for k in METRICS},
                  "gpu_ms": case.gpu_ms, "cpu_ms": case.cpu_ms}
        if ref is not None:
            values.update({"reference": str(ref.path), "reference_status": ref.status})
        for name, value in [*values.items(), *(("note", note) for note in case.notes)]:
            ET.SubElement(properties, "property", {"name": name, "value": _safe(_text(value))})
        lines = failure_lines(result, ref)
        if lines:
            failure = ET.SubElement(testcase, "failure", {"message": _safe(lines[0]), "type": CLASSNAME})
            failure.text = _safe("\n".join([f"{case_name(result)}", *lines]))
        elif unverified_line(result) is not None:
            ET.SubElement(testcase, "skipped", {"message": _safe(unverified_line(result)),
                                                "type": f"{CLASSNAME}.unverified"})
        if case.notes:
            ET.SubElement(testcase, "system-out").text = _safe("\n".join(f"NOTE {note}" for note in case.notes))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit_xml(path: Path, results: Sequence[Outcome], references: Sequence[ReferenceResult | None],
                    elapsed_s: float) -> Path:
    """Write :func:`junit_xml` to ``path`` atomically."""
    text = junit_xml(results, references, elapsed_s)
    try:
        with replaced_atomically(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"--junit-xml {path}: cannot write: {exc.strerror or exc}") from None
    return path


def escape_data(text: str) -> str:
    """A workflow command's value: ``%``, CR, LF percent-encoded."""
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def escape_property(text: str) -> str:
    """A workflow command's property value: as data, and ``:`` and ``,`` too."""
    return escape_data(text).replace(":", "%3A").replace(",", "%2C")


def github_annotations(results: Sequence[Outcome], references: Sequence[ReferenceResult | None],
                       workspace: str | None = None) -> list[str]:
    """One ``::error file=...,title=phongref check::...`` line per failing case, then one
    ``::warning`` line per note (unverifiable pixels) of each case, ``UNVERIFIED`` first where
    that is the case's verdict."""
    lines = []
    for result, ref in zip(results, references):
        file = escape_property(_workspace_relative(result.case.scene, workspace))
        why = failure_lines(result, ref)
        if why:
            message = f"{result.case.variant}: " + "\n".join(why)
            lines.append(f"::error file={file},title={escape_property(SUITE)}::{escape_data(message)}")
        unverified = result.case.verdict == "UNVERIFIED"
        for note in result.case.notes:
            message = f"{result.case.variant}: {'UNVERIFIED ' if unverified else ''}{note}"
            lines.append(f"::warning file={file},title={escape_property(SUITE)}::{escape_data(message)}")
    return lines


def in_github_actions() -> bool:
    return os.environ.get("GITHUB_ACTIONS") == "true"


def _workspace_relative(scene: str, workspace: str | None) -> str:
    """The scene path relative to the workspace when it lies inside it, else as given."""
    if not workspace:
        return scene
    path = Path(scene)
    try:
        return path.resolve().relative_to(Path(workspace).resolve()).as_posix()
    except ValueError:
        return scene


def _text(value) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def _safe(text: str) -> str:
    """XML 1.0 has no control characters but TAB, LF and CR: those are replaced by '?'."""
    return _NOT_XML.sub("?", text)
