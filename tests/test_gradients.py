r"""Gradients against central finite differences (`jax.test_util.check_grads`, order 1).

Each parameter group of the issue (radius and density profile parameters, E, gamma, delta, the BVP
values, P, the base r0) is perturbed on its own, in both schemes and both modes of differentiation.
The scene has two modes, an initial-value one (m = 5) and a boundary-value one (m = 4.7), on a
tapered rod with a varying density, so every group matters and the IVP and BVP paths are both
differentiated. The output is r and theta at 8 points x 3 frames.

Each group is parametrised as p = p0 + scale * u (u = 0 at the check). Central differences with
eps = 1e-4 have truncation error eps^2 |d^3 f/du^3| / 6, roundoff ~1e-12 and adaptive-solver noise
~rtol / (eps * scale). The BVP part is very sensitive to the structure (short prefixes with
b'(0) = 0, b'(s_i) = -2): measured FD errors for the radius group fall exactly like eps^2 (4.7e-4,
4.7e-6, 4.7e-8 at scale 1 and eps = 1e-4, 1e-5, 1e-6: truncation, not a wrong derivative), so the
structure groups use scale = 0.05 |p0| (truncation ~1e-7), P uses 0.05 P (theta depends on P through
cos(mPt), mPt up to 15), the linear-ish groups (gamma, delta, BVP values, base) max(|p0|, 1).
Tolerance 1e-6 (jax's own default is 1e-5).

Forward mode through diffrax needs `jaxrod.Continuous(adjoint=diffrax.ForwardMode())`;
reverse mode uses the default `RecursiveCheckpointAdjoint`.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DELTA, GAMMA, RHO, TAPER, E, L, M, P
from jax.test_util import check_grads

import jaxrod

TOL = 1e-6
EPS = 1e-4
S = np.linspace(L / 8, L, 8)  # a prefix BVP needs s_i > 0 ("L" = end of each prefix)
T = np.array([0.0, 0.9, 2.3])
BVP_VALUES = (0.5, 0.5, 0.0, -2.0)  # the appendix's b(0)=0.5, b(L)=0.5, b'(0)=0, b'(L)=-2

GROUPS = {
    "radius": [0, 1],
    "density": [2, 3],
    "youngs_modulus": [4],
    "gamma": [5, 6, 7, 8],
    "delta": [9, 10, 11, 12],
    "bvp_values": [13, 14, 15, 16],
    "P": [17],
    "base": [18, 19],
}
P0 = np.array([1.0, TAPER, RHO, 0.2, E, *GAMMA, *DELTA, *BVP_VALUES, P, 0.3, -0.2])


def _scene(x):
    rod = jaxrod.Rod(
        L,
        radius=jaxrod.Exponential(x[0], x[1]),
        density=jaxrod.Exponential(x[2], x[3]),
        youngs_modulus=x[4],
    )
    ivp = jaxrod.Mode(M, x[5:9], x[9:13])
    v = x[13:17]
    bvp = jaxrod.BVP(((0, "0", v[0]), (0, "L", v[1]), (1, "0", v[2]), (1, "L", v[3])))
    # a different b2 problem, so the sin and cos parts differ
    bvp_sin = jaxrod.BVP(((0, "0", v[1]), (2, "L", v[0]), (1, "0", v[3]), (3, "L", v[2])))
    bvp_mode = jaxrod.Mode(4.7, bvp=bvp, bvp_sin=bvp_sin)
    return jaxrod.Scene(rod, jaxrod.Drive(x[17], [ivp, bvp_mode]), base=x[18:20])


def _make(scheme):
    # one compiled primal returns the outputs and the validity report
    @jax.jit
    def g(x):
        res = jaxrod.simulate(_scene(x), scheme, s=S, t=T, outputs=("r", "theta"), throw=False)
        return jnp.concatenate([res.r.ravel(), res.theta.ravel()]), res.validity

    return g


_FUNCS = {}


def _func(scheme, mode):
    # prefix (matrix exponential): one function serves both modes; continuous: forward mode needs
    # diffrax.ForwardMode
    forward = scheme == "continuous" and mode == "fwd"
    key = (scheme, forward)
    if key not in _FUNCS:
        obj = jaxrod.Continuous(adjoint=diffrax.ForwardMode()) if forward else scheme
        _FUNCS[key] = _make(obj)
    return _FUNCS[key]


def _scale(group, p0):
    if group in ("gamma", "delta", "base", "bvp_values"):
        return np.maximum(np.abs(p0), 1.0)
    return 0.05 * np.abs(p0)


@pytest.mark.parametrize("group", list(GROUPS))
@pytest.mark.parametrize("mode", ["fwd", "rev"])
@pytest.mark.parametrize("scheme", ["prefix", "continuous"])
def test_gradients(scheme, mode, group):
    g = _func(scheme, mode)
    idx = np.asarray(GROUPS[group])
    scale = jnp.asarray(_scale(group, P0[idx]))
    x0 = jnp.asarray(P0)
    # the scene at the check point is a sound, moderate one (so the check is meaningful); the
    # quadrature's resolution is irrelevant here (AD and FD differentiate the same discretisation)
    out0, validity = g(x0)
    assert bool(validity.finite & validity.ode_ok & validity.bvp_ok), validity.report()
    assert float(validity.max_abs_theta) < 3.0

    def fg(u):
        return g(x0.at[idx].add(scale * u))[0]

    # the group really changes the output (else the check would be vacuous)
    bump = np.zeros(len(idx))
    bump[0] = 1e-3
    assert float(jnp.max(jnp.abs(fg(jnp.asarray(bump)) - out0))) > 1e-7
    check_grads(fg, (jnp.zeros(len(idx)),), order=1, modes=(mode,), atol=TOL, rtol=TOL, eps=EPS)


def test_gradient_finite_at_a_straight_rod():
    """gamma = delta = 0 and zero BVP values give theta = 0 (a straight rod): gradients must be
    finite there (no sqrt(x^2)-type NaN traps in the outputs)."""
    x0 = jnp.asarray(P0).at[5:17].set(0.0)
    g = _func("prefix", "rev")
    grad = jax.grad(lambda x: jnp.sum(g(x)[0] ** 2))(x0)
    assert bool(jnp.all(jnp.isfinite(grad)))
