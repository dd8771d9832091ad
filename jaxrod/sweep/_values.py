r"""The numbers a sweep stores per cell: computed on the device for a block of cells, then
reduced on the host to the store's variables.

Per cell (`member_function`, one compiled program for every block): the scene and its comparison
rod at the sweep's frames and each cell's default points, the two as members of one batch where
they can share a structure (`jaxrod.batch._stack.pair_up`), joined by `join_pair`; then
(`block_values`)

- `valid`, `model_ok`, `max_abs_theta`, `max_abs_kappa`: from the validity report, with the
  rod-wide structure check ($R$, $\rho$, $B$ positive and finite on 513 points of $[0, L]$ and at
  the output points, as `jaxrod.check_structure` samples) folded into `valid`;
- `tip_distance`: the polyline length of the tip over all frames (`jaxrod.metrics.tip_distance`);
- `motion`: `"whipping"` when the tangent turns by at least $\pi$ along the rod at some time,
  else `"waving"` (`jaxrod.metrics.classify_motion`'s criterion);
- `self_intersecting`: a frame's centre-line crosses itself (`jaxrod.metrics.self_intersections`,
  on the host, only for cells whose tangent turns by $\pi$ or more: no other frame can cross);
- `deviation`, `compare_valid`: $\max_{s,t}|r - r_\text{compare}|/L$ and the comparison's validity;
- `tip` (with `tips=True`): the tip path `(t, xy)`; `quad_panels`; `reason`: why a cell is not
  `valid`/`model_ok` (empty otherwise);
- only for a scene with a medium, in the continuous scheme: `thrust`, `power` (the mean power
  dissipated in the fluid) and `Sp` `(mode,)` (the sperm number of each mode), `jaxrod.propulsion`
  of the cell's scene with the sweep's scheme (its defaults otherwise: one period, 32 frames,
  16 x 8 Gauss nodes); its power balance (where it applies) is folded into `valid`.

Where `valid` is false the derived numbers are NaN (`tip_distance`, `deviation`, `tip`), `motion`
is empty and `self_intersecting` false: read them through `ds.where(ds.valid)`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..batch._batch import default_s
from ..batch._stack import member

__all__ = ["cell_function", "member_function", "join_pair", "store_variables", "block_values"]

_GRID = 513  # as jaxrod.check_structure


def member_function(scheme, t, kappa_limit, tips):
    """One simulation's numbers (pure): `(scene, length) -> dict` (validity, structure check, tip
    distance, turning, r, theta, and with `tips` the tip path) at the default points of a rod of
    that length (a comparison rod's at its cell scene's points); `one(scene, s)` is the same
    function of explicit points."""
    from .._simulate import as_scheme, simulate
    from ..metrics import path_length

    outputs = ("r", "theta", "tip")

    def one(scene, s):
        res = simulate(
            scene, scheme, s=s, t=t, outputs=outputs, throw=False, kappa_limit=kappa_limit
        )
        theta = res.theta
        out = {
            "validity": res.validity,
            "structure_min": _structure_min(scene, s),
            "tip_distance": path_length(res.tip),
            "turning": jnp.max(jnp.max(theta, axis=1) - jnp.min(theta, axis=1)),
            "r": res.r,
            "theta": theta,
        }
        if tips:
            out["tip"] = res.tip
        if scene.medium is not None and as_scheme(scheme).name != "prefix":
            from .._propulsion import propulsion

            prop = propulsion(scene, scheme)
            out["thrust"] = prop.thrust
            out["power"] = prop.dissipation
            out["Sp"] = prop.sperm_number
            out["power_ok"] = prop.validity.power_ok
            out["propulsion_validity"] = prop.validity
        return out

    def member(pair):
        scene, length = pair
        return one(scene, default_s(scene, length))

    member.one = one
    return member


def cell_function(scheme, t, kappa_limit, tips):
    """The per-cell computation (pure): `(scene, compare) -> dict` of numbers and arrays: the
    scene's `member_function` outputs, joined with its comparison's (`join_pair`) where it has
    one, both at the scene's points."""
    one = member_function(scheme, t, kappa_limit, tips).one

    def cell(pair):
        scene, compare = pair
        s = default_s(scene)
        out = one(scene, s)
        if compare is None:
            return out
        return join_pair(out, one(compare, s), scene.rod.length, jnp)

    return cell


def join_pair(out, cmp, length, xp=np):
    """A cell's outputs from its scene's (`out`) and its comparison's (`cmp`) `member_function`
    outputs, single cells (`xp=jnp`, traced) or a block of them (`xp=np`, on the host):
    `deviation` = max over frames and points of $|r - r_\text{compare}|/L$ (a non-finite
    distance counts as infinite), the comparison's validity and structure check."""
    dist = xp.sqrt(xp.sum((out["r"] - cmp["r"]) ** 2, axis=-1))
    dist = xp.where(xp.isfinite(dist), dist, xp.inf)
    out = dict(out)
    out["deviation"] = xp.max(dist, axis=(-2, -1)) / length
    out["compare_validity"] = cmp["validity"]
    out["compare_structure_min"] = cmp["structure_min"]
    return out


