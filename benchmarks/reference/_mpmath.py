"""High-precision cross-checks in mpmath (the self-check's yardsticks; slow, a few points only).

`mp_continuous_point`: the variable-coefficient ODE by mpmath's Taylor integrator `odefun`, r by
`mpmath.quad`. `mp_prefix_point`: one frozen prefix by an mpmath eigen-decomposition (an exact
exponential sum; no cancellation at 40 digits), r by `mpmath.quad`.
"""

from __future__ import annotations

import mpmath
import numpy as np

from ._spec import SceneSpec, coefficients


def _one_ivp_mode(spec):
    if len(spec.modes) != 1 or spec.modes[0].is_bvp:
        raise ValueError("the mpmath checks take one initial-value mode")


def mp_continuous_point(spec: SceneSpec, s_end, t_pts, amplitude="equation", dps=25):
    """theta(s_end, t) and r(s_end, t) by mpmath odefun (Taylor series) plus mpmath.quad."""
    _one_ivp_mode(spec)
    md = spec.modes[0]
    with mpmath.workdps(dps):
        w2 = mpmath.mpf(md.m * spec.P) ** 2

        def F(sv, y):
            inertia, B, dB, rho = coefficients(spec, sv, mpmath)
            return [
                y[1],
                y[2],
                y[3],
                w2 * rho / B * y[0] - w2 * rho * inertia / B * y[2] - dB / B * y[3],
            ]

        sol1 = mpmath.odefun(F, 0, list(map(mpmath.mpf, md.gamma)))
        sol2 = mpmath.odefun(F, 0, list(map(mpmath.mpf, md.delta)))

        def th(sv, tv):
            rho = spec.rho(sv, mpmath)
            amp = -1 / (w2 * rho) if amplitude == "equation" else -(spec.P**2) * rho / md.m**2
            wt = md.m * spec.P * tv
            return amp * (sol1(sv)[2] * mpmath.cos(wt) + sol2(sv)[2] * mpmath.sin(wt))

        theta, r = [], []
        for tv in t_pts:
            tv = mpmath.mpf(tv)
            theta.append(float(th(s_end, tv)))
            nodes = np.linspace(0, s_end, 9)
            X = sum(
                mpmath.quad(lambda u: mpmath.cos(th(u, tv)), [a, b])
                for a, b in zip(nodes[:-1], nodes[1:])
            )
            Y = sum(
                mpmath.quad(lambda u: mpmath.sin(th(u, tv)), [a, b])
                for a, b in zip(nodes[:-1], nodes[1:])
            )
            r.append([float(X) + spec.base[0], float(Y) + spec.base[1]])
    return np.array(theta), np.array(r)


def mp_prefix_point(spec: SceneSpec, s_i, t_pts, amplitude="equation", dps=40):
    """theta(s_i, t) and r(s_i, t) of the prefix scheme via an mpmath eigen-decomposition of A(s_i)
    (exact exponential sum; no cancellation at 40 digits) and mpmath.quad."""
    _one_ivp_mode(spec)
    md = spec.modes[0]
    with mpmath.workdps(dps):
        s_i = mpmath.mpf(s_i)
        inertia, B, dB, rho = coefficients(spec, s_i, mpmath)
        w2 = mpmath.mpf(md.m * spec.P) ** 2
        A = mpmath.matrix(4, 4)
        A[0, 1] = A[1, 2] = A[2, 3] = 1
        A[3, 0] = w2 * rho / B
        A[3, 2] = -w2 * rho * inertia / B
        A[3, 3] = -dB / B
        E, ER = mpmath.eig(A)
        Vinv = ER**-1
        cg = Vinv * mpmath.matrix(list(md.gamma))
        cd = Vinv * mpmath.matrix(list(md.delta))
        amp = -1 / (w2 * rho) if amplitude == "equation" else -(spec.P**2) * rho / md.m**2

        def bpp(u, c):
            return mpmath.re(sum(ER[2, q] * c[q] * mpmath.exp(E[q] * u) for q in range(4)))

        theta, r = [], []
        for tv in t_pts:
            wt = md.m * spec.P * mpmath.mpf(tv)
            cw, sw = mpmath.cos(wt), mpmath.sin(wt)

            def th(u):
                return amp * (bpp(u, cg) * cw + bpp(u, cd) * sw)

            theta.append(float(th(s_i)))
            nodes = [s_i * k / 8 for k in range(9)]
            X = mpmath.quad(lambda u: mpmath.cos(th(u)), nodes)
            Y = mpmath.quad(lambda u: mpmath.sin(th(u)), nodes)
            r.append([float(X) + spec.base[0], float(Y) + spec.base[1]])
    return np.array(theta), np.array(r)
