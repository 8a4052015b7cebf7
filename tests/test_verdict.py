"""check's verdict per pixel and channel: a pixel fails above ``max(threshold, bound[y, x, c])``,
a covered pixel whose bound is wider than the output can show is unverifiable, and a case
with such pixels and no failing rule is UNVERIFIED (exit 3 unless ``--allow-unverified``).

Every rule has a case where it must fail and one where it must pass: through
``compare.compare`` on synthetic frames and bound images, through the command line (the
summary, ``--json``, JUnit XML, the report) and through the pytest plugin.

The scenes of issue item 1 (``ip = [1000, 1, 1]``, a light behind the model) depend on the
CPU reference's own bound image (``Frame.bound``): until the CPU frame carries one, the
tests give them a synthetic per-pixel bound (:func:`_bound_of`, see there), and the command
line, which has only the frame-level bound, says UNVERIFIED where it used to say PASS.
"""

import base64
import dataclasses
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cli import main
from phongref.cpu_ref.output import Frame
from phongref.validate import bounds, ci, compare
from phongref.validate.check import EXIT_FAILED, EXIT_PASSED, EXIT_UNVERIFIED

SHADERS = Path(__file__).parent.parent / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"
# Has the CPU reference's bound image landed (Frame.bound, rendered by check)?
BOUND_IMAGE = "bound" in {f.name for f in dataclasses.fields(Frame)}
T = compare.DEFAULT_THRESHOLD
F = compare.UNVERIFIABLE


@dataclasses.dataclass(frozen=True)
class BoundFrame(Frame):
    """A CPU frame carrying its bound image, as ``Frame.bound`` will."""

    bound: np.ndarray | None = None


def _frames(value=0.5, size=8):
    """(gpu, cpu) copies of one frame covering a 4x4 block of a size x size image, at ``value``."""
    covered = np.zeros((size, size), bool)
    covered[2:6, 2:6] = True
    rgb = np.where(covered[..., None], value, 0.0) * np.ones(3)
    alpha = covered.astype(np.float32)
    depth = np.where(covered, 0.5, 1.0).astype(np.float32)
    return Frame(rgb.copy(), alpha, depth), Frame(rgb, alpha.copy(), depth)


def _off(frame, y, x, c, by):
    rgb = np.array(frame.rgb)
    rgb[y, x, c] += by
    return Frame(rgb, frame.alpha, frame.depth)


def _bound(size=8, at=None, value=0.0):
    b = np.zeros((size, size, 3))
    if at is not None:
        b[at] = value
    return b


NO_EDGE = np.zeros((8, 8), bool)


# --- the per-pixel allowance --------------------------------------------------------


def test_a_pixel_fails_above_the_larger_of_the_floor_and_its_own_bound():
    gpu, cpu = _frames()
    wrong = _off(gpu, 3, 4, 1, 3.4e-3)
    bound = _bound(at=(3, 4, 1), value=3.5e-3)
    result = compare.compare(wrong, cpu, NO_EDGE, bound=bound)[0]
    assert result.verdict == "PASS" and result.nfail == 0  # 3.4e-3 <= max(1e-3, 3.5e-3)
    result = compare.compare(_off(gpu, 3, 4, 1, 3.6e-3), cpu, NO_EDGE, bound=bound)[0]
    assert result.verdict == "FAIL" and result.nfail == 1 and (result.max_x, result.max_y) == (4, 3)


def test_an_error_twice_the_bound_and_above_the_floor_fails():
    # The larger of the two, not their sum: with the sum, 1.2e-3 would pass under a 0.5e-3 bound.
    gpu, cpu = _frames()
    bound = _bound(at=(3, 4, 1), value=0.5e-3)
    assert compare.compare(_off(gpu, 3, 4, 1, 1.2e-3), cpu, NO_EDGE, bound=bound)[0].verdict == "FAIL"
    assert compare.compare(_off(gpu, 3, 4, 1, 0.9e-3), cpu, NO_EDGE, bound=bound)[0].passed


