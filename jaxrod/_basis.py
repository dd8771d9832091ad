r"""`jaxrod.theta_basis`: the linear map from the initial conditions $\gamma$, $\delta$ to $\theta$.

For a fixed structure, $\theta$ is linear in $\gamma$, $\delta$:
$\theta(s,t) = \sum_\text{modes}\sum_j \beta_j(s)\,(\gamma_j\cos(mPt) + \delta_j\sin(mPt))$ —
what fitting uses to start $\gamma$/$\delta$ by linear least squares.

In a viscous medium the cos and sin parts of a mode are one complex amplitude
(`jaxrod.model._medium`): $\Theta(s) = \sum_j\beta_j(s)\,(\gamma_j + i\delta_j)$ with complex
$\beta_j$, and $\theta = \mathrm{Re}\,\Theta\cos(mPt) + \mathrm{Im}\,\Theta\sin(mPt)$, i.e.
$\theta = \sum_j[(\mathrm{Re}\beta_j\gamma_j - \mathrm{Im}\beta_j\delta_j)\cos(mPt) +
(\mathrm{Im}\beta_j\gamma_j + \mathrm{Re}\beta_j\delta_j)\sin(mPt)]$: two real functions of
$s$ per coefficient; in a vacuum $\beta_j$ is real and this is the line above.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._simulate import as_scheme
from .model._medium import check_medium_options
from .model._options import AMPLITUDES, amplitude_factor, check_choice
from .model._scene import Scene
from .schemes import _drive
from .schemes._medium import medium_theta_basis


def theta_basis(scene: Scene, scheme=None, *, s=None, amplitude: str | None = None):
    r"""The linear map from initial conditions to $\theta$, for fitting $\gamma$/$\delta$.

    Args:
        scene: a scene whose modes are all initial-value modes.
        scheme: as in `jaxrod.simulate` (its ODE solver and tolerances are used; default the
            scene's).
        s: `(N,)` points (default as in `simulate`).
        amplitude: as in `jaxrod.simulate`.

    Returns:
        `(n_modes, 4, N)` array of $\beta_j(s)$ (at prefix ends, for the prefix scheme); complex
        for a scene with a medium (module docstring; the continuous scheme and
        `amplitude="equation"` only).

    Example:
        >>> import jax; jax.config.update("jax_enable_x64", True)
        >>> import jaxrod
        >>> scene = jaxrod.Scene(jaxrod.Rod(1.0, 0.3, 1.0, 50.0),
        ...                      jaxrod.Drive(1.0, [jaxrod.Mode(1.0, [0.0] * 4, [0.0] * 4)]))
        >>> jaxrod.theta_basis(scene, s=[0.0, 0.5, 1.0]).shape
        (1, 4, 3)
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"`scene` must be a jaxrod.Scene, got {type(scene).__name__}.")
    if any(mode.is_bvp for mode in scene.drive.modes):
        raise ValueError("`theta_basis` needs initial-value modes (gamma/delta), not `bvp`.")
    scheme = as_scheme(scene.settings.scheme if scheme is None else scheme)
    amplitude = check_choice(
        scene.settings.amplitude if amplitude is None else amplitude, "amplitude", AMPLITUDES
    )
    if s is None:
        s = np.linspace(0.0, float(scene.rod.length), scene.settings.points + 1)
    s = jnp.asarray(s, jnp.result_type(float))
    if scene.medium is not None:
        check_medium_options(scene.rod, scene.medium, scheme.name, amplitude)
        return _medium_theta_basis(scene, scheme, s)
    return _theta_basis(scene, scheme, s, amplitude)


@eqx.filter_jit
def _medium_theta_basis(scene, scheme, s):
    return medium_theta_basis(scheme, scene, s)


@eqx.filter_jit
def _theta_basis(scene, scheme, s, amplitude):
    rod, drive = scene.rod, scene.drive
    dtype = s.dtype
    table = _drive.ModeTable.of(drive)
    omega, omega_modes, m_modes = _drive.frequencies(table, drive.P, dtype)
    rho = jax.vmap(rod.density)(s)
    if scheme.name == "continuous":
        phi, _, _ = scheme.fundamental(rod, omega, s)
    else:
        phi = scheme.propagator(rod, omega, s, s[:, None])[:, 0]
    rows = phi[:, jnp.asarray(table.index), 2, :]  # (N, n_modes, 4)
    f = amplitude_factor(
        amplitude, omega_modes[None, :], m_modes[None, :], drive.P, rho[:, None]
    )  # (N, k)
    return jnp.transpose(f[:, :, None] * rows, (1, 2, 0))
