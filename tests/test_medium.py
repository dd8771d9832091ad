r"""A rod in a viscous medium (issue 27, `jaxrod.model._medium`), checked from outside.

References, none sharing code with jaxrod:

- **Closed form.** A uniform filament ($B$, $\mu$, $\xi_\perp$ constant, $J = 0$) obeys
  $B y'''' = -\mu y_{tt} - \xi_\perp y_t$; with $y = \mathrm{Re}[Y e^{-i\omega t}]$,
  $B Y'''' = (\omega^2\mu + i\omega\xi_\perp)Y$, so $Y = \sum_j c_j e^{k_j s}$,
  $k_j^4 = (\omega^2\mu + i\omega\xi_\perp)/B$ (Machin 1958, J. Exp. Biol. 35, 796, for
  $\mu = 0$; Wiggins & Goldstein 1998, Phys. Rev. Lett. 80, 3879). The four $c_j$ solve a 4x4
  system in NumPy (a heaved base with its angle held, or a pitched one, and a free tip:
  $Y'' = Y''' = 0$), each exponential taken from the end where it is largest (no overflow).
  jaxrod's $\theta(s, t)$ against $\mathrm{Re}[Y'(s)e^{-i\omega t}]$: to 1e-8 relative.
- **The direction of the wave.** Driven at the base, the phase of $\theta$ grows along $s$ (its
  peak comes later farther out): measured from jaxrod's frames by projecting on $\cos\omega t$,
  $\sin\omega t$ over one period, so the test reads the time domain, not the convention.
- **The semi-infinite filament.** Far from both ends of a long filament without mass only the
  slowest-decaying root $k = \kappa e^{i5\pi/8}$, $\kappa = (\omega\xi_\perp/B)^{1/4}$, remains
  (Machin 1958): $\theta'/\theta \to k$, decay length $1/(\kappa\sin(\pi/8))$.
- **The vacuum limit.** $\xi_\perp \to 0$ approaches the vacuum's results linearly in $\xi_\perp$;
  no medium is the vacuum itself (the bitwise compare of `benchmarks.bitwise` checks that no
  number of a vacuum changed).
- **Propulsion at small amplitude** (Wiggins & Goldstein 1998; Lauga 2007, Phys. Rev. E 75,
  041916): to second order the mean thrust is $-(\omega/2)\int(\xi_\perp - \xi_\parallel)
  \mathrm{Im}(Y\bar Y')\,ds$ and the dissipation $(\omega^2/2)\int\xi_\perp|Y|^2ds$ (derived in
  `jaxrod._propulsion`), from the closed form above; the power the base puts in,
  $\langle -n_1\dot y - B\theta'\dot\theta\rangle$ at $s = 0$, equals the dissipation (the
  power balance). jaxrod's `propulsion` evaluates the force on its nonlinear frames.
- **The rules** of `Viscous.from_viscosity` against their formulas (Lighthill 1976; Gray &
  Hancock 1955; Lauga & Powers 2009), written out here.
"""

import math

import numpy as np
import pytest

import jaxrod

OMEGA = 2 * math.pi


def _rod(L=1.0, mu=0.0, B=1.0):
    return jaxrod.Rod(L, 0.01, density=mu, stiffness=B, model="consistent", rotary_inertia=0.0)


def _scene(rod, xi, base, P=OMEGA, tip="free"):
    water = jaxrod.Viscous(normal=xi, tangential=xi / 2)
    mode = jaxrod.boundary_mode(rod, 1, P, base, tip, medium=water)
    return jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=water)


def _closed_form(B, mu, xi, omega, L, s, heave=0.0, pitch=0.0, orders=3):
    """`(Y(s), Y'(s), Y''(s), ...)` (`orders` of them) of the uniform filament, heaved
    (`heave`, angle held) or pitched (`pitch`, position held) at the base, free at the tip."""
    q = (omega**2 * mu + 1j * omega * xi) / B
    k = q**0.25 * np.exp(0.5j * np.pi * np.arange(4))
    shift = np.where(k.real > 0, L, 0.0)  # e^{k (s - shift)}: at most 1 on [0, L]

    def basis(x, order):
        return k**order * np.exp(np.multiply.outer(x - 0.0, k) - k * shift)

    zero, end = np.zeros(1), np.full(1, L)
    rows = np.concatenate(
        [
            basis(zero, 0),
            basis(zero, 1),
            basis(end, 2),
            basis(end, 3),
        ]
    )
    c = np.linalg.solve(rows, np.array([heave, pitch, 0.0, 0.0], complex))
    return tuple(basis(s, j) @ c for j in range(orders))


