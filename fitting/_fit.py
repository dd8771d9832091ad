"""`fitting.fit`: several starts, Adam then L-BFGS (or Levenberg–Marquardt on everything,
`method="lm"`), early stopping, a progress bar, and checkpoint/resume."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

import jaxrod
from jaxrod.io import atomic_write_bytes

from . import _initial, _problem
from ._optimisers import (
    Carry,
    GaussNewtonPolish,
    LevenbergMarquardt,
    Stepper,
    default_adam,
    default_lbfgs,
    early_stop,
    linesearch_steps,
    loss_program,
)
from ._problem import FitConfig, Problem
from ._target import Target, load_target

_CACHE: dict = {}  # build key -> (problem, params0, info, steppers, polish, optimizers)


class FitError(RuntimeError):
    """The fit could not proceed (non-finite start, a checkpoint of another problem, ...)."""


@dataclasses.dataclass
class FitResult:
    """What `fit` returns.

    Attributes:
        problem: the nondimensional `Problem`.
        params: the best parameters (a dict; see `fitting._problem`).
        loss: their loss (weighted mean squared distance, in units of L^2).
        rms: RMS distance in data units (L * sqrt(loss)).
        starts: per start, a dict with `loss`, `params`, `history` (list of (phase, loss)).
        info: where L, the period, the modes came from; options resolved.
        seconds: wall time of this call (compilation included).
        complete: False when stopped by `max_steps` (resume by calling `fit` again).
        target: the `Target`.
        config: the `FitConfig`.
        traces: how often each phase's compiled step was traced in this call (compile-once
            evidence: at most 1, and 0 where an earlier call compiled it for a problem of the
            same structure; the programs take the problem as an argument).
        value_and_grad: the compiled `(outer, inner) -> ((loss, inner*), grad)` of the optax phases.
        steppers: the phases' `Stepper`s (their compiled `step`s), in order.
    """

    problem: Problem
    params: dict
    loss: float
    rms: float
    starts: list
    info: dict
    seconds: float
    complete: bool
    target: Target
    config: FitConfig
    traces: dict
    value_and_grad: object = None
    steppers: list = dataclasses.field(default_factory=list)

    @property
    def history(self) -> list:
        return [h for st in self.starts for h in st["history"]]

    def scene(self, settings: jaxrod.Settings | None = None) -> jaxrod.Scene:
        """The fitted scene in data units (the base angle is `self.base_angle`)."""
        return self.problem.scene_data(self.params, settings)

    @property
    def base_angle(self) -> float:
        return float(self.problem.angle(self.params))


def _tree_to_arrays(tree, prefix: str) -> dict:
    leaves = jax.tree_util.tree_leaves(tree)
    return {f"{prefix}{i}": np.asarray(x) for i, x in enumerate(leaves)}


def _arrays_to_tree(like, arrays: dict, prefix: str):
    leaves, treedef = jax.tree_util.tree_flatten(like)
    new = [
        jnp.asarray(arrays[f"{prefix}{i}"], dtype=jnp.asarray(x).dtype)
        for i, x in enumerate(leaves)
    ]
    return jax.tree_util.tree_unflatten(treedef, new)


def _fingerprint(target: Target, config: FitConfig, base_scene, optimizers) -> str:
    h = hashlib.sha256()
    h.update(target.digest.encode() or repr(target.t.tobytes()[:64]).encode())
    h.update(json.dumps(config.as_dict(), sort_keys=True, default=str).encode())
    if base_scene is not None:
        leaves, treedef = jax.tree_util.tree_flatten(base_scene)
        h.update(str(treedef).encode())
        for leaf in leaves:
            h.update(np.asarray(leaf).tobytes())
    h.update(repr([type(o).__name__ for o in optimizers]).encode())
    return h.hexdigest()


def fingerprint(
    target: Target,
    config: FitConfig | None = None,
    *,
    base_scene: jaxrod.Scene | None = None,
    optimizers: tuple[optax.GradientTransformation, ...] | None = None,
) -> str:
    """What a checkpoint of `fit(target, config, base_scene=..., optimizers=...)` belongs to: the
    target file's bytes, every option, the base scene and the optimisers' kinds (SHA-256, hex).

    `fit` resumes only from a checkpoint with the same fingerprint; `jaxrod fit` uses it to tell
    an earlier run of the same fit (resumed) from a different one (refused unless `--force`).
    """
    config = FitConfig() if config is None else config
    if optimizers is None:
        optimizers = _default_optimizers(config)
    return _fingerprint(target, config, base_scene, tuple(optimizers))


def _default_optimizers(config: FitConfig) -> tuple:
    """Adam then L-BFGS; none for `method="lm"` (its one phase is Levenberg–Marquardt)."""
    if config.method == "lm":
        return ()
    return (default_adam(config.adam_lr), default_lbfgs())


def read_checkpoint(path: str | os.PathLike) -> dict:
    """A checkpoint's metadata: `fingerprint`, `state` (`start`, `phase`, `phase_step`, ...) and
    `steps` (how many optimisation steps it holds). Raises `FitError` if it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
        state = meta["state"]
        meta["steps"] = sum(len(s["history"]) for s in state["starts"]) + state.get(
            "current_steps", 0
        )
    except Exception as err:  # noqa: BLE001 - any failure to read means: not a usable checkpoint
        raise FitError(f"checkpoint {os.fspath(path)!r} cannot be read ({err}).") from err
    return meta


