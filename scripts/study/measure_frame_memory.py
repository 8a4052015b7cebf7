"""Peak memory of one frame per pixel, the figure behind runtime.limits.FRAME_BYTES_PER_PIXEL.

Each size and backend runs in a fresh process: the peak resident set
(ru_maxrss) after one warm-up frame at 64x64 (JIT, GL context) and after one
frame at the size; their difference over the pixel count is the per-pixel peak.

    .venv/bin/python -P scripts study measure_frame_memory [SIZE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys
import phongref
backend, size = sys.argv[1], int(sys.argv[2])
scene = phongref.load_scene({})
phongref.render(scene, backend, size=(64, 64))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
phongref.render(scene, backend, size=(size, size))
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"backend": backend, "size": size, "bytes_per_pixel": (after - before) / size ** 2}))
"""


def main(sizes: list[int]) -> None:
    for backend in ("cpu", "gpu"):
        for size in sizes:
            out = subprocess.run([sys.executable, "-P", "-c", CHILD, backend, str(size)], capture_output=True,
                                 text=True, check=True, env={**os.environ, "PHONGREF_THREADS": "2"})
            row = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"{row['backend']} {size}x{size}: {row['bytes_per_pixel']:.1f} bytes per pixel")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", nargs="*", type=int, metavar="SIZE", help="image sides (default 1024 2048)")
    main(parser.parse_args().sizes or [1024, 2048])