#: One size for every run here (41 points, 16 frames over one period): one compiled program.
N_S, N_T = 41, 16


def _coefficients(scene, s, omega):
    """jaxrod's complex amplitudes of theta and kappa at `s`, read from its frames over one period
    (`theta = Re[Theta e^{-i omega t}] = a1 cos + a2 sin`, `Theta = a1 + i a2`: the projection on
    16 equally spaced frames is exact for one harmonic), and the validity."""
    t = np.arange(N_T) * (2 * np.pi / omega) / N_T
    res = jaxrod.simulate(scene, s=s, t=t, outputs=("theta", "kappa"))
    e = np.exp(1j * omega * t)[:, None]  # 2 mean(f e^{i w t}) = a1 + i a2 for f = a1 cos + a2 sin
    theta = 2 * np.mean(np.asarray(res.theta) * e, axis=0)
    kappa = 2 * np.mean(np.asarray(res.kappa) * e, axis=0)
    return theta, kappa, res


@pytest.mark.parametrize(
    "mu, drive",
    [(0.0, "heave"), (0.3, "heave"), (0.0, "pitch")],
    ids=["viscous-heave", "massive-heave", "viscous-pitch"],
)
def test_uniform_filament_closed_form(mu, drive):
    B, xi, L = 1.0, 50.0, 1.0  # kappa L = (2 pi 50)^(1/4) = 4.2
    h, a = (1e-3, 0.0) if drive == "heave" else (0.0, 1e-3)
    base = jaxrod.Heaved(h, 0.4) if drive == "heave" else jaxrod.Pitched(a, 0.4)
    s = np.linspace(0.0, L, N_S)
    theta, kappa, res = _coefficients(_scene(_rod(L, mu, B), xi, base), s, OMEGA)
    assert bool(res.validity.ok)
    _, dY, ddY = _closed_form(B, mu, xi, OMEGA, L, s, heave=h, pitch=a)
    want_theta, want_kappa = dY * np.exp(0.4j), ddY * np.exp(0.4j)  # the drive's phase 0.4
    assert np.max(np.abs(theta - want_theta)) / np.max(np.abs(dY)) < 1e-8
    assert np.max(np.abs(kappa - want_kappa)) / np.max(np.abs(ddY)) < 1e-8


#: A long filament without mass: kappa = (omega xi / B)^(1/4) = 1, kappa L = 22.
LONG = dict(B=1.0, xi=1.0, omega=1.0, L=22.0)


def _long():
    B, xi, omega, L = LONG["B"], LONG["xi"], LONG["omega"], LONG["L"]
    s = np.linspace(0.0, L, N_S)
    scene = _scene(_rod(L, 0.0, B), xi, jaxrod.Heaved(1e-3), P=omega)
    theta, kappa, res = _coefficients(scene, s, omega)
    # the roots neglected far from the ends, relative to the slow one kappa e^{i 5 pi/8}: the
    # fast e^{-(cos(pi/8) - sin(pi/8)) s} from the base and the tip's reflection
    # e^{-2 sin(pi/8)(L - s)}, with O(1) coefficients
    c, d = math.cos(math.pi / 8), math.sin(math.pi / 8)
    bound = np.exp(-(c - d) * s) + np.exp(-2 * d * (L - s))
    return s, theta, kappa, res, bound


def test_wave_travels_away_from_the_driven_base():
    s, theta, _, res, bound = _long()
    assert bool(res.validity.ok)
    # theta = |Theta| cos(t - arg Theta): its peak comes at t = arg Theta, later where it is larger
    phi = np.unwrap(np.angle(theta[1:]))  # (theta = 0 at the base, whose angle is held)
    assert np.all(np.diff(phi[: int(0.75 * N_S)]) > 0), "the phase must lag more farther out"
    # at the rate of the slow root's wavenumber Im k = kappa cos(pi/8) where it dominates
    inner = (s[1:] >= 8.0) & (s[1:] <= 14.0)
    slope = np.polyfit(s[1:][inner], phi[inner], 1)[0]
    assert abs(slope - math.cos(math.pi / 8)) < 3 * bound[1:][inner].max()


