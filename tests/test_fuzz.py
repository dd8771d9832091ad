"""Hostile input (issue 13): the table's rows as regression tests, and hypothesis properties over
scene TOML values, expressions, target arrays and command-line options.

Every case asserts what a user is promised: exit 0 with a valid result, or exit 2 (bad input) / 3
(invalid result) with a message that names the problem (the option, or the file and the key);
never a Python traceback, never the last-resort exit 1; no file changed outside the requested
outputs (no temporary file left behind either); the inputs byte-identical afterwards.

The command line runs in-process (fast: JAX compiles each scene structure once per session), on a
tiny scene (9 points x 4 frames). Hypothesis is derandomised for CI;
`JAXROD_FUZZ_EXAMPLES=N` searches N fresh random examples per property instead.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import stat
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import EXPRESSIONS

import jaxrod_cli
from fitting import cli as fit_cli
from jaxrod.io import read_npz

_SEARCH = int(os.environ.get("JAXROD_FUZZ_EXAMPLES", "0"))


def fuzz(n: int):
    return settings(
        max_examples=_SEARCH or n,
        deadline=None,
        derandomize=not _SEARCH,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )


TINY = """\
[rod]
length = 1.5
radius = 0.3
density = 1.0
youngs_modulus = 50.0
[drive]
P = 2.0
modes = [{ m = 1, gamma = [0, 0, 0.3, -0.2], delta = [0, 0, 0.1, 0.2] }]
[solve]
scheme = "continuous"
points = 8
frames = 4
t_end = 1.0
"""


# --------------------------------------------------------------------------------------------------
# Running the command lines, and watching the files
# --------------------------------------------------------------------------------------------------


def run(*args, main=jaxrod_cli.main):
    """The command line in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def run_fit(*args):
    return run(*args, main=fit_cli.main)


