"""Hostile and broken input: never a hang, never a traceback; one line on stderr and exit 2.

Each refusal has a neighbour that must still work, so the limits refuse
only what they are meant to.
"""

import errno
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phongref import api
from phongref.cli import main
from phongref.runtime import limits
from phongref.runtime.errors import InputError
from phongref.cpu_ref.obj import read_obj
from phongref.cpu_ref.scene import Scene
from phongref.cpu_ref.scene_file import load_scene
from test_jit_cache import read_only


TRIANGLE_OBJ = "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n"
SMALL = "[image]\nwidth = 16\nheight = 16\n"


def refused(capsys, *argv) -> str:
    """Run the command line in this process; it must exit 2 with one line on stderr and nothing on stdout."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2, err
    assert out == "" and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def works(capsys, *argv) -> None:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 0, err


def cli_process(*argv, env=None, command=None) -> subprocess.CompletedProcess:
    """The command line in a process of its own (for what would block or needs another environment)."""
    command = command or [sys.executable, "-P", "-m", "phongref.cli"]
    return subprocess.run([*command, *map(str, argv)], capture_output=True, text=True, env=env, timeout=300)


def assert_one_line_exit_2(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.splitlines()) == 1, proc.stderr
    return proc.stderr


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SMALL)
    return path


# --- files that are not files ------------------------------------------------


def test_a_fifo_as_the_scene_is_refused_without_blocking(tmp_path, scene):
    os.mkfifo(tmp_path / "pipe.toml")
    err = assert_one_line_exit_2(cli_process("render", tmp_path / "pipe.toml", "-o", tmp_path / "o.png"))
    assert "pipe.toml: cannot read scene file: is a FIFO (named pipe), not a regular file" in err
    assert cli_process("render", scene, "-o", tmp_path / "o.png").returncode == 0


def test_a_device_as_the_scene_is_refused(capsys, tmp_path):
    err = refused(capsys, "render", "/dev/zero", "-o", tmp_path / "o.png")
    assert err == "phongref: /dev/zero: cannot read scene file: is a device, not a regular file\n"


def test_a_folder_as_the_scene_is_refused(capsys, tmp_path):
    (tmp_path / "d.toml").mkdir()
    assert "d.toml: cannot read scene file: is a folder" in refused(capsys, "render", tmp_path / "d.toml",
                                                                      "-o", tmp_path / "o.png")


def test_a_fifo_in_a_folder_given_to_check_is_refused_before_anything_renders(capsys, tmp_path, scene):
    os.mkfifo(tmp_path / "z_pipe.toml")
    err = refused(capsys, "check", tmp_path, "--size", "16x16")
    assert "z_pipe.toml: cannot read scene file: is a FIFO" in err
    (tmp_path / "z_pipe.toml").unlink()
    works(capsys, "check", tmp_path, "--size", "16x16")


def test_a_fifo_as_the_mesh_is_refused(capsys, tmp_path):
    os.mkfifo(tmp_path / "pipe.obj")
    (tmp_path / "s.toml").write_text(SMALL + '[model]\nmesh = "pipe.obj"\n')
    err = refused(capsys, "render", tmp_path / "s.toml", "-o", tmp_path / "o.png")
    assert "s.toml: [model] mesh: " in err and "pipe.obj: cannot read mesh: is a FIFO" in err
    (tmp_path / "pipe.obj").unlink()
    (tmp_path / "pipe.obj").write_text(TRIANGLE_OBJ)
    works(capsys, "render", tmp_path / "s.toml", "-o", tmp_path / "o.png")


def test_a_fifo_as_a_stored_reference_is_refused(capsys, tmp_path, scene):
    refs = tmp_path / "refs"
    refs.mkdir()
    os.mkfifo(refs / "s.phong.perspective.phong.16x16.exr")
    err = refused(capsys, "check", scene, "--references", refs)
    assert "s.phong.perspective.phong.16x16.exr: cannot read reference: is a FIFO" in err
    (refs / "s.phong.perspective.phong.16x16.exr").unlink()
    works(capsys, "check", scene, "--references", refs, "--update")
    works(capsys, "check", scene, "--references", refs)


@pytest.mark.parametrize("kind", ["scene file", "mesh"])
def test_a_file_over_its_size_limit_is_refused(tmp_path, monkeypatch, kind):
    path = tmp_path / ("s.toml" if kind == "scene file" else "m.obj")
    path.write_text(SMALL if kind == "scene file" else TRIANGLE_OBJ)
    monkeypatch.setitem(limits.MAX_FILE_BYTES, kind, path.stat().st_size)
    load = load_scene if kind == "scene file" else read_obj
    load(path)  # exactly at the limit
    path.write_text(path.read_text() + "# one line more\n")
    with pytest.raises(InputError, match=f"cannot read {kind}: larger than the {path.stat().st_size - 16} bytes"):
        load(path)


# --- nesting and overflow ------------------------------------------------------


def test_toml_nested_thousands_deep_is_one_line_and_exit_2(capsys, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert "deep.toml: TOML syntax error: arrays or tables nested too deeply" in refused(
        capsys, "render", path, "-o", tmp_path / "o.png")
    path.write_text(SMALL + "[lights]\npoints = [ { position = [0.0, 0.0, 20.0], ip = [1.0, 1.0, 1.0] } ]\n")
    works(capsys, "render", path, "-o", tmp_path / "o.png")


def test_an_integer_beyond_float64_is_refused_as_a_number(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(f"[camera]\ncop = {10 ** 400}\n")
    with pytest.raises(InputError, match=r"\[camera\] cop: expected a finite number, got an integer of 401 digits"):
        load_scene(path)
    path.write_text(f"[lights]\nia = [0, 0, {10 ** 400}]\n")  # found by tests/test_fuzz_parsers.py
    with pytest.raises(InputError, match=r"\[lights\] ia: expected \[r, g, b\] of finite numbers, got an integer "
                                         r"of 401 digits for b"):
        load_scene(path)
    path.write_text(f"[camera]\ncop = {2 ** 63 - 1}\n[lights]\nia = [0, 0, {2 ** 63}]\n")
    assert load_scene(path).camera.cop == float(2 ** 63 - 1)


@pytest.mark.parametrize("face, message", [
    (f"f 1 2 {2 ** 64 + 3}", "face index 18446744073709551619 is out of range"),
    (f"f 1 2 -{10 ** 30}", "face index -10000000000000000000000... is out of range"),  # the first 24 characters
    (f"f 1 2 3/{2 ** 80}", "face texture index 120892581961462917470617... is out of range"),
    (f"f 1 2 3//{2 ** 70}", "face normal index 1180591620717411303424 is out of range"),
])
def test_an_obj_index_beyond_64_bits_is_refused_naming_the_line(tmp_path, face, message):
    path = tmp_path / "m.obj"
    path.write_text(TRIANGLE_OBJ.replace("f 1 2 3", face))
    with pytest.raises(InputError) as info:
        read_obj(path)
    assert str(info.value).startswith(f"{path}:4: {message}")


@pytest.mark.parametrize("coordinate, message", [
    ("1e39", "v: '1e39' is beyond float32's largest value 3.403e+38"),
    ("-3.5e38", "v: '-3.5e38' is beyond float32's largest value"),
    ("1e400", "v: '1e400' is not finite"),
])
def test_an_obj_coordinate_beyond_float32_is_refused(tmp_path, coordinate, message):
    path = tmp_path / "m.obj"
    path.write_text(TRIANGLE_OBJ.replace("v 0 1 0", f"v 0 {coordinate} 0"))
    with pytest.raises(InputError, match=re.escape(f"m.obj:3: {message}")):
        read_obj(path)


def test_obj_indices_and_coordinates_inside_the_limits_load(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v -3e38 -3e38 0\nv 3e38 -3e38 0\nv 0 3.4e38 0\nvn 0 0 1\nf 1//-1 2//1 -1//1\n")
    mesh = read_obj(path)
    assert mesh.positions[2, 1] == 3.4e38 and np.array_equal(mesh.indices, [0, 1, 2])


def test_an_obj_index_overflow_is_one_line_and_exit_2_on_the_command_line(capsys, tmp_path):
    (tmp_path / "m.obj").write_text(TRIANGLE_OBJ.replace("f 1 2 3", f"f 1 2 {2 ** 64}"))
    (tmp_path / "s.toml").write_text(SMALL + '[model]\nmesh = "m.obj"\n')
    assert "m.obj:4: face index 18446744073709551616 is out of range" in refused(
        capsys, "render", tmp_path / "s.toml", "-o", tmp_path / "o.png")


# --- meshes stay in the scene's folder -----------------------------------------


def test_a_mesh_outside_the_scene_folder_needs_mesh_dir(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv(limits.MESH_PATH_ENV, raising=False)
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "m.obj").write_text(TRIANGLE_OBJ)
    (tmp_path / "scenes").mkdir()
    scene = tmp_path / "scenes" / "s.toml"
    scene.write_text(SMALL + f'[model]\nmesh = "{tmp_path / "meshes" / "m.obj"}"\n')
    err = refused(capsys, "render", scene, "-o", tmp_path / "o.png")
    assert "[model] mesh: " in err and "leads outside the scene's folder" in err
    works(capsys, "render", scene, "--mesh-dir", tmp_path / "meshes", "-o", tmp_path / "o.png")
    assert limits.MESH_PATH_ENV not in os.environ  # only for that command
    refused(capsys, "render", scene, "-o", tmp_path / "o.png")


def test_the_api_takes_mesh_dirs_and_refuses_other_folders(tmp_path, monkeypatch):
    import phongref

    monkeypatch.delenv(limits.MESH_PATH_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "m.obj").write_text(TRIANGLE_OBJ)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    doc = {"model": {"mesh": str(tmp_path / "meshes" / "m.obj")}}
    monkeypatch.chdir(elsewhere)
    with pytest.raises(InputError, match=r"<dict>: \[model\] mesh: .* leads outside the scene's folder"):
        phongref.load_scene(doc)
    with pytest.raises(InputError, match="leads outside"):
        phongref.load_scene(f"[model]\nmesh = '{tmp_path / 'meshes' / 'm.obj'}'\n")
    assert phongref.load_scene(doc, mesh_dirs=[tmp_path / "meshes"]).model.mesh.n_polygons == 1
    monkeypatch.setenv(limits.MESH_PATH_ENV, str(tmp_path / "meshes"))
    assert phongref.load_scene(doc).model.mesh.n_polygons == 1


def test_a_link_out_of_the_scene_folder_is_refused_and_no_file_content_is_shown(tmp_path, monkeypatch):
    monkeypatch.delenv(limits.MESH_PATH_ENV, raising=False)
    (tmp_path / "secret.obj").write_text("root:*:18000:0:99999:7:::\n")
    (tmp_path / "scenes").mkdir()
    os.symlink(tmp_path / "secret.obj", tmp_path / "scenes" / "m.obj")
    (tmp_path / "scenes" / "s.toml").write_text('[model]\nmesh = "m.obj"\n')
    with pytest.raises(InputError) as info:
        load_scene(tmp_path / "scenes" / "s.toml")
    assert "leads outside" in str(info.value) and "root:" not in str(info.value)


# --- image sizes and memory -----------------------------------------------------


@pytest.mark.parametrize("size", ["8193x8193", "100000x100000", "8193x1", "1x8193", "0x16"])
def test_a_size_over_the_cap_is_refused_on_the_command_line(capsys, scene, tmp_path, size):
    err = refused(capsys, "render", scene, "--size", size, "-o", tmp_path / "o.png")
    assert err.startswith(f"phongref: --size: image size {size}: ") and "expected 1 to 8192 pixels, got" in err


def test_the_same_cap_holds_for_the_api_the_fixture_and_scene_files(tmp_path, scene):
    with pytest.raises(InputError, match="image size 8193x16: width: expected 1 to 8192 pixels, got 8193"):
        api.render(scene, "cpu", size=(8193, 16))
    with pytest.raises(InputError, match="image size 512x8193: height: expected 1 to 8192 pixels, got 8193"):
        Scene().with_overrides(image={"height": 8193})  # what the fixture's image= does
    scene.write_text("[image]\nwidth = 8193\n")
    with pytest.raises(InputError, match=r"s.toml: \[image\] width: expected 1 to 8192 pixels, got 8193"):
        load_scene(scene)
    assert Scene().with_overrides(image={"width": 8192, "height": 1}).image.width == 8192
    assert Scene().with_overrides(image={"width": np.int64(64)}).image.width == 64


def test_the_fixture_refuses_an_image_over_the_cap_and_renders_one_under_it(pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    pytester.makefile(".toml", scene=SMALL)
    pytester.makepyfile(test_sizes="""
        def test_over_the_cap(phongref):
            phongref.check("scene.toml", image={"width": 8193, "height": 16})

        def test_under_the_cap(phongref):
            phongref.check("scene.toml", image={"width": 24, "height": 16})
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["*InputError: image size 8193x16: width: expected 1 to 8192 pixels, got 8193*"])