def _perturbed_start(problem: Problem, params0: dict, target: Target, k: int, seed: int) -> dict:
    rng = np.random.default_rng([seed, k])
    p = {key: np.array(v, dtype=float) for key, v in params0.items()}
    if "radius" in p:
        if problem.radius_family == "logspline":
            p["radius"] = p["radius"] + rng.normal(0, 0.3) + rng.normal(0, 0.1, p["radius"].shape)
        else:
            p["radius"] = p["radius"] + rng.normal(0, 0.15, p["radius"].shape)
    if "stiffness" in p:
        p["stiffness"] = p["stiffness"] + rng.normal(0, 0.5)
    if "drag" in p:
        p["drag"] = p["drag"] + rng.normal(0, 0.5)
    if "P" in p:
        p["P"] = p["P"] + rng.normal(0, 0.03)
    if "angle" in p:
        p["angle"] = p["angle"] + rng.normal(0, 0.1)
    if "base" in p:
        p["base"] = p["base"] + rng.normal(0, 0.01, 2)
    p = {key: jnp.asarray(v) for key, v in p.items()}
    return _initial.initial_linear(problem, p, target)


def fit(
    target: Target | str | os.PathLike,
    config: FitConfig | None = None,
    *,
    base_scene: jaxrod.Scene | None = None,
    optimizers: tuple[optax.GradientTransformation, ...] | None = None,
    phase_steps: tuple[int, ...] | None = None,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = True,
    max_steps: int | None = None,
    checkpoint_every: int = 25,
    progress: bool | None = None,
) -> FitResult:
    """Fit a rod to an observed path.

    Args:
        target: a `Target` or the path of a target `.npz`.
        config: a `FitConfig` (what is fitted, modes, scheme, method, starts, steps, ...).
        base_scene: everything not fitted (structure, E, rho, modes' m, settings); default: a rod
            in the regime where R(s) matters (see `fitting._problem.default_base_scene`).
        optimizers: any `optax.GradientTransformation`s, run one after the other from each start
            (default: Adam with gradient clipping, then `optax.lbfgs()`).
        phase_steps: the maximal number of steps of each optimiser (default
            `(config.adam_steps, config.lbfgs_steps)`).
        checkpoint: a `.npz` path: progress is saved there (atomically) every `checkpoint_every`
            steps, and a later call with the same problem resumes from it.
        resume: use an existing checkpoint of the same problem (a checkpoint of another problem is
            an error; pass `resume=False` to start over).
        max_steps: stop after this many steps in this call (the result has `complete=False`).
        progress: show a tqdm progress bar (None: only on a terminal).

    Returns:
        A `FitResult`.

    Example:
        >>> import fitting  # doctest: +SKIP
        >>> cfg = fitting.FitConfig(fit=("radius", "gamma", "delta"))  # doctest: +SKIP
        >>> res = fitting.fit("target.npz", cfg)  # doctest: +SKIP
        >>> res.rms  # doctest: +SKIP
    """
    t_start = time.perf_counter()
    if not isinstance(target, Target):
        target = load_target(target)
    config = FitConfig() if config is None else config
    default_opts = optimizers is None
    if config.method == "lm" and (optimizers is not None or phase_steps is not None):
        raise ValueError(
            "`optimizers` and `phase_steps` do not apply to method='lm' (its one phase is "
            "Levenberg–Marquardt of at most `FitConfig.lm_steps` steps); got "
            f"optimizers={optimizers!r}, phase_steps={phase_steps!r}."
        )
    if optimizers is None:
        optimizers = _default_optimizers(config)
        names = ["adam", "lbfgs"][: len(optimizers)]
        steps_per_phase = list(
            (config.adam_steps, config.lbfgs_steps)[: len(optimizers)]
            if phase_steps is None
            else phase_steps
        )
    else:
        optimizers = tuple(optimizers)
        names = [f"opt{i}" for i in range(len(optimizers))]
        if phase_steps is None:
            raise ValueError("`phase_steps` must be given with custom `optimizers`.")
        steps_per_phase = list(phase_steps)
    if len(steps_per_phase) != len(optimizers):
        raise ValueError(
            f"`phase_steps` has {len(steps_per_phase)} entries for {len(optimizers)} optimizers."
        )
    fp = _fingerprint(target, config, base_scene, optimizers)
    # what the compiled functions depend on (not the step counts, starts or seed)
    build_keys = (
        "fit",
        "radius_family",
        "knots",
        "modes",
        "scheme",
        "amplitude",
        "on",
        "method",
        "inner_steps",
        "max_points",
        "quad_panels",
        "adam_lr",
    )
    build_config = FitConfig(**{k: getattr(config, k) for k in build_keys})
    cache_key = _fingerprint(target, build_config, base_scene, optimizers) + (
        "" if default_opts else f"-{id(optimizers)}"
    )
    cached = _CACHE.get(cache_key)
    if cached is None:
        problem, params0, info = _initial.build_problem(target, config, base_scene)
        # one compiled loss+gradient for every optimiser (`Stepper`'s programs are shared)
        steppers = [Stepper(problem, config.method, opt, config.inner_steps) for opt in optimizers]
        if config.method == "lm":
            polish = LevenbergMarquardt(problem, inner_steps=config.inner_steps)
        else:
            polish = GaussNewtonPolish(problem)
        while len(_CACHE) >= 3:  # keep a few problems' compiled functions, not every one's
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[cache_key] = (problem, params0, info, steppers, polish, optimizers)
    else:
        problem, params0, info, steppers, polish, _ = cached
    info = copy.deepcopy(info)
    steppers = list(steppers)
    patience = [config.patience] * len(optimizers)
    max_rejects = [30] * len(optimizers)
    if config.method == "lm":
        # Levenberg–Marquardt on everything from the data-driven start: it ends when 3 steps
        # in a row improve the loss by less than `rtol`, or 10 in a row are rejected (the
        # damping grown by 1e10: no step of this linearisation lowers the loss)
        steppers.append(polish)
        names.append("lm")
        steps_per_phase.append(config.lm_steps)
        patience.append(3)
        max_rejects.append(10)
    elif config.polish_steps > 0:
        steppers.append(polish)
        names.append("gauss-newton")
        steps_per_phase.append(config.polish_steps)
        patience.append(3)
        max_rejects.append(6)

    traces_before = [_num_traces(st.program) for st in steppers]

    # ---- resumable state
    state = {"start": 0, "phase": 0, "phase_step": 0, "best": None, "since": 0, "starts": []}
    carry = None
    current = None  # params at the beginning of the current phase
    saved = None
    if checkpoint is not None and resume and os.path.exists(checkpoint):
        with np.load(checkpoint, allow_pickle=False) as z:
            saved = {k: z[k] for k in z.files}
        meta = json.loads(str(saved["meta"]))
        if meta["fingerprint"] != fp:
            raise FitError(
                f"checkpoint {os.fspath(checkpoint)!r} belongs to another problem (target, options "
                "or base scene differ); delete it or pass resume=False / --restart."
            )
        state = meta["state"]
        info["resumed_from_step"] = sum(len(s["history"]) for s in state["starts"]) + state.get(
            "current_steps", 0
        )

    keys = list(params0.keys())
    total = config.starts * sum(steps_per_phase)
    bar = tqdm(
        total=total,
        disable=(not progress) if progress is not None else None,
        leave=False,
        desc="fit",
        unit="step",
    )
    done_steps = sum(len(s["history"]) for s in state["starts"])
    bar.update(min(done_steps + state.get("current_steps", 0), total))
    steps_this_call = 0
    history_current = [tuple(h) for h in state.get("current_history", [])]  # JSON gave lists

    # A checkpoint must hold a state the loop can continue from exactly. The loop's variables are
    # updated one after another (a step, then its history, then the early-stopping counters), so
    # a Ctrl-C can land between two of them: what is saved is therefore never the live variables
    # but `last`, a snapshot taken where they agree (before each step, after each phase and start).
    def snapshot():
        return {
            "carry": carry,
            "current": current,
            "state": {**state, "starts": list(state["starts"])},
            "history": list(history_current),
        }

    def save(snap):
        if checkpoint is None or snap is None:
            return
        arrays = {}
        if snap["carry"] is not None:
            arrays.update(_tree_to_arrays(snap["carry"], "carry_"))
        if snap["current"] is not None:
            arrays.update(_tree_to_arrays(snap["current"], "cur_"))
        starts = snap["state"]["starts"]
        for i, st in enumerate(starts):
            arrays.update(_tree_to_arrays(st["params"], f"s{i}_"))
        st_meta = dict(snap["state"])
        st_meta["starts"] = [{"loss": s["loss"], "history": s["history"]} for s in starts]
        st_meta["current_history"] = snap["history"]
        st_meta["current_steps"] = len(snap["history"])
        meta = {"fingerprint": fp, "state": st_meta, "keys": keys}
        import io

        buf = io.BytesIO()
        np.savez(buf, meta=np.asarray(json.dumps(meta)), **arrays)
        atomic_write_bytes(checkpoint, buf.getvalue())

    # restore finished starts' params
    if saved is not None:
        finished = []
        for i, st in enumerate(state["starts"]):
            finished.append(
                {
                    "loss": st["loss"],
                    "history": [tuple(h) for h in st["history"]],
                    "params": _arrays_to_tree(params0, saved, f"s{i}_"),
                }
            )
        state["starts"] = finished

    stopped = False
    last = None  # the latest consistent snapshot (see `snapshot`)
    timings: dict = {"build": time.perf_counter() - t_start}
    try:
        while state["start"] < config.starts and not stopped:
            k = state["start"]
            if saved is not None and "cur_0" in saved:
                current = _arrays_to_tree(params0, saved, "cur_")
            elif k == 0:
                current = dict(params0)
            else:
                current = _perturbed_start(problem, params0, target, k, config.seed)
            while state["phase"] < len(steppers) and not stopped:
                ph = state["phase"]
                stepper = steppers[ph]
                outer, inner = problem.split(current, config.method)
                t_phase = time.perf_counter()
                carry = stepper.init(outer, inner)
                if saved is not None and "carry_0" in saved:
                    carry = _arrays_to_tree(carry, saved, "carry_")
                elif state["phase_step"] == 0 and not np.isfinite(float(carry.loss)):
                    raise FitError(
                        f"the loss at start {k} is not finite ({float(carry.loss)}); check the "
                        "base scene (a rod whose solutions overflow) or the target's units."
                    )
                saved = None
                n_max = steps_per_phase[ph]
                while state["phase_step"] < n_max:
                    last = snapshot()  # consistent here: before a step
                    if steps_this_call and state["phase_step"] % checkpoint_every == 0:
                        save(last)
                    if max_steps is not None and steps_this_call >= max_steps:
                        stopped = True
                        break
                    carry = stepper.step(carry)
                    loss = float(carry.loss)
                    state["phase_step"] += 1
                    steps_this_call += 1
                    history_current.append((names[ph], loss))
                    bar.update(1)
                    bar.set_postfix(
                        start=k,
                        phase=names[ph],
                        rms=f"{problem.length * math.sqrt(max(loss, 0)):.4g}",
                    )
                    state["best"], state["since"], stop = early_stop(
                        loss,
                        state["best"],
                        state["since"],
                        rtol=config.rtol,
                        patience=patience[ph],
                        rejects=carry.rejects,
                        max_rejects=max_rejects[ph],
                        linesearch=linesearch_steps(getattr(carry, "opt_state", None)),
                    )
                    if stop:
                        bar.update(n_max - state["phase_step"])
                        break
                timings[names[ph]] = timings.get(names[ph], 0.0) + time.perf_counter() - t_phase
                if stopped:
                    break
                current = {**carry.params, **carry.inner}
                state["phase"] += 1
                state["phase_step"] = 0
                state["best"], state["since"] = None, 0
                carry = None
                last = snapshot()
                save(last)
            if stopped:
                break
            state["starts"].append(
                {
                    # (the compiled final loss: no eager simulation, no program of its own)
                    "loss": float(loss_program()(_problem.as_argument(problem), current)),
                    "history": history_current,
                    "params": current,
                }
            )
            history_current = []
            state["start"] += 1
            state["phase"] = 0
            current = None
            last = snapshot()
            save(last)
    except KeyboardInterrupt:
        save(last)
        bar.close()
        raise
    if stopped:
        save(last)
    bar.close()

    finished = state["starts"]
    if finished:
        losses = [s["loss"] for s in finished]
        best_i = int(np.nanargmin(losses)) if np.any(np.isfinite(losses)) else 0
        best_params = finished[best_i]["params"]
    else:  # interrupted during the first start: report where it is
        best_params = {**carry.params, **carry.inner} if carry is not None else params0
    best_loss = float(loss_program()(_problem.as_argument(problem), best_params))
    traces = {
        f"{names[i]}.step": _traces_since(st.program, traces_before[i])
        for i, st in enumerate(steppers)
    }
    info["timings_s"] = timings
    info["best_start"] = int(np.nanargmin([s["loss"] for s in finished])) if finished else None
    return FitResult(
        problem=problem,
        params={k: jnp.asarray(v) for k, v in best_params.items()},
        loss=best_loss,
        rms=problem.length * math.sqrt(max(best_loss, 0.0)),
        starts=[
            {"loss": s["loss"], "history": list(s["history"]), "params": s["params"]}
            for s in finished
        ],
        info=info,
        seconds=time.perf_counter() - t_start,
        complete=not stopped,
        target=target,
        config=config,
        traces=traces,
        value_and_grad=getattr(steppers[0], "value_and_grad", None),
        steppers=steppers,
    )


def _num_traces(fn) -> int | None:
    import equinox as eqx

    try:
        return int(eqx.debug.get_num_traces(fn))
    except Exception:  # noqa: BLE001 - only a diagnostic
        return None


def _traces_since(fn, before) -> int | None:
    now = _num_traces(fn)
    return None if now is None or before is None else now - before


__all__ = ["FitError", "FitResult", "fit", "fingerprint", "read_checkpoint", "Carry", "_problem"]
