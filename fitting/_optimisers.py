r"""The optimisation: losses (joint or variable projection), one jitted NaN-safe step, the loop.

**Variable projection.** For a fixed structure, $\theta$ is linear in $\gamma$/$\delta$ and $r$ is a
smooth function of $\theta$, so the inner problem $\min_u \|\text{res}(p, u)\|^2$ is solved by a few
damped Gauss–Newton (Levenberg–Marquardt) steps warm-started from the previous $u$; the outer loss
is $f(p) = \|\text{res}(p, u^*(p))\|^2$ and its gradient is $\partial_p\|\text{res}(p, u)\|^2$ at $u
= u^*$ (the envelope theorem: $\partial_u\|\text{res}\|^2 = 0$ at the inner optimum), so no
derivative flows through the inner iterations.

**The step.** One `eqx.filter_jit` function per (problem, optimiser), traced once (counted by
`eqx.debug.assert_max_traces(max_traces=None)`, reported in `FitResult.traces`): it proposes an
update with any `optax.GradientTransformation` (L-BFGS gets `value`, `grad` and `value_fn` for its
line search), evaluates the loss and gradient at the candidate and applies it only if both are
finite; a rejected step shrinks the next proposal by 4, an accepted one lets it grow back.
"""

from __future__ import annotations

import functools
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from ._problem import Problem


def lm_step(res_fn, x, lam, f_ref=None):
    r"""One Levenberg–Marquardt step on $\|\text{res}(x)\|^2$, accepted only if it does not
    increase the loss and stays finite; the damping falls by 0.3 on success and grows by 10 on a
    rejection (clipped to $[10^{-12}, 10^{12}]$). The one implementation the variable projection's
    inner solve and the final polish share.

    The Jacobian is formed column by column in forward mode (`jax.linearize` + `vmap`), so a
    residual through diffrax needs its `ForwardMode` adjoint.

    Args:
        res_fn: the residual function of a flat vector.
        x: the current point; lam: the damping.
        f_ref: the loss the step must not exceed (default: the loss at `x`, which must then be
            finite).

    Returns:
        `(x, lam, f, f_before, accepted, f_candidate)`: the new point (or `x`), the new damping,
        the loss there, the loss before, whether the step was accepted, and the loss at the
        proposed point (accepted or not).
    """
    r, jvp = jax.linearize(res_fn, x)
    J = jax.vmap(jvp, out_axes=1)(jnp.eye(x.size, dtype=x.dtype))
    JTJ = J.T @ J
    d = jnp.diag(JTJ)
    reg = lam * (d + 1e-9 * jnp.max(d) + 1e-300)
    dx = -jnp.linalg.solve(JTJ + jnp.diag(reg), J.T @ r)
    x_new = x + dx
    f = jnp.sum(r**2)
    f_new = jnp.sum(res_fn(x_new) ** 2)
    ok = jnp.isfinite(f_new) & jnp.all(jnp.isfinite(x_new))
    if f_ref is None:  # from a non-finite loss no step is trusted
        f_ref = f
        ok = ok & jnp.isfinite(f)
    ok = ok & (f_new <= f_ref)
    lam = jnp.clip(jnp.where(ok, lam * 0.3, lam * 10.0), 1e-12, 1e12)
    return jnp.where(ok, x_new, x), lam, jnp.where(ok, f_new, f_ref), f, ok, f_new


def _lm_loop(problem: Problem, outer: dict, inner: dict, steps: int, damping, rtol=1e-12) -> dict:
    """At most `steps` Levenberg–Marquardt iterations in `inner`, stopping once a step (accepted
    or not) changes the loss by less than `rtol` (relative): at the inner optimum every proposal
    is rejected by rounding, and further iterations (each a Jacobian) cannot help. Not meant to be
    differentiated."""
    x0, unravel = ravel_pytree(inner)
    if x0.size == 0 or steps == 0:
        return inner

    def res_fn(x):
        # forward-mode Jacobians through diffrax need its ForwardMode adjoint
        return problem.residuals({**outer, **unravel(x)}, adjoint=diffrax.ForwardMode())

    def cond(carry):
        k, _, _, done = carry
        return (k < steps) & ~done

    def body(carry):
        k, x, lam, _ = carry
        x, lam, _, f, _, f_cand = lm_step(res_fn, x, lam)
        done = (jnp.abs(f - f_cand) <= rtol * f) | ~jnp.isfinite(f)
        return k + 1, x, lam, done

    init = (jnp.asarray(0), x0, jnp.asarray(damping, x0.dtype), jnp.asarray(False))
    _, x, _, _ = jax.lax.while_loop(cond, body, init)
    return unravel(x)


