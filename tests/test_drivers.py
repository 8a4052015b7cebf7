"""Other drivers: the CPU reference snaps to the context's sub-pixel grid, and the agreement
suite and a generated suite pass on Mesa's softpipe as on llvmpipe, through EGL and OSMesa.

softpipe (``GALLIUM_DRIVER=softpipe``, in the same libgl1-mesa-dri package)
reports GL_SUBPIXEL_BITS = 4, llvmpipe 8.  Mesa reads GALLIUM_DRIVER when it
loads the driver, with the process's first context, so each driver runs in a
process of its own (the scripts' ``--driver`` sets it).
"""

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from phongref.cpu_ref import raster
from phongref.cpu_ref.pipeline import CpuOptions
from phongref.gpu import context
from phongref.validate import cases, compare

SCRIPTS = Path(__file__).parent.parent / "scripts"  # run as `python -P scripts study NAME`
DRIVERS = [("softpipe", "egl"), ("softpipe", "osmesa"), ("llvmpipe", "egl"), ("llvmpipe", "osmesa")]
# The subprocess runs: the agreement suite's 126 cases, and generated scenes, at 64x64 (softpipe
# is several times slower than llvmpipe; the full runs at 128x128 and 512x512 are in the README).
SIZE = 64
GENERATED_COUNT = 60


@pytest.mark.parametrize("bits", [0, raster.MAX_SUBPIXEL_BITS + 1, 4.0, True])
def test_cpu_options_refuse_subpixel_bits_outside_1_to_the_limit(bits):
    with pytest.raises(ValueError, match="subpixel_bits"):
        CpuOptions(subpixel_bits=bits)


def test_the_reference_snaps_to_8_bits_unless_told():
    assert CpuOptions().snap_bits == 8 and CpuOptions(subpixel_bits=4).snap_bits == 4


@pytest.mark.parametrize("reported, expected", [(4, 4), (8, 8), (12, raster.MAX_SUBPIXEL_BITS)])
def test_check_snaps_the_reference_to_the_contexts_subpixel_bits(reported, expected):
    ctx = SimpleNamespace(info={"GL_SUBPIXEL_BITS": reported})
    assert cases.driver_options(CpuOptions(), ctx).subpixel_bits == expected
    assert cases.driver_options(CpuOptions(subpixel_bits=6), ctx).subpixel_bits == 6  # an explicit choice stays


def test_the_edge_margin_is_four_steps_of_the_drivers_grid():
    assert compare.edge_margin(8) == compare.EDGE_MARGIN == 4 / 256
    assert compare.edge_margin(4) == 0.25


def test_check_reads_the_subpixel_bits_of_the_context_it_renders_with(gl_context):
    options = cases.driver_options(CpuOptions(), gl_context)
    assert options.snap_bits == min(gl_context.info["GL_SUBPIXEL_BITS"], raster.MAX_SUBPIXEL_BITS)


def _run(study: str, driver: str, gl: str, *args) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("GALLIUM_DRIVER", "PHONGREF_GL")}
    proc = subprocess.run([sys.executable, "-P", str(SCRIPTS), "study", study, "--driver", driver, "--gl", gl, *args],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    first = proc.stdout.splitlines()[0]
    assert first.startswith(f"GL_RENDERER: {driver}") and f"via {gl}" in first, first
    return proc.stdout


@pytest.mark.parametrize("driver, gl", DRIVERS)
def test_the_agreement_suite_passes_on_each_driver_and_backend(driver, gl):
    out = _run("agreement", driver, gl, "--size", str(SIZE))
    bits = {"softpipe": 4, "llvmpipe": 8}[driver]
    assert f"GL_SUBPIXEL_BITS {bits} (CPU reference snapped to {bits})" in out
    assert "126 cases, 0 failed" in out and "0 of them off edge pixels" in out


@pytest.mark.parametrize("driver, gl", DRIVERS)
def test_a_generated_suite_passes_on_each_driver_and_backend(driver, gl):
    out = _run("generated_suite", driver, gl, "--count", str(GENERATED_COUNT), "--size", str(SIZE))
    assert f"{GENERATED_COUNT} cases, 0 failed" in out


def test_a_driver_is_chosen_only_before_the_first_context(gl_context):
    with pytest.raises(ValueError, match="gallium driver"):
        context.select_gallium_driver("swrast")
    with pytest.raises(RuntimeError, match="exists already"):
        context.select_gallium_driver("softpipe")
