r"""The prefix scheme: the appendix's method, coefficients frozen per arc-length prefix.

Output point $s_i$ uses $B$, $B'$, $I$, $\rho$ frozen at $s_i$ on the whole of $[0, s_i]$ (as the
seed's Appendix A.1 code does, re-solving for every point). The frozen ODE has constant
coefficients, so it is solved exactly: $\Phi_i(\sigma) = \exp(A_i\sigma)$, vmapped over prefixes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _drive, _ode, _quadrature
from ._options import amplitude_factor, default_tolerances
from ._quadrature import GaussPanels
from ._scheme import AbstractScheme, Spatial, structure_minimum
from ._time import AbstractTimeEvaluation, Auto


class Prefix(AbstractScheme):
    r"""The appendix's method: point $s_i$ uses coefficients frozen at $s_i$ on $[0, s_i]$.

    Args:
        quadrature: `jaxrod.GaussPanels(nodes=12)` (default): $[0, s_i]$ split into equal panels.
        solver: `None` (default): the exact matrix exponential (a balanced, branch-free scaling
            and squaring Taylor expm, using $\Phi(a+b) = \Phi(a)\Phi(b)$ across panels). A diffrax
            solver instead integrates each frozen prefix (a cross-check; slower).
        stepsize_controller, adjoint, max_steps: for a diffrax `solver` only.
        squarings: the number of squarings of the exponential (static); `None`: chosen from the
            data when it is concrete, else the maximum (24).
        time: how frames are evaluated (default `jaxrod.Auto()`: spectral where the drive is
            periodic and that is cheaper, else `jaxrod.Direct()`).

    In the prefix scheme a BVP's "L" means the end of each prefix, as in the appendix (its
    `solve_bvp` runs on $[0, s_i]$).

    Example:
        >>> import jaxrod
        >>> scheme = jaxrod.Prefix(quadrature=jaxrod.GaussPanels(nodes=8, panels=2))
    """

    quadrature: GaussPanels = GaussPanels(nodes=12)
    solver: diffrax.AbstractSolver | None = None
    stepsize_controller: diffrax.AbstractStepSizeController | None = None
    adjoint: diffrax.AbstractAdjoint | None = None
    max_steps: int = eqx.field(static=True, default=16384)
    squarings: int | None = eqx.field(static=True, default=None)
    time: AbstractTimeEvaluation = Auto()

    name: ClassVar[str] = "prefix"

    def __check_init__(self):
        if not isinstance(self.quadrature, GaussPanels):
            raise ValueError(
                f"`quadrature` must be a jaxrod.GaussPanels in the prefix scheme (the grid rule "
                f"needs one integral along the rod), got {self.quadrature!r}."
            )
        if self.solver is None and (
            self.stepsize_controller is not None or self.adjoint is not None
        ):
            raise ValueError(
                "`stepsize_controller` and `adjoint` apply to a diffrax `solver` only; the "
                "default (solver=None) is the exact matrix exponential."
            )
        if self.squarings is not None and not (
            isinstance(self.squarings, (int, np.integer))
            and 0 <= self.squarings <= _ode._MAX_SQUARINGS
        ):
            raise ValueError(
                f"`squarings` must be an integer in [0, {_ode._MAX_SQUARINGS}] or None, got "
                f"{self.squarings!r}."
            )

    def prepared(self, scene, s, *, concrete):
        out = self
        q = self.quadrature
        if q.panels is None:
            out = dataclasses.replace(out, quadrature=GaussPanels(q.nodes, 2, q.tol))
        if self.solver is None and self.squarings is None:
            k = _ode._MAX_SQUARINGS
            if concrete:
                k = float(_squarings_jit(scene, s))
                k = int(k) if math.isfinite(k) else _ode._MAX_SQUARINGS
            out = dataclasses.replace(out, squarings=k)
        return out

    def propagator(self, rod, omega, prefixes, sigma):
        r"""The exact frozen fundamental matrices $\Phi_i(\sigma) = \exp(A_i\sigma)$.

        Args:
            rod: the rod; omega: `(n,)` angular frequencies.
            prefixes: `(Np,)` prefix ends $s_i$ (where the coefficients are frozen).
            sigma: `(Np, Q)` positions within each prefix.

        Returns:
            `(Np, Q, n, 4, 4)`.
        """
        prefixes = jnp.asarray(prefixes)
        c0, c2, c3 = _ode.frozen_operator(rod, jnp.asarray(omega), prefixes)
        squarings = _ode._MAX_SQUARINGS if self.squarings is None else self.squarings
        L = rod.length.astype(prefixes.dtype)
        return _ode.prefix_fundamental_expm(c0, c2, c3, jnp.asarray(sigma), L, squarings)

    def fundamental(self, rod, omega, pts, unit, offsets, panels):
        r"""$\Phi_i$ at `pts[i] * unit` for each prefix: `(Np, Q, n, 4, 4)`, ok, steps."""
        dtype = pts.dtype
        c0, c2, c3 = _ode.frozen_operator(rod, omega, pts)  # (Np, n)
        if self.solver is not None:
            rtol, atol = default_tolerances(dtype)
            controller = self.stepsize_controller or diffrax.PIDController(rtol=rtol, atol=atol)
            return _ode.prefix_fundamental_diffrax(
                c0,
                c2,
                c3,
                pts,
                unit,
                solver=self.solver,
                stepsize_controller=controller,
                max_steps=self.max_steps,
                adjoint=self.adjoint or diffrax.RecursiveCheckpointAdjoint(),
            )
        # Φ(s_i (q + x)/p) = Φ(s_i/p)^q Φ(s_i x/p): exponentials for the offsets within one panel
        # and for the panel shift only, then matrix products (2k + 2 exponentials per prefix
        # instead of p (2k + 1) + 1).
        L = rod.length.astype(dtype)
        squarings = _ode._MAX_SQUARINGS if self.squarings is None else self.squarings
        e = _ode.prefix_fundamental_expm(
            c0, c2, c3, pts[:, None] * offsets[None, :], L, squarings
        )  # (Np, 2k+2, n, 4, 4)
        e_off, shift = e[:, :-1], e[:, -1]
        powers = [jnp.broadcast_to(jnp.eye(4, dtype=dtype), shift.shape)]
        for _ in range(panels):
            powers.append(jnp.matmul(powers[-1], shift))
        starts = jnp.stack(powers[:-1], axis=1)  # (Np, p, n, 4, 4)
        nodes = jnp.matmul(starts[:, :, None], e_off[:, None])  # (Np, p, 2k+1, n, 4, 4)
        k = (offsets.shape[0] - 2) // 2
        tail = nodes.shape[3:]
        phi = jnp.concatenate(
            [
                nodes[:, :, :k].reshape((nodes.shape[0], panels * k) + tail),
                nodes[:, :, k:].reshape((nodes.shape[0], panels * (k + 1)) + tail),
                powers[-1][:, None],
            ],
            axis=1,
        )
        return phi, jnp.array(True), jnp.array(0)

    def spatial(self, scene, s, *, outputs, amplitude) -> Spatial:
        rod, drive = scene.rod, scene.drive
        dtype = s.dtype
        k, p = self.quadrature.nodes, self.quadrature.panels
        table = _drive.ModeTable.of(drive)
        omega, omega_modes, m_modes = _drive.frequencies(table, drive.P, dtype)
        need_points = any(o in outputs for o in ("r", "theta", "kappa"))
        need_r = "r" in outputs or "tip" in outputs
        L = rod.length.astype(dtype)
        parts = ([s] if need_points else []) + ([L[None]] if "tip" in outputs else [])
        pts = jnp.concatenate(parts)
        # Unit positions on [0, 1]: Gauss nodes of p panels, their Kronrod nodes, then the end (1).
        ux, uw = _quadrature.gauss_legendre_unit(k)
        kx = _quadrature.kronrod_unit(k)[0]
        if need_r:
            lefts = np.arange(p)[:, None] / p
            unit = np.concatenate([(lefts + ux / p).ravel(), (lefts + kx / p).ravel(), [1.0]])
            offsets = np.concatenate([ux, kx, [1.0]]) / p
            phi, ode_ok, steps = self.fundamental(
                rod, omega, pts, unit, jnp.asarray(offsets, dtype), p
            )
        elif self.solver is None:  # θ, κ only: each prefix's end, no quadrature
            phi = self.propagator(rod, omega, pts, pts[:, None])
            ode_ok, steps = jnp.array(True), jnp.array(0)
        else:
            phi, ode_ok, steps = self.fundamental(
                rod, omega, pts, np.ones(1), jnp.ones((1,), dtype), 1
            )
        phi_end = phi[:, -1]
        y0, cond = _drive.initial_states(drive, table, phi_end, pts)  # (Np, n_modes, 2, 4)
        rho = jax.vmap(rod.density)(pts)  # frozen per prefix
        f = amplitude_factor(
            amplitude, omega_modes[None, :], m_modes[None, :], drive.P, rho[:, None]
        )
        coef = f[:, None, :, None] * _drive.rows(phi, table, y0[:, None], 2)  # (Np, Q, k, 2)
        theta_end = coef[:, -1]
        kappa_end = f[:, :, None] * _drive.rows(phi_end, table, y0, 3)
        n_out = s.shape[0] if need_points else 0
        nodes = check = layout = None
        if need_r:
            n_g = p * k
            nodes = coef[:, :n_g].reshape((-1,) + coef.shape[2:])  # (Np p k, n_modes, 2)
            check = coef[:, n_g:-1].reshape((-1,) + coef.shape[2:])  # (Np p (k+1), ...)
            width = (pts / p)[:, None] * jnp.ones((1, p), dtype)
            w = width[..., None] * jnp.asarray(uw, dtype)[None, None, :]  # (Np, p, k)
            layout = _quadrature.PanelLayout(w, width, k, cumulative=False)
        return Spatial(
            m=table.m,
            omega_modes=omega_modes,
            theta0=scene.base_angle.astype(dtype),
            base=scene.base.astype(dtype),
            theta_out=theta_end[:n_out],
            kappa_out=kappa_end[:n_out],
            nodes=nodes,
            check_nodes=check,
            layout=layout,
            n_out=n_out,
            probe=theta_end,
            mode_envelope=_drive.amplitudes(coef),
            max_abs_theta=jnp.max(_drive.envelope(coef)),
            max_abs_kappa=jnp.max(_drive.envelope(kappa_end)),
            bvp_cond=cond,
            ode_ok=ode_ok,
            ode_steps=steps,
            min_structure=structure_minimum(rod, pts),
        )


@eqx.filter_jit
def _squarings_jit(scene, s):
    table = _drive.ModeTable.of(scene.drive)
    omega, _, _ = _drive.frequencies(table, scene.drive.P, s.dtype)
    pts = jnp.concatenate([s, scene.rod.length.astype(s.dtype)[None]])
    c0, c2, c3 = _ode.frozen_operator(scene.rod, omega, pts)
    return _ode.squarings_needed(c0, c2, c3, pts, scene.rod.length.astype(s.dtype))
