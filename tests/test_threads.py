"""The CPU reference's thread settings: --threads, PHONGREF_THREADS, the default, BLAS pools, bands."""

import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest
import threadpoolctl

from phongref import cli
from phongref.cpu_ref import pipeline, raster
from phongref.runtime import threads
from phongref.cpu_ref.pipeline import CpuOptions, prepare, render
from phongref.cpu_ref.scene import Image, Model, Scene, Shading
from phongref.validate import workers


SCENE = Path(__file__).parent / "fixtures" / "vectors" / "seed_phong.toml"
COUNTS = sorted({1, 2, threads.max_threads()})  # 2 is capped on a one-core machine
BAD = ["0", "-1", "1.5", "two", " ", "2x"]


def blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]


@pytest.fixture(autouse=True)
def clean_settings(monkeypatch):
    """No thread settings from the environment or an earlier test; none left behind."""
    monkeypatch.delenv(threads.ENV, raising=False)
    monkeypatch.delenv(threads.XDIST_WORKER, raising=False)
    threads.set_threads(None)
    yield
    threads.set_threads(None)


@pytest.fixture
def seen(monkeypatch):
    """What the rasterizer saw during each frame: numba's threads, its bands, the BLAS pools."""
    frames = []
    rasterize = raster.rasterize

    def watching(*args):
        # rasterize(win, var, qual, indices, offsets, mode, cull, depth, prim_id, out, ft, bands, subpixel_bits)
        frames.append({"threads": numba.get_num_threads(), "bands": args[11], "blas": blas_threads()})
        return rasterize(*args)

    monkeypatch.setattr(raster, "rasterize", watching)
    return frames


def _render_cli(tmp_path, *extra) -> int:
    return cli.main(["render", str(SCENE), "-o", str(tmp_path / "out.exr"), "--size", "64x64", *extra])


@pytest.mark.parametrize("count", COUNTS)
def test_threads_option_sets_numba_threads_and_bands(tmp_path, seen, count):
    assert _render_cli(tmp_path, "--threads", str(count)) == 0
    expected = min(count, threads.max_threads())
    assert seen == [{"threads": expected, "bands": expected, "blas": [1] * len(blas_threads())}]
    assert threads.last_used().threads == expected
    assert threads.last_used().source.startswith("--threads")


@pytest.mark.parametrize("count", COUNTS)
def test_environment_variable_sets_the_threads(tmp_path, seen, monkeypatch, count):
    monkeypatch.setenv(threads.ENV, str(count))
    assert _render_cli(tmp_path) == 0
    expected = min(count, threads.max_threads())
    assert [f["threads"] for f in seen] == [expected]
    assert threads.last_used().source.startswith(threads.ENV)


def test_option_wins_over_the_variable(tmp_path, seen, monkeypatch):
    monkeypatch.setenv(threads.ENV, str(threads.max_threads()))
    assert _render_cli(tmp_path, "--threads", "1") == 0
    assert [f["threads"] for f in seen] == [1]


def test_counts_above_numbas_limit_are_capped(monkeypatch):
    monkeypatch.setenv(threads.ENV, str(threads.max_threads() + 3))
    chosen = threads.settings()
    assert chosen.threads == threads.max_threads()
    assert "capped at NUMBA_NUM_THREADS" in chosen.source


def test_pytest_xdist_workers_default_to_one_thread(monkeypatch, seen):
    monkeypatch.setenv(threads.XDIST_WORKER, "gw1")
    monkeypatch.setattr(threads, "other_runnable_tasks", lambda: 0)  # even on an idle machine
    render(prepare(Scene(image=Image(32, 32))))
    assert [f["threads"] for f in seen] == [1]
    assert "pytest-xdist" in threads.last_used().source


def test_the_variable_wins_over_the_xdist_default(monkeypatch):
    monkeypatch.setenv(threads.XDIST_WORKER, "gw0")
    monkeypatch.setenv(threads.ENV, str(threads.max_threads()))
    assert threads.settings().threads == threads.max_threads()


@pytest.mark.parametrize("others", [0, 1, 5])
def test_default_leaves_the_busy_cores_alone(monkeypatch, others):
    monkeypatch.setattr(threads, "other_runnable_tasks", lambda: others)
    available = min(threads.cores(), threads.max_threads())
    assert threads.settings().threads == max(available - others, 1)


def test_a_busy_process_counts_as_a_runnable_task():
    busy = subprocess.Popen([sys.executable, "-c", "import time\nend = time.monotonic() + 60\n"
                             "while time.monotonic() < end: pass"])
    try:
        time.sleep(0.3)
        assert threads.other_runnable_tasks() >= 1
    finally:
        busy.kill()
        busy.wait()


def test_this_processs_own_tasks_do_not_count(monkeypatch):
    assert threads._own_runnable_tasks() >= 1  # the thread asking is running
    monkeypatch.setattr(threads, "_own_runnable_tasks", lambda: 10**6)
    assert threads.other_runnable_tasks() == 0


def test_blas_pools_are_limited_only_during_a_render(seen):
    before = blas_threads()
    assert before, "numpy links a BLAS library that threadpoolctl sees"
    render(prepare(Scene(image=Image(32, 32))))
    assert seen[0]["blas"] == [threads.BLAS_THREADS] * len(before)
    assert blas_threads() == before
    assert threads.last_used().blas_threads == threads.BLAS_THREADS


def test_numba_threads_are_restored_after_a_render():
    numba.set_num_threads(threads.max_threads())
    threads.set_threads(1)
    render(prepare(Scene(image=Image(32, 32))))
    assert threads.last_used().threads == 1
    assert numba.get_num_threads() == threads.max_threads()


