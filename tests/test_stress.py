"""A fast corner of the stability grid (benchmarks/stability.py): no result may be returned as valid
but wrong against the independent reference (benchmarks.reference), scenes inside the model must
come back valid, and scenes whose exact solution blows up must be flagged.

Small sizes (16 points, 4 frames) keep the references and the solves cheap; the expectations come
from the reference, never from jaxrod.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import reference, scenes, stability

POINTS = 16
FRAMES = 4


def _spec(E, R0, rate, L, bvp):
    return stability.Rod(E, R0, rate, L).spec(bvp).with_(points=POINTS, frames=FRAMES)


# Fixed panel counts (no automatic doubling): one compilation per (scheme, IVP/BVP) keeps the file
# fast, and a fixed, possibly too coarse quadrature is exactly where an error estimate must speak
# up.
PANELS = {"continuous": 16, "prefix": 8}


def _max_abs(x):
    x = np.asarray(x)
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else np.inf


def _check(spec, scheme):
    s, t = spec.s_default(), spec.t_default()
    ref = reference.reference(spec, scheme, s, t)
    res, exc = stability.run_jaxrod(spec, scheme, s, t, quad_panels=PANELS[scheme])
    c = stability.classify(res, exc, ref, spec.length, np.arange(len(s)))
    return c, ref


# (E, R0, rate, L, bvp), scheme: cells whose exact solution is well inside the model (the reference
# gives max|theta| <= 6 rad, max|kappa| <= 10): these must come back valid and right.
INSIDE = [
    ((1e6, 3.0, 0.0, 1.0, False), "continuous"),  # stiff uniform rod
    ((1e6, 3.0, 0.0, 1.0, False), "prefix"),
    ((1e2, 0.3, 0.0, 1.0, False), "continuous"),  # flexible uniform rod (Sp ~ 2.8)
    ((1e2, 0.3, 0.0, 1.0, False), "prefix"),
    ((1e4, 3.0, -0.5, 1.0, False), "continuous"),  # tapered, growth e^{2}
    ((1e4, 3.0, -0.5, 1.0, False), "prefix"),
    ((1e6, 3.0, 0.0, 1.0, True), "continuous"),  # the appendix's BVP (x20) on a stiff rod
]
# cells whose exact theta blows up (growth e^{4|c|L} = e^{32} of the B'/B term; for the BVP an
# ill-conditioned system as well)
BLOWUP = [
    (1e2, 0.3, -2.0, 4.0, False),
    (1e2, 0.3, -2.0, 4.0, True),
]


@pytest.mark.parametrize(("cell", "scheme"), INSIDE)
def test_inside_the_model_is_valid_and_right(cell, scheme):
    spec = _spec(*cell)
    c, ref = _check(spec, scheme)
    assert ref.ok, ref.reason
    assert _max_abs(ref.theta) <= 6.0  # the premise: a scene inside the model
    assert c["cat"] == "valid", c
    assert c["err"] <= stability.TOL


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
@pytest.mark.parametrize("cell", BLOWUP)
def test_blowup_is_flagged(cell, scheme):
    spec = _spec(*cell)
    c, ref = _check(spec, scheme)
    # the reference itself shows the blow-up: |theta| beyond 1e3 rad, or r unresolvable
    th = _max_abs(ref.theta)
    assert (not ref.ok) or th > 1e3, (ref.reason, th)
    assert c["cat"] in ("flagged", "ref_failed", "error"), c


def test_prefix_on_the_appendix_rod_is_flagged():
    # With the consistent B' = 4 (R'/R) B the frozen prefixes grow like e^{-B'/B s}: |theta| ~ 1e31.
    spec = scenes.appendix().with_(points=POINTS, frames=FRAMES)
    c, ref = _check(spec, "prefix")
    assert _max_abs(ref.theta) > 1e10
    assert c["cat"] in ("flagged", "ref_failed", "error"), c
    c, ref = _check(spec, "continuous")
    assert ref.ok and c["cat"] in ("valid", "valid_model"), c


def test_no_valid_but_wrong_on_a_grid_corner():
    wrong = []
    for E in (1e2, 1e8):
        for rate in (0.0, -2.0):
            for bvp in (False, True):
                spec = _spec(E, 0.3, rate, 2.0, bvp)
                for scheme in ("continuous", "prefix"):
                    c, _ = _check(spec, scheme)
                    if c["cat"] == "WRONG":
                        wrong.append((E, rate, bvp, scheme, c))
    assert not wrong, wrong
