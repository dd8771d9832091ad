"""The benchmark scenes, described independently of the jaxrod package.

Each scene is a :class:`benchmarks.reference.SceneSpec` (plain numbers and analytic profiles with
hand-written derivatives, numpy / mpmath only), so that the reference solutions and the seed
baseline (``seed_baseline.py``) never depend on jaxrod; ``benchmarks._bench.to_jaxrod`` turns a
spec into a ``jaxrod.Scene`` for the benchmarks of the package itself. The model is written out in
``benchmarks/reference/_spec.py``.

Stiffness regime (seed NOTES item 5): the radius matters beyond the B'/B term only where the "sperm
number" Sp(s) = L (w^2 rho / B(s))^(1/4) is of order 1-10; at the figures' E most scenes are far
stiffer (Sp << 1: b is nearly a cubic). ``python -m benchmarks.reference --describe`` prints Sp,
|theta| and |kappa| for each scene.
"""

from __future__ import annotations

from collections.abc import Callable

from .reference import (
    Antenna,
    Constant,
    Exponential,
    ModeSpec,
    SceneSpec,
    SeedLiteralBPrime,
    Sinusoidal,
)

APPENDIX_BVP = (
    (0, "0", 0.5),
    (0, "L", 0.5),
    (1, "0", 0.0),
    (1, "L", -2.0),
)  # seed A.2, NOTES item 10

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
    # (autodiff in jaxrod, hand-written in the reference). Stiff (Sp 0.08-0.6): R acts through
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