def test_the_bound_is_each_pixels_and_each_channels_own():
    gpu, cpu = _frames()
    bound = _bound(at=(3, 4, 1), value=3.5e-3)  # green at (4, 3) only
    for y, x, c in ((3, 4, 0), (3, 4, 2), (3, 3, 1), (4, 4, 1)):  # another channel, another pixel
        result = compare.compare(_off(gpu, y, x, c, 3e-3), cpu, NO_EDGE, bound=bound)[0]
        assert result.verdict == "FAIL" and result.nfail == 1, (y, x, c)


def test_the_floor_stays_the_smallest_allowance():
    gpu, cpu = _frames()
    assert compare.compare(_off(gpu, 3, 3, 0, 0.9e-3), cpu, NO_EDGE, bound=_bound())[0].passed
    assert compare.compare(_off(gpu, 3, 3, 0, 1.1e-3), cpu, NO_EDGE, bound=_bound())[0].verdict == "FAIL"


def test_the_cpu_frames_bound_is_the_default_and_replaces_the_frame_level_parts():
    gpu, cpu = _frames()
    wrong = _off(gpu, 3, 3, 0, 3e-3)
    assert compare.compare(wrong, cpu, NO_EDGE, scale=3.5e-3)[0].passed  # the frame-level part passes it
    carried = BoundFrame(cpu.rgb, cpu.alpha, cpu.depth, bound=_bound())
    result = compare.compare(wrong, carried, NO_EDGE, scale=3.5e-3)[0]
    assert result.verdict == "FAIL" and result.per_pixel_bound  # the pixel's own bound (0) rules
    carried = BoundFrame(cpu.rgb, cpu.alpha, cpu.depth, bound=_bound(at=(3, 3, 0), value=3.5e-3))
    assert compare.compare(wrong, carried, NO_EDGE)[0].passed


def test_without_a_bound_image_the_frame_level_parts_apply_as_before():
    gpu, cpu = _frames(0.5)
    # max(1e-3, 1e-3 + 0.002 * 0.5) = 2e-3 allowed
    assert compare.compare(_off(gpu, 3, 3, 2, 1.9e-3), cpu, NO_EDGE, relative=2e-3, scale=1e-3)[0].passed
    result = compare.compare(_off(gpu, 3, 3, 2, 2.1e-3), cpu, NO_EDGE, relative=2e-3, scale=1e-3)[0]
    assert result.verdict == "FAIL" and not result.per_pixel_bound
    image = compare.allowance_image(cpu.rgb, 2e-3, (1e-3, 0.0, 0.0))
    assert image[3, 3].tolist() == pytest.approx([2e-3, 1e-3, 1e-3]) and image[0, 0].tolist() == [1e-3, 0.0, 0.0]


def test_a_bound_of_the_wrong_shape_or_sign_is_refused():
    gpu, cpu = _frames()
    with pytest.raises(ValueError, match="bound must be"):
        compare.compare(gpu, cpu, NO_EDGE, bound=np.zeros((8, 8)))
    with pytest.raises(ValueError, match=">= 0"):
        compare.compare(gpu, cpu, NO_EDGE, bound=_bound(at=(0, 0, 0), value=-1.0))


# --- the edge rules' allowance ------------------------------------------------------


def test_an_edge_pixel_is_allowed_the_largest_bound_of_its_neighbourhood():
    gpu, cpu = _frames()
    wrong = _off(gpu, 2, 2, 0, 2.4e-3)  # a corner pixel of the block
    bound = _bound(at=(3, 3, 0), value=2.5e-3)  # its inner neighbour's bound
    edge = np.zeros((8, 8), bool)
    assert compare.compare(wrong, cpu, edge, bound=bound)[0].verdict == "FAIL"  # not an edge pixel: its own (0)
    edge[2, 2] = True
    assert compare.compare(wrong, cpu, edge, bound=bound)[0].passed
    assert compare.compare(_off(gpu, 2, 2, 0, 2.6e-3), cpu, edge, bound=bound)[0].verdict == "FAIL"
    far = _bound(at=(5, 5, 0), value=2.5e-3)  # outside its 3x3 neighbourhood
    assert compare.compare(wrong, cpu, edge, bound=far)[0].verdict == "FAIL"


