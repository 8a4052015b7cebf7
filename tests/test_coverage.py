"""Coverage that cannot be skipped: only a silhouette pixel may change coverage, the GPU's
covered count is bounded by the CPU's both ways, and an all-zero reference proves nothing."""

import json

import numpy as np
import pytest

from phongref.cli import main
from phongref.cpu_ref import pipeline, silhouette
from phongref.cpu_ref.geometry import Primitives
from phongref.cpu_ref.output import Frame
from phongref.cpu_ref.scene import Scene
from phongref.validate import cases, compare

DISCARD_FRAG = """#version 330 core
out vec4 frag_color;

void main()
{
    discard;
}
"""

MARGIN = compare.EDGE_MARGIN


def _scene_file(tmp_path, mesh, size, extra=""):
    path = tmp_path / f"{mesh.replace(':', '_')}_{size}.toml"
    path.write_text(f'[image]\nwidth = {size}\nheight = {size}\n[model]\nmesh = "{mesh}"\n'
                    f"[lights]\npoints = [{{ position = [0, 0, 2] }}]\n{extra}")
    return path


def _check(capsys, *argv):
    code = main(["check", *map(str, argv), "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out)["cases"][0], err


# The meshes and sizes where every covered pixel is an edge pixel (or most are), on which a
# shader that discards every fragment used to pass.
FINE = [("icosphere:7", 16), ("icosphere:7", 8), ("icosphere:8", 32)]


@pytest.mark.parametrize("mesh, size", FINE)
def test_a_shader_that_discards_every_fragment_fails_on_fine_meshes(mesh, size, tmp_path, capsys):
    frag = tmp_path / "discard.frag"
    frag.write_text(DISCARD_FRAG)
    code, case, err = _check(capsys, _scene_file(tmp_path, mesh, size), "--frag", frag)
    assert code == 1, err
    assert case["passed"] is False and case["gpu_covered"] == 0 and case["covered"] > 0
    assert case["nfail"] > 0 and case["max_at"]["channel"] == "A"
    assert any("the GPU covers 0 pixels, outside [" in r for r in case["reasons"])
    assert any("the GPU covers 0 pixels, fewer than the minimum 1" in r for r in case["reasons"])


@pytest.mark.parametrize("mesh, size", FINE + [("icosphere:7", 64), ("icosphere:6", 128)])
def test_the_built_in_shader_passes_on_fine_meshes(mesh, size, tmp_path, capsys):
    code, case, err = _check(capsys, _scene_file(tmp_path, mesh, size))
    assert code == 0, (err, case["reasons"])
    assert case["gpu_covered"] > 0


# --- the classification --------------------------------------------------


def _geometry(xy, triangles, cull=True, **kw) -> pipeline.WindowGeometry:
    xy = np.asarray(xy, np.float64)
    win = np.column_stack([xy, np.full(len(xy), 0.5), np.ones(len(xy))])
    return pipeline.WindowGeometry(win, Primitives.triangles(np.asarray(triangles, np.int64)), cull, **kw)


def _edges(geometry: pipeline.WindowGeometry, size: int) -> set:
    """The silhouette edges as a set of undirected pairs of window positions."""
    origin = silhouette.corner_origin(len(geometry.win), geometry.model_corners, geometry.clip_created)
    tris = silhouette.triangles_of(geometry.primitives.indices, geometry.primitives.offsets)
    starts, ends = silhouette.silhouette_edges(geometry.win, tris, origin, geometry.cull, geometry.subpixel_bits,
                                               size, size)
    pos = [tuple(p) for p in geometry.win[:, :2].tolist()]
    return {frozenset((pos[a], pos[b])) for a, b in zip(starts, ends)}


# A quad through pixel centres, split along its diagonal, which runs through centres too.
QUAD = [(2.5, 2.5), (13.5, 2.5), (13.5, 13.5), (2.5, 13.5)]


def test_a_quads_diagonal_is_interior_and_its_outline_a_silhouette():
    g = _geometry(QUAD, [(0, 1, 2), (0, 2, 3)])
    outline = {frozenset((QUAD[k], QUAD[(k + 1) % 4])) for k in range(4)}
    assert _edges(g, 16) == outline
    edge, sil = g.edge_pixels(16, 16, MARGIN), g.silhouette_pixels(16, 16, MARGIN)
    diagonal = [(15 - k, k) for k in range(3, 13)]  # centres (k + 0.5, k + 0.5), row 0 at the top
    assert all(edge[r, c] and not sil[r, c] for r, c in diagonal)
    assert sil[15 - 2, 2:14].all() and sil[15 - 13, 2:14].all()  # the bottom and top edges' centres
    assert not (sil & ~edge).any()


def test_the_same_quad_with_separate_corners_shares_its_diagonal():
    """Per-corner vertices (flat shading) are matched by their snapped positions."""
    xy = [QUAD[0], QUAD[1], QUAD[2], QUAD[0], QUAD[2], QUAD[3]]
    assert len(_edges(_geometry(xy, [(0, 1, 2), (3, 4, 5)]), 16)) == 4


def test_corners_that_snap_together_are_one_vertex_unless_a_gpu_may_snap_them_apart():
    half = 0.5 / 256
    for dy, shared in ((0.25 / 256, True), (half, False)):  # 2.5 + dy: far from a half-step, or on one
        top = (13.5, 13.5 + dy)
        nearby = (13.5, 13.5 + dy - 1e-9)  # another position that snaps with it
        xy = [QUAD[0], QUAD[1], top, QUAD[0], nearby, QUAD[3]]
        assert (frozenset((QUAD[0], top)) not in _edges(_geometry(xy, [(0, 1, 2), (3, 4, 5)]), 16)) == shared
        same = [QUAD[0], QUAD[1], top, QUAD[0], top, QUAD[3]]  # copies of one vertex: one on any GPU
        assert frozenset((QUAD[0], top)) not in _edges(_geometry(same, [(0, 1, 2), (3, 4, 5)]), 16)


def test_two_triangles_on_the_same_side_of_an_edge_leave_its_other_side_open():
    g = _geometry(QUAD + [(9.0, 5.0)], [(0, 1, 2), (2, 0, 4)])
    assert frozenset((QUAD[0], QUAD[2])) in _edges(g, 16)


def _cube(cull=True):
    """A unit cube seen along (1, 1, 1) in a 64x64 window: three faces front, three back."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    view = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    right = np.cross([0.0, 1.0, 0.0], view)
    right /= np.linalg.norm(right)
    up = np.cross(view, right)
    xy = np.column_stack([corners @ right, corners @ up]) * 17.3 + 32.1
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            quad = [i for i, c in enumerate(corners) if c[axis] == sign]
            centre = corners[quad].mean(axis=0)
            # Order the face's corners counter-clockwise about its outward normal.
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            quad.sort(key=lambda i: np.arctan2((corners[i] - centre) @ v, (corners[i] - centre) @ u) * sign)
            faces.append((quad, np.sign(centre @ view)))
    tris = [t for quad, _ in faces for t in ((quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3]))]
    return _geometry(xy, tris, cull), xy, faces


def test_a_culled_cubes_silhouette_is_its_outline():
    g, xy, faces = _cube()
    front = [quad for quad, facing in faces if facing > 0]
    assert len(front) == 3
    # The outline: the six edges of the front faces that belong to one front face only.
    count = {}
    for quad in front:
        for k in range(4):
            key = frozenset((tuple(xy[quad[k]]), tuple(xy[quad[(k + 1) % 4]])))
            count[key] = count.get(key, 0) + 1
    outline = {k for k, n in count.items() if n == 1}
    assert len(outline) == 6
    assert _edges(g, 64) == outline  # not the front faces' shared edges, nor their diagonals
    g_all, _, _ = _cube(cull=False)
    assert _edges(g_all, 64) == outline  # front and back meet on the outline from the same side


def test_a_clipped_models_cut_is_a_silhouette():
    """The near plane cuts the sphere's cap off: the edges clipping made are silhouettes."""
    scene = Scene().with_overrides(image={"width": 64, "height": 64}, model={"mesh": "icosphere:3"},
                                   camera={"near": 5.4, "far": 8.0})
    prepared = pipeline.prepare(scene)
    frame, g = pipeline.render_with_geometry(prepared, pipeline.CpuOptions(subpixel_bits=8))
    assert g.clip_created is not None and g.clip_created.any()
    origin = silhouette.corner_origin(len(g.win), g.model_corners, g.clip_created)
    tris = silhouette.triangles_of(g.primitives.indices, g.primitives.offsets)
    starts, ends = silhouette.silhouette_edges(g.win.astype(np.float64), tris, origin, g.cull, 8, 64, 64)
    made = (origin[starts] < 0) | (origin[ends] < 0)
    assert made.any()
    # Every drawn edge with a corner clipping made is among them, but for the diagonals of a
    # clipped polygon's fan: its triangles share those corners themselves, on the GPU too.
    a = tris.reshape(-1).tolist()
    b = np.roll(tris, -1, axis=1).reshape(-1).tolist()
    area = np.repeat(_area(g.win, tris), 3)
    drawn = {(x, y) for x, y, s in zip(a, b, area) if s > 1e-3}
    made_edges = {(x, y) for x, y in drawn if (origin[x] < 0 or origin[y] < 0) and (y, x) not in drawn}
    assert made_edges and made_edges <= set(zip(starts.tolist(), ends.tolist()))
    diagonals = {(x, y) for x, y in drawn if (origin[x] < 0 or origin[y] < 0) and (y, x) in drawn}
    assert diagonals and not diagonals & set(zip(starts.tolist(), ends.tolist()))
    sil, edge = g.silhouette_pixels(64, 64, MARGIN), g.edge_pixels(64, 64, MARGIN)
    assert 0 < np.count_nonzero(sil & frame.covered) < np.count_nonzero(edge & frame.covered)


def _area(win, tris):
    a, b, c = (win[tris[:, k], :2] for k in range(3))
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])


