"""Independent high-precision reference solutions of the jaxrod model (numpy / scipy / mpmath only).

Never imports jaxrod. Two spatial schemes (see ``scenes.py`` for the model):

* ``prefix`` (seed Appendix A.1): output point s_i uses the coefficients frozen at s_i; the
  constant-coefficient ODE y' = A_i y on [0, s_i] is solved exactly, y(u) = expm(A_i u) y0, with
  expm(A_i (a_p + h x_j)) = expm(A_i a_p) expm(A_i h x_j) on Gauss-Legendre panels (no stepping, so
  no
  error accumulates), and r(s_i) = r0 + int_0^{s_i} (cos, sin)(theta_i) by composite Gauss-Legendre
  with panel doubling until two successive sums agree (adaptive quadrature with a global error
  test).
  BVP modes: the 4x4 system for y0 is solved in mpmath (30 digits, expm in mpmath), "L" meaning the
  end
  of each prefix (the seed's A.2 solve_bvp runs on the same mesh [0, s_i]) unless ``bvp_end="rod"``.
* ``continuous`` (eq. 4.4 as written): one DOP853 integration from 0 to L (scipy solve_ivp, rtol
1e-13)
  of the augmented system (b1, b2 for every mode; X_j, Y_j with X_j' = cos theta(s, t_j),
  Y_j' = sin theta(s, t_j) for every frame), stopped exactly at each output point (piecewise), so
  the quadrature is adaptive through the step-size control. BVP modes: a first pass integrates the
  fundamental matrix to L and solves for y0.

Each result carries an error estimate (``err_est``, in units of length, per output point) that
includes rounding amplified by the growth of the fundamental matrix, and ``ok``/``reason`` where
the reference itself cannot converge (overflow, a theta too large to resolve, a budget exceeded).

Cross-checks: ``python benchmarks/reference.py --selfcheck`` compares the two schemes on a uniform
rod (where they coincide) and both against the closed form (3.33) in mpmath, the continuous scheme
against mpmath's Taylor integrator ``odefun``, and the prefix scheme against an mpmath
eigen-decomposition with ``mpmath.quad``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
import warnings

import mpmath
import numpy as np
import scipy.integrate
import scipy.linalg
from scenes import SceneSpec, coefficients

EPS = np.finfo(np.float64).eps
GL_ORDER = 20
_GLX, _GLW = np.polynomial.legendre.leggauss(GL_ORDER)
GLX = 0.5 * (_GLX + 1.0)  # nodes on [0, 1]
GLW = 0.5 * _GLW
REFERENCE_VERSION = "5"  # bump when the numerics below change (invalidates benchmarks/_cache)
THETA_RESOLVABLE = 1e3  # |theta| above this (rad) cannot be resolved by the reference in double


class ReferenceFailed(RuntimeError):
    pass


@dataclasses.dataclass
class Reference:
    scheme: str
    s: np.ndarray  # (N,)
    t: np.ndarray  # (T,)
    r: np.ndarray  # (T, N, 2)
    theta: np.ndarray  # (T, N)
    err_est: np.ndarray  # (N,) estimated max over frames of |r - r_exact| (length units)
    ok: bool = True
    reason: str = ""
    info: dict = dataclasses.field(default_factory=dict)
    seconds: float = 0.0

    @property
    def tip(self):
        return self.r[:, -1, :]


def failed(scheme, s, t, reason, **info) -> Reference:
    nan = np.full((len(t), len(s)), np.nan)
    return Reference(
        scheme, s, t, np.stack([nan, nan], -1), nan, np.full(len(s), np.inf), False, reason, info
    )


_PADE13 = np.array(
    [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ]
)
_THETA13 = 5.371920351148152


def expm_batch(M):
    """exp(M) for a batch (..., n, n): Higham's (2005) scaling and squaring with the [13/13] Pade
    approximant, the scaling chosen per matrix (the algorithm of scipy.linalg.expm for large norms,
    vectorised over the batch; checked against scipy and mpmath in --selfcheck)."""
    M = np.asarray(M, dtype=float)
    shape = M.shape
    M = M.reshape((-1,) + shape[-2:])
    norm = np.abs(M).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        sq = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13))).astype(int)
    A = M / (2.0**sq)[:, None, None]
    b = _PADE13
    eye = np.broadcast_to(np.eye(shape[-1]), A.shape)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (
        A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye
    )
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for k in range(int(sq.max(initial=0))):
        R = np.where((k < sq)[:, None, None], R @ R, R)
    return R.reshape(shape)


def companion(w, inertia, B, dB, rho):
    """A(s) with y = (b, b', b'', b'''), y' = A y (eq. 4.4 divided by B / (w^2 rho))."""
    A = np.zeros(np.shape(B) + (4, 4))
    A[..., 0, 1] = A[..., 1, 2] = A[..., 2, 3] = 1.0
    A[..., 3, 0] = w**2 * rho / B
    A[..., 3, 2] = -(w**2) * rho * inertia / B
    A[..., 3, 3] = -dB / B
    return A


