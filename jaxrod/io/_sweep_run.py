r"""Running a sweep: every cell's scene (and comparison rod) simulated in vmapped, sharded blocks,
its numbers written to the Zarr store block by block.

Per cell (one compiled program for every block, see `jaxrod.ChunkedMap`): the scene and its
comparison rod at the sweep's frames and each cell's default points, then

- `valid`, `model_ok`, `max_abs_theta`, `max_abs_kappa`: from the validity report, with the
  rod-wide structure check ($R$, $\rho$, $B$ positive and finite on 513 points of $[0, L]$ and at
  the output points, as `jaxrod.check_structure` samples) folded into `valid`;
- `tip_distance`: the polyline length of the tip over all frames (`jaxrod.metrics.tip_distance`);
- `motion`: `"whipping"` when the tangent turns by at least $\pi$ along the rod at some time,
  else `"waving"` (`jaxrod.metrics.classify_motion`'s criterion);
- `self_intersecting`: a frame's centre-line crosses itself (`jaxrod.metrics.self_intersections`,
  on the host, only for cells whose tangent turns by $\pi$ or more: no other frame can cross);
- `deviation`, `compare_valid`: $\max_{s,t}|r - r_\text{compare}|/L$ and the comparison's validity;
- `tip` (with `tips=True`): the tip path `(t, xy)`; `quad_panels`; `reason`: why a cell is not
  `valid`/`model_ok` (empty otherwise).

Where `valid` is false the derived numbers are NaN (`tip_distance`, `deviation`, `tip`), `motion`
is empty and `self_intersecting` false: read them through `ds.where(ds.valid)`.

Panels: chosen once, from concrete runs (with automatic refinement) of the probe cells (the
corners of the grid and its centre), scene and comparison; a cell whose quadrature estimate
fails at that count is re-run alone on the host with doubled panels (up to 4 times), through the
same cell function. Prefix scheme: the squarings of the exponential are the most any cell needs
(a cheap pass over all cells). Both are stored in the attributes, so a resumed sweep computes
exactly what the interrupted one would have.

Processes (`jax.distributed`): the store's blocks are numbered in C order of the cells; process
`p` of `P` computes and writes the blocks `j` with `j % P == p`. Each step every process computes
one of its blocks (all together, one SPMD program over the mesh of every device); process 0
creates the store before the others open it.

Why this module is long: the per-cell function, the rule (panels, squarings), the host-side
refinement and the block loop with its resume and process logic must agree with one another.
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._sweep import CellBuilder, SweepPlan, process_blocks
from ._sweep_store import SweepStore, sweep_fingerprint

__all__ = ["SweepReport", "run_sweep"]

#: Panel doublings tried on the host for a cell the batch's panels do not resolve.
MAX_HOST_REFINEMENTS = 4
_GRID = 513  # as jaxrod.check_structure


@dataclasses.dataclass
class SweepReport:
    """What `run_sweep` did.

    Attributes:
        path: the store; cells: its cells; blocks: its blocks; computed: blocks computed by this
        call (this process); skipped: blocks already finished; complete: every block is finished;
        valid: valid cells among those this call computed; rerun: cells re-run on the host;
        seconds: wall time; quad_panels, squarings: the batch's rule.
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


