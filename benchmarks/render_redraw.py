"""The GIF renderer as it was before blitting (commit 401afff), frozen: every frame removes and
re-creates its artists and redraws the whole figure; imageio/Pillow quantise each frame on its own.

`render_gif.py` times it against `jaxrod.render.render_animation`, and `tests/test_render.py` checks
that the new renderer draws the same pictures. It uses only `jaxrod.render`'s drawing primitives,
which both renderers share.
"""

from __future__ import annotations

import numpy as np

from jaxrod.metrics import cumulative_path_length
from jaxrod.render import draw_rod
from jaxrod.render._draw import (
    GHOST_COLOUR,
    RodStyle,
    display_half_width,
    figure_rgb,
    new_figure,
    view_limits,
)


class RedrawPainter:
    """Draws frames of one `jaxrod.render.Frames` on one figure, redrawing everything per frame."""

    def __init__(self, frames, *, size=(6.0, 6.0), dpi=80, width_fraction=0.045, tip_trace=True):
        self.f = frames
        self.fig, self.ax = new_figure(size, dpi)
        f = frames
        xlim, ylim = view_limits([f.r, f.compare_r])
        self.ax.set_xlim(*xlim)
        self.ax.set_ylim(*ylim)
        L = f.length
        top = max(
            np.nanmax(np.abs(f.radius)) if f.radius is not None else 0.0,
            np.nanmax(np.abs(f.compare_radius)) if f.compare_radius is not None else 0.0,
        )
        scale_ref = np.array([top]) if top > 0 else np.array([1.0])
        self.half = self._width(f.radius, scale_ref, L, width_fraction)
        self.compare_half = self._width(f.compare_radius, scale_ref, L, width_fraction)
        self.norm = None
        if f.density is not None:
            import matplotlib.cm as cm
            from matplotlib.colors import Normalize

            lo, hi = float(np.min(f.density)), float(np.max(f.density))
            self.norm = Normalize(lo, hi if hi > lo else lo + 1e-12)
            mappable = cm.ScalarMappable(norm=self.norm, cmap="Reds")
            self.fig.colorbar(mappable, ax=self.ax, fraction=0.04, pad=0.02, label=r"$\rho(s)$")
        self.tip_trace = tip_trace
        self.distance = cumulative_path_length(f.tip) if tip_trace else None
        if f.title:
            self.ax.set_title(f.title, fontsize=9, color="#606060")
        self._artists = []

    @staticmethod
    def _width(radius, scale_ref, L, fraction):
        if radius is None:
            return None
        return display_half_width(np.concatenate([radius, scale_ref]), L, fraction)[:-1]

    def _half(self, half):
        return half if half is not None else 0.012 * self.f.length

    def draw(self, k: int, trace_from: int = 0):
        for a in self._artists:
            a.remove()
        self._artists = []
        f, ax = self.f, self.ax
        if f.compare_r is not None:
            self._artists += draw_rod(
                ax,
                f.compare_r[k],
                self._half(self.compare_half),
                style=RodStyle(
                    colour=GHOST_COLOUR,
                    alpha=0.25,
                    line_colour=GHOST_COLOUR,
                    line_width=0.8,
                    zorder=1.0,
                ),
            )
        self._artists += draw_rod(
            ax, f.r[k], self._half(self.half), density=f.density, norm=self.norm
        )
        for s_mark in f.marks:
            x = np.interp(s_mark, f.s, f.r[k, :, 0])
            y = np.interp(s_mark, f.s, f.r[k, :, 1])
            self._artists += ax.plot([x], [y], "o", color="#d62728", ms=5, zorder=5)
        if self.tip_trace:
            tip = f.tip[trace_from : k + 1]
            self._artists += ax.plot(
                tip[:, 0], tip[:, 1], color="#d97706", lw=0.9, alpha=0.9, zorder=3
            )
            dist = self.distance[k] - self.distance[trace_from]
            self._artists.append(
                ax.text(
                    0.98,
                    0.03,
                    f"tip travelled {dist:.3f}",
                    transform=ax.transAxes,
                    ha="right",
                    va="bottom",
                    fontsize=9,
                    color="#b45309",
                )
            )
        self._artists.append(
            ax.text(
                0.03,
                0.95,
                f"t = {f.t[k]:.2f}",
                transform=ax.transAxes,
                ha="left",
                va="top",
                fontsize=14,
                color="#9a9a9a",
                family="serif",
            )
        )
        return figure_rgb(self.fig)


def write_gif(path, frames, *, fps=13.0, dpi=80):
    """The old GIF path: redraw every frame, imageio/Pillow quantise each frame on its own."""
    import imageio.v2 as imageio

    painter = RedrawPainter(frames, dpi=dpi)
    writer = imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    try:
        for k in range(frames.t.shape[0]):
            writer.append_data(painter.draw(k))
    finally:
        writer.close()
    return path
