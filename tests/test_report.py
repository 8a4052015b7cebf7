"""The HTML report: one self-contained page, failures first, checked in a real browser."""

import base64
import dataclasses
import os
import subprocess
from html import escape
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref.output import png_bytes, read_image
from phongref.cpu_ref.pipeline import CpuOptions
from phongref.cpu_ref.scene import Image, Scene
from phongref.validate import compare
from phongref.validate.cases import run_case
from phongref.validate.report import write_html_report

SHADERS = Path(__file__).parent.parent / "shaders"
CHROMIUM = Path("/usr/bin/chromium")
BROWSER_TIMEOUT_S = 60
WINDOW = (1200, 1600)
THRESHOLDS = {"threshold": compare.DEFAULT_THRESHOLD, "edge_margin": compare.EDGE_MARGIN}
# Strings from scenes and drivers that HTML must not take for markup.
HOSTILE_SCENE = 'scenes/<img src=x onerror="alert(1)">&co.toml'
HOSTILE_RENDERER = "llvmpipe <script>alert('r')</script>"
# The browser shows an 8-bit PNG pixel as it is: an sRGB image on an sRGB
# screenshot, no colour management, nearest-neighbour magnification.
SCREEN_TOL = 1


@pytest.fixture(scope="module")
def results(gl_context, tmp_path_factory):
    """[a passing case, a failing one] at 48x48: the failing Phong shader skips
    renormalizing the interpolated normal."""
    frag = tmp_path_factory.mktemp("shaders") / "no_renormalize.frag"
    source = (SHADERS / "phong.frag").read_text()
    frag.write_text(source.replace("vec3 N = interpolated_normal(v_normal);", "vec3 N = v_normal;"))
    assert frag.read_text() != source
    scene = Scene(image=Image(48, 48))
    good = run_case(Path(HOSTILE_SCENE), scene, gl_context, CpuOptions(), None, None, compare.DEFAULT_THRESHOLD)
    good = dataclasses.replace(good, case=dataclasses.replace(good.case, renderer=HOSTILE_RENDERER))
    bad = run_case(Path("no_renormalize.toml"), scene, gl_context, CpuOptions(), None, frag, compare.DEFAULT_THRESHOLD)
    assert good.case.comparison.passed and not bad.case.comparison.passed
    return [good, bad]


class _Tags(HTMLParser):
    """Every start tag of a document, in order, with its attributes."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def by_id(self) -> dict[str, dict]:
        return {attrs["id"]: attrs for _, attrs in self.tags if "id" in attrs}


def _decode_png(uri: str, tmp_path: Path) -> np.ndarray:
    prefix = "data:image/png;base64,"
    assert uri.startswith(prefix)
    path = tmp_path / "decoded.png"
    path.write_bytes(base64.b64decode(uri[len(prefix):]))
    pixels, _ = read_image(path)
    return np.rint(pixels * 255).astype(np.uint8)


def _chromium(tmp_path: Path, page: Path, mode: str) -> str:
    """Run headless Chromium on a page with one mode (--dump-dom, --screenshot=...); its stdout."""
    profile = tmp_path / f"profile-{mode.lstrip('-').split('=')[0]}"
    command = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--hide-scrollbars", "--force-device-scale-factor=1", f"--user-data-dir={profile}",
               f"--window-size={WINDOW[0]},{WINDOW[1]}", mode, page.as_uri()]
    done = subprocess.run(command, capture_output=True, text=True, timeout=BROWSER_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_report_lists_failures_first_with_lossless_embedded_images_and_escaped_text(results, tmp_path):
    good, bad = results
    path = write_html_report(tmp_path / "report", results, THRESHOLDS)
    assert path == tmp_path / "report" / "index.html"
    page = path.read_text(encoding="utf-8")
    tags = _Tags(page)

    # Failures first, in the summary and in the sections; numbers keep the run order.
    assert [a["id"] for t, a in tags.tags if t == "section"] == ["case-2", "case-1"]
    assert [a["href"] for t, a in tags.tags if t == "a"] == ["#case-2", "#case-2", "#case-1", "#case-1"]
    assert page.index("FAIL</a>") < page.index("PASS</a>")
    assert "<title>phongref check: 1 failed, 1 passed</title>" in page

    # Self-contained: every image is an inline PNG, nothing is fetched.
    images = [a for t, a in tags.tags if t == "img"]
    assert images and all(a.get("src", "data:image/png;base64,").startswith("data:image/png;base64,") for a in images)
    assert not [t for t, a in tags.tags if t in ("link", "iframe", "object", "embed") or (t == "script" and "src" in a)]
    assert "http:" not in page and "https:" not in page and "file:" not in page

    # Full size and lossless: the contract's 8-bit PNG and the heat map, exactly.
    ids = tags.by_id()
    np.testing.assert_array_equal(_decode_png(ids["gpu-2"]["src"], tmp_path), png_bytes(bad.gpu))
    np.testing.assert_array_equal(_decode_png(ids["cpu-1"]["src"], tmp_path), png_bytes(good.cpu))
    heat = np.rint(compare.heat_map(bad.diff) * 255).astype(np.uint8)
    np.testing.assert_array_equal(_decode_png(ids["diff-2"]["src"], tmp_path), heat)

    # Metrics and thresholds per case.
    c = bad.case.comparison
    for key, value in [("covered", c.covered), ("coverage_mismatch", 0), ("nonfinite", 0), ("nfail", c.nfail),
                       ("max_abs", f"{c.max_abs:.4g}"), ("psnr", f"{c.psnr:.4g}"), ("gpu_ms", f"{bad.case.gpu_ms:.4g}"),
                       ("max_at", f"({c.max_x}, {c.max_y}, {c.max_channel})"),
                       ("threshold", "0.001"), ("edge_margin", f"{compare.EDGE_MARGIN:.4g}")]:
        assert f"<dt>{key}</dt><dd>{value}</dd>" in page
    assert "phong / perspective" in page and "48&times;48" in page

    # Scene paths and renderer strings are text, never markup.
    assert HOSTILE_SCENE not in page and escape(HOSTILE_SCENE) in page
    assert "<script>alert" not in page and escape(HOSTILE_RENDERER) in page


def test_a_headless_browser_shows_every_image_at_its_grey_levels(results, tmp_path):
    good, bad = results
    page = write_html_report(tmp_path / "report", results, THRESHOLDS)

    # After load, the page's script records each image's decoded size and place.
    dom = _Tags(_chromium(tmp_path, page, "--dump-dom"))
    body = next(a for t, a in dom.tags if t == "body")
    assert body.get("data-loaded") == "true"
    images = [a for t, a in dom.tags if t == "img"]
    assert len(images) == 10  # per case: GPU, CPU, heat map, its scale, the flip view
    assert all(a["data-natural"] != "0x0" for a in images)
    ids = dom.by_id()
    for name in ("gpu-2", "cpu-2", "diff-2", "gpu-1", "cpu-1", "diff-1"):
        assert ids[name]["data-natural"] == "48x48"

    shot_path = tmp_path / "shot.png"
    _chromium(tmp_path, page, f"--screenshot={shot_path}")
    shot, _ = read_image(shot_path)
    shot = np.rint(shot[..., :3] * 255).astype(int)
    assert shot.shape[:2] == (WINDOW[1], WINDOW[0])

    def on_screen(name: str) -> np.ndarray:
        """(48, 48, 3) the screenshot at the centre of each displayed image pixel."""
        x, y, w, h = (int(v) for v in ids[name]["data-rect"].split(","))
        assert x + w <= WINDOW[0] and y + h <= WINDOW[1], f"{name} lies outside the screenshot"
        cols = (x + (np.arange(48) + 0.5) * w / 48).astype(int)
        rows = (y + (np.arange(48) + 0.5) * h / 48).astype(int)
        return shot[rows[:, None], cols[None, :]]

    for name, frame in [("gpu-2", bad.gpu), ("cpu-2", bad.cpu)]:
        expected = png_bytes(frame)[..., :3].astype(int)
        covered = frame.covered
        assert np.abs(on_screen(name)[covered] - expected[covered]).max() <= SCREEN_TOL
        assert len(np.unique(expected[covered])) > 10  # a shaded image, not a blank one
    heat = np.rint(compare.heat_map(bad.diff) * 255).astype(int)
    assert np.abs(on_screen("diff-2") - heat).max() <= SCREEN_TOL
    # The failing case's GPU and CPU images differ on screen, not only in the file.
    assert np.abs(on_screen("gpu-2") - on_screen("cpu-2")).max() > 20


def test_clicking_or_pressing_f_flips_the_full_size_view_between_gpu_and_cpu(results, tmp_path):
    page = write_html_report(tmp_path / "report", results, THRESHOLDS)
    # Drive the first (failing) case's flip view as a user would, then write what it showed into the DOM.
    probe = """<script>
