"""What the pages compute from each script's measurements: views (rows) and quantities (numbers).

Each is registered for the script whose JSON it reads (:func:`measured_data.view`,
:func:`measured_data.quantity`) and takes the run's JSON and keyword
parameters, which a page passes as ``key=value``.  ``lighting="all"`` or
``size="all"`` (where offered) takes every lighting set-up or size of the run.
The sweep's conclusions use ``scripts study tradeoff``'s own
:func:`study.tradeoff.triangles_to_match`, so the page and the script's
printout cannot disagree.
"""

from __future__ import annotations

import datetime
import math
import statistics

from measured_data import ANY, MeasuredError, quantity, view
from phongref.seed import suite
from phongref.study import plot
from study.tradeoff import triangles_to_match

# -- every run with the benchmarks' header ------------------------------------------------------


@quantity(*ANY, "minutes")
def run_minutes(doc):
    """Minutes from the run's start to its end."""
    start, end = (datetime.datetime.fromisoformat(doc[k]) for k in ("started", "finished"))
    return (end - start).total_seconds() / 60


@quantity(*ANY, "load")
def run_load(doc):
    """The one-minute load average at the start and at the end, as a (low, high) pair."""
    values = (doc["machine"]["loadavg"][0], doc["loadavg_end"][0])
    return min(values), max(values)


# -- scripts study tradeoff ----------------------------------------------------------------------

TRADEOFF = ("study", "tradeoff")


def _pick(values, wanted):
    """The values a parameter selects: all of them for "all", else the one named (which must exist)."""
    values = list(values)
    if wanted == "all":
        return values
    if wanted not in values:
        raise MeasuredError(f"{wanted!r} is not among {values}")
    return [wanted]


def _lightings(doc, wanted="all"):
    """The lighting set-ups chosen, by exponent (matte n = 10, seed 100, glossy 1000)."""
    lightings = doc["axes"]["lightings"]
    return _pick(sorted(lightings, key=lambda name: lightings[name]["n"]), wanted)


def _sizes(doc, wanted="all"):
    return _pick(doc["axes"]["sizes"], wanted)


def _index(doc):
    return {(r["surface"], r["lighting"], r["size"], r["interpolation"], r["model"], r["level"], r["backend"]): r
            for r in doc["records"]}


def _record(index, surface, lighting, size, interpolation, model, level, backend):
    """The record of one setting, from :func:`_index` of the sweep (built once per view)."""
    key = (surface, lighting, size, interpolation, model, level, backend)
    found = index.get(key)
    if found is None:
        raise MeasuredError(f"the sweep has no record {key}")
    return found


def _levels(doc):
    return sorted(doc["axes"]["levels"])


def _n(doc, lighting):
    return doc["axes"]["lightings"][lighting]["n"]


def _getter(doc, surface, lighting, size, interpolation):
    """``get(model, level, backend)``: the record of one setting."""
    index = _index(doc)
    return lambda model, k, backend: _record(index, surface, lighting, size, interpolation, model, k, backend)


def _gouraud_reaching(doc, get, level, errors):
    """Gouraud's first level whose RMS error (by the ``errors`` backend) is at most Phong's at ``level``."""
    target = get("phong", level, errors)["rms"]
    return next((k for k in _levels(doc) if get("gouraud", k, errors)["rms"] <= target), None)


@view(*TRADEOFF, "gouraud-to-match")
def gouraud_to_match(doc, size=512, interpolation="perspective", backend="cpu-float64", surface="sphere"):
    """Per Phong level: its triangles and, per lighting set-up, its RMS error (``rms_<lighting>``), the
    triangles Gouraud needs for it over Phong's (``x_<lighting>``, None beyond the finest level) and
    Gouraud's first level that reaches it (``at_<lighting>``)."""
    rows = []
    for level in _levels(doc):
        row = {"level": level}
        for lighting in _lightings(doc):
            get = _getter(doc, surface, lighting, size, interpolation)
            phong = get("phong", level, backend)
            needed = triangles_to_match([get("gouraud", k, backend) for k in _levels(doc)], phong["rms"])
            row["triangles"] = phong["triangles"]
            row[f"rms_{lighting}"] = phong["rms"]
            row[f"x_{lighting}"] = None if needed is None else needed / phong["triangles"]
            row[f"at_{lighting}"] = _gouraud_reaching(doc, get, level, backend)
        rows.append(row)
    return rows


