"""The GLSL programs against the CPU reference, pixel by pixel, and the frame conventions."""

import dataclasses
import importlib.resources
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref.output import Frame, write_image
from phongref.cpu_ref.pipeline import prepare
from phongref.cpu_ref.pipeline import render as cpu_render
from phongref.cpu_ref.scene import Model
from phongref.cpu_ref.scene_file import parse_scene
from phongref.gpu.programs import program_for
from phongref.gpu.render import render as gpu_render
from phongref.seed.suite import COLOUR, INTERPOLATIONS, MODELS, SEED_DEMOS, VARIED, scene_doc, write_objs

# The project's agreement target.  llvmpipe shades in float32 (a few ULP per
# operation, pow = exp2(n * log2 x)), the reference in float64; (R.V)^n turns
# the relative error of R.V into n times that.  Measured over every case in
# this file at 128x128 (Mesa 22.3.6 llvmpipe): Phong 4.6e-5 (n = 800, screen),
# 2.6e-5 (n = 800, perspective), <= 2.3e-5 otherwise; Gouraud <= 3.8e-6;
# flat <= 5e-6.  Colour scenes (COLOUR) are held to the same bound in each
# channel: every channel takes the grey path's operations with its own values.
# Measured at 128x128, worst channel: Phong 1.4e-5 (B), Gouraud 1.0e-6 (R),
# flat 1.1e-7 (R); at 512x512 Phong 2.1e-5.
AGREEMENT_TOL = 1e-4

# Depth is not a pass criterion; this bound catches a wrong convention (NDC
# instead of window depth, 1 - z, no flip).  The depth buffer is float32
# (6e-8 steps near 1) and llvmpipe's window positions are float32: on faces seen at
# grazing angles the depth gradient times a ~1e-5 px position error dominates;
# measured worst 7e-6, where the gradient is 0.37 per pixel.
DEPTH_TOL = 1e-4

# A wrong shader (normal not renormalized, R mirrored the wrong way) must miss
# by far more than the tolerance.  Measured on the seed's scene at 128x128:
# 0.50 for both (the highlight's (R.V)^100 collapses).
WRONG_SHADER_MIN_DIFF = 100 * AGREEMENT_TOL

SIZE = 128


def _scene(doc: dict, model: str, interpolation: str, base_dir: Path | None = None):
    return parse_scene(scene_doc(doc, model, interpolation, SIZE), "<test>", base_dir)


def _save(folder: Path, gpu: Frame, cpu: Frame) -> None:
    """Result, reference and a magnified diff (x 1/AGREEMENT_TOL) for a failing case."""
    write_image(gpu, folder / "gpu.exr")
    write_image(cpu, folder / "cpu.exr")
    diff = np.abs(gpu.rgb - cpu.rgb) / AGREEMENT_TOL
    write_image(Frame(diff, np.maximum(gpu.alpha, cpu.alpha), cpu.depth), folder / "diff_x1e4.exr")


def assert_agrees(gpu: Frame, cpu: Frame, folder: Path) -> np.ndarray:
    """Same coverage, |GPU - CPU| < AGREEMENT_TOL in each channel on covered pixels;
    returns the (3,) max per channel R, G, B."""
    covered = cpu.covered
    diff = np.abs(gpu.rgb.astype(np.float64) - cpu.rgb)[covered]  # (N, 3)
    depth_diff = np.abs(gpu.depth.astype(np.float64) - cpu.depth)[covered]
    ok = (np.array_equal(gpu.covered, covered) and np.all(np.isfinite(gpu.rgb))
          and diff.max() < AGREEMENT_TOL and depth_diff.max() < DEPTH_TOL)
    if not ok:
        _save(folder, gpu, cpu)
    assert np.array_equal(gpu.covered, covered), f"{np.sum(gpu.covered != covered)} pixels differ in coverage"
    assert np.all(np.isfinite(gpu.rgb))
    channel_diff = np.where(covered[..., None], np.abs(gpu.rgb - cpu.rgb), 0)
    worst = np.unravel_index(np.argmax(channel_diff), channel_diff.shape)
    assert diff.max() < AGREEMENT_TOL, f"max |GPU - CPU| {diff.max():.3g} at row, col, channel {worst}; images in {folder}"
    assert depth_diff.max() < DEPTH_TOL, f"max depth difference {depth_diff.max():.3g}"
    return diff.max(axis=0)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("demo", SEED_DEMOS)
