r"""The b the core computes solves (4.4): residual by finite differences of the returned state.

The core's state is $y = \Phi(s)\,y_0$ with $y = (b, b', b'', b''')$. On a 9-point stencil
(spacing h = 0.02) an 8th-order central difference gives $y_k'$; then

- $D y_k - y_{k+1}$ (k = 0, 1, 2): the four components are derivatives of one function;
- $\frac{B}{w^2\rho} D b''' + \frac{B'}{w^2\rho} b''' + I b'' - b$: the residual of (4.4), with
  $B, B', I, \rho$ evaluated by the independent reference (`benchmarks.reference`), not by the
  core.

Tolerance: the stencil's truncation error is
$h^8 |y^{(9)}|/630 \approx h^8\lambda^8/630 \approx 10^{-12}$
(relative, growth rate $\lambda < 5$ here); interpolation noise of the adaptive solve (rtol ~1e-11)
is amplified by ~1/h to ~1e-9. 1e-7 of the terms' magnitude leaves a 100x margin, while a wrong
coefficient (e.g. a dropped B' term, checked below) gives a residual of order 1e-2.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DELTA, GAMMA, N_FRAMES, RHO, T_END, TAPER, E, L, M, P, W

import jaxrod
from benchmarks import reference as ref

# the continuous scheme's ODE solve as `simulate` runs it (default solver and tolerances)
CONTINUOUS = jaxrod.Continuous()

H = 0.02
STENCIL = np.arange(-4, 5) * H
D1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280]) / H
CENTRES = np.array([0.3, 0.7, 1.0, 1.4, 1.7])

# a tapered rod with varying density and the exact B' (B'/B = 4 * rate)
REF_ROD = ref.SceneSpec(length=L, radius=ref.Exponential(1.0, TAPER), youngs_modulus=E, P=P,
                        modes=(), density=ref.Exponential(RHO, 0.2))


def _core_rod(b_prime="auto"):
    return jaxrod.Rod(L, radius=jaxrod.Exponential(1.0, TAPER),
                      density=jaxrod.Exponential(RHO, 0.2), youngs_modulus=E,
                      b_prime=b_prime)


def _residuals(y, points, drop_bprime=False):
    """y: (n_centres, 9, 4, 4) states on the stencils (last axis: the 4 unit ICs); `points`: where
    the reference evaluates B, B', I, rho for each centre (the centres, or a frozen s_i).

    Returns (max relative derivative-chain mismatch, max relative ODE residual).
    """
    dy = np.einsum("j,cjkq->ckq", D1, y)  # (c, 4, 4): d/ds of each component at the centres
    yc = y[:, 4]
    chain = 0.0
    for k in range(3):
        scale = np.max(np.abs(yc[:, k + 1])) + 1e-300
        chain = max(chain, np.max(np.abs(dy[:, k] - yc[:, k + 1])) / scale)
    rod = REF_ROD.with_(b_prime="zero") if drop_bprime else REF_ROD
    terms = ref.ode_residual_terms(rod, W, points, yc.transpose(1, 0, 2), dy[:, 3])
    res = sum(terms)
    mag = sum(np.abs(x) for x in terms)
    return chain, float(np.max(np.abs(res) / mag))


@pytest.fixture(scope="module")
def continuous_states():
    pts = (CENTRES[:, None] + STENCIL[None, :]).ravel()
    phi, ok, _ = CONTINUOUS.fundamental(_core_rod(), jnp.asarray([W]), jnp.asarray(pts))
    assert bool(ok)
    return np.asarray(phi)[:, 0].reshape(len(CENTRES), len(STENCIL), 4, 4)


def test_continuous_state_solves_the_ode(continuous_states):
    chain, residual = _residuals(continuous_states, CENTRES)
    assert chain <= 1e-7, chain
    assert residual <= 1e-7, residual


def test_residual_detects_a_missing_bprime_term(continuous_states):
    """The same check with B' dropped from the residual fails by orders of magnitude: the test has
    the power to see a wrong coefficient."""
    _, residual = _residuals(continuous_states, CENTRES, drop_bprime=True)
    assert residual > 1e-4, residual


def test_continuous_state_without_bprime_solves_the_reduced_ode():
    """b_prime="zero" solves (4.4) without the B' b''' term."""
    pts = (CENTRES[:, None] + STENCIL[None, :]).ravel()
    phi, ok, _ = CONTINUOUS.fundamental(_core_rod("zero"), jnp.asarray([W]), jnp.asarray(pts))
    y = np.asarray(phi)[:, 0].reshape(len(CENTRES), len(STENCIL), 4, 4)
    chain, residual = _residuals(y, CENTRES, drop_bprime=True)
    assert chain <= 1e-7 and residual <= 1e-7, (chain, residual)


def test_prefix_states_solve_the_frozen_ode():
    """Prefix i: constant coefficients frozen at s_i (reference values), on [0, s_i]."""
    prefixes = np.array([0.8, 1.5, 2.0])
    rod = _core_rod()
    # stencils centred in the middle and near the end of each prefix
    centres = np.stack([0.5 * prefixes, prefixes - 4 * H], axis=1)  # (3, 2)
    sigma = (centres[:, :, None] + STENCIL[None, None, :]).reshape(len(prefixes), -1)
    phi = jaxrod.Prefix().propagator(rod, jnp.asarray([W]), prefixes, sigma)
    y = np.asarray(phi)[:, :, 0].reshape(len(prefixes), 2, len(STENCIL), 4, 4)
    for i, si in enumerate(prefixes):
        chain, residual = _residuals(y[i], [si, si])  # coefficients frozen at s_i
        assert chain <= 1e-7 and residual <= 1e-7, (si, chain, residual)


def test_kappa_is_dtheta_ds():
    """Public outputs: kappa equals the s-derivative of theta (continuous scheme, rho(s) varying, so
    the rho' part of d/ds[-b''/(w^2 rho)] matters)."""
    scene = jaxrod.Scene(_core_rod(), jaxrod.Drive(P, [jaxrod.Mode(M, GAMMA, DELTA)]))
    pts = (CENTRES[:, None] + STENCIL[None, :]).ravel()
    t = np.linspace(0.0, T_END, N_FRAMES)
    res = jaxrod.simulate(scene, scheme="continuous", s=pts, t=t, outputs=("theta", "kappa"))
    theta = np.asarray(res.theta).reshape(len(t), len(CENTRES), len(STENCIL))
    kappa = np.asarray(res.kappa).reshape(len(t), len(CENTRES), len(STENCIL))[:, :, 4]
    fd = np.einsum("j,tcj->tc", D1, theta)
    assert np.max(np.abs(fd - kappa)) <= 1e-7 * max(1.0, np.max(np.abs(kappa)))
