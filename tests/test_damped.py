r"""Resonance curves and damped modes of a rod in a viscous medium (issue 27, item 4;
`jaxrod.modal._damped`), checked against closed forms written here without jaxrod.

- **The driven uniform filament** ($B$, $\mu$, $\xi_\perp$ constant, $J = 0$): with
  $y = \mathrm{Re}[Y e^{-i\omega t}]$, $B Y'''' = (\omega^2\mu + i\omega\xi_\perp)Y$ (Machin 1958,
  J. Exp. Biol. 35, 796; Wiggins & Goldstein 1998, Phys. Rev. Lett. 80, 3879), so
  $Y = \sum_j c_j e^{k_j s}$ with $k_j^4 = (\omega^2\mu + i\omega\xi_\perp)/B$; a heaved base with
  its angle held ($Y(0) = h e^{i\phi}$, $Y'(0) = 0$) and a free tip ($Y''(L) = Y'''(L) = 0$) make
  a 4x4 complex system, solved in NumPy. The tip's $Y(L)$ and $Y'(L)$ to 1e-8 relative.
- **Finite peaks.** Near the first resonance the peak of $|Y(L)|$ is finite and falls as
  $\xi_\perp$ grows; as $\xi_\perp \to 0$ the curve tends to the vacuum's (linearly in $\xi$).
- **Damped modes of the uniform clamped-free filament.** A free vibration
  $Y e^{-i\omega t}$ has $B Y'''' = (\mu\omega^2 + i\xi_\perp\omega)Y$ with the clamped-free ends,
  so $k^4 = (\mu\omega^2 + i\xi_\perp\omega)/B$ must be one of the cantilever's $k_n^4$
  ($1 + \cos k_nL\cosh k_nL = 0$, $k_nL = 1.8751040687\ldots$): $\mu\omega^2 + i\xi_\perp\omega -
  Bk_n^4 = 0$, $\omega = (-i\xi_\perp + \sqrt{4\mu Bk_n^4 - \xi_\perp^2})/(2\mu)$: every mode
  decays at $\gamma = \xi_\perp/(2\mu)$ (the classical viscously damped beam, e.g. Meirovitch,
  "Fundamentals of Vibrations", 2001, Sec. 7.17). To 1e-8 relative.
  Their shapes are the cantilever's, real: $Y = \cosh ks - \cos ks - \sigma(\sinh ks -
  \sin ks)$, $\sigma = (\cosh kL + \cos kL)/(\sinh kL + \sin kL)$, and $\Theta = Y'$ (each
  scaled to 1 where $|Y|$ is largest), to 1e-8.
- **A tapered rod**: no closed form; the argument principle's counts (one root per circle, `n`
  in the box) must hold, and the complex shapes must be those of an independent shooting
  (SciPy's DOP853 on $u = (Y, \Theta, M, N)$, $Y' = \Theta$, $\Theta' = M/B$,
  $M' = -N - \omega^2J\Theta$, $N' = -(\omega^2\mu + i\omega\xi_\perp)Y$ from the clamped base,
  the combination with $M(L) = N(L) = 0$) at jaxrod's complex roots, whose $2\times2$ tip matrix
  must be singular there (to 1e-9 of its largest singular value).
"""

import numpy as np
import pytest

import jaxrod

#: The cantilever's k_n L (roots of 1 + cos x cosh x = 0), to 16 digits.
CANTILEVER = np.array([1.875104068711961, 4.694091132974175, 7.854757438237613])


def _rod(L=1.0, mu=1.0, B=1.0):
    return jaxrod.Rod(L, 0.01, density=mu, stiffness=B, model="consistent", rotary_inertia=0.0)