def test_seed_demo_matches_cpu_reference(gl_context, tmp_path, demo, model, interpolation):
    prepared = prepare(_scene(SEED_DEMOS[demo], model, interpolation))
    assert_agrees(gpu_render(prepared, gl_context), cpu_render(prepared), tmp_path)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", VARIED)
def test_varied_scene_matches_cpu_reference(gl_context, tmp_path, case, model, interpolation):
    prepared = prepare(_scene(VARIED[case], model, interpolation, write_objs(tmp_path)))
    assert_agrees(gpu_render(prepared, gl_context), cpu_render(prepared), tmp_path)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", COLOUR)
def test_colour_scene_matches_cpu_reference_channel_by_channel(gl_context, tmp_path, case, model, interpolation):
    prepared = prepare(_scene(COLOUR[case], model, interpolation))
    assert prepared.lighting.channels == 3
    gpu, cpu = gpu_render(prepared, gl_context), cpu_render(prepared)
    worst = assert_agrees(gpu, cpu, tmp_path)  # per channel, the grey scenes' bound
    assert worst.shape == (3,)
    # The channels really differ: a renderer that copied R into G and B would fail.
    covered = cpu.covered
    for a, b in ((0, 1), (1, 2), (0, 2)):
        assert np.abs(gpu.rgb[..., a] - gpu.rgb[..., b])[covered].max() > WRONG_SHADER_MIN_DIFF


@pytest.mark.parametrize("model", MODELS)
def test_grey_scenes_give_r_equal_g_equal_b_exactly_on_both_renderers(gl_context, model):
    # Scalars and grey triples alike: each channel takes the same operations on the same values.
    for doc in ({}, {"material": {"kd": [0.4, 0.4, 0.4]}, "lights": {"ia": [0.5, 0.5, 0.5]}}):
        prepared = prepare(_scene(doc, model, "perspective"))
        assert prepared.lighting.channels == 1
        for frame in (gpu_render(prepared, gl_context), cpu_render(prepared)):
            assert frame.covered.any()
            assert np.array_equal(frame.rgb[..., 0], frame.rgb[..., 1])
            assert np.array_equal(frame.rgb[..., 0], frame.rgb[..., 2])


@pytest.mark.parametrize("model", MODELS)
def test_geometry_clipped_at_the_image_borders_matches_cpu_reference(gl_context, tmp_path, model):
    # The eye close enough that the solid overflows every border, so GL clips
    # triangles against two planes.  Perspective-correct only: llvmpipe (Mesa
    # 22.3, draw_pipe_clip.c) computes a noperspective varying at a vertex made
    # by the second plane as 0/0 when the clipped edge lies on the first plane
    # (Gouraud: NaN in 1345 of 16384 pixels here; Phong: off by up to 0.41).
    # The screen-linear route through smooth varyings below shows that the
    # reference is right there.
    doc = {"camera": {"cop": 1.5}, "model": {"rotate": [5.0, 5.0, 0.0]}}
    prepared = prepare(_scene(doc, model, "perspective"))
    assert_agrees(gpu_render(prepared, gl_context), cpu_render(prepared), tmp_path)