def test_check_jobs_workers_use_one_thread_each(monkeypatch):
    monkeypatch.setenv(threads.ENV, str(threads.max_threads()))
    settings = workers.Settings(None, CpuOptions(), None, None, 1e-3, 1, None, threads=1,
                              threads_source="check --jobs worker")
    try:
        workers.worker_setup(settings)  # what each worker process does first
        render(prepare(Scene(image=Image(32, 32))))
        assert threads.last_used().threads == 1
        assert threads.last_used().source == "check --jobs worker"
    finally:
        threads.set_threads(None)


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize("command", ["render", "check", "demos"])
def test_bad_thread_counts_exit_2_with_one_line(tmp_path, capsys, monkeypatch, command, value):
    argv = {"render": ["render", str(SCENE), "-o", str(tmp_path / "x.exr")],
            "check": ["check", str(SCENE)],
            "demos": ["demos", "-o", str(tmp_path / "demos")]}[command]
    assert cli.main([*argv, f"--threads={value}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("phongref: --threads: ") and err.count("\n") == 1, err
    if value.strip():  # an empty variable means unset
        monkeypatch.setenv(threads.ENV, value)
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"phongref: {threads.ENV}: ") and err.count("\n") == 1, err
    assert not list(tmp_path.iterdir())  # nothing rendered or written


def test_bad_variable_exits_2_through_the_entry_point(tmp_path):
    env = {"PATH": "/usr/bin:/bin", threads.ENV: "0"}
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "render", str(SCENE), "-o", str(tmp_path / "x.png")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == f"phongref: {threads.ENV}: expected 1 or more threads, got 0\n"


def test_bad_variable_fails_the_pytest_fixture(monkeypatch):
    from phongref.runtime.errors import InputError
    from phongref.pytest_plugin import check_environment

    monkeypatch.setenv(threads.ENV, "-2")
    with pytest.raises(InputError, match="PHONGREF_THREADS: expected 1 or more threads, got -2"):
        check_environment()


USER_TEST = """
from phongref.runtime import threads

def test_user(phongref):
    phongref.check({scene!r}, image={{"width": 48, "height": 48}})
    used = threads.last_used()
    assert (used.threads, used.source.split(" (")[0], used.blas_threads) == ({expected!r}, {source!r}, 1), used
"""


@pytest.mark.parametrize("variable, worker, expected, source", [
    ("1", None, 1, threads.ENV),
    (str(threads.max_threads()), "gw0", threads.max_threads(), threads.ENV),
    (None, "gw2", 1, "default: one per pytest-xdist worker"),
])
def test_the_pytest_fixture_follows_the_variable_and_xdist(pytester, monkeypatch, variable, worker, expected, source):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    if variable is not None:
        monkeypatch.setenv(threads.ENV, variable)
    if worker is not None:
        monkeypatch.setenv(threads.XDIST_WORKER, worker)
    pytester.makepyfile(test_user=USER_TEST.format(scene=str(SCENE), expected=expected, source=source))
    pytester.runpytest_subprocess("-p", "no:cacheprovider").assert_outcomes(passed=1)


def test_a_bad_variable_fails_the_fixtures_checks_with_its_message(pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.setenv(threads.ENV, "0")
    pytester.makepyfile(test_user=USER_TEST.format(scene=str(SCENE), expected=1, source=threads.ENV))
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines(["*PHONGREF_THREADS: expected 1 or more threads, got 0*"])


@pytest.mark.parametrize("mode", [raster.PLANE, raster.SCANLINE])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_a_pixel_does_not_depend_on_the_band_split(mode, precision):
    """The rasterizer directly, with every band count up to well past the threads allowed."""
    primitive = "triangles" if mode == raster.PLANE else "polygons"
    scene = Scene(image=Image(97, 61), models=(Model(mesh="icosphere:3" if mode == raster.PLANE else "dodecahedron",
                                                     rotate=(20.0, 30.0, 0.0)),))
    prepared = prepare(scene)
    results = []
    for bands in (1, 2, 3, 4, 7, 61):
        threads.set_threads(min(bands, threads.max_threads()))
        target = pipeline.RasterTarget()
        original = raster.rasterize

        def with_bands(*args, bands=bands):
            return original(*args[:11], bands, *args[12:])  # bands: rasterize's twelfth argument

        raster.rasterize = with_bands
        try:
            frame = render(prepared, CpuOptions(primitive=primitive, precision=precision), target=target)
        finally:
            raster.rasterize = original
        results.append((frame, target.depth.copy(), target.prim_id.copy()))
    frame0, depth0, prim0 = results[0]
    assert frame0.covered.sum() > 500
    for frame, depth, prim in results[1:]:
        assert np.array_equal(frame.rgb, frame0.rgb)
        assert np.array_equal(frame.alpha, frame0.alpha)
        assert np.array_equal(depth, depth0) and np.array_equal(prim, prim0)


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("primitive", ["triangles", "polygons"])
def test_every_allowed_thread_count_renders_the_same_image(shading, primitive):
    scene = Scene(image=Image(128, 96), models=(Model(mesh="dodecahedron", rotate=(10.0, 40.0, 5.0)),),
                  shading=Shading(model=shading))
    prepared = prepare(scene)
    frames = []
    for count in range(1, threads.max_threads() + 1):
        threads.set_threads(count)
        frames.append(render(prepared, CpuOptions(primitive=primitive)))
        assert threads.last_used().threads == count
    for frame in frames[1:]:
        assert np.array_equal(frame.rgb, frames[0].rgb)
        assert np.array_equal(frame.depth, frames[0].depth)
