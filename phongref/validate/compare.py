"""Pixel-by-pixel comparison of a GPU frame against the CPU reference.

Every rule applies to all three channels, R, G and B: a pixel fails when any
channel c differs by more than ``max(threshold, bound[y, x, c])``: the
float32 bound of that pixel and channel, or the floor (``--threshold``, 1e-3 by
default, the smallest allowance) where the bound is narrower.  The larger of
the two, not their sum: an error twice the pixel's bound and above the floor
fails.  The bound image is the CPU frame's own
(``Frame.bound``, from the terms that contribute there) when it carries one;
else it is made from the frame-level parts (:func:`allowance_image`: the
scale part per channel plus the relative part times ``|CPU value|``);
``--relative R`` replaces it by ``R * |CPU value|``.  See :func:`verdict_rules` for the
unverifiable pixels and the three verdicts.  Metrics come from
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
- depth is compared where both images cover the pixel (:func:`_depth_off`):
  |GPU z - CPU z| within :mod:`phongref.validate.depth`'s bound at that
  pixel (the depth buffer's resolution at that depth plus what float32's
  vertex transform, divide, viewport and plane can do there); an edge pixel
  also passes with the depth of a covered pixel of the CPU's 3x3
  neighbourhood or of an edge fragment there; a non-finite depth fails.
  ``Comparison.depth_mismatch`` counts the failing pixels (not in ``nfail``),
  and a case that fails on depth alone names its pixel of the largest
  failing depth difference, channel "Z", as its worst;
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
- coverage may differ only at a *silhouette* pixel (``silhouette``, from
  :meth:`~phongref.cpu_ref.pipeline.WindowGeometry.silhouette_pixels`: its
  centre within the edge margin of a drawn edge no other drawn triangle
  shares from its other side, or of a sliver rounding may draw on one
  renderer only; :mod:`phongref.cpu_ref.silhouette`).  On an edge shared by
  two drawn triangles one of them covers the pixel on any renderer, so an
  uncovered GPU pixel there fails, and so does a GPU pixel covered where the
  CPU covers nothing away from a silhouette, whatever the edge allowance
  above says (neither the fragments nor the 3x3 neighbourhood re-admit it;
  the value of a covered edge pixel may still be either triangle's).  With
  no ``silhouette`` (stored references, plain arrays: no geometry) every
  edge pixel counts as one;
- the GPU's covered count must lie within [CPU covered - silhouette pixels
  the CPU covers, CPU covered + silhouette pixels it does not]
  (``Comparison.gpu_covered``, ``covered_slack``);
- a frame whose CPU reference or GPU frame covers fewer than
  ``min_coverage`` pixels fails (an empty frame proves nothing), and so does
  a CPU reference that is 0 in every channel on every pixel it covers (no
  light and no ambient: an all-zero frame proves nothing either), unless
  ``min_coverage`` is 0; ``Comparison.reasons`` says which rules a failing
  case broke.
"""

from __future__ import annotations

import dataclasses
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

# A covered pixel is unverifiable where some channel's bound exceeds this fraction of
# max(1, |CPU value|) there: one 8-bit step of the output's range (1, or the value itself
# where it is brighter, an HDR value exposed to it).  A bound that wide lets through errors
# the output shows; the case is then UNVERIFIED, not PASS (``check --unverifiable-above F``).
UNVERIFIABLE = 1.0 / 256
VERDICTS = ("PASS", "FAIL", "UNVERIFIED")


