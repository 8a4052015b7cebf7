"""The scene file: reading a TOML scene and validating it into a :class:`~.scene.Scene`.

Every message names the file, the section and the key, and what was
expected (:class:`Where`); the same validators check the command line's
``-u`` and ``-D`` and the API's overrides.  The types and their defaults are
:mod:`.scene`'s; meshes are loaded (:func:`.mesh.load_mesh`) once the rest of
the scene is valid, imported only then, so that ``--help`` never loads numpy.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..runtime import limits
from ..runtime.errors import InputError
from ..runtime.limits import MESH_PATH_ENV
from .float32 import FLOAT32_MAX, FLOAT32_STEP
from .scene import (BUILTIN_DEFINES, BUILTIN_UNIFORMS, DEPTH_MODES, INTERPOLATIONS, MODEL_SPEC, SHADING_MODELS,
                    SPECULAR_EVALS, SPECULARS, Camera, Colour, Image, Lights, Material, Model, PointLight, Scene,
                    Shading, Vec3)

if TYPE_CHECKING:
    from .mesh_type import Mesh
    from .normals import Normals

# A uniform's or define's name.
IDENTIFIER = re.compile(r"^[A-Za-z_]\w*$")


class Where:
    """Formats ``file: [section] key: ...`` messages (section None: ``option: key: ...``)."""

    def __init__(self, source: str, section: str | None) -> None:
        self.source, self.section = source, section

    def error(self, key: str | None, what: str) -> InputError:
        if self.section is None:  # a command-line option: ``-u: u_bands: ...``
            return InputError(f"{self.source}: {key}: {what}" if key else f"{self.source}: {what}")
        at = f"[{self.section}]" if self.section else "top level"
        at += f" {key}" if key else ""
        return InputError(f"{self.source}: {at}: {what}")


def _check_keys(table: dict, allowed: tuple[str, ...], where: Where) -> None:
    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else f"; expected one of {', '.join(allowed)}"
            raise where.error(None, f"unknown key '{key}'{hint}")


def _number(value: Any, key: str, where: Where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.error(key, f"expected a number, got {_describe(value)}")
    if not _finite(value):
        shown = value if isinstance(value, float) else f"an integer of {len(str(abs(value)))} digits"
        raise where.error(key, f"expected a finite number, got {shown}")
    return float(value)


def _finite(value: int | float) -> bool:
    """Finite, and within float64's range (TOML integers have no bound)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _integer(value: Any, key: str, where: Where) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise where.error(key, f"expected an integer, got {_describe(value)}")
    return value


def _vec3(value: Any, key: str, where: Where) -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise where.error(key, f"expected an array of 3 numbers, got {_describe(value)}")
    x, y, z = (_number(v, key, where) for v in value)
    return (x, y, z)


def _colour(value: Any, key: str, what: str, where: Where) -> Colour:
    """A scalar or an [r, g, b] triple of finite numbers >= 0 (``what`` names the quantity)."""
    if isinstance(value, list):
        if len(value) != 3:
            raise where.error(key, f"expected a number or an array [r, g, b] of 3 numbers, got {_describe(value)}")
        rgb = []
        for name, v in zip("rgb", value):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise where.error(key, f"expected [r, g, b] of numbers, got {_describe(v)} for {name}")
            if not _finite(v):
                shown = v if isinstance(v, float) else f"an integer of {len(str(abs(v)))} digits"
                raise where.error(key, f"expected [r, g, b] of finite numbers, got {shown} for {name}")
            if v < 0:
                raise where.error(key, f"expected {what} >= 0 in each of r, g, b, got {v} for {name}")
            _float32(v, key, where)
            rgb.append(float(v))
        return (rgb[0], rgb[1], rgb[2])
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.error(key, f"expected a number or an array [r, g, b], got {_describe(value)}")
    x = _number(value, key, where)
    _require(x >= 0, key, f"expected {what} >= 0, got {x}", where)
    _float32(x, key, where)
    return x


def _float32(x: float, key: str, where: Where) -> None:
    """Refuse a value finite in float64 but not in float32, which the GPU computes in."""
    _require(abs(x) <= FLOAT32_MAX, key, f"expected at most {FLOAT32_MAX:.4g} (float32's largest), got {x:g}", where)



