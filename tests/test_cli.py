"""The `jaxrod` command line (end to end through subprocesses; in-process where nothing is
simulated) and the pictures it renders."""

import subprocess
import sys

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib
import types
import warnings
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from jaxrod.io import list_presets, read_npz, read_scene, scene_from_toml

ROOT = Path(__file__).resolve().parents[1]


def jaxrod_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "jaxrod_cli", *map(str, args)],
        cwd=cwd or ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_scenes_lists_every_preset():
    out = jaxrod_cli("scenes")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(list_presets())
    assert all(len(line.split(None, 1)) == 2 for line in lines)  # each has a description


def run_main(capsys, *args):
    """The CLI in-process (for the cases that never reach the simulator: fast)."""
    import jaxrod_cli as cli

    code = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_show_prints_the_resolved_scene_as_toml(capsys):
    code, stdout, _ = run_main(capsys, "show", "fig6.3", "--points", "50")
    assert code == 0
    spec = scene_from_toml(stdout, "stdout")  # comment lines are TOML comments
    assert spec.data["rod"] == read_scene("fig6.3").data["rod"]
    assert spec.solve["points"] == 50
    assert "b'''' coefficient" in stdout


def test_simulate_writes_npz_gif_and_png(tmp_path):
    npz, gif, png = tmp_path / "run.npz", tmp_path / "run.gif", tmp_path / "run.png"
    out = jaxrod_cli(
        "simulate",
        "fig6.3",
        "--set",
        "rod.b_prime=zero",
        "--points",
        "30",
        "--frames",
        "6",
        "--t-end",
        "1.0",
        "--out",
        npz,
        "--gif",
        gif,
        "--png",
        png,
        "--compare",
        "constant-radius",
        "--no-progress",
    )
    assert out.returncode == 0, out.stderr
    assert "validity: valid" in out.stdout
    assert "tip distance over [0, 1]" in out.stdout
    assert "max deviation from the comparison rod" in out.stdout
    run = read_npz(npz)
    assert run["t"].shape == (6,) and run["s"].shape == (31,)
    assert run["r"].shape == (6, 31, 2) and run["theta"].shape == (6, 31)
    assert run["tip"].shape == (6, 2) and run["compare_r"].shape == (6, 31, 2)
    np.testing.assert_allclose(run["tip"], run["r"][:, -1], atol=1e-12)
    assert run["valid"] is True and run["scheme"] == "prefix"
    stored = scene_from_toml(run["scene_toml"], "npz")
    assert stored.data["rod"]["b_prime"] == "zero" and stored.solve["frames"] == 6
    assert run["metrics"]["tip_distance"] > 0
    assert iio.improps(gif, index=None).n_images == 6  # the requested frame count
    image = iio.imread(png)
    assert image.ndim == 3 and image.shape[0] > 200


def synthetic_frames(T=5, N=30, **kw):
    """A rigidly rotating straight rod with a tapering radius (no simulation needed)."""
    from jaxrod.render import Frames

    t = np.linspace(0.0, 1.0, T)
    s = np.linspace(0.0, 2.0, N)
    phi = 0.6 * np.sin(2 * np.pi * t)
    r = s[None, :, None] * np.stack([np.cos(phi), np.sin(phi)], -1)[:, None, :]
    return Frames(t, s, r, radius=10 * np.exp(-s), **kw)


def test_mp4_and_gif_have_the_requested_frames(tmp_path):
    import imageio_ffmpeg

    from jaxrod.render import render_animation

    ghost = synthetic_frames().r[:, :, ::-1]  # mirrored comparison rod
    frames = synthetic_frames(density=np.linspace(1, 2, 30), compare_r=ghost, marks=[1.0])
    mp4 = render_animation(tmp_path / "a.mp4", frames, progress=False, dpi=40)
    with warnings.catch_warnings():  # ffmpeg is started by fork + exec: JAX's warning is moot
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == 5
    gif = render_animation(tmp_path / "a.gif", frames, progress=False, dpi=40, stride=2)
    assert iio.improps(gif, index=None).n_images == 3
    with pytest.raises(ValueError, match="fmt"):
        render_animation(tmp_path / "a.avi", frames)


