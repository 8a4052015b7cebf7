"""The Phong reflection model, written once for the CPU (numpy).

The seed's equation 1.5 with its R.V choice, summed over point lights:

    I = Ia*Ka + sum_i Ip_i * ( Kd*(N.L_i) + Ks*(R_i.V)^n )

Its GLSL twin is ``shaders/lighting.glsl``: the same names, the same order of
operations.  Gouraud calls :func:`intensity` per vertex, Phong per pixel, flat
once per polygon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Scene


@dataclass(frozen=True)
class LightingUniforms:
    """The uniforms of the lighting equation; the GLSL programs get the same values.

    u_eye : (3,) float64             eye position, world space
    u_light_position : (L, 3) float64
    u_light_ip : (L,) float64        point light intensities Ip
    u_Ia, u_Ka, u_Kd, u_Ks, u_n : float
    blinn : bool                     (N.H)^n instead of (R.V)^n
    """

    u_eye: np.ndarray
    u_light_position: np.ndarray
    u_light_ip: np.ndarray
    u_Ia: float
    u_Ka: float
    u_Kd: float
    u_Ks: float
    u_n: float
    blinn: bool = False

    @classmethod
    def from_scene(cls, scene: Scene, eye: np.ndarray) -> "LightingUniforms":
        points = scene.lights.points
        m = scene.material
        return cls(
            u_eye=np.asarray(eye, dtype=np.float64),
            u_light_position=np.array([p.position for p in points], dtype=np.float64).reshape(-1, 3),
            u_light_ip=np.array([p.ip for p in points], dtype=np.float64),
            u_Ia=scene.lights.ia,
            u_Ka=m.ka,
            u_Kd=m.kd,
            u_Ks=m.ks,
            u_n=m.n,
            blinn=scene.shading.specular == "blinn",
        )


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt(_dot(v, v))[..., None]


def intensity(P: np.ndarray, N: np.ndarray, u: LightingUniforms) -> np.ndarray:
    """Evaluate the reflection model at points P with unit normals N.

    Parameters
    ----------
    P : (..., 3) float32 or float64   world-space positions
    N : (..., 3) same dtype           unit normals, world space
    u : LightingUniforms

    Returns
    -------
    I : (...) same dtype as P, not clamped
    """
    dtype = P.dtype
    V = _normalize(u.u_eye.astype(dtype) - P)
    I = np.full(P.shape[:-1], dtype.type(u.u_Ia * u.u_Ka), dtype=dtype)
    for position, Ip in zip(u.u_light_position.astype(dtype), u.u_light_ip.astype(dtype)):
        L = _normalize(position - P)
        NdotL = _dot(N, L)
        if u.blinn:
            H = _normalize(L + V)
            s = np.maximum(_dot(N, H), 0)  # (N.H)^n, the seed's equation 1.7
        else:
            R = 2 * NdotL[..., None] * N - L  # mirror direction of L about N
            s = np.maximum(_dot(R, V), 0)  # (R.V) clamped before the power (eq. 1.5)
        lit = Ip * (dtype.type(u.u_Kd) * NdotL + dtype.type(u.u_Ks) * s ** dtype.type(u.u_n))
        # A light behind the surface contributes neither diffuse nor specular.
        I += np.where(NdotL > 0, lit, dtype.type(0))
    return I
