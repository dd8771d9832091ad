r"""A batch of scenes: one `jaxrod.Scene` whose array leaves carry a leading batch axis.

All members share one structure (the same modes and $m$, the same profile families, the same
settings); `stack_scenes` makes a batch from a list and says which field differs when it cannot
(`structure_difference`); `batch_size`, `member` and `take` read a batch back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._scene import Scene

__all__ = ["stack_scenes", "structure_difference", "batch_size", "member", "take"]


def structure_difference(a, b, path: str) -> str | None:
    """The first place where two pytrees differ in structure (a static field, a type, a shape)."""
    if type(a) is not type(b):
        kinds = f"a {type(a).__name__} in one and a {type(b).__name__} in another"
        return f"`{path or 'scene'}` is {kinds}"
    if isinstance(a, eqx.Module):
        for f in dataclasses.fields(a):
            sub = f"{path}.{f.name}" if path else f.name
            va, vb = getattr(a, f.name, None), getattr(b, f.name, None)
            if f.metadata.get("static", False):
                if va != vb:
                    return f"`{sub}` (a static field) is {va!r} in one and {vb!r} in another"
                continue
            found = structure_difference(va, vb, sub)
            if found:
                return found
        return None
    if isinstance(a, (tuple, list)):
        if len(a) != len(b):
            return f"`{path}` has {len(a)} entries in one and {len(b)} in another"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = structure_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    if eqx.is_array(a):
        if jnp.shape(a) != jnp.shape(b):
            return f"`{path}` has shape {jnp.shape(a)} in one and {jnp.shape(b)} in another"
        return None
    if a is None or b is None:
        return None if a is b else f"`{path}` is None in one and not in another"
    return None if a == b else f"`{path}` is {a!r} in one and {b!r} in another"


def stack_scenes(scenes: Sequence[Scene]) -> Scene:
    """One batched scene from scenes of one structure: each array leaf stacked on a new axis 0.

    Args:
        scenes: a non-empty sequence of `jaxrod.Scene` with the same structure (the same modes
            and $m$, profile families, `b_prime`, settings, and leaf shapes).

    Returns:
        A `jaxrod.Scene` whose array leaves have a leading axis of length `len(scenes)`.

    Raises:
        ValueError: naming the field in which a scene differs from the first.

    Example:
        >>> import jaxrod
        >>> mode = jaxrod.Mode(2.0, [0.1, 0, 0, 0], [0, 0.1, 0, 0])
        >>> scenes = [jaxrod.Scene(jaxrod.Rod(2.0, 1.0, 1.0, E), jaxrod.Drive(1.0, [mode]))
        ...           for E in (30.0, 40.0)]
        >>> jaxrod.stack_scenes(scenes).rod.youngs_modulus.shape
        (2,)
    """
    scenes = list(scenes)
    if not scenes:
        raise ValueError("`scenes` must contain at least one jaxrod.Scene, got none.")
    for i, sc in enumerate(scenes):
        if not isinstance(sc, Scene):
            raise ValueError(f"`scenes[{i}]` must be a jaxrod.Scene, got {type(sc).__name__}.")
    first = jax.tree_util.tree_structure(scenes[0])
    for i, sc in enumerate(scenes[1:], start=1):
        why = structure_difference(scenes[0], sc, "")
        if why is None and jax.tree_util.tree_structure(sc) != first:
            why = "their pytree structures differ"
        if why is not None:
            raise ValueError(
                f"`scenes[{i}]` cannot share a batch with `scenes[0]`: {why}. Members of a batch "
                "must have the same structure; run differing ones as separate batches."
            )
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *scenes)


def batch_size(tree) -> int:
    """The common leading dimension of the array leaves of `tree` (`ValueError` if none)."""
    sizes = {int(np.shape(x)[0]) if np.ndim(x) else None for x in _array_leaves(tree)}
    if not sizes or None in sizes or len(sizes) != 1:
        shapes = sorted({np.shape(x) for x in _array_leaves(tree)})
        raise ValueError(
            "a batch needs every array leaf to carry the same leading batch axis, got leaf "
            f"shapes {shapes[:6]}."
        )
    return sizes.pop()


def member(tree, i: int):
    """Member `i` of a batched pytree (array leaves indexed on axis 0, the rest kept)."""
    return jax.tree.map(lambda x: x[i] if eqx.is_array(x) else x, tree)


def _array_leaves(tree):
    return [x for x in jax.tree_util.tree_leaves(tree) if eqx.is_array(x)]


def take(tree, index):
    """Rows `index` (a NumPy index array) of every array leaf, on the host."""
    return jax.tree.map(lambda x: np.asarray(x)[index] if eqx.is_array(x) else x, tree)
