r"""The physically consistent rod model (`model="consistent"`, issue 26), checked from outside.

References, none sharing code with jaxrod:

- **Published table.** Double-tapered Euler-Bernoulli cantilevers (breadth and height falling
  linearly to $1 - \tau_b$ and $1 - \tau_h$ of the root's at the tip: $\mu \propto
  (1-\tau_b s)(1-\tau_h s)$, $B \propto (1-\tau_b s)(1-\tau_h s)^3$; $\tau_b = \tau_h$ is the
  truncated cone), first three frequency parameters $\lambda = \omega L^2\sqrt{\mu_0/B_0}$:
  O. Ozdemir Ozgumus and M. O. Kaya, "Flapwise bending vibration analysis of double tapered
  rotating Euler-Bernoulli beam by using the differential transform method", Meccanica 41 (2006)
  661-670, as quoted (the values marked "a") in Table 1 of "Flapwise bending vibration analysis of
  functionally graded rotating double-tapered beams", Int. J. Mech. Mater. Eng. (2015),
  https://doi.org/10.1186/s40712-015-0040-0 (non-rotating, homogeneous rows). Reproduced to the
  table's printed digits: within half a unit of the last printed digit. The one entry marked
  there as a misprint (38.4920 for $\lambda_2$ at $\tau_b = \tau_h = 0.4$) is left out.
- **Closed form.** The truncated cone ($\mu \propto x^2$, $B \propto x^4$, $x$ from the apex) and
  the wedge ($\mu \propto x$, $B \propto x^3$): $(x^{\nu+2}y'')'' = q x^\nu y$ has the solutions
  $x^{-\nu/2}Z_\nu(2q^{1/4}\sqrt x)$, $Z = J, Y, I, K$ (Kirchhoff's; derivatives
  $d^k/dx^k = (\mp q^{1/4})^k x^{-(\nu+k)/2}Z_{\nu+k}$), clamped at the base, free at the tip: the
  roots of a 4x4 determinant of scipy's Bessel functions, to 1e-10.
- **Self-adjointness.** The modes of a tapered rod with rotary inertia are orthogonal in
  $\int_0^L(\mu y_iy_j + J\theta_i\theta_j)ds$ (derived in `jaxrod.model._consistent`), to 1e-10.
- **The seed as a special case.** With constant density and $J = \rho I$ the consistent system is
  (4.4) exactly (`jaxrod.model._consistent`): frequencies and simulations agree to round-off.
- **A driven rod** against an independent solve of $(y, \theta, M, n_1)$ (scipy DOP853 fundamental
  matrix, physical end conditions), to 1e-8.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, optimize, special

import jaxrod

TAUS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: Ozdemir Ozgumus & Kaya (2006) via IJMME 2015 Table 1: [tau_h][tau_b] -> lambda_1, 2, 3
TABLE = {
    1: [
        [3.51602, 3.76286, 4.09698, 4.58531, 5.39759],
        [3.60828, 3.85512, 4.18932, 4.67816, 5.49266],
        [3.73708, 3.98419, 4.31878, 4.80842, 5.62552],
        [3.93428, 4.18235, 4.51799, 5.00903, 5.82882],
        [4.29249, 4.54368, 4.88244, 5.37614, 6.19639],
    ],
    2: [
        [22.0345, 22.5018, 23.1186, 24.0211, 25.6558],
        [20.6210, 21.0567, 21.6327, 22.4774, 24.0153],
        [19.1138, 19.5166, None, 20.8343, 22.2710],  # None: 38.4920, marked as a misprint
        [17.4879, 17.8557, 18.3441, 19.0649, 20.3952],
        [15.7427, 16.0725, 16.5123, 17.1657, 18.3855],
    ],
    3: [
        [61.6972, 62.1525, 62.7763, 63.7515, 65.7470],
        [56.1923, 56.6303, 57.2257, 58.1466, 60.0094],
        [50.3537, 50.7714, 51.3346, 52.1963, 53.9173],
        [44.0248, 44.4175, 44.9432, 45.7384, 47.3051],
        [36.8846, 37.2439, 37.7223, 38.4392, 39.8336],
    ],
}
DIGITS = {1: 5, 2: 4, 3: 4}  # decimals printed
#: Two entries where the printed last digit is rounded the other way (0.51 and 0.50 units from the
#: value jaxrod, the wedge's closed form (3.6082748735) and matched shooting (4.1823450) agree on):
#: there the same table's own Rayleigh-Ritz column prints the correctly rounded 3.60827, 4.18234.
RITZ = {(1, 0, 1): 3.60827, (3, 1, 1): 4.18234}  # (i_h, i_b, k)


def _double_tapered(tau_h, tau_b):
    """L = 1, mu_0 = B_0 = 1, Euler-Bernoulli: omega is the frequency parameter itself."""
    breadth, height = np.array([1.0, -tau_b]), np.array([1.0, -tau_h])  # ascending powers
    mu = np.polynomial.polynomial.polymul(breadth, height)
    B = np.polynomial.polynomial.polymul(mu, np.polynomial.polynomial.polypow(height, 2))
    return jaxrod.Rod(
        1.0,
        radius=1.0,
        density=jaxrod.Polynomial(mu),
        stiffness=jaxrod.Polynomial(B),
        model="consistent",
        rotary_inertia=0.0,
    )


@pytest.mark.parametrize("i_h", range(5))
def test_double_tapered_table(i_h):
    for i_b in range(5):
        modes = jaxrod.natural_frequencies(_double_tapered(TAUS[i_h], TAUS[i_b]), 3, shapes=False)
        assert bool(jnp.all(modes.frequency_ok))
        for k in (1, 2, 3):
            want = TABLE[k][i_h][i_b]
            if want is None:
                continue
            got = float(modes.omega[k - 1])
            unit = 10.0 ** -DIGITS[k]
            if (i_h, i_b, k) in RITZ:
                assert abs(got - want) <= 0.52 * unit, (TAUS[i_h], TAUS[i_b], k, got)
                want = RITZ[i_h, i_b, k]
            assert abs(got - want) <= 0.5 * unit, (TAUS[i_h], TAUS[i_b], k, got)


def test_circular_cone_from_material_density():
    """The issue's case: a circular cone falling to r = 0.2 at the tip, one material: with
    `material_density` mu = rho pi R^2 follows; lambda_1 = 6.19639 (the table's cone)."""
    R0, rho, E = 0.05, 7.8, 2.1
    radius = jaxrod.Polynomial([R0, -0.8 * R0])
    rod = jaxrod.Rod(
        1.0,
        radius,
        youngs_modulus=E,
        material_density=rho,
        model="consistent",
        rotary_inertia=0.0,
    )
    modes = jaxrod.natural_frequencies(rod, 3, shapes=False)
    scale = np.sqrt(rho * np.pi * R0**2 / (E * np.pi * R0**4 / 4))
    got = np.asarray(modes.omega) * scale
    np.testing.assert_allclose(got, [6.19639, 18.3855, 39.8336], atol=0.5e-4, rtol=0)
    assert abs(got[0] - 6.19639) <= 0.5e-5


def _bessel_rows(fam, nu, a, x):
    z = 2 * a * np.sqrt(x)
    f = {"j": special.jv, "y": special.yv, "i": special.iv, "k": special.kv}[fam]
    sign = 1.0 if fam == "i" else -1.0
    return [(sign * a) ** k * x ** (-(nu + k) / 2) * f(nu + k, z) for k in range(4)]


def _cone_determinant(lam, ratio, nu):
    """Clamped at the base x0 = 1/(1 - r), free at the tip x1 = r/(1 - r) (L = 1):
    q = (lam x0)^2."""
    x0, x1 = 1 / (1 - ratio), ratio / (1 - ratio)
    a = np.sqrt(lam * x0)
    cols = [_bessel_rows(f, nu, a, x0)[:2] + _bessel_rows(f, nu, a, x1)[2:] for f in "jyik"]
    m = np.array(cols).T
    return np.linalg.det(m / np.linalg.norm(m, axis=0))


def _closed_form_roots(ratio, nu, near):
    return [
        optimize.brentq(_cone_determinant, w * 0.98, w * 1.02, args=(ratio, nu), xtol=1e-14)
        for w in near
    ]


@pytest.mark.parametrize(("ratio", "nu"), [(0.2, 2), (0.5, 2), (0.3, 1)])
def test_cone_and_wedge_closed_form(ratio, nu):
    tau = 1 - ratio
    rod = _double_tapered(tau, tau if nu == 2 else 0.0)  # nu = 1: the wedge, height taper only
    modes = jaxrod.natural_frequencies(rod, 3, shapes=False)
    got = np.asarray(modes.omega)
    want = _closed_form_roots(ratio, nu, got)
    np.testing.assert_allclose(got, want, rtol=1e-10)


def _gauss(n, L):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) * L / 2, w * L / 2