def tree(folder: Path) -> dict:
    """Every file under `folder` (hidden ones too): relative path -> SHA-256 of its bytes."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.is_symlink():
            out[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def assert_only_changed(before: dict, after: dict, allowed=()):
    """Files outside `allowed` are byte-identical and none appeared or vanished."""
    allowed = set(allowed)
    changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
    assert changed <= allowed, sorted(changed - allowed)
    assert not [k for k in after if ".part" in k], after  # no temporary file left behind


def assert_clean_failure(code, err, *, codes=(2,)):
    assert code in codes, (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    # one line "jaxrod[ fit|simulate]: error: ..." (argparse prints its usage above it)
    assert any(line.startswith("jaxrod") and "error:" in line for line in err.splitlines()), err


def assert_names(err: str, *names: str):
    for name in names:
        assert name in err, (name, err)


@pytest.fixture()
def scene(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(TINY)
    return path


# --------------------------------------------------------------------------------------------------
# Table row 1: an output that is an input
# --------------------------------------------------------------------------------------------------


def _aliases(tmp_path: Path, scene: Path) -> dict:
    (tmp_path / "a").mkdir()
    os.symlink(scene, tmp_path / "link.npz")
    os.link(scene, tmp_path / "hard.npz")
    return {
        "same": str(scene),
        "dotdot": str(tmp_path / "a" / ".." / "scene.toml"),
        "relative-dot": os.path.relpath(scene),
        "symlink": str(tmp_path / "link.npz"),
        "hardlink": str(tmp_path / "hard.npz"),
    }


@pytest.mark.parametrize("alias", ["same", "dotdot", "relative-dot", "symlink", "hardlink"])
@pytest.mark.parametrize("option", ["--out", "--gif", "--mp4", "--png"])
def test_row1_an_output_that_is_the_scene_is_refused(tmp_path, scene, alias, option):
    target = _aliases(tmp_path, scene)[alias]
    before = tree(tmp_path)
    with mock.patch("jaxrod.pipeline.run_scene", side_effect=AssertionError("work started")):
        code, _, err = run("simulate", scene, option, target)
    assert_clean_failure(code, err)
    assert_names(err, f"`{option}`", target, "is the same file as the scene")
    assert_only_changed(before, tree(tmp_path))


def test_row1_the_comparison_scene_and_the_other_outputs_count_too(tmp_path, scene):
    other = tmp_path / "other.toml"
    other.write_text(TINY)
    before = tree(tmp_path)
    code, _, err = run("simulate", scene, "--compare", other, "--out", other)
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "the comparison scene (`--compare`)")
    code, _, err = run("simulate", scene, "--gif", tmp_path / "a.gif", "--png", tmp_path / "a.gif")
    assert_clean_failure(code, err)
    assert_names(err, "`--png`", "the output of `--gif`")
    assert_only_changed(before, tree(tmp_path))


def test_row1_a_preset_is_an_input_too(tmp_path, monkeypatch):
    import jaxrod.io._scene_files as scene_files

    presets = tmp_path / "presets"
    presets.mkdir()
    (presets / "tiny.toml").write_text(TINY)
    monkeypatch.setattr(scene_files, "PRESET_DIR", presets)
    before = tree(tmp_path)
    code, _, err = run("simulate", "tiny", "--out", presets / "tiny.toml")
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "is the same file as the scene")
    assert_only_changed(before, tree(tmp_path))


def test_fit_outputs_never_replace_the_target_or_the_base_scene(tmp_path, scene):
    target = tmp_path / "target.npz"
    np.savez(target, t=np.linspace(0, 1, 5), tip=np.zeros((5, 2)))
    os.symlink(target, tmp_path / "fit.toml")  # DIR = tmp_path: DIR/fit.toml is the target
    before = tree(tmp_path)
    for args, names in [
        ([target, "--out", target], ["`--out`", "is the target"]),
        ([target, "--out", tmp_path], ["`--out`", "fit.toml", "is the same file as the target"]),
        ([target, "--out", tmp_path / "x" / "y"], ["`--out`", "does not exist"]),
        ([target, "--out", "/proc/fit"], ["`--out`", "cannot write in /proc"]),
    ]:
        code, _, err = run_fit(*args)
        assert_clean_failure(code, err)
        assert_names(err, *names)
    scene_dir = tmp_path / "base"
    scene_dir.mkdir()
    os.link(scene, scene_dir / "fit.toml")
    code, _, err = run_fit(target, "--scene", scene, "--out", scene_dir)
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "the base scene (`--scene`)")
    assert_only_changed(before, tree(tmp_path), allowed={"base/fit.toml"})
    assert (scene_dir / "fit.toml").read_text() == TINY


# --------------------------------------------------------------------------------------------------
# Table rows 2 and 3: a folder where a file is expected; an unwritable place
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "where, phrase",
    [
        ("DIR", "is a folder; a file is expected"),
        ("DIR/", "names a folder; a file is expected"),
        ("/proc/x.npz", "cannot write in /proc"),
        ("/sys/x.npz", "cannot write in /sys"),
        ("/dev/null", "is not a regular file"),
        ("missing/x.npz", "does not exist"),
        ("", "is empty"),
        ("x" * 300 + ".npz", "too long"),
    ],
)
def test_rows2_3_unusable_outputs_are_refused_before_any_work(tmp_path, scene, where, phrase):
    (tmp_path / "DIR").mkdir()
    path = where.replace("DIR", str(tmp_path / "DIR")) if where.startswith("DIR") else where
    if where.startswith(("missing", "x")):
        path = str(tmp_path / where)
    before = tree(tmp_path)
    with mock.patch("jaxrod.pipeline.run_scene", side_effect=AssertionError("work started")):
        code, _, err = run("simulate", scene, "--out", path)
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", phrase)
    assert_only_changed(before, tree(tmp_path))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_row3_a_read_only_folder_is_refused(tmp_path, scene):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, _, err = run("simulate", scene, "--out", ro / "x.npz")
    finally:
        ro.chmod(0o755)
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "cannot write in")


# --------------------------------------------------------------------------------------------------
# Table rows 6-9: positivity, sizes in --set, NaN and negative options
# --------------------------------------------------------------------------------------------------


def test_row6_a_radius_dipping_below_zero_between_samples_is_refused(tmp_path, scene):
    bad = tmp_path / "dip.toml"
    dip = '"0.5 - exp(-1e7*(s-1.003)^2)"'
    bad.write_text(
        TINY.replace("radius = 0.3", f"radius = {dip}").replace("points = 8", "points = 40")
    )
    code, _, err = run("simulate", bad)
    assert_clean_failure(code, err)
    # the file, the key, the point and the value, as plain numbers
    assert_names(err, str(bad), "`rod.radius`", "is -0.5 at s = 1.003")
    assert "np.float64" not in err


@pytest.mark.parametrize(
    "args, names",
    [
        (["--set", "solve.points=99999999999999999999999"], ["`solve.points`", "at most"]),
        (["--set", "solve.frames=99999999999999999999999"], ["`solve.frames`", "at most"]),
        (["--points", "99999999999999999999999"], ["`solve.points`", "at most"]),
        (["--set", "drive.P=1" + "0" * 400], ["`drive.P`", "401 digits"]),
        (["--set", "rod.length=1e400"], ["`rod.length`", "finite"]),
        (["--set", "solve.t_end=nan"], ["`solve.t_end`", "finite"]),
        (["--t-end", "inf"], ["`solve.t_end`", "finite"]),
        (["--compare", "constant-radius", "--compare-value", "nan"], ["`compare.value"]),
        (["--set", "rod.radius=1e100"], ["`rod.radius`", "B = E*pi*R^4/4", "is inf"]),
        (["--set", 'rod.radius="1/(s-1)"'], ["`rod.radius`", "at s = 1"]),
        (["--set", 'rod.radius="__import__(1)"'], ["`rod.radius`", "unknown name"]),
    ],
)
def test_row7_values_too_large_or_not_finite_name_the_key(scene, args, names):
    code, _, err = run("simulate", scene, *args)
    assert_clean_failure(code, err)
    assert_names(err, str(scene), *names)


@pytest.mark.parametrize(
    "option, value",
    [
        ("--kappa-limit", "nan"),
        ("--kappa-limit", "inf"),
        ("--kappa-limit", "-5"),
        ("--kappa-limit", "0"),
        ("--distance-until", "-1"),
        ("--distance-until", "nan"),
        ("--distance-until", "inf"),
        ("--fps", "nan"),
        ("--fps", "0"),
        ("--fps", "-13"),
        ("--fps", "1e9"),
        ("--dpi", "0"),
        ("--dpi", "-80"),
        ("--dpi", "80.5"),
        ("--dpi", "100000"),
        ("--stride", "0"),
        ("--stride", "-2"),
        ("--stride", "nan"),
        ("--points", "ten"),
    ],
)
def test_rows8_9_bad_option_values_name_the_option(scene, option, value):
    with mock.patch("jaxrod.pipeline.run_scene", side_effect=AssertionError("work started")):
        code, _, err = run("simulate", scene, option, value)
    assert_clean_failure(code, err)
    assert_names(err, f"argument {option}", repr(value))


@pytest.mark.parametrize(
    "option, value",
    [
        ("--knots", "1"),
        ("--knots", "100000"),
        ("--starts", "0"),
        ("--adam-steps", "-1"),
        ("--lbfgs-steps", "1.5"),
        ("--polish-steps", "nan"),
        ("--inner-steps", "99999999999999999999"),
        ("--lr", "nan"),
        ("--lr", "-0.1"),
        ("--lr", "inf"),
        ("--max-points", "1"),
        ("--seed", "-1"),
        ("--max-steps", "0"),
    ],
)
def test_fit_options_are_validated_before_any_work(tmp_path, option, value):
    target = tmp_path / "target.npz"
    np.savez(target, t=np.linspace(0, 1, 5), tip=np.zeros((5, 2)))
    code, _, err = run_fit(target, option, value)
    assert_clean_failure(code, err)
    assert_names(err, f"argument {option}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["target.npz"]


# --------------------------------------------------------------------------------------------------
# Table row 10: a fit folder holding a different result
# --------------------------------------------------------------------------------------------------


def _target(tmp_path):
    path = tmp_path / "target.npz"
    t = np.linspace(0.0, 1.0, 12)
    np.savez(path, t=t, tip=np.stack([np.cos(t), np.sin(t)], -1), length=1.0, period=1.0)
    return path


def test_row10_a_different_earlier_fit_is_refused_without_force(tmp_path):
    target = _target(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    # an earlier fit of other options: its checkpoint's fingerprint differs
    meta = {"fingerprint": "0" * 64, "state": {"starts": [], "start": 0}, "keys": []}
    np.savez(out / "checkpoint.npz", meta=np.asarray(json.dumps(meta)))
    (out / "fit.toml").write_text("# an earlier result\n")
    (out / "report.json").write_text("{}")
    before = tree(tmp_path)
    with mock.patch("fitting._fit.fit", side_effect=AssertionError("work started")):
        code, _, err = run_fit(target, "--out", out, "--no-progress")
        assert_clean_failure(code, err)
        assert_names(err, "`--out`", str(out), "different fit", "--force")
        # results without a checkpoint cannot be matched: refused too
        (out / "checkpoint.npz").unlink()
        code, _, err = run_fit(target, "--out", out, "--no-progress")
        assert_clean_failure(code, err)
        assert_names(err, "no checkpoint.npz")
        # an unreadable checkpoint likewise
        (out / "checkpoint.npz").write_bytes(b"not an npz")
        code, _, err = run_fit(target, "--out", out, "--no-progress")
        assert_clean_failure(code, err)
        assert_names(err, "cannot be read")
    assert (out / "fit.toml").read_text() == "# an earlier result\n"
    after = tree(tmp_path)
    assert_only_changed(before, after, allowed={"out/checkpoint.npz"})


# --------------------------------------------------------------------------------------------------
# Table row 11: modes; atomic writes
# --------------------------------------------------------------------------------------------------


@pytest.fixture(params=[0o022, 0o027, 0o002])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def test_row11_files_get_the_users_umask(tmp_path, umask):
    from jaxrod.io import atomic_write_text, file_mode
    from jaxrod.render import Frames, render_animation, render_snapshots

    assert file_mode() == 0o666 & ~umask
    atomic_write_text(tmp_path / "a.txt", "x")
    t = np.linspace(0, 1, 3)
    s = np.linspace(0, 1, 4)
    r = np.stack([np.broadcast_to(s, (3, 4)), np.zeros((3, 4))], -1)
    render_snapshots(tmp_path / "a.png", Frames(t, s, r), dpi=20)
    render_animation(tmp_path / "a.gif", Frames(t, s, r), dpi=20, progress=False)
    names = ["a.gif", "a.png", "a.txt"]
    for name in names:
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask, name
    assert sorted(p.name for p in tmp_path.iterdir()) == names  # no temporary file left


def test_atomic_writes_leave_the_old_file_when_interrupted(tmp_path):
    from jaxrod.io import atomic_output

    path = tmp_path / "run.npz"
    path.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt), atomic_output(path) as tmp:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_simulate_writes_npz_and_png_with_the_umask(tmp_path, scene, umask):
    before = tree(tmp_path)
    code, out, err = run(
        "simulate", scene, "--out", tmp_path / "run.npz", "--png", tmp_path / "run.png"
    )
    assert code == 0, err
    for name in ("run.npz", "run.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask
    assert read_npz(tmp_path / "run.npz")["valid"] is True
    assert_only_changed(before, tree(tmp_path), allowed={"run.npz", "run.png"})


# --------------------------------------------------------------------------------------------------
# The last resort
# --------------------------------------------------------------------------------------------------


def test_an_unexpected_error_is_reported_as_a_bug_not_a_traceback(scene, monkeypatch):
    from jaxrod_cli import _simulate

    def boom(args):
        raise RuntimeError("boom")

    monkeypatch.setattr(_simulate, "cmd_simulate", boom)
    code, _, err = run("simulate", scene)
    assert code == 1
    assert_names(err, "internal error: RuntimeError: boom", "bug", "report", "JAXROD_DEBUG=1")
    assert "Traceback" not in err
    monkeypatch.setenv("JAXROD_DEBUG", "1")
    code, _, err = run("simulate", scene)
    assert code == 1 and "Traceback" in err

    def interrupt(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(_simulate, "cmd_simulate", interrupt)
    assert run("simulate", scene)[0] == 130


def test_fit_has_the_last_resort_too(tmp_path, monkeypatch):
    import fitting._target

    def boom(path):
        raise MemoryError("out of memory")

    monkeypatch.setattr(fitting._target, "load_target", boom)
    code, _, err = run_fit(tmp_path / "t.npz")
    assert code == 1 and "internal error: MemoryError" in err and "Traceback" not in err
    assert run("fit", "--help")[0] == 0 and run("simulate")[0] == 2  # argparse's exits returned


# --------------------------------------------------------------------------------------------------
# Hypothesis: scene TOML values
# --------------------------------------------------------------------------------------------------

HOSTILE = st.sampled_from(
    [
        "nan",
        "inf",
        "-inf",
        "-1",
        "0",
        "-0.0",
        "1e308",
        "1e-320",
        "99999999999999999999999",
        "-99999999999999999999999",
        '"text"',
        '""',
        "true",
        "[1, 2]",
        "[]",
        "{ a = 1 }",
        "\"__import__('os')\"",
        '"s^1e9"',
        '"exp(exp(exp(s)))"',
        '"log(0)"',
        '"1/0"',
        '"10e^(-s)"',
        '"s s"',
        '"((((s"',
        '"sqrt(-1)"',
        '"0.5 - exp(-1e7*(s-1.003)^2)"',
    ]
)


def _number(lo, hi):
    return st.floats(lo, hi, allow_nan=False).map(repr)


# (key, TOML table, good values): each example sets some keys to good values, others to hostile
KEYS = {
    "rod.length": _number(0.5, 3.0),
    "rod.radius": st.one_of(_number(0.05, 2.0), st.just('"0.3*exp(-0.5*s)"')),
    "rod.density": st.one_of(_number(0.1, 10.0), st.just('"1 + 0.5*sin(3*s)"')),
    "rod.youngs_modulus": _number(1.0, 1e4),
    "rod.b_prime": st.sampled_from(['"auto"', '"zero"', '"0.1*s"']),
    "drive.P": _number(0.5, 3.0),
    "solve.points": st.sampled_from(["8", "1"]),
    "solve.frames": st.sampled_from(["4", "1"]),
    "solve.t_end": _number(0.0, 2.0),
    "solve.scheme": st.sampled_from(['"continuous"', '"prefix"']),
    "solve.amplitude": st.sampled_from(['"equation"', '"appendix"']),
    "solve.base_angle": _number(-3.0, 3.0),
    "metrics.distance_until": _number(0.0, 1.0),
}


def _scene_text(values: dict) -> str:
    tables: dict[str, dict] = {"rod": {}, "drive": {}, "solve": {}, "metrics": {}}
    base = {
        "rod.length": "1.5",
        "rod.radius": "0.3",
        "rod.density": "1.0",
        "rod.youngs_modulus": "50.0",
        "drive.P": "2.0",
        "solve.scheme": '"continuous"',
        "solve.points": "8",
        "solve.frames": "4",
        "solve.t_end": "1.0",
    }
    for key, value in {**base, **values}.items():
        table, name = key.split(".")
        tables[table][name] = value
    lines = []
    for table, items in tables.items():
        if not items:
            continue
        lines.append(f"[{table}]")
        lines.extend(f"{k} = {v}" for k, v in items.items())
        if table == "drive":
            lines.append("modes = [{ m = 1, gamma = [0, 0, 0.3, -0.2], delta = [0, 0, 0.1, 0.2] }]")
    return "\n".join(lines) + "\n"


@fuzz(150)
@given(
    data=st.dictionaries(
        st.sampled_from(sorted(KEYS)),
        st.one_of(st.just(None), HOSTILE),
        max_size=4,
    ),
    good=st.data(),
)
def test_hostile_scene_values_are_refused_by_name(tmp_path_factory, data, good):
    folder = tmp_path_factory.mktemp("scene")
    values = {k: (good.draw(KEYS[k], label=k) if v is None else v) for k, v in data.items()}
    path = folder / "scene.toml"
    path.write_text(_scene_text(values))
    before = tree(folder)
    code, out, err = run("show", path)
    if code == 0:
        assert "R(s) in [" in out
    else:
        assert_clean_failure(code, err)
        # the file, and the key (a syntax error names no key: it names the TOML problem)
        assert str(path) in err, err
        assert "`" in err or "not valid TOML" in err, err
    assert_only_changed(before, tree(folder))


@fuzz(25)
@given(
    values=st.fixed_dictionaries(
        {k: KEYS[k] for k in ("rod.length", "rod.youngs_modulus", "drive.P")},
        optional={
            "rod.radius": _number(0.05, 2.0),
            "rod.density": _number(0.1, 10.0),
            "solve.base_angle": KEYS["solve.base_angle"],
            "metrics.distance_until": KEYS["metrics.distance_until"],
        },
    )
)
def test_simulating_random_scenes_gives_a_valid_result_or_says_why(tmp_path_factory, values):
    folder = tmp_path_factory.mktemp("sim")
    path = folder / "scene.toml"
    path.write_text(_scene_text(values))
    out_npz = folder / "run.npz"
    before = tree(folder)
    code, out, err = run("simulate", path, "--out", out_npz)
    if code == 0:
        assert read_npz(out_npz)["valid"] is True
        assert_only_changed(before, tree(folder), allowed={"run.npz"})
    else:
        assert_clean_failure(code, err, codes=(2, 3))
        if code == 3:
            assert "the result is invalid" in err and "validity: INVALID" in out
        assert_only_changed(before, tree(folder))


# --------------------------------------------------------------------------------------------------
# Hypothesis: expressions through the scene reader
# --------------------------------------------------------------------------------------------------


@fuzz(150)
@given(text=EXPRESSIONS, key=st.sampled_from(["radius", "density"]))
def test_expression_profiles_are_proved_or_refused_with_the_point(tmp_path_factory, text, key):
    import jax.numpy as jnp

    from jaxrod.io import parse_expression

    folder = tmp_path_factory.mktemp("expr")
    path = folder / "scene.toml"
    path.write_text(_scene_text({f"rod.{key}": json.dumps(text)}))
    before = tree(folder)
    code, out, err = run("show", path)
    assert_only_changed(before, tree(folder))
    if code == 0:  # proved: positive wherever it is evaluated
        s = jnp.linspace(0.0, 1.5, 10_001)
        values = np.asarray(parse_expression(text)(s))
        assert np.all(np.isfinite(values) & (values > 0)), text
        return
    assert_clean_failure(code, err)
    assert str(path) in err and f"`rod.{key}`" in err or "`rod.radius`" in err, err
    assert "np.float64" not in err, err


# --------------------------------------------------------------------------------------------------
# Hypothesis: target arrays
# --------------------------------------------------------------------------------------------------


def _array(shape_choices, values):
    return st.sampled_from(shape_choices).flatmap(
        lambda shape: st.lists(values, min_size=math.prod(shape), max_size=math.prod(shape)).map(
            lambda xs: np.asarray(xs, dtype=float).reshape(shape)
        )
    )


_VALUES = st.one_of(
    st.floats(-2.0, 2.0, allow_nan=False),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, 1e300]),
)
TARGETS = st.fixed_dictionaries(
    {
        "t": st.one_of(
            st.integers(1, 8).map(lambda n: np.linspace(0.0, 1.0, n)),
            _array([(4,), (4, 1), (0,), ()], _VALUES),
        ),
        "tip": _array([(4, 2), (4, 3), (3, 2), (4,), (8,)], _VALUES),
    },
    optional={
        "s": st.one_of(st.just(np.linspace(0.0, 1.0, 5)), _array([(5,), (2,), (5, 1)], _VALUES)),
        "centerline": _array([(4, 5, 2), (4, 5), (3, 5, 2)], _VALUES),
        "length": st.one_of(st.just(np.asarray(1.0)), _array([(), (2,)], _VALUES)),
        "period": _array([()], _VALUES),
        "weights": _array([(4,), (4, 5), (3,)], _VALUES),
        "base": _array([(2,), (3,)], _VALUES),
    },
)


@fuzz(200)
@given(arrays=TARGETS)
def test_hostile_targets_are_accepted_as_valid_or_refused_by_key(tmp_path_factory, arrays):
    from fitting import TargetError, load_target

    folder = tmp_path_factory.mktemp("target")
    path = folder / "target.npz"
    np.savez(path, **arrays)
    data = path.read_bytes()
    try:
        target = load_target(path)
    except TargetError as err:
        msg = str(err)
        assert str(path) in msg and (err.key is None or f"`{err.key}`" in msg), msg
        # the command line says the same, exit status 2, and creates nothing
        code, _, cli_err = run_fit(path, "--no-progress")
        assert_clean_failure(code, cli_err)
        assert msg in cli_err
        assert sorted(p.name for p in folder.iterdir()) == ["target.npz"]
    else:  # what a valid target promises
        assert np.all(np.isfinite(target.t)) and np.all(np.diff(target.t) > 0)
        assert target.tip.shape == (target.t.shape[0], 2) and np.all(np.isfinite(target.tip))
        if target.centerline is not None:
            assert target.centerline.shape == (target.t.shape[0], target.s.shape[0], 2)
            assert np.all(np.isfinite(target.centerline)) and np.all(np.diff(target.s) > 0)
        if target.weights is not None:
            assert np.all(target.weights >= 0)
    assert path.read_bytes() == data


# --------------------------------------------------------------------------------------------------
# Hypothesis: command-line options
# --------------------------------------------------------------------------------------------------

# Values that change what is compiled (a new `--t-end` or `--kappa-limit` recompiles the solve,
# ~5 s each here) are drawn from hostile texts plus one valid value; the others range freely.
_GARBAGE = st.sampled_from(["", " ", "0x10", "ten", "--", "1,5", "1.2.3", "nan", "-0", "+inf"])
HOSTILE_TEXT = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "-1e999", "NaN", "Infinity"]),
    st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False).map(repr),
    st.integers(max_value=-1).map(str),
    _GARBAGE,
)
HUGE_INT = st.integers(2**31, 10**30).map(str)
OPTIONS = {
    "--kappa-limit": st.one_of(HOSTILE_TEXT, st.sampled_from(["0", "20"])),
    "--distance-until": st.one_of(HOSTILE_TEXT, st.floats(0.0, 5.0).map(repr)),
    "--compare-value": st.one_of(
        HOSTILE_TEXT,
        st.sampled_from(["0", "mean", "tip", "base", "1e200", "1e-200"]),
        st.floats(0.05, 2.0).map(repr),
    ),
    "--t-end": st.one_of(HOSTILE_TEXT, st.just("1.0")),
    "--points": st.one_of(HOSTILE_TEXT, HUGE_INT, st.sampled_from(["0", "8", "8.0"])),
    "--frames": st.one_of(HOSTILE_TEXT, HUGE_INT, st.sampled_from(["0", "4", "4.5"])),
    "--fps": st.one_of(
        HOSTILE_TEXT, st.sampled_from(["0", "1e-300", "1e9"]), st.floats(0.01, 1000.0).map(repr)
    ),
    "--dpi": st.one_of(HOSTILE_TEXT, HUGE_INT, st.integers(-5, 40).map(str), st.just("80.5")),
    "--stride": st.one_of(HOSTILE_TEXT, HUGE_INT, st.integers(-3, 10).map(str)),
}
NEEDS_MOVIE = {"--fps", "--dpi", "--stride"}


@fuzz(120)
@given(option=st.sampled_from(sorted(OPTIONS)), data=st.data())
def test_random_option_values_run_or_are_refused_by_name(tmp_path_factory, option, data):
    value = data.draw(OPTIONS[option], label=option)
    folder = tmp_path_factory.mktemp("opt")
    path = folder / "scene.toml"
    path.write_text(TINY)
    args = ["simulate", path, f"{option}={value}", "--out", folder / "run.npz"]
    outputs = {"run.npz"}
    if option in NEEDS_MOVIE:
        args += ["--gif", folder / "run.gif", "--no-progress"]
        outputs.add("run.gif")
    if option == "--compare-value":
        args += ["--compare", "constant-radius"]
    before = tree(folder)
    code, out, err = run(*args)
    if code == 0:
        assert read_npz(folder / "run.npz")["valid"] is True
        assert_only_changed(before, tree(folder), allowed=outputs)
        return
    assert_clean_failure(code, err, codes=(2, 3))
    if code == 2:  # the option itself, or the scene key it sets
        key = {"--t-end": "solve.t_end", "--points": "solve.points", "--frames": "solve.frames"}
        names = (f"argument {option}", f"`{option}`", f"`{key.get(option, 'compare.value')}")
        assert any(name in err for name in names), err
    assert_only_changed(before, tree(folder))


@fuzz(80)
@given(
    option=st.sampled_from(
        [
            "--knots",
            "--starts",
            "--adam-steps",
            "--lbfgs-steps",
            "--polish-steps",
            "--inner-steps",
            "--lr",
            "--max-points",
            "--seed",
            "--max-steps",
            "--modes",
            "--fit",
            "--radius-family",
        ]
    ),
    value=st.one_of(
        HOSTILE_TEXT,
        HUGE_INT,
        st.floats().map(repr),
        st.sampled_from(["2", "1", "0", "radius,E", "1,1", "lognormal", "gaussian", "1,-2"]),
    ),
)
def test_random_fit_options_reach_the_fit_or_are_refused_by_name(tmp_path_factory, option, value):
    """Everything before the optimisation runs for real; the optimisation itself is replaced by
    a stub (it is tested in test_fitting.py), so a valid option shows as the stub's failure."""
    from fitting import FitError

    folder = tmp_path_factory.mktemp("fitopt")
    target = folder / "target.npz"
    t = np.linspace(0.0, 1.0, 12)
    np.savez(target, t=t, tip=np.stack([np.cos(t), np.sin(t)], -1), length=1.0, period=1.0)
    before = tree(folder)
    with mock.patch("fitting._fit.fit", side_effect=FitError("stub: not fitting")):
        code, _, err = run_fit(target, f"{option}={value}", "--no-progress")
    if code == 1:
        assert "stub: not fitting" in err, err
    else:
        assert_clean_failure(code, err)
        name = option.lstrip("-").replace("-", "_")
        assert f"argument {option}" in err or f"`{name}" in err or f"`{option}" in err, err
    # nothing but the (empty) output folder the fit would have written into
    assert_only_changed(before, tree(folder))
