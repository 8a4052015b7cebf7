"""The lighting equation at the extremes, on both renderers: the stable specular form,
light vectors at any distance, and the defined values of the undefined cases."""

import numpy as np
import pytest

import phongref
from phongref.cpu_ref.lighting import TINY, LightingUniforms, _log1m, intensity, interpolated_normal
from phongref.cpu_ref.rounding import specular_bound
from phongref.cpu_ref.scene import Lights, Material, PointLight, Scene, Shading
from phongref.gpu.programs import scene_defines
from tolerances import (AMBIENT_ONLY_TOL, DIFFUSE_F32_TOL, EXACT_TOL, FAR_LIGHT_TOL, FLOAT32_TOL,
                        LIGHT_BEYOND_TINY_TOL, NAIVE_F64_PER_N, OUTPUT_STEP_TOL, POINT_F32_TOL)

UP = np.array([[0.0, 0.0, 1.0]])
ORIGIN = np.array([[0.0, 0.0, 0.0]])
KS_IP = 0.5  # the seed's Ks with Ip = 1


def uniforms(lights, eye=(0.0, 0.0, 5.0), specular="phong", specular_eval="stable", n=10.0):
    scene = Scene(material=Material(n=n), lights=Lights(points=tuple(PointLight(position=p) for p in lights)),
                  shading=Shading(specular=specular, specular_eval=specular_eval))
    return LightingUniforms.from_scene(scene, np.array(eye))


def zoomed_highlight(n, specular_eval, size=64, specular="phong"):
    """The seed's scene zoomed onto its highlight: the peak (R = V, H = N) is on the view axis."""
    return {"image": {"width": size, "height": size}, "camera": {"fov": 0.016}, "material": {"n": n},
            "shading": {"specular_eval": specular_eval, "specular": specular}}


def worst(image, reference):
    rgb = image.rgba[..., :3][reference.coverage].astype(np.float64)
    assert np.isfinite(rgb).all()
    return float(np.abs(rgb - reference.rgba[..., :3][reference.coverage]).max())


# --- the stable specular form ------------------------------------------------------------

@pytest.mark.parametrize("ft", [np.float32, np.float64])
def test_log1m_is_log1p_of_minus_d_to_a_few_ulp(ft):
    d = np.concatenate([np.geomspace(1e-30, 0.999, 2000), [0.0, 0.25, 0.2499999, 0.5]]).astype(ft)
    got = np.array([_log1m(x, ft) for x in d], dtype=np.float64)
    exact = np.log1p(-d.astype(np.float64))
    rel = np.abs(got - exact) / np.maximum(np.abs(exact), np.finfo(np.float64).tiny)
    eps = np.finfo(ft).eps / 2
    # the 8 ULP the bound assumes, plus the series' truncation (< z^16 / 17 < 2e-15 at z = 1/7)
    assert rel.max() <= 8 * eps + 2e-15, rel.max() / eps


def test_stable_and_naive_forms_agree_in_float64_and_with_mpmath():
    import mpmath
    mpmath.mp.dps = 50
    # 45 degrees off in x-z: R.V = cos(a) for a small angle a between R and V
    for n in (1e4, 1e6, 1e8):
        a = 1.0 / np.sqrt(n)  # mid-highlight: (R.V)^n ~ e^-1/2
        eye = (5.0 * np.sin(a), 0.0, 5.0 * np.cos(a))
        exact = 0.2 + 0.5 + 0.5 * float(mpmath.cos(mpmath.asin(mpmath.mpf(eye[0]) / 5)) ** n)
        for ev in ("stable", "naive"):
            got = intensity(ORIGIN, UP, uniforms([(0.0, 0.0, 3.0)], eye=eye, specular_eval=ev, n=n))[0, 0]
            assert got == pytest.approx(exact, abs=EXACT_TOL if ev == "stable" else n * NAIVE_F64_PER_N)


@pytest.mark.parametrize("specular", ["phong", "blinn"])
@pytest.mark.parametrize("n", [1e4, 1e6, 1e8])
def test_stable_specular_stays_within_the_derived_bound_on_the_zoomed_highlight(n, specular, gl_context):
    scene = zoomed_highlight(n, "stable", specular=specular)
    reference = phongref.render(scene, "cpu")
    bound = KS_IP * specular_bound(n) + DIFFUSE_F32_TOL
    assert worst(phongref.render(scene, "gpu"), reference) <= bound
    assert worst(phongref.render(scene, "cpu", precision="float32"), reference) <= bound


