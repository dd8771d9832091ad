r"""The independent reference of the jaxrod model, shared by the tests and the benchmarks.

numpy / scipy / mpmath only: it never imports jaxrod (``tests/test_reference.py`` checks this by
parsing its imports). It shares nothing with the code under test but the model's equations
(`_spec.py`). One description of a rod and its modes (:class:`SceneSpec`, :class:`ModeSpec`,
analytic profiles with hand-written derivatives) and one set of solvers, each returning a
:class:`Reference` (theta, kappa, r, b, BVP condition numbers, an error estimate, and ``ok`` /
``reason`` where the reference itself cannot resolve r):

* :func:`closed_form` -- a uniform rod by (3.33), exponentials $e^{\pm\alpha_\pm s}$; r by adaptive
  quadrature of the exact theta. Also the building blocks (:func:`alpha_pm`,
  :func:`characteristic_roots`, :func:`closed_form_derivs`) and :func:`closed_form_theta_mp`.
* :func:`prefix_reference` -- the prefix scheme (Appendix A.1): exact matrix exponentials per
  prefix, panel-doubling Gauss-Legendre for r, BVPs in mpmath where ill-conditioned.
* :func:`continuous_reference` -- the continuous scheme (eq. 4.4): one DOP853 pass (rtol 1e-13) of
  b together with the quadrature states, stopped at every output point; an error estimate from a
  second pass.
* :func:`reference` -- either scheme, floating-point warnings of blow-up cases silenced.
* mpmath cross-checks (:func:`mp_continuous_point`, :func:`mp_prefix_point`) and the model's
  residual (:func:`ode_residual_terms`).

``python -m benchmarks.reference --selfcheck [--fast]`` cross-checks the solvers against each other
and against mpmath.

Example:
    >>> from benchmarks import reference as ref
    >>> spec = ref.SceneSpec(length=1.0, radius=ref.Constant(1.0), youngs_modulus=10.0, P=1.0,
    ...                      modes=(ref.ModeSpec(2.0, (1, 0, 0, 0), (0, 1, 0, 0)),))
    >>> s, t = [0.0, 0.5, 1.0], [0.0, 1.0]
    >>> a, b = ref.closed_form(spec, s, t), ref.prefix_reference(spec, s, t)
    >>> bool(abs(a.r - b.r).max() < 1e-12)
    True
"""

import warnings

import numpy as np
import scipy.integrate

from ._bvp import bvp_initial_state as bvp_initial_state
from ._closed_form import alpha_pm as alpha_pm
from ._closed_form import characteristic_roots as characteristic_roots
from ._closed_form import closed_form as closed_form
from ._closed_form import closed_form_derivs as closed_form_derivs
from ._closed_form import closed_form_theta_mp as closed_form_theta_mp
from ._closed_form import frozen_roots as frozen_roots
from ._closed_form import uniform_roots as uniform_roots
from ._continuous import continuous_reference as continuous_reference
from ._expm import expm_batch as expm_batch
from ._mpmath import mp_continuous_point as mp_continuous_point
from ._mpmath import mp_prefix_point as mp_prefix_point
from ._prefix import prefix_reference as prefix_reference
from ._result import THETA_RESOLVABLE as THETA_RESOLVABLE
from ._result import Reference as Reference
from ._result import ReferenceFailed as ReferenceFailed
from ._spec import Antenna as Antenna
from ._spec import Constant as Constant
from ._spec import Exponential as Exponential
from ._spec import ModeSpec as ModeSpec
from ._spec import Polynomial as Polynomial
from ._spec import SceneSpec as SceneSpec
from ._spec import SeedLiteralBPrime as SeedLiteralBPrime
from ._spec import Sinusoidal as Sinusoidal
from ._spec import amp_factor as amp_factor
from ._spec import coefficients as coefficients
from ._spec import companion as companion
from ._spec import ode_coefficients as ode_coefficients
from ._spec import ode_residual_terms as ode_residual_terms
from ._spec import sperm_number as sperm_number

REFERENCE_VERSION = "6"  # bump when the numerics change (invalidates benchmarks/_cache)


def reference(spec, scheme, s=None, t=None, **kw) -> Reference:
    """The reference of either scheme ("prefix" or "continuous").

    Overflow and similar floating-point warnings are expected in blow-up cases and handled
    explicitly (non-finite values make the reference fail), so they are silenced here.
    """
    if scheme not in ("prefix", "continuous"):
        raise ValueError(f"`scheme` must be 'prefix' or 'continuous', got {scheme!r}")
    fn = prefix_reference if scheme == "prefix" else continuous_reference
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", scipy.integrate.IntegrationWarning)
        return fn(spec, s, t, **kw)
