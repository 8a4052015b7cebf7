"""Headless OpenGL 3.3 core contexts for the GPU renderers: EGL or OSMesa.

Both backends end in Mesa's llvmpipe on a machine without a GPU. EGL comes
through glcontext (moderngl's context library); OSMesa through ctypes on
libOSMesa.so.8. moderngl drives either through a *loader*: an object with
``load_opengl_function(name) -> int`` (the function's address, 0 when absent),
``release()``, and ``__enter__()`` / ``__exit__(*exc)``, which moderngl calls
for ``with ctx:``.

Which context GL calls reach
----------------------------
moderngl objects call whatever context is current on the thread. EGL and
OSMesa share Mesa's dispatch (libglapi), so making one current silently
retargets the other's calls, and EGL skips ``eglMakeCurrent`` for a context it
still believes current. The loaders here therefore:

* make their context current on creation, so ``create_context()`` returns a
  context that is ready to use;
* make it current, for real, on every ``with ctx:`` (EGL unbinds, then binds);
* leave it current on leaving ``with ctx:``.

With one context in the process nothing more is needed. Code that may run
while the other backend also has a context wraps its GL work in ``with ctx:``;
``get_context()`` makes the context it returns current.

``ctx.extra`` holds the backend name ("egl" or "osmesa"); leave it alone.
"""

from __future__ import annotations

import ctypes
import os
import re
import weakref
from dataclasses import dataclass

import glcontext
import moderngl

from phongref.runtime.errors import InputError

BACKENDS = ("egl", "osmesa")
BACKEND_CHOICES = ("auto", *BACKENDS)
LABELS = {"egl": "EGL", "osmesa": "OSMesa"}

BACKEND_ENV = "PHONGREF_GL"
OSMESA_LIBRARY_ENV = "PHONGREF_OSMESA_LIBRARY"
OSMESA_LIBRARY = "libOSMesa.so.8"

GL_REQUIRE = 330  # OpenGL 3.3, core profile

# Mesa's include/GL/osmesa.h.
OSMESA_RGBA = 0x1908  # = GL_RGBA
OSMESA_FORMAT = 0x22
OSMESA_DEPTH_BITS = 0x30
OSMESA_PROFILE = 0x33
OSMESA_CORE_PROFILE = 0x34
OSMESA_CONTEXT_MAJOR_VERSION = 0x36
OSMESA_CONTEXT_MINOR_VERSION = 0x37
GL_UNSIGNED_BYTE = 0x1401

# OSMesa needs a colour buffer to make a context current; the renderers draw
# into framebuffer objects, so 1x1 RGBA8 is enough.
OSMESA_BUFFER_SIZE = (1, 1)


@dataclass(frozen=True)
class KnownFailure:
    """A context-creation failure seen in the field, with its cause and fix.

    ``message`` is an example of the library's error text and ``pattern`` the
    regular expression that recognizes it.
    """

    backend: str
    message: str
    pattern: str
    cause: str
    fix: str

    def error(self, raw: str) -> InputError:
        """The one-line InputError for this failure, quoting the library's text."""
        return InputError(f"{LABELS[self.backend]}: {_one_line(raw)}: {self.cause}; {self.fix}")


