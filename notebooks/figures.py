# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The seed's figures, regenerated
#
# One picture per figure preset (`jaxrod scenes`), each in both spatial schemes, with the metrics of
# the seed's Sections 5-7 and the validity report. A preset that leaves the model's validity says
# so in the table (the `validity` column), it is not hidden.
#
# Run as a script or a notebook. `JAXROD_FIGURES_SMALL=1` runs at reduced size (what CI does):
# fewer points and frames, and a subset of presets in the continuous scheme. Pictures go to
# `notebooks/figures/` (or `$JAXROD_FIGURES_DIR`).

# %%
import jax

jax.config.update("jax_enable_x64", True)

import math  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jaxrod.io as io  # noqa: E402
from jaxrod.pipeline import first_period_indices, frames_for_render, run_scene  # noqa: E402
from jaxrod.render import render_snapshots  # noqa: E402

SMALL = os.environ.get("JAXROD_FIGURES_SMALL", "") not in ("", "0")
OUT = Path(os.environ.get("JAXROD_FIGURES_DIR", Path("notebooks") / "figures"))
OUT.mkdir(parents=True, exist_ok=True)
POINTS, FRAMES = (40, 60) if SMALL else (None, None)
PRESETS = list(io.list_presets())
SCHEMES = ("prefix", "continuous")

# %% [markdown]
# ## Every preset, both schemes

# %%
rows = []
for name in PRESETS:
    base = io.read_scene(name).replace_solve(points=POINTS, frames=FRAMES)
    for scheme in SCHEMES:
        if SMALL and scheme == "continuous" and name not in ("appendix", "fig5.1", "fig6.3"):
            continue  # the continuous scheme compiles once per scene: CI runs three of them
        t0 = time.perf_counter()
        try:
            run = run_scene(base.replace_solve(scheme=scheme), intersections=not SMALL)
        except Exception as err:  # noqa: BLE001 - a failing preset is reported in the table
            rows.append({"preset": name, "scheme": scheme, "validity": f"ERROR: {err}"[:120]})
            print(f"{name:15s} {scheme:10s} ERROR {err!r}"[:200], flush=True)
            continue
        seconds = time.perf_counter() - t0
        v = run.result.validity
        m = run.metrics
        status = "valid" if bool(v.model_ok) else ("model-invalid" if bool(v.ok) else "INVALID")
        if m.get("self_intersection_frames"):
            status += f", crosses itself in {m['self_intersection_frames']} frames"
        picture = OUT / f"{name}-{scheme}.png"
        render_snapshots(picture, frames_for_render(run), first_period_indices(run), dpi=80)
        rows.append(
            {
                "preset": name,
                "scheme": scheme,
                "validity": status,
                "max abs theta": float(v.max_abs_theta),
                "max abs kappa": m["max_curvature"]["value"],
                "motion": m["motion"]["kind"],
                "tip distance / L": m["tip_distance_over_L"],
                "tip distance (until)": m.get("tip_distance_until"),
                "deviation / L": m.get("deviation", {}).get("fraction"),
                "seconds": seconds,
                "picture": picture.name,
            }
        )
        print(f"{name:15s} {scheme:10s} {status:40s} {seconds:6.1f} s", flush=True)


# %%
def fmt(x):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.4g}" if math.isfinite(x) else str(x)
    return str(x)


header = max((list(r) for r in rows), key=len)
table = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
table += ["| " + " | ".join(fmt(r.get(k)) for k in header) + " |" for r in rows]
print("\n".join(table))
(OUT / "table.md").write_text("\n".join(table) + "\n")

# %% [markdown]
# ## The seed's own numbers (Sections 5.2 and 7.1)
#
# See the README ("Reproducing the seed's numbers") for what each reading gives. The antenna's
# 18.270 is reproduced by the `fig6.1` preset as shipped (prefix scheme, appendix amplitude,
# B' term dropped, 368 frames on [0, 5]); the tentacle's 9.633 and the deviations 0.053 and 0.413
# are not reproduced by any reading found.

# %%
if not SMALL:
    for name in ("fig6.1", "fig6.3"):
        run = run_scene(io.read_scene(name), intersections=False)
        print(name, "tip distance over [0, 1.5]:", round(run.metrics["tip_distance_until"], 4))
    for name in ("fig5.3a", "fig5.3b"):
        run = run_scene(io.read_scene(name), intersections=False)
        print(
            name,
            "max deviation / L:",
            round(run.metrics["deviation"]["fraction"], 4),
            "valid:",
            run.ok,
        )
