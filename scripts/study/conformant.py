"""A conformant-GPU emulator: the built-in GLSL programs' float32 arithmetic replayed on the CPU.

The programs of ``shaders/`` (``lighting.glsl``'s ``intensity``, and the
stages of ``phong``, ``gouraud`` and ``flat``) written again operation by
operation on :class:`conformant_ops.Ops`, so that each operation rounds as a
GLSL-conformant GPU may (:class:`conformant_ops.Arithmetic`), as CPU
:class:`~phongref.cpu_ref.programs.Program` twins: :func:`emulated_frame`
renders a scene with them through the CPU pipeline at ``precision =
"float32"`` (so the rasterizer interpolates in float32, as a GPU does), and
moves each interpolated varying by what interpolation may do (10u relative).
The frame stands in for a GPU's: :func:`verdict` compares it with the float64
reference by ``check``'s rules (``cases.render_cpu`` and
``cases.compare_case``: the per-pixel bound where the reference carries one).

gl_Position is the pipeline's own float32 transform: coverage is the
rasterizer's business (check's edge rules), not the lighting's.
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path
from unittest import mock

import numpy as np

from phongref.cpu_ref import pipeline
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.programs import Flat, Gouraud, Phong, Program, clip_position, scene_defines
from phongref.validate import cases, compare

from study.conformant_ops import Arithmetic, F, Ops

TINY = 2.384185791015625e-7  # lighting.glsl's TINY, 2^-22

Vec = tuple  # three F


# --- lighting.glsl, operation by operation -------------------------------------

def dot(o: Ops, a: Vec, b: Vec) -> F:
    """dot(a, b): x*x, then y and z added (contracted under FMA)."""
    return o.muladd(a[2], b[2], o.muladd(a[1], b[1], a[0] * b[0]))


def magnitude(o: Ops, v: Vec) -> F:
    return o.max(o.max(o.abs(v[0]), o.abs(v[1])), o.abs(v[2]))


def normalize(o: Ops, v: Vec) -> Vec:
    """normalize(v): v * inversesqrt(dot(v, v)), or the specification's v / length(v)."""
    r = o.inversesqrt(dot(o, v, v))
    if o.a.normalize == "division":
        length = 1.0 / r  # sqrt, inherited from 1 / inversesqrt
        return tuple(c / length for c in v)
    return tuple(c * r for c in v)


def unit_or_zero(o: Ops, v: Vec, limit) -> tuple[Vec, np.ndarray]:
    """(v / magnitude, normalized; or 0 where the magnitude is <= limit) and whether it is
    non-zero, as lighting.glsl's."""
    m = magnitude(o, v)
    nonzero = np.asarray(m.v > o.value(limit))
    u = normalize(o, tuple(c / m for c in v))
    return tuple(o.where(nonzero, c, 0.0) for c in u), nonzero


def log1m(o: Ops, d: F) -> F:
    """log(1 - d), lighting.glsl's series below 1/4 and log above."""
    z = d / (2.0 - d)
    z2 = z * z
    p = o.const(1.0 / 15.0)
    for c in (1.0 / 13.0, 1.0 / 11.0, 1.0 / 9.0, 1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0):
        p = o.muladd(p, z2, np.float32(c))
    series = (-2.0 * z) * p
    return o.where(np.asarray(d.v < np.float32(0.25)), series, o.log(1.0 - d))


