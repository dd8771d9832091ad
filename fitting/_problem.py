r"""What is fitted, and the map from fitted parameters to a `jaxrod.Scene`.

Internally everything is nondimensional: lengths in units of the rod length $L$ and time in units of
$T/2\pi$ ($T$ the beat period), so the rod has length 1 and the beat period is $2\pi$. The model is
not dimensionally homogeneous (4.4 adds $I\,b''$ to $b$), so the change of variables is worked out
term by term. With $s = L s'$, $t = t' T / 2\pi$ and $\omega_0 = 2\pi/T$, the nondimensional scene

$$R'(s') = R(Ls')/\sqrt{L},\quad \rho'(s') = \rho(Ls')\,L^2\omega_0^2,\quad E' = E,\quad
B'(s') = B(Ls')/L^2,\quad P' = P/\omega_0,$$

has companion coefficients $c_0' = c_0 L^4$, $c_2' = c_2 L^2$, $c_3' = c_3 L$ (those of $b(Ls')$),
and $r' = r/L$ exactly when $\gamma'_j = L^j\gamma_j$ (amplitude "equation", $\theta =
-b''/(m^2P^2\rho)$) or $\gamma'_j = L^{j-4}\gamma_j$ (amplitude "appendix", $\theta =
-(P^2\rho/m^2)\,b''$). A test checks this against `jaxrod.simulate` in both units.

A rod of the consistent model (`model="consistent"`: $n_1' = \mu y_{tt}$, $(B\theta')' + n_1 =
J\theta_{tt}$, coefficients $c_0 = \omega^2\mu/B$, $c_2 = \omega^2 J/B$, $c_3 = B'/B$,
$g = \mu'/\mu$) scales the same way with $\mu'(s') = \mu(Ls')\,L^2\omega_0^2$ and
$J'(s') = J(Ls')\,\omega_0^2$ ($c_0' = c_0L^4$, $c_2' = c_2L^2$, $c_3' = c_3L$, $g' = gL$), and
$\gamma'_j = L^j\gamma_j$ (component $j$ of its state $z$ carries $j$ derivatives along
$s$, as $b^{(j)}$ does). Its default $J = \mu R^2/4$ does not scale that way ($\mu'R'^2/4 =
J L\omega_0^2$), so $J$ and $\mu$ (which follow the fitted radius when the rod gives
`material_density`) are taken from the rod in data units and passed on explicitly.

In a viscous medium (`jaxrod.model._medium`) the mass per length becomes $\tilde\mu = \mu +
i\xi_\perp/\omega$ in both models, so the drag coefficients scale as $\xi/\omega$ does as $\mu$:
$\xi'(s') = \xi(Ls')\,L^2\omega_0$ (then $\tilde\mu' = \tilde\mu L^2\omega_0^2$, $c_0' = c_0L^4$),
and $\gamma$, $\delta$ convert as in a vacuum. The medium is the base scene's (its profiles,
from a viscosity rule or given, are not recomputed from a fitted radius), times $e^{\text{drag}}$.

Parameters (a dict pytree of float64 arrays, "natural" O(1) scales):

- `radius`: log R at K uniform knots (`LogSpline`, data units), or a named family's parameters
  (log of positive ones, lengths in units of L);
- `stiffness`: $\sigma$, a factor $e^\sigma$ on $E$ (or on a given $B(s)$) — i.e. on $E/\rho$;
- `drag`: $\log$ of a factor on the base scene's medium, $\xi_\perp$ and $\xi_\parallel$ alike
  (a scene with a medium only);
- `P`: $\log(P/P_0)$;
- `angle`: a rigid rotation of the rod about its base (rad; `Scene.base_angle`);
- `base`: the base position offset, in units of L;
- `gamma`, `delta`: (modes, 4) initial conditions, preconditioned: $\gamma' = u \odot c$ with $c$
  fixed at the start so that each column of the $\theta$ basis has unit RMS ($u$ is in radians).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxrod

FIT_NAMES = ("radius", "gamma", "delta", "P", "angle", "base", "stiffness", "drag")
LINEAR_NAMES = ("gamma", "delta")
DEFAULT_FIT = ("radius", "gamma", "delta", "angle")

# The radius families a fit can use: jaxrod's profile families whose parameters are all scalars of
# one length dimension (each declares its fields; see `jaxrod.profile_fields`), plus the log-spline.
FAMILIES: dict[str, type] = {
    name: cls
    for name, cls in jaxrod.PROFILE_FAMILIES.items()
    if all(not f.vector and f.length_power is not None for f in jaxrod.profile_fields(cls))
}
RADIUS_FAMILIES = ("logspline", *FAMILIES)

# Default structure when no base scene is given, chosen in nondimensional units so that the rod is
# in the regime where R(s) matters (seed NOTES item 5): sperm number Sp = (omega^2 rho/B)^(1/4) = 3
# for the lowest mode, with R' = 0.3 (then c2 = I c0 ~ 0.5: the I b'' term is small but present).
DEFAULT_SPERM_NUMBER = 3.0
DEFAULT_RADIUS_ND = 0.3


#: `FitConfig.method`s.
METHODS = ("varpro", "joint", "lm")


class FitConfigError(ValueError):
    """A bad fitting option (names the option and its value)."""


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Options of a fit. Every field has a default; see `fitting.fit`.

    Attributes:
        fit: names of what is fitted, from `FIT_NAMES`.
        radius_family: "logspline" (log R on a natural cubic spline with `knots` knots) or a family
            in `FAMILIES`.
        knots: K for the log-spline.
        modes: frequency multipliers m (None: the base scene's, or (1,)).
        scheme: "continuous" or "prefix" (None: the base scene's).
        amplitude: "equation" or "appendix" (None: the base scene's).
        on: "auto" (centre-lines when the target has them), "centerline" or "tip".
        method: "lm" (the default: Levenberg–Marquardt on all parameters from the data-driven
            start, forward-mode Jacobian, each candidate's gamma/delta re-solved; one phase of at
            most `lm_steps` steps a start), "varpro" (gamma/delta solved by Gauss-Newton inside
            the loss, around Adam then L-BFGS, then the polish) or "joint" (those phases on all
            parameters at once). On every target measured, lm reached the same or a lower loss
            than varpro in a quarter to a half of its time (docs/how-to/fitting.md).
        starts: number of starts (the first from the data, the others perturbed).
        adam_steps, adam_lr, lbfgs_steps: the two optax phases of varpro/joint (0 skips a
            phase; unused by lm).
        polish_steps: Levenberg–Marquardt steps on all parameters at the end of varpro/joint
            (0 skips it; unused by lm).
        lm_steps: the most Levenberg–Marquardt steps of `method="lm"` (unused by the others).
        inner_steps: at most this many Gauss-Newton iterations of the variable projection per
            loss evaluation (warm-started; they stop once converged).
        patience, rtol: early stopping (relative improvement below rtol for `patience` steps;
            an L-BFGS step without that improvement whose line search needed
            `fitting._optimisers.STALLED_LINESEARCH` or more evaluations ends the phase at once).
        max_points: use at most this many centre-line points (evenly spread) in the loss.
        seed: random seed for the perturbed starts.
        quad_panels: quadrature panels for the fit (None: chosen from the initial scene).
    """

    fit: tuple[str, ...] = DEFAULT_FIT
    radius_family: str = "logspline"
    knots: int = 5
    modes: tuple[float, ...] | None = None
    scheme: str | None = None
    amplitude: str | None = None
    on: str = "auto"
    method: str = "lm"
    starts: int = 2
    adam_steps: int = 60
    adam_lr: float = 0.03
    lbfgs_steps: int = 150
    polish_steps: int = 30
    lm_steps: int = 100
    inner_steps: int = 10
    patience: int = 10
    rtol: float = 1e-8
    max_points: int | None = 41
    seed: int = 0
    quad_panels: int | None = None

    def __post_init__(self):
        fit = tuple(dict.fromkeys(self.fit))
        for name in fit:
            if name not in FIT_NAMES:
                hint = ""
                if name in ("youngs_modulus", "density", "E", "rho"):
                    hint = (
                        " (E and rho enter the model only as E/rho: fit `stiffness`, a scale on "
                        "E/rho)"
                    )
                raise FitConfigError(f"`fit` entry {name!r} is not one of {FIT_NAMES}{hint}.")
        if not fit:
            raise FitConfigError(f"`fit` is empty: name at least one of {FIT_NAMES}.")
        object.__setattr__(self, "fit", fit)
        if self.radius_family not in RADIUS_FAMILIES:
            raise FitConfigError(
                f"`radius_family` must be one of {RADIUS_FAMILIES}, got {self.radius_family!r}."
            )
        if not (isinstance(self.knots, (int, np.integer)) and self.knots >= 2):
            raise FitConfigError(f"`knots` must be an integer >= 2, got {self.knots!r}.")
        if self.modes is not None:
            modes = tuple(float(m) for m in self.modes)
            if not modes or any(not (math.isfinite(m) and m > 0) for m in modes):
                raise FitConfigError(f"`modes` must be positive numbers, got {self.modes!r}.")
            if len(set(modes)) != len(modes):
                raise FitConfigError(f"`modes` repeat a value: {self.modes!r}.")
            object.__setattr__(self, "modes", modes)
        if self.scheme is not None and self.scheme not in jaxrod.SCHEMES:
            raise FitConfigError(f"`scheme` must be 'continuous' or 'prefix', got {self.scheme!r}.")
        if self.amplitude is not None and self.amplitude not in jaxrod.AMPLITUDES:
            raise FitConfigError(
                f"`amplitude` must be 'equation' or 'appendix', got {self.amplitude!r}."
            )
        if self.on not in ("auto", "centerline", "tip"):
            raise FitConfigError(f"`on` must be 'auto', 'centerline' or 'tip', got {self.on!r}.")
        if self.method not in METHODS:
            raise FitConfigError(f"`method` must be one of {METHODS}, got {self.method!r}.")
        for name in ("starts",):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise FitConfigError(f"`{name}` must be an integer >= 1, got {v!r}.")
        for name in (
            "adam_steps",
            "lbfgs_steps",
            "polish_steps",
            "lm_steps",
            "inner_steps",
            "patience",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 0):
                raise FitConfigError(f"`{name}` must be an integer >= 0, got {v!r}.")
        if not (self.adam_lr > 0 and math.isfinite(self.adam_lr)):
            raise FitConfigError(f"`adam_lr` must be positive, got {self.adam_lr!r}.")
        if self.max_points is not None and self.max_points < 2:
            raise FitConfigError(f"`max_points` must be >= 2 or None, got {self.max_points!r}.")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class Warp(jaxrod.AbstractProfile):
    r"""$f'(s') = \text{factor}\cdot f(\text{length}\cdot s')$: a profile seen in other units."""

    inner: Any
    length: jax.Array
    factor: jax.Array

    def __call__(self, s):
        return self.factor * self.inner(self.length * s)