def test_semi_infinite_decay():
    s, theta, kappa, res, bound = _long()
    inner = (s >= 8.0) & (s <= 14.0)
    s, theta, kappa, bound = s[inner], theta[inner], kappa[inner], bound[inner]
    B, xi, omega, L = LONG["B"], LONG["xi"], LONG["omega"], LONG["L"]
    k_slow = (omega * xi / B) ** 0.25 * np.exp(5j * np.pi / 8)
    err = np.abs(kappa / theta - k_slow) / abs(k_slow)
    assert np.all(err < 3 * bound), (err, bound)
    # the decay of the amplitude: e^{-s kappa sin(pi/8)}
    rate = -np.polyfit(s, np.log(np.abs(theta)), 1)[0]
    assert abs(rate - math.sin(math.pi / 8)) < 3 * bound.max()
    # and the closed form (NumPy) agrees to the shooting's rounding: the BVP's condition number
    # times the unit roundoff (it is e^{kappa L cos(pi/8)} large here, 1e9)
    _, dY, _ = _closed_form(B, 0.0, xi, omega, L, s, heave=1e-3)
    tol = 10 * float(res.validity.bvp_cond) * np.finfo(float).eps
    assert np.max(np.abs(theta - dY)) / np.max(np.abs(dY)) < tol


def test_small_drag_is_continuous_with_the_vacuum():
    rod = _rod(1.0, 1.0, 1.0)
    P = 3.0
    mode = jaxrod.boundary_mode(rod, 1, P, jaxrod.Heaved(1e-3))
    vac = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]))
    s = np.linspace(0.0, 1.0, N_S)
    base, _, _ = _coefficients(vac, s, P)
    again, _, _ = _coefficients(jaxrod.Scene(rod, vac.drive, medium=None), s, P)
    assert np.array_equal(again, base)
    diffs = []
    for eps in (1e-6, 2e-6):
        th, _, _ = _coefficients(_scene(rod, eps * P, jaxrod.Heaved(1e-3), P=P), s, P)
        diffs.append(np.max(np.abs(th - base)) / np.max(np.abs(base)))
    # first order in xi / (omega mu) = eps: the change doubles with the drag, and is that small
    assert 0 < diffs[0] < 1e-4
    assert abs(diffs[1] / diffs[0] - 2) < 1e-2


def test_rules_of_from_viscosity():
    a0, L, mu_f, lam = 0.1, 50.0, 1e-3, 30.0
    rod = jaxrod.Rod(
        L, jaxrod.Polynomial([a0, -0.001]), density=0.0, stiffness=1.0, model="consistent"
    )
    for s in (0.0, 20.0, 50.0):
        a = a0 - 0.001 * s
        cases = {
            "lighthill": (
                4 * np.pi * mu_f / (np.log(2 * 0.09 * lam / a) + 0.5),
                2 * np.pi * mu_f / np.log(2 * 0.09 * lam / a),
            ),
            "gray-hancock": (
                4 * np.pi * mu_f / (np.log(2 * lam / a) + 0.5),
                2 * np.pi * mu_f / (np.log(2 * lam / a) - 0.5),
            ),
            "slender-body": (
                4 * np.pi * mu_f / (np.log(L / a) + 0.5),
                2 * np.pi * mu_f / (np.log(L / a) - 0.5),
            ),
        }
        for rule, (perp, par) in cases.items():
            kw = {} if rule == "slender-body" else {"wavelength": lam}
            m = jaxrod.Viscous.from_viscosity(mu_f, rule, rod=rod, **kw)
            assert float(m.normal(s)) == pytest.approx(perp, rel=1e-13)
            assert float(m.tangential(s)) == pytest.approx(par, rel=1e-13)