@pytest.mark.parametrize("n", [1e6, 1e8])
def test_naive_specular_breaks_the_bound_on_the_zoomed_highlight(n, gl_context):
    # must fail: the seed's pow(R.V, n) turns one float32 step of R.V into a factor exp(n u)
    reference = phongref.render(zoomed_highlight(n, "stable"), "cpu")
    bound = KS_IP * specular_bound(n) + DIFFUSE_F32_TOL
    assert worst(phongref.render(zoomed_highlight(n, "naive"), "gpu"), reference) > 10 * bound
    assert worst(phongref.render(zoomed_highlight(n, "naive"), "cpu", precision="float32"), reference) > 10 * bound
    # while the naive form is right in float64
    assert worst(phongref.render(zoomed_highlight(n, "naive"), "cpu"), reference) <= OUTPUT_STEP_TOL


def _around_the_highlight(n, eye, light, count, rng):
    """float32 points and unit normals with R within a few 1/sqrt(n) of V: where the
    specular factor is most sensitive to rounding (t = n d near 1/2)."""
    P = rng.uniform(-1, 1, size=(count, 3))
    L = light - P
    V = eye - P
    H = L / np.linalg.norm(L, axis=1, keepdims=True) + V / np.linalg.norm(V, axis=1, keepdims=True)
    N = H / np.linalg.norm(H, axis=1, keepdims=True) + rng.normal(size=(count, 3)) / np.sqrt(n)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return P.astype(np.float32), N.astype(np.float32)


@pytest.mark.parametrize("n", [1.0, 1e2, 1e4, 1e6, 1e8])
def test_the_float32_specular_factor_stays_within_the_counted_ulps_around_any_highlight(n):
    """The bound counts 16 u per component of R - V from the GLSL precision rules;
    here the CPU's float32 kernel is held to it against float64 on the same float32
    inputs over 20000 random geometries near the highlight, eye and light 3 to 100
    away in random directions (measured worst: see the README's "Numerical stability")."""
    rng = np.random.default_rng(int(np.log10(n)))
    worst_seen = 0.0
    for _ in range(10):
        eye, light = (rng.normal(size=3) * rng.uniform(3, 100) for _ in range(2))
        eye, light = (np.float32(x).astype(np.float64) for x in (eye, light))
        P, N = _around_the_highlight(n, eye, light, 2000, rng)
        u = LightingUniforms(eye, light[None], np.ones((1, 3)), *(np.zeros(3),) * 3, np.ones(3), n, channels=1)
        got = intensity(P, N, u)[:, 0].astype(np.float64)
        exact = intensity(P.astype(np.float64), N.astype(np.float64), u)[:, 0]
        assert np.isfinite(got).all() and exact.max() > 0.5  # the highlight's peak was sampled
        worst_seen = max(worst_seen, float(np.abs(got - exact).max()))
    assert worst_seen <= specular_bound(n)
    print(f"n = {n:g}: worst {worst_seen:.2e}, bound {specular_bound(n):.2e}, ratio {worst_seen / specular_bound(n):.2f}")


def test_specular_eval_key_selects_the_glsl_define_and_defaults_to_stable():
    default = phongref.load_scene({})
    naive = phongref.load_scene({"shading": {"specular_eval": "naive"}})
    assert default.shading.specular_eval == "stable"
    assert "SPECULAR_NAIVE" not in dict(scene_defines(default))
    assert dict(scene_defines(naive))["SPECULAR_NAIVE"] == "1"


def test_specular_eval_option_overrides_the_scene(tmp_path):
    from phongref.cli import apply_overrides, build_parser
    scene = tmp_path / "s.toml"
    scene.write_text('[shading]\nspecular_eval = "stable"\n')
    args = build_parser().parse_args(["render", str(scene), "--specular-eval", "naive", "-o", str(tmp_path / "o.exr")])
    assert apply_overrides(phongref.load_scene(scene), args).shading.specular_eval == "naive"


