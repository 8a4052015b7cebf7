"""The ``phongref`` command line: render, check, watch, demos, doctor, tradeoff, plan.

Unusable input or environment prints one line on stderr and exits 2 (a
traceback only with ``--debug``); ``check`` exits 1 when a case fails, 3 when
none fails but some case is UNVERIFIED (0 with ``--allow-unverified``).
Ctrl-C exits 130 and SIGTERM 143, both after removing the run's temporary
files (:mod:`runtime.tempfiles`).
argparse's errors name the command once (``phongref check: argument ...``),
other input errors start with ``phongref:``; ``--version`` prints the version.
Besides :class:`InputError`, an ``OSError`` (a folder that cannot be written,
a disk that is full) and ``MemoryError`` are the user's environment, not a
bug: one line and exit 2 as well.  Every line printed is made safe for a
terminal (:mod:`phongref.validate.terminal`).

Building the parser and ``--help`` load neither numpy nor numba: the
command's modules are imported when it runs.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import glob
import math
import os
import signal
import sys
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

from phongref import __version__
from phongref.runtime import limits, signals, tempfiles, threads
from phongref.runtime.allocator import reuse_freed_memory
from phongref.runtime.errors import InputError
from phongref.runtime.limits import INCLUDE_PATH_ENV, MESH_PATH_ENV
from phongref.runtime.options import EVALUATIONS, PRECISIONS, PRIMITIVES, option_number
from phongref.cpu_ref.scene import INTERPOLATIONS, SHADING_MODELS, SPECULAR_EVALS, SPECULARS, Scene
from phongref.cpu_ref.scene_file import Where, define_value, load_scene, shading_model, uniform_value
from phongref.validate import terminal

if TYPE_CHECKING:  # imported when check runs: building the parser loads no numpy
    from phongref.validate.check import CheckSettings

EXIT_OK, EXIT_FAILED, EXIT_UNUSABLE = 0, 1, 2


class UsageError(InputError):
    """A command-line error from argparse; its message already names the command."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H), both 1 to limits.MAX_IMAGE_SIZE."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected WIDTHxHEIGHT such as 512x512, got {text!r}") from None
    try:
        return limits.check_image_size(w, h)
    except InputError as exc:
        raise InputError(f"--size: {exc}") from None


def _scene_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scene overrides")
    g.add_argument("--shading", choices=SHADING_MODELS, help="built-in shading model")
    g.add_argument("--model", metavar="FILE.py:CLASS",
                   help="shading model: a built-in name or your own (GLSL pair + CPU twin), relative to the current folder")
    g.add_argument("-u", "--uniform", action="append", default=[], metavar="NAME=VALUE",
                   help="set a uniform of the model's own (a number, true/false or [x, y, z]); repeatable")
    g.add_argument("-D", "--define", action="append", default=[], metavar="NAME[=VALUE]",
                   help="insert #define NAME VALUE (default 1) after #version in both stages; repeatable")
    g.add_argument("--interpolation", choices=INTERPOLATIONS, help="perspective (smooth) or screen (noperspective)")
    g.add_argument("--specular", choices=SPECULARS, help="phong (R.V)^n or blinn (N.H)^n")
    g.add_argument("--specular-eval", choices=SPECULAR_EVALS, help="stable exp(n log(1 - |R - V|^2/2)) or the seed's naive pow")
    g.add_argument("--size", type=str, metavar="WxH", help="image size in pixels")


def _cpu_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("CPU reference switches")
    g.add_argument("--primitive", choices=PRIMITIVES, default="triangles", help="fan triangles (as the GPU) or the seed's polygon fill")
    g.add_argument("--precision", choices=PRECISIONS, default="float64")
    g.add_argument("--evaluation", choices=EVALUATIONS, default="direct", help="plane equations or the seed's incremental I += dI")


def _threads_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", metavar="N", help=f"numba threads for the CPU reference (default: ${threads.ENV}, "
                   "else the idle cores; check --jobs workers use 1 each)")


def _gl_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gl", choices=("auto", "egl", "osmesa"), default=None, help="headless GL backend (default: $PHONGREF_GL or auto)")


