"""Temporary files and staging folders that a killed run cannot leave mistaken for results.

Every temporary that phongref makes beside a result is hidden and named after
its target, the process that made it and a random token::

    .<target>.tmp-<pid>-<token>[<suffix>]     e.g. .seed.phong.perspective.phong.64x64.exr.tmp-4242-k3j9x0aa.exr

Results are looked up by their exact names, so a temporary is never read as
one.  A run that ends normally or by SIGINT or SIGTERM removes its own
temporaries (``finally`` blocks; :func:`.signals.stop_signals_raise` turns SIGTERM into
an exception so that they run).  SIGKILL leaves them behind: :func:`remove_stale`,
called by the next run that writes into the same folder, removes those whose
process is gone (or that are older than :data:`STALE_AGE_S`, for a process
id reused since, or a folder shared between machines).
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import time
from pathlib import Path

# A temporary older than this is stale even if a process with its id runs: ids are reused.
STALE_AGE_S = 24 * 3600

_PATTERN = re.compile(r"^\.(?P<target>.+)\.tmp-(?P<pid>\d+)-[a-z0-9]{8}(\.[A-Za-z0-9]+)?$")
# mkdtemp's names from earlier versions (no process id): stale by age alone.
_LEGACY = re.compile(r"^\.demos-[A-Za-z0-9_]{8}$")


def temporary_name(target: str, suffix: str = "") -> str:
    """A hidden name for a temporary of ``target``, carrying this process's id."""
    token = "".join(secrets.choice("abcdefghijklmnopqrstuvwxyz0123456789") for _ in range(8))
    return f".{target}.tmp-{os.getpid()}-{token}{suffix}"


def is_temporary(name: str) -> bool:
    """Whether a file or folder name follows the temporary naming scheme."""
    return bool(_PATTERN.match(name) or _LEGACY.match(name))


def is_stale(path: Path, now: float | None = None) -> bool:
    """A temporary whose process is gone, or older than STALE_AGE_S."""
    match = _PATTERN.match(path.name)
    if match is None and not _LEGACY.match(path.name):
        return False
    try:
        age = (time.time() if now is None else now) - path.lstat().st_mtime
    except OSError:
        return False
    if age > STALE_AGE_S:
        return True
    return match is not None and not _alive(int(match["pid"]))


def remove_stale(folder: Path) -> list[Path]:
    """Remove the stale temporaries directly in ``folder``; returns what was removed."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for path in entries:
        if is_stale(path):
            with contextlib.suppress(OSError):
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink()
                removed.append(path)
    return removed


def make_staging(parent: Path, target: str) -> Path:
    """A new hidden staging folder in ``parent`` for ``target``, named by the scheme."""
    while True:
        path = Path(parent) / temporary_name(target)
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True
