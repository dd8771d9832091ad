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

The enclosures are those of `jaxrod.io._enclosure` (the expression language, the built-in
families, $B = E\pi R^4/4$), in the interval arithmetic of `jaxrod.io._interval` (whose
rounding makes the bounds hold for the profile as float64 evaluates it).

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
from collections.abc import Callable

import numpy as np

from ._enclosure import breakpoints, enclosure
from ._interval import Interval

__all__ = ["Positivity", "prove_positive"]

MAX_LEVELS = 64
MAX_BOXES = 2**14
SAMPLES = 1025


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
