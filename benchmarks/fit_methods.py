"""`method="lm"` (the default) against `"varpro"` on targets that no test or benchmark holds.

    python -m benchmarks.fit_methods [--methods lm,varpro] [--targets A,C,D,cilium,B]

Each (target, method) is a fresh Python process with an empty compilation cache of its own (a
user's first fit), set up as the command line sets itself up, fitting with `fitting.fit` and the
defaults but for the method (and `modes=(1, 2, 3), knots=4` on the cilium, as its notebook). It
prints the work seconds (after imports), the loss and the RMS error over L, and appends them to
`benchmarks/results/fit_methods.jsonl`.

Targets (synthetic ones are written by this script; the demo rod of `fitting._synthetic`):
- A: 40 points x 50 frames, a 5-knot log-spline radius 0.56 -> 0.21, 1.6 E, noise 1e-4 L;
- B: the same shapes, radius 0.5 -> 0.25, noise 1e-4 L (another seed);
- C: 30 x 40, R = 0.5 exp(-0.45 s) + 0.03 (not a log-spline), 0.8 E, noise 3e-4 L;
- D: 48 x 60, a Gaussian bump in R at s = 0.8, 2.5 E, noise 1e-3 L;
- cilium: the real traced beat of `data/paramecium-cilium`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from ._bench import RESULTS, ROOT

_ONE = r"""
import json, sys, time
from jaxrod.io import configure_application
configure_application()
import fitting
path, method, cilium = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
kw = dict(modes=(1, 2, 3), knots=4, scheme="continuous") if cilium else {}
t1 = time.perf_counter()
res = fitting.fit(path, fitting.FitConfig(method=method, **kw), progress=False)
print("RESULT", json.dumps({"work_s": time.perf_counter() - t1, "loss": res.loss,
      "rms_over_L": res.rms / res.target.length,
      "steps": [len(s["history"]) for s in res.starts]}))
"""


def _targets(tmp: str) -> dict:
    import jax
    import numpy as np

    import jaxrod
    from fitting._synthetic import DEMO_LENGTH, DEMO_PERIOD, demo_scene, synthetic_target

    from .startup import TARGET2_LOG_RADIUS, _target

    jax.config.update("jax_enable_x64", True)  # the benchmark is an application
    paths = {"A": _target(tmp, "A.npz"), "B": _target(tmp, "B.npz", TARGET2_LOG_RADIUS, seed=12)}
    L, base = DEMO_LENGTH, demo_scene()
    for name, radius, e, n, frames, noise, seed in (
        ("C", jaxrod.Exponential(0.5, 0.45, 0.03), 0.8, 30, 40, 3e-4, 5),
        ("D", jaxrod.Gaussian(0.25, 0.8, 0.4, -0.05, 0.3), 2.5, 48, 60, 1e-3, 6),
    ):
        rod = jaxrod.Rod(L, radius, 1.0, e * float(base.rod.youngs_modulus))
        s = np.linspace(0.0, L, n)
        t = np.linspace(0.0, DEMO_PERIOD, frames, endpoint=False)
        data = synthetic_target(
            jaxrod.Scene(rod, base.drive), s, t, noise=noise * L, seed=seed, period=DEMO_PERIOD
        )
        paths[name] = os.path.join(tmp, f"{name}.npz")
        np.savez(paths[name], **data)
    paths["cilium"] = os.path.join(ROOT, "data", "paramecium-cilium", "cilium_beat.npz")
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--methods", default="lm,varpro")
    ap.add_argument("--targets", default="A,C,D,cilium,B")
    args = ap.parse_args(argv)
    RESULTS.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        paths = _targets(tmp)
        for name in args.targets.split(","):
            for method in args.methods.split(","):
                env = {
                    **os.environ,
                    "JAXROD_CACHE_DIR": os.path.join(tmp, f"cache-{name}-{method}"),
                }
                cmd = [sys.executable, "-c", _ONE, paths[name], method, str(int(name == "cilium"))]
                proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
                if proc.returncode:
                    raise RuntimeError(f"{name} {method}: {proc.stderr[-3000:]}")
                rec = json.loads(proc.stdout.split("RESULT", 1)[1])
                rec.update(target=name, method=method, time=time.ctime(), load=os.getloadavg()[0])
                print(json.dumps(rec), flush=True)
                with open(RESULTS / "fit_methods.jsonl", "a") as fh:
                    fh.write(json.dumps(rec) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
