"""Provenance: every EXR phongref writes names its version, renderer, scene and shaders."""

import re
import shutil
from pathlib import Path

import pytest

import phongref
from phongref.cli import main
from phongref.cpu_ref.provenance import CPU_RENDERER, scene_canonical, scene_digest
from phongref.cpu_ref.scene_file import load_scene
from phongref.gpu.programs import shader_digest

SHADERS = Path(__file__).parent.parent / "shaders"
SCENE = "[image]\nwidth = 24\nheight = 24\n"
TRIANGLE_OBJ = "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n"
HEX64 = re.compile(r"^[0-9a-f]{64}$")


def header(path: Path) -> dict[str, str]:
    """The string attributes of an image file's header, read with OpenImageIO."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return {a.name: a.value for a in inp.spec().extra_attribs if isinstance(a.value, str)}
    finally:
        inp.close()


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code in (0, 1), err
    return code, out


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENE)
    return path


def test_render_writes_version_renderer_and_digests(scene, tmp_path, capsys):
    frag = tmp_path / "mine.frag"
    frag.write_text((SHADERS / "phong.frag").read_text() + "\n// a comment changes the source\n")
    for backend in ("cpu", "gpu"):
        run(capsys, "render", scene, "--backend", backend, "-o", tmp_path / f"{backend}.exr")
    run(capsys, "render", scene, "--backend", "gpu", "--frag", frag, "-o", tmp_path / "user.exr")
    run(capsys, "render", scene, "--backend", "gpu", "--specular", "blinn", "-o", tmp_path / "blinn.exr")
    cpu, gpu, user, blinn = (header(tmp_path / f"{n}.exr") for n in ("cpu", "gpu", "user", "blinn"))
    digest = scene_digest(load_scene(scene))
    for h in (cpu, gpu, user):
        assert h["phongref:version"] == phongref.__version__ and h["Software"] == f"phongref {phongref.__version__}"
        assert h["phongref:scene_sha256"] == digest and HEX64.match(digest)
    assert cpu["phongref:renderer"] == CPU_RENDERER and cpu["phongref:cpu_options"] == "triangles/float64/direct"
    assert "phongref:shader_sha256" not in cpu
    assert "llvmpipe" in gpu["phongref:renderer"]
    assert gpu["phongref:shader_sha256"] == shader_digest(load_scene(scene)) and HEX64.match(gpu["phongref:shader_sha256"])
    assert user["phongref:shader_sha256"] == shader_digest(load_scene(scene), frag=frag) != gpu["phongref:shader_sha256"]
    # blinn is a define in the same files, and a setting of the scene: both digests change
    assert blinn["phongref:shader_sha256"] != gpu["phongref:shader_sha256"]
    assert blinn["phongref:scene_sha256"] != digest


def test_the_scene_digest_is_of_its_content_not_of_where_it_lies(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for folder in ("a", "b"):
        (tmp_path / folder / "m.obj").write_text(TRIANGLE_OBJ)
        (tmp_path / folder / "s.toml").write_text(SCENE + '[model]\nmesh = "m.obj"\n')
    a, b = (load_scene(tmp_path / f / "s.toml") for f in ("a", "b"))
    assert a.model.mesh != b.model.mesh and a.source != b.source
    assert scene_digest(a) == scene_digest(b)
    assert str(tmp_path) not in scene_canonical(a)
    (tmp_path / "b" / "m.obj").write_text(TRIANGLE_OBJ.replace("v 0 1 0", "v 0 2 0"))
    assert scene_digest(a) != scene_digest(load_scene(tmp_path / "b" / "s.toml"))
    assert scene_digest(a) != scene_digest(a.with_overrides(material={"ks": 0.25}))


def test_check_report_folders_and_stored_references_carry_provenance(scene, tmp_path, capsys):
    source = (SHADERS / "phong.frag").read_text()
    frag = tmp_path / "wrong.frag"
    frag.write_text(source.replace("vec3 N = interpolated_normal(v_normal);", "vec3 N = v_normal;"))
    report = tmp_path / "report"
    code, _ = run(capsys, "check", scene, "--frag", frag, "--report", report)
    assert code == 1
    folder, = (p for p in report.iterdir() if p.is_dir())
    gpu, cpu, diff = (header(folder / f"{n}.exr") for n in ("gpu", "cpu", "diff"))
    digest = scene_digest(load_scene(scene))
    assert {h["phongref:scene_sha256"] for h in (gpu, cpu, diff)} == {digest}
    assert {h["phongref:version"] for h in (gpu, cpu, diff)} == {phongref.__version__}
    assert gpu["phongref:shader_sha256"] == shader_digest(load_scene(scene), frag=frag)
    assert cpu["phongref:renderer"] == CPU_RENDERER and diff["phongref:image"] == "|gpu - cpu|"

    refs = tmp_path / "refs"
    assert run(capsys, "check", scene, "--references", refs, "--update")[0] == 0
    stored, = refs.iterdir()
    h = header(stored)
    assert h["phongref:scene_sha256"] == digest and "llvmpipe" in h["phongref:renderer"]
    assert h["phongref:shader_sha256"] == shader_digest(load_scene(scene))


def test_a_stored_reference_copied_into_a_report_keeps_its_provenance(scene, tmp_path, capsys):
    refs = tmp_path / "refs"
    assert run(capsys, "check", scene, "--references", refs, "--update")[0] == 0
    stored, = refs.iterdir()
    original = header(stored)
    other = tmp_path / "other.toml"
    shutil.copy(scene, other)
    shutil.copy(stored, refs / stored.name.replace("s.", "other.", 1))
    # The other scene, brighter: its GPU frame no longer matches the copied reference.
    other.write_text(SCENE + "[lights]\nia = 1.5\n")
    report = tmp_path / "report"
    assert run(capsys, "check", other, "--references", refs, "--report", report)[0] == 1
    folder, = report.glob("*_reference")
    copied = header(folder / "reference.exr")
    assert copied["phongref:scene_sha256"] == original["phongref:scene_sha256"]
    assert copied["phongref:image"] == f"stored reference {refs / stored.name.replace('s.', 'other.', 1)}"
    assert header(folder / "gpu.exr")["phongref:scene_sha256"] == scene_digest(load_scene(other))