def test_snapshot_png_draws_a_tube_not_dots(tmp_path):
    from jaxrod.render import render_snapshots

    png = render_snapshots(tmp_path / "a.png", synthetic_frames(), [2], dpi=60, tip_trace=False)
    image = iio.imread(png)[..., :3].astype(int)
    # the rod at t = 0.5 lies along the x axis; along the middle third of the rod every pixel
    # column must hit the drawn rod: a scatter of dots would leave gaps
    background = np.array([0xF4, 0xF4, 0xF4])
    drawn = np.abs(image - background).sum(-1) > 60
    centre_row = drawn.shape[0] // 2
    band = drawn[centre_row - 40 : centre_row + 40]
    cols = np.nonzero(band.sum(axis=0) > 2)[0]
    assert cols.size > 50
    third = (cols.max() - cols.min()) // 3
    mid = band[:, cols.min() + third : cols.max() - third]
    assert mid.any(axis=0).all()


# B'/B = -240 makes the solutions grow like e^(240 s): they overflow. (With R = 10 e^(-100 s), B =
# E pi R^4 / 4 itself would underflow to 0 beyond s = 1.89, which the scene reader now refuses.)
OVERFLOW = """
[rod]
length = 2.0
radius = "10*exp(-60*s)"
density = 1.5
youngs_modulus = 1e9
[drive]
P = 1.0
modes = [{ m = 5, gamma = [1, 1, 1, 1], delta = [1, 1, 1, 1] }]
[solve]
scheme = "prefix"
points = 10
frames = 3
"""


def test_invalid_result_exits_nonzero_unless_allowed(tmp_path):
    scene = tmp_path / "overflow.toml"
    scene.write_text(OVERFLOW)
    npz = tmp_path / "bad.npz"
    out = jaxrod_cli("simulate", scene, "--out", npz)
    assert out.returncode == 3
    assert "INVALID" in out.stdout and "the result is invalid" in out.stderr
    assert not npz.exists()


def test_allow_invalid_writes_it_marked(tmp_path, capsys):
    scene = tmp_path / "overflow.toml"
    scene.write_text(OVERFLOW)
    npz = tmp_path / "bad.npz"
    code, _, err = run_main(capsys, "simulate", scene, "--out", npz, "--allow-invalid")
    assert code == 0
    assert "INVALID" in err
    assert read_npz(npz)["valid"] is False


@pytest.mark.parametrize(
    "args, phrase",
    [
        (["simulate", "fig9.9"], "no such preset"),
        (["simulate", "missing.toml"], "no such file"),
        (["simulate", "fig6.3", "--points", "0"], "`solve.points`: must be >= 1"),
        (
            ["simulate", "fig6.3", "--set", "rod.radius=-1.0"],
            "`rod.radius`: must be finite and positive",
        ),
        (["show", "fig6.3", "--set", "rod.colour=red"], "`rod.colour`: unknown key"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, args, phrase):
    code, _, err = run_main(capsys, *args)
    assert code == 2
    assert phrase in err


def test_malformed_file_names_file_and_key(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(OVERFLOW.replace("P = 1.0", "P = 'fast'"))
    out = jaxrod_cli("simulate", scene)  # through a subprocess: the message, no traceback
    assert out.returncode == 2
    assert str(scene) in out.stderr and "`drive.P`: must be a number" in out.stderr
    assert "Traceback" not in out.stderr


def test_fit_delegates_to_fitting_cli(monkeypatch):
    import jaxrod_cli as cli

    seen = []
    fake = types.ModuleType("fitting.cli")
    fake.main = lambda argv: seen.append(argv) or 7
    monkeypatch.setitem(sys.modules, "fitting.cli", fake)
    assert cli.main(["fit", "data.npz", "--steps", "3"]) == 7
    assert seen == [["data.npz", "--steps", "3"]]


def test_scene_toml_in_npz_is_valid_toml(tmp_path):
    # the resolved text of every preset is what the npz stores; it must parse
    for name in list_presets():
        assert tomllib.loads(read_scene(name).to_toml())
