"""Fits in a viscous medium (issue 27, item 5): theta's complex basis, the nondimensional map with
the drag, the drag's gradient, and the stiffness of a hinged-heave filament recovered from its
shapes within its standard error."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import jaxrod
from fitting import _uncertainty

OMEGA = 2 * math.pi  # one period per unit time
XI = 1.0
WATER = jaxrod.Viscous(normal=XI, tangential=XI / 2)
SP = 3.0  # Sp^4 = omega xi / B for a filament without mass
B_TRUE = OMEGA * XI / SP**4


def _filament(stiffness):
    """The viscous limit: no mass, no rotary inertia (as in notebooks/viscous_filament.py)."""
    return jaxrod.Rod(
        1.0, 0.01, density=0.0, stiffness=stiffness, model="consistent", rotary_inertia=0.0
    )


def _ivp_scene(rod, medium, gamma, delta, P=OMEGA):
    return jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(1.0, gamma, delta)]), medium=medium)


def test_theta_basis_in_a_medium_is_the_simulation():
    """theta = Re(sum beta (gamma + i delta)) cos + Im(...) sin, beta complex in a medium, against
    `jaxrod.simulate`'s theta (the same ODE, its own assembly); with the drag -> 0 the basis is
    the vacuum's (real)."""
    rod = jaxrod.Rod(1.0, jaxrod.Exponential(0.3, -0.4), 1.0, 50.0)
    g = np.array([0.1, -0.2, 0.3, 0.05])
    d = np.array([-0.05, 0.1, 0.2, -0.1])
    s = np.linspace(0.0, 1.0, 7)
    t = np.linspace(0.0, 5.0, 9)
    medium = jaxrod.Viscous(normal=jaxrod.Exponential(2.0, -0.5), tangential=1.0)
    scene = _ivp_scene(rod, medium, g, d, P=1.3)
    beta = np.asarray(jaxrod.theta_basis(scene, s=s, scheme="continuous"))
    assert beta.shape == (1, 4, 7) and np.iscomplexobj(beta)
    Th = np.einsum("mjn,mj->n", beta, (g + 1j * d)[None])
    want = np.real(Th) * np.cos(1.3 * t)[:, None] + np.imag(Th) * np.sin(1.3 * t)[:, None]
    got = np.asarray(jaxrod.simulate(scene, "continuous", s=s, t=t, outputs=("theta",)).theta)
    # the two differ by the ODE's interpolation and rounding only (its rtol is 1e-11)
    top = np.abs(want).max()
    np.testing.assert_allclose(got.reshape(want.shape), want, rtol=0, atol=1e-9 * top)
    # xi -> 0: Theta = Theta_vacuum + O(xi/omega), the imaginary part O(xi)
    faint = _ivp_scene(rod, jaxrod.Viscous(normal=1e-9, tangential=1e-9), g, d, P=1.3)
    vac = _ivp_scene(rod, None, g, d, P=1.3)
    b0 = np.asarray(jaxrod.theta_basis(vac, s=s, scheme="continuous"))
    b1 = np.asarray(jaxrod.theta_basis(faint, s=s, scheme="continuous"))
    np.testing.assert_allclose(b1.real, b0, rtol=0, atol=1e-7 * np.abs(b0).max())
    assert np.abs(b1.imag).max() < 1e-7 * np.abs(b0).max()
    with pytest.raises(ValueError, match="scheme"):
        jaxrod.theta_basis(scene, s=s, scheme="prefix")


def _problem(base, fit, S, T, period):
    return fitting.Problem(
        base_scene=base,
        s_nd=jnp.asarray(S / float(base.rod.length)),
        t_nd=jnp.asarray(T * 2 * math.pi / period),
        data=jnp.zeros((T.size, S.size, 2)),
        weights=jnp.ones((T.size, S.size)) / (T.size * S.size),
        base_nd=jnp.asarray([0.3, -0.2]) / float(base.rod.length),
        precond=jnp.ones((1, 4)),
        fixed_gamma=jnp.zeros((1, 4)),
        fixed_delta=jnp.zeros((1, 4)),
        family_fixed=None,
        length=float(base.rod.length),
        period=period,
        P0=1.0,
        modes=(1.0,),
        fit=fit,
        radius_family="logspline",
        knots=3,
        scheme="continuous",
        amplitude="equation",
        on="centerline",
        quad_panels=8,
    )


