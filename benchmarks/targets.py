"""The issue's targets, each measured (never asserted in a timed test):

1. continuous scheme, full seed scene (appendix, 601 x 368): <= 10 ms warm at max error <= 1e-9 L
2. prefix scheme, same size: <= 50 ms at the same error (on ``appendix_literal``, the seed's own B',
   where the prefix scheme is valid; on the consistent-B' appendix rod it is flagged invalid)
3. >= 1000x faster than the seed's A.1 algorithm at equal or better error
4. reverse-mode gradient of a tip-path loss <= 5x the forward time
5. ``python -m jaxrod_cli simulate PRESET`` <= 5 s from a cold start with JAX's persistent cache

1-3 are read from benchmarks/results/work_precision.jsonl (run work_precision first); 4-5 are
measured here. Writes benchmarks/results/targets.{md,jsonl}::

    python -m benchmarks.targets
    python -m benchmarks.targets --skip-cli
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

if not __package__:  # `python benchmarks/targets.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxrod
from benchmarks import _bench, scenes


def best_at(records, scene, scheme, max_err):
    """Fastest valid jaxrod setting with error <= max_err."""
    ok = [
        r
        for r in records
        if r.get("scene") == scene
        and r.get("scheme") == scheme
        and not r.get("seed")
        and "error" not in r
        and r.get("ok")
        and r["err"] <= max_err
    ]
    return min(ok, key=lambda r: r["warm_s"]) if ok else None


def default_row(records, scene, scheme):
    for r in records:
        if (
            r.get("scene") == scene
            and r.get("scheme") == scheme
            and str(r.get("setting", "")).startswith("default")
        ):
            return r
    return None


def speed_targets(records):
    rows = []
    for n, (scene, scheme, limit) in enumerate(
        [
            ("appendix", "continuous", 0.010),
            ("appendix_literal", "prefix", 0.050),
            ("appendix_literal", "continuous", 0.010),
        ]
    ):
        d = default_row(records, scene, scheme)
        b = best_at(records, scene, scheme, 1e-9)
        for label, r in (("default", d), ("fastest at <= 1e-9 L", b)):
            if r is None or "error" in r:
                rows.append(
                    [
                        f"{scheme} {'<=' if True else ''}{limit * 1e3:.0f} ms",
                        scene,
                        label,
                        "-",
                        "-",
                        "-",
                        "no run",
                    ]
                )
                continue
            met = r.get("ok") and r["err"] <= 1e-9 and r["warm_s"] <= limit
            rows.append(
                [
                    f"{scheme} <= {limit * 1e3:.0f} ms at <= 1e-9 L",
                    scene,
                    f"{label}: {r['setting']}",
                    r["warm_s"] * 1e3,
                    r["err"],
                    r.get("verdict", ""),
                    "MET" if met else "missed",
                ]
            )
    # 1000x against the seed at equal or better error (same scheme: prefix; same amplitude)
    for r in records:
        if not r.get("seed") or not np.isfinite(r.get("err", np.nan)):
            continue
        cands = [
            q
            for q in records
            if q.get("scene") == r["scene"]
            and q.get("scheme") == "prefix"
            and not q.get("seed")
            and "error" not in q
            and q.get("ok")
            and q["err"] <= r["err"]
        ]
        if r.get("amplitude") != "equation":
            cands = []  # jaxrod rows use the equation amplitude
        if cands:
            q = min(cands, key=lambda q: q["warm_s"])
            ratio = r["warm_s"] / q["warm_s"]
            rows.append(
                [
                    "prefix >= 1000x seed at equal/better error",
                    r["scene"],
                    f"{q['setting']} vs seed",
                    q["warm_s"] * 1e3,
                    q["err"],
                    f"seed {r['warm_s']:.1f} s at {r['err']:.1e}; x{ratio:.0f}",
                    "MET" if ratio >= 1000 else "missed",
                ]
            )
        else:
            rows.append(
                [
                    "prefix >= 1000x seed at equal/better error",
                    r["scene"],
                    f"seed ({r.get('amplitude')})",
                    r["warm_s"] * 1e3,
                    r["err"],
                    "no valid jaxrod prefix row to compare",
                    "-",
                ]
            )
    return rows


def gradient_target(name="appendix", scheme="continuous", repeats=7):
    """Forward and reverse-mode gradient of L(scene) = mean_t |tip(t) - tip_target(t)|^2."""
    spec = scenes.get(name)
    sc = _bench.to_jaxrod(spec)
    s, t = spec.s_default(), spec.t_default()
    probe = jaxrod.simulate(sc, scheme=scheme, s=s, t=t, outputs=("tip",), throw=False)
    panels = int(probe.validity.quad_panels)
    target = np.asarray(
        jaxrod.simulate(
            eqx.tree_at(lambda x: x.rod.youngs_modulus, sc, sc.rod.youngs_modulus * 1.1),
            scheme=scheme,
            s=s,
            t=t,
            outputs=("tip",),
            throw=False,
        ).tip
    )

    def loss(scene):
        res = jaxrod.simulate(
            scene,
            _bench.make_scheme(scheme, quad_panels=panels),
            s=s,
            t=t,
            outputs=("tip",),
            throw=False,
        )
        return jnp.mean(jnp.sum((res.tip - target) ** 2, axis=-1))

    fwd = eqx.filter_jit(loss)
    grad = eqx.filter_jit(eqx.filter_grad(loss))
    vg = eqx.filter_jit(eqx.filter_value_and_grad(loss))
    f_first, f_warm, _, val, _ = _bench.timed(lambda: fwd(sc), repeats)
    g_first, g_warm, _, g, _ = _bench.timed(lambda: grad(sc), repeats)
    v_first, v_warm, _, _, _ = _bench.timed(lambda: vg(sc), repeats)
    pub_first, pub_warm, _, _, _ = _bench.timed(
        lambda: jaxrod.simulate(sc, scheme=scheme, s=s, t=t, outputs=("tip",), throw=False).tip,
        repeats,
    )
    # a finite-difference check of one component (E), so the timed gradient is the right one
    gE = float(g.rod.youngs_modulus)
    h = 1e-6 * float(sc.rod.youngs_modulus)
    lp = float(fwd(eqx.tree_at(lambda x: x.rod.youngs_modulus, sc, sc.rod.youngs_modulus + h)))
    lm = float(fwd(eqx.tree_at(lambda x: x.rod.youngs_modulus, sc, sc.rod.youngs_modulus - h)))
    fd = (lp - lm) / (2 * h)
    n_leaves = sum(x.size for x in jax.tree_util.tree_leaves(eqx.filter(g, eqx.is_inexact_array)))
    return dict(
        scene=name,
        scheme=scheme,
        fwd_ms=f_warm * 1e3,
        grad_ms=g_warm * 1e3,
        vg_ms=v_warm * 1e3,
        public_tip_ms=pub_warm * 1e3,
        ratio=g_warm / f_warm,
        vg_ratio=v_warm / f_warm,
        fwd_compile_s=f_first - f_warm,
        grad_compile_s=g_first - g_warm,
        dloss_dE=gE,
        fd_dE=fd,
        fd_rel=abs(gE - fd) / max(abs(fd), 1e-300),
        n_grad_leaves=n_leaves,
        loss=float(val),
    )


def cli_target(preset="appendix", runs=3):
    """Wall time of `python -m jaxrod_cli simulate PRESET` in fresh processes sharing one persistent
    compilation cache: run 1 fills it (cold), later runs read it."""
    root = pathlib.Path(__file__).resolve().parents[1]
    cache = tempfile.mkdtemp(prefix="jaxrod_cc_")
    env = dict(os.environ)
    env.update(
        JAX_COMPILATION_CACHE_DIR=cache,
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
        JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
        PYTHONPATH=str(root) + os.pathsep + env.get("PYTHONPATH", ""),
    )
    out = []
    cmd = [sys.executable, "-m", "jaxrod_cli", "simulate", preset]
    for i in range(runs):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=root, capture_output=True, text=True, timeout=300)
        out.append(
            dict(
                run=i + 1,
                seconds=time.perf_counter() - t0,
                rc=p.returncode,
                tail=(p.stdout + p.stderr).strip().splitlines()[-1:]
                if (p.stdout or p.stderr)
                else [],
            )
        )
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "import jax; import jaxrod"], env=env, cwd=root, check=True
    )
    imp = time.perf_counter() - t0
    files = sum(1 for _ in pathlib.Path(cache).rglob("*") if _.is_file())
    return dict(preset=preset, runs=out, import_s=imp, cache_files=files, cmd=" ".join(cmd[1:]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-cli", action="store_true")
    a = ap.parse_args(argv)
    md = []
    wp = _bench.RESULTS / "work_precision.jsonl"
    if wp.exists():
        rows = speed_targets(_bench.read_jsonl(wp))
        md += [
            "## speed and accuracy targets (from results/work_precision.jsonl)\n",
            _bench.md_table(
                rows,
                [
                    "target",
                    "scene",
                    "setting",
                    "warm ms",
                    "max err / L",
                    "verdict / note",
                    "result",
                ],
            ),
        ]
    grads = [
        gradient_target("appendix", "continuous"),
        gradient_target("appendix_literal", "prefix"),
    ]
    md += [
        "\n## reverse-mode gradient of a tip-path loss (target: <= 5x forward)\n",
        _bench.md_table(
            [
                [
                    g["scene"],
                    g["scheme"],
                    g["fwd_ms"],
                    g["grad_ms"],
                    g["ratio"],
                    g["vg_ratio"],
                    g["public_tip_ms"],
                    g["n_grad_leaves"],
                    g["fd_rel"],
                    "MET" if g["ratio"] <= 5 else "missed",
                ]
                for g in grads
            ],
            [
                "scene",
                "scheme",
                "forward ms (jit)",
                "grad ms (jit)",
                "grad/forward",
                "value_and_grad/forward",
                "public simulate(tip) ms",
                "grad entries",
                "dL/dE vs central FD (rel)",
                "result",
            ],
        ),
    ]
    if not a.skip_cli:
        cli = cli_target()
        md += [
            "\n## cold-start CLI (target: <= 5 s with the persistent compilation cache)\n\n"
            f"`python {cli['cmd']}` in"
            " fresh processes sharing one `JAX_COMPILATION_CACHE_DIR` (min compile time 0):\n",
            _bench.md_table(
                [
                    [
                        r["run"],
                        "cold (cache empty)" if r["run"] == 1 else "cold process, warm cache",
                        r["seconds"],
                        r["rc"],
                        "MET" if r["seconds"] <= 5 and r["run"] > 1 else "-",
                    ]
                    for r in cli["runs"]
                ],
                ["run", "state", "wall s", "exit", "result"],
            ),
            f"\n`import jax; import jaxrod` alone: {cli['import_s']:.2f} s; cache entries"
            f" written: {cli['cache_files']}.\n",
        ]
    md.append(f"\nMachine: {_bench.machine_note()}.\n")
    text = "\n".join(md)
    _bench.RESULTS.mkdir(exist_ok=True)
    (_bench.RESULTS / "targets.md").write_text(text)
    records = [dict(target="gradient", **g) for g in grads]
    if not a.skip_cli:
        records.append(dict(target="cli", **cli))
    _bench.write_jsonl(_bench.RESULTS / "targets.jsonl", records)
    print(text)


if __name__ == "__main__":
    main()
