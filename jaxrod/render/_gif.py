r"""Animated GIFs with one palette for every frame, quantised by a table lookup.

A GIF frame has at most 256 colours. Quantising each frame on its own (a median cut per frame, what
imageio/Pillow do) costs more than drawing it. Here the palette is made once, from a few sample
frames: their most frequent colours exactly (the background, the grid, the rod's fill: almost every
pixel), and a median cut of the remaining pixels (anti-aliased edges, colour gradients). Every frame
is then mapped through a table indexed by the 24-bit colour: exact for the palette's colours, the
nearest palette colour of its $8^3$ cell for any other. Pixels of a palette colour (more than
99 % of them for the seed scene) come back unchanged.
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["GifPalette", "write_gif"]

SAMPLE_FRAMES = 8
COLOURS = 256
EXACT_COLOURS = 160  # the rest: a median cut of the remaining pixels
_MEDIAN_CUT_PIXELS = 20_000


def _stride(image) -> int:
    width = np.shape(image)[1] if np.ndim(image) >= 3 else 1
    return next((k for k in (3, 5, 7, 11, 13) if width % k), 1)


_CELL_BITS = 5  # the nearest-colour table for non-palette colours: 32^3 cells


def _pack(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 -> the 24-bit colour R | G << 8 | B << 16 (an RGBA buffer read as uint32)."""
    rgb = rgb.astype(np.uint32)
    return rgb[..., 0] | (rgb[..., 1] << 8) | (rgb[..., 2] << 16)


class GifPalette:
    """A palette of up to 256 colours and the lookup table that maps 24-bit colours onto it.

    Args:
        samples: a few (H, W, 3) uint8 images whose colours the palette must hold.

    Example:
        >>> img = np.zeros((4, 4, 3), np.uint8); img[1:3, 1:3] = (200, 30, 10)
        >>> pal = GifPalette([img])
        >>> bool((pal.colours[pal.index(img)] == img).all())
        True
    """

    def __init__(self, samples):
        # every k-th pixel, k coprime to the width (so that every column is sampled, on every
        # k-th row): the frequent colours are found all the same, at 1/k of the sorting
        packed = np.concatenate([self.pack(a).ravel()[:: _stride(a)] for a in samples])
        values, inverse, counts = np.unique(packed, return_inverse=True, return_counts=True)
        if values.size <= COLOURS:
            chosen = values
        else:
            rank = np.empty(values.size, np.int64)
            rank[np.argsort(-counts, kind="stable")] = np.arange(values.size)
            chosen = values[rank < EXACT_COLOURS]
            rest = packed[rank[inverse.ravel()] >= EXACT_COLOURS]
            rest = rest[:: max(1, rest.size // _MEDIAN_CUT_PIXELS)]
            chosen = np.concatenate([chosen, self._median_cut(rest, COLOURS - chosen.size)])
        self.colours = np.stack([chosen & 255, (chosen >> 8) & 255, chosen >> 16], -1).astype(
            np.uint8
        )  # (n <= 256, 3)
        self.table = self._table(self.colours)

    @staticmethod
    def pack(image: np.ndarray) -> np.ndarray:
        """The 24-bit colours R | G << 8 | B << 16 of an (..., 3) RGB or (..., 4) RGBA uint8
        image (an RGBA buffer read as little-endian uint32, without its alpha)."""
        image = np.asarray(image)
        if image.shape[-1] == 4 and image.flags.c_contiguous and np.little_endian:
            return image.view(np.uint32)[..., 0] & 0xFFFFFF
        return _pack(image[..., :3])

    @staticmethod
    def _median_cut(packed: np.ndarray, n: int) -> np.ndarray:
        from PIL import Image

        rgb = np.stack([packed & 255, (packed >> 8) & 255, packed >> 16], -1).astype(np.uint8)
        cut = Image.fromarray(rgb.reshape(1, -1, 3)).quantize(n, method=Image.Quantize.MEDIANCUT)
        return _pack(np.asarray(cut.getpalette()[: 3 * n], np.uint8).reshape(-1, 3))

    @staticmethod
    def _table(colours: np.ndarray) -> np.ndarray:
        n = 1 << _CELL_BITS
        step = 256 // n
        centre = np.arange(n, dtype=np.float32) * step + step / 2
        pal = colours.astype(np.float32)
        # squared distance of every cell centre (B, G, R order, as packed) to every palette colour,
        # by broadcasting (a BLAS product with an inner dimension of 3 is slower than this)
        d = (centre[:, None] - pal[None, :, 2])[:, None, None, :] ** 2
        d = d + ((centre[:, None] - pal[None, :, 1]) ** 2)[None, :, None, :]
        d = d + ((centre[:, None] - pal[None, :, 0]) ** 2)[None, None, :, :]
        nearest = d.argmin(-1).astype(np.uint8)  # (n, n, n): cell -> palette index
        table = nearest.repeat(step, 0).repeat(step, 1).repeat(step, 2).ravel()
        table[_pack(colours)] = np.arange(len(colours), dtype=np.uint8)
        return table

    def index(self, image: np.ndarray) -> np.ndarray:
        """(H, W) uint8 palette indices of an (H, W, 3) RGB or (H, W, 4) RGBA uint8 image."""
        return self.table[self.pack(image)]


def write_gif(frames, palette: GifPalette, fps: float) -> bytes:
    """The GIF (bytes) of a sequence of (H, W) uint8 index frames of `palette`, looping, at `fps`
    frames per second: one global colour table, each frame after the first cropped to the box
    that changed (Pillow's delta frames). No transparency, so readers such as
    `imageio.v3.imread(path, index=None)` get (T, H, W, 3) RGB as before."""
    from PIL import Image

    images = []
    for indices in frames:
        indices = np.ascontiguousarray(indices, dtype=np.uint8)
        images.append(Image.frombytes("P", (indices.shape[1], indices.shape[0]), indices.tobytes()))
    if not images:
        raise ValueError("`frames` is empty: a GIF needs at least one frame.")
    flat = np.zeros((256, 3), np.uint8)
    flat[: len(palette.colours)] = palette.colours
    for im in images:
        im.putpalette(flat.ravel().tobytes())
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=1000.0 / fps,
        loop=0,
        palette=flat.ravel().tobytes(),
        optimize=False,
    )
    return buf.getvalue()