def test_a_sliver_that_rounding_may_flip_has_every_edge_a_silhouette():
    """A triangle whose snapped area a one-step move of an unstable corner can zero is neither
    surely drawn nor surely culled: a GPU may draw it and the reference not, or the reverse."""
    half = 0.5 / 256  # a half-step of the 8-bit grid: the corner's snapping is unstable
    xy = [(2.0, 2.0), (14.0, 2.0), (8.0, 2.0 + half)]  # snapped flat, a GPU may snap it a step up
    assert len(_edges(_geometry(xy, [(0, 1, 2)]), 16)) == 3
    stable = [(2.0, 2.0), (14.0, 2.0), (8.0, 2.0 + 3 / 256)]
    assert len(_edges(_geometry(stable, [(0, 1, 2)]), 16)) == 3  # alone, its edges are silhouettes anyway
    # Between two sure neighbours the stable sliver's edges are shared; the unstable one's are not.
    for top, shared in ((stable[2], True), (xy[2], False)):
        pts = [(2.0, 2.0), (14.0, 2.0), top, (8.0, 10.0), (8.0, -6.0)]
        g = _geometry(pts, [(0, 1, 2), (0, 2, 3), (2, 1, 3), (1, 0, 4)])
        assert (frozenset((pts[0], pts[1])) not in _edges(g, 16)) == shared


