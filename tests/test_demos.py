"""``phongref demos``: the demo images, the contact sheet, the highlight study,
progress output, and refusing an output folder it cannot use."""

import csv
import io
import math

import numpy as np
import pytest

from phongref.cpu_ref import pipeline
from phongref.runtime.errors import InputError
from phongref.cpu_ref.output import read_image
from phongref.cpu_ref.scene import Model
from phongref.cpu_ref.transforms import model_matrix
from phongref.gpu import render
from phongref.seed import demos, highlight

DEMO_SIZE = (64, 64)
# The highlight study at 128x128: the Phong highlight at n = 1000 still
# covers a few pixels (4), and one sweep takes well under a second on llvmpipe.
STUDY_SIZE = (128, 128)
N_IMAGES = len(demos.DEMOS) * len(demos.SHADINGS) * 2  # shadings x {exr, png}, per backend
HIGHLIGHT_FILES = {"highlight.csv", "highlight.txt", "highlight.png"}

# The half-peak area of a Phong highlight falls as 1/n: (cos t)^n > 1/2 is
# t^2 < 2 ln 2 / n for small t, an area proportional to 1/n, so 1000x over
# n = 1 ... 1000.  Pixels quantize the tail (4 px at n = 1000, 128x128):
# measured 161x to 156x over the three rotations.
PHONG_SHRINK_MIN = 100.0
# Strictly decreasing down to this area; below it the highlight is a few
# pixel centres, symmetric about the mirror point, and neighbouring n can
# cover the same ones (measured tail at 128x128: 12, 4, 4, 4, 4 px).
PHONG_STRICT_MIN_PX = 16
# The Phong highlight shrinks but keeps its height: its peak is Ks * Ip at
# the mirror point, less what the pixel grid misses of it (the nearest pixel
# centre is up to 0.7 px away).  Measured at 128x128, n <= 100: 0.86 Ks Ip.
PHONG_PEAK_MIN = 0.8
PHONG_PEAK_N_MAX = 100.0
# While a Gouraud highlight exists its shape is the vertex interpolation's,
# whatever n: measured spread of the half-peak area over the sweep, 128x128:
# 0 % with no rotation, 4.5 % oblique (one vertex's share changes with n).
GOURAUD_AREA_SPREAD = 0.10
# Gouraud's highlight must exist at several n for the spread to mean anything
# (measured: n = 1 to 10, five sweep values, with no rotation; six oblique).
GOURAUD_LIT_MIN = 5
# ...and it is gone by n = 100 (measured: below PEAK_FLOOR from n = 17.8 with
# no rotation, 31.6 oblique) while Phong's is not.
GOURAUD_GONE_N = 100.0
# GPU and CPU areas may differ where a pixel's specular is within the
# backends' difference (phongref.validate.compare.DEFAULT_THRESHOLD bounds it; measured
# 2e-5) of a level: a thin ring of the contour.  Measured: 1 pixel.
AREA_AGREEMENT_PX = 2
AREA_AGREEMENT_FRACTION = 0.01


# ---------------------------------------------------------------------------
# The highlight study
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def study(gl_context):
    base = demos.HIGHLIGHT_BASE.scene("phong", STUDY_SIZE)
    return highlight.sweep(lambda prepared: render.render(prepared, gl_context), base)


def _by_rotation(rows, name):
    chosen = [r for r in rows if r.rotation.name == name]
    assert [r.n for r in chosen] == list(highlight.SWEEP_N)
    return chosen


def test_sweep_spans_n_1_to_1000_log_spaced():
    n = np.array(highlight.SWEEP_N)
    assert n[0] == 1.0 and math.isclose(n[-1], 1000.0) and len(n) >= 10
    ratios = n[1:] / n[:-1]
    assert np.allclose(ratios, ratios[0])


def test_face_on_rotation_turns_a_face_to_the_eye():
    face_normal = np.array([1.0, 0.0, highlight.PHI]) / math.hypot(1.0, highlight.PHI)
    rotation = next(r for r in highlight.ROTATIONS if r.name == "face-on")
    turned = model_matrix(Model(rotate=rotation.rotate))[:3, :3] @ face_normal
    assert np.allclose(turned, [0.0, 0.0, 1.0], atol=1e-12)


def test_measure_counts_pixels_above_each_level():
    spec = np.array([[0.0, 0.001, 0.005], [0.1, 0.26, 0.4]])
    found = highlight.measure(spec, level=0.25)
    assert found == highlight.Highlight(peak=0.4, relative=2, absolute=2, visible=4)


def test_measure_finds_no_relative_highlight_below_the_peak_floor():
    spec = np.array([[0.0, 0.4 * highlight.PEAK_FLOOR, 0.9 * highlight.PEAK_FLOOR]])
    assert highlight.measure(spec, level=0.25).relative == 0