def intensity(o: Ops, P: Vec, N: Vec, light, defines) -> list[F]:
    """lighting.glsl's ``intensity(P, N)``: the C channels' values (not clamped)."""
    C = light.channels
    c = lambda a: [np.float32(x) for x in np.asarray(a, np.float64)[:C]]  # noqa: E731
    Ia, Ka, Kd, Ks = c(light.u_Ia), c(light.u_Ka), c(light.u_Kd), c(light.u_Ks)
    I = [o.const(Ia[k]) * Ka[k] for k in range(C)]  # ambient term
    lights = len(light.u_light_position)
    if not lights or "AMBIENT_ONLY" in defines:
        return I
    eye = [np.float32(x) for x in light.u_eye]
    n = np.float32(light.u_n)
    blinn, naive = "SPECULAR_BLINN" in defines, "SPECULAR_NAIVE" in defines
    no_diffuse, no_specular = "NO_DIFFUSE" in defines, "NO_SPECULAR" in defines
    V, has_V = unit_or_zero(o, tuple(eye[k] - P[k] for k in range(3)), 0.0)
    for i in range(lights):
        Q = [np.float32(x) for x in light.u_light_position[i]]
        Ip = c(light.u_light_ip[i])
        # band: TINY times the points' magnitude, float32's rounding of them
        band = o.const(TINY) * magnitude(o, tuple(o.const(q) for q in Q)) + o.const(TINY) * magnitude(o, P)
        QP = tuple(Q[k] - P[k] for k in range(3))
        L, has_L = unit_or_zero(o, QP, band)  # a light at P: `continue`, nothing added
        NdotL = dot(o, N, L)
        m = magnitude(o, QP)
        scaled = dot(o, N, tuple(q / m for q in QP))
        above = has_L & (NdotL > 0.0) & np.asarray(scaled.v > o.value(band / m))
        specular = o.const(0.0)
        if not no_specular:
            defined = has_V
            if blinn:
                H, has_H = unit_or_zero(o, tuple(L[k] + V[k] for k in range(3)), TINY)
                defined = defined & has_H
                D = tuple(N[k] - H[k] for k in range(3))
                s = o.max(dot(o, N, H), 0.0)
            else:
                two_ndotl = 2.0 * NdotL
                R = tuple(o.muladd(two_ndotl, N[k], -L[k]) for k in range(3))
                D = tuple(R[k] - V[k] for k in range(3))
                s = o.max(dot(o, R, V), 0.0)
            if naive:
                specular = o.where(np.asarray(s.v > 0) & defined, o.pow(s, n), 0.0)
            else:
                d = 0.5 * dot(o, D, D)
                specular = o.where(np.asarray(d.v < 1) & defined, o.exp(n * log1m(o, d)), 0.0)
        for k in range(C):
            if no_diffuse:
                lit = Ip[k] * (Ks[k] * specular)
            elif no_specular:
                lit = Ip[k] * (Kd[k] * NdotL)
            else:
                lit = Ip[k] * o.muladd(Kd[k], NdotL, Ks[k] * specular)
            I[k] = I[k] + o.where(above, lit, 0.0)
    return I


def transform(o: Ops, m: np.ndarray, v: Vec, w: float | None) -> Vec:
    """The x, y, z of mat * vec(v, w) (GLSL's column order: column 0 times x first); w None: mat3."""
    m = np.asarray(m, np.float32)
    out = []
    for r in range(3):
        acc = v[0] * m[r, 0]
        acc = o.muladd(v[1], m[r, 1], acc)
        acc = o.muladd(v[2], m[r, 2], acc)
        out.append(acc + m[r, 3] if w is not None else acc)
    return tuple(out)


def _columns(x: np.ndarray, o: Ops, interpolated: bool = False) -> Vec:
    cols = tuple(o.input(x[:, k]) for k in range(x.shape[1]))
    return tuple(o.interpolated(c) for c in cols) if interpolated else cols


# --- the programs -------------------------------------------------------------

class _Emulated:
    """Mixin: a built-in twin whose stages run on :class:`Ops` under ``self.arithmetic``.

    The worst modes evaluate a stage twice: correctly rounded with a tape, whose
    derivatives give each operation's direction, then with those directions."""

    arithmetic = Arithmetic()

    def _rng(self) -> np.random.Generator:
        if not hasattr(self, "_stream"):
            self._stream = np.random.default_rng(self.arithmetic.seed)
        return self._stream

    def _evaluate(self, stage, *inputs) -> np.ndarray:
        """(N, C) float32: ``stage(ops, *inputs) -> [F per channel]`` under the arithmetic."""
        a = self.arithmetic
        with np.errstate(all="ignore"):
            if a.mode in ("worst+", "worst-"):
                first = Ops(a, tape=True)
                signs = first.backward(stage(first, *inputs))
                o = Ops(a, signs=signs)
            else:
                o = Ops(a, self._rng())
            channels = stage(o, *inputs)
        count = len(inputs[0])
        return np.stack([np.broadcast_to(ch.v, (count,)) for ch in channels], axis=1).astype(np.float32)

    def _world(self, o: Ops, attrs, u, position: str):
        P = transform(o, u.u_model, _columns(attrs[position], o), 1.0)
        N = normalize(o, transform(o, u.u_normal_matrix, _columns(attrs["in_normal"], o), None))
        return P, N

    def _vertex_lit(self, attrs, u, position: str) -> np.ndarray:
        def stage(o, _):
            P, N = self._world(o, attrs, u, position)
            return intensity(o, P, N, u.lighting, self.defines)
        return self._evaluate(stage, attrs[position])


