r"""The $\theta \to r$ quadrature: composite Gauss–Legendre panels with an embedded error estimate.

$r(s) = r_0 + \int_0^s (\cos\theta, \sin\theta)\,ds'$ (2.11). The integral is split into panels (in
the continuous scheme, consecutive output points bound one or more panels; in the prefix scheme,
$[0, s_i]$ is split into equal panels). Each panel uses `nodes` Gauss–Legendre points: exact for
polynomials of degree $2\,\text{nodes}-1$, error $O(h^{2\,\text{nodes}+1})$ per panel of width $h$.

Error estimate, at no extra solve: the panel's end points are known too, and the interpolatory rule
through both ends and all Gauss nodes but the middle one (exact to degree `nodes`) is a second,
lower-order rule on the same values. $|Q_\text{Gauss} - Q_\text{low}|$ is of the size of the
lower-order rule's error, so once the panel resolves $\theta$ it bounds the Gauss rule's error from
above (conservatively, by a factor $\sim(h\kappa)^{-(\text{nodes}-1)}$); while it does not, both rules
are wrong in different ways and the estimate is large.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np


@functools.cache
def gauss_legendre_unit(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on $[0, 1]$."""
    if nodes < 1:
        raise ValueError(f"`quad_nodes` must be >= 1, got {nodes}.")
    x, w = np.polynomial.legendre.leggauss(nodes)
    return (x + 1.0) / 2.0, w / 2.0


@functools.cache
def embedded_weights(nodes: int) -> np.ndarray:
    """Weights of the comparison rule on ``0, gauss nodes, 1`` (in that order) on $[0, 1]$.

    It is the interpolatory rule through the panel ends and all Gauss nodes but the middle one
    (weight 0 there): `nodes + 1` points, exact to degree `nodes`. (The interpolatory rule through
    *all* `nodes + 2` points would be the Gauss rule itself, which is already exact to degree
    `2 nodes - 1`, so it could not serve as a comparison.)
    """
    x, _ = gauss_legendre_unit(nodes)
    pts = np.concatenate([[0.0], x, [1.0]])
    drop = 1 + nodes // 2
    keep = np.array([i for i in range(pts.size) if i != drop])
    sub = pts[keep]
    n = sub.size
    # Legendre basis on [-1, 1] keeps the moment system well conditioned.
    vander = np.polynomial.legendre.legvander(2.0 * sub - 1.0, n - 1).T  # (degree, point)
    moments = np.zeros(n)
    moments[0] = 1.0  # ∫_0^1 P_0(2x-1) dx = 1, and 0 for higher degrees
    weights = np.zeros(pts.size)
    weights[keep] = np.linalg.solve(vander, moments)
    return weights


def panel_nodes(left, width, nodes: int):
    """Gauss nodes and weights on panels `[left, left + width]`: shape `(..., nodes)` each."""
    x, w = gauss_legendre_unit(nodes)
    x = jnp.asarray(x, dtype=left.dtype)
    w = jnp.asarray(w, dtype=left.dtype)
    return left[..., None] + width[..., None] * x, width[..., None] * w


def integrate_direction(theta, weights):
    r"""$\sum_j w_j (\cos\theta_j, \sin\theta_j)$ over the last axis: `(..., 2)`."""
    return jnp.stack(
        [jnp.sum(weights * jnp.cos(theta), axis=-1), jnp.sum(weights * jnp.sin(theta), axis=-1)],
        axis=-1,
    )


def embedded_error(theta_left, theta_gauss, theta_right, width, nodes: int):
    r"""Per-panel $|Q_\text{Gauss} - Q_\text{interp}|$ (Euclidean), shape `theta_left.shape`.

    Args:
        theta_left, theta_right: `(...)` θ at the panel ends.
        theta_gauss: `(..., nodes)` θ at the Gauss nodes.
        width: panel widths, broadcastable to `theta_left`.
    """
    _, wg = gauss_legendre_unit(nodes)
    we = embedded_weights(nodes)
    dtype = theta_gauss.dtype
    wg = jnp.asarray(wg, dtype)
    we = jnp.asarray(we, dtype)
    th = jnp.concatenate([theta_left[..., None], theta_gauss, theta_right[..., None]], axis=-1)
    wdiff = jnp.concatenate([-we[:1], wg - we[1:-1], -we[-1:]])
    d = integrate_direction(th, wdiff)
    return width * jnp.sqrt(jnp.sum(d**2, axis=-1))


def grid_weights(points: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Cumulative-quadrature weights on a sorted grid, from local interpolation (numpy, once).

    For each interval $[x_j, x_{j+1}]$, the integral of the polynomial interpolating the `order`
    grid values nearest to it (a stencil centred on the interval where the grid allows):
    $\int_{x_j}^{x_{j+1}} f \approx \sum_m W_{jm} f(x_{i_{jm}})$, with error
    $O(h^{\text{order}+1} f^{(\text{order})})$ per interval. No evaluation off the grid is needed, so
    when the output grid already resolves $\theta$ the quadrature costs nothing beyond the outputs.

    Returns:
        `(weights, index)`, both of shape `(len(points) - 1, order)`.
    """
    x = np.asarray(points, dtype=np.float64)
    n = x.size
    if n < order:
        raise ValueError(f"grid quadrature of order {order} needs >= {order} points, got {n}.")
    half = order // 2
    start = np.clip(np.arange(n - 1) - (half - 1), 0, n - order)
    index = start[:, None] + np.arange(order)[None, :]
    gl_x, gl_w = np.polynomial.legendre.leggauss(order)
    nodes = x[index]  # (n-1, order)
    a, b = x[:-1, None], x[1:, None]
    centre = (nodes[:, :1] + nodes[:, -1:]) / 2
    scale = (nodes[:, -1:] - nodes[:, :1]) / 2
    vander = np.polynomial.legendre.legvander((nodes - centre) / scale, order - 1)  # (j, pt, deg)
    # moments of the Legendre basis over [a, b], exactly by Gauss–Legendre (degree < 2*order)
    q = (a + b) / 2 + (b - a) / 2 * gl_x[None, :]
    basis = np.polynomial.legendre.legvander((q - centre) / scale, order - 1)  # (j, q, deg)
    moments = (b - a) / 2 * np.einsum("q,jqd->jd", gl_w, basis)
    weights = np.linalg.solve(np.swapaxes(vander, 1, 2), moments[..., None])[..., 0]
    return weights, index


def grid_apply(values, weights, order: int):
    r"""$\sum_m W_{jm} f(x_{i_{jm}})$ for the stencils of `grid_weights`: `(..., G-1)` from `(..., G)`.

    Interior rows are sums of `order` shifted slices (fused elementwise work); the few rows near
    the ends, whose stencils are pinned to the first/last window, are small matrix products.
    """
    g = values.shape[-1]
    half = order // 2
    start = np.clip(np.arange(g - 1) - (half - 1), 0, g - order)
    head = int(np.sum(start == 0))
    tail = int(np.sum(start == g - order)) if g > order else 0
    mid = g - 1 - head - tail
    parts = [values[..., :order] @ weights[:head].T]
    if mid > 0:
        s0 = int(start[head])
        w_mid = weights[head : head + mid]
        acc = w_mid[:, 0] * values[..., s0 : s0 + mid]
        for m in range(1, order):
            acc = acc + w_mid[:, m] * values[..., s0 + m : s0 + m + mid]
        parts.append(acc)
    if tail > 0:
        parts.append(values[..., g - order :] @ weights[g - 1 - tail :].T)
    return jnp.concatenate(parts, axis=-1)
