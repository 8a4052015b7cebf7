"""Depth and distance at the extremes: reversed-Z and camera-relative coordinates.

Measured tables: ``scripts study measure_depth`` and the README's "Depth and distance".
"""

import dataclasses

import numpy as np
import pytest

import phongref
from phongref.runtime.errors import InputError
from phongref.cpu_ref.pipeline import prepare
from phongref.cpu_ref.scene import Camera, Image, Lights, Model, PointLight, Scene, Shading
from phongref.cpu_ref.scene_file import parse_scene
from phongref.cpu_ref.transforms import model_matrix
from test_gpu_render import AGREEMENT_TOL, DEPTH_TOL
from tolerances import DEPTH_ORDER_MIN_WRONG_FRACTION, FAR_F64_TOL, FAR_FROM_ORIGIN_MIN_DIFF, RELATIVE_F64_TOL

SIZE = 96
# Far from the origin: components that float64 rounds when the eye is subtracted.
DIRECTION = (1.0, 0.6180339887498949, -0.41421356237309503)
FAR = 10.0


def _scene(shading="phong", **camera) -> Scene:
    return Scene(image=Image(SIZE, SIZE), camera=Camera(**camera), shading=Shading(model=shading))


def _assert_same_image(a, b, tol=AGREEMENT_TOL):
    assert np.array_equal(a.coverage, b.coverage), f"{np.sum(a.coverage != b.coverage)} pixels differ in coverage"
    assert np.all(np.isfinite(a.rgba)) and np.all(np.isfinite(b.rgba))
    diff = np.abs(a.rgba.astype(np.float64) - b.rgba)
    assert diff.max() < tol, f"max |difference| {diff.max():.2e}"


# --- the keys ---------------------------------------------------------------


def test_camera_depth_and_relative_default_to_standard_and_absolute():
    scene = parse_scene({}, "<test>")
    assert scene.camera.depth == "standard" and scene.camera.relative is False
    scene = parse_scene({"camera": {"depth": "reversed", "relative": True}}, "<test>")
    assert scene.camera.depth == "reversed" and scene.camera.relative is True


@pytest.mark.parametrize("key, value, message", [
    ("depth", "inverted", "[camera] depth: expected one of 'standard', 'reversed', got string 'inverted'"),
    ("depth", 1, "[camera] depth: expected one of 'standard', 'reversed', got int 1"),
    ("relative", "yes", "[camera] relative: expected true or false, got string 'yes'"),
    ("relative", 1, "[camera] relative: expected true or false, got int 1"),
])
def test_camera_depth_and_relative_reject_other_values(key, value, message):
    with pytest.raises(InputError) as err:
        parse_scene({"camera": {key: value}}, "s.toml")
    assert str(err.value) == f"s.toml: {message}"


# --- reversed-Z -----------------------------------------------------------------


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("backend", ["gpu", "cpu"])
def test_reversed_depth_gives_the_standard_image_where_depth_is_not_at_stake(backend, shading):
    standard = phongref.render(_scene(shading), backend)
    reversed_ = phongref.render(_scene(shading, depth="reversed"), backend)
    _assert_same_image(reversed_, standard)
    # Z is reported in the standard convention: the same window depth, 1 on the background.
    assert np.abs(reversed_.depth.astype(np.float64) - standard.depth).max() < DEPTH_TOL
    assert np.all(reversed_.depth[~reversed_.coverage] == 1.0)
    # And the two renderers agree in reversed mode as they do in standard.
    other = phongref.render(_scene(shading, depth="reversed"), "cpu" if backend == "gpu" else "gpu")
    _assert_same_image(reversed_, other)


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
def test_reversed_depth_clips_at_the_given_near_and_far_planes_as_standard_does(backend):
    # Near 5.5 cuts the front of the dodecahedron (eye at 6) and far 6.6 its back:
    # with back faces drawn the inside shows through both cuts.
    planes = dict(near=5.5, far=6.6)
    standard = phongref.render(dataclasses.replace(_scene(**planes), shading=Shading(cull=False)), backend)
    reversed_ = phongref.render(dataclasses.replace(_scene(depth="reversed", **planes),
                                                    shading=Shading(cull=False)), backend)
    uncut = phongref.render(dataclasses.replace(_scene(), shading=Shading(cull=False)), backend)
    assert np.sum(standard.coverage != uncut.coverage) > 50  # the planes do cut
    _assert_same_image(reversed_, standard)


