r"""Physical end conditions of the rod, translated once into linear conditions on $b$.

The model's unknown is $b$, the Fourier coefficient of the normal force $n_1$ (3.18), for one
angular frequency $\omega = mP$: $n_1 = b_1\cos\omega t + b_2\sin\omega t$. The physical
quantities at an end follow from the seed's equations, linearised for small $\theta$ as everywhere
in the model:

- **Displacement.** The $\mathbf d_1$ component of (3.7) is $\partial_s n_1 = \rho\,\partial_t^2 y$
  with $y$ the transverse displacement ($y = \int_0^s\theta\,ds'$ plus the base's own motion, from
  (3.6)); its Fourier coefficient is $y = -b'/(\omega^2\rho)$. So **position fixed** ($y = 0$)
  $\iff b' = 0$, and a prescribed displacement $y = h$ is $b' = -\omega^2\rho\,h$.
- **Angle.** (3.28)/(4.9): $\theta = -b''/(\omega^2\rho)$ ($\rho$ pointwise, Section 5.3). So
  **angle fixed** ($\theta = 0$) $\iff b'' = 0$, and a prescribed angle $\theta = \alpha$ is
  $b'' = -\omega^2\rho\,\alpha$.
- **Shear.** $n_1$ is the shear force: **no shear** ($n_1 = 0$) $\iff b = 0$.
- **Moment.** The bending moment is $B\,\partial_s\theta$ (the $\mathbf d_2$ couple of (3.13),
  $u_2 = \theta'$). With $\theta = -b''/(\omega^2\rho)$ and $\rho$ pointwise,
  $\theta' = -(b'''\rho - b''\rho')/(\omega^2\rho^2)$, so **no moment** ($\theta' = 0$)
  $\iff b''' - (\rho'/\rho)\,b'' = 0$, i.e. $b''' = 0$ where $\rho$ is constant. (This is the
  curvature the simulator reports, `kappa`, set to zero.)

Each end has two conditions:

- `"clamped"`: $y = 0$, $\theta = 0$: $b' = 0$, $b'' = 0$;
- `"pinned"`: $y = 0$, no moment: $b' = 0$, $b''' - (\rho'/\rho)b'' = 0$;
- `"free"`: no shear, no moment: $b = 0$, $b''' - (\rho'/\rho)b'' = 0$;
- `"sliding"`: $\theta = 0$, no shear: $b'' = 0$, $b = 0$;
- `Heaved(h, phase)`: $y = h\cos(\omega t - \phi)$, $\theta = 0$: $b'' = 0$ and
  $b' = -\omega^2\rho h\cos\phi$ for the cos component $b_1$, $-\omega^2\rho h\sin\phi$ for the
  sin component $b_2$;
- `Heaved(h, phase, angle="free")`: the same $y$ with no moment in place of $\theta = 0$ (a
  pinned end that is moved): the pinned rows, $b'$ as above and $b''' - (\rho'/\rho)b'' = 0$;
- `Pitched(a, phase)`: $y = 0$, $\theta = a\cos(\omega t - \phi)$: $b' = 0$ and
  $b'' = -\omega^2\rho a\cos\phi$ ($b_1$), $-\omega^2\rho a\sin\phi$ ($b_2$).

A driven end is a clamped end that is moved (a heave with its angle free a pinned one): with its
drive off it is `"clamped"` (`"pinned"`). The cos
component $b_1$ and the sin component $b_2$ share the operator and the rows; only the values of a
driven end differ (since $h\cos(\omega t - \phi) = h\cos\phi\cos\omega t + h\sin\phi\sin\omega t$).

These are the classical conditions of a beam with rotary inertia: for uniform $\rho$ the model is
$(B y'')'' = \omega^2(\rho y - (\rho I y')')$ in $y$, whose free end has $B y'' = 0$ and
$(B y'')' + \omega^2\rho I y' = 0$, i.e. $\theta' = 0$ and $n_1 = 0$ above (3.16).

The simulator draws $r = r_0 + \int_0^s(\cos\theta, \sin\theta)\,ds'$ with the base fixed at $r_0$:
for a heaved base, $r$ is the rod seen from its moving base; the displacement of the rod itself is
$y$ above. Physical conditions assume the equation's amplitude (4.9) and the continuous scheme
(in the prefix scheme "L" is the end of each prefix).

With `model="consistent"` the unknown is $z = (n_1, -\omega^2\mu y, -\omega^2\mu\theta,
-\omega^2\mu\theta')$ (`jaxrod.model._consistent`): the same rows and values with $\rho$ the mass
per length $\mu$, except that no moment is exactly $z_3 = 0$ ($g = 0$ in the rows below). In a
viscous medium (`jaxrod.model._medium`) the rows are these and a driven end's values complex,
with $\rho \to \tilde\rho = \rho + i\xi_\perp/\omega$: in the seed's model the no-moment row
$b''' - (\tilde\rho'/\tilde\rho)b''$ is complex (`medium_end_rows`), and a loaded end's
rows hold $\tilde\rho$ (`medium_loaded_rows`; its point loads take no drag).

Why this module is long: it is the one table from every kind of end (classical, driven, loaded;
vacuum and medium) to rows, values and null spaces of $b$ or $z$, each beside the derivation it
comes from; the modal analysis, the resonance curves and the BVP path all read their ends from it.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._end_table import loaded_table
from ._medium import (
    as_medium,
    check_medium_options,
    medium_drive_values,
    medium_end_rows,
    medium_loaded_rows,
)
from ._profiles import _is_concrete, _scalar
from ._scene import BVP, Mode, Rod

KINDS = ("clamped", "pinned", "free", "sliding")
DRIVEN = ("heaved", "pitched")
ANGLES = ("held", "free")  # a heaved end's angle: theta = 0, or no moment


def _finite(value, name):
    if _is_concrete(value):
        v = float(np.asarray(value))
        if not np.isfinite(v):
            raise ValueError(f"`{name}` must be finite, got {v!r}.")


class Heaved(eqx.Module):
    r"""An end moved sideways, $y = h\cos(\omega t - \phi)$, with its angle held or free.

    `angle="held"` (the default) holds $\theta = 0$ (a moving clamp); `angle="free"` leaves the
    end free to turn, with no moment ($B\theta' = 0$): the hinged heave of a rod held in an optical
    trap or on a pivot that is moved. With its drive off, a held heave is a clamped end and a free
    one a pinned end.

    Args:
        amplitude: $h$, the transverse displacement amplitude (length units).
        phase: $\phi$ (radians, default 0).
        angle: `"held"` ($\theta = 0$) or `"free"` (no moment).

    Raises:
        ValueError: a non-finite amplitude or phase, or another `angle`, naming it.
    """

    amplitude: Float[Array, ""]
    phase: Float[Array, ""]
    angle: str = eqx.field(static=True)

    def __init__(self, amplitude, phase=0.0, angle="held"):
        self.amplitude = _scalar(amplitude, "amplitude")
        self.phase = _scalar(phase, "phase")
        _finite(self.amplitude, "amplitude")
        _finite(self.phase, "phase")
        if not (isinstance(angle, str) and angle.strip().lower() in ANGLES):
            raise ValueError(
                f"`angle` must be one of {', '.join(map(repr, ANGLES))} (the heaved end's angle "
                f"held at 0, or free with no moment), got {angle!r}."
            )
        self.angle = angle.strip().lower()


class Pitched(eqx.Module):
    r"""An end held in place and rotated: $y = 0$, $\theta = a\cos(\omega t - \phi)$.

    Args:
        angle: $a$, the angle amplitude (radians).
        phase: $\phi$ (radians, default 0).
    """

    angle: Float[Array, ""]
    phase: Float[Array, ""]

    def __init__(self, angle, phase=0.0):
        self.angle = _scalar(angle, "angle")
        self.phase = _scalar(phase, "phase")
        _finite(self.angle, "angle")
        _finite(self.phase, "phase")


#: Which loads each kind of end can carry (a clamped end holds y and theta: none; a pinned end
#: holds y: no mass or spring; a sliding end holds theta: no rotary inertia or torsion).
_LOADS = ("mass", "inertia", "spring", "torsion")
_ALLOWED = {
    "free": _LOADS,
    "pinned": ("inertia", "torsion"),
    "sliding": ("mass", "spring"),
    "clamped": (),
}


class End(eqx.Module):
    r"""An undriven end that carries loads: a point mass $M$ and its rotary inertia $J_e$, a
    translational spring $k$ and a torsional spring $\kappa$ (to ground).

    With $n_1$, $M = B\theta'$ what the part beyond $s$ exerts on the part before it (so that
    $n_1' = \mu y_{tt}$), the tip's mass obeys $M y_{tt} = -n_1 - k y$ and its rotation
    $J_e\theta_{tt} = -M - \kappa\theta$; per mode, at $s = L$:

    $$n_1 = (\omega^2 M - k)\,y, \qquad B\theta' = (\omega^2 J_e - \kappa)\,\theta,$$

    and at $s = 0$ the same with the signs of the right sides reversed. A pinned end keeps
    $y = 0$ in place of the force condition, a sliding end $\theta = 0$ in place of the moment's.
    `jaxrod.natural_frequencies`, `jaxrod.frequency_response`, `jaxrod.boundary_bvp` and
    `jaxrod.boundary_mode` (so `jaxrod.simulate`) take loaded ends, in either model (the rows in $b$
    or $z$ are derived in `loaded_rows`; they depend on $\omega$, so a BVP holds them at its mode's
    $\omega = mP$), in a vacuum or a viscous medium (`medium_loaded_rows`: the same conditions,
    the state scaled by $\tilde\rho$; the loads take no drag). A loaded end is not driven: drive
    the other end.

    Args:
        kind: `"free"`, `"pinned"`, `"sliding"` (or `"clamped"`, which carries nothing).
        mass, inertia, spring, torsion: $M$, $J_e$, $k$, $\kappa \ge 0$ (default 0).

    Raises:
        ValueError: a negative or non-finite load, or one the kind holds fixed (a mass on a
            clamped end, a torsional spring on a sliding one), naming it.

    Example:
        >>> import jaxrod
        >>> rod = jaxrod.Rod(1.0, 0.01, youngs_modulus=1e4, model="consistent")
        >>> tip = jaxrod.End("free", mass=0.2)
        >>> modes = jaxrod.natural_frequencies(rod, 2, ("clamped", tip), shapes=False)
    """

    kind: str = eqx.field(static=True)
    mass: Float[Array, ""]
    inertia: Float[Array, ""]
    spring: Float[Array, ""]
    torsion: Float[Array, ""]

    def __init__(self, kind, *, mass=0.0, inertia=0.0, spring=0.0, torsion=0.0):
        if not (isinstance(kind, str) and kind.strip().lower() in KINDS):
            raise ValueError(f"`kind` must be one of {', '.join(map(repr, KINDS))}, got {kind!r}.")
        self.kind = kind.strip().lower()
        values = dict(mass=mass, inertia=inertia, spring=spring, torsion=torsion)
        for name, value in values.items():
            v = _scalar(value, name)
            if _is_concrete(v):
                x = float(np.asarray(v))
                shown = value if isinstance(value, (int, float)) else x  # as given, not rounded
                if not (np.isfinite(x) and x >= 0):
                    raise ValueError(f"`{name}` must be finite and >= 0, got {shown!r}.")
                if x != 0 and name not in _ALLOWED[self.kind]:
                    held = {"clamped": "y and theta", "pinned": "y", "sliding": "theta"}
                    carries = ", ".join(_ALLOWED[self.kind])
                    raise ValueError(
                        f"`{name}` = {shown!r} on a {self.kind} end: it holds {held[self.kind]} "
                        f"fixed, so it carries "
                        + (f"only {carries}." if carries else "no loads (use another kind).")
                    )
            setattr(self, name, v)

    @property
    def loaded(self) -> bool:
        """Whether any load is (possibly) nonzero (traced loads count as loaded)."""
        values = (self.mass, self.inertia, self.spring, self.torsion)
        return not all(_is_concrete(v) and float(np.asarray(v)) == 0 for v in values)


class LoadedEnds(eqx.Module):
    """The two ends' kinds (indices into `KINDS`) and loads `(2, 4)` (mass, inertia, spring,
    torsion): what the modal analysis takes in place of the kinds alone when an end is loaded."""

    kinds: Array
    loads: Array


def end_loads(end):
    """`(mass, inertia, spring, torsion)` of an end: zeros unless it is a `jaxrod.End`."""
    dtype = jnp.result_type(float)
    if isinstance(end, End):
        return jnp.stack([end.mass, end.inertia, end.spring, end.torsion]).astype(dtype)
    return jnp.zeros(4, dtype)


def as_end(end, name="end"):
    """A validated end: one of `KINDS` (a string), a `Heaved`, a `Pitched`, or a loaded `End`
    (an `End` with no load is its kind)."""
    if isinstance(end, (Heaved, Pitched)):
        return end
    if isinstance(end, End):
        return end if end.loaded else end.kind
    if isinstance(end, str) and end.strip().lower() in KINDS:
        return end.strip().lower()
    raise ValueError(
        f"`{name}` must be one of {', '.join(map(repr, KINDS))}, a jaxrod.Heaved(amplitude), a "
        f"jaxrod.Pitched(angle) or a jaxrod.End(kind, ...), got {end!r}."
    )


def parse_boundary(boundary) -> tuple:
    """`"clamped-free"` or `(base, end)` into two validated ends."""
    if isinstance(boundary, str):
        parts = boundary.strip().lower().split("-")
        if len(parts) != 2:
            raise ValueError(
                f"`boundary` must look like 'clamped-free' (base-end, each one of "
                f"{', '.join(KINDS)}), got {boundary!r}."
            )
        return as_end(parts[0], "boundary"), as_end(parts[1], "boundary")
    try:
        base, end = boundary
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"`boundary` must be a string such as 'clamped-free' or a (base, end) pair, got "
            f"{boundary!r}."
        ) from err
    return as_end(base, "boundary"), as_end(end, "boundary")


def homogeneous(end) -> str:
    """The kind of an end with its drive switched off (a driven end is clamped, a heave with its
    angle free pinned; a loaded end is its kind)."""
    if isinstance(end, End):
        return end.kind
    if isinstance(end, Heaved):
        return "pinned" if end.angle == "free" else "clamped"
    return "clamped" if isinstance(end, Pitched) else end


def end_name(end) -> str:
    if isinstance(end, Heaved):
        return "heaved" if end.angle == "held" else "heaved (angle free)"
    if isinstance(end, Pitched):
        return "pitched"
    if isinstance(end, End):
        return end.kind
    return end


def _density_log_slope(rod: Rod, s):
    r"""$(\rho(s), \rho'(s)/\rho(s))$ at scalar `s` ($\rho'$ by autodiff of the profile)."""
    rho, drho = jax.jvp(rod.density, (s,), (jnp.ones_like(s),))
    return rho, drho / rho


def kind_code(end) -> int:
    """The index of an end's homogeneous kind in `KINDS` (a driven end is clamped)."""
    return KINDS.index(homogeneous(as_end(end)))


