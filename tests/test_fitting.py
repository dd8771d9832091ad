"""Fitting (issue 4): synthetic recovery, identifiability, gradients, compile-once, resume, CLI.

Tolerances come from the noise through the Gauss–Newton standard errors (a recovered value must lie
within 4 standard errors of the truth, and those errors must be small for the test to mean
anything), or from the finite-difference truncation error; none from printed output.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import json
import math
import pathlib
import shutil
import tempfile

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import tomllib

import fitting
import jaxrod
from fitting import synthetic_target
from fitting.demo import DEMO_LENGTH as L
from fitting.demo import DEMO_LOG_RADIUS, demo_scene, demo_target
from fitting.demo import DEMO_NOISE as NOISE  # per coordinate
from fitting.demo import DEMO_PERIOD as PERIOD

W0 = 2 * math.pi / PERIOD
E0 = float(demo_scene().rod.youngs_modulus)  # the fit's default-rod E
TRUE_LOG_R = np.asarray(DEMO_LOG_RADIUS)


def truth_scene(youngs=E0, radius=None, b_prime="auto") -> jaxrod.Scene:
    """A tapered rod in the regime where R(s) matters (sperm number 2.5-5), one mode."""
    return demo_scene(youngs=youngs, radius=radius, b_prime=b_prime)


S = np.linspace(0.0, L, 21)
T = np.linspace(0.0, PERIOD, 12, endpoint=False)
CONFIG = fitting.FitConfig(
    fit=("radius", "gamma", "delta"),
    knots=3,
    scheme="continuous",
    starts=1,
    method="varpro",  # its three phases (the default, lm: test_lm_method_*)
    adam_steps=15,
    lbfgs_steps=40,
    polish_steps=10,
)
CLI_FLAGS = [
    "--fit",
    "radius,gamma,delta",
    "--knots",
    "3",
    "--scheme",
    "continuous",
    "--starts",
    "1",
    "--method",
    "varpro",
    "--adam-steps",
    "15",
    "--lbfgs-steps",
    "40",
    "--polish-steps",
    "10",
    "--no-progress",
]


@functools.cache
def shared_centerline_fit():
    """The synthetic centre-line fit and its outputs, computed once per test process
    (`tests/test_browser.py` opens its report.html)."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix="jaxrod-test-fit-"))
    atexit.register(shutil.rmtree, folder, True)
    path = folder / "target.npz"
    np.savez(path, **demo_target(seed=3))  # = synthetic_target(truth_scene(), S, T, noise=NOISE)
    res = fitting.fit(path, CONFIG, progress=False)
    out = folder / "out"
    report = fitting.write_outputs(res, str(out))
    truth = fitting.params_from_scene(res.problem, truth_scene())
    return {"res": res, "report": report, "out": out, "path": path, "truth": truth}


@pytest.fixture(scope="module")
def centerline_fit():
    return shared_centerline_fit()


def _z_scores(analysis, fitted, truth):
    keys = sorted(fitted)
    x = np.concatenate([np.ravel(np.asarray(fitted[k])) for k in keys])
    xt = np.concatenate([np.ravel(np.asarray(truth[k])) for k in keys])
    se = np.array(analysis["se"], dtype=float)
    return (x - xt) / se, se


