"""Benchmark scenes, described independently of the jaxrod package.

Each scene is a :class:`SceneSpec`: plain numbers and small analytic profiles that evaluate with
numpy, mpmath or jax.numpy (``profile(s, xp)``) and carry a hand-written derivative
(``profile.deriv(s, xp)``), so that the reference solutions in ``reference.py`` and the seed
baseline in
``seed_baseline.py`` never depend on jaxrod (not even on its autodiff of B). ``to_jaxrod`` turns a
spec
into a ``jaxrod.Scene`` for the benchmarks of the package itself.

The model (seed eqs. 4.4, 4.6, 4.9, 2.11), for each mode with angular frequency w = m P::

    b'''' = (w^2 rho / B) b - (w^2 rho I / B) b'' - (B' / B) b''',   I = pi R^4 / 4,  B = E I
    theta(s, t) = sum_modes a1(s) cos(w t) + a2(s) sin(w t)
    a = -b'' / (w^2 rho)          ("equation" amplitude, eq. 4.9)
    a = -(P^2 rho / m^2) b''      ("appendix" amplitude, how Appendix A.1 line 78 evaluates)
    r(s, t) = r0 + int_0^s (cos theta, sin theta) ds'

Stiffness regime (seed NOTES item 5): the radius matters beyond the B'/B term only where the "sperm
number" Sp(s) = L (w^2 rho / B(s))^(1/4) is of order 1-10; at the figures' E most scenes are far
stiffer (Sp << 1: b is nearly a cubic). ``describe()`` prints Sp, |theta| and |kappa| for each
scene.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

# ------------------------------------------------------------------------------------------------
# Analytic profiles (value and hand-written derivative; xp is numpy, mpmath or jax.numpy)
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, s, xp=np):
        return self.value + 0 * s

    def deriv(self, s, xp=np):
        return 0 * s


@dataclasses.dataclass(frozen=True)
class Exponential:
    """R(s) = scale * exp(rate * s)."""

    scale: float
    rate: float

    def __call__(self, s, xp=np):
        return self.scale * xp.exp(self.rate * s)

    def deriv(self, s, xp=np):
        return self.scale * self.rate * xp.exp(self.rate * s)


@dataclasses.dataclass(frozen=True)
class Sinusoidal:
    """R(s) = amp * (sin(freq * s + phase) + offset)."""

    amp: float
    freq: float
    offset: float
    phase: float = 0.0

    def __call__(self, s, xp=np):
        return self.amp * (xp.sin(self.freq * s + self.phase) + self.offset)

    def deriv(self, s, xp=np):
        return self.amp * self.freq * xp.cos(self.freq * s + self.phase)


@dataclasses.dataclass(frozen=True)
class Antenna:
    """Figure 6.1: R(s) = (exp(2 - 3 s) + 1) (sin(20 s - 1) + 1) - 0.3 s + 2, optionally scaled."""

    scale: float = 1.0

    def __call__(self, s, xp=np):
        return self.scale * ((xp.exp(2 - 3 * s) + 1) * (xp.sin(20 * s - 1) + 1) - 0.3 * s + 2)

    def deriv(self, s, xp=np):
        e = xp.exp(2 - 3 * s)
        return self.scale * (
            -3 * e * (xp.sin(20 * s - 1) + 1) + (e + 1) * 20 * xp.cos(20 * s - 1) - 0.3
        )


@dataclasses.dataclass(frozen=True)
class SeedLiteralBPrime:
    """The appendix test case's hand-written B' (A.1 line 108), parentheses balanced as intended:
    (pi * 1.2e2 / 4) * 2916 cos(9 s) (sin(9 s) + 1.3)^3 -- note 1.2e2 where B uses E = 1.2e4
    (seed NOTES item 3: 100x inconsistent with B)."""

    e_literal: float = 1.2e2

    def __call__(self, s, xp=np):
        return (math.pi * self.e_literal / 4) * 2916 * xp.cos(9 * s) * (xp.sin(9 * s) + 1.3) ** 3

    def deriv(self, s, xp=np):  # not needed by the model
        raise NotImplementedError


# ------------------------------------------------------------------------------------------------
# Scene description
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ModeSpec:
    """One mode. IVP: gamma, delta = (b, b', b'', b''')(0) of b1, b2 (seed 4.12-4.13).
    BVP: four (order, "0" | "L", value) conditions for b1 (bvp) and b2 (bvp_sin, default = bvp)."""

    m: float
    gamma: tuple[float, ...] | None = None
    delta: tuple[float, ...] | None = None
    bvp: tuple[tuple[int, str, float], ...] | None = None
    bvp_sin: tuple[tuple[int, str, float], ...] | None = None

    @property
    def is_bvp(self) -> bool:
        return self.bvp is not None


APPENDIX_BVP = (
    (0, "0", 0.5),
    (0, "L", 0.5),
    (1, "0", 0.0),
    (1, "L", -2.0),
)  # seed A.2, NOTES item 10


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    name: str
    length: float
    radius: Any  # profile
    youngs_modulus: float
    P: float
    modes: tuple[ModeSpec, ...]
    density: Any = 1.0  # float or profile
    base: tuple[float, float] = (0.0, 0.0)
    points: int = 600
    frames: int = 368
    t_end: float = 5.0
    b_prime: Any = "auto"  # "auto" (exact B' = E pi R^3 R'), "zero", or a profile giving B'
    stiffness: Any = None  # optional profile giving B(s) directly (then B' = stiffness.deriv)
    description: str = ""

    def rho(self, s, xp=np):
        if callable(self.density):
            return self.density(s, xp)
        return self.density + 0 * s

    def s_default(self) -> np.ndarray:
        return np.linspace(0.0, self.length, self.points + 1)

    def t_default(self) -> np.ndarray:
        return np.linspace(0.0, self.t_end, self.frames)

    def with_(self, **kw) -> SceneSpec:
        return dataclasses.replace(self, **kw)


def coefficients(spec: SceneSpec, s, xp=np):
    """I, B, B', rho at s (numpy arrays, mpmath numbers or jnp arrays)."""
    R = spec.radius(s, xp)
    inertia = xp.pi * R**4 / 4
    if spec.stiffness is not None:
        B = spec.stiffness(s, xp)
        dB = spec.stiffness.deriv(s, xp)
    else:
        B = spec.youngs_modulus * inertia
        dB = spec.youngs_modulus * xp.pi * R**3 * spec.radius.deriv(s, xp)
    if isinstance(spec.b_prime, str):
        if spec.b_prime == "zero":
            dB = 0 * dB
        elif spec.b_prime != "auto":
            raise ValueError(f"`b_prime` must be 'auto', 'zero' or a profile, got {spec.b_prime!r}")
    else:
        dB = spec.b_prime(s, xp)
    return inertia, B, dB, spec.rho(s, xp)


