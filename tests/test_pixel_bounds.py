"""The CPU reference's per-pixel float32 bound image (``frame.bound``, cpu_ref/rounding.py).

It must hold: at every pixel and channel the bound is at least the error of a float32
render (the CPU reference at ``precision = "float32"``, a conformant float32 renderer that
rounds every operation correctly, and llvmpipe's GPU frame), on the demos and the extreme
lighting scenes.  It must not be loose for what a pixel does not have: a light that lights
no pixel widens nothing, a light bright in red widens red only where it lights, a sharp
exponent widens only where the specular is visible.  And it must be wide where float32
truly cannot tell: a model far from the origin lit from close by, a light within float32's
rounding of the tangent plane (issue 17, items 7 and 8).
"""

from __future__ import annotations

import numpy as np
import pytest

import phongref
from phongref.cpu_ref import pipeline, rounding
from phongref.cpu_ref.lighting import LightingUniforms, intensity, intensity_and_bound
from phongref.seed.demos import DEMOS
from study.extremes import lighting as extremes

SIZE = 48
MODELS = ("phong", "gouraud", "flat")
EDGE_MARGIN = 4 / 256  # check's edge margin at 8 sub-pixel bits: triangles may swap there
UNVERIFIABLE = 1 / 256  # an 8-bit step: a bound above it proves nothing at that pixel
SEED = {"image": {"width": SIZE, "height": SIZE}, "material": {"ka": 0.2, "kd": 0.5, "ks": 0.5, "n": 100.0}}


def render_pair(scene):
    """(float64 frame with its bound, float32 frame, the pixels both cover away from edges)."""
    prepared = pipeline.prepare(scene if isinstance(scene, phongref.Scene) else phongref.load_scene(scene))
    f64, geometry = pipeline.render_with_geometry(prepared, bound=True)
    f32 = pipeline.render(prepared, pipeline.CpuOptions(precision="float32"))
    H, W = f64.alpha.shape
    inside = f64.covered & f32.covered & ~geometry.edge_pixels(H, W, EDGE_MARGIN)
    return f64, f32, inside


def ratios(f64, other, inside) -> np.ndarray:
    """|other - float64| / bound per pixel and channel where both cover (inf: error, no bound)."""
    error = np.abs(np.asarray(other.rgb, np.float64) - f64.rgb)[inside]
    bound = f64.bound[inside]
    return np.where(bound > 0, error / np.maximum(bound, 1e-300), np.where(error > 0, np.inf, 0.0))


SCENES = ([(f"demo_{d.label}-{m}", (lambda d=d, m=m: d.scene(m, (SIZE, SIZE)))) for d in DEMOS for m in MODELS]
          + [(f"{name}-{m}", (lambda name=name, m=m: phongref.load_scene(extremes.BY_NAME[name].scene(m))))
             for name, m in extremes.RENDERED])


@pytest.mark.parametrize("name,build", SCENES, ids=[name for name, _ in SCENES])
def test_the_bound_covers_a_float32_render_at_every_pixel_and_channel(name, build):
    f64, f32, inside = render_pair(build())
    assert f64.bound.shape == f64.rgb.shape and f64.bound.dtype == np.float64
    assert np.all(f64.bound >= 0) and np.all(f64.bound[~f64.covered] == 0)
    r = ratios(f64, f32, inside)
    assert r.size == 0 or r.max() <= 1.0, (name, float(r.max()))


def test_the_bound_is_not_absurdly_loose_on_the_demos():
    # measured over the 24 demo renders (8 demos x phong, gouraud, flat at 48x48): error / bound
    # median 0.011, 99th percentile 0.038, max 0.069 (the float32 CPU as the GPU)
    r = np.concatenate([ratios(*render_pair(d.scene(m, (SIZE, SIZE)))).ravel() for d in DEMOS for m in MODELS])
    print(f"demos: error / bound median {np.median(r):.3g}, p99 {np.percentile(r, 99):.3g}, max {r.max():.3g}")
    assert r.max() <= 1.0
    assert np.median(r) > 1e-3 and np.percentile(r, 99) > 1e-2


@pytest.mark.parametrize("model", MODELS)
def test_the_bound_covers_llvmpipes_gpu_frame(model, gl_context):
    from phongref.gpu import render as gpu_render
    for demo in (DEMOS[1], DEMOS[5]):
        prepared = pipeline.prepare(demo.scene(model, (SIZE, SIZE)))
        f64, geometry = pipeline.render_with_geometry(prepared, bound=True)
        gpu = gpu_render.render(prepared, gl_context)
        inside = f64.covered & gpu.covered & ~geometry.edge_pixels(SIZE, SIZE, EDGE_MARGIN)
        assert ratios(f64, gpu, inside).max() <= 1.0


