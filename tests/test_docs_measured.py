"""The documentation's measured tables: docs/_ext reads the scripts' JSON, and what is not there fails.

The pages' tables and the numbers their prose quotes are generated from
docs/measured/*.json at build time; these tests hold the reading and the
computing to small hand-made runs, and a build that names a missing key to
failing (Sphinx and MyST are in the test extra).
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import measured_data  # noqa: E402
import measured_verdict  # noqa: E402,F401  (registers the verdict studies' views)
import measured_views  # noqa: E402,F401  (registers the views)
from measured_data import MeasuredError, Run  # noqa: E402
from phongref.seed import suite  # noqa: E402


def _sweep() -> dict:
    """Three levels: Phong's error falls 4x then 2x a level, Gouraud's 4x then 2x from twice Phong's."""
    header = {"study": "tradeoff", "options": {"sizes": "64"}, "started": "2026-01-01T10:00:00+00:00",
              "finished": "2026-01-01T10:06:00+00:00",
              "machine": {"cpu": "CPU", "cores": 2, "usable_cores": 2, "loadavg": [1.5, 1.0, 1.0]},
              "loadavg_end": [2.5, 1.0, 1.0], "gl_renderer": "llvmpipe"}
    records = []
    for backend, ms in (("gpu", 1.0), ("cpu-float64", 2.0)):
        for model, errors in (("phong", (0.16, 0.04, 0.02)), ("gouraud", (0.32, 0.08, 0.04))):
            for level, rms in enumerate(errors):
                records.append({"surface": "sphere", "lighting": "seed", "n": 100.0, "size": 64,
                                "interpolation": "perspective", "model": model, "level": level, "backend": backend,
                                "triangles": 20 * 4 ** level, "ms": ms * (level + 1), "rms": rms, "max": 2 * rms})
    axes = {"lightings": {"seed": {"n": 100.0}}, "sizes": [64], "levels": [0, 1, 2]}
    return {**header, "version": "0", "axes": axes, "records": records}


def _run(doc, name="tradeoff") -> Run:
    return Run(name, Path(f"{name}.json"), doc)


def test_a_file_that_is_not_there_is_an_error_naming_those_that_are(tmp_path):
    (tmp_path / "tradeoff.json").write_text("{}")
    with pytest.raises(MeasuredError, match=r"no measured file agreement\.json .*there are: tradeoff"):
        measured_data.load(tmp_path, "agreement")


def test_the_script_is_read_from_the_header_else_from_the_file_name():
    assert _run(_sweep()).script == ("study", "tradeoff")
    assert _run({"benchmark": "gpu"}, "gpu").script == ("bench", "gpu")
    assert _run([], "agreement").script == ("study", "agreement")


def test_unknown_quantities_parameters_and_keys_are_errors():
    run = _run(_sweep())
    with pytest.raises(MeasuredError, match="no quantity 'falls'"):
        measured_data.quantity_value(run, "falls", {})
    with pytest.raises(MeasuredError, match="takes .*model.*, not colour"):
        measured_data.quantity_value(run, "fall", {"colour": 1})
    with pytest.raises(MeasuredError, match="no key 'ms'"):
        measured_data.CELLS.format("{ms:.1f}", rms=1.0)
    with pytest.raises(MeasuredError, match="no 'sections' at 'sections.0.rows'"):
        measured_data.path_rows(run, "sections.0.rows")
    with pytest.raises(MeasuredError, match="no row with"):
        measured_data.where(run.doc["records"], {"model": "toon"}, "tradeoff.json")


def test_the_cells_formats():
    cells = measured_data.CELLS
    assert cells.format("{x:2sig}x {y:2sig} {z:2sig}", x=12.3, y=4.06, z=0.00523) == "12x 4.1 0.0052"
    assert measured_data.significant(9.96, 2) == "10"
    assert cells.format("{t:ms.1f}", t=0.01234) == "12.3"
    assert cells.format("{t:cell}", t={"median_s": 0.002, "min_s": 0.001, "max_s": 0.0031}) == "2.00 [1.00-3.10]"
    assert cells.format("{r:pct} {z:pct1}", r=1.13, z=0.9999) == "+13% 0%"
    assert cells.format("{x:e1} {y:e2}", x=5.54e-6, y=0.0123) == "5.5e-6 1.23e-2"
    assert cells.format("{r:.1f}", r=(2.04, 3.96)) == "2.0 to 4.0"
    assert cells.format("{r:.1f}", r=(2.0, 2.04)) == "2.0"
    with pytest.raises(measured_data.MissingValue):
        cells.format("{x:2sig}", x=None)


