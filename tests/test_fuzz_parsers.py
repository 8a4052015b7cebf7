"""The scene and OBJ parsers fuzzed: any input loads or is refused with InputError, nothing else.

Hypothesis draws TOML text, scene documents shaped like the real ones (the
right section and key names, values of any type and size) and OBJ files made
of real keywords with hostile numbers.  The example counts are bounded so the
module runs in seconds; the database is off, so the runs write nothing.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from phongref.cpu_ref import scene as scene_module
from phongref.runtime.errors import InputError
from phongref.cpu_ref.mesh_type import Mesh
from phongref.cpu_ref.obj import read_obj
from phongref.cpu_ref.scene import Scene
from phongref.cpu_ref.scene_file import SECTIONS, parse_scene, parse_toml

FUZZ = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

KEYS = {
    "image": ("width", "height"),
    "camera": ("vrp", "vpn", "vup", "cop", "fov", "near", "far", "depth", "relative"),
    "model": ("mesh", "rotate", "translate", "normals", "material"),
    "material": ("ka", "kd", "ks", "n"),
    "lights": ("ia", "points"),
    "shading": ("model", "interpolation", "specular", "specular_eval", "cull"),
}
# Numbers at the edges: zero, signs, huge integers (beyond int64 and float64), float extremes.
NUMBERS = st.one_of(
    st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
    st.integers(min_value=-3, max_value=9000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-320, 3.4028235e38, 3.5e38, 1.7976931348623157e308]),
)
NAMES = st.sampled_from(["phong", "gouraud", "flat", "perspective", "screen", "blinn", "stable", "naive",
                         "reversed", "standard", "cube", "dodecahedron", "icosphere:2", "icosphere:99",
                         "nowhere.obj", "../up.obj", "/etc/passwd.obj", "averaged", "face", ""])
SCALARS = st.one_of(NUMBERS, st.booleans(), NAMES, st.text(max_size=12))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                      max_leaves=12)


# A valid scene with every section, the base the documents below change.
VALID = {
    "image": {"width": 32, "height": 24},
    "camera": {"vrp": [0.0, 0.0, 1.0], "vpn": [0.0, 0.0, -1.0], "vup": [0.0, 1.0, 0.0], "cop": 5.0, "fov": 30.0},
    "model": {"mesh": "cube", "rotate": [10.0, 20.0, 0.0], "translate": [0.0, 0.0, 0.0], "normals": "averaged"},
    "material": {"ka": 0.2, "kd": [0.5, 0.4, 0.3], "ks": 0.5, "n": 100.0},
    "lights": {"ia": 1.0, "points": [{"position": [0.0, 0.0, 20.0], "ip": 1.0}]},
    "shading": {"model": "phong", "interpolation": "perspective", "specular": "phong", "cull": True},
}


@st.composite
def scene_documents(draw):
    """The valid scene with one to three values replaced (any type and size), keys added or removed,
    or a section replaced by something that is not a table: mostly one hostile change deep inside."""
    doc = {name: {k: (list(v) if isinstance(v, list) else v) for k, v in table.items()}
           for name, table in VALID.items()}
    doc["lights"]["points"] = [dict(doc["lights"]["points"][0])]
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from(sorted(KEYS) + ["lights.points", "models", "bogus"]))
        change = draw(st.integers(0, 9))
        if section == "lights.points":
            points = doc["lights"].get("points") if isinstance(doc["lights"], dict) else None
            if not (isinstance(points, list) and points and isinstance(points[0], dict)):
                continue
            doc["lights"]["points"][0][draw(st.sampled_from(["position", "ip", "extra"]))] = draw(VALUES)
        elif section in ("models", "bogus"):
            if section == "models" and draw(st.booleans()):
                doc.pop("model", None)  # [[models]] alone; with [model] too it is refused
            doc[section] = draw(st.lists(st.dictionaries(st.sampled_from(KEYS["model"]), VALUES, max_size=3),
                                         max_size=3))
        elif not isinstance(doc.setdefault(section, {}), dict):
            continue  # replaced by a non-table already
        elif change == 0:
            doc[section] = draw(VALUES)  # a section that is not a table
        elif change == 1:
            doc[section].pop(draw(st.sampled_from(KEYS[section])), None)
        else:
            doc[section][draw(st.sampled_from(KEYS[section] + ("typo",)))] = draw(st.one_of(NUMBERS, VALUES))
    return doc


def loads_or_is_refused(load) -> None:
    try:
        result = load()
    except InputError as exc:
        assert str(exc) and "\n" not in str(exc), repr(exc)  # one line
        return
    assert isinstance(result, (Scene, Mesh)), result


@FUZZ
@given(doc=scene_documents())
def test_any_scene_document_loads_or_is_refused(tmp_path, doc):
    loads_or_is_refused(lambda: parse_scene(doc, "<fuzz>", tmp_path))


@FUZZ
@given(text=st.one_of(st.text(max_size=200),
                      st.lists(st.sampled_from(["[image]", "[camera]", "[[models]]", "[lights]", "width = 99999",
                                                "fov = 1e-300", "cop = -1", "points = [{}]", "a = [[[[1]]]]",
                                                "mesh = 'x.obj'", "x = 1979-05-27", "[[lights.points]]",
                                                "ka = [1, 2]", "= 3", "'''", "\\u0000"]),
                               max_size=8).map("\n".join)))
def test_any_toml_text_loads_or_is_refused(tmp_path, text):
    loads_or_is_refused(lambda: parse_scene(parse_toml(text, "<fuzz>"), "<fuzz>", tmp_path))


OBJ_NUMBERS = st.one_of(
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70).map(str),
    st.integers(min_value=-4, max_value=6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["1e39", "-3.4e38", "1e400", "nan", "0x10", "1_0", "٣", "", "1/2", "1//3", "2/x/1", "//", "-0"]),
)


VALID_OBJ = ["v -1 -1 0", "v 1 -1 0", "v 1 1 0", "v -1 1 0", "vn 0 0 1", "vt 0 0", "s 1", "f 1 2 3", "f 1/1 3/1 4/1"]
CORNERS = st.one_of(st.integers(1, 4).map(str), st.integers(-4, -1).map(str), OBJ_NUMBERS,
                    st.tuples(st.integers(-3, 5), st.integers(-2, 2), st.integers(-2, 2)).map(
                        lambda t: "/".join(map(str, t))))


@st.composite
def obj_lines(draw):
    """A line of a real keyword: coordinates, corners or a group, hostile or not."""
    keyword = draw(st.sampled_from(["v", "vn", "vt", "f", "f", "s", "o", "#", "usemtl"]))
    tokens = CORNERS if keyword == "f" else OBJ_NUMBERS
    return " ".join([keyword, *draw(st.lists(tokens, min_size=0, max_size=6))])


@st.composite
def obj_files(draw):
    """The valid quad file with one to three lines inserted or replaced."""
    lines = list(VALID_OBJ)
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(lines)))
        if draw(st.booleans()) and at < len(lines):
            lines[at] = draw(obj_lines())
        else:
            lines.insert(at, draw(obj_lines()))
    return lines


@FUZZ
@given(lines=obj_files(), normals=st.sampled_from(["averaged", "face", 30.0]))
def test_any_obj_file_loads_or_is_refused(tmp_path, lines, normals):
    path = tmp_path / "m.obj"
    path.write_text("\n".join(lines) + "\n")
    loads_or_is_refused(lambda: read_obj(path, normals))


@FUZZ
@given(data=st.binary(max_size=300))
def test_any_bytes_as_an_obj_file_load_or_are_refused(tmp_path, data):
    path = tmp_path / "m.obj"
    path.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n" + data)
    loads_or_is_refused(lambda: read_obj(path))


def test_a_good_obj_and_scene_among_them_load(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -1\n")
    assert read_obj(path).n_polygons == 1
    doc = parse_toml("[image]\nwidth = 64\n[model]\nmesh = 'm.obj'\n[shading]\nmodel = 'flat'\n", "<text>")
    assert parse_scene(doc, "<text>", tmp_path).image.width == 64


@pytest.mark.parametrize("text", ["[image]\nwidth = 1e999\n", "a = " + "{b = " * 3000 + "1" + "}" * 3000,
                                  "[camera]\ncop = " + "9" * 500 + "\n"])
def test_hostile_toml_is_one_line_and_exit_2_on_the_command_line(tmp_path, text):
    (tmp_path / "s.toml").write_text(text)
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "render", str(tmp_path / "s.toml"),
                           "-o", str(tmp_path / "o.png")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr
