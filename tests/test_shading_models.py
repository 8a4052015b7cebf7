"""User shading models: a GLSL program and its CPU twin, through check, the API and the scene file.

The examples in examples/ are run through ``phongref check`` as a user would
run them; every way a model can be unusable gets its one-line message and
exit status 2, before anything is drawn or written.
"""

import importlib.resources
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.cli import main
from phongref.cpu_ref import programs
from phongref.runtime.errors import InputError
from phongref.cpu_ref.provenance import CHECKED_AGAINST, CHECKED_BY_CPU, NOT_CHECKED
from phongref.validate.references import stored_attributes
from tolerances import ON_A_LEVEL_TOL, TINT_GPU_TOL

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SHADERS = Path(__file__).resolve().parent.parent / "shaders"
SIZE = "96x96"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def check_json(capsys, *argv):
    code, out, err = run(capsys, "check", *argv, "--json")
    assert code in (0, 1), err
    return code, json.loads(out)["cases"]


def _error(capsys, *argv) -> str:
    """The one-line message of a command that must refuse its input (exit 2)."""
    code, out, err = run(capsys, *argv)
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err
    return err.strip()


@pytest.mark.parametrize("example", ["blinn", "toon", "oren_nayar"])
def test_each_example_model_agrees_with_its_cpu_twin(capsys, example):
    code, (case,) = check_json(capsys, EXAMPLES / example / "scene.toml", "--size", SIZE)
    assert code == 0 and case["passed"] and case["covered"] > 2000
    assert case["shading"].endswith(".py:" + {"blinn": "Blinn", "toon": "Toon", "oren_nayar": "OrenNayar"}[example])


def test_a_model_reaches_the_jobs_worker_processes(capsys):
    code, cases = check_json(capsys, EXAMPLES / "toon" / "scene.toml", EXAMPLES / "oren_nayar" / "scene.toml",
                             "--size", SIZE, "--jobs", "2")
    assert code == 0 and [c["passed"] for c in cases] == [True, True]


def test_the_broken_example_fails_inside_its_polygons_and_the_report_shows_it(capsys, tmp_path):
    code, (case,) = check_json(capsys, EXAMPLES / "broken" / "scene.toml", "--size", SIZE,
                               "--report", tmp_path / "report")
    assert code == 1 and case["nfail"] > 1000 and case["coverage_mismatch"] == 0
    # Unnormalized normals darken the inside of each pentagon: the worst pixel is not on an edge.
    scene = phongref.load_scene(EXAMPLES / "broken" / "scene.toml", image={"width": 96, "height": 96})
    edges = phongref.render(scene, "cpu").edges
    x, y = case["max_at"][:2] if isinstance(case["max_at"], list) else (case["max_at"]["x"], case["max_at"]["y"])
    assert not edges[y, x]
    (folder,) = [p for p in (tmp_path / "report").iterdir() if p.is_dir()]
    assert (folder / "diff_heat.png").is_file() and "broken.py:Broken" in (tmp_path / "report" / "index.html").read_text()


def test_a_copy_of_the_builtin_phong_as_a_user_model_renders_bit_for_bit_the_same(tmp_path):
    (tmp_path / "mine.frag").write_text((SHADERS / "phong.frag").read_text())
    (tmp_path / "mine.py").write_text(textwrap.dedent("""
        from phongref.cpu_ref.programs import Phong

        class Mine(Phong):
            vertex_shader = "phong.vert"
            fragment_shader = "mine.frag"
    """))
    scene = phongref.load_scene({"image": {"width": 64, "height": 64}})
    for backend in ("cpu", "gpu"):
        builtin = phongref.render(scene, backend)
        mine = phongref.render(scene, backend, model=f"{tmp_path / 'mine.py'}:Mine")
        assert np.array_equal(builtin.rgba, mine.rgba) and np.array_equal(builtin.depth, mine.depth)


# --- a model of one's own, written into tmp_path ------------------------------------------

