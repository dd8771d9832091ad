"""What every reference returns, and the failure it reports instead of noise."""

from __future__ import annotations

import dataclasses

import numpy as np

EPS = np.finfo(np.float64).eps
THETA_RESOLVABLE = 1e3  # |theta| above this (rad) cannot be resolved by the reference in double


class ReferenceFailed(RuntimeError):
    pass


@dataclasses.dataclass
class Reference:
    """One reference solution on output points `s` and frame times `t`.

    Attributes:
        scheme: "continuous", "prefix" or "closed_form".
        s, t: (N,), (T,).
        r: (T, N, 2) (NaN where the reference cannot resolve it).
        theta, kappa: (T, N). kappa = d theta / ds (continuous: including the rho' part of the
            amplitude; prefix: the prefix's own derivative at its end, coefficients frozen).
        err_est: (N,) estimated max over frames of |r - r_exact| (length units).
        ok, reason: whether r is resolved everywhere, and why not.
        b: (modes, 2, 4, N): (b, b', b'', b''') of b1 (cos) and b2 (sin) at each s_i.
        bvp_cond: (modes, 2, N) 2-norm condition number of each BVP's 4x4 system (NaN for IVP
            modes; the same at every point in the continuous scheme).
        info, seconds: diagnostics.
    """

    scheme: str
    s: np.ndarray
    t: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    err_est: np.ndarray
    ok: bool = True
    reason: str = ""
    info: dict = dataclasses.field(default_factory=dict)
    seconds: float = 0.0
    kappa: np.ndarray | None = None
    b: np.ndarray | None = None
    bvp_cond: np.ndarray | None = None

    @property
    def tip(self):
        return self.r[:, -1, :]

    def at(self, idx) -> Reference:
        """The same reference on the output points `s[idx]`."""
        idx = np.asarray(idx)

        def pick(x, axis):
            return None if x is None else np.take(x, idx, axis=axis)

        return dataclasses.replace(
            self,
            s=self.s[idx],
            r=self.r[:, idx],
            theta=self.theta[:, idx],
            err_est=self.err_est[idx],
            kappa=pick(self.kappa, 1),
            b=pick(self.b, -1),
            bvp_cond=pick(self.bvp_cond, -1),
            info=dict(self.info),
        )


def failed(scheme, s, t, reason, **info) -> Reference:
    nan = np.full((len(t), len(s)), np.nan)
    return Reference(
        scheme,
        s,
        t,
        np.stack([nan, nan], -1),
        nan,
        np.full(len(s), np.inf),
        False,
        reason,
        info,
        kappa=nan.copy(),
    )
