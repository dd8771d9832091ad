r"""`jaxrod.simulate`: the forward simulator, its result and its validity report.

Pipeline (one scene): the ODE (4.4) does not depend on $t$, so the fundamental matrix is computed
once; every frame then costs one $\cos/\sin$ combination of the mode coefficients (3.18) and the
quadrature (2.11).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import _ode, _quadrature
from ._profiles import _is_concrete
from ._scene import AMPLITUDES, SCHEMES, Scene

OUTPUTS = ("r", "theta", "kappa", "tip")


class SimulationError(RuntimeError):
    """A solve that overflowed, failed, or could not be resolved (see the validity report)."""


class Validity(eqx.Module):
    r"""What a result can be trusted for.

    Attributes:
        finite: every computed output and mode coefficient is finite.
        ode_ok: the ODE solver reported success (always true for the exact matrix exponential).
        ode_steps: the solver's step count (0 for the matrix exponential).
        quad_error: estimated max error of $r$ from the quadrature (same rule on twice as many
            panels, at the frames of largest $|\theta|$ and evenly spread frames).
        quad_tol: the tolerance `quad_error` is held to.
        bvp_cond: the largest condition number of a $4\times4$ BVP system (1 without BVP modes).
        bvp_cond_limit: above this the BVP solution has too few correct digits.
        max_abs_theta: $\max_{s,t}|\theta|$ (exact over all $t$ for a single mode; for several
            modes the sum of their amplitudes, an upper bound).
        max_abs_kappa: $\max_{s,t}|\partial_s\theta|$, likewise, at the output points.
        kappa_limit: the small-curvature limit of the model (the seed's Section 6.3.1 says
            $\kappa \gtrsim 20$ leaves it).
    """

    finite: Bool[Array, ""]
    ode_ok: Bool[Array, ""]
    ode_steps: Int[Array, ""]
    quad_error: Float[Array, ""]
    quad_tol: Float[Array, ""]
    bvp_cond: Float[Array, ""]
    bvp_cond_limit: Float[Array, ""]
    max_abs_theta: Float[Array, ""]
    max_abs_kappa: Float[Array, ""]
    kappa_limit: Float[Array, ""]
    quad_nodes: int = eqx.field(static=True)
    quad_panels: int = eqx.field(static=True)
    quadrature: str = eqx.field(static=True, default="gauss")

    def _rule(self) -> str:
        if self.quadrature == "grid":
            return "8th-order rule on the output grid"
        return f"{self.quad_panels} panel(s) x {self.quad_nodes} Gauss nodes"

    @property
    def quad_ok(self):
        return self.quad_error <= self.quad_tol

    @property
    def bvp_ok(self):
        return self.bvp_cond <= self.bvp_cond_limit

    @property
    def ok(self):
        """The numerics can be trusted: finite, solved, resolved, well-conditioned."""
        return self.finite & self.ode_ok & self.quad_ok & self.bvp_ok

    @property
    def model_ok(self):
        """`ok`, and the small-curvature assumption of the model holds."""
        return self.ok & (self.max_abs_kappa <= self.kappa_limit)

    def problems(self) -> list[str]:
        """Human-readable list of what is wrong (empty when `model_ok`)."""
        out = []
        if not bool(self.finite):
            out.append("non-finite values (overflow of the growing ODE solutions, or NaN)")
        if not bool(self.ode_ok):
            out.append("the ODE solver did not succeed (max_steps or step-size failure)")
        if not bool(self.quad_ok):
            out.append(
                f"quadrature unresolved: error estimate {float(self.quad_error):.3g} > tolerance "
                f"{float(self.quad_tol):.3g} (theta turns too fast for {self._rule()})"
            )
        if not bool(self.bvp_ok):
            out.append(
                f"ill-conditioned boundary-value system: cond {float(self.bvp_cond):.3g} > "
                f"{float(self.bvp_cond_limit):.3g}"
            )
        if bool(self.max_abs_kappa > self.kappa_limit) or not math.isfinite(
            float(self.max_abs_kappa)
        ):
            out.append(
                f"outside the small-curvature model: max |kappa| = {float(self.max_abs_kappa):.3g}"
                f" > {float(self.kappa_limit):.3g} (seed Section 6.3.1)"
            )
        return out

    def as_dict(self) -> dict:
        """Plain Python values, for JSON reports."""
        d = {
            name: (bool(v) if jnp.asarray(v).dtype == bool else float(v))
            for name, v in [
                ("ok", self.ok),
                ("model_ok", self.model_ok),
                ("finite", self.finite),
                ("ode_ok", self.ode_ok),
                ("quad_error", self.quad_error),
                ("quad_tol", self.quad_tol),
                ("bvp_cond", self.bvp_cond),
                ("bvp_cond_limit", self.bvp_cond_limit),
                ("max_abs_theta", self.max_abs_theta),
                ("max_abs_kappa", self.max_abs_kappa),
                ("kappa_limit", self.kappa_limit),
            ]
        }
        d["ode_steps"] = int(self.ode_steps)
        d["quad_nodes"] = self.quad_nodes
        d["quad_panels"] = self.quad_panels
        d["quadrature"] = self.quadrature
        d["problems"] = self.problems()
        return d

    def report(self) -> str:
        """A short multi-line summary."""
        status = (
            "valid"
            if bool(self.model_ok)
            else ("numerics ok, MODEL INVALID" if bool(self.ok) else "INVALID")
        )
        lines = [
            f"validity: {status}",
            f"  max |theta| = {float(self.max_abs_theta):.4g} rad, max |kappa| = "
            f"{float(self.max_abs_kappa):.4g} (limit {float(self.kappa_limit):.3g})",
            f"  quadrature error estimate = {float(self.quad_error):.3g} (tol "
            f"{float(self.quad_tol):.3g}; {self._rule()})",
            f"  ODE: {'ok' if bool(self.ode_ok) else 'FAILED'} ({int(self.ode_steps)} steps); "
            f"finite: {bool(self.finite)}; BVP cond = {float(self.bvp_cond):.3g}",
        ]
        lines += [f"  problem: {p}" for p in self.problems()]
        return "\n".join(lines)


class Result(eqx.Module):
    """The output of `jaxrod.simulate`. Outputs that were not requested are `None`.

    Attributes:
        t: `(T,)` times.
        s: `(N,)` arc-length points (by default `s[0] = 0`, the base).
        r: `(T, N, 2)` centre-line positions.
        theta: `(T, N)` tangent angle.
        kappa: `(T, N)` curvature $\\partial\\theta/\\partial s$. In the prefix scheme, the
            prefix's own $\\partial_\\sigma\\theta_i$ at $\\sigma = s_i$ (coefficients frozen), not
            the derivative of $\\theta(s_i)$ across prefixes.
        tip: `(T, 2)` the end point $r(L, t)$.
        validity: the `Validity` report.
    """

    t: Float[Array, " T"]
    s: Float[Array, " N"]
    r: Float[Array, "T N 2"] | None
    theta: Float[Array, "T N"] | None
    kappa: Float[Array, "T N"] | None
    tip: Float[Array, "T 2"] | None
    validity: Validity
    scheme: str = eqx.field(static=True)
    amplitude: str = eqx.field(static=True)


def _safe_norm(x, axis):
    q = jnp.sum(x**2, axis=axis)
    pos = q > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, q, 1.0)), 0.0)


def _mode_table(scene):
    """Distinct m values (one operator each) and, per mode, its operator's index."""
    ms = [mode.m for mode in scene.drive.modes]
    uniq = sorted(set(ms))
    return uniq, [uniq.index(m) for m in ms]