TINT_FRAG = """#version 330 core
uniform vec3 u_tint;
uniform int u_mode;
uniform bool u_invert;
INTERP in vec3 v_normal;
out vec4 frag_color;
void main()
{
    vec3 c = u_tint * (0.5 + 0.5 * normalize(v_normal)) * float(u_mode) * SCALE;
    frag_color = vec4(u_invert ? vec3(1.0) - c : c, 1.0);
}
"""
TINT_VERT = """#version 330 core
uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform mat4 u_view_projection;
in vec3 in_position;
in vec3 in_normal;
INTERP out vec3 v_normal;
void main()
{
    v_normal = normalize(u_normal_matrix * in_normal);
    gl_Position = u_view_projection * (u_model * vec4(in_position, 1.0));
}
"""
TINT_PY = """
import numpy as np
from phongref.cpu_ref.programs import Program, Varying, clip_position, world

class Tint(Program):
    varyings = (Varying("v_normal", 3),)
    uniforms = {"u_tint": "vec3", "u_mode": "int", "u_invert": "bool"}

    def vertex(self, attrs, u):
        P, N = world(attrs, u)
        return clip_position(attrs, u), {"v_normal": N}

    def fragment(self, varyings, u):
        n = varyings["v_normal"]
        n = n / np.sqrt(np.sum(n * n, axis=1, keepdims=True))
        c = u.u_tint * (0.5 + 0.5 * n) * float(u.u_mode) * float(self.defines["SCALE"])
        return 1.0 - c if u.u_invert else c
"""
TINT_SCENE = """[image]
width = 64
height = 64
[shading]
model = "tint.py:Tint"
[uniforms]
u_tint = [1.0, 0.5, 0.25]
u_mode = 1
u_invert = false
[defines]
SCALE = 1.0
"""


@pytest.fixture
def tint(tmp_path) -> Path:
    """A scene using a model of vec3, int and bool uniforms and a define; returns the scene file."""
    files = {"tint.frag": TINT_FRAG, "tint.vert": TINT_VERT, "tint.py": TINT_PY, "scene.toml": TINT_SCENE}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path / "scene.toml"


def test_uniforms_and_defines_reach_both_twins_with_their_types(capsys, tint):
    code, (plain,) = check_json(capsys, tint)
    assert code == 0 and plain["passed"]
    code, (changed,) = check_json(capsys, tint, "-u", "u_tint=[0.2, 0.9, 0.4]", "-u", "u_mode=2",
                                  "-u", "u_invert=true", "-D", "SCALE=0.5")
    assert code == 0 and changed["passed"]
    scene = phongref.load_scene(tint)
    a = phongref.render(scene, "cpu").rgb
    b = phongref.render(scene, "cpu", uniforms={"u_mode": 2}, defines={"SCALE": 0.5}).rgb
    covered = phongref.render(scene, "cpu").coverage
    assert np.allclose(a[covered], b[covered]) and not np.allclose(a[covered], 0.0)
    c = phongref.render(scene, "gpu", uniforms={"u_invert": True}).rgb
    assert np.allclose(c[covered], 1.0 - a[covered], atol=TINT_GPU_TOL)


def test_the_model_is_given_in_the_api_relative_to_the_current_folder(tint, monkeypatch):
    monkeypatch.chdir(tint.parent)
    scene = phongref.load_scene({"image": {"width": 48, "height": 48}, "uniforms": dict(
        u_tint=[1.0, 1.0, 1.0], u_mode=1, u_invert=False), "defines": {"SCALE": 1}})
    gpu, cpu = (phongref.render(scene, b, model="tint.py:Tint") for b in ("gpu", "cpu"))
    assert phongref.compare(gpu, cpu).passed and cpu.coverage.any()


