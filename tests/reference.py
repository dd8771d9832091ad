r"""An independent reference for the jaxrod core, in NumPy/SciPy only (no jax, no jaxrod).

It shares nothing with the code under test but the model's equations:

- the mode ODE (4.4), written for $y = (b, b', b'', b''')$ as
  $b'''' = \frac{w^2\rho}{B} b - \frac{I w^2 \rho}{B} b'' - \frac{B'}{B} b'''$ with $w = mP$,
  $I = \pi R^4/4$, $B = E I$ (or a given $B(s)$), $B' = dB/ds$ exactly (or zero);
- the amplitude $a = -b''/(w^2\rho)$ ("equation", 4.9) or $a = -(P^2\rho/m^2) b''$ ("appendix");
- $\theta(s, t) = \sum_\text{modes} a_1(s)\cos(wt) + a_2(s)\sin(wt)$ (3.18),
  $\kappa = \partial_s\theta$;
- $r(s, t) = r_0 + \int_0^s (\cos\theta, \sin\theta)\,ds'$ (2.11).

Three independent ways of computing the same thing:

- `closed_form_derivs`: the exact solution of a constant-coefficient mode ODE as a sum of
  exponentials
  $e^{\lambda_k s}$ over the roots of the characteristic polynomial — for a uniform rod the
  $\pm\alpha_\pm$ of (3.33), with $\alpha_- $ imaginary;
- `solve_mode` (continuous scheme): scipy `solve_ivp` DOP853 at rtol 1e-12, atol tiny, with dense
  output, of the variable-coefficient ODE from 0 to L;
- the prefix scheme (appendix A.1): for each output point $s_i$ a constant-coefficient solve on
  $[0, s_i]$ with $B, B', I, \rho$ frozen at $s_i$;

and $r$ from adaptive quadrature (`scipy.integrate.quad_vec`, tolerances 1e-13) of the dense
$\theta$.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from scipy.integrate import quad_vec, solve_ivp

RTOL = 1e-12
QUAD_TOL = 1e-13


# --------------------------------------------------------------------------------------------------
# The rod and its modes
# --------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RefRod:
    """A rod given by NumPy callables of $s$ (scalars in, scalars out).

    Attributes:
        length: L.
        radius: R(s).
        radius_prime: R'(s), exact (used for B' = E*pi*R^3*R' when `stiffness` is None).
        density: rho(s).
        youngs_modulus: E.
        stiffness: optional B(s) given directly (then I still comes from R).
        stiffness_prime: B'(s) for a given `stiffness`.
        b_prime: "auto" (exact B' from `radius_prime` / `stiffness_prime`), "zero" (drop the
            B' term), or "given" (use `stiffness_prime` as B' even if it is not dB/ds, as the
            appendix does).
        density_prime: rho'(s) (only for kappa = d theta/ds in the continuous scheme); None means
            a constant density.
    """

    length: float
    radius: Callable[[float], float]
    radius_prime: Callable[[float], float]
    density: Callable[[float], float]
    youngs_modulus: float
    stiffness: Callable[[float], float] | None = None
    stiffness_prime: Callable[[float], float] | None = None
    b_prime: str = "auto"
    density_prime: Callable[[float], float] | None = None

    def inertia(self, s):
        return np.pi * self.radius(s) ** 4 / 4.0

    def B(self, s):
        if self.stiffness is not None:
            return self.stiffness(s)
        return self.youngs_modulus * self.inertia(s)

    def dB(self, s):
        if self.b_prime == "zero":
            return 0.0 * s
        if self.b_prime == "given" or self.stiffness is not None:
            return self.stiffness_prime(s)
        return self.youngs_modulus * np.pi * self.radius(s) ** 3 * self.radius_prime(s)

    def coefficients(self, s, w):
        """(c0, c2, c3) with b'''' = c0 b + c2 b'' + c3 b''' at s, for angular frequency w."""
        B = self.B(s)
        rho = self.density(s)
        return (w**2 * rho / B, -self.inertia(s) * w**2 * rho / B, -self.dB(s) / B)


def uniform_rod(length, radius, density, youngs_modulus, b_prime="auto") -> RefRod:
    return RefRod(
        length=float(length),
        radius=lambda s: radius + 0.0 * s,
        radius_prime=lambda s: 0.0 * s,
        density=lambda s: density + 0.0 * s,
        youngs_modulus=float(youngs_modulus),
        b_prime=b_prime,
    )


def exponential_rod(length, scale, rate, density, youngs_modulus, b_prime="auto") -> RefRod:
    """R(s) = scale * exp(rate * s), constant density."""
    return RefRod(
        length=float(length),
        radius=lambda s: scale * np.exp(rate * s),
        radius_prime=lambda s: scale * rate * np.exp(rate * s),
        density=lambda s: density + 0.0 * s,
        youngs_modulus=float(youngs_modulus),
        b_prime=b_prime,
    )


@dataclasses.dataclass(frozen=True)
class RefMode:
    """One mode: multiplier m and either initial conditions (gamma, delta) or BVP conditions.

    `bvp` / `bvp_sin` are sequences of four (order, "0" | "L", value); `bvp_sin` defaults to `bvp`.
    """

    m: float
    gamma: Sequence[float] | None = None
    delta: Sequence[float] | None = None
    bvp: Sequence[tuple[int, str, float]] | None = None
    bvp_sin: Sequence[tuple[int, str, float]] | None = None


# --------------------------------------------------------------------------------------------------
# Closed form (constant coefficients)
# --------------------------------------------------------------------------------------------------


def alpha_pm(m, P, rho, B, inertia):
    r"""The $\alpha_\pm$ of (3.33).

    $\lambda_\pm^2 = \frac{w^2\rho}{2B}(-I \pm \sqrt{I^2 + 4B/(w^2\rho)})$,
    $\alpha_\pm = \sqrt{\lambda_\pm^2}$.

    Returns complex numbers: $\alpha_+$ real, $\alpha_-$ purely imaginary.
    """
    w2 = (m * P) ** 2
    disc = np.sqrt(inertia**2 + 4.0 * B / (w2 * rho))
    lam2_p = w2 * rho / (2.0 * B) * (-inertia + disc)
    lam2_m = w2 * rho / (2.0 * B) * (-inertia - disc)
    return np.sqrt(complex(lam2_p)), np.sqrt(complex(lam2_m))


def characteristic_roots(c0, c2, c3):
    """Roots of lambda^4 - c3 lambda^3 - c2 lambda^2 - c0 = 0 (b'''' = c0 b + c2 b'' + c3 b''')."""
    return np.roots([1.0, -c3, -c2, 0.0, -c0])


def closed_form_derivs(s, roots, ic):
    r"""Exact $(b, b', b'', b''')(s)$ of a constant-coefficient ODE (simple roots).

    $b(s) = \sum_k c_k e^{\lambda_k s}$ with $\sum_k c_k \lambda_k^j = ic_j$ (j = 0..3), i.e. (3.33)
    with the coefficients fixed by the initial conditions (4.12).

    Returns:
        Array (4, len(s)), real.
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    roots = np.asarray(roots, dtype=complex)
    vander = roots[None, :] ** np.arange(4)[:, None]  # (j, k)
    coef = np.linalg.solve(vander, np.asarray(ic, dtype=complex))
    expo = np.exp(np.outer(roots, s))  # (k, N)
    out = np.einsum("jk,k,kn->jn", vander, coef, expo)
    return out.real


