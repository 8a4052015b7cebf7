"""The scanline rasterizer: fill rule, interpolation worked by hand, depth, clipping."""

import numpy as np
import pytest

from phongref.cpu_ref import raster
from phongref.cpu_ref.clip import clip, clip_planes
from phongref.cpu_ref.geometry import Primitives
from tolerances import EXACT_TOL

MODES = [raster.PLANE, raster.SCANLINE, raster.INCREMENTAL]


def rasterize(polys, size=(8, 8), varyings=None, qual=(raster.SMOOTH,), mode=raster.PLANE, cull=False,
              subpixel_bits=raster.SUBPIXEL_BITS):
    """Rasterize polygons given as lists of window (x, y[, z[, 1/w]]) corners.

    Returns (prim_id, depth, out) with row 0 at the bottom (window rows).
    """
    W, H = size
    corners = [tuple(c) + (0.5, 1.0)[len(c) - 2:] for poly in polys for c in poly]
    win = np.array(corners, dtype=np.float64)
    counts = [len(p) for p in polys]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    var = np.zeros((len(win), len(qual))) if varyings is None else np.asarray(varyings, dtype=np.float64)
    depth = np.ones((H, W))
    prim_id = np.full((H, W), -1, np.int32)
    out = np.zeros((H, W, len(qual)))
    raster.rasterize(win, var, np.array(qual, np.int64), np.arange(len(win), dtype=np.int64), offsets,
                     mode, cull, depth, prim_id, out, np.float64, 1, subpixel_bits)
    return prim_id, depth, out


def coverage_count(polys, size=(8, 8), mode=raster.PLANE):
    """How many of the polygons cover each pixel (drawn one at a time, like additive blending)."""
    return sum((rasterize([p], size, mode=mode)[0] >= 0).astype(int) for p in polys)


@pytest.mark.parametrize("mode", MODES)
def test_left_and_bottom_edges_through_centres_are_inclusive(mode):
    # Legs on x = 2.5 (left) and y = 2.5 (bottom, y up) pass through pixel
    # centres; the hypotenuse x + y = 9 too.  Worked out by hand, and what
    # Mesa llvmpipe draws for the same triangle.
    covered = rasterize([[(2.5, 2.5), (6.5, 2.5), (2.5, 6.5)]], mode=mode)[0] >= 0
    expected = np.zeros((8, 8), bool)
    for j, (i0, i1) in {2: (2, 6), 3: (2, 5), 4: (2, 4), 5: (2, 3)}.items():
        expected[j, i0:i1] = True
    assert np.array_equal(covered, expected)


@pytest.mark.parametrize("mode", MODES)
def test_right_and_top_edges_through_centres_are_exclusive(mode):
    covered = rasterize([[(6.5, 6.5), (2.5, 6.5), (6.5, 2.5)]], mode=mode)[0] >= 0
    expected = np.zeros((8, 8), bool)
    for j, (i0, i1) in {3: (5, 6), 4: (4, 6), 5: (3, 6)}.items():
        expected[j, i0:i1] = True
    assert np.array_equal(covered, expected)


@pytest.mark.parametrize("mode", MODES)
def test_shared_edge_covers_each_pixel_once(mode):
    # A square split along its diagonal, the diagonal through pixel centres,
    # and a fan of eight triangles around a pixel centre (CTS FillRuleCase).
    square = [[(1.5, 1.5), (6.5, 1.5), (6.5, 6.5)], [(1.5, 1.5), (6.5, 6.5), (1.5, 6.5)]]
    count = coverage_count(square, mode=mode)
    assert count.max() == 1
    assert count.sum() == 25  # the 5x5 centres with 1.5 <= c < 6.5
    centre = np.array([4.5, 4.5])
    ring = [centre + 3.7 * np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0, 2 * np.pi, 9)[:-1]]
    ring = [np.round(p * 2) / 2 for p in ring]  # vertices on half-pixels: edges through centres
    fan = [[tuple(centre), tuple(ring[k]), tuple(ring[(k + 1) % 8])] for k in range(8)]
    count = coverage_count(fan, size=(10, 10), mode=mode)
    assert count.max() == 1
    assert count[4, 4] == 1  # the shared vertex's pixel is owned by exactly one triangle