def sperm_number(spec: SceneSpec, s=None) -> np.ndarray:
    """Sp(s) = L (w^2 rho / B(s))^(1/4) for the first mode."""
    s = spec.s_default() if s is None else s
    _, B, _, rho = coefficients(spec, s)
    w = spec.modes[0].m * spec.P
    return spec.length * (w**2 * rho / B) ** 0.25


# ------------------------------------------------------------------------------------------------
# The five benchmark scenes (seed size: 600 points x 368 frames on t in [0, 5])
# ------------------------------------------------------------------------------------------------

SEED_G = (1.0, 1.0, 1.0, 1.0)
FIG51_G = (3.0, 2.0, -2.0, 1.0)
FIG51_D = (3.0, 2.0, 3.0, -10.0)


def _scaled(v, f):
    return tuple(f * x for x in v)


def uniform() -> SceneSpec:
    # Constant radius: closed form (3.33) holds and the two schemes coincide. E = 10 puts the rod in
    # the flexible regime (Sp = 3.0), so b is far from a cubic: a test of the ODE, not of a
    # polynomial.
    # (The ODE is linear: theta scales with gamma/delta, chosen for max|theta| ~ 0.8 rad.)
    return SceneSpec(
        name="uniform",
        length=2.0,
        radius=Constant(1.0),
        youngs_modulus=10.0,
        P=1.0,
        density=1.5,
        modes=(ModeSpec(5.0, gamma=(4.5, 3.0, 15.0, -7.5), delta=(1.5, -6.0, 9.0, 12.0)),),
        description="R = 1, L = 2, E = 10 (Sp = 3.0), m = 5, P = 1, rho = 1.5",
    )