def _cell_function(scheme, t, kappa_limit, tips):
    """The per-cell computation (pure): `(scene, compare) -> dict` of numbers and arrays."""
    from .. import simulate
    from ..metrics import path_length

    outputs = ("r", "theta", "tip")

    def structure_min(scene, s):
        rod = scene.rod
        grid = jnp.concatenate([jnp.linspace(0.0, rod.length, _GRID).astype(s.dtype), s])
        vals = [jax.vmap(f)(grid) for f in (rod.radius, rod.density, rod.bending_stiffness)]
        vals = jnp.concatenate([jnp.broadcast_to(v, grid.shape) for v in vals])
        return jnp.where(jnp.all(jnp.isfinite(vals)), jnp.min(vals), -jnp.inf)

    def run(scene, s):
        return simulate(
            scene, scheme, s=s, t=t, outputs=outputs, throw=False, kappa_limit=kappa_limit
        )

    def cell(pair):
        scene, compare = pair
        dtype = jnp.result_type(float)
        s = jnp.linspace(0.0, scene.rod.length, scene.settings.points + 1).astype(dtype)
        res = run(scene, s)
        theta = res.theta
        out = {
            "validity": res.validity,
            "structure_min": structure_min(scene, s),
            "tip_distance": path_length(res.tip),
            "turning": jnp.max(jnp.max(theta, axis=1) - jnp.min(theta, axis=1)),
            "r": res.r,
            "theta": theta,
        }
        if tips:
            out["tip"] = res.tip
        if compare is not None:
            rc = run(compare, s)
            dist = jnp.sqrt(jnp.sum((res.r - rc.r) ** 2, axis=-1))
            dist = jnp.where(jnp.isfinite(dist), dist, jnp.inf)
            out["deviation"] = jnp.max(dist) / scene.rod.length
            out["compare_validity"] = rc.validity
            out["compare_structure_min"] = structure_min(compare, s)
        return out

    return cell


def _member(tree, i):
    return jax.tree.map(lambda x: x[i] if eqx.is_array(x) else x, tree)


def _problems(validity, structure_min, label=""):
    out = []
    if not (np.isfinite(structure_min) and structure_min > 0):
        out.append(
            f"{label}the rod's structure is not positive and finite on [0, L]: min(R, rho, B) = "
            f"{float(structure_min):.6g}"
        )
    out += [label + p for p in validity.problems()]
    return out


class _Runner:
    """The compiled cell function of one sweep, and the host-side refinement of single cells."""

    def __init__(self, scheme, t, kappa_limit, tips, chunk, devices):
        from .._batch import ChunkedMap

        self.scheme, self.t, self.kappa_limit, self.tips = scheme, t, kappa_limit, tips
        self.batch = ChunkedMap(
            _cell_function(scheme, t, kappa_limit, tips), chunk, devices=devices
        )
        self._single = {}

    def single(self, panels):
        if panels not in self._single:
            scheme = self.scheme.with_quadrature(panels=panels)
            self._single[panels] = eqx.filter_jit(
                _cell_function(scheme, self.t, self.kappa_limit, self.tips)
            )
        return self._single[panels]

    def refine(self, pair, panels):
        """A cell run alone with doubled panels until its quadrature (and its comparison's) is
        resolved, or `MAX_HOST_REFINEMENTS` doublings; returns (output, panels)."""
        out, panels = None, int(panels)
        for _ in range(MAX_HOST_REFINEMENTS):
            panels *= 2
            out = jax.tree.map(np.asarray, self.single(panels)(pair))
            if all(_resolved(v) for v in _validities(out)):
                break
            if not all(bool(v.finite & v.ode_ok) for v in _validities(out)):
                break
        return out, panels


_RUNNERS: dict = {}


def _runner(scheme, t, kappa_limit, tips, chunk, devices):
    """A `_Runner`, reused by later sweeps of the same rule in this process (no recompilation)."""
    key = (repr(scheme), t.tobytes(), kappa_limit, tips, chunk, repr(devices))
    if key not in _RUNNERS:
        while len(_RUNNERS) >= 4:
            _RUNNERS.pop(next(iter(_RUNNERS)))
        _RUNNERS[key] = _Runner(scheme, t, kappa_limit, tips, chunk, devices)
    return _RUNNERS[key]


def _validities(out):
    vs = [out["validity"]]
    if "compare_validity" in out:
        vs.append(out["compare_validity"])
    return vs


def _resolved(v) -> bool:
    return bool(np.asarray(v.quad_error <= v.quad_tol))


def _refinable(v) -> bool:
    return (
        not _resolved(v) and bool(np.asarray(v.finite & v.ode_ok)) and float(v.max_abs_theta) < 1e3
    )


