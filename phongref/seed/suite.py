"""The agreement suite: the seed's demo scenes, a varied set and colour scenes, as scene documents.

Used by the tests, by ``scripts study agreement`` (the numbers in the README) and
by anyone who wants the same cases as scene files: :func:`write_suite` writes
them as TOML, ready for ``phongref check DIR``.
"""

from __future__ import annotations

import copy
from pathlib import Path

from .demos import DEMOS

MODELS = ("phong", "gouraud", "flat")
INTERPOLATIONS = ("perspective", "screen")

# The seed's demos A to H: Ka 0.2, Kd 0.5, Ks 0.5; light (0, 0, 2) with
# n = 800 ... 1, then n = 100 with the light moved.
SEED_DEMOS = {
    f"demo_{d.label}": {
        "material": {"ka": 0.2, "kd": 0.5, "ks": 0.5, "n": d.n},
        "lights": {"points": [{"position": list(d.light), "ip": 1.0}]},
    }
    for d in DEMOS
}

TETRAHEDRON_OBJ = "v 1 1 1\nv 1 -1 -1\nv -1 1 -1\nv -1 -1 1\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n"
# A square with its own corner normals (vn), tilted out of its plane.
QUAD_WITH_NORMALS_OBJ = (
    "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
    "vn -0.3 -0.3 1\nvn 0.3 -0.3 1\nvn 0.3 0.3 1\nvn -0.3 0.3 1\n"
    "f 1//1 2//2 3//3 4//4\n"
)
OBJ_FILES = {"tetrahedron.obj": TETRAHEDRON_OBJ, "quad.obj": QUAD_WITH_NORMALS_OBJ}

VARIED = {
    "rotated": {"model": {"rotate": [30.0, 45.0, 10.0]}},
    "two_lights": {
        "model": {"rotate": [20.0, -30.0, 0.0]},
        "lights": {"points": [{"position": [2.0, 2.0, 2.0], "ip": 0.7}, {"position": [-3.0, 1.0, 4.0], "ip": 0.5}]},
    },
    "blinn": {"model": {"rotate": [10.0, 20.0, 0.0]}, "shading": {"specular": "blinn"},
              "lights": {"points": [{"position": [0.0, 0.0, 2.0]}]}},
    "no_lights": {"lights": {"points": []}},
    "non_square": {"image": {"width": 160, "height": 96}, "model": {"rotate": [0.0, 30.0, 0.0]}},
    "off_axis_camera": {
        "camera": {"vrp": [1.0, 0.5, 1.0], "vpn": [-0.3, -0.2, -1.0], "vup": [0.1, 1.0, 0.0], "cop": 4.0, "fov": 40.0},
        "model": {"translate": [0.3, -0.2, 0.0]},
    },
    "no_culling": {"shading": {"cull": False}, "model": {"rotate": [15.0, 25.0, 5.0]}},
    "obj_tetrahedron": {"model": {"mesh": "tetrahedron.obj", "rotate": [10.0, 20.0, 30.0]}},
    "obj_with_normals": {"model": {"mesh": "quad.obj", "rotate": [-20.0, 10.0, 0.0]}, "shading": {"cull": False}},
    "icosphere": {"model": {"mesh": "icosphere:2"}},
    "cube": {"model": {"mesh": "cube", "rotate": [30.0, 40.0, 0.0]}},
}

# Colour: every rule is checked on R, G and B.  One scene with a coloured
# material under grey lights, one with coloured lights (and a coloured ambient)
# on a grey material, each channel lit differently so that a channel swapped,
# dropped or copied from another shows.
COLOUR = {
    "colour_material": {
        "model": {"rotate": [20.0, -30.0, 0.0]},
        "material": {"ka": [0.3, 0.1, 0.05], "kd": [0.8, 0.35, 0.1], "ks": [0.2, 0.6, 0.9], "n": 40.0},
        "lights": {"points": [{"position": [2.0, 2.0, 3.0]}, {"position": [-3.0, 1.0, 4.0], "ip": 0.5}]},
    },
    "colour_lights": {
        "model": {"rotate": [10.0, 35.0, 5.0]},
        "lights": {"ia": [0.2, 0.4, 1.0],
                   "points": [{"position": [2.0, 2.0, 2.0], "ip": [1.0, 0.55, 0.15]},
                              {"position": [-3.0, -1.0, 4.0], "ip": [0.1, 0.3, 0.8]}]},
    },
}

CASES = {**SEED_DEMOS, **VARIED, **COLOUR}


def scene_doc(doc: dict, model: str, interpolation: str, size: int) -> dict:
    """A case's document with its shading model and interpolation, at size x size unless it sets its own."""
    doc = copy.deepcopy(doc)
    doc.setdefault("image", {"width": size, "height": size})
    doc.setdefault("shading", {}).update(model=model, interpolation=interpolation)
    return doc


def write_objs(folder: Path) -> Path:
    """The OBJ meshes the varied cases name, written into folder."""
    for name, text in OBJ_FILES.items():
        (folder / name).write_text(text)
    return folder


def to_toml(doc: dict) -> str:
    """A scene document as TOML: tables of numbers, strings, booleans and arrays (of inline tables)."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    return "".join(f"[{section}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in table.items()) + "\n"
                   for section, table in doc.items())


def write_suite(folder: Path, size: int = 128, models=MODELS, interpolations=INTERPOLATIONS) -> list[Path]:
    """Every case x model x interpolation as a scene file in folder; returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    write_objs(folder)
    paths = []
    for name, doc in CASES.items():
        for model in models:
            for interpolation in interpolations:
                path = folder / f"{name}.{model}.{interpolation}.toml"
                path.write_text(to_toml(scene_doc(doc, model, interpolation, size)))
                paths.append(path)
    return paths