def test_a_light_behind_the_model_widens_nothing():
    front = {**SEED, "lights": {"points": [{"position": [0.0, 0.0, 2.0]}]}}
    both = {**SEED, "lights": {"points": [{"position": [0.0, 0.0, 2.0]}, {"position": [0.0, 0.0, -20.0], "ip": 1000.0}]}}
    for model in MODELS:
        a, _, _ = render_pair({**front, "shading": {"model": model}})
        b, _, _ = render_pair({**both, "shading": {"model": model}})
        assert np.array_equal(a.rgb, b.rgb)  # it lights no visible pixel
        assert np.array_equal(a.bound, b.bound)


@pytest.mark.parametrize("model", MODELS)
def test_a_light_bright_in_red_widens_red_only_where_it_lights(model):
    def scene(ip, first=True, ka=0.2):
        points = ([{"position": [0.0, 0.0, 2.0]}] if first else []) + [{"position": [20.0, 0.0, 0.0], "ip": ip}]
        return {**SEED, "material": {**SEED["material"], "ka": ka}, "shading": {"model": model},
                "lights": {"points": points}}
    white, _, _ = render_pair(scene([1.0, 1.0, 1.0]))
    red, _, _ = render_pair(scene([1000.0, 1.0, 1.0]))
    alone, _, _ = render_pair(scene([1.0, 1.0, 1.0], first=False, ka=0.0))
    contributes = alone.bound[..., 0] > 0  # the side light, lit or undecided there (no ambient: 0 elsewhere)
    assert np.array_equal(white.bound[..., 1:], red.bound[..., 1:])  # green and blue as with Ip 1
    widened = red.bound[..., 0] > white.bound[..., 0]
    assert widened.any() and not np.any(widened & ~contributes)
    assert contributes.sum() < white.covered.sum()  # it lights part of the model only


@pytest.mark.parametrize("specular_eval", ["stable", "naive"])
def test_a_sharp_exponent_widens_only_where_the_specular_is_visible(specular_eval):
    def scene(n, ks=0.5):
        # an odd size: the centre pixel is on the view axis, the highlight's peak
        return {**SEED, "image": {"width": 49, "height": 49}, "material": {**SEED["material"], "n": n, "ks": ks},
                "shading": {"specular_eval": specular_eval}, "lights": {"points": [{"position": [0.0, 0.0, 2.0]}]}}
    sharp, _, inside = render_pair(scene(1e4))
    diffuse, _, _ = render_pair(scene(1e4, ks=0.0))
    specular = (sharp.rgb - diffuse.rgb)[..., 0]  # Ks Ip (R.V)^n
    # at the pixel or a neighbour: the window-position term takes the value's gradient from them
    near = lambda mask: mask | np.roll(mask, 1, 0) | np.roll(mask, -1, 0) | np.roll(mask, 1, 1) | np.roll(mask, -1, 1)  # noqa: E731
    widened = (sharp.bound - diffuse.bound)[..., 0] > 1e-6
    assert widened.any() and not np.any(widened & ~near(specular >= 1e-7))
    # ambient and diffuse are not amplified: where the specular is invisible the bound is theirs
    dark = sharp.covered & ~near(specular >= 1e-30)
    assert dark.any() and np.allclose(sharp.bound[dark], diffuse.bound[dark], rtol=1e-6, atol=1e-12)
    if specular_eval == "naive":  # the power's amplification where it shows: n e s^(n-1)
        assert sharp.bound[..., 0].max() > 1e-3 > diffuse.bound[..., 0].max()


@pytest.mark.parametrize("model", MODELS)
def test_a_model_far_from_the_origin_lit_from_close_by_gets_the_rounding_of_its_position(model, gl_context):
    # issue 17 item 7: the cube's +z face 300 units from the origin, a light 0.05 above its centre;
    # P's float32 rounding (3e-5) over |light - P| = 0.05 turns L by 1e-3, which the frame-level
    # bound missed (the correct GPU failed there)
    from phongref.gpu import render as gpu_render
    t = [200.0, 150.0, 150.0]
    centre = [t[0], t[1], t[2] + extremes.HALF]
    scene = {"image": {"width": SIZE, "height": SIZE}, "shading": {"model": model},
             "model": {**extremes.CUBE, "translate": t}, "material": {"n": 100.0},
             "camera": {"vrp": centre, "vpn": [0.0, 0.0, -1.0], "cop": 3.0},
             "lights": {"points": [{"position": [centre[0] + 0.2, centre[1], centre[2] + 0.05]}]}}
    f64, f32, inside = render_pair(scene)
    assert inside.sum() > 100
    assert ratios(f64, f32, inside).max() <= 1.0
    prepared = pipeline.prepare(phongref.load_scene(scene))
    gpu = gpu_render.render(prepared, gl_context)
    both = f64.covered & gpu.covered & ~pipeline.render_with_geometry(prepared)[1].edge_pixels(SIZE, SIZE, EDGE_MARGIN)
    error = np.abs(np.asarray(gpu.rgb, np.float64) - f64.rgb)[both]
    assert np.all(error <= 1e-3 + f64.bound[both])
    # wide where the light is close, not everywhere: P's magnitude counts over |light - P|
    assert f64.bound[inside].max() > 1e-5


