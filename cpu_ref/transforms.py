"""Model, view and projection matrices: the one set both renderers use.

All matrices are float64 (4, 4) and act on column vectors, p' = M @ p, as in
GLSL.  The GPU path uploads exactly these numbers, so the two renderers start
from the same transform.

Two camera options change the numbers, not the image:

- ``depth = "reversed"``: the projection maps near to depth 1 and far to 0 with
  clip depth in [0, w] (GL's glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)), so
  the float depth buffer's exponent range serves the far distances that a
  standard [-1, 1] mapping crowds near 1.  Window depth is then
  ``n (f - d) / ((f - n) d)`` at distance d, exactly 1 minus the standard
  ``f (d - n) / ((f - n) d)``; frames report the standard value.
- ``relative = true``: the eye is the origin of the coordinates the programs
  see.  The model matrices are composed with a translation by -eye in float64
  (``T(-eye) @ M``: only the translation column changes), the view matrix has no
  translation, and the lights and eye uniforms are shifted by the same -eye, so
  that float32 never holds the large world coordinates.  Every lighting vector
  (L = light - P, V = eye - P) is a difference of two points and is the same in
  either frame.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass

from ..runtime.jit_cache import numba  # numba, once its first kernel runs
import numpy as np

from .scene import Camera, Model, Scene
from .scene_file import Where, require_resolvable_pixels

# Fitted near/far planes keep this fraction of the bounding sphere's radius as
# slack, so that geometry on the bounds is never clipped by rounding.
FIT_SLACK = 0.01
# When the eye is inside the bounding sphere the near plane cannot enclose the
# scene; it is then put at this fraction of the far distance (the usual
# depth-precision compromise), and nearer geometry is clipped as GL would.
NEAR_FRACTION_OF_FAR = 1e-3


@dataclass(frozen=True)
class CameraBasis:
    """The camera's frame in world coordinates.

    eye : (3,) float64      centre of projection, vrp - cop * f
    f, r, u : (3,) float64  forward (= normalize(vpn)), right, up; r = f x vup, u = r x f
    """

    eye: np.ndarray
    f: np.ndarray
    r: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class Transforms:
    """Everything needed to take object-space vertices to the window.

    model : (4, 4)       object -> world, T @ Rz @ Ry @ Rx
    normal : (3, 3)      object normals -> world normals, inverse transpose of model[:3, :3]
    view : (4, 4)        world -> eye (camera looks down -z, OpenGL convention)
    projection : (4, 4)  eye -> clip, symmetric perspective frustum
    eye : (3,)           eye position in the programs' coordinates, for V in the lighting
                         equation: world space, or 0 in camera-relative mode
    near, far : float    the planes actually used (given or fitted)
    width, height : int  viewport in pixels
    depth : str          "standard" | "reversed" (see the module's docstring)
    origin : (3,)        the world point the programs' coordinates are relative to:
                         0, or the eye in camera-relative mode
    """

    model: np.ndarray
    normal: np.ndarray
    view: np.ndarray
    projection: np.ndarray
    eye: np.ndarray
    near: float
    far: float
    width: int
    height: int
    depth: str = "standard"
    origin: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    @property
    def view_projection(self) -> np.ndarray:
        return self.projection @ self.view


def _normalize(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def camera_basis(camera: Camera) -> CameraBasis:
    """The contract's basis: f = normalize(vpn), r = normalize(f x vup), u = r x f."""
    f = _normalize(camera.vpn)
    r = _normalize(np.cross(f, np.asarray(camera.vup, dtype=np.float64)))
    u = np.cross(r, f)
    eye = np.asarray(camera.vrp, dtype=np.float64) - camera.cop * f
    return CameraBasis(eye=eye, f=f, r=r, u=u)


def rotation(axis: int, degrees: float) -> np.ndarray:
    """(3, 3) right-handed rotation about axis 0, 1 or 2 (counter-clockwise seen from +axis)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def model_matrix(model: Model) -> np.ndarray:
    """p' = T Rz Ry Rx p: rotate about X, then Y, then Z, then translate."""
    rx, ry, rz = model.rotate
    m = np.eye(4)
    m[:3, :3] = rotation(2, rz) @ rotation(1, ry) @ rotation(0, rx)
    m[:3, 3] = model.translate
    return m


def view_matrix(basis: CameraBasis) -> np.ndarray:
    """World -> eye space: rows r, u, -f, the eye at the origin."""
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = basis.r, basis.u, -basis.f
    m[:3, 3] = -m[:3, :3] @ basis.eye
    return m


def perspective(fov_degrees: float, aspect: float, near: float, far: float, depth: str = "standard") -> np.ndarray:
    """The gluPerspective matrix: vertical field of view, depth mapped to NDC [-1, 1].

    ``depth = "reversed"``: clip z = n (f + z_eye) / (f - n), so z/w is 1 at the near
    plane and 0 at the far one, for a [0, 1] clip volume (GL_ZERO_TO_ONE).
    """
    t = 1.0 / np.tan(np.radians(fov_degrees) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = t / aspect
    m[1, 1] = t
    if depth == "reversed":
        m[2, 2] = near / (far - near)
        m[2, 3] = far * near / (far - near)
    else:
        m[2, 2] = (far + near) / (near - far)
        m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def fit_depth_range(world_positions: np.ndarray, basis: CameraBasis) -> tuple[float, float]:
    """Near and far planes that enclose the bounding sphere of the given points.

    world_positions : (V, 3) float64
    """
    lo, hi = world_positions.min(axis=0), world_positions.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(world_positions - centre, axis=1).max()), 1e-6)
    distance = float(np.dot(centre - basis.eye, basis.f))
    far = distance + radius * (1.0 + FIT_SLACK)
    if far <= 0.0:  # everything behind the eye: any valid range renders nothing
        return 0.1, 1.0
    near = max(distance - radius * (1.0 + FIT_SLACK), far * NEAR_FRACTION_OF_FAR)
    return near, far


