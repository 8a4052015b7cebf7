"""Measured tables and numbers, generated at build time from the scripts' JSON in ``docs/measured/``.

A page names a file (its stem: ``tradeoff`` for ``docs/measured/tradeoff.json``)
and what to show of it, so that its tables and the numbers its prose quotes
come from the same measurement and cannot drift apart::

    ```{measured-table} exact_sphere-n100
    :rows: records
    mesh | {mesh}
    phong RMS (max) | {phong[rms]:.2e} ({phong[max]:.2e})
    ```

    ```{measured-table} tradeoff
    :view: gouraud-to-match size=512
    :none: beyond level 7
    Phong at | icosphere:{level} ({triangles} triangles)
    n = 10 | {x_matte:2sig}x
    ```

    Phong's error falls {measured}`tradeoff:fall lighting=seed fmt=.1f`x a level,
    measured by {measured-run}`tradeoff`.

``measured-table``: its argument is the file; ``:rows:`` a dotted path to a
list in it, or ``:view:`` a view with its parameters (:mod:`measured_views`);
``:where: key=value ...`` keeps the rows whose fields equal those; ``:none:``
is the text of a cell whose field is None (without it, such a cell is an
error); ``:wrap: 4, 5`` lets those columns (from 1) wrap, the others' cells
staying on one line.  Each line of the content is a column, ``header | format``, the format
a :meth:`str.format` string over the row with the specs of
:class:`measured_data.Cells`.  ``measured``: ``FILE:QUANTITY key=value ...``,
with ``fmt=SPEC`` for the number (default ``2sig``).  ``measured-run``: the
run's command line, date, machine, load average and GL renderer, from the
file's header.  A file, view, quantity, parameter or key that does not exist
is an error at its page and line, and fails the build (exit status 1,
whatever ``-W`` says) once every page has been read.
"""

from __future__ import annotations

import datetime
import shlex
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective, SphinxRole

from measured_data import (CELLS, MeasuredError, MissingValue, Run, format_value, load, parse_params,
                           parse_reference, path_rows, quantity_value, view_rows, where)
import measured_verdict  # noqa: F401  (registers the verdict studies' views and quantities)
import measured_views  # noqa: F401  (registers the views and quantities)


def _load(env, name: str) -> Run:
    """The run ``name`` of the configured folder, noted as the page's dependency (edit it: rebuilt)."""
    folder = Path(env.srcdir) / env.config.measured_folder
    run = load(folder, name)
    env.note_dependency(str(run.path))
    return run


logger = logging.getLogger(__name__)


def _fail(env, location, what: str, exc: Exception) -> None:
    """Report a reference the measurements do not have, at its page and line; the build then fails."""
    logger.error(f"{what}: {exc}", location=location)
    env.measured_errors = getattr(env, "measured_errors", {})
    env.measured_errors.setdefault(env.docname, []).append(f"{what}: {exc}")


class MeasuredTable(SphinxDirective):
    """A table of a measured file's rows, one column per content line (``header | format``)."""

    required_arguments = 1
    has_content = True
    option_spec = {"rows": directives.unchanged, "view": directives.unchanged, "where": directives.unchanged,
                   "none": directives.unchanged, "wrap": directives.positive_int_list}

    def run(self) -> list[nodes.Node]:
        name = self.arguments[0]
        try:
            run = _load(self.env, name)
            rows = self._rows(run)
            columns = self._columns()
            cells = [[self._cell(fmt, row) for _, fmt in columns] for row in rows]
        except MeasuredError as exc:
            _fail(self.env, self.get_location(), f"measured-table {name}", exc)
            return []
        return [self._table([header for header, _ in columns], cells, set(self.options.get("wrap", [])))]

    def _rows(self, run: Run) -> list[dict]:
        if ("rows" in self.options) == ("view" in self.options):
            raise MeasuredError("give :rows: (a path into the file) or :view: (a view), one of them")
        if "rows" in self.options:
            rows = path_rows(run, self.options["rows"])
        else:
            tokens = shlex.split(self.options["view"])
            rows = view_rows(run, tokens[0], parse_params(tokens[1:]))
        if "where" in self.options:
            rows = where(rows, parse_params(shlex.split(self.options["where"])), run.path.name)
        return rows

    def _columns(self) -> list[tuple[str, str]]:
        columns = []
        for line in self.content:
            if not line.strip():
                continue
            header, sep, fmt = line.partition(" | ")
            if not sep:
                raise MeasuredError(f"column {line!r} is not 'header | format'")
            columns.append((header.strip(), fmt.strip()))
        if not columns:
            raise MeasuredError("no columns")
        return columns

    def _cell(self, fmt: str, row: dict) -> str:
        try:
            return CELLS.format(fmt, **row)
        except MissingValue:
            if "none" not in self.options:
                raise MeasuredError(f"{fmt!r}: a field is None in {row} (say what to show with :none:)") from None
            return self.options["none"]
        except (ValueError, TypeError) as exc:
            raise MeasuredError(f"{fmt!r} on {row}: {exc}") from None

    def _table(self, headers: list[str], rows: list[list[str]], wrap: set[int]) -> nodes.table:
        table = nodes.table(classes=["measured"])
        group = nodes.tgroup(cols=len(headers))
        table += group
        group += [nodes.colspec(colwidth=1) for _ in headers]
        head, body = nodes.thead(), nodes.tbody()
        group += [head, body]
        for target, texts in [(head, headers)] + [(body, r) for r in rows]:
            row = nodes.row()
            for column, text in enumerate(texts, 1):
                entry = nodes.entry(classes=[] if column in wrap or target is head else ["measured-nowrap"])
                inline, messages = self.parse_inline(text, lineno=self.lineno)
                entry += nodes.paragraph("", "", *inline)
                entry += messages
                row += entry
            target += row
        return table