def test_nondimensionalisation_is_exact():
    """The fit works in L = 1, period 2 pi: the map back is exact, here for the prefix scheme, the
    appendix amplitude, a density profile, a given stiffness and a fitted stiffness factor, checked
    against `jaxrod.simulate` in data units. (The continuous scheme with the equation amplitude is
    checked by the CLI round trip: fit.toml simulated in data units against the fitted model.)"""
    density = jaxrod.Exponential(1.3, -0.2)
    for scheme, amplitude, stiffness in [
        ("prefix", "appendix", jaxrod.Exponential(E0 * 0.02, -1.1))
    ]:
        base = truth_scene()
        rod = jaxrod.Rod(L, base.rod.radius, density, E0, stiffness=stiffness)
        # the appendix reads theta = -(P^2 rho/m^2) b'': a factor (P^2 rho)^2 ~ W0^4 larger
        f = 1.0 if amplitude == "equation" else W0**-4
        mode = base.drive.modes[0]
        drive = jaxrod.Drive(W0, [jaxrod.Mode(1.0, mode.gamma * f, mode.delta * f)])
        base = jaxrod.Scene(
            rod,
            drive,
            base=(0.3, -0.2),
            settings=jaxrod.Settings(scheme=scheme, amplitude=amplitude),
        )
        prob = fitting.Problem(
            base_scene=base,
            s_nd=jnp.asarray(S / L),
            t_nd=jnp.asarray(T * W0),
            data=jnp.zeros((12, 21, 2)),
            weights=jnp.ones((12, 21)) / 252,
            base_nd=jnp.asarray([0.3, -0.2]) / L,
            precond=jnp.ones((1, 4)),
            fixed_gamma=jnp.zeros((1, 4)),
            fixed_delta=jnp.zeros((1, 4)),
            family_fixed=None,
            length=L,
            period=PERIOD,
            P0=1.0,
            modes=(1.0,),
            fit=("gamma", "delta", "stiffness"),
            radius_family="logspline",
            knots=3,
            scheme=scheme,
            amplitude=amplitude,
            on="centerline",
            quad_panels=8,
        )
        params = fitting.params_from_scene(prob, base)
        params["stiffness"] = jnp.asarray(0.3)
        data_scene = prob.scene_data(params)
        want = jaxrod.simulate(data_scene, s=S, t=T, outputs=("r",)).r
        got = prob.predict_nd(params) * L
        # both sides are the core's own solves at rtol 1e-11 and resolved quadrature
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=0, atol=1e-9 * L)


def test_synthetic_recovery_from_centerlines(centerline_fit):
    res, report = centerline_fit["res"], centerline_fit["report"]
    prob, truth = res.problem, centerline_fit["truth"]
    # the least-squares optimum is at least as good as the truth (which is a feasible point)
    truth_loss = float(prob.loss(truth))
    assert res.loss <= truth_loss * (1 + 1e-6)
    analysis = fitting.analyse(prob, res.params)
    z, se = _z_scores(analysis, res.params, truth)
    names = analysis["names"]
    radius = [i for i, n in enumerate(names) if n.startswith("log_radius")]
    # R(s) matters here: every knot is determined to better than 10 % ...
    assert np.all(se[radius] < 0.1), se[radius]
    # ... and recovered within 4 standard errors; so is every gamma/delta
    assert np.all(np.abs(z) < 4.0), dict(zip(names, np.round(z, 2), strict=True))
    # the residual matches the injected noise (n ~ 500 residuals: relative s.d. of sigma-hat ~3 %)
    noise_hat = report["noise_estimate"]["per_coordinate_data_units"]
    assert abs(noise_hat / NOISE - 1) < 0.2
    assert report["identifiability"]["regime"]["regime"] == "R(s) matters"
    assert report["identifiability"]["undetermined_count"] == 0
    assert any("R(s) is determined" in s for s in report["identifiability"]["statements"])


def test_jitted_steps_compile_once(centerline_fit, tmp_path):
    res = centerline_fit["res"]
    phases = {p for st in res.starts for p, _ in st["history"]}
    assert phases == {"adam", "lbfgs", "gauss-newton"}
    # each phase's step traced at most once in the fit (none when an earlier fit in this process
    # compiled it for a problem of the same structure: the programs take the problem as argument)
    assert set(res.traces) == {"adam.step", "lbfgs.step", "gauss-newton.step"}, res.traces
    assert set(res.traces.values()) <= {0, 1}, res.traces
    # more starts reuse the same compiled steps: a second fit with other step counts and starts
    # runs the very same step functions and traces nothing new (the first of the two may trace
    # once more if JAX's caches were cleared since the fixture's fit)
    config = fitting.FitConfig(
        **{**CONFIG.as_dict(), "starts": 3, "adam_steps": 2, "lbfgs_steps": 2, "polish_steps": 1}
    )
    more = fitting.fit(centerline_fit["path"], config, progress=False)
    again = fitting.fit(
        centerline_fit["path"], dataclasses.replace(config, starts=2, seed=5), progress=False
    )
    assert len(more.starts) == 3 and len(again.starts) == 2
    assert len(again.steppers) == len(more.steppers) == len(res.steppers)
    assert all(a.step is b.step for a, b in zip(again.steppers, more.steppers, strict=True))
    assert set(again.traces.values()) == {0}, (more.traces, again.traces)
    # and so does a fit of another target of the same shapes: the programs take the problem as
    # an argument (its numbers are inputs, not constants compiled into the program)
    with np.load(centerline_fit["path"]) as z:
        other = {k: z[k] for k in z.files}
    c = other["centerline"]
    other["centerline"] = c + 1e-4 * np.sin(np.arange(c.size)).reshape(c.shape)
    if "tip" in other:
        other["tip"] = other["centerline"][:, -1].copy()
    path = tmp_path / "other.npz"
    np.savez(path, **other)
    third = fitting.fit(str(path), config, progress=False)
    assert third.loss != again.loss
    assert set(third.traces.values()) == {0}, third.traces