def test_subpixel_snapping_is_eight_bits():
    # 2.5 + 1/1024 snaps to 2.5 (round to 1/256): the left edge then passes
    # through the centres of column 2 and includes them; 2.5 + 1/256 does not.
    just_right = 2.5 + 1 / 1024
    quad = lambda x: [[(x, 0.0), (7.0, 0.0), (7.0, 7.0), (x, 7.0)]]  # noqa: E731
    covered = rasterize(quad(just_right), mode=raster.SCANLINE)[0] >= 0
    assert covered[:7, 2].all()  # rows 0..6: centres 0.5..6.5 below the top at 7
    covered = rasterize(quad(2.5 + 1 / 256), mode=raster.SCANLINE)[0] >= 0
    assert not covered[:, 2].any()


@pytest.mark.parametrize("mode", MODES)
def test_subpixel_bits_set_the_snapping_grid(mode):
    # The left edge at 2.5 + d: column 2's centres (2.5) are covered when d
    # snaps to 0.  On softpipe's 4-bit grid (1/16 px) d = 1/64 is 0.25 steps and
    # snaps to 0; on llvmpipe's 8-bit grid it is 4 steps.  d = 1/32 is half a
    # step on 4 bits (40.5 rounds half to even, to 40: 2.5), 3/64 three quarters
    # (to 41); d = 1/1024 is a quarter step on 8 bits and one step on 10.
    quad = lambda x: [[(x, 0.0), (7.0, 0.0), (7.0, 7.0), (x, 7.0)]]  # noqa: E731
    for x, bits, column_2 in [(2.5 + 1 / 64, 4, True), (2.5 + 1 / 64, 8, False), (2.5 + 1 / 32, 4, True),
                              (2.5 + 3 / 64, 4, False), (2.5 + 1 / 1024, 8, True), (2.5 + 1 / 1024, 10, False)]:
        covered = rasterize(quad(x), mode=mode, subpixel_bits=bits)[0] >= 0
        assert covered[:7, 2].all() == column_2 and covered[:7, 2].any() == column_2, (x, bits)


def test_back_faces_are_culled_and_degenerate_polygons_skipped():
    ccw = [(1.0, 1.0), (7.0, 1.0), (1.0, 7.0)]
    assert (rasterize([ccw], cull=True)[0] >= 0).any()
    assert not (rasterize([ccw[::-1]], cull=True)[0] >= 0).any()
    assert (rasterize([ccw[::-1]], cull=False)[0] >= 0).any()
    assert not (rasterize([[(1.0, 1.0), (4.0, 4.0), (7.0, 7.0)]])[0] >= 0).any()


# One triangle, worked by hand: corners (0, 0), (8, 0), (0, 8) with 1/w = 1, 0.5, 1
# and a varying a = 0, 1, 0.  At pixel (3, 0), centre (3.5, 0.5), the screen
# barycentrics are b = (0.5, 0.4375, 0.0625), so screen-linear a = 0.4375 and
# perspective-correct a = (0.4375 * 0.5) / (0.5 + 0.4375 * 0.5 + 0.0625) = 0.28.
HAND_TRIANGLE = [[(0.0, 0.0, 0.2, 1.0), (8.0, 0.0, 0.6, 0.5), (0.0, 8.0, 0.4, 1.0)]]
HAND_VARYING = [[0.0], [1.0], [0.0]]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("qual, expected", [(raster.NOPERSPECTIVE, 0.4375), (raster.SMOOTH, 0.28)])
def test_interpolation_matches_hand_worked_values(mode, qual, expected):
    prim_id, depth, out = rasterize(HAND_TRIANGLE, varyings=HAND_VARYING, qual=(qual,), mode=mode)
    assert out[0, 3, 0] == pytest.approx(expected, abs=EXACT_TOL)
    # Depth is screen-linear whatever the varyings do: 0.5*0.2 + 0.4375*0.6 + 0.0625*0.4.
    assert depth[0, 3] == pytest.approx(0.3875, abs=EXACT_TOL)


