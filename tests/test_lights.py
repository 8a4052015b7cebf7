"""Many lights: the count a program takes comes from the context's uniform limits,
checked before compiling."""

import json
import math

import pytest

import phongref
from phongref.cli import main
from phongref.runtime.errors import InputError
from phongref.gpu import context, programs
from tolerances import GPU_AGREEMENT_TOL

# The built-in programs' uniforms besides the per-light arrays, in float components:
# u_eye, u_Ia, u_Ka, u_Kd, u_Ks (vec3) and u_n (float) where the equation runs, plus
# u_model, u_view_projection (mat4) and u_normal_matrix (mat3) when that is the vertex stage.
FIXED = {"phong": ("fragment", 16), "gouraud": ("vertex", 16 + 41), "flat": ("vertex", 16 + 41)}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def scene_text(lights: int, model: str = "phong", size: int = 32) -> str:
    """The dodecahedron lit by ``lights`` point lights on a ring in front of it, Ip = 1 / lights each."""
    points = ", ".join(
        f"{{ position = [{2 * math.cos(2 * math.pi * i / lights):.6f}, {2 * math.sin(2 * math.pi * i / lights):.6f}, "
        f"{2 + 0.3 * (i % 7):.1f}], ip = {1 / lights:.9g} }}" for i in range(lights))
    return (f"[image]\nwidth = {size}\nheight = {size}\n[shading]\nmodel = \"{model}\"\n"
            f"[lights]\npoints = [{points}]\n")


def _limit(model: str) -> int:
    stage, fixed = FIXED[model]
    limit = context.get_context().info[programs.STAGE_LIMITS[stage]]
    return (limit - fixed) // 6


@pytest.mark.parametrize("model", sorted(FIXED))
def test_the_light_limit_comes_from_the_context_and_is_the_linkers(model):
    ctx = context.get_context()
    limit = _limit(model)
    scene = phongref.load_scene(scene_text(1, model))
    assert programs.max_lights(ctx, scene)[0] == limit
    assert context.context_info(ctx)["max_lights"][model] == limit
    # The count is the linker's: the program links at the limit and not one light above.
    vs, fs = programs.stage_files(scene)
    defines = lambda n: tuple((k, str(n) if k == "NUM_LIGHTS" else v) for k, v in programs.scene_defines(scene))  # noqa: E731
    programs.compile_program(ctx, vs, fs, defines(limit))
    with pytest.raises(InputError, match="Too many .* uniform"):
        programs.compile_program(ctx, vs, fs, defines(limit + 1))


@pytest.mark.parametrize("model", ["phong", "gouraud"])
def test_a_scene_at_the_limit_renders_and_agrees(model, tmp_path, capsys):
    path = tmp_path / "many.toml"
    path.write_text(scene_text(_limit(model), model))
    code, out, err = run(capsys, "check", path, "--json")
    case = json.loads(out)["cases"][0]
    assert code == 0, out
    assert case["covered"] > 100 and case["nfail"] == 0 and case["max_abs"] < GPU_AGREEMENT_TOL


@pytest.mark.parametrize("lights", [None, 4096])
def test_a_scene_above_the_limit_is_refused_before_compiling(lights, tmp_path, capsys, monkeypatch):
    limit = _limit("phong")
    lights = lights or limit + 1
    path = tmp_path / "too_many.toml"
    path.write_text(scene_text(lights))
    compiled = []
    monkeypatch.setattr(programs, "compile_program", lambda *a, **k: compiled.append(a))
    report, junit, out_exr = tmp_path / "report", tmp_path / "out.xml", tmp_path / "out.exr"
    code, out, err = run(capsys, "check", path, "--json", "--report", report, "--junit-xml", junit)
    expected = (f"{path}: {lights} lights, more than the {limit} the phong program takes here "
                f"(GL_MAX_FRAGMENT_UNIFORM_COMPONENTS = {limit * 6 + 16}: 6 per light, 16 for the other uniforms)")
    assert code == 2 and out == "" and err == f"phongref: {expected}\n", err
    code, out, err = run(capsys, "render", path, "--backend", "gpu", "-o", out_exr)
    assert code == 2 and expected in err and err.count("\n") == 1
    assert not compiled and not report.exists() and not junit.exists() and not out_exr.exists()
    # The CPU reference has no such limit.
    assert phongref.render(phongref.load_scene(path.read_text()), "cpu").frame.covered.any()


def test_doctor_shows_the_light_limit(capsys):
    code, out, err = run(capsys, "doctor")
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("  egl: ok"))
    assert f"max lights phong {_limit('phong')}, gouraud {_limit('gouraud')}, flat {_limit('flat')}" in line
    assert "uniform components vertex" in line