class RotaryInertia(jaxrod.AbstractProfile):
    r"""$J(s)$ of a consistent-model rod (given, or $\mu R^2/4$ of its own radius) as a profile."""

    rod: jaxrod.Rod

    def __call__(self, s):
        return self.rod.rotary(s)


def _warp(profile, length, factor):
    if isinstance(profile, jaxrod.Constant):
        return jaxrod.Constant(profile.value * factor)
    return Warp(profile, jnp.asarray(length, float), jnp.asarray(factor, float))


def fitted_fields(family: str):
    """The fitted parameters of a radius family (`jaxrod.profile_fields` with `fitted`)."""
    return [f for f in jaxrod.profile_fields(FAMILIES[family]) if f.fitted]


def _transform(field, p, L):
    """Unconstrained, nondimensional parameter -> the family's value (data units)."""
    v = jnp.exp(p) if field.log else p
    return v * L**field.length_power if field.length_power else v


def _untransform(field, v, L):
    v = float(v) / (L**field.length_power if field.length_power else 1.0)
    if field.log:
        if v <= 0:
            raise FitConfigError(f"a positive radius-family parameter `{field.name}` is {v!r}.")
        return math.log(v)
    return v


def transform_derivative(field, value: float, L: float) -> float:
    """d(value)/d(parameter), for standard errors in data units."""
    if field.log:
        return value
    return L**field.length_power if field.length_power else 1.0