@eqx.filter_jit
def _lm_jit(problem, outer, inner, steps, damping):
    return _lm_loop(problem, outer, inner, steps, damping)


def lm_solve(problem: Problem, outer: dict, inner: dict, steps: int, damping: float = 1e-3) -> dict:
    """Levenberg–Marquardt in `inner` with `outer` fixed (jitted; not differentiated)."""
    return _lm_jit(problem, outer, inner, int(steps), float(damping))


def make_objective(problem: Problem, method: str, inner_steps: int):
    """`objective(params, inner0) -> (loss, inner)` for the chosen method."""
    if method == "joint":

        def objective(params, inner0):
            return problem.loss(params), inner0

    else:

        def objective(params, inner0):
            outer = jax.lax.stop_gradient(params)
            inner = _lm_loop(problem, outer, inner0, inner_steps, 1e-3)
            inner = jax.lax.stop_gradient(inner)
            return problem.loss({**params, **inner}), inner

    return objective


class Carry(eqx.Module):
    """The optimiser's state between steps (all arrays: checkpointable as leaves)."""

    params: dict
    inner: dict
    opt_state: Any
    loss: jax.Array
    grad: dict
    scale: jax.Array
    rejects: jax.Array  # consecutive rejected steps
    total_rejects: jax.Array
    steps: jax.Array


def _strong(tree):
    """Drop weak types, so the carry's type is the same before and after a step (no retrace)."""
    return jax.tree_util.tree_map(
        lambda x: jax.lax.convert_element_type(x, jnp.asarray(x).dtype), tree
    )


def _all_finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.asarray(True)


def optax_init(opt, value_and_grad, params, inner) -> Carry:
    """The carry of an optax phase at `params` (`value_and_grad` of the objective)."""
    (value, inner), grad = value_and_grad(params, inner)
    zero = jnp.asarray(0, jnp.int32)
    carry = Carry(
        params=params,
        inner=inner,
        opt_state=opt.init(params),
        loss=value,
        grad=grad,
        scale=jnp.asarray(1.0, value.dtype),
        rejects=zero,
        total_rejects=zero,
        steps=zero,
    )
    return _strong(carry)


def optax_step(opt, objective, value_and_grad, carry: Carry, active=None) -> Carry:
    """One NaN-safe optax step (pure): propose with `opt`, evaluate, accept only if finite.

    `objective(params, inner) -> (loss, inner)`; `value_and_grad` its `jax.value_and_grad` with
    `has_aux`. A rejected step shrinks the next proposal by 4, an accepted one lets it grow back.
    The one implementation `Stepper.step` and the vmapped batch fit (`fitting.fit_batch`) share.

    `active` (a boolean scalar, default None: active): False for a member of a vmapped batch that
    has stopped, whose step `fit_batch` discards. Its optimiser then sees a loss of 0 with a zero
    gradient, so a line search accepts its first trial: a vmapped search loops until every
    member's search has ended, and a stopped member frozen where its search stalled (about 20
    evaluations) would otherwise repeat those evaluations, for every member, at every step.
    """
    value, grad = carry.loss, carry.grad
    if active is not None:
        value = jnp.where(active, value, jnp.zeros_like(value))
        grad = jax.tree_util.tree_map(lambda g: jnp.where(active, g, jnp.zeros_like(g)), grad)

    def value_fn(p):
        v = objective(p, carry.inner)[0]
        return v if active is None else jnp.where(active, v, jnp.zeros_like(v))

    updates, new_state = opt.update(
        grad,
        carry.opt_state,
        carry.params,
        value=value,
        grad=grad,
        value_fn=value_fn,
    )
    updates = jax.tree_util.tree_map(lambda u: carry.scale * u, updates)
    cand = optax.apply_updates(carry.params, updates)
    (value, inner), grad = value_and_grad(cand, carry.inner)
    ok = jnp.isfinite(value) & _all_finite(grad) & _all_finite(cand) & _all_finite(inner)

    def pick(a, b):
        return jax.tree_util.tree_map(lambda x, y: jnp.where(ok, x, y), a, b)

    new = Carry(
        params=pick(cand, carry.params),
        inner=pick(inner, carry.inner),
        opt_state=pick(new_state, carry.opt_state),
        loss=jnp.where(ok, value, carry.loss),
        grad=pick(grad, carry.grad),
        scale=jnp.where(ok, jnp.minimum(1.0, 2.0 * carry.scale), 0.25 * carry.scale),
        rejects=jnp.where(ok, 0, carry.rejects + 1),
        total_rejects=carry.total_rejects + jnp.where(ok, 0, 1),
        steps=carry.steps + 1,
    )
    return _strong(new)