def test_an_edge_fragments_own_bound_widens_its_match():
    from types import SimpleNamespace

    gpu, cpu = _frames()
    edge = np.zeros((8, 8), bool)
    edge[2, 2] = True
    shown = _off(gpu, 2, 2, 0, 0.2)  # the GPU shows another primitive's value there
    fragment = lambda bound: SimpleNamespace(rows=np.array([2]), cols=np.array([2]),  # noqa: E731
                                             rgb=np.array([[0.5 + 0.2 - 3e-3, 0.5, 0.5]]), bound=bound)
    assert compare.compare(shown, cpu, edge, bound=_bound(), fragments=fragment(None))[0].verdict == "FAIL"
    assert compare.compare(shown, cpu, edge, bound=_bound(), fragments=fragment(np.array([[3.1e-3, 0, 0]])))[0].passed
    assert compare.compare(shown, cpu, edge, bound=_bound(),
                           fragments=fragment(np.array([[2.5e-3, 0, 0]])))[0].verdict == "FAIL"


# --- unverifiable pixels ------------------------------------------------------------


@pytest.mark.parametrize("value", [0.5, 10.0])
def test_a_bound_wider_than_an_8_bit_step_of_the_value_is_unverifiable(value):
    gpu, cpu = _frames(value)
    limit = F * max(1.0, value)
    result = compare.compare(gpu, cpu, NO_EDGE, bound=_bound(at=(3, 4, 2), value=1.01 * limit))[0]
    assert result.verdict == "UNVERIFIED" and result.unverified == 1 and not result.passed and not result.failed
    w = result.worst_unverified
    assert (w.x, w.y, w.channel, w.cpu) == (4, 3, "B", value) and w.bound == pytest.approx(1.01 * limit)
    assert "1 of 16 pixels unverifiable" in result.unverified_text and "worst at (4, 3) B" in result.unverified_text
    result = compare.compare(gpu, cpu, NO_EDGE, bound=_bound(at=(3, 4, 2), value=0.99 * limit))[0]
    assert result.verdict == "PASS" and result.unverified == 0 and result.worst_unverified is None


def test_the_limit_is_settable_and_the_rule_can_be_allowed_or_turned_off():
    gpu, cpu = _frames()
    bound = _bound(at=(3, 4, 2), value=0.01)
    assert compare.compare(gpu, cpu, NO_EDGE, bound=bound, unverifiable=0.02)[0].verdict == "PASS"
    assert compare.compare(gpu, cpu, NO_EDGE, bound=bound, unverifiable=0.005)[0].verdict == "UNVERIFIED"
    allowed = compare.compare(gpu, cpu, NO_EDGE, bound=bound, allow_unverified=True)[0]
    assert allowed.verdict == "PASS" and allowed.unverified == 1 and allowed.unverified_allowed
    off = compare.compare(gpu, cpu, NO_EDGE, bound=bound, unverifiable=None)[0]
    assert off.verdict == "PASS" and off.unverified == 0


def test_a_failing_rule_wins_over_unverified_and_the_background_is_never_unverifiable():
    gpu, cpu = _frames()
    bound = _bound(at=(3, 4, 2), value=0.01)
    result = compare.compare(_off(gpu, 2, 2, 0, 0.1), cpu, NO_EDGE, bound=bound)[0]
    assert result.verdict == "FAIL" and result.unverified == 1
    background = _bound(at=(0, 0, 0), value=1.0)  # a pixel no image covers
    assert compare.compare(gpu, cpu, NO_EDGE, bound=background)[0].verdict == "PASS"
    nan = _bound(at=(3, 3, 1), value=np.nan)  # no bound known: unbounded, so unverifiable
    assert compare.compare(gpu, cpu, NO_EDGE, bound=nan)[0].verdict == "UNVERIFIED"