def test_a_frame_larger_than_the_memory_available_is_refused_with_the_numbers(capsys, scene, tmp_path, monkeypatch):
    """Memory: the figure available is set to 100 MiB (``limits.available_memory`` replaced), whatever is free."""
    monkeypatch.setattr(limits, "available_memory", lambda: 100 * limits.MiB)
    need = 4096 * 4096 * limits.FRAME_BYTES_PER_PIXEL // limits.MiB
    err = refused(capsys, "render", scene, "--size", "4096x4096", "-o", tmp_path / "o.png")
    assert err == (f"phongref: image size 4096x4096: a frame needs about {need} MiB ({limits.FRAME_BYTES_PER_PIXEL} "
                   f"bytes per pixel) but only 100 MiB of memory is available; render a smaller image\n")
    assert not (tmp_path / "o.png").exists()
    assert "4096x4096: a frame needs" in refused(capsys, "check", scene, "--size", "4096x4096")
    assert refused(capsys, "check", scene, "--size", "512x512", "--jobs", "8").endswith(
        f"8 frames at once need about {8 * 512 * 512 * limits.FRAME_BYTES_PER_PIXEL // limits.MiB} MiB "
        f"({limits.FRAME_BYTES_PER_PIXEL} bytes per pixel) but only 100 MiB of memory is available; "
        f"render a smaller image or use fewer --jobs\n")
    works(capsys, "check", scene, "--size", "512x512", "--jobs", "1")
    works(capsys, "render", scene, "--size", "64x64", "-o", tmp_path / "o.png")


