"""The report data of a fit and what it writes: `fit.toml` (runs in `jaxrod simulate` as is),
`report.json`, `report.html` (`fitting._html_report`) and the pictures (`fitting._plots`)."""

from __future__ import annotations

import json
import math
import os

import jax
import numpy as np

import jaxrod

from . import _problem as P
from . import _uncertainty
from ._fit import FitResult
from ._io import atomic_write_bytes, atomic_write_text
from ._predictions import predictions

REPORT_FORMAT = "jaxrod-fit-report/1"


# --------------------------------------------------------------------------------------------------
# Values in data units, with standard errors
# --------------------------------------------------------------------------------------------------


def _se_map(analysis: dict) -> dict:
    return dict(zip(analysis["names"], analysis["se"], strict=True))


def _status(se: float | None) -> str:
    if se is None or se > _uncertainty.UNDETERMINED:
        return "undetermined"
    return "poorly determined" if se > _uncertainty.POORLY else "determined"


def fitted_values(res: FitResult, analysis: dict) -> dict:
    """Every fitted value in the data's units, with its standard error and status."""
    problem, params = res.problem, res.params
    L, w0 = problem.length, 2 * math.pi / problem.period
    names = P.parameter_names(problem)
    se = _se_map(analysis)
    out: dict = {}
    if "radius" in params:
        p = np.asarray(params["radius"])
        if problem.radius_family == "logspline":
            knots = np.linspace(0.0, L, problem.knots)
            entries = []
            for i, name in enumerate(names["radius"]):
                e = se[name]
                entries.append(
                    {
                        "s": float(knots[i]),
                        "R": float(math.exp(p[i])),
                        "log_R": float(p[i]),
                        "se_log_R": e,
                        "relative_se_R": e,
                        "status": _status(e),
                    }
                )
            out["radius"] = {"family": "logspline", "length": L, "knots": entries}
        else:
            prof = problem.radius_data(params)
            entries = {}
            for i, field in enumerate(P.fitted_fields(problem.radius_family)):
                value = float(getattr(prof, field.name))
                e = se[names["radius"][i]]
                deriv = P.transform_derivative(field, value, L)
                entries[field.name] = {
                    "value": value,
                    "se": None if e is None else abs(deriv) * e,
                    "status": _status(e),
                }
            out["radius"] = {"family": problem.radius_family, "parameters": entries}
    power = jaxrod.gamma_length_power(problem.amplitude)
    conv = L ** (-power)
    for key in P.LINEAR_NAMES:
        if key in params:
            u = np.asarray(params[key])
            c = np.asarray(problem.precond)
            modes = []
            for i, m in enumerate(problem.modes):
                vals = u[i] * c[i] * conv
                ses = [se[f"{key}[m={m:g}][{jj}]"] for jj in range(4)]
                modes.append(
                    {
                        "m": m,
                        "value": [float(v) for v in vals],
                        "se": [
                            None if e is None else float(abs(c[i, jj] * conv[jj]) * e)
                            for jj, e in enumerate(ses)
                        ],
                        "status": [_status(e) for e in ses],
                    }
                )
            out[key] = modes
    if "P" in params:
        Pd = float(problem.P_nd(params)) * w0
        e = se["log_P_factor"]
        out["P"] = {"value": Pd, "se": None if e is None else Pd * e, "status": _status(e)}
    if "stiffness" in params:
        k = float(problem.stiffness_factor(params))
        e = se["log_stiffness_scale"]
        E = float(problem.base_scene.rod.youngs_modulus) * k
        out["stiffness"] = {
            "factor_on_E_over_rho": k,
            "se_factor": None if e is None else k * e,
            "youngs_modulus": E,
            "density_kept": "the base scene's (only E/rho is identifiable)",
            "status": _status(e),
        }
    if "drag" in params:
        k = float(problem.drag_factor(params))
        e = se["log_drag_scale"]
        medium = problem.base_scene.medium
        out["drag"] = {
            "factor_on_xi": k,
            "se_factor": None if e is None else k * e,
            "normal_at_base": float(medium.normal(0.0)) * k,
            "tangential_at_base": float(medium.tangential(0.0)) * k,
            "status": _status(e),
        }
        if "stiffness" in params:  # B/xi, the combination the driven shapes determine
            i, j = (
                analysis["names"].index("log_stiffness_scale"),
                analysis["names"].index("log_drag_scale"),
            )
            c = analysis["cov"]
            var = c[i, i] + c[j, j] - 2 * c[i, j]
            ratio = float(problem.stiffness_factor(params)) / k
            # the contrast log B - log xi is determined even where each alone is not (in the
            # viscous limit B and xi scale together): its variance from the covariance, unless
            # it has weight on a direction the covariance leaves out (numerically zero)
            contrast = np.zeros(len(analysis["names"]))
            contrast[i], contrast[j] = 1.0, -1.0
            sv = np.asarray(analysis["singular_values"])
            left_out = [  # as `fitting._uncertainty.analyse` leaves them out of the covariance
                d["vector"]
                for d, value in zip(analysis["directions"], sv, strict=True)
                if not value > sv.max() * 1e-13
            ]
            hidden = any(abs(np.dot(v, contrast)) > 1e-6 for v in left_out)
            e = None if hidden or not np.isfinite(var) else math.sqrt(max(var, 0))
            out["stiffness_over_drag"] = {
                "factor_on_B_over_xi": ratio,
                "se_factor": None if e is None else ratio * e,
                "status": _status(e),
            }
    if "angle" in params:
        e = se["base_angle"]
        out["base_angle"] = {
            "value": float(params["angle"]),
            "se": e,
            "status": _status(e),
            "units": "rad",
        }
    if "base" in params:
        b = np.asarray(problem.base_position_nd(params)) * L
        ex, ey = se["base_x/L"], se["base_y/L"]
        out["base"] = {
            "value": [float(b[0]), float(b[1])],
            "se": [None if e is None else e * L for e in (ex, ey)],
        }
    return out