NO_LIBEGL = KnownFailure(
    backend="egl",
    message="libEGL.so.1 not loaded",
    pattern=r" not loaded$",
    cause="libEGL or libGL (glvnd) is not installed, or GLCONTEXT_LINUX_LIBEGL/GLCONTEXT_LINUX_LIBGL "
    "names a missing file",
    fix="install libegl1 libgl1 libegl-mesa0 (apt-get install libegl1 libgl1 libegl-mesa0) "
    "or use --gl osmesa",
)
NO_EGL_DEVICE = KnownFailure(
    backend="egl",
    message="requested device index 0, but found 0 devices",
    pattern=r"found 0 devices",
    cause="libEGL found no EGL vendor for the driver (no JSON file in /usr/share/glvnd/egl_vendor.d, "
    "or __EGL_VENDOR_LIBRARY_FILENAMES names a missing file)",
    fix="install libegl-mesa0 or set __EGL_VENDOR_LIBRARY_FILENAMES="
    "/usr/share/glvnd/egl_vendor.d/50_mesa.json, or use --gl osmesa",
)
BAD_EGL_DEVICE_INDEX = KnownFailure(
    backend="egl",
    message="requested device index 1, but found 1 devices",
    pattern=r"requested device index \d+, but found [1-9]\d* devices",
    cause="GLCONTEXT_DEVICE_INDEX selects an EGL device that does not exist "
    "(Mesa without a GPU exposes one device, llvmpipe)",
    fix="unset GLCONTEXT_DEVICE_INDEX or set it below the device count",
)
EGL_NOT_INITIALIZED = KnownFailure(
    backend="egl",
    message="eglInitialize failed (0x3001)",
    pattern=r"eglInitialize failed \(0x3001\)",
    cause="EGL_NOT_INITIALIZED: no usable display in this container (Mesa could not load its DRI "
    "driver, swrast_dri.so, or cannot open the GPU's device node)",
    fix="install libegl-mesa0 libgl1-mesa-dri (and check LIBGL_DRIVERS_PATH) or use --gl osmesa",
)
X11_CHOSEN = KnownFailure(
    backend="egl",
    message="(standalone) XOpenDisplay: cannot open display",
    pattern=r"XOpenDisplay: cannot open display",
    cause="the X11/GLX backend was chosen instead of EGL, and there is no X display",
    fix="create the context with backend='egl' (--gl egl), not moderngl's default, or use --gl osmesa",
)
NO_OSMESA = KnownFailure(
    backend="osmesa",
    message=f"{OSMESA_LIBRARY} not found",
    pattern=r" not found$",
    cause=f"libosmesa6 is not installed, or {OSMESA_LIBRARY_ENV} names a missing file",
    fix="install libosmesa6 (apt-get install libosmesa6) or use --gl egl",
)
OSMESA_NO_CORE = KnownFailure(
    backend="osmesa",
    message="OSMesaCreateContextAttribs failed",
    pattern=r"OSMesaCreateContextAttribs",
    cause="this libOSMesa cannot make an OpenGL 3.3 core profile context (too old, or built "
    "without a gallium driver such as llvmpipe)",
    fix="install Mesa's libosmesa6 (Debian 12: Mesa 22.3) or use --gl egl",
)

KNOWN_FAILURES = (
    NO_LIBEGL,
    NO_EGL_DEVICE,
    BAD_EGL_DEVICE_INDEX,
    EGL_NOT_INITIALIZED,
    X11_CHOSEN,
    NO_OSMESA,
    OSMESA_NO_CORE,
)

# One context per backend, and one for "auto", created on first use.
_CONTEXTS: dict[str, moderngl.Context] = {}
# The loader behind each context made here, for gl_function.
_LOADERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


# Mesa's software gallium drivers, in the libgl1-mesa-dri package: GALLIUM_DRIVER picks one.
GALLIUM_DRIVERS = ("llvmpipe", "softpipe")


def select_gallium_driver(name: str) -> None:
    """Have Mesa load the gallium driver ``name`` (sets GALLIUM_DRIVER).

    Mesa reads the variable when it loads its driver, with the process's first
    context, so this must run before any context is made here.
    """
    if name not in GALLIUM_DRIVERS:
        raise ValueError(f"unknown gallium driver {name!r}; use one of {GALLIUM_DRIVERS}")
    if _CONTEXTS:
        raise RuntimeError("select_gallium_driver: a GL context exists already; Mesa has loaded its driver")
    os.environ["GALLIUM_DRIVER"] = name


def resolve_backend(backend: str | None) -> str:
    """Check a backend name; None reads PHONGREF_GL, which defaults to "auto".

    Returns
    -------
    str
        "auto", "egl" or "osmesa".
    """
    if backend is None:
        backend = os.environ.get(BACKEND_ENV) or "auto"
        if backend not in BACKEND_CHOICES:
            raise InputError(
                f"{BACKEND_ENV}={backend!r} is not a GL backend; set it to auto, egl or osmesa, or unset it"
            )
    if backend not in BACKEND_CHOICES:
        raise InputError(f"unknown GL backend {backend!r}; use auto, egl or osmesa")
    return backend


def create_context(backend: str | None = "auto") -> moderngl.Context:
    """Create a new OpenGL 3.3+ core context and make it current.

    Parameters
    ----------
    backend : "egl", "osmesa", "auto" or None
        "auto" tries EGL, then OSMesa; None reads PHONGREF_GL.

    Raises
    ------
    InputError
        No context could be made; the message gives the cause and the fix.
    """
    name = resolve_backend(backend)
    if name == "auto":
        return _first_working(_create)
    return _create(name)


def get_context(backend: str | None = None) -> moderngl.Context:
    """The process's context for ``backend``, created on first use and made current.

    Parameters
    ----------
    backend : "egl", "osmesa", "auto" or None
        As for create_context; None reads PHONGREF_GL. "auto" shares the
        context of the backend it settles on.
    """
    name = resolve_backend(backend)
    if name not in _CONTEXTS:
        _CONTEXTS[name] = _first_working(get_context) if name == "auto" else _create(name)
    ctx = _CONTEXTS[name]
    ctx.__enter__()  # our loaders leave the context current: no __exit__ needed
    return ctx


