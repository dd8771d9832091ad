r"""Order of the theta -> r quadrature, as a fitted slope, and honesty of its error estimate.

Composite Gauss–Legendre with n nodes per panel has error $O(h^{2n})$ for a smooth integrand
($\cos\theta$, $\sin\theta$ are analytic here), so the error of r against the reference (adaptive
quadrature, ~1e-13) falls like panels$^{-2n}$. The fitted log–log slope must lie within 0.5 of $-2n$
(the smallest errors stay >= 5e-10, over 5x the ODE's own error in r (<~ 1e-10 at the default
tolerances), so the ODE shifts the fitted slope by < 0.1).

The core's error estimate must not under-estimate: err <= 1.5 est for every rule past the coarsest
(the 1.5 allows an asymptotically exact estimate, e.g. a comparison with the same rule on twice the
panels sees e(h)(1 - 2^{-2n})).
"""

import numpy as np
import pytest
from helpers import DELTA, GAMMA, L, M, P, T, core_rod, ref_mode, ref_scene, solve_reference
from scipy.stats import linregress

import jaxrod
from benchmarks import reference as ref

CASES = {
    # scheme: (nodes per panel, panel counts, output points)
    # continuous: panels between consecutive output points (two intervals of length 1)
    "continuous": (3, [2, 4, 8], np.array([0.0, 1.0, 2.0])),
    # prefix: panels over each [0, s_i]
    "prefix": (2, [2, 4, 8], np.array([1.0, 2.0])),
}


def _scene():
    return jaxrod.Scene(core_rod(), jaxrod.Drive(P, [jaxrod.Mode(M, GAMMA, DELTA)]))


def _scheme(name, nodes, panels):
    rule = jaxrod.GaussPanels(nodes, panels)
    return jaxrod.Continuous(quadrature=rule) if name == "continuous" else jaxrod.Prefix(rule)


@pytest.mark.parametrize("scheme", list(CASES))
def test_quadrature_convergence_order(scheme):
    nodes, panels, s = CASES[scheme]
    want = solve_reference(scheme, ref_scene([ref_mode()]), s, T)
    errors, estimates = [], []
    for p in panels:
        # coarse rules are deliberately unresolved: throw=False, and the estimate must say so
        res = jaxrod.simulate(_scene(), _scheme(scheme, nodes, p), s=s, t=T, throw=False)
        assert res.validity.quad_panels == p and res.validity.quad_nodes == nodes
        errors.append(np.max(np.abs(np.asarray(res.r) - want.r)))
        estimates.append(float(res.validity.quad_error))
    errors, estimates = np.array(errors), np.array(estimates)
    assert np.all(errors > 5e-10), errors  # above the ODE error: the fit sees the quadrature
    slope = linregress(np.log(panels), np.log(errors)).slope
    order = 2 * nodes
    assert abs(slope + order) <= 0.5, (slope, errors)
    assert np.all(errors[1:] <= 1.5 * estimates[1:]), (errors, estimates)
    # the coarsest rule (error >> quad_tol) is reported as unresolved
    res = jaxrod.simulate(_scene(), _scheme(scheme, nodes, panels[0]), s=s, t=T, throw=False)
    assert not bool(res.validity.quad_ok) and not bool(res.validity.ok)
    with pytest.raises(jaxrod.SimulationError):
        jaxrod.simulate(_scene(), _scheme(scheme, nodes, panels[0]), s=s, t=T)


@pytest.fixture(scope="module")
def resonant_bvp():
    """Prefix BVP (appendix conditions for b1, mixed ones for b2) on 40 prefixes: the prefix ending
    at s = 1.5 is near a resonance of the frozen 4x4 system (cond 1.9e5) and has |theta| up to
    12 rad, so it needs more panels than its neighbours (|theta| <= 1)."""
    appendix = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))
    mixed = ((2, "0", 10.0), (3, "L", -5.0), (1, "0", 1.0), (2, "L", 20.0))
    scene = jaxrod.Scene(core_rod(), jaxrod.Drive(P, [jaxrod.Mode(M, bvp=appendix, bvp_sin=mixed)]))
    s = np.linspace(L / 40, L, 40)
    want = solve_reference(
        "prefix", ref_scene([ref.ModeSpec(M, bvp=appendix, bvp_sin=mixed)]), s, T
    )
    return scene, s, want


# Fixed panels of 8 nodes (the automatic refinement recompiles per doubling). Measured against the
# reference: 3 panels leave an error ~4e7 x the tolerance at the resonant prefix, 8 panels ~40x,
# 12 panels resolve every prefix (error ~tol / 20).
@pytest.mark.parametrize("panels", [3, 8, 12])
def test_error_estimate_covers_every_prefix(resonant_bvp, panels):
    """The verdict of the report follows the true error of r, in both directions.

    - Reported resolved => r is within twice the tolerance everywhere (the estimate is evaluated on
      a few frames only, hence the 2).
    - True error <= tol / 10 => reported resolved: the estimate |Q_Gauss - Q_Kronrod| is the Gauss
      rule's own error to leading order (here it is 1-4x the measured error), so a factor 10 is
      room for the pre-asymptotic regime, not for an estimator that always says "unresolved".
    """
    scene, s, want = resonant_bvp
    res = jaxrod.simulate(scene, _scheme("prefix", 8, panels), s=s, t=T, throw=False)
    v = res.validity
    err = float(np.max(np.abs(np.asarray(res.r) - want.r)))
    tol, est, quad_ok = float(v.quad_tol), float(v.quad_error), bool(v.quad_ok)
    assert bool(v.finite) and bool(v.bvp_ok)
    assert tol == 1e-10 * L  # the default the measured errors above are compared with
    # the premise of each case, from the reference: both rules below get exercised
    assert (err <= tol / 10) if panels == 12 else (err > 2 * tol), (panels, err)
    if quad_ok:
        assert err <= 2 * tol, (err, est)
    if err <= tol / 10:
        assert quad_ok, (err, est)
