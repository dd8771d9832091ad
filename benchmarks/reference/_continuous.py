r"""The continuous scheme (eq. 4.4 as written), by one DOP853 integration from 0 to L.

scipy's `solve_ivp` (DOP853, rtol 1e-13) integrates the augmented system (b1, b2 of every mode;
$X_j' = \cos\theta(s, t_j)$, $Y_j' = \sin\theta(s, t_j)$ for every frame), stopped exactly at each
output point (piecewise), so the quadrature is adaptive through the step-size control. BVP modes:
a first pass integrates the fundamental matrix to L and solves for y0. A second pass at
rtol x 1e3 gives a conservative error estimate.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.integrate

from . import _bvp
from ._result import EPS, THETA_RESOLVABLE, Reference, ReferenceFailed, failed
from ._spec import SceneSpec, amp_factor, amp_factor_prime, coefficients, companion


def _initial_states(spec, L, rtol):
    """Y0 (modes, 4, 2), the 1-norm conditions of the BVP systems, bvp_cond (modes, 2), BVP mode
    indices."""
    Y0s, conds, bvp_idx = [], [], []
    bvp_cond = np.full((len(spec.modes), 2), np.nan)
    for k, md in enumerate(spec.modes):
        if md.is_bvp:
            Phi_L = _bvp.fundamental_to(spec, md.m * spec.P, L, rtol)
            y0, cond1, bvp_cond[k] = _bvp.solve_double(md, Phi_L)
            Y0s.append(y0)
            conds.append(cond1)
            bvp_idx.append(k)
        else:
            Y0s.append(np.array([md.gamma, md.delta], dtype=float).T)
    return np.array(Y0s), conds, bvp_cond, bvp_idx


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

    Args:
        spec: the scene.
        s, t: output points (from 0, increasing) and frame times (default: the spec's grids).
        amplitude: "equation" or "appendix".
        rtol: DOP853's relative tolerance.
        max_rhs: budget of right-hand-side evaluations; beyond it the reference fails.
        estimate: a second pass at rtol * 1e3 gives the error estimate (conservative: it measures
            the coarser run's error).

    Returns:
        A `Reference`; where r cannot be resolved, `ok` is false and theta is still filled in when
        the b-states alone can be integrated.
    """
    t0 = time.perf_counter()
    s = spec.s_default() if s is None else np.asarray(s, dtype=float)
    t = spec.t_default() if t is None else np.asarray(t, dtype=float)
    if s[0] != 0.0 or np.any(np.diff(s) <= 0):
        raise ValueError("`s` must start at 0 and increase")
    # cheap pre-pass (b-states only): a theta beyond what the quadrature can resolve fails fast
    try:
        theta_pre, turning, nfev = _continuous_theta_only(spec, s, t, amplitude, rtol, True)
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
    stiff = nfev > max_rhs / 4
    if too_big or turning > 10 * THETA_RESOLVABLE or stiff:
        out = failed(
            "continuous",
            s,
            t,
            f"|theta| up to {np.nanmax(np.abs(theta_pre)):.3g} rad, total turning"
            f" {turning:.3g} rad, {nfev} right-hand sides for b alone: beyond what"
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
        kappa=out["kappa"],
        b=out["b"],
        bvp_cond=np.repeat(out["bvp_cond"][:, :, None], len(s), axis=2),
    )


def _continuous_theta_only(spec, s, t, amplitude, rtol, with_turning=False):
    """theta(s_i, t) alone (no quadrature): the b-states integrated with DOP853 to each s_i; with
    ``with_turning`` also the total turning int_0^L max_t |d theta/ds| ds (rad) and the number of
    right-hand sides."""
    nm = len(spec.modes)
    ws = [md.m * spec.P for md in spec.modes]
    Y0s, _, _, _ = _initial_states(spec, float(s[-1]), rtol)

    def rhs(sv, y):
        inertia, B, dB, rho = coefficients(spec, sv)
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
    return theta, turning, sol.nfev


class _Budget(Exception):
    pass


def _continuous_pass(spec, s, t, amplitude, rtol, max_rhs):
    T, N = len(t), len(s)
    L = float(s[-1])
    nm = len(spec.modes)
    ws = [md.m * spec.P for md in spec.modes]
    cws = np.array([np.cos(w * t) for w in ws])  # (modes, T)
    sws = np.array([np.sin(w * t) for w in ws])
    Y0s, conds, bvp_cond, bvp_idx = _initial_states(spec, L, rtol)  # Y0s: (modes, 4, 2)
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
        inertia, B, dB, rho = coefficients(spec, sv)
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

    def theta_kappa_of(sv, y):
        rho, drho = spec.rho(sv), spec.rho_prime(sv)
        Yb, _ = unpack(y)
        th = np.zeros(T)
        ka = np.zeros(T)
        for k in range(nm):
            m = spec.modes[k].m
            amp = amp_factor(amplitude, m, spec.P, rho)
            damp = amp_factor_prime(amplitude, m, spec.P, rho, drho)
            c, sn = Yb[k, :, 0], Yb[k, :, 1]
            th = th + amp * (c[2] * cws[k] + sn[2] * sws[k])
            # kappa = d/ds [f(s) b''(s)], f depending on s through rho(s)
            ka = ka + (amp * c[3] + damp * c[2]) * cws[k] + (amp * sn[3] + damp * sn[2]) * sws[k]
        return th, ka, Yb

    y = np.concatenate(
        [Y0s.ravel(), np.tile(np.eye(4).ravel(), len(bvp_idx)), np.zeros(T), np.zeros(T)]
    )
    scale_b = 1.0 + np.abs(Y0s).max()
    atol = np.concatenate([np.full(nb + nphi, 1e-15 * scale_b), np.full(2 * T, 1e-16 * max(L, 1))])
    r = np.zeros((T, N, 2))
    theta = np.zeros((T, N))
    kappa = np.zeros((T, N))
    b = np.zeros((nm, 2, 4, N))
    err = np.zeros(N)
    theta[:, 0], kappa[:, 0], Yb = theta_kappa_of(0.0, y)
    b[..., 0] = Yb.transpose(0, 2, 1)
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
        th, ka, Yb = theta_kappa_of(s[i], y)
        if np.max(np.abs(th)) > THETA_RESOLVABLE:
            raise ReferenceFailed(
                f"|theta| = {np.max(np.abs(th)):.3g} rad at s = {s[i]:.4g}:"
                " beyond what the reference resolves"
            )
        theta[:, i], kappa[:, i] = th, ka
        b[..., i] = Yb.transpose(0, 2, 1)
        r[:, i] = np.asarray(spec.base) + y[nb + nphi :].reshape(2, T).T
        if bvp_idx:
            _, Phi = unpack(y)
            rho = spec.rho(s[i])
            bound = 0.0
            for j, k in enumerate(bvp_idx):
                amp = abs(amp_factor(amplitude, spec.modes[k].m, spec.P, rho))
                bound += (
                    amp * (rtol + 10 * EPS * cond) * np.abs(Phi[j][2]).sum() * np.abs(Y0s[k]).max()
                )
            err[i] = max(err[i - 1], bound * s[i])
    return dict(
        r=r,
        theta=theta,
        kappa=kappa,
        b=b,
        bvp_cond=bvp_cond,
        err=err,
        info=dict(rhs=count[0], bvp_cond=cond),
    )