#: A step whose line search needed at least this many evaluations and still did not improve the
#: loss by `FitConfig.rtol` ends its phase (the loss is at the rounding floor of what the phase can
#: do; the Gauss–Newton polish takes over). Without it such a member runs up to `patience` more
#: steps of about 20 evaluations each, and in a vmapped batch every member waits for it.
STALLED_LINESEARCH = 10


def linesearch_steps(opt_state):
    """The line search's evaluations in the last step (an array), or None for an optimiser
    without one (Adam)."""
    info = optax.tree_utils.tree_get(opt_state, "info")
    return None if info is None else getattr(info, "num_linesearch_steps", None)


def early_stop(loss, best, since, *, rtol, patience, rejects, max_rejects, linesearch=None):
    """One step's early-stopping rule, the same for `fitting.fit` and each member of a batch.

    Args:
        loss: the loss after the step; best, since: the best loss so far (None at a phase's start)
            and the steps since it improved by `rtol` (relative).
        rejects: consecutive rejected steps; linesearch: the step's line-search evaluations (None
            without a line search).

    Returns:
        `(best, since, stop)`: the phase ends when `since` reaches `patience`, `rejects` reaches
        `max_rejects`, the loss is zero, or a step without improvement needed a stalled line search
        (`STALLED_LINESEARCH`).
    """
    stalled = False
    if best is None or loss < best * (1 - rtol):
        best, since = float(loss), 0
    else:
        since += 1
        stalled = linesearch is not None and int(linesearch) >= STALLED_LINESEARCH
    stop = stalled or since >= patience or int(rejects) >= max_rejects or loss <= 1e-28
    return best, since, stop


# The compiled programs of single fits, shared by every problem of one structure: each takes the
# problem as an argument (`_problem.as_argument`: its numbers are the program's inputs, not
# constants baked into it), so a fit of another target of the same shapes compiles nothing in the
# process, and reads the same entries of a persistent compilation cache in a new one. Keyed by
# what is static in them (the method, the optimiser object, the inner steps, the damping).
_PROGRAMS: dict = {}
_PROGRAMS_MAX = 32  # a caller's new optimiser object each call would otherwise add one each time


def _program(key, make):
    hit = _PROGRAMS.get(key)
    if hit is None:
        while len(_PROGRAMS) >= _PROGRAMS_MAX:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        hit = _PROGRAMS[key] = make()
    return hit[-1]


def _counted(fn):
    """`eqx.filter_jit` of `fn`, its traces counted (`eqx.debug.get_num_traces`)."""
    return eqx.filter_jit(eqx.debug.assert_max_traces(fn, max_traces=None))


def loss_program():
    """The compiled `(problem, params) -> loss` (`Problem.loss`)."""
    return _program(("loss",), lambda: (eqx.filter_jit(lambda pr, params: pr.loss(params)),))


def _value_and_grad_program(method: str, inner_steps: int):
    def make():
        def vg(problem, params, inner):
            objective = make_objective(problem, method, inner_steps)
            return jax.value_and_grad(objective, has_aux=True)(params, inner)

        return (eqx.filter_jit(vg),)

    return _program(("value_and_grad", method, inner_steps), make)


