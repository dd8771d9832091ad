r"""The outputs of a rod in a viscous medium (issue 27, item 3): the power balance in the validity
report, thrust / power / Sp in `jaxrod simulate`, its npz and sweeps, and the viewer's line.

**The power balance.** Over one period of a periodic motion the rod's kinetic and elastic energy
return to their values, so the mean power the driven base puts in,
$\langle -\mathbf n(0)\cdot\dot{\mathbf r}_0 - B\theta'(0)\dot\theta(0)\rangle$ (the force and
moment the driver exerts times the base's velocity and turning rate; Landau & Lifshitz,
*Theory of Elasticity*, Section 19; with a free tip $\mathbf n(0) = -\int(\mu\mathbf a -
\mathbf f)\,ds$), equals the mean power the fluid dissipates, $\langle\int -\mathbf f\cdot
\mathbf v\,ds\rangle$ (the resistive force of Gray & Hancock 1955; Lauga & Powers 2009, Rep.
Prog. Phys. 72, 096601, Section 3). jaxrod evaluates both on its nonlinear frames, whose motion
solves the linear theory: they agree to the linear theory's neglected order, $O(\max|\theta|^2)$
relative (measured here: $0.08\max|\theta|^2$ for a heave of $10^{-2}$, $2.5\times10^{-7}$ at
$\max|\theta| = 2\times10^{-3}$), which is the stated tolerance, plus the run's own numerical
error estimate (which must be below 1 %: else the balance is not resolved).
"""

import dataclasses
import json

import numpy as np
import pytest
from test_medium import OMEGA, TOML, _rod, _scene

import jaxrod

HEAVE = 0.01


@pytest.fixture(scope="module")
def heaved():
    scene = _scene(_rod(1.0, 0.0, 1.0), 20.0, jaxrod.Heaved(HEAVE))
    return scene, jaxrod.propulsion(scene)


def test_power_balance_holds_to_its_tolerance(heaved):
    scene, out = heaved
    v = out.validity
    assert v.power_in is not None and float(v.power_out) == float(out.dissipation)
    theta2 = float(v.max_abs_theta) ** 2
    # the tolerance is the linear theory's order plus the (small) numerical estimate
    assert theta2 <= float(v.power_tol) <= theta2 + 1e-6
    assert float(v.power_error) < 1e-6
    assert float(v.power_mismatch) <= float(v.power_tol)
    assert bool(v.power_ok) and bool(v.ok)
    # and the two numbers are the closed form's to that order (test_medium checks 1e-8 at 1e-3)
    assert float(v.power_in) == pytest.approx(float(v.power_out), rel=theta2)
    report = v.report()
    assert "power balance: ok" in report
    assert f"{float(v.power_in):.6g}" in report and f"{float(v.power_out):.6g}" in report
    assert "model: in a viscous medium: normal xi = 20, Sp = " in report
    assert f"Sp = {float(out.sperm_number[0]):.4g}" in report
    d = v.as_dict()
    assert d["power_ok"] and d["medium"] == "viscous" and d["medium_normal"] == 20.0


def test_a_broken_balance_is_flagged(heaved):
    _, out = heaved
    v = out.validity
    bad = dataclasses.replace(v, power_in=v.power_in * (1 + 10 * float(v.power_tol)))
    assert not bool(bad.ok) and not bool(bad.power_ok)
    assert any(p.startswith("power balance broken") for p in bad.problems())
    assert "power balance: BROKEN" in bad.report() and "validity: INVALID" in bad.report()


