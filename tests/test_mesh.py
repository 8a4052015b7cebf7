"""Meshes: built-in solids against their analytic truth, OBJ reading and its errors."""

import itertools
import pathlib

import numpy as np
import pytest

from phongref.runtime.errors import InputError
from phongref.cpu_ref.mesh import MAX_SUBDIVISIONS, load_mesh
from phongref.cpu_ref.mesh_type import Mesh
from phongref.cpu_ref.normals import corner_normals, fan_triangles, newell_normals, polygon_centers, vertex_normals
from phongref.cpu_ref.obj import read_obj
from phongref.cpu_ref.solids import cube, dodecahedron, icosphere

# Exact-in-real-arithmetic quantities computed in float64 from O(1)
# coordinates: a handful of operations each rounding at 2.2e-16, so 1e-12
# leaves three orders of margin without hiding a wrong formula.
EXACT = 1e-12

# Icosphere vertex normals average the flat normals of the 5 or 6 triangles
# around a vertex, which are not symmetric about the radius from level 2 on.
# Measured worst lean: 0.0133 rad at level 2, then about halving per level
# (0.0083, 0.0043, ...); levels 0 and 1 are radial by symmetry.
ICOSPHERE_NORMAL_LEAN = 0.02

PHI = (1.0 + 5.0 ** 0.5) / 2.0
TETRA_V = "v 1 1 1\nv 1 -1 -1\nv -1 1 -1\nv -1 -1 1\n"
# Worked by hand: (v2 - v1) x (v3 - v1) = (4, 4, -4), pointing away from v4.
TETRA_F = [(1, 2, 3), (1, 4, 2), (1, 3, 4), (2, 4, 3)]


# --- helpers ------------------------------------------------------------------


def polygons(mesh: Mesh) -> list[tuple[int, ...]]:
    return [tuple(int(i) for i in mesh.polygon(p)) for p in range(mesh.n_polygons)]


def directed_edges(mesh: Mesh) -> list[tuple[int, int]]:
    return [(poly[k], poly[(k + 1) % len(poly)]) for poly in polygons(mesh) for k in range(len(poly))]


def write_obj(tmp_path: pathlib.Path, text: str, name: str = "m.obj") -> pathlib.Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def tetra_obj(corner: str) -> str:
    """The tetrahedron with 4 vt and 4 vn lines, each face corner written as
    `corner` formatted with v = the vertex index and neg = minus its relative index."""
    faces = "".join("f " + " ".join(corner.format(v=v, neg=5 - v) for v in face) + "\n"
                    for face in TETRA_F)
    return TETRA_V + "vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n" + TETRA_V.replace("v ", "vn ") + faces


def assert_closed(mesh: Mesh) -> None:
    """Every edge in exactly 2 polygons, traversed in opposite directions."""
    edges = directed_edges(mesh)
    assert len(set(edges)) == len(edges), "a directed edge is used twice (winding flips)"
    assert all((b, a) in set(edges) for a, b in edges), "an edge has only one polygon"


# --- built-in dodecahedron ------------------------------------------------------


def test_dodecahedron_vertices_follow_the_contract_order():
    s = 1.0 / 3.0 ** 0.5
    expected = [(-1, -1, -1), (-1, -1, 1), (-1, 1, -1), (-1, 1, 1),
                (1, -1, -1), (1, -1, 1), (1, 1, -1), (1, 1, 1),
                (0, -1 / PHI, -PHI), (-1 / PHI, -PHI, 0), (-PHI, 0, -1 / PHI),
                (0, -1 / PHI, PHI), (-1 / PHI, PHI, 0), (-PHI, 0, 1 / PHI),
                (0, 1 / PHI, -PHI), (1 / PHI, -PHI, 0), (PHI, 0, -1 / PHI),
                (0, 1 / PHI, PHI), (1 / PHI, PHI, 0), (PHI, 0, 1 / PHI)]
    np.testing.assert_allclose(dodecahedron().positions, np.array(expected) * s, rtol=0, atol=EXACT)


