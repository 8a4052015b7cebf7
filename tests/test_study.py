"""The speed/accuracy study (phongref tradeoff) and the planner (phongref plan), against the exact sphere.

Small frames and few levels keep these fast; the README's numbers come from
the full sweep (``phongref tradeoff``)."""

import json

import numpy as np
import pytest

import phongref
from phongref import cli
from phongref.cpu_ref import pipeline
from phongref.cpu_ref.analytic import Sphere, render_exact
from phongref.runtime.errors import InputError
from phongref.cpu_ref.output import Frame
from phongref.seed.suite import to_toml
from phongref.study import metrics, plan, plot, sweep
from tolerances import EXACT_TOL

SIZE = 64


def _measure(lighting, models, levels, backends=("cpu-float64",), size=SIZE, interpolation="perspective"):
    scene = sweep.study_scene(sweep.LIGHTINGS[lighting], size, interpolation)
    found = sweep.measure(scene, Sphere(), sweep.candidates(models, levels, backends),
                          lambda k: sweep.surface_mesh("sphere", k), repeats=1)
    return {(m.candidate.model, m.candidate.level, m.candidate.backend): m for m in found}


# --- the metrics, by hand ----------------------------------------------------


def _reference(values, covered, specular):
    exact = Frame(np.asarray(values, float)[..., None], np.asarray(covered, np.float32), np.ones(np.shape(covered)))
    spec = Frame(np.asarray(specular, float)[..., None], exact.alpha, exact.depth)
    return metrics.Reference.from_frames(exact, spec)


def test_errors_count_silhouette_apart_and_find_the_highlight_at_half_the_specular_peak():
    covered = np.array([[1, 1, 1], [1, 1, 0]], bool)
    ref = _reference([[0.5, 0.5, 0.5], [1.0, 0.5, 0.0]], covered, [[0.0, 0.1, 0.3], [0.6, 0.2, 0.0]])
    assert ref.highlight.tolist() == [[False, False, False], [True, False, False]]  # 0.3 is not above 0.3
    rgb = np.broadcast_to(np.array([[0.5, 0.5, 0.8], [0.9, 0.5, 7.0]])[..., None], (2, 3, 3))
    shown = np.array([[1, 1, 1], [1, 0, 1]], bool)  # (1, 1) missed, (1, 2) outside the exact silhouette
    e = metrics.errors(rgb, shown, ref)
    assert e["silhouette"] == 2 and e["both"] == 4 and e["highlight"] == 1
    assert e["max"] == pytest.approx(0.3) and e["rms"] == pytest.approx(np.sqrt((0.3 ** 2 + 0.1 ** 2) / 4))
    assert e["highlight_max"] == pytest.approx(0.1) and e["highlight_rms"] == pytest.approx(0.1)


def test_an_exact_frame_has_no_error_and_no_highlight_without_a_specular_term():
    covered = np.ones((8, 8), bool)
    ref = _reference(np.full((8, 8), 0.4), covered, np.zeros((8, 8)))
    e = metrics.errors(np.full((8, 8, 3), 0.4), covered, ref)
    assert (e["max"], e["rms"], e["flip"], e["silhouette"]) == (0.0, 0.0, 0.0, 0)
    assert e["highlight_max"] is None and e["highlight"] == 0


def test_flip_grows_with_the_difference_and_ignores_pixels_not_both_covered():
    mask = np.zeros((32, 32), bool)
    mask[8:24, 8:24] = True
    exact = np.full((32, 32, 1), 0.5)
    small, large = exact + 0.02, exact + 0.2
    assert 0 < metrics.flip_mean(small, exact, mask) < metrics.flip_mean(large, exact, mask)
    outside = exact.copy()
    outside[~mask] = 1.0  # differs only where the mask is off
    assert metrics.flip_mean(outside, exact, mask) == 0.0


def test_the_exact_specular_term_on_the_view_axis_is_ks():
    scene = phongref.load_scene({"image": {"width": 65, "height": 65}, "model": {"mesh": "icosphere:0"}})
    spec = render_exact(pipeline.prepare(scene), Sphere(), "specular")
    # N = L = V = R at (0, 0, 1): (R.V)^n = 1, Ip = 1, Ks = 0.5; Ka and Kd play no part
    assert spec.rgb[32, 32, 0] == pytest.approx(0.5, abs=EXACT_TOL)
    with pytest.raises(ValueError, match="terms"):
        render_exact(pipeline.prepare(scene), Sphere(), "diffuse")


# --- what the study measures --------------------------------------------------