@pytest.mark.parametrize("rotation", [r.name for r in highlight.ROTATIONS])
def test_phong_highlight_shrinks_as_n_grows(study, rotation):
    rows = _by_rotation(study, rotation)
    area = np.array([r.phong.relative for r in rows])
    assert np.all(np.diff(area) <= 0), area
    assert np.all(np.diff(area[area >= PHONG_STRICT_MIN_PX]) < 0), area
    assert area[0] >= PHONG_SHRINK_MIN * area[-1] > 0, area


@pytest.mark.parametrize("rotation", [r.name for r in highlight.ROTATIONS])
def test_phong_highlight_keeps_its_height_as_it_shrinks(study, rotation):
    ks_ip = highlight.absolute_level(demos.HIGHLIGHT_BASE.scene("phong", STUDY_SIZE)) / highlight.ABSOLUTE_FRACTION
    peaks = [r.phong.peak for r in _by_rotation(study, rotation) if r.n <= PHONG_PEAK_N_MAX]
    assert min(peaks) >= PHONG_PEAK_MIN * ks_ip, peaks


@pytest.mark.parametrize("rotation", ["none", "oblique"])
def test_gouraud_highlight_keeps_its_area_until_it_vanishes(study, rotation):
    rows = _by_rotation(study, rotation)
    lit = [r for r in rows if r.gouraud.peak >= highlight.PEAK_FLOOR]
    assert len(lit) >= GOURAUD_LIT_MIN
    assert lit == rows[:len(lit)]  # lit from n = 1 up to some n, dark after
    area = np.array([r.gouraud.relative for r in lit])
    assert area.max() - area.min() <= GOURAUD_AREA_SPREAD * area[0], area
    assert all(r.gouraud.relative == 0 and r.gouraud.visible == 0 for r in rows if r.n >= GOURAUD_GONE_N)
    assert all(r.phong.relative > 0 for r in rows)


def test_gouraud_shows_no_highlight_when_a_face_is_head_on(study):
    # The mirror point is the face's centre; at every vertex R.V <= 0.
    assert all(r.gouraud.peak == 0.0 for r in _by_rotation(study, "face-on"))


def test_gouraud_highlight_fades_where_phong_stays_above_the_absolute_level(study):
    for rotation in highlight.ROTATIONS:
        rows = _by_rotation(study, rotation.name)
        assert all(r.gouraud.absolute == 0 for r in rows if r.n >= 10.0)
        assert all(r.phong.absolute > 0 for r in rows if r.n <= PHONG_PEAK_N_MAX)


def test_highlight_areas_agree_between_gpu_and_cpu(study):
    base = demos.HIGHLIGHT_BASE.scene("phong", STUDY_SIZE)
    cpu = highlight.sweep(pipeline.render, base)
    for g, c in zip(study, cpu):
        for shading in highlight.SHADINGS:
            for field in ("relative", "absolute", "visible"):
                a, b = getattr(g.shading(shading), field), getattr(c.shading(shading), field)
                assert abs(a - b) <= max(AREA_AGREEMENT_PX, AREA_AGREEMENT_FRACTION * b), (g, c)


# ---------------------------------------------------------------------------
# write_demos
# ---------------------------------------------------------------------------


def _image_names(backends):
    return {f"{d.label}_{s}_{b}.{ext}" for d in demos.DEMOS for s in demos.SHADINGS for b in backends
            for ext in ("exr", "png")}


@pytest.fixture(scope="module")
def demo_dir(gl_context, tmp_path_factory):
    out = tmp_path_factory.mktemp("demos") / "out"
    written = demos.write_demos(out, "both", DEMO_SIZE, echo=False)
    return out, written


def test_write_demos_writes_every_image_the_sheet_and_the_highlight_study(demo_dir):
    out, written = demo_dir
    expected = _image_names(("cpu", "gpu")) | {demos.SHEET_NAME} | HIGHLIGHT_FILES
    assert len(expected) == 2 * N_IMAGES + 1 + len(HIGHLIGHT_FILES)
    assert {p.name for p in out.iterdir()} == expected  # no staging folder left
    assert sorted(written) == sorted(out / name for name in expected)
    pixels, channels = read_image(out / "E_phong_gpu.exr")
    assert channels == ("R", "G", "B", "A", "Z") and pixels.shape == (*DEMO_SIZE[::-1], 5)
    pixels, channels = read_image(out / "E_phong_gpu.png")
    assert channels == ("R", "G", "B", "A") and pixels.shape == (*DEMO_SIZE[::-1], 4)


def _assert_sheet_shows(out, shown, columns):
    """Rows A to H; the first two columns are the demo PNGs, pixel for pixel."""
    sheet, channels = read_image(out / demos.SHEET_NAME)
    layout = demos.SheetLayout(*DEMO_SIZE, columns)
    assert channels == ("R", "G", "B") and sheet.shape == (layout.height, layout.width, 3)
    W, H = DEMO_SIZE
    for row, demo in enumerate(demos.DEMOS):
        for column, shading in enumerate(demos.SHADINGS):
            top, left = layout.tile(row, column)
            png, _ = read_image(out / f"{demo.label}_{shading}_{shown}.png")
            assert np.array_equal(sheet[top:top + H, left:left + W], png[..., :3]), (demo.label, shading)


