r"""Scene files: TOML in, `jaxrod.Scene` out, with errors naming the file, the key and the problem.

A scene file has the tables `[scene]` (optional description), `[rod]`, `[drive]`, `[solve]` and
`[compare]` (optional default comparison rod). See the README ("Scene files") for every key. The
presets shipped with the package (`jaxrod scenes`) are scene files in `jaxrod/io/presets/`.

Loading happens in two steps, both without running the simulator:

1. `read_scene(name_or_path)` parses and validates the TOML into a `SceneSpec`: a normalised,
   plain-data description (numbers, expression strings, family tables) that prints back to TOML
   (`SceneSpec.to_toml()`, stored in every `.npz` the CLI writes).
2. `SceneSpec.build()` makes the `jaxrod.Scene` (equinox modules) that `jaxrod.simulate` takes;
   `load_scene(name_or_path)` does both.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .._options import (
    AMPLITUDES,
    DEFAULT_FRAMES,
    DEFAULT_POINTS,
    DEFAULT_T_END,
    SCHEMES,
)
from .._profiles import PROFILE_FAMILIES, AbstractProfile, profile_fields
from ._expr import ExpressionError, parse_expression
from ._interval import prove_positive, stiffness_enclosure
from ._keys import KeyPathError, parse_key, set_key

__all__ = [
    "SceneError",
    "SceneSpec",
    "read_scene",
    "scene_from_toml",
    "scene_from_dict",
    "load_scene",
    "list_presets",
    "preset_path",
    "scene_file",
    "PRESET_DIR",
    "FAMILIES",
    "profile_to_spec",
    "scale_profile_spec",
    "MAX_SIZE",
]

PRESET_DIR = Path(__file__).parent / "presets"

COMPARE_KINDS = ("constant-radius", "constant-density")
COMPARE_VALUES = ("mean", "base", "tip")

_SECTIONS = {
    "scene": ("name", "description", "figure", "caption", "notes"),
    "rod": ("length", "radius", "density", "youngs_modulus", "bending_stiffness", "b_prime"),
    "drive": ("P", "modes"),
    "solve": ("scheme", "amplitude", "points", "frames", "t_end", "base", "base_angle"),
    "compare": ("rod", "value", "notes"),
    "metrics": ("distance_until", "notes"),
    "sweep": ("axes", "zip", "notes"),  # read by `jaxrod sweep` (jaxrod.io._sweep)
}
# the largest `points` / `frames`: an array dimension the array libraries index with int32
MAX_SIZE = 2**31 - 1
_MODE_KEYS = ("m", "gamma", "delta", "bvp", "bvp_sin", "base", "end")
_SOLVE_DEFAULTS = {
    "scheme": SCHEMES[0],
    "amplitude": AMPLITUDES[0],
    "points": DEFAULT_POINTS,
    "frames": DEFAULT_FRAMES,
    "t_end": DEFAULT_T_END,
    "base": [0.0, 0.0],
}

#: The profile families a scene file's `family = "..."` names (`jaxrod.PROFILE_FAMILIES`).
FAMILIES = tuple(PROFILE_FAMILIES)


class SceneError(ValueError):
    """A scene file that cannot be used: names the file, the key and what is wrong.

    Attributes:
        source: the file (or `<string>`, or the preset name).
        key: the dotted key, e.g. `rod.radius` or `drive.modes[0].gamma`.
        problem: what is wrong.
    """

    def __init__(self, source: str, key: str, problem: str):
        self.source = source
        self.key = key
        self.problem = problem
        where = f"`{key}`: " if key else ""
        super().__init__(f"{source}: {where}{problem}")


# --------------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------------


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise SceneError(self.source, key, problem)

    def table(self, value, key) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f"must be a table, got {_show(value)}")
        return value

    def keys(self, table: dict, allowed, key_prefix: str):
        for k in table:
            if k not in allowed:
                where = f"{key_prefix}.{k}" if key_prefix else k
                hint = _close_match(k, allowed)
                self.fail(where, f"unknown key{hint}; allowed here: {', '.join(allowed)}")

    def number(self, value, key, *, positive=False, nonneg=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_show(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range (TOML integers are unbounded)
            self.fail(key, f"must be a finite number, got an integer of {len(str(value))} digits")
        if not math.isfinite(value):
            self.fail(key, f"must be finite, got {value!r}")
        if positive and not value > 0:
            self.fail(key, f"must be positive, got {value!r}")
        if nonneg and not value >= 0:
            self.fail(key, f"must be >= 0, got {value!r}")
        return value

    def integer(self, value, key, *, minimum=1, maximum=MAX_SIZE) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_show(value)}")
        if value < minimum:
            self.fail(key, f"must be >= {minimum}, got {_show(value)}")
        if value > maximum:
            self.fail(key, f"must be at most {maximum}, got {_show(value)}")
        return int(value)

    def string(self, value, key) -> str:
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {_show(value)}")
        return value

    def choice(self, value, key, choices) -> str:
        if not isinstance(value, str) or value not in choices:
            self.fail(key, f"must be one of {', '.join(map(repr, choices))}, got {_show(value)}")
        return value

    def vector(self, value, key, n) -> list[float]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(key, f"must be a list of {n} numbers, got {_show(value)}")
        return [self.number(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def expression(self, text, key):
        try:
            return parse_expression(text)
        except ExpressionError as err:
            self.fail(key, f"bad expression: {err}")


def _show(value) -> str:
    text = repr(value)
    if isinstance(value, dict):
        text = "a table " + text
    elif isinstance(value, list):
        text = "a list " + text
    return text if len(text) <= 120 else text[:117] + "..."


def _close_match(key, allowed) -> str:
    import difflib

    match = difflib.get_close_matches(key, allowed, n=1)
    return f" (did you mean `{match[0]}`?)" if match else ""


def _profile(ctx: _Ctx, value, key: str, length: float | None):
    """Validate a profile: a number, an expression in s, or a family table. Returns normal form."""
    if isinstance(value, bool):
        ctx.fail(key, f"must be a number, an expression in s or a table, got {value!r}")
    if isinstance(value, (int, float)):
        return ctx.number(value, key)
    if isinstance(value, str):
        ctx.expression(value, key)
        return value
    if isinstance(value, dict):
        if "family" not in value:
            ctx.fail(
                f"{key}.family", f"a profile table needs `family` (one of {', '.join(FAMILIES)})"
            )
        family = ctx.choice(value["family"], f"{key}.family", FAMILIES)
        cls = PROFILE_FAMILIES[family]
        fields = [f.name for f in profile_fields(cls)]
        ctx.keys(value, ["family", *fields], key)
        out: dict[str, Any] = {"family": family}
        for name in fields:
            if name not in value:
                continue
            v = value[name]
            if isinstance(v, list):
                if not v:
                    ctx.fail(f"{key}.{name}", "must not be empty")
                out[name] = [ctx.number(x, f"{key}.{name}[{i}]") for i, x in enumerate(v)]
            else:
                out[name] = ctx.number(v, f"{key}.{name}")
        if family == "logspline" and "length" not in out and length is not None:
            out["length"] = length
        try:
            _build_family(out)
        except (TypeError, ValueError) as err:
            ctx.fail(key, f"bad {family} parameters: {err}")
        return out
    ctx.fail(key, f"must be a number, an expression in s or a table, got {_show(value)}")


def _build_family(spec: dict):
    params = {k: v for k, v in spec.items() if k != "family"}
    return PROFILE_FAMILIES[spec["family"]](**params)


def profile_to_spec(profile):
    """A profile as a scene-file value: a number (a `Constant`) or a family table.

    The inverse of what the scene reader builds (`family` and fields from the profile's class);
    a profile without a family (an arbitrary function) cannot be written and is a `ValueError`.

    Example:
        >>> import jaxrod, jaxrod.io
        >>> jaxrod.io.profile_to_spec(jaxrod.Exponential(10.0, -2.8))
        {'family': 'exponential', 'scale': 10.0, 'rate': -2.8, 'offset': 0.0}
    """
    if not isinstance(profile, AbstractProfile):
        return float(profile)
    family = type(profile).family
    if family is None or PROFILE_FAMILIES.get(family) is not type(profile):
        raise ValueError(
            f"a {type(profile).__name__} profile has no family and cannot be written to a scene "
            "file."
        )
    if family == "constant":
        return float(profile.value)
    out: dict[str, Any] = {"family": family}
    for f in profile_fields(profile):
        v = np.asarray(getattr(profile, f.name))
        out[f.name] = [float(x) for x in v] if v.ndim else float(v)
    return out


def scale_profile_spec(spec, factor: float):
    """A scene-file profile value multiplied by `factor` (a family table stays in its family)."""
    if spec is None or factor == 1.0:
        return spec
    if isinstance(spec, (int, float)):
        return float(spec) * factor
    if isinstance(spec, str):
        return f"({spec})*{factor!r}"
    return profile_to_spec(_build_family(spec).scaled(factor))


def _build_profile(spec):
    if isinstance(spec, float):
        return spec
    if isinstance(spec, str):
        return parse_expression(spec).to_profile()
    return _build_family(spec)


def _check_positive_profile(ctx: _Ctx, spec, key: str, length: float, youngs=None):
    r"""A radius, density or stiffness must be finite and positive on the whole of [0, L]: proved
    by interval arithmetic with bisection (`jaxrod.io._interval`), not sampled. With `youngs`,
    the profile is R and the check is of $B = E\pi R^4/4$."""
    prof = _build_profile(spec)
    what = f"must be finite and positive on [0, L={length:g}]"
    enclose = None
    if youngs is not None:
        what = f"gives B = E*pi*R^4/4 (E = `rod.youngs_modulus` = {youngs:g}), which {what}"
        enclose = stiffness_enclosure(youngs, prof)
    outcome = prove_positive(prof, length, enclose=enclose)
    if outcome.proved:
        return
    if outcome.kind == "unsupported":  # not reachable from a file: every profile there encloses
        ctx.fail(key, f"{what}, which cannot be proved for {type(prof).__name__} profiles")
    s = outcome.s
    value = _value_at(prof, s, youngs)
    if not (math.isfinite(value) and value > 0):
        ctx.fail(key, f"{what}, but is {value:.6g} at s = {s:.6g}")
    if outcome.lower is not None and outcome.lower > 0:  # bounded below: it is the top that fails
        ctx.fail(
            key,
            f"{what}, but reaches the largest float near s = {s:.6g} (it is {value:.6g} there): "
            "it may overflow to infinity",
        )
    ctx.fail(
        key,
        f"{what}, which cannot be proved: near s = {s:.6g} it is {value:.6g}, within rounding "
        f"of zero (a lower bound there: {outcome.lower:.3g})",
    )


def _value_at(prof, s: float, youngs=None) -> float:
    """The profile (or E*pi*R^4/4) at `s` as the simulator evaluates it, as a Python float."""
    import jax.numpy as jnp

    value = prof if isinstance(prof, float) else prof(jnp.asarray(s, dtype=float))
    if youngs is not None:
        value = youngs * (jnp.pi * jnp.asarray(value) ** 4 / 4)
    return float(np.asarray(value).reshape(-1)[0])


_ENDS = ("clamped", "pinned", "free", "sliding")
_DRIVEN_KEYS = {"heaved": "amplitude", "pitched": "angle"}


def _end(ctx: _Ctx, value, key: str):
    """A physical end: a kind string, or `{ heaved = h }` / `{ pitched = angle }` (+ `phase`)."""
    if isinstance(value, str):
        if value not in _ENDS:
            hint = _close_match(value, _ENDS + tuple(_DRIVEN_KEYS))
            ctx.fail(
                key,
                f"must be one of {', '.join(map(repr, _ENDS))} or a driven end "
                f"{{ heaved = h }} / {{ pitched = angle }}, got {value!r}{hint}",
            )
        return value
    if isinstance(value, dict):
        driven = [k for k in value if k in _DRIVEN_KEYS]
        if len(driven) != 1:
            ctx.fail(
                key,
                "a driven end is a table with exactly one of `heaved` (the transverse amplitude) "
                f"or `pitched` (the angle, radians), and optionally `phase`; got {_show(value)}",
            )
        ctx.keys(value, (driven[0], "phase"), key)
        out = {driven[0]: ctx.number(value[driven[0]], f"{key}.{driven[0]}")}
        if "phase" in value:
            out["phase"] = ctx.number(value["phase"], f"{key}.phase")
        return out
    ctx.fail(key, f'must be a string such as "clamped" or a driven-end table, got {_show(value)}')


def _build_end(spec):
    from .._boundary import Heaved, Pitched

    if isinstance(spec, str):
        return spec
    if "heaved" in spec:
        return Heaved(spec["heaved"], spec.get("phase", 0.0))
    return Pitched(spec["pitched"], spec.get("phase", 0.0))


def _mode(ctx: _Ctx, value, key: str) -> dict:
    ctx.table(value, key)
    ctx.keys(value, _MODE_KEYS, key)
    if "m" not in value:
        ctx.fail(f"{key}.m", "missing (the mode's frequency multiplier, e.g. m = 5)")
    out: dict[str, Any] = {"m": ctx.number(value["m"], f"{key}.m", positive=True)}
    has_ivp = "gamma" in value or "delta" in value
    if "base" in value or "end" in value:
        for other in ("gamma", "delta", "bvp", "bvp_sin"):
            if other in value:
                ctx.fail(
                    key,
                    f"give physical ends (`base`, `end`) or `{other}`, not both",
                )
        out["base"] = _end(ctx, value.get("base", "clamped"), f"{key}.base")
        out["end"] = _end(ctx, value.get("end", "free"), f"{key}.end")
        if isinstance(out["base"], str) and isinstance(out["end"], str):
            ctx.fail(
                key,
                f"base = {out['base']!r} and end = {out['end']!r} are both undriven: the only "
                "response is theta = 0. Drive an end, e.g. base = { heaved = 0.1 } or "
                "base = { pitched = 0.05 } (`jaxrod modes` gives the free vibrations)",
            )
        return out
    if "bvp" in value:
        if has_ivp:
            ctx.fail(key, "give either `gamma` and `delta` (initial values) or `bvp`, not both")
        out["bvp"] = _bvp(ctx, value["bvp"], f"{key}.bvp")
        if "bvp_sin" in value:
            out["bvp_sin"] = _bvp(ctx, value["bvp_sin"], f"{key}.bvp_sin")
        return out
    if "bvp_sin" in value:
        ctx.fail(f"{key}.bvp_sin", "needs `bvp` (the conditions for b1) as well")
    for name in ("gamma", "delta"):
        if name not in value:
            ctx.fail(
                f"{key}.{name}",
                "missing: a mode needs `gamma` and `delta` (b, b', b'', b''' at s = 0), `bvp`, "
                "or physical ends `base` and `end`",
            )
        out[name] = ctx.vector(value[name], f"{key}.{name}", 4)
    return out


def _bvp(ctx: _Ctx, value, key: str) -> list:
    if not isinstance(value, list) or len(value) != 4:
        ctx.fail(
            key, f'must be a list of four [order, "0" or "L", value] conditions, got {_show(value)}'
        )
    out, seen = [], set()
    for i, cond in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(cond, list) or len(cond) != 3:
            ctx.fail(k, f'must be [order, "0" or "L", value], got {_show(cond)}')
        order, loc, val = cond
        if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= 3:
            ctx.fail(k, f"order must be an integer 0..3, got {_show(order)}")
        if isinstance(loc, int) and not isinstance(loc, bool) and loc == 0:
            loc = "0"
        if loc not in ("0", "L"):
            ctx.fail(k, f'location must be "0" or "L", got {_show(loc)}')
        if (order, loc) in seen:
            ctx.fail(k, f"repeats the condition on b^({order}) at {loc}")
        seen.add((order, loc))
        out.append([order, loc, ctx.number(val, f"{k} value")])
    return out


# --------------------------------------------------------------------------------------------------
# The spec
# --------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """A validated scene description (plain data), ready to `build()` into a `jaxrod.Scene`.

    Attributes:
        source: where it came from (a path, `preset:NAME` or `<string>`).
        data: the normalised tables (`scene`, `rod`, `drive`, `solve`, `compare`).
    """

    source: str
    data: dict

    @property
    def name(self) -> str:
        return self.data["scene"].get("name", "")

    @property
    def description(self) -> str:
        return self.data["scene"].get("description", "")

    @property
    def solve(self) -> dict:
        return self.data["solve"]

    @property
    def length(self) -> float:
        return self.data["rod"]["length"]

    def build(self):
        """The `jaxrod.Scene` this spec describes."""
        from .._scene import BVP, Drive, Mode, Rod, Scene, Settings

        rod = self.data["rod"]
        kwargs = {}
        if rod.get("bending_stiffness") is not None:
            kwargs["stiffness"] = _build_profile(rod["bending_stiffness"])
        b_prime = rod.get("b_prime", "auto")
        kwargs["b_prime"] = b_prime if b_prime in ("auto", "zero") else _build_profile(b_prime)
        try:
            the_rod = Rod(
                length=rod["length"],
                radius=_build_profile(rod["radius"]),
                density=_build_profile(rod.get("density", 1.0)),
                youngs_modulus=rod.get("youngs_modulus", 1.0),
                **kwargs,
            )
            modes = []
            for mode in self.data["drive"]["modes"]:
                if "base" in mode:
                    from .._boundary import boundary_mode

                    modes.append(
                        boundary_mode(
                            the_rod,
                            mode["m"],
                            self.data["drive"]["P"],
                            _build_end(mode["base"]),
                            _build_end(mode["end"]),
                        )
                    )
                elif "bvp" in mode:
                    bvp = BVP([tuple(c) for c in mode["bvp"]])
                    sin = mode.get("bvp_sin")
                    bvp_sin = None if sin is None else BVP([tuple(c) for c in sin])
                    modes.append(Mode(mode["m"], bvp=bvp, bvp_sin=bvp_sin))
                else:
                    modes.append(Mode(mode["m"], mode["gamma"], mode["delta"]))
            drive = Drive(P=self.data["drive"]["P"], modes=tuple(modes))
            solve = self.data["solve"]
            settings = Settings(
                scheme=solve["scheme"],
                amplitude=solve["amplitude"],
                points=solve["points"],
                frames=solve["frames"],
                t_end=solve["t_end"],
            )
            return Scene(
                rod=the_rod,
                drive=drive,
                base=tuple(solve["base"]),
                base_angle=solve.get("base_angle", 0.0),
                settings=settings,
                name=self.name,
            )
        except ValueError as err:
            raise SceneError(self.source, "", str(err)) from err

    def physical_ends(self):
        """`(base, end)` of the first mode with physical ends (strings, or `jaxrod.Heaved` /
        `jaxrod.Pitched` for driven ends), or None if no mode has them."""
        for mode in self.data["drive"]["modes"]:
            if "base" in mode:
                return _build_end(mode["base"]), _build_end(mode["end"])
        return None

    def replace_solve(self, **overrides) -> SceneSpec:
        """A copy with `[solve]` keys replaced (None values are ignored), validated again."""
        data = copy.deepcopy(self.data)
        for k, v in overrides.items():
            if v is not None:
                data["solve"][k] = v
        return scene_from_dict(data, self.source)

    def replace_keys(self, assignments) -> SceneSpec:
        """A copy with keys set from `"table.key=value"` strings (value in TOML syntax; a bare
        word such as `zero` is taken as a string), validated again. Used by the CLI's `--set`.
        Deeper keys address list entries and family parameters: `drive.modes[0].gamma[2]=0.5`,
        `rod.radius.rate=-1.2` (see `jaxrod.io.parse_key`)."""
        data = copy.deepcopy(self.data)
        for item in assignments:
            if "=" not in item:
                raise SceneError(self.source, item, "an override must look like table.key=value")
            dotted, text = item.split("=", 1)
            try:
                parts = parse_key(dotted)
            except KeyPathError as err:
                raise SceneError(self.source, dotted.strip(), err.problem) from err
            if len(parts) < 2 or parts[0] not in _SECTIONS:
                raise SceneError(
                    self.source,
                    dotted.strip(),
                    f"an override key must be TABLE.KEY with TABLE one of {', '.join(_SECTIONS)}",
                )
            try:
                value = tomllib.loads(f"v = {text}")["v"]
            except tomllib.TOMLDecodeError:
                value = text.strip()
            if len(parts) == 2:
                data.setdefault(parts[0], {})[parts[1]] = value
            else:  # a deeper key: drive.modes[0].gamma[2], rod.radius.rate
                try:
                    set_key(data, dotted, value)
                except KeyPathError as err:
                    raise SceneError(self.source, dotted.strip(), err.problem) from err
        return scene_from_dict(data, f"{self.source} (with --set)")

    def comparison(self, kind: str | None = None, value=None) -> SceneSpec | None:
        r"""The comparison rod: `constant-radius`, `constant-density`, or another scene.

        Args:
            kind: `"constant-radius"`, `"constant-density"`, a preset name or a TOML path; default
                the scene's own `[compare] rod` (None if it has none).
            value: the constant: a number, or `"mean"` (average over [0, L], the default), `"base"`
                (value at s = 0) or `"tip"` (value at s = L); default the scene's `[compare] value`.

        The constant-radius rod has $R = R_c$, $B = E\pi R_c^4/4$ and so $B' = 0$; the
        constant-density rod has $\rho = \rho_c$. Both keep everything else, `[solve]` included.
        """
        compare = self.data.get("compare", {})
        if kind is None:
            kind = compare.get("rod")
            if value is None:
                value = compare.get("value")
        if kind is None:
            return None
        if value is None:
            value = "mean"
        if kind not in COMPARE_KINDS:
            other = read_scene(kind)
            if abs(other.length - self.length) > 1e-12 * self.length:
                raise SceneError(
                    other.source,
                    "rod.length",
                    f"a comparison rod must have the same length as {self.source} "
                    f"({self.length:g}), got {other.length:g}",
                )
            return other.replace_solve(**self.data["solve"])
        data = copy.deepcopy(self.data)
        data.pop("compare", None)
        data.pop("metrics", None)
        rod = data["rod"]
        key = "radius" if kind == "constant-radius" else "density"
        constant = _constant_of(self, rod.get(key, 1.0), value, f"compare.value ({key})")
        rod[key] = constant
        if kind == "constant-radius":
            if rod.get("bending_stiffness") is not None:
                if "youngs_modulus" not in rod:
                    raise SceneError(
                        self.source,
                        "rod.youngs_modulus",
                        "a constant-radius comparison of a rod with a given "
                        "`bending_stiffness` needs `youngs_modulus` for B = E*pi*R^4/4",
                    )
                rod["bending_stiffness"] = None
            rod["b_prime"] = "auto"
        scene = dict(data.get("scene", {}))
        label = "R" if key == "radius" else "rho"
        scene["name"] = f"{self.name or 'scene'} ({kind}, {label} = {constant:.6g})"
        scene["description"] = f"comparison rod for {self.name or self.source}: {kind}"
        data["scene"] = scene
        try:
            return scene_from_dict(data, f"{self.source} [{kind}]")
        except SceneError as err:  # the constant made an unusable rod (e.g. B overflows)
            raise SceneError(
                self.source,
                f"compare.value ({key})",
                f"the {kind} comparison rod with {label} = {constant:.6g} is unusable: "
                f"`{err.key}`: {err.problem}",
            ) from err

    def to_toml(self) -> str:
        """The resolved scene as TOML text (`tomllib.loads` of it validates to the same spec)."""
        return dump_toml(self.data)

    def summary(self) -> str:
        """Derived quantities that explain the scene's regime (README, "Stiffness regime")."""
        import jax.numpy as jnp

        scene = self.build()
        rod = scene.rod
        L = self.length
        s = jnp.linspace(0.0, L, 201)
        R = np.asarray(jnp.broadcast_to(rod.radius(s), s.shape))
        rho = np.asarray(jnp.broadcast_to(rod.density(s), s.shape))
        B = np.asarray(jnp.broadcast_to(rod.bending_stiffness(s), s.shape))
        P = np.float64(self.data["drive"]["P"])
        lines = [
            f"R(s) in [{R.min():.4g}, {R.max():.4g}], "
            f"rho(s) in [{rho.min():.4g}, {rho.max():.4g}], "
            f"B(s) in [{B.min():.4g}, {B.max():.4g}]",
        ]
        for i, mode in enumerate(self.data["drive"]["modes"]):
            with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
                w2 = (mode["m"] * P) ** 2  # float64: an extreme P shows as inf, not a crash
                coeff = B / (w2 * rho)
                # "sperm number" L (w^2 rho / B)^(1/4): of order 1-10 when R(s) matters beyond B'
                sp = L * (w2 * rho / B) ** 0.25
            lines.append(
                f"mode {i}: m = {mode['m']:g}, b'''' coefficient B/(m^2 P^2 rho) in "
                f"[{coeff.min():.3g}, {coeff.max():.3g}], L*(m^2 P^2 rho/B)^(1/4) in "
                f"[{sp.min():.3g}, {sp.max():.3g}]"
            )
        return "\n".join(lines)


def _constant_of(spec: SceneSpec, profile_spec, value, key: str) -> float:
    if isinstance(value, bool):
        raise SceneError(spec.source, key, f"must be a number or one of {COMPARE_VALUES}")
    if isinstance(value, (int, float)):
        if not (math.isfinite(value) and value > 0):
            raise SceneError(spec.source, key, f"must be positive, got {value!r}")
        return float(value)
    if value not in COMPARE_VALUES:
        raise SceneError(
            spec.source,
            key,
            f"must be a number or one of {', '.join(COMPARE_VALUES)}, got {value!r}",
        )
    import jax.numpy as jnp

    prof = _build_profile(profile_spec)
    L = spec.length
    if isinstance(prof, float):
        return prof
    if value == "base":
        return float(prof(jnp.asarray(0.0)))
    if value == "tip":
        return float(prof(jnp.asarray(L)))
    # mean over [0, L]: composite Gauss-Legendre, 64 panels x 8 nodes
    x, w = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0.0, L, 65)
    mid, half = (edges[1:] + edges[:-1]) / 2, (edges[1:] - edges[:-1]) / 2
    nodes = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    values = np.asarray(jnp.broadcast_to(prof(jnp.asarray(nodes)), nodes.shape))
    return float(np.sum(weights * values) / L)


