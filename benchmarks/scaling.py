"""Scaling (time and XLA-planned peak memory against points, frames and modes), where the time goes,
and the "skip what a scene doesn't need" checks.

Times here are of the compiled computation (``jax.jit`` around ``simulate`` with the panel count the
public call chose), so they show how the work scales; the public ``simulate`` adds a host overhead
(input checks, the automatic panel choice), measured separately. Peak memory is XLA's buffer
assignment for the compiled program (arguments + outputs + temporaries, from
``compiled.memory_analysis()``); transcendental counts come from ``compiled.cost_analysis()``.

Writes benchmarks/results/scaling.{md,jsonl,png} (one JSON record per table row, `table` naming
the table)::

    python -m benchmarks.scaling
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

if not __package__:  # `python benchmarks/scaling.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import equinox as eqx
import jax
import numpy as np

import jaxrod
from benchmarks import _bench, scenes

BASE = "appendix_literal"  # valid in both schemes
PROFILE_HEADERS = ["part", "ms", "note"]
SKIP_HEADERS = ["check", "scheme", "case", "ms", "evidence"]


def compiled_run(sc, scheme, s, t, outputs=("r",), **kw):
    """(compiled fn, args, panels): jit(simulate) on the array leaves of the scene."""
    probe = jaxrod.simulate(
        sc, _bench.make_scheme(scheme, **kw), s=s, t=t, outputs=outputs, throw=False
    )
    panels = int(probe.validity.quad_panels)
    fixed = _bench.make_scheme(scheme, **{**kw, "quad_panels": panels})
    dyn, static = eqx.partition(sc, eqx.is_array)

    def f(dyn):
        res = jaxrod.simulate(
            eqx.combine(dyn, static), fixed, s=s, t=t, outputs=outputs, throw=False
        )
        return [getattr(res, o) for o in outputs], res.validity.ok

    t0 = time.perf_counter()
    compiled = jax.jit(f).lower(dyn).compile()
    compile_s = time.perf_counter() - t0
    return compiled, dyn, panels, compile_s, probe


def measure(
    spec, scheme, points=None, frames=None, outputs=("r",), repeats=5, with_error=True, **kw
):
    spec = spec.with_(points=points or spec.points, frames=frames or spec.frames)
    sc = _bench.to_jaxrod(spec)
    s, t = spec.s_default(), spec.t_default()
    compiled, dyn, panels, compile_s, probe = compiled_run(sc, scheme, s, t, outputs, **kw)
    _, warm, samples, out, _ = _bench.timed(lambda: compiled(dyn), repeats)
    mem = compiled.memory_analysis()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    peak = mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes
    err = float("nan")
    if with_error and "r" in outputs:
        ref = _bench.cached_reference(spec, scheme, s, t)
        err = _bench.max_rel_error(out[0][0], ref, spec.length)
    return dict(
        scene=spec.name,
        scheme=scheme,
        points=spec.points,
        frames=spec.frames,
        modes=len(spec.modes),
        outputs=list(outputs),
        panels=panels,
        compile_s=compile_s,
        warm_s=warm,
        peak_mb=peak / 2**20,
        temp_mb=mem.temp_size_in_bytes / 2**20,
        transcendentals=float(cost.get("transcendentals", np.nan)),
        flops=float(cost.get("flops", np.nan)),
        err=err,
        ok=bool(out[1]),
        ode_steps=int(np.max(np.asarray(probe.validity.ode_steps))),
    )


def scaling(quick=False):
    spec = scenes.get(BASE)
    rows = []
    pts = (150, 600, 2400) if not quick else (150, 600)
    frs = (92, 368, 1472) if not quick else (92, 368)
    for scheme in ("continuous", "prefix"):
        for p in pts:
            rows.append(
                dict(
                    measure(
                        spec, scheme, points=p, with_error=(scheme == "continuous" or p <= 600)
                    ),
                    axis="points",
                )
            )
            print(rows[-1], flush=True)
        for f in frs:
            if f == 368:
                continue
            rows.append(
                dict(
                    measure(
                        spec, scheme, frames=f, with_error=(f <= 368 or scheme == "continuous")
                    ),
                    axis="frames",
                )
            )
            print(rows[-1], flush=True)
        for k in (2, 4):
            rows.append(
                dict(
                    measure(scenes.multimode(spec, k), scheme, with_error=(scheme == "continuous")),
                    axis="modes",
                )
            )
            print(rows[-1], flush=True)
    return rows


def where_time_goes(spec_name="appendix", scheme="continuous"):
    """Break one seed-size run down: host overhead, ODE, theta, quadrature."""
    spec = scenes.get(spec_name)
    sc = _bench.to_jaxrod(spec)
    s, t = spec.s_default(), spec.t_default()
    rows = []
    _, pub, _, _, _ = _bench.timed(lambda: jaxrod.simulate(sc, scheme=scheme, throw=False).r)
    rows.append(["public simulate(), all outputs", pub * 1e3, ""])
    for outputs, label in [
        (("r", "theta", "kappa", "tip"), "compiled, all outputs"),
        (("r",), "compiled, r only"),
        (("theta",), "compiled, theta only (ODE + theta, no quadrature)"),
        (("tip",), "compiled, tip only"),
    ]:
        compiled, dyn, panels, _, probe = compiled_run(sc, scheme, s, t, outputs)
        _, w, _, _, _ = _bench.timed(lambda: compiled(dyn))
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        rows.append(
            [
                label,
                w * 1e3,
                f"{cost.get('transcendentals', 0):.3g} transcendentals, panels {panels}",
            ]
        )
    compiled, dyn, _, _, probe = compiled_run(sc, scheme, s, t[:1], ("theta",))
    _, w, _, _, _ = _bench.timed(lambda: compiled(dyn))
    rows.append(
        [
            "compiled, theta only, 1 frame (~ the ODE solve alone)",
            w * 1e3,
            f"{int(np.max(np.asarray(probe.validity.ode_steps)))} ODE steps",
        ]
    )
    # host side: the input checks alone
    _, w, _, _, _ = _bench.timed(lambda: jaxrod.check_structure(sc, np.asarray(s)) or np.zeros(1))
    rows.append(["host: input checks (check_structure)", w * 1e3, ""])
    return rows


def skip_checks():
    """Measurements for "skip what a scene doesn't need"."""
    out = []
    spec = scenes.get(BASE)
    sc = _bench.to_jaxrod(spec)
    s = spec.s_default()
    # 1. the ODE is solved once per scene, not per frame: ODE steps and time against frames
    for scheme in ("continuous", "prefix"):
        for f in (1, 368, 2944):
            t = np.linspace(0, 5, f)
            _, w, _, r, _ = _bench.timed(
                lambda: jaxrod.simulate(sc, scheme=scheme, s=s, t=t, throw=False), 3
            )
            out.append(
                [
                    "ODE once per scene",
                    scheme,
                    f"{f} frames",
                    w * 1e3,
                    f"ODE steps {int(np.max(np.asarray(r.validity.ode_steps)))}",
                ]
            )
    # 2. tip-only requests skip the rest of the rod
    t = spec.t_default()
    for scheme in ("continuous", "prefix"):
        for outputs in (("r", "theta", "kappa", "tip"), ("tip",)):
            _, w, _, r, _ = _bench.timed(
                lambda: jaxrod.simulate(sc, scheme=scheme, s=s, t=t, outputs=outputs, throw=False),
                3,
            )
            ref = _bench.cached_reference(spec, scheme)
            tip_err = float(np.max(np.abs(np.asarray(r.tip) - ref.tip)) / spec.length)
            out.append(
                [
                    "tip only skips the rod",
                    scheme,
                    "+".join(outputs),
                    w * 1e3,
                    f"tip error {tip_err:.1e} L",
                ]
            )
    # 3. constant coefficients: does a uniform rod take the closed form (no ODE steps)?
    u = scenes.get("uniform")
    usc = _bench.to_jaxrod(u)
    for scheme in ("continuous", "prefix"):
        _, w, _, r, _ = _bench.timed(lambda: jaxrod.simulate(usc, scheme=scheme, throw=False), 3)
        ref = _bench.cached_reference(u, scheme)
        out.append(
            [
                "constant coefficients use the closed form",
                scheme,
                "uniform rod",
                w * 1e3,
                f"ODE steps {int(np.max(np.asarray(r.validity.ode_steps)))},"
                f" err {_bench.max_rel_error(r.r, ref, u.length):.1e} L",
            ]
        )
    # 4. repeated calls reuse compiled code (in-process; the CLI's persistent cache is in
    # targets.py)
    t0 = time.perf_counter()
    sc2 = eqx.tree_at(lambda x: x.rod.youngs_modulus, sc, sc.rod.youngs_modulus * 2)
    _bench.block(jaxrod.simulate(sc2, scheme="continuous", throw=False).r)
    out.append(
        [
            "new numbers, same structure: no recompile",
            "continuous",
            "E x 2",
            (time.perf_counter() - t0) * 1e3,
            "",
        ]
    )
    return out


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for j, axis in enumerate(("points", "frames", "modes")):
        for scheme, c in (("continuous", "C0"), ("prefix", "C1")):
            sel = sorted(
                (
                    r
                    for r in rows
                    if r["scheme"] == scheme
                    and (
                        r["axis"] == axis
                        or (r["points"] == 600 and r["frames"] == 368 and r["modes"] == 1)
                    )
                ),
                key=lambda r: r[axis],
            )
            x = [r[axis] for r in sel]
            axes[0, j].loglog(x, [r["warm_s"] * 1e3 for r in sel], "o-", color=c, label=scheme)
            axes[1, j].loglog(x, [r["peak_mb"] for r in sel], "o-", color=c, label=scheme)
        if len(x) > 1:
            xs = np.array([min(x), max(x)], float)
            axes[0, j].loglog(
                xs,
                axes[0, j].get_lines()[0].get_ydata()[0] * xs / xs[0],
                "k:",
                lw=0.8,
                label="linear",
            )
        axes[1, j].set_xlabel(axis)
    axes[0, 0].set_ylabel("compiled warm time [ms]")
    axes[1, 0].set_ylabel("XLA peak memory [MiB]")
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = scaling(a.quick)
    prof_c = where_time_goes("appendix", "continuous")
    prof_p = where_time_goes("appendix_literal", "prefix")
    skips = skip_checks()
    md = [
        "## scaling (compiled time, XLA peak memory; base scene appendix_literal,"
        " 600 points x 368 frames, 1 mode)\n",
        _bench.md_table(
            [
                [
                    r["axis"],
                    r["scheme"],
                    r["points"],
                    r["frames"],
                    r["modes"],
                    r["panels"],
                    r["warm_s"] * 1e3,
                    r["peak_mb"],
                    r["transcendentals"],
                    r["err"],
                    r["compile_s"],
                ]
                for r in rows
            ],
            [
                "varied",
                "scheme",
                "points",
                "frames",
                "modes",
                "panels",
                "warm ms",
                "peak MiB",
                "transcendentals",
                "max err / L",
                "compile s",
            ],
        ),
        "\n## where the time goes: appendix, continuous (seed size)\n",
        _bench.md_table(prof_c, PROFILE_HEADERS),
        "\n## where the time goes: appendix_literal, prefix (seed size)\n",
        _bench.md_table(prof_p, PROFILE_HEADERS),
        "\n## skip what a scene doesn't need\n",
        _bench.md_table(skips, SKIP_HEADERS),
        f"\nMachine: {_bench.machine_note()}. Wall time {time.perf_counter() - t0:.0f} s.\n",
    ]
    text = "\n".join(md)
    _bench.RESULTS.mkdir(exist_ok=True)
    (_bench.RESULTS / "scaling.md").write_text(text)
    records = [dict(table="scaling", **r) for r in rows]
    for table, part, headers in (
        ("profile_continuous", prof_c, PROFILE_HEADERS),
        ("profile_prefix", prof_p, PROFILE_HEADERS),
        ("skips", skips, SKIP_HEADERS),
    ):
        records += [dict(table=table, **dict(zip(headers, row, strict=True))) for row in part]
    _bench.write_jsonl(_bench.RESULTS / "scaling.jsonl", records)
    plot(rows, _bench.RESULTS / "scaling.png")
    print(text)


if __name__ == "__main__":
    main()