def amp_factor(amplitude, m, P, rho):
    if amplitude == "equation":
        return -1.0 / ((m * P) ** 2 * rho)
    if amplitude == "appendix":
        return -(P**2) * rho / m**2
    raise ValueError(f"`amplitude` must be 'equation' or 'appendix', got {amplitude!r}")


def _bvp_rows(conds, end_matrix):
    """4x4 matrix M and values v with M y0 = v for conditions (order, '0'|'L', value)."""
    if len(conds) != 4:
        raise ValueError(f"`bvp` needs four conditions, got {len(conds)}")
    rows, vals = [], []
    for order, where, value in conds:
        if where in ("0", 0):
            rows.append([1.0 if k == order else 0.0 for k in range(4)])
        elif where in ("L", "l"):
            rows.append([end_matrix[order, k] for k in range(4)])
        else:
            raise ValueError(f"BVP position must be '0' or 'L', got {where!r}")
        vals.append(value)
    return rows, vals


def _solve_bvp_mp(A, s_end, mode, dps=30):
    """y0 for b1 and b2 (4, 2) of a constant-coefficient BVP and cond_1(M): in double precision
    when the 4x4 system is well conditioned componentwise (Skeel cond || |M^-1| |M| || < 1e4, so
    y0 is good to ~1e-12 relative), else in mpmath (expm and solve at `dps` digits)."""
    Phi = scipy.linalg.expm(A * s_end)
    if np.all(np.isfinite(Phi)):
        out, conds = [], []
        for cset in (mode.bvp, mode.bvp_sin or mode.bvp):
            rows, vals = _bvp_rows(cset, Phi)
            M = np.array(rows)
            conds.append(np.linalg.cond(M, 1))
            try:
                Mi = np.linalg.inv(M)
                skeel = np.max(np.sum(np.abs(Mi) @ np.abs(M), axis=1))
            except np.linalg.LinAlgError:
                skeel = np.inf
            out.append(Mi @ np.array(vals, dtype=float) if skeel < 1e4 else None)
        if all(o is not None for o in out):
            return np.array(out).T, max(conds)
    with mpmath.workdps(dps):
        Phi = mpmath.expm(mpmath.matrix(A.tolist()) * s_end)
        out, conds = [], []
        for cset in (mode.bvp, mode.bvp_sin or mode.bvp):
            rows, vals = _bvp_rows(cset, Phi)
            M = mpmath.matrix(rows)
            y0 = mpmath.lu_solve(M, mpmath.matrix(vals))
            out.append([float(y0[k]) for k in range(4)])
            conds.append(float(mpmath.mnorm(M, 1) * mpmath.mnorm(M**-1, 1)))
    return np.array(out).T, max(conds)


