"""Pictures of simulated rods (matplotlib, outside the numerical core): GIF/MP4 animations, a
static PNG of overlaid snapshots, and natural modes and resonance curves (`render_modes`)."""

from ._animate import FORMATS as FORMATS
from ._animate import Frames as Frames
from ._animate import render_animation as render_animation
from ._animate import render_snapshots as render_snapshots
from ._draw import draw_rod as draw_rod
from ._draw import tube_outline as tube_outline
from ._modes import ModeShapes as ModeShapes
from ._modes import ResponseCurve as ResponseCurve
from ._modes import mode_frames as mode_frames
from ._modes import render_mode_animation as render_mode_animation
from ._modes import render_modes as render_modes