def _initial_states(scene, phi_end, index, lengths=None):
    r"""$y(0)$ for (b1, b2) of each mode: `(..., n_modes, 2, 4)` and the max BVP condition number.

    `phi_end`: `(..., n, 4, 4)` fundamental matrix at the (prefix) end, used by BVP modes.
    `lengths`: prefix lengths `(...,)` (prefix scheme). A BVP on an empty prefix ($s_i = 0$) is
    degenerate (its conditions at 0 and at the end coincide); there $r = r_0$ exactly, and $\theta$,
    $\kappa$ are taken by continuity from the first non-empty prefix.
    """
    batch = phi_end.shape[:-3]
    dtype = phi_end.dtype
    states, conds = [], []
    for mode, k in zip(scene.drive.modes, index, strict=True):
        if mode.is_bvp:
            y1, c1 = _ode.bvp_initial_state(mode.bvp, phi_end[..., k, :, :])
            y2, c2 = _ode.bvp_initial_state(mode.bvp_sin, phi_end[..., k, :, :])
            if lengths is not None:
                empty = lengths <= 0
                first = jnp.argmax(~empty)
                y1 = jnp.where(empty[:, None], y1[first], y1)
                y2 = jnp.where(empty[:, None], y2[first], y2)
                c1 = jnp.where(empty, 1.0, c1)
                c2 = jnp.where(empty, 1.0, c2)
            conds += [jnp.max(c1), jnp.max(c2)]
        else:
            y1 = jnp.broadcast_to(mode.gamma.astype(dtype), batch + (4,))
            y2 = jnp.broadcast_to(mode.delta.astype(dtype), batch + (4,))
        states.append(jnp.stack([y1, y2], axis=-2))
    cond = jnp.max(jnp.stack(conds)) if conds else jnp.ones((), dtype)
    return jnp.stack(states, axis=-3), cond


def _rows(phi, index, y0, row):
    """Row `row` of y = Phi y0 for each mode: `(..., n_modes, 2)`."""
    sel = phi[..., jnp.asarray(index), row, :]  # (..., n_modes, 4)
    return jnp.einsum("...kj,...kcj->...kc", sel, y0)


def _amplitude_factor(amplitude, omega, m, P, rho):
    r"""$a = f\,b''$: $f = -1/(\omega^2\rho)$ (equation 4.9) or $-P^2\rho/m^2$ (appendix code)."""
    if amplitude == "equation":
        return -1.0 / (omega**2 * rho)
    return -(P**2) * rho / m**2


def _trig(t, omega_modes):
    """`(T, n_modes, 2)`: cos and sin of each mode's phase."""
    ph = t[:, None] * omega_modes[None, :]
    return jnp.stack([jnp.cos(ph), jnp.sin(ph)], axis=-1)


