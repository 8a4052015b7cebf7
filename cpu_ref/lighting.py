"""The Phong reflection model, written once for the CPU (numba over numpy arrays).

The seed's equation 1.5 with its R.V choice, summed over point lights:

    I = Ia*Ka + sum_i Ip_i * ( Kd*(N.L_i) + Ks*(R_i.V)^n )

applied per channel: Ia, Ka, Kd, Ks and Ip_i are RGB, while the geometric
terms (N.L_i and the specular power) are computed once per point and light.
When every colour of a scene is grey (R = G = B), one channel is computed and
the caller replicates it (``LightingUniforms.channels == 1``); the result is
the same as the three-channel path's, bit for bit, since each channel takes
the same operations.

Numerically (README "Conventions"): the specular power is exp(n log(1 - d))
with d = 1 - R.V formed as |R - V|^2 / 2 (``specular_eval = "stable"``; the
seed's pow(R.V, n) with ``"naive"``); light, eye and half vectors are divided by
their largest component before normalizing, so nothing overflows in float32;
a light at the shaded point contributes nothing, the eye there gives no
specular, a zero (cancelling) normal gives no diffuse and no specular, and
n = 0 is the limit n -> 0+.

Its GLSL twin is ``shaders/lighting.glsl``: the same names, the same order of
operations.  Gouraud calls :func:`intensity` per vertex, Phong per pixel, flat
once per polygon.  :func:`intensity_and_bound` also gives, beside each value,
the bound on what float32 rounding on a GLSL-conformant GPU can do to it, in
the same kernel, from the blocks of :mod:`.rounding`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..runtime.jit_cache import numba  # numba, once its cache folder is settled
import numpy as np

from .float32 import U
from .rounding import (ROUNDED, SQRT3, direction, dot, dot_unit, half_square, halfway, normal, power, power_stable,
                       reflect, sum_rounding)
from .scene import Material, Scene, is_grey, rgb


@dataclass(frozen=True)
class LightingUniforms:
    """The uniforms of the lighting equation; the GLSL programs get the same values.

    u_eye : (3,) float64              eye position, world space
    u_light_position : (L, 3) float64
    u_light_ip : (L, 3) float64       point light intensities Ip, RGB
    u_Ia, u_Ka, u_Kd, u_Ks : (3,) float64   ambient intensity and coefficients, RGB
    u_n : float                       specular exponent
    blinn : bool                      (N.H)^n instead of (R.V)^n
    stable : bool                     specular_eval = "stable": exp(n log(1 - d)), d = |R - V|^2 / 2;
                                      False: the seed's pow(max(R.V, 0), n)
    channels : int                    channels the CPU computes: 3, or 1 when every
                                      colour is grey (R = G = B; then R is computed
                                      and replicated)
    skip_zero_terms : bool            a term whose coefficient is 0 in every channel is
                                      not evaluated (the GLSL's NO_DIFFUSE, NO_SPECULAR,
                                      AMBIENT_ONLY); False evaluates every term, which
                                      gives the same values (for tests and benchmarks)
    """

    u_eye: np.ndarray
    u_light_position: np.ndarray
    u_light_ip: np.ndarray
    u_Ia: np.ndarray
    u_Ka: np.ndarray
    u_Kd: np.ndarray
    u_Ks: np.ndarray
    u_n: float
    blinn: bool = False
    stable: bool = True
    channels: int = 3
    skip_zero_terms: bool = True

    @property
    def diffuse_on(self) -> bool:
        """Whether the diffuse term Kd (N.L) is evaluated: Kd is not 0 in every channel."""
        return not self.skip_zero_terms or bool(np.any(self.u_Kd[:self.channels] != 0))

    @property
    def specular_on(self) -> bool:
        """Whether the specular term is evaluated: Ks is not 0 in every channel."""
        return not self.skip_zero_terms or bool(np.any(self.u_Ks[:self.channels] != 0))

    def __post_init__(self) -> None:
        if self.channels not in (1, 3):
            raise ValueError(f"channels must be 1 or 3, got {self.channels}")
        colours = (self.u_Ia, self.u_Ka, self.u_Kd, self.u_Ks, *self.u_light_ip)
        if self.channels == 1 and not all(c[0] == c[1] == c[2] for c in colours):
            raise ValueError("channels = 1 needs every colour grey (R = G = B)")

    @classmethod
    def from_scene(cls, scene: Scene, eye: np.ndarray, material: Material | None = None) -> "LightingUniforms":
        """The scene's lights and eye with `material` (a model's; default the scene's [material])."""
        points = scene.lights.points
        m = scene.material if material is None else material
        colours = (scene.lights.ia, m.ka, m.kd, m.ks, *(p.ip for p in points))
        return cls(
            u_eye=np.asarray(eye, dtype=np.float64),
            u_light_position=np.array([p.position for p in points], dtype=np.float64).reshape(-1, 3),
            u_light_ip=np.array([rgb(p.ip) for p in points], dtype=np.float64).reshape(-1, 3),
            u_Ia=np.array(rgb(scene.lights.ia), dtype=np.float64),
            u_Ka=np.array(rgb(m.ka), dtype=np.float64),
            u_Kd=np.array(rgb(m.kd), dtype=np.float64),
            u_Ks=np.array(rgb(m.ks), dtype=np.float64),
            u_n=m.n,
            blinn=scene.shading.specular == "blinn",
            stable=scene.shading.specular_eval == "stable",
            channels=1 if all(is_grey(c) for c in colours) else 3,
        )


