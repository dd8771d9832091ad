r"""The ODE for the Fourier coefficients $b(s)$ and its fundamental matrix (the coefficients
themselves are the model's: `jaxrod.model._coefficients`).

For a mode of angular frequency $\omega = mP$, (4.4) with $\rho(s)$ pointwise (Section 5.3) reads

$$\frac{B(s)}{\omega^2\rho(s)} b'''' + \frac{B'(s)}{\omega^2\rho(s)} b''' + I(s)\, b'' - b = 0,$$

i.e. $y = (b, b', b'', b''')$ solves $y' = A(s) y$ with the companion matrix

$$A(s) = \begin{pmatrix} 0&1&0&0\\ 0&0&1&0\\ 0&0&0&1\\ c_0&0&-c_2&-c_3 \end{pmatrix},\quad
c_0 = \frac{\omega^2\rho}{B},\ c_2 = \frac{I\omega^2\rho}{B},\ c_3 = \frac{B'}{B}.$$

The equation does not depend on $t$, and all initial conditions of a mode ($\gamma$ for $b_1$,
$\delta$ for $b_2$, any BVP) share its operator, so one fundamental matrix $\Phi$ ($\Phi' = A\Phi$,
$\Phi(0) = \mathbb{1}$) per distinct $\omega$ serves them all: $y(s) = \Phi(s)\,y(0)$.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from ..model._coefficients import coefficients
from ..model._consistent import consistent_apply
from ._expm import _MAX_SQUARINGS, _companion_norm, companion_expm


def _companion_apply(c0, c2, c3, phi):
    """`A @ phi` for companion matrices, batched over the leading (mode) axis of `phi`."""
    last = c0[:, None] * phi[:, 0, :] - c2[:, None] * phi[:, 2, :] - c3[:, None] * phi[:, 3, :]
    return jnp.stack([phi[:, 1, :], phi[:, 2, :], phi[:, 3, :], last], axis=1)


def _operator_apply(coefs, phi):
    """`A @ phi` for either model's coefficients: three (the seed's companion matrix) or four (the
    consistent operator, `jaxrod.model._consistent`)."""
    if len(coefs) == 4:
        return consistent_apply(*coefs, phi)
    return _companion_apply(*coefs, phi)


class LinearField(eqx.Module):
    r"""A vector field linear in $y$, $f(t, y) = A(t)\,y$, that can evaluate the coefficients
    of $A$ at many times at once. `jaxrod.UnrolledDopri8` then evaluates them for all of a step's
    stages in one batched call (the stages are sequential in $y$, not in $t$), so the step's
    program holds one copy of the coefficient code instead of one per stage."""

    @abc.abstractmethod
    def __call__(self, t, y, args):
        r"""$A(t)\,y$, as any diffrax solver calls a vector field."""

    @abc.abstractmethod
    def coefficients(self, ts):
        """The coefficients of $A$ at the times `ts` `(K,)`: a pytree of arrays `(K, ...)`."""

    @abc.abstractmethod
    def apply(self, coefs, y):
        r"""$A\,y$ for one time's coefficients."""


class _CompanionField(LinearField):
    r"""$\Phi' = A(s)\Phi$: the coefficients of all of a step's stages evaluated at once."""

    rod: object
    omega: jax.Array

    def __call__(self, s, phi, args):
        return _operator_apply(coefficients(self.rod, s, self.omega**2), phi)

    def coefficients(self, ts):
        return frozen_operator(self.rod, self.omega, ts)

    def apply(self, coefs, phi):
        return _operator_apply(coefs, phi)