@view(*TRADEOFF, "match-times")
def match_times(doc, level=4, interpolation="perspective", errors="cpu-float64", surface="sphere"):
    """Per lighting set-up and size: Gouraud's first level whose RMS error is at most Phong's at
    ``level`` (by the ``errors`` backend), and both frames' times on the GPU and the CPU reference in
    float64 (``gpu_gouraud``, ``gpu_phong``, ``gpu_ratio``, ``cpu_...``); None where Gouraud never does."""
    rows = []
    for lighting in _lightings(doc):
        for size in _sizes(doc):
            get = _getter(doc, surface, lighting, size, interpolation)
            at = _gouraud_reaching(doc, get, level, errors)
            row = {"lighting": lighting, "n": _n(doc, lighting), "size": size, "phong_level": level,
                   "gouraud_level": at}
            for short, backend in (("gpu", "gpu"), ("cpu", "cpu-float64")):
                g = None if at is None else get("gouraud", at, backend)["ms"]
                p = get("phong", level, backend)["ms"]
                row.update({f"{short}_gouraud": g, f"{short}_phong": p,
                            f"{short}_ratio": None if g is None else g / p})
            rows.append(row)
    return rows


@view(*TRADEOFF, "gouraud-cost")
def gouraud_cost(doc, backend="gpu", interpolation="perspective", errors="cpu-float64", surface="sphere"):
    """Per lighting set-up and size: for each Phong level ``k`` (key ``l<k>``), the frame time of
    Gouraud's first level whose RMS error is at most Phong's over Phong's frame time on ``backend``
    (None where Gouraud never reaches it)."""
    rows = []
    for lighting in _lightings(doc):
        for size in _sizes(doc):
            get = _getter(doc, surface, lighting, size, interpolation)
            row = {"lighting": lighting, "n": _n(doc, lighting), "size": size}
            for level in _levels(doc):
                at = _gouraud_reaching(doc, get, level, errors)
                row[f"l{level}"] = (None if at is None
                                    else get("gouraud", at, backend)["ms"] / get("phong", level, backend)["ms"])
            rows.append(row)
    return rows


def pareto_front(records, metric="rms"):
    """The records no other beats on both time and error, by increasing time (the plot's rule)."""
    return [records[i] for i in plot.pareto([(r["ms"], r[metric]) for r in records])]


@view(*TRADEOFF, "pareto")
def pareto(doc, rms_below=1e-3, interpolation="perspective", surface="sphere"):
    """Per lighting set-up and size: the Pareto front's configurations (time against RMS error, every
    model and backend) whose error is below ``rms_below``, as ``models`` (the shading models among
    them) and ``front`` (each as model, level and backend, the finest error last)."""
    rows = []
    for lighting in _lightings(doc):
        for size in _sizes(doc):
            panel = [r for r in doc["records"] if (r["surface"], r["lighting"], r["size"], r["interpolation"])
                     == (surface, lighting, size, interpolation)]
            below = [r for r in pareto_front(panel) if r["rms"] < rms_below]
            models = sorted({r["model"] for r in below}, key=["phong", "gouraud", "flat"].index)
            rows.append({"lighting": lighting, "n": _n(doc, lighting), "size": size,
                         "models": ", ".join(models) or "none",
                         "front": ", ".join(f"{r['model']} {r['level']} {r['backend']}" for r in below) or "none"})
    return rows


@view(*TRADEOFF, "screen-against-perspective")
def screen_against_perspective(doc, backend="cpu-float64", surface="sphere"):
    """Per level: screen-linear over perspective-correct RMS error, (lowest, highest) over every
    lighting set-up and size, for Phong (``phong``) and Gouraud (``gouraud``)."""
    rows, index = [], _index(doc)
    for level in _levels(doc):
        row = {"level": level}
        for model in ("phong", "gouraud"):
            ratios = [_record(index, surface, lighting, size, "screen", model, level, backend)["rms"]
                      / _record(index, surface, lighting, size, "perspective", model, level, backend)["rms"]
                      for lighting in _lightings(doc) for size in _sizes(doc)]
            row[model] = (min(ratios), max(ratios))
        rows.append(row)
    return rows


@quantity(*TRADEOFF, "fall")
def tradeoff_fall(doc, model="phong", lighting="all", size=512, low=0, high=7, interpolation="perspective",
                  backend="cpu-float64", surface="sphere"):
    """(smallest, largest) factor by which the RMS error falls from one level to the next, levels
    ``low`` to ``high``."""
    factors = []
    for name in _lightings(doc, lighting):
        for s in _sizes(doc, size):
            get = _getter(doc, surface, name, s, interpolation)
            rms = [get(model, k, backend)["rms"] for k in range(low, high + 1)]
            factors += [a / b for a, b in zip(rms, rms[1:])]
    return min(factors), max(factors)


