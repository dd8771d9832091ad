r"""Boundary-value modes (Section 4.5, Appendix A.2): conditions met, agreement, condition number.

- Uniform rod: the closed form (3.33) with its four coefficients fixed by the four conditions.
- Tapered rod: the reference (`benchmarks.reference`; continuous: DOP853 fundamental matrix at rtol
  1e-13, then a DOP853 IVP from the resulting y(0); prefix: exact matrix exponentials, the 4x4
  system in mpmath where ill-conditioned); in the prefix scheme "L" is the end of each prefix (the
  core's documented reading of the appendix's `solve_bvp` on [0, s_i]).
- b1 has the appendix's conditions b(0) = 0.5, b(L) = 0.5, b'(0) = 0, b'(L) = -2 (checked
  through the agreement); b2 has conditions on b'' and b''' only, which are visible in the outputs:
  with constant rho, theta = f b'' and kappa = f b''' (f = -1/(m^2 P^2 rho)), so theta and kappa at
  m P t = pi/2 and s = 0, L must equal f times the prescribed values.
- gamma = delta (one BVP for both): theta = sqrt(2) a(s) cos(wt - pi/4), a standing wave
  (NOTES item 10): theta vanishes at wt = 3 pi/4 and theta(wt = pi/4) = sqrt(2) theta(0).

Tolerances: the 4x4 solve amplifies the fundamental matrix's ~1e-10 error by at most its condition
number (200-400 here), so agreement is held to 1e-8 of the scale (the issue's tapered-rod bound);
the exact structural identities (conditions, standing wave) to 1e-9 of the scale.
"""

import numpy as np
import pytest
from helpers import N_POINTS, RHO, TAPER, L, M, P, S, W, core_rod, ref_scene, scale, solve_reference

import jaxrod
from benchmarks import reference as ref

F = -1.0 / (W**2 * RHO)
# a BVP on an empty prefix is void, so the prefix scheme starts after the base
S_PREFIX = np.linspace(L / N_POINTS, L, N_POINTS)
T = np.array([0.0, np.pi / (4 * W), np.pi / (2 * W), 3 * np.pi / (4 * W), 1.5, 3.0, 5.0])
APPENDIX = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))
CURV = ((3, "0", 25.0), (2, "L", -15.0), (2, "0", 12.0), (3, "L", 30.0))


BASE = (0.3, -0.2)


def _scene(rate, bvp, bvp_sin=None):
    # rate 0 is the uniform rod, with the same pytree structure as the tapered one
    mode = jaxrod.Mode(M, bvp=bvp, bvp_sin=bvp_sin)
    return jaxrod.Scene(core_rod(rate), jaxrod.Drive(P, [mode]), base=BASE)


def _ref_scene(rate, bvp, bvp_sin=None):
    return ref_scene([ref.ModeSpec(M, bvp=bvp, bvp_sin=bvp_sin)], rate, base=BASE)


def _compare(res, want, tol):
    for name in ("theta", "kappa"):
        got = np.asarray(getattr(res, name))
        exp = getattr(want, name)
        err = np.max(np.abs(got - exp))
        assert err <= tol * scale(exp), (name, err)
    err_r = np.max(np.abs(np.asarray(res.r) - want.r))
    assert err_r <= tol * L, ("r", err_r)


def _check_visible_conditions(res, scheme):
    """b2's conditions through theta = f b2'' and kappa = f b2''' at w t = pi/2 (frame 2)."""
    theta, kappa = np.asarray(res.theta), np.asarray(res.kappa)
    tol = 1e-9 * max(scale(theta), scale(kappa))
    for order, where, value in CURV:
        out = (theta if order == 2 else kappa)[2]
        if scheme == "continuous":
            got = out[0 if where == "0" else -1]
            assert abs(got - F * value) <= tol, (order, where, got, F * value)
        elif where == "L":
            # every prefix ends at its own "L": the condition holds at every output point
            assert np.max(np.abs(out - F * value)) <= tol, (order, where)


