"""Exact references for curved surfaces (cpu_ref.analytic) against hand values, and
the meshes that approximate them converging as their geometry says they should."""

import mpmath
import numpy as np
import pytest

import phongref
from phongref.cpu_ref import pipeline
from phongref.cpu_ref.analytic import Ellipsoid, Sphere, render_exact, surface_of
from phongref.runtime.errors import InputError
from phongref.cpu_ref.solids import icosphere
from tolerances import EXACT_TOL, WRONG_NORMALS_MIN_DIFF

SIZE = 257  # odd: the centre pixel's ray is the view axis


def _scene(mesh="icosphere:1", size=SIZE, **sections):
    return phongref.load_scene({"image": {"width": size, "height": size}, "model": {"mesh": mesh}, **sections})


def _exact(scene, surface=None):
    return render_exact(pipeline.prepare(scene), surface or Sphere())


def _hand_pixel(scene, radii, i, j):
    """Pixel (i, j)'s value by an independent mpmath ray cast (30 digits): the contract's
    camera with the seed's defaults (eye (0, 0, 6) looking down -z), the scene's light."""
    mpmath.mp.dps = 30
    W, H = scene.image.width, scene.image.height
    tan = mpmath.tan(mpmath.radians(scene.camera.fov) / 2)
    x = (2 * (mpmath.mpf(i) + 0.5) / W - 1) * tan * W / H
    y = (1 - 2 * (mpmath.mpf(j) + 0.5) / H) * tan
    eye = mpmath.matrix([0, 0, 6])
    d = mpmath.matrix([x, y, -1])
    a = [mpmath.mpf(r) for r in radii]
    A = sum((d[k] / a[k]) ** 2 for k in range(3))
    B = sum(eye[k] * d[k] / a[k] ** 2 for k in range(3))
    C = sum((eye[k] / a[k]) ** 2 for k in range(3)) - 1
    s = (-B - mpmath.sqrt(B * B - A * C)) / A
    P = eye + s * d
    N = mpmath.matrix([P[k] / a[k] ** 2 for k in range(3)])
    N /= mpmath.norm(N)
    Q = mpmath.matrix(list(scene.lights.points[0].position))
    L = (Q - P) / mpmath.norm(Q - P)
    V = (eye - P) / mpmath.norm(eye - P)
    NL = sum(N[k] * L[k] for k in range(3))
    R = 2 * NL * N - L
    RV = max(sum(R[k] * V[k] for k in range(3)), 0)
    m = scene.material
    grey = lambda c: c[0] if isinstance(c, tuple) else c  # noqa: E731
    return float(grey(m.ka) + grey(m.kd) * NL + grey(m.ks) * RV ** mpmath.mpf(m.n))


def test_the_view_axis_meets_the_unit_sphere_where_every_term_is_one():
    exact = _exact(_scene())
    # N = L = V = R = +z at (0, 0, 1): Ka + Kd + Ks = 1.2, at depth 1 from the eye (5 of 6)
    assert exact.rgb[SIZE // 2, SIZE // 2, 0] == pytest.approx(1.2, abs=EXACT_TOL)
    assert exact.covered[SIZE // 2, SIZE // 2] and not exact.covered[0, 0]
    assert exact.depth[0, 0] == 1.0 and exact.rgb[0, 0, 0] == 0.0


@pytest.mark.parametrize("radii", [(1.0, 1.0, 1.0), (1.4, 0.6, 0.9)])
@pytest.mark.parametrize("pixel", [(150, 100), (200, 128), (128, 90)])
def test_off_axis_pixels_equal_an_independent_mpmath_ray_cast(radii, pixel):
    scene = _scene(lights={"points": [{"position": [3.0, 4.0, 10.0]}]})
    exact = _exact(scene, Ellipsoid(radii))
    i, j = pixel
    assert exact.covered[j, i]
    assert exact.rgb[j, i, 0] == pytest.approx(_hand_pixel(scene, radii, i, j), abs=EXACT_TOL)


def test_the_ellipsoids_normal_is_the_gradient_not_the_position():
    # Where the normal is not the position the two give different images: the
    # ellipsoid's exact frame must differ from shading it with radial normals.
    scene = _scene()
    exact = _exact(scene, Ellipsoid((1.4, 0.6, 0.9)))
    wrong = _exact(scene, Sphere())  # a different surface, but the test is on the pixels both cover
    both = exact.covered & wrong.covered
    assert np.abs(exact.rgb - wrong.rgb)[both].max() > WRONG_NORMALS_MIN_DIFF


def test_surfaces_of_the_built_in_meshes():
    assert surface_of("icosphere:5") == Sphere(1.0) and surface_of("dodecahedron") == Sphere(1.0)
    assert surface_of("cube") is None and surface_of("/some/file.obj") is None
    with pytest.raises(InputError, match="radii"):
        Ellipsoid((1.0, 0.0, 1.0))


def _rms_error(image, exact) -> float:
    both = image.coverage & exact.covered
    return float(np.sqrt(np.mean((image.rgba[..., :3][both] - exact.rgb[both][:, :1]) ** 2)))


def _normal_error(level: int) -> float:
    """RMS angle between the icosphere's averaged vertex normals and the exact radial ones."""
    mesh = icosphere(level)
    normals = np.zeros_like(mesh.positions)
    normals[mesh.indices] = mesh.corner_normals
    radial = mesh.positions / np.linalg.norm(mesh.positions, axis=1, keepdims=True)
    return float(np.sqrt(np.mean(np.arccos(np.clip((normals * radial).sum(1), -1.0, 1.0)) ** 2)))


def test_phong_error_against_the_exact_sphere_falls_as_the_meshs_averaged_normals_do():
    """Phong lights each pixel with the interpolated vertex normals, so its error
    follows theirs: the seed's averaged normals are first-order accurate on the
    icosphere's slightly irregular triangles (their error falls 2.7 to 2.8x per
    level, between first order's 2x and second order's 4x); measured, the
    image's RMS error falls 2.6, 3.2 and 2.7x from level 4 to 7."""
    exact = _exact(_scene())
    errors = [_rms_error(phongref.render(_scene(f"icosphere:{k}"), "cpu"), exact) for k in range(4, 8)]
    for k, (coarse, fine) in enumerate(zip(errors, errors[1:]), 4):
        predicted = _normal_error(k) / _normal_error(k + 1)
        assert 0.8 * predicted <= coarse / fine <= 1.25 * predicted, (k, coarse / fine, predicted)


@pytest.mark.parametrize("level", [2, 4, 6])
def test_gouraud_is_further_from_the_exact_sphere_than_phong_at_equal_level_when_glossy(level):
    scene = lambda model: _scene(f"icosphere:{level}", material={"n": 1000.0},  # noqa: E731
                                 shading={"model": model})
    exact = _exact(scene("phong"))
    phong = _rms_error(phongref.render(scene("phong"), "cpu"), exact)
    gouraud = _rms_error(phongref.render(scene("gouraud"), "cpu"), exact)
    assert gouraud > 2 * phong


def test_an_exact_reference_is_for_one_model():
    scene = phongref.load_scene({"models": [{"mesh": "icosphere:1"}, {"mesh": "icosphere:1",
                                                                      "translate": [3.0, 0.0, 0.0]}]})
    with pytest.raises(InputError, match="one model"):
        _exact(scene)