def scene_from_dict(data: dict, source: str = "<dict>") -> SceneSpec:
    """Validate a scene given as nested dicts (the parsed TOML) into a `SceneSpec`."""
    ctx = _Ctx(source)
    ctx.table(data, "")
    ctx.keys(data, tuple(_SECTIONS), "")
    for section in ("rod", "drive"):
        if section not in data:
            ctx.fail(section, f"missing table [{section}]")
    out: dict[str, Any] = {}

    scene = ctx.table(data.get("scene", {}), "scene")
    ctx.keys(scene, _SECTIONS["scene"], "scene")
    out["scene"] = {k: ctx.string(v, f"scene.{k}") for k, v in scene.items()}

    rod = ctx.table(data["rod"], "rod")
    ctx.keys(rod, _SECTIONS["rod"], "rod")
    for key in ("length", "radius"):
        if key not in rod:
            ctx.fail(f"rod.{key}", "missing")
    length = ctx.number(rod["length"], "rod.length", positive=True)
    r: dict[str, Any] = {"length": length}
    r["radius"] = _profile(ctx, rod["radius"], "rod.radius", length)
    r["density"] = _profile(ctx, rod.get("density", 1.0), "rod.density", length)
    stiffness = rod.get("bending_stiffness")
    if "youngs_modulus" in rod:
        r["youngs_modulus"] = ctx.number(rod["youngs_modulus"], "rod.youngs_modulus", positive=True)
    elif stiffness is None:
        ctx.fail(
            "rod.youngs_modulus",
            "missing (needed for B = E*pi*R^4/4 unless `bending_stiffness` is given)",
        )
    r["bending_stiffness"] = (
        None if stiffness is None else _profile(ctx, stiffness, "rod.bending_stiffness", length)
    )
    b_prime = rod.get("b_prime", "auto")
    if isinstance(b_prime, str) and b_prime in ("auto", "zero"):
        r["b_prime"] = b_prime
    else:
        r["b_prime"] = _profile(ctx, b_prime, "rod.b_prime", length)
    _check_positive_profile(ctx, r["radius"], "rod.radius", length)
    _check_positive_profile(ctx, r["density"], "rod.density", length)
    if r["bending_stiffness"] is not None:
        _check_positive_profile(ctx, r["bending_stiffness"], "rod.bending_stiffness", length)
    else:  # B = E*pi*R^4/4 can still underflow to 0 or overflow where R > 0
        _check_positive_profile(ctx, r["radius"], "rod.radius", length, r["youngs_modulus"])
    out["rod"] = r

    drive = ctx.table(data["drive"], "drive")
    ctx.keys(drive, _SECTIONS["drive"], "drive")
    if "P" not in drive:
        ctx.fail("drive.P", "missing (the drive's frequency P)")
    if "modes" not in drive:
        ctx.fail(
            "drive.modes",
            "missing (a list of modes, e.g. [{ m = 5, gamma = [...], delta = [...] }])",
        )
    modes = drive["modes"]
    if isinstance(modes, dict):
        modes = [modes]
    if not isinstance(modes, list) or not modes:
        ctx.fail("drive.modes", f"must be a non-empty list of mode tables, got {_show(modes)}")
    out["drive"] = {
        "P": ctx.number(drive["P"], "drive.P", positive=True),
        "modes": [_mode(ctx, m, f"drive.modes[{i}]") for i, m in enumerate(modes)],
    }

    solve = ctx.table(data.get("solve", {}), "solve")
    ctx.keys(solve, _SECTIONS["solve"], "solve")
    s = dict(_SOLVE_DEFAULTS)
    s.update(solve)
    out["solve"] = {
        "scheme": ctx.choice(s["scheme"], "solve.scheme", SCHEMES),
        "amplitude": ctx.choice(s["amplitude"], "solve.amplitude", AMPLITUDES),
        "points": ctx.integer(s["points"], "solve.points", minimum=1),
        "frames": ctx.integer(s["frames"], "solve.frames", minimum=1),
        "t_end": ctx.number(s["t_end"], "solve.t_end", nonneg=True),
        "base": ctx.vector(s["base"], "solve.base", 2),
    }
    if "base_angle" in solve:  # a rigid rotation of the rod about its base (radians)
        out["solve"]["base_angle"] = ctx.number(solve["base_angle"], "solve.base_angle")
    for i, mode in enumerate(out["drive"]["modes"]):
        # physical ends translate into conditions on b by (4.9), for one solve on [0, L]
        if "base" in mode and out["solve"]["amplitude"] != "equation":
            ctx.fail(
                f"drive.modes[{i}].base",
                "physical ends need solve.amplitude = \"equation\" (theta = -b''/(m^2 P^2 rho), "
                f"4.9), got {out['solve']['amplitude']!r}",
            )
        if "base" in mode and out["solve"]["scheme"] != "continuous":
            ctx.fail(
                f"drive.modes[{i}].base",
                'physical ends need solve.scheme = "continuous" (in the prefix scheme "L" '
                f"is the end of each prefix), got {out['solve']['scheme']!r}",
            )

    if "compare" in data:
        compare = ctx.table(data["compare"], "compare")
        ctx.keys(compare, _SECTIONS["compare"], "compare")
        c: dict[str, Any] = {}
        if "rod" not in compare:
            ctx.fail("compare.rod", "missing (constant-radius, constant-density or a scene)")
        c["rod"] = ctx.string(compare["rod"], "compare.rod")
        if "value" in compare:
            v = compare["value"]
            if isinstance(v, str):
                c["value"] = ctx.choice(v, "compare.value", COMPARE_VALUES)
            else:
                c["value"] = ctx.number(v, "compare.value", positive=True)
        if "notes" in compare:
            c["notes"] = ctx.string(compare["notes"], "compare.notes")
        out["compare"] = c

    if "sweep" in data:  # validated by `jaxrod sweep`; kept out of the scene (and its TOML)
        sweep = ctx.table(data["sweep"], "sweep")
        ctx.keys(sweep, _SECTIONS["sweep"], "sweep")
        out["sweep"] = copy.deepcopy(sweep)

    if "metrics" in data:
        metrics = ctx.table(data["metrics"], "metrics")
        ctx.keys(metrics, _SECTIONS["metrics"], "metrics")
        mt: dict[str, Any] = {}
        if "distance_until" in metrics:
            mt["distance_until"] = ctx.number(
                metrics["distance_until"], "metrics.distance_until", nonneg=True
            )
        if "notes" in metrics:
            mt["notes"] = ctx.string(metrics["notes"], "metrics.notes")
        out["metrics"] = mt
    return SceneSpec(source=source, data=out)


