r"""How $r(s, t)$ is evaluated at the frames, once the $t$-independent coefficients are known.

A scheme reduces the problem to: $\theta$ at quadrature nodes $\sigma_g$ is
$\theta_0 + \sum_k c_{gk1}\cos(\omega_k t) + c_{gk2}\sin(\omega_k t)$, and the outputs are a
fixed real-linear map $\mathcal{R}$ (weights, cumulative sums) of $(\cos\theta, \sin\theta)$ at the
nodes. A time evaluation computes $\mathcal{R}(\cos\theta, \sin\theta)$ at every frame.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ._drive import phases, theta_series


class AbstractTimeEvaluation(eqx.Module):
    """Evaluates $\\mathcal{R}(\\cos\\theta, \\sin\\theta)$ at the frames."""

    name: ClassVar[str]

    @abc.abstractmethod
    def directions(self, t, omega_modes, theta0, coef, reduce: Callable):
        r"""The reduced directions at each frame.

        Args:
            t: `(T,)` frame times.
            omega_modes: `(k,)` angular frequency of each mode.
            theta0: the rigid base angle.
            coef: `(G, k, 2)` $\theta$ coefficients at the nodes.
            reduce: a real-linear map `(..., G) -> (..., O)`.

        Returns:
            `(dirs (T, O, 2), theta_max (T,) or None, error ())`: the reduced (cos, sin), the
            largest $|\theta|$ over the nodes at each frame (for choosing the frames the
            quadrature estimate checks; None if not known), and the evaluation's own error
            estimate in units of length.
        """
        raise NotImplementedError


class Direct(AbstractTimeEvaluation):
    r"""$\theta$, $\cos\theta$, $\sin\theta$ at every node for every frame: exact for any $t$ and
    any drive (non-commensurate $m$ included); cost proportional to frames $\times$ nodes."""

    name: ClassVar[str] = "direct"

    def directions(self, t, omega_modes, theta0, coef, reduce):
        th = theta0 + theta_series(phases(t, omega_modes), coef)  # (T, G)
        dirs = jnp.stack([reduce(jnp.cos(th)), reduce(jnp.sin(th))], axis=-1)
        return dirs, jnp.max(jnp.abs(th), axis=1), jnp.zeros((), th.dtype)