def test_references_and_parameters_are_parsed():
    assert measured_data.parse_reference('gpu:ratio scene="dodecahedron phong" size=1024 fmt=.2f') == (
        "gpu", "ratio", {"scene": "dodecahedron phong", "size": 1024, "fmt": ".2f"})
    with pytest.raises(MeasuredError, match="FILE:NAME"):
        measured_data.parse_reference("tradeoff")


def test_the_sweeps_quantities_and_views():
    run = _run(_sweep())
    q = lambda name, **p: measured_data.quantity_value(run, name, p)  # noqa: E731
    assert q("fall", size=64, high=2) == (2.0, 4.0)
    assert q("max-ratio", size=64) == (2.0, 2.0)
    assert q("ratio", model="gouraud", level=2, over_model="phong", over_level=0, lighting="seed", size=64) == 3.0
    assert q("minutes") == 6.0 and q("load") == (1.5, 2.5)
    rows = measured_data.view_rows(run, "gouraud-to-match", {"size": 64})
    # Phong's level 0 (0.16) is Gouraud's at 40 triangles (log-log between 20 and 80), reached at its
    # level 1; Phong's level 1 (0.04) is Gouraud's level 2; Phong's level 2 (0.02) is beyond it
    assert [(r["x_seed"], r["at_seed"]) for r in rows] == [(pytest.approx(2.0), 1), (pytest.approx(4.0), 2),
                                                           (None, None)]
    front = measured_data.view_rows(run, "pareto", {"rms_below": 1.0})
    assert front[0]["front"] == "phong 0 gpu, phong 1 gpu, phong 2 gpu" and front[0]["models"] == "phong"


def test_the_agreement_suites_cases_are_named_by_their_scene_file():
    demo = next(iter(suite.SEED_DEMOS))
    doc = [{"scene": "/tmp/x/rotated.phong.screen.toml", "shading": "phong", "interpolation": "screen",
            "max_abs": 5.5e-6, "coverage_mismatch": 2, "passed": True, "width": 128, "height": 128},
           {"scene": f"/tmp/x/{demo}.phong.screen.toml", "shading": "phong", "interpolation": "screen",
            "max_abs": 1e-6, "coverage_mismatch": 0, "passed": False, "width": 128, "height": 128}]
    run = _run(doc, "agreement")
    assert measured_data.view_rows(run, "cases", {}) == [{"case": "rotated", "phong_screen": "5.5e-06 [2]"},
                                                         {"case": demo, "phong_screen": "1.0e-06 FAIL"}]
    assert measured_data.quantity_value(run, "worst-case", {}) == "rotated, Phong, screen-linear"
    assert measured_data.quantity_value(run, "worst", {"group": "demos"}) == 1e-6


def _site(tmp_path: Path, page: str) -> Path:
    src = tmp_path / "src"
    (src / "measured").mkdir(parents=True)
    (src / "measured" / "tradeoff.json").write_text(json.dumps(_sweep()))
    (src / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(DOCS / '_ext')!r})\n"
                                 "extensions = ['myst_parser', 'measured']\n")
    (src / "index.md").write_text(page)
    return src


def _build(src: Path, out: Path) -> tuple[int, str]:
    """Build the site (warnings not turned into errors); its exit status and what it warned."""
    from sphinx.application import Sphinx

    warnings = io.StringIO()
    app = Sphinx(str(src), str(src), str(out), str(out / ".doctrees"), "html", status=None, warning=warnings)
    app.build()
    return app.statuscode, warnings.getvalue()


TABLE = """# Page

```{measured-table} tradeoff
:rows: records
:where: backend=gpu model=phong
level | icosphere:{level}
RMS | {%s:.2e}
```

Falls {measured}`tradeoff:fall size=64 high=2 fmt=.1f`x, by {measured-run}`tradeoff`.
"""


def test_a_page_shows_the_table_and_numbers_and_a_missing_key_fails_the_build(tmp_path):
    assert _build(_site(tmp_path / "good", TABLE % "rms"), tmp_path / "good" / "out") == (0, "")
    html = (tmp_path / "good" / "out" / "index.html").read_text()
    assert "icosphere:2" in html and "2.00e-02" in html and ">2.0 to 4.0</span>x, by" in html
    assert "load average 1.50 at the start and 2.50 at the end" in html
    status, warnings = _build(_site(tmp_path / "bad", TABLE % "rmse"), tmp_path / "bad" / "out")
    assert status == 1 and "index.md:3: ERROR: measured-table tradeoff: no key 'rmse'" in warnings


