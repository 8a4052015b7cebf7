"""The extreme-scene matrix, lighting half: the exponent, the light's place and distance, its
intensity, the light count and colour triples at the edges of their ranges.

For every case, on both renderers and for each shading model it applies to: no NaN or Inf
anywhere in the frame; GPU against the CPU reference in float64 within check's derived rule
(phongref.compare with the scene known); coverage identical except at edge pixels (a centre
within 4/256 px of a drawn edge), which are counted; and the CPU reference against a value
worked by hand in mpmath where the frame is that one value.  Scenes beyond what a renderer can
represent are refused up front (exit 2) with their reason.  The cases and their measurement:
scripts/study/extremes/lighting.py, shared with the study that prints the measured table
(``scripts study extremes_lighting``, README "Extreme scenes: lighting").
"""

from __future__ import annotations

import numpy as np
import pytest

import phongref
from phongref.cpu_ref.rounding import specular_bound
from study.extremes.lighting import (ANALYTIC_ABS, ANALYTIC_REL, BY_NAME, PEAK, REFUSED, RENDERED, hand, measure,
                                     refusal)
from tolerances import DIFFUSE_F32_TOL


@pytest.mark.parametrize("name,model", REFUSED, ids=[f"{n}-{m}" for n, m in REFUSED])
def test_extreme_lighting_scene_beyond_the_renderers_is_refused(name, model, tmp_path, gl_context):
    case = BY_NAME[name]
    runs = refusal(case, model, tmp_path)
    gpu = runs["gpu"]
    # refused before anything compiles or is written, with one line saying why
    assert gpu["code"] == 2 and gpu["err"].count("\n") == 1 and case.refused in gpu["err"], gpu
    assert gpu["compiled"] == 0 and not gpu["written"]
    if name == "lights_max_plus_1":
        # the limit is the GPU program's; the CPU reference has none and renders the scene
        assert runs["cpu"]["code"] == 0 and runs["cpu"]["written"]
    else:
        assert runs["cpu"]["code"] == 2 and case.refused in runs["cpu"]["err"] and not runs["cpu"]["written"]


# The light 1e-9 off the face's plane or above its centre: float32 cannot resolve it where it
# lights the face (flat's centre is in the plane: both give the in-plane value).
UNRESOLVED = {("off_plane_1e-9_n_1", "phong"), ("off_plane_1e-9_n_1", "gouraud"), ("off_plane_1e-9", "flat")}


@pytest.mark.parametrize("name,model", RENDERED, ids=[f"{n}-{m}" for n, m in RENDERED])
def test_extreme_lighting_scene(name, model, gl_context):
    case = BY_NAME[name]
    m = measure(case, model)
    assert m.covered > 0
    assert m.nonfinite == 0
    if (name, model) in UNRESOLVED:
        # float32 cannot tell where the light is; the float64 reference is exact (below), the
        # GPU within the reference's per-pixel bound, and the pixels unverifiable, not passed
        assert m.within_bound and m.unverifiable > 0, (m.within_bound, m.unverifiable)
    else:
        # passed, or (n = 1e8, whose float32 bound is too wide to prove much at the highlight)
        # unverified, never failed, with the GPU within the per-pixel bound everywhere
        assert m.within_bound
        assert (m.passed and m.max_abs <= m.bound) or m.verdict == "UNVERIFIED", (m.max_abs, m.bound, m.verdict)
    # coverage is the lighting's business only through the geometry, the same in every case:
    # mismatches only at edge pixels
    assert m.off_edge_mismatch == 0, m.coverage_mismatch
    if m.vs_expected is not None:
        assert m.vs_expected <= m.expected_tol, (m.vs_expected, m.expected_tol)


@pytest.mark.parametrize("n", [1.0, 1e4, 1e6, 1e8])
def test_the_seed_highlight_peak_is_ka_plus_kd_plus_ks_at_any_exponent(n, gl_context):
    # Phong on the seed's scene at an odd size: the centre pixel's centre is on the view axis, where
    # the interpolated normal, L and V are all +z (R = V, N.L = 1): I = Ka + Kd + Ks = 1.2 for every n
    case = BY_NAME["n_1e4"]
    scene = {**case.scene("phong"), "material": {"n": n}}
    peak = hand(scene, point=(0.0, 0.0, 1.0))  # any point on the axis: L, V and N along +z
    for backend in ("cpu", "gpu"):
        image = phongref.render(scene, backend)
        centre = image.rgba[PEAK // 2, PEAK // 2, :3].astype(np.float64)
        assert image.coverage[PEAK // 2, PEAK // 2]
        # the float64 reference to its storage rounding; the float32 GPU to the derived bound of the
        # zoomed-highlight tests: Ks Ip specular_bound(n) plus the diffuse and ambient terms' rounding
        tol = ANALYTIC_ABS + ANALYTIC_REL * 1.2 if backend == "cpu" else 0.5 * specular_bound(n) + DIFFUSE_F32_TOL
        assert np.abs(centre - peak).max() <= tol, (backend, centre, peak)
