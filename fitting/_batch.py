r"""Batch fits: many targets, each fitted as `fitting.fit` would, per group of same-shaped
problems through the group's compiled programs: one after another (`schedule="sequential"`, the
default on CPU: each target's steps are its own) or as one vmapped optimisation
(`schedule="vmap"`, the default on accelerators; below).

A *member* is one start of one target. The members of a group (targets whose problems have the
same structure and array shapes: the same options and sampling) are stacked into one `Problem`
batch (its arrays, `length`, `period` and `P0` with a leading axis) and carried through the same
phases as a single fit (Adam, L-BFGS, Gauss–Newton polish) by one compiled, vmapped step per
phase (`optax_step`, `polish_step`), sharded over the devices. Early stopping is per member, by the
rules of a single fit (patience, rejections, a stalled line search): the host keeps each member's
counts and masks the members that have stopped, so they keep their values while the others go on;
a phase ends when every member has stopped or at its step limit (`early_stop`). A vmapped step
costs what its most expensive member costs (every member runs the longest line search of the
batch), which is why a stalled line search ends a member's phase at once, and why a stopped
member's line search accepts its first trial (`optax_step`'s `active`: frozen where its search
stalled, it would otherwise repeat that search of about 20 evaluations at every later step;
measured on `benchmarks.scale`'s 5 targets, the L-BFGS phase's last 21 steps took 2.4 s each
against 0.15-0.6 s). A group runs at the
largest quadrature panel count its targets need.

Progress is checkpointed per group (`DIR/.batch/<group>.npz`, named by its members' contents and
options, so a group resumes only its very members, each from its own state, whatever order the
targets are given in) and every finished target writes `DIR/<stem>-<hash>/batch.json`
(`member_folder`: unique by construction); rerunning the same batch skips finished targets and
resumes a group where it stopped. `DIR/batch.json` names the batch: another batch into the same DIR
is refused unless `force`.

Times: a target's `seconds` (its report's `optimisation.seconds` and its `summary.csv` row) and
`timings_s` are its own wall time in this call when its group runs sequentially (the group's
first target's holds the compilations), and its *group's* when vmapped, shared by every target of
the group (one vmapped optimisation runs them all; none has a time of its own, and the sum of the
rows' `seconds` over a group counts its time once per target): `timings_s` holds each phase's time
and `setup` (stacking the members, the final losses), and adds up to `seconds`. `info["batch"]`
says which.

*Sequential or vmapped* (measured in-process on two cores, three synthetic targets of the demo
rod with different radius shapes and noise, 15 points x 10 frames, 10 + 40 + 10 steps; one run
each): sequential 319 s in all (its first target 210 s, the next two 9.4 s and 7.4 s), vmapped
296 s (the group 209 s), the loop of single fits 453 s (one fit 186 s, its programs compiled
again for each target: they close over the problem); every target's loss the same in all three
to the 7 digits printed. With cheap steps the lockstep costs little; with a slow member (a hard
line search, a broken target) it costs that member's steps for every member (the issue's
measurement: 8x one fit), while sequential members cost their own. Hence sequential on CPU.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import io
import json
import math
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxrod.io import compiled_code_missing

from . import _initial, _problem
from ._fit import FitResult, _arrays_to_tree, _perturbed_start, _tree_to_arrays
from ._io import OUTPUT_NAMES as _OUTPUT_NAMES
from ._io import (
    OutputPathError,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    different_fit,
)
from ._optimisers import (
    default_adam,
    default_lbfgs,
    early_stop,
    linesearch_steps,
    lm_method_start,
    lm_method_step,
    make_objective,
    optax_init,
    optax_step,
    polish_init,
    polish_step,
)
from ._problem import FitConfig, FitConfigError, as_argument
from ._target import load_target

__all__ = ["BatchEntry", "expand_targets", "fit_batch", "write_summary"]

SUMMARY_COLUMNS = ("path", "stem", "status", "reason", "rms_fraction_of_L", "loss", "seconds")


@dataclasses.dataclass
class BatchEntry:
    """One target of a batch: where it is, what happened, and (when fitted) its numbers.

    Attributes:
        path, stem: the target file and its output folder's name (`DIR/<stem>/`, `member_folder`).
        status: `"ok"` or `"failed"`; reason: why it failed (empty when ok).
        row: the summary row (RMS as a fraction of L, the fitted parameters, standard errors).
        result: the `FitResult` (None when failed, or finished by an earlier run).
    """

    path: str
    stem: str
    status: str = "pending"
    reason: str = ""
    row: dict = dataclasses.field(default_factory=dict)
    result: FitResult | None = None


def expand_targets(items) -> list[str]:
    """Target paths from files, folders (their `*.npz`) and glob patterns, in order, once each."""
    out = []
    for item in items:
        item = os.fspath(item)
        if os.path.isdir(item):
            found = sorted(glob.glob(os.path.join(item, "*.npz")))
        elif any(c in item for c in "*?["):
            found = sorted(glob.glob(item))
        else:
            found = [item]
        if not found:
            raise FileNotFoundError(f"`{item}` matches no target .npz")
        out += found
    # once each file: `a.npz`, `./a.npz` and a symlink to it are one target
    seen: dict[str, str] = {}
    for p in out:
        seen.setdefault(os.path.realpath(p), os.path.abspath(p))
    return list(seen.values())


# the names a batch writes in DIR itself; no member folder can take one (`member_folder`)
SUMMARY_CSV, SUMMARY_ZARR, MARKER, CHECKPOINTS = (
    "summary.csv",
    "summary.zarr",
    "batch.json",
    ".batch",
)
RESERVED_NAMES = (SUMMARY_CSV, SUMMARY_ZARR, MARKER, CHECKPOINTS)
MEMBER_FILES = (*_OUTPUT_NAMES, "batch.json")


def member_folder(path) -> str:
    """The name of a target's output folder in DIR: its stem and a hash of its resolved path,
    `<stem>-<10 hex digits>`. Two targets (distinct files) never share one, whatever their names
    (`x/a/t.npz` and `y/a/t.npz`), and none is a name the batch writes itself (`RESERVED_NAMES`:
    none of them ends in a dash and ten hex digits)."""
    real = os.path.realpath(os.fspath(path))
    stem = os.path.splitext(os.path.basename(real))[0][:64]
    return f"{stem}-{hashlib.sha256(real.encode('utf-8', 'surrogateescape')).hexdigest()[:10]}"


def _stems(paths) -> list[str]:
    return [member_folder(p) for p in paths]


def _digest(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def _as_floats(problem):
    return dataclasses.replace(
        problem, length=float(problem.length), period=float(problem.period), P0=float(problem.P0)
    )


def _group_key(problem, params0) -> str:
    p = as_argument(dataclasses.replace(problem, quad_panels=0))
    shapes = [(np.shape(x), np.asarray(x).dtype.str) for x in jax.tree_util.tree_leaves(p)]
    pshapes = {k: np.shape(v) for k, v in params0.items()}
    return _digest(str(jax.tree_util.tree_structure(p)), shapes, pshapes)


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


#: The optimiser entry of `method="lm"`'s one phase in `_phases` (Levenberg–Marquardt on every
#: parameter, as `fitting.fit` runs it: `LevenbergMarquardt`).
LM = "lm"


def _phases(config: FitConfig):
    """(name, optimiser, steps, patience, max_rejects) of each phase, as `fitting.fit` runs them:
    the optimiser None for the Gauss–Newton polish, `LM` for `method="lm"`."""
    if config.method == "lm":
        return [("lm", LM, config.lm_steps, 3, 10)]
    out = [("adam", default_adam(config.adam_lr), config.adam_steps, config.patience, 30)]
    out.append(("lbfgs", default_lbfgs(), config.lbfgs_steps, config.patience, 30))
    if config.polish_steps > 0:
        out.append(("gauss-newton", None, config.polish_steps, 3, 6))
    return out


class _GroupFns:
    """The vmapped, jitted init/step of each phase, for problems of one structure."""

    def __init__(self, config: FitConfig, sharding):
        import optax

        self.sharding = sharding
        self.phases = []
        self.loss = eqx.filter_jit(eqx.filter_vmap(lambda p, x: p.loss(x)))

        def objective_of(problem):
            return make_objective(problem, config.method, config.inner_steps)

        # one compiled loss and gradient at the start of both optax phases (as `fitting.fit`
        # shares one); each phase's own start-up program is then only its optimiser's `init`
        value_and_grad = eqx.filter_jit(
            eqx.filter_vmap(
                lambda problem, params, inner: jax.value_and_grad(
                    objective_of(problem), has_aux=True
                )(params, inner)
            )
        )
        for name, opt, n, patience, rejects in _phases(config):
            if opt is LM:
                start = eqx.filter_jit(
                    eqx.filter_vmap(
                        lambda problem, params: lm_method_start(problem, params, 1e-3, jnp)
                    )
                )

                def init(problem, params, inner, start=start, phase=len(self.phases)):
                    # the phase's own step from fresh states (`lm_method_start`): no program
                    # of its own, as in `fitting.fit`
                    carry = start(problem, {**params, **inner})
                    active = jnp.ones(carry.fresh.shape, bool)
                    return self.phases[phase][2](problem, carry, active)

                def step(problem, carry, active):
                    return lm_method_step(problem, carry, config.inner_steps)

            elif opt is None:
                start = eqx.filter_jit(
                    eqx.filter_vmap(lambda p, inner, loss: polish_init(p, inner, 1e-3, loss))
                )

                def init(problem, params, inner, start=start):
                    return start(params, inner, self.loss(problem, {**params, **inner}))

                def step(problem, carry, active):
                    return polish_step(problem, carry)

            else:
                opt = optax.with_extra_args_support(opt)

                def fns(opt=opt):
                    def from_values(params, inner, out):
                        return optax_init(opt, lambda p, i: out, params, inner)

                    start = eqx.filter_jit(eqx.filter_vmap(from_values))

                    def init(problem, params, inner):
                        return start(params, inner, value_and_grad(problem, params, inner))

                    def step(problem, carry, active):
                        obj = objective_of(problem)
                        vg = jax.value_and_grad(obj, has_aux=True)
                        return optax_step(opt, obj, vg, carry, active)

                    return init, step

                init, step = fns()

            def masked(problem, carry, active, step=step):
                new = step(problem, carry, active)
                return jax.tree.map(lambda a, b: jnp.where(active, a, b), new, carry)

            self.phases.append(
                (
                    name,
                    init,
                    eqx.filter_jit(eqx.filter_vmap(masked)),
                    n,
                    patience,
                    rejects,
                )
            )

    def put(self, tree):
        if self.sharding is None:
            return tree
        return jax.tree.map(
            lambda x: jax.device_put(x, self.sharding) if eqx.is_array(x) else x, tree
        )


def _sharding(n_members: int, devices):
    devices = list(jax.local_devices() if devices is None else devices)
    if len(devices) <= 1 or n_members % len(devices):
        return None  # members not divisible over the devices: one device (no padding of fits)
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch"))


def _run_group(members, config, checkpoint, fns, progress, max_steps):
    """Optimise the stacked members of one group; returns (params list, losses, histories, info).

    `members`: list of (problem, params) (one per start of each target)."""
    problems = fns.put(_stack([as_argument(p) for p, _ in members]))
    current = _stack([p for _, p in members])
    n = len(members)
    state = {"phase": 0, "step": 0, "histories": [[] for _ in range(n)], "failed": [""] * n}
    carry = saved = None
    if checkpoint is not None and os.path.exists(checkpoint):
        with np.load(checkpoint, allow_pickle=False) as z:
            saved = {k: z[k] for k in z.files}
        state = json.loads(str(saved["meta"]))["state"]
        current = _arrays_to_tree(current, saved, "cur_")
    steps_now = 0
    stopped = False

    def save(extra=None):
        if checkpoint is None:
            return
        arrays = _tree_to_arrays(current, "cur_")
        if extra is not None:
            arrays.update(_tree_to_arrays(extra, "carry_"))
        buf = io.BytesIO()
        np.savez(buf, meta=np.asarray(json.dumps({"state": state})), **arrays)
        atomic_write_bytes(checkpoint, buf.getvalue())

    timings = {}
    while state["phase"] < len(fns.phases) and not stopped:
        name, vinit, vstep, n_max, patience, max_rejects = fns.phases[state["phase"]]
        t0 = time.perf_counter()
        split = [members[0][0].split({k: v for k, v in current.items()}, config.method)]
        outer, inner = split[0]
        carry = vinit(problems, outer, inner)
        if saved is not None and "carry_0" in saved:
            carry = _arrays_to_tree(carry, saved, "carry_")
        saved = None
        carry = fns.put(carry)
        loss = np.asarray(carry.loss)
        best = state.get("best") or [None] * n
        since = state.get("since") or [0] * n
        active = np.array([not f for f in state["failed"]])
        if state["step"] == 0:
            for i in np.flatnonzero(active & ~np.isfinite(loss)):
                state["failed"][i] = (
                    f"the loss at start is not finite ({loss[i]}); check the base scene or the "
                    "target's units"
                )
            active &= np.isfinite(loss)
        active &= np.array(state.get("active") or [True] * n, bool)
        while state["step"] < n_max and active.any():
            if max_steps is not None and steps_now >= max_steps:
                stopped = True
                break
            carry = vstep(problems, carry, jnp.asarray(active))
            loss = np.asarray(carry.loss)
            rejects = np.asarray(carry.rejects)
            ls = linesearch_steps(getattr(carry, "opt_state", None))
            ls = None if ls is None else np.asarray(ls)
            state["step"] += 1
            steps_now += 1
            for i in np.flatnonzero(active):
                state["histories"][i].append((name, float(loss[i])))
                best[i], since[i], stop = early_stop(
                    loss[i],
                    best[i],
                    since[i],
                    rtol=config.rtol,
                    patience=patience,
                    rejects=rejects[i],
                    max_rejects=max_rejects,
                    linesearch=None if ls is None else ls[i],
                )
                if stop:
                    active[i] = False
            if progress is not None:
                progress(name, state["step"], n_max, int(active.sum()), loss)
            state.update(best=best, since=since, active=[bool(a) for a in active])
            if state["step"] % 25 == 0:
                save(carry)
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0
        if stopped:
            break
        current = {**carry.params, **carry.inner}
        state.update(phase=state["phase"] + 1, step=0, best=None, since=None, active=None)
        save()
    if stopped:
        save(carry)
        return None
    losses = np.asarray(fns.loss(problems, current))
    params = [jax.tree.map(lambda x, i=i: np.asarray(x)[i], current) for i in range(n)]
    return params, losses, state["histories"], state["failed"], timings


def fit_batch(
    targets,
    out_dir,
    config: FitConfig | None = None,
    *,
    base_scene=None,
    base_spec=None,
    restart: bool = False,
    force: bool = False,
    pictures: bool = True,
    progress: bool | None = None,
    max_steps: int | None = None,
    devices=None,
    scene_path=None,
    schedule: str | None = None,
) -> list[BatchEntry]:
    """Fit every target (per group of same-shaped problems, sharing its compiled programs);
    write each target's outputs and `DIR/summary.csv` and `DIR/summary.zarr`.

    Args:
        targets: target paths, folders or glob patterns (`expand_targets`).
        out_dir: `DIR`: each target's `fit.toml`, `report.json`, plots in `DIR/<stem>/`.
        config: the `FitConfig` every target uses.
        base_scene, base_spec: what is not fitted (as for `fitting.fit` and its report).
        restart: ignore finished targets and checkpoints of an earlier run.
        force: replace the summary of a different batch (other targets, options or base scene)
            in `out_dir`; without it that is refused (`OutputPathError`), as a single fit refuses
            a folder holding a different fit.
        pictures: write the PNGs.
        progress: a tqdm bar per group (None: on a terminal).
        max_steps: stop each group after this many steps in this call (resume later).
        devices: devices to shard the members over (default this process's).
        scene_path: the base scene's file, if any: no output may replace it.
        schedule: `"vmap"` (a group's targets as one vmapped optimisation, in lockstep: every
            step costs its slowest member's), `"sequential"` (a group's targets one after
            another, each with its own line searches, through the same compiled programs: a
            vmap of its starts only), or None (default): `"sequential"` on CPU, where the
            lockstep makes the batch cost its slowest member's steps times its size
            (`SCHEDULES`), `"vmap"` on accelerators, where the members run side by side.

    Before any work `out_dir` is checked (`check_batch_out`): never a target or the base scene,
    never a file or an unwritable place, and no file a member writes may be an input.

    Raises:
        OutputPathError: a bad `out_dir`, or one holding a different batch (without `force`).

    Returns:
        One `BatchEntry` per target, in order (`status` `"pending"` for a group stopped by
        `max_steps`).
    """

    config = FitConfig() if config is None else config
    schedule = default_schedule(devices) if schedule is None else schedule
    if schedule not in SCHEDULES:
        raise FitConfigError(f"`schedule` must be one of {SCHEDULES}, got {schedule!r}.")
    paths = expand_targets(targets)
    out_dir = check_batch_out(out_dir, paths, scene_path)
    entries = [BatchEntry(p, s) for p, s in zip(paths, _stems(paths), strict=True)]
    base_digest = None
    if base_scene is not None:
        base_digest = _digest(
            [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(base_scene)],
            str(jax.tree_util.tree_structure(base_scene)),
        )
    loaded = []
    for e in entries:
        try:
            target = load_target(e.path)
        except (ValueError, OSError) as err:
            e.status, e.reason = "failed", f"malformed target: {err}"
            loaded.append((e, None, _digest("malformed", str(err))))
            continue
        # a member's identity: its content and the options, never its place in the batch
        loaded.append((e, target, _digest(target.digest, config.as_dict(), base_digest)))
    batch_fingerprint = _digest(sorted((os.path.realpath(e.path), f) for e, _, f in loaded))
    _claim(out_dir, batch_fingerprint, force=force)
    groups: dict[str, list] = {}
    for e, target, fingerprint in loaded:
        if target is None:
            continue
        folder = os.path.join(out_dir, e.stem)
        done = os.path.join(folder, "batch.json")
        if not restart and os.path.exists(done):
            with open(done, encoding="utf-8") as fh:
                prev = json.load(fh)
            if prev.get("fingerprint") == fingerprint:
                e.status, e.reason, e.row = prev["status"], prev["reason"], prev["row"]
                continue
        try:
            problem, params0, info = _initial.build_problem(target, config, base_scene)
        except (ValueError, RuntimeError) as err:
            if compiled_code_missing(err):  # not the target's fault: `guarded` reruns the batch
                raise
            e.status, e.reason = "failed", f"cannot set up the fit: {err}"
            _finish(e, folder, fingerprint)
            continue
        key = _group_key(problem, params0)
        groups.setdefault(key, []).append((e, target, problem, params0, info, fingerprint))
    for key, items in groups.items():
        # the members in an order of their own (content and options, then path), and the
        # checkpoint named by them: a group resumes only its very members, in whatever order the
        # targets were given, each from its own state
        items.sort(key=lambda item: (item[5], os.path.realpath(item[0].path)))
        key = _digest(key, [(item[5], os.path.realpath(item[0].path)) for item in items])
        panels = max(int(p.quad_panels) for _, _, p, _, _, _ in items)
        for idx, item in enumerate(items):
            items[idx] = (*item[:2], dataclasses.replace(item[2], quad_panels=panels), *item[3:])
        # one set of compiled programs per group: its shapes are its members' (the starts of
        # one target when sequential, of all its targets when vmapped)
        per_run = config.starts if schedule == "sequential" else config.starts * len(items)
        fns = _GroupFns(config, _sharding(per_run, devices))
        runs = [items] if schedule == "vmap" else [[item] for item in items]
        for run in runs:
            run_key = key if schedule == "vmap" else _digest(key, run[0][5])
            _run_targets(
                run, len(items), run_key, config, fns, out_dir, restart, progress, max_steps,
                base_spec, pictures, schedule,
            )  # fmt: skip
    write_summary(entries, out_dir)
    return entries


#: How a group's targets are run (`fit_batch`'s `schedule`).
SCHEDULES = ("sequential", "vmap")


def default_schedule(devices=None) -> str:
    """`"sequential"` where the devices are CPUs (a lockstep vmap costs its slowest member's
    line searches at every step), else `"vmap"`."""
    devices = list(jax.local_devices() if devices is None else devices)
    return "sequential" if all(d.platform == "cpu" for d in devices) else "vmap"


def _run_targets(
    run, group_size, key, config, fns, out_dir, restart, progress, max_steps, base_spec, pictures,
    schedule,
):  # fmt: skip
    """Fit the targets of `run` (all of a group when vmapped, one when sequential) through the
    group's compiled `fns`, and write each one's outputs; their entries are updated."""
    from tqdm.auto import tqdm

    from . import _report

    items = run  # the targets fitted together here (one when sequential)
    t0 = time.perf_counter()
    members, owners = [], []
    for idx, (e, target, problem, params0, info, _) in enumerate(items):
        for k in range(config.starts):
            p = (
                dict(params0)
                if k == 0
                else _perturbed_start(problem, params0, target, k, config.seed)
            )
            members.append((problem, {kk: jnp.asarray(v) for kk, v in p.items()}))
            owners.append(idx)
    ckpt = os.path.join(out_dir, ".batch", f"{key[:16]}.npz")
    if restart and os.path.exists(ckpt):
        os.remove(ckpt)
    os.makedirs(os.path.dirname(ckpt), exist_ok=True)
    total = sum(n for _, _, n, _, _ in _phases(config))
    bar = tqdm(
        total=total,
        desc=f"fit batch ({len(items)} targets)" if len(items) > 1 else f"fit {items[0][0].stem}",
        unit="step",
        leave=False,
        disable=(not progress) if progress is not None else None,
    )

    def tick(name, step, n_max, active, loss, bar=bar):
        bar.update(1)
        bar.set_postfix(phase=name, active=active)

    out = _run_group(members, config, ckpt, fns, tick, max_steps)
    bar.close()
    if out is None:
        return  # stopped by max_steps: the entries stay pending
    params, losses, histories, failed, timings = out
    seconds = time.perf_counter() - t0
    for idx, (e, target, problem, params0, info, fingerprint) in enumerate(items):
        mine = [m for m, o in enumerate(owners) if o == idx]
        ok = [m for m in mine if not failed[m] and np.isfinite(losses[m])]
        folder = os.path.join(out_dir, e.stem)
        if not ok:
            e.status = "failed"
            e.reason = failed[mine[0]] or "the loss is not finite at the end of every start"
            _finish(e, folder, fingerprint)
            continue
        best = min(ok, key=lambda m: losses[m])
        res = _result(
            problem,
            params[best],
            losses[best],
            params,
            losses,
            histories,
            mine,
            info,
            seconds,
            target,
            config,
            timings,
            group_size,
            schedule,
        )
        res.info["best_start"] = mine.index(best)
        try:
            _report.write_outputs(res, folder, base_spec=base_spec, pictures=pictures)
        except Exception as err:  # noqa: BLE001 - one target's report must not stop the rest
            if compiled_code_missing(err):
                raise
            e.status, e.reason = "failed", f"writing the outputs failed: {err!r}"
            _finish(e, folder, fingerprint)
            continue
        e.status, e.result = "ok", res
        e.row = _row(res, folder)
        _finish(e, folder, fingerprint)
    if os.path.exists(ckpt):
        os.remove(ckpt)


def _result(
    problem,
    best_params,
    best_loss,
    params,
    losses,
    histories,
    mine,
    info,
    seconds,
    target,
    config,
    timings,
    group_size,
    schedule,
):
    problem = _as_floats(problem)
    best_params = {k: jnp.asarray(v) for k, v in best_params.items()}
    starts = [
        {
            "loss": float(losses[m]),
            "history": [tuple(h) for h in histories[m]],
            "params": {k: jnp.asarray(v) for k, v in params[m].items()},
        }
        for m in mine
    ]
    info = dict(info)
    # the group's wall time, shared by its targets: the phases and the rest add up to `seconds`
    info["timings_s"] = {"setup": max(seconds - sum(timings.values()), 0.0), **timings}
    if schedule == "vmap":
        info["batch"] = (
            f"vmapped with the other targets of its group ({group_size} in all): `seconds` and "
            "`timings_s` are the group's wall time, shared by them"
        )
    else:
        info["batch"] = (
            f"fitted alone, through the compiled programs its group shares ({group_size} "
            "target(s)): `seconds` and `timings_s` are its own wall time (the group's first "
            "target's holds the compilations)"
        )
    return FitResult(
        problem=problem,
        params=best_params,
        loss=float(best_loss),
        rms=problem.length * math.sqrt(max(float(best_loss), 0.0)),
        starts=starts,
        info=info,
        seconds=seconds,
        complete=True,
        target=target,
        config=config,
        traces={},
    )


def _row(res: FitResult, folder: str) -> dict:
    with open(os.path.join(folder, "report.json"), encoding="utf-8") as fh:
        report = json.load(fh)
    names = report["identifiability"]["parameter_names"]
    se = report["identifiability"]["standard_errors_natural_units"]
    # the order of the report's names: the fitted keys sorted (as `ravel_pytree` orders them)
    values = _problem.flatten(res.params, sorted(k for k in _problem.FIT_NAMES if k in res.params))
    row = {
        "rms_fraction_of_L": report["rms"]["fraction_of_L"],
        "loss": res.loss,
        "seconds": res.seconds,
    }
    for name, v in zip(names, values, strict=False):
        row[name] = float(v)
        row[f"se({name})"] = se.get(name)
    return row


def _finish(e: BatchEntry, folder: str, fingerprint: str) -> None:
    os.makedirs(folder, exist_ok=True)
    atomic_write_text(
        os.path.join(folder, "batch.json"),
        json.dumps(
            {
                "fingerprint": fingerprint,
                "status": e.status,
                "reason": e.reason,
                "row": e.row,
                "path": e.path,
            },
            indent=1,
            default=float,
        ),
    )


def check_batch_out(out_dir, paths, scene_path=None) -> str:
    """Resolve a batch's `--out DIR` and refuse it, as a single fit's is refused
    (`OutputPathError`), if it is a target or the base scene, a file, or cannot be written, or if
    any file the batch writes (the summary, each member's folder and files) would replace an
    input. Returns the resolved folder."""
    avoid = [(f"the target {p}", p) for p in paths]
    avoid.append(("the base scene (`--scene`)", scene_path))
    out = os.fspath(check_output_dir(out_dir, "--out", avoid=avoid, names=(SUMMARY_CSV, MARKER)))
    for name in (SUMMARY_ZARR, CHECKPOINTS):  # folders the batch replaces whole
        inside = os.path.join(out, name)
        for label, p in avoid:
            if p is not None and os.path.realpath(p).startswith(inside + os.sep):
                raise OutputPathError(
                    "--out", out_dir, f"{name} in it would be replaced, and it holds {label}"
                )
    if os.path.isdir(out):  # a folder yet to be made holds nothing a member could replace
        for p in paths:
            check_output_dir(
                os.path.join(out, member_folder(p)), "--out", avoid=avoid, names=MEMBER_FILES
            )
    return out


def _claim(out_dir: str, fingerprint: str, *, force: bool) -> None:
    """Mark `out_dir` as this batch's (`DIR/batch.json`), refusing one that holds a different
    batch's summary unless `force` (which removes that summary and its checkpoints)."""
    import shutil

    marker = os.path.join(out_dir, MARKER)
    present = [
        n for n in (MARKER, SUMMARY_CSV, SUMMARY_ZARR) if os.path.lexists(os.path.join(out_dir, n))
    ]
    if present:
        why = f"{', '.join(present)} but no {MARKER} to tell which batch they are from"
        if MARKER in present:
            try:
                with open(marker, encoding="utf-8") as fh:
                    earlier = json.load(fh).get("fingerprint")
            except (OSError, ValueError, AttributeError) as err:
                earlier, why = None, f"its {MARKER} cannot be read ({err})"
            else:
                why = "its batch.json is of other targets, other options or another base scene"
            if earlier == fingerprint:
                return
        if not force:
            raise different_fit(out_dir, why)
        print(f"replacing the earlier batch in {out_dir} (--force): {why}")
        for name in (SUMMARY_CSV, MARKER):
            path = os.path.join(out_dir, name)
            if os.path.isfile(path) or os.path.islink(path):
                os.unlink(path)
        for name in (SUMMARY_ZARR, CHECKPOINTS):
            path = os.path.join(out_dir, name)
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path)
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_text(
        marker, json.dumps({"format": "jaxrod-fit-batch/1", "fingerprint": fingerprint})
    )


def write_summary(entries, out_dir) -> None:
    """`DIR/summary.csv` (one row per target) and the same as `DIR/summary.zarr` (dimension
    `target`; `xarray.open_zarr` opens it)."""
    import csv

    import zarr

    extra = list(dict.fromkeys(k for e in entries for k in e.row if k not in SUMMARY_COLUMNS))
    columns = list(SUMMARY_COLUMNS) + extra
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns)
    w.writeheader()
    for e in entries:
        w.writerow(
            {
                "path": e.path,
                "stem": e.stem,
                "status": e.status,
                "reason": e.reason,
                **{k: e.row.get(k) for k in columns[4:]},
            }
        )
    atomic_write_text(os.path.join(out_dir, SUMMARY_CSV), buf.getvalue())
    path = os.path.join(out_dir, SUMMARY_ZARR)
    g = zarr.open_group(path, mode="w", zarr_format=2)
    n = len(entries)

    def put(name, values, dtype):
        arr = g.create_array(
            name,
            shape=(n,),
            chunks=(max(n, 1),),
            dtype=dtype,
            fill_value=np.nan if dtype == "f8" else None,
            attributes={"_ARRAY_DIMENSIONS": ["target"]},
        )
        arr[...] = np.asarray(values, dtype=object if dtype is str else dtype)

    put("target", np.arange(n), "i8")
    for name in ("path", "stem", "status", "reason"):
        put(name, [getattr(e, name) for e in entries], str)
    for name in columns[4:]:
        vals = [e.row.get(name) for e in entries]
        put(name, [np.nan if v is None else float(v) for v in vals], "f8")
    zarr.consolidate_metadata(path)


