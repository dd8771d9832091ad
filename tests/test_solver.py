"""The continuous scheme's ODE solve: the unrolled Dopri8 and the kept interpolant.

`jaxrod.UnrolledDopri8` is `diffrax.Dopri8` with its stages written out, and `dense_steps` evaluates
the solver's own interpolant at the save points after the solve instead of while it runs: neither
changes the mathematics, so each is checked against the plain diffrax way it replaces, to rounding.
"""

import os
import subprocess
import sys

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrod
from jaxrod.schemes import _drive, _ode

EPS = float(jnp.finfo(jnp.float64).eps)


def rounding(steps) -> float:
    """How far two programs of the same arithmetic may differ, relative to a solution's scale,
    after `steps` equal steps: XLA compiles each program on its own and may contract its
    multiply-adds differently (the CPU code generator's choice), so each step may differ by
    rounding, of order eps, and the differences add up over the steps of a stable solve."""
    return max(int(steps), 16) * EPS


@pytest.fixture(scope="module")
def scene():
    return jaxrod.load_scene("appendix")


def _fundamental(scene, save, **kw):
    table = _drive.ModeTable.of(scene.drive)
    omega, _, _ = _drive.frequencies(table, scene.drive.P, jnp.float64)
    options = dict(
        solver=jaxrod.UnrolledDopri8(),
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-14),
        max_steps=16384,
        adjoint=diffrax.RecursiveCheckpointAdjoint(),
    )
    options.update(kw)
    return jax.jit(lambda rod, save: _ode.continuous_fundamental(rod, omega, save, **options))(
        scene.rod, save
    )


def test_unrolled_dopri8_solves_a_closed_form_ode():
    # y' = -t y, y(0) = 1: y = exp(-t^2 / 2); at rtol 1e-12 the 8th-order method is that close
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: -t * y),
        jaxrod.UnrolledDopri8(),
        0.0,
        3.0,
        None,
        jnp.array([1.0, 2.0]),
        saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, 3.0, 7)),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-14),
    )
    t = np.linspace(0.0, 3.0, 7)
    exact = np.exp(-(t**2) / 2)[:, None] * np.array([1.0, 2.0])
    assert np.max(np.abs(np.asarray(sol.ys) - exact)) < 1e-10


