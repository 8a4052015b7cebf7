"""A case whose float32 bound is too wide to prove much at some pixels (its unverifiable
pixels) is noted in every output of ``phongref check`` (summary, JSON, JUnit XML, GitHub
annotations, HTML report) and by the pytest plugin; with no failing rule its verdict is
UNVERIFIED (exit 3), unless ``--allow-unverified``."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from phongref.cli import main
from phongref.validate import ci, compare
from phongref.validate.results import wide_bound_notes


SHADERS = Path(__file__).parent.parent / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"

# The seed's scene (n = 100, one light at Ip = 1) at 49x49, and the two forms at an exponent
# where their bound is too wide: the naive pow's relative part, the stable form's absolute part.
# Odd: the centre pixel's centre is on the highlight's peak, where the CPU frame's per-pixel
# bound is that wide (elsewhere the highlight is too narrow to be seen at all); Ks 0.3 keeps
# the peak Ka + Kd + Ks at 1, so the notes name no brightness scale.
SEED = ("[image]\nwidth = 49\nheight = 49\n[material]\nka = 0.2\nkd = 0.5\nks = 0.3\nn = {n}\n"
        "[lights]\npoints = [{{ position = [0, 0, 2], ip = 1.0 }}]\n[shading]\nspecular_eval = \"{form}\"\n")
SCENES = {"seed": (100, "stable"), "naive": (3e5, "naive"), "stable": (1e20, "stable")}
PART = {"naive": "relative", "stable": "absolute"}  # which part each wide scene is noted for


@pytest.fixture
def scenes(tmp_path):
    paths = {}
    for name, (n, form) in SCENES.items():
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_text(SEED.format(n=n, form=form))
    return paths


def _comparison(unverified, allowed=False):
    worst = compare.PixelBound(3, 4, "R", 0.05, 0.7) if unverified else None
    return compare.Comparison(width=1, height=1, covered=10, coverage_mismatch=0, nonfinite=0, max_abs=0.0,
                              mean_abs=0.0, rms=0.0, psnr=float("inf"), nfail=0, threshold=1e-3,
                              unverified=unverified, unverified_allowed=allowed, worst_unverified=worst)


def test_the_note_says_how_many_pixels_are_unverifiable_and_the_worst():
    assert wide_bound_notes(_comparison(0), peak=0.7) == []
    note, = wide_bound_notes(_comparison(3), peak=0.7)
    assert note.startswith("3 of 10 pixels unverifiable (float32 bound above 0.00391 x max(1, |CPU|)): "
                           "worst at (3, 4) R, bound 0.05 at CPU value 0.7") and "cannot be told apart" in note
    assert _comparison(3).verdict == "UNVERIFIED" and not _comparison(3).passed
    note, = wide_bound_notes(_comparison(3, allowed=True), peak=2.0)
    assert "(allowed: --allow-unverified)" in note and "brightest CPU value is 2" in note
    assert _comparison(3, allowed=True).verdict == "PASS"


def test_every_output_of_check_says_unverified_and_only_there(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    monkeypatch.delenv("GITHUB_WORKSPACE", raising=False)
    junit, report = tmp_path / "check.xml", tmp_path / "report"
    code = main(["check", *map(str, scenes.values()), "--json", "--junit-xml", str(junit), "--report", str(report)])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    # No rule fails; the naive form at n = 3e5 and the stable one at n = 1e20 cannot be verified.
    assert code == 3, out
    assert doc["passed"] is False and doc["verdict"] == "UNVERIFIED"
    cases = {case["scene"]: case for case in doc["cases"]}
    seed = cases[str(scenes["seed"])]
    assert seed["notes"] == [] and seed["verdict"] == "PASS" and seed["unverified"] == 0 and seed["passed"]
    for name in PART:
        case = cases[str(scenes[name])]
        note, = case["notes"]
        assert case["verdict"] == "UNVERIFIED" and case["unverified"] > 0 and case["nfail"] == 0
        assert case["passed"] is False and case["reasons"] == []
        assert "pixels unverifiable" in note and case["worst_unverified"]["bound"] > 0
    # JUnit: a note property and a system-out line on the noted testcases alone, and a skipped state.
    root = ET.parse(junit).getroot()
    assert root.find("testsuite").get("skipped") == "2" and root.get("failures") == "0"
    testcases = {t.get("name").split(" [")[0]: t for t in root.iter("testcase")}
    assert testcases[str(scenes["seed"])].find("system-out") is None
    assert testcases[str(scenes["seed"])].find("skipped") is None
    assert not [p for p in testcases[str(scenes["seed"])].iter("property") if p.get("name") == "note"]
    for name in PART:
        notes = [p.get("value") for p in testcases[str(scenes[name])].iter("property") if p.get("name") == "note"]
        assert notes == cases[str(scenes[name])]["notes"]
        assert testcases[str(scenes[name])].find("system-out").text == f"NOTE {notes[0]}"
        assert testcases[str(scenes[name])].find("failure") is None
        skipped = testcases[str(scenes[name])].find("skipped")
        assert skipped.get("type") == "phongref.check.unverified"
        assert skipped.get("message") == f"UNVERIFIED {notes[0]}"
    # GitHub: one ::warning per noted case, beginning UNVERIFIED, on stderr beside --json.
    warnings = [line for line in err.splitlines() if line.startswith("::warning ")]
    assert len(warnings) == 2 and not any(line.startswith("::error") for line in err.splitlines())
    for name in PART:
        note = cases[str(scenes[name])]["notes"][0]
        assert (f"::warning file={ci.escape_property(str(scenes[name]))},title=phongref check::"
                f"{ci.escape_data('phong/perspective/phong 49x49: UNVERIFIED ' + note)}") in warnings
    # The HTML report: the note beside its case, its status, the mask's caption.
    page = (report / "index.html").read_text()
    assert page.count('<ul class="notes">') == 2 and page.count("pixels unverifiable") >= 2
    assert page.count('<span class="badge">UNVERIFIED</span>') == 2 and page.count("cyan: ") == 2


def test_allow_unverified_passes_and_still_notes(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    junit = tmp_path / "check.xml"
    code = main(["check", str(scenes["seed"]), str(scenes["stable"]), "--json", "--allow-unverified",
                 "--junit-xml", str(junit)])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert code == 0 and doc["passed"] is True and doc["verdict"] == "PASS"
    case = doc["cases"][1]
    assert case["verdict"] == "PASS" and case["unverified"] > 0 and case["unverified_allowed"] is True
    assert "(allowed: --allow-unverified)" in case["notes"][0]
    root = ET.parse(junit).getroot()
    assert root.find("testsuite").get("skipped") == "0" and not list(root.iter("skipped"))
    warning, = (line for line in err.splitlines() if line.startswith("::warning "))
    assert "UNVERIFIED" not in warning and "pixels unverifiable" in warning


def test_the_summary_says_unverified_with_the_worst_pixel(scenes, capsys):
    code = main(["check", str(scenes["seed"]), str(scenes["stable"])])
    out, _ = capsys.readouterr()
    assert code == 3
    line, = (line for line in out.splitlines() if line.startswith(f"UNVERIFIED {scenes['stable']} ["))
    assert "pixels unverifiable" in line and "worst at (" in line
    assert not any(line.startswith("NOTE") for line in out.splitlines())  # the UNVERIFIED line says it
    assert out.splitlines()[-1].startswith("check: 1 passed, 0 failed, 1 unverified (threshold ")


def test_the_pytest_plugin_fails_an_unverified_check_unless_allowed(scenes, pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    source = (SHADERS / "phong.frag").read_text()
    assert PHONG_OUTPUT in source
    (pytester.path / "bright.frag").write_text(source.replace(PHONG_OUTPUT, "frag_color = vec4(I + 1.0, 1.0);"))
    pytester.makepyfile(test_user=f"""
        def test_seed(phongref):
            phongref.check({str(scenes["seed"])!r})

        def test_stable(phongref):
            phongref.check({str(scenes["stable"])!r})

        def test_stable_allowed(phongref):
            phongref.check({str(scenes["stable"])!r}, allow_unverified=True)

        def test_naive_wrong(phongref):
            phongref.check({str(scenes["naive"])!r}, frag="bright.frag")  # 1 too bright fails even so
    """)
    # -W error: a note is no Python warning, which would turn a passing check into a failure.
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-W", "error", "--junitxml=out.xml")
    result.assert_outcomes(passed=2, failed=2)
    lines = result.outlines
    failure = [t for t in lines if t.startswith("E ")]
    assert any("GPU and CPU reference disagree" in t for t in failure)
    assert any(t.startswith("E ") and "UNVERIFIED " in t and "pixels unverifiable" in t for t in failure)
    start = max(i for i, t in enumerate(lines) if t.startswith("=") and " phongref " in t) + 1
    # The phongref section alone, up to the next heading: under CI=true pytest's short summary
    # prints a failure's message whole, and its NOTE line with it.
    summary = lines[start:next(i for i in range(start, len(lines)) if lines[i].startswith("="))]
    notes = [t for t in summary if t.startswith("NOTE ")]
    assert len(notes) == 3 and not any(str(scenes["seed"]) in t for t in notes)
    properties = {c.get("name"): {p.get("name"): p.get("value") for p in c.iter("property")}
                  for c in ET.parse(pytester.path / "out.xml").getroot().iter("testcase")}
    assert properties["test_seed"]["phongref.verdict"] == "PASS" and "phongref.note" not in properties["test_seed"]
    assert properties["test_stable"]["phongref.verdict"] == "UNVERIFIED"
    assert properties["test_stable_allowed"]["phongref.verdict"] == "PASS"
    assert int(properties["test_stable_allowed"]["phongref.unverified"]) > 0
    # The option lets every check pass that only is unverified.
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--phongref-allow-unverified")
    result.assert_outcomes(passed=3, failed=1)
