"""The extreme-scene matrix, lighting half: the exponent, the light's place and distance, its
intensity, the light count and colour triples at the edges of their ranges.

The cases and their measurement, shared by the test that holds both renderers to check's
rules on each (tests/test_extremes_lighting.py) and the study that prints the README's table
("Extreme scenes: lighting", ``scripts study extremes_lighting``).  Each :class:`Case` gives
its scene document for a shading model; :func:`measure` renders it on both renderers and
compares, :func:`refusal` runs ``phongref render`` on a scene beyond the renderers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

import phongref
from phongref.cpu_ref.mesh import load_mesh

# GPU against the CPU reference in float64 is held to check's derived rule (phongref.compare with
# the scene known: max(1e-3, each pixel's float32 bound), phongref/validate/compare.py), so no constant
# is needed there.  The CPU reference against a value worked by hand in mpmath at 30 digits: the frame is stored as
# float32, half an ULP (2^-24 relative) of the value, doubled for float64's own rounding (~1e-15
# relative per operation, far below it), plus an absolute 1e-12 for terms that vanish in exact
# arithmetic (N.L of an in-plane light: the interpolated P off the plane by float64 rounding).
ANALYTIC_REL = 2.0 ** -23
ANALYTIC_ABS = 1e-12

MODELS = ("phong", "gouraud", "flat")
SIZE = 48
PEAK = 49
FAR = 1e20
# The cube with its plane normals (corners at +-HALF = 1/sqrt(3), on the unit sphere), seen from
# the default eye (0, 0, 6): only its +z face (z = HALF, centre (0, 0, HALF), normal +z) faces
# the eye; the side faces are culled.
CUBE = {"mesh": "cube", "normals": "face"}
HALF = float(load_mesh("cube", None, "face").positions[:, 2].max())
FACE_CENTRE = (0.0, 0.0, HALF)
FACE_NORMAL = (0.0, 0.0, 1.0)
EYE = (0.0, 0.0, 6.0)
# The rotated cube whose nearest corner the vertex case puts the light on.
TILTED_CUBE = {"mesh": "cube", "normals": "face", "rotate": [20.0, 30.0, 0.0]}


def distant(degrees: float, azimuth: float = 0.0, distance: float = FAR) -> list[float]:
    """A light ``distance`` from the origin, ``degrees`` off +z (the face's normal)."""
    a, b = math.radians(degrees), math.radians(azimuth)
    return [distance * math.sin(a) * math.cos(b), distance * math.sin(a) * math.sin(b), distance * math.cos(a)]


def ring(count: int) -> list[dict]:
    """``count`` lights on a ring in front of the dodecahedron, Ip = 1 / count each."""
    return [{"position": [2 * math.cos(2 * math.pi * i / count), 2 * math.sin(2 * math.pi * i / count),
                          2 + 0.3 * (i % 7)], "ip": 1.0 / count} for i in range(count)]


def cone(count: int) -> list[dict]:
    """``count`` lights at 1e20, 0 to 80 degrees off the face normal, Ip = 1 / count each."""
    return [{"position": distant(80.0 * i / max(count - 1, 1), 137.5 * i), "ip": 1.0 / count} for i in range(count)]


def program_limit(model: str) -> int:
    """The most lights the built-in ``model`` program takes on this context."""
    from phongref.gpu import programs
    from phongref.gpu.context import get_context
    return programs.max_lights(get_context(), phongref.load_scene({"shading": {"model": model}}))[0]


def _rgb(value) -> list:
    import mpmath
    return [mpmath.mpf(v) for v in (value if isinstance(value, (list, tuple)) else [value] * 3)]


def hand(scene: dict, point=FACE_CENTRE, normal=FACE_NORMAL) -> np.ndarray:
    """The contract's equation at one point with a unit normal, in mpmath at 30 digits (R, G, B)."""
    import mpmath
    mpmath.mp.dps = 30
    material = {"ka": 0.2, "kd": 0.5, "ks": 0.5, "n": 100.0, **scene.get("material", {})}
    lights = scene.get("lights", {})
    points = lights.get("points", [{"position": [0.0, 0.0, 20.0]}])
    P, N, E = (mpmath.matrix([mpmath.mpf(c) for c in v]) for v in (point, normal, EYE))
    Ka, Kd, Ks = (_rgb(material[k]) for k in ("ka", "kd", "ks"))
    Ia = _rgb(lights.get("ia", 1.0))
    n = mpmath.mpf(material["n"])
    V = (E - P) / mpmath.norm(E - P)
    out = [Ka[c] * Ia[c] for c in range(3)]
    for light in points:
        Q = mpmath.matrix([mpmath.mpf(c) for c in light["position"]])
        d = Q - P
        # exactly: a light at the point contributes nothing, one behind or in the tangent plane nothing
        if all(x == 0 for x in d):
            continue
        L = d / mpmath.norm(d)
        NL = sum(N[i] * L[i] for i in range(3))
        if NL <= 0:
            continue
        R = 2 * NL * N - L
        RV = sum(R[i] * V[i] for i in range(3))
        spec = (RV ** n if n > 0 else 1) if RV > 0 else 0
        Ip = _rgb(light.get("ip", 1.0))
        for c in range(3):
            out[c] += Ip[c] * (Kd[c] * NL + Ks[c] * spec)
    return np.array([float(x) for x in out])


def at_infinity(degrees: float) -> Callable[[dict], np.ndarray]:
    """Ka Ia + Kd Ip cos: the face lit by a directional light ``degrees`` off its normal (no specular)."""
    def value(scene: dict) -> np.ndarray:
        kd, ip = scene.get("material", {}).get("kd", 0.5), scene["lights"]["points"][0].get("ip", 1.0)
        cos = math.cos(math.radians(degrees))
        return ambient(scene) + np.asarray(kd, dtype=float) * np.asarray(ip, dtype=float) * cos
    return value


def ambient(scene: dict) -> np.ndarray:
    """Ka Ia: what a frame lit by no light (behind every surface, Ip = 0) shows."""
    material, lights = {"ka": 0.2, **scene.get("material", {})}, scene.get("lights", {})
    return np.array([float(a * b) for a, b in zip(_rgb(material["ka"]), _rgb(lights.get("ia", 1.0)))])


@dataclass(frozen=True)
class Case:
    name: str
    build: Callable[[str], dict]  # the scene for a shading model
    what: str  # what the case is, for the table
    models: tuple[str, ...] = MODELS
    expected: Callable[[dict], np.ndarray] | None = None  # the one value of every covered pixel
    expected_models: tuple[str, ...] = ()  # the models the expected value holds for
    expected_extra: float = 0.0  # beyond ANALYTIC_*, from the case's own approximation
    refused: str | None = None  # a scene beyond the renderers: this part of the exit-2 message
    naive: bool = False  # the specular form matters: the table measures specular_eval = "naive" too
    size: int = SIZE  # odd: the centre pixel's centre is on the view axis (the seed's highlight peak)

    def scene(self, model: str) -> dict:
        scene = self.build(model)
        shading = {"model": model, **scene.get("shading", {})}
        return {"image": {"width": self.size, "height": self.size}, **scene, "shading": shading}


def _with(base: dict, **sections) -> Callable[[str], dict]:
    return lambda model: {**base, **sections}


def _zoom(n: float) -> Callable[[str], dict]:
    # the seed's scene zoomed onto its highlight: the peak R = V is on the view axis
    return lambda model: {"camera": {"fov": 0.016}, "material": {"n": n}}


def _vertex_light(model: str) -> dict:
    from phongref.cpu_ref.transforms import model_matrix
    M = model_matrix(phongref.load_scene({"model": TILTED_CUBE}).model)
    world = load_mesh("cube", None, "face").positions @ M[:3, :3].T + M[:3, 3]
    corner = world[np.argmax(world[:, 2])]
    return {"model": TILTED_CUBE, "lights": {"points": [{"position": [float(c) for c in corner]}]}}


def _limit(extra: int) -> Callable[[str], dict]:
    return lambda model: {"model": CUBE, "material": {"ks": 0.0},
                          "lights": {"points": cone(program_limit(model) + extra)}}


SEED = {}
COLOUR = {"material": {"ka": [0.1, 0.2, 0.3], "kd": [0.5, 0.3, 0.1], "ks": [0.2, 0.4, 0.6]},
          "lights": {"ia": [1.0, 0.5, 0.25], "points": [{"position": [3.0, 2.0, 10.0], "ip": [1e3, 1.0, 0.0]},
                                                        {"position": [-4.0, 1.0, 8.0], "ip": [0.0, 2.0, 1e-6]}]}}

CASES = [
    # the exponent, n = 1e-6 to 1e8
    Case("n_1e-6", _with({"model": CUBE}, material={"n": 1e-6}, lights={"points": [{"position": distant(0.0)}]}),
         "n = 1e-6, cube face lit along its normal from 1e20",
         expected=hand, expected_models=MODELS,
         # (R.V)^n with R = N: V.z is smallest at the face's corners, and Ks (1 - (R.V)^n) <= Ks n (-log V.z)
         expected_extra=0.5 * 1e-6 * -math.log((6 - HALF) / math.sqrt(2 * HALF**2 + (6 - HALF)**2))),
    Case("n_1", _with(SEED, material={"n": 1.0}), "n = 1, the seed's dodecahedron"),
    Case("n_1e4", _with(SEED, material={"n": 1e4}), "n = 1e4, the peak on the centre pixel", naive=True, size=PEAK),
    Case("n_1e6", _with(SEED, material={"n": 1e6}), "n = 1e6, the peak on the centre pixel", naive=True, size=PEAK),
    Case("n_1e8", _with(SEED, material={"n": 1e8}), "n = 1e8, the peak on the centre pixel", naive=True, size=PEAK),
    Case("zoom_n_1e4", _zoom(1e4), "zoomed highlight (fov 0.016 deg), n = 1e4", models=("phong",), naive=True),
    Case("zoom_n_1e6", _zoom(1e6), "zoomed highlight, n = 1e6", models=("phong",), naive=True),
    Case("zoom_n_1e8", _zoom(1e8), "zoomed highlight, n = 1e8", models=("phong",), naive=True),
    Case("zoom_blinn_n_1e8", lambda model: {**_zoom(1e8)(model), "shading": {"specular": "blinn"}},
         "zoomed highlight, Blinn (N.H)^n, n = 1e8", models=("phong",), naive=True),
    Case("n_1e39", _with(SEED, material={"n": 1e39}), "n = 1e39, finite in float64 only",
         refused="[material] n: expected at most 3.403e+38 (float32's largest), got 1e+39"),
    # where the light is
    Case("grazing", _with({"model": CUBE}, material={"ks": 0.0}, lights={"points": [{"position": distant(89.9)}]}),
         "light 89.9 deg off the face normal, from 1e20", expected=hand, expected_models=MODELS),
    Case("in_plane_near", _with({"model": CUBE}, lights={"points": [{"position": [3.0, 0.5, HALF]}]}),
         "light in the face's plane, 3 away", expected=hand, expected_models=MODELS),
    Case("in_plane_far", _with({"model": CUBE}, lights={"points": [{"position": [FAR, 0.0, HALF]}]}),
         "light in the face's plane, 1e20 away", expected=hand, expected_models=MODELS),
    Case("in_plane_n_1", _with({"model": CUBE}, material={"n": 1.0},
                               lights={"points": [{"position": [3.0, 0.5, HALF]}]}),
         "light in the face's plane, 3 away, n = 1", expected=hand, expected_models=MODELS),
    Case("off_plane_1e-9_n_1", _with({"model": CUBE}, material={"n": 1.0},
                                     lights={"points": [{"position": [3.0, 0.5, HALF + 1e-9]}]}),
         "light 1e-9 off the face's plane, 3 away, n = 1 (float32 cannot tell: unverifiable)", expected=hand,
         expected_models=("flat",)),
    Case("off_plane_1e-5_n_1", _with({"model": CUBE}, material={"n": 1.0},
                                     lights={"points": [{"position": [3.0, 0.5, HALF + 1e-5]}]}),
         "light 1e-5 off the face's plane, 3 away, n = 1 (lit)", expected=hand,
         expected_models=("flat",)),
    Case("off_plane_1e-9", _with({"model": CUBE}, lights={"points": [{"position": [0.0, 0.0, HALF + 1e-9]}]}),
         "light 1e-9 above the face centre (float32 cannot tell: unverifiable)", expected=hand, expected_models=("flat",)),
    Case("above_1e-6", _with({"model": CUBE}, lights={"points": [{"position": [0.0, 0.0, HALF + 1e-6]}]}),
         "light 1e-6 above the face centre (lit along the normal)",
         expected=hand, expected_models=("flat",)),
    Case("above_1e-5", _with({"model": CUBE}, lights={"points": [{"position": [0.0, 0.0, HALF + 1e-5]}]}),
         "light 1e-5 above the face centre (lit along the normal)", expected=hand,
         expected_models=("flat",)),
    Case("at_vertex", _vertex_light, "light on the tilted cube's nearest vertex",
         expected=ambient, expected_models=("gouraud", "flat")),
    Case("inside", _with(SEED, lights={"points": [{"position": [0.1, 0.2, -0.1]}]}),
         "light inside the dodecahedron", expected=ambient, expected_models=MODELS),
    Case("at_eye", _with({"model": CUBE}, lights={"points": [{"position": list(EYE)}]}),
         "light at the eye", expected=hand, expected_models=("flat",)),
    Case("far_1e20", _with({"model": CUBE}, material={"ks": 0.0}, lights={"points": [{"position": distant(30.0)}]}),
         "light 1e20 away, 30 deg off the normal: as at infinity", expected=at_infinity(30.0), expected_models=MODELS),
    Case("far_1e20_seed", _with(SEED, lights={"points": [{"position": distant(10.0, 40.0)}]}),
         "light 1e20 away, the dodecahedron"),
    Case("light_1e39", _with(SEED, lights={"points": [{"position": [0.0, 0.0, 1e39]}]}),
         "light at 1e39, finite in float64 only",
         refused="[lights.points[0]] position: expected at most 3.403e+38 (float32's largest), got 1e+39"),
    # the intensity, Ip = 0 to 1e6
    Case("ip_0", _with(SEED, lights={"points": [{"position": [0.0, 0.0, 20.0], "ip": 0.0}]}),
         "Ip = 0", expected=ambient, expected_models=MODELS),
    Case("ip_1e3", _with(SEED, lights={"points": [{"position": [0.0, 0.0, 20.0], "ip": 1e3}]}), "Ip = 1e3"),
    Case("ip_1e6", _with(SEED, lights={"points": [{"position": [0.0, 0.0, 20.0], "ip": 1e6}]}), "Ip = 1e6"),
    Case("ip_1e6_face", _with({"model": CUBE}, material={"ks": 0.0},
                              lights={"points": [{"position": distant(60.0), "ip": 1e6}]}),
         "Ip = 1e6 from 1e20, 60 deg off the normal", expected=hand, expected_models=MODELS),
    Case("ip_1e39", _with(SEED, lights={"points": [{"position": [0.0, 0.0, 20.0], "ip": 1e39}]}),
         "Ip = 1e39, finite in float64 only",
         refused="[lights.points[0]] ip: expected at most 3.403e+38 (float32's largest), got 1e+39"),
    # the light count
    Case("lights_16", _with(SEED, lights={"points": ring(16)}), "16 lights on a ring"),
    Case("lights_256", _with(SEED, lights={"points": ring(256)}), "256 lights on a ring"),
    Case("lights_256_face", _with({"model": CUBE}, material={"ks": 0.0}, lights={"points": cone(256)}),
         "256 lights from 1e20, 0 to 80 deg off the normal", expected=hand, expected_models=MODELS),
    Case("lights_max", _limit(0), "the program's maximum of lights from 1e20", expected=hand, expected_models=MODELS),
    Case("lights_max_plus_1", _limit(1), "one light above the program's maximum",
         refused="lights, more than the"),
    # colour triples
    Case("colour", _with(SEED, **COLOUR), "colour: Ip (1e3, 1, 0) and (0, 2, 1e-6), coloured material"),
    Case("colour_face", _with({"model": CUBE}, material={"ka": [0.1, 0.2, 0.3], "kd": [0.5, 0.3, 0.1], "ks": 0.0},
                              lights={"ia": [1.0, 0.5, 0.25],
                                      "points": [{"position": distant(45.0), "ip": [1e6, 1.0, 0.0]}]}),
         "colour: Ip (1e6, 1, 0) from 1e20, 45 deg", expected=hand, expected_models=MODELS),
]
BY_NAME = {case.name: case for case in CASES}
RENDERED = [(case.name, model) for case in CASES if case.refused is None for model in case.models]
REFUSED = [(case.name, model) for case in CASES if case.refused is not None for model in case.models]


@dataclass
class Measured:
    covered: int
    max_abs: float  # |GPU - CPU float64| over the pixels both cover, every channel
    bound: float  # check's rule at the worst CPU value: floor + scale + relative * max |CPU|
    passed: bool
    nonfinite: int  # NaN or Inf anywhere in either frame (RGBA or depth)
    coverage_mismatch: int
    off_edge_mismatch: int  # of them, pixels that are not edge pixels
    vs_expected: float | None  # max |CPU float64 - hand value| over covered pixels
    expected_tol: float | None
    # the per-pixel rule: GPU within max(1e-3, the reference's bound image) at every pixel both cover
    within_bound: bool = True
    unverifiable: int = 0  # pixels whose bound exceeds an 8-bit step (1/256) in some channel
    verdict: str = ""  # phongref.compare's (the API's reference frame carries no bound image)


def measure(case: Case, model: str, specular_eval: str = "stable") -> Measured:
    """Render the case on both renderers and hold them to check's rules (the CPU float64
    reference always in the stable form: the truth the naive GPU is measured against too)."""
    source = case.scene(model)
    reference = phongref.render(source, "cpu")
    gpu_source = {**source, "shading": {**source["shading"], "specular_eval": specular_eval}}
    gpu = phongref.render(gpu_source, "gpu")
    result = phongref.compare(gpu, reference, scene=phongref.load_scene(source))
    nonfinite = sum(int((~np.isfinite(x)).sum()) for im in (gpu, reference) for x in (im.rgba, im.depth))
    mismatch = gpu.coverage != reference.coverage
    cpu_rgb = reference.rgba[..., :3][reference.coverage].astype(np.float64)
    top = float(np.abs(cpu_rgb).max()) if cpu_rgb.size else 0.0
    vs_expected = tol = None
    if case.expected is not None and model in case.expected_models:
        value = case.expected(source)
        vs_expected = float(np.abs(cpu_rgb - value).max())
        tol = ANALYTIC_ABS + ANALYTIC_REL * float(np.abs(value).max()) + case.expected_extra
    within, unverifiable = _per_pixel(gpu, reference)
    # the largest allowance: the floor or, where larger, the bound image's largest value (the CPU render's own,
    # as check's), or the frame-level parts where there is none
    widest = result.bound_max.bound if result.per_pixel_bound and result.bound_max is not None \
        else result.scale_threshold + result.relative_threshold * top
    return Measured(int(reference.coverage.sum()), float(result.max_abs), max(result.threshold, widest), result.passed,
                    nonfinite, int(mismatch.sum()), int((mismatch & ~reference.edges).sum()), vs_expected, tol,
                    within, unverifiable, result.verdict)


def _per_pixel(gpu, reference) -> tuple[bool, int]:
    """(GPU within max(1e-3, the CPU reference's bound image (``reference.bound``)) wherever both
    cover, the count of pixels whose bound is above 1/256 in some channel)."""
    both = gpu.coverage & reference.coverage
    diff = np.abs(gpu.rgba[..., :3].astype(np.float64) - reference.rgba[..., :3].astype(np.float64))[both]
    bound = reference.bound[both]
    return bool(np.all(diff <= np.maximum(1e-3, bound))), int(np.count_nonzero((reference.bound > 1 / 256).any(axis=-1)))


def refusal(case: Case, model: str, folder) -> dict:
    """Run ``phongref render`` on the case's scene file with each backend: per backend the exit
    code, stderr, whether an output file was left and how many programs were compiled."""
    import contextlib
    import io

    from phongref.cli import main
    from phongref.gpu import programs
    from phongref.seed.suite import to_toml

    path = folder / f"{case.name}.{model}.toml"
    path.write_text(to_toml(case.scene(model)))
    compile_program, compiled = programs.compile_program, []

    def counting(*args, **kwargs):
        compiled.append(args)
        return compile_program(*args, **kwargs)

    runs = {}
    programs.compile_program = counting
    try:
        for backend in ("gpu", "cpu"):
            out, err, before = folder / f"{case.name}.{model}.{backend}.exr", io.StringIO(), len(compiled)
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(["render", str(path), "--backend", backend, "-o", str(out)])
            runs[backend] = {"code": code, "err": err.getvalue(), "written": out.exists(),
                             "compiled": len(compiled) - before}
    finally:
        programs.compile_program = compile_program
    return runs
