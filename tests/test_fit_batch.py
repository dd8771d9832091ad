"""`jaxrod fit A.npz B.npz ... --out DIR`: a batch of synthetic targets made by `simulate` (the demo
rod with its radius scaled by 0.85 and 1.15) is fitted through one group's compiled programs (one
target after another on CPU, vmapped on accelerators; `test_both_schedules_are_each_target_alone`
compares the two with single fits); each recovers
its own radius (the true log R at the knots within 4 of the fit's standard errors: the noise is
Gaussian, so a correct fit and error estimate fail this with probability ~1e-4 per value); a
malformed target is reported in the summary and the others are fitted; rerunning the same command
skips the finished targets.
"""

import csv
import json
import os

import numpy as np
import pytest

from fitting import demo
from fitting._batch import member_folder
from fitting._synthetic import synthetic_target
from jaxrod_cli import main as cli

SCALES = (0.85, 1.15)


def _rows(out):
    """The summary's rows by target stem (each member's folder is `<stem>-<hash>`)."""
    with open(out / "summary.csv", newline="") as fh:
        rows = {}
        for r in csv.DictReader(fh):
            assert r["stem"] == member_folder(r["path"]), r
            rows[r["stem"].rsplit("-", 1)[0]] = r
        return rows


def test_batch_fit_recovers_each_target_and_reports_a_broken_one(tmp_path, capsys):
    import jaxrod

    s = np.linspace(0.0, demo.DEMO_LENGTH, 15)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 10, endpoint=False)
    truths = {}
    for i, k in enumerate(SCALES):
        logr = np.asarray(demo.DEMO_LOG_RADIUS) + np.log(k)
        scene = demo.demo_scene(radius=jaxrod.LogSpline(logr, demo.DEMO_LENGTH))
        target = synthetic_target(scene, s, t, noise=demo.DEMO_NOISE, seed=i, period=1.5)
        np.savez(tmp_path / f"cell{i}.npz", **target)
        truths[f"cell{i}"] = logr
    np.savez(tmp_path / "broken.npz", t=np.arange(4.0))  # no tip path
    out = tmp_path / "fits"
    args = [
        "fit",
        str(tmp_path / "*.npz"),
        "--out",
        str(out),
        "--fit",
        "radius,gamma,delta",
        "--knots",
        "3",
        "--starts",
        "1",
        "--method",
        "varpro",
        "--adam-steps",
        "0",
        "--lbfgs-steps",
        "30",
        "--polish-steps",
        "15",
        "--no-plots",
        "--no-progress",
    ]
    assert cli(args) == 1  # one target failed
    rows = _rows(out)
    assert set(rows) == {"broken", "cell0", "cell1"}
    assert rows["broken"]["status"] == "failed" and "`tip` is missing" in rows["broken"]["reason"]
    for stem, logr in truths.items():
        row = rows[stem]
        assert row["status"] == "ok", row["reason"]
        assert float(row["rms_fraction_of_L"]) < 3 * demo.DEMO_NOISE / demo.DEMO_LENGTH
        for j, true in enumerate(logr):
            name = f"log_radius[s={demo.DEMO_LENGTH * j / 2:.4g}]"
            got, se = float(row[name]), float(row[f"se({name})"])
            assert abs(got - true) <= 4 * se, (stem, name, got, true, se)
        folder = out / member_folder(tmp_path / f"{stem}.npz")
        assert (folder / "fit.toml").exists()
        report = json.loads((folder / "report.json").read_text())
        assert report["target"]["path"].endswith(f"{stem}.npz")
        # on CPU each target is fitted alone through the group's compiled programs, and its
        # report's timings are its own and add up
        opt = report["optimisation"]
        assert "fitted alone" in json.dumps(report)
        assert sum(opt["timings_s"].values()) == pytest.approx(opt["seconds"], rel=1e-9)
    # the two scalings really differ in the fits (a shared result would pass the above only if
    # the standard errors were huge)
    assert (
        abs(float(rows["cell0"]["log_radius[s=2]"]) - float(rows["cell1"]["log_radius[s=2]"])) > 0.2
    )
    import xarray as xr

    ds = xr.open_zarr(out / "summary.zarr")
    assert list(ds.status.values) == [rows[k]["status"] for k in ("broken", "cell0", "cell1")]
    capsys.readouterr()
    # rerun: the finished targets are not fitted again (their summary rows are kept)
    report = out / member_folder(tmp_path / "cell0.npz") / "report.json"
    mtime = os.path.getmtime(report)
    assert cli(args) == 1
    assert os.path.getmtime(report) == mtime
    again = _rows(out)
    assert again["cell1"]["log_radius[s=0]"] == rows["cell1"]["log_radius[s=0]"]