# Three overlapping models, each with its own placement, normals and material
# (one of them coloured, so the frame is lit in colour).
THREE_MODELS = {"models": [
    {"mesh": "cube", "rotate": [20.0, 30.0, 0.0], "translate": [-0.8, 0.2, 0.0], "normals": "face",
     "material": {"kd": [0.9, 0.5, 0.2], "ks": 0.2, "n": 10.0}},
    {"rotate": [10.0, 0.0, 40.0], "translate": [0.6, 0.0, -1.0]},
    {"mesh": "icosphere:2", "translate": [0.2, -0.8, 0.7], "normals": 15.0, "material": {"ka": 0.05, "n": 400.0}},
], "lights": {"points": [{"position": [2.0, 3.0, 5.0]}, {"position": [-4.0, 0.0, 3.0], "ip": 0.6}]}}

# An OBJ cube whose smoothing groups make two faces round off into each
# other, two more into each other, and leave the last two flat.
GROUPED_CUBE_OBJ = (
    "v -1 -1 -1\nv -1 -1 1\nv -1 1 -1\nv -1 1 1\nv 1 -1 -1\nv 1 -1 1\nv 1 1 -1\nv 1 1 1\n"
    "s 1\nf 1 2 4 3\nf 2 6 8 4\n"
    "s 2\nf 5 7 8 6\nf 3 4 8 7\n"
    "s off\nf 1 3 7 5\nf 1 5 6 2\n"
)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
@pytest.mark.parametrize("model", MODELS)
def test_several_models_match_cpu_reference(gl_context, tmp_path, model, interpolation):
    prepared = prepare(_scene(THREE_MODELS, model, interpolation))
    assert len(prepared.models) == 3 and prepared.channels == 3
    assert_agrees(gpu_render(prepared, gl_context), cpu_render(prepared), tmp_path)


@pytest.mark.parametrize("normals", ["averaged", "face", 60.0])
@pytest.mark.parametrize("model", MODELS)
def test_smoothing_groups_and_normals_modes_match_cpu_reference(gl_context, tmp_path, model, normals):
    (tmp_path / "grouped.obj").write_text(GROUPED_CUBE_OBJ)
    doc = {"models": [{"mesh": "grouped.obj", "rotate": [30.0, 40.0, 0.0], "normals": normals},
                      {"mesh": "grouped.obj", "rotate": [-30.0, 200.0, 0.0], "translate": [0.0, 0.0, -3.0]}],
           "camera": {"cop": 8.0}}
    prepared = prepare(_scene(doc, model, "perspective", tmp_path))
    assert_agrees(gpu_render(prepared, gl_context), cpu_render(prepared), tmp_path)


def test_the_gpu_keeps_the_earlier_model_at_equal_depth(gl_context, tmp_path):
    doc = {"models": [{"material": {"kd": 0.1}}, {"material": {"kd": 0.9}}]}
    both = gpu_render(prepare(_scene(doc, "phong", "perspective")), gl_context)
    first = gpu_render(prepare(_scene({"models": doc["models"][:1]}, "phong", "perspective")), gl_context)
    assert np.array_equal(both.rgb, first.rgb)


def test_models_sharing_a_mesh_share_its_vertex_array(gl_context):
    from phongref.cpu_ref.mesh_type import Mesh
    from phongref.cpu_ref.solids import cube
    from phongref.gpu import render as gpu_module

    c = cube()
    box = Mesh("box", c.positions, c.indices, c.offsets, c.corner_normals)  # a mesh no other test draws
    scene = _scene({}, "gouraud", "perspective")
    scene = dataclasses.replace(scene, models=(Model(mesh=box), Model(mesh=box, translate=(1.0, 0.0, 0.0))))
    gpu_render(prepare(scene), gl_context)
    cache = gpu_module._RESOURCES[gl_context].geometry
    assert sum(g.mesh is box for g in cache.values()) == 1


