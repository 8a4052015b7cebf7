"""The rasterizer against its stored expectation, bit for bit.

tests/fixtures/raster/expected.npz holds, for several scenes, what the
pipeline gave the rasterizer and what it wrote (``scripts/build/raster_expected.py``
made it): Phong, Gouraud and flat (flat varyings take the provoking vertex),
perspective-correct and screen-linear varyings, culling on and off, polygons
cut by the near plane, the three evaluation modes, float32 and float64, and
several band counts.  How the rasterizer organises its work (set-up once per
triangle, rows in bands) must not change one value.
"""

from pathlib import Path

import numpy as np
import pytest

from phongref.cpu_ref import raster

EXPECTED = Path(__file__).parent / "fixtures" / "raster" / "expected.npz"


def _stored():
    with np.load(EXPECTED) as data:
        arrays = {key: data[key] for key in data.files}
    names = sorted({key.split("/")[0] for key in arrays})
    return {name: {key.split("/")[1]: value for key, value in arrays.items() if key.startswith(name + "/")}
            for name in names}


STORED = _stored()


def _rasterize(case, bands=None):
    mode, cull, stored_bands, bits = (int(v) for v in case["params"])
    win, var = case["win"], case["var"]
    H, W = case["depth"].shape
    depth = np.full((H, W), case["clear"], win.dtype)
    prim_id = np.full((H, W), -1, np.int32)
    out = np.zeros((H, W, len(case["qual"])), win.dtype)
    raster.rasterize(win, var, case["qual"], case["indices"], case["offsets"], mode, bool(cull), depth, prim_id,
                     out, win.dtype.type, stored_bands if bands is None else bands, bits)
    return depth, prim_id, out


def test_stored_cases_cover_what_they_claim():
    """The fixture exercises what the test promises: clipping, flat varyings, both precisions, every mode."""
    counts = {name: np.diff(case["offsets"]) for name, case in STORED.items()}
    assert any(c.max() > 5 for c in counts.values())  # clipped pentagons grow corners
    quals = np.concatenate([case["qual"] for case in STORED.values()])
    assert {raster.SMOOTH, raster.NOPERSPECTIVE, raster.FLAT} <= set(quals.tolist())
    assert {case["win"].dtype for case in STORED.values()} == {np.dtype(np.float32), np.dtype(np.float64)}
    assert {int(case["params"][0]) for case in STORED.values()} == {raster.PLANE, raster.SCANLINE, raster.INCREMENTAL}
    assert {bool(case["params"][1]) for case in STORED.values()} == {True, False}
    assert all((case["prim_id"] >= 0).sum() > 100 for case in STORED.values())


@pytest.mark.parametrize("name", sorted(STORED))
def test_rasterizer_output_is_bit_identical_to_the_stored_one(name):
    case = STORED[name]
    depth, prim_id, out = _rasterize(case)
    np.testing.assert_array_equal(prim_id, case["prim_id"])
    assert depth.tobytes() == case["depth"].tobytes()
    assert out[prim_id >= 0].tobytes() == case["out"].tobytes()


@pytest.mark.parametrize("name", [n for n in sorted(STORED) if int(STORED[n]["params"][0]) != raster.INCREMENTAL])
def test_direct_modes_do_not_depend_on_the_band_count(name):
    case = STORED[name]
    depth, prim_id, out = _rasterize(case, bands=5)
    np.testing.assert_array_equal(prim_id, case["prim_id"])
    assert depth.tobytes() == case["depth"].tobytes()
    assert out[prim_id >= 0].tobytes() == case["out"].tobytes()
