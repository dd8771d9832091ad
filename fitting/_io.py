"""Atomic file writes, and output paths that never overwrite the input."""

from __future__ import annotations

import os
import tempfile


class OutputPathError(ValueError):
    """An output location that would overwrite the target (or is otherwise unusable)."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` atomically: a temporary file in the same folder, then `os.replace`.

    A reader (or an interrupted fit) sees either the old file or the complete new one.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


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
