"""Work-precision benchmark: run time against error for jaxrod and for the seed's algorithm.

For each scene (benchmarks/scenes.py) x scheme x setting (solver, rtol, Gauss-Legendre nodes per
panel, panels, prefix method) at the seed's size (600 points + base, 368 frames on [0, 5]):
compile time (first call minus warm), warm time (median of repeats) of ``jaxrod.simulate``
(everything a user waits for: input checks, the compiled solve, the automatic panel doubling), the
validity verdict, and max |r - r_ref| / L over all frames and points against the independent
reference (benchmarks/reference/, same scheme). The seed's A.1 algorithm (seed_baseline.py) is
timed on a spread subset of frames and extrapolated linearly to 368 frames (its cost per frame is
constant: it re-solves everything per frame); its error is measured on the same subset.

Writes benchmarks/results/work_precision.{md,jsonl,png} (one JSON record per row). Run once (about
6 minutes on 2 cores with an empty reference cache)::

    python -m benchmarks.work_precision                  # all scenes
    python -m benchmarks.work_precision --quick          # the two appendix scenes (*_quick.*)
    python -m benchmarks.work_precision --scenes taper   # re-run scenes, merged into the results
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

if not __package__:  # `python benchmarks/work_precision.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import diffrax
import numpy as np

import jaxrod
from benchmarks import _bench, scenes, seed_baseline  # _bench enables x64

SEED_FRAMES = 4  # frames actually run for the seed (spread over the 368)
# (scene, scheme) groups that get the full sweep of settings; the prefix scheme on the appendix and
# antenna rods is far outside the model (|theta| ~ 1e31 and ~1e274 rad): default setting only
FULL = {("appendix", "continuous"), ("appendix_literal", "prefix")}
DEFAULT_ONLY = {("appendix", "prefix"), ("antenna", "prefix")}


def settings_for(scheme, full):
    """(label, simulate kwargs). The first one is jaxrod's default."""
    if scheme == "continuous":
        s = [("default (Dopri8 rtol 1e-13, 3 GL nodes, auto time)", {})]
        s += [
            ("direct time evaluation", dict(time="direct")),
            ("Dopri8 rtol 1e-8", dict(rtol=1e-8, atol=1e-11)),
            ("Dopri8 rtol 1e-8, direct", dict(rtol=1e-8, atol=1e-11, time="direct")),
        ]
        if full:
            s += [
                ("Dopri8 rtol 1e-6", dict(rtol=1e-6, atol=1e-9)),
                ("Tsit5 rtol 1e-11", dict(solver=diffrax.Tsit5())),
                ("Kvaerno5 rtol 1e-11 (stiff)", dict(solver=diffrax.Kvaerno5())),
                ("2 GL nodes", dict(quad_nodes=2)),
                ("8 GL nodes", dict(quad_nodes=8)),
                ("grid rule (8th order on the outputs)", dict(grid=True)),
            ]
    else:
        s = [("default (expm, 12 GL nodes, auto panels, auto time)", {})]
        s += [
            ("direct time evaluation", dict(time="direct")),
            ("6 GL nodes", dict(quad_nodes=6)),
            ("6 GL nodes, direct", dict(quad_nodes=6, time="direct")),
            ("16 GL nodes", dict(quad_nodes=16)),
        ]
        if full:
            s += [
                ("8 nodes x 1 panel (fixed)", dict(quad_nodes=8, quad_panels=1)),
                ("8 nodes x 4 panels (fixed)", dict(quad_nodes=8, quad_panels=4)),
                ("diffrax Dopri8 per prefix", dict(prefix_method="diffrax")),
            ]
    return s


