"""fitting: recover a rod's R(s), gamma/delta and more from an observed path (`jaxrod fit`)."""

from ._batch import BatchEntry as BatchEntry
from ._batch import fit_batch as fit_batch
from ._fit import FitError as FitError
from ._fit import FitResult as FitResult
from ._fit import fit as fit
from ._initial import build_problem as build_problem
from ._initial import estimate_period as estimate_period
from ._problem import FIT_NAMES as FIT_NAMES
from ._problem import FitConfig as FitConfig
from ._problem import FitConfigError as FitConfigError
from ._problem import Problem as Problem
from ._problem import params_from_scene as params_from_scene
from ._report import write_outputs as write_outputs
from ._synthetic import synthetic_target as synthetic_target
from ._target import MissingKeyError as MissingKeyError
from ._target import NonFiniteError as NonFiniteError
from ._target import NotIncreasingError as NotIncreasingError
from ._target import Target as Target
from ._target import TargetError as TargetError
from ._target import TargetFileError as TargetFileError
from ._target import TargetShapeError as TargetShapeError
from ._target import TargetValueError as TargetValueError
from ._target import TooFewPointsError as TooFewPointsError
from ._target import load_target as load_target
from ._target import validate_target as validate_target
from ._uncertainty import analyse as analyse