def _theta(trig, coef):
    """θ = Σ_k coef[...,k,0] cos + coef[...,k,1] sin. trig (T,k,2), coef (P..., k, 2) -> (T, P...)."""
    # Explicit broadcasting, not einsum: the contraction (modes x 2) is tiny, and as a dot it would
    # not fuse with the cos/sin that follow.
    extra = (None,) * (coef.ndim - 2)
    out = 0.0
    for k in range(coef.shape[-2]):
        out = out + trig[(slice(None), k, 0, *extra)] * coef[None, ..., k, 0]
        out = out + trig[(slice(None), k, 1, *extra)] * coef[None, ..., k, 1]
    return out


def _check_frames(t_count, theta_max_per_frame, n_spread=8):
    """Frames for the quadrature error estimate: evenly spread ones and the one of largest |θ|."""
    spread = np.unique(np.linspace(0, t_count - 1, min(t_count, n_spread)).astype(int))
    worst = jnp.argmax(theta_max_per_frame)[None]
    return jnp.concatenate([jnp.asarray(spread), worst])


def _mode_arrays(scene, dtype):
    drive = scene.drive
    uniq, index = _mode_table(scene)
    m_modes = jnp.asarray([mode.m for mode in drive.modes], dtype)
    omega = jnp.asarray(uniq, dtype) * drive.P
    return index, m_modes, omega, m_modes * drive.P


def _output_coefficients(scene, s, phi_out, index, y0, omega_modes, m_modes, amplitude):
    """θ and ∂sθ mode coefficients at the output points (continuous scheme): `(N, k, 2)` each."""
    rod, drive = scene.rod, scene.drive
    rho_o, drho_o = jax.vmap(lambda x: jax.jvp(rod.density, (x,), (jnp.ones_like(x),)))(s)
    b2o = _rows(phi_out, index, y0, 2)
    b3o = _rows(phi_out, index, y0, 3)
    rho_o, drho_o = rho_o[:, None, None], drho_o[:, None, None]
    if amplitude == "equation":
        w2 = (omega_modes**2)[None, :, None]
        theta_o = -b2o / (w2 * rho_o)
        kappa_o = -b3o / (w2 * rho_o) + b2o * drho_o / (w2 * rho_o**2)
    else:
        pm = (drive.P**2 / m_modes**2)[None, :, None]
        theta_o = -pm * rho_o * b2o
        kappa_o = -pm * (drho_o * b2o + rho_o * b3o)
    return theta_o, kappa_o


def _solver_options(opts):
    """The diffrax settings of a `simulate` call."""
    return {k: opts[k] for k in ("solver", "rtol", "atol", "max_steps", "adjoint")}


