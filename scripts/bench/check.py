"""``phongref check`` over many scenes: total time and peak memory, with --jobs 1 and --jobs 2.

    .venv/bin/python -P scripts bench check [--count 200] [--size 512] [--jobs 1 2] [--seed 1]
                                            [--cluster local:2 ...] [--repeat 1] [--json FILE]

Writes ``--count`` varied scenes (the soak benchmark's generator, every image
``--size`` pixels square) into a temporary folder and runs ``phongref check``
on them once per ``--jobs`` value, as a user would (a subprocess, with
``--report`` so that the failure images and the page are written too).
While it runs, the resident memory (VmRSS) of the check process and of each
of its workers is sampled every 50 ms: printed are the wall time, the peak of
the main process, of the largest worker and of all of them together.  With
``--cluster`` the same scenes run on each Dask cluster given too (``local:N``
starts one of N worker processes inside the check, counted as its workers).
With ``--repeat N`` each runs N times, the runs in turn, round after round:
the time is their median [min-max], the memory the largest peak.
"""

from __future__ import annotations

import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench import harness
from bench.soak import random_scene_doc
from phongref.seed.suite import to_toml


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


def run_check(paths: list[Path], where: list[str], report: Path) -> tuple[float, float, float, int]:
    """(main peak MB, largest worker peak MB, summed peak MB, exit status) of one check run
    with the options ``where`` (``--jobs N`` or ``--cluster ADDRESS``)."""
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
    if proc.returncode not in (0, 1):
        sys.exit(f"check failed: {proc.stderr.read()}")
    return main_peak / 1024, worker_peak / 1024, total_peak / 1024, proc.returncode


def main() -> int:
    parser = harness.parser(__doc__)
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cluster", nargs="+", default=[], metavar="ADDRESS")
    parser.add_argument("--repeat", type=int, default=1, help="runs of each, in turn (default 1)")
    args = parser.parse_args()
    report = harness.Report("check", args, harness.gl_renderer())
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i in range(args.count):
            doc = random_scene_doc(rng)
            doc["image"] = {"width": args.size, "height": args.size}
            path = Path(tmp) / f"scene{i:04d}.toml"
            path.write_text(to_toml(doc))
            paths.append(path)
        print(f"{args.count} scenes at {args.size}x{args.size}; seconds median [min-max] of {args.repeat}")
        print(f"{'workers':>18} {'seconds':>18} {'main MB':>8} {'worker MB':>10} {'all MB':>7}  exit")
        report.section(f"{args.count} scenes at {args.size}x{args.size}", count=args.count, size=args.size)
        runs = [["--jobs", str(jobs)] for jobs in args.jobs] + [["--cluster", a] for a in args.cluster]
        peaks: list[list[tuple[float, float, float, int]]] = [[] for _ in runs]

        def run(k: int) -> None:
            peaks[k].append(run_check(paths, runs[k], Path(tmp) / f"report{k}-{len(peaks[k])}"))

        # No warm-up: a check's first process start-up (imports, the kernels' cache) is part of it.
        times = harness.interleaved([harness.Candidate(" ".join(where), lambda k=k: run(k))
                                     for k, where in enumerate(runs)], args.repeat, warmup=0)
        for where, seconds, seen in zip(runs, times, peaks):
            main_mb, worker_mb, total_mb = (max(p[i] for p in seen) for i in range(3))
            codes = sorted({p[3] for p in seen})
            print(f"{' '.join(where):>18} {seconds.cell(scale=1, digits=1):>18} {main_mb:>8.0f} {worker_mb:>10.0f} "
                  f"{total_mb:>7.0f}  {'/'.join(map(str, codes))}", flush=True)
            report.row(workers=" ".join(where), seconds=seconds, main_mb=main_mb, worker_mb=worker_mb,
                       all_mb=total_mb, exit=codes)
    report.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