def uniform_roots(m, P, rho, B, inertia):
    """The four roots +-alpha_+, +-alpha_- of (3.33)."""
    ap, am = alpha_pm(m, P, rho, B, inertia)
    return np.array([ap, am, -ap, -am])


# --------------------------------------------------------------------------------------------------
# DOP853 solves
# --------------------------------------------------------------------------------------------------


def _rhs_variable(rod: RefRod, w):
    def rhs(s, y):
        c0, c2, c3 = rod.coefficients(s, w)
        return np.array([y[1], y[2], y[3], c0 * y[0] + c2 * y[2] + c3 * y[3]])

    return rhs


def _rhs_frozen(c0, c2, c3):
    def rhs(s, y):
        return np.array([y[1], y[2], y[3], c0 * y[0] + c2 * y[2] + c3 * y[3]])

    return rhs


def _dop853(rhs, s_end, y0):
    y0 = np.asarray(y0, dtype=float)
    scale = max(float(np.max(np.abs(y0))), 1.0)
    sol = solve_ivp(
        rhs,
        (0.0, float(s_end)),
        y0,
        method="DOP853",
        rtol=RTOL,
        atol=1e-14 * scale,
        dense_output=True,
    )
    if sol.status != 0:
        raise RuntimeError(f"reference DOP853 failed: {sol.message}")
    return sol


