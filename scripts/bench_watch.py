"""How long ``phongref watch`` takes from a save to its summary line, at 512x512.

A copy of examples/toon is watched as ``phongref watch`` watches it (the
watchfiles events, one warm process); each file is saved again REPEATS
times with a small edit, and the time from the write to the printed line
is taken (the run's own line says how the time splits):

    .venv/bin/python -P scripts/bench_watch.py [REPEATS]

A fragment shader edit recompiles the program; a twin edit re-imports the
model file; a scene edit (a uniform's value) recompiles nothing.
"""

from __future__ import annotations

import queue
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from phongref.cpu_ref.scene_file import load_scene
from phongref.watch import Session, file_changes, watch

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "toon"


def main(repeats: int = 5) -> None:
    folder = Path(tempfile.mkdtemp(prefix="bench-watch-"))
    for name in ("toon.frag", "toon.py", "scene.toml"):
        shutil.copy(EXAMPLE / name, folder / name)
    lines: queue.Queue[tuple[float, str]] = queue.Queue()
    scene_path = folder / "scene.toml"
    session = Session(scene_path, lambda: load_scene(scene_path), folder / "out",
                      echo=lambda line: lines.put((time.perf_counter(), line)))
    stop = threading.Event()
    results: list[str] = []
    editor = threading.Thread(target=_edit, args=(folder, lines, stop, repeats, results), daemon=True)
    editor.start()
    # GL contexts are current in one thread: the watch loop runs in this one, as the command runs it.
    watch(session, file_changes(session, stop))
    editor.join()
    print("\n".join(results))
    shutil.rmtree(folder, ignore_errors=True)


def _edit(folder: Path, lines: queue.Queue, stop: threading.Event, repeats: int, results: list[str]) -> None:
    """Save each file REPEATS times, timing each save to the line it produces; then stop the watcher."""
    try:
        results.append("first run (context, compile, JIT): " + lines.get(timeout=120)[1])
        time.sleep(0.5)  # the watcher is started
        edits = {
            "toon.frag": lambda text, i: text.replace("void main()", f"// edit {i}\nvoid main()", 1),
            "toon.py": lambda text, i: text + f"\n# edit {i}\n",
            "scene.toml": lambda text, i: text.replace("u_softness = 0.1", f"u_softness = 0.1{i}"),
        }
        for name, edit in edits.items():
            original = (folder / name).read_text()
            latencies = []
            for i in range(1, repeats + 1):
                (folder / name).write_text(edit(original, i))
                saved = time.perf_counter()
                done, line = lines.get(timeout=60)
                latencies.append((done - saved) * 1e3)
                time.sleep(0.3)  # let the events of one save settle before the next
            results.append(f"{name:10s} save -> line: median {statistics.median(latencies):.0f} ms, "
                           f"max {max(latencies):.0f} ms over {repeats}; last: {line}")
            (folder / name).write_text(original)
            lines.get(timeout=60)
            time.sleep(0.3)
    finally:
        stop.set()

if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