def test_the_frame_level_parts_leave_wide_pixels_unverifiable():
    """Issue item 2: the naive form's amplification at a large n (here a relative part of 1%)
    makes every bright pixel unverifiable: UNVERIFIED, no longer PASS; a dark one is verifiable."""
    gpu, cpu = _frames(0.5)
    assert compare.compare(gpu, cpu, NO_EDGE, relative=0.01)[0].verdict == "UNVERIFIED"
    gpu, cpu = _frames(0.3)  # 0.01 * 0.3 < 1/256
    assert compare.compare(gpu, cpu, NO_EDGE, relative=0.01)[0].verdict == "PASS"


def test_the_unverifiable_mask_is_the_counted_pixels():
    gpu, cpu = _frames()
    bound = _bound(at=(3, 4, 2), value=0.01)
    bound[5, 5, 0] = 0.02
    mask = compare.unverifiable_pixels(cpu, F, bound=bound)
    assert mask.sum() == compare.compare(gpu, cpu, NO_EDGE, bound=bound)[0].unverified == 2
    assert mask[3, 4] and mask[5, 5]
    heat = compare.heat_map_bytes(np.zeros((8, 8), np.float32), mask)
    assert (heat[mask] == compare.MASK_COLOUR).all() and not (heat[~mask] == compare.MASK_COLOUR).all(axis=-1).any()


# --- the rule text ------------------------------------------------------------------


def test_the_rule_summarises_the_bound_image_median_max_and_where():
    gpu, cpu = _frames()
    bound = np.where(cpu.covered[..., None], 3.1e-6, 0.0) * np.ones(3)
    bound[3, 4, 0] = 5.2e-4
    result = compare.compare(gpu, cpu, NO_EDGE, bound=bound)[0]
    assert result.rule == "max(0.001, bound) (bound median 3.1e-06, max 0.00052 at (4, 3) R)"
    assert result.bound_median == pytest.approx(3.1e-6)
    assert (result.bound_max.x, result.bound_max.y, result.bound_max.channel) == (4, 3, "R")
    assert compare.compare(gpu, cpu, NO_EDGE, bound=_bound())[0].rule == "0.001"


# --- issue item 1: the bound follows the lights that light the pixel ------------------

# The seed's scene, 48x48, one light at Ip = (1000, 1, 1) at (0, 0, z).
RED = ("[image]\nwidth = 48\nheight = 48\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = {n}\n"
       "[lights]\npoints = [{{ position = [0, 0, {z}], ip = [1000, 1, 1] }}]\n")


def _bound_of(frame, scene):
    """The CPU frame's own bound image where it carries one (``Frame.bound``); else a synthetic one
    in its place: where the light lights the pixel, the frame-level part of each channel (its own
    Ip); where it lights none, the rounding of the value alone, 64u relative, above what a float32
    sum of a few terms can do."""
    own = getattr(frame, "bound", None)
    if own is not None:
        return own
    b = bounds.derived(scene)
    rgb = np.asarray(frame.rgb, np.float64)
    unlit = np.isclose(rgb, rgb[frame.covered].min(axis=0)) if frame.covered.any() else np.ones_like(rgb, bool)
    lit = np.broadcast_to(np.asarray(b.scale) + b.relative * np.abs(rgb), rgb.shape)
    return np.where(frame.covered[..., None], np.where(unlit, 64 * 2.0**-24 * np.abs(rgb), lit), 0.0)


def _cpu(scene_text):
    scene = phongref.load_scene(scene_text)
    cpu = phongref.render(scene, "cpu")
    return scene, cpu


