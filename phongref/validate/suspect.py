"""Which side is suspect: the worst pixel's GPU value, CPU value and, for the built-in
models, the exact value recomputed there on its own.

A failing case says where its worst pixel is (``Comparison.max_at``); this
module reads both frames there and, when the CPU reference runs a built-in
model (phong, gouraud, flat), recomputes the value at that pixel without the
raster pipeline: a float64 ray from the eye through the pixel centre meets
the nearest drawn triangle of the scene's meshes (culling and the depth
range as the scene sets them, the earlier drawn at a tie), the vertex
attributes are interpolated there (perspective-correct, from the hit's
barycentrics; ``interpolation = "screen"`` from the window-space ones), and
the lighting equation is evaluated in mpmath at 40 digits (Phong at the
interpolated P and renormalized N; Gouraud at the corners, then
interpolated; flat at the face centre).  Depth (channel "Z") is the
standard window depth of the hit's distance; coverage and alpha ("A") 1
where the ray meets a triangle.  The side farther from that value is the
suspect.

A user model (a Python twin) has no independent value: the twin is then as
suspect as the shader, and :meth:`Worst.describe` says how to look at the
twin's own image (``phongref render --backend cpu``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.scene import SHADING_MODELS, Scene

CHANNELS = ("R", "G", "B")
DIGITS = 40  # mpmath's working precision, decimal digits


@dataclass(frozen=True)
class Worst:
    """The worst pixel's values on each side.

    x, y : int           column and row (0 at the top)
    channel : str        "R", "G", "B", "A" (coverage, alpha) or "Z" (depth)
    gpu, cpu : float     the two frames' values there (None where not finite)
    exact : float or None
        recomputed on its own (built-in models); None for a user model, or where
        the ray meets no triangle
    twin : str or None   the user model's ``file.py:Class`` when the CPU side is a twin
    """

    x: int
    y: int
    channel: str
    gpu: float | None
    cpu: float | None
    exact: float | None = None
    twin: str | None = None

    @property
    def suspect(self) -> str | None:
        """"GPU" or "CPU": the side farther from the exact value; None when there is none."""
        if self.exact is None or self.gpu is None or self.cpu is None:
            return None
        return "GPU" if abs(self.gpu - self.exact) > abs(self.cpu - self.exact) else "CPU"

    def as_json(self) -> dict:
        return {"x": self.x, "y": self.y, "channel": self.channel, "gpu": self.gpu, "cpu": self.cpu,
                "exact": self.exact}

    def describe(self, scene_path: str | None = None) -> str:
        """One line: the values and which side they point at."""
        def show(v):
            return "non-finite" if v is None else f"{v:.7g}"

        text = f"worst pixel {self.x},{self.y} {self.channel}: GPU {show(self.gpu)}, CPU {show(self.cpu)}"
        if self.twin is not None:
            scene = scene_path or "SCENE"
            return (f"{text}; the CPU side is the user model {self.twin}, as suspect as the shader: look at it "
                    f"alone with `phongref render --backend cpu {scene} -o twin.exr` (pixel {self.x},{self.y})")
        if self.exact is None:
            return f"{text}; no exact value (the pixel centre meets no drawn triangle)"
        side = {"GPU": "the GPU is suspect", "CPU": "the CPU reference is suspect"}.get(self.suspect, "")
        return f"{text}, exact {show(self.exact)}" + (f": {side}" if side else "")


def worst_pixel(scene: Scene, gpu: Frame, cpu: Frame, x: int | None, y: int | None, channel: str | None,
                prepared=None) -> Worst | None:
    """The :class:`Worst` at pixel (x, y) and ``channel`` (None: no pixel named).

    ``prepared``: the scene's PreparedScene when at hand (it is prepared here otherwise,
    for a built-in model).
    """
    if x is None or y is None or channel is None:
        return None
    values = [_value(frame, x, y, channel) for frame in (gpu, cpu)]
    if scene.shading.model not in SHADING_MODELS:
        from phongref.cpu_ref.programs import model_label

        return Worst(x, y, channel, *values, twin=model_label(scene.shading.model))
    if prepared is None:
        from phongref.cpu_ref import pipeline

        prepared = pipeline.prepare(scene)
    return Worst(x, y, channel, *values, exact=exact_value(prepared, x, y, channel))


def _value(frame: Frame, x: int, y: int, channel: str) -> float | None:
    if channel == "Z":
        v = frame.depth[y, x]
    elif channel == "A":
        v = frame.alpha[y, x]
    else:
        v = frame.rgb[y, x, CHANNELS.index(channel)]
    v = float(v)
    return v if np.isfinite(v) else None


@dataclass(frozen=True)
class _Hit:
    model: int            # index into prepared.models
    corners: np.ndarray   # (3,) corner indices into the model's vertex inputs
    weights: np.ndarray   # (3,) barycentrics of the hit (perspective-correct)
    distance: float       # along the view direction (the hit's w)


def exact_value(prepared, x: int, y: int, channel: str) -> float | None:
    """The value at pixel (x, y) of ``channel`` recomputed without the raster pipeline (see the
    module text); None when the ray meets no drawn triangle (and the channel is not "A")."""
    from phongref.cpu_ref.geometry import vertex_inputs
    from phongref.cpu_ref.programs import program

    scene = prepared.scene
    prog = program(scene.shading.model)
    inputs = [vertex_inputs(m.mesh, prog.attributes, "triangles") for m in prepared.models]
    hit = _cast(prepared, inputs, x, y)
    if channel == "A":
        return 1.0 if hit is not None else 0.0
    if hit is None:
        return None
    t = prepared.models[hit.model].transforms
    if channel == "Z":
        d, n, f = hit.distance, t.near, t.far
        return float(f * (d - n) / ((f - n) * d))
    return _shade(prepared, inputs[hit.model], hit)[CHANNELS.index(channel)]


def _ray(t, x: int, y: int) -> np.ndarray:
    """The direction through pixel centre (x + 0.5, y + 0.5), row 0 at the top, with unit
    component along the view direction (as :mod:`phongref.cpu_ref.analytic` casts)."""
    px = (2.0 * (x + 0.5) / t.width - 1.0) / t.projection[0, 0]
    py = (1.0 - 2.0 * (y + 0.5) / t.height) / t.projection[1, 1]
    return px * t.view[0, :3] + py * t.view[1, :3] - t.view[2, :3]


def _triangles(inputs):
    from phongref.cpu_ref.normals import fan_triangles

    prims = inputs.primitives
    return prims.indices[fan_triangles(prims.indices, prims.offsets)].reshape(-1, 3)


def _cast(prepared, inputs, x: int, y: int) -> _Hit | None:
    """The nearest drawn triangle the ray through the pixel centre meets (Moller-Trumbore, float64)."""
    best = None
    cull = prepared.scene.shading.cull
    for k, (model, vi) in enumerate(zip(prepared.models, inputs)):
        t = model.transforms
        d = _ray(t, x, y)
        P = _world(t, vi.attributes["in_position"])
        tri = _triangles(vi)
        a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
        e1, e2 = b - a, c - a
        h = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, h)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = t.eye - a
            b1 = np.einsum("ij,ij->i", s, h) * inv
            q = np.cross(s, e1)
            b2 = (q @ d) * inv
            dist = np.einsum("ij,ij->i", e2, q) * inv
        front = np.einsum("ij,j->i", np.cross(e1, e2), d) < 0  # counter-clockwise in the window
        ok = (det != 0) & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (dist >= t.near) & (dist <= t.far)
        if cull:
            ok &= front
        if not ok.any():
            continue
        i = int(np.flatnonzero(ok)[np.argmin(dist[ok])])  # the first of the nearest: LESS keeps the earlier
        if best is None or dist[i] < best.distance:
            best = _Hit(k, tri[i], np.array([1.0 - b1[i] - b2[i], b1[i], b2[i]]), float(dist[i]))
    return best


def _world(t, positions: np.ndarray) -> np.ndarray:
    return np.asarray(positions, np.float64) @ t.model[:3, :3].T + t.model[:3, 3]


def _shade(prepared, inputs, hit: _Hit) -> tuple[float, float, float]:
    """The built-in model's (R, G, B) at the hit, the lighting in mpmath."""
    scene = prepared.scene
    model = prepared.models[hit.model]
    t, light = model.transforms, model.lighting
    attrs = inputs.attributes
    P = _world(t, attrs["in_position"][hit.corners])
    N = np.asarray(attrs["in_normal"], np.float64)[hit.corners] @ t.normal.T
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    weights = hit.weights
    if scene.shading.interpolation == "screen":  # linear in the window: weights by w_i
        w = (P - t.eye) @ -t.view[2, :3]
        weights = weights * w / np.dot(weights, w)
    kind = scene.shading.model
    if kind == "flat":  # the provoking (last) corner's face centre and normal
        centre = _world(t, np.asarray(attrs["in_face_center"], np.float64)[hit.corners[2:3]])[0]
        return _lighting(centre, N[2], light)
    if kind == "gouraud":
        corners = [_lighting(P[i], N[i], light) for i in range(3)]
        return tuple(float(sum(weights[i] * corners[i][c] for i in range(3))) for c in range(3))
    return _lighting(weights @ P, weights @ N, light)


