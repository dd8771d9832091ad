"""Positivity proved, not sampled (issue 13, item 3): interval enclosures of expressions and of the
built-in families, bisection, and the scene reader's messages.

The enclosures are checked against the simulator's own evaluation (JAX, float64): every value JAX
computes at a point of a box must lie inside the box's enclosure (or the enclosure says it may be
undefined). That property is what makes a proof a proof; hypothesis searches for a violation over
random expressions and boxes.
"""

import math
import os

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import EXPRESSIONS

import jaxrod
from jaxrod.io import SceneError, parse_expression, prove_positive, scene_from_toml
from jaxrod.io._enclosure import enclosure, stiffness_enclosure
from jaxrod.io._interval import Interval

# CI: a fixed, derandomised set; JAXROD_FUZZ_EXAMPLES=N searches N fresh random examples instead
_SEARCH = int(os.environ.get("JAXROD_FUZZ_EXAMPLES", "0"))
FUZZ = settings(
    max_examples=_SEARCH or 150,
    deadline=None,
    derandomize=not _SEARCH,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def _jax_values(expr, points):
    return np.asarray(expr(jnp.asarray(points, dtype=jnp.float64)), dtype=np.float64)


def _assert_encloses(enc_value: Interval, values, where):
    for i, v in enumerate(values):
        lo, hi, bad = enc_value.lo[i], enc_value.hi[i], enc_value.bad[i]
        if bad:
            continue  # "may be undefined here": claims nothing
        assert not math.isnan(v), (where, i, v, lo, hi)
        assert lo <= v <= hi, (where, i, v, lo, hi)


@FUZZ
@given(
    text=EXPRESSIONS,
    a=st.floats(-3.0, 3.0, allow_nan=False),
    width=st.one_of(st.floats(0.0, 3.0), st.sampled_from([0.0, 1e-12, 1e-6])),
)
def test_enclosure_contains_every_value_jax_computes(text, a, width):
    expr = parse_expression(text)
    enc = enclosure(expr)
    b = a + width
    # one box, and points inside it (its ends included)
    points = np.unique(np.concatenate([[a, b], np.linspace(a, b, 33)]))
    box = enc(Interval.of(np.full(points.shape, a), np.full(points.shape, b)))
    _assert_encloses(box, _jax_values(expr, points), (text, a, b))
    # each point as a zero-width box
    _assert_encloses(enc(Interval.of(points)), _jax_values(expr, points), (text, "points"))


@FUZZ
@given(text=EXPRESSIONS, length=st.sampled_from([0.5, 2.0, 7.0]))
def test_a_proof_holds_at_every_point_jax_evaluates(text, length):
    """Proved positive => positive and finite wherever the simulator evaluates it (10^4 points,
    not the grid the proof started from); refused => the witness really is not provably > 0."""
    expr = parse_expression(text)
    outcome = prove_positive(expr, length)
    points = np.sort(np.random.default_rng(0).uniform(0.0, length, 10_000))
    if outcome.proved:
        values = _jax_values(expr, points)
        assert np.all(np.isfinite(values) & (values > 0)), text
        assert outcome.lower > 0 and np.min(values) >= outcome.lower
    else:
        assert outcome.kind in ("counterexample", "unresolved")
        assert 0.0 <= outcome.s <= length
        v = _jax_values(expr, np.asarray([outcome.s]))[0]
        at = enclosure(expr)(Interval.of(np.asarray([outcome.s])))
        # not positive, not finite, or (unresolved) an enclosure that reaches zero
        assert not (math.isfinite(v) and v > 0) or at.lo[0] <= 0 or outcome.lower <= 0, text


# ---- the built-in families -----------------------------------------------------------------
FAMILIES = {
    "constant": lambda: jaxrod.Constant(0.7),
    "exponential": lambda: jaxrod.Exponential(10.0, -2.8),
    "exponential-negative": lambda: jaxrod.Exponential(1.0, -1.0, offset=-0.2),
    "sinusoidal": lambda: jaxrod.Sinusoidal(3.0, 9.0, 0.0, 1.3),
    "sinusoidal-touching": lambda: jaxrod.Sinusoidal(3.0, 9.0, 0.0, 1.0),
    "gaussian": lambda: jaxrod.Gaussian(0.25, 0.4, 0.2, slope=-0.05, offset=0.15),
    "gaussian-dip": lambda: jaxrod.Gaussian(-0.5, 1.003, 3e-4, offset=0.4),
    "polynomial": lambda: jaxrod.Polynomial([1.0, -1.0, 0.3]),
    "polynomial-root": lambda: jaxrod.Polynomial([0.25, -1.0, 1.0]),  # (s - 1/2)^2
    "logspline": lambda: jaxrod.LogSpline([0.1, -1.0, 2.0, 0.3, -0.7], 2.0),
    "logspline-underflow": lambda: jaxrod.LogSpline([0.0, -800.0, 0.0], 2.0),
}
POSITIVE = {"constant", "exponential", "sinusoidal", "gaussian", "polynomial", "logspline"}


@pytest.mark.parametrize("name", list(FAMILIES))
def test_family_enclosures_and_proofs(name):
    profile = FAMILIES[name]()
    L = 2.0
    enc = enclosure(profile)
    # sound: every JAX value inside the enclosure of its box (boxes of several widths; for the
    # spline, boxes within one knot interval, as the proof cuts them)
    rng = np.random.default_rng(1)
    for width in (1e-9, 1e-3, 0.1, 0.45):
        lo = rng.uniform(0.0, L - width, 200)
        if isinstance(profile, jaxrod.LogSpline):
            h = L / (len(profile.log_values) - 1)
            lo = np.minimum(lo, (np.floor(lo / h) + 1) * h - width)
        hi = lo + width
        box = enc(Interval.of(lo, hi))
        for frac in (0.0, 0.3, 1.0):
            s = lo + frac * (hi - lo)
            _assert_encloses(box, np.asarray(profile(jnp.asarray(s))), (name, width, frac))
    outcome = prove_positive(profile, L)
    assert outcome.proved == (name in POSITIVE), outcome
    if outcome.proved:
        s = np.linspace(0.0, L, 20_001)
        assert float(np.min(np.asarray(profile(jnp.asarray(s))))) >= outcome.lower > 0
    else:
        v = float(profile(jnp.asarray(outcome.s)))
        assert v <= 1e-12 * float(np.max(np.abs(np.asarray(profile(jnp.linspace(0, L, 9)))))), (
            outcome,
            v,
        )


def test_a_dip_between_samples_is_found_and_measured():
    """Table row 6: R = 0.5 - exp(-1e7 (s - 1.003)^2) dips to -0.5 over a width of 5e-4, which
    falls between the points of any grid coarser than that (257 points on [0, 2]: 0.0078 apart)."""
    expr = parse_expression("0.5 - exp(-1e7*(s-1.003)^2)")
    grid = np.linspace(0.0, 2.0, 257)
    assert np.all(_jax_values(expr, grid) > 0)  # sampling says positive
    outcome = prove_positive(expr, 2.0)
    assert outcome.kind == "counterexample"
    assert abs(outcome.s - 1.003) < 1e-6  # refined to the bottom of the dip
    assert float(expr(outcome.s)) == pytest.approx(-0.5, abs=1e-6)


def test_stiffness_from_radius_underflows_to_zero():
    """R = 1e-90 > 0 but B = E pi R^4 / 4 is 0 in float64: the ODE's leading coefficient."""
    assert prove_positive(1e-90, 2.0).proved
    outcome = prove_positive(1e-90, 2.0, enclose=stiffness_enclosure(1.6e8, 1e-90))
    assert outcome.kind == "counterexample"
    assert prove_positive(1.0, 2.0, enclose=stiffness_enclosure(1.6e8, 1.0)).proved


def test_arbitrary_functions_are_not_claimed():
    assert prove_positive(jaxrod.Function(lambda s: 1.0 + s), 2.0).kind == "unsupported"
    # a Function made from an expression is enclosed with its (possibly fitted) parameters
    prof = parse_expression("1.5 - s").to_profile()
    assert prove_positive(prof, 1.0).proved and not prove_positive(prof, 2.0).proved


SCENE = """
[rod]
length = 2.0
radius = {radius}
density = {density}
youngs_modulus = 1000.0
[drive]
P = 1.0
modes = [{{ m = 1, gamma = [0, 0, 1, 0], delta = [0, 0, 0, 1] }}]
"""


@pytest.mark.parametrize(
    "radius, density, key, value, at",
    [
        ('"0.5 - exp(-1e7*(s-1.003)^2)"', "1.0", "rod.radius", "-0.5", "1.003"),
        ("0.3", '"1 - s"', "rod.density", "-1", "2"),
        (
            '{ family = "gaussian", amplitude = -0.5, centre = 1.003, width = 3e-4, offset = 0.4 }',
            "1.0",
            "rod.radius",
            "-0.1",
            "1.003",
        ),
        ('"1/(s - 1)"', "1.0", "rod.radius", "", "1"),
    ],
)
def test_scene_reader_names_file_key_point_and_value(radius, density, key, value, at):
    with pytest.raises(SceneError) as info:
        scene_from_toml(SCENE.format(radius=radius, density=density), "bent.toml")
    msg = str(info.value)
    assert msg.startswith("bent.toml: ") and f"`{key}`" in msg, msg
    assert f"at s = {at}" in msg, msg
    if value:
        assert f"is {value} " in msg, msg
    assert "np.float64" not in msg and "array(" not in msg, msg


def test_scene_reader_accepts_positive_profiles_it_used_to_sample():
    spec = scene_from_toml(
        SCENE.format(radius='"0.5 + 0.4*sin(9*s)"', density='"1 + s^0.5"'), "ok.toml"
    )
    assert spec.data["rod"]["radius"] == "0.5 + 0.4*sin(9*s)"
