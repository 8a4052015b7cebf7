"""Compile the CPU reference's kernels into ``cpu_ref/jit-cache/``, the cache a wheel ships.

    .venv/bin/python -P scripts/build/build_jit_cache.py [--size 48]

Run before building a wheel (``scripts/test-wheel`` does): the package's
first process then loads these kernels instead of compiling them
(:func:`phongref.runtime.jit_cache.seed_cache`).  A fresh process with an
empty ``NUMBA_CACHE_DIR`` renders the agreement suite's scenes on the CPU as
``phongref check`` and ``phongref render`` do, with every shading model,
both interpolations, both precisions and the seed's polygon fill and
incremental evaluation, so that every kernel specialization those reach is
compiled; numba's files for the kernels are then copied here, replacing what
was.  The entries fit this numba version, these sources and CPUs like this
machine's (numba keys them by CPU name and features); elsewhere they are
ignored and the kernels compiled as without them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "cpu_ref" / "jit-cache"

WORKLOAD = """
import sys, tempfile
from pathlib import Path
from phongref import api
from phongref.cpu_ref import pipeline
from phongref.runtime import jit_cache
from phongref.seed.suite import write_suite
from phongref.validate import cases

size = int(sys.argv[1])
variants = [dict(precision=p) for p in ("float64", "float32")]
variants += [dict(primitive="polygons"), dict(evaluation="incremental")]
with tempfile.TemporaryDirectory() as folder:
    for path in write_suite(Path(folder), size=size):
        scene = api.load_scene(path)
        for variant in variants:
            options = pipeline.CpuOptions(subpixel_bits=8, **variant)
            cases.render_cpu(pipeline.prepare(scene), options)  # what check's workers run
            api.render(scene, "cpu", **variant)  # what render and the API run
print(jit_cache.kernel_cache_path())
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=48, help="image size of the scenes rendered (pixels square)")
    args = parser.parse_args()
    shutil.rmtree(SHIPPED, ignore_errors=True)  # not seeded from an earlier build
    with tempfile.TemporaryDirectory(prefix="phongref-jit-build-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-P", "-c", WORKLOAD, str(args.size)], env=env, check=True,
                              stdout=subprocess.PIPE, text=True)
        compiled = Path(done.stdout.strip().splitlines()[-1])
        files = sorted(p for p in compiled.iterdir() if p.suffix in (".nbi", ".nbc"))
        SHIPPED.mkdir()
        for path in files:
            shutil.copyfile(path, SHIPPED / path.name)
    size = sum(p.stat().st_size for p in SHIPPED.iterdir())
    kernels = sum(p.suffix == ".nbi" for p in files)
    print(f"{kernels} kernels, {len(files) - kernels} compiled specializations, {size / 1e6:.1f} MB "
          f"in {SHIPPED.relative_to(ROOT)} ({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
