r"""The seed's model in a viscous medium, initial-value modes and batches in a medium (issue 27;
the derivation in `jaxrod.model._medium`: the seed's
$\rho \to \tilde\rho = \rho + i\xi_\perp/\omega$, its no-moment row
$b''' - (\tilde\rho'/\tilde\rho)b''$).

References, none sharing code with jaxrod's medium:

- **The seed as the constant-density case.** With constant $\rho$, constant $\xi_\perp$ and
  $J = \rho I$, the seed's (4.4) with $\rho \to \tilde\rho$ is the consistent model's complex
  system with $g = 0$ (the module docstring; in a vacuum `test_consistent.py`'s
  `test_seed_is_the_constant_density_case`): the two agree to round-off, 1e-12.
- **The uniform filament** (Machin 1958, J. Exp. Biol. 35, 796; Wiggins & Goldstein 1998,
  Phys. Rev. Lett. 80, 3879): the closed form of `test_medium.py` (complex exponentials of
  $k^4 = (\omega^2\mu + i\omega\xi_\perp)/B$, solved in NumPy); the seed's $c_2 = \omega^2\rho I/B$
  is zero without mass and $O(10^{-12})$ of $k^2$ for the thin massive rod below, so the seed
  must meet it to 1e-8 as the consistent model does.
- **A free tip has no moment.** For a density and a drag that vary, the seed's no-moment row is
  complex; whatever the algebra, the curvature jaxrod reports, $\theta'$, must vanish at a free
  tip (the physical condition), to the shooting's round-off relative to its size along the rod.
- **Initial-value modes.** A mode given by $\gamma + i\delta = Z(0)$ is the same motion as the BVP
  whose solution starts there: $Z(0)$ from the closed form ($Z = (-BY''', -\omega^2\tilde\mu Y,
  -\omega^2\tilde\mu Y', -\omega^2\tilde\mu Y'')$, $J = 0$), the two runs to 1e-10.
- **Batches** are each member alone (the batch vmaps one program).
"""

import math

import numpy as np
import pytest
from test_medium import _closed_form

import jaxrod

#: 41 points, 16 frames over one period (as test_medium.py: the projection on the frames is exact
#: for one harmonic).
N_S, N_T = 41, 16
P = 2 * math.pi


def _water(xi=2.0):
    return jaxrod.Viscous(normal=xi, tangential=xi / 2)


def _scene(rod, medium, base, tip="free", P=P):
    mode = jaxrod.boundary_mode(rod, 1, P, base, tip, medium=medium)
    return jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=medium)


def _frames(P=P):
    return np.linspace(0.0, 1.0, N_S), np.arange(N_T) * (2 * np.pi / P) / N_T


def _amplitudes(res, P=P):
    """Complex amplitudes `Theta`, `Theta'` from one period of frames
    (`theta = Re[Theta e^{-iPt}]`)."""
    _, t = _frames(P)
    e = np.exp(1j * P * t)[:, None]
    return 2 * np.mean(np.asarray(res.theta) * e, 0), 2 * np.mean(np.asarray(res.kappa) * e, 0)


def _twins(rho=1.3):
    """A seed rod and the consistent rod of the same constant density with J = rho I."""
    radius = jaxrod.Exponential(0.3, -0.7)
    seed = jaxrod.Rod(1.0, radius, density=rho, youngs_modulus=40.0)
    twin = jaxrod.Rod(
        1.0,
        radius,
        density=rho,
        youngs_modulus=40.0,
        model="consistent",
        rotary_inertia=jaxrod.Function(lambda s, p: p[0] * np.pi * p[1](s) ** 4 / 4, (rho, radius)),
    )
    return seed, twin