def intensity(P: np.ndarray, N: np.ndarray, u: LightingUniforms, renormalize: bool = False) -> np.ndarray:
    """Evaluate the reflection model at points P with unit normals N.

    Parameters
    ----------
    P : (..., 3) float32 or float64   world-space positions
    N : (..., 3) same dtype           unit normals, world space (not read without a
                                      light or with Kd and Ks both 0)
    u : LightingUniforms              terms whose coefficient is 0 are not evaluated
                                      (``u.diffuse_on``, ``u.specular_on``)
    renormalize : bool                N are interpolated normals: each is made unit
                                      first, as :func:`interpolated_normal` does (the
                                      same operations, so the same values), inside the
                                      lighting loop instead of in a pass of its own

    Returns
    -------
    I : (..., C) same dtype as P, C = u.channels: R, G, B, or R alone when every
        colour is grey (the caller replicates it); not clamped; every operation
        in P's dtype
    """
    return _evaluate(P, N, u, renormalize, None)[0]


def intensity_and_bound(P: np.ndarray, N: np.ndarray, u: LightingUniforms, position_error: float,
                        normal_error: float, renormalize: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`intensity` and, beside it, the bound on what float32 rounding on a GLSL-conformant
    GPU can do to it, per point and channel.

    Parameters
    ----------
    position_error : float   P's error per component relative to its largest component
                             (:data:`rounding.VERTEX_POSITION`, plus
                             :data:`rounding.INTERPOLATED` for an interpolated P)
    normal_error : float     N's error in norm: of the unit N, or, with ``renormalize``,
                             of the interpolated N before it is made unit (divided by
                             its length at each point)

    Returns
    -------
    I : as :func:`intensity`
    bound : (..., C) float64, >= 0: from the lights lit at each point only, each with
        its own Ip per channel, N.L and the specular base as they are there, the
        exponent's amplification on the specular term only, P, the lights and the eye
        rounded at their magnitudes; a light whose side of the surface float32 cannot
        decide counts with its whole possible contribution (:mod:`.rounding`)
    """
    return _evaluate(P, N, u, renormalize, (float(position_error), float(normal_error)))


def _evaluate(P, N, u: LightingUniforms, renormalize: bool, errors: tuple[float, float] | None):
    ft = P.dtype.type
    C = u.channels
    cast = lambda a: np.ascontiguousarray(a[..., :C], dtype=P.dtype)  # noqa: E731
    values = lambda a: tuple(ft(x) for x in a[:C])  # noqa: E731
    flat_P = np.ascontiguousarray(P.reshape(-1, 3))
    flat_N = np.ascontiguousarray(N.reshape(-1, 3), dtype=P.dtype)
    I = np.empty((len(flat_P), C), dtype=P.dtype)
    bounded = errors is not None
    # the bound's image, or None: the kernels are compiled without the bound's code for None
    # (numba prunes `B is not None` by the argument's type), so plain frames pay nothing for it
    B = np.empty((len(flat_P), C), np.float64) if bounded else None
    position_error, normal_error = errors if bounded else (0.0, 0.0)
    _intensity_batch(
        flat_P, flat_N, u.u_eye.astype(P.dtype), u.u_light_position.astype(P.dtype), cast(u.u_light_ip).reshape(-1, C),
        values(u.u_Ia), values(u.u_Ka), values(u.u_Kd), values(u.u_Ks), ft(u.u_n), u.blinn, u.stable,
        u.diffuse_on, u.specular_on, renormalize, ft, I, ft(BAND[P.dtype]), position_error, normal_error, B,
    )
    shape = P.shape[:-1]
    return I.reshape(*shape, C), (B.reshape(*shape, C) if bounded else None)


def normalize(v: np.ndarray) -> np.ndarray:
    """Rows of v (..., 3) scaled to unit length, as GLSL normalize (same dtype)."""
    flat = np.ascontiguousarray(v.reshape(-1, 3))
    out = np.empty_like(flat)
    _normalize_batch(flat, out, v.dtype.type)
    return out.reshape(v.shape)


# A sum of unit vectors (Blinn's L + V, interpolated normals) whose largest
# component is at most TINY is treated as zero: its direction would be float32
# rounding (2^-22 is four float32 steps at 1).
TINY = 2.0 ** -22

# A light at the shaded point or in its tangent plane: light - P (and N.(light - P))
# within BAND times |light| + |P| (largest components), four unit roundoffs of the
# precision that computes it: what rounding the points to it can move them by, no more.
# float32 (the GLSL's TINY) and float64 each decide by their own rounding, so both are
# right wherever their precision resolves the light.
BAND = {np.dtype(np.float32): TINY, np.dtype(np.float64): 2.0 ** -51}


@numba.njit(cache=True, inline="always")
def _unit(x, y, z, limit, ft):
    """(x, y, z) divided by its largest component, then normalized, and True; (0, 0, 0) and False
    when that component is <= limit (or NaN).  No square overflows or underflows in float32."""
    m = max(abs(x), abs(y), abs(z))
    if not m > limit:
        return ft(0), ft(0), ft(0), False
    x, y, z = x / m, y / m, z / m
    inv = ft(1) / np.sqrt(x * x + y * y + z * z)
    return x * inv, y * inv, z * inv, True


@numba.njit(cache=True, inline="always")
def _magnitude(x, y, z):
    """The largest |component|, the scale BAND and TINY are taken against."""
    return max(abs(x), abs(y), abs(z))


@numba.njit(cache=True, inline="always")
def _log1m(d, ft):
    """log(1 - d) for 0 <= d < 1 without the cancellation of forming 1 - d near 1.

    d < 1/4: log(1 - d) = -2 atanh(z), z = d / (2 - d) <= 1/7, by its series to
    z^15 (truncation < z^16/17 < 2e-15 relative); each step is a few ULP, so
    the result is within about 8 ULP (5e-7 in float32).  d >= 1/4: log(1 - d),
    1 - d exact (Sterbenz) and |log| >= 0.28, so GLSL's log (3 ULP, or 2^-21
    absolute inside [0.5, 2]) gives <= 1.7e-6 relative.
    """
    if d < ft(0.25):
        z = d / (ft(2) - d)
        z2 = z * z
        p = ft(1.0 / 15.0)
        p = p * z2 + ft(1.0 / 13.0)
        p = p * z2 + ft(1.0 / 11.0)
        p = p * z2 + ft(1.0 / 9.0)
        p = p * z2 + ft(1.0 / 7.0)
        p = p * z2 + ft(1.0 / 5.0)
        p = p * z2 + ft(1.0 / 3.0)
        p = p * z2 + ft(1)
        return ft(-2) * z * p
    return np.log(ft(1) - d)


def interpolated_normal(v: np.ndarray) -> np.ndarray:
    """Interpolated unit normals (..., 3) made unit again, as phong.frag's ``interpolated_normal``.

    Scaled by the largest component first; a normal whose largest component is
    <= TINY (unit normals that cancel in the interpolation) becomes (0, 0, 0),
    so the point gets no diffuse and no specular.
    """
    flat = np.ascontiguousarray(v.reshape(-1, 3))
    out = np.empty_like(flat)
    _unit_batch(flat, out, v.dtype.type)
    return out.reshape(v.shape)


@numba.njit(cache=True)
def _intensity_at(Px, Py, Pz, Nx, Ny, Nz, u_eye, u_light_position, u_light_ip, u_Ia, u_Ka, u_Kd, u_Ks, u_n, blinn,
                  stable, diffuse_on, specular_on, ft, I, k, band, position_error, error_N, B):
    """The equation at one point into I[k, :C]; the same steps as shaders/lighting.glsl.

    u_light_ip : (L, C) array, u_Ia ... u_Ks : C-tuples; the geometry once per
    light, then each channel.  The coefficients are tuples and the channels
    accumulate in locals, written once: with (C,) arrays and sums kept in I
    (which the compiler must assume they alias) the grey frame's kernel
    measured 2x slower.

    Defined values: docs/conventions.md.  A light at the shaded point or in its
    tangent plane (within ``band``, :data:`BAND` of the precision) contributes
    nothing, the eye at the point gives no specular, a zero N no diffuse and no
    specular, and n = 0 gives 1 where R.V > 0.

    Only what the scene uses, as the GLSL's defines (each term is 0 either way,
    so the values are the same): specular_on False (Ks 0 in every channel, GLSL
    NO_SPECULAR): no R (or H) and no power; diffuse_on False (NO_DIFFUSE): no
    Kd (N.L); both False (AMBIENT_ONLY): no light loop and no V, N not read.
    Runtime switches, so that every scene runs the same compiled kernel.

    stable: the specular power as exp(n * log(1 - d)) with d = 1 - R.V formed
    as |R - V|^2 / 2 (1 - N.H as |N - H|^2 / 2), no cancellation; otherwise
    the seed's pow(max(R.V, 0), n).

    B not None: also B[k, :C], float64, the float32 rounding bound of the value
    (:func:`intensity_and_bound`; P's error ``position_error`` relative to its
    largest component, N's ``error_N`` in norm), from the blocks of
    :mod:`.rounding`, per light from what it contributes here.
    """
    rgb = len(u_Ka) == 3  # tuples: known when compiling, so a grey scene's kernel has no G or B
    r = g = b = u_Ia[0] * u_Ka[0]  # ambient term (eq. 1.4)
    if rgb:
        g, b = u_Ia[1] * u_Ka[1], u_Ia[2] * u_Ka[2]
    # the bound, in float64: each channel's error and the magnitude of its sum
    er = eg = eb = 0.0
    ar, ag, ab = abs(np.float64(r)), abs(np.float64(g)), abs(np.float64(b))
    terms = 1  # the ambient, then each light that contributes (adding 0 rounds nothing)
    lights = u_light_position.shape[0] if diffuse_on or specular_on else 0  # else ambient only
    Vx = Vy = Vz = ft(0)
    has_V = False
    error_P = error_V = 0.0
    if lights:
        # V = normalize(u_eye - P), scaled first; zero only with the eye exactly at P
        Vx, Vy, Vz, has_V = _unit(u_eye[0] - Px, u_eye[1] - Py, u_eye[2] - Pz, ft(0), ft)
        if B is not None:
            error_P = position_error * np.float64(_magnitude(Px, Py, Pz))
            error_V = direction(error_P, ROUNDED * np.float64(_magnitude(u_eye[0], u_eye[1], u_eye[2])),
                                _distance(u_eye[0], u_eye[1], u_eye[2], Px, Py, Pz))
    for i in range(lights):
        # L = normalize(light - P), scaled first
        Qx, Qy, Qz = u_light_position[i, 0], u_light_position[i, 1], u_light_position[i, 2]
        # A light within limit of P is at it and contributes nothing: band times the points'
        # magnitude, what rounding them to this precision moves light - P by.
        limit = band * _magnitude(Qx, Qy, Qz) + band * _magnitude(Px, Py, Pz)  # no overflow
        Lx, Ly, Lz, has_L = _unit(Qx - Px, Qy - Py, Qz - Pz, limit, ft)
        if not has_L:
            if B is not None:  # float32 may light it from any direction: its whole contribution
                terms += 1
                er, ar = _undecided(er, ar, u_light_ip[i, 0], u_Kd[0], u_Ks[0], 1.0, 0.0, 1.0)
                if rgb:
                    eg, ag = _undecided(eg, ag, u_light_ip[i, 1], u_Kd[1], u_Ks[1], 1.0, 0.0, 1.0)
                    eb, ab = _undecided(eb, ab, u_light_ip[i, 2], u_Kd[2], u_Ks[2], 1.0, 0.0, 1.0)
            continue
        NdotL = Nx * Lx + Ny * Ly + Nz * Lz
        # A light within limit of the tangent plane, N.(light - P) <= limit,
        # is in it: the side it is on would be rounding, and the specular, which does
        # not vanish as N.L -> 0+, would come and go with it.  Scaled as L is.
        m = _magnitude(Qx - Px, Qy - Py, Qz - Pz)
        above = NdotL > ft(0) and (Nx * ((Qx - Px) / m) + Ny * ((Qy - Py) / m) + Nz * ((Qz - Pz) / m)
                                   > limit / m)
        specular = ft(0)
        Dx = Dy = Dz = s = ft(0)
        Hlength = 0.0
        defined = has_V and specular_on  # the eye at P: no specular; Ks = 0: none evaluated
        if defined and blinn:
            # H = normalize(L + V); (N.H)^n, the seed's equation 1.7; L = -V: no specular
            Hx, Hy, Hz, has_H = _unit(Lx + Vx, Ly + Vy, Lz + Vz, ft(TINY), ft)
            defined = has_H
            Dx, Dy, Dz = Nx - Hx, Ny - Hy, Nz - Hz  # 1 - N.H = |N - H|^2 / 2
            if not stable:
                s = max(Nx * Hx + Ny * Hy + Nz * Hz, ft(0))
            if B is not None:
                Hlength = _distance(Lx, Ly, Lz, -Vx, -Vy, -Vz)
        elif defined:
            # R = 2 (N.L) N - L, the mirror direction of L about N; (R.V) clamped (eq. 1.5)
            Rx, Ry, Rz = ft(2) * NdotL * Nx - Lx, ft(2) * NdotL * Ny - Ly, ft(2) * NdotL * Nz - Lz
            Dx, Dy, Dz = Rx - Vx, Ry - Vy, Rz - Vz  # 1 - R.V = |R - V|^2 / 2
            if not stable:
                s = max(Rx * Vx + Ry * Vy + Rz * Vz, ft(0))
        d = ft(0)
        if defined:
            if stable:
                d = ft(0.5) * (Dx * Dx + Dy * Dy + Dz * Dz)
                # d >= 1 is R.V <= 0: no specular (the clamp); n = 0 gives 1 below
                specular = np.exp(u_n * _log1m(d, ft)) if d < ft(1) else ft(0)
            else:
                specular = s ** u_n if s > ft(0) else ft(0)  # pow(0, n) -> 0
        # A light behind the surface, or in its plane, contributes neither diffuse nor specular.
        if above and not diffuse_on:
            r += u_light_ip[i, 0] * (u_Ks[0] * specular)
            if rgb:
                g += u_light_ip[i, 1] * (u_Ks[1] * specular)
                b += u_light_ip[i, 2] * (u_Ks[2] * specular)
        elif above and not specular_on:
            r += u_light_ip[i, 0] * (u_Kd[0] * NdotL)
            if rgb:
                g += u_light_ip[i, 1] * (u_Kd[1] * NdotL)
                b += u_light_ip[i, 2] * (u_Kd[2] * NdotL)
        elif above:
            r += u_light_ip[i, 0] * (u_Kd[0] * NdotL + u_Ks[0] * specular)
            if rgb:
                g += u_light_ip[i, 1] * (u_Kd[1] * NdotL + u_Ks[1] * specular)
                b += u_light_ip[i, 2] * (u_Kd[2] * NdotL + u_Ks[2] * specular)
        if B is None:
            continue
        # The bound of this light's term: N.L's error from N, L (P and the light rounded at
        # their magnitudes, over |light - P|), the specular's over the interval its base may
        # lie in (the exponent's amplification, on the specular only).
        distance = _distance(Qx, Qy, Qz, Px, Py, Pz)
        error_L = direction(error_P, ROUNDED * np.float64(_magnitude(Qx, Qy, Qz)), distance)
        NL = np.float64(NdotL)
        error_NL = dot_unit(NL, error_N, error_L)
        # where float32 may decide the other side: N.L within its error, or within the GLSL's
        # own band (TINY of the points' magnitude) of the plane
        magnitudes = np.float64(_magnitude(Qx, Qy, Qz)) + np.float64(_magnitude(Px, Py, Pz))
        undecided = error_NL + SQRT3 * TINY * magnitudes / distance
        if NL < -undecided:
            continue  # behind the surface on any conformant GPU: nothing, and no error
        error_S = spec_hi = 0.0
        if specular_on:
            if not defined:  # V or H is 0/0 here: the GPU's specular may be anything in [0, 1]
                error_S = spec_hi = 1.0
            else:
                if blinn:
                    error_H = halfway(error_L, error_V, Hlength)
                    error_D = error_N + error_H + 2 * U
                    error_s = dot_unit(np.float64(s), error_N, error_H)
                else:
                    error_R = reflect(error_NL, error_N, error_L)
                    error_D = error_R + error_V + 2 * U
                    error_s = dot(error_R, error_V)
                if stable:
                    length = np.sqrt(2.0 * np.float64(d))
                    error_S = power_stable(np.float64(d), half_square(length, error_D), np.float64(u_n))
                else:
                    error_S = power(np.float64(s), error_s, np.float64(u_n))
                spec_hi = np.float64(specular) + error_S
        terms += 1
        if above and NL > undecided:
            er, ar = _lit(er, ar, u_light_ip[i, 0], u_Kd[0], u_Ks[0], NL, error_NL, specular, error_S)
            if rgb:
                eg, ag = _lit(eg, ag, u_light_ip[i, 1], u_Kd[1], u_Ks[1], NL, error_NL, specular, error_S)
                eb, ab = _lit(eb, ab, u_light_ip[i, 2], u_Kd[2], u_Ks[2], NL, error_NL, specular, error_S)
        else:  # lit on one conformant GPU, not on another: its whole possible contribution
            er, ar = _undecided(er, ar, u_light_ip[i, 0], u_Kd[0], u_Ks[0], abs(NL), error_NL, spec_hi)
            if rgb:
                eg, ag = _undecided(eg, ag, u_light_ip[i, 1], u_Kd[1], u_Ks[1], abs(NL), error_NL, spec_hi)
                eb, ab = _undecided(eb, ab, u_light_ip[i, 2], u_Kd[2], u_Ks[2], abs(NL), error_NL, spec_hi)
    I[k, 0] = r
    if rgb:
        I[k, 1], I[k, 2] = g, b
    if B is not None:
        # the sum's rounding: relative to its terms' magnitudes
        B[k, 0] = er + sum_rounding(ar, terms)
        if rgb:
            B[k, 1], B[k, 2] = eg + sum_rounding(ag, terms), eb + sum_rounding(ab, terms)


@numba.njit(cache=True, inline="always")
def _distance(ax, ay, az, bx, by, bz):
    """|a - b| in float64 (no float32 square overflows)."""
    x, y, z = np.float64(ax) - np.float64(bx), np.float64(ay) - np.float64(by), np.float64(az) - np.float64(bz)
    return np.sqrt(x * x + y * y + z * z)


@numba.njit(cache=True, inline="always")
def _lit(error, magnitude, ip, kd, ks, NL, error_NL, specular, error_S):
    """A lit light's channel: its term's error and magnitude added."""
    ip, kd, ks = abs(np.float64(ip)), abs(np.float64(kd)), abs(np.float64(ks))
    return (error + ip * (kd * error_NL + ks * error_S),
            magnitude + ip * (kd * abs(NL) + ks * abs(np.float64(specular))))


@numba.njit(cache=True, inline="always")
def _undecided(error, magnitude, ip, kd, ks, NL, error_NL, spec_hi):
    """A light float32 may or may not light here: the value lies between 0 and its largest
    contribution, so the error is up to that."""
    ip, kd, ks = abs(np.float64(ip)), abs(np.float64(kd)), abs(np.float64(ks))
    whole = ip * (kd * min(NL + error_NL, 1.0) + ks * spec_hi)
    return error + whole, magnitude + whole


@numba.njit(cache=True, parallel=True)
def _intensity_batch(P, N, u_eye, u_light_position, u_light_ip, u_Ia, u_Ka, u_Kd, u_Ks, u_n, blinn, stable,
                     diffuse_on, specular_on, renormalize, ft, I, band, position_error, normal_error, B):
    # renormalize is a runtime switch (one compiled kernel either way); fused here,
    # Phong's normal is made unit in registers instead of in a pass over memory of
    # its own (a 1024x1024 frame's ~600k normals read and written once more).
    for k in numba.prange(P.shape[0]):
        Nx, Ny, Nz = N[k, 0], N[k, 1], N[k, 2]
        error_N = normal_error
        if renormalize:
            if B is not None:  # the interpolated normal's error, over its length
                error_N = normal(normal_error, _distance(Nx, Ny, Nz, ft(0), ft(0), ft(0)))
            Nx, Ny, Nz, _ = _unit(Nx, Ny, Nz, ft(TINY), ft)
        _intensity_at(P[k, 0], P[k, 1], P[k, 2], Nx, Ny, Nz, u_eye, u_light_position,
                      u_light_ip, u_Ia, u_Ka, u_Kd, u_Ks, u_n, blinn, stable, diffuse_on, specular_on, ft, I, k,
                      band, position_error, error_N, B)


@numba.njit(cache=True, parallel=True)
def _unit_batch(v, out, ft):
    for k in numba.prange(v.shape[0]):
        out[k, 0], out[k, 1], out[k, 2], _ = _unit(v[k, 0], v[k, 1], v[k, 2], ft(TINY), ft)


@numba.njit(cache=True, parallel=True)
def _normalize_batch(v, out, ft):
    for k in numba.prange(v.shape[0]):
        inv = ft(1) / np.sqrt(v[k, 0] * v[k, 0] + v[k, 1] * v[k, 1] + v[k, 2] * v[k, 2])
        out[k, 0], out[k, 1], out[k, 2] = v[k, 0] * inv, v[k, 1] * inv, v[k, 2] * inv

