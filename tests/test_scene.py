"""Scene files, defaults and the transforms they lead to."""

import numpy as np
import pytest

from phongref.runtime.errors import InputError
from phongref.cpu_ref.solids import cube, dodecahedron
from phongref.cpu_ref.pipeline import prepare
from phongref.cpu_ref.scene import Camera, Material, Model, Scene
from phongref.cpu_ref.scene_file import load_scene, parse_scene
from phongref.cpu_ref.transforms import FIT_SLACK, camera_basis, model_matrix, model_transforms, scene_transforms
from tolerances import EXACT_TOL


def test_default_camera_puts_the_eye_at_0_0_6_looking_down_minus_z():
    basis = camera_basis(Camera())
    assert basis.eye == pytest.approx([0, 0, 6])
    assert basis.f == pytest.approx([0, 0, -1])
    assert basis.r == pytest.approx([1, 0, 0])  # +x to the right of the image
    assert basis.u == pytest.approx([0, 1, 0])  # +y up
    t = scene_transforms(Scene(), dodecahedron().positions)
    assert t.view @ [0, 0, 6, 1] == pytest.approx([0, 0, 0, 1])
    assert t.view @ [0, 0, 0, 1] == pytest.approx([0, 0, -6, 1])


def test_vup_need_not_be_perpendicular_to_vpn():
    basis = camera_basis(Camera(vup=(0.0, 1.0, 0.5)))
    assert basis.u == pytest.approx([0, 1, 0])


def test_rotation_is_x_then_y_then_z_counter_clockwise_from_the_positive_axis():
    rz = model_matrix(Model(rotate=(0.0, 0.0, 90.0)))
    assert rz[:3, :3] @ [1, 0, 0] == pytest.approx([0, 1, 0], abs=EXACT_TOL)
    # X first: (0, 1, 0) -> (0, 0, 1) about X, then about Y by 90: (0, 0, 1) -> (1, 0, 0).
    rxy = model_matrix(Model(rotate=(90.0, 90.0, 0.0), translate=(1.0, 2.0, 3.0)))
    assert (rxy @ [0, 1, 0, 1])[:3] == pytest.approx([2, 2, 3], abs=EXACT_TOL)


def test_near_and_far_are_fitted_to_the_bounds_unless_given():
    t = scene_transforms(Scene(), dodecahedron().positions)
    assert 4.9 < t.near < 5.0 and 7.0 < t.far < 7.1  # the unit sphere seen from 6 away
    given = scene_transforms(Scene(camera=Camera(near=0.5, far=50.0)), dodecahedron().positions)
    assert (given.near, given.far) == (0.5, 50.0)


