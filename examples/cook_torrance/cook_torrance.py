"""Cook-Torrance written by hand: the CPU twin of cook_torrance.frag, with its float32 bound.

``fragment`` is cook_torrance.frag line for line over all the frame's fragments at once;
``bound`` declares what float32 rounding on a GLSL-conformant GPU can do to it, from the
blocks of :mod:`phongref.cpu_ref.rounding`.  The model's sharp part is Beckmann's D: at
c = N.H its logarithm is -(1 - c^2) / (m^2 c^2) - 4 ln c + const, so an error e in c
moves D by a relative e (2 / (m^2 c^3) + 4 / c): the 1/m^2 amplification of a small
roughness (at m = 0.05 that is 800 e at the highlight's peak), on the specular term only.
"""

import numpy as np

from phongref.cpu_ref import rounding
from phongref.cpu_ref.programs import Program, Varying, clip_position, world


def length(v):
    """Row-wise |v|: (N, 3) -> (N,)."""
    return np.sqrt(np.sum(v * v, axis=-1))


def normalize(v):
    """Rows of v (N, 3) made unit, as GLSL normalize."""
    return v / length(v)[:, None]


def dot(a, b):
    """Row-wise a.b: (N, 3), (N, 3) -> (N,)."""
    return np.sum(a * b, axis=-1)


def magnitude(v):
    """Row-wise largest |component|, the scale a point's rounding is taken at."""
    return np.max(np.abs(v), axis=-1)


class CookTorrance(Program):
    vertex_shader = "phong.vert"  # the built-in one
    fragment_shader = "cook_torrance.frag"
    attributes = ("in_position", "in_normal")
    varyings = (Varying("v_position", 3), Varying("v_normal", 3))
    uniforms = {"u_roughness": "float", "u_f0": "float"}

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        return clip_position(attrs, u), {"v_position": P, "v_normal": N}

    def _terms(self, varyings, u):
        """Per light: the values the fragment stage and the bound share."""
        light = u.lighting
        P = varyings["v_position"]
        N = normalize(varyings["v_normal"])
        V = normalize(light.u_eye - P)
        NdotV = np.maximum(dot(N, V), P.dtype.type(1e-4))
        m2 = u.u_roughness * u.u_roughness
        for position, ip in zip(light.u_light_position, light.u_light_ip):
            L = normalize(position - P)
            NdotL = dot(N, L)
            H = normalize(L + V)
            c = np.maximum(dot(N, H), P.dtype.type(1e-4))
            VdotH = np.maximum(dot(V, H), P.dtype.type(1e-4))
            c2 = c * c
            D = np.exp((c2 - 1) / (m2 * c2)) / (P.dtype.type(np.pi) * m2 * c2 * c2)
            x = np.maximum(1 - VdotH, 0)
            F = u.u_f0 + (1 - u.u_f0) * (x * x * x * x * x)
            G = np.minimum(1, np.minimum(2 * c * NdotV / VdotH, 2 * c * NdotL / VdotH))
            specular = D * F * G / (4 * NdotV)
            yield position, ip, P, N, V, L, H, NdotL, NdotV, c, VdotH, specular

    def fragment(self, varyings, u):
        light = u.lighting
        I = np.tile(light.u_Ia * light.u_Ka, (len(varyings["v_position"]), 1))
        for _position, ip, _P, _N, _V, _L, _H, NdotL, _NdotV, _c, _VdotH, specular in self._terms(varyings, u):
            lit = NdotL > 0
            I[lit] += ip * (light.u_Kd * NdotL[lit, None] + light.u_Ks * specular[lit, None])
        return I

    def bound(self, varyings, u, colour):
        """The float32 bound per fragment: the directions' errors from P's and the light's
        rounding at their magnitudes, N.L's on the diffuse, D's 1/m^2 amplification (and
        F's, G's and the division's) on the specular; a light whose side float32 cannot
        decide with its whole contribution; the sum's rounding."""
        r = rounding
        light = u.lighting
        m2 = float(u.u_roughness) ** 2
        f0 = float(u.u_f0)
        as64 = lambda a: np.asarray(a, np.float64)  # noqa: E731
        P64 = as64(varyings["v_position"])
        error_P = r.attribute(magnitude(P64))
        error_N = r.normal(r.VERTEX_NORMAL + r.SQRT3 * r.PLANE, length(as64(varyings["v_normal"])))
        error_V = r.direction(error_P, r.ROUNDED * np.max(np.abs(light.u_eye)), length(light.u_eye - P64))
        error = np.zeros((len(P64), 3))
        total = np.tile(np.abs(light.u_Ia * light.u_Ka), (len(P64), 1))
        kd, ks = np.abs(light.u_Kd), np.abs(light.u_Ks)
        for position, ip, _P, _N, V, L, _H, NdotL, NdotV, c, VdotH, specular in self._terms(varyings, u):
            NdotL, NdotV, c, VdotH, specular = map(as64, (NdotL, NdotV, c, VdotH, specular))
            ip = np.abs(ip)
            error_L = r.direction(error_P, r.ROUNDED * np.max(np.abs(position)), length(position - P64))
            error_NL = r.dot_unit(NdotL, error_N, error_L)
            error_H = r.halfway(error_L, error_V, length(as64(L) + as64(V)))
            error_c = r.dot_unit(c, error_N, error_H)
            error_VH = r.dot_unit(VdotH, error_V, error_H)
            error_NV = r.dot_unit(NdotV, error_N, error_V)
            # relative errors of D (its exponent's 1/m^2 amplification, exp's own), F, G and 1/N.V
            x = np.abs((c * c - 1) / (m2 * c * c))
            relative = (error_c * (2 / (m2 * c ** 3) + 4 / c) + (6 + 4 * x) * r.U
                        + 5 * (1 - f0) * error_VH / np.maximum(f0, 1e-30)
                        + error_c / c + error_VH / VdotH + error_NL / np.maximum(NdotL, 1e-30)
                        + error_NV / NdotV + 20 * r.U)
            error_S = specular * np.minimum(relative, 1e30)
            decided = NdotL > error_NL  # the GPU lights it too
            undecided = np.abs(NdotL) <= error_NL
            lit_error = ip * (kd * error_NL[:, None] + ks * error_S[:, None])
            whole = ip * (kd * (np.abs(NdotL) + error_NL)[:, None] + ks * (specular + error_S)[:, None])
            error += np.where(decided[:, None], lit_error, 0.0) + np.where(undecided[:, None], whole, 0.0)
            total += np.where((decided | undecided)[:, None], whole, 0.0)
        return error + r.sum_rounding(total, len(light.u_light_position) + 1)
