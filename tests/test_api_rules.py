"""The Python API and the pytest plugin give check's verdict: the same rules, the same bound image.

For each scene (the seed; a red light ``ip = [1000, 1, 1]`` at n = 1e4; the naive form at
n = 1000; the extreme-lighting matrix's n = 1e8 with the highlight's peak on a pixel centre; a
user model with its twin, Cook-Torrance at roughness 0.05), and for wrong shaders on two of
them, ``phongref check --json``, ``phongref.compare(phongref.render(scene, "gpu"),
phongref.render(scene, "cpu"))`` and the plugin's ``phongref.check`` agree on the verdict
(PASS, FAIL or UNVERIFIED) and on every count: the CPU render the API returns carries the
frame's bound image (``Image.bound``) and check's depth allowance, and both the API and the
plugin compare through check's code (validate.cases).
"""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cli import main
from phongref.seed.suite import to_toml
from study.extremes.lighting import BY_NAME, PEAK

ROOT = Path(__file__).parent.parent
SHADERS = ROOT / "shaders"
PHONG_OUTPUT = "frag_color = vec4(I, 1.0);"

SEED = ("[image]\nwidth = {size}\nheight = {size}\n[material]\nka = 0.2\nkd = 0.5\nks = 0.5\nn = {n}\n"
        "[shading]\nspecular_eval = \"{form}\"\n[lights]\npoints = [{{ position = [0, 0, 2], ip = {ip} }}]\n")
# The counts every output carries; the API's Comparison and check's JSON carry the rest too.
COUNTS = ("verdict", "nfail", "unverified", "covered", "coverage_mismatch", "nonfinite", "max_abs")
MORE = ("gpu_covered", "alpha_mismatch", "depth_mismatch")


def _scenes(folder: Path) -> dict[str, tuple[Path, Path | None]]:
    """name -> (scene file, wrong fragment shader or None)."""
    folder.mkdir(parents=True, exist_ok=True)
    texts = {"seed": SEED.format(size=48, n=100, form="stable", ip=1.0),
             "red_1e4": SEED.format(size=48, n=1e4, form="stable", ip=[1000, 1, 1]),
             "naive_1000": SEED.format(size=49, n=1000, form="naive", ip=1.0),
             "n_1e8": to_toml({**BY_NAME["n_1e8"].scene("phong"), "image": {"width": 48, "height": 48}}),
             "n_1e8_peak": to_toml(BY_NAME["n_1e8"].scene("phong"))}
    scenes = {}
    for name, text in texts.items():
        (folder / f"{name}.toml").write_text(text)
        scenes[name] = (folder / f"{name}.toml", None)
    twin = folder / "cook_torrance"
    shutil.copytree(ROOT / "examples" / "cook_torrance", twin)
    (twin / "scene.toml").write_text((twin / "scene.toml").read_text() + "\n[image]\nwidth = 48\nheight = 48\n")
    scenes["twin"] = (twin / "scene.toml", None)
    source = (SHADERS / "phong.frag").read_text()
    assert PHONG_OUTPUT in source
    for name, base, output in (("seed_green", "seed", "frag_color = vec4(I + vec3(0.0, 0.01, 0.0), 1.0);"),
                               ("red_1e4_blue", "red_1e4", "frag_color = vec4(I + vec3(0.0, 0.0, 0.04), 1.0);")):
        frag = folder / f"{name}.frag"
        frag.write_text(source.replace(PHONG_OUTPUT, output))
        scenes[name] = (scenes[base][0], frag)
    return scenes


def _api(scene: Path, frag: Path | None):
    loaded = phongref.load_scene(scene)
    gpu = phongref.render(loaded, "gpu", frag=frag)
    cpu = phongref.render(loaded, "cpu")
    return phongref.compare(gpu, cpu), cpu


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return _scenes(tmp_path_factory.mktemp("scenes"))


@pytest.fixture(scope="module")
def checked(scenes):
    """check's JSON case of every scene (capsys is per test: the output is read here by hand)."""
    import contextlib
    import io

    docs = {}
    for name, (scene, frag) in scenes.items():
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            main(["check", str(scene), "--json"] + ([] if frag is None else ["--frag", str(frag)]))
        docs[name] = json.loads(out.getvalue())["cases"][0]
    return docs


# check's verdicts (each of the three occurs): at n = 1e8 and 48x48 the per-pixel bound verifies every
# pixel, where the frame-level bound left 604 of them unverifiable; at 49x49 (PEAK) the highlight's
# peak is on a pixel centre, the one pixel whose bound is too wide.
EXPECTED = {"seed": "PASS", "red_1e4": "UNVERIFIED", "naive_1000": "UNVERIFIED", "n_1e8": "PASS",
            "n_1e8_peak": "UNVERIFIED", "twin": "PASS", "seed_green": "FAIL", "red_1e4_blue": "FAIL"}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_the_api_gives_checks_verdict_and_counts(name, scenes, checked, gl_context):
    scene, frag = scenes[name]
    doc = checked[name]
    result, cpu = _api(scene, frag)
    assert doc["verdict"] == EXPECTED[name], (name, doc["verdict"], doc["reasons"])
    got = {k: getattr(result, k) for k in COUNTS + MORE}
    assert got == {k: doc[k] for k in COUNTS + MORE}, name
    # the allowance is the CPU frame's own bound image, as check's
    assert result.per_pixel_bound and doc["bound"]["per_pixel"]
    assert result.bound_median == doc["bound"]["median"] and result.bound_max.bound == doc["bound"]["max"]
    assert cpu.bound.shape == (cpu.height, cpu.width, 3) and np.all(cpu.bound >= 0)
    assert np.all(cpu.bound[~cpu.coverage] == 0)


def test_the_api_without_the_bound_image_falls_back_to_the_frame_level_bound(scenes, gl_context):
    """``render(..., bound=False)``: a plain CPU frame (no ``Image.bound``); compare then takes the
    scene's frame-level bound, and at n = 1e8 that is too wide to verify the highlight (check,
    and the API with the bound image: PASS)."""
    loaded = phongref.load_scene(scenes["n_1e8"][0])
    plain = phongref.render(loaded, "cpu", bound=False)
    assert plain.bound is None
    result = phongref.compare(phongref.render(loaded, "gpu"), plain)
    assert not result.per_pixel_bound and result.verdict == "UNVERIFIED" and result.unverified > 100
    assert phongref.compare(phongref.render(loaded, "gpu"), phongref.render(loaded, "cpu")).verdict == "PASS"


def test_the_plugin_gives_checks_verdict_and_counts(scenes, checked, pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    cases = {name: (str(scene), None if frag is None else str(frag)) for name, (scene, frag) in scenes.items()}
    pytester.makepyfile(test_user=f"""
        import pytest

        CASES = {cases!r}

        @pytest.mark.parametrize("name", list(CASES))
        def test_case(phongref, name):
            scene, frag = CASES[name]
            phongref.check(scene, frag=frag)
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--junitxml=junit.xml")
    failing = sum(v != "PASS" for v in EXPECTED.values())
    result.assert_outcomes(passed=len(EXPECTED) - failing, failed=failing)
    tree = ET.parse(pytester.path / "junit.xml")
    for case in tree.iter("testcase"):
        name = case.get("name").removeprefix("test_case[").removesuffix("]")
        props = {p.get("name").removeprefix("phongref."): p.get("value") for p in case.iter("property")}
        doc = checked[name]
        want = {k: str(doc[k]) for k in COUNTS}
        want["max_abs"] = str(float(doc["max_abs"]))
        assert {k: props[k] for k in COUNTS} == want, name