def _two_squares(gap: float, **camera) -> Scene:
    """A green square at z = -gap drawn first, a red one at z = 0 in front of it."""
    quad = phongref.mesh_from_arrays([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2, 3]])
    colour = lambda c: {"ka": c, "kd": 0.0, "ks": 0.0}  # noqa: E731
    models = (Model(mesh=quad, translate=(0.0, 0.0, -gap), material=colour((0.0, 1.0, 0.0))),
              Model(mesh=quad, material=colour((1.0, 0.0, 0.0))))
    return Scene(image=Image(SIZE, SIZE), models=models, camera=Camera(**camera))


def _wrong_order(image, truth) -> tuple[int, int]:
    """(pixels where the farther square shows though the nearer covers them, pixels it covers)."""
    near = truth.coverage & (truth.rgba[..., 0] > 0.5)
    wrong = near & ~(image.coverage & (image.rgba[..., 0] > 0.5))
    return int(wrong.sum()), int(near.sum())


@pytest.mark.parametrize("backend, precision", [("gpu", None), ("cpu", "float32")])
def test_reversed_depth_removes_the_depth_order_errors_of_a_tiny_near_plane(backend, precision):
    """Two squares 1e-4 apart at distance 6, near/far = 1e-6: standard depth cannot
    order them in float32 (its step there is 0.2 of distance); reversed orders
    every pixel, and does at 1e-7 too, where standard depth is refused."""
    options = {"precision": precision} if precision else {}
    truth = phongref.render(_two_squares(1e-4), "cpu")  # float64, near/far fitted
    assert _wrong_order(truth, truth)[1] > 1000
    standard = phongref.render(_two_squares(1e-4, near=1e-6 * FAR, far=FAR), backend, **options)
    wrong, total = _wrong_order(standard, truth)
    assert wrong >= DEPTH_ORDER_MIN_WRONG_FRACTION * total
    for ratio in (1e-6, 1e-7):
        reversed_ = phongref.render(_two_squares(1e-4, near=ratio * FAR, far=FAR, depth="reversed"),
                                    backend, **options)
        assert _wrong_order(reversed_, truth) == (0, total)


@pytest.mark.parametrize("backend, precision", [("gpu", None), ("cpu", "float32")])
def test_standard_depth_that_crowds_a_model_onto_the_cleared_value_is_refused_in_float32(backend, precision):
    """Near/far = 1e-7: the squares' window depth is 1 - 6.7e-8, about one float32
    step below the cleared 1, so LESS would pass or fail by rounding."""
    options = {"precision": precision} if precision else {}
    with pytest.raises(InputError) as err:
        phongref.render(_two_squares(1e-4, near=1e-7 * FAR, far=FAR), backend, **options)
    assert str(err.value) == (
        "<defaults>: [camera] near: [models[0]] lies 6 from the eye, at standard window depth 1 - 6.7e-08, "
        "within 4 float32 steps (2.4e-07) of the cleared far value (near/far = 1e-07); "
        "set depth = \"reversed\", or near >= 3.58e-06")
    # The near plane it names is enough; the float64 reference renders the scene as asked.
    phongref.render(_two_squares(1e-4, near=3.6e-6, far=FAR), backend, **options)
    assert phongref.render(_two_squares(1e-4, near=1e-7 * FAR, far=FAR), "cpu").coverage.sum() > 1000


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
def test_at_equal_depth_the_earlier_model_keeps_the_pixel_in_both_depth_modes(backend):
    # Gap 0: the squares coincide.  LESS and GREATER are strict: the green one, drawn first, stays.
    for depth in ("standard", "reversed"):
        image = phongref.render(_two_squares(0.0, depth=depth), backend)
        covered = image.coverage
        assert covered.sum() > 1000
        assert np.all(image.rgba[covered, 1] == 1.0) and np.all(image.rgba[covered, 0] == 0.0)


