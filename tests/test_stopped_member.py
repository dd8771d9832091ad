"""A stopped member of a vmapped batch fit (`optax_step(..., active=False)`) ends its line search at
the first trial, and does not change what the active members compute.

A vmapped `while_loop` runs until every member's condition is false, so a stopped member frozen at
a state whose zoom line search takes many evaluations would make every member pay them at every
step (`fitting.fit_batch` discards the stopped member's step anyway). The objective is Rosenbrock's
function from its usual start, where L-BFGS's first step (along the gradient, whose scale is far
off) needs more than one evaluation.
"""

import jax
import jax.numpy as jnp
import numpy as np
import optax

from fitting._optimisers import linesearch_steps, optax_init, optax_step


def _objective(params, inner):
    x, y = params["x"][0], params["x"][1]
    return (1.0 - x) ** 2 + 100.0 * (y - x**2) ** 2, inner


OPT = optax.with_extra_args_support(optax.lbfgs())
VG = jax.value_and_grad(_objective, has_aux=True)


def _carry(x0):
    return optax_init(OPT, VG, {"x": jnp.asarray(x0)}, {})


def _step(carry, active):
    return optax_step(OPT, _objective, VG, carry, active)


def test_a_stopped_member_accepts_its_first_trial():
    carry = _carry([-1.2, 1.0])
    busy = jax.jit(lambda c: _step(c, None))(carry)
    assert int(linesearch_steps(busy.opt_state)) > 1  # else the test shows nothing
    stopped = jax.jit(lambda c: _step(c, jnp.asarray(False)))(carry)
    assert int(linesearch_steps(stopped.opt_state)) == 1


def test_active_members_compute_what_they_compute_alone():
    starts = ([0.5, -0.3], [-1.2, 1.0])  # the stopped one: a longer search
    alone = [jax.jit(lambda c: _step(c, None))(_carry(x)) for x in starts]
    both = jax.tree.map(lambda *xs: jnp.stack(xs), *[_carry(x) for x in starts])
    out = jax.jit(jax.vmap(_step))(both, jnp.asarray([True, False]))
    np.testing.assert_array_equal(np.asarray(out.params["x"][0]), np.asarray(alone[0].params["x"]))
    assert float(out.loss[0]) == float(alone[0].loss)
    # the stopped member's search ended at once: the vmapped loop ran the active one's count
    assert int(linesearch_steps(out.opt_state)[1]) == 1
    assert int(linesearch_steps(out.opt_state)[0]) == int(linesearch_steps(alone[0].opt_state))
