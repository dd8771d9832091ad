r"""An independent reference for natural frequencies, in NumPy/SciPy only (no jax, no jaxrod).

It shares nothing with the code under test but the model's equations: the mode ODE (4.4) with
$\rho$ pointwise, written as the pencil

$$B b'''' + B' b''' = \omega^2 \rho\,(b - I b''),\qquad I = \pi R^4/4,\ B = E I,\
  B' = E\pi R^3 R',$$

and the physical end conditions on $b$ (clamped: $b' = b'' = 0$; pinned: $b' = 0$,
$b''' - (\rho'/\rho) b'' = 0$; free: $b = 0$, $b''' - (\rho'/\rho) b'' = 0$; sliding:
$b'' = b = 0$).

Two ways to find the natural frequencies of a variable rod, to be cross-checked:

- `shooting`: scipy `solve_ivp` (DOP853, rtol 1e-12) from both ends, each end's two-dimensional
  space of solutions meeting its own conditions, matched at the midpoint: the $4\times4$ matching
  determinant vanishes at a natural frequency (integrating from both ends halves the exponential
  loss of precision of one-sided shooting); sign changes on a scan, then `brentq`.
- `collocation`: a Chebyshev collocation generalised eigenproblem $A b = \omega^2 M b$ on $N + 1$
  Chebyshev points, the two rows next to each end replaced by the end conditions (rows of $M$ zero
  there), solved by `scipy.linalg.eig`.

And closed forms for the uniform rod: the Euler-Bernoulli classics ($I \to 0$) and the clamped-free
rod with rotary inertia (`rayleigh_clamped_free`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

RTOL = 1e-12


@dataclasses.dataclass(frozen=True)
class RefRod:
    """A rod: R(s), R'(s), rho(s), rho'(s) as numpy functions, E and L."""

    length: float
    radius: Callable
    d_radius: Callable
    density: Callable
    d_density: Callable
    youngs_modulus: float

    def inertia(self, s):
        return np.pi * self.radius(s) ** 4 / 4

    def stiffness(self, s):
        return self.youngs_modulus * self.inertia(s)

    def d_stiffness(self, s):
        return self.youngs_modulus * np.pi * self.radius(s) ** 3 * self.d_radius(s)


def rod(
    length,
    radius,
    taper=0.0,
    wave=0.0,
    wavenumber=0.0,
    density=1.0,
    density_slope=0.0,
    youngs_modulus=1.0,
) -> RefRod:
    r"""$R = R_0 (1 + \text{taper}\,s)(1 + \text{wave}\,\sin ks)$, $\rho = \rho_0(1 + \sigma s)$."""

    def R(s):
        return radius * (1 + taper * s) * (1 + wave * np.sin(wavenumber * s))

    def dR(s):
        return radius * (
            taper * (1 + wave * np.sin(wavenumber * s))
            + (1 + taper * s) * wave * wavenumber * np.cos(wavenumber * s)
        )

    return RefRod(
        length=length,
        radius=R,
        d_radius=dR,
        density=lambda s: density * (1 + density_slope * s) + 0 * s,
        d_density=lambda s: density * density_slope + 0 * s,
        youngs_modulus=youngs_modulus,
    )


def _end_rows(rod: RefRod, kind: str, s: float) -> np.ndarray:
    """The two condition rows on (b, b', b'', b''') at s."""
    g = rod.d_density(s) / rod.density(s)
    moment = [0.0, 0.0, -g, 1.0]
    rows = {
        "clamped": [[0, 1, 0, 0], [0, 0, 1, 0]],
        "pinned": [[0, 1, 0, 0], moment],
        "free": [[1, 0, 0, 0], moment],
        "sliding": [[0, 0, 1, 0], [1, 0, 0, 0]],
    }[kind]
    return np.asarray(rows, dtype=float)


def _null(rows: np.ndarray) -> np.ndarray:
    """An orthonormal basis (4, 2) of the solutions of two condition rows."""
    _, _, vt = np.linalg.svd(rows)
    return vt[2:].T


def _field(rod: RefRod, omega: float):
    w2 = omega**2

    def f(s, y):
        B, dB, inertia, rho = rod.stiffness(s), rod.d_stiffness(s), rod.inertia(s), rod.density(s)
        y = y.reshape(4, -1)
        b4 = (w2 * rho * (y[0] - inertia * y[2]) - dB * y[3]) / B
        return np.stack([y[1], y[2], y[3], b4]).ravel()

    return f


def matching_determinant(rod: RefRod, omega: float, base: str, end: str) -> float:
    """det [U(L/2), V(L/2)] of the base and the end solution spaces, each column normalised."""
    L = rod.length
    f = _field(rod, omega)
    u0 = _null(_end_rows(rod, base, 0.0))
    v0 = _null(_end_rows(rod, end, L))
    kw = dict(method="DOP853", rtol=RTOL, atol=1e-15)
    u = solve_ivp(f, (0.0, L / 2), u0.ravel(), **kw).y[:, -1].reshape(4, 2)
    v = solve_ivp(f, (L, L / 2), v0.ravel(), **kw).y[:, -1].reshape(4, 2)
    scale = (
        np.sqrt(
            omega**2
            * np.max(rod.density(np.linspace(0, L, 9)))
            / np.min(rod.stiffness(np.linspace(0, L, 9)))
        )
        ** 0.5
    )
    d = scale ** np.arange(4.0)
    mat = np.concatenate([u, v], axis=1) / d[:, None]
    mat = mat / np.linalg.norm(mat, axis=0)
    return float(np.linalg.det(mat))


def shooting(rod: RefRod, n: int, base: str, end: str, omega_max: float, scan: int = 400):
    """The first `n` natural frequencies below `omega_max` by matched shooting and `brentq`."""
    grid = omega_max * np.linspace(0.02, 1.0, scan) ** 2  # uniform in sqrt(omega) ~ beta
    values = np.array([matching_determinant(rod, w, base, end) for w in grid])
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if np.sign(fa) != np.sign(fb):
            roots.append(
                brentq(
                    lambda w: matching_determinant(rod, w, base, end),
                    a,
                    b,
                    xtol=1e-15,
                    rtol=4 * np.finfo(float).eps,
                )
            )
        if len(roots) == n:
            break
    return np.asarray(roots)


def _cheb(N: int):
    """Trefethen's Chebyshev differentiation matrix and points x_j = cos(j pi / N)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(N + 1))
    D = D - np.diag(D.sum(axis=1))
    return D, x


