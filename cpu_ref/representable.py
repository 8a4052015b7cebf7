"""What a float32 renderer can represent: scenes refused before anything is drawn.

The GLSL programs and the CPU reference with ``precision = "float32"`` hold
positions and depth in float32.  Two kinds of scene are beyond that, and each
has a mode that removes the problem, so such a scene is refused with the reason
and the fix instead of being rendered wrong (the float64 CPU reference renders
both; the fov limit, which no mode removes, is checked when a scene is loaded,
see :func:`cpu_ref.scene_file.min_fov_degrees`):

- Absolute coordinates far from the scene's own scale.  With ``relative =
  false`` the programs see world coordinates of magnitude M (the largest
  component of a vertex or the eye), each carried to float32's rounding of
  2^-24 M.  What exceeds the eye-relative magnitudes E (the largest component
  of a vertex minus the eye: what relative mode leaves, and what the fov limit
  governs) moves a vertex by ``POSITION_ROUNDINGS * 2^-24 (M - E)``, against a
  pixel of ``2 tan(fov/2) D / height`` at the models' distance D (the eye to
  their bounding sphere's centre, or its radius if larger).  When that is
  more than ``PLACEMENT_LIMIT`` (half of llvmpipe's 1/256-pixel snapping step:
  rounding then moves edges further than snapping does, and coverage is no
  longer the reference's) the scene is refused, naming ``relative = true``.
  Measured on the seed's scene moved by d (1, 0.618, -0.414) at 128x128: GPU
  and CPU agree at d = 300 (0.0014 px of rounding by this count), a coverage
  mismatch appears at d = 1000 (0.0048 px) and 52 pixels fail at d = 1e4.
- Standard depth crowding the models onto the cleared value.  Standard window
  depth is ``1 - n (f - d) / ((f - n) d)`` at distance d, a few float32 steps
  (2^-24) below 1 when near/far is tiny.  When a model's bounding-sphere centre,
  between near and far, is within ``DEPTH_STEPS`` steps of 1 (the interpolated
  depth's rounding), whether its pixels pass LESS against the cleared 1 is
  decided by rounding (the report: near/far = 1e-7, 26 pixels of 604 dropped
  on the GPU, 2018 at near = 1e-6 on the seed's scene), so the scene is refused,
  naming ``depth = "reversed"`` and the smallest near that would do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..runtime.errors import InputError
from .float32 import U
from .scene import Scene
from .transforms import Transforms, camera_basis

# Roundings of magnitude M a position goes through before the eye-space value is
# formed: the model matrix's translation added, then the view's subtracted.
POSITION_ROUNDINGS = 2
# Pixels a vertex may move by float32 rounding of absolute coordinates: half of
# the 1/256-pixel sub-pixel step llvmpipe snaps to, i.e. no more than snapping.
PLACEMENT_LIMIT = 1.0 / 512.0
# Float32 steps below the cleared depth a model must keep: the rounding of a
# depth interpolated across a triangle (a few steps).
DEPTH_STEPS = 4


def require_float32(scene: Scene, transforms: Sequence[Transforms],
                    object_positions: Sequence[np.ndarray]) -> None:
    """Raise InputError when a float32 renderer cannot represent the prepared scene.

    Parameters
    ----------
    scene : Scene
    transforms : sequence of Transforms
        Each model's, in ``scene.models`` order (:func:`.transforms.model_transforms`).
    object_positions : sequence of (V, 3) float64
        Each model's mesh positions, in object space.
    """
    world = [_programs_positions(p, t) for p, t in zip(object_positions, transforms)]
    t = transforms[0]
    _require_coordinates(scene, world, t.eye)
    if t.depth == "standard":
        _require_depth(scene, world, t.eye, t.near, t.far)


def _programs_positions(positions: np.ndarray, t: Transforms) -> np.ndarray:
    """(V, 3) float64: a model's vertices in the coordinates the programs see."""
    m = t.model
    return positions @ m[:3, :3].T + m[:3, 3]


def _bounds(points: np.ndarray) -> tuple[np.ndarray, float]:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2.0
    return centre, float(np.linalg.norm(points - centre, axis=1).max())


def _require_coordinates(scene: Scene, world: list[np.ndarray], eye: np.ndarray) -> None:
    points = np.concatenate(world)
    magnitude = max(float(np.abs(points).max()), float(np.abs(eye).max()))
    excess = magnitude - float(np.abs(points - eye).max())  # 0 in relative mode (eye = 0)
    centre, radius = _bounds(points)
    distance = max(float(np.linalg.norm(centre - eye)), radius)
    if not excess > 0.0 or distance == 0.0:
        return
    pixel = 2.0 * math.tan(math.radians(scene.camera.fov) / 2.0) * distance / scene.image.height
    moved = POSITION_ROUNDINGS * U * excess / pixel
    if moved > PLACEMENT_LIMIT:
        raise InputError(
            f"{scene.source}: [camera] relative: absolute coordinates up to {magnitude:.3g} for models "
            f"{distance:.3g} from the eye round a vertex by {moved:.2g} px in float32, more than the "
            f"{PLACEMENT_LIMIT:.2g} px snapping moves it; set relative = true (camera-relative)")


def _require_depth(scene: Scene, world: list[np.ndarray], eye: np.ndarray, near: float, far: float) -> None:
    f = camera_basis(scene.camera).f
    least = DEPTH_STEPS * U
    for k, points in enumerate(world):
        centre, _ = _bounds(points)
        d = float(np.dot(centre - eye, f))
        if not near < d < far:
            continue
        gap = near * (far - d) / ((far - near) * d)  # 1 - standard window depth at d
        if gap < least:
            smallest = least * d * far / (far - d + least * d)
            where = "[model]" if len(world) == 1 else f"[models[{k}]]"
            raise InputError(
                f"{scene.source}: [camera] near: {where} lies {d:.3g} from the eye, at standard window "
                f"depth 1 - {gap:.2g}, within {DEPTH_STEPS} float32 steps ({least:.2g}) of the cleared "
                f"far value (near/far = {near / far:.2g}); set depth = \"reversed\", or near >= {smallest:.3g}")