def homogeneous_rows(rod: Rod, code, at_end: bool):
    r"""Rows `(2, 4)` and null-space basis `(4, 2)` of the homogeneous conditions of one end.

    `code` indexes `KINDS` and may be a traced integer (one compiled solve serves every boundary
    pair). With $g = \rho'/\rho$ at the end, the no-moment row is $m = (0, 0, -g, 1)/\sqrt{1+g^2}$,
    and $\hat m = (0, 0, 1, g)/\sqrt{1+g^2}$ completes the null space:
    clamped: rows $e_1, e_2$, null $e_0, e_3$; pinned: $e_1, m$ / $e_0, \hat m$;
    free: $e_0, m$ / $e_1, \hat m$; sliding: $e_2, e_0$ / $e_1, e_3$.
    """
    dtype = jnp.result_type(float)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    if rod.model == "consistent":  # no moment is z_3 = 0 exactly
        g = jnp.zeros((), dtype)
    else:
        _, g = _density_log_slope(rod, s)
    zero, one = jnp.zeros((), dtype), jnp.ones((), dtype)
    e = jnp.eye(4, dtype=dtype)
    norm = jnp.sqrt(1 + g**2)
    m = jnp.stack([zero, zero, -g, one]) / norm  # the no-moment row
    m_hat = jnp.stack([zero, zero, one, g]) / norm  # orthogonal to m within (b'', b''')
    rows = jnp.stack(
        [
            jnp.stack([e[1], e[2]]),  # clamped
            jnp.stack([e[1], m]),  # pinned
            jnp.stack([e[0], m]),  # free
            jnp.stack([e[2], e[0]]),  # sliding
        ]
    )
    null = jnp.stack(
        [
            jnp.stack([e[0], e[3]], axis=-1),
            jnp.stack([e[0], m_hat], axis=-1),
            jnp.stack([e[1], m_hat], axis=-1),
            jnp.stack([e[1], e[3]], axis=-1),
        ]
    )
    return rows[code], null[code]