def test_phong_error_falls_with_the_level():
    found = _measure("seed", ["phong"], [1, 3, 5])
    rms = [found[("phong", k, "cpu-float64")].errors["rms"] for k in (1, 3, 5)]
    assert rms[0] > rms[1] > rms[2]


@pytest.mark.parametrize("level", [2, 4])
def test_gouraud_misses_the_glossy_highlight_more_than_phong_at_equal_level(level):
    found = _measure("glossy", ["phong", "gouraud"], [level], size=96)
    phong, gouraud = (found[(m, level, "cpu-float64")].errors for m in ("phong", "gouraud"))
    assert gouraud["rms"] > phong["rms"]
    assert gouraud["highlight_max"] > phong["highlight_max"]


def test_the_ellipsoids_meshes_converge_to_the_exact_ellipsoid():
    scene = sweep.study_scene(sweep.LIGHTINGS["matte"], SIZE, "perspective")
    found = sweep.measure(scene, sweep.SURFACES["ellipsoid"], sweep.candidates(["phong"], [1, 4], ["cpu-float64"]),
                          lambda k: sweep.surface_mesh("ellipsoid", k), repeats=1)
    assert found[0].errors["rms"] > 4 * found[1].errors["rms"]


def test_pareto_front_keeps_the_points_nothing_beats_on_both():
    points = [(1.0, 0.5), (2.0, 0.1), (1.5, 0.6), (3.0, 0.1), (4.0, 0.01)]
    assert plot.pareto(points) == [0, 1, 4]


# --- the command: table, JSON, plot -------------------------------------------

TINY = ["--sizes", "32", "--levels", "0,1", "--models", "phong,gouraud", "--backends", "cpu-float64,gpu",
        "--lighting", "glossy", "--interpolation", "perspective", "--repeats", "1", "--quiet"]


def test_tradeoff_json_has_one_record_per_configuration_and_repeats_its_errors_exactly(tmp_path, capsys):
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}.json"
        assert cli.main(["tradeoff", *TINY, "--json", str(out), "--plot", str(tmp_path / "p.png")]) == 0
        runs.append(json.loads(out.read_text()))
    table = capsys.readouterr().out.splitlines()
    assert table[0].split()[:3] == ["lighting", "size", "interpolation"] and len(table) == 2 * (1 + 8)
    first, second = runs
    assert first["axes"]["levels"] == [0, 1] and first["axes"]["lightings"]["glossy"]["n"] == 1000.0
    assert len(first["records"]) == 2 * 2 * 2
    keys = {"surface", "lighting", "n", "size", "interpolation", "model", "level", "backend", "renderer",
            "precision", "triangles", "ms", "max", "rms", "flip", "highlight_max", "highlight_rms", "highlight",
            "silhouette", "both"}
    assert all(set(r) == keys for r in first["records"])
    assert {r["triangles"] for r in first["records"]} == {20, 80}
    drop_time = lambda r: {k: v for k, v in r.items() if k != "ms"}  # noqa: E731
    assert [drop_time(r) for r in first["records"]] == [drop_time(r) for r in second["records"]]
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("writer", ["json", "plot"])
def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, writer):
    import matplotlib.figure

    from phongref.study import commands

    target = tmp_path / ("out.json" if writer == "json" else "out.png")
    target.write_bytes(b"old")

    def fail(path, *args, **kwargs):
        open(path, "wb").write(b"partial")
        raise OSError(28, "No space left on device", str(path))

    if writer == "json":
        monkeypatch.setattr(commands.Path, "write_text", lambda self, text: fail(self))
    else:
        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda self, path, **kw: fail(path))
    assert cli.main(["tradeoff", *TINY, "--levels", "0", "--backends", "cpu-float64", f"--{writer}", str(target)]) == 2
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == [target.name]