def _variables(has_compare, tips, frames):
    v = {
        "valid": (bool, ()),
        "model_ok": (bool, ()),
        "max_abs_theta": ("f8", ()),
        "max_abs_kappa": ("f8", ()),
        "tip_distance": ("f8", ()),
        "motion": ("<U8", ()),
        "self_intersecting": (bool, ()),
        "quad_panels": ("i4", ()),
        "reason": (str, ()),
    }
    if has_compare:
        v["deviation"] = ("f8", ())
        v["compare_valid"] = (bool, ())
    if tips:
        v["tip"] = ("f8", (("t", frames), ("xy", 2)))
    return v


def _block_values(out, errors, panels, has_compare, tips):
    """The store's variables for one block from the cell outputs (host side, NumPy)."""
    from ..metrics import WHIP_TURNING, self_intersections

    n = len(errors)
    v = out["validity"]
    ok = np.asarray(v.ok) & (np.asarray(out["structure_min"]) > 0)
    ok &= np.isfinite(np.asarray(out["structure_min"]))
    ok &= np.array([e is None for e in errors])
    model_ok = ok & np.asarray(v.max_abs_kappa <= v.kappa_limit)
    turning = np.asarray(out["turning"])
    whip = turning >= WHIP_TURNING
    crossing = np.zeros(n, bool)
    for i in np.flatnonzero(ok & whip):
        crossing[i] = bool(self_intersections(out["r"][i], out["theta"][i]))
    vals = {
        "valid": ok,
        "model_ok": model_ok,
        "max_abs_theta": np.asarray(v.max_abs_theta, float),
        "max_abs_kappa": np.asarray(v.max_abs_kappa, float),
        "tip_distance": np.where(ok, np.asarray(out["tip_distance"], float), np.nan),
        "motion": np.where(ok, np.where(whip, "whipping", "waving"), ""),
        "self_intersecting": crossing,
        "quad_panels": np.asarray(panels, np.int32),
    }
    reasons = []
    cok = np.ones(n, bool)
    if has_compare:
        cv = out["compare_validity"]
        cmin = np.asarray(out["compare_structure_min"])
        cok = np.asarray(cv.ok) & np.isfinite(cmin) & (cmin > 0)
        vals["compare_valid"] = cok & np.array([e is None for e in errors])
        vals["deviation"] = np.where(ok & cok, np.asarray(out["deviation"], float), np.nan)
    for i in range(n):
        if errors[i] is not None:
            reasons.append(errors[i])
            continue
        why = []
        if not model_ok[i] or (has_compare and not cok[i]):
            why = _problems(_member(v, i), out["structure_min"][i])
            if has_compare and not cok[i]:
                cv_i = _member(out["compare_validity"], i)
                why += _problems(cv_i, out["compare_structure_min"][i], "comparison rod: ")
        reasons.append("; ".join(why))
    vals["reason"] = np.asarray(reasons, dtype=object)
    if tips:
        vals["tip"] = np.where(ok[:, None, None], np.asarray(out["tip"], float), np.nan)
    return vals


