r"""The prefix scheme: the appendix's method, coefficients frozen per arc-length prefix.

Output point $s_i$ uses $B$, $B'$, $I$, $\rho$ frozen at $s_i$ on the whole of $[0, s_i]$ (as the
seed's Appendix A.1 code does, re-solving for every point). The frozen ODE has constant
coefficients, so it is solved exactly: $\Phi_i(\sigma) = \exp(A_i\sigma)$, vmapped over prefixes.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model._consistent import check_model_options
from ..model._medium import complex_mass, medium_operator
from ..model._options import amplitude_factor, default_tolerances
from . import _drive, _expm, _ode, _quadrature
from ._medium import complex_initial_states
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
        squarings: the most squarings of the exponential (static; `None`: 24). Each run makes
            the squarings its largest matrix needs and no more (a loop that stops there), so this
            only bounds them: a norm that would need more gives NaN.
        time: how frames are evaluated (default `jaxrod.Auto()`: spectral where the drive is
            periodic and that is cheaper, else `jaxrod.Direct()`).

    In the prefix scheme a BVP's "L" means the end of each prefix, as in the appendix (its
    `solve_bvp` runs on $[0, s_i]$).

    Example:
        >>> import jaxrod
        >>> scheme = jaxrod.Prefix(quadrature=jaxrod.GaussPanels(nodes=8, panels=2))
    """

    quadrature: GaussPanels = GaussPanels(nodes=12)
    # diffrax is imported only when a diffrax `solver` is used (annotations are not evaluated)
    solver: diffrax.AbstractSolver | None = None  # noqa: F821
    stepsize_controller: diffrax.AbstractStepSizeController | None = None  # noqa: F821
    adjoint: diffrax.AbstractAdjoint | None = None  # noqa: F821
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

    def prepared_key(self, s, *, concrete):
        return ()

    def prepared(self, scene, s, *, concrete):
        out = self
        q = self.quadrature
        if q.panels is None:
            out = dataclasses.replace(out, quadrature=GaussPanels(q.nodes, 2, q.tol))
        if self.solver is None and self.squarings is None:
            # (not read from the scene: the exponential stops at the squarings it needs)
            out = dataclasses.replace(out, squarings=_ode._MAX_SQUARINGS)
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
        check_model_options(rod, "prefix")
        prefixes = jnp.asarray(prefixes)
        c0, c2, c3 = _ode.frozen_operator(rod, jnp.asarray(omega), prefixes)
        squarings = _ode._MAX_SQUARINGS if self.squarings is None else self.squarings
        L = rod.length.astype(prefixes.dtype)
        return _ode.prefix_fundamental_expm(c0, c2, c3, jnp.asarray(sigma), L, squarings)

    def fundamental(self, rod, omega, pts, unit, medium=None):
        r"""$\Phi_i$ at `pts[i] * unit` for each prefix by the diffrax `solver`:
        `(Np, Q, n, 4, 4)` (complex in a `medium`), ok, steps."""
        import diffrax

        check_model_options(rod, "prefix")
        dtype = pts.dtype
        c0, c2, c3 = _frozen(rod, medium, omega, pts)  # (Np, n)
        rtol, atol = default_tolerances(dtype)
        controller = self.stepsize_controller or diffrax.PIDController(rtol=rtol, atol=atol)
        return _ode.prefix_fundamental_diffrax(
            c0,
            c2,
            c3,
            pts,
            unit,
            solver=self.solver or diffrax.Dopri8(),
            stepsize_controller=controller,
            max_steps=self.max_steps,
            adjoint=self.adjoint or diffrax.RecursiveCheckpointAdjoint(),
        )

    def _exact(self, rod, drive, table, omega, pts, nodes, panels, medium=None):
        r"""$b''$ at the quadrature nodes of each prefix and $b'''$ at its end, exactly.

        The frozen ODE has constant coefficients, so on panels of width $h = s_i/p$
        $y(qh + x h) = \Phi(xh)\,\Phi(h)^q\,y_0$: one exponential per offset $x$ within a panel
        (Gauss and Kronrod nodes) and one for the panel shift, in structure-of-arrays form; the
        state vectors are carried across the panels (a scan of $4\times4$ products), and only the
        row of $\Phi(xh)$ that gives $b''$ is formed at the nodes.

        In a `medium` the coefficients and the states are complex (`_frozen`,
        `_initial_states`): one complex state per mode in place of the cos and sin components.

        Returns:
            `(b2 (Np, Q, n_modes, c), b3_end (Np, n_modes, c), bvp_cond)`, with the `Q` nodes
            ordered as Gauss (panel-major), Kronrod, then the end; `Q = 1` when `panels = 0`;
            `c` is 2 (cos, sin) in a vacuum, 1 (complex) in a medium.
        """
        dtype = pts.dtype
        L = rod.length.astype(dtype)
        squarings = _ode._MAX_SQUARINGS if self.squarings is None else self.squarings
        c0, c2, c3 = _frozen(rod, medium, omega, pts)  # (Np, n)
        mu, a30, a32, a33 = _ode.balanced_companion(c0, c2, c3, L)
        width = pts / max(panels, 1)
        shift = _ode.unbalance(
            _ode.companion_expm(mu, a30, a32, a33, width[:, None], squarings), mu
        )  # Φ(h): 4x4 of (Np, n)
        if table.has_bvp:
            end = _power(shift, max(panels, 1))
            phi_end = jnp.stack([jnp.stack(row, axis=-1) for row in end], axis=-2)
        else:  # y0 = gamma/delta: no end matrix is needed
            phi_end = jnp.zeros(pts.shape + (len(table.distinct), 4, 4), c0.dtype)
        y0, cond = _initial_states(drive, table, phi_end, pts, medium)  # (Np, n_modes, c, 4)
        idx = table.index
        step = jnp.stack([jnp.stack([x[:, idx] for x in row]) for row in shift])  # (4,4,Np,nm)
        v0 = jnp.moveaxis(y0, -1, 0)  # (4, Np, nm, 2)

        def advance(v, _):
            return jnp.einsum("ijpm,jpmc->ipmc", step, v), v

        v_end, vs = jax.lax.scan(advance, v0, None, length=max(panels, 1))  # vs: (p, 4, ...)
        b3_end = v_end[3]
        if panels == 0:
            return v_end[2][:, None], b3_end, cond
        ux = _quadrature.gauss_legendre_unit(nodes)[0]
        kx = _quadrature.kronrod_unit(nodes)[0]
        offsets = jnp.asarray(np.concatenate([ux, kx]), dtype)  # (J,)
        sigma = width[:, None, None] * offsets[None, :, None]  # (Np, J, 1)
        e = _ode.companion_expm(
            mu[:, None, :], a30[:, None, :], a32[:, None, :], a33[:, None, :], sigma, squarings
        )
        # the b'' row of Φ(x h), per mode: (4, Np, J, nm)
        row2 = jnp.stack([e[2][j] * mu[:, None, :] ** (2 - j) for j in range(4)])[..., idx]
        b2 = jnp.einsum("jpxm,qjpmc->pqxmc", row2, vs)  # (Np, p, J, nm, 2)
        n_p = pts.shape[0]
        gauss = b2[:, :, :nodes].reshape((n_p, panels * nodes) + b2.shape[3:])
        kron = b2[:, :, nodes:].reshape((n_p, panels * (nodes + 1)) + b2.shape[3:])
        return jnp.concatenate([gauss, kron, v_end[2][:, None]], axis=1), b3_end, cond

    def spatial(self, scene, s, *, outputs, amplitude) -> Spatial:
        rod, drive = scene.rod, scene.drive
        medium = getattr(scene, "medium", None)
        check_model_options(rod, "prefix", amplitude, medium)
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
        if medium is None:
            rho = jax.vmap(rod.density)(pts)  # frozen per prefix
            f = amplitude_factor(
                amplitude, omega_modes[None, :], m_modes[None, :], drive.P, rho[:, None]
            )
        else:  # Theta = -b''/(omega^2 rho~), rho~ frozen per prefix
            mass = jax.vmap(lambda x: complex_mass(rod, medium, x, omega_modes)[0])(pts)
            f = -1.0 / (omega_modes[None, :] ** 2 * mass)
        panels = p if need_r else 0
        if self.solver is None:
            b2, b3_end, cond = self._exact(rod, drive, table, omega, pts, k, panels, medium)
            ode_ok, steps = jnp.array(True), jnp.array(0)
        else:
            if need_r:
                lefts = np.arange(p)[:, None] / p
                unit = np.concatenate([(lefts + ux / p).ravel(), (lefts + kx / p).ravel(), [1.0]])
            else:
                unit = np.ones(1)
            phi, ode_ok, steps = self.fundamental(rod, omega, pts, unit, medium)
            phi_end = phi[:, -1]
            y0, cond = _initial_states(drive, table, phi_end, pts, medium)  # (Np, n_modes, c, 4)
            b2 = _drive.rows(phi, table, y0[:, None], 2)  # (Np, Q, n_modes, 2)
            b3_end = _drive.rows(phi_end, table, y0, 3)
        coef = f[:, None, :, None] * b2  # (Np, Q, n_modes, 2)
        kappa_end = f[:, :, None] * b3_end
        if medium is not None:  # the complex amplitude as (cos, sin) = (Re, Im)
            coef, kappa_end = _cos_sin(coef, dtype), _cos_sin(kappa_end, dtype)
        theta_end = coef[:, -1]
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