def _continuous(scene, s, t, opts, grid):
    rod, drive = scene.rod, scene.drive
    dtype = s.dtype
    k, p = opts["nodes"], opts["panels"]
    index, m_modes, omega, omega_modes = _mode_arrays(scene, dtype)
    L = rod.length.astype(dtype)
    n_out = s.shape[0]
    use_grid = opts["quadrature"] == "grid"
    if use_grid:
        # θ→r on the output grid itself (plus 0 and L), by local interpolatory weights.
        extra = [grid["points"]]
    else:
        edges = jnp.concatenate([jnp.zeros((1,), dtype), s, L[None]])  # (N+2,)
        width = ((edges[1:] - edges[:-1]) / p)[:, None] * jnp.ones((1, p), dtype)  # (N+1, p)
        left = edges[:-1, None] + width * jnp.arange(p, dtype=dtype)[None, :]
        gx, gw = _quadrature.panel_nodes(left, width, k)  # (N+1, p, k)
        kx = left[..., None] + width[..., None] * jnp.asarray(
            _quadrature.kronrod_unit(k)[0], dtype
        )  # (N+1, p, k+1): Kronrod nodes, for the error estimate
        extra = [gx.ravel(), kx.ravel()]
    save = jnp.concatenate([s, *extra, L[None]])
    phi, ode_ok, steps = _ode.continuous_fundamental(
        rod,
        omega,
        save,
        **_solver_options(opts),
    )
    phi_out, phi_end = phi[:n_out], phi[-1]
    y0, cond = _initial_states(scene, phi_end, index)  # (n_modes, 2, 4)

    def coef_at(points, phi_p):
        rho = jax.vmap(rod.density)(points)
        f = _amplitude_factor(opts["amplitude"], omega_modes, m_modes, drive.P, rho[:, None])
        return f[..., None] * _rows(phi_p, index, y0, 2)  # (M, n_modes, 2)

    theta_o, kappa_o = _output_coefficients(
        scene, s, phi_out, index, y0, omega_modes, m_modes, opts["amplitude"]
    )
    trig = _trig(t, omega_modes)
    th0 = scene.base_angle.astype(dtype)
    base = scene.base.astype(dtype)
    if use_grid:
        pts = grid["points"]
        coef_g = coef_at(pts, phi[n_out : n_out + pts.shape[0]])  # (G, k, 2)
        th_g = th0 + _theta(trig, coef_g)  # (T, G)
        cos_g, sin_g = jnp.cos(th_g), jnp.sin(th_g)

        def segments(c, sn, w, order):
            return jnp.stack(
                [_quadrature.grid_apply(c, w, order), _quadrature.grid_apply(sn, w, order)], -1
            )

        seg = segments(cos_g, sin_g, grid["w_hi"], 8)  # (T, G-1, 2)
        cum = jnp.concatenate([jnp.zeros_like(seg[:, :1]), jnp.cumsum(seg, axis=1)], axis=1)
        r_grid = base + cum  # (T, G, 2)
        r_out, tip = r_grid[:, grid["out_index"]], r_grid[:, -1]
        frames = _check_frames(t.shape[0], jnp.max(jnp.abs(th_g), axis=1))
        seg_lo = segments(cos_g[frames], sin_g[frames], grid["w_lo"], 6)
        quad_err = jnp.max(jnp.sum(_safe_norm(seg[frames] - seg_lo, axis=-1), axis=1))
        env_nodes = jnp.sum(_safe_norm(coef_g, -1), -1)
    else:
        split = np.cumsum([n_out, gx.size, kx.size])
        phi_g = phi[split[0] : split[1]]
        phi_k = phi[split[1] : split[2]]
        theta_g = coef_at(gx.ravel(), phi_g).reshape(gx.shape + y0.shape[:2])
        theta_k = coef_at(kx.ravel(), phi_k).reshape(kx.shape + y0.shape[:2])
        th_g = th0 + _theta(trig, theta_g)  # (T, N+1, p, k)
        seg = jnp.sum(_quadrature.integrate_direction(th_g, gw[None]), axis=2)  # (T, N+1, 2)
        r_all = base + jnp.cumsum(seg, axis=1)  # at s_0..s_{N-1}, then L
        r_out, tip = r_all[:, :n_out], r_all[:, -1]
        frames = _check_frames(t.shape[0], jnp.max(jnp.abs(th_g), axis=(1, 2, 3)))
        err = _quadrature.kronrod_error(
            th_g[frames], th0 + _theta(trig[frames], theta_k), width[None], k
        )
        quad_err = jnp.max(jnp.sum(err, axis=(1, 2)))
        env_nodes = jnp.sum(_safe_norm(theta_g, -1), -1)

    env_t = jnp.maximum(jnp.max(jnp.sum(_safe_norm(theta_o, -1), -1)), jnp.max(env_nodes))
    env_k = jnp.max(jnp.sum(_safe_norm(kappa_o, -1), -1))
    want = opts["outputs"]
    out = {
        "r": r_out if "r" in want else None,
        "theta": th0 + _theta(trig, theta_o) if "theta" in want else None,
        "kappa": _theta(trig, kappa_o) if "kappa" in want else None,
        "tip": tip if "tip" in want else None,
    }
    return out, quad_err, env_t, env_k, cond, ode_ok, steps


def _prefix(scene, s, t, opts, grid):
    rod, drive = scene.rod, scene.drive
    dtype = s.dtype
    k, p = opts["nodes"], opts["panels"]
    index, m_modes, omega, omega_modes = _mode_arrays(scene, dtype)
    L = rod.length.astype(dtype)
    want = opts["outputs"]
    need_points = any(o in want for o in ("r", "theta", "kappa"))
    parts = ([s] if need_points else []) + ([L[None]] if "tip" in want else [])
    pts = jnp.concatenate(parts)
    # Unit positions on [0, 1]: Gauss nodes of p panels, their Kronrod nodes, then the end (1).
    ux, uw = _quadrature.gauss_legendre_unit(k)
    kx = _quadrature.kronrod_unit(k)[0]
    lefts = np.arange(p)[:, None] / p
    unit = np.concatenate([(lefts + ux / p).ravel(), (lefts + kx / p).ravel(), [1.0]])
    c0, c2, c3 = _ode.frozen_operator(rod, omega, pts)  # (Np, n)
    if opts["prefix_method"] == "expm":
        # Φ(s_i (q + x)/p) = Φ(s_i/p)^q Φ(s_i x/p): exponentials for the offsets within one panel
        # and for the panel shift only, then matrix products (2k + 2 exponentials per prefix
        # instead of p (2k + 1) + 1).
        offsets = np.concatenate([ux, kx, [1.0]]) / p
        e = _ode.prefix_fundamental_expm(
            c0, c2, c3, pts[:, None] * offsets[None, :], L, opts["squarings"]
        )  # (Np, 2k+2, n, 4, 4)
        e_off, shift = e[:, :-1], e[:, -1]
        powers = [jnp.broadcast_to(jnp.eye(4, dtype=dtype), shift.shape)]
        for _ in range(p):
            powers.append(jnp.matmul(powers[-1], shift))
        starts = jnp.stack(powers[:-1], axis=1)  # (Np, p, n, 4, 4)
        nodes = jnp.matmul(starts[:, :, None], e_off[:, None])  # (Np, p, 2k+1, n, 4, 4)
        tail = nodes.shape[3:]
        phi = jnp.concatenate(
            [
                nodes[:, :, :k].reshape((nodes.shape[0], p * k) + tail),
                nodes[:, :, k:].reshape((nodes.shape[0], p * (k + 1)) + tail),
                powers[-1][:, None],
            ],
            axis=1,
        )
        ode_ok, steps = jnp.array(True), jnp.array(0)
    else:
        phi, ode_ok, steps = _ode.prefix_fundamental_diffrax(
            c0,
            c2,
            c3,
            pts,
            unit,
            **_solver_options(opts),
        )
    phi_end = phi[:, -1]
    y0, cond = _initial_states(scene, phi_end, index, pts)  # (Np, n_modes, 2, 4)
    rho = jax.vmap(rod.density)(pts)  # frozen per prefix
    f = _amplitude_factor(opts["amplitude"], omega_modes, m_modes, drive.P, rho[:, None])
    coef = f[:, None, :, None] * _rows(phi, index, y0[:, None], 2)  # (Np, Q, k, 2)
    n_g = p * k
    theta_g = coef[:, :n_g].reshape((pts.shape[0], p, k) + coef.shape[2:])
    theta_k = coef[:, n_g:-1].reshape((pts.shape[0], p, k + 1) + coef.shape[2:])
    theta_end = coef[:, -1]
    kappa_end = f[:, :, None] * _rows(phi_end, index, y0, 3)

    trig = _trig(t, omega_modes)
    th0 = scene.base_angle.astype(dtype)
    th = th0 + _theta(trig, theta_g)  # (T, Np, p, k)
    width = (pts / p)[:, None] * jnp.ones((1, p), dtype)
    w = width[..., None] * jnp.asarray(uw, dtype)
    r_pts = scene.base.astype(dtype) + jnp.sum(_quadrature.integrate_direction(th, w[None]), axis=2)
    frames = _check_frames(t.shape[0], jnp.max(jnp.abs(th), axis=(1, 2, 3)))
    th_k = th0 + _theta(trig[frames], theta_k)  # (F, Np, p, k+1)
    err = _quadrature.kronrod_error(th[frames], th_k, width[None], k)
    quad_err = jnp.max(jnp.sum(err, axis=-1))

    env_t = jnp.max(jnp.sum(_safe_norm(coef, -1), -1))
    env_k = jnp.max(jnp.sum(_safe_norm(kappa_end, -1), -1))
    n_out = s.shape[0] if need_points else 0
    out = {
        "r": r_pts[:, :n_out] if "r" in want and need_points else None,
        "theta": th0 + _theta(trig, theta_end[:n_out]) if "theta" in want else None,
        "kappa": _theta(trig, kappa_end[:n_out]) if "kappa" in want else None,
        "tip": r_pts[:, -1] if "tip" in want else None,
    }
    return out, quad_err, env_t, env_k, cond, ode_ok, steps


