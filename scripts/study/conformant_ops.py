"""float32 arithmetic as a GLSL-conformant GPU may do it: each operation at the edge of its allowance.

The GLSL precision rules (GLSL 4.x "Range and Precision") leave a GPU free to
round within an allowance per operation: + - * correctly rounded (and a * b + c
either as two correctly rounded operations or as one, FMA contraction),
inversesqrt 2 ULP, a / b 2.5 ULP, log and log2 3 ULP outside [0.5, 2] and an
absolute 2^-21 inside, exp and exp2 (3 + 2|x|) ULP, pow(x, y) inherited from
exp2(y * log2(x)).  llvmpipe uses little of that freedom; other GPUs use more.
:class:`Ops` replays a program's float32 operations on numpy arrays with each
result moved within its allowance as an :class:`Arithmetic` says:

- ``nearest``: every operation correctly rounded (transcendentals too);
- ``up`` / ``down``: every operation with an allowance as far up (towards
  +inf) or down as it allows;
- ``random``: a uniformly random fraction of the allowance, either way, per
  operation and element, from a seeded stream;
- ``worst+`` / ``worst-``: each operation moved in the direction that moves
  the program's result (the sum of its channels) up, or down: the signs come
  from a first, correctly rounded evaluation and its derivatives (a tape,
  replayed backwards), and a second evaluation applies them.

The interpolation of a varying (perspective-correct weights, a sum) may move
it by 10u relative (:data:`INTERPOLATION`, the derivation in
``phongref.validate.bounds``); :meth:`Ops.interpolated` moves a value by that
as the mode says.  Exact values are computed in float64 from the float32
inputs, then moved and rounded to float32 towards the exact value, so a
result never leaves its allowance; FMA contraction rounds a * b + c once (the
product is exact in float64; the sum's float64 rounding is 2^-29 of a
float32 step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phongref.cpu_ref.float32 import U

MODES = ("nearest", "up", "down", "random", "worst+", "worst-")
INTERPOLATION = 10 * U  # relative, an interpolated varying
INVERSESQRT_ULP = 2.0
DIVISION_ULP = 2.5
LOG_ULP = 3.0  # outside [0.5, 2]
LOG_ABSOLUTE = 2.0 ** -21  # inside [0.5, 2]


@dataclass(frozen=True)
class Arithmetic:
    """How an emulated GPU rounds.

    mode : one of MODES
    fma : bool          a * b + c contracted (rounded once) where a compiler may contract it
    normalize : str     "inversesqrt": normalize(v) = v * inversesqrt(dot(v, v)), what GPUs
                        compile; "division": v / length(v), length = 1 / inversesqrt(dot(v, v)),
                        the specification's own definition and the loosest it allows
    seed : int          the random mode's stream
    """

    mode: str = "nearest"
    fma: bool = False
    normalize: str = "inversesqrt"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.normalize not in ("inversesqrt", "division"):
            raise ValueError(f"normalize must be 'inversesqrt' or 'division', got {self.normalize!r}")

    @property
    def label(self) -> str:
        parts = [self.mode]
        if self.fma:
            parts.append("fma")
        if self.normalize == "division":
            parts.append("div-normalize")
        return "-".join(parts)


# The emulated GPUs the tests and the study run: every mode without contraction, the
# correctly rounded, random and adversarial ones with it, and the specification's
# division-based normalize (the widest normalize it allows) at random and worst.
ARITHMETICS = (
    Arithmetic("nearest"), Arithmetic("nearest", fma=True),
    Arithmetic("up"), Arithmetic("down"),
    Arithmetic("random"), Arithmetic("random", fma=True),
    Arithmetic("worst+"), Arithmetic("worst-"), Arithmetic("worst+", fma=True),
    Arithmetic("random", normalize="division"), Arithmetic("worst+", normalize="division"),
)


def ulp32(exact: np.ndarray) -> np.ndarray:
    """The float32 ULP at each exact value (the gap between float32 numbers of its binade;
    2^-149, the subnormals' gap, below 2^-126 and at 0)."""
    exact = np.asarray(exact, np.float64)
    _, e = np.frexp(exact)
    ulp = np.ldexp(1.0, np.maximum(e - 24, -149).astype(np.int32))
    return np.where(exact == 0, 2.0 ** -149, ulp)


def _towards(r: np.ndarray, exact: np.ndarray, allowance: np.ndarray) -> np.ndarray:
    """float32 r, stepped once towards ``exact`` where rounding put it past the allowance."""
    out = np.abs(r.astype(np.float64) - exact) > allowance
    if out.any():
        r = r.copy()
        r[out] = np.nextafter(r[out], exact[out].astype(np.float32))
    return r


class F:
    """A float32 value (scalar or (N,) array) in an :class:`Ops` evaluation; ``node`` its tape entry."""

    __slots__ = ("v", "node", "ops")
    __array_ufunc__ = None  # numpy scalars and arrays defer to F's reflected operators

    def __init__(self, v, node, ops):
        self.v, self.node, self.ops = v, node, ops

    def __add__(self, o):
        return self.ops.add(self, o)

    def __radd__(self, o):
        return self.ops.add(o, self)

    def __sub__(self, o):
        return self.ops.sub(self, o)

    def __rsub__(self, o):
        return self.ops.sub(o, self)

    def __mul__(self, o):
        return self.ops.mul(self, o)

    def __rmul__(self, o):
        return self.ops.mul(o, self)

    def __truediv__(self, o):
        return self.ops.div(self, o)

    def __rtruediv__(self, o):
        return self.ops.div(o, self)

    def __neg__(self):
        return self.ops.neg(self)

    def __gt__(self, o):
        return np.asarray(self.v > self.ops.value(o))

    def __lt__(self, o):
        return np.asarray(self.v < self.ops.value(o))


class Ops:
    """One evaluation of a program's float32 operations under an :class:`Arithmetic`.

    Run it under ``np.errstate(all="ignore")``: lanes a selection drops (a division by
    a zero magnitude, the log of 0) compute inf and NaN, as a GPU's do.

    signs : list of arrays, optional   the worst modes' second evaluation: each
                                       perturbed operation's direction, in order
    tape : bool                        record every operation and its partial
                                       derivatives (the worst modes' first evaluation)
    """

    def __init__(self, arithmetic: Arithmetic, rng: np.random.Generator | None = None,
                 signs: list | None = None, tape: bool = False) -> None:
        self.a = arithmetic
        self.rng = rng if rng is not None else np.random.default_rng(arithmetic.seed)
        self.signs = signs
        self.parents: list | None = [] if tape else None
        self.sites: list[int] = []  # tape node of each perturbed operation, in order
        self.count = 0  # perturbed operations so far

    # -- values and the tape --------------------------------------------------
    def value(self, x):
        return x.v if isinstance(x, F) else np.float32(x)

    def const(self, x) -> F:
        return F(np.float32(x) if np.isscalar(x) else np.asarray(x, np.float32), None, self)

    def input(self, x) -> F:
        """A float32 input (an attribute, a varying): a tape leaf."""
        return self._new(np.asarray(x, np.float32), list)

    def _new(self, v, parents) -> F:
        """A result; ``parents`` () -> [(operand, partial derivative)], called only when taping."""
        if self.parents is None:
            return F(v, None, self)
        self.parents.append([(p.node, d) for p, d in parents() if isinstance(p, F) and p.node is not None])
        return F(v, len(self.parents) - 1, self)

    def backward(self, outputs: list[F]) -> list[np.ndarray]:
        """d(sum of outputs)/d(each perturbed operation's result), in site order."""
        grads: list = [None] * len(self.parents)
        for o in outputs:
            if o.node is not None:
                grads[o.node] = np.ones_like(o.v, np.float64) if grads[o.node] is None else grads[o.node] + 1
        for i in range(len(self.parents) - 1, -1, -1):
            g = grads[i]
            if g is None:
                continue
            for p, d in self.parents[i]:
                if isinstance(d, float):
                    c = g if d == 1.0 else g * d
                else:
                    c = g * d
                    finite = np.isfinite(c)  # a lane a selection dropped: inf * 0
                    if not finite.all():
                        c = np.where(finite, c, 0.0)
                grads[p] = c if grads[p] is None else grads[p] + c
        return [np.zeros(1) if grads[s] is None else grads[s] for s in self.sites]

    # -- how far a perturbed operation moves -----------------------------------
    def _direction(self, shape) -> np.ndarray | float:
        mode = self.a.mode
        k = self.count
        self.count += 1
        if mode == "nearest":
            return 0.0
        if mode == "up":
            return 1.0
        if mode == "down":
            return -1.0
        if mode == "random":
            return self.rng.uniform(-1.0, 1.0, size=shape)
        if self.signs is None:  # the worst modes' first evaluation: correctly rounded
            return 0.0
        return np.where(self.signs[k] >= 0, 1.0, -1.0) * (1.0 if mode == "worst+" else -1.0)

    def _perturbed(self, exact: np.ndarray, allowance: np.ndarray, parents) -> F:
        """The float32 result of an operation whose exact value is ``exact`` (float64), moved
        within ``allowance`` (absolute, float64) as the mode says; a site of the tape."""
        exact = np.asarray(exact, np.float64)
        t = self._direction(exact.shape)
        r = np.asarray((exact + t * allowance).astype(np.float32))
        r = _towards(r, exact, allowance)
        out = self._new(r, parents)
        if self.parents is not None:
            self.sites.append(out.node)
        return out

    # -- + - * (correctly rounded) and their contraction -----------------------
    def add(self, a, b) -> F:
        return self._new(np.asarray(self.value(a) + self.value(b)), lambda: [(a, 1.0), (b, 1.0)])

    def sub(self, a, b) -> F:
        return self._new(np.asarray(self.value(a) - self.value(b)), lambda: [(a, 1.0), (b, -1.0)])

    def neg(self, a) -> F:
        return self._new(np.asarray(-self.value(a)), lambda: [(a, -1.0)])

    def mul(self, a, b) -> F:
        va, vb = self.value(a), self.value(b)
        return self._new(np.asarray(va * vb), lambda: [(a, np.asarray(vb, np.float64)), (b, np.asarray(va, np.float64))])

    def muladd(self, a, b, c) -> F:
        """a * b + c: rounded once under FMA contraction, else twice."""
        if not self.a.fma:
            return self.add(self.mul(a, b), c)
        va, vb, vc = (np.asarray(self.value(x), np.float64) for x in (a, b, c))
        return self._new(np.asarray((va * vb + vc).astype(np.float32)), lambda: [(a, vb), (b, va), (c, 1.0)])

    # -- the operations with an allowance --------------------------------------
    def div(self, a, b) -> F:
        """a / b, 2.5 ULP."""
        va, vb = (np.asarray(self.value(x), np.float64) for x in (a, b))
        exact = va / vb
        return self._perturbed(exact, DIVISION_ULP * ulp32(exact), lambda: [(a, 1.0 / vb), (b, -exact / vb)])

    def inversesqrt(self, x) -> F:
        """1 / sqrt(x), 2 ULP."""
        vx = np.asarray(self.value(x), np.float64)
        exact = 1.0 / np.sqrt(vx)
        return self._perturbed(exact, INVERSESQRT_ULP * ulp32(exact), lambda: [(x, -0.5 * exact / vx)])

    def _log_allowance(self, vx, exact, scale=1.0):
        inside = (vx >= 0.5) & (vx <= 2.0)
        return np.where(inside, LOG_ABSOLUTE * scale, LOG_ULP * ulp32(exact))

    def log(self, x) -> F:
        """Natural log: 3 ULP outside [0.5, 2], 2^-21 absolute inside."""
        vx = np.asarray(self.value(x), np.float64)
        exact = np.log(vx)
        return self._perturbed(exact, self._log_allowance(vx, exact), lambda: [(x, 1.0 / vx)])

    def log2(self, x) -> F:
        """log2: 3 ULP outside [0.5, 2], 2^-21 absolute inside."""
        vx = np.asarray(self.value(x), np.float64)
        exact = np.log2(vx)
        return self._perturbed(exact, self._log_allowance(vx, exact), lambda: [(x, 1.0 / (vx * np.log(2.0)))])

    def exp(self, x) -> F:
        """e^x, (3 + 2|x|) ULP."""
        vx = np.asarray(self.value(x), np.float64)
        exact = np.exp(vx)
        return self._perturbed(exact, (3.0 + 2.0 * np.abs(vx)) * ulp32(exact), lambda: [(x, exact)])

    def exp2(self, x) -> F:
        """2^x, (3 + 2|x|) ULP."""
        vx = np.asarray(self.value(x), np.float64)
        exact = np.exp2(vx)
        return self._perturbed(exact, (3.0 + 2.0 * np.abs(vx)) * ulp32(exact), lambda: [(x, exact * np.log(2.0))])

    def pow(self, x, y) -> F:
        """pow(x, y) as exp2(y * log2(x)): each step within its own allowance."""
        return self.exp2(self.mul(y, self.log2(x)))

    def interpolated(self, x) -> F:
        """An interpolated varying, moved by up to :data:`INTERPOLATION` relative."""
        vx = np.asarray(self.value(x), np.float64)
        return self._perturbed(vx, INTERPOLATION * np.abs(vx), lambda: [(x, 1.0)])

    # -- selections (exact) ---------------------------------------------------
    def where(self, cond, a, b) -> F:
        cond = np.asarray(cond)
        return self._new(np.asarray(np.where(cond, self.value(a), self.value(b)), np.float32),
                         lambda: [(a, cond.astype(np.float64)), (b, (~cond).astype(np.float64))])

    def abs(self, a) -> F:
        va = self.value(a)
        return self._new(np.asarray(np.abs(va)), lambda: [(a, np.sign(np.asarray(va, np.float64)))])

    def max(self, a, b) -> F:
        first = np.asarray(self.value(a) >= self.value(b))
        return self.where(first, a, b)
