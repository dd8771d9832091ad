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
# # A driven filament in a viscous fluid
#
# A passive elastic filament of length $L$ and bending stiffness $B(s)$, driven at its base and
# free at its tip, in a fluid whose resistive-force drag is $\xi_\perp$ across the filament and
# $\xi_\parallel$ along it (`jaxrod.Viscous`). Without inertia (a flagellum at Reynolds number
# $10^{-4}$: `density = 0`, allowed in a medium) the linear theory is
# $B y'''' = -\xi_\perp y_t$ (Machin 1958), and the one number of a uniform filament is the sperm
# number $\mathrm{Sp} = L(\xi_\perp\omega/B)^{1/4}$: the length over the distance a bending wave
# travels before the fluid damps it.
#
# This notebook
# 1. computes the mean thrust against Sp for three ways of driving the base (a heave with the
#    angle held, a heave with the base hinged, a pitch) with `jaxrod.propulsion`, from the
#    simulated nonlinear centre-line, and checks it against the small-amplitude closed form
#    written here in NumPy;
# 2. follows the wave along a long filament and compares its decay and its wavelength with the
#    semi-infinite solution;
# 3. maximises the thrust over a smooth stiffness profile $B(s)$ at fixed mean stiffness, with
#    `jax.grad` through the whole simulation, and compares the gain with the best uniform filament
#    and with what Peng, Elfring & Pak report;
# 4. measures $B$ from driven shapes: `fitting.fit` in the medium recovers the stiffness of a
#    hinged-heave filament from noisy synthetic centre-lines within its standard error, and
#    fitting stiffness and drag together shows that only their ratio is determined.
#
# Set `JAXROD_NOTEBOOK_FAST=1` to run at reduced size (CI).

# %%
import math
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import jaxrod  # noqa: E402

FAST = os.environ.get("JAXROD_NOTEBOOK_FAST", "") not in ("", "0")
OMEGA = 2 * math.pi  # one period per unit time
XI = 1.0  # the normal drag; the tangential one is half of it (a slender filament)
WATER = jaxrod.Viscous(normal=XI, tangential=XI / 2)
H = 0.01  # the drive's amplitude, in units of L: small, so the closed form applies


def filament(stiffness, length=1.0):
    """A filament without mass (the viscous limit) and without rotary inertia."""
    return jaxrod.Rod(
        length, 0.01, density=0.0, stiffness=stiffness, model="consistent", rotary_inertia=0.0
    )


DRIVES = {
    "heave, angle held": lambda: jaxrod.Heaved(H),
    "heave, hinged": lambda: jaxrod.Heaved(H, angle="free"),
    "pitch": lambda: jaxrod.Pitched(H),
}


def scene(rod, base, medium=WATER):
    mode = jaxrod.boundary_mode(rod, 1, OMEGA, base, "free", medium=medium)
    return jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [mode]), medium=medium)


# %% [markdown]
# ## 1. Thrust against the sperm number
#
# **The closed form.** With $y = \mathrm{Re}[Y(s)e^{-i\omega t}]$ the linear equation is
# $BY'''' = i\omega\xi_\perp Y$, so $Y = \sum_j c_je^{k_js}$ with $k_j^4 = i\omega\xi_\perp/B$.
# The base gives two conditions (held heave: $Y = h$, $Y' = 0$; hinged heave: $Y = h$,
# $Y'' = 0$; pitch: $Y = 0$, $Y' = a$), the free tip two more ($Y'' = Y''' = 0$). To second order
# in the amplitude the mean force of the fluid along the rod is
# $-\frac{\omega}{2}(\xi_\perp - \xi_\parallel)\int_0^L\mathrm{Im}(Y\bar Y')\,ds$ (Wiggins &
# Goldstein 1998; Lauga 2007), which is `jaxrod.propulsion`'s `thrust` (positive: the fluid
# pushes the rod towards its base, the way a swimmer's tail pushes its body).


