"""GIF rendering speed: the seed scene (appendix, 601 points x 368 frames) at 480 x 480 pixels,
the renderer before (every frame redrawn, each frame quantised by imageio/Pillow:
`render_redraw.py`) against `jaxrod.render.render_animation` (artists reused, static background
blitted, one palette for all frames), in the same process. Also: how far the new GIF's pixels are
from the redrawn pictures.

    python -m benchmarks.render_gif [--repeats 3]     (or python benchmarks/render_gif.py)

Prints wall-clock and process-CPU frames per second (CPU time is less sensitive to a loaded
machine) and writes results/render_gif.md and .json.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

if not __package__:  # `python benchmarks/render_gif.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import imageio.v3 as iio
import numpy as np

from benchmarks import _bench, render_redraw  # noqa: F401  (_bench enables x64)
from jaxrod.pipeline import frames_for_render, run_scene
from jaxrod.render import render_animation

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def timed(fn, repeats):
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    frames = frames_for_render(run_scene("appendix"))
    T = frames.t.shape[0]
    out = {"scene": "appendix", "frames": T, "points": int(frames.s.shape[0]), "pixels": "480x480"}
    with tempfile.TemporaryDirectory() as tmp:
        old_path, new_path = os.path.join(tmp, "old.gif"), os.path.join(tmp, "new.gif")
        for name, fn in (
            ("before", lambda: render_redraw.write_gif(old_path, frames, dpi=80)),
            ("after", lambda: render_animation(new_path, frames, dpi=80, progress=False)),
        ):
            wall, cpu = timed(fn, args.repeats)
            path = old_path if name == "before" else new_path
            out[name] = {
                "wall_s": wall,
                "cpu_s": cpu,
                "fps_wall": T / wall,
                "fps_cpu": T / cpu,
                "bytes": os.path.getsize(path),
            }
            print(
                f"{name:>6}: {T / wall:6.1f} frames/s wall ({wall:.2f} s), {T / cpu:6.1f} frames/s"
                f" CPU, {os.path.getsize(path) / 1e6:.2f} MB"
            )
        new = iio.imread(new_path, index=None).astype(int)
        shape = new.shape
        painter = render_redraw.RedrawPainter(frames, dpi=80)
        errs = []
        for k in np.linspace(0, T - 1, 6).round().astype(int):
            errs.append(np.abs(new[k] - painter.draw(int(k)).astype(int)).max(-1))
        errs = np.stack(errs)
    out["pixels_vs_redraw"] = {
        "frames_compared": 6,
        "exact_fraction": float(np.mean(errs == 0)),
        "mean_abs_levels": float(errs.mean()),
        "max_abs_levels": int(errs.max()),
    }
    out["speedup_wall"] = out["after"]["fps_wall"] / out["before"]["fps_wall"]
    out["speedup_cpu"] = out["after"]["fps_cpu"] / out["before"]["fps_cpu"]
    out["load_average"] = os.getloadavg()
    out["gif_shape"] = list(shape)
    p = out["pixels_vs_redraw"]
    print(
        f"speed-up {out['speedup_wall']:.1f}x wall, {out['speedup_cpu']:.1f}x CPU; pixels vs the "
        f"redrawn pictures: {100 * p['exact_fraction']:.2f}% exact, mean {p['mean_abs_levels']:.3f}"
        f" levels, max {p['max_abs_levels']}; load average {out['load_average'][0]:.1f}"
    )
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "render_gif.json"), "w") as f:
        json.dump(out, f, indent=2)
    b, a = out["before"], out["after"]
    md = [
        "# GIF rendering: appendix scene, 601 points x 368 frames, 480 x 480 pixels",
        "",
        "`python benchmarks/render_gif.py` (best of "
        f"{args.repeats}; load average {out['load_average'][0]:.1f} on this 2-core machine)",
        "",
        "| renderer | frames/s (wall) | frames/s (CPU) | file |",
        "|---|---|---|---|",
        f"| before: redraw every frame, imageio | {b['fps_wall']:.1f} | {b['fps_cpu']:.1f} "
        f"| {b['bytes'] / 1e6:.2f} MB |",
        f"| after: blit + one palette | {a['fps_wall']:.1f} | {a['fps_cpu']:.1f} "
        f"| {a['bytes'] / 1e6:.2f} MB |",
        "",
        f"Pixels of the new GIF against the redrawn pictures (6 frames): "
        f"{100 * p['exact_fraction']:.2f}% exact, mean {p['mean_abs_levels']:.3f} levels, "
        f"max {p['max_abs_levels']}.",
        "",
    ]
    with open(os.path.join(RESULTS, "render_gif.md"), "w") as f:
        f.write("\n".join(md))


if __name__ == "__main__":
    main()
