"""Bad input -> ValueError naming the parameter (in backticks) and its value; blow-up -> reported.

Every bad input listed in issue 2: L <= 0; R <= 0, rho <= 0 or non-finite anywhere on the rod;
E <= 0; m or P <= 0; gamma/delta not of length 4; fewer than 2 points; non-finite or unsorted times;
a BVP with other than four conditions. Construction and simulation are both inside the `raises`
block: the error may come from either, but it must come, and name the culprit.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DELTA, GAMMA, N_POINTS, RHO, E, L, M, P, S, T, W, core_rod, ref_mode, ref_scene

import jaxrod
from benchmarks import reference as ref


def _run(
    length=L,
    radius=1.0,
    density=RHO,
    E=E,
    m=M,
    P=P,
    gamma=GAMMA,
    delta=DELTA,
    s=S,
    t=T,
    bvp=None,
    stiffness=None,
    base=(0.0, 0.0),
):
    rod = jaxrod.Rod(length, radius=radius, density=density, youngs_modulus=E, stiffness=stiffness)
    mode = jaxrod.Mode(m, bvp=bvp) if bvp is not None else jaxrod.Mode(m, gamma, delta)
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), base=base)
    return jaxrod.simulate(scene, scheme="prefix", s=s, t=t)


def _neg_after(x0):
    """A radius/density that is positive near the base and negative beyond s = x0."""
    return jaxrod.Exponential(1.0, -1.0, offset=-np.exp(-x0))


def _inf_after(x0):
    return jaxrod.Function(lambda s: jnp.where(s > x0, jnp.inf, 1.0))


def _nan_after(x0):
    return jaxrod.Function(lambda s: jnp.where(s > x0, jnp.nan, 1.0))


FOUR = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))

CASES = {
    # id: (kwargs, parameter name, strings of the value that the message must contain)
    "length-zero": (dict(length=0.0), "length", ["0"]),
    "length-negative": (dict(length=-2.0), "length", ["-2"]),
    "length-nan": (dict(length=float("nan")), "length", ["nan"]),
    "radius-zero": (dict(radius=0.0), "radius", ["0"]),
    "radius-negative": (dict(radius=-1.0), "radius", ["-1"]),
    "radius-negative-somewhere": (dict(radius=_neg_after(1.2)), "radius", []),
    "radius-inf-somewhere": (dict(radius=_inf_after(1.5)), "radius", ["inf"]),
    "radius-nan-somewhere": (dict(radius=_nan_after(0.5)), "radius", ["nan"]),
    "density-zero": (dict(density=0.0), "density", ["0"]),
    "density-negative": (dict(density=-1.5), "density", ["-1.5"]),
    "density-negative-somewhere": (dict(density=_neg_after(0.7)), "density", []),
    "density-nan-somewhere": (dict(density=_nan_after(1.0)), "density", ["nan"]),
    "E-zero": (dict(E=0.0), "youngs_modulus", ["0"]),
    "E-negative": (dict(E=-5.0), "youngs_modulus", ["-5"]),
    "E-inf": (dict(E=float("inf")), "youngs_modulus", ["inf"]),
    "m-zero": (dict(m=0.0), "m", ["0"]),
    "m-negative": (dict(m=-5.0), "m", ["-5"]),
    "P-zero": (dict(P=0.0), "P", ["0"]),
    "P-negative": (dict(P=-1.3), "P", ["-1.3"]),
    "gamma-three": (dict(gamma=(1.0, 2.0, 3.0)), "gamma", ["1", "2", "3"]),
    "gamma-five": (dict(gamma=(1.0, 2.0, 3.0, 4.0, 5.5)), "gamma", ["5.5"]),
    "delta-three": (dict(delta=(1.0, 2.0, 3.0)), "delta", ["1", "2", "3"]),
    "delta-nan": (dict(delta=(1.0, float("nan"), 3.0, 4.0)), "delta", ["nan"]),
    "s-one-point": (dict(s=[1.0]), "s", ["1"]),
    "s-empty": (dict(s=[]), "s", ["0"]),
    "s-unsorted": (dict(s=[0.0, 1.5, 1.0, 2.0]), "s", ["1.5"]),
    "s-outside-rod": (dict(s=[0.0, 1.0, 3.0]), "s", ["3"]),
    "t-nan": (dict(t=[0.0, float("nan"), 1.0]), "t", ["nan"]),
    "t-inf": (dict(t=[0.0, 1.0, float("inf")]), "t", ["inf"]),
    "t-unsorted": (dict(t=[0.0, 2.0, 1.0]), "t", ["2", "1"]),
    "bvp-three": (dict(bvp=FOUR[:3]), "bvp", ["3"]),
    "bvp-five": (dict(bvp=(*FOUR, (2, "0", 1.0))), "bvp", ["5"]),
    "stiffness-negative": (dict(stiffness=jaxrod.Polynomial([1.0, -1.0])), "stiffness", []),
    "base-shape": (dict(base=(0.0, 0.0, 0.0)), "base", ["3"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_raises_value_error_naming_it(case):
    kwargs, name, values = CASES[case]
    with pytest.raises(ValueError) as info:
        _run(**kwargs)
    msg = str(info.value)
    assert f"`{name}`" in msg, msg
    for v in values:
        assert v in msg, (v, msg)


def test_too_few_default_points():
    """Settings(points=0) would give a single output point."""
    with pytest.raises(ValueError, match="`points`"):
        jaxrod.Settings(points=0)


def test_good_input_runs():
    """The baseline of the cases above is valid (so each case fails for its own reason)."""
    res = _run()
    assert bool(res.validity.ok)


# --------------------------------------------------------------------------------------------------
# Blow-up (NOTES item 4): the exact B'/B = -4c makes solutions grow like e^{4cs}, and the local
# sperm number grows like e^{cs}: a rod with R = e^{-s} and L = 30 overflows double precision.
# --------------------------------------------------------------------------------------------------

L_BLOW = 30.0


def _blowup_scene():
    rod = core_rod(-1.0, L_BLOW)
    return jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(M, GAMMA, DELTA)]))


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_blowup_is_reported(scheme):
    s = np.linspace(0.0, L_BLOW, N_POINTS)
    res = jaxrod.simulate(_blowup_scene(), scheme=scheme, s=s, t=T, throw=False)
    v = res.validity
    assert not bool(v.ok) and not bool(v.model_ok)
    assert not bool(v.finite) or not bool(v.ode_ok)
    assert v.problems()  # a human-readable reason
    assert res.r.shape == (len(T), len(s), 2)  # never a silently wrong shape
    with pytest.raises(jaxrod.SimulationError):
        jaxrod.simulate(_blowup_scene(), scheme=scheme, s=s, t=T)
    assert issubclass(jaxrod.SimulationError, RuntimeError)


def test_large_but_finite_growth_is_not_trusted():
    """R = e^{-0.5 s}, L = 2: the prefix scheme's theta reaches ~1e4 rad (finite). Such a result
    is outside the small-curvature model and must not be reported as model-valid."""
    scene = jaxrod.Scene(core_rod(-0.5), jaxrod.Drive(P, [jaxrod.Mode(M, GAMMA, DELTA)]))
    # fixed panels: the automatic refinement would recompile for each doubling of the panels
    scheme = jaxrod.Prefix(quadrature=jaxrod.GaussPanels(12, 3))
    res = jaxrod.simulate(scene, scheme, s=S, t=T, throw=False)
    # the exact amplitude of each frozen prefix: |a1 cos + a2 sin| <= sqrt(a1^2 + a2^2)
    rod_ref = ref_scene([ref_mode()], -0.5)
    envelope = 0.0
    for si in S:
        roots = ref.frozen_roots(rod_ref, si, W)
        a1 = ref.closed_form_derivs([si], roots, GAMMA)[2, 0] / (W**2 * RHO)
        a2 = ref.closed_form_derivs([si], roots, DELTA)[2, 0] / (W**2 * RHO)
        envelope = max(envelope, np.hypot(a1, a2))
    assert envelope > 1e3
    assert not bool(res.validity.model_ok)
    np.testing.assert_allclose(float(res.validity.max_abs_theta), envelope, rtol=1e-6)
    assert float(res.validity.max_abs_kappa) > float(res.validity.kappa_limit)