# %%
def closed_form_thrust(sp, drive, h=H, nodes=64):
    """Mean thrust of the uniform filament (L = 1, omega = 2 pi, xi as above) at sperm number
    `sp`, to second order in the amplitude (NumPy only)."""
    B = XI * OMEGA / sp**4
    k = (1j * OMEGA * XI / B) ** 0.25 * np.exp(0.5j * np.pi * np.arange(4))
    shift = np.where(k.real > 0, 1.0, 0.0)  # each exponential scaled to at most 1 on [0, 1]

    def basis(x, order):
        return k**order * np.exp(np.multiply.outer(np.atleast_1d(x), k) - k * shift)

    base_rows = {
        "heave, angle held": ((0, 1), (h, 0.0)),
        "heave, hinged": ((0, 2), (h, 0.0)),
        "pitch": ((0, 1), (0.0, h)),
    }[drive]
    orders, values = base_rows
    rows = np.concatenate(
        [basis(0.0, orders[0]), basis(0.0, orders[1]), basis(1.0, 2), basis(1.0, 3)]
    )
    c = np.linalg.solve(rows, np.array([*values, 0.0, 0.0], complex))
    x, w = np.polynomial.legendre.leggauss(nodes)
    s, w = (x + 1) / 2, w / 2
    Y, dY = basis(s, 0) @ c, basis(s, 1) @ c
    return -(OMEGA / 2) * (XI - XI / 2) * np.sum(w * np.imag(Y * np.conj(dY)))


sps = np.geomspace(1.0, 12.0, 6 if FAST else 24)
thrust = {name: [] for name in DRIVES}
worst = 0.0
start = time.perf_counter()
for name, base in DRIVES.items():
    for sp in sps:
        out = jaxrod.propulsion(scene(filament(XI * OMEGA / sp**4), base()))
        assert bool(out.validity.ok), out.validity.report()
        thrust[name].append(float(out.thrust))
        want = closed_form_thrust(sp, name)
        worst = max(worst, abs(float(out.thrust) - want) / abs(want))
print(f"{3 * sps.size} filaments in {time.perf_counter() - start:.1f} s")
print(f"largest relative difference from the small-amplitude closed form: {worst:.2g}")

# %% [markdown]
# The difference is of the order the closed form leaves out: the nonlinear simulation keeps the
# terms of order $(kh)^2$ beyond the second-order force (here $h = 0.01L$). Thrust is normalised
# by $\xi_\perp\omega h^2L$:

# %%
fine = np.geomspace(1.0, 12.0, 200)
fig, ax = plt.subplots(figsize=(6.4, 4.0))
for (name, values), color in zip(thrust.items(), ("C0", "C1", "C2"), strict=True):
    scale = XI * OMEGA * H**2
    ax.plot(fine, [closed_form_thrust(sp, name) / scale for sp in fine], color=color, lw=1)
    ax.plot(sps, np.asarray(values) / scale, "o", color=color, ms=4, label=name)
ax.set_xscale("log")
ax.set_xlabel(r"sperm number Sp = $L(\xi_\perp\omega/B)^{1/4}$")
ax.set_ylabel(r"thrust / ($\xi_\perp\omega h^2 L$)")
ax.set_title("jaxrod.propulsion (points) and the small-amplitude closed form (lines)")
ax.legend()
fig.tight_layout()
best = {name: fine[np.argmax([closed_form_thrust(sp, name) for sp in fine])] for name in DRIVES}
print("the sperm number of the largest thrust:", {k: round(float(v), 2) for k, v in best.items()})

