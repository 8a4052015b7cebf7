"""Depth ties between models: how far the reference's own rounding can move a depth.

Both renderers draw every model into one depth buffer, in the scene's order,
testing LESS, so at equal depth the earlier model keeps the pixel.  Two
models at *mathematically* equal depth (the same triangles placed by
numbers that are equal as real numbers, such as ``rotate = [0, 380, 0]``
and ``[0, 20, 0]``) reach the rasterizer with depths that differ in the last
bits of the reference's float64, and a plain ``<`` then lets the later model
win wherever its rounding happens to fall nearer: 266 of 1317 pixels on a
tilted quad at 64x64, where the GPU, whose float32 uniforms of the two
placements are the same numbers, keeps the earlier model on every pixel.

:func:`depth_error` bounds, per model, how far the reference's window depth
of a fragment can lie from the depth the scene's numbers give exactly (the
rounding of the model matrix's sines and cosines, the matrix products, the
divide, the viewport; the rasterizer adds each triangle's interpolation,
:func:`phongref.cpu_ref.raster.rasterize`).  Two fragments of different
models whose depths differ by less than the sum of their bounds cannot be
told apart by the reference: it cannot say that the later one is nearer,
and LESS at equal depth keeps the earlier one, so the earlier keeps the
pixel.  The band is the rounding it guards against and no wider: about
1e-15 of the depth range in float64, 2^29 times finer than anything a
float32 depth resolves.

Such a tie is the documented rule only where both models draw the same
triangle (the same corners on the sub-pixel grid): a GPU given the same
vertices and matrices computes the same depths (GL's invariance), so the
earlier model wins there on every GPU.  Where the tied triangles differ (the
same plane split along another diagonal, or a second model lying in the
first one's plane), which one shows is the rounding of the two triangles'
depth planes on every GPU, z-fighting, and no reference can predict it: the
reference refuses the scene (:func:`refusal`).
"""

from __future__ import annotations

import numpy as np

from ..runtime.errors import InputError

# The rounding of one rotation matrix entry, in units of the precision's
# unit roundoff u: each entry of Rz Ry Rx is a sum of products of up to three
# sines and cosines, each within an ULP of the sine of the rounded radians
# (whose own error is u |angle|, and moves a sine by as much), summed in
# float64: 16 u, plus 4 u per radian of the three angles.
ROTATION_ENTRY_ULPS = 16.0
ROTATION_ULPS_PER_RADIAN = 4.0
# Everything after the model matrix, in u of the largest term: the world
# position (3 products, 3 sums), the camera's basis (normalized, crossed),
# the projection's entries, the view-projection product and its application
# to the position (4 products, 4 sums each), the clipping's interpolation.
TRANSFORM_ULPS = 96.0


def depth_error(gl_position: np.ndarray, positions: np.ndarray, model: np.ndarray, view_projection: np.ndarray,
                rotate, depth_mode: str, dtype) -> float:
    """A bound on |window depth - exact window depth| at any corner of one model's clipped primitives.

    Parameters
    ----------
    gl_position : (C, 4)          the model's clip coordinates, after clipping
    positions : (N, 3)            its object-space vertices
    model : (4, 4)                its model matrix (camera-relative when the scene is)
    view_projection : (4, 4)
    rotate : (3,)                 the model's rotation, degrees (the sines and cosines rounded)
    depth_mode : "standard" | "reversed"
    dtype                         the precision the corners were computed in

    Returns
    -------
    float : in window depth units (depth range [0, 1]); 0 for a model with no corner left
    """
    if len(gl_position) == 0:
        return 0.0
    u = float(np.finfo(dtype).eps) / 2
    radians = float(np.sum(np.abs(np.radians(np.asarray(rotate, np.float64)))))
    r = u * (ROTATION_ENTRY_ULPS + ROTATION_ULPS_PER_RADIAN * radians + TRANSFORM_ULPS)
    # The largest term of a world coordinate, |M| |p| + |t| (and 1, the homogeneous w).
    world = np.abs(np.asarray(positions, np.float64)) @ np.abs(model[:3, :3]).T + np.abs(model[:3, 3])
    scale = max(float(world.max(initial=0.0)), 1.0)
    vp = np.abs(view_projection)
    error_z = r * scale * float(vp[2].sum())  # |z_clip - exact|
    error_w = r * scale * float(vp[3].sum())
    clip = np.asarray(gl_position, np.float64)
    w = np.abs(clip[:, 3])
    w = np.where(w > error_w, w - error_w, np.inf)  # a corner with w within its error: no bound (none after clipping)
    ndc = np.abs(clip[:, 2]) / np.abs(clip[:, 3])
    error_ndc = (error_z + ndc * error_w) / w + 2 * u * ndc
    bound = error_ndc if depth_mode == "reversed" else 0.5 * error_ndc
    return float(bound.max() + 2 * u)


def refusal(source, models: tuple[int, int]) -> InputError:
    """The one-line error for coplanar models whose overlap no renderer decides."""
    first, later = models
    return InputError(
        f"{source}: [models[{later}]] overlaps [models[{first}]] in the same plane at equal depth with other "
        f"triangles (a plane split along another diagonal, or a model lying in another's face): which one shows "
        f"is each GPU's rounding (z-fighting), so no reference can predict it; draw one of them, offset it, or "
        f"give both the same mesh and placement (then the earlier model keeps every pixel)")
