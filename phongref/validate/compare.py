"""Pixel-by-pixel comparison of a GPU frame against the CPU reference.

Every rule applies to all three channels, R, G and B: a pixel fails when any
channel differs by more than that channel's threshold (the floor and the
relative part are the same for the three; the float32 bound's scale part,
from the lights' intensities, is each channel's own).  Metrics come from
OpenImageIO's ``ImageBufAlgo.compare`` on the three channels of the pixels
both images cover (mean and RMS per channel and pixel, the maximum over
channels and pixels with the pixel and channel where it is, as ``idiff``
prints them); what it misses is added here:

- non-finite values (NaN, Inf) in any channel, A included, always fail:
  OpenImageIO does not count them.  ``max_abs`` is then inf, at the first
  such pixel (row by row from the top) and its first non-finite channel;
- coverage is alpha > 0.5, compared on its own;
- alpha is compared like a channel where both images cover the pixel: the
  built-in programs write 1 there, and a CPU twin, which has no alpha
  output, gives 1 for every fragment; a GPU alpha that differs from the
  CPU's by more than the threshold's floor (``--threshold``, 1e-3 by
  default) fails: the float32 bound of the lighting equation, which widens
  R, G and B's allowance, has no part in alpha, and neither does
  ``--relative``; the edge allowance does not excuse it either (which
  primitive owns an edge pixel does not change its alpha);
- a failing case whose failing pixels all fail on coverage or alpha names
  the first of them (row by row from the top), channel "A", as its worst
  pixel: the largest R, G, B difference would be a pixel that passes;
- pixels are classified in the spirit of the CTS rasterization verifier.  An
  *edge* pixel has its centre within :func:`edge_margin` pixels (4 steps of
  the driver's sub-pixel grid) of an edge of a drawn primitive: its
  coverage, and which primitive it belongs to, may depend on sub-pixel
  rounding (the GPU snaps its float32 window coordinates, the CPU reference
  its float64 ones, and a vertex within float32 rounding of a half-step
  snaps to different grid points).  Such a pixel passes when either

  * the GPU leaves it uncovered, or shows the value of one of the primitives
    that may own it: the CPU reference's own, or one of the reference's
    :class:`~phongref.cpu_ref.pipeline.EdgeFragments` there (the value a
    nearby primitive gives at that centre, its plane extrapolated), every
    channel within the threshold (the CTS verifier's check of partial
    pixels against the primitive's own interpolation); or
  * it matches (coverage, and all three channels within the threshold) one
    pixel in the other image's 3x3 neighbourhood, checked in both directions
    (an edge moved by a whole pixel, and the rule that serves where no edge
    fragments are known: stored references, plain arrays).

  Every other pixel must have the same coverage and every channel within
  the threshold;
- a frame whose CPU reference covers fewer than ``min_coverage`` pixels fails
  (an empty frame proves nothing); ``Comparison.reasons`` says which rules a
  failing case broke.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.output import Frame

# A pixel fails above this absolute difference in any channel: 1/4 of an 8-bit step
# (1/255), so outputs that pass are identical in 8 bits except on rounding
# boundaries, and 50x the 2e-5 a float64 reference and llvmpipe reach.
DEFAULT_THRESHOLD = 1e-3
# Sub-pixel margin around edges, in steps of the driver's sub-pixel grid.  The
# GPU's float32 window coordinates can snap a vertex one step away from the
# CPU reference's (when the exact position lies within their rounding error,
# ~1e-5 px, of a half-step), which moves an edge by at most one step; snapping
# itself moves it by half a step, which the reference predicts.
EDGE_MARGIN_STEPS = 4
# The margin on llvmpipe's 8-bit grid (1/64 px), the default.
EDGE_MARGIN = EDGE_MARGIN_STEPS / 256


def edge_margin(subpixel_bits: int) -> float:
    """The edge margin in pixels for a driver snapping to ``subpixel_bits`` fractional bits."""
    return EDGE_MARGIN_STEPS / 2.0 ** subpixel_bits
# A case whose CPU reference covers fewer pixels fails: an empty frame (the
# model off-screen or behind the eye) agrees with anything and proves nothing.
# 0 turns the rule off (``check --allow-empty``).
DEFAULT_MIN_COVERAGE = 1


CHANNELS = ("R", "G", "B")


@dataclass(frozen=True)
class Comparison:
    """The contract's per-case metrics, over R, G and B."""

    width: int
    height: int
    covered: int  # pixels the CPU reference covers
    coverage_mismatch: int  # pixels covered (alpha > 0.5) in one image only
    nonfinite: int  # NaN or Inf in either image, in R, G, B or A
    max_abs: float  # over pixels both cover and their three channels; inf when a pixel is not finite
    mean_abs: float  # per channel and covered pixel
    rms: float
    psnr: float
    nfail: int  # pixels that fail after the edge allowance
    threshold: float
    max_x: int | None = None  # the worst pixel, where max_abs is: column, row (0 at the top) and
    max_y: int | None = None  # channel ("R", "G" or "B"; "A" for a pixel that fails on coverage or
    max_channel: str | None = None  # alpha, or whose alpha is not finite); None when no pixel is covered by both
    min_coverage: int = DEFAULT_MIN_COVERAGE  # fewer covered pixels fail the case; 0: no such rule
    # The scale-aware parts (phongref.validate.bounds): a pixel and channel c fails above
    # threshold + scale_threshold_rgb[c] + relative_threshold * |CPU value|; 0s: absolute only.
    relative_threshold: float = 0.0
    scale_threshold_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fault: str | None = None  # why the case could not be rendered (its worker died, timed out); it fails
    alpha_mismatch: int = 0  # pixels both cover whose alpha differs by more than the threshold's floor

    @property
    def scale_threshold(self) -> float:
        """The largest of the three channels' scale parts (what one number can say of them)."""
        return max(self.scale_threshold_rgb)

    @property
    def rule(self) -> str:
        """The threshold in words, e.g. ``0.001 + 5.2e-06 + 0.00083 * |CPU|``, or ``0.001``; a scale
        part that differs between channels as ``(R 0.0052, G 5.2e-06, B 5.2e-06)``."""
        parts = [f"{self.threshold:g}"]
        if self.scale_threshold:
            shown = [f"{v:.2g}" for v in self.scale_threshold_rgb]
            parts.append(shown[0] if len(set(shown)) == 1 else
                         "(" + ", ".join(f"{name} {v}" for name, v in zip(CHANNELS, shown)) + ")")
        if self.relative_threshold:
            parts.append(f"{self.relative_threshold:.2g} * |CPU|")
        return " + ".join(parts)

    @property
    def reasons(self) -> list[str]:
        """Why the case fails, one phrase per rule broken; empty when it passes."""
        if self.fault is not None:
            return [self.fault]
        reasons = []
        if self.covered < self.min_coverage:
            reasons.append(f"the CPU reference covers {self.covered} pixels, fewer than the minimum "
                           f"{self.min_coverage}: an empty frame proves nothing")
        if self.nfail:
            reasons.append(f"{self.nfail} pixels fail (|difference| > {self.rule}, or coverage or alpha differs)")
        if self.alpha_mismatch:
            reasons.append(f"{self.alpha_mismatch} pixels: alpha differs from the CPU's by more than {self.threshold:g}")
        if self.nonfinite:
            reasons.append(f"{self.nonfinite} pixels are NaN or Inf")
        return reasons

    @property
    def passed(self) -> bool:
        return not self.reasons

    @property
    def max_at(self) -> dict | None:
        """``{"x", "y", "channel"}`` of the worst pixel (row 0 at the top), None when none is covered."""
        if self.max_x is None:
            return None
        return {"x": self.max_x, "y": self.max_y, "channel": self.max_channel}


