"""What the commands share: exit statuses, error messages, the scene options and loading."""

from __future__ import annotations

import sys

EXIT_OK = 0
EXIT_BUG = 1
EXIT_BAD_INPUT = 2
EXIT_INVALID = 3


def set_option(p):
    """`--set TABLE.KEY=VALUE` (repeatable)."""
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="override any scene key, VALUE in TOML syntax (a bare word is a string), "
        "e.g. --set rod.b_prime=zero --set rod.youngs_modulus=1.2e4 "
        "--set 'rod.radius=\"10*exp(-s)\"'; repeatable",
    )


def solve_options(p):
    """`--set`, `--scheme`, `--amplitude`, `--points`, `--frames`, `--t-end`."""
    set_option(p)
    p.add_argument("--scheme", choices=("continuous", "prefix"), help="spatial scheme")
    p.add_argument(
        "--amplitude",
        choices=("equation", "appendix"),
        help="theta prefactor: equation (4.9) or the appendix code's",
    )
    p.add_argument("--points", type=int, metavar="N", help="N+1 output points along the rod")
    p.add_argument("--frames", type=int, metavar="T", help="number of frames")
    p.add_argument("--t-end", type=float, metavar="X", help="last time")


def load_spec(args):
    """The scene of `args.scene` with `--set` and the solve options applied (a `SceneSpec`)."""
    from jaxrod.io import read_scene

    spec = read_scene(args.scene)
    if args.set:
        spec = spec.replace_keys(args.set)
    return spec.replace_solve(**solve_overrides(args))


def solve_overrides(args) -> dict:
    return dict(
        scheme=args.scheme,
        amplitude=args.amplitude,
        points=args.points,
        frames=args.frames,
        t_end=args.t_end,
    )


def compare_value(text):
    """`--compare-value`: mean, base, tip or a number."""
    if text is None or text in ("mean", "base", "tip"):
        return text
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"`--compare-value` must be mean, base, tip or a number, got {text!r}")


def fail(message: str, code: int) -> int:
    """Print `jaxrod: error: message` to stderr; return `code`."""
    print(f"jaxrod: error: {message}", file=sys.stderr)
    return code