# --- light vectors at any distance ------------------------------------------------------

@pytest.mark.parametrize("ft", [np.float32, np.float64])
def test_a_light_at_1e20_gives_the_direction_of_its_position(ft):
    # (3e19, 0, 1e20) - P: squared, 1e40 overflows float32; scaled first, L = (0.3, 0, 1) / |.|
    u = uniforms([(3e19, 0.0, 1e20)], n=1.0)
    L = np.array([0.3, 0.0, 1.0]) / np.sqrt(1.09)
    R = 2 * L[2] * np.array([0.0, 0.0, 1.0]) - L
    V = np.array([0.1, -0.2, 5.0]) / np.linalg.norm([0.1, -0.2, 5.0])
    hand = 0.2 + 0.5 * L[2] + 0.5 * (R @ V)
    got = intensity(np.array([[-0.1, 0.2, 0.0]], dtype=ft), UP.astype(ft), u)[0, 0]
    assert got == pytest.approx(hand, abs=EXACT_TOL if ft is np.float64 else POINT_F32_TOL)


@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
def test_a_light_at_1e20_renders_as_a_light_at_infinity_on_both_renderers(model, gl_context):
    scene = {"image": {"width": 48, "height": 48}, "model": {"mesh": "cube", "normals": "face", "rotate": [20.0, 30.0, 0.0]},
             "material": {"n": 10.0}, "shading": {"model": model}}
    far = dict(scene, lights={"points": [{"position": [1e19, 2e19, 1e20]}]})
    nearer = dict(scene, lights={"points": [{"position": [1e7, 2e7, 1e8]}]})  # same direction, |P|/1e8 away
    reference = phongref.render(far, "cpu")
    assert worst(phongref.render(nearer, "cpu"), reference) <= FAR_LIGHT_TOL
    assert worst(phongref.render(far, "gpu"), reference) <= FLOAT32_TOL
    assert worst(phongref.render(far, "cpu", precision="float32"), reference) <= FLOAT32_TOL


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
def test_a_light_1e_6_off_a_face_centre_lights_it_along_the_normal(backend, gl_context):
    # flat: the cube's +z face, centre (0, 0, 1), normal +z; the light 1e-6 above it: N.L = 1, R = V = +z,
    # I = Ka + Kd + Ks = 1.2; no other face is visible
    scene = {"image": {"width": 32, "height": 32}, "model": {"mesh": "cube", "normals": "face"},
             "lights": {"points": [{"position": [0.0, 0.0, 1.000001]}]}, "shading": {"model": "flat"}}
    image = phongref.render(scene, backend)
    covered = image.rgba[..., :3][image.coverage]
    assert covered.size and np.abs(covered - 1.2).max() <= OUTPUT_STEP_TOL


# --- the undefined cases, defined --------------------------------------------------------

@pytest.mark.parametrize("ft", [np.float32, np.float64])
def test_a_light_at_the_shaded_point_contributes_nothing(ft):
    P = np.array([[0.25, -0.5, 1.0]], dtype=ft)
    at = uniforms([tuple(float(c) for c in P[0])])
    assert intensity(P, UP.astype(ft), at)[0, 0] == pytest.approx(0.2, abs=EXACT_TOL)


def test_a_light_within_its_precisions_band_of_the_point_contributes_nothing_and_one_beyond_does():
    # the rule: |light - P| <= BAND (four unit roundoffs of the precision) times |light| + |P|
    # counts as at the point: 2 TINY here in float32, 2^-50 in float64, so a light 1.5 TINY
    # away is at the point in float32 and lit in float64, as each precision resolves it
    P = np.array([[0.0, 0.0, 1.0]])
    near = uniforms([(0.0, 0.0, 1.0 + 1.5 * TINY)], eye=(0.0, 0.0, 5.0))
    beyond = uniforms([(0.0, 0.0, 1.0 + 4 * TINY)], eye=(0.0, 0.0, 5.0))
    assert intensity(P.astype(np.float32), UP.astype(np.float32), near)[0, 0] == pytest.approx(0.2, abs=EXACT_TOL)
    assert intensity(P, UP, near)[0, 0] == pytest.approx(1.2, abs=LIGHT_BEYOND_TINY_TOL)
    assert intensity(P.astype(np.float32), UP.astype(np.float32), beyond)[0, 0] == pytest.approx(1.2, abs=1e-6)
    assert intensity(P, UP, beyond)[0, 0] == pytest.approx(1.2, abs=LIGHT_BEYOND_TINY_TOL)
    # float64 at its own band: 1.5 of it is at the point, 4 of it lit
    band = 2.0 ** -51 * 2
    assert intensity(P, UP, uniforms([(0.0, 0.0, 1.0 + 0.5 * band)], eye=(0.0, 0.0, 5.0)))[0, 0] == \
        pytest.approx(0.2, abs=EXACT_TOL)