def test_contact_sheet_shows_gpu_images_and_their_diffs(demo_dir):
    _assert_sheet_shows(demo_dir[0], "gpu", columns=4)


@pytest.mark.parametrize("backend, columns", [("gpu", 4), ("cpu", 2)])
def test_one_backend_writes_its_images_and_a_sheet_of_them(gl_context, tmp_path, backend, columns):
    demos.write_demos(tmp_path, backend, DEMO_SIZE, echo=False)
    assert {p.name for p in tmp_path.iterdir()} == _image_names((backend,)) | {demos.SHEET_NAME} | HIGHLIGHT_FILES
    _assert_sheet_shows(tmp_path, backend, columns)


def test_highlight_table_and_plot_are_written(demo_dir):
    out, _ = demo_dir
    with open(out / "highlight.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(highlight.ROTATIONS) * len(highlight.SWEEP_N)
    assert {r["rotation"] for r in rows} == {r.name for r in highlight.ROTATIONS}
    assert {f"{s}_{f}" for s in highlight.SHADINGS for f in highlight.FIELDS} <= set(rows[0])
    assert [float(r["n"]) for r in rows[:len(highlight.SWEEP_N)]] == pytest.approx(highlight.SWEEP_N, rel=1e-5)
    text = (out / "highlight.txt").read_text()
    assert all(f"rotation {r.name}" in text for r in highlight.ROTATIONS)
    plot, channels = read_image(out / "highlight.png")
    assert channels == ("R", "G", "B", "A") and plot.shape == (800, 1100, 4)


def test_write_demos_prints_only_the_table_when_stderr_is_not_a_terminal(gl_context, tmp_path, capfd):
    demos.write_demos(tmp_path, "gpu", DEMO_SIZE)
    out, err = capfd.readouterr()
    assert err == ""
    assert out == (tmp_path / "highlight.txt").read_text()


def test_write_demos_is_silent_without_echo(tmp_path, capfd):
    demos.write_demos(tmp_path, "cpu", DEMO_SIZE, echo=False)
    assert capfd.readouterr() == ("", "")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_is_drawn_on_a_terminal(tmp_path, monkeypatch, capfd):
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    monkeypatch.delenv("CI", raising=False)  # a user's terminal, even when the suite runs in CI
    monkeypatch.setenv("TERM", "xterm")
    demos.write_demos(tmp_path, "cpu", DEMO_SIZE, echo=False)
    assert "phongref demos" in terminal.getvalue()
    assert capfd.readouterr() == ("", "")


def test_output_folder_under_a_regular_file_is_refused_and_nothing_written(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep")
    with pytest.raises(InputError) as exc:
        demos.write_demos(blocker / "out", "cpu", DEMO_SIZE, echo=False)
    message = str(exc.value)
    assert "\n" not in message and str(blocker / "out") in message
    assert [p.name for p in tmp_path.iterdir()] == ["file"] and blocker.read_text() == "keep"


def test_output_path_that_is_a_file_is_refused(tmp_path):
    target = tmp_path / "out"
    target.write_text("keep")
    with pytest.raises(InputError, match="cannot create or write output folder"):
        demos.write_demos(target, "cpu", DEMO_SIZE, echo=False)
    assert target.read_text() == "keep"


@pytest.mark.parametrize("existing", [False, True])
def test_failure_midway_leaves_the_output_folder_as_it_was(tmp_path, monkeypatch, existing):
    out = tmp_path / "out"
    if existing:
        out.mkdir()
        (out / "keep.txt").write_text("keep")

    def fail(*args, **kwargs):
        raise InputError("interrupted")

    monkeypatch.setattr(highlight, "sweep", fail)  # after every image is written
    with pytest.raises(InputError, match="interrupted"):
        demos.write_demos(out, "cpu", DEMO_SIZE, echo=False)
    if existing:
        assert [p.name for p in out.iterdir()] == ["keep.txt"]
    else:
        assert not out.exists()


def test_unknown_backend_is_refused(tmp_path):
    with pytest.raises(InputError, match="backend"):
        demos.write_demos(tmp_path / "out", "vulkan", DEMO_SIZE)
    assert not (tmp_path / "out").exists()


def test_demo_images_carry_provenance(demo_dir):
    import OpenImageIO as oiio

    import phongref
    from phongref.cpu_ref.provenance import CPU_RENDERER

    out, _ = demo_dir
    for name, renderer in (("E_phong_gpu.exr", "llvmpipe"), ("E_phong_cpu.exr", CPU_RENDERER)):
        spec = oiio.ImageInput.open(str(out / name)).spec()
        assert spec.getattribute("phongref:version") == phongref.__version__
        assert renderer in spec.getattribute("phongref:renderer")
        assert len(spec.getattribute("phongref:scene_sha256")) == 64
    gpu = oiio.ImageInput.open(str(out / "E_phong_gpu.exr")).spec()
    assert len(gpu.getattribute("phongref:shader_sha256")) == 64
