r"""Animations (GIF, MP4) and static pictures of simulated rods.

Every function takes plain arrays (those of a `jaxrod.Result`), so it can draw anything with the
same shapes: `t` (T,), `s` (N,), `r` (T, N, 2).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..io._files import atomic_output
from ..metrics import cumulative_path_length
from ._draw import (
    GHOST_COLOUR,
    RodStyle,
    display_half_width,
    draw_rod,
    new_figure,
    update_rod,
    view_limits,
)

__all__ = ["Frames", "render_animation", "render_snapshots", "FORMATS"]

FORMATS = ("gif", "mp4")


@dataclasses.dataclass
class Frames:
    r"""What to draw, as arrays.

    Attributes:
        t: (T,) times.
        s: (N,) arc-length points.
        r: (T, N, 2) centre-lines.
        radius: (N,) $R(s)$ at `s` (drawn as the tube's width, rescaled); None: a uniform tube.
        density: (N,) $\rho(s)$ at `s`: colours the tube (Figure 5.5); None: plain colour.
        compare_r: (T, N, 2) a comparison rod drawn ghosted behind (Figures 5.3-5.5).
        compare_radius: (N,) its radius.
        marks: arc lengths at which to put a red dot on the rod (Figure 5.4's equal-density point).
        title: text at the top.
        length: L (default `s[-1]`).
    """

    t: np.ndarray
    s: np.ndarray
    r: np.ndarray
    radius: np.ndarray | None = None
    density: np.ndarray | None = None
    compare_r: np.ndarray | None = None
    compare_radius: np.ndarray | None = None
    marks: Sequence[float] = ()
    title: str | None = None
    length: float | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.s = np.asarray(self.s, dtype=float)
        self.r = np.asarray(self.r, dtype=float)
        T, N = self.t.shape[0], self.s.shape[0]
        if self.r.shape != (T, N, 2):
            raise ValueError(f"`r` must have shape (T, N, 2) = ({T}, {N}, 2), got {self.r.shape}.")
        for name in ("radius", "density", "compare_radius"):
            value = getattr(self, name)
            if value is not None:
                value = np.broadcast_to(np.asarray(value, dtype=float), (N,))
                setattr(self, name, value)
        if self.compare_r is not None:
            self.compare_r = np.asarray(self.compare_r, dtype=float)
            if self.compare_r.shape != self.r.shape:
                raise ValueError(
                    f"`compare_r` must have the shape of `r` {self.r.shape}, got "
                    f"{self.compare_r.shape}."
                )
        if self.length is None:
            self.length = float(self.s[-1] - self.s[0]) or 1.0

    @property
    def tip(self):
        return self.r[:, -1, :]


class _Painter:
    """Draws frames of one `Frames` on one reused figure.

    The static part (axes, grid, ticks, title, colour bar) is drawn once and kept as a background;
    each frame restores it and draws only the moving artists, which are created once and updated
    in place (matplotlib's blitting). The pictures are those of drawing every frame from scratch
    (`benchmarks/render_gif.py` measures both, `tests/test_render.py` compares their pixels).
    """

    def __init__(
        self,
        frames: Frames,
        *,
        size=(6.0, 6.0),
        dpi=80,
        width_fraction=0.045,
        tip_trace=True,
        time_label=True,
    ):
        self.f = frames
        self.fig, self.ax = new_figure(size, dpi)
        f, ax = frames, self.ax
        xlim, ylim = view_limits([f.r, f.compare_r])
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        L = f.length
        top = max(
            np.nanmax(np.abs(f.radius)) if f.radius is not None else 0.0,
            np.nanmax(np.abs(f.compare_radius)) if f.compare_radius is not None else 0.0,
        )
        # both rods share one display scale, so their widths compare
        scale_ref = np.array([top]) if top > 0 else np.array([1.0])
        self.half = self._width(f.radius, scale_ref, L, width_fraction)
        self.compare_half = self._width(f.compare_radius, scale_ref, L, width_fraction)
        self.norm = None
        if f.density is not None:
            from matplotlib.colors import Normalize

            lo, hi = float(np.min(f.density)), float(np.max(f.density))
            self.norm = Normalize(lo, hi if hi > lo else lo + 1e-12)
            import matplotlib.cm as cm

            mappable = cm.ScalarMappable(norm=self.norm, cmap="Reds")
            self.fig.colorbar(mappable, ax=ax, fraction=0.04, pad=0.02, label=r"$\rho(s)$")
        self.tip_trace = tip_trace
        self.time_label = time_label
        self.distance = cumulative_path_length(f.tip) if tip_trace else None
        if f.title:
            ax.set_title(f.title, fontsize=9, color="#606060")
        # the moving artists, in the order (and z-order) a full redraw draws them
        self._compare = self._rod = self._marks = self._trace = None
        self._distance_text = self._time_text = None
        animated = []
        if f.compare_r is not None:
            self._compare = draw_rod(
                ax,
                f.compare_r[0],
                self._half(self.compare_half),
                style=RodStyle(
                    colour=GHOST_COLOUR,
                    alpha=0.25,
                    line_colour=GHOST_COLOUR,
                    line_width=0.8,
                    zorder=1.0,
                ),
            )
            animated += self._compare
        self._rod = draw_rod(ax, f.r[0], self._half(self.half), density=f.density, norm=self.norm)
        animated += self._rod
        if len(f.marks):
            (self._marks,) = ax.plot([], [], "o", color="#d62728", ms=5, zorder=5)
            animated.append(self._marks)
        if tip_trace:
            (self._trace,) = ax.plot([], [], color="#d97706", lw=0.9, alpha=0.9, zorder=3)
            self._distance_text = ax.text(
                0.98,
                0.03,
                "",
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=9,
                color="#b45309",
            )
            animated += [self._trace, self._distance_text]
        if time_label:
            self._time_text = ax.text(
                0.03,
                0.95,
                "",
                transform=ax.transAxes,
                ha="left",
                va="top",
                fontsize=14,
                color="#9a9a9a",
                family="serif",
            )
            animated.append(self._time_text)
        for a in animated:
            a.set_animated(True)
        # matplotlib's own drawing order: by z-order, ties in the order the artists were added
        order = {id(a): i for i, a in enumerate(ax.get_children())}
        self._animated = sorted(animated, key=lambda a: (a.get_zorder(), order[id(a)]))
        self.fig.canvas.draw()  # everything but the animated artists
        self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    @staticmethod
    def _width(radius, scale_ref, L, fraction):
        if radius is None:
            return None
        return display_half_width(np.concatenate([radius, scale_ref]), L, fraction)[:-1]

    def _half(self, half):
        return half if half is not None else 0.012 * self.f.length

    def draw(self, k: int, trace_from: int = 0) -> np.ndarray:
        """Frame `k` as an (H, W, 3) uint8 array (the tip trace from frame `trace_from`)."""
        return self.draw_rgba(k, trace_from)[..., :3].copy()

    def draw_rgba(self, k: int, trace_from: int = 0) -> np.ndarray:
        """Frame `k` as the canvas's own (H, W, 4) RGBA buffer: no copy, valid until the next
        draw."""
        f, ax = self.f, self.ax
        if self._compare is not None:
            update_rod(self._compare, f.compare_r[k], self._half(self.compare_half))
        update_rod(self._rod, f.r[k], self._half(self.half))
        if self._marks is not None:
            x = [np.interp(m, f.s, f.r[k, :, 0]) for m in f.marks]
            y = [np.interp(m, f.s, f.r[k, :, 1]) for m in f.marks]
            self._marks.set_data(x, y)
        if self.tip_trace:
            tip = f.tip[trace_from : k + 1]
            self._trace.set_data(tip[:, 0], tip[:, 1])
            dist = self.distance[k] - self.distance[trace_from]
            self._distance_text.set_text(f"tip travelled {dist:.3f}")
        if self.time_label:
            self._time_text.set_text(f"t = {f.t[k]:.2f}")
        canvas = self.fig.canvas
        canvas.restore_region(self._background)
        for a in self._animated:
            ax.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())


def render_animation(
    path,
    frames: Frames,
    *,
    fps: float = 13.0,
    stride: int = 1,
    progress=True,
    size=(6.0, 6.0),
    dpi: int = 80,
    width_fraction: float = 0.045,
    tip_trace: bool = True,
    fmt: str | None = None,
) -> Path:
    """Write an animation of `frames` to `path` (GIF or MP4, from the suffix or `fmt`).

    One image per frame (every `stride`-th), at `fps` frames per second (the appendix uses 13),
    with a progress bar on stderr unless `progress=False`.

    Args:
        path: output file.
        frames: the arrays to draw (`Frames`).
        fps: frames per second.
        stride: draw every `stride`-th frame.
        progress: show a tqdm progress bar.
        size, dpi: figure size in inches and resolution.
        width_fraction: the widest point of the tube as a fraction of L (display scale of R).
        tip_trace: draw the tip's path so far and the distance it has travelled.
        fmt: `"gif"` or `"mp4"` (default: from the suffix).

    Returns:
        The path written (atomically: a temporary file in the same folder, renamed when complete).
    """
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise ValueError(f"`fmt` must be one of {FORMATS} (from the file suffix), got {fmt!r}.")
    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"`stride` must be an integer >= 1, got {stride!r}.")
    if not fps > 0:
        raise ValueError(f"`fps` must be positive, got {fps!r}.")
    painter = _Painter(
        frames, size=size, dpi=dpi, width_fraction=width_fraction, tip_trace=tip_trace
    )
    indices = range(0, frames.t.shape[0], stride)
    with warnings.catch_warnings():
        # imageio-ffmpeg starts ffmpeg with subprocess (fork + exec); JAX's warning about os.fork
        # in a multithreaded process concerns children that keep running Python, not this one
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        with atomic_output(path) as tmp:  # a half-rendered movie never replaces `path`
            _write(tmp, fmt, painter, indices, fps, progress, path.name)
    return path


def _write(path, fmt, painter, indices, fps, progress, name):
    from tqdm.auto import tqdm

    bar = tqdm(indices, desc=f"rendering {name}", unit="frame", disable=not progress, leave=False)
    if fmt == "gif":
        return _write_gif(path, painter, bar, indices, fps)
    import imageio.v2 as imageio

    writer = imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        ffmpeg_log_level="error",
        pixelformat="yuv420p",
    )
    try:
        for k in bar:
            image = painter.draw(k)
            # yuv420p needs even sizes
            writer.append_data(image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2])
    finally:
        writer.close()
        bar.close()
    return path


def _write_gif(path, painter, bar, indices, fps):
    from ..io import atomic_write_bytes
    from ._gif import SAMPLE_FRAMES, GifPalette, write_gif

    picks = np.unique(np.linspace(0, len(indices) - 1, SAMPLE_FRAMES).round().astype(int))
    palette = GifPalette(painter.draw_rgba(indices[int(i)]) for i in picks)
    try:
        frames = [palette.index(painter.draw_rgba(k)) for k in bar]
    finally:
        bar.close()
    atomic_write_bytes(path, write_gif(frames, palette, fps))
    return path


def render_snapshots(
    path,
    frames: Frames,
    indices: Sequence[int] | None = None,
    *,
    count: int = 8,
    size=(6.0, 6.0),
    dpi: int = 120,
    width_fraction: float = 0.045,
    cmap: str = "viridis",
    tip_trace: bool = True,
) -> Path:
    """A static picture: several frames overlaid, coloured by time, as a PNG (for READMEs).

    Args:
        path: output `.png`.
        frames: the arrays to draw.
        indices: which frames (default: `count` evenly spaced over all frames).
        count: number of snapshots when `indices` is None.
        size, dpi: figure size and resolution.
        width_fraction: the widest point of the tube as a fraction of L.
        cmap: colour map for time.
        tip_trace: draw the whole tip path.

    Returns:
        The path written.
    """
    import matplotlib

    f = frames
    T = f.t.shape[0]
    if indices is None:
        indices = np.unique(np.linspace(0, T - 1, min(count, T)).round().astype(int))
    indices = [int(i) for i in indices]
    fig, ax = new_figure(size, dpi)
    xlim, ylim = view_limits(
        [
            f.r[indices],
            None if f.compare_r is None else f.compare_r[indices],
            f.tip if tip_trace else None,
        ]
    )
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    L = f.length
    half = (
        display_half_width(f.radius, L, width_fraction)
        if f.radius is not None
        else np.full(f.s.shape, 0.012 * L)
    )
    colours = matplotlib.colormaps[cmap](np.linspace(0.0, 0.9, len(indices)))
    if tip_trace:
        ax.plot(f.tip[:, 0], f.tip[:, 1], color="#d97706", lw=0.8, alpha=0.8, zorder=0.5)
    for j, k in enumerate(indices):
        if f.compare_r is not None:
            draw_rod(
                ax,
                f.compare_r[k],
                half,
                style=RodStyle(colour=GHOST_COLOUR, alpha=0.15, line_colour=None, zorder=1.0),
            )
        c = matplotlib.colors.to_hex(colours[j])
        draw_rod(
            ax,
            f.r[k],
            half,
            style=RodStyle(
                colour=c, alpha=0.35, line_colour=c, line_width=0.9, zorder=2.0 + j * 0.01
            ),
        )
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    mappable = ScalarMappable(
        norm=Normalize(f.t[indices[0]], f.t[indices[-1]] or 1.0), cmap=ListedColormap(colours)
    )
    fig.colorbar(mappable, ax=ax, fraction=0.04, pad=0.02, label="t")
    if f.title:
        ax.set_title(f.title, fontsize=9, color="#606060")
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, facecolor="white")
    return path
