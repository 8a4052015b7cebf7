"""Scenes of several models, and per-model normals, on the CPU reference.

A scene's models share one frame and one depth buffer: what each pixel shows
is the nearest model's fragment (the earlier model at equal depth), shaded
with that model's matrices and material.  So a scene of several models must
equal, pixel for pixel, the composite of its models rendered one at a time
with the same camera; that is what most tests here check, exactly.
"""

import math

import numpy as np
import pytest

from phongref.cpu_ref.pipeline import CpuOptions, prepare, render, render_with_geometry
from phongref.cpu_ref.scene import Scene
from phongref.cpu_ref.scene_file import parse_scene
from phongref.validate.compare import EDGE_MARGIN
from tolerances import BENT_NORMALS_MIN_DIFF, EXACT_TOL, FAR_LIGHT_TOL

SIZE = 96
# Near and far given, so that a model rendered alone gets the same window depth.
CAMERA = {"near": 1.0, "far": 20.0}
MODELS = [
    {"mesh": "cube", "rotate": [20.0, 30.0, 0.0], "translate": [-0.8, 0.2, 0.0], "normals": "face",
     "material": {"kd": 0.9, "ks": 0.2, "n": 10.0}},
    {"translate": [0.6, 0.0, -1.0]},  # behind the cube, partly hidden by it
    {"mesh": "icosphere:2", "translate": [0.2, -0.8, 0.7], "normals": 15.0, "material": {"ka": 0.05}},
]


def _scene(models: list[dict], shading: str = "phong", **extra) -> Scene:
    doc = {"image": {"width": SIZE, "height": SIZE}, "camera": CAMERA, "models": models,
           "material": {"ks": 0.4}, "shading": {"model": shading}, **extra}
    return parse_scene(doc, "<test>")


def _composite(frames):
    """The nearest model's pixel, the earlier one at equal depth."""
    depth = np.stack([np.where(f.covered, f.depth, np.inf) for f in frames])
    nearest = np.argmin(depth, axis=0)  # the first of equal minima
    rgb = np.take_along_axis(np.stack([f.rgb for f in frames]), nearest[None, :, :, None], axis=0)[0]
    covered = np.any([f.covered for f in frames], axis=0)
    return np.where(covered[..., None], rgb, 0.0), covered, np.where(covered, depth.min(axis=0), 1.0)


@pytest.mark.parametrize("options", [{}, {"primitive": "polygons"}, {"precision": "float32"}],
                         ids=["triangles", "polygons", "float32"])
@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_several_models_are_the_composite_of_each_rendered_alone(shading, options):
    options = CpuOptions(**options)
    frame = render(prepare(_scene(MODELS, shading)), options)
    alone = [render(prepare(_scene([m], shading)), options) for m in MODELS]
    intensity, covered, depth = _composite(alone)
    assert np.array_equal(frame.covered, covered)
    assert np.array_equal(frame.rgb, intensity)
    assert np.array_equal(frame.depth, depth)
    # Each model shows somewhere, and the others hide part of the dodecahedron.
    shown = [np.count_nonzero((f.depth == frame.depth) & f.covered) for f in alone]
    assert all(n > 100 for n in shown)
    assert shown[1] < np.count_nonzero(alone[1].covered)


def test_each_model_is_shaded_with_its_own_material():
    # The same dodecahedron twice, side by side, one with Kd 0.9: it is
    # brighter by 0.4 * Ip * (N.L), 0 to 0.4 (faces nearly towards the light).
    models = [{"translate": [-1.1, 0.0, 0.0]}, {"translate": [1.1, 0.0, 0.0], "material": {"kd": 0.9}}]
    frame = render(prepare(_scene(models)))
    plain = render(prepare(_scene([models[0]])))
    bright = render(prepare(_scene([models[1]])))
    assert np.array_equal(frame.rgb, np.where(plain.covered[..., None], plain.rgb, bright.rgb))
    matte = render(prepare(_scene([{**models[1], "material": {"kd": 0.5}}])))
    gain = (bright.rgb - matte.rgb)[bright.covered]
    assert gain.min() >= 0 and 0.35 < gain.max() <= 0.4 + EXACT_TOL


def test_at_equal_depth_the_earlier_model_keeps_the_pixel():
    # One mesh drawn twice in the same place: LESS lets only the first through.
    models = [{"material": {"kd": 0.1}}, {"material": {"kd": 0.9}}]
    frame = render(prepare(_scene(models)))
    first = render(prepare(_scene(models[:1])))
    assert np.array_equal(frame.rgb, first.rgb)