def appendix() -> SceneSpec:
    # Appendix A.1 test case exactly as printed, but with the consistent B' = d/ds(E pi R^4 / 4)
    # (autodiff in jaxrod, hand-written in reference.py). Stiff (Sp 0.08-0.6): R acts through
    # b''' ~ b'''(0) B(0)/B(s) (B varies 3400x), max|theta| 2.6 rad, max|kappa| 12.7 (< 20).
    return SceneSpec(
        name="appendix",
        length=2.1,
        radius=Sinusoidal(3.0, 9.0, 1.3),
        youngs_modulus=1.2e4,
        P=1.0,
        density=1.5,
        base=(3.0, 5.0),
        modes=(ModeSpec(5.0, gamma=SEED_G, delta=SEED_G),),
        description="seed A.1: L = 2.1, r0 = (3, 5), m = 5, P = 1, rho = 1.5, R = 3(sin 9s + 1.3),"
        " E = 1.2e4, gamma = delta = (1, 1, 1, 1)",
    )


def appendix_literal() -> SceneSpec:
    """The appendix case with the seed's own hand-written B' (100x inconsistent): what it ran."""
    return appendix().with_(
        name="appendix_literal",
        b_prime=SeedLiteralBPrime(),
        description="seed A.1 with its literal B'",
    )


def taper() -> SceneSpec:
    # Exponential taper R = 10 e^{-s} (Figs 4.1, 5.2), E = 1 so Sp runs 0.53 -> 3.9 along the rod:
    # the taper changes the shape through B (not only through B'/B = -4). gamma/delta: max|theta| ~
    # 1.
    return SceneSpec(
        name="taper",
        length=2.0,
        radius=Exponential(10.0, -1.0),
        youngs_modulus=1.0,
        P=1.0,
        density=1.5,
        modes=(ModeSpec(5.0, gamma=(1.4, 0.7, 0.7, 0.14), delta=(0.7, 1.4, 0.35, -0.21)),),
        description="R = 10 e^{-s}, L = 2, E = 1 (Sp 0.53-3.9), m = 5, P = 1, rho = 1.5",
    )


def sinusoidal() -> SceneSpec:
    # Figure 5.1's rod (R = 20(sin s + 1.4), L = 2, m = 4, P = 1, rho = 2; the figure's E is not
    # stated). With R >> L the rotary-inertia coefficient w^2 rho I / B = w^2 rho / E makes theta
    # oscillate along s with wavenumber w sqrt(rho / E) once E is small (E = 0.01: |kappa| ~ 50 with
    # these gamma/delta), so E = 1 (Sp 0.11-0.18): R acts through B'/B and B(0)/B(s). gamma/delta
    # are the figure's times 8 (max|theta| ~ 0.9 rad).
    return SceneSpec(
        name="sinusoidal",
        length=2.0,
        radius=Sinusoidal(20.0, 1.0, 1.4),
        youngs_modulus=1.0,
        P=1.0,
        density=2.0,
        modes=(ModeSpec(4.0, gamma=_scaled(FIG51_G, 8), delta=_scaled(FIG51_D, 8)),),
        description="Fig 5.1: R = 20(sin s + 1.4), L = 2, m = 4, P = 1, rho = 2, E = 1,"
        " gamma/delta x 8",
    )


def antenna() -> SceneSpec:
    # Figure 6.1 (L = 6, m = 4, P = 1, rho = 0.5, its R and E = 0.8e9). In the stiff limit
    # (B b''')' ~ 0, so b''' ~ b'''(0) (R(0)/R(s))^4 whatever E is: with R from 3.3 down to 0.2 the
    # figure's gamma/delta give max|theta| ~ 3.5e3 rad at every E from 10 to 1e9 -- far outside the
    # model. The ODE is linear, so gamma/delta are scaled by 2.5e-4 (max|theta| 0.87 rad, max|kappa|
    # 17.2 on a 60001-point grid; 3e-4 gives 20.6, just past the seed's limit of 20).
    # R oscillates at 20 rad/unit and B'/B reaches ~1e2: the hardest scene for an adaptive solver.
    return SceneSpec(
        name="antenna",
        length=6.0,
        radius=Antenna(),
        youngs_modulus=0.8e9,
        P=1.0,
        density=0.5,
        modes=(ModeSpec(4.0, gamma=_scaled(FIG51_G, 2.5e-4), delta=_scaled(FIG51_D, 2.5e-4)),),
        description="Fig 6.1: R = (e^{2-3s}+1)(sin(20s-1)+1) - 0.3s + 2, L = 6, m = 4, P = 1,"
        " rho = 0.5, E = 0.8e9, gamma/delta x 2.5e-4",
    )