def scene_from_toml(text: str, source: str = "<string>") -> SceneSpec:
    """Parse and validate TOML text into a `SceneSpec`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(source, "", f"not valid TOML: {err}") from err
    return scene_from_dict(data, source)


def list_presets() -> dict[str, str]:
    """Preset names and their one-line descriptions, in file-name order."""
    out = {}
    for path in sorted(PRESET_DIR.glob("*.toml"), key=lambda p: _preset_sort_key(p.stem)):
        with open(path, "rb") as f:
            data = tomllib.load(f)
        out[path.stem] = data.get("scene", {}).get("description", "")
    return out


def _preset_sort_key(name: str):
    # "appendix" first, then figures in numeric order (fig4.1a < fig4.2 < fig5.1 < fig10.1)
    import re

    parts = re.findall(r"\d+|[a-z]+|[^a-z\d]+", name.lower())
    return [(0, int(p), "") if p.isdigit() else (1, 0, p) for p in parts]


def preset_path(name: str) -> Path:
    """The TOML file of preset `name`; `ValueError` listing the presets if there is none."""
    path = PRESET_DIR / f"{name}.toml"
    if not path.is_file() or "/" in name or "\\" in name:
        names = ", ".join(list_presets())
        raise SceneError(f"preset {name!r}", "", f"no such preset (presets: {names})")
    return path


def _is_path(text_name: str, path: Path) -> bool:
    # what `read_scene` takes as a file name rather than a preset name
    return path.suffix.lower() == ".toml" or path.exists() or "/" in text_name


def scene_file(name_or_path: str | Path | None) -> Path | None:
    """The file `read_scene(name_or_path)` would read (a TOML path or a preset's file), or None if
    there is none (a missing file, an unknown preset, a keyword such as `constant-radius`).

    The command lines use it to list their inputs, which no output may overwrite.
    """
    if name_or_path is None:
        return None
    text_name = str(name_or_path)
    path = Path(name_or_path)
    if not _is_path(text_name, path):
        path = PRESET_DIR / f"{text_name}.toml"
    return path if path.is_file() else None


def read_scene(name_or_path: str | Path) -> SceneSpec:
    """A preset name (`jaxrod scenes`) or a path to a TOML file, validated into a `SceneSpec`."""
    text_name = str(name_or_path)
    path = Path(name_or_path)
    if _is_path(text_name, path):
        if not path.is_file():
            raise SceneError(text_name, "", "no such file")
        source = str(path)
    else:
        path = preset_path(text_name)
        source = f"preset:{text_name}"
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(source, "", f"cannot read: {err}") from err
    return scene_from_toml(text, source)


def load_scene(name_or_path: str | Path, **solve_overrides):
    """Load a preset or a TOML scene file into the `jaxrod.Scene` that `jaxrod.simulate` takes.

    Args:
        name_or_path: a preset name (`jaxrod scenes` lists them) or a path to a `.toml` file.
        **solve_overrides: `[solve]` keys to replace (`scheme`, `amplitude`, `points`, `frames`,
            `t_end`, `base`).

    Returns:
        A `jaxrod.Scene`.

    Raises:
        SceneError: (a `ValueError`) naming the file, the key and what is wrong.

    Example:
        >>> import jaxrod.io
        >>> scene = jaxrod.io.load_scene("fig6.3", points=50)
        >>> scene.settings.points
        50
    """
    spec = read_scene(name_or_path)
    if solve_overrides:
        spec = spec.replace_solve(**solve_overrides)
    return spec.build()


# --------------------------------------------------------------------------------------------------
# TOML output
# --------------------------------------------------------------------------------------------------


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} as TOML")


def dump_toml(data: dict) -> str:
    """Write normalised scene tables as TOML (None values are left out)."""
    lines = []
    for section in ("scene", "rod", "drive", "solve", "compare", "metrics"):
        table = data.get(section)
        if table is None:
            continue
        lines.append(f"[{section}]")
        for key, value in table.items():
            if value is None:
                continue
            if section == "drive" and key == "modes":
                lines.append("modes = [")
                lines.extend(f"  {_toml_value(m)}," for m in value)
                lines.append("]")
            else:
                lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)