def _step_program(method: str, optimizer, inner_steps: int):
    def make():
        opt = optax.with_extra_args_support(optimizer)

        def step(problem, carry: Carry) -> Carry:
            objective = make_objective(problem, method, inner_steps)
            vg = jax.value_and_grad(objective, has_aux=True)
            return optax_step(opt, objective, vg, carry)

        # the optimiser is kept in the entry, so that its `id` names no other object meanwhile
        return optimizer, (opt, _counted(step))

    return _program(("step", method, id(optimizer), inner_steps), make)


class Stepper:
    """The `init` and jitted `step` of one optimiser on one problem.

    `step` runs a compiled program shared by every problem of the same structure (`program`, which
    takes the problem as an argument): calling it again with a carry of the same structure (any
    start, any values, any target of the same shapes) does not retrace;
    `eqx.debug.get_num_traces(program)` counts its traces in the process (`FitResult.traces`
    reports those of one call, and the tests check them). It never raises: a caller's
    `jax.clear_caches()` legitimately makes the next call trace again.
    `value_and_grad` (compiled once for every optimiser of the same objective) serves `init`.
    """

    def __init__(self, problem: Problem, method: str, optimizer, inner_steps: int):
        from ._problem import as_argument

        if not isinstance(optimizer, optax.GradientTransformation):
            raise ValueError(
                f"`optimizer` must be an optax.GradientTransformation, got {optimizer!r}."
            )
        arg = as_argument(problem)
        vg_program = _value_and_grad_program(method, inner_steps)
        opt, program = _step_program(method, optimizer, inner_steps)
        self.optimizer = opt
        self.program = program

        def value_and_grad(params, inner):
            return vg_program(arg, params, inner)

        def init(params, inner):
            return optax_init(opt, value_and_grad, params, inner)

        def step(carry: Carry) -> Carry:
            return program(arg, carry)

        self.value_and_grad = value_and_grad
        self.init = init
        self.step = step


@functools.cache  # one object per rate: the fits' compiled steps are keyed by it
def default_adam(lr: float) -> optax.GradientTransformation:
    """`clip_by_global_norm(1)` then Adam: robust first phase from a data-driven start."""
    return optax.chain(optax.clip_by_global_norm(1.0), optax.adam(lr))


@functools.cache
def default_lbfgs() -> optax.GradientTransformation:
    """`optax.lbfgs()` with its zoom line search (small, smooth problems)."""
    return optax.lbfgs()


class LMCarry(eqx.Module):
    """State of the Gauss–Newton polish."""

    params: dict
    inner: dict
    lam: jax.Array
    loss: jax.Array
    rejects: jax.Array
    total_rejects: jax.Array
    steps: jax.Array


def polish_init(params, inner, damping, loss) -> LMCarry:
    """The carry of the Gauss–Newton polish at `params` + `inner` (with its `loss`)."""
    zero = jnp.asarray(0, jnp.int32)
    carry = LMCarry(
        params={**params, **inner},
        inner={},
        lam=jnp.asarray(damping, jnp.result_type(float)),
        loss=loss,
        rejects=zero,
        total_rejects=zero,
        steps=zero,
    )
    return _strong(carry)


def polish_step(problem: Problem, carry: LMCarry) -> LMCarry:
    """One Levenberg–Marquardt step on every fitted parameter (pure; `lm_step`)."""
    x, unravel = ravel_pytree(carry.params)

    def res_fn(xv):
        return problem.residuals(unravel(xv), adjoint=diffrax.ForwardMode())

    x, lam, loss, _, ok, _ = lm_step(res_fn, x, carry.lam, carry.loss)
    new = LMCarry(
        params=unravel(x),
        inner={},
        lam=lam,
        loss=loss,
        rejects=jnp.where(ok, 0, carry.rejects + 1),
        total_rejects=carry.total_rejects + jnp.where(ok, 0, 1),
        steps=carry.steps + 1,
    )
    return _strong(new)


