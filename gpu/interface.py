"""The interface between a program's stages, and between a program and its CPU twin.

Checked before anything is drawn, because a GL linker does not always refuse
a mismatch: Mesa 22.3 links a fragment shader whose inputs the vertex shader
never writes, and the frame is garbage.  The declarations are read from the
GLSL sources (every file of a stage, includes too), comments removed:

- ``[qualifiers] in|out TYPE NAME;`` at the start of a line (``layout(...)``,
  ``flat``, ``smooth``, ``noperspective``, ``centroid`` and ``INTERP``
  recognised; ``INTERP`` is the scene's qualifier; no qualifier is ``smooth``);
- ``uniform TYPE NAME[...];``.

Declarations inside ``#if`` blocks are read whether or not the block is
compiled: keep the interface outside them.

Rules:

1. every fragment input is a vertex output of the same type and qualifier;
2. the CPU twin's attributes are the vertex shader's inputs, and its varyings
   the vertex outputs, name for name, with the same component count and qualifier;
3. a uniform outside the renderer's set is declared by the twin with the same
   type (for a program without a twin, ``--frag`` over a built-in model, the
   GLSL declaration gives the type) and given by the scene (``[uniforms]``, ``-u``).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

from phongref.runtime.errors import InputError
from phongref.cpu_ref.programs import INTERPOLATION_QUALIFIERS, UNIFORM_TYPES, Program
from phongref.cpu_ref.scene import Scene

GLSL_SIZES = {"float": 1, "vec2": 2, "vec3": 3, "vec4": 4}
_QUALIFIERS = ("flat", "smooth", "noperspective", "centroid", "INTERP")
_DECLARATION = re.compile(
    r"^[ \t]*(?:layout\s*\([^)]*\)\s*)?(?P<qualifiers>(?:(?:" + "|".join(_QUALIFIERS) + r")\s+)*)"
    r"(?P<storage>in|out|uniform)\s+(?:(?:highp|mediump|lowp)\s+)?(?P<type>\w+)\s+(?P<name>\w+)\s*(?P<array>\[[^\]]*\])?\s*;",
    re.M)
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)


@dataclass(frozen=True)
class Declaration:
    """One interface variable as a stage's source declares it."""

    storage: str  # "in" | "out" | "uniform"
    qualifier: str  # "flat" | "smooth" | "noperspective" (in/out); "" for uniforms
    type: str
    name: str
    path: str  # the file and line that declare it
    line: int

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"

    def describe(self) -> str:
        return " ".join(p for p in (self.qualifier, self.type, self.name) if p)


def declarations(source, interpolation: str) -> list[Declaration]:
    """The in/out/uniform declarations of a stage (a gpu.programs.Source), with ``INTERP``
    read as the scene's qualifier for ``interpolation``."""
    found = []
    for file in source.files:
        for storage, words, type_, name, line in _file_declarations(file.text):
            qualifier = ""
            if storage != "uniform":
                qualifier = "smooth"
                for word in words:
                    if word in ("flat", "smooth", "noperspective"):
                        qualifier = word
                    elif word == "INTERP":
                        qualifier = INTERPOLATION_QUALIFIERS[interpolation]
            found.append(Declaration(storage, qualifier, type_, name, file.path, line))
    return found


@functools.lru_cache(maxsize=256)
def _file_declarations(text: str) -> tuple[tuple[str, tuple[str, ...], str, str, int], ...]:
    """(storage, qualifier words, type, name, line) of each declaration in one file's text.

    Parsed once per text: a program is checked on every frame it draws, and the
    parse (regular expressions over the whole file) would otherwise cost more
    than a small frame."""
    code = _COMMENT.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)  # keep line numbers
    return tuple((m["storage"], tuple(m["qualifiers"].split()), m["type"], m["name"],
                  code.count("\n", 0, m.start("storage")) + 1) for m in _DECLARATION.finditer(code))


def _by_name(decls: list[Declaration], storage: str) -> dict[str, Declaration]:
    out: dict[str, Declaration] = {}
    for d in decls:
        if d.storage == storage:
            out.setdefault(d.name, d)
    return out


def check_stages(vert, frag, interpolation: str) -> None:
    """Rule 1.

    Raises
    ------
    InputError
        ``frag:LINE: error: fragment input ... is not written by VERT ...``.
    """
    outputs = _by_name(declarations(vert, interpolation), "out")
    vpath = vert.files[0].path
    for name, d in _by_name(declarations(frag, interpolation), "in").items():
        written = outputs.get(name)
        if written is None:
            writes = ", ".join(o.describe() for o in outputs.values()) or "no varyings"
            raise InputError(f"{d.where}: error: fragment input {d.describe()} is not written by the vertex "
                             f"shader {vpath} (it writes {writes})")
        if (written.type, written.qualifier) != (d.type, d.qualifier):
            raise InputError(f"{d.where}: error: fragment input {d.describe()} does not match the vertex output "
                             f"{written.describe()} at {written.where}")


