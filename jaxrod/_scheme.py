r"""What a spatial scheme is: an object that turns a scene into $r$, $\theta$, $\kappa$ at the
outputs, with the numbers its validity report needs.

Two schemes implement it (`jaxrod.Continuous`, `jaxrod.Prefix`). Each owns its options (ODE
solver, quadrature rule, time evaluation), so no combination of keywords is invalid, and
`jaxrod.simulate` only dispatches through `scheme.evaluate`.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int


class Evaluation(eqx.Module):
    """What a scheme computes for one scene (outputs not requested are `None`).

    Attributes:
        r, theta, kappa, tip: the outputs, `(T, N, 2)`, `(T, N)`, `(T, N)`, `(T, 2)`.
        quad_error: the quadrature's error estimate (length units).
        time_error: the time evaluation's error estimate (length units).
        max_abs_theta, max_abs_kappa: bounds over all $t$ (see `jaxrod.Validity`).
        bvp_cond: the largest BVP condition number (1 without BVP modes).
        ode_ok, ode_steps: the ODE solver's status and step count.
        min_structure: the smallest of $R$, $\\rho$, $B$ at the evaluated points.
    """

    r: Float[Array, "T N 2"] | None
    theta: Float[Array, "T N"] | None
    kappa: Float[Array, "T N"] | None
    tip: Float[Array, "T 2"] | None
    quad_error: Float[Array, ""]
    time_error: Float[Array, ""]
    max_abs_theta: Float[Array, ""]
    max_abs_kappa: Float[Array, ""]
    bvp_cond: Float[Array, ""]
    ode_ok: Bool[Array, ""]
    ode_steps: Int[Array, ""]
    min_structure: Float[Array, ""]


class AbstractScheme(eqx.Module):
    """A spatial scheme. Subclasses: `jaxrod.Continuous`, `jaxrod.Prefix`."""

    name: ClassVar[str]
    quadrature: eqx.AbstractVar[eqx.Module]
    time: eqx.AbstractVar[eqx.Module]

    @abc.abstractmethod
    def evaluate(self, scene, s, t, *, outputs, amplitude) -> Evaluation:
        """The outputs at points `s` `(N,)` and times `t` `(T,)` (pure, jittable)."""
        raise NotImplementedError

    @abc.abstractmethod
    def prepared(self, scene, s, *, concrete: bool):
        """This scheme with its data-dependent static choices filled in (host side, before the
        jitted evaluation): e.g. the initial panel count."""
        raise NotImplementedError

    def quadrature_summary(self) -> tuple[str, int, int]:
        """`(kind, nodes, panels)` for the validity report."""
        q = self.quadrature
        if hasattr(q, "nodes"):
            return "gauss", int(q.nodes), int(q.panels or 0)
        return "grid", int(q.order), 1

    def with_quadrature(self, **changes):
        """This scheme with fields of its quadrature rule replaced, e.g. `panels=4`.

        Example:
            >>> import jaxrod
            >>> jaxrod.Prefix().with_quadrature(nodes=8, panels=2).quadrature
            GaussPanels(nodes=8, panels=2)
        """
        return dataclasses.replace(self, quadrature=dataclasses.replace(self.quadrature, **changes))

    def refined(self):
        """This scheme with twice the panels (automatic refinement), or None if it cannot be."""
        q = self.quadrature
        if not hasattr(q, "panels") or q.panels is None:
            return None
        return self.with_quadrature(panels=2 * q.panels)


def check_frames(t_count: int, theta_max_per_frame, n_spread: int = 8):
    """Frames for the quadrature error estimate: evenly spread ones and the one of largest |θ|."""
    spread = np.unique(np.linspace(0, t_count - 1, min(t_count, n_spread)).astype(int))
    worst = jnp.argmax(theta_max_per_frame)[None]
    return jnp.concatenate([jnp.asarray(spread), worst])


def structure_minimum(rod, points):
    r"""$\min(R, \rho, B)$ over `points` (the check that every evaluated point is physical)."""
    values = [
        jax.vmap(rod.radius)(points),
        jax.vmap(rod.density)(points),
        jax.vmap(rod.bending_stiffness)(points),
    ]
    return jnp.min(jnp.stack([jnp.min(v) for v in values]))
