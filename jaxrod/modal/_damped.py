r"""Resonance curves and damped modes of a rod in a viscous medium (`jaxrod.model._medium`).

**The driven response.** At each real drive frequency $\omega$ the complex state
$Z = (N, -\omega^2\tilde\mu Y, -\omega^2\tilde\mu\Theta, -\omega^2\tilde\mu\Theta')$ solves
$Z' = A Z$ with the complex operator of `jaxrod.model._medium` ($\tilde\mu = \mu + i\xi_\perp/
\omega$), its fundamental matrix $\Phi$ integrated as real and imaginary parts
(`jaxrod.schemes._medium.MediumField`). The four end conditions (the consistent model's real unit
rows, a driven end's complex values) give a $4\times4$ complex system for $Z(0)$, solved in
balanced variables as in a vacuum; the tip's complex amplitude is $Y(L) = -Z_1(L)/(\omega^2
\tilde\mu(L))$, $y(L, t) = \mathrm{Re}[Y e^{-i\omega t}]$: `tip_cos`, `tip_sin` are its real and
imaginary parts. The drag makes the system regular at every real $\omega$: the peaks are finite.

**Damped modes.** A free vibration $\mathrm{Re}[Z(s)e^{-i\omega t}]$ with homogeneous ends needs
$D(\omega) = \det(R_L\,\Phi(L; \omega)\,N_0) = 0$ ($N_0$ spans the base's null space, $R_L$ the
tip's rows): $D$ is analytic in complex $\omega$ (the operator is polynomial in $\omega$ and
$1/\omega$), its zeros $\omega = \omega_r - i\gamma$ ($\gamma > 0$: the amplitude decays as
$e^{-\gamma t}$; quality factor $Q = \omega_r/(2\gamma)$). Roots are symmetric under
$\omega \to -\bar\omega$; those with $\omega_r > 0$ are reported, ascending in $\omega_r$.

**How they are found.** By continuation from the undamped roots (`jaxrod.natural_frequencies` of
the same rod in a vacuum): $\xi_\perp$ is scaled by $t$ from 0 to 1 in steps, and at each step a
complex secant iteration on $D$ starts from the previous root (extrapolated linearly). A step is
accepted when every root converged and moved less than a quarter of its distance to the nearest
other root (or mirror image) of the previous step; otherwise it is halved. Then, at $t = 1$, two
checks by the argument principle ($\frac{1}{2\pi}\oint d\arg D$, sampled until no step of
$\arg D$ exceeds $\pi/4$):

- a circle around each root, of radius a third of its distance to the nearest other root, must
  wind once (one simple root there: the continuation did not land two modes on one root, nor on
  a double root);
- a box containing the first $n$ roots (real parts from half the first to midway between the
  $n$-th and the $(n+1)$-th, imaginary parts from twice the lowest to a margin above the real
  axis) must wind exactly $n$ times: no root the continuation missed lies in it.

Both counts are reported (`circle_count`, `box_count`) and `ok` needs them to agree. $D$ is
analytic where $\tilde\mu(s) \ne 0$ and $\omega \ne 0$, i.e. off the imaginary axis
($\tilde\mu = 0$ at $\omega = -i\xi_\perp(s)/\mu(s)$): the box and the circles (a third of
the distance to the mirror image $-\bar\omega$ at most) stay in the right half-plane. What the
box cannot see is said with it: a root more strongly damped than its bottom (twice the largest
decay rate found), e.g. an overdamped branch far below the real axis.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ..model._medium import check_medium_options as _check_options
from ..model._medium import complex_mass, medium_drive_values
from ._damped_shapes import _balance, complex_fundamental, damped_shapes, end_rows
from ._mode_shapes import SHAPE_TOL

#: The batch of complex frequencies of one determinant evaluation (one compiled program).
_BATCH = 32


class _Scaled(eqx.Module):
    """A medium whose normal drag is `scale` times another's (the continuation in $\\xi$)."""

    medium: object
    scale: jax.Array

    def normal(self, s):
        return self.scale * self.medium.normal(s)


def _phi_end(rod, medium, omega, opts):
    r"""Complex $\Phi(L)$ `(n, 4, 4)` for the `(n,)` (complex or real) frequencies, and ok."""
    L = rod.length.astype(jnp.result_type(float))
    phi, ok = complex_fundamental(rod, medium, omega, L[None], opts)
    return phi[0], ok


