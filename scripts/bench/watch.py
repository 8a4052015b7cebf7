"""How long ``phongref watch`` takes from a save to its summary line, at 512x512.

A copy of examples/toon is watched as ``phongref watch`` watches it (the
watchfiles events, one warm process); each file is saved again REPEATS
times with a small edit, the three files in turn, round after round, and the
time from the write to the printed line is taken, median [min-max] (the
run's own line says how the time splits):

    .venv/bin/python -P scripts bench watch [REPEATS] [--json FILE]

A fragment shader edit recompiles the program; a twin edit re-imports the
model file; a scene edit (a uniform's value) recompiles nothing.
"""

from __future__ import annotations

import queue
import shutil
import tempfile
import threading
import time
from pathlib import Path

from bench import harness
from phongref.cpu_ref.scene_file import load_scene
from phongref.watch import Session, file_changes, watch

EXAMPLE = harness.SCRIPTS.parent / "examples" / "toon"
EDITS = {
    "toon.frag": lambda text, i: text.replace("void main()", f"// edit {i}\nvoid main()", 1),
    "toon.py": lambda text, i: text + f"\n# edit {i}\n",
    "scene.toml": lambda text, i: text.replace("u_softness = 0.1", f"u_softness = 0.1{i}"),
}


def main() -> None:
    parser = harness.parser(__doc__)
    parser.add_argument("repeats", nargs="?", type=int, default=5, help="saves of each file (default 5)")
    args = parser.parse_args()
    report = harness.Report("watch", args, harness.gl_renderer())
    repeats = args.repeats
    folder = Path(tempfile.mkdtemp(prefix="bench-watch-"))
    for name in ("toon.frag", "toon.py", "scene.toml"):
        shutil.copy(EXAMPLE / name, folder / name)
    lines: queue.Queue[tuple[float, str]] = queue.Queue()
    scene_path = folder / "scene.toml"
    session = Session(scene_path, lambda: load_scene(scene_path), folder / "out",
                      echo=lambda line: lines.put((time.perf_counter(), line)))
    stop = threading.Event()
    results: dict[str, tuple[harness.Timing, str]] = {}  # per file: its latencies and its last line
    first: list[str] = []
    editor = threading.Thread(target=_edit, args=(folder, lines, stop, repeats, first, results), daemon=True)
    editor.start()
    # GL contexts are current in one thread: the watch loop runs in this one, as the command runs it.
    watch(session, file_changes(session, stop))
    editor.join()
    print(f"first run (context, compile, JIT): {first[0]}")
    report.section("save -> line (seconds)", repeats=repeats, first_run=first[0])
    for name, (latency, line) in results.items():
        print(f"{name:10s} save -> line: median {latency.median * 1e3:.0f} ms [{latency.min * 1e3:.0f}-"
              f"{latency.max * 1e3:.0f}] over {repeats}; last: {line}")
        report.row(file=name, latency=latency, last=line)
    shutil.rmtree(folder, ignore_errors=True)
    report.write()


def _edit(folder: Path, lines: queue.Queue, stop: threading.Event, repeats: int, first: list[str],
          results: dict[str, tuple[harness.Timing, str]]) -> None:
    """Save each file REPEATS times, the files in turn, timing each save to the line it produces
    (the line's own time, taken as it is printed); then put the files back and stop the watcher."""
    try:
        first.append(lines.get(timeout=120)[1])
        time.sleep(0.5)  # the watcher is started
        originals = {name: (folder / name).read_text() for name in EDITS}
        latencies = {name: harness.Timing(name) for name in EDITS}
        for i in range(1, repeats + 1):
            for name, edit in EDITS.items():
                (folder / name).write_text(edit(originals[name], i))
                saved = time.perf_counter()
                done, line = lines.get(timeout=60)
                latencies[name].add(done - saved)
                results[name] = (latencies[name], line)
                time.sleep(0.3)  # let the events of one save settle before the next
        for name, original in originals.items():
            (folder / name).write_text(original)
            lines.get(timeout=60)
            time.sleep(0.3)
    finally:
        stop.set()


if __name__ == "__main__":
    main()
