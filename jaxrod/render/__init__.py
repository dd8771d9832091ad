"""Pictures of simulated rods (matplotlib, outside the numerical core): GIF/MP4 animations and a
static PNG of overlaid snapshots."""

from ._animate import FORMATS as FORMATS
from ._animate import Frames as Frames
from ._animate import render_animation as render_animation
from ._animate import render_snapshots as render_snapshots
from ._draw import draw_rod as draw_rod
from ._draw import tube_outline as tube_outline
from ._sweep import render_sweep_maps as render_sweep_maps