# ------------------------------------------------------------------------------------------------
# prefix scheme
# ------------------------------------------------------------------------------------------------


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
    """Prefix scheme: exact matrix exponentials per prefix plus panel-doubling Gauss-Legendre."""
    t0 = time.perf_counter()
    s = spec.s_default() if s is None else np.asarray(s, dtype=float)
    t = spec.t_default() if t is None else np.asarray(t, dtype=float)
    T, N = len(t), len(s)
    r = np.zeros((T, N, 2))
    theta = np.zeros((T, N))
    err = np.zeros(N)
    t_cs = [(np.cos(md.m * spec.P * t), np.sin(md.m * spec.P * t)) for md in spec.modes]
    max_cond = 0.0
    panels_used = 0
    unresolved = []
    try:
        for i, si in enumerate(s):
            inertia, B, dB, rho = coefficients(spec, np.float64(si))
            mode_data = []
            for md in spec.modes:
                w = md.m * spec.P
                A = companion(w, inertia, B, dB, rho)
                amp = amp_factor(amplitude, md.m, spec.P, rho)
                if md.is_bvp:
                    if si == 0.0 and bvp_end == "prefix":
                        Y0 = np.full((4, 2), np.nan)
                    else:
                        Y0, cond = _solve_bvp_mp(A, si if bvp_end == "prefix" else spec.length, md)
                        max_cond = max(max_cond, cond)
                else:
                    Y0 = np.array([md.gamma, md.delta], dtype=float).T
                mode_data.append((A, amp, Y0))
            # theta at s_i exactly
            th = 0.0
            for (A, amp, Y0), (cw, sw) in zip(mode_data, t_cs):
                yb = scipy.linalg.expm(A * si) @ Y0
                th = th + amp * (yb[2, 0] * cw + yb[2, 1] * sw)
            theta[:, i] = th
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
    )


# ------------------------------------------------------------------------------------------------
# continuous scheme
# ------------------------------------------------------------------------------------------------


def _A_of_s(spec, s):
    inertia, B, dB, rho = coefficients(spec, s)
    return inertia, B, dB, rho


class _Budget(Exception):
    pass


def _fundamental_to(spec, w, L, rtol):
    """Phi(L) for the mode with angular frequency w (DOP853 on the 16 entries)."""

    def rhs(s, y):
        A = companion(w, *_A_of_s(spec, s))
        return (A @ y.reshape(4, 4)).ravel()

    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, L), np.eye(4).ravel(), method="DOP853", rtol=rtol, atol=1e-15
    )
    if not sol.success:
        raise ReferenceFailed(f"fundamental matrix: {sol.message}")
    return sol.y[:, -1].reshape(4, 4)


def continuous_reference(
    spec: SceneSpec,
    s=None,
    t=None,
    *,
    amplitude="equation",
    rtol=1e-13,
    max_rhs=150_000,
    estimate=True,
) -> Reference:
    """Continuous scheme: one DOP853 pass from 0 to L of (b-states, r-quadrature states).

    With ``estimate=True`` a second pass at rtol * 1e3 gives the error estimate (conservative: it
    measures the coarser run's error)."""
    t0 = time.perf_counter()
    s = spec.s_default() if s is None else np.asarray(s, dtype=float)
    t = spec.t_default() if t is None else np.asarray(t, dtype=float)
    if s[0] != 0.0 or np.any(np.diff(s) <= 0):
        raise ValueError("`s` must start at 0 and increase")
    # cheap pre-pass (b-states only): a theta beyond what the quadrature can resolve fails fast
    try:
        theta_pre, turning = _continuous_theta_only(spec, s, t, amplitude, rtol, with_turning=True)
    except (
        ReferenceFailed,
        FloatingPointError,
        OverflowError,
        ValueError,
        np.linalg.LinAlgError,
    ) as e:
        # b itself cannot be integrated (overflow, a step size below the spacing of doubles)
        return failed("continuous", s, t, f"b-states alone fail: {e}")
    too_big = not np.all(np.abs(theta_pre) <= THETA_RESOLVABLE)
    stiff = _LAST_PRE_NFEV[0] > max_rhs / 4
    if too_big or turning > 10 * THETA_RESOLVABLE or stiff:
        out = failed(
            "continuous",
            s,
            t,
            f"|theta| up to {np.nanmax(np.abs(theta_pre)):.3g} rad, total turning"
            f" {turning:.3g} rad, {_LAST_PRE_NFEV[0]} right-hand sides for b alone: beyond what"
            " the reference resolves",
        )
        out.theta = theta_pre
        out.info["theta_exact"] = True
        return out
    try:
        out = _continuous_pass(spec, s, t, amplitude, rtol, max_rhs)
        if estimate:
            out2 = _continuous_pass(spec, s, t, amplitude, rtol * 1e3, max_rhs)
            diff = np.max(np.abs(out["r"] - out2["r"]), axis=(0, 2))
            out["err"] = np.maximum(out["err"], diff)
    except ReferenceFailed as e:
        out = failed("continuous", s, t, str(e))
        try:
            out.theta = _continuous_theta_only(spec, s, t, amplitude, rtol)
            out.info["theta_exact"] = True
        except Exception:  # noqa: BLE001 -- theta itself overflows: leave NaN
            pass
        return out
    return Reference(
        "continuous",
        s,
        t,
        out["r"],
        out["theta"],
        out["err"],
        True,
        "",
        out["info"],
        time.perf_counter() - t0,
    )


