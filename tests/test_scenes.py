"""Scene files and presets: loading, named errors, round trips, and every preset running."""

import math

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

import jax.numpy as jnp
import numpy as np
import pytest

import jaxrod
from jaxrod.io import SceneError, list_presets, load_scene, read_scene, scene_from_toml

BASE = """
[scene]
name = "tentacle"
description = "test scene"

[rod]
length = 2.0
radius = "10*exp(-2.8*s)"
density = 1.5
youngs_modulus = 0.16e9

[drive]
P = 1.3
modes = [{ m = 5, gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5] }]

[solve]
scheme = "prefix"
amplitude = "equation"
points = 600
frames = 368
t_end = 5.0
base = [0.0, 0.0]
"""

PRESETS = list(list_presets())
FIGURES = [
    "4.1a",
    "4.1b",
    "4.2",
    "5.1",
    "5.2a",
    "5.2b",
    "5.3a",
    "5.3b",
    "5.4",
    "5.5a",
    "5.5b",
    "6.1",
    "6.2",
    "6.3",
]


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_base_scene_loads_into_the_core_scene(tmp_path):
    path = write(tmp_path, BASE)
    scene = jaxrod.load_scene(str(path))
    assert isinstance(scene, jaxrod.Scene)
    assert float(scene.rod.length) == 2.0
    assert float(scene.rod.radius(1.0)) == pytest.approx(10 * math.exp(-2.8), rel=1e-14)
    assert float(scene.rod.density(0.3)) == 1.5
    assert float(scene.drive.P) == 1.3
    mode = scene.drive.modes[0]
    assert mode.m == 5.0
    np.testing.assert_array_equal(np.asarray(mode.gamma), [-0.3, 5, -5, 0.3])
    assert (scene.settings.scheme, scene.settings.amplitude) == ("prefix", "equation")
    assert (scene.settings.points, scene.settings.frames, scene.settings.t_end) == (600, 368, 5.0)
    assert scene.name == "tentacle"


def test_every_figure_has_a_preset():
    for fig in FIGURES:
        assert f"fig{fig}" in PRESETS, fig
        assert read_scene(f"fig{fig}").data["scene"]["figure"].startswith(fig)
    assert "appendix" in PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_preset_round_trips_through_toml(name):
    spec = read_scene(name)
    again = scene_from_toml(spec.to_toml(), "again")
    assert again.data == spec.data
    assert tomllib.loads(spec.to_toml())  # valid TOML


@pytest.mark.parametrize("name", PRESETS)
def test_preset_documents_its_choices(name):
    spec = read_scene(name)
    scene = spec.data["scene"]
    assert scene.get("description") and scene.get("caption") and scene.get("notes"), name
    assert "validity" in scene.get("notes", "").lower(), f"{name}: notes must state its validity"


def test_radius_expression_and_family_give_the_same_simulation(tmp_path):
    # a mild taper (B'/B = -2), so that both schemes are valid and B' comes from autodiff
    text = BASE.replace('radius = "10*exp(-2.8*s)"', 'radius = "10*exp(-0.5*s)"')
    expr = load_scene(str(write(tmp_path, text)), points=12, frames=3)
    fam_text = BASE.replace(
        'radius = "10*exp(-2.8*s)"',
        'radius = { family = "exponential", scale = 10.0, rate = -0.5 }',
    )
    fam = load_scene(str(write(tmp_path, fam_text, "f.toml")), points=12, frames=3)
    a = jaxrod.simulate(expr)  # prefix: B'(s_i) enters every frozen prefix
    b = jaxrod.simulate(fam)
    np.testing.assert_allclose(np.asarray(a.r), np.asarray(b.r), rtol=0, atol=1e-12)
    assert float(np.max(np.abs(np.asarray(a.theta)))) > 0.1  # a bent rod, not a trivial one


def test_comparison_constants(tmp_path):
    spec = read_scene(str(write(tmp_path, BASE)))
    L, c = 2.0, -2.8
    mean = 10 * (math.exp(c * L) - 1) / (c * L)
    for value, expected in (
        ("mean", mean),
        ("base", 10.0),
        ("tip", 10 * math.exp(c * L)),
        (4.0, 4.0),
    ):
        comp = spec.comparison("constant-radius", value)
        assert comp.data["rod"]["radius"] == pytest.approx(expected, rel=1e-12)
        assert comp.data["rod"]["b_prime"] == "auto"
    dens = spec.comparison("constant-density", 2.0)
    assert dens.data["rod"]["density"] == 2.0 and dens.data["rod"]["radius"] == "10*exp(-2.8*s)"
    assert spec.comparison() is None
    other = spec.comparison(
        str(write(tmp_path, BASE.replace("density = 1.5", "density = 3.0"), "other.toml"))
    )
    assert other.data["rod"]["density"] == 3.0
    with pytest.raises(SceneError, match="same length"):
        spec.comparison(
            str(write(tmp_path, BASE.replace("length = 2.0", "length = 3.0"), "l.toml"))
        )