def collocation(rod: RefRod, n: int, base: str, end: str, N: int = 64):
    r"""The first `n` natural frequencies from a Chebyshev collocation eigenproblem.

    (4.4) is split into two second-order equations with $c = b''$ (so only $D$ and $D^2$ appear,
    not the badly conditioned $D^4$): $b'' - c = 0$ and
    $B c'' + B' c' = \omega^2\rho\,(b - I c)$, a pencil $A u = \omega^2 M u$ in $u = (b, c)$. At
    each end the two rows of the two equations are replaced by its two conditions, written in
    $b, b', c, c'$ ($b''' - g b'' = c' - g c$); the rows of $M$ are zero there.
    """
    L = rod.length
    D, x = _cheb(N)
    s = (x + 1) * L / 2  # s[0] = L, s[N] = 0
    D1 = D * (2 / L)
    D2 = D1 @ D1
    m = N + 1
    eye, zero = np.eye(m), np.zeros((m, m))
    B, dB, inertia, rho = rod.stiffness(s), rod.d_stiffness(s), rod.inertia(s), rod.density(s)
    A = np.block([[D2, -eye], [zero, B[:, None] * D2 + dB[:, None] * D1]])
    M = np.block([[zero, zero], [rho[:, None] * eye, -(rho * inertia)[:, None] * eye]])

    def derivative(k, node):
        """The row giving b^(k) at `node`, in u = (b, c)."""
        row = np.zeros(2 * m)
        if k == 0:
            row[node] = 1.0
        elif k == 1:
            row[:m] = D1[node]
        elif k == 2:
            row[m + node] = 1.0
        else:
            row[m:] = D1[node]
        return row

    for node, kind in ((0, end), (N, base)):
        for block, cond in zip((node, m + node), _end_rows(rod, kind, s[node]), strict=True):
            A[block] = sum(cond[k] * derivative(k, node) for k in range(4))
            M[block] = 0.0
    lam = scipy.linalg.eig(A, M, right=False)
    lam = lam[np.isfinite(lam)]
    lam = lam[(np.abs(lam.imag) <= 1e-8 * np.abs(lam)) & (lam.real > 0)].real
    omega = np.sqrt(np.sort(lam))
    # rigid-body modes (omega = 0) come out as round-off; elastic ones are above ~3.5 of this scale
    scale = np.sqrt(np.mean(B / rho)) / L**2
    return omega[omega > 1e-2 * scale][:n]


def refined(rod: RefRod, n: int, base: str, end: str, width: float = 0.02):
    """The collocation frequencies refined by matched shooting: `brentq` in `(1 -+ width) w`."""
    guess = collocation(rod, n, base, end)
    roots = []
    for w in guess:
        f = lambda x: matching_determinant(rod, x, base, end)  # noqa: E731
        roots.append(
            brentq(f, w * (1 - width), w * (1 + width), xtol=1e-15, rtol=4 * np.finfo(float).eps)
        )
    return np.asarray(roots), guess