def test_frame_memory_reservation_is_the_figure_the_memory_check_sees(frame_memory):
    """The ``frame_memory`` fixture (tests/conftest.py) sets what the check sees, not what the machine has."""
    need = frame_memory(64, 64, frames=3)
    assert need == 3 * limits.frame_bytes(64, 64) == limits.available_memory()
    limits.check_frame_memory(64, 64, frames=3)
    with pytest.raises(InputError, match="4 frames at once need"):
        limits.check_frame_memory(64, 64, frames=4)


def test_available_memory_is_read_from_the_system():
    """Memory: reads the machine's figure, and holds for any amount free."""
    available = limits.available_memory()
    assert available is not None and 0 < available <= os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def test_a_frame_larger_than_the_gl_limits_is_refused_before_allocating(gl_context):
    from phongref.gpu.render import check_target_size, max_target_size

    info = dict(gl_context.info)
    assert max_target_size(info) == (16384, 16384)  # llvmpipe; above the 8192 cap
    small = {**info, "GL_MAX_TEXTURE_SIZE": 4096, "GL_MAX_VIEWPORT_DIMS": (8192, 2048)}
    assert max_target_size(small) == (4096, 2048)
    check_target_size(small, 4096, 2048)
    with pytest.raises(InputError, match=r"image size 4096x2049: .* renders at most 4096x2048 \(GL_MAX_TEXTURE_SIZE"):
        check_target_size(small, 4096, 2049)


