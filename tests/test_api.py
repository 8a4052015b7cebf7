"""The Python API: import phongref, load a scene, render it on both backends, compare."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import phongref
from phongref.api import Image
from phongref.gpu.context import get_context
from tolerances import EXACT_TOL, GPU_AGREEMENT_TOL

SEED_TOML = "[image]\nwidth = 64\nheight = 48\n[lights]\npoints = [{ position = [0, 0, 2] }]\n"


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "seed.toml"
    path.write_text(SEED_TOML)
    return path


def test_the_package_exports_a_typed_versioned_api():
    assert phongref.__version__ == "0.2.0"
    assert set(phongref.__all__) >= {"load_scene", "render", "compare", "Image", "Scene", "Comparison",
                                     "mesh_from_arrays", "mesh_from_trimesh", "InputError", "__version__"}
    for name in phongref.__all__:
        assert getattr(phongref, name) is not None
    assert (Path(phongref.__file__).parent / "py.typed").is_file()
    assert phongref.render.__doc__ and "Parameters" in phongref.render.__doc__
    with pytest.raises(AttributeError):
        phongref.no_such_name


def test_importing_phongref_loads_neither_numpy_nor_gl():
    code = "import sys, phongref; print(sorted(m for m in ('numpy', 'numba', 'moderngl') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_scene_loads_from_a_file_a_toml_text_and_a_dict_alike(scene_file):
    from_file = phongref.load_scene(scene_file)
    from_str_path = phongref.load_scene(str(scene_file))
    from_text = phongref.load_scene(SEED_TOML)
    from_dict = phongref.load_scene({"image": {"width": 64, "height": 48},
                                     "lights": {"points": [{"position": [0, 0, 2]}]}})
    for scene in (from_str_path, from_text, from_dict):
        assert scene.image == from_file.image and scene.lights == from_file.lights
    assert from_file.source == str(scene_file) and from_text.source == "<toml text>"


def test_overrides_are_validated_like_the_file(scene_file):
    scene = phongref.load_scene(scene_file, shading={"model": "gouraud"}, image={"width": 32})
    assert (scene.shading.model, scene.image.width, scene.image.height) == ("gouraud", 32, 48)
    with pytest.raises(phongref.InputError, match=r"seed.toml: \[shading\] model: expected one of"):
        phongref.load_scene(scene_file, shading={"model": "toon"})
    with pytest.raises(ValueError, match="unknown section 'shadng'"):
        phongref.load_scene(scene_file, shadng={"model": "flat"})
    with pytest.raises(phongref.InputError, match=r"<toml text>: TOML syntax error"):
        phongref.load_scene("[image\nwidth = 3\n")
    with pytest.raises(phongref.InputError, match="cannot read scene file"):
        phongref.load_scene(scene_file.parent / "missing.toml")


def test_render_returns_contiguous_rgba_depth_and_coverage_row_0_at_the_top(scene_file):
    # Moved up, the model covers the top rows and not the bottom ones.
    scene = phongref.load_scene(scene_file, model={"translate": [0.0, 1.2, 0.0]})
    for backend in ("gpu", "cpu"):
        image = phongref.render(scene, backend)
        assert isinstance(image, Image) and image.backend == backend
        assert image.rgba.shape == (48, 64, 4) and image.rgba.dtype == np.float32 and image.rgba.flags.c_contiguous
        assert image.depth.shape == (48, 64) and image.depth.dtype == np.float32
        assert image.coverage.shape == (48, 64) and image.coverage.dtype == bool
        assert np.array_equal(image.coverage, image.rgba[..., 3] == 1)
        rows = np.flatnonzero(image.coverage.any(axis=1))
        assert rows.min() == 0 and rows.max() < 24
        assert np.all(image.depth[~image.coverage] == 1) and np.all(image.rgb[~image.coverage] == 0)


def test_gpu_and_cpu_renders_compare_as_check_compares_them(scene_file):
    gpu = phongref.render(scene_file, "gpu", size=(96, 64))
    cpu = phongref.render(scene_file, "cpu", size=(96, 64))
    result = phongref.compare(gpu, cpu)
    assert isinstance(result, phongref.Comparison)
    assert result.passed and result.covered == cpu.coverage.sum() > 0 and result.max_abs < GPU_AGREEMENT_TOL
    assert gpu.renderer == get_context().info["GL_RENDERER"]


def test_compare_fails_a_wrong_green_or_blue_channel(scene_file):
    cpu = phongref.render(scene_file, "cpu")
    for channel in (0, 1, 2):
        wrong = cpu.rgba.copy()
        wrong[..., channel][cpu.coverage] *= 0.9
        result = phongref.compare(wrong, cpu)
        assert not result.passed and result.nfail > 0, channel


def test_compare_on_plain_arrays_gives_only_silhouettes_the_neighbourhood_allowance():
    a = np.zeros((16, 16, 4), np.float32)
    a[4:12, 4:12] = (0.5, 0.5, 0.5, 1.0)
    shifted = np.roll(a, 1, axis=1)  # the silhouette moves by one pixel
    assert phongref.compare(shifted, a).passed
    inside = a.copy()
    inside[8, 8, :3] += 0.01  # an interior pixel off by 10x the threshold
    result = phongref.compare(inside, a)
    assert not result.passed and result.nfail == 1
    assert phongref.compare(inside, a, threshold=0.02).passed
    grey = np.full((8, 8), 0.25)
    assert phongref.compare(grey, grey).passed and phongref.compare(grey, grey).covered == 64


def test_compare_finds_the_edge_pixels_of_the_scene_an_image_came_from(scene_file):
    scene = phongref.load_scene(scene_file, shading={"model": "flat"})
    gpu, cpu = phongref.render(scene, "gpu"), phongref.render(scene, "cpu")
    given = phongref.compare(gpu, cpu, edges=cpu.edges)
    found = phongref.compare(gpu, cpu)
    # Found, the silhouettes come with the edges: fewer pixels may change coverage.
    assert dataclasses.replace(given, covered_slack=found.covered_slack) == found
    assert found.covered_slack[0] <= given.covered_slack[0]
    # arrays carry no bound image: given the CPU render's, the same comparison (recording the
    # scene's frame-level parts, which b's own bound image leaves at 0)
    arrays = phongref.compare(gpu.rgba, cpu.rgba, scene=scene, bound=cpu.bound)
    assert dataclasses.replace(arrays, relative_threshold=0.0, scale_threshold_rgb=(0.0, 0.0, 0.0)) == found


@pytest.mark.parametrize("a, b, message", [
    ("not an image", np.zeros((4, 4)), "a must be an"),
    (np.zeros((4, 4)), np.zeros((4, 4, 2)), r"b must be an \(H, W\), \(H, W, 3\) or \(H, W, 4\) float array"),
    (np.zeros((4, 4)), np.zeros((4, 5)), "a and b differ in size"),
    (np.zeros((4, 4), dtype=object), np.zeros((4, 4)), "a must be"),
])
def test_compare_refuses_arrays_of_the_wrong_shape_or_dtype_naming_the_argument(a, b, message):
    with pytest.raises(ValueError, match=message):
        phongref.compare(a, b)


def test_compare_refuses_a_bad_threshold_and_bad_edges():
    a = np.zeros((4, 4))
    with pytest.raises(ValueError, match="threshold"):
        phongref.compare(a, a, threshold=float("nan"))
    with pytest.raises(ValueError, match="edges must be an"):
        phongref.compare(a, a, edges=np.zeros((4, 4), np.uint8))


@pytest.mark.parametrize("kwargs, message", [
    ({"backend": "vulkan"}, "backend must be one of"),
    ({"size": (0, 64)}, "size must be"),
    ({"size": "64x64"}, "size must be"),
    ({"backend": "cpu", "frag": "my.frag"}, "need backend='gpu'"),
    ({"precision": "float16"}, "precision must be one of"),
    ({"mesh": np.zeros((3, 3))}, "mesh must be"),
])
def test_render_refuses_bad_arguments_naming_them(scene_file, kwargs, message):
    with pytest.raises(ValueError, match=message):
        phongref.render(scene_file, **kwargs)


SQUARE = [[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]]


def test_a_mesh_from_arrays_renders_the_same_as_a_polygon_list_or_offsets(scene_file):
    as_quads = phongref.mesh_from_arrays(SQUARE, [[0, 1, 2, 3]])
    as_list = phongref.mesh_from_arrays(np.array(SQUARE), [(0, 1, 2, 3)])
    as_offsets = phongref.mesh_from_arrays(SQUARE, np.array([0, 1, 2, 3]), offsets=[0, 4])
    for mesh in (as_list, as_offsets):
        assert np.array_equal(mesh.indices, as_quads.indices) and np.array_equal(mesh.offsets, as_quads.offsets)
    assert np.allclose(as_quads.corner_normals, [0, 0, 1])
    gpu = phongref.render(scene_file, "gpu", mesh=as_quads)
    cpu = phongref.render(scene_file, "cpu", mesh=as_quads)
    result = phongref.compare(gpu, cpu)
    assert result.passed and result.covered > 100
    # The square spans x and y in [-0.5, 0.5]: far smaller than the dodecahedron.
    assert result.covered < phongref.render(scene_file, "cpu").coverage.sum()


def test_mesh_normals_per_vertex_or_per_corner_are_normalized():
    tilted = [[0, 0, 2]] * 4
    per_vertex = phongref.mesh_from_arrays(SQUARE, [[0, 1, 2, 3]], normals=tilted)
    per_corner = phongref.mesh_from_arrays(SQUARE, [[0, 1, 2], [0, 2, 3]], normals=[[0, 1, 1]] * 6)
    assert np.allclose(per_vertex.corner_normals, [0, 0, 1])
    assert np.allclose(per_corner.corner_normals, [0, 2**-0.5, 2**-0.5])


@pytest.mark.parametrize("positions, polygons, kwargs, message", [
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], {}, r"positions must be a \(V, 3\) float array"),
    ([["a", "b", "c"]] * 3, [[0, 1, 2]], {}, "positions must be a float array"),
    ([[0, 0, float("nan")], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], {}, "positions holds NaN"),
    (SQUARE, [[0, 1, 7]], {}, "index 7 is out of range for 4 positions"),
    (SQUARE, [[0, 1]], {}, "polygon 0 has fewer than 3 corners"),
    (SQUARE, [[0.0, 1.0, 2.0]], {}, "polygons must be integers"),
    (SQUARE, [[0, 1, 1]], {}, "polygon 0 has no area"),
    (SQUARE, [0, 1, 2, 3], {"offsets": [0, 3]}, "offsets"),
    (SQUARE, [[0, 1, 2]], {"normals": [[0, 0, 1]] * 2}, r"normals must be \(V, 3\)"),
    (SQUARE, [[0, 1, 2]], {"normals": [[0, 0, 0]] * 4}, "zero vector"),
    (SQUARE, "0 1 2", {}, "polygons must be"),
])
def test_mesh_from_arrays_refuses_bad_arrays_naming_the_argument(positions, polygons, kwargs, message):
    with pytest.raises(ValueError, match=message):
        phongref.mesh_from_arrays(positions, polygons, **kwargs)


def test_a_trimesh_renders_with_the_seeds_averaged_normals(scene_file):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=1, radius=0.8)
    mesh = phongref.mesh_from_trimesh(sphere)
    assert mesh.n_polygons == len(sphere.faces)
    # On a once-subdivided icosahedron every vertex's faces lie symmetrically
    # about it, so the unweighted average is the true normal: the unit vector
    # of the vertex.
    assert np.allclose(mesh.corner_normals, (sphere.vertices / 0.8)[mesh.indices], rtol=0, atol=EXACT_TOL)
    gpu = phongref.render(scene_file, "gpu", mesh=sphere)
    result = phongref.compare(gpu, phongref.render(scene_file, "cpu", mesh=sphere))
    assert result.passed and result.covered > 0
    with pytest.raises(ValueError, match="expected a trimesh.Trimesh"):
        phongref.mesh_from_trimesh(np.zeros(3))


def test_one_gl_context_serves_every_render(scene_file):
    phongref.render(scene_file, "gpu")
    first = get_context()
    phongref.render(scene_file, "gpu")
    assert get_context() is first


def test_an_image_saves_as_exr_and_png(scene_file, tmp_path):
    from phongref.cpu_ref.output import read_image

    image = phongref.render(scene_file, "cpu")
    pixels, channels = read_image(image.save(tmp_path / "out.exr"))
    assert channels == ("R", "G", "B", "A", "Z")
    assert np.array_equal(pixels[..., :4], image.rgba) and np.array_equal(pixels[..., 4], image.depth)
    png, _ = read_image(image.save(tmp_path / "out.png"))
    assert png.shape == (48, 64, 4)


def test_the_cpu_thread_count_is_an_argument_and_never_changes_the_image(scene_file):
    from phongref.runtime import threads

    one = phongref.render(scene_file, "cpu", threads=1)
    assert threads.last_used().threads == 1 and threads.last_used().source == "caller"
    two = phongref.render(scene_file, "cpu", threads=2)
    assert threads.last_used().threads == min(2, threads.max_threads())
    assert np.array_equal(one.rgba, two.rgba)
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(ValueError, match="threads must be an integer >= 1"):
            phongref.render(scene_file, "cpu", threads=bad)
