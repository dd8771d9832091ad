"""Start-up (issue 28): what a user meets first, cold and warm, on a scene not in the presets.

    python -m benchmarks.startup [--runs N] [--quick]

Each measurement is a fresh Python process set up as the command line sets itself up
(`jaxrod.io.configure_application()`: float64, JAX's persistent compilation cache in
`$JAXROD_CACHE_DIR`, the CPU compiler option, the allocator). *Cold*: an empty cache folder of its
own; *warm*: the same command again, reading the folder the cold run filled. Each process prints
the seconds of its work (after imports), and the process's wall time is timed from outside.

- `simulate`: the first `jaxrod.simulate` of a new scene: the appendix preset's rod with the
  radius `0.45*exp(-0.6*s) + 0.05*sin(4*s)`, 120 points x 64 frames.
- `sweep16`: `jaxrod.sweep.run_sweep` of 16 cells of that scene (4 x 4 over E and P, a Zarr store
  written) against `loop16`, the plain Python loop a user would write: `jaxrod.simulate` of each
  cell's scene (`SceneSpec.replace_keys`), the same 16 cells.
- `sweep1024`, `loop1024`: the same at 32 x 32 cells over the same ranges (blocks of 256).
- `sweep1024_family`, `loop1024_family`: 32 x 32 cells of the scene with a family radius
  (`FAMILY_RADIUS`, an exponential table) over its rate and P: a swept profile parameter.
- `cli_fit_lm`, `cli_fit_varpro`: `jaxrod fit TARGET --method lm|varpro --out DIR` of the same
  targets: the fit and its report (fit.toml, report.json, report.html, the PNGs).
- `fit_lm`, `fit_varpro`: `fitting.fit` with the default `method="lm"` / `"varpro"` of a
  synthetic target this benchmark writes (`TARGET_*`: 40 points x 50 frames, a 5-knot radius,
  noise 1e-4 L), the fit's other defaults; the RMS error over L is reported beside the time. The
  warm run fits a second target of the same shapes (a user's next fit) from the cold run's cache.

`--kinds` picks the sections (comma-separated; default all).

Results: `benchmarks/results/startup.jsonl` (every run appended) and `startup.md` (the newest run:
median and range over the runs). Timings on a shared machine are indicative; the cold/warm and
sweep/loop comparisons are from the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

from ._bench import RESULTS, ROOT

RADIUS = "0.45*exp(-0.6*s) + 0.05*sin(4*s)"
POINTS, FRAMES = 120, 64
E_AXIS = "rod.youngs_modulus=log:4e3:3.6e4:4"  # the appendix's E = 1.2e4, a factor 3 either way
P_AXIS = "drive.P=lin:0.8:1.2:4"
# the 1,024-cell sweep (issue 28, item 2): the same ranges at 32 values each
E_AXIS_1024 = E_AXIS.replace(":4", ":32")
P_AXIS_1024 = P_AXIS.replace(":4", ":32")
# the family-profile sweep (issue 28, item 2: "with expression profiles and with family profiles")
FAMILY_RADIUS = '{family="exponential", scale=0.42, rate=0.6, offset=0.05}'
RATE_AXIS_1024 = "rod.radius.rate=lin:0.2:1.0:32"

_PRELUDE = r"""
import sys, time
t0 = time.perf_counter()
from jaxrod.io import configure_application
configure_application()
import jax, numpy as np
import jaxrod
from jaxrod.io import read_scene
spec = read_scene("appendix").replace_solve(points=%(points)d, frames=%(frames)d).replace_keys(
    ['rod.radius="%(radius)s"'])
t1 = time.perf_counter()
"""

_WORK = {
    "simulate": r"""
res = jaxrod.simulate(spec.build())
jax.block_until_ready(res.r)
""",
    "sweep16": r"""
from jaxrod.sweep import SweepPlan, parse_axis, run_sweep
plan = SweepPlan((parse_axis("%(e_axis)s"), parse_axis("%(p_axis)s")), chunk=16)
report = run_sweep(spec, plan, sys.argv[1], progress=False)
assert report.complete, report
""",
    "loop16": r"""
