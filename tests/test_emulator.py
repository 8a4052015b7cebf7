"""check's verdict on conformant GPUs other than llvmpipe, emulated (scripts/study/conformant*.py).

The built-in programs' float32 arithmetic is replayed with each operation
moved within its GLSL allowance (up, down, random, towards the worst sign; FMA
contraction on and off; the specification's division-based normalize) and the
interpolated varyings moved by 10u.  Such a frame is one some conformant GPU
may render: check must pass it (no false failure) on the agreement suite and
on 500 generated scenes, its error must stay within the float32 bound (the
floor aside), and the wrong shaders of issue 17 must fail.  The comparison is
check's own (``cases.render_cpu``, ``cases.compare_case``), so it is made
with the per-pixel bound once the reference carries one.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from phongref.cpu_ref import pipeline
from phongref.validate import compare
from study import conformant, conformant_suite
from study.conformant_ops import ARITHMETICS, INTERPOLATION, MODES, Arithmetic, Ops, ulp32
from tolerances import EMULATOR_NEAREST_TOL

SIZE = 24  # small frames: the emulator's cost is per operation, not per pixel
GENERATED = 500

# Today's threshold is frame-level (one allowance per channel for the whole frame):
# the issue's wrong shaders that hide under it pass until the verdict is per pixel.  Not
# strict: with the verdict's UNVERIFIED and the frame-level bound as its image, some of
# them stop passing before the reference carries its own bound image.
PER_PIXEL_VERDICT = conformant.per_pixel_bound() and "bound" in inspect.signature(compare.compare).parameters
frame_level_passes_it = pytest.mark.xfail(
    not PER_PIXEL_VERDICT, strict=False,
    reason="the frame-level float32 allowance passes it (issue 17); fails once compare takes the per-pixel bound")


_verdict = conformant_suite.verdict_of


# --- the operations -----------------------------------------------------------

def _ops(mode: str, **kw) -> Ops:
    return Ops(Arithmetic(mode, **kw), np.random.default_rng(1))


X = np.random.default_rng(0).uniform(0.05, 4.0, 2000).astype(np.float32)
Y = np.random.default_rng(1).uniform(0.05, 4.0, 2000).astype(np.float32)
OPERATIONS = {  # name: (evaluate, exact in float64, allowance)
    "div": (lambda o: o.div(o.input(X), o.input(Y)), X / Y.astype(np.float64), lambda e: 2.5 * ulp32(e)),
    "inversesqrt": (lambda o: o.inversesqrt(o.input(X)), 1 / np.sqrt(X.astype(np.float64)), lambda e: 2 * ulp32(e)),
    "log": (lambda o: o.log(o.input(X)), np.log(X.astype(np.float64)),
            lambda e: np.where((X >= 0.5) & (X <= 2), 2.0**-21, 3 * ulp32(e))),
    "exp": (lambda o: o.exp(o.input(X)), np.exp(X.astype(np.float64)), lambda e: (3 + 2 * X) * ulp32(e)),
    "exp2": (lambda o: o.exp2(o.input(-X)), np.exp2(-X.astype(np.float64)), lambda e: (3 + 2 * X) * ulp32(e)),
    "interpolated": (lambda o: o.interpolated(o.input(X)), X.astype(np.float64), lambda e: INTERPOLATION * e),
}


@pytest.mark.parametrize("mode", [m for m in MODES if not m.startswith("worst")])
@pytest.mark.parametrize("name", OPERATIONS)
def test_each_operation_stays_within_its_allowance_and_goes_where_the_mode_says(name, mode):
    evaluate, exact, allowance = OPERATIONS[name]
    got = evaluate(_ops(mode)).v.astype(np.float64)
    assert got.dtype == np.float64 and np.all(np.abs(got - exact) <= allowance(exact))
    if mode == "up":
        assert np.all(got >= exact) and np.mean(got - exact > 0.5 * allowance(exact)) > 0.9
    elif mode == "down":
        assert np.all(got <= exact) and np.mean(exact - got > 0.5 * allowance(exact)) > 0.9
    elif mode == "nearest":
        assert np.array_equal(got, exact.astype(np.float32))  # correctly rounded
    else:
        assert np.mean(got > exact) > 0.3 and np.mean(got < exact) > 0.3


def test_a_mul_add_is_rounded_once_under_contraction_and_twice_without():
    a, b, c = X, Y, -np.float32(1.0)
    fused = _ops("nearest", fma=True).muladd(a, b, c).v
    split = _ops("nearest").muladd(a, b, c).v
    exact = a.astype(np.float64) * b + c
    assert np.array_equal(fused, exact.astype(np.float32))
    assert np.array_equal(split, (a * b).astype(np.float32) + c) and np.any(fused != split)


def test_the_worst_modes_move_each_operation_the_way_that_moves_the_result():
    # exp(-x / y): up on the division moves the result down; worst+ moves it up.
    def f(o):
        return [o.exp(-(o.input(X) / o.input(Y)))]
    first = Ops(Arithmetic("worst+"), tape=True)
    signs = first.backward(f(first))
    up = f(Ops(Arithmetic("worst+"), signs=signs))[0].v.astype(np.float64)
    down = f(Ops(Arithmetic("worst-"), signs=signs))[0].v.astype(np.float64)
    exact = np.exp(-(X.astype(np.float64) / Y))
    assert np.all(signs[0] < 0) and np.all(signs[1] > 0)  # d/d(quotient) < 0, d/d(exp) > 0
    assert np.all(up >= exact) and np.all(down <= exact)
    assert np.all(up >= f(_ops("up"))[0].v)


# --- the emulated programs ------------------------------------------------------

def _scene(case: str, model: str = "phong"):
    return conformant_suite.suite_scene(case, model, size=SIZE)


@pytest.mark.parametrize("model", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("case", ["demo_A", "demo_E", "blinn", "two_lights", "colour_material", "colour_lights"])
def test_correctly_rounded_the_emulator_is_the_float32_pipeline(case, model):
    # The same program, operation for operation: only the transcendentals differ (the
    # emulator's correctly rounded, the CPU reference's numba float32 ones, an ULP or two).
    scene = _scene(case, model)
    prepared = pipeline.prepare(scene)
    emulated = conformant.emulated_frame(prepared, Arithmetic("nearest"))
    plain = pipeline.render(prepared, conformant.FLOAT32)
    assert np.array_equal(emulated.covered, plain.covered)
    assert np.max(np.abs(emulated.rgb - np.asarray(plain.rgb, np.float64))) <= EMULATOR_NEAREST_TOL


def test_the_worst_modes_move_the_frame_up_and_down():
    prepared = pipeline.prepare(_scene("colour_material"))
    nearest, up, down = (np.asarray(conformant.emulated_frame(prepared, Arithmetic(m)).rgb, np.float64)
                         for m in ("nearest", "worst+", "worst-"))
    lit = nearest > 0.05
    assert np.mean(up[lit] > nearest[lit]) > 0.95 and np.mean(down[lit] < nearest[lit]) > 0.95


# --- (a) no false failure ---------------------------------------------------------

@pytest.fixture(scope="module")
def agreement(tmp_path_factory):
    """The agreement suite's summary per emulated GPU: every case (the seed's demos A to H
    among them), model and interpolation at SIZE, every emulated GPU."""
    tally = conformant_suite.Tally()
    for i, (name, scene) in enumerate(conformant_suite.agreement_scenes(tmp_path_factory.mktemp("suite"), SIZE)):
        tally.add(name, conformant_suite.measure(scene, seed=i))
    return tally.summary()


def test_no_false_failure_on_the_agreement_suite(agreement):
    assert all(s["false_failures"] == s["unverified"] == 0 for s in agreement.values()), \
        {k: s["failing"] for k, s in agreement.items()}
    assert {label: s["cases"] for label, s in agreement.items()} == {a.label: 126 for a in ARITHMETICS}


def test_the_emulated_error_stays_within_the_float32_bound_on_the_agreement_suite(agreement):
    # The bound is derived for normalize as v * inversesqrt(dot(v, v)); the specification's
    # v / length(v) may exceed it (by 1.2x measured under the frame-level bound), within the floor.
    within = {label: s["error_over_allowance"] for label, s in agreement.items() if "div" not in label}
    assert all(s["max"] <= 1.0 for s in within.values()), within


def _generated_arithmetics(index: int) -> list[Arithmetic]:
    """Every perturbation mode, FMA contraction on every other scene, the worst sign
    alternating up and down every two: each scene renders four GPUs."""
    fma = index % 2 == 1
    worst = "worst+" if index // 2 % 2 == 0 else "worst-"
    return [Arithmetic(m, fma=fma) for m in ("up", "down", "random", worst)]


def test_no_false_failure_on_500_generated_scenes():
    failed = []
    for i, (name, scene) in enumerate(conformant_suite.generated_scenes(GENERATED, SIZE)):
        for label, o in conformant_suite.measure(scene, _generated_arithmetics(i), seed=i).items():
            if o.verdict != "PASS":
                failed.append(f"{name} {label}: {'; '.join(o.reasons)}")
    assert not failed, "\n".join(failed)


# Issue 17, item 7, the placements where an emulated GPU exceeds today's frame-level
# allowance beyond the floor (1 to 4 pixels, up to 5.9e-3 at 48x48): the error of float32's
# P at d = 400, relative to |light - P| = 0.01 to 0.05, which the frame-level bound omits.
FAR_FALSE_FAILURES = [(400.0, 0.01, (0.0, 0.0)), (400.0, 0.01, (0.2, 0.1)), (400.0, 0.05, (0.2, 0.1))]


@frame_level_passes_it.with_args(reason="the frame-level allowance omits P's rounding at its magnitude (issue 17, "
                                        "item 7): a false failure until compare takes the per-pixel bound")
@pytest.mark.parametrize("d, height, offset", FAR_FALSE_FAILURES)
def test_no_false_failure_with_the_model_far_from_the_origin_and_the_light_close(d, height, offset):
    # Where float32 cannot resolve the light's direction, UNVERIFIED is an answer; FAIL is not.
    scene = conformant_suite.far_scene(d, height, offset)
    outcomes = conformant_suite.measure(scene, [Arithmetic("worst+"), Arithmetic("worst-")])
    assert all(o.verdict != "FAIL" for o in outcomes.values()), {k: o.reasons for k, o in outcomes.items()}


# --- (c) the wrong shaders of the issue fail ---------------------------------------------

def _frames(scene, arithmetic=Arithmetic("worst+")):
    """(the reference, the emulated GPU's frame); the reference rendered once per scene."""
    key = (repr(scene), arithmetic)
    if key not in _FRAMES:
        prepared = pipeline.prepare(scene)
        cpu = _REFERENCES.get(repr(scene)) or _REFERENCES.setdefault(repr(scene), conformant.reference(prepared))
        _FRAMES[key] = cpu, conformant.emulated_frame(prepared, arithmetic)
    return _FRAMES[key]


_FRAMES: dict = {}
_REFERENCES: dict = {}


WRONG = conformant_suite.WRONG_SHADERS
# Those today's frame-level allowance passes (issue 17); the others fail already.
HIDDEN_BY_THE_FRAME_LEVEL_ALLOWANCE = {name for name in WRONG if "green" not in name}


@pytest.mark.parametrize("arithmetic", [Arithmetic("random"), Arithmetic("worst+"), Arithmetic("worst-", fma=True)],
                         ids=lambda a: a.label)
@pytest.mark.parametrize("name", [n for n in WRONG if "black" not in n])
def test_the_emulated_gpus_pass_the_wrong_shaders_scenes(name, arithmetic):
    # Never FAIL; UNVERIFIED where the bound is too wide to show an error (the pixels the
    # red light of Ip 1000 grazes; with the frame-level bound, every scene here).
    scene, _ = conformant_suite.wrong_shader(name, SIZE)
    cpu, gpu = _frames(scene, arithmetic)
    assert _verdict(conformant.verdict(scene, gpu, cpu)) in ("PASS", "UNVERIFIED")


@pytest.mark.parametrize("name", [pytest.param(n, marks=frame_level_passes_it)
                                  if n in HIDDEN_BY_THE_FRAME_LEVEL_ALLOWANCE else n for n in WRONG])
def test_the_wrong_shaders_of_the_issue_do_not_pass(name):
    # Black at large n: the float32 GPU cannot resolve such exponents, so UNVERIFIED is
    # an answer there; PASS is not.  The others are plainly wrong: FAIL.
    scene, alter = conformant_suite.wrong_shader(name, SIZE)
    cpu, gpu = _frames(scene)
    got = _verdict(conformant.verdict(scene, conformant_suite.altered(gpu, alter(np.asarray(gpu.rgb, np.float64))), cpu))
    assert got != "PASS" if "black" in name else got == "FAIL"


@pytest.mark.parametrize("arithmetic", [Arithmetic("nearest"), Arithmetic("worst+"), Arithmetic("worst-")],
                         ids=lambda a: a.label)
@pytest.mark.parametrize("channel", [0, 1, 2], ids=compare.CHANNELS)
@pytest.mark.parametrize("case", ["colour_material", "colour_lights", "red_light"])
def test_twice_the_threshold_in_one_channel_fails_and_half_the_floor_passes(case, channel, arithmetic):
    # The threshold at each pixel and channel is the floor plus the float32 allowance
    # (the per-pixel bound where the reference carries one): a shader off by twice it
    # fails at every pixel off the edges; off by half the floor, within it, changes
    # nothing (PASS, or UNVERIFIED where the bound is too wide to show an error, as it is
    # under the red light, Ip (1000, 1, 1), whose R allowance exceeds the floor).
    if case == "red_light":
        scene, _ = conformant_suite.wrong_shader("green +0.006 under Ip (1000, 1, 1), n = 100", SIZE)
    else:
        scene = _scene(case)
    cpu, gpu = _frames(scene, arithmetic)
    allowance = conformant.allowance(scene, cpu)[..., channel]
    interior = int(np.count_nonzero(cpu.frame.covered & ~cpu.edge))
    right = _verdict(conformant.verdict(scene, gpu, cpu))
    assert right in ("PASS", "UNVERIFIED")
    for wrong, expected in ((2 * (compare.DEFAULT_THRESHOLD + allowance), "FAIL"),
                            (0.5 * compare.DEFAULT_THRESHOLD, right)):
        rgb = np.array(gpu.rgb, np.float64)
        rgb[..., channel] += wrong
        c = conformant.verdict(scene, conformant_suite.altered(gpu, rgb), cpu)
        assert _verdict(c) == expected, c.reasons
        if expected == "FAIL":
            assert c.nfail >= interior