def _suffix(field) -> str:
    parts = (["log"] if field.log else []) + {1: ["/L"], -1: ["*L"]}.get(field.length_power, [])
    return f" ({', '.join(parts)})" if parts else ""


def _sample_profile(profile, s):
    return np.asarray(jax.vmap(profile)(jnp.asarray(s, float)))


def default_base_scene(length: float, period: float, modes: Sequence[float]) -> jaxrod.Scene:
    """The structure used when no base scene is given (in data units; see module docstring).

    R' = 0.3 and E'/rho' chosen so that the lowest mode has sperm number 3; rho = 1 in data units.
    """
    omega0 = 2 * math.pi / period
    m_min = min(modes)
    radius = DEFAULT_RADIUS_ND * math.sqrt(length)
    inertia_nd = math.pi * DEFAULT_RADIUS_ND**4 / 4
    rho_nd = 1.0 * length**2 * omega0**2
    # Sp^4 = (m_min P')^2 rho' / (E I') with m_min P' = 1.
    youngs = rho_nd / (inertia_nd * DEFAULT_SPERM_NUMBER**4)
    P = omega0 / m_min
    drive = jaxrod.Drive(P, [jaxrod.Mode(m, np.zeros(4), np.zeros(4)) for m in modes])
    rod = jaxrod.Rod(length, radius=radius, density=1.0, youngs_modulus=youngs)
    return jaxrod.Scene(rod, drive, name="fit-default")


