"""The one description of a rod and its modes, and the model's coefficients (numpy or mpmath).

A scene is a :class:`SceneSpec`: plain numbers and small analytic profiles that evaluate with numpy
or mpmath (``profile(s, xp)``) and carry a hand-written derivative (``profile.deriv(s, xp)``), so
that the reference never depends on jaxrod (not even on its autodiff of B).

The model (seed eqs. 4.4, 4.6, 4.9, 2.11), for each mode with angular frequency w = m P::

    b'''' = (w^2 rho / B) b - (w^2 rho I / B) b'' - (B' / B) b''',   I = pi R^4 / 4,  B = E I
    theta(s, t) = sum_modes a1(s) cos(w t) + a2(s) sin(w t)
    a = -b'' / (w^2 rho)          ("equation" amplitude, eq. 4.9)
    a = -(P^2 rho / m^2) b''      ("appendix" amplitude, how Appendix A.1 line 78 evaluates)
    kappa = d theta / ds,  r(s, t) = r0 + int_0^s (cos theta, sin theta) ds'
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

# ------------------------------------------------------------------------------------------------
# Analytic profiles (value and hand-written derivative; xp is numpy or mpmath)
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
    """scale * exp(rate * s)."""

    scale: float
    rate: float

    def __call__(self, s, xp=np):
        return self.scale * xp.exp(self.rate * s)

    def deriv(self, s, xp=np):
        return self.scale * self.rate * xp.exp(self.rate * s)


@dataclasses.dataclass(frozen=True)
class Polynomial:
    """sum_k coeffs[k] s^k (ascending powers, as ``jaxrod.Polynomial``)."""

    coeffs: tuple[float, ...]

    def __call__(self, s, xp=np):
        out = 0 * s
        for c in reversed(self.coeffs):
            out = out * s + c
        return out

    def deriv(self, s, xp=np):
        return Polynomial(tuple(k * c for k, c in enumerate(self.coeffs))[1:] or (0.0,))(s, xp)


@dataclasses.dataclass(frozen=True)
class Sinusoidal:
    """amp * (sin(freq * s + phase) + offset)."""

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

    def conditions(self):
        """The BVP conditions of b1 and of b2."""
        return self.bvp, self.bvp_sin or self.bvp


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """A rod, its drive and the default sampling.

    Attributes:
        length: L.
        radius: R(s) (a profile).
        youngs_modulus: E (B = E pi R^4 / 4 unless `stiffness` is given).
        P: the drive's base angular frequency; mode k has w = m_k P.
        modes: the modes.
        density: rho, a number or a profile (its `deriv` enters kappa in the continuous scheme).
        base: r0.
        points, frames, t_end: the default grids, `points + 1` arc-length points on [0, L] and
            `frames` times on [0, t_end].
        b_prime: "auto" (exact B' = dB/ds), "zero" (the B' term dropped), or a profile used as B'
            even where it is not dB/ds (as the appendix does).
        stiffness: optional profile giving B(s) directly (then B' = stiffness.deriv, and I still
            comes from R).
        name, description: labels.
    """

    length: float
    radius: Any
    youngs_modulus: float
    P: float
    modes: tuple[ModeSpec, ...]
    density: Any = 1.0
    base: tuple[float, float] = (0.0, 0.0)
    points: int = 600
    frames: int = 368
    t_end: float = 5.0
    b_prime: Any = "auto"
    stiffness: Any = None
    name: str = ""
    description: str = ""

    def rho(self, s, xp=np):
        if callable(self.density):
            return self.density(s, xp)
        return self.density + 0 * s

    def rho_prime(self, s, xp=np):
        if callable(self.density):
            return self.density.deriv(s, xp)
        return 0 * s

    def s_default(self) -> np.ndarray:
        return np.linspace(0.0, self.length, self.points + 1)

    def t_default(self) -> np.ndarray:
        return np.linspace(0.0, self.t_end, self.frames)

    def with_(self, **kw) -> SceneSpec:
        return dataclasses.replace(self, **kw)


def coefficients(spec: SceneSpec, s, xp=np):
    """I, B, B', rho at s (numpy arrays or mpmath numbers)."""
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


def ode_coefficients(spec: SceneSpec, s, w):
    """(c0, c2, c3) with b'''' = c0 b + c2 b'' + c3 b''' at s, for angular frequency w."""
    inertia, B, dB, rho = coefficients(spec, s)
    return w**2 * rho / B, -(w**2) * rho * inertia / B, -dB / B


def companion(w, inertia, B, dB, rho):
    """A(s) with y = (b, b', b'', b'''), y' = A y (eq. 4.4 divided by B / (w^2 rho))."""
    A = np.zeros(np.shape(B) + (4, 4))
    A[..., 0, 1] = A[..., 1, 2] = A[..., 2, 3] = 1.0
    A[..., 3, 0] = w**2 * rho / B
    A[..., 3, 2] = -(w**2) * rho * inertia / B
    A[..., 3, 3] = -dB / B
    return A


def amp_factor(amplitude, m, P, rho):
    """The factor f with theta's amplitude a = f b''."""
    if amplitude == "equation":
        return -1.0 / ((m * P) ** 2 * rho)
    if amplitude == "appendix":
        return -(P**2) * rho / m**2
    raise ValueError(f"`amplitude` must be 'equation' or 'appendix', got {amplitude!r}")


def amp_factor_prime(amplitude, m, P, rho, drho):
    """d f / ds for f = amp_factor(...) (it depends on s through rho)."""
    f = amp_factor(amplitude, m, P, rho)
    return (-f / rho if amplitude == "equation" else f / rho) * drho


def ode_residual_terms(spec: SceneSpec, w, s, y, d4):
    r"""The four terms of (4.4) as written,
    $\frac{B}{w^2\rho} b'''' + \frac{B'}{w^2\rho} b''' + I b'' - b$ (their sum is the residual).

    Args:
        spec: the rod (its B, B', I, rho at `s`; `s` may also be a frozen point).
        w: the angular frequency m P.
        s: points (N,).
        y: (b, b', b'', b''') at `s`, shape (4, N, ...).
        d4: b'''' at `s`, shape (N, ...).

    Returns:
        A list of four arrays shaped like `d4`.
    """
    inertia, B, dB, rho = coefficients(spec, np.asarray(s, float))
    extra = (slice(None),) + (None,) * (np.ndim(d4) - 1)
    inertia, B, dB, rho = (np.asarray(x)[extra] for x in (inertia, B, dB, rho))
    w2rho = w**2 * rho
    return [B / w2rho * d4, dB / w2rho * y[3], inertia * y[2], -y[0]]


def sperm_number(spec: SceneSpec, s=None) -> np.ndarray:
    """Sp(s) = L (w^2 rho / B(s))^(1/4) for the first mode."""
    s = spec.s_default() if s is None else s
    _, B, _, rho = coefficients(spec, s)
    w = spec.modes[0].m * spec.P
    return spec.length * (w**2 * rho / B) ** 0.25