def check_medium_options(rod, medium, scheme="continuous"):
    """The medium's own checks (either model: the seed's (4.4) with rho -> rho~ and its complex
    no-moment row, or the consistent model's operator; `jaxrod.model._medium`)."""
    return _check_options(rod, medium, scheme)


# --------------------------------------------------------------------------------------------------
# The driven response
# --------------------------------------------------------------------------------------------------


@eqx.filter_jit
def medium_response(rod, medium, omega, codes, drives, opts):
    """Tip displacement and angle (real and imaginary parts), cond, error estimate and ok at each
    real frequency of `omega` (the complex system of the module docstring)."""
    dtype = jnp.result_type(float)
    L = rod.length.astype(dtype)
    eps = jnp.finfo(dtype).eps
    rtol = opts["stepsize_controller"].rtol

    def one(w):
        rows0 = end_rows(rod, medium, codes, 0, w[None])[0][0]
        rows1 = end_rows(rod, medium, codes, 1, w[None])[0][0]
        phi, ok = _phi_end(rod, medium, w[None], opts)
        d = _balance(rod, medium, w) ** jnp.arange(4, dtype=dtype)
        phi_t = phi[0] / d[:, None] * d[None, :]
        v0 = medium_drive_values(rod, medium, w, jnp.zeros((), dtype), drives[0])
        v1 = medium_drive_values(rod, medium, w, L, drives[1])
        values = jnp.concatenate([v0, v1])
        values = values[:, 0] + 1j * values[:, 1]
        system = jnp.concatenate([rows0 * d[None, :], (rows1 * d[None, :]) @ phi_t])
        norm = jnp.sqrt(jnp.sum(jnp.abs(system) ** 2, axis=1))
        system = system / norm[:, None]
        z0 = jnp.linalg.solve(system, values / norm)
        sv = jnp.linalg.svd(system, compute_uv=False)
        cond = sv[0] / sv[-1]
        tip_t = phi_t @ z0
        columns = jnp.sqrt(jnp.sum(jnp.abs(phi_t) ** 2, axis=0))
        size = jnp.sqrt(jnp.sum(jnp.abs(tip_t) ** 2))
        growth = (columns @ jnp.abs(z0)) / jnp.where(size > 0, size, 1.0)
        tip = tip_t * d
        mass, _ = complex_mass(rod, medium, L, w)
        f = -1.0 / (w**2 * mass)
        y, th = f * tip[1], f * tip[2]
        disp = jnp.stack([jnp.real(y), jnp.imag(y)])
        angle = jnp.stack([jnp.real(th), jnp.imag(th)])
        return disp, angle, cond, eps * cond + rtol * growth, ok

    return jax.vmap(one)(omega)


# --------------------------------------------------------------------------------------------------
# Damped modes
# --------------------------------------------------------------------------------------------------


@eqx.filter_jit
def _determinant(rod, medium, scale, omega_re, omega_im, codes, opts):
    r"""$D(\omega)$ (real, imaginary parts) at `_BATCH` complex frequencies, and ok."""
    omega = omega_re + 1j * omega_im
    scaled = _Scaled(medium, scale)
    _, null0 = end_rows(rod, scaled, codes, 0, omega)
    rows1, _ = end_rows(rod, scaled, codes, 1, omega)
    phi, ok = _phi_end(rod, scaled, omega, opts)
    m = jnp.einsum("nij,njk,nkl->nil", rows1, phi, null0)
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    return jnp.real(det), jnp.imag(det), ok


class _Det:
    """$D$ at any number of complex frequencies, in padded batches (one compilation)."""

    def __init__(self, rod, medium, codes, opts):
        self.args = (rod, medium, codes, opts)
        self.calls = 0
        self.ok = True

    def __call__(self, omega, scale=1.0):
        omega = np.asarray(omega, complex).ravel()
        rod, medium, codes, opts = self.args
        out = np.empty(omega.shape, complex)
        for start in range(0, omega.size, _BATCH):
            chunk = omega[start : start + _BATCH]
            pad = np.full(_BATCH, chunk[-1] if chunk.size else 1.0, complex)
            pad[: chunk.size] = chunk
            re, im, ok = _determinant(
                rod, medium, jnp.asarray(scale, float), jnp.asarray(pad.real),
                jnp.asarray(pad.imag), codes, opts,
            )  # fmt: skip
            self.calls += 1
            self.ok = self.ok and bool(ok)
            out[start : start + chunk.size] = (np.asarray(re) + 1j * np.asarray(im))[: chunk.size]
        return out