def _choice(value: Any, key: str, choices: tuple[str, ...], where: Where) -> str:
    if not isinstance(value, str) or value not in choices:
        raise where.error(key, f"expected one of {', '.join(repr(c) for c in choices)}, got {_describe(value)}")
    return value


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return f"array of {len(value)}"
    if isinstance(value, dict):
        return "table"
    return f"{type(value).__name__} {value!r}"


def _require(ok: bool, key: str, what: str, where: Where) -> None:
    if not ok:
        raise where.error(key, what)


def _section(doc: dict, name: str, source: str) -> tuple[dict, Where]:
    where = Where(source, name)
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise InputError(f"{source}: [{name}]: expected a table, got {_describe(table)}")
    return table, where


def _fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _image(doc: dict, source: str) -> Image:
    t, where = _section(doc, "image", source)
    _check_keys(t, _fields(Image), where)
    values = {k: _integer(v, k, where) for k, v in t.items()}
    for k, v in values.items():
        error = limits.image_side_error(v)  # Image applies the same rule to sizes set any other way
        _require(error is None, k, str(error), where)
    return Image(**values)


def _camera(doc: dict, source: str) -> Camera:
    t, where = _section(doc, "camera", source)
    _check_keys(t, _fields(Camera), where)
    values: dict[str, Any] = {}
    for k, v in t.items():
        if k == "depth":
            values[k] = _choice(v, k, DEPTH_MODES, where)
        elif k == "relative":
            _require(isinstance(v, bool), k, f"expected true or false, got {_describe(v)}", where)
            values[k] = v
        else:
            values[k] = _vec3(v, k, where) if k in ("vrp", "vpn", "vup") else _number(v, k, where)
    cam = Camera(**values)
    _require(_length(cam.vpn) > 0, "vpn", "must not be the zero vector", where)
    _require(_length(cam.vup) > 0, "vup", "must not be the zero vector", where)
    _require(not _parallel(cam.vpn, cam.vup), "vup", f"is parallel to vpn {list(cam.vpn)}; give an up direction across the view", where)
    _require(cam.cop >= 0, "cop", f"expected a distance >= 0, got {cam.cop}", where)
    _require(0 < cam.fov < 180, "fov", f"expected degrees in (0, 180), got {cam.fov}", where)
    if cam.near is not None:
        _require(cam.near > 0, "near", f"expected a distance > 0, got {cam.near}", where)
    if cam.far is not None:
        lower = cam.near if cam.near is not None else 0.0
        _require(cam.far > lower, "far", f"expected a distance > near ({lower}), got {cam.far}", where)
    return cam


MODEL_KEYS = ("mesh", "rotate", "translate", "normals", "material")
MAX_CREASE_DEGREES = 180.0


def _models(doc: dict, source: str, base_dir: Path | None, mesh_dirs: tuple[Path, ...]) -> tuple[Model, ...]:
    """The seed's one [model], or an array of [[models]] tables; meshes not loaded yet."""
    if "model" in doc and "models" in doc:
        raise InputError(f"{source}: [model] and [[models]]: give one model as [model] "
                         f"or several as [[models]], not both")
    if "model" not in doc and "models" in doc:
        tables = doc["models"]
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise InputError(f"{source}: [[models]]: expected an array of tables ([[models]] "
                             f"with mesh = ..., once per model), got {_describe(tables)}")
        if not tables:
            raise InputError(f"{source}: [[models]]: expected at least one model")
        return tuple(_model(t, Where(source, f"models[{i}]"), base_dir, mesh_dirs) for i, t in enumerate(tables))
    table, where = _section(doc, "model", source)
    return (_model(table, where, base_dir, mesh_dirs),)


def _model(t: dict, where: Where, base_dir: Path | None, mesh_dirs: tuple[Path, ...]) -> Model:
    _check_keys(t, MODEL_KEYS, where)
    values: dict[str, Any] = {}
    for k, v in t.items():
        if k == "mesh":
            _require(isinstance(v, str) and v != "", k, f"expected a built-in name or an .obj path, got {_describe(v)}", where)
            values[k] = _resolve_mesh(v, base_dir, mesh_dirs, where)
        elif k == "normals":
            values[k] = _normals(v, where)
        elif k == "material":
            values[k] = _model_material(v, where)
        else:
            values[k] = _vec3(v, k, where)
    return Model(**values)