def context_info(ctx: moderngl.Context) -> dict:
    """Backend, driver strings and the limits the renderers depend on.

    Returns
    -------
    dict
        backend, GL_RENDERER, GL_VERSION, GL_VENDOR, subpixel_bits,
        max_renderbuffer_size, max_texture_size, max_vertex_uniform_components,
        max_fragment_uniform_components, and max_lights: the most lights each
        built-in shading model's program takes (gpu.programs.max_lights).
    """
    with ctx:
        info = ctx.info
    return {
        "backend": ctx.extra,
        "GL_RENDERER": info["GL_RENDERER"],
        "GL_VERSION": info["GL_VERSION"],
        "GL_VENDOR": info["GL_VENDOR"],
        "subpixel_bits": info["GL_SUBPIXEL_BITS"],
        "max_renderbuffer_size": info["GL_MAX_RENDERBUFFER_SIZE"],
        "max_texture_size": info["GL_MAX_TEXTURE_SIZE"],
        "max_vertex_uniform_components": info["GL_MAX_VERTEX_UNIFORM_COMPONENTS"],
        "max_fragment_uniform_components": info["GL_MAX_FRAGMENT_UNIFORM_COMPONENTS"],
        "max_lights": _max_lights(ctx),
    }


def _max_lights(ctx: moderngl.Context) -> dict[str, int | None]:
    """The most lights each built-in shading model's program takes on this context."""
    from phongref.cpu_ref.scene import Scene, Shading

    from .programs import PROGRAM_FILES, max_lights

    return {model: max_lights(ctx, Scene(shading=Shading(model=model)))[0] for model in PROGRAM_FILES}


def doctor(catalogue: bool | None = None) -> tuple[list[str], bool]:
    """Report for ``phongref doctor``: which backends work, and the known failures.

    Parameters
    ----------
    catalogue : bool or None
        List the known failures with their causes and fixes; None (the
        default): only when some backend fails.

    Returns
    -------
    lines : list of str
        Human-readable report, one item per line.
    ok : bool
        True when at least one backend works.
    """
    lines = ["OpenGL backends (OpenGL 3.3 core profile required):"]
    ok, failed = False, False
    for name in BACKENDS:
        try:
            info = context_info(get_context(name))
        except InputError as error:
            lines.append(f"  {name}: FAILED: {error}")
            failed = True
            continue
        ok = True
        lines.append(
            f"  {name}: ok: {info['GL_RENDERER']}; OpenGL {info['GL_VERSION']}; "
            f"sub-pixel bits {info['subpixel_bits']}; max renderbuffer {info['max_renderbuffer_size']}; "
            f"uniform components vertex {info['max_vertex_uniform_components']}, "
            f"fragment {info['max_fragment_uniform_components']}; max lights "
            + ", ".join(f"{model} {n}" for model, n in info["max_lights"].items())
        )
    setting = os.environ.get(BACKEND_ENV)
    try:
        default = f"{resolve_backend(None)} ({BACKEND_ENV}={setting!r})" if setting else f"auto ({BACKEND_ENV} unset)"
    except InputError as error:
        default = str(error)
    lines.append(f"  default backend: {default}")
    if failed if catalogue is None else catalogue:
        lines.append("Known failures (message: cause; fix):")
        lines += [f"  {LABELS[f.backend]} {f.message!r}: {f.cause}; {f.fix}" for f in KNOWN_FAILURES]
    return lines, ok


def translate_error(backend: str, error: Exception) -> InputError:
    """Turn a context library's exception into a one-line InputError with cause and fix."""
    raw = str(error)
    for failure in KNOWN_FAILURES:
        if failure.backend == backend and re.search(failure.pattern, raw):
            return failure.error(raw)
    other = "osmesa" if backend == "egl" else "egl"
    return InputError(
        f"{LABELS[backend]}: {_one_line(raw)}: unrecognized failure; "
        f"run `phongref doctor` for the known causes and fixes, or use --gl {other}"
    )


def _first_working(make) -> moderngl.Context:
    """``make("egl")``, or ``make("osmesa")`` when EGL fails."""
    try:
        return make("egl")
    except InputError as egl_error:
        try:
            return make("osmesa")
        except InputError as osmesa_error:
            raise InputError(f"no OpenGL backend works: {egl_error} -- {osmesa_error}") from osmesa_error


