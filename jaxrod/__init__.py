"""jaxrod: a fast, accurate, differentiable simulator of oscillating planar elastic rods whose
structure varies along their length."""

from ._basis import theta_basis as theta_basis

# Many scenes at once (issue 10)
from ._batch import BatchResult as BatchResult
from ._batch import simulate_batch as simulate_batch
from ._chunked import ChunkedMap as ChunkedMap
from ._continuous import Continuous as Continuous
from ._distributed import init_distributed as init_distributed
from ._memory import MemoryEstimate as MemoryEstimate
from ._memory import memory_estimate as memory_estimate
from ._options import AMPLITUDES as AMPLITUDES
from ._options import KAPPA_LIMIT as KAPPA_LIMIT
from ._options import OUTPUTS as OUTPUTS
from ._options import SCHEMES as SCHEMES
from ._options import gamma_length_power as gamma_length_power
from ._prefix import Prefix as Prefix
from ._profiles import PROFILE_FAMILIES as PROFILE_FAMILIES
from ._profiles import AbstractProfile as AbstractProfile
from ._profiles import Constant as Constant
from ._profiles import Exponential as Exponential
from ._profiles import Function as Function
from ._profiles import Gaussian as Gaussian
from ._profiles import LogSpline as LogSpline
from ._profiles import Polynomial as Polynomial
from ._profiles import Sinusoidal as Sinusoidal
from ._profiles import profile_fields as profile_fields
from ._quadrature import GaussPanels as GaussPanels
from ._quadrature import GridRule as GridRule
from ._scene import BVP as BVP
from ._scene import Drive as Drive
from ._scene import Mode as Mode
from ._scene import Rod as Rod
from ._scene import Scene as Scene
from ._scene import Settings as Settings
from ._scene import check_structure as check_structure
from ._scheme import AbstractScheme as AbstractScheme
from ._scheme import Spatial as Spatial
from ._simulate import Result as Result
from ._simulate import as_scheme as as_scheme
from ._simulate import simulate as simulate
from ._stack import stack_scenes as stack_scenes
from ._time import AbstractTimeEvaluation as AbstractTimeEvaluation
from ._time import Auto as Auto
from ._time import Direct as Direct
from ._time import Spectral as Spectral
from ._validity import SimulationError as SimulationError
from ._validity import Validity as Validity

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
from ._natural import NaturalFrequencies as NaturalFrequencies  # noqa: E402
from ._natural import natural_frequencies as natural_frequencies  # noqa: E402
from ._response import FrequencyResponse as FrequencyResponse  # noqa: E402
from ._response import frequency_response as frequency_response  # noqa: E402