def _verdict_run() -> Run:
    """Two groups of the verdict study: the demos all verifiable, the lighting half a quarter unverifiable."""
    stats = lambda m: {"median": m / 10, "p99": m / 2, "max": m, "values": 9}  # noqa: E731
    groups = [{"group": "demos", "cases": 2, "failed": 0, "unverified_cases": 0, "unverified": 0, "covered": 300,
               "unverified_share": 0.0, **stats(0.06), "verifiable": stats(0.06)},
              {"group": "extremes lighting", "cases": 2, "failed": 0, "unverified_cases": 1, "unverified": 25,
               "covered": 100, "unverified_share": 0.25, **stats(1.0), "verifiable": stats(0.2)},
              {"group": "extremes geometry", "cases": 1, "failed": 0, "unverified_cases": 0, "unverified": 0,
               "covered": 100, "unverified_share": 0.0, **stats(0.5), "verifiable": stats(0.5)}]
    records = [{"group": "extremes lighting", "case": "off_plane", "shading": "flat", "size": "24x24",
                "verdict": "UNVERIFIED", "unverified": 25, "covered": 50, "unverified_share": 0.5, **stats(1.0)},
               {"group": "demos", "case": "A", "shading": "phong", "size": "24x24", "verdict": "PASS",
                "unverified": 0, "covered": 150, "unverified_share": 0.0, **stats(0.06)}]
    return _run({"study": "verdict", "options": {"size": 24}, "groups": groups, "all": stats(1.0),
                 "verifiable": stats(0.5), "records": records}, "verdict")


def test_the_verdict_studys_tightness_and_unverifiable_share():
    run = _verdict_run()
    q = lambda name, **p: measured_data.quantity_value(run, name, p)  # noqa: E731
    assert q("tightness") == 1.0 and q("tightness", key="median") == 0.1
    assert q("tightness", pixels="verifiable") == 0.5
    assert q("tightness", group="extremes lighting", pixels="verifiable") == 0.2
    # the extreme matrix is its two halves: 25 of their 200 covered pixels
    assert q("unverified-share", group="extremes") == 12.5 and q("unverified-share", group="demos") == 0.0
    assert q("count", verdict="UNVERIFIED") == 1 and q("count", group="extremes", what="covered") == 50
    with pytest.raises(MeasuredError, match="not one of median, p99, max"):
        q("tightness", key="mean")
    with pytest.raises(MeasuredError, match="name one, or all"):
        q("tightness", group="extremes")
    rows = measured_data.view_rows(run, "cases", {"verdict": "UNVERIFIED"})
    assert [(r["case"], r["shading"]) for r in rows] == [("off_plane", "Flat")]
    assert [r["share"] for r in measured_data.view_rows(run, "groups", {})] == [0.0, 0.25, 0.0]


def test_the_emulators_tightness_is_the_range_over_its_gpus():
    rows = [{"suite": "generated", "gpu": g, "false_failures": 0, "median": m, "p99": 2 * m, "max": 4 * m}
            for g, m in (("nearest", 0.01), ("worst+", 0.1))]
    run = _run({"study": "emulator", "records": rows}, "emulator")
    assert measured_data.quantity_value(run, "tightness", {"key": "max"}) == (0.04, 0.4)
    assert measured_data.quantity_value(run, "false-failures", {}) == 0
    with pytest.raises(MeasuredError, match="no emulated GPU on suite 'far'"):
        measured_data.quantity_value(run, "tightness", {"suite": "far"})


def test_the_readme_quotes_the_verdict_and_emulator_studies_as_measured():
    """The README is read on its own (GitHub shows no roles): its numbers are written out, and held here to
    the committed runs, so that a new measurement that changes them fails until the text follows."""
    readme = (DOCS.parent / "README.md").read_text()
    paragraph = " ".join(readme[readme.index("How tight the bound is, measured"):].split("\n\n")[0].split())
    verdict = measured_data.load(DOCS / "measured", "verdict")
    emulator = measured_data.load(DOCS / "measured", "emulator")
    def q(run, name, **p):
        value = measured_data.quantity_value(run, name, p)
        return measured_data.format_value(value, "d" if isinstance(value, int) else "2sig")

    expected = [f"median of {q(verdict, 'tightness', key='median')}", f"percentile of {q(verdict, 'tightness', key='p99')}",
                f"max of {q(verdict, 'tightness', key='max')}",
                ", ".join(q(verdict, "tightness", key=k, group="demos") for k in ("median", "p99")),
                f"{q(verdict, 'tightness', group='demos')} on the demos",
                f"0 of {q(verdict, 'count', group='demos', what='covered')}",
                f"{q(verdict, 'unverified-share', group='extremes')}% are",
                f"{q(verdict, 'count', group='extremes', what='unverified')} of "
                f"{q(verdict, 'count', group='extremes', what='covered')} covered",
                f"{q(verdict, 'count', verdict='UNVERIFIED')} of its {q(verdict, 'count', group='extremes')} cases",
                f"{q(verdict, 'count')} cases"]
    expected += [f"{k} of {q(emulator, 'tightness', key=key)}" for k, key in
                 (("median", "median"), ("percentile", "p99"), ("max", "max"))]
    for text in expected:
        assert text in paragraph, text
