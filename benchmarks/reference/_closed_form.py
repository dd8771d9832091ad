r"""Closed forms: constant-coefficient mode ODEs as sums of exponentials, (3.33) for a uniform rod.

$b(s) = \sum_k c_k e^{\lambda_k s}$ over the roots of the characteristic polynomial
$\lambda^4 - c_3\lambda^3 - c_2\lambda^2 - c_0$; for a uniform rod these are $\pm\alpha_\pm$ of
(3.33), $\alpha_+$ real and $\alpha_-$ imaginary. `closed_form` (double precision; r by adaptive
quadrature of the exact theta, scipy `quad_vec` at 1e-13) serves the tests; `closed_form_theta_mp`
(mpmath, 30 digits) the self-check.
"""

from __future__ import annotations

import time

import mpmath
import numpy as np
from scipy.integrate import quad_vec

from ._result import Reference
from ._spec import SceneSpec, amp_factor, coefficients, ode_coefficients

QUAD_TOL = 1e-13


def alpha_pm(w, rho, B, inertia, xp=np):
    r"""The $\alpha_\pm$ of (3.33) for angular frequency w (numpy; mpmath numbers with xp=mpmath).

    $\lambda_\pm^2 = \frac{w^2\rho}{2B}(-I \pm \sqrt{I^2 + 4B/(w^2\rho)})$,
    $\alpha_\pm = \sqrt{\lambda_\pm^2}$.

    Returns:
        Complex numbers: $\alpha_+$ real, $\alpha_-$ purely imaginary.
    """
    w2 = w**2
    disc = xp.sqrt(inertia**2 + 4 * B / (w2 * rho))
    lam2_p = w2 * rho / (2 * B) * (-inertia + disc)
    lam2_m = w2 * rho / (2 * B) * (-inertia - disc)
    if xp is np:
        return np.sqrt(complex(lam2_p)), np.sqrt(complex(lam2_m))
    return xp.sqrt(xp.mpc(lam2_p)), xp.sqrt(xp.mpc(lam2_m))


def uniform_roots(w, rho, B, inertia):
    """The four roots +-alpha_+, +-alpha_- of (3.33)."""
    ap, am = alpha_pm(w, rho, B, inertia)
    return np.array([ap, am, -ap, -am])


def characteristic_roots(c0, c2, c3):
    """Roots of lambda^4 - c3 lambda^3 - c2 lambda^2 - c0 = 0 (b'''' = c0 b + c2 b'' + c3 b''')."""
    return np.roots([1.0, -c3, -c2, 0.0, -c0])


def frozen_roots(spec: SceneSpec, s, w):
    """The characteristic roots of the ODE with its coefficients frozen at s."""
    return characteristic_roots(*ode_coefficients(spec, np.float64(s), w))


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


def _uniform_coefficients(spec: SceneSpec):
    """I, B, rho of a rod whose coefficients are constant (else ValueError)."""
    probe = np.linspace(0.0, spec.length, 7)
    inertia, B, dB, rho = (np.broadcast_to(x, probe.shape) for x in coefficients(spec, probe))
    for name, x in (("I", inertia), ("B", B), ("rho", rho)):
        if np.max(np.abs(x - x[0])) > 1e-14 * abs(x[0]):
            raise ValueError(f"the closed form needs a uniform rod: {name} varies along s")
    if np.max(np.abs(dB)) > 1e-14 * abs(B[0]):
        raise ValueError("the closed form needs a uniform rod: B' is not zero")
    return float(inertia[0]), float(B[0]), float(rho[0])


def _integrate_r(theta_fn, s, t, base):
    """r (T, N, 2) = base + int_0^{s_i} (cos, sin)(theta_fn(s', t)) ds' by `quad_vec` per interval,
    and the accumulated error estimate (N,)."""
    s = np.asarray(s, float)
    T = len(t)

    def integrand(x):
        th = theta_fn(x)
        return np.concatenate([np.cos(th), np.sin(th)])

    pieces, errs = [], []
    lo = 0.0
    for hi in s:
        if hi == lo:
            val, e = np.zeros(2 * T), 0.0
        else:
            val, e = quad_vec(integrand, lo, hi, epsabs=QUAD_TOL, epsrel=QUAD_TOL, limit=500)
        pieces.append(val)
        errs.append(e)
        lo = hi
    cum = np.cumsum(np.array(pieces), axis=0)  # (N, 2T)
    r = np.stack([cum[:, :T].T, cum[:, T:].T], axis=-1)  # (T, N, 2)
    return r + np.asarray(base, float)[None, None, :], np.cumsum(errs)


