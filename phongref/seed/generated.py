"""Generated scenes: a seeded stream of ordinary scenes for ``check``, shared by the tests and scripts.

Each scene is a document (the dict a scene file parses to) drawn from its own
random stream, ``numpy.random.default_rng([seed, index])``, so scene ``index``
of a seed is the same whatever the count, the order or the machine:

- mesh: the dodecahedron, the cube or an icosphere of level 0 to 3;
- rotation: uniformly random (a random unit quaternion, written as the X, Y, Z
  angles of the scene's ``rotate``), and a small translation;
- material: Ka, Kd, Ks in [0, 0.6], n from 1 to 500 (log-uniform), grey;
- lights: one or two, 3 to 20 away in random directions in front of the
  model, Ip in [0.3, 1];
- shading: Phong, Gouraud or flat, perspective or screen interpolation, the
  (R.V)^n or Blinn specular; back faces culled.

:func:`write_generated` writes them as TOML for ``phongref check DIR``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .suite import INTERPOLATIONS, MODELS, to_toml

MESHES = ("dodecahedron", "cube", "icosphere:0", "icosphere:1", "icosphere:2", "icosphere:3")
SPECULARS = ("phong", "blinn")


def _rotate_xyz(q: np.ndarray) -> list[float]:
    """Degrees (a, b, c) with R = Rz(c) Ry(b) Rx(a) the rotation of unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    r10 = 2 * (x * y + w * z)
    r00 = 1 - 2 * (y * y + z * z)
    b = math.asin(max(-1.0, min(1.0, -r20)))
    a = math.atan2(r21, r22)
    c = math.atan2(r10, r00)
    return [round(math.degrees(v), 6) for v in (a, b, c)]


def generated_scene(index: int, seed: int = 0, size: int = 64) -> dict:
    """Scene ``index`` of the stream ``seed``, as a document, size x size pixels.

    Parameters
    ----------
    index, seed : int >= 0
    size : int       image width and height

    Returns
    -------
    dict             the scene document (sections image, model, material, lights, shading)
    """
    rng = np.random.default_rng([seed, index])
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    lights = []
    for _ in range(int(rng.integers(1, 3))):
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) + 0.3  # towards the eye's side, so that something is lit
        direction /= np.linalg.norm(direction)
        distance = rng.uniform(3.0, 20.0)
        lights.append({"position": [round(float(v), 6) for v in distance * direction],
                       "ip": round(float(rng.uniform(0.3, 1.0)), 6)})
    return {
        "image": {"width": size, "height": size},
        "model": {"mesh": MESHES[int(rng.integers(len(MESHES)))], "rotate": _rotate_xyz(q),
                  "translate": [round(float(v), 6) for v in rng.uniform(-0.3, 0.3, size=3)]},
        "material": {"ka": round(float(rng.uniform(0.0, 0.4)), 6), "kd": round(float(rng.uniform(0.2, 0.6)), 6),
                     "ks": round(float(rng.uniform(0.0, 0.6)), 6),
                     "n": round(float(10.0 ** rng.uniform(0.0, math.log10(500.0))), 6)},
        "lights": {"points": lights},
        "shading": {"model": MODELS[int(rng.integers(len(MODELS)))],
                    "interpolation": INTERPOLATIONS[int(rng.integers(len(INTERPOLATIONS)))],
                    "specular": SPECULARS[int(rng.integers(len(SPECULARS)))]},
    }


def scene_name(index: int, seed: int = 0) -> str:
    """The file stem of scene ``index`` of stream ``seed``: ``gen_s0_0042``."""
    return f"gen_s{seed}_{index:04d}"


def write_generated(folder: Path, count: int, seed: int = 0, size: int = 64, start: int = 0) -> list[Path]:
    """Scenes start .. start + count - 1 of stream ``seed`` as TOML files in folder; returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(start, start + count):
        path = folder / f"{scene_name(index, seed)}.toml"
        path.write_text(to_toml(generated_scene(index, seed, size)))
        paths.append(path)
    return paths