class GaussNewtonPolish:
    r"""Levenberg–Marquardt on all fitted parameters at once: the last phase.

    The loss is a sum of squares, so near the optimum Gauss–Newton converges much faster than
    first-order or quasi-Newton methods along the narrow, curved valleys that weakly identified
    combinations (R near the base with $\gamma_0$, say) create. A step is taken only if the loss
    decreases and stays finite; otherwise the damping grows by 10. Same `init`/`step` interface as
    `Stepper`, compiled once.
    """

    def __init__(self, problem: Problem, damping: float = 1e-3):
        from ._problem import as_argument

        self.problem = problem
        arg = as_argument(problem)
        loss = loss_program()
        program = _program(("polish",), lambda: (_counted(polish_step),))
        self.program = program

        def init(params, inner):
            return polish_init(params, inner, damping, loss(arg, {**params, **inner}))

        def step(carry: LMCarry) -> LMCarry:
            return program(arg, carry)

        self.init = init
        self.step = step


class LMState(eqx.Module):
    """State of `LevenbergMarquardt` between steps: the point, its residuals and Jacobian (kept
    across rejected steps, which then cost one residual evaluation), the damping `lam` and its
    growth factor `nu`. `fresh`: a start (`lm_method_start`) whose residuals and Jacobian are not
    yet formed; the next step forms them there instead of stepping."""

    params: dict
    inner: dict
    r: jax.Array
    J: jax.Array
    lam: jax.Array
    nu: jax.Array
    loss: jax.Array
    rejects: jax.Array
    total_rejects: jax.Array
    steps: jax.Array
    fresh: jax.Array


def _residuals_and_jacobian(problem: Problem, unravel, x):
    def res_fn(xv):
        # forward-mode Jacobians through diffrax need its ForwardMode adjoint
        return problem.residuals(unravel(xv), adjoint=diffrax.ForwardMode())

    r, jvp = jax.linearize(res_fn, x)
    J = jax.vmap(jvp, out_axes=1)(jnp.eye(x.size, dtype=x.dtype))
    return r, J


def lm_method_start(problem: Problem, params: dict, damping: float = 1e-3, xp=np) -> LMState:
    """A fresh `LMState` at `params` (every fitted parameter), its residuals and Jacobian zero
    placeholders: no model evaluation. The first `lm_method_step` re-solves its gamma/delta and
    forms them, so a fit's start runs the step's program rather than a
    program of its own (one compilation fewer; issue 28). With `xp=np` (a single fit's host
    call) nothing is compiled here; `xp=jnp` under `vmap` (a batch's)."""
    leaves = jax.tree.leaves(params)
    dtype = jnp.result_type(*leaves)
    n_x = sum(int(np.size(v)) for v in leaves)
    n_r = int(np.prod(np.shape(problem.data)))
    zero = xp.asarray(0, np.int32)
    return LMState(
        params={k: xp.asarray(v, dtype) for k, v in params.items()},
        inner={},
        r=xp.zeros(n_r, dtype),
        J=xp.zeros((n_r, n_x), dtype),
        lam=xp.asarray(damping, dtype),
        nu=xp.asarray(2.0, dtype),
        loss=xp.asarray(np.inf, dtype),
        rejects=zero,
        total_rejects=zero,
        steps=zero,
        fresh=xp.asarray(True),
    )


def _project(problem: Problem, unravel, x, inner_steps: int):
    """`x` with gamma/delta re-solved (`_lm_loop`, warm from x's) for its other parameters."""
    if inner_steps == 0:
        return x
    outer, inner = problem.split(unravel(x), "varpro")
    if not inner:
        return x
    inner = _lm_loop(problem, outer, inner, inner_steps, 1e-3)
    return ravel_pytree({**outer, **inner})[0]