@pytest.mark.parametrize("normals", ["face", "averaged"])
def test_a_light_on_a_visible_vertex_gives_the_same_gouraud_image_on_both_renderers(normals, gl_context):
    # the light sits exactly on the rotated cube's nearest corner: that vertex gets ambient only on
    # both (before, the GPU's float32 light - P was rounding noise and lit it from a random direction)
    from phongref.cpu_ref.mesh import load_mesh
    from phongref.cpu_ref.transforms import model_matrix
    scene = phongref.load_scene({"image": {"width": 48, "height": 48}, "shading": {"model": "gouraud"},
                                 "model": {"mesh": "cube", "normals": normals, "rotate": [20.0, 30.0, 0.0]}})
    M = model_matrix(scene.model)
    world = load_mesh("cube", None, normals).positions @ M[:3, :3].T + M[:3, 3]
    corner = world[np.argmax(world[:, 2])]
    lit = scene.with_overrides(lights={"points": (PointLight(position=tuple(float(c) for c in corner)),)})
    reference = phongref.render(lit, "cpu")
    assert worst(phongref.render(lit, "gpu"), reference) <= FLOAT32_TOL
    # every other vertex sees the light at N.L <= 0 (a convex mesh): the frame is ambient
    assert np.abs(reference.rgba[..., :3][reference.coverage] - 0.2).max() <= AMBIENT_ONLY_TOL


def test_the_eye_at_the_shaded_point_gives_no_specular():
    P = np.array([[0.0, 0.0, 5.0]])
    assert intensity(P, UP, uniforms([(0.0, 0.0, 9.0)], eye=(0.0, 0.0, 5.0)))[0, 0] == pytest.approx(0.7, abs=EXACT_TOL)


@pytest.mark.parametrize("specular", ["phong", "blinn"])
@pytest.mark.parametrize("specular_eval", ["stable", "naive"])
def test_exponent_zero_is_the_limit_one_where_r_dot_v_is_positive_and_zero_where_clamped(specular, specular_eval):
    facing = uniforms([(0.0, 0.0, 3.0)], n=0.0, specular=specular, specular_eval=specular_eval)
    assert intensity(ORIGIN, UP, facing)[0, 0] == pytest.approx(0.2 + 0.5 + 0.5, abs=EXACT_TOL)
    # grazing light and the eye on the other side: R.V < 0 (N.H < 0 for Blinn needs L + V below the plane)
    away = uniforms([(3.0, 0.0, 0.3)], eye=(5.0, 0.0, 0.5), n=0.0, specular=specular, specular_eval=specular_eval)
    c = 0.3 / np.hypot(3.0, 0.3)
    expected = 0.2 + 0.5 * c + (0.0 if specular == "phong" else 0.5)  # H is near N for Blinn: (N.H)^0 = 1
    assert intensity(ORIGIN, UP, away)[0, 0] == pytest.approx(expected, abs=EXACT_TOL)


def test_exponent_zero_renders_alike_on_both_renderers(gl_context):
    scene = {"image": {"width": 32, "height": 32}, "material": {"n": 0.0}}
    reference = phongref.render(scene, "cpu")
    assert worst(phongref.render(scene, "gpu"), reference) <= FLOAT32_TOL


