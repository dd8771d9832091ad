r"""Interval arithmetic in float64: `Interval` and the elementary functions on intervals.

Evaluated on an interval $[x_0, x_1]$ rather than at a point, each operation returns an interval
that contains every value the operation takes there (an *enclosure*); `bad` marks where the value
may be undefined (the log of a negative number, a pole, a division by an interval containing
zero). `jaxrod.io._enclosure` builds the enclosures of profiles from these operations and
`jaxrod.io._positivity` proves profiles positive with them.

Rounding: bounds are for the profile as float64 evaluates it. Every arithmetic result is widened
outward by one unit in the last place (IEEE arithmetic is correctly rounded, so that contains the
exact result), every `exp`, `log`, `sin`, ... result by a relative 1e-14 (far more than the few ulps
those functions err by), integer powers by 1e-13, and a subnormal bound to zero (XLA on CPU flushes
subnormal results to zero). A result that is exactly zero is kept (it is zero in the evaluation
too).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

__all__ = [
    "Interval",
    "FUNCTIONS",
    "flushed",
    "iexp",
    "ilog",
    "isqrt",
    "isinh",
    "itanh",
    "icosh",
    "iabs",
    "isin",
    "icos",
    "itan",
    "ipow_int",
    "ipow",
]

_REL_FN = 1e-14  # widening of exp, log, sin, ... (relative)
_REL_POW = 1e-13  # widening of integer powers (relative)
_TOL_K = 1e-9  # slack when deciding whether an interval contains an extremum or a pole of sin/tan
_BIG = 2.0**20  # beyond this |x|, sin and cos are bounded by [-1, 1]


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


def flushed(x: Interval) -> Interval:
    """`x`, reaching zero where an end is subnormal (XLA may flush it to zero on the way in)."""
    lo = np.where((x.lo > 0) & (x.lo < _TINY), 0.0, x.lo)
    hi = np.where((x.hi < 0) & (x.hi > -_TINY), 0.0, x.hi)
    return Interval(lo, hi, x.bad)


def _as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else flushed(Interval.of(x))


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