def _render_options(p: argparse.ArgumentParser) -> None:
    """What render and check share: user shaders, scene overrides, CPU switches, GL backend."""
    p.add_argument("--vert", type=Path, help="user vertex shader (GPU side)")
    p.add_argument("--frag", type=Path, help="user fragment shader (GPU side)")
    p.add_argument("--include-dir", type=Path, action="append", default=[], metavar="DIR",
                   help=f"a folder #include may also read from, besides the including file's and the built-in "
                        f"shaders (repeatable; also ${INCLUDE_PATH_ENV})")
    p.add_argument("--mesh-dir", type=Path, action="append", default=[], metavar="DIR",
                   help=f"a folder OBJ meshes may also come from, besides the scene file's (repeatable; "
                        f"also ${MESH_PATH_ENV})")
    _scene_options(p)
    _cpu_options(p)
    _gl_options(p)
    _threads_option(p)


def apply_overrides(scene: Scene, args: argparse.Namespace) -> Scene:
    """Command-line options override the scene file."""
    shading = {k: getattr(args, k) for k in ("interpolation", "specular", "specular_eval") if getattr(args, k, None)}
    if getattr(args, "shading", None) and getattr(args, "model", None):
        raise InputError("--shading and --model: give one of them (--model takes built-in names too)")
    if getattr(args, "shading", None):
        shading["model"] = args.shading
    if getattr(args, "model", None):
        try:
            shading["model"] = shading_model(args.model)
        except InputError as exc:
            raise InputError(f"--model {args.model}: {exc}") from None
    image = {}
    if getattr(args, "size", None):
        image["width"], image["height"] = parse_size(args.size)
    uniforms = dict(parse_uniform(text) for text in getattr(args, "uniform", []))
    defines = dict(parse_define(text) for text in getattr(args, "define", []))
    return scene.with_overrides(shading=shading, image=image, uniforms=uniforms, defines=defines)