def loaded_rows(rod: Rod, code, loads, omega, at_end: bool):
    r"""Rows `(2, 4)` and null-space basis `(4, 2)` of one loaded end at the frequency `omega`.

    With $y = -b^{(1)}/(\omega^2\rho)$, $\theta = -b^{(2)}/(\omega^2\rho)$ and the moment
    $B\theta' = -B(b^{(3)} - g b^{(2)})/(\omega^2\rho)$ ($g = \rho'/\rho$ in the seed's model,
    0 in the consistent one, whose $z_3$ is $-\omega^2\mu\theta'$ itself), the conditions of `End`,
    $n_1 = F y$ and $B\theta' = G\theta$ ($F = \pm(\omega^2 M - k)$, $G = \pm(\omega^2 J_e -
    \kappa)$, + at $s = L$), are the rows $f \propto (\omega^2\rho, F, 0, 0)$ and
    $m \propto (0, 0, -(Bg + G), B)$; $\hat f \propto (-F, \omega^2\rho, 0, 0)$ and
    $\hat m \propto (0, 0, B, Bg + G)$ complete the null spaces. Without loads they are the rows
    of `homogeneous_rows`. `code` indexes `KINDS` (free: $f, m$; pinned: $e_1, m$; sliding:
    $e_2, f$; clamped: $e_1, e_2$) and may be traced.
    """
    dtype = jnp.result_type(float)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    if rod.model == "consistent":
        g = jnp.zeros((), dtype)
    else:
        _, g = _density_log_slope(rod, s)
    w2 = jnp.asarray(omega, dtype) ** 2
    sign = 1.0 if at_end else -1.0
    force = sign * (w2 * loads[0] - loads[2])
    moment = sign * (w2 * loads[1] - loads[3])
    return loaded_table(code, w2 * rod.density(s), force, moment, rod.bending_stiffness(s), g)


