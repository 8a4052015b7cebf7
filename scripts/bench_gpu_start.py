"""Wall time of a one-frame GPU command, against a bare moderngl script doing the same.

    .venv/bin/python -P scripts/bench_gpu_start.py [--repeat 9]

Fresh process each, median of ``--repeat`` runs, min-max: ``phongref render
--backend gpu`` of the seed's Phong scene (256x256, EXR), the API's
``render(scene, "gpu")`` alone, and a script that creates a headless EGL
context with moderngl, compiles a two-stage program, draws a triangle into an
RGBA32F target and reads it back.  Each line says whether the process
imported numba.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "tests" / "fixtures" / "vectors" / "seed_phong.toml"
REPORT = "import sys; print('numba' in sys.modules)"

API = f"""
import phongref
phongref.render(phongref.load_scene({str(SCENE)!r}), "gpu")
{REPORT}
"""

CLI = f"""
import sys
from phongref import cli
status = cli.main(["render", {str(SCENE)!r}, "--backend", "gpu", "-o", sys.argv[1]])
{REPORT}
"""

BARE = f"""
import moderngl, numpy as np
ctx = moderngl.create_context(standalone=True, backend="egl")
prog = ctx.program(vertex_shader="#version 330\\nin vec2 p; void main() {{ gl_Position = vec4(p, 0, 1); }}",
                   fragment_shader="#version 330\\nout vec4 c; void main() {{ c = vec4(1); }}")
vbo = ctx.buffer(np.array([-1, -1, 1, -1, 0, 1], "f4").tobytes())
vao = ctx.vertex_array(prog, [(vbo, "2f", "p")])
fbo = ctx.framebuffer([ctx.texture((256, 256), 4, dtype="f4")], ctx.depth_texture((256, 256)))
fbo.use(); fbo.clear(); vao.render()
frame = np.frombuffer(fbo.read(components=4, dtype="f4"), "f4")
{REPORT}
"""


def timed(code: str, out: Path) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-P", "-c", code, str(out)], check=True, capture_output=True, text=True)
    return time.perf_counter() - start, done.stdout.strip().splitlines()[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "frame.exr"
        print(f"fresh process each; wall seconds, median of {args.repeat} [min-max]; numba imported?")
        for label, code in (("phongref render --backend gpu", CLI), ('phongref.render(scene, "gpu")', API),
                            ("bare moderngl script", BARE)):
            runs = [timed(code, out) for _ in range(args.repeat)]
            seconds = [s for s, _ in runs]
            print(f"{label:32s} {statistics.median(seconds):5.2f} [{min(seconds):.2f}-{max(seconds):.2f}]  "
                  f"numba: {runs[-1][1]}", flush=True)


if __name__ == "__main__":
    main()
