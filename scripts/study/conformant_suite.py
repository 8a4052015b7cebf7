"""The emulated conformant GPUs over the agreement suite and generated scenes: verdicts and tightness.

:func:`agreement_scenes` and :func:`generated_scenes` are the scenes (the
suite's every case, model and interpolation, the seed's demos A to H among
them; the seeded stream of :mod:`phongref.seed.generated`); :func:`measure`
renders one scene's reference once and each emulated GPU's frame, and
returns per arithmetic check's verdict and, on the pixels both cover off the
edges, each pixel's actual error over its allowance (the float32 part, the
per-pixel bound where the reference carries one; and over the whole
threshold, the floor included): :class:`Tally` collects them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from phongref.cpu_ref import pipeline
from phongref.cpu_ref.scene_file import load_scene, parse_scene
from phongref.seed.generated import generated_scene
from phongref.seed.suite import CASES, scene_doc, write_suite
from phongref.validate import compare

from study import conformant
from study.conformant_ops import ARITHMETICS


def agreement_scenes(folder: Path, size: int) -> list[tuple[str, object]]:
    """(name, Scene) of every agreement-suite case, model and interpolation, written into ``folder``."""
    return [(p.stem, load_scene(p)) for p in write_suite(folder, size)]


def generated_scenes(count: int, size: int, seed: int = 0) -> list[tuple[str, object]]:
    """(name, Scene) of the generated stream's first ``count`` scenes at size x size."""
    return [(f"generated_{i}", parse_scene(generated_scene(i, seed, size), f"generated {i}")) for i in range(count)]


# Issue 17, item 7: the seed's dodecahedron (its top at z = 0.934) d from the origin along
# DIRECTION (not camera-relative), the eye 1 in front of it and the light just above its
# top, at a height and a sideways offset: float32 rounds P at its magnitude d, which
# turns L = normalize(light - P) by ~d u / |light - P|.
FAR_DIRECTION = (1.0, 0.6180339887498949, -0.41421356237309503)
DODECAHEDRON_TOP = 0.9341723589627158


def far_scene(d: float, height: float, offset=(0.0, 0.0), model: str = "phong", size: int = 48):
    """The seed's scene moved ``d`` from the origin, its light ``height`` above the model's top."""
    o = d * np.asarray(FAR_DIRECTION)
    light = o + [offset[0], offset[1], DODECAHEDRON_TOP + height]
    doc = {"image": {"width": size, "height": size}, "camera": {"vrp": [float(v) for v in o + [0, 0, 1]]},
           "model": {"translate": [float(v) for v in o]}, "lights": {"points": [{"position": [float(v) for v in light]}]},
           "shading": {"model": model}}
    return parse_scene(doc, f"far {d:g}, light {height:g} above")


FAR_CASES = [(d, h, off) for d in (200.0, 300.0, 400.0) for h in (0.01, 0.05) for off in ((0.0, 0.0), (0.2, 0.1))]


def far_scenes(size: int = 48) -> list[tuple[str, object]]:
    """(name, Scene) of every FAR_CASES placement with each built-in model."""
    return [(f"far_{d:g}_h{h:g}_off{off[0]:g},{off[1]:g}.{model}", far_scene(d, h, off, model, size))
            for d, h, off in FAR_CASES for model in ("phong", "gouraud", "flat")]


@dataclass
class Outcome:
    """One emulated frame's verdict and its pixels' error over allowance."""

    verdict: str  # PASS, FAIL or (where check has it) UNVERIFIED
    reasons: list[str]
    max_abs: float
    max_at: dict | None
    ratio: np.ndarray  # per pixel off the edges, max over channels of |error| / float32 allowance
    ratio_total: np.ndarray  # the same over the whole threshold (floor + allowance)
    worst: tuple[int, int, str] | None  # (x, y, channel) of the largest ratio


def measure(scene, arithmetics=ARITHMETICS, seed: int = 0) -> dict[str, Outcome]:
    """{arithmetic label: Outcome} of one scene: its reference rendered once, each emulated GPU's frame.

    ``seed`` is added to each arithmetic's own, so that random modes draw a stream per scene."""
    prepared = pipeline.prepare(scene)
    cpu = conformant.reference(prepared)
    allow = conformant.allowance(scene, cpu)
    exact = np.asarray(cpu.frame.rgb, np.float64)
    out = {}
    for a in arithmetics:
        a = dataclasses.replace(a, seed=a.seed + seed)
        gpu = conformant.emulated_frame(prepared, a)
        c = conformant.verdict(scene, gpu, cpu)
        inside = gpu.covered & cpu.frame.covered & ~cpu.edge
        err = np.abs(np.asarray(gpu.rgb, np.float64) - exact)[inside]
        al = allow[inside]
        with np.errstate(divide="ignore", invalid="ignore"):
            per_channel = np.where(al > 0, err / al, np.where(err > 0, np.inf, 0.0))
        ratio = per_channel.max(axis=1, initial=0.0)
        ratio_total = (err / (compare.DEFAULT_THRESHOLD + al)).max(axis=1, initial=0.0)
        worst = None
        if ratio.size:
            k = int(np.argmax(ratio))
            ys, xs = np.nonzero(inside)
            worst = (int(xs[k]), int(ys[k]), compare.CHANNELS[int(np.argmax(per_channel[k]))])
        out[a.label] = Outcome(verdict_of(c), c.reasons, c.max_abs, c.max_at, ratio, ratio_total, worst)
    return out