def lm_method_step(problem: Problem, state: LMState, inner_steps: int = 10) -> LMState:
    r"""One Levenberg–Marquardt step with the gain-ratio update of the damping (Nielsen 1999;
    Madsen, Nielsen & Tingleff, *Methods for non-linear least squares problems*, 2004, §3.2).

    The step solves $(J^TJ + \lambda D)\,h = -J^Tr$ with Marquardt's scaling
    $D = \mathrm{diag}(J^TJ)$; the gain ratio $\varrho = (F(x) - F(x+h)) / (L(0) - L(h))$
    compares the actual decrease of $F = \|r\|^2$ with the linear model's. $\varrho > 10^{-3}$
    (and finite): accept, $\lambda \leftarrow \lambda\max(1/3, 1 - (2\varrho - 1)^3)$, $\nu = 2$;
    otherwise reject, $\lambda \leftarrow \lambda\nu$, $\nu \leftarrow 2\nu$. The Jacobian
    (forward mode) is formed only at an accepted point. From a `fresh` state (`lm_method_start`)
    the step is zero and always accepted: it forms the residuals and Jacobian at the start, with
    gamma/delta re-solved, and counts no step.

    Each candidate's gamma/delta are re-solved for its other parameters (at most `inner_steps`
    Levenberg–Marquardt steps in them alone, warm from the candidate's), as the variable
    projection does: a step in $R(s)$ moves the optimal gamma/delta along a curved valley that
    the joint linear model follows only in small steps (without it, 100 steps on the demo target
    still lay 2x above the optimum; with it, 15). At such a point the joint step is, to first
    order, the variable projection's Gauss–Newton step in the other parameters with Kaufman's
    Jacobian (Golub & Pereyra 2003, Inverse Problems 19 R1).
    """
    x, unravel = ravel_pytree(state.params)
    J, r = state.J, state.r
    JTJ = J.T @ J
    g = J.T @ r
    d = jnp.diag(JTJ)
    reg = state.lam * (d + 1e-9 * jnp.max(d) + 1e-300)
    h = jnp.where(state.fresh, 0.0, -jnp.linalg.solve(JTJ + jnp.diag(reg), g))
    predicted = -(2.0 * g @ h + h @ (JTJ @ h))  # L(0) - L(h) of the linear model of F = |r|^2
    x_new = _project(problem, unravel, x + h, inner_steps)
    r_new = problem.residuals(unravel(x_new))
    f_new = jnp.sum(r_new**2)
    rho = (state.loss - f_new) / predicted
    ok = jnp.isfinite(f_new) & jnp.all(jnp.isfinite(x_new)) & (rho > 1e-3) & (predicted > 0)
    ok = ok | state.fresh  # (a non-finite start is the caller's to report, from its loss)

    def accepted(_):
        r2, J2 = _residuals_and_jacobian(problem, unravel, x_new)
        return x_new, r2, J2

    def rejected(_):
        return x, r, J

    x_out, r_out, J_out = jax.lax.cond(ok, accepted, rejected, None)
    factor = jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
    lam = jnp.where(state.fresh, state.lam, jnp.where(ok, state.lam * factor, state.lam * state.nu))
    nu = jnp.where(ok, 2.0, 2.0 * state.nu)
    new = LMState(
        params=unravel(x_out),
        inner={},
        r=r_out,
        J=J_out,
        lam=jnp.clip(lam, 1e-15, 1e15),
        nu=jnp.minimum(nu, 1e6),
        loss=jnp.where(ok, jnp.sum(r_out**2), state.loss),
        rejects=jnp.where(ok, 0, state.rejects + 1),
        total_rejects=state.total_rejects + jnp.where(ok, 0, 1),
        steps=state.steps + jnp.where(state.fresh, 0, 1),
        fresh=jnp.zeros_like(state.fresh),
    )
    return _strong(new)


class LevenbergMarquardt:
    r"""`method="lm"`: Levenberg–Marquardt on every fitted parameter from the data-driven start
    (`lm_method_step`). Same `init`/`step` interface as `Stepper`, compiled once."""

    def __init__(self, problem: Problem, damping: float = 1e-3, inner_steps: int = 10):
        from ._problem import as_argument

        self.problem = problem
        arg = as_argument(problem)
        program = _program(("lm",), lambda: (_counted(lm_method_step),))
        self.program = program

        def init(params, inner):  # the step's program from a fresh state: no program of its own
            return program(arg, lm_method_start(problem, {**params, **inner}, damping), inner_steps)

        def step(state: LMState) -> LMState:
            return program(arg, state, inner_steps)

        self.init = init
        self.step = step
