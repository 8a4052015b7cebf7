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

# C0 controls but newline and tab, DEL, the C1 controls (0x80-0x9f: 0x9b is a one-byte CSI),
# and lone surrogates: a file name's bytes that are not UTF-8, which a UTF-8 stdout cannot encode.
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\ud800-\udfff]")


def safe(text: str) -> str:
    """``text`` with control characters (and undecodable bytes) shown as escapes; newlines and tabs kept."""
    return _CONTROL.sub(_escape, text)


def _escape(match: re.Match) -> str:
    code = ord(match.group())
    if 0xDC80 <= code <= 0xDCFF:  # a byte os.fsdecode could not decode (surrogateescape)
        return f"\\x{code - 0xDC00:02x}"
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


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