@pytest.mark.parametrize("argv, expected", [
    (["-u", "u_mode=1.5"], "uniform u_mode: expected a 32-bit integer for int u_mode, got float 1.5"),
    (["-u", "u_tint=2"], "uniform u_tint: expected an array of 3 numbers for vec3 u_tint, got int 2"),
    (["-u", "u_invert=1"], "uniform u_invert: expected a bool (true or false) for bool u_invert, got int 1"),
    (["-u", "u_time=1"], "uniform u_time is given but the program"),
    (["-u", "u_tint"], "-u u_tint: expected NAME=VALUE"),
    (["-u", "u_tint=[1,"], "is not a number, true/false or an array"),
    (["-u", "u_Ka=1"], "u_Ka: is set by the renderer from the scene; it cannot be given"),
    (["-D", "NUM_LIGHTS=3"], "NUM_LIGHTS: is set from the scene"),
    (["--model", "nope.py:Tint"], "nope.py does not exist"),
    (["--model", "tint.py"], "expected one of 'phong', 'gouraud', 'flat' or 'file.py:Class'"),
    (["--model", "tint.py:Nope"], "tint.py: no class Nope; it defines Tint"),
])
def test_bad_uniforms_defines_and_models_exit_2_with_one_line(capsys, tint, monkeypatch, argv, expected):
    monkeypatch.chdir(tint.parent)
    report = tint.parent / "report"
    message = _error(capsys, "check", tint, "--report", report, *argv)
    assert expected in message
    assert not report.exists()  # nothing half-written


def test_a_define_that_breaks_compilation_names_the_shader_and_line(capsys, tint):
    message = _error(capsys, "check", tint, "-D", "main=1")  # void main() becomes void 1()
    assert message == (f"phongref: {tint.parent / 'tint.vert'}:8: error: syntax error, unexpected INTCONSTANT, "
                       "expecting ',' or ';': void main()")


def test_a_uniform_the_model_declares_must_be_given(capsys, tint):
    tint.write_text(TINT_SCENE.replace("u_mode = 1\n", ""))
    assert "uniform int u_mode is not given; set it in the scene's [uniforms] or with -u u_mode=VALUE" in _error(
        capsys, "check", tint)


@pytest.mark.parametrize("source, expected", [
    ("raise RuntimeError('no GPU here')\n", "tint.py:1: model file does not import: RuntimeError: no GPU here"),
    ("class Tint(:\n", "tint.py:1: model file does not import: SyntaxError"),
    ("class Tint:\n    pass\n", "tint.py: Tint is not a subclass of phongref.cpu_ref.programs.Program"),
    (TINT_PY.replace("    def fragment", "    def fragment_colour"), "tint.py: Tint has no fragment stage"),
    (TINT_PY.replace('"u_mode": "int"', '"u_mode": "double"'), "u_mode: type 'double' is not one of"),
])
def test_a_model_file_that_is_not_a_usable_model_exits_2(capsys, tint, source, expected):
    (tint.parent / "tint.py").write_text(source)
    out = tint.parent / "out.png"
    message = _error(capsys, "render", tint, "--backend", "cpu", "-o", out)
    assert expected in message and not out.exists()


def test_a_missing_model_file_in_a_scene_names_the_scene_and_key(capsys, tint):
    (tint.parent / "tint.py").unlink()
    message = _error(capsys, "check", tint)
    assert message.startswith(f"phongref: {tint}: [shading] model: model file ") and "does not exist" in message


def test_a_model_whose_shader_file_is_missing_names_it(capsys, tint):
    (tint.parent / "tint.frag").unlink()
    assert "Tint.fragment_shader: tint.frag is neither next to it" in _error(capsys, "check", tint)


# --- interface checks -------------------------------------------------------------------------


def test_a_user_fragment_shader_on_the_other_models_vertex_shader_is_refused(capsys, tmp_path):
    # Mesa links phong.frag's inputs against gouraud.vert, which never writes them, and draws garbage.
    frag = tmp_path / "mine.frag"
    frag.write_text((SHADERS / "phong.frag").read_text())
    message = _error(capsys, "check", "--size", "32x32", "--shading", "gouraud", "--frag", frag,
                     EXAMPLES / "broken" / "scene.toml")
    installed = Path(str(importlib.resources.files("phongref.shaders").joinpath("gouraud.vert")))  # the wheel's too
    assert message == (f"phongref: {frag}:5: error: fragment input smooth vec3 v_position is not written by the "
                       f"vertex shader {installed} (it writes smooth vec3 v_intensity)")