def test_loss_gradient_against_finite_differences(centerline_fit):
    res = centerline_fit["res"]
    prob = res.problem
    h = 1e-5
    # central differences: truncation O(h^2 |f'''|) plus rounding eps |f| / h, both far below the
    # tolerances used here

    # joint loss (method="joint"): all parameters, away from the optimum
    params = {k: v + 0.01 for k, v in res.params.items()}
    x, unravel = jax.flatten_util.ravel_pytree(params)
    value_and_grad = jax.jit(jax.value_and_grad(lambda v: prob.loss(unravel(v))))
    _, grad = value_and_grad(x)
    fd = np.array(
        [
            (value_and_grad(x.at[i].add(h))[0] - value_and_grad(x.at[i].add(-h))[0]) / (2 * h)
            for i in range(x.size)
        ]
    )
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=0, atol=1e-6 * np.abs(grad).max())

    # variable projection (the default): the envelope gradient of min_u loss(p, u), from the very
    # function the fit compiled; its inner solve converges, so this is the projected loss's
    # derivative
    outer, inner = prob.split(res.params, "varpro")
    outer = {k: v + 0.01 for k, v in outer.items()}
    xo, unravel_o = jax.flatten_util.ravel_pytree(outer)

    def projected(v):
        (value, _), g = res.value_and_grad(unravel_o(v), inner)
        return float(value), np.asarray(jax.flatten_util.ravel_pytree(g)[0])

    _, g = projected(xo)
    fd = np.array(
        [
            (projected(xo.at[i].add(h))[0] - projected(xo.at[i].add(-h))[0]) / (2 * h)
            for i in range(xo.size)
        ]
    )
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-5 * np.abs(g).max())


def test_resume_matches_an_uninterrupted_fit(centerline_fit, tmp_path):
    path = centerline_fit["path"]
    config = fitting.FitConfig(
        **{
            **CONFIG.as_dict(),
            "starts": 2,
            "adam_steps": 6,
            "lbfgs_steps": 5,
            "polish_steps": 2,
            "patience": 100,
        }
    )
    ck = tmp_path / "checkpoint.npz"
    # interrupted twice: inside the first start's L-BFGS phase, then inside the second start
    part = fitting.fit(path, config, checkpoint=ck, max_steps=9, checkpoint_every=4, progress=False)
    assert not part.complete and ck.exists()
    part = fitting.fit(path, config, checkpoint=ck, max_steps=8, checkpoint_every=4, progress=False)
    assert not part.complete and len(part.starts) == 1
    with pytest.raises(fitting.FitError):  # a checkpoint of another problem is refused
        fitting.fit(
            path,
            fitting.FitConfig(**{**config.as_dict(), "seed": 5}),
            checkpoint=ck,
            progress=False,
        )
    resumed = fitting.fit(path, config, checkpoint=ck, progress=False)
    whole = fitting.fit(path, config, progress=False)
    assert resumed.complete and resumed.info["resumed_from_step"] == 17
    for k in whole.params:
        np.testing.assert_allclose(
            np.asarray(resumed.params[k]), np.asarray(whole.params[k]), rtol=1e-12, atol=1e-14
        )
    assert [len(s["history"]) for s in resumed.starts] == [len(s["history"]) for s in whole.starts]