_LAST_PRE_NFEV = [0]


def _continuous_theta_only(spec, s, t, amplitude, rtol, with_turning=False):
    """theta(s_i, t) alone (no quadrature): the b-states integrated with DOP853 to each s_i; with
    ``with_turning`` also the total turning int_0^L max_t |d theta/ds| ds (rad)."""
    sc = spec.with_(points=len(s) - 1)
    nm = len(spec.modes)
    ws = [md.m * spec.P for md in spec.modes]
    Y0s = []
    for k, md in enumerate(spec.modes):
        if md.is_bvp:
            Phi_L = _fundamental_to(spec, ws[k], float(s[-1]), rtol)
            y0 = [
                np.linalg.solve(np.array(_bvp_rows(c, Phi_L)[0]), np.array(_bvp_rows(c, Phi_L)[1]))
                for c in (md.bvp, md.bvp_sin or md.bvp)
            ]
            Y0s.append(np.array(y0).T)
        else:
            Y0s.append(np.array([md.gamma, md.delta], dtype=float).T)
    Y0s = np.array(Y0s)

    def rhs(sv, y):
        inertia, B, dB, rho = _A_of_s(sc, sv)
        Yb = y.reshape(nm, 4, 2)
        return np.stack([companion(ws[k], inertia, B, dB, rho) @ Yb[k] for k in range(nm)]).ravel()

    sol = scipy.integrate.solve_ivp(
        rhs,
        (0.0, float(s[-1])),
        Y0s.ravel(),
        method="DOP853",
        rtol=rtol,
        atol=1e-15,
        t_eval=s,
        dense_output=with_turning,
    )
    if not sol.success:
        raise ReferenceFailed(sol.message)
    _LAST_PRE_NFEV[0] = sol.nfev

    def theta_kappa(points, ys):
        th = np.zeros((len(t), len(points)))
        ka = np.zeros((len(t), len(points)))
        for i, sv in enumerate(points):
            Yb = ys[:, i].reshape(nm, 4, 2)
            rho = spec.rho(sv)
            for k, md in enumerate(spec.modes):
                amp = amp_factor(amplitude, md.m, spec.P, rho)
                cw, sw = np.cos(ws[k] * t), np.sin(ws[k] * t)
                th[:, i] += amp * (Yb[k, 2, 0] * cw + Yb[k, 2, 1] * sw)
                ka[:, i] += amp * (Yb[k, 3, 0] * cw + Yb[k, 3, 1] * sw)
        return th, ka

    theta, _ = theta_kappa(s, sol.y)
    if not with_turning:
        return theta
    # total turning int max_t |theta_s| ds on a fine grid (rho' neglected: an estimate of the work)
    fine = np.linspace(0.0, float(s[-1]), 16 * len(s))
    _, ka = theta_kappa(fine, sol.sol(fine))
    turning = float(np.trapezoid(np.max(np.abs(ka), axis=0), fine))
    return theta, turning


