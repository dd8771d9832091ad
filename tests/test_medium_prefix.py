r"""The prefix scheme in a viscous medium (issue 27, item 2: "both schemes").

The prefix scheme is the seed's appendix method: output point $s_i$ takes the coefficients of
(4.4) frozen at $s_i$ on the whole of $[0, s_i]$. In a medium the only change is $\rho \to
\tilde\rho = \rho + i\xi_\perp/\omega$ (`jaxrod.model._medium`), so each prefix is the
constant-coefficient system $b'''' = c_0 b - c_2 b'' - c_3 b'''$ with the complex
$c_0 = \omega^2\tilde\rho(s_i)/B(s_i)$ and the real $c_2 = \omega^2\rho I/B$, $c_3 = B'/B$ at
$s_i$; its state is $Z(s_i) = e^{A_i s_i}Z(0)$, with $Z(0) = \gamma + i\delta$ (an IVP) or
the solution of the BVP's conditions on $[0, s_i]$; $\Theta(s_i) = -Z_2(s_i)/(\omega^2
\tilde\rho(s_i))$ and $\kappa$'s amplitude $-Z_3(s_i)/(\omega^2\tilde\rho(s_i))$. The references:

- that recipe written here with SciPy's `expm` (no jaxrod numerics), to 1e-12 of max|theta|;
- a uniform rod in a uniform medium, where the frozen coefficients are the true ones: the prefix
  scheme equals the continuous scheme (an IVP everywhere, a BVP at the tip, where the last
  prefix is the whole rod), to 1e-10;
- the scheme's own diffrax cross-check (`jaxrod.Prefix(solver=...)`), to 1e-9;
- a vanishing drag: the vacuum's prefix scheme, to first order in $\xi$.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxrod

P = 4.0
E = 2e3
S = np.linspace(0.0, 1.0, 11)
T = np.linspace(0.0, 1.5, 7)
GAMMA = np.array([0.0, 0.0, -0.01, 0.002])
DELTA = np.array([0.0, 0.0, 0.003, 0.0])


def _tapered(E=E):
    return jaxrod.Rod(
        1.0, lambda s: 0.05 * (1 - 0.4 * s), density=lambda s: 1.0 + 0.5 * s, youngs_modulus=E
    )


def _drag():
    return jaxrod.Viscous(normal=lambda s: 2.0 * (1 - 0.3 * s), tangential=1.0)


def _frozen(rod, medium, s, omega, E=E):
    """The frozen complex companion matrix at `s` and rho~(s), by hand (NumPy)."""
    R = float(rod.radius(s))
    inertia = np.pi * R**4 / 4
    B = E * inertia
    dB = float(jax.grad(rod.bending_stiffness)(jnp.asarray(float(s))))
    rho = float(rod.density(s))
    rho_t = rho + 1j * float(medium.normal(s)) / omega
    A = np.zeros((4, 4), complex)
    A[0, 1] = A[1, 2] = A[2, 3] = 1.0
    A[3, 0] = omega**2 * rho_t / B
    A[3, 2] = -(omega**2) * rho * inertia / B
    A[3, 3] = -dB / B
    return A, rho_t


def _frames(amplitude, omega=P):
    """`Re[a e^{-i omega t}]` at the frames `T`: `(T, N)`."""
    return np.real(amplitude[None, :] * np.exp(-1j * omega * T[:, None]))


def test_prefix_in_a_medium_is_the_frozen_exponential_ivp():
    rod, water = _tapered(), _drag()
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(1, GAMMA, DELTA)]), medium=water)
    res = jaxrod.simulate(scene, "prefix", s=S, t=T, outputs=("theta", "kappa"))
    assert bool(res.validity.ok), res.validity.report()
    theta, kappa = [], []
    for si in S:
        A, rho_t = _frozen(rod, water, si, P)
        z = scipy.linalg.expm(A * si) @ (GAMMA + 1j * DELTA)
        theta.append(-z[2] / (P**2 * rho_t))
        kappa.append(-z[3] / (P**2 * rho_t))
    want_t, want_k = _frames(np.array(theta)), _frames(np.array(kappa))
    assert np.max(np.abs(np.asarray(res.theta) - want_t)) < 1e-12 * np.max(np.abs(want_t))
    assert np.max(np.abs(np.asarray(res.kappa) - want_k)) < 1e-12 * np.max(np.abs(want_k))


def test_prefix_in_a_medium_is_the_frozen_exponential_bvp():
    """A heaved base and a free tip, solved on each prefix $[0, s_i]$ (the appendix's BVP: its
    "L" is the prefix's end), with the BVP's own rows and complex values. (A stiffer rod than
    above: the prefix BVP's condition number is 1e11 at E = 2e3, in a vacuum as well.)"""
    rod, water = _tapered(2e4), _drag()
    mode = jaxrod.boundary_mode(rod, 1, P, jaxrod.Heaved(1e-3, 0.4), "free", medium=water)
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=water)
    # (a short prefix's BVP is ill-conditioned, its ends' conditions nearly coincide: as in a
    # vacuum; an empty one is taken by continuity, tested below)
    s = S[4:]
    res = jaxrod.simulate(scene, "prefix", s=s, t=T, outputs=("theta",))
    assert bool(res.validity.ok), res.validity.report()
    rows = np.asarray(mode.bvp.rows)
    values = np.asarray(mode.bvp.values) + 1j * np.asarray(mode.bvp_sin.values)
    theta = []
    for si in s:
        A, rho_t = _frozen(rod, water, si, P, E=2e4)
        end = scipy.linalg.expm(A * si)
        system = np.stack(
            [rows[j] @ end if e else rows[j] for j, e in enumerate(mode.bvp.at_end)]
        ).astype(complex)
        z = end @ np.linalg.solve(system, values)
        theta.append(-z[2] / (P**2 * rho_t))
    want = _frames(np.array(theta))
    assert np.max(np.abs(np.asarray(res.theta) - want)) < 1e-11 * np.max(np.abs(want))
    # s = 0 (an empty prefix) is taken from the first non-empty one, as in a vacuum
    both = jaxrod.simulate(scene, "prefix", s=np.array([0.0, 0.5]), t=T, outputs=("theta",))
    assert np.all(np.isfinite(np.asarray(both.theta))) and bool(both.validity.ok)


def test_uniform_rod_prefix_equals_continuous():
    rod = jaxrod.Rod(1.0, 0.05, density=1.0, youngs_modulus=E)
    water = jaxrod.Viscous(normal=2.0, tangential=1.0)
    ivp = jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(1, GAMMA, DELTA)]), medium=water)
    a = jaxrod.simulate(ivp, "prefix", s=S, t=T, outputs=("theta", "kappa", "r"))
    b = jaxrod.simulate(ivp, "continuous", s=S, t=T, outputs=("theta", "kappa", "r"))
    top = np.max(np.abs(np.asarray(b.theta)))
    assert np.max(np.abs(np.asarray(a.theta) - np.asarray(b.theta))) < 1e-10 * top
    assert np.max(np.abs(np.asarray(a.kappa) - np.asarray(b.kappa))) < 1e-10 * np.max(
        np.abs(np.asarray(b.kappa))
    )
    assert np.max(np.abs(np.asarray(a.r) - np.asarray(b.r))) < 1e-10
    mode = jaxrod.boundary_mode(rod, 1, P, jaxrod.Heaved(1e-3, 0.4), "free", medium=water)
    bvp = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=water)
    ends = np.array([0.5, 1.0])  # the last prefix is the whole rod
    a = np.asarray(jaxrod.simulate(bvp, "prefix", s=ends, t=T, outputs=("theta",)).theta)
    b = np.asarray(jaxrod.simulate(bvp, "continuous", s=ends, t=T, outputs=("theta",)).theta)
    assert np.max(np.abs(a[:, -1] - b[:, -1])) < 1e-10 * np.max(np.abs(b[:, -1]))
    assert np.max(np.abs(a[:, 0] - b[:, 0])) > 1e-3 * np.max(np.abs(b[:, 0]))  # a shorter one


