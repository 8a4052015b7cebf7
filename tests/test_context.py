"""Headless contexts: both backends reach llvmpipe, render exactly, and fail with one-line fixes."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phongref.runtime.errors import InputError
from phongref.gpu import context
from phongref.gpu.context import (
    BACKENDS,
    KNOWN_FAILURES,
    context_info,
    create_context,
    doctor,
    get_context,
    translate_error,
)

ROOT = Path(__file__).resolve().parents[1]

VERTEX_SHADER = """#version 330 core
in vec2 in_position;
void main() { gl_Position = vec4(in_position, 0.0, 1.0); }
"""
FRAGMENT_SHADER = """#version 330 core
uniform vec4 colour;
out vec4 frag_colour;
void main() { frag_colour = colour; }
"""
# Covers the whole [-1, 1] square, with no edge through a pixel centre.
FULL_SCREEN_TRIANGLE = [(-1.0, -1.0), (3.0, -1.0), (-1.0, 3.0)]
# Hypotenuse x + y = 0.2 in NDC, i.e. X + Y = 4.4 in 4x4 window coordinates:
# pixel (x, y) has its centre at (x + 0.5, y + 0.5) and is covered iff x + y <= 3.
LOWER_LEFT_TRIANGLE = [(-1.0, -1.0), (1.2, -1.0), (-1.0, 1.2)]


def render_constant(ctx, triangle, colour, size=(4, 4)):
    """Draw one triangle of a constant colour into a cleared RGBA32F framebuffer.

    Returns
    -------
    (height, width, 4) float32
        Rows bottom-first, as GL reads them.
    """
    with ctx:
        assert ctx.error == "GL_NO_ERROR"
        program = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        program["colour"] = colour
        vertices = ctx.buffer(np.array(triangle, dtype="f4"))
        vao = ctx.vertex_array(program, vertices, "in_position")
        fbo = ctx.framebuffer(color_attachments=[ctx.texture(size, 4, dtype="f4")])
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        vao.render()
        pixels = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype="f4")
        assert ctx.error == "GL_NO_ERROR"
    # The objects are left to the context: releasing the bound framebuffer makes
    # moderngl rebind its deleted name on the next ctx.framebuffer() call
    # (GL_INVALID_OPERATION).
    return pixels.reshape(size[1], size[0], 4)


def clear_new_framebuffer(ctx, value):
    """A new 2x2 RGBA32F framebuffer in ``ctx``, cleared to (value, 0, 0, 0)."""
    with ctx:
        fbo = ctx.framebuffer(color_attachments=[ctx.texture((2, 2), 4, dtype="f4")])
        fbo.use()
        fbo.clear(value, 0.0, 0.0, 0.0)
    return fbo


def run_in_fresh_process(backend, **env):
    """create_context(backend) in a new interpreter: EGL and glvnd state is per process.

    Returns "ok <backend>" or "InputError <message>".
    """
    code = (
        "import sys\n"
        "from phongref.runtime.errors import InputError\n"
        "from phongref.gpu.context import create_context\n"
        "try:\n"
        "    print('ok', create_context(sys.argv[1]).extra)\n"
        "except InputError as error:\n"
        "    print('InputError', error)\n"
    )
    clean = {k: v for k, v in os.environ.items() if not k.startswith("PHONGREF_")}
    result = subprocess.run(
        [sys.executable, "-P", "-c", code, backend],
        cwd=ROOT,
        env={**clean, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


@pytest.fixture(params=BACKENDS)
def ctx(request):
    return get_context(request.param)


def test_context_is_llvmpipe_with_core_profile_3_3_or_newer(ctx):
    info = context_info(ctx)
    assert "llvmpipe" in info["GL_RENDERER"]
    assert "Core Profile" in info["GL_VERSION"]
    assert ctx.info["GL_CONTEXT_PROFILE_MASK"] == 1  # GL_CONTEXT_CORE_PROFILE_BIT
    assert ctx.version_code >= 330


def test_context_info_reports_backend_and_limits(ctx):
    info = context_info(ctx)
    assert set(info) == {
        "backend", "GL_RENDERER", "GL_VERSION", "GL_VENDOR",
        "subpixel_bits", "max_renderbuffer_size", "max_texture_size",
        "max_vertex_uniform_components", "max_fragment_uniform_components", "max_lights",
    }  # fmt: skip
    assert info["max_fragment_uniform_components"] >= 1024  # the GL 3.3 minimum
    assert set(info["max_lights"]) == {"phong", "gouraud", "flat"} and min(info["max_lights"].values()) > 100
    assert info["backend"] == ctx.extra
    assert info["subpixel_bits"] >= 4  # the GL 3.3 minimum
    assert info["max_renderbuffer_size"] >= 1024  # the GL 3.3 minimum
    assert info["max_texture_size"] >= 1024


def test_full_screen_triangle_reads_back_its_constant_colour_exactly(ctx):
    pixels = render_constant(ctx, FULL_SCREEN_TRIANGLE, (0.25, 0.25, 0.25, 0.25))
    np.testing.assert_array_equal(pixels, np.full((4, 4, 4), 0.25, dtype="f4"))


def test_float_framebuffer_keeps_values_above_one(ctx):
    pixels = render_constant(ctx, FULL_SCREEN_TRIANGLE, (2.5, -1.0, 0.0, 1.0))
    np.testing.assert_array_equal(pixels, np.broadcast_to(np.array([2.5, -1.0, 0.0, 1.0], "f4"), (4, 4, 4)))


def test_triangle_covers_exactly_the_pixel_centres_inside_it(ctx):
    pixels = render_constant(ctx, LOWER_LEFT_TRIANGLE, (1.0, 1.0, 1.0, 1.0))
    y, x = np.mgrid[0:4, 0:4]
    np.testing.assert_array_equal(pixels[..., 0], (x + y <= 3).astype("f4"))


def test_new_context_is_current_and_usable_without_with():
    for backend in BACKENDS:
        ctx = create_context(backend)
        try:
            assert ctx.extra == backend
            fbo = ctx.framebuffer(color_attachments=[ctx.texture((2, 2), 4, dtype="f4")])
            fbo.use()
            fbo.clear(0.5, 0.0, 0.0, 0.0)
            assert np.frombuffer(fbo.read(components=4, dtype="f4"), "f4")[0] == 0.5
            assert ctx.error == "GL_NO_ERROR"
        finally:
            ctx.release()


def test_with_ctx_selects_the_context_when_both_backends_live_in_one_process():
    # Fresh contexts number their objects from 1, so each holds a framebuffer of
    # the same name: a call reaching the wrong context reads the other's value.
    egl = create_context("egl")
    egl_fbo = clear_new_framebuffer(egl, 0.125)
    osmesa = create_context("osmesa")  # now OSMesa owns Mesa's dispatch; EGL thinks it is current
    osmesa_fbo = clear_new_framebuffer(osmesa, 0.875)
    assert egl_fbo.glo == osmesa_fbo.glo
    try:
        for ctx, fbo, value in [(egl, egl_fbo, 0.125), (osmesa, osmesa_fbo, 0.875)] * 2:
            with ctx:
                assert np.frombuffer(fbo.read(components=4, dtype="f4"), "f4")[0] == value
                assert ctx.error == "GL_NO_ERROR"
    finally:
        osmesa.release()
        egl.release()


def test_get_context_returns_the_same_context_every_time(monkeypatch):
    monkeypatch.delenv(context.BACKEND_ENV, raising=False)
    assert get_context("osmesa") is get_context("osmesa")
    assert get_context("egl") is get_context("egl")
    assert get_context() is get_context("auto") is get_context("egl")  # EGL works here
    monkeypatch.setenv(context.BACKEND_ENV, "osmesa")
    assert get_context() is get_context("osmesa")


def test_invalid_backend_variable_names_itself_and_the_valid_values(monkeypatch):
    monkeypatch.setenv(context.BACKEND_ENV, "vulkan")
    with pytest.raises(InputError) as caught:
        get_context()
    message = str(caught.value)
    assert "PHONGREF_GL" in message and "'vulkan'" in message
    assert all(name in message for name in ("auto", "egl", "osmesa"))
    assert "\n" not in message


def test_unknown_backend_argument_is_an_input_error():
    with pytest.raises(InputError, match="unknown GL backend 'gles'"):
        create_context("gles")


def test_missing_osmesa_library_says_to_install_libosmesa6(monkeypatch, tmp_path):
    missing = tmp_path / "libOSMesa.so.8"
    monkeypatch.setenv(context.OSMESA_LIBRARY_ENV, str(missing))
    with pytest.raises(InputError) as caught:
        create_context("osmesa")
    message = str(caught.value)
    assert message.startswith(f"OSMesa: {missing} not found")
    assert "libosmesa6" in message and "--gl egl" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "env, expected",
    [
        ({"GLCONTEXT_LINUX_LIBEGL": "/nonexistent/libEGL.so.1"}, "libegl1"),
        ({"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/50_mesa.json"}, "__EGL_VENDOR_LIBRARY_FILENAMES="),
        ({"LIBGL_DRIVERS_PATH": "/nonexistent"}, "libgl1-mesa-dri"),
    ],
    ids=["no_libegl", "no_vendor_file", "no_dri_driver"],
)
def test_broken_egl_fails_with_one_line_cause_and_fix(env, expected):
    outcome = run_in_fresh_process("egl", **env)
    assert outcome.startswith("InputError EGL: ")
    assert expected in outcome and "--gl osmesa" in outcome
    assert "\n" not in outcome


def test_auto_falls_back_to_osmesa_when_egl_is_broken():
    outcome = run_in_fresh_process("auto", __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/50_mesa.json")
    assert outcome == "ok osmesa"


@pytest.mark.parametrize("failure", KNOWN_FAILURES, ids=lambda f: f.message)
def test_each_known_failure_message_is_translated_to_its_fix(failure):
    error = translate_error(failure.backend, Exception(failure.message))
    assert str(error) == f"{context.LABELS[failure.backend]}: {failure.message}: {failure.cause}; {failure.fix}"


def test_unrecognized_failure_points_at_doctor():
    message = str(translate_error("egl", Exception("eglCreateContext failed (0x3009)")))
    assert message.startswith("EGL: eglCreateContext failed (0x3009): unrecognized failure")
    assert "phongref doctor" in message


def test_doctor_lists_both_backends_working_and_every_known_failure():
    lines, ok = doctor(catalogue=True)
    assert ok
    report = "\n".join(lines)
    for backend in BACKENDS:
        (line,) = [line for line in lines if line.startswith(f"  {backend}: ")]
        assert line.startswith(f"  {backend}: ok: llvmpipe")
        assert "sub-pixel bits" in line and "max renderbuffer" in line
    for failure in KNOWN_FAILURES:
        assert failure.message in report and failure.fix in report
    for symptom in ("libEGL", "__EGL_VENDOR_LIBRARY_FILENAMES", "0x3001", "XOpenDisplay", "libosmesa6"):
        assert symptom in report