def fundamental_matrix(rhs, s_end):
    """Phi(s_end) with columns the solutions from the unit initial conditions e_j."""
    cols = [_dop853(rhs, s_end, np.eye(4)[j]).y[:, -1] for j in range(4)]
    return np.stack(cols, axis=1)


def bvp_initial_state(rhs, s_end, conditions):
    """y(0) meeting four two-point conditions (order, "0"|"L", value), "L" meaning s_end.

    Returns:
        (y0, condition number of the 4x4 system).
    """
    if len(conditions) != 4:
        raise ValueError("need four conditions")
    phi = fundamental_matrix(rhs, s_end)
    rows, vals = [], []
    for order, where, value in conditions:
        if where == "0":
            rows.append(np.eye(4)[order])
        elif where == "L":
            rows.append(phi[order])
        else:
            raise ValueError(where)
        vals.append(value)
    mat = np.array(rows)
    return np.linalg.solve(mat, np.array(vals, dtype=float)), np.linalg.cond(mat)


def _amplitude_factor(amplitude, m, P, rho):
    """The factor f with a = f * b''."""
    if amplitude == "equation":
        return -1.0 / ((m * P) ** 2 * rho)
    if amplitude == "appendix":
        return -(P**2) * rho / m**2
    raise ValueError(amplitude)


# --------------------------------------------------------------------------------------------------
# Continuous scheme
# --------------------------------------------------------------------------------------------------


class _ModeSolution:
    """Dense b1, b2 for one mode (continuous scheme) and its theta amplitudes a1, a2."""

    def __init__(self, rod: RefRod, P, mode: RefMode, amplitude: str):
        self.rod, self.P, self.m, self.amplitude = rod, P, mode.m, amplitude
        w = mode.m * P
        self.w = w
        rhs = _rhs_variable(rod, w)
        if mode.bvp is not None:
            g, self.cond1 = bvp_initial_state(rhs, rod.length, mode.bvp)
            d, self.cond2 = bvp_initial_state(
                rhs, rod.length, mode.bvp_sin if mode.bvp_sin is not None else mode.bvp
            )
        else:
            g, d = np.asarray(mode.gamma, float), np.asarray(mode.delta, float)
            self.cond1 = self.cond2 = None
        self.y0_1, self.y0_2 = g, d
        self.sol1 = _dop853(rhs, rod.length, g)
        self.sol2 = _dop853(rhs, rod.length, d)

    def derivs(self, s):
        """(b1 derivatives (4, N), b2 derivatives (4, N))."""
        s = np.atleast_1d(np.asarray(s, float))
        return self.sol1.sol(s), self.sol2.sol(s)

    def amplitudes(self, s):
        """(a1, a2) at s, shape (N,) each."""
        s = np.atleast_1d(np.asarray(s, float))
        f = _amplitude_factor(self.amplitude, self.m, self.P, self.rod.density(s))
        y1, y2 = self.derivs(s)
        return f * y1[2], f * y2[2]