@pytest.mark.parametrize("boundary", ["clamped-free", "pinned-pinned", "free-free"])
def test_modes_orthogonal_for_tapered_rod(boundary):
    """A thick tapered rod (J = mu R^2/4 matters: R/L up to 0.1) with a density of its own."""
    L = 1.0
    rod = jaxrod.Rod(
        L,
        radius=jaxrod.Polynomial([0.1, -0.06]),
        density=jaxrod.Polynomial([2.0, -1.5, 0.4]),
        youngs_modulus=300.0,
        model="consistent",
    )
    s, w = _gauss(96, L)
    # rtol 1e-13: the shapes' own error (shape_error ~1e-12 to 2e-11 for modes 1-4) is what
    # the products measure (measured 0.9-1.3e-11; 3-6e-11 at the default 1e-12)
    tight = diffrax.PIDController(rtol=1e-13, atol=1e-15)
    modes = jaxrod.natural_frequencies(rod, 4, boundary, s=s, stepsize_controller=tight)
    assert bool(modes.ok)
    mu = np.asarray(jax.vmap(rod.density)(jnp.asarray(s)))
    J = mu * np.asarray(jax.vmap(rod.radius)(jnp.asarray(s))) ** 2 / 4
    y, th = np.asarray(modes.y), np.asarray(modes.theta)
    gram = (y * mu * w) @ y.T + (th * J * w) @ th.T
    norm = np.sqrt(np.outer(np.diag(gram), np.diag(gram)))
    off = np.abs(gram / norm - np.eye(4)).max()
    assert off < 1e-10, off