def test_a_varying_whose_qualifiers_differ_between_the_stages_is_refused(capsys, tint):
    (tint.parent / "tint.frag").write_text(TINT_FRAG.replace("INTERP in vec3 v_normal", "flat in vec3 v_normal"))
    message = _error(capsys, "check", tint)
    assert message.endswith(f"does not match the vertex output smooth vec3 v_normal at {tint.parent / 'tint.vert'}:7")
    assert "tint.frag:5: error: fragment input flat vec3 v_normal" in message


@pytest.mark.parametrize("change, expected", [
    (('Varying("v_normal", 3)', 'Varying("v_normal", 3, flat=True)'), "differs from the CPU twin's"),
    (('Varying("v_normal", 3)', 'Varying("v_normal", 3), Varying("v_extra", 2)'),
     "the CPU twin declares varying v_extra, which the vertex shader"),
    (('(Varying("v_normal", 3),)', '(Varying("v_norm", 3),)'), "varying smooth vec3 v_normal is not declared by"),
    (('"u_tint": "vec3"', '"u_tint": "vec4"'), "uniform vec3 u_tint is vec4 u_tint in the CPU twin"),
    (('varyings = (', 'attributes = ("in_position",)\n    varyings = ('),
     "attribute vec3 in_normal is not among the CPU twin's attributes in_position"),
    (('varyings = (', 'attributes = ("in_position", "in_normal", "in_face_center")\n    varyings = ('),
     "the CPU twin reads attribute in_face_center, which the vertex shader"),
    (('"u_tint": "vec3", ', ''), "uniform vec3 u_tint is not declared by the CPU twin"),
])
def test_a_twin_that_declares_another_interface_than_its_glsl_is_refused(capsys, tint, change, expected):
    py = tint.parent / "tint.py"
    py.write_text(TINT_PY.replace(*change))
    message = _error(capsys, "check", tint)
    assert expected in message and str(py) in message


def test_a_screen_space_scene_needs_the_twin_and_glsl_to_agree_on_noperspective(capsys, tint):
    (tint.parent / "tint.frag").write_text(TINT_FRAG.replace("INTERP in", "smooth in"))
    (tint.parent / "tint.vert").write_text(TINT_VERT.replace("INTERP out", "smooth out"))
    assert run(capsys, "check", tint)[0] == 0
    assert "differs from the CPU twin's Varying('v_normal', 3, flat=False)" in _error(
        capsys, "check", tint, "--interpolation", "screen")


def test_the_interface_check_reads_the_glsl_declarations_with_their_lines():
    from phongref.gpu import interface
    from phongref.gpu.programs import expand, package_file, scene_defines

    scene = phongref.load_scene({})
    decls = interface.declarations(expand(package_file("flat.vert"), scene_defines(scene)), "perspective")
    outs = [(d.qualifier, d.type, d.name, d.line) for d in decls if d.storage == "out"]
    assert outs == [("flat", "vec3", "v_intensity", 14)]
    uniforms = {d.name for d in decls if d.storage == "uniform"}
    assert {"u_model", "u_eye", "u_light_position", "u_n"} <= uniforms  # from lighting.glsl too


# --- golden images without a twin ------------------------------------------------------------


def test_update_no_cpu_stores_the_gpu_frame_of_a_twinless_shader_and_says_so(capsys, tmp_path):
    toon = (EXAMPLES / "toon" / "toon.frag").read_text()
    frag = tmp_path / "toon.frag"
    frag.write_text(toon)
    scene = EXAMPLES / "toon" / "scene.toml"
    refs = tmp_path / "refs"
    refs.mkdir()
    # Over the built-in phong model the CPU reference cannot model the toon shader.
    argv = ["check", scene, "--size", "48x48", "--model", "phong", "--frag", frag, "--references", refs]
    code, out, _ = run(capsys, *argv, "--update")
    assert code == 1 and not list(refs.iterdir())  # refused: the GPU frame disagrees with the CPU
    code, out, _ = run(capsys, *argv, "--update", "--no-cpu")
    assert code == 0, out
    (written,) = refs.iterdir()
    assert stored_attributes(written)[CHECKED_AGAINST] == NOT_CHECKED
    assert run(capsys, *argv, "--no-cpu")[0] == 0  # matched
    assert "--no-cpu: needs --references DIR" in _error(capsys, "check", scene, "--no-cpu")


