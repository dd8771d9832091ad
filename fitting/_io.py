"""The fit's output folder: next to the target by default, never over it."""

from __future__ import annotations

import os

from jaxrod.io import OutputPathError, atomic_write_bytes, atomic_write_text

__all__ = [
    "OutputPathError",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_out_dir",
    "default_out_dir",
]


def default_out_dir(target_path: str | os.PathLike) -> str:
    """`<folder of target>/<target stem>_fit` — next to the target, never the target itself."""
    target_path = os.path.abspath(os.fspath(target_path))
    stem = os.path.splitext(os.path.basename(target_path))[0]
    return os.path.join(os.path.dirname(target_path), f"{stem}_fit")


OUTPUT_NAMES = (
    "fit.toml",
    "report.json",
    "checkpoint.npz",
    "loss.png",
    "tip.png",
    "centerlines.png",
    "radius.png",
)


def check_out_dir(out_dir: str | os.PathLike, target_path: str | os.PathLike | None) -> str:
    """Resolve the output folder; refuse one where an output would replace the target file."""
    out_dir = os.path.abspath(os.fspath(out_dir))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise OutputPathError(f"`--out` {out_dir!r} exists and is not a folder.")
    if target_path is not None:
        tgt = os.path.realpath(os.fspath(target_path))
        if os.path.realpath(out_dir) == tgt:
            raise OutputPathError(f"`--out` {out_dir!r} is the target file itself.")
        for name in OUTPUT_NAMES:
            if os.path.realpath(os.path.join(out_dir, name)) == tgt:
                raise OutputPathError(
                    f"`--out` {out_dir!r} would overwrite the target {tgt!r} with {name}."
                )
    return out_dir