def _seed_twin(rod_kwargs):
    """A seed rod and the consistent rod with the same constant density and J = rho I."""
    seed = jaxrod.Rod(**rod_kwargs)
    rho = rod_kwargs["density"]
    radius = seed.radius
    twin = jaxrod.Rod(
        **rod_kwargs,
        model="consistent",
        rotary_inertia=jaxrod.Function(
            lambda s, p: p[0] * jnp.pi * p[1](s) ** 4 / 4, (rho, radius)
        ),
    )
    return seed, twin


def test_seed_is_the_constant_density_case():
    seed, twin = _seed_twin(
        dict(length=1.0, radius=jaxrod.Exponential(0.3, -0.7), density=1.3, youngs_modulus=40.0)
    )
    a = jaxrod.natural_frequencies(seed, 4, shapes=False).omega
    b = jaxrod.natural_frequencies(twin, 4, shapes=False).omega
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-11)
    drive = jaxrod.Drive(1.1, [jaxrod.Mode(2.0, [0.1, -0.3, 0.2, 0.05], [0.0, 0.2, -0.1, 0.3])])
    t = jnp.linspace(0.0, 3.0, 7)
    s = jnp.linspace(0.0, 1.0, 33)
    ra = jaxrod.simulate(jaxrod.Scene(seed, drive), "continuous", s=s, t=t)
    rb = jaxrod.simulate(jaxrod.Scene(twin, drive), "continuous", s=s, t=t)
    for key in ("theta", "kappa", "r"):
        np.testing.assert_allclose(getattr(rb, key), getattr(ra, key), rtol=1e-9, atol=1e-12)
    assert "model: consistent" in rb.validity.report()
    assert rb.validity.as_dict()["model"] == "consistent"
    assert "model:" not in ra.validity.report() and "model" not in ra.validity.as_dict()