def closed_form(spec: SceneSpec, s=None, t=None, *, amplitude="equation") -> Reference:
    """A uniform rod by (3.33): b = sum of exp(+-alpha_+- s), coefficients from gamma/delta.

    BVP modes: the four conditions become a 4x4 linear system on the basis of unit initial
    conditions, itself from the closed form. Both schemes coincide on a uniform rod (a frozen
    prefix is the rod itself), so this is the exact answer of either. r by adaptive quadrature of
    the exact theta (`quad_vec`, 1e-13).

    Raises:
        ValueError: if the rod's coefficients vary along s.
    """
    t0 = time.perf_counter()
    s = spec.s_default() if s is None else np.asarray(s, dtype=float)
    t = spec.t_default() if t is None else np.asarray(t, dtype=float)
    if s[0] < 0 or np.any(np.diff(s) < 0):
        raise ValueError("`s` must be sorted and non-negative")
    inertia, B, rho = _uniform_coefficients(spec)
    nm = len(spec.modes)
    bvp_cond = np.full((nm, 2, len(s)), np.nan)
    parts = []
    for k, mode in enumerate(spec.modes):
        w = mode.m * spec.P
        roots = uniform_roots(w, rho, B, inertia)
        f = amp_factor(amplitude, mode.m, spec.P, rho)
        if mode.is_bvp:
            # the state at L on the basis of the unit initial conditions, from the closed form
            phi_L = np.stack(
                [closed_form_derivs([spec.length], roots, np.eye(4)[j])[:, 0] for j in range(4)],
                axis=1,
            )
            ics = []
            for c, conditions in enumerate(mode.conditions()):
                rows = [np.eye(4)[o] if where == "0" else phi_L[o] for o, where, _ in conditions]
                mat = np.array(rows)
                ics.append(np.linalg.solve(mat, np.array([v for *_, v in conditions], float)))
                bvp_cond[k, c] = np.linalg.cond(mat)
            g, d = ics
        else:
            g, d = mode.gamma, mode.delta
        parts.append((roots, np.asarray(g, float), np.asarray(d, float), f, w))

    def theta_at(x):
        th = np.zeros(len(t))
        for roots, g, d, f, w in parts:
            b2_1 = closed_form_derivs([x], roots, g)[2, 0]
            b2_2 = closed_form_derivs([x], roots, d)[2, 0]
            th = th + f * b2_1 * np.cos(w * t) + f * b2_2 * np.sin(w * t)
        return th

    theta = np.zeros((len(t), len(s)))
    kappa = np.zeros((len(t), len(s)))
    b = np.zeros((nm, 2, 4, len(s)))
    for k, (roots, g, d, f, w) in enumerate(parts):
        b[k, 0] = closed_form_derivs(s, roots, g)
        b[k, 1] = closed_form_derivs(s, roots, d)
        cw, sw = np.cos(w * t)[:, None], np.sin(w * t)[:, None]
        theta += f * (b[k, 0, 2] * cw + b[k, 1, 2] * sw)
        kappa += f * (b[k, 0, 3] * cw + b[k, 1, 3] * sw)
    r, err = _integrate_r(theta_at, s, t, spec.base)
    return Reference(
        "closed_form",
        s,
        t,
        r,
        theta,
        err,
        seconds=time.perf_counter() - t0,
        kappa=kappa,
        b=b,
        bvp_cond=bvp_cond,
    )


def closed_form_theta_mp(spec: SceneSpec, s_pts, t_pts, amplitude="equation", dps=30):
    """theta from (3.33) in mpmath: b = sum_j c_j exp(mu_j s), mu = (+a+, +a-, -a+, -a-)."""
    if any(md.is_bvp for md in spec.modes):
        raise ValueError("closed_form_theta_mp takes initial-value modes only")
    with mpmath.workdps(dps):
        out = np.zeros((len(t_pts), len(s_pts)))
        R = mpmath.mpf(spec.radius(0.0))
        inertia = mpmath.pi * R**4 / 4
        B = spec.youngs_modulus * inertia
        rho = mpmath.mpf(spec.rho(0.0))
        for md in spec.modes:
            ap, am = alpha_pm(mpmath.mpf(md.m * spec.P), rho, B, inertia, xp=mpmath)
            mus = [ap, am, -ap, -am]
            V = mpmath.matrix([[mu**k for mu in mus] for k in range(4)])
            amp = amp_factor(amplitude, md.m, spec.P, float(rho))
            for g_or_d, trig in ((md.gamma, np.cos), (md.delta, np.sin)):
                c = mpmath.lu_solve(V, mpmath.matrix(list(g_or_d)))
                for j, sv in enumerate(s_pts):
                    bpp = sum(c[q] * mus[q] ** 2 * mpmath.exp(mus[q] * sv) for q in range(4))
                    out[:, j] += (
                        amp * float(mpmath.re(bpp)) * trig(md.m * spec.P * np.asarray(t_pts))
                    )
    return out
