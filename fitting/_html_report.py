"""report.html: a fit's outcome in one self-contained file (`jaxrod.render.HtmlPage`): the target
(dots) and the fitted rod (tube) animated together, the radius profile with its uncertainty band,
the loss history, the fitted parameters with standard errors and which are undetermined, and the
fit's settings."""

from __future__ import annotations

import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

import jaxrod
from jaxrod.pipeline import frames_from_arrays
from jaxrod.render import HtmlPage, validity_status

from . import _uncertainty
from ._fit import FitResult

VIEWER_POINTS = 201  # points along the fitted rod's tube (the target's own points are dots)
_PHASE_COLOURS = {"adam": "#1f77b4", "lbfgs": "#ff7f0e", "gauss-newton": "#2ca02c"}
_STATUS_CLASS = {"undetermined": "jr-undetermined", "poorly determined": "jr-poorly"}


def _num(x, digits: int = 5) -> str:
    if x is None:
        return "none (not determined)"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def parameter_rows(fitted: dict) -> list[tuple[str, str, str, str]]:
    """(parameter, value, standard error, status) for each fitted value of report.json's
    `fitted`."""
    rows = []
    radius = fitted.get("radius")
    if radius is not None and radius["family"] == "logspline":
        for k in radius["knots"]:
            rows.append(
                (
                    f"R(s = {k['s']:.4g})",
                    _num(k["R"]),
                    "none" if k["se_log_R"] is None else f"{k['se_log_R']:.3g} (of log R)",
                    k["status"],
                )
            )
    elif radius is not None:
        for field, e in radius["parameters"].items():
            rows.append((f"radius {field}", _num(e["value"]), _num(e["se"], 3), e["status"]))
    for key in ("gamma", "delta"):
        for mode in fitted.get(key, ()):
            for j, (v, e, st) in enumerate(
                zip(mode["value"], mode["se"], mode["status"], strict=True)
            ):
                rows.append((f"{key}[m={mode['m']:g}][{j}]", _num(v), _num(e, 3), st))
    if "P" in fitted:
        e = fitted["P"]
        rows.append(("P", _num(e["value"]), _num(e["se"], 3), e["status"]))
    if "stiffness" in fitted:
        e = fitted["stiffness"]
        rows.append(("factor on E/rho", _num(e["factor_on_E_over_rho"]), _num(e["se_factor"], 3),
                     e["status"]))  # fmt: skip
    if "drag" in fitted:
        e = fitted["drag"]
        rows.append(("factor on xi (drag)", _num(e["factor_on_xi"]), _num(e["se_factor"], 3),
                     e["status"]))  # fmt: skip
    if "stiffness_over_drag" in fitted:
        e = fitted["stiffness_over_drag"]
        rows.append(("factor on B/xi", _num(e["factor_on_B_over_xi"]), _num(e["se_factor"], 3),
                     e["status"]))  # fmt: skip
    if "base_angle" in fitted:
        e = fitted["base_angle"]
        rows.append(("base angle (rad)", _num(e["value"]), _num(e["se"], 3), e["status"]))
    if "base" in fitted:
        e = fitted["base"]
        for c, v, se in zip("xy", e["value"], e["se"], strict=True):
            rows.append((f"base {c}", _num(v), _num(se, 3), ""))
    return rows


def fitted_run(res: FitResult, scene) -> dict:
    """fit.toml's scene (`scene`, data units; the fitted base angle is its `[solve] base_angle`)
    simulated once at the target's frames: at the target's points and VIEWER_POINTS points along
    the rod together (one program, not two). Returns the `jaxrod.Result` (`sim`) and, at the
    viewer's points `s`, `r`, `theta` and `kappa`; with a centre-line target, `r_target` at its
    points (what `jaxrod simulate fit.toml` computes there: the report's round trip)."""
    L = res.problem.length
    tgt = res.target
    s_view = np.linspace(0.0, L, VIEWER_POINTS)
    if tgt.s is not None:
        s_all, where = np.unique(np.concatenate([np.asarray(tgt.s), s_view]), return_inverse=True)
        i_target, i_view = where[: tgt.s.shape[0]], where[tgt.s.shape[0] :]
    else:
        s_all, i_target, i_view = s_view, None, np.arange(VIEWER_POINTS)
    sim = jaxrod.simulate(
        scene, s=s_all, t=tgt.t, outputs=("r", "theta", "kappa", "tip"), throw=False
    )
    r = np.asarray(sim.r)
    return {
        "sim": sim,
        "s": s_view,
        "r": r[:, i_view],
        "theta": np.asarray(sim.theta)[:, i_view],
        "kappa": np.asarray(sim.kappa)[:, i_view],
        "r_target": None if i_target is None else r[:, i_target],
        "tip": np.asarray(sim.tip),
    }


