r"""The $\theta \to r$ quadrature: composite Gauss–Legendre panels with an embedded error estimate.

$r(s) = r_0 + \int_0^s (\cos\theta, \sin\theta)\,ds'$ (2.11). The integral is split into panels (in
the continuous scheme, consecutive output points bound one or more panels; in the prefix scheme,
$[0, s_i]$ is split into equal panels). Each panel uses `nodes` Gauss–Legendre points: exact for
polynomials of degree $2\,\text{nodes}-1$, error $O(h^{2\,\text{nodes}+1})$ per panel of width $h$.

Error estimate: the Gauss–Kronrod extension (`nodes + 1` more points per panel, exact to degree
$3\,\text{nodes}+1$) is evaluated on a few frames (those of largest $|\theta|$ and evenly spread
ones); $|Q_\text{Gauss} - Q_\text{Kronrod}|$ is then the Gauss rule's own error to leading order.
(A comparison rule on the Gauss nodes and the panel ends alone is either the Gauss rule itself, by
uniqueness of interpolatory rules, or one of much lower order, which overstates the error by orders
of magnitude.)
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
def kronrod_unit(nodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The Gauss–Kronrod extension of the `nodes`-point Gauss rule, on $[0, 1]$.

    The `nodes + 1` Kronrod nodes are the roots of the Stieltjes polynomial $E_{n+1}$, orthogonal
    to all polynomials of degree $\le n$ with weight $P_n$ (computed in the Legendre basis); the
    $2n+1$-point rule on Gauss and Kronrod nodes is exact to degree $3n+1$.

    Returns:
        `(extra_nodes (n+1,), weights_on_gauss (n,), weights_on_extra (n+1,))`.
    """
    n = nodes
    xq, wq = np.polynomial.legendre.leggauss(3 * n + 4)
    pn = np.polynomial.legendre.legval(xq, np.eye(n + 1)[n])
    basis = np.polynomial.legendre.legvander(xq, n + 1)  # (q, j)
    mat = np.einsum("q,q,qi,qj->ij", wq, pn, basis[:, : n + 1], basis)  # i <= n, j <= n+1
    coef = np.zeros(n + 2)
    coef[n + 1] = 1.0
    coef[: n + 1] = np.linalg.lstsq(mat[:, : n + 1], -mat[:, n + 1], rcond=None)[0]
    extra = np.sort(np.real(np.polynomial.legendre.legroots(coef)))
    gauss, _ = np.polynomial.legendre.leggauss(n)
    pts = np.concatenate([gauss, extra])
    vander = np.polynomial.legendre.legvander(pts, pts.size - 1).T
    moments = np.zeros(pts.size)
    moments[0] = 2.0
    w = np.linalg.solve(vander, moments)
    return (extra + 1.0) / 2.0, w[:n] / 2.0, w[n:] / 2.0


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


def kronrod_error(theta_gauss, theta_extra, width, nodes: int):
    r"""Per-panel $|Q_\text{Gauss} - Q_\text{Kronrod}|$ (Euclidean norm of the 2-vector).

    The Kronrod rule is much more accurate than the Gauss rule, so this is (asymptotically) the
    Gauss rule's own error, neither hidden nor grossly overstated.

    Args:
        theta_gauss: `(..., nodes)` θ at the Gauss nodes of each panel.
        theta_extra: `(..., nodes + 1)` θ at the Kronrod nodes.
        width: panel widths, broadcastable to `theta_gauss.shape[:-1]`.
    """
    _, wg = gauss_legendre_unit(nodes)
    _, wkg, wke = kronrod_unit(nodes)
    dtype = theta_gauss.dtype
    d = integrate_direction(theta_gauss, jnp.asarray(wkg - wg, dtype)) + integrate_direction(
        theta_extra, jnp.asarray(wke, dtype)
    )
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