# --- the rules in compare ---------------------------------------------------


def _render(mesh="icosphere:3", size=32, **camera) -> cases.CpuRender:
    """The CPU reference on softpipe's 4-bit grid: a margin of 1/4 px, so that silhouette pixels are many."""
    scene = Scene().with_overrides(image={"width": size, "height": size}, model={"mesh": mesh},
                                   **({"camera": camera} if camera else {}))
    return cases.render_cpu(pipeline.prepare(scene), pipeline.CpuOptions(subpixel_bits=4))


def _without(frame: Frame, pixels) -> Frame:
    rgb, alpha = np.array(frame.rgb), np.array(frame.alpha)
    for r, c in pixels:
        rgb[r, c], alpha[r, c] = 0.0, 0.0
    return Frame(rgb=rgb, alpha=alpha, depth=frame.depth)


def _compare(gpu: Frame, cpu: cases.CpuRender, silhouette=True):
    return compare.compare(gpu, cpu.frame, cpu.edge, fragments=cpu.fragments,
                           silhouette=cpu.silhouette if silhouette else None)[0]


@pytest.mark.parametrize("camera", [{}, {"near": 5.4, "far": 8.0}])
def test_an_uncovered_pixel_passes_on_a_silhouette_only(camera):
    cpu = _render(**camera)
    covered = cpu.frame.covered
    assert _compare(cpu.frame, cpu).passed
    on_silhouette = np.argwhere(cpu.silhouette & covered)
    interior_edge = np.argwhere(cpu.edge & ~cpu.silhouette & covered)
    assert len(on_silhouette) and len(interior_edge)
    assert _compare(_without(cpu.frame, on_silhouette[:1]), cpu).passed
    dropped = _compare(_without(cpu.frame, interior_edge[:1]), cpu)
    assert not dropped.passed and dropped.nfail == 1 and dropped.max_channel == "A"
    assert (dropped.max_y, dropped.max_x) == tuple(interior_edge[0])
    # Without the silhouettes (stored references, plain arrays) every edge pixel is excused, as before.
    assert _compare(_without(cpu.frame, interior_edge[:1]), cpu, silhouette=False).passed


