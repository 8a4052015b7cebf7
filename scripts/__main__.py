"""Run a benchmark or a study of this folder: ``python -P scripts GROUP NAME [options]``.

    .venv/bin/python -P scripts bench gpu --repeat 5 --json gpu.json
    .venv/bin/python -P scripts study agreement --size 64
    .venv/bin/python -P scripts                        # what there is
    .venv/bin/python -P scripts bench NAME --help      # a script's options

GROUP is a package of this folder (``bench``: the benchmarks, on
:mod:`bench.harness`; ``study``: the measurements behind the README's
tables) and NAME one of its modules that runs as a program.  Python puts the
folder it runs (this one) at the front of ``sys.path``, also under ``-P``
(which keeps the checkout itself off it, so that ``phongref`` is the
installed package): the scripts import their shared modules as ``bench.*``
and ``study.*``.  The build tools (``scripts/build/``) share nothing and run
as files.
"""

from __future__ import annotations

import ast
import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
GROUPS = ("bench", "study")


def programs(group: str) -> dict[str, str]:
    """{name: first line of its docstring} of the group's modules that run as programs."""
    found = {}
    for path in sorted((HERE / group).glob("*.py")):
        source = path.read_text()
        if 'if __name__ == "__main__":' in source:
            doc = ast.get_docstring(ast.parse(source)) or ""
            found[path.stem] = doc.splitlines()[0] if doc else ""
    return found


def usage() -> str:
    lines = [__doc__.splitlines()[0], ""]
    for group in GROUPS:
        lines.append(f"{group}:")
        lines += [f"  {name:22s} {line}" for name, line in programs(group).items()]
    return "\n".join(lines)


def main() -> int:
    args = sys.argv[1:]
    if len(args) < 2 or args[0] not in GROUPS or args[1] not in programs(args[0]):
        asked = not args or args[0] in ("-h", "--help")
        print(usage(), file=sys.stdout if asked else sys.stderr)
        return 0 if asked else 2
    group, name = args[:2]
    sys.argv = [f"scripts {group} {name}", *args[2:]]  # argparse's prog: "scripts bench gpu"
    runpy.run_module(f"{group}.{name}", run_name="__main__")
    return 0


if __name__ == "__main__":
    sys.exit(main())