def _tip(B, mu, xi, omega, L, h, phase):
    """`(Y(L), Y'(L))` of the uniform filament heaved at the base (angle held), free tip."""
    k = ((omega**2 * mu + 1j * omega * xi) / B) ** 0.25 * np.exp(0.5j * np.pi * np.arange(4))
    shift = np.where(k.real > 0, L, 0.0)

    def basis(x, order):
        return k**order * np.exp(k * (x - shift))

    rows = np.stack([basis(0.0, 0), basis(0.0, 1), basis(L, 2), basis(L, 3)])
    c = np.linalg.solve(rows, np.array([h * np.exp(1j * phase), 0, 0, 0]))
    return basis(L, 0) @ c, basis(L, 1) @ c


OMEGAS = np.array([1.0, 3.3, 3.6, 10.0, 22.0, 40.0])


def test_response_closed_form():
    B, mu, xi, L, h, phase = 1.0, 1.0, 0.5, 1.0, 1e-3, 0.4
    water = jaxrod.Viscous(normal=xi, tangential=xi / 2)
    resp = jaxrod.frequency_response(
        _rod(L, mu, B), OMEGAS, jaxrod.Heaved(h, phase), "free", medium=water
    )
    assert bool(np.all(resp.ok)) and resp.medium == "viscous"
    got = np.asarray(resp.tip_cos) + 1j * np.asarray(resp.tip_sin)
    want = np.array([_tip(B, mu, xi, w, L, h, phase)[0] for w in OMEGAS])
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8
    angle = np.array([abs(_tip(B, mu, xi, w, L, h, phase)[1]) for w in OMEGAS])
    assert np.max(np.abs(np.asarray(resp.tip_angle) - angle) / angle) < 1e-8
    assert np.allclose(np.asarray(resp.phase), np.angle(want), atol=1e-8)


def test_response_closed_form_of_the_seed_model():
    """The seed's (4.4) in a medium (rho -> rho~): a uniform rod so thin (R = 1e-3, B = 1) that
    its rotary term omega^2 rho I / B is 1e-11 of k^2 has the filament's closed form to 1e-8."""
    B, mu, xi, L, h, phase = 1.0, 1.0, 0.5, 1.0, 1e-3, 0.4
    R = 1e-3
    rod = jaxrod.Rod(L, R, density=mu, youngs_modulus=B / (np.pi * R**4 / 4))
    water = jaxrod.Viscous(normal=xi, tangential=xi / 2)
    resp = jaxrod.frequency_response(rod, OMEGAS, jaxrod.Heaved(h, phase), "free", medium=water)
    assert bool(np.all(resp.ok))
    got = np.asarray(resp.tip_cos) + 1j * np.asarray(resp.tip_sin)
    want = np.array([_tip(B, mu, xi, w, L, h, phase)[0] for w in OMEGAS])
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8


def test_peaks_finite_and_falling_with_drag():
    rod = _rod()
    w1 = CANTILEVER[0] ** 2  # the undamped first resonance (B = mu = L = 1)
    omegas = w1 + np.linspace(-0.05, 0.05, 21)
    peaks = []
    for xi in (0.05, 0.1, 0.2):
        resp = jaxrod.frequency_response(
            rod, omegas, jaxrod.Heaved(1.0), medium=jaxrod.Viscous(xi, xi)
        )
        tip = np.asarray(resp.tip)
        assert bool(np.all(resp.ok)) and np.all(np.isfinite(tip))
        peaks.append(tip.max())
    assert peaks[0] > peaks[1] > peaks[2]
    # the closed form's peak over the same grid
    want = max(abs(_tip(1.0, 1.0, 0.05, w, 1.0, 1.0, 0.0)[0]) for w in omegas)
    assert peaks[0] == pytest.approx(want, rel=1e-8)
    # xi -> 0: the vacuum's curve, to O(xi) (away from the resonance)
    off = np.linspace(5.0, 15.0, omegas.size)  # between the first two resonances (3.52, 22.0)
    vac = jaxrod.frequency_response(rod, off, jaxrod.Heaved(1.0))
    for xi in (1e-4, 1e-6):
        wet = jaxrod.frequency_response(rod, off, jaxrod.Heaved(1.0), medium=jaxrod.Viscous(xi, xi))
        diff = np.max(np.abs(np.asarray(wet.tip_cos) - np.asarray(vac.tip_cos)))
        assert diff < 50 * xi * np.max(np.abs(np.asarray(vac.tip_cos)))
        assert np.max(np.abs(np.asarray(wet.tip_sin))) < 50 * xi * np.max(np.asarray(vac.tip))