def test_framebuffers_of_many_image_sizes_stay_bounded(gl_context):
    from phongref.gpu.render import MAX_CACHED_TARGETS, cached_targets, gl_object_counts

    scene = _scene({}, "gouraud", "perspective")
    counts = []
    for k in range(4 * MAX_CACHED_TARGETS):
        sized = scene.with_overrides(image={"width": 8 + 3 * k, "height": 9 + 3 * k})
        gpu_render(prepare(sized), gl_context)
        assert len(cached_targets(gl_context)) <= MAX_CACHED_TARGETS
        counts.append(gl_object_counts(gl_context))
    assert cached_targets(gl_context)[-1] == (8 + 3 * k, 9 + 3 * k)
    # Once the cache is full, each new size releases the oldest: no GL object count grows.
    assert all(c == counts[MAX_CACHED_TARGETS] for c in counts[MAX_CACHED_TARGETS:]), counts
    assert gl_context.error == "GL_NO_ERROR"


def test_a_cached_size_renders_again_into_the_same_framebuffer(gl_context):
    from phongref.gpu import render as gpu_module
    from phongref.gpu.render import gl_object_counts

    prepared = prepare(_scene({}, "gouraud", "perspective").with_overrides(image={"width": 11, "height": 7}))
    first = gpu_render(prepared, gl_context)
    fbo = gpu_module._RESOURCES[gl_context].targets[11, 7].fbo
    before = gl_object_counts(gl_context)
    second = gpu_render(prepared, gl_context)
    assert gpu_module._RESOURCES[gl_context].targets[11, 7].fbo is fbo and gl_object_counts(gl_context) == before
    assert np.array_equal(first.rgb, second.rgb)


SCREEN_LINEAR_GOURAUD_VERT = """#version 330 core
// Gouraud with I interpolated screen-linearly through a smooth varying:
// perspective-correct interpolation of I * w, times the interpolated 1/w.
#include "lighting.glsl"
uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform mat4 u_view_projection;
in vec3 in_position;
in vec3 in_normal;
smooth out vec3 v_intensity_w;
void main()
{
    vec4 world = u_model * vec4(in_position, 1.0);
    gl_Position = u_view_projection * world;
    v_intensity_w = intensity(world.xyz, normalize(u_normal_matrix * in_normal)) * gl_Position.w;
}
"""
SCREEN_LINEAR_GOURAUD_FRAG = """#version 330 core
smooth in vec3 v_intensity_w;
out vec4 frag_color;
void main()
{
    vec3 I = v_intensity_w * gl_FragCoord.w;
    frag_color = vec4(I, 1.0);
}
"""


def test_user_shaders_with_packaged_lighting_match_cpu_reference_on_clipped_geometry(gl_context, tmp_path):
    vert, frag = tmp_path / "screen.vert", tmp_path / "screen.frag"
    vert.write_text(SCREEN_LINEAR_GOURAUD_VERT)
    frag.write_text(SCREEN_LINEAR_GOURAUD_FRAG)
    doc = {"camera": {"cop": 1.5}, "model": {"rotate": [5.0, 5.0, 0.0]}}
    prepared = prepare(_scene(doc, "gouraud", "screen"))
    assert_agrees(gpu_render(prepared, gl_context, vert=vert, frag=frag), cpu_render(prepared), tmp_path)


def _phong_with(tmp_path: Path, frag_text: str, lighting_text: str | None = None) -> Path:
    """A user Phong fragment shader in tmp_path, with a lighting.glsl of its own if given."""
    if lighting_text is not None:
        (tmp_path / "lighting.glsl").write_text(lighting_text)
    frag = tmp_path / "wrong.frag"
    frag.write_text(frag_text)
    return frag


# A user Phong fragment shader; N is filled in.
PHONG_FRAG = """#version 330 core
#include "lighting.glsl"
INTERP in vec3 v_position;
INTERP in vec3 v_normal;
out vec4 frag_color;
void main()
{
    vec3 I = intensity(v_position, N);
    frag_color = vec4(I, 1.0);
}
"""


def _wrong_shader_diff(gl_context, frag: Path) -> float:
    prepared = prepare(_scene({}, "phong", "perspective"))
    gpu, cpu = gpu_render(prepared, gl_context, frag=frag), cpu_render(prepared)
    assert np.array_equal(gpu.covered, cpu.covered)
    return float(np.abs(gpu.rgb - cpu.rgb)[cpu.covered].max())


