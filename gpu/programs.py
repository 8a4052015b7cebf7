"""GLSL programs: loading, specialization, ``#include``, error mapping and caching.

Each shading model's program is the pair of files its CPU twin names
(:mod:`cpu_ref.programs`): package files in ``shaders/`` for the built-in
models, files next to a user model's ``.py``; either stage may be replaced
by a file of the user's own (``--vert`` / ``--frag``).  The interface
between the stages and with the twin is checked before compiling
(:mod:`gpu.interface`).

Interface of a program (built-in or user)
-----------------------------------------
GLSL 330 core.  A file starts with its ``#version`` line; the loader inserts
its ``#define``\\ s right after it, followed by ``#line`` so that compiler
messages keep the file's own line numbers.

Defines, set from the scene (this is the one documented list: the GLSL files,
:mod:`cpu_ref.programs` and the docs point here; the names are
``cpu_ref.scene.BUILTIN_DEFINES``, the values
``cpu_ref.programs.scene_defines``):

- ``NUM_LIGHTS``: the number of point lights, 0 or more (no arrays when 0).
- ``SPECULAR_BLINN``: defined when ``specular = "blinn"``: (N.H)^n instead of (R.V)^n.
- ``SPECULAR_NAIVE``: defined when ``specular_eval = "naive"``: the seed's pow(R.V, n)
  instead of exp(n log(1 - d)) with d = |R - V|^2 / 2.
- ``NO_SPECULAR``: defined when Ks is 0 in every channel of every model: the
  specular term (R or H, the power) is not evaluated.
- ``NO_DIFFUSE``: defined when Kd is 0 in every channel of every model: the
  diffuse term Kd (N.L) is not evaluated.
- ``AMBIENT_ONLY``: defined when the scene has no light, or both of the above:
  ``intensity`` is Ia Ka, without the per-light loop, V or N (phong.frag does
  not read ``v_normal``).

  These three change no value (each skipped term is 0).  A user shader gets
  them as well: ``intensity`` from ``lighting.glsl`` follows them, and the
  shader may test them to skip work of its own; one that ignores them computes
  the zero terms itself, with the same result.
- ``INTERP``: ``smooth`` for ``interpolation = "perspective"``, ``noperspective``
  for ``"screen"``; put it on the varyings: ``INTERP out vec3 v_normal;``.
- then the scene's ``[defines]`` and ``-D NAME[=VALUE]``, in that order (not the
  names above, which come from the scene).

``#include "file.glsl"`` is resolved by the loader, first next to the including
file, then in the folders of ``--include-dir`` / ``$PHONGREF_INCLUDE_PATH``,
then in ``shaders/``.  An include is read only from inside those folders (or
the folder of the user's own stage file, for files it includes from
subfolders): a name that leads elsewhere (``../../etc/passwd``, an absolute
path, a link out) is refused without being read, so no message ever quotes a
file from outside them.  Includes nest at most ``limits.MAX_INCLUDE_DEPTH``
deep, at most ``limits.MAX_INCLUDES`` per stage (repeats counted) and
``limits.MAX_EXPANDED_BYTES`` of text; a file that includes itself, directly
or not, is refused.  So a user shader can ``#include "lighting.glsl"``
and call ``vec3 intensity(vec3 P, vec3 N)``, the reflection model every
built-in program uses: I = Ia*Ka + sum_i Ip_i*(Kd*(N.L_i) + Ks*(R_i.V)^n) per
channel, returned as (R, G, B), not clamped; and ``vec3 interpolated_normal(vec3)``,
an interpolated normal made unit again (``vec3(0)`` where normals cancel).

Attributes (per polygon corner, object space, ``vec3``):

- ``in_position``: the vertex.
- ``in_normal``: the vertex normal; the polygon's Newell normal instead when the
  program reads ``in_face_center``.
- ``in_face_center``: the average of the polygon's vertices.

Uniforms:

- ``mat4 u_model`` (object -> world), ``mat3 u_normal_matrix`` (object normals ->
  world normals), ``mat4 u_view_projection`` (world -> clip); write
  ``gl_Position = u_view_projection * (u_model * vec4(in_position, 1.0))``, the
  order the CPU reference uses.
- ``vec3 u_eye``; ``vec3 u_light_position[NUM_LIGHTS]``, ``vec3 u_light_ip[NUM_LIGHTS]``
  (RGB); ``vec3 u_Ia, u_Ka, u_Kd, u_Ks`` (RGB), ``float u_n`` (declared by
  ``lighting.glsl``).  A scalar in the scene file arrives as the same value
  in R, G and B.

Varyings of the built-in programs, the names the CPU reference's programs use:
``vec3 v_intensity`` (Gouraud, flat: R, G, B), ``vec3 v_position`` and
``vec3 v_normal`` (Phong, world space).

Output: ``out vec4 frag_color = vec4(rgb, 1.0)``.  The renderer reads R, G and
B, all three compared with the CPU reference, and coverage from alpha
(> 0.5); alpha is compared too, against the CPU twin's, which is 1 (a twin
has no alpha output), so alpha must be 1.

A program may declare uniforms of its own (``float``, ``int``, ``bool``,
``vec2``..``vec4``), set from the scene's ``[uniforms]`` and ``-u``; one that
is not given is refused.  A program that reads an attribute not listed here,
or declares one of the renderer's uniforms with another type (``float u_Ka``
where the renderer sets a ``vec3``), is refused, as is a file that does not
compile or link: the error is one line,
``file:LINE: error: message: offending source line``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.resources
import re
import weakref
from dataclasses import dataclass
from importlib.resources.abc import Traversable
from pathlib import Path

import moderngl

from phongref.runtime import limits
from phongref.cpu_ref import programs as twins
from phongref.runtime.errors import InputError
from phongref.cpu_ref.programs import scene_defines
from phongref.cpu_ref.scene import BUILTIN_UNIFORMS, Scene

from . import interface

SHADER_PACKAGE = "phongref.shaders"
# The built-in models' files, as their CPU twins (cpu_ref.programs) name them.
PROGRAM_FILES = {name: (cls.vertex_shader, cls.fragment_shader) for name, cls in twins.PROGRAMS.items()}

ATTRIBUTES = ("in_position", "in_normal", "in_face_center")
UNIFORMS = BUILTIN_UNIFORMS  # the renderer's, set from the scene
# The GLSL type the renderer writes to each uniform, and its float components.
UNIFORM_TYPES = {
    "u_model": ("mat4", 16), "u_normal_matrix": ("mat3", 9), "u_view_projection": ("mat4", 16),
    "u_eye": ("vec3", 3), "u_light_position": ("vec3", 3), "u_light_ip": ("vec3", 3),
    "u_Ia": ("vec3", 3), "u_Ka": ("vec3", 3), "u_Kd": ("vec3", 3), "u_Ks": ("vec3", 3), "u_n": ("float", 1),
}  # fmt: skip

# Every file of a stage gets a block of line numbers of its own as well as a
# source-string number: file k's line l is compiled as line k * LINE_BLOCK + l
# of source string k.  Mesa 22.3 reports source string 0 for errors inside
# expressions (an undeclared name, a wrong call) even after ``#line l k``,
# with the right line; the block then still tells which file it was.
LINE_BLOCK = 100_000

_VERSION = re.compile(r"^\s*#\s*version\b")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*(//.*)?$')
# Mesa: "0:12(5): error: `y' undeclared"; also "preprocessor error: ...".
_LOG_LOCATION = re.compile(r"^(\d+):(\d+)\(\d+\): ((?:preprocessor )?error): (.*)$")


class LinkError(InputError):
    """Both stages compiled, the program did not link."""


@dataclass(frozen=True)
class ShaderFile:
    """One GLSL file as read.

    path : str                     shown in messages (the user's path, or the package file's)
    text : str
    directory : Traversable | None where its own includes are looked up first
    roots : tuple of Path          folders its includes may come from besides the include
                                   path and the package: the user stage file's folder
    """

    path: str
    text: str
    directory: Traversable | None = None
    packaged: bool = False  # shipped in shaders/
    roots: tuple[Path, ...] = ()

    @property
    def lines(self) -> list[str]:
        return self.text.splitlines()


@dataclass(frozen=True)
class Source:
    """A stage as compiled: the expanded text, and its files by source-string number.

    text : str
    files : tuple of ShaderFile   files[0] is the stage's own file, then its includes
    """

    text: str
    files: tuple[ShaderFile, ...]

    def locate(self, number: int, line: int) -> tuple[ShaderFile, int]:
        """The file and its own line for a compiler's (source string, line).

        The line block names the file even where the compiler reports the
        wrong string number (see LINE_BLOCK); the two agree otherwise.
        """
        block, line = divmod(line, LINE_BLOCK)
        return self.files[block if block < len(self.files) else 0], line


@dataclass(frozen=True)
class GpuProgram:
    """A linked program and what the renderer needs to feed it.

    program : moderngl.Program
    vert, frag : Source
    attributes : tuple of str   the active attributes, in ATTRIBUTES order
    uniforms : frozenset of str the active uniforms the renderer sets
    user_uniforms : {name: GLSL type}  the active uniforms of the program's own, set from the scene
    """

    program: moderngl.Program
    vert: Source
    frag: Source
    attributes: tuple[str, ...]
    uniforms: frozenset[str]
    user_uniforms: dict[str, str] = dataclasses.field(default_factory=dict)


# Compiled programs per context, keyed by the expanded texts (which hold the
# defines and every file's contents); a context's entries go with it.
_PROGRAMS: weakref.WeakKeyDictionary[moderngl.Context, dict[tuple[str, str], GpuProgram]] = (
    weakref.WeakKeyDictionary()
)


@functools.lru_cache(maxsize=None)
def package_file(name: str) -> ShaderFile:
    """A shader shipped in ``shaders/``, by file name (read once per process)."""
    directory = importlib.resources.files(SHADER_PACKAGE)
    if not (directory / name).is_file():
        raise InputError(f"{SHADER_PACKAGE}/{name}: no such built-in shader")
    return dataclasses.replace(_read(directory / name, directory), packaged=True)


def user_file(path: str | Path) -> ShaderFile:
    """A shader file given by the user; its includes are looked up next to it first."""
    path = Path(path)
    return _read(path, path.parent, (path.parent,))


def _read(resource: Traversable, directory: Traversable, roots: tuple[Path, ...] = ()) -> ShaderFile:
    """A shader file as text: a regular file of at most limits.MAX_FILE_BYTES["shader file"], UTF-8."""
    try:
        if isinstance(resource, Path):
            data = limits.read_user_file(resource, "shader file")
        else:  # a package file inside an archive: ours, small
            data = resource.read_bytes()
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"{resource}: cannot read shader file: {reason}") from None
    return ShaderFile(str(resource), text, directory, roots=roots)


def expand(file: ShaderFile, defines: tuple[tuple[str, str], ...]) -> Source:
    """Insert the defines after ``#version`` and resolve ``#include``\\ s, with ``#line``\\ s.

    Raises
    ------
    InputError
        No ``#version`` line, ``#version`` in an included file, an include that
        cannot be found, or one that includes itself.
    """
    lines = file.lines
    version = next((i for i, line in enumerate(lines) if _VERSION.match(line)), None)
    if version is None:
        raise InputError(f"{file.path}:1: error: no #version line; shaders start with #version 330 core")
    files = [file]
    out = lines[: version + 1]
    out += [f"#define {name} {value}" for name, value in defines]
    out.append(f"#line {version + 2} 0")
    out += _with_includes(file, 0, lines, version + 1, files, (file.path,), _include_places())
    return Source("\n".join(out) + "\n", tuple(files))


def _include_places() -> tuple[Traversable, ...]:
    """Where includes are looked up after the including file's folder: the include path, then the package."""
    return (*limits.env_folders(limits.INCLUDE_PATH_ENV), importlib.resources.files(SHADER_PACKAGE))


