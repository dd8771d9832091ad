r"""Many scenes at once: one compiled, vmapped program over a batch of scenes, run in chunks of a
fixed size and sharded over devices.

A *batch* of scenes is one `jaxrod.Scene` whose array leaves carry a leading batch axis (all
members share one structure: the same modes and $m$, the same profile families, the same
settings); `stack_scenes` makes one from a list and says which field differs when it cannot.

- `ChunkedMap`: any per-member function, vmapped and jitted once, applied chunk by chunk (the
  last chunk padded with copies of its last member, so every chunk has the same shape and no
  chunk recompiles), with each chunk's members sharded over a 1-D mesh of devices
  (`jax.sharding.NamedSharding`). Under `jax.distributed` the mesh spans every process's devices
  and each process passes (and gets back) its own members of the chunk.
- `simulate_batch`: `jaxrod.simulate` over a batch, returning a `BatchResult` with per-member
  validity.

Quadrature panels are static (they fix the array shapes of the program), so a batch runs at one
panel count: `simulate_batch` chooses it from concrete *probe* runs of a few members (with the
automatic refinement of `jaxrod.simulate`) and then re-runs, on the host and with automatic
refinement, just the members whose quadrature estimate fails at that count — or marks them invalid
with the reason (`refine="mark"`). Nothing is returned unresolved and unmarked.

Why this module is long: the chunk loop, the structure check of `stack_scenes` (which names the
differing field) and the batched result belong together; each part is short.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import Array, Bool, Float, Int

from ._options import KAPPA_LIMIT, OUTPUTS
from ._scene import Scene
from ._validity import Validity

__all__ = [
    "BatchResult",
    "ChunkedMap",
    "batch_size",
    "init_distributed",
    "member",
    "simulate_batch",
    "stack_scenes",
]

#: The default number of members per chunk (per process).
DEFAULT_CHUNK = 256


# --------------------------------------------------------------------------------------------------
# Stacking
# --------------------------------------------------------------------------------------------------


def _difference(a, b, path: str) -> str | None:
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
            found = _difference(va, vb, sub)
            if found:
                return found
        return None
    if isinstance(a, (tuple, list)):
        if len(a) != len(b):
            return f"`{path}` has {len(a)} entries in one and {len(b)} in another"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _difference(x, y, f"{path}[{i}]")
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
        why = _difference(scenes[0], sc, "")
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


def _take(tree, index):
    """Rows `index` (a NumPy index array) of every array leaf, on the host."""
    return jax.tree.map(lambda x: np.asarray(x)[index] if eqx.is_array(x) else x, tree)


# --------------------------------------------------------------------------------------------------
# The chunk loop
# --------------------------------------------------------------------------------------------------


def _check_chunk_size(chunk_size):
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, (int, np.integer))
        or chunk_size < 1
    ):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")


class ChunkedMap:
    """`fn` over the members of batches: vmapped, compiled once, chunked, sharded over devices.

    Every call takes a process-local batch of at most `chunk_size` members, pads it to exactly
    `chunk_size` (copies of its last member), places it on a 1-D mesh of `devices` with
    `NamedSharding` (each device a slice of the members) and returns the results of the real
    members as NumPy arrays. With several processes (`jax.distributed.initialize()`), the mesh
    spans every process's devices, every process must make the same calls in the same order
    (SPMD), and each passes and gets back only its own members.

    Args:
        fn: a function of one member (a pytree; non-array leaves are shared, not mapped), pure
            and jittable.
        chunk_size: members per call and process, rounded up to a multiple of the process's
            devices.
        devices: the devices of the mesh (default `jax.devices()`: all devices of all processes).

    Example:
        >>> import jax.numpy as jnp, numpy as np, jaxrod
        >>> square = jaxrod.ChunkedMap(lambda x: x**2, chunk_size=4)
        >>> square(np.arange(3.0))
        array([0., 1., 4.])
    """

    def __init__(self, fn: Callable, chunk_size: int = DEFAULT_CHUNK, *, devices=None):
        _check_chunk_size(chunk_size)
        devices = list(jax.devices() if devices is None else devices)
        if not devices:
            raise ValueError("`devices` must name at least one device, got none.")
        here = jax.process_index()
        local = [d for d in devices if d.process_index == here]
        if not local:
            raise ValueError(f"`devices` has none of this process's ({here}) devices: {devices}.")
        self.devices = devices
        self.processes = len({d.process_index for d in devices})
        self.mesh = Mesh(np.array(devices), ("batch",))
        self.sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        self.chunk_size = int(math.ceil(chunk_size / len(local)) * len(local))
        self._fn = eqx.filter_jit(eqx.filter_vmap(fn))

    def _put(self, x):
        if self.processes == 1:
            return jax.device_put(x, self.sharding)
        return jax.make_array_from_process_local_data(self.sharding, np.asarray(x))

    def _get(self, x):
        if self.processes > 1:
            from jax.experimental import multihost_utils

            x = multihost_utils.global_array_to_host_local_array(
                x, self.mesh, PartitionSpec("batch")
            )
        return np.array(x)  # a writable host copy

    def __call__(self, batch):
        """`fn` of each member of `batch` (at most `chunk_size` of them), as NumPy arrays."""
        n = batch_size(batch)
        if n > self.chunk_size:
            raise ValueError(f"a chunk holds at most {self.chunk_size} members, got {n}.")
        index = np.minimum(np.arange(self.chunk_size), n - 1)
        dyn, static = eqx.partition(_take(batch, index), eqx.is_array)
        out = self._fn(eqx.combine(jax.tree.map(self._put, dyn), static))
        return jax.tree.map(lambda x: self._get(x)[:n] if eqx.is_array(x) else x, out)

    def map(self, batch, progress: Callable[[int, int], None] | None = None):
        """`fn` of every member of `batch` (any size; one process), chunk by chunk, joined."""
        n = batch_size(batch)
        parts = []
        for start in range(0, n, self.chunk_size):
            stop = min(n, start + self.chunk_size)
            parts.append(self(_take(batch, np.arange(start, stop))))
            if progress is not None:
                progress(stop, n)
        return jax.tree.map(
            lambda *xs: np.concatenate(xs) if eqx.is_array(xs[0]) else xs[0], *parts
        )


# --------------------------------------------------------------------------------------------------
# Batched simulation
# --------------------------------------------------------------------------------------------------


class BatchResult(eqx.Module):
    """The output of `jaxrod.simulate_batch`: a `jaxrod.Result` per member, stacked on axis 0.

    Attributes:
        t: `(B, T)` times; s: `(B, N)` points (each member's own default grid when `s` was not
            given).
        r, theta, kappa, tip: the outputs, `(B, T, N, 2)`, `(B, T, N)`, `(B, T, N)`, `(B, T, 2)`
            (`None` when not requested).
        validity: a `jaxrod.Validity` whose array leaves are `(B,)`; its static fields describe
            the batch's rule (for a member re-run on the host see `quad_panels`/`refinements`).
        quad_panels: `(B,)` the panels each member was computed with.
        refinements: `(B,)` panel doublings of a member re-run on the host (0 otherwise).
        rerun: `(B,)` whether a member was re-run on the host with automatic refinement.
        scheme, amplitude: as in `jaxrod.Result`.
    """

    t: Float[Array, "B T"]
    s: Float[Array, "B N"]
    r: Float[Array, "B T N 2"] | None
    theta: Float[Array, "B T N"] | None
    kappa: Float[Array, "B T N"] | None
    tip: Float[Array, "B T 2"] | None
    validity: Validity
    quad_panels: Int[Array, " B"]
    refinements: Int[Array, " B"]
    rerun: Bool[Array, " B"]
    scheme: str = eqx.field(static=True)
    amplitude: str = eqx.field(static=True)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def ok(self):
        """`(B,)`: each member's numerics can be trusted (`Validity.ok`)."""
        return self.validity.ok

    @property
    def model_ok(self):
        """`(B,)`: `ok` and within the small-curvature model (`Validity.model_ok`)."""
        return self.validity.model_ok

    def member(self, i: int):
        """Member `i` as a `jaxrod.Result` (its validity with its own panels and refinements)."""
        from ._simulate import Result

        i = int(i)
        if not -len(self) <= i < len(self):
            raise ValueError(f"`i` must index one of the {len(self)} members, got {i}.")
        validity = dataclasses.replace(
            member(self.validity, i),
            quad_panels=int(self.quad_panels[i]),
            refinements=int(self.refinements[i]),
        )
        return Result(
            t=self.t[i],
            s=self.s[i],
            r=None if self.r is None else self.r[i],
            theta=None if self.theta is None else self.theta[i],
            kappa=None if self.kappa is None else self.kappa[i],
            tip=None if self.tip is None else self.tip[i],
            validity=validity,
            scheme=self.scheme,
            amplitude=self.amplitude,
        )

    def problems(self, i: int) -> list[str]:
        """What is wrong with member `i` (empty when it is `model_ok`)."""
        return self.member(i).validity.problems()


