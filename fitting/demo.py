"""Write the synthetic target of the tests and the README: `python -m fitting.demo OUT.npz`.

The truth is `demo_scene()`: a tapered rod, L = 2 (`DEMO_LENGTH`), period 1.5 (`DEMO_PERIOD`),
sperm number 2.5-5, R from 0.5 to 0.25 on a 3-knot log-spline (`DEMO_LOG_RADIUS`), traced by
`demo_target()` at 21 points x 12 frames with noise 5e-5 L per coordinate (`DEMO_NOISE`).
"""

from __future__ import annotations

import sys

from ._synthetic import DEMO_LENGTH as DEMO_LENGTH
from ._synthetic import DEMO_LOG_RADIUS as DEMO_LOG_RADIUS
from ._synthetic import DEMO_NOISE as DEMO_NOISE
from ._synthetic import DEMO_PERIOD as DEMO_PERIOD
from ._synthetic import demo_scene as demo_scene
from ._synthetic import demo_target as demo_target


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    argv = list(sys.argv[1:] if argv is None else argv)
    out = argv[0] if argv else "synthetic_target.npz"
    np.savez(out, **demo_target())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
