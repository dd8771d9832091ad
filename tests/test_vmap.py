"""`simulate` is a pure function of arrays: `jax.vmap` over scenes (array leaves stacked, one
structure), over time grids and over points gives what a Python loop gives.

The loop and the batch run the same discretisation (fixed panels: under `vmap` there is no
automatic refinement). The prefix scheme (exact exponentials) then agrees to rounding: 1e-13 L
allows for XLA evaluating the batched program in a different order. The continuous scheme's
adaptive solver may take different steps once rounding differs by an ulp, so there the two agree to
the solver's accuracy (rtol 1e-13 times the growth of the solutions, ~1e-12 here): 1e-11 L, the
accuracy the continuous scheme holds against the independent reference.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrod

L = 1.5
S = np.linspace(0.0, L, 21)
T = np.linspace(0.0, 2.0, 9)
TOL = {"continuous": 1e-11 * L, "prefix": 1e-13 * L}


def _scene(E, scale, g0):
    rod = jaxrod.Rod(L, radius=jaxrod.Exponential(scale, -0.4), density=1.2, youngs_modulus=E)
    modes = [
        jaxrod.Mode(1.0, [g0, 0.02, -0.01, 0.005], [0.01, -0.02, 0.0, 0.01]),
        jaxrod.Mode(2.0, [0.005, 0.0, 0.01, 0.0], [0.0, 0.005, 0.0, -0.01]),
    ]
    return jaxrod.Scene(rod, jaxrod.Drive(1.3, modes), base=(0.1, -0.2), base_angle=0.3)


PARAMS = [(30.0, 0.5, 0.02), (50.0, 0.45, -0.01), (80.0, 0.6, 0.03)]
SCHEMES = {
    "continuous": jaxrod.Continuous(quadrature=jaxrod.GaussPanels(3, 4)),
    "prefix": jaxrod.Prefix(quadrature=jaxrod.GaussPanels(8, 2)),
}


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@pytest.mark.parametrize("name", list(SCHEMES))
def test_vmap_over_scenes_equals_a_loop(name):
    scheme = SCHEMES[name]
    scenes = [_scene(*p) for p in PARAMS]

    def run(scene):
        res = jaxrod.simulate(scene, scheme, s=S, t=T, throw=False)
        return res.r, res.theta, res.kappa, res.tip, res.validity.ok

    batched = jax.vmap(run)(_stack(scenes))
    for i, scene in enumerate(scenes):
        res = jaxrod.simulate(scene, scheme, s=S, t=T, throw=False)
        assert bool(res.validity.ok) and bool(batched[4][i])
        for got, want in zip(batched[:4], (res.r, res.theta, res.kappa, res.tip), strict=True):
            np.testing.assert_allclose(np.asarray(got[i]), np.asarray(want), rtol=0, atol=TOL[name])
    # the members really differ (else the test could not tell a broadcast from a batch)
    assert float(jnp.max(jnp.abs(batched[0][0] - batched[0][1]))) > 1e-3


@pytest.mark.parametrize("name", list(SCHEMES))
def test_vmap_over_time_grids_equals_a_loop(name):
    scheme = SCHEMES[name]
    scene = _scene(*PARAMS[0])
    grids = jnp.stack([T, T + 0.37, 2.0 * T])

    def tip(t):
        return jaxrod.simulate(scene, scheme, s=S, t=t, outputs=("tip",), throw=False).tip

    batched = jax.vmap(tip)(grids)
    for i in range(grids.shape[0]):
        want = tip(np.asarray(grids[i]))
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(want), rtol=0, atol=TOL[name])


def test_vmap_over_points_and_default_points_under_a_traced_length():
    """`s` is data: a batch of point sets; and with the length traced, the default grid
    `linspace(0, L, points + 1)` is built in the traced program."""
    scheme = SCHEMES["continuous"]
    scene = _scene(*PARAMS[1])
    sets = jnp.stack([S, S * 0.5, S**2 / L])

    def r(s):
        return jaxrod.simulate(scene, scheme, s=s, t=T, outputs=("r",), throw=False).r

    batched = jax.vmap(r)(sets)
    for i in range(sets.shape[0]):
        np.testing.assert_allclose(
            np.asarray(batched[i]),
            np.asarray(r(np.asarray(sets[i]))),
            rtol=0,
            atol=TOL["continuous"],
        )

    scenes = [_scene(*p) for p in PARAMS]
    scenes = [jaxrod.Scene(sc.rod, sc.drive, settings=jaxrod.Settings(points=20)) for sc in scenes]
    tips = jax.vmap(lambda sc: jaxrod.simulate(sc, scheme, t=T, throw=False).tip)(_stack(scenes))
    for i, sc in enumerate(scenes):
        want = jaxrod.simulate(sc, scheme, t=T, throw=False).tip
        np.testing.assert_allclose(
            np.asarray(tips[i]), np.asarray(want), rtol=0, atol=TOL["continuous"]
        )


def test_jit_is_keyed_on_shapes_not_values():
    """One compilation serves new values of s and t of the same shapes."""
    scheme = SCHEMES["prefix"]
    scene = _scene(*PARAMS[2])
    traces = []

    @jax.jit
    def f(s, t):
        traces.append(1)
        return jaxrod.simulate(scene, scheme, s=s, t=t, outputs=("tip",), throw=False).tip

    a = f(jnp.asarray(S), jnp.asarray(T))
    b = f(jnp.asarray(S * 0.9), jnp.asarray(T + 1.0))
    assert len(traces) == 1
    assert float(jnp.max(jnp.abs(a - b))) > 0
