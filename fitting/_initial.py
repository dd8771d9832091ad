r"""Building a fitting problem from a target, and starting from the data (not from zeros).

- The period: the target's `period`, else the base scene's ($2\pi/(m_\min P)$), else the dominant
  frequency of the tip path (a least-squares sinusoid scanned over frequencies, refined).
- $\gamma$/$\delta$ (and the base angle): for a fixed $R(s)$, $\theta$ is linear in them,
  $\theta(s,t) = \phi + \sum_\text{modes}\sum_j\beta_j(s)(\gamma_j\cos mPt + \delta_j\sin mPt)$
  (`jaxrod.theta_basis`). With centre-lines, the data's tangent angle gives a linear least-squares
  problem directly; with the tip only, the small-$\theta$ linearisation of $r$ about the straight
  rod ($r \approx r_0 + R_\phi(s, \int_0^s\theta)$) does, polished by a few damped Gauss–Newton
  steps on the real (nonlinear) loss. (With centre-lines the fit's own inner solve does that.)
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxrod

from . import _problem as P
from ._target import MissingKeyError, Target


def estimate_period(t: np.ndarray, tip: np.ndarray, base=None) -> float:
    r"""The period of the strongest sinusoid in the tip path.

    Scans angular frequencies $\omega$ from $\pi/\text{span}$ (half a cycle in the record) to the
    Nyquist-like limit $\pi/\overline{\Delta t}$, fits $a + b\cos\omega t + c\sin\omega t$ to both
    coordinates by least squares, and refines the best $\omega$ by golden-section search. Works for
    uneven frame times. If the second harmonic dominates the path, the result is half the period:
    give `period` in the target then.

    Example:
        >>> import numpy as np
        >>> t = np.linspace(0, 3, 40); tip = np.stack([np.cos(2 * np.pi * t / 0.7), t * 0], 1)
        >>> round(float(estimate_period(t, tip)), 3)
        0.7
    """
    t = np.asarray(t, float)
    y = np.asarray(tip, float) - np.asarray(tip, float).mean(axis=0)
    span = t[-1] - t[0]
    if span <= 0 or len(t) < 4:
        raise MissingKeyError(
            "period", "is not given and the tip path is too short to estimate it."
        )
    dt = span / (len(t) - 1)

    def explained(w):
        A = np.stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)], 1)
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        return float(np.sum((A @ coef) ** 2))

    grid = np.linspace(math.pi / span, math.pi / dt, 2000)
    vals = np.array([explained(w) for w in grid])
    if not np.any(vals > 0):
        raise MissingKeyError("period", "is not given and the tip does not move (no frequency).")
    i = int(np.argmax(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = explained(c), explained(d)
    for _ in range(60):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = explained(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = explained(d)
    return float(2 * math.pi / (0.5 * (a + b)))


def _subsample(n: int, max_points: int | None) -> np.ndarray:
    if max_points is None or n <= max_points:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(int))


def _chord_angles(centerline: np.ndarray) -> np.ndarray:
    """Tangent angle at segment midpoints, (T, N-1), continuous along s and across frames."""
    d = np.diff(centerline, axis=1)
    ang = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=1)
    first = np.unwrap(ang[:, 0])
    ang = ang + (first - ang[:, 0])[:, None]
    return ang


def build_problem(
    target: Target, config: P.FitConfig, base_scene: jaxrod.Scene | None = None
) -> tuple[P.Problem, dict, dict]:
    r"""Assemble the nondimensional problem and the data-driven start.

    Args:
        target: a validated `Target`.
        config: a `FitConfig`.
        base_scene: what is not fitted (structure, modes, settings); None: `default_base_scene`.

    Returns:
        `(problem, params0, info)`: `info` records where L, the period, the modes came from.

    Raises:
        FitConfigError: a `base_scene` of the consistent model with the prefix scheme or the
            appendix's amplitude (the consistent model has neither), a medium with either of
            them (a medium has neither), or `drag` fitted without a medium.
    """
    info: dict = {"notes": []}
    # --- modes
    if config.modes is not None:
        modes = config.modes
        info["modes_from"] = "option"
    elif base_scene is not None:
        modes = tuple(float(m.m) for m in base_scene.drive.modes)
        info["modes_from"] = "base scene"
    else:
        modes = (1.0,)
        info["modes_from"] = "default"
    if len(set(modes)) != len(modes):
        raise P.FitConfigError(f"`modes` repeat a value: {modes!r}.")

    # --- length
    if target.length is not None:
        L, info["length_from"] = target.length, "target"
    elif target.s is not None:
        L, info["length_from"] = float(target.s[-1]), "target s[-1]"
    elif base_scene is not None:
        L, info["length_from"] = float(base_scene.rod.length), "base scene"
    else:
        raise MissingKeyError(
            "length",
            "is not given: a tip-only target needs `length` (or a centre-line, or --scene).",
            target.path,
        )
    if base_scene is not None and not math.isclose(float(base_scene.rod.length), L, rel_tol=1e-9):
        info["notes"].append(
            f"the base scene's length {float(base_scene.rod.length):g} was replaced by the "
            f"target's {L:g}"
        )

    # --- period and P
    m_min = min(modes)
    if target.period is not None:
        period, info["period_from"] = target.period, "target"
        P_data = 2 * math.pi / period / m_min
    elif base_scene is not None:
        P_data = float(base_scene.drive.P)
        period = 2 * math.pi / (m_min * P_data)
        info["period_from"] = "base scene"
    else:
        period = estimate_period(target.t, target.tip, target.base)
        P_data = 2 * math.pi / period / m_min
        info["period_from"] = "tip spectrum"
    info["period"] = period
    info["length"] = L
    omega0 = 2 * math.pi / period

    if base_scene is None:
        base_scene = P.default_base_scene(L, period, modes)
        info["base_scene"] = "default (nondimensional Sp = 3, R' = 0.3)"
    else:
        info["base_scene"] = base_scene.name or "given"
        # the target's length replaces the base scene's; everything else (base angle included)
        # is kept
        base_scene = eqx.tree_at(lambda sc: sc.rod.length, base_scene, jnp.asarray(L, float))
    scheme = config.scheme or base_scene.settings.scheme
    amplitude = config.amplitude or base_scene.settings.amplitude
    if base_scene.medium is not None and (scheme, amplitude) != ("continuous", "equation"):
        raise P.FitConfigError(
            "the base scene has a medium: fits in a medium take scheme='continuous' (the "
            "complex theta basis is the continuous scheme's) and amplitude='equation' "
            f"(jaxrod.model._medium); got scheme={scheme!r}, amplitude={amplitude!r}."
        )
    if "drag" in config.fit and base_scene.medium is None:
        raise P.FitConfigError(
            "`fit` has 'drag' (a factor on the medium's drag coefficients), but the base scene "
            "has no medium: give a scene with [medium] (--scene) or do not fit 'drag'."
        )
    if base_scene.rod.model == "consistent" and (scheme, amplitude) != ("continuous", "equation"):
        raise P.FitConfigError(
            f"the base scene's rod has model='consistent', which has only scheme='continuous' and "
            f"amplitude='equation'; got scheme={scheme!r}, amplitude={amplitude!r}."
        )

    # --- fixed gamma/delta (nondimensional) from the base scene's modes
    power = jaxrod.gamma_length_power(amplitude)
    conv = L**power
    base_modes = {float(m.m): m for m in base_scene.drive.modes}
    fixed = np.zeros((2, len(modes), 4))
    for key_i, key in enumerate(("gamma", "delta")):
        if key in config.fit:
            continue
        for i, m in enumerate(modes):
            bm = base_modes.get(m)
            if bm is None or bm.is_bvp:
                raise P.FitConfigError(
                    f"`{key}` is not fitted, so mode m={m:g} needs initial conditions from the "
                    "base scene (`--scene`), which has none for it; fit it or give a scene."
                )
            fixed[key_i, i] = np.asarray(getattr(bm, key)) * conv

    # --- data
    on = config.on
    if on == "auto":
        on = "centerline" if target.has_centerline else "tip"
    if on == "centerline" and not target.has_centerline:
        raise MissingKeyError(
            "centerline", "is needed for a centre-line loss (`on='centerline'`).", target.path
        )
    if on == "centerline":
        idx = _subsample(target.s.shape[0], config.max_points)
        s_nd = jnp.asarray(target.s[idx] / L)
        data = target.centerline[:, idx] / L
        w = np.ones(target.centerline.shape[:2]) if target.weights is None else target.weights
        w = np.broadcast_to(w if w.ndim == 2 else w[:, None], target.centerline.shape[:2])[:, idx]
    else:
        s_nd = None
        data = target.tip / L
        w = np.ones(target.frames) if target.weights is None else target.weights
        if w.ndim == 2:
            w = w[:, -1]
    w = np.asarray(w, float) / np.sum(w)
    t_nd = jnp.asarray(target.t * omega0)

    # --- initial nonlinear parameters
    params0: dict = {}
    family_fixed = None
    if "radius" in config.fit:
        if config.radius_family == "logspline":
            knots = np.linspace(0.0, L, config.knots)
            vals = P._sample_profile(base_scene.rod.radius, knots)
            if not np.all(vals > 0):
                raise P.FitConfigError(
                    f"the base scene's radius is not positive at the knots: {vals!r}."
                )
            params0["radius"] = jnp.asarray(np.log(vals))
        else:
            family_fixed, p0 = P.family_initial(config.radius_family, base_scene.rod.radius, L)
            params0["radius"] = jnp.asarray(p0)
    if "stiffness" in config.fit:
        params0["stiffness"] = jnp.asarray(0.0)
    if "drag" in config.fit:
        params0["drag"] = jnp.asarray(0.0)
    if "P" in config.fit:
        params0["P"] = jnp.asarray(0.0)
    if "base" in config.fit:
        params0["base"] = jnp.zeros(2)
    if "angle" in config.fit:
        params0["angle"] = jnp.asarray(_initial_angle(target, on))
    for key in P.LINEAR_NAMES:
        if key in config.fit:
            params0[key] = jnp.zeros((len(modes), 4))

    def make(precond, quad_panels):
        return P.Problem(
            base_scene=base_scene,
            s_nd=s_nd,
            t_nd=t_nd,
            data=jnp.asarray(data),
            weights=jnp.asarray(w),
            base_nd=jnp.asarray(target.base / L),
            precond=jnp.asarray(precond),
            fixed_gamma=jnp.asarray(fixed[0]),
            fixed_delta=jnp.asarray(fixed[1]),
            family_fixed=family_fixed,
            length=float(L),
            period=float(period),
            P0=float(P_data / omega0),
            modes=tuple(modes),
            fit=tuple(config.fit),
            radius_family=config.radius_family,
            knots=int(config.knots),
            scheme=scheme,
            amplitude=amplitude,
            on=on,
            quad_panels=int(config.quad_panels or 4),
        )

    problem = make(np.ones((len(modes), 4)), config.quad_panels or 4)
    n_params = sum(int(np.size(v)) for v in params0.values())
    target.check_parameter_count(n_params, on)
    precond = _preconditioner(problem, params0, target)
    problem = make(precond, config.quad_panels or 4)
    params0 = initial_linear(problem, params0, target)
    if config.quad_panels is None:
        panels = _choose_panels(problem, params0)
        problem = make(precond, panels)
        info["quad_panels"] = panels
    info["n_params"] = n_params
    info["on"] = on
    info["scheme"] = scheme
    info["amplitude"] = amplitude
    info["modes"] = list(modes)
    return problem, params0, info


def _initial_angle(target: Target, on: str) -> float:
    if on == "centerline":
        ang = _chord_angles(target.centerline)
        return float(np.mean(ang))
    d = np.mean(target.tip, axis=0) - target.base
    return float(math.atan2(d[1], d[0]))


def _basis_grid(n: int = 33) -> np.ndarray:
    return np.linspace(0.0, 1.0, n)


def _basis_points(problem: P.Problem, target: Target) -> np.ndarray:
    """Where the theta basis is evaluated: the data's segment midpoints, or a uniform grid."""
    if problem.on == "centerline":
        return 0.5 * (target.s[1:] + target.s[:-1]) / problem.length
    return _basis_grid()