@dataclass(frozen=True)
class PixelBound:
    """The bound at one pixel and channel: where (row 0 at the top), how wide, and the CPU value there."""

    x: int
    y: int
    channel: str
    bound: float
    cpu: float

    def as_json(self) -> dict:
        return {"x": self.x, "y": self.y, "channel": self.channel, "bound": self.bound, "cpu": self.cpu}

    def __str__(self) -> str:
        return f"({self.x}, {self.y}) {self.channel}"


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
    # The frame-level parts (phongref.validate.bounds) as given: where no bound image is (per_pixel_bound
    # False), a pixel and channel c fails above max(threshold, scale_threshold_rgb[c] + relative_threshold *
    # |CPU value|); 0s: absolute only.  Where a bound image is, they are what made it (or nothing).
    relative_threshold: float = 0.0
    scale_threshold_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fault: str | None = None  # why the case could not be rendered (its worker died, timed out); it fails
    alpha_mismatch: int = 0  # pixels both cover whose alpha differs by more than the threshold's floor
    # The bound image (max(threshold, bound[y, x, c]) is the allowance) over the pixels the CPU covers:
    bound_median: float = 0.0  # its median over those pixels and R, G, B
    bound_max: PixelBound | None = None  # its largest value, where; None when no pixel is covered
    per_pixel_bound: bool = False  # the CPU frame's own (or one given); False: made from the frame-level parts
    # Unverifiable pixels (see verdict_rules): covered, some channel's bound above
    # unverifiable_above * max(1, |CPU|); the worst of them (bound over that limit).
    unverified: int = 0
    unverifiable_above: float | None = UNVERIFIABLE  # None: no such rule
    unverified_allowed: bool = False  # check --allow-unverified: the pixels are counted, the case passes
    worst_unverified: PixelBound | None = None
    depth_mismatch: int = 0  # pixels both cover whose depth differs by more than its bound (_depth_off)
    # The coverage counts (see compare's docstring); None: not counted (a case that was not compared).
    gpu_covered: int | None = None  # pixels the GPU covers
    covered_slack: tuple[int, int] = (0, 0)  # silhouette pixels the CPU covers, and those it does not
    cpu_nonzero: int | None = None  # pixels the CPU covers with a channel of R, G, B not 0

    @property
    def scale_threshold(self) -> float:
        """The largest of the three channels' scale parts (what one number can say of them)."""
        return max(self.scale_threshold_rgb)

    @property
    def rule(self) -> str:
        """The threshold in words: the floor and a summary of the bound image, e.g.
        ``max(0.001, bound) (bound median 3.1e-06, max 0.00052 at (120, 88) R)``, or ``0.001`` where the
        bound is 0 everywhere."""
        if self.bound_max is None or not self.bound_max.bound > 0:
            return f"{self.threshold:g}"
        return (f"max({self.threshold:g}, bound) (bound median {self.bound_median:.2g}, max {self.bound_max.bound:.2g} "
                f"at {self.bound_max})")

    @property
    def verdict(self) -> str:
        """``"FAIL"`` when a rule fails (:attr:`reasons`), else ``"UNVERIFIED"`` when some covered
        pixel's bound is too wide to show an error (:attr:`unverified`) and that is not allowed,
        else ``"PASS"``."""
        if self.reasons:
            return "FAIL"
        if self.unverified and not self.unverified_allowed:
            return "UNVERIFIED"
        return "PASS"

    @property
    def failed(self) -> bool:
        """A rule fails (the verdict is FAIL)."""
        return bool(self.reasons)

    @property
    def unverified_text(self) -> str | None:
        """The unverifiable pixels in words, with the worst of them; None when there is none."""
        w = self.worst_unverified
        if not self.unverified or w is None:
            return None
        return (f"{self.unverified} of {self.covered} pixels unverifiable (float32 bound above "
                f"{self.unverifiable_above:.3g} x max(1, |CPU|)): worst at {w}, bound {w.bound:.2g} at CPU value "
                f"{w.cpu:.3g}; errors below the bound there cannot be told apart")

    @property
    def reasons(self) -> list[str]:
        """Why the case fails, one phrase per rule broken; empty when it passes."""
        if self.fault is not None:
            return [self.fault]
        reasons = []
        if self.covered < self.min_coverage:
            reasons.append(f"the CPU reference covers {self.covered} pixels, fewer than the minimum "
                           f"{self.min_coverage}: an empty frame proves nothing")
        reasons += self._coverage_reasons()
        if self.nfail:
            reasons.append(f"{self.nfail} pixels fail (|difference| > {self.rule}, or coverage or alpha differs)")
        if self.alpha_mismatch:
            reasons.append(f"{self.alpha_mismatch} pixels: alpha differs from the CPU's by more than {self.threshold:g}")
        if self.nonfinite:
            reasons.append(f"{self.nonfinite} pixels are NaN or Inf")
        if self.depth_mismatch:
            reasons.append(f"{self.depth_mismatch} pixels: depth (Z) differs from the CPU's by more than the depth "
                           "buffer's resolution and float32's error there")
        return reasons

    @property
    def gpu_covered_range(self) -> tuple[int, int]:
        """(fewest, most) pixels the GPU may cover: the CPU's count less the silhouette pixels it
        covers, and plus those it does not (only there may rounding move coverage)."""
        return self.covered - self.covered_slack[0], self.covered + self.covered_slack[1]

    def _coverage_reasons(self) -> list[str]:
        """The coverage-count rules broken: the GPU's count within :attr:`gpu_covered_range`, and
        (unless ``min_coverage`` is 0) the GPU's count and the CPU's non-zero pixels not short of it."""
        reasons = []
        enough = self.min_coverage and self.covered >= self.min_coverage
        if enough and self.gpu_covered is not None and self.gpu_covered < self.min_coverage:
            reasons.append(f"the GPU covers {self.gpu_covered} pixels, fewer than the minimum "
                           f"{self.min_coverage}: an empty frame proves nothing")
        if enough and self.cpu_nonzero == 0:
            reasons.append(f"the CPU reference is 0 in R, G and B on all its {self.covered} covered pixels "
                           "(no light and no ambient reaches them): an all-zero frame proves nothing")
        if self.gpu_covered is not None:
            lo, hi = self.gpu_covered_range
            if not lo <= self.gpu_covered <= hi:
                reasons.append(f"the GPU covers {self.gpu_covered} pixels, outside [{lo}, {hi}]: the CPU's "
                               f"{self.covered} less the {self.covered_slack[0]} silhouette pixels it covers, "
                               f"plus the {self.covered_slack[1]} it does not")
        return reasons

    @property
    def passed(self) -> bool:
        """The verdict is PASS: no rule fails and every covered pixel is verifiable (or that is allowed)."""
        return self.verdict == "PASS"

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
                    ys: np.ndarray, xs: np.ndarray, fragments, threshold: float = 0.0) -> np.ndarray:
    """(N,) bool for the edge pixels (ys, xs): the GPU leaves it uncovered, or every channel is
    within the threshold of the CPU's own value there or of one of the edge fragments there.

    g, c : (H, W, 3) float; gc, cc : (H, W) bool; floor : (N, 3) per edge pixel and channel,
    (3,) per channel, or one number; fragments : EdgeFragments (rows, cols, rgb, and
    optionally bound, (F, 3): a fragment's own bound, max(``threshold``, it) allowed when wider)
    """
    def close(value, reference, allowed):
        reference = np.where(np.isfinite(reference), reference, 0.0)
        return np.all(np.abs(value - reference) <= allowed + relative * np.abs(reference), axis=-1)

    match = ~gc[ys, xs] | (cc[ys, xs] & close(g[ys, xs], c[ys, xs], floor))
    slot = np.full(gc.shape, -1, np.int64)  # each edge pixel's position in (ys, xs)
    slot[ys, xs] = np.arange(len(ys))
    k = slot[fragments.rows, fragments.cols]
    if not len(ys):  # no edge pixel: no fragment is at one (and floor, (0, 3), has no row to give)
        return match
    allowed = np.asarray(floor)[np.maximum(k, 0)] if np.ndim(floor) == 2 else floor
    own = getattr(fragments, "bound", None)
    if own is not None:
        allowed = np.maximum(allowed, np.maximum(threshold, np.asarray(own, np.float64)))
    hit = (k >= 0) & close(g[fragments.rows, fragments.cols], np.asarray(fragments.rgb, np.float64), allowed)
    match[k[hit]] = True
    return match