def _filament(B, mu, J, xi, omega, L, base, tip, values):
    r"""`(Y(s), Y'(s), ...)` at `s = 0` of the uniform filament $BY^{(4)} + \omega^2 J Y'' =
    \omega^2(\mu + i\xi/\omega)Y$ (no jaxrod): four exponentials $e^{ks}$, $k^2$ the roots of
    $Bk^4 + \omega^2 J k^2 - \omega^2\tilde\mu = 0$, and two conditions at each end, each a
    derivative order set to a value, the shear $-BY^{(3)} - \omega^2 J Y'$ (order 3) included."""
    q = np.roots([B, omega**2 * J, -(omega**2) * (mu + 1j * xi / omega)])
    k = np.concatenate([np.sqrt(q.astype(complex)), -np.sqrt(q.astype(complex))])
    shift = np.where(k.real > 0, L, 0.0)

    def row(x, order):
        e = np.exp(k * (x - shift))
        return (B * k**3 + omega**2 * J * k) * e if order == 3 else k**order * e

    rows = [row(0.0, o) for o in base] + [row(L, o) for o in tip]
    c = np.linalg.solve(np.array(rows), np.array(list(values) + [0.0, 0.0], complex))
    return [k**o * np.exp(-k * shift) @ c for o in range(3)] + [row(0.0, 3) @ c]


#: The ends as derivative orders set (3: the shear), and the drives: (base, h, a).
TIPS = {"clamped": (0, 1), "pinned": (0, 2), "sliding": (1, 3), "free": (2, 3)}
BASES = {
    "heave": (jaxrod.Heaved(1e-3, 0.4), (0, 1), 1e-3 * np.exp(0.4j), 0.0),
    "heave-hinged": (jaxrod.Heaved(1e-3, 0.4, angle="free"), (0, 2), 1e-3 * np.exp(0.4j), 0.0),
    "pitch": (jaxrod.Pitched(1e-3, 0.4), (0, 1), 0.0, 1e-3 * np.exp(0.4j)),
}


@pytest.mark.parametrize(
    "tip, drive", [("clamped", "heave"), ("pinned", "heave-hinged"), ("sliding", "heave")]
)
def test_the_balance_at_a_tip_that_holds(tip, drive):
    r"""A clamped, pinned or sliding tip takes no power (it does not move, or takes no force
    where it moves, and does not turn or takes no moment) but a force: the base's force comes
    from the rod's torque balance about the tip. The power put in equals the closed form's
    $\tfrac12\mathrm{Re}(F\bar V) - \tfrac12\mathrm{Re}(B Y^{(2)}\bar\Omega)$ at the base (with
    rotary inertia: $F = BY^{(3)} + \omega^2 J Y'$) to the linear theory's order, $\max|\theta|^2$,
    and the dissipation to the same. The terms each case needs: a clamped tip's moment $M(L)$
    (left out, the power put in is 8 % off), the rotary term $\int J\theta_{tt}$ where the tip
    moves (left out at the sliding tip: 2e-3 off, against $\max|\theta|^2 = 4\times10^{-6}$;
    where the tip is held in place its mean power vanishes for constant $J$).
    """
    B, mu, J, xi, L = 1.0, 0.5, 0.01, 20.0, 1.0
    base, orders, h, a = BASES[drive]
    rod = jaxrod.Rod(L, 0.01, density=mu, stiffness=B, model="consistent", rotary_inertia=J)
    water = jaxrod.Viscous(normal=xi, tangential=xi / 2)
    mode = jaxrod.boundary_mode(rod, 1, OMEGA, base, tip, medium=water)
    v = jaxrod.propulsion(jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [mode]), medium=water)).validity
    assert v.power_in is not None, v.power_note
    Y0, dY0, ddY0, shear = _filament(B, mu, J, xi, OMEGA, L, orders, TIPS[tip], (h, a))
    vel, turn = -1j * OMEGA * Y0, -1j * OMEGA * dY0
    want = 0.5 * np.real(shear * np.conj(vel)) - 0.5 * np.real(B * ddY0 * np.conj(turn))
    theta2 = float(v.max_abs_theta) ** 2
    assert float(v.power_in) == pytest.approx(want, rel=theta2)
    assert float(v.power_out) == pytest.approx(want, rel=theta2)
    assert bool(v.power_ok) and float(v.power_mismatch) <= theta2 <= float(v.power_tol)


