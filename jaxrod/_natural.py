r"""Natural frequencies and mode shapes of the rod, and its response to a driven end.

**What a natural frequency is in this model.** A mode of angular frequency $\omega = mP$ has
$n_1 = b_1\cos\omega t + b_2\sin\omega t$ with $b$ solving (4.4), $\rho$ pointwise (Section 5.3):

$$\frac{B}{\omega^2\rho} b'''' + \frac{B'}{\omega^2\rho} b''' + I\,b'' - b = 0
\quad\iff\quad B b'''' + B' b''' = \omega^2\rho\,(b - I b'').$$

With the homogeneous conditions of two undriven ends (`jaxrod.boundary_bvp`: clamped, pinned,
free, sliding) this has only $b = 0$, except at the $\omega$ where the two-point problem is
singular: those are the natural frequencies, the eigenvalues of the pencil above, and their
nonzero $b$ are the mode shapes, $\theta = -b''/(\omega^2\rho)$ (4.9) and $y = -b'/(\omega^2\rho)$
(the transverse displacement, `jaxrod._boundary`). Near them a driven rod resonates
(`frequency_response`). For a uniform rod the model is the Rayleigh beam
$(B y'')'' = \omega^2(\rho y - (\rho I y')')$: with $I \to 0$ the classical Euler-Bernoulli
$\beta_n L$ ($\beta^4 = \omega^2\rho/B$); for uniform $\rho$ (any $B(s)$, $I(s)$ with the exact
$B'$) it is self-adjoint and the shapes are orthogonal,
$\int_0^L \rho\,(y_i y_j + I\theta_i\theta_j)\,ds = 0$. With $\rho(s)$ pointwise the operator is
not self-adjoint, and eigenvalues could in principle leave the real axis (they are then not found).

**How they are found.** $y = (b, b', b'', b''')$ solves $y' = A(s, \omega) y$. The base
conditions leave a two-dimensional space of solutions $u, v$, and the far-end conditions $c_1, c_2$
a $2\times2$ system whose determinant vanishes at a natural frequency. The two columns grow like
$e^{\int\alpha\,ds}$ and become nearly parallel, so their determinant formed from the fundamental
matrix loses about $e^{\int\alpha\,ds}$ of precision (~$e^{\beta L}$: 8 digits at the 8th
cantilever mode). Instead the exterior product $P = u\wedge v$ (the compound-matrix method) is
integrated directly, $P' = AP + PA^T$, in balanced variables
$\tilde y = \mathrm{diag}(1,\mu,\mu^2,\mu^3)^{-1}y$ and kept at unit norm; by Cauchy-Binet the
determinant is $\tfrac12\langle c_1\wedge c_2, P(L)\rangle$. Normalised,
$F(\omega) = \langle Q, P(L)\rangle / (\|Q\|\|P(L)\|) \in [-1, 1]$ is continuous, never
overflows, and changes sign at each simple natural frequency. Its sign changes are bracketed on a
scan uniform in the WKB phase $\Theta(\omega) = \int_0^L k\,ds$ ($k$ the oscillatory wavenumber of
(3.33) with the coefficients frozen at each $s$), 16 points per $\pi$ (roots are about $\pi$ apart
in $\Theta$), from $\Theta = 0.2$ (rigid-body modes at $\omega = 0$ are excluded) to
$(n + 1.5)\pi$, extended while modes are missing; then refined by the Illinois method until the
bracket is 4 ulps wide.

**Derivatives.** $\omega^*(p)$ solves $F(\omega^*, p) = 0$; by the implicit function theorem
$d\omega^*/dp = -(\partial F/\partial p)/(\partial F/\partial\omega)$ (`jax.custom_jvp`). The
gradient of $F$ is taken from the primal values alone (forward mode, one direction per parameter)
and the tangent is its dot product with the rod's tangent, linear, so both `jax.jvp` and
`jax.grad` work. The mode shapes are differentiated through their own solve.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from . import _ode
from ._boundary import (
    KINDS,
    Heaved,
    Pitched,
    as_end,
    drive_values,
    end_drive,
    end_name,
    homogeneous,
    homogeneous_rows,
    kind_code,
    parse_boundary,
)
from ._profiles import Function, _is_concrete
from ._scene import Rod, Scene

SCAN_START = 0.2  # WKB phase where the scan starts: below every elastic mode, above omega = 0
SCAN_MARGIN = 1.5  # the scan reaches (n + margin) * pi
_SAMPLES = 33  # points where the balancing scale mu is taken
SHAPE_TOL = 1e-4  # shapes are trusted up to this estimated (upper) relative error, float64


# --------------------------------------------------------------------------------------------------
# The core's internals, each called through one wrapper
# --------------------------------------------------------------------------------------------------


def _fundamental(rod, omega, save_s, opts):
    r"""$\Phi(s)$ at `save_s` for each $\omega$: `(M, n, 4, 4)`, ok, steps (the core's solve)."""
    return _ode.continuous_fundamental(
        rod,
        omega,
        save_s,
        solver=opts["solver"],
        stepsize_controller=opts["stepsize_controller"],
        max_steps=opts["max_steps"],
        adjoint=opts["adjoint"],
    )


def _coefficients(rod, s, omega2):
    r"""$(c_0, c_2, c_3)$ of the companion matrix at scalar `s` and scalar $\omega^2$."""
    c0, c2, c3 = _ode.coefficients(rod, s, jnp.reshape(omega2, (1,)))
    return c0[0], c2[0], c3[0]


# --------------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------------


def _default_tolerances(dtype):
    return (1e-6, 1e-8) if jnp.finfo(dtype).bits < 64 else (1e-12, 1e-14)


def _options(solver, stepsize_controller, max_steps, adjoint):
    dtype = jnp.result_type(float)
    if stepsize_controller is None:
        rtol, atol = _default_tolerances(dtype)
        stepsize_controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if not isinstance(stepsize_controller, diffrax.PIDController):
        raise ValueError(
            "`stepsize_controller` must be a diffrax.PIDController (adaptive steps: the mode "
            f"ODE's solutions grow and oscillate), got {stepsize_controller!r}."
        )
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    return dict(
        solver=diffrax.Dopri8() if solver is None else solver,
        stepsize_controller=stepsize_controller,
        max_steps=int(max_steps),
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )


def _as_rod(rod) -> Rod:
    if isinstance(rod, Scene):
        return rod.rod
    if not isinstance(rod, Rod):
        raise ValueError(f"`rod` must be a jaxrod.Rod (or a Scene), got {type(rod).__name__}.")
    return rod


def _points(rod, s, points):
    dtype = jnp.result_type(float)
    if s is None:
        if not (isinstance(points, (int, np.integer)) and points >= 1):
            raise ValueError(f"`points` must be an integer >= 1, got {points!r}.")
        return jnp.linspace(0.0, 1.0, int(points) + 1, dtype=dtype) * rod.length.astype(dtype)
    arr = np.asarray(s, dtype=float)
    if arr.ndim != 1 or arr.shape[0] < 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"`s` must be a non-empty 1-d array of finite points, got {s!r}.")
    if np.any(np.diff(arr) <= 0):
        raise ValueError(f"`s` must be strictly increasing, got {arr[:8]!r}...")
    if _is_concrete(rod.length):
        L = float(rod.length)
        if arr.min() < 0 or arr.max() > L * (1 + 1e-12):
            raise ValueError(
                f"`s` must lie in [0, L] = [0, {L:g}], got range [{arr.min():g}, {arr.max():g}]."
            )
    return jnp.asarray(arr, dtype)


