"""The compiled cell function of a sweep, the rule it runs with, and the host-side refinement.

Panels: chosen once from the probe cells (the corners of the grid and its centre), scene and
comparison. Every block call has room for the probes (`probe_slots`); the sweep's first call runs
them with its first block at the scheme's initial panels, and when every probe is resolved there,
that is the rule (the first block's outputs are kept). Otherwise each probe is simulated alone
with automatic refinement, and the most panels any needed is the rule. A cell whose quadrature
estimate fails at the rule's count is re-run alone on the host with doubled panels (up to
`MAX_HOST_REFINEMENTS` times), through the same cell function. Prefix scheme: the squarings of
the exponential are the most any cell needs (a cheap pass over all cells)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np

from .._batch import default_s, most_squarings, squarings_needed
from .._chunked import ChunkedMap
from .._stack import member, take
from ._sweep_values import cell_function

__all__ = [
    "Runner",
    "runner_for",
    "choose_rule",
    "call_size",
    "probe_slots",
    "refinable",
    "validities",
    "MAX_HOST_REFINEMENTS",
]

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


def probe_slots(plan, scheme) -> int:
    """Members of every compiled block call set aside for the probe cells (the corners and
    centre of the grid): the sweep's first call runs them together with its first block, so
    choosing the panels costs no call of its own. None are set aside when the scheme's panels
    are fixed (nothing is probed)."""
    if getattr(scheme.quadrature, "panels", 0) is not None:
        return 0
    return len(plan.probe_cells())


def call_size(plan, scheme) -> int:
    """The members of one compiled block call: a block's cells and the probe slots."""
    return int(np.prod(plan.block_shape)) + probe_slots(plan, scheme)


def choose_rule(builder, scheme, t, kappa_limit, tips=False, chunk=None, devices=None, first=None):
    """(scheme with panels and squarings fixed, panels, squarings, first block's outputs) from
    the probe cells and a pass over every cell (prefix squarings).

    The probe cells are first run through the sweep's own compiled cell function (`runner_for`
    with `tips`, `chunk` and `devices`, in one process) at the scheme's initial panels, in one
    call with the cells `first` (the sweep's first block) where they fit: when none of the
    probes needs more panels, that is the rule, the program the sweep runs is the one already
    compiled, and the last item is the outputs of `first` at that rule (else None). Otherwise
    (or with several processes) each probe is simulated alone with automatic refinement, and the
    most panels any needed is the rule.
    """
    squarings = None
    if scheme.name == "prefix" and scheme.solver is None and scheme.squarings is None:
        squarings = _most_squarings(builder)
        scheme = dataclasses.replace(scheme, squarings=squarings)
    panels = kept = None
    if getattr(scheme.quadrature, "panels", 0) is None:
        panels, kept = _batch_probe(builder, scheme, t, kappa_limit, tips, chunk, devices, first)
        if panels is None:
            panels = _single_probes(builder, scheme, t, kappa_limit)
        scheme = scheme.with_quadrature(panels=panels)
    return scheme, panels, squarings, kept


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


def _batch_probe(builder, scheme, t, kappa_limit, tips, chunk, devices, first):
    """(the scheme's initial panels, the outputs of the cells `first` or None) if every probe
    cell (and comparison) is resolved there, or needs no refinement (not finite, huge θ), run
    through the sweep's cell function together with `first` where the call has room; else
    (None, None)."""
    if chunk is None or jax.process_count() > 1:
        return None, None
    ref = builder.reference
    initial = scheme.prepared(ref, default_s(ref), concrete=False).quadrature.panels
    if initial is None:
        return None, None
    runner = runner_for(
        scheme.with_quadrature(panels=initial), t, kappa_limit, tips, chunk, devices
    )
    probes = np.asarray(builder.plan.probe_cells(), dtype=int)
    n, size = len(probes), runner.batch.chunk_size
    extra = None if first is None or n + len(first) > size else np.asarray(first, dtype=int)
    cells = probes if extra is None else np.concatenate([probes, extra])
    kept = None
    for start in range(0, len(cells), size):
        part = cells[start : start + size]
        scenes, comps, errors = builder.scenes(part)
        res = runner.batch((scenes, comps))
        for i in range(min(len(part), n - start)):
            if errors[i] is None and any(refinable(member(v, i)) for v in validities(res)):
                return None, None
        if extra is not None:
            kept = take(res, np.arange(n, len(part)))
    return int(initial), kept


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