def run_group(name, scheme, full, default_only=False):
    """All settings of one (scene, scheme): a list of records (run in a worker process)."""
    spec = scenes.get(name)
    sc = _bench.to_jaxrod(spec)
    L = spec.length
    ref = _bench.cached_reference(spec, scheme)
    ref_note = "ok" if ref.ok else f"partial: {ref.reason[:70]}"
    theta_ref = float(np.nanmax(np.abs(ref.theta)))
    ref_err = float(np.nanmax(np.where(np.isfinite(ref.err_est), ref.err_est, np.nan)) / L)
    records = []
    settings = settings_for(scheme, full)
    for label, kw in settings[:1] if default_only else settings:
        try:
            kw = dict(kw)
            grid = kw.pop("grid", False)
            obj = _bench.make_scheme(scheme, **kw)
            if grid:
                obj = jaxrod.Continuous(quadrature=jaxrod.GridRule(), time=obj.time)
            tm = _bench.timed(lambda: jaxrod.simulate(sc, obj, throw=False), repeats=5)
            first, warm, samples, res = tm.first, tm.warm, tm.samples, tm.out
            v = res.validity
            err = _bench.max_rel_error(res.r, ref, L)
            verdict = "valid" if bool(v.ok) else "FLAGGED: " + "; ".join(v.problems())[:90]
            if bool(v.ok) and not bool(v.model_ok):
                verdict = "valid numerics, model limit exceeded"
            rec = dict(
                scene=name,
                scheme=scheme,
                setting=label,
                compile_s=first - warm,
                warm_s=warm,
                cpu_s=tm.cpu,
                samples=samples,
                err=err,
                ok=bool(v.ok),
                model_ok=bool(v.model_ok),
                verdict=verdict,
                quad_error=float(v.quad_error),
                panels=int(v.quad_panels),
                time_evaluation=v.time_evaluation,
                ode_steps=int(np.max(np.asarray(v.ode_steps))),
                max_theta_ref=theta_ref,
                ref=ref_note,
                ref_err=ref_err,
            )
        except Exception as e:  # noqa: BLE001 -- a benchmark row, not a crash
            rec = dict(
                scene=name, scheme=scheme, setting=label, error=f"{type(e).__name__}: {e}"[:200]
            )
        print(rec, flush=True)
        records.append(rec)
    return records


def seed_rows(name):
    spec = scenes.get(name)
    L = spec.length
    records = []
    if len(spec.modes) != 1:
        return records
    for amp in ("equation",) + (("appendix",) if name == "appendix_literal" else ()):
        idx = seed_baseline.spread_frames(spec.frames, SEED_FRAMES)
        out = seed_baseline.run_seed(spec, idx, amplitude=amp)
        s_ref = np.concatenate([[0.0], out["s"]])
        ref = _bench.cached_reference(spec, "prefix", s=s_ref, t=out["t"], amplitude=amp)
        r_full = np.concatenate(
            [np.broadcast_to(np.asarray(spec.base), (len(idx), 1, 2)), out["r"]], axis=1
        )
        err = _bench.max_rel_error(r_full, ref, L)
        ext = out["seconds_per_frame"] * spec.frames
        label = f"seed A.1 ({amp} amplitude), {len(idx)} frames run, x{spec.frames / len(idx):.0f}"
        rec = dict(
            scene=name,
            scheme="prefix",
            setting=label,
            compile_s=0.0,
            warm_s=ext,
            measured_s=out["seconds"],
            frames_run=len(idx),
            err=err,
            ok=None,
            verdict="no validity report (seed)",
            amplitude=amp,
            ref="ok" if ref.ok else "partial",
            info=out["info"],
            seed=True,
        )
        print(rec, flush=True)
        records.append(rec)
    return records


def run(scene_names, full_names, out_prefix, timeout=300, merge=False):
    records = []
    t_start = time.perf_counter()
    for name in scene_names:
        for scheme in ("continuous", "prefix"):
            # one worker process per (scene, scheme): a hang or a crash costs one group, not the run
            with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
                path = f.name
            cmd = [sys.executable, "-W", "ignore", "-m", "benchmarks.work_precision"]
            cmd += ["--worker", name, scheme, path]
            if (name, scheme) in full_names:
                cmd.append("--full")
            if (name, scheme) in DEFAULT_ONLY:
                cmd.append("--default-only")
            try:
                subprocess.run(cmd, timeout=timeout, check=True, cwd=_bench.ROOT)
                records += json.loads(pathlib.Path(path).read_text())
            except subprocess.TimeoutExpired:
                records.append(
                    dict(
                        scene=name,
                        scheme=scheme,
                        setting="(whole group)",
                        error=f"worker timed out after {timeout} s (hang?)",
                    )
                )
            except subprocess.CalledProcessError as e:
                records.append(
                    dict(
                        scene=name,
                        scheme=scheme,
                        setting="(whole group)",
                        error=f"worker failed: {e}",
                    )
                )
            finally:
                pathlib.Path(path).unlink(missing_ok=True)
        records += seed_rows(name)
    elapsed = time.perf_counter() - t_start
    old = _bench.RESULTS / f"{out_prefix}.jsonl"
    if merge and old.exists():  # --scenes X: replace those scenes' rows, keep the others
        kept = [r for r in _bench.read_jsonl(old) if r.get("scene") not in scene_names]
        order = list(dict.fromkeys(r["scene"] for r in kept + records))
        records = sorted(kept + records, key=lambda r: order.index(r["scene"]))
    write(records, elapsed, out_prefix)
    return records


