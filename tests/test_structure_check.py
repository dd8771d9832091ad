"""The rod-wide structure check proves positivity from closed-form ranges where a profile's family
has one (`range_on`), and samples otherwise.

- `range_on` is a bound: every sampled value of the profile on [0, L] lies within it (a closed-form
  fact about each family, checked on dense grids over random parameters);
- where the ranges prove R, rho (and B) positive and finite, nothing is sampled; where they do not,
  the samples decide and the error names the point, as before.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrod
from jaxrod import _scene


def _families(rng):
    for _ in range(40):
        yield jaxrod.Constant(rng.uniform(-2, 2))
        yield jaxrod.Exponential(rng.uniform(-3, 3), rng.uniform(-4, 4), rng.uniform(-2, 2))
        yield jaxrod.Sinusoidal(
            rng.uniform(-3, 3), rng.uniform(0, 20), rng.uniform(-4, 4), rng.uniform(-2, 2)
        )


def test_range_on_bounds_every_value_on_the_rod():
    rng = np.random.default_rng(7)
    for L in (0.5, 2.0, 7.0):
        s = jnp.linspace(0.0, L, 4001)
        for prof in _families(rng):
            lo, hi = prof.range_on(L)
            v = np.asarray(jax.vmap(prof)(s))
            assert lo <= v.min() and v.max() <= hi, (prof, L, lo, hi, v.min(), v.max())


def _rod(radius, density=1.0, stiffness=None):
    return jaxrod.Scene(
        rod=jaxrod.Rod(
            2.0, radius=radius, density=density, youngs_modulus=40.0, stiffness=stiffness
        ),
        drive=jaxrod.Drive(P=1.0, modes=[jaxrod.Mode(2.0, [0.1, 0, 0, 0], [0, 0.1, 0, 0])]),
    )


def _no_sampling(*args, **kwargs):
    raise AssertionError("the structure was sampled")


@pytest.mark.parametrize(
    "radius, density",
    [
        (1.0, 2.0),
        (jaxrod.Sinusoidal(3.0, 9.0, 0.0, 1.3), 1.0),  # the seed's R = 3 (sin 9s + 1.3)
        (jaxrod.Exponential(10.0, -2.8), jaxrod.Exponential(1.0, 1.0, 0.5)),
    ],
)
def test_proved_positive_rods_are_not_sampled(monkeypatch, radius, density):
    scene = _rod(radius, density)
    monkeypatch.setattr(_scene, "_structure_values", _no_sampling)
    jaxrod.check_structure(scene, np.linspace(0.0, 2.0, 11))


@pytest.mark.parametrize(
    "radius, where",
    [
        # sin(s) + 0.5 < 0 past s = 7 pi / 6 ~ 3.67: not on [0, 2], so positive, but the range
        # [-0.5, 1.5] does not prove it: sampled, and accepted
        (jaxrod.Sinusoidal(1.0, 1.0, 0.0, 0.5), None),
        # negative near s = 1.5 (sin(3 s) + 0.5 < 0 for 7 pi/18 < s < 11 pi/18)
        (jaxrod.Sinusoidal(1.0, 3.0, 0.0, 0.5), "radius"),
        # a NaN frequency: no range; the samples are NaN
        (jaxrod.Sinusoidal(1.0, float("nan"), 0.0, 2.0), "radius"),
        # an exponential crossing zero at s = ln 2
        (jaxrod.Exponential(-1.0, 1.0, 2.0), "radius"),
    ],
)
def test_unproved_rods_are_sampled_and_named(monkeypatch, radius, where):
    scene = _rod(radius)
    calls = []
    real = _scene._structure_values

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(_scene, "_structure_values", counted)
    if where is None:
        jaxrod.check_structure(scene)
    else:
        with pytest.raises(ValueError, match=where):
            jaxrod.check_structure(scene)
    assert calls == [1]


def test_a_given_stiffness_without_a_range_is_sampled(monkeypatch):
    scene = _rod(1.0, 1.0, stiffness=lambda s: 1.0 - s)  # negative past s = 1
    with pytest.raises(ValueError, match="stiffness"):
        jaxrod.check_structure(scene)


def test_points_outside_the_rod_are_sampled(monkeypatch):
    # the ranges cover [0, L] only: points beyond it go to the samples
    scene = _rod(1.0)
    calls = []
    real = _scene._structure_values
    monkeypatch.setattr(_scene, "_structure_values", lambda *a: calls.append(1) or real(*a))
    jaxrod.check_structure(scene, np.array([0.0, 1.0, 2.5]))
    assert calls == [1]


def test_a_profile_put_in_place_by_tree_at_is_sampled():
    # `eqx.tree_at` can put any callable module where a profile was: it has no range, so it is
    # sampled (and a bad one named), never an AttributeError
    import equinox as eqx

    class Dip(eqx.Module):
        def __call__(self, s):
            return 1.0 - s

    scene = eqx.tree_at(lambda c: c.rod.radius, _rod(1.0), Dip())
    with pytest.raises(ValueError, match="radius"):
        jaxrod.check_structure(scene)
