"""Blinn-Phong written by hand: the CPU twin of blinn.frag (vertex stage: the built-in phong.vert).

Each line of ``fragment`` is a line of blinn.frag, over all the frame's
fragments at once (numpy arrays of shape (N, 3)).
"""

import numpy as np

from phongref.cpu_ref.programs import Program, Varying, clip_position, world


def normalize(v):
    """Rows of v (N, 3) made unit, as GLSL normalize."""
    return v / np.sqrt(np.sum(v * v, axis=-1, keepdims=True))


def dot(a, b):
    """Row-wise a.b: (N, 3), (N, 3) -> (N,)."""
    return np.sum(a * b, axis=-1)


class Blinn(Program):
    vertex_shader = "phong.vert"  # the built-in one (looked up next to this file first)
    fragment_shader = "blinn.frag"
    attributes = ("in_position", "in_normal")
    varyings = (Varying("v_position", 3), Varying("v_normal", 3))

    def vertex(self, attrs, u):
        P, N = world(attrs, u)  # world position and unit world normal, as phong.vert computes them
        return clip_position(attrs, u), {"v_position": P, "v_normal": N}

    def fragment(self, varyings, u):
        light = u.lighting
        P = varyings["v_position"]
        N = normalize(varyings["v_normal"])
        V = normalize(light.u_eye - P)
        I = np.tile(light.u_Ia * light.u_Ka, (len(P), 1))
        for position, ip in zip(light.u_light_position, light.u_light_ip):
            L = normalize(position - P)
            NdotL = dot(N, L)
            H = normalize(L + V)
            NdotH = np.maximum(dot(N, H), 0.0)
            specular = np.where(NdotH > 0.0, NdotH ** light.u_n, 0.0)
            lit = NdotL > 0.0
            I[lit] += ip * (light.u_Kd * NdotL[lit, None] + light.u_Ks * specular[lit, None])
        return I