def _with_includes(file: ShaderFile, number: int, lines: list[str], start: int,
                   files: list[ShaderFile], chain: tuple[str, ...], places: tuple[Traversable, ...]) -> list[str]:
    """Lines ``start..`` of a file (source string ``number``) with their includes expanded.

    ``chain``: the files including this one, outermost first; ``places``: where
    includes are looked up after the including file's folder.
    """
    if len(lines) >= LINE_BLOCK:
        raise InputError(f"{file.path}: error: longer than {LINE_BLOCK - 1} lines")
    out = []
    for i in range(start, len(lines)):
        match = _INCLUDE.match(lines[i])
        if match is None:
            if number and _VERSION.match(lines[i]):
                raise InputError(f"{file.path}:{i + 1}: error: #version in an included file")
            out.append(lines[i])
            continue
        at = f"{file.path}:{i + 1}: error: #include \"{match.group(1)}\""
        if len(chain) > limits.MAX_INCLUDE_DEPTH:
            raise InputError(f"{at}: includes nest more than {limits.MAX_INCLUDE_DEPTH} deep")
        included = _find_include(match.group(1), file, i + 1, places)
        if included.path in chain:
            raise InputError(f"{at} includes itself")
        files.append(included)
        _check_expansion(files, at)
        k = len(files) - 1
        out.append(f"#line {k * LINE_BLOCK + 1} {k}")
        out += _with_includes(included, k, included.lines, 0, files, (*chain, included.path), places)
        out.append(f"#line {number * LINE_BLOCK + i + 2} {number}")
    return out