def continuous_fundamental(
    rod,
    omega,
    save_s,
    *,
    solver,
    stepsize_controller,
    max_steps,
    adjoint,
    dense_steps=None,
    rows=None,
    field=None,
    identity=None,
):
    r"""$\Phi(s)$ of the variable-coefficient ODE, one diffrax solve from 0 to $L$.

    Args:
        omega: `(n,)` distinct angular frequencies.
        save_s: `(M,)` arc lengths in $[0, L]$, any order.
        solver, stepsize_controller, max_steps, adjoint: as in `diffrax.diffeqsolve`.
        dense_steps: None: save $\Phi$ point by point as the solve passes each of `save_s`
            (`diffrax.SaveAt(ts=...)`). An integer: keep the solver's interpolant of every step
            (`SaveAt(dense=True)`, a buffer of `min(max_steps, dense_steps)` steps) and evaluate
            it at all of `save_s` at once afterwards: the same values (the same interpolant), but
            without one pass of the solver's save loop per point, much the cheaper for thousands
            of points. A solve that needs more steps fails (`ok` false, `num_steps` at the budget).
        rows: None, or `(start, stop)`: only rows `start:stop` of $\Phi$ at `save_s` (with the
            interpolant, the other rows are never evaluated), and $\Phi(L)$ whole beside them.
        field, identity: another linear field (a `LinearField`) and its $\Phi(0)$, of shape
            `(n, ..., 4, 4)` (a medium's complex $\Phi$ as real and imaginary parts,
            `jaxrod.schemes._medium`); default the model's operator and the identity.

    Returns:
        `(Phi, ok, num_steps)` with `Phi` of shape `(M, n, 4, 4)`; with `rows`,
        `(Phi_rows, Phi_L, ok, num_steps)`, `Phi_rows` `(M, n, stop - start, 4)` and `Phi_L`
        `(n, 4, 4)`.
    """
    import diffrax  # only the continuous scheme (and diffrax prefixes) need it: imported on use

    n = omega.shape[0]
    dtype = save_s.dtype

    field = _CompanionField(rod, omega) if field is None else field
    if identity is None:
        identity = jnp.broadcast_to(jnp.eye(4, dtype=dtype), (n, 4, 4))
    length = rod.length.astype(dtype)
    # Quadrature nodes computed as left + width * x can round a hair past L.
    save_s = jnp.clip(save_s, 0.0, length)
    solve = dict(
        t0=jnp.zeros((), dtype),
        t1=length,
        dt0=None,
        y0=identity,
        stepsize_controller=stepsize_controller,
        adjoint=adjoint,
        throw=False,
    )
    if dense_steps is not None:
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            solver,
            saveat=diffrax.SaveAt(dense=True),
            max_steps=min(max_steps, dense_steps),
            **solve,
        )
        if rows is None:
            phi = jax.vmap(sol.evaluate)(save_s)
        else:
            phi = dense_rows(sol.interpolation, save_s, rows)
            phi_end = sol.evaluate(length)
    else:
        points = save_s if rows is None else jnp.concatenate([save_s, length[None]])
        order = jnp.argsort(points)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            solver,
            saveat=diffrax.SaveAt(ts=points[order]),
            max_steps=max_steps,
            **solve,
        )
        phi = sol.ys[jnp.argsort(order)]
        if rows is not None:
            phi, phi_end = phi[:-1, ..., rows[0] : rows[1], :], phi[-1]
    ok = sol.result == diffrax.RESULTS.successful
    if rows is None:
        return phi, ok, sol.stats["num_steps"]
    return phi, phi_end, ok, sol.stats["num_steps"]


def dense_rows(interpolation, points, rows):
    r"""Rows `start:stop` of a matrix-valued `diffrax.DenseInterpolation` at `points` `(M,)`:
    `(M, ..., stop - start, 4)`.

    `DenseInterpolation.evaluate` at each point, as it finds the step (the same search and
    clipping), but each point gathers only those rows of its step's coefficients (the rows of
    a local interpolation are independent: it acts entrywise on $y$). For solvers whose
    interpolation coefficients are not laid out as `y` (a leading stage axis at most), the whole
    matrix is evaluated and the rows taken from it.
    """
    start, stop = rows
    ts, size = interpolation.ts, interpolation.ts_size
    y_shape = jnp.shape(interpolation.y0_if_trivial)
    leaves = jax.tree.leaves(interpolation.infos)
    if not all(leaf.shape[-len(y_shape) :] == y_shape for leaf in leaves):
        return jax.vmap(interpolation.evaluate)(points)[..., start:stop, :]

    def one(t):
        t = t * interpolation.direction
        outside = (size <= 1) | (t < ts[0]) | (t > ts[size - 1])  # NaN there, as diffrax
        t = jnp.where(outside, jnp.nan, t)
        index = jnp.clip(jnp.searchsorted(ts, t, side="left") - 1, 0, size - 2)

        def take(info):  # one step's coefficients, rows start:stop only
            zero = jnp.zeros((), index.dtype)
            begin = (index,) + (zero,) * (info.ndim - 3) + (zero + start, zero)
            sizes = (1,) + info.shape[1:-2] + (stop - start, info.shape[-1])
            return jax.lax.dynamic_slice(info, begin, sizes)[0]

        local = interpolation.interpolation_cls(
            t0=ts[index], t1=ts[index + 1], **jax.tree.map(take, interpolation.infos)
        )
        return local.evaluate(t)

    out = jax.vmap(one)(points)
    # a solve of no steps: its initial value at its initial time
    trivial = (points * interpolation.direction == interpolation.t0_if_trivial) & (size == 1)
    first = jnp.asarray(interpolation.y0_if_trivial)[..., start:stop, :]
    trivial = jnp.reshape(trivial, trivial.shape + (1,) * first.ndim)
    return jnp.where(trivial, first, out)


