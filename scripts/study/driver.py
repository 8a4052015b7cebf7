"""The GL driver options the agreement studies share, and the context they choose."""

from __future__ import annotations

import argparse
from pathlib import Path

from phongref.gpu import context


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--gl, --driver, --json and --subpixel-bits, as every agreement study takes them."""
    parser.add_argument("--gl", default="egl", choices=("egl", "osmesa"))
    parser.add_argument("--driver", choices=context.GALLIUM_DRIVERS,
                        help="Mesa gallium driver (default: GALLIUM_DRIVER, or Mesa's choice)")
    parser.add_argument("--json", type=Path, help="also write every case's metrics here")
    parser.add_argument("--subpixel-bits", type=int, metavar="N",
                        help="snap the CPU reference to N bits instead of the context's GL_SUBPIXEL_BITS")


def chosen_context(args: argparse.Namespace):
    """The GL context the options name (the gallium driver selected first, when one is)."""
    if args.driver:
        context.select_gallium_driver(args.driver)
    return context.get_context(args.gl)