def _check_expansion(files: list[ShaderFile], at: str) -> None:
    """Refuse a stage past MAX_INCLUDES included files or MAX_EXPANDED_BYTES of text (repeats counted)."""
    if len(files) - 1 > limits.MAX_INCLUDES:
        raise InputError(f"{at}: more than {limits.MAX_INCLUDES} #includes in one stage (repeats counted)")
    size = sum(len(f.text) for f in files)
    if size > limits.MAX_EXPANDED_BYTES:
        raise InputError(f"{at}: the stage expands to more than {limits.MAX_EXPANDED_BYTES // limits.MiB} MiB "
                         f"of text")


def _find_include(name: str, parent: ShaderFile, line: int, places: tuple[Traversable, ...]) -> ShaderFile:
    """An included file: next to the including file, then in the include path, then in the package.

    Only a file inside one of those folders (or the parent's roots) is read;
    the check is made on the path, links followed, before anything is opened.
    """
    places = tuple(p for p in (parent.directory, *places) if p is not None)
    allowed = (*parent.roots, *places)
    outside = False
    for place in places:
        candidate = place / name
        if isinstance(candidate, Path) and not limits.inside(candidate, [a for a in allowed if isinstance(a, Path)]):
            outside = True
            continue
        if candidate.is_file():
            return _read(candidate, place, parent.roots)
    looked = ", ".join(str(p) for p in places)
    if outside:
        raise InputError(f"{parent.path}:{line}: error: #include \"{name}\" leads outside the folders includes are "
                         f"read from ({looked}); name its folder with --include-dir or ${limits.INCLUDE_PATH_ENV}")
    raise InputError(f"{parent.path}:{line}: error: cannot find #include \"{name}\" (looked in {looked})")


