r"""The table of a loaded end's rows and null spaces, shared by the vacuum
(`jaxrod.model._boundary.loaded_rows`) and the medium (`jaxrod.model._medium.medium_loaded_rows`),
which differ only in the entries they put in it (real $\omega^2\rho$, or complex
$\omega^2\tilde\rho$ and $\tilde g$)."""

from __future__ import annotations

import jax.numpy as jnp


def loaded_table(code, a, force, moment, B, g):
    r"""Rows `(2, 4)` and null-space basis `(4, 2)` of one loaded end, kind `code` (an index into
    `jaxrod.model._boundary.KINDS`, may be traced), from its entries: the force row
    $f \propto (a, F, 0, 0)$, the moment row $m \propto (0, 0, -(Bg + G), B)$, and
    $\hat f \propto (-F, a, 0, 0)$, $\hat m \propto (0, 0, B, Bg + G)$ completing the null spaces
    (bilinearly, $f\cdot\hat f = m\cdot\hat m = 0$), each scaled to unit length (with $|\cdot|$
    for complex entries). Free: $f, m$; pinned: $e_1, m$; sliding: $e_2, f$; clamped: $e_1, e_2$.
    """
    dtype = jnp.result_type(a, force, moment, B, g)
    a, force, moment, B, g = (jnp.asarray(x).astype(dtype) for x in (a, force, moment, B, g))
    square = (lambda x: jnp.abs(x) ** 2) if jnp.iscomplexobj(a) else (lambda x: x**2)
    p = B * g + moment
    zero = jnp.zeros((), dtype)
    e = jnp.eye(4, dtype=dtype)
    nf, nm = jnp.sqrt(square(a) + square(force)), jnp.sqrt(square(p) + square(B))
    f = jnp.stack([a, force, zero, zero]) / nf
    f_hat = jnp.stack([-force, a, zero, zero]) / nf
    m = jnp.stack([zero, zero, -p, B]) / nm
    m_hat = jnp.stack([zero, zero, B, p]) / nm
    rows = jnp.stack(
        [
            jnp.stack([e[1], e[2]]),  # clamped
            jnp.stack([e[1], m]),  # pinned
            jnp.stack([f, m]),  # free
            jnp.stack([e[2], f]),  # sliding
        ]
    )
    null = jnp.stack(
        [
            jnp.stack([e[0], e[3]], axis=-1),
            jnp.stack([e[0], m_hat], axis=-1),
            jnp.stack([f_hat, m_hat], axis=-1),
            jnp.stack([f_hat, e[3]], axis=-1),
        ]
    )
    return rows[code], null[code]