def test_dodecahedron_has_12_pentagons_30_edges_each_in_two_faces_3_faces_per_vertex():
    mesh = dodecahedron()
    assert (mesh.n_vertices, mesh.n_polygons) == (20, 12)
    assert all(len(poly) == 5 for poly in polygons(mesh))
    undirected = [frozenset(e) for e in directed_edges(mesh)]
    assert len(set(undirected)) == 30
    assert all(undirected.count(e) == 2 for e in set(undirected))
    assert np.bincount(mesh.indices).tolist() == [3] * 20


def test_dodecahedron_is_closed_with_consistent_winding():
    assert_closed(dodecahedron())


def test_dodecahedron_first_pentagon_worked_by_hand():
    # Normal direction (-phi, -1, 0): vertices 0, 9, 1, 13, 10 all have dot
    # product phi + 1 with it; (v9 - v0) x (v1 - v9) is parallel to it.
    mesh = dodecahedron()
    assert polygons(mesh)[0] == (0, 9, 1, 13, 10)
    expected = np.array([-PHI, -1.0, 0.0]) / np.hypot(PHI, 1.0)
    np.testing.assert_allclose(newell_normals(mesh.positions, mesh.indices, mesh.offsets)[0],
                               expected, rtol=0, atol=EXACT)


def test_dodecahedron_pentagons_are_planar():
    mesh = dodecahedron()
    normals = newell_normals(mesh.positions, mesh.indices, mesh.offsets)
    for p, poly in enumerate(polygons(mesh)):
        heights = mesh.positions[list(poly)] @ normals[p]
        assert np.ptp(heights) < EXACT


def test_dodecahedron_pentagons_wind_counter_clockwise_seen_from_outside():
    mesh = dodecahedron()
    normals = newell_normals(mesh.positions, mesh.indices, mesh.offsets)
    centers = polygon_centers(mesh.positions, mesh.indices, mesh.offsets)
    # Newell normal away from the origin means counter-clockwise from outside;
    # for a regular pentagon it is moreover exactly along its centre.
    np.testing.assert_allclose(normals, centers / np.linalg.norm(centers, axis=1, keepdims=True),
                               rtol=0, atol=EXACT)
    # Convex: every consecutive corner triple turns the same way as the polygon.
    for p, poly in enumerate(polygons(mesh)):
        pts = mesh.positions[list(poly)]
        turns = np.cross(np.roll(pts, -1, 0) - pts, np.roll(pts, -2, 0) - np.roll(pts, -1, 0))
        assert np.all(turns @ normals[p] > 0)


def test_dodecahedron_pentagons_start_at_their_lowest_vertex_and_are_sorted():
    polys = polygons(dodecahedron())
    assert all(poly[0] == min(poly) for poly in polys)
    assert [sorted(p) for p in polys] == sorted(sorted(p) for p in polys)


def test_dodecahedron_vertices_lie_on_the_unit_sphere():
    np.testing.assert_allclose(np.linalg.norm(dodecahedron().positions, axis=1), 1.0,
                               rtol=0, atol=EXACT)


def test_dodecahedron_vertex_normals_are_radial():
    # By symmetry the three pentagons at a vertex sum to the radial direction.
    mesh = dodecahedron()
    normals = vertex_normals(mesh.positions, mesh.indices, mesh.offsets)
    np.testing.assert_allclose(normals, mesh.positions, rtol=0, atol=EXACT)
    np.testing.assert_allclose(mesh.corner_normals, mesh.positions[mesh.indices], rtol=0, atol=EXACT)


# --- built-in cube and icosphere --------------------------------------------------


def test_cube_quads_worked_by_hand():
    mesh = cube()
    expected_positions = np.array(list(itertools.product((-1, 1), repeat=3))) / 3.0 ** 0.5
    np.testing.assert_allclose(mesh.positions, expected_positions, rtol=0, atol=EXACT)
    # x = -1: (0,1,3,2); y = -1: (0,4,5,1); z = -1: (0,2,6,4); z = +1: (1,5,7,3);
    # y = +1: (2,3,7,6); x = +1: (4,6,7,5), each checked by an edge cross product.
    assert polygons(mesh) == [(0, 1, 3, 2), (0, 4, 5, 1), (0, 2, 6, 4),
                              (1, 5, 7, 3), (2, 3, 7, 6), (4, 6, 7, 5)]
    assert_closed(mesh)


