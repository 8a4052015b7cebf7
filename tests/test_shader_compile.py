"""The shader loader: defines and #line, #include, one-line errors that point at the file, caching."""

import dataclasses
import importlib.resources
import re

import pytest

from phongref.runtime.errors import InputError
from phongref.cpu_ref.scene import Lights, PointLight, Scene, Shading
from phongref.gpu.programs import (
    LINE_BLOCK,
    PROGRAM_FILES,
    compile_program,
    expand,
    package_file,
    program_for,
    scene_defines,
    user_file,
)

LIGHTING = importlib.resources.files("phongref.shaders").joinpath("lighting.glsl").read_text()

# A user fragment shader whose line 7 uses an undeclared name.
FRAG_ERROR_ON_LINE_7 = """#version 330 core
// Phong, by hand.
#include "lighting.glsl"
INTERP in vec3 v_position;
INTERP in vec3 v_normal;
out vec4 frag_color;
void main() { vec3 I = intensity(v_position, normalize(v_normal)) + undeclared_term; frag_color = vec4(I, 1.0); }
"""

USER_PHONG_FRAG = """#version 330 core
#include "lighting.glsl"
INTERP in vec3 v_position;
INTERP in vec3 v_normal;
out vec4 frag_color;
void main() { vec3 I = intensity(v_position, normalize(v_normal)); frag_color = vec4(I, 1.0); }
"""


def _scene(**shading) -> Scene:
    return Scene(shading=Shading(**shading))


