"""Write the synthetic target of the tests and the README: `python -m fitting.demo OUT.npz`.

The truth is `fitting._synthetic.demo_scene()`: a tapered rod, L = 2, period 1.5, sperm number
2.5-5, R from 0.5 to 0.25 on a 3-knot log-spline, traced at 21 points x 12 frames with noise 5e-5 L.
"""

from __future__ import annotations

import sys


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ._synthetic import demo_target

    argv = list(sys.argv[1:] if argv is None else argv)
    out = argv[0] if argv else "synthetic_target.npz"
    np.savez(out, **demo_target())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