@quantity(*TRADEOFF, "max-ratio")
def tradeoff_max_ratio(doc, model="gouraud", over="phong", lighting="all", size=512, key="max",
                       interpolation="perspective", backend="cpu-float64", surface="sphere"):
    """(smallest, largest) ratio of ``model``'s error ``key`` to ``over``'s at the same level."""
    index = _index(doc)
    ratios = [_record(index, surface, name, s, interpolation, model, k, backend)[key]
              / _record(index, surface, name, s, interpolation, over, k, backend)[key]
              for name in _lightings(doc, lighting) for s in _sizes(doc, size) for k in _levels(doc)]
    return min(ratios), max(ratios)


@quantity(*TRADEOFF, "value")
def tradeoff_value(doc, key, model, level, lighting, size, backend="cpu-float64", interpolation="perspective",
                   surface="sphere"):
    """One record's field (``ms`` is in milliseconds)."""
    return _record(_index(doc), surface, lighting, size, interpolation, model, level, backend)[key]


@quantity(*TRADEOFF, "range")
def tradeoff_range(doc, key, model, level, lighting="all", size="all", backend="cpu-float64",
                   interpolation="perspective", surface="sphere"):
    """(lowest, highest) of a field over the lighting set-ups and sizes chosen."""
    index = _index(doc)
    values = [_record(index, surface, name, s, interpolation, model, level, backend)[key]
              for name in _lightings(doc, lighting) for s in _sizes(doc, size)]
    return min(values), max(values)


@quantity(*TRADEOFF, "ratio")
def tradeoff_ratio(doc, model, level, over_model, over_level, lighting, size, backend="gpu", key="ms",
                   interpolation="perspective", surface="sphere"):
    """One record's field over another's of the same setting and backend."""
    index = _index(doc)
    a = _record(index, surface, lighting, size, interpolation, model, level, backend)[key]
    b = _record(index, surface, lighting, size, interpolation, over_model, over_level, backend)[key]
    return a / b


def _float32_changes(doc, backend, key, relative):
    index = _index(doc)
    for r in doc["records"]:
        if r["backend"] != backend:
            continue
        ref = index[(r["surface"], r["lighting"], r["size"], r["interpolation"], r["model"], r["level"],
                     "cpu-float64")]
        change = abs(r[key] - ref[key])
        yield (change / ref[key] if relative else change), r


@quantity(*TRADEOFF, "float32-change")
def float32_change(doc, backend="gpu", key="rms", relative=1):
    """The largest change of an error against the CPU reference in float64 on the same configuration,
    over the whole sweep: relative to it (``relative=1``) or absolute (``relative=0``)."""
    return max(change for change, _ in _float32_changes(doc, backend, key, relative))


@quantity(*TRADEOFF, "float32-change-at")
def float32_change_at(doc, backend="gpu", key="rms", relative=1):
    """Where :func:`float32_change` is largest, as a phrase (n, size, model and level)."""
    _, r = max(_float32_changes(doc, backend, key, relative), key=lambda pair: pair[0])
    return f"n = {r['n']:g}, {r['size']}x{r['size']}, {r['model'].capitalize()} icosphere:{r['level']}"


@quantity(*TRADEOFF, "level-reaching")
def level_reaching(doc, value, model="phong", low=4, high=7, interpolation="perspective", backend="cpu-float64",
                   surface="sphere"):
    """(lowest, highest) over the lighting set-ups and sizes of the (fractional) level at which the
    RMS error would come down to ``value``, extrapolated from level ``high`` at the geometric mean of
    its per-level fall from ``low`` to ``high``.  ``value="float32"``: the largest change float32
    makes to any configuration's max error (the GPU's or the CPU reference's, against float64)."""
    if value == "float32":
        value = max(float32_change(doc, backend, "max", 0) for backend in ("gpu", "cpu-float32"))
    levels, index = [], _index(doc)
    for name in _lightings(doc):
        for s in _sizes(doc):
            first, last = (_record(index, surface, name, s, interpolation, model, k, backend)["rms"] for k in (low, high))
            fall = (first / last) ** (1 / (high - low))
            levels.append(high + math.log(last / value) / math.log(fall))
    return min(levels), max(levels)


