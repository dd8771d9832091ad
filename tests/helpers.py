"""The tests' standard rod, as plain numbers, and small helpers shared by the test modules.

Regime (NOTES item 5): sperm number L (m^2 P^2 rho / (E I))^(1/4) = 4.0 at the base, so R(s)
matters; the ICs keep |theta| <= ~1 rad, so r is a genuinely non-linear function of theta.
The independent reference is `benchmarks.reference` (numpy / scipy / mpmath, never jaxrod).
"""

from __future__ import annotations

import numpy as np

import jaxrod
from benchmarks import reference as ref

L = 2.0
RHO = 1.5
E = 5.0
P = 1.3
M = 5.0
W = M * P
GAMMA = (-0.3, 5.0, -5.0, 0.3)
DELTA = (5.0, -2.0, 0.1, -0.5)
GAMMA3 = tuple(3.0 * g for g in GAMMA)  # uniform rod: max |theta| = 0.96 rad
DELTA3 = tuple(3.0 * d for d in DELTA)
# R(s) = exp(-0.1 s): max |theta| 0.92 (continuous), 1.76 (prefix); R(s) moves r by 0.24 L
TAPER = -0.1
N_POINTS = 41
N_FRAMES = 7
T_END = 5.0
S = np.linspace(0.0, L, N_POINTS)
T = np.linspace(0.0, T_END, N_FRAMES)
B0 = E * np.pi / 4  # B of the unit-radius rod


def scale(x):
    """max(1, max|x|): the scale a tolerance is relative to."""
    return max(1.0, float(np.max(np.abs(x))))


def core_rod(rate=TAPER, length=L, **kw) -> jaxrod.Rod:
    """The standard rod in jaxrod: R = e^{rate s}, rho, E of this module."""
    return jaxrod.Rod(
        length, radius=jaxrod.Exponential(1.0, rate), density=RHO, youngs_modulus=E, **kw
    )


def ref_scene(modes, rate=TAPER, **kw) -> ref.SceneSpec:
    """The same rod for the reference, with `modes` (reference.ModeSpec) and the drive P."""
    kw.setdefault("radius", ref.Exponential(1.0, rate))
    kw.setdefault("density", RHO)
    return ref.SceneSpec(length=L, youngs_modulus=E, P=P, modes=tuple(modes), **kw)


def ref_mode(gamma=GAMMA, delta=DELTA, m=M) -> ref.ModeSpec:
    """An initial-value mode for the reference."""
    return ref.ModeSpec(m, tuple(gamma), tuple(delta))


def solve_reference(scheme, spec, s, t, **kw) -> ref.Reference:
    """The reference of `scheme`; fails the test if the reference itself does not resolve r."""
    fn = ref.continuous_reference if scheme == "continuous" else ref.prefix_reference
    out = fn(spec, s, t, **kw)
    assert out.ok, out.reason
    return out