@pytest.mark.parametrize("model", ["seed", "consistent"])
def test_nondimensionalisation_is_exact_in_a_medium(model):
    """The fit's nondimensional scene (L = 1, period 2 pi, xi' = xi L^2 omega0) against
    `jaxrod.simulate` of the fitted scene in data units, with a drag that varies along the rod, a
    fitted stiffness and a fitted drag factor; then the loss's gradient in (stiffness, drag)
    against central differences."""
    L, period = 2.5, 0.7
    w0 = 2 * math.pi / period
    medium = jaxrod.Viscous(
        normal=jaxrod.Exponential(3.0, -0.3), tangential=jaxrod.Exponential(1.5, -0.3)
    )
    rod = jaxrod.Rod(L, jaxrod.Exponential(0.2, -0.2), 0.8, 4000.0, model=model)  # Sp ~ 5
    gamma = np.array([0.0, 0.0, 0.2, -0.1])
    base = jaxrod.Scene(
        rod,
        jaxrod.Drive(w0, [jaxrod.Mode(1.0, gamma, 0.5 * gamma[::-1])]),
        base=(0.3, -0.2),
        medium=medium,
    )
    S = np.linspace(0.0, L, 9)
    T = np.linspace(0.0, period, 6, endpoint=False)
    prob = _problem(base, ("gamma", "delta", "stiffness", "drag"), S, T, period)
    params = fitting.params_from_scene(prob, base)
    assert float(params["drag"]) == 0.0
    params["stiffness"] = jnp.asarray(0.3)
    params["drag"] = jnp.asarray(-0.4)
    data_scene = prob.scene_data(params)
    np.testing.assert_allclose(
        float(data_scene.medium.normal(1.0)), 3.0 * math.exp(-0.3) * math.exp(-0.4), rtol=1e-14
    )
    want = jaxrod.simulate(data_scene, s=S, t=T, outputs=("r",)).r
    got = prob.predict_nd(params) * L
    # both sides are the core's own solves at rtol 1e-11 and resolved quadrature
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=0, atol=1e-9 * L)

    # the gradient of a loss against a target with respect to the stiffness and the drag
    prob = eqx.tree_at(lambda p: p.data, prob, jnp.asarray(np.asarray(got) / L + 0.01))

    def loss(x):
        return prob.loss({**params, "stiffness": x[0], "drag": x[1]})

    x = jnp.asarray([0.3, -0.4])
    grad = np.asarray(jax.jit(jax.grad(loss))(x))
    f = jax.jit(loss)
    h = 1e-5  # central differences: truncation O(h^2), rounding eps |f| / h, both << 1e-6 |grad|
    fd = np.array([(f(x.at[i].add(h)) - f(x.at[i].add(-h))) / (2 * h) for i in range(2)])
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-6 * np.abs(grad).max())


def test_stiffness_of_a_hinged_heave_filament_is_recovered(tmp_path):
    """The driven-filament measurement: a massless filament in a medium, heaved at its hinged
    base (Sp = 3), traced at 21 points x 12 frames with noise 1e-4 L per coordinate; fitted from
    a base scene 1.5x too stiff with the drag known, B is recovered within 3 of its standard
    errors, and the report names the fitted stiffness and the medium."""
    truth_rod = _filament(B_TRUE)
    mode = jaxrod.boundary_mode(
        truth_rod, 1, OMEGA, jaxrod.Heaved(0.05, angle="free"), "free", medium=WATER
    )
    truth = jaxrod.Scene(truth_rod, jaxrod.Drive(OMEGA, [mode]), medium=WATER)
    S = np.linspace(0.0, 1.0, 21)
    T = np.linspace(0.0, 1.0, 12, endpoint=False)
    path = tmp_path / "filament.npz"
    np.savez(path, **fitting.synthetic_target(truth, S, T, noise=1e-4, seed=1, period=1.0))
    base = _ivp_scene(_filament(1.5 * B_TRUE), WATER, np.zeros(4), np.zeros(4))
    config = fitting.FitConfig(
        fit=("stiffness", "gamma", "delta"),
        scheme="continuous",
        starts=1,
        method="varpro",
        adam_steps=15,
        lbfgs_steps=40,
        polish_steps=10,
    )
    res = fitting.fit(path, config, base_scene=base, progress=False)
    # the residual is the noise: RMS distance sqrt(2) 1e-4 L for 1e-4 per coordinate
    assert res.rms < 1.6e-4
    analysis = _uncertainty.analyse(res.problem, res.params)
    se = dict(zip(analysis["names"], analysis["se"], strict=True))["log_stiffness_scale"]
    sigma = float(res.params["stiffness"])
    assert se is not None and se < 0.25
    assert abs(sigma - math.log(1 / 1.5)) < 3 * se, (sigma, math.log(1 / 1.5), se)
    report = fitting.write_outputs(res, str(tmp_path / "out"))
    assert "stiffness" in report["fitted"]
    assert any("medium" in line for line in report["identifiability"]["statements"])
    fitted = jaxrod.io.read_scene(str(tmp_path / "out" / "fit.toml")).build()
    assert fitted.medium is not None
    np.testing.assert_allclose(float(fitted.medium.normal(0.5)), XI, rtol=1e-14)


