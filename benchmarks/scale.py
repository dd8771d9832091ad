"""Batches, sweeps and fits of many rods (issue 10): each target timed whole, in one run.

    python -m benchmarks.scale [--quick] [--only sweep|fits|memory]

- sweep: `jaxrod sweep` of N cells (a process, compilation and store writing included) against
  the Python loop a user writes today (`run_scene` of `spec.replace_keys(...)` per cell, the same
  metrics), both as fresh processes, each compiling everything (an empty compilation cache of
  its own), then again reading its filled cache (warm); target: the sweep >= 3x faster at 1,024
  cells.
- fits: `jaxrod fit` of 5 synthetic targets as one batch against one `jaxrod fit` of one target
  (fresh processes, outputs written, plots off); target: <= 2.5x.
- memory: peak RSS of the sweep process at 1k and 16k cells (same chunk); target: within 1.5x.

Results: `benchmarks/results/scale.md` and `scale.jsonl` (the `--quick` run writes
`scale_quick.*`). Timings depend on the machine's load; the ratios are from the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

from ._bench import RESULTS, ROOT

SCENE = "fig5.4"
SOLVE = ["--points", "60", "--frames", "32", "--scheme", "prefix"]
MEMORY_SOLVE = ["--points", "20", "--frames", "8", "--scheme", "prefix"]  # the chunk bound, cheaply

LOOP = r"""
import sys, json, time
import numpy as np
from jaxrod.io import configure_application
configure_application()  # float64 and the compilation cache ($JAXROD_CACHE_DIR), as the CLI does
import jaxrod
from jaxrod.io import read_scene
from jaxrod.pipeline import run_scene
n_e, n_p = int(sys.argv[1]), int(sys.argv[2])
if len(sys.argv) > 3:  # every simulation at this many panels (the sweep's rule), not refined
    simulate, panels = jaxrod.simulate, int(sys.argv[3])

    def fixed(scene, scheme=None, **kw):
        scheme = scene.settings.scheme if scheme is None else scheme
        scheme = jaxrod.as_scheme(scheme)
        return simulate(scene, scheme.with_quadrature(panels=panels), **kw)

    jaxrod.simulate = fixed
spec = read_scene("fig5.4").replace_solve(points=60, frames=32, scheme="prefix")
out = []
for E in np.geomspace(1e3, 1e5, n_e):
    for P in np.linspace(0.8, 1.6, n_p):
        keys = [f"rod.youngs_modulus={float(E)!r}", f"drive.P={float(P)!r}"]
        run = run_scene(spec.replace_keys(keys))
        m = run.metrics
        out.append((run.ok, m["tip_distance"], m["motion"]["kind"], m["deviation"]["fraction"]))