def _theta_from_amplitudes(a1, a2, w, t):
    """theta (T, N) = a1 cos(wt) + a2 sin(wt)."""
    t = np.asarray(t, float)[:, None]
    return a1[None, :] * np.cos(w * t) + a2[None, :] * np.sin(w * t)


def _integrate_r(theta_fn, s, t, base):
    """r (T, N, 2) = base + int_0^{s_i} (cos, sin)(theta_fn(s', t)) ds', adaptively per interval.

    theta_fn(s_scalar) -> (T,) array of theta at that s for every frame.
    """
    s = np.asarray(s, float)
    T = len(t)

    def integrand(x):
        th = theta_fn(x)
        return np.concatenate([np.cos(th), np.sin(th)])

    pieces = [np.zeros(2 * T)]
    lo = 0.0
    for hi in s:
        if hi == lo:
            pieces.append(np.zeros(2 * T))
        else:
            val, _ = quad_vec(integrand, lo, hi, epsabs=QUAD_TOL, epsrel=QUAD_TOL, limit=500)
            pieces.append(val)
        lo = hi
    cum = np.cumsum(np.array(pieces[1:]), axis=0)  # (N, 2T)
    r = np.stack([cum[:, :T].T, cum[:, T:].T], axis=-1)  # (T, N, 2)
    return r + np.asarray(base, float)[None, None, :]


@dataclasses.dataclass
class RefResult:
    s: np.ndarray
    t: np.ndarray
    theta: np.ndarray  # (T, N)
    kappa: np.ndarray | None  # (T, N)
    r: np.ndarray | None  # (T, N, 2)
    b: list  # per mode: (b1 derivs (4, N), b2 derivs (4, N)) at s
    cond: list  # per mode: (cond1, cond2) or (None, None)


def reference_continuous(
    rod: RefRod, P, modes: Sequence[RefMode], s, t, base=(0.0, 0.0), amplitude="equation",
    with_r=True,
) -> RefResult:
    """The continuous scheme: one variable-coefficient DOP853 solve per mode and IC, then quad."""
    s = np.asarray(s, float)
    t = np.asarray(t, float)
    if np.any(np.diff(s) < 0) or s[0] < 0:
        raise ValueError("s must be sorted and non-negative")
    sols = [_ModeSolution(rod, P, mode, amplitude) for mode in modes]

    def theta_at(x):
        th = np.zeros(len(t))
        for sol in sols:
            a1, a2 = sol.amplitudes(x)
            th = th + _theta_from_amplitudes(a1, a2, sol.w, t)[:, 0]
        return th

    theta = np.zeros((len(t), len(s)))
    kappa = np.zeros((len(t), len(s)))
    bs = []
    for sol in sols:
        a1, a2 = sol.amplitudes(s)
        theta += _theta_from_amplitudes(a1, a2, sol.w, t)
        y1, y2 = sol.derivs(s)
        bs.append((y1, y2))
        # kappa = d/ds [f(s) b''(s)] with the amplitude factor f(s) depending on rho(s).
        rho = rod.density(s)
        drho = 0.0 * s if rod.density_prime is None else rod.density_prime(s)
        f = _amplitude_factor(amplitude, sol.m, P, rho)
        df = (-f / rho if amplitude == "equation" else f / rho) * drho
        da1 = f * y1[3] + df * y1[2]
        da2 = f * y2[3] + df * y2[2]
        kappa += _theta_from_amplitudes(da1, da2, sol.w, t)
    r = _integrate_r(theta_at, s, t, base) if with_r else None
    return RefResult(s, t, theta, kappa, r, bs, [(x.cond1, x.cond2) for x in sols])


# --------------------------------------------------------------------------------------------------
# Prefix scheme
# --------------------------------------------------------------------------------------------------


