"""Stored references: naming, variant folders, update rules, unusable files."""

import os
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref import pipeline
from phongref.runtime.errors import InputError
from phongref.cpu_ref.output import Frame, read_image, write_image, write_pixels
from phongref.cpu_ref.scene import Scene
from phongref.cpu_ref.scene_file import load_scene
from phongref.validate import compare, references
from phongref.gpu.render import render as gpu_render
from tolerances import MEASURED_DIFF_REL, STORED_DIFF_REL

VECTORS = Path(__file__).parent / "fixtures" / "vectors"
LLVMPIPE = "llvmpipe (LLVM 15.0.6, 256 bits)"
W, H = 8, 6
NO_EDGES = np.zeros((H, W), bool)
OLD = 1_000_000_000_000_000_000  # an mtime (ns) no write in this test can produce


def _scene(**shading) -> Scene:
    return Scene(source="tiny.toml").with_overrides(image={"width": W, "height": H}, shading=shading)


def _frame(offset: float = 0.0) -> Frame:
    """A square covering the middle of the image, R, G and B ramping across it, each its own way."""
    covered = np.zeros((H, W), bool)
    covered[1:5, 2:6] = True
    ramp = np.linspace(0.1, 0.9, H * W).reshape(H, W)
    rgb = np.stack([ramp, 0.5 * ramp, 1.0 - ramp], axis=-1) + offset
    rgb = np.where(covered[..., None], rgb, 0.0)
    depth = np.where(covered, 0.5, 1.0)
    return Frame(rgb.astype(np.float32), covered.astype(np.float32), depth.astype(np.float32))