def test_cancelling_normals_become_zero_and_short_ones_unit():
    v = np.array([[0.0, 0.0, 0.0], [1e-8, -1e-8, 0.0], [0.5 * TINY, 0.0, 0.0], [4 * TINY, 0.0, 0.0], [0.0, 0.3, 0.4]])
    assert interpolated_normal(v).tolist() == [[0.0, 0.0, 0.0]] * 3 + [[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]]
    # a zero normal: no diffuse and no specular
    assert intensity(ORIGIN, np.zeros((1, 3)), uniforms([(0.0, 0.0, 3.0)]))[0, 0] == pytest.approx(0.2, abs=EXACT_TOL)


def test_normals_that_cancel_in_the_interpolation_give_ambient_on_both_renderers(gl_context):
    # a quad facing the eye whose left corners' normals are the opposites of its right corners':
    # on the middle column (odd width: pixel centres at x = 0) the interpolated normal cancels
    n = np.array([0.6, 0.0, 0.8])
    mesh = phongref.mesh_from_arrays([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2, 3]],
                                     normals=[n, -n, -n, n])
    scene = phongref.load_scene({"image": {"width": 33, "height": 33}, "shading": {"cull": False}})
    reference = phongref.render(scene, "cpu", mesh=mesh)
    gpu = phongref.render(scene, "gpu", mesh=mesh)
    middle = reference.coverage[:, 16]
    assert middle.sum() > 10
    for image in (reference, gpu):
        assert np.abs(image.rgba[:, 16, :3][middle] - 0.2).max() <= AMBIENT_ONLY_TOL
    assert worst(gpu, reference) <= FLOAT32_TOL


def test_a_value_finite_in_float64_but_not_float32_is_refused_with_exit_2(tmp_path, capsys):
    from phongref.cli import main
    scene = tmp_path / "huge.toml"
    scene.write_text("[material]\nn = 1e39\n")
    code = main(["render", str(scene), "--backend", "cpu", "-o", str(tmp_path / "o.exr")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"{scene}: [material] n: expected at most 3.403e+38 (float32's largest), got 1e+39" in err
    assert not (tmp_path / "o.exr").exists()
    # must pass: the largest float32 is accepted
    scene.write_text("[material]\nn = 3.4e38\n")
    assert phongref.load_scene(scene).material.n == 3.4e38


# --- only what the scene uses ------------------------------------------------------------

def _with_exponent(prepared, n):
    import dataclasses
    models = tuple(dataclasses.replace(m, lighting=dataclasses.replace(m.lighting, u_n=n)) for m in prepared.models)
    return dataclasses.replace(prepared, models=models)


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
@pytest.mark.parametrize("specular", ["phong", "blinn"])
def test_a_zero_specular_coefficient_skips_the_specular_term(backend, specular, gl_context):
    """With Ks = 0 the power is not evaluated at all: an exponent of NaN, which
    poisons any evaluated 0 * (R.V)^n, leaves the image finite and equal to the
    Ks = 0 image; with Ks > 0 the same NaN shows, so the test can tell."""
    from phongref.cpu_ref.pipeline import prepare
    from phongref.cpu_ref.pipeline import render as render_cpu
    from phongref.gpu.render import render as render_gpu
    draw = (lambda p: render_gpu(p, gl_context)) if backend == "gpu" else render_cpu
    matte = phongref.load_scene({"image": {"width": 32, "height": 32}, "material": {"ks": 0.0},
                                 "shading": {"specular": specular}})
    assert ("NO_SPECULAR", "1") in scene_defines(matte)
    plain = draw(prepare(matte))
    poisoned = draw(_with_exponent(prepare(matte), float("nan")))
    assert plain.covered.any() and np.array_equal(poisoned.rgb, plain.rgb)
    glossy = matte.with_overrides(material={"ks": 0.5})
    assert ("NO_SPECULAR", "1") not in scene_defines(glossy)
    assert np.isnan(draw(_with_exponent(prepare(glossy), float("nan"))).rgb).any()


def test_no_specular_is_defined_only_when_every_models_ks_is_zero():
    both = phongref.load_scene({"models": [{"mesh": "cube", "material": {"ks": 0.0}},
                                           {"mesh": "cube", "material": {"ks": [0.0, 0.0, 0.1]}}]})
    assert ("NO_SPECULAR", "1") not in scene_defines(both)
    none = phongref.load_scene({"material": {"ks": [0.0, 0.0, 0.0]}})
    assert ("NO_SPECULAR", "1") in scene_defines(none)