def _secant(det, start, scale, iterations=40):
    """Complex secant iterations from `start` `(n,)`: roots, converged `(n,)`."""
    x0 = np.asarray(start, complex)
    x1 = x0 * (1 + 1e-6) + 1e-6j * np.abs(x0)
    f0, f1 = det(x0, scale), det(x1, scale)
    done = np.zeros(x0.shape, bool)
    for _ in range(iterations):
        denom = f1 - f0
        step = np.where(denom != 0, f1 * (x1 - x0) / np.where(denom != 0, denom, 1), 0)
        step = np.where(done, 0, step)
        x0, f0 = x1, f1
        x1 = x1 - step
        done = done | (np.abs(step) <= 1e-14 * np.abs(x1)) | (f1 == 0)
        if done.all():
            break
        f1 = det(x1, scale)
    return x1, done


def _nearest(roots):
    """Distance from each root to the nearest other root or mirror image $-\\bar\\omega$."""
    pts = np.concatenate([roots, -np.conj(roots)])
    d = np.abs(roots[:, None] - pts[None, :])
    d[np.arange(roots.size), np.arange(roots.size)] = np.inf
    return d.min(axis=1)


def _winding(det, path, refine=6, limit=math.pi / 4):
    r"""$\frac1{2\pi}\oint d\arg D$ on the closed polygon `path` (sampled more finely until no step
    of $\arg D$ exceeds `limit`): (count, the largest step, the mean of $|D|$ there); the count
    is -1 where `refine` rounds of halving left a step above `limit` (not resolved)."""
    pts = np.asarray(path, complex)
    vals = det(pts)
    for _ in range(refine):
        steps = np.angle(np.roll(vals, -1) / vals)
        bad = np.abs(steps) > limit
        if not bad.any():
            break
        mids = (pts + np.roll(pts, -1)) / 2
        new = det(mids[bad])
        order_p, order_v = [], []
        k = 0
        for i in range(pts.size):
            order_p.append(pts[i])
            order_v.append(vals[i])
            if bad[i]:
                order_p.append(mids[i])
                order_v.append(new[k])
                k += 1
        pts, vals = np.asarray(order_p), np.asarray(order_v)
    steps = np.angle(np.roll(vals, -1) / vals)
    largest = float(np.abs(steps).max())
    count = int(round(steps.sum() / (2 * math.pi))) if largest <= limit else -1  # unresolved
    return count, largest, np.abs(vals).mean()