def parse_uniform(text: str) -> tuple[str, object]:
    """``-u NAME=VALUE``: VALUE as in a scene's [uniforms] (TOML: 4, 0.5, true, [1, 0.5, 0])."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise InputError(f"-u {text}: expected NAME=VALUE, such as -u u_bands=4")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise InputError(f"-u {text}: {value!r} is not a number, true/false or an array [x, y, z]") from None
    return uniform_value(name.strip(), parsed, Where(f"-u {text}", None))


def parse_define(text: str) -> tuple[str, str]:
    """``-D NAME[=VALUE]``: VALUE as written (default 1)."""
    name, sep, value = text.partition("=")
    return define_value(name.strip(), value if sep else True, Where(f"-D {text}", None))


def cpu_options(args: argparse.Namespace):
    """The CPU reference's switches (a pipeline.CpuOptions) from the options."""
    from phongref.cpu_ref.pipeline import CpuOptions

    return CpuOptions(primitive=args.primitive, precision=args.precision, evaluation=args.evaluation)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="phongref", description="Gouraud and Phong shading in GLSL, checked against a CPU scanline reference.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    parser.add_argument("--version", action="version", version=f"phongref {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("render", help="render a scene to EXR or PNG")
    r.add_argument("scene", type=Path)
    r.add_argument("--backend", choices=("cpu", "gpu"), default="cpu")
    r.add_argument("-o", "--output", type=Path, required=True, help="OUT.exr (float R, G, B, A, Z) or OUT.png (8-bit)")
    _render_options(r)

    c = sub.add_parser("check", help="render scenes on both backends and compare them")
    c.add_argument("scenes", nargs="+", type=Path)
    c.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    c.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar; of the summary, only the failures and the totals line")
    c.add_argument("--report", type=Path, metavar="DIR", help="write an HTML report (index.html, failures first) and each failing case's images here")
    c.add_argument("--references", type=Path, metavar="DIR",
                   help="also compare the GPU images with stored EXR references (DIR/<renderer>/ first)")
    c.add_argument("--update", action="store_true",
                   help="with --references: write missing and failing references, and say which")
    c.add_argument("--no-cpu", action="store_true",
                   help="with --references: judge the GPU frames by the stored references alone; --update then "
                        "stores them without a CPU check (for a shader the CPU reference does not model), "
                        "saying so in their metadata")
    c.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="render the cases in N worker processes, each with its own GL context (default 1); "
                        "a case whose worker dies fails with the reason and the others go on")
    c.add_argument("--cluster", metavar="ADDRESS",
                   help="render the cases on a Dask distributed cluster instead: a scheduler's address "
                        "(tcp://host:8786) or local:N for N local worker processes; paths must be the "
                        "same on every worker")
    c.add_argument("--timeout", type=float, metavar="SECONDS",
                   help="fail a case whose GPU work (compile, warm-up and timed frame) takes longer "
                        "(default 60; 0: no limit); its worker is killed and the others go on")
    c.add_argument("--threshold", metavar="T",
                   help="a pixel fails above this absolute difference (default 1e-3 plus the scene's float32 "
                        "bound; given alone, absolute only), against the CPU and stored references")
    c.add_argument("--relative", metavar="R",
                   help="replace the derived float32 bound with R * |CPU value| on top of the absolute threshold "
                        "(0: absolute only)")
    c.add_argument("--min-coverage", type=int, metavar="PIXELS",
                   help="a case fails when the CPU reference or the GPU covers fewer pixels, or the CPU "
                        "reference is 0 on every pixel it covers (default 1: empty frames fail)")
    c.add_argument("--allow-empty", action="store_true",
                   help="let cases whose frame covers no pixel, or is 0 on every pixel, pass")
    c.add_argument("--unverifiable-above", metavar="F",
                   help="a covered pixel whose float32 bound in some channel exceeds F * max(1, |CPU value|) is "
                        "unverifiable, and its case UNVERIFIED (exit 3) unless none fails (default 1/256)")
    c.add_argument("--allow-unverified", action="store_true",
                   help="count unverifiable pixels but let their cases pass (exit 0, not 3)")
    c.add_argument("--junit-xml", type=Path, metavar="FILE", help="write a JUnit XML file, one testcase per case")
    _render_options(c)

    w = sub.add_parser("watch", help="render and check a scene again whenever it, a shader or the CPU twin changes")
    w.add_argument("scene", type=Path)
    w.add_argument("-o", "--output", type=Path, default=Path("phongref-watch"), metavar="DIR",
                   help="where the latest gpu, cpu and diff_heat images go (default: ./phongref-watch)")
    w.add_argument("--sweep", metavar="NAME=LO:HI:log|lin:N",
                   help="also render NAME (u_n, a uniform of the model's or a define) at N values, with a contact sheet")
    w.add_argument("--once", action="store_true", help="run once and exit (status as check's)")
    _render_options(w)

    d = sub.add_parser("demos", help="the seed's demos A to H, Phong and Gouraud")
    d.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    d.add_argument("--backend", choices=("cpu", "gpu", "both"), default="both")
    d.add_argument("--size", type=str, metavar="WxH", default="512x512")
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _gl_options(d)
    _threads_option(d)

    doctor = sub.add_parser("doctor", help="report the headless GL backends (and, when one fails, the known failures)")
    doctor.add_argument("--known-failures", action="store_true",
                        help="list the known failures, their causes and fixes, even when every backend works")
    doctor.set_defaults(gl=None)
    _tradeoff_parser(sub)
    _plan_parser(sub)
    return parser