def test_update_with_the_cpu_check_says_the_cpu_reference_vouched(capsys, tmp_path):
    refs = tmp_path / "refs"
    refs.mkdir()
    code, _, _ = run(capsys, "check", EXAMPLES / "toon" / "scene.toml", "--size", "48x48", "--references", refs,
                     "--update")
    assert code == 0
    (written,) = refs.iterdir()
    assert written.name == "scene.toon.Toon.perspective.phong.48x48.exr"
    assert stored_attributes(written)[CHECKED_AGAINST] == CHECKED_BY_CPU


def test_the_scene_digest_follows_the_model_files_contents_not_their_place(tint, tmp_path):
    from phongref.cpu_ref.provenance import scene_digest

    first = scene_digest(phongref.load_scene(tint))
    moved = tmp_path / "moved"
    moved.mkdir()
    for p in tint.parent.glob("tint.*"):
        (moved / p.name).write_text(p.read_text())
    (moved / "scene.toml").write_text(tint.read_text())
    assert scene_digest(phongref.load_scene(moved / "scene.toml")) == first
    (moved / "tint.py").write_text(TINT_PY + "\n# edited\n")
    assert scene_digest(phongref.load_scene(moved / "scene.toml")) != first


def test_a_model_file_saved_again_is_imported_again_and_built_in_names_are_the_built_ins(tint):
    spec = f"{tint.parent / 'tint.py'}:Tint"
    first = programs.program_class(spec)
    assert programs.program_class(spec) is first  # unchanged: imported once
    (tint.parent / "tint.py").write_text(TINT_PY.replace('"u_invert": "bool"}', '"u_invert": "bool", "u_x": "float"}'))
    assert "u_x" in programs.program_class(spec).uniforms
    assert programs.program_class("phong") is programs.Phong
    with pytest.raises(InputError, match="expected one of phong, gouraud, flat"):
        programs.program_class("toon")


@pytest.mark.parametrize("section, expected", [
    ("[uniforms]\nu_Ka = 1.0\n", "[uniforms] u_Ka: is set by the renderer from the scene; it cannot be given"),
    ("[uniforms]\nu_tint = [1.0]\n", "[uniforms] u_tint: expected a number or an array of 2 to 4 numbers, got array of 1"),
    ("[uniforms]\nu_tint = 'red'\n", "[uniforms] u_tint: expected a number, got string 'red'"),
    ('[uniforms]\n"2x" = 1.0\n', "[uniforms] 2x: expected a GLSL identifier as the uniform's name"),
    ("[defines]\nSCALE = [1, 2]\n", "[defines] SCALE: expected a string, a number or true, got array of 2"),
    ("[defines]\nINTERP = 'flat'\n", "[defines] INTERP: is set from the scene ([lights], [material], [shading]); it cannot be given"),
    ("[shading]\nmodel = 'toon'\n", "[shading] model: expected one of 'phong', 'gouraud', 'flat' or 'file.py:Class' "
                                   "(a user model), got string 'toon'"),
])
def test_bad_uniforms_defines_and_models_in_a_scene_file_name_the_file_and_key(tmp_path, section, expected):
    path = tmp_path / "scene.toml"
    path.write_text(section)
    with pytest.raises(InputError) as error:
        phongref.load_scene(path)
    assert str(error.value) == f"{path}: {expected}"


def test_shading_and_model_together_are_refused(capsys, tint):
    assert "--shading and --model: give one of them" in _error(capsys, "check", tint, "--shading", "phong",
                                                                 "--model", "gouraud")