def test_refusals():
    rod = _rod()
    with pytest.raises(ValueError, match="`normal`"):
        jaxrod.Viscous(normal=0.0, tangential=1.0)
    with pytest.raises(ValueError, match="`tangential`"):
        jaxrod.Viscous(normal=1.0, tangential=-1.0)
    with pytest.raises(ValueError, match="`rule`"):
        jaxrod.Viscous.from_viscosity(1e-3, "stokes", rod=rod)
    with pytest.raises(ValueError, match="`wavelength`"):
        jaxrod.Viscous.from_viscosity(1e-3, "lighthill", rod=rod)
    with pytest.raises(ValueError, match="`viscosity`"):
        jaxrod.Viscous.from_viscosity(-1.0, "slender-body", rod=rod)
    with pytest.raises(ValueError, match="`normal`"):  # a rod too thick for ln(L/a)
        jaxrod.Viscous.from_viscosity(1e-3, "slender-body", rod=jaxrod.Rod(1.0, 2.0))
    with pytest.raises(ValueError, match="`medium`"):
        jaxrod.Scene(
            rod, jaxrod.Drive(1.0, [jaxrod.Mode(1, [0, 0, 0, 0], [0, 0, 0, 0])]), medium="water"
        )
    scene = _scene(rod, 5.0, jaxrod.Heaved(1e-3))
    with pytest.raises(ValueError, match="`scheme`"):
        jaxrod.simulate(scene, "prefix")
    # the seed's model takes a medium as well (test_medium_models.py), in either scheme
    # (test_medium_prefix.py); the consistent model has no prefix scheme
    seed_mode = jaxrod.boundary_mode(
        jaxrod.Rod(1.0, 0.01), 1, 1.0, jaxrod.Heaved(1e-3), medium=jaxrod.Viscous(1.0, 1.0)
    )
    assert seed_mode.bvp.medium == "viscous"
    # damped modes continue from the vacuum's, which a massless rod has none of
    with pytest.raises(ValueError, match=r"damped modes of a rod with `density` 0 .*positive"):
        jaxrod.natural_frequencies(scene, 2, "clamped-free", shapes=False)
    with pytest.raises(ValueError, match="initial-value modes"):  # in a medium: test_fit_medium
        jaxrod.theta_basis(scene)
    # a mode whose physical ends were derived for another medium than the scene's
    with pytest.raises(ValueError, match=r"`drive.modes\[0\]`.*viscous medium.*vacuum"):
        jaxrod.Scene(rod, scene.drive)
    massive = jaxrod.Rod(1.0, 0.01, 1.0, 1.0, model="consistent", rotary_inertia=0.0)
    in_vacuum = jaxrod.boundary_mode(massive, 1, OMEGA, jaxrod.Heaved(1e-3))
    with pytest.raises(ValueError, match=r"`drive.modes\[0\]`.*vacuum medium.*Viscous"):
        jaxrod.Scene(massive, jaxrod.Drive(OMEGA, [in_vacuum]), medium=jaxrod.Viscous(1.0, 1.0))
    # a rod without mass: allowed in a medium (above), refused in a vacuum, naming the density
    vac = jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [jaxrod.Mode(1, [0, 1e-3, 0, 0], [0, 0, 0, 0])]))
    with pytest.raises(ValueError, match="no medium"):
        jaxrod.propulsion(vac)
    with pytest.raises(ValueError, match="`density` must be positive"):
        jaxrod.simulate(vac, s=[0.0, 1.0], t=[0.0])


@pytest.mark.parametrize(
    "mu, drive",
    [(0.0, "heave"), (0.0, "pitch"), (0.3, "heave")],
    ids=["viscous-heave", "viscous-pitch", "massive-heave"],
)
def test_propulsion_small_amplitude(mu, drive):
    B, xi, L = 1.0, 50.0, 1.0
    h, a = (1e-5, 0.0) if drive == "heave" else (0.0, 1e-5)
    base = jaxrod.Heaved(h, 0.4) if drive == "heave" else jaxrod.Pitched(a, 0.4)
    out = jaxrod.propulsion(_scene(_rod(L, mu, B), xi, base))
    assert bool(out.validity.ok)
    x, w = np.polynomial.legendre.leggauss(64)
    s, w = (x + 1) / 2 * L, w * L / 2
    Y, dY, _, _ = _closed_form(B, mu, xi, OMEGA, L, s, heave=h, pitch=a, orders=4)
    thrust = -(OMEGA / 2) * (xi - xi / 2) * np.sum(w * np.imag(Y * np.conj(dY)))
    dissipation = OMEGA**2 / 2 * xi * np.sum(w * np.abs(Y) ** 2)
    # the power the base puts in: the actuator's force -n1 = B y''' and torque -B y'' (J = 0)
    Y0, dY0, ddY0, d3Y0 = _closed_form(B, mu, xi, OMEGA, L, np.zeros(1), h, a, orders=4)
    v0, w0 = -1j * OMEGA * Y0[0], -1j * OMEGA * dY0[0]
    power_in = 0.5 * np.real(B * d3Y0[0] * np.conj(v0)) - 0.5 * np.real(B * ddY0[0] * np.conj(w0))
    assert power_in == pytest.approx(dissipation, rel=1e-12)  # the closed form's balance
    # the terms of order (kappa h)^2 = 2e-9 relative that the small-amplitude forms leave out
    assert float(out.thrust) == pytest.approx(thrust, rel=1e-8)
    assert float(out.dissipation) == pytest.approx(power_in, rel=1e-8)
    assert thrust > 0  # the wave travels to the tip: the fluid pushes the rod towards its base
    assert float(out.sperm_number[0]) == pytest.approx(L * (xi * OMEGA / B) ** 0.25, rel=1e-14)