@pytest.mark.parametrize(
    "base, tip",
    [
        (jaxrod.Heaved(1e-3, 0.3), "free"),
        (jaxrod.Pitched(1e-3, 0.2), "pinned"),
        (jaxrod.Heaved(1e-3, angle="free"), "free"),
    ],
    ids=["heave-free", "pitch-pinned", "hinged-heave-free"],
)
def test_seed_is_the_consistent_model_at_constant_density(base, tip):
    s, t = _frames()
    water = _water(2.0)
    runs = [jaxrod.simulate(_scene(rod, water, base, tip), s=s, t=t) for rod in _twins()]
    assert all(bool(r.validity.ok) for r in runs)
    for key in ("theta", "kappa", "r"):
        a, b = (np.asarray(getattr(r, key)) for r in runs)
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), key
    # and the drag acts: a vacuum's run differs at first order in xi / (omega rho) = 0.24
    seed = _twins()[0]
    vac_mode = jaxrod.boundary_mode(seed, 1, P, base, tip)
    vac = jaxrod.simulate(jaxrod.Scene(seed, jaxrod.Drive(P, [vac_mode])), s=s, t=t)
    assert np.max(np.abs(np.asarray(vac.theta) - np.asarray(runs[0].theta))) > 1e-2 * np.max(
        np.abs(np.asarray(vac.theta))
    )


@pytest.mark.parametrize("mu", [0.0, 0.3], ids=["viscous", "massive"])
def test_seed_uniform_filament_closed_form(mu):
    B, xi, L, h, phase = 1.0, 50.0, 1.0, 1e-3, 0.4
    rod = jaxrod.Rod(L, 1e-3, density=mu, stiffness=B)  # I = pi 1e-12/4: c2 / k^2 ~ 1e-12
    s, t = _frames()
    res = jaxrod.simulate(_scene(rod, _water(xi), jaxrod.Heaved(h, phase)), s=s, t=t)
    assert bool(res.validity.ok)
    theta, kappa = _amplitudes(res)
    _, dY, ddY = _closed_form(B, mu, xi, P, L, s, heave=h)
    assert np.max(np.abs(theta - dY * np.exp(1j * phase))) < 1e-8 * np.max(np.abs(dY))
    assert np.max(np.abs(kappa - ddY * np.exp(1j * phase))) < 1e-8 * np.max(np.abs(ddY))


def test_seed_varying_density_free_tip_has_no_moment():
    rod = jaxrod.Rod(1.0, 0.01, density=jaxrod.Exponential(1.0, -0.8), stiffness=1.0)
    drag = jaxrod.Viscous(normal=jaxrod.Exponential(2.0, 0.5), tangential=1.0)
    scene = _scene(rod, drag, jaxrod.Heaved(1e-3))
    g = np.asarray(scene.drive.modes[0].bvp.rows)[3, 2]  # the tip's no-moment row: -g~ / norm
    assert abs(np.imag(g)) > 0.1  # complex: rho~'/rho~ = (-0.8 rho + i xi'/w)/(rho + i xi/w)
    h = 0.01  # five points at the tip for a one-sided difference of theta
    s = np.concatenate([np.linspace(0.0, 0.9, N_S - 5), 1.0 - h * np.arange(4, -1, -1)])
    res = jaxrod.simulate(scene, s=s, t=_frames()[1])
    assert bool(res.validity.ok)
    theta, kappa = _amplitudes(res)
    # jaxrod's curvature at the tip: zero to the shooting's round-off
    tol = 100 * float(res.validity.bvp_cond) * np.finfo(float).eps
    assert abs(kappa[-1]) < tol * np.max(np.abs(kappa))
    # and theta itself is flat there (independent of jaxrod's curvature formula): the five-point
    # one-sided difference, error h^4 |theta^(5)| / 5 with |theta^(5)| <~ |k|^5 |theta|, |k| ~ 2;
    # a real row (the drag's slope left out) leaves theta'(L) of the order of |theta(L)|
    f = theta[::-1][:5]
    slope = (25 * f[0] - 48 * f[1] + 36 * f[2] - 16 * f[3] + 3 * f[4]) / (12 * h)
    assert abs(slope) < 1e-5 * np.max(np.abs(kappa)), (slope, np.max(np.abs(kappa)))
    assert abs(theta[-1]) > 0.1 * np.max(np.abs(theta))  # (a tip that moves)