def _oiio_compare(a: np.ndarray, b: np.ndarray, threshold: float):
    """ImageBufAlgo.compare of two (H, W, C) images; row 0 of the arrays is y = 0."""
    import OpenImageIO as oiio

    def buf(x):
        spec = oiio.ImageSpec(x.shape[1], x.shape[0], x.shape[2], oiio.FLOAT)
        image = oiio.ImageBuf(spec)
        image.set_pixels(oiio.ROI(), np.ascontiguousarray(x, dtype=np.float32))
        return image

    return oiio.ImageBufAlgo.compare(buf(a), buf(b), threshold, threshold)


def _neighbourhood_match(value: np.ndarray, covered: np.ndarray, other: np.ndarray, other_covered: np.ndarray,
                         threshold, ys: np.ndarray, xs: np.ndarray, relative: float = 0.0,
                         value_is_reference: bool = False) -> np.ndarray:
    """(N,) bool for the pixels (ys, xs): some pixel in the other image's 3x3
    neighbourhood has the same coverage and, where covered, every channel within
    the threshold.  Pixels outside the image never match.

    value, other : (H, W, 3) float; covered, other_covered : (H, W) bool; ys, xs : (N,) int
    threshold : absolute part, (3,) one per channel or one for the three; relative : times |reference value|, the reference
    being ``value`` when value_is_reference, else ``other``
    """
    H, W = covered.shape
    v, c = value[ys, xs], covered[ys, xs]
    match = np.zeros(len(ys), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ny, nx = ys + dy, xs + dx
            inside = (ny >= 0) & (ny < H) & (nx >= 0) & (nx < W)
            ny, nx = np.clip(ny, 0, H - 1), np.clip(nx, 0, W - 1)
            reference = v if value_is_reference else other[ny, nx]
            reference = np.where(np.isfinite(reference), reference, 0.0)  # an Inf never widens the threshold
            close = np.all(np.abs(other[ny, nx] - v) <= threshold + relative * np.abs(reference), axis=-1)
            match |= inside & (other_covered[ny, nx] == c) & (~c | close)
    return match


def _fragment_match(g: np.ndarray, gc: np.ndarray, c: np.ndarray, cc: np.ndarray, floor, relative: float,
                    ys: np.ndarray, xs: np.ndarray, fragments) -> np.ndarray:
    """(N,) bool for the edge pixels (ys, xs): the GPU leaves it uncovered, or every channel is
    within the threshold of the CPU's own value there or of one of the edge fragments there.

    g, c : (H, W, 3) float; gc, cc : (H, W) bool; floor : (3,) per channel, or one number;
    fragments : EdgeFragments (rows, cols, rgb)
    """
    def close(value, reference):
        reference = np.where(np.isfinite(reference), reference, 0.0)
        return np.all(np.abs(value - reference) <= floor + relative * np.abs(reference), axis=-1)

    match = ~gc[ys, xs] | (cc[ys, xs] & close(g[ys, xs], c[ys, xs]))
    slot = np.full(gc.shape, -1, np.int64)  # each edge pixel's position in (ys, xs)
    slot[ys, xs] = np.arange(len(ys))
    k = slot[fragments.rows, fragments.cols]
    hit = (k >= 0) & close(g[fragments.rows, fragments.cols], np.asarray(fragments.rgb, np.float64))
    match[k[hit]] = True
    return match


def compare(gpu: Frame, cpu: Frame, edge: np.ndarray, threshold: float = DEFAULT_THRESHOLD,
            min_coverage: int = DEFAULT_MIN_COVERAGE, relative: float = 0.0,
            scale: float | tuple[float, float, float] = 0.0, fragments=None) -> tuple[Comparison, np.ndarray]:
    """Compare two frames of the same size.

    Parameters
    ----------
    gpu, cpu : Frame     rgb (H, W, 3) and alpha (H, W) each
    edge : (H, W) bool   edge pixels (row 0 at the top), from WindowGeometry.edge_pixels
    threshold : float    absolute difference allowed in each channel
    min_coverage : int   the case fails when ``cpu`` covers fewer pixels (0: never)
    relative : float
    scale : float or (R, G, B)
        the scale-aware parts (:mod:`phongref.validate.bounds`): channel c fails
        above threshold + scale[c] + relative * |cpu value|; one number: the
        same for the three; 0, 0: absolute only
    fragments : EdgeFragments, optional
        the CPU reference's edge fragments (``render_with_geometry(...,
        edge_margin=...)`` with the margin ``edge`` was made with): an edge
        pixel the GPU shows with one of them, or leaves uncovered, passes

    Returns
    -------
    Comparison, and the (H, W) float32 absolute difference, the largest over
    R, G and B (0 where neither covers, inf where a channel is not finite).

    Notes
    -----
    A pixel that neither image covers, that is finite in both and not an
    edge pixel passes every rule and differs by 0, so the rules run on the
    smallest rectangle holding all other pixels, grown by one pixel on each
    side so that every 3x3 neighbourhood the edge rule reads is inside it
    (or at the image's border, as in the whole frame).
    """
    H, W = cpu.alpha.shape
    gc, cc = gpu.covered, cpu.covered
    scale = per_channel(scale)
    nonfinite = ~(_finite_pixels(gpu.rgb) & _finite_pixels(cpu.rgb) & np.isfinite(gpu.alpha) & np.isfinite(cpu.alpha))
    diff = np.zeros((H, W), np.float32)
    box = _box(gc | cc | nonfinite | edge)
    nfail, alpha_mismatch, metrics = 0, 0, (0.0, 0.0, 0.0, float("inf"), None, None, None)
    if box is not None:
        (y0, y1), (x0, x1) = box
        at = (slice(y0, y1), slice(x0, x1))
        rules = _rules(np.asarray(gpu.rgb[at], np.float64), np.asarray(gpu.alpha[at], np.float64), gc[at],
                       np.asarray(cpu.rgb[at], np.float64), np.asarray(cpu.alpha[at], np.float64), cc[at],
                       nonfinite[at], edge[at], threshold + np.asarray(scale), relative, _fragments_within(fragments, box),
                       alpha_floor=threshold)
        diff[at] = rules.diff
        nfail, alpha_mismatch = int(np.count_nonzero(rules.failed)), int(np.count_nonzero(rules.alpha_off))
        metrics = _metrics(gpu.rgb[at], cpu.rgb[at], gc[at] & cc[at] & ~nonfinite[at], threshold, H * W)
        if metrics[4] is not None:
            metrics = (*metrics[:4], metrics[4] + x0, metrics[5] + y0, metrics[6])
        worst = _worst_failing(gpu, cpu, nonfinite[at], rules, (y0, x0))
        if worst is not None:
            x, y, channel, not_finite = worst
            metrics = (float("inf") if not_finite else metrics[0], *metrics[1:4], x, y, channel)
    max_abs, mean_abs, rms, psnr, max_x, max_y, max_channel = metrics
    comparison = Comparison(
        width=W,
        height=H,
        covered=int(np.count_nonzero(cc)),
        coverage_mismatch=int(np.count_nonzero(gc != cc)),
        nonfinite=int(np.count_nonzero(nonfinite)),
        max_abs=float(max_abs),
        mean_abs=float(mean_abs),
        rms=float(rms),
        psnr=float(psnr),
        nfail=nfail,
        alpha_mismatch=alpha_mismatch,
        threshold=threshold,
        min_coverage=min_coverage,
        relative_threshold=float(relative),
        scale_threshold_rgb=scale,
        max_x=max_x,
        max_y=max_y,
        max_channel=max_channel,
    )
    return comparison, diff


def per_channel(scale: float | tuple[float, float, float]) -> tuple[float, float, float]:
    """The scale part as (R, G, B): one number is the same for the three channels."""
    values = np.broadcast_to(np.asarray(scale, np.float64), (3,))
    return tuple(float(v) for v in values)


# Per-pixel reductions over the channels, written out channel by channel: numpy's reductions
# over a last axis of length 3 take several times longer than the elementwise operations.


def _every_channel(x: np.ndarray) -> np.ndarray:
    """(h, w) bool: x[..., k] for every channel k of the (h, w, C) bool array."""
    out = x[..., 0].copy()
    for k in range(1, x.shape[-1]):
        out &= x[..., k]
    return out


def _largest_channel(x: np.ndarray) -> np.ndarray:
    """(h, w): the largest of the channels of the (h, w, C) array (NaN where one is NaN)."""
    out = x[..., 0].copy()
    for k in range(1, x.shape[-1]):
        np.maximum(out, x[..., k], out=out)
    return out


def _finite_pixels(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: every channel of the (H, W, C) array finite."""
    out = np.isfinite(rgb[..., 0])
    for k in range(1, rgb.shape[-1]):
        out &= np.isfinite(rgb[..., k])
    return out


def _box(mask: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """((y0, y1), (x0, x1)): the rows and columns holding every True pixel, grown by one on
    each side within the image; None when there is none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not rows.size:
        return None
    H, W = mask.shape
    return (max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, H)), (max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, W))


