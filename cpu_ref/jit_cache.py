"""Where numba keeps the CPU reference's compiled kernels, and a fallback when nothing is writable.

The kernels are compiled with ``cache=True``: the first process compiles
them (about 20 s) and writes the machine code to a cache folder, later
processes load it (well under a second).  numba looks for that folder, in
order, in ``NUMBA_CACHE_DIR``, in ``__pycache__`` next to the source, and in
the user's cache folder (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``),
taking the first it can write to; when it can write to none of them (a
package installed read-only, for a user whose home is read-only or missing)
it refuses to define the kernels at all: "cannot cache function ...: no
locator available".

:func:`ensure_cache_dir` runs when this module is imported, and the modules
that define kernels take numba from here (``from .jit_cache import numba``),
so it runs before any kernel is defined: if none of numba's folders is writable it points
``NUMBA_CACHE_DIR`` at a folder of this user's own under the temporary folder
(``$TMPDIR/phongref-numba-<uid>``, made private), so the reference still
renders and still caches across processes on that machine.  Set
``NUMBA_CACHE_DIR`` to keep the cache somewhere lasting, for example between
CI runs.  When not even the temporary folder can be written, phongref's
kernels are compiled in every process instead of cached (about 20 s per
process, nothing written); numba's other users are left as they are.

Only the kernels' modules import this one: the command line's ``--help``
loads neither numba nor this module, and creates no cache folder.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from pathlib import Path

ENV = "NUMBA_CACHE_DIR"
_HERE = Path(__file__).resolve().parent
_PACKAGE = __name__.rpartition(".")[0].rpartition(".")[0] or "phongref"  # phongref.cpu_ref.jit_cache -> phongref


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
    candidates = ([Path(configured)] if configured else []) + [_HERE / "__pycache__", user_cache_dir()]
    return next((c for c in candidates if writable(c)), None)


def _private_temp_dir() -> Path:
    """$TMPDIR/phongref-numba-<uid>, owned by this user and writable by nobody else (else a fresh one)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"phongref-numba-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
        if stat.S_ISDIR(info.st_mode) and info.st_uid == uid and not info.st_mode & 0o022 and writable(folder):
            return folder
    except OSError:
        pass
    # Someone else's folder, or a link: cached code is loaded and run, so never share it.
    return Path(tempfile.mkdtemp(prefix=f"phongref-numba-{uid}-"))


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


ensure_cache_dir()  # before numba is handed to the kernels' modules
import numba  # noqa: E402  (re-exported: the kernels' modules import it from here)