def _create(name: str) -> moderngl.Context:
    """A context on one backend, current, with ``extra`` set to the backend name."""
    try:
        loader = _EglLoader() if name == "egl" else _OSMesaLoader(_osmesa_library_path())
    except InputError:
        raise
    except Exception as error:  # glcontext raises bare Exception
        raise translate_error(name, error) from error
    try:
        ctx = moderngl.create_context(standalone=True, context=loader, require=GL_REQUIRE)
    except Exception as error:
        loader.release()
        raise translate_error(name, error) from error
    ctx.extra = name
    _LOADERS[ctx] = loader
    return ctx


def gl_function(ctx: moderngl.Context, name: str, restype, *argtypes):
    """A raw OpenGL entry point of a context made here, for what moderngl does not offer.

    Raises
    ------
    InputError
        The driver does not provide the function.
    """
    address = _LOADERS[ctx].load_opengl_function(name)
    if not address:
        raise InputError(f"{ctx.extra}: the OpenGL driver has no {name}")
    return ctypes.CFUNCTYPE(restype, *argtypes)(address)


class _EglLoader:
    """glcontext's EGL context, made current for real on every enter.

    This is the context ``moderngl.create_context(standalone=True,
    backend="egl")`` makes (same glcontext call, so GLCONTEXT_DEVICE_INDEX and
    GLCONTEXT_LINUX_LIBEGL still apply); only enter and exit differ.
    """

    def __init__(self):
        self._egl = glcontext.get_backend_by_name("egl")(mode="standalone", glversion=GL_REQUIRE)

    def load_opengl_function(self, name: str) -> int:
        return self._egl.load_opengl_function(name)

    def __enter__(self):
        # EGL ignores binding a context it thinks is current, though an OSMesa
        # context may own the dispatch since; unbinding first forces the bind.
        self._egl.__exit__()
        self._egl.__enter__()

    def __exit__(self, *exc):
        pass  # stay current (see the module docstring)

    def release(self):
        self._egl.release()


class _OSMesaLoader:
    """An OSMesa 3.3 core context through ctypes, with its colour buffer."""

    def __init__(self, library_path: str):
        self._lib = _open_osmesa(library_path)
        attribs = (ctypes.c_int * 11)(
            OSMESA_FORMAT, OSMESA_RGBA,
            OSMESA_DEPTH_BITS, 24,
            OSMESA_PROFILE, OSMESA_CORE_PROFILE,
            OSMESA_CONTEXT_MAJOR_VERSION, GL_REQUIRE // 100,
            OSMESA_CONTEXT_MINOR_VERSION, GL_REQUIRE // 10 % 10,
            0,
        )  # fmt: skip
        self._handle = self._lib.OSMesaCreateContextAttribs(attribs, None)
        if not self._handle:
            raise OSMESA_NO_CORE.error(f"OSMesaCreateContextAttribs failed in {library_path}")
        width, height = OSMESA_BUFFER_SIZE
        # Kept for the context's lifetime: OSMesa renders into it.
        self._buffer = (ctypes.c_ubyte * (4 * width * height))()
        if not self._make_current():
            self.release()
            raise translate_error("osmesa", RuntimeError("OSMesaMakeCurrent failed"))

    def _make_current(self) -> bool:
        width, height = OSMESA_BUFFER_SIZE
        return bool(self._lib.OSMesaMakeCurrent(self._handle, self._buffer, GL_UNSIGNED_BYTE, width, height))

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def __enter__(self):
        if not self._make_current():
            raise RuntimeError("OSMesaMakeCurrent failed")

    def __exit__(self, *exc):
        pass  # stay current (see the module docstring)

    def release(self):
        if not self._handle:
            return
        if self._lib.OSMesaGetCurrentContext() == self._handle:
            self._lib.OSMesaMakeCurrent(None, None, 0, 0, 0)
        self._lib.OSMesaDestroyContext(self._handle)
        self._handle = None


def _osmesa_library_path() -> str:
    return os.environ.get(OSMESA_LIBRARY_ENV) or OSMESA_LIBRARY


def _open_osmesa(path: str) -> ctypes.CDLL:
    """libOSMesa with the signatures of the functions used here."""
    try:
        lib = ctypes.CDLL(path)
    except OSError as error:
        raise NO_OSMESA.error(f"{path} not found") from error
    try:
        create = lib.OSMesaCreateContextAttribs
    except AttributeError as error:
        raise OSMESA_NO_CORE.error(f"OSMesaCreateContextAttribs missing from {path}") from error
    create.restype = ctypes.c_void_p
    create.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
    lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
    lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
    lib.OSMesaGetCurrentContext.restype = ctypes.c_void_p
    lib.OSMesaGetCurrentContext.argtypes = []
    lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
    lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
    lib.OSMesaDestroyContext.restype = None
    lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
    return lib


def _one_line(text: str) -> str:
    return " ".join(text.split())