# %% [markdown]
# A stiff filament (small Sp) moves as a rigid body and, by Purcell's scallop theorem, makes no
# net thrust; a floppy one (large Sp) is damped before its tip and the thrust falls again. For
# each drive there is one best uniform stiffness.
#
# ## 2. The wave along a long filament
#
# Far from both ends of a long filament only the slowest-decaying root
# $k = \kappa e^{5i\pi/8}$, $\kappa = (\omega\xi_\perp/B)^{1/4}$, survives (Machin 1958): the
# amplitude of $\theta$ decays as $e^{-\kappa\sin(\pi/8)s}$ and its phase grows as
# $\kappa\cos(\pi/8)s$ (the wave travels away from the base). Here $\kappa = 1$ and $L = 22$.

# %%
long_rod = filament(1.0, length=22.0)
mode = jaxrod.boundary_mode(long_rod, 1, 1.0, jaxrod.Heaved(1e-3), "free", medium=WATER)
long_scene = jaxrod.Scene(long_rod, jaxrod.Drive(1.0, [mode]), medium=WATER)
s = np.linspace(0.0, 22.0, 89)
t = np.arange(16) * 2 * np.pi / 16  # one period of omega = 1
res = jaxrod.simulate(long_scene, s=s, t=t, outputs=("theta",))
assert bool(res.validity.ok)
Theta = 2 * np.mean(np.asarray(res.theta) * np.exp(1j * t)[:, None], axis=0)  # Re[Theta e^{-it}]
inner = (s >= 8) & (s <= 14)
rate = -np.polyfit(s[inner], np.log(np.abs(Theta[inner])), 1)[0]
wavenumber = np.polyfit(s[inner], np.unwrap(np.angle(Theta[inner])), 1)[0]
print(f"decay rate {rate:.6f} (semi-infinite: sin(pi/8) = {math.sin(math.pi / 8):.6f})")
print(f"wavenumber {wavenumber:.6f} (semi-infinite: cos(pi/8) = {math.cos(math.pi / 8):.6f})")

fig, ax = plt.subplots(figsize=(6.4, 3.4))
ax.semilogy(s[1:], np.abs(Theta[1:]), label=r"jaxrod: $|\Theta(s)|$")
ref = np.abs(Theta[inner][0]) * np.exp(-math.sin(math.pi / 8) * (s - s[inner][0]))
ax.semilogy(s, ref, "--", label=r"$e^{-\kappa\sin(\pi/8)s}$ (semi-infinite)")
ax.set_xlabel("s")
ax.set_ylabel(r"amplitude of $\theta$")
ax.legend()
fig.tight_layout()

# %% [markdown]
# Near the base the fast root $e^{-\kappa(\cos\pi/8 - \sin\pi/8)s}$ adds to it, near the tip the
# reflection; between them the simulated wave is the semi-infinite one.
#
# ## 3. A stiffness profile for more thrust
#
# Peng, Elfring & Pak (Soft Matter 13, 2339, 2017) report that varying the stiffness along a
# filament driven at one end raises its thrust by more than 37 % over the best uniform stiffness,
# and that the best profile depends on the drive: softer towards the tip for a clamped filament,
# stiffer towards the tip for a hinged one. Here: $B(s) = \bar B\,e^{S(s)}/\langle e^S\rangle$,
# $S$ a natural cubic spline through 6 knots (`jaxrod.LogSpline`), so the mean stiffness stays
# $\bar B$, the best uniform stiffness of each heave found above; the thrust's gradient with
# respect to the knots comes from `jax.grad` through the boundary-value solve, the simulation and
# the time average; Adam takes the steps.

# %%
KNOTS = 6
x_mean, w_mean = np.polynomial.legendre.leggauss(32)
x_mean, w_mean = jnp.asarray((x_mean + 1) / 2), jnp.asarray(w_mean / 2)


def profile(c, B_mean):
    spline = jaxrod.LogSpline(c, 1.0)
    mean = jnp.sum(w_mean * jax.vmap(spline)(x_mean))
    return jaxrod.LogSpline(c + jnp.log(B_mean / mean), 1.0)