from jaxrod.sweep import parse_axis
for E in parse_axis("%(e_axis)s").values:
    for P in parse_axis("%(p_axis)s").values:
        cell = spec.replace_keys([f"rod.youngs_modulus={float(E)!r}", f"drive.P={float(P)!r}"])
        res = jaxrod.simulate(cell.build(), throw=False)
        jax.block_until_ready(res.r)
""",
}

# A fit of a target that is not in the repository (issue 28, item 3): a tapered rod of the fit's
# default kind (length 2, period 1.5) with a 5-knot log-spline radius 0.56 -> 0.21 and 1.6 times
# the default rod's E, traced at 40 points x 50 frames with noise 1e-4 L per coordinate; the
# fit's defaults (5 knots, two starts) but for `method`. Written by the parent process (`_target`).
TARGET_LOG_RADIUS = (-0.58, -0.76, -0.98, -1.22, -1.56)
# the warm run fits another target of the same shapes (a user's next fit): R 0.5 -> 0.25
TARGET2_LOG_RADIUS = (-0.69, -0.85, -1.0, -1.2, -1.39)
TARGET_POINTS, TARGET_FRAMES, TARGET_NOISE = 40, 50, 1e-4
_FIT = r"""
import fitting
res = fitting.fit(sys.argv[2], fitting.FitConfig(method="%(method)s"), progress=False)
print("RMS_OVER_L", res.rms / res.target.length, "LOSS", res.loss)
"""
_WORK["fit_lm"] = _FIT.replace("%(method)s", "lm")
_WORK["fit_varpro"] = _FIT.replace("%(method)s", "varpro")
# the whole command, its report (fit.toml's round trip, identifiability, HTML, PNGs) included
_CLI_FIT = r"""
import json, os
from fitting import cli
out = sys.argv[1]
assert cli.main([sys.argv[2], "--method", "%(method)s", "--out", out, "--no-progress"]) == 0
report = json.load(open(os.path.join(out, "report.json")))
print("RMS_OVER_L", report["rms"]["fraction_of_L"], "LOSS", report["loss"]["value"])
"""
_WORK["cli_fit_lm"] = _CLI_FIT.replace("%(method)s", "lm")
_WORK["cli_fit_varpro"] = _CLI_FIT.replace("%(method)s", "varpro")

# A batch of five targets of one shape and different difficulty (issue 28, item 4; `_batch_targets`)
# as one `jaxrod fit` against the loop of five `jaxrod fit`s a user would write; each prints its
# members' losses (summary.csv / report.json), so that the batch's can be compared with the loop's.
_BATCH = r"""
import csv, glob, json, os
from fitting import cli
files = sorted(glob.glob(os.path.join(os.path.dirname(sys.argv[2]), "batch-*.npz")))
assert len(files) == 5, files
assert cli.main([*files, "--out", sys.argv[1], "--no-progress"]) == 0
rows = list(csv.DictReader(open(os.path.join(sys.argv[1], "summary.csv"))))
by_path = {os.path.realpath(r["path"]): float(r["loss"]) for r in rows}
print("LOSSES", json.dumps([by_path[os.path.realpath(f)] for f in files]))
"""
_SINGLES = r"""
import glob, json, os
from fitting import cli
files = sorted(glob.glob(os.path.join(os.path.dirname(sys.argv[2]), "batch-*.npz")))
losses = []
for i, f in enumerate(files):
    out = f"{sys.argv[1]}-{i}"
    assert cli.main([f, "--out", out, "--no-progress"]) == 0
    losses.append(json.load(open(os.path.join(out, "report.json")))["loss"]["value"])
