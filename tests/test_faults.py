"""``phongref check`` under faults: workers that die, shaders that do not end, lost contexts, reports
and temporaries of interrupted runs."""

import errno
import json
import os
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from phongref.cli import main, parse_timeout
from phongref.runtime import tempfiles
from phongref.validate import check, report as html_report, workers

SHADERS = Path(__file__).parent.parent / "shaders"
SCENE = "[image]\nwidth = 24\nheight = 24\n[material]\nn = {n}\n[lights]\npoints = [{{ position = [0, 0, 3] }}]\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _scenes(folder: Path, *exponents: float) -> list[Path]:
    """One small scene per specular exponent, named s1.toml, s2.toml, ..."""
    folder.mkdir(exist_ok=True)
    paths = []
    for i, n in enumerate(exponents, 1):
        path = folder / f"s{i}.toml"
        path.write_text(SCENE.format(n=n))
        paths.append(path)
    return paths


def _endless_frag(folder: Path) -> Path:
    """The built-in Phong fragment shader, plus, where the exponent u_n is above 50, a loop of
    sin() that llvmpipe runs to its limit of 65535 iterations a fragment: about 1.5 s a
    frame at 24x24 here, minutes at 96x96.  The bound comes from a uniform, so the compiler
    cannot fold the loop away."""
    source = (SHADERS / "phong.frag").read_text()
    body = "    frag_color = vec4(I, 1.0);"
    assert body in source
    loop = """    float acc = 0.0;
    int steps = u_n > 50.0 ? (1 << 30) : 0;
    for (int i = 0; i < steps; ++i) {
        acc = sin(acc + float(i)); acc = sin(acc * 1.1); acc = sin(acc * 1.2); acc = sin(acc * 1.3);
        acc = sin(acc * 1.4); acc = sin(acc * 1.5); acc = sin(acc * 1.6); acc = sin(acc * 1.7);
    }
    frag_color = vec4(I + 1e-30 * acc, 1.0);"""
    path = folder / "endless.frag"
    path.write_text(source.replace(body, loop))
    return path


def _cases(out: str) -> list[dict]:
    return json.loads(out)["cases"]


# Workers that die ------------------------------------------------------------

@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_worker_killed_fails_its_case_with_the_reason_and_the_batch_goes_on(jobs, tmp_path, capsys, monkeypatch):
    scenes = _scenes(tmp_path, 10, 10, 10)
    monkeypatch.setenv(workers.FAULT_ENV, "kill:2")  # the worker on case 2 sends itself SIGKILL
    code, out, err = run(capsys, "check", *scenes, "--json", "--jobs", jobs)
    assert code == 1 and "Traceback" not in err, err
    first, second, third = _cases(out)
    assert first["passed"] and third["passed"]
    assert not second["passed"] and second["reasons"] == ["worker died: signal 9 (SIGKILL)"]
    assert second["max_abs"] is None and second["scene"] == str(scenes[1])


def test_without_a_fault_every_case_passes_in_workers(tmp_path, capsys):
    code, out, err = run(capsys, "check", *_scenes(tmp_path, 10, 10, 10), "--json", "--jobs", "2")
    assert code == 0, err
    assert [c["passed"] for c in _cases(out)] == [True] * 3


def test_a_killed_case_is_listed_with_its_reason_in_the_summary_and_the_report(tmp_path, capsys, monkeypatch):
    scenes = _scenes(tmp_path, 10, 10)
    monkeypatch.setenv(workers.FAULT_ENV, "kill:1")
    code, out, err = run(capsys, "check", *scenes, "--report", tmp_path / "report", "--junit-xml", tmp_path / "j.xml")
    assert code == 1, err
    assert f"FAIL {scenes[0]} [phong/perspective/phong 24x24]: worker died: signal 9 (SIGKILL)" in out
    failures = [f.get("message") for f in ET.parse(tmp_path / "j.xml").getroot().iter("failure")]
    assert failures == ["worker died: signal 9 (SIGKILL)"]
    page = (tmp_path / "report" / "index.html").read_text()
    assert "worker died: signal 9" in page and page.count('<section class="case') == 2
    assert not [p for p in (tmp_path / "report").iterdir() if p.is_dir()]  # no images of the killed case


# Shaders that do not end -----------------------------------------------------

def test_an_endless_shader_times_out_as_a_failing_case_and_the_batch_goes_on(tmp_path, capsys):
    frag = _endless_frag(tmp_path)
    scenes = _scenes(tmp_path, 10, 100, 10)  # only the second scene's exponent enters the loop
    scenes[1].write_text(scenes[1].read_text().replace("24", "96"))
    code, out, err = run(capsys, "check", *scenes, "--frag", frag, "--timeout", "3", "--json")
    assert code == 1 and "Traceback" not in err, err
    first, second, third = _cases(out)
    assert first["passed"] and third["passed"], (first["reasons"], third["reasons"])
    reason, = second["reasons"]
    assert reason.startswith("timed out: the GPU work took more than 3 s (--timeout)")


def test_the_timeout_is_checked_before_anything_runs(tmp_path, capsys):
    scene, = _scenes(tmp_path, 10)
    for bad in ("-1", "nan", "inf"):
        code, out, err = run(capsys, "check", scene, "--timeout", bad)
        assert code == 2 and out == "" and err.startswith("phongref: --timeout: ") and err.count("\n") == 1, err
    assert parse_timeout(None) == check.DEFAULT_TIMEOUT_S and parse_timeout(0.0) is None


# A GL context that fails mid-batch ------------------------------------------------

