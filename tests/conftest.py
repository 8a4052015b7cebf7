"""Fixtures shared by the test modules."""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

import pytest

from phongref.gpu.context import get_context
from phongref.runtime import limits

# pytester for every module that runs pytest on a suite of its own (the plugin, the fixtures):
# declared here, not in the modules, so that a module run alone has it too.
pytest_plugins = ["pytester"]

# A test whose frames together need more than this (a 1045x1045 frame at
# limits.FRAME_BYTES_PER_PIXEL) is memory-heavy: it holds the memory lock
# below while it runs.  The suite's other frames are at most 1024x1024 (245 MiB
# each, tests/test_cpu_reference.py), most of them 512x512 or smaller.
HEAVY_FRAME_BYTES = 256 * limits.MiB

# One lock for every pytest process of this user on the machine (the xdist
# workers of one run, and runs side by side), so that two memory-heavy tests
# never run at once.  flock is released when its holder exits, however it ends.
MEMORY_LOCK = Path(tempfile.gettempdir()) / f"phongref-tests-{os.getuid()}-memory.lock"


@pytest.fixture(scope="session")
def gl_context():
    """The process's OpenGL context (EGL, else OSMesa), current."""
    return get_context()


@pytest.fixture
def frame_memory(monkeypatch):
    """Reserve the memory a test's frames need: call ``frame_memory(width, height, frames=1)``.

    The memory available, as :func:`phongref.runtime.limits.available_memory`
    reports it to :func:`~phongref.runtime.limits.check_frame_memory` (the
    check ``render`` and ``check`` make before allocating a frame), is set to
    what ``frames`` frames of that size need, so the test neither fails nor
    passes by how much memory the machine happens to have free.  When that is
    more than `HEAVY_FRAME_BYTES`, the call also waits for `MEMORY_LOCK` and
    holds it until the test ends.  Returns the bytes reserved.
    """
    held = []

    def reserve(width: int, height: int, frames: int = 1) -> int:
        need = limits.frame_bytes(width, height) * frames
        if need > HEAVY_FRAME_BYTES and not held:
            lock = open(MEMORY_LOCK, "a")
            held.append(lock)
            fcntl.flock(lock, fcntl.LOCK_EX)
        monkeypatch.setattr(limits, "available_memory", lambda: need)
        return need

    yield reserve
    for lock in held:
        lock.close()  # releases the flock