def _physical_driven(mu, B, J, L, omega, h, s):
    """(y, theta, M, n1) at `s` (rows) of the cos component for y(0) = h, theta(0) = 0,
    M(L) = n1(L) = 0: scipy DOP853 in these variables, no jaxrod."""

    def rhs(x, u):
        u = u.reshape(4, 4)
        y, th, M, n = u
        return np.stack([th, M / B(x), -n - omega**2 * J(x) * th, -(omega**2) * mu(x) * y]).ravel()

    sol = integrate.solve_ivp(
        rhs, (0, L), np.eye(4).ravel(), method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True
    )
    phi_L = sol.y[:, -1].reshape(4, 4)
    # unknowns M(0), n1(0); y(0) = h, theta(0) = 0
    a = phi_L[2:, 2:]
    c = np.linalg.solve(a, -phi_L[2:, 0] * h)
    u0 = np.array([h, 0.0, c[0], c[1]])
    return np.array([sol.sol(x).reshape(4, 4) @ u0 for x in s]).T


def test_driven_rod_against_physical_solve():
    L, E = 1.0, 50.0
    radius = jaxrod.Polynomial([0.12, -0.07])
    density = jaxrod.Polynomial([1.0, -0.6])
    rod = jaxrod.Rod(L, radius, density, E, model="consistent")
    P, h = 2.3, 0.01
    mode = jaxrod.boundary_mode(rod, 1.0, P, base=jaxrod.Heaved(h), end="free")
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]))
    s = np.linspace(0.0, L, 21)
    res = jaxrod.simulate(scene, "continuous", s=s, t=jnp.zeros(1))

    def mu(x):
        return 1.0 - 0.6 * x

    def R(x):
        return 0.12 - 0.07 * x

    want = _physical_driven(
        mu, lambda x: E * np.pi * R(x) ** 4 / 4, lambda x: mu(x) * R(x) ** 2 / 4, L, P, h, s
    )
    np.testing.assert_allclose(np.asarray(res.theta[0]), want[1], rtol=1e-8, atol=1e-12 * h)
    # the resonance curve at the same frequency: the tip's displacement and angle
    resp = jaxrod.frequency_response(rod, [P], jaxrod.Heaved(h), "free")
    assert bool(resp.ok[0])
    np.testing.assert_allclose(float(resp.tip_cos[0]), want[0, -1], rtol=1e-8)
    np.testing.assert_allclose(float(resp.tip_angle[0]), abs(want[1, -1]), rtol=1e-8)
    assert abs(float(resp.tip_sin[0])) <= 1e-12 * h


def _fit_problem(base, fit, scheme="continuous"):
    """A fitting problem on `base` (data in the demo's units), as `fitting.build_problem` makes
    one, without a target: only the map from parameters to a prediction is exercised."""
    import fitting
    from fitting.demo import DEMO_LENGTH, DEMO_PERIOD

    L, w0 = DEMO_LENGTH, 2 * np.pi / DEMO_PERIOD
    s = np.linspace(0.0, L, 21)
    t = np.linspace(0.0, DEMO_PERIOD, 12, endpoint=False)
    prob = fitting.Problem(
        base_scene=base,
        s_nd=jnp.asarray(s / L),
        t_nd=jnp.asarray(t * w0),
        data=jnp.zeros((12, 21, 2)),
        weights=jnp.ones((12, 21)) / 252,
        base_nd=jnp.asarray([0.3, -0.2]) / L,
        precond=jnp.ones((1, 4)),
        fixed_gamma=jnp.zeros((1, 4)),
        fixed_delta=jnp.zeros((1, 4)),
        family_fixed=None,
        length=L,
        period=DEMO_PERIOD,
        P0=1.0,
        modes=(1.0,),
        fit=fit,
        radius_family="logspline",
        knots=3,
        scheme=scheme,
        amplitude="equation",
        on="centerline",
        quad_panels=8,
    )
    return prob, s, t


