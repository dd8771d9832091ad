"""The compiled cell function of a sweep, the rule it runs with, and the host-side refinement.

Panels: chosen once, from concrete runs (with automatic refinement) of the probe cells (the
corners of the grid and its centre), scene and comparison; a cell whose quadrature estimate
fails at that count is re-run alone on the host with doubled panels (up to
`MAX_HOST_REFINEMENTS` times), through the same cell function. Prefix scheme: the squarings of
the exponential are the most any cell needs (a cheap pass over all cells).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np

from .._batch import default_s, most_squarings, squarings_needed
from .._chunked import ChunkedMap
from .._stack import member
from ._sweep_values import cell_function

__all__ = ["Runner", "runner_for", "choose_rule", "refinable", "validities", "MAX_HOST_REFINEMENTS"]

#: Panel doublings tried on the host for a cell the batch's panels do not resolve.
MAX_HOST_REFINEMENTS = 4


class Runner:
    """The compiled cell function of one sweep, and the host-side refinement of single cells."""

    def __init__(self, scheme, t, kappa_limit, tips, chunk, devices):
        self.scheme, self.t, self.kappa_limit, self.tips = scheme, t, kappa_limit, tips
        self.batch = ChunkedMap(cell_function(scheme, t, kappa_limit, tips), chunk, devices=devices)
        self._single = {}

    def single(self, panels):
        if panels not in self._single:
            scheme = self.scheme.with_quadrature(panels=panels)
            self._single[panels] = eqx.filter_jit(
                cell_function(scheme, self.t, self.kappa_limit, self.tips)
            )
        return self._single[panels]

    def refine(self, pair, panels):
        """A cell run alone with doubled panels until its quadrature (and its comparison's) is
        resolved, or `MAX_HOST_REFINEMENTS` doublings; returns (output, panels)."""
        out, panels = None, int(panels)
        for _ in range(MAX_HOST_REFINEMENTS):
            panels *= 2
            out = jax.tree.map(np.asarray, self.single(panels)(pair))
            if all(_resolved(v) for v in validities(out)):
                break
            if not all(bool(v.finite & v.ode_ok) for v in validities(out)):
                break
        return out, panels


_RUNNERS: dict = {}


def runner_for(scheme, t, kappa_limit, tips, chunk, devices):
    """A `Runner`, reused by later sweeps of the same rule in this process (no recompilation)."""
    key = (repr(scheme), t.tobytes(), kappa_limit, tips, chunk, repr(devices))
    if key not in _RUNNERS:
        while len(_RUNNERS) >= 4:
            _RUNNERS.pop(next(iter(_RUNNERS)))
        _RUNNERS[key] = Runner(scheme, t, kappa_limit, tips, chunk, devices)
    return _RUNNERS[key]


def validities(out):
    vs = [out["validity"]]
    if "compare_validity" in out:
        vs.append(out["compare_validity"])
    return vs


def _resolved(v) -> bool:
    return bool(np.asarray(v.quad_error <= v.quad_tol))


def refinable(v) -> bool:
    return (
        not _resolved(v) and bool(np.asarray(v.finite & v.ode_ok)) and float(v.max_abs_theta) < 1e3
    )


def choose_rule(builder, scheme, t, kappa_limit, tips=False, chunk=None, devices=None):
    """(scheme with panels and squarings fixed, panels, squarings) from the probe cells and a pass
    over every cell (prefix squarings).

    The probe cells are first run through the sweep's own compiled cell function (`runner_for`
    with `tips`, `chunk` and `devices`, in one process) at the scheme's initial panels: when none
    of them needs more, that is the rule, and the program the sweep runs is the one already
    compiled. Otherwise (or with several processes) each probe is simulated alone with automatic
    refinement, and the most panels any needed is the rule.
    """
    squarings = None
    if scheme.name == "prefix" and scheme.solver is None and scheme.squarings is None:
        squarings = _most_squarings(builder)
        scheme = dataclasses.replace(scheme, squarings=squarings)
    panels = None
    if getattr(scheme.quadrature, "panels", 0) is None:
        panels = _batch_probe(builder, scheme, t, kappa_limit, tips, chunk, devices)
        if panels is None:
            panels = _single_probes(builder, scheme, t, kappa_limit)
        scheme = scheme.with_quadrature(panels=panels)
    return scheme, panels, squarings


def _most_squarings(builder):
    """The most squarings of the exponential any cell (or its comparison) needs."""
    plan = builder.plan
    need = ChunkedMap(
        lambda pair: tuple(squarings_needed(x) for x in pair if x is not None),
        plan.chunk,
        devices=jax.local_devices()[:1],
    )
    k = 0
    for start in range(0, plan.n_cells, need.chunk_size):
        cells = np.arange(start, min(plan.n_cells, start + need.chunk_size))
        scenes, comps, _ = builder.scenes(cells)
        for arr in need((scenes, comps)):
            k = max(k, most_squarings(arr))
    return k


def _batch_probe(builder, scheme, t, kappa_limit, tips, chunk, devices):
    """The scheme's initial panels if every probe cell (and comparison) is resolved there, or
    needs no refinement (not finite, huge θ), run through the sweep's cell function; else None."""
    if chunk is None or jax.process_count() > 1:
        return None
    ref = builder.reference
    first = scheme.prepared(ref, default_s(ref), concrete=False).quadrature.panels
    if first is None:
        return None
    runner = runner_for(scheme.with_quadrature(panels=first), t, kappa_limit, tips, chunk, devices)
    probes = builder.plan.probe_cells()
    size = runner.batch.chunk_size
    for start in range(0, len(probes), size):
        scenes, comps, errors = builder.scenes(probes[start : start + size])
        res = runner.batch((scenes, comps))
        for i, e in enumerate(errors):
            if e is None and any(refinable(member(v, i)) for v in validities(res)):
                return None
    return int(first)


def _single_probes(builder, scheme, t, kappa_limit):
    """The most panels automatic refinement chooses for any probe cell or its comparison."""
    from .. import simulate

    plan = builder.plan
    found = []
    for c in plan.probe_cells():
        values = {k: v[0] for k, v in plan.values([c]).items()}
        if builder.cell_error(values):
            continue
        try:
            sp = builder.cell_spec(values)
        except ValueError:
            continue
        scenes = [sp.build()]
        if builder.has_compare:
            scenes.append(builder.compare_spec(sp).build())
        for sc in scenes:
            res = simulate(
                sc, scheme, t=t, outputs=("r", "tip"), throw=False, kappa_limit=kappa_limit
            )
            found.append(int(res.validity.quad_panels))
    return max(found) if found else 2
