"""``phongref check`` in continuous integration: thresholds, empty frames, JUnit XML,
GitHub annotations, the fields CI reads, and refusing unusable options."""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from phongref.cli import main
from phongref.cpu_ref.output import Frame, read_image, write_pixels
from phongref.validate import ci, compare, legend
from tolerances import GPU_AGREEMENT_TOL

SHADERS = Path(__file__).parent.parent / "shaders"
SMALL = "[image]\nwidth = 32\nheight = 32\n"
SCENES = {
    "seen": SMALL,
    "behind": SMALL + "[model]\ntranslate = [0.0, 0.0, 20.0]\n",  # the eye is at z = 6, looking down -z
    "aside": SMALL + "[model]\ntranslate = [50.0, 0.0, 0.0]\n",
}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def scenes(tmp_path):
    paths = {}
    for name, text in SCENES.items():
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_text(text)
    return paths


@pytest.fixture(autouse=True)
def not_in_actions(monkeypatch):
    monkeypatch.delenv("GITHUB_ACTIONS", raising=False)
    monkeypatch.delenv("GITHUB_WORKSPACE", raising=False)


def _wrong_frag(tmp_path):
    source = (SHADERS / "phong.frag").read_text()
    assert "vec3 N = interpolated_normal(v_normal);" in source
    frag = tmp_path / "no_renormalize.frag"
    frag.write_text(source.replace("vec3 N = interpolated_normal(v_normal);", "vec3 N = v_normal;"))
    return frag


# --threshold ----------------------------------------------------------------

def test_threshold_decides_the_cpu_comparison_and_is_reported(scenes, capsys):
    code, out, _ = run(capsys, "check", scenes["seen"], "--json")
    case = json.loads(out)["cases"][0]
    assert code == 0 and case["threshold"] == compare.DEFAULT_THRESHOLD and 0 < case["max_abs"] < GPU_AGREEMENT_TOL
    tight = case["max_abs"] / 4  # llvmpipe's float32 lighting is above this on some interior pixels
    code, out, _ = run(capsys, "check", scenes["seen"], "--json", "--threshold", tight)
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["threshold"] == tight and not case["passed"] and case["nfail"] > 0
    assert any("pixels fail" in r for r in case["reasons"])
    code, out, _ = run(capsys, "check", scenes["seen"], "--threshold", "2e-3")
    assert code == 0 and "(threshold 0.002, min coverage 1 px)" in out


def test_threshold_applies_to_stored_references(scenes, tmp_path, capsys):
    refs = tmp_path / "refs"
    assert run(capsys, "check", scenes["seen"], "--references", refs, "--update")[0] == 0
    stored, = refs.iterdir()
    pixels, channels = read_image(stored)
    covered = pixels[..., channels.index("A")] > 0.5
    pixels[..., channels.index("R")] += np.where(covered, 5e-4, 0.0).astype(np.float32)  # within 1e-3, not 2e-4
    write_pixels(pixels, channels, stored)
    code, out, _ = run(capsys, "check", scenes["seen"], "--references", refs, "--json")
    assert code == 0 and json.loads(out)["cases"][0]["reference"]["status"] == "matched"
    code, out, _ = run(capsys, "check", scenes["seen"], "--references", refs, "--json", "--threshold", "2e-4")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["passed"] and case["reference"]["status"] == "failed"


# --min-coverage, --allow-empty ----------------------------------------------

@pytest.mark.parametrize("name", ["behind", "aside"])
def test_an_empty_frame_fails_unless_allowed(name, scenes, capsys):
    code, out, _ = run(capsys, "check", scenes[name], "--json")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["covered"] == 0 and case["nfail"] == 0 and not case["passed"]
    assert case["min_coverage"] == 1 and "covers 0 pixels" in case["reasons"][0]
    code, out, _ = run(capsys, "check", scenes[name])
    assert code == 1 and f"FAIL {scenes[name]} [phong/perspective/phong 32x32]: the CPU reference covers 0 pixels" in out
    code, out, _ = run(capsys, "check", scenes[name], "--allow-empty", "--json")
    case = json.loads(out)["cases"][0]
    assert code == 0 and case["passed"] and case["min_coverage"] == 0 and case["reasons"] == []


def test_min_coverage_counts_the_cpu_references_pixels(scenes, capsys):
    code, out, _ = run(capsys, "check", scenes["seen"], "--json")
    covered = json.loads(out)["cases"][0]["covered"]
    assert code == 0 and covered > 0
    assert run(capsys, "check", scenes["seen"], "--min-coverage", covered)[0] == 0
    code, out, _ = run(capsys, "check", scenes["seen"], "--min-coverage", covered + 1, "--json")
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["nfail"] == 0 and f"fewer than the minimum {covered + 1}" in case["reasons"][0]


