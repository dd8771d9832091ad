r"""The seed's numbers (Sections 5-7), computed from simulated arrays.

Pure functions of arrays (NumPy in, plain numbers or small dataclasses out), no I/O. They take the
arrays of a `jaxrod.Result`: `t` (T,), `s` (N,), `r` (T, N, 2), `theta` (T, N), `kappa` (T, N),
`tip` (T, 2).

- `path_length` / `tip_distance`: the distance travelled by the tip (Section 7.1). This is the
  length of the polyline through the sampled tip positions, so it depends on the frame spacing
  (it converges to the true arc length from below as the spacing shrinks).
- `max_deviation`: the largest distance between corresponding points (same $s$, same $t$) of two
  rods, as a fraction of $L$, with where and when (Section 5.2).
- `max_curvature`: the largest $|\kappa| = |\partial_s\theta|$ and where (Section 6.3.1).
- `self_intersections`: the frames in which the centre-line crosses itself (Section 5.1.2: an
  overlap invalidates the planar solution).
- `classify_motion`: waving or whipping (Section 5.1), criterion below.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

__all__ = [
    "path_length",
    "cumulative_path_length",
    "tip_distance",
    "Deviation",
    "max_deviation",
    "Extremum",
    "max_curvature",
    "self_intersections",
    "segments_cross",
    "Motion",
    "classify_motion",
    "WHIP_TURNING",
]

WHIP_TURNING = np.pi
"""Turning (radians) of the tangent along the rod at which a motion counts as whipping."""


def path_length(points):
    r"""Length of the polyline through `points` (..., K, 2): $\sum_k |p_{k+1} - p_k|$.

    Written with `jax.numpy` and a norm that is safe at zero steps, so it is jittable and
    differentiable (e.g. a fit to a tip distance); NumPy input works too.

    Example:
        >>> import numpy as np
        >>> float(path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 0.0]])))
        9.0
    """
    points = jnp.asarray(points)
    steps = jnp.diff(points, axis=-2)
    sq = jnp.sum(steps**2, axis=-1)
    safe = jnp.where(sq > 0, sq, 1.0)
    return jnp.sum(jnp.where(sq > 0, jnp.sqrt(safe), 0.0), axis=-1)


def cumulative_path_length(points) -> np.ndarray:
    """Distance travelled along the polyline up to each point: (K,) starting at 0."""
    points = np.asarray(points, dtype=float)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=-1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def tip_distance(t, tip, until: float | None = None) -> float:
    r"""Distance travelled by the tip over the frames with $t \le$ `until` (all frames if None).

    Args:
        t: frame times (T,), increasing.
        tip: tip positions (T, 2).
        until: last time included (frames within 1e-9 of it count as included).

    Returns:
        The polyline length through the included tip positions.

    Example:
        A straight rod of length 2 rotating rigidly by a quarter turn, sampled finely:

        >>> import numpy as np
        >>> t = np.linspace(0, 1, 2001); phi = 0.5 * np.pi * t
        >>> tip = 2 * np.stack([np.cos(phi), np.sin(phi)], -1)
        >>> round(tip_distance(t, tip), 5)   # pi * L / 2
        3.14159
    """
    t = np.asarray(t, dtype=float)
    tip = np.asarray(tip, dtype=float)
    if tip.shape != (t.shape[0], 2):
        raise ValueError(f"`tip` must have shape (T, 2) = ({t.shape[0]}, 2), got {tip.shape}.")
    if until is not None:
        keep = t <= until + 1e-9 * max(1.0, abs(until))
        tip = tip[keep]
    if tip.shape[0] < 2:
        return 0.0
    return float(cumulative_path_length(tip)[-1])


@dataclasses.dataclass(frozen=True)
class Deviation:
    """The largest distance between corresponding points of two rods.

    Attributes:
        fraction: the distance divided by the rod length L (the seed's measure).
        distance: the distance itself.
        s: arc length of the point where it occurs.
        t: time of the frame where it occurs.
        frame: frame index.
        point: point index.
    """

    fraction: float
    distance: float
    s: float
    t: float
    frame: int
    point: int

    def __str__(self):
        return f"{self.fraction:.4f} L ({self.distance:.4g}) at s = {self.s:.4g}, t = {self.t:.4g}"


def max_deviation(r, r_ref, s, t, length: float) -> Deviation:
    r"""$\max_{s,t} |r(s,t) - r_\text{ref}(s,t)| / L$ and where it occurs (Section 5.2).

    Args:
        r, r_ref: centre-lines (T, N, 2) sampled at the same `s` (N,) and `t` (T,).
        s, t: the sample points.
        length: L.
    """
    r = np.asarray(r, dtype=float)
    r_ref = np.asarray(r_ref, dtype=float)
    if r.shape != r_ref.shape:
        raise ValueError(
            f"`r` and `r_ref` must have the same shape, got {r.shape} and {r_ref.shape}."
        )
    if not length > 0:
        raise ValueError(f"`length` must be positive, got {length!r}.")
    dist = np.linalg.norm(r - r_ref, axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    k, i = np.unravel_index(int(np.argmax(dist)), dist.shape)
    d = float(dist[k, i])
    return Deviation(
        d / length, d, float(np.asarray(s)[i]), float(np.asarray(t)[k]), int(k), int(i)
    )


@dataclasses.dataclass(frozen=True)
class Extremum:
    """A largest absolute value over (t, s) and where it occurs."""

    value: float
    s: float
    t: float
    frame: int
    point: int

    def __str__(self):
        return f"{self.value:.4g} at s = {self.s:.4g}, t = {self.t:.4g}"


def max_curvature(kappa, s, t) -> Extremum:
    r"""The largest $|\kappa(s, t)|$ over all frames and points, with where and when.

    Example:
        >>> import numpy as np
        >>> k = np.array([[0.0, 1.0], [-3.0, 2.0]])
        >>> max_curvature(k, s=[0.0, 1.0], t=[0.0, 0.5]).value
        3.0
    """
    kappa = np.abs(np.asarray(kappa, dtype=float))
    kappa = np.where(np.isfinite(kappa), kappa, np.inf)
    k, i = np.unravel_index(int(np.argmax(kappa)), kappa.shape)
    return Extremum(
        float(kappa[k, i]), float(np.asarray(s)[i]), float(np.asarray(t)[k]), int(k), int(i)
    )


def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def segments_cross(p, block: int = 256) -> tuple[int, int] | None:
    """The first pair (i, j), j >= i + 2, of segments p[i]p[i+1] and p[j]p[j+1] of the polyline
    `p` (N, 2) that cross properly; None if it is simple. Neighbouring segments share a point and
    are not tested; touching without crossing does not count.
    """
    p = np.asarray(p, dtype=float)
    a, b = p[:-1], p[1:]
    n = a.shape[0]
    if n < 3:
        return None
    # cheap rejection by bounding boxes, in blocks of rows to bound memory
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for start in range(0, n, block):
        rows = slice(start, min(n, start + block))
        i = np.arange(rows.start, rows.stop)[:, None]
        j = np.arange(n)[None, :]
        cand = j >= i + 2
        cand &= (lo[rows, None, 0] <= hi[None, :, 0]) & (lo[None, :, 0] <= hi[rows, None, 0])
        cand &= (lo[rows, None, 1] <= hi[None, :, 1]) & (lo[None, :, 1] <= hi[rows, None, 1])
        ii, jj = np.nonzero(cand)
        if ii.size == 0:
            continue
        ii = ii + rows.start
        a1, b1, a2, b2 = a[ii], b[ii], a[jj], b[jj]
        o1 = _orient(a1[:, 0], a1[:, 1], b1[:, 0], b1[:, 1], a2[:, 0], a2[:, 1])
        o2 = _orient(a1[:, 0], a1[:, 1], b1[:, 0], b1[:, 1], b2[:, 0], b2[:, 1])
        o3 = _orient(a2[:, 0], a2[:, 1], b2[:, 0], b2[:, 1], a1[:, 0], a1[:, 1])
        o4 = _orient(a2[:, 0], a2[:, 1], b2[:, 0], b2[:, 1], b1[:, 0], b1[:, 1])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        if hit.any():
            k = int(np.argmax(hit))
            return int(ii[k]), int(jj[k])
    return None


def self_intersections(r, theta=None) -> list[int]:
    r"""Frames (indices) in which the centre-line crosses itself.

    Args:
        r: centre-lines (T, N, 2).
        theta: optional tangent angles (T, N). A frame whose tangent angle stays within a range
            smaller than $\pi$ is a graph over the direction of the mean tangent and so cannot
            cross itself; such frames are skipped without testing segments (a large speed-up:
            most frames of most scenes). Without `theta` every frame is tested.

    Example:
        >>> import numpy as np
        >>> loop = np.array([[[0, 0], [2, 0], [2, 1], [1, 1], [1, -1]]], float)
        >>> self_intersections(loop)
        [0]
    """
    r = np.asarray(r, dtype=float)
    if r.ndim != 3 or r.shape[-1] != 2:
        raise ValueError(f"`r` must have shape (T, N, 2), got {r.shape}.")
    frames = []
    spread = None
    if theta is not None:
        theta = np.asarray(theta, dtype=float)
        spread = np.max(theta, axis=1) - np.min(theta, axis=1)
    for k in range(r.shape[0]):
        if spread is not None and np.isfinite(spread[k]) and spread[k] < np.pi:
            continue
        if not np.all(np.isfinite(r[k])):
            continue
        if segments_cross(r[k]) is not None:
            frames.append(k)
    return frames


@dataclasses.dataclass(frozen=True)
class Motion:
    r"""Waving or whipping (Section 5.1), with the numbers behind the call.

    Attributes:
        kind: `"waving"` or `"whipping"`.
        max_turning: the largest turning of the tangent along the rod, $\max_t(\max_s\theta -
            \min_s\theta)$, in radians.
        frame, t: where that largest turning occurs.
        distal_share: the share of the total $|\Delta\theta|$ (summed over all frames) that lies in
            the half of the rod nearer the tip; about 0.5 for uniform bending, near 1 when the
            bending concentrates at the end as in the seed's whips.
        criterion: the rule used, in words.
    """

    kind: str
    max_turning: float
    frame: int
    t: float
    distal_share: float
    criterion: str

    def __str__(self):
        return (
            f"{self.kind} (max turning {self.max_turning / np.pi:.3g} pi at t = {self.t:.4g}; "
            f"{100 * self.distal_share:.0f}% of the bending in the distal half)"
        )


def classify_motion(theta, s, t) -> Motion:
    r"""Waving or whipping, by the turning of the tangent along the rod.

    Criterion: the motion is *whipping* when, at some time, the tangent turns by at least $\pi$
    along the rod ($\max_s\theta - \min_s\theta \ge \pi$): some part of the rod then points back
    towards the base, i.e. it hooks or coils (the seed's "formation of tight coils", Section
    5.1.2). Otherwise it is *waving*: with less than $\pi$ of turning the rod is at every time a
    graph over one direction, so it can bend but cannot curl (Section 5.1.1, "does not curl or
    coil"). The threshold is geometric, not tuned to the seed's figures; `distal_share` reports
    where the bending sits.

    Example:
        >>> import numpy as np
        >>> s = np.linspace(0, 1, 11); t = np.array([0.0, 1.0])
        >>> classify_motion(np.outer([0.5, 1.0], s), s, t).kind
        'waving'
        >>> classify_motion(np.outer([0.5, 4.0], s), s, t).kind
        'whipping'
    """
    theta = np.asarray(theta, dtype=float)
    s = np.asarray(s, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != s.shape[0]:
        raise ValueError(
            f"`theta` must have shape (T, N) with N = len(s) = {s.shape[0]}, got {theta.shape}."
        )
    turning = np.max(theta, axis=1) - np.min(theta, axis=1)
    turning = np.where(np.isfinite(turning), turning, np.inf)
    k = int(np.argmax(turning))
    dtheta = np.abs(np.diff(theta, axis=1))
    mid = 0.5 * (s[1:] + s[:-1])
    distal = mid >= 0.5 * (s[0] + s[-1])
    total = np.sum(dtheta)
    share = float(np.sum(dtheta[:, distal]) / total) if total > 0 and np.isfinite(total) else 0.0
    kind = "whipping" if turning[k] >= WHIP_TURNING else "waving"
    return Motion(
        kind=kind,
        max_turning=float(turning[k]),
        frame=k,
        t=float(np.asarray(t)[k]),
        distal_share=share,
        criterion="whipping iff max over t of (max_s theta - min_s theta) >= pi",
    )