def test_a_gpu_pixel_covered_where_the_cpu_covers_nothing_passes_near_a_silhouette_only():
    cpu = _render(size=24)
    frame, fragments = cpu.frame, cpu.fragments
    outside = cpu.silhouette & ~frame.covered
    at = np.flatnonzero(outside[fragments.rows, fragments.cols])
    assert len(at)  # the silhouette's margin reaches outside the disc, where its triangles' planes extend
    r, c = fragments.rows[at[0]], fragments.cols[at[0]]
    rgb, alpha = np.array(frame.rgb), np.array(frame.alpha)
    rgb[r, c], alpha[r, c] = fragments.rgb[at[0]], 1.0  # what that triangle gives there
    assert _compare(Frame(rgb=rgb, alpha=alpha, depth=frame.depth), cpu).passed
    # The same pixel, with the silhouette mask cleared there, is covered on an edge shared by none.
    cleared = np.array(cpu.silhouette)
    cleared[r, c] = False
    result = compare.compare(Frame(rgb=rgb, alpha=alpha, depth=frame.depth), frame, cpu.edge,
                             fragments=cpu.fragments, silhouette=cleared)[0]
    assert not result.passed


def test_the_gpu_covered_count_is_bounded_both_ways():
    base = dict(width=8, height=8, coverage_mismatch=0, nonfinite=0, max_abs=0.0, mean_abs=0.0, rms=0.0, psnr=1.0,
                nfail=0, threshold=1e-3, covered=100, covered_slack=(5, 3), cpu_nonzero=100)
    for gpu, ok in ((95, True), (94, False), (103, True), (104, False), (100, True)):
        c = compare.Comparison(gpu_covered=gpu, **base)
        assert c.passed == ok, c.reasons
        assert ok or f"the GPU covers {gpu} pixels, outside [95, 103]" in c.reasons[0]
    assert compare.Comparison(gpu_covered=None, **base).passed  # not counted: no rule