def reference_prefix(
    rod: RefRod, P, modes: Sequence[RefMode], s, t, base=(0.0, 0.0), amplitude="equation",
    with_r=True, bvp_end="prefix",
) -> RefResult:
    """The prefix scheme: for each s_i, (B, B', I, rho) frozen at s_i, DOP853 on [0, s_i].

    theta(s_i) is the prefix's theta at its end; r(s_i) = base + int_0^{s_i} of that prefix's theta.
    kappa(s_i) is the prefix's own d theta / ds at its end (coefficients frozen).
    BVP conditions at "L" are imposed at the end of each prefix (`bvp_end="prefix"`) or at L with
    the frozen coefficients (`bvp_end="L"`).
    """
    s = np.asarray(s, float)
    t = np.asarray(t, float)
    T, N = len(t), len(s)
    theta = np.zeros((T, N))
    kappa = np.zeros((T, N))
    r = np.zeros((T, N, 2)) + np.asarray(base, float)[None, None, :]
    bs = [(np.zeros((4, N)), np.zeros((4, N))) for _ in modes]
    conds = [([], []) for _ in modes]
    for i, si in enumerate(s):
        sols = []
        for k, mode in enumerate(modes):
            w = mode.m * P
            rhs = _rhs_frozen(*rod.coefficients(si, w))
            rho = rod.density(si)
            f = _amplitude_factor(amplitude, mode.m, P, rho)
            if mode.bvp is not None:
                s_end = si if bvp_end == "prefix" else rod.length
                if s_end == 0.0:
                    raise ValueError("a BVP on an empty prefix is singular")
                g, c1 = bvp_initial_state(rhs, s_end, mode.bvp)
                d, c2 = bvp_initial_state(
                    rhs, s_end, mode.bvp_sin if mode.bvp_sin is not None else mode.bvp
                )
                conds[k][0].append(c1)
                conds[k][1].append(c2)
            else:
                g, d = np.asarray(mode.gamma, float), np.asarray(mode.delta, float)
            if si == 0.0:
                y1, y2 = g, d
                sols.append((None, None, f, w))
            else:
                sol1 = _dop853(rhs, si, g)
                sol2 = _dop853(rhs, si, d)
                y1, y2 = sol1.y[:, -1], sol2.y[:, -1]
                sols.append((sol1, sol2, f, w))
            bs[k][0][:, i] = y1
            bs[k][1][:, i] = y2
            theta[:, i] += _theta_from_amplitudes(
                np.array([f * y1[2]]), np.array([f * y2[2]]), w, t
            )[:, 0]
            kappa[:, i] += _theta_from_amplitudes(
                np.array([f * y1[3]]), np.array([f * y2[3]]), w, t
            )[:, 0]
        if with_r and si > 0.0:

            def integrand(x, sols=sols):
                th = np.zeros(T)
                for sol1, sol2, f, w in sols:
                    th = th + f * (sol1.sol(x)[2] * np.cos(w * t) + sol2.sol(x)[2] * np.sin(w * t))
                return np.concatenate([np.cos(th), np.sin(th)])

            val, _ = quad_vec(integrand, 0.0, si, epsabs=QUAD_TOL, epsrel=QUAD_TOL, limit=500)
            r[:, i, 0] += val[:T]
            r[:, i, 1] += val[T:]
    return RefResult(s, t, theta, kappa, r if with_r else None, bs, conds)


# --------------------------------------------------------------------------------------------------
# Closed-form uniform rod (theta exact; r by adaptive quadrature of the exact theta)
# --------------------------------------------------------------------------------------------------


