r"""Natural frequencies and mode shapes of the rod: `jaxrod.natural_frequencies` and its result.

**What a natural frequency is in this model.** A mode of angular frequency $\omega = mP$ has
$n_1 = b_1\cos\omega t + b_2\sin\omega t$ with $b$ solving (4.4), $\rho$ pointwise (Section 5.3):

$$\frac{B}{\omega^2\rho} b'''' + \frac{B'}{\omega^2\rho} b''' + I\,b'' - b = 0
\quad\iff\quad B b'''' + B' b''' = \omega^2\rho\,(b - I b'').$$

With the homogeneous conditions of two undriven ends (`jaxrod.boundary_bvp`: clamped, pinned,
free, sliding) this has only $b = 0$, except at the $\omega$ where the two-point problem is
singular: those are the natural frequencies, the eigenvalues of the pencil above, and their
nonzero $b$ are the mode shapes, $\theta = -b''/(\omega^2\rho)$ (4.9) and $y = -b'/(\omega^2\rho)$
(the transverse displacement, `jaxrod.model._boundary`). Near them a driven rod resonates
(`jaxrod.frequency_response`, `jaxrod.modal._response`). For a uniform rod the model is the Rayleigh
beam $(B y'')'' = \omega^2(\rho y - (\rho I y')')$: with $I \to 0$ the classical Euler-Bernoulli
$\beta_n L$ ($\beta^4 = \omega^2\rho/B$); for uniform $\rho$ (any $B(s)$, $I(s)$ with the exact
$B'$) it is self-adjoint and the shapes are orthogonal,
$\int_0^L \rho\,(y_i y_j + I\theta_i\theta_j)\,ds = 0$. With $\rho(s)$ pointwise the operator is
not self-adjoint, and eigenvalues could in principle leave the real axis (they are then not found).

**How they are computed**, one module per step:

- `jaxrod.modal._determinant`: the boundary determinant $F(\omega) \in [-1, 1]$ by the
  compound-matrix method (the exterior product of the two solutions that meet the base conditions,
  in balanced variables, kept at unit norm): it never overflows and loses no precision to the
  exponential growth of the solutions, and it vanishes exactly at the natural frequencies;
- `jaxrod.modal._roots`: its sign changes bracketed on a scan uniform in the WKB phase and refined
  to a few ulps, and $d\omega/dp$ by the implicit function theorem;
- `jaxrod.modal._mode_shapes`: the shapes at the roots, built from both ends;
- `jaxrod.modal._modal`: what they share (options, the core's ODE solve, balanced variables).

This module runs them in order and says how far each result can be trusted.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ..model._boundary import KINDS, End, LoadedEnds, end_loads, homogeneous, parse_boundary
from ..model._profiles import _is_concrete
from ._damped import check_medium_options, damped_modes
from ._modal import medium_rod, shape_points, solve_options
from ._mode_shapes import SHAPE_TOL, mode_shapes
from ._roots import SCAN_MARGIN, implicit_roots, spectrum

#: The most modes `natural_frequencies` computes in one call: the scan costs `scan_density`
#: ODE solves a mode (16 by default), 16,000 at the limit; and modes that high are beyond the
#: model's trust anyway (the command line stops at 64).
MAX_MODES = 1000


def rigid_body_modes(base, end) -> int:
    r"""How many rigid-body modes ($\omega = 0$: $y = c_0 + c_1 s$) the two ends allow.

    Clamped fixes $y$ and $\theta$, pinned $y$, sliding $\theta$, free nothing; the rigid motions
    meet every force condition. Free-free: 2 (translation, rotation); pinned-free, sliding-free,
    sliding-sliding: 1; the others 0. They are excluded from `natural_frequencies`.
    """
    rows = []
    for one, s in ((base, 0.0), (end, 1.0)):
        kind = homogeneous(one)
        # a jaxrod.End's spring holds y at omega = 0, its torsional spring theta
        spring = isinstance(one, End) and not _zero(one.spring)
        torsion = isinstance(one, End) and not _zero(one.torsion)
        if kind in ("clamped", "pinned") or spring:
            rows.append([1.0, s])
        if kind in ("clamped", "sliding") or torsion:
            rows.append([0.0, 1.0])
    rank = np.linalg.matrix_rank(np.asarray(rows)) if rows else 0
    return 2 - int(rank)


def _zero(value) -> bool:
    return _is_concrete(value) and float(np.asarray(value)) == 0


def _label(end, kind) -> str:
    """`free` or, for a loaded end, e.g. `free[mass=0.2]`."""
    if not isinstance(end, End):
        return kind
    names = ("mass", "inertia", "spring", "torsion")
    parts = [
        f"{n}={float(np.asarray(getattr(end, n))):g}" if _is_concrete(getattr(end, n)) else n
        for n in names
        if not _zero(getattr(end, n))
    ]
    return f"{kind}[{', '.join(parts)}]"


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
            ends (see `jaxrod.modal._mode_shapes`): about rtol times $e^{\int\alpha\,ds/2}$, growing
            with the mode.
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
    shapes: bool | None = None,
    scan_density: int = 16,
    solver=None,
    stepsize_controller=None,
    max_steps: int = 16384,
    adjoint=None,
    medium=None,
) -> NaturalFrequencies:
    r"""The first `n` natural frequencies and mode shapes of a rod with two undriven ends.

    See `jaxrod.modal._natural`'s docstring for what a natural frequency is in this model and how it
    is computed: the roots of the boundary determinant (compound-matrix form, normalised, well
    conditioned for high modes) bracketed by a scan and refined to a few ulps.

    Args:
        rod: a `jaxrod.Rod` (or a `jaxrod.Scene`, whose rod is used).
        n: how many modes (the lowest; rigid-body modes at $\omega = 0$ are excluded; at most
            `MAX_MODES`, 1000).
        boundary: `"base-end"` with each of `"clamped"`, `"pinned"`, `"free"`, `"sliding"`
            (e.g. `"clamped-free"`, `"clamped-clamped"`, `"clamped-pinned"`, `"pinned-pinned"`,
            `"free-free"`), or a `(base, end)` pair; a `jaxrod.Heaved`/`Pitched` end counts as
            clamped (its drive switched off; `Heaved(h, angle="free")` as pinned), a loaded
            `jaxrod.End` carries its masses and springs.
        s: points for the mode shapes (default `linspace(0, L, points + 1)`).
        points: see `s`.
        shapes: compute the mode shapes (one more ODE solve; default True in a vacuum, False in
            a medium, where `shapes=True` gives the complex shapes). Without them, `omega` is
            differentiable in forward and reverse mode with the default options.
        scan_density: scan points per $\pi$ of WKB phase (default 16; roots are ~$\pi$ apart).
        solver, stepsize_controller, max_steps, adjoint: the ODE solves (defaults
            `diffrax.Dopri8()`, `diffrax.PIDController(rtol=1e-12, atol=1e-14)` in float64,
            `(1e-6, 1e-8)` in float32; `adjoint` is used by the shapes' solve, e.g.
            `diffrax.ForwardMode()` to differentiate shapes in forward mode).
        medium: None (a vacuum), or a `jaxrod.Viscous` (a Scene's medium is taken from a Scene
            passed as `rod`): the damped modes, complex $\omega = \omega_r - i\gamma$, by
            continuation in $\xi$ from the vacuum's roots, checked by the argument principle
            (`jaxrod.modal._damped`); returns a `jaxrod.modal._damped.DampedFrequencies`
            (`omega_r`, `decay`, `quality`, `report()`; with `shapes=True` also the complex
            `y`, `theta`, `shape_error`, `shape_ok`). Concrete inputs, ends without loads,
            either model (the seed's with its complex no-moment row).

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
    rod, medium = medium_rod(rod, medium)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"`n` must be an integer >= 1, got {n!r}.")
    if medium is not None:
        return _damped_frequencies(
            rod, n, boundary, medium, shapes, s, points, solver, stepsize_controller, max_steps,
            adjoint,
        )  # fmt: skip
    shapes = True if shapes is None else shapes
    if not (isinstance(scan_density, (int, np.integer)) and scan_density >= 4):
        raise ValueError(f"`scan_density` must be an integer >= 4, got {scan_density!r}.")
    if n > MAX_MODES:
        raise ValueError(
            f"`n` must be at most {MAX_MODES}, got {n!r}: the scan solves about "
            f"{scan_density * (int(n) + SCAN_MARGIN):,} ODEs (`scan_density` per mode) and holds "
            "as many determinants, before any mode is refined; ask for fewer modes"
        )
    ends = parse_boundary(boundary)
    base, end = homogeneous(ends[0]), homogeneous(ends[1])
    codes = jnp.asarray([KINDS.index(base), KINDS.index(end)], jnp.int32)
    if any(isinstance(x, End) for x in ends):  # loaded ends: rows that depend on omega
        codes = LoadedEnds(codes, jnp.stack([end_loads(x) for x in ends]))
    opts = solve_options(solver, stepsize_controller, max_steps, adjoint)
    s = shape_points(rod, s, points)
    n = int(n)

    dynamic, static = eqx.partition(rod, eqx.is_inexact_array)
    frozen = eqx.combine(jax.lax.stop_gradient(dynamic), static)
    theta_hi = (n + SCAN_MARGIN) * math.pi
    concrete = _is_concrete(rod)
    for _ in range(5):
        count = int(math.ceil(scan_density * theta_hi / math.pi))
        out = spectrum(frozen, n, codes, count, theta_hi, opts)
        if not concrete or bool(jnp.all(out["found"])):
            break
        theta_hi *= 2
    found, grid = out["found"], out["grid"]
    # a missing mode is carried at a harmless frequency and reported as NaN
    root = jnp.where(found, out["root"], grid[-1])
    safe = implicit_roots(rod, root, codes=codes, opts=opts)
    omega = jnp.where(found, safe, jnp.nan)
    theta = r = None
    shape_error = jnp.full((n,), jnp.nan, grid.dtype)
    ode_ok = out["ok"]
    if shapes:
        theta, disp, shape_error, shape_ode_ok = mode_shapes(rod, safe, codes, s, opts)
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
        boundary=f"{_label(ends[0], base)}-{_label(ends[1], end)}",
        rigid_modes=rigid_body_modes(*ends),
    )