def compile_program(ctx: moderngl.Context, vert: ShaderFile, frag: ShaderFile,
                    defines: tuple[tuple[str, str], ...]) -> GpuProgram:
    """Expand, compile and link a vertex/fragment pair, or return it from the cache.

    Raises
    ------
    InputError
        A compile or link error, mapped to the file and line it comes from; or
        an attribute or uniform outside the documented interface.
    """
    vs, fs = _expand_stage(vert, defines), _expand_stage(frag, defines)
    cache = _PROGRAMS.setdefault(ctx, {})
    key = (vs.text, fs.text)
    if key not in cache:
        try:
            program = ctx.program(vertex_shader=vs.text, fragment_shader=fs.text)
        except moderngl.Error as error:
            raise compile_error(str(error), vs, fs) from None
        cache[key] = _checked(program, vs, fs, interface.user_uniforms_declared(vs, fs, UNIFORMS))
    return cache[key]


def _expand_stage(file: ShaderFile, defines: tuple[tuple[str, str], ...]) -> Source:
    """Package files (which cannot change while running) are expanded once per defines;
    user files, and so their includes, are read again every time."""
    return _expand_package(file, defines) if file.packaged else expand(file, defines)


@functools.lru_cache(maxsize=256)
def _expand_package(file: ShaderFile, defines: tuple[tuple[str, str], ...]) -> Source:
    return expand(file, defines)


