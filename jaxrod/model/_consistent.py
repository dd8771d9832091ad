r"""The physically consistent linear rod (`model="consistent"`), derived again from the seed's
(3.1)-(3.3) without dropping a derivative; the coefficients of its first-order system.

**The equations.** Linearise the planar rod for small $\theta$: the centre-line is
$r = (s, y(s, t))$ to first order, $\mathbf d_3 = (\cos\theta, \sin\theta)$ and $r' = \mathbf d_3$
give $\theta = y'$, the force is $\mathbf n = n_1\mathbf d_1$ ($n_3 = 0$ as the seed takes it; the
$n_3\theta'$ terms are of second order) and the couple $\mathbf m = B\theta'\,\mathbf d_2$. With
$\mu(s)$ the mass per unit length and $J(s)$ the rotary inertia per unit length (for a circular
section of one material $\rho_m$: $\mu = \rho_m\pi R^2$, $J = \rho_m I = \mu R^2/4$), the
$\mathbf d_1$ part of (3.1) and the $\mathbf d_2$ part of (3.2) are, keeping every $\mu'$, $B'$,

$$n_1' = \mu\,y_{tt}, \qquad \theta = y', \qquad (B\theta')' + n_1 = J\,\theta_{tt}.$$

The seed instead differentiates (3.7), $n_1' = \rho\int_0^s\theta_{tt}$, as if $\rho$ were
constant ($n_1'' = \rho\,\theta_{tt}$, losing $\rho' y_{tt}$), and writes $J = \rho I$: its (4.4)
is the system below with $g = \mu'/\mu$ set to 0 and $J/\mu = I$, so the two models agree exactly
for constant density with `rotary_inertia = density * I` (a length$^4$ where a rotary inertia
per mass is a length$^2$: $R^2/4$).

**One Fourier mode.** As in the seed (3.18), every field of a mode is
$f_1(s)\cos\omega t + f_2(s)\sin\omega t$ with $\omega = mP$; $\partial_t^2 \to -\omega^2$ acts
on each component alone, so both obey the same real equations:

$$n_1' = -\omega^2\mu\,y, \qquad y' = \theta, \qquad (B\theta')' = -n_1 - \omega^2 J\,\theta,$$

i.e. $(B y'')'' + \omega^2 (J y')' = \omega^2\mu\,y$ (the Rayleigh beam; $J = 0$: Euler-Bernoulli).

**The variables.** The state is

$$z = (z_0, z_1, z_2, z_3)
= (n_1,\ -\omega^2\mu\,y,\ -\omega^2\mu\,\theta,\ -\omega^2\mu\,\theta'),$$

the seed's $(b, b', b'', b''')$ wherever $\mu$ is constant: the same shear force $z_0 = b$, the
same $z_1 = n_1'$, the same $\theta = -z_2/(\omega^2\mu)$ (4.9) and $y = -z_1/(\omega^2\mu)$,
and components that grow like powers $k^j$ of the wavenumber, so the seed's balancing
$\mathrm{diag}(1, k, k^2, k^3)$ fits them as well. Differentiating, with
$\theta'' = -(n_1 + \omega^2 J\theta + B'\theta')/B$ from the moment equation,

$$z' = A z, \qquad A = \begin{pmatrix} 0&1&0&0\\ 0&g&1&0\\ 0&0&g&1\\ c_0&0&-c_2&g-c_3
\end{pmatrix},\quad g = \frac{\mu'}{\mu},\ c_0 = \frac{\omega^2\mu}{B},\
c_2 = \frac{\omega^2 J}{B},\ c_3 = \frac{B'}{B}.$$

Only first derivatives of the profiles enter ($\mu'$, $B'$, by autodiff); the fourth-order form in
$y$ would need $B''$, the one in $n_1$ $\mu''$. The bending moment is $M = B\theta' =
-B z_3/(\omega^2\mu)$, so every classical end is two unit rows of $z$: clamped $y = \theta = 0$
($z_1 = z_2 = 0$), pinned $y = M = 0$ ($z_1 = z_3 = 0$), free $n_1 = M = 0$ ($z_0 = z_3 = 0$),
sliding $\theta = n_1 = 0$ ($z_2 = z_0 = 0$): the seed's rows with its no-moment row
$b''' - (\rho'/\rho)b''$ become exactly $z_3$. A heave $y = h$ is $z_1 = -\omega^2\mu h$, a
pitch $\theta = a$ is $z_2 = -\omega^2\mu a$, as in the seed with $\rho \to \mu$.

**Self-adjointness.** For two modes $i, j$, multiplying $n_{1i}' = -\omega_i^2\mu y_i$ by $y_j$
and integrating twice by parts,

$$\omega_i^2\int_0^L(\mu\,y_iy_j + J\,\theta_i\theta_j)\,ds = \int_0^L B\,\theta_i'\theta_j'\,ds
- \big[n_{1i}y_j + M_i\theta_j\big]_0^L,$$

and each of the four ends makes both boundary products vanish, so the right side is symmetric in
$i, j$: $(\omega_i^2 - \omega_j^2)\int(\mu y_iy_j + J\theta_i\theta_j)\,ds = 0$, the modes are
orthogonal in that inner product and $\omega^2$ is real, for any $\mu(s)$, $J(s)$, $B(s)$. (The
seed's (4.4) is self-adjoint only for constant $\rho$.)

**Schemes.** The continuous scheme integrates $z' = Az$ as it integrates (4.4). The prefix scheme
is the appendix's reading of (4.4) (coefficients frozen per prefix, exponentials of a companion
matrix); the consistent model is refused there (`check_model_options`), as is the appendix's
amplitude $-P^2\rho/m^2$, a reading of the seed's code and no part of this model.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._medium import check_medium_options


def consistent_coefficients(rod, s, omega2):
    r"""$(c_0, c_2, c_3, g)$ of the consistent operator at scalar `s`, for each $\omega^2$ in
    `omega2` (see the module docstring): $c_0 = \omega^2\mu/B$, $c_2 = \omega^2 J/B$,
    $c_3 = B'/B$, $g = \mu'/\mu$ ($B'$ and $\mu'$ by autodiff)."""
    B, dB = jax.jvp(rod.bending_stiffness, (s,), (jnp.ones_like(s),))
    mu, dmu = jax.jvp(rod.density, (s,), (jnp.ones_like(s),))
    J = rod.rotary(s)
    c0 = omega2 * mu / B
    zero = jnp.zeros_like(c0)
    return c0, omega2 * J / B, dB / B + zero, dmu / mu + zero


def consistent_apply(c0, c2, c3, g, phi):
    r"""`A @ phi` for the consistent operator, batched over the leading (mode) axis of `phi`."""
    g_ = g[:, None]
    last = (
        c0[:, None] * phi[:, 0, :] - c2[:, None] * phi[:, 2, :] + (g_ - c3[:, None]) * phi[:, 3, :]
    )
    return jnp.stack(
        [phi[:, 1, :], g_ * phi[:, 1, :] + phi[:, 2, :], g_ * phi[:, 2, :] + phi[:, 3, :], last],
        axis=1,
    )


def consistent_matrix(c0, c2, c3, g, mu):
    r"""The balanced operator $D^{-1}AD$, $D = \mathrm{diag}(1, \mu, \mu^2, \mu^3)$, as a
    $4\times4$ array (scalars in): $\mu$ on the superdiagonal, $g$, $g$, $g - c_3$ on the
    diagonal, last row $(c_0/\mu^3, 0, -c_2/\mu, g - c_3)$."""
    zero = jnp.zeros_like(c0)
    return jnp.stack(
        [
            jnp.stack([zero, mu + zero, zero, zero]),
            jnp.stack([zero, g, mu + zero, zero]),
            jnp.stack([zero, zero, g, mu + zero]),
            jnp.stack([c0 / mu**3, zero, -c2 / mu, g - c3]),
        ]
    )


def check_model_options(rod, scheme: str, amplitude: str | None = None, medium=None) -> None:
    """Refuse what the consistent model has no meaning for: the prefix scheme and the appendix's
    amplitude reading; and, with a `medium`, what it is not built for
    (`jaxrod.model._medium.check_medium_options`).

    Raises:
        ValueError: naming the option and its value.
    """
    check_medium_options(rod, medium, scheme, amplitude, schemes=("continuous", "prefix"))
    if getattr(rod, "model", "seed") != "consistent":
        return
    if scheme == "prefix":
        raise ValueError(
            "`scheme` = 'prefix' freezes the coefficients of the seed's (4.4) per prefix (the "
            "appendix's reading); it has no meaning for `model` = 'consistent'. Use "
            "scheme='continuous'."
        )
    if amplitude is not None and amplitude != "equation":
        raise ValueError(
            f"`amplitude` = {amplitude!r} is a reading of the seed's code (-P^2 rho/m^2); "
            "`model` = 'consistent' has theta = -z2/(omega^2 mu) only: use amplitude='equation'."
        )