def test_the_two_balances_agree_at_a_free_tip():
    """At a free tip the base's force follows from the rod's momentum alone; the torque balance
    about the tip gives it as well (to the linear theory's order: it leaves the tension out)."""
    from jaxrod import _propulsion

    scene = _scene(_rod(1.0, 0.5, 1.0), 20.0, jaxrod.Heaved(HEAVE))
    assert _propulsion._tip(scene) == "free"
    v = jaxrod.propulsion(scene).validity
    held = _propulsion._tip
    try:
        _propulsion._tip = lambda scene: "held"
        w = jaxrod.propulsion(scene).validity
    finally:
        _propulsion._tip = held
    theta2 = float(v.max_abs_theta) ** 2
    assert float(w.power_in) == pytest.approx(float(v.power_in), rel=theta2)
    # the power out is the same arithmetic in both programs, equal up to rounding: XLA contracts
    # each program's multiply-adds as it chooses, and the sums run over thousands of terms
    eps = float(np.finfo(np.float64).eps)
    assert float(w.power_out) == pytest.approx(float(v.power_out), rel=1e4 * eps)


def test_a_balance_not_checked_is_said():
    """An initial-value mode's tip is whatever the initial values make it: it may take power,
    and its force is not known. No balance is checked, and the report says so instead of
    staying silent."""
    rod = _rod(1.0, 0.5, 1.0)
    water = jaxrod.Viscous(normal=20.0, tangential=10.0)
    mode = jaxrod.Mode(1, [0.0, 1e-3, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    v = jaxrod.propulsion(jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [mode]), medium=water)).validity
    assert v.power_in is None and bool(v.ok)
    assert "power balance: not checked" in v.report() and "initial-value" in v.report()


def test_an_under_resolved_balance_is_flagged():
    # 4 frames cannot resolve the period's harmonics (the nonlinear frames' second one aliases):
    # the numerical estimate says the balance has less than two digits, it is flagged
    from jaxrod._validity import POWER_ERROR_LIMIT

    scene = _scene(_rod(1.0, 0.0, 1.0), 20.0, jaxrod.Heaved(HEAVE))
    v = jaxrod.propulsion(scene, frames=4).validity
    assert float(v.power_error) >= POWER_ERROR_LIMIT
    assert not bool(v.power_ok) and not bool(v.ok)
    assert any(p.startswith("power balance broken") for p in v.problems())


def test_a_vacuum_report_is_unchanged():
    rod = jaxrod.Rod(1.0, 0.01, density=1.0, stiffness=1.0, model="consistent")
    mode = jaxrod.boundary_mode(rod, 1, OMEGA, jaxrod.Heaved(HEAVE), "free")
    res = jaxrod.simulate(jaxrod.Scene(rod, jaxrod.Drive(OMEGA, [mode])), s=np.linspace(0, 1, 9))
    v = res.validity
    assert v.medium == "" and v.power_in is None and v.sperm_number is None
    assert "medium" not in v.report() and "power" not in v.report()
    assert not any(k.startswith(("medium", "power", "sperm")) for k in v.as_dict())


def _scene_file(tmp_path, normal=50.0):
    text = TOML.format(medium=f"normal = {normal}\ntangential = 25.0")
    path = tmp_path / "filament.toml"
    path.write_text(text + "\n[solve]\npoints = 20\nframes = 8\n")
    return path