def test_cube_vertex_normals_are_radial():
    mesh = cube()
    np.testing.assert_allclose(mesh.corner_normals, mesh.positions[mesh.indices], rtol=0, atol=EXACT)


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_icosphere_counts_and_closed_triangles(n):
    mesh = icosphere(n)
    assert mesh.n_vertices == 10 * 4 ** n + 2
    assert mesh.n_polygons == 20 * 4 ** n
    assert np.all(np.diff(mesh.offsets) == 3)
    assert_closed(mesh)


@pytest.mark.parametrize("n", [0, 1])
def test_icosphere_vertex_normals_are_radial_at_levels_0_and_1(n):
    # Every vertex of these two levels sits on a symmetry axis of its fan.
    mesh = icosphere(n)
    np.testing.assert_allclose(mesh.corner_normals, mesh.positions[mesh.indices], rtol=0, atol=EXACT)


@pytest.mark.parametrize("n", [0, 2, 4])
def test_icosphere_is_on_the_unit_sphere_wound_outward_with_nearly_radial_normals(n):
    mesh = icosphere(n)
    np.testing.assert_allclose(np.linalg.norm(mesh.positions, axis=1), 1.0, rtol=0, atol=EXACT)
    normals = newell_normals(mesh.positions, mesh.indices, mesh.offsets)
    centers = polygon_centers(mesh.positions, mesh.indices, mesh.offsets)
    assert np.all(np.sum(normals * centers, axis=1) > 0)
    cosines = np.sum(mesh.corner_normals * mesh.positions[mesh.indices], axis=1)
    assert np.all(np.arccos(np.clip(cosines, -1, 1)) < ICOSPHERE_NORMAL_LEAN)


def test_icosphere_shares_edge_midpoints():
    positions = icosphere(3).positions
    assert len(np.unique(np.round(positions, 9), axis=0)) == len(positions)


# --- load_mesh ------------------------------------------------------------------


@pytest.mark.parametrize("spec,n_polygons", [("dodecahedron", 12), ("cube", 6),
                                             ("icosphere:0", 20), ("icosphere:2", 320)])
def test_load_mesh_builds_the_named_built_in(spec, n_polygons):
    mesh = load_mesh(spec)
    assert (mesh.name, mesh.n_polygons) == (spec, n_polygons)


@pytest.mark.parametrize("spec", ["icosphere", f"icosphere:{MAX_SUBDIVISIONS + 1}",
                                  "icosphere:-1", "icosphere:x", "icosphere: 2"])
def test_load_mesh_refuses_an_icosphere_without_a_valid_level(spec):
    with pytest.raises(InputError, match=r"icosphere:N with N an integer in 0\.\.8"):
        load_mesh(spec)


@pytest.mark.parametrize("spec", ["sphere", "Cube", "models/thing.ply"])
def test_load_mesh_names_the_built_ins_for_an_unknown_name(spec):
    with pytest.raises(InputError, match="cube, dodecahedron, icosphere:N") as info:
        load_mesh(spec)
    assert repr(spec) in str(info.value)


@pytest.mark.parametrize("spec,suggestion", [("dodecahedrn", "dodecahedron"), ("dodecahedra", "dodecahedron"),
                                             ("cub", "cube"), ("Cube", "cube"), ("icosphre:3", "icosphere:3"),
                                             ("isosphere", "icosphere:N")])
def test_a_misspelt_built_in_name_gets_a_did_you_mean(spec, suggestion):
    with pytest.raises(InputError) as info:
        load_mesh(spec)
    assert str(info.value).endswith(f"; did you mean '{suggestion}'?")


@pytest.mark.parametrize("spec", ["models/thing.ply", "teapot"])
def test_a_name_like_no_built_in_gets_no_suggestion(spec):
    with pytest.raises(InputError) as info:
        load_mesh(spec)
    assert "did you mean" not in str(info.value)


def test_load_mesh_returns_a_mesh_as_it_is():
    mesh = cube()
    assert load_mesh(mesh) is mesh
    assert load_mesh(mesh, normals="face") is mesh  # its own corner normals, not remade