def test_compare_counts_the_gpus_coverage_and_the_silhouettes():
    cpu = _render()
    covered, sil = cpu.frame.covered, cpu.silhouette
    some = np.argwhere(sil & covered)[:2]
    c = _compare(_without(cpu.frame, some), cpu)
    assert c.passed and c.gpu_covered == c.covered - len(some)
    assert c.covered_slack == (np.count_nonzero(sil & covered), np.count_nonzero(sil & ~covered))
    assert c.cpu_nonzero == c.covered


def test_the_gpu_covering_fewer_than_the_minimum_fails_unless_empty_frames_are_allowed():
    cpu = _render(size=8)
    assert np.count_nonzero(cpu.frame.covered) >= 3
    covered = np.argwhere(cpu.frame.covered)
    gpu = _without(cpu.frame, covered)
    everywhere = np.ones_like(cpu.edge)  # every pixel may change coverage: only the minimum is left
    result = compare.compare(gpu, cpu.frame, cpu.edge, min_coverage=1, fragments=cpu.fragments,
                             silhouette=everywhere)[0]
    assert result.reasons == ["the GPU covers 0 pixels, fewer than the minimum 1: an empty frame proves nothing"]
    assert compare.compare(gpu, cpu.frame, cpu.edge, min_coverage=0, fragments=cpu.fragments,
                           silhouette=everywhere)[0].passed


ALL_ZERO = "[image]\nwidth = 24\nheight = 24\n[lights]\nia = 0\npoints = [{ position = [0, 0, -5] }]\n"


def test_an_all_zero_reference_fails_like_an_empty_frame(tmp_path, capsys):
    scene = tmp_path / "dark.toml"
    scene.write_text(ALL_ZERO)
    code, case, err = _check(capsys, scene)
    assert code == 1, err
    assert case["covered"] > 0 and case["nfail"] == 0
    assert case["reasons"] == [f"the CPU reference is 0 in R, G and B on all its {case['covered']} covered pixels "
                               "(no light and no ambient reaches them): an all-zero frame proves nothing"]
    code, case, err = _check(capsys, scene, "--allow-empty")
    assert code == 0 and case["passed"], err


def test_a_reference_lit_on_one_pixel_is_not_all_zero():
    cpu = _render(size=8)
    rgb = np.zeros_like(np.asarray(cpu.frame.rgb))
    r, c = np.argwhere(cpu.frame.covered)[0]
    rgb[r, c, 2] = 0.25
    frame = Frame(rgb=rgb, alpha=cpu.frame.alpha, depth=cpu.frame.depth)
    assert compare.compare(frame, frame, cpu.edge, silhouette=cpu.silhouette)[0].passed
    dark = Frame(rgb=np.zeros_like(rgb), alpha=cpu.frame.alpha, depth=cpu.frame.depth)
    result = compare.compare(dark, dark, cpu.edge, silhouette=cpu.silhouette)[0]
    assert not result.passed and "an all-zero frame proves nothing" in result.reasons[0]
    assert compare.compare(dark, dark, cpu.edge, silhouette=cpu.silhouette, min_coverage=0)[0].passed


def test_the_api_compares_coverage_by_the_silhouettes_too():
    import phongref

    scene = Scene().with_overrides(image={"width": 32, "height": 32}, model={"mesh": "icosphere:5"})
    cpu = phongref.render(scene, "cpu")
    assert cpu.silhouette is not None and cpu.silhouette.shape == (32, 32)
    assert phongref.compare(cpu, cpu).passed
    rgba = np.array(cpu.rgba)
    interior_edge = np.argwhere(cpu.edges & ~cpu.silhouette & cpu.coverage)
    r, c = interior_edge[0]
    rgba[r, c] = 0.0
    result = phongref.compare(rgba, cpu)  # the reference's silhouettes: an interior edge pixel
    assert not result.passed and (result.max_y, result.max_x) == (r, c) and result.gpu_covered == result.covered - 1
