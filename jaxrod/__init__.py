"""jaxrod: a fast, accurate, differentiable simulator of oscillating planar elastic rods whose
structure varies along their length."""

from ._profiles import (
    AbstractProfile as AbstractProfile,
    Constant as Constant,
    Exponential as Exponential,
    Function as Function,
    Gaussian as Gaussian,
    LogSpline as LogSpline,
    Polynomial as Polynomial,
    Sinusoidal as Sinusoidal,
)
from ._scene import (
    BVP as BVP,
    Drive as Drive,
    Mode as Mode,
    Rod as Rod,
    Scene as Scene,
    Settings as Settings,
)
from ._simulate import (
    OUTPUTS as OUTPUTS,
    Result as Result,
    SimulationError as SimulationError,
    Validity as Validity,
    simulate as simulate,
    theta_basis as theta_basis,
)

__version__ = "0.1.0"


def load_scene(name_or_path):
    """Load a preset by name or a scene TOML file (see `jaxrod.io`)."""
    from .io import load_scene as _load_scene

    return _load_scene(name_or_path)