def identifiability_statements(res: FitResult, analysis: dict) -> list[str]:
    """Plain-language findings: structural combinations, the stiffness regime, and what the data
    do not determine."""
    problem, params = res.problem, res.params
    regime = analysis["regime"]
    se = _se_map(analysis)
    vacuum = problem.base_scene.medium is None
    out = [
        "E and rho enter the model only as E/rho: with B = E I, (4.4) divided by I reads "
        "(E/(m^2 P^2 rho)) (b'''' + (I'/I) b''') + b'' - b/I = 0, and rho's factor in "
        "theta = -b''/(m^2 P^2 rho) is absorbed by gamma/delta. E and rho are never fitted "
        "separately; `stiffness` is a factor on E/rho, and rho stays at the base scene's value."
        if vacuum
        else "In the medium the mass per length is complex, rho + i xi/omega "
        "(jaxrod.model._medium): the motion depends on E/rho and xi/rho only, so with rho "
        "kept `stiffness` determines B/rho and `drag` xi/rho; where xi/omega >> rho (the "
        "viscous limit, Sp = L(xi omega/B)^(1/4)) the shapes determine only B/xi "
        "(report.json's `stiffness_over_drag` when both are fitted). The medium is the base "
        "scene's, scaled by the fitted factor; a fitted radius does not change it.",
        "The radius scale c (R -> cR) multiplies I by c^4: it enters c0 = m^2P^2rho/(E I) but not "
        "c2 = m^2P^2rho/E nor c3 = B'/B = 4R'/R, so it is separable from E/rho only through the "
        f"I b'' term, whose weight here is eta = c2^2/c0 = I m^2P^2rho/E <= {regime['eta_max']:.3g}"
        + (
            " (small: in effect only the combination c^4 E/rho is determined)."
            if regime["eta_max"] < 0.05
            else "."
        ),
        "Stiffness regime: " + regime["text"],
    ]
    if "radius" in params:
        rnames = P.parameter_names(problem)["radius"]
        idx = [analysis["names"].index(n) for n in rnames]
        ses = [se[n] for n in rnames]
        if problem.radius_family == "logspline":
            K = len(idx)
            ones = np.zeros(len(analysis["names"]))
            ones[idx] = 1.0 / K
            cov = analysis["cov"]
            scale_se = float(np.sqrt(max(ones @ cov @ ones, 0.0)))
            if any(e is None for e in ses):
                scale_se = None
            knots = np.linspace(0.0, problem.length, K)
            bad = [
                f"{knots[i]:.3g}"
                for i, e in enumerate(ses)
                if e is None or e > _uncertainty.UNDETERMINED
            ]
            poor = [
                f"{knots[i]:.3g}"
                for i, e in enumerate(ses)
                if e is not None and _uncertainty.POORLY < e <= _uncertainty.UNDETERMINED
            ]
            worst = max((e for e in ses if e is not None), default=None)
            if not bad and not poor:
                out.append(
                    f"R(s) is determined by the data: log R within +-{worst:.2g} (1 s.e.) at every "
                    "knot."
                )
            elif len(bad) == K:
                out.append(
                    "R(s) is NOT determined by these data (every knot's standard error in log R "
                    "exceeds 1): the fitted R(s) is wherever the optimiser stopped and means "
                    "nothing; it is written to fit.toml only so that the scene runs."
                )
            else:
                if bad:
                    out.append(
                        "R(s) is not determined near s = "
                        + ", ".join(bad)
                        + " (standard error of log R > 1 there)."
                    )
                if poor:
                    out.append(
                        "R(s) is poorly determined near s = "
                        + ", ".join(poor)
                        + " (standard error of log R between 0.1 and 1)."
                    )
            if scale_se is None or scale_se > _uncertainty.UNDETERMINED:
                out.append(
                    "The overall radius scale (a uniform shift of log R) is not determined"
                    + ("" if scale_se is None else f" (s.e. {scale_se:.3g})")
                    + (
                        ": only R's shape (relative profile) is."
                        if bad == [] and poor == []
                        else "."
                    )
                )
        else:
            for name, e in zip(rnames, ses, strict=True):
                if e is None or e > _uncertainty.UNDETERMINED:
                    out.append(f"Radius parameter {name} is not determined by these data.")
    for d in analysis["undetermined"]:
        out.append(
            "Undetermined direction (moves the rod by "
            f"{d['singular_value']:.3g} L RMS per unit step; s.e. "
            f"{'inf' if d['standard_error'] is None else format(d['standard_error'], '.3g')}): "
            + d["direction"]
        )
    if problem.on == "tip":
        out.append(
            "Only the tip path was fitted: the centre-line between base and tip is not observed."
        )
    return out