def test_uniform_bvp_against_closed_form():
    res = jaxrod.simulate(_scene(0.0, APPENDIX, CURV), scheme="continuous", s=S, t=T)
    want = ref.closed_form(_ref_scene(0.0, APPENDIX, CURV), S, T)
    assert bool(res.validity.ok)
    _compare(res, want, 1e-8)
    # the reported condition number is the 2-norm one of the 4x4 systems (max over b1, b2)
    np.testing.assert_allclose(float(res.validity.bvp_cond), np.max(want.bvp_cond), rtol=1e-6)
    _check_visible_conditions(res, "continuous")


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_tapered_bvp_against_reference(scheme):
    s = S if scheme == "continuous" else S_PREFIX
    res = jaxrod.simulate(_scene(TAPER, APPENDIX, CURV), scheme=scheme, s=s, t=T)
    want = solve_reference(scheme, _ref_scene(TAPER, APPENDIX, CURV), s, T)
    assert bool(res.validity.ok)
    # max over b1, b2 (and, in the prefix scheme, over the prefixes)
    np.testing.assert_allclose(float(res.validity.bvp_cond), np.max(want.bvp_cond), rtol=1e-6)
    _compare(res, want, 1e-8)
    _check_visible_conditions(res, scheme)


def test_standing_wave_when_both_problems_agree():
    """bvp_sin defaults to bvp: b1 = b2, theta = a (cos wt + sin wt) = sqrt(2) a cos(wt - pi/4)."""
    res = jaxrod.simulate(
        _scene(TAPER, APPENDIX), scheme="continuous", s=S, t=T, outputs=("theta",)
    )
    theta = np.asarray(res.theta)
    sc = scale(theta)
    assert np.max(np.abs(theta)) > 0.1  # not trivially zero
    assert np.max(np.abs(theta[3])) <= 1e-9 * sc  # w t = 3 pi / 4
    assert np.max(np.abs(theta[1] - np.sqrt(2) * theta[0])) <= 1e-9 * sc  # w t = pi / 4
    assert np.max(np.abs(theta[2] - theta[0])) <= 1e-9 * sc  # w t = pi / 2: a sin = a cos


def test_prefix_bvp_at_the_base_point():
    """At s_0 = 0 the prefix [0, 0] cannot meet b(0) = 0.5 = b(L) and b'(0) = 0 != b'(L) = -2 (a
    singular 4x4 system). The core documents its choice: r(0) = r0, and theta, kappa at the base
    are those of the first non-empty prefix at its own base,
    theta(0) = f (y0_1[2] cos + y0_2[2] sin), y0 that prefix's BVP initial state.
    The other points are unaffected."""
    scene = _scene(TAPER, APPENDIX, CURV)
    res = jaxrod.simulate(scene, scheme="prefix", s=S, t=T)
    assert bool(res.validity.ok)
    spec = _ref_scene(TAPER, APPENDIX, CURV)
    y0, _ = ref.bvp_initial_state(spec, 0, S[1], frozen_at=S[1])  # the first non-empty prefix
    y1, y2 = y0[:, 0], y0[:, 1]
    theta0 = F * (y1[2] * np.cos(W * T) + y2[2] * np.sin(W * T))
    kappa0 = F * (y1[3] * np.cos(W * T) + y2[3] * np.sin(W * T))
    theta, kappa = np.asarray(res.theta), np.asarray(res.kappa)
    assert np.max(np.abs(theta[:, 0] - theta0)) <= 1e-8 * scale(theta0)
    assert np.max(np.abs(kappa[:, 0] - kappa0)) <= 1e-8 * scale(kappa0)
    np.testing.assert_allclose(
        np.asarray(res.r)[:, 0], np.broadcast_to(BASE, (len(T), 2)), rtol=0, atol=1e-15
    )
    want = solve_reference("prefix", spec, S[1:], T)
    assert np.max(np.abs(theta[:, 1:] - want.theta)) <= 1e-8 * scale(want.theta)


def test_bvp_needs_four_conditions():
    with pytest.raises(ValueError, match="`bvp`"):
        jaxrod.Mode(M, bvp=APPENDIX[:3])
    with pytest.raises(ValueError, match="`bvp`"):
        jaxrod.Mode(M, bvp=(*APPENDIX, (2, "0", 1.0)))