# --- the environment: folders, memory, the disk -----------------------------------


def test_an_output_path_that_is_a_folder_is_refused(capsys, scene, tmp_path):
    (tmp_path / "d.png").mkdir()
    assert "d.png: output is a folder" in refused(capsys, "render", scene, "-o", tmp_path / "d.png")
    works(capsys, "render", scene, "-o", tmp_path / "d.png" / "o.png")


def test_a_missing_output_folder_is_refused(capsys, scene, tmp_path):
    assert "output folder does not exist" in refused(capsys, "render", scene, "-o", tmp_path / "no" / "o.png")


def read_only_folder_run(folder: Path, *argv) -> subprocess.CompletedProcess:
    """The command line in a process that sees ``folder`` read-only (also for root)."""
    command = read_only(folder, [sys.executable, "-P", "-m", "phongref.cli", *map(str, argv)])
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=300)
    finally:
        folder.chmod(0o755)


def test_a_read_only_output_folder_is_one_line_and_exit_2(tmp_path, scene):
    out = tmp_path / "out"
    out.mkdir()
    err = assert_one_line_exit_2(read_only_folder_run(out, "render", scene, "-o", out / "o.png"))
    assert "out: output folder cannot be written" in err
    assert not list(out.iterdir())


def test_a_read_only_report_folder_is_one_line_and_exit_2(tmp_path, scene):
    report = tmp_path / "report"
    report.mkdir()
    err = assert_one_line_exit_2(read_only_folder_run(report, "check", scene, "--report", report))
    assert "report: report folder cannot be written" in err
    assert cli_process("check", scene, "--report", report).returncode == 0