# --------------------------------------------------------------------------------------------------
# The fitted scene as TOML
# --------------------------------------------------------------------------------------------------


def _solve_sampling(target) -> dict:
    t = target.t
    frames = int(t.shape[0])
    out = {"frames": frames, "t_end": float(t[-1])}
    uniform_t = abs(t[0]) < 1e-12 * max(1.0, abs(t[-1])) and np.allclose(
        t, np.linspace(0.0, t[-1], frames), rtol=0, atol=1e-9 * abs(t[-1])
    )
    if target.s is not None:
        n = target.s.shape[0]
        L = target.length or target.s[-1]
        uniform_s = np.allclose(target.s, np.linspace(0.0, L, n), rtol=0, atol=1e-9 * L)
        out["points"] = n - 1 if uniform_s else max(n - 1, 100)
    else:
        uniform_s = True
        out["points"] = 100
    out["_exact"] = bool(uniform_t and uniform_s)
    return out


def scene_toml(res: FitResult, base_spec=None, statements: list[str] | None = None) -> str:
    """fit.toml: the fitted scene in data units. `base_spec`: the base scene's `SceneSpec`."""
    from jaxrod.io import dump_toml, profile_to_spec, scale_profile_spec, scene_from_dict

    problem, params = res.problem, res.params
    L = problem.length
    scene = problem.scene_data(params)
    k = float(problem.stiffness_factor(params))
    if base_spec is not None:
        data = json.loads(json.dumps(base_spec.data))
        data.pop("compare", None)
        data.pop("metrics", None)
        rod = data["rod"]
        rod["length"] = L
    else:
        base_rod = problem.base_scene.rod
        rod = {"length": L}
        if base_rod.model == "consistent" and base_rod.material_density is not None:
            rod["material_density"] = float(base_rod.material_density)
        else:
            rod["density"] = profile_to_spec(base_rod.density)
        rod["b_prime"] = "auto"
        if base_rod.model == "consistent":
            rod["model"] = "consistent"
            if base_rod.rotary_inertia is not None:
                rod["rotary_inertia"] = profile_to_spec(base_rod.rotary_inertia)
        data = {"rod": rod}
    if "radius" in params or base_spec is None:
        rod["radius"] = profile_to_spec(scene.rod.radius)
    medium = problem.base_scene.medium
    if medium is not None:
        kd = float(problem.drag_factor(params))
        spec_medium = data.get("medium") if base_spec is not None else None
        if spec_medium is None:
            spec_medium = {
                "normal": profile_to_spec(medium.normal),
                "tangential": profile_to_spec(medium.tangential),
            }
        if "viscosity" in spec_medium:  # every rule's xi is proportional to the viscosity
            spec_medium["viscosity"] = float(spec_medium["viscosity"]) * kd
        else:
            for key in ("normal", "tangential"):
                spec_medium[key] = scale_profile_spec(spec_medium[key], kd)
        data["medium"] = spec_medium
    if base_spec is None or "stiffness" in params:
        rod["youngs_modulus"] = float(scene.rod.youngs_modulus)
        if base_spec is None and problem.base_scene.rod.stiffness is not None:
            rod["bending_stiffness"] = scale_profile_spec(
                profile_to_spec(problem.base_scene.rod.stiffness), k
            )
        if base_spec is not None:
            rod["bending_stiffness"] = scale_profile_spec(rod.get("bending_stiffness"), k)
            bp = rod.get("b_prime", "auto")
            if bp not in ("auto", "zero"):
                rod["b_prime"] = scale_profile_spec(bp, k)
    modes = []
    for mode in scene.drive.modes:
        modes.append(
            {
                "m": float(mode.m),
                "gamma": [float(x) for x in np.asarray(mode.gamma)],
                "delta": [float(x) for x in np.asarray(mode.delta)],
            }
        )
    data["drive"] = {"P": float(scene.drive.P), "modes": modes}
    samp = _solve_sampling(res.target)
    base = [float(x) for x in np.asarray(scene.base)]
    data["solve"] = {
        "scheme": problem.scheme,
        "amplitude": problem.amplitude,
        "points": samp["points"],
        "frames": samp["frames"],
        "t_end": samp["t_end"],
        "base": base,
    }
    data["solve"]["base_angle"] = res.base_angle
    src = os.path.basename(res.target.path) if res.target.path else "a target"
    notes = list(statements or [])
    data["scene"] = {
        "name": "fit",
        "description": f"rod fitted to {src} by `jaxrod fit`",
        "notes": "\n".join(notes),
    }
    text = "# written by `jaxrod fit` (see report.json for standard errors and identifiability)\n"
    text += dump_toml(data)
    scene_from_dict(_loads(text), "fit.toml")  # what we write must load
    return text


