"""jaxrod: a fast, accurate, differentiable simulator of oscillating planar elastic rods whose
structure varies along their length."""

from ._profiles import AbstractProfile as AbstractProfile
from ._profiles import Constant as Constant
from ._profiles import Exponential as Exponential
from ._profiles import Function as Function
from ._profiles import Gaussian as Gaussian
from ._profiles import LogSpline as LogSpline
from ._profiles import Polynomial as Polynomial
from ._profiles import Sinusoidal as Sinusoidal
from ._scene import BVP as BVP
from ._scene import Drive as Drive
from ._scene import Mode as Mode
from ._scene import Rod as Rod
from ._scene import Scene as Scene
from ._scene import Settings as Settings
from ._simulate import OUTPUTS as OUTPUTS
from ._simulate import Result as Result
from ._simulate import SimulationError as SimulationError
from ._simulate import Validity as Validity
from ._simulate import simulate as simulate
from ._simulate import theta_basis as theta_basis

__version__ = "0.1.0"


def load_scene(name_or_path, **solve_overrides):
    """Load a preset by name or a scene TOML file into a `jaxrod.Scene` (see `jaxrod.io`).

    `solve_overrides` replace `[solve]` keys (`scheme`, `amplitude`, `points`, `frames`, `t_end`,
    `base`). File handling lives in `jaxrod.io`, outside the numerical core; it is imported here
    lazily.

    Example:
        >>> import jaxrod
        >>> scene = jaxrod.load_scene("appendix", points=50)
    """
    from .io import load_scene as _load_scene

    return _load_scene(name_or_path, **solve_overrides)


from ._boundary import Heaved as Heaved  # noqa: E402
from ._boundary import Pitched as Pitched  # noqa: E402
from ._boundary import boundary_bvp as boundary_bvp  # noqa: E402
from ._boundary import boundary_mode as boundary_mode  # noqa: E402
from ._natural import FrequencyResponse as FrequencyResponse  # noqa: E402
from ._natural import NaturalFrequencies as NaturalFrequencies  # noqa: E402
from ._natural import frequency_response as frequency_response  # noqa: E402
from ._natural import natural_frequencies as natural_frequencies  # noqa: E402