def _tradeoff_parser(sub) -> None:
    t = sub.add_parser("tradeoff", help="measure error against the exact sphere and frame time, per configuration")
    t.add_argument("--quick", action="store_true", help="256x256, icosphere levels 0, 2, 4, 6, 3 timed rounds "
                   "(every other axis in full); options below restrict it further")
    t.add_argument("--surfaces", metavar="LIST", help="sphere, ellipsoid (default: sphere)")
    t.add_argument("--lighting", metavar="LIST", help="seed (n 100), matte (n 10), glossy (n 1000); light at (0, 0, 2)")
    t.add_argument("--sizes", metavar="LIST", help="square image sizes (default: 256,512,1024)")
    t.add_argument("--interpolation", metavar="LIST", help="perspective, screen")
    t.add_argument("--models", metavar="LIST", help="flat, gouraud, phong")
    t.add_argument("--levels", metavar="LIST", help="icosphere levels, 0 to 7")
    t.add_argument("--backends", metavar="LIST", help="gpu, cpu-float32, cpu-float64")
    t.add_argument("--repeats", metavar="N", help="timed rounds per configuration; the median is reported (default 5)")
    t.add_argument("--json", type=Path, metavar="FILE", help="write every record as JSON (atomically)")
    t.add_argument("--plot", type=Path, metavar="FILE.png", help="plot error against frame time (atomically)")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _gl_options(t)


def _plan_parser(sub) -> None:
    p = sub.add_parser("plan", help="the fastest configuration whose error against the exact sphere stays under a bound")
    p.add_argument("scene", type=Path)
    p.add_argument("--max-error", required=True, metavar="E", help="the bound on the error")
    p.add_argument("--metric", choices=("rms", "max", "flip"), default="rms", help="which error (default rms)")
    p.add_argument("--over", choices=("image", "both"), default="image",
                   help="the error over the image, silhouette pixels counted (default), or over the pixels "
                        "both cover")
    p.add_argument("--models", metavar="LIST", help="candidate shading models (default: flat, gouraud, phong)")
    p.add_argument("--levels", metavar="LIST", help="candidate icosphere levels (default: 0 to 7)")
    p.add_argument("--backends", metavar="LIST", help="candidate backends (default: gpu, cpu-float32, cpu-float64)")
    p.add_argument("--repeats", metavar="N", help="timed rounds per candidate (default 5)")
    p.add_argument("--no-cache", action="store_true", help="measure everything again and cache nothing")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument("--mesh-dir", type=Path, action="append", default=[], metavar="DIR",
                   help="a folder OBJ meshes may also come from")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _gl_options(p)


def cmd_render(args: argparse.Namespace) -> int:
    from phongref import api
    from phongref.cpu_ref.output import check_output_path

    scene = apply_overrides(load_scene(args.scene, args.mesh_dir), args)
    check_output_path(args.output)
    if args.backend == "cpu" and (args.vert or args.frag):
        raise InputError("--vert/--frag: user shaders need --backend gpu")
    if args.backend == "cpu" and scene.uniforms:
        from phongref.cpu_ref.programs import program_class

        if not program_class(scene.shading.model).source:
            # the built-in models take none of a scene's uniforms; only user GLSL stages (GPU) read them
            names = ", ".join(name for name, _ in scene.uniforms)
            one = len(scene.uniforms) == 1
            raise InputError(f"{scene.source}: {'uniform' if one else 'uniforms'} {names} "
                             f"{'is' if one else 'are'} given but the shading model {scene.shading.model} "
                             f"declares none; the CPU reference would ignore {'it' if one else 'them'}")
    options = cpu_options(args)
    image = api.render(scene, args.backend, vert=args.vert, frag=args.frag, precision=options.precision,
                       primitive=options.primitive, evaluation=options.evaluation, gl=args.gl,
                       bound=False)  # the EXR carries no bound layer: not computed
    image.save(args.output)
    return EXIT_OK


def scene_paths(args: list[Path]) -> list[Path]:
    """Scene files from the arguments: files as given, folders for their *.toml, and
    glob patterns (``scenes/**/*.toml``, quoted so the shell leaves them alone)."""
    paths: list[Path] = []
    for arg in args:
        if arg.is_dir():
            found = sorted(arg.glob("*.toml"))
            if not found:
                raise InputError(f"{arg}: folder holds no .toml scene files")
            paths.extend(found)
        elif not arg.exists() and any(c in str(arg) for c in "*?["):
            found = sorted(Path(p) for p in glob.glob(str(arg), recursive=True) if p.endswith(".toml"))
            if not found:
                raise InputError(f"{arg}: pattern matches no .toml scene files")
            paths.extend(found)
        else:
            paths.append(arg)
    return paths