def test_damped_modes_closed_form():
    B, mu, xi, L = 1.0, 1.0, 0.5, 1.0
    res = jaxrod.natural_frequencies(
        _rod(L, mu, B), 3, "clamped-free", medium=jaxrod.Viscous(xi, xi / 2), shapes=True
    )
    assert res.ok, res.report()
    k4 = B * (CANTILEVER / L) ** 4
    want = (-1j * xi + np.sqrt(4 * mu * k4 - xi**2)) / (2 * mu)
    got = np.asarray(res.omega)
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8
    assert np.allclose(np.asarray(res.decay), xi / (2 * mu), rtol=1e-8)
    assert np.allclose(np.asarray(res.quality), want.real / xi, rtol=1e-8)
    assert "argument principle: 3 root(s)" in res.report()
    # the shapes: the cantilever's, real
    s = np.asarray(res.s)
    for i, kL in enumerate(CANTILEVER):
        k = kL / L
        sigma = (np.cosh(kL) + np.cos(kL)) / (np.sinh(kL) + np.sin(kL))
        y = np.cosh(k * s) - np.cos(k * s) - sigma * (np.sinh(k * s) - np.sin(k * s))
        dy = k * (np.sinh(k * s) + np.sin(k * s) - sigma * (np.cosh(k * s) - np.cos(k * s)))
        scale = y[np.argmax(np.abs(y))]
        np.testing.assert_allclose(np.asarray(res.y[i]), y / scale, rtol=0, atol=1e-8)
        np.testing.assert_allclose(np.asarray(res.theta[i]), dy / scale, rtol=0, atol=1e-8 * k)
    assert bool(np.all(np.asarray(res.shape_ok))) and "shape error" in res.report()


def test_damped_modes_tapered_rod_counted():
    rod = jaxrod.Rod(
        1.0,
        lambda s: 0.02 * (1 - 0.5 * s),
        density=1.0,
        youngs_modulus=1e7,
        model="consistent",
    )
    water = jaxrod.Viscous(normal=lambda s: 0.3 * (1 - 0.5 * s), tangential=0.1)
    res = jaxrod.natural_frequencies(rod, 3, "clamped-free", medium=water, shapes=True, points=40)
    assert list(np.asarray(res.circle_count)) == [1, 1, 1]
    assert res.box_count == 3 and res.ok, res.report()
    assert np.all(np.asarray(res.decay) > 0) and np.all(np.diff(np.asarray(res.omega_r)) > 0)
    s = np.asarray(res.s)
    for i, w in enumerate(np.asarray(res.omega)):
        y, theta, singular = _shooting_shape(w, s)
        assert singular < 1e-9
        np.testing.assert_allclose(np.asarray(res.y[i]), y, rtol=0, atol=1e-8)
        top = np.max(np.abs(theta))
        np.testing.assert_allclose(np.asarray(res.theta[i]), theta, rtol=0, atol=1e-8 * top)
        assert np.max(np.abs(np.imag(y))) > 1e-4  # a non-uniform drag: complex shapes