def _loads(text: str) -> dict:
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    return tomllib.loads(text)


# --------------------------------------------------------------------------------------------------
# Report and pictures
# --------------------------------------------------------------------------------------------------


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, jax.Array):
        return np.asarray(x).tolist()
    raise TypeError(repr(x))


def _finite_or_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def build_report(
    res: FitResult,
    analysis: dict,
    statements: list[str],
    extra: dict | None = None,
    preds: dict | None = None,
) -> dict:
    problem, tgt = res.problem, res.target
    L = problem.length
    preds = predictions(res) if preds is None else preds
    pred_tip = preds["tip"]
    tip_rms = float(np.sqrt(np.mean(np.sum((pred_tip - tgt.tip) ** 2, axis=-1))))
    report = {
        "format": REPORT_FORMAT,
        "target": {
            "path": tgt.path,
            "sha256": tgt.digest,
            "frames": tgt.frames,
            "points": None if tgt.s is None else int(tgt.s.shape[0]),
            "length": L,
            "length_from": res.info.get("length_from"),
            "period": problem.period,
            "period_from": res.info.get("period_from"),
            "unused_keys": list(tgt.extra_keys),
        },
        "options": {
            **res.config.as_dict(),
            **{
                k: res.info.get(k)
                for k in (
                    "scheme",
                    "amplitude",
                    "on",
                    "modes",
                    "modes_from",
                    "quad_panels",
                    "base_scene",
                )
            },
        },
        "loss": {
            "value": res.loss,
            "definition": "weighted mean over the fitted points of |r_model - r_target|^2, in "
            "units of L^2 (nondimensional: L = 1, period 2 pi)",
            "points_used": int(np.size(problem.weights)),
        },
        "rms": {
            "data_units": res.rms,
            "fraction_of_L": res.rms / L,
            "tip_data_units": tip_rms,
            "tip_fraction_of_L": tip_rms / L,
        },
        "noise_estimate": {
            "per_coordinate_data_units": analysis["noise_estimate_fraction_of_L"] * L,
            "per_coordinate_fraction_of_L": analysis["noise_estimate_fraction_of_L"],
        },
        "fitted": fitted_values(res, analysis),
        "identifiability": {
            "statements": statements,
            "parameter_names": analysis["names"],
            "singular_values": analysis["singular_values"],
            "directions": [
                {k: v for k, v in d.items() if k != "vector"} | {"vector": d["vector"]}
                for d in analysis["directions"]
            ],
            "undetermined_count": len(analysis["undetermined"]),
            "thresholds": {
                "undetermined_se": _uncertainty.UNDETERMINED,
                "poorly_determined_se": _uncertainty.POORLY,
                "noise_floor_fraction_of_L": _uncertainty.NOISE_FLOOR,
            },
            "regime": analysis["regime"],
            "standard_errors_natural_units": dict(
                zip(analysis["names"], analysis["se"], strict=True)
            ),
        },
        "optimisation": {
            "method": res.config.method,
            "starts": [
                {
                    "loss": s["loss"],
                    "steps": len(s["history"]),
                    "steps_by_phase": _count(s["history"]),
                }
                for s in res.starts
            ],
            "best_start": res.info.get("best_start"),
            "seconds": res.seconds,
            "timings_s": res.info.get("timings_s"),
            "traces": res.traces,
            "complete": res.complete,
        },
    }
    if tgt.has_centerline:
        pred = preds["centerline"]
        err = np.sqrt(np.sum((pred - tgt.centerline) ** 2, axis=-1))
        report["rms"]["all_points_data_units"] = float(np.sqrt(np.mean(err**2)))
        report["rms"]["all_points_fraction_of_L"] = float(np.sqrt(np.mean(err**2)) / L)
        report["rms"]["max_error_data_units"] = float(err.max())
    if extra:
        report.update(extra)
    return json.loads(json.dumps(report, default=_json_default), parse_constant=lambda c: None)