def test_nan_steps_are_rejected(centerline_fit):
    """A step whose loss is not finite is rejected (nothing applied); the next proposal shrinks.

    The fit's own compiled Adam step, away from the optimum (so that Adam's first step is lr in
    every coordinate), from a carry whose step scale is 1e6: the proposal moves log R by ~3e4, the
    rod's solutions overflow, and the step must be refused until it is small."""
    res = centerline_fit["res"]
    stepper = res.steppers[0]
    outer, inner = res.problem.split(res.params, res.config.method)
    outer = {k: v + 0.1 for k, v in outer.items()}
    carry = stepper.init(outer, inner)
    carry = eqx.tree_at(lambda c: c.scale, carry, jnp.asarray(1e6, dtype=carry.scale.dtype))
    history = []
    traced = None
    for _ in range(20):
        new = stepper.step(carry)
        traced = eqx.debug.get_num_traces(stepper.program) if traced is None else traced
        history.append((int(new.rejects), float(new.loss)))
        if int(new.rejects) > 0:  # rejected: nothing applied
            assert float(new.loss) == float(carry.loss)
            for k in carry.params:
                np.testing.assert_array_equal(
                    np.asarray(new.params[k]), np.asarray(carry.params[k])
                )
            assert float(new.scale) == 0.25 * float(carry.scale)
        carry = new
        if int(new.rejects) == 0:
            break
    assert history[0][0] == 1, history  # the first, huge step is rejected
    assert history[-1][0] == 0 and np.isfinite(history[-1][1]), history  # a shrunk one is taken
    assert len(history) > 2  # it took several shrinks, each refused without effect
    # the steps after the first trace nothing (the first may, if JAX's caches were cleared since the
    # fit compiled it)
    assert eqx.debug.get_num_traces(stepper.program) == traced


def test_cli_end_to_end_and_round_trip(centerline_fit, tmp_path):
    from fitting import cli

    out = tmp_path / "cli_out"
    code = cli.main([str(centerline_fit["path"]), *CLI_FLAGS, "--out", str(out)])
    assert code == 0
    names = ("fit.toml", "report.json", "report.html", "loss.png", "tip.png", "centerlines.png")
    for name in (*names, "radius.png"):
        assert (out / name).stat().st_size > 0, name
    page = (out / "report.html").read_text()  # one self-contained file (tests/test_browser.py)
    assert "http://" not in page and "https://" not in page and 'class="jr-table jr-params"' in page
    import matplotlib.image

    img = matplotlib.image.imread(out / "radius.png")
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 0.01  # a picture, not blank
    report = json.loads((out / "report.json").read_text())
    assert report["format"] == "jaxrod-fit-report/1"
    for key in ("loss", "rms", "fitted", "identifiability", "optimisation", "validity"):
        assert key in report
    assert report["identifiability"]["singular_values"]
    # `jaxrod simulate fit.toml` (what load_scene + simulate do) reproduces the fitted model
    scene = jaxrod.load_scene(out / "fit.toml")
    sim = jaxrod.simulate(scene)
    data = tomllib.loads((out / "fit.toml").read_text())
    assert data["solve"]["frames"] == len(T) and data["solve"]["points"] == len(S) - 1
    target = fitting.load_target(centerline_fit["path"])
    assert sim.r.shape == target.centerline.shape
    rms = float(np.sqrt(np.mean(np.sum((np.asarray(sim.r) - target.centerline) ** 2, -1))))
    assert abs(rms - report["rms"]["all_points_data_units"]) < 1e-9 * L
    assert report["fit_toml"]["round_trip_max_error_data_units"] < 1e-9 * L
    # the input is never overwritten, and a bad target is a named error with exit status 2
    assert cli.main([str(centerline_fit["path"]), "--out", str(centerline_fit["path"])]) == 2
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=np.array([0.0, 1.0, 0.5]), tip=np.zeros((3, 2)))
    assert cli.main([str(bad), "--no-progress"]) == 2


@pytest.mark.xdist_group("test_fitting_tip")  # its own fit: a worker of its own may take it
def test_tip_only_recovery_where_identifiable(tmp_path):
    """From the tip path alone, gamma/delta are not identifiable (4 per cos/sin, 2 numbers per
    frequency in the linearised tip); with them known, an exponential R(s) is. Also: any optax
    GradientTransformation is accepted (here plain Adam, then L-BFGS, no polish)."""
    true_radius = jaxrod.Exponential(0.5, -0.35)
    truth = truth_scene(radius=true_radius)
    data = synthetic_target(
        truth, S, T, noise=4 * NOISE, seed=4, period=PERIOD, centerline=False, scheme="prefix"
    )
    base = truth_scene(radius=jaxrod.Exponential(0.4, -0.1))  # the start: another taper
    config = fitting.FitConfig(
        fit=("radius", "angle"),
        radius_family="exponential",
        on="tip",
        scheme="prefix",
        starts=1,
        method="varpro",
        polish_steps=0,
    )
    res = fitting.fit(
        fitting.validate_target(data),
        config,
        base_scene=base,
        optimizers=(optax.adam(0.02), optax.lbfgs()),
        phase_steps=(20, 40),
        progress=False,
    )
    truth_p = fitting.params_from_scene(res.problem, truth)
    truth_p["angle"] = jnp.asarray(0.0)
    assert res.loss <= float(res.problem.loss(truth_p)) * (1 + 1e-6)
    analysis = fitting.analyse(res.problem, res.params)
    z, se = _z_scores(analysis, res.params, truth_p)
    assert np.all(se < 0.05) and np.all(np.abs(z) < 4.0), (z, se)