# --- a light near the tangent plane or the point (issue 17 item 8), against mpmath -----------

GRAZING_EYE = {"vrp": [0.0, 0.0, extremes.HALF], "vpn": [1.0, 0.0, -0.2]}  # the specular shows


def grazing(offset: float, model: str = "flat") -> dict:
    """The cube's +z face seen from low on the -x side, a light 3 away on +x, ``offset`` above
    its plane: R nearly mirrors L into the eye, so the light's specular is most of the value."""
    return {"image": {"width": 49, "height": 49}, "model": extremes.CUBE, "material": {"n": 1.0},
            "shading": {"model": model}, "camera": GRAZING_EYE,
            "lights": {"points": [{"position": [3.0, 0.0, extremes.HALF + offset]}]}}


def exact(source: dict, monkeypatch) -> np.ndarray:
    """The equation at the face centre in mpmath (the study's ``hand``), from the scene's eye."""
    eye = pipeline.prepare(phongref.load_scene(source)).transforms.eye
    monkeypatch.setattr(extremes, "EYE", tuple(float(c) for c in eye))
    return extremes.hand(source)


def test_a_light_2e_6_off_the_plane_is_lit_on_both_renderers(monkeypatch, gl_context):
    # float32 resolves it: the old TINY band (5.5e-6 here) put it in the plane, 0.2 on both
    from phongref.gpu import render as gpu_render
    source = grazing(2e-6)
    value = exact(source, monkeypatch)
    assert value[0] == pytest.approx(0.690290743, abs=1e-8)  # mpmath: 0.2 ambient + most of the specular
    prepared = pipeline.prepare(phongref.load_scene(source))
    f64 = pipeline.render_with_geometry(prepared, bound=True)[0]
    f32 = pipeline.render(prepared, pipeline.CpuOptions(precision="float32"))
    gpu = gpu_render.render(prepared, gl_context)
    c = 24
    assert np.allclose(f64.rgb[c, c], value, rtol=extremes.ANALYTIC_REL, atol=extremes.ANALYTIC_ABS)
    assert np.allclose(f32.rgb[c, c], value, atol=1e-6) and np.allclose(gpu.rgb[c, c], value, atol=1e-6)


def test_a_light_1e_6_above_the_face_centre_is_lit_on_both_renderers(gl_context):
    # 1.2 = Ka + Kd + Ks, the light along the normal: the old band (1.3e-6 here) made it 0.2
    from phongref.gpu import render as gpu_render
    source = {"image": {"width": 49, "height": 49}, "model": extremes.CUBE, "shading": {"model": "flat"},
              "lights": {"points": [{"position": [0.0, 0.0, extremes.HALF + 1e-6]}]}}
    assert extremes.hand(source)[0] == pytest.approx(1.2, abs=1e-9)
    prepared = pipeline.prepare(phongref.load_scene(source))
    f64 = pipeline.render_with_geometry(prepared, bound=True)[0]
    f32 = pipeline.render(prepared, pipeline.CpuOptions(precision="float32"))
    gpu = gpu_render.render(prepared, gl_context)
    for frame in (f64, f32, gpu):
        assert np.allclose(np.asarray(frame.rgb)[f64.covered], 1.2, atol=1e-6)


def test_a_light_float32_cannot_place_gets_the_exact_value_and_an_unverifiable_bound(monkeypatch, gl_context):
    # 1e-9 off the plane: float32 (both of its renderers) puts it in the plane, 0.2; the float64
    # reference gives mpmath's value, and its bound spans the difference: unverifiable, not passed
    from phongref.gpu import render as gpu_render
    source = grazing(1e-9)
    value = exact(source, monkeypatch)
    prepared = pipeline.prepare(phongref.load_scene(source))
    f64 = pipeline.render_with_geometry(prepared, bound=True)[0]
    f32 = pipeline.render(prepared, pipeline.CpuOptions(precision="float32"))
    gpu = gpu_render.render(prepared, gl_context)
    c = 24
    assert np.allclose(f64.rgb[c, c], value, rtol=extremes.ANALYTIC_REL, atol=extremes.ANALYTIC_ABS)
    assert value[0] > 0.6
    for frame in (f32, gpu):
        error = np.abs(np.asarray(frame.rgb[c, c], np.float64) - f64.rgb[c, c])
        assert np.all(error > 0.4) and np.all(error <= f64.bound[c, c])
    assert np.all(f64.bound[c, c] > UNVERIFIABLE)