def check_twin(twin: type[Program], vert, interpolation: str) -> None:
    """Rule 2: the CPU twin declares the vertex shader's attributes and outputs.

    Raises
    ------
    InputError
        Naming the attribute or varying, the GLSL file and the twin's file.
    """
    where = twin.source or f"the built-in {twin.name} model (phongref.cpu_ref.programs.{twin.__name__})"
    vpath = vert.files[0].path
    decls = declarations(vert, interpolation)
    outputs = _by_name(decls, "out")
    inputs = _by_name(decls, "in")
    for name, d in inputs.items():
        if name not in twin.attributes:
            raise InputError(f"{d.where}: error: attribute {d.type} {name} is not among the CPU twin's attributes "
                             f"{', '.join(twin.attributes)} ({where})")
    for name in twin.attributes:
        if name not in inputs:
            raise InputError(f"{where}: error: the CPU twin reads attribute {name}, which the vertex shader "
                             f"{vpath} does not declare")
    declared = {v.name: v for v in twin.varyings}
    for name, d in outputs.items():
        v = declared.get(name)
        if v is None:
            raise InputError(f"{d.where}: error: varying {d.describe()} is not declared by the CPU twin {where} "
                             f"(it declares {', '.join(declared) or 'none'})")
        expected = (GLSL_SIZES.get(d.type), d.qualifier)
        if (v.size, v.qualifier(interpolation)) != expected:
            raise InputError(f"{d.where}: error: varying {d.describe()} differs from the CPU twin's "
                             f"Varying({v.name!r}, {v.size}, flat={v.flat}) in {where}")
    for name in declared:
        if name not in outputs:
            raise InputError(f"{where}: error: the CPU twin declares varying {name}, which the vertex shader "
                             f"{vpath} does not write")


def user_uniforms_declared(vert, frag, builtin: tuple[str, ...]) -> dict[str, str]:
    """``{name: GLSL type}`` of the uniforms the stages declare outside the renderer's set."""
    return {d.name: d.type for d in declarations(vert, "perspective") + declarations(frag, "perspective")
            if d.storage == "uniform" and d.name not in builtin}


def user_uniforms(vert, frag, twin: type[Program] | None, builtin: tuple[str, ...], scene: Scene) -> dict[str, str]:
    """Rule 3: the program's own uniforms, ``{name: GLSL type}``, each given by the scene.

    ``twin`` None: the program has no CPU twin of its own; the types are the GLSL ones.

    Raises
    ------
    InputError
        A uniform of a type the renderer cannot set, not declared by the twin
        or with another type, or not given by the scene; or a scene uniform
        that the program does not declare.
    """
    decls = {d.name: d for d in declarations(vert, "perspective") + declarations(frag, "perspective")
             if d.storage == "uniform" and d.name not in builtin}
    given = dict(scene.uniforms)
    where = twin.source if twin is not None and twin.source else None
    types = {}
    for name, d in decls.items():
        if d.type not in UNIFORM_TYPES:
            raise InputError(f"{d.where}: error: uniform {d.describe()}: the renderer sets user uniforms of "
                             f"type {', '.join(UNIFORM_TYPES)}")
        if where is not None:
            glsl = twin.uniforms.get(name)
            if glsl is None:
                raise InputError(f"{d.where}: error: uniform {d.describe()} is not declared by the CPU twin "
                                 f"{where} (add {name!r}: {d.type!r} to its uniforms)")
            if glsl != d.type:
                raise InputError(f"{d.where}: error: uniform {d.describe()} is {glsl} {name} in the CPU twin {where}")
        if name not in given:
            raise InputError(f"{d.where}: error: uniform {d.describe()} is not given; set it in the scene's "
                             f"[uniforms] or with -u {name}=VALUE")
        types[name] = d.type
    if where is not None:
        for name, glsl in twin.uniforms.items():
            if name not in decls:
                raise InputError(f"{where}: error: the CPU twin declares uniform {glsl} {name}, which neither "
                                 f"{vert.files[0].path} nor {frag.files[0].path} declares")
    for name in given:
        if name not in types:
            raise InputError(f"{scene.source}: uniform {name} is given but the program ({vert.files[0].path}, "
                             f"{frag.files[0].path}) does not declare it")
    return types