def parse_relative(text: str) -> float:
    """``--relative``: a finite number >= 0 (0: absolute only)."""
    return option_number(text, "--relative", positive=False, example="1e-4")


def parse_threshold(text: str) -> float:
    """``--threshold``: a positive finite number."""
    return option_number(text, "--threshold", positive=True, example="1e-3")


def parse_unverifiable(text: str) -> float:
    """``--unverifiable-above``: a positive finite number (a fraction of max(1, |CPU value|))."""
    return option_number(text, "--unverifiable-above", positive=True, example="0.0039")


def coverage_rule(min_coverage: int | None, allow_empty: bool) -> int:
    """The minimum covered pixels from ``--min-coverage`` and ``--allow-empty`` (0: no rule)."""
    from phongref.validate import compare

    if allow_empty:
        if min_coverage is not None:
            raise InputError("--allow-empty: cannot be combined with --min-coverage; give one of them")
        return 0
    if min_coverage is None:
        return compare.DEFAULT_MIN_COVERAGE
    if min_coverage < 1:
        raise InputError(f"--min-coverage: expected 1 or more pixels, got {min_coverage}; "
                         "use --allow-empty to accept empty frames")
    return min_coverage


def parse_timeout(value: float | None) -> float | None:
    """``--timeout``: seconds >= 0 (None: the default; 0: no limit, returned as None)."""
    from phongref.validate.check import DEFAULT_TIMEOUT_S

    value = DEFAULT_TIMEOUT_S if value is None else value
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"--timeout: expected seconds >= 0 (0: no limit), got {value!r}")
    return value or None


def check_settings(args: argparse.Namespace) -> CheckSettings:
    """``check``'s options, checked before anything renders, as the run's settings."""
    from phongref.validate import ci, compare
    from phongref.validate.check import CheckSettings

    if args.jobs < 1:
        raise InputError(f"--jobs: expected 1 or more worker processes, got {args.jobs}")
    if args.update and not args.references:
        raise InputError("--update: needs --references DIR")
    if args.cluster is not None:
        from phongref.validate.cluster import parse_address
        parse_address(args.cluster)
        if args.jobs != 1:
            raise InputError("--cluster: the cluster's workers replace --jobs; give one of them")
    threshold = compare.DEFAULT_THRESHOLD if args.threshold is None else parse_threshold(args.threshold)
    # The derived bound unless a number is given: --threshold alone is absolute only.
    relative = parse_relative(args.relative) if args.relative is not None else (
        None if args.threshold is None else 0.0)
    min_coverage = coverage_rule(args.min_coverage, args.allow_empty)
    timeout = parse_timeout(args.timeout)
    junit = ci.check_junit_path(args.junit_xml) if args.junit_xml else None
    if args.no_cpu and not args.references:
        raise InputError("--no-cpu: needs --references DIR; without the CPU reference only stored references "
                         "check anything")
    return CheckSettings(gl=args.gl, options=cpu_options(args), vert=args.vert, frag=args.frag, threads=args.threads,
                         jobs=args.jobs, cluster=args.cluster, timeout=timeout, threshold=threshold,
                         relative=relative, min_coverage=min_coverage, references=args.references,
                         update=args.update, cpu_checked=not args.no_cpu, report=args.report, junit_xml=junit,
                         json=args.json, quiet=args.quiet,
                         unverifiable=compare.UNVERIFIABLE if args.unverifiable_above is None
                         else parse_unverifiable(args.unverifiable_above),
                         allow_unverified=args.allow_unverified)


def cmd_check(args: argparse.Namespace) -> int:
    from phongref.validate import check

    paths = scene_paths(args.scenes)
    scenes = [apply_overrides(load_scene(p, args.mesh_dir), args) for p in paths]  # all validated before rendering
    largest = max(scenes, key=lambda s: s.image.width * s.image.height)
    # one case at a time is rendered, on the CPU side in each of --jobs workers
    limits.check_frame_memory(largest.image.width, largest.image.height, frames=max(1, args.jobs))
    return check.main(check_settings(args), paths, scenes)