def _preconditioner(problem: P.Problem, params: dict, target: Target) -> np.ndarray:
    """c (M, 4): 1 / RMS over s of each theta-basis function at the start (so u is in radians)."""
    scene = problem.scene_nd(params)
    basis = np.asarray(
        jaxrod.theta_basis(scene, s=_basis_points(problem, target), scheme=problem.scheme)
    )
    rms = np.sqrt(np.mean(np.abs(basis) ** 2, axis=-1))  # |.|^2 = .^2 exactly for a real basis
    rms = np.where(np.isfinite(rms) & (rms > 0), rms, 1.0)
    return 1.0 / rms


def _choose_panels(problem: P.Problem, params: dict) -> int:
    """Quadrature panels for the fit: the core's automatic choice at the start, with a margin for
    the prefix scheme (its panels span whole prefixes, and theta grows during the fit). The fitted
    scene's quadrature error at these panels is checked again in the report."""
    scene = problem.scene_nd(params)
    s = np.asarray(problem.s_nd) if problem.s_nd is not None else np.array([0.0, 1.0])
    res = jaxrod.simulate(scene, s=s, t=np.asarray(problem.t_nd), outputs=("r", "tip"), throw=False)
    panels = int(res.validity.quad_panels)
    if problem.scheme == "prefix":
        panels = max(2 * panels, 4)
    return int(min(panels, 64))