def _error(gl_context, tmp_path, frag_text: str, **files: str) -> str:
    """The InputError message of a user Phong fragment shader (and files next to it)."""
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    frag = tmp_path / "user.frag"
    frag.write_text(frag_text)
    with pytest.raises(InputError) as error:
        program_for(gl_context, _scene(), frag=frag)
    message = str(error.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("interpolation", ["perspective", "screen"])
@pytest.mark.parametrize("specular", ["phong", "blinn"])
@pytest.mark.parametrize("lights", [0, 1, 3])
@pytest.mark.parametrize("model", sorted(PROGRAM_FILES))
def test_every_builtin_program_variant_compiles_and_reads_its_attributes(gl_context, model, lights, specular,
                                                                         interpolation):
    scene = _scene(model=model, specular=specular, interpolation=interpolation)
    scene = dataclasses.replace(scene, lights=Lights(points=(PointLight(),) * lights))
    program = program_for(gl_context, scene)
    expected = ("in_position", "in_normal", "in_face_center") if model == "flat" else ("in_position", "in_normal")
    # Without lights I = Ia * Ka: the compiler drops the unread normals and centres.
    assert program.attributes == (expected if lights else ("in_position",))
    assert {"u_model", "u_view_projection", "u_Ia", "u_Ka"} <= program.uniforms
    assert ("u_light_position" in program.uniforms) == ("u_normal_matrix" in program.uniforms) == (lights > 0)


def test_defines_follow_the_version_line_then_line_restores_numbering():
    source = expand(package_file("gouraud.frag"), scene_defines(_scene(specular="blinn", interpolation="screen")))
    lines = source.text.splitlines()
    assert lines[:5] == ["#version 330 core", "#define NUM_LIGHTS 1", "#define INTERP noperspective",
                         "#define SPECULAR_BLINN 1", "#line 2 0"]
    assert lines[5:] == package_file("gouraud.frag").lines[1:]


def test_the_renderers_defines_are_documented_in_one_list_and_it_is_the_codes():
    """gpu/programs.py's docstring lists every define the renderer sets, and only those
    (cpu_ref.scene.BUILTIN_DEFINES): the other places that mention them point there."""
    from phongref.cpu_ref.scene import BUILTIN_DEFINES
    from phongref.gpu import programs

    block = programs.__doc__.split("Defines, set from the scene", 1)[1].split("\n\n``#include", 1)[0]
    assert set(re.findall(r"^- ``([A-Z_]+)``", block, re.M)) == set(BUILTIN_DEFINES)


def test_include_is_wrapped_in_line_directives_naming_the_file():
    source = expand(package_file("phong.frag"), scene_defines(_scene()))
    lines = source.text.splitlines()
    opened = lines.index(f"#line {LINE_BLOCK + 1} 1")
    closed = opened + 1 + len(LIGHTING.splitlines())
    assert lines[opened + 1:closed] == LIGHTING.splitlines()
    include_line = next(i for i, t in enumerate(package_file("phong.frag").lines) if t.startswith("#include")) + 1
    assert lines[closed] == f"#line {include_line + 1} 0"
    assert [f.path for f in source.files] == [package_file("phong.frag").path, package_file("lighting.glsl").path]


def test_error_on_line_7_of_a_user_frag_names_the_file_and_quotes_the_line(gl_context, tmp_path):
    message = _error(gl_context, tmp_path, FRAG_ERROR_ON_LINE_7)
    line_7 = FRAG_ERROR_ON_LINE_7.splitlines()[6].strip()
    assert message == f"{tmp_path / 'user.frag'}:7: error: `undeclared_term' undeclared: {line_7}"


def test_error_inside_an_included_file_is_reported_against_that_file(gl_context, tmp_path):
    # An undeclared name inside an expression: Mesa reports it with source
    # string 0 whatever #line said, so the file comes from the line block.
    broken = LIGHTING.replace("vec3 I = u_Ia * u_Ka;", "vec3 I = u_Ia * u_Ka + missing_term;")
    assert broken != LIGHTING
    message = _error(gl_context, tmp_path, USER_PHONG_FRAG, **{"lighting.glsl": broken})
    line = 1 + next(i for i, t in enumerate(broken.splitlines()) if "missing_term" in t)
    assert message.startswith(f"{tmp_path / 'lighting.glsl'}:{line}: error: `missing_term' undeclared: ")
    assert message.endswith("vec3 I = u_Ia * u_Ka + missing_term;  // ambient term (eq. 1.4)")


def test_error_inside_the_packaged_lighting_glsl_is_reported_against_it(gl_context, tmp_path):
    # The user's macro breaks the packaged file's first call of normalize().
    frag = USER_PHONG_FRAG.replace("#include", "#define normalize no_such_function\n#include")
    message = _error(gl_context, tmp_path, frag)
    line = 1 + next(i for i, t in enumerate(LIGHTING.splitlines()) if "normalize(" in t and not t.strip().startswith("//"))
    path = package_file("lighting.glsl").path
    assert message == (f"{path}:{line}: error: no function with name 'no_such_function': "
                       f"{LIGHTING.splitlines()[line - 1].strip()}")


def test_syntax_error_in_a_user_vert_is_reported_against_it(gl_context, tmp_path):
    vert = tmp_path / "user.vert"
    vert.write_text("#version 330 core\nuniform mat4 u_view_projection;\nin vec3 in_position\n"
                    "void main() { gl_Position = u_view_projection * vec4(in_position, 1.0); }\n")
    with pytest.raises(InputError, match=re.escape(f"{vert}:4: error: syntax error")):
        program_for(gl_context, _scene(), vert=vert)


def test_a_varying_of_another_type_is_one_line_naming_both_files_and_lines(gl_context, tmp_path):
    # phong.vert writes vec3 v_normal; this reads it as a vec2 (the linker refuses it too, less precisely).
    message = _error(gl_context, tmp_path, "#version 330 core\nsmooth in vec2 v_normal;\nout vec4 frag_color;\n"
                                           "void main() { frag_color = vec4(v_normal, 0.0, 1.0); }\n")
    assert message == (f"{tmp_path / 'user.frag'}:2: error: fragment input smooth vec2 v_normal does not match the "
                       f"vertex output smooth vec3 v_normal at {package_file('phong.vert').path}:12")


def test_link_error_is_one_line_naming_both_files(gl_context, tmp_path):
    # Each stage compiles; the program has no fragment main.
    message = _error(gl_context, tmp_path, "#version 330 core\nout vec4 frag_color;\n"
                                           "void shade() { frag_color = vec4(1.0); }\n")
    assert message.startswith(f"{package_file('phong.vert').path}, {tmp_path / 'user.frag'}: link error: ")


def test_uniform_outside_the_interface_and_not_given_is_refused(gl_context, tmp_path):
    message = _error(gl_context, tmp_path, "#version 330 core\nuniform float u_gamma;\nout vec4 frag_color;\n"
                                           "void main() { frag_color = vec4(u_gamma); }\n")
    assert message == (f"{tmp_path / 'user.frag'}:2: error: uniform float u_gamma is not given; set it in the "
                       "scene's [uniforms] or with -u u_gamma=VALUE")


@pytest.mark.parametrize("declaration, expected", [
    ("uniform float u_Ka;", "uniform u_Ka has 1 component; the renderer sets vec3 u_Ka (R, G, B)"),
    ("uniform float u_light_ip[NUM_LIGHTS];", "uniform u_light_ip has 1 component; the renderer sets vec3 u_light_ip (R, G, B)"),
])
def test_a_monochrome_colour_uniform_is_refused_naming_the_type_the_renderer_sets(gl_context, tmp_path, declaration,
                                                                                expected):
    # Shaders written for the monochrome interface declared the colours as floats.
    name = declaration.split()[2].split("[")[0].rstrip(";")
    message = _error(gl_context, tmp_path, f"#version 330 core\n{declaration}\nout vec4 frag_color;\n"
                                           f"void main() {{ frag_color = vec4({name}{'[0]' if '[' in declaration else ''}); }}\n")
    assert message.endswith(expected) and "\n" not in message


def test_attribute_outside_the_interface_is_refused(gl_context, tmp_path):
    vert = tmp_path / "user.vert"
    vert.write_text("#version 330 core\nin vec2 in_uv;\nvoid main() { gl_Position = vec4(in_uv, 0.0, 1.0); }\n")
    frag = tmp_path / "user.frag"
    frag.write_text("#version 330 core\nout vec4 frag_color;\nvoid main() { frag_color = vec4(1.0); }\n")
    with pytest.raises(InputError, match="unknown attribute in_uv"):
        program_for(gl_context, _scene(), vert=vert, frag=frag)


def test_missing_include_names_the_including_line(gl_context, tmp_path):
    message = _error(gl_context, tmp_path, USER_PHONG_FRAG.replace("lighting.glsl", "nowhere.glsl"))
    assert message.startswith(f"{tmp_path / 'user.frag'}:2: error: cannot find #include \"nowhere.glsl\"")


def test_file_including_itself_is_refused(gl_context, tmp_path):
    message = _error(gl_context, tmp_path, '#version 330 core\n#include "loop.glsl"\n',
                     **{"loop.glsl": '// includes itself\n#include "loop.glsl"\n'})
    assert message == f"{tmp_path / 'loop.glsl'}:2: error: #include \"loop.glsl\" includes itself"


def test_shader_without_version_line_is_refused(gl_context, tmp_path):
    message = _error(gl_context, tmp_path, USER_PHONG_FRAG.replace("#version 330 core\n", ""))
    assert message == f"{tmp_path / 'user.frag'}:1: error: no #version line; shaders start with #version 330 core"


def test_unreadable_user_file_is_an_input_error(gl_context, tmp_path):
    with pytest.raises(InputError, match=re.escape(f"{tmp_path / 'absent.frag'}: cannot read shader file")):
        program_for(gl_context, _scene(), frag=tmp_path / "absent.frag")


def test_programs_are_cached_by_file_contents_and_defines(gl_context, tmp_path):
    frag = tmp_path / "user.frag"
    frag.write_text(USER_PHONG_FRAG)
    first = program_for(gl_context, _scene(), frag=frag)
    assert program_for(gl_context, _scene(), frag=frag) is first
    assert program_for(gl_context, _scene(specular="blinn"), frag=frag) is not first
    frag.write_text(USER_PHONG_FRAG.replace("vec4(I, 1.0)", "vec4(I, 1.0) * 1.0"))
    assert program_for(gl_context, _scene(), frag=frag) is not first


def test_compile_program_takes_files_and_defines_directly(gl_context, tmp_path):
    frag = tmp_path / "user.frag"
    frag.write_text(USER_PHONG_FRAG)
    defines = scene_defines(_scene())
    program = compile_program(gl_context, package_file("phong.vert"), user_file(frag), defines)
    assert program is program_for(gl_context, _scene(), frag=frag)