def stage_files(scene: Scene, vert: str | Path | None = None,
                frag: str | Path | None = None) -> tuple[ShaderFile, ShaderFile]:
    """The vertex and fragment files for a scene: its shading model's pair, or user files.

    A model's files are those its CPU twin names (cpu_ref.programs): for a user
    model, next to its .py file first, then in ``shaders/``.
    """
    cls = twins.program_class(scene.shading.model)
    vs = user_file(vert) if vert is not None else model_file(cls, "vertex_shader", "vert")
    fs = user_file(frag) if frag is not None else model_file(cls, "fragment_shader", "frag")
    return vs, fs


def model_file(cls: type, attribute: str, suffix: str) -> ShaderFile:
    """A shading model's stage file: ``cls.<attribute>``, by default ``<module>.<suffix>`` next to it."""
    name = getattr(cls, attribute)
    if not cls.source:  # a built-in model: a package file
        return package_file(name)
    here = Path(cls.source).parent
    name = name if name is not None else f"{Path(cls.source).stem}.{suffix}"
    if (here / name).is_file():
        return user_file(here / name)
    if (importlib.resources.files(SHADER_PACKAGE) / name).is_file():
        return package_file(name)
    raise InputError(f"{cls.source}: {cls.__name__}.{attribute}: {name} is neither next to it ({here}) "
                     f"nor a built-in shader")


def program_for(ctx: moderngl.Context, scene: Scene, vert: str | Path | None = None,
                frag: str | Path | None = None) -> GpuProgram:
    """The program for a scene: its shading model's pair, or user files for either stage.

    Raises
    ------
    InputError
        As compile_program; or, before compiling, more lights than the program takes
        (:func:`check_light_count`) or an interface mismatch (:func:`check_interface`).
    """
    check_light_count(ctx, scene, vert, frag)
    vs, fs = stage_files(scene, vert, frag)
    defines = scene_defines(scene)
    try:
        check_interface(scene, _expand_stage(vs, defines), _expand_stage(fs, defines), vert is None and frag is None)
    except InputError as mismatch:
        try:
            compile_program(ctx, vs, fs, defines)  # a compile error, if any, is the first thing to fix
        except LinkError:
            raise mismatch from None  # the interface's message names both sides' lines
        raise
    return compile_program(ctx, vs, fs, defines)


def check_interface(scene: Scene, vs: Source, fs: Source, own_stages: bool = True) -> dict[str, str]:
    """The rules of :mod:`gpu.interface` for a scene's program; returns its own uniforms' types.

    ``own_stages`` False (``--vert``/``--frag`` replace a stage): the program is
    no longer the model's twin; its stages still have to match each other, and
    its own uniforms' types are the GLSL ones.
    """
    cls = twins.program_class(scene.shading.model)
    interface.check_stages(vs, fs, scene.shading.interpolation)
    if own_stages:
        interface.check_twin(cls, vs, scene.shading.interpolation)
    return interface.user_uniforms(vs, fs, cls if own_stages else None, UNIFORMS, scene)