def _lighting(P: np.ndarray, N: np.ndarray, light) -> tuple[float, float, float]:
    """I = Ia Ka + sum_i Ip_i (Kd N.L_i + Ks s_i^n) at P with normal N (made unit), in mpmath."""
    import mpmath

    with mpmath.workdps(DIGITS):
        mp = lambda v: [mpmath.mpf(float(c)) for c in v]  # noqa: E731

        def unit(v):
            length = mpmath.sqrt(sum(c * c for c in v))
            return None if length == 0 else [c / length for c in v]

        def dot(a, b):
            return sum(p * q for p, q in zip(a, b))

        Ia, Ka, Kd, Ks = (mp(v) for v in (light.u_Ia, light.u_Ka, light.u_Kd, light.u_Ks))
        n = mpmath.mpf(float(light.u_n))
        I = [Ia[c] * Ka[c] for c in range(3)]
        P, N, eye = mp(P), unit(mp(N)), mp(light.u_eye)
        V = unit([e - p for e, p in zip(eye, P)])
        for position, ip in zip(light.u_light_position, light.u_light_ip):
            L = unit([q - p for q, p in zip(mp(position), P)])
            if L is None or N is None:
                continue
            NdotL = dot(N, L)
            if not NdotL > 0:
                continue
            if V is None:
                s = mpmath.mpf(0)
            elif light.blinn:
                H = unit([a + b for a, b in zip(L, V)])
                s = mpmath.mpf(0) if H is None else dot(N, H)
            else:
                s = dot([2 * NdotL * a - b for a, b in zip(N, L)], V)
            power = (s ** n if n > 0 else mpmath.mpf(1)) if s > 0 else mpmath.mpf(0)
            Ip = mp(ip)
            for c in range(3):
                I[c] += Ip[c] * (Kd[c] * NdotL + Ks[c] * power)
        return tuple(float(v) for v in I)