# --------------------------------------------------------------------------------------------------
# Closed forms for the uniform rod
# --------------------------------------------------------------------------------------------------


def euler_bernoulli(boundary: str, n: int) -> np.ndarray:
    r"""The classical $\beta_n L$ of a slender uniform beam (rigid-body modes excluded)."""
    eq = {
        "clamped-free": lambda x: np.cos(x) * np.cosh(x) + 1,
        "clamped-clamped": lambda x: np.cos(x) * np.cosh(x) - 1,
        "free-free": lambda x: np.cos(x) * np.cosh(x) - 1,
        "clamped-pinned": lambda x: np.tan(x) - np.tanh(x),
        "pinned-pinned": lambda x: np.sin(x),
    }[boundary]
    if boundary == "clamped-pinned":
        # the roots of tan x = tanh x lie in ((k + 1) pi, (k + 1.5) pi)
        return np.array(
            [brentq(eq, (k + 1) * np.pi + 1e-9, (k + 1.5) * np.pi - 1e-9) for k in range(n)]
        )
    roots, x = [], 0.5
    while len(roots) < n:
        a, b = x, x + 0.01
        if np.sign(eq(a)) != np.sign(eq(b)):
            roots.append(brentq(eq, a, b, xtol=1e-15))
        x = b
    return np.array(roots)


def _rayleigh_wavenumbers(omega, B, rho, inertia):
    r"""$\alpha$, $k$ of the uniform rod: $b = e^{\pm\alpha s}, e^{\pm iks}$ (3.33)."""
    c = omega**2 * rho / B
    root = np.sqrt(inertia**2 + 4 / c)
    return np.sqrt(2 / (inertia + root)), np.sqrt(c * (inertia + root) / 2)


def rayleigh_clamped_free_equation(omega, L, B, rho, inertia):
    r"""The frequency equation of the uniform clamped-free rod with rotary inertia.

    With $b = A_1\cosh\alpha s + A_2\sinh\alpha s + A_3\cos ks + A_4\sin ks$, the base conditions
    $b'(0) = b''(0) = 0$ give $A_2 = kD$, $A_4 = -\alpha D$, $A_1 = k^2 C$, $A_3 = \alpha^2 C$; the
    end conditions $b(L) = b'''(L) = 0$ are then
    $C(k^2\cosh + \alpha^2\cos) + D(k\sinh - \alpha\sin) = 0$ and
    $C(k\alpha^2\sinh + \alpha k^2\sin) + D(\alpha^2\cosh + k^2\cos) = 0$ (arguments $\alpha L$,
    $kL$), whose determinant is
    $2\alpha^2k^2 + (\alpha^4 + k^4)\cosh\alpha L\cos kL
    + \alpha k(\alpha^2 - k^2)\sinh\alpha L\sin kL$ (for $\alpha = k = \beta$:
    $2\beta^4(1 + \cosh\beta L\cos\beta L)$, the Euler-Bernoulli equation). Returned divided by
    $(\alpha^4 + k^4)\cosh\alpha L$ (same roots, no overflow).
    """
    a, k = _rayleigh_wavenumbers(omega, B, rho, inertia)
    ch = np.cosh(a * L)
    return (
        2 * a**2 * k**2 / ch
        + (a**4 + k**4) * np.cos(k * L)
        + a * k * (a**2 - k**2) * np.tanh(a * L) * np.sin(k * L)
    ) / (a**4 + k**4)


def rayleigh_clamped_free(n, L, B, rho, inertia, omega_max):
    """The first `n` roots of `rayleigh_clamped_free_equation` below `omega_max`."""
    grid = omega_max * np.linspace(1e-3, 1.0, 4000) ** 2
    f = [rayleigh_clamped_free_equation(w, L, B, rho, inertia) for w in grid]
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], f[:-1], f[1:], strict=True):
        if np.sign(fa) != np.sign(fb):
            roots.append(
                brentq(
                    rayleigh_clamped_free_equation,
                    a,
                    b,
                    args=(L, B, rho, inertia),
                    xtol=1e-16,
                    rtol=4 * np.finfo(float).eps,
                )
            )
        if len(roots) == n:
            break
    return np.asarray(roots)


def gauss_nodes(n: int, length: float) -> np.ndarray:
    """Gauss-Legendre nodes on [0, length]."""
    x, _ = np.polynomial.legendre.leggauss(n)
    return (x + 1) * length / 2


def gauss_weights(n: int, length: float) -> np.ndarray:
    """Gauss-Legendre weights on [0, length]."""
    _, w = np.polynomial.legendre.leggauss(n)
    return w * length / 2