window.addEventListener("load", () => {
  const view = document.querySelector(".flip"), img = view.querySelector(".view img");
  const gpu = document.getElementById(view.dataset.gpu).src, cpu = document.getElementById(view.dataset.cpu).src;
  const seen = [];
  const look = () => seen.push(img.dataset.shown + "=" + (img.src === gpu ? "gpu" : img.src === cpu ? "cpu" : "?")
                               + "@" + Math.round(img.getBoundingClientRect().width));
  look();
  view.querySelector(".view").click(); look();
  document.dispatchEvent(new KeyboardEvent("keydown", {key: "f"})); look();
  view.querySelector('button[data-zoom="2"]').click(); look();
  document.body.dataset.seen = seen.join(" ");
});
</script>
</body>"""
    driven = tmp_path / "report" / "driven.html"
    driven.write_text(page.read_text(encoding="utf-8").replace("</body>", probe))
    body = next(a for t, a in _Tags(_chromium(tmp_path, driven, "--dump-dom")).tags if t == "body")
    # 48 px magnified 16x by default; the zoom buttons set whole factors.
    assert body["data-seen"] == "GPU=gpu@768 CPU=cpu@768 GPU=gpu@768 GPU=gpu@96"


def test_the_report_is_replaced_atomically(results, tmp_path, monkeypatch):
    report = tmp_path / "new" / "report"
    first = write_html_report(report, results[:1], THRESHOLDS)
    assert "<title>phongref check: 0 failed, 1 passed</title>" in first.read_text()
    mask = os.umask(0)
    os.umask(mask)
    assert first.stat().st_mode & 0o777 == 0o666 & ~mask

    real_replace = os.replace

    def interrupted(src, dst):
        """The rename of index.html fails; the PNGs encoded before it are written as usual."""
        if Path(dst).name == "index.html":
            raise OSError("interrupted")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(OSError, match="interrupted"):
        write_html_report(report, results, THRESHOLDS)
    assert [p.name for p in report.iterdir()] == ["index.html"]
    assert first.read_text().startswith("<!DOCTYPE html>") and first.read_text().endswith("</html>\n")
    assert "<title>phongref check: 0 failed, 1 passed</title>" in first.read_text()  # the old page, whole

    monkeypatch.undo()
    write_html_report(report, results, THRESHOLDS)
    assert [p.name for p in report.iterdir()] == ["index.html"]
    assert "<title>phongref check: 1 failed, 1 passed</title>" in first.read_text()