def test_reversed_depth_works_through_osmesa_as_through_egl():
    truth = phongref.render(_two_squares(1e-4), "cpu")
    scene = _two_squares(1e-4, near=1e-7 * FAR, far=FAR, depth="reversed")
    assert _wrong_order(phongref.render(scene, "gpu", gl="osmesa"), truth)[0] == 0
    _assert_same_image(phongref.render(_scene(depth="reversed"), "gpu", gl="osmesa"),
                       phongref.render(_scene(), "cpu"))


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_a_scene_file_with_both_keys_renders_with_z_in_the_standard_convention(backend, tmp_path, capsys):
    from phongref.cli import main
    from phongref.cpu_ref.output import read_image

    plain, both = tmp_path / "plain.toml", tmp_path / "both.toml"
    plain.write_text("[image]\nwidth = 48\nheight = 40\n")
    both.write_text('[image]\nwidth = 48\nheight = 40\n[camera]\ndepth = "reversed"\nrelative = true\n')
    for scene in (plain, both):
        assert main(["render", str(scene), "--backend", backend, "-o", str(tmp_path / f"{scene.stem}.exr")]) == 0
    capsys.readouterr()
    a, channels = read_image(tmp_path / "plain.exr")
    b, _ = read_image(tmp_path / "both.exr")
    assert channels == ("R", "G", "B", "A", "Z")
    covered = b[..., 3] == 1
    assert np.array_equal(covered, a[..., 3] == 1) and covered.any()
    assert np.all(b[~covered][:, 4] == 1.0)
    assert np.abs(b[..., :3] - a[..., :3]).max() < AGREEMENT_TOL
    assert np.abs(b[..., 4].astype(np.float64) - a[..., 4]).max() < DEPTH_TOL


def test_float64_reference_orders_the_squares_in_both_depth_modes():
    truth = phongref.render(_two_squares(1e-4), "cpu")
    for depth in ("standard", "reversed"):
        image = phongref.render(_two_squares(1e-4, near=1e-7 * FAR, far=FAR, depth=depth), "cpu")
        assert _wrong_order(image, truth)[0] == 0


def test_reversed_depth_keeps_back_faces_behind_at_a_tiny_near_plane():
    """The report's case: a tiny near plane with cull = false lets back faces win in
    standard depth on the GPU (near/far 1e-6, the smallest not refused: measured
    137 failing pixels at 128x128); reversed passes check's rules against the
    float64 reference with culling, at 1e-6 and at 1e-7 (the reference has the same
    near and far planes: check compares depth too)."""
    def drawn(depth, ratio):
        culled = _scene(near=ratio * FAR, far=FAR, depth=depth)
        truth = phongref.render(culled, "cpu")
        scene = dataclasses.replace(culled, shading=Shading(cull=False))
        return phongref.compare(phongref.render(scene, "gpu"), truth)
    standard = drawn("standard", 1e-6)
    assert not standard.passed and standard.nfail > 10 and standard.max_abs > FAR_FROM_ORIGIN_MIN_DIFF
    for ratio in (1e-6, 1e-7):
        reversed_ = drawn("reversed", ratio)
        assert reversed_.passed, reversed_.reasons


# --- camera-relative coordinates -----------------------------------------------------


def _moved(offset: float, relative: bool, shading: str = "phong") -> Scene:
    """The seed's scene with the model, the camera and the light moved by offset * DIRECTION."""
    move = lambda p: tuple(float(x) + offset * d for x, d in zip(p, DIRECTION))  # noqa: E731
    return Scene(image=Image(SIZE, SIZE), camera=Camera(vrp=move(Camera().vrp), relative=relative),
                 models=(Model(translate=move((0.0, 0.0, 0.0)), rotate=(10.0, 20.0, 0.0)),),
                 lights=Lights(points=(PointLight(position=move((2.0, 3.0, 20.0))),
                                       PointLight(position=move((-4.0, 1.0, 8.0)), ip=0.5))),
                 shading=Shading(model=shading))