def test_the_diffrax_cross_check_in_a_medium():
    import diffrax

    rod, water = _tapered(), _drag()
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(1, GAMMA, DELTA)]), medium=water)
    exact = jaxrod.simulate(scene, "prefix", s=S, t=T, outputs=("theta", "r"))
    ode = jaxrod.simulate(
        scene, jaxrod.Prefix(solver=diffrax.Dopri8()), s=S, t=T, outputs=("theta", "r")
    )
    top = np.max(np.abs(np.asarray(exact.theta)))
    assert np.max(np.abs(np.asarray(ode.theta) - np.asarray(exact.theta))) < 1e-9 * top
    assert np.max(np.abs(np.asarray(ode.r) - np.asarray(exact.r))) < 1e-9


@pytest.mark.parametrize("xi", [1e-5, 1e-7])
def test_a_vanishing_drag_is_the_vacuum(xi):
    rod = _tapered()
    vac = jaxrod.Scene(rod, jaxrod.Drive(P, [jaxrod.Mode(1, GAMMA, DELTA)]))
    faint = jaxrod.Scene(
        rod, jaxrod.Drive(P, [jaxrod.Mode(1, GAMMA, DELTA)]), medium=jaxrod.Viscous(xi, xi)
    )
    a = np.asarray(jaxrod.simulate(vac, "prefix", s=S, t=T, outputs=("theta",)).theta)
    b = np.asarray(jaxrod.simulate(faint, "prefix", s=S, t=T, outputs=("theta",)).theta)
    # d theta / d xi is O(|theta| L / (rho omega)) per unit drag (the relative size of the drag
    # term, xi / (rho omega), with rho ~ 1, omega = 4): a first-order difference
    assert np.max(np.abs(a - b)) < 10 * xi * np.max(np.abs(a))


