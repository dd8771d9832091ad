"""The core against the independent reference (`benchmarks.reference`).

First the reference is validated on its own (against the closed form (3.33) and against the exact
matrix-free closed form of each frozen prefix), then tapered rods are compared in both schemes.
The reference's independence is itself checked: its imports never reach jaxrod.

Tolerances: the reference is accurate to ~1e-12 or better (continuous: DOP853 at rtol 1e-13 with the
quadrature inside the integration; prefix: exact matrix exponentials and Gauss-Legendre panels
converged to 1e-14; checked below against the closed form, and against mpmath by
`python -m benchmarks.reference --selfcheck`), and the issue asks the core for <= 1e-8 L in r on a
tapered rod; theta and kappa are held to 1e-8 times their scale (max(1, max|.|)), the same relative
accuracy.
"""

import ast
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    B0,
    DELTA,
    DELTA3,
    GAMMA,
    GAMMA3,
    RHO,
    TAPER,
    E,
    L,
    M,
    P,
    S,
    T,
    W,
    core_rod,
    ref_mode,
    ref_scene,
    scale,
    solve_reference,
)

import jaxrod
from benchmarks import reference as ref

# --------------------------------------------------------------------------------------------------
# The reference on its own
# --------------------------------------------------------------------------------------------------

ROOT = pathlib.Path(__file__).resolve().parents[1]
FORBIDDEN = {"jax", "jaxlib", "jaxrod", "jaxrod_cli", "fitting", "diffrax", "equinox", "optax"}


