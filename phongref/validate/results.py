"""What a ``phongref check`` case gives: its metrics (:class:`Case`), with its images
(:class:`CaseResult`), or with its stored reference's verdict (:class:`Outcome`).

The summary, the JSON, JUnit XML (:mod:`phongref.validate.ci`) and the HTML
report (:mod:`phongref.validate.report`) read these types; they are made by
running cases (:mod:`phongref.validate.cases`) and by check's workers
(:mod:`phongref.validate.workers`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from phongref.cpu_ref.output import Frame

from . import compare
from .references import ReferenceResult


@dataclass(frozen=True)
class Case:
    """One scene's result, in the contract's JSON fields."""

    scene: str
    shading: str
    interpolation: str
    renderer: str
    comparison: compare.Comparison
    gpu_ms: float
    cpu_ms: float
    specular: str = "phong"
    vert: str | None = None  # user shader files as given; None: the built-in stage
    frag: str | None = None
    cpu_checked: bool = True  # False (--no-cpu): the comparison is shown, not applied
    cpu_peak: float = 0.0  # the CPU reference's largest R, G or B value where it covers (cpu_peak)

    @property
    def notes(self) -> list[str]:
        """The case's :func:`wide_bound_notes`; none when the CPU comparison is not applied."""
        return wide_bound_notes(self.comparison, self.cpu_peak) if self.cpu_checked else []

    @property
    def cpu_ok(self) -> bool:
        """Nothing against the case from the CPU side: it agreed, or was not checked."""
        return not self.cpu_checked or self.comparison.passed

    @property
    def variant(self) -> str:
        """The settings that tell cases of one scene apart, e.g. ``phong/perspective/phong 256x256``."""
        c = self.comparison
        shaders = "".join(f" {name}={path}" for name, path in (("vert", self.vert), ("frag", self.frag)) if path)
        return f"{self.shading}/{self.interpolation}/{self.specular} {c.width}x{c.height}{shaders}"

    def as_json(self) -> dict:
        c = asdict(self.comparison)
        doc = {"scene": self.scene, "shading": self.shading, "interpolation": self.interpolation,
               "specular": self.specular, "vert": self.vert, "frag": self.frag, "renderer": self.renderer}
        doc.update({k: c[k] for k in ("width", "height", "covered", "coverage_mismatch", "alpha_mismatch",
                                      "nonfinite")})
        doc.update({k: _finite_or_none(c[k]) for k in ("max_abs", "mean_abs", "rms", "psnr")})
        doc["max_at"] = self.comparison.max_at  # the worst pixel and channel, as idiff prints it
        doc.update({k: c[k] for k in ("nfail", "threshold", "relative_threshold")})
        # scale_threshold: the largest channel's, as one number; scale_threshold_rgb: each channel's own.
        doc.update({"scale_threshold": self.comparison.scale_threshold,
                    "scale_threshold_rgb": list(self.comparison.scale_threshold_rgb), "min_coverage": c["min_coverage"]})
        doc.update({"passed": self.comparison.passed, "reasons": self.comparison.reasons,
                    "gpu_ms": round(self.gpu_ms, 3), "cpu_ms": round(self.cpu_ms, 3),
                    "cpu_checked": self.cpu_checked, "notes": self.notes})
        return doc


# A relative part from this size up is noted: 1% is about 2.5 8-bit steps at full scale.
WIDE_RELATIVE = 0.01
# A scale (absolute) part from this fraction of the frame's full scale up is noted: one 8-bit
# step.  Full scale is 1, or the frame's brightest CPU value where that is brighter (an HDR
# frame exposed to its peak), so that a scene lit at Ip = 1000, whose values and bound are
# both about 1000 times the seed's, is judged as the seed is, and a dark or empty frame
# against an 8-bit step of the output.
WIDE_SCALE = 1.0 / 256


def cpu_peak(frame: Frame) -> float:
    """The largest finite R, G or B value of ``frame`` where it covers a pixel (0 when none)."""
    rgb = np.asarray(frame.rgb, np.float64)[np.asarray(frame.covered)]
    rgb = rgb[np.isfinite(rgb)]
    return float(rgb.max()) if rgb.size else 0.0


def wide_bound_notes(comparison: compare.Comparison, peak: float) -> list[str]:
    """Why a case's float32 bound is too wide for its check to prove much, one line per part; empty when not.

    The relative part (times |CPU|) is noted from :data:`WIDE_RELATIVE` up: the naive
    ``pow(R.V, n)`` at a large n.  The scale part (absolute) is noted from
    :data:`WIDE_SCALE` times the frame's full scale, max(1, ``peak``) with ``peak`` the
    frame's brightest CPU value (:func:`cpu_peak`), up: the stable form's sqrt(n) growth
    at a huge n, where a black frame passes.  The notes do not change whether the case
    passes.
    """
    notes = []
    relative = float(comparison.relative_threshold)
    scale = float(comparison.scale_threshold)  # the largest channel's: the widest part the check allows
    tail = f"(threshold {comparison.rule}): this check cannot tell errors below it"
    if relative >= WIDE_RELATIVE:
        notes.append(f"the float32 bound allows {relative:.2g} relative {tail}")
    if scale >= WIDE_SCALE * max(1.0, peak):
        against = ("an 8-bit step is 0.0039" if peak <= 1.0
                   else f"{scale / peak:.2g} times the frame's brightest CPU value {peak:.3g}")
        notes.append(f"the float32 bound allows {scale:.2g} absolute ({against}) {tail}")
    return notes


def _finite_or_none(x: float) -> float | None:
    """JSON has no Inf or NaN: a non-finite metric is written as null."""
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class CaseResult:
    """A case with its images, for reports and stored references.

    case : Case
    gpu, cpu : Frame        the two renders
    diff : (H, W) float32   |GPU - CPU| per pixel, the largest over R, G, B (inf where non-finite)
    edge : (H, W) bool      the pixels given the edge allowance
    gpu_attributes, cpu_attributes : dict
        the two frames' provenance (cpu_ref.provenance), written into their files
    """

    case: Case
    gpu: Frame
    cpu: Frame
    diff: np.ndarray
    edge: np.ndarray
    gpu_attributes: dict = field(default_factory=dict)
    cpu_attributes: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """A finished case without its images: all that the summary, the JSON, JUnit and the report's index read."""

    case: Case
    reference: ReferenceResult | None = None