def rigid_body_modes(base, end) -> int:
    r"""How many rigid-body modes ($\omega = 0$: $y = c_0 + c_1 s$) the two ends allow.

    Clamped fixes $y$ and $\theta$, pinned $y$, sliding $\theta$, free nothing; the rigid motions
    meet every force condition. Free-free: 2 (translation, rotation); pinned-free, sliding-free,
    sliding-sliding: 1; the others 0. They are excluded from `natural_frequencies`.
    """
    rows = []
    for kind, s in ((homogeneous(base), 0.0), (homogeneous(end), 1.0)):
        if kind in ("clamped", "pinned"):
            rows.append([1.0, s])
        if kind in ("clamped", "sliding"):
            rows.append([0.0, 1.0])
    rank = np.linalg.matrix_rank(np.asarray(rows)) if rows else 0
    return 2 - int(rank)


# --------------------------------------------------------------------------------------------------
# The boundary determinant by the compound-matrix method
# --------------------------------------------------------------------------------------------------


def _balance(rod, omega):
    r"""The balancing scale $\mu \approx$ the largest local wavenumber (no gradient: a change of
    variables that leaves the determinant's zeros and its exact value unchanged)."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    s = jnp.linspace(0.0, 1.0, _SAMPLES, dtype=dtype) * L
    w2 = jnp.asarray(omega, dtype) ** 2
    c0, c2, _ = jax.vmap(lambda x: _coefficients(rod, x, w2))(s)
    mu = jnp.maximum(
        jnp.maximum(jnp.max(jnp.abs(c0)) ** 0.25, jnp.sqrt(jnp.max(jnp.abs(c2)))), 1.0 / L
    )
    return jax.lax.stop_gradient(mu)


def _wedge(u, v):
    return jnp.outer(u, v) - jnp.outer(v, u)


def _unit(x):
    return x / jnp.sqrt(jnp.sum(x**2))


def _determinant(omega, rod, codes, opts, adjoint=None):
    r"""$F(\omega) \in [-1, 1]$ (the normalised boundary determinant) and whether the solve worked.

    `codes = (base, end)`: indices into `KINDS` (traced: one compilation for every boundary pair).
    Continuous in $\omega$, zero exactly at the natural frequencies (see the module docstring).
    """
    dtype = jnp.result_type(float)
    omega = jnp.asarray(omega, dtype)
    w2 = omega**2
    mu = _balance(rod, omega)
    d = mu ** jnp.arange(4, dtype=dtype)
    _, null0 = homogeneous_rows(rod, codes[0], at_end=False)
    rows_l, _ = homogeneous_rows(rod, codes[1], at_end=True)
    p0 = _unit(_wedge(null0[:, 0] / d, null0[:, 1] / d))
    q = _unit(_wedge(rows_l[0] * d, rows_l[1] * d))
    zero = jnp.zeros((), dtype)

    def field(s, p, args):
        c0, c2, c3 = _coefficients(rod, s, w2)
        a = jnp.stack(
            [
                jnp.stack([zero, mu, zero, zero]),
                jnp.stack([zero, zero, mu, zero]),
                jnp.stack([zero, zero, zero, mu]),
                jnp.stack([c0 / mu**3, zero, -c2 / mu, -c3]),
            ]
        )
        dp = a @ p + p @ a.T
        # keep |P| = 1: the direction of P is all the determinant's zeros need
        return dp - (jnp.sum(p * dp) / jnp.sum(p * p)) * p

    controller = opts["stepsize_controller"]
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        opts["solver"],
        t0=zero,
        t1=rod.length.astype(dtype),
        dt0=None,
        y0=p0,
        stepsize_controller=controller,
        max_steps=opts["max_steps"],
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        throw=False,
    )
    p = sol.ys[-1]
    value = jnp.sum(q * p) / jnp.sqrt(jnp.sum(p * p))
    return value, sol.result == diffrax.RESULTS.successful


# --------------------------------------------------------------------------------------------------
# Scan and refinement
# --------------------------------------------------------------------------------------------------


def _phase(rod, omega):
    r"""The WKB phase $\Theta(\omega) = \int_0^L k(\omega, s)\,ds$ for each $\omega$ in `omega`."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    x, w = np.polynomial.legendre.leggauss(6)
    panels = 48
    left = np.arange(panels) / panels
    nodes = jnp.asarray((left[:, None] + (x[None, :] + 1) / (2 * panels)).ravel(), dtype) * L
    weights = jnp.asarray(np.tile(w / (2 * panels), panels), dtype) * L
    B = jax.vmap(rod.bending_stiffness)(nodes)
    inertia = jax.vmap(rod.moment_of_inertia)(nodes)
    rho = jax.vmap(rod.density)(nodes)
    w2 = omega[:, None] ** 2
    B_, inertia_, rho_ = B[None, :], inertia[None, :], rho[None, :]
    # k^2 = (w^2 rho / 2B) (I + sqrt(I^2 + 4B/(w^2 rho))): the oscillatory root of (3.33)
    k2 = w2 * rho_ / (2 * B_) * (inertia_ + jnp.sqrt(inertia_**2 + 4 * B_ / (w2 * rho_)))
    return jnp.sum(weights[None, :] * jnp.sqrt(k2), axis=-1), B, rho