def test_edge_pixels_cover_every_models_edges():
    _, geometry = render_with_geometry(prepare(_scene(MODELS)))
    alone = [render_with_geometry(prepare(_scene([m])))[1] for m in MODELS]
    edges = geometry.edge_pixels(SIZE, SIZE, EDGE_MARGIN)
    assert np.array_equal(edges, np.any([g.edge_pixels(SIZE, SIZE, EDGE_MARGIN) for g in alone], axis=0))


def test_a_prepared_scene_of_several_models_has_no_single_mesh():
    prepared = prepare(_scene(MODELS))
    assert [m.mesh.name for m in prepared.models] == ["cube", "dodecahedron", "icosphere:2"]
    for one_model_only in ("mesh", "transforms", "lighting"):
        with pytest.raises(ValueError, match="3 models"):
            getattr(prepared, one_model_only)
    assert prepare(_scene(MODELS[:1])).mesh is prepared.models[0].mesh


def test_vertex_inputs_may_be_given_per_model():
    from phongref.cpu_ref.geometry import vertex_inputs
    from phongref.cpu_ref.programs import program

    prepared = prepare(_scene(MODELS))
    inputs = [vertex_inputs(m.mesh, program("phong").attributes) for m in prepared.models]
    assert np.array_equal(render(prepared, inputs=inputs).rgb, render(prepared).rgb)
    with pytest.raises(ValueError, match="3 models"):
        render(prepared, inputs=inputs[:2])


# --- normals per model ------------------------------------------------------------

# The cube turned 45 degrees about Y shows two faces, normals (+-sqrt(1/2), 0,
# sqrt(1/2)); lit from far along +z with Ka 0.2, Kd 0.5, Ks 0 each is one value:
# 0.2 + 0.5 cos(45 degrees).
FACE_LIT = 0.2 + 0.5 * math.cos(math.radians(45.0))


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_a_cube_with_face_normals_is_lit_flat_as_the_flat_model_lights_it(shading):
    doc = {"image": {"width": SIZE, "height": SIZE},
           "model": {"mesh": "cube", "rotate": [0.0, 45.0, 0.0], "normals": "face"},
           "material": {"ka": 0.2, "kd": 0.5, "ks": 0.0},
           "lights": {"points": [{"position": [0.0, 0.0, 1e6]}]},
           "shading": {"model": shading}}
    frame = render(prepare(parse_scene(doc, "<test>")))
    flat = render(prepare(parse_scene({**doc, "shading": {"model": "flat"}}, "<test>")))
    assert np.array_equal(frame.covered, flat.covered) and frame.covered.sum() > 1000
    lit = frame.rgb[frame.covered]
    assert np.abs(lit - FACE_LIT).max() < FAR_LIGHT_TOL
    assert np.abs(lit - flat.rgb[flat.covered]).max() < FAR_LIGHT_TOL
    if shading != "flat":  # averaged normals bend across each face: no longer one value
        smooth = render(prepare(parse_scene({**doc, "model": {**doc["model"], "normals": "averaged"}}, "<test>")))
        assert np.abs(smooth.rgb[smooth.covered] - FACE_LIT).max() > BENT_NORMALS_MIN_DIFF


def test_a_model_behind_the_eye_draws_nothing_and_changes_nothing():
    behind = {"translate": [0.0, 0.0, 12.0]}  # the eye is at z = 6, looking down -z
    for options in (CpuOptions(), CpuOptions(evaluation="incremental")):
        frame = render(prepare(_scene([behind, MODELS[1], behind])), options)
        alone = render(prepare(_scene([MODELS[1]])), options)
        assert np.array_equal(frame.rgb, alone.rgb) and frame.covered.any()


def test_one_coloured_model_makes_every_model_render_in_colour():
    grey_model = {"mesh": "cube", "translate": [-0.8, 0.0, 0.0]}
    red_model = {"mesh": "dodecahedron", "translate": [0.8, 0.0, 0.0], "material": {"kd": [0.9, 0.1, 0.1]}}
    both = prepare(_scene([grey_model, red_model]))
    assert both.channels == 3 and all(m.lighting.channels == 3 for m in both.models)
    frame = render(both)
    grey_alone = render(prepare(_scene([grey_model])))
    assert grey_alone.rgb.strides[-1] == 0  # the grey path: R broadcast into G and B
    # The grey model comes out the same whichever path it is lit on.
    mask = grey_alone.covered & frame.covered & (frame.rgb[..., 0] == frame.rgb[..., 1])
    assert mask.sum() > 100 and np.array_equal(frame.rgb[mask], grey_alone.rgb[mask])
    assert np.any(frame.rgb[..., 0] != frame.rgb[..., 1])