def _fragments_within(fragments, box):
    """The edge fragments inside the box, their rows and columns counted from its corner."""
    if fragments is None:
        return None
    from types import SimpleNamespace

    (y0, y1), (x0, x1) = box
    rows, cols = np.asarray(fragments.rows), np.asarray(fragments.cols)
    inside = (rows >= y0) & (rows < y1) & (cols >= x0) & (cols < x1)
    return SimpleNamespace(rows=rows[inside] - y0, cols=cols[inside] - x0, rgb=np.asarray(fragments.rgb)[inside])


@dataclass(frozen=True)
class _PixelRules:
    """What the per-pixel rules give, over the rectangle they ran on.

    diff : (h, w) float32   the largest |difference| over R, G and B (inf where not finite)
    failed : (h, w) bool    the pixels that fail after the edge allowance, alpha's rule included
    alpha_off : (h, w) bool the pixels both cover, finite, whose alpha is off by more than the threshold
    rgb_off : (h, w) bool   the failing pixels both cover, finite, with a channel of R, G, B off
    """

    diff: np.ndarray
    failed: np.ndarray
    alpha_off: np.ndarray
    rgb_off: np.ndarray


def _rules(g: np.ndarray, ga: np.ndarray, gc: np.ndarray, c: np.ndarray, ca: np.ndarray, cc: np.ndarray,
           nonfinite: np.ndarray, edge: np.ndarray, floor: np.ndarray, relative: float, fragments, *,
           alpha_floor: float) -> _PixelRules:
    """The per-pixel rules.

    g, c : (h, w, 3) float64; ga, ca : (h, w) float64 alpha; gc, cc, nonfinite, edge : (h, w) bool;
    floor : (3,) threshold + scale, for R, G, B, each channel its own; alpha_floor : the threshold
    alone, for A (the lighting's float32 bound has no part in a value the shader writes as a constant)
    """
    both = gc & cc
    # Where only one covers, the difference is that image's value against 0.
    channel_diff = np.abs(np.where(gc[..., None], g, 0.0) - np.where(cc[..., None], c, 0.0))
    diff = np.where(nonfinite, np.inf, np.where(gc | cc, _largest_channel(channel_diff), 0.0))
    with np.errstate(invalid="ignore", over="ignore"):
        allowed = floor + relative * np.abs(np.where(np.isfinite(c), c, 0.0)) if relative else floor
        rgb_ok = _every_channel(channel_diff <= allowed)
        strict_ok = (gc == cc) & (~both | rgb_ok) & ~nonfinite
        # A non-finite alpha counts as non-finite, not here.
        alpha_off = both & ~nonfinite & (np.abs(ga - ca) > alpha_floor)
    failed = ~strict_ok
    ys, xs = np.nonzero(edge)  # the neighbourhood rule, on the edge pixels only
    with np.errstate(invalid="ignore", over="ignore"):
        edge_ok = (_neighbourhood_match(g, gc, c, cc, floor, ys, xs, relative, value_is_reference=False)
                   & _neighbourhood_match(c, cc, g, gc, floor, ys, xs, relative, value_is_reference=True))
        if fragments is not None:
            edge_ok |= _fragment_match(g, gc, c, cc, floor, relative, ys, xs, fragments)
        edge_ok &= ~nonfinite[ys, xs]
    failed[ys, xs] &= ~edge_ok
    rgb_off = failed & both & ~rgb_ok & ~nonfinite
    failed |= alpha_off  # after the edge allowance, which does not excuse it
    return _PixelRules(diff.astype(np.float32), failed, alpha_off, rgb_off)


