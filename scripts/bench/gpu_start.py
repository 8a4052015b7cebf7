"""Wall time of a one-frame GPU command, against a bare moderngl script doing the same.

    .venv/bin/python -P scripts bench gpu_start [--repeat 9] [--json FILE]

Fresh process each, median of ``--repeat`` runs, min-max, the three taken in
turn (after one untimed run each: the files they read are then in the
page cache, as for a user's second command): ``phongref render
--backend gpu`` of the seed's Phong scene (256x256, EXR), the API's
``render(scene, "gpu")`` alone, and a script that creates a headless EGL
context with moderngl, compiles a two-stage program, draws a triangle into an
RGBA32F target and reads it back.  Each line says whether the process
imported numba.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from bench import harness

ROOT = harness.SCRIPTS.parent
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


def run(code: str, out: Path) -> str:
    """Run the code in a fresh process; the last line it printed (whether numba was imported)."""
    done = subprocess.run([sys.executable, "-P", "-c", code, str(out)], check=True, capture_output=True, text=True)
    return done.stdout.strip().splitlines()[-1]


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    report = harness.Report("gpu_start", args, harness.gl_renderer())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "frame.exr"
        print(f"fresh process each; wall seconds, median [min-max] of {args.repeat}, in turn; numba imported?")
        labels = ("phongref render --backend gpu", 'phongref.render(scene, "gpu")', "bare moderngl script")
        said: dict[str, str] = {}
        candidates = [harness.Candidate(label, lambda label=label, code=code: said.update({label: run(code, out)}))
                      for label, code in zip(labels, (CLI, API, BARE))]
        report.section("one-frame GPU commands, fresh process each (seconds)")
        for timing in harness.interleaved(candidates, args.repeat):
            print(f"{timing.label:32s} {timing.cell(scale=1, digits=2):>18s}  numba: {said[timing.label]}", flush=True)
            report.row(command=timing.label, seconds=timing, numba=said[timing.label] == "True")
    report.write()


if __name__ == "__main__":
    main()
