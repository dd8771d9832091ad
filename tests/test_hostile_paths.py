"""Hostile output paths (issue 31, item 1): every output flag of every command is checked before
any work against every input (the scene, a `--compare` scene, a file the scene references, a
saved run, the targets), against the command's other outputs, and against folders, devices and
unwritable places; a batch fit's member folders cannot collide, nor take a name the batch uses.

Each case fails on the behaviour the issue reports: `--html`, `--png` and `--gif` were checked
only after the whole computation, and never against the inputs; batch members were named
`<parent>_<stem>` only when two stems clashed; a second batch replaced the first one's summary.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from test_fuzz import (
    TINY,
    assert_clean_failure,
    assert_names,
    assert_only_changed,
    run,
    run_fit,
    tree,
)

NO_WORK = {
    "simulate": "jaxrod.pipeline.run_scene",
    "modes": "jaxrod.natural_frequencies",
    "view": "jaxrod.pipeline.write_saved_html",
    "sweep": "jaxrod.sweep.run_sweep",
}


@pytest.fixture()
def scene(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(TINY)
    return path


@pytest.fixture()
def saved_run(tmp_path, scene):
    """A run file written by `jaxrod simulate --out`."""
    path = tmp_path / "run.npz"
    code, _, err = run("simulate", scene, "--out", path)
    assert code == 0, err
    return path


def _refused(command, *args, names):
    with mock.patch(NO_WORK[command], side_effect=AssertionError("work started")):
        code, _, err = run(command, *args)
    assert_clean_failure(code, err)
    assert_names(err, *names)


def _aliases(tmp_path: Path, path: Path) -> dict:
    (tmp_path / "a").mkdir(exist_ok=True)
    link = tmp_path / f"link-{path.name}"
    os.symlink(path, link)
    return {
        "same": str(path),
        "dotdot": str(tmp_path / "a" / ".." / path.name),
        "symlink": str(link),
    }


@pytest.mark.parametrize("alias", ["same", "dotdot", "symlink"])
@pytest.mark.parametrize("option", ["--html"])  # --out, --png, --gif, --mp4: test_fuzz's row 1
def test_simulate_pictures_never_replace_the_scene(tmp_path, scene, alias, option):
    target = _aliases(tmp_path, scene)[alias]
    before = tree(tmp_path)
    _refused("simulate", scene, option, target, names=[f"`{option}`", "the same file as the scene"])
    assert_only_changed(before, tree(tmp_path))


def test_simulate_html_never_replaces_a_comparison_scene_or_another_output(tmp_path, scene):
    other = tmp_path / "other.toml"
    other.write_text(TINY)
    before = tree(tmp_path)
    _refused(
        "simulate",
        scene,
        "--compare",
        other,
        "--html",
        other,
        names=["`--html`", "the comparison scene (`--compare`)"],
    )
    out = tmp_path / "o.npz"
    _refused(
        "simulate", scene, "--out", out, "--html", out, names=["`--html`", "the output of `--out`"]
    )
    assert_only_changed(before, tree(tmp_path))


def test_a_file_the_scene_references_is_an_input(tmp_path):
    cmp = tmp_path / "cmp.toml"
    cmp.write_text(TINY.replace("radius = 0.3", "radius = 0.31"))
    scene = tmp_path / "scene.toml"
    scene.write_text(TINY + f'[compare]\nrod = "{cmp}"\n')
    before = tree(tmp_path)
    for command, option in (("simulate", "--html"), ("simulate", "--out"), ("modes", "--png")):
        _refused(command, scene, option, cmp, names=[f"`{option}`", "cmp.toml", "references"])
    _refused("sweep", scene, "--axis", "drive.P=1,2", "--out", tmp_path / "s.zarr", "--html", cmp,
             names=["`--html`", "references"])  # fmt: skip
    assert_only_changed(before, tree(tmp_path))


@pytest.mark.parametrize("option", ["--png", "--gif"])
def test_modes_pictures_are_checked_before_the_modes(tmp_path, scene, option):
    before = tree(tmp_path)
    _refused("modes", scene, option, scene, names=[f"`{option}`", "the same file as the scene"])
    _refused("modes", scene, option, "/proc/x.png", names=[f"`{option}`", "cannot write in /proc"])
    _refused("modes", scene, option, tmp_path, names=[f"`{option}`", "is a folder"])
    assert_only_changed(before, tree(tmp_path))


def test_modes_png_and_gif_are_two_outputs(tmp_path, scene):
    out = tmp_path / "m.png"
    _refused("modes", scene, "--png", out, "--gif", out, names=["`--gif`", "the output of `--png`"])


def test_view_html_never_replaces_the_run(tmp_path, saved_run):
    before = tree(tmp_path)
    for target in _aliases(tmp_path, saved_run).values():
        _refused("view", saved_run, "--html", target, names=["`--html`", "the run RUN.npz"])
    assert_only_changed(before, tree(tmp_path))


# A named pipe of the test's own stands for `/dev/null`: the check is the same ("not a regular
# file"), and code without it (run as root, the rename replaced `/dev/null` with a regular file)
# must not be able to damage the machine's device node when the test fails.
@pytest.mark.parametrize(
    "where, phrase",
    [
        ("PIPE", "is not a regular file"),
        ("/proc/x.html", "cannot write in /proc"),
        ("DIR", "is a folder; a file is expected"),
        ("missing/x.html", "does not exist"),
    ],
)
def test_view_html_unusable_places_are_refused_before_reading(tmp_path, saved_run, where, phrase):
    (tmp_path / "DIR").mkdir()
    os.mkfifo(tmp_path / "PIPE")
    path = str(tmp_path / where) if where[0] != "/" else where
    before = tree(tmp_path)
    _refused("view", saved_run, "--html", path, names=["`--html`", phrase])
    assert_only_changed(before, tree(tmp_path))
    assert stat.S_ISFIFO(os.lstat(tmp_path / "PIPE").st_mode)


def test_a_rename_never_replaces_a_device(tmp_path):
    from jaxrod.io import OutputPathError, atomic_write_text

    pipe = tmp_path / "device"
    os.mkfifo(pipe)
    with pytest.raises(OutputPathError, match="not a regular file"):
        atomic_write_text(pipe, "page")
    assert stat.S_ISFIFO(os.lstat(pipe).st_mode)


def test_sweep_outputs_never_replace_the_scene(tmp_path, scene):
    before = tree(tmp_path)
    store = tmp_path / "s.zarr"
    for option in ("--plot", "--html"):
        _refused("sweep", scene, "--axis", "drive.P=1,2", "--out", store, option, scene,
                 names=[f"`{option}`", "the same file as the scene"])  # fmt: skip
    _refused("sweep", scene, "--axis", "drive.P=1,2", "--out", scene,
             names=["`--out`", "the scene"])  # fmt: skip
    assert_only_changed(before, tree(tmp_path))


# --------------------------------------------------------------------------------------------------
# Nothing an earlier command wrote is lost by a later one unless --force says so (issue 31's "Done
# when"): each command writes, runs again with other inputs, and the files' hashes are compared
# --------------------------------------------------------------------------------------------------


def test_simulate_out_keeps_a_run_of_other_inputs(tmp_path, scene, saved_run):
    """`--out` over a run of other inputs replaced it without a word."""
    np.savez(tmp_path / "data.npz", x=np.arange(3.0))  # not a run: the user's own file
    old = tmp_path / "old.npz"  # a run written before runs recorded their inputs
    with np.load(saved_run) as z:
        np.savez(old, **{k: z[k] for k in z.files if k != "inputs_sha256"})
    before = tree(tmp_path)
    for out, other, why in [
        (saved_run, ["--frames", "5"], "a run of other inputs"),
        (saved_run, ["--kappa-limit", "10"], "a run of other inputs"),
        (saved_run, ["--compare", "constant-radius"], "a run of other inputs"),
        (tmp_path / "data.npz", [], "a file that is not a jaxrod run"),
        (old, [], "does not record the inputs"),
    ]:
        _refused(
            "simulate", scene, *other, "--out", out, names=["`--out`", str(out), why, "--force"]
        )
    assert_only_changed(before, tree(tmp_path))
    # the same inputs again: the same run, written again; --force replaces a run of other inputs
    code, _, err = run("simulate", scene, "--out", saved_run)
    assert code == 0, err
    assert_only_changed(before, tree(tmp_path))
    code, _, err = run("simulate", scene, "--frames", "5", "--out", saved_run, "--force")
    assert code == 0, err
    assert "--force" in err
    assert_only_changed(before, tree(tmp_path), allowed={"run.npz"})
    with np.load(saved_run) as z:
        assert z["t"].shape == (5,)


# Pictures and pages: each carries the fingerprint of its inputs (`jaxrod.io.stamped_outputs`);
# a later command replaces it only when its inputs are the same, or with --force. Each row: the
# command (before the output flag), the flag, the file, and the command of other inputs.
EARLIER_OUTPUTS = {
    "simulate --html": (["simulate", "{scene}"], "--html", "a.html", ["--frames", "5"]),
    "simulate --html --fps": (["simulate", "{scene}"], "--html", "a.html", ["--fps", "7"]),
    "simulate --png": (["simulate", "{scene}"], "--png", "a.png", ["--kappa-limit", "10"]),
    "simulate --gif": (
        ["simulate", "{scene}", "--no-progress"],
        "--gif",
        "a.gif",
        ["--set", "drive.P=2.5"],
    ),
    "view --html": (["view", "{run}"], "--html", "v.html", ["{run5}"]),
    "modes --png": (["modes", "{scene}", "--n", "2"], "--png", "m.png", ["--set", "rod.density=2"]),
}


# the modes' first solve compiles (about 20 s on a loaded CPU): slow, as its own module's are
@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, marks=[pytest.mark.slow] if c.startswith("modes") else [])
        for c in EARLIER_OUTPUTS
    ],
)
def test_a_picture_or_page_of_other_inputs_is_kept(tmp_path, scene, case):
    """`--html`, `--png`, `--gif` replaced an earlier output of other inputs without a word."""
    from jaxrod.io import read_stamp

    head, flag, name, other = EARLIER_OUTPUTS[case]
    names = {"scene": scene, "run": tmp_path / "r.npz", "run5": tmp_path / "r5.npz"}
    if head[0] == "view":
        assert run("simulate", scene, "--out", names["run"])[0] == 0
        assert run("simulate", scene, "--frames", "5", "--out", names["run5"])[0] == 0
    head = [str(a).format(**names) for a in head]
    other = [str(a).format(**names) for a in other]
    # "view" takes the run file first: its other inputs are another run file in its place
    others = [head[0], *other, *head[2:]] if head[0] == "view" else [*head, *other]
    out = tmp_path / name
    code, _, err = run(*head, flag, out)
    assert code == 0, err
    mine = read_stamp(out)
    assert mine is not None and len(mine) == 64, mine
    before = tree(tmp_path)
    expected = [f"`{flag}`", str(out), "other inputs", "--force"]
    _refused(others[0], *others[1:], flag, out, names=expected)
    assert_only_changed(before, tree(tmp_path))
    # the same inputs again: allowed (the README's first command, run twice), the same stamp
    code, _, err = run(*head, flag, out)
    assert code == 0, err
    assert read_stamp(out) == mine
    assert_only_changed(before, tree(tmp_path), allowed={name})
    # --force replaces it with the output of the other inputs, which carries their fingerprint
    code, _, err = run(*others, flag, out, "--force")
    assert code == 0, err
    assert_names(err, "replacing", str(out), "--force")
    theirs = read_stamp(out)
    assert theirs not in (None, mine), theirs
    assert_only_changed(before, tree(tmp_path), allowed={name})


def test_a_stamped_picture_is_still_the_same_picture(tmp_path):
    """The fingerprint changes no pixel: a PNG (every chunk's CRC checked by Pillow) and every
    frame of a GIF decode as they did without it; Pillow reads the PNG's text chunk back."""
    import io

    import imageio.v3 as iio
    from PIL import Image

    from jaxrod.io import atomic_write_bytes, output_fingerprint, read_stamp, stamped_outputs

    rng = np.random.default_rng(0)
    frames = [Image.fromarray(rng.integers(0, 255, (6, 5, 3), dtype=np.uint8)) for _ in range(3)]
    png, gif = io.BytesIO(), io.BytesIO()
    frames[0].save(png, format="PNG")
    frames[0].save(gif, format="GIF", save_all=True, append_images=frames[1:], loop=0)
    key = output_fingerprint(test="stamped")
    for name, data in (("a.png", png.getvalue()), ("a.gif", gif.getvalue())):
        plain, stamped = tmp_path / f"plain-{name}", tmp_path / name
        atomic_write_bytes(plain, data)
        with stamped_outputs({str(stamped): key}):
            atomic_write_bytes(stamped, data)
        assert read_stamp(plain) is None and read_stamp(stamped) == key
        assert stamped.read_bytes() != data
        np.testing.assert_array_equal(
            iio.imread(stamped, index=None), iio.imread(plain, index=None)
        )
    with Image.open(tmp_path / "a.png") as im:
        im.load()
        assert im.info["jaxrod-inputs"] == key
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 3


def test_a_file_jaxrod_did_not_write_is_kept(tmp_path, scene):
    """A picture of the user's own, or a video (whose metadata jaxrod cannot read back without
    ffprobe), is refused before any work unless --force."""
    (tmp_path / "mine.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    (tmp_path / "mine.html").write_text("<!DOCTYPE html><html><head></head></html>")
    (tmp_path / "old.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")
    before = tree(tmp_path)
    for flag, name, why in (
        ("--png", "mine.png", "does not record the inputs"),
        ("--html", "mine.html", "does not record the inputs"),
        ("--mp4", "old.mp4", "no ffprobe"),
    ):
        out = tmp_path / name
        _refused("simulate", scene, flag, out, names=[f"`{flag}`", str(out), why, "--force"])
    assert_only_changed(before, tree(tmp_path))
    code, _, err = run("simulate", scene, "--png", tmp_path / "mine.png", "--force")
    assert code == 0, err
    assert_only_changed(before, tree(tmp_path), allowed={"mine.png"})


@pytest.mark.slow  # a sweep compiled (about 18 s on a loaded CPU)
def test_sweep_keeps_a_store_of_other_inputs(tmp_path, scene):
    out, plot = tmp_path / "s.zarr", tmp_path / "s.png"
    base = ["sweep", scene, "--chunk", "2", "--no-progress", "--out", out]
    code, _, err = run(*base, "--axis", "drive.P=1.6,2.4", "--plot", plot)
    assert code == 0, err
    before = tree(tmp_path)
    # its heat maps: refused before the store is even opened; the same sweep redraws them
    code, _, err = run(*base, "--axis", "drive.P=1.6,2.5", "--plot", plot)
    assert_clean_failure(code, err)
    assert_names(err, "`--plot`", str(plot), "other inputs", "--force")
    assert_only_changed(before, tree(tmp_path))
    code, _, err = run(*base, "--axis", "drive.P=1.6,2.4", "--plot", plot)
    assert code == 0, err
    assert_only_changed(before, tree(tmp_path), allowed={"s.png"})
    for other in (["--axis", "drive.P=1.6,2.5"], ["--axis", "drive.P=1.6,2.4", "--frames", "5"]):
        code, _, err = run(*base, *other)  # refused before any cell is computed
        assert_clean_failure(code, err)
        assert_names(err, "`--out`", "another sweep", "--force")
    assert_only_changed(before, tree(tmp_path))


# --------------------------------------------------------------------------------------------------
# Batch fits: member folders, reserved names, a batch's DIR checked as a single fit's
# --------------------------------------------------------------------------------------------------


def _target(path: Path, seed: int = 0):
    from fitting import demo
    from fitting._synthetic import synthetic_target

    path.parent.mkdir(parents=True, exist_ok=True)
    s = np.linspace(0.0, demo.DEMO_LENGTH, 9)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 6, endpoint=False)
    np.savez(path, **synthetic_target(demo.demo_scene(), s, t, noise=1e-3, seed=seed, period=1.5))
    return path


def test_member_folders_are_unique_by_construction(tmp_path):
    from fitting._batch import RESERVED_NAMES, check_batch_out, member_folder

    a, b = tmp_path / "x" / "a" / "t.npz", tmp_path / "y" / "a" / "t.npz"
    reserved = tmp_path / "summary.zarr.npz"
    for p in (a, b, reserved):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")
    names = [member_folder(p) for p in (a, b, reserved)]
    assert len(set(names)) == 3, names
    assert not set(names) & set(RESERVED_NAMES)
    assert member_folder(tmp_path / "x" / ".." / "x" / "a" / "t.npz") == names[0]
    out = check_batch_out(tmp_path / "fits", [str(a), str(b), str(reserved)])
    assert out == os.path.realpath(tmp_path / "fits")


def test_batch_out_is_checked_like_a_single_fits(tmp_path):
    a = _target(tmp_path / "a.npz", 0)
    b = _target(tmp_path / "b.npz", 1)
    before = tree(tmp_path)
    for out, names in [
        (a, ["`--out`", "is the target"]),
        ("/proc/fits", ["`--out`", "cannot write in /proc"]),
        (tmp_path / "missing" / "fits", ["`--out`", "does not exist"]),
    ]:
        code, _, err = run_fit(a, b, "--out", out, "--no-plots", "--no-progress")
        assert_clean_failure(code, err)
        assert_names(err, *names)
    assert_only_changed(before, tree(tmp_path))


def test_a_different_batch_in_the_same_folder_is_refused_without_force(tmp_path):
    a = _target(tmp_path / "a.npz", 0)
    b = _target(tmp_path / "b.npz", 1)
    out = tmp_path / "fits"
    out.mkdir()
    # what an earlier batch (of other targets) left
    (out / "summary.csv").write_text("path,stem,status,reason\nz.npz,z,ok,\n")
    (out / "batch.json").write_text('{"format": "jaxrod-fit-batch/1", "fingerprint": "other"}')
    before = tree(tmp_path)
    with mock.patch("fitting._batch._GroupFns", side_effect=AssertionError("work started")):
        code, _, err = run_fit(a, b, "--out", out, "--no-plots", "--no-progress")
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "a different fit", "--force")
    assert_only_changed(before, tree(tmp_path))
    # a summary without its batch.json is not taken over either
    (out / "batch.json").unlink()
    before = tree(tmp_path)
    with mock.patch("fitting._batch._GroupFns", side_effect=AssertionError("work started")):
        code, _, err = run_fit(a, b, "--out", out, "--no-plots", "--no-progress")
    assert_clean_failure(code, err)
    assert_names(err, "`--out`", "no batch.json", "--force")
    assert_only_changed(before, tree(tmp_path))


