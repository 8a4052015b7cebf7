"""Which side is suspect: the worst pixel's GPU, CPU and exact values in every output."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from phongref.cli import main
from phongref.cpu_ref import pipeline, programs
from phongref.cpu_ref.scene_file import load_scene, parse_scene
from phongref.validate import cases, compare, suspect

ROOT = Path(__file__).parent.parent
SHADERS = ROOT / "shaders"
EXAMPLES = ROOT / "examples"
SCENE = ("[image]\nwidth = 64\nheight = 64\n[material]\nkd = [0.3, 0.5, 0.7]\n"
         "[lights]\npoints = [{ position = [1, 2, 3], ip = 0.8 }]\n")
EXACT_TOL = 1e-6  # the exact value against the float64 reference at an interior pixel (both float64: ~1e-16)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _scene(tmp_path, text=SCENE, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _wrong_twin(tmp_path):
    """The Blinn example with a twin that drops Ip (the GPU's blinn.frag is right), under Ip = 0.5."""
    twin = (EXAMPLES / "blinn" / "blinn.py").read_text()
    assert "I[lit] += ip * (" in twin
    (tmp_path / "blinn.py").write_text(twin.replace("I[lit] += ip * (", "I[lit] += ("))
    (tmp_path / "blinn.frag").write_text((EXAMPLES / "blinn" / "blinn.frag").read_text())
    scene = (EXAMPLES / "blinn" / "scene.toml").read_text().replace("ip = 1.0", "ip = 0.5")
    assert "ip = 0.5" in scene
    return _scene(tmp_path, scene + "[image]\nwidth = 64\nheight = 64\n")


def test_a_wrong_twin_shows_both_values_and_says_the_twin_is_as_suspect_as_the_shader(tmp_path, capsys):
    scene = _wrong_twin(tmp_path)
    junit = tmp_path / "junit.xml"
    report = tmp_path / "report"
    code, out, err = run(capsys, "check", scene, "--json", "--junit", junit, "--report", report)
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    worst = case["worst"]
    assert list(worst) == ["x", "y", "channel", "gpu", "cpu", "exact"] and worst["exact"] is None
    assert (worst["x"], worst["y"], worst["channel"]) == tuple(case["max_at"].values())
    assert abs(worst["cpu"] - worst["gpu"]) == pytest.approx(case["max_abs"], rel=1e-6)
    code, out, err = run(capsys, "check", scene)
    line = next(line for line in out.splitlines() if line.startswith("WORST"))
    assert f"GPU {worst['gpu']:.7g}, CPU {worst['cpu']:.7g}" in line
    assert "blinn.py:Blinn, as suspect as the shader" in line and f"phongref render --backend cpu {scene}" in line
    message = ET.parse(junit).getroot().find(".//failure").get("message")
    assert "as suspect as the shader" in message and "phongref render --backend cpu" in message
    html = next(report.glob("*.html")).read_text()
    assert "as suspect as the shader" in html


def _wrong_frag(tmp_path, shading):
    """The built-in fragment shader with G 0.01 high (the CPU right)."""
    name, output, wrong = {
        "phong": ("phong.frag", "frag_color = vec4(I, 1.0);", "frag_color = vec4(I.r, I.g + 0.01, I.b, 1.0);"),
        "gouraud": ("gouraud.frag", "frag_color = vec4(v_intensity, 1.0);",
                    "frag_color = vec4(v_intensity + vec3(0.0, 0.01, 0.0), 1.0);"),
        "flat": ("flat.frag", "frag_color = vec4(v_intensity, 1.0);",
                 "frag_color = vec4(v_intensity + vec3(0.0, 0.01, 0.0), 1.0);"),
    }[shading]
    source = (SHADERS / name).read_text()
    assert output in source
    path = tmp_path / f"wrong_{name}"
    path.write_text(source.replace(output, wrong))
    return path


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_a_wrong_shader_shows_an_exact_value_that_agrees_with_the_cpu(shading, tmp_path, capsys):
    code, out, err = run(capsys, "check", _scene(tmp_path), "--shading", shading, "--frag",
                         _wrong_frag(tmp_path, shading), "--json")
    assert code == 1, err
    worst = json.loads(out)["cases"][0]["worst"]
    assert worst["channel"] == "G" and worst["exact"] == pytest.approx(worst["cpu"], abs=EXACT_TOL)
    assert abs(worst["gpu"] - worst["exact"]) > 0.009
    code, out, _ = run(capsys, "check", _scene(tmp_path), "--shading", shading, "--frag", _wrong_frag(tmp_path, shading))
    assert "the GPU is suspect" in out and f"exact {worst['exact']:.7g}" in out


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_a_wrong_cpu_reference_shows_an_exact_value_that_agrees_with_the_gpu(shading, tmp_path, monkeypatch,
                                                                             gl_context):
    right = programs.intensity

    def green_high(P, N, u, *args, **kwargs):  # the CPU twin of the built-in, made wrong
        return right(P, N, u, *args, **kwargs) + np.array([0.0, 0.01, 0.0], P.dtype)

    right_bounded = programs.intensity_and_bound

    def green_high_bounded(P, N, u, *args, **kwargs):  # the same, where the bound is asked for too
        value, bound = right_bounded(P, N, u, *args, **kwargs)
        return value + np.array([0.0, 0.01, 0.0], P.dtype), bound

    monkeypatch.setattr(programs, "intensity", green_high)
    monkeypatch.setattr(programs, "intensity_and_bound", green_high_bounded)
    path = _scene(tmp_path)
    scene = load_scene(path).with_overrides(shading={"model": shading})
    result = cases.run_case(path, scene, gl_context, pipeline.CpuOptions(), None, None, compare.DEFAULT_THRESHOLD)
    worst = result.case.worst
    assert not result.case.comparison.passed and worst.channel == "G"
    assert worst.exact == pytest.approx(worst.gpu, abs=1e-5)  # the GPU's float32 against exact
    assert abs(worst.cpu - worst.exact) > 0.009 and worst.suspect == "CPU"
    assert "the CPU reference is suspect" in worst.describe(str(path))


@pytest.mark.parametrize("doc", [
    {},
    {"camera": {"depth": "reversed"}, "shading": {"interpolation": "screen"}},
    {"model": {"mesh": "icosphere:2", "rotate": [20, 30, 0]}, "lights": {"points": [{"position": [2, 1, 3],
                                                                                      "ip": [1, 0.5, 0.2]}]}},
    {"models": [{"mesh": "cube", "translate": [-0.8, 0, 0]}, {"mesh": "dodecahedron", "translate": [0.8, 0, -1]}]},
])
@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_the_exact_value_agrees_with_the_float64_reference_off_the_edges(doc, shading):
    scene = parse_scene({"image": {"width": 48, "height": 48}, **doc,
                         "shading": {**doc.get("shading", {}), "model": shading}}, "<test>")
    prepared = pipeline.prepare(scene)
    cpu = cases.render_cpu(prepared, pipeline.CpuOptions())
    ys, xs = np.nonzero(cpu.frame.covered & ~cpu.edge)
    for y, x in list(zip(ys, xs))[::max(1, len(ys) // 12)]:
        for k, channel in enumerate("RGB"):
            exact = suspect.exact_value(prepared, int(x), int(y), channel)
            assert exact == pytest.approx(float(cpu.frame.rgb[y, x, k]), abs=EXACT_TOL)
        assert suspect.exact_value(prepared, int(x), int(y), "Z") == pytest.approx(float(cpu.frame.depth[y, x]),
                                                                                 abs=1e-7)
        assert suspect.exact_value(prepared, int(x), int(y), "A") == 1.0
    uncovered = np.argwhere(~cpu.frame.covered & ~cpu.edge)[0]
    assert suspect.exact_value(prepared, int(uncovered[1]), int(uncovered[0]), "G") is None


def test_a_passing_case_has_no_worst_values(tmp_path, capsys):
    code, out, err = run(capsys, "check", _scene(tmp_path), "--json")
    assert code == 0, err
    assert json.loads(out)["cases"][0]["worst"] is None


def test_a_coverage_only_failure_shows_the_pixels_coverage_on_each_side(tmp_path, capsys):
    frag = tmp_path / "discard.frag"
    source = (SHADERS / "phong.frag").read_text()
    frag.write_text(source.replace("frag_color = vec4(I, 1.0);", "if (I.r >= 0.0) discard; frag_color = vec4(I, 1.0);"))
    code, out, err = run(capsys, "check", _scene(tmp_path), "--frag", frag, "--json")
    assert code == 1, err
    case = json.loads(out)["cases"][0]
    assert case["coverage_mismatch"] == case["covered"] > 0
    assert case["worst"] == {**case["max_at"], "gpu": 0.0, "cpu": 1.0, "exact": 1.0}  # channel A: the GPU drew nothing
