r"""The complex mode shapes of the damped modes of a rod in a viscous medium
(`jaxrod.modal._damped`), and the balancing of its complex state."""

from __future__ import annotations

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp

from ..model._boundary import LoadedEnds, homogeneous_rows
from ..model._medium import complex_mass, medium_end_rows, medium_loaded_rows
from ..schemes import _ode
from ..schemes._medium import MediumField

_SAMPLES = 33


def complex_fundamental(rod, medium, omega, points, opts):
    r"""The complex $\Phi$ `(N, n, 4, 4)` at `points` `(N,)` for the `(n,)` (complex or real)
    frequencies, and ok: one solve of the complex operator, held as real and imaginary parts."""
    dtype = jnp.result_type(float)
    n = omega.shape[0]
    identity = jnp.zeros((n, 2, 4, 4), dtype).at[:, 0].set(jnp.eye(4, dtype=dtype))
    with warnings.catch_warnings():  # the state is real; only the field's omega is complex
        warnings.filterwarnings("ignore", "Complex dtype support in Diffrax")
        phi, ok, _ = _ode.continuous_fundamental(
            rod,
            omega,
            points,
            solver=opts["solver"],
            stepsize_controller=opts["stepsize_controller"],
            max_steps=opts["max_steps"],
            adjoint=opts["adjoint"],
            field=MediumField(rod, medium, omega),
            identity=identity,
        )
    return phi[:, :, 0] + 1j * phi[:, :, 1], ok


def end_rows(rod, medium, codes, which: int, omega):
    r"""Rows `(n, 2, 4)` and null spaces `(n, 4, 2)` of end `which` (0: base, 1: tip) at the
    `(n,)` (complex or real) frequencies. `codes` is the two kinds' indices, or
    `jaxrod.model._boundary.LoadedEnds` (the rows of a loaded end in the medium,
    `jaxrod.model._medium.medium_loaded_rows`, formed at each frequency). Without loads: the
    consistent model's real unit rows (the same at every frequency), or the seed's with its
    complex no-moment row $b''' - \tilde g\,b''$, $\tilde g = \tilde\rho'/\tilde\rho$ at that
    frequency (`jaxrod.model._medium.medium_end_rows`)."""
    at_end = which == 1
    if isinstance(codes, LoadedEnds):
        code, loads = codes.kinds[which], codes.loads[which]
        return jax.vmap(lambda w: medium_loaded_rows(rod, medium, code, loads, w, at_end))(omega)
    code = codes[which]
    if getattr(rod, "model", "seed") == "consistent":
        rows, null = homogeneous_rows(rod, code, at_end=at_end)
        n = omega.shape[0]
        return jnp.broadcast_to(rows, (n, 2, 4)), jnp.broadcast_to(null, (n, 4, 2))
    return jax.vmap(lambda w: medium_end_rows(rod, medium, code, w, at_end))(omega)


def _balance(rod, medium, omega):
    r"""About the largest local wavenumber $\max_s |\omega^2\tilde\mu/B|^{1/4}$ (and $1/L$)."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    s = jnp.linspace(0.0, 1.0, _SAMPLES, dtype=dtype) * L
    w = jnp.asarray(omega)

    def c0(x):
        m, _ = complex_mass(rod, medium, x, w)
        return jnp.abs(w**2 * m / rod.bending_stiffness(x))

    big = jnp.max(jax.vmap(c0)(s)) ** 0.25
    J = jnp.max(jax.vmap(lambda x: rod.rotary(x) / rod.bending_stiffness(x))(s))
    return jax.lax.stop_gradient(
        jnp.maximum(jnp.maximum(big, jnp.sqrt(jnp.abs(w) ** 2 * J)), 1 / L)
    )


class _ReflectedMedium(eqx.Module):
    """A medium seen from the rod's tip, $\\sigma = L - s$ (as `_mode_shapes._reflected`)."""

    medium: object
    length: jax.Array

    def normal(self, s):
        return self.medium.normal(self.length - s)