@dataclasses.dataclass(frozen=True)
class Scales:
    """Length L and period T of the nondimensionalisation (data units)."""

    length: float
    period: float

    @property
    def omega0(self) -> float:
        return 2 * math.pi / self.period


class Problem(eqx.Module):
    """A fitting problem: the target in nondimensional units and the map params -> prediction.

    Build with `fitting.build_problem`. All array fields are constants of the fit; the methods are
    pure and jittable functions of a params dict.
    """

    base_scene: jaxrod.Scene  # data units
    s_nd: jax.Array | None  # (N,) nondimensional points of the target (None for tip fits)
    t_nd: jax.Array  # (T,) nondimensional times
    data: jax.Array  # (T, N, 2) or (T, 2) nondim target
    weights: jax.Array  # broadcastable to data[..., 0], normalised to sum 1
    base_nd: jax.Array  # (2,)
    precond: jax.Array  # (M, 4) gamma/delta preconditioner c
    fixed_gamma: jax.Array  # (M, 4) nondim gamma' when not fitted
    fixed_delta: jax.Array
    family_fixed: Any  # radius family: the base profile (fields not fitted) or None
    # Python floats for one fit (static under `eqx.filter_jit`); arrays (one entry per target)
    # when problems are stacked for a vmapped batch fit (`fitting.fit_batch`)
    length: float
    period: float
    P0: float  # nondim P' of the start (P' = P0 exp(p_P))
    modes: tuple[float, ...] = eqx.field(static=True)
    fit: tuple[str, ...] = eqx.field(static=True)
    radius_family: str = eqx.field(static=True)
    knots: int = eqx.field(static=True)
    scheme: str = eqx.field(static=True)
    amplitude: str = eqx.field(static=True)
    on: str = eqx.field(static=True)
    quad_panels: int = eqx.field(static=True)

    # ----------------------------------------------------------------------------------------------
    @property
    def scales(self) -> Scales:
        return Scales(self.length, self.period)

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    def linear_names(self) -> tuple[str, ...]:
        return tuple(n for n in LINEAR_NAMES if n in self.fit)

    def split(self, params: dict, method: str) -> tuple[dict, dict]:
        """(outer, inner): inner holds gamma/delta for the variable projection."""
        if method in ("joint", "lm"):
            return dict(params), {}
        inner = {k: v for k, v in params.items() if k in LINEAR_NAMES}
        outer = {k: v for k, v in params.items() if k not in LINEAR_NAMES}
        return outer, inner

    # ----------------------------------------------------------------------------------------------
    def radius_data(self, params: dict):
        """R(s) in data units for these params (a jaxrod profile)."""
        L = self.length
        if "radius" not in params:
            return self.base_scene.rod.radius
        p = params["radius"]
        if self.radius_family == "logspline":
            return jaxrod.LogSpline(p, L)
        cls = FAMILIES[self.radius_family]
        base = self.family_fixed
        values = {f.name: getattr(base, f.name) for f in jaxrod.profile_fields(cls)}
        for i, field in enumerate(fitted_fields(self.radius_family)):
            values[field.name] = _transform(field, p[i], L)
        return cls(**values)

    def gamma_delta_nd(self, params: dict):
        """Nondimensional (gamma', delta'), each (M, 4)."""
        g = params["gamma"] * self.precond if "gamma" in params else self.fixed_gamma
        d = params["delta"] * self.precond if "delta" in params else self.fixed_delta
        return g, d

    def stiffness_factor(self, params: dict):
        return jnp.exp(params["stiffness"]) if "stiffness" in params else jnp.asarray(1.0)

    def drag_factor(self, params: dict):
        return jnp.exp(params["drag"]) if "drag" in params else jnp.asarray(1.0)

    def medium_scaled(self, params: dict, length, factor):
        """The base scene's medium (None in a vacuum) seen with `_warp(., length, factor)`, times
        the fitted drag factor."""
        medium = self.base_scene.medium
        if medium is None:
            return None
        k = self.drag_factor(params) * factor
        return jaxrod.Viscous(
            normal=_warp(medium.normal, length, k), tangential=_warp(medium.tangential, length, k)
        )

    def P_nd(self, params: dict):
        return self.P0 * (jnp.exp(params["P"]) if "P" in params else 1.0)

    def angle(self, params: dict):
        """The rigid base angle: fitted, or the base scene's."""
        return params["angle"] if "angle" in params else self.base_scene.base_angle

    def base_position_nd(self, params: dict):
        return self.base_nd + (params["base"] if "base" in params else 0.0)

    def scene_nd(self, params: dict) -> jaxrod.Scene:
        """The nondimensional scene (L = 1, period 2 pi) for these params."""
        L, w0 = self.length, 2 * math.pi / self.period
        rod = self.base_scene.rod
        k = self.stiffness_factor(params)
        radius = _warp(self.radius_data(params), L, L**-0.5)
        stiffness = None if rod.stiffness is None else _warp(rod.stiffness, L, k / L**2)
        if rod.model == "consistent":
            # mu' = mu L^2 w0^2 and J' = J w0^2 (module docstring); mu and the default J follow
            # the fitted radius, so they are taken from the rod in data units
            data_rod = self._rod_data(params)
            rod_nd = jaxrod.Rod(
                1.0,
                radius=radius,
                density=_warp(data_rod.density, L, L**2 * w0**2),
                youngs_modulus=rod.youngs_modulus * k,
                stiffness=stiffness,
                model="consistent",
                rotary_inertia=_warp(RotaryInertia(data_rod), L, w0**2),
            )
        else:
            if rod.b_prime_mode == "given":
                b_prime = _warp(rod.b_prime, L, k / L)
            else:
                b_prime = rod.b_prime_mode
            rod_nd = jaxrod.Rod(
                1.0,
                radius=radius,
                density=_warp(rod.density, L, L**2 * w0**2),
                youngs_modulus=rod.youngs_modulus * k,
                stiffness=stiffness,
                b_prime=b_prime,
            )
        g, d = self.gamma_delta_nd(params)
        modes = [jaxrod.Mode(m, g[i], d[i]) for i, m in enumerate(self.modes)]
        drive = jaxrod.Drive(self.P_nd(params), modes)
        settings = jaxrod.Settings(scheme=self.scheme, amplitude=self.amplitude)
        return jaxrod.Scene(
            rod_nd,
            drive,
            base=self.base_position_nd(params),
            settings=settings,
            base_angle=self.angle(params),
            medium=self.medium_scaled(params, L, L**2 * w0),  # xi' = xi L^2 w0 (docstring)
        )

    def _rod_data(self, params: dict) -> jaxrod.Rod:
        """The rod in the data's units for these params."""
        rod = self.base_scene.rod
        k = self.stiffness_factor(params)
        stiffness = None if rod.stiffness is None else _warp(rod.stiffness, 1.0, k)
        if rod.model == "consistent":
            mass = (
                dict(material_density=rod.material_density)
                if rod.material_density is not None
                else dict(density=rod.density)
            )
            return jaxrod.Rod(
                self.length,
                radius=self.radius_data(params),
                youngs_modulus=rod.youngs_modulus * k,
                stiffness=stiffness,
                model="consistent",
                rotary_inertia=rod.rotary_inertia,
                **mass,
            )
        return jaxrod.Rod(
            self.length,
            radius=self.radius_data(params),
            density=rod.density,
            youngs_modulus=rod.youngs_modulus * k,
            stiffness=stiffness,
            b_prime=rod.b_prime_mode if rod.b_prime_mode != "given" else _warp(rod.b_prime, 1.0, k),
        )

    def scene_data(self, params: dict, settings: jaxrod.Settings | None = None) -> jaxrod.Scene:
        """The same scene in the data's units (what fit.toml holds)."""
        L, w0 = self.length, 2 * math.pi / self.period
        g_nd, d_nd = self.gamma_delta_nd(params)
        power = jnp.asarray(jaxrod.gamma_length_power(self.amplitude))
        conv = jnp.asarray(L, float) ** (-power)
        modes = [jaxrod.Mode(m, g_nd[i] * conv, d_nd[i] * conv) for i, m in enumerate(self.modes)]
        drive = jaxrod.Drive(self.P_nd(params) * w0, modes)
        new_rod = self._rod_data(params)
        if settings is None:
            settings = jaxrod.Settings(scheme=self.scheme, amplitude=self.amplitude)
        return jaxrod.Scene(
            new_rod,
            drive,
            base=self.base_position_nd(params) * L,
            settings=settings,
            name="fit",
            base_angle=self.angle(params),
            medium=self.medium_scaled(params, 1.0, 1.0),
        )

    # ----------------------------------------------------------------------------------------------
    def simulation_scheme(self, adjoint=None) -> jaxrod.AbstractScheme:
        """The scheme the fit simulates with: the problem's, at its fixed quadrature panels.

        A scene that needs more ODE steps than 4096 is pathological for a fit (and a non-finite
        trial step would otherwise grind through the core's default 16384 steps before failing).
        """
        if self.scheme == "continuous":
            kwargs = {} if adjoint is None else {"adjoint": adjoint}
            return jaxrod.Continuous(
                max_steps=4096, quadrature=jaxrod.GaussPanels(3, self.quad_panels), **kwargs
            )
        return jaxrod.Prefix(quadrature=jaxrod.GaussPanels(12, self.quad_panels))

    def predict_nd(
        self, params: dict, *, s_nd=None, t_nd=None, on=None, adjoint=None, validity=False
    ):
        """Model output in nondimensional units: (T, N, 2) centre-lines or (T, 2) tip path."""
        on = self.on if on is None else on
        s_nd = self.s_nd if s_nd is None else s_nd
        t_nd = self.t_nd if t_nd is None else t_nd
        scene = self.scene_nd(params)
        scheme = self.simulation_scheme(adjoint)
        if on == "centerline":
            res = jaxrod.simulate(scene, scheme, s=s_nd, t=t_nd, outputs=("r",), throw=False)
            out = res.r
        else:
            res = jaxrod.simulate(
                scene, scheme, s=np.array([0.0, 1.0]), t=t_nd, outputs=("tip",), throw=False
            )
            out = res.tip
        # the base angle is the scene's (a rigid rotation about the base)
        return (out, res.validity) if validity else out

    def residuals(self, params: dict, adjoint=None):
        """Weighted residuals, flattened: sum of squares = the loss."""
        diff = self.predict_nd(params, adjoint=adjoint) - self.data
        return (jnp.sqrt(self.weights)[..., None] * diff).ravel()

    def loss(self, params: dict):
        r"""Weighted mean squared distance (nondimensional): $\sum_i w_i|r_i - r_i^*|^2$,
        $\sum w_i = 1$. The RMS distance in data units is $L\sqrt{\text{loss}}$."""
        res = self.residuals(params)
        return jnp.sum(res**2)

    @property
    def n_data(self) -> int:
        return (
            int(np.count_nonzero(np.broadcast_to(np.asarray(self.weights), self.data.shape[:-1])))
            * 2
        )


