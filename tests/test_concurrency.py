"""Several processes updating one reference folder, and runs killed at random points.

Real processes: ``phongref check`` subprocesses started together, pytest-xdist
workers, and runs sent SIGKILL, SIGTERM or SIGINT after random delays.
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import OpenImageIO  # noqa: F401 - imported before pytester's module snapshots: its bindings do not survive a re-import
import pytest

from phongref.runtime import tempfiles
from phongref.cpu_ref.output import Frame, read_image, write_image
from phongref.validate import references, report as html_report


SCENE = "[image]\nwidth = 16\nheight = 16\n[model]\nrotate = [{r}, {r}, 0]\n"
NAME = "s{i}.phong.perspective.phong.16x16.exr"


def _scenes(folder: Path, count: int) -> list[Path]:
    folder.mkdir(exist_ok=True)
    paths = []
    for i in range(count):
        path = folder / f"s{i}.toml"
        path.write_text(SCENE.format(r=7 * i))
        paths.append(path)
    return paths


def _check(*argv) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-P", "-m", "phongref.cli", "check", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _valid_references(refs: Path) -> list[str]:
    """The folder's references, each loaded whole (InputError if any is not a usable reference);
    temporaries are not references."""
    names = sorted(p.name for p in refs.iterdir() if not tempfiles.is_temporary(p.name))
    for name in names:
        references.load_reference(refs / name, (16, 16))
    return names


def _altered(path: Path) -> None:
    """Make a stored reference valid but failing: its R channel brightened."""
    pixels, channels = read_image(path)
    rgb = pixels[..., :3].copy()
    rgb[..., 0] += 0.25
    write_image(Frame(rgb, pixels[..., 3], pixels[..., 4]), path)


@pytest.mark.parametrize("processes", [2, 3])
def test_concurrent_updates_write_each_reference_once_and_none_refuses(tmp_path, processes):
    scenes = _scenes(tmp_path / "scenes", 5)
    for round_ in range(3):
        refs = tmp_path / f"refs{round_}"
        if round_ == 2:  # a valid, failing reference that every process wants to replace
            refs.mkdir()
            first = _check(scenes[0], "--references", refs, "--update")
            assert first.wait(timeout=300) == 0, first.communicate()[1]
            _altered(refs / NAME.format(i=0))
        runs = [_check(*scenes, "--references", refs, "--update", "--json") for _ in range(processes)]
        docs = []
        for proc in runs:
            out, err = proc.communicate(timeout=300)
            assert proc.returncode == 0 and "reference exists" not in err, err
            docs.append(json.loads(out))
        statuses = [[c["reference"]["status"] for c in doc["cases"]] for doc in docs]
        assert all(s in ("written", "matched") for run in statuses for s in run), statuses
        # Each reference is written by exactly one process (under the lock the others find it matching).
        for i in range(len(scenes)):
            assert sum(run[i] == "written" for run in statuses) == 1, (round_, i, statuses)
        assert _valid_references(refs) == sorted(NAME.format(i=i) for i in range(len(scenes)))
        assert not [p for p in refs.iterdir() if tempfiles.is_temporary(p.name)]


def test_one_update_alone_writes_every_missing_reference(tmp_path):
    """The nearby normal case: a single process writes them all and reports each."""
    scenes = _scenes(tmp_path / "scenes", 3)
    proc = _check(*scenes, "--references", tmp_path / "refs", "--update")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert out.count("written (was missing)") == 3 and "references: 3 written" in out


# pytest-xdist workers ------------------------------------------------------------

XDIST_TESTS = """
import pytest

@pytest.mark.parametrize("i", range(4))
def test_own(phongref, i):
    phongref.check("scene.toml", reference="refs", name=f"own{i}", material={"kd": 0.2 + 0.1 * i})

@pytest.mark.parametrize("i", range(4))
def test_shared(phongref, i):
    phongref.check("scene.toml", reference="refs", name="shared")
