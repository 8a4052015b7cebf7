"""``phongref check`` over many scenes: total time and peak memory, with --jobs 1 and --jobs 2.

    .venv/bin/python scripts/bench_check.py [--count 200] [--size 512] [--jobs 1 2] [--seed 1]
                                            [--cluster local:2 ...]

Writes ``--count`` varied scenes (scripts/soak.py's generator, every image
``--size`` pixels square) into a temporary folder and runs ``phongref check``
on them once per ``--jobs`` value, as a user would (a subprocess, with
``--report`` so that the failure images and the page are written too).
While it runs, the resident memory (VmRSS) of the check process and of each
of its workers is sampled every 50 ms: printed are the wall time, the peak of
the main process, of the largest worker and of all of them together.  With
``--cluster`` the same scenes run on each Dask cluster given too (``local:N``
starts one of N worker processes inside the check, counted as its workers).
"""

from __future__ import annotations

import argparse
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))  # the soak script's scene generator
from soak import random_scene_doc  # noqa: E402

from phongref.seed.suite import to_toml  # noqa: E402


def tree_rss_kb(pid: int) -> dict[int, int]:
    """VmRSS in kB of a process and its descendants, by pid (those that ended meanwhile are left out)."""
    found, todo = {}, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as status:
                found[p] = next((int(line.split()[1]) for line in status if line.startswith("VmRSS:")), 0)
            for task in Path(f"/proc/{p}/task").iterdir():  # children of every thread (a nanny's, too)
                with open(task / "children") as children:
                    todo.extend(int(c) for c in children.read().split())
        except (OSError, ValueError):
            continue
    return found


def run_check(paths: list[Path], where: list[str], report: Path) -> tuple[float, float, float, float, int]:
    """(seconds, main peak MB, largest worker peak MB, summed peak MB, exit status) of one check run
    with the options ``where`` (``--jobs N`` or ``--cluster ADDRESS``)."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-P", "-m", "phongref.cli", "check", *map(str, paths),
                             *where, "--report", str(report)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    main_peak = worker_peak = total_peak = 0
    while proc.poll() is None:
        rss = tree_rss_kb(proc.pid)
        main_peak = max(main_peak, rss.get(proc.pid, 0))
        worker_peak = max([worker_peak] + [v for p, v in rss.items() if p != proc.pid])
        total_peak = max(total_peak, sum(rss.values()))
        time.sleep(0.05)
    elapsed = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        sys.exit(f"check failed: {proc.stderr.read()}")
    return elapsed, main_peak / 1024, worker_peak / 1024, total_peak / 1024, proc.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cluster", nargs="+", default=[], metavar="ADDRESS")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i in range(args.count):
            doc = random_scene_doc(rng)
            doc["image"] = {"width": args.size, "height": args.size}
            path = Path(tmp) / f"scene{i:04d}.toml"
            path.write_text(to_toml(doc))
            paths.append(path)
        print(f"{args.count} scenes at {args.size}x{args.size}")
        print(f"{'workers':>18} {'seconds':>8} {'main MB':>8} {'worker MB':>10} {'all MB':>7}  exit")
        runs = [["--jobs", str(jobs)] for jobs in args.jobs] + [["--cluster", a] for a in args.cluster]
        for k, where in enumerate(runs):
            seconds, main_mb, worker_mb, total_mb, code = run_check(paths, where, Path(tmp) / f"report{k}")
            print(f"{' '.join(where):>18} {seconds:>8.1f} {main_mb:>8.0f} {worker_mb:>10.0f} {total_mb:>7.0f}  {code}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
