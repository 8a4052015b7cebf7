"""Generated scenes through check's rules: no false failures, and real one-pixel errors still fail.

The false failures this guards against: a vertex whose exact window position
lies within float32 rounding (~1e-5 px) of a half-step of the sub-pixel grid
snaps to one grid point on the CPU reference (float64, the exact answer) and
to the next on the GPU (float32), which moves an edge by one step and hands a
pixel centre within that step of it to the other side.  Such a pixel is an
edge pixel; before edge fragments, check asked its value to match one of the
other image's 3x3 neighbours, which differ by the image's gradient (0.004 to
0.016 per pixel on a shaded sphere at 512x512), or for flat shading show
neither face's colour, and failed: 3 of 200 generated scenes at 512x512
(scenes 49, 50 and 174 of seed 0), one pixel each, and 6 of 1,000.
"""

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref import pipeline, raster
from phongref.cpu_ref.geometry import vertex_inputs
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.scene_file import load_scene, parse_scene
from phongref.gpu.render import render as gpu_render
from phongref.seed.generated import MESHES, generated_scene, write_generated
from phongref.seed.suite import INTERPOLATIONS, MODELS, to_toml
from phongref.validate import cases, compare

# Scenes at 64x64 run in pytest (about 0.1 s each); `scripts study generated_suite` runs 1,000 at 512x512.
SUITE_COUNT = 150
SUITE_SIZE = 64


def test_generated_scenes_are_deterministic_and_cover_every_mesh_model_and_interpolation():
    assert generated_scene(7) == generated_scene(7)
    assert generated_scene(7) != generated_scene(8) and generated_scene(7) != generated_scene(7, seed=1)
    docs = [generated_scene(i) for i in range(100)]
    assert {d["model"]["mesh"] for d in docs} == set(MESHES)
    assert {d["shading"]["model"] for d in docs} == set(MODELS)
    assert {d["shading"]["interpolation"] for d in docs} == set(INTERPOLATIONS)
    assert {len(d["lights"]["points"]) for d in docs} == {1, 2}


def test_a_written_scene_loads_as_its_document():
    doc = generated_scene(42)
    assert parse_scene(doc, "<doc>") == parse_scene(tomllib.loads(to_toml(doc)), "<doc>")


def test_check_passes_a_generated_suite_without_a_false_failure(gl_context, tmp_path):
    failed = []
    for path in write_generated(tmp_path, SUITE_COUNT, size=SUITE_SIZE):
        case = cases.run_case(path, load_scene(path), gl_context, pipeline.CpuOptions(), None, None,
                              compare.DEFAULT_THRESHOLD).case
        if not case.comparison.passed:
            failed.append(f"{path.stem} [{case.variant}]: {'; '.join(case.comparison.reasons)}")
    assert not failed, "\n".join(failed)


@pytest.mark.parametrize("index", [49, 50, 174, 407, 654, 690])
def test_the_scenes_that_failed_by_one_pixel_pass(gl_context, index):
    scene = parse_scene(generated_scene(index, size=512), f"generated {index}")
    result = cases.run_case(Path(f"gen_{index}"), scene, gl_context, pipeline.CpuOptions(), None, None,
                            compare.DEFAULT_THRESHOLD)
    assert result.case.comparison.passed, result.case.comparison.reasons


# Scene, and the row (from the top) and column of a pixel it failed on at 512x512, whose
# coverage differed (the first 1,000 scenes; 407 and 690 also swapped two flat faces' colours).
FAILED_PIXELS = [(49, 304, 394), (50, 221, 68), (174, 416, 239), (407, 404, 160), (654, 341, 358)]