def compare(gpu: Frame, cpu: Frame, edge: np.ndarray, threshold: float = DEFAULT_THRESHOLD,
            min_coverage: int = DEFAULT_MIN_COVERAGE, relative: float = 0.0,
            scale: float | tuple[float, float, float] = 0.0, fragments=None, bound: np.ndarray | None = None,
            unverifiable: float | None = UNVERIFIABLE, allow_unverified: bool = False,
            depth_bound: np.ndarray | None = None,
            silhouette: np.ndarray | None = None) -> tuple[Comparison, np.ndarray]:
    """Compare two frames of the same size.

    Parameters
    ----------
    gpu, cpu : Frame     rgb (H, W, 3) and alpha (H, W) each
    edge : (H, W) bool   edge pixels (row 0 at the top), from WindowGeometry.edge_pixels
    threshold : float    absolute difference allowed in each channel, the smallest allowance
    min_coverage : int   the case fails when ``cpu`` or ``gpu`` covers fewer pixels, or ``cpu`` is 0 on
                         every pixel it covers (0: never)
    relative : float
    scale : float or (R, G, B)
        the frame-level parts (:mod:`phongref.validate.bounds`), used where
        there is no bound image (``bound`` None and no ``cpu.bound``): channel c
        fails above max(threshold, scale[c] + relative * |cpu value|); one number:
        the same for the three; 0, 0: absolute only
    fragments : EdgeFragments, optional
        the CPU reference's edge fragments (``render_with_geometry(...,
        edge_margin=...)`` with the margin ``edge`` was made with): an edge
        pixel the GPU shows with one of them, or leaves uncovered, passes
    bound : (H, W, 3) float, optional
        the allowance on top of ``threshold`` per pixel and channel, >= 0 (NaN
        counts as unbounded); default ``cpu.bound`` when the CPU frame carries
        one, else :func:`allowance_image` of ``relative`` and ``scale``
    unverifiable : float or None
        a covered pixel whose bound in some channel exceeds this times max(1,
        |CPU value|) is unverifiable (:func:`verdict_rules`); None: no such rule
    allow_unverified : bool
        unverifiable pixels are counted but the verdict is PASS (``check
        --allow-unverified``)
    depth_bound : (H, W) float, optional
        the allowance on |GPU depth - CPU depth| per pixel
        (:func:`phongref.validate.depth.scene_depth_bound`); default the
        scene-free :func:`phongref.validate.depth.depth_bound` of the CPU's depth
    silhouette : (H, W) bool, optional
        the silhouette pixels (row 0 at the top), from
        WindowGeometry.silhouette_pixels with the margin ``edge`` was made
        with: only there may the GPU's coverage differ from the CPU's (None:
        at every edge pixel).  They get the edge allowance too.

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
    edge, silhouette = _silhouette(edge, silhouette)
    scale = per_channel(scale)
    if bound is None:
        bound = cpu.bound
    per_pixel = bound is not None  # the image replaces the frame-level parts (recorded as given)
    if per_pixel:
        bound = _checked_bound(bound, (H, W))
    nonfinite = ~(_finite_pixels(gpu.rgb) & _finite_pixels(cpu.rgb) & np.isfinite(gpu.alpha) & np.isfinite(cpu.alpha))
    diff = np.zeros((H, W), np.float32)
    box = _box(gc | cc | nonfinite | edge)
    nfail, alpha_mismatch, metrics = 0, 0, (0.0, 0.0, 0.0, float("inf"), None, None, None)
    summary, verdict = (0.0, None), (0, None)
    if box is not None:
        (y0, y1), (x0, x1) = box
        at = (slice(y0, y1), slice(x0, x1))
        c_rgb = np.asarray(cpu.rgb[at], np.float64)
        allowance = bound[at] if per_pixel else allowance_image(c_rgb, relative, scale)
        summary = _bound_summary(allowance, cc[at], c_rgb, (y0, x0))
        verdict = verdict_rules(allowance, cc[at], c_rgb, unverifiable, (y0, x0))
        rules = _rules(np.asarray(gpu.rgb[at], np.float64), np.asarray(gpu.alpha[at], np.float64), gc[at],
                       c_rgb, np.asarray(cpu.alpha[at], np.float64), cc[at],
                       nonfinite[at], edge[at], np.maximum(threshold, allowance), 0.0, _fragments_within(fragments, box),
                       alpha_floor=threshold)
        rules = _coverage_rule(rules, gc[at], cc[at], silhouette[at])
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
    depth_off = _depth_off(gpu, cpu, edge, depth_bound, fragments)
    depth_mismatch = int(np.count_nonzero(depth_off))
    if depth_mismatch and not nfail and not nonfinite.any():  # only depth fails: name its worst pixel
        max_x, max_y, max_channel = _worst_depth(gpu, cpu, depth_off)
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
        depth_mismatch=depth_mismatch,
        threshold=threshold,
        min_coverage=min_coverage,
        relative_threshold=float(relative),
        scale_threshold_rgb=scale,
        max_x=max_x,
        max_y=max_y,
        max_channel=max_channel,
        bound_median=summary[0],
        bound_max=summary[1],
        per_pixel_bound=per_pixel,
        unverified=verdict[0],
        unverifiable_above=unverifiable,
        unverified_allowed=bool(allow_unverified),
        worst_unverified=verdict[1],
        **_coverage_counts(gpu, cpu, silhouette),
    )
    return comparison, diff


def allowance_image(cpu_rgb: np.ndarray, relative: float, scale: float | tuple[float, float, float]) -> np.ndarray:
    """The frame-level parts as a bound image: ``scale[c] + relative * |CPU value|`` per pixel and
    channel (a non-finite CPU value counts as 0: it never widens the allowance).

    What the check allows where the CPU frame carries no bound of its own (stored references,
    plain arrays), and what ``--relative R`` gives (``scale`` 0).

    cpu_rgb : (h, w, 3) float; returns (h, w, 3) float64
    """
    rgb = np.asarray(cpu_rgb, np.float64)
    if relative:
        out = np.abs(rgb)
        out[~np.isfinite(out)] = 0.0
        out *= relative
    else:
        out = np.zeros(rgb.shape)
    for k, part in enumerate(per_channel(scale)):
        if part:
            out[..., k] += part
    return out


def unverifiable_pixels(cpu: Frame, unverifiable: float | None = UNVERIFIABLE, bound: np.ndarray | None = None,
                        relative: float = 0.0, scale: float | tuple[float, float, float] = 0.0) -> np.ndarray:
    """(H, W) bool: the pixels :func:`compare` counts as unverifiable with the same arguments
    (``bound`` None: ``cpu.bound``, else :func:`allowance_image`), for the report's mask."""
    H, W = cpu.alpha.shape
    if unverifiable is None:
        return np.zeros((H, W), bool)
    if bound is None:
        bound = cpu.bound
    rgb = np.asarray(cpu.rgb, np.float64)
    bound = allowance_image(rgb, relative, scale) if bound is None else _checked_bound(bound, (H, W))
    limit = _unverifiable_limit(rgb, unverifiable)
    return cpu.covered & ~_every_channel(bound <= limit)