@eqx.filter_jit
def _simulate_core(scene, s, t, grid, opts):
    opts = dict(opts)
    run = _continuous if opts["scheme"] == "continuous" else _prefix
    out, quad_err, env_t, env_k, cond, ode_ok, steps = run(scene, s, t, opts, grid)
    out = {k: (v if k in opts["outputs"] else None) for k, v in out.items()}
    finite = jnp.array(True)
    for v in out.values():
        if v is not None:
            finite = finite & jnp.all(jnp.isfinite(v))
    finite = finite & jnp.isfinite(env_t) & jnp.isfinite(env_k) & jnp.isfinite(quad_err)
    dtype = s.dtype
    eps = float(jnp.finfo(dtype).eps)
    L = scene.rod.length.astype(dtype)
    quad_tol = opts["quad_tol"] if opts["quad_tol"] is not None else max(1e-10, 1e4 * eps) * L
    # θ itself carries a rounding error ~ eps |θ|, which moves r by up to eps |θ| L; for a huge θ
    # (overflowing growth) cos θ is meaningless and the rule comparison alone could miss it.
    quad_err = jnp.maximum(quad_err, 8 * eps * env_t * L)
    validity = Validity(
        finite=finite,
        ode_ok=jnp.asarray(ode_ok),
        ode_steps=jnp.asarray(steps),
        quad_error=jnp.where(jnp.isfinite(quad_err), quad_err, jnp.inf),
        quad_tol=jnp.asarray(quad_tol, dtype),
        bvp_cond=jnp.where(jnp.isfinite(cond), cond, jnp.inf).astype(dtype),
        bvp_cond_limit=jnp.asarray(1e-6 / eps, dtype),
        max_abs_theta=env_t,
        max_abs_kappa=env_k,
        kappa_limit=jnp.asarray(opts["kappa_limit"], dtype),
        quad_nodes=opts["nodes"],
        quad_panels=opts["panels"],
        quadrature=opts["quadrature"] if opts["scheme"] == "continuous" else "gauss",
    )
    return Result(
        t=t,
        s=s,
        r=out["r"],
        theta=out["theta"],
        kappa=out["kappa"],
        tip=out["tip"],
        validity=validity,
        scheme=opts["scheme"],
        amplitude=opts["amplitude"],
    )


@eqx.filter_jit
def _squarings_jit(scene, s):
    _, _, omega, _ = _mode_arrays(scene, s.dtype)
    pts = jnp.concatenate([s, scene.rod.length.astype(s.dtype)[None]])
    c0, c2, c3 = _ode.frozen_operator(scene.rod, omega, pts)
    return _ode.squarings_needed(c0, c2, c3, pts, scene.rod.length.astype(s.dtype))