def test_a_read_only_pytest_report_folder_is_a_usage_error(tmp_path):
    report = tmp_path / "report"
    report.mkdir()
    (tmp_path / "test_nothing.py").write_text("def test_nothing():\n    pass\n")
    command = read_only(report, [sys.executable, "-P", "-m", "pytest", "-p", "no:cacheprovider", "-q",
                                 str(tmp_path / "test_nothing.py"), "--phongref-report", str(report)])
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    finally:
        report.chmod(0o755)
    assert proc.returncode == 4, proc.stdout + proc.stderr  # pytest's usage error
    assert "--phongref-report" in proc.stderr and "report folder cannot be written" in proc.stderr
    assert "Traceback" not in proc.stderr
    passing = subprocess.run([sys.executable, "-P", "-m", "pytest", "-p", "no:cacheprovider", "-q",
                              str(tmp_path / "test_nothing.py"), "--phongref-report", str(report)],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert passing.returncode == 0, passing.stdout + passing.stderr


def test_a_full_disk_is_one_line_and_exit_2(capsys, scene, tmp_path, monkeypatch):
    def full(*args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "o.png"))

    monkeypatch.setattr(os, "replace", full)
    err = refused(capsys, "render", scene, "-o", tmp_path / "o.png")
    assert err == f"phongref: {tmp_path / 'o.png'}: No space left on device; free some space or write elsewhere\n"
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob(".o.png*"))


def test_running_out_of_memory_is_one_line_and_exit_2(capsys, scene, tmp_path, monkeypatch):
    from phongref.cpu_ref import pipeline

    def exhausted(*args, **kwargs):
        return np.empty(1 << 62, np.uint8)  # numpy's MemoryError, as a frame too large for the machine raises

    monkeypatch.setattr(pipeline, "render_frame", exhausted)
    assert refused(capsys, "render", scene, "-o", tmp_path / "o.png") == (
        "phongref: out of memory; render a smaller image (--size) or fewer scenes at a time\n")


def test_debug_shows_the_traceback_of_an_environment_error(tmp_path):
    proc = cli_process("--debug", "render", "/dev/zero", "-o", tmp_path / "o.png")
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "is a device" in proc.stderr