def write(records, elapsed, out_prefix):
    rows = []
    for rec in records:
        kind = "seed" if rec.get("seed") else rec["scheme"]
        if "error" in rec:
            rows.append(
                (
                    rec["scene"],
                    kind,
                    rec["setting"],
                    "-",
                    "-",
                    "-",
                    "-",
                    "-",
                    "EXCEPTION " + rec["error"][:90],
                    "-",
                )
            )
        else:
            cpu = rec.get("cpu_s", float("nan")) * 1e3
            rows.append(
                (
                    rec["scene"],
                    kind,
                    rec["setting"],
                    rec.get("time_evaluation", "-"),
                    rec["compile_s"],
                    rec["warm_s"] * 1e3,
                    cpu,
                    rec["err"],
                    rec["verdict"],
                    rec["ref"][:60],
                )
            )
    headers = [
        "scene",
        "scheme",
        "setting",
        "time",
        "compile s",
        "warm ms",
        "cpu ms",
        "max|r-r_ref|/L",
        "verdict",
        "reference",
    ]
    md = _bench.md_table(rows, headers)
    _bench.RESULTS.mkdir(exist_ok=True)
    note = f"\n\nMachine: {_bench.machine_note()}. Script wall time {elapsed:.0f} s.\n"
    (_bench.RESULTS / f"{out_prefix}.md").write_text(md + note)
    _bench.write_jsonl(_bench.RESULTS / f"{out_prefix}.jsonl", records)
    plot(records, _bench.RESULTS / f"{out_prefix}.png")
    print(md + note)


def plot(records, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), sharey=True)
    names = sorted({r["scene"] for r in records})
    colors = dict(zip(names, plt.cm.tab10.colors))
    for ax, scheme in zip(axes, ("continuous", "prefix")):
        for r in records:
            if r.get("scheme") != scheme or "error" in r or not np.isfinite(r.get("err", np.nan)):
                continue
            seed = r["setting"].startswith("seed")
            shape = "s" if r.get("time_evaluation") == "direct" else "o"
            marker = "*" if seed else (shape if r["ok"] else "x")
            err = max(r["err"], 1e-16)
            ax.loglog(
                r["warm_s"],
                err,
                marker,
                color=colors[r["scene"]],
                ms=12 if seed else 7,
                mfc="none" if (not seed and not r["ok"]) else None,
            )
        ax.axhline(1e-12, color="0.6", ls="--", lw=0.8)
        ax.set_title(f"{scheme} scheme (600 points x 368 frames)")
        ax.set_xlabel("warm wall time per scene [s]")
    axes[0].set_ylabel("max |r - r_ref| / L")
    for n in names:
        axes[1].plot([], [], "o", color=colors[n], label=n)
    axes[1].plot([], [], "o", color="k", mfc="none", label="spectral time evaluation")
    axes[1].plot([], [], "s", color="k", mfc="none", label="direct time evaluation")
    axes[1].plot([], [], "*", color="k", ms=12, label="seed A.1 (extrapolated)")
    axes[1].plot([], [], "x", color="k", label="flagged invalid")
    axes[1].legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument(
        "--worker", nargs=3, metavar=("SCENE", "SCHEME", "OUT_JSON"), help=argparse.SUPPRESS
    )
    ap.add_argument("--full", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--default-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        name, scheme, out = a.worker
        recs = run_group(name, scheme, a.full, a.default_only)
        pathlib.Path(out).write_text(json.dumps(recs, default=str))
        return
    if a.quick:
        names = ["appendix", "appendix_literal"]
    else:
        names = a.scenes or [
            "uniform",
            "appendix",
            "appendix_literal",
            "taper",
            "sinusoidal",
            "antenna",
        ]
    # --quick writes work_precision_quick.*, never over the full results
    prefix = "work_precision_quick" if a.quick else "work_precision"
    run(names, full_names=FULL, out_prefix=prefix, merge=a.scenes is not None)


if __name__ == "__main__":
    main()