def test_relative_mode_moves_the_origin_to_the_eye_in_float64():
    absolute = prepare(_moved(1e6, False)).models[0]
    relative = prepare(_moved(1e6, True)).models[0]
    eye = np.array(DIRECTION) * 1e6 + [0.0, 0.0, 1.0] + [0.0, 0.0, 5.0]  # vrp moved, then cop 5 along -vpn
    assert np.array_equal(absolute.transforms.eye, eye)
    assert np.array_equal(relative.transforms.eye, np.zeros(3))
    assert np.array_equal(relative.lighting.u_eye, np.zeros(3))
    assert np.array_equal(relative.transforms.origin, eye)
    assert np.array_equal(relative.transforms.model, absolute.transforms.model - np.pad(eye, (0, 1))[:, None]
                          * np.eye(4)[3])  # T(-eye) @ M: the translation column less the eye
    assert relative.transforms.model[:3, 3] == pytest.approx([0.0, 0.0, -6.0], abs=1e-9)
    # The lighting vectors' ingredients: lights and eye shifted by the same -eye.
    assert np.array_equal(relative.lighting.u_light_position,
                          absolute.lighting.u_light_position - absolute.lighting.u_eye)
    assert np.array_equal(relative.transforms.normal, absolute.transforms.normal)
    # The same clip-space position of every vertex, up to float64 rounding at 1e6.
    p = np.c_[absolute.mesh.positions, np.ones(len(absolute.mesh.positions))].T
    clip_a = absolute.transforms.view_projection @ absolute.transforms.model @ p
    clip_r = relative.transforms.view_projection @ relative.transforms.model @ p
    assert np.abs(clip_a - clip_r).max() < 1e-9
    assert np.array_equal(model_matrix(_moved(1e6, True).model), absolute.transforms.model)


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_relative_mode_gives_the_absolute_image_near_the_origin(shading):
    for backend, tol in (("cpu", RELATIVE_F64_TOL), ("gpu", AGREEMENT_TOL)):
        absolute = phongref.render(_moved(0.0, False, shading), backend)
        relative = phongref.render(_moved(0.0, True, shading), backend)
        _assert_same_image(relative, absolute, tol)
        assert np.abs(relative.depth.astype(np.float64) - absolute.depth).max() < DEPTH_TOL


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_relative_mode_agrees_far_from_the_origin_where_absolute_does_not(shading):
    """At 1e6 float32 cannot hold the model's shape in world coordinates (steps of
    0.0625); relative to the eye it sees the numbers it sees at the origin."""
    at_origin = phongref.render(_moved(0.0, False, shading), "cpu")
    gpu = phongref.render(_moved(1e6, True, shading), "gpu")
    cpu = phongref.render(_moved(1e6, True, shading), "cpu")
    assert phongref.compare(gpu, cpu).passed
    _assert_same_image(gpu, at_origin)
    _assert_same_image(cpu, at_origin, RELATIVE_F64_TOL)
    # Without it float32 cannot place the vertices: refused on both float32
    # renderers, while the float64 reference renders the scene as asked.
    for backend, options in (("gpu", {}), ("cpu", {"precision": "float32"})):
        with pytest.raises(InputError, match=r"\[camera\] relative: absolute coordinates up to 1e\+06"):
            phongref.render(_moved(1e6, False, shading), backend, **options)


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("offset", [1e4, 1e6, 1e8])
def test_the_float64_reference_gives_the_origins_image_in_absolute_coordinates_far_away(offset, shading):
    """The defined-value rules are taken against magnitudes measured from the eye:
    before, against absolute ones, a light within 2^-22 * 1e8 = 24 units of a point
    counted as at it, and the float64 reference at 1e8 lost its light (0.97 off)."""
    at_origin = phongref.render(_moved(0.0, False, shading), "cpu")
    _assert_same_image(phongref.render(_moved(offset, False, shading), "cpu"), at_origin, FAR_F64_TOL)


@pytest.mark.parametrize("offset", [1e4, 1e8])
def test_relative_mode_holds_from_1e4_to_1e8(offset):
    at_origin = phongref.render(_moved(0.0, False), "cpu")
    gpu = phongref.render(_moved(offset, True), "gpu")
    _assert_same_image(gpu, at_origin)
    # Without it the scene is refused (at 1e4 the GPU was 3.6e-3 off at 128x128,
    # at 1e8 it drew nothing: the model collapses to a point in float32).
    with pytest.raises(InputError, match="set relative = true"):
        phongref.render(_moved(offset, False), "gpu")


def test_absolute_coordinates_within_the_placement_limit_still_render_and_agree():
    """At 300 units float32 rounds a vertex by 0.0014 px, under the 1/512 px limit:
    the absolute scene renders and passes check's rules on both float32 renderers."""
    scene = _moved(300.0, False)
    cpu = phongref.render(scene, "cpu")
    assert phongref.compare(phongref.render(scene, "gpu"), cpu, scene=scene).passed
    assert phongref.compare(phongref.render(scene, "cpu", precision="float32"), cpu, scene=scene).passed
