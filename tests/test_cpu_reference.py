"""The CPU reference against expected images, and its speed/accuracy switches."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref.output import read_image
from phongref.cpu_ref.pipeline import CpuOptions, prepare, render
from phongref.cpu_ref.scene import Camera, Image, Model, Scene, Shading
from phongref.cpu_ref.scene_file import load_scene
from tolerances import (
    AFFINE_FAN_F64_TOL,
    EXACT_TOL,
    FLOAT32_TOL,
    INCREMENTAL_TOL_F32,
    INCREMENTAL_TOL_F64,
    PENTAGON_FAN_MAX_DIFF,
    PENTAGON_FAN_MEAN_DIFF,
    SNAP_PIXELS_MAX_FRACTION,
    SNAP_TOL,
    VECTOR_TOL,
)

VECTORS = Path(__file__).parent / "fixtures" / "vectors"
VECTOR_NAMES = ["seed_gouraud", "seed_phong", "seed_phong_screen", "tilted_two_lights"]


def _render(name: str, **options):
    return render(prepare(load_scene(VECTORS / f"{name}.toml")), CpuOptions(**options))


@pytest.mark.parametrize("name", VECTOR_NAMES)
def test_reference_matches_independent_ray_caster(name):
    expected, channels = read_image(VECTORS / f"{name}.exr")
    assert channels[:4] == ("R", "G", "B", "A")
    frame = _render(name)
    assert np.array_equal(frame.covered, expected[..., 3] > 0.5)
    diff = np.abs(frame.rgb - expected[..., :3])[frame.covered]
    off = diff > VECTOR_TOL
    assert off.sum() <= SNAP_PIXELS_MAX_FRACTION * frame.covered.sum(), np.sort(diff)[-5:]
    assert diff.max() <= SNAP_TOL
    # The background is black and at the far plane.
    assert np.all(frame.rgb[~frame.covered] == 0)
    assert np.all(frame.depth[~frame.covered] == 1)
    assert np.all((frame.depth[frame.covered] > 0) & (frame.depth[frame.covered] < 1))


def test_polygon_fill_equals_triangles_for_a_triangle_mesh():
    scene = load_scene(VECTORS / "seed_gouraud.toml").with_overrides(model={"mesh": "icosphere:1"})
    prepared = prepare(scene)
    tri = render(prepared, CpuOptions(primitive="triangles"))
    poly = render(prepared, CpuOptions(primitive="polygons"))
    assert np.array_equal(tri.covered, poly.covered)
    # Plane equations and the seed's scanline lerp are the same linear function.
    assert np.abs(tri.rgb - poly.rgb).max() < EXACT_TOL


def test_polygon_fill_differs_from_fan_triangles_on_pentagons():
    tri = _render("seed_gouraud", primitive="triangles")
    poly = _render("seed_gouraud", primitive="polygons")
    assert np.array_equal(tri.covered, poly.covered)
    diff = np.abs(tri.rgb - poly.rgb)
    # Gouraud intensities are not linear over a pentagon, so the seed's
    # scanline interpolation and the fan disagree inside each face, by about a
    # tenth at most on this scene (measured 0.099 at 256x256) and 0.023 on average.
    assert PENTAGON_FAN_MAX_DIFF[0] < diff.max() < PENTAGON_FAN_MAX_DIFF[1]
    assert PENTAGON_FAN_MEAN_DIFF[0] < diff[tri.covered].mean() < PENTAGON_FAN_MEAN_DIFF[1]


def test_polygon_fill_equals_triangles_where_attributes_are_affine():
    # The dodecahedron's vertex normals are its unit positions, an affine
    # function over each face: perspective-correct interpolation of them is
    # the same for the pentagon and its fan.
    tri = _render("seed_phong", primitive="triangles")
    poly = _render("seed_phong", primitive="polygons")
    assert np.abs(tri.rgb - poly.rgb).max() < AFFINE_FAN_F64_TOL


@pytest.mark.parametrize("name", ["seed_phong", "seed_gouraud", "tilted_two_lights"])
def test_float32_stays_close_to_float64(name):
    f64 = _render(name)
    f32 = _render(name, precision="float32")
    assert f32.rgb.dtype == np.float32
    mismatched = (f64.covered != f32.covered).sum()
    assert mismatched <= SNAP_PIXELS_MAX_FRACTION * f64.covered.sum()
    both = f64.covered & f32.covered
    diff = np.abs(f64.rgb - f32.rgb.astype(np.float64))[both]
    assert 0 < diff.max() <= FLOAT32_TOL  # float32 is really used, and stays bounded


@pytest.mark.parametrize("primitive", ["triangles", "polygons"])
@pytest.mark.parametrize("precision, tol", [("float64", INCREMENTAL_TOL_F64), ("float32", INCREMENTAL_TOL_F32)])
def test_incremental_evaluation_stays_close_to_direct(primitive, precision, tol):
    """Incremental evaluation (x += 1/slope, I += dI) stays within its bound of direct evaluation.

    Memory: sized to fit: two 1024x1024 frames at once (86 MiB each by the
    estimate), below the memory lock's threshold (tests/conftest.py); the
    pipeline renders them without the memory check.
    """
    scene = load_scene(VECTORS / "seed_phong_screen.toml").with_overrides(image={"width": 1024, "height": 1024})
    prepared = prepare(scene)
    direct = render(prepared, CpuOptions(primitive=primitive, precision=precision))
    incremental = render(prepared, CpuOptions(primitive=primitive, precision=precision, evaluation="incremental"))
    assert np.array_equal(direct.covered, incremental.covered)  # coverage is exact either way
    diff = np.abs(direct.rgb.astype(np.float64) - incremental.rgb)
    assert 0 < diff.max() <= tol


@pytest.mark.parametrize("options", [{}, {"precision": "float32"}, {"primitive": "polygons", "evaluation": "incremental"}])
@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
def test_grey_fast_path_gives_the_full_colour_paths_image(model, options):
    # A grey scene computes R alone and replicates it; forcing three channels
    # must give the same image bit for bit (each channel, the same operations).
    scene = load_scene(VECTORS / "tilted_two_lights.toml").with_overrides(shading={"model": model})
    grey = prepare(scene)
    assert grey.channels == grey.lighting.channels == 1
    models = tuple(dataclasses.replace(m, lighting=dataclasses.replace(m.lighting, channels=3)) for m in grey.models)
    colour = dataclasses.replace(grey, models=models)
    assert colour.channels == 3
    fast, full = render(grey, CpuOptions(**options)), render(colour, CpuOptions(**options))
    assert fast.rgb.shape == full.rgb.shape == (*fast.alpha.shape, 3) and fast.rgb.dtype == full.rgb.dtype
    assert fast.covered.any() and np.array_equal(fast.covered, full.covered)
    assert np.array_equal(fast.rgb, full.rgb)


def test_eye_inside_the_mesh_sees_its_inside_faces():
    scene = Scene(
        image=Image(48, 48),
        camera=Camera(vrp=(0.0, 0.0, 0.3), cop=0.0),
        shading=Shading(model="phong", cull=False),
    )
    frame = render(prepare(scene))
    assert frame.covered.all()  # a closed mesh around the eye covers every direction
    assert np.isfinite(frame.rgb).all()
    assert ((frame.depth > 0) & (frame.depth < 1)).all()


def test_geometry_behind_the_eye_is_clipped_not_wrapped(tmp_path):
    # A ground plane y = 0 reaching far behind the eye at (0, 1, 0), looking
    # along -z: it fills the lower half of the image up to just below the
    # horizon (the plane's far edge at z = -100 is 0.57 degrees down, about
    # 1.2 pixels at this size) and nothing above it.
    (tmp_path / "ground.obj").write_text("v -100 0 -100\nv -100 0 100\nv 100 0 100\nv 100 0 -100\nf 1 2 3 4\n")
    scene = Scene(
        image=Image(64, 64),
        camera=Camera(vrp=(0.0, 1.0, 0.0), cop=0.0, near=0.1, far=1000.0),
        models=(Model(mesh=str(tmp_path / "ground.obj")),),
        shading=Shading(model="gouraud", cull=False),
    )
    frame = render(prepare(scene))
    assert frame.covered[34:].all()
    assert not frame.covered[:32].any()
