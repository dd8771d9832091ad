# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Fitting a passive rod to a real, active cilium
#
# The data (`data/paramecium-cilium/`, see its README and LICENSE) is one beat of a cilium on
# *Paramecium*, traced from Machemer's 1972 high-speed film, reconstructed in 3D and smoothed
# upstream, projected on the beat plane: 20 frames, 121 points along 10 µm, period 31.25 ms.
#
# The jaxrod model is a **passive** elastic rod driven at its base: its tangent angle is
# $\theta(s,t) = \theta_0 + \sum_m a_{1m}(s)\cos(mPt) + a_{2m}(s)\sin(mPt)$, where each $a(s)$
# solves the rod's fourth-order ODE (4.4) for the given $R(s)$, and the rod is planar and
# inextensible. A cilium is none of these: it is bent by dynein motors along its whole length (a
# power stroke and a recovery stroke), and it leaves the beat plane. So the question is not "does
# it fit" but *how much* of the beat this form can carry, and where the rest goes. We answer it by
# fitting with several modes (the beat's harmonics $m = 1, 2, 3$) and by comparing with kinematic
# fits of the same data that drop the model's constraints one at a time.
#
# Set `JAXROD_NOTEBOOK_FAST=1` to run at reduced size (CI).

# %%
import json
import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fitting  # noqa: E402
import jaxrod  # noqa: E402
from fitting import cli  # noqa: E402

FAST = os.environ.get("JAXROD_NOTEBOOK_FAST", "") not in ("", "0")
HERE = os.path.dirname(os.path.abspath("__file__"))
ROOT = HERE if os.path.isdir(os.path.join(HERE, "data")) else os.path.dirname(HERE)
TARGET = os.path.join(ROOT, "data", "paramecium-cilium", "cilium_beat.npz")
target = fitting.load_target(TARGET)
L, T = target.length, target.period
print(f"{target.frames} frames, {target.s.size} points, L = {L:.3g} µm, period = {T * 1e3:.4g} ms")
print("keys not used by the fit:", target.extra_keys)

# %% [markdown]
# ## The data
# The projected centre-line is shorter than 10 µm in most frames (the cilium leaves the beat plane
# during the recovery stroke): no planar inextensible rod can match those frames exactly.

# %%
seg = np.linalg.norm(np.diff(target.centerline, axis=1), axis=-1).sum(axis=1)
fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
for k in range(target.frames):
    ax[0].plot(*target.centerline[k].T, color=plt.cm.twilight(k / target.frames), lw=1.2)
ax[0].set_aspect("equal")
ax[0].set_title("projected centre-lines, one beat (colour: phase)")
ax[1].plot(target.t * 1e3, seg, "o-")
ax[1].axhline(L, color="0.5", ls="--", label="3D length L")
ax[1].set_xlabel("t (ms)")
ax[1].set_ylabel("projected length (µm)")
ax[1].legend()
plt.tight_layout()

# %% [markdown]
# ## The fit
# `jaxrod fit` with three modes ($m = 1, 2, 3$, i.e. the first three harmonics of the beat), R(s) on
# a 4-knot log-spline, $\gamma$/$\delta$ per mode and the base angle, by Levenberg–Marquardt on
# all of them (the default method; each candidate's $\gamma$/$\delta$ re-solved for its radius). The
# structure (E, $\rho$) is the default nondimensional rod (sperm number 3 for $m = 1$); only R(s)'s
# profile and the combination $E c^4/\rho$ matter, and the report says which of them the data fix.

# %%
out_dir = os.path.join(tempfile.mkdtemp(), "cilium_fit")
args = [
    TARGET,
    "--modes",
    "1,2,3",
    "--knots",
    "4",
    "--fit",
    "radius,gamma,delta,angle",
    "--scheme",
    "continuous",
    "--out",
    out_dir,
    "--no-progress",
]
if FAST:
    args += ["--starts", "1", "--lm-steps", "12", "--max-points", "21"]
else:
    args += ["--starts", "2"]
print("jaxrod fit", " ".join(os.path.relpath(a, ROOT) if a.startswith(ROOT) else a for a in args))
assert cli.main(args) == 0
report = json.load(open(os.path.join(out_dir, "report.json")))
print(json.dumps(report["rms"], indent=1))
print("seconds:", round(report["optimisation"]["seconds"], 1))

# %% [markdown]
# ## What the report says

# %%
for line in report["identifiability"]["statements"]:
    print("-", line)
print("validity of the fitted scene:", report["validity"]["ok"], report["validity"]["problems"])

# %% [markdown]
# ## Target vs fit
# The fitted scene is `fit.toml`; simulating it with `jaxrod.load_scene` + `jaxrod.simulate` (what
# `jaxrod simulate fit.toml` does) gives the fit at the data's points and frames.