def thrust_of(c, B_mean, base):
    rod = filament(profile(c, B_mean))
    return jaxrod.propulsion(scene(rod, base), frames=16, panels=8).thrust


steps = 10 if FAST else 60
optimised = {}
for name in ("heave, angle held", "heave, hinged"):
    B_mean = XI * OMEGA / best[name] ** 4
    base = DRIVES[name]()
    value_and_grad = jax.value_and_grad(lambda c, b=base, B=B_mean: -thrust_of(c, B, b))
    c = jnp.zeros(KNOTS)
    uniform = -float(value_and_grad(c)[0])
    opt = optax.adam(0.1)
    state = opt.init(c)
    start = time.perf_counter()
    history = []
    for _ in range(steps):
        loss, g = value_and_grad(c)
        history.append(-float(loss))
        updates, state = opt.update(g, state)
        c = optax.apply_updates(c, updates)
    final = -float(value_and_grad(c)[0])
    optimised[name] = (c, B_mean, uniform, final, history)
    print(
        f"{name}: uniform B = {B_mean:.4g} (Sp = {best[name]:.2f}) thrust {uniform:.6g}; "
        f"after {steps} steps {final:.6g} ({100 * (final / uniform - 1):+.1f} %), "
        f"{time.perf_counter() - start:.1f} s"
    )

# %%
fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.6))
grid = jnp.linspace(0.0, 1.0, 101)
for (name, (c, B_mean, uniform, final, history)), color in zip(
    optimised.items(), ("C0", "C1"), strict=True
):
    B = jax.vmap(profile(c, B_mean))(grid)
    print(f"{name}: B(L) / B(0) = {float(B[-1] / B[0]):.3g} after {len(history)} steps")
    axes[0].plot(grid, B / B_mean, color=color, label=name)
    axes[1].plot(np.asarray(history) / uniform, color=color, label=name)
axes[0].axhline(1.0, color="0.6", lw=0.8)
axes[0].set_xlabel("s / L")
axes[0].set_ylabel(r"$B(s)/\bar B$")
axes[0].set_title("optimised stiffness (mean fixed)")
axes[1].set_xlabel("Adam step")
axes[1].set_ylabel("thrust / best uniform thrust")
axes[1].legend()
fig.tight_layout()

# %% [markdown]
# What this shows, and what it does not: the gains above are what 6 spline knots and the number
# of Adam steps printed reach at this drive's amplitude, each filament starting from its best
# uniform stiffness; a finer profile or more steps may go further, and the constraint (a fixed
# mean of $B$) is one choice among several (Peng, Elfring & Pak's own constraint and drive may
# differ from this notebook's). Whether the optimised profiles soften or stiffen towards the tip
# can be read off the left panel and compared with their statement above.
#
# At full size (60 Adam steps; `python notebooks/viscous_filament.py`, 4 min 56 s on two cores,
# 2026-12-25) the held heave gained +27.9 % with $B(L)/B(0) = 0.058$, softer towards the tip, and
# the hinged heave +33.0 % with $B(L)/B(0) = 7.38$, stiffer towards the tip: the directions Peng,
# Elfring & Pak state for clamped and hinged filaments, with gains below their 37 % and still
# rising (+3.0 % and +11.2 % after 10 steps, the size CI runs and the outputs stored here).

# %% [markdown]
# ## 4. Measuring $B$ from driven shapes
#
# The optical-trap measurements of actin (Riveline et al. 1997) and the driven-filament
# experiments read the bending stiffness off the shapes of a filament driven at a known frequency
# in a fluid of known drag: the shapes fix the wavenumber $(\xi_\perp\omega/B)^{1/4}$, so with
# $\xi_\perp$ known they fix $B$. Here the data are synthetic: a hinged heave of $0.05L$ at
# $\mathrm{Sp} = 3$, traced at the points and frames below with Gaussian noise of $10^{-4}L$ on
# every coordinate. `fitting.fit` starts from a filament 1.5 times too stiff, in the same medium
# (the base scene's `medium`), fits a factor on the stiffness and the initial conditions
# $\gamma$/$\delta$ (in a medium $\theta$ has two real functions of $s$ per coefficient:
# `jaxrod.theta_basis` is complex), and its report gives the standard error.