def _exactly_covered(scene, row: int, col: int) -> bool:
    """Whether the pixel is covered with every window position computed exactly (rational
    arithmetic on the float64 matrices and positions), snapped to the 8-bit grid (half to
    even) and tested with the fill rule: the coverage without any rounding but the snap's."""
    from fractions import Fraction

    prepared = pipeline.prepare(scene)
    t = prepared.models[0].transforms
    inputs = vertex_inputs(prepared.models[0].mesh, ("in_position", "in_normal"))
    M = [[Fraction(float(v)) for v in r] for r in t.model]
    VP = [[Fraction(float(v)) for v in r] for r in t.view_projection]
    W, H = scene.image.width, scene.image.height

    def snapped(p):
        p = [Fraction(float(v)) for v in p] + [Fraction(1)]
        world = [sum(M[r][k] * p[k] for k in range(4)) for r in range(4)]
        clip = [sum(VP[r][k] * world[k] for k in range(4)) for r in range(4)]
        return [round((clip[0] / clip[3] + 1) * W / 2 * 256), round((clip[1] / clip[3] + 1) * H / 2 * 256)]

    Xc, Yc = 256 * col + 128, 256 * (H - 1 - row) + 128
    for tri in inputs.primitives.indices.reshape(-1, 3):
        S = [snapped(inputs.attributes["in_position"][c]) for c in tri]
        if sum(S[v][0] * S[(v + 1) % 3][1] - S[(v + 1) % 3][0] * S[v][1] for v in range(3)) <= 0:
            continue  # culled
        crossings = [Fraction(a[0]) + Fraction((Yc - a[1]) * (b[0] - a[0]), b[1] - a[1])
                     for a, b in (sorted((S[v], S[(v + 1) % 3]), key=lambda q: q[1]) for v in range(3))
                     if a[1] <= Yc < b[1]]
        if len(crossings) == 2 and min(crossings) <= Xc < max(crossings):
            return True
    return False


@pytest.mark.parametrize("index, row, col", FAILED_PIXELS)
def test_the_reference_covers_those_pixels_as_exact_arithmetic_does(index, row, col):
    # Which renderer was right: the float64 reference, whose coverage is the exact one
    # (the GPU's float32 window position snapped one step away; a legitimate difference).
    scene = parse_scene(generated_scene(index, size=512), f"generated {index}")
    cpu = pipeline.render(pipeline.prepare(scene))
    assert cpu.covered[row, col] == _exactly_covered(scene, row, col)


# --- the edge rule on a hand-made case, independent of any driver -----------------

W = H = 8
SLOPE = 0.1  # the varying's gradient per pixel: 100 thresholds


def _quad(right: float) -> np.ndarray:
    """(4, 4) window corners of a square from x = 1.5 to ``right``, y = 1.5 to 6.5; z 0.5, 1/w 1."""
    return np.array([[1.5, 1.5, 0.5, 1.0], [right, 1.5, 0.5, 1.0], [right, 6.5, 0.5, 1.0], [1.5, 6.5, 0.5, 1.0]])


def _render(right: float, margin: float | None = None):
    """The square drawn as two triangles with the varying SLOPE * x (screen-linear) as its grey
    colour: (Frame, EdgeFragments or None), as the pipeline makes them."""
    win = _quad(right)
    var = SLOPE * win[:, :1]
    qual = np.array([raster.NOPERSPECTIVE], np.int64)
    triangles = np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    indices, offsets = triangles.reshape(-1), np.array([0, 3, 6], np.int64)
    depth, prim_id, out = np.ones((H, W)), np.full((H, W), -1, np.int32), np.zeros((H, W, 1))
    raster.rasterize(win, var, qual, indices, offsets, raster.PLANE, True, depth, prim_id, out, np.float64)
    covered = prim_id >= 0
    frame = Frame(np.repeat(np.where(covered, out[..., 0], 0.0)[::-1, :, None], 3, axis=2),
                  covered[::-1].astype(np.float32), np.where(covered, 0.5, 1.0)[::-1].astype(np.float32))
    if margin is None:
        return frame, None
    n = 64
    pixel, tri, frag = np.empty(n, np.int64), np.empty(n, np.int64), np.empty((n, 1, 1))
    count = raster.edge_fragments(win, var, qual, triangles, np.array([0, 1], np.int64), np.array([0, 1], np.int64),
                                  True, margin, depth,
                                  prim_id, pipeline.EDGE_DEPTH_SLACK, np.float64, pixel, tri, frag)
    j, i = np.divmod(pixel[:count], W)
    return frame, pipeline.EdgeFragments(H - 1 - j, i, np.repeat(frag[:count, 0], 3, axis=1))


# The right edge at x = 5.5 (the centres of column 5) plus half a step of the
# 8-bit grid, give or take 1e-6 px: float32 rounding of the window position
# decides which grid point it snaps to, and so whether column 5 is covered.
HALF_STEP_ABOVE = 5.5 + 0.5 / 256 + 1e-6
HALF_STEP_BELOW = 5.5 + 0.5 / 256 - 1e-6


@pytest.mark.parametrize("gpu_right, cpu_right",
                         [(HALF_STEP_BELOW, HALF_STEP_ABOVE), (HALF_STEP_ABOVE, HALF_STEP_BELOW)])