def test_simulate_prints_and_writes_thrust_power_sp(tmp_path, capsys):
    from jaxrod.io import read_npz, read_scene
    from jaxrod_cli import main

    path = _scene_file(tmp_path)
    npz = tmp_path / "run.npz"
    html = tmp_path / "run.html"
    assert main(["simulate", str(path), "--out", str(npz), "--html", str(html), "--json"]) == 0
    printed = capsys.readouterr().out
    want = jaxrod.propulsion(read_scene(str(path)).build())
    thrust, power = float(want.thrust), float(want.dissipation)
    sp = float(want.sperm_number[0])
    assert f"thrust: {thrust:.6g}" in printed
    assert f"power: {power:.6g}" in printed
    assert f"sperm number Sp per mode: {sp:.4g}" in printed
    assert "power balance: ok" in printed
    (line,) = [x for x in printed.splitlines() if x.startswith("{")]  # the --json line
    metrics = json.loads(line)
    saved = read_npz(npz)
    for m in (metrics, saved["metrics"]):
        assert m["thrust"] == pytest.approx(thrust, rel=1e-12)
        assert m["power"] == pytest.approx(power, rel=1e-12)
        assert m["Sp"] == pytest.approx([sp], rel=1e-12)
    assert saved["validity"]["power_ok"] and saved["validity"]["medium"] == "viscous"
    # the viewer: the medium and the thrust on the info panel
    page = html.read_text()
    assert 'class="jr-meta-medium"' in page
    assert "viscous, normal xi = 50" in page and f"thrust = {thrust:.6g}" in page
    again = tmp_path / "again.html"  # the viewer of the saved run (`jaxrod view`)
    assert main(["view", str(npz), "--html", str(again)]) == 0
    assert f"thrust = {thrust:.6g}" in again.read_text()


def test_sweep_over_normal_drag_stores_propulsion(tmp_path):
    import xarray as xr

    from jaxrod.io import read_scene
    from jaxrod.sweep import SweepPlan, parse_axis, run_sweep

    spec = read_scene(str(_scene_file(tmp_path)))
    out = tmp_path / "sweep.zarr"
    plan = SweepPlan((parse_axis("medium.normal=30,60"),), chunk=2)
    assert run_sweep(spec, plan, out, progress=False).complete
    ds = xr.open_zarr(out)
    assert set(ds.data_vars) >= {"thrust", "power", "Sp"}
    for i, xi in enumerate((30.0, 60.0)):
        cell = spec.replace_keys([f"medium.normal={xi}"]).build()
        want = jaxrod.propulsion(cell)
        assert bool(ds.valid[i]), str(ds.reason[i].values)
        assert float(ds.thrust[i]) == pytest.approx(float(want.thrust), rel=1e-12)
        assert float(ds.power[i]) == pytest.approx(float(want.dissipation), rel=1e-12)
        assert float(ds.Sp[i, 0]) == pytest.approx(float(want.sperm_number[0]), rel=1e-12)
    # the heat maps (`jaxrod sweep --plot`, the sweep page) show them over the axis
    from jaxrod_cli._sweep import _store_maps, plot_store

    maps = _store_maps(str(out))
    np.testing.assert_array_equal(maps["variables"]["thrust"][0], ds.thrust.values)
    np.testing.assert_array_equal(maps["variables"]["power"][0], ds.power.values)
    np.testing.assert_array_equal(maps["variables"]["Sp (mode 1)"][0], ds.Sp.values[:, 0])
    png = plot_store(str(out), str(tmp_path / "maps.png"))
    with open(png, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_a_turned_and_moved_base_changes_nothing_but_the_force_direction(heaved):
    """The whole rod turned rigidly by its base angle and moved: the heave is along the rod's
    normal at rest, so the thrust (along the rod at rest), the torque, the dissipation and the
    power put in are those of the unturned rod (to rounding), and the force turns with it."""
    import equinox as eqx
    import jax.numpy as jnp

    scene, out = heaved
    angle = 0.4
    turned = eqx.tree_at(lambda sc: sc.base_angle, scene, jnp.asarray(angle))
    turned = eqx.tree_at(lambda sc: sc.base, turned, jnp.asarray([0.3, -0.7]))
    got = jaxrod.propulsion(turned)
    scale = abs(float(out.thrust)) + float(out.dissipation)
    for name in ("thrust", "torque", "dissipation"):
        assert abs(float(getattr(got, name)) - float(getattr(out, name))) <= 1e-10 * scale, name
    assert abs(float(got.validity.power_in) - float(out.validity.power_in)) <= 1e-10 * scale
    c, s = np.cos(angle), np.sin(angle)
    want = np.array([[c, -s], [s, c]]) @ np.asarray(out.force)
    np.testing.assert_allclose(np.asarray(got.force), want, rtol=0, atol=1e-10 * scale)
    assert bool(got.validity.power_ok)