# %%
scene = jaxrod.load_scene(os.path.join(out_dir, "fit.toml"))
sim = jaxrod.simulate(scene, s=target.s, t=target.t, throw=False)
r_fit = np.asarray(sim.r)  # fit.toml holds the fitted base angle ([solve] base_angle)
err = np.linalg.norm(r_fit - target.centerline, axis=-1)
print(
    f"RMS over all points and frames: {np.sqrt(np.mean(err**2)):.3g} µm "
    f"({np.sqrt(np.mean(err**2)) / L:.1%} of L); worst frame "
    f"{np.sqrt(np.mean(err**2, axis=1)).max():.3g} µm"
)

fig, axes = plt.subplots(2, 5, figsize=(15, 6.5), sharex=True, sharey=True)
for ax, k in zip(axes.ravel(), range(0, target.frames, 2), strict=False):
    ax.plot(*target.centerline[k].T, "k.", ms=2, label="data (projected)")
    ax.plot(*r_fit[k].T, "C3-", lw=2, label="passive rod fit")
    ax.set_title(f"t = {target.t[k] * 1e3:.3g} ms, len {seg[k]:.3g} µm", fontsize=9)
    ax.set_aspect("equal")
axes[0, 0].legend(fontsize=7)
plt.tight_layout()

# %%
fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
ax[0].plot(*target.tip.T, "ko-", ms=3, lw=0.6, label="data tip")
ax[0].plot(*r_fit[:, -1].T, "C3x-", label="fit tip")
ax[0].set_aspect("equal")
ax[0].legend()
ax[0].set_title("tip path")
ax[1].plot(target.t * 1e3, np.sqrt(np.mean(err**2, axis=1)), "C3o-", label="fit, RMS over s")
ax[1].set_xlabel("t (ms)")
ax[1].set_ylabel("error (µm)")
ax[1].legend()
plt.tight_layout()

# %% [markdown]
# ## Where the error comes from: kinematic fits of the same data
# To see what the *form* of the model costs, fit the data with planar inextensible rods whose
# $\theta(s,t)$ is free of any mechanics: each temporal harmonic's spatial shape is an arbitrary
# polynomial of degree 11 in $s$ (12 coefficients), fitted by least squares on the positions (the
# same loss as the rod fit; Levenberg–Marquardt with a JAX Jacobian). Going down the table adds one
# constraint of the passive model at a time:
#
# 1. a mean shape plus 3 harmonics — only planarity, inextensibility and the truncation;
# 2. the mean shape replaced by one rigid base angle — the passive model's zero time-mean form;
# 3. 2 or 1 harmonics instead of 3;
# 4. the rod fit: the shapes must also solve the rod ODE (4.4) with a smooth $R(s)$ (4 + 8 per mode
#    parameters instead of 12 per shape).

# %%
import jax.numpy as jnp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

d = np.diff(target.centerline, axis=1)
ang = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=1)  # data tangent angles (start values)
ang += (np.unwrap(ang[:, 0]) - ang[:, 0])[:, None]
ds = np.diff(target.s)
w = 2 * np.pi / T
s_mid = 0.5 * (target.s[1:] + target.s[:-1]) / L
shapes = np.polynomial.legendre.legvander(2 * s_mid - 1, 11)  # (segments, 12)


def positions(theta):
    steps = ds[None, :, None] * jnp.stack([jnp.cos(theta), jnp.sin(theta)], -1)
    return jnp.concatenate([jnp.zeros((theta.shape[0], 1, 2)), jnp.cumsum(steps, axis=1)], axis=1)


def kinematic_fit(n_harmonics, mean_shape):
    cols = [np.ones_like(target.t)] if mean_shape else []
    for m in range(1, n_harmonics + 1):
        cols += [np.cos(m * w * target.t), np.sin(m * w * target.t)]
    basis = np.einsum("tk,sj->tskj", np.stack(cols, 1), shapes).reshape(target.frames, len(ds), -1)
    flat = basis.reshape(-1, basis.shape[-1])
    offset = 0.0 if mean_shape else ang.mean()
    x0, *_ = np.linalg.lstsq(flat, (ang - offset).ravel(), rcond=None)
    if not mean_shape:
        x0 = np.concatenate([[offset], x0])

    def theta(x):
        return jnp.einsum("tsk,k->ts", basis, x) if mean_shape else x[0] + basis @ x[1:]

    def res(x):
        return (positions(theta(x)) - target.centerline).ravel()

    f, jac = jax.jit(res), jax.jit(jax.jacfwd(res))
    sol = least_squares(
        lambda x: np.asarray(f(x)), x0, jac=lambda x: np.asarray(jac(x)), method="lm", max_nfev=100
    )
    r = np.asarray(f(sol.x)).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(r**2, -1)))), x0.size


ladder = {}
for n, mean in [(3, True), (3, False), (2, False), (1, False)]:
    label = f"{'mean shape' if mean else 'base angle'} + {n} harmonic(s), free shapes"
    ladder[label] = kinematic_fit(n, mean)
n_rod = len(report["identifiability"]["parameter_names"])
ladder["passive rod fit (ODE shapes, smooth R), 3 modes"] = (float(np.sqrt(np.mean(err**2))), n_rod)
for k, (v, n) in ladder.items():
    print(f"{k:50s} {n:4d} parameters: RMS {v:6.3f} µm ({v / L:6.1%} of L)")

