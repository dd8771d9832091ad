r"""Uncertainty and identifiability at the optimum: Gauss–Newton standard errors and what the data
cannot determine.

With residuals $\text{res}_i = \sqrt{w_i}\,(r_i(p) - r_i^*)$ ($\sum w_i = 1$) and noise of variance
$\sigma^2/w_i$ per coordinate, $\text{Cov}(p) \approx \hat s^2 (J^TJ)^{-1}$, $\hat s^2 =
\text{loss}/(n - p)$, with $J = \partial\,\text{res}/\partial p$ at the optimum. All parameters are
in natural O(1) units (log R, log scales, radians, $u$ in radians of $\theta$, base in units of L),
so the SVD $J = U S V^T$ is meaningful: a direction $v_i$ moves the rod by $S_i$ (weighted RMS,
units of L) per unit step, and its standard error is $\hat s / S_i$. A direction is *undetermined*
when that error exceeds 1 (a factor e in R, a radian, a rod length), *poorly determined* above 0.1.
So that noise-free synthetic data cannot hide a structural degeneracy, the noise is floored at
$10^{-6}L$."""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from . import _problem as P

UNDETERMINED = 1.0
POORLY = 0.1
NOISE_FLOOR = 1e-6  # units of L, per coordinate


@eqx.filter_jit
def _jacobian(problem: P.Problem, sub: dict):
    x, unravel = ravel_pytree(sub)

    def res(xv):
        return problem.residuals(unravel(xv), adjoint=diffrax.ForwardMode())

    return jax.jacfwd(res)(x)


def jacobian(problem: P.Problem, params: dict):
    """(J, names, x): the Jacobian of the residuals w.r.t. every fitted scalar, in natural units."""
    keys = [k for k in P.FIT_NAMES if k in params]
    sub = {k: params[k] for k in keys}
    x, _ = ravel_pytree(sub)
    # the problem as an argument: one compiled Jacobian serves every target of one structure
    J = _jacobian(P.as_argument(problem), sub)
    names_by_key = P.parameter_names(problem)
    # ravel_pytree orders dict keys sorted
    names = [n for k in sorted(sub) for n in names_by_key[k]]
    return np.asarray(J), names, np.asarray(x), sorted(sub)


@eqx.filter_jit
def _profiles_on_a_grid(problem: P.Problem, params: dict):
    """B, I, rho (and the medium's normal drag, or None) at 65 points of the nondimensional rod,
    and its P: one compiled program (evaluated eagerly, each operation would be one)."""
    scene = problem.scene_nd(params)
    rod = scene.rod
    s = jnp.linspace(0.0, 1.0, 65)
    xi = None if scene.medium is None else jax.vmap(scene.medium.normal)(s)
    return (
        jax.vmap(rod.bending_stiffness)(s),
        jax.vmap(rod.moment_of_inertia)(s),
        jax.vmap(rod.density)(s),
        jnp.asarray(scene.drive.P),
        xi,
    )


def _stiffness_regime(problem: P.Problem, params: dict) -> dict:
    """Sperm number Sp(s) = (omega^2 rho / B)^(1/4) (L = 1) per mode, and eta = c2^2/c0; in a
    medium Sp = (omega^2 |rho + i xi/omega| / B)^(1/4), (omega xi/B)^(1/4) without mass."""
    B, inertia, rho, P_nd, xi = jax.tree.map(
        np.asarray, _profiles_on_a_grid(P.as_argument(problem), params)
    )
    P_nd = float(P_nd)
    out, sps = [], []
    for m in problem.modes:
        w2 = (m * P_nd) ** 2
        if xi is None:
            c0 = w2 * rho / B
            c2 = inertia * c0
        else:  # |c0| of the complex mass rho + i xi/omega (jaxrod.model._medium)
            c0 = w2 * np.hypot(rho, xi / (m * P_nd)) / B
            c2 = inertia * w2 * rho / B
        sp = c0**0.25
        sps.append(sp)
        out.append(
            {
                "m": m,
                "sperm_number_min": float(sp.min()),
                "sperm_number_max": float(sp.max()),
                "eta_max": float(np.max(c2**2 / c0)),
            }
        )
    sp_max = max(o["sperm_number_max"] for o in out)
    sp_min = min(o["sperm_number_min"] for o in out)
    eta = max(o["eta_max"] for o in out)
    # share of the rod where even the most flexible mode is very stiff (Sp < 1)
    stiff_share = float(np.mean(np.max(np.stack(sps), axis=0) < 1.0))
    b_mode = problem.base_scene.rod.b_prime_mode
    sp_text = f"sperm number Sp = L(m^2P^2rho/B)^(1/4) in [{sp_min:.3g}, {sp_max:.3g}]"
    if xi is not None:
        sp_text = (
            f"sperm number Sp = L(m^2P^2|rho + i xi/(mP)|/B)^(1/4) in the medium in "
            f"[{sp_min:.3g}, {sp_max:.3g}]"
        )
    if sp_max < 1.0:
        regime = "very stiff"
        if b_mode == "zero":
            text = (
                f"very stiff ({sp_text}, all < 1): b'''' ~ 0, b is nearly a cubic and theta "
                "nearly linear in s, and with the B' term dropped R(s) has almost no effect on the "
                "motion: the data cannot determine R(s)."
            )
        else:
            text = (
                f"very stiff ({sp_text}, all < 1): (B b''')' ~ 0, so R(s) barely matters: it "
                "enters only through B'/B = 4R'/R (its shape, never its scale), weighted by "
                "gamma_4/delta_4."
            )
    elif sp_min < 1.0:
        regime = "partly very stiff"
        text = (
            f"{sp_text}: below 1 (very stiff, where R(s) barely matters) on "
            f"{stiff_share:.0%} of the rod for every mode, of order 1-10 or more elsewhere."
        )
    elif sp_min > 10.0:
        regime = "very flexible"
        text = (
            f"very flexible ({sp_text}, all > 10): the mode solutions grow like e^(Sp s), so "
            "small changes of R(s) or gamma/delta move the tip a lot; expect an ill-conditioned "
            "fit."
        )
    elif sp_max > 10.0:
        regime = "partly very flexible"
        text = (
            f"{sp_text}: above 10 in places (the solutions grow like e^(Sp s) there; an "
            "ill-conditioned fit), of order 1-10 elsewhere."
        )
    else:
        regime = "R(s) matters"
        text = f"{sp_text}: of order 1-10, where R(s) shapes the motion (seed NOTES item 5)."
    return {"regime": regime, "text": text, "modes": out, "eta_max": eta}


