r"""Drawing one rod: a tube whose width follows $R(s)$, its centre-line, optional density colour.

Uses matplotlib's object API (`Figure` + Agg canvas), never `pyplot`, so rendering neither needs a
display nor changes global matplotlib state.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.patches import Polygon

ROD_COLOUR = "#0c2c6b"  # the appendix's plot colour
LINE_COLOUR = "#4e596e"
GHOST_COLOUR = "#9aa3b5"
BACKGROUND = "#f4f4f4"


def tube_outline(r, half_width):
    r"""Left and right edges of a tube of half-width `half_width` (N,) around the polyline `r`.

    The edges are offset along the unit normal of the centre-line (the tangent from central
    differences, one-sided at the ends), so the tube follows the rod however it bends.
    """
    r = np.asarray(r, dtype=float)
    w = np.broadcast_to(np.asarray(half_width, dtype=float), r.shape[:1])
    tangent = np.gradient(r, axis=0) if r.shape[0] > 1 else np.array([[1.0, 0.0]])
    norm = np.linalg.norm(tangent, axis=-1, keepdims=True)
    tangent = np.where(norm > 0, tangent / np.where(norm > 0, norm, 1.0), np.array([1.0, 0.0]))
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=-1)
    return r + w[:, None] * normal, r - w[:, None] * normal


@dataclasses.dataclass
class RodStyle:
    """How a rod is drawn.

    Attributes:
        colour: tube fill colour (ignored where `density` colours the tube).
        alpha: tube opacity.
        line_colour: centre-line colour (None: no centre-line).
        line_width: centre-line width in points.
        zorder: drawing order.
    """

    colour: str = ROD_COLOUR
    alpha: float = 0.35
    line_colour: str | None = LINE_COLOUR
    line_width: float = 1.0
    zorder: float = 2.0


def draw_rod(
    ax, r, half_width, *, style: RodStyle | None = None, density=None, norm=None, cmap="Reds"
):
    """Draw one rod on `ax`: the tube (a polygon, or coloured quads when `density` is given) and
    its centre-line. Returns the artists (for a colour bar, pass `norm` and use the returned
    collection)."""
    style = style or RodStyle()
    r = np.asarray(r, dtype=float)
    left, right = tube_outline(r, half_width)
    artists = []
    if density is None:
        poly = Polygon(
            np.concatenate([left, right[::-1]]),
            closed=True,
            facecolor=style.colour,
            edgecolor="none",
            alpha=style.alpha,
            zorder=style.zorder,
        )
        ax.add_patch(poly)
        artists.append(poly)
    else:
        density = np.asarray(density, dtype=float)
        quads = np.stack([left[:-1], left[1:], right[1:], right[:-1]], axis=1)
        seg = 0.5 * (density[1:] + density[:-1])
        coll = PolyCollection(
            quads,
            array=seg,
            cmap=cmap,
            norm=norm,
            edgecolors="face",
            linewidths=0.3,
            alpha=max(style.alpha, 0.75),
            zorder=style.zorder,
        )
        ax.add_collection(coll)
        artists.append(coll)
    if style.line_colour is not None:
        (line,) = ax.plot(
            r[:, 0],
            r[:, 1],
            color=style.line_colour,
            lw=style.line_width,
            zorder=style.zorder + 0.1,
            solid_capstyle="round",
        )
        artists.append(line)
    return artists


def update_rod(artists, r, half_width) -> None:
    """Move the artists `draw_rod` returned to the centre-line `r` (same number of points), in
    place: the tube's polygon or quads and the centre-line (for animations that reuse artists)."""
    r = np.asarray(r, dtype=float)
    left, right = tube_outline(r, half_width)
    tube = artists[0]
    if isinstance(tube, PolyCollection):
        tube.set_verts(np.stack([left[:-1], left[1:], right[1:], right[:-1]], axis=1))
    else:
        tube.set_xy(np.concatenate([left, right[::-1]]))
    for line in artists[1:]:
        line.set_data(r[:, 0], r[:, 1])


def display_half_width(radius, length: float, fraction: float = 0.045):
    r"""Scale $R(s)$ for display: the widest point gets half-width `fraction * L`.

    The seed's radii (e.g. $R = 10e^{-s}$ on a rod of length 2) are not to scale with the rod, so
    the drawing keeps their shape and rescales their size.
    """
    radius = np.abs(np.asarray(radius, dtype=float))
    top = np.max(radius) if radius.size and np.isfinite(radius).all() else 0.0
    if top <= 0:
        return np.full_like(radius, fraction * length)
    return radius / top * fraction * length


def view_limits(arrays, margin: float = 0.08):
    """Equal-aspect axis limits covering every finite point of `arrays` (each (..., 2))."""
    pts = np.concatenate(
        [np.asarray(a, dtype=float).reshape(-1, 2) for a in arrays if a is not None]
    )
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return (-1.0, 1.0), (-1.0, 1.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = 0.5 * max(float(np.max(hi - lo)), 1e-9) * (1 + 2 * margin)
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


def new_figure(size=(6.0, 6.0), dpi=100):
    """A figure with an Agg canvas (no pyplot) and one styled axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    style_axes(ax)
    return fig, ax


def style_axes(ax):
    ax.set_facecolor(BACKGROUND)
    ax.grid(True, color="white", lw=1.0)
    ax.set_axisbelow(True)
    for spine in ax.spines.values():
        spine.set_color("#bfbfbf")
    ax.set_aspect("equal", adjustable="box")
    ax.tick_params(labelsize=7, colors="#808080")


def figure_rgb(fig) -> np.ndarray:
    """The rendered figure as an (H, W, 3) uint8 array."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