def initial_linear(problem: P.Problem, params: dict, target: Target, polish: int = 8) -> dict:
    """gamma/delta (and the angle) by linear least squares (tip only: then `polish` Gauss–Newton
    steps on the real loss)."""
    lin = problem.linear_names()
    if not lin:
        return params
    params = dict(params)
    fit_angle = "angle" in params
    t_nd = np.asarray(problem.t_nd)
    M = problem.n_modes
    omega = np.asarray(problem.modes) * float(problem.P_nd(params))
    trig = {"gamma": np.cos(np.outer(t_nd, omega)), "delta": np.sin(np.outer(t_nd, omega))}

    if problem.on == "centerline":
        ang = _chord_angles(target.centerline)  # (T, N-1) at midpoints, full resolution
        s_mid = _basis_points(problem, target)
        scene = problem.scene_nd({**params, **{k: jnp.zeros((M, 4)) for k in lin}})
        basis = np.asarray(jaxrod.theta_basis(scene, s=s_mid, scheme=problem.scheme))  # (M,4,N')
        fixed = np.zeros_like(ang)
        g_fix, d_fix = (np.asarray(x) for x in problem.gamma_delta_nd({}))
        for key, coef in (("gamma", g_fix), ("delta", d_fix)):
            if key not in lin:
                if np.iscomplexobj(basis):
                    for i in range(M):
                        for j in range(4):
                            fixed += coef[i, j] * _medium_column(basis, trig, key, i, j)
                else:
                    fixed += np.einsum("mjn,mj,tm->tn", basis, coef, trig[key])
        rhs = ang - fixed
        if not fit_angle:
            rhs = rhs - float(problem.angle(params))
        cols, names = [], []
        c = np.asarray(problem.precond)
        for key in lin:
            for i in range(M):
                for j in range(4):
                    if np.iscomplexobj(basis):  # a medium: two real functions of s each
                        cols.append(c[i, j] * _medium_column(basis, trig, key, i, j))
                    else:
                        cols.append((c[i, j] * trig[key][:, i])[:, None] * basis[i, j][None, :])
                    names.append((key, i, j))
        if fit_angle:
            cols.append(np.ones_like(ang))
            names.append(("angle", 0, 0))
        w = np.ones_like(ang)
        if target.weights is not None:
            tw = target.weights
            tw = tw if tw.ndim == 2 else np.broadcast_to(tw[:, None], target.centerline.shape[:2])
            w = 0.5 * (tw[:, 1:] + tw[:, :-1])
        sw = np.sqrt(w).ravel()
        A = np.stack([col.ravel() for col in cols], 1) * sw[:, None]
        coef, *_ = np.linalg.lstsq(A, rhs.ravel() * sw, rcond=1e-10)
        new = {k: np.zeros((M, 4)) for k in lin}
        for value, (key, i, j) in zip(coef, names, strict=True):
            if key == "angle":
                params["angle"] = jnp.asarray(value)
            else:
                new[key][i, j] = value
        for k in lin:
            params[k] = jnp.asarray(new[k])
        return params  # exact linear least squares in theta: the fit's inner solve polishes it
    else:
        # small-theta linearisation of the tip about the straight rod: one Gauss-Newton step from 0
        keys = list(lin) + (["angle"] if fit_angle else [])
        params = {**params, **{k: jnp.zeros((M, 4)) for k in lin}}
        params = _gauss_newton(problem, params, keys, steps=1, damping=1e-8)
    return _gauss_newton(
        problem, params, list(lin) + (["angle"] if fit_angle else []), steps=polish
    )


def _medium_column(basis, trig, key, i, j):
    r"""theta's `(T, N)` column of `key` (gamma or delta) for mode i, entry j, in a medium
    (`jaxrod.theta_basis`): gamma_j's is $\mathrm{Re}\beta_j\cos + \mathrm{Im}\beta_j\sin$,
    delta_j's $-\mathrm{Im}\beta_j\cos + \mathrm{Re}\beta_j\sin$."""
    b = basis[i, j]
    cos, sin = trig["gamma"][:, i][:, None], trig["delta"][:, i][:, None]
    if key == "gamma":
        return cos * b.real[None, :] + sin * b.imag[None, :]
    return -cos * b.imag[None, :] + sin * b.real[None, :]


def _gauss_newton(
    problem: P.Problem, params: dict, keys, steps: int, damping: float = 1e-3
) -> dict:
    """Levenberg–Marquardt on the real loss in the parameters `keys` (others fixed)."""
    from ._optimisers import lm_solve

    inner = {k: params[k] for k in keys}
    outer = {k: v for k, v in params.items() if k not in keys}
    inner = lm_solve(problem, outer, inner, steps, damping)
    return {**outer, **jax.tree_util.tree_map(jnp.asarray, inner)}