def closed_form_uniform(
    length, radius, density, youngs_modulus, P, modes: Sequence[RefMode], s, t, base=(0.0, 0.0),
    amplitude="equation", with_r=True,
) -> RefResult:
    """The uniform rod from (3.33): b = sum of exp(+-alpha_+- s), coefficients from gamma/delta.

    BVP modes: the four conditions become a 4x4 linear system in the coefficients of (3.33).
    """
    s = np.asarray(s, float)
    t = np.asarray(t, float)
    inertia = np.pi * radius**4 / 4.0
    B = youngs_modulus * inertia
    parts = []
    conds = []
    for mode in modes:
        roots = uniform_roots(mode.m, P, density, B, inertia)
        f = _amplitude_factor(amplitude, mode.m, P, density)
        if mode.bvp is not None:
            ics = []
            cs = []
            for conditions in (mode.bvp, mode.bvp_sin if mode.bvp_sin is not None else mode.bvp):
                # rows: d^order/ds^order of exp(lambda_k s) at s = 0 or L, expressed on the
                # basis of unit initial conditions via the closed form itself.
                phi_L = np.stack(
                    [closed_form_derivs([length], roots, np.eye(4)[j])[:, 0] for j in range(4)],
                    axis=1,
                )
                rows = [np.eye(4)[o] if where == "0" else phi_L[o] for o, where, _ in conditions]
                mat = np.array(rows)
                ics.append(np.linalg.solve(mat, np.array([v for *_, v in conditions], float)))
                cs.append(np.linalg.cond(mat))
            g, d = ics
            conds.append(tuple(cs))
        else:
            g, d = mode.gamma, mode.delta
            conds.append((None, None))
        parts.append((roots, np.asarray(g, float), np.asarray(d, float), f, mode.m * P))

    def theta_at(x):
        th = np.zeros(len(t))
        for roots, g, d, f, w in parts:
            b2_1 = closed_form_derivs([x], roots, g)[2, 0]
            b2_2 = closed_form_derivs([x], roots, d)[2, 0]
            th = th + f * b2_1 * np.cos(w * t) + f * b2_2 * np.sin(w * t)
        return th

    theta = np.zeros((len(t), len(s)))
    kappa = np.zeros((len(t), len(s)))
    bs = []
    for roots, g, d, f, w in parts:
        y1 = closed_form_derivs(s, roots, g)
        y2 = closed_form_derivs(s, roots, d)
        bs.append((y1, y2))
        theta += _theta_from_amplitudes(f * y1[2], f * y2[2], w, t)
        kappa += _theta_from_amplitudes(f * y1[3], f * y2[3], w, t)
    r = _integrate_r(theta_at, s, t, base) if with_r else None
    return RefResult(s, t, theta, kappa, r, bs, conds)


def ode_residual(rod: RefRod, w, s, derivs, d4):
    """Residual of (4.4) in its written form, (B/(w^2 rho)) b'''' + (B'/(w^2 rho)) b''' + I b'' - b.

    `derivs` (4, N) = (b, b', b'', b'''), `d4` (N,) = b''''.
    """
    B, dB, rho, inertia = rod.B(s), rod.dB(s), rod.density(s), rod.inertia(s)
    w2 = w**2
    return B / (w2 * rho) * d4 + dB / (w2 * rho) * derivs[3] + inertia * derivs[2] - derivs[0]


# --------------------------------------------------------------------------------------------------
# Standard test scenes, as plain numbers (the tests build the jaxrod scenes from these)
# --------------------------------------------------------------------------------------------------
# Regime (NOTES item 5): sperm number L (m^2 P^2 rho / (E I))^(1/4) = 4.0 at the base, so R(s)
# matters; the ICs keep |theta| <= ~1 rad, so r is a genuinely non-linear function of theta.

L = 2.0
RHO = 1.5
E = 5.0
P = 1.3
M = 5.0
GAMMA = (-0.3, 5.0, -5.0, 0.3)
DELTA = (5.0, -2.0, 0.1, -0.5)
GAMMA3 = tuple(3.0 * g for g in GAMMA)  # uniform rod: max |theta| = 0.96 rad
DELTA3 = tuple(3.0 * d for d in DELTA)
# R(s) = exp(-0.1 s): max |theta| 0.92 (continuous), 1.76 (prefix); R(s) moves r by 0.24 L
TAPER = -0.1
N_POINTS = 41
N_FRAMES = 7
T_END = 5.0


def sperm_number(length, m, P, rho, B):
    return length * ((m * P) ** 2 * rho / B) ** 0.25