def frozen_operator(rod, omega, s_points):
    r"""Companion coefficients at each of `s_points` (the prefix scheme: frozen at each prefix end
    $s_i$; the continuous one: at a step's stage times): three arrays of shape `(N, n)`."""
    omega2 = omega**2
    return jax.vmap(lambda s: coefficients(rod, s, omega2))(s_points)


def balanced_companion(c0, c2, c3, length):
    r"""The balanced operator $\tilde A = D^{-1} A D$, $D = \mathrm{diag}(1, \mu, \mu^2, \mu^3)$.

    $\tilde A$ has $\mu$ on the superdiagonal and last row $(c_0/\mu^3, 0, -c_2/\mu, -c_3)$:
    entries of size $\mu \approx c_0^{1/4}$ instead of $c_0$, so its norm measures the true growth
    rate; $\exp(A\sigma) = D \exp(\tilde A \sigma) D^{-1}$.

    Returns:
        `(mu, a30, a32, a33)`, each of the shape of `c0`.
    """
    mu = jnp.maximum(
        jnp.maximum(jnp.abs(c0) ** 0.25, jnp.sqrt(jnp.abs(c2))),
        jnp.maximum(jnp.abs(c3), 1.0 / length),
    )
    return mu, c0 / mu**3, -c2 / mu, -c3


def unbalance(e, mu):
    r"""$D E D^{-1}$: entry $(i, j)$ times $\mu^{i-j}$ (nested lists, `mu` broadcastable)."""
    powers = {d: mu**d for d in range(-3, 4)}
    return [[e[i][j] * powers[i - j] if i != j else e[i][j] for j in range(4)] for i in range(4)]


def squarings_needed(c0, c2, c3, sigma_max, length):
    """The number of squarings `companion_expm` needs for the largest prefix (for a static loop)."""
    norm = _companion_norm(*balanced_companion(c0, c2, c3, length)) * sigma_max[:, None]
    k = jnp.ceil(jnp.log2(jnp.maximum(jnp.max(norm), 1e-300) / 0.25))
    return jnp.clip(k, 0, _MAX_SQUARINGS)


def prefix_fundamental_expm(c0, c2, c3, sigma, length, max_squarings=_MAX_SQUARINGS):
    r"""Exact $\Phi_i(\sigma) = \exp(A_i\sigma)$ for frozen coefficients, as dense matrices.

    Args:
        c0, c2, c3: `(N, n)` frozen coefficients (prefix, mode).
        sigma: `(N, Q)` positions within each prefix.

    Returns:
        `(N, Q, n, 4, 4)`.
    """
    mu, a30, a32, a33 = (x[:, None, :] for x in balanced_companion(c0, c2, c3, length))
    e = companion_expm(mu, a30, a32, a33, sigma[:, :, None], max_squarings)
    e = unbalance(e, mu)
    return jnp.stack([jnp.stack(row, axis=-1) for row in e], axis=-2)