@pytest.mark.parametrize("argv, message", [
    (["tradeoff", "--sizes", "0"], "--sizes: '0' is not an image size"),
    (["tradeoff", "--sizes", "256,big"], "--sizes: 'big'"),
    (["tradeoff", "--levels", "8"], "--levels: '8' is not one of 0, 1"),
    (["tradeoff", "--models", "toon"], "--models: 'toon'"),
    (["tradeoff", "--backends", "vulkan"], "--backends: 'vulkan'"),
    (["tradeoff", "--lighting", "shiny"], "--lighting: 'shiny'"),
    (["tradeoff", "--interpolation", "linear"], "--interpolation: 'linear'"),
    (["tradeoff", "--repeats", "0"], "--repeats: expected an integer >= 1"),
    (["tradeoff", "--json", "out.txt"], "--json out.txt: expected a file name ending in .json"),
    (["tradeoff", "--plot", "missing/out.png"], "does not exist"),
    (["plan", "SCENE", "--max-error", "0"], "--max-error: expected a positive finite number such as 1e-3, got '0'"),
    (["plan", "SCENE", "--max-error", "nan"], "--max-error: expected a positive finite number"),
    (["plan", "SCENE", "--max-error", "1e-3", "--metric", "psnr"], "argument --metric: invalid choice"),
    (["plan", "SCENE"], "the following arguments are required: --max-error"),
    (["plan", "SCENE", "--max-error", "1e-3", "--levels", "-1"], "--levels: '-1'"),
])
def test_bad_arguments_are_one_line_and_exit_2(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('[model]\nmesh = "icosphere:1"\n')
    argv = [str(tmp_path / "s.toml") if a == "SCENE" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


# --- plan -----------------------------------------------------------------------

PLAN = {"levels": (1, 3, 5), "backends": ("gpu", "cpu-float64"), "repeats": 1}


def _random_scene(rng):
    """A one-sphere scene no test measured before: camera, placement, light and material drawn at random."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    centre = rng.uniform(-0.3, 0.3, size=3)
    light = centre + rng.uniform(2.0, 12.0) * (direction + rng.normal(scale=0.5, size=3))
    return phongref.load_scene({
        "image": {"width": 72, "height": 64},
        "camera": {"vrp": list(centre), "vpn": list(-direction), "cop": float(rng.uniform(4.0, 8.0)),
                   "fov": float(rng.uniform(25.0, 40.0)), "vup": [0.0, 0.0, 1.0] if abs(direction[1]) > 0.9 else
                   [0.0, 1.0, 0.0]},
        "model": {"mesh": "icosphere:1", "translate": list(centre), "rotate": list(rng.uniform(0, 90, size=3))},
        "material": {"ka": float(rng.uniform(0, 0.3)), "kd": float(rng.uniform(0.2, 0.7)),
                     "ks": float(rng.uniform(0.1, 0.8)), "n": float(rng.uniform(5.0, 500.0))},
        "lights": {"points": [{"position": list(light)}]},
        "shading": {"interpolation": str(rng.choice(["perspective", "screen"]))},
    })


def _independent_error(scene, m, metric, over="both"):
    """The chosen configuration rendered again through the public API, its error computed here:
    over the pixels both cover, or over the image (a pixel only one covers against 0)."""
    c = m.candidate
    shown = scene.with_overrides(shading={"model": c.model}, model={"mesh": f"icosphere:{c.level}"})
    image = phongref.render(shown, c.renderer, precision=c.precision)
    exact = render_exact(pipeline.prepare(scene), Sphere())
    exact_covered = exact.alpha > 0.5
    pixels = image.coverage & exact_covered if over == "both" else image.coverage | exact_covered
    rendered = np.where(image.coverage[..., None], image.rgb.astype(np.float64), 0.0)
    diff = np.abs(rendered - np.where(exact_covered[..., None], exact.rgb, 0.0))[pixels]
    return {"rms": float(np.sqrt(np.mean(diff ** 2))), "max": float(diff.max())}[metric]


@pytest.mark.parametrize("metric, bound, over", [("rms", 0.02, "both"), ("max", 0.15, "both"),
                                                 ("rms", 0.05, "image")])
def test_plan_meets_its_bound_on_scenes_it_did_not_see(metric, bound, over, tmp_path, monkeypatch):
    cache = plan.Cache(tmp_path)
    plan.plan(sweep.study_scene(sweep.LIGHTINGS["seed"], 64, "perspective"), bound, metric, cache=cache, over=over,
              **PLAN)
    rng = np.random.default_rng(9)
    key = plan.error_key(metric, over)
    for _ in range(3):
        scene = _random_scene(rng)
        result = plan.plan(scene, bound, metric, cache=cache, over=over, **PLAN)
        assert result.cached == 0  # measured in this scene, not taken from the one before
        assert result.chosen is not None and result.chosen.errors[key] <= bound
        assert _independent_error(scene, result.chosen, metric, over) == pytest.approx(result.chosen.errors[key])
        assert result.runner_up.ms >= result.chosen.ms and result.runner_up.errors[key] <= bound


def test_a_plan_over_the_image_counts_the_silhouette_a_plan_over_both_leaves_out(tmp_path):
    # The case: a plan "within" a bound over the pixels both cover is far outside it over
    # the image, where a coarse mesh's silhouette shows background or misses the sphere (at 64x64,
    # Phong on icosphere:1: rms 0.018 over both, 0.056 over the image, 92 silhouette pixels).
    scene = sweep.study_scene(sweep.LIGHTINGS["seed"], 64, "perspective")
    options = {"models": ("phong",), "backends": ("cpu-float64",), "repeats": 1, "cache": plan.Cache(tmp_path)}
    shading_only = plan.plan(scene, 0.02, "rms", over="both", levels=(1,), **options).chosen
    assert shading_only is not None and shading_only.errors["silhouette"] > 0
    assert _independent_error(scene, shading_only, "rms", "image") > 0.04  # what a plan over both does not say
    whole = plan.plan(scene, 0.02, "rms", over="image", levels=(1,), **options)
    assert whole.chosen is None and whole.best.errors["image_rms"] > 0.04
    finer = plan.plan(scene, 0.02, "rms", over="image", levels=(1, 3), **options).chosen
    assert finer.candidate.level == 3 and _independent_error(scene, finer, "rms", "image") <= 0.02


def test_plan_says_which_pixels_its_error_is_over(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[image]\nwidth = 48\nheight = 48\n[model]\nmesh = "icosphere:2"\n')
    argv = ["plan", str(scene_file), "--max-error", "0.5", "--levels", "2", "--backends", "cpu-float64",
            "--repeats", "1", "--quiet"]
    assert cli.main(argv) == 0
    assert "(<= 0.5; rms over the image (silhouette pixels counted))" in capsys.readouterr().out
    assert cli.main(argv + ["--over", "both"]) == 0
    assert "rms over the pixels both cover (silhouette pixels left out)" in capsys.readouterr().out
    assert cli.main(argv + ["--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["over"] == "image" and doc["chosen"]["image_rms"] <= 0.5


@pytest.mark.parametrize("doc, why", [
    ({"model": {"mesh": "icosphere:2", "translate": [30.0, 0.0, 0.0]}}, "its exact image covers no pixel"),
    ({"model": {"mesh": "icosphere:2", "translate": [0.0, 0.0, 12.0]}}, "its exact image covers no pixel"),
    ({"model": {"mesh": "icosphere:2"}, "camera": {"vrp": [0.0, 0.0, 0.0], "cop": 0.5}},
     "the eye is inside the sphere and back faces are culled"),
])
def test_a_plan_on_no_pixel_is_refused_in_one_line(doc, why, tmp_path, capsys):
    # Off-screen, behind the eye, the eye inside the sphere: every bound would be "met" on 0 pixels.
    scene = phongref.load_scene({"image": {"width": 48, "height": 48}, **doc})
    with pytest.raises(InputError, match=why):
        plan.plan(scene, 1e-3, levels=(2,), backends=("cpu-float64",), repeats=1)
    path = tmp_path / "s.toml"
    path.write_text(to_toml({"image": {"width": 48, "height": 48}, **doc}))
    assert cli.main(["plan", str(path), "--max-error", "1e-3", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: {why}" in err and "over 0 pixels" in err


def test_a_scene_in_view_is_not_refused():
    scene = phongref.load_scene({"image": {"width": 48, "height": 48}, "model": {"mesh": "icosphere:2"}})
    plan.require_pixels(scene, plan.exact_surface(scene))
    inside = scene.with_overrides(camera={"vrp": [0.0, 0.0, 0.0], "cop": 0.5}, shading={"cull": False})
    plan.require_pixels(inside, plan.exact_surface(inside))  # the inside drawn: pixels to measure


def test_candidates_that_share_no_pixel_with_the_exact_image_meet_no_bound(monkeypatch):
    scene = phongref.load_scene({"image": {"width": 48, "height": 48}, "model": {"mesh": "icosphere:2"}})
    none_shared = {"max": 0.0, "rms": 0.0, "flip": 0.0, "image_rms": 0.0, "both": 0, "silhouette": 0}
    monkeypatch.setattr(sweep, "measure", lambda scene, surface, chosen, *a, **kw: [
        sweep.Measurement(c, 320, 1.0, dict(none_shared)) for c in chosen])
    with pytest.raises(InputError, match="no candidate covers a pixel the exact image covers"):
        plan.plan(scene, 1e-3, "rms", over="both", levels=(2,), backends=("cpu-float64",), repeats=1)


def test_plan_says_when_nothing_meets_the_bound_and_gives_the_best(tmp_path):
    scene = sweep.study_scene(sweep.LIGHTINGS["glossy"], 48, "perspective")
    result = plan.plan(scene, 1e-9, "rms", levels=(0, 2), backends=("cpu-float64",), repeats=1)
    assert result.chosen is None and result.runner_up is None
    assert result.best.errors["rms"] == min(m.errors["rms"] for m in result.measured)


def test_a_cached_plan_is_the_same_answer_and_renders_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[image]\nwidth = 48\nheight = 48\n[model]\nmesh = "icosphere:2"\n')
    argv = ["plan", str(scene_file), "--max-error", "0.05", "--levels", "0,2", "--backends", "cpu-float32,gpu",
            "--repeats", "1", "--json", "--quiet"]
    assert cli.main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["cached"] == 0 and len(list((tmp_path / "cache" / "phongref" / "plan").iterdir())) == 12

    def no_rendering(*args, **kwargs):
        raise AssertionError("rendered although every measurement was cached")

    monkeypatch.setattr(sweep, "measure", no_rendering)
    monkeypatch.setattr(pipeline, "render_frame", no_rendering)
    assert cli.main(argv) == 0
    second = json.loads(capsys.readouterr().out)
    assert second["cached"] == 12 and second["chosen"] == first["chosen"] and second["runner_up"] == first["runner_up"]
    assert first["chosen"]["rms"] <= 0.05
    # another exponent is another scene: measured again
    scene_file.write_text('[image]\nwidth = 48\nheight = 48\n[model]\nmesh = "icosphere:2"\n[material]\nn = 20\n')
    with pytest.raises(AssertionError, match="rendered although"):
        cli.main(argv)


def test_the_cache_key_follows_what_changes_the_image():
    base = sweep.study_scene(sweep.LIGHTINGS["seed"], 64, "perspective")
    c = sweep.Candidate("phong", 3, "gpu")
    key = plan.cache_key(base, c)
    assert plan.cache_key(base.with_overrides(shading={"model": "flat"}), c) == key  # the candidate sets the model
    assert plan.cache_key(base.with_overrides(model={"mesh": "icosphere:5"}), c) == key  # and the mesh
    changed = [base.with_overrides(material={"n": 20.0}), base.with_overrides(image={"width": 65}),
               base.with_overrides(camera={"fov": 31.0}), base.with_overrides(shading={"interpolation": "screen"}),
               base.with_overrides(model={"translate": (0.1, 0.0, 0.0)})]
    assert len({plan.cache_key(s, c) for s in changed} | {key}) == len(changed) + 1
    assert plan.cache_key(base, sweep.Candidate("phong", 3, "cpu-float32")) != key


def test_without_a_writable_home_the_cache_falls_back_to_a_private_folder_or_is_off(tmp_path, monkeypatch):
    import tempfile

    (tmp_path / "file").write_text("a file, not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file" / "cache"))  # cannot be made, even by root
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    folder = plan.cache_folder()
    assert folder.parent == tmp_path / "tmp" and folder.stat().st_mode & 0o077 == 0
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "file" / "tmp"))
    assert plan.cache_folder() is None
    cache = plan.Cache(None)
    m = sweep.Measurement(sweep.Candidate("phong", 1, "gpu"), 80, 1.0, {"rms": 0.1})
    cache.put("k", m)
    assert cache.get("k") is None  # no folder: nothing kept, no error


@pytest.mark.parametrize("doc, why", [
    ({"model": {"mesh": "cube"}}, "its mesh cube approximates no surface"),
    ({"models": [{"mesh": "icosphere:1"}, {"mesh": "icosphere:1", "translate": [3.0, 0.0, 0.0]}]}, "2 models"),
])
def test_a_scene_no_exact_reference_covers_is_refused_in_one_line(doc, why, tmp_path, capsys):
    with pytest.raises(InputError, match=why):
        plan.exact_surface(phongref.load_scene(doc))
    lines = ["[model]", 'mesh = "cube"'] if "model" in doc else \
        ["[[models]]", 'mesh = "icosphere:1"', "[[models]]", 'mesh = "icosphere:1"', "translate = [3.0, 0.0, 0.0]"]
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    assert cli.main(["plan", str(tmp_path / "s.toml"), "--max-error", "1e-3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no exact reference covers this scene" in err and why in err


def test_an_obj_mesh_is_not_covered(tmp_path):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "s.toml").write_text('[model]\nmesh = "m.obj"\n')
    with pytest.raises(InputError, match=r"m\.obj approximates no surface"):
        plan.exact_surface(phongref.load_scene(tmp_path / "s.toml"))


def test_a_scene_with_a_shading_model_of_its_own_is_not_covered():
    scene = phongref.load_scene({"model": {"mesh": "icosphere:2"}})
    assert plan.exact_surface(scene) == Sphere()
    theirs = scene.with_overrides(shading={"model": "/home/u/toon.py:Toon"})  # as a loaded scene names it
    with pytest.raises(InputError, match="shading model /home/u/toon.py:Toon is not a built-in one"):
        plan.exact_surface(theirs)
