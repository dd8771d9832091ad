"""Target files: every malformed target gives its own named error, naming the key (issue 4)."""

from __future__ import annotations

import os

import numpy as np
import pytest

import fitting
from fitting import cli
from jaxrod.io import atomic_write_text

T, N = 6, 5


def _good(**over):
    t = np.linspace(0.0, 1.0, T)
    s = np.linspace(0.0, 2.0, N)
    cl = np.zeros((T, N, 2))
    cl[..., 0] = s
    d = {"t": t, "tip": cl[:, -1].copy(), "s": s, "centerline": cl, "length": 2.0, "period": 1.0}
    d.update(over)
    return {k: v for k, v in d.items() if v is not None}


def _write(tmp_path, data, name="target.npz"):
    path = tmp_path / name
    np.savez(path, **data)
    return path


def test_good_target_loads(tmp_path):
    data = _good(weights=np.ones(T), base=np.array([0.0, 0.0]), extra=np.arange(3))
    tgt = fitting.load_target(_write(tmp_path, data))
    assert tgt.frames == T and tgt.has_centerline
    assert tgt.length == 2.0 and tgt.period == 1.0
    assert tgt.extra_keys == ("extra",)
    assert len(tgt.digest) == 64
    # the real cilium data is a valid target in this format
    here = os.path.dirname(__file__)
    cil = fitting.load_target(
        os.path.join(here, "..", "data", "paramecium-cilium", "cilium_beat.npz")
    )
    assert cil.centerline.shape == (20, 121, 2)
    assert "out_of_plane" in cil.extra_keys


BAD = [
    # (description, modifications, error class, key named)
    ("no t", {"t": None}, fitting.MissingKeyError, "t"),
    ("no tip", {"tip": None}, fitting.MissingKeyError, "tip"),
    ("s without centerline", {"centerline": None}, fitting.MissingKeyError, "centerline"),
    ("centerline without s", {"s": None}, fitting.MissingKeyError, "s"),
    ("t 2-d", {"t": np.zeros((T, 1))}, fitting.TargetShapeError, "t"),
    ("tip wrong shape", {"tip": np.zeros((T, 3))}, fitting.TargetShapeError, "tip"),
    ("tip wrong frames", {"tip": np.zeros((T + 1, 2))}, fitting.TargetShapeError, "tip"),
    (
        "centerline wrong shape",
        {"centerline": np.zeros((T, N + 1, 2))},
        fitting.TargetShapeError,
        "centerline",
    ),
    (
        "NaN in tip",
        {"tip": np.where(np.arange(2 * T).reshape(T, 2) == 3, np.nan, 0.0)},
        fitting.NonFiniteError,
        "tip",
    ),
    (
        "inf in centerline",
        {"centerline": np.full((T, N, 2), np.inf)},
        fitting.NonFiniteError,
        "centerline",
    ),
    ("NaN in t", {"t": np.array([0, 0.1, np.nan, 0.3, 0.4, 0.5])}, fitting.NonFiniteError, "t"),
    (
        "t not increasing",
        {"t": np.array([0, 0.2, 0.1, 0.3, 0.4, 0.5])},
        fitting.NotIncreasingError,
        "t",
    ),
    ("t repeated", {"t": np.array([0, 0.1, 0.1, 0.3, 0.4, 0.5])}, fitting.NotIncreasingError, "t"),
    ("s not increasing", {"s": np.array([0, 1.0, 0.5, 1.5, 2.0])}, fitting.NotIncreasingError, "s"),
    (
        "one frame",
        {"t": np.zeros(1), "tip": np.zeros((1, 2)), "centerline": np.zeros((1, N, 2))},
        fitting.TooFewPointsError,
        "t",
    ),
    (
        "one point",
        {"s": np.zeros(1), "centerline": np.zeros((T, 1, 2))},
        fitting.TooFewPointsError,
        "s",
    ),
    ("negative length", {"length": -1.0}, fitting.TargetValueError, "length"),
    ("zero period", {"period": 0.0}, fitting.TargetValueError, "period"),
    ("NaN length", {"length": np.nan}, fitting.NonFiniteError, "length"),
    ("length array", {"length": np.ones(2)}, fitting.TargetShapeError, "length"),
    ("s past the rod", {"length": 1.0}, fitting.TargetValueError, "s"),
    ("s below 0", {"s": np.linspace(-0.1, 2.0, N)}, fitting.TargetValueError, "s"),
    ("negative weights", {"weights": -np.ones(T)}, fitting.TargetValueError, "weights"),
    ("zero weights", {"weights": np.zeros(T)}, fitting.TargetValueError, "weights"),
    ("weights wrong shape", {"weights": np.ones(T + 2)}, fitting.TargetShapeError, "weights"),
    ("base wrong shape", {"base": np.zeros(3)}, fitting.TargetShapeError, "base"),
    ("text tip", {"tip": np.array([["a", "b"]] * T)}, fitting.TargetValueError, "tip"),
]