def default_probe(n: int) -> list[int]:
    """The members probed for the panel count: the first, the middle and the last."""
    return sorted({0, n // 2, n - 1})


def squarings_needed(scene, s=None):
    """The squarings the prefix scheme's exact exponential needs for one scene (pure, vmappable).

    Wraps the prefix scheme's own choice (`jaxrod._prefix`); `s` is the output points (default
    the scene's `linspace(0, L, points + 1)`).
    """
    from . import _prefix

    pts = _default_s(scene) if s is None else jnp.asarray(s)
    return _prefix._squarings_jit(scene, pts)


def prefix_squarings(scenes, s=None, *, chunk_size=DEFAULT_CHUNK, devices=None) -> int:
    """The largest `squarings_needed` over the members of a batch (one process)."""
    runner = ChunkedMap(lambda sc: squarings_needed(sc, s), chunk_size, devices=devices)
    k = np.asarray(runner.map(scenes))
    return int(np.max(np.where(np.isfinite(k), k, 24)))


def _default_s(scene):
    dtype = jnp.result_type(float)
    return jnp.linspace(0.0, scene.rod.length, scene.settings.points + 1).astype(dtype)


def batch_scheme(
    scheme, scenes, *, s, t, outputs, amplitude, kappa_limit, probe, chunk_size, devices
):
    """The scheme a batch runs with, all data-dependent static choices fixed.

    Panels (when the quadrature's `panels` is None): the largest count the automatic refinement
    of `jaxrod.simulate` chose for the `probe` members (run concretely). Prefix scheme with the
    exact exponential: the squarings the most demanding member needs (`prefix_squarings`).

    Returns:
        `(scheme, probe_results)` with the probe members' concrete `jaxrod.Result`s.
    """
    from ._simulate import simulate

    results = {}
    for i in probe:
        results[i] = simulate(
            member(scenes, i),
            scheme,
            amplitude=amplitude,
            s=s,
            t=t,
            outputs=outputs,
            throw=False,
            kappa_limit=kappa_limit,
        )
    q = scheme.quadrature
    if getattr(q, "panels", 0) is None:
        panels = max(int(r.validity.quad_panels) for r in results.values())
        scheme = scheme.with_quadrature(panels=max(panels, 1))
    if (
        scheme.name == "prefix"
        and getattr(scheme, "solver", 0) is None
        and getattr(scheme, "squarings", 0) is None
    ):
        k = prefix_squarings(scenes, s, chunk_size=chunk_size, devices=devices)
        scheme = dataclasses.replace(scheme, squarings=k)
    return scheme, results


def simulate_batch(
    scenes,
    scheme=None,
    *,
    amplitude: str | None = None,
    s=None,
    t=None,
    outputs=OUTPUTS,
    kappa_limit: float = KAPPA_LIMIT,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
    probe: Sequence[int] | None = None,
    refine: str = "host",
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    r"""`jaxrod.simulate` of every member of a batch: one compiled program, chunked, sharded.

    The members run vmapped in chunks of `chunk_size` (memory is bounded by the chunk, not the
    batch; the last chunk is padded so one compilation serves all), each chunk sharded over
    `devices` (a 1-D mesh, `NamedSharding`). Every member is computed at one quadrature panel
    count: when the scheme's `panels` is None, the largest that `jaxrod.simulate`'s automatic
    refinement chooses for the `probe` members. A member whose quadrature error estimate exceeds
    its tolerance at that count (while finite and solved) is then re-run alone on the host with
    automatic refinement (`refine="host"`), or left marked invalid (`refine="mark"`: its
    validity says "quadrature unresolved" and why).

    Args:
        scenes: a batched `jaxrod.Scene` (array leaves with a leading batch axis, see
            `jaxrod.stack_scenes`) or a sequence of scenes of one structure.
        scheme, amplitude, outputs, kappa_limit: as in `jaxrod.simulate` (default scheme: the
            scenes' `settings.scheme`).
        s: `(N,)` points shared by every member, or None: each member's
            `linspace(0, L, points + 1)`.
        t: `(T,)` times shared by every member (default from the settings).
        chunk_size: members per compiled call.
        devices: the devices to shard each chunk over (default all, `jax.devices()`).
        probe: the members whose concrete runs choose the panel count (default the first, the
            middle and the last).
        refine: `"host"` or `"mark"` (see above).
        progress: called as `progress(done, total)` after each chunk.

    Returns:
        A `jaxrod.BatchResult` (take member `i` with `.member(i)`; `.ok` is per member).

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> mode = jaxrod.Mode(2.0, [0.1, 0, 0, 0], [0, 0.1, 0, 0])
        >>> scenes = [jaxrod.Scene(jaxrod.Rod(2.0, 1.0, 1.0, E), jaxrod.Drive(1.0, [mode]),
        ...                        settings=jaxrod.Settings(points=20, frames=5))
        ...           for E in (30.0, 40.0, 50.0)]
        >>> batch = jaxrod.simulate_batch(scenes, "prefix", chunk_size=2)
        >>> batch.tip.shape, [bool(ok) for ok in batch.ok]
        ((3, 5, 2), [True, True, True])
    """
    from ._options import AMPLITUDES, check_choice
    from ._simulate import as_scheme, simulate

    if not isinstance(scenes, Scene):
        scenes = stack_scenes(scenes)
    n = batch_size(scenes)
    if refine not in ("host", "mark"):
        raise ValueError(f"`refine` must be 'host' or 'mark', got {refine!r}.")
    _check_chunk_size(chunk_size)
    settings = scenes.settings
    scheme = as_scheme(settings.scheme if scheme is None else scheme)
    amplitude = check_choice(
        settings.amplitude if amplitude is None else amplitude, "amplitude", AMPLITUDES
    )
    if isinstance(outputs, str):
        outputs = (outputs,)
    outputs = tuple(dict.fromkeys(outputs))
    if t is None:
        t = np.linspace(0.0, settings.t_end, settings.frames)
    t = np.asarray(t, dtype=float)
    s_shared = None if s is None else np.asarray(s, dtype=float)
    probe = default_probe(n) if probe is None else sorted({int(i) for i in probe})
    if not probe or min(probe) < -n or max(probe) >= n:
        raise ValueError(f"`probe` must index members of the batch of {n}, got {probe!r}.")
    scheme, _ = batch_scheme(
        scheme,
        scenes,
        s=s_shared,
        t=t,
        outputs=outputs,
        amplitude=amplitude,
        kappa_limit=kappa_limit,
        probe=probe,
        chunk_size=chunk_size,
        devices=devices,
    )

    def one(scene):
        pts = _default_s(scene) if s_shared is None else jnp.asarray(s_shared)
        return simulate(
            scene,
            scheme,
            amplitude=amplitude,
            s=pts,
            t=jnp.asarray(t),
            outputs=outputs,
            throw=False,
            kappa_limit=kappa_limit,
        )

    runner = ChunkedMap(one, chunk_size, devices=devices)
    res = runner.map(scenes, progress)
    v = res.validity
    panels = np.full(n, v.quad_panels, dtype=int)
    refinements = np.zeros(n, dtype=int)
    rerun = np.zeros(n, dtype=bool)
    unresolved = np.flatnonzero(
        ~np.asarray(v.quad_error <= v.quad_tol) & np.asarray(v.finite & v.ode_ok)
    )
    if refine == "host" and unresolved.size and getattr(scheme.quadrature, "panels", None):
        auto = scheme.with_quadrature(panels=None)
        fields = ("r", "theta", "kappa", "tip", "t", "s")
        arrays = {k: None if getattr(res, k) is None else np.array(getattr(res, k)) for k in fields}
        leaves = {
            f.name: np.array(getattr(v, f.name))
            for f in dataclasses.fields(v)
            if not f.metadata.get("static", False)
        }
        for i in unresolved:
            sc = member(scenes, int(i))
            one_res = simulate(
                sc,
                auto,
                amplitude=amplitude,
                s=np.asarray(_default_s(sc)) if s_shared is None else s_shared,
                t=t,
                outputs=outputs,
                throw=False,
                kappa_limit=kappa_limit,
            )
            for k in fields:
                if arrays[k] is not None:
                    arrays[k][i] = np.asarray(getattr(one_res, k))
            for k in leaves:
                leaves[k][i] = np.asarray(getattr(one_res.validity, k))
            panels[i] = one_res.validity.quad_panels
            refinements[i] = one_res.validity.refinements
            rerun[i] = True
        res = dataclasses.replace(res, **arrays)
        v = dataclasses.replace(v, **leaves)
    return BatchResult(
        t=jnp.asarray(res.t),
        s=jnp.asarray(res.s),
        r=None if res.r is None else jnp.asarray(res.r),
        theta=None if res.theta is None else jnp.asarray(res.theta),
        kappa=None if res.kappa is None else jnp.asarray(res.kappa),
        tip=None if res.tip is None else jnp.asarray(res.tip),
        validity=jax.tree.map(jnp.asarray, v),
        quad_panels=jnp.asarray(panels),
        refinements=jnp.asarray(refinements),
        rerun=jnp.asarray(rerun),
        scheme=res.scheme,
        amplitude=res.amplitude,
    )


# --------------------------------------------------------------------------------------------------
# Several processes
# --------------------------------------------------------------------------------------------------

#: The environment variables `init_distributed` reads when its arguments are not given.
DISTRIBUTED_ENV = ("JAXROD_COORDINATOR", "JAXROD_NUM_PROCESSES", "JAXROD_PROCESS_ID")


def init_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    auto: bool = False,
) -> bool:
    """Join JAX's distributed runtime (`jax.distributed.initialize`) when launched that way.

    Each argument not given is read from `JAXROD_COORDINATOR` (`host:port` of process 0),
    `JAXROD_NUM_PROCESSES`, `JAXROD_PROCESS_ID`. With none of them set, nothing happens unless
    `auto` (then `jax.distributed.initialize()` detects the cluster itself: SLURM, Open MPI,
    cloud TPU, ...). Call it before any other JAX work.

    Returns:
        Whether the runtime was initialised (then `jax.devices()` spans every process).
    """
    import os

    env = [os.environ.get(k) for k in DISTRIBUTED_ENV]
    coordinator = coordinator if coordinator is not None else env[0]

    def as_int(value, name):
        if value is None or isinstance(value, int):
            return value
        try:
            return int(value)
        except ValueError as err:
            raise ValueError(f"`{name}` must be an integer, got {value!r}.") from err

    num_processes = as_int(num_processes if num_processes is not None else env[1], "num_processes")
    process_id = as_int(process_id if process_id is not None else env[2], "process_id")
    given = [x is not None for x in (coordinator, num_processes, process_id)]
    if not any(given):
        if auto:
            jax.distributed.initialize()
            return True
        return False
    if not all(given):
        raise ValueError(
            "a distributed launch needs the coordinator address, the number of processes and "
            f"this process's id (options or {', '.join(DISTRIBUTED_ENV)}), got coordinator="
            f"{coordinator!r}, num_processes={num_processes!r}, process_id={process_id!r}."
        )
    if not (num_processes >= 1 and 0 <= process_id < num_processes):
        raise ValueError(
            f"`process_id` must be in [0, num_processes) = [0, {num_processes}), got {process_id}."
        )
    jax.distributed.initialize(
        coordinator_address=coordinator, num_processes=num_processes, process_id=process_id
    )
    return True
