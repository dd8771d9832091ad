"""Boundary-value modes: the 4x4 system for y(0) = (b, b', b'', b''')(0) from four conditions."""

from __future__ import annotations

import mpmath
import numpy as np
import scipy.integrate
import scipy.linalg

from ._result import ReferenceFailed
from ._spec import SceneSpec, coefficients, companion


def bvp_rows(conds, end_matrix):
    """4x4 matrix rows and values v with M y0 = v for conditions (order, '0'|'L', value), the
    state at "L" being `end_matrix` @ y0."""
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


def solve_double(mode, Phi):
    """y0 (4, 2) of b1, b2 for the end matrix `Phi` in double precision, the 1-norm and the 2-norm
    condition numbers (max over b1, b2; and (2,) per problem)."""
    out, cond1, cond2 = [], [], []
    for cset in mode.conditions():
        rows, vals = bvp_rows(cset, Phi)
        M = np.array(rows)
        out.append(np.linalg.solve(M, np.array(vals, dtype=float)))
        cond1.append(np.linalg.cond(M, 1))
        cond2.append(np.linalg.cond(M))
    return np.array(out).T, max(cond1), np.array(cond2)


def solve_frozen(A, s_end, mode, dps=30):
    """y0 (4, 2) of a constant-coefficient BVP on [0, s_end], cond_1 (max) and cond_2 (2,).

    In double precision when the 4x4 system is well conditioned componentwise (Skeel cond
    || |M^-1| |M| || < 1e4, so y0 is good to ~1e-12 relative), else in mpmath (expm and solve at
    `dps` digits)."""
    Phi = scipy.linalg.expm(A * s_end)
    if np.all(np.isfinite(Phi)):
        out, cond1, cond2 = [], [], []
        for cset in mode.conditions():
            rows, vals = bvp_rows(cset, Phi)
            M = np.array(rows)
            cond1.append(np.linalg.cond(M, 1))
            cond2.append(np.linalg.cond(M))
            try:
                Mi = np.linalg.inv(M)
                skeel = np.max(np.sum(np.abs(Mi) @ np.abs(M), axis=1))
            except np.linalg.LinAlgError:
                skeel = np.inf
            out.append(Mi @ np.array(vals, dtype=float) if skeel < 1e4 else None)
        if all(o is not None for o in out):
            return np.array(out).T, max(cond1), np.array(cond2)
    with mpmath.workdps(dps):
        Phi = mpmath.expm(mpmath.matrix(A.tolist()) * s_end)
        out, cond1, cond2 = [], [], []
        for cset in mode.conditions():
            rows, vals = bvp_rows(cset, Phi)
            M = mpmath.matrix(rows)
            y0 = mpmath.lu_solve(M, mpmath.matrix(vals))
            out.append([float(y0[k]) for k in range(4)])
            cond1.append(float(mpmath.mnorm(M, 1) * mpmath.mnorm(M**-1, 1)))
            sv = mpmath.svd_r(M, compute_uv=False)
            cond2.append(float(max(sv) / min(sv)))
    return np.array(out).T, max(cond1), np.array(cond2)


def fundamental_to(spec: SceneSpec, w, L, rtol):
    """Phi(L) of the variable-coefficient ODE for angular frequency w (DOP853 on the 16 entries)."""

    def rhs(s, y):
        A = companion(w, *coefficients(spec, s))
        return (A @ y.reshape(4, 4)).ravel()

    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, L), np.eye(4).ravel(), method="DOP853", rtol=rtol, atol=1e-15
    )
    if not sol.success:
        raise ReferenceFailed(f"fundamental matrix: {sol.message}")
    return sol.y[:, -1].reshape(4, 4)


def bvp_initial_state(spec: SceneSpec, mode_index: int, s_end: float, frozen_at=None, rtol=1e-13):
    """y(0) of b1 and b2 (4, 2) for BVP mode `mode_index`, "L" meaning `s_end`.

    Args:
        spec: the scene.
        mode_index: which of `spec.modes` (a BVP mode).
        s_end: where the conditions at "L" hold.
        frozen_at: None for the variable-coefficient ODE (continuous scheme), or the point whose
            coefficients are frozen on [0, s_end] (prefix scheme, exact matrix exponential).
        rtol: DOP853's tolerance for the fundamental matrix (variable coefficients only).

    Returns:
        (y0 (4, 2), 2-norm condition numbers (2,)).
    """
    mode = spec.modes[mode_index]
    if not mode.is_bvp:
        raise ValueError(f"mode {mode_index} is not a BVP mode")
    w = mode.m * spec.P
    if frozen_at is None:
        y0, _, cond2 = solve_double(mode, fundamental_to(spec, w, float(s_end), rtol))
    else:
        A = companion(w, *coefficients(spec, np.float64(frozen_at)))
        y0, _, cond2 = solve_frozen(A, float(s_end), mode)
    return y0, cond2
