"""jaxrod: a fast, accurate, differentiable simulator of oscillating planar elastic rods whose
structure varies along their length.

The public names are imported on first use (PEP 562), so `import jaxrod` is immediate and a
command pays only for what it uses: jax and equinox with the first simulation, diffrax only where
an ODE solve runs (the continuous scheme), matplotlib only for pictures.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> the private module that defines it
_NAMES = {
    "theta_basis": "_basis",
    "BatchResult": "_batch",
    "simulate_batch": "_batch",
    "Heaved": "_boundary",
    "Pitched": "_boundary",
    "boundary_bvp": "_boundary",
    "boundary_mode": "_boundary",
    "ChunkedMap": "_chunked",
    "Continuous": "_continuous",
    "init_distributed": "_distributed",
    "MemoryEstimate": "_memory",
    "memory_estimate": "_memory",
    "NaturalFrequencies": "_natural",
    "natural_frequencies": "_natural",
    "AMPLITUDES": "_options",
    "KAPPA_LIMIT": "_options",
    "OUTPUTS": "_options",
    "SCHEMES": "_options",
    "gamma_length_power": "_options",
    "Prefix": "_prefix",
    "AbstractProfile": "_profiles",
    "Constant": "_profiles",
    "Exponential": "_profiles",
    "Function": "_profiles",
    "Gaussian": "_profiles",
    "LogSpline": "_profiles",
    "PROFILE_FAMILIES": "_profiles",
    "Polynomial": "_profiles",
    "Sinusoidal": "_profiles",
    "profile_fields": "_profiles",
    "GaussPanels": "_quadrature",
    "GridRule": "_quadrature",
    "FrequencyResponse": "_response",
    "frequency_response": "_response",
    "BVP": "_scene",
    "Drive": "_scene",
    "Mode": "_scene",
    "Rod": "_scene",
    "Scene": "_scene",
    "Settings": "_scene",
    "check_structure": "_scene",
    "AbstractScheme": "_scheme",
    "Spatial": "_scheme",
    "Result": "_simulate",
    "as_scheme": "_simulate",
    "simulate": "_simulate",
    "stack_scenes": "_stack",
    "AbstractTimeEvaluation": "_time",
    "Auto": "_time",
    "Direct": "_time",
    "Spectral": "_time",
    "UnrolledDopri8": "_solver",
    "SimulationError": "_validity",
    "Validity": "_validity",
}
# the public subpackages and modules, imported on first use too
_MODULES = ("io", "render", "pipeline", "metrics")

__all__ = sorted([*_NAMES, *_MODULES, "load_scene", "__version__"])


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'jaxrod' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return __all__


def load_scene(name_or_path, **solve_overrides):
    """Load a preset by name or a scene TOML file into a `jaxrod.Scene` (see `jaxrod.io`).

    `solve_overrides` replace `[solve]` keys (`scheme`, `amplitude`, `points`, `frames`, `t_end`,
    `base`). File handling lives in `jaxrod.io`, outside the numerical core.

    Example:
        >>> import jaxrod
        >>> scene = jaxrod.load_scene("appendix", points=50)
    """
    from .io import load_scene as _load_scene

    return _load_scene(name_or_path, **solve_overrides)