@pytest.mark.parametrize("mode", MODES)
def test_flat_varyings_take_the_provoking_last_vertex(mode):
    _, _, out = rasterize(HAND_TRIANGLE, varyings=[[1.0], [2.0], [3.0]], qual=(raster.FLAT,), mode=mode)
    assert out[0, 3, 0] == 3.0


@pytest.mark.parametrize("mode", MODES)
def test_draw_order_does_not_change_the_image(mode):
    near = [(0.0, 0.0, 0.3), (8.0, 0.0, 0.3), (0.0, 8.0, 0.3)]
    far = [(0.0, 0.0, 0.7), (8.0, 0.0, 0.7), (8.0, 8.0, 0.7)]
    a = rasterize([near, far], mode=mode, varyings=[[1.0]] * 3 + [[2.0]] * 3)
    b = rasterize([far, near], mode=mode, varyings=[[2.0]] * 3 + [[1.0]] * 3)
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert a[2][0, 1, 0] == 1.0  # the nearer triangle wins where both cover


def test_near_plane_clipping_keeps_the_part_in_front():
    # A triangle with one corner behind the eye (w < 0): the clipped polygon
    # has four corners, all on or in front of the near plane z = -w.
    position = np.array([[-1.0, -1.0, 0.0, 1.0], [1.0, -1.0, 0.0, 1.0], [0.0, 0.5, -3.0, -1.0]])
    var = np.array([[0.0], [1.0], [2.0]])
    prims = Primitives(np.arange(3, dtype=np.int64), np.array([0, 3], dtype=np.int64))
    qual = np.array([raster.SMOOTH])
    pos, out_var, out_prims = clip(position, var, qual, prims, clip_planes(64, 64, np.float64))
    assert out_prims.count == 1 and np.diff(out_prims.offsets)[0] == 4
    clipped = pos[out_prims.indices]
    assert np.all(clipped[:, 2] + clipped[:, 3] >= -EXACT_TOL)
    assert np.all(clipped[:, 3] > 0)
    # The new corners lie on the near plane, with varyings lerped in clip space:
    # on the edge from corner 1 (d = 1) to corner 2 (d = -4), t = 1/5.
    on_plane = np.abs(clipped[:, 2] + clipped[:, 3]) < EXACT_TOL
    assert on_plane.sum() == 2
    assert sorted(out_var[out_prims.indices][on_plane, 0]) == pytest.approx([0.4, 1.2])


def test_primitives_wholly_outside_are_dropped_and_inside_kept_unchanged():
    inside = [[-0.5, -0.5, 0.0, 1.0], [0.5, -0.5, 0.0, 1.0], [0.0, 0.5, 0.0, 1.0]]
    behind = [[-0.5, -0.5, 0.0, -1.0], [0.5, -0.5, 0.0, -1.0], [0.0, 0.5, 0.0, -1.0]]
    position = np.array(inside + behind)
    prims = Primitives(np.arange(6, dtype=np.int64), np.array([0, 3, 6], dtype=np.int64))
    pos, _, out = clip(position, np.zeros((6, 1)), np.array([raster.SMOOTH]), prims, clip_planes(8, 8, np.float64))
    assert out.count == 1 and list(out.indices) == [0, 1, 2]