# %% [markdown]
# ## Fitted R(s)
# Read it together with the report's statements: where the standard error of $\log R$ is large, or
# the stiffness regime makes R(s) irrelevant, the curve is not a measurement.

# %%
for k in report["fitted"]["radius"]["knots"]:
    print(
        f"s = {k['s']:5.2f} µm: R = {k['R']:.4g} ± {k['relative_se_R']:.2g} (relative), "
        f"{k['status']}"
    )
from IPython.display import Image, display  # noqa: E402

display(Image(os.path.join(out_dir, "radius.png")))
display(Image(os.path.join(out_dir, "loss.png")))

# %% [markdown]
# ## What the passive model can and cannot capture
#
# **Can:** the beat's dominant harmonics as travelling bends along the rod (each mode's $a_1$, $a_2$
# with different shapes make a wave), the large rotation of the whole cilium between power and
# recovery stroke (through $\theta(0,t)$ and the base angle), and a smooth stiffness taper if the
# data asked for one.
#
# **Cannot:** (i) the cilium's *time-averaged* curvature: every mode has zero time-mean, so the only
# static shape is one rigid base angle — in the table above, replacing the free mean shape by a base
# angle costs more than anything else; (ii) the length change of the projection — the beat is
# three-dimensional and a planar inextensible rod keeps its 10 µm (even the freest kinematic rod in
# the table cannot follow the foreshortened frames exactly); (iii) waveform detail beyond the
# harmonics kept, and shapes outside the rod ODE's four-dimensional solution space per mode (the
# last row against the second); (iv) the
# physics: the real beat is driven by internal motors distributed along the axoneme, while this rod
# is passive, so its fitted $\gamma$/$\delta$ and R(s) are a *description* of the waveform within
# the model's solution space, not a measurement of the cilium's stiffness. E, $\rho$ and the radius
# scale enter only as combinations (see the report), and no value here should be quoted as the
# cilium's radius.

# %% [markdown]
# ## The same cilium in water: a refit with drag
# A cilium beats in water, at a Reynolds number near $10^{-4}$: its inertia is negligible and the
# fluid's drag is what the elastic forces balance (issue 27; `jaxrod.model._medium`). The fit
# above is in a vacuum, where the only time scale is the rod's inertia. Here the same data are
# refitted with a medium on the base scene (`--scene` with `[medium]`): a rod of the cilium's
# 10 µm, $\xi_\parallel = \xi_\perp/2$, a mass per length $10^{-5}$ of $\xi_\perp/\omega$ (the
# viscous limit), and $E$ chosen so that the uniform rod has the sperm number
# $\mathrm{Sp} = L(\xi_\perp\omega/B)^{1/4} = 3.6$, about that of a 0.2 µm axoneme with
# $B \approx 25$ pN µm² in water at this beat's frequency. In the viscous limit only $B/\xi_\perp$
# enters the shapes, so the radius scale stands for it; the report's statements say what the data
# determine. The numbers are reported as they come: whether the drag makes a passive rod carry more
# of an actively driven beat is the question.

# %%
water_scene = os.path.join(os.path.dirname(out_dir), "cilium_in_water.toml")
P_beat = 2 * np.pi / T
zeros = "gamma = [0, 0, 0, 0], delta = [0, 0, 0, 0]"
modes_toml = ", ".join(f"{{ m = {m}, {zeros} }}" for m in (1, 2, 3))
R0, XI, SP = 0.1, 1.0, 3.6
E = (L**4 * XI * P_beat / SP**4) / (np.pi * R0**4 / 4)  # Sp^4 = L^4 xi omega / (E pi R^4 / 4)
with open(water_scene, "w") as fh:
    fh.write(
        f"""[scene]
name = "cilium-in-water"
description = "a passive rod of the cilium's length in water (the viscous limit), Sp = {SP}"

[rod]
length = {L!r}
radius = {R0!r}
density = {1e-5 * XI / P_beat!r}
youngs_modulus = {E!r}

[medium]
normal = {XI!r}
tangential = {XI / 2!r}

[drive]
P = {P_beat!r}
modes = [{modes_toml}]

[solve]
scheme = "continuous"
"""
    )
water_dir = os.path.join(os.path.dirname(out_dir), "cilium_fit_water")
water_args = [a if a != out_dir else water_dir for a in args] + ["--scene", water_scene]
assert cli.main(water_args) == 0
water = json.load(open(os.path.join(water_dir, "report.json")))
for name, rep in (("vacuum", report), ("water", water)):
    print(
        f"{name:7s}: RMS {rep['rms']['data_units']:.4g} µm "
        f"({rep['rms']['fraction_of_L']:.2%} of L), "
        f"{rep['optimisation']['seconds']:.0f} s"
    )
for line in water["identifiability"]["statements"]:
    if "Stiffness regime" in line or "R(s)" in line or "radius scale" in line:
        print("-", line)