# The per-stage limits on default-block uniforms, in float components.  Mesa
# counts a vec3 as 3 and a mat3 as 9 (measured on llvmpipe: the built-in Phong
# program links with 2728 lights, 6 components each plus the 16 of u_eye, u_Ia,
# u_Ka, u_Kd, u_Ks and u_n, exactly 16384, and fails at 2729).
STAGE_LIMITS = {"vertex": "GL_MAX_VERTEX_UNIFORM_COMPONENTS", "fragment": "GL_MAX_FRAGMENT_UNIFORM_COMPONENTS"}
_BLOCK_COMMENT = re.compile(r"/\*.*?\*/", re.S)
_LINE_COMMENT = re.compile(r"//[^\n]*")
_UNIFORM = re.compile(r"\buniform\s+\w+\s+(\w+)\s*(\[[^\]]*\])?")


@dataclass(frozen=True)
class UniformBudget:
    """A stage's default-block uniform components: ``fixed + per_light * lights`` of ``limit``."""

    stage: str  # "vertex" | "fragment"
    fixed: int  # components of the uniforms that are not per light
    per_light: int  # components per light (the arrays sized NUM_LIGHTS)
    limit: int  # GL_MAX_<STAGE>_UNIFORM_COMPONENTS

    @property
    def max_lights(self) -> int | None:
        """The most lights that fit (None: the stage has no per-light uniforms)."""
        return None if not self.per_light else max(0, (self.limit - self.fixed) // self.per_light)


@functools.lru_cache(maxsize=256)
def uniform_budget(text: str, stage: str, limit: int) -> UniformBudget:
    """Count the interface uniforms an expanded stage declares (comments removed);
    the per-light arrays apart.  Declared but unused uniforms count too, so the
    count may refuse a few lights the compiler would have taken, never the reverse.
    Counted once per text (the light count is checked on every frame drawn)."""
    code = _LINE_COMMENT.sub("", _BLOCK_COMMENT.sub("", text))
    fixed = per_light = 0
    for name, array in dict(_UNIFORM.findall(code)).items():  # a name declared twice counts once
        components = UNIFORM_TYPES.get(name, ("", 4))[1]
        if array:
            per_light += components
        else:
            fixed += components
    return UniformBudget(stage, fixed, per_light, limit)


def uniform_budgets(ctx: moderngl.Context, scene: Scene, vert: str | Path | None = None,
                    frag: str | Path | None = None) -> tuple[UniformBudget, UniformBudget]:
    """The vertex and fragment stages' uniform budgets for a scene's program, from the context's limits."""
    defines = scene_defines(scene)
    info = ctx.info
    return tuple(uniform_budget(_expand_stage(f, defines).text, stage, int(info[STAGE_LIMITS[stage]]))
                 for f, stage in zip(stage_files(scene, vert, frag), ("vertex", "fragment")))


def max_lights(ctx: moderngl.Context, scene: Scene, vert: str | Path | None = None,
               frag: str | Path | None = None) -> tuple[int | None, UniformBudget | None]:
    """The most lights the scene's program takes on this context, and the stage that limits it
    (None, None: no stage has per-light uniforms)."""
    limited = [b for b in uniform_budgets(ctx, scene, vert, frag) if b.max_lights is not None]
    if not limited:
        return None, None
    budget = min(limited, key=lambda b: b.max_lights)
    return budget.max_lights, budget


def check_light_count(ctx: moderngl.Context, scene: Scene, vert: str | Path | None = None,
                      frag: str | Path | None = None) -> None:
    """Refuse, before compiling, a scene with more lights than its program takes.

    Raises
    ------
    InputError
        One line naming the scene, its light count and the limit.
    """
    lights = len(scene.lights.points)
    limit, budget = max_lights(ctx, scene, vert, frag)
    if limit is not None and lights > limit:
        raise InputError(
            f"{scene.source}: {lights} lights, more than the {limit} the {twins.model_label(scene.shading.model)} program takes here "
            f"({STAGE_LIMITS[budget.stage]} = {budget.limit}: {budget.per_light} per light, "
            f"{budget.fixed} for the other uniforms)")


def shader_digest(scene: Scene, vert: str | Path | None = None, frag: str | Path | None = None) -> str:
    """SHA-256 (hex) of the two stages' sources as compiled for a scene: the expanded
    texts, which hold the defines and every included file (the files are read again).

    Raises
    ------
    InputError
        As for expand: a file that cannot be read or expanded.
    """
    defines = scene_defines(scene)
    vs, fs = (_expand_stage(f, defines).text for f in stage_files(scene, vert, frag))
    return hashlib.sha256(b"vertex\0" + vs.encode("utf-8") + b"\0fragment\0" + fs.encode("utf-8")).hexdigest()


def compile_error(log: str, vert: Source, frag: Source) -> InputError:
    """One line from moderngl's compile or link failure: ``file:LINE: error: message: source line``.

    moderngl's log names the stage (a title line underlined with ``===``),
    then gives the compiler's messages; the first error is reported.
    """
    stages = {"vertex_shader": vert, "fragment_shader": frag}
    stage = None
    lines = [text.strip() for text in log.splitlines()]
    for text, underline in zip(lines, lines[1:] + [""]):
        if underline.startswith("===") and text in stages:
            stage = stages[text]
        match = _LOG_LOCATION.match(text)
        if match and stage is not None:
            number, line, kind, message = match.groups()
            file, line = stage.locate(int(number), int(line))
            quoted = file.lines[line - 1].strip() if 0 < line <= len(file.lines) else ""
            return InputError(f"{file.path}:{line}: {kind}: {message}" + (f": {quoted}" if quoted else ""))
    both = f"{vert.files[0].path}, {frag.files[0].path}"
    if "Linker failed" in log:
        detail = next((t for t in lines if "error" in t.lower() and "failed" not in t), "link failed")
        return LinkError(f"{both}: link error: {detail.removeprefix('error: ')}")
    return InputError(f"{both}: error: {' '.join(t for t in lines if t and not t.startswith('==='))}")


def _checked(program: moderngl.Program, vert: Source, frag: Source, own: dict[str, str]) -> GpuProgram:
    """Wrap a linked program, refusing members outside the documented interface
    (the renderer's uniforms and the program's own, ``own``: {name: GLSL type})."""
    members = {name: program[name] for name in program}
    attributes = {n for n, m in members.items() if isinstance(m, moderngl.Attribute)}
    uniforms = {n for n, m in members.items() if isinstance(m, moderngl.Uniform)}
    user = {n: t for n, t in own.items() if n in uniforms}
    uniforms -= set(user)
    unknown_attributes, unknown_uniforms = sorted(attributes - set(ATTRIBUTES)), sorted(uniforms - set(UNIFORMS))
    if unknown_attributes or unknown_uniforms:
        program.release()
        where = f"{vert.files[0].path}, {frag.files[0].path}: error:"
        if unknown_attributes:
            raise InputError(f"{where} unknown attribute {unknown_attributes[0]}; "
                             f"the renderer provides {', '.join(ATTRIBUTES)}")
        raise InputError(f"{where} unknown uniform {unknown_uniforms[0]}; the renderer sets {', '.join(UNIFORMS)}")
    for name in sorted(uniforms):
        glsl, components = UNIFORM_TYPES[name]
        declared = members[name].dimension
        if declared != components:
            program.release()
            raise InputError(f"{vert.files[0].path}, {frag.files[0].path}: error: uniform {name} has "
                             f"{declared} component{'s' if declared != 1 else ''}; the renderer sets {glsl} {name}"
                             + (" (R, G, B)" if name in ("u_light_ip", "u_Ia", "u_Ka", "u_Kd", "u_Ks") else ""))
    return GpuProgram(program, vert, frag, tuple(a for a in ATTRIBUTES if a in attributes), frozenset(uniforms),
                      user)
