"""scripts study verdict: which pixels its tightness is measured over, and the sizes it renders at.

The study's numbers are in the README and docs/check.md (docs/measured/verdict.json); these tests hold
its ratio to the pixels the brief names (both covered, off the edges, bound > 0, and for the verifiable
figure not unverifiable) on a hand-made case, without rendering.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))

from study import verdict  # noqa: E402


def _frame(rgb, covered, bound=None):
    return SimpleNamespace(rgb=np.asarray(rgb, np.float64), covered=np.asarray(covered), bound=bound)


def test_the_ratio_is_over_covered_pixels_off_the_edges_with_a_bound():
    # four pixels: an edge, one the GPU leaves uncovered, one with bound 0, and one measured
    cpu_rgb = np.full((1, 4, 3), 0.5)
    gpu_rgb = cpu_rgb + np.array([0.3, 0.3, 0.3, 1e-4])[None, :, None]
    bound = np.full((1, 4, 3), 1e-3)
    bound[0, 2] = 0.0
    result = SimpleNamespace(gpu=_frame(gpu_rgb, [[True, False, True, True]]),
                             cpu=_frame(cpu_rgb, [[True, True, True, True]], bound),
                             edge=np.array([[True, False, False, False]]), unverified=None)
    assert np.allclose(verdict.ratios(result), [0.1, 0.1, 0.1])
    result.unverified = np.array([[False, False, False, True]])
    assert verdict.ratios(result, verifiable=True).size == 0 and verdict.ratios(result).size == 3
    assert verdict.summary(verdict.ratios(result, verifiable=True)) == {"median": None, "p99": None, "max": None,
                                                                         "values": 0}


def test_every_case_is_at_most_the_size_asked_and_the_demos_have_every_shading():
    found = list(verdict.scenes(8))
    assert all(s.image.width <= 8 and s.image.height <= 8 for *_, s in found)
    demos = [(name, shading) for group, name, shading, _ in found if group == "demos"]
    assert len(demos) == 24 and {s for _, s in demos} == {"phong", "gouraud", "flat"}
    assert {group for group, *_ in found} == set(verdict.GROUPS)
    one_row = next(s for g, n, _, s in found if n.startswith("image 1x4096"))
    assert (one_row.image.width, one_row.image.height) == (1, 8)  # the case's own smaller side kept
