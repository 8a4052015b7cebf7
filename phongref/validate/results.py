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
from .suspect import Worst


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
    worst: Worst | None = None  # a failing case's worst pixel: both sides' values and the exact one (suspect)

    @property
    def notes(self) -> list[str]:
        """The case's :func:`wide_bound_notes`; none when the CPU comparison is not applied."""
        return wide_bound_notes(self.comparison, self.cpu_peak) if self.cpu_checked else []

    @property
    def cpu_ok(self) -> bool:
        """Nothing against the case from the CPU side: it agreed and every covered pixel was
        verifiable (or that was allowed), or it was not checked."""
        return not self.cpu_checked or self.comparison.passed

    @property
    def verdict(self) -> str:
        """The comparison's verdict (``"PASS"``, ``"FAIL"``, ``"UNVERIFIED"``); ``"PASS"`` when the
        CPU comparison is not applied (``--no-cpu``)."""
        return self.comparison.verdict if self.cpu_checked else "PASS"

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
        doc.update({k: c[k] for k in ("width", "height", "covered", "gpu_covered", "coverage_mismatch",
                                      "alpha_mismatch", "depth_mismatch", "nonfinite")})
        doc.update({k: _finite_or_none(c[k]) for k in ("max_abs", "mean_abs", "rms", "psnr")})
        doc["max_at"] = self.comparison.max_at  # the worst pixel and channel, as idiff prints it
        doc["worst"] = None if self.worst is None else self.worst.as_json()  # and its values, when the case fails
        doc.update({k: c[k] for k in ("nfail", "threshold", "relative_threshold")})
        # scale_threshold: the largest channel's, as one number; scale_threshold_rgb: each channel's own.
        doc.update({"scale_threshold": self.comparison.scale_threshold,
                    "scale_threshold_rgb": list(self.comparison.scale_threshold_rgb), "min_coverage": c["min_coverage"]})
        doc.update({"passed": self.comparison.passed, "reasons": self.comparison.reasons,
                    "gpu_ms": round(self.gpu_ms, 3), "cpu_ms": round(self.cpu_ms, 3),
                    "cpu_checked": self.cpu_checked, "notes": self.notes})
        doc.update(verdict_json(self.comparison))
        doc["verdict"] = self.verdict
        return doc


def verdict_json(c: compare.Comparison) -> dict:
    """The comparison's verdict fields: ``verdict``, ``unverified`` (the count), ``unverifiable_above``,
    ``unverified_allowed``, ``worst_unverified`` (``{"x", "y", "channel", "bound", "cpu"}`` or null)
    and ``bound``, the bound image's summary over the covered pixels: ``{"median", "max", "max_at":
    {"x", "y", "channel"}, "per_pixel"}`` (``max_at`` null when no pixel is covered; ``per_pixel``
    false where it was made from the frame-level parts)."""
    top = c.bound_max
    bound = {"median": _finite_or_none(c.bound_median), "max": _finite_or_none(top.bound) if top else 0.0,
             "max_at": None if top is None else {"x": top.x, "y": top.y, "channel": top.channel},
             "per_pixel": c.per_pixel_bound}
    worst = c.worst_unverified
    return {"verdict": c.verdict, "unverified": c.unverified, "unverifiable_above": c.unverifiable_above,
            "unverified_allowed": c.unverified_allowed, "bound": bound,
            "worst_unverified": None if worst is None else
            {**worst.as_json(), "bound": _finite_or_none(worst.bound), "cpu": _finite_or_none(worst.cpu)}}


def cpu_peak(frame: Frame) -> float:
    """The largest finite R, G or B value of ``frame`` where it covers a pixel (0 when none)."""
    rgb = np.asarray(frame.rgb, np.float64)[np.asarray(frame.covered)]
    rgb = rgb[np.isfinite(rgb)]
    return float(rgb.max()) if rgb.size else 0.0


def wide_bound_notes(comparison: compare.Comparison, peak: float = 0.0) -> list[str]:
    """Where the case's float32 bound is too wide for its check to prove much, in one line; empty when not.

    Per pixel and channel: the covered pixels whose bound exceeds ``unverifiable_above`` times
    max(1, |CPU value|) there (:func:`phongref.validate.compare.verdict_rules`), their count
    and the worst of them.  They make the verdict UNVERIFIED (or, allowed, leave it PASS with
    this note); a failing case is noted too, since its errors below the bound could not be
    told apart there.  ``peak`` (the frame's brightest CPU value, :func:`cpu_peak`) is the
    scale a line names when the frame is brighter than 1.
    """
    text = comparison.unverified_text
    if text is None:
        return []
    if comparison.unverified_allowed:
        text += " (allowed: --allow-unverified)"
    if peak > 1.0:
        text += f"; the frame's brightest CPU value is {peak:.3g}"
    return [text]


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
    unverified : (H, W) bool or None
        the unverifiable pixels (compare.unverifiable_pixels), masked in the report; None: none
    """

    case: Case
    gpu: Frame
    cpu: Frame
    diff: np.ndarray
    edge: np.ndarray
    gpu_attributes: dict = field(default_factory=dict)
    cpu_attributes: dict = field(default_factory=dict)
    unverified: np.ndarray | None = None


@dataclass(frozen=True)
class Outcome:
    """A finished case without its images: all that the summary, the JSON, JUnit and the report's index read."""

    case: Case
    reference: ReferenceResult | None = None
