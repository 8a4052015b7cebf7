"""numba for the CPU reference's kernels: imported on first use, with a cache folder it can write.

The kernels' modules take numba from here (``from .jit_cache import numba``)
and define their kernels with ``@numba.njit(...)`` as usual; :data:`numba`
is a stand-in (:class:`LazyNumba`) that imports numba only when a kernel is
first called or something else of numba's is first used.  A frame on the GPU
uses none of them, so ``phongref render --backend gpu`` and the API's GPU
renders never load numba and llvmlite (about 0.25 s of imports).  When numba
loads (:func:`load`), the kernels defined so far become numba dispatchers,
the modules' names for them and for numba are pointed at the real objects
(so that a kernel calling another, or ``numba.prange``, compiles as
always), and kernels defined afterwards are dispatchers from the start.

The kernels are compiled with ``cache=True``: the first process compiles
them (about 15 s) and writes the machine code to a cache folder, later
processes load it (well under a second).  numba looks for that folder, in
order, in ``NUMBA_CACHE_DIR``, in ``__pycache__`` next to the source, and in
the user's cache folder (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``),
taking the first it can write to; when it can write to none of them (a
package installed read-only, for a user whose home is read-only or missing)
it refuses to define the kernels at all: "cannot cache function ...: no
locator available".

:func:`ensure_cache_dir` runs before numba is imported, so before any
kernel is a dispatcher: if none of numba's folders is writable it points
``NUMBA_CACHE_DIR`` at a folder of this user's own under the temporary folder
(``$TMPDIR/phongref-numba-<uid>``, made private), so the reference still
renders and still caches across processes on that machine.  Set
``NUMBA_CACHE_DIR`` to keep the cache somewhere lasting, for example between
CI runs.  When not even the temporary folder can be written, phongref's
kernels are compiled in every process instead of cached (about 15 s per
process, nothing written); numba's other users are left as they are.

A package may also ship compiled kernels (:data:`SHIPPED`, filled by
``scripts/build/build_jit_cache.py`` before a wheel is built): :func:`seed_cache`
copies those numba's folder lacks into it before any kernel is a
dispatcher, so the first process of a fresh environment loads them instead
of compiling.  numba (0.68 and later) keys an entry by the source's contents
(a hash), the function's bytecode, its argument types, the numba version and
the CPU (name and features), never by the source's path, so entries made in
a build folder load from an installation anywhere; an entry that does not
fit (other sources, another numba, another CPU) is ignored by numba and the
kernel is compiled and cached as without one.

While the main thread compiles, SIGTERM and SIGINT wait for the compile to
end (:func:`signals.hold_signals`): numba's compiler is not safe against
an exception raised inside it.

The command line's ``--help`` loads neither numba nor this module, and
creates no cache folder.
"""

from __future__ import annotations

import functools
import os
import shutil
import stat
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

ENV = "NUMBA_CACHE_DIR"
# The CPU reference's modules, whose kernels numba caches: the cpu_ref folder beside this one
# (installed, phongref/cpu_ref beside phongref/runtime; in a checkout, the top-level folders).
KERNELS = Path(__file__).resolve().parent.parent / "cpu_ref"
# Compiled kernels shipped with the package: numba's index (.nbi) and data (.nbc) files of the
# kernels in cpu_ref's modules, as numba wrote them (scripts/build/build_jit_cache.py).
SHIPPED = KERNELS / "jit-cache"
_PACKAGE = __name__.rpartition(".")[0].rpartition(".")[0] or "phongref"  # phongref.runtime.jit_cache -> phongref


