"""Multi-mode superposition (3.18): theta of several modes is the sum of the single-mode thetas.

The mode ODEs are linear and independent, so theta (and kappa) must add exactly, for modes of
different m (m = 4.7 is real, NOTES item 9) and for two modes sharing one m (and so one operator).
r is not additive (it integrates cos/sin of theta), so the two-mode r is checked against the
reference. Tolerances: 1e-9 of the scale for theta/kappa (each solve is accurate to ~1e-10; the
continuous scheme solves the modes' operators together, with their own step sequence); 1e-8 L for r.
"""

import numpy as np
import pytest
from helpers import (
    DELTA,
    GAMMA,
    L,
    M,
    P,
    S,
    T,
    core_rod,
    ref_mode,
    ref_scene,
    scale,
    solve_reference,
)

import jaxrod

G2 = (0.4, -3.0, 2.0, 1.0)
D2 = (-2.0, 1.0, 3.0, -0.2)
G3 = (1.0, 1.0, -4.0, 2.0)
D3 = (0.5, -2.0, 1.0, 1.0)


def _scene(modes):
    return jaxrod.Scene(core_rod(), jaxrod.Drive(P, modes), base=(0.3, -0.2))


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_two_modes_superpose(scheme):
    a = jaxrod.Mode(M, GAMMA, DELTA)
    b = jaxrod.Mode(4.7, G2, D2)
    both = jaxrod.simulate(_scene([a, b]), scheme=scheme, s=S, t=T)
    one = jaxrod.simulate(_scene([a]), scheme=scheme, s=S, t=T)
    two = jaxrod.simulate(_scene([b]), scheme=scheme, s=S, t=T)
    for name in ("theta", "kappa"):
        total = np.asarray(getattr(one, name)) + np.asarray(getattr(two, name))
        got = np.asarray(getattr(both, name))
        assert np.max(np.abs(got - total)) <= 1e-9 * scale(total), name
    # both modes matter, and r of the sum is not the sum of the r's
    assert np.max(np.abs(np.asarray(two.theta))) > 0.1
    spec = ref_scene([ref_mode(), ref_mode(G2, D2, m=4.7)], base=(0.3, -0.2))
    want = solve_reference(scheme, spec, S, T)
    assert np.max(np.abs(np.asarray(both.r) - want.r)) <= 1e-8 * L
    assert np.max(np.abs(np.asarray(both.theta) - want.theta)) <= 1e-8 * scale(want.theta)
    # the validity envelope of several modes bounds |theta| from above
    assert float(both.validity.max_abs_theta) >= np.max(np.abs(want.theta)) * (1 - 1e-9)


@pytest.mark.parametrize("scheme", ["prefix"])
def test_two_modes_sharing_one_m(scheme):
    """Equal m: one operator serves both; theta is that of the summed initial conditions."""
    a = jaxrod.Mode(M, GAMMA, DELTA)
    c = jaxrod.Mode(M, G3, D3)
    both = jaxrod.simulate(_scene([a, c]), scheme=scheme, s=S, t=T)
    summed = jaxrod.simulate(
        _scene([jaxrod.Mode(M, np.add(GAMMA, G3), np.add(DELTA, D3))]), scheme=scheme, s=S, t=T
    )
    for name in ("theta", "kappa", "r"):
        got = np.asarray(getattr(both, name))
        want = np.asarray(getattr(summed, name))
        assert np.max(np.abs(got - want)) <= 1e-9 * scale(want), name