def test_normal_not_renormalized_differs_from_cpu_reference(gl_context, tmp_path):
    # Interpolated normals are shorter than 1.
    frag = _phong_with(tmp_path, PHONG_FRAG.replace("N)", "v_normal)"))
    assert _wrong_shader_diff(gl_context, frag) > WRONG_SHADER_MIN_DIFF


def test_reflection_vector_with_wrong_sign_differs_from_cpu_reference(gl_context, tmp_path):
    lighting = importlib.resources.files("phongref.shaders").joinpath("lighting.glsl").read_text()
    right = "vec3 R = 2.0 * NdotL * N - L;"
    assert right in lighting
    frag = _phong_with(tmp_path, PHONG_FRAG.replace("N)", "normalize(v_normal))"),
                       lighting.replace(right, "vec3 R = L - 2.0 * NdotL * N;"))
    assert _wrong_shader_diff(gl_context, frag) > WRONG_SHADER_MIN_DIFF


def test_interpolation_define_changes_the_phong_image(gl_context):
    # Perspective-correct and screen-linear interpolation of the same scene
    # differ by 0.028 here (measured); the define must reach the varyings.
    smooth = gpu_render(prepare(_scene({}, "phong", "perspective")), gl_context)
    linear = gpu_render(prepare(_scene({}, "phong", "screen")), gl_context)
    assert np.abs(smooth.rgb - linear.rgb).max() > WRONG_SHADER_MIN_DIFF


def test_row_zero_is_the_top_of_the_view(gl_context):
    frame = gpu_render(prepare(_scene({"model": {"translate": [0.0, 1.2, 0.0]}}, "flat", "perspective")), gl_context)
    rows = np.nonzero(frame.covered.any(axis=1))[0]
    assert rows.max() < SIZE // 2  # moved up (+y): only the top half is covered


def test_background_is_black_transparent_and_far(gl_context):
    frame = gpu_render(prepare(_scene({}, "phong", "perspective")), gl_context)
    background = ~frame.covered
    assert background.any() and frame.covered.any()
    assert np.all(frame.rgb[background] == 0) and np.all(frame.alpha[background] == 0)
    assert np.all(frame.depth[background] == 1)
    assert np.all(frame.alpha[frame.covered] == 1)
    assert frame.rgb.dtype == frame.alpha.dtype == frame.depth.dtype == np.float32


def test_ambient_only_without_lights(gl_context):
    frame = gpu_render(prepare(_scene({"lights": {"points": []}}, "phong", "perspective")), gl_context)
    # I = Ia * Ka = 1.0 * 0.2, one float32 multiplication.
    assert np.all(frame.rgb[frame.covered] == np.float32(1.0) * np.float32(0.2))


def test_second_render_is_a_warm_frame_with_the_same_image(gl_context):
    prepared = prepare(_scene({}, "phong", "perspective"))
    first = gpu_render(prepared, gl_context)
    program = program_for(gl_context, prepared.scene)
    second = gpu_render(prepared, gl_context)
    assert program_for(gl_context, prepared.scene) is program  # compiled once
    assert np.array_equal(first.rgb, second.rgb)
    assert np.array_equal(first.depth, second.depth)
    assert gl_context.error == "GL_NO_ERROR"


def test_depth_is_a_32_bit_float_texture(gl_context):
    import ctypes

    from phongref.gpu.context import gl_function
    from phongref.gpu.render import GL_DEPTH_COMPONENT32F, GL_TEXTURE_2D, _float_depth_texture

    depth = _float_depth_texture(gl_context, 4, 4)
    bind = gl_function(gl_context, "glBindTexture", None, ctypes.c_uint, ctypes.c_uint)
    query = gl_function(gl_context, "glGetTexLevelParameteriv", None, ctypes.c_uint, ctypes.c_int, ctypes.c_uint,
                        ctypes.POINTER(ctypes.c_int))
    internal_format = ctypes.c_int()
    bind(GL_TEXTURE_2D, depth.glo)
    query(GL_TEXTURE_2D, 0, 0x1003, ctypes.byref(internal_format))  # GL_TEXTURE_INTERNAL_FORMAT
    bind(GL_TEXTURE_2D, 0)
    assert internal_format.value == GL_DEPTH_COMPONENT32F
    assert gl_context.error == "GL_NO_ERROR"