class DampedFrequencies(eqx.Module):
    r"""The result of `jaxrod.natural_frequencies(..., medium=...)`: complex frequencies of the
    damped modes, $\omega = \omega_r - i\gamma$, and how sure they are.

    How they are found (`jaxrod.modal._damped`): continuation in $\xi_\perp$ from the vacuum's
    roots (complex secant steps; a step is halved when a root does not converge or moves more
    than a quarter of the way to its nearest neighbour or mirror image $-\bar\omega$), then the
    argument principle, $\frac1{2\pi}\oint d\arg D$ of the boundary determinant (sampled until
    no step of $\arg D$ exceeds $\pi/4$), on a circle around each root (one root each) and on a
    box around the first `n` (exactly `n`: none missed, none doubled). A root more strongly
    damped than the box's bottom (twice the largest decay rate found) is outside what it sees.

    Attributes:
        omega: `(n,)` complex frequencies, ascending in their real part.
        undamped: `(n,)` the vacuum's natural frequencies the continuation started from.
        residual: `(n,)` $|D(\omega)|/|D|_{\text{circle}}$: the determinant at the root relative to
            its mean modulus on the root's check circle.
        converged: `(n,)` the final secant iterations converged to 1e-14 relative.
        circle_count: `(n,)` the argument principle's count on a circle around each root (1;
            -1 where the sampling could not resolve $\arg D$ on it).
        box_count: the count in the box around the first `n` roots (`n`; -1 unresolved).
        box: `(re_lo, re_hi, im_lo, im_hi)` of that box.
        steps: how many continuation steps in $\xi$ were taken.
        evaluations: how many determinants were evaluated.
        ode_ok: every ODE solve succeeded.
        boundary: e.g. `"clamped-free"`.
        s: `(N,)` the arc-length points of the shapes (None without `shapes=True`).
        theta: `(n, N)` complex angle shapes $\Theta(s)$, a free vibration being
            $\theta = \mathrm{Re}[\Theta(s)e^{-i\omega t}]$ (None without shapes).
        y: `(n, N)` complex displacement shapes $Y(s)$, 1 where $|Y|$ is largest (None
            without shapes).
        shape_error: `(n,)` estimated (upper) relative error of the shapes (None without).
    """

    omega: Array
    undamped: Float[Array, " n"]
    residual: Float[Array, " n"]
    converged: Bool[Array, " n"]
    circle_count: Array
    box_count: int = eqx.field(static=True)
    box: tuple = eqx.field(static=True)
    steps: int = eqx.field(static=True)
    evaluations: int = eqx.field(static=True)
    ode_ok: bool = eqx.field(static=True)
    boundary: str = eqx.field(static=True)
    s: Array | None = None
    theta: Array | None = None
    y: Array | None = None
    shape_error: Array | None = None

    @property
    def omega_r(self):
        """`(n,)` the oscillation's angular frequency, $\\mathrm{Re}\\,\\omega$."""
        return jnp.real(self.omega)

    @property
    def decay(self):
        """`(n,)` the decay rate $\\gamma = -\\mathrm{Im}\\,\\omega$ ($e^{-\\gamma t}$)."""
        return -jnp.imag(self.omega)

    @property
    def quality(self):
        """`(n,)` the quality factor $Q = \\omega_r/(2\\gamma)$."""
        return self.omega_r / (2 * self.decay)

    @property
    def frequency_ok(self):
        """`(n,)`: converged, and one root in its circle."""
        return self.converged & (self.circle_count == 1) & bool(self.ode_ok)

    @property
    def shape_ok(self):
        """`(n,)`: the frequency trusted and the shape's estimated error at most `SHAPE_TOL`
        ($10^{-4}$; $10^{-2}$ in float32); None without shapes."""
        if self.theta is None:
            return None
        tol = SHAPE_TOL if jnp.real(self.omega).dtype == jnp.float64 else 1e-2
        return self.frequency_ok & (self.shape_error <= tol)

    @property
    def ok(self):
        """Every root (and, when computed, every shape) trusted and the box holds exactly `n`
        roots."""
        n = self.omega.shape[0]
        good = self.frequency_ok if self.theta is None else self.shape_ok
        return bool(jnp.all(good)) and self.box_count == n

    def problems(self) -> list[str]:
        out = []
        if not self.ode_ok:
            out.append("an ODE solve failed (max_steps or step-size failure)")
        n = self.omega.shape[0]
        for i in range(n):
            if not bool(self.frequency_ok[i]):
                out.append(
                    f"mode {i + 1}: untrusted (converged {bool(self.converged[i])}, "
                    f"{int(self.circle_count[i])} root(s) in its circle)"
                )
            elif self.theta is not None and not bool(self.shape_ok[i]):
                out.append(
                    f"mode {i + 1}: shape untrusted (estimated error "
                    f"{float(self.shape_error[i]):.2g}: growing solutions cancel; tighten rtol)"
                )
        if self.box_count != n:
            out.append(
                f"the argument principle counts {self.box_count} roots in the box "
                f"{self.box} where {n} were found: a mode may be missing or doubled"
            )
        return out

    def report(self) -> str:
        n = self.omega.shape[0]
        lines = [
            f"damped natural frequencies in a viscous medium, {self.boundary} "
            "(omega = omega_r - i gamma, e^{-i omega t}; continuation in xi from the vacuum, "
            f"{self.steps} steps)",
            "  mode       omega_r     decay gamma          Q      undamped  residual  circle"
            + ("  shape error" if self.theta is not None else ""),
        ]
        for i in range(n):
            flag = "" if bool(self.frequency_ok[i]) else "  UNTRUSTED"
            shape = ""
            if self.theta is not None:
                shape = f" {float(self.shape_error[i]):12.2g}"
                if not flag and not bool(self.shape_ok[i]):
                    flag = "  (shape untrusted)"
            lines.append(
                f"  {i + 1:4d} {float(self.omega_r[i]):13.8g} {float(self.decay[i]):15.8g} "
                f"{float(self.quality[i]):10.4g} {float(self.undamped[i]):13.8g} "
                f"{float(self.residual[i]):9.2g} {int(self.circle_count[i]):7d}{shape}{flag}"
            )
        lines.append(
            f"  argument principle: {self.box_count} root(s) in the box Re in "
            f"[{self.box[0]:.6g}, {self.box[1]:.6g}], Im in [{self.box[2]:.6g}, "
            f"{self.box[3]:.6g}] ({n} found)"
        )
        lines += [f"  problem: {p}" for p in self.problems()]
        return "\n".join(lines)


