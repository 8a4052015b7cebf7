"""The pytest plugin, run as a user's suite would run it: pytest in a subprocess.

Each run is a fresh process, so its GL context and numba state stay its own.
"""

import subprocess
import sys
from pathlib import Path

import pytest


SHADERS = Path(__file__).parent.parent / "shaders"
SCENE = "[image]\nwidth = 64\nheight = 64\n[lights]\npoints = [{ position = [0, 0, 2] }]\n"
REFERENCE = "scene.phong.perspective.phong.64x64.exr"


@pytest.fixture
def suite(pytester, monkeypatch):
    """A user's test folder holding scene.toml; the plugin loads from its entry point."""
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    pytester.makefile(".toml", scene=SCENE)
    return pytester


def run(suite, *args):
    return suite.runpytest_subprocess("-p", "no:cacheprovider", *args)


def _brighten(path: Path, factor: float) -> None:
    """Scale a stored reference's R channel, in a subprocess: pytester restores
    sys.modules after each test, which OpenImageIO's bindings do not survive."""
    code = ("import sys; from phongref.cpu_ref.output import read_image, write_pixels; "
            "p, c = read_image(sys.argv[1]); p[..., c.index('R')] *= float(sys.argv[2]); "
            "write_pixels(p, c, sys.argv[1])")
    subprocess.run([sys.executable, "-P", "-c", code, str(path), str(factor)], check=True)


