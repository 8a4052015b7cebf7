"""Extreme scenes, the geometry half: camera, model and image parameters at their edges.

Each case renders on both renderers and, for each shading model it applies
to, holds them to: no NaN or Inf anywhere; GPU against the CPU reference in
float64 within check's derived bound (``phongref.compare``); coverage the same
except at edge pixels (centres within snapping distance of an edge, counted);
and the CPU reference against a hand-computed value where one exists.  Scenes
beyond float32 are refused when loaded, with the reason.

The cases and their measurement: ``scripts/study/extremes/geometry.py``,
shared with the study that prints the measured table
(``scripts study extremes_geometry``, the README's "Extreme scenes: geometry").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import phongref
from phongref.runtime.errors import InputError
from phongref.cpu_ref.float32 import FLOAT32_STEP
from phongref.cpu_ref.scene_file import min_fov_degrees
from study.extremes.geometry import (CASES, SHADINGS, coplanar_squares, far_scene, load, long_spans, measure,
                                     mesh_scene, scaled_scene, scene_doc, square, with_meshes)
from tolerances import (EXTREME_INCREMENTAL_F32_TOL, SCALE_INVARIANCE_TOL, VECTOR_TOL)


def _assert_finite(*images):
    for image in images:
        assert np.all(np.isfinite(image.rgba)) and np.all(np.isfinite(image.depth)), image.backend


def _params():
    return [pytest.param(case, shading, id=f"{case.name}-{shading}") for case in CASES for shading in case.shadings]


@pytest.mark.parametrize("case, shading", _params())
def test_extreme_scene_renders_alike_on_both_renderers(case, shading, gl_context, frame_memory):
    """Both renderers agree on the case, within check's bound and at edge pixels only.

    Memory: the test takes a reservation (the ``frame_memory`` fixture,
    tests/conftest.py) for two frames of the case's size, the GPU's image kept
    while the CPU renders: the memory check sees that much available whatever
    the machine has free, and "image 4096x4096" (2.7 GiB by the estimate; its
    process peaked at 2.5 GiB resident) holds the memory lock, so no other
    memory-heavy test runs beside it.
    """
    scene = case.build(shading)
    frame_memory(scene.image.width, scene.image.height, frames=2)
    m = measure(scene)
    _assert_finite(m.gpu, m.cpu)
    assert m.cpu.coverage.sum() > 0, "an empty frame proves nothing"
    assert m.result.passed, m.result.reasons
    # Coverage differs only at edge pixels (centres within snapping distance of an edge).
    differ = m.gpu.coverage != m.cpu.coverage
    assert not np.any(differ & ~m.cpu.edges), f"{np.sum(differ & ~m.cpu.edges)} interior coverage mismatches"


# --- hand-computed values ---------------------------------------------------------


@pytest.mark.parametrize("k", [1e-6, 1e6])
@pytest.mark.parametrize("shading", SHADINGS)
def test_scaled_scene_is_the_unit_scene_on_the_cpu_reference(k, shading):
    # Scaling the model, the camera and the light by k changes no angle and no
    # window position: the float64 reference gives the unit scene's image.
    scaled = phongref.render(scaled_scene(k)(shading), "cpu")
    unit = phongref.render(scaled_scene(1.0)(shading), "cpu")
    assert np.array_equal(scaled.coverage, unit.coverage)
    assert np.abs(scaled.rgba.astype(np.float64) - unit.rgba).max() < SCALE_INVARIANCE_TOL


def _seed_lighting(P, N):
    """The seed's equation at P with normal N: default material, light (0, 0, 20), eye (0, 0, 6)."""
    L = np.array([0.0, 0.0, 20.0]) - P
    V = np.array([0.0, 0.0, 6.0]) - P
    L, V = L / np.linalg.norm(L), V / np.linalg.norm(V)
    NL = N @ L
    R = 2 * NL * N - L
    return 0.2 + 0.5 * NL + 0.5 * max(R @ V, 0.0) ** 100


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_one_pixel_image_is_the_hand_computed_value(shading, backend, gl_context):
    # The 1x1 image's centre is the view axis, which meets the square (-1..1)^2
    # at its centre: Phong and flat evaluate there (N = L = V = +z: Ka + Kd + Ks);
    # Gouraud interpolates four equal corner values (the square's symmetry).
    image = phongref.render(mesh_scene(lambda: square(), 1, 1)(shading), backend)
    N = np.array([0.0, 0.0, 1.0])
    expected = _seed_lighting(np.array([1.0, 1.0, 0.0]), N) if shading == "gouraud" else 1.2
    assert image.coverage[0, 0]
    assert np.abs(image.rgba[0, 0, :3] - expected).max() < VECTOR_TOL