"""


@pytest.mark.parametrize("workers, dist", [("2", "load"), ("4", "load"), ("2", "loadscope")])
def test_xdist_workers_report_every_reference_they_write(pytester, monkeypatch, workers, dist):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    pytester.makefile(".toml", scene="[image]\nwidth = 16\nheight = 16\n")
    pytester.makepyfile(test_refs=XDIST_TESTS)
    refs = pytester.path / "refs"
    expected = sorted([f"own{i}.phong.perspective.phong.16x16.exr" for i in range(4)]
                      + ["shared.phong.perspective.phong.16x16.exr"])
    for _ in range(2):
        result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", workers, "--dist", dist,
                                               "--phongref-update")
        result.assert_outcomes(passed=8)
        lines = [line.strip() for line in result.outlines]
        written = [line for line in lines if line.startswith("reference ") and "written (was missing)" in line]
        assert "5 stored reference(s) written:" in lines, result.outlines
        assert sorted(Path(line.split(": ")[0].split(" ", 1)[1]).name for line in written) == expected
        assert _valid_references(refs) == expected
        for path in refs.iterdir():
            path.unlink()


def test_without_update_the_summary_lists_nothing_written(pytester, monkeypatch):
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    pytester.makefile(".toml", scene="[image]\nwidth = 16\nheight = 16\n")
    pytester.makepyfile(test_refs=XDIST_TESTS)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "2")
    result.assert_outcomes(failed=8)
    assert not any("stored reference(s) written" in line for line in result.outlines)


# Runs killed at random points ------------------------------------------------------

def _wait_for_staging(folder: Path, proc: subprocess.Popen, limit_s: float = 120.0) -> None:
    """Until the run's report staging folder appears in ``folder`` (or the run ends)."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end and proc.poll() is None:
        if any(tempfiles.is_temporary(p.name) and p.name.startswith(".report.") for p in folder.iterdir()):
            return
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_run_killed_at_a_random_point_leaves_nothing_half_written_that_is_trusted(tmp_path, sig):
    scenes = _scenes(tmp_path / "scenes", 6)
    refs, report = tmp_path / "refs", tmp_path / "report"
    rng = random.Random(sig)
    for attempt in range(3):
        proc = _check(*scenes, "--references", refs, "--update", "--report", report, "--jobs", "2")
        _wait_for_staging(tmp_path, proc)  # past start-up: the run is rendering and writing
        time.sleep(rng.uniform(0.0, 4.0))
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        expected = {signal.SIGKILL: -9, signal.SIGTERM: 143, signal.SIGINT: 130}[sig]
        # 0: it finished first; -sig: it had finished and was exiting (the interpreter's own
        # handlers are gone by then, so the signal's default action ends it, silently).
        assert proc.returncode in (expected, 0, -sig), (proc.returncode, err)
        assert "Traceback" not in err, err
        if sig != signal.SIGKILL:  # SIGTERM and SIGINT: the run cleaned up after itself
            leftovers = [p for folder in (tmp_path, refs) if folder.exists()
                         for p in folder.iterdir() if tempfiles.is_temporary(p.name)]
            assert leftovers == []
        if refs.exists():
            _valid_references(refs)  # every reference that exists is whole
        if report.exists():  # a report is complete or absent, never partial
            assert (report / "index.html").is_file() and (report / html_report.REPORT_MARK).is_file()
    # The next run ignores and removes whatever the killed ones left, and finishes.
    proc = _check(*scenes, "--references", refs, "--update", "--report", report)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert [p for folder in (tmp_path, refs) for p in folder.iterdir() if tempfiles.is_temporary(p.name)] == []
    assert _valid_references(refs) == sorted(NAME.format(i=i) for i in range(6))
    assert (report / "index.html").read_text().count('<section class="case') == 6


# A stop signal where Python cannot raise --------------------------------------------

# The handler runs inside a ctypes callback (as inside llvmlite's object cache while numba
# compiles): the exception it raises there is dropped by ctypes, so it must come back later.
IN_A_CALLBACK = """
import ctypes, os, signal, sys, time
from phongref.runtime import signals

def callback():
    os.kill(os.getpid(), signal.{sig})
    for _ in range(100000):  # the handler runs here, inside the callback
        pass

callback = ctypes.CFUNCTYPE(None)(callback)
try:
    with signals.stop_signals_raise():
        try:
            callback()
            time.sleep(5)  # the signal is sent again, and raises here
            print("not stopped")
        finally:
            print("cleaned up")
except ({error}) as exc:
    print("stopped by", type(exc).__name__)
"""

# The same inside a real numba compilation, with numba loaded as the CPU reference loads it.
# The signal is sent from numba's object-cache hook, which llvmlite calls back through ctypes
# when a compiled module is emitted ("callback"), or as the compilation starts ("compiler").
# Either way it waits for the compilation to end: numba's compiler is not safe against an
# exception from anywhere, and one dropped in the callback left the module without its object
# code ("RuntimeError: no compiled object yet" as the cache saved it).
IN_A_COMPILATION = """
import os, signal, sys, time
from phongref.runtime import jit_cache, signals
numba = jit_cache.load()
from numba.core import codegen, event

sent = []
def stop():  # once per call to stop(), and once only from the callback, which runs per module
    if "{where}" == "callback" and sent:
        return
    sent.append(1)
    os.kill(os.getpid(), signal.{sig})
    for _ in range(100000):  # the handler runs here
        pass

if "{where}" == "callback":
    hook = codegen.CPUCodeLibrary._object_compiled_hook.__func__
    def notify(cls, ll_module, buf):
        stop()
        return hook(cls, ll_module, buf)
    codegen.CPUCodeLibrary._object_compiled_hook = classmethod(notify)
else:
    class Stop(event.Listener):
        def on_start(self, _):
            for _ in range({times}):
                stop()
        def on_end(self, _):
            pass
    event.register("numba:compile", Stop())

@numba.njit(cache=True)
def twice(x):
    return 2.0 * x

try:
    with signals.stop_signals_raise():
        try:
            twice(1.0)
            time.sleep(5)
            print("not stopped")
        finally:
            print("cleaned up")
except ({error}) as exc:
    print("stopped by", type(exc).__name__)
"""