def test_importing_the_plugin_loads_neither_gl_nor_numba():
    code = ("import sys, phongref.pytest_plugin; "
            "print(sorted(m for m in ('moderngl', 'numba', 'OpenImageIO', 'numpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_good_scene_passes_with_builtin_and_copied_shaders(suite):
    (suite.path / "phong.frag").write_text((SHADERS / "phong.frag").read_text())
    suite.makepyfile(test_user="""
        def test_builtin(phongref):
            checked = phongref.check("scene.toml")
            assert checked.cpu.passed and checked.cpu.covered > 0 and checked.reference is None

        def test_user_shader_and_overrides(phongref):
            phongref.check("scene.toml", frag="phong.frag")
            phongref.check("scene.toml", shading={"model": "gouraud"}, image={"width": 48, "height": 32})
    """)
    run(suite).assert_outcomes(passed=2)


def test_a_wrong_user_shader_fails_with_the_metrics_and_the_diff_image(suite):
    source = (SHADERS / "phong.frag").read_text()
    assert "interpolated_normal(v_normal)" in source
    (suite.path / "no_normalize.frag").write_text(source.replace("interpolated_normal(v_normal)", "v_normal"))
    suite.makepyfile(test_user="""
        def test_wrong(phongref):
            phongref.check("scene.toml", frag="no_normalize.frag", reference="refs")
    """)
    result = run(suite, "--phongref-update")
    result.assert_outcomes(failed=1)
    line = next(t for t in result.outlines if t.startswith("E ") and "GPU and CPU reference disagree" in t)
    for metric in ("nfail", "max_abs", "mean_abs", "rms", "psnr", "coverage_mismatch", "nonfinite"):
        assert f"{metric} " in line
    assert "worst pixel" in line and ", exact " in line and "the GPU is suspect" in line  # the values at it
    heat = Path(line.split("diff image ")[1].strip())
    assert heat.name == "diff_heat.png" and heat.is_file()
    assert sorted(p.name for p in heat.parent.iterdir()) == ["cpu.exr", "cpu.png", "diff.exr", "diff_heat.png",
                                                             "diff_legend.png", "gpu.exr", "gpu.png"]
    # The update does not record a frame the CPU reference rejects, and says so.
    result.stdout.fnmatch_lines(["*missing; not written: the GPU frame disagrees with the CPU reference*"])
    assert "rerun with --phongref-update" not in result.stdout.str()
    assert not (suite.path / "refs" / REFERENCE).exists()


def test_a_stored_reference_is_missing_then_written_by_update_then_matched_then_fails_altered(suite):
    suite.makepyfile(test_user="""
        def test_stored(phongref):
            checked = phongref.check("scene.toml", reference="refs")
            assert checked.reference.status in ("matched", "written")
    """)
    reference = suite.path / "refs" / REFERENCE

    first = run(suite)
    first.assert_outcomes(failed=1)
    first.stdout.fnmatch_lines([f"*reference {reference}: missing; rerun with --phongref-update to write it*"])
    assert not reference.exists()

    second = run(suite, "--phongref-update")
    second.assert_outcomes(passed=1)
    second.stdout.fnmatch_lines(["*1 stored reference(s) written:*", f"*{reference}: written (was missing)*"])
    written = reference.read_bytes()

    run(suite).assert_outcomes(passed=1)
    run(suite, "--phongref-update").assert_outcomes(passed=1)
    assert reference.read_bytes() == written  # a matching reference is left untouched

    _brighten(reference, 1.01)  # 1 %: far above the threshold where lit
    fourth = run(suite)
    fourth.assert_outcomes(failed=1)
    line = next(t for t in fourth.outlines if t.startswith("E ") and f"reference {reference}: FAIL nfail" in t)
    heat = Path(line.split("diff image ")[1].strip())
    assert sorted(p.name for p in heat.parent.iterdir()) == ["diff.exr", "diff_heat.png", "diff_legend.png", "gpu.exr",
                                                             "gpu.png", "reference.exr", "reference.png"]


EMPTY_SCENE = SCENE + "[model]\ntranslate = [0.0, 0.0, 20.0]\n"  # behind the eye, at z = 6


def test_an_empty_frame_fails_unless_allowed_and_min_coverage_counts_pixels(suite):
    suite.makefile(".toml", empty=EMPTY_SCENE)
    suite.makepyfile(test_user="""
        import pytest

        def test_empty_fails(phongref):
            phongref.check("empty.toml")

        def test_empty_allowed(phongref):
            checked = phongref.check("empty.toml", allow_empty=True)
            assert checked.cpu.covered == 0 and checked.cpu.passed

        def test_min_coverage(phongref):
            covered = phongref.check("scene.toml").cpu.covered
            phongref.check("scene.toml", min_coverage=covered)
            with pytest.raises(AssertionError, match=f"fewer than the minimum {covered + 1}"):
                phongref.check("scene.toml", min_coverage=covered + 1)

        def test_bad_arguments_are_errors(phongref):
            with pytest.raises(ValueError, match="min_coverage or allow_empty"):
                phongref.check("scene.toml", min_coverage=5, allow_empty=True)
            with pytest.raises(ValueError, match="min_coverage must be 1 or more"):
                phongref.check("scene.toml", min_coverage=0)
            for bad in (0.0, -1e-3, float("nan"), float("inf")):
                with pytest.raises(ValueError, match="threshold must be a positive finite number"):
                    phongref.check("scene.toml", threshold=bad)
    """)
    result = run(suite)
    result.assert_outcomes(passed=3, failed=1)
    result.stdout.fnmatch_lines(["*test_empty_fails*", "E *the CPU reference covers 0 pixels, fewer than the minimum 1*"])


def test_each_check_records_its_metrics_for_pytests_junit_xml(suite):
    import xml.etree.ElementTree as ET

    suite.makepyfile(test_user="""
        def test_good(phongref):
            phongref.check("scene.toml")

        def test_wrong(phongref):
            phongref.check("scene.toml", threshold=1e-9)
    """)
    run(suite, "--junitxml=out.xml").assert_outcomes(passed=1, failed=1)
    cases = {c.get("name"): c for c in ET.parse(suite.path / "out.xml").getroot().iter("testcase")}
    for name, passed in (("test_good", "True"), ("test_wrong", "False")):
        properties = {p.get("name"): p.get("value") for p in cases[name].iter("property")}
        assert properties["phongref.passed"] == passed and properties["phongref.shading"] == "phong"
        assert properties["phongref.size"] == "64x64" and "llvmpipe" in properties["phongref.renderer"]
        assert int(properties["phongref.covered"]) > 0 and float(properties["phongref.max_abs"]) > 0
        for key in ("nfail", "coverage_mismatch", "nonfinite", "mean_abs", "rms", "psnr", "threshold", "min_coverage"):
            assert f"phongref.{key}" in properties
    wrong = {p.get("name"): p.get("value") for p in cases["test_wrong"].iter("property")}
    assert float(wrong["phongref.threshold"]) == 1e-9 and int(wrong["phongref.nfail"]) > 0


def test_phongref_report_writes_the_html_report_of_the_sessions_checks(suite):
    suite.makefile(".toml", empty=EMPTY_SCENE)
    suite.makepyfile(test_user="""
        def test_good(phongref):
            phongref.check("scene.toml")

        def test_empty(phongref):
            phongref.check("empty.toml")
    """)
    report = suite.path / "report"
    result = run(suite, "--phongref-report", str(report))
    result.assert_outcomes(passed=1, failed=1)
    page = report / "index.html"
    result.stdout.fnmatch_lines([f"*phongref report: {page}*"])
    text = page.read_text()
    assert "<title>phongref check: 1 failed, 1 passed</title>" in text
    assert text.index("empty.toml") < text.index("scene.toml")  # failures first
    assert "the CPU reference covers 0 pixels" in text and text.count('<section class="case') == 2
    # the failing check's images, in a folder of its own
    folder, = (p for p in report.iterdir() if p.is_dir())
    assert {p.name for p in (folder / "1-cpu").iterdir()} >= {"gpu.exr", "gpu.png", "cpu.png", "diff_legend.png"}


def test_a_phongref_report_folder_that_cannot_be_made_is_a_usage_error(suite):
    (suite.path / "file").write_text("")
    suite.makepyfile(test_user="""
        def test_good(phongref):
            phongref.check("scene.toml")
    """)
    result = run(suite, "--phongref-report", str(suite.path / "file" / "report"))
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--phongref-report*cannot create report folder*"])


def test_the_fixture_takes_checks_scale_aware_rule(suite):
    suite.makefile(".toml", bright=SCENE.replace("position = [0, 0, 2]", "position = [0, 0, 2], ip = 1000"))
    suite.makepyfile(test_bright="""
        import pytest

        from phongref.validate.compare import DEFAULT_THRESHOLD

        def test_derived_bound(phongref):
            # check's: the CPU frame's bound image (the frame-level parts 0), which leaves the pixels
            # the bright light grazes unverifiable at Ip = 1000: allowed here
            checked = phongref.check("bright.toml", allow_unverified=True)
            assert checked.cpu.per_pixel_bound and checked.cpu.bound_max.bound > 0
            assert checked.cpu.relative_threshold == 0 and checked.cpu.scale_threshold == 0
            assert checked.cpu.max_abs > DEFAULT_THRESHOLD

        def test_threshold_alone_is_absolute(phongref):
            with pytest.raises(AssertionError, match="pixels fail"):
                phongref.check("bright.toml", threshold=1e-3)

        def test_relative_given(phongref):
            checked = phongref.check("bright.toml", relative=1e-3)
            assert checked.cpu.relative_threshold == 1e-3 and checked.cpu.scale_threshold == 0
            with pytest.raises(ValueError, match="relative"):
                phongref.check("bright.toml", relative=-1)
    """)
    run(suite).assert_outcomes(passed=3)


EXAMPLES = Path(__file__).parent.parent / "examples"


def test_a_user_model_is_checked_by_the_fixture_and_a_twinless_golden_image_says_so(suite):
    for name in ("toon.py", "toon.frag"):
        (suite.path / name).write_text((EXAMPLES / "toon" / name).read_text())
    uniforms = '{"u_bands": 3.0, "u_softness": 0.1, "u_highlight": 0.97}'
    suite.makepyfile(test_user=f"""
        def test_twin(phongref):
            checked = phongref.check("scene.toml", model="toon.py:Toon", uniforms={uniforms})
            assert checked.cpu.passed and checked.cpu.covered > 0

        def test_golden(phongref):
            # toon.frag over the built-in phong model: the CPU reference does not model it.
            checked = phongref.check("scene.toml", frag="toon.frag", uniforms={uniforms}, cpu=False,
                                     reference="refs")
            assert checked.reference.status in ("matched", "written")
    """)
    run(suite, "--phongref-update").assert_outcomes(passed=2)
    code = ("import sys; from phongref.validate.references import stored_attributes; "
            "print(stored_attributes(sys.argv[1])['phongref:checked_against'])")
    out = subprocess.run([sys.executable, "-P", "-c", code, str(suite.path / "refs" / REFERENCE)],
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "none (gpu frame stored without a CPU check)"
    run(suite).assert_outcomes(passed=2)


def test_a_scene_whose_silhouette_pixel_changes_hands_by_snapping_passes(suite):
    # Generated scene 49 of seed 0 at 512x512: a vertex within float32 rounding of a
    # half-step of the sub-pixel grid (tests/test_generated.py); it failed by one pixel.
    from phongref.seed.generated import generated_scene
    from phongref.seed.suite import to_toml

    (suite.path / "generated.toml").write_text(to_toml(generated_scene(49, size=512)))
    suite.makepyfile(test_user="""
        def test_generated(phongref):
            assert phongref.check("generated.toml").cpu.passed
    """)
    run(suite).assert_outcomes(passed=1)
