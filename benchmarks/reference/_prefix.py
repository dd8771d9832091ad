r"""The prefix scheme (seed Appendix A.1's reading), by exact matrix exponentials.

Output point $s_i$ uses the coefficients frozen at $s_i$: the constant-coefficient ODE
$y' = A_i y$ on $[0, s_i]$ is solved exactly, $y(u) = e^{A_i u} y_0$, with
$e^{A_i (a_p + h x_j)} = e^{A_i a_p} e^{A_i h x_j}$ on Gauss-Legendre panels (no stepping, so no
error accumulates), and $r(s_i) = r_0 + \int_0^{s_i} (\cos, \sin)\,\theta_i$ by composite
Gauss-Legendre with panel doubling until two successive sums agree (adaptive quadrature with a
global error test). BVP modes: "L" is the end of each prefix (the seed's A.2 `solve_bvp` runs on
the same mesh $[0, s_i]$) unless `bvp_end="rod"`; the 4x4 system is solved in mpmath where it is
ill-conditioned.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg

from . import _bvp
from ._expm import expm_batch
from ._result import EPS, THETA_RESOLVABLE, Reference, ReferenceFailed, failed
from ._spec import SceneSpec, amp_factor, coefficients, companion

GL_ORDER = 20
_GLX, _GLW = np.polynomial.legendre.leggauss(GL_ORDER)
GLX = 0.5 * (_GLX + 1.0)  # nodes on [0, 1]
GLW = 0.5 * _GLW


def _prefix_panels(mode_data, si, n, t_cs):
    """theta on n GL panels of [0, si]; returns (X, Y) sums (T,), max|theta|, rounding bound."""
    h = si / n
    a = h * np.arange(n)
    theta = 0.0
    dtheta = 0.0
    for (A, amp, Y0), (cw, sw) in zip(mode_data, t_cs):
        EF = expm_batch(A[None] * np.concatenate([a, h * GLX])[:, None, None])
        Ep, Fj = EF[:n], EF[n:]  # (n, 4, 4), (g, 4, 4)
        V = Fj @ Y0  # (g, 4, 2)
        rows = Ep[:, 2, :]  # (n, 4)
        bpp = np.einsum("pk,jkc->pjc", rows, V)  # (n, g, 2)
        # rounding: |rows||V| (cancellation in the product), expm accuracy ~ 1e2 eps normwise
        mag = np.einsum("pk,jkl,lc->pjc", np.abs(rows), np.abs(Fj), np.abs(Y0))
        theta = theta + amp * (bpp[..., 0, None] * cw + bpp[..., 1, None] * sw)
        dtheta = dtheta + abs(amp) * 100 * EPS * mag.max()
    if not np.all(np.isfinite(theta)):
        raise ReferenceFailed("non-finite theta (overflow of expm)")
    mth = float(np.max(np.abs(theta)))
    if mth > THETA_RESOLVABLE:
        raise ReferenceFailed(f"|theta| = {mth:.3g} rad is beyond what the reference resolves")
    X = h * np.einsum("j,pjt->t", GLW, np.cos(theta))
    Y = h * np.einsum("j,pjt->t", GLW, np.sin(theta))
    # largest change of theta within one panel (over frames): decides the panel count
    var = float(np.max(np.ptp(theta, axis=1)))
    return np.stack([X, Y], -1), mth, dtheta, var


def prefix_reference(
    spec: SceneSpec,
    s=None,
    t=None,
    *,
    amplitude="equation",
    tol=1e-14,
    max_panels=1024,
    bvp_end="prefix",
) -> Reference:
    """Prefix scheme: exact matrix exponentials per prefix plus panel-doubling Gauss-Legendre.

    Args:
        spec: the scene.
        s, t: output points (sorted, >= 0) and frame times (default: the spec's grids).
        amplitude: "equation" or "appendix".
        tol: the quadrature's convergence test (|change of r| <= tol max(s_i, 1)).
        max_panels: panel budget per prefix; r is NaN (and `ok` false) where it is exceeded.
        bvp_end: "prefix" ("L" = s_i) or "rod" ("L" = L, coefficients still frozen at s_i).

    Returns:
        A `Reference` (theta, kappa and b exact wherever finite, even where r is unresolved).
    """
    t0 = time.perf_counter()
    s = spec.s_default() if s is None else np.asarray(s, dtype=float)
    t = spec.t_default() if t is None else np.asarray(t, dtype=float)
    if bvp_end not in ("prefix", "rod"):
        raise ValueError(f"`bvp_end` must be 'prefix' or 'rod', got {bvp_end!r}")
    T, N, nm = len(t), len(s), len(spec.modes)
    r = np.zeros((T, N, 2))
    theta = np.zeros((T, N))
    kappa = np.zeros((T, N))
    b = np.zeros((nm, 2, 4, N))
    bvp_cond = np.full((nm, 2, N), np.nan)
    err = np.zeros(N)
    t_cs = [(np.cos(md.m * spec.P * t), np.sin(md.m * spec.P * t)) for md in spec.modes]
    max_cond = 0.0
    panels_used = 0
    unresolved = []
    try:
        for i, si in enumerate(s):
            inertia, B, dB, rho = coefficients(spec, np.float64(si))
            mode_data = []
            for k, md in enumerate(spec.modes):
                w = md.m * spec.P
                A = companion(w, inertia, B, dB, rho)
                amp = amp_factor(amplitude, md.m, spec.P, rho)
                if md.is_bvp:
                    if si == 0.0 and bvp_end == "prefix":
                        Y0 = np.full((4, 2), np.nan)
                    else:
                        Y0, cond, bvp_cond[k, :, i] = _bvp.solve_frozen(
                            A, si if bvp_end == "prefix" else spec.length, md
                        )
                        max_cond = max(max_cond, cond)
                else:
                    Y0 = np.array([md.gamma, md.delta], dtype=float).T
                mode_data.append((A, amp, Y0))
            # theta, kappa, b at s_i exactly
            th = ka = 0.0
            for k, ((A, amp, Y0), (cw, sw)) in enumerate(zip(mode_data, t_cs)):
                yb = scipy.linalg.expm(A * si) @ Y0
                b[k, :, :, i] = yb.T
                th = th + amp * (yb[2, 0] * cw + yb[2, 1] * sw)
                ka = ka + amp * (yb[3, 0] * cw + yb[3, 1] * sw)
            theta[:, i] = th
            kappa[:, i] = ka
            if si == 0.0:
                r[:, i] = spec.base
                continue
            if np.any(~np.isfinite(th)):
                unresolved.append((si, "non-finite theta (overflow)"))
                r[:, i] = np.nan
                err[i] = np.inf
                continue
            n = max(1, math.ceil(si / 0.25))
            try:
                Q1, _, _, var = _prefix_panels(mode_data, si, n, t_cs)
                if var > 1.0:  # resolve theta first: at most ~1 rad of turning per panel
                    n *= 2 ** math.ceil(math.log2(var * 1.5))
                    if n > max_panels:
                        raise ReferenceFailed(
                            f"theta turns {var:.3g} rad per panel: needs > {max_panels} panels"
                        )
                    Q1, _, _, var = _prefix_panels(mode_data, si, n, t_cs)
            except ReferenceFailed as e:
                # theta at s_i is still exact; r(s_i) cannot be resolved by this reference
                unresolved.append((si, str(e)))
                r[:, i] = np.nan
                err[i] = np.inf
                continue
            while True:
                Q2, mth, dth, _ = _prefix_panels(mode_data, si, 2 * n, t_cs)
                diff = float(np.max(np.abs(Q2 - Q1)))
                # converged, or at the rounding floor of a sum over 2 n g nodes
                floor = 4 * EPS * si * math.sqrt(2 * n * GL_ORDER) + si * dth
                if diff <= max(tol * max(si, 1.0), floor):
                    break
                n *= 2
                if n > max_panels:
                    unresolved.append(
                        (si, f"quadrature not converged with {n} panels (diff {diff:.2e})")
                    )
                    break
                Q1 = Q2
            if n > max_panels:
                r[:, i] = np.nan
                err[i] = np.inf
                continue
            panels_used = max(panels_used, 2 * n)
            r[:, i] = np.asarray(spec.base) + Q2
            # the last difference bounds Q1's error; Q2 is far better, but stay conservative
            err[i] = diff + si * dth
    except (ReferenceFailed, FloatingPointError, OverflowError, ZeroDivisionError) as e:
        out = failed("prefix", s, t, str(e))
        out.theta = theta
        return out
    reason = ""
    if unresolved:
        reason = (
            f"r unresolved at {len(unresolved)} of {N} points (first s = {unresolved[0][0]:.4g}:"
            f" {unresolved[0][1]}); theta exact everywhere"
        )
    return Reference(
        "prefix",
        s,
        t,
        r,
        theta,
        err,
        not unresolved,
        reason,
        dict(
            max_panels=panels_used, bvp_cond=max_cond, unresolved=len(unresolved), theta_exact=True
        ),
        time.perf_counter() - t0,
        kappa=kappa,
        b=b,
        bvp_cond=bvp_cond,
    )