def test_force_replaces_only_the_earlier_batchs_own_files(tmp_path, capsys):
    from fitting._batch import _claim

    out = tmp_path / "fits"
    (out / "summary.zarr").mkdir(parents=True)
    (out / ".batch").mkdir()
    (out / "summary.csv").write_text("old")
    (out / "batch.json").write_text('{"fingerprint": "other"}')
    (out / "notes.txt").write_text("mine")  # not the batch's: kept
    (out / "t-0123456789").mkdir()  # an earlier member's folder: kept (its batch.json says whose)
    _claim(str(out), "this", force=True)
    assert sorted(p.name for p in out.iterdir()) == ["batch.json", "notes.txt", "t-0123456789"]
    assert '"fingerprint": "this"' in (out / "batch.json").read_text()
    assert "--force" in capsys.readouterr().out
    _claim(str(out), "this", force=False)  # the same batch again: a resume, not a refusal


# the cheapest fit that writes every output: one parameter, one start, one L-BFGS step
CHEAP_FIT = ["--fit", "stiffness", "--starts", "1", "--method", "varpro", "--adam-steps", "0"]
CHEAP_FIT += ["--lbfgs-steps", "1"]
CHEAP_FIT += ["--polish-steps", "0", "--no-plots", "--no-progress"]


@pytest.fixture(scope="module")
def batch_fit(tmp_path_factory):
    """A batch fit of two targets (`DIR`, targets)."""
    folder = tmp_path_factory.mktemp("batch")
    a, b = _target(folder / "a.npz", 0), _target(folder / "b.npz", 1)
    code, _, err = run_fit(a, b, "--out", folder / "fits", *CHEAP_FIT)
    assert code == 0, err
    return folder / "fits", (a, b)