@dataclass
class Tally:
    """Per arithmetic: the cases run, those that fail, those unverified, and every pixel's ratios."""

    cases: dict[str, int] = field(default_factory=dict)
    unverified: dict[str, int] = field(default_factory=dict)
    failures: dict[str, list[str]] = field(default_factory=dict)
    ratios: dict[str, list[np.ndarray]] = field(default_factory=dict)
    totals: dict[str, list[np.ndarray]] = field(default_factory=dict)
    worst: dict[str, tuple[float, str, tuple | None]] = field(default_factory=dict)

    def add(self, name: str, outcomes: dict[str, Outcome]) -> None:
        for label, o in outcomes.items():
            self.cases[label] = self.cases.get(label, 0) + 1
            if o.verdict == "UNVERIFIED":
                self.unverified[label] = self.unverified.get(label, 0) + 1
            if o.verdict == "FAIL":
                self.failures.setdefault(label, []).append(
                    f"{name}: {'; '.join(o.reasons)}; max |difference| {o.max_abs:.2g} at {o.max_at}")
            self.ratios.setdefault(label, []).append(o.ratio)
            self.totals.setdefault(label, []).append(o.ratio_total)
            top = float(o.ratio.max(initial=0.0))
            if top >= self.worst.get(label, (-1.0,))[0]:
                self.worst[label] = (top, name, o.worst)

    def summary(self) -> dict[str, dict]:
        """{label: {cases, false_failures, unverified, failing, pixels, error_over_allowance: {median,
        p99, max, where}, error_over_threshold, above_allowance}}."""
        out = {}
        for label, n in self.cases.items():
            r = np.concatenate(self.ratios[label])
            t = np.concatenate(self.totals[label])
            top, name, at = self.worst[label]
            out[label] = {
                "cases": n,
                "false_failures": len(self.failures.get(label, [])),
                "unverified": self.unverified.get(label, 0),
                "failing": self.failures.get(label, [])[:20],
                "pixels": int(r.size),
                "error_over_allowance": _quantiles(r) | {"where": {"case": name, "pixel": at}},
                "error_over_threshold": _quantiles(t),
                "above_allowance": int(np.count_nonzero(r > 1)),
            }
        return out


def _quantiles(r: np.ndarray) -> dict[str, float]:
    if not r.size:
        return {"median": 0.0, "p99": 0.0, "max": 0.0}
    return {"median": float(np.median(r)), "p99": float(np.quantile(r, 0.99)), "max": float(r.max())}


def suite_scene(case: str, model: str = "phong", interpolation: str = "perspective", size: int = 24,
                **sections: dict):
    """An agreement-suite case as a Scene, with the sections' keys replaced."""
    doc = scene_doc(CASES[case], model, interpolation, size)
    for name, values in sections.items():
        doc.setdefault(name, {}).update(values)
    return parse_scene(doc, case)


# The wrong shaders of issue 17 that a frame-level allowance passes or might: the seed's
# demo A (Ka 0.2, Kd 0.5, Ks 0.5, the light at (0, 0, 2)) with the sections replaced, and
# what the shader does to the right colour.  check must not pass any of them.
RED_LIGHT = {"points": [{"position": [0.0, 0.0, 2.0], "ip": [1000.0, 1.0, 1.0]}]}
WRONG_SHADERS = {
    "0.7% too bright, naive form, n = 1000": (
        {"material": {"n": 1000.0}, "shading": {"specular_eval": "naive"}}, lambda rgb: rgb * 1.007),
    "green +0.04 under Ip (1000, 1, 1), n = 1e4": (
        {"material": {"n": 1e4}, "lights": RED_LIGHT}, lambda rgb: rgb + [0.0, 0.04, 0.0]),
    "green +0.006 under Ip (1000, 1, 1), n = 100": (
        {"material": {"n": 100.0}, "lights": RED_LIGHT}, lambda rgb: rgb + [0.0, 0.006, 0.0]),
    "+0.006 with a light of Ip 1000 behind the model": (
        {"lights": {"points": [{"position": [0.0, 0.0, 2.0], "ip": 1.0},
                               {"position": [0.0, 0.0, -5.0], "ip": 1000.0}]}}, lambda rgb: rgb + 0.006),
    "black, naive form, n = 3e5": (
        {"material": {"n": 3e5}, "shading": {"specular_eval": "naive"}}, lambda rgb: 0.0 * rgb),
    "black, stable form, n = 1e20": ({"material": {"n": 1e20}}, lambda rgb: 0.0 * rgb),
}


def wrong_shader(name: str, size: int = 24):
    """(Scene, the alteration of a right frame's rgb) of one of :data:`WRONG_SHADERS`."""
    sections, alter = WRONG_SHADERS[name]
    return suite_scene("demo_A", size=size, **sections), alter


def altered(gpu, rgb):
    """The frame with its covered pixels' colour replaced by ``rgb`` (float32, 0 off the model)."""
    return dataclasses.replace(gpu, rgb=np.where(gpu.covered[..., None], rgb, 0.0).astype(np.float32))


def verdict_of(c: compare.Comparison) -> str:
    """PASS, FAIL or (where check has it) UNVERIFIED."""
    return getattr(c, "verdict", "PASS" if c.passed else "FAIL")