def end_conditions(rod: Rod, codes, which: int, omega):
    """`(rows, null)` of end `which` (0: base, 1: tip): `homogeneous_rows` for kinds alone,
    `loaded_rows` at `omega` for `LoadedEnds`."""
    if isinstance(codes, LoadedEnds):
        return loaded_rows(rod, codes.kinds[which], codes.loads[which], omega, which == 1)
    return homogeneous_rows(rod, codes[which], at_end=which == 1)


def end_rows(rod: Rod, omega, end, at_end: bool, medium=None):
    r"""The two conditions of one end: `rows (2, 4)`, `values (2, 2)` and `null (4, 2)`.

    Row $j$ is the unit vector $c_j$ of the condition $c_j\cdot(b, b', b'', b''') = v_j$ at the end;
    `values[j]` is $v_j$ for the cos and the sin component. `null` spans the solutions of the
    homogeneous conditions ($c_j\cdot y = 0$), which is what a free vibration starts from.

    With a `medium` (`jaxrod.model._medium`), `values[j]` is the real and the imaginary part of
    the complex condition's value: $-\omega^2\tilde\mu\,h e^{i\phi}$ for a heave.
    """
    end = as_end(end)
    dtype = jnp.result_type(float)
    if isinstance(end, End) and medium is not None:  # the same, with rho -> rho~
        rows, null = medium_loaded_rows(rod, medium, kind_code(end), end_loads(end), omega, at_end)
    elif isinstance(end, End):  # rows that depend on omega; an undriven end: values 0
        rows, null = loaded_rows(rod, kind_code(end), end_loads(end), omega, at_end)
    elif medium is not None and rod.model != "consistent":  # rho~'/rho~ in the no-moment row
        rows, null = medium_end_rows(rod, medium, kind_code(end), omega, at_end)
        rows, null = _real_if_real(rows), _real_if_real(null)
    else:
        rows, null = homogeneous_rows(rod, kind_code(end), at_end)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    if medium is not None:
        return rows, medium_drive_values(rod, medium, omega, s, end_drive(end)), null
    rho = rod.density(s)
    values = jnp.zeros((2, 2), dtype)
    w2 = jnp.asarray(omega, dtype) ** 2
    if isinstance(end, Heaved):
        v = -w2 * rho * end.amplitude
        values = values.at[0].set(jnp.stack([v * jnp.cos(end.phase), v * jnp.sin(end.phase)]))
    elif isinstance(end, Pitched):
        v = -w2 * rho * end.angle
        values = values.at[1].set(jnp.stack([v * jnp.cos(end.phase), v * jnp.sin(end.phase)]))
    return rows, values, null