def _worst_failing(gpu: Frame, cpu: Frame, nonfinite: np.ndarray, rules: _PixelRules,
                   origin: tuple[int, int]) -> tuple[int, int, str, bool] | None:
    """(x, y, channel, non-finite) of the worst pixel where the largest R, G, B difference
    would name a pixel that passes or hide a non-finite one; None where it names the worst.

    A non-finite pixel is the worst (max_abs is then inf): the first one, row by row from the
    top, and its first non-finite channel, the GPU's before the CPU's.  A case whose failing
    pixels all fail on coverage or alpha names the first of them, channel "A".  ``nonfinite``
    and ``rules`` cover the rectangle whose top-left pixel is ``origin`` (row, column).
    """
    if nonfinite.any():
        y, x = (int(v) + o for v, o in zip(np.argwhere(nonfinite)[0], origin))
        values = [(name, v) for frame in (gpu, cpu)
                  for name, v in zip((*CHANNELS, "A"), (*frame.rgb[y, x], frame.alpha[y, x]))]
        return x, y, next(name for name, v in values if not np.isfinite(v)), True
    if rules.failed.any() and not rules.rgb_off.any():
        y, x = (int(v) + o for v, o in zip(np.argwhere(rules.failed)[0], origin))
        return x, y, "A", False
    return None


