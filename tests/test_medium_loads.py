r"""Loaded ends in a viscous medium (issue 27, item 2: "the physical ends"): a tip that carries a
point mass $M$, its rotary inertia $J_e$, a spring $k$ or a torsional spring $\kappa$
(`jaxrod.End`), in the driven motion, the resonance curve and the damped modes, checked against
closed forms and a shooting written here without jaxrod.

- **The uniform filament with a loaded tip** ($B$, $\mu$, $\xi_\perp$ constant, $J = 0$): with
  $y = \mathrm{Re}[Y e^{-i\omega t}]$, $BY^{(4)} = (\omega^2\mu + i\omega\xi_\perp)Y$, so $Y =
  \sum_j c_j e^{k_j s}$, $k_j^4 = (\omega^2\mu + i\omega\xi_\perp)/B$ (Machin 1958; Wiggins &
  Goldstein 1998). The tip's body obeys Newton's law with the rod's shear $n_1 = -BY'''$ and
  moment $BY''$ on it and no drag (a point has no length; the fluid acts per length):
  $-\omega^2 M Y = -n_1 - kY$ and $-\omega^2 J_e Y' = -BY'' - \kappa Y'$, i.e.
  $-BY'''(L) = (\omega^2 M - k)Y(L)$ and $BY''(L) = (\omega^2 J_e - \kappa)Y'(L)$ (Meirovitch,
  "Fundamentals of Vibrations", 2001, Sec. 7.6, the beam with a tip mass). A pinned tip keeps
  $Y(L) = 0$ in place of the force condition, a sliding one $Y'(L) = 0$ in place of the
  moment's. With the base's two conditions that is a 4x4 complex system, solved in NumPy.
- **Damped modes** of the clamped filament with a tip mass: the roots of that system's
  determinant (refined here by a secant from jaxrod's roots, to 1e-8), the shapes its null
  vector (to 1e-8), and every decay rate below the uniform $\xi_\perp/(2\mu)$ of the bare
  filament: the tip's mass takes no drag.
- **The seed's model** with varying density and drag: its loaded tip's rows hold
  $\tilde\rho = \rho + i\xi_\perp/\omega$ and $\tilde g = \tilde\rho'/\tilde\rho$; jaxrod's
  damped roots make an independent SciPy shooting's tip matrix singular.
"""

import numpy as np
import pytest
from test_medium import _coefficients

import jaxrod

B, MU, XI, L = 1.0, 0.5, 2.0, 1.0
WATER = jaxrod.Viscous(normal=XI, tangential=XI / 2)

#: The tips (kind, loads) and the base drives the tests take.
TIPS = {
    "mass": ("free", dict(mass=0.3, inertia=0.01)),
    "springs": ("free", dict(spring=2.0, torsion=0.5)),
    "pinned": ("pinned", dict(inertia=0.02, torsion=0.5)),
    "sliding": ("sliding", dict(mass=0.2, spring=3.0)),
}


def _rod(mu=MU):
    return jaxrod.Rod(L, 0.01, density=mu, stiffness=B, model="consistent", rotary_inertia=0.0)


def _system(omega, base, tip, loads, xi=XI, mu=MU):
    """`(k, shift, rows)`: the filament's exponentials $e^{k(s - \\mathrm{shift})}$ and the 4x4
    rows of its two base conditions (`base`: derivative orders) and the loaded tip's."""
    k = ((omega**2 * mu + 1j * omega * xi) / B) ** 0.25 * np.exp(0.5j * np.pi * np.arange(4))
    shift = np.where(k.real > 0, L, 0.0)

    def d(x, order):
        return k**order * np.exp(k * (x - shift))

    F = omega**2 * loads.get("mass", 0.0) - loads.get("spring", 0.0)
    G = omega**2 * loads.get("inertia", 0.0) - loads.get("torsion", 0.0)
    force = -B * d(L, 3) - F * d(L, 0)  # -B Y''' = F Y
    moment = B * d(L, 2) - G * d(L, 1)  # B Y'' = G Y'
    ends = {"free": [force, moment], "pinned": [d(L, 0), moment], "sliding": [d(L, 1), force]}
    rows = np.stack([d(0.0, o) for o in base] + ends[tip])
    return k, shift, rows