def _box_path(re_lo, re_hi, im_lo, im_hi, per_side=32):
    t = np.linspace(0.0, 1.0, per_side, endpoint=False)
    a, b = complex(re_lo, im_lo), complex(re_hi, im_lo)
    c, d = complex(re_hi, im_hi), complex(re_lo, im_hi)
    return np.concatenate([a + (b - a) * t, b + (c - b) * t, c + (d - c) * t, d + (a - d) * t])


def damped_modes(rod, medium, n, codes, boundary, undamped, opts, max_steps=64, s=None):
    r"""The first `n` damped modes by continuation from `undamped` (`(n + 1,)` real, the vacuum's
    first `n + 1` natural frequencies), checked by the argument principle (module docstring);
    with `s` (points), their complex shapes too (`damped_shapes`)."""
    check_medium_options(rod, medium, "continuous")
    det = _Det(rod, medium, codes, opts)
    roots = np.asarray(undamped, complex)
    if not np.all(np.isfinite(roots)):
        raise ValueError(
            "the undamped natural frequencies the continuation starts from were not all found "
            f"({np.asarray(undamped)!r})"
        )
    roots, done = _secant(det, roots, 0.0)
    t, dt, steps, prev = 0.0, 0.125, 0, None
    while t < 1.0:
        if steps >= max_steps:
            break
        dt = min(dt, 1.0 - t)
        guess = roots if prev is None else roots + (roots - prev[0]) * dt / prev[1]
        new, done = _secant(det, guess, t + dt)
        moved = np.abs(new - roots)
        if done.all() and np.all(moved < 0.25 * _nearest(roots)):
            prev, roots, t = (roots, dt), new, t + dt
            dt *= 1.5
        else:
            dt /= 2
            if dt < 1e-6:
                break
        steps += 1
    order = np.argsort(roots.real)
    roots, done = roots[order], done[order]
    found = roots[:n]
    radius = _nearest(roots)[:n] / 3
    circle = np.exp(2j * np.pi * np.arange(32) / 32)
    counts, residual = [], []
    at_roots = det(found)
    for r0, rad, value in zip(found, radius, at_roots):
        count, _, ring = _winding(det, r0 + rad * circle)
        counts.append(count)
        residual.append(float(np.abs(value) / ring))
    re_lo = 0.5 * found[0].real
    re_hi = 0.5 * (roots[n - 1].real + roots[n].real)
    im_lo = 2 * min(found.imag.min(), 0.0) - 0.1 * re_lo
    im_hi = 0.1 * re_lo
    box_count = _winding(det, _box_path(re_lo, re_hi, im_lo, im_hi))[0]
    shapes = {}
    ode_ok = det.ok
    if s is not None:
        theta, disp, error, shape_ok = damped_shapes(
            rod, medium, jnp.asarray(found), codes, s, opts
        )
        shapes = dict(s=s, theta=theta, y=disp, shape_error=error)
        ode_ok = ode_ok and bool(shape_ok)
    return DampedFrequencies(
        omega=jnp.asarray(found),
        undamped=jnp.asarray(np.sort(np.asarray(undamped, float))[:n]),
        residual=jnp.asarray(residual),
        converged=jnp.asarray(done[:n] & (t >= 1.0)),
        circle_count=jnp.asarray(counts),
        box_count=box_count,
        box=(float(re_lo), float(re_hi), float(im_lo), float(im_hi)),
        steps=steps,
        evaluations=det.calls * _BATCH,
        ode_ok=ode_ok,
        boundary=boundary,
        **shapes,
    )
