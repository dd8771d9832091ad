r"""Proving a profile positive on the whole rod: interval arithmetic with bisection.

A radius, density or stiffness that is positive at 257 sample points can still dip below zero
between them (`0.5 - exp(-1e7*(s-1.003)^2)` does, over a width of 5e-4). Here a profile is instead
*enclosed*: evaluated on an interval $[s_0, s_1]$ rather than at a point, each operation returns an
interval that contains every value the operation takes there. If the enclosure of $f$ on a box has
a lower end $> 0$ (and an upper end $< \infty$, and nothing undefined on the way, such as the log of
a negative number), then $f > 0$ on the whole box, not only where it was sampled. Boxes that cannot
be decided are cut in half (bisection) until each is decided, or until a point is found where the
profile is not positive (a counterexample), or until the work runs out (unresolved: a profile that
touches zero within rounding, e.g. $(s-1/3)^2$, cannot be proved positive and is refused).

What can be enclosed: the expression language (`jaxrod.io.parse_expression`, walked over its parse
tree, whose literals are the profile's parameters), the built-in families (`Constant`,
`Exponential`, `Sinusoidal`, `Gaussian`, `Polynomial`, `LogSpline`, one rule each), a `Function`
made from an expression, and $B = E\pi R^4/4$ from an enclosable $R$. An arbitrary JAX function
cannot be enclosed (`prove_positive` says so) and has to be checked where it is evaluated.

Rounding: bounds are for the profile as float64 evaluates it. Every arithmetic result is widened
outward by one unit in the last place (IEEE arithmetic is correctly rounded, so that contains the
exact result), every `exp`, `log`, `sin`, ... result by a relative 1e-14 (far more than the few ulps
those functions err by), integer powers by 1e-13, and a subnormal bound to zero (XLA on CPU flushes
subnormal results to zero). A result that is exactly zero is kept (it is zero in the evaluation
too).

Example:
    >>> from jaxrod.io import parse_expression, prove_positive
    >>> prove_positive(parse_expression("0.5 + 0.4*sin(9*s)"), 2.0).proved
    True
    >>> dip = prove_positive(parse_expression("0.5 - exp(-1e7*(s-1.003)^2)"), 2.0)
    >>> dip.kind, round(dip.s, 3)
    ('counterexample', 1.003)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

__all__ = [
    "Interval",
    "Positivity",
    "enclosure",
    "stiffness_enclosure",
    "breakpoints",
    "prove_positive",
]

_REL_FN = 1e-14  # widening of exp, log, sin, ... (relative)
_REL_POW = 1e-13  # widening of integer powers (relative)
_TOL_K = 1e-9  # slack when deciding whether an interval contains an extremum or a pole of sin/tan
_BIG = 2.0**20  # beyond this |x|, sin and cos are bounded by [-1, 1]

MAX_LEVELS = 64
MAX_BOXES = 2**14
SAMPLES = 1025


def _err():
    return np.errstate(all="ignore")


_TINY = np.finfo(np.float64).tiny  # XLA on CPU flushes results below this (subnormals) to zero


def _down(x, rel=0.0):
    """A float no larger than any value within `rel` (relative) and one ulp below `x`, or than
    zero where `x` is subnormal."""
    with _err():
        y = np.nextafter(x - np.abs(x) * rel, -np.inf)
    y = np.where((y > 0) & (y < _TINY), 0.0, y)
    return np.where((x == 0) | ~np.isfinite(x), x, y)


def _up(x, rel=0.0):
    with _err():
        y = np.nextafter(x + np.abs(x) * rel, np.inf)
    y = np.where((y < 0) & (y > -_TINY), 0.0, y)
    return np.where((x == 0) | ~np.isfinite(x), x, y)


@dataclasses.dataclass(frozen=True)
class Interval:
    """Intervals `[lo, hi]`, elementwise over arrays; `bad` marks where the value may be undefined
    (NaN) or the enclosure is not valid (a pole, a division by an interval containing zero)."""

    lo: np.ndarray
    hi: np.ndarray
    bad: np.ndarray

    __array_ufunc__ = None  # `array * Interval` must reach `Interval.__rmul__`, not loop over it

    @staticmethod
    def of(lo, hi=None) -> Interval:
        lo = np.asarray(lo, dtype=np.float64)
        hi = lo if hi is None else np.asarray(hi, dtype=np.float64)
        lo, hi = np.broadcast_arrays(lo, hi)
        return Interval(lo, hi, np.isnan(lo) | np.isnan(hi))

    def _with(self, lo, hi, bad=None) -> Interval:
        bad = self.bad if bad is None else bad
        bad = bad | np.isnan(lo) | np.isnan(hi)
        return Interval(np.where(bad, -np.inf, lo), np.where(bad, np.inf, hi), bad)

    # ---- arithmetic (each result widened by one ulp; exact zeros kept)
    def __neg__(self):
        return Interval(-self.hi, -self.lo, self.bad)

    def __add__(self, other):
        other = _as_interval(other)
        with _err():
            lo, hi = self.lo + other.lo, self.hi + other.hi
        return self._with(_down(lo), _up(hi), self.bad | other.bad)

    __radd__ = __add__

    def __sub__(self, other):
        return self + (-_as_interval(other))

    def __rsub__(self, other):
        return _as_interval(other) + (-self)

    def __mul__(self, other):
        other = _as_interval(other)
        with _err():
            corners = [a * b for a in (self.lo, self.hi) for b in (other.lo, other.hi)]
        lo = _down(np.minimum.reduce(corners))
        hi = _up(np.maximum.reduce(corners))
        return self._with(lo, hi, self.bad | other.bad)

    __rmul__ = __mul__

    def __truediv__(self, other):
        other = _as_interval(other)
        # a denominator that contains zero: infinite or undefined somewhere
        zero = (other.lo <= 0) & (other.hi >= 0)
        with _err():
            corners = [a / b for a in (self.lo, self.hi) for b in (other.lo, other.hi)]
        lo = _down(np.minimum.reduce(corners))
        hi = _up(np.maximum.reduce(corners))
        return self._with(lo, hi, self.bad | other.bad | zero)

    def __rtruediv__(self, other):
        return _as_interval(other) / self

    def contains_zero(self):
        return (self.lo <= 0) & (self.hi >= 0)


def _flushed(x: Interval) -> Interval:
    """`x`, reaching zero where an end is subnormal (XLA may flush it to zero on the way in)."""
    lo = np.where((x.lo > 0) & (x.lo < _TINY), 0.0, x.lo)
    hi = np.where((x.hi < 0) & (x.hi > -_TINY), 0.0, x.hi)
    return Interval(lo, hi, x.bad)


def _as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else _flushed(Interval.of(x))


# --------------------------------------------------------------------------------------------------
# Elementary functions
# --------------------------------------------------------------------------------------------------


def _monotone(fn, x: Interval, rel=_REL_FN, increasing=True) -> Interval:
    with _err():
        a, b = fn(x.lo), fn(x.hi)
    if not increasing:
        a, b = b, a
    return x._with(_down(a, rel), _up(b, rel))


def iexp(x: Interval) -> Interval:
    return _monotone(np.exp, x)


def ilog(x: Interval) -> Interval:
    out = _monotone(np.log, x)
    return out._with(out.lo, out.hi, out.bad | (x.lo < 0))


def isqrt(x: Interval) -> Interval:
    out = _monotone(np.sqrt, x, rel=0.0)
    return out._with(out.lo, out.hi, out.bad | (x.lo < 0))


def isinh(x: Interval) -> Interval:
    return _monotone(np.sinh, x)


def itanh(x: Interval) -> Interval:
    out = _monotone(np.tanh, x)
    return out._with(np.maximum(out.lo, -1.0), np.minimum(out.hi, 1.0))


def icosh(x: Interval) -> Interval:
    with _err():
        a, b = np.cosh(x.lo), np.cosh(x.hi)
    straddle = x.contains_zero()
    lo = np.where(straddle, 1.0, np.minimum(a, b))
    return x._with(_down(lo, _REL_FN), _up(np.maximum(a, b), _REL_FN))


def iabs(x: Interval) -> Interval:
    lo = np.where(x.lo >= 0, x.lo, np.where(x.hi <= 0, -x.hi, 0.0))
    hi = np.maximum(np.abs(x.lo), np.abs(x.hi))
    return x._with(lo, hi)


def _hits(lo, hi, offset, period):
    """Whether [lo, hi] may contain offset + k*period (generous: a false yes only widens)."""
    with _err():
        k = np.ceil((lo - offset) / period - _TOL_K)
        return k * period + offset <= hi + _TOL_K * period


def _trig(fn, x: Interval, max_at: float, min_at: float) -> Interval:
    two_pi = 2 * math.pi
    with _err():
        a, b = fn(x.lo), fn(x.hi)
        wide = (
            ~np.isfinite(x.lo)
            | ~np.isfinite(x.hi)
            | (x.hi - x.lo >= two_pi)
            | (np.maximum(np.abs(x.lo), np.abs(x.hi)) > _BIG)
        )
    lo = np.where(_hits(x.lo, x.hi, min_at, two_pi), -1.0, _down(np.minimum(a, b), _REL_FN))
    hi = np.where(_hits(x.lo, x.hi, max_at, two_pi), 1.0, _up(np.maximum(a, b), _REL_FN))
    lo = np.where(wide, -1.0, np.maximum(lo, -1.0))
    hi = np.where(wide, 1.0, np.minimum(hi, 1.0))
    return x._with(lo, hi, x.bad | ~np.isfinite(x.lo) | ~np.isfinite(x.hi))  # sin(inf) is NaN


def isin(x: Interval) -> Interval:
    return _trig(np.sin, x, math.pi / 2, -math.pi / 2)


def icos(x: Interval) -> Interval:
    return _trig(np.cos, x, 0.0, math.pi)


def itan(x: Interval) -> Interval:
    with _err():
        pole = (
            _hits(x.lo, x.hi, math.pi / 2, math.pi)
            | (x.hi - x.lo >= math.pi)
            | ~np.isfinite(x.lo)
            | ~np.isfinite(x.hi)
        )
    out = _monotone(np.tan, x)
    return out._with(out.lo, out.hi, out.bad | pole)


def ipow_int(x: Interval, n: int) -> Interval:
    """`x ** n` for an integer `n`, as the expression language evaluates it (`1/x**-n` if n < 0)."""
    if n == 0:
        one = np.ones_like(x.lo)
        return Interval(one, one, np.zeros_like(x.bad))  # x**0 is 1 even for NaN
    if n < 0:
        return 1.0 / ipow_int(x, -n)
    with _err():
        a, b = np.power(x.lo, n), np.power(x.hi, n)
    if n % 2:
        lo, hi = a, b
    else:
        lo = np.where(x.lo >= 0, a, np.where(x.hi <= 0, b, 0.0))
        hi = np.maximum(a, b)
    return x._with(_down(lo, _REL_POW), _up(hi, _REL_POW))


def ipow(x: Interval, y: Interval) -> Interval:
    """`x ** y` for a real exponent (`jnp.power`): NaN for a negative base, so `bad` there."""
    safe = Interval(np.where(x.lo > 0, x.lo, 1.0), np.where(x.lo > 0, x.hi, 1.0), x.bad)
    positive = iexp(y * ilog(safe))  # x**y = exp(y log x) where x > 0
    with _err():
        # a base reaching 0 with a positive exponent: 0 <= x**y <= max over the corners
        corner = np.maximum(np.power(x.hi, y.lo), np.power(x.hi, y.hi))
    at_zero = (x.lo == 0) & (y.lo > 0)
    lo = np.where(x.lo > 0, positive.lo, 0.0)
    hi = np.where(x.lo > 0, positive.hi, _up(corner, _REL_POW))
    bad = positive.bad | y.bad | ((x.lo <= 0) & ~at_zero)
    return x._with(lo, hi, bad)


FUNCTIONS: dict[str, Callable[[Interval], Interval]] = {
    "exp": iexp,
    "log": ilog,
    "sin": isin,
    "cos": icos,
    "tan": itan,
    "sinh": isinh,
    "cosh": icosh,
    "tanh": itanh,
    "sqrt": isqrt,
    "abs": iabs,
}


# --------------------------------------------------------------------------------------------------
# Enclosures of profiles
# --------------------------------------------------------------------------------------------------


def _tree(node, s: Interval, params) -> Interval:
    """The parse tree of `jaxrod.io._expr`, evaluated on intervals (mirrors `_expr._evaluate`)."""
    from ._expr import CONSTANTS

    kind = node[0]
    if kind == "num":
        return _flushed(Interval.of(np.full(s.lo.shape, params[node[1]])))
    if kind == "var":
        return _flushed(s)
    if kind == "const":
        return Interval.of(np.full(s.lo.shape, CONSTANTS[node[1]]))
    if kind == "neg":
        return -_tree(node[1], s, params)
    if kind == "sum":
        total = Interval.of(np.zeros(s.lo.shape))
        for op, child in node[1]:
            value = _tree(child, s, params)
            total = total + value if op == "+" else total - value
        return total
    if kind == "prod":
        total = Interval.of(np.ones(s.lo.shape))
        for op, child in node[1]:
            value = _tree(child, s, params)
            total = total * value if op == "*" else total / value
        return total
    if kind == "ipow":
        return ipow_int(_tree(node[1], s, params), node[2])
    if kind == "pow":
        return ipow(_tree(node[1], s, params), _tree(node[2], s, params))
    if kind == "call":
        return FUNCTIONS[node[1]](_tree(node[2], s, params))
    raise AssertionError(node)  # pragma: no cover


def _f(x) -> float:
    return float(np.asarray(x, dtype=np.float64))


def _logspline(profile) -> Callable[[Interval], Interval]:
    y = np.asarray(profile.log_values, dtype=np.float64)
    k = y.shape[0]
    h = _f(profile.length) / (k - 1)
    m2 = np.zeros(k)
    if k > 2:  # the natural spline's second derivatives, as `LogSpline` solves for them
        n = k - 2
        mat = 4.0 * np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1)
        m2[1:-1] = np.linalg.solve(mat, 6.0 * (y[2:] - 2.0 * y[1:-1] + y[:-2]) / h**2)

    def enc(s: Interval) -> Interval:
        # boxes never straddle a knot (see `breakpoints`): the segment of the box's middle
        with _err():
            i = np.clip(np.floor((s.lo + (s.hi - s.lo) / 2) / h), 0, k - 2).astype(int)
        a = s - i * h
        b = h - a
        value = (
            m2[i] * ipow_int(b, 3) / (6 * h)
            + m2[i + 1] * ipow_int(a, 3) / (6 * h)
            + (y[i] / h - m2[i] * h / 6) * b
            + (y[i + 1] / h - m2[i + 1] * h / 6) * a
        )
        return iexp(value)

    return enc


def enclosure(profile) -> Callable[[Interval], Interval] | None:
    """A function from an `Interval` of `s` to an `Interval` containing the profile's values, or
    None when the profile cannot be enclosed (an arbitrary JAX function).

    Args:
        profile: a number, a `jaxrod.io.Expression`, a built-in family (`jaxrod.Constant`,
            `Exponential`, `Sinusoidal`, `Gaussian`, `Polynomial`, `LogSpline`), or a
            `jaxrod.Function` made by `Expression.to_profile()` (its current parameters are used).
    """
    from .. import _profiles as p
    from ._expr import Expression, _Compiled

    if isinstance(profile, bool):
        return None
    if isinstance(profile, (int, float)):
        value = float(profile)
        return lambda s: Interval.of(np.full(s.lo.shape, value))
    if isinstance(profile, Expression):
        tree, params = profile.tree, np.asarray(profile.literals, dtype=np.float64)
        return lambda s: _tree(tree, s, params)
    if isinstance(profile, p.Function) and isinstance(profile.fn, _Compiled):
        tree, params = profile.fn.tree, np.asarray(profile.params, dtype=np.float64)
        return lambda s: _tree(tree, s, params)
    if isinstance(profile, p.Constant):
        value = _f(profile.value)
        return lambda s: Interval.of(np.full(s.lo.shape, value))
    if isinstance(profile, p.Exponential):
        scale, rate, offset = _f(profile.scale), _f(profile.rate), _f(profile.offset)
        return lambda s: scale * iexp(rate * s) + offset
    if isinstance(profile, p.Sinusoidal):
        amp, freq = _f(profile.amplitude), _f(profile.frequency)
        phase, offset = _f(profile.phase), _f(profile.offset)
        return lambda s: amp * (isin(freq * s + phase) + offset)
    if isinstance(profile, p.Gaussian):
        amp, centre, width = _f(profile.amplitude), _f(profile.centre), _f(profile.width)
        slope, offset = _f(profile.slope), _f(profile.offset)

        def gaussian(s):
            z = (s - centre) / width
            return amp * iexp(-ipow_int(z, 2)) + slope * s + offset

        return gaussian
    if isinstance(profile, p.Polynomial):
        coeffs = np.asarray(profile.coeffs, dtype=np.float64)

        def horner(s):  # jnp.polyval: Horner's rule from the highest power
            value = Interval.of(np.full(s.lo.shape, coeffs[-1]))
            for c in coeffs[-2::-1]:
                value = value * s + c
            return value

        return horner
    if isinstance(profile, p.LogSpline):
        return _logspline(profile)
    return None


def stiffness_enclosure(youngs_modulus: float, radius) -> Callable[[Interval], Interval] | None:
    r"""The enclosure of $B = E\pi R^4/4$ (as `jaxrod.Rod` computes it) from that of $R$."""
    enc_r = enclosure(radius)
    if enc_r is None:
        return None
    e = float(youngs_modulus)
    return lambda s: e * (math.pi * ipow_int(enc_r(s), 4) / 4)


def breakpoints(profile) -> list[float]:
    """Where the profile's formula changes (a `LogSpline`'s knots); boxes are cut there first."""
    from .. import _profiles as p

    if isinstance(profile, p.LogSpline):
        k = int(np.asarray(profile.log_values).shape[0])
        h = _f(profile.length) / (k - 1)
        return [i * h for i in range(1, k - 1)]
    return []


# --------------------------------------------------------------------------------------------------
# The proof
# --------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Positivity:
    """The outcome of `prove_positive`.

    Attributes:
        kind: `"proved"` (positive and finite on the whole interval), `"counterexample"` (at `s`
            the value is not positive, or not finite, within rounding), `"unresolved"` (no
            counterexample found, but no proof either: the profile comes within rounding of zero
            near `s`, or the work limit was reached), or `"unsupported"` (cannot be enclosed).
        s: where it fails (None when proved or unsupported).
        lower: when proved, a lower bound of the profile on the interval; otherwise the lower
            end of the enclosure at (or around) `s`.
        boxes: how many intervals were enclosed.
    """

    kind: str
    s: float | None = None
    lower: float | None = None
    boxes: int = 0

    @property
    def proved(self) -> bool:
        return self.kind == "proved"


def _undecided(v: Interval):
    return ~(v.lo > 0) | ~(v.hi < np.inf) | v.bad


def _worst(points, v: Interval) -> int:
    # an undefined value first, then the smallest (the upper end: a value surely that low)
    key = np.where(v.bad, -np.inf, np.where(np.isfinite(v.hi), v.hi, -np.inf))
    key = np.where(v.lo == np.inf, -np.inf, key)  # overflow to +inf is as bad as undefined
    return int(np.argmin(key))


def prove_positive(
    profile,
    length: float,
    *,
    enclose: Callable[[Interval], Interval] | None = None,
    cuts=None,
) -> Positivity:
    """Prove that a profile is finite and positive on the whole of $[0, L]$ (or find where not).

    First a grid of points (each a zero-width interval) catches the plain failures; then interval
    enclosures of $[0, L]$, bisected where undecided, prove the rest.

    Args:
        profile: what `enclosure` accepts (a number, an `Expression`, a built-in family, ...).
        length: L.
        enclose: an enclosure to use instead of `enclosure(profile)` (e.g.
            `stiffness_enclosure(E, R)`).
        cuts: where to cut $[0, L]$ first (default `breakpoints(profile)`).

    Returns:
        A `Positivity`.

    Example:
        >>> import jaxrod
        >>> prove_positive(jaxrod.Exponential(1.0, -1.0, offset=-0.2), 2.0).kind
        'counterexample'
        >>> prove_positive(jaxrod.Gaussian(1.0, 1.0, 0.3, offset=0.01), 2.0).proved
        True
    """
    enc = enclose if enclose is not None else enclosure(profile)
    if enc is None:
        return Positivity("unsupported")
    L = float(length)
    inner = [c for c in (breakpoints(profile) if cuts is None else cuts) if 0.0 < c < L]
    edges = np.unique(np.asarray([0.0, *inner, L], dtype=np.float64))
    count = 0

    points = np.unique(np.concatenate([np.linspace(0.0, L, SAMPLES), edges]))
    v = enc(Interval.of(points))
    count += points.size
    fail = _undecided(v)
    if fail.any():
        i = _worst(points[fail], _take(v, fail))
        return _counterexample(enc, float(points[fail][i]), L / (SAMPLES - 1), L, count)

    lo, hi = edges[:-1], edges[1:]
    lower = np.inf
    for _ in range(MAX_LEVELS):
        v = enc(Interval.of(lo, hi))
        count += lo.size
        open_ = _undecided(v)
        if (~open_).any():
            lower = min(lower, float(np.min(v.lo[~open_])))
        if not open_.any():
            return Positivity("proved", None, lower, count)
        lo, hi, v = lo[open_], hi[open_], _take(v, open_)
        mid = lo + (hi - lo) / 2
        pv = enc(Interval.of(mid))
        count += mid.size
        fail = _undecided(pv)
        if fail.any():
            i = _worst(mid[fail], _take(pv, fail))
            width = float((hi - lo)[fail][i])
            return _counterexample(enc, float(mid[fail][i]), width, L, count)
        if lo.size > MAX_BOXES or np.any((mid <= lo) | (mid >= hi)):
            break
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    else:
        v = enc(Interval.of(lo, hi))  # the work ran out: the boxes still open
    i = int(np.argmin(np.where(v.bad, -np.inf, v.lo)))
    return Positivity("unresolved", float(lo[i] + (hi[i] - lo[i]) / 2), float(v.lo[i]), count)


def _counterexample(enc, s: float, width: float, L: float, count: int) -> Positivity:
    """Move a failing point to the worst value nearby (the message then shows the dip's depth)."""
    for _ in range(4):
        pts = np.clip(np.linspace(s - width, s + width, 257), 0.0, L)
        v = enc(Interval.of(pts))
        count += pts.size
        s, width = float(pts[_worst(pts, v)]), width / 64
    v = enc(Interval.of(np.asarray([s])))
    return Positivity("counterexample", s, float(v.lo[0]), count)


def _take(v: Interval, mask) -> Interval:
    return Interval(v.lo[mask], v.hi[mask], v.bad[mask])