def _checked_bound(bound, shape: tuple[int, int]) -> np.ndarray:
    """A bound image as (H, W, 3) float64, NaN as unbounded (inf); refuses a wrong shape or a negative value."""
    bound = np.asarray(bound, np.float64)
    if bound.shape != (*shape, 3):
        raise ValueError(f"compare: bound must be (H, W, 3) = {(*shape, 3)}, got {bound.shape}")
    if np.any(bound < 0):
        raise ValueError("compare: bound must be >= 0")
    return np.where(np.isnan(bound), np.inf, bound)


def _bound_summary(bound: np.ndarray, covered: np.ndarray, cpu_rgb: np.ndarray,
                   origin: tuple[int, int]) -> tuple[float, PixelBound | None]:
    """(median, largest with where) of the bound image over the covered pixels and R, G, B;
    (0, None) when none is covered.  ``origin`` (row, column) is the arrays' top-left pixel."""
    if not covered.any():
        return 0.0, None
    values = bound[covered].ravel()  # (n * 3,): pixel by pixel, R, G, B
    k = int(np.argmax(values))
    return float(np.median(values, overwrite_input=True)), _pixel_bound(bound, covered, cpu_rgb, k, origin)


def _pixel_bound(bound, covered, cpu_rgb, k: int, origin) -> PixelBound:
    """The PixelBound of the k-th value of ``bound[covered]`` (flattened over pixels and channels)."""
    y, x = np.argwhere(covered)[k // 3]
    channel = k % 3
    return PixelBound(int(x) + origin[1], int(y) + origin[0], CHANNELS[channel], float(bound[y, x, channel]),
                      float(cpu_rgb[y, x, channel]))


def verdict_rules(bound: np.ndarray, covered: np.ndarray, cpu_rgb: np.ndarray, unverifiable: float | None,
                  origin: tuple[int, int] = (0, 0)) -> tuple[int, PixelBound | None]:
    """(count, worst) of the unverifiable pixels.

    A pixel the CPU reference covers is unverifiable when, in some channel c, its bound
    exceeds ``unverifiable * max(1, |CPU value|)`` (a non-finite CPU value counts as 1):
    an error that wide shows in the output (1/256 by default: an 8-bit step of the value's
    range), and the check cannot tell it from float32 rounding.  The worst is the pixel and
    channel with the largest bound over that limit.  A case with unverifiable pixels and no
    failing rule is UNVERIFIED (:attr:`Comparison.verdict`), unless that is allowed.

    bound, cpu_rgb : (h, w, 3); covered : (h, w) bool; ``origin`` (row, column) of the
    arrays' top-left pixel; ``unverifiable`` None: no pixel is (0, None).
    """
    if unverifiable is None or not covered.any():
        return 0, None
    limit = _unverifiable_limit(cpu_rgb, unverifiable)
    over = np.zeros(covered.shape, bool)
    for k in range(bound.shape[-1]):  # channel by channel: see _every_channel
        over |= bound[..., k] > limit[..., k]
    over &= covered
    count = int(np.count_nonzero(over))
    if not count:
        return 0, None
    ratio = np.where(covered[..., None], bound / limit, -np.inf)[covered].ravel()
    return count, _pixel_bound(bound, covered, cpu_rgb, int(np.argmax(ratio)), origin)


def _unverifiable_limit(cpu_rgb: np.ndarray, unverifiable: float) -> np.ndarray:
    """(h, w, 3): ``unverifiable * max(1, |CPU value|)``, a NaN value counting as 1 (fmax skips it)."""
    limit = np.fmax(np.abs(np.asarray(cpu_rgb, np.float64)), 1.0)
    limit *= unverifiable
    return limit


def _edge_allowance(allowed, ys: np.ndarray, xs: np.ndarray):
    """The edge rules' allowance at the edge pixels (ys, xs): the largest of the 3x3
    neighbourhood's per channel, (N, 3), since an edge pixel may show a neighbour's value (a
    (3,) or scalar allowance is the same everywhere, given back as it is)."""
    allowed = np.asarray(allowed)
    if allowed.ndim < 3:
        return allowed
    H, W = allowed.shape[:2]
    out = allowed[ys, xs].copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ny, nx = np.clip(ys + dy, 0, H - 1), np.clip(xs + dx, 0, W - 1)
            np.maximum(out, allowed[ny, nx], out=out)
    return out


def _silhouette(edge: np.ndarray, silhouette: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(edge, silhouette): with no silhouette, every edge pixel may change coverage (the rule
    for plain arrays and stored references); a silhouette pixel is an edge pixel too."""
    if silhouette is None:
        return edge, edge
    silhouette = np.asarray(silhouette, bool)
    return edge | silhouette, silhouette


def _coverage_rule(rules: "_PixelRules", gc: np.ndarray, cc: np.ndarray, silhouette: np.ndarray) -> "_PixelRules":
    """The rules with every pixel whose coverage differs away from a silhouette failed, whatever
    the edge allowance said: on an edge two drawn triangles share, one of them covers the pixel
    on any renderer, and where the CPU covers nothing near no silhouette, neither may the GPU."""
    off = (gc != cc) & ~silhouette
    if not off.any():
        return rules
    return dataclasses.replace(rules, failed=rules.failed | off)


def _coverage_counts(gpu: Frame, cpu: Frame, silhouette: np.ndarray) -> dict:
    """Comparison's coverage counts: the GPU's covered pixels, the silhouette pixels the CPU covers
    and those it does not, the CPU's covered pixels with a channel not 0."""
    gc, cc = gpu.covered, cpu.covered
    rgb = cpu.rgb[cc]
    return {"gpu_covered": int(np.count_nonzero(gc)),
            "covered_slack": (int(np.count_nonzero(silhouette & cc)), int(np.count_nonzero(silhouette & ~cc))),
            "cpu_nonzero": int(np.count_nonzero(np.any(rgb != 0, axis=-1)))}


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
    own = getattr(fragments, "bound", None)
    return SimpleNamespace(rows=rows[inside] - y0, cols=cols[inside] - x0, rgb=np.asarray(fragments.rgb)[inside],
                           bound=None if own is None else np.asarray(own)[inside])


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
    floor : the allowance, max(threshold, bound), per pixel and channel; alpha_floor : the threshold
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
    near = _edge_allowance(floor, ys, xs)  # conservative: the largest allowance around each edge pixel
    with np.errstate(invalid="ignore", over="ignore"):
        edge_ok = (_neighbourhood_match(g, gc, c, cc, near, ys, xs, relative, value_is_reference=False)
                   & _neighbourhood_match(c, cc, g, gc, near, ys, xs, relative, value_is_reference=True))
        if fragments is not None:
            edge_ok |= _fragment_match(g, gc, c, cc, near, relative, ys, xs, fragments, threshold=alpha_floor)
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


def _depth_off(gpu: Frame, cpu: Frame, edge: np.ndarray, bound: np.ndarray | None, fragments) -> np.ndarray:
    """(H, W) bool: the pixels both frames cover whose depth is off by more than the bound there.

    An edge pixel passes when the GPU's depth is within the bound of a primitive that may own
    it: the CPU's own, one of the edge fragments' there (their depth plane at the centre), or a
    covered pixel of the CPU's 3x3 neighbourhood (the larger of the two pixels' bounds).  A
    non-finite depth fails.
    """
    from .depth import depth_bound

    # Only the pixels both cover, one value each: a frame-sized float64 temporary per step
    # would add tens of bytes per pixel to check's peak memory.
    H, W = cpu.alpha.shape
    ys, xs = np.nonzero(gpu.covered & cpu.covered)
    bound = depth_bound(cpu.depth) if bound is None else np.broadcast_to(np.asarray(bound), (H, W))
    gz = np.asarray(gpu.depth[ys, xs], np.float64)
    off = np.zeros((H, W), bool)
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(gz - cpu.depth[ys, xs]) <= bound[ys, xs])
        ys, xs, gz = ys[bad], xs[bad], gz[bad]
        off[ys, xs] = True
        at_edge = edge[ys, xs]
        ys, xs, gz = ys[at_edge], xs[at_edge], gz[at_edge]
        if not len(ys):
            return off
        ok = np.zeros(len(ys), bool)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ny, nx = np.clip(ys + dy, 0, H - 1), np.clip(xs + dx, 0, W - 1)
                allowed = np.maximum(bound[ys, xs], bound[ny, nx])
                ok |= cpu.covered[ny, nx] & (np.abs(gz - cpu.depth[ny, nx]) <= allowed)
        if fragments is not None and getattr(fragments, "depth", None) is not None:
            key = ys.astype(np.int64) * W + xs  # row-major: nonzero's order, sorted
            rows, cols = np.asarray(fragments.rows), np.asarray(fragments.cols)
            k = np.minimum(np.searchsorted(key, rows.astype(np.int64) * W + cols), len(key) - 1)
            hit = (key[k] == rows * W + cols) & (np.abs(gz[k] - np.asarray(fragments.depth, np.float64))
                                                  <= bound[rows, cols])
            ok[k[hit]] = True
    off[ys[ok], xs[ok]] = False
    return off


def _worst_depth(gpu: Frame, cpu: Frame, depth_off: np.ndarray) -> tuple[int, int, str]:
    """(x, y, "Z") of the failing depth pixel with the largest |GPU z - CPU z| (a non-finite one first)."""
    dz = np.abs(np.asarray(gpu.depth, np.float64) - np.asarray(cpu.depth, np.float64))
    dz = np.where(depth_off, np.nan_to_num(dz, nan=np.inf), -1.0)
    y, x = np.unravel_index(int(np.argmax(dz)), dz.shape)
    return int(x), int(y), "Z"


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


def heat_map_bytes(diff: np.ndarray, masked: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 of :func:`heat_map`, as the reports and the contact sheet write it;
    the ``masked`` pixels ((H, W) bool: unverifiable ones) in :data:`MASK_COLOUR`."""
    out = np.rint(heat_map(diff) * 255).astype(np.uint8)
    if masked is not None:
        out[np.asarray(masked, bool)] = MASK_COLOUR
    return out


# Unverifiable pixels on the report's heat map: cyan, a colour magma never takes.
MASK_COLOUR = (0, 255, 255)
