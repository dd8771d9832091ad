r"""Running a sweep: every cell's scene (and comparison rod) simulated in vmapped, sharded blocks,
its numbers written to the Zarr store block by block.

The cells' scenes come from `jaxrod.sweep._scenes.CellBuilder`, the numbers stored per cell
from `jaxrod.sweep._values`, the compiled cell function and its rule (panels, squarings) from
`jaxrod.sweep._runner`. The rule is stored in the attributes, so a resumed sweep computes
exactly what the interrupted one would have.

Processes (`jax.distributed`): the store's blocks are numbered in C order of the cells; process
`p` of `P` computes and writes the blocks `j` with `j % P == p`. Each step every process computes
one of its blocks (all together, one SPMD program over the mesh of every device); process 0
creates the store before the others open it.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from ..batch._stack import member
from ._plan import SweepPlan, process_blocks
from ._runner import call_size, choose_rule, refinable, runner_for, validities
from ._scenes import CellBuilder
from ._store import STORE_FORMAT, SweepStore, sweep_fingerprint
from ._values import block_values, store_variables

__all__ = ["SweepReport", "run_sweep"]


@dataclasses.dataclass
class SweepReport:
    """What `run_sweep` did.

    Attributes:
        path: the store.
        cells: its cells.
        blocks: its blocks.
        computed: blocks computed by this call (this process).
        skipped: blocks already finished.
        complete: every block is finished.
        valid: valid cells among those this call computed.
        invalid: invalid cells among those this call computed.
        rerun: cells re-run on the host.
        seconds: wall time.
        quad_panels: the batch's rule: its quadrature panels.
        squarings: the batch's rule: the prefix scheme's squarings (None for the continuous one).
        damaged: the blocks marked finished that failed their checksum when this call began
            (block -> why), computed again.
    """

    path: str
    cells: int
    blocks: int
    computed: int
    skipped: int
    complete: bool
    valid: int
    invalid: int
    rerun: int
    seconds: float
    quad_panels: int | None
    squarings: int | None
    damaged: dict = dataclasses.field(default_factory=dict)


def run_sweep(
    spec,
    plan: SweepPlan,
    out,
    *,
    scheme=None,
    tips: bool = False,
    compare=None,
    compare_value=None,
    kappa_limit: float = 20.0,
    command: str = "",
    force: bool = False,
    max_chunks: int | None = None,
    progress: bool | None = None,
    devices=None,
    on_block=None,
) -> SweepReport:
    """Run (or resume) a sweep into the Zarr store `out`.

    Args:
        spec: the base `SceneSpec` (solve settings applied; its `[sweep]` table is not read
            here).
        plan: the `SweepPlan` (axes, zip, cells per block).
        out: the store's path. An existing store of the same sweep is resumed: its finished
            blocks are read back and checked against their checksums, and those intact are not
            computed again (a damaged or missing one is, and is named in the report's `damaged`);
            a store of another sweep is refused unless `force`. The fingerprint that tells them
            apart covers the scene, the comparison rod as read (a file it names included), the
            axes and every option.
        scheme: a scheme object or name (default the scene's `[solve] scheme`).
        tips: also store the tip path of every cell.
        compare, compare_value: the comparison rod (default the scene's `[compare]`; `"none"`).
        kappa_limit: the model's curvature limit.
        command: the command line, stored in the attributes.
        max_chunks: compute at most this many blocks in this call (then `complete` is False).
        progress: a tqdm bar (None: on a terminal), on process 0.
        devices: the devices to shard each block over (default `jax.devices()`).
        on_block: called as `on_block(j)` after block `j` is written (tests, monitoring).

    Returns:
        A `SweepReport`.

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import tempfile, os
        >>> from jaxrod.io import read_scene
        >>> from jaxrod.sweep import run_sweep, SweepPlan, parse_axis
        >>> spec = read_scene("fig5.4").replace_solve(points=20, frames=8)
        >>> plan = SweepPlan((parse_axis("drive.P=1.2,1.3"),), chunk=2)
        >>> out = os.path.join(tempfile.mkdtemp(), "p.zarr")
        >>> run_sweep(spec, plan, out, progress=False).valid
        2
    """
    from .._simulate import as_scheme
    from .._version import __version__

    t0 = time.perf_counter()
    process, processes = jax.process_index(), jax.process_count()
    builder = CellBuilder(spec, plan, compare, compare_value)
    solve = spec.solve
    scheme = as_scheme(solve["scheme"] if scheme is None else scheme)
    t = np.linspace(0.0, solve["t_end"], solve["frames"])
    # what the fluid does, in a medium: `jaxrod.propulsion` (the continuous scheme's: the prefix
    # scheme's frames are each prefix's own solution, not one rod's motion)
    medium_modes = (
        len(builder.reference.drive.modes)
        if builder.reference.medium is not None and scheme.name != "prefix"
        else None
    )
    variables = store_variables(builder.has_compare, tips, t.size, medium_modes)
    fingerprint = sweep_fingerprint(
        store_format=STORE_FORMAT,
        scene=spec.to_toml(),
        # what the comparison rod is, as read: a `[compare] rod = "cmp.toml"` file's content, so
        # editing that file makes another sweep (never a resume mixing old and new blocks)
        comparison=None
        if builder.reference_compare is None
        else builder.reference_compare.to_toml(),
        axes=plan.describe(),
        zip=plan.zip,
        chunk=plan.chunk,
        scheme=repr(scheme),
        tips=tips,
        compare=[compare, compare_value],
        kappa_limit=kappa_limit,
        version=__version__,
    )
    chunk = call_size(plan, scheme)  # a block's cells and room for the probe cells
    first = None  # block 0's outputs, computed with the probe cells
    if process == 0:
        resume = SweepStore.prepare(out, fingerprint, force=force)
        if not resume:
            rule, panels, squarings, first = choose_rule(
                builder, scheme, t, kappa_limit, tips, chunk, devices, first=plan.block_cells(0)
            )
            coords = {"xy": (("xy",), np.array(["x", "y"]))}
            if tips:
                coords["t"] = (("t",), t)
            attrs = {
                "fingerprint": fingerprint,
                "scene_toml": spec.to_toml(),
                "jaxrod_version": __version__,
                "command": command,
                "axes": plan.describe(),
                "zip": plan.zip,
                "chunk_cells": int(np.prod(plan.block_shape)),
                "chunk": int(plan.chunk),
                "scheme": scheme.name,
                "scheme_repr": repr(scheme),
                "quad_panels": panels,
                "squarings": squarings,
                "kappa_limit": kappa_limit,
                "frames": int(t.size),
                "t_end": float(solve["t_end"]),
                "points": int(solve["points"]),
                "comparison": None
                if builder.reference_compare is None
                else (builder.reference_compare.name),
                "conventions": "valid false: tip_distance, deviation, tip are NaN, motion empty, "
                "self_intersecting false; reason says why. Block j (chunk_done[j]) is written by "
                "process j % processes.",
            }
            SweepStore.create(out, plan, variables, attrs=attrs, coords=coords)
    _barrier("jaxrod-sweep-store", processes)
    store = SweepStore.open(out, plan)
    attrs = store.attrs
    rule = scheme
    if attrs.get("quad_panels") is not None:
        rule = rule.with_quadrature(panels=int(attrs["quad_panels"]))
    if attrs.get("squarings") is not None:
        rule = dataclasses.replace(rule, squarings=int(attrs["squarings"]))
    done, damaged = store.verify()  # finished blocks read back against their checksums
    _barrier("jaxrod-sweep-verified", processes)  # no process writes before all have read
    own = process_blocks(plan.n_blocks, process, processes, done)
    steps = max(len(process_blocks(plan.n_blocks, p, processes, done)) for p in range(processes))
    if max_chunks is not None:
        steps = min(steps, max(int(max_chunks), 0))
    runner = runner_for(rule, t, kappa_limit, tips, chunk, devices)
    bar = _bar(plan, done, False if process != 0 else progress)
    skipped = sum(1 for j in range(plan.n_blocks) if j % processes == process and done[j])
    n_valid = n_invalid = n_rerun = computed = 0
    try:
        for step in range(steps):
            j = own[step] if step < len(own) else None
            cells = plan.block_cells(j if j is not None else 0)
            scenes, comps, errors = builder.scenes(cells)
            if j == 0 and first is not None:
                res, first = first, None
            else:
                res = runner.batch((scenes, comps))
            if j is None:  # this process has no block left: it took part in the step only
                continue
            panels = np.full(len(cells), int(rule.quadrature.panels or 0))
            for i in range(len(cells)):
                if errors[i] is None and any(refinable(member(v, i)) for v in validities(res)):
                    one, p = runner.refine((member(scenes, i), member(comps, i)), panels[i])
                    _put(res, i, one)
                    panels[i] = p
                    n_rerun += 1
            vals = block_values(res, errors, panels, builder.has_compare, tips)
            store.write_block(j, vals)
            computed += 1
            n_valid += int(np.sum(vals["valid"]))
            n_invalid += int(np.sum(~vals["valid"]))
            if bar is not None:
                bar.update(len(cells))
            if on_block is not None:
                on_block(j)
    finally:
        if bar is not None:
            bar.close()
    _barrier("jaxrod-sweep-done", processes)
    done = store.done()
    return SweepReport(
        path=str(out),
        cells=plan.n_cells,
        blocks=plan.n_blocks,
        computed=computed,
        skipped=skipped,
        complete=bool(np.all(done)),
        valid=n_valid,
        invalid=n_invalid,
        rerun=n_rerun,
        seconds=time.perf_counter() - t0,
        quad_panels=attrs.get("quad_panels"),
        squarings=attrs.get("squarings"),
        damaged=damaged,
    )


def _put(res, i, one):
    """Replace member `i` of the block's outputs by a single cell's output (in place)."""
    flat, _ = jax.tree_util.tree_flatten(res)
    new, _ = jax.tree_util.tree_flatten(one)
    for a, b in zip(flat, new, strict=True):
        if isinstance(a, np.ndarray) and a.ndim:
            a[i] = b


def _bar(plan: SweepPlan, done, enabled):
    if enabled is False:
        return None
    from tqdm.auto import tqdm

    finished = sum(
        int(np.prod([s.stop - s.start for s in plan.block_slices(j)])) for j in np.flatnonzero(done)
    )
    return tqdm(
        total=plan.n_cells,
        initial=finished,
        unit="cell",
        desc="sweep",
        disable=None if enabled is None else not enabled,
        leave=False,
    )


def _barrier(name, processes):
    if processes > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