@pytest.mark.parametrize("ft", [np.float32, np.float64])
def test_the_terminator_light_counts_whole_where_float32_cannot_tell_its_side(ft):
    # a light in the tangent plane at a point: N.L = 0 within its error, so the light's whole
    # possible contribution (diffuse up to Kd (N.L + e), and the specular, which does not vanish
    # as N.L -> 0+) is in the bound; a light clearly above it gets N.L's error only
    scene = phongref.load_scene({"material": {"n": 1.0}, "lights": {"points": [{"position": [3.0, 0.0, 0.0]}]}})
    light = LightingUniforms.from_scene(scene, np.array([-5.0, 0.0, 1.0]))
    P = np.zeros((2, 3), ft)
    N = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]], ft)
    I, B = intensity_and_bound(P, N, light, rounding.VERTEX_POSITION, rounding.VERTEX_NORMAL)
    assert np.array_equal(I, intensity(P, N, light))
    assert I[0, 0] == pytest.approx(0.2)  # in the plane: ambient
    # undecided: the specular R.V ~ L.(-V) = 0.98 at n = 1 makes the whole contribution ~0.49
    assert B[0, 0] > 0.4
    assert B[1, 0] < 1e-5  # lit at N.L = 0.6: rounding only


def test_a_twin_that_declares_nothing_gets_a_zero_bound():
    from pathlib import Path
    folder = Path(__file__).resolve().parent.parent / "examples" / "toon"
    scene = phongref.load_scene(folder / "scene.toml", image={"width": 32, "height": 32})
    frame, geometry = pipeline.render_with_geometry(pipeline.prepare(scene), bound=True, edge_margin=EDGE_MARGIN)
    assert frame.bound.shape == (32, 32, 3) and frame.covered.any() and not frame.bound.any()
    assert geometry.edge_fragments.bound is not None and not geometry.edge_fragments.bound.any()


def test_plain_renders_carry_no_bound():
    prepared = pipeline.prepare(phongref.load_scene(SEED))
    frame, geometry = pipeline.render_with_geometry(prepared, edge_margin=EDGE_MARGIN)
    assert frame.bound is None and geometry.edge_fragments.bound is None
    bounded, _ = pipeline.render_with_geometry(prepared, bound=True)
    assert np.array_equal(bounded.rgb, frame.rgb)  # the bound changes no value


def test_render_cpu_of_check_carries_the_bound():
    from phongref.validate import cases
    prepared = pipeline.prepare(phongref.load_scene(SEED))
    cpu = cases.render_cpu(prepared, pipeline.CpuOptions())
    assert cpu.frame.bound is not None and cpu.fragments.bound is not None


def test_the_cook_torrance_twin_declares_the_1_over_m2_amplification_of_its_highlight(gl_context):
    # issue 17 item 5: at roughness 0.05 the correct shader is off by more than the floor (1.3e-3
    # at 128x128, 3.5e-3 at 512x512 on llvmpipe: D's exponent amplifies N.H's error by 2/(m^2 c^3));
    # the twin's bound covers it at every pixel, and check passes it
    from pathlib import Path

    from phongref.gpu import render as gpu_render
    folder = Path(__file__).resolve().parent.parent / "examples" / "cook_torrance"
    scene = phongref.load_scene(folder / "scene.toml", image={"width": 128, "height": 128})
    prepared = pipeline.prepare(scene)
    f64, geometry = pipeline.render_with_geometry(prepared, bound=True)
    f32 = pipeline.render(prepared, pipeline.CpuOptions(precision="float32"))
    gpu = gpu_render.render(prepared, gl_context)
    inside = f64.covered & gpu.covered & ~geometry.edge_pixels(128, 128, EDGE_MARGIN)
    error = np.abs(np.asarray(gpu.rgb, np.float64) - f64.rgb)[inside]
    assert error.max() > 1e-3  # the floor alone fails the correct shader
    assert np.all(error <= f64.bound[inside])
    assert ratios(f64, f32, inside).max() <= 1.0
    # N.H's error near c = 1 is its length's only (rounding.dot_unit): verifiable at the peak too
    assert np.all(f64.bound[inside] <= UNVERIFIABLE * np.maximum(1.0, np.abs(f64.rgb[inside])))
    from phongref.cli import main
    assert main(["check", str(folder / "scene.toml"), "--size", "128x128"]) == 0  # PASS
