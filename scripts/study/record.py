"""A study's ``--json FILE``: its results with the header the benchmarks' JSON has.

The documentation's measured tables are generated from these files
(``docs/measured/``), and state the machine and its load from the header, so
a study records them as :class:`bench.harness.Report` does, without printing
them: a study's printed output stays what it was.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from pathlib import Path
from typing import Any

from bench import harness
from phongref.cpu_ref.output import check_writable_folder, replaced_atomically
from phongref.runtime.errors import InputError


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class Record:
    """The header of a study's run, taken when it starts; :meth:`write` adds its results.

    Parameters
    ----------
    name : str                    the study (``tradeoff`` for ``scripts study tradeoff``)
    args : argparse.Namespace     its options, recorded (all but ``json``)
    path : Path or None           where ``--json`` asked the file to go; None: nothing is written
    """

    def __init__(self, name: str, args: argparse.Namespace, path: Path | None) -> None:
        self.path = path
        if path is not None:  # refused now, not after the measurements
            try:
                check_writable_folder(path.parent, "--json folder")
            except InputError as exc:
                sys.exit(str(exc))
        self.header: dict[str, Any] = {
            "study": name,
            "options": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items() if k != "json"},
            "started": _now(),
            "machine": harness.machine(),
        }

    def write(self, results: dict[str, Any], gl_renderer: str | None) -> None:
        """Write the header, the GL renderer (None: no GL used) and ``results``' keys, atomically."""
        if self.path is None:
            return
        doc = {**self.header, "finished": _now(), "loadavg_end": list(os.getloadavg()),
               "gl_renderer": gl_renderer, **results}
        with replaced_atomically(self.path) as tmp:
            tmp.write_text(json.dumps(doc, indent=1) + "\n")
