r"""The continuous scheme's spatial stage for a rod in a viscous medium (`jaxrod.model._medium`).

Per distinct $\omega$ the complex fundamental matrix $\Phi' = A(s)\Phi$ of the complex operator
is integrated as its real and imaginary parts, a real state `(n, 2, 4, 4)` ($A$ is complex, the
state real: any diffrax solver and controller take it; half the size of the 8-real-component
split of a $4\times4$ complex system, since $\Phi$ is complex-linear). Each mode's complex initial
state $Z(0)$ follows from its conditions (a BVP: the cos BVP's values are the real parts, the sin
BVP's the imaginary; an IVP: $\gamma + i\delta$), and $\Theta = -Z_2/(\omega^2\tilde\mu)$ gives the
cos and sin coefficients of $\theta$ as $\mathrm{Re}\,\Theta$, $\mathrm{Im}\,\Theta$
($f = \mathrm{Re}[F e^{-i\omega t}]$). The quadrature and the time evaluation are the vacuum's.
Both models: the operator is the seed's companion matrix with $\rho \to \tilde\rho$ for
`model="seed"` (`jaxrod.model._medium.medium_operator`), whose curvature is
$-(Z_3 - \tilde g Z_2)/(\omega^2\tilde\rho)$, $\tilde g = \tilde\rho'/\tilde\rho$.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model._medium import (
    check_medium_options,
    complex_mass,
    medium_log_slope,
    medium_operator,
)
from . import _drive, _ode, _quadrature
from ._ode import LinearField
from ._quadrature import GridRule
from ._scheme import Spatial

#: The rows of $\Phi$ evaluated at the points: $Z_2$ ($\theta$) and $Z_3$ ($\kappa$).
_ROWS = (2, 4)


class MediumField(LinearField):
    r"""$\Phi' = A(s)\Phi$ for the complex operator, $\Phi$ held as `(n, 2, 4, 4)` (real and
    imaginary parts)."""

    rod: object
    medium: object
    omega: jax.Array

    def __call__(self, s, phi, args):
        return self.apply(medium_operator(self.rod, self.medium, s, self.omega), phi)

    def coefficients(self, ts):
        return jax.vmap(lambda s: medium_operator(self.rod, self.medium, s, self.omega))(ts)

    def apply(self, coefs, phi):
        out = coefs @ (phi[:, 0] + 1j * phi[:, 1])
        return jnp.stack([jnp.real(out), jnp.imag(out)], axis=1).astype(phi.dtype)


def complex_initial_states(drive, table, phi_end):
    r"""$Z(0)$ of each mode, `(n_modes, 4)` complex, and the largest BVP condition number.

    `phi_end`: `(n_distinct, 4, 4)` complex $\Phi(L)$. A BVP mode's cos and sin BVPs must share
    their rows (they are one complex condition)."""
    dtype = phi_end.dtype
    z0 = jnp.zeros((table.n_modes, 4), dtype)
    if table.ivp.size:
        modes = [drive.modes[j] for j in table.ivp]
        z = jnp.stack([mode.gamma + 1j * mode.delta for mode in modes]).astype(dtype)
        z0 = z0.at[table.ivp].set(z)
    groups: dict = {}
    for j, mode in enumerate(drive.modes):
        if mode.is_bvp:
            cos, sin = mode.bvp, mode.bvp_sin
            same = (cos.orders, cos.at_end) == (sin.orders, sin.at_end) and (
                cos is sin
                or not _concrete(cos.rows, sin.rows)
                or np.array_equal(np.asarray(cos.rows), np.asarray(sin.rows))
            )
            if not same:
                raise ValueError(
                    f"`modes[{j}]`: in a medium the cos and sin BVPs are the real and imaginary "
                    "parts of one complex condition and must share their rows (build the mode "
                    "with jaxrod.boundary_mode(..., medium=...))."
                )
            groups.setdefault((cos.orders, cos.at_end), []).append(j)
    conds = []
    for (orders, at_end), members in groups.items():
        j = np.asarray(members)
        modes = [drive.modes[m] for m in members]
        values = jnp.stack([m.bvp.values + 1j * m.bvp_sin.values for m in modes]).astype(dtype)
        rows_ = jnp.stack([m.bvp.rows for m in modes]).astype(dtype)
        z, cond = _ode.bvp_solve(orders, at_end, rows_, values, phi_end[table.index[j]])
        z0 = z0.at[j].set(z)
        conds.append(jnp.max(cond))
    cond = jnp.max(jnp.stack(conds)) if conds else jnp.ones((), jnp.real(z0).dtype)
    return z0, cond


def _concrete(*xs):
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(xs))


def _fundamental_rows(scheme, rod, medium, omega, save):
    r"""The complex fundamental matrix's rows $Z_2$, $Z_3$ at `save` `(M, n, 2, 4)`, the whole
    complex $\Phi(L)$ `(n, 4, 4)`, ok and steps: one solve with the scheme's solver."""
    dtype = save.dtype
    identity = jnp.zeros((omega.shape[0], 2, 4, 4), dtype).at[:, 0].set(jnp.eye(4, dtype=dtype))
    phi, phi_end, ok, steps = _ode.continuous_fundamental(
        rod,
        omega,
        save,
        solver=scheme.solver,
        stepsize_controller=scheme.controller(dtype),
        max_steps=scheme.max_steps,
        adjoint=scheme.adjoint,
        dense_steps=scheme.dense_budget(concrete=False),
        rows=_ROWS,
        field=MediumField(rod, medium, omega),
        identity=identity,
    )
    return phi[:, :, 0] + 1j * phi[:, :, 1], phi_end[:, 0] + 1j * phi_end[:, 1], ok, steps


