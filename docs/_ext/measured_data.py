"""The measured numbers the pages show: JSON files the bench and study scripts wrote, read and formatted.

A *run* is one file of ``docs/measured/`` (``tradeoff.json``: one run of
``scripts study tradeoff --json``).  What a page shows of it is either its
rows as they are (a path into the JSON, ``records`` or ``sections.1.rows``)
or a *view* (rows computed from it) or a *quantity* (one number, a range, a
phrase), both registered here per script by :mod:`measured_views`.  Nothing
here knows Sphinx: an unknown file, view, parameter or key raises
:class:`MeasuredError`, which the directive and roles turn into a failed build.
"""

from __future__ import annotations

import inspect
import json
import math
import re
import shlex
import string
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class MeasuredError(Exception):
    """A page asks for a file, a view, a parameter or a key the measurements do not have."""


@dataclass(frozen=True)
class Run:
    """One measured file: its name (the file's stem), path, contents, and the script that wrote it."""

    name: str
    path: Path
    doc: Any

    @property
    def script(self) -> tuple[str, str]:
        """("bench", "gpu") or ("study", "tradeoff"): from the header, else (a bare list) from the name."""
        if isinstance(self.doc, dict):
            for group, key in (("bench", "benchmark"), ("study", "study")):
                if key in self.doc:
                    return group, self.doc[key]
        return "study", self.name.split("-")[0]


def load(folder: Path, name: str) -> Run:
    """The run ``folder/name.json``."""
    path = folder / f"{name}.json"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.json"))) or "none"
        raise MeasuredError(f"no measured file {path.name} in {folder} (there are: {known})")
    try:
        return Run(name, path, json.loads(path.read_text()))
    except json.JSONDecodeError as exc:
        raise MeasuredError(f"{path}: not JSON: {exc}") from None


# -- views and quantities, per script ---------------------------------------------------------

ANY = ("*", "*")  # what every run with the benchmarks' header has (its times, its load)
VIEWS: dict[tuple[str, str], dict[str, Callable[..., list[dict]]]] = {}
QUANTITIES: dict[tuple[str, str], dict[str, Callable[..., Any]]] = {}


def view(group: str, script: str, name: str):
    """Register ``fn(run.doc, **params) -> rows`` as view ``name`` of the script's runs."""
    def register(fn):
        VIEWS.setdefault((group, script), {})[name] = fn
        return fn
    return register


def quantity(group: str, script: str, name: str):
    """Register ``fn(run.doc, **params) -> number, (low, high) or text`` as quantity ``name``."""
    def register(fn):
        QUANTITIES.setdefault((group, script), {})[name] = fn
        return fn
    return register


def _call(table: dict, kind: str, run: Run, name: str, params: dict[str, Any]) -> Any:
    found = {**table.get(ANY, {}), **table.get(run.script, {})}
    if name not in found:
        known = ", ".join(sorted(found)) or "none"
        raise MeasuredError(f"{run.path.name}: no {kind} {name!r} for {' '.join(run.script)} (there are: {known})")
    fn = found[name]
    accepted = list(inspect.signature(fn).parameters)[1:]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise MeasuredError(f"{kind} {name!r} takes {', '.join(accepted) or 'no parameters'}, not {', '.join(unknown)}")
    try:
        return fn(run.doc, **params)
    except KeyError as exc:
        raise MeasuredError(f"{run.path.name}: {kind} {name!r}: no key {exc} in the measurements") from None


def view_rows(run: Run, name: str, params: dict[str, Any]) -> list[dict]:
    return _call(VIEWS, "view", run, name, params)


def quantity_value(run: Run, name: str, params: dict[str, Any]) -> Any:
    return _call(QUANTITIES, "quantity", run, name, params)


def path_rows(run: Run, path: str) -> list[dict]:
    """The list at a dotted path into the run (``records``, ``sections.1.rows``)."""
    value = run.doc
    for part in path.split("."):
        try:
            value = value[int(part)] if isinstance(value, list) else value[part]
        except (KeyError, IndexError, ValueError, TypeError):
            raise MeasuredError(f"{run.path.name}: no {part!r} at {path!r}") from None
    if not isinstance(value, list):
        raise MeasuredError(f"{run.path.name}: {path!r} is not a list of rows")
    return value


