"""Keep freed frame-sized memory in the process instead of returning it to the OS.

Each frame allocates a few arrays of H x W (the image, coverage, depth; the
GPU path's readback buffers likewise).  glibc serves blocks above its mmap
threshold (128 KiB, raised dynamically only after a larger block is freed)
with fresh pages, so every frame pays page faults for them: at 1024x1024 the
CPU reference's Phong frame measured 20 ms this way against 11 ms once the
memory is reused.  Entry points that render many frames (the command line,
the benchmarks) call :func:`reuse_freed_memory` once; it changes two glibc
malloc settings for the process and does nothing on other C libraries.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20  # glibc's largest: blocks up to this size come from the heap
TRIM_THRESHOLD = 1 << 30  # and freed heap memory is kept up to this much


def reuse_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds; returns whether the C library took them."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