def test_overrides(tmp_path):
    spec = read_scene(str(write(tmp_path, BASE)))
    spec2 = spec.replace_keys(
        ["rod.b_prime=zero", "rod.youngs_modulus=1.2e4", 'rod.radius="3*(sin(9*s) + 1.3)"']
    ).replace_solve(points=7)
    assert spec2.data["rod"]["b_prime"] == "zero"
    assert spec2.data["rod"]["youngs_modulus"] == 1.2e4
    assert spec2.data["rod"]["radius"] == "3*(sin(9*s) + 1.3)"
    assert spec2.solve["points"] == 7 and spec.solve["points"] == 600
    with pytest.raises(SceneError) as err:
        spec.replace_keys(["rod.radus=3"])
    assert err.value.key == "rod.radus"


# Each malformed scene: (replace this, with that) -> the key named in the error and a phrase.
MALFORMED = [
    ("[rod]", "[rod", "", "not valid TOML"),
    ("[solve]", "[solver]", "solver", "unknown key"),
    ("length = 2.0", "lenght = 2.0", "rod.lenght", "did you mean `length`"),
    ("length = 2.0", "", "rod.length", "missing"),
    ("length = 2.0", "length = -2.0", "rod.length", "must be positive"),
    ("length = 2.0", 'length = "2"', "rod.length", "must be a number"),
    ('radius = "10*exp(-2.8*s)"', 'radius = "10*exp(-2.8*s"', "rod.radius", "expected ')'"),
    ('radius = "10*exp(-2.8*s)"', 'radius = "__import__(s)"', "rod.radius", "unknown name"),
    ('radius = "10*exp(-2.8*s)"', 'radius = "1 - s"', "rod.radius", "finite and positive"),
    ('radius = "10*exp(-2.8*s)"', 'radius = "log(s - 1)"', "rod.radius", "finite and positive"),
    ('radius = "10*exp(-2.8*s)"', "radius = true", "rod.radius", "must be a number"),
    (
        'radius = "10*exp(-2.8*s)"',
        'radius = { family = "spline" }',
        "rod.radius.family",
        "must be one of",
    ),
    ('radius = "10*exp(-2.8*s)"', "radius = { scale = 1.0 }", "rod.radius.family", "needs"),
    (
        'radius = "10*exp(-2.8*s)"',
        'radius = { family = "exponential", scale = 1.0, rat = 1.0 }',
        "rod.radius.rat",
        "unknown key",
    ),
    (
        'radius = "10*exp(-2.8*s)"',
        'radius = { family = "exponential", scale = 1.0 }',
        "rod.radius",
        "bad exponential parameters",
    ),
    ("density = 1.5", "density = 0.0", "rod.density", "finite and positive"),
    ("density = 1.5", 'density = "foo(s)"', "rod.density", "unknown name 'foo'"),
    ("youngs_modulus = 0.16e9", "", "rod.youngs_modulus", "missing"),
    ("youngs_modulus = 0.16e9", "youngs_modulus = 0", "rod.youngs_modulus", "must be positive"),
    (
        "youngs_modulus = 0.16e9",
        'youngs_modulus = 1e9\nb_prime = "exact"',
        "rod.b_prime",
        "unknown name 'exact'",
    ),
    (
        "youngs_modulus = 0.16e9",
        'bending_stiffness = "-s"',
        "rod.bending_stiffness",
        "finite and positive",
    ),
    ("P = 1.3", "", "drive.P", "missing"),
    ("P = 1.3", "P = -1.3", "drive.P", "must be positive"),
    ("modes = [{ m = 5,", "modes = [{ n = 5,", "drive.modes[0].n", "unknown key"),
    ("m = 5,", "m = 0,", "drive.modes[0].m", "must be positive"),
    (
        "gamma = [-0.3, 5, -5, 0.3]",
        "gamma = [-0.3, 5, -5]",
        "drive.modes[0].gamma",
        "list of 4 numbers",
    ),
    (
        "gamma = [-0.3, 5, -5, 0.3]",
        'gamma = [-0.3, 5, -5, "x"]',
        "drive.modes[0].gamma[3]",
        "must be a number",
    ),
    ("delta = [5, -2, 0.1, -0.5]", 'bvp = [[0, "0", 0.5]]', "drive.modes[0]", "either `gamma`"),
    (
        "gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5]",
        'bvp = [[0, "0", 0.5], [0, "L", 0.5], [1, "0", 0.0]]',
        "drive.modes[0].bvp",
        "four",
    ),
    (
        "gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5]",
        'bvp = [[0, "0", 0.5], [0, "L", 0.5], [1, "0", 0.0], [1, "M", -2.0]]',
        "drive.modes[0].bvp[3]",
        "location",
    ),
    (
        "gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5]",
        'bvp = [[0, "0", 0.5], [0, "L", 0.5], [1, "0", 0.0], [4, "L", -2.0]]',
        "drive.modes[0].bvp[3]",
        "order",
    ),
    (
        "gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5]",
        'bvp = [[0, "0", 0.5], [0, "0", 0.5], [1, "0", 0.0], [1, "L", -2.0]]',
        "drive.modes[0].bvp[1]",
        "repeats",
    ),
    (
        "modes = [{ m = 5, gamma = [-0.3, 5, -5, 0.3], delta = [5, -2, 0.1, -0.5] }]",
        "modes = []",
        "drive.modes",
        "non-empty",
    ),
    ('scheme = "prefix"', 'scheme = "implicit"', "solve.scheme", "must be one of"),
    ('amplitude = "equation"', 'amplitude = "code"', "solve.amplitude", "must be one of"),
    ("points = 600", "points = 0", "solve.points", "must be >= 1"),
    ("points = 600", "points = 600.5", "solve.points", "must be an integer"),
    ("frames = 368", "frames = true", "solve.frames", "must be an integer"),
    ("t_end = 5.0", "t_end = -1.0", "solve.t_end", "must be >= 0"),
    ("base = [0.0, 0.0]", "base = [0.0, 0.0, 0.0]", "solve.base", "list of 2 numbers"),
    (
        "base = [0.0, 0.0]",
        'base = [0.0, 0.0]\n[compare]\nrod = "constant-radius"\nvalue = "median"',
        "compare.value",
        "must be one of",
    ),
    ("base = [0.0, 0.0]", "base = [0.0, 0.0]\n[compare]\nvalue = 2.0", "compare.rod", "missing"),
    ('name = "tentacle"', "name = 3", "scene.name", "must be a string"),
]