@pytest.mark.xdist_group("test_fitting_stiff")  # its own fit
def test_very_stiff_rod_is_flagged(tmp_path):
    """At high stiffness R(s) barely matters (seed NOTES item 5): its scale cannot be determined,
    and the report must say so rather than invent a value."""
    stiff = truth_scene(youngs=E0 * 1e8)
    data = synthetic_target(stiff, S, T, noise=NOISE, seed=5, period=PERIOD)
    target = fitting.validate_target(data)
    config = fitting.FitConfig(fit=("radius", "gamma", "delta"), knots=3, scheme="continuous")
    prob, params0, _ = fitting.build_problem(target, config, base_scene=stiff)
    truth = fitting.params_from_scene(prob, stiff)
    analysis = fitting.analyse(prob, truth)
    assert analysis["regime"]["regime"] == "very stiff"
    assert analysis["regime"]["modes"][0]["sperm_number_max"] < 1
    res = fitting.FitResult(
        problem=prob,
        params=truth,
        loss=float(prob.loss(truth)),
        rms=0.0,
        starts=[],
        info={},
        seconds=0.0,
        complete=True,
        target=target,
        config=config,
        traces={},
    )
    # the statements as the report writes them (report.json and fit.toml)
    report = fitting.write_outputs(res, str(tmp_path / "out"), pictures=False)
    text = " ".join(report["identifiability"]["statements"])
    assert "very stiff" in text and "radius scale" in text and "not determined" in text
    # why: multiplying R by e everywhere moves the rod by far less than the noise (RMS, units of L)
    names = analysis["names"]
    shift = np.array([1.0 if n.startswith("log_radius") else 0.0 for n in names])
    assert np.linalg.norm(analysis["J"] @ shift) < 0.1 * NOISE / L


# --------------------------------------------------------------------------------------------------
# Resume, proven (issue 13): interrupted anywhere, the resumed fit is the uninterrupted one
# --------------------------------------------------------------------------------------------------


class _InterruptingBar:
    """A stand-in for the fit's tqdm bar that raises KeyboardInterrupt (as Ctrl-C would) at its
    `at`-th `update`. The bar is updated in the middle of a step's bookkeeping (after the step and
    its history, before the early-stopping counters), the worst moment to be interrupted."""

    calls = 0
    at = None

    def __init__(self, *args, **kwargs):
        pass

    def update(self, n=1):
        type(self).calls += 1
        if type(self).calls == type(self).at:
            raise KeyboardInterrupt

    def set_postfix(self, **kwargs):
        pass

    def close(self):
        pass


def _same_fit(a, b):
    """Bit for bit: parameters, loss and every step's loss of every start."""
    assert a.complete and b.complete
    for k in b.params:
        np.testing.assert_array_equal(np.asarray(a.params[k]), np.asarray(b.params[k]), err_msg=k)
    assert a.loss == b.loss
    assert [s["history"] for s in a.starts] == [s["history"] for s in b.starts]


def test_interrupted_anywhere_resumes_to_the_uninterrupted_fit(
    centerline_fit, tmp_path, monkeypatch
):
    path = centerline_fit["path"]
    # early stopping that matters (patience 2, rtol 5%: L-BFGS stops after 3-4 steps): a checkpoint
    # whose counters were saved half-updated would stop a phase at another step, another result
    config = fitting.FitConfig(
        **{
            **CONFIG.as_dict(),
            "starts": 2,
            "adam_steps": 6,
            "lbfgs_steps": 6,
            "polish_steps": 3,
            "patience": 2,
            "rtol": 0.05,
        }
    )
    whole = fitting.fit(path, config, progress=False)
    first = len(whole.starts[0]["history"])
    steps = first + len(whole.starts[1]["history"])
    assert first < 15 and steps >= 20  # a phase stopped early, and both starts ran
    # the bar's update 1 is its start, update k + 1 comes with step k (and one more when a phase
    # stops early): interrupted in Adam, at each L-BFGS step up to and at its early stop, in the
    # polish, in start 2, at the very end, and twice in one run (at 4, then 6 more)
    plans = [[3], [8], [9], [10], [11], [12], [first + 1], [first + 4], [steps], [4, 6]]
    for plan in plans:
        ck = tmp_path / f"checkpoint-{'-'.join(map(str, plan))}.npz"
        for at in plan:
            monkeypatch.setattr(fitting._fit, "tqdm", _InterruptingBar)
            monkeypatch.setattr(_InterruptingBar, "calls", 0)
            monkeypatch.setattr(_InterruptingBar, "at", at)
            with pytest.raises(KeyboardInterrupt):
                fitting.fit(path, config, checkpoint=ck, progress=False)
            monkeypatch.undo()
            assert ck.exists(), plan
        resumed = fitting.fit(path, config, checkpoint=ck, progress=False)
        assert resumed.info["resumed_from_step"] > 0, plan
        _same_fit(resumed, whole)


