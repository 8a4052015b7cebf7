"""A case whose float32 bound is too wide to prove much is noted in every output of
``phongref check`` (summary, JSON, JUnit XML, GitHub annotations, HTML report) and by
the pytest plugin; the note never changes a verdict."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from phongref.cli import main
from phongref.validate import ci, compare
from phongref.validate.results import WIDE_RELATIVE, WIDE_SCALE, wide_bound_notes

pytest_plugins = ["pytester"]

SHADERS = Path(__file__).parent.parent / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"

# The seed's scene (n = 100, one light at Ip = 1) at 48x48, and the two forms at an exponent
# where their bound is too wide: the naive pow's relative part, the stable form's absolute part.
SEED = ("[image]\nwidth = 48\nheight = 48\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = {n}\n"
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


def _comparison(relative, scale):
    return compare.Comparison(width=1, height=1, covered=1, coverage_mismatch=0, nonfinite=0, max_abs=0.0,
                              mean_abs=0.0, rms=0.0, psnr=float("inf"), nfail=0, threshold=1e-3,
                              relative_threshold=relative, scale_threshold_rgb=(scale, scale, scale))


def test_the_note_says_which_part_is_wide_and_how_wide():
    assert wide_bound_notes(_comparison(1.3e-6, 6.4e-6), peak=0.7) == []  # the seed's bound
    assert wide_bound_notes(_comparison(0.0, 0.0), peak=0.0) == []  # an absolute threshold
    relative, = wide_bound_notes(_comparison(WIDE_RELATIVE, 0.0), peak=0.7)
    assert relative.startswith("the float32 bound allows 0.01 relative") and "cannot tell errors" in relative
    # The absolute part against an 8-bit step, of the frame's peak where it is brighter than 1.
    absolute, = wide_bound_notes(_comparison(1e-6, WIDE_SCALE), peak=0.0)  # an empty frame too
    assert absolute.startswith("the float32 bound allows 0.0039 absolute (an 8-bit step is 0.0039)")
    assert wide_bound_notes(_comparison(1e-6, 0.9 * WIDE_SCALE), peak=0.7) == []
    absolute, = wide_bound_notes(_comparison(1e-6, WIDE_SCALE * 2.0), peak=2.0)
    assert absolute.startswith("the float32 bound allows 0.0078 absolute (0.0039 times the frame's brightest")
    assert wide_bound_notes(_comparison(1e-6, WIDE_SCALE * 1.9), peak=2.0) == []  # below 1/256 of the peak
    assert len(wide_bound_notes(_comparison(0.5, 5e3), peak=0.7)) == 2


def test_every_output_of_check_notes_a_wide_bound_and_only_that(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    monkeypatch.delenv("GITHUB_WORKSPACE", raising=False)
    junit, report = tmp_path / "check.xml", tmp_path / "report"
    code = main(["check", *map(str, scenes.values()), "--json", "--junit-xml", str(junit), "--report", str(report)])
    out, err = capsys.readouterr()
    assert code == 0, out  # the verdicts are as before: the naive form and the black-frame-passing stable bound pass
    cases = {case["scene"]: case for case in json.loads(out)["cases"]}
    assert cases[str(scenes["seed"])]["notes"] == []
    for name in PART:
        note, = cases[str(scenes[name])]["notes"]
        assert f" {PART[name]}" in note and "cannot tell errors below it" in note
    # JUnit: a note property and a system-out line on the noted testcases alone.
    testcases = {t.get("name").split(" [")[0]: t for t in ET.parse(junit).getroot().iter("testcase")}
    assert testcases[str(scenes["seed"])].find("system-out") is None
    assert not [p for p in testcases[str(scenes["seed"])].iter("property") if p.get("name") == "note"]
    for name in PART:
        notes = [p.get("value") for p in testcases[str(scenes[name])].iter("property") if p.get("name") == "note"]
        assert notes == cases[str(scenes[name])]["notes"]
        assert testcases[str(scenes[name])].find("system-out").text == f"NOTE {notes[0]}"
        assert testcases[str(scenes[name])].find("failure") is None
    # GitHub: one ::warning per noted case, escaped as the error lines are, on stderr beside --json.
    warnings = [line for line in err.splitlines() if line.startswith("::warning ")]
    assert len(warnings) == 2 and not any(line.startswith("::error") for line in err.splitlines())
    for name in PART:
        note = cases[str(scenes[name])]["notes"][0]
        assert (f"::warning file={ci.escape_property(str(scenes[name]))},title=phongref check::"
                f"{ci.escape_data('phong/perspective/phong 48x48: ' + note)}") in warnings
    # The HTML report: the note beside its case.
    page = (report / "index.html").read_text()
    assert page.count('<ul class="notes">') == 2 and page.count("<li>NOTE the float32 bound allows") == 2


def test_the_summary_notes_the_stable_forms_absolute_part(scenes, capsys):
    code = main(["check", str(scenes["seed"]), str(scenes["stable"])])
    out, _ = capsys.readouterr()
    assert code == 0
    note, = (line for line in out.splitlines() if line.startswith("NOTE"))
    assert note.startswith(f"NOTE {scenes['stable']} [") and " absolute (" in note


def test_the_pytest_plugin_notes_a_wide_bound_without_changing_the_verdict(scenes, pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    source = (SHADERS / "phong.frag").read_text()
    assert PHONG_OUTPUT in source
    (pytester.path / "bright.frag").write_text(source.replace(PHONG_OUTPUT, "frag_color = vec4(I + 1.0, 1.0);"))
    pytester.makepyfile(test_user=f"""
        def test_seed(phongref):
            phongref.check({str(scenes["seed"])!r})

        def test_stable(phongref):
            phongref.check({str(scenes["stable"])!r})

        def test_naive_wrong(phongref):
            phongref.check({str(scenes["naive"])!r}, frag="bright.frag")  # 1 too bright fails even so
    """)
    # -W error: a note is no Python warning, which would turn a passing check into a failure.
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-W", "error", "--junitxml=out.xml")
    result.assert_outcomes(passed=2, failed=1)
    lines = result.outlines
    failure = [t for t in lines if t.startswith("E ")]
    assert any("GPU and CPU reference disagree" in t for t in failure)
    assert any(t.startswith("E ") and "NOTE " in t and " relative " in t for t in failure)
    start = max(i for i, t in enumerate(lines) if t.startswith("=") and " phongref " in t) + 1
    # The phongref section alone, up to the next heading: under CI=true pytest's short summary
    # prints a failure's message whole, and its NOTE line with it.
    summary = lines[start:next(i for i in range(start, len(lines)) if lines[i].startswith("="))]
    notes = [t for t in summary if t.startswith("NOTE ")]
    assert len(notes) == 2 and not any(str(scenes["seed"]) in t for t in notes)
    assert any(str(scenes["stable"]) in t and " absolute (" in t for t in notes)
    assert any(str(scenes["naive"]) in t and " relative " in t for t in notes)
    properties = {c.get("name"): [p.get("value") for p in c.iter("property") if p.get("name") == "phongref.note"]
                  for c in ET.parse(pytester.path / "out.xml").getroot().iter("testcase")}
    assert properties["test_seed"] == [] and len(properties["test_stable"]) == len(properties["test_naive_wrong"]) == 1
