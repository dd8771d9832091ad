"""Shared helpers for the benchmark scripts: x64, timing, errors against the reference, caching."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import statistics
import sys
import time
from typing import Any, NamedTuple

import jax

jax.config.update("jax_enable_x64", True)

try:  # run from a checkout without installing: put the repository root on the path
    import jaxrod  # noqa: F401
except ModuleNotFoundError:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import reference  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
CACHE = HERE / "_cache"
RESULTS = HERE / "results"


def block(x):
    return jax.block_until_ready(x)


def make_scheme(scheme: str, **options):
    """A jaxrod scheme object from the benchmark tables' plain options.

    `options`: `quad_nodes`, `quad_panels`, `quad_tol`, `solver`, `rtol`/`atol` (a PIDController),
    `adjoint`, `max_steps`, `prefix_method` ("expm" or "diffrax", prefix scheme).
    """
    import diffrax

    known = {"quad_nodes", "quad_panels", "quad_tol", "solver", "rtol", "atol", "adjoint",
             "max_steps", "prefix_method"}
    unknown = set(options) - known
    if unknown:
        raise ValueError(f"unknown scheme options {sorted(unknown)}")
    default = jaxrod.as_scheme(scheme)
    rule = jaxrod.GaussPanels(
        options.get("quad_nodes", default.quadrature.nodes),
        options.get("quad_panels"),
        options.get("quad_tol"),
    )
    controller = None
    if "rtol" in options or "atol" in options:
        # unset ones keep simulate's float64 defaults
        controller = diffrax.PIDController(
            rtol=options.get("rtol", 1e-13), atol=options.get("atol", 1e-14)
        )
    ode = {k: options[k] for k in ("adjoint", "max_steps") if k in options}
    if controller is not None:
        ode["stepsize_controller"] = controller
    if scheme == "continuous":
        if "solver" in options:
            ode["solver"] = options["solver"]
        return jaxrod.Continuous(quadrature=rule, **ode)
    if options.get("prefix_method", "expm") == "diffrax":
        ode.setdefault("solver", options.get("solver", diffrax.Dopri8()))
    return jaxrod.Prefix(quadrature=rule, **ode)


class Timing(NamedTuple):
    first: float  # first call (tracing + compilation + one run), seconds
    warm: float  # median warm wall time, seconds
    samples: list  # warm wall times
    out: Any  # the last output
    cpu: float  # median warm process CPU time (all threads), s: less sensitive to machine load


def timed(fn, repeats=5, max_seconds=4.0) -> Timing:
    """Time fn(): the first call includes tracing and XLA compilation ("compile time" below is
    first - warm); then up to `repeats` warm calls (fewer once `max_seconds` are spent)."""
    t0 = time.perf_counter()
    out = block(fn())
    first = time.perf_counter() - t0
    samples, cpus = [], []
    budget_start = time.perf_counter()
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = block(fn())
        samples.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        if time.perf_counter() - budget_start > max_seconds and len(samples) >= 2:
            break
    return Timing(first, statistics.median(samples), samples, out, statistics.median(cpus))


def max_rel_error(r, ref: reference.Reference, L):
    """max |r - r_ref| / L over frames and points where the reference is resolved (NaN if none)."""
    r = np.asarray(r)
    mask = np.isfinite(ref.r).all(axis=(0, 2))
    if not mask.any():
        return float("nan")
    if not np.all(np.isfinite(r[:, mask])):
        return float("inf")
    return float(np.max(np.abs(r[:, mask] - ref.r[:, mask])) / L)


def _key(spec, scheme, amplitude, s, t, extra=""):
    h = hashlib.sha1()
    h.update(repr((spec, scheme, amplitude, extra)).encode())
    h.update(np.asarray(s, float).tobytes())
    h.update(np.asarray(t, float).tobytes())
    h.update(reference.REFERENCE_VERSION.encode())
    return f"{spec.name}_{scheme}_{amplitude}_{len(s)}x{len(t)}_{h.hexdigest()[:10]}"


def cached_reference(
    spec, scheme, s=None, t=None, amplitude="equation", **kw
) -> reference.Reference:
    """The reference for (spec, scheme, s, t), cached in benchmarks/_cache/ (keyed on the inputs and
    on reference.REFERENCE_VERSION, bumped whenever the reference's numerics change)."""
    s = spec.s_default() if s is None else np.asarray(s, float)
    t = spec.t_default() if t is None else np.asarray(t, float)
    CACHE.mkdir(exist_ok=True)
    key = _key(spec, scheme, amplitude, s, t, repr(sorted(kw.items())))
    path = CACHE / f"{key}.npz"
    if path.exists():
        z = np.load(path, allow_pickle=False)
        meta = json.loads(str(z["meta"]))
        return reference.Reference(
            scheme,
            z["s"],
            z["t"],
            z["r"],
            z["theta"],
            z["err"],
            meta["ok"],
            meta["reason"],
            meta["info"],
            meta["seconds"],
        )
    ref = reference.reference(spec, scheme, s, t, amplitude=amplitude, **kw)
    meta = dict(ok=bool(ref.ok), reason=ref.reason, info=_jsonable(ref.info), seconds=ref.seconds)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp, s=ref.s, t=ref.t, r=ref.r, theta=ref.theta, err=ref.err_est, meta=json.dumps(meta)
    )
    os.replace(tmp, path)
    return ref


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, (np.floating, np.integer)):
            v = v.item()
        out[k] = v
    return out


def md_table(rows, headers):
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(x) for x in r) + " |")
    return "\n".join(lines)


def _fmt(x):
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if x != x:
            return "-"
        if x == 0:
            return "0"
        if abs(x) >= 1e4 or abs(x) < 1e-2:
            return f"{x:.2e}"
        return f"{x:.3g}"
    return str(x)


def machine_note():
    import platform

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores visible, "
        f"jax {jax.__version__} ({jax.default_backend()}), float64; load average "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} at start (shared machine)"
    )
