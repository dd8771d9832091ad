"""Sizes are checked before work: the memory estimate bounds what XLA allocates, a run that cannot
fit is refused at once with the estimate, and one whose per-frame work alone is too large runs in
chunks of frames with the same result."""

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrod


def _compiled_bytes(scene, scheme, s, t):
    dyn, static = eqx.partition(scene, eqx.is_array)

    def run(d, s, t):
        return scheme.evaluate(
            eqx.combine(d, static), s, t, outputs=jaxrod.OUTPUTS, amplitude="equation"
        )

    m = jax.jit(run).lower(dyn, s, t).compile().memory_analysis()
    return m.temp_size_in_bytes + m.output_size_in_bytes + m.argument_size_in_bytes


@pytest.mark.parametrize("name", ["continuous", "prefix"])
@pytest.mark.parametrize("points,frames", [(60, 30), (240, 120)])
def test_the_estimate_bounds_what_xla_allocates(name, points, frames):
    """XLA's own accounting of the compiled program (arguments, outputs, temporaries) is below
    the estimate, and the estimate is not a gross overstatement (within 3x): it follows the
    sizes the schemes allocate by."""
    scene = jaxrod.load_scene("appendix", points=points, frames=frames)
    s = jnp.linspace(0.0, scene.rod.length, points + 1)
    t = jnp.linspace(0.0, 5.0, frames)
    scheme = jaxrod.as_scheme(name).prepared(scene, s, concrete=True)
    scheme = dataclasses.replace(scheme, time=jaxrod.Direct())  # the larger per-frame work
    actual = _compiled_bytes(scene, scheme, s, t)
    estimate = jaxrod.memory_estimate(scene, scheme, points + 1, frames, jaxrod.OUTPUTS).total
    assert actual <= estimate <= 3 * actual, (actual, estimate)


def test_a_run_that_cannot_fit_is_refused_before_any_work():
    scene = jaxrod.load_scene("appendix", points=10_000_000)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"10000001 points x 368 frames .* needs about .* GB"):
        jaxrod.simulate(scene, "continuous", max_memory=8e9)
    assert time.perf_counter() - t0 < 5.0  # the refusal is an estimate, not an attempt
    with pytest.raises(ValueError, match="100000000 frames"):
        jaxrod.simulate(jaxrod.load_scene("appendix", points=40), t=np.linspace(0, 5, 100_000_000))
    with pytest.raises(ValueError, match="`max_memory`"):
        jaxrod.simulate(jaxrod.load_scene("appendix", points=40), max_memory=float("nan"))


@pytest.mark.parametrize("name", ["continuous", "prefix"])
def test_frames_in_chunks_equal_frames_at_once(name):
    scene = jaxrod.load_scene("appendix", points=80, frames=45)
    whole = jaxrod.simulate(scene, name)
    est = jaxrod.memory_estimate(
        scene,
        # as `simulate` sizes a concrete run (its solve's interpolant included)
        jaxrod.as_scheme(name).prepared(scene, whole.s, concrete=False).for_concrete_run(),
        81,
        45,
        jaxrod.OUTPUTS,
    )
    budget = est.fixed + est.outputs + 6.5 * est.per_frame  # 6 frames per chunk: 8 chunks
    chunked = jaxrod.simulate(scene, name, max_memory=budget)
    assert chunked.r.shape == whole.r.shape and bool(chunked.validity.ok)
    for field in ("r", "theta", "kappa", "tip"):
        np.testing.assert_array_equal(
            np.asarray(getattr(chunked, field)), np.asarray(getattr(whole, field))
        )