# %%
import tempfile  # noqa: E402

import fitting  # noqa: E402
from fitting import _uncertainty  # noqa: E402

SP_TRUE = 3.0
B_TRUE = XI * OMEGA / SP_TRUE**4
true_rod = filament(B_TRUE)
true_mode = jaxrod.boundary_mode(
    true_rod, 1, OMEGA, jaxrod.Heaved(0.05, angle="free"), "free", medium=WATER
)
truth = jaxrod.Scene(true_rod, jaxrod.Drive(OMEGA, [true_mode]), medium=WATER)
points, frames = (21, 12) if FAST else (41, 24)
S = np.linspace(0.0, 1.0, points)
T = np.linspace(0.0, 1.0, frames, endpoint=False)
folder = tempfile.mkdtemp()
target_path = os.path.join(folder, "filament.npz")
np.savez(target_path, **fitting.synthetic_target(truth, S, T, noise=1e-4, seed=1, period=1.0))
start_mode = jaxrod.Mode(1.0, [0.0] * 4, [0.0] * 4)
start_scene = jaxrod.Scene(filament(1.5 * B_TRUE), jaxrod.Drive(OMEGA, [start_mode]), medium=WATER)
sizes = dict(adam_steps=15, lbfgs_steps=40, polish_steps=10) if FAST else {}


def measure(fit):
    config = fitting.FitConfig(fit=fit, scheme="continuous", starts=1, method="varpro", **sizes)
    res = fitting.fit(target_path, config, base_scene=start_scene, progress=False)
    analysis = _uncertainty.analyse(res.problem, res.params)
    return res, dict(zip(analysis["names"], analysis["se"], strict=True))


res, se = measure(("stiffness", "gamma", "delta"))
B_fit = 1.5 * B_TRUE * math.exp(float(res.params["stiffness"]))
se_B = B_fit * se["log_stiffness_scale"]
print(f"{points} points x {frames} frames: RMS residual {res.rms:.3g} L (noise 1e-4 L)")
print(
    f"B fitted {B_fit:.5g} +- {se_B:.2g} (1 s.e.), true {B_TRUE:.5g}: "
    f"{(B_fit - B_TRUE) / se_B:+.2f} standard errors, {100 * (B_fit / B_TRUE - 1):+.1f} %"
)

# %% [markdown]
# With both the stiffness and the drag fitted, the data determine only their ratio: without
# mass the filament's equation $B\,y_{ssss} = -\xi_\perp y_t$ is unchanged when $B$ and
# $\xi_\perp$ are scaled together. The report finds that direction and gives $B/\xi_\perp$ with
# its standard error.

# %%
both, _ = measure(("stiffness", "drag", "gamma", "delta"))
report = fitting.write_outputs(both, os.path.join(folder, "both"))
ratio = report["fitted"]["stiffness_over_drag"]
print(
    f"factor on B/xi: {ratio['factor_on_B_over_xi']:.5g} +- {ratio['se_factor']:.2g}, "
    f"true {1 / 1.5:.5g} ({ratio['status']})"
)
print(
    "stiffness alone:", report["fitted"]["stiffness"]["status"],
    "; drag alone:", report["fitted"]["drag"]["status"],
)  # fmt: skip
for line in report["identifiability"]["statements"]:
    if line.startswith("Undetermined direction"):
        print("-", line)
# what this section claims, checked where it runs (CI runs it at reduced size)
assert abs(B_fit - B_TRUE) < 3 * se_B
assert abs(ratio["factor_on_B_over_xi"] - 1 / 1.5) < 3 * ratio["se_factor"]