def writable(folder: str | Path) -> bool:
    """Whether a cache can be written there: created if missing, then a file made in it (numba's own test)."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def user_cache_dir() -> Path:
    """numba's user-wide cache folder (its AppDirs rule on Linux: $XDG_CACHE_HOME or ~/.cache, then numba)."""
    if sys.platform.startswith("linux"):
        return Path(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")) / "numba"
    from numba.misc.appdirs import AppDirs

    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def numba_cache_dir() -> Path | None:
    """The folder numba will use for this package's kernels, None when it has none."""
    configured = os.environ.get(ENV)
    candidates = ([Path(configured)] if configured else []) + [KERNELS / "__pycache__", user_cache_dir()]
    return next((c for c in candidates if writable(c)), None)


def own_temp_folder(name: str) -> Path | None:
    """$TMPDIR/<name>-<uid>, made if missing, when it is this user's own folder, writable by
    nobody else and writable by us; else None (someone else's folder, or a link)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"{name}-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
        if stat.S_ISDIR(info.st_mode) and info.st_uid == uid and not info.st_mode & 0o022 and writable(folder):
            return folder
    except OSError:
        pass
    return None


def _private_temp_dir() -> Path:
    """$TMPDIR/phongref-numba-<uid>, owned by this user and writable by nobody else (else a fresh one)."""
    # Someone else's folder, or a link: cached code is loaded and run, so never share it.
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return own_temp_folder("phongref-numba") or Path(tempfile.mkdtemp(prefix=f"phongref-numba-{uid}-"))


def ensure_cache_dir() -> Path | None:
    """The folder numba caches in, setting NUMBA_CACHE_DIR to a private temporary one when numba has none;
    None when nothing at all can be written (phongref's kernels then run uncached)."""
    found = numba_cache_dir()
    if found is not None:
        return found
    try:
        folder = _private_temp_dir()
    except OSError:  # no usable temporary folder either (tempfile raises FileNotFoundError)
        run_uncached()
        return None
    os.environ[ENV] = str(folder)
    if "numba" in sys.modules:  # numba read its configuration when it was imported
        from numba.core import config

        config.CACHE_DIR = str(folder)
    return folder


def run_uncached() -> None:
    """Have numba compile this package's ``cache=True`` kernels without caching them.

    numba refuses to define a caching kernel it has nowhere to cache; its
    dispatcher turns caching on as the kernel is defined
    (``Dispatcher.enable_caching``), so that step is skipped for kernels of
    this package, and kept for everyone else's.
    """
    from numba.core.dispatcher import Dispatcher

    original = Dispatcher.enable_caching
    if getattr(original, "phongref_uncached", False):
        return

    def enable_caching(self) -> None:
        if not self.py_func.__module__.startswith(_PACKAGE + "."):
            original(self)

    enable_caching.phongref_uncached = True
    Dispatcher.enable_caching = enable_caching


def kernel_cache_path(source: Path = KERNELS / "__init__.py") -> Path | None:
    """The folder numba caches the kernels of the module ``source`` in (None: none), found as numba
    finds it: the first of its cache locators that accepts the file.  Every locator places a
    module's entries by the module's folder alone, so the folder of cpu_ref's ``__init__.py``
    serves all the kernels' modules in it."""
    from numba.core import config
    from numba.core.caching import CacheImpl

    if config.CACHE_LOCATOR_CLASSES:  # the user's own locators: leave their folders alone
        return None
    for locator_class in CacheImpl._locator_classes:  # numba's own order of preference
        locator = locator_class.from_function(kernel_cache_path, str(source))
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


def seed_cache(shipped: Path = SHIPPED, target: Path | None = None) -> int:
    """Copy the shipped kernels whose index ``target`` (default :func:`kernel_cache_path`) lacks
    into it; the number of kernels copied.

    A kernel's data files are copied before its index, each under a temporary name renamed into
    place, so a process reading the folder meanwhile finds either no entry or a whole one.  An
    index already there is left as it is: numba keeps it fresh itself.  A folder that cannot be
    written gets nothing (the kernels are compiled, as without a shipped cache).
    """
    if not shipped.is_dir():
        return 0
    target = kernel_cache_path() if target is None else target
    if target is None:
        return 0
    copied = 0
    for index in sorted(shipped.glob("*.nbi")):
        if (target / index.name).exists():
            continue
        base = index.name[: -len(".nbi")]
        try:
            for source in [*sorted(shipped.glob(f"{base}.*.nbc")), index]:
                _copy_atomically(source, target / source.name)
        except OSError:
            return copied
        copied += 1
    return copied


def _copy_atomically(source: Path, dest: Path) -> None:
    temporary = dest.with_name(f"{dest.name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(source, temporary)
        os.replace(temporary, dest)
    finally:
        temporary.unlink(missing_ok=True)


class LazyKernel:
    """A kernel defined before numba is loaded: the first call (or any of numba's attributes
    asked of it) loads numba (:func:`load`), which makes its dispatcher."""

    def __init__(self, py_func: Callable, options: dict[str, Any]) -> None:
        functools.update_wrapper(self, py_func)
        self.py_func, self.options = py_func, options
        self.dispatcher = None

    def __call__(self, *args, **kwargs):
        load()
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name: str):  # only what the instance lacks: the dispatcher's API
        load()
        return getattr(self.dispatcher, name)


class LazyNumba:
    """numba as the kernels' modules see it: ``njit`` without signatures records the kernel
    (:class:`LazyKernel`) and anything else loads numba and is numba's own."""

    def njit(self, *args, **options):
        if _loaded is not None:
            return _loaded.njit(*args, **options)
        if len(args) == 1 and callable(args[0]) and not options:  # @numba.njit without parentheses
            return self._record(args[0], {})
        if args:  # signatures given: numba compiles at once, so it loads now
            return load().njit(*args, **options)
        return lambda py_func: self._record(py_func, options)

    @staticmethod
    def _record(py_func: Callable, options: dict[str, Any]) -> LazyKernel:
        with _LOCK:
            if _loaded is not None:
                return _loaded.njit(**options)(py_func)
            kernel = LazyKernel(py_func, options)
            _PENDING.append(kernel)
            return kernel

    def __getattr__(self, name: str):
        return getattr(load(), name)


_LOCK = threading.RLock()
_PENDING: list[LazyKernel] = []
_loaded = None  # the numba module, once loaded


def load():
    """Import numba (its cache folder settled and the shipped kernels copied first), turn the
    kernels defined so far into dispatchers and point their modules at them; numba."""
    global _loaded, numba
    with _LOCK:
        if _loaded is not None:
            return _loaded
        ensure_cache_dir()
        import numba as real

        seed_cache()  # before any kernel is a dispatcher: numba reads an index when it is made
        _hold_stop_signals_while_compiling()
        for kernel in _PENDING:
            kernel.dispatcher = real.njit(**kernel.options)(kernel.py_func)
        for module in {sys.modules[k.py_func.__module__] for k in _PENDING if k.py_func.__module__ in sys.modules}:
            names = vars(module)
            for name, value in list(names.items()):
                if isinstance(value, LazyKernel) and value.dispatcher is not None:
                    names[name] = value.dispatcher
                elif isinstance(value, LazyNumba):
                    names[name] = real
        _PENDING.clear()
        _loaded = numba = real
        return real


def _hold_stop_signals_while_compiling() -> None:
    """Have SIGTERM and SIGINT wait while the main thread holds numba's compiler lock
    (:func:`signals.hold_signals`): numba's compiler and llvmlite are not safe against an
    exception raised anywhere inside them.  A compile takes seconds at most."""
    from numba.core import event

    from . import signals

    class HoldStopSignals(event.Listener):
        def on_start(self, _):  # before the lock is taken
            signals.hold_signals()

        def on_end(self, _):  # after it is given back: may raise a held signal's exception
            signals.release_signals()

    event.register("numba:compiler_lock", HoldStopSignals())


numba: Any = LazyNumba()  # the kernels' modules import this name; the real module once loaded