@pytest.mark.parametrize("backend", ["gpu", "cpu"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_coplanar_faces_the_earlier_model_keeps_the_pixel(shading, backend, gl_context):
    # Two squares on one plane, overlapping: wherever the first covers, the
    # frame is the first's alone, and the second shows only beyond it.
    both = phongref.render(coplanar_squares(0.5, 0.1)(shading), backend)
    first = load(scene_doc(), shading)
    first = phongref.render(with_meshes(first, square(0.8, x=-0.3)), backend)
    assert first.coverage.sum() > 0 and (both.coverage & ~first.coverage).sum() > 0
    assert np.array_equal(both.rgba[first.coverage], first.rgba[first.coverage])


# --- refused: beyond float32 ----------------------------------------------------


def test_fov_narrower_than_float32_resolves_is_refused_with_the_reason():
    # The report's case: fov 1e-6 degrees at 128 px, 1.4e-10 of the distance per
    # pixel, a thousandth of float32's step.
    with pytest.raises(InputError) as err:
        phongref.load_scene(scene_doc(128, 128, camera={"fov": 1e-6}))
    message = str(err.value)
    assert "[camera] fov: a pixel spans" in message and "below float32's step" in message
    assert f"{min_fov_degrees(128):.4g} degrees at height 128" in message
    # The limit is one float32 step per pixel.
    assert math.isclose(2 * math.tan(math.radians(min_fov_degrees(128)) / 2) / 128, FLOAT32_STEP)
    phongref.load_scene(scene_doc(128, 128, camera={"fov": 1.01 * min_fov_degrees(128)}))


def test_fov_limit_follows_the_size_given_at_render_time(gl_context):
    scene = phongref.load_scene(scene_doc(128, 128, camera={"fov": 1.5 * min_fov_degrees(128)}))
    for backend in ("gpu", "cpu"):
        with pytest.raises(InputError, match="below float32's step"):
            phongref.render(scene, backend, size=(256, 256))


def test_fov_refusal_exits_2_on_the_command_line(tmp_path, capsys):
    from phongref.cli import main
    scene = tmp_path / "narrow.toml"
    scene.write_text("[image]\nwidth = 128\nheight = 128\n[camera]\nfov = 1e-6\n")
    assert main(["render", str(scene), "--backend", "cpu", "-o", str(tmp_path / "x.exr")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "narrow.toml: [camera] fov: a pixel spans" in err


# --- beyond float32: refused up front, with the mode that removes the failure ----------


@pytest.mark.parametrize("scene, message", [
    (lambda: load(scene_doc(camera={"near": 1e-6, "far": 10.0}), "phong"),
     'within 4 float32 steps (2.4e-07) of the cleared far value (near/far = 1e-07); set depth = "reversed"'),
    (lambda: far_scene(1e8, False)("phong"), "[camera] relative: absolute coordinates up to 1e+08"),
])
def test_scenes_float32_cannot_represent_are_refused_before_drawing(scene, message, gl_context):
    # Standard depth at near/far 1e-7 put window z within a float32 step of the
    # cleared 1 (26 of 604 pixels dropped at 48x48); absolute coordinates at 1e8
    # drew nothing.  Both float32 renderers refuse; the float64 reference renders.
    scene = scene()
    for backend, options in (("gpu", {}), ("cpu", {"precision": "float32"})):
        with pytest.raises(InputError) as err:
            phongref.render(scene, backend, **options)
        assert message in str(err.value)
    assert phongref.render(scene, "cpu").coverage.sum() > 500


def test_check_refuses_a_scene_float32_cannot_represent_before_rendering(tmp_path, capsys):
    from phongref.cli import main
    scene = tmp_path / "crowded.toml"
    scene.write_text("[image]\nwidth = 48\nheight = 48\n[camera]\nnear = 1e-6\nfar = 10.0\n")
    report = tmp_path / "report"
    assert main(["check", str(scene), "--report", str(report)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'crowded.toml: [camera] near: [model] lies 6 from the eye' in err
    assert not report.exists()
    scene.write_text("[image]\nwidth = 48\nheight = 48\n[camera]\nnear = 1e-6\nfar = 10.0\ndepth = \"reversed\"\n")
    assert main(["check", str(scene)]) == 0


# --- the seed's incremental evaluation over 8192-pixel spans ------------------------


@pytest.mark.parametrize("shading", SHADINGS)
def test_incremental_float32_over_8192_pixel_spans_stays_within_the_derived_bound(shading, frame_memory):
    """Incremental float32 evaluation along 8192-pixel spans stays within the derived bound.

    Memory: sized to fit (8192x2, 1.3 MiB by the estimate), and reserved
    (``frame_memory``) so the memory check passes whatever is free.
    """
    frame_memory(8192, 2)
    scene = long_spans(shading)
    direct = phongref.render(scene, "cpu", precision="float32")
    incremental = phongref.render(scene, "cpu", precision="float32", evaluation="incremental")
    reference = phongref.render(scene, "cpu")
    _assert_finite(direct, incremental, reference)
    assert direct.coverage.all() and np.array_equal(direct.coverage, incremental.coverage)
    assert np.array_equal(reference.coverage, incremental.coverage)
    for other in (direct, reference):
        assert np.abs(incremental.rgba.astype(np.float64) - other.rgba).max() < EXTREME_INCREMENTAL_F32_TOL