def test_load_mesh_resolves_obj_paths_against_base_dir(tmp_path):
    (tmp_path / "models").mkdir()
    path = write_obj(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "models/tri.obj")
    assert load_mesh("models/tri.obj", tmp_path).n_polygons == 1
    assert load_mesh(str(path), tmp_path / "elsewhere").n_polygons == 1  # absolute as given


# --- polygon geometry -----------------------------------------------------------


def test_fan_of_a_pentagon_uses_corners_0_1_2_then_0_2_3_then_0_3_4():
    assert fan_triangles(np.array([7, 3, 9, 4, 1]), np.array([0, 5])).tolist() == [
        [0, 1, 2], [0, 2, 3], [0, 3, 4]]


def test_fan_corner_indices_continue_across_polygons():
    # A triangle (corners 0..2) then a quad (corners 3..6).
    triangles = fan_triangles(np.arange(7), np.array([0, 3, 7]))
    assert triangles.dtype == np.int64
    assert triangles.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6]]


def test_unit_square_normal_center_and_vertex_normals():
    positions = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    indices, offsets = np.arange(4), np.array([0, 4])
    assert newell_normals(positions, indices, offsets).tolist() == [[0.0, 0.0, 1.0]]
    assert polygon_centers(positions, indices, offsets).tolist() == [[0.5, 0.5, 0.0]]
    assert vertex_normals(positions, indices, offsets).tolist() == [[0.0, 0.0, 1.0]] * 4


def test_vertex_normals_are_unweighted_over_polygons_not_triangles():
    # Vertex 0 is shared by a big quad in z = 0 (normal +z) and a small
    # triangle in x = 0 (normal -x): the vertex normal bisects them whatever
    # their areas or triangle counts.
    positions = np.array([[0.0, 0, 0], [5, 0, 0], [5, 5, 0], [0, 5, 0], [0, 0, 0.1]])
    indices = np.array([0, 1, 2, 3, 0, 4, 3])
    offsets = np.array([0, 4, 7])
    np.testing.assert_allclose(vertex_normals(positions, indices, offsets)[0],
                               [-0.5 ** 0.5, 0.0, 0.5 ** 0.5], rtol=0, atol=EXACT)


def test_newell_normal_of_a_polygon_far_from_the_origin():
    positions = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]) + 1e6
    np.testing.assert_allclose(newell_normals(positions, np.arange(3), np.array([0, 3])),
                               [[0.0, 0.0, 1.0]], rtol=0, atol=EXACT)


def test_mesh_arrays_are_read_only():
    mesh = cube()
    with pytest.raises(ValueError):
        mesh.positions[0, 0] = 2.0


# --- OBJ --------------------------------------------------------------------------


def test_obj_tetrahedron_gets_radial_vertex_normals(tmp_path):
    text = TETRA_V + "".join(f"f {a} {b} {c}\n" for a, b, c in TETRA_F)
    mesh = read_obj(write_obj(tmp_path, text))
    assert polygons(mesh) == [tuple(v - 1 for v in face) for face in TETRA_F]
    assert_closed(mesh)
    radial = mesh.positions / np.linalg.norm(mesh.positions, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.corner_normals, radial[mesh.indices], rtol=0, atol=EXACT)


@pytest.mark.parametrize("corner", ["{v}", "{v}/{v}", "{v}//{v}", "{v}/{v}/{v}",
                                    "-{neg}", "-{neg}/-{neg}/-{neg}"])
def test_obj_index_forms_and_negative_indices_give_the_same_mesh(tmp_path, corner):
    # The vn lines repeat the positions, which for this tetrahedron are the
    # radial directions, i.e. the computed normals: every form must agree.
    reference = read_obj(write_obj(tmp_path, tetra_obj("{v}"), "ref.obj"))
    mesh = read_obj(write_obj(tmp_path, tetra_obj(corner)))
    np.testing.assert_array_equal(mesh.positions, reference.positions)
    np.testing.assert_array_equal(mesh.indices, reference.indices)
    np.testing.assert_array_equal(mesh.offsets, reference.offsets)
    np.testing.assert_allclose(mesh.corner_normals, reference.corner_normals, rtol=0, atol=EXACT)