def _resolve_mesh(mesh: str, base_dir: Path | None, mesh_dirs: tuple[Path, ...], where: Where) -> str:
    """OBJ paths are relative to the scene file and stay inside its folder (or a folder the
    user names: ``mesh_dirs``, $PHONGREF_MESH_PATH); built-in names stay as they are.

    The check is made on the real path, links followed, so a link cannot lead out either.
    """
    if not mesh.lower().endswith(".obj"):
        return mesh
    base = Path.cwd() if base_dir is None else base_dir
    path = (base / mesh).resolve()
    if not limits.inside(path, (base, *mesh_dirs, *limits.env_folders(MESH_PATH_ENV))):
        raise where.error("mesh", f"{mesh!r} leads outside the scene's folder {base}; meshes are read from there, "
                                  f"or from folders named with --mesh-dir or ${MESH_PATH_ENV}")
    return str(path)


def _normals(value: Any, where: Where) -> Normals:
    from .normals import NORMALS_MODES  # numpy: loaded with the meshes, never for --help

    expected = (f"expected {' or '.join(repr(m) for m in NORMALS_MODES)}, or a crease angle in degrees "
                f"(0 to {MAX_CREASE_DEGREES:g})")
    if isinstance(value, str):
        _require(value in NORMALS_MODES, "normals", f"{expected}, got {_describe(value)}", where)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.error("normals", f"{expected}, got {_describe(value)}")
    angle = _number(value, "normals", where)
    _require(0.0 <= angle <= MAX_CREASE_DEGREES, "normals", f"{expected}, got {angle:g}", where)
    return angle


def _model_material(value: Any, where: Where) -> dict[str, Any]:
    """The keys a model's material table gives, validated as [material] is."""
    name = f"{where.section}.material"
    if not isinstance(value, dict):
        raise InputError(f"{where.source}: [{name}]: expected a table (ka, kd, ks, n), got {_describe(value)}")
    given = _material({name: value}, where.source, name)
    return {k: getattr(given, k) for k in value}


def loaded_models(scene: Scene) -> tuple[Model, ...]:
    """The scene's models with their meshes loaded (a Mesh is kept as it is).

    Raises
    ------
    InputError
        ``source: [model] mesh: ...`` (``[models[i]]`` with several models).
    """
    names = ["model"] if len(scene.models) == 1 else [f"models[{i}]" for i in range(len(scene.models))]
    return _load_meshes(scene.models, [Where(scene.source, name) for name in names])


def _load_meshes(models: tuple[Model, ...], where: list[Where]) -> tuple[Model, ...]:
    """Each model with its Mesh loaded; models naming the same mesh and normals share one."""
    from .mesh import load_mesh

    loaded: dict[tuple[str, Normals], Mesh] = {}
    result = []
    for model, at in zip(models, where):
        if isinstance(model.mesh, str):
            key = (model.mesh, model.normals)
            if key not in loaded:
                try:
                    loaded[key] = load_mesh(model.mesh, None, model.normals)  # OBJ paths resolved already
                except InputError as exc:
                    raise at.error("mesh", str(exc)) from None
            model = dataclasses.replace(model, mesh=loaded[key])
        result.append(model)
    return tuple(result)


def _material(doc: dict, source: str, name: str = "material") -> Material:
    t, where = _section(doc, name, source)
    _check_keys(t, _fields(Material), where)
    values = {k: _colour(v, k, "a coefficient", where) if k in ("ka", "kd", "ks") else _number(v, k, where)
              for k, v in t.items()}
    if "n" in values:
        # n = 0 is the limit n -> 0+: (R.V)^0 = 1 where R.V > 0, 0 where the clamp applies.
        _require(values["n"] >= 0, "n", f"expected an exponent >= 0, got {values['n']}", where)
        _float32(values["n"], "n", where)
    return Material(**values)


def _lights(doc: dict, source: str) -> Lights:
    t, where = _section(doc, "lights", source)
    _check_keys(t, _fields(Lights), where)
    values: dict[str, Any] = {}
    if "ia" in t:
        values["ia"] = _colour(t["ia"], "ia", "an intensity", where)
    if "points" in t:
        points = t["points"]
        _require(isinstance(points, list), "points", f"expected an array of tables, got {_describe(points)}", where)
        values["points"] = tuple(_point_light(p, i, source) for i, p in enumerate(points))
    return Lights(**values)


