"""``phongref tradeoff`` and ``phongref plan``: options checked, work run, results printed and written.

The command line (:mod:`phongref.cli`) builds the parsers and calls
:func:`tradeoff` and :func:`plan`; every bad value is an :class:`InputError`
naming the option, raised before anything is rendered.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path

from phongref.runtime.errors import InputError
from phongref.runtime.options import option_number
from phongref.study import sweep

EXIT_OK, EXIT_NOT_MET = 0, 1


def choices(text: str | None, allowed: Sequence, option: str, convert: Callable = str) -> tuple:
    """A comma-separated list of values from ``allowed`` (None: all of them), in the order given."""
    if text is None:
        return tuple(allowed)
    values = []
    for item in (part.strip() for part in text.split(",")):
        try:
            value = convert(item)
        except ValueError:
            value = None
        if value not in allowed:
            raise InputError(f"{option}: {item!r} is not one of {', '.join(str(a) for a in allowed)}")
        if value not in values:
            values.append(value)
    if not values:
        raise InputError(f"{option}: expected a comma-separated list of {', '.join(str(a) for a in allowed)}")
    return tuple(values)


def repeats(value: str | None, default: int) -> int:
    if value is None:
        return default
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"--repeats: expected an integer >= 1, got {value!r}")
    return n


def sizes(text: str | None, default: Sequence[int]) -> tuple[int, ...]:
    """``--sizes 256,512``: square image sizes within the image-size cap."""
    from phongref.runtime import limits

    if text is None:
        return tuple(default)
    out = []
    for item in text.split(","):
        try:
            size = int(item.strip())
            limits.check_image_size(size, size)
        except (ValueError, InputError):
            raise InputError(f"--sizes: {item.strip()!r} is not an image size from 1 to {limits.MAX_IMAGE_SIZE}") \
                from None
        out.append(size)
    return tuple(dict.fromkeys(out))


def axes(args: argparse.Namespace) -> sweep.Axes:
    """The sweep's axes from ``tradeoff``'s options (``--quick`` first, then each restriction)."""
    base = sweep.QUICK if args.quick else sweep.Axes()
    return sweep.Axes(
        surfaces=choices(args.surfaces, tuple(sweep.SURFACES), "--surfaces") if args.surfaces else base.surfaces,
        lightings=choices(args.lighting, tuple(sweep.LIGHTINGS), "--lighting") if args.lighting else base.lightings,
        sizes=sizes(args.sizes, base.sizes),
        interpolations=choices(args.interpolation, sweep.INTERPOLATIONS, "--interpolation")
        if args.interpolation else base.interpolations,
        models=choices(args.models, sweep.MODELS, "--models") if args.models else base.models,
        levels=choices(args.levels, sweep.LEVELS, "--levels", int) if args.levels else base.levels,
        backends=choices(args.backends, tuple(sweep.BACKENDS), "--backends") if args.backends else base.backends,
        repeats=repeats(args.repeats, base.repeats),
    )


def _check_output(path: Path | None, suffix: str, option: str) -> None:
    from phongref.cpu_ref.output import check_writable_folder

    if path is None:
        return
    if path.suffix.lower() != suffix:
        raise InputError(f"{option} {path}: expected a file name ending in {suffix}")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; name a file in it")
    check_writable_folder(path.parent, f"{option} folder")


@contextmanager
def progress(total: int, desc: str, quiet: bool):
    """A tqdm bar on stderr when it is a terminal (not --quiet, not CI); else one that draws nothing."""
    from tqdm import tqdm

    from phongref.validate import terminal

    bar = tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, leave=False,
               disable=not terminal.progress_wanted(sys.stderr, quiet))
    try:
        yield lambda: bar.update(1)
    finally:
        bar.close()


COLUMNS = (("lighting", "{}"), ("size", "{}"), ("interpolation", "{}"), ("model", "{}"), ("level", "{}"),
           ("triangles", "{}"), ("backend", "{}"), ("ms", "{:.2f}"), ("rms", "{:.2e}"), ("max", "{:.2e}"),
           ("flip", "{:.2e}"), ("highlight_rms", "{:.2e}"), ("silhouette", "{}"))


def table(records: Sequence[dict]) -> str:
    """The records as aligned text columns, one line per configuration."""
    rows = [[name for name, _ in COLUMNS]]
    rows += [["-" if r[name] is None else fmt.format(r[name]) for name, fmt in COLUMNS] for r in records]
    widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
    return "\n".join("  ".join(cell.rjust(w) for cell, w in zip(row, widths)) for row in rows)


def write_json(document: dict, path: Path) -> None:
    """``document`` as indented JSON at ``path``, atomically."""
    from phongref.cpu_ref.output import replaced_atomically

    with replaced_atomically(path) as tmp:
        tmp.write_text(json.dumps(document, indent=1) + "\n")


def tradeoff(args: argparse.Namespace) -> int:
    """``phongref tradeoff``: run the sweep, print the table, write --json and --plot."""
    from phongref import __version__

    chosen = axes(args)
    _check_output(args.json, ".json", "--json")
    _check_output(args.plot, ".png", "--plot")
    with progress(chosen.frames(), "tradeoff", args.quiet) as tick:
        records = sweep.sweep(chosen, args.gl, tick)
    print(table(records), flush=True)
    if args.json is not None:
        write_json({"version": __version__, "axes": _axes_json(chosen), "records": records}, args.json)
    if args.plot is not None:
        from phongref.study.plot import write_plot

        write_plot(records, args.plot)
    return EXIT_OK


def _axes_json(a: sweep.Axes) -> dict:
    return {"surfaces": a.surfaces, "lightings": {name: {"n": sweep.LIGHTINGS[name].n,
                                                         "light": sweep.LIGHTINGS[name].light}
                                                  for name in a.lightings},
            "sizes": a.sizes, "interpolations": a.interpolations, "models": a.models, "levels": a.levels,
            "backends": a.backends, "repeats": a.repeats}


def max_error(text: str) -> float:
    """``--max-error``: a positive finite number."""
    return option_number(text, "--max-error", positive=True, example="1e-3")


def plan(args: argparse.Namespace) -> int:
    """``phongref plan``: print (or --json) the chosen configuration and the runner-up.

    Exit status 0 when a configuration meets the bound, 1 when none does (the best
    achievable is printed), 2 for unusable input, a scene no exact reference covers included.
    """
    from phongref.cpu_ref.scene_file import load_scene
    from phongref.study import plan as planning

    bound = max_error(args.max_error)
    models = choices(args.models, sweep.MODELS, "--models")
    levels = choices(args.levels, sweep.LEVELS, "--levels", int)
    backends = choices(args.backends, tuple(sweep.BACKENDS), "--backends")
    count = repeats(args.repeats, 5)
    scene = load_scene(args.scene, args.mesh_dir)
    # refused before anything is measured: no exact reference, or no pixel to measure on
    planning.require_pixels(scene, planning.exact_surface(scene))
    cache = planning.Cache(None if args.no_cache else planning.cache_folder())
    total = len(models) * len(levels) * len(backends) * (1 + count)
    with progress(total, "plan", args.quiet) as tick:
        result = planning.plan(scene, bound, args.metric, models=models, levels=levels, backends=backends,
                               repeats=count, gl=args.gl, cache=cache, tick=tick, over=args.over)
    scope = planning.scope(args.metric, args.over)
    if args.json:
        print(json.dumps(planning.as_json(result, str(args.scene)), indent=1))
    elif result.chosen is not None:
        print(f"plan: {planning.describe(result.chosen, args.metric, args.over)} (<= {bound:g}; {scope})")
        second = planning.describe(result.runner_up, args.metric, args.over) if result.runner_up else "none"
        print(f"runner-up: {second}")
    else:
        print(f"plan: no configuration keeps {scope} <= {bound:g}; the best achievable is "
              f"{planning.describe(result.best, args.metric, args.over)}")
    return EXIT_OK if result.chosen is not None else EXIT_NOT_MET
