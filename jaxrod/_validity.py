r"""What a result can be trusted for: the validity report every `jaxrod.simulate` result carries."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

#: A power balance whose numerical error estimate is this large (relative) is not resolved: it
#: checks less than two digits (too few frames or nodes for the period's harmonics).
POWER_ERROR_LIMIT = 1e-2


class SimulationError(RuntimeError):
    """A solve that overflowed, failed, or could not be resolved (see the validity report)."""


class Validity(eqx.Module):
    r"""What a result can be trusted for.

    Attributes:
        finite: every computed output and mode coefficient is finite.
        ode_ok: the ODE solver reported success (always true for the exact matrix exponential).
        ode_steps: the solver's step count (0 for the matrix exponential).
        quad_error: estimated max error of $r$ from the quadrature (a higher-order rule on the
            same panels, at the frames of largest $|\theta|$ and evenly spread frames).
        quad_tol: the tolerance `quad_error` is held to.
        bvp_cond: the largest condition number of a $4\times4$ BVP system (1 without BVP modes).
        bvp_cond_limit: above this the BVP solution has too few correct digits.
        max_abs_theta: $\max_{s,t}|\theta|$ (exact over all $t$ for a single mode; for several
            modes the sum of their amplitudes, an upper bound).
        max_abs_kappa: $\max_{s,t}|\partial_s\theta|$, likewise, at the output points.
        kappa_limit: the small-curvature limit of the model (the seed's Section 6.3.1 says
            $\kappa \gtrsim 20$ leaves it).
        min_structure: the smallest of $R$, $\rho$, $B$ at every point the quadrature evaluated
            (sampled, not proved: the scene reader proves positivity of expression profiles).
        time_error: the error estimate of the time evaluation (0 for the direct evaluation).
        quad_nodes, quad_panels, quadrature: the quadrature rule that was used.
        refinements: how many times the panels were doubled to meet `quad_tol`.
        time_evaluation: how $r$ was evaluated at the frames (`"direct"` or `"spectral"`).
        model: the rod's model, `"seed"` (the seed's (4.4)) or `"consistent"`
            (`jaxrod.model._consistent`); the report names the consistent one.
        medium: `"viscous"` for a scene with a medium (`jaxrod.Viscous`), else `""`; the
            report's model line names it with `medium_normal` (the mean $\xi_\perp$) and
            `sperm_number` (per mode, as `jaxrod.propulsion` defines it).
        power_in, power_out, power_tol: the power balance of `jaxrod.propulsion` (None
            elsewhere): the mean power the driven end puts in, the mean power the fluid
            dissipates, and the tolerance of their relative difference (from the propulsion's
            own quadrature and time error estimates, `power_error`, and the linear theory's
            neglected order, $\max|\theta|^2$); beyond it, or with `power_error` of
            `POWER_ERROR_LIMIT` or more (the balance not resolved), the result is not `ok`.
        power_note: why `jaxrod.propulsion` checked no power balance (the report says it).
    """

    finite: Bool[Array, ""]
    ode_ok: Bool[Array, ""]
    ode_steps: Int[Array, ""]
    quad_error: Float[Array, ""]
    quad_tol: Float[Array, ""]
    bvp_cond: Float[Array, ""]
    bvp_cond_limit: Float[Array, ""]
    max_abs_theta: Float[Array, ""]
    max_abs_kappa: Float[Array, ""]
    kappa_limit: Float[Array, ""]
    min_structure: Float[Array, ""]
    time_error: Float[Array, ""]
    quad_nodes: int = eqx.field(static=True)
    quad_panels: int = eqx.field(static=True)
    quadrature: str = eqx.field(static=True, default="gauss")
    refinements: int = eqx.field(static=True, default=0)
    time_evaluation: str = eqx.field(static=True, default="direct")
    model: str = eqx.field(static=True, default="seed")
    medium: str = eqx.field(static=True, default="")
    medium_normal: Float[Array, ""] | None = None
    sperm_number: Float[Array, " k"] | None = None
    power_in: Float[Array, ""] | None = None
    power_out: Float[Array, ""] | None = None
    power_tol: Float[Array, ""] | None = None
    power_error: Float[Array, ""] | None = None
    power_note: str = eqx.field(static=True, default="")

    def _rule(self) -> str:
        if self.quadrature == "grid":
            return "8th-order rule on the output grid"
        return f"{self.quad_panels} panel(s) x {self.quad_nodes} Gauss nodes"

    def _xp(self):
        """`jnp` when any figure is traced, else NumPy: a concrete report is judged on the host,
        with no eager JAX operation (each compiles a small program on its first use in a
        process). One choice for every property, so that they combine."""
        figures = (
            self.finite,
            self.ode_ok,
            self.quad_error,
            self.quad_tol,
            self.time_error,
            self.bvp_cond,
            self.bvp_cond_limit,
            self.min_structure,
            self.max_abs_kappa,
            self.kappa_limit,
            self.power_in,
            self.power_out,
            self.power_tol,
            self.power_error,
        )
        return jnp if any(isinstance(v, jax.core.Tracer) for v in figures) else np

    @property
    def quad_ok(self):
        xp = self._xp()
        return xp.asarray(self.quad_error) <= xp.asarray(self.quad_tol)

    @property
    def time_ok(self):
        """The time evaluation's own error (spectral truncation) is within `quad_tol` too."""
        xp = self._xp()
        return xp.asarray(self.time_error) <= xp.asarray(self.quad_tol)

    @property
    def bvp_ok(self):
        xp = self._xp()
        return xp.asarray(self.bvp_cond) <= xp.asarray(self.bvp_cond_limit)

    @property
    def power_mismatch(self):
        """|power_in - power_out| / max(|power_in|, |power_out|) (None
        without a power balance; 0 when both are 0)."""
        if self.power_in is None:
            return None
        xp = self._xp()
        pin, pout = xp.asarray(self.power_in), xp.asarray(self.power_out)
        scale = xp.maximum(xp.abs(pin), xp.abs(pout))
        return xp.where(scale > 0, xp.abs(pin - pout) / xp.where(scale > 0, scale, 1.0), 0.0)

    @property
    def power_ok(self):
        """The power balance holds to `power_tol` (true without one)."""
        xp = self._xp()
        if self.power_in is None:
            return xp.asarray(True)
        tol, error = xp.asarray(self.power_tol), xp.asarray(self.power_error)
        return (self.power_mismatch <= tol) & (error < POWER_ERROR_LIMIT)

    @property
    def structure_ok(self):
        """$R$, $\\rho$, $B$ positive and finite at every evaluated point."""
        xp = self._xp()
        m = xp.asarray(self.min_structure)
        return xp.isfinite(m) & (m > 0)

    @property
    def ok(self):
        """The numerics can be trusted: finite, solved, resolved, well-conditioned."""
        xp = self._xp()
        return (
            xp.asarray(self.finite)
            & xp.asarray(self.ode_ok)
            & self.quad_ok
            & self.time_ok
            & self.bvp_ok
            & self.structure_ok
            & (True if self.power_in is None else self.power_ok)
        )

    @property
    def model_ok(self):
        """`ok`, and the small-curvature assumption of the model holds."""
        xp = self._xp()
        return self.ok & (xp.asarray(self.max_abs_kappa) <= xp.asarray(self.kappa_limit))

    def problems(self) -> list[str]:
        """Human-readable list of what is wrong (empty when `model_ok`)."""
        out = []
        if not bool(self.finite):
            out.append("non-finite values (overflow of the growing ODE solutions, or NaN)")
        if not bool(self.ode_ok):
            out.append("the ODE solver did not succeed (max_steps or step-size failure)")
        if not bool(self.structure_ok):
            out.append(
                f"the rod's structure is not positive: min(R, rho, B) = "
                f"{float(self.min_structure):.6g} at an evaluated point"
            )
        if not bool(self.quad_ok):
            out.append(
                f"quadrature unresolved: error estimate {float(self.quad_error):.3g} > tolerance "
                f"{float(self.quad_tol):.3g} (theta turns too fast for {self._rule()})"
            )
        if not bool(self.time_ok):
            out.append(
                f"time evaluation unresolved: {self.time_evaluation} error estimate "
                f"{float(self.time_error):.3g} > tolerance {float(self.quad_tol):.3g}"
            )
        if not bool(self.bvp_ok):
            out.append(
                f"ill-conditioned boundary-value system: cond {float(self.bvp_cond):.3g} > "
                f"{float(self.bvp_cond_limit):.3g}"
            )
        if self.power_in is not None and not bool(self.power_ok):
            out.append(
                f"power balance broken: put in {float(self.power_in):.6g}, dissipated "
                f"{float(self.power_out):.6g} (relative difference "
                f"{float(self.power_mismatch):.3g}, tolerance {float(self.power_tol):.3g}; "
                f"numerical error estimate {float(self.power_error):.3g})"
            )
        if float(self.max_abs_kappa) > float(self.kappa_limit) or not math.isfinite(
            float(self.max_abs_kappa)
        ):
            out.append(
                f"outside the small-curvature model: max |kappa| = {float(self.max_abs_kappa):.3g}"
                f" > {float(self.kappa_limit):.3g} (seed Section 6.3.1)"
            )
        return out

    def as_dict(self) -> dict:
        """Plain Python values, for JSON reports."""
        d = {
            name: (bool(v) if np.asarray(v).dtype == bool else float(v))
            for name, v in [
                ("ok", self.ok),
                ("model_ok", self.model_ok),
                ("finite", self.finite),
                ("ode_ok", self.ode_ok),
                ("quad_error", self.quad_error),
                ("quad_tol", self.quad_tol),
                ("bvp_cond", self.bvp_cond),
                ("bvp_cond_limit", self.bvp_cond_limit),
                ("max_abs_theta", self.max_abs_theta),
                ("max_abs_kappa", self.max_abs_kappa),
                ("kappa_limit", self.kappa_limit),
                ("min_structure", self.min_structure),
                ("time_error", self.time_error),
            ]
        }
        d["ode_steps"] = int(self.ode_steps)
        d["quad_nodes"] = self.quad_nodes
        d["quad_panels"] = self.quad_panels
        d["quadrature"] = self.quadrature
        d["refinements"] = self.refinements
        d["time_evaluation"] = self.time_evaluation
        d["problems"] = self.problems()
        if self.model != "seed":
            d["model"] = self.model
        if self.medium:
            d["medium"] = self.medium
            if self.medium_normal is not None:
                d["medium_normal"] = float(self.medium_normal)
            if self.sperm_number is not None:
                d["sperm_number"] = [float(x) for x in np.ravel(self.sperm_number)]
        if self.power_in is not None:
            d["power_in"] = float(self.power_in)
            d["power_out"] = float(self.power_out)
            d["power_tol"] = float(self.power_tol)
            d["power_error"] = float(self.power_error)
            d["power_mismatch"] = float(self.power_mismatch)
            d["power_ok"] = bool(self.power_ok)
        return d

    def medium_line(self) -> str:
        """The medium in words (empty in a vacuum): `in a viscous medium: normal xi = ..., Sp =
        ...` (the mean normal drag coefficient, the sperm number of each mode)."""
        if not self.medium:
            return ""
        text = f"in a {self.medium} medium"
        parts = []
        if self.medium_normal is not None:
            parts.append(f"normal xi = {float(self.medium_normal):.4g}")
        if self.sperm_number is not None:
            parts.append(
                "Sp = " + ", ".join(f"{float(x):.4g}" for x in np.ravel(self.sperm_number))
            )
        return text + (": " + ", ".join(parts) if parts else "")

    def report(self) -> str:
        """A short multi-line summary."""
        status = (
            "valid"
            if bool(self.model_ok)
            else ("numerics ok, MODEL INVALID" if bool(self.ok) else "INVALID")
        )
        refined = f", {self.refinements} refinement(s)" if self.refinements else ""
        time = (
            f"; time evaluation {self.time_evaluation} (error {float(self.time_error):.3g})"
            if self.time_evaluation != "direct"
            else ""
        )
        lines = [
            f"validity: {status}",
            f"  max |theta| = {float(self.max_abs_theta):.4g} rad, max |kappa| = "
            f"{float(self.max_abs_kappa):.4g} (limit {float(self.kappa_limit):.3g})",
            f"  quadrature error estimate = {float(self.quad_error):.3g} (tol "
            f"{float(self.quad_tol):.3g}; {self._rule()}{refined}){time}",
            f"  ODE: {'ok' if bool(self.ode_ok) else 'FAILED'} ({int(self.ode_steps)} steps); "
            f"finite: {bool(self.finite)}; BVP cond = {float(self.bvp_cond):.3g}",
        ]
        if self.model != "seed":
            lines.append(
                f"  model: {self.model} (n1' = mu y_tt, (B theta')' + n1 = J theta_tt; not the "
                "seed's (4.4))"
            )
        if self.medium:
            lines.append(f"  model: {self.medium_line()}")
        if self.power_in is not None:
            lines.append(
                f"  power balance: {'ok' if bool(self.power_ok) else 'BROKEN'}: put in at the "
                f"driven end {float(self.power_in):.6g}, dissipated {float(self.power_out):.6g}"
                f" (relative difference {float(self.power_mismatch):.3g}, tolerance "
                f"{float(self.power_tol):.3g}, of it numerical {float(self.power_error):.3g})"
            )
        elif self.power_note:
            lines.append(f"  power balance: {self.power_note}")
        lines += [f"  problem: {p}" for p in self.problems()]
        return "\n".join(lines)
