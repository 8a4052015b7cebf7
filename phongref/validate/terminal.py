"""What reaches a terminal: text made safe to print, and when a progress bar may be drawn.

Scene names and paths are the user's (or a pull request's) text: a name can
hold escape sequences that retitle the terminal window, move the cursor or
hide what follows.  Every line the command line prints goes through
:func:`safe`, which shows control characters as Python escapes (``\\x1b``);
the JSON document keeps the exact name (``json`` escapes it as ``\\u001b``).

A progress bar redraws its line with carriage returns: it is drawn only on a
terminal, never into a pipe, a file or a CI log (:func:`progress_wanted`).
phongref prints no colour, so ``NO_COLOR`` has nothing to turn off; the bar
is drawn without colour either way.
"""

from __future__ import annotations

import os
import re
from typing import TextIO

# C0 controls but newline and tab, DEL, and the C1 controls (0x80-0x9f: 0x9b is a one-byte CSI).
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def safe(text: str) -> str:
    """``text`` with control characters shown as escapes (newlines and tabs kept)."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def one_line(text: str) -> str:
    """``text`` made safe and kept on one line (newlines shown as ``\\n``)."""
    return safe(text).replace("\n", "\\n")


def progress_wanted(stream: TextIO, quiet: bool = False) -> bool:
    """Whether a progress bar may be drawn on ``stream``: a terminal, not ``--quiet``,
    not a dumb terminal, and not a CI job (``CI`` set, as GitHub, GitLab and most runners do)."""
    if quiet or os.environ.get("TERM") == "dumb" or os.environ.get("CI"):
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())