print("LOSSES", json.dumps(losses))
"""
_WORK["batch5"] = _BATCH
_WORK["singles5"] = _SINGLES
#: the five: (log R at the 5 knots or a family radius, factor on E, noise / L, seed)
BATCH_TARGETS = (
    (TARGET_LOG_RADIUS, 1.6, 1e-4, 21),
    (TARGET2_LOG_RADIUS, 1.0, 3e-4, 22),
    ("exponential", 0.8, 3e-4, 23),  # R = 0.5 exp(-0.45 s) + 0.03: not a log-spline
    ("gaussian", 2.5, 1e-3, 24),  # a bump at s = 0.8: not a log-spline, noisy
    (tuple(v + 0.4 for v in TARGET_LOG_RADIUS), 1.0, 1e-4, 25),  # 1.5x thicker: stiffer
)

_WORK["sweep1024"] = (
    _WORK["sweep16"].replace("%(e_axis)s", E_AXIS_1024).replace("%(p_axis)s", P_AXIS_1024)
).replace("chunk=16", "chunk=256")
_WORK["loop1024"] = (
    _WORK["loop16"].replace("%(e_axis)s", E_AXIS_1024).replace("%(p_axis)s", P_AXIS_1024)
)

_FAMILY = f"spec = spec.replace_keys(['rod.radius={FAMILY_RADIUS}'])\n"
_WORK["sweep1024_family"] = _FAMILY + _WORK["sweep1024"].replace(E_AXIS_1024, RATE_AXIS_1024)
_WORK["loop1024_family"] = _FAMILY + (
    _WORK["loop1024"]
    .replace(E_AXIS_1024, RATE_AXIS_1024)
    .replace('f"rod.youngs_modulus={float(E)!r}"', 'f"rod.radius.rate={float(E)!r}"')
)

_EPILOGUE = r"""
print("WORK", time.perf_counter() - t1, "SETUP", t1 - t0)
"""


def _script(kind: str) -> str:
    values = {
        "points": POINTS,
        "frames": FRAMES,
        "radius": RADIUS,
        "e_axis": E_AXIS,
        "p_axis": P_AXIS,
    }
    return (_PRELUDE + _WORK[kind] + _EPILOGUE) % values


def _target(tmp: str, name: str = "target.npz", log_radius=TARGET_LOG_RADIUS, seed=11) -> str:
    """Write a fit's target (`TARGET_*`) to `tmp` and return its path."""
    import jax
    import numpy as np

    import jaxrod
    from fitting._synthetic import DEMO_LENGTH, DEMO_PERIOD, demo_scene, synthetic_target

    jax.config.update("jax_enable_x64", True)  # the benchmark is an application
    L = DEMO_LENGTH
    base = demo_scene()
    radius = jaxrod.LogSpline(np.asarray(log_radius), L)
    rod = jaxrod.Rod(L, radius, 1.0, 1.6 * float(base.rod.youngs_modulus))
    scene = jaxrod.Scene(rod, base.drive)
    s = np.linspace(0.0, L, TARGET_POINTS)
    t = np.linspace(0.0, DEMO_PERIOD, TARGET_FRAMES, endpoint=False)
    data = synthetic_target(scene, s, t, noise=TARGET_NOISE * L, seed=seed, period=DEMO_PERIOD)
    path = os.path.join(tmp, name)
    np.savez(path, **data)
    return path


def _batch_targets(tmp: str) -> None:
    """Write `BATCH_TARGETS` (`batch-0.npz` ... `batch-4.npz`: 40 points x 50 frames each)."""
    import jax
    import numpy as np

    import jaxrod
    from fitting._synthetic import DEMO_LENGTH, DEMO_PERIOD, demo_scene, synthetic_target

    jax.config.update("jax_enable_x64", True)
    L, base = DEMO_LENGTH, demo_scene()
    families = {
        "exponential": jaxrod.Exponential(0.5, 0.45, 0.03),
        "gaussian": jaxrod.Gaussian(0.25, 0.8, 0.4, -0.05, 0.3),
    }
    s = np.linspace(0.0, L, TARGET_POINTS)
    t = np.linspace(0.0, DEMO_PERIOD, TARGET_FRAMES, endpoint=False)
    for i, (radius, e, noise, seed) in enumerate(BATCH_TARGETS):
        R = families[radius] if isinstance(radius, str) else jaxrod.LogSpline(np.asarray(radius), L)
        rod = jaxrod.Rod(L, R, 1.0, e * float(base.rod.youngs_modulus))
        data = synthetic_target(
            jaxrod.Scene(rod, base.drive), s, t, noise=noise * L, seed=seed, period=DEMO_PERIOD
        )
        np.savez(os.path.join(tmp, f"batch-{i}.npz"), **data)