def _metrics(g: np.ndarray, c: np.ndarray, finite_both: np.ndarray, threshold: float, frame_pixels: int):
    """(max_abs, mean_abs, rms, psnr, max_x, max_y, max_channel) of OpenImageIO's comparison of the
    pixels both cover (the others zero), mean and RMS per channel of a covered pixel, PSNR over the
    whole frame of ``frame_pixels`` pixels; coordinates within the arrays given."""
    n = int(np.count_nonzero(finite_both))
    if not n:
        return 0.0, 0.0, 0.0, float("inf"), None, None, None
    zero = np.float32(0)  # OpenImageIO compares float32: cast before selecting, not after
    mask = finite_both[..., None]
    result = _oiio_compare(np.where(mask, np.asarray(g, np.float32), zero),
                           np.where(mask, np.asarray(c, np.float32), zero), threshold)
    # OpenImageIO averages over every pixel and channel given; report per channel of a covered pixel.
    per_covered = finite_both.size / n
    # OpenImageIO's PSNR is 20 log10(peak / RMS) with the RMS over the pixels given: over the whole
    # frame (the same peak, the other pixels zero) the RMS is sqrt(given / frame_pixels) times this one.
    psnr = result.PSNR - 10.0 * np.log10(finite_both.size / frame_pixels)
    max_x, max_y, max_channel = int(result.maxx), int(result.maxy), CHANNELS[result.maxc]
    if result.maxerror == 0:  # OpenImageIO then says (0, 0, R), covered or not: name a covered pixel
        max_y, max_x = (int(v) for v in np.argwhere(finite_both)[0])
    return (result.maxerror, result.meanerror * per_covered, result.rms_error * np.sqrt(per_covered), psnr,
            max_x, max_y, max_channel)