class EmulatedGouraud(_Emulated, Gouraud):
    def vertex(self, attrs, u):
        return clip_position(attrs, u), {"v_intensity": self._vertex_lit(attrs, u, "in_position")}

    def fragment(self, varyings, u):
        return self._evaluate(lambda o, x: [o.interpolated(c) for c in _columns(x, o)], varyings["v_intensity"])


class EmulatedFlat(_Emulated, Flat):
    def vertex(self, attrs, u):
        return clip_position(attrs, u), {"v_intensity": self._vertex_lit(attrs, u, "in_face_center")}


class EmulatedPhong(_Emulated, Phong):
    def vertex(self, attrs, u):
        def stage(o, _):
            P, N = self._world(o, attrs, u, "in_position")
            return [*P, *N]
        out = self._evaluate(stage, attrs["in_position"])
        return clip_position(attrs, u), {"v_position": out[:, :3], "v_normal": out[:, 3:]}

    def fragment(self, varyings, u):
        def stage(o, P, N):
            P = _columns(P, o, interpolated=True)
            if self.ambient_only:
                N = (o.const(0.0),) * 3
            else:
                N, _ = unit_or_zero(o, _columns(N, o, interpolated=True), TINY)
            return intensity(o, P, N, u.lighting, self.defines)
        P = varyings["v_position"]
        return self._evaluate(stage, P, varyings.get("v_normal", np.zeros_like(P)))


EMULATED: dict[str, type[Program]] = {"phong": EmulatedPhong, "gouraud": EmulatedGouraud, "flat": EmulatedFlat}

# The emulated frame's options: float32 throughout, on llvmpipe's 8-bit sub-pixel grid.
FLOAT32 = pipeline.CpuOptions(precision="float32", subpixel_bits=8)
REFERENCE = pipeline.CpuOptions(subpixel_bits=8)


@contextlib.contextmanager
def emulating(arithmetic: Arithmetic):
    """The CPU pipeline, for the duration, running the emulated twin of the scene's built-in model.

    The pipeline looks its program up by the scene's model name (``programs.program``);
    the emulated class is the built-in one's subclass, so it declares what the built-in does."""
    def program(scene, channels=3):
        cls = EMULATED[scene.shading.model]
        prog = cls(channels, dict(scene_defines(scene)))
        prog.arithmetic = arithmetic
        return prog

    with mock.patch.object(pipeline, "program", program):
        yield


def emulated_frame(prepared: pipeline.PreparedScene, arithmetic: Arithmetic,
                   options: pipeline.CpuOptions = FLOAT32) -> Frame:
    """The frame an emulated conformant GPU renders (float32 pipeline, emulated lighting)."""
    with emulating(arithmetic):
        frame = pipeline.render(prepared, options)
    return Frame(np.array(frame.rgb, np.float32), frame.alpha, frame.depth)


def reference(prepared: pipeline.PreparedScene) -> cases.CpuRender:
    """The float64 CPU reference as check renders it (edge pixels, edge fragments, and the
    per-pixel bound where the pipeline makes one)."""
    return cases.render_cpu(prepared, REFERENCE)


def verdict(scene, gpu: Frame, cpu: cases.CpuRender, name: str = "emulated") -> compare.Comparison:
    """check's comparison of an emulated (or altered) frame with the reference."""
    return cases.compare_case(Path(name), scene, "conformant emulator", gpu, 0.0, cpu,
                              compare.DEFAULT_THRESHOLD).case.comparison


def allowance(scene, cpu: cases.CpuRender) -> np.ndarray:
    """(H, W, 3) the float32 allowance on top of the floor at each pixel and channel: the
    reference's per-pixel bound where it carries one, else the frame-level derived parts."""
    bound = getattr(cpu.frame, "bound", None)
    if bound is not None:
        return np.asarray(bound, np.float64)
    relative, scale = cases.scene_bounds(scene)
    value = np.abs(np.asarray(cpu.frame.rgb, np.float64))
    return np.asarray(scale, np.float64) + relative * value


def per_pixel_bound() -> bool:
    """Whether the CPU reference carries a per-pixel bound image (``Frame.bound``)."""
    return "bound" in {f.name for f in dataclasses.fields(Frame)}
