"""Oren-Nayar diffuse: the CPU twin of oren_nayar.vert and oren_nayar.frag (found by the module's name)."""

import numpy as np

from phongref.cpu_ref.programs import Program, Varying, clip_position, world


def normalize(v):
    return v / np.sqrt(np.sum(v * v, axis=-1, keepdims=True))


def dot(a, b):
    return np.sum(a * b, axis=-1)


class OrenNayar(Program):
    # vertex_shader and fragment_shader left out: oren_nayar.vert and oren_nayar.frag next to this file
    attributes = ("in_position", "in_normal")
    varyings = (Varying("v_position", 3), Varying("v_normal", 3))
    uniforms = {"u_roughness": "float"}

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        return clip_position(attrs, u), {"v_position": P, "v_normal": N}

    def fragment(self, varyings, u):
        light = u.lighting
        s2 = u.u_roughness * u.u_roughness
        A = 1.0 - 0.5 * s2 / (s2 + 0.33)
        B = 0.45 * s2 / (s2 + 0.09)
        P = varyings["v_position"]
        N = normalize(varyings["v_normal"])
        V = normalize(light.u_eye - P)
        NdotV = dot(N, V)
        I = np.tile(light.u_Ia * light.u_Ka, (len(P), 1))
        for position, ip in zip(light.u_light_position, light.u_light_ip):
            L = normalize(position - P)
            NdotL = dot(N, L)
            s = dot(L, V) - NdotL * NdotV
            t = np.maximum(NdotL, NdotV)
            lit = NdotL > 0.0
            term = NdotL[lit] * (A + B * np.maximum(s[lit], 0.0) / t[lit])
            I[lit] += ip * light.u_Kd * term[:, None]
        return I
