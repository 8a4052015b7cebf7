"""Error of a rendered frame against the exact image of the surface its mesh approximates.

Every number is over the pixels both images cover; the pixels only one of
them covers (the mesh's silhouette against the surface's) are counted apart,
since a silhouette error and a shading error are different failures and one
would hide the other in a mean.

- ``max``, ``rms``: |rendered - exact| over those pixels, every channel;
- ``flip``: the mean of NVIDIA's FLIP perceptual error map
  (``OpenImageIO.ImageBufAlgo.FLIP_diff``, LDR mode) over those pixels.  The
  images are what a PNG shows, values clamped to [0, 1] and taken as display
  values (phongref applies no gamma, as the seed); pixels not covered by both
  are set to 0 in both images, so they add no error of their own;
- ``highlight_max``, ``highlight_rms``: the same over the highlight, the pixels
  both cover where the exact specular term is above half its peak (where
  Gouraud, which lights only vertices, fails); None when the exact image has
  no specular term;
- ``silhouette``: pixels covered by one image and not the other; ``both`` and
  ``highlight``: the pixels both cover, and those of the highlight;
- on request (``over_image``), ``image_max``, ``image_rms``, ``image_flip``:
  the same over the image, the pixels either covers, a pixel only one covers
  compared with the other's background (0), so that the silhouette counts
  (what ``phongref plan`` bounds by default).

The numbers are deterministic: the same frames give the same errors, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.output import Frame

HIGHLIGHT_FRACTION = 0.5  # of the exact specular term's peak: the definition of the highlight


@dataclass(frozen=True)
class Reference:
    """The exact image and where its highlight is.

    rgb : (H, W, C) float64       the exact image (C = 1 for a grey scene)
    covered : (H, W) bool
    highlight : (H, W) bool       covered, and the specular term above half its peak
    """

    rgb: np.ndarray
    covered: np.ndarray
    highlight: np.ndarray

    @classmethod
    def from_frames(cls, exact: Frame, specular: Frame) -> "Reference":
        """From :func:`phongref.cpu_ref.analytic.render_exact` with terms "all" and "specular"."""
        covered = exact.alpha > 0.5
        term = specular.rgb.max(axis=-1)
        peak = term[covered].max(initial=0.0)
        highlight = covered & (term > HIGHLIGHT_FRACTION * peak) if peak > 0 else np.zeros_like(covered)
        return cls(np.asarray(exact.rgb, np.float64), covered, highlight)




IMAGE_METRICS = ("max", "rms", "flip")


def errors(rgb: np.ndarray, coverage: np.ndarray, ref: Reference,
           over_image: tuple[str, ...] = ()) -> dict[str, float | int | None]:
    """The error of a frame against the exact image.

    Parameters
    ----------
    rgb : (H, W, 3) float           the rendered frame
    coverage : (H, W) bool
    ref : Reference
    over_image : names from IMAGE_METRICS
        also these over the image (``image_<name>``): the pixels either covers

    Returns
    -------
    dict
        ``max``, ``rms``, ``flip`` (floats; 0.0 when no pixel is covered by both),
        ``highlight_max``, ``highlight_rms`` (None without a highlight),
        ``silhouette``, ``both`` and ``highlight`` (pixel counts), and
        ``image_<name>`` for each name of ``over_image``.
    """
    both = coverage & ref.covered
    diff = np.abs(np.asarray(rgb, np.float64) - ref.rgb)  # the exact grey channel broadcast over R, G, B
    shown = diff[both]
    result: dict[str, float | int | None] = {
        "max": float(shown.max(initial=0.0)),
        "rms": _rms(shown),
        "flip": flip_mean(rgb, ref.rgb, both),
        "highlight_max": None,
        "highlight_rms": None,
        "silhouette": int(np.count_nonzero(coverage != ref.covered)),
        "both": int(np.count_nonzero(both)),
    }
    highlight = both & ref.highlight
    result["highlight"] = int(np.count_nonzero(highlight))
    if ref.highlight.any():
        result["highlight_max"] = float(diff[highlight].max(initial=0.0))
        result["highlight_rms"] = _rms(diff[highlight])
    either = coverage | ref.covered
    # Off its coverage each image is its background, 0: a silhouette pixel's error is the value shown.
    rendered = np.where(coverage[..., None], np.asarray(rgb, np.float64), 0.0)
    exact = np.where(ref.covered[..., None], ref.rgb, 0.0)
    for name in over_image:
        if name == "flip":
            result["image_flip"] = flip_mean(rendered, exact, either)
            continue
        shown = np.abs(rendered - exact)[either]
        result[f"image_{name}"] = float(shown.max(initial=0.0)) if name == "max" else _rms(shown)
    return result


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else 0.0


def flip_mean(rgb: np.ndarray, exact: np.ndarray, mask: np.ndarray) -> float:
    """Mean LDR FLIP error of ``rgb`` against ``exact`` over ``mask`` (both (H, W, C), C = 1 or 3)."""
    import OpenImageIO as oiio

    if not mask.any():
        return 0.0
    shape = (*mask.shape, 3)
    shown = lambda image: np.where(mask[..., None], np.clip(np.broadcast_to(image, shape), 0.0, 1.0),  # noqa: E731
                                   0.0).astype(np.float32)
    error_map = oiio.ImageBufAlgo.FLIP_diff(oiio.ImageBuf(shown(exact)), oiio.ImageBuf(shown(rgb)), hdr=0)
    if error_map.has_error:
        raise RuntimeError(f"FLIP_diff: {error_map.geterror()}")
    values = error_map.get_pixels(oiio.FLOAT)[..., 0]
    return float(values[mask].astype(np.float64).mean())
