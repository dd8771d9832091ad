"""The animation renderer (artists reused, static background blitted, one GIF palette) draws the
pictures of the renderer it replaced (`benchmarks/render_redraw.py`: every frame redrawn from
scratch, each frame quantised on its own)."""

from __future__ import annotations

import pathlib
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from jaxrod.render import Frames, render_animation

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
try:
    import render_redraw  # noqa: E402
finally:
    sys.path.pop(0)


def _all_features(T=9, N=60):
    """A bending rod with every moving artist: density colour, comparison ghost, a mark, trace."""
    t = np.linspace(0.0, 1.0, T)
    s = np.linspace(0.0, 2.0, N)
    theta = 0.8 * np.sin(2 * np.pi * t)[:, None] * (s / 2.0) ** 2
    ds = np.diff(s)[None, :, None]
    steps = np.stack([np.cos(theta), np.sin(theta)], -1)
    r = np.concatenate(
        [np.zeros((T, 1, 2)), np.cumsum(0.5 * (steps[:, 1:] + steps[:, :-1]) * ds, 1)], 1
    )
    return Frames(
        t,
        s,
        r,
        radius=10 * np.exp(-s),
        density=np.linspace(1.0, 3.0, N),
        compare_r=r * np.array([1.0, 0.5]),
        compare_radius=np.full(N, 4.0),
        marks=[1.2],
        title="all features",
    )


@pytest.fixture(scope="module")
def appendix_frames():
    from jaxrod.pipeline import frames_for_render, run_scene

    return frames_for_render(run_scene("appendix", frames=12))


@pytest.mark.parametrize("which", ["appendix", "features"])
def test_gif_frames_are_the_redrawn_pictures(tmp_path, which, request):
    frames = request.getfixturevalue("appendix_frames") if which == "appendix" else _all_features()
    T = frames.t.shape[0]
    gif = render_animation(tmp_path / "new.gif", frames, progress=False)
    new = iio.imread(gif, index=None)
    assert new.shape[0] == T and new.shape[-1] == 3
    old = render_redraw.RedrawPainter(frames)
    for k in (0, T // 2, T - 1):
        want = old.draw(k).astype(int)
        got = new[k].astype(int)
        assert got.shape == want.shape
        err = np.abs(got - want).max(-1)
        # one palette for all frames: a palette colour comes back exactly (almost every pixel);
        # an anti-aliased blend outside the palette within a few levels of its nearest colour
        assert np.mean(err == 0) > 0.95, (k, np.mean(err == 0))
        assert np.mean(err <= 16) > 0.998, (k, np.mean(err <= 16))
        assert err.mean() < 0.5
        # the moving parts are where they were: the pixels that differ from the background agree
        drawn_old = np.abs(want - want[5, 5]).sum(-1) > 30
        drawn_new = np.abs(got - got[5, 5]).sum(-1) > 30
        assert np.mean(drawn_old != drawn_new) < 1e-3


def test_blitted_frames_equal_a_full_redraw():
    """Blitting must not leave stale pixels or draw in another order: the RGB frames before
    quantisation are the full redraw's, pixel for pixel, in any order of frames."""
    from jaxrod.render._animate import _Painter

    frames = _all_features()
    new, old = _Painter(frames), render_redraw.RedrawPainter(frames)
    for k in (3, 8, 0, 5):
        np.testing.assert_array_equal(new.draw(k), old.draw(k))


def test_gif_palette_keeps_frequent_colours_exactly():
    from jaxrod.render._gif import GifPalette

    rng = np.random.default_rng(0)
    img = np.full((60, 80, 3), 244, np.uint8)
    img[10:20, 10:70] = (12, 44, 107)
    img[30:50, 20:60] = rng.integers(0, 256, (20, 40, 3))  # 800 colours: more than a palette
    pal = GifPalette([img])
    back = pal.colours[pal.index(img)].astype(int)
    np.testing.assert_array_equal(back[:25], img[:25])  # frequent colours: exact
    noise = np.abs(back[30:50, 20:60] - img[30:50, 20:60])
    # 96 median-cut colours over a uniform cube are ~256/96^(1/3) = 56 levels apart: a mean
    # error of a quarter of that, plus the nearest-colour table's 8-level cells
    assert noise.mean() < 24
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], -1)
    np.testing.assert_array_equal(pal.index(rgba), pal.index(img))  # RGBA buffer read as uint32