def _continuous_pass(spec, s, t, amplitude, rtol, max_rhs):
    T, N = len(t), len(s)
    L = float(s[-1])
    nm = len(spec.modes)
    ws = [md.m * spec.P for md in spec.modes]
    cws = np.array([np.cos(w * t) for w in ws])  # (modes, T)
    sws = np.array([np.sin(w * t) for w in ws])
    # initial b-states
    Y0s, conds, bvp_idx = [], [], []
    for k, md in enumerate(spec.modes):
        if md.is_bvp:
            Phi_L = _fundamental_to(spec, ws[k], L, rtol)
            y0 = []
            for cset in (md.bvp, md.bvp_sin or md.bvp):
                rows, vals = _bvp_rows(cset, Phi_L)
                M = np.array(rows)
                y0.append(np.linalg.solve(M, np.array(vals)))
                conds.append(np.linalg.cond(M, 1))
            Y0s.append(np.array(y0).T)
            bvp_idx.append(k)
        else:
            Y0s.append(np.array([md.gamma, md.delta], dtype=float).T)
    Y0s = np.array(Y0s)  # (modes, 4, 2)
    nb = nm * 8
    nphi = len(bvp_idx) * 16
    count = [0]

    def unpack(y):
        Yb = y[:nb].reshape(nm, 4, 2)
        Phi = y[nb : nb + nphi].reshape(len(bvp_idx), 4, 4)
        return Yb, Phi

    def rhs(sv, y):
        count[0] += 1
        if count[0] > max_rhs:
            raise _Budget()
        inertia, B, dB, rho = _A_of_s(spec, sv)
        Yb, Phi = unpack(y)
        dY = np.empty_like(Yb)
        th = np.zeros(T)
        for k in range(nm):
            A = companion(ws[k], inertia, B, dB, rho)
            dY[k] = A @ Yb[k]
            amp = amp_factor(amplitude, spec.modes[k].m, spec.P, rho)
            th = th + amp * (Yb[k, 2, 0] * cws[k] + Yb[k, 2, 1] * sws[k])
        dPhi = [companion(ws[k], inertia, B, dB, rho) @ Phi[j] for j, k in enumerate(bvp_idx)]
        return np.concatenate([dY.ravel(), np.asarray(dPhi).ravel(), np.cos(th), np.sin(th)])

    def theta_of(sv, y):
        _, _, _, rho = _A_of_s(spec, sv)
        Yb, _ = unpack(y)
        th = np.zeros(T)
        for k in range(nm):
            amp = amp_factor(amplitude, spec.modes[k].m, spec.P, rho)
            th = th + amp * (Yb[k, 2, 0] * cws[k] + Yb[k, 2, 1] * sws[k])
        return th, Yb

    y = np.concatenate(
        [Y0s.ravel(), np.tile(np.eye(4).ravel(), len(bvp_idx)), np.zeros(T), np.zeros(T)]
    )
    scale_b = 1.0 + np.abs(Y0s).max()
    atol = np.concatenate([np.full(nb + nphi, 1e-15 * scale_b), np.full(2 * T, 1e-16 * max(L, 1))])
    r = np.zeros((T, N, 2))
    theta = np.zeros((T, N))
    err = np.zeros(N)
    th, _ = theta_of(0.0, y)
    theta[:, 0] = th
    r[:, 0] = spec.base
    h = None
    # conservative rounding/propagation bound for BVP solutions: (rtol + eps cond) |Phi||y0|
    cond = max(conds) if conds else 1.0
    for i in range(1, N):
        try:
            sol = scipy.integrate.solve_ivp(
                rhs,
                (s[i - 1], s[i]),
                y,
                method="DOP853",
                rtol=rtol,
                atol=atol,
                first_step=None if h is None else min(h, s[i] - s[i - 1]),
            )
        except _Budget:
            raise ReferenceFailed(
                f"budget of {max_rhs} right-hand sides exceeded at s = {s[i - 1]:.4g}"
            )
        if not sol.success:
            raise ReferenceFailed(f"solve_ivp: {sol.message} at s = {s[i - 1]:.4g}")
        y = sol.y[:, -1]
        if len(sol.t) > 2:
            h = sol.t[-2] - sol.t[-3] if len(sol.t) > 3 else sol.t[-1] - sol.t[-2]
        if not np.all(np.isfinite(y)):
            raise ReferenceFailed(f"overflow at s = {s[i]:.4g}")
        th, Yb = theta_of(s[i], y)
        if np.max(np.abs(th)) > THETA_RESOLVABLE:
            raise ReferenceFailed(
                f"|theta| = {np.max(np.abs(th)):.3g} rad at s = {s[i]:.4g}:"
                " beyond what the reference resolves"
            )
        theta[:, i] = th
        r[:, i] = np.asarray(spec.base) + y[nb + nphi :].reshape(2, T).T
        if bvp_idx:
            _, Phi = unpack(y)
            _, _, _, rho = _A_of_s(spec, s[i])
            bound = 0.0
            for j, k in enumerate(bvp_idx):
                amp = abs(amp_factor(amplitude, spec.modes[k].m, spec.P, rho))
                bound += (
                    amp * (rtol + 10 * EPS * cond) * np.abs(Phi[j][2]).sum() * np.abs(Y0s[k]).max()
                )
            err[i] = max(err[i - 1], bound * s[i])
    return dict(r=r, theta=theta, err=err, info=dict(rhs=count[0], bvp_cond=cond))


