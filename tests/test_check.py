"""``phongref check``: comparisons, exit codes, JSON, reports, and catching wrong shaders."""

import json
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref.output import Frame, read_image
from phongref.validate import compare, references
from phongref.cli import main
from tolerances import GPU_AGREEMENT_TOL, MEASURED_DIFF_REL, METRICS_F64_REL, SHIFT_SLACK

VECTORS = Path(__file__).parent / "fixtures" / "vectors"
SHADERS = Path(__file__).parent.parent / "shaders"
CONTRACT_FIELDS = ["scene", "shading", "interpolation", "specular", "vert", "frag", "renderer", "width", "height",
                   "covered", "gpu_covered", "coverage_mismatch", "alpha_mismatch", "depth_mismatch", "nonfinite",
                   "max_abs", "mean_abs", "rms", "psnr", "max_at", "worst", "nfail", "threshold", "relative_threshold", "scale_threshold",
                   "scale_threshold_rgb", "min_coverage", "passed", "reasons", "gpu_ms", "cpu_ms", "cpu_checked", "notes",
                   "verdict", "unverified", "unverifiable_above", "unverified_allowed", "bound", "worst_unverified"]
COMPARISON_IMAGES = ["cpu.exr", "cpu.png", "diff.exr", "diff_heat.png", "diff_legend.png", "gpu.exr", "gpu.png"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_passes_the_vectors_and_prints_the_contract_json(capsys):
    code, out, err = run(capsys, "check", VECTORS, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["passed"] is True and len(doc["cases"]) == 4
    for case in doc["cases"]:
        assert list(case) == CONTRACT_FIELDS
        assert "llvmpipe" in case["renderer"]
        assert case["covered"] > 0 and case["coverage_mismatch"] == 0 and case["nfail"] == 0
        assert 0 < case["max_abs"] < GPU_AGREEMENT_TOL
        at = case["max_at"]
        assert list(at) == ["x", "y", "channel"] and at["channel"] in ("R", "G", "B")
        assert 0 <= at["x"] < case["width"] and 0 <= at["y"] < case["height"]
        assert case["gpu_ms"] > 0 and case["cpu_ms"] > 0


def _wrong_frag(tmp_path, name, replace):
    source = (SHADERS / "phong.frag").read_text()
    assert replace[0] in source
    path = tmp_path / name
    path.write_text(source.replace(*replace))
    return path


def _wrong_lighting(tmp_path):
    """A Phong fragment shader whose lighting mirrors L with the wrong sign."""
    lighting = (SHADERS / "lighting.glsl").read_text()
    bad = lighting.replace("vec3 R = 2.0 * NdotL * N - L;", "vec3 R = L - 2.0 * NdotL * N;")
    assert bad != lighting
    (tmp_path / "bad_lighting.glsl").write_text(bad)
    return _wrong_frag(tmp_path, "wrong_r.frag", ('#include "lighting.glsl"', '#include "bad_lighting.glsl"'))


@pytest.mark.parametrize("make", [
    lambda d: _wrong_frag(d, "no_renormalize.frag", ("vec3 N = interpolated_normal(v_normal);", "vec3 N = v_normal;")),
    _wrong_lighting,
])
def test_check_catches_a_wrong_shader_and_reports_it(make, tmp_path, capsys):
    frag = make(tmp_path)
    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 96\nheight = 96\n[lights]\npoints = [{ position = [0, 0, 2] }]\n")
    report = tmp_path / "report"
    code, out, err = run(capsys, "check", scene, "--frag", frag, "--json", "--report", report)
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    assert case["passed"] is False and case["nfail"] > 0 and case["max_abs"] > compare.DEFAULT_THRESHOLD
    assert (report / "index.html").is_file()
    folder, = (p for p in report.iterdir() if p.is_dir())
    assert sorted(p.name for p in folder.iterdir()) == COMPARISON_IMAGES
    heat, _ = read_image(folder / "diff_heat.png")
    assert heat.shape == (96, 96, 3)


PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"
# User fragment shaders that get the colour wrong; the worst channel each leaves.
WRONG_COLOUR = {
    # The old monochrome model's R with a tint made up in the shader: G and B are wrong, B the most.
    "tinted": ("float i = I.r; frag_color = vec4(i, 0.3 * i, 0.1 * i, 1.0);", "B"),
    "wrong_g": ("frag_color = vec4(I.r, I.g + 0.01, I.b, 1.0);", "G"),
    "wrong_b": ("frag_color = vec4(I.r, I.g, I.b - 0.01, 1.0);", "B"),
}


def _scene_96(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 96\nheight = 96\n[lights]\npoints = [{ position = [0, 0, 2] }]\n")
    return scene


@pytest.mark.parametrize("name", WRONG_COLOUR)
def test_check_fails_a_shader_whose_green_or_blue_is_wrong(name, tmp_path, capsys):
    output, channel = WRONG_COLOUR[name]
    frag = _wrong_frag(tmp_path, f"{name}.frag", (PHONG_OUTPUT, output))
    code, out, err = run(capsys, "check", _scene_96(tmp_path), "--frag", frag, "--json")
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    assert case["passed"] is False and case["nfail"] == case["covered"] > 0  # every covered pixel is off
    assert case["coverage_mismatch"] == 0 and case["max_abs"] >= 0.01 - SHIFT_SLACK
    assert case["max_at"]["channel"] == channel


def test_the_summary_names_the_worst_pixel_and_channel(tmp_path, capsys):
    output, channel = WRONG_COLOUR["wrong_g"]
    frag = _wrong_frag(tmp_path, "wrong_g.frag", (PHONG_OUTPUT, output))
    code, out, _ = run(capsys, "check", _scene_96(tmp_path), "--frag", frag, "--json")
    at = json.loads(out)["cases"][0]["max_at"]
    code, out, _ = run(capsys, "check", _scene_96(tmp_path), "--frag", frag)
    header, row = out.splitlines()[:2]
    assert code == 1 and header.split()[4] == "at"
    assert row.split()[5:7] == [f"{at['x']},{at['y']}", channel]


@pytest.mark.parametrize("name", ["wrong_g", "wrong_b"])
def test_a_stored_reference_fails_a_frame_whose_green_or_blue_is_wrong(name, tmp_path, capsys):
    output, channel = WRONG_COLOUR[name]
    scene, refs = _scene_96(tmp_path), tmp_path / "refs"
    code, _, err = run(capsys, "check", scene, "--references", refs, "--update")
    assert code == 0, err
    stored, = refs.iterdir()
    frag = _wrong_frag(tmp_path, f"{name}.frag", (PHONG_OUTPUT, output))
    code, out, err = run(capsys, "check", scene, "--frag", frag, "--references", refs, "--json")
    assert code == 1, err
    reference = json.loads(out)["cases"][0]["reference"]
    assert reference["status"] == "failed" and reference["path"] == str(stored)
    assert reference["nfail"] > 0 and reference["max_at"]["channel"] == channel
    assert reference["max_abs"] == pytest.approx(0.01, rel=MEASURED_DIFF_REL)


def test_unusable_input_exits_2_before_anything_is_written(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nfov = 200\n")
    report = tmp_path / "report"
    code, out, err = run(capsys, "check", VECTORS / "seed_phong.toml", bad, "--json", "--report", report)
    assert code == 2 and out == "" and err.count("\n") == 1 and "bad.toml: [camera] fov" in err
    assert not report.exists()
    bad.write_text('[[models]]\nmesh = "cube"\n[[models]]\nmesh = "dodecahedrn"\n')  # meshes load before rendering
    code, out, err = run(capsys, "check", VECTORS / "seed_phong.toml", bad, "--json", "--report", report)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"{bad}: [models[1]] mesh: 'dodecahedrn' is not a built-in mesh" in err and "did you mean 'dodecahedron'?" in err
    assert not report.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run(capsys, "check", empty)
    assert code == 2 and "holds no .toml scene files" in err


def test_a_shader_compile_error_exits_2_naming_file_and_line(tmp_path, capsys):
    frag = _wrong_frag(tmp_path, "typo.frag", ("vec3 I = intensity(v_position, N);", "vec3 I = intensty(v_position, N);"))
    line = next(i for i, text in enumerate(frag.read_text().splitlines(), 1) if "intensty" in text)
    code, out, err = run(capsys, "check", VECTORS / "seed_phong.toml", "--frag", frag)
    assert code == 2 and f"typo.frag:{line}:" in err and "intensty" in err and err.count("\n") == 1


def _frame(value, covered):
    """A frame whose R, G and B are ``value`` (H, W) or (H, W, 3) where covered, 0 elsewhere."""
    covered = np.asarray(covered, bool)
    value = np.asarray(value, np.float64)
    rgb = np.broadcast_to(value[..., None], (*covered.shape, 3)) if value.ndim == 2 else value
    return Frame(np.where(covered[..., None], rgb, 0.0), covered.astype(np.float32),
                 np.where(covered, 0.5, 1.0).astype(np.float32))


def test_compare_fails_nan_and_interior_differences_but_allows_edge_shifts():
    covered = np.zeros((8, 8), bool)
    covered[2:6, 2:6] = True
    values = np.linspace(0, 1, 64).reshape(8, 8)
    cpu = _frame(values, covered)
    no_edges = np.zeros((8, 8), bool)

    same, _ = compare.compare(_frame(values + 5e-4, covered), cpu, no_edges)
    assert same.passed and same.max_abs == pytest.approx(5e-4, rel=MEASURED_DIFF_REL)

    off = values.copy()
    off[3, 3] += 2e-3
    result, diff = compare.compare(_frame(off, covered), cpu, no_edges)
    assert not result.passed and result.nfail == 1 and diff[3, 3] == pytest.approx(2e-3, rel=MEASURED_DIFF_REL)
    assert (result.max_x, result.max_y) == (3, 3)

    nan = values.copy()
    nan[4, 4] = np.nan
    result, _ = compare.compare(_frame(nan, covered), cpu, no_edges)
    assert not result.passed and result.nonfinite == 1  # OpenImageIO alone would not fail it

    # The GPU covers one more pixel on the silhouette: a failure unless the
    # pixel is an edge pixel whose 3x3 neighbourhood explains it.
    grown = covered.copy()
    grown[1, 3] = True
    flat_cpu = _frame(np.full((8, 8), 0.5), covered)
    flat_gpu = _frame(np.full((8, 8), 0.5), grown)
    strict, _ = compare.compare(flat_gpu, flat_cpu, no_edges)
    assert strict.coverage_mismatch == 1 and strict.nfail == 1
    edge = np.zeros((8, 8), bool)
    edge[1, 3] = True
    allowed, _ = compare.compare(flat_gpu, flat_cpu, edge)
    assert allowed.coverage_mismatch == 1 and allowed.passed


@pytest.mark.parametrize("channel", [0, 1, 2])
def test_compare_fails_a_difference_in_any_one_channel_and_names_it(channel):
    covered = np.zeros((8, 8), bool)
    covered[2:6, 2:6] = True
    rgb = np.stack([np.linspace(0, 1, 64).reshape(8, 8)] * 3, axis=-1) * [1.0, 0.5, 0.25]
    cpu = _frame(rgb, covered)
    no_edges = np.zeros((8, 8), bool)
    off = rgb.copy()
    off[4, 3, channel] += 2e-3
    result, diff = compare.compare(_frame(off, covered), cpu, no_edges)
    assert not result.passed and result.nfail == 1 and diff[4, 3] == pytest.approx(2e-3, rel=MEASURED_DIFF_REL)
    assert (result.max_x, result.max_y, result.max_channel) == (3, 4, "RGB"[channel])
    assert f"max_abs 0.002 at (3, 4, {'RGB'[channel]})" in references.format_metrics(result)
    assert result.max_abs == pytest.approx(2e-3, rel=MEASURED_DIFF_REL)
    nan = rgb.copy()
    nan[3, 3, channel] = np.nan
    result, _ = compare.compare(_frame(nan, covered), cpu, no_edges)
    assert not result.passed and result.nonfinite == 1


def test_an_edge_pixel_must_match_one_neighbour_in_all_three_channels():
    # R and B ramp along x by 10 thresholds a column.  An edge pixel whose R is its
    # right neighbour's and whose B is its left neighbour's matches each channel
    # somewhere in the 3x3 neighbourhood, but no one pixel in all three.
    covered = np.ones((8, 8), bool)
    ramp = np.broadcast_to(0.01 * np.arange(8.0), (8, 8))
    rgb = np.stack([ramp, np.full((8, 8), 0.5), ramp], axis=-1)
    cpu = _frame(rgb, covered)
    edge = np.zeros((8, 8), bool)
    edge[4, 3] = True
    shifted = rgb.copy()
    shifted[4, 3] = rgb[4, 4]  # the neighbour's colour in every channel: allowed on an edge
    assert compare.compare(_frame(shifted, covered), cpu, edge)[0].passed
    mixed = rgb.copy()
    mixed[4, 3, 0], mixed[4, 3, 2] = rgb[4, 4, 0], rgb[4, 2, 2]
    result, _ = compare.compare(_frame(mixed, covered), cpu, edge)
    assert not result.passed and result.nfail == 1


def test_compare_metrics_are_per_channel_and_the_worst_pixel_is_null_when_nothing_is_covered():
    covered = np.zeros((8, 8), bool)
    covered[2:6, 2:6] = True
    rgb = np.full((8, 8, 3), 0.5)
    off = rgb + [3e-4, 0.0, 0.0]  # R off by 3e-4 everywhere: mean over R, G, B is 1e-4
    result, _ = compare.compare(_frame(off, covered), _frame(rgb, covered), np.zeros((8, 8), bool))
    assert result.passed and result.max_abs == pytest.approx(3e-4, rel=MEASURED_DIFF_REL) and result.max_channel == "R"
    assert result.mean_abs == pytest.approx(1e-4, rel=MEASURED_DIFF_REL)
    assert result.rms == pytest.approx(3e-4 / np.sqrt(3), rel=MEASURED_DIFF_REL)
    same, _ = compare.compare(_frame(rgb, covered), _frame(rgb, covered), np.zeros((8, 8), bool))
    assert same.max_abs == 0 and covered[same.max_y, same.max_x]  # a covered pixel, not OpenImageIO's (0, 0)
    empty = np.zeros((8, 8), bool)
    nothing, _ = compare.compare(_frame(rgb, empty), _frame(rgb, empty), np.zeros((8, 8), bool))
    assert nothing.max_at is None


@pytest.mark.parametrize("gl", ["egl", "osmesa"])
def test_both_headless_backends_agree_with_the_reference(gl, capsys):
    code, out, err = run(capsys, "check", VECTORS, "--json", "--gl", gl, "--shading", "phong")
    assert code == 0, err
    doc = json.loads(out)
    assert all(case["passed"] and case["max_abs"] < GPU_AGREEMENT_TOL for case in doc["cases"])


def test_stored_references_are_missing_then_written_by_update_then_matched(tmp_path, capsys):
    refs = tmp_path / "refs"
    scene = VECTORS / "seed_gouraud.toml"
    code, out, _ = run(capsys, "check", scene, "--references", refs)
    assert code == 1 and "missing; rerun with --update" in out and not refs.exists()
    code, out, _ = run(capsys, "check", scene, "--references", refs, "--update")
    assert code == 0 and "written (was missing)" in out
    written, = refs.iterdir()
    stamp = written.stat().st_mtime_ns
    code, out, _ = run(capsys, "check", scene, "--references", refs, "--update", "--json")
    assert code == 0 and json.loads(out)["cases"][0]["reference"]["status"] == "matched"
    assert written.stat().st_mtime_ns == stamp  # matching references are left alone
    code, _, err = run(capsys, "check", scene, "--update")
    assert code == 2 and "--update: needs --references DIR" in err


def test_unusable_references_and_outputs_exit_2_and_write_nothing(tmp_path, capsys):
    scene = VECTORS / "seed_gouraud.toml"
    refs = tmp_path / "refs"
    refs.mkdir()
    corrupt = refs / "seed_gouraud.gouraud.perspective.phong.256x256.exr"
    corrupt.write_bytes(b"not an exr")
    for extra in ([], ["--update"]):
        code, out, err = run(capsys, "check", scene, "--references", refs, *extra)
        assert code == 2 and out == "" and err.count("\n") == 1 and str(corrupt) in err, err
        assert corrupt.read_bytes() == b"not an exr"  # never overwritten
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, "check", scene, "--report", blocker / "report")
    assert code == 2 and "cannot create report folder" in err and err.count("\n") == 1
    code, _, err = run(capsys, "check", str(tmp_path / "**" / "*.toml"))
    assert code == 2 and "pattern matches no .toml scene files" in err


def test_worker_processes_give_the_same_results(capsys):
    one = json.loads(run(capsys, "check", VECTORS, "--json")[1])
    two = json.loads(run(capsys, "check", VECTORS, "--json", "--jobs", "2")[1])
    for a, b in zip(one["cases"], two["cases"]):
        assert a["scene"] == b["scene"] and a["max_abs"] == b["max_abs"] and a["nfail"] == b["nfail"]


def test_the_batch_keeps_each_cases_metrics_not_its_images(tmp_path):
    """A case's outcome is a few kilobytes whatever the image size (its frames are 20 bytes a pixel)."""
    import pickle

    from phongref.cpu_ref.pipeline import CpuOptions
    from phongref.cpu_ref.scene_file import load_scene
    from phongref.validate import check, workers

    scenes = [load_scene(VECTORS / "seed_phong.toml").with_overrides(image={"width": s, "height": s})
              for s in (64, 256)]
    jobs = [workers.Job(i, Path(f"s{i}.toml"), s) for i, s in enumerate(scenes, 1)]
    settings = workers.Settings(None, CpuOptions(), None, None, compare.DEFAULT_THRESHOLD, 1, None, None, "--threads")
    outcomes = check.run_jobs(jobs, settings, 1, None, "llvmpipe")
    sizes = [len(pickle.dumps(o)) for o in outcomes]
    assert all(o.case.comparison.passed and o.case.comparison.covered > 0 for o in outcomes)
    assert max(sizes) < 4096 and abs(sizes[1] - sizes[0]) < 64, sizes  # not growing with the 16x pixels


def _embedded(frame: Frame, shape: tuple[int, int], at: tuple[int, int]) -> Frame:
    """``frame`` placed at row, column ``at`` of an empty frame of ``shape``."""
    (y, x), (h, w) = at, frame.alpha.shape
    rgb, alpha, depth = np.zeros((*shape, 3)), np.zeros(shape, np.float32), np.ones(shape, np.float32)
    rgb[y:y + h, x:x + w], alpha[y:y + h, x:x + w], depth[y:y + h, x:x + w] = frame.rgb, frame.alpha, frame.depth
    return Frame(rgb, alpha, depth)


@pytest.mark.parametrize("at", [(0, 0), (9, 23)])
def test_compare_judges_a_frame_the_same_inside_a_larger_empty_one(at):
    # The rules run on the rectangle around what is covered, non-finite or an edge: the
    # empty frame around it changes nothing but the frame-wide PSNR.  The GPU misses the
    # block's corner, an edge pixel that only its uncovered neighbours outside the block explain.
    covered = np.zeros((8, 8), bool)
    covered[2:6, 2:6] = True
    values = 0.5 + np.linspace(0, 1e-4, 64).reshape(8, 8)
    cpu = _frame(values, covered)
    missing = covered.copy()
    missing[2, 2] = False
    off = values + 4e-4
    off[4, 4] += 2e-3
    gpu = _frame(off, missing)
    edge = np.zeros((8, 8), bool)
    edge[2, 2] = True
    small, small_diff = compare.compare(gpu, cpu, edge)
    big_edge = np.zeros((40, 48), bool)
    big_edge[at[0]:at[0] + 8, at[1]:at[1] + 8] = edge
    big, big_diff = compare.compare(_embedded(gpu, (40, 48), at), _embedded(cpu, (40, 48), at), big_edge)
    assert small.nfail == big.nfail == 1  # (4, 4) fails; the corner passes by its neighbours
    strict, _ = compare.compare(_embedded(gpu, (40, 48), at), _embedded(cpu, (40, 48), at), np.zeros((40, 48), bool))
    assert strict.nfail == 2  # without the edge allowance the corner fails too
    for name in ("covered", "coverage_mismatch", "nonfinite", "max_abs", "mean_abs", "rms"):
        assert getattr(big, name) == pytest.approx(getattr(small, name), rel=METRICS_F64_REL)
    assert (big.max_x, big.max_y, big.max_channel) == (small.max_x + at[1], small.max_y + at[0], small.max_channel)
    assert big.psnr == pytest.approx(small.psnr + 10 * np.log10(40 * 48 / 64), rel=METRICS_F64_REL)
    assert np.array_equal(big_diff[at[0]:at[0] + 8, at[1]:at[1] + 8], small_diff)
    assert np.count_nonzero(big_diff) == np.count_nonzero(small_diff)


def test_compare_counts_a_non_finite_pixel_nothing_covers():
    covered = np.zeros((16, 16), bool)
    covered[2:5, 2:5] = True
    cpu = _frame(np.full((16, 16), 0.5), covered)
    rgb = np.array(cpu.rgb)
    rgb[13, 14, 2] = np.inf  # far from the covered block, uncovered in both
    result, diff = compare.compare(Frame(rgb, cpu.alpha, cpu.depth), cpu, np.zeros((16, 16), bool))
    assert result.nonfinite == 1 and not result.passed and diff[13, 14] == np.inf
    assert compare.compare(cpu, cpu, np.zeros((16, 16), bool))[0].passed


def _block(gpu_alpha=None):
    """A CPU frame covering a 4x4 block of an 8x8 image, and the GPU's: the same, its alpha
    replaced by ``gpu_alpha`` where covered."""
    covered = np.zeros((8, 8), bool)
    covered[2:6, 2:6] = True
    cpu = _frame(np.linspace(0.2, 0.8, 64).reshape(8, 8), covered)
    alpha = np.array(cpu.alpha)
    if gpu_alpha is not None:
        alpha[covered] = gpu_alpha
    return Frame(cpu.rgb, alpha, cpu.depth), cpu


@pytest.mark.parametrize("alpha", [0.6, 1e30, 1.0 + 2e-3])
def test_compare_fails_a_covered_pixel_whose_alpha_is_off(alpha):
    gpu, cpu = _block(alpha)
    result, _ = compare.compare(gpu, cpu, np.zeros((8, 8), bool))
    assert not result.passed and result.coverage_mismatch == 0 and result.nonfinite == 0
    assert result.alpha_mismatch == result.nfail == 16
    assert "16 pixels: alpha differs from the CPU's by more than 0.001" in result.reasons
    assert (result.max_x, result.max_y, result.max_channel) == (2, 2, "A")  # the first pixel that fails


def test_the_lighting_bound_and_relative_allowance_do_not_widen_alpha():
    # A light of Ip = 1000 or n = 1e6 widens R, G and B's allowance; alpha is a constant the
    # shader writes, so 2e-3 off fails all the same, and 5e-4 off passes.
    gpu, cpu = _block(1.0 + 2e-3)
    result, _ = compare.compare(gpu, cpu, np.zeros((8, 8), bool), scale=0.05, relative=0.5)
    assert result.alpha_mismatch == result.nfail == 16 and "more than 0.001" in " ".join(result.reasons)
    gpu, cpu = _block(1.0 - 5e-4)
    # (no rule fails; the bound is wider than an 8-bit step there, so the verdict is UNVERIFIED)
    assert not compare.compare(gpu, cpu, np.zeros((8, 8), bool), scale=0.05, relative=0.5)[0].failed


def test_compare_passes_an_alpha_within_the_threshold_even_on_edge_pixels():
    gpu, cpu = _block(1.0 - 5e-4)
    assert compare.compare(gpu, cpu, np.ones((8, 8), bool))[0].passed
    gpu, cpu = _block(0.6)  # the edge allowance does not excuse alpha
    assert compare.compare(gpu, cpu, np.ones((8, 8), bool))[0].alpha_mismatch == 16


@pytest.mark.parametrize("value", [np.inf, np.nan])
def test_a_non_finite_alpha_fails_as_non_finite(value):
    gpu, cpu = _block()
    alpha = np.array(gpu.alpha)
    alpha[3, 4] = value  # NaN also leaves the pixel uncovered
    result, diff = compare.compare(Frame(gpu.rgb, alpha, gpu.depth), cpu, np.zeros((8, 8), bool))
    assert not result.passed and result.nonfinite == 1 and result.alpha_mismatch == 0
    assert result.max_abs == np.inf and (result.max_x, result.max_y, result.max_channel) == (4, 3, "A")
    assert diff[3, 4] == np.inf and "1 pixels are NaN or Inf" in result.reasons


def test_an_all_nan_gpu_image_reports_max_abs_inf_written_as_null():
    import phongref
    from phongref.validate.results import Case

    cpu = np.full((8, 8, 3), 0.5, np.float32)
    result = phongref.compare(np.full((8, 8, 4), np.nan, np.float32), cpu)
    assert not result.passed and result.nonfinite == 64
    assert result.max_abs == np.inf and (result.max_x, result.max_y, result.max_channel) == (0, 0, "R")
    case = Case("s.toml", "phong", "perspective", "llvmpipe", result, 1.0, 1.0)
    doc = json.loads(json.dumps(case.as_json(), allow_nan=False))  # JSON has no inf: null
    assert doc["max_abs"] is None and doc["nonfinite"] == 64 and doc["max_at"] == {"x": 0, "y": 0, "channel": "R"}
    same = phongref.compare(cpu, cpu)
    assert same.passed and same.max_abs == 0


def test_a_coverage_only_failure_names_a_pixel_that_fails_coverage():
    gpu, cpu = _block()
    rgb, alpha = np.array(gpu.rgb), np.array(gpu.alpha)
    rgb[5, 5] += 5e-4  # the largest difference, a pixel that passes
    alpha[3, 4] = 0.0  # an interior pixel the GPU misses
    result, _ = compare.compare(Frame(rgb, alpha, gpu.depth), cpu, np.zeros((8, 8), bool))
    assert not result.passed and result.nfail == result.coverage_mismatch == 1
    assert result.max_abs == pytest.approx(5e-4, rel=MEASURED_DIFF_REL)
    assert (result.max_x, result.max_y, result.max_channel) == (4, 3, "A")
    rgb[4, 2] += 2e-3  # a pixel failing on its colour as well: the worst pixel is where max_abs is
    result, _ = compare.compare(Frame(rgb, alpha, gpu.depth), cpu, np.zeros((8, 8), bool))
    assert result.nfail == 2 and (result.max_x, result.max_y, result.max_channel) == (2, 4, "R")


ALPHA_OUTPUTS = {"0.6": "frag_color = vec4(I, 0.6);", "inf": "frag_color = vec4(I, uintBitsToFloat(0x7f800000u));"}


@pytest.mark.parametrize("name", ALPHA_OUTPUTS)
def test_check_fails_a_shader_whose_alpha_is_not_one(name, tmp_path, capsys):
    frag = _wrong_frag(tmp_path, "alpha.frag", (PHONG_OUTPUT, ALPHA_OUTPUTS[name]))
    code, out, err = run(capsys, "check", _scene_96(tmp_path), "--frag", frag, "--json")
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    assert case["passed"] is False and case["coverage_mismatch"] == 0 and case["max_at"]["channel"] == "A"
    if name == "inf":
        assert case["nonfinite"] == case["covered"] > 0 and case["max_abs"] is None and case["alpha_mismatch"] == 0
    else:
        assert case["alpha_mismatch"] == case["nfail"] == case["covered"] > 0 and case["nonfinite"] == 0
        assert f"{case['covered']} pixels: alpha differs from the CPU's by more than" in "; ".join(case["reasons"])
    explicit = _wrong_frag(tmp_path, "alpha_one.frag", (PHONG_OUTPUT, "frag_color = vec4(I, 0.5 + 0.5);"))
    code, out, err = run(capsys, "check", _scene_96(tmp_path), "--frag", explicit, "--json")
    assert code == 0 and json.loads(out)["cases"][0]["alpha_mismatch"] == 0, err


def test_update_refuses_to_store_a_frame_with_a_non_finite_alpha(tmp_path, capsys):
    frag = _wrong_frag(tmp_path, "alpha.frag", (PHONG_OUTPUT, ALPHA_OUTPUTS["inf"]))
    scene, refs = _scene_96(tmp_path), tmp_path / "refs"
    code, out, err = run(capsys, "check", scene, "--frag", frag, "--references", refs, "--update", "--no-cpu")
    assert code == 2 and err.count("\n") == 1, err
    assert "cannot write reference:" in err and "are NaN or Inf (in A); a reference must be finite" in err
    assert list(refs.iterdir()) == []
