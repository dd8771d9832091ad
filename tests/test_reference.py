"""The core against the independent reference (`tests/reference.py`: DOP853 + adaptive quadrature).

First the reference is validated on its own (against the closed form (3.33) and against the exact
matrix-free closed form of each frozen prefix), then tapered rods are compared in both schemes.

Tolerances: the reference is accurate to ~1e-11 (DOP853 at rtol 1e-12, quadrature at 1e-13; checked
below against the closed form), and the issue asks the core for <= 1e-8 L in r on a tapered rod;
theta and kappa are held to 1e-8 times their scale (max(1, max|.|)), the same relative accuracy.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference as ref

import jaxrod

S = np.linspace(0.0, ref.L, ref.N_POINTS)
T = np.linspace(0.0, ref.T_END, ref.N_FRAMES)
B0 = ref.E * np.pi / 4  # B of the unit-radius rod


def _scale(x):
    return max(1.0, float(np.max(np.abs(x))))


# --------------------------------------------------------------------------------------------------
# The reference on its own
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def uniform_refs():
    mode = ref.RefMode(ref.M, ref.GAMMA3, ref.DELTA3)
    rod = ref.uniform_rod(ref.L, 1.0, ref.RHO, ref.E)
    cf = ref.closed_form_uniform(ref.L, 1.0, ref.RHO, ref.E, ref.P, [mode], S, T)
    cont = ref.reference_continuous(rod, ref.P, [mode], S, T)
    pref = ref.reference_prefix(rod, ref.P, [mode], S, T)
    return cf, cont, pref


@pytest.mark.parametrize("which", ["continuous", "prefix"])
def test_reference_matches_closed_form(uniform_refs, which):
    cf, cont, pref = uniform_refs
    got = cont if which == "continuous" else pref
    for (g1, g2), (c1, c2) in zip(got.b, cf.b, strict=True):
        for g, c in ((g1, c1), (g2, c2)):
            # each derivative order against its own scale: DOP853 at rtol 1e-12
            for k in range(4):
                assert np.max(np.abs(g[k] - c[k])) <= 1e-10 * _scale(c[k]), k
    assert np.max(np.abs(got.theta - cf.theta)) <= 1e-10 * _scale(cf.theta)
    assert np.max(np.abs(got.kappa - cf.kappa)) <= 1e-10 * _scale(cf.kappa)
    assert np.max(np.abs(got.r - cf.r)) <= 1e-11 * ref.L


def test_closed_form_is_the_alpha_form():
    """(3.33): the roots are +-alpha_+ (real) and +-alpha_- (imaginary) of the quartic."""
    inertia = np.pi / 4
    ap, am = ref.alpha_pm(ref.M, ref.P, ref.RHO, B0, inertia)
    assert abs(ap.imag) == 0 and ap.real > 0 and abs(am.real) == 0 and am.imag > 0
    w2rho = (ref.M * ref.P) ** 2 * ref.RHO
    for lam in (ap, am):
        # (B/(w^2 rho)) lam^4 + I lam^2 - 1 = 0
        assert abs(B0 / w2rho * lam**4 + inertia * lam**2 - 1.0) < 1e-13
    roots = np.sort_complex(ref.characteristic_roots(*ref.uniform_rod(
        ref.L, 1.0, ref.RHO, ref.E).coefficients(0.3, ref.M * ref.P)))
    np.testing.assert_allclose(roots, np.sort_complex(ref.uniform_roots(
        ref.M, ref.P, ref.RHO, B0, inertia)), rtol=1e-12, atol=1e-12)


def test_prefix_reference_matches_frozen_closed_form():
    """Each prefix has constant coefficients, so its exact solution is a sum of exponentials."""
    rod = ref.exponential_rod(ref.L, 1.0, ref.TAPER, ref.RHO, ref.E)
    mode = ref.RefMode(ref.M, ref.GAMMA, ref.DELTA)
    pts = S[[5, 20, 40]]
    pref = ref.reference_prefix(rod, ref.P, [mode], pts, T, with_r=False)
    for i, si in enumerate(pts):
        roots = ref.characteristic_roots(*rod.coefficients(si, ref.M * ref.P))
        for ic, got in ((ref.GAMMA, pref.b[0][0][:, i]), (ref.DELTA, pref.b[0][1][:, i])):
            exact = ref.closed_form_derivs([si], roots, ic)[:, 0]
            assert np.max(np.abs(got - exact)) <= 1e-10 * _scale(exact)


def test_reference_bvp_matches_closed_form_bvp():
    conds = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))
    mode = ref.RefMode(ref.M, bvp=conds)
    rod = ref.uniform_rod(ref.L, 1.0, ref.RHO, ref.E)
    cf = ref.closed_form_uniform(ref.L, 1.0, ref.RHO, ref.E, ref.P, [mode], S, T, with_r=False)
    got = ref.reference_continuous(rod, ref.P, [mode], S, T, with_r=False)
    for k in range(4):
        assert np.max(np.abs(got.b[0][0][k] - cf.b[0][0][k])) <= 1e-10 * _scale(cf.b[0][0][k])
    assert np.max(np.abs(got.theta - cf.theta)) <= 1e-10 * _scale(cf.theta)
    np.testing.assert_allclose(got.cond[0][0], cf.cond[0][0], rtol=1e-8)


# --------------------------------------------------------------------------------------------------
# Tapered rods: the core against the reference
# --------------------------------------------------------------------------------------------------


def _taper_ref(power):
    return lambda s: np.exp(power * s)


CASES = {
    # exponential radius, exact B' by autodiff: B'/B = 4 * rate
    "exp-radius": (
        lambda: jaxrod.Rod(ref.L, radius=jaxrod.Exponential(1.0, ref.TAPER), density=ref.RHO,
                           youngs_modulus=ref.E),
        ref.exponential_rod(ref.L, 1.0, ref.TAPER, ref.RHO, ref.E),
    ),
    # rho(s) varying (enters (4.4) pointwise and the amplitude), the B' term dropped
    "exp-density-no-bprime": (
        lambda: jaxrod.Rod(ref.L, radius=jaxrod.Exponential(1.0, ref.TAPER),
                           density=jaxrod.Exponential(ref.RHO, 0.2), youngs_modulus=ref.E,
                           b_prime="zero"),
        ref.RefRod(ref.L, radius=_taper_ref(ref.TAPER),
                   radius_prime=lambda s: ref.TAPER * np.exp(ref.TAPER * s),
                   density=lambda s: ref.RHO * np.exp(0.2 * s), youngs_modulus=ref.E,
                   b_prime="zero", density_prime=lambda s: 0.2 * ref.RHO * np.exp(0.2 * s)),
    ),
    # B(s) as polynomial coefficients with a hand-written B' that is NOT dB/ds (half of it), as the
    # appendix does: the core must use the B' it is given
    "poly-stiffness-given-bprime": (
        lambda: jaxrod.Rod(ref.L, radius=1.0, density=ref.RHO, youngs_modulus=ref.E,
                           stiffness=jaxrod.Polynomial([B0, -0.4 * B0, 0.06 * B0]),
                           b_prime=lambda s: 0.5 * (-0.4 * B0 + 0.12 * B0 * s)),
        ref.RefRod(ref.L, radius=lambda s: 1.0 + 0 * s, radius_prime=lambda s: 0 * s,
                   density=lambda s: ref.RHO + 0 * s, youngs_modulus=ref.E,
                   stiffness=lambda s: B0 * (1 - 0.4 * s + 0.06 * s**2),
                   stiffness_prime=lambda s: 0.5 * (-0.4 * B0 + 0.12 * B0 * s), b_prime="given"),
    ),
}


def _scene(rod, modes):
    return jaxrod.Scene(rod, jaxrod.Drive(ref.P, modes), base=(0.3, -0.2))


_REF_CACHE = {}


def _reference(case, scheme):
    key = (case, scheme)
    if key not in _REF_CACHE:
        rod = CASES[case][1]
        mode = ref.RefMode(ref.M, ref.GAMMA, ref.DELTA)
        fn = ref.reference_continuous if scheme == "continuous" else ref.reference_prefix
        _REF_CACHE[key] = fn(rod, ref.P, [mode], S, T, base=(0.3, -0.2))
    return _REF_CACHE[key]


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
@pytest.mark.parametrize("case", list(CASES))
def test_tapered_rod_against_reference(case, scheme):
    scene = _scene(CASES[case][0](), [jaxrod.Mode(ref.M, ref.GAMMA, ref.DELTA)])
    res = jaxrod.simulate(scene, scheme=scheme, s=S, t=T)
    want = _reference(case, scheme)
    assert bool(res.validity.ok)
    err_r = np.max(np.abs(np.asarray(res.r) - want.r))
    err_tip = np.max(np.abs(np.asarray(res.tip) - want.r[:, -1]))
    err_theta = np.max(np.abs(np.asarray(res.theta) - want.theta))
    err_kappa = np.max(np.abs(np.asarray(res.kappa) - want.kappa))
    assert err_r <= 1e-8 * ref.L, err_r
    assert err_tip <= 1e-8 * ref.L, err_tip
    assert err_theta <= 1e-8 * _scale(want.theta), err_theta
    assert err_kappa <= 1e-8 * _scale(want.kappa), err_kappa
    # the validity report's max |theta| is the exact max over all t of |a1 cos + a2 sin| (single
    # mode): an upper bound of the sampled frames, and at least their max
    assert float(res.validity.max_abs_theta) >= np.max(np.abs(want.theta)) * (1 - 1e-9)


def test_schemes_differ_on_a_tapered_rod():
    """The frozen-prefix reading is a different model (NOTES item 2): the test would be vacuous if
    both schemes agreed here."""
    a = _reference("exp-radius", "continuous")
    b = _reference("exp-radius", "prefix")
    assert np.max(np.abs(a.r - b.r)) > 0.1 * ref.L


@pytest.mark.parametrize("scheme", ["prefix"])
def test_tip_only_request(scheme):
    """outputs=("tip",) returns the tip path alone (prefix: one prefix), the same r(L, t)."""
    scene = _scene(CASES["exp-radius"][0](), [jaxrod.Mode(ref.M, ref.GAMMA, ref.DELTA)])
    res = jaxrod.simulate(scene, scheme=scheme, s=S, t=T, outputs=("tip",))
    assert res.r is None and res.theta is None and res.kappa is None
    want = _reference("exp-radius", scheme)
    assert np.max(np.abs(np.asarray(res.tip) - want.r[:, -1])) <= 1e-8 * ref.L


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_appendix_amplitude_against_reference(scheme):
    """amplitude="appendix": theta = -(P^2 rho / m^2) b'' (the code's reading of its prefactor)."""
    # the appendix factor is P^4 rho^2 = 6.4 times the equation's, so smaller ICs keep |theta| ~ 1
    g = tuple(x / 6 for x in ref.GAMMA)
    d = tuple(x / 6 for x in ref.DELTA)
    scene = _scene(CASES["exp-radius"][0](), [jaxrod.Mode(ref.M, g, d)])
    res = jaxrod.simulate(scene, scheme=scheme, amplitude="appendix", s=S, t=T)
    fn = ref.reference_continuous if scheme == "continuous" else ref.reference_prefix
    want = fn(CASES["exp-radius"][1], ref.P, [ref.RefMode(ref.M, g, d)], S, T, base=(0.3, -0.2),
              amplitude="appendix")
    assert np.max(np.abs(np.asarray(res.theta) - want.theta)) <= 1e-8 * _scale(want.theta)
    assert np.max(np.abs(np.asarray(res.r) - want.r)) <= 1e-8 * ref.L


def test_jit_and_float64():
    """Results are float64 under the test configuration (x64 enabled by conftest)."""
    assert jax.config.jax_enable_x64
    scene = _scene(CASES["exp-radius"][0](), [jaxrod.Mode(ref.M, ref.GAMMA, ref.DELTA)])
    res = jaxrod.simulate(scene, scheme="prefix", s=S, t=T)
    assert res.r.dtype == jnp.float64 and res.theta.dtype == jnp.float64