@pytest.mark.parametrize("mass", ["material_density", "density_and_rotary_inertia"])
def test_fitting_nondimensionalisation_is_exact_for_the_consistent_model(mass):
    r"""Fitting works in L = 1, period $2\pi$; the consistent model's $\mu' = \mu L^2\omega_0^2$,
    $J' = J\omega_0^2$ (`fitting._problem`'s docstring) make the map back exact: the fit's
    prediction equals `jaxrod.simulate` of the scene in data units, with a fitted radius (which
    $\mu = \rho_m\pi R^2$ and the default $J = \mu R^2/4$ follow) and a fitted stiffness."""
    import fitting
    from fitting.demo import DEMO_LENGTH as L
    from fitting.demo import demo_scene

    demo = demo_scene()
    if mass == "material_density":
        kw = dict(material_density=1.0 / (np.pi * 0.25))  # mu(0) = 1, J = mu R^2/4 by default
    else:
        kw = dict(
            density=jaxrod.Exponential(1.3, -0.2), rotary_inertia=jaxrod.Exponential(0.05, 0.3)
        )
    rod = jaxrod.Rod(
        L, demo.rod.radius, youngs_modulus=demo.rod.youngs_modulus, model="consistent", **kw
    )
    base = jaxrod.Scene(rod, demo.drive, base=(0.3, -0.2))
    prob, s, t = _fit_problem(base, ("radius", "gamma", "delta", "stiffness"))
    params = fitting.params_from_scene(prob, base)
    params["radius"] = params["radius"] + jnp.asarray([0.1, -0.05, 0.2])  # not the base's R
    params["stiffness"] = jnp.asarray(0.3)
    data_scene = prob.scene_data(params)
    assert data_scene.rod.model == "consistent"
    want = jaxrod.simulate(data_scene, s=s, t=t, outputs=("r",)).r
    got = prob.predict_nd(params) * L
    assert float(jnp.ptp(want[:, -1, 1])) > 0.1 * L  # the tip moves
    # both sides are the core's own solves at rtol 1e-11 and resolved quadrature
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=0, atol=1e-9 * L)


def test_fitting_refuses_what_the_consistent_model_has_not():
    """The consistent model has no prefix scheme, and `drag` needs a medium: named errors."""
    import fitting

    rod = jaxrod.Rod(1.0, 0.1, model="consistent")
    scene = jaxrod.Scene(rod, jaxrod.Drive(1.0, [jaxrod.Mode(1.0, [0.0] * 4, [0.0] * 4)]))
    phase = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    target = fitting.validate_target(
        dict(t=phase / (2 * np.pi), tip=np.stack([np.ones(8), 0.1 * np.sin(phase)], 1), length=1.0)
    )
    config = fitting.FitConfig(fit=("gamma", "delta"), scheme="prefix")
    with pytest.raises(fitting.FitConfigError, match="consistent.*prefix"):
        fitting.build_problem(target, config, scene)
    # a drag factor without a medium to scale (fits in a medium: tests/test_fit_medium.py)
    config = fitting.FitConfig(fit=("gamma", "delta", "drag"), scheme="continuous")
    with pytest.raises(fitting.FitConfigError, match="'drag'.*no medium"):
        fitting.build_problem(target, config, scene)


def test_bad_combinations_are_named():
    kw = dict(length=1.0, radius=0.1)
    with pytest.raises(ValueError, match="`model`"):
        jaxrod.Rod(**kw, model="physical")
    with pytest.raises(ValueError, match="`material_density`"):
        jaxrod.Rod(**kw, material_density=2.0)  # the seed model has no such thing
    with pytest.raises(ValueError, match="`rotary_inertia`"):
        jaxrod.Rod(**kw, rotary_inertia=0.0)
    with pytest.raises(ValueError, match="`density`.*`material_density`"):
        jaxrod.Rod(**kw, density=2.0, material_density=2.0, model="consistent")
    with pytest.raises(ValueError, match="`material_density`"):
        jaxrod.Rod(**kw, material_density=-1.0, model="consistent")
    with pytest.raises(ValueError, match="`rotary_inertia`"):
        jaxrod.Rod(**kw, rotary_inertia=-1.0, model="consistent")
    with pytest.raises(ValueError, match="`b_prime`"):
        jaxrod.Rod(**kw, b_prime="zero", model="consistent")
    with pytest.raises(ValueError, match="`b_prime`"):
        jaxrod.Rod(**kw, b_prime=lambda s: 0.0 * s, model="consistent")
    rod = jaxrod.Rod(**kw, model="consistent")
    drive = jaxrod.Drive(1.0, [jaxrod.Mode(1.0, [0.0, 1.0, 0.0, 0.0], [0.0] * 4)])
    scene = jaxrod.Scene(rod, drive)
    with pytest.raises(ValueError, match="`scheme`"):
        jaxrod.simulate(scene, "prefix")
    with pytest.raises(ValueError, match="`amplitude`"):
        jaxrod.simulate(scene, "continuous", amplitude="appendix")