def _driven(omega, s, base, values, tip, loads):
    """`(Y(s), Y'(s))` of the driven filament (`values` the base's two conditions)."""
    k, shift, rows = _system(omega, base, tip, loads)
    c = np.linalg.solve(rows, np.asarray(list(values) + [0, 0], complex))
    e = np.exp(np.multiply.outer(s, k) - k * shift)
    return e @ c, (k * e) @ c


@pytest.mark.parametrize("name", list(TIPS))
def test_response_with_a_loaded_tip(name):
    kind, loads = TIPS[name]
    h, phase = 1e-3, 0.4
    omegas = np.array([1.0, 3.3, 7.0, 15.0, 30.0])
    tip = jaxrod.End(kind, **loads)
    resp = jaxrod.frequency_response(_rod(), omegas, jaxrod.Heaved(h, phase), tip, medium=WATER)
    assert bool(np.all(resp.ok)), resp
    got = np.asarray(resp.tip_cos) + 1j * np.asarray(resp.tip_sin)
    want, slope = zip(
        *[
            _driven(w, np.array([L]), (0, 1), (h * np.exp(1j * phase), 0), kind, loads)
            for w in omegas
        ]
    )
    want, slope = np.concatenate(want), np.concatenate(slope)
    if kind == "pinned":  # the tip does not move: its angle is the response
        assert np.max(np.abs(got)) < 1e-12 * h
        np.testing.assert_allclose(np.asarray(resp.tip_angle), np.abs(slope), rtol=1e-8)
    else:
        assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8


@pytest.mark.parametrize("name", ["mass", "sliding"])
def test_the_motion_with_a_loaded_tip(name):
    """`jaxrod.simulate` of a scene whose tip is loaded: theta and kappa per mode (the complex
    amplitudes of its frames) are the closed form's Y', Y'' to 1e-8."""
    kind, loads = TIPS[name]
    omega = 2 * np.pi
    mode = jaxrod.boundary_mode(
        _rod(), 1, omega, jaxrod.Heaved(1e-3, 0.4, angle="free"), jaxrod.End(kind, **loads),
        medium=WATER,
    )  # fmt: skip
    scene = jaxrod.Scene(_rod(), jaxrod.Drive(omega, [mode]), medium=WATER)
    s = np.linspace(0.0, L, 41)
    theta, _, res = _coefficients(scene, s, omega)
    assert bool(res.validity.ok)
    _, want = _driven(omega, s, (0, 2), (1e-3 * np.exp(0.4j), 0), kind, loads)
    assert np.max(np.abs(theta - want)) / np.max(np.abs(want)) < 1e-8
    # the balance of power: the tip's body stores energy and gives it back, it takes none
    v = jaxrod.propulsion(scene).validity
    assert v.power_in is not None and bool(v.power_ok), v.report()
    assert float(v.power_mismatch) <= float(v.max_abs_theta) ** 2


def _secant(f, x0, x1, steps=60):
    f0, f1 = f(x0), f(x1)
    for _ in range(steps):
        if f1 == f0:
            break
        x0, x1, f0 = x1, x1 - f1 * (x1 - x0) / (f1 - f0), f1
        f1 = f(x1)
        if abs(x1 - x0) < 1e-15 * abs(x1):
            break
    return x1


