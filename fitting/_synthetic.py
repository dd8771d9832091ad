"""Synthetic targets: a known scene, simulated, with noise — for tests, benchmarks and checks."""

from __future__ import annotations

import math

import numpy as np

import jaxrod


def synthetic_target(
    scene: jaxrod.Scene,
    s,
    t,
    *,
    noise: float = 0.0,
    seed: int = 0,
    angle: float = 0.0,
    centerline: bool = True,
    period: float | None = None,
    scheme: str | None = None,
) -> dict:
    """Simulate `scene` and return a target dict (`t`, `tip`, and `s`/`centerline` if asked).

    Args:
        scene: the truth (data units).
        s, t: arc-length points (base first, the last at L) and frame times.
        noise: standard deviation of the Gaussian noise added to every coordinate (data units).
        seed: noise seed.
        angle: rotate the whole rod about its base by this angle (rad).
        centerline: include `s` and `centerline`.
        period: stored as `period` if given.
        scheme: the simulator scheme (default: the scene's).

    Returns:
        A dict ready for `np.savez` or `fitting.validate_target`.

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> sc = jaxrod.Scene(jaxrod.Rod(1.0, 0.3, 1.0, 100.0),
        ...                   jaxrod.Drive(1.0, [jaxrod.Mode(1.0, [0, 0, 0, 1.0], [0, 0, 1.0, 0])]))
        >>> d = synthetic_target(sc, [0, 0.5, 1.0], [0.0, 1.0, 2.0], noise=1e-3)
        >>> d["centerline"].shape
        (3, 3, 2)
    """
    s = np.asarray(s, float)
    t = np.asarray(t, float)
    res = jaxrod.simulate(scene, s=s, t=t, scheme=scheme, outputs=("r", "tip"))
    base = np.asarray(scene.base)
    c, sn = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -sn], [sn, c]])
    r = base + (np.asarray(res.r) - base) @ rot.T
    tip = base + (np.asarray(res.tip) - base) @ rot.T
    rng = np.random.default_rng(seed)
    out = {
        "t": t,
        "tip": tip + rng.normal(0.0, noise, tip.shape),
        "length": float(scene.rod.length),
    }
    if centerline:
        noisy = r + rng.normal(0.0, noise, r.shape)
        if s[-1] == float(scene.rod.length):
            out["tip"] = noisy[:, -1].copy()
        out["s"] = s
        out["centerline"] = noisy
    if period is not None:
        out["period"] = float(period)
    if np.any(base != 0):
        out["base"] = base
    return out


# The synthetic case of the tests and the README: a tapered rod (R from 0.5 to 0.25 on a 3-knot
# log-spline) of length 2, period 1.5, in the regime where R(s) matters (sperm number 2.5-5), one
# mode, traced at 21 points x 12 frames with noise 5e-5 L per coordinate.
DEMO_LENGTH = 2.0
DEMO_PERIOD = 1.5
DEMO_LOG_RADIUS = (math.log(0.5), math.log(0.35), math.log(0.25))
DEMO_NOISE = 5e-5 * DEMO_LENGTH


def demo_scene(youngs: float | None = None, radius=None, b_prime: str = "auto") -> jaxrod.Scene:
    """The synthetic truth (see `DEMO_*`); `youngs` defaults to the fit's default-rod E."""
    from ._problem import default_base_scene

    L, period = DEMO_LENGTH, DEMO_PERIOD
    w0 = 2 * math.pi / period
    if youngs is None:
        youngs = float(default_base_scene(L, period, (1.0,)).rod.youngs_modulus)
    radius = jaxrod.LogSpline(np.asarray(DEMO_LOG_RADIUS), L) if radius is None else radius
    j = np.arange(4)
    k = 0.12 * L**2 * w0**2  # gamma in theta-sized units (equation amplitude)
    g = np.array([0.0, 0.0, 1.0, -1.5]) / L**j * k
    d = np.array([0.0, 0.0, 0.3, 1.0]) / L**j * k
    rod = jaxrod.Rod(L, radius, 1.0, youngs, b_prime=b_prime)
    return jaxrod.Scene(rod, jaxrod.Drive(w0, [jaxrod.Mode(1.0, g, d)]))


def demo_target(seed: int = 3, **kwargs) -> dict:
    """The synthetic target of the tests: `demo_scene()` at 21 points x 12 frames, with noise."""
    s = np.linspace(0.0, DEMO_LENGTH, 21)
    t = np.linspace(0.0, DEMO_PERIOD, 12, endpoint=False)
    return synthetic_target(
        demo_scene(**kwargs), s, t, noise=DEMO_NOISE, seed=seed, period=DEMO_PERIOD
    )