def _real_if_real(x):
    """`x` as a real array where it is concrete with no imaginary part (the consistent model's
    rows, or the seed's where $\tilde\rho'/\tilde\rho$ is real), else as it is."""
    if _is_concrete(x) and not np.any(np.imag(np.asarray(x))):
        return jnp.real(x)
    return x


def end_drive(end) -> np.ndarray:
    """A driven end as numbers `(heave amplitude, angle, phase)`; zeros for an undriven end."""
    end = as_end(end)
    if isinstance(end, Heaved):
        return jnp.stack([end.amplitude, jnp.zeros_like(end.amplitude), end.phase])
    if isinstance(end, Pitched):
        return jnp.stack([jnp.zeros_like(end.angle), end.angle, end.phase])
    return jnp.zeros(3, jnp.result_type(float))


def drive_values(rod: Rod, omega, drive, at_end: bool):
    r"""`values (2, 2)` (row, cos/sin) of an end with `drive = (h, a, phase)` (see `end_drive`).

    For the rows of a clamped end ($b'$, $b''$): $b' = -\omega^2\rho h$ and $b'' = -\omega^2\rho a$,
    times $(\cos\phi, \sin\phi)$; zero for an undriven end (its conditions are homogeneous).
    """
    dtype = jnp.result_type(float)
    s = rod.length.astype(dtype) if at_end else jnp.zeros((), dtype)
    scale = -(jnp.asarray(omega, dtype) ** 2) * rod.density(s)
    phase = jnp.stack([jnp.cos(drive[2]), jnp.sin(drive[2])])
    return scale * jnp.stack([drive[0] * phase, drive[1] * phase])