class MeasuredValue(SphinxRole):
    """``{measured}`FILE:QUANTITY key=value ... [fmt=SPEC]```: one number, range or phrase."""

    def run(self):
        try:
            name, what, params = parse_reference(self.text)
            spec = str(params.pop("fmt", "2sig"))
            text = format_value(quantity_value(_load(self.env, name), what, params), spec)
        except (MeasuredError, ValueError, TypeError) as exc:
            _fail(self.env, self.get_location(), f"measured `{self.text}`", exc)
            return [nodes.problematic(self.rawtext, self.rawtext)], []
        return [nodes.inline(self.rawtext, text, classes=["measured"])], []


def command_line(run: Run) -> str:
    """The command that wrote the run, from its recorded options."""
    group, script = run.script
    words = [".venv/bin/python", "-P", "scripts", group, script]
    options = run.doc.get("options", {}) if isinstance(run.doc, dict) else {}
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        values = value if isinstance(value, list) else [value]
        words += [flag] if value is True else [flag, *(f"{v:g}" if isinstance(v, float) else str(v) for v in values)]
    return shlex.join(words + ["--json", f"docs/measured/{run.path.name}"])


def provenance(run: Run) -> str:
    """When, where and under what load the run was measured, from its header."""
    doc = run.doc
    if not isinstance(doc, dict) or "machine" not in doc:
        return "(this script's JSON records neither the machine nor its load)"
    m = doc["machine"]
    start, end = (datetime.datetime.fromisoformat(doc[k]) for k in ("started", "finished"))
    gl = doc.get("gl_renderer")
    seconds = (end - start).total_seconds()
    took = f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"
    return (f"on {start:%Y-%m-%d} at {start:%H:%M} UTC, for {took}: {m['cpu']}, {m['cores']} cores "
            f"({m['usable_cores']} usable), load average {m['loadavg'][0]:.2f} at the start and "
            f"{doc['loadavg_end'][0]:.2f} at the end; GL: {gl if gl else 'not used'}")


class MeasuredRun(SphinxRole):
    """``{measured-run}`FILE```: the command that measured the file, then when, where and under what load."""

    def run(self):
        try:
            run = _load(self.env, self.text.strip())
        except MeasuredError as exc:
            _fail(self.env, self.get_location(), f"measured-run `{self.text}`", exc)
            return [nodes.problematic(self.rawtext, self.rawtext)], []
        return [nodes.literal(self.rawtext, command_line(run)), nodes.Text(" " + provenance(run))], []


def _purge(app, env, docname) -> None:
    getattr(env, "measured_errors", {}).pop(docname, None)


def _merge(app, env, docnames, other) -> None:
    env.measured_errors = {**getattr(env, "measured_errors", {}), **getattr(other, "measured_errors", {})}


def _fail_the_build(app, exception) -> None:
    """Every page read: a reference that did not resolve makes the build's exit status 1."""
    errors = getattr(app.env, "measured_errors", {}) if exception is None else {}
    count = sum(len(found) for found in errors.values())
    if count:
        logger.error(f"{count} measured reference(s) in {', '.join(sorted(errors))} do not resolve (above)")
        app.statuscode = 1


def _static_files(app) -> None:
    app.config.html_static_path.append(str(Path(__file__).resolve().parent / "static"))


def setup(app):
    app.add_config_value("measured_folder", "measured", "env")
    app.connect("builder-inited", _static_files)
    app.connect("env-purge-doc", _purge)
    app.connect("env-merge-info", _merge)
    app.connect("build-finished", _fail_the_build)
    app.add_css_file("measured.css")
    app.add_directive("measured-table", MeasuredTable)
    app.add_role("measured", MeasuredValue())
    app.add_role("measured-run", MeasuredRun())
    return {"parallel_read_safe": True, "parallel_write_safe": True}