def _squarings(scene, s) -> int:
    """Static squaring count for the prefix matrix exponentials (from concrete data)."""
    k = float(_squarings_jit(scene, s))
    return int(k) if math.isfinite(k) else _ode._MAX_SQUARINGS


@eqx.filter_jit
def _profile_values(rod, grid):
    out = {
        "radius": jax.vmap(rod.radius)(grid),
        "density": jax.vmap(rod.density)(grid),
    }
    if rod.stiffness is not None:
        out["stiffness"] = jax.vmap(rod.stiffness)(grid)
    return out


def _validate_scene(scene: Scene, s_np) -> None:
    rod = scene.rod
    for name, value in [
        ("length", rod.length),
        ("youngs_modulus", rod.youngs_modulus),
        ("P", scene.drive.P),
    ]:
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be positive and finite, got {v!r}.")
    L = float(rod.length)
    grid = np.unique(np.concatenate([np.linspace(0.0, L, 513), s_np]))
    values = _profile_values(rod, jnp.asarray(grid))
    for name, v in values.items():
        v = np.asarray(v)
        bad = ~(np.isfinite(v) & (v > 0))
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"`{name}` must be positive and finite on the whole rod [0, {L:g}], got "
                f"{name}({grid[i]:.6g}) = {v[i]!r}."
            )


def _as_points(x, name, minimum):
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"`{name}` must be 1-d, got shape {arr.shape}.")
    if arr.shape[0] < minimum:
        raise ValueError(f"`{name}` needs at least {minimum} point(s), got {arr.shape[0]}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            f"`{name}` must be finite, got non-finite entries: {arr[~np.isfinite(arr)][:5]!r}."
        )
    return arr


def _grid_arrays(s_np, L):
    """Grid-quadrature data for output points `s_np` (numpy, computed once per grid)."""
    pts = s_np
    if pts[0] > 0:
        pts = np.concatenate([[0.0], pts])
    if pts[-1] < L:
        pts = np.concatenate([pts, [L]])
    out_index = np.searchsorted(pts, s_np)
    w_hi, _ = _quadrature.grid_weights(pts, 8)
    w_lo, _ = _quadrature.grid_weights(pts, 6)
    dtype = jnp.result_type(float)
    return dict(
        points=jnp.asarray(pts, dtype),
        out_index=jnp.asarray(out_index),
        w_hi=jnp.asarray(w_hi, dtype),
        w_lo=jnp.asarray(w_lo, dtype),
    )


def default_tolerances(dtype) -> tuple[float, float]:
    """The ODE solver's default (rtol, atol) for a float dtype."""
    return (1e-6, 1e-8) if jnp.finfo(dtype).bits < 64 else (1e-13, 1e-14)