def test_obj_vn_used_when_every_corner_names_one(tmp_path):
    faces = "".join(f"f {a}//1 {b}//1 {c}//1\n" for a, b, c in TETRA_F)
    mesh = read_obj(write_obj(tmp_path, TETRA_V + "vn 0 0 2\n" + faces))
    assert mesh.corner_normals.tolist() == [[0.0, 0.0, 1.0]] * 12  # normalized


def test_obj_vn_ignored_when_one_corner_names_none(tmp_path):
    faces = "".join(f"f {a}//1 {b}//1 {c}//1\n" for a, b, c in TETRA_F[1:])
    a, b, c = TETRA_F[0]
    mesh = read_obj(write_obj(tmp_path, TETRA_V + "vn 0 0 2\n" + faces + f"f {a}//1 {b} {c}//1\n"))
    computed = vertex_normals(mesh.positions, mesh.indices, mesh.offsets)[mesh.indices]
    np.testing.assert_allclose(mesh.corner_normals, computed, rtol=0, atol=EXACT)


def test_obj_quad_stays_one_polygon(tmp_path):
    mesh = read_obj(write_obj(tmp_path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"))
    assert mesh.n_polygons == 1
    assert mesh.offsets.tolist() == [0, 4]
    assert mesh.corner_normals.tolist() == [[0.0, 0.0, 1.0]] * 4


def test_obj_ignores_other_keywords_comments_and_blank_lines(tmp_path):
    text = ("# a comment\n\nmtllib m.mtl\no thing\ng group\ns 1\nusemtl red\n"
            "v 0 0 0 1\nv 1 0 0 0.5 0.5 0.5\nv 0 1 0  # trailing comment\n"
            "vp 0.5\ncstype bezier\nf 1 2 3\r\n")
    mesh = read_obj(write_obj(tmp_path, text))
    assert polygons(mesh) == [(0, 1, 2)]
    assert mesh.positions.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def test_obj_positive_indices_may_refer_forward(tmp_path):
    mesh = read_obj(write_obj(tmp_path, "f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"))
    assert polygons(mesh) == [(0, 1, 2)]


TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"  # lines 1..3


@pytest.mark.parametrize("text,line,what", [
    ("v 0 0\n", 1, "v needs x y z"),
    ("v 0 0 0 0 0\n", 1, "got 5 values"),
    ("v 0 zero 0\n", 1, "'zero' is not a number"),
    ("v 0 0 nan\n", 1, "'nan' is not finite"),
    (TRI + "vn 0 0\n", 4, "vn needs x y z"),
    (TRI + "vn 0 0 inf\n", 4, "not finite"),
    (TRI + "vn 0 0 0\n", 4, "vn has zero length"),
    (TRI + "f 1 2\n", 4, "face has 2 corners"),
    (TRI + "f 1 2 0\n", 4, "face index 0 is invalid"),
    (TRI + "f 1 2 9\n", 4, "face index 9 out of range (the file has 3 vertices)"),
    (TRI + "f 1 2 -4\n", 4, "face index -4 out of range (3 vertices precede this line)"),
    (TRI + "f 1 2 x\n", 4, "face index 'x' is not an integer"),
    (TRI + "f 1 2 3/\n", 4, "face corner '3/' is not v, v/t, v//n or v/t/n"),
    (TRI + "f 1 2 3//\n", 4, "face corner '3//'"),
    (TRI + "f 1 2 3/1/1/1\n", 4, "face corner '3/1/1/1'"),
    (TRI + "f 1 2 /3\n", 4, "face corner '/3'"),
    (TRI + "f 1 2 3/0\n", 4, "face texture index 0 is invalid"),
    (TRI + "vn 0 0 1\nf 1//1 2//1 3//2\n", 5,
     "face normal index 2 out of range (the file has 1 normals)"),
    (TRI + "f 1//-1 2 3\n", 4, "face normal index -1 out of range (0 normals precede"),
    (TRI + "f 1 2 1\n", 4, "face uses vertex 1 twice"),
    (TRI + "v 2 0 0\nf 1 2 3\nf 1 2 4\n", 6, "face has zero area"),
    (TRI + "v 0 0 0\nf 1 2 3\nf 1 4 2\n", 6, "face has zero area"),
    (TRI + "f 1 2 3\nf 1 3 2\n", 1, "vertex 1 has no normal"),
])
def test_obj_error_names_path_and_line(tmp_path, text, line, what):
    path = write_obj(tmp_path, text)
    with pytest.raises(InputError) as info:
        read_obj(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: ")
    assert what in message
    assert "\n" not in message


def test_obj_without_faces_is_an_error(tmp_path):
    path = write_obj(tmp_path, TRI + "# no faces\n")
    with pytest.raises(InputError, match="no faces") as info:
        read_obj(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_obj_is_an_error_naming_the_path(tmp_path):
    path = tmp_path / "absent.obj"
    with pytest.raises(InputError, match="cannot read mesh") as info:
        load_mesh("absent.obj", tmp_path)
    assert str(info.value).startswith(f"{path}: cannot read mesh: ")


def test_icosphere_at_the_largest_level_load_mesh_accepts():
    mesh = load_mesh(f"icosphere:{MAX_SUBDIVISIONS}")
    assert mesh.n_polygons == 20 * 4 ** MAX_SUBDIVISIONS == 1_310_720
    assert mesh.n_vertices == 10 * 4 ** MAX_SUBDIVISIONS + 2


# --- normals modes and smoothing groups ----------------------------------------

ROOT3 = 3.0 ** 0.5


def test_face_normals_give_every_corner_its_polygons_plane_normal():
    mesh = cube("face")
    for p in range(mesh.n_polygons):
        normals = mesh.corner_normals[mesh.offsets[p]:mesh.offsets[p + 1]]
        axis = np.round(mesh.positions[mesh.polygon(p)].mean(axis=0) * ROOT3)  # the face's centre is on its axis
        assert np.array_equal(normals, np.tile(axis, (4, 1)))
    flat = newell_normals(mesh.positions, mesh.indices, mesh.offsets)  # what flat shading lights with
    assert np.array_equal(mesh.corner_normals, np.repeat(flat, 4, axis=0))


def test_averaged_cube_normals_point_at_the_corners():
    mesh = cube("averaged")  # (+-1, +-1, +-1) / sqrt(3): the unit corner positions themselves
    assert np.abs(mesh.corner_normals - mesh.positions[mesh.indices]).max() < EXACT


@pytest.mark.parametrize("make", [cube, dodecahedron, lambda normals: icosphere(2, normals)],
                         ids=["cube", "dodecahedron", "icosphere:2"])
def test_a_crease_angle_of_0_is_face_and_of_180_is_averaged(make):
    assert np.array_equal(make(0.0).corner_normals, make("face").corner_normals)
    assert np.array_equal(make(180.0).corner_normals, make("averaged").corner_normals)


def test_a_crease_angle_includes_polygons_at_exactly_that_angle():
    # The cube's faces meet at 90 degrees: a crease of 90 averages them, 89.9 does not.
    assert np.abs(cube(90.0).corner_normals - cube("averaged").corner_normals).max() < EXACT
    assert np.array_equal(cube(89.9).corner_normals, cube("face").corner_normals)


def test_a_crease_angle_smooths_a_sphere_and_keeps_a_fold():
    # icosphere:2's neighbouring triangles are within 20 degrees of each other:
    # a crease of 30 is the averaged sphere; the dodecahedron's faces are 63.4
    # degrees apart (180 - its dihedral angle, 116.57), so 60 keeps them flat.
    assert np.abs(icosphere(2, 30.0).corner_normals - icosphere(2).corner_normals).max() < EXACT
    assert np.array_equal(dodecahedron(60.0).corner_normals, dodecahedron("face").corner_normals)
    assert np.abs(dodecahedron(64.0).corner_normals - dodecahedron().corner_normals).max() < EXACT


def test_corner_normals_refuses_an_unknown_mode():
    mesh = cube()
    with pytest.raises(ValueError, match="normals must be one of"):
        corner_normals(mesh.positions, mesh.indices, mesh.offsets, "smooth")


# Three faces of the unit cube [0, 1]^3 meeting at vertex 3 = (1, 1, 1): top
# (+y), front (+z), right (+x), counter-clockwise from outside.
CORNER_V = "v 0 1 0\nv 0 1 1\nv 1 1 1\nv 1 1 0\nv 0 0 1\nv 1 0 1\nv 1 0 0\n"
TOP, FRONT, RIGHT = "f 1 2 3 4\n", "f 5 6 3 2\n", "f 7 4 3 6\n"
R2 = 2.0 ** -0.5
R3 = 3.0 ** -0.5


def _normal_at_vertex_3(mesh: Mesh, polygon: int) -> np.ndarray:
    corners = np.arange(mesh.offsets[polygon], mesh.offsets[polygon + 1])
    return mesh.corner_normals[corners[mesh.indices[corners] == 2][0]]


@pytest.mark.parametrize("groups,top,front,right", [
    # no s lines: the seed's average over all three
    (("", "", ""), (R3, R3, R3), (R3, R3, R3), (R3, R3, R3)),
    # top and front smooth together, right alone in its group
    (("s 1\n", "", "s 2\n"), (0, R2, R2), (0, R2, R2), (1, 0, 0)),
    # s off and s 0: the face's own normal
    (("s 1\n", "", "s off\n"), (0, R2, R2), (0, R2, R2), (1, 0, 0)),
    (("s 0\n", "s 1\n", ""), (0, 1, 0), (R2, 0, R2), (R2, 0, R2)),
    # faces before the first s line form a group of their own
    (("", "", "s 4\n"), (0, R2, R2), (0, R2, R2), (1, 0, 0)),
    # a group may be interrupted and resumed
    (("s 7\n", "s 8\n", "s 7\n"), (R2, R2, 0), (0, 0, 1), (R2, R2, 0)),
])
def test_smoothing_groups_average_only_within_a_group(tmp_path, groups, top, front, right):
    text = CORNER_V + "".join(g + f for g, f in zip(groups, (TOP, FRONT, RIGHT)))
    mesh = read_obj(write_obj(tmp_path, text))
    for polygon, expected in enumerate((top, front, right)):
        assert _normal_at_vertex_3(mesh, polygon) == pytest.approx(expected, abs=EXACT)


def test_face_normals_ignore_smoothing_groups_and_a_crease_honours_them(tmp_path):
    path = write_obj(tmp_path, CORNER_V + "s 1\n" + TOP + FRONT + "s 2\n" + RIGHT)
    face = read_obj(path, "face")
    assert [tuple(_normal_at_vertex_3(face, p)) for p in range(3)] == [(0, 1, 0), (0, 0, 1), (1, 0, 0)]
    crease = read_obj(path, 90.0)  # within the angle, but right is in another group
    assert _normal_at_vertex_3(crease, 0) == pytest.approx((0, R2, R2), abs=EXACT)
    assert _normal_at_vertex_3(crease, 2) == pytest.approx((1, 0, 0), abs=EXACT)


def test_vn_normals_win_over_smoothing_groups_and_modes(tmp_path):
    text = (CORNER_V + "vn 0 0 2\ns 1\nf 1//1 2//1 3//1 4//1\ns off\nf 5//1 6//1 3//1 2//1\n")
    for normals in ("averaged", "face", 30.0):
        mesh = read_obj(write_obj(tmp_path, text), normals)
        assert np.array_equal(mesh.corner_normals, np.tile([0.0, 0.0, 1.0], (8, 1)))


@pytest.mark.parametrize("line,what", [("s\n", "s needs one group number or 'off'"),
                                       ("s 1 2\n", "got 2 values"),
                                       ("s smooth\n", "'smooth' is not a group number")])
def test_a_malformed_smoothing_group_names_path_and_line(tmp_path, line, what):
    path = write_obj(tmp_path, TRI + line + "f 1 2 3\n")
    with pytest.raises(InputError) as info:
        read_obj(path)
    assert str(info.value).startswith(f"{path}:4: ") and what in str(info.value)



def test_loading_the_same_mesh_again_gives_the_same_mesh(tmp_path):
    assert load_mesh("icosphere:1") is load_mesh("icosphere:1")
    assert load_mesh("icosphere:1", normals=30) is load_mesh("icosphere:1", normals=30.0)
    assert load_mesh("icosphere:1", normals="face") is not load_mesh("icosphere:1")
    path = write_obj(tmp_path, TRI + "f 1 2 3\n")
    first = load_mesh("m.obj", tmp_path)
    assert load_mesh(str(path)) is first
    path.write_text(TRI + "v 1 1 0\nf 1 2 3\nf 2 4 3\n")  # changed: read again
    assert load_mesh("m.obj", tmp_path).n_polygons == 2


def test_a_generated_mesh_is_made_once_per_process_and_cannot_be_changed():
    import gc
    import weakref

    from phongref.cpu_ref import mesh as meshes

    first = weakref.ref(load_mesh("icosphere:3"))  # no reference kept here: only the cache holds it
    gc.collect()
    again = load_mesh("icosphere:3")
    assert first() is again and load_mesh("icosphere:3", normals="face") is not again
    for name in ("positions", "indices", "offsets", "corner_normals"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(again, name)[0] = 0
    assert meshes._KEPT, "generated meshes are kept"


def test_kept_generated_meshes_stay_within_their_byte_budget(monkeypatch):
    import gc
    import weakref

    from phongref.cpu_ref import mesh as meshes

    monkeypatch.setattr(meshes, "_KEPT", type(meshes._KEPT)())
    monkeypatch.setattr(meshes, "KEPT_GENERATED_BYTES", load_mesh("icosphere:2").nbytes + 1)
    older = weakref.ref(load_mesh("icosphere:2", normals=10.0))
    newer = weakref.ref(load_mesh("icosphere:2", normals=20.0))
    gc.collect()
    assert older() is None and newer() is not None  # the latest is kept, the one over budget let go
    assert list(meshes._KEPT) == [("icosphere:2", 20.0)]


def test_a_generated_mesh_is_pickled_by_what_it_was_made_from():
    import pickle

    from phongref.api import mesh_from_arrays

    sphere = load_mesh("icosphere:4", normals=30.0)
    data = pickle.dumps(sphere)
    assert len(data) < 1000 and pickle.loads(data) is sphere  # the worker makes it, or finds it kept
    arrays = mesh_from_arrays(sphere.positions, sphere.indices, offsets=sphere.offsets)
    copy = pickle.loads(pickle.dumps(arrays))  # a mesh of the caller's own travels with its arrays
    assert copy is not arrays and len(pickle.dumps(arrays)) > sphere.positions.nbytes
    for name in ("positions", "indices", "offsets", "corner_normals"):
        assert np.array_equal(getattr(copy, name), getattr(arrays, name))


@pytest.mark.parametrize("normals", ["averaged", "face"])
def test_a_meshs_per_polygon_geometry_is_made_once_read_only_and_equal_to_the_functions(normals):
    mesh = load_mesh("icosphere:2", normals=normals)
    pairs = [(mesh.face_normals, newell_normals(mesh.positions, mesh.indices, mesh.offsets)),
             (mesh.face_centers, polygon_centers(mesh.positions, mesh.indices, mesh.offsets))]
    for kept, made in pairs:
        assert np.array_equal(kept, made) and not kept.flags.writeable
    assert mesh.face_normals is mesh.face_normals and mesh.face_centers is mesh.face_centers
    shared = mesh.shared_vertex_normals
    if normals == "face":  # a vertex's corners have their faces' normals: nothing to share
        assert shared is None
    else:
        assert np.array_equal(shared[mesh.indices], mesh.corner_normals) and not shared.flags.writeable
        assert mesh.shared_vertex_normals is shared


def test_a_pickled_mesh_leaves_its_kept_geometry_behind():
    import pickle

    mesh = Mesh("tri", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [0, 1, 2], [0, 3], [[0, 0, 1]] * 3)
    mesh.face_normals
    copy = pickle.loads(pickle.dumps(mesh))
    assert "face_normals" not in vars(copy)
    assert np.array_equal(copy.face_normals, mesh.face_normals)