def is_batch(items) -> bool:
    """Whether `jaxrod fit` arguments ask for a batch: several, a folder, or a glob pattern."""
    return len(items) > 1 or any(os.path.isdir(i) or any(c in i for c in "*?[") for i in items)


def main_batch(args, config, base_spec, base_scene) -> int:
    """`jaxrod fit A.npz B.npz ... --out DIR` (called by `fitting.cli.main`). Exit status: 0 every
    target fitted; 1 some failed (see summary.csv); 2 bad input; 4 stopped by `--max-steps`."""
    import sys

    if not args.out:
        print("jaxrod fit: error: a batch of targets needs `--out DIR`", file=sys.stderr)
        return 2
    from jaxrod.io import scene_file

    scene_path = scene_file(args.scene) if args.scene else None
    try:
        check_batch_out(args.out, expand_targets(args.target), scene_path)
    except (FileNotFoundError, OutputPathError) as err:
        print(f"jaxrod fit: error: {err}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        entries = fit_batch(
            args.target,
            args.out,
            config,
            base_scene=base_scene,
            base_spec=base_spec,
            restart=args.restart,
            force=args.force,
            pictures=not args.no_plots,
            progress=False if args.no_progress else None,
            max_steps=args.max_steps,
            scene_path=scene_path,
            schedule=args.batch_schedule,
        )
    except OutputPathError as err:
        print(f"jaxrod fit: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"jaxrod fit: interrupted; progress saved in {args.out} (run again to resume)",
            file=sys.stderr,
        )
        return 130
    counts = {s: sum(e.status == s for e in entries) for s in ("ok", "failed", "pending")}
    for e in entries:
        rms = e.row.get("rms_fraction_of_L")
        tail = f"RMS {rms:.3%} of L" if rms is not None else e.reason
        print(f"  {e.status:7s} {e.stem}: {tail}")
    print(
        f"fit batch: {len(entries)} targets, {counts['ok']} ok, {counts['failed']} failed"
        + (f", {counts['pending']} pending" if counts["pending"] else "")
        + f", {time.perf_counter() - t0:.1f} s; wrote {args.out}/summary.csv, summary.zarr"
    )
    if counts["pending"]:
        return 4
    return 1 if counts["failed"] else 0