def boundary_bvp(rod: Rod, omega, base="clamped", end="free", medium=None) -> tuple[BVP, BVP]:
    r"""The `jaxrod.BVP`s of a rod with physical end conditions, for the cos and the sin component.

    See the module docstring for the translation (position fixed $\iff b' = 0$, angle fixed
    $\iff b'' = 0$, no shear $\iff b = 0$, no moment $\iff b''' - (\rho'/\rho)b'' = 0$).

    Args:
        rod: the `jaxrod.Rod` (its density at the ends enters the rows and the driven values).
        omega: the angular frequency $\omega = mP$ of the mode.
        base: the end at $s = 0$: `"clamped"`, `"pinned"`, `"free"`, `"sliding"`,
            `jaxrod.Heaved(h)` (`angle="held"` or `"free"`), `jaxrod.Pitched(angle)` or a loaded
            `jaxrod.End(kind, mass=..., inertia=..., spring=..., torsion=...)`.
        end: the end at $s = L$, likewise.
        medium: None (a vacuum), or the scene's `jaxrod.Viscous`: then the two BVPs hold the real
            and the imaginary parts of the complex conditions (`jaxrod.model._medium`), for a
            scene with that medium (either model; in the seed's the no-moment row
            $b''' - (\tilde\rho'/\tilde\rho)b''$ is complex where $\tilde\rho'/\tilde\rho$
            is, and the two BVPs share it).

    Returns:
        `(bvp_cos, bvp_sin)` for $b_1$ and $b_2$ (`jaxrod.Mode(m, bvp=..., bvp_sin=...)`).

    The values hold $\omega$ and $\rho$ at the ends as they were, and so do a loaded end's rows
    (`loaded_rows` at this $\omega$): build the BVP again when changing $P$ or the density (e.g. in
    a fit).

    Example:
        >>> import jaxrod
        >>> rod = jaxrod.Rod(1.0, radius=0.05, density=1.0, youngs_modulus=1e4)
        >>> bvp_cos, bvp_sin = jaxrod.boundary_bvp(rod, 3.0, jaxrod.Heaved(0.1), "free")
        >>> [float(v) for v in bvp_cos.values]
        [-0.9, 0.0, 0.0, 0.0]
    """
    if not isinstance(rod, Rod):
        raise ValueError(f"`rod` must be a jaxrod.Rod, got {type(rod).__name__}.")
    base, end = as_end(base, "base"), as_end(end, "end")
    medium = check_medium_options(rod, as_medium(medium), "continuous")
    if _is_concrete(omega):
        w = np.asarray(omega, dtype=float)
        if w.shape != () or not (np.isfinite(w) and w > 0):
            raise ValueError(f"`omega` must be a positive finite number, got {omega!r}.")
    rows0, values0, _ = end_rows(rod, omega, base, at_end=False, medium=medium)
    rows1, values1, _ = end_rows(rod, omega, end, at_end=True, medium=medium)
    out = []
    for k in range(2):
        conds = [(_order_or_row(rows0[j]), "0", values0[j, k]) for j in range(2)] + [
            (_order_or_row(rows1[j]), "L", values1[j, k]) for j in range(2)
        ]
        out.append(BVP(conds, medium="vacuum" if medium is None else "viscous"))
    return out[0], out[1]