def _own_stages(tmp_path: Path, model: str) -> tuple[Path, Path]:
    """A built-in model's shader files copied as a user's (their includes found in the package)."""
    from phongref.gpu.programs import PROGRAM_FILES

    shaders = importlib.resources.files("phongref.shaders")
    paths = []
    for name in PROGRAM_FILES[model]:
        paths.append(tmp_path / name)
        paths[-1].write_text(shaders.joinpath(name).read_text())
    return paths[0], paths[1]


GREY_CASES = [
    ("phong", "perspective", {}),
    ("gouraud", "screen", {"shading": {"cull": False}, "model": {"rotate": [30.0, 40.0, 0.0]}}),
    ("flat", "perspective", {"camera": {"depth": "reversed"}}),
    ("phong", "screen", {"camera": {"cop": 1.5}, "model": {"rotate": [5.0, 5.0, 0.0]}}),  # clipped by the image
]


def test_grey_cases_have_background():
    """Coverage from depth is tested on background pixels too (all but the clipped case have some)."""
    for model, interpolation, doc in GREY_CASES[:3]:
        assert not cpu_render(prepare(_scene(doc, model, interpolation))).covered.all()


@pytest.mark.parametrize("model, interpolation, doc", GREY_CASES)
def test_grey_frame_read_from_one_channel_is_the_four_channel_frame(gl_context, tmp_path, model, interpolation, doc):
    """A grey scene of a built-in model is read from an R32F target with coverage from depth:
    bit for bit the frame the RGBA32F target gives when the same shaders come as user files."""
    from phongref.gpu import render as gpu_module

    prepared = prepare(_scene(doc, model, interpolation))
    assert prepared.channels == 1
    grey = gpu_render(prepared, gl_context)
    assert gpu_module._RESOURCES[gl_context].targets[SIZE, SIZE].grey_fbo is not None
    vert, frag = _own_stages(tmp_path, model)
    full = gpu_render(prepared, gl_context, vert=vert, frag=frag)
    assert full.covered.sum() > 500
    for name in ("rgb", "alpha", "depth"):
        a, b = getattr(grey, name), getattr(full, name)
        assert a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b), name
    assert gl_context.error == "GL_NO_ERROR"


def test_colour_scenes_and_user_shaders_read_three_channels(gl_context, tmp_path):
    """Only a built-in program's grey frame drops G and B: a user shader may make colour of grey light."""
    from phongref.gpu import render as gpu_module

    colour = prepare(_scene({"material": {"kd": [0.5, 0.3, 0.1]}, "image": {"width": 41, "height": 43}},
                            "phong", "perspective"))
    frame = gpu_render(colour, gl_context)
    assert gpu_module._RESOURCES[gl_context].targets[41, 43].grey_fbo is None
    assert not np.array_equal(frame.rgb[..., 0], frame.rgb[..., 2])
    tinted = _phong_with(tmp_path, PHONG_FRAG.replace("N)", "normalize(v_normal))").replace(
        "vec4(I, 1.0)", "vec4(I.r, 0.5 * I.g, I.b, 1.0)"))
    grey = prepare(_scene({"image": {"width": 37, "height": 39}}, "phong", "perspective"))
    frame = gpu_render(grey, gl_context, frag=tinted)
    assert gpu_module._RESOURCES[gl_context].targets[37, 39].grey_fbo is None
    covered = frame.covered
    np.testing.assert_array_equal(frame.rgb[..., 1][covered], np.float32(0.5) * frame.rgb[..., 0][covered])