def test_render_draws_a_user_model_on_either_backend(capsys, tint):
    for backend in ("cpu", "gpu"):
        out = tint.parent / f"{backend}.exr"
        assert run(capsys, "render", tint, "--backend", backend, "-o", out)[0] == 0 and out.is_file()


@pytest.mark.parametrize("change, expected", [
    (('{"v_normal": N}', '{}'), "Tint.vertex: does not write the declared varying v_normal"),
    (('{"v_normal": N}', '{"v_normal": N[:, :2]}'), "Tint.vertex: varying v_normal has shape"),
    (("return 1.0 - c if u.u_invert else c", "return c[:, :1]"), "Tint.fragment: returned shape"),
])
def test_a_twins_stage_that_returns_other_than_it_declares_is_refused(tint, change, expected):
    (tint.parent / "tint.py").write_text(TINT_PY.replace(*change))
    with pytest.raises(InputError, match=expected):
        phongref.render(phongref.load_scene(tint), "cpu")


def _blocks(section: str, languages: tuple[str, ...]) -> dict[str, str]:
    """The first code block of each language in a Markdown section, as a user copies it."""
    blocks = {}
    for language in languages:
        body = section.split(f"```{language}\n", 1)[1].split("```", 1)[0]
        blocks[language] = textwrap.dedent(body)
    return blocks


def _walkthrough_blocks() -> dict[str, str]:
    """The walk-through's GLSL, Python and TOML blocks (docs/shading-models.md)."""
    page = (EXAMPLES.parent / "docs" / "shading-models.md").read_text()
    section = page.split("## Walk-through", 1)[1].split("\n## ", 1)[0]
    return _blocks(section, ("glsl", "python", "toml"))


def test_the_readmes_shading_model_is_the_walkthroughs():
    readme = (EXAMPLES.parent / "README.md").read_text()
    section = readme.split("## Your own shading model", 1)[1].split("\n## ", 1)[0]
    walkthrough = _walkthrough_blocks()
    for language, body in _blocks(section, ("glsl", "python")).items():
        assert body == walkthrough[language], f"the README's {language} block is not the walk-through's"


def test_the_walkthrough_from_phong_frag_to_a_passing_check(capsys, tmp_path):
    blocks = _walkthrough_blocks()
    (tmp_path / "my_toon.frag").write_text(blocks["glsl"])
    (tmp_path / "my_toon.py").write_text(blocks["python"])
    (tmp_path / "scene.toml").write_text(blocks["toml"])
    # The edit keeps phong.frag's interface: its inputs and output, line for line.
    phong = (SHADERS / "phong.frag").read_text()
    for line in ("INTERP in vec3 v_position;", "INTERP in vec3 v_normal;", "out vec4 frag_color;"):
        assert line in phong and line in blocks["glsl"]
    for argv in ([], ["-u", "u_bands=2.5"]):
        code, (case,) = check_json(capsys, tmp_path / "scene.toml", "--size", "128x128", *argv)
        assert code == 0 and case["passed"] and case["shading"] == "my_toon.py:MyToon"
    # The bands are there: most pixels lie on one of the levels k / u_bands, not Phong's continuum.
    image = phongref.render(phongref.load_scene(tmp_path / "scene.toml", image={"width": 128, "height": 128}), "gpu")
    levels = image.rgb[image.coverage][:, 0] * 4.0
    assert np.mean(np.abs(levels - np.round(levels)) < ON_A_LEVEL_TOL) > 0.75


def test_a_cpu_render_of_a_built_in_model_refuses_uniforms_it_would_ignore(tmp_path, capsys):
    from phongref.cli import main
    scene = tmp_path / "plain.toml"
    scene.write_text("[image]\nwidth = 16\nheight = 16\n")
    out = tmp_path / "out.exr"
    assert main(["render", str(scene), "--backend", "cpu", "-u", "u_foo=1.0", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "uniform u_foo is given but the shading model phong declares none" in err
    assert not out.exists()
    assert main(["render", str(scene), "--backend", "cpu", "-o", str(out)]) == 0 and out.exists()