def simulate(
    scene: Scene,
    *,
    scheme: str | None = None,
    amplitude: str | None = None,
    s=None,
    t=None,
    outputs=OUTPUTS,
    throw: bool = True,
    solver=None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 16384,
    adjoint=None,
    prefix_method: str = "expm",
    quad_nodes: int | None = None,
    quad_panels: int | None = None,
    quad_tol: float | None = None,
    quadrature: str = "gauss",
    kappa_limit: float = 20.0,
) -> Result:
    r"""Simulate an oscillating rod: $\theta(s,t)$, $\kappa$, $r(s,t)$ and the tip path.

    For each mode, $b$ solves (4.4)
    $\frac{B}{m^2P^2\rho} b'''' + \frac{B'}{m^2P^2\rho} b''' + I b'' - b = 0$ from $\gamma$/$\delta$
    (or four two-point conditions), $a = -b''/(m^2P^2\rho)$ (4.9),
    $\theta = \sum_\text{modes} a_1\cos(mPt) + a_2\sin(mPt)$ (3.18), and
    $r = r_0 + \int_0^s(\cos\theta, \sin\theta)\,ds'$ (2.11).

    Args:
        scene: a `jaxrod.Scene`.
        scheme: `"continuous"` (coefficients vary along $s$; one ODE solve from 0 to $L$) or
            `"prefix"` (the appendix's method: point $s_i$ uses coefficients frozen at $s_i$ on
            $[0, s_i]$, solved exactly by matrix exponentials). Default: `scene.settings.scheme`.
        amplitude: `"equation"` ($-1/(m^2P^2\rho)$, eq. 4.9) or `"appendix"` (the appendix code's
            `-1/m**2*P**2*rho`, i.e. $-P^2\rho/m^2$). Default: `scene.settings.amplitude`.
        s: `(N,)` increasing arc-length points in $[0, L]$, $N \ge 2$. Default
            `linspace(0, L, points + 1)` (base included).
        t: `(T,)` non-decreasing finite times. Default `linspace(0, t_end, frames)`.
        outputs: any of `"r"`, `"theta"`, `"kappa"`, `"tip"`; the others are not computed
            (prefix scheme, tip only: a single prefix).
        throw: raise `SimulationError` when the numerics are not trustworthy (non-finite,
            failed solve, unresolved quadrature, ill-conditioned BVP). With `throw=False` the
            result is returned and `result.validity.ok` is false.
        solver, rtol, atol, max_steps, adjoint: passed to `diffrax.diffeqsolve` (continuous scheme,
            or `prefix_method="diffrax"`). Defaults: `diffrax.Dopri8()`, `PIDController(rtol,
            atol)` with rtol, atol = 1e-13, 1e-14 in float64 (1e-6, 1e-8 in float32), and
            `diffrax.RecursiveCheckpointAdjoint()` (use `diffrax.ForwardMode()` for `jax.jacfwd`).
            Any diffrax solver can be passed (e.g. an implicit one such as `diffrax.Kvaerno5()`);
            the growing solutions of (4.4) make the problem non-stiff but ill-conditioned, and
            an explicit high-order solver is the better default.
        prefix_method: `"expm"` (exact) or `"diffrax"`.
        quad_nodes, quad_panels: Gauss–Legendre nodes per panel and panels per interval
            (continuous: between consecutive output points; prefix: over each $[0, s_i]$). With
            `quad_panels=None`, panels are chosen automatically and doubled (up to 4 times) until
            the quadrature error estimate meets `quad_tol` (concrete inputs only).
        quad_tol: tolerance for the quadrature error estimate (default $10^{-10}L$ in float64).
        quadrature: continuous scheme only. `"grid"`: integrate on the output points themselves
            (plus 0 and $L$) with 8th-order local interpolatory weights, error-checked against 6th
            order: no evaluation beyond the outputs. `"gauss"` (default): Gauss–Legendre panels
            between output points. `"auto"`: `"grid"` when there are at least 64 points and its
            estimate meets `quad_tol`, else `"gauss"`. The prefix scheme always uses Gauss panels.
        kappa_limit: curvature beyond which the model's small-curvature assumption is reported as
            violated (default 20, the seed's Section 6.3.1).

    Returns:
        A `jaxrod.Result`.

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> scene = jaxrod.Scene(
        ...     rod=jaxrod.Rod(2.0, radius=1.0, density=1.0, youngs_modulus=40.0),
        ...     drive=jaxrod.Drive(P=1.0, modes=[jaxrod.Mode(2.0, [0.1, 0, 0, 0], [0, 0.1, 0, 0])]),
        ... )
        >>> res = jaxrod.simulate(scene, s=[0.0, 1.0, 2.0], t=[0.0, 0.5])
        >>> res.r.shape, bool(res.validity.ok)
        ((2, 3, 2), True)
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"`scene` must be a jaxrod.Scene, got {type(scene).__name__}.")
    settings = scene.settings
    scheme = settings.scheme if scheme is None else scheme
    amplitude = settings.amplitude if amplitude is None else amplitude
    if scheme not in SCHEMES:
        raise ValueError(f"`scheme` must be one of {SCHEMES}, got {scheme!r}.")
    if amplitude not in AMPLITUDES:
        raise ValueError(f"`amplitude` must be one of {AMPLITUDES}, got {amplitude!r}.")
    if isinstance(outputs, str):
        outputs = (outputs,)
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in OUTPUTS]
    if bad or not outputs:
        raise ValueError(f"`outputs` must be a non-empty subset of {OUTPUTS}, got {outputs!r}.")
    if prefix_method not in ("expm", "diffrax"):
        raise ValueError(f"`prefix_method` must be 'expm' or 'diffrax', got {prefix_method!r}.")
    if kappa_limit <= 0:
        raise ValueError(f"`kappa_limit` must be positive, got {kappa_limit!r}.")
    dtype = jnp.result_type(float)
    default_rtol, default_atol = default_tolerances(dtype)
    rtol = default_rtol if rtol is None else rtol
    atol = default_atol if atol is None else atol
    concrete = _is_concrete(scene)
    L = float(scene.rod.length) if concrete else None

    if s is None:
        if not concrete:
            raise ValueError("`s` must be given explicitly when the rod length is traced.")
        s_np = np.linspace(0.0, L, settings.points + 1)
    else:
        s_np = _as_points(s, "s", 2)
        if np.any(np.diff(s_np) <= 0):
            raise ValueError(f"`s` must be strictly increasing, got {s_np[:8]!r}...")
        rel = 16 * float(jnp.finfo(jnp.result_type(float)).eps)
        if concrete and (s_np[0] < 0 or s_np[-1] > L * (1 + rel)):
            raise ValueError(
                f"`s` must lie in [0, L] = [0, {L:g}], got range [{s_np[0]:g}, {s_np[-1]:g}]."
            )
    if t is None:
        t_np = np.linspace(0.0, settings.t_end, settings.frames)
    else:
        t_np = _as_points(t, "t", 1)
        if np.any(np.diff(t_np) < 0):
            raise ValueError(f"`t` must be sorted (non-decreasing), got {t_np[:8]!r}...")
    if concrete:
        s_np = np.minimum(s_np, L)
        _validate_scene(scene, s_np)

    if quad_nodes is None:
        quad_nodes = 3 if scheme == "continuous" else 12
    auto = quad_panels is None
    if auto:
        n_int = max(len(s_np) - 1, 1)
        quad_panels = max(1, math.ceil(256 / n_int)) if scheme == "continuous" else 2
    if quad_nodes < 1 or quad_panels < 1:
        raise ValueError(
            f"`quad_nodes` and `quad_panels` must be >= 1, got {quad_nodes}, {quad_panels}."
        )
    opts = dict(
        scheme=scheme,
        amplitude=amplitude,
        outputs=outputs,
        solver=diffrax.Dopri8() if solver is None else solver,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        prefix_method=prefix_method,
        nodes=int(quad_nodes),
        panels=int(quad_panels),
        quad_tol=quad_tol,
        kappa_limit=float(kappa_limit),
    )
    s_j = jnp.asarray(s_np, dtype)
    t_j = jnp.asarray(t_np, dtype)
    opts["squarings"] = (
        _squarings(scene, s_j)
        if scheme == "prefix" and prefix_method == "expm" and concrete
        else _ode._MAX_SQUARINGS
    )

    if quadrature not in ("auto", "grid", "gauss"):
        raise ValueError(f"`quadrature` must be 'auto', 'grid' or 'gauss', got {quadrature!r}.")
    grid = None
    use_grid = scheme == "continuous" and (
        quadrature == "grid" or (quadrature == "auto" and len(s_np) >= 64)
    )
    if use_grid:
        if not concrete:
            raise ValueError("`quadrature='grid'` needs a concrete rod length.")
        grid = _grid_arrays(s_np, L)

    def run(panels, use_grid):
        opts["panels"] = panels
        opts["quadrature"] = "grid" if use_grid else "gauss"
        return _simulate_core(
            scene, s_j, t_j, grid if use_grid else None, tuple(sorted(opts.items()))
        )

    res = run(quad_panels, use_grid)
    if use_grid and quadrature == "auto" and concrete and not bool(res.validity.quad_ok):
        res = run(quad_panels, False)
    if concrete and auto and not (use_grid and bool(res.validity.quad_ok)):
        for _ in range(4):
            v = res.validity
            # Refining helps a smooth θ that turns a few times; it cannot resolve a θ of
            # thousands of radians (overflowing growth): report that instead of grinding.
            if bool(v.quad_ok) or not bool(v.finite & v.ode_ok) or float(v.max_abs_theta) > 1e3:
                break
            res = run(2 * opts["panels"], False)
    if throw:
        if concrete:
            if not bool(res.validity.ok):
                raise SimulationError(
                    f"simulation of scene {scene.name or '<unnamed>'!r} ({scheme} scheme) is not "
                    f"trustworthy:\n{res.validity.report()}\n(pass throw=False to get the result "
                    "marked invalid)"
                )
        else:
            res = eqx.error_if(
                res,
                ~res.validity.ok,
                "jaxrod: simulation is not trustworthy (non-finite, failed ODE solve, "
                "unresolved quadrature or ill-conditioned BVP); see result.validity with "
                "throw=False",
            )
    return res


def theta_basis(scene: Scene, *, s=None, scheme: str | None = None, amplitude: str | None = None):
    r"""The linear map from initial conditions to $\theta$, for fitting $\gamma$/$\delta$.

    For fixed structure, $\theta$ is linear in $\gamma$, $\delta$:
    $\theta(s,t) = \sum_\text{modes}\sum_j \beta_j(s)\,(\gamma_j\cos(mPt) + \delta_j\sin(mPt))$.

    Args:
        scene: a scene whose modes are all initial-value modes.
        s: `(N,)` points (default as in `simulate`).

    Returns:
        `(n_modes, 4, N)` array of $\beta_j(s)$ (at prefix ends, for the prefix scheme).
    """
    if any(mode.is_bvp for mode in scene.drive.modes):
        raise ValueError("`theta_basis` needs initial-value modes (gamma/delta), not `bvp`.")
    scheme = scene.settings.scheme if scheme is None else scheme
    amplitude = scene.settings.amplitude if amplitude is None else amplitude
    if scheme not in SCHEMES:
        raise ValueError(f"`scheme` must be one of {SCHEMES}, got {scheme!r}.")
    if amplitude not in AMPLITUDES:
        raise ValueError(f"`amplitude` must be one of {AMPLITUDES}, got {amplitude!r}.")
    if s is None:
        s = np.linspace(0.0, float(scene.rod.length), scene.settings.points + 1)
    return _theta_basis(scene, jnp.asarray(s, jnp.result_type(float)), scheme, amplitude)


@eqx.filter_jit
def _theta_basis(scene, s, scheme, amplitude):
    rod, drive = scene.rod, scene.drive
    dtype = s.dtype
    index, m_modes, omega, omega_modes = _mode_arrays(scene, dtype)
    rho = jax.vmap(rod.density)(s)
    if scheme == "continuous":
        phi, _, _ = _ode.continuous_fundamental(
            rod,
            omega,
            s,
            solver=diffrax.Dopri8(),
            rtol=1e-13,
            atol=1e-14,
            max_steps=16384,
            adjoint=diffrax.RecursiveCheckpointAdjoint(),
        )
    else:
        c0, c2, c3 = _ode.frozen_operator(rod, omega, s)
        phi = _ode.prefix_fundamental_expm(c0, c2, c3, s[:, None], rod.length.astype(dtype))[:, 0]
    rows = phi[:, jnp.asarray(index), 2, :]  # (N, n_modes, 4)
    f = _amplitude_factor(amplitude, omega_modes, m_modes, drive.P, rho[:, None])  # (N, k)
    return jnp.transpose(f[:, :, None] * rows, (1, 2, 0))
