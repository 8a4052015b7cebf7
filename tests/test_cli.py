"""The command line: rendering, and every kind of bad input refused cleanly."""

import subprocess
import sys

import numpy as np
import pytest

from phongref.cpu_ref.output import read_image
from phongref.cli import main
from tolerances import GPU_AGREEMENT_TOL

CUBE_OBJ = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n" \
    "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_render_writes_the_contract_channels(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[image]\nwidth = 40\nheight = 30\n[shading]\nmodel = "gouraud"\n')
    code, _, err = run(capsys, "render", scene, "--backend", "cpu", "-o", tmp_path / "o.exr")
    assert code == 0 and err == ""
    pixels, channels = read_image(tmp_path / "o.exr")
    assert channels == ("R", "G", "B", "A", "Z") and pixels.shape == (30, 40, 5)
    covered = pixels[..., 3] == 1
    assert covered.any() and not covered.all()
    assert np.all(pixels[~covered][:, :3] == 0) and np.all(pixels[~covered][:, 4] == 1)
    assert np.array_equal(pixels[..., 0], pixels[..., 1])


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_render_writes_real_r_g_b_for_a_colour_scene(backend, tmp_path, capsys):
    # Ambient only, so every covered pixel is Ia * Ka per channel exactly: (0.5, 0.2, 0.05) in float32.
    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 32\nheight = 32\n[material]\nka = [1.0, 0.4, 0.1]\n"
                     "[lights]\nia = [0.5, 0.5, 0.5]\npoints = []\n")
    code, _, err = run(capsys, "render", scene, "--backend", backend, "-o", tmp_path / "o.exr")
    assert code == 0, err
    pixels, channels = read_image(tmp_path / "o.exr")
    covered = pixels[..., 3] == 1
    assert covered.any()
    expected = np.float32(0.5) * np.array([1.0, 0.4, 0.1], np.float32)
    assert np.all(pixels[covered][:, :3] == expected)
    png_path = tmp_path / "o.png"
    assert run(capsys, "render", scene, "--backend", backend, "-o", png_path)[0] == 0
    png, _ = read_image(png_path)
    assert np.all(np.rint(png[covered][:, :3] * 255) == np.rint(expected * 255))