def _damped_frequencies(
    rod, n, boundary, medium, shapes, s, points, solver, controller, max_steps, adjoint
):
    """`natural_frequencies` in a medium (`jaxrod.modal._damped`)."""
    check_medium_options(rod, medium, "continuous")
    if not _is_concrete((rod, medium)):
        raise ValueError("damped modes (`medium`) need concrete inputs (not under jax.jit).")
    rho = np.asarray(jax.vmap(rod.density)(jnp.linspace(0.0, 1.0, 33) * rod.length))
    if not np.all(rho > 0):
        raise ValueError(
            f"damped modes of a rod with `density` {rho.min():g} somewhere: the continuation "
            "starts from the vacuum's modes, which need a positive density."
        )
    ends = parse_boundary(boundary)
    base, end = homogeneous(ends[0]), homogeneous(ends[1])
    codes = jnp.asarray([KINDS.index(base), KINDS.index(end)], jnp.int32)
    if any(isinstance(x, End) for x in ends):  # loaded ends: rows formed at each frequency
        codes = LoadedEnds(codes, jnp.stack([end_loads(x) for x in ends]))
    base, end = _label(ends[0], base), _label(ends[1], end)
    kw = dict(solver=solver, stepsize_controller=controller, max_steps=max_steps)
    vacuum = natural_frequencies(rod, n + 1, boundary, shapes=False, **kw)
    if not bool(jnp.all(vacuum.frequency_ok)):
        raise ValueError(
            "damped modes: the vacuum's modes the continuation starts from are not trusted:\n"
            + vacuum.report()
        )
    opts = solve_options(solver, controller, max_steps, adjoint)
    s = shape_points(rod, s, points) if shapes else None
    return damped_modes(rod, medium, n, codes, f"{base}-{end}", vacuum.omega, opts, s=s)