def test_missing_compiled_code_is_not_recorded_as_the_targets_failure(
    tmp_path, monkeypatch, capsys
):
    # XLA failing to find a compiled function is the cache's fault, not the target's: it must reach
    # the command line's handler (which reruns without the cache when one is in use; the tests run
    # with none, so it is reported), and not be written down as this target's lasting failure,
    # which a rerun would then skip. Any other error setting up a fit is the target's failure.
    import jax

    from fitting import _initial

    scene = demo.demo_scene()
    s = np.linspace(0.0, demo.DEMO_LENGTH, 9)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 6, endpoint=False)
    target = synthetic_target(scene, s, t, noise=0.0, seed=0, period=1.5)
    for name in ("cell", "other"):
        np.savez(tmp_path / f"{name}.npz", **target)
    out = tmp_path / "fits"
    args = ["fit", str(tmp_path / "cell.npz"), str(tmp_path / "other.npz"), "--out", str(out)]
    args += ["--no-plots", "--no-progress"]
    for error, recorded in (
        (
            jax.errors.JaxRuntimeError(
                "INTERNAL: Function wrapped_broadcast not found (type id: 1)"
            ),
            False,
        ),
        (RuntimeError("INTERNAL: something else"), True),
    ):

        def broken(*a, error=error, **k):
            raise error

        monkeypatch.setattr(_initial, "build_problem", broken)
        assert cli(args) == 1
        err = capsys.readouterr().err
        assert ("internal error" in err) is not recorded
        done = out / member_folder(tmp_path / "cell.npz") / "batch.json"
        assert done.exists() is recorded


@pytest.mark.parametrize("method", ["varpro", "lm"])
def test_both_schedules_are_each_target_alone(tmp_path, method):
    """Issue 28, item 4: a batch is as good as fitting each target alone (each member's loss within
    1 % of its single fit's), with either method. Sequentially, the second target compiles no
    program of the optimisation (the group's programs take the problem as an argument), and each
    report's timings are its own; vmapped, the group's. The second single fit compiles no
    optimisation step either (`fitting.fit`'s programs take the problem as an argument too)."""
    import jax

    import fitting
    import jaxrod
    from fitting import _batch

    s = np.linspace(0.0, demo.DEMO_LENGTH, 11)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 8, endpoint=False)
    paths = []
    for i, (k, noise) in enumerate(((0.85, 1.0), (1.15, 3.0))):
        logr = np.asarray(demo.DEMO_LOG_RADIUS) + np.log(k)
        scene = demo.demo_scene(radius=jaxrod.LogSpline(logr, demo.DEMO_LENGTH))
        target = synthetic_target(scene, s, t, noise=noise * demo.DEMO_NOISE, seed=i, period=1.5)
        paths.append(tmp_path / f"t{i}.npz")
        np.savez(paths[-1], **target)
    cfg = fitting.FitConfig(
        fit=("radius", "gamma", "delta"), knots=3, starts=1, adam_steps=5, lbfgs_steps=20,
        polish_steps=5, method=method, lm_steps=10,
    )  # fmt: skip
    singles = [fitting.fit(str(p), cfg, progress=False) for p in paths]
    alone = [r.loss for r in singles]
    assert set(singles[1].traces.values()) == {0}, singles[1].traces
    compiles, counts = [], []
    listener = "/jax/core/compile/backend_compile_duration"
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, duration, **kw: compiles.append(event) if event == listener else None
    )
    run_group = _batch._run_group

    def counted(*args, **kwargs):
        before = len(compiles)
        out = run_group(*args, **kwargs)
        counts.append(len(compiles) - before)
        return out

    _batch._run_group = counted
    try:
        for schedule in ("sequential", "vmap"):
            counts.clear()
            entries = fitting.fit_batch(
                [str(p) for p in paths], tmp_path / schedule, cfg, pictures=False,
                progress=False, schedule=schedule,
            )  # fmt: skip
            for e, want in zip(entries, alone, strict=True):
                assert e.status == "ok", e.reason
                assert e.result.loss == pytest.approx(want, rel=1e-2)
                timings = e.result.info["timings_s"]
                assert sum(timings.values()) == pytest.approx(e.result.seconds, rel=1e-9)
            if schedule == "sequential":
                assert len(counts) == 2 and counts[1] == 0, counts
                assert entries[0].result.seconds != entries[1].result.seconds
            else:
                assert len(counts) == 1
                assert entries[0].result.seconds == entries[1].result.seconds
    finally:
        _batch._run_group = run_group