def test_unrolled_dopri8_is_diffrax_dopri8s_method(scene):
    save = jnp.linspace(0.0, float(scene.rod.length), 97)
    phi_u, ok_u, steps_u = _fundamental(scene, save)
    phi_d, ok_d, steps_d = _fundamental(scene, save, solver=diffrax.Dopri8())
    tight = diffrax.PIDController(rtol=1e-15, atol=1e-17)
    phi_r, ok_r, _ = _fundamental(scene, save, solver=diffrax.Dopri8(), stepsize_controller=tight)
    assert bool(ok_u) and bool(ok_d) and bool(ok_r)
    # the same method and step-size control: rounding in the stage sums can flip a decision
    # taken at the controller's threshold, nothing more
    assert abs(int(steps_u) - int(steps_d)) <= max(2, int(steps_d) // 50)
    # each column of Phi is a solution: its size along the rod is the scale of its error
    scale = np.max(np.abs(np.asarray(phi_r)), axis=(0, 2), keepdims=True)
    err_u = np.max(np.abs(np.asarray(phi_u - phi_r)) / scale)
    err_d = np.max(np.abs(np.asarray(phi_d - phi_r)) / scale)
    # the same global error as diffrax's Dopri8 at the same tolerance (rtol 1e-13, ~10^2 steps)
    assert err_d < 1e-9
    assert err_u < 4 * max(err_d, 1e-13)


def test_the_kept_interpolant_gives_the_point_by_point_values(scene):
    L = float(scene.rod.length)
    save = jnp.asarray(np.random.default_rng(0).uniform(0.0, L, 300))  # any order
    phi_p, ok_p, steps_p = _fundamental(scene, save, dense_steps=None)
    phi_d, ok_d, steps_d = _fundamental(scene, save, dense_steps=512)
    assert bool(ok_p) and bool(ok_d) and int(steps_p) == int(steps_d)
    scale = np.max(np.abs(np.asarray(phi_p)), axis=(0, 2), keepdims=True)
    assert np.max(np.abs(np.asarray(phi_d - phi_p)) / scale) < rounding(steps_p)


@pytest.mark.parametrize(
    "solver",
    [jaxrod.UnrolledDopri8(), diffrax.Tsit5()],  # two kinds of local interpolation
    ids=["dopri8", "tsit5"],
)
@pytest.mark.parametrize("dense", [512, None], ids=["interpolant", "point-by-point"])
def test_rows_of_the_fundamental_matrix_are_its_rows(scene, solver, dense):
    # only some rows evaluated (each entry of a local interpolation is its own polynomial):
    # the same entries as the whole matrix, and Phi(L) whole beside them
    L = float(scene.rod.length)
    save = jnp.asarray(np.random.default_rng(1).uniform(0.0, L, 200))
    save = jnp.concatenate([save, jnp.asarray([0.0, L])])  # both ends too
    kw = dict(solver=solver, dense_steps=dense)
    if isinstance(solver, diffrax.Tsit5):  # 5th order: a looser tolerance, to keep steps few
        kw["stepsize_controller"] = diffrax.PIDController(rtol=1e-8, atol=1e-10)
    phi, ok, steps = _fundamental(scene, save, **kw)
    part, end, ok_r, steps_r = _fundamental(scene, save, rows=(2, 4), **kw)
    assert bool(ok) and bool(ok_r) and int(steps) == int(steps_r)
    assert part.shape == phi.shape[:-2] + (2, 4) and end.shape == phi.shape[1:]
    scale = np.max(np.abs(np.asarray(phi)), axis=(0, 2), keepdims=True)
    assert np.max(np.abs(np.asarray(part - phi[:, :, 2:4])) / scale) < rounding(steps)
    whole, _, steps_w = _fundamental(scene, jnp.asarray([L]), **kw)
    assert np.max(np.abs(np.asarray(end - whole[0])) / scale[0]) < rounding(steps_w)


def test_rows_outside_a_failed_solve_are_nan(scene):
    # a budget that stops the solve short of L: beyond its last step there is no interpolant
    L = float(scene.rod.length)
    save = jnp.asarray([0.0, 0.5 * L, L])
    part, end, ok, steps = _fundamental(scene, save, rows=(2, 3), dense_steps=5)
    assert not bool(ok) and int(steps) == 5
    assert np.all(np.isfinite(np.asarray(part[0]))) and np.all(np.isnan(np.asarray(part[-1])))
    assert np.all(np.isnan(np.asarray(end)))


def test_an_exhausted_interpolant_budget_falls_back_or_is_reported(scene):
    # 20 steps cannot reach L (the scene needs about 150): a concrete run repeats the solve
    # point by point with the full budget; a traced one cannot, and says the solve failed
    small = jaxrod.simulate(scene, jaxrod.Continuous(dense_steps=20))
    full = jaxrod.simulate(scene, jaxrod.Continuous(dense_steps=None))
    assert bool(small.validity.ok)
    assert int(small.validity.ode_steps) == int(full.validity.ode_steps) > 20
    np.testing.assert_array_equal(np.asarray(small.r), np.asarray(full.r))

    s = np.linspace(0.0, float(scene.rod.length), 41)
    t = np.linspace(0.0, 1.0, 5)

    def run(scene, scheme):
        return jaxrod.simulate(scene, scheme, s=s, t=t, throw=False).validity

    bad = jax.jit(run, static_argnums=1)(scene, jaxrod.Continuous(dense_steps=20))
    assert not bool(bad.ode_ok) and not bool(bad.ok)
    assert "ODE" in bad.report() and "FAILED" in bad.report()
    with pytest.raises(jaxrod.SimulationError):
        jaxrod.simulate(scene, jaxrod.Continuous(dense_steps=20, max_steps=20))


def test_the_default_interpolant_follows_the_run(scene):
    auto = jaxrod.Continuous()
    assert auto.dense_budget(concrete=True) == 4096
    assert auto.dense_budget(concrete=False) is None  # a traced run has no fallback
    assert jaxrod.Continuous(max_steps=1000).dense_budget(concrete=True) == 1000
    assert jaxrod.Continuous(dense_steps=64).dense_budget(concrete=False) == 64
    assert auto.for_concrete_run().dense_steps == 4096
    assert jaxrod.Continuous(dense_steps=None).for_concrete_run().dense_steps is None


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "dense"])
def test_bad_dense_steps_is_named(bad):
    with pytest.raises(ValueError, match="dense_steps"):
        jaxrod.Continuous(dense_steps=bad)


def test_simulate_under_jit_with_the_default_points_and_frames(scene):
    # the default t is built from the settings (static) and must not become a traced array the
    # run then tries to read on the host
    fixed = jaxrod.Continuous().with_quadrature(panels=1)
    traced = jax.jit(lambda sc: jaxrod.simulate(sc, fixed, throw=False).r)(scene)
    concrete = jaxrod.simulate(scene, fixed).r
    assert traced.shape == concrete.shape == (scene.settings.frames, scene.settings.points + 1, 2)
    # the same rule; point-by-point saving (traced) against the interpolant: rounding
    L = float(scene.rod.length)
    assert float(jnp.max(jnp.abs(traced - concrete))) < 1e3 * EPS * L


FLOAT32 = """
import warnings
warnings.simplefilter("error", UserWarning)  # e.g. a float64 constant truncated to float32
import jax, jaxrod
assert not jax.config.jax_enable_x64
scene = jaxrod.load_scene("appendix", points=60, frames=24)
for name in ("continuous", "prefix"):
    res = jaxrod.simulate(scene, name)
    assert res.r.dtype == "float32" and bool(res.validity.ok), (name, res.validity.report())
print("ok")
"""


def test_float32_runs_both_schemes_without_dtype_warnings():
    # float64 is the default at the application edge; float32 must still run (no x64 here)
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    proc = subprocess.run(
        [sys.executable, "-c", FLOAT32], capture_output=True, text=True, env=env, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().endswith("ok")