def _stored(path: Path, frame: Frame) -> tuple[bytes, int]:
    """Write a reference with an old mtime; returns its bytes and mtime to check it is left alone."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(frame, path)
    os.utime(path, ns=(OLD, OLD))
    return path.read_bytes(), path.stat().st_mtime_ns


def _rgb(path: Path) -> np.ndarray:
    pixels, channels = read_image(path)
    return pixels[..., [channels.index(c) for c in "RGB"]]


def test_reference_name_encodes_every_setting_the_command_line_overrides():
    assert references.reference_name("seed", _scene()) == "seed.phong.perspective.phong.8x6.exr"
    gouraud = _scene(model="gouraud", interpolation="screen", specular="blinn")
    assert references.reference_name("seed", gouraud) == "seed.gouraud.screen.blinn.8x6.exr"


@pytest.mark.parametrize("renderer, folder", [
    (LLVMPIPE, "llvmpipe-llvm-15.0.6-256-bits"),
    ("NVIDIA GeForce RTX 3080/PCIe/SSE2", "nvidia-geforce-rtx-3080-pcie-sse2"),
    ("AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)",
     "amd-radeon-rx-6800-radeonsi-navi21-llvm-15.0.7-drm-3.49-6.1.0"),
])
def test_variant_folder_is_the_gl_renderer_in_lower_case_with_hyphens(renderer, folder):
    assert references.variant_name(renderer) == folder


def test_a_missing_reference_is_reported_and_not_written_without_update(tmp_path):
    refs = tmp_path / "refs"
    location, = references.locate_all(refs, [("tiny", _scene())], LLVMPIPE, update=False)
    result = references.check_reference(_frame(), location, NO_EDGES)
    assert result.status == "missing" and not result.passed and result.comparison is None
    assert result.path == refs / "tiny.phong.perspective.phong.8x6.exr"
    assert result.describe() == f"reference {result.path}: missing; rerun with --update to write it"
    assert not refs.exists()


def test_update_writes_missing_and_failing_references_and_leaves_matching_ones_untouched(tmp_path):
    scenes = [("match", _scene()), ("fail", _scene()), ("new", _scene())]
    match_bytes, match_mtime = _stored(tmp_path / "match.phong.perspective.phong.8x6.exr", _frame())
    _stored(tmp_path / "fail.phong.perspective.phong.8x6.exr", _frame(offset=0.1))
    locations = references.locate_all(tmp_path, scenes, LLVMPIPE, update=True)

    results = [references.check_reference(_frame(), loc, NO_EDGES, update=True) for loc in locations]

    assert [r.status for r in results] == ["matched", "written", "written"] and all(r.passed for r in results)
    match, fail, new = results
    assert match.path.read_bytes() == match_bytes and match.path.stat().st_mtime_ns == match_mtime
    assert fail.comparison.nfail == 16 and "replaced a failing reference: nfail 16" in fail.describe()
    assert new.comparison is None and new.describe().endswith("written (was missing)")
    for result in (fail, new):
        np.testing.assert_array_equal(_rgb(result.path), _frame().rgb)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(r.path.name for r in results)  # no temporaries


def test_a_failing_reference_is_reported_and_kept_without_update(tmp_path):
    stored, mtime = _stored(tmp_path / "tiny.phong.perspective.phong.8x6.exr", _frame(offset=0.1))
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=False)
    result = references.check_reference(_frame(), location, NO_EDGES)
    assert result.status == "failed" and not result.passed
    assert result.comparison.nfail == 16 and result.comparison.max_abs == pytest.approx(0.1, rel=STORED_DIFF_REL)
    assert "FAIL nfail 16 of 16 covered pixels" in result.describe() and "--update" in result.describe()
    assert result.path.read_bytes() == stored and result.path.stat().st_mtime_ns == mtime
    with pytest.raises(InputError, match="reference exists; pass --update"):
        references.update_reference(result.path, _frame(), overwrite=False)
    assert result.path.read_bytes() == stored


def test_the_variant_folder_is_read_first_and_written_only_when_it_exists(tmp_path):
    name = "tiny.phong.perspective.phong.8x6.exr"
    shared = tmp_path / name
    _stored(shared, _frame())
    assert references.locate(tmp_path, "tiny", _scene(), LLVMPIPE) == references.Location(shared, shared)

    variant = tmp_path / "llvmpipe-llvm-15.0.6-256-bits"
    variant.mkdir()
    # The variant folder lacks the file: read DIR's, but an update goes to the variant.
    assert references.locate(tmp_path, "tiny", _scene(), LLVMPIPE) == references.Location(shared, variant / name)
    _stored(variant / name, _frame(offset=0.1))
    location = references.locate(tmp_path, "tiny", _scene(), LLVMPIPE)
    assert location == references.Location(variant / name, variant / name)
    assert references.find_reference(tmp_path, "scenes/tiny.toml", _scene(), LLVMPIPE) == variant / name
    assert references.check_reference(_frame(offset=0.1), location, NO_EDGES).status == "matched"
    # Another renderer has no folder of its own: it reads and writes DIR's.
    other = references.locate(tmp_path, "tiny", _scene(), "NVIDIA GeForce RTX 3080/PCIe/SSE2")
    assert other == references.Location(shared, shared)


def test_a_failing_shared_reference_is_replaced_in_the_variant_folder(tmp_path):
    name = "tiny.phong.perspective.phong.8x6.exr"
    shared_bytes, _ = _stored(tmp_path / name, _frame(offset=0.1))
    (tmp_path / "llvmpipe-llvm-15.0.6-256-bits").mkdir()
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    result = references.check_reference(_frame(), location, NO_EDGES, update=True)
    assert result.status == "written" and result.path == tmp_path / "llvmpipe-llvm-15.0.6-256-bits" / name
    assert (tmp_path / name).read_bytes() == shared_bytes  # other renderers keep theirs


def _wrong_size(path):
    write_image(Frame(np.zeros((3, 4, 3)), np.zeros((3, 4), np.float32), np.ones((3, 4), np.float32)), path)


def _no_alpha(path):
    write_pixels(np.zeros((H, W, 3), np.float32), ("R", "G", "B"), path)


def _truncated(path):
    write_image(_frame(), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 9 // 10])  # header intact, pixels cut off


def _not_exr(path):
    path.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:0\nsize 1\n")


def _png_renamed(path):
    write_image(_frame(), path.with_suffix(".png"))
    path.with_suffix(".png").rename(path)


def _no_depth(path):
    write_pixels(_frame().rgbaz()[..., :4], ("R", "G", "B", "A"), path)


@pytest.mark.parametrize("make, message", [
    (_wrong_size, "reference is 4x3, the scene renders 8x6"),
    (_no_alpha, "reference has channels R,G,B, lacks A"),
    (_no_depth, "reference has channels R,G,B,A, lacks Z"),
    (_truncated, "cannot read image"),
    (_not_exr, "cannot read"),
    (_png_renamed, "reference is not an OpenEXR file (its content is png)"),
])
@pytest.mark.parametrize("update", [False, True])
def test_an_unusable_reference_is_a_one_line_input_error_and_never_overwritten(tmp_path, make, message, update):
    path = tmp_path / "tiny.phong.perspective.phong.8x6.exr"
    make(path)
    before = path.read_bytes()
    with pytest.raises(InputError) as caught:  # caught before anything is rendered
        references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update)
    text = str(caught.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == [path.name]


def test_a_valid_reference_of_the_contract_layout_is_accepted(tmp_path):
    """The nearby normal case: an EXR with R, G, B, A, Z of the scene's size (as write_image writes it)."""
    path = tmp_path / "tiny.phong.perspective.phong.8x6.exr"
    write_image(_frame(), path)
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    assert references.check_reference(_frame(), location, NO_EDGES, update=True).status == "matched"
    np.testing.assert_array_equal(references.load_reference(path, (W, H)).depth, _frame().depth)