def _frozen(rod, medium, omega, pts):
    r"""The frozen companion coefficients `(c0, c2, c3)`, each `(Np, n)`: the seed's (4.4) at each
    prefix's end, with the complex $c_0 = \omega^2\tilde\rho/B$ in a `medium` (the last row of
    `jaxrod.model._medium.medium_operator`)."""
    if medium is None:
        return _ode.frozen_operator(rod, omega, pts)
    a = jax.vmap(lambda x: medium_operator(rod, medium, x, omega))(pts)  # (Np, n, 4, 4)
    return a[..., 3, 0], -a[..., 3, 2], -a[..., 3, 3]


def _initial_states(drive, table, phi_end, pts, medium):
    r"""Each prefix's initial states `(Np, n_modes, c, 4)` and the largest BVP condition: the
    vacuum's cos and sin components (`c = 2`, `_drive.initial_states`), or in a `medium` one
    complex state per mode (`c = 1`: the BVP's cos values the real parts, its sin values the
    imaginary; `jaxrod.schemes._medium.complex_initial_states`), an empty prefix's BVP taken
    by continuity from the first non-empty one, as in a vacuum."""
    if medium is None:
        return _drive.initial_states(drive, table, phi_end, pts)
    z0, cond = jax.vmap(lambda p: complex_initial_states(drive, table, p))(phi_end)
    empty = pts <= 0
    first = jnp.argmax(~empty)
    z0 = jnp.where(empty[:, None, None], z0[first], z0)
    cond = jnp.max(jnp.where(empty, 1.0, cond))
    return z0[:, :, None, :], cond


def _cos_sin(x, dtype):
    """A complex amplitude `(..., 1)` as its cos and sin coefficients `(..., 2)`: (Re, Im)."""
    return jnp.concatenate([jnp.real(x), jnp.imag(x)], axis=-1).astype(dtype)


@eqx.filter_jit
def _squarings_jit(scene, s):
    table = _drive.ModeTable.of(scene.drive)
    omega, _, _ = _drive.frequencies(table, scene.drive.P, s.dtype)
    pts = jnp.concatenate([s, scene.rod.length.astype(s.dtype)[None]])
    c0, c2, c3 = _frozen(scene.rod, getattr(scene, "medium", None), omega, pts)
    return _ode.squarings_needed(c0, c2, c3, pts, scene.rod.length.astype(s.dtype))


def _power(m, n: int):
    """`m ** n` for a 4x4 nested-list matrix (binary exponentiation, static `n >= 1`)."""
    result = None
    base = m
    while n:
        if n & 1:
            result = base if result is None else _expm._mm(result, base)
        n >>= 1
        if n:
            base = _expm._mm(base, base)
    return result
