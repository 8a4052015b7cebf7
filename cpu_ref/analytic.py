"""Exact references for curved surfaces: ray casting in float64, no tessellation.

The rasterizers render meshes, which only approximate a round object; these
images are what the meshes approximate.  A ray leaves the eye through each
pixel centre (i + 0.5, j + 0.5) with the contract's camera (the scene's own
view and projection), meets the surface where the quadric's equation holds,
and the lighting equation (:func:`cpu_ref.lighting.intensity`, float64) is
evaluated there with the surface's exact normal.  Depth is the standard window
depth of the hit's distance along the view direction, 1 on the background.

Surfaces, in the model's object space (placed by its rotate and translate):

- :class:`Sphere` ``|x| = radius``: what ``icosphere:N`` tends to as N grows,
  and the dodecahedron's circumscribed sphere (radius 1), the round object
  the seed's dodecahedron stands for;
- :class:`Ellipsoid` ``sum (x_i / a_i)^2 = 1``: an icosphere scaled by the
  radii tends to it; its normal is the gradient (x / a^2), not the position.

What this does not do: clipping against near and far beyond dropping hits
outside them, several models, back faces (the first hit of a ray from outside
faces the eye), an eye inside the surface.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..runtime.errors import InputError
from .output import Frame
from .pipeline import PreparedScene


@dataclass(frozen=True)
class Ellipsoid:
    """sum (x_i / radii_i)^2 = 1 in object space; radii : (3,) float, > 0."""

    radii: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if not all(r > 0 and np.isfinite(r) for r in self.radii):
            raise InputError(f"ellipsoid radii: expected three finite numbers > 0, got {self.radii}")


def Sphere(radius: float = 1.0) -> Ellipsoid:  # noqa: N802 (a kind of surface, named as a class)
    """|x| = radius in object space: the ellipsoid with three equal radii."""
    return Ellipsoid((radius, radius, radius))


def surface_of(mesh_name: str) -> Ellipsoid | None:
    """The exact surface a built-in mesh approximates: the unit sphere for
    ``icosphere:N`` (vertices on it) and ``dodecahedron`` (inscribed in it); None
    for the others (a cube or an OBJ file has no analytic reference here)."""
    if mesh_name == "dodecahedron" or mesh_name.startswith("icosphere:"):
        return Sphere(1.0)
    return None


def render_exact(prepared: PreparedScene, surface: Ellipsoid, terms: str = "all") -> Frame:
    """The exact image of ``surface`` placed as the scene's one model.

    Parameters
    ----------
    prepared : PreparedScene     one model; its transforms, lighting and size are used
    surface : Ellipsoid          in the model's object space
    terms : "all" | "specular"
        "specular": the specular term alone, sum_i Ip_i Ks (R_i.V)^n (the
        scene's lighting with Ka and Kd set to 0): where the highlight is.

    Returns
    -------
    Frame
        rgb (H, W, C) float64, alpha (H, W) float32, depth (H, W) float32;
        row 0 at the top.
    """
    if len(prepared.models) != 1:
        raise InputError(f"an exact reference is for one model; the scene has {len(prepared.models)}")
    if terms not in ("all", "specular"):
        raise ValueError(f"terms must be 'all' or 'specular', got {terms!r}")
    t, light = prepared.transforms, prepared.lighting
    if terms == "specular":
        light = replace(light, u_Ka=np.zeros(3), u_Kd=np.zeros(3))
    W, H = t.width, t.height
    # Rays through the pixel centres: d = r x/P00 + u y/P11 + f in the programs' frame.
    x = (2.0 * (np.arange(W) + 0.5) / W - 1.0) / t.projection[0, 0]
    y = (1.0 - 2.0 * (np.arange(H) + 0.5) / H) / t.projection[1, 1]
    r, u, f = t.view[0, :3], t.view[1, :3], -t.view[2, :3]
    d = x[None, :, None] * r + y[:, None, None] * u + f  # (H, W, 3), length >= 1
    # Into object space, then scaled to the unit sphere: |q + s e| = 1.
    inv = np.linalg.inv(t.model)
    radii = np.asarray(surface.radii, dtype=np.float64)
    q = (inv[:3, :3] @ t.eye + inv[:3, 3]) / radii
    e = (d @ inv[:3, :3].T) / radii
    s = _nearest_root(np.einsum("hwk,hwk->hw", e, e), np.einsum("hwk,k->hw", e, q), float(q @ q) - 1.0)
    distance = s * 1.0  # d has unit length along f, so s is the distance along the view direction
    hit = np.isfinite(s) & (distance > t.near) & (distance < t.far)

    P = t.eye + s[..., None] * d  # world (programs') positions of the hits
    obj = q + s[..., None] * e  # on the unit sphere of the scaled frame
    n_obj = obj / radii  # the gradient of sum (x_i / a_i)^2, up to 2, in object space
    N = n_obj @ t.normal.T
    N /= np.linalg.norm(N, axis=-1, keepdims=True)
    rgb = np.zeros((H, W, light.channels))
    rgb[hit] = _intensity(P[hit], N[hit], light)
    depth = np.ones((H, W), np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        window = t.far * (distance - t.near) / ((t.far - t.near) * distance)
    depth[hit] = window[hit]
    return Frame(rgb, hit.astype(np.float32), depth)


def _nearest_root(a: np.ndarray, b: np.ndarray, c: float) -> np.ndarray:
    """The smallest positive s with a s^2 + 2 b s + c = 0 (NaN where none), without
    cancellation: the roots are k / a and c / k with k = -(b + sign(b) sqrt(b^2 - a c))."""
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        k = -(b + np.copysign(np.sqrt(disc), b))
        roots = np.stack([k / a, c / k])
    roots[:, ~(disc >= 0)] = np.nan
    roots[~(roots > 0)] = np.nan
    with np.errstate(invalid="ignore"):
        return np.fmin(roots[0], roots[1])


def _intensity(P: np.ndarray, N: np.ndarray, light) -> np.ndarray:
    from .lighting import intensity  # the lighting equation, once per language
    return intensity(np.ascontiguousarray(P), np.ascontiguousarray(N), light)