def _scan_grid(rod, count, theta_lo, theta_hi):
    """`count` frequencies uniform in the WKB phase between `theta_lo` and `theta_hi`."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    _, B, rho = _phase(rod, jnp.ones((1,), dtype))
    omega_ref = jnp.sqrt(jnp.mean(B / rho)) / L**2
    trial = omega_ref * jnp.logspace(-6.0, 10.0, 641, dtype=dtype)
    theta, _, _ = _phase(rod, trial)
    targets = jnp.linspace(theta_lo, theta_hi, count, dtype=dtype)
    return jnp.exp(jnp.interp(targets, theta, jnp.log(trial)))


def _slope_step(opts):
    """Relative step of the central difference for dF/domega: F's noise is ~rtol."""
    return max(math.sqrt(float(opts["stepsize_controller"].rtol)), 1e-6)


@eqx.filter_jit
def _spectrum(rod, n, codes, count, theta_hi, opts, max_refine=100):
    r"""Scan, bracket the first `n` sign changes, refine them, and evaluate $F$ and $F'$ there.

    One loop, one compiled ODE solve: every iteration evaluates $F$ at $3n$ frequencies (vmapped):
    first the scan in chunks, then the Illinois candidates of the $n$ brackets (regula falsi that
    halves the $F$ of an end kept twice; bisection where the secant leaves the bracket), until each
    bracket is 4 ulps wide or $F = 0$; last, $F$ at the roots and at $\omega(1 \pm \delta)$.
    """
    dtype = jnp.result_type(float)
    eps = jnp.finfo(dtype).eps
    width = 3 * n
    chunks = -(-count // width)
    grid = _scan_grid(rod, count, SCAN_START, theta_hi)
    padded = jnp.concatenate([grid, jnp.full((chunks * width - count,), grid[-1], dtype)])
    delta = _slope_step(opts)

    def evaluate(points):
        return jax.vmap(lambda w: _determinant(w, rod, codes, opts))(points)

    def start_brackets(values):
        v = values[:count]
        change = ((v[:-1] < 0) != (v[1:] < 0)) & jnp.isfinite(v[:-1]) & jnp.isfinite(v[1:])
        (index,) = jnp.nonzero(change, size=n, fill_value=0)
        found = jnp.arange(n) < jnp.sum(change)
        a, b, fa, fb = grid[index], grid[index + 1], v[index], v[index + 1]
        best = jnp.where(jnp.abs(fa) <= jnp.abs(fb), a, b)
        return dict(
            a=a,
            b=b,
            fa=fa,
            fb=fb,
            side=jnp.zeros(n, jnp.int32),
            best=best,
            fbest=jnp.minimum(jnp.abs(fa), jnp.abs(fb)),
            done=~found,
            found=found,
        )

    def candidates(br):
        c = (br["a"] * br["fb"] - br["b"] * br["fa"]) / (br["fb"] - br["fa"])
        inside = (c > br["a"]) & (c < br["b"]) & jnp.isfinite(c)
        c = jnp.where(inside, c, 0.5 * (br["a"] + br["b"]))
        return jnp.where(br["done"], br["best"], c)

    def illinois(br, c, fc):
        active = ~br["done"]
        better = active & (jnp.abs(fc) < br["fbest"])
        same_a = (fc < 0) == (br["fa"] < 0)
        a = jnp.where(active & same_a, c, br["a"])
        b = jnp.where(active & ~same_a, c, br["b"])
        fa = jnp.where(same_a, fc, jnp.where(br["side"] == -1, br["fa"] / 2, br["fa"]))
        fb = jnp.where(same_a, jnp.where(br["side"] == 1, br["fb"] / 2, br["fb"]), fc)
        done = br["done"] | (fc == 0) | (b - a <= 4 * eps * jnp.maximum(jnp.abs(a), jnp.abs(b)))
        return dict(
            a=a,
            b=b,
            fa=jnp.where(active, fa, br["fa"]),
            fb=jnp.where(active, fb, br["fb"]),
            side=jnp.where(active, jnp.where(same_a, 1, -1), br["side"]).astype(jnp.int32),
            best=jnp.where(better, c, br["best"]),
            fbest=jnp.where(better, jnp.abs(fc), br["fbest"]),
            done=done,
            found=br["found"],
        )

    zeros_n = jnp.zeros(n, dtype)
    state = dict(
        phase=jnp.zeros((), jnp.int32),
        it=jnp.zeros((), jnp.int32),
        refined=jnp.zeros(n, jnp.int32),
        values=jnp.zeros(chunks * width, dtype),
        ok=jnp.ones((), bool),
        brackets=dict(
            a=zeros_n,
            b=zeros_n,
            fa=zeros_n,
            fb=zeros_n,
            side=jnp.zeros(n, jnp.int32),
            best=zeros_n,
            fbest=zeros_n,
            done=jnp.zeros(n, bool),
            found=jnp.zeros(n, bool),
        ),
        final=jnp.zeros(width, dtype),
    )

    def points_of(state):
        br = state["brackets"]
        scan = jax.lax.dynamic_slice(padded, (state["it"] * width,), (width,))
        refine = jnp.tile(candidates(br), 3)
        final = jnp.concatenate([br["best"], br["best"] * (1 + delta), br["best"] * (1 - delta)])
        return jax.lax.switch(state["phase"], [lambda: scan, lambda: refine, lambda: final])

    def body(state):
        points = points_of(state)
        values, ok = evaluate(points)
        state = dict(state, ok=state["ok"] & jnp.all(ok))

        def after_scan(state):
            scanned = jax.lax.dynamic_update_slice(state["values"], values, (state["it"] * width,))
            last = state["it"] == chunks - 1
            br = jax.lax.cond(last, start_brackets, lambda v: state["brackets"], scanned)
            return dict(
                state,
                values=scanned,
                brackets=br,
                phase=jnp.where(last, 1, 0).astype(jnp.int32),
                it=state["it"] + 1,
            )

        def after_refine(state):
            br = state["brackets"]
            new = illinois(br, points[:n], values[:n])
            refined = state["refined"] + (~br["done"]).astype(jnp.int32)
            stop = jnp.all(new["done"]) | (state["it"] >= chunks + max_refine)
            return dict(
                state,
                brackets=new,
                refined=refined,
                phase=jnp.where(stop, 2, 1).astype(jnp.int32),
                it=state["it"] + 1,
            )

        def after_final(state):
            return dict(state, final=values, phase=jnp.asarray(3, jnp.int32), it=state["it"] + 1)

        return jax.lax.switch(state["phase"], [after_scan, after_refine, after_final], state)

    out = jax.lax.while_loop(lambda st: st["phase"] < 3, body, state)
    br = out["brackets"]
    root = br["best"]
    residual = out["final"][:n]
    slope = (out["final"][n : 2 * n] - out["final"][2 * n :]) / (2 * delta * root)
    return dict(
        root=root,
        found=br["found"],
        converged=br["done"],
        width=br["b"] - br["a"],
        cell=_cell_widths(grid, root),
        residual=residual,
        slope=slope,
        refined=out["refined"],
        grid=grid,
        values=out["values"][:count],
        ok=out["ok"],
    )


def _cell_widths(grid, root):
    """Width of the scan cell that contains each root."""
    index = jnp.clip(jnp.searchsorted(grid, root) - 1, 0, grid.shape[0] - 2)
    return grid[index + 1] - grid[index]


# --------------------------------------------------------------------------------------------------
# Implicit differentiation
# --------------------------------------------------------------------------------------------------


@eqx.filter_jit
def _root_gradients(rod, omega, codes, opts):
    r"""$\partial F/\partial\omega$ `(n,)` and $\partial F/\partial p$ `(n, P)` at the roots, for
    the rod's inexact leaves $p$ flattened (forward mode, one direction per parameter: through the
    adaptive solve it compiles several times faster than reverse mode)."""
    dynamic, static = eqx.partition(rod, eqx.is_inexact_array)
    flat, unravel = jax.flatten_util.ravel_pytree(dynamic)

    def value(w, p):
        rod_p = eqx.combine(unravel(p), static)
        return _determinant(w, rod_p, codes, opts, adjoint=diffrax.ForwardMode())[0]

    directions = jnp.eye(flat.size + 1, dtype=flat.dtype)

    def gradient(w):
        g = jax.vmap(lambda v: jax.jvp(value, (w, flat), (v[0], v[1:]))[1])(directions)
        return g[0], g[1:]

    return jax.vmap(gradient)(omega)


@eqx.filter_custom_jvp
def _implicit(rod, omega, *, codes, opts):
    r"""The roots `omega` of $F(\cdot, \text{rod})$, returned as they are, with the implicit
    function theorem's derivative $d\omega = -(\partial_p F\cdot dp)/\partial_\omega F$."""
    return omega


@_implicit.def_jvp
def _implicit_jvp(primals, tangents, *, codes, opts):
    rod, omega = primals
    t_rod, _ = tangents
    omega = jax.lax.stop_gradient(omega)
    dynamic, _ = eqx.partition(rod, eqx.is_inexact_array)
    if t_rod is None or not jax.tree.leaves(dynamic):
        return omega, jnp.zeros_like(omega)
    # the gradient of F comes from the primals alone; the tangent is its dot product with the
    # rod's tangent, linear, so this rule also transposes (jax.grad)
    g_omega, g_flat = _root_gradients(rod, omega, codes, opts)
    t_dynamic = jax.tree.map(
        lambda d, t: None if d is None else (jnp.zeros_like(d) if t is None else t),
        dynamic,
        t_rod,
        is_leaf=lambda x: x is None,
    )
    t_flat, _ = jax.flatten_util.ravel_pytree(t_dynamic)
    return omega, -(g_flat @ t_flat) / g_omega


# --------------------------------------------------------------------------------------------------
# Mode shapes
# --------------------------------------------------------------------------------------------------


def _reflect(s, params):
    profile, length = params
    return profile(length - s)


def _reflect_negated(s, params):
    profile, length = params
    return -profile(length - s)


def _reflected(rod: Rod) -> Rod:
    r"""The same rod seen from its tip, $\sigma = L - s$. (4.4) keeps its form: $b''''$, $b''$ and
    $B'b'''$ are even under $d/ds \to -d/d\sigma$, so $\tilde y(\sigma) = S\,y(L - \sigma)$ with
    $S = \mathrm{diag}(1, -1, 1, -1)$ solves the reflected rod's equation."""
    length = rod.length

    def wrap(profile):
        return Function(_reflect, (profile, length))

    if rod.b_prime_mode == "given":
        b_prime = Function(_reflect_negated, (rod.b_prime, length))
    else:
        b_prime = rod.b_prime_mode
    return Rod(
        length,
        wrap(rod.radius),
        wrap(rod.density),
        rod.youngs_modulus,
        stiffness=None if rod.stiffness is None else wrap(rod.stiffness),
        b_prime=b_prime,
    )


@eqx.filter_jit
def _shapes(rod, omega, codes, s, opts):
    r"""$\theta$, $y$ and the estimated shape error at the roots `omega` (finite, differentiable).

    The mode is built from both ends: $U(s) = \Phi(s) N_0$ spans the solutions meeting the base
    conditions, $W(s) = S\tilde\Phi(L - s) S N_L$ (the reflected rod, `_reflected`) those meeting
    the tip's; at a natural frequency they share one direction, $U z = W w$, found as the null
    vector of $[U(s_m), -W(s_m)]$ at the output point $s_m$ where their sizes balance. Then
    $y = U z$ up to $s_m$ and $W w$ beyond. Each column is accurate to about rtol of its own size,
    and the mode is their cancelling sum, so the relative error is at most about rtol times the
    ratio of the columns' size to the mode's, plus the mismatch at $s_m$: that is `shape_error`
    (an upper estimate: measured errors are 100-1000 times smaller). Shooting from one end would
    square the cancellation ($e^{\int_0^L\alpha}$ instead of about $e^{\int_0^L\alpha/2}$).
    """
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    phi, ok_base, _ = _fundamental(rod, omega, s, opts)  # (N, n, 4, 4)
    phi_r, ok_tip, _ = _fundamental(_reflected(rod), omega, L - s, opts)
    rho = jax.vmap(rod.density)(s)
    rtol = opts["stepsize_controller"].rtol
    flip = jnp.asarray([1.0, -1.0, 1.0, -1.0], dtype)
    _, null0 = homogeneous_rows(rod, codes[0], at_end=False)
    _, null_l = homogeneous_rows(rod, codes[1], at_end=True)

    def columns(phi_w, null, d):
        n_t = null / d[:, None]
        n_t = n_t / jnp.sqrt(jnp.sum(n_t**2, axis=0, keepdims=True))  # balanced, unit columns
        phi_t = phi_w / d[None, :, None] * d[None, None, :]  # D^-1 Phi D at every point
        return jnp.einsum("mij,jk->mik", phi_t, n_t)  # (N, 4, 2)

    def shape(w, phi_w, phi_rw):
        d = _balance(rod, w) ** jnp.arange(4, dtype=dtype)
        u = columns(phi_w, null0, d)
        # from the tip: y(s) = S Phi~(L - s) S n (S commutes with the diagonal balancing)
        v = flip[None, :, None] * columns(phi_rw, flip[:, None] * null_l, d)
        size_u = jnp.sqrt(jnp.sum(u**2, axis=1))  # (N, 2)
        size_v = jnp.sqrt(jnp.sum(v**2, axis=1))
        m = jnp.argmin(jnp.maximum(jnp.max(size_u, axis=1), jnp.max(size_v, axis=1)))
        join = jnp.concatenate([u[m] / size_u[m][None, :], -v[m] / size_v[m][None, :]], axis=1)
        _, sv, vt = jnp.linalg.svd(join)
        null = vt[-1]
        z, x = null[:2] / size_u[m], null[2:] / size_v[m]
        before = jnp.arange(s.shape[0]) <= m
        y_t = jnp.where(before[:, None], u @ z, v @ x)  # (N, 4) balanced
        columns_size = jnp.where(before, size_u @ jnp.abs(z), size_v @ jnp.abs(x))
        top = jnp.max(jnp.sqrt(jnp.sum(y_t**2, axis=1)))
        error = rtol * jnp.max(columns_size) / top + sv[-1] / sv[0]
        y = y_t * d[None, :]
        theta = -y[:, 2] / (w**2 * rho)
        disp = -y[:, 1] / (w**2 * rho)
        scale = disp[jnp.argmax(jnp.abs(disp))]
        return theta / scale, disp / scale, error

    theta, disp, error = jax.vmap(shape, in_axes=(0, 1, 1))(omega, phi, phi_r)
    return theta, disp, error, ok_base & ok_tip


class NaturalFrequencies(eqx.Module):
    r"""The result of `jaxrod.natural_frequencies`: frequencies, mode shapes, and how far to trust
    them.

    Attributes:
        omega: `(n,)` natural angular frequencies, ascending (rad per unit time; a mode of
            multiplier $m$ excites mode $i$ at the drive frequency $P = \omega_i/m$). NaN where a
            mode was not bracketed.
        s: `(N,)` the arc-length points of the shapes.
        theta: `(n, N)` mode shapes of the angle, $\theta = -b''/(\omega^2\rho)$ (None with
            `shapes=False`).
        r: `(n, N, 2)` the linearised centre-line of each mode, $(s, y(s))$, with
            $y = -b'/(\omega^2\rho)$ the transverse displacement normalised to $\max|y| = 1$
            (positive there); `theta` carries the same factor (None with `shapes=False`).
        bracketed: `(n,)` a sign change of the determinant was found for the mode.
        converged: `(n,)` the bracket shrank to 4 ulps (or $F$ hit 0) within the iterations.
        residual: `(n,)` $|F(\omega)|$, the normalised determinant ($\le 1$) at the root.
        cond: `(n,)` the root's relative condition number $1/(\omega\,|\partial F/\partial\omega|)$
            (a relative error of $\omega$ per unit error of $F$).
        omega_error: `(n,)` estimated absolute error of `omega`,
            $\omega\cdot\text{cond}\cdot(|F| + \text{rtol})$ ($F$ is normalised, so the solver's
            relative tolerance is its absolute error).
        shape_error: `(n,)` estimated (upper) relative error of the shapes, computed from both
            ends (see `_shapes`): about rtol times $e^{\int\alpha\,ds/2}$, growing with the mode.
        separation: `(n,)` distance to the nearest other root (or the scan's ends) in scan cells:
            one root per bracket is assured only when this is well above 1.
        scan_omega, scan_det: the scan, the frequencies and $F$ there.
        ode_ok: every ODE solve succeeded.
        boundary: e.g. `"clamped-free"`.
        rigid_modes: how many rigid-body modes ($\omega = 0$) this boundary pair has (excluded).
    """

    omega: Float[Array, " n"]
    s: Float[Array, " N"]
    theta: Float[Array, "n N"] | None
    r: Float[Array, "n N 2"] | None
    bracketed: Bool[Array, " n"]
    converged: Bool[Array, " n"]
    residual: Float[Array, " n"]
    cond: Float[Array, " n"]
    omega_error: Float[Array, " n"]
    shape_error: Float[Array, " n"]
    separation: Float[Array, " n"]
    scan_omega: Float[Array, " K"]
    scan_det: Float[Array, " K"]
    ode_ok: Bool[Array, ""]
    boundary: str = eqx.field(static=True)
    rigid_modes: int = eqx.field(static=True)

    @property
    def y(self):
        """`(n, N)` the transverse displacement shapes, `r[..., 1]`."""
        return None if self.r is None else self.r[..., 1]

    @property
    def frequency_ok(self):
        r"""`(n,)`: bracketed alone in its cell, converged, and `omega` to $\sqrt\epsilon$."""
        tol = jnp.sqrt(jnp.finfo(self.omega.dtype).eps)
        return (
            self.bracketed
            & self.converged
            & jnp.isfinite(self.omega)
            & (self.separation > 2)
            & (self.omega_error <= tol * self.omega)
            & self.ode_ok
        )

    @property
    def shape_ok(self):
        r"""`(n,)`: the shapes' estimated error is at most `SHAPE_TOL` ($10^{-4}$; $10^{-2}$ in
        float32; the estimate is an upper one, so the shapes are usually far better)."""
        tol = SHAPE_TOL if self.omega.dtype == jnp.float64 else 1e-2
        return self.frequency_ok & (self.shape_error <= tol)

    @property
    def ok(self):
        """Every frequency (and, when computed, every shape) can be trusted."""
        good = self.frequency_ok if self.theta is None else self.shape_ok
        return jnp.all(good)

    def problems(self) -> list[str]:
        """Human-readable list of what is not trustworthy (empty when `ok`)."""
        out = []
        if not bool(self.ode_ok):
            out.append("an ODE solve failed (max_steps or step-size failure)")
        for i in range(self.omega.shape[0]):
            if not bool(self.bracketed[i]):
                out.append(f"mode {i + 1}: no sign change of the determinant found in the scan")
                continue
            if not bool(self.frequency_ok[i]):
                out.append(
                    f"mode {i + 1}: frequency untrusted (estimated error "
                    f"{float(self.omega_error[i]):.2g}, converged {bool(self.converged[i])}, "
                    f"{float(self.separation[i]):.3g} scan cells from the next root)"
                )
            elif self.theta is not None and not bool(self.shape_ok[i]):
                out.append(
                    f"mode {i + 1}: shape untrusted (estimated relative error "
                    f"{float(self.shape_error[i]):.2g}: growing solutions cancel; tighten rtol)"
                )
        return out

    def report(self) -> str:
        """A table of the frequencies and what they can be trusted for."""
        lines = [
            f"natural frequencies, {self.boundary} ({self.rigid_modes} rigid-body mode(s) at "
            "omega = 0 excluded)",
            "  mode         omega     omega/2pi  est. error  residual     cond  shape error",
        ]
        for i in range(self.omega.shape[0]):
            w = float(self.omega[i])
            flag = "" if bool(self.frequency_ok[i]) else "  UNTRUSTED"
            if not flag and self.theta is not None and not bool(self.shape_ok[i]):
                flag = "  (shape untrusted)"
            error, residual = float(self.omega_error[i]), float(self.residual[i])
            lines.append(
                f"  {i + 1:4d} {w:13.8g} {w / (2 * math.pi):13.8g} {error:11.2g} {residual:9.2g}"
                f" {float(self.cond[i]):8.2g} {float(self.shape_error[i]):12.2g}{flag}"
            )
        lines += [f"  problem: {p}" for p in self.problems()]
        return "\n".join(lines)


def natural_frequencies(
    rod,
    n: int = 4,
    boundary="clamped-free",
    *,
    s=None,
    points: int = 200,
    shapes: bool = True,
    scan_density: int = 16,
    solver=None,
    stepsize_controller=None,
    max_steps: int = 16384,
    adjoint=None,
) -> NaturalFrequencies:
    r"""The first `n` natural frequencies and mode shapes of a rod with two undriven ends.

    See `jaxrod._natural`'s docstring for what a natural frequency is in this model and how it is
    computed: the roots of the boundary determinant (compound-matrix form, normalised, well
    conditioned for high modes) bracketed by a scan and refined to a few ulps.

    Args:
        rod: a `jaxrod.Rod` (or a `jaxrod.Scene`, whose rod is used).
        n: how many modes (the lowest; rigid-body modes at $\omega = 0$ are excluded).
        boundary: `"base-end"` with each of `"clamped"`, `"pinned"`, `"free"`, `"sliding"`
            (e.g. `"clamped-free"`, `"clamped-clamped"`, `"clamped-pinned"`, `"pinned-pinned"`,
            `"free-free"`), or a `(base, end)` pair; a `jaxrod.Heaved`/`Pitched` end counts as
            clamped (its drive switched off).
        s: points for the mode shapes (default `linspace(0, L, points + 1)`).
        points: see `s`.
        shapes: compute the mode shapes (one more ODE solve). Without them, `omega` is
            differentiable in forward and reverse mode with the default options.
        scan_density: scan points per $\pi$ of WKB phase (default 16; roots are ~$\pi$ apart).
        solver, stepsize_controller, max_steps, adjoint: the ODE solves (defaults
            `diffrax.Dopri8()`, `diffrax.PIDController(rtol=1e-12, atol=1e-14)` in float64,
            `(1e-6, 1e-8)` in float32; `adjoint` is used by the shapes' solve, e.g.
            `diffrax.ForwardMode()` to differentiate shapes in forward mode).

    Returns:
        A `jaxrod.NaturalFrequencies` (`omega`, `theta`, `r`, and what they can be trusted for:
        `ok`, `problems()`, `report()`).

    `omega` is differentiable with respect to the rod's parameters by the implicit function
    theorem. With concrete inputs the scan is extended (up to 4 times) until `n` modes are
    bracketed; under `jax.jit` it is not, and a missing mode is NaN with `bracketed` false.

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> rod = jaxrod.Rod(1.0, radius=0.001, density=1.0, youngs_modulus=1.0)
        >>> modes = jaxrod.natural_frequencies(rod, n=2, boundary="clamped-free", points=20)
        >>> B = 3.141592653589793 * 0.001**4 / 4
        >>> [round(float((w**2 / B) ** 0.25), 6) for w in modes.omega], bool(modes.ok)
        ([1.875104, 4.694091], True)
    """
    rod = _as_rod(rod)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"`n` must be an integer >= 1, got {n!r}.")
    if not (isinstance(scan_density, (int, np.integer)) and scan_density >= 4):
        raise ValueError(f"`scan_density` must be an integer >= 4, got {scan_density!r}.")
    base, end = parse_boundary(boundary)
    base, end = homogeneous(base), homogeneous(end)
    codes = jnp.asarray([KINDS.index(base), KINDS.index(end)], jnp.int32)
    opts = _options(solver, stepsize_controller, max_steps, adjoint)
    s = _points(rod, s, points)
    n = int(n)

    dynamic, static = eqx.partition(rod, eqx.is_inexact_array)
    frozen = eqx.combine(jax.lax.stop_gradient(dynamic), static)
    theta_hi = (n + SCAN_MARGIN) * math.pi
    concrete = _is_concrete(rod)
    for _ in range(5):
        count = int(math.ceil(scan_density * theta_hi / math.pi))
        out = _spectrum(frozen, n, codes, count, theta_hi, opts)
        if not concrete or bool(jnp.all(out["found"])):
            break
        theta_hi *= 2
    found, grid = out["found"], out["grid"]
    # a missing mode is carried at a harmless frequency and reported as NaN
    root = jnp.where(found, out["root"], grid[-1])
    safe = _implicit(rod, root, codes=codes, opts=opts)
    omega = jnp.where(found, safe, jnp.nan)
    theta = r = None
    shape_error = jnp.full((n,), jnp.nan, grid.dtype)
    ode_ok = out["ok"]
    if shapes:
        theta, disp, shape_error, shape_ode_ok = _shapes(rod, safe, codes, s, opts)
        missing = jnp.where(found[:, None], 0.0, jnp.nan)
        theta, disp = theta + missing, disp + missing
        r = jnp.stack([jnp.broadcast_to(s, disp.shape), disp], axis=-1)
        ode_ok = ode_ok & shape_ode_ok
    rtol = opts["stepsize_controller"].rtol
    cond = 1.0 / jnp.abs(root * out["slope"])
    residual = jnp.abs(out["residual"])
    gaps = jnp.concatenate([root[:1] - grid[0], jnp.diff(root), grid[-1:] - root[-1:]])
    separation = jnp.minimum(gaps[:-1], gaps[1:]) / out["cell"]
    nan = jnp.asarray(jnp.nan, grid.dtype)
    return NaturalFrequencies(
        omega=omega,
        s=s,
        theta=theta,
        r=r,
        bracketed=found,
        converged=found & out["converged"],
        residual=jnp.where(found, residual, nan),
        cond=jnp.where(found, cond, nan),
        omega_error=jnp.where(found, jnp.abs(root) * cond * (residual + rtol), jnp.inf),
        shape_error=jnp.where(found, shape_error, jnp.inf),
        separation=jnp.where(found, separation, 0.0),
        scan_omega=grid,
        scan_det=out["values"],
        ode_ok=ode_ok,
        boundary=f"{base}-{end}",
        rigid_modes=rigid_body_modes(base, end),
    )