def test_resolve_flips_rows_and_places_colours_and_coverage():
    """The frame's arrays from a 2x3 target worked by hand: window row 0 is the frame's last row."""
    prim_id = np.array([[0, -1, 1], [-1, -1, 2]], np.int32)
    depth = np.array([[0.25, 1.0, 0.5], [1.0, 1.0, 0.75]])
    visible = np.flatnonzero(prim_id.reshape(-1) >= 0)  # 0, 2, 5
    colour = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    row_start = np.searchsorted(visible, np.arange(3) * 3)
    rgb = np.zeros((2, 3, 2))
    alpha = np.zeros((2, 3), np.float32)
    z = np.full((2, 3), np.nan, np.float32)
    raster.resolve(depth, colour, visible, row_start, rgb, alpha, z)
    np.testing.assert_array_equal(rgb, [[[0, 0], [0, 0], [5, 6]], [[1, 2], [0, 0], [3, 4]]])
    np.testing.assert_array_equal(alpha, [[0, 0, 1], [1, 0, 1]])
    np.testing.assert_array_equal(z, np.float32([[1.0, 1.0, 0.75], [0.25, 1.0, 0.5]]))


def _clip_both_ways(position, planes):
    """clip() and the distances' own path on the same input, with what the fast test decided."""
    var = np.arange(len(position), dtype=position.dtype)[:, None]
    prims = Primitives.triangles(np.arange(len(position) - len(position) % 3).reshape(-1, 3))
    qual = np.array([raster.SMOOTH])
    from phongref.cpu_ref import clip as clip_module

    certain = clip_module._certainly_inside(position, planes)
    return certain, clip(position, var, qual, prims, planes), clip_module._clip_uncertain(position, var, qual,
                                                                                          prims, planes)


def _same_clip(a, b):
    (pa, va, prims_a), (pb, vb, prims_b) = a, b
    assert pa.tobytes() == pb.tobytes() and va.tobytes() == vb.tobytes()
    assert np.array_equal(prims_a.indices, prims_b.indices) and np.array_equal(prims_a.offsets, prims_b.offsets)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("depth", ["standard", "reversed"])
def test_the_all_inside_shortcut_gives_what_the_plane_distances_give(dtype, depth):
    rng = np.random.default_rng(7)
    planes = clip_planes(64, 48, dtype, depth)
    w = rng.uniform(1.0, 3.0, 3000)
    inside = np.stack([rng.uniform(-1, 1, 3000) * w, rng.uniform(-1, 1, 3000) * w,
                       (rng.uniform(0.05, 0.95, 3000) if depth == "reversed" else rng.uniform(-0.9, 0.9, 3000)) * w,
                       w], axis=1).astype(dtype)
    certain, fast, full = _clip_both_ways(inside, planes)
    assert certain  # nothing near a plane: the shortcut is taken
    _same_clip(fast, full)
    # A corner exactly on the near plane, one a rounding away from it, one behind the eye,
    # one past the guard band, and a NaN: the shortcut declines and the distances decide.
    near_z = 1.0 if depth == "reversed" else -1.0
    for corner in ([0.0, 0.0, near_z, 1.0], [0.0, 0.0, near_z * (1 + 4 * np.finfo(dtype).eps), 1.0],
                   [0.0, 0.0, 0.5, -1.0], [4e6, 0.0, 0.5, 1.0], [np.nan, 0.0, 0.5, 1.0]):
        edge = inside.copy()
        edge[1] = corner
        certain, fast, full = _clip_both_ways(edge, planes)
        assert not certain
        _same_clip(fast, full)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("depth", ["standard", "reversed"])
def test_window_coordinates_are_the_divide_then_the_viewport(dtype, depth):
    from phongref.cpu_ref.transforms import viewport, window_coordinates

    rng = np.random.default_rng(11)
    position = rng.normal(size=(4000, 4)).astype(dtype)
    position[:, 3] = np.abs(position[:, 3]) + dtype(0.1)
    inv_w = dtype(1) / position[:, 3]
    expected = np.empty_like(position)
    expected[:, :3] = viewport(position[:, :3] * inv_w[:, None], 640, 480, depth)
    expected[:, 3] = inv_w
    got = window_coordinates(position, 640, 480, depth)
    assert got.dtype == dtype and got.tobytes() == expected.tobytes()