@pytest.mark.parametrize("n", [100, 1e4])
def test_a_red_light_passes_no_error_in_green_or_blue(n):
    """ip = [1000, 1, 1]: green 0.6% high (the issue's n = 100 case) or blue + 0.04 (its n = 1e4
    case) fails; the correct frame passes (per-pixel bound: see _bound_of)."""
    scene, cpu = _cpu(RED.format(n=n, z=2))
    bound = _bound_of(cpu.frame, scene)
    assert compare.compare(cpu.frame, cpu.frame, cpu.edges, bound=bound)[0].verdict != "FAIL"
    covered = cpu.frame.covered
    for channel, off in ((1, 0.006), (2, 0.04)):
        rgb = np.array(cpu.frame.rgb)
        rgb[..., channel] += np.where(covered, off, 0.0)
        wrong = Frame(rgb, cpu.frame.alpha, cpu.frame.depth)
        result = compare.compare(wrong, cpu.frame, cpu.edges, bound=bound)[0]
        assert result.verdict == "FAIL" and result.nfail > 0.9 * result.covered, (channel, result.nfail)


def test_a_light_behind_the_model_widens_no_pixel():
    """A light of Ip = 1000 behind the model lights no visible pixel: red + 0.006 on every pixel fails
    against the per-pixel bound (see _bound_of); the frame-level bound can only say UNVERIFIED."""
    scene, cpu = _cpu(RED.format(n=100, z=-20))
    covered = cpu.frame.covered
    assert covered.any() and np.asarray(cpu.frame.rgb)[covered].max() < 1.5  # lit by the ambient term only
    rgb = np.array(cpu.frame.rgb)
    rgb[..., 0] += np.where(covered, 0.006, 0.0)  # red: green and blue have their own bound already
    wrong = Frame(rgb, cpu.frame.alpha, cpu.frame.depth)
    bound = _bound_of(cpu.frame, scene)
    result = compare.compare(wrong, cpu.frame, cpu.edges, bound=bound)[0]
    assert result.verdict == "FAIL" and result.nfail > 0.9 * result.covered
    assert compare.compare(cpu.frame, cpu.frame, cpu.edges, bound=bound)[0].verdict == "PASS"
    b = bounds.derived(scene)
    frame_level = compare.compare(wrong, cpu.frame, cpu.edges, relative=b.relative, scale=b.scale)[0]
    assert frame_level.verdict != "PASS"  # it used to pass


def test_check_does_not_pass_a_wrong_shader_under_a_light_behind_the_model(tmp_path, capsys):
    """The command line: 1 (FAIL) once check renders the bound image, 3 (UNVERIFIED) with the
    frame-level bound it has until then; never 0, as it was."""
    scene = tmp_path / "behind.toml"
    scene.write_text(RED.format(n=100, z=-20))
    frag = _frag(tmp_path, "frag_color = vec4(I + vec3(0.006, 0.0, 0.0), 1.0);")  # red, the bright light's
    code, out, _ = run(capsys, "check", scene, "--frag", frag, "--json")
    assert code == (EXIT_FAILED if BOUND_IMAGE else EXIT_UNVERIFIED), out


# --- the command line ---------------------------------------------------------------

# Odd: the centre pixel is on the highlight's peak, where n = 1e20's per-pixel bound is wide.
SEED = ("[image]\nwidth = 33\nheight = 33\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = {n}\n"
        "[lights]\npoints = [{{ position = [0, 0, 2], ip = 1.0 }}]\n")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _frag(tmp_path, output):
    source = (SHADERS / "phong.frag").read_text()
    assert PHONG_OUTPUT in source
    path = tmp_path / "wrong.frag"
    path.write_text(source.replace(PHONG_OUTPUT, output))
    return path


@pytest.fixture
def scenes(tmp_path):
    """The seed (verifiable) and the stable form at n = 1e20 (its absolute part is ~5000)."""
    paths = {"seed": tmp_path / "seed.toml", "wide": tmp_path / "wide.toml"}
    paths["seed"].write_text(SEED.format(n=100))
    paths["wide"].write_text(SEED.format(n=1e20))
    return paths