def test_drag_needs_a_medium_and_a_medium_the_continuous_scheme(tmp_path):
    target = fitting.synthetic_target(
        _ivp_scene(_filament(B_TRUE), WATER, np.zeros(4), np.array([0.0, 0.0, 0.1, 0.0])),
        np.linspace(0.0, 1.0, 9),
        np.linspace(0.0, 1.0, 6, endpoint=False),
        period=1.0,
    )
    path = tmp_path / "t.npz"
    np.savez(path, **target)
    vacuum = jaxrod.Scene(
        jaxrod.Rod(1.0, 0.01, 1.0, 50.0), jaxrod.Drive(OMEGA, [jaxrod.Mode(1.0, [0] * 4, [0] * 4)])
    )
    with pytest.raises(fitting.FitConfigError, match="'drag'.*no medium"):
        fitting.fit(path, fitting.FitConfig(fit=("drag", "gamma", "delta")), base_scene=vacuum)
    water = eqx.tree_at(lambda sc: sc.medium, vacuum, WATER, is_leaf=lambda x: x is None)
    with pytest.raises(fitting.FitConfigError, match="medium.*scheme='prefix'"):
        fitting.fit(path, fitting.FitConfig(scheme="prefix"), base_scene=water)


def test_a_batch_in_a_medium_is_each_target_alone(tmp_path):
    """A batch of two filaments of different Sp in the same medium: each member ends where its own
    single fit ends (1e-6 in log B: the vmapped steps are the single fit's), each within 3 of its
    standard errors of its truth."""
    S = np.linspace(0.0, 1.0, 13)
    T = np.linspace(0.0, 1.0, 8, endpoint=False)
    paths, truths = [], []
    for i, sp in enumerate((2.5, 3.5)):
        B = OMEGA * XI / sp**4
        mode = jaxrod.boundary_mode(
            _filament(B), 1, OMEGA, jaxrod.Heaved(0.05, angle="free"), "free", medium=WATER
        )
        truth = jaxrod.Scene(_filament(B), jaxrod.Drive(OMEGA, [mode]), medium=WATER)
        path = tmp_path / f"t{i}.npz"
        target = fitting.synthetic_target(truth, S, T, noise=1e-4, seed=i, period=1.0)
        np.savez(path, **target)
        paths.append(str(path))
        truths.append(4 * math.log(3.0 / sp))  # log(B / B_base), B_base at Sp = 3
    base = _ivp_scene(_filament(OMEGA * XI / 3.0**4), WATER, np.zeros(4), np.zeros(4))
    config = fitting.FitConfig(
        fit=("stiffness", "gamma", "delta"),
        scheme="continuous",
        starts=1,
        method="varpro",
        adam_steps=5,
        lbfgs_steps=10,
        polish_steps=3,
    )
    entries = fitting.fit_batch(
        paths, str(tmp_path / "out"), config, base_scene=base, pictures=False, progress=False
    )
    assert [e.status for e in entries] == ["ok", "ok"]
    for entry, path, truth in zip(entries, paths, truths, strict=True):
        alone = fitting.fit(path, config, base_scene=base, progress=False)
        sigma = entry.row["log_stiffness_scale"]
        np.testing.assert_allclose(sigma, float(alone.params["stiffness"]), rtol=0, atol=1e-6)
        assert abs(sigma - truth) < 3 * entry.row["se(log_stiffness_scale)"]
