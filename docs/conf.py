"""Sphinx configuration of the phongref site (MyST Markdown pages, autodoc over the package).

Built by ``scripts/docs`` with warnings as errors, so a broken cross-reference
or heading anchor fails the build: the site's substitute for a link check,
which cannot reach the network.
"""

import sys
from pathlib import Path

import phongref

# docs/_ext: the measured-tables extension; scripts/ (last, so that it shadows
# nothing): the study scripts whose own functions the extension computes with.
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.append(str(HERE.parent / "scripts"))

project = "phongref"
author = "phongref contributors"
copyright = "phongref contributors"
release = version = phongref.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "measured",  # docs/_ext/measured.py: tables and numbers from docs/measured/*.json
]
source_suffix = {".md": "markdown"}
root_doc = "index"
# _generated: the pictures (and the report page) scripts/docs renders;
# measured: the scripts' JSON the measured tables are generated from
exclude_patterns = ["_build", "_generated", "measured"]
measured_folder = "measured"

# [text](page.md#a-heading) links are checked against headings down to this level.
myst_heading_anchors = 4

# Every cross-reference into phongref must resolve, the docstrings' included.
# The rest (numpy, the standard library, and the docstrings' free-form types
# such as "(H, W) float32", which napoleon passes on as class names) would
# need other projects' inventories, which the offline build cannot fetch.
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"(?!phongref\.).*")]

autodoc_member_order = "bysource"
toc_object_entries = False  # the sidebar lists the page's sections, not every function
autodoc_typehints = "description"
napoleon_google_docstring = False
napoleon_numpy_docstring = True

html_theme = "alabaster"
html_title = f"phongref {release}"
# wide enough for the command synopses and the measured tables
html_theme_options = {"page_width": "1280px", "sidebar_width": "230px", "body_max_width": "none"}
html_static_path = []


# -- docstrings --------------------------------------------------------------
# The package's docstrings are numpy style for the reader of the source: they
# write |x| for magnitudes, *.toml for globs and **overrides for keywords, and
# lay out attributes as aligned columns under a plain sentence.  Read as reST,
# the first three are markup left open and the columns a block quote broken by
# its own alignment.  So, after napoleon has made its fields, bars and stars
# outside literals are escaped and each block of columns becomes a literal
# block, shown as it is written.

import re

_LITERAL = re.compile(r"(``.+?``|`[^`]+`_?)")
_OPEN_STAR = re.compile(r"(?<![\w\\*])(\*{1,2})(?=[^\s*])")
_NOT_PLAIN = re.compile(r"(:|\.\. |[-*+] |\d+[.)] |\|)")


def _escape(line: str) -> str:
    """Bars and unmatched stars outside inline literals, escaped."""
    parts = _LITERAL.split(line)
    for i in range(0, len(parts), 2):
        text = parts[i].replace("|", r"\|")
        out, pos = [], 0
        for m in _OPEN_STAR.finditer(text):
            stars = m.group(1)
            closed = re.search(rf"(?<=[^\s*]){re.escape(stars)}(?![\w*])", text[m.end():])
            out.append(text[pos:m.start()])
            out.append(stars if closed else "\\" + "\\".join(stars))
            pos = m.end()
        out.append(text[pos:])
        parts[i] = "".join(out)
    return "".join(parts)


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


_ATTRIBUTE = re.compile(r"[A-Za-z_*][\w*]*(, [A-Za-z_*][\w*]*)* : \S")
_COLUMNS = re.compile(r"``[^`]+``\s{2,}\S")  # ``name``    what it is


def _literal_blocks(lines: list[str]) -> list[str]:
    """Columns (``name : type  meaning`` lines, ````name``  meaning`` lines) as literal blocks."""
    out: list[str] = []
    literal = None  # the indentation of the "::" line whose literal block is being copied
    i, n = 0, len(lines)
    while i < n:
        line = lines[i]
        if not line.strip():
            out.append(line)
            i += 1
            continue
        j = i
        while j < n and lines[j].strip():
            j += 1
        chunk = lines[i:j]
        if literal is not None and _indent(line) > literal:  # inside a literal block: as it is
            out += chunk
        elif _ATTRIBUTE.match(line.lstrip()) or _COLUMNS.match(line.lstrip()):
            literal = None
            indent = " " * _indent(line)
            out += ["", indent + "::", ""] + ["    " + c for c in chunk] + [""]
        else:
            literal = _indent(chunk[-1]) if chunk[-1].rstrip().endswith("::") else None
            out += [_escape(c) for c in chunk]
        i = j
    return out


def _docstring(app, what, name, obj, options, lines):
    lines[:] = _literal_blocks(lines)


def _top_level(app, env, node, contnode):
    """``phongref.InputError`` and the other names ``import phongref`` gives: where they are defined."""
    name = node.get("reftarget", "")
    if node.get("refdomain") != "py" or not name.startswith("phongref.") or name.count(".") != 1:
        return None
    short = name.split(".", 1)[1]
    if short not in phongref.__all__ or short == "__version__":
        return None
    target = f"{getattr(phongref, short).__module__}.{short}"
    return env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, node["reftype"], target,
                                             node, contnode)


def setup(app):
    # after napoleon (priority 500), on the reST it made
    app.connect("autodoc-process-docstring", _docstring, priority=600)
    app.connect("missing-reference", _top_level)