# The heat map's log scale: |diff| from 10^-7 (black) to 10^0 (white-hot).
HEAT_DECADES = (-7, 0)


def heat_level(diff) -> np.ndarray:
    """Where |diff| sits on the heat map's scale, 0 to 1 (non-finite values at 1)."""
    lo, hi = HEAT_DECADES
    diff = np.maximum(np.nan_to_num(np.asarray(diff, dtype=np.float64), nan=np.inf, posinf=1.0), 10.0**lo)
    return np.clip((np.log10(diff) - lo) / (hi - lo), 0.0, 1.0)


def heat_map(diff: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 magma heat map of |diff| on a log scale.

    1e-7 and below is black, 1 and above (and non-finite values) white-hot,
    the default threshold 1e-3 at 4/7 of the way.
    """
    import OpenImageIO as oiio

    level = heat_level(diff)
    spec = oiio.ImageSpec(diff.shape[1], diff.shape[0], 1, oiio.FLOAT)
    src = oiio.ImageBuf(spec)
    src.set_pixels(oiio.ROI(), level.astype(np.float32)[..., None])
    return np.asarray(oiio.ImageBufAlgo.color_map(src, 0, "magma").get_pixels(oiio.FLOAT), dtype=np.float32)


def heat_map_bytes(diff: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 of :func:`heat_map`, as the reports and the contact sheet write it."""
    return np.rint(heat_map(diff) * 255).astype(np.uint8)
