"""``check``'s scale-aware threshold: an absolute floor plus the float32 rounding
bound of phongref.validate.bounds, relative to the CPU value."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cli import main
from phongref.cpu_ref import rounding
from phongref.cpu_ref.output import Frame
from phongref.validate import bounds, compare

SHADERS = Path(__file__).parent.parent / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"
# The seed's scene (demo B, n = 100) at 96x96, one light of intensity Ip.
SEED = ("[image]\nwidth = 96\nheight = 96\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = 100\n"
        "[lights]\npoints = [{{ position = [0, 0, 2], ip = {ip} }}]\n")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _scene(tmp_path, ip, name="s.toml", specular_eval=None):
    path = tmp_path / name
    shading = "" if specular_eval is None else f'[shading]\nspecular_eval = "{specular_eval}"\n'
    path.write_text(SEED.format(ip=ip) + shading)
    return path


def _frag(tmp_path, output):
    source = (SHADERS / "phong.frag").read_text()
    assert PHONG_OUTPUT in source
    path = tmp_path / "wrong.frag"
    path.write_text(source.replace(PHONG_OUTPUT, output))
    return path


def test_the_derived_bound_follows_the_counted_ulps():
    scene = phongref.load_scene(SEED.format(ip=1.0), shading={"specular_eval": "naive"})
    b = bounds.derived(scene)
    u = 2.0**-24
    assert rounding.DOT == 38 * u and rounding.SPECULAR_BASE["phong"] == 133.5 * u
    expected = (10 + 6 + 4 + 1) * u + 100 * (133.5 * u + 2.0**-21 * math.log(2))
    assert b.relative == pytest.approx(expected, rel=1e-12)
    assert 8e-4 < b.relative < 8.5e-4  # below a quarter of an 8-bit step, relative
    assert max(b.scale) < 1e-5  # at Ip = 1 the floor 1e-3 rules
    bright = bounds.derived(phongref.load_scene(SEED.format(ip=1000.0), shading={"specular_eval": "naive"}))
    assert bright.relative == b.relative and bright.scale == pytest.approx([1000 * s for s in b.scale])
    # More lights, a longer sum; Blinn's base is shorter than R.V's; the exponent amplifies.
    assert bounds.derived(scene.with_overrides(material={"n": 1000})).relative > 9 * b.relative
    assert bounds.derived(scene.with_overrides(shading={"specular": "blinn"})).relative < b.relative


def test_the_stable_forms_bound_is_absolute_and_grows_as_the_root_of_n():
    from phongref.cpu_ref.rounding import specular_bound

    u = 2.0**-24
    scene = phongref.load_scene(SEED.format(ip=1.0))  # stable, the default
    b = bounds.derived(scene)
    assert b.relative == pytest.approx((10 + 6 + 4 + 1) * u, rel=1e-12)
    assert b.scale == pytest.approx([0.5 * rounding.DOT + 0.5 * specular_bound(100.0)] * 3, rel=1e-12)
    steep = bounds.derived(scene.with_overrides(material={"n": 1e6}))
    assert steep.relative == b.relative  # no exponent amplification
    assert steep.scale[0] / b.scale[0] == pytest.approx(
        (0.5 * rounding.DOT + 0.5 * specular_bound(1e6)) / (0.5 * rounding.DOT + 0.5 * specular_bound(100.0)))
    naive = bounds.derived(scene.with_overrides(material={"n": 1e6}, shading={"specular_eval": "naive"}))
    assert naive.relative > 0.5 > 100 * max(steep.scale)  # the naive bound passes nearly anything there


@pytest.mark.parametrize("specular_eval", ["naive", "stable"])
@pytest.mark.parametrize("ip", [1000, 1e6])
def test_a_bright_scene_passes_on_rounding_alone(ip, specular_eval, tmp_path, capsys):
    scene = _scene(tmp_path, ip, specular_eval=specular_eval)
    # No false failure.  At Ip = 1e6 the per-pixel bound is wider than an 8-bit step where the
    # light is that bright: allowed here, this test is about failures.
    code, out, err = run(capsys, "check", scene, "--json", "--allow-unverified")
    assert code == 0, out
    case = json.loads(out)["cases"][0]
    assert case["nfail"] == 0 and case["verdict"] == "PASS"
    assert case["threshold"] == compare.DEFAULT_THRESHOLD
    # the CPU frame's per-pixel bound image, not the frame-level parts, is the allowance
    assert case["relative_threshold"] == 0 and case["scale_threshold"] == 0
    assert case["bound"]["max"] > 0
    # Above the floor, the scale-aware parts are what pass it: the seed's naive
    # pow at Ip = 1000 (the reported false failure, measured max 0.012) and
    # either form at Ip = 1e6; the stable form at Ip = 1000 stays under the
    # floor by itself (measured 4.9e-4).
    above_floor = case["max_abs"] > compare.DEFAULT_THRESHOLD
    assert above_floor == (specular_eval == "naive" or ip == 1e6), case["max_abs"]
    # The absolute rule alone then fails it: the floor is not enough at this scale.
    code, out, err = run(capsys, "check", scene, "--json", "--threshold", "1e-3")
    case = json.loads(out)["cases"][0]
    assert case["relative_threshold"] == 0 and case["scale_threshold"] == 0 and case["scale_threshold_rgb"] == [0] * 3
    assert (code == 1 and case["nfail"] > 0) == above_floor


@pytest.mark.parametrize("ip", [1, 1000])
def test_a_wrong_shader_still_fails(ip, tmp_path, capsys):
    """1% too bright: above the bound at any scale."""
    frag = _frag(tmp_path, "frag_color = vec4(1.01 * I, 1.0);")
    code, out, err = run(capsys, "check", _scene(tmp_path, ip), "--frag", frag, "--json")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["nfail"] > 100, out
    assert "max(0.001, bound) (bound median " in case["reasons"][0]


def test_an_error_of_the_bright_scenes_size_fails_at_ip_1(tmp_path, capsys):
    """The 0.012 that rounding makes at Ip = 1000 is a real error at Ip = 1."""
    frag = _frag(tmp_path, "frag_color = vec4(I + vec3(0.012), 1.0);")
    code, out, err = run(capsys, "check", _scene(tmp_path, 1), "--frag", frag, "--json")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["nfail"] > 0.99 * case["covered"]  # all but edge pixels next to a match


def _exact_and_injected(scene, factor):
    """The CPU frame of the scene, and a copy with the brightest pixel's R off by
    factor times its allowance, max(floor, scale + relative * |value|)."""
    cpu = phongref.render(scene, "cpu", bound=False)  # the frame-level parts, not the bound image
    rgb = np.array(cpu.frame.rgb, np.float64)
    b = bounds.derived(scene)
    y, x = np.unravel_index(np.argmax(rgb[..., 0] * cpu.frame.covered), rgb.shape[:2])
    value = rgb[y, x, 0]
    rgb[y, x, 0] += factor * max(compare.DEFAULT_THRESHOLD, b.scale[0] + b.relative * abs(value))
    f = cpu.frame
    return cpu, Frame(rgb, f.alpha, f.depth), b, value


@pytest.mark.parametrize("factor, passes", [(1.05, False), (0.95, True)])
def test_a_relative_error_injected_at_ip_1000_is_judged_by_the_bound(factor, passes):
    scene = phongref.load_scene(SEED.format(ip=1000.0))
    cpu, injected, b, value = _exact_and_injected(scene, factor)
    assert value > 500  # the highlight
    result, _ = compare.compare(injected, cpu.frame, cpu.edges, relative=b.relative, scale=b.scale)
    # (passing: no rule fails; the frame-level bound leaves dim pixels unverifiable at Ip = 1000)
    assert result.failed is not passes and result.nfail == (0 if passes else 1)
    # The API's compare applies the same rule to images of the scene.
    assert phongref.compare(injected.rgb, cpu.rgb, scene=scene, edges=cpu.edges).failed is not passes


def _flat(value, other):
    covered = np.ones((4, 4), bool)
    frame = lambda v: Frame(np.full((4, 4, 3), v), covered.astype(np.float32), np.full((4, 4), 0.5, np.float32))  # noqa: E731
    return frame(other), frame(value), np.zeros((4, 4), bool)


def test_the_relative_part_must_fail_and_must_pass():
    # 1000 +- max(1e-3, 1e-4 * 1000) = 0.1 allowed
    gpu, cpu, edge = _flat(1000.0, 1000.0 + 0.099)
    assert compare.compare(gpu, cpu, edge, 1e-3, relative=1e-4)[0].passed
    gpu, cpu, edge = _flat(1000.0, 1000.0 + 0.101)
    result = compare.compare(gpu, cpu, edge, 1e-3, relative=1e-4)[0]
    assert not result.passed and result.nfail == 16
    assert "max(0.001, bound) (bound median 0.1, max 0.1 at (0, 0) R)" in result.reasons[0]
    # Relative to the CPU value: the same difference at value 1 fails.
    gpu, cpu, edge = _flat(1.0, 1.0 + 0.1)
    assert not compare.compare(gpu, cpu, edge, 1e-3, relative=1e-4)[0].passed
    # Without a relative part the absolute rule is as before.
    gpu, cpu, edge = _flat(1000.0, 1000.0 + 0.1)
    assert not compare.compare(gpu, cpu, edge, 1e-3)[0].passed
    # An Inf never widens the threshold of its neighbours.
    gpu, cpu, edge = _flat(1000.0, 1000.0)
    cpu.rgb[1, 1] = np.inf
    edge[:] = True
    assert not compare.compare(gpu, cpu, edge, 1e-3, relative=1e-4)[0].passed


def test_relative_and_threshold_options(tmp_path, capsys):
    scene = _scene(tmp_path, 1000)
    code, out, err = run(capsys, "check", scene, "--json", "--relative", "1e-4")
    case = json.loads(out)["cases"][0]
    assert case["relative_threshold"] == 1e-4 and case["scale_threshold"] == 0 and case["threshold"] == 1e-3
    code, out, err = run(capsys, "check", scene, "--json", "--threshold", "0.05", "--relative", "1e-3")
    case = json.loads(out)["cases"][0]
    assert code == 0 and case["threshold"] == 0.05 and case["relative_threshold"] == 1e-3
    code, out, err = run(capsys, "check", scene)
    assert "threshold max(0.001, each pixel's float32 bound)" in out.splitlines()[-1]
    for bad in ("-1", "nan", "x"):
        code, out, err = run(capsys, "check", scene, "--relative", bad)
        assert code == 2 and "--relative" in err and err.count("\n") == 1


def test_scene_bounds_derives_unless_a_relative_part_is_given():
    from phongref.validate.cases import scene_bounds

    scene = phongref.load_scene(SEED.format(ip=1000.0))
    assert scene_bounds(scene) == (bounds.derived(scene).relative, bounds.derived(scene).scale)
    assert scene_bounds(scene, 1e-4) == (1e-4, (0.0, 0.0, 0.0))


def test_the_summary_notes_a_bound_too_wide_to_check_much(tmp_path, capsys):
    path = tmp_path / "sharp.toml"
    # an odd size: the centre pixel is on the highlight's peak, where the per-pixel bound is wide
    sharp = SEED.format(ip=1.0).replace("n = 100", "n = 100000").replace("= 96", "= 97")
    path.write_text(sharp + '[shading]\nspecular_eval = "naive"\n')
    code, out, err = run(capsys, "check", path)
    # The naive pow's amplification at n = 1e5 is wider than an 8-bit step at the highlight.
    line, = (line for line in out.splitlines() if line.startswith(f"UNVERIFIED {path} ["))
    assert code == 3 and str(path) in line and "pixels unverifiable" in line and "cannot be told apart" in line
    assert "NOTE" not in out  # the UNVERIFIED line says it
    path.write_text(sharp)  # the stable form's bound stays narrow at that exponent
    code, out, err = run(capsys, "check", path)
    assert code == 0 and "NOTE" not in out
    code, out, err = run(capsys, "check", _scene(tmp_path, 1000))
    assert "NOTE" not in out


# A light bright in red only: red's float32 bound is 1000 times green's and blue's.
RED_LIGHT = ("[image]\nwidth = 96\nheight = 96\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = 100\n"
             "[lights]\npoints = [{ position = [0, 0, 20], ip = [1000, 1, 1] }]\n")


def test_the_scale_part_is_each_channels_own():
    from phongref.cpu_ref.rounding import specular_bound

    grey = bounds.derived(phongref.load_scene(SEED.format(ip=1.0)))
    one = 0.5 * rounding.DOT + 0.5 * specular_bound(100.0)  # the one number of a grey scene, as before
    assert grey.scale[0] == grey.scale[1] == grey.scale[2] == pytest.approx(one, rel=1e-15)
    red = bounds.derived(phongref.load_scene(RED_LIGHT))
    assert red.relative == grey.relative
    assert red.scale[1] == red.scale[2] == grey.scale[0]  # green and blue keep Ip = 1's part
    assert red.scale[0] == pytest.approx(1000 * grey.scale[0], rel=1e-12)
    # Each channel's own Kd and Ks too: a material without green's specular term.
    plain = bounds.derived(phongref.load_scene(SEED.format(ip=1.0), material={"ks": [0.5, 0.0, 0.5]}))
    assert plain.scale[1] == pytest.approx(0.5 * rounding.DOT, rel=1e-12) and plain.scale[0] == grey.scale[0]


def test_a_red_light_passes_the_correct_shader(tmp_path, capsys):
    scene = tmp_path / "red.toml"
    scene.write_text(RED_LIGHT)
    # No false failure; the per-pixel bound is red's own where the light lights, and where it
    # grazes the surface at Ip = 1000 (N.L within its error) red's pixels are unverifiable.
    code, out, err = run(capsys, "check", scene, "--json", "--report", tmp_path / "report", "--allow-unverified")
    case = json.loads(out)["cases"][0]
    assert code == 0 and case["nfail"] == 0 and case["verdict"] == "PASS", out
    assert case["bound"]["max_at"]["channel"] == "R"
    page = (tmp_path / "report" / "index.html").read_text()
    assert "PASS" in page


def test_a_red_light_does_not_widen_greens_threshold(tmp_path, capsys):
    """Green 0.006 too bright: red's bound (6.4e-3) would pass it, green's own (6.4e-6) does not."""
    scene = tmp_path / "red.toml"
    scene.write_text(RED_LIGHT)
    frag = _frag(tmp_path, "frag_color = vec4(I + vec3(0.0, 0.006, 0.0), 1.0);")
    code, out, err = run(capsys, "check", scene, "--frag", frag, "--json")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["nfail"] > 0.99 * case["covered"], out
    assert case["max_at"]["channel"] == "G"
    rule = r"max\(0\.001, bound\) \(bound median [^,]+, max [^ ]+ at \(\d+, \d+\) R\)"  # the widest bound is red's
    assert re.search(rule, case["reasons"][0]), case["reasons"]
    code, out, err = run(capsys, "check", scene, "--frag", frag)
    assert code == 1 and re.search(rule, out)


def test_the_rule_summarises_the_bound_image():
    gpu, cpu, edge = _flat(1.0, 1.0)
    assert compare.compare(gpu, cpu, edge, 1e-3, relative=1e-6, scale=(5.2e-6,) * 3)[0].rule == \
        "max(0.001, bound) (bound median 6.2e-06, max 6.2e-06 at (0, 0) R)"
    result = compare.compare(gpu, cpu, edge, 1e-3, relative=1e-6, scale=(5.2e-3, 5.2e-6, 0.0))[0]
    assert result.rule == "max(0.001, bound) (bound median 6.2e-06, max 0.0052 at (0, 0) R)"
    assert result.scale_threshold == 5.2e-3
    assert compare.compare(gpu, cpu, edge, 1e-3)[0].rule == "0.001"  # no bound: the floor alone
    # Each channel's own part: 0.004 off passes in red, fails in green.
    for channel, passes in ((0, True), (1, False)):
        off = np.array(gpu.rgb)
        off[..., channel] += 0.004
        moved = Frame(off, gpu.alpha, gpu.depth)
        # (red's bound, wider than an 8-bit step, makes the passing case UNVERIFIED, not FAIL)
        assert compare.compare(moved, cpu, edge, 1e-3, scale=(5.2e-3, 5.2e-6, 0.0))[0].failed is not passes