def _choose_rule(builder, scheme, t, kappa_limit):
    """(scheme with panels and squarings fixed, panels, squarings) from the probe cells and a pass
    over every cell (prefix squarings)."""
    from .. import simulate
    from .._batch import ChunkedMap, squarings_needed

    plan = builder.plan
    panels = None
    q = scheme.quadrature
    if getattr(q, "panels", 0) is None:
        found = []
        for c in plan.probe_cells():
            values = {k: v[0] for k, v in plan.values([c]).items()}
            if builder.cell_error(values):
                continue
            try:
                sp = builder.cell_spec(values)
            except ValueError:
                continue
            scenes = [sp.build()]
            if builder.has_compare:
                scenes.append(builder._compare_spec(sp).build())
            for sc in scenes:
                res = simulate(
                    sc, scheme, t=t, outputs=("r", "tip"), throw=False, kappa_limit=kappa_limit
                )
                found.append(int(res.validity.quad_panels))
        panels = max(found) if found else 2
        scheme = scheme.with_quadrature(panels=panels)
    squarings = None
    if scheme.name == "prefix" and scheme.solver is None and scheme.squarings is None:
        local = jax.local_devices()[:1]
        need = ChunkedMap(
            lambda pair: tuple(squarings_needed(x) for x in pair if x is not None),
            plan.chunk,
            devices=local,
        )
        k = 0
        for start in range(0, plan.n_cells, need.chunk_size):
            cells = np.arange(start, min(plan.n_cells, start + need.chunk_size))
            scenes, comps, _ = builder.scenes(cells)
            for arr in need((scenes, comps)):
                arr = np.asarray(arr)
                k = max(k, int(np.max(np.where(np.isfinite(arr), arr, 24))))
        squarings = k
        scheme = dataclasses.replace(scheme, squarings=k)
    return scheme, panels, squarings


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
        out: the store's path. An existing store of the same sweep is resumed (finished blocks
            are not computed again); one of another sweep is refused unless `force`.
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
        >>> from jaxrod.io import read_scene, run_sweep, SweepPlan, parse_axis
        >>> spec = read_scene("fig5.4").replace_solve(points=20, frames=8)
        >>> plan = SweepPlan((parse_axis("drive.P=1.2,1.3"),), chunk=2)
        >>> out = os.path.join(tempfile.mkdtemp(), "p.zarr")
        >>> run_sweep(spec, plan, out, progress=False).valid
        2
    """
    import jaxrod

    from .._simulate import as_scheme

    t0 = time.perf_counter()
    process, processes = jax.process_index(), jax.process_count()
    builder = CellBuilder(spec, plan, compare, compare_value)
    solve = spec.solve
    scheme = as_scheme(solve["scheme"] if scheme is None else scheme)
    t = np.linspace(0.0, solve["t_end"], solve["frames"])
    variables = _variables(builder.has_compare, tips, t.size)
    fingerprint = sweep_fingerprint(
        scene=spec.to_toml(),
        axes=plan.describe(),
        zip=plan.zip,
        chunk=plan.chunk,
        scheme=repr(scheme),
        tips=tips,
        compare=[compare, compare_value],
        kappa_limit=kappa_limit,
        version=jaxrod.__version__,
    )
    if process == 0:
        resume = SweepStore.prepare(out, fingerprint, force=force)
        if not resume:
            rule, panels, squarings = _choose_rule(builder, scheme, t, kappa_limit)
            coords = {"xy": (("xy",), np.array(["x", "y"]))}
            if tips:
                coords["t"] = (("t",), t)
            attrs = {
                "fingerprint": fingerprint,
                "scene_toml": spec.to_toml(),
                "jaxrod_version": jaxrod.__version__,
                "command": command,
                "axes": plan.describe(),
                "zip": plan.zip,
                "chunk_cells": int(np.prod(plan.block_shape)),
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
    done = store.done()
    own = process_blocks(plan.n_blocks, process, processes, done)
    steps = max(len(process_blocks(plan.n_blocks, p, processes, done)) for p in range(processes))
    if max_chunks is not None:
        steps = min(steps, max(int(max_chunks), 0))
    chunk = int(np.prod(plan.block_shape))
    runner = _runner(rule, t, kappa_limit, tips, chunk, devices)
    bar = _bar(plan, done, False if process != 0 else progress)
    skipped = sum(1 for j in range(plan.n_blocks) if j % processes == process and done[j])
    n_valid = n_invalid = n_rerun = computed = 0
    try:
        for step in range(steps):
            j = own[step] if step < len(own) else None
            cells = plan.block_cells(j if j is not None else 0)
            scenes, comps, errors = builder.scenes(cells)
            res = runner.batch((scenes, comps))
            if j is None:  # this process has no block left: it took part in the step only
                continue
            panels = np.full(len(cells), int(rule.quadrature.panels or 0))
            for i in range(len(cells)):
                if errors[i] is None and any(_refinable(_member(v, i)) for v in _validities(res)):
                    one, p = runner.refine((_member(scenes, i), _member(comps, i)), panels[i])
                    _put(res, i, one)
                    panels[i] = p
                    n_rerun += 1
            vals = _block_values(res, errors, panels, builder.has_compare, tips)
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