def _imports(path: pathlib.Path, package: str) -> set[str]:
    """Every module a file imports (absolute names; relative imports resolved against `package`)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update(f"{mod}.{alias.name}" for alias in node.names)  # `from pkg import module`
    return out


def _module_file(name: str) -> pathlib.Path | None:
    """The repository file of module `name`, if it is one of ours."""
    path = ROOT.joinpath(*name.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return None


def test_reference_never_imports_jaxrod():
    """Follow every import of `benchmarks.reference` (all its files, every import statement,
    including those inside functions) through the repository: none reaches jaxrod, jax or any
    other package under test."""
    todo = [f"benchmarks.reference.{p.stem}" for p in (ROOT / "benchmarks/reference").glob("*.py")]
    seen, reached = set(), set()
    while todo:
        name = todo.pop()
        path = _module_file(name.removesuffix(".__init__"))
        if path is None or name in seen:
            continue
        seen.add(name)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for mod in _imports(path, package):
            reached.add(mod)
            if _module_file(mod) is not None:
                todo.append(mod)
    assert "benchmarks.reference._prefix" in seen and "benchmarks.scenes" in seen  # it looked
    bad = sorted(m for m in reached if m.split(".")[0] in FORBIDDEN)
    assert not bad, bad


@pytest.fixture(scope="module")
def uniform_refs():
    spec = ref_scene([ref_mode(GAMMA3, DELTA3)], radius=ref.Constant(1.0))
    cf = ref.closed_form(spec, S, T)
    cont = solve_reference("continuous", spec, S, T)
    pref = solve_reference("prefix", spec, S, T)
    return cf, cont, pref


@pytest.mark.parametrize("which", ["continuous", "prefix"])
def test_reference_matches_closed_form(uniform_refs, which):
    cf, cont, pref = uniform_refs
    got = cont if which == "continuous" else pref
    for (g1, g2), (c1, c2) in zip(got.b, cf.b, strict=True):
        for g, c in ((g1, c1), (g2, c2)):
            # each derivative order against its own scale
            for k in range(4):
                assert np.max(np.abs(g[k] - c[k])) <= 1e-10 * scale(c[k]), k
    assert np.max(np.abs(got.theta - cf.theta)) <= 1e-10 * scale(cf.theta)
    assert np.max(np.abs(got.kappa - cf.kappa)) <= 1e-10 * scale(cf.kappa)
    assert np.max(np.abs(got.r - cf.r)) <= 1e-11 * L


def test_closed_form_is_the_alpha_form():
    """(3.33): the roots are +-alpha_+ (real) and +-alpha_- (imaginary) of the quartic."""
    inertia = np.pi / 4
    ap, am = ref.alpha_pm(W, RHO, B0, inertia)
    assert abs(ap.imag) == 0 and ap.real > 0 and abs(am.real) == 0 and am.imag > 0
    w2rho = W**2 * RHO
    for lam in (ap, am):
        # (B/(w^2 rho)) lam^4 + I lam^2 - 1 = 0
        assert abs(B0 / w2rho * lam**4 + inertia * lam**2 - 1.0) < 1e-13
    uniform = ref_scene([ref_mode()], radius=ref.Constant(1.0))
    roots = np.sort_complex(ref.frozen_roots(uniform, 0.3, W))
    np.testing.assert_allclose(
        roots, np.sort_complex(ref.uniform_roots(W, RHO, B0, inertia)), rtol=1e-12, atol=1e-12
    )


def test_prefix_reference_matches_frozen_closed_form():
    """Each prefix has constant coefficients, so its exact solution is a sum of exponentials."""
    spec = ref_scene([ref_mode()])
    pts = S[[5, 20, 40]]
    pref = solve_reference("prefix", spec, pts, T)
    for i, si in enumerate(pts):
        roots = ref.frozen_roots(spec, si, W)
        for ic, got in ((GAMMA, pref.b[0][0][:, i]), (DELTA, pref.b[0][1][:, i])):
            exact = ref.closed_form_derivs([si], roots, ic)[:, 0]
            assert np.max(np.abs(got - exact)) <= 1e-10 * scale(exact)


def test_reference_bvp_matches_closed_form_bvp():
    conds = ((0, "0", 0.5), (0, "L", 0.5), (1, "0", 0.0), (1, "L", -2.0))
    spec = ref_scene([ref.ModeSpec(M, bvp=conds)], radius=ref.Constant(1.0))
    cf = ref.closed_form(spec, S, T)
    got = solve_reference("continuous", spec, S, T)
    for k in range(4):
        assert np.max(np.abs(got.b[0][0][k] - cf.b[0][0][k])) <= 1e-10 * scale(cf.b[0][0][k])
    assert np.max(np.abs(got.theta - cf.theta)) <= 1e-10 * scale(cf.theta)
    np.testing.assert_allclose(got.bvp_cond[0][0], cf.bvp_cond[0][0], rtol=1e-8)


# --------------------------------------------------------------------------------------------------
# Tapered rods: the core against the reference
# --------------------------------------------------------------------------------------------------


CASES = {
    # exponential radius, exact B' by autodiff: B'/B = 4 * rate
    "exp-radius": (core_rod, {}),
    # rho(s) varying (enters (4.4) pointwise and the amplitude), the B' term dropped
    "exp-density-no-bprime": (
        lambda: jaxrod.Rod(
            L,
            radius=jaxrod.Exponential(1.0, TAPER),
            density=jaxrod.Exponential(RHO, 0.2),
            youngs_modulus=E,
            b_prime="zero",
        ),
        dict(density=ref.Exponential(RHO, 0.2), b_prime="zero"),
    ),
    # B(s) as polynomial coefficients with a hand-written B' that is NOT dB/ds (half of it), as the
    # appendix does: the core must use the B' it is given
    "poly-stiffness-given-bprime": (
        lambda: jaxrod.Rod(
            L,
            radius=1.0,
            density=RHO,
            youngs_modulus=E,
            stiffness=jaxrod.Polynomial([B0, -0.4 * B0, 0.06 * B0]),
            b_prime=lambda s: 0.5 * (-0.4 * B0 + 0.12 * B0 * s),
        ),
        # B' = 0.5 (-0.4 B0 + 0.12 B0 s)
        dict(
            radius=ref.Constant(1.0),
            stiffness=ref.Polynomial((B0, -0.4 * B0, 0.06 * B0)),
            b_prime=ref.Polynomial((-0.2 * B0, 0.06 * B0)),
        ),
    ),
}
BASE = (0.3, -0.2)


def _scene(rod, modes):
    return jaxrod.Scene(rod, jaxrod.Drive(P, modes), base=BASE)


_REF_CACHE = {}


def _reference(case, scheme):
    key = (case, scheme)
    if key not in _REF_CACHE:
        spec = ref_scene([ref_mode()], base=BASE, **CASES[case][1])
        _REF_CACHE[key] = solve_reference(scheme, spec, S, T)
    return _REF_CACHE[key]


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
@pytest.mark.parametrize("case", list(CASES))
def test_tapered_rod_against_reference(case, scheme):
    scene = _scene(CASES[case][0](), [jaxrod.Mode(M, GAMMA, DELTA)])
    res = jaxrod.simulate(scene, scheme=scheme, s=S, t=T)
    want = _reference(case, scheme)
    assert bool(res.validity.ok)
    err_r = np.max(np.abs(np.asarray(res.r) - want.r))
    err_tip = np.max(np.abs(np.asarray(res.tip) - want.r[:, -1]))
    err_theta = np.max(np.abs(np.asarray(res.theta) - want.theta))
    err_kappa = np.max(np.abs(np.asarray(res.kappa) - want.kappa))
    assert err_r <= 1e-8 * L, err_r
    assert err_tip <= 1e-8 * L, err_tip
    assert err_theta <= 1e-8 * scale(want.theta), err_theta
    assert err_kappa <= 1e-8 * scale(want.kappa), err_kappa
    # the validity report's max |theta| is the exact max over all t of |a1 cos + a2 sin| (single
    # mode): an upper bound of the sampled frames, and at least their max
    assert float(res.validity.max_abs_theta) >= np.max(np.abs(want.theta)) * (1 - 1e-9)


def test_schemes_differ_on_a_tapered_rod():
    """The frozen-prefix reading is a different model (NOTES item 2): the test would be vacuous if
    both schemes agreed here."""
    a = _reference("exp-radius", "continuous")
    b = _reference("exp-radius", "prefix")
    assert np.max(np.abs(a.r - b.r)) > 0.1 * L


@pytest.mark.parametrize("scheme", ["prefix"])
def test_tip_only_request(scheme):
    """outputs=("tip",) returns the tip path alone (prefix: one prefix), the same r(L, t)."""
    scene = _scene(core_rod(), [jaxrod.Mode(M, GAMMA, DELTA)])
    res = jaxrod.simulate(scene, scheme=scheme, s=S, t=T, outputs=("tip",))
    assert res.r is None and res.theta is None and res.kappa is None
    want = _reference("exp-radius", scheme)
    assert np.max(np.abs(np.asarray(res.tip) - want.r[:, -1])) <= 1e-8 * L


@pytest.mark.parametrize("scheme", ["continuous", "prefix"])
def test_appendix_amplitude_against_reference(scheme):
    """amplitude="appendix": theta = -(P^2 rho / m^2) b'' (the code's reading of its prefactor)."""
    # the appendix factor is P^4 rho^2 = 6.4 times the equation's, so smaller ICs keep |theta| ~ 1
    g = tuple(x / 6 for x in GAMMA)
    d = tuple(x / 6 for x in DELTA)
    scene = _scene(core_rod(), [jaxrod.Mode(M, g, d)])
    res = jaxrod.simulate(scene, scheme=scheme, amplitude="appendix", s=S, t=T)
    want = solve_reference(
        scheme, ref_scene([ref_mode(g, d)], base=BASE), S, T, amplitude="appendix"
    )
    assert np.max(np.abs(np.asarray(res.theta) - want.theta)) <= 1e-8 * scale(want.theta)
    assert np.max(np.abs(np.asarray(res.r) - want.r)) <= 1e-8 * L


def test_jit_and_float64():
    """Results are float64 under the test configuration (x64 enabled by conftest)."""
    assert jax.config.jax_enable_x64
    scene = _scene(core_rod(), [jaxrod.Mode(M, GAMMA, DELTA)])
    res = jaxrod.simulate(scene, scheme="prefix", s=S, t=T)
    assert res.r.dtype == jnp.float64 and res.theta.dtype == jnp.float64