@pytest.mark.parametrize("what,mods,err,key", BAD, ids=[b[0] for b in BAD])
def test_bad_target_named_error(tmp_path, what, mods, err, key):
    data = _good()
    for k, v in mods.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    path = _write(tmp_path, data)
    with pytest.raises(err) as info:
        fitting.load_target(path)
    assert info.value.key == key
    assert f"`{key}`" in str(info.value)
    assert isinstance(info.value, ValueError)  # the contract: bad input is a ValueError


def test_bad_files(tmp_path):
    with pytest.raises(fitting.TargetFileError):
        fitting.load_target(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip file")
    with pytest.raises(fitting.TargetFileError):
        fitting.load_target(junk)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(fitting.TargetFileError):
        fitting.load_target(single)


def test_fewer_data_than_parameters():
    tgt = fitting.validate_target({"t": np.linspace(0, 1, 3), "tip": np.zeros((3, 2))})
    tgt.check_parameter_count(6, "tip")  # 3 frames x 2 = 6 values: enough
    with pytest.raises(fitting.TooFewPointsError) as info:
        tgt.check_parameter_count(7, "tip")
    assert info.value.key == "tip"
    w = np.array([1.0, 0.0, 1.0])  # a zero-weight frame carries no data
    tgt = fitting.validate_target(
        {"t": np.linspace(0, 1, 3), "tip": np.zeros((3, 2)), "weights": w}
    )
    with pytest.raises(fitting.TooFewPointsError):
        tgt.check_parameter_count(5, "tip")


def test_period_from_spectrum():
    # uneven frame times, a non-integer number of cycles, and a second harmonic
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 3.3, 80))
    w = 2 * np.pi / 0.77
    tip = np.stack([np.cos(w * t) + 0.3 * np.cos(2 * w * t + 1), 0.5 * np.sin(w * t)], 1)
    est = fitting.estimate_period(t, tip)
    # the golden-section search is converged far below this; the record spans ~4 cycles
    assert abs(est - 0.77) < 1e-3


def test_outputs_never_over_the_target(tmp_path, capsys):
    """`jaxrod fit` writes into `<folder of the target>/<stem>_fit` by default and refuses, before
    fitting, any output folder where an output would replace the target."""
    tgt = _write(tmp_path, _good())
    # the default folder, seen through the refusal of a file squatting on its name
    (tmp_path / "target_fit").write_text("not a folder")
    assert cli.main([str(tgt), "--no-progress"]) == cli.EXIT_BAD_INPUT
    assert f"{str(tmp_path / 'target_fit')!r}: is a file; a folder is expected" in (
        capsys.readouterr().err
    )
    # --out pointing at the target file
    assert cli.main([str(tgt), "--out", str(tgt), "--no-progress"]) == cli.EXIT_BAD_INPUT
    assert f"`--out` {str(tgt)!r}" in capsys.readouterr().err
    # a target called like an output, in the output folder
    named = tmp_path / "report.json"
    with open(named, "wb") as f:  # np.savez would append ".npz" to the name
        np.savez(f, **_good())
    assert fitting.load_target(named).frames == T  # a valid target: refused for its name only
    assert cli.main([str(named), "--out", str(tmp_path), "--no-progress"]) == cli.EXIT_BAD_INPUT
    assert "is the same file as the target" in capsys.readouterr().err
    assert not (tmp_path / "fit.toml").exists()
    # outputs are written atomically: no temporary file is left behind
    atomic_write_text(tmp_path / "x.txt", "one")
    atomic_write_text(tmp_path / "x.txt", "two")
    assert (tmp_path / "x.txt").read_text() == "two"
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".tmp-")]
