"""Property tests: random triangles, cameras, lights and materials within the supported
ranges, the GPU against the CPU reference (float64) by check's own rules.

Hypothesis draws the scenes, derandomized so that a run is repeatable; a failure
prints the smallest scene it found (the scene document and the mesh's arrays).
"""

import numpy as np
from hypothesis import HealthCheck, assume, given, settings, strategies as st

import phongref

SIZE = 32
coordinate = st.floats(-1.0, 1.0, allow_nan=False, width=32)
vertex = st.tuples(coordinate, coordinate, coordinate)
unit_interval = st.floats(0.0, 1.0, allow_nan=False, width=32)


@st.composite
def scenes(draw):
    """A scene of 1 to 4 random triangles (both windings) in the unit cube, seen from a
    random direction 3 to 8 away, lit by 1 or 2 random point lights."""
    triangles = draw(st.lists(st.tuples(vertex, vertex, vertex), min_size=1, max_size=4))
    positions = np.array([p for t in triangles for p in t], dtype=np.float64)
    corners = positions.reshape(-1, 3, 3)
    areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) / 2
    assume(areas.min() > 1e-3)  # a triangle with no area has no normal: mesh_from_arrays refuses it
    faces = np.arange(len(positions)).reshape(-1, 3)
    direction = np.array(draw(st.tuples(coordinate, coordinate, coordinate)), dtype=np.float64)
    if np.linalg.norm(direction) < 0.2:
        direction = np.array([0.0, 0.0, 1.0])
    direction /= np.linalg.norm(direction)
    up = [0.0, 1.0, 0.0] if abs(direction[1]) < 0.9 else [1.0, 0.0, 0.0]
    distance = draw(st.floats(3.0, 8.0))
    lights = [{"position": [float(c) * 6 for c in draw(vertex)],
               "ip": draw(st.floats(0.0, 2.0))} for _ in range(draw(st.integers(1, 2)))]
    doc = {
        "image": {"width": SIZE, "height": SIZE},
        "camera": {"vrp": [0.0, 0.0, 0.0], "vpn": [float(-c) for c in direction], "vup": up,
                   "cop": distance, "fov": draw(st.floats(20.0, 60.0))},
        "material": {"ka": draw(unit_interval), "kd": draw(unit_interval), "ks": draw(unit_interval),
                     "n": draw(st.sampled_from([1.0, 10.0, 100.0, 1000.0]))},
        "lights": {"points": lights},
        "shading": {"model": draw(st.sampled_from(["phong", "gouraud", "flat"])),
                    "interpolation": draw(st.sampled_from(["perspective", "screen"])),
                    "cull": draw(st.booleans())},
    }
    return doc, positions, faces


@settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(scenes())
def test_random_scenes_agree_between_the_gpu_and_the_cpu_reference(gl_context, drawn):
    doc, positions, faces = drawn
    mesh = phongref.mesh_from_arrays(positions, faces)
    scene = phongref.load_scene(doc)
    gpu = phongref.render(scene, "gpu", mesh=mesh)
    cpu = phongref.render(scene, "cpu", mesh=mesh)
    assume(cpu.coverage.any())  # edge-on or culled: an empty frame proves nothing (check refuses it)
    assume(cpu.rgba[..., :3][cpu.coverage].any())  # no light, no ambient: nor does an all-zero one
    assert np.isfinite(gpu.rgba).all() and np.isfinite(cpu.rgba).all()
    result = phongref.compare(gpu, cpu)
    # No rule fails.  UNVERIFIED is allowed: a light drawn in a face's plane (at (6, 0, 0) over
    # the face z = 0) is on a side float32 cannot tell, and the bound says so there.
    assert not result.failed, (result.reasons, doc, positions.tolist())
    assert result.verdict in ("PASS", "UNVERIFIED")
