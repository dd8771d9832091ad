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
import reference as ref
from scipy.stats import linregress

import jaxrod

T = np.linspace(0.0, ref.T_END, ref.N_FRAMES)
CASES = {
    # scheme: (nodes per panel, panel counts, output points)
    # continuous: panels between consecutive output points (two intervals of length 1)
    "continuous": (3, [2, 4, 8], np.array([0.0, 1.0, 2.0])),
    # prefix: panels over each [0, s_i]
    "prefix": (2, [2, 4, 8], np.array([1.0, 2.0])),
}


def _scene():
    rod = jaxrod.Rod(ref.L, radius=jaxrod.Exponential(1.0, ref.TAPER), density=ref.RHO,
                     youngs_modulus=ref.E)
    return jaxrod.Scene(rod, jaxrod.Drive(ref.P, [jaxrod.Mode(ref.M, ref.GAMMA, ref.DELTA)]))


def _scheme(name, nodes, panels):
    rule = jaxrod.GaussPanels(nodes, panels)
    return jaxrod.Continuous(quadrature=rule) if name == "continuous" else jaxrod.Prefix(rule)


@pytest.mark.parametrize("scheme", list(CASES))
def test_quadrature_convergence_order(scheme):
    nodes, panels, s = CASES[scheme]
    fn = ref.reference_continuous if scheme == "continuous" else ref.reference_prefix
    want = fn(ref.exponential_rod(ref.L, 1.0, ref.TAPER, ref.RHO, ref.E), ref.P,
              [ref.RefMode(ref.M, ref.GAMMA, ref.DELTA)], s, T)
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


def test_error_estimate_covers_every_prefix():
    """When the report says the quadrature is resolved, r must be within its tolerance everywhere.

    Prefix BVP (appendix conditions for b1, mixed ones for b2) on 40 prefixes: the prefix ending at
    s = 1.5 is near a resonance of the frozen 4x4 system (cond 1.9e5) and has |theta| up to 12 rad,
    so it needs more panels than its neighbours (|theta| <= 1).
    """
    appendix = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))
    mixed = ((2, "0", 10.0), (3, "L", -5.0), (1, "0", 1.0), (2, "L", 20.0))
    rod = jaxrod.Rod(ref.L, radius=jaxrod.Exponential(1.0, ref.TAPER), density=ref.RHO,
                     youngs_modulus=ref.E)
    scene = jaxrod.Scene(rod, jaxrod.Drive(ref.P, [jaxrod.Mode(ref.M, bvp=appendix,
                                                               bvp_sin=mixed)]))
    s = np.linspace(ref.L / 40, ref.L, 40)
    # fixed panels (the automatic refinement recompiles per doubling): 3 panels of 8 nodes resolve
    # every prefix but the resonant one
    res = jaxrod.simulate(scene, _scheme("prefix", 8, 3), s=s, t=T, throw=False)
    want = ref.reference_prefix(ref.exponential_rod(ref.L, 1.0, ref.TAPER, ref.RHO, ref.E), ref.P,
                                [ref.RefMode(ref.M, bvp=appendix, bvp_sin=mixed)], s, T)
    err = np.max(np.abs(np.asarray(res.r) - want.r))
    assert bool(res.validity.finite) and bool(res.validity.bvp_ok)
    assert (not bool(res.validity.quad_ok)) or err <= 2 * float(res.validity.quad_tol), (
        err, float(res.validity.quad_error))