@quantity(*TRADEOFF, "median-ratio")
def median_ratio(doc, backend, over, size, key="ms"):
    """The median over every configuration of one size of a backend's field over another's."""
    index = _index(doc)
    ratios = [r[key] / index[(r["surface"], r["lighting"], r["size"], r["interpolation"], r["model"], r["level"],
                              over)][key]
              for r in doc["records"] if r["backend"] == backend and r["size"] == size]
    if not ratios:
        raise MeasuredError(f"the sweep has no {backend} records at {size}")
    return statistics.median(ratios)


@quantity(*TRADEOFF, "faster")
def faster(doc, backend="gpu", than="cpu-float32,cpu-float64"):
    """In how many configurations ``backend``'s frame is faster than each of ``than``'s, as ``k of n``."""
    index, others = _index(doc), than.split(",")
    chosen = [r for r in doc["records"] if r["backend"] == backend]
    count = sum(all(r["ms"] < index[(r["surface"], r["lighting"], r["size"], r["interpolation"], r["model"],
                                     r["level"], other)]["ms"] for other in others) for r in chosen)
    return f"{count} of {len(chosen)}"


@quantity(*TRADEOFF, "size-spread")
def size_spread(doc, size=512, low=0, high=7, key="rms", interpolation="perspective", backend="cpu-float64",
                surface="sphere"):
    """The largest change, in percent, of an error at the other sizes against ``size``'s, over every
    model and lighting set-up at levels ``low`` to ``high``."""
    index, spread = _index(doc), 0.0
    for r in doc["records"]:
        if (r["surface"], r["interpolation"], r["backend"]) == (surface, interpolation, backend) \
                and r["size"] != size and low <= r["level"] <= high:
            ref = index[(surface, r["lighting"], size, interpolation, r["model"], r["level"], backend)]
            spread = max(spread, abs(r[key] / ref[key] - 1))
    return 100 * spread


@quantity(*TRADEOFF, "configurations")
def configurations(doc):
    """How many configurations the sweep measured."""
    return len(doc["records"])


# -- scripts study exact_sphere --------------------------------------------------------------------

EXACT = ("study", "exact_sphere")


def _icospheres(doc):
    found = sorted((int(r["mesh"].split(":")[1]), r) for r in doc["records"] if r["mesh"].startswith("icosphere:"))
    return [r for _, r in found]


@quantity(*EXACT, "fall")
def exact_fall(doc, model="phong", low=0, high=7, key="rms"):
    """(smallest, largest) factor by which the error falls from one icosphere level to the next."""
    errors = [r[model][key] for r in _icospheres(doc)[low:high + 1]]
    factors = [a / b for a, b in zip(errors, errors[1:])]
    if not factors:
        raise MeasuredError(f"no levels from {low} to {high}")
    return min(factors), max(factors)


@quantity(*EXACT, "max-ratio")
def exact_max_ratio(doc, model="gouraud", over="phong", key="max"):
    """(smallest, largest) ratio of ``model``'s error to ``over``'s over the icosphere levels."""
    ratios = [r[model][key] / r[over][key] for r in _icospheres(doc)]
    return min(ratios), max(ratios)


@quantity(*EXACT, "value")
def exact_value(doc, mesh, key, model=None):
    """A mesh's field (``triangles``, ``silhouette``) or, with ``model``, its error ``key`` (rms, max)."""
    row = next((r for r in doc["records"] if r["mesh"] == mesh), None)
    if row is None:
        raise MeasuredError(f"no mesh {mesh!r}")
    return row[key] if model is None else row[model][key]


@quantity(*EXACT, "exact-pixels")
def exact_pixels(doc):
    """The pixels the exact sphere covers."""
    return doc["exact_pixels"]


# -- scripts study agreement ----------------------------------------------------------------------

AGREEMENT = ("study", "agreement")
GROUPS = {"demos": suite.SEED_DEMOS, "varied": suite.VARIED, "colour": suite.COLOUR}
INTERPOLATION_NAMES = {"perspective": "perspective", "screen": "screen-linear"}


def _case_name(case):
    """The suite's case name of a result (its scene file is ``NAME.MODEL.INTERPOLATION.toml``)."""
    return case["scene"].replace("\\", "/").rsplit("/", 1)[-1].split(".")[0]


def _cases(doc, model=None, interpolation=None, group=None):
    if group is not None and group not in GROUPS:
        raise MeasuredError(f"group {group!r} is not one of {', '.join(GROUPS)}")
    chosen = [c for c in doc if (model is None or c["shading"] == model)
              and (interpolation is None or c["interpolation"] == interpolation)
              and (group is None or _case_name(c) in GROUPS[group])]
    if not chosen:
        raise MeasuredError(f"no case of model={model}, interpolation={interpolation}, group={group}")
    return chosen