def as_argument(problem: Problem) -> Problem:
    """`problem` with every leaf an array (`length`, `period`, `P0` and the base scene's numbers
    included), to be passed to a compiled program as its argument: its numbers are then the
    program's inputs rather than constants compiled into it, so every problem of one structure
    (the same shapes and static fields) runs the same program. `fitting.fit_batch` stacks such
    problems for its vmapped programs."""
    floats = dataclasses.replace(
        problem,
        length=jnp.asarray(problem.length, float),
        period=jnp.asarray(problem.period, float),
        P0=jnp.asarray(problem.P0, float),
    )
    return jax.tree.map(jnp.asarray, floats)


def family_initial(family: str, base_radius, L: float) -> tuple[Any, np.ndarray]:
    """(profile holding the unfitted fields, initial unconstrained params) for a radius family."""
    cls = FAMILIES[family]
    if isinstance(base_radius, cls):
        prof = base_radius
    else:
        grid = np.linspace(0.0, L, 65)
        vals = _sample_profile(base_radius, grid)
        mean = float(np.mean(vals))
        if family == "constant":
            prof = jaxrod.Constant(mean)
        elif family == "exponential":
            slope, icpt = np.polyfit(grid, np.log(vals), 1)
            prof = jaxrod.Exponential(math.exp(icpt), slope)
        elif family == "sinusoidal":
            prof = jaxrod.Sinusoidal(mean / 3, 2 * math.pi / L, 0.0, 3.0)
        else:
            prof = jaxrod.Gaussian(mean / 2, L / 2, L / 4, 0.0, mean)
    p0 = np.array([_untransform(f, getattr(prof, f.name), L) for f in fitted_fields(family)])
    return prof, p0