def test_png_is_clamped_and_rounded_half_to_even(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 32\nheight = 32\n[lights]\nia = 5.0\n")
    assert run(capsys, "render", scene, "-o", tmp_path / "o.png")[0] == 0
    assert run(capsys, "render", scene, "-o", tmp_path / "o.exr")[0] == 0
    png, _ = read_image(tmp_path / "o.png")
    exr, _ = read_image(tmp_path / "o.exr")
    expected = np.rint(np.clip(exr[..., :4], 0, 1) * 255)
    assert np.array_equal(np.rint(png * 255), expected)
    assert png[..., 0].max() == 1.0  # ia = 5 saturates


def test_overrides_on_the_command_line_win_over_the_scene(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[shading]\nmodel = "phong"\n')
    run(capsys, "render", scene, "-o", tmp_path / "a.exr", "--size", "24x16", "--shading", "flat")
    pixels, _ = read_image(tmp_path / "a.exr")
    assert pixels.shape[:2] == (16, 24)
    covered = pixels[..., 3] == 1
    assert len(np.unique(pixels[covered][:, 0])) <= 12  # flat: one value per visible face


BAD_SCENES = {
    "syntax error": ("[image\nwidth = 3", "TOML syntax error"),
    "unknown key": ("[image]\nwidht = 3", "[image]: unknown key 'widht'; did you mean 'width'?"),
    "wrong type": ('[material]\nka = "high"', "[material] ka: expected a number or an array [r, g, b], got string 'high'"),
    "non-finite number": ("[material]\nks = inf", "[material] ks: expected a finite number, got inf"),
    "zero size": ("[image]\nwidth = 0", "[image] width: expected 1 to 8192 pixels, got 0"),
    "negative size": ("[image]\nheight = -2", "[image] height: expected 1 to 8192 pixels, got -2"),
    "vup parallel to vpn": ("[camera]\nvup = [0, 0, -3]", "[camera] vup: is parallel to vpn"),
    "fov outside (0, 180)": ("[camera]\nfov = 0", "[camera] fov: expected degrees in (0, 180), got 0.0"),
    "missing obj": ('[model]\nmesh = "nowhere.obj"', "bad.toml: [model] mesh: ", "nowhere.obj: cannot read mesh"),
    "malformed obj": ('[model]\nmesh = "m.obj"', "bad.toml: [model] mesh: ", "m.obj:2:", "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n"),
    "face index out of range": ('[model]\nmesh = "m.obj"', "m.obj:4: face index 9 out of range", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
    "degenerate face": ('[model]\nmesh = "m.obj"', "m.obj:4: face has zero area", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
    "misspelt built-in mesh": ('[model]\nmesh = "dodecahedrn"', "bad.toml: [model] mesh: 'dodecahedrn' is not a built-in "
                               "mesh (cube, dodecahedron, icosphere:N (N = 0..8)) nor an .obj path; did you mean 'dodecahedron'?"),
    "icosphere level out of range": ('[[models]]\nmesh = "cube"\n[[models]]\nmesh = "icosphere:12"',
                                     "bad.toml: [models[1]] mesh: 'icosphere:12': write icosphere:N with N an integer in 0..8"),
    "missing obj of a second model": ('[[models]]\n[[models]]\nmesh = "nowhere.obj"', "bad.toml: [models[1]] mesh: ",
                                      "nowhere.obj: cannot read mesh"),
    "malformed smoothing group": ('[[models]]\nmesh = "m.obj"', "bad.toml: [models[0]] mesh: ", "m.obj:4: s: 'on' is not a group",
                                  "v 0 0 0\nv 1 0 0\nv 0 1 0\ns on\nf 1 2 3\n"),
    "model and models": ('[model]\n[[models]]', "bad.toml: [model] and [[models]]: give one model as [model] or several "
                         "as [[models]], not both"),
    "models not an array": ('[models]\nmesh = "cube"', "bad.toml: [[models]]: expected an array of tables"),
    "wrong type in models": ('[[models]]\n[[models]]\nrotate = [0, 1]', "bad.toml: [models[1]] rotate: expected an array of 3 numbers, got array of 2"),
    "unknown key in models": ('[[models]]\nmseh = "cube"', "bad.toml: [models[0]]: unknown key 'mseh'; did you mean 'mesh'?"),
    "bad normals": ('[model]\nnormals = "smooth"', "bad.toml: [model] normals: expected 'averaged' or 'face', or a crease "
                    "angle in degrees (0 to 180), got string 'smooth'"),
    "crease angle out of range": ('[[models]]\nnormals = -5', "bad.toml: [models[0]] normals: expected 'averaged' or 'face', "
                                  "or a crease angle in degrees (0 to 180), got -5"),
    "unknown key in a model's material": ('[[models]]\n[models.material]\nkdd = 1',
                                          "bad.toml: [models[0].material]: unknown key 'kdd'; did you mean 'kd'?"),
    "wrong type in a model's material": ('[[models]]\nmaterial = 0.5', "bad.toml: [models[0].material]: expected a table"),
}

# Colours: a scalar or [r, g, b] of finite numbers >= 0.
BAD_COLOURS = {
    "triple of two": ("[material]\nkd = [0.5, 0.5]",
                      "[material] kd: expected a number or an array [r, g, b] of 3 numbers, got array of 2"),
    "triple of four": ("[lights]\nia = [1, 1, 1, 1]",
                       "[lights] ia: expected a number or an array [r, g, b] of 3 numbers, got array of 4"),
    "negative component": ("[lights]\nia = [0.1, -0.2, 0.3]",
                           "[lights] ia: expected an intensity >= 0 in each of r, g, b, got -0.2 for g"),
    "non-finite component": ("[material]\nks = [0.1, 0.2, nan]",
                             "[material] ks: expected [r, g, b] of finite numbers, got nan for b"),
    "non-number component": ('[lights]\npoints = [{ position = [0, 0, 5], ip = [1, "red", 1] }]',
                             "[lights.points[0]] ip: expected [r, g, b] of numbers, got string 'red' for g"),
    "negative scalar": ("[material]\nka = -0.1", "[material] ka: expected a coefficient >= 0, got -0.1"),
}
BAD_SCENES.update({f"colour {name}": case for name, case in BAD_COLOURS.items()})


@pytest.mark.parametrize("case", sorted(BAD_COLOURS))
def test_check_refuses_a_bad_colour_with_exit_2_naming_file_and_key(case, tmp_path, capsys):
    scene_text, expected = BAD_COLOURS[case]
    scene = tmp_path / "bad_colour.toml"
    scene.write_text(scene_text)
    code, out, err = run(capsys, "check", scene, "--json")
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert f"{scene}: {expected}" in err


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
@pytest.mark.parametrize("ext", ["exr", "png"])
def test_bad_input_gets_one_line_exit_2_and_no_output(case, ext, tmp_path, capsys):
    scene_text, *expected = BAD_SCENES[case]
    obj = [e for e in expected if e.startswith("v ")]
    scene = tmp_path / "bad.toml"
    scene.write_text(scene_text)
    if obj:
        (tmp_path / "m.obj").write_text(obj[0])
    output = tmp_path / f"out.{ext}"
    code, out, err = run(capsys, "render", scene, "--backend", "cpu", "-o", output)
    assert code == 2
    assert err.count("\n") == 1 and all(e in err for e in expected if e not in obj), err
    assert "Traceback" not in err and out == ""
    assert list(tmp_path.glob("*out*")) == []


def test_bad_options_get_one_line_and_exit_2(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text("")
    for argv, expected in [
        (["render", scene, "-o", tmp_path / "o.jpg"], "output must end in .exr or .png"),
        (["render", scene, "-o", tmp_path / "missing" / "o.exr"], "does not exist"),
        (["render", scene, "-o", tmp_path / "o.exr", "--size", "10by10"], "--size: expected WIDTHxHEIGHT"),
        (["render", scene, "-o", tmp_path / "o.exr", "--shading", "toon"], "invalid choice: 'toon'"),
        (["render", tmp_path / "none.toml", "-o", tmp_path / "o.exr"], "cannot read scene file"),
        (["bogus"], "invalid choice: 'bogus'"),
    ]:
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.count("\n") == 1 and expected in err, (argv, err)
        assert err.startswith("phongref") and "phongref: phongref" not in err, err
    assert list(tmp_path.glob("o.*")) == []


@pytest.mark.parametrize("argv, prefix", [
    (["bogus"], "phongref: argument command: invalid choice: 'bogus'"),
    (["render"], "phongref render: the following arguments are required"),
    (["check", "s.toml", "--jobs", "many"], "phongref check: argument --jobs: invalid int value"),
])
def test_argparse_errors_name_the_command_once(argv, prefix, capsys):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.startswith(prefix) and err.count("\n") == 1, err


def test_version_prints_the_package_version(capsys):
    import phongref

    code, out, err = run(capsys, "--version")
    assert code == 0 and out == f"phongref {phongref.__version__}\n" and err == ""
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"phongref {phongref.__version__}"


def test_debug_shows_the_traceback(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text("[image]\nwidth = 0")
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "--debug", "render", str(scene), "-o", str(tmp_path / "o.exr")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "InputError" in proc.stderr


def test_a_failed_write_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    import OpenImageIO as oiio

    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 16\nheight = 16\n")
    original = oiio.ImageOutput.create

    class Failing:
        def __init__(self, real):
            self.real = real

        def open(self, *args):
            return self.real.open(*args)

        def write_image(self, pixels):
            return False

        def geterror(self):
            return "disk full"

        def close(self):
            self.real.close()

    monkeypatch.setattr(oiio.ImageOutput, "create", staticmethod(lambda name: Failing(original(name))))
    code, _, err = run(capsys, "render", scene, "-o", tmp_path / "o.exr")
    assert code == 2 and "cannot write image: disk full" in err
    assert list(tmp_path.iterdir()) == [scene]


def test_doctor_reports_both_backends_and_no_failure_catalogue_when_both_work(capsys):
    code, out, err = run(capsys, "doctor")
    assert code == 0, err
    assert "egl" in out.lower() and "osmesa" in out.lower() and "llvmpipe" in out
    assert "Known failures" not in out and "libosmesa6" not in out
    code, out, _ = run(capsys, "doctor", "--known-failures")
    assert code == 0 and "Known failures" in out and "libosmesa6" in out


def test_doctor_lists_the_known_failures_when_a_backend_fails(tmp_path):
    import os

    env = {**os.environ, "PHONGREF_OSMESA_LIBRARY": str(tmp_path / "libOSMesa.so.8")}
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "doctor"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr  # EGL still works
    assert "osmesa: FAILED" in proc.stdout and "Known failures" in proc.stdout and "libosmesa6" in proc.stdout


def test_gpu_render_writes_the_same_channels_as_cpu(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text("[image]\nwidth = 48\nheight = 40\n")
    for backend in ("cpu", "gpu"):
        assert run(capsys, "render", scene, "--backend", backend, "-o", tmp_path / f"{backend}.exr")[0] == 0
    cpu, channels = read_image(tmp_path / "cpu.exr")
    gpu, gpu_channels = read_image(tmp_path / "gpu.exr")
    assert channels == gpu_channels and cpu.shape == gpu.shape
    assert np.array_equal(cpu[..., 3], gpu[..., 3])
    assert np.abs(cpu[..., 0] - gpu[..., 0]).max() < GPU_AGREEMENT_TOL