def test_a_pixel_handed_over_by_snapping_passes_with_the_value_its_triangle_gives_there(gpu_right, cpu_right):
    gpu, _ = _render(gpu_right)
    cpu, fragments = _render(cpu_right, compare.EDGE_MARGIN)
    mismatch = gpu.covered != cpu.covered
    assert np.array_equal(np.argwhere(mismatch), [[row, 5] for row in range(2, 7)])  # column 5, rows 2 to 6
    edge = np.zeros((H, W), bool)
    edge[:, 4:7] = True
    # Without the edge fragments the neighbours differ by SLOPE: the old, false failure.
    assert compare.compare(gpu, cpu, edge)[0].nfail == 5
    result, _ = compare.compare(gpu, cpu, edge, fragments=fragments)
    assert result.passed and result.coverage_mismatch == 5


def test_a_handed_over_pixel_with_a_wrong_value_still_fails():
    gpu, _ = _render(HALF_STEP_ABOVE)
    cpu, fragments = _render(HALF_STEP_BELOW, compare.EDGE_MARGIN)
    edge = np.zeros((H, W), bool)
    edge[:, 4:7] = True
    rgb = gpu.rgb.copy()
    rgb[3, 5] += 2e-3  # two thresholds off what the triangle gives at that centre
    result, _ = compare.compare(dataclasses.replace(gpu, rgb=rgb), cpu, edge, fragments=fragments)
    assert not result.passed and result.nfail == 1


# --- a real frame with one wrong pixel still fails --------------------------------

def _case(gl_context, index: int = 3, size: int = 64):
    scene = parse_scene(generated_scene(index, size=size), f"generated {index}")
    prepared = pipeline.prepare(scene)
    options = cases.driver_options(pipeline.CpuOptions(), gl_context)
    return scene, gpu_render(prepared, gl_context), cases.render_cpu(prepared, options)


def _check(scene, gpu: Frame, cpu) -> compare.Comparison:
    return cases.compare_case(Path("generated"), scene, "gpu", gpu, 0.0, cpu, compare.DEFAULT_THRESHOLD).case.comparison


def test_check_fails_one_interior_pixel_off_by_two_thresholds(gl_context):
    scene, gpu, cpu = _case(gl_context)
    assert _check(scene, gpu, cpu).passed
    interior = cpu.frame.covered & ~cpu.edge
    y, x = np.argwhere(interior)[len(np.argwhere(interior)) // 2]
    rgb = gpu.rgb.copy()
    rgb[y, x, 1] += 2e-3
    result = _check(scene, dataclasses.replace(gpu, rgb=rgb), cpu)
    assert not result.passed and result.nfail == 1 and (result.max_x, result.max_y) == (x, y)


def test_check_fails_an_edge_pixel_whose_value_no_nearby_primitive_gives(gl_context):
    scene, gpu, cpu = _case(gl_context)
    y, x = np.argwhere(cpu.edge & cpu.frame.covered & gpu.covered)[0]
    rgb = gpu.rgb.copy()
    rgb[y, x] += 0.05
    result = _check(scene, dataclasses.replace(gpu, rgb=rgb), cpu)
    assert not result.passed and result.nfail == 1


def test_check_fails_a_pixel_covered_outside_the_edge_margin(gl_context):
    scene, gpu, cpu = _case(gl_context)
    outside = ~cpu.frame.covered & ~cpu.edge
    y, x = np.argwhere(outside)[0]
    rgb, alpha = gpu.rgb.copy(), gpu.alpha.copy()
    rgb[y, x], alpha[y, x] = 0.3, 1.0
    result = _check(scene, dataclasses.replace(gpu, rgb=rgb, alpha=alpha), cpu)
    assert not result.passed and result.nfail == 1 and result.coverage_mismatch == 1


def test_the_api_compares_with_the_edge_fragments_too():
    import phongref

    scene = phongref.load_scene(generated_scene(49, size=512))
    cpu = phongref.render(scene, "cpu")
    assert cpu.edge_fragments is not None and len(cpu.edge_fragments.rows) > 0
    assert phongref.compare(phongref.render(scene, "gpu"), cpu).passed


def test_check_fails_an_interior_pixel_left_uncovered(gl_context):
    # An edge pixel may be left uncovered (its coverage is the driver's to decide); one off the edges may not.
    scene, gpu, cpu = _case(gl_context)
    y, x = np.argwhere(cpu.frame.covered & ~cpu.edge)[0]
    rgb, alpha = gpu.rgb.copy(), gpu.alpha.copy()
    rgb[y, x], alpha[y, x] = 0.0, 0.0
    result = _check(scene, dataclasses.replace(gpu, rgb=rgb, alpha=alpha), cpu)
    assert not result.passed and result.nfail == 1 and result.coverage_mismatch == 1
