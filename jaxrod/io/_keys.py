"""Dotted scene keys: `rod.youngs_modulus`, `drive.modes[0].gamma[2]`, `rod.radius.rate`.

The form `--set` and `jaxrod sweep --axis` use to name one value of a scene file: table names and
keys joined by dots, list entries by `[i]`. A key addresses the normalised tables of a
`SceneSpec` (`spec.data`), so a family table's parameters (`rod.radius.rate`) and a mode's
initial conditions (`drive.modes[0].gamma[2]`) are keys like any other.
"""

from __future__ import annotations

import re

__all__ = ["KeyPathError", "parse_key", "get_key", "set_key", "format_key"]

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


class KeyPathError(ValueError):
    """A dotted key that is malformed or does not address a value of the scene.

    Attributes:
        key: the dotted key as given.
        problem: what is wrong.
    """

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        super().__init__(f"`{key}`: {problem}")


def parse_key(key: str) -> tuple:
    """`"drive.modes[0].gamma[2]"` -> `("drive", "modes", 0, "gamma", 2)`.

    Example:
        >>> parse_key("drive.modes[0].gamma[2]")
        ('drive', 'modes', 0, 'gamma', 2)
    """
    if not isinstance(key, str) or not key.strip():
        raise KeyPathError(str(key), "a key must be a non-empty string like rod.youngs_modulus")
    parts: list = []
    for piece in key.strip().split("."):
        m = _TOKEN.fullmatch(piece)
        if m is None:
            raise KeyPathError(
                key, f"malformed part {piece!r} (expected a name, optionally with [index] suffixes)"
            )
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return tuple(parts)


def format_key(path) -> str:
    """The inverse of `parse_key`."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _walk(data, path, key):
    cur = data
    for depth, p in enumerate(path):
        where = format_key(path[:depth]) or "the scene"
        if isinstance(p, int):
            if not isinstance(cur, list):
                raise KeyPathError(key, f"`{where}` is not a list, so [{p}] addresses nothing")
            if p >= len(cur):
                raise KeyPathError(
                    key, f"`{where}` has {len(cur)} entries, so [{p}] is out of range"
                )
        else:
            if not isinstance(cur, dict):
                kind = type(cur).__name__
                raise KeyPathError(
                    key, f"`{where}` is a {kind} ({cur!r}), not a table, so it has no `{p}`"
                )
            if p not in cur:
                known = ", ".join(map(str, cur)) or "none"
                raise KeyPathError(key, f"`{where}` has no `{p}` (it has: {known})")
        cur = cur[p]
    return cur


def get_key(data: dict, key: str):
    """The value at a dotted key of normalised scene tables (`KeyPathError` if there is none)."""
    return _walk(data, parse_key(key), key)


def set_key(data: dict, key: str, value) -> None:
    """Set the value at a dotted key, in place. The last name may be new in an existing table
    (e.g. a family parameter left at its default), the containers must exist."""
    path = parse_key(key)
    parent = _walk(data, path[:-1], key)
    last = path[-1]
    if isinstance(last, int):
        _walk(data, path, key)  # index in range
        parent[last] = value
        return
    if not isinstance(parent, dict):
        where = format_key(path[:-1]) or "the scene"
        raise KeyPathError(key, f"`{where}` is a {type(parent).__name__}, not a table")
    parent[last] = value