def test_a_context_that_fails_is_recreated_once_and_said_so(tmp_path, capsys, monkeypatch):
    scenes = _scenes(tmp_path, 10, 10, 10)
    monkeypatch.setenv(workers.FAULT_ENV, "lose-context:2")
    code, out, err = run(capsys, "check", *scenes, "--json")
    assert code == 0, err
    assert [c["passed"] for c in _cases(out)] == [True] * 3
    note, = err.splitlines()
    assert note.startswith(f"phongref: {scenes[1]}: the GL context failed (context lost") and "created a new one" in note


# Reports -------------------------------------------------------------------------

def _failing(tmp_path: Path) -> Path:
    """A scene whose frame is empty: it fails (the minimum coverage) without any shader of ours being wrong."""
    path = tmp_path / "empty.toml"
    path.write_text("[image]\nwidth = 24\nheight = 24\n[model]\ntranslate = [0, 0, 40]\n")
    return path


def test_a_report_replaces_the_earlier_one_whole(tmp_path, capsys):
    report = tmp_path / "report"
    assert run(capsys, "check", _failing(tmp_path), "--report", report)[0] == 1
    assert [p.name for p in report.iterdir() if p.is_dir()] == ["001_empty_phong_perspective"]
    good, = _scenes(tmp_path / "good", 10)
    code, out, err = run(capsys, "check", good, "--report", report)
    assert code == 0, err
    assert sorted(p.name for p in report.iterdir()) == [html_report.REPORT_MARK, "index.html"]  # no stale failure folder
    assert "s1.toml" in (report / "index.html").read_text()
    assert [p.name for p in tmp_path.iterdir() if tempfiles.is_temporary(p.name)] == []


def test_a_report_that_cannot_be_finished_leaves_the_earlier_one_intact(tmp_path, capsys, monkeypatch):
    report = tmp_path / "report"
    good, = _scenes(tmp_path / "good", 10)
    assert run(capsys, "check", good, "--report", report)[0] == 0
    before = {p.name: p.read_bytes() for p in report.iterdir()}

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(html_report, "write_index", disk_full)
    code, out, err = run(capsys, "check", _failing(tmp_path), "--report", report)
    assert code == 2 and err == f"phongref: {report}: cannot write report: No space left on device\n"
    assert {p.name: p.read_bytes() for p in report.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir() if tempfiles.is_temporary(p.name)] == []


def test_a_folder_of_other_files_is_not_taken_for_a_report(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    good, = _scenes(tmp_path / "good", 10)
    code, out, err = run(capsys, "check", good, "--report", folder)
    assert code == 2 and "holds files that are not a phongref report" in err and err.count("\n") == 1
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert run(capsys, "check", good, "--report", empty)[0] == 0  # an empty folder is fine
    assert (empty / "index.html").is_file()


# Temporaries ----------------------------------------------------------------------

def test_stale_temporaries_are_removed_and_live_or_foreign_ones_are_kept(tmp_path):
    dead = tmp_path / f".a.exr.tmp-{2**22 + 12345}-abcdefgh.exr"  # above the default pid_max
    live = tmp_path / f".a.exr.tmp-{os.getpid()}-abcdefgh.exr"
    old = tmp_path / f".b.exr.tmp-{os.getpid()}-zzzzzzzz.exr"
    legacy_old, legacy_new = tmp_path / ".demos-abcd_123", tmp_path / ".demos-efgh_456"
    users = tmp_path / ".a.exr.tmp-notes"  # not the scheme: someone else's
    for path in (dead, live, old, users):
        path.write_text("x")
    for path in (legacy_old, legacy_new):
        path.mkdir()
    past = time.time() - tempfiles.STALE_AGE_S - 60
    for path in (old, legacy_old):
        os.utime(path, (past, past))
    removed = tempfiles.remove_stale(tmp_path)
    assert sorted(removed) == sorted([dead, old, legacy_old])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in (live, legacy_new, users))


def test_demos_removes_the_staging_folders_of_killed_runs_and_keeps_a_live_ones(tmp_path, capsys):
    out = tmp_path / "demos"
    out.mkdir()
    dead = out / f".demos.tmp-{2**22 + 4321}-abcdefgh"  # a process id above the default pid_max: gone
    live = out / f".demos.tmp-{os.getpid()}-abcdefgh"  # a run still going: left alone
    for folder in (dead, live):
        folder.mkdir()
        (folder / "demo_A_phong_cpu.png").write_bytes(b"partial")
    code, _, err = run(capsys, "demos", "-o", out, "--size", "16x16", "--backend", "cpu")
    assert code == 0, err
    assert not dead.exists() and live.is_dir()
    assert not [p for p in out.iterdir() if tempfiles.is_temporary(p.name) and p != live]


def test_a_worker_killed_from_outside_mid_frame_fails_that_case_only(tmp_path):
    """A real SIGKILL from another process, while the worker is inside a slow GPU frame."""
    import subprocess
    import sys

    frag = _endless_frag(tmp_path)
    slow, fast = _scenes(tmp_path, 100, 10)
    slow.write_text(slow.read_text().replace("24", "96"))
    proc = subprocess.Popen([sys.executable, "-P", "-m", "phongref.cli", "check", str(slow), str(fast),
                             "--frag", str(frag), "--timeout", "0", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        worker = _spawned_child(proc.pid)
        time.sleep(3.0)  # into the slow frame (minutes long)
        os.kill(worker, 9)
        out, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 1 and "Traceback" not in err, err
    killed, passed = _cases(out)
    assert killed["reasons"] == ["worker died: signal 9 (SIGKILL)"] and passed["passed"]


def _spawned_child(pid: int, limit_s: float = 120.0) -> int:
    """The pid of a process's multiprocessing worker (spawn), once it exists."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
            try:
                if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                    return int(child)
            except OSError:
                continue
        time.sleep(0.05)
    raise AssertionError("no worker process started")