def scene_transforms(scene: Scene, object_positions: np.ndarray) -> Transforms:
    """All matrices for a one-model scene whose mesh has the given object-space vertices.

    object_positions : (V, 3) float64, used only to fit near/far when not given
    """
    return model_transforms(scene, [object_positions])[0]


def model_transforms(scene: Scene, object_positions: Sequence[np.ndarray]) -> tuple[Transforms, ...]:
    """All matrices for every model of a scene: its own model and normal
    matrices, and the one camera (view, projection, near/far) they share.

    object_positions : one (V_k, 3) float64 per model in ``scene.models``, used
        only to fit near/far, when not given, to the bounds of all of them
    """
    basis = camera_basis(scene.camera)
    models = [model_matrix(m) for m in scene.models]
    cam = scene.camera
    near, far = cam.near, cam.far
    if near is None or far is None:
        world = np.concatenate([p @ m[:3, :3].T + m[:3, 3] for p, m in zip(object_positions, models)])
        fit_near, fit_far = fit_depth_range(world, basis)
        # A given plane wins; the fitted other one is moved if it would cross it.
        if near is None:
            near = fit_near if far is None or fit_near < far else far * NEAR_FRACTION_OF_FAR
        if far is None:
            far = fit_far if fit_far > near else near * 2.0
    width, height = scene.image.width, scene.image.height
    # A size given after loading (render(size=...)) is held to the loader's rule.
    require_resolvable_pixels(cam.fov, height, Where(scene.source, "camera"))
    # Camera-relative: the programs' origin is the eye, subtracted here in float64.
    origin = basis.eye.copy() if cam.relative else np.zeros(3)
    local = dataclasses.replace(basis, eye=basis.eye - origin)
    view = view_matrix(local)
    projection = perspective(cam.fov, width / height, near, far, cam.depth)
    return tuple(
        Transforms(
            model=relative_to(model, origin),
            normal=np.linalg.inv(model[:3, :3]).T,
            view=view,
            projection=projection,
            eye=local.eye,
            near=float(near),
            far=float(far),
            width=width,
            height=height,
            depth=cam.depth,
            origin=origin,
        )
        for model in models
    )


def relative_to(model: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """T(-origin) @ model, in float64: the same rotation, the translation less origin."""
    m = model.copy()
    m[:3, 3] = model[:3, 3] - origin
    return m


def viewport(ndc: np.ndarray, width: int, height: int, depth: str = "standard") -> np.ndarray:
    """NDC -> window coordinates (GL conventions: y up, depth range [0, 1]).

    ndc : (..., 3) float, returns (..., 3) of the same dtype.  With ``depth =
    "reversed"`` NDC z is in [0, 1] already (GL_ZERO_TO_ONE) and is kept as it is.
    """
    scale = np.array([width / 2.0, height / 2.0, 0.5], dtype=ndc.dtype)
    win = (ndc + 1) * scale
    if depth == "reversed":
        win[..., 2] = ndc[..., 2]
    return win


def window_coordinates(gl_Position: np.ndarray, width: int, height: int, depth: str = "standard") -> np.ndarray:
    """The perspective divide and :func:`viewport` in one pass: (C, 4) clip -> (C, 4) window x, y, z, 1/w.

    The same operations as ``viewport(gl_Position[:, :3] * (1 / w), ...)`` and
    the same values (1/w once, then x * (1/w), + 1, * scale, in gl_Position's
    dtype), in parallel over corners without the temporaries.
    """
    position = np.ascontiguousarray(gl_Position)
    ft = position.dtype.type
    win = np.empty((len(position), 4), position.dtype)
    _window(position, ft(width / 2.0), ft(height / 2.0), depth == "reversed", ft, win)
    return win


@numba.njit(cache=True, parallel=True)
def _window(position, sx, sy, reversed_depth, ft, win):
    for c in numba.prange(position.shape[0]):
        inv_w = ft(1) / position[c, 3]
        win[c, 0] = (position[c, 0] * inv_w + ft(1)) * sx
        win[c, 1] = (position[c, 1] * inv_w + ft(1)) * sy
        z = position[c, 2] * inv_w
        win[c, 2] = z if reversed_depth else (z + ft(1)) * ft(0.5)
        win[c, 3] = inv_w


def standard_depth(window_depth: np.ndarray, depth: str) -> np.ndarray:
    """Window depth in the standard convention (0 at near, 1 at far and on the background).

    A reversed buffer's z (1 at near, 0 at far and on the background) is turned
    into 1 - z, the standard mapping's value at the same distance, computed in
    the buffer's dtype (one rounding); a standard buffer is returned as it is.
    """
    if depth != "reversed":
        return window_depth
    return window_depth.dtype.type(1) - window_depth