def _structure_min(scene, s):
    rod = scene.rod
    grid = jnp.concatenate([jnp.linspace(0.0, rod.length, _GRID).astype(s.dtype), s])
    if scene.medium is not None:  # a density of 0 is allowed in a medium (the viscous limit)
        fs = (rod.radius, rod.bending_stiffness, scene.medium.normal)
        vals = [jax.vmap(f)(grid) for f in fs]
        vals = jnp.concatenate([jnp.broadcast_to(v, grid.shape) for v in vals])
        mu = jnp.broadcast_to(jax.vmap(rod.density)(grid), grid.shape)
        low = jnp.minimum(jnp.min(vals), jnp.where(jnp.min(mu) < 0, jnp.min(mu), jnp.inf))
        finite = jnp.all(jnp.isfinite(vals)) & jnp.all(jnp.isfinite(mu))
        return jnp.where(finite, low, -jnp.inf)
    vals = [jax.vmap(f)(grid) for f in (rod.radius, rod.density, rod.bending_stiffness)]
    vals = jnp.concatenate([jnp.broadcast_to(v, grid.shape) for v in vals])
    return jnp.where(jnp.all(jnp.isfinite(vals)), jnp.min(vals), -jnp.inf)


def _problems(validity, structure_min, label=""):
    out = []
    if not (np.isfinite(structure_min) and structure_min > 0):
        out.append(
            f"{label}the rod's structure is not positive and finite on [0, L]: min(R, rho, B) = "
            f"{float(structure_min):.6g}"
        )
    out += [label + p for p in validity.problems()]
    return out


def store_variables(has_compare, tips, frames, medium_modes=None):
    v = {
        "valid": (bool, ()),
        "model_ok": (bool, ()),
        "max_abs_theta": ("f8", ()),
        "max_abs_kappa": ("f8", ()),
        "tip_distance": ("f8", ()),
        "motion": ("<U8", ()),
        "self_intersecting": (bool, ()),
        "quad_panels": ("i4", ()),
        "reason": (str, ()),
    }
    if has_compare:
        v["deviation"] = ("f8", ())
        v["compare_valid"] = (bool, ())
    if tips:
        v["tip"] = ("f8", (("t", frames), ("xy", 2)))
    if medium_modes is not None:
        v["thrust"] = ("f8", ())
        v["power"] = ("f8", ())
        v["Sp"] = ("f8", (("mode", medium_modes),))
    return v


def block_values(out, errors, panels, has_compare, tips):
    """The store's variables for one block from the cell outputs (host side, NumPy)."""
    from ..metrics import WHIP_TURNING, self_intersections

    n = len(errors)
    v = out["validity"]
    ok = np.asarray(v.ok) & (np.asarray(out["structure_min"]) > 0)
    ok &= np.isfinite(np.asarray(out["structure_min"]))
    ok &= np.array([e is None for e in errors])
    medium = "thrust" in out
    if medium:
        power_ok = np.asarray(out["power_ok"], bool)
        ok &= power_ok
    model_ok = ok & np.asarray(v.max_abs_kappa <= v.kappa_limit)
    turning = np.asarray(out["turning"])
    whip = turning >= WHIP_TURNING
    crossing = np.zeros(n, bool)
    for i in np.flatnonzero(ok & whip):
        crossing[i] = bool(self_intersections(out["r"][i], out["theta"][i]))
    vals = {
        "valid": ok,
        "model_ok": model_ok,
        "max_abs_theta": np.asarray(v.max_abs_theta, float),
        "max_abs_kappa": np.asarray(v.max_abs_kappa, float),
        "tip_distance": np.where(ok, np.asarray(out["tip_distance"], float), np.nan),
        "motion": np.where(ok, np.where(whip, "whipping", "waving"), ""),
        "self_intersecting": crossing,
        "quad_panels": np.asarray(panels, np.int32),
    }
    reasons = []
    cok = np.ones(n, bool)
    if has_compare:
        cv = out["compare_validity"]
        cmin = np.asarray(out["compare_structure_min"])
        cok = np.asarray(cv.ok) & np.isfinite(cmin) & (cmin > 0)
        vals["compare_valid"] = cok & np.array([e is None for e in errors])
        vals["deviation"] = np.where(ok & cok, np.asarray(out["deviation"], float), np.nan)
    for i in range(n):
        if errors[i] is not None:
            reasons.append(errors[i])
            continue
        why = []
        if not model_ok[i] or (has_compare and not cok[i]):
            why = _problems(member(v, i), out["structure_min"][i])
            if medium and not power_ok[i]:
                pv = member(out["propulsion_validity"], i)
                why += [p for p in pv.problems() if p.startswith("power balance")]
            if has_compare and not cok[i]:
                cv_i = member(out["compare_validity"], i)
                why += _problems(cv_i, out["compare_structure_min"][i], "comparison rod: ")
        reasons.append("; ".join(why))
    vals["reason"] = np.asarray(reasons, dtype=object)
    if medium:
        vals["thrust"] = np.where(ok, np.asarray(out["thrust"], float), np.nan)
        vals["power"] = np.where(ok, np.asarray(out["power"], float), np.nan)
        vals["Sp"] = np.where(ok[:, None], np.asarray(out["Sp"], float), np.nan)
    if tips:
        vals["tip"] = np.where(ok[:, None, None], np.asarray(out["tip"], float), np.nan)
    return vals
