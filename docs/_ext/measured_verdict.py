"""What the pages compute from check's verdict studies: ``scripts study verdict`` and ``scripts study emulator``.

The bound's tightness (actual |GPU - CPU| over the pixel's bound) and the share
of unverifiable pixels, per group of cases (the demos, the extreme matrix's
lighting and geometry halves) on the GL driver, and the same tightness on the
emulated conformant GPUs.  Registered like :mod:`measured_views`.
"""

from __future__ import annotations

from measured_data import MeasuredError, quantity, view

VERDICT = ("study", "verdict")
EMULATOR = ("study", "emulator")
STATISTICS = ("median", "p99", "max")
# The extreme matrix is two groups of the study: its lighting and its geometry half.
EXTREMES = ("extremes lighting", "extremes geometry")


def _statistic(key):
    if key not in STATISTICS:
        raise MeasuredError(f"key {key!r} is not one of {', '.join(STATISTICS)}")
    return key


def _groups(doc, group):
    """The study's groups a parameter names: one by its name, ``extremes`` both halves of the matrix."""
    groups = {g["group"]: g for g in doc["groups"]}
    names = EXTREMES if group == "extremes" else (group,)
    missing = [n for n in names if n not in groups]
    if missing:
        raise MeasuredError(f"group {group!r} is not one of {', '.join([*groups, 'extremes'])}")
    return [groups[n] for n in names]


@view(*VERDICT, "groups")
def verdict_groups(doc):
    """Per group: the study's row, with ``share`` the unverifiable pixels' share of the covered ones and
    ``verifiable_max`` the largest ratio at the verifiable pixels."""
    return [{**g, "share": g["unverified_share"], "verifiable_max": g["verifiable"]["max"]} for g in doc["groups"]]


@view(*VERDICT, "cases")
def verdict_cases(doc, verdict="all"):
    """The cases (``verdict=UNVERIFIED``: those with that verdict), ``shading`` capitalised."""
    rows = [r for r in doc["records"] if verdict == "all" or r["verdict"] == verdict]
    if not rows:
        raise MeasuredError(f"no case with verdict {verdict!r}")
    return [{**r, "shading": r["shading"].capitalize()} for r in rows]


@quantity(*VERDICT, "tightness")
def verdict_tightness(doc, key="max", group="all", pixels="all"):
    """|GPU - CPU| / bound per pixel and channel: its median, 99th percentile or max, over every case
    (``group=all``) or a group's cases pooled; ``pixels=verifiable``: at the verifiable pixels alone."""
    key = _statistic(key)
    if pixels not in ("all", "verifiable"):
        raise MeasuredError(f"pixels={pixels!r} is not all or verifiable")
    if group == "all":
        chosen = doc
    else:
        groups = _groups(doc, group)
        if len(groups) > 1:
            raise MeasuredError("the tightness is measured per group: name one, or all")
        chosen = groups[0]
    if pixels == "verifiable":
        return chosen["verifiable"][key]
    return chosen["all"][key] if group == "all" else chosen[key]


@quantity(*VERDICT, "unverified-share")
def verdict_unverified_share(doc, group="demos"):
    """The unverifiable pixels' share of the covered pixels, in percent, over a group (``extremes``: the matrix)."""
    chosen = _groups(doc, group)
    covered = sum(g["covered"] for g in chosen)
    return 100 * sum(g["unverified"] for g in chosen) / covered if covered else 0.0


@quantity(*VERDICT, "count")
def verdict_count(doc, group="all", verdict=None, what="cases"):
    """How many cases (``what=cases``) or covered / unverified pixels (``what=covered``, ``unverified``),
    of a group (``all``, a group, ``extremes``), with a verdict (``PASS``, ``FAIL``, ``UNVERIFIED``) or any."""
    rows = [r for r in doc["records"] if (group == "all" or r["group"] in [g["group"] for g in _groups(doc, group)])
            and (verdict is None or r["verdict"] == verdict)]
    if what == "cases":
        return len(rows)
    if what not in ("covered", "unverified"):
        raise MeasuredError(f"what={what!r} is not cases, covered or unverified")
    return sum(r[what] for r in rows)


@quantity(*VERDICT, "size")
def verdict_size(doc):
    """The largest image side of the run."""
    return doc["options"]["size"]


def _emulated(doc, suite):
    rows = [r for r in doc["records"] if r["suite"] == suite]
    if not rows:
        raise MeasuredError(f"no emulated GPU on suite {suite!r}")
    return rows


@quantity(*EMULATOR, "tightness")
def emulator_tightness(doc, key="max", suite="generated"):
    """|error| / allowance per pixel on a suite: the statistic's (lowest, highest) over the emulated GPUs."""
    values = [r[_statistic(key)] for r in _emulated(doc, suite)]
    return min(values), max(values)


@quantity(*EMULATOR, "false-failures")
def emulator_false_failures(doc, suite="all"):
    """The false failures over every emulated GPU of a suite (``all``: every suite)."""
    return sum(r["false_failures"] for r in doc["records"] if suite == "all" or r["suite"] == suite)


@quantity(*EMULATOR, "count")
def emulator_count(doc, suite="generated"):
    """The cases of a suite, and the emulated GPUs: ``cases x GPUs``."""
    rows = _emulated(doc, suite)
    return f"{rows[0]['cases']} cases x {len(rows)} emulated GPUs"
