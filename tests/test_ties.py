"""Exact depth ties between models: the earlier model keeps the pixel, or the scene is refused.

Two models at mathematically equal depth reach the rasterizer with float64
depths that differ in their last bits; the reference treats depths within
its own rounding bound (:mod:`phongref.cpu_ref.ties`) as the tie they are,
where both models draw the same triangles, and refuses coplanar overlaps of
other triangles, whose winner is each GPU's rounding (z-fighting).
"""

import dataclasses
from pathlib import Path

import mpmath
import numpy as np
import pytest

from phongref.cli import main
from phongref.cpu_ref import pipeline, ties
from phongref.cpu_ref.pipeline import CpuOptions, prepare, render
from phongref.cpu_ref.scene_file import load_scene
from phongref.runtime.errors import InputError

QUAD = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n"
QUAD_OTHER_DIAGONAL = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 2 3 4 1\n"


def _scene(tmp_path: Path, second_mesh: str = "quad.obj", first_rotate=(30.0, 20.0, 0.0),
           second_rotate=(30.0, 380.0, 0.0), second_translate=(0.0, 0.0, 0.0), camera: str = "") -> Path:
    """Two quads, the first bright (kd 0.8), the second dark (kd 0.2), flat shaded, 64x64."""
    (tmp_path / "quad.obj").write_text(QUAD)
    (tmp_path / "other.obj").write_text(QUAD_OTHER_DIAGONAL)
    path = tmp_path / "scene.toml"
    path.write_text(f"""[image]
width = 64
height = 64
[camera]
{camera}
[shading]
model = "flat"
[[models]]
mesh = "quad.obj"
rotate = {list(first_rotate)}
[models.material]
kd = 0.8
[[models]]
mesh = "{second_mesh}"
rotate = {list(second_rotate)}
translate = {list(second_translate)}
[models.material]
kd = 0.2
""")
    return path


def _later_wins(path: Path, options: CpuOptions = CpuOptions()) -> tuple[int, int]:
    """(pixels the second model shows on, pixels covered) in the CPU reference's frame."""
    scene = load_scene(path)
    frame = render(prepare(scene), options)
    first = render(prepare(dataclasses.replace(scene, models=scene.models[:1])), options)
    second = render(prepare(dataclasses.replace(scene, models=scene.models[1:])), options)
    covered = frame.covered
    shows_second = covered & (np.abs(frame.rgb - second.rgb).max(-1) < np.abs(frame.rgb - first.rgb).max(-1))
    return int(shows_second.sum()), int(covered.sum())


def _window_depth_exact(scene, model_index: int, corner: int) -> mpmath.mpf:
    """A corner's window depth from the scene's numbers, at 60 digits (mpmath): the exact value."""
    mpmath.mp.dps = 60
    prepared = prepare(scene)
    t = prepared.models[model_index].transforms
    rx, ry, rz = (mpmath.radians(mpmath.mpf(a)) for a in scene.models[model_index].rotate)

    def rot(axis, a):
        c, s = mpmath.cos(a), mpmath.sin(a)
        m = mpmath.eye(3)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    p = mpmath.matrix([mpmath.mpf(float(v)) for v in prepared.models[model_index].mesh.positions[corner]])
    world = rot(2, rz) * rot(1, ry) * rot(0, rx) * p + mpmath.matrix([mpmath.mpf(float(v)) for v in
                                                                     scene.models[model_index].translate])
    vp = mpmath.matrix(t.view_projection.tolist())  # the camera is the same for both models
    clip = vp * mpmath.matrix([world[0], world[1], world[2], 1])
    return (clip[2] / clip[3] + 1) / 2


def test_equal_placements_are_an_exact_tie_and_the_earlier_model_keeps_every_pixel(tmp_path):
    # rotate [30, 380, 0] is rotate [30, 20, 0]: at 60 digits every corner's depth is the same number.
    path = _scene(tmp_path)
    scene = load_scene(path)
    for corner in range(4):
        assert abs(_window_depth_exact(scene, 0, corner) - _window_depth_exact(scene, 1, corner)) < mpmath.mpf(10) ** -50
    later, covered = _later_wins(path)
    assert covered > 1000 and later == 0


def test_without_the_tie_rule_float64_lets_the_later_model_win_where_its_rounding_falls_nearer(tmp_path, monkeypatch):
    # The failure the rule removes: plain LESS on the float64 depths.
    monkeypatch.setattr(pipeline, "_ties", lambda *args: None)
    later, covered = _later_wins(_scene(tmp_path))
    assert 100 < later < covered  # 266 of 1317 measured


def test_check_passes_two_models_at_an_exact_tie(tmp_path, capsys):
    assert main(["check", str(_scene(tmp_path))]) == 0, capsys.readouterr().out


def test_check_refuses_coplanar_models_drawn_with_other_triangles(tmp_path, capsys):
    # The same quad split along the other diagonal: which one shows is each GPU's rounding.
    path = _scene(tmp_path, second_mesh="other.obj", second_rotate=(30.0, 20.0, 0.0))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: [models[1]] overlaps [models[0]] in the same plane" in err
    with pytest.raises(InputError, match="z-fighting"):
        render(prepare(load_scene(path)))


def test_coplanar_models_with_an_exactly_constant_depth_are_no_tie_to_refuse(tmp_path):
    # Facing the camera, every corner has the same window depth: both triangulations give it
    # exactly, on every renderer, and LESS keeps the earlier model.
    path = _scene(tmp_path, second_mesh="other.obj", first_rotate=(0.0, 0.0, 0.0), second_rotate=(0.0, 0.0, 0.0))
    later, covered = _later_wins(path)
    assert covered == 1600 and later == 0


def test_a_real_depth_difference_far_below_float32_is_not_swallowed(tmp_path):
    # 1e-9 nearer along the view axis: 1e5 times the band, so the float64 reference shows the later model.
    path = _scene(tmp_path, second_rotate=(30.0, 20.0, 0.0), second_translate=(0.0, 0.0, 1e-9))
    later, covered = _later_wins(path)
    assert later == covered


def test_the_band_is_the_rounding_it_guards_against(tmp_path):
    # Corner depths of the two placements differ by an ULP (2.2e-16); the bound is some tens of ULPs.
    scene = load_scene(_scene(tmp_path))
    prepared = prepare(scene)
    for m, model in zip(prepared.models, scene.models):
        clip = np.c_[m.mesh.positions, np.ones(len(m.mesh.positions))] @ (m.transforms.view_projection
                                                                         @ m.transforms.model).T
        bound = ties.depth_error(clip, m.mesh.positions, m.transforms.model, m.transforms.view_projection,
                                 model.rotate, "standard", np.float64)
        assert 2.2e-16 < bound < 1e-13


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_models_that_cross_are_not_refused(tmp_path, precision):
    # Two quads through the same centre at an angle: their depths tie only along the line they
    # cross on, and they are no coplanar overlap; each shows on its own side of it.
    path = _scene(tmp_path, second_rotate=(30.0, -20.0, 0.0))
    later, covered = _later_wins(path, CpuOptions(precision=precision))
    assert 0.2 * covered < later < 0.8 * covered