def test_the_prefix_scheme_in_a_medium_where_it_is_not_built():
    """The prefix scheme simulates a rod in a medium (tests/test_medium_prefix.py); the theta
    basis and the fits in a medium are the continuous scheme's: refused by name."""
    rod = jaxrod.Rod(1.0, 0.01, density=1.0, stiffness=1.0)
    scene = _scene(rod, _water(), jaxrod.Heaved(1e-3))
    res = jaxrod.simulate(scene, "prefix", s=np.linspace(0.5, 1, 5), t=np.zeros(1), throw=False)
    assert np.all(np.isfinite(np.asarray(res.theta)))
    ivp = jaxrod.Scene(
        rod, jaxrod.Drive(P, [jaxrod.Mode(1, [0, 0, 1e-3, 0], [0] * 4)]), medium=_water()
    )
    with pytest.raises(ValueError, match=r"`scheme` = 'prefix' with a medium.*'continuous' only"):
        jaxrod.theta_basis(ivp, s=np.linspace(0, 1, 5), scheme="prefix")


@pytest.mark.parametrize("model", ["seed", "consistent"])
def test_initial_value_mode_is_the_bvp_it_starts(model):
    B, xi, L, h, phase = 1.0, 50.0, 1.0, 1e-3, 0.4
    kw = {} if model == "seed" else dict(model="consistent", rotary_inertia=0.0)
    rod = jaxrod.Rod(L, 0.01, density=0.0, stiffness=B, **kw)  # no mass: c2 = J = 0
    water = _water(xi)
    s, t = _frames()
    bvp = jaxrod.simulate(_scene(rod, water, jaxrod.Heaved(h, phase)), s=s, t=t)
    Y, dY, ddY, dddY = (
        v[0] * np.exp(1j * phase) for v in _closed_form(B, 0.0, xi, P, L, np.zeros(1), h, 0, 4)
    )
    a = -(P**2) * (1j * xi / P)  # -omega^2 mu~
    z0 = np.array([-B * dddY, a * Y, a * dY, a * ddY])
    mode = jaxrod.Mode(1, z0.real, z0.imag)
    ivp = jaxrod.simulate(jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=water), s=s, t=t)
    for key in ("theta", "kappa"):
        a_, b_ = np.asarray(getattr(ivp, key)), np.asarray(getattr(bvp, key))
        assert np.max(np.abs(a_ - b_)) < 1e-10 * np.max(np.abs(b_)), key
    y_ivp, y_bvp = np.asarray(ivp.r)[..., 1], np.asarray(bvp.r)[..., 1]  # the deflection
    assert np.max(np.abs(y_ivp - y_bvp)) < 1e-10 * np.max(np.abs(y_bvp))


def _batch_rod():
    return jaxrod.Rod(
        1.0, 0.01, density=jaxrod.Exponential(1.0, -0.5), stiffness=1.0, model="consistent"
    )


def test_batch_of_media_is_each_alone():
    rod = _batch_rod()
    s, t = _frames()
    scenes = [_scene(rod, _water(xi), jaxrod.Heaved(1e-3, 0.2)) for xi in (1.0, 7.0)]
    batch = jaxrod.simulate_batch(scenes, s=s, t=t)
    for j, scene in enumerate(scenes):
        alone = jaxrod.simulate(scene, s=s, t=t)
        # r to 1e-12 L, as tests/test_vmap.py bounds a batch; theta and kappa to 1e-10 of their
        # size (the vmapped solve saves its points its own way, the interpolant's error within
        # the ODE's rtol 1e-13 times the BVP's condition: 8e-12 measured)
        r_b, r_a = np.asarray(batch.r)[j], np.asarray(alone.r)
        assert np.max(np.abs(r_b - r_a)) <= 1e-12
        for key in ("theta", "kappa"):
            a, b = np.asarray(getattr(batch, key))[j], np.asarray(getattr(alone, key))
            assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), (j, key)
    a0, a1 = (np.asarray(batch.theta)[j] for j in range(2))
    assert np.max(np.abs(a0 - a1)) > 0.1 * np.max(np.abs(a0))  # the two drags differ


def test_batch_mixing_a_medium_and_a_vacuum_is_refused():
    rod = _batch_rod()
    s, t = _frames()
    medium = _scene(rod, _water(1.0), jaxrod.Heaved(1e-3))
    mode = jaxrod.boundary_mode(rod, 1, P, jaxrod.Heaved(1e-3), "free")
    vacuum = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]))
    # a named error, before anything is compiled: the modes' ends were derived for either medium
    with pytest.raises(ValueError, match=r"`scenes\[1\]`.*`drive.modes\[0\].bvp.medium`"):
        jaxrod.simulate_batch([medium, vacuum], s=s, t=t)
    # and with the same initial-value modes, the scenes' media themselves differ
    drive = jaxrod.Drive(P, [jaxrod.Mode(1, [0, 1, 0, 0], [0, 0, 1, 0])])
    pair = [jaxrod.Scene(rod, drive, medium=_water(1.0)), jaxrod.Scene(rod, drive)]
    with pytest.raises(ValueError, match=r"`scenes\[1\]`.*`medium` is a Viscous in one"):
        jaxrod.simulate_batch(pair, s=s, t=t)