CONE_TOML = """
[rod]
model = "consistent"
length = 1.0
radius = "0.05 * (1 - 0.8 * s)"
material_density = 7.8
youngs_modulus = 2.1
rotary_inertia = 0
[drive]
P = 1.0
modes = [{ m = 1, base = { heaved = 0.01 }, end = "free" }]
"""


def test_scene_file_and_modes_command(tmp_path, capsys):
    import jaxrod_cli
    from jaxrod.io import scene_from_toml

    spec = scene_from_toml(CONE_TOML, "cone.toml")
    assert scene_from_toml(spec.to_toml(), "again.toml").data == spec.data
    rod = spec.build().rod
    assert rod.model == "consistent"
    omega = float(jaxrod.natural_frequencies(rod, 3, shapes=False).omega[0])
    scale = np.sqrt(7.8 * np.pi * 0.05**2 / (2.1 * np.pi * 0.05**4 / 4))
    assert abs(omega * scale - 6.19639) <= 0.5e-5  # the table's cone, as above
    path = tmp_path / "cone.toml"
    path.write_text(CONE_TOML)
    code = jaxrod_cli.main(["modes", str(path), "--n", "3"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert f"{omega:.8g}" in out.out


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('model = "consistent"\n', "", "rod.material_density"),
        ("rotary_inertia = 0\n", 'rotary_inertia = 0\nb_prime = "zero"\n', "rod.b_prime"),
        ("material_density = 7.8\n", "material_density = 7.8\ndensity = 1.0\n", "rod.density"),
        ("rotary_inertia = 0\n", "rotary_inertia = -1\n", "rod.rotary_inertia"),
        ('model = "consistent"\n', 'model = "physical"\n', "rod.model"),
        (
            'modes = [{ m = 1, base = { heaved = 0.01 }, end = "free" }]\n',
            "modes = [{ m = 1, gamma = [0, 1, 0, 0], delta = [0, 0, 0, 0] }]\n"
            '[solve]\nscheme = "prefix"\n',
            "solve.scheme",
        ),
    ],
)
def test_scene_file_bad_combinations(old, new, key):
    from jaxrod.io import SceneError, scene_from_toml

    assert old in CONE_TOML
    with pytest.raises(SceneError) as err:
        scene_from_toml(CONE_TOML.replace(old, new), "bad.toml")
    assert err.value.key == key, err.value


def test_fit_recovers_a_consistent_rod(tmp_path):
    """A fit of a synthetic target made by a consistent rod (one material: mu and J follow the
    fitted radius) recovers its R(s), gamma and delta within 4 standard errors, with a loss no
    worse than the truth's (a feasible point), and writes a fit.toml of the consistent model that
    simulates to the fitted prediction."""
    import tomllib

    import fitting
    from fitting.demo import DEMO_LENGTH as L
    from fitting.demo import DEMO_NOISE, DEMO_PERIOD, demo_scene

    demo = demo_scene()
    rod = jaxrod.Rod(
        L,
        demo.rod.radius,
        youngs_modulus=demo.rod.youngs_modulus,
        model="consistent",
        material_density=1.0 / (np.pi * 0.25),
    )
    truth_scene = jaxrod.Scene(rod, demo.drive)
    s = np.linspace(0.0, L, 21)
    t = np.linspace(0.0, DEMO_PERIOD, 12, endpoint=False)
    path = tmp_path / "target.npz"
    target = fitting.synthetic_target(truth_scene, s, t, noise=DEMO_NOISE, seed=5)
    np.savez(path, **target)
    config = fitting.FitConfig(
        fit=("radius", "gamma", "delta"),
        knots=3,
        scheme="continuous",
        starts=1,
        method="varpro",
        adam_steps=15,
        lbfgs_steps=40,
        polish_steps=10,
    )
    res = fitting.fit(path, config, base_scene=truth_scene, progress=False)
    prob = res.problem
    truth = fitting.params_from_scene(prob, truth_scene)
    assert res.loss <= float(prob.loss(truth)) * (1 + 1e-6)
    analysis = fitting.analyse(prob, res.params)
    keys = sorted(res.params)
    x = np.concatenate([np.ravel(np.asarray(res.params[k])) for k in keys])
    xt = np.concatenate([np.ravel(np.asarray(truth[k])) for k in keys])
    z = (x - xt) / np.asarray(analysis["se"], float)
    assert np.all(np.abs(z) < 4.0), dict(zip(analysis["names"], np.round(z, 2), strict=True))
    fitting.write_outputs(res, str(tmp_path / "out"))
    spec = tomllib.loads((tmp_path / "out" / "fit.toml").read_text())
    assert spec["rod"]["model"] == "consistent" and "material_density" in spec["rod"]
    scene = jaxrod.load_scene(tmp_path / "out" / "fit.toml")
    r = jaxrod.simulate(scene, s=s, t=t, outputs=("r",)).r
    want = prob.predict_nd(res.params) * L
    np.testing.assert_allclose(np.asarray(r), np.asarray(want), rtol=0, atol=1e-8 * L)