TOML = """
[rod]
length = 1.0
radius = 0.01
density = 0.0
bending_stiffness = 1.0
rotary_inertia = 0.0
model = "consistent"

[medium]
{medium}

[drive]
P = 6.283185307179586
modes = [{{ m = 1, base = {{ heaved = 1e-3, phase = 0.4 }}, end = "free" }}]
"""


def test_scene_file_medium():
    from jaxrod.io import SceneError, dump_toml, scene_from_toml

    spec = scene_from_toml(TOML.format(medium="normal = 50.0\ntangential = 25.0"))
    scene = spec.build()
    s = np.linspace(0.0, 1.0, N_S)
    theta, _, res = _coefficients(scene, s, OMEGA)
    _, dY, _ = _closed_form(1.0, 0.0, 50.0, OMEGA, 1.0, s, heave=1e-3)
    assert np.max(np.abs(theta - dY * np.exp(0.4j))) / np.max(np.abs(dY)) < 1e-8
    again = scene_from_toml(dump_toml(spec.data)).build()  # the tables written and read back
    assert float(again.medium.normal(0.5)) == 50.0
    rule = scene_from_toml(TOML.format(medium='viscosity = 1e-3\nrule = "slender-body"')).build()
    want = 4 * np.pi * 1e-3 / (np.log(1.0 / 0.01) + 0.5)
    assert float(rule.medium.normal(0.0)) == pytest.approx(want, rel=1e-13)
    bad = {
        'viscosity = 1e-3\nrule = "lighthill"': "wavelength",  # the rule needs it
        "normal = 50.0": "medium.tangential",
        "normal = 1.0\ntangential = 1.0\nviscosity = 1.0": "medium.normal",
        "normal = -1.0\ntangential = 1.0": "medium.normal",
        "drag = 1.0": "drag",
    }
    for text, key in bad.items():
        with pytest.raises(SceneError, match=key):
            scene_from_toml(TOML.format(medium=text)).build()
    seed = TOML.format(medium="normal = 1.0\ntangential = 1.0").replace('model = "consistent"', "")
    spec = scene_from_toml(seed.replace("rotary_inertia = 0.0\n", ""))  # the seed's model too
    assert spec.build().rod.model == "seed"


def test_gradients_of_thrust_against_finite_differences():
    import jax

    def thrust(xi, B):
        rod = jaxrod.Rod(1.0, 0.01, density=0.0, stiffness=B, model="consistent", rotary_inertia=0)
        water = jaxrod.Viscous(normal=xi, tangential=xi / 2)
        mode = jaxrod.boundary_mode(rod, 1, OMEGA, jaxrod.Heaved(1e-3), "free", medium=water)
        scene = jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [mode]), medium=water)
        return jaxrod.propulsion(scene, frames=8, panels=4, nodes=8).thrust

    g_xi, g_B = jax.grad(thrust, argnums=(0, 1))(50.0, 1.0)
    e = 1e-4  # central differences: truncation O(e^2) = 1e-8 relative, rounding 1e-16 / e
    fd_xi = (thrust(50.0 * (1 + e), 1.0) - thrust(50.0 * (1 - e), 1.0)) / (2 * 50.0 * e)
    fd_B = (thrust(50.0, 1 + e) - thrust(50.0, 1 - e)) / (2 * e)
    assert float(g_xi) == pytest.approx(float(fd_xi), rel=1e-6)
    assert float(g_B) == pytest.approx(float(fd_B), rel=1e-6)
    assert float(g_B) < 0 < float(g_xi)  # (so that neither is a zero that agrees with a zero)
