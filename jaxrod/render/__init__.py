"""Pictures of simulated rods (outside the numerical core): GIF/MP4 animations, a static PNG of
overlaid snapshots, natural modes and resonance curves (`render_modes`), and self-contained HTML
viewers (runs, fits, sweeps)."""

from ._animate import FORMATS as FORMATS
from ._animate import Frames as Frames
from ._animate import render_animation as render_animation
from ._animate import render_snapshots as render_snapshots
from ._draw import draw_rod as draw_rod
from ._draw import tube_outline as tube_outline
from ._html_encoding import decode_array as decode_array
from ._html_encoding import encode_array as encode_array
from ._html_page import HtmlPage as HtmlPage
from ._html_page import validity_status as validity_status
from ._html_viewers import run_html as run_html
from ._html_viewers import sweep_html as sweep_html
from ._html_viewers import validity_text as validity_text
from ._html_viewers import write_run_html as write_run_html
from ._html_viewers import write_sweep_html as write_sweep_html
from ._modes import ModeShapes as ModeShapes
from ._modes import ResponseCurve as ResponseCurve
from ._modes import mode_frames as mode_frames
from ._modes import render_mode_animation as render_mode_animation
from ._modes import render_modes as render_modes
from ._sweep import render_sweep_maps as render_sweep_maps