def test_a_scene_file_names_only_what_differs(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[material]\nn = 10\n[lights]\npoints = [{ position = [0, 0, 2] }]\n')
    scene = load_scene(path)
    assert scene.material.n == 10 and scene.material.ka == 0.2
    assert scene.lights.points[0].ip == 1.0
    assert scene.camera == Camera() and scene.image.width == 512


def test_colours_are_scalars_or_rgb_triples_and_scalars_stay_floats(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[material]\nkd = [0.8, 0.3, 0]\nks = 0.4\n'
                    '[lights]\nia = [1, 0.5, 0.25]\npoints = [{ position = [0, 0, 2], ip = [1, 1, 0.5] }, { position = [1, 0, 2] }]\n')
    scene = load_scene(path)
    assert scene.material.kd == (0.8, 0.3, 0.0) and all(type(c) is float for c in scene.material.kd)
    assert scene.material.ks == 0.4 and type(scene.material.ks) is float and scene.material.ka == 0.2
    assert scene.lights.ia == (1.0, 0.5, 0.25)
    assert [p.ip for p in scene.lights.points] == [(1.0, 1.0, 0.5), 1.0]
    assert Scene().material == load_scene(_empty(tmp_path)).material  # grey scenes as before


def _empty(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    return path


def test_obj_mesh_paths_are_relative_to_the_scene_file(tmp_path):
    (tmp_path / "sub" / "meshes").mkdir(parents=True)
    path = tmp_path / "sub" / "s.toml"
    path.write_text('[model]\nmesh = "meshes/../meshes/m.obj"\n')
    (tmp_path / "sub" / "meshes" / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert load_scene(path).model.mesh.name == str(tmp_path / "sub" / "meshes" / "m.obj")


def test_an_obj_path_out_of_the_scene_folder_needs_that_folder_named(tmp_path):
    (tmp_path / "sub").mkdir()
    path = tmp_path / "sub" / "s.toml"
    path.write_text('[model]\nmesh = "../m.obj"\n')
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match=r"s.toml: \[model\] mesh: '../m.obj' leads outside the scene's folder"):
        load_scene(path)
    assert load_scene(path, mesh_dirs=(tmp_path,)).model.mesh.name == str(tmp_path / "m.obj")


@pytest.mark.parametrize(
    "doc, expected",
    [
        ({"camera": {"fvo": 30}}, "[camera]: unknown key 'fvo'; did you mean 'fov'?"),
        ({"materail": {}}, "top level: unknown key 'materail'; did you mean 'material'?"),
        ({"image": {"width": "big"}}, "[image] width: expected an integer, got string 'big'"),
        ({"image": {"height": 0}}, "[image] height: expected 1 to 8192 pixels, got 0"),
        ({"image": {"width": -4}}, "[image] width: expected 1 to 8192 pixels, got -4"),
        ({"material": {"kd": float("nan")}}, "[material] kd: expected a finite number, got nan"),
        ({"material": {"n": -1}}, "[material] n: expected an exponent >= 0"),
        ({"material": {"n": 1e39}}, "[material] n: expected at most 3.403e+38 (float32's largest), got 1e+39"),
        ({"material": {"ks": [0.1, 1e300, 0.1]}}, "[material] ks: expected at most 3.403e+38 (float32's largest)"),
        ({"lights": {"ia": 4e38}}, "[lights] ia: expected at most 3.403e+38 (float32's largest), got 4e+38"),
        ({"lights": {"points": [{"position": [0, 0, 1e39]}]}},
         "[lights.points[0]] position: expected at most 3.403e+38 (float32's largest)"),
        ({"shading": {"specular_eval": "exact"}}, "[shading] specular_eval:"),
        ({"camera": {"vup": [0, 0, 2]}}, "[camera] vup: is parallel to vpn"),
        ({"camera": {"fov": 180}}, "[camera] fov: expected degrees in (0, 180), got 180.0"),
        ({"camera": {"vrp": [0, 1]}}, "[camera] vrp: expected an array of 3 numbers, got array of 2"),
        ({"camera": {"near": 2, "far": 1}}, "[camera] far: expected a distance > near"),
        ({"shading": {"model": "toon"}}, "[shading] model: expected one of 'phong', 'gouraud', 'flat'"),
        ({"shading": {"cull": 1}}, "[shading] cull: expected true or false"),
        ({"lights": {"points": [{"ip": 1}]}}, "[lights.points[0]] position: missing"),
        ({"lights": {"points": [{"position": [0, 0, 1], "ipp": 1}]}}, "did you mean 'ip'?"),
        ({"material": {"kd": [0.5, 0.5]}}, "[material] kd: expected a number or an array [r, g, b] of 3 numbers, got array of 2"),
        ({"material": {"ka": [0.1, -0.1, 0.1]}}, "[material] ka: expected a coefficient >= 0 in each of r, g, b, got -0.1 for g"),
        ({"material": {"ks": [0.1, 0.1, float("inf")]}}, "[material] ks: expected [r, g, b] of finite numbers, got inf for b"),
        ({"material": {"kd": [True, 0.1, 0.1]}}, "[material] kd: expected [r, g, b] of numbers, got boolean true for r"),
        ({"lights": {"ia": {"r": 1}}}, "[lights] ia: expected a number or an array [r, g, b], got table"),
        ({"lights": {"points": [{"position": [0, 0, 1], "ip": [1, 1, -1]}]}},
         "[lights.points[0]] ip: expected an intensity >= 0 in each of r, g, b, got -1 for b"),
    ],
)
def test_bad_scenes_name_file_key_and_expectation(doc, expected):
    with pytest.raises(InputError) as info:
        parse_scene(doc, "bad.toml")
    message = str(info.value)
    assert message.startswith("bad.toml: ") and expected in message
    assert "\n" not in message


# --- several models ---------------------------------------------------------------

TWO_MODELS = """
[material]
kd = 0.7

[[models]]
mesh = "cube"
rotate = [0, 45, 0]
translate = [-1.5, 0, 0]
normals = "face"
[models.material]
ks = 0.1
n = 20

[[models]]
translate = [1.5, 0, 0]
normals = 30
"""


def test_models_each_have_their_mesh_placement_normals_and_material(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO_MODELS)
    scene = load_scene(path)
    first, second = scene.models
    assert (first.mesh.name, first.rotate, first.translate, first.normals) == ("cube", (0, 45, 0), (-1.5, 0, 0), "face")
    assert (second.mesh.name, second.rotate, second.translate, second.normals) == ("dodecahedron", (0, 0, 0), (1.5, 0, 0), 30.0)
    # A model's own keys, then the scene's [material], then the seed's defaults.
    assert scene.material_of(first) == Material(ka=0.2, kd=0.7, ks=0.1, n=20.0)
    assert scene.material_of(second) == Material(ka=0.2, kd=0.7, ks=0.5, n=100.0)
    with pytest.raises(ValueError, match="2 models"):
        scene.model  # noqa: B018 -- no single model to speak of


def test_the_seed_model_section_is_one_model_with_the_scene_material(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('[model]\nmesh = "cube"\nnormals = "face"\n[model.material]\nka = 0.3\n[material]\nka = 0.1\nkd = 0.6\n')
    scene = load_scene(path)
    assert len(scene.models) == 1 and scene.model.mesh.name == "cube" and scene.model.normals == "face"
    assert scene.material_of(scene.model) == Material(ka=0.3, kd=0.6, ks=0.5, n=100.0)
    assert load_scene(tmp_path / "one.toml").with_overrides(model={"rotate": (1.0, 2.0, 3.0)}).model.rotate == (1, 2, 3)


def test_models_naming_the_same_mesh_and_normals_share_one_loaded_mesh():
    scene = parse_scene({"models": [{"mesh": "cube"}, {"mesh": "cube", "translate": [2, 0, 0]},
                                    {"mesh": "cube", "normals": "face"}]}, "s.toml")
    a, b, c = (m.mesh for m in scene.models)
    assert a is b and a is not c
    assert np.array_equal(c.corner_normals, cube("face").corner_normals)


def test_a_model_may_hold_a_mesh_object_which_is_used_as_it_is():
    mesh = cube("face")
    scene = Scene(models=(Model(mesh=mesh), Model(mesh="cube", translate=(3.0, 0.0, 0.0))))
    prepared = prepare(scene)
    assert prepared.models[0].mesh is mesh
    assert prepared.models[1].mesh.name == "cube"


def test_a_mesh_that_cannot_be_loaded_at_prepare_names_the_model():
    scene = Scene(models=(Model(), Model(mesh="dodecahedrn")), source="api scene")
    with pytest.raises(InputError, match=r"^api scene: \[models\[1\]\] mesh: 'dodecahedrn' .* did you mean 'dodecahedron'\?$"):
        prepare(scene)


def test_fitted_near_and_far_enclose_every_model():
    # Points at z = +-1, as one model at z = 0 and one at z = -10, seen from the
    # eye at z = 6: the bounding sphere of both runs from z = 1 to z = -11
    # (centre -5, radius 6), so near = 11 - 6 * 1.01 and far = 11 + 6 * 1.01.
    scene = Scene(models=(Model(), Model(translate=(0.0, 0.0, -10.0))))
    t = model_transforms(scene, [np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])] * 2)
    for tr in t:
        assert (tr.near, tr.far) == pytest.approx((11 - 6 * (1 + FIT_SLACK), 11 + 6 * (1 + FIT_SLACK)))
    assert (t[1].model @ [0, 0, 0, 1])[:3] == pytest.approx([0, 0, -10])
    assert np.array_equal(t[0].view, t[1].view) and np.array_equal(t[0].projection, t[1].projection)
