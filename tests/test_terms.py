"""Only what the scene uses: zero-coefficient terms are not evaluated, the CPU
reference interpolates only the varyings the model reads, grey scenes carry one
channel, and Gouraud lights each shared vertex once.  Skipping never changes a
value: the CPU with the skips equals the CPU without them, and the GPU agrees
with the CPU as ``check`` requires."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cpu_ref import lighting, pipeline, programs
from phongref.runtime.errors import InputError
from phongref.cpu_ref.geometry import Primitives, VertexInputs
from phongref.cpu_ref.normals import fan_triangles
from phongref.cpu_ref.pipeline import RasterTarget, prepare, render
from phongref.gpu.programs import expand, package_file, program_for, scene_defines

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SIZE = {"width": 48, "height": 48}

# (material, lights) -> the defines it must get; None: the seed's one light.
CASES = {
    "seed": ({}, None, set()),
    "kd0": ({"kd": 0.0}, None, {"NO_DIFFUSE"}),
    "ks0": ({"ks": 0.0}, None, {"NO_SPECULAR"}),
    "kd0ks0": ({"kd": 0.0, "ks": 0.0}, None, {"NO_DIFFUSE", "NO_SPECULAR", "AMBIENT_ONLY"}),
    "nolights": ({}, [], {"AMBIENT_ONLY"}),
    "kd_one_channel": ({"kd": [0.0, 0.0, 0.4]}, None, set()),  # zero in R and G only: evaluated
    "colour": ({"kd": [0.5, 0.3, 0.2], "ks": 0.0}, None, {"NO_SPECULAR"}),
}
SKIPS = {"NO_DIFFUSE", "NO_SPECULAR", "AMBIENT_ONLY"}


def _doc(case: str, shading: str = "phong", **extra) -> dict:
    material, lights, _ = CASES[case]
    doc = {"image": SIZE, "material": material, "shading": {"model": shading}, **extra}
    if lights is not None:
        doc["lights"] = {"points": lights}
    return doc


def _without_skips(prepared):
    """The same scene with every term evaluated on the CPU (LightingUniforms.skip_zero_terms False)."""
    models = tuple(dataclasses.replace(m, lighting=dataclasses.replace(m.lighting, skip_zero_terms=False))
                   for m in prepared.models)
    return dataclasses.replace(prepared, models=models)


# --- the generated GLSL ---------------------------------------------------------------

@pytest.mark.parametrize("case", sorted(CASES))
def test_a_zero_coefficient_defines_its_skip_and_the_compiler_drops_the_term(case, gl_context):
    expected = CASES[case][2]
    for model in ("phong", "gouraud", "flat"):
        scene = phongref.load_scene(_doc(case, model))
        assert {k for k, _ in scene_defines(scene)} & SKIPS == expected
        stage = "phong.frag" if model == "phong" else f"{model}.vert"
        text = expand(package_file(stage), scene_defines(scene)).text
        for define in SKIPS:
            assert (f"#define {define} 1" in text.splitlines()) == (define in expected)
        # The code is inactive: the uniforms only the skipped terms read are not in the linked program.
        active = program_for(gl_context, scene).uniforms
        assert ("u_Kd" in active) == ("NO_DIFFUSE" not in expected and "AMBIENT_ONLY" not in expected)
        assert ("u_n" in active) == ("u_Ks" in active) == ("NO_SPECULAR" not in expected
                                                          and "AMBIENT_ONLY" not in expected)
        if "AMBIENT_ONLY" in expected:  # no light loop, no V, no normal
            assert active == {"u_Ia", "u_Ka", "u_model", "u_view_projection"}
            assert program_for(gl_context, scene).attributes == ("in_position",)


def test_a_term_is_skipped_only_when_zero_on_every_model():
    both = phongref.load_scene({"models": [{"mesh": "cube", "material": {"kd": 0.0}},
                                           {"mesh": "cube", "material": {"kd": [0.0, 0.1, 0.0]}}]})
    assert "NO_DIFFUSE" not in dict(scene_defines(both))
    # The CPU switches are per model: the first skips its diffuse term, the second does not.
    assert [m.lighting.diffuse_on for m in prepare(both).models] == [False, True]
    none = phongref.load_scene({"models": [{"mesh": "cube", "material": {"kd": 0.0}},
                                           {"mesh": "cube", "material": {"kd": [0.0, 0.0, 0.0]}}]})
    assert "NO_DIFFUSE" in dict(scene_defines(none))


@pytest.mark.parametrize("define", sorted(SKIPS))
def test_the_skip_defines_come_from_the_scene_and_cannot_be_given(define):
    """Given by hand on a lit scene, one would drop on the GPU a term the CPU computes."""
    with pytest.raises(InputError, match=f"{define}: is set from the scene"):
        phongref.load_scene({"defines": {define: True}})
    assert dict(phongref.load_scene({"defines": {"MY_SKIP": True}}).defines) == {"MY_SKIP": "1"}


# --- the CPU kernel ---------------------------------------------------------------------

def _kernel(diffuse_on, specular_on, u_Kd=0.0, u_light_ip=1.0, N=(0.0, 0.0, 1.0)):
    """The lighting kernel at one point in front of one light, with the switches given."""
    P = np.zeros((1, 3))
    I = np.empty((1, 1))
    lighting._intensity_batch(P, np.array([N]), np.array([0.0, 0.0, 5.0]), np.array([[0.0, 1.0, 4.0]]),
                              np.array([[u_light_ip]]), (1.0,), (0.2,), (u_Kd,), (0.5,), 100.0, False, True,
                              diffuse_on, specular_on, False, np.float64, I, lighting.BAND[np.dtype(np.float64)],
                              0.0, 0.0, None)
    return I[0, 0]


def test_the_kernel_switches_leave_the_skipped_terms_unevaluated():
    nan = float("nan")
    # A NaN that only the diffuse term reads stays out while it is switched off, and shows when on.
    assert np.isfinite(_kernel(False, True, u_Kd=nan)) and np.isnan(_kernel(True, True, u_Kd=nan))
    # Both off: no light loop (a NaN intensity Ip does not show), and N is not read.
    assert _kernel(False, False, u_light_ip=nan, N=(nan, nan, nan)) == 1.0 * 0.2
    assert np.isnan(_kernel(False, True, u_light_ip=nan))


@pytest.mark.parametrize("case", ["kd0", "ks0", "kd0ks0", "seed", "kd_one_channel"])
def test_the_cpu_passes_the_scene_switches_to_the_kernel(case, monkeypatch):
    seen = []
    kernel = lighting._intensity_batch
    monkeypatch.setattr(lighting, "_intensity_batch", lambda *a: (seen.append(a[12:14]), kernel(*a))[1])
    render(prepare(phongref.load_scene(_doc(case))))
    material = CASES[case][0]
    diffuse, specular = np.any(np.asarray(material.get("kd", 0.5)) != 0), material.get("ks", 0.5) != 0
    assert seen and set(seen) == {(diffuse, specular)}


@pytest.mark.parametrize("options", [{}, {"precision": "float32"}])
@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_skipping_a_term_leaves_the_cpu_image_bit_for_bit_the_same(case, model, options):
    prepared = prepare(phongref.load_scene(_doc(case, model, model={"rotate": [20.0, 30.0, 0.0]})))
    skipped = render(prepared, pipeline.CpuOptions(**options))
    full = render(_without_skips(prepared), pipeline.CpuOptions(**options))
    assert skipped.covered.any() and np.array_equal(skipped.rgb, full.rgb)


def test_ambient_only_phong_equals_the_program_that_interpolates_the_normal(monkeypatch):
    scene = phongref.load_scene(_doc("kd0ks0", model={"rotate": [20.0, 30.0, 0.0]}))
    prepared = prepare(scene)
    skipped = render(prepared)
    full_defines = {k: v for k, v in scene_defines(scene) if k != "AMBIENT_ONLY"}
    monkeypatch.setattr(pipeline, "program", lambda s, channels: programs.Phong(channels, full_defines))
    full = render(_without_skips(prepared))
    assert skipped.covered.any() and np.array_equal(skipped.rgb, full.rgb)
    assert np.all(skipped.rgb[skipped.covered] == 0.2)  # Ia Ka, nothing else


# --- GPU against CPU ---------------------------------------------------------------------

@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_the_gpu_agrees_with_the_cpu_with_the_terms_skipped(case, model):
    doc = _doc(case, model, model={"rotate": [20.0, 30.0, 0.0]})
    cpu = phongref.render(doc, "cpu")
    result = phongref.compare(phongref.render(doc, "gpu"), cpu)
    assert result.passed and result.covered == cpu.coverage.sum() > 100


@pytest.mark.parametrize("example", ["blinn", "toon", "oren_nayar"])
@pytest.mark.parametrize("material", [{"ks": 0.0}, {"kd": 0.0}, {"kd": 0.0, "ks": 0.0}])
def test_user_models_get_the_defines_and_still_agree(example, material):
    """A user program is compiled with the same defines (documented for user shaders);
    one that ignores them computes the zero terms itself, and still agrees with its twin."""
    scene = phongref.load_scene(EXAMPLES / example / "scene.toml").with_overrides(material=material, image=SIZE)
    defines = {k for k, _ in scene_defines(scene)}
    assert ("NO_DIFFUSE" in defines) == ("kd" in material)
    assert ("AMBIENT_ONLY" in defines) == ("NO_DIFFUSE" in defines and "NO_SPECULAR" in defines)
    cpu = phongref.render(scene, "cpu")
    result = phongref.compare(phongref.render(scene, "gpu"), cpu)
    assert result.passed and result.covered > 100


# --- varyings and channels ---------------------------------------------------------------

@pytest.mark.parametrize("model, case, components", [
    ("gouraud", "seed", 1), ("gouraud", "colour", 3), ("flat", "seed", 1), ("flat", "colour", 3),
    ("phong", "seed", 6), ("phong", "colour", 6), ("phong", "kd0ks0", 3), ("phong", "nolights", 3),
])
def test_the_cpu_interpolates_only_the_varyings_the_model_reads(model, case, components):
    """Gouraud and flat: one value per channel; Phong: position and normal, the
    position alone when no light term reads the normal."""
    target = RasterTarget()
    frame = render(prepare(phongref.load_scene(_doc(case, model))), target=target)
    assert frame.covered.any() and target.varyings.shape[-1] == components


@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
def test_a_grey_scene_carries_one_channel_and_a_colour_scene_three(model, monkeypatch):
    widths = []
    kernel = lighting._intensity_batch
    monkeypatch.setattr(lighting, "_intensity_batch", lambda *a: (widths.append(a[16].shape[1]), kernel(*a))[1])  # a[16]: I
    grey = prepare(phongref.load_scene(_doc("seed", model)))
    frame = render(grey)
    assert grey.channels == 1 and set(widths) == {1}  # lit once per point, in R alone
    assert frame.rgb.shape[-1] == 3 and frame.rgb.strides[-1] == 0  # G and B are R, not copies
    widths.clear()
    colour = prepare(phongref.load_scene(_doc("colour", model)))
    frame = render(colour)
    assert colour.channels == 3 and set(widths) == {3} and frame.rgb.strides[-1] != 0
    assert not np.array_equal(frame.rgb[..., 0], frame.rgb[..., 2])
    # One colour model makes the whole frame colour: one program draws every model.
    mixed = prepare(phongref.load_scene({"image": SIZE, "models": [
        {"mesh": "cube", "translate": [-1.0, 0.0, 0.0]},
        {"mesh": "cube", "translate": [1.0, 0.0, 0.0], "material": {"kd": [0.5, 0.3, 0.2]}}]}))
    assert mixed.channels == 3 and [m.lighting.channels for m in mixed.models] == [3, 3]


# --- Gouraud once per shared vertex ---------------------------------------------------------

def _per_corner_inputs(mesh) -> VertexInputs:
    """The vertex buffer with one vertex per polygon corner, nothing shared."""
    corners = np.arange(len(mesh.indices), dtype=np.int64)
    attrs = {"in_position": mesh.positions[mesh.indices], "in_normal": mesh.corner_normals}
    return VertexInputs(attrs, Primitives.triangles(corners[fan_triangles(corners, mesh.offsets)]))


@pytest.mark.parametrize("mesh, normals, evaluations", [
    ("dodecahedron", "averaged", 20), ("icosphere:2", "averaged", 162), ("cube", "averaged", 8),
    ("cube", "face", 24),  # every corner has its face's normal: nothing to share
])
def test_gouraud_lights_each_shared_vertex_once_with_the_per_corner_values(mesh, normals, evaluations,
                                                                           monkeypatch):
    scene = phongref.load_scene({"image": SIZE, "shading": {"model": "gouraud"},
                                 "model": {"mesh": mesh, "normals": normals, "rotate": [20.0, 30.0, 0.0]}})
    prepared = prepare(scene)
    counted = []
    evaluate = programs.intensity
    monkeypatch.setattr(programs, "intensity", lambda P, N, u: (counted.append(len(P)), evaluate(P, N, u))[1])
    shared = render(prepared)
    assert counted == [evaluations]
    counted.clear()
    corners = render(prepared, inputs=_per_corner_inputs(prepared.mesh))
    assert counted == [len(prepared.mesh.indices)]
    assert shared.covered.any() and np.array_equal(shared.covered, corners.covered)
    assert np.array_equal(shared.rgb, corners.rgb)