def _order_or_row(row):
    """A unit row $e_k$ as the order `k` (so the BVP indexes, as a raw `bvp` does), else the row."""
    if _is_concrete(row):
        r = np.asarray(row)
        nz = np.flatnonzero(r)
        if nz.size == 1 and r[nz[0]] == 1.0:
            return int(nz[0])
    return row


def boundary_mode(rod: Rod, m, P, base="clamped", end="free", medium=None) -> Mode:
    r"""A `jaxrod.Mode` with multiplier $m$ whose $b_1$, $b_2$ meet physical end conditions.

    Args:
        rod: the rod.
        m: the mode's frequency multiplier ($\omega = mP$).
        P: the drive's frequency $P$ (the same as the scene's `Drive(P=...)`).
        base, end, medium: as in `jaxrod.boundary_bvp`.

    Returns:
        `jaxrod.Mode(m, bvp=bvp_cos, bvp_sin=bvp_sin)`.

    Example:
        >>> import jaxrod
        >>> rod = jaxrod.Rod(1.0, radius=0.05, density=1.0, youngs_modulus=1e4)
        >>> mode = jaxrod.boundary_mode(rod, 1.0, 3.0, base=jaxrod.Pitched(0.05), end="free")
        >>> scene = jaxrod.Scene(rod, jaxrod.Drive(3.0, [mode]))
    """
    base, end = as_end(base, "base"), as_end(end, "end")
    if not isinstance(base, (Heaved, Pitched)) and not isinstance(end, (Heaved, Pitched)):
        raise ValueError(
            f"`base` = {base!r} and `end` = {end!r} are both undriven: the only response is "
            "theta = 0 (a natural frequency makes it singular). Drive an end with "
            "jaxrod.Heaved(h) or jaxrod.Pitched(angle); `jaxrod.natural_frequencies` gives the "
            "free vibrations."
        )
    bvp_cos, bvp_sin = boundary_bvp(rod, float(m) * P, base, end, medium)
    return Mode(m, bvp=bvp_cos, bvp_sin=bvp_sin)