@pytest.mark.slow  # a fit (about 50 s on a loaded CPU)
def test_a_fit_keeps_a_result_of_other_inputs(tmp_path):
    a, b = _target(tmp_path / "a.npz", 0), _target(tmp_path / "b.npz", 1)
    out = tmp_path / "fit"
    code, _, err = run_fit(a, "--out", out, *CHEAP_FIT)
    assert code == 0, err
    before = tree(tmp_path)
    for other in ([a, *CHEAP_FIT, "--fit", "P"], [b, *CHEAP_FIT]):  # other options, another target
        with mock.patch("fitting._fit.fit", side_effect=AssertionError("work started")):
            code, _, err = run_fit(*other, "--out", out)
        assert_clean_failure(code, err)
        assert_names(err, "`--out`", "a different fit", "--force")
    assert_only_changed(before, tree(tmp_path))


@pytest.mark.slow  # the batch fit (about 1 minute on a loaded CPU), shared with the next test
def test_a_batch_fit_keeps_a_batch_of_other_inputs(batch_fit):
    out, (a, b) = batch_fit
    c = _target(out.parent / "c.npz", 2)
    before = tree(out.parent)
    for other in ([a, c, *CHEAP_FIT], [a, b, *CHEAP_FIT, "--fit", "P"]):
        with mock.patch("fitting._batch._GroupFns", side_effect=AssertionError("work started")):
            code, _, err = run_fit(*other, "--out", out)
        assert_clean_failure(code, err)
        assert_names(err, "`--out`", "a different fit", "--force")
    assert_only_changed(before, tree(out.parent))


