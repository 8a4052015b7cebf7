"""check compares depth: a shader that moves gl_FragDepth fails; the built-ins pass, reversed and at the extremes."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cli import main
from phongref.cpu_ref import pipeline
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.scene_file import load_scene, parse_scene
from phongref.seed.suite import write_suite
from phongref.validate import cases, compare, depth
from phongref.cpu_ref.float32 import U

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))

SHADERS = Path(__file__).parent.parent / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"
HALVED = PHONG_OUTPUT + " gl_FragDepth = gl_FragCoord.z * 0.5;"
SCENE = "[image]\nwidth = 64\nheight = 64\n[lights]\npoints = [{ position = [0, 0, 2] }]\n"


def _halving_frag(tmp_path):
    path = tmp_path / "half_depth.frag"
    path.write_text((SHADERS / "phong.frag").read_text().replace(PHONG_OUTPUT, HALVED))
    return path


def _scene(tmp_path, text=SCENE):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("camera", ["", '[camera]\ndepth = "reversed"\n'])
def test_check_fails_a_shader_that_halves_its_depth(camera, tmp_path, capsys):
    code, out, err = run(capsys, "check", _scene(tmp_path, SCENE + camera), "--frag", _halving_frag(tmp_path),
                         "--json")
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    # The colour is right: only depth fails, every pixel both cover, and the worst pixel is named Z.
    assert case["nfail"] == 0 and case["coverage_mismatch"] == 0
    assert case["depth_mismatch"] == case["covered"] > 0
    assert case["max_at"]["channel"] == "Z" and case["worst"]["channel"] == "Z"
    assert any("depth (Z) differs" in r for r in case["reasons"])
    worst = case["worst"]
    if not camera:  # the standard buffer holds z / 2; a reversed one (1 - z) / 2, reported as 1 minus that
        assert worst["gpu"] == pytest.approx(worst["cpu"] / 2, rel=1e-5)
    assert worst["exact"] == pytest.approx(worst["cpu"], abs=1e-6)


def test_the_summary_says_only_depth_failed(tmp_path, capsys):
    code, out, _ = run(capsys, "check", _scene(tmp_path), "--frag", _halving_frag(tmp_path))
    assert code == 1
    row = out.splitlines()[1].split()
    assert row[0] == "FAIL" and row[5:7][1] == "Z"
    assert "depth (Z) differs" in out and "WORST" in out and "the GPU is suspect" in out


def test_the_api_compare_fails_the_halved_depth_and_passes_the_built_in(tmp_path):
    scene = phongref.load_scene(SCENE)
    cpu = phongref.render(scene, "cpu")
    wrong = phongref.compare(phongref.render(scene, "gpu", frag=_halving_frag(tmp_path)), cpu)
    assert not wrong.passed and wrong.depth_mismatch == wrong.covered > 0 and wrong.max_channel == "Z"
    right = phongref.compare(phongref.render(scene, "gpu"), cpu)
    assert right.passed and right.depth_mismatch == 0


def _depth_errors(scene, ctx):
    """(depth_mismatch, max |GPU z - CPU z| / bound where both cover) of a scene, as check renders it."""
    prepared = pipeline.prepare(scene)
    options = cases.driver_options(pipeline.CpuOptions(), ctx)
    gpu, _ = cases.warm_gpu_frame(prepared, ctx)
    cpu = cases.render_cpu(prepared, options)
    result, _ = compare.compare(gpu, cpu.frame, cpu.edge, fragments=cpu.fragments, depth_bound=cpu.depth_bound)
    both = gpu.covered & cpu.frame.covered & ~cpu.edge
    ratio = np.abs(gpu.depth.astype(np.float64) - cpu.frame.depth)[both] / cpu.depth_bound[both]
    return result.depth_mismatch, float(ratio.max()) if ratio.size else 0.0


def test_the_built_ins_pass_depth_on_the_agreement_suite_and_demos(gl_context, tmp_path):
    for path in write_suite(tmp_path, 32):
        mismatch, ratio = _depth_errors(load_scene(path), gl_context)
        assert mismatch == 0 and ratio <= 1, path.name


EXTREMES = [
    {"camera": {"near": 1e-3, "far": 1e6}},
    {"camera": {"near": 1e-3, "far": 1e6, "depth": "reversed"}},
    {"camera": {"near": 1e-3, "far": 1e6}, "shading": {"cull": False, "model": "flat"}, "image": {"width": 128,
                                                                                                 "height": 128}},
    {"camera": {"near": 1e-6, "far": 10.0, "depth": "reversed"}, "shading": {"cull": False}},
]


@pytest.mark.parametrize("doc", EXTREMES, ids=["1e-3/1e6", "1e-3/1e6 reversed", "1e-3/1e6 back faces",
                                               "1e-7 reversed back faces"])
@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
def test_the_built_ins_pass_depth_at_extreme_near_far_and_reversed(doc, model, gl_context):
    doc = {"image": {"width": 48, "height": 48}, **doc}
    doc["shading"] = {"model": model, **{k: v for k, v in doc.get("shading", {}).items() if k != "model"}}
    mismatch, ratio = _depth_errors(parse_scene(doc, "<test>"), gl_context)
    assert mismatch == 0 and ratio <= 1


def test_the_built_ins_pass_depth_on_the_extreme_geometry_matrix(gl_context):
    from study.extremes.geometry import CASES

    for case in CASES:
        if "4096" in case.name or "fov just above" in case.name:
            continue  # large frames: their size, not their depth, is what they stress
        mismatch, ratio = _depth_errors(case.build("phong"), gl_context)
        assert mismatch == 0 and ratio <= 1, case.name


# --- the rule, on frames made by hand -------------------------------------------------


def _frames(gz, cz, covered=None):
    H, W = cz.shape
    covered = np.ones((H, W), bool) if covered is None else covered
    rgb = np.full((H, W, 3), 0.5, np.float32)
    alpha = covered.astype(np.float32)
    return (Frame(rgb, alpha, np.where(covered, gz, 1).astype(np.float32)),
            Frame(rgb.copy(), alpha, np.where(covered, cz, 1).astype(np.float32)))


def test_a_depth_off_by_twice_its_bound_fails_and_one_within_it_passes():
    cz = np.full((8, 8), 0.75)
    bound = depth.depth_bound(cz)
    edge = np.zeros((8, 8), bool)
    for factor, fails in ((2.0, True), (0.5, False)):
        gz = cz.copy()
        gz[3, 4] += factor * bound[3, 4]
        gpu, cpu = _frames(gz, cz)
        result, _ = compare.compare(gpu, cpu, edge)
        assert result.depth_mismatch == int(fails) and result.passed is not fails
        if fails:
            assert (result.max_x, result.max_y, result.max_channel) == (4, 3, "Z")


def test_an_edge_pixel_may_show_a_neighbours_or_an_edge_fragments_depth():
    cz = np.full((8, 8), 0.5)
    cz[:, 4:] = 0.9  # a near surface beside a far one
    gz = cz.copy()
    gz[3, 3] = 0.9  # the far surface's depth one pixel over: an edge moved
    gz[5, 3] = 0.7  # a depth neither neighbour has
    gpu, cpu = _frames(gz, cz)
    edge = np.zeros((8, 8), bool)
    edge[:, 3] = True
    result, _ = compare.compare(gpu, cpu, edge)
    assert result.depth_mismatch == 1  # (3, 5) only
    fragments = pipeline.EdgeFragments(np.array([5]), np.array([3]), np.full((1, 3), 0.5), np.array([0.7]))
    result, _ = compare.compare(gpu, cpu, edge, fragments=fragments)
    assert result.depth_mismatch == 0 and result.passed
    # Off the edges neither allowance applies.
    result, _ = compare.compare(gpu, cpu, np.zeros((8, 8), bool), fragments=fragments)
    assert result.depth_mismatch == 2


def test_a_non_finite_depth_fails_and_depth_is_compared_only_where_both_cover():
    cz = np.full((8, 8), 0.5)
    gz = cz.copy()
    gz[2, 2] = np.nan
    gz[6, 6] = 0.1
    gpu, cpu = _frames(gz, cz)
    cpu = Frame(cpu.rgb, np.where(np.arange(8)[None, :] == 6, 0, cpu.alpha).astype(np.float32), cpu.depth)
    result, _ = compare.compare(gpu, cpu, np.zeros((8, 8), bool))
    assert result.depth_mismatch == 1 and result.coverage_mismatch == 8


def test_the_bound_is_a_few_dozen_units_of_roundoff_at_the_seed_and_grows_with_the_plane_slope():
    scene = parse_scene({"image": {"width": 64, "height": 64}}, "<test>")
    prepared = pipeline.prepare(scene)
    corners = depth.corner_errors(prepared)
    flat = depth.depth_bound(np.array([[0.5]]), corners=corners, gradient=np.zeros((1, 1)))
    assert 20 * U < flat[0, 0] < 100 * U
    steep = depth.depth_bound(np.array([[0.5]]), corners=corners, gradient=np.ones((1, 1)))
    assert steep[0, 0] > flat[0, 0] + 2.0 ** -9  # half a step of the 8-bit grid, at a slope of 1 per pixel


def test_a_back_face_within_the_float32_depth_step_of_the_front_one_at_near_far_1e_3_1e6(gl_context):
    """Issue 17's back face seen through near/far 1e-3/1e6 (cull = false, flat): at 128x128, pixel
    (37, 87), the front face (drawn later) lies 7.9e-9 nearer in window depth than the back face
    there, below the float32 step at 0.9998 (6e-8): the float32 depth buffer holds both as one
    value and LESS keeps the earlier drawn back face (measured on llvmpipe: 0.2, the ambient
    term, 0.42 from the front face's 0.62); the float64 reference and the exact ray cast show the
    front face, which is right.  The pixel is an edge pixel and passes by the back face's edge
    fragment; the same tie at 256x256, pixel (83, 185), lies off the edges and fails.  Neither
    renderer is wrong: the GPU cannot resolve what the reference resolves (an unverifiable pixel)."""
    from phongref.validate import suspect

    scene = parse_scene({"image": {"width": 128, "height": 128}, "camera": {"near": 1e-3, "far": 1e6},
                         "shading": {"cull": False, "model": "flat"}}, "<test>")
    prepared = pipeline.prepare(scene)
    cpu = cases.render_cpu(prepared, cases.driver_options(pipeline.CpuOptions(), gl_context))
    x, y = 37, 87
    here = (cpu.fragments.rows == y) & (cpu.fragments.cols == x)
    back_z, back_rgb = cpu.fragments.depth[here][0], cpu.fragments.rgb[here][0]
    front_z = suspect.exact_value(prepared, x, y, "Z")
    assert 0 < back_z - front_z < np.spacing(np.float32(front_z))  # within one float32 step
    assert np.float32(back_z) - np.float32(front_z) <= np.spacing(np.float32(front_z))
    exact = suspect.exact_value(prepared, x, y, "R")
    assert exact == pytest.approx(float(cpu.frame.rgb[y, x, 0]), abs=1e-12) and abs(exact - back_rgb[0]) > 0.4
    gpu, _ = cases.warm_gpu_frame(prepared, gl_context)
    assert min(abs(gpu.rgb[y, x, 0] - exact), abs(gpu.rgb[y, x, 0] - back_rgb[0])) < 1e-6  # one face or the other