def where(rows: list[dict], conditions: dict[str, Any], source: str) -> list[dict]:
    """The rows whose fields equal ``conditions`` (compared as text); none left is an error."""
    kept = []
    for row in rows:
        for key, wanted in conditions.items():
            if key not in row:
                raise MeasuredError(f"{source}: rows have no key {key!r} (they have: {', '.join(row)})")
        if all(str(row[k]) == str(v) for k, v in conditions.items()):
            kept.append(row)
    if not kept:
        raise MeasuredError(f"{source}: no row with {conditions}")
    return kept


# -- arguments and formatting -----------------------------------------------------------------

def value_of(text: str) -> Any:
    """A parameter's value: an int, a float, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_params(tokens: list[str]) -> dict[str, Any]:
    """``key=value`` tokens as a dict of values."""
    params = {}
    for token in tokens:
        key, sep, text = token.partition("=")
        if not sep or not key:
            raise MeasuredError(f"{token!r} is not key=value")
        params[key.replace("-", "_")] = value_of(text)
    return params


def parse_reference(text: str) -> tuple[str, str, dict[str, Any]]:
    """``FILE:NAME key=value ...`` (values may be quoted) as (file, name, params)."""
    try:
        tokens = shlex.split(text)
    except ValueError as exc:
        raise MeasuredError(f"{text!r}: {exc}") from None
    if not tokens or ":" not in tokens[0]:
        raise MeasuredError(f"{text!r} does not start with FILE:NAME")
    name, _, what = tokens[0].partition(":")
    return name, what, parse_params(tokens[1:])


class MissingValue(Exception):
    """A cell's field is None (not measured, not reached): the column's stand-in text replaces it."""


def significant(value: float, digits: int) -> str:
    """``value`` to ``digits`` significant digits, without an exponent (12, 4.1, 0.0052)."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    places = digits - 1 - math.floor(math.log10(abs(value)))
    rounded = round(value, places)
    places = digits - 1 - math.floor(math.log10(abs(rounded))) if rounded else places  # 9.96 -> 10
    return f"{rounded:.{max(places, 0)}f}"


class Cells(string.Formatter):
    """str.format over a row, with the measurements' own format specs.

    ``{x:2sig}``   2 significant digits, no exponent
    ``{x:e1}``     1 decimal and an exponent as prose writes it (``5.5e-6``, not ``5.5e-06``)
    ``{x:ms.2f}``  seconds shown as milliseconds, then the spec
    ``{t:cell}``   a timing object ``{median_s, min_s, max_s}`` as ``median [min-max]`` ms, 2 decimals
    ``{x:pct}``    a ratio r as the change (r - 1) in percent, signed (``+13%``; ``pct1``: ``+13.2%``)
    A (low, high) pair is shown as ``low to high`` (once when both read the same).  A field
    that is None raises :class:`MissingValue`; a missing one :class:`MeasuredError`.
    """

    def get_field(self, field_name, args, kwargs):
        try:
            return super().get_field(field_name, args, kwargs)
        except (KeyError, IndexError, TypeError):
            raise MeasuredError(f"no key {field_name!r} (the row has: {', '.join(kwargs)})") from None

    def format_field(self, value, spec):
        if value is None:
            raise MissingValue
        if isinstance(value, tuple):
            low, high = (self.format_field(v, spec) for v in value)
            return low if low == high else f"{low} to {high}"
        if spec == "cell":
            return f"{value['median_s'] * 1e3:.2f} [{value['min_s'] * 1e3:.2f}-{value['max_s'] * 1e3:.2f}]"
        if spec.startswith("ms"):
            return super().format_field(value * 1e3, spec[2:])
        if re.fullmatch(r"e\d", spec):  # 5.5e-6, as prose writes it (not 5.5e-06)
            mantissa, _, exponent = f"{value:.{spec[1]}e}".partition("e")
            return f"{mantissa}e{int(exponent)}"
        if spec.endswith("sig"):
            return significant(value, int(spec[:-3] or 2))
        if spec.startswith("pct"):
            change = f"{100 * (value - 1):+.{int(spec[3:] or 0)}f}"
            return "0%" if float(change) == 0 else f"{change}%"  # neither +0% nor -0%
        return super().format_field(value, spec)


CELLS = Cells()


def format_value(value: Any, spec: str = "2sig") -> str:
    """A quantity as text: a number by ``spec``, a (low, high) pair as ``low to high``, text as it is."""
    if isinstance(value, str):
        return value
    return CELLS.format_field(value, spec)