def _run(kind: str, cache: str, tmp: str, target: str = "target.npz") -> dict:
    """One fresh process: its wall time and the seconds of its work."""
    out = os.path.join(tmp, f"{kind}-{time.monotonic_ns()}.zarr")
    env = {**os.environ, "JAXROD_CACHE_DIR": cache}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _script(kind), out, os.path.join(tmp, target)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise RuntimeError(f"{kind}: {proc.stderr[-3000:]}")
    words = proc.stdout.split()
    i = words.index("WORK")
    rec = {"wall_s": wall, "work_s": float(words[i + 1]), "setup_s": float(words[i + 3])}
    if "LOSSES" in words:
        rec["losses"] = json.loads(proc.stdout.split("LOSSES", 1)[1].splitlines()[0])
    if "RMS_OVER_L" in words:
        j = words.index("RMS_OVER_L")
        rec["rms_over_L"], rec["loss"] = float(words[j + 1]), float(words[j + 3])
    return rec


def _summary(values):
    return {
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "all": [round(v, 3) for v in values],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3, help="cold+warm pairs per kind (default 3)")
    ap.add_argument("--quick", action="store_true", help="one run of `simulate` only")
    ap.add_argument(
        "--kinds",
        default="simulate,sweep16,loop16,fit_lm,fit_varpro,cli_fit_lm",
        help=f"comma-separated, of {', '.join(_WORK)} (default: all)",
    )
    args = ap.parse_args(argv)
    kinds = ("simulate",) if args.quick else tuple(k for k in args.kinds.split(",") if k)
    unknown = [k for k in kinds if k not in _WORK]
    if unknown:
        ap.error(f"unknown --kinds {unknown}; choose from {', '.join(_WORK)}")
    runs = 1 if args.quick else args.runs
    raw = {k: {"cold": [], "warm": []} for k in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        if any("fit" in k for k in kinds):
            _target(tmp)
            _target(tmp, "target2.npz", TARGET2_LOG_RADIUS, seed=12)
        if any(k in ("batch5", "singles5") for k in kinds):
            _batch_targets(tmp)
        for r in range(runs):
            for kind in kinds:  # interleaved, so that the machine's load falls on all alike
                cache = os.path.join(tmp, f"cache-{kind}-{r}")
                for phase in ("cold", "warm"):
                    # a warm fit is the next target's (the same shapes, other numbers)
                    target = "target2.npz" if phase == "warm" else "target.npz"
                    # (a batch: the same five targets, cold and warm)
                    rec = _run(kind, cache, tmp, target)
                    raw[kind][phase].append(rec)
                    print(kind, phase, json.dumps(rec), flush=True)
    load = os.getloadavg()[0]
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs, load {load:.1f} at the end"
    row = {
        "what": "startup",
        "scene": f"appendix, radius {RADIUS}, {POINTS} points x {FRAMES} frames",
        "sweep": f"{E_AXIS}, {P_AXIS}",
        "family_sweep": f"radius {FAMILY_RADIUS}: {RATE_AXIS_1024}, {P_AXIS_1024}",
        "target": (
            f"demo rod, log R at 5 knots {TARGET_LOG_RADIUS}, 1.6 E, {TARGET_POINTS} points x "
            f"{TARGET_FRAMES} frames, noise {TARGET_NOISE} L"
        ),
        "kinds": list(kinds),
        "runs": runs,
        "machine": machine,
        "time": time.ctime(),
    }
    for kind in kinds:
        for phase in ("cold", "warm"):
            for field in ("wall_s", "work_s", "rms_over_L"):
                if all(field in x for x in raw[kind][phase]):
                    row[f"{kind}_{phase}_{field}"] = _summary([x[field] for x in raw[kind][phase]])
            if all("losses" in x for x in raw[kind][phase]):
                row[f"{kind}_{phase}_losses"] = [x["losses"] for x in raw[kind][phase]]
    RESULTS.mkdir(exist_ok=True)
    name = "startup_quick" if args.quick else "startup"
    with open(RESULTS / f"{name}.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")
    lines = [
        "# Start-up, cold and warm (`python -m benchmarks.startup`)",
        "",
        f"{row['time']}; {machine}; {runs} run(s) of each, median (min-max) in seconds.",
        f"Scene: {row['scene']} (not a preset). Sweep: {row['sweep']} (16 cells).",
        "Process: a fresh `python` process's wall time (imports, set-up, work); work: the part",
        "after imports and set-up. Cold: an empty compilation cache; warm: the same again.",
        "",
        "| what | cold process | cold work | warm process | warm work |",
        "|---|---|---|---|---|",
    ]

    def cell(kind, phase, field):
        s = row[f"{kind}_{phase}_{field}"]
        return f"{s['median']:.1f} ({s['min']:.1f}-{s['max']:.1f})"

    labels = {
        "simulate": "first `jaxrod.simulate`",
        "sweep16": "16-cell `run_sweep`",
        "loop16": "loop of 16 `jaxrod.simulate`",
        "sweep1024": "1,024-cell `run_sweep`",
        "loop1024": "loop of 1,024 `jaxrod.simulate`",
        "sweep1024_family": "1,024-cell `run_sweep`, family radius",
        "loop1024_family": "loop of 1,024 `jaxrod.simulate`, family radius",
        "fit_lm": "`fitting.fit`, method lm (the default)",
        "fit_varpro": "`fitting.fit`, method varpro",
        "cli_fit_lm": "`jaxrod fit --method lm` (fit + report)",
        "cli_fit_varpro": "`jaxrod fit --method varpro` (fit + report)",
        "batch5": "`jaxrod fit` of 5 targets as one batch",
        "singles5": "loop of 5 `jaxrod fit`s of the same targets",
    }
    for kind in kinds:
        lines.append(
            f"| {labels[kind]} | {cell(kind, 'cold', 'wall_s')} | {cell(kind, 'cold', 'work_s')} "
            f"| {cell(kind, 'warm', 'wall_s')} | {cell(kind, 'warm', 'work_s')} |"
        )
    fits = [k for k in kinds if "fit" in k]
    if fits:
        lines += ["", f"Fit target: {row['target']} (written by the benchmark, not a file here)."]
        lines.append(
            f"Warm fits fit another target of the same shapes (log R at the knots "
            f"{TARGET2_LOG_RADIUS}, other noise) with the cache the cold fit filled. Noise floor: "
            f"sqrt(2) x {TARGET_NOISE:g} L = {100 * 2**0.5 * TARGET_NOISE:.4f} % of L."
        )
        for kind in fits:
            for phase in ("cold", "warm"):
                q = row[f"{kind}_{phase}_rms_over_L"]
                lines.append(
                    f"- {labels[kind]}, {phase}: RMS / L {100 * q['median']:.4f} % "
                    f"({100 * q['min']:.4f}-{100 * q['max']:.4f} %)"
                )
    if "batch5" in kinds:
        lines += ["", "Batch targets (log R at the knots or a family, factor on E, noise / L, "
                  f"seed): {BATCH_TARGETS}."]  # fmt: skip
        one = row.get("cli_fit_lm_cold_work_s")  # (one `jaxrod fit`, its report included)
        for phase in ("cold", "warm"):
            b = row[f"batch5_{phase}_work_s"]["median"]
            if one:
                lines.append(
                    f"- {phase}: the batch's work / one fit's (cold) = {b / one['median']:.2f}"
                )
            if "singles5" in kinds:
                lo = row[f"singles5_{phase}_work_s"]["median"]
                lines.append(f"- {phase}: the loop's work / the batch's = {lo / b:.2f}")
                worst = max(
                    abs(x / y - 1)
                    for bl, sl in zip(
                        row[f"batch5_{phase}_losses"], row[f"singles5_{phase}_losses"]
                    )
                    for x, y in zip(bl, sl)
                )
                lines.append(f"- {phase}: the largest |batch loss / single loss - 1| = {worst:.2e}")
    if "sweep1024_family" in kinds:
        lines += ["", f"Family sweep: {row['family_sweep']}."]
    for n in ("16", "1024", "1024_family"):
        if f"sweep{n}" not in kinds or f"loop{n}" not in kinds:
            continue
        for phase in ("cold", "warm"):
            sw = row[f"sweep{n}_{phase}_work_s"]["median"]
            lo = row[f"loop{n}_{phase}_work_s"]["median"]
            lines.append("")
            lines.append(
                f"{phase}, {n} cells: the sweep's work {sw:.1f} s vs the loop's {lo:.1f} s: "
                f"{lo / sw:.2f}x (loop / sweep; > 1: the sweep is faster)."
            )
    with open(RESULTS / f"{name}.md", "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