def _count(history) -> dict:
    out: dict = {}
    for phase, _ in history:
        out[phase] = out.get(phase, 0) + 1
    return out


def write_outputs(
    res: FitResult,
    out_dir: str,
    base_spec=None,
    truth_radius=None,
    pictures: bool = True,
    html: bool = True,
) -> dict:
    """Write fit.toml, report.json, report.html (unless `html=False`) and the PNGs (unless
    `pictures=False`) into `out_dir`, atomically. Returns the report."""
    analysis = _uncertainty.analyse(res.problem, res.params)
    statements = identifiability_statements(res, analysis)
    toml_text = scene_toml(res, base_spec, statements)
    # round trip: what `jaxrod simulate fit.toml` computes, against the fitted model
    from jaxrod.io import scene_from_dict

    from ._html_report import fitted_run

    spec = scene_from_dict(_loads(toml_text), "fit.toml")
    scene = spec.build()
    tgt = res.target
    run = fitted_run(res, scene)  # (the round trip's and the viewer's points: one simulation)
    sim = run["sim"]
    preds = predictions(res)
    model = preds["centerline"] if tgt.s is not None else preds["tip"]
    got = run["r_target"] if tgt.s is not None else run["tip"]
    round_trip = float(np.max(np.abs(got - model)))
    extra = {
        "fit_toml": {
            "file": "fit.toml",
            "round_trip_max_error_data_units": round_trip,
            "simulate_samples_target_exactly": _solve_sampling(tgt)["_exact"],
        },
        "validity": sim.validity.as_dict(),
    }
    # the quadrature the fit used, checked at the optimum
    _, fit_v = res.problem.predict_nd(res.params, validity=True)
    q_err = float(fit_v.quad_error)  # nondimensional scene: already a fraction of L
    extra["fit_quadrature"] = {
        "panels": res.problem.quad_panels,
        "error_estimate_fraction_of_L": q_err,
        "within_core_tolerance": bool(fit_v.quad_ok),
        # what matters for the fit: the quadrature error against the misfit it is part of
        "negligible_against_rms": bool(q_err <= 1e-3 * res.rms / res.problem.length),
    }
    report = build_report(res, analysis, statements, extra, preds)
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_text(os.path.join(out_dir, "fit.toml"), toml_text)
    atomic_write_text(
        os.path.join(out_dir, "report.json"), json.dumps(report, indent=2, default=_json_default)
    )
    if html:
        from ._html_report import report_html

        page = report_html(res, analysis, report, spec, truth_radius, run)
        atomic_write_text(os.path.join(out_dir, "report.html"), page)
    if pictures:
        from ._plots import plots

        for name, data in plots(res, analysis, truth_radius, preds).items():
            atomic_write_bytes(os.path.join(out_dir, name), data)
    return report