@pytest.mark.parametrize("old, new, key, phrase", MALFORMED)
def test_malformed_scene_names_file_key_and_problem(tmp_path, old, new, key, phrase):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(SceneError) as err:
        read_scene(str(path))
    assert err.value.source == str(path)
    assert err.value.key == key, str(err.value)
    assert phrase in str(err.value)
    assert str(path) in str(err.value)
    if key:
        assert f"`{key}`" in str(err.value)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        read_scene(str(tmp_path / "nope.toml"))
    with pytest.raises(SceneError, match="no such preset") as err:
        read_scene("fig9.9")
    assert "fig6.3" in str(err.value)  # the message lists the presets
    with pytest.raises(ValueError):  # SceneError is a ValueError
        jaxrod.load_scene("fig9.9")


def test_missing_tables(tmp_path):
    with pytest.raises(SceneError) as err:
        read_scene(
            str(write(tmp_path, "[rod]\nlength = 1.0\nradius = 1.0\nyoungs_modulus = 1.0\n"))
        )
    assert err.value.key == "drive"


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads_and_runs(name):
    """Every preset builds and runs in its own scheme (tiny size: compiling dominates) and its
    validity report is produced. The documented validity claims are checked at the presets' own
    resolution, in both schemes, by `test_documented_validity` (slow) and the figures notebook."""
    scene = load_scene(name, points=4, frames=2)
    scheme = jaxrod.as_scheme(scene.settings.scheme).with_quadrature(panels=1)
    res = jaxrod.simulate(scene, scheme, throw=False, outputs=("tip",))
    assert res.tip.shape == (2, 2)
    assert "validity:" in res.validity.report()
    assert res.scheme == read_scene(name).solve["scheme"]


def _documented_validity(name, scheme):
    """The preset's notes say `Validity (SCHEME): valid | model-invalid | invalid`."""
    for line in read_scene(name).data["scene"]["notes"].splitlines():
        if line.lower().startswith(f"validity ({scheme}):"):
            return line.split(":", 1)[1].split()[0].strip(".,;")
    raise AssertionError(f"{name}: notes lack a 'Validity ({scheme}): ...' line")


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_documents_validity_in_both_schemes(name):
    for scheme in ("prefix", "continuous"):
        assert _documented_validity(name, scheme) in ("valid", "model-invalid", "invalid")


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["prefix", "continuous"])
@pytest.mark.parametrize("name", PRESETS)
def test_documented_validity(name, scheme):
    res = jaxrod.simulate(load_scene(name), scheme=scheme, throw=False, outputs=("tip", "theta"))
    v = res.validity
    got = "valid" if bool(v.model_ok) else "model-invalid" if bool(v.ok) else "invalid"
    assert got == _documented_validity(name, scheme), v.report()


def test_profiles_are_jax_functions_of_s(tmp_path):
    scene = load_scene("fig5.5b")
    s = jnp.linspace(0.0, 1.5, 5)
    rho = np.asarray(scene.rod.density(s))
    expected = 0.7 * (np.sin(9 * np.asarray(s) + np.pi) + 1) * np.exp(-2.7 * np.asarray(s)) + 0.1
    np.testing.assert_allclose(rho, expected, rtol=1e-13)