def test_propulsion_refuses_the_prefix_scheme():
    rod = jaxrod.Rod(1.0, 0.05, density=1.0, youngs_modulus=2e4)
    water = jaxrod.Viscous(normal=2.0, tangential=1.0)
    mode = jaxrod.boundary_mode(rod, 1, P, jaxrod.Heaved(1e-3), "free", medium=water)
    scene = jaxrod.Scene(rod, jaxrod.Drive(P, [mode]), medium=water)
    with pytest.raises(ValueError, match=r"`scheme` = 'prefix' in jaxrod.propulsion"):
        jaxrod.propulsion(scene, "prefix")


def test_a_sweep_in_the_prefix_scheme_stores_no_propulsion(tmp_path):
    """A sweep of a scene in a medium in the prefix scheme runs; the fluid's force (the continuous
    scheme's: `jaxrod.propulsion` refuses the prefix scheme) is not stored for it."""
    import xarray as xr

    from jaxrod.io import read_scene
    from jaxrod.sweep import SweepPlan, parse_axis, run_sweep

    path = tmp_path / "prefix.toml"
    path.write_text(
        "[rod]\nlength = 1.0\nradius = 0.05\ndensity = 1.0\nyoungs_modulus = 2e4\n"
        "[medium]\nnormal = 2.0\ntangential = 1.0\n"
        "[drive]\nP = 4.0\n"
        "modes = [{ m = 1, gamma = [0.0, 0.0, -0.01, 0.002], delta = [0.0, 0.0, 0.003, 0.0] }]\n"
        '[solve]\npoints = 10\nframes = 8\nscheme = "prefix"\n'
    )
    spec = read_scene(str(path))
    out = tmp_path / "sweep.zarr"
    report = run_sweep(spec, SweepPlan((parse_axis("medium.normal=1,2"),), chunk=2), out)
    assert report.complete and report.valid == 2
    ds = xr.open_zarr(out)
    assert "thrust" not in ds.data_vars and "power" not in ds.data_vars
    from jaxrod.metrics import path_length

    cell = jaxrod.simulate(spec.replace_keys(["medium.normal=2.0"]).build())
    assert float(ds.tip_distance[1]) == pytest.approx(float(path_length(cell.tip)), rel=1e-10)