def test_cli_resumes_says_so_and_refuses_another_fit_without_force(centerline_fit, tmp_path):
    from fitting import cli
    from jaxrod.io import file_mode

    out = tmp_path / "out"
    argv = [str(centerline_fit["path"]), *CLI_FLAGS, "--out", str(out)]
    assert cli.main([*argv, "--max-steps", "7"]) == 4
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert cli.main(argv) == 0
    assert "resuming from checkpoint: start 1, step 7 " in text.getvalue()
    # every file the fit writes has the mode the umask gives (not mkstemp's 0600)
    for name in ("fit.toml", "report.json", "checkpoint.npz", "loss.png", "radius.png"):
        assert (out / name).stat().st_mode & 0o777 == file_mode(), name
    report = (out / "report.json").read_bytes()
    # another fit (another seed) into the same folder: refused, nothing touched
    assert cli.main([*argv, "--seed", "1", "--max-steps", "2"]) == 2
    assert (out / "report.json").read_bytes() == report
    # with --force it replaces the earlier result: the old outputs go at once
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert cli.main([*argv, "--seed", "1", "--max-steps", "2", "--force"]) == 4
    assert "replacing the earlier result" in text.getvalue()
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.npz"]


@pytest.mark.slow  # a fit: two compiled Levenberg–Marquardt programs (conftest.py's SLOW tier)
def test_lm_method_reaches_the_least_squares_optimum(tmp_path):
    """`method="lm"` (Levenberg–Marquardt on every parameter, no Adam/L-BFGS) from the same
    data-driven start: at least as good as the truth, a feasible point (so no worse than the
    least-squares optimum can be), recovering every parameter within 4 standard errors (their
    asymptotic covariance, `fitting.analyse`; Seber & Wild, *Nonlinear Regression*, 1989, §2.1),
    in few steps, and its step compiled once across two starts."""
    path = tmp_path / "target.npz"
    np.savez(path, **demo_target(seed=3))  # the target of `shared_centerline_fit`
    config = dataclasses.replace(CONFIG, method="lm", starts=2)
    res = fitting.fit(path, config, progress=False)
    prob = res.problem
    truth = fitting.params_from_scene(prob, truth_scene())
    assert res.loss <= float(prob.loss(truth)) * (1 + 1e-6)
    analysis = fitting.analyse(prob, res.params)
    z, _ = _z_scores(analysis, res.params, truth)
    assert np.all(np.abs(z) < 4.0), dict(zip(analysis["names"], np.round(z, 2), strict=True))
    phases = {ph for st in res.starts for ph, _ in st["history"]}
    assert phases == {"lm"}  # no optax phase ran
    # quadratic convergence near the optimum: far fewer steps than its budget (100 a start)
    assert all(len(st["history"]) < 60 for st in res.starts), [
        len(st["history"]) for st in res.starts
    ]
    assert set(res.traces) == {"lm.step"} and res.traces["lm.step"] <= 1, res.traces
    with pytest.raises(ValueError, match="do not apply to method='lm'"):
        fitting.fit(path, config, phase_steps=(3,), progress=False)


def test_lm_method_is_an_option():
    assert fitting.FitConfig(method="lm").lm_steps == 100
    with pytest.raises(fitting.FitConfigError, match="`method` must be one of"):
        fitting.FitConfig(method="gauss")
    with pytest.raises(fitting.FitConfigError, match="`lm_steps`"):
        fitting.FitConfig(lm_steps=-1)