def _shooting_shape(omega, s):
    """The tapered rod's damped shape at the complex `omega` by SciPy shooting (docstring):
    `(Y, Theta)` at `s`, scaled to 1 where `|Y|` is largest, and the tip matrix's
    smallest-to-largest singular value ratio."""
    from scipy.integrate import solve_ivp

    def radius(x):
        return 0.02 * (1 - 0.5 * x)

    def rhs(x, u):
        B = 1e7 * np.pi * radius(x) ** 4 / 4
        J = radius(x) ** 2 / 4  # mu R^2 / 4 with mu = 1
        xi = 0.3 * (1 - 0.5 * x)
        Y, T, M, N = u
        return [T, M / B, -N - omega**2 * J * T, -(omega**2 + 1j * omega * xi) * Y]

    cols = []
    for start in ([0, 0, 1, 0], [0, 0, 0, 1]):
        sol = solve_ivp(
            rhs, (0.0, 1.0), np.asarray(start, complex), "DOP853", t_eval=s, rtol=1e-13,
            atol=1e-16,
        )  # fmt: skip
        cols.append(sol.y)
    tip = np.array([[cols[0][2, -1], cols[1][2, -1]], [cols[0][3, -1], cols[1][3, -1]]])
    _, sv, vh = np.linalg.svd(tip)
    c = np.conj(vh[-1])
    y = c[0] * cols[0][0] + c[1] * cols[1][0]
    theta = c[0] * cols[0][1] + c[1] * cols[1][1]
    scale = y[np.argmax(np.abs(y))]
    return y / scale, theta / scale, sv[-1] / sv[0]


SCENE = """
[rod]
length = 1.0
radius = 0.01
density = 1.0
bending_stiffness = 1.0
rotary_inertia = 0.0
model = "consistent"

[medium]
normal = 0.5
tangential = 0.25

[drive]
P = 3.0
modes = [{ m = 1, base = { heaved = 1e-3 }, end = "free" }]
"""


def test_modes_command_in_a_medium(capsys, tmp_path):
    import jaxrod_cli as cli

    path = tmp_path / "wet.toml"
    path.write_text(SCENE)
    code = cli.main(["modes", str(path), "--n", "2", "--response", "lin:1:10:21"])
    out = capsys.readouterr().out
    assert code == 0, out
    k4 = CANTILEVER[:2] ** 4
    want = (-0.5j + np.sqrt(4 * k4 - 0.25)) / 2  # the closed form above, B = mu = L = 1
    for w in want:  # omega_r, gamma printed to 8 digits
        assert f"{w.real:13.8g} {-w.imag:15.8g}" in out, out
    assert "argument principle: 2 root(s)" in out and "in a viscous medium" in out
    assert "tip phase there" in out
    code = cli.main(["modes", str(path), "--png", str(tmp_path / "m.png")])
    assert code == 2 and "not computed yet" in capsys.readouterr().err


def _seed_shooting(omega, s, row="complex"):
    r"""The seed model's damped shape at complex `omega` by SciPy shooting of (4.4) with
    $\rho \to \tilde\rho = \rho + i\xi_\perp/\omega$ (`jaxrod.model._medium`): $b'''' = c_0 b -
    c_2 b'' - c_3 b'''$, $c_0 = \omega^2\tilde\rho/B$, $c_2 = \omega^2\rho I/B$, $c_3 = B'/B$, from
    the clamped base ($b' = b'' = 0$) to the free tip ($b = 0$, $b''' - \tilde g b'' = 0$,
    $\tilde g = \tilde\rho'/\tilde\rho$; `row="vacuum"` takes the vacuum's real $\rho'/\rho$
    instead). `(Y, Theta)` with $Y = -b'/(\omega^2\tilde\rho)$, $\Theta = -b''/(\omega^2
    \tilde\rho)$, scaled to 1 where $|Y|$ is largest, and the tip matrix's singular value ratio."""
    from scipy.integrate import solve_ivp

    E, L = 1e7, 1.0

    def radius(x):
        return 0.02 * (1 - 0.5 * x)

    def rho(x):
        return 1.0 + 0.8 * x

    def xi(x):
        return 0.3 * (1 - 0.5 * x)

    def rho_t(x):
        return rho(x) + 1j * xi(x) / omega

    def rhs(x, b):
        inertia = np.pi * radius(x) ** 4 / 4
        B = E * inertia
        dB = E * np.pi * radius(x) ** 3 * (-0.5 * 0.02)  # d/ds of E pi R^4 / 4
        c0 = omega**2 * rho_t(x) / B
        c2 = omega**2 * rho(x) * inertia / B
        return [b[1], b[2], b[3], c0 * b[0] - c2 * b[2] - dB / B * b[3]]

    cols = []
    for start in ([1, 0, 0, 0], [0, 0, 0, 1]):
        sol = solve_ivp(
            rhs, (0.0, L), np.asarray(start, complex), "DOP853", t_eval=s, rtol=1e-13, atol=1e-16
        )
        cols.append(sol.y)
    g = (0.8 + 1j * (-0.15) / omega) / rho_t(L) if row == "complex" else 0.8 / rho(L)
    tip = np.array(
        [[c[0, -1] for c in cols], [c[3, -1] - g * c[2, -1] for c in cols]], dtype=complex
    )
    _, sv, vh = np.linalg.svd(tip)
    c = np.conj(vh[-1])
    b1 = c[0] * cols[0][1] + c[1] * cols[1][1]
    b2 = c[0] * cols[0][2] + c[1] * cols[1][2]
    mass = omega**2 * rho_t(s)
    y, theta = -b1 / mass, -b2 / mass
    scale = y[np.argmax(np.abs(y))]
    return y / scale, theta / scale, sv[-1] / sv[0]


