"""How many XLA programs a run compiles (issue 28, item 1), counted with JAX's own compile events
(`jax.monitoring`: one `/jax/core/compile/backend_compile_duration` event per program compiled,
or read from the persistent cache, which the tests keep off).

The budgets come from the design, one program per distinct structure and shape:
- `simulate` of a new scene: two, the spatial stage (with its quadrature check) and the frames;
  building the scene compiles nothing (host numbers are converted by NumPy).
- the same scene with only a constant of its expression profile changed: none (the expression is
  static by its parse tree; its numbers are parameters), and likewise a family profile's
  parameter; a profile of another family is another spatial stage, and the frames (which take
  the spatial stage's arrays only) are the same program: one.
- a sweep: one cell program for its blocks, which also runs the probe cells that choose the
  panels (`jaxrod.sweep._runner`), and one more only if the probes need more panels than
  `PROBE_PANELS`; a second sweep of the same scene at other axis values: none.
- a fit (method lm, the default): its step once, which also makes the start; another target of
  the same shapes: none at all (every program takes the problem as an argument). The rest of a
  first fit (the final loss, the theta basis of the start, the panel choice's simulation and a
  few eager one-operation programs) is not budgeted one by one.
"""

import contextlib

import jax
import pytest

import jaxrod
from jaxrod.io import read_scene
from jaxrod.sweep import SweepPlan, parse_axis, run_sweep
from jaxrod.sweep._runner import PROBE_PANELS

_COMPILE = "/jax/core/compile/backend_compile_duration"
_SEEN: list = []
_ON = [False]


def _listener(event, duration, **kwargs):
    if _ON[0] and event == _COMPILE:
        _SEEN.append(kwargs.get("fun_name", "?"))


jax.monitoring.register_event_duration_secs_listener(_listener)


@contextlib.contextmanager
def compiled():
    """The names of the programs compiled inside the block."""
    _SEEN.clear()
    _ON[0] = True
    names = []
    try:
        yield names
    finally:
        _ON[0] = False
        names.extend(_SEEN)


# a structure no other test uses (JAX's in-memory caches are cleared between test modules)
EXPR = "0.45*exp(-0.6*s) + 0.05*sin(4*s) + 0.02*cos(7*s)"
BASE = read_scene("appendix").replace_solve(points=20, frames=4)


def _spec(radius: str):
    return BASE.replace_keys([f"rod.radius={radius}"])


def _family(scale, rate):
    return _spec(f'{{family = "exponential", scale = {scale}, rate = {rate}, offset = 0.07}}')


@pytest.fixture(scope="module", autouse=True)
def _fresh():
    jax.clear_caches()


def test_a_new_scene_compiles_its_two_stages_and_a_changed_constant_none():
    with compiled() as built:
        scene = _spec(f'"{EXPR}"').build()
        other = _spec(f'"{EXPR.replace("0.45", "0.4").replace("7*s", "6.5*s")}"').build()
    assert built == []
    with compiled() as first:
        a = jaxrod.simulate(scene)
    assert 0 < len(first) <= 2, first
    with compiled() as changed:
        b = jaxrod.simulate(other)
    assert changed == [], changed
    assert float(abs(a.r - b.r).max()) > 0  # another rod, not a cached result
    # a family profile: its own spatial stage; its parameters are parameters
    with compiled() as family:
        c = jaxrod.simulate(_family(0.45, -0.6).build())
    assert len(family) <= 1, family
    with compiled() as param:
        d = jaxrod.simulate(_family(0.4, -0.5).build())
    assert param == [], param
    assert float(abs(c.r - d.r).max()) > 0


def test_a_sweep_compiles_one_cell_program(tmp_path):
    spec = _spec(f'"{EXPR.replace("cos", "sin")}"')

    def plan(lo):
        axes = ("rod.youngs_modulus=log:1e3:1e4:2", f"drive.P=lin:{lo}:1.2:2")
        return SweepPlan(tuple(parse_axis(a) for a in axes), chunk=4)

    with compiled() as first:
        report = run_sweep(spec, plan(0.8), tmp_path / "a.zarr", progress=False)
    assert report.valid == 4
    budget = 1 if report.quad_panels in (None, PROBE_PANELS) else 2
    assert 0 < len(first) <= budget, (first, report.quad_panels)
    with compiled() as again:
        other = run_sweep(spec, plan(0.7), tmp_path / "b.zarr", progress=False)
    assert other.valid == 4 and other.quad_panels == report.quad_panels
    assert again == [], again


def _demo_fit(tmp_path, seed):
    import numpy as np

    import fitting
    from fitting.demo import demo_target

    config = fitting.FitConfig(
        fit=("radius", "gamma", "delta"), knots=3, starts=1, lm_steps=2, scheme="continuous"
    )
    path = tmp_path / f"t{seed}.npz"
    np.savez(path, **demo_target(seed=seed))
    return fitting.fit(path, config, progress=False)


def test_a_fit_compiles_its_step_once(tmp_path):
    """`fitting.fit` (method lm, the default): the Levenberg–Marquardt step is one program, which
    also makes the start (no init program of its own)."""
    with compiled() as first:
        _demo_fit(tmp_path, 3)
    assert first.count("jit(lm_method_step)") == 1, first
    assert not [n for n in first if "init" in n], first


def test_another_target_of_the_same_shapes_compiles_nothing(tmp_path):
    """A second target of the same shapes (other noise) compiles nothing at all, since every
    program of a fit takes the problem as an argument. [FULL tier: in the CI tier's whole run
    (2026-12-25) the second fit compiled 23 one-operation eager programs (`stage`, `add`,
    `broadcast_in_dim`, ...) that it does not compile when this module runs alone; not yet
    understood.]"""
    _demo_fit(tmp_path, 3)
    with compiled() as second:
        res = _demo_fit(tmp_path, 4)
    assert second == [], second
    assert res.traces == {"lm.step": 0}, res.traces