def test_the_coverage_rule_is_part_of_the_comparison():
    empty = Frame(np.zeros((4, 4, 3)), np.zeros((4, 4), np.float32), np.ones((4, 4), np.float32))
    no_edges = np.zeros((4, 4), bool)
    result, _ = compare.compare(empty, empty, no_edges)
    assert result.min_coverage == compare.DEFAULT_MIN_COVERAGE == 1
    assert not result.passed and result.nfail == 0 and len(result.reasons) == 1
    allowed, _ = compare.compare(empty, empty, no_edges, min_coverage=0)
    assert allowed.passed and allowed.reasons == []


# --junit-xml ----------------------------------------------------------------

def test_junit_xml_has_one_testcase_per_case_and_a_failure_with_the_metrics(scenes, tmp_path, capsys):
    junit = tmp_path / "out" / "phongref.xml"
    junit.parent.mkdir()
    code, _, err = run(capsys, "check", scenes["seen"], scenes["behind"], "--junit-xml", junit)
    assert code == 1, err
    assert sorted(p.name for p in junit.parent.iterdir()) == ["phongref.xml"]  # no temporary file left
    root = ET.parse(junit).getroot()
    suite, = root.iter("testsuite")
    assert suite.get("tests") == "2" and suite.get("failures") == "1" and suite.get("errors") == "0"
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert set(cases) == {f"{scenes['seen']} [phong/perspective/phong 32x32]",
                          f"{scenes['behind']} [phong/perspective/phong 32x32]"}
    passing, failing = (cases[f"{scenes[n]} [phong/perspective/phong 32x32]"] for n in ("seen", "behind"))
    assert passing.find("failure") is None
    failure = failing.find("failure")
    message = failure.get("message")
    assert "covers 0 pixels" in message
    for metric in ("nfail", "coverage_mismatch", "nonfinite", "max_abs", "mean_abs", "rms", "psnr", "threshold"):
        assert metric in message
    properties = {p.get("name"): p.get("value") for p in passing.iter("property")}
    assert properties["specular"] == "phong" and int(properties["covered"]) > 0
    assert float(properties["threshold"]) == compare.DEFAULT_THRESHOLD and "llvmpipe" in properties["renderer"]


def test_junit_xml_of_a_passing_run_has_no_failure(scenes, tmp_path, capsys):
    junit = tmp_path / "j.xml"
    assert run(capsys, "check", scenes["seen"], "--junit-xml", junit)[0] == 0
    root = ET.parse(junit).getroot()
    assert [c.find("failure") for c in root.iter("testcase")] == [None]


@pytest.mark.parametrize("where", ["missing folder", "a folder"])
def test_an_unusable_junit_path_exits_2_before_rendering_and_writes_nothing(where, scenes, tmp_path, capsys,
                                                                          monkeypatch):
    from phongref.validate import check

    def no_render(*args, **kwargs):
        raise AssertionError("rendered")

    monkeypatch.setattr(check, "run_jobs", no_render)
    target = tmp_path / "nowhere" / "j.xml" if where == "missing folder" else tmp_path
    report = tmp_path / "report"
    before = sorted(tmp_path.rglob("*"))
    code, out, err = run(capsys, "check", scenes["seen"], "--junit-xml", target, "--report", report)
    assert code == 2 and out == "" and err.count("\n") == 1 and "--junit-xml" in err, err
    assert sorted(tmp_path.rglob("*")) == before


# GitHub Actions annotations -------------------------------------------------