def test_damped_modes_of_the_seed_model_with_varying_density():
    """The seed's (4.4) in a medium: a tapered rod whose density and drag vary along it, so the
    free tip's no-moment row b''' - g~ b'' has the complex g~ = rho~'/rho~. jaxrod's roots make
    an independent shooting's tip matrix singular (to 1e-9; with the vacuum's real rho'/rho it
    is 1e3 times further from singular), its shapes are the shooting's to 1e-8, and with
    constant density the seed's roots are the consistent model's with J = rho I (the same
    operator: `jaxrod.model._medium`)."""
    rod = jaxrod.Rod(
        1.0, lambda s: 0.02 * (1 - 0.5 * s), density=lambda s: 1.0 + 0.8 * s, youngs_modulus=1e7
    )
    water = jaxrod.Viscous(normal=lambda s: 0.3 * (1 - 0.5 * s), tangential=0.1)
    res = jaxrod.natural_frequencies(rod, 3, "clamped-free", medium=water, shapes=True, points=30)
    assert res.ok and res.box_count == 3, res.report()
    s = np.asarray(res.s)
    for i, w in enumerate(np.asarray(res.omega)):
        y, theta, singular = _seed_shooting(w, s)
        assert singular < 1e-9, (i, singular)
        # the vacuum's real row leaves the tip matrix 1e3 times (and more) further from singular
        assert _seed_shooting(w, s, row="vacuum")[2] > 1e3 * max(singular, 1e-15)
        np.testing.assert_allclose(np.asarray(res.y[i]), y, rtol=0, atol=1e-8)
        top = np.max(np.abs(theta))
        np.testing.assert_allclose(np.asarray(res.theta[i]), theta, rtol=0, atol=1e-8 * top)
    # constant density: the seed's operator is the consistent model's with J = rho I
    uniform = jaxrod.Viscous(normal=0.3, tangential=0.1)
    R = 0.02
    seed = jaxrod.Rod(1.0, R, density=1.0, youngs_modulus=1e7)
    cons = jaxrod.Rod(
        1.0, R, density=1.0, youngs_modulus=1e7, model="consistent", rotary_inertia=np.pi * R**4 / 4
    )
    a = np.asarray(jaxrod.natural_frequencies(seed, 3, "clamped-free", medium=uniform).omega)
    b = np.asarray(jaxrod.natural_frequencies(cons, 3, "clamped-free", medium=uniform).omega)
    np.testing.assert_allclose(a, b, rtol=1e-10)