def test_damped_modes_with_a_tip_mass():
    loads = dict(mass=0.3, inertia=0.01)
    res = jaxrod.natural_frequencies(
        _rod(), 3, ("clamped", jaxrod.End("free", **loads)), medium=WATER, shapes=True
    )
    assert res.ok and res.box_count == 3, res.report()
    assert "free[mass=0.3, inertia=0.01]" in res.report()

    def det(w):
        _, _, rows = _system(w, (0, 1), "free", loads)
        rows = rows / np.linalg.norm(rows, axis=1, keepdims=True)
        return np.linalg.det(rows)

    got = np.asarray(res.omega)
    want = np.array([_secant(det, w * (1 + 1e-6), w) for w in got])
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8
    # the tip's mass takes no drag: each mode decays slower than the bare filament's xi/(2 mu)
    decay = np.asarray(res.decay)
    assert np.all(decay > 0) and np.all(decay < XI / (2 * MU))
    bare = jaxrod.natural_frequencies(_rod(), 3, "clamped-free", medium=WATER, shapes=False)
    np.testing.assert_allclose(np.asarray(bare.decay), XI / (2 * MU), rtol=1e-8)
    # the shapes: the null vector of the closed form's system at its root
    s = np.asarray(res.s)
    for i, w in enumerate(want):
        k, shift, rows = _system(w, (0, 1), "free", loads)
        _, _, vh = np.linalg.svd(rows)
        e = np.exp(np.multiply.outer(s, k) - k * shift)
        y = e @ np.conj(vh[-1])
        y = y / y[np.argmax(np.abs(y))]
        np.testing.assert_allclose(np.asarray(res.y[i]), y, rtol=0, atol=1e-8)


def _seed_tip_matrix(omega, loads):
    r"""The seed model's loaded free tip at complex `omega` by SciPy shooting of (4.4) with
    $\rho \to \tilde\rho$ from the clamped base ($b' = b'' = 0$): the tip's rows, derived here in
    the seed's reading ($n_1 = b$, $y = -b'/(\omega^2\tilde\rho)$, $\theta = -b''/(\omega^2
    \tilde\rho)$, $\theta' = -(b''' - \tilde g b'')/(\omega^2\tilde\rho)$): $b = Fy$ and
    $B\theta' = G\theta$. Returns the 2x2 tip matrix's singular value ratio."""
    from scipy.integrate import solve_ivp

    E = 1e7

    def radius(x):
        return 0.02 * (1 - 0.5 * x)

    def rho(x):
        return 1.0 + 0.8 * x

    def rho_t(x):
        return rho(x) + 1j * 0.3 * (1 - 0.5 * x) / omega

    def rhs(x, b):
        inertia = np.pi * radius(x) ** 4 / 4
        Bx = E * inertia
        dB = E * np.pi * radius(x) ** 3 * (-0.5 * 0.02)
        c0 = omega**2 * rho_t(x) / Bx
        c2 = omega**2 * rho(x) * inertia / Bx
        return [b[1], b[2], b[3], c0 * b[0] - c2 * b[2] - dB / Bx * b[3]]

    cols = []
    for start in ([1, 0, 0, 0], [0, 0, 0, 1]):
        sol = solve_ivp(rhs, (0.0, L), np.asarray(start, complex), "DOP853", rtol=1e-13, atol=1e-16)
        cols.append(sol.y[:, -1])
    a = omega**2 * rho_t(L)
    g = (0.8 - 0.15j / omega) / rho_t(L)
    BL = E * np.pi * radius(L) ** 4 / 4
    F = omega**2 * loads["mass"]
    G = omega**2 * loads["inertia"]
    tip = np.array(
        [[c[0] + F * c[1] / a for c in cols], [BL * (c[3] - g * c[2]) - G * c[2] for c in cols]]
    )
    sv = np.linalg.svd(tip, compute_uv=False)
    return sv[-1] / sv[0]


def test_damped_modes_of_the_seed_model_with_a_loaded_tip():
    loads = dict(mass=0.3, inertia=1e-4)
    rod = jaxrod.Rod(
        1.0, lambda s: 0.02 * (1 - 0.5 * s), density=lambda s: 1.0 + 0.8 * s, youngs_modulus=1e7
    )
    water = jaxrod.Viscous(normal=lambda s: 0.3 * (1 - 0.5 * s), tangential=0.1)
    tip = jaxrod.End("free", **loads)
    res = jaxrod.natural_frequencies(rod, 3, ("clamped", tip), medium=water, shapes=False)
    assert res.ok and res.box_count == 3, res.report()
    for w in np.asarray(res.omega):
        singular = _seed_tip_matrix(w, loads)
        assert singular < 1e-9
        # without the tip's loads the same roots are far from singular
        assert _seed_tip_matrix(w, dict(mass=0.0, inertia=0.0)) > 1e3 * max(singular, 1e-15)
