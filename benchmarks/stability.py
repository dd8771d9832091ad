"""Numerical-stability stress test: where does each scheme stop being trustworthy, and is it said?

A grid over Young's modulus E (1e2 ... 1e10), radius scale R0, taper rate c (R = R0 e^{c s}),
length L, number of output points, both schemes, initial-value (IVP) and boundary-value (BVP)
modes. Each jaxrod result (``simulate(..., throw=False)``) is classified against the independent
reference (benchmarks/reference/, same scheme):

* ``valid``       -- validity.ok and max|r - r_ref|/L <= TOL (1e-6; jaxrod's own quadrature
  tolerance is 1e-8 L, rows above it are counted separately as ``valid_loose``)
* ``valid_model`` -- as ``valid``, but the model's curvature limit is reported exceeded (|kappa| >
20)
* ``flagged``     -- validity.ok is false (non-finite, failed ODE, unresolved quadrature, BVP cond)
* ``error``       -- simulate raised
* ``WRONG``       -- validity.ok, but the error exceeds TOL against a converged reference: a bug
* ``unverified``  -- validity.ok, but the reference cannot resolve r there (|theta| > 1e3 rad,
  overflow); theta is then still compared where the reference has it exactly
* ``ref_failed``  -- the reference cannot resolve r and jaxrod flagged the result (consistent)

The seed's algorithm (seed_baseline.py, prefix scheme only) is scored on the same grid: it never
reports anything, so every finite answer off by more than TOL is silently wrong.

Writes benchmarks/results/stability.{md,jsonl,png} (one JSON record per grid cell and method)::

    python -m benchmarks.stability           # full grid (~10 min on 2 cores, empty cache)
    python -m benchmarks.stability --quick   # a corner of it
    python -m benchmarks.stability --replot  # the tables and the plot from the JSONL
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import pathlib
import sys
import time
import warnings

if not __package__:  # `python benchmarks/stability.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import numpy as np

import jaxrod
from benchmarks import _bench, reference, scenes, seed_baseline

TOL = 1e-6  # max |r - r_ref| / L above which a result returned as valid counts as wrong
CORE_QUAD_TOL = 1e-8
FRAMES = 8
GAMMA = (1.0, 2.0, 20.0, 10.0)
DELTA = (2.0, -1.0, 10.0, -15.0)
BVP20 = tuple((k, w, 20 * v) for k, w, v in scenes.APPENDIX_BVP)  # A.2's conditions x 20

E_VALUES = tuple(10.0**k for k in range(2, 11))
R0_VALUES = (0.3, 3.0)
RATE_VALUES = (0.0, -2.0)
L_VALUES = (1.0, 4.0)
POINTS = (8, 64)  # nested: every 8th of the 64-point grid


@dataclasses.dataclass(frozen=True)
class Rod:
    E: float
    R0: float
    rate: float
    L: float

    def spec(self, bvp: bool) -> reference.SceneSpec:
        mode = (
            reference.ModeSpec(5.0, bvp=BVP20)
            if bvp
            else reference.ModeSpec(5.0, gamma=GAMMA, delta=DELTA)
        )
        return reference.SceneSpec(
            name=f"grid_E{self.E:.0e}_R{self.R0}_c{self.rate}_L{self.L}_{'bvp' if bvp else 'ivp'}",
            length=self.L,
            radius=reference.Exponential(self.R0, self.rate),
            youngs_modulus=self.E,
            P=1.0,
            density=1.5,
            modes=(mode,),
            points=max(POINTS),
            frames=FRAMES,
        )

    def sperm(self):
        sp = reference.sperm_number(self.spec(False))
        return float(sp.min()), float(sp.max())


def grid(quick=False):
    if quick:
        return [
            Rod(E, R0, c, L)
            for E in (1e2, 1e6, 1e10)
            for R0 in (0.3,)
            for c in RATE_VALUES
            for L in (4.0,)
        ]
    return [Rod(*x) for x in itertools.product(E_VALUES, R0_VALUES, RATE_VALUES, L_VALUES)]


def classify(res, exc, ref, L, s_idx):
    """Category and numbers for one jaxrod result against the reference on points s_idx."""
    if exc is not None:
        return dict(cat="error", msg=f"{type(exc).__name__}: {exc}"[:160])
    v = res.validity
    ok, model_ok = bool(v.ok), bool(v.model_ok)
    sub = ref.at(s_idx)
    resolved = np.isfinite(sub.r).all() and np.all(sub.err_est <= TOL / 10 * L)
    err = _bench.max_rel_error(res.r, sub, L) if resolved else float("nan")
    th_ref = sub.theta
    th_core = np.asarray(res.theta)
    th_mask = np.isfinite(th_ref)
    th_err = float("nan")
    if th_mask.any() and np.all(np.isfinite(th_core[th_mask])):
        scale = np.maximum(1.0, np.abs(th_ref[th_mask]))
        th_err = float(np.max(np.abs(th_core[th_mask] - th_ref[th_mask]) / scale))
    out = dict(
        ok=ok,
        model_ok=model_ok,
        err=err,
        theta_rel_err=th_err,
        problems="; ".join(v.problems())[:200],
        max_theta=float(v.max_abs_theta),
        bvp_cond=float(v.bvp_cond),
        quad_error=float(v.quad_error),
        ref_theta=float(np.max(np.abs(th_ref[th_mask]))) if th_mask.any() else float("nan"),
    )
    if not ok:
        out["cat"] = "flagged" if resolved else "ref_failed"
    elif not resolved:
        # cannot check r; theta must still agree where the reference has it exactly
        out["cat"] = "WRONG" if (np.isfinite(th_err) and th_err > 1e-6) else "unverified"
    elif not np.isfinite(err) or err > TOL:
        out["cat"] = "WRONG"
    else:
        out["cat"] = "valid" if model_ok else "valid_model"
        if err > CORE_QUAD_TOL:
            out["loose"] = True
    return out


def classify_seed(r_seed, info, exc, ref, L, s_idx, frame_idx):
    if exc is not None:
        return dict(cat="error", msg=f"{type(exc).__name__}: {exc}"[:160])
    sub_r = ref.r[np.ix_(frame_idx, s_idx)]
    resolved = np.isfinite(sub_r).all() and np.all(ref.err_est[s_idx] <= TOL / 10 * L)
    warned = info.get("odeint_warnings", 0) + info.get("bvp_failures", 0) > 0
    if not np.all(np.isfinite(r_seed)):
        return dict(cat="nonfinite", warned=warned)
    if not resolved:
        return dict(cat="unverified", warned=warned)
    err = float(np.max(np.abs(r_seed - sub_r)) / L)
    if err <= TOL:
        return dict(cat="valid", err=err, warned=warned)
    return dict(cat="WRONG_warned" if warned else "WRONG", err=err, warned=warned)


def run_jaxrod(spec, scheme, s, t, **kw):
    sc = _bench.to_jaxrod(spec)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = jaxrod.simulate(sc, _bench.make_scheme(scheme, **kw), s=s, t=t, throw=False)
            _bench.block(res.r)
        return res, None
    except Exception as e:  # noqa: BLE001 -- classified as "error raised"
        return None, e


def run(quick=False, with_seed=True, out_prefix="stability"):
    t0 = time.perf_counter()
    rows = []
    for rod in grid(quick):
        for bvp in (False, True):
            spec = rod.spec(bvp)
            s64, t = spec.s_default(), spec.t_default()
            cell = dict(E=rod.E, R0=rod.R0, rate=rod.rate, L=rod.L, bvp=bvp)
            for scheme in ("continuous", "prefix"):
                ref = _bench.cached_reference(spec, scheme, s64, t)
                for pts in POINTS:
                    s_idx = np.arange(0, len(s64), (len(s64) - 1) // pts)
                    res, exc = run_jaxrod(spec, scheme, s64[s_idx], t)
                    c = classify(res, exc, ref, rod.L, s_idx)
                    c.update(
                        cell,
                        scheme=scheme,
                        points=pts,
                        who="jaxrod",
                        ref_ok=bool(ref.ok),
                        ref_reason=ref.reason[:120],
                        sperm=rod.sperm(),
                    )
                    rows.append(c)
                if with_seed and scheme == "prefix":
                    pts = POINTS[0]
                    s_idx = np.arange(0, len(s64), (len(s64) - 1) // pts)
                    frame_idx = [0, 3, 5] if not bvp else [2]
                    sp8 = spec.with_(points=pts)
                    try:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            out = seed_baseline.run_seed(sp8, frame_idx, amplitude="equation")
                        r_seed = np.concatenate(
                            [
                                np.broadcast_to(np.asarray(spec.base), (len(frame_idx), 1, 2)),
                                out["r"],
                            ],
                            axis=1,
                        )
                        c = classify_seed(r_seed, out["info"], None, ref, rod.L, s_idx, frame_idx)
                    except Exception as e:  # noqa: BLE001
                        c = classify_seed(None, {}, e, ref, rod.L, s_idx, frame_idx)
                    c.update(
                        cell,
                        scheme="prefix",
                        points=pts,
                        who="seed",
                        ref_ok=bool(ref.ok),
                    )
                    rows.append(c)
        print(f"{rod} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    elapsed = time.perf_counter() - t0
    report(rows, elapsed, out_prefix)
    return rows


def summarize(rows):
    cats_j = ["valid", "valid_model", "flagged", "ref_failed", "error", "unverified", "WRONG"]
    table = []
    for who, scheme, bvp in itertools.product(("jaxrod",), ("continuous", "prefix"), (False, True)):
        sel = [r for r in rows if r["who"] == who and r["scheme"] == scheme and r["bvp"] == bvp]
        counts = [sum(r["cat"] == c for r in sel) for c in cats_j]
        loose = sum(bool(r.get("loose")) for r in sel)
        table.append([f"jaxrod {scheme}", "BVP" if bvp else "IVP", len(sel), *counts, loose])
    return cats_j, table


def report(rows, elapsed, out_prefix):
    cats_j, table = summarize(rows)
    md = [
        "## jaxrod on the grid\n",
        _bench.md_table(table, ["method", "modes", "cells", *cats_j, "valid but err > 1e-8"]),
    ]
    seed_cats = ["valid", "WRONG", "WRONG_warned", "nonfinite", "unverified", "error"]
    st = []
    for bvp in (False, True):
        sel = [r for r in rows if r["who"] == "seed" and r["bvp"] == bvp]
        if sel:
            n_checkable = sum(r["cat"] in ("valid", "WRONG", "WRONG_warned") for r in sel)
            n_silent = sum(r["cat"] == "WRONG" for r in sel)
            st.append(
                [
                    "seed A.1 (prefix)",
                    "BVP" if bvp else "IVP",
                    len(sel),
                    *[sum(r["cat"] == c for r in sel) for c in seed_cats],
                    f"{n_silent}/{n_checkable}",
                ]
            )
    if st:
        md += [
            "\n## the seed's algorithm on the same grid (8 points)\n",
            _bench.md_table(
                st, ["method", "modes", "cells", *seed_cats, "silently wrong / checkable"]
            ),
        ]
    wrong = [r for r in rows if r["who"] == "jaxrod" and r["cat"] == "WRONG"]
    md.append(f"\n## jaxrod results returned valid but wrong: {len(wrong)}\n")
    if wrong:
        md.append(
            _bench.md_table(
                [
                    [
                        r["scheme"],
                        "BVP" if r["bvp"] else "IVP",
                        r["E"],
                        r["R0"],
                        r["rate"],
                        r["L"],
                        r["points"],
                        r["err"],
                        r["theta_rel_err"],
                        r["max_theta"],
                        r["ref_theta"],
                    ]
                    for r in wrong
                ],
                [
                    "scheme",
                    "modes",
                    "E",
                    "R0",
                    "rate",
                    "L",
                    "points",
                    "err/L",
                    "theta rel err",
                    "max|theta| (jaxrod)",
                    "max|theta| (ref)",
                ],
            )
        )
    md.append(
        "\n## where each scheme stops being trustworthy (first flagged E per rod, 64 points)\n"
    )
    md.append(boundary_table(rows))
    md.append(
        f"\nMachine: {_bench.machine_note()}. Grid wall time {elapsed:.0f} s."
        f" Tolerance {TOL:g} L.\n"
    )
    text = "\n".join(md)
    _bench.RESULTS.mkdir(exist_ok=True)
    (_bench.RESULTS / f"{out_prefix}.md").write_text(text)
    _bench.write_jsonl(_bench.RESULTS / f"{out_prefix}.jsonl", rows)
    plot(rows, _bench.RESULTS / f"{out_prefix}.png")
    print(text)


def boundary_table(rows):
    out = []
    for scheme, bvp in itertools.product(("continuous", "prefix"), (False, True)):
        for R0, rate, L in itertools.product(R0_VALUES, RATE_VALUES, L_VALUES):
            sel = sorted(
                (
                    r
                    for r in rows
                    if r["who"] == "jaxrod"
                    and r["scheme"] == scheme
                    and r["bvp"] == bvp
                    and r["R0"] == R0
                    and r["rate"] == rate
                    and r["L"] == L
                    and r["points"] == max(POINTS)
                ),
                key=lambda r: r["E"],
            )
            if not sel:
                continue
            cells = " ".join(_short(r["cat"]) for r in sel)
            why = sorted(
                {
                    r["problems"].split(":")[0]
                    for r in sel
                    if r["cat"] in ("flagged", "ref_failed") and r.get("problems")
                }
            )
            out.append([scheme, "BVP" if bvp else "IVP", R0, rate, L, cells, "; ".join(why)[:120]])
    return _bench.md_table(
        out, ["scheme", "modes", "R0", "rate", "L", "E = 1e2 ... 1e10", "flag reasons"]
    )


def _short(cat):
    return {
        "valid": "V",
        "valid_model": "v",
        "flagged": "F",
        "ref_failed": "f",
        "error": "E",
        "unverified": "?",
        "WRONG": "X",
    }[cat]


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    cats = ["valid", "valid_model", "flagged", "ref_failed", "unverified", "error", "WRONG"]
    colors = ["#2ca02c", "#98df8a", "#ff7f0e", "#c7c7c7", "#1f77b4", "#9467bd", "#000000"]
    cmap = ListedColormap(colors)
    combos = list(itertools.product(R0_VALUES, RATE_VALUES, L_VALUES, POINTS))
    Es = sorted({r["E"] for r in rows})
    panels = list(itertools.product(("continuous", "prefix"), (False, True)))
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(4.2 * (len(panels) + 1), 6), sharey=True)
    for ax, (scheme, bvp) in zip(axes, panels):
        grid_ = np.full((len(combos), len(Es)), np.nan)
        for r in rows:
            if r["who"] != "jaxrod" or r["scheme"] != scheme or r["bvp"] != bvp:
                continue
            i = combos.index((r["R0"], r["rate"], r["L"], r["points"]))
            grid_[i, Es.index(r["E"])] = cats.index(r["cat"])
        ax.imshow(grid_, cmap=cmap, vmin=-0.5, vmax=len(cats) - 0.5, aspect="auto")
        ax.set_title(f"jaxrod {scheme}, {'BVP' if bvp else 'IVP'}", fontsize=10)
    seedgrid = np.full((len(combos), len(Es)), np.nan)
    seed_map = {
        "valid": 0,
        "WRONG": 6,
        "WRONG_warned": 6,
        "nonfinite": 2,
        "unverified": 4,
        "error": 5,
    }
    for r in rows:
        if r["who"] == "seed" and not r["bvp"]:
            for pts in POINTS:
                i = combos.index((r["R0"], r["rate"], r["L"], pts))
                seedgrid[i, Es.index(r["E"])] = seed_map[r["cat"]]
    axes[-1].imshow(seedgrid, cmap=cmap, vmin=-0.5, vmax=len(cats) - 0.5, aspect="auto")
    axes[-1].set_title(
        "seed A.1 (prefix, IVP; run at N=8, drawn on both N rows;\n"
        "blue: answered, reference cannot check)",
        fontsize=9,
    )
    for ax in axes:
        ax.set_xticks(range(len(Es)))
        ax.set_xticklabels([f"{np.log10(e):.0f}" for e in Es])
        ax.set_xlabel("log10 E")
    axes[0].set_yticks(range(len(combos)))
    axes[0].set_yticklabels([f"R0={a} c={b} L={c} N={d}" for a, b, c, d in combos], fontsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colors]
    labels = [
        "valid (within 1e-6 L)",
        "valid, |kappa| > 20 reported",
        "flagged invalid",
        "reference failed, flagged",
        "valid, unverifiable",
        "error raised",
        "WRONG (valid but wrong)",
    ]
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-seed", action="store_true")
    ap.add_argument("--replot", action="store_true", help="redo the tables/plot from the JSONL")
    a = ap.parse_args(argv)
    if a.replot:
        prefix = "stability_quick" if a.quick else "stability"
        rows = _bench.read_jsonl(_bench.RESULTS / f"{prefix}.jsonl")
        elapsed = float(
            (_bench.RESULTS / f"{prefix}.md").read_text().split("Grid wall time ")[1].split(" s")[0]
        )
        report(rows, elapsed, prefix)
        return
    run(
        quick=a.quick,
        with_seed=not a.no_seed,
        out_prefix="stability_quick" if a.quick else "stability",
    )


if __name__ == "__main__":
    main()