def _direction_text(v, names, tol=0.25) -> str:
    order = np.argsort(-np.abs(v))
    parts = [f"{v[i]:+.2f} {names[i]}" for i in order if abs(v[i]) >= tol * np.abs(v).max()]
    return " ".join(parts[:8]) + (" ..." if len(parts) > 8 else "")


def analyse(problem: P.Problem, params: dict) -> dict:
    """The identifiability part of report.json (see the module docstring)."""
    J, names, x, keys = jacobian(problem, params)
    n, p = J.shape
    from ._optimisers import loss_program

    loss = float(loss_program()(P.as_argument(problem), params))
    dof = max(n - p, 1)
    s_hat = math.sqrt(loss / dof)
    # per-coordinate noise estimate in units of L (weights sum to 1 over points; n = 2 * points)
    w = np.broadcast_to(np.asarray(problem.weights), problem.data.shape[:-1])
    n_points = int(np.count_nonzero(w))
    noise_nd = s_hat * math.sqrt(n_points)
    floor = NOISE_FLOOR / math.sqrt(n_points)
    s_eff = max(s_hat, floor)
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(divide="ignore"):
        se_dir = np.where(S > 0, s_eff / S, np.inf)
    directions = []
    for i in range(len(S)):
        status = (
            "undetermined"
            if se_dir[i] > UNDETERMINED
            else "poorly determined"
            if se_dir[i] > POORLY
            else "determined"
        )
        directions.append(
            {
                "singular_value": float(S[i]),
                "standard_error": float(se_dir[i]) if np.isfinite(se_dir[i]) else None,
                "status": status,
                "direction": _direction_text(Vt[i], names),
                "vector": [float(a) for a in Vt[i]],
            }
        )
    # marginal standard errors: pseudo-inverse, numerically-zero directions give None
    keep = S > S.max() * 1e-13 if S.size else np.zeros(0, bool)
    cov = (Vt[keep].T / S[keep] ** 2) @ Vt[keep] * s_eff**2
    null_weight = (Vt[~keep] ** 2).sum(axis=0) if (~keep).any() else np.zeros(p)
    se = np.sqrt(np.maximum(np.diag(cov), 0))
    se = [None if null_weight[i] > 1e-6 else float(se[i]) for i in range(p)]
    undetermined = [d for d in directions if d["status"] == "undetermined"]
    return {
        "J": J,
        "names": names,
        "x": x,
        "cov": cov,
        "se": se,
        "singular_values": [float(v) for v in S],
        "directions": directions,
        "undetermined": undetermined,
        "noise_estimate_fraction_of_L": noise_nd,
        "noise_floor_fraction_of_L": NOISE_FLOOR,
        "n_data": n,
        "n_params": p,
        "regime": _stiffness_regime(problem, params),
    }


def radius_band(problem: P.Problem, params: dict, analysis: dict, s):
    r"""The fitted $R(s)$ at `s` (data units) and the standard error of $\log R(s)$ there (the
    Jacobian of $\log R$ with respect to the radius parameters, through their covariance), or
    None when the radius is not fitted. The band $R e^{\pm \text{se}}$ is one standard error."""
    s = jnp.asarray(np.asarray(s, dtype=float))
    R = np.asarray(jax.vmap(problem.radius_data(params))(s))
    if "radius" not in params:
        return R, None
    names = P.parameter_names(problem)["radius"]
    idx = [analysis["names"].index(n) for n in names]
    cov = analysis["cov"][np.ix_(idx, idx)]

    def log_r(pv):
        return jnp.log(jax.vmap(problem.radius_data({**params, "radius": pv}))(s))

    Js = np.asarray(jax.jacfwd(log_r)(jnp.asarray(params["radius"])))
    band = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Js, cov, Js), 0))
    return R, band