def test_tapered_rod_in_a_medium_against_the_scipy_reference():
    """The work-precision row's scene (`benchmarks/medium_precision.py`: a tapered consistent rod,
    slender-body drag varying with R(s), heaved base, free tip) against its reference without
    jaxrod (`benchmarks/reference/_medium.py`: scipy DOP853 at rtol 1e-13 in y, theta, M, n1; its
    own error 6e-14 L against rtol 1e-11, BVP condition 25): r to 1e-11 L and theta to 1e-10 of
    its size (jaxrod's default measured 1.8e-13 L and 6.2e-12 at 101 points)."""
    from benchmarks.reference._medium import MediumScene, reference

    sc = MediumScene()
    rod = jaxrod.Rod(
        sc.length,
        jaxrod.Exponential(sc.r0, -sc.taper),
        youngs_modulus=sc.youngs,
        material_density=sc.rho_m,
        model="consistent",
    )
    medium = jaxrod.Viscous.from_viscosity(sc.viscosity, "slender-body", rod=rod)
    x = np.linspace(0.0, sc.length, 5)
    for ours, theirs in ((rod.bending_stiffness, sc.stiffness), (rod.rotary, sc.rotary),
                         (rod.density, sc.mass), (medium.normal, sc.drag)):  # fmt: skip
        np.testing.assert_allclose([float(ours(v)) for v in x], theirs(x), rtol=1e-13)
    mode = jaxrod.boundary_mode(
        rod, 1, sc.omega, jaxrod.Heaved(sc.heave, sc.phase), "free", medium=medium
    )
    scene = jaxrod.Scene(rod, jaxrod.Drive(sc.omega, [mode]), medium=medium)
    s, t = np.linspace(0.0, sc.length, 21), np.arange(8) * (2 * np.pi / sc.omega) / 8
    ref = reference(sc, s, t)
    res = jaxrod.simulate(scene, s=s, t=t)
    assert bool(res.validity.ok)
    assert np.max(np.abs(np.asarray(res.r) - ref["r"])) < 1e-11 * sc.length
    theta = np.asarray(res.theta)
    assert np.max(np.abs(theta - ref["theta"])) < 1e-10 * np.max(np.abs(ref["theta"]))
    assert np.max(np.abs(ref["theta"])) > 0.1  # (large enough for r to be nonlinear in theta)


def test_seed_end_rows_in_a_medium_and_their_null_spaces():
    """Each end's two rows annihilate its null space (the rows act bilinearly, c . y = 0, so the
    complex no-moment row's complement is (0, 0, 1, g~), not its conjugate); the no-moment row
    holds g~ = rho~'/rho~ at the end, computed here from the profiles' closed forms."""
    from jaxrod.model._boundary import KINDS, end_rows

    rod = jaxrod.Rod(1.0, 0.01, density=jaxrod.Exponential(1.0, -0.8), stiffness=1.0)
    drag = jaxrod.Viscous(normal=jaxrod.Exponential(2.0, 0.5), tangential=1.0)
    w = 3.0
    rho, xi = math.exp(-0.8), 2.0 * math.exp(0.5)
    g = (-0.8 * rho + 1j * 0.5 * xi / w) / (rho + 1j * xi / w)  # at s = L = 1
    for kind in KINDS:
        rows, _, null = (np.asarray(x) for x in end_rows(rod, w, kind, True, medium=drag))
        assert np.max(np.abs(rows @ null)) < 1e-15, kind
        assert np.linalg.matrix_rank(np.concatenate([rows, null.T])) == 4, kind
    rows, _, _ = end_rows(rod, w, "free", True, medium=drag)
    m = np.asarray(rows)[1]
    assert abs(-m[2] / m[3] - g) < 1e-14