def test_check_exit_status_per_verdict(scenes, tmp_path, capsys):
    seed, wide = scenes["seed"], scenes["wide"]
    assert run(capsys, "check", seed)[0] == EXIT_PASSED
    code, out, _ = run(capsys, "check", seed, wide)
    assert code == EXIT_UNVERIFIED and out.splitlines()[-1].startswith("check: 1 passed, 0 failed, 1 unverified")
    assert run(capsys, "check", seed, wide, "--allow-unverified")[0] == EXIT_PASSED
    assert run(capsys, "check", seed, wide, "--unverifiable-above", "1e6")[0] == EXIT_PASSED
    assert run(capsys, "check", seed, "--unverifiable-above", "1e-9")[0] == EXIT_UNVERIFIED
    frag = _frag(tmp_path, "frag_color = vec4(I + vec3(0.1), 1.0);")
    assert run(capsys, "check", seed, "--frag", frag)[0] == EXIT_FAILED
    code, out, _ = run(capsys, "check", seed, wide, "--frag", frag)  # a failure wins over UNVERIFIED
    assert code == EXIT_FAILED
    for bad in ("0", "-1", "nan", "x"):
        code, _, err = run(capsys, "check", seed, "--unverifiable-above", bad)
        assert code == 2 and "--unverifiable-above" in err and err.count("\n") == 1


def test_check_json_says_the_verdict_the_count_and_the_bound_summary(scenes, capsys):
    code, out, _ = run(capsys, "check", scenes["seed"], scenes["wide"], "--json")
    doc = json.loads(out)
    assert code == EXIT_UNVERIFIED and doc["verdict"] == "UNVERIFIED" and doc["passed"] is False
    seed, wide = doc["cases"]
    assert seed["verdict"] == "PASS" and seed["unverified"] == 0 and seed["worst_unverified"] is None
    assert list(seed["bound"]) == ["median", "max", "max_at", "per_pixel"]
    assert list(seed["bound"]["max_at"]) == ["x", "y", "channel"]
    assert 0 < seed["bound"]["median"] <= seed["bound"]["max"] < 1e-4
    assert seed["bound"]["per_pixel"] is BOUND_IMAGE
    # the CPU frame's per-pixel bound: only the highlight's peak is beyond float32 at n = 1e20
    assert wide["verdict"] == "UNVERIFIED" and 0 < wide["unverified"] < wide["covered"] and wide["reasons"] == []
    assert wide["unverifiable_above"] == F and wide["unverified_allowed"] is False
    assert list(wide["worst_unverified"]) == ["x", "y", "channel", "bound", "cpu"]
    assert wide["bound"]["max"] > 0.1  # the peak's specular may be anything in Ks [0, 1] (the frame-level part was 5e3)
    code, out, _ = run(capsys, "check", scenes["seed"], scenes["wide"], "--json", "--allow-unverified")
    doc = json.loads(out)
    assert code == EXIT_PASSED and doc["verdict"] == "PASS" and doc["passed"] is True
    assert doc["cases"][1]["unverified_allowed"] is True and doc["cases"][1]["unverified"] > 0


def test_check_summary_names_the_worst_unverifiable_pixel(scenes, capsys):
    code, out, _ = run(capsys, "check", scenes["seed"], scenes["wide"])
    rows = out.splitlines()
    assert rows[1].startswith("UNVERIFIED ") and rows[2].startswith("PASS ")  # failures, then UNVERIFIED first
    line, = (r for r in rows if r.startswith(f"UNVERIFIED {scenes['wide']} ["))
    assert re.search(r"\d+ of \d+ pixels unverifiable .*worst at \(\d+, \d+\) [RGB], bound [0-9.e+]+ at CPU value", line)