@eqx.filter_jit
def damped_shapes(rod, medium, omega, codes, s, opts):
    r"""Complex $\Theta(s)$, $Y(s)$ of the damped modes at the complex roots `omega` `(n,)`, their
    estimated relative error and ok (the shapes of `jaxrod.modal._mode_shapes.mode_shapes` with
    the complex operator).

    As in a vacuum the mode is built from both ends, joined where the sizes of the base's and
    the tip's solutions balance: $Z = \Phi(s)N_0 z$ up to the join and $S\tilde\Phi(L - s)SN_L w$
    beyond ($\tilde\Phi$ of the rod and medium seen from the tip; the complex operator, like
    the real one, keeps its form under $s \to L - s$ with $\tilde\mu'/\tilde\mu$ changing sign),
    $(z, w)$ the null vector of the $4\times4$ complex join. Then
    $Y = -Z_1/(\omega^2\tilde\mu)$, $\Theta = -Z_2/(\omega^2\tilde\mu)$, scaled so that $Y$ is 1
    where $|Y|$ is largest: a free vibration is $\mathrm{Re}[Y(s)e^{-i\omega t}]$, decaying as
    $e^{-\gamma t}$.
    """
    from ._mode_shapes import _reflected

    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    rtol = opts["stepsize_controller"].rtol
    flip = jnp.asarray([1.0, -1.0, 1.0, -1.0], dtype)
    _, null0 = end_rows(rod, medium, codes, 0, omega)
    _, null_l = end_rows(rod, medium, codes, 1, omega)
    phi, ok_base = complex_fundamental(rod, medium, omega, s, opts)
    phi_r, ok_tip = complex_fundamental(
        _reflected(rod), _ReflectedMedium(medium, L), omega, L - s, opts
    )

    def columns(phi_w, null, d):
        n_t = null / d[:, None]
        n_t = n_t / jnp.sqrt(jnp.sum(jnp.abs(n_t) ** 2, axis=0, keepdims=True))
        phi_t = phi_w / d[None, :, None] * d[None, None, :]
        return jnp.einsum("mij,jk->mik", phi_t, n_t)  # (N, 4, 2)

    def shape(w, phi_w, phi_rw, null0, null_l):
        d = _balance(rod, medium, w) ** jnp.arange(4, dtype=dtype)
        u = columns(phi_w, null0, d)
        v = flip[None, :, None] * columns(phi_rw, flip[:, None] * null_l, d)
        size_u = jnp.sqrt(jnp.sum(jnp.abs(u) ** 2, axis=1))  # (N, 2)
        size_v = jnp.sqrt(jnp.sum(jnp.abs(v) ** 2, axis=1))
        m = jnp.argmin(jnp.maximum(jnp.max(size_u, axis=1), jnp.max(size_v, axis=1)))
        join = jnp.concatenate([u[m] / size_u[m][None, :], -v[m] / size_v[m][None, :]], axis=1)
        _, sv, vh = jnp.linalg.svd(join)
        null = jnp.conj(vh[-1])
        z, x = null[:2] / size_u[m], null[2:] / size_v[m]
        before = jnp.arange(s.shape[0]) <= m
        y_t = jnp.where(before[:, None], u @ z, v @ x)
        columns_size = jnp.where(before, size_u @ jnp.abs(z), size_v @ jnp.abs(x))
        top = jnp.max(jnp.sqrt(jnp.sum(jnp.abs(y_t) ** 2, axis=1)))
        error = rtol * jnp.max(columns_size) / top + sv[-1] / sv[0]
        y = y_t * d[None, :]
        mass = jax.vmap(lambda x_: complex_mass(rod, medium, x_, w)[0])(s)
        theta = -y[:, 2] / (w**2 * mass)
        disp = -y[:, 1] / (w**2 * mass)
        scale = disp[jnp.argmax(jnp.abs(disp))]
        return theta / scale, disp / scale, error

    theta, disp, error = jax.vmap(shape, in_axes=(0, 1, 1, 0, 0))(omega, phi, phi_r, null0, null_l)
    return theta, disp, error, ok_base & ok_tip