def report_html(
    res: FitResult, analysis: dict, report: dict, spec, truth_radius=None, run=None
) -> str:
    """The page (a string). `report` is report.json's content, `spec` the `SceneSpec` of
    fit.toml, `run` its `fitted_run` (made here if not given)."""
    tgt, problem = res.target, res.problem
    L = problem.length
    name = os.path.basename(tgt.path) if tgt.path else "target"
    page = HtmlPage(f"fit to {name}")
    rms = report["rms"]
    page.meta(
        {
            "target": tgt.path or name,
            "frames": tgt.frames,
            "points": "tip only" if tgt.s is None else int(tgt.s.shape[0]),
            "L": f"{L:.6g}",
            "period": f"{problem.period:.6g}",
            "RMS": f"{rms['data_units']:.4g} ({100 * rms['fraction_of_L']:.3g}% of L)",
            "scheme": problem.scheme,
            "amplitude": problem.amplitude,
        }
    )
    scene = spec.build()
    run = fitted_run(res, scene) if run is None else run
    sim, s, r, theta, kappa = (run[k] for k in ("sim", "s", "r", "theta", "kappa"))
    validity = sim.validity.as_dict()
    status = validity_status(validity)
    page.banner(status, validity.get("problems", ()), label="fitted scene (fit.toml)")
    n_undetermined = report["identifiability"]["undetermined_count"]
    if n_undetermined:
        page.paragraph(
            f"{n_undetermined} direction(s) in parameter space are not determined by these data "
            "(rows in red below; see the identifiability findings).",
            cls="jr-note",
        )

    page.heading("Target (dots) and fitted rod (tube)")
    frames = frames_from_arrays(
        spec,
        scene,
        tgt.t,
        s,
        r,
        scheme=problem.scheme,
        amplitude=problem.amplitude,
        ok=bool(validity["ok"]),
    )
    targets = tgt.centerline if tgt.has_centerline else tgt.tip[:, None, :]
    page.rod(
        frames,
        theta=theta,
        kappa=kappa,
        status=status,
        targets=targets,
        target_label="target centre-line" if tgt.has_centerline else "target tip",
        fps=max(1.0, min(13.0, tgt.frames / 3.0)),
    )

    page.heading("Radius profile and loss history")
    page.row_start()
    s_fine = np.linspace(0.0, L, 200)
    R, band = _uncertainty.radius_band(problem, res.params, analysis, s_fine)
    series = []
    if band is not None:
        shown = np.isfinite(band) & (band < 5)  # beyond a factor e^5 a band says nothing
        band = np.where(shown, band, 0.0)  # (and e^band could overflow where it is not shown)
        series.append(
            {
                "x": s_fine,
                "y": R,
                "lo": np.where(shown, R * np.exp(-band), np.nan),
                "hi": np.where(shown, R * np.exp(band), np.nan),
                "label": "fitted R(s), band ±1 s.e.",
                "colour": "#d62728",
            }
        )
    else:
        series.append({"x": s_fine, "y": R, "label": "R(s) (not fitted)", "colour": "#d62728"})
    if "radius" in res.params and problem.radius_family == "logspline":
        kn = np.linspace(0.0, L, problem.knots)
        series.append(
            {"x": kn, "y": np.exp(np.asarray(res.params["radius"])), "markers": True,
             "line": False, "label": "knots", "colour": "#d62728"}
        )  # fmt: skip
    base_R = np.broadcast_to(
        np.asarray(jax.vmap(problem.base_scene.rod.radius)(jnp.asarray(s_fine))), s_fine.shape
    )
    series.append(
        {"x": s_fine, "y": base_R, "dash": True, "label": "start / base scene",
         "colour": "#888888"}
    )  # fmt: skip
    if truth_radius is not None:
        truth = np.asarray(jax.vmap(truth_radius)(jnp.asarray(s_fine)))
        series.append({"x": s_fine, "y": truth, "dash": True, "label": "truth", "colour": "#000"})
    page.plot(series, title="fitted radius R(s)", xlabel="s", ylabel="R(s)")
    loss_series = []
    for k, st in enumerate(res.starts):
        h = st["history"]
        best = k == res.info.get("best_start")
        for phase in dict.fromkeys(p for p, _ in h):
            idx = np.array([i for i, (p, _) in enumerate(h) if p == phase], dtype=float)
            y = np.array([L * math.sqrt(max(v, 0.0)) for p, v in h if p == phase])
            loss_series.append(
                {
                    "x": idx,
                    "y": np.where(y > 0, y, np.nan),
                    "label": f"start {k}: {phase}" + (" (best)" if best else ""),
                    "colour": _PHASE_COLOURS.get(phase, "#9467bd"),
                    "dash": not best,
                }
            )
    if loss_series:
        page.plot(
            loss_series,
            title="loss history",
            xlabel="step (each start)",
            ylabel="RMS distance (data units)",
            logy=True,
        )
    page.row_end()

    page.heading("Fitted parameters (data units)")
    rows = parameter_rows(report["fitted"])
    page.table(
        ["parameter", "value", "standard error", "status"],
        rows,
        row_classes=[_STATUS_CLASS.get(row[3]) for row in rows],
        numeric=(1, 2),
        cls="jr-params",
    )
    page.heading("Identifiability")
    page.bullets(report["identifiability"]["statements"])

    page.heading("Settings")
    opts = report["options"]
    page.table(
        ["setting", "value"],
        [(k, _text(v)) for k, v in opts.items()],
        cls="jr-settings",
    )
    t = report["target"]
    page.table(["target", "value"], [(k, _text(v)) for k, v in t.items()], cls="jr-target")
    opt = report["optimisation"]
    page.table(
        ["start", "final loss", "steps", "steps by phase"],
        [
            (str(k), _num(st["loss"]), str(st["steps"]), _text(st["steps_by_phase"]))
            for k, st in enumerate(opt["starts"])
        ],
        numeric=(1, 2),
    )
    checks = [
        ("fit.toml round trip, max error (data units)",
         _num(report["fit_toml"]["round_trip_max_error_data_units"], 3)),
        ("fit quadrature error estimate (fraction of L)",
         _num(report["fit_quadrature"]["error_estimate_fraction_of_L"], 3)),
        ("noise estimate per coordinate (data units)",
         _num(report["noise_estimate"]["per_coordinate_data_units"], 3)),
        ("wall time (s)", _num(opt["seconds"], 4)),
        ("complete", str(opt["complete"])),
    ]  # fmt: skip
    page.table(["check", "value"], checks, numeric=(1,))
    page.preformatted(sim.validity.report(), summary="validity report of the fitted scene")
    return page.html()


def _text(v) -> str:
    if isinstance(v, str):
        return v
    return json.dumps(v, default=str)