def medium_spatial(scheme, scene, s, *, outputs, amplitude) -> Spatial:
    """`jaxrod.Continuous.spatial` for a scene with a medium (the same layout of points, nodes
    and checks as in a vacuum)."""
    rod, drive, medium = scene.rod, scene.drive, scene.medium
    check_medium_options(rod, medium, "continuous", amplitude)
    dtype = s.dtype
    table = _drive.ModeTable.of(drive)
    omega, omega_modes, _ = _drive.frequencies(table, drive.P, dtype)
    L = rod.length.astype(dtype)
    n_out = s.shape[0]
    need_r = "r" in outputs or "tip" in outputs
    grid = isinstance(scheme.quadrature, GridRule)
    if need_r and not grid:
        k, p = scheme.quadrature.nodes, scheme.quadrature.panels
        edges = jnp.concatenate([jnp.zeros((1,), dtype), s, L[None]])
        width = ((edges[1:] - edges[:-1]) / p)[:, None] * jnp.ones((1, p), dtype)
        left = edges[:-1, None] + width * jnp.arange(p, dtype=dtype)[None, :]
        gx, gw = _quadrature.panel_nodes(left, width, k)
        unit = jnp.asarray(_quadrature.kronrod_unit(k)[0], dtype)
        kx = left[..., None] + width[..., None] * unit[None, None, :]
        extra = [gx.ravel(), kx.ravel()]
    else:
        extra = []
    save = jnp.concatenate([s, *extra])
    phi, phi_end, ode_ok, steps = _fundamental_rows(scheme, rod, medium, omega, save)
    z0, cond = complex_initial_states(drive, table, phi_end)

    def coef_at(points, phi_p, row):
        z = jnp.einsum("pkj,kj->pk", phi_p[:, table.index, row, :], z0)  # (M, n_modes)
        mass = jax.vmap(lambda x: complex_mass(rod, medium, x, omega_modes)[0])(points)
        if row == 1 and rod.model != "consistent":  # the seed's kappa: -(Z3 - g Z2)/(w^2 rho~)
            g = jax.vmap(lambda x: medium_log_slope(rod, medium, x, omega_modes))(points)
            z = z - g * jnp.einsum("pkj,kj->pk", phi_p[:, table.index, 0, :], z0)
        c = -z / (omega_modes[None, :] ** 2 * mass)
        return jnp.stack([jnp.real(c), jnp.imag(c)], axis=-1).astype(dtype)  # (M, k, 2)

    theta_o, kappa_o = coef_at(s, phi[:n_out], 0), coef_at(s, phi[:n_out], 1)
    nodes = check = layout = None
    if need_r and grid:
        order, low = scheme.quadrature.order, scheme.quadrature.check_order
        zero = jnp.zeros((), dtype)
        layout = _quadrature.GridLayout(
            _quadrature.grid_weights(s, order, zero, L),
            _quadrature.grid_weights(s, low, zero, L),
            order,
            low,
        )
        nodes = theta_o
    elif need_r:
        split = np.cumsum([n_out, gx.size, kx.size])
        nodes = coef_at(gx.ravel(), phi[split[0] : split[1]], 0)
        check = coef_at(kx.ravel(), phi[split[1] : split[2]], 0)
        layout = _quadrature.PanelLayout(gw, width, k, cumulative=True)
    amps = [_drive.amplitudes(theta_o)] + ([] if nodes is None else [_drive.amplitudes(nodes)])
    env_t = jnp.max(_drive.envelope(theta_o))
    if nodes is not None:
        env_t = jnp.maximum(env_t, jnp.max(_drive.envelope(nodes)))
    return Spatial(
        m=table.m,
        omega_modes=omega_modes,
        theta0=scene.base_angle.astype(dtype),
        base=scene.base.astype(dtype),
        theta_out=theta_o,
        kappa_out=kappa_o,
        nodes=nodes,
        check_nodes=check,
        layout=layout,
        n_out=n_out,
        probe=theta_o,
        mode_envelope=jnp.max(jnp.stack(amps), axis=0),
        max_abs_theta=env_t,
        max_abs_kappa=jnp.max(_drive.envelope(kappa_o)),
        bvp_cond=cond,
        ode_ok=ode_ok,
        ode_steps=steps,
        min_structure=_structure_minimum(rod, medium, jnp.concatenate([save, L[None]])),
    )


