r"""`jaxrod.propulsion`: what the fluid does to a driven rod, averaged over one period.

The resistive-force theory of `jaxrod.model._medium`, applied to the simulated (nonlinear)
centre-line: with $\hat t = (\cos\theta, \sin\theta)$, $\hat n = (-\sin\theta, \cos\theta)$ and
$\mathbf v$ the velocity of the rod relative to the fluid at rest (the frames' $\partial_t r$,
spectral in $t$, plus the velocity of a heaved base, since `jaxrod.simulate` draws the rod seen
from its base), the fluid's force per length is $\mathbf f = -\xi_\perp(\mathbf v\cdot\hat n)\hat n
- \xi_\parallel(\mathbf v\cdot\hat t)\hat t$. Over one period of the drive ($2\pi/P$: every mode's
$m$ an integer), on composite Gauss-Legendre nodes in $s$:

- `force` $= \langle\int_0^L\mathbf f\,ds\rangle$ (the lab frame's axes: the base's frame, which
  translates without turning);
- `thrust` $= -\langle\int\mathbf f\,ds\rangle\cdot(\cos\theta_0, \sin\theta_0)$: the push of the
  fluid towards the base, along the rod at rest (positive for a wave travelling to the tip: a
  swimmer with this tail moves base first);
- `torque` $= \langle\int (r - r_0)\times\mathbf f\,ds\rangle$ about the base;
- `dissipation` $= \langle\int -\mathbf f\cdot\mathbf v\,ds\rangle \ge 0$, the mean power the fluid
  takes, which in a periodic state equals the mean power the driven end puts in;
- the power balance (in `validity`: `power_in`, `power_out` = `dissipation`, `power_tol`,
  `power_error`), where every mode is a BVP whose tip takes no power (free, clamped, pinned or
  sliding: it does not move or takes no force there, and does not turn or takes no moment): the
  mean power the driven base puts in, $\langle\mathbf F\cdot\dot{\mathbf r}_0 -
  B\theta'(0)\dot\theta(0)\rangle$, with the driver's force $\mathbf F = \int(\mu\mathbf a -
  \mathbf f)\,ds$ from the rod's momentum at a free tip ($\mathbf a$ spectral, like
  $\mathbf v$), from the rod's torque balance about the tip at the others (`_held_tip_drive`),
  and the moment $-B\theta'(0)$ from the curvature at the base. Over a period the rod's energy
  returns, so it equals the dissipation; on the nonlinear frames of the linear theory to
  $O(\max|\theta|^2)$ relative (measured $0.03$ to $0.4\max|\theta|^2$ over the four tips,
  heaved and pitched bases and $\xi_\perp$ from 2 to 500, the same at heaves of $10^{-2}$ and
  $10^{-3}$): `power_tol` is $\max|\theta|^2$ plus `power_error`, ten times the
  numerical estimate (the last two Legendre coefficients of the dissipation density on each
  panel, the velocity's content in the highest resolved harmonics, the frames' `quad_error`
  against the motion's size). A mismatch beyond `power_tol`, or a `power_error` of 1 % or
  more (the balance not resolved: `jaxrod._validity.POWER_ERROR_LIMIT`), makes the result not
  `ok`;
- `sperm_number` $\mathrm{Sp} = L(\bar\xi_\perp\omega/\bar B)^{1/4}$ per mode (means over the
  nodes).

**Small amplitude.** To second order, $\mathbf v\cdot\hat n = y_t$,
$\mathbf v\cdot\hat t = x_t + y'y_t$ and $f_x = (\xi_\perp - \xi_\parallel)\,y' y_t -
\xi_\parallel x_t$; $\langle x_t\rangle = 0$, so per mode ($y = \mathrm{Re}[Y e^{-i\omega t}]$,
$\Theta = Y'$)

$$\text{thrust} = -\frac{\omega}{2}\int_0^L(\xi_\perp - \xi_\parallel)\,
\mathrm{Im}(Y\bar\Theta)\,ds, \qquad
\text{dissipation} = \frac{\omega^2}{2}\int_0^L\xi_\perp|Y|^2\,ds$$

(for $y = \cos(ks - \omega t)$, $\mathrm{Im}(Y\bar\Theta) = -k$: the thrust is positive), the
closed form `tests/test_medium.py` checks against (Wiggins & Goldstein 1998; Lauga 2007).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._medium_report import gauss_rule, sperm_numbers
from ._simulate import as_scheme, simulate
from ._validity import Validity
from .model._medium import complex_mass
from .model._profiles import _is_concrete
from .model._scene import Scene


class Propulsion(eqx.Module):
    """The period-averaged action of the fluid on the rod (`jaxrod.propulsion`)."""

    thrust: Float[Array, ""]
    force: Float[Array, " 2"]
    torque: Float[Array, ""]
    dissipation: Float[Array, ""]
    sperm_number: Float[Array, " k"]
    validity: Validity


def _base_heave(scene):
    r"""Per mode, the complex heave of the base $Y(0)$ (0 where the base is held): from the
    condition on $Z_1 = -\omega^2\tilde\mu Y$ at $s = 0$ (a BVP's, or $\gamma_1 + i\delta_1$)."""
    rod, medium, P = scene.rod, scene.medium, scene.drive.P
    zero = jnp.zeros((), jnp.result_type(float))
    out = []
    for j, mode in enumerate(scene.drive.modes):
        omega = mode.m * P
        if mode.is_bvp:
            at = [i for i, (o, e) in enumerate(zip(mode.bvp.orders, mode.bvp.at_end)) if not e]
            held = [i for i in at if mode.bvp.orders[i] == 1]
            if not held:
                raise ValueError(
                    f"`modes[{j}]` does not prescribe the base's position (no condition on y at "
                    "s = 0): the base is not a driven or held end, and the frame of its frames is "
                    "not the lab's."
                )
            i = held[0]
            z1 = mode.bvp.values[i] + 1j * mode.bvp_sin.values[i]
        else:
            z1 = mode.gamma[1] + 1j * mode.delta[1]
        mass, _ = complex_mass(rod, medium, zero, jnp.asarray(omega, zero.dtype))
        out.append(-z1 / (omega**2 * mass))
    return jnp.stack(out)


def propulsion(scene: Scene, scheme=None, *, frames=32, panels=16, nodes=8) -> Propulsion:
    r"""The mean thrust, force, torque and dissipated power of the fluid on a driven rod (see the
    module docstring for the definitions and signs), from `jaxrod.simulate`'s nonlinear
    centre-line over one period.

    Args:
        scene: a `jaxrod.Scene` with a medium whose modes have integer $m$ (period $2\pi/P$).
        scheme: as in `jaxrod.simulate`.
        frames: frames over the period (the time average and $\partial_t r$ are spectral: exact
            for the harmonics below `frames / 2`).
        panels, nodes: the composite Gauss-Legendre rule in $s$.

    Raises:
        ValueError: no medium, a mode of non-integer $m$, a base that is not held or driven,
            the prefix scheme (its frames are each prefix's own solution, not one rod's).

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> water = jaxrod.Viscous(normal=50.0, tangential=25.0)
        >>> rod = jaxrod.Rod(1.0, 0.01, density=0.0, stiffness=1.0, model="consistent")
        >>> mode = jaxrod.boundary_mode(rod, 1, 6.0, jaxrod.Heaved(0.01), "free", medium=water)
        >>> out = jaxrod.propulsion(jaxrod.Scene(rod, jaxrod.Drive(6.0, [mode]), medium=water))
        >>> bool(out.thrust > 0)
        True
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"`scene` must be a jaxrod.Scene, got {type(scene).__name__}.")
    medium = scene.medium
    if medium is None:
        raise ValueError("`scene` has no medium (a vacuum exerts no force): give Scene(medium=).")
    ms = [mode.m for mode in scene.drive.modes]
    if any(m != round(m) for m in ms):
        raise ValueError(
            f"`scene`'s modes must have integer m (a periodic drive of period 2 pi / P), got {ms}."
        )
    for name, v in (("frames", frames), ("panels", panels), ("nodes", nodes)):
        if not (isinstance(v, (int, np.integer)) and v >= (4 if name == "frames" else 1)):
            raise ValueError(f"`{name}` must be an integer >= 1 (frames >= 4), got {v!r}.")
    if as_scheme(scene.settings.scheme if scheme is None else scheme).name == "prefix":
        raise ValueError(
            "`scheme` = 'prefix' in jaxrod.propulsion: the prefix scheme solves each output "
            "point's own prefix [0, s_i] (the appendix's reading), so its frames are not one "
            "rod's motion and the fluid's force on them is no force on a rod; use "
            "scheme='continuous'."
        )
    dtype = jnp.result_type(float)
    P = scene.drive.P
    period = 2 * jnp.pi / P
    t = jnp.arange(frames, dtype=dtype) * (period / frames)
    s, weights = gauss_rule(scene.rod.length, panels, nodes, dtype)
    tip = _tip(scene)
    # the base (s = 0) first: its angle and curvature give the moment's power; a tip that is
    # held (its torque balance gives the base's force) last
    at = [jnp.zeros((1,), dtype), s]
    if tip == "held":
        at.append(scene.rod.length.astype(dtype)[None])
    res = simulate(scene, scheme, s=jnp.concatenate(at), t=t, outputs=("r", "theta", "kappa"))
    n = s.shape[0]
    r, theta = res.r[:, 1 : n + 1], res.theta[:, 1 : n + 1]
    # d/dt of the frames, spectrally (the Nyquist harmonic of an even count dropped)
    k = np.fft.fftfreq(frames, d=1.0 / frames)
    if frames % 2 == 0:
        k[frames // 2] = 0.0
    ik = 1j * jnp.asarray(k, dtype) * P  # harmonics of P
    r_hat = jnp.fft.fft(r, axis=0)
    r_t = jnp.real(jnp.fft.ifft(ik[:, None, None] * r_hat, axis=0))
    r_tt = jnp.real(jnp.fft.ifft((ik**2)[:, None, None] * r_hat, axis=0))
    omega = jnp.asarray(ms, dtype) * P
    heave = _base_heave(scene)  # (k,)
    phase = jnp.exp(-1j * t[:, None] * omega[None, :])  # (T, k)
    y_base_t = jnp.real(jnp.sum(-1j * (omega * heave)[None, :] * phase, axis=-1))  # (T,)
    y_base_tt = jnp.real(jnp.sum(-(omega**2 * heave)[None, :] * phase, axis=-1))  # (T,)
    # the base heaves along the rod's normal at rest, (-sin theta0, cos theta0)
    theta0 = scene.base_angle.astype(dtype)
    n0 = jnp.stack([-jnp.sin(theta0), jnp.cos(theta0)])
    v = r_t + y_base_t[:, None, None] * n0[None, None, :]
    tang = jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)
    nrm = jnp.stack([-jnp.sin(theta), jnp.cos(theta)], axis=-1)
    xi_n, xi_t = jax.vmap(medium.normal)(s), jax.vmap(medium.tangential)(s)
    xi_n = jnp.broadcast_to(xi_n, s.shape)
    xi_t = jnp.broadcast_to(xi_t, s.shape)
    vn, vt = jnp.sum(v * nrm, axis=-1), jnp.sum(v * tang, axis=-1)
    f = -(xi_n[None, :] * vn)[..., None] * nrm - (xi_t[None, :] * vt)[..., None] * tang  # (T, N, 2)
    force = jnp.mean(jnp.einsum("n,tnc->tc", weights, f), axis=0)
    arm = r - scene.base.astype(dtype)[None, None, :]
    moment = arm[..., 0] * f[..., 1] - arm[..., 1] * f[..., 0]
    torque = jnp.mean(moment @ weights)
    density = jnp.mean(xi_n[None, :] * vn**2 + xi_t[None, :] * vt**2, axis=0)  # (N,)
    dissipation = density @ weights
    thrust = -(force[0] * jnp.cos(theta0) + force[1] * jnp.sin(theta0))
    _, sp = sperm_numbers(scene, s)
    validity = res.validity
    if tip is not None:
        power_in, tol, error = _power_in(
            scene,
            tip,
            nodes,
            s,
            weights,
            t,
            ik,
            r,
            r_tt,
            f,
            y_base_t,
            y_base_tt,
            res,
            density,
            dissipation,
        )
        validity = dataclasses.replace(
            validity,
            power_in=power_in,
            power_out=dissipation,
            power_tol=tol + error,
            power_error=error,
        )
    else:
        validity = dataclasses.replace(
            validity,
            power_note="not checked (it is for boundary-value modes whose tip takes no mean "
            "power: free, clamped, pinned or sliding, loaded or not; an initial-value mode's "
            "tip is not known)",
        )
    return Propulsion(thrust, force, torque, dissipation, sp, validity)


def _tip(scene):
    r"""`"free"`, `"held"` or None: every mode a BVP whose tip exerts no force ($Z_0 = 0$, and
    no moment or a moment from a rotary inertia or a torsional spring: the driven end's force
    follows from the rod's momentum), or every mode's tip one that takes no mean power (one of
    $y$, the shear, or a force from a point mass or a spring, and one of $\theta$, the moment,
    or a moment from loads: clamped, pinned, sliding or loaded, whose bodies store energy and
    give it back; its torque balance gives the base's force), or neither (an IVP, a driven
    tip, conditions not known when traced)."""
    kinds = set()
    for mode in scene.drive.modes:
        if not mode.is_bvp:
            return None
        held = set()
        for bvp in (mode.bvp, mode.bvp_sin):
            for row, value, end in zip(bvp.rows, bvp.values, bvp.at_end):
                if not end:
                    continue
                if not (_is_concrete(row) and _is_concrete(value)) or np.asarray(value) != 0:
                    return None
                row = np.asarray(row)
                nz = tuple(np.flatnonzero(row))
                if nz in ((0,), (1,), (2,)):
                    held.add(("shear", "y", "angle")[nz[0]])
                elif nz == (0, 1):
                    held.add("load")  # a loaded end's force: n_1 = F y (a mass, a spring)
                elif nz in ((3,), (2, 3)):
                    held.add("moment")  # b3 (or z_3), or the seed's b3 - g b2
                else:
                    return None
        if not ({"shear", "y", "load"} & held and {"angle", "moment"} & held) or len(held) != 2:
            return None
        kinds.add("free" if held == {"shear", "moment"} else "held")
    return "free" if kinds == {"free"} else "held"


def _power_in(
    scene,
    tip,
    nodes,
    s,
    weights,
    t,
    ik,
    r,
    r_tt,
    f,
    y_base_t,
    y_base_tt,
    res,
    density,
    dissipation,
):
    r"""`(power_in, tolerance, error)`: the mean power the driven base puts in, the model's
    tolerance of the balance and the numerical error estimate (see the module docstring)."""
    dtype = s.dtype
    rod, P = scene.rod, scene.drive.P
    mu = jax.vmap(lambda x: jnp.real(complex_mass(rod, scene.medium, x, P)[0]))(s)
    mu = jnp.broadcast_to(mu, s.shape)
    theta0 = scene.base_angle.astype(dtype)
    n0 = jnp.stack([-jnp.sin(theta0), jnp.cos(theta0)])  # the heave's direction
    a = r_tt + y_base_tt[:, None, None] * n0[None, None, :]
    g = mu[None, :, None] * a - f  # (T, N, 2): the rate of the rod's momentum less the fluid's
    B0 = jnp.asarray(rod.bending_stiffness(jnp.zeros((), dtype)))
    if tip == "free":
        drive = jnp.einsum("n,tnc->tc", weights, g) @ n0  # (T,)
    else:
        drive = _held_tip_drive(scene, s, weights, ik, r, g, res, B0, n0)
    theta0_t = jnp.real(jnp.fft.ifft(ik * jnp.fft.fft(res.theta[:, 0])))
    power = drive * y_base_t - B0 * res.kappa[:, 0] * theta0_t
    power_in = jnp.mean(power)
    # the numerical error estimate: the quadrature's (the last two Legendre coefficients of the
    # dissipation's density on each panel), the time derivative's (the velocity's content in
    # the highest resolved harmonics), the frames' own (quad_error against the motion's size);
    # the tolerance: the linear theory's neglected order, max |theta|^2 (plus the estimate)
    panels_nodes = density.reshape(-1, nodes)
    n = panels_nodes.shape[1]
    x, _ = np.polynomial.legendre.leggauss(n)
    inv = jnp.asarray(np.linalg.inv(np.polynomial.legendre.legvander(x, n - 1)), dtype)
    c = panels_nodes @ inv.T
    width = jnp.sum(weights.reshape(panels_nodes.shape), axis=1)
    tail = jnp.sum(width * jnp.sum(jnp.abs(c[:, -2:]), axis=1))
    scale = jnp.maximum(jnp.abs(dissipation), jnp.finfo(dtype).tiny)
    frames = t.shape[0]
    vel = jnp.abs(ik)[:, None, None] * jnp.abs(jnp.fft.fft(r, axis=0))
    high = np.abs(np.fft.fftfreq(frames, d=1.0 / frames)) >= (frames - 1) // 2
    time_part = jnp.sqrt(jnp.sum(vel[high] ** 2) / jnp.maximum(jnp.sum(vel**2), 1e-300))
    size = jnp.max(jnp.abs(r - jnp.mean(r, axis=0, keepdims=True)))
    frames_part = res.validity.quad_error / jnp.maximum(size, jnp.finfo(dtype).tiny)
    theta2 = res.validity.max_abs_theta**2
    eps = jnp.finfo(dtype).eps
    error = 10 * (tail / scale + time_part + frames_part)
    return power_in, theta2 + 1e3 * eps, error


def _held_tip_drive(scene, s, weights, ik, r, g, res, B0, n0):
    r"""The driver's force along the heave $\hat n_0$ at a tip that takes no power but a force
    (clamped, pinned, sliding), from the torque balance of the whole rod about its tip.

    With $\mathbf N(s)$ the force the part beyond $s$ exerts on the part before it and
    $M = B\theta'$ its moment, $\mathbf N' = \mu\mathbf a - \mathbf f =: \mathbf g$ and
    $M' + \hat t\times\mathbf N = J\theta_{tt}$ ($J$ the rotary inertia: `rotary` in the
    consistent model, $\rho I$ in the seed's). Integrated over $[0, L]$ (the inner integral
    exchanged): $\mathbf c\times\mathbf N(0) = \int J\theta_{tt}\,ds - M(L) + M(0) -
    \int(\mathbf r(L) - \mathbf r)\times\mathbf g\,ds$ with $\mathbf c = \mathbf r(L) -
    \mathbf r(0)$. That gives the component of $\mathbf N(0)$ across the chord; the one along
    it, the tension at the base, is of second order in $\theta$ and its power ($\hat c\cdot
    \hat n_0 = O(\theta)$) of third: it is left out, within the balance's $O(\max|\theta|^2)$.
    The driver's force is $-\mathbf N(0)$."""
    rod = scene.rod
    dtype = s.dtype
    n = s.shape[0]
    if rod.model == "consistent":
        J = jax.vmap(rod.rotary)(s)
    else:
        J = jax.vmap(lambda x: rod.density(x) * rod.moment_of_inertia(x))(s)
    J = jnp.broadcast_to(J, s.shape)
    theta_tt = jnp.real(
        jnp.fft.ifft((ik**2)[:, None] * jnp.fft.fft(res.theta[:, 1 : n + 1], axis=0), axis=0)
    )
    BL = jnp.asarray(rod.bending_stiffness(rod.length.astype(dtype)))
    M0, ML = B0 * res.kappa[:, 0], BL * res.kappa[:, -1]
    r_tip = res.r[:, -1]  # (T, 2)
    arm = r_tip[:, None, :] - r  # (T, N, 2)
    lever = (arm[..., 0] * g[..., 1] - arm[..., 1] * g[..., 0]) @ weights  # (T,)
    cross = (theta_tt * J[None, :]) @ weights - ML + M0 - lever  # c x N(0)
    c = r_tip - res.r[:, 0]
    chord = jnp.linalg.norm(c, axis=-1)
    across = jnp.stack([-c[:, 1], c[:, 0]], axis=-1) / chord[:, None]  # z x c / |c|
    return -(cross / chord) * (across @ n0)