def test_a_reference_that_became_unusable_after_locate_all_is_reported_not_replaced(tmp_path):
    """The decision to write is taken again on the file as it is then: a PNG put there meanwhile is refused."""
    path = tmp_path / "tiny.phong.perspective.phong.8x6.exr"
    _stored(path, _frame(offset=0.1))
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    _png_renamed(path)
    before = path.read_bytes()
    with pytest.raises(InputError, match="reference is not an OpenEXR file"):
        references.check_reference(_frame(), location, NO_EDGES, update=True)
    assert path.read_bytes() == before


def test_locate_all_reads_every_reference_whole_before_any_is_written(tmp_path):
    scenes = [("new", _scene()), ("cut", _scene()), ("fail", _scene())]
    _truncated(tmp_path / "cut.phong.perspective.phong.8x6.exr")
    _stored(tmp_path / "fail.phong.perspective.phong.8x6.exr", _frame(offset=0.1))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(InputError, match="cut.phong.perspective.phong.8x6.exr: cannot read image"):
        references.locate_all(tmp_path, scenes, LLVMPIPE, update=True)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before

    (tmp_path / "cut.phong.perspective.phong.8x6.exr").unlink()
    locations = references.locate_all(tmp_path, scenes, LLVMPIPE, update=True)
    results = [references.check_reference(_frame(), loc, NO_EDGES, update=u)
               for loc, u in zip(locations, [True, False, True])]
    assert [r.status for r in results] == ["written", "missing", "written"]  # the second case was not trusted


def test_a_reference_written_by_another_process_since_is_compared_not_refused(tmp_path):
    """Two updates that both saw the reference missing: the second finds the first's file and matches it."""
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    other, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    assert references.check_reference(_frame(), location, NO_EDGES, update=True).status == "written"
    assert references.check_reference(_frame(), other, NO_EDGES, update=True).status == "matched"
    # A different frame meanwhile: the file is valid and failing, so it is replaced, not refused.
    replaced = references.check_reference(_frame(offset=0.1), other, NO_EDGES, update=True)
    assert replaced.status == "written" and replaced.comparison.nfail == 16


