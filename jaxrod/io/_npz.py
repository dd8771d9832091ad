r"""The `.npz` run format written by `jaxrod simulate --out` (documented in the README).

Arrays: `t` (T,), `s` (N,), `r` (T, N, 2), `theta` (T, N), `kappa` (T, N), `tip` (T, 2), and, with a
comparison rod, `compare_r` (T, N, 2). Text (0-d unicode arrays, readable without pickle):
`scene_toml` (the resolved scene), `compare_toml`, `validity_json`, `metrics_json`, `scheme`,
`amplitude`, `format` (`"jaxrod-run/1"`). Flags: `valid` (numerics ok), `model_ok` (and within the
model's small-curvature limit).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ._files import atomic_output

FORMAT = "jaxrod-run/1"

__all__ = ["write_npz", "read_npz", "FORMAT"]


def _text(x: str) -> np.ndarray:
    return np.array(str(x))


def write_npz(
    path,
    result,
    scene_toml: str,
    *,
    metrics: dict | None = None,
    compare=None,
    compare_toml: str | None = None,
) -> Path:
    """Write a `jaxrod.Result` (and optionally a comparison result) to `path` (`.npz`).

    Args:
        path: the file to write, atomically (parent directories are created; the name is used as
            given: no `.npz` is appended).
        result: a `jaxrod.Result` with at least `r`, `theta` and `tip` computed.
        scene_toml: the resolved scene as TOML text (`SceneSpec.to_toml()`).
        metrics: JSON-serialisable metrics to store as `metrics_json`.
        compare: an optional comparison `jaxrod.Result` (its `r` is stored as `compare_r`).
        compare_toml: the comparison scene's TOML text.

    Returns:
        The path written.
    """
    path = Path(path)
    os.makedirs(path.parent, exist_ok=True)
    validity = result.validity.as_dict()
    arrays = {
        "format": _text(FORMAT),
        "t": np.asarray(result.t, dtype=np.float64),
        "s": np.asarray(result.s, dtype=np.float64),
        "scene_toml": _text(scene_toml),
        "validity_json": _text(json.dumps(validity)),
        "metrics_json": _text(json.dumps(metrics or {}, default=_json_default)),
        "scheme": _text(result.scheme),
        "amplitude": _text(result.amplitude),
        "valid": np.array(bool(validity["ok"])),
        "model_ok": np.array(bool(validity["model_ok"])),
    }
    for name in ("r", "theta", "kappa", "tip"):
        value = getattr(result, name)
        if value is not None:
            arrays[name] = np.asarray(value, dtype=np.float64)
    if compare is not None:
        arrays["compare_r"] = np.asarray(compare.r, dtype=np.float64)
        arrays["compare_valid"] = np.array(bool(compare.validity.ok))
        if compare_toml is not None:
            arrays["compare_toml"] = _text(compare_toml)
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if hasattr(x, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(x)
    return str(x)


def read_npz(path) -> dict:
    """Read a run written by `write_npz`: arrays as NumPy arrays, text fields as `str`, the JSON
    fields (`validity_json`, `metrics_json`) decoded into `validity` and `metrics` dicts."""
    out = {}
    with np.load(path, allow_pickle=False) as data:
        for key in data.files:
            value = data[key]
            if value.dtype.kind == "U":
                value = str(value)
            elif value.dtype == bool and value.ndim == 0:
                value = bool(value)
            out[key] = value
    if out.get("format") != FORMAT:
        raise ValueError(f"{path}: not a jaxrod run file (format {out.get('format')!r}).")
    out["validity"] = json.loads(out["validity_json"])
    out["metrics"] = json.loads(out["metrics_json"])
    return out
