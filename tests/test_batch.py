"""`jaxrod.simulate_batch`: a batch of scenes through one compiled, chunked, sharded program gives
what a loop of `jaxrod.simulate` gives.

Tolerances (as in test_vmap.py): the loop runs the batch's discretisation (its panels); the prefix
scheme (exact exponentials) then agrees to rounding, 1e-13 L (the batch also uses the squarings of
its most demanding member, more than a gentle member's own, which changes rounding only); the
continuous scheme's adaptive solver may step differently once rounding differs, 1e-11 L.
Sharding over devices changes nothing but placement: sharded equals single-device to 1e-12 L
(checked in a subprocess with four host devices).
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import jaxrod

L = 1.5
S = np.linspace(0.0, L, 21)
T = np.linspace(0.0, 2.0, 9)
TOL = {"continuous": 1e-11 * L, "prefix": 1e-13 * L}


def _scene(E, g0, rate=-0.4):
    rod = jaxrod.Rod(L, radius=jaxrod.Exponential(0.5, rate), density=1.2, youngs_modulus=E)
    mode = jaxrod.Mode(1.0, [g0, 0.02, -0.01, 0.005], [0.01, -0.02, 0.0, 0.01])
    return jaxrod.Scene(rod, jaxrod.Drive(1.3, [mode]), base=(0.1, -0.2), base_angle=0.3)


PARAMS = [(30.0, 0.02, -0.4), (50.0, -0.01, -0.2), (80.0, 0.03, -0.6), (40, 0, 0.1), (60, 0.05, 0)]


@pytest.mark.parametrize("name", ["continuous", "prefix"])
def test_batch_equals_a_loop(name):
    scenes = [_scene(*p) for p in PARAMS]
    # chunks of 2: three calls, the last padded (one compilation serves them all)
    batch = jaxrod.simulate_batch(scenes, name, s=S, t=T, chunk_size=2)
    assert len(batch) == 5 and batch.r.shape == (5, T.size, S.size, 2)
    panels = int(batch.quad_panels[0])
    scheme = jaxrod.as_scheme(name).with_quadrature(panels=panels)
    for i, scene in enumerate(scenes):
        want = jaxrod.simulate(scene, scheme, s=S, t=T, throw=False)
        got = batch.member(i)
        assert bool(want.validity.ok) and bool(got.validity.ok)
        for k in ("r", "theta", "kappa", "tip"):
            np.testing.assert_allclose(
                np.asarray(getattr(got, k)), np.asarray(getattr(want, k)), rtol=0, atol=TOL[name]
            )
    # the panels are the largest the automatic refinement chose for the probes (0, 2, 4)
    probes = [jaxrod.simulate(scenes[i], name, s=S, t=T).validity.quad_panels for i in (0, 2, 4)]
    assert panels == max(probes)
    assert not bool(np.any(np.asarray(batch.rerun)))
    # the members really differ (a broadcast would pass the comparisons above otherwise)
    assert float(np.max(np.abs(np.asarray(batch.r[0] - batch.r[1])))) > 1e-3


def test_member_unresolved_at_the_batch_panels_is_rerun_or_marked():
    """Member 1 turns too fast for the panels the probe (member 0) needs: re-run on the host with
    automatic refinement it equals a direct `simulate`; with refine="mark" it is invalid, saying
    why. Member 2 cannot be resolved at all and stays invalid either way."""
    scenes = [_scene(30.0, 0.02), _scene(30.0, 0.5), _scene(30.0, 10.0)]
    batch = jaxrod.simulate_batch(scenes, "prefix", s=S, t=T, probe=[0])
    want = jaxrod.simulate(scenes[1], "prefix", s=S, t=T, throw=False)
    assert want.validity.refinements >= 1 and bool(want.validity.ok)
    got = batch.member(1)
    assert bool(batch.rerun[1]) and not bool(batch.rerun[0])
    assert got.validity.quad_panels == want.validity.quad_panels > int(batch.quad_panels[0])
    np.testing.assert_array_equal(np.asarray(got.r), np.asarray(want.r))
    assert [bool(x) for x in batch.ok] == [True, True, False]
    assert any("quadrature unresolved" in p for p in batch.problems(2))

    marked = jaxrod.simulate_batch(scenes, "prefix", s=S, t=T, probe=[0], refine="mark")
    assert [bool(x) for x in marked.ok] == [True, False, False]
    assert not bool(np.any(np.asarray(marked.rerun)))
    assert any("quadrature unresolved" in p for p in marked.problems(1))


def test_default_points_follow_each_members_length():
    scenes = [
        jaxrod.Scene(
            jaxrod.Rod(length, 0.5, 1.2, 40.0),
            jaxrod.Drive(1.3, [jaxrod.Mode(1.0, [0.02, 0, 0, 0], [0, 0.02, 0, 0])]),
            settings=jaxrod.Settings(points=10, frames=4, t_end=1.0),
        )
        for length in (1.0, 2.0)
    ]
    batch = jaxrod.simulate_batch(scenes, "prefix", outputs=("tip",))
    assert batch.r is None and batch.tip.shape == (2, 4, 2)
    np.testing.assert_allclose(np.asarray(batch.s[1, -1]), 2.0)
    for i, sc in enumerate(scenes):
        want = jaxrod.simulate(
            sc, jaxrod.Prefix().with_quadrature(panels=int(batch.quad_panels[i])), outputs="tip"
        )
        np.testing.assert_allclose(np.asarray(batch.tip[i]), np.asarray(want.tip), atol=1e-13)


def test_scenes_of_different_structure_cannot_share_a_batch():
    a = _scene(30.0, 0.02)
    b = jaxrod.Scene(a.rod, jaxrod.Drive(1.3, [jaxrod.Mode(2.0, [0.02, 0, 0, 0], [0, 0, 0, 0])]))
    with pytest.raises(ValueError, match=r"drive\.modes\[0\]\.m"):
        jaxrod.stack_scenes([a, b])
    with pytest.raises(ValueError, match="chunk_size"):
        jaxrod.simulate_batch([a], chunk_size=0)
    with pytest.raises(ValueError, match="refine"):
        jaxrod.simulate_batch([a], refine="later")


SHARDED = textwrap.dedent(
    """
    import json, jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np, jaxrod
    from tests.test_batch import PARAMS, S, T, _scene
    assert len(jax.devices()) == 4, jax.devices()
    scenes = [_scene(*p) for p in PARAMS]
    out = {}
    for name in ("prefix",):
        one = jaxrod.simulate_batch(scenes, name, s=S, t=T, chunk_size=4,
                                    devices=jax.devices()[:1])
        four = jaxrod.simulate_batch(scenes, name, s=S, t=T, chunk_size=4)
        out[name] = {
            k: float(np.max(np.abs(np.asarray(getattr(one, k)) - np.asarray(getattr(four, k)))))
            for k in ("r", "theta", "kappa", "tip")
        }
        out[name]["ok"] = [bool(x) for x in four.ok]
    print("RESULT", json.dumps(out))
    """
)


def test_sharded_over_four_devices_equals_one_device():
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags.strip())
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run(
        [sys.executable, "-c", SHARDED],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    out = json.loads(line[len("RESULT ") :])
    for name, diffs in out.items():
        assert diffs.pop("ok") == [True] * 5
        for k, d in diffs.items():
            assert d <= 1e-12 * L, (name, k, d)


def test_refinement_chooses_the_rule_before_any_frame_is_evaluated(monkeypatch):
    """Automatic refinement judges each panel count by the quadrature estimate alone: the frames are
    evaluated once, at the chosen count, and the result is the one that count gives when fixed."""
    from jaxrod import _simulate

    scene = _scene(30.0, 0.5)  # turns too fast for the prefix scheme's initial 2 panels
    calls = []
    frames = _simulate._frames
    monkeypatch.setattr(_simulate, "_frames", lambda *a: calls.append(a[-2]) or frames(*a))
    res = jaxrod.simulate(scene, "prefix", s=S, t=T)
    v = res.validity
    assert v.refinements >= 1 and v.quad_panels == 2 * 2**v.refinements and bool(v.ok)
    assert len(calls) == 1 and calls[0][3] == v.quad_panels  # info: (name, kind, nodes, panels..)
    fixed = jaxrod.simulate(scene, jaxrod.Prefix(jaxrod.GaussPanels(12, v.quad_panels)), s=S, t=T)
    np.testing.assert_array_equal(np.asarray(res.r), np.asarray(fixed.r))
    assert float(fixed.validity.quad_error) == float(v.quad_error)