def reference(spec, scheme, s=None, t=None, **kw) -> Reference:
    """The reference of either scheme. Overflow and similar floating-point warnings are expected
    in blow-up cases and handled explicitly (non-finite values make the reference fail), so they
    are silenced here."""
    if scheme not in ("prefix", "continuous"):
        raise ValueError(f"`scheme` must be 'prefix' or 'continuous', got {scheme!r}")
    fn = prefix_reference if scheme == "prefix" else continuous_reference
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", scipy.integrate.IntegrationWarning)
        return fn(spec, s, t, **kw)


# ------------------------------------------------------------------------------------------------
# mpmath cross-checks
# ------------------------------------------------------------------------------------------------


def closed_form_uniform_theta(spec: SceneSpec, s_pts, t_pts, amplitude="equation", dps=30):
    """theta from (3.33): b = sum_j c_j exp(mu_j s), mu = (+a+, +a-, -a+, -a-), in mpmath."""
    assert all(not md.is_bvp for md in spec.modes)
    with mpmath.workdps(dps):
        out = np.zeros((len(t_pts), len(s_pts)))
        for md in spec.modes:
            w2 = mpmath.mpf(md.m * spec.P) ** 2
            R = mpmath.mpf(spec.radius(0.0))
            inertia = mpmath.pi * R**4 / 4
            B = spec.youngs_modulus * inertia
            rho = mpmath.mpf(spec.rho(0.0))
            root = mpmath.sqrt(inertia**2 + 4 * B / (w2 * rho))
            lp2 = w2 * rho / (2 * B) * (-inertia + root)
            lm2 = w2 * rho / (2 * B) * (-inertia - root)
            ap, am = mpmath.sqrt(lp2), mpmath.sqrt(mpmath.mpc(lm2))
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


def mp_continuous_point(spec: SceneSpec, s_end, t_pts, amplitude="equation", dps=25):
    """theta(s_end, t) and r(s_end, t) by mpmath odefun (Taylor series) plus mpmath.quad."""
    assert len(spec.modes) == 1 and not spec.modes[0].is_bvp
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
    assert len(spec.modes) == 1 and not spec.modes[0].is_bvp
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