CONSISTENT_SWEEP = """
[scene]
name = "consistent-sweep"
[rod]
model = "consistent"
length = 1.0
radius = { family = "exponential", scale = 0.1, rate = -0.5 }
material_density = 30.0
youngs_modulus = 1e4
[drive]
P = 1.0
modes = [{ m = 1, gamma = [0.1, 0.2, -0.1, 0.05], delta = [0.0, 0.1, 0.0, -0.1] }]
[solve]
scheme = "continuous"
points = 9
frames = 5
t_end = 6.0
"""


def test_batches_and_sweeps_of_consistent_rods(tmp_path):
    """A batch of consistent rods is each member alone (the same arithmetic vmapped: 1e-12, as
    tests/test_vmap.py bounds it); a batch mixing the models is a named error; every cell of a
    sweep of a consistent scene over its material density and taper equals a direct simulation
    at the sweep's panels."""
    import xarray as xr

    from jaxrod.io import read_scene
    from jaxrod.sweep import SweepPlan, parse_axis, run_sweep

    path = tmp_path / "scene.toml"
    path.write_text(CONSISTENT_SWEEP)
    spec = read_scene(str(path))
    a = spec.build()
    b = spec.replace_keys(["rod.material_density=45.0"]).build()
    s, t = np.linspace(0.0, 1.0, 9), np.linspace(0.0, 6.0, 5)
    batch = jaxrod.simulate_batch([a, b], s=s, t=t)
    for i, scene in enumerate((a, b)):
        one = jaxrod.simulate(scene, s=s, t=t)
        np.testing.assert_allclose(np.asarray(batch.r[i]), np.asarray(one.r), rtol=0, atol=1e-12)
    seed = jaxrod.Scene(jaxrod.Rod(1.0, a.rod.radius, a.rod.density, 1e4), a.drive)
    with pytest.raises(ValueError, match="`rod.model`"):
        jaxrod.simulate_batch([a, seed], s=s, t=t)

    plan = SweepPlan(
        (parse_axis("rod.material_density=20,40"), parse_axis("rod.radius.rate=-0.8,0.3")),
        chunk=4,
    )
    out = str(tmp_path / "s.zarr")
    report = run_sweep(spec, plan, out, tips=True, progress=False)
    assert report.complete and report.cells == 4
    ds = xr.open_zarr(out)
    for cell in range(plan.n_cells):
        idx = np.unravel_index(cell, plan.shape)
        values = {ax.key: ax.values[i] for ax, i in zip(plan.axes, idx, strict=True)}
        at = ds.isel(dict(zip(ds.valid.dims, idx, strict=True)))
        scene = spec.replace_keys([f"{k}={v!r}" for k, v in values.items()]).build()
        assert scene.rod.model == "consistent"
        scheme = jaxrod.Continuous(quadrature=jaxrod.GaussPanels(3, int(at.quad_panels)))
        res = jaxrod.simulate(scene, scheme, t=t, throw=False)
        assert bool(at.valid) == bool(res.validity.ok)
        np.testing.assert_allclose(at.tip.values, np.asarray(res.tip), rtol=0, atol=1e-12)
