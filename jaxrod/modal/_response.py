r"""The steady response of a rod with a driven end, against the drive frequency.

For each drive frequency $\omega = mP$, $b_1$ and $b_2$ (the cos and sin components of $n_1$)
solve (4.4) with the physical end conditions of `jaxrod.model._boundary`, one driven end among them;
the tip displacement is $y(L) = -b'(L)/(\omega^2\rho(L))$. The model has no damping, so the response
is singular at each natural frequency of the undriven rod (`jaxrod.natural_frequencies`, a driven
end counting as clamped, a heave with its angle free as pinned): the condition number of the
boundary-value system, and an error estimate built from it, say how far each point can be trusted.
A loaded end (`jaxrod.End`: a tip mass, springs) has rows that depend on $\omega$
(`jaxrod.model._boundary.loaded_rows`): they are formed at each frequency.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ..model._boundary import (
    End,
    Heaved,
    LoadedEnds,
    Pitched,
    as_end,
    drive_values,
    end_conditions,
    end_drive,
    end_loads,
    end_name,
    homogeneous_rows,
    kind_code,
)
from ..model._profiles import _is_concrete
from ._damped import check_medium_options, medium_response
from ._modal import balance, fundamental, medium_rod, solve_options


class FrequencyResponse(eqx.Module):
    r"""The steady response of a rod with a driven end, over drive frequencies.

    Attributes:
        omega: `(K,)` drive angular frequencies $\omega = mP$.
        tip: `(K,)` amplitude of the tip's transverse displacement $y(L, t)$ (absolute: a heaved
            base's own motion included), $\sqrt{y_c^2 + y_s^2}$.
        tip_cos, tip_sin: `(K,)` its cos and sin components.
        tip_angle: `(K,)` amplitude of $\theta(L, t)$.
        cond: `(K,)` condition number of the $4\times4$ boundary-value system in balanced
            variables with unit rows (so that it measures the problem, not the units of
            $b, \dots, b'''$): it diverges at a natural frequency, where the undamped response is
            singular.
        error: `(K,)` estimated relative error of the tip amplitude: $\epsilon\cdot$cond for the
            solve plus rtol times the cancellation of the growing solutions at the tip.
        error_limit: above it a point is not trusted ($10^{-6}$; $10^{-2}$ in float32).
        ode_ok: `(K,)` the ODE solve succeeded.
    """

    omega: Float[Array, " K"]
    tip: Float[Array, " K"]
    tip_cos: Float[Array, " K"]
    tip_sin: Float[Array, " K"]
    tip_angle: Float[Array, " K"]
    cond: Float[Array, " K"]
    error: Float[Array, " K"]
    error_limit: Float[Array, ""]
    ode_ok: Bool[Array, " K"]
    base: str = eqx.field(static=True)
    end: str = eqx.field(static=True)
    medium: str = eqx.field(static=True, default="vacuum")

    @property
    def phase(self):
        r"""`(K,)` the tip's phase $\arg Y(L)$: $y(L, t) = |Y|\cos(\omega t - \arg Y)$ (it lags
        a drive of phase 0 by this angle; `jaxrod.modal._damped`)."""
        return jnp.arctan2(self.tip_sin, self.tip_cos)

    @property
    def ok(self):
        """`(K,)`: finite, solved, and the tip amplitude's estimated error within `error_limit`."""
        return jnp.isfinite(self.tip) & (self.error <= self.error_limit) & self.ode_ok


@eqx.filter_jit
def _response(rod, omega, codes, drives, opts):
    """Tip displacement and angle (cos and sin parts), the condition number, the error estimate
    and the solve's success at each frequency (`jax.vmap`). The ends are data (`codes`,
    `drives`; `LoadedEnds` for loaded ends, whose rows are formed at each frequency): one
    compilation serves every pair."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    rho_l = rod.density(L)
    eps = jnp.finfo(dtype).eps
    rtol = opts["stepsize_controller"].rtol
    loaded = isinstance(codes, LoadedEnds)  # rows that depend on omega (jaxrod.End)
    if not loaded:
        fixed0, _ = homogeneous_rows(rod, codes[0], at_end=False)
        fixed1, _ = homogeneous_rows(rod, codes[1], at_end=True)

    def one(w):
        if loaded:
            rows0, _ = end_conditions(rod, codes, 0, w)
            rows1, _ = end_conditions(rod, codes, 1, w)
        else:
            rows0, rows1 = fixed0, fixed1
        phi, ok, _ = fundamental(rod, w[None], L[None], opts)
        d = balance(rod, w) ** jnp.arange(4, dtype=dtype)
        phi_t = phi[0, 0] / d[:, None] * d[None, :]  # D^-1 Phi(L) D
        v0 = drive_values(rod, w, drives[0], at_end=False)  # (2, 2): row, cos/sin
        v1 = drive_values(rod, w, drives[1], at_end=True)
        # c . y = c . D y~: the rows in balanced variables, each scaled to unit norm
        at_base = rows0 * d[None, :]
        at_tip = (rows1 * d[None, :]) @ phi_t
        system = jnp.concatenate([at_base, at_tip])
        norm = jnp.sqrt(jnp.sum(system**2, axis=1))
        values = jnp.concatenate([v0, v1]) / norm[:, None]  # (4, 2)
        system = system / norm[:, None]
        y0 = jnp.linalg.solve(system, values)  # (4, 2) balanced initial states, cos and sin
        sv = jnp.linalg.svd(system, compute_uv=False)
        cond = sv[0] / sv[-1]
        tip_t = phi_t @ y0  # balanced y(L)
        # each column of Phi~ is accurate to ~rtol of its size; the tip is their (cancelling) sum
        columns = jnp.sqrt(jnp.sum(phi_t**2, axis=0))
        size = jnp.sqrt(jnp.sum(tip_t**2, axis=0))
        growth = jnp.max((columns @ jnp.abs(y0)) / jnp.where(size > 0, size, 1.0))
        tip = tip_t * d[:, None]
        f = -1.0 / (w**2 * rho_l)
        return f * tip[1], f * tip[2], cond, eps * cond + rtol * growth, ok

    return jax.vmap(one)(omega)


def frequency_response(
    rod,
    omega,
    base=None,
    end="free",
    *,
    solver=None,
    stepsize_controller=None,
    max_steps: int = 16384,
    adjoint=None,
    medium=None,
) -> FrequencyResponse:
    r"""The tip amplitude of a rod with a driven end against the drive frequency (`jax.vmap`).

    For each $\omega$, $b_1$ and $b_2$ solve (4.4) with the physical end conditions
    (`jaxrod.boundary_bvp`), and the tip displacement is $y(L) = -b'(L)/(\omega^2\rho(L))$. The
    model has no damping: at a natural frequency of the undriven rod (a driven end counts as
    clamped) the amplitude is infinite and the system singular; `cond` shows how close a frequency
    is, and `ok` is false where the estimated error passes `error_limit`.

    Args:
        rod: a `jaxrod.Rod` (or a Scene).
        omega: `(K,)` positive drive angular frequencies.
        base: the end at $s = 0$ (default `jaxrod.Heaved(1.0)`: a unit base heave;
            `jaxrod.Heaved(h, angle="free")` heaves it with no moment, a moved hinge).
        end: the end at $s = L$ (default `"free"`; a loaded `jaxrod.End`, e.g.
            `jaxrod.End("free", mass=0.2)`, carries a tip mass or springs).
        solver, stepsize_controller, max_steps, adjoint: as in `jaxrod.natural_frequencies`.
        medium: None (a vacuum), or a `jaxrod.Viscous` (or a Scene's medium, taken from a Scene
            passed as `rod`): the driven BVP of the damped rod (either model; ends without
            loads), complex at each frequency (`jaxrod.modal._damped`): finite peaks, `tip_cos` and
            `tip_sin` the real and imaginary parts of $Y(L)$ with $y = \mathrm{Re}[Y e^{-i\omega
            t}]$, `phase` its argument.

    Returns:
        A `jaxrod.FrequencyResponse`.

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> rod = jaxrod.Rod(1.0, radius=0.05, density=1.0, youngs_modulus=1e4)
        >>> resp = jaxrod.frequency_response(rod, [0.01, 1.0], jaxrod.Heaved(0.1))
        >>> round(float(resp.tip[0]), 4)  # a slow heave moves the rod (nearly) rigidly
        0.1
    """
    rod, medium = medium_rod(rod, medium)
    base = Heaved(1.0) if base is None else as_end(base, "base")
    end = as_end(end, "end")
    if not isinstance(base, (Heaved, Pitched)) and not isinstance(end, (Heaved, Pitched)):
        raise ValueError(
            f"`frequency_response` needs a driven end (jaxrod.Heaved or jaxrod.Pitched), got "
            f"base={base!r}, end={end!r}."
        )
    opts = solve_options(solver, stepsize_controller, max_steps, adjoint)
    dtype = jnp.result_type(float)
    if _is_concrete(omega):
        w = np.asarray(omega, dtype=float)
        if w.ndim != 1 or w.shape[0] < 1 or not np.all(np.isfinite(w) & (w > 0)):
            raise ValueError(
                f"`omega` must be a 1-d array of positive finite numbers, got {omega!r}."
            )
    omega = jnp.asarray(omega, dtype)
    codes = jnp.asarray([kind_code(base), kind_code(end)], jnp.int32)
    if isinstance(base, End) or isinstance(end, End):  # rows formed at each frequency
        codes = LoadedEnds(codes, jnp.stack([end_loads(base), end_loads(end)]))
    drives = jnp.stack([end_drive(base), end_drive(end)]).astype(dtype)
    if medium is not None:
        check_medium_options(rod, medium, "continuous")
        disp, angle, cond, error, ok = medium_response(rod, medium, omega, codes, drives, opts)
    else:
        disp, angle, cond, error, ok = _response(rod, omega, codes, drives, opts)
    cond = jnp.where(jnp.isfinite(cond), cond, jnp.inf)
    return FrequencyResponse(
        omega=omega,
        tip=jnp.sqrt(disp[:, 0] ** 2 + disp[:, 1] ** 2),
        tip_cos=disp[:, 0],
        tip_sin=disp[:, 1],
        tip_angle=jnp.sqrt(angle[:, 0] ** 2 + angle[:, 1] ** 2),
        cond=cond,
        error=jnp.where(jnp.isfinite(error), error, jnp.inf),
        error_limit=jnp.asarray(1e-6 if jnp.finfo(dtype).bits == 64 else 1e-2, dtype),
        ode_ok=ok,
        base=end_name(base),
        end=end_name(end),
        medium="vacuum" if medium is None else "viscous",
    )