def _structure_minimum(rod, medium, points):
    r"""$\min(R, B, \xi_\perp)$ over `points`, or the density where it is negative (a medium
    allows $\mu = 0$)."""
    values = [jax.vmap(f)(points) for f in (rod.radius, rod.bending_stiffness, medium.normal)]
    low = jnp.min(jnp.stack([jnp.min(v) for v in values]))
    mu = jnp.min(jax.vmap(rod.density)(points))
    return jnp.where(mu < 0, jnp.minimum(mu, low), low)


def medium_theta_basis(scheme, scene, s):
    r"""$\beta_j(s)$, `(n_modes, 4, N)` complex: $\Theta(s) = \sum_j\beta_j(s)\,(\gamma_j +
    i\delta_j)$ for a scene with a medium (`jaxrod.theta_basis`); $\beta_j = -\Phi_{2j}/(\omega^2
    \tilde\mu)$, the column $j$ of the complex fundamental matrix at $Z_2$."""
    rod, drive, medium = scene.rod, scene.drive, scene.medium
    check_medium_options(rod, medium, "continuous", "equation")
    dtype = s.dtype
    table = _drive.ModeTable.of(drive)
    omega, omega_modes, _ = _drive.frequencies(table, drive.P, dtype)
    phi, _, _, _ = _fundamental_rows(scheme, rod, medium, omega, s)
    rows = phi[:, table.index, 0, :]  # (N, n_modes, 4): Z2
    mass = jax.vmap(lambda x: complex_mass(rod, medium, x, omega_modes)[0])(s)  # (N, n_modes)
    beta = -rows / (omega_modes[None, :, None] ** 2 * mass[:, :, None])
    return jnp.transpose(beta, (1, 2, 0))