print(len(out))
"""


def _rss(cmd, cache):
    """Wall time and peak RSS (MiB) of one fresh process (run under a small wrapper process) whose
    persistent compilation cache is the folder `cache` (`JAXROD_CACHE_DIR`): an empty folder
    means every program is compiled, a filled one that they are read back."""
    wrapper = (
        "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    t0 = time.perf_counter()
    env = {**os.environ, "JAXROD_CACHE_DIR": cache}
    proc = subprocess.run(
        [sys.executable, "-c", wrapper, *cmd], cwd=ROOT, capture_output=True, text=True, env=env
    )
    if proc.returncode:
        raise RuntimeError(proc.stderr[-3000:])
    return time.perf_counter() - t0, int(proc.stdout.strip().splitlines()[-1]) / 1024


def _sweep_cmd(n_e, n_p, out, chunk=256, solve=SOLVE):
    return [
        sys.executable,
        "-m",
        "jaxrod_cli",
        "sweep",
        SCENE,
        *solve,
        "--axis",
        f"rod.youngs_modulus=log:1e3:1e5:{n_e}",
        "--axis",
        f"drive.P=lin:0.8:1.6:{n_p}",
        "--chunk",
        str(chunk),
        "--out",
        out,
        "--no-progress",
    ]


def bench_sweep(n_e, n_p, tmp):
    """Cold: each process compiles everything (its own empty cache folder). Warm: the same
    commands again, each reading its own filled folder (the sweep into a new store)."""
    caches = {k: os.path.join(tmp, f"cache-{k}-{n_e}x{n_p}") for k in ("sweep", "loop")}
    loop = [sys.executable, "-c", LOOP, str(n_e), str(n_p)]
    cold = _rss(_sweep_cmd(n_e, n_p, os.path.join(tmp, f"s{n_e}x{n_p}.zarr")), caches["sweep"])[0]
    loop_cold = _rss(loop, caches["loop"])[0]
    warm = _rss(_sweep_cmd(n_e, n_p, os.path.join(tmp, f"w{n_e}x{n_p}.zarr")), caches["sweep"])[0]
    loop_warm = _rss(loop, caches["loop"])[0]
    # the loop at the sweep's own panel count (the sweep probes its cells and takes the fewest
    # panels that resolve them; `simulate` alone starts at the scheme's initial count)
    import zarr

    store = zarr.open_group(os.path.join(tmp, f"s{n_e}x{n_p}.zarr"), mode="r")
    panels = int(store.attrs["quad_panels"])
    same = _rss([*loop, str(panels)], os.path.join(tmp, f"cache-loop{panels}-{n_e}x{n_p}"))[0]
    return {
        "what": "sweep",
        "cells": n_e * n_p,
        "sweep_s": cold,
        "loop_s": loop_cold,
        "speedup": loop_cold / cold,
        "sweep_warm_s": warm,
        "loop_warm_s": loop_warm,
        "speedup_warm": loop_warm / warm,
        "sweep_panels": panels,
        "loop_same_panels_s": same,
        "speedup_same_panels": same / cold,
        "target": ">= 3x at 1024 cells",
    }


def bench_memory(tmp, small=(32, 32), big=(128, 128)):
    rows = []
    for n_e, n_p in (small, big):
        out = os.path.join(tmp, f"m{n_e}x{n_p}.zarr")
        cache = os.path.join(tmp, f"cache-memory-{n_e}x{n_p}")
        wall, rss = _rss(_sweep_cmd(n_e, n_p, out, solve=MEMORY_SOLVE), cache)
        rows.append({"cells": n_e * n_p, "wall_s": wall, "peak_rss_mib": rss})
    return {
        "what": "memory",
        "runs": rows,
        "ratio": rows[1]["peak_rss_mib"] / rows[0]["peak_rss_mib"],
        "target": "<= 1.5x",
    }


def bench_fits(tmp, n=5):
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import jaxrod
    from fitting import demo
    from fitting._synthetic import synthetic_target

    s = np.linspace(0.0, demo.DEMO_LENGTH, 21)
    t = np.linspace(0.0, demo.DEMO_PERIOD, 12, endpoint=False)
    for i in range(n):
        logr = np.asarray(demo.DEMO_LOG_RADIUS) + np.log(0.8 + 0.1 * i)
        scene = demo.demo_scene(radius=jaxrod.LogSpline(logr, demo.DEMO_LENGTH))
        np.savez(
            os.path.join(tmp, f"t{i}.npz"),
            **synthetic_target(scene, s, t, noise=demo.DEMO_NOISE, seed=i, period=1.5),
        )
    opts = ["--no-plots", "--no-progress", "--knots", "3"]
    one_s, _ = _rss(
        [
            sys.executable,
            "-m",
            "jaxrod_cli",
            "fit",
            os.path.join(tmp, "t0.npz"),
            "--out",
            os.path.join(tmp, "one"),
            *opts,
        ],
        os.path.join(tmp, "cache-one"),
    )
    files = [os.path.join(tmp, f"t{i}.npz") for i in range(n)]
    batch_s, _ = _rss(
        [
            sys.executable,
            "-m",
            "jaxrod_cli",
            "fit",
            *files,
            "--out",
            os.path.join(tmp, "batch"),
            *opts,
        ],
        os.path.join(tmp, "cache-batch"),
    )
    with open(os.path.join(tmp, "batch", "summary.csv")) as fh:
        summary = fh.read()
    return {
        "what": "fits",
        "targets": n,
        "one_fit_s": one_s,
        "batch_s": batch_s,
        "ratio": batch_s / one_s,
        "target": "<= 2.5x",
        "summary_csv": summary,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    ap.add_argument("--only", choices=("sweep", "fits", "memory"))
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, "sweep"):
            rows.append(bench_sweep(8, 4, tmp) if args.quick else bench_sweep(32, 32, tmp))
            print(json.dumps(rows[-1]), flush=True)
        if args.only in (None, "fits"):
            rows.append(bench_fits(tmp, 2 if args.quick else 5))
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "summary_csv"}), flush=True)
        if args.only in (None, "memory"):
            sizes = ((8, 8), (16, 16)) if args.quick else ((32, 32), (128, 128))
            rows.append(bench_memory(tmp, *sizes))
            print(json.dumps(rows[-1]), flush=True)
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
    name = "scale_quick" if args.quick else "scale"
    with open(RESULTS / f"{name}.jsonl", "a") as fh:
        for r in rows:
            fh.write(json.dumps({**r, "machine": machine, "time": time.ctime()}) + "\n")
    # the table: the newest record of each kind (a run with --only keeps the others' lines)
    latest = {}
    with open(RESULTS / f"{name}.jsonl") as fh:
        for line in fh:
            rec = json.loads(line)
            latest[rec["what"]] = rec
    lines = [
        "# Many rods: sweeps, batch fits, memory (`python -m benchmarks.scale`)",
        "",
        "Each line: the newest run of that kind, its machine and time (shared machine; each ratio",
        "is from one run, both sides timed whole as fresh processes). Compilation included: each",
        "process starts with an empty compilation cache of its own; 'warm' reruns read it back.",
        "",
    ]
    for what in ("sweep", "fits", "memory"):
        if what not in latest:
            continue
        r = latest[what]
        lines.append(f"- ({r.get('time', '?')}; {r.get('machine', '?')})")
        if r["what"] == "sweep":
            lines.append(
                f"  sweep of {r['cells']} cells ({SCENE}, {' '.join(SOLVE)}): "
                f"`jaxrod sweep` {r['sweep_s']:.1f} s vs the `run_scene` loop "
                f"{r['loop_s']:.1f} s: {r['speedup']:.2f}x (target {r['target']})"
                + (
                    f"; warm cache {r['sweep_warm_s']:.1f} s vs {r['loop_warm_s']:.1f} s: "
                    f"{r['speedup_warm']:.2f}x"
                    if "speedup_warm" in r
                    else ""
                )
                + (
                    f"; the loop at the sweep's {r['sweep_panels']} panel(s) "
                    f"{r['loop_same_panels_s']:.1f} s: {r['speedup_same_panels']:.2f}x."
                    if "speedup_same_panels" in r
                    else "."
                )
            )
        elif r["what"] == "fits":
            lines.append(
                f"  {r['targets']} fits as one batch {r['batch_s']:.1f} s vs one fit "
                f"{r['one_fit_s']:.1f} s: {r['ratio']:.2f}x (target {r['target']})."
            )
        else:
            runs = ", ".join(
                f"{x['cells']} cells: {x['peak_rss_mib']:.0f} MiB in {x['wall_s']:.0f} s"
                for x in r["runs"]
            )
            lines.append(
                f"  peak RSS of the sweep process: {runs}; ratio {r['ratio']:.2f} "
                f"(target {r['target']})."
            )
    with open(RESULTS / f"{name}.md", "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
