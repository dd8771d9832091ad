r"""A uniform rod against the closed form (3.33) with $\alpha_\pm$, in both schemes.

For constant R, rho, E the mode ODE has constant coefficients, so
$b = \sum_k c_k e^{\lambda_k s}$ over $\lambda = \pm\alpha_+, \pm\alpha_-$ is exact, and both
schemes must reproduce it (a prefix with frozen coefficients is then the same rod). The issue
asks for b, theta and r to ~1e-10: b and theta are held to 1e-10 of their scale (max(1, max|.|)),
r to 1e-10 L (r from adaptive quadrature of the exact theta, accurate to ~1e-13).
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import B0, DELTA3, GAMMA3, RHO, E, L, M, P, S, T, W, ref_mode, ref_scene, scale

import jaxrod
from benchmarks import reference as ref

BASE = (0.3, -0.2)
INERTIA = np.pi / 4


@pytest.fixture(scope="module")
def closed_form():
    spec = ref_scene([ref_mode(GAMMA3, DELTA3)], radius=ref.Constant(1.0), base=BASE)
    return ref.closed_form(spec, S, T)


def _uniform_scene():
    rod = jaxrod.Rod(L, radius=1.0, density=RHO, youngs_modulus=E)
    return jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(M, GAMMA3, DELTA3)]), base=BASE)


_RESULTS = {}


def _result(scheme):
    if scheme not in _RESULTS:
        _RESULTS[scheme] = jaxrod.simulate(_uniform_scene(), scheme=scheme, s=S, t=T)
    return _RESULTS[scheme]


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_uniform_rod_theta_kappa_r(closed_form, scheme):
    res = _result(scheme)
    assert bool(res.validity.ok)
    cf = closed_form
    err_theta = np.max(np.abs(np.asarray(res.theta) - cf.theta))
    err_kappa = np.max(np.abs(np.asarray(res.kappa) - cf.kappa))
    err_r = np.max(np.abs(np.asarray(res.r) - cf.r))
    err_tip = np.max(np.abs(np.asarray(res.tip) - cf.r[:, -1]))
    assert err_theta <= 1e-10 * scale(cf.theta), err_theta
    assert err_kappa <= 1e-10 * scale(cf.kappa), err_kappa
    assert err_r <= 1e-10 * L, err_r
    assert err_tip <= 1e-10 * L, err_tip
    np.testing.assert_array_equal(np.asarray(res.s), S)
    np.testing.assert_array_equal(np.asarray(res.t), T)
    # the base is r0 at every frame
    np.testing.assert_allclose(np.asarray(res.r)[:, 0], np.broadcast_to(BASE, (len(T), 2)),
                               rtol=0, atol=1e-15)


def test_schemes_agree_for_uniform_rod():
    a, b = _result("continuous"), _result("prefix")
    assert np.max(np.abs(np.asarray(a.theta) - np.asarray(b.theta))) <= 2e-10 * scale(a.theta)
    assert np.max(np.abs(np.asarray(a.r) - np.asarray(b.r))) <= 2e-10 * L


def test_theta_is_not_trivially_small(closed_form):
    """The scene is meaningful: |theta| ~ 1 rad, so r depends non-linearly on theta."""
    assert 0.5 < np.max(np.abs(closed_form.theta)) < 1.5


def _closed_form_phi(s):
    """Phi(s) (N, 4, 4) of the uniform rod: column j from the unit initial condition e_j."""
    roots = ref.uniform_roots(W, RHO, B0, INERTIA)
    cols = [ref.closed_form_derivs(s, roots, np.eye(4)[j]) for j in range(4)]  # (4, N) each
    return np.stack(cols, axis=-1).transpose(1, 0, 2)


def test_fundamental_matrix_continuous_is_closed_form():
    """b and its derivatives (the state y = Phi y0 the core solves for) against (3.33).

    `jaxrod.simulate` does not return b, so this checks the core's ODE module directly.
    """
    rod = _uniform_scene().rod
    omega = jnp.asarray([W])
    phi, ok, _ = jaxrod.Continuous().fundamental(rod, omega, jnp.asarray(S))
    assert bool(ok)
    want = _closed_form_phi(S)
    got = np.asarray(phi)[:, 0]
    for ic in (GAMMA3, DELTA3):
        y_got = got @ np.asarray(ic)
        y_want = want @ np.asarray(ic)
        for k in range(4):
            assert np.max(np.abs(y_got[:, k] - y_want[:, k])) <= 1e-10 * scale(y_want[:, k]), k


def test_fundamental_matrix_prefix_is_closed_form():
    rod = _uniform_scene().rod
    omega = jnp.asarray([W])
    pts = jnp.asarray(S[1:])
    phi = jaxrod.Prefix().propagator(rod, omega, pts, pts[:, None])  # (N, 1, 1, 4, 4)
    got = np.asarray(phi)[:, 0, 0]
    want = _closed_form_phi(S[1:])
    for ic in (GAMMA3, DELTA3):
        y_got = got @ np.asarray(ic)
        y_want = want @ np.asarray(ic)
        for k in range(4):
            assert np.max(np.abs(y_got[:, k] - y_want[:, k])) <= 1e-10 * scale(y_want[:, k]), k
