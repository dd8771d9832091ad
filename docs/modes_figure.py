"""Make docs/modes.png (README, "Natural frequencies"): the first four mode shapes of the seed's
antenna rod (preset fig6.1, clamped-free) and the resonance curve of the tapered rod of
docs/tapered_heave.toml (heaved base, free end), its natural frequencies marked.

    python docs/modes_figure.py
"""

from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the application edge

import numpy as np  # noqa: E402

import jaxrod  # noqa: E402
from jaxrod.render import ModeShapes, ResponseCurve, render_modes  # noqa: E402

HERE = Path(__file__).resolve().parent


def main():
    antenna = jaxrod.load_scene("fig6.1").rod
    modes = jaxrod.natural_frequencies(antenna, n=4, boundary="clamped-free")
    print(modes.report())
    shapes = ModeShapes(
        s=np.asarray(modes.s),
        y=np.asarray(modes.y),
        omega=np.asarray(modes.omega),
        title="antenna (fig6.1), clamped-free: first four modes",
        trusted=np.asarray(modes.shape_ok),
    )
    tapered = jaxrod.load_scene(HERE / "tapered_heave.toml").rod
    omega = np.linspace(1.0, 400.0, 600)
    resp = jaxrod.frequency_response(tapered, omega, jaxrod.Heaved(0.01), "free")
    natural = jaxrod.natural_frequencies(tapered, n=4, shapes=False)
    print(natural.report())
    print(f"response: {int(np.sum(~np.asarray(resp.ok)))} of {omega.size} points untrusted")
    curve = ResponseCurve(
        omega=omega,
        tip=np.asarray(resp.tip),
        cond=np.asarray(resp.cond),
        trusted=np.asarray(resp.ok),
        natural=np.asarray(natural.omega),
        title="tapered rod, base heaved by 0.01, free tip",
        ylabel="tip amplitude |y(L)|",
    )
    path = render_modes(HERE / "modes.png", shapes, curve, dpi=90)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
