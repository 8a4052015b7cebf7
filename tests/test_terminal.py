"""What reaches the terminal: escape sequences in names shown harmless, progress bars only on a terminal."""

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import termios

import pytest

from phongref.cli import main
from phongref.validate import terminal

SCENE_TEXT = "[image]\nwidth = 16\nheight = 16\n"
TITLE = "\x1b]0;owned\x07"  # sets the terminal window's title
RED = "\x1b[31m"


def test_control_characters_are_shown_as_escapes():
    assert terminal.safe(f"a{TITLE}b{RED}c\x9bd\x7f") == "a\\x1b]0;owned\\x07b\\x1b[31mc\\x9bd\\x7f"
    assert terminal.safe("tab\tnew\nline é ü ✓") == "tab\tnew\nline é ü ✓"
    assert terminal.one_line("two\nlines\r") == "two\\nlines\\x0d"


@pytest.fixture
def hostile_scene(tmp_path):
    path = tmp_path / f"s{TITLE}{RED}.toml"
    path.write_text(SCENE_TEXT)
    return path


def test_a_scene_name_with_escapes_reaches_the_summary_escaped(hostile_scene, capsys):
    assert main(["check", str(hostile_scene)]) == 0
    out, err = capsys.readouterr()
    assert "\x1b" not in out + err and "\x07" not in out + err
    assert "s\\x1b]0;owned\\x07\\x1b[31m.toml" in out


def test_the_json_document_keeps_the_exact_name(hostile_scene, capsys):
    assert main(["check", str(hostile_scene), "--json"]) == 0
    out, _ = capsys.readouterr()
    assert "\x1b" not in out and "\\u001b]0;owned\\u0007" in out
    assert json.loads(out)["cases"][0]["scene"] == str(hostile_scene)


def test_github_annotations_carry_the_name_escaped(hostile_scene, capsys, monkeypatch):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    assert main(["check", str(hostile_scene), "--min-coverage", "1000"]) == 1  # 16x16 covers fewer: fails
    out, err = capsys.readouterr()
    assert "::error" in out and "\x1b" not in out + err


def test_an_error_naming_a_file_with_escapes_is_one_harmless_line(tmp_path, capsys):
    assert main(["render", str(tmp_path / f"x{TITLE}.toml"), "-o", str(tmp_path / "o.png")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1 and "\x1b" not in err
    assert "x\\x1b]0;owned\\x07.toml: cannot read scene file: No such file or directory" in err


def test_a_file_name_that_is_not_utf_8_is_printed_escaped(tmp_path):
    folder = os.fsencode(tmp_path)
    with open(folder + b"/s\xff.toml", "w") as f:  # a name with a byte that is not UTF-8
        f.write(SCENE_TEXT)
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "check", str(tmp_path)],
                          capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert b"s\\xff.toml" in proc.stdout and proc.stderr == b""


def test_quiet_prints_only_the_failures_and_the_totals(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENE_TEXT)
    assert main(["check", str(tmp_path / "s.toml"), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith("check: 1 passed, 0 failed") and len(out.splitlines()) == 1
    assert main(["check", str(tmp_path / "s.toml"), "--quiet", "--min-coverage", "1000"]) == 1  # 16x16 covers fewer
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert err == "" and len(lines) == 2 and "scene" not in lines[0].split()[:2]  # no table header
    assert lines[0].startswith(f"FAIL {tmp_path / 's.toml'} [") and lines[1].startswith("check: 0 passed, 1 failed")


def check_on(stderr_kind: str, tmp_path, *options: str, **env: str) -> tuple[int, str, str]:
    """``phongref check`` in a process whose stderr is a pipe or a pseudo-terminal; (status, stdout, stderr)."""
    (tmp_path / "s.toml").write_text(SCENE_TEXT)
    environment = {k: v for k, v in os.environ.items() if k not in ("CI", "NO_COLOR", "TERM")}
    environment.update({"TERM": "xterm", **env})
    command = [sys.executable, "-P", "-m", "phongref.cli", "check", str(tmp_path / "s.toml"), *options]
    if stderr_kind == "pipe":
        proc = subprocess.run(command, capture_output=True, text=True, env=environment, timeout=300)
        return proc.returncode, proc.stdout, proc.stderr
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a terminal 100 columns wide
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=slave, env=environment)
    os.close(slave)
    chunks = []
    while True:  # read the terminal while the process runs, so that it never fills
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the other end closed
                break
            if not chunk:
                break
            chunks.append(chunk)
        elif proc.poll() is not None:
            break
    out = proc.stdout.read().decode()
    proc.wait(timeout=300)
    os.close(master)
    return proc.returncode, out, b"".join(chunks).decode(errors="replace")


def test_no_progress_bar_into_a_pipe(tmp_path):
    status, out, err = check_on("pipe", tmp_path)
    assert status == 0 and err == "" and "\r" not in out and "\x1b" not in out


def test_a_progress_bar_on_a_terminal_without_colour(tmp_path):
    status, _, err = check_on("tty", tmp_path, NO_COLOR="1")
    assert status == 0 and "check: 100%" in err and "1/1" in err
    assert "\x1b[3" not in err and "\x1b]" not in err  # no colour, no title


@pytest.mark.parametrize("options, env", [(("--quiet",), {}), ((), {"CI": "true"}), ((), {"TERM": "dumb"})])
def test_no_progress_bar_on_a_terminal_when_quiet_or_in_ci(tmp_path, options, env):
    status, _, err = check_on("tty", tmp_path, *options, **env)
    assert status == 0 and err == ""
