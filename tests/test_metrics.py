"""Metrics on arrays with hand-computable answers (no simulation needed)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrod import metrics as M

L = 2.0
S = np.linspace(0.0, L, 41)


def rod_from_theta(theta, s=S):
    """r(s) = int_0^s (cos, sin)(theta) by the trapezoid rule (exact for constant theta)."""
    theta = np.atleast_2d(theta)
    ds = np.diff(s)
    mid_c = 0.5 * (np.cos(theta[:, 1:]) + np.cos(theta[:, :-1]))
    mid_s = 0.5 * (np.sin(theta[:, 1:]) + np.sin(theta[:, :-1]))
    x = np.concatenate([np.zeros((theta.shape[0], 1)), np.cumsum(mid_c * ds, axis=1)], axis=1)
    y = np.concatenate([np.zeros((theta.shape[0], 1)), np.cumsum(mid_s * ds, axis=1)], axis=1)
    return np.stack([x, y], axis=-1)


def rigid_rotation(phi):
    theta = np.repeat(np.asarray(phi)[:, None], S.shape[0], axis=1)
    return theta, rod_from_theta(theta)


def test_straight_rod_at_rest():
    t = np.linspace(0, 1, 5)
    theta = np.zeros((5, S.shape[0]))
    r = rod_from_theta(theta)
    assert M.tip_distance(t, r[:, -1]) == 0.0
    assert M.max_curvature(np.zeros_like(theta), S, t).value == 0.0
    assert M.self_intersections(r) == []
    assert M.classify_motion(theta, S, t).kind == "waving"
    dev = M.max_deviation(r, r, S, t, L)
    assert dev.fraction == 0.0 and dev.distance == 0.0


def test_rigid_rotation_tip_path_is_the_chord_sum_and_converges_to_the_arc():
    # K steps of angle d: the polyline has length exactly 2 L K sin(d/2); the arc is L * Phi.
    Phi = 1.3 * np.pi
    for K in (10, 100, 1000):
        phi = np.linspace(0.0, Phi, K + 1)
        _, r = rigid_rotation(phi)
        got = M.tip_distance(phi, r[:, -1])
        assert got == pytest.approx(2 * L * K * np.sin(Phi / (2 * K)), rel=1e-12)
        # chord-vs-arc error L Phi^3 / (24 K^2) to leading order
        assert L * Phi - got == pytest.approx(L * Phi**3 / (24 * K**2), rel=3 / K**2 + 1e-6)


def test_tip_distance_until_counts_frames_up_to_that_time():
    t = np.linspace(0.0, 5.0, 368)
    phi = 0.2 * t  # tip speed 0.2 L
    _, r = rigid_rotation(phi)
    last = t[t <= 1.5][-1]  # 1.4986..., the frame the appendix labels "t = 1.50"
    expected = 2 * L * np.sum(np.sin(np.diff(phi[t <= 1.5]) / 2))
    assert M.tip_distance(t, r[:, -1], until=1.5) == pytest.approx(expected, rel=1e-13)
    assert expected == pytest.approx(0.2 * L * last, rel=1e-6)
    assert M.tip_distance(t, r[:, -1], until=0.0) == 0.0


def test_path_length_is_differentiable_at_rest():
    pts = jnp.zeros((4, 2))
    g = jax.grad(lambda p: M.path_length(p))(pts)
    assert bool(jnp.all(jnp.isfinite(g)))
    assert float(M.path_length(jnp.array([[0.0, 0.0], [3.0, 4.0]]))) == 5.0


def test_max_deviation_of_two_rigidly_rotated_rods():
    t = np.linspace(0.0, 1.0, 11)
    _, r1 = rigid_rotation(0.0 * t)
    _, r2 = rigid_rotation(0.5 * t)  # angle difference grows to 0.5 at t = 1
    dev = M.max_deviation(r2, r1, S, t, L)
    # the tip is furthest: chord 2 L sin(0.25)
    assert dev.distance == pytest.approx(2 * L * np.sin(0.25), rel=1e-12)
    assert dev.fraction == pytest.approx(2 * np.sin(0.25), rel=1e-12)
    assert (dev.point, dev.s, dev.frame, dev.t) == (S.shape[0] - 1, L, 10, 1.0)


def test_max_deviation_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="same shape"):
        M.max_deviation(np.zeros((2, 3, 2)), np.zeros((2, 4, 2)), S[:3], [0, 1], L)


def test_max_curvature_location():
    t = np.linspace(0.0, 2.0, 5)
    a = 0.7
    kappa = 2 * a * np.outer(t, S) * np.cos(np.outer(t, S))  # d/ds of a s^2 t ... any field works
    kappa[3, 7] = -50.0
    k = M.max_curvature(kappa, S, t)
    assert (k.value, k.frame, k.point, k.s, k.t) == (50.0, 3, 7, S[7], t[3])


def test_self_intersection_of_a_hand_drawn_loop():
    loop = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, -1]], float)
    assert M.segments_cross(loop) == (0, 3)
    simple = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 0.5]], float)
    assert M.segments_cross(simple) is None
    assert M.self_intersections(np.stack([simple, loop, simple])) == [1]


def test_self_intersection_of_curls():
    # theta = c s: a circle arc of total turning c L < 2 pi does not close on itself
    s = np.linspace(0.0, L, 401)
    arc = (1.9 * np.pi / L) * s
    assert M.self_intersections(rod_from_theta(arc[None], s)) == []
    # an alpha loop: straight, a loop of 2 pi + 1 rad, straight again -> crosses the first leg
    theta = np.interp(s, [0, 0.6, 1.4, L], [0, 0, 2 * np.pi + 1.0, 2 * np.pi + 1.0])
    r = rod_from_theta(theta[None], s)
    assert M.self_intersections(r) == [0]
    assert M.self_intersections(r, theta[None]) == [0]


def test_theta_shortcut_agrees_with_the_full_test():
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, L, 201)
    coeffs = rng.normal(scale=3.0, size=(30, 3))
    theta = coeffs[:, :1] * s + coeffs[:, 1:2] * s**2 + coeffs[:, 2:3] * np.sin(5 * s)
    r = rod_from_theta(theta, s)
    assert M.self_intersections(r, theta) == M.self_intersections(r)
    assert len(M.self_intersections(r)) > 0  # the sample includes crossing frames


def test_classify_motion_threshold_is_pi():
    s = np.linspace(0.0, 1.0, 11)
    t = np.array([0.0, 1.0])
    below = M.classify_motion(np.outer([0.5, 0.99 * np.pi], s), s, t)
    above = M.classify_motion(np.outer([0.5, 1.01 * np.pi], s), s, t)
    assert below.kind == "waving" and above.kind == "whipping"
    assert above.max_turning == pytest.approx(1.01 * np.pi) and above.frame == 1
    # uniform bending: the distal half holds half of it; bending concentrated near the tip: ~all
    assert below.distal_share == pytest.approx(0.5)
    tip_heavy = M.classify_motion(np.outer([1.0, 2.0], s**8), s, t)
    assert tip_heavy.distal_share > 0.99