def _point_light(table: Any, index: int, source: str) -> PointLight:
    where = Where(source, f"lights.points[{index}]")
    if not isinstance(table, dict):
        raise where.error(None, f"expected a table {{ position = [x, y, z], ip = 1.0 }}, got {_describe(table)}")
    _check_keys(table, _fields(PointLight), where)
    if "position" not in table:
        raise where.error("position", "missing; a point light needs position = [x, y, z]")
    position = _vec3(table["position"], "position", where)
    for c in position:
        _float32(c, "position", where)
    return PointLight(position=position,
                      ip=_colour(table.get("ip", 1.0), "ip", "an intensity", where))


def _shading(doc: dict, source: str, base_dir: Path | None = None) -> Shading:
    t, where = _section(doc, "shading", source)
    _check_keys(t, _fields(Shading), where)
    values: dict[str, Any] = {}
    choices = {"model": SHADING_MODELS, "interpolation": INTERPOLATIONS, "specular": SPECULARS,
               "specular_eval": SPECULAR_EVALS}
    for k, v in t.items():
        if k == "cull":
            _require(isinstance(v, bool), k, f"expected true or false, got {_describe(v)}", where)
            values[k] = v
        elif k == "model":
            try:
                values[k] = shading_model(v, base_dir)
            except InputError as exc:
                raise where.error(k, str(exc)) from None
        else:
            values[k] = _choice(v, k, choices[k], where)
    return Shading(**values)


def shading_model(value: Any, base_dir: Path | None = None) -> str:
    """A built-in model's name, or a user model ``file.py:Class`` with the file resolved
    against ``base_dir`` (the scene's folder; the current one if None) and required to exist.

    Raises
    ------
    InputError
        What is wrong, without saying where (the caller knows).
    """
    if isinstance(value, str) and value in SHADING_MODELS:
        return value
    match = MODEL_SPEC.match(value) if isinstance(value, str) else None
    if match is None:
        raise InputError(f"expected one of {', '.join(repr(c) for c in SHADING_MODELS)} or "
                         f"'file.py:Class' (a user model), got {_describe(value)}")
    path = (Path(base_dir) if base_dir is not None else Path.cwd()) / match["path"]
    if not path.is_file():
        raise InputError(f"model file {path} does not exist")
    return f"{path.resolve()}:{match['cls']}"


def _uniforms(doc: dict, source: str) -> tuple[tuple[str, Any], ...]:
    """[uniforms]: NAME = number | bool | [numbers]; typed later by the program's declarations."""
    t, where = _section(doc, "uniforms", source)
    return tuple(uniform_value(k, v, where) for k, v in t.items())


def uniform_value(name: str, value: Any, where: "Where") -> tuple[str, Any]:
    """One user uniform as (name, value): a finite number, a bool, or a tuple of 2 to 4 numbers."""
    _require(bool(IDENTIFIER.match(name)), name, "expected a GLSL identifier as the uniform's name", where)
    _require(name not in BUILTIN_UNIFORMS, name, "is set by the renderer from the scene; it cannot be given", where)
    if isinstance(value, bool):
        return name, value
    if isinstance(value, list):
        _require(2 <= len(value) <= 4, name, f"expected a number or an array of 2 to 4 numbers, got {_describe(value)}",
                 where)
        return name, tuple(_integer_or_number(v, name, where) for v in value)
    return name, _integer_or_number(value, name, where)