def test_junit_and_annotations_give_unverified_a_state_of_its_own(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    junit = tmp_path / "out.xml"
    frag = _frag(tmp_path, "frag_color = vec4(I + vec3(0.1), 1.0);")
    code, out, _ = run(capsys, "check", scenes["seed"], scenes["wide"], "--junit-xml", junit)
    assert code == EXIT_UNVERIFIED
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("skipped") == "1" and suite.get("failures") == "0"
    seed, wide = suite.iter("testcase")
    assert seed.find("skipped") is None and seed.find("failure") is None
    props = {p.get("name"): p.get("value") for p in wide.iter("property")}
    assert props["verdict"] == "UNVERIFIED" and int(props["unverified"]) > 0
    assert wide.find("skipped").get("message").startswith("UNVERIFIED ") and wide.find("failure") is None
    warning, = (line for line in out.splitlines() if line.startswith("::warning "))
    assert "UNVERIFIED" in warning and not any(line.startswith("::error") for line in out.splitlines())
    # A failing case is a failure, never skipped.
    code, out, _ = run(capsys, "check", scenes["seed"], "--frag", frag, "--junit-xml", junit)
    testcase = ET.parse(junit).getroot().find("testsuite").find("testcase")
    assert code == EXIT_FAILED and testcase.find("failure") is not None and testcase.find("skipped") is None
    assert any(line.startswith("::error ") for line in out.splitlines())


def test_the_report_masks_unverifiable_pixels(scenes, tmp_path, capsys):
    report = tmp_path / "report"
    code, out, _ = run(capsys, "check", scenes["seed"], scenes["wide"], "--report", report, "--json")
    case = json.loads(out)["cases"][1]
    page = (report / "index.html").read_text()
    assert '<span class="badge">UNVERIFIED</span>' in page and "1 unverified" in page
    assert page.count("cyan: ") == 1 and f"cyan: {case['unverified']} unverifiable pixel" in page
    assert "<dt>bound</dt><dd>median " in page
    # The wide case's heat map: its unverifiable pixels, and only they, in the mask's colour.
    heats = re.findall(r'id="diff-\d+" class="px" src="data:image/png;base64,([^"]+)"', page)
    masked = [_png_pixels(tmp_path, h) for h in heats]
    counts = sorted(int((p[..., :3] == compare.MASK_COLOUR).all(axis=-1).sum()) for p in masked)
    assert counts == [0, case["unverified"]]


def _png_pixels(tmp_path, data):
    from phongref.cpu_ref.output import read_image

    path = tmp_path / "heat.png"
    path.write_bytes(base64.b64decode(data))
    pixels, _ = read_image(path)
    return np.rint(np.asarray(pixels, np.float64) * (255 if pixels.dtype.kind == "f" else 1)).astype(int)


def test_the_api_takes_a_bound_and_the_unverifiable_limit():
    gpu, cpu = _frames()
    a = np.dstack([gpu.rgb, gpu.alpha])
    b = np.dstack([cpu.rgb, cpu.alpha])
    a[3, 4, 1] += 3.4e-3
    bound = _bound(at=(3, 4, 1), value=3.5e-3)
    assert phongref.compare(a, b, bound=bound).verdict == "PASS"
    assert phongref.compare(a, b).verdict == "FAIL"
    assert phongref.compare(a, b, bound=bound, unverifiable_above=1e-3).verdict == "UNVERIFIED"
    assert phongref.compare(a, b, bound=bound, unverifiable_above=1e-3, allow_unverified=True).passed


# --- the pytest plugin --------------------------------------------------------------


def test_the_plugin_fails_an_unverified_check_unless_allowed(pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    pytester.makefile(".toml", wide=SEED.format(n=1e20))
    pytester.makepyfile(test_user="""
        import pytest

        def test_unverified(phongref):
            phongref.check("wide.toml")

        def test_allowed(phongref):
            checked = phongref.check("wide.toml", allow_unverified=True)
            assert checked.cpu.verdict == "PASS" and checked.cpu.unverified > 0

        def test_limit(phongref):
            phongref.check("wide.toml", unverifiable_above=1e6)

        def test_bad_limit(phongref):
            with pytest.raises(ValueError, match="unverifiable_above"):
                phongref.check("wide.toml", unverifiable_above=0)
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=3, failed=1)
    assert any(line.startswith("E ") and "UNVERIFIED " in line for line in result.outlines)