@view(*AGREEMENT, "cases")
def agreement_cases(doc):
    """Per case: ``case`` and, per model and interpolation (``phong_perspective`` ...), max |GPU - CPU|
    as the script prints it (the coverage mismatches in brackets when not 0, FAIL when it failed)."""
    rows = {}
    for c in doc:
        row = rows.setdefault(_case_name(c), {"case": _case_name(c)})
        mismatch = f" [{c['coverage_mismatch']}]" if c["coverage_mismatch"] else ""
        row[f"{c['shading']}_{c['interpolation']}"] = (f"{c['max_abs']:.1e}{mismatch}"
                                                       + ("" if c["passed"] else " FAIL"))
    return list(rows.values())


@quantity(*AGREEMENT, "worst")
def agreement_worst(doc, model=None, interpolation=None, group=None, key="max_abs"):
    """The largest ``key`` over the cases chosen (by model, interpolation, group of the suite)."""
    return max(c[key] for c in _cases(doc, model, interpolation, group))


@quantity(*AGREEMENT, "worst-case")
def agreement_worst_case(doc, model=None, interpolation=None, group=None, key="max_abs"):
    """Which case :func:`agreement_worst` is: its name, model and interpolation."""
    c = max(_cases(doc, model, interpolation, group), key=lambda c: c[key])
    return f"{_case_name(c)}, {c['shading'].capitalize()}, {INTERPOLATION_NAMES[c['interpolation']]}"


@quantity(*AGREEMENT, "count")
def agreement_count(doc, passed=None, mismatched=None):
    """How many cases (that passed: ``passed=1``, failed: 0; with coverage mismatches: ``mismatched=1``)."""
    return sum(1 for c in doc if (passed is None or c["passed"] == bool(passed))
               and (mismatched is None or bool(c["coverage_mismatch"]) == bool(mismatched)))


@quantity(*AGREEMENT, "size")
def agreement_size(doc):
    """The cases' image size, as ``WxH`` (the most common one: a case may set its own)."""
    sizes = [f"{c['width']}x{c['height']}" for c in doc]
    return max(set(sizes), key=sizes.count)


# -- scripts bench gpu --------------------------------------------------------------------------------

GPU = ("bench", "gpu")


def _section(doc, title):
    found = next((s for s in doc["sections"] if s["title"] == title), None)
    if found is None:
        raise MeasuredError(f"no section {title!r} (there are: {', '.join(s['title'] for s in doc['sections'])})")
    return found


FRAMES = "warm frames, dodecahedron"


@view(*GPU, "frames")
def gpu_frames(doc):
    """The warm frames section's rows with ``size`` as WxH, ``model`` (the scene's shading model),
    ``ratio`` (CPU / GPU medians) and ``overhead`` (GPU over bare moderngl, a ratio)."""
    return [{**r, "size": f"{r['size']}x{r['size']}", "model": r["scene"].split()[-1],
             "ratio": r["cpu"]["median_s"] / r["gpu"]["median_s"],
             "overhead": r["gpu"]["median_s"] / r["bare_gl"]["median_s"]}
            for r in _section(doc, FRAMES)["rows"]]


def _frame(doc, scene, size):
    row = next((r for r in _section(doc, FRAMES)["rows"] if r["scene"] == scene and r["size"] == size), None)
    if row is None:
        raise MeasuredError(f"no frame of {scene!r} at {size}")
    return row


@quantity(*GPU, "ratio")
def gpu_ratio(doc, scene, size, of="cpu", over="gpu"):
    """One frame's median over another's (``cpu``, ``gpu``, ``bare_gl``), same scene and size."""
    row = _frame(doc, scene, size)
    return row[of]["median_s"] / row[over]["median_s"]


@quantity(*GPU, "ms")
def gpu_ms(doc, scene, size, frame="gpu"):
    """One frame's median, in milliseconds."""
    return _frame(doc, scene, size)[frame]["median_s"] * 1e3


@quantity(*GPU, "clock")
def gpu_clock(doc):
    """The clock the frames were timed by (wall or CPU)."""
    return {"wall": "wall clock", "cpu": "CPU time"}[_section(doc, FRAMES)["clock"]]


@quantity(*GPU, "repeat")
def gpu_repeat(doc):
    """Timed rounds per frame."""
    return doc["options"]["repeat"]
