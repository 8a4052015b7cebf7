"""The reflection model, evaluated where the answer can be worked out by hand."""

import dataclasses

import numpy as np
import pytest

from phongref.cpu_ref.lighting import LightingUniforms, intensity
from phongref.cpu_ref.scene import Lights, Material, PointLight, Scene, Shading
from tolerances import EXACT_TOL, SIX_DECIMALS_TOL

UP = np.array([[0.0, 0.0, 1.0]])
ORIGIN = np.array([[0.0, 0.0, 0.0]])


def uniforms(lights, eye=(0.0, 0.0, 5.0), specular="phong", ka=0.2, kd=0.5, ks=0.5, n=10.0, ia=1.0):
    scene = Scene(
        material=Material(ka=ka, kd=kd, ks=ks, n=n),
        lights=Lights(ia=ia, points=tuple(PointLight(position=p, ip=ip) for p, ip in lights)),
        shading=Shading(specular=specular),
    )
    return LightingUniforms.from_scene(scene, np.array(eye))


@pytest.mark.parametrize("specular", ["phong", "blinn"])
def test_light_and_eye_along_the_normal_give_ambient_plus_diffuse_plus_specular(specular):
    # N.L = 1 and R = V (or H = N): I = Ia Ka + Ip (Kd + Ks) = 0.2 + 0.8 (0.5 + 0.5).
    u = uniforms([((0.0, 0.0, 3.0), 0.8)], specular=specular)
    assert intensity(ORIGIN, UP, u)[0, 0] == pytest.approx(1.0, abs=EXACT_TOL)


def test_light_behind_the_surface_contributes_nothing():
    u = uniforms([((0.0, 0.0, -3.0), 1.0)])
    assert intensity(ORIGIN, UP, u)[0, 0] == pytest.approx(0.2, abs=EXACT_TOL)


def test_specular_uses_the_mirror_direction_and_the_exponent():
    # Light at 45 degrees in x-z, eye straight up: N.L = cos 45, R = (-1, 0, 1)/sqrt 2,
    # R.V = cos 45, so I = 0.2 + Kd c + Ks c^n with c = 1/sqrt 2.
    u = uniforms([((3.0, 0.0, 3.0), 1.0)], n=4.0)
    c = 1 / np.sqrt(2)
    assert intensity(ORIGIN, UP, u)[0, 0] == pytest.approx(0.2 + 0.5 * c + 0.5 * c**4, abs=EXACT_TOL)
    # Blinn: H = normalize(L + V) is 22.5 degrees off N.
    b = uniforms([((3.0, 0.0, 3.0), 1.0)], n=4.0, specular="blinn")
    h = np.cos(np.radians(22.5))
    assert intensity(ORIGIN, UP, b)[0, 0] == pytest.approx(0.2 + 0.5 * c + 0.5 * h**4, abs=EXACT_TOL)


def test_lights_add_up_and_no_lights_leave_the_ambient_term():
    one = uniforms([((0.0, 0.0, 3.0), 1.0)])
    two = uniforms([((0.0, 0.0, 3.0), 1.0), ((0.0, 0.0, 3.0), 1.0)])
    none = uniforms([])
    i1, i2, i0 = (intensity(ORIGIN, UP, u)[0, 0] for u in (one, two, none))
    assert i2 - i0 == pytest.approx(2 * (i1 - i0), abs=EXACT_TOL)
    assert i0 == pytest.approx(0.2)


def test_large_exponents_stay_finite_and_the_result_is_not_clamped():
    u = uniforms([((0.0, 0.0, 3.0), 4.0), ((1.0, 0.0, 3.0), 4.0)], n=1e6, ia=2.0)
    P = np.zeros((3, 3))
    N = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [-0.6, 0.0, 0.8]])
    I = intensity(P, N, u)
    assert np.all(np.isfinite(I)) and I[0] > 1.0


def test_float32_in_float32_out():
    u = uniforms([((0.0, 0.0, 3.0), 1.0)])
    assert intensity(ORIGIN.astype(np.float32), UP.astype(np.float32), u).dtype == np.float32


def test_each_channel_is_lit_with_its_own_coefficients_and_intensities():
    # Light at 45 degrees in x-z, eye straight up: N.L = R.V = c = 1/sqrt 2, n = 4, so per channel
    # I = Ia Ka + Ip (Kd c + Ks c^4), worked by hand:
    #   R: 1.0 * 0.2 + 1.0  * (0.5  c + 0.5 c^4) = 0.2 + 0.353553 + 0.125    = 0.678553
    #   G: 2.0 * 0.1 + 0.5  * (1.0  c + 0.0)     = 0.2 + 0.353553            = 0.553553
    #   B: 0.5 * 0.0 + 0.25 * (0.25 c + 1.0 c^4) = 0.25 * (0.176777 + 0.25)  = 0.106694
    u = uniforms([((3.0, 0.0, 3.0), (1.0, 0.5, 0.25))], n=4.0,
                 ka=(0.2, 0.1, 0.0), kd=(0.5, 1.0, 0.25), ks=(0.5, 0.0, 1.0), ia=(1.0, 2.0, 0.5))
    assert u.channels == 3
    c = 1 / np.sqrt(2)
    expected = [0.2 + 0.5 * c + 0.5 * c**4, 0.2 + 0.5 * c, 0.25 * (0.25 * c + c**4)]
    assert expected == pytest.approx([0.678553, 0.553553, 0.106694], abs=SIX_DECIMALS_TOL)
    I = intensity(ORIGIN, UP, u)
    assert I.shape == (1, 3)
    assert I[0] == pytest.approx(expected, abs=EXACT_TOL)


def test_a_scalar_is_the_same_value_in_every_channel_and_grey_is_computed_once():
    grey = uniforms([((3.0, 0.0, 3.0), 0.7)], n=4.0)
    assert grey.channels == 1 and intensity(ORIGIN, UP, grey).shape == (1, 1)
    as_triples = uniforms([((3.0, 0.0, 3.0), (0.7, 0.7, 0.7))], n=4.0, ka=(0.2,) * 3, kd=(0.5,) * 3, ks=(0.5,) * 3)
    assert as_triples.channels == 1  # grey triples take the one-channel path too
    full = dataclasses.replace(grey, channels=3)
    assert np.array_equal(intensity(ORIGIN, UP, full), np.repeat(intensity(ORIGIN, UP, grey), 3, axis=1))
    with pytest.raises(ValueError, match="grey"):
        dataclasses.replace(uniforms([((3.0, 0.0, 3.0), (1.0, 0.5, 0.25))]), channels=1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_renormalizing_inside_the_kernel_gives_interpolated_normals_values(dtype):
    from phongref.cpu_ref.lighting import LightingUniforms, intensity, interpolated_normal

    rng = np.random.default_rng(3)
    P = rng.normal(size=(5000, 3)).astype(dtype) * dtype(0.3)
    N = rng.normal(size=(5000, 3)).astype(dtype) * dtype(0.7)
    N[:3] = [[0, 0, 0], [1e-9, 0, 0], [1, 1e-30, 0]]  # cancelled normals, and a tiny component
    u = LightingUniforms(np.array([0.0, 0.0, 5.0]), np.array([[0.0, 1.0, 4.0], [2.0, -1.0, 1.0]]),
                         np.ones((2, 3)), *(np.full(3, c) for c in (1.0, 0.2, 0.5, 0.5)), 100.0, channels=1)
    fused = intensity(P, N, u, renormalize=True)
    assert fused.tobytes() == intensity(P, interpolated_normal(N), u).tobytes()
    assert fused.tobytes() != intensity(P, N, u).tobytes()  # the normals are not unit: it does something