def test_a_reference_folder_that_cannot_serve_is_refused_before_rendering(tmp_path, monkeypatch):
    not_a_folder = tmp_path / "refs"
    not_a_folder.write_text("")
    for update in (False, True):
        with pytest.raises(InputError, match="refs: reference folder is not a folder"):
            references.locate_all(not_a_folder, [("tiny", _scene())], LLVMPIPE, update)
    with pytest.raises(InputError, match="cannot create reference folder"):
        references.locate_all(not_a_folder / "sub", [("tiny", _scene())], LLVMPIPE, update=True)
    with pytest.raises(InputError, match="cannot write image|does not exist"):
        references.update_reference(not_a_folder / "sub" / "x.exr", _frame(), overwrite=False)
    with monkeypatch.context() as m:  # as root, permissions cannot make a folder read-only
        m.setattr(references.os, "access", lambda path, mode: False)
        with pytest.raises(InputError, match="reference folder is not writable"):
            references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
        references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=False)  # reading needs no write access
    two = [("tiny", Scene(source="a/tiny.toml").with_overrides(image={"width": W, "height": H})),
           ("tiny", Scene(source="b/tiny.toml").with_overrides(image={"width": W, "height": H}))]
    with pytest.raises(InputError, match="a/tiny.toml and b/tiny.toml both map to reference"):
        references.locate_all(tmp_path / "new", two, LLVMPIPE, update=True)


def test_an_altered_stored_reference_fails_on_exactly_the_altered_pixels(tmp_path, gl_context):
    scene = load_scene(VECTORS / "seed_phong.toml").with_overrides(image={"width": 64, "height": 64})
    prepared = pipeline.prepare(scene)
    gpu = gpu_render(prepared, gl_context)
    cpu, geometry = pipeline.render_with_geometry(prepared)
    edge = geometry.edge_pixels(64, 64, compare.EDGE_MARGIN)
    renderer = gl_context.info["GL_RENDERER"]

    location, = references.locate_all(tmp_path, [("seed_phong", scene)], renderer, update=True)
    assert references.check_reference(gpu, location, edge, update=True).status == "written"
    same = references.check_reference(gpu, location, edge)
    assert same.status == "matched" and same.comparison.max_abs == 0.0  # float32 EXR holds the frame exactly

    stored = references.load_reference(location.read, (64, 64))
    assert np.array_equal(stored.alpha, gpu.alpha) and np.array_equal(stored.depth, gpu.depth)
    centre = stored.rgb.copy()
    assert not edge[30:33, 30:33].any() and stored.covered[30:33, 30:33].all()
    centre[30:33, 30:33] += 0.01
    write_image(Frame(centre, stored.alpha, stored.depth), location.read)
    result = references.check_reference(gpu, location, edge)
    assert result.status == "failed" and result.comparison.nfail == 9
    assert result.comparison.max_abs == pytest.approx(0.01, rel=MEASURED_DIFF_REL)
    assert result.as_json()["status"] == "failed" and result.as_json()["nfail"] == 9

    heat = references.write_comparison_images(tmp_path / "report", result.diff, gpu=gpu, reference=result.reference)
    assert heat == tmp_path / "report" / "diff_heat.png"
    assert sorted(p.name for p in heat.parent.iterdir()) == ["diff.exr", "diff_heat.png", "diff_legend.png", "gpu.exr",
                                                             "gpu.png", "reference.exr", "reference.png"]
    # The CPU frame of the same scene matches the GPU's stored frame within the threshold too.
    assert references.compare_to_reference(cpu, stored, edge)[0].passed


@pytest.mark.parametrize("channel", ["R", "A", "Z"])
def test_update_refuses_a_frame_with_nan_or_inf_in_any_channel(tmp_path, channel):
    frame = _frame()
    rgb, alpha, depth = np.array(frame.rgb), np.array(frame.alpha), np.array(frame.depth)
    {"R": rgb[..., 0], "A": alpha, "Z": depth}[channel][2, 3] = np.inf
    location, = references.locate_all(tmp_path, [("tiny", _scene())], LLVMPIPE, update=True)
    with pytest.raises(InputError, match=rf"cannot write reference: 1 pixels of the frame are NaN or Inf \(in {channel}\)"):
        references.check_reference(Frame(rgb, alpha, depth), location, NO_EDGES, update=True)
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary left
    written = references.check_reference(frame, location, NO_EDGES, update=True)  # the finite frame is stored
    assert written.status == "written" and written.path.is_file()