def parameter_names(problem: Problem) -> dict[str, list[str]]:
    """Per params key, the names of its scalar entries (flattened, C order)."""
    names: dict[str, list[str]] = {}
    for key in problem.fit:
        if key == "radius":
            if problem.radius_family == "logspline":
                K = problem.knots
                names[key] = [f"log_radius[s={problem.length * i / (K - 1):.4g}]" for i in range(K)]
            else:
                names[key] = [
                    f"{problem.radius_family}.{f.name}{_suffix(f)}"
                    for f in fitted_fields(problem.radius_family)
                ]
        elif key in LINEAR_NAMES:
            names[key] = [f"{key}[m={m:g}][{j}]" for m in problem.modes for j in range(4)]
        elif key == "stiffness":
            names[key] = ["log_stiffness_scale"]
        elif key == "drag":
            names[key] = ["log_drag_scale"]
        elif key == "P":
            names[key] = ["log_P_factor"]
        elif key == "angle":
            names[key] = ["base_angle"]
        elif key == "base":
            names[key] = ["base_x/L", "base_y/L"]
    return names


def flatten(params: dict, keys: Sequence[str]) -> np.ndarray:
    return np.concatenate([np.ravel(np.asarray(params[k])) for k in keys]) if keys else np.zeros(0)


def unflatten(vec, like: dict, keys: Sequence[str]) -> dict:
    out, i = {}, 0
    for k in keys:
        shape = np.shape(like[k])
        n = int(np.prod(shape)) if shape else 1
        out[k] = jnp.reshape(vec[i : i + n], shape)
        i += n
    return out