def prefix_fundamental_diffrax(
    c0, c2, c3, s_points, unit_x, *, solver, stepsize_controller, max_steps, adjoint
):
    r"""$\Phi_i(s_i x)$ for frozen coefficients by diffrax, vmapped over prefixes.

    Each prefix is solved in the unit variable $x \in [0, 1]$ ($d\Phi/dx = s_i A_i \Phi$), so all
    prefixes share the save points `unit_x` (`(Q,)`). Returns `(Phi (N, Q, n, 4, 4), ok, steps)`.
    A complex `c0` (a medium) gives a complex $\Phi$, integrated as its real and imaginary parts
    (a real state `(n, 2, 4, 4)`, as `jaxrod.schemes._medium.MediumField` does).
    """
    import diffrax

    n = c0.shape[1]
    dtype = s_points.dtype
    split = jnp.iscomplexobj(c0)
    order = jnp.argsort(unit_x)
    ts = jnp.asarray(unit_x, dtype)[order]
    inverse = jnp.argsort(order)
    eye = jnp.broadcast_to(jnp.eye(4, dtype=dtype), (n, 4, 4))
    y0 = jnp.stack([eye, jnp.zeros_like(eye)], axis=1) if split else eye

    def one(c0_i, c2_i, c3_i, s_i):
        def field(x, phi, args):
            if not split:
                return s_i * _companion_apply(c0_i, c2_i, c3_i, phi)
            out = s_i * _companion_apply(c0_i, c2_i, c3_i, phi[:, 0] + 1j * phi[:, 1])
            return jnp.stack([jnp.real(out), jnp.imag(out)], axis=1).astype(dtype)

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            solver,
            t0=jnp.zeros((), dtype),
            t1=jnp.ones((), dtype),
            dt0=None,
            y0=y0,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=stepsize_controller,
            max_steps=max_steps,
            adjoint=adjoint,
            throw=False,
        )
        ys = sol.ys[inverse]
        if split:
            ys = ys[:, :, 0] + 1j * ys[:, :, 1]
        return ys, sol.result == diffrax.RESULTS.successful, sol.stats["num_steps"]

    phi, ok, steps = jax.vmap(one)(c0, c2, c3, s_points)
    return phi, jnp.all(ok), jnp.max(steps)


def bvp_solve(orders, at_end, rows, values, phi_end):
    r"""The $y(0)$ that meets four two-point conditions, and the condition number of the system.

    Row $j$ of the $4\times4$ system is $c_j^T$ (condition at 0) or $c_j^T\Phi(\text{end})$
    (condition at the end), since $y(\text{end}) = \Phi(\text{end})\,y(0)$: the ODE is linear, so
    this is exact (no Newton iteration). For a condition on one derivative, $c_j = e_{k_j}$ and the
    row is taken by indexing (no arithmetic); a general row (`orders[j] is None`) is a product.

    Args:
        orders, at_end: the four conditions' derivative orders (None: a general row) and
            locations (static).
        rows: `(..., 4, 4)` the conditions' coefficient rows $c_j$ (used for general rows).
        values: `(..., 4)` right-hand sides, broadcastable against `phi_end`'s batch.
        phi_end: `(..., 4, 4)` fundamental matrix at the end.

    Returns:
        `(y0 (..., 4), cond (...))`.
    """
    eye = jnp.eye(4, dtype=phi_end.dtype)
    out = []
    for j, (order, end) in enumerate(zip(orders, at_end, strict=True)):
        if order is None:
            c = jnp.broadcast_to(rows[..., j, :].astype(phi_end.dtype), phi_end.shape[:-1])
            row = jnp.einsum("...k,...kj->...j", c, phi_end) if end else c
        else:
            row = phi_end[..., order, :] if end else eye[order]
        out.append(jnp.broadcast_to(row, phi_end.shape[:-1]))
    mat = jnp.stack(out, axis=-2)
    values = jnp.broadcast_to(values.astype(phi_end.dtype), mat.shape[:-1])
    y0 = jnp.linalg.solve(mat, values[..., None])[..., 0]
    sv = jnp.linalg.svd(mat, compute_uv=False)
    cond = sv[..., 0] / sv[..., -1]
    return y0, cond


def bvp_initial_state(bvp, phi_end):
    """`bvp_solve` for one `jaxrod.BVP`."""
    return bvp_solve(bvp.orders, bvp.at_end, bvp.rows, bvp.values, phi_end)