def _integer_or_number(value: Any, key: str, where: "Where") -> int | float:
    """An int stays an int (for int uniforms), anything else must be a number finite in float32."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    x = _number(value, key, where)
    _float32(x, key, where)
    return x


def _defines(doc: dict, source: str) -> tuple[tuple[str, str], ...]:
    """[defines]: NAME = value (a string, a number, or true for a bare 1)."""
    t, where = _section(doc, "defines", source)
    return tuple(define_value(k, v, where) for k, v in t.items())


def define_value(name: str, value: Any, where: "Where") -> tuple[str, str]:
    """One program define as (NAME, text)."""
    _require(bool(IDENTIFIER.match(name)), name, "expected an identifier as the define's name", where)
    _require(name not in BUILTIN_DEFINES, name, "is set from the scene ([lights], [material], [shading]); it cannot be given",
             where)
    if value is True:
        return name, "1"
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise where.error(name, f"expected a string, a number or true, got {_describe(value)}")
    text = str(value)
    _require("\n" not in text, name, "a define's value must fit on one line", where)
    return name, text


def _length(v: Vec3) -> float:
    return math.sqrt(sum(c * c for c in v))


def _parallel(a: Vec3, b: Vec3) -> bool:
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    # Relative test: |a x b| tiny against |a||b| means no usable right vector.
    return math.sqrt(cx * cx + cy * cy + cz * cz) <= 1e-9 * _length(a) * _length(b)


SECTIONS = ("image", "camera", "model", "models", "material", "lights", "shading", "uniforms", "defines")


# The narrowest pixel float32 can place: a pixel spans 2 tan(fov/2) / height of
# the distance d to what it shows, and in general position the eye-space
# coordinates are differences of size ~d, each carried to a float32 step
# (FLOAT32_STEP), 2^-23 d, or finer only by luck of alignment.  A pixel narrower
# than one step is rounding on both renderers (the report: fov 1e-6 degrees at
# 128x128, 1664 coverage mismatches); it is refused when the scene is loaded.
def min_fov_degrees(height: int) -> float:
    """The smallest vertical fov whose pixels span one float32 step of the distance."""
    return math.degrees(2.0 * math.atan(height * FLOAT32_STEP / 2.0))


def require_resolvable_pixels(fov: float, height: int, where: Where) -> None:
    """Refuse a fov whose pixels at `height` span less than one float32 step of the
    distance (`min_fov_degrees`); also applied to a size given after loading."""
    lowest = min_fov_degrees(height)
    _require(fov >= lowest, "fov",
             f"a pixel spans 2 tan(fov/2)/height = {2.0 * math.tan(math.radians(fov) / 2.0) / height:.3g} "
             f"of the view distance, below float32's step 2^-23 ({FLOAT32_STEP:.3g}); expected at least "
             f"{lowest:.4g} degrees at height {height}, got {fov}", where)


def parse_scene(doc: dict, source: str = "<scene>", base_dir: Path | None = None,
                mesh_dirs: tuple[str | Path, ...] = ()) -> Scene:
    """Validate a parsed TOML document and build the Scene it describes.

    Every section is validated first; then the models' meshes are loaded
    (OBJ paths relative to `base_dir`, the current folder when None), so a
    mesh error names the file and the model's key too:
    ``scene.toml: [models[1]] mesh: ...``.  An OBJ path must lead into
    `base_dir`, one of `mesh_dirs` or a folder of ``$PHONGREF_MESH_PATH``.
    """
    _check_keys(doc, SECTIONS, Where(source, ""))
    models = _models(doc, source, base_dir, tuple(Path(d) for d in mesh_dirs))
    scene = Scene(
        image=_image(doc, source),
        camera=_camera(doc, source),
        models=models,
        material=_material(doc, source),
        lights=_lights(doc, source),
        shading=_shading(doc, source, base_dir),
        uniforms=_uniforms(doc, source),
        defines=_defines(doc, source),
        source=source,
    )
    require_resolvable_pixels(scene.camera.fov, scene.image.height, Where(source, "camera"))
    sections = ["model"] if "models" not in doc else [f"models[{i}]" for i in range(len(models))]
    where = [Where(source, name) for name in sections]
    return dataclasses.replace(scene, models=_load_meshes(models, where))


def read_scene_document(path: str | Path) -> dict:
    """A scene file's TOML document, not yet validated.

    Raises
    ------
    InputError
        The file cannot be read, or is not TOML.
    """
    path = Path(path)
    try:
        text = limits.read_user_file(path, "scene file").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: cannot read scene file: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_toml(text, str(path))


def parse_toml(text: str, source: str) -> dict:
    """A TOML document, or one line saying why it is not one.

    Raises
    ------
    InputError
        ``source: TOML syntax error: ...``, also for nesting deeper than the
        parser's recursion allows (arrays or tables thousands deep).
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise InputError(f"{source}: TOML syntax error: arrays or tables nested too deeply") from None


def load_scene(path: str | Path, mesh_dirs: tuple[str | Path, ...] = ()) -> Scene:
    """Read and validate a scene file (OBJ paths inside its folder, or `mesh_dirs`).

    Raises
    ------
    InputError
        One line naming the file, the section and key, and what was expected.
    """
    path = Path(path)
    return parse_scene(read_scene_document(path), str(path), path.parent, mesh_dirs)
