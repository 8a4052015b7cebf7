"""Toon (cel) shading: the CPU twin of toon.frag (vertex stage: the built-in phong.vert)."""

import numpy as np

from phongref.cpu_ref.programs import Program, Varying, clip_position, world


def normalize(v):
    return v / np.sqrt(np.sum(v * v, axis=-1, keepdims=True))


def dot(a, b):
    return np.sum(a * b, axis=-1)


def smoothstep(edge0, edge1, x):
    """GLSL smoothstep: 0 below edge0, 1 above edge1, the cubic 3t^2 - 2t^3 between."""
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class Toon(Program):
    vertex_shader = "phong.vert"
    fragment_shader = "toon.frag"
    attributes = ("in_position", "in_normal")
    varyings = (Varying("v_position", 3), Varying("v_normal", 3))
    uniforms = {"u_bands": "float", "u_softness": "float", "u_highlight": "float"}

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        return clip_position(attrs, u), {"v_position": P, "v_normal": N}

    def bands(self, x, u):
        t = x * u.u_bands
        k = np.floor(t)
        return (k + smoothstep(0.5 - 0.5 * u.u_softness, 0.5 + 0.5 * u.u_softness, t - k)) / u.u_bands

    def fragment(self, varyings, u):
        light = u.lighting
        P = varyings["v_position"]
        N = normalize(varyings["v_normal"])
        V = normalize(light.u_eye - P)
        I = np.tile(light.u_Ia * light.u_Ka, (len(P), 1))
        half_edge = 0.5 * u.u_softness * (1.0 - u.u_highlight)
        for position, ip in zip(light.u_light_position, light.u_light_ip):
            L = normalize(position - P)
            NdotL = dot(N, L)
            H = normalize(L + V)
            spot = smoothstep(u.u_highlight - half_edge, u.u_highlight + half_edge, dot(N, H))
            lit = NdotL > 0.0
            I[lit] += ip * (light.u_Kd * self.bands(NdotL[lit], u)[:, None] + light.u_Ks * spot[lit, None])
        return I