@pytest.mark.slow  # the batch fit of the test above
def test_a_batch_members_seconds_add_up_to_its_phases(batch_fit):
    """Each report's `seconds` was its group's time divided by the targets (330 s) while its
    `timings_s` were the whole group's (1,319 s): now both are the group's, and add up."""
    import csv
    import json

    out, _ = batch_fit
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2
    seconds = set()
    for row in rows:
        report = json.loads((out / row["stem"] / "report.json").read_text())
        opt = report["optimisation"]
        assert opt["timings_s"].keys() >= {"setup", "lbfgs"}, opt["timings_s"]
        assert all(v >= 0 for v in opt["timings_s"].values())
        assert sum(opt["timings_s"].values()) == pytest.approx(opt["seconds"], rel=1e-12)
        assert float(row["seconds"]) == pytest.approx(opt["seconds"], rel=1e-12)
        seconds.add(opt["seconds"])
    assert len(seconds) == 1  # one group: one wall time, shared


@pytest.mark.slow  # three small batch fits: about 1 minute each on a loaded CPU
def test_a_batch_resumed_in_another_order_resumes_each_target_from_its_own_state(tmp_path):
    """Stopped after 3 steps and resumed with the targets in the other order, each target ends
    where a fresh run in the first order ends, bit for bit (the resume state was keyed on the
    problems' shapes only: each target took the other's state)."""
    import csv

    import jaxrod
    from fitting import demo
    from fitting._synthetic import synthetic_target

    s = np.linspace(0.0, demo.DEMO_LENGTH, 9)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 6, endpoint=False)
    paths = []
    for i, k in enumerate((0.85, 1.15)):
        logr = np.asarray(demo.DEMO_LOG_RADIUS) + np.log(k)
        scene = demo.demo_scene(radius=jaxrod.LogSpline(logr, demo.DEMO_LENGTH))
        paths.append(tmp_path / f"t{i}.npz")
        np.savez(paths[-1], **synthetic_target(scene, s, t, noise=1e-3, seed=i, period=1.5))
    options = ["--fit", "radius", "--knots", "3", "--starts", "1", "--method", "varpro"]
    options += ["--adam-steps", "0"]
    options += ["--lbfgs-steps", "6", "--polish-steps", "0", "--no-plots", "--no-progress"]
    resumed, fresh = tmp_path / "A", tmp_path / "B"
    assert run_fit(*paths, "--out", resumed, *options, "--max-steps", "3")[0] == 4
    assert run_fit(*paths[::-1], "--out", resumed, *options)[0] == 0
    assert run_fit(*paths, "--out", fresh, *options)[0] == 0

    def rows(out):
        with open(out / "summary.csv", newline="") as fh:
            return {r["stem"]: {k: v for k, v in r.items() if k != "seconds"}
                    for r in csv.DictReader(fh)}  # fmt: skip

    assert rows(resumed) == rows(fresh)