def _python(*argv, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-P", *map(str, argv)], capture_output=True, text=True, timeout=120, env=env)


def _stopped_quietly(run: subprocess.CompletedProcess, error: str) -> None:
    """The script's finally ran, then the stop's exception reached its handler; nothing on stderr."""
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[:2] == ["cleaned up", f"stopped by {error.split('.')[-1]}"], run.stdout
    assert run.stderr == "", run.stderr


@pytest.mark.parametrize("where", ["callback", "compiler"])
@pytest.mark.parametrize("sig, error", [("SIGTERM", "signals.Terminated"), ("SIGINT", "KeyboardInterrupt")])
def test_a_stop_signal_inside_numbas_compiler_waits_for_the_compilation_and_prints_nothing(tmp_path, where, sig, error):
    script = tmp_path / "compile.py"  # a file: numba caches only what has one
    script.write_text(IN_A_COMPILATION.format(sig=sig, error=error, where=where, times=1))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    _stopped_quietly(_python(script, env=env), error)
    # the compilation finished, its cache entry written whole, before the stop took effect
    assert len(list((tmp_path / "numba").rglob("compile.twice-*.nbi"))) == 1


def test_the_same_stop_signal_twice_inside_numbas_compiler_stops_at_once(tmp_path):
    script = tmp_path / "compile.py"
    script.write_text(IN_A_COMPILATION.format(sig="SIGINT", error="KeyboardInterrupt", where="compiler", times=2))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    run = _python(script, env=env)
    assert run.stdout.split("\n")[:2] == ["cleaned up", "stopped by KeyboardInterrupt"], (run.stdout, run.stderr)
    assert list((tmp_path / "numba").rglob("compile.twice-*.nbi")) == []  # it did not wait for the compilation


@pytest.mark.parametrize("sig, error", [("SIGTERM", "signals.Terminated"), ("SIGINT", "KeyboardInterrupt")])
def test_a_stop_signal_inside_a_callback_is_not_lost_and_prints_nothing(sig, error):
    _stopped_quietly(_python("-c", IN_A_CALLBACK.format(sig=sig, error=error)), error)


def test_outside_the_block_an_exception_dropped_in_a_callback_is_reported_as_before():
    script = IN_A_CALLBACK.replace("with signals.stop_signals_raise():", "if True:")
    run = _python("-c", script.format(sig="SIGINT", error="KeyboardInterrupt"))
    # Python's own handler: the KeyboardInterrupt is dropped, said so, and the program goes on
    assert "Exception ignored" in run.stderr and "not stopped" in run.stdout, (run.stdout, run.stderr)


# An object the signal interrupted halfway through its __init__ fails in its __del__: the
# stop is under way, so that is not reported; a destructor's error without a stop still is.
HALF_MADE = """
import os, signal, sys
from phongref.runtime import signals

class Made:
    def __init__(self, stop):
        if stop:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100000):  # the handler raises here
                pass
        self.ready = True

    def __del__(self):
        if not self.ready:  # AttributeError when __init__ did not finish
            pass
        raise ValueError("a destructor's own error") if {own_error} else None

try:
    with signals.stop_signals_raise():
        try:
            Made({stop})
            print("not stopped")
        finally:
            print("cleaned up")
except signals.Terminated:
    print("stopped by Terminated")
"""


def test_after_a_stop_the_destructors_it_interrupted_report_nothing():
    run = _python("-c", HALF_MADE.format(stop=True, own_error=False))
    assert run.stdout.split("\n")[:2] == ["cleaned up", "stopped by Terminated"], (run.stdout, run.stderr)
    assert run.stderr == "", run.stderr


def test_without_a_stop_a_destructors_error_is_still_reported():
    run = _python("-c", HALF_MADE.format(stop=False, own_error=True))
    assert run.stdout.split("\n")[:2] == ["not stopped", "cleaned up"], (run.stdout, run.stderr)
    assert "Exception ignored" in run.stderr and "a destructor's own error" in run.stderr, run.stderr