def selfcheck(fast=False):
    """Cross-check the references against each other and mpmath; prints a markdown table."""
    import scenes

    rows = []
    t_chk = np.array([0.0, 0.37, 1.9, 4.2])

    def add(what, scene, err, bound):
        rows.append((what, scene, err, bound, "ok" if err <= bound else "FAIL"))

    # 1. uniform rod: prefix == continuous == closed form (3.33)
    u = scenes.uniform().with_(points=60, frames=16)
    s, t = u.s_default(), u.t_default()
    rc = continuous_reference(u, s, t)
    rp = prefix_reference(u, s, t)
    th_cf = closed_form_uniform_theta(u, s, t)
    add(
        "uniform: prefix vs continuous, max|r|/L",
        "uniform",
        np.abs(rc.r - rp.r).max() / u.length,
        1e-12,
    )
    add(
        "uniform: continuous vs (3.33), max|theta|",
        "uniform",
        np.abs(rc.theta - th_cf).max(),
        1e-11,
    )
    add("uniform: prefix vs (3.33), max|theta|", "uniform", np.abs(rp.theta - th_cf).max(), 1e-11)
    for amp in ("appendix",):
        rc2 = continuous_reference(u, s, t, amplitude=amp)
        th2 = closed_form_uniform_theta(u, s, t, amplitude=amp)
        add(
            f"uniform ({amp} amplitude): continuous vs (3.33)",
            "uniform",
            np.abs(rc2.theta - th2).max(),
            1e-11,
        )
    # r of the uniform rod against mpmath quadrature of the closed form (via the prefix mp routine:
    # a constant-coefficient rod is its own prefix)
    th_mp, r_mp = mp_prefix_point(u, u.length, t_chk)
    rp_pt = prefix_reference(u, np.array([0.0, u.length]), t_chk)
    add(
        "uniform: prefix r(L) vs mpmath eig+quad",
        "uniform",
        np.abs(rp_pt.r[:, -1] - r_mp).max() / u.length,
        1e-13,
    )
    # uniform rod, BVP: prefix ("L" = end of each prefix) and continuous coincide at the tip
    ub = u.with_(
        modes=(scenes.ModeSpec(5.0, bvp=tuple((k, w, 10 * v) for k, w, v in scenes.APPENDIX_BVP)),)
    )
    rcb = continuous_reference(ub, s, t)
    rpb = prefix_reference(ub, np.array([0.0, u.length]), t)
    add(
        "uniform BVP: prefix vs continuous at the tip, max|r|/L",
        "uniform",
        np.abs(rcb.r[:, -1] - rpb.r[:, -1]).max() / u.length,
        1e-12,
    )
    add(
        "uniform BVP: prefix vs continuous theta(L)",
        "uniform",
        np.abs(rcb.theta[:, -1] - rpb.theta[:, -1]).max(),
        1e-11,
    )
    # 2. variable rods: continuous vs mpmath odefun; prefix vs mpmath eig + quad
    names = ["appendix", "taper", "sinusoidal"] + ([] if fast else ["antenna"])
    for name in names:
        sc = scenes.get(name)
        L = sc.length
        pts = np.array([0.0, L / 3, L])
        rc = continuous_reference(sc, np.linspace(0, L, 31), t_chk)
        rp = prefix_reference(sc, pts, t_chk)
        if name != "antenna":
            th_mp, r_mp = mp_continuous_point(sc, L, t_chk[:2])
            add(
                "continuous r(L) vs mpmath odefun+quad (2 frames)",
                name,
                np.abs(rc.r[:2, -1] - r_mp).max() / L,
                1e-11,
            )
            add(
                "continuous theta(L) vs mpmath odefun",
                name,
                np.abs(rc.theta[:2, -1] - th_mp).max(),
                1e-10,
            )
            # the self-reported estimate must bound the measured error (it is meant to be
            # conservative)
            meas = np.abs(rc.r[:2, -1] - r_mp).max()
            rows.append(
                (
                    "continuous err_est(L)/L >= measured error/L",
                    name,
                    rc.err_est[-1] / L,
                    meas / L,
                    "ok" if rc.err_est[-1] >= meas else "FAIL",
                )
            )
        for j in (1, 2):
            th_mp, r_mp = mp_prefix_point(sc, pts[j], t_chk)
            add(
                f"prefix r(s={pts[j]:.3g}) vs mpmath eig+quad",
                name,
                np.abs(rp.r[:, j] - r_mp).max() / L,
                1e-12,
            )
        add("continuous: err_est/L (self-reported, max)", name, rc.err_est.max() / L, 1e-9)
    print("| check | scene | value | bound | result |\n|---|---|---|---|---|")
    for what, scene, err, bound, res in rows:
        print(f"| {what} | {scene} | {err:.2e} | {bound:.0e} | {res} |")
    return all(r[-1] == "ok" for r in rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--selfcheck", action="store_true")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--describe", action="store_true", help="print Sp, |theta|, |kappa| per scene")
    args = ap.parse_args(argv)
    if args.describe:
        import scenes

        print(
            "| scene | Sp range | max|theta| (eq. amp) | max|theta| (appendix amp) |"
            " max|kappa| (eq.) |\n|---|---|---|---|---|"
        )
        for name, mk in {**scenes.SCENES, **scenes.EXTRA_SCENES}.items():
            sc = mk().with_(points=120, frames=32)
            sp = scenes.sperm_number(sc)
            ths = []
            for amp in ("equation", "appendix"):
                ref = continuous_reference(sc, amplitude=amp, estimate=False)
                ths.append(f"{np.nanmax(np.abs(ref.theta)):.3g}" if ref.ok else ref.reason[:40])
                if amp == "equation":
                    kap = np.nanmax(np.abs(np.diff(ref.theta, axis=1) / np.diff(ref.s)))
            print(f"| {name} | {sp.min():.3g}-{sp.max():.3g} | {ths[0]} | {ths[1]} | {kap:.3g} |")
    if args.selfcheck:
        ok = selfcheck(fast=args.fast)
        sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