def cmd_watch(args: argparse.Namespace) -> int:
    from phongref import watch

    load = lambda: apply_overrides(load_scene(args.scene), args)  # noqa: E731 - read again on every run
    apply_overrides(Scene(), args)  # the options themselves are checked before anything runs
    sweep = watch.Sweep.parse(args.sweep) if args.sweep else None
    session = watch.Session(args.scene, load, args.output, args.vert, args.frag, cpu_options(args), args.gl, sweep,
                            echo=lambda line: print(line, flush=True))
    return watch.watch(session, runs=1 if args.once else None)


def cmd_demos(args: argparse.Namespace) -> int:
    from phongref.seed import demos

    demos.write_demos(args.output, args.backend, parse_size(args.size), args.gl, quiet=args.quiet)
    return EXIT_OK


def cmd_doctor(args: argparse.Namespace) -> int:
    from phongref.gpu import context

    lines, ok = context.doctor(catalogue=True if args.known_failures else None)
    print("\n".join(lines))
    return EXIT_OK if ok else EXIT_UNUSABLE


def cmd_tradeoff(args: argparse.Namespace) -> int:
    from phongref.study import commands

    return commands.tradeoff(args)


def cmd_plan(args: argparse.Namespace) -> int:
    from phongref.study import commands

    return commands.plan(args)


COMMANDS = {"render": cmd_render, "check": cmd_check, "watch": cmd_watch, "demos": cmd_demos, "doctor": cmd_doctor,
            "tradeoff": cmd_tradeoff, "plan": cmd_plan}


def os_error_message(exc: OSError) -> str:
    """One line for an OSError: the file or folder, what failed (``strerror``), and a hint where one helps."""
    where = ": ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    reason = exc.strerror or str(exc)
    hint = {errno.ENOSPC: "free some space or write elsewhere", errno.EROFS: "write elsewhere",
            errno.EACCES: "check the folder's permissions", errno.EPERM: "check the folder's permissions"}
    text = f"{where}: {reason}" if where else reason
    return text + (f"; {hint[exc.errno]}" if exc.errno in hint else "")


@contextlib.contextmanager
def _search_folders(args: argparse.Namespace):
    """--include-dir and --mesh-dir join their variables while the command runs: every stage
    (and every --jobs worker) reads them there; afterwards the variables are as they were."""
    saved = {v: os.environ.get(v) for v in (INCLUDE_PATH_ENV, MESH_PATH_ENV)}
    try:
        for variable, folders in ((INCLUDE_PATH_ENV, getattr(args, "include_dir", [])),
                                  (MESH_PATH_ENV, getattr(args, "mesh_dir", []))):
            if folders:
                given = [str(f) for f in folders] + [p for p in (saved[variable] or "").split(os.pathsep) if p]
                os.environ[variable] = os.pathsep.join(given)
        yield
    finally:
        for variable, value in saved.items():
            if value is None:
                os.environ.pop(variable, None)
            else:
                os.environ[variable] = value


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return exc.code if isinstance(exc.code, int) else EXIT_OK
        reuse_freed_memory()
        if hasattr(args, "threads"):  # render, check, demos: the thread settings are checked before anything runs
            threads.from_environment()
            threads.set_threads(args.threads)
        # SIGTERM raises, like Ctrl-C, so that temporary files are removed on the way out
        with _search_folders(args), signals.stop_signals_raise():
            return COMMANDS[args.command](args)
    except (InputError, OSError, MemoryError) as exc:
        if debug:
            raise
        if isinstance(exc, UsageError):
            message = str(exc)
        elif isinstance(exc, OSError):
            message = f"phongref: {os_error_message(exc)}"
        elif isinstance(exc, MemoryError):
            message = "phongref: out of memory; render a smaller image (--size) or fewer scenes at a time"
        else:
            message = f"phongref: {exc}"
        print(terminal.one_line(message), file=sys.stderr)
        return EXIT_UNUSABLE
    except KeyboardInterrupt:
        return 130
    except signals.Terminated:
        return 128 + signal.SIGTERM


if __name__ == "__main__":
    sys.exit(main())