def appendix_bvp() -> SceneSpec:
    """The appendix rod with the A.2 boundary conditions on b1 and b2."""
    return appendix().with_(
        name="appendix_bvp",
        modes=(ModeSpec(5.0, bvp=APPENDIX_BVP),),
        description="A.1 rod, A.2 BVP",
    )


SCENES: dict[str, Callable[[], SceneSpec]] = {
    "uniform": uniform,
    "appendix": appendix,
    "taper": taper,
    "sinusoidal": sinusoidal,
    "antenna": antenna,
}

EXTRA_SCENES: dict[str, Callable[[], SceneSpec]] = {
    "appendix_literal": appendix_literal,
    "appendix_bvp": appendix_bvp,
}


def get(name: str) -> SceneSpec:
    table = {**SCENES, **EXTRA_SCENES}
    if name not in table:
        raise ValueError(f"`scene` must be one of {sorted(table)}, got {name!r}")
    return table[name]()


def multimode(spec: SceneSpec, n_modes: int) -> SceneSpec:
    """The scene with n_modes modes m_k = m_1 (1 + 0.37 k), gamma/delta scaled by 1/n_modes."""
    base = spec.modes[0]
    modes = []
    for k in range(n_modes):
        f = 1.0 / n_modes
        modes.append(
            ModeSpec(
                base.m * (1 + 0.37 * k),
                gamma=tuple(f * g for g in base.gamma),
                delta=tuple(f * d for d in base.delta),
            )
        )
    return spec.with_(name=f"{spec.name}_x{n_modes}", modes=tuple(modes))


# ------------------------------------------------------------------------------------------------
# Conversion to jaxrod (only here; the reference and the seed baseline never import jaxrod)
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _JnpCallable:
    """prof(s, jax.numpy) as a hashable callable (equal specs -> equal static fn -> no retrace)."""

    prof: Any

    def __call__(self, s):
        import jax.numpy as jnp

        return self.prof(s, jnp)


def _jax_profile(prof):
    """Parametric profiles map onto jaxrod's (array leaves: changing a number does not retrace)."""
    import jaxrod

    if isinstance(prof, Constant):
        return jaxrod.Constant(prof.value)
    if isinstance(prof, Exponential):
        return jaxrod.Exponential(scale=prof.scale, rate=prof.rate)
    if isinstance(prof, Sinusoidal):
        return jaxrod.Sinusoidal(prof.amp, prof.freq, phase=prof.phase, offset=prof.offset)
    return jaxrod.Function(_JnpCallable(prof))


def to_jaxrod(
    spec: SceneSpec, *, scheme: str = "continuous", amplitude: str = "equation", **settings
):
    """Build the jaxrod.Scene for a spec (array leaves as float64 jnp arrays, so that changing a
    number does not retrace a jitted function)."""
    import jax.numpy as jnp

    import jaxrod

    f64 = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    if isinstance(spec.b_prime, str):
        b_prime = spec.b_prime
    else:
        b_prime = jaxrod.Function(_JnpCallable(spec.b_prime))
    density = _jax_profile(spec.density) if callable(spec.density) else f64(spec.density)
    rod = jaxrod.Rod(
        length=f64(spec.length),
        radius=_jax_profile(spec.radius),
        density=density,
        youngs_modulus=f64(spec.youngs_modulus),
        stiffness=None if spec.stiffness is None else _jax_profile(spec.stiffness),
        b_prime=b_prime,
    )
    modes = []
    for md in spec.modes:
        if md.is_bvp:
            kw = {}
            if md.bvp_sin is not None:
                kw["bvp_sin"] = jaxrod.BVP(md.bvp_sin)
            modes.append(jaxrod.Mode(m=f64(md.m), bvp=jaxrod.BVP(md.bvp), **kw))
        else:
            modes.append(jaxrod.Mode(m=f64(md.m), gamma=f64(md.gamma), delta=f64(md.delta)))
    drive = jaxrod.Drive(P=f64(spec.P), modes=tuple(modes))
    st = dict(
        scheme=scheme, amplitude=amplitude, points=spec.points, frames=spec.frames, t_end=spec.t_end
    )
    st.update(settings)
    return jaxrod.Scene(rod=rod, drive=drive, base=f64(spec.base), settings=jaxrod.Settings(**st))
