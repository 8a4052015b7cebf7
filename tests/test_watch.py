"""``phongref watch``: one line per run, the latest images, the last good result kept on errors."""

import shutil
import threading
from pathlib import Path

import pytest

from phongref.cli import main
from phongref.cpu_ref.scene_file import load_scene
from phongref.watch import Session, Sweep, file_changes, watch

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
IMAGES = ["cpu.png", "diff_heat.png", "diff_legend.png", "gpu.png"]


@pytest.fixture
def toon(tmp_path) -> Path:
    """A copy of examples/toon at 64x64; returns its scene file."""
    for name in ("toon.frag", "toon.py", "scene.toml"):
        shutil.copy(EXAMPLES / "toon" / name, tmp_path / name)
    scene = tmp_path / "scene.toml"
    scene.write_text("[image]\nwidth = 64\nheight = 64\n" + scene.read_text())
    return scene


def _session(scene: Path, lines: list, **kw) -> Session:
    return Session(scene, lambda: load_scene(scene), scene.parent / "out", echo=lines.append, **kw)


def test_once_renders_checks_and_writes_the_latest_images(capsys, toon):
    out = toon.parent / "out"
    assert main(["watch", str(toon), "--once", "-o", str(out)]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert " PASS max_abs " in line and " nfail 0 gpu " in line and " ms cpu " in line
    assert sorted(p.name for p in out.iterdir()) == IMAGES


def test_an_error_keeps_the_last_good_images_and_a_fix_renders_again(toon):
    frag = toon.parent / "toon.frag"
    good = frag.read_text()
    lines = []
    session = _session(toon, lines)

    def edits():
        frag.write_text(good.replace("float k = floor(t);", "float k = floor(t)"))  # a syntax error on line 27
        yield {("modified", str(frag))}
        frag.write_text(good)
        yield {("modified", str(frag))}
        toon.unlink()
        yield {("deleted", str(toon))}

    shown = []  # the images after each run

    def remember(line):
        lines.append(line)
        shown.append({name: (session.out_dir / name).read_bytes() for name in IMAGES})

    session.echo = remember
    status = watch(session, edits())
    assert status == 2 and len(lines) == 4
    assert " PASS " in lines[0] and " PASS " in lines[2]
    first_time = lines[0].split()[0]
    assert f"ERROR {frag}:" in lines[1] and ": error: syntax error" in lines[1]
    assert lines[1].endswith(f"(showing the result of {first_time})")
    assert f"ERROR {toon}: cannot read scene file" in lines[3]
    assert shown[1] == shown[0] and shown[3] == shown[2]  # an error leaves the last good images


def test_the_watched_files_are_the_scene_the_twin_and_the_users_glsl(toon):
    session = _session(toon, [])
    session.run()
    folder = toon.parent.resolve()
    assert session.files == {folder / "scene.toml", folder / "toon.py", folder / "toon.frag"}  # not phong.vert


def test_a_save_is_seen_through_watchfiles(toon):
    lines = []
    first = threading.Event()
    stop = threading.Event()
    session = _session(toon, [])

    def echo(line):
        lines.append(line)
        first.set()

    session.echo = echo

    def save():
        first.wait(60)
        toon.write_text(toon.read_text().replace("u_bands = 4.0", "u_bands = 3.0"))
        stop.wait(60)  # a watcher that never sees the save ends the test instead of hanging it
        stop.set()

    saver = threading.Thread(target=save, daemon=True)
    saver.start()
    watch(session, file_changes(session, stop), runs=2)
    stop.set()
    saver.join()
    assert len(lines) == 2 and all(" PASS " in line for line in lines)


def test_a_sweep_writes_its_frames_and_a_contact_sheet(capsys, toon):
    out = toon.parent / "out"
    assert main(["watch", str(toon), "--once", "-o", str(out), "--sweep", "u_bands=2:5:lin:4"]) == 0
    line = capsys.readouterr().out
    assert "sweep u_bands x4: 0 failed" in line
    names = sorted(p.name for p in (out / "sweep").iterdir())
    assert names[-1] == "contact_sheet.png" and len(names) == 9 and "03_u_bands=5_gpu.png" in names


def test_a_sweep_sets_the_exponent_a_typed_uniform_or_a_define(toon):
    scene = load_scene(toon)
    assert Sweep.parse("u_n=1:1000:log:4").scene(scene, 10.0).material.n == 10.0
    assert Sweep.parse("u_n=1:1000:log:4").values == pytest.approx((1.0, 10.0, 100.0, 1000.0))
    assert dict(Sweep.parse("u_bands=1:4:lin:4").scene(scene, 2.0).uniforms)["u_bands"] == 2.0
    assert dict(Sweep.parse("EDGE=0:1:lin:2").scene(scene, 0.25).defines) == {"EDGE": "0.25"}


@pytest.mark.parametrize("spec, expected", [
    ("u_n=1:1000", "expected NAME=LO:HI:log|lin:N such as u_n=1:1000:log:9"),
    ("u_n=0:1000:log:9", "a log sweep needs LO and HI > 0"),
    ("u_n=1:x:lin:9", "LO and HI must be numbers"),
    ("u_n=1:2:lin:1", "N from 2 to 64"),
])
def test_a_bad_sweep_exits_2_with_one_line(capsys, toon, spec, expected):
    assert main(["watch", str(toon), "--once", "--sweep", spec, "-o", str(toon.parent / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err
    assert not (toon.parent / "out").exists()


SHADERS = Path(__file__).resolve().parent.parent / "shaders"


@pytest.fixture
def edge_scene(tmp_path) -> Path:
    """Generated scene 49 at 512x512: an edge pixel whose GPU value only a neighbouring
    triangle's edge fragment accounts for (check's rule; watch rendered without them and failed it)."""
    from phongref.seed.generated import generated_scene, to_toml

    path = tmp_path / "scene.toml"
    path.write_text(to_toml(generated_scene(49, size=512)))
    return path


def test_watch_passes_a_scene_check_passes_by_the_edge_fragments(capsys, edge_scene):
    assert main(["check", str(edge_scene)]) == 0
    capsys.readouterr()
    assert main(["watch", str(edge_scene), "--once", "-o", str(edge_scene.parent / "out")]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert " PASS " in line and " nfail 0 " in line


def test_a_wrong_shader_fails_check_and_watch_alike(capsys, edge_scene):
    frag = edge_scene.parent / "bright.frag"
    source = (SHADERS / "gouraud.frag").read_text()
    frag.write_text(source.replace("vec4(v_intensity, 1.0)", "vec4(v_intensity * 1.01, 1.0)"))
    assert main(["check", str(edge_scene), "--frag", str(frag)]) == 1
    capsys.readouterr()
    assert main(["watch", str(edge_scene), "--once", "--frag", str(frag), "-o", str(edge_scene.parent / "out")]) == 1
    (line,) = capsys.readouterr().out.splitlines()
    assert " FAIL " in line


def test_watch_runs_the_case_check_runs(monkeypatch, toon):
    # One code path: whatever rule check's case applies, watch's run applies too.
    from phongref.validate import cases

    seen = []
    run_case = cases.run_case
    monkeypatch.setattr(cases, "run_case", lambda *a, **kw: seen.append(a[1]) or run_case(*a, **kw))
    assert _session(toon, []).run() is True
    assert len(seen) == 1


def test_watch_exits_as_check_does_on_an_unverified_case(capsys, tmp_path):
    # The stable form at n = 1e20: a bound too wide to show an error at the highlight's peak (on
    # the centre pixel at an odd size); check says UNVERIFIED, exit 3.
    scene = tmp_path / "wide.toml"
    scene.write_text("[image]\nwidth = 33\nheight = 33\n[material]\nn = 1e20\n"
                     "[lights]\npoints = [{ position = [0, 0, 2], ip = 1.0 }]\n")
    assert main(["check", str(scene)]) == 3
    capsys.readouterr()
    assert main(["watch", str(scene), "--once", "-o", str(tmp_path / "out")]) == 3
    (line,) = capsys.readouterr().out.splitlines()
    assert " UNVERIFIED " in line