def params_from_scene(problem: Problem, scene: jaxrod.Scene, angle: float = 0.0) -> dict:
    """The params (in `problem`'s parametrisation) of a data-unit scene with the same structure
    family: R(s) sampled at the knots (log-spline) or read from the family, gamma/delta converted.
    Used to evaluate a known truth (tests) and to start from a scene."""
    L = problem.length
    p: dict = {}
    if "radius" in problem.fit:
        if problem.radius_family == "logspline":
            knots = np.linspace(0.0, L, problem.knots)
            p["radius"] = jnp.asarray(np.log(_sample_profile(scene.rod.radius, knots)))
        else:
            _, vals = family_initial(problem.radius_family, scene.rod.radius, L)
            p["radius"] = jnp.asarray(vals)
    if "stiffness" in problem.fit:
        p["stiffness"] = jnp.asarray(
            math.log(float(scene.rod.youngs_modulus) / float(problem.base_scene.rod.youngs_modulus))
        )
    if "drag" in problem.fit:
        base, other = problem.base_scene.medium, scene.medium
        if base is None or other is None:
            raise FitConfigError("`drag` is fitted: the problem and the scene both need a medium.")
        p["drag"] = jnp.asarray(math.log(float(other.normal(0.0)) / float(base.normal(0.0))))
    if "P" in problem.fit:
        p["P"] = jnp.asarray(
            math.log(float(scene.drive.P) * problem.period / (2 * math.pi) / problem.P0)
        )
    if "angle" in problem.fit:
        p["angle"] = jnp.asarray(float(angle))
    if "base" in problem.fit:
        p["base"] = jnp.asarray(np.asarray(scene.base) / L) - problem.base_nd
    power = jaxrod.gamma_length_power(problem.amplitude)
    by_m = {float(m.m): m for m in scene.drive.modes}
    for key in LINEAR_NAMES:
        if key in problem.fit:
            vals = np.stack([np.asarray(getattr(by_m[m], key)) * L**power for m in problem.modes])
            p[key] = jnp.asarray(vals / np.asarray(problem.precond))
    return p