# --------------------------------------------------------------------------------------------------
# Driven response
# --------------------------------------------------------------------------------------------------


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

    @property
    def ok(self):
        """`(K,)`: finite, solved, and the tip amplitude's estimated error within `error_limit`."""
        return jnp.isfinite(self.tip) & (self.error <= self.error_limit) & self.ode_ok


@eqx.filter_jit
def _response(rod, omega, codes, drives, opts):
    """Tip displacement and angle (cos and sin parts), the condition number, the error estimate
    and the solve's success at each frequency (`jax.vmap`). The ends are data (`codes`,
    `drives`): one compilation serves every pair."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    rho_l = rod.density(L)
    eps = jnp.finfo(dtype).eps
    rtol = opts["stepsize_controller"].rtol
    rows0, _ = homogeneous_rows(rod, codes[0], at_end=False)
    rows1, _ = homogeneous_rows(rod, codes[1], at_end=True)

    def one(w):
        phi, ok, _ = _fundamental(rod, w[None], L[None], opts)
        d = _balance(rod, w) ** jnp.arange(4, dtype=dtype)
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
        base: the end at $s = 0$ (default `jaxrod.Heaved(1.0)`: a unit base heave).
        end: the end at $s = L$ (default `"free"`).
        solver, stepsize_controller, max_steps, adjoint: as in `jaxrod.natural_frequencies`.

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
    rod = _as_rod(rod)
    base = Heaved(1.0) if base is None else as_end(base, "base")
    end = as_end(end, "end")
    if not isinstance(base, (Heaved, Pitched)) and not isinstance(end, (Heaved, Pitched)):
        raise ValueError(
            f"`frequency_response` needs a driven end (jaxrod.Heaved or jaxrod.Pitched), got "
            f"base={base!r}, end={end!r}."
        )
    opts = _options(solver, stepsize_controller, max_steps, adjoint)
    dtype = jnp.result_type(float)
    if _is_concrete(omega):
        w = np.asarray(omega, dtype=float)
        if w.ndim != 1 or w.shape[0] < 1 or not np.all(np.isfinite(w) & (w > 0)):
            raise ValueError(
                f"`omega` must be a 1-d array of positive finite numbers, got {omega!r}."
            )
    omega = jnp.asarray(omega, dtype)
    codes = jnp.asarray([kind_code(base), kind_code(end)], jnp.int32)
    drives = jnp.stack([end_drive(base), end_drive(end)]).astype(dtype)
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
    )
