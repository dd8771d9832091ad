r"""The rod in a viscous medium: resistive-force drag in the linear theory, one complex mass.

**The fluid's force.** At the Reynolds numbers of flagella and cilia the fluid's force per unit
length on a slender filament is, to leading order in $1/\ln(\text{length}/a)$, local and linear
in the filament's velocity $\mathbf v = r_t$ (resistive-force theory; Gray & Hancock 1955,
Lighthill 1976):

$$\mathbf f = -\xi_\perp(\mathbf v\cdot\mathbf d_1)\,\mathbf d_1
- \xi_\parallel(\mathbf v\cdot\mathbf d_3)\,\mathbf d_3 ,$$

with $\mathbf d_3 = (\cos\theta, \sin\theta)$ the tangent and $\mathbf d_1 = (-\sin\theta,
\cos\theta)$ the normal. This is the seed's $f(s)$ of Section 2, which its Section 3.1 drops.

**Linearised.** For small $\theta$ (the model's regime, `jaxrod.model._consistent`) the
centre-line is $r = (s + O(\epsilon^2),\ y(s, t))$, so $\mathbf v = (O(\epsilon^2), y_t)$,
$\mathbf v\cdot\mathbf d_1 = y_t + O(\epsilon^3)$ and $\mathbf v\cdot\mathbf d_3 =
O(\epsilon^2)$. The normal drag $-\xi_\perp y_t\,\mathbf d_1$ is of first order; the tangential
drag is of second order and lies along $\mathbf d_3$, so it enters only the balance of the tension
$n_3$ (itself of second order): **$\xi_\parallel$ does not enter the linear theory of the
transverse motion** (it matters for the thrust, which is of second order). A slender filament's
resistive torque per unit length is $O(\mu_f a^2\omega)$, smaller than $\xi_\perp$'s moment by
$(a/\text{length})^2$, and is left out as the fluid's share of the rotary inertia would be.

The $\mathbf d_1$ part of (3.1), with $\mu(s)$ the mass per unit length, becomes

$$n_1' = \mu\,y_{tt} + \xi_\perp\,y_t, \qquad \theta = y', \qquad
(B\theta')' + n_1 = J\,\theta_{tt},$$

(the fluid's force $-\xi_\perp y_t$ moved to the side of the inertia, whose sign it shares: it
resists the motion as the inertia does, a quarter period later).

**One Fourier mode: the sign convention.** Every field of a mode is $f_1\cos\omega t +
f_2\sin\omega t$ (the seed's (3.18)). With the drag, $\partial_t$ maps the cos component onto
the sin one, so the two are no longer independent; together they are one complex amplitude,

$$f(s, t) = f_1\cos\omega t + f_2\sin\omega t = \mathrm{Re}\big[F(s)\,e^{-i\omega t}\big],
\qquad F = f_1 + i f_2,$$

and $\partial_t \to -i\omega$, $\partial_t^2 \to -\omega^2$. The force balance is
$N' = (-\omega^2\mu - i\omega\xi_\perp)\,Y$: **$-\omega^2\mu$ becomes
$-\omega^2\mu - i\omega\xi_\perp = -\omega^2\tilde\mu$ with the complex mass per length**

$$\tilde\mu(s) = \mu(s) + \frac{i\,\xi_\perp(s)}{\omega},$$

(with $e^{+i\omega t}$ instead, $F = f_1 - i f_2$ and $\tilde\mu = \mu - i\xi_\perp/\omega$: the
issue's $m^2P^2\mu - i\,mP\xi_\perp$). The moment equation keeps its real $\omega^2 J$.

**The state.** Exactly the consistent model's (`jaxrod.model._consistent`), with $\mu \to
\tilde\mu$ where the force equation has it:

$$Z = (N,\ -\omega^2\tilde\mu Y,\ -\omega^2\tilde\mu\Theta,\ -\omega^2\tilde\mu\Theta'), \qquad
Z' = A Z,\quad A = \begin{pmatrix} 0&1&0&0\\ 0&g&1&0\\ 0&0&g&1\\ c_0&0&-c_2&g-c_3
\end{pmatrix},$$

$g = \tilde\mu'/\tilde\mu$, $c_0 = \omega^2\tilde\mu/B$, $c_2 = \omega^2 J/B$, $c_3 = B'/B$: only
$g$ and $c_0$ are complex. $\tilde\mu \ne 0$ wherever $\xi_\perp > 0$, so a filament without mass
($\mu = 0$, the pure viscous limit) is allowed in a medium (and refused in a vacuum, where
$\tilde\mu = \mu = 0$ leaves the state undefined). With $\xi_\perp = 0$ everything is the vacuum's,
$Z = b_1 + i b_2$ with the real cos and sin states $b_1$, $b_2$.

**The ends.** The rows are the consistent model's, real unit rows (free: $Z_0 = Z_3 = 0$, ...);
a heave $y = h\cos(\omega t - \phi)$ is $Y = h e^{i\phi}$ ($\mathrm{Re}[h e^{i\phi}e^{-i\omega t}]
= h\cos(\omega t - \phi)$), i.e. $Z_1(0) = -\omega^2\tilde\mu(0)\,h e^{i\phi}$, a pitch likewise
in $Z_2$. A `jaxrod.Mode` keeps real numbers: in a medium its cos BVP holds the real parts of the
complex conditions' values and its sin BVP the imaginary parts (`jaxrod.boundary_mode(...,
medium=...)` builds them), its `gamma`, `delta` the real and imaginary parts of $Z(0)$.

**Output.** $\Theta = -Z_2/(\omega^2\tilde\mu)$, $\Theta' = -Z_3/(\omega^2\tilde\mu)$: the cos
and sin coefficients of $\theta$ and $\kappa$ are their real and imaginary parts, and the time
evaluation and the quadrature $r = r_0 + \int(\cos\theta, \sin\theta)$ are those of a vacuum.

**The seed model in a medium** (`model="seed"`, the seed's (4.4)). The seed reads (3.7) as
$n_1' = \rho\int_0^s\theta_{tt}$ and differentiates it as if $\rho$ were constant (Section 5.3:
$\rho$ pointwise), $n_1'' = \rho\,\theta_{tt}$. The drag stands beside the inertia in (3.7),
$n_1' = \rho y_{tt} + \xi_\perp y_t$, and read the same way ($\xi_\perp$ pointwise, its
$\xi_\perp'$ dropped as $\rho'$ is) it gives $n_1'' = \rho\theta_{tt} + \xi_\perp\theta_t$; per
mode ($\partial_t \to -i\omega$) $b'' = -\omega^2\tilde\rho\,\Theta$ with **the seed's $\rho$
become the complex $\tilde\rho = \rho + i\xi_\perp/\omega$**, so $\Theta = -b''/(\omega^2
\tilde\rho)$ (4.9) and $Y = -b'/(\omega^2\tilde\rho)$. The moment balance keeps its real rotary
inertia $J = \rho I$ ($J\theta_{tt} \to -\omega^2\rho I\,\Theta = (\rho/\tilde\rho)\,I\,b''$: the
fluid's torque is left out, as above), and $(B\Theta')' + b = (\rho/\tilde\rho)\,I\,b''$ with
$\Theta' = -b'''/(\omega^2\tilde\rho)$ in the seed's reading is (4.4) with $\rho \to \tilde\rho$
where $\rho$ is the mass:

$$\frac{B}{\omega^2\tilde\rho}\,b'''' + \frac{B'}{\omega^2\tilde\rho}\,b''' +
\frac{\rho}{\tilde\rho}\,I\,b'' - b = 0, \qquad b'''' = c_0 b - c_2 b'' - c_3 b''',$$

$c_0 = \omega^2\tilde\rho/B$ complex, $c_2 = \omega^2\rho I/B$ and $c_3 = B'/B$ real (the
vacuum's own $c_2$, $c_3$, `jaxrod.model._coefficients`). The state $Z = (b, b', b'', b''')$ is
complex; with constant $\rho$ and $\xi_\perp$ and $J = \rho I$ it is the consistent model's state
with the consistent operator above ($g = 0$), exactly as in a vacuum.

*Its ends* follow from the seed's reading with $\tilde\rho$ (`jaxrod.model._boundary`): $y$ fixed
$\iff b' = 0$, $\theta$ fixed $\iff b'' = 0$, no shear $\iff b = 0$, and, since $\Theta' =
-(b'''\tilde\rho - b''\tilde\rho')/(\omega^2\tilde\rho^2)$ at the end, **no moment $\iff b''' -
\tilde g\,b'' = 0$ with the complex $\tilde g = \tilde\rho'/\tilde\rho = (\rho' +
i\xi_\perp'/\omega)/(\rho + i\xi_\perp/\omega)$**: a complex row, which the cos and the sin BVPs
share (`medium_end_rows`; real where $\tilde g$ is, e.g. constant $\rho$ and $\xi_\perp$). A heave
is $b' = -\omega^2\tilde\rho\,h e^{i\phi}$, a pitch $b'' = -\omega^2\tilde\rho\,a e^{i\phi}$, as in
the consistent model. The output is $\Theta = -b''/(\omega^2\tilde\rho)$ and the curvature
$\Theta' = -(b''' - \tilde g\,b'')/(\omega^2\tilde\rho)$ (the vacuum's `amplitude="equation"`
reading with $\rho \to \tilde\rho$).

*The prefix scheme* (the appendix's reading, seed model only) freezes the coefficients at each
prefix's end $s_i$, now with the complex $c_0 = \omega^2\tilde\rho(s_i)/B(s_i)$: the exact
exponential of the complex companion matrix per prefix, a complex initial state per prefix
(the BVP's conditions at the prefix's end), $\Theta = -b''/(\omega^2\tilde\rho(s_i))$ and the
frozen curvature $-b'''/(\omega^2\tilde\rho(s_i))$ ($\tilde g = 0$ within a frozen prefix, as
$\rho'$ is in a vacuum) (`jaxrod.schemes._prefix`).

**The uniform filament.** For constant $B$, $\tilde\mu$ and $J = 0$: $B Y'''' = \omega^2\tilde\mu
Y$, $Y = \sum_j c_j e^{k_j s}$ with $k^4 = \omega^2\tilde\mu/B$; without mass $k^4 = i\omega
\xi_\perp/B$ (Machin 1958), $k = \kappa e^{i(\pi/8 + n\pi/2)}$,
$\kappa = (\omega\xi_\perp/B)^{1/4}$.
The root $\kappa e^{i5\pi/8}$ decays slowest, as $e^{-s\kappa\sin(\pi/8)}$, and has
$\mathrm{Im}\,k > 0$: the phase $\arg Y$ grows along $s$, so the wave travels away from a driven
base ($y = |Y|\cos(\omega t - \arg Y)$ peaks later farther out). The sperm number is
$\mathrm{Sp} = L\kappa$.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._end_table import loaded_table
from ._profiles import AbstractProfile, Function, _is_concrete, as_profile

#: The rules of `Viscous.from_viscosity`.
RULES = ("lighthill", "gray-hancock", "slender-body")

#: Where a concrete profile of a medium is checked for positivity (fractions of L).
_CHECK = np.linspace(0.0, 1.0, 65)


def _check_profile(profile, name, length=None):
    """A constant (or, with `length`, a concrete profile sampled on [0, L]) positive and finite."""
    if not _is_concrete(profile):
        return
    if length is None:
        if not hasattr(profile, "value"):
            return
        values = np.asarray([float(np.asarray(profile.value))])
        points = np.zeros(1)
    else:
        points = _CHECK * float(length)
        try:
            values = np.asarray(jax.vmap(profile)(jnp.asarray(points)), dtype=float)
        except Exception:  # a profile that cannot be evaluated here is checked by the run
            return
    bad = ~(np.isfinite(values) & (values > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"`{name}` must be positive and finite, got {name}({points[i]:.6g}) = {values[i]!r}."
        )


class Viscous(eqx.Module):
    r"""A viscous medium by resistive-force theory: drag per unit length $-\xi_\perp v_\perp$
    normal to the rod, $-\xi_\parallel v_\parallel$ along it (`jaxrod.model._medium` derives how
    it enters: $\mu \to \mu + i\xi_\perp/\omega$ per mode; $\xi_\parallel$ is of second order).

    Args:
        normal: $\xi_\perp(s) > 0$ (force per length per velocity): a number, a callable of `s`
            or a jaxrod profile.
        tangential: $\xi_\parallel(s) > 0$, likewise.

    Raises:
        ValueError: a non-positive or non-finite constant, naming it.

    Example:
        >>> import jaxrod
        >>> water = jaxrod.Viscous(normal=2.0, tangential=1.0)
        >>> rod = jaxrod.Rod(1.0, 0.01, density=0.0, youngs_modulus=1e4, model="consistent")
        >>> mode = jaxrod.boundary_mode(rod, 1, 3.0, jaxrod.Heaved(0.01), "free", medium=water)
        >>> scene = jaxrod.Scene(rod, jaxrod.Drive(3.0, [mode]), medium=water)
    """

    normal: AbstractProfile
    tangential: AbstractProfile

    def __init__(self, normal, tangential):
        self.normal = as_profile(normal, "normal")
        self.tangential = as_profile(tangential, "tangential")
        _check_profile(self.normal, "normal")
        _check_profile(self.tangential, "tangential")

    @classmethod
    def from_viscosity(cls, viscosity, rule, *, rod, wavelength=None):
        r"""$\xi_\perp(s)$, $\xi_\parallel(s)$ from the fluid's viscosity $\mu_f$ and the rod's
        own radius $a = R(s)$, by a named rule of resistive-force theory.

        - `"lighthill"` (Lighthill 1976, "Flagellar hydrodynamics", SIAM Rev. 18, 161-230):
          $\xi_\perp = 4\pi\mu_f/(\ln(2q/a) + 1/2)$,
          $\xi_\parallel = 2\pi\mu_f/\ln(2q/a)$ with $q = 0.09\Lambda$, $\Lambda$ the wavelength
          along the filament (`wavelength`, required).
        - `"gray-hancock"` (Gray & Hancock 1955, J. Exp. Biol. 32, 802):
          $\xi_\perp = 4\pi\mu_f/(\ln(2\lambda/a) + 1/2)$,
          $\xi_\parallel = 2\pi\mu_f/(\ln(2\lambda/a) - 1/2)$, $\lambda$ the wavelength
          (`wavelength`, required).
        - `"slender-body"` (a straight slender rod of length $L$, to the first two orders in
          $1/\ln(L/a)$, as Lauga & Powers 2009, "The hydrodynamics of swimming microorganisms",
          Rep. Prog. Phys. 72, 096601, write it; cf. Batchelor 1970, J. Fluid Mech. 44, 419):
          $\xi_\perp = 4\pi\mu_f/(\ln(L/a) + 1/2)$,
          $\xi_\parallel = 2\pi\mu_f/(\ln(L/a) - 1/2)$ with $L$ the rod's length.

        Args:
            viscosity: $\mu_f > 0$, the fluid's dynamic viscosity.
            rule: one of `"lighthill"`, `"gray-hancock"`, `"slender-body"`.
            rod: the `jaxrod.Rod` whose radius profile is $a(s)$ (and length, for
                `"slender-body"`).
            wavelength: $\Lambda$ (or $\lambda$) for the first two rules; not taken by the third.

        Raises:
            ValueError: an unknown rule, a missing or extra `wavelength`, a non-positive
                viscosity, or a log argument at which a coefficient is not positive (the rod too
                thick for the rule), naming it.

        Example:
            >>> import jaxrod
            >>> rod = jaxrod.Rod(50e-6, 0.1e-6, density=0.0, youngs_modulus=1e9,
            ...                  model="consistent")
            >>> m = jaxrod.Viscous.from_viscosity(1e-3, "slender-body", rod=rod)
            >>> round(float(m.normal(0.0) / m.tangential(0.0)), 3)
            1.702
        """
        if not isinstance(rule, str) or rule.strip().lower() not in RULES:
            raise ValueError(f"`rule` must be one of {RULES}, got {rule!r}.")
        rule = rule.strip().lower()
        mu_f = jnp.asarray(viscosity, dtype=jnp.result_type(float))
        if mu_f.ndim != 0:
            raise ValueError(f"`viscosity` must be a scalar, got shape {mu_f.shape}.")
        if _is_concrete(mu_f) and not (math.isfinite(float(mu_f)) and float(mu_f) > 0):
            raise ValueError(f"`viscosity` must be positive and finite, got {float(mu_f)!r}.")
        if rule == "slender-body":
            if wavelength is not None:
                raise ValueError(
                    f"`wavelength` = {wavelength!r} is not used by rule 'slender-body' (its log "
                    "is ln(L/a), L the rod's length)."
                )
            scale = jnp.asarray(rod.length, mu_f.dtype)
            c_perp, c_par = 0.5, -0.5
        else:
            if wavelength is None:
                raise ValueError(f"rule {rule!r} needs `wavelength` (the wave's length).")
            lam = jnp.asarray(wavelength, mu_f.dtype)
            if _is_concrete(lam) and not (math.isfinite(float(lam)) and float(lam) > 0):
                raise ValueError(f"`wavelength` must be positive and finite, got {float(lam)!r}.")
            if rule == "lighthill":
                scale, c_perp, c_par = 2 * 0.09 * lam, 0.5, 0.0
            else:
                scale, c_perp, c_par = 2 * lam, 0.5, -0.5
        params = (mu_f, scale, rod.radius)
        normal = Function(_rft_normal, params + (jnp.asarray(c_perp, mu_f.dtype),))
        tangential = Function(_rft_tangential, params + (jnp.asarray(c_par, mu_f.dtype),))
        _check_profile(normal, "normal", rod.length)
        _check_profile(tangential, "tangential", rod.length)
        return cls(normal, tangential)


def _rft_normal(s, params):
    r"""$4\pi\mu_f/(\ln(\text{scale}/a(s)) + c)$."""
    mu_f, scale, radius, c = params
    return 4 * jnp.pi * mu_f / (jnp.log(scale / radius(s)) + c)


def _rft_tangential(s, params):
    r"""$2\pi\mu_f/(\ln(\text{scale}/a(s)) + c)$."""
    mu_f, scale, radius, c = params
    return 2 * jnp.pi * mu_f / (jnp.log(scale / radius(s)) + c)


def as_medium(medium):
    """`medium` if it is None (a vacuum) or a `jaxrod.Viscous`, else a `ValueError`."""
    if medium is None or isinstance(medium, Viscous):
        return medium
    raise ValueError(f"`medium` must be None (a vacuum) or a jaxrod.Viscous, got {medium!r}.")


def complex_mass(rod, medium, s, omega):
    r"""$(\tilde\mu, \tilde\mu')$ at scalar `s` for each angular frequency in `omega`:
    $\tilde\mu = \mu + i\xi_\perp/\omega$ (derivatives by autodiff of the profiles)."""
    one = jnp.ones_like(s)
    mu, dmu = jax.jvp(rod.density, (s,), (one,))
    xi, dxi = jax.jvp(medium.normal, (s,), (one,))
    return mu + 1j * xi / omega, dmu + 1j * dxi / omega


def medium_drive_values(rod, medium, omega, s, drive):
    r"""`values (2, 2)` (row, real/imaginary part) of an end at `s` with `drive = (h, a, phase)`
    (`jaxrod.model._boundary.end_drive`) in a medium: $-\omega^2\tilde\mu\,h e^{i\phi}$ on the
    row of $Z_1$, $-\omega^2\tilde\mu\,a e^{i\phi}$ on that of $Z_2$ (zeros undriven)."""
    dtype = jnp.result_type(float)
    w = jnp.asarray(omega, dtype)
    mass, _ = complex_mass(rod, medium, s, w)
    v = -(w**2) * mass * jnp.exp(1j * drive[2])
    values = jnp.stack([drive[0] * v, drive[1] * v])
    return jnp.stack([jnp.real(values), jnp.imag(values)], axis=-1).astype(dtype)


def medium_operator(rod, medium, s, omega):
    r"""The complex operator $A$ of the module docstring at scalar `s`: `(n, 4, 4)` for the
    `(n,)` angular frequencies `omega`; for `model="seed"` the companion matrix of the seed's
    (4.4) with $\rho \to \tilde\rho$ (`_seed_operator`)."""
    if getattr(rod, "model", "seed") != "consistent":
        return _seed_operator(rod, medium, s, omega)
    m, dm = complex_mass(rod, medium, s, omega)
    B, dB = jax.jvp(rod.bending_stiffness, (s,), (jnp.ones_like(s),))
    J = rod.rotary(s)
    w2 = omega**2
    g = dm / m
    c0 = w2 * m / B
    c2 = (w2 * J / B).astype(c0.dtype)
    c3 = (dB / B + jnp.zeros_like(w2)).astype(c0.dtype)
    zero = jnp.zeros_like(c0)
    one = jnp.ones_like(c0)
    rows = [
        [zero, one, zero, zero],
        [zero, g, one, zero],
        [zero, zero, g, one],
        [c0, zero, -c2, g - c3],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def _seed_operator(rod, medium, s, omega):
    r"""The seed's companion matrix in a medium: last row $(c_0, 0, -c_2, -c_3)$ with the complex
    $c_0 = \omega^2\tilde\rho/B$ and the vacuum's real $c_2 = \omega^2\rho I/B$, $c_3 = B'/B$."""
    if rod.b_prime_mode == "auto":  # B' as `jaxrod.model._coefficients` takes it
        B, dB = jax.jvp(rod.bending_stiffness, (s,), (jnp.ones_like(s),))
    else:
        B = rod.bending_stiffness(s)
        dB = jnp.zeros_like(B) if rod.b_prime_mode == "zero" else rod.b_prime(s)
    w2 = omega**2
    mass, _ = complex_mass(rod, medium, s, omega)
    c0 = w2 * mass / B
    c2 = (rod.moment_of_inertia(s) * (w2 * rod.density(s) / B)).astype(c0.dtype)
    c3 = (dB / B + jnp.zeros_like(w2)).astype(c0.dtype)
    zero = jnp.zeros_like(c0)
    one = jnp.ones_like(c0)
    rows = [
        [zero, one, zero, zero],
        [zero, zero, one, zero],
        [zero, zero, zero, one],
        [c0, zero, -c2, -c3],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def medium_log_slope(rod, medium, s, omega):
    r"""$\tilde g = \tilde\rho'/\tilde\rho$ at scalar `s` in the seed's model (its no-moment row
    $b''' - \tilde g\,b''$ and its curvature), 0 in the consistent model (whose $Z_3$ is
    $-\omega^2\tilde\mu\Theta'$ itself); the shape of `omega`."""
    mass, dmass = complex_mass(rod, medium, s, omega)
    if getattr(rod, "model", "seed") == "consistent":
        return jnp.zeros_like(mass)
    return dmass / mass


def medium_end_rows(rod, medium, code, omega, at_end: bool):
    r"""Rows `(2, 4)` and null-space basis `(4, 2)` of the homogeneous conditions of one end in a
    medium at the angular frequency `omega` (`code` indexes `jaxrod.model._boundary.KINDS`): a
    vacuum's, with the no-moment row $m = (0, 0, -\tilde g, 1)/\sqrt{1 + |\tilde g|^2}$ and
    $\hat m = (0, 0, 1, \tilde g)/\sqrt{1 + |\tilde g|^2}$ completing the null space (the rows
    act bilinearly, $c \cdot y = 0$: $m \cdot \hat m = 0$)
    ($\tilde g$ of `medium_log_slope`: complex in the seed's model, 0 in the consistent one)."""
    dtype = jnp.result_type(float)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    w = jnp.asarray(omega)  # a complex frequency (damped modes) is kept complex
    g = medium_log_slope(rod, medium, s, w if jnp.iscomplexobj(w) else w.astype(dtype))
    ctype = g.dtype
    zero, one = jnp.zeros((), ctype), jnp.ones((), ctype)
    e = jnp.eye(4, dtype=ctype)
    norm = jnp.sqrt(1 + jnp.abs(g) ** 2)
    m = jnp.stack([zero, zero, -g, one]) / norm
    m_hat = jnp.stack([zero, zero, one, g]) / norm  # m . m_hat = 0 (bilinear, as rows act)
    rows = jnp.stack(
        [
            jnp.stack([e[1], e[2]]),  # clamped
            jnp.stack([e[1], m]),  # pinned
            jnp.stack([e[0], m]),  # free
            jnp.stack([e[2], e[0]]),  # sliding
        ]
    )
    null = jnp.stack(
        [
            jnp.stack([e[0], e[3]], axis=-1),
            jnp.stack([e[0], m_hat], axis=-1),
            jnp.stack([e[1], m_hat], axis=-1),
            jnp.stack([e[1], e[3]], axis=-1),
        ]
    )
    return rows[code], null[code]


def medium_loaded_rows(rod, medium, code, loads, omega, at_end: bool):
    r"""Rows `(2, 4)` and null-space basis `(4, 2)` of one loaded end (`jaxrod.End`: a point
    mass $M$, its rotary inertia $J_e$, springs $k$, $\kappa$) in a medium at the (real or
    complex) frequency `omega`: `jaxrod.model._boundary.loaded_rows` with $\rho \to \tilde\rho$.

    The end's conditions are the vacuum's, $n_1 = F y$ and $B\theta' = G\theta$ ($F = \pm(\omega^2
    M - k)$, $G = \pm(\omega^2 J_e - \kappa)$, + at $s = L$): the fluid acts on the rod per
    length and a point load has no length, so it takes no drag. Only the state's scale changes:
    $y = -Z_1/(\omega^2\tilde\mu)$, $\theta = -Z_2/(\omega^2\tilde\mu)$ and the moment
    $B\theta' = -B(Z_3 - \tilde g Z_2)/(\omega^2\tilde\mu)$ ($\tilde g$ of `medium_log_slope`),
    so the rows are $f \propto (\omega^2\tilde\mu, F, 0, 0)$ and $m \propto (0, 0, -(B\tilde g +
    G), B)$, with $\hat f \propto (-F, \omega^2\tilde\mu, 0, 0)$ and $\hat m \propto (0, 0, B,
    B\tilde g + G)$ completing the null spaces (bilinearly, $f\cdot\hat f = m\cdot\hat m = 0$);
    each is scaled to unit length (a positive factor: the roots and the argument of a
    determinant built from them do not change). Without drag they are the vacuum's rows."""
    dtype = jnp.result_type(float)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    w = jnp.asarray(omega)
    w = w if jnp.iscomplexobj(w) else w.astype(dtype)
    mass, _ = complex_mass(rod, medium, s, w)
    g = medium_log_slope(rod, medium, s, w)
    ctype = mass.dtype
    w2 = w**2
    sign = 1.0 if at_end else -1.0
    force = (sign * (w2 * loads[0] - loads[2])).astype(ctype)
    moment = (sign * (w2 * loads[1] - loads[3])).astype(ctype)
    B = rod.bending_stiffness(s).astype(ctype)
    return loaded_table(code, w2 * mass, force, moment, B, g)


def check_medium_options(
    rod, medium, scheme: str, amplitude: str | None = None, schemes=("continuous",)
):
    """`medium`, after refusing what a medium is not built for: a scheme not in `schemes` (the
    spatial stage of `jaxrod.simulate` has both; the theta basis, the fits and the modal
    analysis the continuous one) and the appendix's amplitude (in either model, `"seed"` or
    `"consistent"`).

    Raises:
        ValueError: naming the option and its value.
    """
    if medium is None:
        return None
    if scheme not in schemes:
        raise ValueError(
            f"`scheme` = {scheme!r} with a medium: this path integrates the complex system of a "
            "rod in a medium (mu -> mu + i xi/omega, jaxrod.model._medium) with "
            + " or ".join(f"scheme={x!r}" for x in schemes)
            + " only."
        )
    if amplitude is not None and amplitude != "equation":
        raise ValueError(
            f"`amplitude` = {amplitude!r} with a medium: theta = -Z2/(omega^2 mu~) only, use "
            "amplitude='equation'."
        )
    return medium
