"""The CPU reference's switches by name, importable without numba (the command line's --help)."""

import math

from .errors import InputError

PRIMITIVES = ("triangles", "polygons")  # fan triangles, as the GPU draws | the seed's polygon fill
PRECISIONS = ("float64", "float32")  # every stage computes in this type
EVALUATIONS = ("direct", "incremental")  # plane equations | the seed's x += 1/slope, I += dI


def option_number(text: str, option: str, *, positive: bool, example: str) -> float:
    """A number given on the command line: finite, and above 0 (``positive``) or at least 0.

    Raises
    ------
    InputError
        One line naming the option, what it takes (with ``example``) and what it got.
    """
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
        takes = "a positive finite number" if positive else "a finite number >= 0"
        raise InputError(f"{option}: expected {takes} such as {example}, got {text!r}")
    return value