def test_github_actions_gets_one_error_annotation_per_failing_case(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    monkeypatch.setenv("GITHUB_WORKSPACE", str(tmp_path))
    odd = tmp_path / "a,b:c%.toml"
    odd.write_text(SCENES["behind"])
    code, out, _ = run(capsys, "check", scenes["seen"], odd, scenes["aside"])
    assert code == 1
    lines = [line for line in out.splitlines() if line.startswith("::")]
    assert len(lines) == 2
    assert lines[0].startswith("::error file=a%2Cb%3Ac%25.toml,title=phongref check::phong/perspective/phong 32x32: ")
    assert lines[1].startswith("::error file=aside.toml,title=phongref check::")
    assert all("covers 0 pixels" in line and "max_abs" in line for line in lines)


def test_annotations_keep_stdout_json_and_appear_only_in_actions(scenes, capsys, monkeypatch):
    code, out, err = run(capsys, "check", scenes["behind"])
    assert code == 1 and "::error" not in out + err
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    code, out, err = run(capsys, "check", scenes["behind"], "--json")
    assert code == 1 and json.loads(out)["passed"] is False
    assert err.startswith("::error file=") and err.count("\n") == 1
    code, out, err = run(capsys, "check", scenes["seen"])
    assert code == 0 and "::error" not in out + err


def test_workflow_command_escaping_follows_the_actions_toolkit():
    assert ci.escape_data("50% off\r\nnext: a, b") == "50%25 off%0D%0Anext: a, b"
    assert ci.escape_property("50% off\r\nnext: a, b") == "50%25 off%0D%0Anext%3A a%2C b"


# The fields CI reads, and the failing case's folder ------------------------

def test_json_and_report_name_the_specular_term_and_the_user_shaders(scenes, tmp_path, capsys):
    frag = _wrong_frag(tmp_path)
    report = tmp_path / "report"
    code, out, _ = run(capsys, "check", scenes["seen"], "--json", "--specular", "blinn", "--frag", frag,
                       "--report", report)
    case = json.loads(out)["cases"][0]
    assert code == 1 and case["specular"] == "blinn" and case["vert"] is None and case["frag"] == str(frag)
    page = (report / "index.html").read_text()
    assert "specular blinn" in page and "vert built-in" in page and f"frag {frag}" in page
    code, out, _ = run(capsys, "check", scenes["seen"], "--json")
    case = json.loads(out)["cases"][0]
    assert case["specular"] == "phong" and case["vert"] is None and case["frag"] is None


def test_a_failing_case_folder_has_pngs_of_both_renders_and_a_legend(scenes, tmp_path, capsys):
    report = tmp_path / "report"
    assert run(capsys, "check", scenes["seen"], "--frag", _wrong_frag(tmp_path), "--report", report,
               "--threshold", "5e-3")[0] == 1
    folder, = (p for p in report.iterdir() if p.is_dir())
    for name in ("gpu", "cpu"):
        exr, _ = read_image(folder / f"{name}.exr")
        png, channels = read_image(folder / f"{name}.png")
        assert channels == ("R", "G", "B", "A")
        np.testing.assert_array_equal(np.rint(png * 255), np.rint(np.clip(exr[..., :4], 0, 1) * 255))
    heat, _ = read_image(folder / "diff_heat.png")
    assert heat.shape == (32, 32, 3)
    key, _ = read_image(folder / "diff_legend.png")
    key = np.rint(key * 255).astype(np.uint8)
    assert key.shape == (legend.HEIGHT, legend.BAR_WIDTH + 2 * legend.MARGIN, 3)
    bar = key[legend.TOP + 1, legend.MARGIN:legend.MARGIN + legend.BAR_WIDTH]
    at = legend.bar_column(5e-3)
    lo, hi = compare.HEAT_DECADES
    expected = compare.heat_map_bytes(np.logspace(lo, hi, legend.BAR_WIDTH)[None, :])[0]
    away = np.abs(np.arange(legend.BAR_WIDTH) - at) > 2
    np.testing.assert_array_equal(bar[away], expected[away])  # the scale, 1e-7 to 1
    assert tuple(bar[at]) == legend.MARK  # the threshold, marked


# --update, and bad options --------------------------------------------------

def test_update_says_why_it_did_not_write_a_reference(scenes, tmp_path, capsys):
    refs = tmp_path / "refs"
    code, out, _ = run(capsys, "check", scenes["behind"], "--references", refs, "--update")
    assert code == 1 and "rerun with --update" not in out
    assert "missing; not written: the GPU frame failed against the CPU reference (the CPU reference covers 0" in out
    assert list(refs.iterdir()) == []


@pytest.mark.parametrize("argv, expected", [
    (["--threshold", "0"], "--threshold: expected a positive finite number"),
    (["--threshold", "-0.001"], "--threshold: expected a positive finite number"),
    (["--threshold", "nan"], "--threshold: expected a positive finite number"),
    (["--threshold", "inf"], "--threshold: expected a positive finite number"),
    (["--threshold", "tight"], "--threshold: expected a positive finite number"),
    (["--min-coverage", "0"], "--min-coverage: expected 1 or more pixels"),
    (["--min-coverage", "some"], "argument --min-coverage: invalid int value"),
    (["--min-coverage", "5", "--allow-empty"], "--allow-empty: cannot be combined with --min-coverage"),
])
def test_bad_check_options_exit_2_with_one_line_and_write_nothing(argv, expected, scenes, tmp_path, capsys):
    report, junit = tmp_path / "report", tmp_path / "j.xml"
    code, out, err = run(capsys, "check", scenes["seen"], "--report", report, "--junit-xml", junit, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and expected in err, err
    assert not report.exists() and not junit.exists()


def test_annotations_from_a_real_process_reach_stdout(scenes, tmp_path):
    env = {"PATH": "/usr/bin:/bin", "GITHUB_ACTIONS": "true", "HOME": str(tmp_path)}
    done = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "check", str(scenes["behind"])],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 1, done.stderr
    assert done.stdout.splitlines()[-1].startswith(f"::error file={scenes['behind']},title=phongref check::")
